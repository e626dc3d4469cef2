"""Skeleton and skinning metrics (docs/method.md#metrics), defined as RigNet's author's code computes them.

Units. Every distance is divided by the character height H, so figures are fractions of H
(the table of `drive eval` shows them in %). `score_rigs` takes H as an argument; without
one it uses the reference's extent along +Y: max y - min y of its skin points when it has
a skin with points, else of its joints (`character_height`). The predicted rig never sets
the scale, so a prediction cannot improve its score by shrinking.

Skeleton figures (`skeleton_scores`), for predicted joints P (n) and reference joints R (m):

* CD-J2J = (mean_p min_r |p - r| + mean_r min_p |r - p|) / 2 / H.
* CD-J2B = (mean_p dist(p, segments(R)) + mean_r dist(r, segments(P))) / 2 / H, with
  point-to-segment distances in closed form. `segments` of a skeleton are its bones
  (parent head -> child head) plus a zero-length segment at every joint that is in no bone
  (a single-joint skeleton is one point; a lone root of a multi-root skeleton counts too).
* CD-B2B = the symmetric chamfer distance, as CD-J2J, between the two skeletons' bone
  samples (`sample_bones`): every joint once, plus on each bone of length L the
  max(ceil(L / s) - 1, 0) interior points that cut it into equal pieces no longer than
  s = BONE_SAMPLE_STEP * H (0.005 of the height, RigNet's spacing on unit-height
  characters). Nearest neighbours are exact (a k-d tree).
* Matching: one-to-one (Hungarian, scipy.optimize.linear_sum_assignment) between P and R;
  a pair matches when |p - r| < tolerance * H (tolerance defaults to JOINT_TOLERANCE).
  The assignment maximises the number of matched pairs, then minimises their total
  distance (a plain least-total-distance assignment that counts the pairs under tolerance
  afterwards can count fewer, never more). IoU = 2 * matches / (n + m) (Dice-style, as
  RigNet), precision = matches / n, recall = matches / m.
* Empty sets: a ratio whose denominator is 0 is NaN, and a distance is NaN when either
  skeleton is empty. So with an empty reference subset, IoU = precision = 0 if the
  prediction has joints there, recall and the distances are NaN; with both empty every
  figure is NaN. Means over characters skip NaN.

Subsets (`SUBSETS`): "all" joints, "body" (group "body") and "secondary" (every other
group: hair, cloth, accessory). A subset keeps the joints of those groups and re-attaches a
kept joint whose parent was dropped to its nearest kept ancestor (`Skeleton.subset`); its
bones are the parent links that remain.

Skinning figures (`skin_scores`, over all joints only), for predicted dense weights W_hat
(N, J) and reference weights W (N, J) on the same points and the reference's joints:

* W_hat is filtered (`filter_weights`): a weight is dropped (set to 0) when it is below
  SKIN_MIN_WEIGHT (1e-3) or below SKIN_RELATIVE_WEIGHT (0.15) times its row's maximum
  ("below" is strict); rows are then divided by their sums (a row left all zero stays
  zero). The reference is used as stored, unfiltered (RigNet's convention filters the
  prediction only).
* precision = |{(i, j): W_hat_ij > 0 and W_ij > 0}| / |{W_hat_ij > 0}| and
  recall = the same count / |{W_ij > 0}|, counted over all (point, joint) pairs of the
  character (pooled, not averaged per point).
* L1 = mean over points of sum_j |W_hat_ij - W_ij| (between 0 and 2).

Arithmetic is float64 throughout; inputs may be float32. scipy is imported inside the two
functions that use it, because `drive` imports this module (through `drive eval`) at start-up.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from drive_core.errors import DriveValueError
from drive_core.rig import Rig
from drive_core.skeleton import Skeleton

#: Default matching tolerance, as a fraction of the character height: a predicted joint and a
#: reference joint match when they are closer than 0.03 * H (about 5 cm on a 1.6 m character).
JOINT_TOLERANCE = 0.03
#: Spacing of the CD-B2B bone samples, as a fraction of the character height.
BONE_SAMPLE_STEP = 0.005
#: Predicted skin weights below this are dropped before scoring.
SKIN_MIN_WEIGHT = 1e-3
#: Predicted skin weights below this fraction of their row's maximum are dropped before scoring
#: (RigNet uses 0.15; 0.35 on one of its test sets).
SKIN_RELATIVE_WEIGHT = 0.15
#: The joint subsets scored separately.
SUBSETS = ("all", "body", "secondary")


@dataclass(frozen=True)
class SkeletonScores:
    """Skeleton figures for one subset; distances in units of the character height.
    matches: matched joint pairs; pred_joints, ref_joints: joints in the subset."""

    iou: float
    precision: float
    recall: float
    cd_j2j: float
    cd_j2b: float
    cd_b2b: float
    matches: int
    pred_joints: int
    ref_joints: int


@dataclass(frozen=True)
class SkinScores:
    """Skinning figures over all joints; points: number of skinned points compared."""

    precision: float
    recall: float
    l1: float
    points: int


@dataclass(frozen=True)
class RigScores:
    """Every figure for one predicted rig against its reference.

    height: the character height H distances are divided by, in file units; height_source:
    "argument", "reference points" or "reference joints". tolerance: the matching tolerance
    as a fraction of H. skeleton: SUBSETS name -> SkeletonScores. skin: None when skinning
    was not scored, and then skin_note says why (it is "" when skin is set)."""

    height: float
    height_source: str
    tolerance: float
    skeleton: dict[str, SkeletonScores]
    skin: SkinScores | None
    skin_note: str

    def as_dict(self) -> dict:
        """{"height", "height_source", "tolerance", "all", "body", "secondary": {SkeletonScores
        fields}, "skin": {SkinScores fields} or None, "skin_note"}; NaN stays float NaN."""
        out = {"height": self.height, "height_source": self.height_source, "tolerance": self.tolerance}
        out.update({name: asdict(s) for name, s in self.skeleton.items()})
        out["skin"] = None if self.skin is None else asdict(self.skin)
        out["skin_note"] = self.skin_note
        return out


def _points(a: np.ndarray, what: str) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 3:
        raise DriveValueError(f"{what} must be (N, 3), got {a.shape}")
    return a


def _positive(value: float, what: str) -> float:
    value = float(value)
    if not (math.isfinite(value) and value > 0):
        raise DriveValueError(f"{what} must be a positive number, got {value}")
    return value


def pairwise_distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(n, m) Euclidean distances between points a (n, 3) and b (m, 3)."""
    a, b = _points(a, "points"), _points(b, "points")
    return np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)


