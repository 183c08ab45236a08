"""Estimator comparison: several registered estimators on the same measurements.

:func:`compare_estimators` prepares a scenario's record once (simulation,
sensors, discrete model) and runs each estimator on it, so that the
differences in the table are the estimators' alone. It is what
``vbitools compare`` prints and writes.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vbitools._io import atomic_path, json_safe
from vbitools.errors import ParameterError
from vbitools.estimation import estimator_names, get_estimator
from vbitools.pipeline.estimate import prepare_estimation, solve_estimation
from vbitools.plotting import wheel_names

__all__ = ["EstimatorComparison", "ComparisonRow", "compare_estimators"]


@dataclass(frozen=True)
class ComparisonRow:
    """One estimator's outcome on the common record.

    Attributes
    ----------
    name : str
        Registered estimator name.
    relative_rms_error : list of float
        Relative RMS error per wheel (front first), after the start-up window.
    residual_error : float
        Relative RMS error of the residual response (rear minus front wheel,
        low-passed at 45 Hz, both axles on the bridge); NaN for one axle.
    run_time : float
        Estimation time, s.
    error : str
        One-line error if the estimator failed on this record ("" otherwise).
    outcome : vbitools.pipeline.estimate.EstimationOutcome or None
        The full outcome (None if it failed).
    """

    name: str
    relative_rms_error: list[float]
    residual_error: float
    run_time: float
    error: str = ""
    outcome: object = field(default=None, repr=False, compare=False)

    def to_dict(self) -> dict:
        """JSON-friendly fields (no NaN: missing values are None)."""
        entry = json_safe({"name": self.name, "relative_rms_error": [float(v) for v in self.relative_rms_error],
                           "residual_error": float(self.residual_error), "run_time": float(self.run_time)})
        if self.error:
            entry["error"] = self.error
        return entry


@dataclass(frozen=True)
class EstimatorComparison:
    """The result of :func:`compare_estimators`.

    Attributes
    ----------
    problem : vbitools.pipeline.estimate.EstimationProblem
        The common record and model.
    rows : tuple of ComparisonRow
        One per estimator, in the order asked for.
    """

    problem: object
    rows: tuple[ComparisonRow, ...]

    def to_dict(self) -> dict:
        """``{"scenario", "wheels", "estimators": [{"name", "relative_rms_error", "residual_error", "run_time"}]}``."""
        return {"scenario": self.problem.scenario.name,
                "wheels": list(self.problem.model.continuous.input_labels),
                "estimators": [row.to_dict() for row in self.rows]}

    def errors(self) -> dict:
        """``{estimator: {"wheel 0 (front)": e, ..., "residual": e}}``, relative RMS errors (None if it failed).

        The bars of :func:`vbitools.plotting.plot_estimator_comparison`.
        """

        names = wheel_names(len(self.problem.model.continuous.input_labels))
        table = {}
        for row in self.rows:
            values = row.relative_rms_error if not row.error else [None] * len(names)
            entry = {name: (None if value is None else float(value)) for name, value in zip(names, values)}
            entry["residual"] = None if row.error or not np.isfinite(row.residual_error) else float(row.residual_error)
            table[row.name] = entry
        return table

    def table(self) -> str:
        """A text table: estimator, relative RMS error per wheel (%), residual error (%), run time (s)."""
        wheels = len(self.problem.model.continuous.input_labels)
        header = ["estimator"] + [f"wheel {i} (%)" for i in range(wheels)] + ["residual (%)", "time (s)"]
        lines = []
        for row in self.rows:
            if row.error:
                lines.append([row.name] + ["-"] * wheels + ["-", "-", f"failed: {row.error}"])
                continue
            residual = "-" if not np.isfinite(row.residual_error) else f"{100 * row.residual_error:.2f}"
            lines.append([row.name] + [f"{100 * e:.2f}" for e in row.relative_rms_error]
                         + [residual, f"{row.run_time:.2f}"])
        widths = [max(len(str(line[i])) for line in [header] + lines if i < len(line)) for i in range(len(header))]
        text = ["  ".join(h.ljust(w) for h, w in zip(header, widths))]
        for line in lines:
            cells = [str(c).ljust(w) for c, w in zip(line, widths)] + [str(c) for c in line[len(widths):]]
            text.append("  ".join(cells).rstrip())
        return "\n".join(text)

    def save_csv(self, path: str | os.PathLike) -> Path:
        """Write the table as CSV (``estimator``, ``relative_rms_error_contact<i>``, ``residual_error``, ``run_time``, ``error``), atomically.

        Wheel ``i`` is the model's input ``contact<i>_acceleration`` (front = 0).
        """

        wheels = len(self.problem.model.continuous.input_labels)
        header = ["estimator"] + [f"relative_rms_error_contact{i}" for i in range(wheels)] + [
            "residual_error", "run_time", "error"]
        rows = [",".join(header)]
        for row in self.rows:
            errors = row.relative_rms_error if row.relative_rms_error else [float("nan")] * wheels
            cells = [row.name] + [repr(float(e)) for e in errors] + [
                repr(float(row.residual_error)), repr(float(row.run_time)), '"' + row.error.replace('"', "'") + '"']
            rows.append(",".join(cells))
        target = Path(path)
        with atomic_path(target) as temporary:
            Path(temporary).write_text("\n".join(rows) + "\n", encoding="utf-8")
        return target


def compare_estimators(scenario, estimators=None, *, simulation=None, progress=None) -> EstimatorComparison:
    """Run several registered estimators on one prepared record of a scenario.

    Parameters
    ----------
    scenario : vbitools.pipeline.scenario.Scenario or str
        Scenario object, built-in name or TOML path.
    estimators : sequence of str, optional
        Registered names; default all (:func:`vbitools.estimation.estimator_names`).
    simulation : SimulationResult, str or Path, optional
        A finished simulation to use instead of simulating.
    progress : callable, optional
        ``progress(fraction)`` over the whole comparison.

    Returns
    -------
    EstimatorComparison
        An estimator that fails on this record (a ``ValueError`` or a
        numerical error) is a row with its one-line error; the others run.
    """

    names = list(estimator_names() if estimators is None else estimators)
    if not names:
        raise ParameterError("--estimators must name at least one estimator")
    for name in names:
        get_estimator(name)  # unknown names fail before any work
    if len(set(names)) != len(names):
        raise ParameterError(f"--estimators names an estimator twice: {','.join(names)}")
    problem = prepare_estimation(scenario, simulation=simulation)
    rows = []
    for index, name in enumerate(names):
        try:
            outcome = solve_estimation(problem, name)
        except (ValueError, FloatingPointError, np.linalg.LinAlgError) as error:
            message = str(error).splitlines()[0] if str(error) else type(error).__name__
            rows.append(ComparisonRow(name=name, relative_rms_error=[], residual_error=float("nan"),
                                      run_time=float("nan"), error=message))
        else:
            metrics = outcome.metrics
            residual = metrics.get("residual", {}).get("relative_rms_error", float("nan"))
            rows.append(ComparisonRow(name=name, relative_rms_error=list(metrics["relative_rms_error"]),
                                      residual_error=float(residual), run_time=float(outcome.result.run_time),
                                      outcome=outcome))
        if progress is not None:
            progress((index + 1) / len(names))
    return EstimatorComparison(problem=problem, rows=tuple(rows))
