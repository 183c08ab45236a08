r"""Parameter studies: many simulate-estimate-identify runs over a grid and random draws.

A study file names a base scenario and what to vary in it: a grid, random
draws, or both, over any ``SECTION.KEY`` of the scenario.

.. code-block:: toml

    name = "speed-and-noise"
    scenario = "paper-two-axle"   # built-in name or TOML path (relative to this file)
    seed = 0                      # random draws come from this seed
    estimators = ["akf", "aks"]   # optional; default: the scenario's [estimator].method; each with
                                  # its own defaults (vbitools.pipeline.scenario.Scenario.for_estimator)

    [set]                         # fixed overrides of the base scenario (like --set)
    "run.entry_time" = 2.0

    [grid]                        # every combination of these values
    "run.speed" = [10.0, 20.0]
    "road.seed" = [1, 2]

    vehicle = [                   # a name, not SECTION.KEY: keys varied together
        { "vehicle.model" = "two-axle", "sensors.elongations" = ["suspension0", "suspension1"] },
        { "vehicle.model" = "three-axle", "sensors.elongations" = ["suspension0", "suspension1", "suspension2"] },
    ]

    [random]                      # `samples` draws, crossed with every grid point
    samples = 100
    "sensors.noise" = { uniform = [0.0, 0.05] }
    "vehicle.body_mass" = { normal = [4480.0, 200.0] }

A ``[detectability]`` table makes the study a detectability study
(:mod:`vbitools.studies.detectability`): its runs identify from the design bridge's
frequencies and the complete study writes the detection and false-alarm
rates of a control chart.

Runs
----
The runs are every grid point (first key slowest) times every random sample
times every estimator, numbered from 0 in that order. All runs are derived
before any is executed, so the same study gives the same runs, and the same
rows, on any executor and any number of workers.

Random draws
    Each random key has its own generator,
    ``numpy.random.default_rng(numpy.random.SeedSequence([seed, k]))`` with
    ``k`` the first 8 bytes (little-endian) of the SHA-256 digest of the
    key's name, and draws all ``samples`` values at once. A key's draws
    therefore do not depend on the other keys or their order, and raising
    ``samples`` keeps the first draws (the finished runs are reused). Sample
    ``s`` of every key is used with every grid point (common random numbers:
    the grid's effect is not mixed with a change of draws). Distributions:
    ``uniform = [low, high]``, ``normal = [mean, std]``,
    ``integers = [low, high]`` (both ends included, e.g. road seeds) and
    ``choice = [a, b, ...]`` (any scenario values, e.g. road classes).

Each run
    loads its scenario, simulates and measures the crossing and builds the
    model (:func:`vbitools.pipeline.estimate.prepare_estimation`), runs the run's
    estimator (:func:`vbitools.pipeline.estimate.solve_estimation`) and identifies
    the bridge frequencies from the estimate (:func:`_identify`). Runs that
    differ only in the estimator are one task and share the simulation. Any
    error of a run is caught and recorded: a failed run is a row with its
    one-line error and does not stop the study.

Results
-------
``DIR/results.csv``: one row per run with ``run`` (number), ``run_id`` (a
hash of the run's complete scenario and estimator), one column per varied key
named exactly as the key (``run.speed``, ...), ``estimator``, then

``rel_rms_error``
    the worst wheel's relative RMS error of the contact-point acceleration
    estimate, :math:`\max_i \lVert \hat{\ddot u}_i - \ddot u_i\rVert /
    \lVert \ddot u_i\rVert` after the filter start-up
    (:data:`vbitools.pipeline.estimate.ERROR_START`), -;
``rel_rms_error_contact<i>``, ``correlation_contact<i>``
    per wheel, front (0) first, as the model's inputs
    ``contact<i>_acceleration`` (results of older versions, with columns
    ``..._axle<i>``, are read and resumed under these names);
``residual_rel_rms_error``, ``residual_correlation``
    of the residual response (rear minus front wheel, low-passed at 45 Hz,
    vehicles with two or more axles);
``identified_f<n>``
    identified frequency of bridge mode n, Hz (empty when none was found);
``bridge_f<n>``
    the bridge's finite-element frequency of mode n, Hz;
``frequency_error_f<n>``
    ``identified_f<n> / bridge_f<n> - 1``, -;
``identified_std_f<n>``
    the identification's standard deviation of ``identified_f<n>``, Hz
    (:attr:`vbitools.identification.moving_observer.BridgeIdentification.uncertainty_hz`;
    empty for a one-axle vehicle, whose peak picking gives none; results of
    older versions, without these columns, are read and resumed with them
    empty);
``run_time``, ``cpu_time``
    wall time and CPU time (of the worker's thread) of the run on its worker
    (imports excluded; a simulation shared by several estimators counts in
    each of their rows), s: on a shared machine the CPU time stays what the
    run costs while the wall time grows;
``status``, ``error``, ``warnings``
    ``ok`` or ``failed``, the error and the warnings of the run (one line
    each).

A missing value (a failed run, a mode not identified) is an empty field.
Read the table with :func:`read_results`, or ``pandas.read_csv``.

Never losing a run
------------------
Every finished run is appended to ``results.csv`` and flushed to disk as it
arrives. A re-run skips the runs already in the file, so a study that was
stopped (even with SIGKILL) continues where it stopped: a row cut short by
the kill is dropped and run again, and no run is written twice. When the
study is complete the rows are put in run order. ``DIR/study.json`` holds a
hash of the study (the study file's content, the base scenario's content and
the estimators): a different study in the same folder is refused unless
``force=True``, which moves the old results into
``DIR/previous-<hash>/`` and reuses the rows of runs that are unchanged.
A lock file keeps two processes from writing one folder.
"""

from __future__ import annotations

import csv
import hashlib
import io
import itertools
import json
import math
import os
import re
import shutil
import time as _time
import tomllib
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from vbitools import __version__
from vbitools._io import atomic_path, folder_lock, json_safe, save_arrays, save_json
from vbitools.errors import VbitoolsError
from vbitools.estimation.registry import estimator_names
from vbitools.executors import DaskExecutor, ProcessExecutor, TaskLost
from vbitools.identification.moving_observer import identify_bridge_frequencies
from vbitools.pipeline.estimate import prepare_estimation, solve_estimation
from vbitools.pipeline.reproduce import RESIDUAL_CUTOFF
from vbitools.pipeline.scenario import BUILTIN_SCENARIOS, load_scenario
from vbitools.plotting import plot_study_summary
from vbitools.signals.analysis import identify_frequencies, lowpass, residual_response
from vbitools.studies.detectability import DetectabilitySettings, design_frequencies, write_detectability

__all__ = [
    "Study",
    "StudyRun",
    "StudyError",
    "StudyProgress",
    "StudyReport",
    "load_study",
    "run_study",
    "read_results",
    "summarize_study",
    "estimator_choices",
    "DISTRIBUTIONS",
    "IDENTIFIED_MODES",
    "IDENTIFICATION_BAND",
    "RESULTS_FILE",
    "MANIFEST_FILE",
    "SUMMARY_FIGURE",
    "POOR_ERROR",
    "RunCounts",
    "count_runs",
]

