"""Training stages that predict joints: GSDiff body, GSDiff other, and the regression baseline.

Each stage trains its own encoders with its head, or keeps another run's frozen (`drive train
--encoder`: `takes_encoder`). A stage is its predictor (drive_core.rigging.predictors: build,
predict) plus loss(model, batch, generator) -> loss tensor and validate(model, batch) -> dict of per-row
metric lists (see drive_core.training.loop).
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from drive_core.metrics import JOINT_TOLERANCE, chamfer_distance, match_joints
from drive_core.rigging.diffusion import NoiseSchedule
from drive_core.rigging.features import Encoded, FrozenEncoderModel
from drive_core.rigging.gsdiff import (BODY_COUNT, Denoiser, body_loss, other_loss, pair_slots, secondary_counts,
                                       set_loss, slot_targets)
from drive_core.rigging.predictors import (BodyPredictor, OtherPredictor, OtherRegressionPredictor, RegressionPredictor,
                                           encode_batch, repeat_encoded, x0_estimate)

#: Noisy copies of each character per training step: the encoders run once, the denoiser R times.
NOISE_REPEATS = 2


def encode_for_training(model: nn.Module, batch: dict) -> Encoded:
    """The batch through the model's encoders, without gradients when they are frozen."""
    if isinstance(model, FrozenEncoderModel):
        with torch.no_grad():
            return encode_batch(model.encoders, batch)
    return encode_batch(model.encoders, batch)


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


def _joint_scores(pred: np.ndarray, ref: np.ndarray) -> tuple[float, float]:
    """Canonical (height 1) joints -> (CD-J2J, IoU at JOINT_TOLERANCE)."""
    if len(pred) == 0 or len(ref) == 0:
        return (float("nan") if len(pred) == len(ref) else 1.0), (1.0 if len(pred) == len(ref) else 0.0)
    matched, _ = match_joints(pred, ref, JOINT_TOLERANCE)
    return chamfer_distance(pred, ref), 2.0 * len(matched) / (len(pred) + len(ref))


class BodyStage(BodyPredictor):
    """GSDiff over the 25 body joints. Like OtherStage it trains its own encoders or keeps
    another run's frozen (`--encoder`)."""

    metric = "iou"

    def __init__(self, local_k: int = 8, steps: int = 4):  # validation steps (BODY_SAMPLES: 4 is best)
        super().__init__(local_k)
        self.steps = steps

    def prepare(self, model: nn.Module, arrays: dict, rows: np.ndarray) -> None:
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


class RegressionStage(RegressionPredictor, BodyStage):
    """The baseline: the same encoders and blocks, body joints regressed in one pass."""

    def loss(self, model, batch, generator):
        enc = encode_for_training(model, batch)
        loss = body_loss(model.head(enc), model.head.frame.to_z(batch["joints"][:, :BODY_COUNT]),
                         batch["body_present"])
        return loss


class OtherStage(OtherPredictor):
    """GSDiff over the secondary (hair, cloth, accessory) joints with an existence channel.

    It trains its own encoders, or (`drive train --encoder RUN.pt`) keeps another run's frozen:
    on the regression baseline's, GSDiff and the baseline differ only in their heads."""

    metric = "iou"

    def __init__(self, steps: int = 4):
        super().__init__()
        self.steps = steps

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

    def validate(self, model, batch) -> dict:
        enc = encode_batch(model.encoders, batch)
        preds = self.predict(model, enc, self.steps, torch.Generator().manual_seed(0))
        out = {"cd_j2j": [], "iou": [], "count_error": [], "group_accuracy": []}
        secondary = secondary_counts(batch["groups"], batch["joint_count"])
        for i, (pos, grp) in enumerate(preds):
            n = BODY_COUNT + int(secondary[i])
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


class OtherRegressionStage(OtherRegressionPredictor, OtherStage):
    """The regression baseline for the secondary joints, trained as a set regressor: each step
    pairs the slot targets with the predictions by a minimum-cost matching (DETR-style)."""

    def loss(self, model, batch, generator):
        enc = encode_for_training(model, batch)
        values, groups, exists = slot_targets(batch["joints"], batch["groups"], batch["joint_count"], generator)
        pred, logits = model.head(enc)
        values, groups, exists = pair_slots(values, groups, exists, pred.detach())
        return other_loss(pred, logits, values, groups, exists)
