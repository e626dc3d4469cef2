"""The BoneFlow training stage: a per-point flow head on the body stage's frozen encoders.

Protocol as in drive_core.training.stages.joints / drive_core.training.loop; the validation also scores
the bone connection: `connect` on the row's ground-truth joints with the predicted flow.
"""

from __future__ import annotations

import numpy as np
import torch

from drive_core.rigging.boneflow import boneflow_loss, flow_targets
from drive_core.rigging.bones import connect
from drive_core.rigging.gsdiff import BODY_COUNT
from drive_core.rigging.predictors import BoneFlowPredictor, encode_batch
from drive_core.training.stages.joints import encode_for_training


class BoneFlowStage(BoneFlowPredictor):
    metric = "flow_error"
    lower_is_better = True

    def loss(self, model, batch, generator):
        enc = encode_for_training(model, batch)
        target = flow_targets(batch["points"], batch["joints"], batch["parents"], batch["joint_count"])
        return boneflow_loss(self.predict_flow(model, enc), target)

    @torch.no_grad()
    def validate(self, model, batch) -> dict:
        """Per row: flow_error (mean over points of |pred − target|, canonical units) and, for
        rows with secondary joints, parent_accuracy (fraction of secondary joints that
        `connect` gives their true parent, from the true joints and the predicted flow)."""
        enc = encode_batch(model.encoders, batch)
        pred = self.predict_flow(model, enc)
        target = flow_targets(batch["points"], batch["joints"], batch["parents"], batch["joint_count"])
        out = {"flow_error": (pred - target).norm(dim=-1).mean(dim=1).tolist(), "parent_accuracy": []}
        for i in range(len(pred)):
            n = int(batch["joint_count"][i])
            if n <= BODY_COUNT:
                continue
            parents = connect(batch["joints"][i, :n].numpy(), batch["groups"][i, :n].numpy(),
                              batch["points"][i].numpy(), pred[i].numpy())
            truth = batch["parents"][i, BODY_COUNT:n].numpy()
            out["parent_accuracy"].append(float(np.mean(parents[BODY_COUNT:] == truth)))
        return out
