"""app.preferences: the config folder, recent lists and a tolerant JSON file."""

from __future__ import annotations

from app.preferences import MAX_RECENT, Preferences, config_dir, layout_path


def test_config_dir_honours_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("DRIVE_STUDIO_CONFIG_DIR", str(tmp_path / "cfg"))
    assert config_dir() == tmp_path / "cfg"
    assert layout_path().parent == tmp_path / "cfg"


def test_round_trip_recent_files_and_clips(monkeypatch, tmp_path):
    monkeypatch.setenv("DRIVE_STUDIO_CONFIG_DIR", str(tmp_path))
    prefs = Preferences()
    for i in range(MAX_RECENT + 3):
        prefs.add_recent_file(tmp_path / f"f{i}.ply")
    prefs.add_recent_file(tmp_path / "f5.ply")  # opened again: back to the front, once
    assert prefs.recent_files[0] == str(tmp_path / "f5.ply") and len(prefs.recent_files) == MAX_RECENT
    assert prefs.recent_files.count(str(tmp_path / "f5.ply")) == 1
    assert prefs.add_clip(tmp_path / "a.bvh") and not prefs.add_clip(tmp_path / "a.bvh")
    prefs.xray = False
    prefs.save()
    back = Preferences.load()
    assert back == prefs


def test_a_broken_file_gives_the_defaults(monkeypatch, tmp_path):
    monkeypatch.setenv("DRIVE_STUDIO_CONFIG_DIR", str(tmp_path))
    (tmp_path / "preferences.json").write_text("{not json")
    assert Preferences.load() == Preferences()
    (tmp_path / "preferences.json").write_text('{"recent_files": [1, "x.ply"], "xray": "no", "extra": 1}')
    prefs = Preferences.load()
    assert prefs.recent_files == ["x.ply"] and prefs.xray is True
