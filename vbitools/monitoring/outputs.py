"""The outputs of a monitoring run: per-pass table, per-bridge state, alarms and one figure per bridge.

Every file is written atomically (a temporary file renamed into place), so a
reader never sees half a table, and a run that is killed leaves the previous
outputs as they were.

``passes.csv``
    one row per manifest row, in manifest order: ``file``, ``bridge``,
    ``time`` (as in the manifest), ``temperature_c``, ``speed_m_s``, then for
    each mode n ``fn_hz`` and ``fn_std_hz`` (identified frequency and its
    standard deviation, Hz; empty where the mode was not found), ``baseline``
    (``true`` for the passes the baseline was learnt from), ``statistic`` and
    ``limit`` (the control chart's, empty for baseline passes), ``alarm``
    (``true`` where the statistic is above the limit), ``status`` and
    ``error`` of the identification.
``bridges.csv``
    one row per bridge: ``bridge``, ``state`` (``healthy``, ``alarm`` or
    ``insufficient baseline``), ``passes``, ``baseline_passes``,
    ``baseline_start``, ``baseline_end``, ``modes`` (the modes charted, e.g.
    ``1 2``), ``reference_temperature_c``, per mode ``fn_baseline_hz``
    (frequency at the reference temperature), ``fn_baseline_std_hz`` (the
    pass-to-pass scatter the baseline saw), ``fn_slope_hz_per_degc``,
    ``fn_current_hz`` and ``fn_current_std_hz`` (mean and its standard error
    of the last :data:`CURRENT_PASSES` passes after the baseline, their
    frequencies brought to the reference temperature with the baseline's
    slope; empty before any such pass), ``statistic``,
    ``limit`` (of the last pass), ``first_alarm`` (time), ``note``.
``alarms.csv``
    one row per alarm, an alarm being a run of consecutive passes above the
    limit: ``bridge``, ``time`` (ISO 8601) of the first pass of the run,
    ``mode`` (the mode contributing most to that pass's statistic),
    ``statistic``, ``limit``, ``method``, ``passes`` (length of the run).
``figures/BRIDGE.png``
    the frequency history of each mode with its ±2 standard deviation band,
    the baseline's prediction with its ±3 scatter band, and below the chart's
    statistic with its control limit; alarms are red markers.
"""

from __future__ import annotations

import csv
import io
import math
import re
from collections.abc import Sequence
from datetime import datetime
from pathlib import Path

import numpy as np

from vbitools._io import atomic_paths
from vbitools.errors import VbitoolsError
from vbitools.monitoring.chart import control_chart, learn_baseline
from vbitools.monitoring.manifest import MODES, Manifest
from vbitools.plotting import _new_figure, save_figure

__all__ = [
    "write_outputs",
    "bridge_chart",
    "plot_bridge",
    "figure_name",
    "BridgeChart",
    "PASSES_FILE",
    "BRIDGES_FILE",
    "ALARMS_FILE",
    "FIGURES_FOLDER",
    "CURRENT_PASSES",
    "STATES",
]

PASSES_FILE = "passes.csv"
BRIDGES_FILE = "bridges.csv"
ALARMS_FILE = "alarms.csv"
FIGURES_FOLDER = "figures"
#: Number of latest passes (after the baseline) whose temperature-corrected mean is a bridge's current estimate.
CURRENT_PASSES = 10
#: States of a bridge in ``bridges.csv``.
STATES = ("healthy", "alarm", "insufficient baseline")


