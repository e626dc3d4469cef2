"""`drive train`: a run writes config, checkpoints and a log, resumes, loads with weights_only,
and runs under torchrun with two DDP processes whose weights stay identical."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
import torch

from drive_core.cli import main
from drive_core.errors import DriveFormatError
from drive_core.rigging.checkpoints import load_checkpoint
from drive_core.training.model_card import train_command


def _train(data, out, *extra) -> int:
    return main(["train", "--data", str(data), "--stage", "body", "--out", str(out), "--batch-size", "4",
                 "--threads", "1", "--limit-val", "2", "--width", "32", "--layers", "1", *extra])


def test_run_writes_checkpoints_and_resumes(tiny_dataset, tmp_path, capsys):
    run = tmp_path / "run"
    assert _train(tiny_dataset, run, "--epochs", "1") == 0
    assert {p.name for p in run.iterdir()} >= {"config.json", "last.pt", "model.pt", "log.jsonl"}
    ck = torch.load(run / "model.pt", weights_only=True)
    assert ck["stage"] == "body" and "iou" in ck["metrics"] and "cd_j2j" in ck["metrics"]
    assert _train(tiny_dataset, run, "--epochs", "2") == 0  # resumes at epoch 2
    lines = [json.loads(x) for x in (run / "log.jsonl").read_text().splitlines()]
    assert [x["epoch"] for x in lines] == [1, 2]
    assert lines[1]["step"] == 2 * lines[0]["step"]


def test_changed_settings_are_refused(tiny_dataset, tmp_path, capsys):
    run = tmp_path / "run"
    assert _train(tiny_dataset, run, "--epochs", "1") == 0
    assert _train(tiny_dataset, run, "--epochs", "1", "--lr", "0.5") == 2
    assert "other settings" in capsys.readouterr().err


def test_init_starts_a_run_from_a_checkpoint(tiny_dataset, tmp_path, capsys):
    """With lr 0 a run started from a checkpoint on the same data keeps its weights (its data
    statistics are recomputed, and equal); other model options or another stage's checkpoint
    are refused."""
    base = tmp_path / "base"
    assert _train(tiny_dataset, base, "--epochs", "1") == 0
    tuned = tmp_path / "tuned"
    assert _train(tiny_dataset, tuned, "--epochs", "1", "--lr", "0", "--init", str(base / "model.pt")) == 0
    a, b = (load_checkpoint(r / "model.pt")["state"] for r in (base, tuned))
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    config = json.loads((tuned / "config.json").read_text())
    assert config["init"] == str(base / "model.pt")
    assert f"--init {base / 'model.pt'}" in train_command(config)  # a model card's command repeats it
    assert _train(tiny_dataset, tmp_path / "wide", "--epochs", "1", "--width", "64", "--init",
                  str(base / "model.pt")) == 2
    assert "model options" in capsys.readouterr().err
    assert main(["train", "--data", str(tiny_dataset), "--stage", "regression", "--out", str(tmp_path / "r"),
                 "--threads", "1", "--init", str(base / "model.pt")]) == 2


def test_ema_run_saves_the_average_and_resumes_it(tiny_dataset, tmp_path):
    """--ema: model.pt holds the weight average (not last.pt's raw weights), last.pt holds the
    average's state, a resumed run carries it on, and the card's command repeats the flag."""
    run = tmp_path / "ema"
    assert _train(tiny_dataset, run, "--epochs", "1", "--ema", "0.9") == 0
    best, last = load_checkpoint(run / "model.pt"), load_checkpoint(run / "last.pt")
    average = last["weight_average"]
    assert average["updates"] == last["step"] > 0
    moved = [k for k in average["shadow"] if not torch.equal(average["shadow"][k], last["state"][k])]
    assert moved  # the average lags the raw weights
    assert all(torch.allclose(best["state"][k].float(), average["shadow"][k].float(), atol=1e-3) for k in moved)
    assert "--ema 0.9" in train_command(json.loads((run / "config.json").read_text()))
    assert _train(tiny_dataset, run, "--epochs", "2", "--ema", "0.9") == 0
    resumed = load_checkpoint(run / "last.pt")
    assert resumed["weight_average"]["updates"] == resumed["step"] == 2 * last["step"]


def test_checkpoint_of_other_stage_or_junk_is_refused(tiny_dataset, tmp_path):
    run = tmp_path / "run"
    _train(tiny_dataset, run, "--epochs", "1")
    with pytest.raises(DriveFormatError, match="expected 'skin'"):
        load_checkpoint(run / "model.pt", "skin")
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(DriveFormatError, match="junk.pt"):
        load_checkpoint(junk)


def test_torchrun_two_processes_keep_identical_weights(tiny_dataset, tmp_path):
    run = tmp_path / "ddp"
    env = dict(os.environ, OMP_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2", "--master_port", "29517",
           "-m", "drive_core.cli", "train", "--data", str(tiny_dataset), "--stage", "body", "--out", str(run),
           "--batch-size", "2", "--threads", "2", "--limit-val", "2", "--width", "32", "--layers", "1",
           "--max-steps", "3", "--epochs", "1"]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    ddp = json.loads((run / "ddp.json").read_text())
    assert ddp["world"] == 2
    assert len(set(ddp["weight_digests"])) == 1
    assert load_checkpoint(run / "model.pt", "body")["epoch"] == 0


def test_publish_writes_a_small_checkpoint_and_its_card(tiny_dataset, tmp_path, capsys):
    run = tmp_path / "run"
    assert _train(tiny_dataset, run, "--epochs", "1") == 0
    dest = tmp_path / "models" / "body.pt"
    assert main(["publish", str(run), "--to", str(dest), "--title", "Test body"]) == 0
    ck = torch.load(dest, weights_only=True)
    assert ck["stage"] == "body" and "optimizer" not in ck
    assert all(v.dtype in (torch.float16, torch.int64, torch.bool) for v in ck["state"].values())
    card = dest.with_suffix(".md").read_text()
    assert card.startswith("# Test body")
    assert f"drive train --data {tiny_dataset} --stage body --out {run} --epochs 1 --batch-size 4" in card
    assert "--width 32 --layers 1" in card and "| 1 |" in card
    assert "synthetic (generator 3, rest poses random) dataset, seed 3" in card  # what the data was


def test_a_fine_tuned_models_card_lists_the_runs_it_continues(tiny_dataset, tmp_path):
    """Two --init hops: the card names both earlier runs, oldest first, with their commands and
    epoch counts, read from the run folders (no prose passed in)."""
    first, second, third = (tmp_path / name for name in ("first", "second", "third"))
    assert _train(tiny_dataset, first, "--epochs", "1") == 0
    assert _train(tiny_dataset, second, "--epochs", "1", "--init", str(first / "model.pt")) == 0
    assert _train(tiny_dataset, third, "--epochs", "1", "--init", str(second / "model.pt")) == 0
    dest = tmp_path / "models" / "body.pt"
    assert main(["publish", str(third), "--to", str(dest), "--title", "Tuned"]) == 0
    card = dest.with_suffix(".md").read_text()
    history = card.split("## Training history", 1)[1]
    one, two = history.index(f"--out {first} "), history.index(f"--out {second} ")
    assert one < two and f"--init {first / 'model.pt'}" in history[two - 200:]
    assert history.count(": 1 epochs,") == 2


def test_training_options_travel_with_a_published_model(untrained_models, tiny_dataset, tmp_path):
    """A secondary model trained with --self-condition --set-loss: its card's command repeats
    both flags and the rigger builds the self-conditioned head from the checkpoint."""
    import shutil

    from drive_core.rigging.rigger import Rigger

    models = tmp_path / "models"
    shutil.copytree(untrained_models, models)
    run = tmp_path / "run"
    assert _train(tiny_dataset, run, "--stage", "other", "--max-steps", "1", "--self-condition", "--set-loss") == 0
    assert main(["publish", str(run), "--to", str(models / "other.pt")]) == 0
    card = (models / "other.md").read_text()
    assert "--stage other" in card and "--self-condition --set-loss" in card
    config = load_checkpoint(models / "other.pt", "other")["config"]["model"]
    assert config["self_condition"] is True and config["set_loss"] is True
    head = Rigger.from_pretrained(models).models["other"].head
    assert head.config.self_condition and head.config.set_loss


@pytest.mark.parametrize("stage, baseline", [("body", "regression"), ("other", "other_regression")])
def test_gsdiff_can_keep_the_baselines_encoders_frozen(untrained_models, tiny_dataset, tmp_path, capsys, stage,
                                                       baseline):
    """`--stage body|other --encoder X.pt` trains only the head: after two steps at a high rate
    the encoders still equal X's, the card says so, and the rigger loads the model with them.
    The baseline's head trains on them too; a stage that only trains its own encoders refuses --encoder."""
    import shutil

    from drive_core.rigging.rigger import Rigger

    source = untrained_models / "baselines" / f"{baseline}.pt"
    run = tmp_path / "run"
    assert _train(tiny_dataset, run, "--stage", stage, "--max-steps", "2", "--lr", "0.1",
                  "--encoder", str(source)) == 0
    trained, given = (load_checkpoint(p)["state"] for p in (run / "model.pt", source))
    encoder_keys = [k for k in given if k.startswith("encoders.")]
    assert encoder_keys and all(torch.equal(trained[k].float(), given[k].float()) for k in encoder_keys)
    head_keys = [k for k in trained if k.startswith("head.") and trained[k].is_floating_point()]
    untrained_head = load_checkpoint(untrained_models / f"{stage}.pt")["state"]
    assert any(not torch.equal(trained[k].float(), untrained_head[k].float()) for k in head_keys)

    models = tmp_path / "models"
    shutil.copytree(untrained_models, models)
    assert main(["publish", str(run), "--to", str(models / f"{stage}.pt")]) == 0
    assert f"--encoder {source}" in (models / f"{stage}.md").read_text()
    rigger = Rigger.from_pretrained(models)
    encoders = rigger.models[stage].encoders.state_dict()
    assert all(torch.equal(encoders[k[len("encoders."):]].float(), given[k].float()) for k in encoder_keys)
    from drive_core.data.synthetic import generate_character

    assert len(rigger.rig(generate_character(5, n_splats=3000).gaussians).rig.skeleton.names) >= 25

    # the baseline's head alone can be trained on (its own) frozen encoders too: the control for
    # a GSDiff head given extra epochs on them
    control = tmp_path / "control"
    assert _train(tiny_dataset, control, "--stage", baseline, "--max-steps", "2", "--lr", "0.1",
                  "--encoder", str(source), "--init", str(source)) == 0
    tuned = load_checkpoint(control / "model.pt")["state"]
    assert all(torch.equal(tuned[k].float(), given[k].float()) for k in encoder_keys)
    assert any(not torch.equal(tuned[k].float(), given[k].float()) for k in tuned if k.startswith("head."))
    assert main(["train", "--data", str(tiny_dataset), "--stage", "orientation", "--out", str(tmp_path / "o"),
                 "--threads", "1", "--encoder", str(source)]) == 2
    assert "trains its own encoders" in capsys.readouterr().err


def test_a_training_mix_stacks_datasets_and_repeats_their_training_rows(tiny_dataset):
    from drive_core.training.trainset import load_trainset, load_training_mix, parse_mix

    assert parse_mix(f"{tiny_dataset}*3, other") == [(str(tiny_dataset), 3), ("other", 1)]
    with pytest.raises(DriveFormatError, match="repeat count"):
        parse_mix(f"{tiny_dataset}*0")
    one = load_trainset(tiny_dataset, progress=False)
    mix, rows = load_training_mix(f"{tiny_dataset}*2,{tiny_dataset}", progress=False)
    n, train = len(one), one.indices("train")
    assert len(mix) == 2 * n
    np.testing.assert_array_equal(rows, np.concatenate([train, train, train + n]))
    np.testing.assert_array_equal(mix.arrays["joints"][n:], one.arrays["joints"])
    assert list(mix.indices("val")) == list(one.indices("val")) + list(one.indices("val") + n)
