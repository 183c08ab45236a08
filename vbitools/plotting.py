"""Figures: time histories and Fourier spectra of "actual" and estimated responses.

The figures follow the method paper: Fig. 4 and Fig. 6 are two panels, (a)
the time history and (b) the Fourier amplitude spectrum, of one signal
(contact-point acceleration, or the residual contact-point response); Fig. 5
is one row per wheel.

matplotlib is imported inside the functions, never when this module is
imported.  Figures are built with :class:`matplotlib.figure.Figure` and an
Agg canvas rather than with pyplot: that works without a display, never
switches the global backend, and leaves nothing in pyplot's figure registry
(a long parameter study does not leak figures).  The returned Figure shows in
a notebook as usual; to open it in a window, create it yourself with
``matplotlib.pyplot.figure`` and copy, or just save it with ``path=``.

Saving is atomic: the image goes to a temporary file in the target folder
which is then renamed over the target (:func:`os.replace`), so a reader never
sees a half-written PNG.

References
----------
.. [1] The method paper, "A generalized contact point response estimation
   via on-board sensing", Section 4 (numerical examples), Figs. 4, 5 and 6.
.. [2] J. D. Hunter, "Matplotlib: a 2D graphics environment", Computing in
   Science & Engineering 9(3) (2007) 90-95.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from vbitools._io import atomic_path
from vbitools._validation import check_positive
from vbitools.errors import ParameterError
from vbitools.signals import analysis as _analysis

__all__ = [
    "plot_time_and_spectrum",
    "plot_wheels",
    "plot_identification",
    "plot_identification_study",
    "plot_estimator_comparison",
    "plot_study_summary",
    "save_figure",
    "wheel_names",
]

# The actual is a broad grey line under a thin red estimate: where they agree, a red line runs
# inside a grey one; where they differ, both show (a thin line drawn under a broad one would vanish).
_ACTUAL_STYLE = {"color": "0.55", "linewidth": 1.8, "zorder": 2}
_ESTIMATE_STYLE = {"color": "tab:red", "linewidth": 0.7, "zorder": 3}
_STARTUP_STYLE = {"color": "0.85", "alpha": 0.6, "linewidth": 0, "zorder": 0}
#: Margin of the time-history y-range beyond the largest value of the scored window (fraction).
_Y_MARGIN = 0.08
_BRIDGE_STYLE = {"color": "tab:blue", "linewidth": 0.8, "linestyle": "--", "alpha": 0.8}


def plot_time_and_spectrum(
    time,
    actual,
    estimate=None,
    *,
    title: str | None = None,
    label_actual: str = "actual",
    label_estimate: str = "estimated",
    bridge_frequencies: Sequence[float] | None = None,
    fmax: float | None = None,
    quantity: str = "Acceleration",
    unit: str = "m/s²",
    window: str | None = "hann",
    scored_from: float | None = None,
    annotations: Sequence[tuple[float, str]] | None = None,
    path: str | os.PathLike | None = None,
    dpi: int = 150,
):
    r"""Two panels: (a) time history, (b) Fourier amplitude spectrum (paper Figs. 4, 6).

    The spectrum is :func:`vbitools.signals.analysis.amplitude_spectrum` (single
    sided, window-corrected, so a sinusoid of amplitude A shows a peak of
    height A):

    .. math::

        A(f_k) = \frac{2\,\lvert \sum_n w_n x_n e^{-2\pi i k n/N} \rvert}{\sum_n w_n}

    Parameters
    ----------
    time : array_like
        Uniform 1-D time vector, s.
    actual : array_like
        "Actual" (simulated) signal ``(n_time,)``, in ``unit`` (default m/s²).
    estimate : array_like, optional
        Estimated signal ``(n_time,)``, same unit; omitted if None.
    title : str, optional
        Figure title.
    label_actual, label_estimate : str
        Legend labels.
    bridge_frequencies : sequence of float, optional
        Bridge natural frequencies, Hz, drawn as vertical dashed lines in (b).
    fmax : float, optional
        Upper limit of the frequency axis, Hz (default Nyquist).
    quantity : str
        Name of the plotted quantity for the axis labels.
    unit : str
        Unit of the signals for the axis labels (default "m/s²").
    window : str or None
        Window of the spectrum (default "hann").
    scored_from : float, optional
        Start of the scored window, s (e.g. after the estimator's start-up,
        :data:`vbitools.pipeline.estimate.ERROR_START` after the first sample).  The
        earlier part is shaded "start-up (not scored)" in (a), the y-range
        of (a) is set by the scored window alone (a start-up transient does
        not flatten the rest), and the spectrum (b) is of the scored window.
        Default: the whole record is scored.
    annotations : sequence of (float, str), optional
        ``(frequency in Hz, text)`` marks drawn in (b) at the spectrum's
        height there, e.g. to explain a peak that is not a bridge frequency.
    path : str or path-like, optional
        Where to save the figure (PNG, or the format given by the suffix);
        written atomically.  Not saved if None.
    dpi : int
        Resolution of the saved image, dots per inch.

    Returns
    -------
    matplotlib.figure.Figure
        The figure, with axes ``[time_axis, spectrum_axis]``.

    References
    ----------
    .. [1] The method paper, Figs. 4 and 6.
    """
    time_array, actual_array, estimate_array = _check_signals(time, actual, estimate, ndim=1)
    fmax_value = _check_fmax(fmax)
    scored = _scored_window(time_array, scored_from)
    figure = _new_figure((8.0, 6.0))
    time_axis, spectrum_axis = figure.subplots(2, 1)
    _draw_time(time_axis, time_array, actual_array, estimate_array, label_actual, label_estimate,
               quantity, unit, scored)
    _draw_spectrum(spectrum_axis, time_array[scored], actual_array[scored],
                   None if estimate_array is None else estimate_array[scored], label_actual, label_estimate,
                   unit, window, bridge_frequencies, fmax_value, annotations)
    time_axis.set_title("(a) time history", loc="left", fontsize="medium")
    spectrum_axis.set_title("(b) Fourier amplitude spectrum" + _window_note(time_array, scored),
                            loc="left", fontsize="medium")
    if title:
        figure.suptitle(title)
    if path is not None:
        save_figure(figure, path, dpi=dpi)
    return figure


def plot_wheels(
    time,
    actual,
    estimate=None,
    *,
    title: str | None = None,
    wheel_labels: Sequence[str] | None = None,
    label_actual: str = "actual",
    label_estimate: str = "estimated",
    bridge_frequencies: Sequence[float] | None = None,
    fmax: float | None = None,
    quantity: str = "Acceleration",
    unit: str = "m/s²",
    window: str | None = "hann",
    scored_from: float | None = None,
    path: str | os.PathLike | None = None,
    dpi: int = 150,
):
    r"""One row per wheel: time history (left) and Fourier spectrum (right) (paper Fig. 5).

    Parameters
    ----------
    time : array_like
        Uniform 1-D time vector, s.
    actual : array_like
        "Actual" contact-point accelerations ``(n_time, n_axles)``, in
        ``unit`` (default m/s²); column 0 is the front wheel.
    estimate : array_like, optional
        Estimated accelerations, same shape and unit; omitted if None.
    title : str, optional
        Figure title.
    wheel_labels : sequence of str, optional
        One row label per wheel (default "wheel 0 (front)", "wheel 1", ...,
        "wheel n-1 (rear)": wheel i is the model's input
        ``contact<i>_acceleration``, counted from the front from 0).
    label_actual, label_estimate : str
        Legend labels.
    bridge_frequencies : sequence of float, optional
        Bridge natural frequencies, Hz, drawn as vertical dashed lines.
    fmax : float, optional
        Upper limit of the frequency axes, Hz.
    quantity : str
        Name of the plotted quantity for the axis labels.
    unit : str
        Unit of the signals (default "m/s²").
    window : str or None
        Window of the spectra (default "hann").
    scored_from : float, optional
        Start of the scored window, s: shaded before, sets the y-range and
        the spectra as in :func:`plot_time_and_spectrum`.
    path : str or path-like, optional
        Where to save the figure (atomic write); not saved if None.
    dpi : int
        Resolution of the saved image, dots per inch.

    Returns
    -------
    matplotlib.figure.Figure
        The figure, with axes ``(n_axles, 2)`` in row-major order, labelled
        (a), (b), ... in that order.

    References
    ----------
    .. [1] The method paper, Fig. 5.
    """
    time_array, actual_array, estimate_array = _check_signals(time, actual, estimate, ndim=2)
    n_axles = actual_array.shape[1]
    if wheel_labels is None:
        labels = wheel_names(n_axles)
    else:
        labels = [str(label) for label in wheel_labels]
        if len(labels) != n_axles:
            raise ParameterError(f"wheel_labels must have {n_axles} entries (one per column), got {len(labels)}")
    fmax_value = _check_fmax(fmax)
    scored = _scored_window(time_array, scored_from)
    note = _window_note(time_array, scored)
    figure = _new_figure((10.0, 2.8 * n_axles + 0.6))
    axes = figure.subplots(n_axles, 2, squeeze=False)
    for row in range(n_axles):
        estimate_column = None if estimate_array is None else estimate_array[:, row]
        _draw_time(axes[row, 0], time_array, actual_array[:, row], estimate_column, label_actual,
                   label_estimate, quantity, unit, scored, legend=False)
        _draw_spectrum(axes[row, 1], time_array[scored], actual_array[scored, row],
                       None if estimate_column is None else estimate_column[scored], label_actual,
                       label_estimate, unit, window, bridge_frequencies, fmax_value)
        axes[row, 0].set_title(f"{_panel_letter(2 * row)} {labels[row]}: time history", loc="left",
                               fontsize="medium")
        axes[row, 1].set_title(f"{_panel_letter(2 * row + 1)} {labels[row]}: Fourier spectrum{note}", loc="left",
                               fontsize="medium")
        if row < n_axles - 1:
            axes[row, 0].set_xlabel("")
            axes[row, 1].set_xlabel("")
    # One legend of the time histories for the figure (the panels' titles leave no room beside them).
    handles, names = axes[0, 0].get_legend_handles_labels()
    figure.legend(handles, names, loc="outside lower center", ncol=len(names), fontsize="small", frameon=False)
    if title:
        figure.suptitle(title)
    if path is not None:
        save_figure(figure, path, dpi=dpi)
    return figure


def plot_estimator_comparison(
    time,
    actual,
    estimates,
    *,
    wheel: int = 0,
    errors=None,
    title: str | None = None,
    shown: tuple[float, float] | None = None,
    path: str | os.PathLike | None = None,
    dpi: int = 150,
):
    """Several estimators against the actual response: a bar panel of their errors and one panel each.

    Top (when ``errors`` is given): the relative RMS error of every
    estimator, grouped by estimator (log scale, %), one bar per wheel and
    one for the residual response, the residual's value written on its bar
    (it decides bridge identification); an estimator without a value is
    marked "failed".  Below: small multiples, one panel per estimator, of
    the wheel's time history, the actual (thin black) over the estimate
    (broad red), so that the actual shows even in a panel a noisy estimate
    fills.  All panels share one y-range set by the actual alone (its
    largest magnitude within ``shown`` plus a margin), so an estimator that
    diverges is clipped, with "off scale" and its peak in its panel's
    title, instead of flattening the others.

    Parameters
    ----------
    time : array_like, shape (n_time,)
        Sample times, s.
    actual : array_like, shape (n_time, n_axles)
        Actual contact-point acceleration, m/s^2.
    estimates : mapping of str to array_like
        Estimator name -> estimate of the shape of ``actual``, m/s^2, in
        the order drawn.
    wheel : int
        Wheel shown in the time histories (0 = front, the model's
        ``contact0_acceleration``).
    errors : mapping of str to mapping of str to float, optional
        Estimator name -> {bar label -> relative RMS error (fraction)}, e.g.
        ``{"akf": {"wheel 0 (front)": 0.012, "wheel 1 (rear)": 0.013,
        "residual": 0.18}}``; the bar labelled ``"residual"`` gets its
        value written.  Names may include estimators that failed (no entry
        in ``estimates``; NaN or None values).  No bar panel if None.
    title : str, optional
        Figure title.
    shown : tuple of float, optional
        ``(start, stop)`` of the time histories drawn, s (default: the
        whole record).
    path : str or path-like, optional
        Save the figure here (atomically).
    dpi : int
        Resolution when saving, dots per inch.

    Returns
    -------
    matplotlib.figure.Figure
        Axes: the bar panel first (if any), then one per estimator in the
        order of ``estimates``.
    """
    time_array, actual_array, _ = _check_signals(time, actual, None, ndim=2)
    if not 0 <= int(wheel) < actual_array.shape[1]:
        raise ParameterError(f"wheel must lie in [0, {actual_array.shape[1] - 1}], got {wheel!r}")
    wheel = int(wheel)
    if not estimates and not errors:
        raise ParameterError("estimates must name at least one estimator")
    start, stop = (time_array[0], time_array[-1]) if shown is None else (float(shown[0]), float(shown[1]))
    drawn = (time_array >= start) & (time_array <= stop)
    if np.count_nonzero(drawn) < 2:
        raise ParameterError(f"shown must cover at least two samples within {time_array[0]:g}..{time_array[-1]:g} s, "
                             f"got {shown!r} s")
    checked = {name: _check_signals(time_array, actual_array, estimate, ndim=2)[2]
               for name, estimate in (estimates or {}).items()}
    count = len(checked)
    columns = min(max(count, 1), 4)
    rows = -(-count // columns)
    bars = 1 if errors else 0
    figure = _new_figure((11.0, 2.9 * bars + 1.9 * rows + 0.5))
    grid = figure.add_gridspec(bars + rows, columns, height_ratios=[1.5] * bars + [1.0] * rows)
    if errors:
        _draw_error_bars(figure.add_subplot(grid[0, :]), errors)
    limit = _robust_limit(actual_array[drawn, wheel])
    first = None
    for index, (name, estimate) in enumerate(checked.items()):
        row, column = divmod(index, columns)
        axis = figure.add_subplot(grid[bars + row, column], sharex=first, sharey=first)
        first = first or axis
        # Here the actual is the thin line on top: a noisy or diverging estimate fills its panel, and
        # the actual must stay visible in it.
        axis.plot(time_array[drawn], estimate[drawn, wheel], label="estimate", color="tab:red", linewidth=1.3,
                  alpha=0.8, zorder=2)
        axis.plot(time_array[drawn], actual_array[drawn, wheel], label="actual", color="black", linewidth=0.6,
                  zorder=3)
        peak = float(np.nanmax(np.abs(estimate[drawn, wheel]))) if np.isfinite(estimate[drawn, wheel]).any() \
            else float("nan")
        note = f", off scale (peak {peak:.3g} m/s²)" if not peak <= limit else ""
        axis.set_title(f"{name}{note}", loc="left", fontsize="small", color="tab:red" if note else "black")
        axis.set_xlim(time_array[drawn][0], time_array[drawn][-1])
        axis.set_ylim(-limit, limit)
        axis.grid(True, alpha=0.3)
        axis.tick_params(labelsize="small")
        if row == rows - 1 or index + columns >= count:
            axis.set_xlabel("Time (s)", fontsize="small")
        if column == 0:
            axis.set_ylabel(f"wheel {wheel} (m/s²)", fontsize="small")
        if index == 0:
            axis.legend(loc="upper right", fontsize="x-small", ncol=2)
    if title:
        figure.suptitle(title)
    if path is not None:
        save_figure(figure, path, dpi=dpi)
    return figure


def _draw_error_bars(axis, errors) -> None:
    """Grouped bars of relative RMS errors (%), log scale; the residual's value written, failures marked."""
    names = list(errors)
    labels = []
    for name in names:
        for label in errors[name] or {}:
            if label not in labels:
                labels.append(label)
    values = {}
    for label in labels:
        heights = []
        for name in names:
            value = (errors[name] or {}).get(label)
            heights.append(np.nan if value is None else 100.0 * float(value))
        values[label] = np.asarray(heights, dtype=float)
    # A quantity no estimator has (the residual of a one-axle vehicle) gets no bar slot.
    labels = [label for label in labels if np.isfinite(values[label]).any()] or labels
    values = {label: values[label] for label in labels}
    width = 0.8 / max(len(labels), 1)
    finite = np.concatenate([v[np.isfinite(v) & (v > 0)] for v in values.values()] or [np.array([])])
    low, high = (finite.min() / 3.0, finite.max() * 4.0) if finite.size else (0.1, 100.0)
    positions = np.arange(len(names), dtype=float)
    for group, label in enumerate(labels):
        offset = (group - (len(labels) - 1) / 2) * width
        heights = values[label]
        shown = np.where(np.isfinite(heights) & (heights > 0), heights, np.nan)
        colour = "black" if label == "residual" else f"C{group}"
        axis.bar(positions + offset, shown, width=width, label=label, color=colour,
                 alpha=0.85 if label == "residual" else 0.7)
        if label == "residual":
            for x, value in zip(positions + offset, shown):
                if np.isfinite(value):
                    text = f"{value:.0f}" if value >= 10 else f"{value:.2g}"
                    axis.annotate(text, xy=(x, value), xytext=(0, 2), textcoords="offset points",
                                  ha="center", va="bottom", fontsize="x-small")
    for x, name in zip(positions, names):
        if all(not np.isfinite(values[label][int(x)]) for label in labels):
            axis.text(x, low * 1.5, "failed", ha="center", va="bottom", fontsize="small", color="tab:red",
                      rotation=90)
    axis.set_yscale("log")
    axis.set_ylim(low, high)
    axis.set_xticks(positions)
    axis.set_xticklabels(names, rotation=20 if max(map(len, names)) > 6 and len(names) > 5 else 0,
                         fontsize="small")
    axis.set_xlim(-0.6, len(names) - 0.4)
    axis.set_ylabel("relative RMS error (%)")
    axis.grid(True, axis="y", which="both", alpha=0.3)
    axis.legend(loc="lower left", bbox_to_anchor=(0.0, 1.0), fontsize="small", ncol=len(labels), frameon=False,
                borderaxespad=0.1)


