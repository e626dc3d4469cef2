"""The package layers of docs/architecture.md, as the import-linter contracts in pyproject.toml:
the tree keeps them, and an import that points up breaks them."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
LINT = Path(sys.executable).with_name("lint-imports")


def lint(root: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(root))
    return subprocess.run([str(LINT), str(root / "pyproject.toml"), "--no-cache"], cwd=root, env=env,
                          capture_output=True, text=True, timeout=120)


def test_the_tree_keeps_every_layer_contract():
    result = lint(ROOT)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-2000:]
    assert "0 broken" in result.stdout


def test_an_upward_import_breaks_the_contracts(tmp_path):
    for package in ("drive_core", "app"):
        shutil.copytree(ROOT / package, tmp_path / package, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    rig = tmp_path / "drive_core" / "rig.py"
    rig.write_text(rig.read_text() + "\n\ndef _upward():\n    from drive_core.rigging.rigger import Rigger\n")
    motion = tmp_path / "drive_core" / "animation" / "retarget.py"
    motion.write_text(motion.read_text() + "\n\ndef _sideways():\n    from drive_core.io.bvh import read_bvh\n")
    result = lint(tmp_path)
    assert result.returncode != 0
    assert "drive_core.rig is not allowed to import drive_core.rigging" in result.stdout
    assert "drive_core.animation.retarget" in result.stdout and "drive_core.io.bvh" in result.stdout
