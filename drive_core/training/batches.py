"""Training batches: rows of a TrainSet as torch tensors, and the left/right mirror augmentation.

A batch is a dict of tensors, B rows each (shapes as in drive_core.training.trainset, with
colors as float in [0, 1] and uv as float32).
"""

from __future__ import annotations

import numpy as np
import torch

from drive_core.skeleton import BODY_JOINTS

#: BODY_JOINTS index of each joint's mirror image (L <-> R, centre joints map to themselves).
BODY_MIRROR = tuple(BODY_JOINTS.index(n.replace("_L_", "_X_").replace("_R_", "_L_").replace("_X_", "_R_"))
                    for n in BODY_JOINTS)
#: The views seen by a mirrored character: front and back stay, left and right swap (all flipped).
VIEW_MIRROR = (0, 1, 3, 2)


def make_batch(arrays: dict[str, np.ndarray], rows: np.ndarray) -> dict[str, torch.Tensor]:
    """Rows of the packed arrays -> a batch of tensors."""
    b = {k: torch.from_numpy(np.ascontiguousarray(arrays[k][rows])) for k in arrays if k != "split"}
    b["colors"] = b["colors"].float() / 255.0
    b["uv"] = b["uv"].float()
    b["skin_weight"] = b["skin_weight"].float()
    b["skin_index"] = b["skin_index"].long()
    b["parents"] = b["parents"].long()
    b["groups"] = b["groups"].long()
    b["joint_count"] = b["joint_count"].long()
    return b


def joint_mirror_map(max_joints: int) -> torch.Tensor:
    """(max_joints,) index map of a row's joints under mirroring: body joints swap sides, secondary
    joints keep their slot."""
    m = torch.arange(max_joints)
    m[:len(BODY_MIRROR)] = torch.tensor(BODY_MIRROR)
    return m


def mirror_batch(batch: dict[str, torch.Tensor], which: torch.Tensor) -> dict[str, torch.Tensor]:
    """Mirror the rows where which (B,) bool is set through the x = 0 plane."""
    if not bool(which.any()):
        return batch
    out = dict(batch)
    w = which
    jmap = joint_mirror_map(batch["joints"].shape[1])
    pts = batch["points"].clone()
    pts[w, :, 0] = -pts[w, :, 0]
    out["points"] = pts
    views = batch["views"].clone()
    views[w] = batch["views"][w][:, list(VIEW_MIRROR)].flip(3)
    out["views"] = views
    uv = batch["uv"].clone()
    uv[w] = batch["uv"][w][:, list(VIEW_MIRROR)]
    uv[w, :, :, 0] = -uv[w, :, :, 0]
    out["uv"] = uv
    joints = batch["joints"].clone()
    joints[w] = batch["joints"][w][:, jmap]
    joints[w, :, 0] = -joints[w, :, 0]
    out["joints"] = joints
    present = batch["body_present"].clone()
    present[w] = batch["body_present"][w][:, list(BODY_MIRROR)]
    out["body_present"] = present
    parents = batch["parents"].clone()
    pw = batch["parents"][w][:, jmap]
    parents[w] = torch.where(pw >= 0, jmap[pw.clamp_min(0)], pw)
    out["parents"] = parents
    groups = batch["groups"].clone()
    groups[w] = batch["groups"][w][:, jmap]
    out["groups"] = groups
    skin = batch["skin_index"].clone()
    skin[w] = jmap[batch["skin_index"][w]]
    out["skin_index"] = skin
    return out
