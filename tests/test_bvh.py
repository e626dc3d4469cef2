"""BVH reading and writing, and the Motion clip it produces."""

from __future__ import annotations

import itertools
import re
import tempfile
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drive_core.motion import Motion, leg_length
from drive_core.errors import DriveError, DriveFormatError, DriveValueError
from drive_core.io.bvh import UNIT_SCALES, BVHWarning, read_bvh, write_bvh
from drive_core.rotation import axis_angle_matrix, matrix_to_quat, quat_to_matrix

BVH_DIR = Path(__file__).resolve().parents[2] / "shared" / "data" / "bvh"
SOURCES = BVH_DIR.parent / "SOURCES.tsv"
REAL_FILES = sorted(BVH_DIR.glob("*.bvh")) if BVH_DIR.is_dir() else []

# Three joints: hips (6 channels) -> knee -> ankle (+ End Site), in centimetres.
LEG = """HIERARCHY
ROOT hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT knee
  {
    OFFSET 0 -50 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT ankle
    {
      OFFSET 0 -40 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      End Site
      {
        OFFSET 0 -5 10
      }
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.5
0 100 0 0 0 0 0 0 0 0 0 0
10 100 0 90 0 0 90 90 0 0 0 0
"""


def write_text(tmp_path: Path, text: str, name: str = "clip.bvh", newline: str = "\n") -> Path:
    path = tmp_path / name
    path.write_bytes(text.replace("\n", newline).encode("utf-8"))
    return path


def assert_same_fk(a: Motion, b: Motion, atol: float = 1e-4) -> None:
    assert a.joint_names == b.joint_names
    np.testing.assert_array_equal(a.parents, b.parents)
    np.testing.assert_allclose(a.offsets, b.offsets, atol=1e-6)
    assert a.frame_count == b.frame_count
    np.testing.assert_allclose(a.global_positions(), b.global_positions(), atol=atol)


def random_motion(seed: int, frames: int = 12) -> Motion:
    """Five joints in depth-first order (a fork), a translated non-root joint, End Sites, and
    rotations that include gimbal lock."""
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(frames, 5, 4))
    # Frames 0 and 1: a 90-degree middle angle for every channel order (gimbal lock somewhere).
    for axis, frame in ((0, 0), (1, 0), (2, 1)):
        q[frame, axis + 1] = matrix_to_quat(axis_angle_matrix(np.eye(3)[axis], np.pi / 2))
    return Motion(
        ("root", "spine", "head", "leg", "foot"), np.array([-1, 0, 1, 0, 3]),
        np.array([[0, 0.9, 0], [0, 0.2, 0], [0, 0.3, 0.01], [0.1, -0.1, 0], [0, -0.8, 0]]),
        q, rng.normal(scale=0.5, size=(frames, 3)), 30.0,
        end_sites={2: np.array([0, 0.1, 0]), 4: np.array([0, -0.05, 0.12])},
        joint_translations={3: rng.normal(scale=0.1, size=(frames, 3))},
    )


# --- hand-computed cases -------------------------------------------------------------------------


def test_leg_fk_by_hand(tmp_path):
    m = read_bvh(write_text(tmp_path, LEG), units="cm")
    assert m.joint_names == ("hips", "knee", "ankle")
    np.testing.assert_array_equal(m.parents, [-1, 0, 1])
    np.testing.assert_allclose(m.offsets, [[0, 0, 0], [0, -0.5, 0], [0, -0.4, 0]], atol=1e-7)
    np.testing.assert_allclose(m.end_sites[2], [0, -0.05, 0.1], atol=1e-7)
    assert (m.frame_count, m.fps, m.duration, m.source_scale) == (2, 2.0, 1.0, 0.01)
    p = m.global_positions()
    np.testing.assert_allclose(p[0], [[0, 1, 0], [0, 0.5, 0], [0, 0.1, 0]], atol=1e-6)
    # Frame 1: hips at (0.1, 1, 0) turned Rz(90) (x -> y, y -> -x), so the knee is at hips +
    # Rz(90)(0, -0.5, 0) = (0.6, 1, 0). The knee's "Zrotation Xrotation Yrotation" = (90, 90, 0) is
    # Rz(90)·Rx(90): Rx(90) takes (0, -0.4, 0) to (0, 0, -0.4), which both Rz(90)s leave alone.
    # (The other product, Rx(90)·Rz(90), would put the ankle at (0.6, 1.4, 0).)
    np.testing.assert_allclose(p[1], [[0.1, 1, 0], [0.6, 1, 0], [0.6, 1, -0.4]], atol=1e-6)
    world = m.global_transforms(1)
    assert world.shape == (1, 3, 4, 4) and world.dtype == np.float32
    # The knee's world rotation is Rz(90)·Rz(90)·Rx(90) = diag(-1, -1, 1)·Rx(90).
    np.testing.assert_allclose(world[0, 1, :3, :3], [[-1, 0, 0], [0, 0, 1], [0, 1, 0]], atol=1e-6)