#: Random distributions of a ``[random]`` key and their parameters.
DISTRIBUTIONS = {
    "uniform": "[low, high]",
    "normal": "[mean, std]",
    "integers": "[low, high], both included",
    "choice": "[value, value, ...]",
}
#: Number of identified bridge frequencies per run (columns ``identified_f1`` ...).
IDENTIFIED_MODES = 3
#: A spectral peak counts for mode n within this fraction of its finite-element frequency.
IDENTIFICATION_BAND = 0.2
#: The results table in the output folder.
RESULTS_FILE = "results.csv"
#: The study's identity (hash), columns and run count in the output folder.
MANIFEST_FILE = "study.json"
#: The summary figure in the output folder.
SUMMARY_FIGURE = "summary.png"
#: Worst-wheel relative RMS error above which a run counts as poor, -: its error is half the size of the
#: contact acceleration itself (a correlation of at most 0.87 with it), so nothing the bridge adds (a few
#: per cent of the signal) can be read from it.
POOR_ERROR = 0.5
#: A copy of the study file in the output folder.
STUDY_COPY = "study.toml"
#: Folder of the per-run arrays (``--keep-arrays``).
ARRAYS_FOLDER = "arrays"
#: A numeric key with more distinct values than this is summarised in quantile bins.
SUMMARY_GROUPS = 10
#: Number of equal-count bins of such a key.
SUMMARY_BINS = 5
#: Most runs a study may have. Every run is derived (its scenario loaded and
#: checked, about 1.5 ms and a few kB each) before any is executed, and each
#: takes seconds to run: a larger study is better split into several.
MAX_RUNS = 10_000

_TOP_LEVEL = {"name": str, "description": str, "scenario": str, "seed": int, "estimators": list}
_TABLES = ("set", "grid", "random", "detectability")


class StudyError(VbitoolsError):
    """A study file, a study folder or an argument of a study is invalid; the message names it."""


@dataclass(frozen=True)
class StudyRun:
    """One run of a study, fully derived before execution.

    Attributes
    ----------
    index : int
        Run number, from 0 in the study's order.
    values : dict
        Varied key -> value of this run (grid and random keys).
    estimator : str
        Estimator name.
    method : str or None
        Estimator given to :func:`vbitools.pipeline.estimate.run_estimation` (None:
        the scenario's ``[estimator].method``).
    scenario : dict
        The run's complete scenario (a mapping for
        :func:`vbitools.pipeline.scenario.load_scenario`).
    run_id : str
        16 hex digits of the SHA-256 of the scenario and estimator: equal
        ids mean equal runs.
    """

    index: int
    values: dict
    estimator: str
    method: str | None
    scenario: dict = field(repr=False)
    run_id: str = ""