def plot_study_summary(
    rows: Sequence[dict],
    *,
    keys: Sequence[str],
    metrics: Sequence[str] = ("rel_rms_error", "frequency_error_f1"),
    path: str | os.PathLike | None = None,
    dpi: int = 150,
    poor_error: float | None = 0.5,
):
    r"""Error against each varied key of a parameter study: one column per key, one row per metric.

    Every successful run is a dot; where a key has few distinct values (a
    grid), the median of each value is drawn as a line. Errors are shown in
    percent: the relative RMS error of the worst wheel,
    :math:`100\max_i\lVert\hat{\ddot u}_i - \ddot u_i\rVert/\lVert\ddot u_i\rVert`,
    and for ``frequency_error_f<n>`` the magnitude
    :math:`100\,\lvert\hat f_n - f_n\rvert / f_n`. Keys that are not
    numbers (road class, sensor sets) are placed side by side.

    Parameters
    ----------
    rows : sequence of dict
        Study results, as :func:`vbitools.studies.study.read_results` returns them.
    keys : sequence of str
        The varied keys (columns of ``rows``); ``"estimator"`` is added when
        the rows hold more than one estimator.
    metrics : sequence of str
        Result columns to plot, one row of panels each (dimensionless
        errors, shown in %).
    path : str or path-like, optional
        Where to save the figure (atomic write); not saved if None.
    dpi : int
        Resolution of the saved image, dots per inch.
    poor_error : float or None
        Runs whose ``rel_rms_error`` exceeds this are ringed in red in every
        panel (poor runs); None: no marking.  Runs in which a frequency was
        not identified are drawn as crosses on the top edge of that
        frequency's panels, so that no run disappears; the title counts
        both, and the failed runs (which have no values to show).

    Returns
    -------
    matplotlib.figure.Figure
        The figure, axes ``(len(metrics), n_keys)`` in row-major order.
    """
    rows = list(rows)
    ok = [row for row in rows if row.get("status") == "ok"]
    columns = list(keys)
    estimators = sorted({str(row.get("estimator")) for row in rows})
    if len(estimators) > 1 and "estimator" not in columns:
        columns.append("estimator")
    if not columns:
        columns = ["run"]
    metric_names = list(metrics)
    if not metric_names:
        raise ParameterError("metrics must name at least one result column")
    figure = _new_figure((max(4.0, 3.4 * len(columns)), 2.8 * len(metric_names) + 0.6))
    axes = figure.subplots(len(metric_names), len(columns), squeeze=False)
    colours = {name: f"C{index}" for index, name in enumerate(estimators)}
    for column, key in enumerate(columns):
        values = [row.get(key) for row in ok]
        numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
        if numeric:
            positions, labels = [float(v) for v in values], None
        else:
            labels = []
            for value in values:
                text = _category_label(value)
                if text not in labels:
                    labels.append(text)
            positions = [float(labels.index(_category_label(v))) for v in values]
        for line, metric in enumerate(metric_names):
            axis = axes[line, column]
            y = np.array([100.0 * abs(float(row.get(metric, np.nan))) if metric.startswith("frequency_error")
                          else 100.0 * float(row.get(metric, np.nan)) for row in ok])
            x = np.asarray(positions, dtype=float)
            poor = np.array([poor_error is not None and not float(row.get("rel_rms_error", np.nan)) <= poor_error
                             for row in ok], dtype=bool)
            for estimator in estimators:
                chosen = np.array([str(row.get("estimator")) == estimator for row in ok], dtype=bool)
                if not chosen.any():
                    continue
                label = estimator if len(estimators) > 1 else None
                axis.plot(x[chosen], y[chosen], "o", color=colours[estimator], alpha=0.4, markersize=3.5,
                          label=label)
                if metric.startswith("frequency_error") and (chosen & ~np.isfinite(y)).any():
                    missing = chosen & ~np.isfinite(y)      # not identified: a cross on the top edge
                    axis.plot(x[missing], np.ones(missing.sum()), "x", color=colours[estimator], markersize=6,
                              transform=axis.get_xaxis_transform(), clip_on=False,
                              label="not identified" if estimator == estimators[0] else None)
                    for value in np.unique(x[missing]):             # how many runs each cross stands for
                        axis.annotate(f"{int(np.sum(x[missing] == value))}", (value, 1.0), xytext=(4, -10),
                                      textcoords="offset points", xycoords=axis.get_xaxis_transform(),
                                      fontsize="x-small", color=colours[estimator])
            if poor.any():
                axis.plot(x[poor], y[poor], "o", markerfacecolor="none", markeredgecolor="red", markersize=7,
                          label=f"poor (error > {100 * poor_error:g} %)")
                distinct = np.unique(x[chosen])
                if 1 < distinct.size <= 10:
                    medians = [np.nanmedian(y[chosen][x[chosen] == value]) if np.isfinite(
                        y[chosen][x[chosen] == value]).any() else np.nan for value in distinct]
                    axis.plot(distinct, medians, "-", color=colours[estimator], linewidth=1.2)
            if labels is None and 1 < len(set(positions)) <= 10:
                axis.set_xticks(sorted(set(positions)))
            if labels is not None:
                axis.set_xticks(range(len(labels)))
                axis.set_xticklabels(labels, rotation=15 if max(map(len, labels or [""])) > 8 else 0,
                                     fontsize="small")
                axis.set_xlim(-0.5, len(labels) - 0.5)
            finite = y[np.isfinite(y) & (y > 0)]
            if finite.size and finite.max() / finite.min() > 30.0:
                axis.set_yscale("log")
            axis.grid(True, alpha=0.3)
            axis.set_xlabel(key if line == len(metric_names) - 1 else "")
            axis.set_ylabel(_study_metric_label(metric) if column == 0 else "")
            if column == 0 and (len(estimators) > 1 or axis.get_legend_handles_labels()[1]):
                axis.legend(fontsize="small")
    failed = len(rows) - len(ok)
    title = f"{len(ok)} runs"
    notes = []
    if poor_error is not None:
        count = sum(not float(row.get("rel_rms_error", np.nan)) <= poor_error for row in ok)
        notes.append(f"{count} poor (error > {100 * poor_error:g} %, red rings)")
    if any(metric.startswith("frequency_error") for metric in metric_names):
        for metric in metric_names:
            if metric.startswith("frequency_error"):
                count = sum(not np.isfinite(float(row.get(metric, np.nan))) for row in ok)
                notes.append(f"{count} with f{metric.rsplit('f', 1)[1]} not identified (crosses at the top)")
    if failed:
        notes.append(f"{failed} failed, not shown")
    figure.suptitle(title + (": " + "; ".join(notes) if notes else ""), fontsize="medium")
    if path is not None:
        save_figure(figure, path, dpi=dpi)
    return figure


