"""Training stages that predict joints: GSDiff body, GSDiff other, and the regression baseline.

Each stage trains its own encoders with its head, or keeps another run's frozen (`drive train
--encoder`: `takes_encoder`). A stage object provides build(config[, encoders]) -> nn.Module,
loss(model, batch, generator) -> loss tensor and validate(model, batch) -> dict of per-row
metric lists (see drive_core.train).
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from drive_core.metrics import JOINT_TOLERANCE, chamfer_distance, match_joints
from drive_core.rigging.consensus import consensus_joints
from drive_core.rigging.diffusion import NoiseSchedule
from drive_core.rigging.features import Encoded, Encoders, FrozenEncoderModel
from drive_core.rigging.gsdiff import (BODY_COUNT, MERGE_DISTANCE, SECONDARY_GROUPS, SLOTS, Denoiser, DenoiserConfig, Regressor,
                                       body_loss, merge_slots, other_loss, pair_slots, set_loss, slot_targets,
                                       to_canonical)

#: Secondary joints farther than this (canonical units) from every sampled point are dropped.
SURFACE_GAP = 0.02
#: The secondary model draws CONSENSUS_SAMPLES sets per character and keeps the joints that
#: maximise the expected IoU over them (drive_core.rigging.consensus; clusters of slots within
#: CONSENSUS_MERGE). These and DEFAULT_STEPS["other"] were chosen on all 200 validation characters
#: for the shipped model (README, "How the secondary joints are found"): secondary IoU 0.528 with
#: 48 samples at 4 steps, 0.524 with 32 at 4, 0.516 with 32 at 3; the other joints of a 100k rig
#: take 1.02 s (0.79 s with 32 samples at 3 steps; bench/rig.py). Training validation samples as many.
CONSENSUS_SAMPLES, CONSENSUS_MERGE = 48, 0.025
#: The body model's answer is the mean of BODY_SAMPLES sampled skeletons (one batch): on all 200
#: validation characters the shipped model scores body IoU 0.9856 / CD 0.82% with 8 samples at
#: 4 steps, 0.9850 at 10, 0.9816 / 0.85% with one sample at 2 steps (the earlier default), 0.9760
#: with one at 4; the median of 8 is no better than their mean (0.9834).
BODY_SAMPLES = 8
#: Noisy copies of each character per training step: the encoders run once, the denoiser R times.
NOISE_REPEATS = 2


def encode_batch(encoders: Encoders, batch: dict) -> Encoded:
    return encoders(batch["points"], batch["colors"], batch["views"], batch["uv"])


def encode_for_training(model: nn.Module, batch: dict) -> Encoded:
    """The batch through the model's encoders, without gradients when they are frozen."""
    if isinstance(model, FrozenEncoderModel):
        with torch.no_grad():
            return encode_batch(model.encoders, batch)
    return encode_batch(model.encoders, batch)


def x0_estimate(schedule: NoiseSchedule, head: Denoiser, x_t: torch.Tensor, t: torch.Tensor, enc: Encoded,
                memory: torch.Tensor | None = None, x0_prev: torch.Tensor | None = None):
    """The head's x_0 estimate at (x_t, t) -> (x_0 like x_t, group logits or None (body head))."""
    out = head(x_t, t, enc, memory, x0_prev)
    v, logits = out if isinstance(out, tuple) else (out, None)
    return schedule.x0_from_v(x_t, t, v), logits


def self_condition_estimate(schedule: NoiseSchedule, head: Denoiser, x_t: torch.Tensor, t: torch.Tensor,
                            enc: Encoded, generator: torch.Generator | None) -> torch.Tensor | None:
    """Training's x0_prev for a self-conditioned head (None otherwise): for a random half of the
    rows the head's own x_0 estimate at (x_t, t) without gradient, zeros for the rest, so the
    head learns both the first sampling step and the later ones."""
    if not head.config.self_condition:
        return None
    with torch.no_grad():
        x0, _ = x0_estimate(schedule, head, x_t, t, enc)
    use = torch.rand(len(x_t), generator=generator) < 0.5
    return x0 * use.reshape(-1, *([1] * (x0.dim() - 1)))


