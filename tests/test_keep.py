"""Re-sampling part of a rig: the inpainting sampler returns the given tokens exactly, and
`Rigger.rig(keep=...)` / `drive rig --keep` keep every joint outside the re-sampled groups
bit-identical (name, parent, position) while the re-sampled group comes out anew."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from drive_core.cli import main
from drive_core.data.synthetic import T_POSE, generate_character
from drive_core.io import save_gaussians
from drive_core.rig import read_rig
from drive_core.rigging.diffusion import Known, NoiseSchedule
from drive_core.rigging.rigger import Rigger


@pytest.mark.parametrize("mode", ["replace", "x0"])
def test_inpainting_returns_the_given_tokens_and_samples_the_rest(mode):
    schedule = NoiseSchedule()
    target = torch.full((2, 5, 4), 0.3)

    def denoise(x, t):  # a denoiser that heads for 0.3 everywhere, whatever x_t holds
        return torch.full_like(x, 0.3)

    given = torch.randn(2, 5, 4, generator=torch.Generator().manual_seed(1))
    mask = torch.tensor([[True, False, True, False, False]] * 2)
    out = schedule.sample(denoise, (2, 5, 4), 4, torch.Generator().manual_seed(0), Known(mask, given, mode))
    assert torch.equal(out[mask], given[mask])
    assert torch.allclose(out[~mask], target[~mask])
    # the free tokens draw the same noise as without inpainting
    seen = []

    def record(x, t):
        seen.append(x.clone())
        return torch.full_like(x, 0.3)

    schedule.sample(record, (2, 5, 4), 4, torch.Generator().manual_seed(0), Known(mask, given, mode))
    plain = torch.randn(2, 5, 4, generator=torch.Generator().manual_seed(0))
    assert torch.equal(seen[0][~mask], plain[~mask])
    with pytest.raises(ValueError):
        Known(mask, given, "jump")


@pytest.fixture(scope="module")
def rigged():
    character = generate_character(424242, n_splats=20_000, config=T_POSE)
    rigger = Rigger.from_pretrained(threads=2)
    return rigger, character, rigger.rig(character.gaussians)


def _joint(sk, name):
    i = sk.index(name)
    parent = sk.parents[i]
    return sk.positions[i].tobytes(), sk.groups[i], None if parent < 0 else sk.names[parent]


@pytest.mark.parametrize("resample", [("hair",), ("cloth",)])
def test_keep_leaves_every_other_joint_bit_identical(rigged, resample):
    rigger, character, first = rigged
    sk = first.rig.skeleton
    assert set(resample) <= set(sk.groups)  # the character has joints of the re-sampled group
    again = rigger.rig(character.gaussians, seed=3, keep=sk, resample=resample).rig.skeleton
    kept = [n for n, g in zip(sk.names, sk.groups) if g not in resample]
    for name in kept:
        assert _joint(again, name) == _joint(sk, name), name
    new = [i for i, g in enumerate(again.groups) if g in resample]
    assert new and all(again.names[i] not in kept for i in new)
    assert all(again.groups[i] in resample for i in range(len(again)) if again.names[i] not in kept)
    # the re-sampled joints differ from the first seed's, and sit on the character
    old = sk.positions[[i for i, g in enumerate(sk.groups) if g in resample]]
    assert not (len(old) == len(new) and np.array_equal(old, again.positions[new]))
    span = character.gaussians.means.max(axis=0) - character.gaussians.means.min(axis=0)
    d = np.linalg.norm(again.positions[new][:, None] - character.gaussians.means[None, ::20], axis=-1).min(axis=1)
    assert d.max() < 0.05 * span[1]


def test_fill_re_samples_a_region_keeping_the_rest_of_its_group(rigged):
    """fill=True keeps every joint of KEEP, the re-sampled group's other chains included, and
    adds new joints of that group only where KEEP has none: here where one tip was."""
    rigger, character, first = rigged
    sk = first.rig.skeleton
    group = max(("hair", "cloth"), key=sk.groups.count)
    members = [i for i, g in enumerate(sk.groups) if g == group]
    tips = [i for i in members if not any(sk.parents[j] == i and sk.groups[j] == group for j in range(len(sk)))]
    keep, _ = sk.subset(np.array([j != tips[0] for j in range(len(sk))], dtype=bool))  # redo one tip
    assert keep.groups.count(group) > 0  # other joints of the group are there to keep
    again = rigger.rig(character.gaussians, seed=3, keep=keep, resample=(group,), fill=True).rig.skeleton
    for name in keep.names:
        assert _joint(again, name) == _joint(keep, name), name
    new = [i for i, n in enumerate(again.names) if n not in keep.names]
    assert all(again.groups[i] == group for i in new)


def test_keep_option(tmp_path, capsys):
    character = generate_character(424242, n_splats=6_000, config=T_POSE)
    src = tmp_path / "c.ply"
    save_gaussians(src, character.gaussians)
    assert main(["rig", str(src), "-o", str(tmp_path / "a.rig.json")]) == 0
    assert main(["rig", str(src), "--keep", str(tmp_path / "a.rig.json"), "--resample", "hair", "--seed", "5",
                 "-o", str(tmp_path / "b.rig.json")]) == 0
    capsys.readouterr()
    a, b = read_rig(tmp_path / "a.rig.json").skeleton, read_rig(tmp_path / "b.rig.json").skeleton
    for name, group in zip(a.names, a.groups):
        if group != "hair":
            assert _joint(b, name) == _joint(a, name)
    assert main(["rig", str(src), "--keep", str(tmp_path / "a.rig.json"), "--resample", "fur"]) == 2
    assert "--resample 'fur'" in capsys.readouterr().err
