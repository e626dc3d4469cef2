"""Waiting in the GUI scenarios: on the studio's state (a label, a flag) or a number of frames
after an event, never on the wall clock, so a loaded machine only makes them slower. A condition
that never holds fails after a generous WAIT_TIMEOUT_S."""

from __future__ import annotations

import time
from contextlib import contextmanager

WAIT_TIMEOUT_S = 120.0  # loads and bakes finish on worker threads: minutes on a shared, loaded machine


def wait_until(ctx, condition, what: str, timeout: float = WAIT_TIMEOUT_S) -> None:
    """Let frames run until `condition()` holds."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out waiting for {what}")
        ctx.yield_()


def settle(ctx, condition, what: str, frames: int = 2, timeout: float = WAIT_TIMEOUT_S) -> None:
    """`wait_until(condition)`, then `frames` more frames so every window has drawn what changed."""
    wait_until(ctx, condition, what, timeout)
    ctx.yield_(frames)


def grab_viewport(ctx, studio):
    """The viewport's next rendered frame, read back."""
    vp = studio.viewport
    vp.captured = None
    vp.request_capture()
    wait_until(ctx, lambda: vp.captured is not None, "a viewport capture")
    return vp.captured


def play_through(ctx, playback, frames: int) -> int:
    """Let frames run while `playback` plays until its play head has advanced `frames` clip frames
    (a looping clip counted across the wrap). Returns how far it went."""
    advanced, last = 0, playback.frame

    def far_enough() -> bool:
        nonlocal advanced, last
        advanced += (playback.frame - last) % playback.clip.frames
        last = playback.frame
        return advanced >= frames

    wait_until(ctx, far_enough, f"the play head to advance {frames} frames")
    return advanced


def with_watchdog(runner_params, seconds: float):
    """runner_params whose test engine lets one scenario run `seconds` (its default aborts a test
    after 60 s; frames are slow on llvmpipe). testing.run chains our hook."""
    from imgui_bundle import hello_imgui, imgui

    def register_tests() -> None:
        io = imgui.test_engine.get_io(hello_imgui.get_imgui_test_engine())
        io.config_watchdog_warning = seconds / 2
        io.config_watchdog_kill_test = seconds
        io.config_watchdog_kill_app = seconds + 30.0

    runner_params.callbacks.register_tests = register_tests
    return runner_params


@contextmanager
def slow_double_clicks(seconds: float = 30.0):
    """Two clicks count as a double click up to `seconds` apart (imgui's 0.3 s is less than one
    frame on a loaded machine, where the test engine's double click would read as two clicks)."""
    from imgui_bundle import imgui

    io = imgui.get_io()
    kept = io.mouse_double_click_time, io.mouse_single_click_delay
    io.mouse_double_click_time, io.mouse_single_click_delay = seconds, 2 * seconds
    try:
        yield
    finally:
        io.mouse_double_click_time, io.mouse_single_click_delay = kept