def plot_identification(identification, *, title: str | None = None, fmax: float | None = None,
                        path: str | os.PathLike | None = None, dpi: int = 150):
    r"""Residual spectra of the passes with the FE, identified and raw-peak frequencies marked.

    One line per pass: the zero-padded Hann amplitude spectrum of the
    residual contact-point acceleration while the rear wheel is on the span
    (:attr:`vbitools.identification.moving_observer.BridgeIdentification.spectrum_amplitude`).
    Dashed blue lines: the finite-element frequencies, drawn over broad
    solid red lines with a shaded band: the identified frequencies
    :math:`\pm 2\sigma` (where the two agree, the red shows on both sides
    of the blue dashes); crosses: the raw spectral peaks of each pass.
    Each mode is labelled at the top with both values, or "not found" in
    red when the fit found no frequency for it.

    Parameters
    ----------
    identification : BridgeIdentification or CombinedIdentification
        One pass or several (:mod:`vbitools.identification.moving_observer`).
    title : str, optional
        Figure title.
    fmax : float, optional
        Upper limit of the frequency axis, Hz (default: the fit's cutoff).
    path : str or path-like, optional
        Where to save the figure; written atomically.  Not saved if None.
    dpi : int
        Resolution of the saved image, dots per inch.

    Returns
    -------
    matplotlib.figure.Figure
        With one axis (frequency in Hz, Fourier amplitude in m/s²).
    """
    passes = getattr(identification, "passes", None) or (identification,)
    identified = np.asarray(identification.identified_hz, dtype=float)
    uncertainty = np.asarray(identification.uncertainty_hz, dtype=float)
    reference = np.asarray(identification.bridge_frequencies_hz, dtype=float)
    fmax_value = _check_fmax(fmax)
    if fmax_value is None:
        fmax_value = max(float(p.fit.cutoff) for p in passes)
    figure = _new_figure((9.5, 4.5))
    axis = figure.subplots(1, 1)
    for index, single in enumerate(passes):
        if single.spectrum_frequency.size:
            label = f"pass {index + 1} ({single.speed:g} m/s)" if len(passes) > 1 else "residual spectrum"
            axis.plot(single.spectrum_frequency, single.spectrum_amplitude, linewidth=0.8, label=label)
            peaks = single.raw_peaks_hz[np.isfinite(single.raw_peaks_hz)]
            heights = np.interp(peaks, single.spectrum_frequency, single.spectrum_amplitude)
            axis.plot(peaks, heights, "x", color="gray", label="raw peaks" if index == 0 else None)
    for index, value in enumerate(reference):
        axis.axvline(value, label="FE frequencies" if index == 0 else None,
                     **{**_BRIDGE_STYLE, "linewidth": 1.0, "alpha": 1.0, "zorder": 4})
    first = True
    for value, std in zip(identified, uncertainty):
        if np.isfinite(value):
            # Broad and under the FE line: an identified frequency equal to the FE one stays visible.
            axis.axvline(value, color="tab:red", linewidth=3.0, alpha=0.6, zorder=3,
                         label="identified ± 2σ" if first else None)
            if np.isfinite(std):
                axis.axvspan(value - 2 * std, value + 2 * std, color="tab:red", alpha=0.15, linewidth=0)
            first = False
    top = max([float(np.max(p.spectrum_amplitude)) for p in passes if p.spectrum_amplitude.size] or [1.0])
    axis.set_ylim(0.0, 1.45 * top)    # room for the mode labels above the spectra
    from matplotlib.transforms import blended_transform_factory

    where = blended_transform_factory(axis.transData, axis.transAxes)
    for mode, value in enumerate(reference):
        if not 0.0 < value < fmax_value:
            continue
        found = mode < identified.size and np.isfinite(identified[mode])
        text = (f"f{mode + 1}: FE {value:.2f} Hz, identified {identified[mode]:.2f} Hz" if found
                else f"f{mode + 1}: FE {value:.2f} Hz, not found")
        axis.annotate(text, xy=(value, 0.98), xycoords=where, xytext=(-5, 0), textcoords="offset points",
                      rotation=90, ha="right", va="top", fontsize="x-small", color="black" if found else "tab:red")
    axis.set_xlabel("Frequency (Hz)")
    axis.set_ylabel("Fourier amplitude (m/s²)")
    axis.set_xlim(0.0, fmax_value)
    axis.grid(True, alpha=0.3)
    missing = int(np.sum(~np.isfinite(identified[:reference.size]))) + max(reference.size - identified.size, 0)
    if missing:
        axis.plot([], [], " ", label=f"{missing} of {reference.size} mode(s) not found")
    # Outside, to the right: inside it would cover the labels of the high modes.
    axis.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small", borderaxespad=0.0)
    if title:
        axis.set_title(title)
    if path is not None:
        save_figure(figure, path, dpi=dpi)
    return figure


