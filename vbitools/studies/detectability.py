r"""Detectability studies: which stiffness loss a control chart detects, from how many passes.

A detectability study is an ordinary study (:mod:`vbitools.studies.study`) with a
``[detectability]`` table. Its runs are single passes: the grid varies the
bridge's condition (``bridge.damage``, the first value healthy), the random
draws vary what changes from pass to pass (``bridge.temperature``, road and
sensor seeds). Each run simulates, estimates and identifies one pass, as any
study run, but starts the identification from the *design* bridge's
frequencies (no damage, reference temperature), as a monitoring system
must.

.. code-block:: toml

    scenario = "paper-two-axle"
    estimators = ["residual"]
    [set]
    "sensors.noise" = 0.01
    [grid]
    "bridge.damage" = [[], [{ position = 15.0, length = 3.0, stiffness_loss = 0.1 }]]
    [random]
    samples = 40
    "bridge.temperature" = { uniform = [10.0, 30.0] }
    "sensors.seed" = { integers = [0, 1000000] }
    "road.seed" = { integers = [0, 1000000] }
    [detectability]
    monitoring_passes = [5, 10, 20, 50]
    false_alarm_rate = 0.01

Per-pass identification costs seconds; a detection rate needs thousands of
monitoring series. The series are therefore drawn from the identified rows
(:func:`detectability`):

1. The healthy passes are split in run order: the first
   ``baseline_fraction`` learn the baseline
   (:func:`vbitools.monitoring.chart.learn_baseline`, with the temperature
   model when the temperature varies); the rest are held out.
2. For each condition (the held-out healthy passes; each damage), ``series``
   monitoring series of ``max(monitoring_passes)`` passes are drawn with
   replacement from that condition's passes (rows and their temperatures)
   and charted (:func:`vbitools.monitoring.chart.control_chart`). The chart
   is causal, so a series detects within ``N`` passes when its first alarm
   is among its first ``N``.
3. The detection rate is the fraction of series that do; on the healthy
   bridge this is the probability of a false alarm within ``N`` passes.
   ``false_alarm_series`` healthy series of ``false_alarm_passes`` passes
   give the per-pass false-alarm rate (fraction of healthy passes above the
   limit).

The rates are conditional on the passes simulated: a pool of P passes
represents the pass-to-pass scatter with P values, and its tails poorly.
The damage is present from the first monitoring pass; the detection delay is
the number of passes to the first alarm.

Outputs of a complete study, in its folder: ``detectability.csv``
(:data:`DETECTABILITY_TABLE`) and ``detectability.png``
(:data:`DETECTABILITY_FIGURE`, detection curves and an example chart).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from vbitools._io import atomic_path
from vbitools.errors import ParameterError, VbitoolsError
from vbitools.monitoring.chart import (
    DEFAULT_CLIP,
    DEFAULT_FALSE_ALARM_RATE,
    DEFAULT_SMOOTHING,
    LIMITS,
    METHODS,
    Baseline,
    control_chart,
    learn_baseline,
)
from vbitools.pipeline.scenario import load_scenario
from vbitools.plotting import _new_figure, save_figure
from vbitools.progress import report

__all__ = [
    "DetectabilitySettings",
    "DetectabilityResult",
    "PassRows",
    "pass_rows",
    "detectability",
    "write_detectability",
    "design_frequencies",
    "format_detectability",
    "plot_detectability",
    "DETECTABILITY_TABLE",
    "DETECTABILITY_FIGURE",
    "DAMAGE_KEY",
    "TEMPERATURE_KEY",
]

#: The detectability table in a study's folder.
DETECTABILITY_TABLE = "detectability.csv"
#: The detectability figure in a study's folder.
DETECTABILITY_FIGURE = "detectability.png"
#: The study key that holds a pass's damage zones.
DAMAGE_KEY = "bridge.damage"
#: The study key that holds a pass's bridge temperature, deg C.
TEMPERATURE_KEY = "bridge.temperature"


class DetectabilityError(VbitoolsError):
    """A ``[detectability]`` table or the rows of a detectability study cannot be used; the message says why."""


@dataclass(frozen=True)
class DetectabilitySettings:
    """The ``[detectability]`` table of a study file.

    Attributes
    ----------
    monitoring_passes : tuple of int
        Horizons N, passes: detection within N passes of the damage.
    false_alarm_rate : float
        Per-pass false-alarm probability the chart's limit is set for, -.
    method : str
        Control chart, ``"ewma"`` or ``"t2"``.
    smoothing : float
        EWMA smoothing constant lambda, -.
    clip : float
        Bound of the EWMA's per-pass input, standard deviations.
    limits : str
        How the EWMA's limit is set: ``"gaussian"`` (closed form) or
        ``"bootstrap"`` (from the baseline's own residuals;
        :func:`vbitools.monitoring.chart.control_chart`).
    series : int
        Resampled monitoring series per condition.
    baseline_fraction : float
        Fraction of the healthy passes (the first, in run order) that learn
        the baseline, -; the rest are held out for the false alarms.
    false_alarm_series : int
        Healthy series drawn for the per-pass false-alarm rate.
    false_alarm_passes : int
        Passes of each of them.
    seed : int
        Seed of the resampling.
    weighted : bool
        Weight the passes by the identification's standard deviation
        (results columns ``identified_std_f<n>``; :func:`vbitools.monitoring.chart.learn_baseline`
        with ``std``) when the results have it; False: the frequencies alone.
    """

    monitoring_passes: tuple[int, ...] = (5, 10, 20, 50)
    false_alarm_rate: float = DEFAULT_FALSE_ALARM_RATE
    method: str = "ewma"
    smoothing: float = DEFAULT_SMOOTHING
    clip: float = DEFAULT_CLIP
    limits: str = "gaussian"
    series: int = 500
    baseline_fraction: float = 0.5
    false_alarm_series: int = 20
    false_alarm_passes: int = 500
    seed: int = 0
    weighted: bool = True

    def __post_init__(self) -> None:
        horizons = self.monitoring_passes
        if isinstance(horizons, (int, np.integer)) and not isinstance(horizons, bool):
            horizons = (horizons,)
        if not isinstance(horizons, (list, tuple)) or not horizons or not all(
                isinstance(n, (int, np.integer)) and not isinstance(n, bool) and n >= 1 for n in horizons):
            raise DetectabilityError(f"detectability.monitoring_passes must be a list of positive pass counts, got "
                                     f"{self.monitoring_passes!r}")
        object.__setattr__(self, "monitoring_passes", tuple(sorted({int(n) for n in horizons})))
        rate = self.false_alarm_rate
        if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not 0 < rate < 0.5:
            raise DetectabilityError(f"detectability.false_alarm_rate must be a probability per pass in (0, 0.5), "
                                     f"got {rate!r}")
        if self.method not in METHODS:
            raise DetectabilityError(f"detectability.method must be one of {', '.join(map(repr, METHODS))}, got "
                                     f"{self.method!r}")
        if isinstance(self.smoothing, bool) or not isinstance(self.smoothing, (int, float)) \
                or not 0 < self.smoothing <= 1:
            raise DetectabilityError(f"detectability.smoothing (EWMA lambda) must be in (0, 1], got "
                                     f"{self.smoothing!r}")
        if isinstance(self.clip, bool) or not isinstance(self.clip, (int, float)) or not 0 < self.clip < math.inf:
            raise DetectabilityError(f"detectability.clip must be a positive number (standard deviations), got "
                                     f"{self.clip!r}")
        if self.limits not in LIMITS:
            raise DetectabilityError(f"detectability.limits must be one of {', '.join(map(repr, LIMITS))}, got "
                                     f"{self.limits!r}")
        if self.limits == "bootstrap" and self.method != "ewma":
            raise DetectabilityError(f"detectability.limits = 'bootstrap' is for method = 'ewma', got "
                                     f"{self.method!r}")
        for name in ("series", "false_alarm_series", "false_alarm_passes"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise DetectabilityError(f"detectability.{name} must be a positive integer, got {value!r}")
        fraction = self.baseline_fraction
        if isinstance(fraction, bool) or not isinstance(fraction, (int, float)) or not 0 < fraction < 1:
            raise DetectabilityError(f"detectability.baseline_fraction must be in (0, 1), got {fraction!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise DetectabilityError(f"detectability.seed must be a non-negative integer, got {self.seed!r}")
        if not isinstance(self.weighted, (bool, np.bool_)):
            raise DetectabilityError(f"detectability.weighted must be true or false, got {self.weighted!r}")

    @classmethod
    def from_table(cls, table: Mapping[str, Any]) -> DetectabilitySettings:
        """Settings from a ``[detectability]`` table; an unknown key is refused, naming the known ones."""
        import dataclasses

        known = [item.name for item in dataclasses.fields(cls)]
        unknown = [key for key in table if key not in known]
        if unknown:
            raise DetectabilityError(f"unknown key(s) {', '.join(map(repr, unknown))} in [detectability] (known: "
                                     f"{', '.join(known)})")
        return cls(**dict(table))


@dataclass(frozen=True)
class PassRows:
    """The identified passes of a detectability study, one row each.

    Attributes
    ----------
    frequencies : ndarray, shape (n, m)
        Identified frequencies, Hz (NaN: not found).
    temperature : ndarray, shape (n,), or None
        Bridge temperature, deg C (None: the study does not vary it).
    condition : tuple of str
        Label of each pass's damage (``"healthy"`` without).
    stiffness_loss : ndarray, shape (n,)
        Largest stiffness loss of the pass's damage zones, fraction of EI.
    damage : tuple
        Each pass's damage zones (list of dicts).
    run : ndarray of int, shape (n,)
        Run numbers.
    std : ndarray, shape (n, m), or None
        Standard deviations of the identified frequencies, Hz (NaN: none;
        None: the results have no ``identified_std_f<n>`` columns).
    """

    frequencies: np.ndarray
    temperature: np.ndarray | None
    condition: tuple
    stiffness_loss: np.ndarray
    damage: tuple = field(repr=False)
    run: np.ndarray = field(repr=False, default_factory=lambda: np.empty(0, dtype=int))
    std: np.ndarray | None = field(repr=False, default=None)

    @property
    def conditions(self) -> list[str]:
        """The conditions in order of first appearance, healthy first."""
        seen = list(dict.fromkeys(self.condition))
        return sorted(seen, key=lambda name: name != "healthy")


def _damage_label(zones) -> str:
    if not zones:
        return "healthy"
    return "; ".join(f"{100 * float(z['stiffness_loss']):g} % over {float(z['length']):g} m at "
                     f"{float(z['position']):g} m" for z in zones)


def pass_rows(rows: Sequence[Mapping[str, Any]], *, modes: int = 3) -> PassRows:
    """The successful runs of a study as :class:`PassRows`.

    Parameters
    ----------
    rows : sequence of dict
        :func:`vbitools.studies.study.read_results` rows.
    modes : int
        Number of identified modes to read (``identified_f1`` ...).

    Returns
    -------
    PassRows
    """
    ok = [row for row in rows if row.get("status") == "ok"]
    if not ok:
        raise DetectabilityError("the study has no successful run to learn from")
    frequencies = np.array([[float(row.get(f"identified_f{j + 1}", math.nan)) for j in range(modes)] for row in ok])
    std = None
    if any(f"identified_std_f{j + 1}" in ok[0] for j in range(modes)):
        std = np.array([[_number(row.get(f"identified_std_f{j + 1}")) for j in range(modes)] for row in ok])
        if not np.any(np.isfinite(std)):
            std = None     # a vehicle whose identification gives none (peak picking)
    temperature = None
    if TEMPERATURE_KEY in ok[0]:
        temperature = np.array([float(row[TEMPERATURE_KEY]) for row in ok])
    damages = []
    for row in ok:
        zones = row.get(DAMAGE_KEY, [])
        if isinstance(zones, str):
            zones = json.loads(zones) if zones else []
        zones = [dict(z) for z in (zones or [])]
        damages.append([z for z in zones if float(z.get("stiffness_loss", 0.0)) > 0])
    loss = np.array([max((float(z["stiffness_loss"]) for z in zones), default=0.0) for zones in damages])
    return PassRows(frequencies=frequencies, temperature=temperature,
                    condition=tuple(_damage_label(zones) for zones in damages), stiffness_loss=loss,
                    damage=tuple(damages), run=np.array([int(row["run"]) for row in ok]), std=std)


def _number(value) -> float:
    if value is None or value == "":
        return math.nan
    return float(value)


@dataclass(frozen=True)
class DetectabilityResult:
    """Detection and false-alarm rates of a detectability study (:func:`detectability`).

    Attributes
    ----------
    table : tuple of dict
        One row per condition and horizon: ``condition``, ``stiffness_loss``
        (-), ``passes`` (N), ``series``, ``detection_rate`` (fraction of
        series with an alarm within N; the false alarms for the healthy
        bridge) with its 95 % Clopper–Pearson interval ``rate_low``,
        ``rate_high``, ``median_delay`` (passes to the first alarm of the
        series that alarmed within N), ``pool`` (passes drawn from),
        ``shift_f<j>`` (mean identified frequency of the condition's passes
        relative to the baseline's prediction, -) and, for the healthy
        condition, ``per_pass_false_alarm_rate`` (-).
    baseline : Baseline
        Learnt from the first healthy passes.
    modes : tuple of int
        Mode numbers charted: those found in at least half of the baseline
        passes, less the rarest while the baseline has too few passes for
        them all.
    per_pass_false_alarm_rate : float
        Fraction of held-out healthy passes above the limit, -.
    settings : DetectabilitySettings
    example : dict
        One healthy and one damaged (the largest loss) series' statistic and
        limit, for the figure.
    """

    table: tuple
    baseline: Baseline
    modes: tuple
    per_pass_false_alarm_rate: float
    settings: DetectabilitySettings
    example: dict = field(repr=False, default_factory=dict)


def _clopper_pearson(successes: int, trials: int) -> tuple[float, float]:
    low = 0.0 if successes == 0 else float(stats.beta.ppf(0.025, successes, trials - successes + 1))
    high = 1.0 if successes == trials else float(stats.beta.ppf(0.975, successes + 1, trials - successes))
    return low, high


def detectability(rows, settings: DetectabilitySettings | Mapping | None = None, *,
                  progress=None) -> DetectabilityResult:
    """Detection and false-alarm rates of a control chart from identified passes, by resampling series.

    Parameters
    ----------
    rows : PassRows or sequence of dict
        The study's passes (:func:`pass_rows` of :func:`vbitools.studies.study.read_results`).
    settings : DetectabilitySettings or mapping, optional
        The ``[detectability]`` settings (default: the defaults).
    progress : callable, optional
        ``progress(fraction)`` after each condition (default: the
        :mod:`vbitools.progress` listener hears ``"detectability"``).

    Returns
    -------
    DetectabilityResult

    Raises
    ------
    DetectabilityError
        No healthy passes, too few to learn a baseline and hold some out,
        or no mode found often enough.
    """

    if settings is None:
        settings = DetectabilitySettings()
    elif not isinstance(settings, DetectabilitySettings):
        settings = DetectabilitySettings.from_table(settings)
    data = rows if isinstance(rows, PassRows) else pass_rows(rows)
    condition = np.array(data.condition, dtype=object)
    healthy = np.flatnonzero(condition == "healthy")
    if healthy.size < 2:
        raise DetectabilityError(f"a detectability study needs healthy passes (the first bridge.damage value "
                                 f"empty) to learn the baseline and to count false alarms; it has {healthy.size}")
    healthy = healthy[np.argsort(data.run[healthy], kind="stable")]
    n_base = int(math.ceil(settings.baseline_fraction * healthy.size))
    n_base = min(n_base, healthy.size - 1)
    base, held_out = healthy[:n_base], healthy[n_base:]
    temperature = data.temperature
    if temperature is not None and np.ptp(temperature[base]) == 0:
        temperature = None   # one temperature: no temperature model
    std = data.std if settings.weighted else None
    usable = np.isfinite(data.frequencies)
    if std is not None:
        usable &= np.isfinite(std) & (std > 0)
    found = np.count_nonzero(usable[base], axis=0)
    modes = [j for j in range(found.size) if found[j] >= 0.5 * base.size]
    terms = 1 if temperature is None else 2
    while modes and min(found[modes]) < len(modes) + terms + 1:   # what learn_baseline needs per mode
        modes.remove(min(modes, key=lambda j: found[j]))
    if not modes:
        raise DetectabilityError(f"no mode was identified in at least half of the {base.size} baseline passes; "
                                 f"nothing to monitor")
    frequencies = data.frequencies[:, modes]
    spread = None if std is None else std[:, modes]
    t_all = temperature
    try:
        baseline = learn_baseline(frequencies[base], None if spread is None else spread[base],
                                  None if t_all is None else t_all[base])
    except ParameterError as error:
        raise DetectabilityError(f"the {base.size} baseline passes (baseline_fraction "
                                 f"{settings.baseline_fraction:g} of {healthy.size} healthy): {error}") from None
    rng = np.random.default_rng(settings.seed)
    longest = max(settings.monitoring_passes)

    def chart(indices: np.ndarray):
        extra = {"limits": settings.limits} if settings.limits != "gaussian" else {}
        return control_chart(baseline, frequencies[indices], None if spread is None else spread[indices],
                             None if t_all is None else t_all[indices],
                             false_alarm_rate=settings.false_alarm_rate, method=settings.method,
                             smoothing=settings.smoothing, clip=settings.clip, **extra)

    labels = data.conditions
    pools = {"healthy": held_out}
    for label in labels:
        if label != "healthy":
            pools[label] = np.flatnonzero(condition == label)
    predicted = baseline.predicted_hz(None if t_all is None else t_all)
    predicted = np.broadcast_to(predicted, frequencies.shape)
    table = []
    example: dict = {}
    for position, label in enumerate(labels):
        pool = pools[label]
        first = np.full(settings.series, np.iinfo(np.int64).max)
        for k in range(settings.series):
            result = chart(rng.choice(pool, size=longest, replace=True))
            if result.first_detection is not None:
                first[k] = result.first_detection
            if k == 0:
                example[label] = (result.statistic, result.limit)
        with np.errstate(invalid="ignore"):
            shift = np.nanmean(frequencies[pool] / predicted[pool] - 1.0, axis=0)
        loss = float(data.stiffness_loss[pool].max()) if pool.size else 0.0
        for horizon in settings.monitoring_passes:
            hits = first < horizon
            count = int(np.count_nonzero(hits))
            low, high = _clopper_pearson(count, settings.series)
            entry = {"condition": label, "stiffness_loss": loss, "passes": horizon, "series": settings.series,
                     "detection_rate": count / settings.series, "rate_low": low, "rate_high": high,
                     "median_delay": float(np.median(first[hits] + 1)) if count else math.nan,
                     "pool": int(pool.size)}
            entry.update({f"shift_f{modes[j] + 1}": float(shift[j]) for j in range(len(modes))})
            entry["per_pass_false_alarm_rate"] = math.nan
            table.append(entry)
        if progress is not None:
            progress((position + 1) / len(labels))
        else:
            report("detectability", (position + 1) / len(labels))
    alarms = 0
    for _ in range(settings.false_alarm_series):
        result = chart(rng.choice(held_out, size=settings.false_alarm_passes, replace=True))
        alarms += int(np.count_nonzero(result.alarm))
    per_pass = alarms / (settings.false_alarm_series * settings.false_alarm_passes)
    for entry in table:
        if entry["condition"] == "healthy":
            entry["per_pass_false_alarm_rate"] = per_pass
    return DetectabilityResult(table=tuple(table), baseline=baseline, modes=tuple(j + 1 for j in modes),
                               per_pass_false_alarm_rate=per_pass, settings=settings, example=example)


def design_frequencies(scenario, modes: int, *, damage=None) -> np.ndarray:
    """Natural frequencies of a scenario's design bridge, Hz: no damage, at the reference temperature.

    Parameters
    ----------
    scenario : vbitools.pipeline.scenario.Scenario or mapping
        The scenario (its ``[bridge]`` section is used).
    modes : int
        Number of frequencies.
    damage : sequence of mapping, optional
        Damage zones to put back (``position``, ``length`` m,
        ``stiffness_loss`` fraction), for the frequency shift of a damage.

    Returns
    -------
    ndarray, shape (modes,)
    """

    document = scenario.to_dict() if hasattr(scenario, "to_dict") else dict(scenario)
    bridge = dict(document["bridge"])
    bridge.pop("temperature", None)
    bridge.pop("damage", None)
    if damage:
        bridge["damage"] = [dict(zone) for zone in damage]
    document = {**document, "bridge": bridge}
    return np.asarray(load_scenario(document).bridge_model().natural_frequencies(int(modes)), dtype=float)


_COLUMNS = ("condition", "stiffness_loss", "passes", "series", "detection_rate", "rate_low", "rate_high",
            "median_delay", "pool")


def _table_columns(result: DetectabilityResult) -> list[str]:
    extra = [name for name in result.table[0] if name not in _COLUMNS] if result.table else []
    return [*_COLUMNS, *extra]


def format_detectability(result: DetectabilityResult) -> str:
    """The detectability table as aligned plain text.

    Parameters
    ----------
    result : DetectabilityResult
        From :func:`detectability`.

    Returns
    -------
    str
    """
    weighting = "weighted by the passes' std" if result.baseline.weighted else "unweighted"
    clip = f", clip {result.settings.clip:g}" if result.settings.method == "ewma" else ""
    lines = [f"{result.settings.method} chart ({result.settings.limits} limit, {weighting}{clip}), per-pass "
             f"false-alarm probability "
             f"{result.settings.false_alarm_rate:g}; baseline of {result.baseline.n_passes} healthy passes, modes "
             f"{', '.join(map(str, result.modes))}; measured per-pass false-alarm rate "
             f"{result.per_pass_false_alarm_rate:.4f}",
             f"{'condition':<32} {'N':>4} {'rate':>6} {'95 % interval':>15} {'median delay':>12}"]
    for entry in result.table:
        delay = "-" if not math.isfinite(entry["median_delay"]) else f"{entry['median_delay']:g}"
        lines.append(f"{entry['condition']:<32} {entry['passes']:>4} {entry['detection_rate']:>6.3f} "
                     f"{entry['rate_low']:>7.3f}-{entry['rate_high']:<7.3f} {delay:>12}")
    return "\n".join(lines)


def write_detectability(folder: str | os.PathLike, study, rows, *, figure: bool = True) -> DetectabilityResult:
    """Write ``detectability.csv`` (and ``detectability.png``) of a complete detectability study.

    Parameters
    ----------
    folder : str or Path
        The study's output folder.
    study : vbitools.studies.study.Study
        The study (its ``detectability`` table and base scenario).
    rows : list of dict
        Its ``results.csv`` rows (:func:`vbitools.studies.study.read_results`).
    figure : bool
        Also write the figure.

    Returns
    -------
    DetectabilityResult
    """

    folder = Path(folder)
    settings = DetectabilitySettings.from_table(study.detectability)
    data = pass_rows(rows)
    result = detectability(data, settings)
    healthy_fe = design_frequencies(study.base, max(result.modes))
    shifts = {}
    for label, zones in zip(data.condition, data.damage):
        if label not in shifts:
            shifts[label] = design_frequencies(study.base, max(result.modes), damage=zones) / healthy_fe - 1.0
    for entry in result.table:
        entry.update({f"fe_shift_f{mode}": float(shifts[entry["condition"]][mode - 1]) for mode in result.modes})
    columns = _table_columns(result)
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(columns)
    for entry in result.table:
        writer.writerow([_cell(entry.get(name)) for name in columns])
    with atomic_path(folder / DETECTABILITY_TABLE, name="detectability table") as temporary:
        Path(temporary).write_text(text.getvalue(), encoding="utf-8")
    if figure:
        plot_detectability(result, path=folder / DETECTABILITY_FIGURE)
    return result


def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return "" if not math.isfinite(value) else repr(value)
    return str(value)


def plot_detectability(result: DetectabilityResult, *, path: str | os.PathLike | None = None, dpi: int = 150):
    """Detection curves (rate against passes, one line per condition) and an example chart of each condition.

    Parameters
    ----------
    result : DetectabilityResult
        From :func:`detectability`.
    path : str or Path, optional
        Where to save the figure (atomic write); not saved if None.
    dpi : int
        Resolution of the saved image, dots per inch.

    Returns
    -------
    matplotlib.figure.Figure
    """

    figure = _new_figure((10.0, 4.0))
    left, right = figure.subplots(1, 2)
    labels = list(dict.fromkeys(entry["condition"] for entry in result.table))
    for index, label in enumerate(labels):
        entries = [entry for entry in result.table if entry["condition"] == label]
        n = [entry["passes"] for entry in entries]
        rate = np.array([entry["detection_rate"] for entry in entries])
        low = np.array([entry["rate_low"] for entry in entries])
        high = np.array([entry["rate_high"] for entry in entries])
        style = "--" if label == "healthy" else "-"
        shown = "healthy (false alarm within N)" if label == "healthy" else label
        left.errorbar(n, rate, yerr=[rate - low, high - rate], fmt=style + "o", color=f"C{index}",
                      markersize=4, capsize=3, label=shown)
        if label in result.example:
            statistic, limit = result.example[label]
            passes = np.arange(1, statistic.size + 1)
            right.plot(passes, statistic, "-", color=f"C{index}", linewidth=1.0, label=shown)
            right.plot(passes, limit, ":", color=f"C{index}", linewidth=1.0)
    left.set_xlabel("monitoring passes N")
    left.set_ylabel("fraction of series with an alarm within N")
    left.set_ylim(-0.03, 1.03)
    left.set_xscale("log")
    left.grid(True, alpha=0.3)
    left.legend(fontsize="x-small")
    left.set_title(f"{result.settings.method} chart, per-pass false-alarm probability "
                   f"{result.settings.false_alarm_rate:g}", fontsize="small")
    right.set_xlabel("pass")
    right.set_ylabel("statistic (solid) and limit (dotted)")
    right.grid(True, alpha=0.3)
    right.set_title("one resampled series per condition", fontsize="small")
    if path is not None:
        save_figure(figure, path, dpi=dpi)
    return figure
