"""A wheel carries the shaders, the demo asset, the motions and the models, and an installed copy
finds them."""

import subprocess
import sys
import venv

import pytest

from tests.conftest import REPO_ROOT


@pytest.mark.slow
def test_installed_wheel_finds_shaders_and_assets(tmp_path):
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(tmp_path / "dist"), str(REPO_ROOT)],
                   check=True, cwd=tmp_path)
    wheel = next((tmp_path / "dist").glob("*.whl"))
    venv.create(tmp_path / "env", with_pip=True)
    py = tmp_path / "env" / "bin" / "python"
    subprocess.run([str(py), "-m", "pip", "install", "-q", "--no-deps", str(wheel)], check=True)
    out = subprocess.run(
        [str(py), "-c", "from drive_core.resources import shader_dir, asset_path;"
         "print(shader_dir()); print((shader_dir() / 'prepare.comp').is_file(), asset_path('demo', 'demo_character.ply').is_file(),"
         " asset_path('motions', 'walk.bvh').is_file(), asset_path('models', 'body.pt').is_file(),"
         " asset_path('models', 'baselines', 'regression.pt').is_file())"],
        check=True, capture_output=True, text=True, cwd=tmp_path,
    ).stdout.split()
    assert str(tmp_path / "env") in out[0]
    assert out[1:] == ["True"] * 5