def plot_identification_study(x, errors, *, labels: Sequence[str], xlabel: str, title: str | None = None,
                              tolerance: float | None = 0.03, path: str | os.PathLike | None = None,
                              dpi: int = 150):
    """Relative error of identified frequencies against a study parameter (speed, noise level).

    Parameters
    ----------
    x : array_like, shape (n,)
        The parameter values (e.g. speed in m/s, noise in %).
    errors : mapping of str to array_like, shape (n,)
        Curve name -> relative error (−) at each ``x``; ``nan`` = not found.
    labels : sequence of str
        Curves to draw, in order (keys of ``errors``).
    xlabel : str
        Axis label of ``x``, with its unit.
    title : str, optional
        Figure title.
    tolerance : float, optional
        Draw ± this relative error as a band (default 3 %).
    path : str or path-like, optional
        Where to save the figure; written atomically.
    dpi : int
        Resolution of the saved image, dots per inch.

    Returns
    -------
    matplotlib.figure.Figure
    """
    values = np.asarray(x, dtype=float).ravel()
    figure = _new_figure((7.0, 4.0))
    axis = figure.subplots(1, 1)
    for label in labels:
        curve = 100.0 * np.asarray(errors[label], dtype=float).ravel()
        if curve.shape != values.shape:
            raise ParameterError(f"errors[{label!r}] must have {values.size} entries, got {curve.size}")
        axis.plot(values, curve, marker="o", linewidth=1.0, label=label)
    if tolerance is not None:
        axis.axhspan(-100 * tolerance, 100 * tolerance, color="gray", alpha=0.15, linewidth=0,
                     label=f"± {100 * tolerance:g} %")
    axis.axhline(0.0, color="black", linewidth=0.6)
    axis.set_xlabel(xlabel)
    axis.set_ylabel("Identified − FE frequency (%)")
    axis.grid(True, alpha=0.3)
    axis.legend(fontsize="small")
    if title:
        axis.set_title(title)
    if path is not None:
        save_figure(figure, path, dpi=dpi)
    return figure


