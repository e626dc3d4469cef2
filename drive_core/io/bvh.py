"""BVH (Biovision Hierarchy) motion files: `read_bvh` gives a `Motion`, `write_bvh` writes one.

Rotations. A joint may list any of Xrotation/Yrotation/Zrotation in any order; channels listed
"Zrotation Xrotation Yrotation" with values (z, x, y) mean R = Rz(z) · Rx(x) · Ry(y) for column
vectors (intrinsic rotations in the listed order). Angles are degrees in the file and nowhere else.

Positions. Position channels on a joint replace its OFFSET as the joint's translation in that
frame (an axis without a channel keeps the OFFSET's value). For the root they become
`Motion.root_translation`. For any other joint they are kept per frame in
`Motion.joint_translations`, unless every frame is within `SAME_AS_OFFSET_M` of the OFFSET, in
which case they are dropped: they say nothing the OFFSET does not (Bandai files give every joint
6 channels that repeat the OFFSETs, but animate the Hips, a child of their root, this way).
`Motion.offsets` always holds the OFFSETs (the rest pose). End Sites go to `Motion.end_sites`.

Units. `units="auto"` measures the leg (hip to ankle, `leg_length`: by joint names, else the
longest chain going down) in file units and picks, from `AUTO_SCALES` (metres, decimetres, CMU's
unit of 1/0.45 inch ≈ 5.64 cm, inches, centimetres), the scale whose leg is closest to `HUMAN_LEG_M`
in ratio (|log(leg · scale / HUMAN_LEG_M)| smallest); with no leg at all it assumes centimetres and warns. `units` may also name a scale in
`UNIT_SCALES` or be a float (metres per file unit). The scale used is `Motion.source_scale`.

Tolerance. Tabs, CR/LF/CRLF line ends, blank lines, `#` comments, keyword case and
"Frames:"/"Frame Time:" spacing may vary. Rows beyond the declared frame count are ignored and
fewer complete rows than declared are used as they are, both with a `BVHWarning`. A frame time
is taken as an integer rate when it equals 1/round(fps) to the precision it is written with
(".0083333" and "0.008333" are 120 fps); rates outside MIN_FPS..MAX_FPS are refused. Anything else malformed raises `DriveFormatError`
naming the file and, for a problem in its text, the line.
"""

from __future__ import annotations

import decimal
import math
import numbers
import os
import re
import warnings
from dataclasses import dataclass

import numpy as np

from drive_core.motion import Motion, leg_length
from drive_core.errors import DriveFormatError, DriveValueError
from drive_core.atomic import write_atomic
from drive_core.files import read_file_bytes
from drive_core.rotation import matrix_to_quat, quat_to_matrix

#: Frame rates a clip may have, frames per second (outside: the frame time is a typo or garbage).
MIN_FPS, MAX_FPS = 0.1, 10000.0
#: Metres per file unit for the `units` names read_bvh and write_bvh accept.
UNIT_SCALES = {"m": 1.0, "dm": 0.1, "cm": 0.01, "mm": 0.001, "inch": 0.0254, "cmu": 0.0254 / 0.45}
#: The scales `units="auto"` chooses from.
AUTO_SCALES = (1.0, 0.1, UNIT_SCALES["cmu"], 0.0254, 0.01)
#: A human's hip-to-ankle length, metres.
HUMAN_LEG_M = 0.85
#: Non-root position channels this close to the OFFSET in every frame (metres) are dropped.
SAME_AS_OFFSET_M = 1e-6
#: A declared frame count above this is rejected as absurd.
MAX_FRAMES = 10_000_000
#: OFFSET and channel values beyond this magnitude are rejected as absurd.
MAX_VALUE = 1e12

