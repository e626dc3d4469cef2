"""Load GLSL files from `shaders/`: `#include "file"`, injected `#define`s, and `#line`
directives so driver errors point at the right file and line."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import moderngl

from drive_core.errors import ShaderError
from drive_core.resources import shader_dir

_INCLUDE = re.compile(r'^\s*#\s*include\s+"([^"]+)"\s*$')
_VERSION = re.compile(r"^\s*#\s*version\s+\d+")
# Mesa: "0:12(5): error: ..."; NVIDIA: "0(12) : error C0000: ..."
_ERROR_LOCATION = re.compile(r"\b(\d+)(?::(\d+)\((\d+)\)|\((\d+)\))")


@dataclass
class ShaderSource:
    """Expanded GLSL text plus the table mapping `#line` source numbers back to file names."""

    text: str
    files: list[str] = field(default_factory=list)

    def explain(self, log: str) -> str:
        """Rewrite a driver log so each 'N:LINE' location names the file instead of N."""

        def name(match: re.Match) -> str:
            source = int(match.group(1))
            line = match.group(2) or match.group(4)
            filename = self.files[source] if source < len(self.files) else f"source {source}"
            return f"{filename}:{line}"

        return "\n".join(_ERROR_LOCATION.sub(name, row, count=1) for row in log.strip().splitlines())


def load_source(name: str, defines: Mapping[str, object] | None = None, root: Path | None = None) -> ShaderSource:
    """Expand shader file `name` (relative to `root`, default the shipped shaders/ folder).

    The first line must be `#version`; `defines` are inserted right after it as
    `#define KEY VALUE`. Includes are resolved relative to `root`, each at most once per chain
    (a cycle is an error)."""
    root = shader_dir() if root is None else Path(root)
    source = ShaderSource(text="")
    lines = _expand(root, name, source, stack=())
    if not lines or not _VERSION.match(lines[0]):
        raise ShaderError(f"{name}: the first line must be a #version directive")
    header = [lines[0]]
    header += [f"#define {key} {value}".rstrip() for key, value in (defines or {}).items()]
    header.append("#line 2 0")
    source.text = "\n".join(header + lines[1:]) + "\n"
    return source


def _expand(root: Path, name: str, source: ShaderSource, stack: tuple[str, ...]) -> list[str]:
    if name in stack:
        raise ShaderError(f"include cycle: {' -> '.join(stack + (name,))}")
    path = root / name
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        where = f" (included from {stack[-1]})" if stack else ""
        raise ShaderError(f"cannot read shader {path}{where}: {exc}") from None
    file_id = len(source.files)
    source.files.append(name)
    out: list[str] = []
    for number, line in enumerate(text.splitlines(), start=1):
        match = _INCLUDE.match(line)
        if match:
            out += _expand(root, match.group(1), source, stack + (name,))
            out.append(f"#line {number + 1} {file_id}")
        else:
            out.append(line)
    if stack:  # an included file starts with its own line numbering
        out.insert(0, f"#line 1 {file_id}")
    return out


def compute_shader(ctx: moderngl.Context, name: str, defines: Mapping[str, object] | None = None,
                   root: Path | None = None) -> moderngl.ComputeShader:
    """Compile a compute shader file; a driver error becomes a ShaderError naming file:line."""
    source = load_source(name, defines, root)
    try:
        return ctx.compute_shader(source.text)
    except moderngl.Error as exc:
        raise ShaderError(f"{name} failed to compile:\n{source.explain(str(exc))}") from None


def program(ctx: moderngl.Context, name: str, defines: Mapping[str, object] | None = None,
            root: Path | None = None) -> moderngl.Program:
    """Compile a vertex+fragment program from one file with VERTEX_SHADER / FRAGMENT_SHADER stages."""
    base = dict(defines or {})
    vertex = load_source(name, {**base, "VERTEX_SHADER": 1}, root)
    fragment = load_source(name, {**base, "FRAGMENT_SHADER": 1}, root)
    try:
        return ctx.program(vertex_shader=vertex.text, fragment_shader=fragment.text)
    except moderngl.Error as exc:
        raise ShaderError(f"{name} failed to compile or link:\n{vertex.explain(str(exc))}") from None


def set_uniforms(program: moderngl.ComputeShader | moderngl.Program, **values) -> None:
    """Set the uniforms a shader actually uses (the compiler drops unused ones)."""
    for name, value in values.items():
        if name in program:
            program[name] = value