def test_listed_order_is_the_product_order(tmp_path):
    text = LEG.replace("CHANNELS 3 Zrotation Xrotation Yrotation\n    JOINT ankle",
                       "CHANNELS 3 Xrotation Yrotation Zrotation\n    JOINT ankle")
    text = text.replace("10 100 0 90 0 0 90 90 0", "10 100 0 90 0 0 90 0 90")
    # The knee is now Rx(90)·Rz(90): (0, -0.4, 0) -> (0.4, 0, 0) -> itself; the hips' Rz(90) -> (0, 0.4, 0).
    p = read_bvh(write_text(tmp_path, text), units="cm").global_positions()
    np.testing.assert_allclose(p[1, 2], [0.6, 1.4, 0], atol=1e-6)


def test_position_channels_on_a_non_root_joint(tmp_path):
    moved = LEG.replace("CHANNELS 3 Zrotation Xrotation Yrotation\n    JOINT ankle",
                        "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n    JOINT ankle")
    rows = "0 100 0 0 0 0 0 -50 0 0 0 0 0 0 0\n10 100 0 90 0 0 0 -60 5 90 90 0 0 0 0\n"
    m = read_bvh(write_text(tmp_path, moved.split("MOTION")[0] + "MOTION\nFrames: 2\nFrame Time: 0.5\n" + rows),
                 units="cm")
    np.testing.assert_allclose(m.offsets[1], [0, -0.5, 0], atol=1e-7)  # the OFFSET stays the rest pose
    np.testing.assert_allclose(m.joint_translations[1], [[0, -0.5, 0], [0, -0.6, 0.05]], atol=1e-7)
    # Frame 1: knee = hips + Rz(90)(0, -0.6, 0.05) = (0.1 + 0.6, 1, 0.05); the ankle as before.
    np.testing.assert_allclose(m.global_positions()[1, 1:], [[0.7, 1, 0.05], [0.7, 1, -0.35]], atol=1e-6)
    # Values that repeat the OFFSET in every frame (Bandai style) are dropped.
    same = rows.replace("0 -60 5", "0 -50 0.00001")
    m2 = read_bvh(write_text(tmp_path, moved.split("MOTION")[0] + "MOTION\nFrames: 2\nFrame Time: 0.5\n" + same),
                  units="cm")
    assert dict(m2.joint_translations) == {}


def test_partial_channels_and_root_without_positions(tmp_path):
    text = """HIERARCHY
ROOT a
{
  OFFSET 1 2 3
  CHANNELS 1 Yrotation
  JOINT b
  {
    OFFSET 0 0 1
    CHANNELS 1 Yposition
  }
}
MOTION
Frames: 1
Frame Time: 1
90 5
"""
    m = read_bvh(write_text(tmp_path, text), units="m")
    # The root keeps its OFFSET as translation; b's Yposition replaces only the OFFSET's y.
    np.testing.assert_allclose(m.root_translation, [[1, 2, 3]])
    np.testing.assert_allclose(m.joint_translations[1], [[0, 5, 1]])
    np.testing.assert_allclose(m.global_positions()[0, 1], [1 + 1, 2 + 5, 3], atol=1e-6)  # Ry(90): z -> x


# --- round trips ---------------------------------------------------------------------------------


@pytest.mark.parametrize("order", ["".join(p) for p in itertools.permutations("XYZ")])
def test_round_trip_every_channel_order(tmp_path, order):
    m = random_motion(seed=sum(map(ord, order)))
    path = tmp_path / f"{order}.bvh"
    write_bvh(path, m, channel_order=order, units="cm")
    assert f"CHANNELS 3 {order[0]}rotation {order[1]}rotation {order[2]}rotation" in path.read_text()
    back = read_bvh(path, units="cm")
    assert_same_fk(m, back)
    assert back.fps == 30.0 and set(back.joint_translations) == {3}
    for j in (2, 4):
        np.testing.assert_allclose(back.end_sites[j], m.end_sites[j], atol=1e-7)
    # Rotations agree up to the sign of the quaternion.
    dots = np.abs(np.sum(back.rotations.astype(np.float64) * m.rotations, axis=-1))
    np.testing.assert_allclose(dots, 1.0, atol=1e-5)


