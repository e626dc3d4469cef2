"""`glFlush`, which moderngl does not expose: found once in the system's OpenGL library (on Linux
the GLVND dispatch library, which reaches the context current on the calling thread; measured
with the EGL contexts of drive_core.render.offscreen), a no-op where none is found."""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
from typing import Callable

_LIBRARIES = ("libOpenGL.so.0", "libGL.so.1", "opengl32", "/System/Library/Frameworks/OpenGL.framework/OpenGL")


@functools.cache
def _gl_flush_function() -> Callable[[], None] | None:
    for name in _LIBRARIES + tuple(filter(None, (ctypes.util.find_library("GL"),))):
        try:
            function = ctypes.CDLL(name).glFlush
        except (OSError, AttributeError):
            continue
        function.restype, function.argtypes = None, []
        return function
    return None


def gl_flush() -> None:
    """Hand the commands issued so far on the current context to the driver (glFlush)."""
    function = _gl_flush_function()
    if function is not None:
        function()