def sample_joints(schedule: NoiseSchedule, head: Denoiser, enc: Encoded, shape: tuple[int, ...], steps: int,
                  generator: torch.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor | None]:
    """DDIM sampling with `head` (each step's x_0 estimate fed to the next when the head is
    self-conditioned) -> (x_0 (shape), the last step's group logits or None)."""
    memory = head.memory(enc)
    last = {"x0": None, "logits": None}

    def denoise(x, t):
        last["x0"], last["logits"] = x0_estimate(schedule, head, x, t, enc, memory, last["x0"])
        return last["x0"]

    return schedule.sample(denoise, shape, steps, generator), last["logits"]


def repeat_encoded(enc: Encoded, r: int) -> Encoded:
    return Encoded(*(x.repeat_interleave(r, 0) for x in (enc.points, enc.point_features, enc.point_global,
                                                           enc.view_maps, enc.uv)))


class JointModel(nn.Module):
    """Encoders + a joint head (Denoiser or Regressor)."""

    def __init__(self, head: nn.Module, channels: int):
        super().__init__()
        self.encoders = Encoders(channels)
        self.head = head


def with_encoders(head: nn.Module, encoders: Encoders | None) -> nn.Module:
    """A joint head with its own new encoders (JointModel), or around frozen `encoders`."""
    if encoders is None:
        return JointModel(head, head.config.feature_channels)
    return FrozenEncoderModel(encoders, head)


def _joint_scores(pred: np.ndarray, ref: np.ndarray) -> tuple[float, float]:
    """Canonical (height 1) joints -> (CD-J2J, IoU at JOINT_TOLERANCE)."""
    if len(pred) == 0 or len(ref) == 0:
        return (float("nan") if len(pred) == len(ref) else 1.0), (1.0 if len(pred) == len(ref) else 0.0)
    matched, _ = match_joints(pred, ref, JOINT_TOLERANCE)
    return chamfer_distance(pred, ref), 2.0 * len(matched) / (len(pred) + len(ref))


class BodyStage:
    """GSDiff over the 25 body joints. Like OtherStage it trains its own encoders or keeps
    another run's frozen (`--encoder`)."""

    name = "body"
    metric = "iou"
    takes_encoder = True

    def __init__(self, local_k: int = 8, steps: int = 4):  # validation steps (BODY_SAMPLES: 4 is best)
        self.local_k, self.steps = local_k, steps
        self.schedule = NoiseSchedule()

    def build(self, config: dict, encoders: Encoders | None = None) -> nn.Module:
        """-> JointModel, or FrozenEncoderModel around `encoders` when given."""
        cfg = DenoiserConfig("body", width=config.get("width", 128), layers=config.get("layers", 4),
                             local_k=config.get("local_k", self.local_k),
                             self_condition=config.get("self_condition", False))
        return with_encoders(Denoiser(cfg), encoders)

    def prepare(self, model: JointModel, arrays: dict, rows: np.ndarray) -> None:
        """Standardise against the training rows' body joints (stored in the model's buffers)."""
        model.head.frame.set_from_joints(torch.from_numpy(arrays["joints"][rows, :BODY_COUNT]),
                                         torch.from_numpy(arrays["body_present"][rows]))

    def loss(self, model, batch, generator):
        enc = repeat_encoded(encode_for_training(model, batch), NOISE_REPEATS)
        x0 = model.head.frame.to_z(batch["joints"][:, :BODY_COUNT]).repeat_interleave(NOISE_REPEATS, 0)
        present = batch["body_present"].repeat_interleave(NOISE_REPEATS, 0)
        t = self.schedule.sample_timesteps(len(x0), generator)
        noise = torch.randn(x0.shape, generator=generator)
        x_t = self.schedule.add_noise(x0, t, noise)
        x0_prev = self_condition_estimate(self.schedule, model.head, x_t, t, enc, generator)
        return body_loss(model.head(x_t, t, enc, x0_prev=x0_prev), self.schedule.v_target(x0, t, noise), present)

    def predict(self, model, enc: Encoded, steps: int, generator=None) -> torch.Tensor:
        """-> (B, 25, 3) canonical body joints, the mean of BODY_SAMPLES samples."""
        b, r = enc.points.shape[0], BODY_SAMPLES
        z, _ = sample_joints(self.schedule, model.head, repeat_encoded(enc, r), (b * r, BODY_COUNT, 3), steps,
                             generator)
        return model.head.frame.to_canonical(z).reshape(b, r, BODY_COUNT, 3).mean(dim=1)

    def validate(self, model, batch) -> dict:
        enc = encode_batch(model.encoders, batch)
        pred = self.predict(model, enc, self.steps, torch.Generator().manual_seed(0)).numpy()
        return body_metrics(pred, batch)


