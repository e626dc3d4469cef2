"""The exported GLBs import into Blender (Debian's `blender`, headless) with an armature, the
vertex groups and the action. Skipped where Blender is not installed."""

from __future__ import annotations

import json
import shutil
import subprocess

import pytest

from drive_core.cli import main
from rigged_fixtures import WALK, write_rigged_character

BLENDER = shutil.which("blender")
pytestmark = pytest.mark.skipif(BLENDER is None, reason="Blender is not installed (apt-get install blender python3-numpy)")

# Debian's Blender 3.4 glTF importer still uses numpy.bool, removed in numpy 2.
SCRIPT = """
import json, sys, numpy
numpy.bool = getattr(numpy, "bool", bool)
import bpy
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.import_scene.gltf(filepath=sys.argv[-2])
report = {"armatures": [], "meshes": [], "actions": [a.name for a in bpy.data.actions]}
for ob in bpy.data.objects:
    if ob.type == "ARMATURE":
        report["armatures"].append(len(ob.data.bones))
    if ob.type == "MESH":
        report["meshes"].append({"vertices": len(ob.data.vertices), "groups": len(ob.vertex_groups),
                                 "armature_modifier": any(m.type == "ARMATURE" for m in ob.modifiers)})
open(sys.argv[-1], "w").write(json.dumps(report))
"""


def blender_report(glb, tmp_path) -> dict:
    script, out = tmp_path / "inspect.py", tmp_path / "report.json"
    script.write_text(SCRIPT)
    proc = subprocess.run([BLENDER, "-b", "--factory-startup", "--python", str(script), "--", str(glb), str(out)],
                          capture_output=True, text=True, timeout=240)
    assert out.exists(), f"Blender failed ({proc.returncode}):\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return json.loads(out.read_text())


@pytest.fixture(scope="module")
def rigged(tmp_path_factory):
    return write_rigged_character(tmp_path_factory.mktemp("blender"))


@pytest.mark.parametrize("kind", ["splats", "mesh"])
def test_glb_imports_with_armature_vertex_groups_and_action(rigged, tmp_path, kind):
    source, rig = (rigged.splats, rigged.splat_rig) if kind == "splats" else (rigged.mesh, rigged.mesh_rig)
    glb = tmp_path / f"{kind}.glb"
    assert main(["export", "glb", str(source), "--rig", str(rig), "--motion", str(WALK), "-o", str(glb)]) == 0
    report = blender_report(glb, tmp_path)
    joints = len(rigged.character.skeleton)
    assert report["armatures"] == [joints]
    assert len(report["actions"]) >= 1
    (mesh,) = report["meshes"]
    assert mesh["armature_modifier"] and mesh["groups"] == joints
    expected = len(rigged.character.gaussians) if kind == "splats" else None
    if expected is not None:
        assert mesh["vertices"] == expected
