"""Autodesk FBX files, read through the Open Asset Import Library's command-line tool (`assimp`,
Debian/Ubuntu package `assimp-utils`): the file is converted to a binary glTF in a temporary
folder and read by the glTF reader, so an FBX's skeleton, skin weights and mesh come through
the same code as a GLB's.

The conversion runs on a copy of the file's bytes, so a path with unusual characters, a pipe or
a device never reaches the tool. The document returned names the FBX as its path: errors name
the user's file, and an external texture the FBX refers to by a relative name is looked for in
the FBX's own folder.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import subprocess
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

from drive_core.errors import DriveFormatError
from drive_core.files import read_file_bytes
from drive_core.io.gltf_document import GltfDocument, read_gltf

FBX_EXTENSION = ".fbx"
ASSIMP = "assimp"
ASSIMP_PACKAGE = "assimp-utils"
#: Seconds the conversion of one file may take before it is given up.
CONVERT_TIMEOUT_S = 300
_BINARY_MAGIC = b"Kaydara FBX Binary"
_ASCII_MARK = b"FBXHeaderExtension"
_ASCII_PROBE = 1 << 16  # bytes of an ASCII FBX searched for its header


def is_fbx_path(path: str | os.PathLike) -> bool:
    """Whether `path` has the .fbx extension (any case)."""
    return os.fspath(path).lower().endswith(FBX_EXTENSION)


def assimp_available() -> bool:
    """Whether the `assimp` command-line tool is on PATH."""
    return shutil.which(ASSIMP) is not None


def _last_error(output: str) -> str:
    """The tool's last line saying ERROR (else its last line), shortened."""
    lines = [line.strip() for line in output.splitlines() if line.strip()]
    errors = [line for line in lines if "error" in line.lower()]
    text = (errors or lines or ["no output"])[-1]
    return text if len(text) <= 200 else text[:197] + "..."


@contextmanager
def fbx_as_glb(path: str | os.PathLike) -> Iterator[Path]:
    """A binary glTF converted from the FBX at `path` by assimp, in a temporary folder removed on
    exit. Raises DriveFormatError naming `path` when it is not an FBX (no binary magic, no ASCII
    header), when assimp is missing, fails or runs past CONVERT_TIMEOUT_S."""
    data = read_file_bytes(path)
    if not (data.startswith(_BINARY_MAGIC) or _ASCII_MARK in data[:_ASCII_PROBE]):
        raise DriveFormatError(path, "not an FBX file (neither the binary header 'Kaydara FBX Binary' "
                                     "nor an ASCII FBX header)")
    tool = shutil.which(ASSIMP)
    if tool is None:
        raise DriveFormatError(path, f"reading FBX needs the assimp command-line tool; on Debian/Ubuntu: "
                                     f"apt-get install {ASSIMP_PACKAGE}")
    with tempfile.TemporaryDirectory(prefix="drive-fbx-") as folder:
        source, target = Path(folder) / "input.fbx", Path(folder) / "converted.glb"
        source.write_bytes(data)
        try:
            done = subprocess.run([tool, "export", str(source), str(target), "-f", "glb2"], capture_output=True,
                                  text=True, errors="replace", timeout=CONVERT_TIMEOUT_S, cwd=folder)
        except subprocess.TimeoutExpired:
            raise DriveFormatError(path, f"assimp did not convert it within {CONVERT_TIMEOUT_S} s") from None
        if done.returncode != 0 or not target.is_file():
            raise DriveFormatError(path, f"assimp could not convert it: {_last_error(done.stdout + done.stderr)}")
        yield target


def read_fbx(path: str | os.PathLike) -> GltfDocument:
    """The glTF document assimp converts the FBX at `path` to, its buffers loaded, with `path`
    as its path (see the module docstring). DriveFormatError naming `path` on any problem."""
    with fbx_as_glb(path) as glb:
        try:
            doc = read_gltf(glb)
        except DriveFormatError as exc:
            raise DriveFormatError(path, f"assimp's conversion is unreadable: {exc.problem}") from None
    return dataclasses.replace(doc, path=Path(path))
