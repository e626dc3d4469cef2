"""`drive train`: one training loop for every stage, with fixed seeds, progress, validation,
checkpoints and resume, single-process or under `torchrun` (DDP, gloo on CPU).

RUN/ holds config.json (the TrainConfig), last.pt (resumable: model, optimiser, scheduler,
epoch), model.pt (the best validation epoch, weights only: their average under --ema) and log.jsonl (one line per epoch).
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from contextlib import nullcontext
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist

from drive_core.errors import DriveValueError
from drive_core.atomic import atomic_output
from drive_core.training.batches import make_batch, mirror_batch
from drive_core.rigging.checkpoints import load_checkpoint, save_checkpoint, state_digest
from drive_core.training.trainset import load_training_mix
from drive_core.training.weight_average import WeightAverage
from drive_core.rigging.features import Encoders
from drive_core.training.stages.boneflow import BoneFlowStage
from drive_core.training.stages.joints import BodyStage, OtherRegressionStage, OtherStage, RegressionStage
from drive_core.training.stages.orientation import OrientationStage
from drive_core.training.stages.parts import PartStage
from drive_core.training.stages.skinning import SkinStage


@dataclass(frozen=True)
class TrainConfig:
    """Everything a run depends on; written to RUN/config.json and checked on resume."""

    stage: str
    data: str
    out: str
    epochs: int = 12
    batch_size: int = 16
    lr: float = 1e-3
    weight_decay: float = 1e-4
    seed: int = 0
    threads: int = 2
    limit_train: int = 0          # use only the first N training rows (0: all); for smoke runs
    limit_val: int = 64           # validation rows scored each epoch
    max_steps: int = 0            # stop after N optimiser steps (0: no limit); for smoke runs
    mirror: bool = True           # left/right mirror augmentation
    encoder: str = ""             # checkpoint whose frozen encoders this stage reuses (body's for boneflow/skin)
    init: str = ""                # a checkpoint of this stage whose weights a new run starts from (fine-tuning)
    ema: float = 0.0              # decay of the weight average that validation and model.pt use (0: none)
    model: dict = field(default_factory=dict)   # the stage's model options (width, layers, local_k, ...)

    def to_json(self) -> str:
        return json.dumps(asdict(self), indent=1, sort_keys=True)

    @staticmethod
    def from_dict(d: dict) -> "TrainConfig":
        names = {f.name for f in fields(TrainConfig)}
        unknown = set(d) - names
        if unknown:
            raise DriveValueError(f"unknown training options: {', '.join(sorted(unknown))}")
        return TrainConfig(**d)


def stage_registry() -> dict:
    """Stage name -> stage object (see drive_core.training.stages.joints for the protocol)."""

    stages = (BodyStage(), OtherStage(), RegressionStage(), OtherRegressionStage(), BoneFlowStage(), SkinStage(), PartStage(),
              OrientationStage())
    return {stage.name: stage for stage in stages}


def _distributed() -> tuple[int, int]:
    if int(os.environ.get("WORLD_SIZE", "1")) > 1 and not dist.is_initialized():
        dist.init_process_group("gloo")
    if dist.is_initialized():
        return dist.get_rank(), dist.get_world_size()
    return 0, 1


def _log(rank: int, text: str) -> None:
    if rank == 0:
        print(text, file=sys.stderr, flush=True)


def frozen_encoders(path: str):
    """The encoders of checkpoint `path` (the body stage's, for boneflow and skin), frozen, and their digest."""

    payload = load_checkpoint(path)
    state = {k[len("encoders."):]: v for k, v in payload["state"].items() if k.startswith("encoders.")}
    if not state:
        raise DriveValueError(f"{path}: this checkpoint has no encoders to reuse")
    enc = Encoders(payload["config"].get("model", {}).get("channels", 96))
    enc.load_state_dict(state)
    enc.eval()
    for p in enc.parameters():
        p.requires_grad_(False)
    return enc, state_digest(state)


class StageLoss(torch.nn.Module):
    """A stage's training loss as a module, so DDP's forward wraps the whole step."""

    def __init__(self, stage, model: torch.nn.Module):
        super().__init__()
        self.stage, self.model = stage, model

    def forward(self, batch: dict, generator: torch.Generator) -> torch.Tensor:
        return self.stage.loss(self.model, batch, generator)


def train(config: TrainConfig) -> dict:
    """Run (or resume) a training run; returns the best validation metrics."""
    rank, world = _distributed()
    torch.set_num_threads(max(1, config.threads // world))
    stages = stage_registry()
    if config.stage not in stages:
        raise DriveValueError(f"unknown stage {config.stage!r}: use one of {', '.join(sorted(stages))}")
    stage = stages[config.stage]
    out = Path(config.out)
    out.mkdir(parents=True, exist_ok=True)
    config_path = out / "config.json"
    if config_path.exists():
        old = TrainConfig.from_dict(json.loads(config_path.read_text()))
        if asdict(old) | {"epochs": 0, "threads": 0} != asdict(config) | {"epochs": 0, "threads": 0}:
            raise DriveValueError(f"{out}: holds a run with other settings; use a new --out or the same options")
    elif rank == 0:
        with atomic_output(config_path, suffix=".json") as tmp:
            tmp.write_text(config.to_json())

    torch.manual_seed(config.seed)
    data, train_rows = load_training_mix(config.data, progress=rank == 0)
    arrays = data.arrays
    if config.limit_train:
        train_rows = train_rows[:config.limit_train]
    val_rows = data.indices("val")[:config.limit_val] if config.limit_val else data.indices("val")
    if len(train_rows) == 0:
        raise DriveValueError(f"{config.data}: no training samples")

    extra = {}
    needs_encoder = getattr(stage, "needs_encoder", False)
    if config.encoder and not (needs_encoder or getattr(stage, "takes_encoder", False)):
        raise DriveValueError(f"stage {stage.name!r} trains its own encoders: leave out --encoder")
    if needs_encoder and not config.encoder:
        raise DriveValueError(f"stage {stage.name!r} reuses another stage's frozen encoders: pass --encoder MODEL.pt")
    if config.encoder:
        encoders, digest = frozen_encoders(config.encoder)
        extra = {"encoder_digest": digest}
        model = stage.build(config.model, encoders)
    else:
        model = stage.build(config.model)
    last = out / "last.pt"
    if config.init and not last.exists():
        _start_from(model, config)
    if hasattr(stage, "prepare"):  # data statistics the model keeps, from this run's data (a resume overwrites them)
        stage.prepare(model, arrays, train_rows)
    params = [p for p in model.parameters() if p.requires_grad]
    steps_per_epoch = max(1, (len(train_rows) // world) // config.batch_size)
    total_steps = steps_per_epoch * config.epochs
    if config.max_steps:
        total_steps = min(total_steps, config.max_steps)
    opt = torch.optim.AdamW(params, lr=config.lr, weight_decay=config.weight_decay)
    warmup = min(200, max(1, total_steps // 20))
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda s: min(1.0, (s + 1) / warmup) * 0.5 * (1 + math.cos(math.pi * min(1.0, s / max(1, total_steps)))))

    average = WeightAverage(model, config.ema) if config.ema else None
    start_epoch, best, best_metrics, step = 0, -math.inf, {}, 0
    if last.exists():
        ck = load_checkpoint(last, config.stage)
        model.load_state_dict(ck["state"], strict=False)
        opt.load_state_dict(ck["optimizer"])
        sched.load_state_dict(ck["scheduler"])
        if average is not None:
            average.load_state_dict(ck["weight_average"])
        start_epoch, best, best_metrics, step = ck["epoch"] + 1, ck["best"], ck["metrics"], ck["step"]
        _log(rank, f"resuming {out} at epoch {start_epoch + 1}")

    step_loss = StageLoss(stage, model)
    if world > 1:
        step_loss = torch.nn.parallel.DistributedDataParallel(step_loss, find_unused_parameters=True)

    for epoch in range(start_epoch, config.epochs):
        if config.max_steps and step >= config.max_steps:
            break
        model.train()
        gen = torch.Generator().manual_seed(config.seed * 1000 + epoch)
        order = train_rows[torch.randperm(len(train_rows), generator=gen).numpy()]
        mine = order[rank::world]
        t0, losses = time.perf_counter(), []
        n_batches = steps_per_epoch
        for b in range(n_batches):
            if config.max_steps and step >= config.max_steps:
                break
            rows = mine[b * config.batch_size:(b + 1) * config.batch_size]
            batch = make_batch(arrays, rows)
            if config.mirror:
                batch = mirror_batch(batch, torch.rand(len(rows), generator=gen) < 0.5)
            loss = step_loss(batch, gen)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(params, 1.0)
            opt.step()
            sched.step()
            if average is not None:
                average.update(model)
            step += 1
            losses.append(float(loss.detach()))
            if rank == 0 and (b % 20 == 0 or b == n_batches - 1):
                rate = (b + 1) / (time.perf_counter() - t0)
                print(f"\r{config.stage} epoch {epoch + 1}/{config.epochs} batch {b + 1}/{n_batches} "
                      f"loss {np.mean(losses[-20:]):.4f} ({rate:.2f} batches/s)", end="", file=sys.stderr, flush=True)
        if rank == 0:
            print(file=sys.stderr)
        if rank == 0:
            with average.applied(model) if average is not None else nullcontext():  # --ema: model.pt is the average
                metrics = evaluate(stage, model, arrays, val_rows, config.batch_size)
                weights = {k: v.clone() for k, v in model.state_dict().items()}
            metrics["train_loss"] = float(np.mean(losses)) if losses else float("nan")
            metrics["epoch_seconds"] = time.perf_counter() - t0
            score = metrics.get(stage.metric, -metrics["train_loss"])
            score = -score if getattr(stage, "lower_is_better", False) else score
            improved = score >= best  # a tie goes to the later, longer-trained epoch
            if improved:
                best, best_metrics = score, dict(metrics, epoch=epoch + 1)
                save_checkpoint(out / "model.pt", {"stage": config.stage, "config": asdict(config),
                                                   "state": weights, "metrics": best_metrics,
                                                   "epoch": epoch, **extra})
            save_checkpoint(last, {"stage": config.stage, "config": asdict(config), "state": model.state_dict(),
                                   "optimizer": opt.state_dict(), "scheduler": sched.state_dict(), "epoch": epoch, "step": step,
                                   "best": best, "metrics": best_metrics, **extra,
                                   **({"weight_average": average.state_dict()} if average is not None else {})})
            with open(out / "log.jsonl", "a") as f:
                f.write(json.dumps({"epoch": epoch + 1, "step": step, **metrics}) + "\n")
            _log(rank, f"{config.stage} epoch {epoch + 1}: " + ", ".join(
                f"{k} {v:.4f}" for k, v in metrics.items() if isinstance(v, float)) + (" (best)" if improved else ""))
        if world > 1:
            dist.barrier()
    if world > 1:
        digests = [None] * world
        dist.all_gather_object(digests, state_digest(model.state_dict()))
        if rank == 0:  # every rank must hold the same weights after synchronised steps
            with atomic_output(out / "ddp.json", suffix=".json") as tmp:
                tmp.write_text(json.dumps({"world": world, "weight_digests": digests}))
        dist.barrier()
    return best_metrics


def _start_from(model: torch.nn.Module, config: TrainConfig) -> None:
    """Load the weights of config.init (same stage, same model options) into a new run's model.
    The stage's data statistics are then recomputed from the new run's training rows (`prepare`):
    against the old ones a joint of the new data (an A-pose arm, against T-pose statistics) can
    lie far outside what the diffusion noise covers."""
    payload = load_checkpoint(config.init, config.stage)
    theirs = payload.get("config", {}).get("model", {})
    if theirs != config.model:
        raise DriveValueError(f"{config.init}: trained with model options {theirs}, this run has {config.model}")
    model.load_state_dict({k: v.float() if v.is_floating_point() else v for k, v in payload["state"].items()})


@torch.no_grad()
def evaluate(stage, model, arrays: dict, rows: np.ndarray, batch_size: int) -> dict:
    """Mean of each per-row metric the stage reports over `rows`."""
    model.eval()
    collected: dict[str, list] = {}
    for b in range(0, len(rows), batch_size):
        for k, v in stage.validate(model, make_batch(arrays, rows[b:b + batch_size])).items():
            collected.setdefault(k, []).extend(v)
    model.train()
    return {k: float(np.nanmean(v)) if len(v) else float("nan") for k, v in collected.items()}
