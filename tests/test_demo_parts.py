"""The shipped rigger on the bundled demo character: its hair joints sit on the hair splats and
its cloth chains on the skirt, told by the demo's part colours (drive_core.data.demo_character)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from drive_core.data import demo_character as demo

REPO = Path(__file__).resolve().parents[1]


def _bench():
    spec = importlib.util.spec_from_file_location("demo_parts", REPO / "bench" / "demo_parts.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_each_splat_gets_the_part_of_its_colour():
    colors = np.array([demo.HAIR, demo.SKIRT, np.array(demo.SKIN) * 0.98])
    assert demo.splat_parts(colors).tolist() == ["hair", "skirt", "skin"]


@pytest.mark.gl  # the rigger renders the four views
def test_the_demo_hair_joints_are_on_hair_and_four_chains_on_the_skirt():
    from drive_core.io import load_gaussians
    from drive_core.rigging.rigger import Rigger

    g = load_gaussians(REPO / "assets" / "demo" / "demo_character.ply")
    rig = Rigger.from_pretrained(threads=2).rig(g, seed=0).rig
    report = _bench().report(rig, g.means, g.base_colors)
    hair = report["hair"]
    assert hair["joints"] >= 20
    assert hair["on_part"] == {"hair": hair["joints"]}, hair["on_part"]
    assert report["cloth"]["chains_on_skirt"] >= 4, report["cloth"]