def save_figure(figure, path: str | os.PathLike, *, dpi: int = 150) -> Path:
    """Save a figure atomically: write a temporary file beside ``path``, then rename.

    Parameters
    ----------
    figure : matplotlib.figure.Figure
        The figure to save.
    path : str or path-like
        Target file; the format follows the suffix (PNG if there is none).
        Missing parent folders are created.
    dpi : int
        Resolution, dots per inch.

    Returns
    -------
    pathlib.Path
        The path written.

    References
    ----------
    .. [1] POSIX ``rename(2)``: replacing a file within one file system is
       atomic (:func:`os.replace`).
    """
    target = Path(path)
    dpi_value = check_positive("dpi", dpi, "dots per inch")
    image_format = target.suffix.lstrip(".").lower() or "png"
    target.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(target) as temporary:
        figure.savefig(temporary, format=image_format, dpi=dpi_value)
    return target


# ---------------------------------------------------------------------------
# Private helpers
# ---------------------------------------------------------------------------


def _new_figure(figsize: tuple[float, float]):
    """A matplotlib Figure with an Agg canvas (no pyplot, no display needed)."""
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as error:  # pragma: no cover - matplotlib is a dependency
        raise ImportError("vbitools.plotting needs matplotlib: pip install matplotlib") from error
    figure = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(figure)
    return figure


