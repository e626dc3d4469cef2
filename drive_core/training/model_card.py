"""Publish a training run as a shipped model: its best checkpoint, stripped to what inference
needs, and a model card (data, exact command, training time, metrics) written from the run's
own config.json and log.jsonl.
"""

from __future__ import annotations

import json
import os
import platform
import shlex
from pathlib import Path

import torch

from drive_core.errors import DriveFormatError
from drive_core.atomic import write_atomic
from drive_core.rigging.checkpoints import load_checkpoint, save_checkpoint
from drive_core.training.loop import TrainConfig
from drive_core.training.trainset import parse_mix

#: The `drive train` flag of each TrainConfig field that differs from its default.
_FLAGS = {"epochs": "--epochs", "batch_size": "--batch-size", "lr": "--lr", "seed": "--seed", "threads": "--threads",
          "limit_train": "--limit-train", "limit_val": "--limit-val", "max_steps": "--max-steps",
          "encoder": "--encoder", "init": "--init", "ema": "--ema"}
#: Model options and their flags; a True option is a flag without a value.
_MODEL_FLAGS = {"width": "--width", "layers": "--layers", "local_k": "--local-k",
                "self_condition": "--self-condition", "set_loss": "--set-loss"}


def train_command(config: dict) -> str:
    """The `drive train` command line that reproduces a run's config (shell-quoted)."""

    default = TrainConfig(stage="", data="", out="")
    parts = ["drive train", "--data", shlex.quote(config["data"]), "--stage", config["stage"], "--out",
             shlex.quote(config["out"])]
    for field, flag in _FLAGS.items():
        value = config.get(field, getattr(default, field))  # a run older than the field has its default
        if value != getattr(default, field):
            parts += [flag, shlex.quote(str(value))]
    if not config.get("mirror", True):
        parts.append("--no-mirror")
    model = config.get("model", {})
    for field, flag in _MODEL_FLAGS.items():
        if model.get(field) is True:
            parts.append(flag)
        elif field in model and model[field] is not False:
            parts += [flag, str(model[field])]
    return " ".join(parts)


def _dataset_summary(spec: str) -> str:
    """What `drive train --data SPEC` trained on, one clause per dataset folder."""
    return "; ".join(_one_dataset(folder, repeats) for folder, repeats in parse_mix(spec))


def _one_dataset(data_dir: str, repeats: int) -> str:
    try:
        manifest = json.loads((Path(data_dir) / "manifest.json").read_text())
    except (OSError, ValueError):
        return f"`{data_dir}` (manifest not readable here)"
    splits, categories = {}, {}
    for s in manifest.get("samples", []):
        splits[s["split"]] = splits.get(s["split"], 0) + 1
        if "category" in s and s["split"] == "train":
            categories[s["category"]] = categories.get(s["category"], 0) + 1
    source = manifest.get("source", "?")
    if source == "synthetic":  # generator 1 made T-poses only; version 2 records its rest poses
        poses = manifest.get("rest_poses") or ("tpose" if manifest.get("generator") == 1 else "?")
        chibi = ", chibi proportions" if manifest.get("proportions") == "chibi" else ""
        source = f"synthetic (generator {manifest.get('generator')}, rest poses {poses}{chibi})"
    else:
        source = f"rigged files from `{source}`"
        if categories:  # a `drive dataset fetch-real` folder: its data card lists sources and licenses
            source += (" (train: " + ", ".join(f"{n} {k}" for k, n in sorted(categories.items()))
                       + "; sources and licenses: docs/data/real_characters.md)")
    shown = f", training rows shown {repeats}x an epoch" if repeats > 1 else ""
    return (f"`{data_dir}`: {source} dataset, seed {manifest.get('seed')}, "
            f"{manifest.get('splats')} Gaussians per character, views {manifest.get('view_size')} px; "
            + ", ".join(f"{n} {k}" for k, n in sorted(splits.items())) + shown)


def _run_log(run_dir: Path) -> list[dict] | None:
    try:
        return [json.loads(line) for line in (run_dir / "log.jsonl").read_text().splitlines() if line.strip()]
    except (OSError, ValueError):
        return None