class BridgeChart:
    """One bridge's baseline and chart (:func:`bridge_chart`).

    Attributes
    ----------
    bridge : str
        The bridge's name.
    times : list of datetime
        The passes' times, increasing.
    frequencies, std : ndarray, shape (n, MODES)
        Identified frequencies and standard deviations, Hz (NaN: not found).
    temperature : ndarray, shape (n,)
        °C (NaN: unknown).
    in_baseline : ndarray of bool, shape (n,)
        The passes the baseline is learnt from.
    modes : list of int
        Indices (0-based) of the modes charted.
    baseline : vbitools.monitoring.chart.Baseline or None
        None when the baseline is insufficient.
    chart : vbitools.monitoring.chart.Chart or None
        Over the passes not in the baseline.
    statistic, limit : ndarray, shape (n,)
        The chart's, -; NaN for baseline passes.
    alarm : ndarray of bool, shape (n,)
        Passes above the limit.
    state : str
        One of :data:`STATES`.
    note : str
        Why the baseline is insufficient, or which modes were left out.
    """

    def __init__(self, bridge, times, frequencies, std, temperature, in_baseline):
        self.bridge, self.times = bridge, list(times)
        self.frequencies, self.std = frequencies, std
        self.temperature, self.in_baseline = temperature, in_baseline
        self.modes: list[int] = []
        self.baseline = None
        self.chart = None
        n = len(self.times)
        self.statistic, self.limit = np.full(n, np.nan), np.full(n, np.nan)
        self.alarm = np.zeros(n, dtype=bool)
        self.state, self.note = "insufficient baseline", ""

    @property
    def uses_temperature(self) -> bool:
        """Whether the baseline has a temperature model."""
        return self.baseline is not None and self.baseline.with_temperature

    def alarms(self) -> list[dict]:
        """The runs of consecutive passes above the limit: first pass index, mode, statistic, limit, length."""
        found, index = [], 0
        charted = np.flatnonzero(~self.in_baseline)
        n = len(charted)
        while index < n:
            if not self.alarm[charted[index]]:
                index += 1
                continue
            start = index
            while index < n and self.alarm[charted[index]]:
                index += 1
            p = int(charted[start])
            contributions = self.chart.contributions[start]
            mode = self.modes[int(np.argmax(np.abs(contributions)))] + 1
            found.append({"index": p, "mode": mode, "statistic": float(self.statistic[p]),
                          "limit": float(self.limit[p]), "passes": index - start})
        return found


def bridge_chart(bridge: str, times: Sequence[datetime], frequencies, std, temperature, *,
                 period=None, baseline_passes: int = 20, method: str = "ewma") -> BridgeChart:
    """Learn a bridge's baseline and chart its other passes.

    The baseline is the passes inside ``period`` (``(start, end)``, both
    included, either None for open) or else the first ``baseline_passes``.
    A mode is charted when the baseline found it in enough passes
    (:func:`vbitools.monitoring.chart.learn_baseline`'s minimum); the
    temperature model is used when every pass of the bridge has a
    temperature. A pass whose identification failed counts as no mode found.

    Parameters
    ----------
    bridge : str
        The bridge's name.
    times : sequence of datetime
        The passes' times, in increasing order.
    frequencies, std : array_like, shape (n, m)
        Hz; NaN where not found.
    temperature : array_like, shape (n,)
        °C; NaN where unknown.
    period : tuple, optional
        ``(start, end)`` datetimes of the baseline, both included (None: open end).
    baseline_passes : int
        Baseline passes without a ``period``.
    method : str
        Chart method (:data:`vbitools.monitoring.chart.METHODS`).

    Returns
    -------
    BridgeChart
    """

    f = np.asarray(frequencies, dtype=float).reshape(len(times), -1)
    s = np.asarray(std, dtype=float).reshape(f.shape)
    t = np.asarray(temperature, dtype=float).reshape(-1)
    if period is not None:
        start, end = period
        inside = np.array([(start is None or time >= _aligned(start, time))
                           and (end is None or time <= _aligned(end, time)) for time in times], dtype=bool)
    else:
        inside = np.arange(len(times)) < baseline_passes
    result = BridgeChart(bridge, times, f, s, t, inside)
    if not inside.any():
        result.note = "no pass in the baseline period"
        return result
    with_temperature = bool(np.all(np.isfinite(t)))
    found = np.isfinite(f[inside]) & np.isfinite(s[inside]) & (s[inside] > 0)
    counts = found.sum(axis=0)
    modes = [j for j in range(f.shape[1]) if counts[j] > 0]
    # Fewest passes per mode: more than modes plus fitted terms (the covariance's degrees of freedom).
    while modes:
        minimum = len(modes) + (2 if with_temperature else 1) + 1
        weak = [j for j in modes if counts[j] < minimum]
        if not weak:
            break
        modes.remove(min(weak, key=lambda j: counts[j]))
    if not modes:
        result.note = (f"{int(inside.sum())} baseline pass(es); no mode was found in enough of them "
                       f"(at least {(2 if with_temperature else 1) + 2} for one mode)")
        return result
    temperature_in = t if with_temperature else None
    try:
        baseline = learn_baseline(f[np.ix_(inside, modes)], s[np.ix_(inside, modes)],
                                  None if temperature_in is None else temperature_in[inside])
    except VbitoolsError as error:
        result.note = " ".join(str(error).split())
        return result
    result.modes, result.baseline = modes, baseline
    left_out = [j + 1 for j in range(f.shape[1]) if j not in modes]
    if left_out:
        result.note = f"mode(s) {' '.join(map(str, left_out))} not charted (found in too few baseline passes)"
    rest = ~inside
    result.state = "healthy"
    if rest.any():
        chart = control_chart(baseline, f[np.ix_(rest, modes)], s[np.ix_(rest, modes)],
                              None if temperature_in is None else temperature_in[rest], method=method)
        result.chart = chart
        result.statistic[rest] = chart.statistic
        result.limit[rest] = chart.limit
        result.alarm[rest] = chart.alarm
        if chart.detected:
            result.state = "alarm"
    return result


