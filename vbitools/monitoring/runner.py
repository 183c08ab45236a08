"""Running a monitoring service: identify every recording of a manifest, chart each bridge, raise alarms.

:func:`run_monitor` reads a manifest (:mod:`vbitools.monitoring.manifest`),
identifies the bridge frequencies of every recording with their standard
deviations (:func:`identify_pass`, on local worker processes or a Dask
cluster), learns each bridge's baseline from its first passes and charts the
others against it (:func:`vbitools.monitoring.chart.learn_baseline`,
:func:`vbitools.monitoring.chart.control_chart`), and writes the outputs of
:mod:`vbitools.monitoring.outputs`.

Never losing a recording
------------------------
Every identified recording is appended to ``DIR/identified.csv`` (one row,
flushed and synced to disk) the moment its worker returns it. The row's key
is a hash of what the identification depends on: the recording file's path,
size and modification time, the scenario's content and the speed. A re-run
(after a kill, or with a manifest that has grown by new passes) identifies
only the recordings whose key is not in the file; a row cut short by a kill
is dropped and done again. A recording the execution engine lost (a worker
that died) leaves no row and is done on the next run; a recording whose
identification failed is a row with its error (its frequencies empty), kept
like any other. The other outputs are written, each atomically, once every
recording has a row; a lock file keeps two processes from writing one
folder.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
import time as _time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

import numpy as np

from vbitools._io import atomic_path, folder_lock
from vbitools.errors import VbitoolsError
from vbitools.executors import DaskExecutor, ProcessExecutor, TaskLost
from vbitools.monitoring.manifest import (
    MODES,
    Manifest,
    ManifestRow,
    check_recordings,
    read_manifest,
    scenario_digest,
)
from vbitools.monitoring.outputs import write_outputs
from vbitools.pipeline.identify import identify_recording
from vbitools.pipeline.scenario import load_scenario
from vbitools.progress import report
from vbitools.sensing.recordings import read_recording

__all__ = [
    "identify_pass",
    "run_monitor",
    "MonitorReport",
    "MonitorError",
    "parse_baseline",
    "IDENTIFIED_FILE",
    "BASELINE_PASSES",
]

#: The per-recording cache in the output folder.
IDENTIFIED_FILE = "identified.csv"
#: Passes of each bridge that form its baseline when no ``baseline`` period is given.
BASELINE_PASSES = 20
# Version of what a cached row holds: rows of another version are identified again.
_ROW_VERSION = 1
_CACHE_COLUMNS = ["key", *[f"f{j + 1}_{what}" for j in range(MODES) for what in ("hz", "std_hz")],
                  "status", "error", "warnings", "run_time", "cpu_time", "version"]


class MonitorError(VbitoolsError):
    """A monitoring output folder or argument is invalid; the message names it."""


@dataclass(frozen=True)
class MonitorReport:
    """What :func:`run_monitor` did.

    Attributes
    ----------
    folder : pathlib.Path
        The output folder.
    recordings : int
        Rows of the manifest.
    identified : int
        Recordings identified in this run.
    resumed : int
        Recordings whose cached row was reused.
    failed : int
        Recordings whose identification failed (in this run or before).
    lost : int
        Recordings the execution engine lost in this run (done on the next run).
    bridges : dict
        Bridge name -> state (``healthy``, ``alarm``, ``insufficient baseline``).
    alarms : int
        Rows of ``alarms.csv``.
    elapsed : float
        Wall time of the run, s.
    executor : str
        Where the recordings were identified.
    complete : bool
        Whether every recording has a row (the outputs are then written).
    """

    folder: Path
    recordings: int
    identified: int
    resumed: int
    failed: int
    lost: int
    bridges: dict
    alarms: int
    elapsed: float
    executor: str
    complete: bool

    def summary_line(self) -> str:
        """One line for the command line."""
        states = ", ".join(f"{name}: {state}" for name, state in self.bridges.items())
        failed = f", {self.failed} failed" if self.failed else ""
        if not self.complete:
            return (f"monitor: {self.identified} recording(s) identified, {self.resumed} reused, {self.lost} lost by "
                    f"the execution engine{failed}; run the same command again to finish ({self.folder})")
        where = f" on {self.executor}" if self.identified else ""
        return (f"monitor: {self.recordings} recordings ({self.identified} identified, {self.resumed} reused{failed})"
                f"{where} in {self.elapsed:.1f} s; {self.alarms} alarm(s); {states} -> {self.folder}")


# --- the identification of one pass ----------------------------------------------------------------
def identify_pass(scenario, recording, *, speed: float | None = None):
    """Identify the bridge frequencies, with their standard deviations, from one recorded pass.

    The one place the monitoring service identifies a recording:
    :func:`vbitools.pipeline.identify.identify_recording` with the scenario's
    vehicle, sensors, estimator and bridge model (the first
    :data:`~vbitools.monitoring.manifest.MODES` frequencies searched around
    its reference frequencies), and the crossing of
    :func:`vbitools.sensing.crossing.crossing_for_recording` (the recording's
    ``front_axle_position`` column, or ``run.entry_time`` with the speed).

    Parameters
    ----------
    scenario : vbitools.pipeline.scenario.Scenario
        The bridge's design model, the vehicle, its sensors, the estimator
        and the crossing.
    recording : vbitools.sensing.recordings.Recording
        The recorded channels.
    speed : float, optional
        Vehicle speed, m/s (default the scenario's ``run.speed``).

    Returns
    -------
    vbitools.identification.moving_observer.BridgeIdentification
    """

    if speed is not None:
        scenario = load_scenario(scenario.to_dict(), [f"run.speed={float(speed)!r}"])
    return identify_recording(scenario, recording, modes=MODES)


# --- run ---------------------------------------------------------------------------------------------
def parse_baseline(text: str | None) -> tuple[datetime | None, datetime | None] | None:
    """``START/END`` (ISO 8601, either side may be empty) as two datetimes; None for None.

    Parameters
    ----------
    text : str or None
        E.g. ``2026-01-01/2026-03-31T23:59:59``.

    Returns
    -------
    tuple or None
        ``(start, end)``, both ends included; None for an open end.
    """
    if text is None:
        return None
    if text.count("/") != 1:
        raise MonitorError(f"--baseline {text!r} must be START/END in ISO 8601, e.g. 2026-01-01/2026-03-31")
    ends = []
    for part in text.split("/"):
        part = part.strip()
        if not part:
            ends.append(None)
            continue
        try:
            ends.append(datetime.fromisoformat(part))
        except ValueError:
            raise MonitorError(f"--baseline {text!r}: {part!r} is not an ISO 8601 date and time") from None
    start, end = ends
    if start is None and end is None:
        raise MonitorError(f"--baseline {text!r} needs a START or an END")
    if start is not None and end is not None and end < start:
        raise MonitorError(f"--baseline {text!r}: END is before START")
    return start, end


def run_monitor(manifest: str | os.PathLike | Manifest, out: str | os.PathLike, *, workers: int | None = None,
                scheduler=None, executor=None, baseline: str | tuple | None = None,
                bridges: Sequence[str] | None = None, figures: bool = True,
                progress: Callable[[int, int], None] | None = None) -> MonitorReport:
    """Identify every recording of a manifest (resuming), chart every bridge and write the outputs.

    Parameters
    ----------
    manifest : str, Path or Manifest
        The manifest CSV (checked by :func:`~vbitools.monitoring.manifest.read_manifest`).
    out : str or Path
        Output folder (created if missing).
    workers : int, optional
        Local worker processes (default: the CPU count); ignored with
        ``scheduler`` or ``executor``.
    scheduler : str or distributed.Client, optional
        A Dask distributed scheduler (``tcp://HOST:PORT``) to run on.
    executor : vbitools.executors.Executor, optional
        Any executor (overrides ``workers`` and ``scheduler``).
    baseline : str or tuple, optional
        The baseline period, ``START/END`` in ISO 8601 (both ends included,
        either may be open), or a ``(start, end)`` pair of datetimes; default
        the first :data:`BASELINE_PASSES` passes of each bridge.
    bridges : sequence of str, optional
        The known bridges (a row naming another is refused).
    figures : bool
        Write one figure per bridge.
    progress : callable, optional
        ``progress(done, total)`` after every identified recording.

    Returns
    -------
    MonitorReport

    Raises
    ------
    ManifestError
        The manifest or a recording is invalid (before any work).
    MonitorError
        ``out`` is not a folder or is in use by another run.
    vbitools.executors.WorkerLostError
        A local worker process died; the identified recordings are saved.
    """

    started = _time.perf_counter()
    period = parse_baseline(baseline) if isinstance(baseline, str) or baseline is None else tuple(baseline)
    if not isinstance(manifest, Manifest):
        manifest = read_manifest(manifest, bridges=bridges)
    folder = Path(out)
    if folder.exists() and not folder.is_dir():
        raise MonitorError(f"--out {str(folder)!r} exists and is not a folder")
    keys = [_row_key(row, manifest) for row in manifest.rows]
    cache = _Cache(folder / IDENTIFIED_FILE)
    known = cache.peek()
    check_recordings(manifest, skip={row.line for row, key in zip(manifest.rows, keys) if key in known})
    if executor is None and scheduler is not None:
        executor = DaskExecutor(scheduler)  # connect first: an unreachable scheduler leaves no folder behind
    description, identified, lost = "nothing to identify", 0, 0
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with folder_lock(folder, error=MonitorError, what="monitor"):
            finished = cache.load()
            resumed = sum(key in finished for key in keys)
            todo: dict[str, ManifestRow] = {}
            for row, key in zip(manifest.rows, keys):
                if key not in finished:
                    todo.setdefault(key, row)
            if todo:
                if executor is None:
                    executor = ProcessExecutor(workers=workers)
                description = executor.description
                order = list(todo)
                tasks = [{"scenario": manifest.scenarios[todo[key].scenario_source], "file": str(todo[key].path),
                          "speed": None if math.isnan(todo[key].speed) else todo[key].speed} for key in order]
                for index, result in executor.imap_unordered(_identify_task, tasks):
                    if isinstance(result, TaskLost):
                        lost += 1
                        continue
                    row = {"key": order[index], **result, "version": _ROW_VERSION}
                    cache.append(row)
                    finished[order[index]] = cache.typed(row)
                    identified += 1
                    if progress is not None:
                        progress(identified, len(tasks))
                    report("recordings", identified / len(tasks))
            cache.close()
            complete = all(key in finished for key in keys)
            states: dict[str, str] = {}
            alarms = 0
            if complete:
                states, alarms = write_outputs(folder, manifest, [finished[key] for key in keys], period=period,
                                               baseline_passes=BASELINE_PASSES, figures=figures)
    finally:
        cache.close()
        if executor is not None:
            executor.close()
    failed = sum(finished[key]["status"] == "failed" for key in set(keys) if key in finished)
    return MonitorReport(folder=folder, recordings=len(keys), identified=identified, resumed=resumed, failed=failed,
                         lost=lost, bridges=states, alarms=alarms, elapsed=_time.perf_counter() - started,
                         executor=description, complete=complete)


# --- one recording (executed on a worker) -------------------------------------------------------------
_SCENARIOS: dict[str, object] = {}


def _identify_task(task: dict) -> dict:
    """Read one recording and identify it; never raises (an error is the row's ``error``)."""

    started, started_cpu = _time.perf_counter(), _time.thread_time()
    frequencies = np.full(MODES, np.nan)
    std = np.full(MODES, np.nan)
    status, error = "ok", ""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            digest = scenario_digest(task["scenario"])
            if digest not in _SCENARIOS:
                _SCENARIOS[digest] = load_scenario(task["scenario"])
            recording = read_recording(task["file"], name="recording")
            found = identify_pass(_SCENARIOS[digest], recording, speed=task["speed"])
            values = np.asarray(found.identified_hz, dtype=float)[:MODES]
            spread = np.asarray(found.uncertainty_hz, dtype=float)[:MODES]
            frequencies[:values.size] = values
            std[:spread.size] = np.where(np.isfinite(values), spread, np.nan)
        except Exception as exc:  # a failed recording is a row, not the end of the run
            status, error = "failed", _one_line(exc)
    messages = list(dict.fromkeys(_one_line(w.message, with_type=False) for w in caught
                                  if issubclass(w.category, (UserWarning, RuntimeWarning))))
    row: dict = {}
    for j in range(MODES):
        row[f"f{j + 1}_hz"] = float(frequencies[j])
        row[f"f{j + 1}_std_hz"] = float(std[j])
    row.update({"status": status, "error": error, "warnings": "; ".join(messages),
                "run_time": _time.perf_counter() - started, "cpu_time": _time.thread_time() - started_cpu})
    return row


def _one_line(error, *, with_type: bool = True) -> str:
    message = " ".join(str(error).split())
    if not with_type:
        return message
    return f"{type(error).__name__}: {message}" if message else type(error).__name__


def _row_key(row: ManifestRow, manifest: Manifest) -> str:
    """Hash of what a recording's identification depends on (file identity, scenario, speed)."""
    stat = row.path.stat()
    document = [_ROW_VERSION, str(row.path.resolve()), stat.st_size, stat.st_mtime_ns,
                scenario_digest(manifest.scenarios[row.scenario_source]),
                None if math.isnan(row.speed) else repr(row.speed)]
    return hashlib.sha256(json.dumps(document).encode()).hexdigest()[:32]


# --- the cache ---------------------------------------------------------------------------------------
class _Cache:
    """``identified.csv``: appended one flushed, synced row at a time; a row cut short by a kill is dropped."""

    def __init__(self, path: Path):
        self.path = path
        self._handle = None

    def peek(self) -> set[str]:
        """Keys of the complete rows of the current version, without repairing anything."""
        if not self.path.is_file():
            return set()
        return set(self._rows(self.path.read_bytes()))

    def load(self) -> dict[str, dict]:
        """Rows by key (typed); repairs a cut-off last line and starts a new file with its header."""
        if not self.path.exists() or self.path.stat().st_size == 0:
            self._rewrite([])
            return {}
        data = self.path.read_bytes()
        rows = self._rows(data)
        lines = data.count(b"\n") - 1
        if not data.endswith(b"\n") or lines != len(rows) or not data.startswith(",".join(_CACHE_COLUMNS).encode()):
            self._rewrite(list(rows.values()))   # drop damaged, duplicate or old rows
        return {key: self.typed(row) for key, row in rows.items()}

    def _rows(self, data: bytes) -> dict[str, dict]:
        if not data.endswith(b"\n"):
            data = data[: data.rfind(b"\n") + 1]
        try:
            reader = csv.reader(io.StringIO(data.decode("utf-8")))
        except UnicodeDecodeError:
            raise MonitorError(f"{self.path} is damaged (not UTF-8 text); delete it to identify every "
                               f"recording again") from None
        header = next(reader, None)
        rows: dict[str, dict] = {}
        if header is None:
            return rows
        for fields in reader:
            if len(fields) != len(header):
                continue
            row = dict(zip(header, fields))
            if set(header) != set(_CACHE_COLUMNS) or row.get("version") != str(_ROW_VERSION):
                continue
            rows.setdefault(row["key"], row)
        return rows

    @staticmethod
    def typed(row: dict) -> dict:
        """A row with numbers for the frequency columns (NaN for empty)."""
        typed = dict(row)
        for name in _CACHE_COLUMNS:
            if name.endswith("_hz") or name in ("run_time", "cpu_time"):
                text = row.get(name, "")
                typed[name] = float(text) if text not in ("", None) else math.nan
        return typed

    def append(self, row: dict) -> None:
        """Append one row and push it to disk before returning."""
        if self._handle is None:
            self._handle = open(self.path, "a", newline="", encoding="utf-8")
        try:
            self._handle.write(_csv_text([row]))
            self._handle.flush()
            os.fsync(self._handle.fileno())
        except OSError as error:  # disk full: a write names no file
            if error.filename is None:
                error.filename = os.fspath(self.path)
            raise

    def _rewrite(self, rows: list[dict]) -> None:

        self.close()
        with atomic_path(self.path) as tmp:
            with open(tmp, "w", newline="", encoding="utf-8") as handle:
                handle.write(_csv_text(rows, header=True))
                handle.flush()
                os.fsync(handle.fileno())

    def close(self) -> None:
        """Close the append handle."""
        if self._handle is not None:
            self._handle.close()
            self._handle = None


def _csv_text(rows: list[dict], *, header: bool = False) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    if header:
        writer.writerow(_CACHE_COLUMNS)
    for row in rows:
        writer.writerow([_cell(row.get(name, "")) for name in _CACHE_COLUMNS])
    return buffer.getvalue()


def _cell(value) -> str:
    """A CSV field: floats round-trip (repr), NaN empty, text on one line."""
    if value is None:
        return ""
    if isinstance(value, str):
        return " ".join(value.split())
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return "" if not math.isfinite(float(value)) else repr(float(value))
    return str(value)



