"""Many files in one command (`drive rig DIR_OR_GLOB -o OUTDIR`, `drive convert DIR_OR_GLOB OUTDIR`):
the inputs of a folder or a glob, one output per input in OUTDIR, one progress bar, and a report.

**Resuming.** A file is skipped when its output exists, is newer than the input, and the last
report (OUTDIR/report.json) says it was made, or skipped, with the same options; anything else
is done again. The report is rewritten (atomically) after every file, so a run that is stopped
resumes where it stopped.

**Failures.** Whatever goes wrong with one file (a bad file, a model error, a worker process that
dies) is that file's row, status "failed" with its error on one line; the other files go on.

**Workers.** `workers` > 1 runs the files in that many spawned processes, each set up once
(`BatchJob.setup`: models loaded, torch threads = max(1, cores // workers)) and then given one
file at a time; `workers` = 1 runs them in this process.

The report: {"format": "drive-batch-report", "version": 1, "command", "output_folder",
"options", "counts": {"ok", "failed", "skipped"}, "seconds", "files": [row]}, a row being
{"file" (absolute path), "output", "status" ("ok", "failed", "skipped"), "seconds", "warnings"
(one line each), "error" (one line or null), "options", **the job's figures (e.g. "joints")}.
"""

from __future__ import annotations

import glob
import json
import multiprocessing
import os
import time
import warnings
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

from drive_core.atomic import write_atomic
from drive_core.errors import DriveError, DriveValueError
from drive_core.io.sog import is_sog_folder
from drive_core.progress import Progress

REPORT_NAME = "report.json"
GLOB_CHARACTERS = frozenset("*?[")
STATUSES = ("ok", "failed", "skipped")


class BatchJob(Protocol):
    """What a batch does to one file. Picklable (it travels to spawned workers)."""

    command: str  # the `drive` verb, for the report

    def options(self) -> dict:
        """The JSON-able options an output depends on (same options -> the same output)."""

    def output_name(self, source: Path) -> str:
        """The output's file name in OUTDIR for the input `source`."""

    def setup(self, threads: int) -> None:
        """Once per process before its first file: load models, use `threads` torch threads."""

    def run(self, source: Path, output: Path) -> dict:
        """Make `output` from `source`; return the row's figures (JSON-able), with an optional
        "warnings" list of one-line strings. Raise on failure."""


def is_batch_input(spec: str) -> bool:
    """Whether `spec` names many files: a folder (but a SOG folder is one file), or a glob
    pattern that is not itself a file."""
    path = Path(spec)
    if path.is_dir():
        return not is_sog_folder(path)
    return not path.exists() and bool(GLOB_CHARACTERS & set(spec))


def expand_inputs(spec: str, suffixes: tuple[str, ...]) -> list[Path]:
    """The files of a folder (not its sub-folders) or of a glob pattern whose extension is one
    of `suffixes`, sorted; none is a usage error (DriveValueError)."""
    path = Path(spec)
    candidates = sorted(path.iterdir()) if path.is_dir() else sorted(Path(p) for p in glob.glob(spec))
    files = [p for p in candidates if p.is_file() and not p.name.startswith(".") and p.suffix.lower() in suffixes]
    if not files:
        raise DriveValueError(f"{spec}: no input files ({', '.join(suffixes)}) in this "
                              f"{'folder' if path.is_dir() else 'pattern'}")
    return files


def output_folder(path: str | os.PathLike | None, verb: str) -> Path:
    """The OUTDIR of a batch, created; a missing one or a file there is a usage error."""
    if path is None:
        raise DriveValueError(f"drive {verb} of a folder or a glob needs an output folder (-o OUTDIR)")
    folder = Path(path)
    if folder.exists() and not folder.is_dir():
        raise DriveValueError(f"{folder}: is a file; give a folder for the outputs")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise DriveError(f"{folder}: cannot make the output folder: {exc.strerror or exc}") from None
    return folder


