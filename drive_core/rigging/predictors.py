"""The trained stages as the rigger runs them: each predictor builds its network from a
checkpoint's model config and predicts from encoded inputs. Training (drive_core.training.stages)
subclasses these with the losses and validation; inference never imports training.

Body and secondary joints are GSDiff heads (DDIM sampling, `sample_joints`) or their regression
baselines; BoneFlow predicts a per-point flow and PartNet a per-point part; the skinning and orientation predictors only build
their networks (drive_core.rigging.skinning and drive_core.rigging.orientation run them).
"""

from __future__ import annotations

import torch
from torch import nn

from drive_core.rigging.boneflow import BoneFlowNet
from drive_core.rigging.consensus import consensus_joints
from drive_core.rigging.diffusion import Known, NoiseSchedule
from drive_core.rigging.features import Encoded, Encoders, FrozenEncoderModel
from drive_core.rigging.gsdiff import (BODY_COUNT, MERGE_DISTANCE, SECONDARY_GROUPS, SLOTS, Denoiser, DenoiserConfig,
                                       Regressor, merge_slots, to_canonical, to_normalised)
from drive_core.rigging.orientation import OrientationNet
from drive_core.rigging.parts import PartNet
from drive_core.rigging.skinning import K_CANDIDATES, SkinNet

#: Secondary joints farther than this (canonical units) from every sampled point are dropped.
SURFACE_GAP = 0.02
#: The secondary model draws CONSENSUS_SAMPLES sets per character and keeps the joints that
#: maximise the expected IoU over them (drive_core.rigging.consensus; clusters of slots within
#: CONSENSUS_MERGE). These and DEFAULT_STEPS["other"] were chosen on all 200 validation characters
#: for the shipped model (docs/results.md): secondary IoU 0.528 with
#: 48 samples at 4 steps, 0.524 with 32 at 4, 0.516 with 32 at 3 (on the 20 validation characters
#: of data/tpose240: 0.523 with 48 at 4, 0.503 with 32 at 4). The other joints of a 100k rig take
#: 1.4 s of one core (bench/rig.py --threads 1). Training validation samples as many.
CONSENSUS_SAMPLES, CONSENSUS_MERGE = 24, 0.025
#: The body model's answer is the mean of BODY_SAMPLES sampled skeletons (one batch): on all 200
#: validation characters the shipped model scores body IoU 0.9856 / CD 0.82% with 8 samples at
#: 4 steps, 0.9850 at 10, 0.9816 / 0.85% with one sample at 2 steps, 0.9760
#: with one at 4; the median of 8 is no better than their mean (0.9834).
BODY_SAMPLES = 8


def encode_batch(encoders: Encoders, batch: dict) -> Encoded:
    return encoders(batch["points"], batch["colors"], batch["views"], batch["uv"])


def x0_estimate(schedule: NoiseSchedule, head: Denoiser, x_t: torch.Tensor, t: torch.Tensor, enc: Encoded,
                memory: torch.Tensor | None = None, x0_prev: torch.Tensor | None = None):
    """The head's x_0 estimate at (x_t, t) -> (x_0 like x_t, group logits or None (body head))."""
    out = head(x_t, t, enc, memory, x0_prev)
    v, logits = out if isinstance(out, tuple) else (out, None)
    return schedule.x0_from_v(x_t, t, v), logits


def sample_joints(schedule: NoiseSchedule, head: Denoiser, enc: Encoded, shape: tuple[int, ...], steps: int,
                  generator: torch.Generator | None = None,
                  known: Known | None = None) -> tuple[torch.Tensor, torch.Tensor | None]:
    """DDIM sampling with `head` (each step's x_0 estimate fed to the next when the head is
    self-conditioned, with the `known` tokens at their values) -> (x_0 (shape), the last step's
    group logits or None). enc: B characters, shape[0] = B·R (R samples of each, rows of a
    character together). known: tokens given in z space (inpainting, see diffusion.Known)."""
    memory = head.memory(enc)
    last = {"x0": None, "logits": None}

    def denoise(x, t):
        x0, last["logits"] = x0_estimate(schedule, head, x, t, enc, memory, last["x0"])
        last["x0"] = x0 if known is None else known.apply(x0, known.values)
        return x0

    return schedule.sample(denoise, shape, steps, generator, known), last["logits"]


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


