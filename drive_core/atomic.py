"""Atomic writes: output goes to a temporary file beside the target and is renamed over it only
when complete, so a failed or interrupted write never leaves a half-written file. The temporary
file is removed on any exception, including the SystemExit the CLI and the studio raise on
SIGTERM (`exit_on_sigterm`), so a killed export leaves nothing behind. Files that belong together
(a rig's JSON and its skin) go through `write_atomic_files`: all are written and fsynced before
the first rename, so at most the renames themselves can be split by a crash, and readers detect
that by a digest (see drive_core/rig.py)."""

from __future__ import annotations

import atexit
import os
import signal
import tempfile
import threading
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import Iterable, Iterator, Sequence

from drive_core.errors import DriveError


@contextmanager
def atomic_output(path: str | os.PathLike, suffix: str = ".tmp") -> Iterator[Path]:
    """Yield a temporary path beside `path` (ending in `suffix`, so tools that pick formats by
    extension still work); on success it replaces `path`. OS errors become DriveError. SIGTERM
    and SIGINT are held while the temporary file is made and while it is removed, so a signal
    (which raises in the main thread) cannot land between creating it and owning its clean-up."""
    target = Path(path)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        mode = target.stat().st_mode & 0o777 if target.exists() else 0o644
        with _signals_held():
            fd, name = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=suffix)
            os.close(fd)
            tmp = Path(name)
            _LIVE.add(tmp)
    except OSError as exc:
        raise DriveError(f"{target}: cannot write: {exc.strerror or exc}") from None
    try:
        yield tmp
        os.chmod(tmp, mode)
        os.replace(tmp, target)
        _fsync_folder(target.parent)
    except OSError as exc:
        raise DriveError(f"{target}: cannot write: {exc.strerror or exc}") from None
    finally:
        with _signals_held():
            if tmp.exists():
                tmp.unlink()
            _LIVE.discard(tmp)


#: Temporary files made and not yet renamed or removed; whatever an interrupted unwinding leaves
#: here is removed when the interpreter exits (after Ctrl-C or SIGTERM too).
_LIVE: set[Path] = set()


@atexit.register
def _remove_leftovers() -> None:
    for tmp in list(_LIVE):
        try:
            tmp.unlink()
        except OSError:
            pass
    _LIVE.clear()


@contextmanager
def _signals_held() -> Iterator[None]:
    """Hold SIGTERM and SIGINT in the main thread (elsewhere a no-op): one arriving meanwhile is
    recorded and raised again on leaving, for the handler that was in place (nested holds pass it
    outward). Held at the Python level, a signal stays with the interpreter whichever thread the
    kernel delivers it to; a thread's signal mask covers that thread only (numpy's BLAS starts
    others)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[int] = []

    def defer(signum, frame):
        pending.append(signum)

    previous = {sig: signal.signal(sig, defer) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        for sig in dict.fromkeys(pending):
            signal.raise_signal(sig)


def write_atomic(path: str | os.PathLike, payloads: Iterable[bytes]) -> None:
    """Write the concatenated `payloads` to `path` atomically (fsynced before the rename)."""
    with atomic_output(path) as tmp:
        _write_synced(tmp, payloads)


def write_atomic_files(files: Sequence[tuple[str | os.PathLike, bytes]]) -> None:
    """Write each (path, data) to a temporary file beside it and fsync them all; only then rename
    them over their targets, in the given order. Nothing is renamed if any write fails."""
    with ExitStack() as stack:
        with _signals_held():  # every temporary file's clean-up is registered before a signal lands
            temps = [stack.enter_context(atomic_output(path, suffix=Path(path).suffix)) for path, _ in reversed(files)]
        for tmp, (_, data) in zip(reversed(temps), files):
            _write_synced(tmp, [data])
    # leaving the stack renamed them last-entered first: in the given order


def exit_on_sigterm() -> None:
    """Make SIGTERM raise SystemExit(143) in the main thread, so `finally` blocks (temporary
    files, child processes) run as they do for Ctrl-C. Called from another thread: no-op."""
    def terminated(signum, frame):
        raise SystemExit(128 + signal.SIGTERM)

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, terminated)


def _write_synced(path: Path, payloads: Iterable[bytes]) -> None:
    with open(path, "wb") as f:
        for chunk in payloads:
            f.write(chunk)
        f.flush()
        os.fsync(f.fileno())


def _fsync_folder(folder: Path) -> None:
    """Make a rename in `folder` durable (POSIX; a no-op where folders cannot be opened)."""
    if not hasattr(os, "O_DIRECTORY"):
        return
    try:
        fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)