def write_outputs(folder: Path, manifest: Manifest, rows: Sequence[dict], *, period=None,
                  baseline_passes: int = 20, figures: bool = True) -> tuple[dict, int]:
    """Chart every bridge and write ``passes.csv``, ``bridges.csv``, ``alarms.csv`` and the figures.

    Parameters
    ----------
    folder : Path
        The output folder.
    manifest : Manifest
        The manifest.
    rows : sequence of dict
        The identification of each manifest row (the cache's typed rows), in manifest order.
    period : tuple, optional
        The baseline period ``(start, end)``.
    baseline_passes : int
        Baseline passes without a period.
    figures : bool
        Write the figures.

    Returns
    -------
    tuple
        ``({bridge: state}, number of alarms)``.
    """

    charts: dict[str, BridgeChart] = {}
    position: dict[int, tuple[str, int]] = {}
    for bridge in manifest.bridges:
        members = [k for k, row in enumerate(manifest.rows) if row.bridge == bridge]
        for order, k in enumerate(members):
            position[k] = (bridge, order)
        f = np.array([[_frequency(rows[k], j, "hz") for j in range(MODES)] for k in members])
        s = np.array([[_frequency(rows[k], j, "std_hz") for j in range(MODES)] for k in members])
        t = np.array([manifest.rows[k].temperature for k in members])
        charts[bridge] = bridge_chart(bridge, [manifest.rows[k].timestamp for k in members], f, s, t,
                                      period=period, baseline_passes=baseline_passes)

    passes = []
    for k, (row, found) in enumerate(zip(manifest.rows, rows)):
        bridge, order = position[k]
        chart = charts[bridge]
        record = {"file": row.file, "bridge": row.bridge, "time": row.time, "temperature_c": row.temperature,
                  "speed_m_s": row.speed}
        for j in range(MODES):
            record[f"f{j + 1}_hz"] = found[f"f{j + 1}_hz"]
            record[f"f{j + 1}_std_hz"] = found[f"f{j + 1}_std_hz"]
        record.update({"baseline": bool(chart.in_baseline[order]), "statistic": chart.statistic[order],
                       "limit": chart.limit[order], "alarm": bool(chart.alarm[order]), "status": found["status"],
                       "error": found["error"]})
        passes.append(record)

    bridges, alarms = [], []
    for bridge, chart in charts.items():
        times = chart.times
        base = np.flatnonzero(chart.in_baseline)
        record = {"bridge": bridge, "state": chart.state, "passes": len(times), "baseline_passes": int(base.size),
                  "baseline_start": _iso(times[base[0]]) if base.size else "",
                  "baseline_end": _iso(times[base[-1]]) if base.size else "",
                  "modes": " ".join(str(j + 1) for j in chart.modes),
                  "reference_temperature_c": chart.baseline.reference_temperature if chart.uses_temperature else ""}
        current = _current(chart)
        for j in range(MODES):
            n = f"f{j + 1}"
            if chart.baseline is not None and j in chart.modes:
                column = chart.modes.index(j)
                record[f"{n}_baseline_hz"] = chart.baseline.mean_hz[column]
                record[f"{n}_baseline_std_hz"] = chart.baseline.std_hz[column]
                record[f"{n}_slope_hz_per_degc"] = chart.baseline.slope_hz_per_degc[column]
            record[f"{n}_current_hz"], record[f"{n}_current_std_hz"] = current[j]
        last = np.flatnonzero(np.isfinite(chart.statistic))
        record["statistic"] = chart.statistic[last[-1]] if last.size else ""
        record["limit"] = chart.limit[last[-1]] if last.size else ""
        found = chart.alarms() if chart.chart is not None else []
        record["first_alarm"] = _iso(times[found[0]["index"]]) if found else ""
        record["note"] = chart.note
        bridges.append(record)
        for alarm in found:
            alarms.append({"bridge": bridge, "time": _iso(times[alarm["index"]]), "mode": alarm["mode"],
                           "statistic": alarm["statistic"], "limit": alarm["limit"], "method": chart.chart.method,
                           "passes": alarm["passes"]})

    mode_columns = [f"f{j + 1}_{what}" for j in range(MODES) for what in ("hz", "std_hz")]
    tables = {
        PASSES_FILE: (["file", "bridge", "time", "temperature_c", "speed_m_s", *mode_columns, "baseline",
                       "statistic", "limit", "alarm", "status", "error"], passes),
        BRIDGES_FILE: (["bridge", "state", "passes", "baseline_passes", "baseline_start", "baseline_end", "modes",
                        "reference_temperature_c",
                        *[f"f{j + 1}_{what}" for j in range(MODES)
                          for what in ("baseline_hz", "baseline_std_hz", "slope_hz_per_degc", "current_hz",
                                       "current_std_hz")],
                        "statistic", "limit", "first_alarm", "note"], bridges),
        ALARMS_FILE: (["bridge", "time", "mode", "statistic", "limit", "method", "passes"], alarms),
    }
    paths = [folder / name for name in tables]
    with atomic_paths(paths, names=list(tables)) as temporaries:
        for temporary, (columns, records) in zip(temporaries, tables.values()):
            temporary.write_text(_table(columns, records), encoding="utf-8")
    if figures:

        (folder / FIGURES_FOLDER).mkdir(exist_ok=True)
        for bridge, chart in charts.items():
            save_figure(plot_bridge(chart), folder / FIGURES_FOLDER / f"{figure_name(bridge)}.png")
    return {bridge: chart.state for bridge, chart in charts.items()}, len(alarms)


