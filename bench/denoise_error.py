"""How far the GSDiff body head's x_0 estimate is from the true joints at each noise level. Prints JSON.

For each body checkpoint (default: the shipped body.pt, with the eq. 2 kNN condition, and
baselines/body_noknn.pt, without) on the --split characters of --data:

* `x0_error_at_t`: the true body joints are noised to timestep t (a seeded noise draw, the same
  for every model) and denoised in one step; the mean joint distance of the estimate from the
  truth, in units of the character height, for each of --timesteps;
* `sampling_step_error`: the same distance of each step's x_0 estimate along one DDIM sample of
  --steps steps from pure noise (the last entry is the sample's answer, before the mean over
  predictors.BODY_SAMPLES samples that `drive rig` takes);
* `body_cd_j2j`, `body_iou`: what `drive rig` scores with the model (BodyStage.validate: the mean
  of BODY_SAMPLES samples at the stage's validation steps, tolerance JOINT_TOLERANCE).

Per joint (the order matters, unlike CD-J2J), so it tells where in the sampling a model loses
accuracy, e.g. whether the kNN gather at a noisy joint adds noise early on.

    .venv/bin/python bench/denoise_error.py [--models assets/models/body.pt assets/models/baselines/body_noknn.pt]
                                            [--data data/anime2400] [--split val] [--timesteps 999 900 ... 20] [--steps 4]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

REPO = Path(__file__).resolve().parents[1]
DEFAULT_MODELS = [REPO / "assets" / "models" / "body.pt", REPO / "assets" / "models" / "baselines" / "body_noknn.pt"]
DEFAULT_TIMESTEPS = [999, 900, 800, 666, 500, 333, 200, 100, 20]


def joint_error(frame, estimate_z: torch.Tensor, ref: torch.Tensor, present: torch.Tensor) -> np.ndarray:
    """x_0 estimate (B, 25, 3) in the head's standardised space (`frame`: its JointFrame),
    reference joints (B, 25, 3) canonical, present (B, 25) bool -> (B,) mean distance over the
    present joints."""
    d = (frame.to_canonical(estimate_z) - ref).norm(dim=-1)
    w = present.float()
    return ((d * w).sum(1) / w.sum(1).clamp_min(1)).numpy()


def denoise_errors(stage, model, batches, timesteps: list[int], steps: int, seed: int = 0) -> dict:
    """The two curves of the module docstring for one body model over `batches` (dicts from
    drive_core.training.batches.make_batch) -> {"x0_error_at_t": {t: mean}, "sampling_step_error": [mean per step]}."""
    from drive_core.rigging.predictors import BODY_COUNT, encode_batch, x0_estimate

    at_t = {t: [] for t in timesteps}
    along = [[] for _ in range(steps)]
    schedule, head = stage.schedule, model.head
    with torch.no_grad():
        for b, batch in enumerate(batches):
            ref, present = batch["joints"][:, :BODY_COUNT], batch["body_present"]
            enc = encode_batch(model.encoders, batch)
            memory = head.memory(enc)
            x0 = head.frame.to_z(ref)
            gen = torch.Generator().manual_seed(seed * 1000 + b)
            for t in timesteps:
                tt = torch.full((len(x0),), t, dtype=torch.long)
                x_t = schedule.add_noise(x0, tt, torch.randn(x0.shape, generator=gen))
                estimate = x0_estimate(schedule, head, x_t, tt, enc, memory)[0]
                at_t[t].append(joint_error(head.frame, estimate, ref, present))
            last = []  # each step's estimate, fed back as x0_prev as predictors.sample_joints does

            def denoise(x, t):
                last.append(x0_estimate(schedule, head, x, t, enc, memory, last[-1] if last else None)[0])
                along[len(last) - 1].append(joint_error(head.frame, last[-1], ref, present))
                return last[-1]

            schedule.sample(denoise, tuple(x0.shape), steps, gen)
    return {"x0_error_at_t": {str(t): float(np.concatenate(v).mean()) for t, v in at_t.items()},
            "sampling_step_error": [float(np.concatenate(v).mean()) for v in along]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", nargs="+", default=[str(p) for p in DEFAULT_MODELS], help="body checkpoints")
    parser.add_argument("--data", default=str(REPO / "data" / "anime2400"))
    parser.add_argument("--split", default="val", choices=("train", "val", "test"))
    parser.add_argument("--timesteps", type=int, nargs="+", default=DEFAULT_TIMESTEPS)
    parser.add_argument("--steps", type=int, default=4, help="DDIM steps of the sampling curve")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    from drive_core.training.batches import make_batch
    from drive_core.evaluation.benchmark import load_baseline
    from drive_core.training.trainset import load_trainset

    ts = load_trainset(args.data, progress=False)
    rows = ts.indices(args.split)
    batches = [make_batch(ts.arrays, rows[i:i + 25]) for i in range(0, len(rows), 25)]
    report = {"data": args.data, "split": args.split, "characters": int(len(rows)), "steps": args.steps,
              "units": "mean joint distance in units of the character height", "models": {}}
    for path in args.models:
        loaded, note = load_baseline(Path(path).parent, Path(path).name, "body")
        if loaded is None:
            raise SystemExit(note)
        stage, model = loaded
        with torch.no_grad():
            scores = [stage.validate(model, batch) for batch in batches]
        report["models"][path] = {"local_k": model.head.config.local_k,
                                  "body_cd_j2j": float(np.mean([x for score in scores for x in score["cd_j2j"]])),
                                  "body_iou": float(np.mean([x for score in scores for x in score["iou"]])),
                                  **denoise_errors(stage, model, batches, args.timesteps, args.steps)}
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