class BodyPredictor:
    """GSDiff over the 25 body joints: the mean of BODY_SAMPLES DDIM samples."""

    name = "body"
    takes_encoder = True

    def __init__(self, local_k: int = 8):
        self.local_k = local_k
        self.schedule = NoiseSchedule()

    def build(self, config: dict, encoders: Encoders | None = None) -> nn.Module:
        """-> JointModel, or FrozenEncoderModel around `encoders` when given."""
        cfg = DenoiserConfig("body", width=config.get("width", 128), layers=config.get("layers", 4),
                             local_k=config.get("local_k", self.local_k),
                             self_condition=config.get("self_condition", False))
        return with_encoders(Denoiser(cfg), encoders)

    def predict(self, model, enc: Encoded, steps: int, generator=None) -> torch.Tensor:
        """-> (B, 25, 3) canonical body joints, the mean of BODY_SAMPLES samples."""
        b, r = enc.points.shape[0], BODY_SAMPLES
        z, _ = sample_joints(self.schedule, model.head, enc, (b * r, BODY_COUNT, 3), steps, generator)
        return model.head.frame.to_canonical(z).reshape(b, r, BODY_COUNT, 3).mean(dim=1)


class RegressionPredictor(BodyPredictor):
    """The baseline: the same encoders and blocks, body joints regressed in one pass."""

    name = "regression"

    def build(self, config: dict, encoders: Encoders | None = None) -> nn.Module:
        """-> JointModel, or FrozenEncoderModel around `encoders`."""
        cfg = DenoiserConfig("body", width=config.get("width", 128), layers=config.get("layers", 4), local_k=0)
        return with_encoders(Regressor(cfg), encoders)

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


class OtherPredictor:
    """GSDiff over the secondary (hair, cloth, accessory) joints with an existence channel: the
    expected-IoU consensus of CONSENSUS_SAMPLES sampled sets."""

    name = "other"
    takes_encoder = True

    def __init__(self):
        self.schedule = NoiseSchedule()

    def build(self, config: dict, encoders: Encoders | None = None) -> nn.Module:
        """-> JointModel, or FrozenEncoderModel around `encoders` when given."""
        cfg = DenoiserConfig("other", width=config.get("width", 128), layers=config.get("layers", 4),
                             local_k=config.get("local_k", 8), self_condition=config.get("self_condition", False),
                             set_loss=config.get("set_loss", False))
        return with_encoders(Denoiser(cfg), encoders)

    def sample(self, model, enc: Encoded, steps: int, generator=None, fixed: torch.Tensor | None = None,
               mode: str = "replace") -> tuple[torch.Tensor, torch.Tensor]:
        """CONSENSUS_SAMPLES sampled slot sets per row -> (slots (B, R, SLOTS, 4) normalised
        (x, y, z, e), group indices (B, R, SLOTS) into SECONDARY_GROUPS, the final step's).

        fixed: (F, 3) canonical joints every row's sets must hold (inpainting, batch of one): the
        first F slots are given them (existence on) and the rest are sampled around them, by
        `mode` ("replace" or "x0", see diffusion.Known)."""
        r = CONSENSUS_SAMPLES
        b = enc.points.shape[0]
        shape = (b * r, SLOTS, 4)
        known = None
        if fixed is not None and len(fixed):
            if b != 1 or len(fixed) > SLOTS:
                raise ValueError(f"inpainting takes one character and at most {SLOTS} joints")
            values = torch.zeros(shape)
            values[:, :len(fixed), :3] = to_normalised(fixed.to(values.dtype))
            values[:, :len(fixed), 3] = 1.0
            mask = torch.zeros(shape[:2], dtype=torch.bool)
            mask[:, :len(fixed)] = True
            known = Known(mask, values, mode)
        x, logits = sample_joints(self.schedule, model.head, enc, shape, steps, generator, known)
        return x.reshape(b, r, SLOTS, 4), logits.argmax(-1).reshape(b, r, SLOTS)

    def predict(self, model, enc: Encoded, steps: int, generator=None) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """-> per row (positions (K, 3) canonical, group index (K,) into SECONDARY_GROUPS), the
        expected-IoU consensus of CONSENSUS_SAMPLES sampled sets (drive_core.rigging.consensus)."""
        x, groups = self.sample(model, enc, steps, generator)
        return [consensus_joints(to_canonical(x[i, ..., :3]), groups[i], x[i, ..., 3] > 0, enc.points[i],
                                 CONSENSUS_MERGE, SURFACE_GAP, len(SECONDARY_GROUPS)) for i in range(x.shape[0])]