@pytest.mark.parametrize("order", list(itertools.permutations(range(3))))
def test_euler_decomposition_recomposes_at_gimbal_lock(order):
    from drive_core.io.bvh import _axis_rotation, _matrix_to_euler

    def compose(angles: np.ndarray) -> np.ndarray:
        return (_axis_rotation(order[0], angles[:, 0]) @ _axis_rotation(order[1], angles[:, 1])
                @ _axis_rotation(order[2], angles[:, 2]))

    angles = np.array([[0.7, b, -1.1] for b in (np.pi / 2, -np.pi / 2, np.pi / 2 - 1e-7, 0.3, -1.2)])
    m = compose(angles)
    found = _matrix_to_euler(m, order)
    np.testing.assert_allclose(compose(found), m, atol=1e-12)
    np.testing.assert_allclose(found[2:], angles[2:], atol=1e-6)  # unique away from the lock


def test_channel_order_conversion(tmp_path):
    first = read_bvh(write_text(tmp_path, LEG), units="cm")
    write_bvh(tmp_path / "xyz.bvh", first, channel_order="xyz", units="m")
    again = read_bvh(tmp_path / "xyz.bvh")  # auto units: a 0.9 m leg written in metres
    assert again.source_scale == 1.0
    assert_same_fk(first, again, atol=1e-6)


def test_depth_first_order_on_write(tmp_path):
    m = random_motion(seed=3)
    perm = [0, 1, 3, 2, 4]  # root, spine, leg, head, foot: parents first but not depth-first
    shuffled = Motion(
        tuple(m.joint_names[j] for j in perm), [-1] + [perm.index(m.parents[j]) for j in perm[1:]],
        m.offsets[perm], m.rotations[:, perm], m.root_translation, m.fps,
        {perm.index(j): v for j, v in m.end_sites.items()}, {perm.index(j): v for j, v in m.joint_translations.items()})
    np.testing.assert_allclose(shuffled.global_positions(), m.global_positions()[:, perm], atol=1e-6)
    write_bvh(tmp_path / "m.bvh", shuffled)
    assert_same_fk(m, read_bvh(tmp_path / "m.bvh", units="cm"))


def test_write_rejects_bad_arguments(tmp_path):
    m = random_motion(seed=1)
    with pytest.raises(DriveValueError):
        write_bvh(tmp_path / "a.bvh", m, channel_order="XXY")
    with pytest.raises(DriveValueError):
        write_bvh(tmp_path / "a.bvh", m, units="auto")
    bad = Motion(("a b{",), [-1], np.zeros((1, 3)), np.ones((1, 1, 4)), np.zeros((1, 3)), 30)
    with pytest.raises(DriveValueError):
        write_bvh(tmp_path / "a.bvh", bad)
    assert not (tmp_path / "a.bvh").exists()


# --- tolerance -----------------------------------------------------------------------------------


def messy(text: str) -> str:
    """LEG with tabs, blank lines, comments, odd keyword case and header spacing."""
    text = text.replace("  ", "\t").replace("MOTION", "# the motion follows\n\nmotion")
    text = text.replace("Frames: 2", "FRAMES :2").replace("Frame Time: 0.5", "Frame   Time:\t0.5 # seconds")
    text = text.replace("End Site", "end site").replace("OFFSET 0 -50 0", "offset 0 -50 0   # knee\n")
    return "# exported by hand\n\n" + text + "\n\n"


@pytest.mark.parametrize("newline", ["\n", "\r\n", "\r"])
def test_whitespace_and_comment_variants(tmp_path, newline):
    clean = read_bvh(write_text(tmp_path, LEG, "clean.bvh"), units="cm")
    m = read_bvh(write_text(tmp_path, messy(LEG), newline=newline), units="cm")
    assert_same_fk(clean, m, atol=1e-7)
    assert m.fps == clean.fps


def test_braces_on_the_joint_line(tmp_path):
    text = LEG.replace("ROOT hips\n{", "ROOT hips {").replace("JOINT knee\n  {", "JOINT knee{")
    assert_same_fk(read_bvh(write_text(tmp_path, LEG, "a.bvh"), units="cm"),
                   read_bvh(write_text(tmp_path, text, "b.bvh"), units="cm"))