def body_metrics(pred: np.ndarray, batch) -> dict:
    out = {"cd_j2j": [], "iou": []}
    for i in range(len(pred)):
        keep = batch["body_present"][i].numpy()
        cd, iou = _joint_scores(pred[i][keep], batch["joints"][i, :BODY_COUNT].numpy()[keep])
        out["cd_j2j"].append(cd)
        out["iou"].append(iou)
    return out


class RegressionStage(BodyStage):
    """The baseline: the same encoders and blocks, body joints regressed in one pass."""

    name = "regression"

    def build(self, config: dict, encoders: Encoders | None = None) -> nn.Module:
        """-> JointModel, or FrozenEncoderModel around `encoders` (the control for a GSDiff head
        trained longer on these encoders: the same extra budget for the regressor's head)."""
        cfg = DenoiserConfig("body", width=config.get("width", 128), layers=config.get("layers", 4), local_k=0)
        return with_encoders(Regressor(cfg), encoders)

    def loss(self, model, batch, generator):
        enc = encode_for_training(model, batch)
        loss = body_loss(model.head(enc), model.head.frame.to_z(batch["joints"][:, :BODY_COUNT]),
                         batch["body_present"])
        return loss

    def predict(self, model, enc: Encoded, steps: int = 0, generator=None) -> torch.Tensor:
        return model.head.frame.to_canonical(model.head(enc))


def slots_to_joints(x: torch.Tensor, groups: torch.Tensor, points: torch.Tensor, min_support: int,
                    distance: float = MERGE_DISTANCE) -> list[tuple[torch.Tensor, torch.Tensor]]:
    """Slot values x (B, K, 4) normalised (x, y, z, e), group indices (B, K) and the sampled
    points (B, P, 3) canonical -> per row (positions (K', 3) canonical, groups (K',)): the slots
    whose existence channel is on, merged (`merge_slots`), kept near the surface (SURFACE_GAP)."""
    out = []
    for i in range(x.shape[0]):
        keep = x[i, :, 3] > 0  # the existence channel: off in every slot of a character without any
        pos, grp = merge_slots(to_canonical(x[i, keep, :3]), groups[i, keep], distance, min_support)
        if len(pos):  # a joint of hair or cloth lies on or inside it, near the sampled surface
            near = torch.cdist(pos, points[i]).min(dim=1).values < SURFACE_GAP
            pos, grp = pos[near], grp[near]
        out.append((pos, grp))
    return out


