"""The part training stage: PartNet on another stage's frozen encoders, labels from the skin
weights (drive_core.rigging.parts.part_targets); the stage protocol is drive_core.training.loop's."""

from __future__ import annotations

import numpy as np
import torch

from drive_core.rigging.parts import part_loss, part_targets
from drive_core.rigging.predictors import PartPredictor, encode_batch
from drive_core.skeleton import GROUPS
from drive_core.training.stages.joints import encode_for_training


class PartStage(PartPredictor):
    """Stage "parts": a higher mean IoU of the secondary parts (hair, cloth, accessory) is better."""

    metric = "part_iou"

    def loss(self, model, batch, generator):
        enc = encode_for_training(model, batch)
        target = part_targets(batch["skin_index"], batch["skin_weight"], batch["groups"])
        return part_loss(model.head(enc, batch["points"], batch["uv"]), target)

    @torch.no_grad()
    def validate(self, model, batch) -> dict:
        """Per row: accuracy over its points, and part_iou: the mean IoU (predicted against
        labelled points) of the secondary groups the row has or is predicted to have (rows with
        neither are left out); per group, `<group>_iou` over the rows where it occurs."""
        enc = encode_batch(model.encoders, batch)
        pred = model.head(enc, batch["points"], batch["uv"]).argmax(dim=-1).numpy()
        target = part_targets(batch["skin_index"], batch["skin_weight"], batch["groups"]).numpy()
        out = {"accuracy": list((pred == target).mean(axis=1)), "part_iou": []}
        out.update({f"{g}_iou": [] for g in GROUPS[1:]})
        for p, t in zip(pred, target):
            ious = []
            for g in range(1, len(GROUPS)):
                union = np.count_nonzero((p == g) | (t == g))
                if union:
                    ious.append(np.count_nonzero((p == g) & (t == g)) / union)
                    out[f"{GROUPS[g]}_iou"].append(ious[-1])
            if ious:
                out["part_iou"].append(float(np.mean(ious)))
        return out