class OtherRegressionPredictor(OtherPredictor):
    """The regression baseline for the secondary joints: SLOTS queries regressed to (x, y, z, e)
    and group logits in one pass, merged and filtered like GSDiff's slots (`slots_to_joints`)."""

    name = "other_regression"
    #: Slots that must merge for a joint (chosen on the validation split for the shipped baseline).
    min_support = 1

    def build(self, config: dict, encoders: Encoders | None = None) -> nn.Module:
        """-> JointModel, or FrozenEncoderModel around `encoders`."""
        cfg = DenoiserConfig("other", width=config.get("width", 128), layers=config.get("layers", 4), local_k=0)
        return with_encoders(Regressor(cfg), encoders)

    def predict(self, model, enc: Encoded, steps: int = 0, generator=None) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """-> per row (positions (K, 3) canonical, group index (K,) into SECONDARY_GROUPS)."""
        x, logits = model.head(enc)
        return slots_to_joints(x, logits.argmax(-1), enc.points, self.min_support)


class BoneFlowPredictor:
    """BoneFlow: a per-point flow head on another stage's frozen encoders."""

    name = "boneflow"
    needs_encoder = True

    def build(self, config: dict, encoders: Encoders) -> FrozenEncoderModel:
        """config: {"hidden": width of the head's MLP (128)}; encoders: frozen here."""
        return FrozenEncoderModel(encoders, BoneFlowNet(encoders.channels, config.get("hidden", 128)))

    def predict_flow(self, model: FrozenEncoderModel, enc: Encoded) -> torch.Tensor:
        """-> (B, P, 3) canonical flow at enc.points."""
        return model.head(enc)


class SkinPredictor:
    """SkinNet on another stage's frozen encoders (run by drive_core.rigging.skinning.skin_points)."""

    name = "skin"
    needs_encoder = True

    def build(self, config: dict, encoders: Encoders) -> FrozenEncoderModel:
        head = SkinNet(encoders.channels, width=config.get("width", 64), hidden=config.get("hidden", 32),
                       k=config.get("k", K_CANDIDATES))
        return FrozenEncoderModel(encoders, head)


class PartPredictor:
    """PartNet on another stage's frozen encoders: the part (GROUPS) of any points."""

    name = "parts"
    needs_encoder = True

    def build(self, config: dict, encoders: Encoders) -> FrozenEncoderModel:
        """config: {"hidden": width of the head's MLP (64)}; encoders: frozen here."""
        return FrozenEncoderModel(encoders, PartNet(encoders.channels, hidden=config.get("hidden", 64)))

    def predict_labels(self, model: FrozenEncoderModel, enc: Encoded, points: torch.Tensor,
                       uv: torch.Tensor) -> torch.Tensor:
        """One character: points (Q, 3) canonical, uv (V, Q, 2) -> (Q,) long into GROUPS."""
        return model.head.labels(enc, points, uv)


class OrientationPredictor:
    """The up/facing classifier (run by drive_core.rigging.orientation.detect_orientation)."""

    name = "orientation"

    def build(self, config: dict) -> OrientationNet:
        return OrientationNet(tuple(config.get("widths", (64, 128))), config.get("hidden", 128))


def predictor_registry() -> dict:
    """Stage name -> predictor, for every stage a checkpoint can hold."""
    predictors = (BodyPredictor(), OtherPredictor(), RegressionPredictor(), OtherRegressionPredictor(),
                  BoneFlowPredictor(), SkinPredictor(), PartPredictor(), OrientationPredictor())
    return {p.name: p for p in predictors}