_CHANNEL = re.compile(r"([xyz])(position|rotation)", re.IGNORECASE)
_MOTION = re.compile(r"\s*motion\s*", re.IGNORECASE)
_FRAMES = re.compile(r"\s*frames\s*:\s*(\S*)\s*", re.IGNORECASE)
_FRAME_TIME = re.compile(r"\s*frame\s*time\s*:\s*(\S*)\s*", re.IGNORECASE)
_NAME = re.compile(r"[^\s{}#]+(?: [^\s{}#]+)*")
_CYCLIC = {(0, 1, 2), (1, 2, 0), (2, 0, 1)}


class BVHWarning(UserWarning):
    """A BVH file was read, but something in it had to be interpreted (frame count, units)."""


@dataclass
class _Joint:
    name: str
    parent: int
    line: int
    offset: tuple[float, float, float] | None = None
    channels: list[tuple[str, int]] | None = None  # (kind, axis) in file order
    end_site: tuple[float, float, float] | None = None


def read_bvh(path: str | os.PathLike, units: str | float = "auto") -> Motion:
    """Read a BVH file into a `Motion` (metres, quaternions); see the module docstring for the
    rules. units: "auto", a key of `UNIT_SCALES`, or metres per file unit."""
    fixed = _resolve_units(units, allow_auto=True)
    raw = read_file_bytes(path)
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")
    lines = re.split(r"\r\n|\r|\n", text)
    last_line = len(lines) - 1 if len(lines) > 1 and not lines[-1] else len(lines)
    motion_at = next((i for i, line in enumerate(lines) if _MOTION.fullmatch(_strip(line))), None)
    if motion_at is None:
        _Hierarchy(path, lines, end_line=last_line).parse()  # a broken hierarchy is the first problem
        raise DriveFormatError(path, f"line {last_line}: file ends before the MOTION section (truncated?)")
    joints = _Hierarchy(path, lines[:motion_at], end_line=motion_at + 1).parse()
    layout = [list(j.channels or ()) for j in joints]
    columns = sum(len(c) for c in layout)
    if columns == 0:
        raise DriveFormatError(path, f"line {motion_at + 1}: the hierarchy declares no channels")
    values, fps = _read_motion(path, lines[:last_line], motion_at, columns)
    try:
        return _build_motion(path, joints, layout, values, fps, fixed)
    except DriveValueError as exc:  # e.g. lengths too large for float32 at an explicit scale
        raise DriveFormatError(path, str(exc)) from None


def write_bvh(path: str | os.PathLike, motion: Motion, channel_order: str = "ZXY", units: str | float = "cm") -> None:
    """Write `motion` as BVH: joints nested depth-first (reading it back gives the joints in that
    order), rotations as Euler degrees in `channel_order` (a permutation of "XYZ"; "ZXY" writes
    "Zrotation Xrotation Yrotation"), lengths in `units` (a key of `UNIT_SCALES` or metres per
    unit). The root and the joints in `motion.joint_translations` get 6 channels, the rest 3."""
    if not isinstance(motion, Motion):
        raise DriveValueError(f"write_bvh needs a Motion, got {type(motion).__name__}")
    order = tuple("XYZ".find(c) for c in str(channel_order).upper())
    if sorted(order) != [0, 1, 2]:
        raise DriveValueError(f"channel_order must be a permutation of 'XYZ', got {channel_order!r}")
    scale = _resolve_units(units, allow_auto=False)
    for name in motion.joint_names:
        if not _NAME.fullmatch(name):
            raise DriveValueError(f"joint name {name!r} cannot be written to BVH (whitespace, braces or '#')")
    euler = np.degrees(_matrix_to_euler(quat_to_matrix(motion.rotations.astype(np.float64)), order))
    translation = motion.local_translations().astype(np.float64) / scale
    rotation_names = " ".join(f"{'XYZ'[a]}rotation" for a in order)
    children = [[] for _ in motion.joint_names]
    for j in range(1, len(motion.joint_names)):
        children[motion.parents[j]].append(j)

    def triple(v: np.ndarray) -> str:
        return " ".join(f"{float(x):.8g}" for x in v)

    out = ["HIERARCHY"]
    columns = []
    stack = [(0, 0, True)]
    while stack:
        j, depth, opening = stack.pop()
        pad = "\t" * depth
        if not opening:
            if j in motion.end_sites:
                site = np.asarray(motion.end_sites[j], dtype=np.float64) / scale
                out += [f"{pad}\tEnd Site", f"{pad}\t{{", f"{pad}\t\tOFFSET {triple(site)}", f"{pad}\t}}"]
            out.append(f"{pad}}}")
            continue
        out += [f"{pad}{'ROOT' if j == 0 else 'JOINT'} {motion.joint_names[j]}", f"{pad}{{",
                f"{pad}\tOFFSET {triple(motion.offsets[j].astype(np.float64) / scale)}"]
        if j == 0 or j in motion.joint_translations:
            out.append(f"{pad}\tCHANNELS 6 Xposition Yposition Zposition {rotation_names}")
            columns += [translation[:, j, a] for a in range(3)]
        else:
            out.append(f"{pad}\tCHANNELS 3 {rotation_names}")
        columns += [euler[:, j, a] for a in range(3)]
        stack.append((j, depth, False))
        stack += [(c, depth + 1, True) for c in reversed(children[j])]
    out += ["MOTION", f"Frames: {motion.frame_count}", f"Frame Time: {1.0 / motion.fps:.10g}"]
    row = " ".join(["%.8g"] * len(columns))
    data = np.stack(columns, axis=1)
    out += [row % tuple(values) for values in data]
    write_atomic(path, ["\n".join(out).encode("utf-8"), b"\n"])


