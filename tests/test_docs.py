"""The documentation agrees with the code: the defaults it quotes are the code's constants, and
every relative link in README.md and docs/*.md points at a file (and heading) that exists."""

from __future__ import annotations

import importlib
import re
from pathlib import Path

import pytest

from drive_core.rigging import predictors, rigger

ROOT = Path(__file__).resolve().parents[1]
METHOD = ROOT / "docs" / "method.md"
DOC_FILES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]

#: The constants the defaults table in docs/method.md must list, and their values in the code.
DEFAULTS = {
    'drive_core.rigging.rigger.DEFAULT_STEPS["body"]': rigger.DEFAULT_STEPS["body"],
    'drive_core.rigging.rigger.DEFAULT_STEPS["other"]': rigger.DEFAULT_STEPS["other"],
    "drive_core.rigging.predictors.BODY_SAMPLES": predictors.BODY_SAMPLES,
    "drive_core.rigging.predictors.CONSENSUS_SAMPLES": predictors.CONSENSUS_SAMPLES,
    "drive_core.rigging.predictors.CONSENSUS_MERGE": predictors.CONSENSUS_MERGE,
    "drive_core.rigging.predictors.SURFACE_GAP": predictors.SURFACE_GAP,
}

#: Short names the prose uses in `NAME = value` and `NAME["key"] = value` form.
SHORT_NAMES = {
    "DEFAULT_STEPS": rigger.DEFAULT_STEPS,
    "BODY_SAMPLES": predictors.BODY_SAMPLES,
    "CONSENSUS_SAMPLES": predictors.CONSENSUS_SAMPLES,
    "CONSENSUS_MERGE": predictors.CONSENSUS_MERGE,
    "SURFACE_GAP": predictors.SURFACE_GAP,
}

FENCE = re.compile(r"^(```|~~~).*?^\1[^\n]*$", re.M | re.S)
LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
HEADING = re.compile(r"^(#{1,6})\s+(.+?)\s*#*\s*$", re.M)


def prose(path: Path) -> str:
    """The file's text without fenced code blocks."""
    return FENCE.sub("", path.read_text(encoding="utf-8"))


def flat(path: Path) -> str:
    """The prose with all whitespace runs (line breaks included) collapsed to one space."""
    return re.sub(r"\s+", " ", prose(path))


def resolve(expression: str):
    """'package.module.NAME' or 'package.module.NAME["key"]' -> the value in the code."""
    match = re.fullmatch(r'([\w.]+)\.(\w+)(?:\["(\w+)"\])?', expression)
    assert match, f"cannot read the constant {expression!r}"
    value = getattr(importlib.import_module(match[1]), match[2])
    return value[match[3]] if match[3] else value


def defaults_table() -> dict[str, str]:
    text = METHOD.read_text(encoding="utf-8")
    block = re.search(r"<!-- defaults:begin -->(.*?)<!-- defaults:end -->", text, re.S)
    assert block, "docs/method.md lacks the defaults table markers"
    rows = {}
    for line in block[1].strip().splitlines()[2:]:  # skip the header and the |---| line
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        assert len(cells) == 3, f"defaults table row {line!r} must have 3 cells"
        rows[cells[2].strip("`")] = cells[1]
    return rows


def test_defaults_table_lists_the_code_constants():
    rows = defaults_table()
    assert set(rows) == set(DEFAULTS)
    for constant, quoted in rows.items():
        assert float(quoted) == pytest.approx(resolve(constant)), constant
        assert resolve(constant) == DEFAULTS[constant]


@pytest.mark.parametrize("path", DOC_FILES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_quoted_constants_match_the_code(path):
    """Every `NAME = value` (or `NAME["key"] = value`) the text quotes is the code's value."""
    for name, key, value in re.findall(r"`(\w+)(?:\[\"(\w+)\"\])?`\s*=\s*([0-9.]+)", flat(path)):
        if name not in SHORT_NAMES:
            continue
        actual = SHORT_NAMES[name][key] if key else SHORT_NAMES[name]
        assert float(value.rstrip(".")) == pytest.approx(actual), f"{path.name}: {name}[{key}] = {value}"


SAMPLER_PHRASES = (
    # (pattern, the code's (samples, steps)): how README and docs state the default samplers
    (r"mean of (\d+) samples at (\d+) DDIM steps", (predictors.BODY_SAMPLES, rigger.DEFAULT_STEPS["body"])),
    (r"consensus of (\d+) samples at (\d+) DDIM steps",
     (predictors.CONSENSUS_SAMPLES, rigger.DEFAULT_STEPS["other"])),
)


@pytest.mark.parametrize("name", ["README.md", "docs/method.md", "docs/results.md"])
def test_default_samplers_quoted_as_in_the_code(name):
    text = flat(ROOT / name)
    for pattern, expected in SAMPLER_PHRASES:
        found = [(int(a), int(b)) for a, b in re.findall(pattern, text)]
        assert found, f"{name} does not state the default sampler ({pattern!r})"
        assert all(f == expected for f in found), f"{name}: {found} against the code's {expected}"


def slug(heading: str) -> str:
    """GitHub's anchor for a heading: markup dropped, lower case, punctuation removed, spaces to '-'."""
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", heading)
    text = re.sub(r"[`*_~]", "", text).strip().lower()
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def anchors(path: Path) -> set[str]:
    seen: dict[str, int] = {}
    out = set()
    for _, title in HEADING.findall(prose(path)):
        base = slug(title)
        n = seen.get(base, 0)
        out.add(base if n == 0 else f"{base}-{n}")
        seen[base] = n + 1
    return out


@pytest.mark.parametrize("path", DOC_FILES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_relative_links_point_at_files_in_the_repository(path):
    missing = []
    for target in LINK.findall(prose(path)):
        if re.match(r"[a-z][a-z0-9+.-]*:", target, re.I):  # http:, https:, mailto:
            continue
        file_part, _, fragment = target.partition("#")
        dest = (path.parent / file_part).resolve() if file_part else path
        if ROOT not in dest.parents and dest != ROOT:
            missing.append(f"{target} (outside the repository)")
        elif not dest.exists():
            missing.append(target)
        elif fragment and dest.suffix == ".md" and fragment not in anchors(dest):
            missing.append(f"{target} (no such heading)")
    assert not missing, f"{path.relative_to(ROOT)}: broken links: {', '.join(missing)}"


def test_docs_exist():
    names = {p.relative_to(ROOT).as_posix() for p in DOC_FILES}
    assert {"README.md", "docs/method.md", "docs/results.md", "docs/rig_format.md"} <= names