@dataclass(frozen=True)
class Study:
    """A parameter study: a base scenario, fixed overrides, a grid and random draws.

    Use :func:`load_study` for a study file; build one directly for a study
    in Python.

    Attributes
    ----------
    scenario : str
        Base scenario: built-in name or TOML path.
    grid : mapping
        ``"SECTION.KEY"`` -> non-empty sequence of values; every combination
        is run.
    random : mapping
        ``"SECTION.KEY"`` -> ``{distribution: parameters}`` (see
        :data:`DISTRIBUTIONS`); needs ``samples``.
    samples : int
        Number of random draws (0 without random keys).
    seed : int
        Seed of the random draws (>= 0).
    fixed : mapping
        ``"SECTION.KEY"`` -> value applied to every run (the ``[set]`` table).
    estimators : tuple of str
        Estimator names, one run each; empty: the scenario's own.
    name : str
        Study name (default: the study file's name).
    description : str
        Free text.
    source_text : str
        The study file's text (copied into the output folder).
    detectability : mapping
        The ``[detectability]`` table: this is a detectability study
        (:mod:`vbitools.studies.detectability`; its runs identify from the design
        bridge's frequencies, and a complete study writes
        ``detectability.csv`` and ``detectability.png``). Empty: an ordinary
        study.
    """

    scenario: str
    grid: Mapping[str, Sequence] = field(default_factory=dict)
    random: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    samples: int = 0
    seed: int = 0
    fixed: Mapping[str, Any] = field(default_factory=dict)
    estimators: tuple[str, ...] = ()
    name: str = "study"
    description: str = ""
    source_text: str = field(default="", repr=False)
    detectability: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        if not isinstance(self.scenario, str) or not self.scenario:
            raise StudyError(f"scenario must be a built-in scenario name or a TOML path, got {self.scenario!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise StudyError(f"seed must be a non-negative integer, got {self.seed!r}")
        if isinstance(self.samples, bool) or not isinstance(self.samples, int) or self.samples < 0:
            raise StudyError(f"random.samples must be a non-negative integer (runs), got {self.samples!r}")
        grid = {}
        for key, values in dict(self.grid).items():
            key = str(key)
            if not isinstance(values, (list, tuple)) or not values:
                raise StudyError(f"grid.{key} must be a non-empty list of values, got {values!r}")
            if "." in key:
                _check_key("grid", key)
                grid[key] = tuple(values)
            else:
                grid[key] = _linked_values(key, values)
        object.__setattr__(self, "grid", grid)
        object.__setattr__(self, "random", {str(k): v for k, v in dict(self.random).items()})
        object.__setattr__(self, "fixed", dict(self.fixed))
        object.__setattr__(self, "estimators", tuple(self.estimators))
        object.__setattr__(self, "detectability", dict(self.detectability))
        if self.detectability:

            DetectabilitySettings.from_table(self.detectability)   # checked before any run
        grid_keys = self._grid_keys()
        if len(set(grid_keys)) != len(grid_keys):
            twice = sorted({key for key in grid_keys if grid_keys.count(key) > 1})
            raise StudyError(f"{', '.join(twice)} is varied by two [grid] entries")
        for key, spec in self.random.items():
            _check_key("random", key)
            _check_distribution(key, spec)
        for key in self.fixed:
            _check_key("set", key)
        if self.random and self.samples < 1:
            raise StudyError(f"random.samples must be a positive integer (runs) with random keys "
                             f"({', '.join(self.random)}), got {self.samples!r}")
        count = math.prod(len(values) for values in grid.values()) * (self.samples if self.random else 1) \
            * max(1, len(self.estimators))
        if count > MAX_RUNS:
            raise StudyError(f"the study has {count:,} runs (grid points x random.samples x estimators), more "
                             f"than the limit of {MAX_RUNS:,}; lower random.samples or split the study")
        for first, second in (("grid", "random"), ("set", "grid"), ("set", "random")):
            tables = {"grid": grid_keys, "random": self.random, "set": self.fixed}
            both = sorted(set(tables[first]) & set(tables[second]))
            if both:
                raise StudyError(f"{', '.join(both)} is in both [{first}] and [{second}]")
        known = estimator_choices()
        for name in self.estimators:
            if name not in known:
                raise StudyError(f"unknown estimator {name!r} (known: {', '.join(known)})")
        if len(set(self.estimators)) != len(self.estimators):
            raise StudyError(f"estimators are listed twice: {list(self.estimators)}")
        if self.estimators and "estimator.method" in self.keys:
            raise StudyError("estimator.method is varied in the study and estimators are given; use one of them")

    @property
    def keys(self) -> tuple[str, ...]:
        """The varied keys (``SECTION.KEY``), grid keys first, in file order."""
        return self._grid_keys() + tuple(self.random)

    def _grid_keys(self) -> tuple[str, ...]:
        keys: list[str] = []
        for axis, values in self.grid.items():
            keys += [axis] if "." in axis else list(values[0])
        return tuple(keys)

    @cached_property
    def base(self) -> dict:
        """The base scenario with the ``[set]`` overrides, as a mapping (loaded once)."""

        try:
            return load_scenario(self.scenario, _overrides(self.fixed), compared=self.estimators).to_dict()
        except ValueError as error:
            raise StudyError(f"study base scenario: {error}") from None

    @cached_property
    def hash(self) -> str:
        """SHA-256 (hex) of what decides the runs: base scenario, set, grid, random, seed, estimators."""
        document = {"base": self.base, "set": self.fixed, "grid": {k: list(v) for k, v in self.grid.items()},
                    "random": self.random, "samples": self.samples, "seed": self.seed,
                    "estimators": list(self.estimators)}
        if self.detectability:   # its runs identify from the design bridge (the analysis settings do not count)
            document["design_reference"] = True
        return hashlib.sha256(_canonical(document).encode()).hexdigest()

    def draws(self) -> dict[str, list]:
        """The random values of every random key, ``samples`` each (see the module docstring)."""
        return {key: _draw(key, spec, seed=self.seed, samples=self.samples) for key, spec in self.random.items()}

    @cached_property
    def runs(self) -> tuple[StudyRun, ...]:
        """Every run of the study, in run order (derived once, before any execution)."""

        draws = self.draws()
        _ = self.base   # the base scenario and [set] are checked once, with their own message
        runs: list[StudyRun] = []
        seen: dict[str, int] = {}  # a repeated run (same grid value twice, equal draws) gets its own id
        points = itertools.product(*self.grid.values()) if self.grid else [()]
        for point in points:
            for sample in range(self.samples if self.random else 1):
                values: dict[str, Any] = {}
                for axis, value in zip(self.grid, point):
                    values.update(value if "." not in axis else {axis: value})
                values.update({key: draws[key][sample] for key in self.random})
                for estimator in self.estimators or (None,):
                    # each estimator with its own defaults and discretisation (Scenario.for_estimator)
                    try:
                        # [set] and the run's values as overrides of the file: the file's [estimator]
                        # settings are its own method's, the overrides apply to every estimator
                        scenario = load_scenario(self.scenario, [*_overrides(self.fixed), *_overrides(values)],
                                                 estimator=estimator, compared=self.estimators).to_dict()
                    except ValueError as error:
                        shown = ", ".join(f"{k}={_toml_value(v)}" for k, v in values.items())
                        raise StudyError(f"run {len(runs)} ({shown}): {error}") from None
                    name = estimator if estimator is not None else str(scenario["estimator"]["method"])
                    marks = {"design_reference": True} if self.detectability else {}   # another identification
                    identity = _canonical({"scenario": scenario, "estimator": name, **marks})
                    repeat = seen.get(identity, 0)
                    seen[identity] = repeat + 1
                    if repeat:
                        identity = _canonical({"scenario": scenario, "estimator": name, "repeat": repeat, **marks})
                    runs.append(StudyRun(index=len(runs), values=values, estimator=name, method=estimator,
                                         scenario=scenario,
                                         run_id=hashlib.sha256(identity.encode()).hexdigest()[:16]))
        return tuple(runs)


@dataclass(frozen=True)
class StudyProgress:
    """Where a running study stands (given to the ``progress`` callback after every run).

    Attributes
    ----------
    done : int
        Runs finished, including those of earlier invocations.
    total : int
        Runs of the study.
    failed : int
        Finished runs that failed.
    resumed : int
        Runs that were already finished when this invocation started.
    elapsed : float
        Seconds since this invocation started running.
    """

    done: int
    total: int
    failed: int
    resumed: int
    elapsed: float

    @property
    def eta(self) -> float:
        """Estimated seconds to the end (runs left times the mean time per run so far; NaN before one)."""
        ran = self.done - self.resumed
        if ran <= 0:
            return math.nan
        return self.elapsed / ran * (self.total - self.done)


@dataclass(frozen=True)
class StudyReport:
    """What :func:`run_study` did.

    Attributes
    ----------
    folder : Path
        The output folder.
    total : int
        Runs of the study.
    resumed : int
        Runs found finished (skipped, or reused after ``force``).
    ran : int
        Runs executed by this call.
    failed : int
        Runs in the table that failed.
    elapsed : float
        Wall time of this call, s.
    executor : str
        Where the runs were executed.
    complete : bool
        True when every run of the study is in the table.
    first_error : str
        The error of the failed run with the lowest number ("" if none failed).
    counts : RunCounts, optional
        Failed, poor and not-identified runs of the table (:func:`count_runs`).
    """

    folder: Path
    total: int
    resumed: int
    ran: int
    failed: int
    elapsed: float
    executor: str
    complete: bool
    first_error: str = ""
    counts: RunCounts | None = None

    def summary_line(self) -> str:
        """One line for the command line, ending with the failed, poor and not-identified runs."""
        state = "complete" if self.complete else "incomplete"
        now = f"{self.ran} run now on {self.executor}" if self.ran else "nothing left to run"
        counts = self.counts if self.counts is not None else RunCounts(self.total, self.failed, 0, 0, math.nan)
        return (f"study {state}: {self.total} run{'s' if self.total != 1 else ''} ({self.resumed} already done, "
                f"{now}) in {self.elapsed:.1f} s -> {self.folder / RESULTS_FILE}; {counts.line(self.first_error)}")


@dataclass(frozen=True)
class RunCounts:
    """The runs of a results table that need a look.

    Attributes
    ----------
    total : int
        Rows counted.
    failed : int
        Runs with ``status = failed``.
    poor : int
        Successful runs whose worst-wheel error exceeds :data:`POOR_ERROR`.
    not_identified : int
        Successful runs in which bridge mode 1 was not identified (``identified_f1`` empty).
    worst_error : float
        Largest worst-wheel error of a successful run, - (NaN if none).
    """

    total: int
    failed: int
    poor: int
    not_identified: int
    worst_error: float

    def line(self, first_error: str = "") -> str:
        """One phrase: "8 of 16 poor (worst-wheel error above 50 %, up to 579 %), 0 failed, 2 with f1 not identified".

        Parameters
        ----------
        first_error : str
            The error of the first failed run, shown after the failed count.
        """
        poor = f"{self.poor} of {self.total} poor (worst-wheel error above {100 * POOR_ERROR:g} %"
        poor += f", up to {100 * self.worst_error:.3g} %)" if self.poor else ")"
        failed = f"{self.failed} failed" + (f" (first: {first_error})" if self.failed and first_error else "")
        return f"{poor}, {failed}, {self.not_identified} with f1 not identified"


def count_runs(rows) -> RunCounts:
    """Count the failed, poor and not-identified runs of a results table.

    Parameters
    ----------
    rows : iterable of mapping
        Rows of ``results.csv`` (:func:`read_results`, or the raw rows of the table).

    Returns
    -------
    RunCounts
    """
    def number(value) -> float:
        try:
            return float(value)
        except (TypeError, ValueError):
            return math.nan

    rows = list(rows)
    ok = [row for row in rows if row.get("status") == "ok"]
    errors = np.array([number(row.get("rel_rms_error")) for row in ok], dtype=float)
    finite = errors[np.isfinite(errors)]
    # a successful run without an error figure cannot be trusted either: it counts as poor
    poor = int(np.sum(~np.isfinite(errors) | (errors > POOR_ERROR)))
    missing = sum(not np.isfinite(number(row.get("identified_f1"))) for row in ok)
    return RunCounts(total=len(rows), failed=len(rows) - len(ok), poor=poor, not_identified=int(missing),
                     worst_error=float(finite.max()) if finite.size else math.nan)


def estimator_choices() -> tuple[str, ...]:
    """Names accepted by ``estimators``: the registered estimators (:mod:`vbitools.estimation.registry`)."""

    return tuple(estimator_names())


def load_study(path: str | os.PathLike, *, estimators: Sequence[str] | None = None) -> Study:
    """Read and check a study file.

    Parameters
    ----------
    path : str or Path
        The study TOML file (see the module docstring). A relative
        ``scenario`` path is taken relative to the file's folder.
    estimators : sequence of str, optional
        Replace the file's ``estimators`` (the CLI's ``--estimators``).

    Returns
    -------
    Study

    Raises
    ------
    StudyError
        Missing or unreadable file, unknown key, wrong type or value; the
        message names the key.
    """
    file = Path(path)
    if not file.is_file():
        raise StudyError(f"study file {str(file)!r} does not exist")
    raw = file.read_bytes()
    try:
        text = raw.decode("utf-8-sig")  # with or without a byte-order mark, as scenario files
    except UnicodeDecodeError as error:
        raise StudyError(f"study file {str(file)!r} is not UTF-8 text (invalid byte {raw[error.start]:#04x} at "
                         f"offset {error.start}); save it as UTF-8") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise StudyError(f"{file}: invalid TOML: {error}") from None
    for key, value in data.items():
        if key in _TABLES:
            if not isinstance(value, dict):
                raise StudyError(f"[{key}] must be a table")
        elif key not in _TOP_LEVEL:
            known = ", ".join(list(_TOP_LEVEL) + [f"[{t}]" for t in _TABLES])
            raise StudyError(f"unknown key {key!r} in study (known: {known})")
        elif isinstance(value, bool) or not isinstance(value, _TOP_LEVEL[key]):
            raise StudyError(f"{key} must be {_TOP_LEVEL[key].__name__}, got {value!r}")
    if "scenario" not in data:
        raise StudyError(f"{file}: the study names no base scenario (scenario = \"paper-two-axle\" or a path)")

    scenario = data["scenario"]
    if scenario not in BUILTIN_SCENARIOS and not Path(scenario).is_absolute():
        scenario = str(file.parent / scenario)
    random = dict(data.get("random", {}))
    samples = random.pop("samples", 0)
    listed = data.get("estimators", [])
    if estimators is not None:
        listed = list(estimators)
    if not all(isinstance(name, str) for name in listed):
        raise StudyError(f"estimators must be a list of names, got {listed!r}")
    return Study(scenario=scenario, grid=_flatten(data.get("grid", {}), leaf=lambda v: not isinstance(v, dict)),
                 random=_flatten(random, leaf=_is_distribution), samples=samples, seed=data.get("seed", 0),
                 fixed=_flatten(data.get("set", {}), leaf=lambda v: not isinstance(v, dict)),
                 estimators=tuple(listed), name=data.get("name", file.stem),
                 description=data.get("description", ""), source_text=text,
                 detectability=data.get("detectability", {}))


def run_study(study: Study, out: str | os.PathLike, *, workers: int | None = None, scheduler=None,
              executor=None, keep_arrays: bool = False, force: bool = False, retry_failed: bool = False,
              progress: Callable[[StudyProgress], None] | None = None, figure: bool = True) -> StudyReport:
    """Run (or continue) a study; every finished run goes to ``out/results.csv`` at once.

    Parameters
    ----------
    study : Study
        The study (:func:`load_study`).
    out : str or Path
        Output folder (created if missing).
    workers : int, optional
        Local worker processes (default: the CPU count); ignored with
        ``scheduler`` or ``executor``.
    scheduler : str or distributed.Client, optional
        Address of a Dask distributed scheduler (``tcp://HOST:PORT``) to run
        on instead of local processes.
    executor : vbitools.executors.Executor, optional
        Any executor (overrides ``workers`` and ``scheduler``).
    keep_arrays : bool
        Also write each run's arrays (``vbitools estimate`` NPZ) to
        ``out/arrays/run-<run>.npz``.
    force : bool
        Run this study even if ``out`` holds another one: the old files
        move to ``out/previous-<hash>/`` and its unchanged runs are reused.
    retry_failed : bool
        Run the failed runs again (their rows are replaced).
    progress : callable, optional
        Called with a :class:`StudyProgress` after every finished run.
    figure : bool
        Write the summary figure (:data:`SUMMARY_FIGURE`) when runs were added.

    Returns
    -------
    StudyReport

    Raises
    ------
    StudyError
        ``out`` holds another study (without ``force``), is in use by
        another process, or is not a folder.
    vbitools.executors.WorkerLostError
        A local worker process died; the finished runs are saved.
    vbitools.studies.detectability.DetectabilityError
        A complete detectability study whose passes cannot give rates (too
        few healthy passes, no mode found often enough); the runs are saved.
    """

    started = _time.perf_counter()
    folder = Path(out)
    if folder.exists() and not folder.is_dir():
        raise StudyError(f"--out {str(folder)!r} exists and is not a folder")
    runs = study.runs
    n_axles = _axle_count(runs)
    columns = _columns(study.keys, n_axles)
    if executor is None and scheduler is not None:
        executor = DaskExecutor(scheduler)  # connect first: an unreachable scheduler leaves no folder behind
    table = None
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with folder_lock(folder, error=StudyError, what="study"):
            table, finished = _open_table(folder, study, columns, force=force, retry_failed=retry_failed)
            resumed = sum(run.run_id in finished for run in runs)
            failed = sum(row["status"] == "failed" for row in finished.values())
            todo = [run for run in runs if run.run_id not in finished]
            description = "nothing to run"
            if todo:
                if executor is None:
                    executor = ProcessExecutor(workers=workers)
                description = executor.description
                groups = _group_by_scenario(todo)
                tasks = [{"scenario": group[0].scenario, "methods": [run.method for run in group],
                          "scenarios": [run.scenario for run in group],
                          "keep_arrays": keep_arrays, "n_axles": n_axles,
                          "design_reference": bool(study.detectability)} for group in groups]
                run_started = _time.perf_counter()
                for position, results in executor.imap_unordered(_execute_runs, tasks):
                    group = groups[position]
                    if isinstance(results, TaskLost):
                        results = [_failure(results.message)] * len(group)
                    rows = []
                    for run, result in zip(group, results):
                        if result.get("arrays") is not None:
                            (folder / ARRAYS_FOLDER).mkdir(exist_ok=True)
                            save_arrays(folder / ARRAYS_FOLDER / f"run-{run.index:05d}.npz", result["arrays"])
                        rows.append(_result_row(run, result, columns))
                    table.append_many(rows)
                    for row in rows:
                        finished[row["run_id"]] = row
                        failed += row["status"] == "failed"
                    if progress is not None:
                        progress(StudyProgress(done=len(finished), total=len(runs), failed=failed,
                                               resumed=resumed, elapsed=_time.perf_counter() - run_started))
            complete = all(run.run_id in finished for run in runs)
            if complete:  # put the rows in run order (they arrive in completion order)
                order = {run.run_id: run.index for run in runs}
                ordered = sorted(finished.values(), key=lambda row: order[row["run_id"]])
                if [row["run_id"] for row in ordered] != table.order:
                    table.rewrite(ordered)
            table.close()
            if figure and finished and (todo or not (folder / SUMMARY_FIGURE).exists()):
                _write_figure(folder, study.keys)
            if complete and study.detectability:

                write_detectability(folder, study, read_results(folder), figure=figure)
    finally:
        if table is not None:
            table.close()
        if executor is not None:
            executor.close()
    errors = [row["error"] for row in sorted(finished.values(), key=lambda row: int(row["run"]))
              if row["status"] == "failed"]
    return StudyReport(folder=folder, total=len(runs), resumed=resumed, ran=len(todo), failed=failed,
                       elapsed=_time.perf_counter() - started, executor=description, complete=complete,
                       first_error=errors[0] if errors else "", counts=count_runs(finished.values()))


def read_results(folder: str | os.PathLike) -> list[dict]:
    """The rows of a study's ``results.csv``, in run order, with typed values.

    Parameters
    ----------
    folder : str or Path
        A study's output folder (or its ``results.csv``).

    Returns
    -------
    list of dict
        One dict per run: ``run`` int, metrics float (NaN where empty), key
        values as numbers, strings or lists, ``status``/``error`` strings.
    """
    path = Path(folder)
    if path.is_dir():
        path = path / RESULTS_FILE
    if not path.is_file():
        raise StudyError(f"no study results in {str(path.parent)!r} ({RESULTS_FILE} is missing)")
    try:
        with open(path, newline="", encoding="utf-8") as handle:
            reader = csv.DictReader(handle)
            missing = [name for name in ("run", "estimator", "status") if name not in (reader.fieldnames or ())]
            if missing:
                raise StudyError(f"{path} is not a study's results table: column(s) {', '.join(missing)} missing "
                                 f"(header {', '.join(reader.fieldnames or ['(none)'])[:80]})")
            rows = []
            for row in reader:
                if None in row.values() or None in row:  # a row cut short by a kill, or with extra fields
                    continue
                try:
                    rows.append(_typed_row({_current_column(name): text for name, text in row.items()}))
                except ValueError:
                    raise StudyError(f"{path} line {reader.line_num} is damaged (run {row['run']!r} is not a "
                                     f"run number); repair or delete the line") from None
    except (UnicodeDecodeError, csv.Error) as error:
        raise StudyError(f"{path} is damaged and cannot be read as CSV ({_one_line(error)})") from None
    return sorted(rows, key=lambda row: row["run"])


def summarize_study(folder: str | os.PathLike) -> str:
    """A plain-text table: mean, median and 95th percentile of each metric by each varied key.

    A key with at most :data:`SUMMARY_GROUPS` distinct values is grouped by
    value, a numeric key with more (random draws) in :data:`SUMMARY_BINS`
    bins of equal count. Failed runs are counted and left out of the
    statistics; so are empty values (a mode not identified).

    Parameters
    ----------
    folder : str or Path
        A study's output folder.

    Returns
    -------
    str
    """
    folder = Path(folder)
    manifest = _read_manifest(folder)
    rows = read_results(folder)
    keys = list(manifest.get("keys", []))
    if len({row["estimator"] for row in rows}) > 1:
        keys.append("estimator")
    metrics = [_current_column(name) for name in manifest.get("columns", [])
               if name in _METRIC_ORDER or _is_metric(name)]
    ok = [row for row in rows if row["status"] == "ok"]
    lines = [f"study {manifest.get('name', folder.name)}: {len(rows)} of {manifest.get('runs', len(rows))} runs "
             f"({len(ok)} ok, {len(rows) - len(ok)} failed) in {folder}", f"  {count_runs(rows).line()}"]
    header = f"  {'metric':<26} {'n':>5} {'mean':>11} {'median':>11} {'p95':>11}"
    lines += ["", "all runs", header]
    lines += _metric_lines(ok, metrics)
    for key in keys:
        for label, members in _groups(rows, key):
            good = [row for row in members if row["status"] == "ok"]
            lines += ["", f"{key} = {label}  ({len(members)} runs, {len(members) - len(good)} failed)", header]
            lines += _metric_lines(good, metrics)
    return "\n".join(lines)


# --- one run (executed on a worker) ---------------------------------------------------------------
def _execute_runs(task: dict) -> list[dict]:
    """Simulate a scenario once, then estimate and identify with each method; never raises.

    Returns one result per entry of ``task["methods"]``: the runs of a study
    that differ only in the estimator share the simulation, measurements and
    model (their ``run_time`` each include that shared part).
    """

    started, started_cpu = _time.perf_counter(), _time.thread_time()
    problem, shared = _recorded(lambda: prepare_estimation(load_scenario(task["scenario"])))
    prepared, prepared_cpu = _time.perf_counter() - started, _time.thread_time() - started_cpu
    results: dict = {}
    scenarios = task.get("scenarios", [task["scenario"]] * len(task["methods"]))
    keys = [(method, _canonical(scenario)) for method, scenario in zip(task["methods"], scenarios)]
    for key, method, scenario in zip(keys, task["methods"], scenarios):
        if key in results:  # a repeated run: the same inputs give the same result
            continue
        if shared["status"] == "failed":
            results[key] = {**shared, "metrics": {}, "arrays": None, "run_time": prepared,
                            "cpu_time": prepared_cpu}
            continue
        solved, solved_cpu = _time.perf_counter(), _time.thread_time()
        output, own = _recorded(lambda: _solve(problem, method, task, scenario))
        metrics, arrays = output if own["status"] == "ok" else ({}, None)
        messages = [m for m in shared["warnings"].split("; ") + own["warnings"].split("; ") if m]
        results[key] = {"metrics": metrics, "arrays": arrays, "status": own["status"], "error": own["error"],
                        "warnings": "; ".join(dict.fromkeys(messages)),
                        "run_time": prepared + _time.perf_counter() - solved,
                        "cpu_time": prepared_cpu + _time.thread_time() - solved_cpu}
    return [results[key] for key in keys]


def _solve(problem, method, task: dict, scenario: dict | None = None) -> tuple[dict, dict | None]:
    import dataclasses


    if scenario is not None and scenario != task["scenario"]:   # the run's own [estimator] and discretisation
        problem = dataclasses.replace(problem, scenario=load_scenario(scenario))
    outcome = solve_estimation(problem, method)
    return (_run_metrics(outcome, n_axles=task["n_axles"], design_reference=task.get("design_reference", False)),
            outcome.arrays() if task["keep_arrays"] else None)


def _recorded(call: Callable[[], Any]) -> tuple[Any, dict]:
    """``call()`` with its error and warnings caught: ``(value or None, {status, error, warnings})``."""
    value, status, error = None, "ok", ""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            value = call()
        except Exception as exc:  # a failed run is a row of the table, not the end of the study
            status, error = "failed", _one_line(exc)
    messages = []
    for warning in caught:
        if issubclass(warning.category, (UserWarning, RuntimeWarning)):
            text = _one_line(warning.message, with_type=False)
            if text not in messages:
                messages.append(text)
    return value, {"status": status, "error": error, "warnings": "; ".join(messages)}


def _group_by_scenario(runs: Sequence[StudyRun]) -> list[list[StudyRun]]:
    """Runs with the same scenario (they differ in the estimator only), in order of first appearance."""
    groups: dict[str, list[StudyRun]] = {}
    for run in runs:
        # the estimator's settings and discretisation do not change the simulation or the measurements
        shared = {key: value for key, value in run.scenario.items() if key != "estimator"}
        shared["model"] = {key: value for key, value in shared.get("model", {}).items() if key != "discretization"}
        groups.setdefault(_canonical(shared), []).append(run)
    return list(groups.values())


def _identify(outcome, *, design_reference: bool = False) -> tuple[np.ndarray, np.ndarray]:
    r"""Identified frequency of each of the first :data:`IDENTIFIED_MODES` bridge modes and its std, Hz (NaN: none).

    The one place a study identifies frequencies; entry n - 1 is mode n. The
    standard deviation is the fit's (``uncertainty_hz``); peak picking gives
    none (NaN).
    For two or more axles: :func:`vbitools.identification.moving_observer.identify_bridge_frequencies`
    (damped modal responses seen through the mode shapes, fitted to the
    estimated residual; ``docs/analysis.md``). For one axle, which has no
    residual: peak picking (:func:`vbitools.signals.analysis.identify_frequencies`, up to
    twice as many peaks as modes in 1-45 Hz) in the spectrum of the estimated
    residual response (rear minus front wheel, low-passed at 45 Hz) over the
    crossing, as ``vbitools reproduce`` does; for a one-axle vehicle in that
    of the estimated contact-point acceleration. Mode n takes the peak
    nearest to its finite-element frequency :math:`f_n` within
    :math:`(1 \pm` :data:`IDENTIFICATION_BAND` :math:`) f_n`.

    With ``design_reference`` (detectability studies) the fit starts from the
    frequencies of the *design* bridge -- the scenario's bridge without
    ``damage`` and at its reference temperature -- as a monitoring system
    would, not from those of the bridge simulated.
    """
    if np.asarray(outcome.result.input_estimate).shape[1] >= 2:

        reference = None
        if design_reference:

            reference = design_frequencies(outcome.scenario, IDENTIFIED_MODES)
        found = identify_bridge_frequencies(outcome, modes=IDENTIFIED_MODES, reference_frequencies=reference)
        return np.asarray(found.identified_hz, dtype=float), np.asarray(found.uncertainty_hz, dtype=float)
    peaks = _peak_frequencies(outcome)
    return peaks, np.full(peaks.shape, np.nan)


def _peak_frequencies(outcome) -> np.ndarray:
    """Peak picking of the identified frequencies (one-axle vehicles, which have no residual)."""

    simulation = outcome.simulation
    estimate = np.asarray(outcome.result.input_estimate)
    speed = float(simulation.speed)
    if estimate.shape[1] >= 2:
        spacing = float(simulation.axle_offsets[1] - simulation.axle_offsets[0])
        time, signal = residual_response(simulation.time, estimate, speed=speed, axle_spacing=spacing)
        last = 1
    else:
        time, signal, last = simulation.time, estimate[:, 0], 0
    signal = lowpass(time, signal, RESIDUAL_CUTOFF)
    length = float(outcome.scenario["bridge"]["length"])
    # The crossing, front axle entering to the last axle used leaving, 0.25 s either side.
    enter = simulation.time[0] - simulation.axle_position[0, 0] / speed
    leave = simulation.time[0] + (length - simulation.axle_position[0, last]) / speed
    shown = (time >= enter - 0.25) & (time <= leave + 0.25)
    peaks = identify_frequencies(time[shown], signal[shown], count=2 * IDENTIFIED_MODES, fmin=1.0,
                                 fmax=RESIDUAL_CUTOFF)
    identified = np.full(IDENTIFIED_MODES, np.nan)
    for mode, reference in enumerate(np.asarray(simulation.bridge_frequencies, dtype=float)[:IDENTIFIED_MODES]):
        near = peaks[np.abs(peaks - reference) <= IDENTIFICATION_BAND * reference]
        if near.size:
            identified[mode] = near[np.argmin(np.abs(near - reference))]
    return identified


def _run_metrics(outcome, *, n_axles: int, design_reference: bool = False) -> dict:
    metrics = outcome.metrics
    errors = list(metrics["relative_rms_error"])
    correlations = list(metrics["correlation"])
    values: dict[str, float] = {"rel_rms_error": max(errors)}
    for axle in range(n_axles):
        values[f"rel_rms_error_contact{axle}"] = errors[axle] if axle < len(errors) else math.nan
        values[f"correlation_contact{axle}"] = correlations[axle] if axle < len(correlations) else math.nan
    residual = metrics.get("residual")
    values["residual_rel_rms_error"] = residual["relative_rms_error"] if residual else math.nan
    values["residual_correlation"] = residual["correlation"] if residual else math.nan
    identified, spread = np.full(IDENTIFIED_MODES, np.nan), np.full(IDENTIFIED_MODES, np.nan)
    found, std = (np.asarray(value, dtype=float).ravel()[:IDENTIFIED_MODES]
                  for value in _identify(outcome, design_reference=design_reference))
    identified[:found.size] = found
    spread[:std.size] = std
    spread[~np.isfinite(identified)] = np.nan
    bridge = np.full(IDENTIFIED_MODES, np.nan)
    modes = np.asarray(outcome.simulation.bridge_frequencies, dtype=float).ravel()[:IDENTIFIED_MODES]
    bridge[:modes.size] = modes
    for name, column in (("identified_f", identified), ("bridge_f", bridge),
                         ("frequency_error_f", identified / bridge - 1.0), ("identified_std_f", spread)):
        values.update({f"{name}{mode + 1}": column[mode] for mode in range(IDENTIFIED_MODES)})
    return {name: float(value) for name, value in values.items()}


# --- the results table ----------------------------------------------------------------------------
_METRIC_ORDER = ("rel_rms_error", "residual_rel_rms_error", "residual_correlation", "run_time", "cpu_time")
_TEXT_COLUMNS = ("run_id", "estimator", "status", "error", "warnings")


def _columns(keys: Sequence[str], n_axles: int) -> list[str]:
    columns = ["run", "run_id", *keys, "estimator", "rel_rms_error"]
    columns += [f"rel_rms_error_contact{axle}" for axle in range(n_axles)]
    columns += [f"correlation_contact{axle}" for axle in range(n_axles)]
    columns += ["residual_rel_rms_error", "residual_correlation"]
    for prefix in ("identified_f", "bridge_f", "frequency_error_f", "identified_std_f"):
        columns += [f"{prefix}{mode + 1}" for mode in range(IDENTIFIED_MODES)]
    return columns + ["run_time", "cpu_time", "status", "error", "warnings"]


def _is_metric(name: str) -> bool:
    return _current_column(name).startswith(("rel_rms_error_contact", "correlation_contact", "identified_f",
                                             "frequency_error_f", "identified_std_f"))


#: Per-wheel columns of results written by older versions: ``rel_rms_error_axle<i>``, ``correlation_axle<i>``.
_OLD_WHEEL_COLUMN = re.compile(r"(rel_rms_error|correlation)_axle(\d+)")


def _current_column(name: str) -> str:
    """A results column under its current name (``..._axle<i>`` of older versions -> ``..._contact<i>``)."""
    match = _OLD_WHEEL_COLUMN.fullmatch(name)
    return f"{match[1]}_contact{match[2]}" if match else name


class _ResultsTable:
    """``results.csv``: appended one flushed row at a time; a row cut short by a kill is dropped on load."""

    def __init__(self, path: Path, columns: list[str]):
        self.path, self.columns = path, columns
        self.order: list[str] = []
        self._handle = None

    def readable(self) -> bool:
        """True if the file's header is this study's, an older version's of it, or the file is empty."""
        with open(self.path, newline="") as handle:
            header = next(csv.reader(handle), None)
        return header is None or self._older(header) is not None

    def _older(self, header: list[str]) -> list[str] | None:
        """An older version's header under the current names (None: another study's).

        Older versions named the per-wheel columns ``..._axle<i>`` and wrote
        no ``identified_std_f<n>`` columns.
        """
        current = [_current_column(name) for name in header]
        if current == self.columns or current == [name for name in self.columns
                                                  if not name.startswith("identified_std_f")]:
            return current
        return None

    def load(self) -> dict[str, dict]:
        """Rows by run id; repairs a cut-off last line and writes the header of a new file."""
        if not self.path.exists() or self.path.stat().st_size == 0:
            self.rewrite([])
            return {}
        data = self.path.read_bytes()
        if not data.endswith(b"\n"):  # the last row was cut short: run it again
            data = data[: data.rfind(b"\n") + 1]
            with open(self.path, "r+b") as handle:
                handle.truncate(len(data))
        reader = csv.reader(io.StringIO(data.decode()))
        header = next(reader, None)
        current = None if header is None else self._older(header)
        if current is None:
            raise StudyError(f"{self.path} has other columns than this study writes "
                             f"({', '.join(header or [])[:80]}...); use --force to start afresh")
        renamed = header != self.columns   # an older version's names or columns: rewritten under the current ones
        rows: dict[str, dict] = {}
        duplicated = False
        for fields in reader:
            if len(fields) != len(current):
                duplicated = True  # damaged row: drop it (the run is done again)
                continue
            row = {name: "" for name in self.columns}
            row.update(zip(current, fields))
            if row["run_id"] in rows:
                duplicated = True
                continue
            rows[row["run_id"]] = row
        self.order = list(rows)
        if duplicated or renamed:
            self.rewrite(list(rows.values()))
        return rows

    def append(self, row: Mapping[str, Any]) -> None:
        """Append one row and push it to disk before returning."""
        self.append_many([row])

    def append_many(self, rows: Sequence[Mapping[str, Any]]) -> None:
        """Append rows in one write, flushed and synced."""
        if not rows:
            return
        if self._handle is None:
            self._handle = open(self.path, "a", newline="")
        try:
            self._handle.write(self._text(rows))
            self._handle.flush()
            os.fsync(self._handle.fileno())
        except OSError as error:  # disk full: a write names no file
            if error.filename is None:
                error.filename = os.fspath(self.path)
            raise
        self.order += [str(row["run_id"]) for row in rows]

    def rewrite(self, rows: Sequence[Mapping[str, Any]]) -> None:
        """Replace the file by the header and ``rows``, atomically."""

        self.close()
        with atomic_path(self.path) as tmp:
            with open(tmp, "w", newline="") as handle:
                handle.write(self._text(rows, header=True))
                handle.flush()
                os.fsync(handle.fileno())
        self.order = [str(row["run_id"]) for row in rows]

    def close(self) -> None:
        """Close the append handle."""
        if self._handle is not None:
            self._handle.close()
            self._handle = None

    def _text(self, rows, *, header: bool = False) -> str:
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator="\n")
        if header:
            writer.writerow(self.columns)
        for row in rows:
            writer.writerow([_cell(row.get(name, "")) for name in self.columns])
        return buffer.getvalue()


