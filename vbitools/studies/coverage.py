r"""Seeded Monte-Carlo of the moving-observer identification: detection rate and coverage of its std.

Each pass is the scenario with ``road.seed`` and ``sensors.seed`` set to the
pass's seed (a fresh road and fresh sensor noise), simulated, measured,
estimated and identified (:func:`vbitools.identification.moving_observer.identify_bridge_frequencies`).
For every *reported* mode (:attr:`vbitools.identification.moving_observer.ModalFit.sound`)
the normalised error :math:`z = (\hat f - f)/\sigma`, f the finite-element
frequency, is collected; a calibrated standard deviation gives
:math:`|z| \le 2` for about 95 % of them and :math:`|z| > 3` for about 0.3 %.
Groups of consecutive passes are also combined
(:func:`vbitools.identification.moving_observer.combine_identifications`) and their
combined :math:`z` collected the same way.

``benchmarks/bench_identification_coverage.py`` prints the figures; the
tests call :func:`coverage_study` with fewer passes.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from vbitools.errors import ParameterError
from vbitools.identification.moving_observer import combine_identifications, identify_bridge_frequencies
from vbitools.pipeline.estimate import run_estimation
from vbitools.pipeline.scenario import load_scenario
from vbitools.progress import report

__all__ = ["COVERAGE_OVERRIDES", "CoverageSummary", "coverage_pass", "coverage_study", "summarise"]

#: Settings of every pass on top of the scenario: the finer simulation and first-order-hold
#: discretisation (a check against a world no discrete model matches exactly) and the smoother's
#: automatic tuning.
COVERAGE_OVERRIDES: tuple[str, ...] = ("run.substeps=10", "model.discretization='foh'",
                                       "estimator.input_variance='auto'")


def coverage_pass(noise: float, seed: int, *, scenario: str = "paper-two-axle", method: str = "aks",
                  modes: int = 3, overrides: Sequence[str] = COVERAGE_OVERRIDES):
    """One seeded pass: simulate, measure with ``noise`` (fraction of RMS), estimate, identify.

    Returns
    -------
    vbitools.identification.moving_observer.BridgeIdentification
    """

    settings = [f"sensors.noise={float(noise)!r}", f"sensors.seed={int(seed)}", f"road.seed={int(seed)}",
                *overrides]
    outcome = run_estimation(load_scenario(scenario, settings), method=method)
    return identify_bridge_frequencies(outcome, modes=modes)


@dataclass(frozen=True)
class CoverageSummary:
    """Figures of :func:`coverage_study` at one noise level.

    Parameters
    ----------
    noise : float
        Sensor noise, fraction of each channel's RMS.
    passes : int
        Passes run.
    reported : ndarray of int, shape (m,)
        Passes in which each mode was reported (sound).
    z : ndarray, shape (k,)
        (identified − FE) / std of every reported mode of every pass, -.
    z_modes : ndarray of int, shape (k,)
        Mode number of each entry of ``z``.
    combined_z : ndarray, shape (g,)
        The same for the combined groups (each mode with at least two passes reporting it), -.
    group_size : int
        Passes per combined group.
    birge_ratio : ndarray, shape (m,)
        RMS of z per mode, sqrt(chi^2 / P) about the FE frequency over the P passes reporting
        it, - (about 1 for calibrated stds; nan with fewer than two).
    identifications : tuple
        The passes' :class:`~vbitools.identification.moving_observer.BridgeIdentification`.
    """

    noise: float
    passes: int
    reported: np.ndarray
    z: np.ndarray
    z_modes: np.ndarray
    combined_z: np.ndarray
    group_size: int
    birge_ratio: np.ndarray
    identifications: tuple = field(repr=False, default=())

    @property
    def within_two_sigma(self) -> float:
        """Fraction of reported modes with |z| <= 2 (nan if none reported)."""
        return float(np.mean(np.abs(self.z) <= 2.0)) if self.z.size else float("nan")

    @property
    def beyond_three_sigma(self) -> float:
        """Fraction of reported modes with |z| > 3 (nan if none reported)."""
        return float(np.mean(np.abs(self.z) > 3.0)) if self.z.size else float("nan")

    @property
    def detection_rate(self) -> np.ndarray:
        """Fraction of passes reporting each mode."""
        return self.reported / max(self.passes, 1)

    def lines(self) -> list[str]:
        """Human-readable summary lines."""
        def fraction(values, limit, above):
            if not values.size:
                return "n/a"
            hits = np.abs(values) > limit if above else np.abs(values) <= limit
            return f"{int(np.count_nonzero(hits))}/{values.size} = {np.mean(hits):.0%}"

        modes = ", ".join(f"f{j + 1} {int(n)}/{self.passes}" for j, n in enumerate(self.reported))
        return [
            f"noise {self.noise:.2%}: {self.passes} passes; reported {modes} ({self.z.size} modes in all)",
            f"  per pass: |z| <= 2 for {fraction(self.z, 2.0, False)}, |z| > 3 for {fraction(self.z, 3.0, True)}; "
            f"RMS z per mode {np.array2string(self.birge_ratio, precision=2)}",
            f"  combined ({self.group_size} passes a group): |z| <= 2 for {fraction(self.combined_z, 2.0, False)}, "
            f"|z| > 3 for {fraction(self.combined_z, 3.0, True)}",
        ]


def coverage_study(noise: float, seeds: Sequence[int], *, group_size: int = 5, progress=None,
                   **pass_options) -> CoverageSummary:
    """Run :func:`coverage_pass` for each seed and collect the coverage figures.

    Parameters
    ----------
    noise : float
        Sensor noise, fraction of RMS.
    seeds : sequence of int
        One pass per seed (road and sensor seeds).
    group_size : int
        Consecutive passes combined into one group (>= 2).
    progress : callable, optional
        ``progress(fraction)`` after each pass (default: the :mod:`vbitools.progress` listener).
    **pass_options
        Passed to :func:`coverage_pass`.

    Returns
    -------
    CoverageSummary
    """

    seed_list = [int(seed) for seed in seeds]
    if not seed_list:
        raise ParameterError("seeds must hold at least one seed")
    if isinstance(group_size, bool) or not isinstance(group_size, (int, np.integer)) or group_size < 2:
        raise ParameterError(f"group_size must be an integer >= 2 (passes), got {group_size!r}")
    passes = []
    for k, seed in enumerate(seed_list):
        passes.append(coverage_pass(noise, seed, **pass_options))
        if progress is not None:
            progress((k + 1) / len(seed_list))
        else:
            report("coverage passes", (k + 1) / len(seed_list))
    return summarise(noise, passes, group_size=group_size)


def summarise(noise: float, passes: Sequence, *, group_size: int = 5) -> CoverageSummary:
    """The coverage figures of already identified passes (see :func:`coverage_study`)."""

    passes = tuple(passes)
    truth = passes[0].bridge_frequencies_hz
    values = np.array([p.identified_hz for p in passes])
    stds = np.array([p.uncertainty_hz for p in passes])
    reported = np.isfinite(values)
    z_matrix = (values - truth[None, :]) / stds
    z = z_matrix[reported]
    z_modes = np.broadcast_to(passes[0].mode_numbers[None, :], values.shape)[reported]
    birge = np.full(truth.size, np.nan)
    for j in range(truth.size):
        if np.count_nonzero(reported[:, j]) >= 2:
            birge[j] = math.sqrt(float(np.mean(z_matrix[reported[:, j], j] ** 2)))
    combined = []
    for start in range(0, len(passes) - group_size + 1, group_size):
        group = combine_identifications(passes[start:start + group_size])
        ok = group.passes_used >= 2
        combined.extend(((group.identified_hz - truth) / group.uncertainty_hz)[ok])
    return CoverageSummary(noise=float(noise), passes=len(passes), reported=np.count_nonzero(reported, axis=0),
                           z=np.asarray(z, dtype=float), z_modes=np.asarray(z_modes, dtype=int),
                           combined_z=np.asarray(combined, dtype=float), group_size=int(group_size),
                           birge_ratio=birge, identifications=passes)