def _history_line(config: dict, log: list[dict]) -> str:
    """One run as a card line: its command, epochs, wall time and best validation epoch."""
    stage_metric = next((k for k in ("iou", "l1", "flow_error", "accuracy") if any(k in e for e in log)), None)
    best = ""
    if stage_metric:
        scored = [e for e in log if isinstance(e.get(stage_metric), float)]
        pick = (min if stage_metric in ("l1", "flow_error") else max)(scored, key=lambda e: e[stage_metric]) if scored else None
        best = f", best epoch {pick['epoch']} ({stage_metric} {pick[stage_metric]:.4f})" if pick else ""
    minutes = sum(e.get("epoch_seconds", 0.0) for e in log) / 60
    return f"`{train_command(config)}`: {len(log)} epochs, {minutes:.1f} min{best}"


def training_history(config: dict) -> list[str]:
    """The runs a run was fine-tuned from (`--init` of RUN/model.pt, followed while the run folder
    with its config.json and log.jsonl is here), oldest first, as card lines; a chain that
    reaches a published file, or a folder that is gone, ends with a line saying so."""
    lines, seen = [], set()
    init = config.get("init", "")
    while init:
        run_dir = Path(init).parent
        log = _run_log(run_dir)
        try:
            parent = json.loads((run_dir / "config.json").read_text())
        except (OSError, ValueError):
            parent = None
        if log is None or parent is None or run_dir.resolve() in seen:
            lines.append(f"starts from `{init}`, a published model (no training log beside it)")
            break
        seen.add(run_dir.resolve())
        lines.append(_history_line(parent, log))
        init = parent.get("init", "")
    return lines[::-1]


def publish(run_dir: str | Path, dest: str | Path, title: str, notes: str = "") -> Path:
    """Copy RUN/model.pt to dest (a .pt path) and write dest with a .md suffix as its card."""
    run_dir, dest = Path(run_dir), Path(dest)
    payload = load_checkpoint(run_dir / "model.pt")
    log = _run_log(run_dir)
    if log is None:
        raise DriveFormatError(run_dir / "log.jsonl", "no readable training log")
    keep = {k: payload[k] for k in ("stage", "config", "state", "metrics", "epoch", "encoder_digest") if k in payload}
    # float16 halves the committed files; load_state_dict copies them back into float32 parameters
    keep["state"] = {k: v.to(torch.float16) if v.is_floating_point() else v for k, v in keep["state"].items()}
    config = payload["config"]
    command = train_command(config)  # before anything is written: a failure leaves the old files
    history = training_history(config)
    save_checkpoint(dest, keep)
    seconds = sum(e.get("epoch_seconds", 0.0) for e in log)
    params = sum(v.numel() for k, v in payload["state"].items() if not k.startswith("encoders.") or
                 "encoder_digest" not in payload)
    rows = "\n".join(f"| {e['epoch']} | " + " | ".join(f"{e.get(k, float('nan')):.4f}" for k in _metric_keys(log))
                     + " |" for e in log)
    best = payload.get("metrics", {})
    notes_block = f"{notes}\n" if notes else ""  # the card's own paragraph, before the results link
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
{_history_section(history)}{notes_block}{_results_link(dest)}
"""
    write_atomic(dest.with_suffix(".md"), [card.encode("utf-8")])
    return dest


def _history_section(history: list[str]) -> str:
    if not history:
        return ""
    steps = "\n".join(f"{i}. {line}" for i, line in enumerate(history, 1))
    return f"\n## Training history\n\nThis run continues (`--init`) from these runs, oldest first:\n\n{steps}\n\n"


def _results_link(dest: Path) -> str:
    """A link to docs/results.md when the card is written inside a checkout that has one."""
    for folder in dest.resolve().parents:
        if (folder / "docs" / "results.md").is_file():
            relative = os.path.relpath(folder / "docs" / "results.md", dest.resolve().parent)
            return f"\nInference settings and test figures: [docs/results.md]({relative}).\n"
    return ""


def _metric_keys(log: list[dict]) -> list[str]:
    keys = []
    for e in log:
        for k, v in e.items():
            if k not in ("epoch", "step", "epoch_seconds") and isinstance(v, float) and k not in keys:
                keys.append(k)
    return keys