def _result_row(run: StudyRun, result: Mapping[str, Any], columns: Sequence[str]) -> dict:
    row: dict[str, Any] = {"run": run.index, "run_id": run.run_id, "estimator": run.estimator,
                           **run.values, **result["metrics"]}
    row.update({"run_time": result["run_time"], "cpu_time": result["cpu_time"], "status": result["status"],
                "error": result["error"],
                "warnings": result["warnings"]})
    return {name: _cell(row.get(name, "")) for name in columns}


def _reused_row(run: StudyRun, old: Mapping[str, str], columns: Sequence[str]) -> dict:
    row = {name: old.get(name, "") for name in columns}
    row.update({"run": str(run.index), "run_id": run.run_id, "estimator": run.estimator})
    row.update({key: _cell(value) for key, value in run.values.items()})
    return row


def _cell(value) -> str:
    """A CSV field: floats round-trip (repr), NaN and None empty, lists as JSON, text on one line."""
    if value is None:
        return ""
    if isinstance(value, str):
        return value
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return "" if not math.isfinite(float(value)) else repr(float(value))
    return json.dumps(value)


def _typed_row(row: Mapping[str, str]) -> dict:
    typed: dict[str, Any] = {}
    for name, text in row.items():
        if name == "run":
            typed[name] = int(text)
        elif name in _TEXT_COLUMNS:
            typed[name] = text
        elif name in _METRIC_ORDER or _is_metric(name) or name.startswith("bridge_f"):
            typed[name] = float(text) if text else math.nan
        else:
            typed[name] = _parse_value(text)
    return typed