def test_extra_and_missing_rows_warn(tmp_path):
    extra = LEG + "1 2 3 4 5 6 7 8 9 10 11 12\n"
    with pytest.warns(BVHWarning, match="ignoring 1 row"):
        assert read_bvh(write_text(tmp_path, extra), units="cm").frame_count == 2
    fewer = LEG.replace("Frames: 2", "Frames: 5")
    with pytest.warns(BVHWarning, match="5 frames declared, 2 present"):
        assert read_bvh(write_text(tmp_path, fewer), units="cm").frame_count == 2


@pytest.mark.parametrize(("frame_time", "fps"), [
    (".0083333", 120.0), ("0.008333", 120.0), ("0.0333333", 30.0), ("0.016667", 60.0), ("0.01", 100.0),
    ("0.0333667", 1 / 0.0333667), ("1e-2", 100.0),
])
def test_frame_time_rounding(tmp_path, frame_time, fps):
    m = read_bvh(write_text(tmp_path, LEG.replace("Frame Time: 0.5", f"Frame Time: {frame_time}")), units="cm")
    assert m.fps == pytest.approx(fps, rel=1e-12)


@pytest.mark.parametrize(("units", "scale"), [("m", 1.0), ("cm", 0.01), ("inch", 0.0254), (0.5, 0.5)])
def test_explicit_units(tmp_path, units, scale):
    m = read_bvh(write_text(tmp_path, LEG), units=units)
    assert m.source_scale == scale
    np.testing.assert_allclose(m.offsets[1], [0, -50 * scale, 0], rtol=1e-6)


@pytest.mark.parametrize(("leg", "unit"), [(85, "cm"), (0.85, "m"), (33, "inch"), (8.5, "dm"), (15, "cmu")])
def test_auto_units_from_leg_length(tmp_path, leg, unit):
    text = LEG.replace("OFFSET 0 -50 0", f"OFFSET 0 {-leg / 2} 0").replace("OFFSET 0 -40 0", f"OFFSET 0 {-leg / 2} 0")
    text = text.replace("ROOT hips", "ROOT LeftUpLeg").replace("JOINT ankle", "JOINT LeftFoot")
    assert read_bvh(write_text(tmp_path, text)).source_scale == UNIT_SCALES[unit]


def test_auto_units_without_a_leg(tmp_path):
    text = "HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 1 Xrotation\n}\nMOTION\nFrames: 1\nFrame Time: 1\n5\n"
    with pytest.warns(BVHWarning, match="assuming centimetres"):
        assert read_bvh(write_text(tmp_path, text)).source_scale == 0.01


def test_leg_length_by_names_and_by_chain():
    names = ["Hips", "LHipJoint", "LeftHip", "LeftKnee", "LeftAnkle", "LeftToe"]
    offsets = np.array([[0, 0, 0], [1, -1, 0], [1, -1, 0], [0, -7, 0], [0, -7.5, 0], [0, 0, 2]])
    parents = np.array([-1, 0, 1, 2, 3, 4])
    assert leg_length(names, parents, offsets) == pytest.approx(14.5)  # knee + ankle offsets
    assert leg_length([f"j{i}" for i in range(6)], parents, offsets) == pytest.approx(np.sqrt(2) * 2 + 14.5)
    assert leg_length(["a"], np.array([-1]), np.zeros((1, 3))) is None


# --- errors --------------------------------------------------------------------------------------


def edit(old: str, new: str, count: int = 1) -> str:
    assert old in LEG
    return LEG.replace(old, new, count)