class _Hierarchy:
    """Parser of the HIERARCHY section: tokens with their 1-based line numbers."""

    def __init__(self, path, lines: list[str], end_line: int):
        self.path = path
        self.end_line = end_line
        self.tokens = [
            (tok, n)
            for n, line in enumerate(lines, 1)
            for tok in _strip(line).replace("{", " { ").replace("}", " } ").split()
        ]
        self.pos = 0

    def fail(self, line: int, problem: str) -> DriveFormatError:
        return DriveFormatError(self.path, f"line {line}: {problem}")

    def next(self, expecting: str) -> tuple[str, int]:
        if self.pos >= len(self.tokens):
            raise self.fail(self.end_line, f"expected {expecting}, but the hierarchy ends here (truncated?)")
        tok = self.tokens[self.pos]
        self.pos += 1
        return tok

    def keyword(self, word: str) -> int:
        tok, line = self.next(word)
        if tok.lower() != word.lower():
            raise self.fail(line, f"expected {word}, found {_show(tok)}")
        return line

    def number(self, what: str) -> float:
        tok, line = self.next(what)
        try:
            value = float(tok)
        except ValueError:
            raise self.fail(line, f"{what} {_show(tok)} is not a number") from None
        if not math.isfinite(value):
            raise self.fail(line, f"{what} {_show(tok)} is not finite")
        if abs(value) > MAX_VALUE:
            raise self.fail(line, f"{what} {_show(tok)} is out of range")
        return value

    def offset(self) -> tuple[float, float, float]:
        return (self.number("an OFFSET value"), self.number("an OFFSET value"), self.number("an OFFSET value"))

    def name(self, keyword_line: int, keyword: str) -> str:
        parts = []
        while self.pos < len(self.tokens) and self.tokens[self.pos][1] == keyword_line:
            if self.tokens[self.pos][0] in "{}":
                break
            parts.append(self.tokens[self.pos][0])
            self.pos += 1
        if not parts:
            raise self.fail(keyword_line, f"{keyword} without a name")
        return " ".join(parts)

    def channels(self) -> list[tuple[str, int]]:
        tok, line = self.next("a channel count")
        count = _count(tok)
        if count is None or count > 6:
            raise self.fail(line, f"bad channel count {_show(tok)} (expected 0 to 6)")
        out = []
        for _ in range(count):
            tok, line = self.next("a channel name")
            match = _CHANNEL.fullmatch(tok)
            if match is None:
                raise self.fail(line, f"bad channel name {_show(tok)} (expected Xposition .. Zrotation)")
            channel = (match.group(2).lower(), "xyz".index(match.group(1).lower()))
            if channel in out:
                raise self.fail(line, f"channel {tok} listed twice")
            out.append(channel)
        return out

    def parse(self) -> list[_Joint]:
        self.keyword("HIERARCHY")
        if self.pos == len(self.tokens):
            raise self.fail(self.end_line, "no joints: expected ROOT after HIERARCHY")
        joints: list[_Joint] = []
        stack: list[int] = []
        seen: dict[str, int] = {}

        def open_joint(keyword: str, parent: int) -> None:
            line = self.keyword(keyword)
            name = self.name(line, keyword)
            if name in seen:
                raise self.fail(line, f"joint name {name!r} used twice (first on line {seen[name]})")
            seen[name] = line
            self.keyword("{")
            joints.append(_Joint(name, parent, line))
            stack.append(len(joints) - 1)

        open_joint("ROOT", -1)
        while stack:
            joint = joints[stack[-1]]
            tok, line = self.next(f"'}}' closing joint {joint.name!r}")
            word = tok.lower()
            if word == "offset":
                if joint.offset is not None:
                    raise self.fail(line, f"second OFFSET in joint {joint.name!r}")
                joint.offset = self.offset()
            elif word == "channels":
                if joint.channels is not None:
                    raise self.fail(line, f"second CHANNELS in joint {joint.name!r}")
                joint.channels = self.channels()
            elif word == "joint":
                self.pos -= 1
                open_joint("JOINT", stack[-1])
            elif word == "end":
                self.keyword("Site")
                if joint.end_site is not None:
                    raise self.fail(line, f"second End Site in joint {joint.name!r}")
                self.keyword("{")
                self.keyword("OFFSET")
                joint.end_site = self.offset()
                self.keyword("}")
            elif tok == "}":
                if joint.offset is None:
                    raise self.fail(line, f"joint {joint.name!r} (line {joint.line}) has no OFFSET")
                stack.pop()
            elif word == "root":
                raise self.fail(line, "a second ROOT (several skeletons in one file) is not supported")
            else:
                raise self.fail(line, f"unknown keyword {_show(tok)} in joint {joint.name!r}")
        if self.pos < len(self.tokens):
            tok, line = self.tokens[self.pos]
            if tok.lower() == "root":
                raise self.fail(line, "a second ROOT (several skeletons in one file) is not supported")
            if tok.lower() == "motion":
                raise self.fail(line, "MOTION must be on a line of its own")
            raise self.fail(line, f"unexpected {_show(tok)} after the hierarchy (expected MOTION)")
        return joints