def point_segment_distances(points: np.ndarray, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """(P, S) distances from points (P, 3) to segments starts (S, 3) -> ends (S, 3), in closed
    form: the foot parameter t = clip((p - a).(b - a) / |b - a|^2, 0, 1), with t = 0 for a
    zero-length segment."""
    p, a, b = _points(points, "points"), _points(starts, "segment starts"), _points(ends, "segment ends")
    ab = b - a
    length2 = (ab ** 2).sum(axis=1)
    ap = p[:, None, :] - a[None, :, :]
    dot = (ap * ab[None, :, :]).sum(axis=2)
    t = np.clip(np.divide(dot, length2, out=np.zeros_like(dot), where=length2 > 0), 0.0, 1.0)
    foot = a[None, :, :] + t[..., None] * ab[None, :, :]
    return np.linalg.norm(p[:, None, :] - foot, axis=2)


def skeleton_segments(skeleton: Skeleton) -> tuple[np.ndarray, np.ndarray]:
    """starts (S, 3), ends (S, 3) float64: one segment per bone (parent -> child head), then a
    zero-length segment for each joint that is in no bone."""
    pos = skeleton.positions.astype(np.float64)
    bones = skeleton.bones()
    lone = np.ones(len(skeleton), dtype=bool)
    lone[bones.ravel()] = False
    starts = np.concatenate([pos[bones[:, 0]], pos[lone]])
    ends = np.concatenate([pos[bones[:, 1]], pos[lone]])
    return starts, ends


def sample_bones(skeleton: Skeleton, step: float) -> np.ndarray:
    """(M, 3) float64 bone samples: every joint once, then for each bone of length L the
    k = max(ceil(L / step) - 1, 0) interior points parent + (i / (k + 1)) * (child - parent),
    i = 1..k, so consecutive samples along a bone are at most `step` apart."""
    step = _positive(step, "bone sample step")
    pos = skeleton.positions.astype(np.float64)
    bones = skeleton.bones()
    head, vec = pos[bones[:, 0]], pos[bones[:, 1]] - pos[bones[:, 0]]
    pieces = np.maximum(np.ceil(np.linalg.norm(vec, axis=1) / step).astype(np.int64), 1)
    interior = pieces - 1
    bone = np.repeat(np.arange(len(bones)), interior)
    first = np.repeat(np.cumsum(interior) - interior, interior)
    i = np.arange(len(bone)) - first + 1
    t = i / pieces[bone]
    return np.concatenate([pos, head[bone] + t[:, None] * vec[bone]])


def _nearest(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """(len(src),) distance from each src point (n, 3) to its nearest dst point (m, 3)."""
    from scipy.spatial import cKDTree

    return cKDTree(dst).query(src, k=1)[0]


def chamfer_distance(a: np.ndarray, b: np.ndarray) -> float:
    """(mean_a min_b |a - b| + mean_b min_a |a - b|) / 2 for points a (n, 3), b (m, 3); both
    non-empty. In the points' units."""
    a, b = _points(a, "points"), _points(b, "points")
    if not (len(a) and len(b)):
        raise DriveValueError("chamfer distance needs two non-empty point sets")
    return float((_nearest(a, b).mean() + _nearest(b, a).mean()) / 2)


def cd_j2j(pred: Skeleton, ref: Skeleton) -> float:
    """CD-J2J in the skeletons' units: chamfer distance between the two joint sets."""
    return chamfer_distance(pred.positions, ref.positions)


def cd_j2b(pred: Skeleton, ref: Skeleton) -> float:
    """CD-J2B in the skeletons' units: mean distance from each skeleton's joints to the other's
    segments (`skeleton_segments`), averaged over the two directions."""
    if not (len(pred) and len(ref)):
        raise DriveValueError("CD-J2B needs two non-empty skeletons")
    there = point_segment_distances(pred.positions, *skeleton_segments(ref)).min(axis=1).mean()
    back = point_segment_distances(ref.positions, *skeleton_segments(pred)).min(axis=1).mean()
    return float((there + back) / 2)


def cd_b2b(pred: Skeleton, ref: Skeleton, step: float) -> float:
    """CD-B2B in the skeletons' units: chamfer distance between `sample_bones(., step)` of each."""
    return chamfer_distance(sample_bones(pred, step), sample_bones(ref, step))


def match_joints(pred: np.ndarray, ref: np.ndarray, tolerance: float) -> tuple[np.ndarray, np.ndarray]:
    """One-to-one matching of joints pred (n, 3) and ref (m, 3) under `tolerance` (same units):
    the most pairs closer than `tolerance`, and among those the least total distance.
    Returns pred indices (K,) and ref indices (K,) int64 of the K matched pairs."""
    from scipy.optimize import linear_sum_assignment

    tolerance = _positive(tolerance, "matching tolerance")
    d = pairwise_distances(pred, ref)
    if d.size == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    close = d < tolerance
    # A pair beyond tolerance costs more than any set of pairs within it can add up to, so
    # the minimum-cost assignment first maximises how many pairs are within tolerance.
    far = tolerance * (min(d.shape) + 1)
    rows, cols = linear_sum_assignment(np.where(close, d, far))
    keep = close[rows, cols]
    return rows[keep].astype(np.int64), cols[keep].astype(np.int64)


def _ratio(num: float, den: float) -> float:
    return num / den if den else math.nan


def skeleton_scores(pred: Skeleton, ref: Skeleton, height: float, tolerance: float = JOINT_TOLERANCE) -> SkeletonScores:
    """Every skeleton figure of `pred` against `ref`, distances divided by `height` (file
    units); `tolerance` and the B2B spacing are fractions of `height`. Empty sets follow the
    module's NaN rule."""
    height = _positive(height, "character height")
    tolerance = _positive(tolerance, "matching tolerance")
    n, m = len(pred), len(ref)
    matches = len(match_joints(pred.positions, ref.positions, tolerance * height)[0])
    if n and m:
        j2j = cd_j2j(pred, ref) / height
        j2b = cd_j2b(pred, ref) / height
        b2b = cd_b2b(pred, ref, BONE_SAMPLE_STEP * height) / height
    else:
        j2j = j2b = b2b = math.nan
    return SkeletonScores(iou=_ratio(2 * matches, n + m), precision=_ratio(matches, n), recall=_ratio(matches, m),
                          cd_j2j=j2j, cd_j2b=j2b, cd_b2b=b2b, matches=matches, pred_joints=n, ref_joints=m)


def filter_weights(weights: np.ndarray, min_weight: float = SKIN_MIN_WEIGHT,
                   relative: float = SKIN_RELATIVE_WEIGHT) -> np.ndarray:
    """(N, J) float64: `weights` (N, J) with entries below `min_weight` or below
    `relative` * their row maximum set to 0, rows renormalised to sum 1 (all-zero rows stay 0)."""
    w = np.asarray(weights, dtype=np.float64)
    if w.ndim != 2:
        raise DriveValueError(f"skin weights must be (N, J), got {w.shape}")
    row_max = w.max(axis=1, keepdims=True) if w.shape[1] else np.zeros((len(w), 1))
    w = np.where((w < min_weight) | (w < relative * row_max), 0.0, w)
    sums = w.sum(axis=1, keepdims=True)
    return np.divide(w, sums, out=np.zeros_like(w), where=sums > 0)


def skin_scores(pred: np.ndarray, ref: np.ndarray, relative: float = SKIN_RELATIVE_WEIGHT) -> SkinScores:
    """Skinning figures of predicted dense weights pred (N, J) against reference weights
    ref (N, J) (same points, same joints): pred is `filter_weights`-ed, ref used as given."""
    pred, ref = np.asarray(pred), np.asarray(ref, dtype=np.float64)
    if pred.ndim != 2 or pred.shape != ref.shape:
        raise DriveValueError(f"skin weights must both be (N, J) and agree, got {pred.shape} and {ref.shape}")
    w_hat = filter_weights(pred, relative=relative)
    on_hat, on_ref = w_hat > 0, ref > 0
    both = int((on_hat & on_ref).sum())
    l1 = float(np.abs(w_hat - ref).sum(axis=1).mean()) if len(ref) else math.nan
    return SkinScores(precision=_ratio(both, int(on_hat.sum())), recall=_ratio(both, int(on_ref.sum())), l1=l1,
                      points=len(ref))


def character_height(ref: Rig) -> tuple[float, str]:
    """The height H of the reference character and where it came from: the +Y extent of its
    skin points ("reference points") when it has any, else of its joints ("reference joints").
    A flat or empty reference raises DriveValueError (pass the height instead)."""
    if ref.skin is not None and len(ref.skin):
        y, source = ref.skin.points[:, 1], "reference points"
    else:
        y, source = ref.skeleton.positions[:, 1], "reference joints"
    height = float(y.max() - y.min()) if len(y) else 0.0
    if not height > 0:
        raise DriveValueError(f"cannot take the character height from the {source} (extent {height}); pass a height")
    return height, source


def _subset(skeleton: Skeleton, name: str) -> Skeleton:
    if name == "all":
        return skeleton
    body = skeleton.group_mask("body")
    return skeleton.subset(body if name == "body" else ~body)[0]


def _skin_figures(pred: Rig, ref: Rig) -> tuple[SkinScores | None, str]:
    if ref.skin is None:
        return None, "skinning not scored: the reference has no skin"
    if pred.skin is None:
        return None, "skinning not scored: the prediction has no skin"
    if len(pred.skin) != len(ref.skin):
        return None, (f"skinning not scored: the prediction skins {len(pred.skin)} points, "
                      f"the reference {len(ref.skin)}")
    if set(pred.skeleton.names) != set(ref.skeleton.names):
        return None, ("skinning not scored: the prediction's joints are not the reference's "
                      "(skinning is scored on the reference skeleton)")
    column = [pred.skeleton.index(name) for name in ref.skeleton.names]
    predicted = pred.skin.dense(len(pred.skeleton))[:, column]
    return skin_scores(predicted, ref.skin.dense(len(ref.skeleton))), ""


def score_rigs(pred: Rig, ref: Rig, tolerance: float = JOINT_TOLERANCE, height: float | None = None) -> RigScores:
    """Score a predicted rig against its reference: skeleton figures for each of SUBSETS and,
    when both rigs skin the same number of points on the same joints (matched by name),
    skinning figures. `height` (file units) defaults to `character_height(ref)`; `tolerance`
    is a fraction of it."""
    tolerance = _positive(tolerance, "matching tolerance")
    if height is None:
        height, source = character_height(ref)
    else:
        height, source = _positive(height, "character height"), "argument"
    skeleton = {name: skeleton_scores(_subset(pred.skeleton, name), _subset(ref.skeleton, name), height, tolerance)
                for name in SUBSETS}
    skin, note = _skin_figures(pred, ref)
    return RigScores(height=height, height_source=source, tolerance=tolerance, skeleton=skeleton, skin=skin,
                     skin_note=note)


def evaluate_rigs(pred: Rig, ref: Rig, tolerance: float = JOINT_TOLERANCE, height: float | None = None) -> dict:
    """`score_rigs(...).as_dict()`: every figure as plain Python numbers (NaN where undefined)."""
    return score_rigs(pred, ref, tolerance, height).as_dict()