def figure_name(bridge: str) -> str:
    """A file name for a bridge's figure (characters other than letters, digits, ``.-_`` become ``_``)."""
    name = re.sub(r"[^A-Za-z0-9._-]", "_", bridge).strip(".") or "bridge"
    return name


def plot_bridge(chart: BridgeChart):
    """The figure of one bridge: each mode's frequency history, baseline and the control chart.

    Parameters
    ----------
    chart : BridgeChart
        The bridge's baseline and chart.

    Returns
    -------
    matplotlib.figure.Figure
    """

    from datetime import timezone

    times = np.array([time if time.tzinfo is None else time.astimezone(timezone.utc).replace(tzinfo=None)
                      for time in chart.times], dtype="datetime64[us]")
    modes = [j for j in range(chart.frequencies.shape[1]) if np.isfinite(chart.frequencies[:, j]).any()] or [0]
    figure = _new_figure(figsize=(9.0, 2.2 * (len(modes) + 1)))
    axes = figure.subplots(len(modes) + 1, 1, sharex=True, squeeze=False)[:, 0]
    alarm = chart.alarm
    predicted = None
    if chart.baseline is not None:
        predicted = chart.baseline.predicted_hz(chart.temperature if chart.uses_temperature else None)
        predicted = np.broadcast_to(predicted, (len(times), len(chart.modes)))
    for axis, j in zip(axes, modes):
        f, s = chart.frequencies[:, j], chart.std[:, j]
        axis.errorbar(times, f, yerr=2 * s, fmt=".", color="C0", markersize=4, elinewidth=0.8, capsize=0,
                      label="identified ± 2 std")
        if predicted is not None and j in chart.modes:
            column = chart.modes.index(j)
            band = 3.0 * chart.baseline.std_hz[column]
            axis.plot(times, predicted[:, column], "-", color="k", linewidth=1.0, label="baseline")
            axis.fill_between(times, predicted[:, column] - band, predicted[:, column] + band, color="k",
                              alpha=0.08, linewidth=0, label="baseline ± 3 scatter")
        if alarm.any():
            axis.plot(times[alarm], f[alarm], "o", color="red", markersize=5, markerfacecolor="none",
                      label="alarm")
        axis.set_ylabel(f"f{j + 1} (Hz)")
        if chart.in_baseline.any():
            axis.axvspan(times[chart.in_baseline][0], times[chart.in_baseline][-1], color="C2", alpha=0.08)
    axes[0].legend(loc="best", fontsize=7, ncol=3)
    bottom = axes[-1]
    if chart.chart is not None:
        shown = np.isfinite(chart.statistic)
        bottom.plot(times[shown], chart.statistic[shown], "-", color="C0", linewidth=1.0,
                    label=f"{chart.chart.method} statistic")
        bottom.plot(times[shown], chart.limit[shown], "--", color="C3", linewidth=1.0, label="control limit")
        if alarm.any():
            bottom.plot(times[alarm], chart.statistic[alarm], "o", color="red", markersize=5, label="alarm")
        bottom.legend(loc="best", fontsize=7)
    else:
        bottom.text(0.5, 0.5, chart.note or chart.state, ha="center", va="center", transform=bottom.transAxes,
                    fontsize=8)
    bottom.set_ylabel("statistic (-)")
    bottom.set_xlabel("time")
    figure.suptitle(f"bridge {chart.bridge}: {chart.state}")
    figure.autofmt_xdate()
    return figure