class OtherStage:
    """GSDiff over the secondary (hair, cloth, accessory) joints with an existence channel.

    It trains its own encoders, or (`drive train --encoder RUN.pt`) keeps another run's frozen:
    on the regression baseline's, GSDiff and the baseline differ only in their heads."""

    name = "other"
    metric = "iou"
    takes_encoder = True

    def __init__(self, steps: int = 4):
        self.steps = steps
        self.schedule = NoiseSchedule()

    def build(self, config: dict, encoders: Encoders | None = None) -> nn.Module:
        """-> JointModel, or FrozenEncoderModel around `encoders` when given."""
        cfg = DenoiserConfig("other", width=config.get("width", 128), layers=config.get("layers", 4),
                             local_k=config.get("local_k", 8), self_condition=config.get("self_condition", False),
                             set_loss=config.get("set_loss", False))
        return with_encoders(Denoiser(cfg), encoders)

    def loss(self, model, batch, generator):
        enc = encode_for_training(model, batch)
        values, groups, exists = slot_targets(batch["joints"], batch["groups"], batch["joint_count"], generator)
        noise = torch.randn(values.shape, generator=generator)
        values, groups, exists = pair_slots(values, groups, exists, noise)
        t = self.schedule.sample_timesteps(len(values), generator)
        x_t = self.schedule.add_noise(values, t, noise)
        x0_prev = self_condition_estimate(self.schedule, model.head, x_t, t, enc, generator)
        v, logits = model.head(x_t, t, enc, x0_prev=x0_prev)
        if not model.head.config.set_loss:
            return other_loss(v, logits, self.schedule.v_target(values, t, noise), groups, exists)
        return set_loss(self.schedule.x0_from_v(x_t, t, v), logits, values, groups, exists)

    def predict(self, model, enc: Encoded, steps: int, generator=None) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """-> per row (positions (K, 3) canonical, group index (K,) into SECONDARY_GROUPS), the
        expected-IoU consensus of CONSENSUS_SAMPLES sampled sets (drive_core.rigging.consensus)."""
        r = CONSENSUS_SAMPLES
        b = enc.points.shape[0]
        x, logits = sample_joints(self.schedule, model.head, repeat_encoded(enc, r), (b * r, SLOTS, 4), steps,
                                  generator)
        x = x.reshape(b, r, SLOTS, 4)
        groups = logits.argmax(-1).reshape(b, r, SLOTS)  # the group logits of the final step
        return [consensus_joints(to_canonical(x[i, ..., :3]), groups[i], x[i, ..., 3] > 0, enc.points[i],
                                 CONSENSUS_MERGE, SURFACE_GAP, len(SECONDARY_GROUPS)) for i in range(b)]

    def validate(self, model, batch) -> dict:
        enc = encode_batch(model.encoders, batch)
        preds = self.predict(model, enc, self.steps, torch.Generator().manual_seed(0))
        out = {"cd_j2j": [], "iou": [], "count_error": [], "group_accuracy": []}
        for i, (pos, grp) in enumerate(preds):
            n = int(batch["joint_count"][i])
            ref = batch["joints"][i, BODY_COUNT:n].numpy()
            cd, iou = _joint_scores(pos.numpy(), ref)
            out["cd_j2j"].append(cd)
            out["iou"].append(iou)
            out["count_error"].append(abs(len(pos) - len(ref)))
            if len(pos) and len(ref):
                m, r = match_joints(pos.numpy(), ref, JOINT_TOLERANCE)
                if len(m):
                    ref_groups = batch["groups"][i, BODY_COUNT + r].numpy() - 1
                    out["group_accuracy"].append(float((grp.numpy()[m] == ref_groups).mean()))
        return out


class OtherRegressionStage(OtherStage):
    """The regression baseline for the secondary joints: the same encoders and blocks, SLOTS
    queries regressed to (x, y, z, e) and group logits in one pass, each training step pairing
    the slot targets with the predictions by a minimum-cost matching (a set regressor, DETR-style).
    Prediction merges and filters the slots like GSDiff's (`slots_to_joints`), from one pass."""

    name = "other_regression"
    #: Slots that must merge for a joint (chosen on the validation split for the shipped baseline).
    min_support = 1

    def build(self, config: dict, encoders: Encoders | None = None) -> nn.Module:
        """-> JointModel, or FrozenEncoderModel around `encoders` (see RegressionStage.build)."""
        cfg = DenoiserConfig("other", width=config.get("width", 128), layers=config.get("layers", 4), local_k=0)
        return with_encoders(Regressor(cfg), encoders)

    def loss(self, model, batch, generator):
        enc = encode_for_training(model, batch)
        values, groups, exists = slot_targets(batch["joints"], batch["groups"], batch["joint_count"], generator)
        pred, logits = model.head(enc)
        values, groups, exists = pair_slots(values, groups, exists, pred.detach())
        return other_loss(pred, logits, values, groups, exists)

    def predict(self, model, enc: Encoded, steps: int = 0, generator=None) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """-> per row (positions (K, 3) canonical, group index (K,) into SECONDARY_GROUPS)."""
        x, logits = model.head(enc)
        return slots_to_joints(x, logits.argmax(-1), enc.points, self.min_support)