def _check_signals(time, actual, estimate, *, ndim: int):
    try:
        time_array = np.asarray(time, dtype=float)
        actual_array = np.asarray(actual, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError("time (s) and actual must be arrays of real numbers") from None
    if time_array.ndim != 1 or time_array.size < 2:
        raise ParameterError(f"time must be 1-D with at least 2 samples, got shape {time_array.shape} (s)")
    if ndim == 1 and actual_array.ndim == 2 and actual_array.shape[1] == 1:
        actual_array = actual_array[:, 0]
    if actual_array.ndim != ndim or actual_array.shape[0] != time_array.size:
        expected = "(n_time,)" if ndim == 1 else "(n_time, n_axles)"
        raise ParameterError(f"actual must have shape {expected} with n_time = {time_array.size}, "
                             f"got {actual_array.shape}")
    estimate_array = None
    if estimate is not None:
        estimate_array = np.asarray(estimate, dtype=float)
        if ndim == 1 and estimate_array.ndim == 2 and estimate_array.shape[1] == 1:
            estimate_array = estimate_array[:, 0]
        if estimate_array.shape != actual_array.shape:
            raise ParameterError(f"estimate must have the shape of actual {actual_array.shape}, "
                                 f"got {estimate_array.shape}")
    return time_array, actual_array, estimate_array


def _category_label(value) -> str:
    """A short tick label for a key value that is not a number (a string, a list of channel names)."""
    if isinstance(value, str):
        text = value
    elif isinstance(value, list):
        text = "+".join(str(item) for item in value) if value else "(none)"
    else:
        text = json.dumps(value)
    return text if len(text) <= 28 else text[:27] + "…"


def _study_metric_label(metric: str) -> str:
    if metric == "rel_rms_error":
        return "rel. RMS error, worst wheel (%)"
    if metric.startswith("frequency_error_f"):
        return f"|f{metric.rsplit('f', 1)[1]} error| (%)"
    return f"{metric} (%)"


def _check_fmax(fmax):
    return None if fmax is None else check_positive("fmax", fmax, "Hz")


def wheel_names(n_axles: int) -> list[str]:
    """Labels of the wheels in figures and tables: "wheel 0 (front)", "wheel 1", ..., "wheel n-1 (rear)".

    Wheel ``i`` is the model's input ``contact<i>_acceleration``, counted
    from the front from 0, as in every CSV column and JSON key.

    Parameters
    ----------
    n_axles : int
        Number of wheels (axles).

    Returns
    -------
    list of str
    """
    count = int(n_axles)
    names = [f"wheel {index}" for index in range(count)]
    if count > 1:
        names[0] += " (front)"
        names[-1] += " (rear)"
    return names


def _panel_letter(index: int) -> str:
    """"(a)", "(b)", ... for panel ``index`` (0-based), then "(27)", ... beyond "z"."""
    return f"({chr(ord('a') + index)})" if index < 26 else f"({index + 1})"


def _scored_window(time: np.ndarray, scored_from) -> np.ndarray:
    """Boolean mask of the samples at or after ``scored_from`` (all samples if None)."""
    if scored_from is None:
        return np.ones(time.size, dtype=bool)
    try:
        start = float(scored_from)
    except (TypeError, ValueError):
        raise ParameterError(f"scored_from must be a time in s, got {scored_from!r}") from None
    scored = time >= start
    if np.count_nonzero(scored) < 2:
        raise ParameterError(f"scored_from must leave at least two samples of the record "
                             f"{time[0]:g}..{time[-1]:g} s, got {scored_from!r} s")
    return scored


def _window_note(time: np.ndarray, scored: np.ndarray) -> str:
    return "" if scored[0] else f" (t ≥ {time[scored][0]:g} s)"


def _robust_limit(*signals) -> float:
    """Half-height of a symmetric y-range holding every finite value of ``signals``, with a margin."""
    peak = 0.0
    for signal in signals:
        if signal is not None:
            values = np.abs(np.asarray(signal, dtype=float))
            values = values[np.isfinite(values)]
            if values.size:
                peak = max(peak, float(values.max()))
    return (1.0 + _Y_MARGIN) * peak if peak > 0 else 1.0


def _draw_time(axis, time, actual, estimate, label_actual, label_estimate, quantity, unit, scored=None, *,
               legend=True):
    axis.plot(time, actual, label=label_actual, **_ACTUAL_STYLE)
    if estimate is not None:
        axis.plot(time, estimate, label=label_estimate, **_ESTIMATE_STYLE)
    if scored is not None and not scored[0]:
        # The estimator's start-up is shaded and left out of the y-range: its transient (often ten
        # times the signal) would otherwise flatten the scored part.
        start = float(time[scored][0])
        axis.axvspan(time[0], start, label="start-up (not scored)", **_STARTUP_STYLE)
        limit = _robust_limit(actual[scored], None if estimate is None else estimate[scored])
        axis.set_ylim(-limit, limit)
    axis.set_xlabel("Time (s)")
    axis.set_ylabel(f"{quantity} ({unit})")
    axis.set_xlim(time[0], time[-1])
    axis.grid(True, alpha=0.3)
    if legend:   # above the panel, right of its title: a dense time history leaves no free corner inside
        axis.legend(loc="lower right", bbox_to_anchor=(1.0, 1.0), ncol=3, fontsize="small", frameon=False,
                    borderaxespad=0.1)


def _draw_spectrum(axis, time, actual, estimate, label_actual, label_estimate, unit, window,
                   bridge_frequencies, fmax, annotations=None):
    frequency, amplitude = _analysis.amplitude_spectrum(time, actual, window=window)
    axis.plot(frequency, amplitude, label=label_actual, **_ACTUAL_STYLE)
    if estimate is not None:
        _, estimate_amplitude = _analysis.amplitude_spectrum(time, estimate, window=window)
        axis.plot(frequency, estimate_amplitude, label=label_estimate, **_ESTIMATE_STYLE)
    if bridge_frequencies is not None:
        marks = np.asarray(bridge_frequencies, dtype=float).ravel()
        if not np.all(np.isfinite(marks)) or np.any(marks <= 0):
            raise ParameterError(f"bridge_frequencies must be finite and positive, got {bridge_frequencies!r} Hz")
        for index, value in enumerate(marks):
            axis.axvline(value, label="bridge frequencies" if index == 0 else None, **_BRIDGE_STYLE)
    for index, (where, text) in enumerate(annotations or ()):
        # The text in the upper middle of the panel (a spectrum is low there, away from its first peaks),
        # an arrow to the spectrum's height at the marked frequency.
        height = float(np.interp(float(where), frequency, amplitude))
        axis.annotate(text, xy=(float(where), height), xytext=(0.4, 0.62 - 0.14 * index),
                      textcoords="axes fraction",
                      fontsize="small", arrowprops={"arrowstyle": "->", "color": "0.3", "linewidth": 0.8},
                      bbox={"boxstyle": "round,pad=0.2", "facecolor": "white", "edgecolor": "0.7"})
    axis.set_xlabel("Frequency (Hz)")
    axis.set_ylabel(f"Fourier amplitude ({unit})")
    axis.set_xlim(0.0, frequency[-1] if fmax is None else min(fmax, frequency[-1]))
    axis.set_ylim(bottom=0.0)
    axis.grid(True, alpha=0.3)
    axis.legend(loc="upper right", fontsize="small")
