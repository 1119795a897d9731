"""Deblur many captures in parallel on Dask: one result folder per capture, resumable.

:func:`run_batch` deblurs each capture folder into ``OUT/<capture folder name>/``
with :func:`dualdeblur.results.deblur_pair` (what ``dualdeblur deblur`` does,
so the files and, for the same settings, the images are the same), one Dask
task per capture, on a ``dask.distributed`` cluster: a ``LocalCluster`` of
single-threaded worker processes that it starts and stops, or the cluster of a
``Client`` you pass.

A result folder is written whole or not at all (:func:`dualdeblur.io.output_folder`),
so one that exists with its ``result.json`` is finished: it is skipped, and a
run that was stopped continues where it stopped when run again. A capture that
fails is reported with its error and does not stop the others.

Needs Dask (``pip install 'dualdeblur[dask]'``); nothing else in the package
imports this module.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import signal
import time
import uuid
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

from dask.distributed import Client, LocalCluster, as_completed

from .allocator import tune_allocator
from .pipeline import Settings, settings_dict
from .results import CAPTURE_FILES, capture_files, deblur_pair, read_pair

__all__ = ["BatchReport", "CaptureOutcome", "find_captures", "is_finished", "run_batch"]

#: The file whose presence makes a folder a capture folder.
_CAPTURE_MARKER = CAPTURE_FILES[0]
#: The file whose presence makes a result folder finished (written last, atomically).
_RESULT_MARKER = "result.json"


@dataclass(frozen=True)
class CaptureOutcome:
    """What became of one capture of a batch.

    Attributes
    ----------
    capture : Path
        The capture folder.
    result : Path
        Its result folder, ``OUT/<capture.name>``.
    status : {"done", "skipped", "failed"}
        Deblurred by this run; skipped (the result folder was already finished,
        with the same settings); or failed (nothing was written for it).
    seconds : float
        Wall time of the capture on its worker, seconds (``done``; NaN otherwise).
    error : str
        ``"<exception type>: <first line of its message>"`` (``failed``; ``""`` otherwise).
    depth_trusted : bool
        :attr:`dualdeblur.pipeline.Result.depth_trusted` (``done``; True otherwise).
    depth_misregistration_px : float
        :attr:`dualdeblur.pipeline.Result.depth_misregistration_px` (``done``; NaN otherwise).
    """

    capture: Path
    result: Path
    status: str
    seconds: float = math.nan
    error: str = ""
    depth_trusted: bool = True
    depth_misregistration_px: float = math.nan

    @property
    def name(self) -> str:
        """The capture folder's name (its result folder's)."""
        return self.capture.name

    def __str__(self) -> str:
        if self.status == "done":
            return f"{self.name}: done in {self.seconds:.1f} s, wrote {self.result}"
        if self.status == "skipped":
            return f"{self.name}: skipped, {self.result} is finished"
        return f"{self.name}: failed: {self.error}"


@dataclass(frozen=True)
class BatchReport:
    """What :func:`run_batch` did.

    Attributes
    ----------
    out : Path
        The folder of the result folders.
    outcomes : tuple of CaptureOutcome
        One per capture, in the order of the captures.
    seconds : float
        Wall time of the whole batch, seconds.
    """

    out: Path
    outcomes: tuple[CaptureOutcome, ...]
    seconds: float = math.nan

    def _with(self, status: str) -> tuple[Path, ...]:
        return tuple(o.capture for o in self.outcomes if o.status == status)

    @property
    def done(self) -> tuple[Path, ...]:
        """The captures deblurred by this run."""
        return self._with("done")

    @property
    def skipped(self) -> tuple[Path, ...]:
        """The captures whose result folder was already finished."""
        return self._with("skipped")

    @property
    def failed(self) -> dict[Path, str]:
        """Capture -> its error line, for the captures that failed."""
        return {o.capture: o.error for o in self.outcomes if o.status == "failed"}

    @property
    def ok(self) -> bool:
        """True when no capture failed."""
        return not self.failed


def find_captures(folders: Iterable) -> list[Path]:
    """The capture folders of ``folders``: each one, or its sub-folders that are captures.

    A folder with a ``narrow.png`` is a capture; a folder without one stands for
    its sub-folders that have one (one level down, in name order; hidden
    folders, such as the temporary folders of an unfinished write, are passed
    over). A folder named twice counts once.

    Parameters
    ----------
    folders : iterable of str or Path

    Returns
    -------
    list of Path
        In the order given (sub-folders in name order); their names are unique.

    Raises
    ------
    FileNotFoundError
        A folder that does not exist.
    ValueError
        No folders; a folder with no capture in it or in its sub-folders; two
        captures with the same name (their results would be the same folder).
    """
    found: list[Path] = []
    for folder in map(Path, folders):
        if not folder.is_dir():
            raise FileNotFoundError(f"{folder}: no such capture folder")
        if (folder / _CAPTURE_MARKER).is_file():
            found.append(folder)
            continue
        subs = sorted(
            d
            for d in folder.iterdir()
            if d.is_dir() and not d.name.startswith(".") and (d / _CAPTURE_MARKER).is_file()
        )
        if not subs:
            raise ValueError(
                f"{folder}: no captures found (no {_CAPTURE_MARKER} in it or in its "
                "sub-folders); give capture folders or a folder of them"
            )
        found.extend(subs)
    if not found:
        raise ValueError("no captures found: give capture folders or a folder of them")
    unique: dict[Path, Path] = {}
    by_name: dict[str, Path] = {}
    for cap in found:
        key = cap.resolve()
        if key in unique:
            continue
        if cap.name in by_name:
            raise ValueError(
                f"two captures named {cap.name!r}: {by_name[cap.name]} and {cap}; their "
                "results would be the same folder: rename one or run them into another OUT"
            )
        unique[key] = by_name[cap.name] = cap
    return list(unique.values())


def is_finished(result) -> bool:
    """True when the result folder ``result`` is finished (it has its ``result.json``).

    A result folder appears whole or not at all (:func:`dualdeblur.results.write_result`),
    so one with its ``result.json`` was written to the end.
    """
    return (Path(result) / _RESULT_MARKER).is_file()


def _prepare_worker() -> None:
    """Set up a worker process of the ``LocalCluster`` that :func:`run_batch` starts."""
    tune_allocator()
    # Ctrl-C reaches the whole process group: the batch stops its workers itself
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _check_out(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"{out} is a file, not a folder; choose another OUT")


def _settings_mismatch(result: Path, settings: Settings) -> str:
    """Why the finished ``result`` does not stand for ``settings``; ``""`` when it does."""
    try:
        written = json.loads((result / _RESULT_MARKER).read_text()).get("settings") or {}
    except (OSError, ValueError, AttributeError) as exc:
        return f"ValueError: {result / _RESULT_MARKER} cannot be read ({exc}); move {result} away"
    wanted = json.loads(json.dumps(settings_dict(settings)))
    other = sorted(k for k in wanted if written.get(k) != wanted[k])
    if not other:
        return ""
    return (
        f"ValueError: {result} is finished with other settings ({', '.join(other)}); "
        "give those, another OUT, or move it away to redo it"
    )


def _deblur_capture(capture: Path, result: Path, settings: Settings) -> dict:
    """Deblur one capture into ``result`` (a Dask task); what the report needs of it."""
    t0 = time.perf_counter()
    res = deblur_pair(read_pair(*capture_files(capture)), result, settings=settings)
    return {
        "seconds": time.perf_counter() - t0,
        "depth_trusted": bool(res.depth_trusted),
        "depth_misregistration_px": float(res.depth_misregistration_px),
    }


def _error_line(exc: BaseException) -> str:
    lines = str(exc).splitlines()
    return f"{type(exc).__name__}: {lines[0]}" if lines else type(exc).__name__


def run_batch(
    captures: Iterable,
    out,
    *,
    settings: Settings | None = None,
    client: Client | None = None,
    workers: int = 2,
    progress: Callable[[CaptureOutcome], None] | None = None,
) -> BatchReport:
    """Deblur each capture into ``out/<capture folder name>/`` in parallel on Dask.

    Parameters
    ----------
    captures : iterable of str or Path
        Capture folders (``narrow.png``, ``wide.png``, ``rig.toml``), or folders of
        them (:func:`find_captures`).
    out : str or Path
        The folder of the result folders; created (with its parents) if missing.
        A result folder already there with its ``result.json`` is finished and
        skipped (its capture fails if that says other settings); one there
        without it (and not empty) makes its capture fail.
    settings : Settings, optional
        The same for every capture (default ``Settings()``).
    client : dask.distributed.Client, optional
        The cluster to run on; its workers must import the same dualdeblur. By
        default a ``LocalCluster`` of ``workers`` single-threaded processes is
        started (its workers call :func:`dualdeblur.allocator.tune_allocator`,
        as the ``dualdeblur`` command does, and leave Ctrl-C to this process)
        and closed at the end, or on an error or Ctrl-C here; none is started
        when every result is finished.
    workers : int
        Worker processes of that ``LocalCluster`` (ignored with ``client``).
    progress : callable(CaptureOutcome), optional
        Called with each capture's outcome when it is known: the skipped ones
        first, then each one that is done or failed as it finishes.
        ``str(outcome)`` is a one-line summary (``progress=print`` prints it).

    Returns
    -------
    BatchReport
        Which captures were done, skipped and failed (with their errors).

    Raises
    ------
    FileNotFoundError, ValueError
        As :func:`find_captures`; also ``workers`` < 1.
    NotADirectoryError
        ``out`` is a file.

    Notes
    -----
    Each capture is one task, not retried when it raises: a capture that
    fails is reported and the others go on. The pipeline is deterministic
    given ``settings.seed``, so each result folder holds the images
    ``dualdeblur deblur`` writes for that capture with those settings and BLAS
    on one thread, as Dask's workers run it (docs/batch.md, "Same results").

    Dask starts worker processes with ``spawn``, which imports the main module
    again: in a script, call this under ``if __name__ == "__main__":``.
    """
    t0 = time.perf_counter()
    settings = settings or Settings()
    if client is None and (not isinstance(workers, int) or workers < 1):
        raise ValueError(f"workers must be a whole number >= 1, got {workers!r}")
    captures = find_captures(captures)
    out = Path(out)
    _check_out(out)
    say = progress or (lambda outcome: None)
    outcomes: dict[Path, CaptureOutcome] = {}

    def record(outcome: CaptureOutcome) -> None:
        outcomes[outcome.capture] = outcome
        say(outcome)

    todo = []
    for cap in captures:
        result = out / cap.name
        if is_finished(result):
            error = _settings_mismatch(result, settings)
            if error:
                record(CaptureOutcome(cap, result, "failed", error=error))
            else:
                record(CaptureOutcome(cap, result, "skipped"))
        elif result.exists() and (not result.is_dir() or any(result.iterdir())):
            error = (
                f"FileExistsError: {result} exists but is not a finished result (no "
                f"{_RESULT_MARKER}); move it away and run again"
            )
            record(CaptureOutcome(cap, result, "failed", error=error))
        else:
            todo.append(cap)
    if todo:
        out.mkdir(parents=True, exist_ok=True)
        with contextlib.ExitStack() as stack:
            if client is None:
                cluster = stack.enter_context(
                    LocalCluster(
                        n_workers=workers,
                        threads_per_worker=1,
                        processes=True,
                        dashboard_address=None,
                        silence_logs=logging.ERROR,  # not the cancelled tasks of a Ctrl-C
                    )
                )
                client = stack.enter_context(Client(cluster))
                client.run(_prepare_worker)
            run_id = uuid.uuid4().hex[:8]
            futures = {
                client.submit(
                    _deblur_capture,
                    cap,
                    out / cap.name,
                    settings,
                    key=f"dualdeblur-batch-{run_id}-{i}-{cap.name}",
                    pure=False,
                    retries=0,
                ): cap
                for i, cap in enumerate(todo)
            }
            for future in as_completed(futures):
                cap = futures[future]
                if future.status == "finished":
                    info = future.result()
                    record(CaptureOutcome(cap, out / cap.name, "done", **info))
                else:
                    try:
                        exc = future.exception()
                    except Exception as lost:  # cancelled: the cluster dropped it
                        exc = lost
                    error = _error_line(exc)
                    record(CaptureOutcome(cap, out / cap.name, "failed", error=error))
                future.release()
    return BatchReport(
        out, tuple(outcomes[cap] for cap in captures), seconds=time.perf_counter() - t0
    )