def _parse_value(text: str):
    if text in ("true", "false"):
        return text == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    if text[:1] in "[{":
        try:
            return json.loads(text)
        except ValueError:
            pass
    return text


# --- the output folder ----------------------------------------------------------------------------


def _read_manifest(folder: Path) -> dict:
    path = folder / MANIFEST_FILE
    if not path.is_file():
        raise StudyError(f"{str(folder)!r} is not a study folder ({MANIFEST_FILE} is missing)")
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
    except ValueError as error:  # includes UnicodeDecodeError
        raise StudyError(f"{path}: not a study manifest: {_one_line(error)}") from None
    expected = {"keys": list, "columns": list, "runs": int, "name": str}
    wrong = [] if isinstance(manifest, dict) else ["a JSON object"]
    if not wrong:
        wrong = [f"{name} ({kind.__name__})" for name, kind in expected.items()
                 if name in manifest and not isinstance(manifest[name], kind)]
        if not wrong and not all(isinstance(key, str) for key in manifest.get("keys", [])):
            wrong = ["keys (a list of strings)"]
    if wrong:
        raise StudyError(f"{path}: not a study manifest (expected {', '.join(wrong)}); "
                         f"run the study again with --force to rewrite it")
    return manifest


def _open_table(folder: Path, study: Study, columns: list[str], *, force: bool,
                retry_failed: bool) -> tuple[_ResultsTable, dict[str, dict]]:
    """Check the folder's study, write the manifest and return the table with its finished rows."""

    reused = _check_folder(folder, study, force=force)
    table = _ResultsTable(folder / RESULTS_FILE, columns)
    if (folder / RESULTS_FILE).exists() and (folder / MANIFEST_FILE).exists() and not table.readable():
        if not force:
            raise StudyError(f"{folder / RESULTS_FILE} has other columns than this study writes (an older "
                             f"vbitools?); use --force to move it to {folder}/previous-{study.hash[:12]}/")
        reused = _archive(folder, study.hash)
    save_json(folder / MANIFEST_FILE, {
        "name": study.name, "description": study.description, "study_hash": study.hash,
        "scenario": study.scenario, "keys": list(study.keys), "estimators": list(study.estimators),
        "runs": len(study.runs), "columns": columns, "vbitools_version": _version()})
    if study.source_text:
        with atomic_path(folder / STUDY_COPY) as tmp:
            tmp.write_text(study.source_text)
    finished = table.load()
    if reused:  # rows of unchanged runs from the archived study, under their new run numbers
        wanted = {run.run_id: run for run in study.runs if run.run_id not in finished}
        rows = [_reused_row(wanted[row["run_id"]], row, columns) for row in reused if row["run_id"] in wanted]
        table.append_many(rows)
        finished.update({row["run_id"]: row for row in rows})
    if retry_failed:
        kept = {run_id: row for run_id, row in finished.items() if row["status"] != "failed"}
        if len(kept) != len(finished):
            table.rewrite(list(kept.values()))
            finished = kept
    return table, finished


