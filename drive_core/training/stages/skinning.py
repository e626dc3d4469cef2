"""The skinning training stage: SkinNet on the body stage's frozen encoders, trained and scored on
the ground-truth skeletons of the batch rows (the stage protocol is drive_core.training.loop's)."""

from __future__ import annotations

from dataclasses import fields

import numpy as np
import torch

from drive_core.metrics import skin_scores
from drive_core.rigging.features import FrozenEncoderModel, knn
from drive_core.rigging.predictors import SkinPredictor, encode_batch
from drive_core.rigging.skinning import (Candidates, candidate_targets, log_similarity, nearest_bones, point_features,
                                         skin_loss, top4)

#: Spatial neighbours D_i of each sampled point in the smoothness term (eq. 5).
NEIGHBOURS = 8


def _dense(joint_index: torch.Tensor, joint_weight: torch.Tensor, joints: int) -> np.ndarray:
    """Sparse rows (P, 4) -> dense (P, joints) float64."""
    out = np.zeros((len(joint_index), joints))
    np.add.at(out, (np.repeat(np.arange(len(joint_index)), joint_index.shape[1]), joint_index.numpy().ravel()),
              joint_weight.numpy().astype(np.float64).ravel())
    return out


class SkinStage(SkinPredictor):
    """Stage "skin": lower L1 (drive_core.metrics.skin_scores) is better."""

    metric = "l1"
    lower_is_better = True

    @torch.no_grad()
    def _inputs(self, model: FrozenEncoderModel, batch: dict):
        """-> (features (B·P, F), candidates over the B·P points, their groups (B·P, k), log S_init
        (B·P, k)) for the rows' ground-truth skeletons, row after row; every row has at least the
        25 body joints, so all rows share k = min(head.k, 25)."""
        enc = encode_batch(model.encoders, batch)
        features = point_features(enc, batch["points"], batch["uv"])
        rows = []
        for i in range(len(features)):
            n = int(batch["joint_count"][i])
            rows.append(nearest_bones(batch["points"][i], batch["joints"][i, :n], batch["parents"][i, :n],
                                      model.head.k))
        c = Candidates(*(torch.cat([getattr(r, f.name) for r in rows]) for f in fields(Candidates)))
        groups = torch.cat([batch["groups"][i][r.index] for i, r in enumerate(rows)])
        return features.flatten(0, 1), c, groups, log_similarity(c.distance)

    def loss(self, model: FrozenEncoderModel, batch: dict, generator: torch.Generator) -> torch.Tensor:
        features, c, groups, log_init = self._inputs(model, batch)
        logits = model.head(features, c, groups, log_init)
        target = candidate_targets(c.index, batch["skin_index"].flatten(0, 1), batch["skin_weight"].flatten(0, 1))
        b, p, _ = batch["points"].shape
        _, near = knn(batch["points"], batch["points"], NEIGHBOURS + 1)
        neighbours = (near[:, :, 1:] + (torch.arange(b) * p)[:, None, None]).flatten(0, 1)
        return skin_loss(logits, c.index, target, neighbours)

    @torch.no_grad()
    def validate(self, model: FrozenEncoderModel, batch: dict) -> dict:
        """Per-row "l1", "precision", "recall" of the learned top-4 rows, "l1_init" of S_init's
        top-4 rows and "l1_nearest" of all weight on the nearest bone, each against the row's
        ground-truth weights over its joints."""
        features, c, groups, log_init = self._inputs(model, batch)
        probs = torch.softmax(model.head(features, c, groups, log_init), dim=-1)
        p = batch["points"].shape[1]
        out = {"l1": [], "precision": [], "recall": [], "l1_init": [], "l1_nearest": []}
        for i in range(batch["points"].shape[0]):
            n, rows = int(batch["joint_count"][i]), slice(i * p, (i + 1) * p)
            ref = _dense(batch["skin_index"][i], batch["skin_weight"][i], n)
            learned = skin_scores(_dense(*top4(c.index[rows], probs[rows]), n), ref)
            out["l1"].append(learned.l1)
            out["precision"].append(learned.precision)
            out["recall"].append(learned.recall)
            out["l1_init"].append(skin_scores(_dense(*top4(c.index[rows], log_init[rows].exp()), n), ref).l1)
            nearest = c.index[rows, :1]
            out["l1_nearest"].append(skin_scores(_dense(nearest, torch.ones(nearest.shape), n), ref).l1)
        return out