MALFORMED = {
    "missing closing brace": (LEG.replace("}\nMOTION", "MOTION"), 20, r"'}' closing joint 'hips'"),
    "unknown keyword": (edit("OFFSET 0 -50 0", "OFFSETS 0 -50 0"), 8, "unknown keyword 'OFFSETS'"),
    "bad channel name": (edit("Zrotation Xrotation Yrotation\n    JOINT", "Zrotation Qrotation Yrotation\n    JOINT"),
                         9, "bad channel name 'Qrotation'"),
    "bad channel count": (edit("CHANNELS 6", "CHANNELS 7"), 5, "bad channel count '7'"),
    "too few channel names": (edit("CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation",
                                   "CHANNELS 6 Xposition Yposition Zposition"), 6, "bad channel name 'JOINT'"),
    "duplicate channel": (edit("Zrotation Xrotation Yrotation\n    JOINT", "Zrotation Zrotation Yrotation\n    JOINT"),
                          9, "listed twice"),
    "non-numeric offset": (edit("OFFSET 0 -40 0", "OFFSET 0 -4O 0"), 12, "'-4O' is not a number"),
    "nan offset": (edit("OFFSET 0 -40 0", "OFFSET 0 nan 0"), 12, "not finite"),
    "missing offset": (edit("      OFFSET 0 -40 0\n", ""), 17, "has no OFFSET"),
    "no HIERARCHY": (LEG.replace("HIERARCHY\n", ""), 1, "expected HIERARCHY, found 'ROOT'"),
    "zero joints": ("HIERARCHY\nMOTION\nFrames: 1\nFrame Time: 1\n0\n", 2, "no joints"),
    "second root": (LEG.replace("MOTION", "ROOT again\n{\nOFFSET 0 0 0\n}\nMOTION"), 21, "second ROOT"),
    "duplicate joint name": (edit("JOINT ankle", "JOINT knee"), 10, "used twice"),
    "no motion section": (LEG.split("MOTION")[0], 20, "before the MOTION section"),
    "no frames line": (edit("Frames: 2\n", ""), 22, "expected 'Frames: <count>'"),
    "zero frames": (edit("Frames: 2", "Frames: 0"), 22, "frame count 0"),
    "negative frames": (edit("Frames: 2", "Frames: -3"), 22, "not a whole number"),
    "absurd frames": (edit("Frames: 2", "Frames: 99999999999"), 22, "not between 1 and"),
    "5000-digit frames": (edit("Frames: 2", "Frames: " + "9" * 5000), 22, "not between 1 and"),
    "zero frame time": (edit("Frame Time: 0.5", "Frame Time: 0"), 23, "not a positive number"),
    "infinite frame time": (edit("Frame Time: 0.5", "Frame Time: 1e999"), 23, "not a positive number"),
    "unicode digit count": (edit("Frames: 2", "Frames: \u00b2"), 22, "not a whole number"),
    "no frame time": (LEG.split("Frame Time")[0], 22, "file ends before 'Frame Time"),
    "short row": (edit("0 100 0 0", "100 0 0"), 24, "expected 12 values, found 11$"),
    "long row": (edit("0 100 0 0 0 0", "0 100 0 0 0 0 0"), 24, "expected 12 values, found 13"),
    "truncated row": (LEG[:-8], 25, r"found \d+ \(truncated\?\)"),
    "no rows": (LEG.split("0 100 0 0")[0], 23, "no motion rows"),
    "non-numeric value": (edit("10 100 0 90", "10 1oo 0 90"), 25, "'1oo' is not a number"),
    "nan value": (edit("10 100 0 90", "10 nan 0 90"), 25, "'nan' is not finite"),
    "inf value": (edit("0 100 0 0 0 0", "0 100 0 -inf 0 0"), 24, "'-inf' is not finite"),
    "no channels": (re.sub(r"CHANNELS \d[^\n]*", "CHANNELS 0", LEG), 21, "declares no channels"),
}


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_malformed_files_name_the_line(tmp_path, case):
    text, line, message = MALFORMED[case]
    path = write_text(tmp_path, text)
    with pytest.raises(DriveFormatError) as info:
        read_bvh(path)
    assert info.value.path == str(path)
    assert info.value.problem.startswith(f"line {line}: "), info.value.problem
    assert re.search(message, info.value.problem), info.value.problem


def test_missing_file_and_bad_units(tmp_path):
    with pytest.raises(DriveFormatError, match="cannot read"):
        read_bvh(tmp_path / "absent.bvh")
    for units in ("furlong", -1.0, 0, True, float("nan")):
        with pytest.raises(DriveValueError):
            read_bvh(write_text(tmp_path, LEG), units=units)


# --- fuzzing -------------------------------------------------------------------------------------


def read_quietly(data: bytes) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "fuzz.bvh"
        path.write_bytes(data)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", BVHWarning)
            try:
                m = read_bvh(path)
            except DriveError:
                return
    assert np.all(np.isfinite(m.global_positions()))


FUZZ = settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@FUZZ
@given(st.binary(max_size=400))
def test_fuzz_random_bytes(data):
    read_quietly(data)


@FUZZ
@given(st.lists(st.tuples(st.integers(0, len(LEG)), st.integers(0, 12),
                          st.sampled_from(["", "{", "}", " ", "\n", "-", "1e999", "nan", "JOINT x", "End Site",
                                           "CHANNELS 3", "MOTION", "Frames: 9", "#", "\t", "Xrotation", "9" * 30])),
                min_size=1, max_size=4))