def _failure(message: str) -> dict:
    """The result of a run that the execution engine lost."""
    return {"metrics": {}, "status": "failed", "error": message, "warnings": "", "run_time": math.nan,
            "cpu_time": math.nan,
            "arrays": None}


def _check_folder(folder: Path, study: Study, *, force: bool) -> list[dict]:
    """Refuse another study's folder, or with ``force`` archive it; return the archived rows to reuse."""
    manifest = folder / MANIFEST_FILE
    if manifest.exists():
        old_hash = str(_read_manifest(folder).get("study_hash", ""))
        if old_hash == study.hash:
            return []
    elif not (folder / RESULTS_FILE).exists():
        return []
    else:
        old_hash = "unknown"
    if not force:
        raise StudyError(f"{folder} holds results of another study (hash {old_hash[:12]}, this one "
                         f"{study.hash[:12]}): the study file, its base scenario or the estimators changed; "
                         f"use --force to move them to {folder}/previous-{old_hash[:12]}/ and run this one")
    return _archive(folder, old_hash)


def _archive(folder: Path, tag: str) -> list[dict]:
    """Move the study files into ``previous-<tag>/``; return its successful rows (for reuse)."""
    archive = folder / f"previous-{tag[:12]}"
    number = 1
    while archive.exists():
        archive, number = folder / f"previous-{tag[:12]}-{number}", number + 1
    archive.mkdir()
    for name in (RESULTS_FILE, MANIFEST_FILE, STUDY_COPY, SUMMARY_FIGURE, ARRAYS_FOLDER):
        if (folder / name).exists():
            shutil.move(str(folder / name), str(archive / name))
    if not (archive / RESULTS_FILE).exists():
        return []
    with open(archive / RESULTS_FILE, newline="") as handle:
        return [{_current_column(name): text for name, text in row.items()} for row in csv.DictReader(handle)
                if None not in row.values() and row.get("status") == "ok" and row.get("run_id")]