def _read_motion(path, lines: list[str], motion_at: int, columns: int) -> tuple[np.ndarray, float]:
    """Parse the header and rows after the MOTION line -> values (T, columns) float64, fps."""
    rest = ((i + 1, _strip(lines[i])) for i in range(motion_at + 1, len(lines)))
    rest = ((n, text) for n, text in rest if text.strip())

    def header(pattern: re.Pattern, what: str) -> tuple[str, int]:
        n, text = next(rest, (len(lines), None))
        if text is None:
            raise DriveFormatError(path, f"line {n}: file ends before '{what}' (truncated?)")
        match = pattern.fullmatch(text)
        if match is None:
            raise DriveFormatError(path, f"line {n}: expected '{what}', found {_show(text.strip())}")
        return match.group(1), n

    tok, n = header(_FRAMES, "Frames: <count>")
    declared = _count(tok)
    if declared is None:
        raise DriveFormatError(path, f"line {n}: frame count {_show(tok)} is not a whole number")
    if not 1 <= declared <= MAX_FRAMES:
        raise DriveFormatError(path, f"line {n}: frame count {declared} is not between 1 and {MAX_FRAMES}")
    tok, n = header(_FRAME_TIME, "Frame Time: <seconds>")
    fps = _fps(path, tok, n)

    rows: list[tuple[int, list[str]]] = []
    extra = 0
    for n, text in rest:
        if len(rows) == declared:
            extra += 1
            continue
        values = text.split()
        if len(values) != columns:
            tail = "" if any(_strip(line).strip() for line in lines[n:]) else " (truncated?)"
            raise DriveFormatError(path, f"line {n}: expected {columns} values, found {len(values)}{tail}")
        rows.append((n, values))
    if not rows:
        raise DriveFormatError(path, f"line {len(lines)}: no motion rows (truncated?)")
    if extra:
        warnings.warn(f"{os.fspath(path)}: ignoring {extra} row(s) after the {declared} declared frames",
                      BVHWarning, stacklevel=3)
    elif len(rows) < declared:
        warnings.warn(f"{os.fspath(path)}: {declared} frames declared, {len(rows)} present; using those",
                      BVHWarning, stacklevel=3)
    try:
        data = np.array([v for _, values in rows for v in values], dtype=np.float64)
    except ValueError:
        data = np.array([_row_numbers(path, n, values) for n, values in rows], dtype=np.float64)
    data = data.reshape(len(rows), columns)
    sane = np.abs(data) <= MAX_VALUE  # False for NaN too
    if not sane.all():
        bad = int(np.argmin(sane.all(axis=1)))
        n, values = rows[bad]
        value = values[int(np.argmin(sane[bad]))]
        problem = "is out of range" if np.isfinite(float(value)) else "is not finite"
        raise DriveFormatError(path, f"line {n}: value {_show(value)} {problem}")
    return data, fps