def threads_per_worker(workers: int, cores: int | None = None) -> int:
    """Torch threads of each of `workers` processes: max(1, cores // workers)."""
    cores = cores or (len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1)
    return max(1, cores // max(1, workers))


@dataclass(frozen=True)
class BatchResult:
    report: dict
    path: Path

    @property
    def failed(self) -> int:
        return self.report["counts"]["failed"]

    def summary_line(self) -> str:
        """One line: how many files failed (and where to read why), or that all went well."""
        counts, total = self.report["counts"], len(self.report["files"])
        if counts["failed"]:
            return f"{counts['failed']} of {total} files failed: see {self.path}"
        return (f"{total} files: {counts['ok']} done, {counts['skipped']} skipped (up to date), "
                f"{self.report['seconds']:.1f} s; report {self.path}")


def _one_line(text, limit: int = 300) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _error_text(exc: BaseException) -> str:
    return _one_line(str(exc) if isinstance(exc, DriveError) else f"{type(exc).__name__}: {exc}")


def _previous_rows(path: Path) -> dict[str, dict]:
    """The rows of an earlier report by file (an unreadable report counts as none)."""
    try:
        rows = json.loads(path.read_text(encoding="utf-8")).get("files", [])
        return {r["file"]: r for r in rows if isinstance(r, dict) and isinstance(r.get("file"), str)}
    except (OSError, ValueError, AttributeError):
        return {}


def _up_to_date(source: Path, output: Path, previous: dict | None, options: dict) -> bool:
    if previous is None or previous.get("status") not in ("ok", "skipped") or previous.get("options") != options:
        return False
    try:
        return output.stat().st_mtime_ns > source.stat().st_mtime_ns
    except OSError:
        return False


# ----------------------------------------------------------------------------- one file, in any process
_WORKER_JOB: list = []  # the job set up in this process


def _set_up(job: BatchJob, threads: int) -> None:
    job.setup(threads)
    _WORKER_JOB[:] = [job]


def _set_up_worker(job: BatchJob, threads: int) -> None:
    """A worker's set-up: a failure (models missing) is kept and becomes every file's error."""
    try:
        _set_up(job, threads)
    except Exception as exc:
        _WORKER_JOB[:] = [exc]


def _run_file(source: str, output: str) -> dict:
    """The row figures of one file in the process's job: {"status", "seconds", "warnings",
    "error", **figures}; never raises for the file's own failures."""
    job = _WORKER_JOB[0]
    if isinstance(job, Exception):
        return {"status": "failed", "seconds": 0.0, "warnings": [], "error": _error_text(job)}
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            figures = dict(job.run(Path(source), Path(output)))
            status, error = "ok", None
        except Exception as exc:  # one file's failure is its row, not the batch's end
            figures, status, error = {}, "failed", _error_text(exc)
    said = [_one_line(w) for w in figures.pop("warnings", [])] + [_one_line(w.message) for w in caught]
    return {"status": status, "seconds": round(time.perf_counter() - t0, 3), "warnings": said, "error": error,
            **figures}


# ----------------------------------------------------------------------------- the batch
def run_batch(job: BatchJob, inputs: list[Path], outdir: Path, workers: int = 1, threads: int | None = None,
              label: str | None = None, progress: bool = True) -> BatchResult:
    """Run `job` on every input not up to date in `outdir` (see the module docstring); the
    report is written to outdir/report.json after each file and returned."""
    if workers < 1:
        raise DriveValueError("--workers must be at least 1")
    outputs = [outdir / job.output_name(p) for p in inputs]
    seen: dict[Path, Path] = {}
    for source, output in zip(inputs, outputs):
        if output in seen:
            raise DriveValueError(f"{seen[output]} and {source} would both write {output}: rename one")
        seen[output] = source
    options, report_path = job.options(), outdir / REPORT_NAME
    previous = _previous_rows(report_path)
    t0 = time.perf_counter()
    rows = []
    for source, output in zip(inputs, outputs):
        key = str(source.resolve())
        row = {"file": key, "output": str(output), "status": None, "seconds": 0.0, "warnings": [], "error": None,
               "options": options}
        if _up_to_date(source, output, previous.get(key), options):
            kept = {k: v for k, v in previous[key].items() if k not in row}
            row.update(kept, status="skipped")
        rows.append(row)
    report = {"format": "drive-batch-report", "version": 1, "command": job.command, "output_folder": str(outdir),
              "options": options, "counts": {}, "seconds": 0.0, "files": rows}

    def save() -> None:
        report["counts"] = {s: sum(r["status"] == s for r in rows) for s in STATUSES}
        report["seconds"] = round(time.perf_counter() - t0, 3)
        write_atomic(report_path, [json.dumps(report, indent=1).encode("utf-8")])

    todo = [i for i, r in enumerate(rows) if r["status"] is None]
    threads = threads or threads_per_worker(min(workers, max(1, len(todo))))
    with Progress(len(rows), label or f"drive {job.command}", enabled=progress) as bar:
        bar.advance(len(rows) - len(todo))

        def finish(i: int, outcome: dict) -> None:
            rows[i].update(outcome)
            save()
            bar.advance()

        try:
            if todo and workers == 1:
                _set_up(job, threads)
                for i in todo:
                    finish(i, _run_file(str(inputs[i]), str(outputs[i])))
            elif todo:
                _run_in_workers(job, todo, inputs, outputs, min(workers, len(todo)), threads, finish)
        finally:
            for r in rows:  # interrupted: what was not done is not claimed done
                if r["status"] is None:
                    r.update(status="failed", error="not done: the run was interrupted")
            save()
    return BatchResult(report, report_path)


CRASHED = "its worker process ended unexpectedly (out of memory or killed?)"


def _run_in_workers(job: BatchJob, todo: list[int], inputs: list[Path], outputs: list[Path], workers: int,
                    threads: int, finish) -> None:
    """Each index of `todo` run in `workers` spawned processes, at most one file per process at a
    time. A process that dies breaks the pool: a file that was alone in flight is failed; when
    several were, each is run again alone in a fresh pool, so only the one that kills its
    process fails."""
    pending, suspects = list(reversed(todo)), []
    context = multiprocessing.get_context("spawn")
    while pending or suspects:
        pool = ProcessPoolExecutor(workers, mp_context=context, initializer=_set_up_worker, initargs=(job, threads))
        running: dict = {}
        try:
            while pending or suspects or running:
                if suspects and not running:
                    i = suspects[-1]
                    running[pool.submit(_run_file, str(inputs[i]), str(outputs[i]))] = i
                    suspects.pop()
                while not suspects and pending and len(running) < workers:
                    i = pending[-1]
                    running[pool.submit(_run_file, str(inputs[i]), str(outputs[i]))] = i
                    pending.pop()
                done, _ = wait(running, return_when=FIRST_COMPLETED)
                for future in done:
                    outcome = future.result()
                    finish(running.pop(future), outcome)
        except BrokenProcessPool:
            if len(running) == 1:
                finish(next(iter(running.values())), {"status": "failed", "error": CRASHED})
            else:
                suspects.extend(running.values())
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