def _write_figure(folder: Path, keys: Sequence[str]) -> None:

    rows = read_results(folder)
    plot_study_summary(rows, keys=keys, path=folder / SUMMARY_FIGURE, poor_error=POOR_ERROR)


# --- study definition helpers ---------------------------------------------------------------------
def _check_key(table: str, key: str) -> None:
    if not isinstance(key, str) or key.count(".") != 1 or not all(key.split(".")):
        raise StudyError(f"[{table}] key {key!r} must be SECTION.KEY, e.g. \"run.speed\"")


def _linked_values(axis: str, values: Sequence) -> tuple[dict, ...]:
    """The tables of a linked grid axis (several keys varied together), flattened and checked."""
    if not axis.isidentifier():
        raise StudyError(f"[grid] key {axis!r} must be SECTION.KEY, or a name whose values are tables of "
                         f"SECTION.KEY = value (keys varied together)")
    tables = []
    for value in values:
        if not isinstance(value, Mapping) or not value:
            raise StudyError(f"grid.{axis} varies several keys together: every value must be a table of "
                             f"SECTION.KEY = value, got {value!r}")
        table = _flatten(dict(value), leaf=lambda v: not isinstance(v, dict))
        for key in table:
            _check_key(f"grid.{axis}", key)
        if tables and list(table) != list(tables[0]):
            raise StudyError(f"grid.{axis}: every table must set the same keys ({', '.join(tables[0])}), "
                             f"got {', '.join(table)}")
        tables.append(table)
    return tuple(tables)