def _row_numbers(path, n: int, values: list[str]) -> list[float]:
    out = []
    for v in values:
        try:
            out.append(float(v))
        except ValueError:
            raise DriveFormatError(path, f"line {n}: {_show(v)} is not a number") from None
    return out


def _fps(path, tok: str, n: int) -> float:
    """Frames per second from the 'Frame Time:' token, rounded to an integer rate when the token
    equals 1/round(fps) to the precision it is written with."""
    try:
        exact = decimal.Decimal(tok)
        frame_time = float(tok)
    except (decimal.InvalidOperation, ValueError):
        raise DriveFormatError(path, f"line {n}: frame time {_show(tok)} is not a number") from None
    if not exact.is_finite() or not 0 < frame_time < math.inf or not math.isfinite(1.0 / frame_time):
        raise DriveFormatError(path, f"line {n}: frame time {_show(tok)} is not a positive number")
    if not 1.0 / MAX_FPS <= frame_time <= 1.0 / MIN_FPS:
        raise DriveFormatError(path, f"line {n}: frame time {_show(tok)} s is outside {1 / MAX_FPS:g}..{1 / MIN_FPS:g} s "
                                     f"({MIN_FPS:g} to {MAX_FPS:g} frames per second)")
    fps = 1.0 / frame_time
    rate = round(fps)
    half_digit = 0.5 * 10.0 ** exact.as_tuple().exponent
    if rate >= 1 and abs(1.0 / rate - frame_time) <= half_digit * (1 + 1e-9):
        return float(rate)
    return fps


def _build_motion(path, joints: list[_Joint], layout: list[list[tuple[str, int]]], values: np.ndarray,
                  fps: float, fixed: float | None) -> Motion:
    names = [j.name for j in joints]
    parents = np.array([j.parent for j in joints], dtype=np.int32)
    offsets = np.array([j.offset for j in joints], dtype=np.float64)
    scale = fixed if fixed is not None else _detect_scale(path, names, parents, offsets)
    frames = values.shape[0]
    rotations = np.broadcast_to(np.eye(3), (frames, len(joints), 3, 3)).copy()
    translations = np.broadcast_to(offsets, (frames,) + offsets.shape).copy()
    animated = set()
    col = 0
    for j, channels in enumerate(layout):
        for kind, axis in channels:
            if kind == "position":
                translations[:, j, axis] = values[:, col]
                animated.add(j)
            else:
                rotations[:, j] = rotations[:, j] @ _axis_rotation(axis, np.radians(values[:, col]))
            col += 1
    moved = {
        j: translations[:, j] * scale
        for j in sorted(animated - {0})
        if np.max(np.abs(translations[:, j] - offsets[j])) * scale > SAME_AS_OFFSET_M
    }
    sites = {j: np.array(joint.end_site) * scale for j, joint in enumerate(joints) if joint.end_site is not None}
    return Motion(tuple(names), parents, offsets * scale, matrix_to_quat(rotations), translations[:, 0] * scale,
                  fps, sites, moved, scale)