# --- helpers ----------------------------------------------------------------------------------------
def _frequency(row: dict, j: int, what: str) -> float:
    value = row.get(f"f{j + 1}_{what}", math.nan)
    return float(value) if value not in ("", None) else math.nan


def _current(chart: BridgeChart) -> list[tuple[float, float]]:
    """Mean and standard error of the last charted passes' frequencies, at the reference temperature, per mode."""
    out = []
    last = np.flatnonzero(~chart.in_baseline)[-CURRENT_PASSES:]
    for j in range(chart.frequencies.shape[1]):
        f = chart.frequencies[last, j].copy()
        if chart.uses_temperature and j in chart.modes:
            column = chart.modes.index(j)
            f -= chart.baseline.slope_hz_per_degc[column] * (chart.temperature[last]
                                                            - chart.baseline.reference_temperature)
        f = f[np.isfinite(f)]
        if f.size == 0:
            out.append((math.nan, math.nan))
        else:
            out.append((float(np.mean(f)), float(np.std(f, ddof=1) / math.sqrt(f.size)) if f.size > 1 else math.nan))
    return out


def _aligned(bound: datetime, time: datetime) -> datetime:
    """``bound`` comparable with ``time``: a naive bound is read in the time's zone, a zoned one against a
    naive time by its wall clock."""
    if (bound.tzinfo is None) == (time.tzinfo is None):
        return bound
    return bound.replace(tzinfo=time.tzinfo)


def _iso(time: datetime) -> str:
    return time.isoformat()


def _table(columns: Sequence[str], records: Sequence[dict]) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(columns)
    for record in records:
        writer.writerow([_cell(record.get(name, "")) for name in columns])
    return buffer.getvalue()


def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return " ".join(value.split())
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return "" if not math.isfinite(float(value)) else repr(float(value))
    return str(value)