def _is_distribution(value) -> bool:
    return isinstance(value, dict) and bool(value) and set(value) <= set(DISTRIBUTIONS)


def _flatten(table: Mapping, *, leaf: Callable[[Any], bool], prefix: str = "") -> dict:
    """``{"run": {"speed": v}}`` (unquoted dotted TOML keys) and ``{"run.speed": v}`` alike -> flat keys."""
    flat: dict[str, Any] = {}
    for key, value in table.items():
        name = f"{prefix}{key}"
        if not leaf(value) and isinstance(value, dict) and not prefix:
            flat.update(_flatten(value, leaf=leaf, prefix=f"{name}."))
        else:
            flat[name] = value
    return flat


def _check_distribution(key: str, spec) -> None:
    if not _is_distribution(spec) or len(spec) != 1:
        raise StudyError(f"random.{key} must be one of {{ {' | '.join(f'{n} = {p}' for n, p in DISTRIBUTIONS.items())} }}"
                         f", got {spec!r}")
    (kind, parameters), = spec.items()
    if not isinstance(parameters, (list, tuple)) or not parameters:
        raise StudyError(f"random.{key}: {kind} needs {DISTRIBUTIONS[kind]}, got {parameters!r}")
    if kind == "choice":
        return
    numbers = all(isinstance(p, (int, float)) and not isinstance(p, bool) and math.isfinite(p) for p in parameters)
    if len(parameters) != 2 or not numbers:
        raise StudyError(f"random.{key}: {kind} needs {DISTRIBUTIONS[kind]} (two finite numbers), got {parameters!r}")
    low, high = parameters
    if kind == "normal" and high < 0:
        raise StudyError(f"random.{key}: normal std must be non-negative, got {high!r}")
    if kind in ("uniform", "integers") and high < low:
        raise StudyError(f"random.{key}: {kind} needs low <= high, got {parameters!r}")
    if kind == "integers" and not all(isinstance(p, int) for p in parameters):
        raise StudyError(f"random.{key}: integers needs two integers, got {parameters!r}")


def _draw(key: str, spec: Mapping[str, Any], *, seed: int, samples: int) -> list:
    (kind, parameters), = spec.items()
    entropy = int.from_bytes(hashlib.sha256(key.encode()).digest()[:8], "little")
    rng = np.random.default_rng(np.random.SeedSequence([seed, entropy]))
    if kind == "uniform":
        return [float(v) for v in rng.uniform(parameters[0], parameters[1], size=samples)]
    if kind == "normal":
        return [float(v) for v in rng.normal(parameters[0], parameters[1], size=samples)]
    if kind == "integers":
        return [int(v) for v in rng.integers(parameters[0], parameters[1], size=samples, endpoint=True)]
    picks = rng.integers(0, len(parameters), size=samples)
    return [parameters[int(i)] for i in picks]


def _overrides(values: Mapping[str, Any]) -> list[str]:
    return [f"{key}={_toml_value(value)}" for key, value in values.items()]


def _toml_value(value) -> str:
    """A TOML literal of a scenario value (number, string, bool, list, table)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return repr(float(value))
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(item) for item in value) + "]"
    if isinstance(value, Mapping):
        return "{" + ", ".join(f"{json.dumps(str(k))} = {_toml_value(v)}" for k, v in value.items()) + "}"
    raise StudyError(f"cannot use {value!r} ({type(value).__name__}) as a scenario value")


def _canonical(document) -> str:

    return json.dumps(json_safe(document), sort_keys=True, separators=(",", ":"))


def _axle_count(runs: Sequence[StudyRun]) -> int:
    """The most axles of any run's vehicle (columns per wheel); a vehicle that does not build counts 1."""

    seen: dict[str, int] = {}
    for run in runs:
        vehicle = run.scenario.get("vehicle", {})
        # The axle count depends on the preset and the lengths of its list parameters only.
        signature = _canonical({k: (len(v) if isinstance(v, list) else None) for k, v in vehicle.items()}
                               | {"model": vehicle.get("model")})
        if signature not in seen:
            try:
                seen[signature] = load_scenario(run.scenario).vehicle_model().n_axles
            except Exception:  # a vehicle that does not build fails in its run, with its error
                seen[signature] = 1
    return max([1, *seen.values()])


def _one_line(error, *, with_type: bool = True) -> str:
    text = " ".join(str(error).split())
    if not with_type:
        return text
    return f"{type(error).__name__}: {text}" if text else type(error).__name__


def _version() -> str:

    return __version__


# --- summary ----------------------------------------------------------------------------------------
def _groups(rows: Sequence[Mapping[str, Any]], key: str) -> list[tuple[str, list]]:
    values = [row.get(key) for row in rows]
    distinct = []
    for value in values:
        if value not in distinct:
            distinct.append(value)
    numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in distinct)
    if len(distinct) <= SUMMARY_GROUPS or not numeric:
        ordered = sorted(distinct) if numeric else distinct
        return [(_toml_value(value) if not isinstance(value, str) else value,
                 [row for row in rows if row.get(key) == value]) for value in ordered]
    edges = np.quantile(np.asarray(values, dtype=float), np.linspace(0.0, 1.0, SUMMARY_BINS + 1))
    groups = []
    for number in range(SUMMARY_BINS):
        low, high = edges[number], edges[number + 1]
        last = number == SUMMARY_BINS - 1
        members = [row for row in rows if low <= row[key] < high or (last and row[key] == high)]
        groups.append((f"[{low:.4g}, {high:.4g}{']' if last else ')'}", members))
    return groups


def _metric_lines(rows: Sequence[Mapping[str, Any]], metrics: Sequence[str]) -> list[str]:
    lines = []
    for name in metrics:
        values = np.asarray([row[name] for row in rows if name in row], dtype=float)
        values = values[np.isfinite(values)]
        if values.size == 0:
            lines.append(f"  {name:<26} {0:>5} {'-':>11} {'-':>11} {'-':>11}")
            continue
        lines.append(f"  {name:<26} {values.size:>5} {np.mean(values):>11.4g} {np.median(values):>11.4g} "
                     f"{np.percentile(values, 95):>11.4g}")
    return lines
