"""`glFlush`, which moderngl does not expose: found once in the system's OpenGL library (the
GLVND dispatch libraries on Linux, which reach whatever context is current on the thread, EGL or
GLX), a no-op where none is found."""

from __future__ import annotations

import ctypes
import ctypes.util
from typing import Callable

_LIBRARIES = ("libOpenGL.so.0", "libGL.so.1", "opengl32", "/System/Library/Frameworks/OpenGL.framework/OpenGL")
_flush: Callable[[], None] | None = None
_looked = False


def _find() -> Callable[[], None] | None:
    for name in _LIBRARIES + tuple(filter(None, (ctypes.util.find_library("GL"),))):
        try:
            library = ctypes.CDLL(name)
            function = library.glFlush
        except (OSError, AttributeError):
            continue
        function.restype, function.argtypes = None, []
        return function
    return None


def gl_flush() -> None:
    """Hand the commands issued so far on the current context to the driver (glFlush)."""
    global _flush, _looked
    if not _looked:
        _flush, _looked = _find(), True
    if _flush is not None:
        _flush()
