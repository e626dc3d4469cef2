"""Which part of the character each point belongs to (body, hair, cloth, accessory), and the
secondary joints moved onto their part.

A secondary joint of hair or cloth belongs on hair or cloth: a hair chain's root under the scalp
drags the face along with the hair's springs, and a skirt joint inside a leg skins the leg. The
diffusion model places joints near their part but not always on it, so a per-point classifier
(PartNet, on another stage's frozen encoders) labels the surface, `segment_vote` gives every
region of one colour the label most of its points got (a part is usually one material: the
classifier alone calls the flat back of long hair a cape and the scalp skin), `interior_points`
marks the points inside a part (away from its edges), and `snap_to_parts` moves each secondary
joint whose surroundings are not of its group onto the nearest of them.

Labels for training come from the skin weights: a point belongs to the group of the joint that
carries most of its weight (`part_targets`).

Shapes: B characters, P points, Q query points, J joints, G = len(GROUPS).
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from scipy.spatial import cKDTree
from torch import nn

from drive_core.rigging.features import Encoded, mlp_in_place
from drive_core.rigging.skinning import PointProjection, point_features
from drive_core.skeleton import GROUPS

#: Neighbours (classified points) whose labels decide a position's part.
PART_NEIGHBOURS = 8
#: A secondary joint moves only when fewer than this share of its neighbours are of its group.
ON_PART_SHARE = 1.0
#: How far a joint may move onto its part (canonical units, height 1); farther, it stays.
SNAP_RADIUS = 0.05
#: A moved joint keeps at least this distance (canonical units: 4.8 mm on a 1.6 m figure) from every
#: other secondary joint: two joints moved onto one point would make a bone of zero length.
MIN_JOINT_GAP = 0.003
#: Colour segments: each point is linked to its SEGMENT_NEIGHBOURS nearest points whose base
#: colours (RGB in [0, 1]) differ from its own by less than SEGMENT_COLOUR_STEP.
SEGMENT_NEIGHBOURS = 8
SEGMENT_COLOUR_STEP = 0.08


def part_targets(skin_index: torch.Tensor, skin_weight: torch.Tensor, groups: torch.Tensor) -> torch.Tensor:
    """skin_index, skin_weight (B, P, 4), groups (B, J) long into GROUPS -> (B, P) long: the
    group of each point's heaviest joint."""
    heaviest = torch.gather(skin_index, 2, skin_weight.argmax(dim=2, keepdim=True))[..., 0]
    return torch.gather(groups, 1, heaviest)


class PartNet(nn.Module):
    """A per-point MLP over SkinNet's point inputs (carried point features and view features,
    drive_core.rigging.skinning.point_features) -> logits over GROUPS. Its first layer is a
    projection like SkinNet's (Linear, then LayerNorm), so inference can apply it to the encoded
    points and the view maps once (PointProjection) and interpolate `hidden` channels per point.

    forward(enc: Encoded, points (B, Q, 3) canonical, uv (B, V, Q, 2)) -> (B, Q, G); `labels`
    gives one character's labels that way."""

    def __init__(self, channels: int = 96, views: int = 4, hidden: int = 64):
        super().__init__()
        self.point = nn.Sequential(nn.Linear(channels * (1 + views), hidden), nn.LayerNorm(hidden))
        self.score = nn.Sequential(nn.GELU(), nn.Linear(hidden, hidden), nn.GELU(), nn.Linear(hidden, len(GROUPS)))

    def forward(self, enc: Encoded, points: torch.Tensor, uv: torch.Tensor) -> torch.Tensor:
        return self.score(self.point(point_features(enc, points, uv)))

    @torch.no_grad()
    def labels(self, enc: Encoded, points: torch.Tensor, uv: torch.Tensor) -> torch.Tensor:
        """One character (enc with B = 1): points (Q, 3) canonical, uv (V, Q, 2) -> (Q,) long
        into GROUPS, the projection made once for the encoded points (PointProjection)."""
        return mlp_in_place(self.score, PointProjection(self.point, enc)(points, uv)).argmax(dim=-1)


