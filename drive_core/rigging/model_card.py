"""Publish a training run as a shipped model: its best checkpoint, stripped to what inference
needs, and a model card (data, exact command, training time, metrics) written from the run's
own config.json and log.jsonl.
"""

from __future__ import annotations

import json
import platform
from pathlib import Path

import torch

from drive_core.errors import DriveFormatError
from drive_core.io.atomic import write_atomic
from drive_core.rigging.checkpoints import load_checkpoint, save_checkpoint

#: The `drive train` flag of each TrainConfig field that differs from its default.
_FLAGS = {"epochs": "--epochs", "batch_size": "--batch-size", "lr": "--lr", "seed": "--seed", "threads": "--threads",
          "limit_train": "--limit-train", "limit_val": "--limit-val", "max_steps": "--max-steps",
          "encoder": "--encoder", "init": "--init", "ema": "--ema"}
#: Model options and their flags; a True option is a flag without a value.
_MODEL_FLAGS = {"width": "--width", "layers": "--layers", "local_k": "--local-k",
                "self_condition": "--self-condition", "set_loss": "--set-loss"}


def train_command(config: dict) -> str:
    """The `drive train` command line that reproduces a run's config."""
    from drive_core.train import TrainConfig

    default = TrainConfig(stage="", data="", out="")
    parts = ["drive train", "--data", config["data"], "--stage", config["stage"], "--out", config["out"]]
    for field, flag in _FLAGS.items():
        value = config.get(field, getattr(default, field))  # a run older than the field has its default
        if value != getattr(default, field):
            parts += [flag, str(value)]
    if not config.get("mirror", True):
        parts.append("--no-mirror")
    model = config.get("model", {})
    for field, flag in _MODEL_FLAGS.items():
        if model.get(field) is True:
            parts.append(flag)
        elif field in model and model[field] is not False:
            parts += [flag, str(model[field])]
    return " ".join(parts)


def _dataset_summary(data_dir: str) -> str:
    try:
        manifest = json.loads((Path(data_dir) / "manifest.json").read_text())
    except (OSError, ValueError):
        return f"`{data_dir}` (manifest not readable here)"
    splits = {}
    for s in manifest.get("samples", []):
        splits[s["split"]] = splits.get(s["split"], 0) + 1
    source = manifest.get("source", "?")
    if source == "synthetic":  # generator 1 made T-poses only; version 2 records its rest poses
        poses = manifest.get("rest_poses") or ("tpose" if manifest.get("generator") == 1 else "?")
        source = f"synthetic (generator {manifest.get('generator')}, rest poses {poses})"
    return (f"`{data_dir}`: {source} dataset, seed {manifest.get('seed')}, "
            f"{manifest.get('splats')} Gaussians per character, views {manifest.get('view_size')} px; "
            + ", ".join(f"{n} {k}" for k, n in sorted(splits.items())))


def publish(run_dir: str | Path, dest: str | Path, title: str, notes: str = "") -> Path:
    """Copy RUN/model.pt to dest (a .pt path) and write dest with a .md suffix as its card."""
    run_dir, dest = Path(run_dir), Path(dest)
    payload = load_checkpoint(run_dir / "model.pt")
    try:
        log = [json.loads(line) for line in (run_dir / "log.jsonl").read_text().splitlines() if line.strip()]
    except (OSError, ValueError) as exc:
        raise DriveFormatError(run_dir / "log.jsonl", f"no readable training log: {exc}") from None
    keep = {k: payload[k] for k in ("stage", "config", "state", "metrics", "epoch", "encoder_digest") if k in payload}
    # float16 halves the committed files; load_state_dict copies them back into float32 parameters
    keep["state"] = {k: v.to(torch.float16) if v.is_floating_point() else v for k, v in keep["state"].items()}
    config = payload["config"]
    command = train_command(config)  # before anything is written: a failure leaves the old files
    save_checkpoint(dest, keep)
    seconds = sum(e.get("epoch_seconds", 0.0) for e in log)
    params = sum(v.numel() for k, v in payload["state"].items() if not k.startswith("encoders.") or
                 "encoder_digest" not in payload)
    rows = "\n".join(f"| {e['epoch']} | " + " | ".join(f"{e.get(k, float('nan')):.4f}" for k in _metric_keys(log))
                     + " |" for e in log)
    best = payload.get("metrics", {})
    card = f"""# {title}

* **Stage:** `{config['stage']}` — file `{dest.name}` ({dest.stat().st_size / 1e6:.2f} MB, {params:,} parameters
  trained in this stage{'; its encoders are kept frozen from ' + config['encoder'] + ', digest '
                         + payload['encoder_digest'] if 'encoder_digest' in payload else ''}).
* **Data:** {_dataset_summary(config['data'])}.
* **Command:** `{command}`
* **Training time:** {seconds / 60:.1f} min over {len(log)} epochs on {platform.machine()} CPU
  ({config['threads']} torch thread(s); other jobs shared the machine, so this is an upper bound).
* **Best epoch:** {best.get('epoch')} — validation ({config.get('limit_val') or 'all'} samples):
  {', '.join(f'{k} {v:.4f}' for k, v in best.items() if isinstance(v, float))}.

| epoch | {' | '.join(_metric_keys(log))} |
|---|{'---|' * len(_metric_keys(log))}
{rows}
{notes}
"""
    write_atomic(dest.with_suffix(".md"), [card.encode("utf-8")])
    return dest


def _metric_keys(log: list[dict]) -> list[str]:
    keys = []
    for e in log:
        for k, v in e.items():
            if k not in ("epoch", "step", "epoch_seconds") and isinstance(v, float) and k not in keys:
                keys.append(k)
    return keys