def test_fuzz_mutated_valid_file(edits):
    text = LEG
    for at, cut, insert in edits:
        at = min(at, len(text))
        text = text[:at] + insert + text[at + cut:]
    read_quietly(text.encode())


# --- the Motion clip -----------------------------------------------------------------------------


def test_motion_checks_shapes():
    good = dict(joint_names=("a", "b"), parents=[-1, 0], offsets=np.zeros((2, 3)), rotations=np.ones((3, 2, 4)),
                root_translation=np.zeros((3, 3)), fps=30.0)
    m = Motion(**good)
    assert m.rotations.dtype == np.float32 and not m.rotations.flags.writeable
    np.testing.assert_allclose(np.linalg.norm(m.rotations, axis=-1), 1, atol=1e-6)
    for key, value in [("parents", [0, -1]), ("parents", [-1, 1]), ("offsets", np.zeros((3, 3))),
                       ("rotations", np.ones((3, 2, 3))), ("rotations", np.zeros((3, 2, 4))),
                       ("root_translation", np.zeros((2, 3))), ("fps", 0), ("joint_names", ("a", "a")),
                       ("offsets", np.full((2, 3), np.nan)), ("end_sites", {2: np.zeros(3)}),
                       ("joint_translations", {0: np.zeros((3, 3))}), ("joint_translations", {1: np.zeros((2, 3))})]:
        with pytest.raises(DriveValueError):
            Motion(**{**good, key: value})
    with pytest.raises(DriveValueError):
        m.global_positions([5])


def test_resampled_and_subclip():
    angles = np.linspace(0, np.pi / 2, 5)  # 0, 22.5, ... 90 degrees about Y at 4 fps
    q = matrix_to_quat(np.stack([axis_angle_matrix([0, 1, 0], a) for a in angles]))[:, None]
    m = Motion(("a",), [-1], np.zeros((1, 3)), q, np.linspace(0, 1, 5)[:, None] * [1, 0, 0], 4.0)
    double = m.resampled(8.0)
    assert double.frame_count == 9 and double.fps == 8.0
    expect = matrix_to_quat(np.stack([axis_angle_matrix([0, 1, 0], a) for a in np.linspace(0, np.pi / 2, 9)]))
    np.testing.assert_allclose(double.rotations[:, 0], expect, atol=1e-6)
    np.testing.assert_allclose(double.root_translation[:, 0], np.linspace(0, 1, 9), atol=1e-6)
    half = m.resampled(2.0)
    np.testing.assert_allclose(half.rotations, m.rotations[::2], atol=1e-6)
    assert m.resampled(3.0).frame_count == 4  # covers 0 .. 1 s without extrapolating
    clip = m.subclip(1, -1)
    assert clip.frame_count == 3
    np.testing.assert_allclose(clip.global_transforms(), m.global_transforms(slice(1, 4)))
    with pytest.raises(DriveValueError):
        m.subclip(3, 3)
    np.testing.assert_allclose(quat_to_matrix(m.rotations[-1, 0]), axis_angle_matrix([0, 1, 0], np.pi / 2),
                               atol=1e-6)


# --- real files from ../shared/data/bvh ------------------------------------------------------------


def source_header(path: Path) -> tuple[int, float]:
    """(frames, fps) recorded for `path` in SOURCES.tsv."""
    for row in SOURCES.read_text().splitlines():
        if row.startswith(f"bvh/{path.name}\t"):
            frames = re.search(r"frames=(\d+)", row)
            fps = re.search(r"fps=([\d.]+)", row)
            return int(frames.group(1)), float(fps.group(1))
    pytest.fail(f"{path.name} is not listed in {SOURCES}")


real_file = pytest.mark.parametrize(
    "path", REAL_FILES or [pytest.param(None, marks=pytest.mark.skip(reason=f"{BVH_DIR} is absent"))],
    ids=lambda p: p.stem if p else "absent")


@real_file
def test_real_file(path, tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BVHWarning)  # Boxing_Toes has one row too many
        m = read_bvh(path)
    assert (m.frame_count, m.fps) == source_header(path)
    leg = leg_length(m.joint_names, m.parents, m.offsets)
    assert 0.6 <= leg <= 1.1, (path.name, m.source_scale, leg)
    start = m.frame_count // 3
    clip = m.subclip(start, start + 50)
    write_bvh(tmp_path / "clip.bvh", clip, channel_order="XYZ")
    assert_same_fk(clip, read_bvh(tmp_path / "clip.bvh", units="cm"))