def part_loss(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """logits (B, P, G), target (B, P) long -> scalar cross-entropy over all points."""
    return F.cross_entropy(logits.flatten(0, 1), target.flatten())


def surface_neighbours(points: np.ndarray) -> np.ndarray:
    """points (Q, 3) -> (Q, k) int64: each point's nearest points, itself first, k = 1 +
    SEGMENT_NEIGHBOURS (fewer for fewer points); the one neighbour table of `segment_vote` and
    `interior_points`."""
    k = min(SEGMENT_NEIGHBOURS + 1, len(points))
    _, near = cKDTree(points).query(points, k=k, workers=-1)
    return np.asarray(near, np.int64).reshape(len(points), k)


def segment_vote(near: np.ndarray, colors: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """The points' neighbour table (Q, k) (`surface_neighbours`), base colours (Q, 3) in [0, 1],
    labels (Q,) into GROUPS -> (Q,) labels: each colour segment (the connected components of the
    links between near points of near colours, SEGMENT_NEIGHBOURS and SEGMENT_COLOUR_STEP) takes
    its most common label (ties: the lower group). A textured surface falls apart into small
    segments that keep their own labels."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    q, k = near.shape[0], near.shape[1] - 1
    if k < 1:
        return np.asarray(labels).copy()
    a, b = np.repeat(np.arange(q), k), near[:, 1:].ravel()
    step = colors[a] - colors[b]
    linked = np.einsum("ij,ij->i", step, step) < SEGMENT_COLOUR_STEP ** 2
    _, segment = connected_components(coo_matrix((np.ones(linked.sum()), (a[linked], b[linked])), shape=(q, q)),
                                      directed=False)
    votes = np.zeros((segment.max() + 1, len(GROUPS)), np.int64)
    np.add.at(votes, (segment, labels), 1)
    return votes.argmax(axis=1)[segment]


def interior_points(near: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """The neighbour table (Q, k) (`surface_neighbours`) and labels (Q,) -> (Q,) bool: points
    whose PART_NEIGHBOURS nearest (the point itself among them) are at least ON_PART_SHARE of its
    own label, the places a joint may be moved to."""
    near = near[:, :PART_NEIGHBOURS]
    return (labels[near] == labels[:, None]).mean(axis=1) >= ON_PART_SHARE


def snap_to_parts(joints: np.ndarray, groups: np.ndarray, points: np.ndarray, labels: np.ndarray,
                  interior: np.ndarray, fixed: np.ndarray | None = None) -> np.ndarray:
    """Secondary joints (K, 3) with groups (K,) into GROUPS, classified points (Q, 3) with their
    labels (Q,) into GROUPS and `interior_points` (Q,) -> the joints (K, 3), each one whose
    PART_NEIGHBOURS nearest points are less than ON_PART_SHARE of its group moved to the nearest
    interior point of its group within SNAP_RADIUS and MIN_JOINT_GAP or more from the other joints
    and the `fixed` ones (F, 3) (kept joints, which never move); joints without such a point stay.
    Body joints (group 0) never move."""
    joints = np.array(joints, dtype=np.float32, copy=True)
    groups = np.asarray(groups)
    if len(joints) == 0 or len(points) < PART_NEIGHBOURS:
        return joints
    tree = cKDTree(points)
    _, near = tree.query(joints, k=PART_NEIGHBOURS)
    share_at_joint = (labels[near] == groups[:, None]).mean(axis=1)
    for i in np.flatnonzero((groups != 0) & (share_at_joint < ON_PART_SHARE)):
        around = np.asarray(tree.query_ball_point(joints[i], SNAP_RADIUS), dtype=np.int64)
        among = points[around[(labels[around] == groups[i]) & interior[around]]]
        others = np.delete(joints, i, axis=0) if fixed is None else np.concatenate([np.delete(joints, i, axis=0), fixed])
        if len(others) and len(among):
            among = among[np.linalg.norm(among[:, None] - others[None], axis=2).min(axis=1) >= MIN_JOINT_GAP]
        if len(among):
            joints[i] = among[np.argmin(np.linalg.norm(among - joints[i], axis=1))]
    return joints