def _detect_scale(path, names: list[str], parents: np.ndarray, offsets: np.ndarray) -> float:
    leg = leg_length(names, parents, offsets)
    if leg is None:
        warnings.warn(f"{os.fspath(path)}: no leg to measure the units by; assuming centimetres",
                      BVHWarning, stacklevel=4)
        return UNIT_SCALES["cm"]
    return min(AUTO_SCALES, key=lambda s: abs(math.log(leg * s / HUMAN_LEG_M)))


def _resolve_units(units, allow_auto: bool) -> float | None:
    """Metres per file unit for `units`, or None for "auto" (when allowed)."""
    if isinstance(units, str):
        key = units.lower()
        if key == "auto" and allow_auto:
            return None
        if key in UNIT_SCALES:
            return UNIT_SCALES[key]
        choices = (["auto"] if allow_auto else []) + list(UNIT_SCALES)
        raise DriveValueError(f"units must be one of {choices} or metres per unit, got {units!r}")
    if isinstance(units, numbers.Real) and not isinstance(units, bool) and math.isfinite(units) and units > 0:
        return float(units)
    raise DriveValueError(f"units must be a unit name or a positive number of metres per unit, got {units!r}")


def _axis_rotation(axis: int, angles: np.ndarray) -> np.ndarray:
    """Rotations (T, 3, 3) by `angles` (T,) radians about coordinate axis 0, 1 or 2."""
    i, j, k = axis, (axis + 1) % 3, (axis + 2) % 3
    c, s = np.cos(angles), np.sin(angles)
    m = np.zeros(angles.shape + (3, 3))
    m[..., i, i] = 1.0
    m[..., j, j] = c
    m[..., k, k] = c
    m[..., j, k] = -s
    m[..., k, j] = s
    return m


def _matrix_to_euler(m: np.ndarray, order: tuple[int, int, int]) -> np.ndarray:
    """Angles (..., 3) radians (a, b, c) with m = R_i(a) · R_j(b) · R_k(c) for order (i, j, k);
    b is in [-90°, 90°], and at gimbal lock (cos b ≈ 0) c is 0."""
    i, j, k = order
    sign = 1.0 if order in _CYCLIC else -1.0
    cos_b = np.hypot(m[..., i, i], m[..., i, j])
    b = np.arctan2(sign * m[..., i, k], cos_b)
    locked = cos_b < 1e-9
    a = np.where(locked, np.arctan2(sign * m[..., k, j], m[..., j, j]), np.arctan2(-sign * m[..., j, k], m[..., k, k]))
    c = np.where(locked, 0.0, np.arctan2(-sign * m[..., i, j], m[..., i, i]))
    return np.stack([a, b, c], axis=-1)


def _count(tok: str) -> int | None:
    """`tok` as a whole number written in ASCII digits (capped at 10**18), or None if it is not."""
    if not (tok.isascii() and tok.isdigit()):
        return None
    return int(tok) if len(tok) <= 18 else 10**18


def _strip(line: str) -> str:
    """The line without its '#' comment."""
    return line.split("#", 1)[0] if "#" in line else line


def _show(text: str) -> str:
    """`text` quoted for an error message, shortened."""
    return repr(text if len(text) <= 40 else text[:37] + "...")
