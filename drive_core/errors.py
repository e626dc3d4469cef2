"""Errors raised for bad input. Every loader raises a `DriveError` subclass naming the file."""

from __future__ import annotations

import os


class DriveError(Exception):
    """Base class of every error the library reports to a user."""


class DriveFormatError(DriveError):
    """A file could not be read: its message names the file and what is wrong with it."""

    def __init__(self, path: str | os.PathLike | None, problem: str):
        self.path = None if path is None else os.fspath(path)
        self.problem = problem
        where = self.path if self.path is not None else "<input>"
        super().__init__(f"{where}: {problem}")


class DriveValueError(DriveError):
    """An argument or in-memory object is invalid (shapes, NaNs, empty sets)."""


class ShaderError(DriveError):
    """A shader file is missing, malformed, or failed to compile or link."""


class GLUnavailableError(DriveError):
    """No OpenGL 4.3 context could be created (missing EGL/Mesa packages or X server)."""
