"""Density of the secondary joints: the threshold rule against hand-computed cases, nesting by
construction, the default equal to the expected-IoU consensus, and re-decoding a shipped rig's
cached samples without the model (per group, every density, the `--density` option)."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest
import torch

from drive_core.cli import main
from drive_core.data.synthetic import T_POSE, generate_character
from drive_core.errors import DriveValueError
from drive_core.io import save_gaussians
from drive_core.rig import read_rig
from drive_core.rigging.consensus import (Clusters, consensus_joints, density_choice, density_threshold,
                                          sample_clusters)
from drive_core.rigging.decoding import decode
from drive_core.rigging.gsdiff import SECONDARY_GROUPS
from drive_core.rigging.rigger import Rigger

GROUPS = SECONDARY_GROUPS


def _clusters(p, groups, chosen):
    p = np.asarray(p, float)
    return Clusters(np.zeros((len(p), 3)), p, np.asarray(groups, np.int64), np.asarray(chosen, bool))


def test_threshold_runs_from_one_through_the_default_to_zero():
    assert density_threshold(0.4, 0.0) == 1.0
    assert density_threshold(0.4, 0.5) == pytest.approx(0.4)
    assert density_threshold(0.4, 0.25) == pytest.approx(0.7)   # halfway from 0.4 up to 1
    assert density_threshold(0.4, 0.75) == pytest.approx(0.2)   # halfway from 0.4 down to 0
    assert density_threshold(0.4, 1.0) == 0.0


def test_density_choice_by_hand():
    # p = 1, .8, .7, .1 (sum 2.6): the expected-IoU choice keeps the first three (tau0 = 0.7)
    c = _clusters([1.0, 0.8, 0.7, 0.1], [0, 0, 1, 1], [True, True, True, False])
    assert density_choice(c, None, GROUPS).tolist() == [True, True, True, False]
    assert density_choice(c, 0.5, GROUPS).tolist() == [True, True, True, False]
    assert density_choice(c, 0.0, GROUPS).tolist() == [True, False, False, False]      # tau 1
    assert density_choice(c, 0.3, GROUPS).tolist() == [True, False, False, False]      # tau 0.82: p .8 out
    assert density_choice(c, 0.4, GROUPS).tolist() == [True, True, False, False]       # tau 0.76
    assert density_choice(c, 0.95, GROUPS).tolist() == [True, True, True, True]        # tau 0.07
    assert density_choice(c, 0.9, GROUPS).tolist() == [True, True, True, False]        # tau 0.14
    # per group: hair strict, cloth everything; a group not named keeps the default
    assert density_choice(c, {"hair": 0.0, "cloth": 1.0}, GROUPS).tolist() == [True, False, True, True]
    assert density_choice(c, {"cloth": 0.0}, GROUPS).tolist() == [True, True, False, False]
    with pytest.raises(DriveValueError, match="unknown group"):
        density_choice(c, {"fur": 0.3}, GROUPS)
    with pytest.raises(DriveValueError, match="outside"):
        density_choice(c, 1.5, GROUPS)


def test_kept_sets_are_nested_in_density_for_random_clusters():
    rng = np.random.default_rng(0)
    densities = np.linspace(0.0, 1.0, 41)
    for _ in range(200):
        n = int(rng.integers(0, 30))
        p = rng.integers(1, 49, n) / 48
        chosen = np.zeros(n, bool)
        if n and rng.random() < 0.8:  # the default: a top-k by p
            chosen[np.argsort(-p, kind="stable")[:int(rng.integers(1, n + 1))]] = True
        c = _clusters(p, rng.integers(0, 3, n), chosen)
        kept = [density_choice(c, float(d), GROUPS) for d in densities]
        for lower, higher in zip(kept, kept[1:]):
            assert not (lower & ~higher).any()  # nothing kept at a lower density is dropped at a higher one


def _samples(spots, support, r=10, slots=6, seed=0):
    rng = np.random.default_rng(seed)
    pos = np.zeros((r, slots, 3))
    exists = np.zeros((r, slots), dtype=bool)
    groups = np.zeros((r, slots), dtype=np.int64)
    for i in range(r):
        present = [j for j in range(len(spots)) if i < support[j]]
        for s in range(slots):
            if present:
                j = present[s] if s < len(present) else present[0]
                pos[i, s] = spots[j] + rng.normal(0, 0.002, 3)
                exists[i, s] = True
                groups[i, s] = j % 3
    return pos, groups, exists


def test_sample_clusters_holds_the_consensus_as_its_default():
    spots = np.array([[0.0, 0.9, 0.0], [0.1, 0.8, 0.0], [0.2, 0.7, 0.0], [-0.1, 0.6, 0.0]])
    pos, groups, exists = _samples(spots, [10, 8, 7, 1])
    c = sample_clusters(pos, groups, exists, spots, 0.025, 0.02, 3)
    assert sorted(c.p.tolist()) == [0.1, 0.7, 0.8, 1.0]
    joints, _ = consensus_joints(torch.tensor(pos), torch.tensor(groups), torch.tensor(exists),
                                 torch.tensor(spots), 0.025, 0.02, 3)
    np.testing.assert_array_equal(np.sort(c.centres[c.chosen], axis=0), np.sort(joints.numpy(), axis=0))


@pytest.fixture(scope="module")
def rigged():
    character = generate_character(424242, n_splats=20_000, config=T_POSE)
    rigger = Rigger.from_pretrained(threads=2)
    return rigger, character, rigger.rig(character.gaussians)


def test_decoding_the_cached_samples_reproduces_the_rig_and_grows_with_density(rigged):
    _, _, result = rigged
    sk = result.rig.skeleton
    again = decode(result.samples)
    assert again.names == sk.names and np.array_equal(again.positions, sk.positions)
    assert np.array_equal(again.parents, sk.parents)
    counts = [len(decode(result.samples, d)) for d in np.linspace(0, 1, 11)]
    assert counts == sorted(counts) and counts[0] < len(sk) < counts[-1]
    assert counts[5] == len(sk)
    t0 = time.perf_counter()
    for d in (0.0, 0.5, 1.0):
        decode(result.samples, d)
    assert (time.perf_counter() - t0) / 3 < 0.2
    # one group's density leaves the other group's joints as they were
    hair_only = decode(result.samples, {"hair": 1.0})
    assert hair_only.groups.count("cloth") == sk.groups.count("cloth")
    assert hair_only.groups.count("hair") >= sk.groups.count("hair")


def test_density_and_predictor_options(tmp_path, capsys):
    character = generate_character(424242, n_splats=6_000, config=T_POSE)
    src = tmp_path / "c.ply"
    save_gaussians(src, character.gaussians)
    counts = []
    for density in ("0", "hair=1,cloth=1"):
        assert main(["rig", str(src), "-o", str(tmp_path / f"d{density}.rig.json"), "--density", density]) == 0
        counts.append(json.loads(capsys.readouterr().out)["joints"])
    assert counts[0] < counts[1]
    assert main(["rig", str(src), "-o", str(tmp_path / "r.rig.json"), "--predictor", "regression"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["joints"] == len(read_rig(tmp_path / "r.rig.json").skeleton) >= 25
    assert main(["rig", str(src), "--density", "fur=0.2"]) == 2
    assert "unknown group 'fur'" in capsys.readouterr().err


def test_redecoding_keeps_the_joints_edited_by_hand(rigged):
    from drive_core.rigging.decoding import redecode

    _, _, result = rigged
    sk = result.rig.skeleton
    assert redecode(sk, sk, result.samples, 1.0).names == decode(result.samples, 1.0).names  # nothing edited
    moved = next(i for i, g in enumerate(sk.groups) if g != "body")
    positions = sk.positions.copy()
    positions[moved] += 0.01
    positions[sk.index("J_Bip_C_Head")] += 0.005
    edited = type(sk)(sk.names, sk.parents, positions, sk.groups)
    for density in (0.0, 1.0):
        out = redecode(edited, sk, result.samples, density)
        for j in (moved, sk.index("J_Bip_C_Head")):
            i = out.index(sk.names[j])
            assert np.array_equal(out.positions[i], positions[j])
    assert len(redecode(edited, sk, result.samples, 0.0)) <= len(redecode(edited, sk, result.samples, 1.0))
