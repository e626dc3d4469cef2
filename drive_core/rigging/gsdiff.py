"""GSDiff: the joint denoiser (a set transformer conditioned on points and views) and the
direct-regression baseline built from the same parts.

Coordinates: joints are denoised in a standardised space, `z = (x − center) / scale`, held by
the model as buffers. For the body, center and scale are each joint's mean and spread over the
training set (`JointFrame.from_joints`), so z measures how this character departs from the
average one; the noise then covers the real variation instead of drowning it (with one shared
normalisation the body joints vary by a few hundredths while the noise spans ±1). For the
other model, whose slots have no identity, center = (0, 0.5, 0) and scale = 0.5 for every slot:
a character of height 1 spans about [−1, 1].

Two uses (`kind`):
* **body**: 25 tokens, one per BODY_JOINTS entry, each with a learned identity embedding; a
  token's value is its position (3,).
* **other**: SLOTS tokens with no identity (the set is permutation-equivariant), by
  duplicate-and-merge: every slot holds a secondary joint, the character's n joints each once
  and the SLOTS − n remaining slots copies of random ones; prediction clusters the nearby slots of
  many samples into joints and keeps those the samples agree on (drive_core.rigging.consensus),
  so the count comes out of the geometry. A token's value is
  (x, y, z, e): e = +1 when the character has secondary joints at all, −1 (every slot parked on
  the head) when it has none. Which slot learns which joint is set by optimal transport
  (`pair_slots`): each training step assigns the targets to the noise samples by a
  minimum-cost matching, so a slot heads for a joint near where its noise started and the
  denoiser never has to guess among identical copies. (A first design marked the copies e = −1:
  a copy and its original have the same position, so which one "exists" was a coin flip the
  model could not learn, and whole joints disappeared.) Every slot also gets group logits
  (hair, cloth, accessory).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from drive_core.rigging.features import Encoded, inverse_distance_features, mlp_in_place, view_tokens

CENTER = (0.0, 0.5, 0.0)
BODY_COUNT = 25
SLOTS = 128
SECONDARY_GROUPS = ("hair", "cloth", "accessory")
#: Slots closer than this (canonical units, fraction of the height) merge into one joint: the
#: regression baseline's setting, chosen on the validation split; GSDiff's consensus of several
#: samples clusters at predictors.CONSENSUS_MERGE.
MERGE_DISTANCE = 0.02
GLOBAL_POINT_TOKENS = 64


def to_normalised(x: torch.Tensor) -> torch.Tensor:
    return (x - x.new_tensor(CENTER)) * 2.0


def to_canonical(z: torch.Tensor) -> torch.Tensor:
    return z * 0.5 + z.new_tensor(CENTER)


#: Floor of a body joint's spread (canonical units) when standardising.
MIN_SCALE = 0.01


class JointFrame(nn.Module):
    """The standardised joint space: buffers center (J, 3) and scale (J, 3), J = 1 broadcasting
    over slots. to_z(x) = (x − center) / scale, to_canonical(z) = center + scale · z."""

    def __init__(self, joints: int):
        super().__init__()
        fitted = joints > 1  # only per-joint frames are fitted to data and saved with the weights
        self.register_buffer("center", torch.tensor(CENTER).repeat(joints, 1), persistent=fitted)
        self.register_buffer("scale", torch.full((joints, 3), 0.5), persistent=fitted)

    def set_from_joints(self, joints: torch.Tensor, present: torch.Tensor) -> None:
        """joints (S, J, 3) canonical training joints, present (S, J) bool: per-joint mean and std."""
        w = present.float()[..., None]
        n = w.sum(0).clamp_min(1.0)
        mean = (joints * w).sum(0) / n
        std = (((joints - mean) ** 2 * w).sum(0) / n).sqrt()
        self.center.copy_(mean)
        self.scale.copy_(std.clamp_min(MIN_SCALE))

    def to_z(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.center) / self.scale

    def to_canonical(self, z: torch.Tensor) -> torch.Tensor:
        return self.center + self.scale * z


def fourier(x: torch.Tensor, bands: int = 6) -> torch.Tensor:
    """x (..., D) -> (..., D·2·bands) sin/cos features at octave frequencies."""
    freqs = (2.0 ** torch.arange(bands, dtype=x.dtype, device=x.device)) * math.pi
    xf = x.unsqueeze(-1) * freqs
    return torch.cat([xf.sin(), xf.cos()], dim=-1).flatten(-2)


def timestep_embedding(t: torch.Tensor, dim: int) -> torch.Tensor:
    """t (B,) -> (B, dim) sinusoidal embedding."""
    half = dim // 2
    freqs = torch.exp(-math.log(10000.0) * torch.arange(half, dtype=torch.float32) / half)
    a = t.float()[:, None] * freqs[None]
    return torch.cat([a.sin(), a.cos()], dim=-1)


@dataclass(frozen=True)
class DenoiserConfig:
    kind: str = "body"            # body | other
    width: int = 128
    layers: int = 4
    heads: int = 4
    local_k: int = 8              # eq. 2's k; 0 turns the local condition off (an ablation)
    feature_channels: int = 96    # the encoders' channel count
    self_condition: bool = False  # each joint also sees the previous step's x_0 estimate (see Denoiser)
    set_loss: bool = False        # other model's training loss: x_0 estimate vs targets paired with it

    def as_dict(self) -> dict:
        return asdict(self)


class Block(nn.Module):
    """Pre-norm self-attention, then cross-attention to the condition tokens, then an MLP."""

    def __init__(self, width: int, heads: int):
        super().__init__()
        self.n1, self.n2, self.n3 = nn.LayerNorm(width), nn.LayerNorm(width), nn.LayerNorm(width)
        self.self_attn = nn.MultiheadAttention(width, heads, batch_first=True)
        self.cross_attn = nn.MultiheadAttention(width, heads, batch_first=True)
        self.mlp = nn.Sequential(nn.Linear(width, 4 * width), nn.GELU(), nn.Linear(4 * width, width))

    def forward(self, h: torch.Tensor, memory: torch.Tensor) -> torch.Tensor:
        """h (B·R, J, W) tokens of R samples per character, memory (B, M, W) one per character
        (R = 1 in training): the cross-attention takes each character's R·J tokens as one query
        set, so its keys and values are projected once per character, not once per sample."""
        h = h + attention(self.self_attn, self.n1(h))
        q = self.n2(h).reshape(memory.shape[0], -1, h.shape[-1])
        h = h + attention(self.cross_attn, q, memory).reshape(h.shape)
        return h + mlp_in_place(self.mlp, self.n3(h))


def attention(layer: nn.MultiheadAttention, x: torch.Tensor, memory: torch.Tensor | None = None) -> torch.Tensor:
    """`layer(x, memory, memory)[0]` (memory None: x itself), batch first, no masks or dropout, up to
    float rounding: x (B, N, W), memory (B, M, W) -> (B, N, W). The weights are the layer's; the
    attention itself is one fused scaled_dot_product_attention (faster on a CPU than the layer's
    own self-attention path)."""
    b, n, w = x.shape
    heads = layer.num_heads
    if memory is None:
        q, k, v = F.linear(x, layer.in_proj_weight, layer.in_proj_bias).reshape(b, n, 3, heads, -1).permute(2, 0, 3, 1, 4)
    else:
        w_q, w_kv = layer.in_proj_weight.split([w, 2 * w])
        b_q, b_kv = layer.in_proj_bias.split([w, 2 * w])
        q = F.linear(x, w_q, b_q).reshape(b, n, heads, -1).transpose(1, 2)
        k, v = F.linear(memory, w_kv, b_kv).reshape(b, memory.shape[1], 2, heads, -1).permute(2, 0, 3, 1, 4)
    out = F.scaled_dot_product_attention(q, k, v)
    return layer.out_proj(out.transpose(1, 2).reshape(b, n, w))


class ConditionTokens(nn.Module):
    """The cross-attention memory: view tokens plus global point tokens (the first
    GLOBAL_POINT_TOKENS sampled points, a coarse farthest-point sample, and the pooled feature)."""

    def __init__(self, feature_channels: int, width: int):
        super().__init__()
        self.view_embedding = nn.Parameter(torch.zeros(4, feature_channels))
        self.view_proj = nn.Linear(feature_channels, width)
        self.point_proj = nn.Linear(feature_channels + 36, width)
        self.global_proj = nn.Linear(feature_channels, width)

    def forward(self, enc: Encoded) -> torch.Tensor:
        views = self.view_proj(view_tokens(enc.view_maps, self.view_embedding))
        n = min(GLOBAL_POINT_TOKENS, enc.points.shape[1])
        pts = self.point_proj(torch.cat([enc.point_features[:, :n], fourier(to_normalised(enc.points[:, :n]))], -1))
        return torch.cat([views, pts, self.global_proj(enc.point_global)[:, None]], dim=1)


class Denoiser(nn.Module):
    """forward(x_t (B·R, J, D), t (B·R,), enc: Encoded of B characters, memory=None, x0_prev=None)
    -> v prediction (B·R, J, D) (see drive_core.rigging.diffusion) [and group logits (B·R, J, 3)
    for kind="other"]. R samples of each character (rows b·R .. b·R + R − 1, R = 1 in training)
    share its encoding: the condition tokens and the point lookups are built once per character.

    With config.self_condition each token's input also holds x0_prev (B, J, D), the x_0 estimate
    of the previous sampling step (zeros at the first step and, half the time, in training), as
    in Chen et al.'s self-conditioning: a slot then refines where the last step put it instead
    of re-deriving it from x_t alone (`joint_stages.self_condition_estimate` trains it)."""

    def __init__(self, config: DenoiserConfig):
        super().__init__()
        self.config = config
        w = config.width
        self.value_dim = 3 if config.kind == "body" else 4
        inputs = self.value_dim * (2 if config.self_condition else 1) + 36
        self.embed = nn.Sequential(nn.Linear(inputs, w), nn.GELU(), nn.Linear(w, w))
        self.local = nn.Linear(config.feature_channels, w) if config.local_k > 0 else None
        self.time = nn.Sequential(nn.Linear(w, w), nn.GELU(), nn.Linear(w, w))
        self.identity = nn.Parameter(torch.randn(BODY_COUNT, w) * 0.02) if config.kind == "body" else None
        self.frame = JointFrame(BODY_COUNT if config.kind == "body" else 1)
        self.condition = ConditionTokens(config.feature_channels, w)
        self.blocks = nn.ModuleList(Block(w, config.heads) for _ in range(config.layers))
        self.out_norm = nn.LayerNorm(w)
        self.out = nn.Linear(w, self.value_dim)
        nn.init.zeros_(self.out.weight)  # v = 0 at the start: x0 = √ᾱ·x_t, the input passed through
        nn.init.zeros_(self.out.bias)
        self.groups = nn.Linear(w, len(SECONDARY_GROUPS)) if config.kind == "other" else None

    def memory(self, enc: Encoded) -> torch.Tensor:
        return self.condition(enc)

    def forward(self, x_t: torch.Tensor, t: torch.Tensor, enc: Encoded, memory: torch.Tensor | None = None,
                x0_prev: torch.Tensor | None = None):
        memory = self.memory(enc) if memory is None else memory
        position = self.frame.to_canonical(x_t[..., :3])  # where each noisy joint currently is
        values = [x_t]
        if self.config.self_condition:
            values.append(torch.zeros_like(x_t) if x0_prev is None else x0_prev)
        h = self.embed(torch.cat([*values, fourier(to_normalised(position).clamp(-3, 3))], dim=-1))
        if self.local is not None:
            per_character = position.reshape(enc.points.shape[0], -1, 3)
            h = h + self.local(inverse_distance_features(per_character, enc.points, enc.point_features,
                                                         self.config.local_k)).reshape(h.shape)
        h = h + self.time(timestep_embedding(t, self.config.width))[:, None]
        if self.identity is not None:
            h = h + self.identity[None]
        for block in self.blocks:
            h = block(h, memory)
        h = self.out_norm(h)
        v = self.out(h)
        if self.groups is None:
            return v
        return v, self.groups(h)


class Regressor(nn.Module):
    """The paper's 'w/o diffusion' ablation: the same encoders and transformer blocks, learned
    queries regressed straight to joints in the same standardised space (self.frame) as GSDiff.

    * kind "body": 25 queries; forward(enc) -> (B, 25, 3).
    * kind "other": SLOTS queries, each (x, y, z, e) as in GSDiff's other model plus group logits;
      forward(enc) -> ((B, SLOTS, 4), (B, SLOTS, 3)). Training pairs the slot targets with the
      predictions by a minimum-cost matching (`pair_slots`), as a set regressor must.
    """

    def __init__(self, config: DenoiserConfig):
        super().__init__()
        self.config = config
        w = config.width
        body = config.kind == "body"
        self.queries = nn.Parameter(torch.randn(BODY_COUNT if body else SLOTS, w) * 0.02)
        self.condition = ConditionTokens(config.feature_channels, w)
        self.blocks = nn.ModuleList(Block(w, config.heads) for _ in range(config.layers))
        self.out = nn.Sequential(nn.LayerNorm(w), nn.Linear(w, 3 if body else 4))
        self.groups = None if body else nn.Sequential(nn.LayerNorm(w), nn.Linear(w, len(SECONDARY_GROUPS)))
        self.frame = JointFrame(BODY_COUNT if body else 1)

    def forward(self, enc: Encoded):
        memory = self.condition(enc)
        h = self.queries[None].expand(enc.points.shape[0], -1, -1)
        for block in self.blocks:
            h = block(h, memory)
        if self.groups is None:
            return self.out(h)
        return self.out(h), self.groups(h)


def body_loss(pred: torch.Tensor, target: torch.Tensor, present: torch.Tensor) -> torch.Tensor:
    """pred, target (B, 25, 3) (v for GSDiff, standardised joints for the regressor); present
    (B, 25) bool -> masked L1-like loss."""
    err = F.smooth_l1_loss(pred, target, beta=0.02, reduction="none").sum(-1)
    return (err * present).sum() / present.sum().clamp_min(1)


def secondary_counts(groups: torch.Tensor, counts: torch.Tensor) -> torch.Tensor:
    """(B,) secondary joints of each packed row: those of [25, counts) outside group body (a
    real rig's fingers and twist bones come after them, drive_core.training.trainset)."""
    index = torch.arange(groups.shape[1])
    used = (index[None] >= BODY_COUNT) & (index[None] < counts[:, None].long())
    return (used & (groups.long() != 0)).sum(dim=1)


def slot_targets(joints: torch.Tensor, groups: torch.Tensor, counts: torch.Tensor,
                 generator: torch.Generator | None = None, fallback: torch.Tensor | None = None):
    """Fill SLOTS slots from each row's secondary joints.

    joints (B, J, 3) canonical rows whose secondary joints follow the 25 body joints
    (`secondary_counts` of them); groups (B, J) group
    indices into drive_core.skeleton.GROUPS; fallback (B, 3) where empty rows park their slots.
    Returns values (B, SLOTS, 4) normalised (x, y, z, e), group targets (B, SLOTS) in 0..2 and
    exists (B, SLOTS) bool (a slot that holds a joint, copies included). Each real joint holds
    one slot, the others copy random real joints; the slot order is random."""
    b = joints.shape[0]
    values = torch.zeros(b, SLOTS, 4)
    target_groups = torch.zeros(b, SLOTS, dtype=torch.long)
    exists = torch.zeros(b, SLOTS, dtype=torch.bool)
    secondary = secondary_counts(groups, counts)
    for i in range(b):
        n = int(min(int(secondary[i]), SLOTS))
        perm = torch.randperm(SLOTS, generator=generator)
        if n > 0:
            src = torch.arange(BODY_COUNT, BODY_COUNT + n)
            pad = src[torch.randint(0, n, (SLOTS - n,), generator=generator)]
            order = torch.cat([src, pad])[perm]
            values[i, :, :3] = to_normalised(joints[i, order])
            target_groups[i] = (groups[i, order].long() - 1).clamp(0, 2)
            exists[i] = True
        else:
            park = fallback[i] if fallback is not None else joints[i, 5]
            values[i, :, :3] = to_normalised(park)[None]
    values[..., 3] = exists.float() * 2 - 1
    return values, target_groups, exists


def pair_slots(values: torch.Tensor, groups: torch.Tensor, exists: torch.Tensor, reference: torch.Tensor):
    """Reorder each row's slot targets (values (B, S, 4), groups (B, S), exists (B, S)) so that
    slot k's target is the one matched to reference[:, k] (B, S, >=3) by a minimum total squared
    distance (Hungarian, on positions): GSDiff matches the noise, the regressor its predictions.
    Returns the reordered (values, groups, exists)."""
    from scipy.optimize import linear_sum_assignment

    out_v, out_g, out_e = values.clone(), groups.clone(), exists.clone()
    for i in range(values.shape[0]):
        cost = torch.cdist(reference[i, :, :3].double(), values[i, :, :3].double()).pow(2).numpy()
        rows, cols = linear_sum_assignment(cost)
        order = torch.from_numpy(cols[np.argsort(rows)])
        out_v[i], out_g[i], out_e[i] = values[i, order], groups[i, order], exists[i, order]
    return out_v, out_g, out_e


def other_loss(pred, logits, values, target_groups, exists) -> torch.Tensor:
    """pred, values (B, SLOTS, 4): predicted and true v. Position loss on every slot, existence
    loss, group CE on the slots that hold joints."""
    pos = F.smooth_l1_loss(pred[..., :3], values[..., :3], beta=0.02, reduction="none").sum(-1)
    loss = pos.mean()
    loss = loss + F.smooth_l1_loss(pred[..., 3], values[..., 3], beta=0.1)
    if exists.any():
        loss = loss + 0.1 * F.cross_entropy(logits[exists], target_groups[exists])
    return loss


def set_loss(x0, logits, values, target_groups, exists) -> torch.Tensor:
    """x0 (B, SLOTS, 4) the denoiser's x_0 estimate, logits (B, SLOTS, 3); the slot targets as
    `other_loss` takes them, in any order. The targets are re-paired with the estimate by a
    minimum-cost matching (`pair_slots`) before `other_loss`: a slot is scored against the joint
    it is heading for, as the regressor's are, not the one its noise was paired with."""
    values, target_groups, exists = pair_slots(values, target_groups, exists, x0.detach())
    return other_loss(x0, logits, values, target_groups, exists)


def merge_slots(positions: torch.Tensor, groups: torch.Tensor, distance: float = MERGE_DISTANCE,
                min_support: int = 1):
    """positions (K, 3) canonical, groups (K,) -> merged (K', 3), (K',): slots closer than
    `distance` to a cluster's first slot (greedily from the first) become their mean, with that
    slot's group; clusters of fewer than `min_support` slots are dropped."""
    keep_pos, keep_grp = [], []
    used = torch.zeros(len(positions), dtype=torch.bool)
    for i in range(len(positions)):
        if used[i]:
            continue
        close = ((positions - positions[i]).norm(dim=-1) < distance) & ~used
        used |= close
        if int(close.sum()) >= min_support:
            keep_pos.append(positions[close].mean(dim=0))
            keep_grp.append(groups[i])
    if not keep_pos:
        return positions.new_zeros(0, 3), groups.new_zeros(0)
    return torch.stack(keep_pos), torch.stack(keep_grp)