"""app.pose_preview: local rotations added to a shown pose, descendants following (no GL, no imgui)."""

from __future__ import annotations

import numpy as np

from app.pose_preview import PosePreview
from drive_core.rotation import axis_angle_matrix

REST = np.array([[0.0, 1.0, 0.0], [0.0, 1.5, 0.0], [0.5, 1.5, 0.0], [1.0, 1.5, 0.0]])
PARENTS = np.array([-1, 0, 1, 2])


def posed_heads(m: np.ndarray) -> np.ndarray:
    return np.einsum("jab,jb->ja", m[:, :3, :3].astype(np.float64), REST) + m[:, :3, 3]


def test_empty_preview_leaves_the_pose_alone():
    m = np.tile(np.eye(4, dtype=np.float32), (4, 1, 1))
    assert PosePreview().apply(m, REST, PARENTS) is m
    assert PosePreview().apply(None, REST, PARENTS) is None


def test_a_local_rotation_turns_the_joint_about_its_head_and_moves_descendants():
    rest_pose = np.tile(np.eye(4), (4, 1, 1))
    preview = PosePreview()
    preview.set_local(2, axis_angle_matrix(np.array([0.0, 0.0, 1.0]), np.pi / 2))
    m = preview.apply(rest_pose, REST, PARENTS)
    heads = posed_heads(m)
    np.testing.assert_allclose(heads[:3], REST[:3], atol=1e-6)  # joint 2 and its ancestors stay
    np.testing.assert_allclose(heads[3], [0.5, 2.0, 0.0], atol=1e-6)  # its child swings up about it
    assert preview.revision == 1
    preview.clear()
    assert preview.empty and preview.revision == 2


def test_set_global_reaches_the_gizmo_rotation_on_top_of_a_pose():
    rng = np.random.default_rng(0)
    pose = np.tile(np.eye(4), (4, 1, 1))
    for j in range(4):  # some pose: every joint turned, heads kept consistent through FK
        pose[j, :3, :3] = axis_angle_matrix(rng.normal(size=3), 0.4)
    preview = PosePreview()
    preview.set_local(1, axis_angle_matrix(np.array([1.0, 0.0, 0.0]), 0.3))  # an ancestor's preview too
    target = axis_angle_matrix(np.array([0.0, 1.0, 0.0]), 1.0)
    preview.set_global(2, np.pad(target, ((0, 1), (0, 1))), pose, REST, PARENTS)
    g = preview.globals(pose, REST, PARENTS)
    np.testing.assert_allclose(g[2, :3, :3], target, atol=1e-9)
    # a child keeps its rotation relative to joint 2
    base = PosePreview().globals(pose, REST, PARENTS)
    np.testing.assert_allclose(np.linalg.inv(g[2]) @ g[3], np.linalg.inv(base[2]) @ base[3], atol=1e-9)
