"""The main job: reproduce the paper's numerical examples (§4, Figs. 4–6).

:func:`reproduce` runs the two built-in scenarios with their own sensor and
estimator settings and writes into one folder:

``fig4_sprung_mass.png``
    §4.1: sprung mass, body accelerometer; actual vs estimated contact-point
    acceleration, (a) time history, (b) Fourier spectrum.  The first
    :data:`vbitools.pipeline.estimate.ERROR_START` s (the filter's start-up, not
    scored) are shaded and do not set the y-range; the spectrum is of the
    scored part.
``fig5_two_axle.png``
    §4.2: two-axle truck (Table 1) with all four DOF accelerations and both
    suspension elongations; wheel 0 (front) and wheel 1 (rear), panels (a)
    to (d), start-up shaded as in Fig. 4.
``fig6_residual.png``
    §4.2: residual contact-point acceleration (rear minus front wheel at the
    same position), actual vs estimated, low-passed at 45 Hz (the spectrum
    is drawn up to 45 Hz), over the crossing, with the bridge frequencies
    marked.  A spectral peak of the actual residual away from every bridge
    frequency (6.26 Hz in the paper's case) is labelled: the road cancels
    in the residual, so such a peak is the bridge's forced response to the
    axle loads that the road roughness drives; it is absent on a smooth
    road and moves with ``road.seed``, and it is no bridge mode.
``metrics.json``
    per-case metrics of :func:`vbitools.pipeline.estimate.run_estimation` plus the
    peak frequencies of the estimated residual's spectrum
    (``identified_frequencies``, with ``frequency_errors`` against the
    bridge's) and, by the same peak picking, of the "actual" residual
    (``identified_frequencies_actual``, with those more than 5 % from every
    bridge frequency in ``forced_response_peaks``); and, beyond peak picking, the
    moving-observer identification of the bridge frequencies with their
    uncertainties, from the smoother (``aks``) on the same measurements
    (``identification``, see
    :func:`vbitools.identification.moving_observer.identify_bridge_frequencies`).
    Each case also holds ``substeps_10``: the same metrics against the
    crossing integrated at a tenth of the sampling step (``run.substeps =
    10``, as a recording is; the paper's runs integrate at the sampling
    step, the Tustin model's own rule, which flatters it), with the
    paper's estimator and discretisation, and for the truck the residual's
    peak frequencies, estimated and actual.
``identification_spectrum.png``
    the estimated residual's spectrum with the finite-element and the
    identified frequencies marked.

It returns the summary table that the CLI prints.
"""

from __future__ import annotations

import os
import time as _time
from pathlib import Path

import numpy as np

from vbitools._io import save_json
from vbitools.errors import OutputPathError
from vbitools.identification.moving_observer import identify_bridge_frequencies
from vbitools.pipeline.estimate import ERROR_START, run_estimation
from vbitools.pipeline.scenario import load_scenario
from vbitools.plotting import plot_identification, plot_time_and_spectrum, plot_wheels, save_figure
from vbitools.signals.analysis import identify_frequencies, lowpass, match_frequencies, residual_response

__all__ = ["reproduce", "PAPER_CASES", "RESIDUAL_CUTOFF", "FINER_SUBSTEPS", "FINER_KEY"]

#: The scenarios of the paper's §4, in order.
PAPER_CASES = ("paper-sprung-mass", "paper-two-axle")
#: Low-pass cutoff of the residual comparison and figure, Hz (above the third bridge mode, 37.5 Hz).
RESIDUAL_CUTOFF = 45.0
#: Substeps of the finer crossing the paper's estimates are also scored against (``run.substeps``).
FINER_SUBSTEPS = 10
#: Key of those metrics in each case of metrics.json.
FINER_KEY = "substeps_10"
#: A residual spectral peak within this relative distance of a bridge frequency is that mode's.
_MODE_TOLERANCE = 0.05


def reproduce(out: str | os.PathLike = "vbitools-reproduce", *, overrides=()) -> str:
    """Run the paper's examples and write figures and metrics into ``out``.

    Parameters
    ----------
    out : str or Path
        Output folder (created if missing).
    overrides : iterable of str
        ``SECTION.KEY=VALUE`` overrides applied to both scenarios (e.g.
        ``["run.time_step=2e-3"]`` for a quicker look).

    Returns
    -------
    str
        A plain-text summary table.
    """

    folder = Path(out)
    if folder.exists() and not folder.is_dir():
        raise OutputPathError(f"--out {str(folder)!r} exists and is not a folder")
    folder.mkdir(parents=True, exist_ok=True)
    started = _time.perf_counter()
    outcomes = {name: run_estimation(load_scenario(name, overrides)) for name in PAPER_CASES}
    metrics = {name: outcome.metrics for name, outcome in outcomes.items()}

    sprung = outcomes["paper-sprung-mass"]
    frequencies = sprung.simulation.bridge_frequencies[:3]
    plot_time_and_spectrum(
        sprung.simulation.time, sprung.simulation.contact_acceleration[:, 0], sprung.result.input_estimate[:, 0],
        title="Fig. 4: sprung mass, body accelerometer (72 km/h)", bridge_frequencies=frequencies,
        fmax=100.0, scored_from=sprung.simulation.time[0] + ERROR_START, path=folder / "fig4_sprung_mass.png")

    truck = outcomes["paper-two-axle"]
    plot_wheels(truck.simulation.time, truck.simulation.contact_acceleration, truck.result.input_estimate,
                title="Fig. 5: two-axle truck, all DOF accelerations and suspension elongations",
                bridge_frequencies=frequencies, fmax=100.0, scored_from=truck.simulation.time[0] + ERROR_START,
                path=folder / "fig5_two_axle.png")

    simulation = truck.simulation
    spacing = float(simulation.axle_offsets[1] - simulation.axle_offsets[0])
    time, actual = residual_response(simulation.time, simulation.contact_acceleration, speed=simulation.speed,
                                     axle_spacing=spacing)
    _, estimated = residual_response(simulation.time, truck.result.input_estimate, speed=simulation.speed,
                                     axle_spacing=spacing)
    actual, estimated = lowpass(time, actual, RESIDUAL_CUTOFF), lowpass(time, estimated, RESIDUAL_CUTOFF)
    residual = metrics["paper-two-axle"]["residual"]
    # Figure: the whole crossing, front axle entering to rear axle leaving, 0.25 s either side.
    length = truck.scenario["bridge"]["length"]
    enter = simulation.time[0] - simulation.axle_position[0, 0] / simulation.speed
    leave = simulation.time[0] + (length - simulation.axle_position[0, 1]) / simulation.speed
    shown = (time >= enter - 0.25) & (time <= leave + 0.25)
    identified = identify_frequencies(time[shown], estimated[shown], count=3, fmin=1.0, fmax=RESIDUAL_CUTOFF)
    residual["identified_frequencies"] = [float(f) for f in identified]
    residual["frequency_errors"] = [float(e) for e in match_frequencies(identified, frequencies)]
    # The same peak picking on the "actual" residual separates what the estimator changes from
    # what the short, rough-road crossing itself shows (e.g. peaks of the roughness-driven axle forces).
    actual_peaks = identify_frequencies(time[shown], actual[shown], count=3, fmin=1.0, fmax=RESIDUAL_CUTOFF)
    residual["identified_frequencies_actual"] = [float(f) for f in actual_peaks]
    # A peak of the actual residual away from every bridge mode: the road cancels in the residual, so
    # it is the bridge's forced response to the roughness-driven axle loads (gone on a smooth road).
    forced = [float(f) for f in actual_peaks if _far_from_modes(f, frequencies)]
    residual["forced_response_peaks"] = forced
    figure = plot_time_and_spectrum(
        time[shown], actual[shown], estimated[shown],
        title=f"Fig. 6: residual contact-point acceleration (low-passed at {RESIDUAL_CUTOFF:g} Hz)",
        bridge_frequencies=frequencies, fmax=RESIDUAL_CUTOFF,
        annotations=[(f, f"{f:.2f} Hz: not a bridge mode; the bridge's forced\nresponse to the road-driven "
                         f"axle loads") for f in forced])
    save_figure(figure, folder / "fig6_residual.png")
    # Beyond peak picking: the moving-observer modal fit (vbitools.identification.moving_observer), the bridge
    # frequencies themselves with uncertainties.
    # Identification is offline: from the smoother on the same simulation and measurements (the
    # filter's lag shows in the residual, docs/analysis.md).
    smoothed = run_estimation(truck.scenario, method="aks", simulation=truck.simulation)
    identification = identify_bridge_frequencies(smoothed, modes=3)
    metrics["paper-two-axle"]["identification"] = identification.to_dict()
    plot_identification(identification, title="Residual spectrum and identified bridge frequencies",
                        path=folder / "identification_spectrum.png")
    # The same metrics against a finer world: each crossing integrated at a tenth of the sampling step,
    # as a recording is (the paper's runs integrate at the sampling step, the Tustin model's own rule).
    for name in PAPER_CASES:
        metrics[name][FINER_KEY] = _finer_world(name, overrides, frequencies)
    metrics["total_run_time"] = _time.perf_counter() - started
    save_json(folder / "metrics.json", metrics)
    return _summary(metrics, frequencies, folder)


def _finer_world(name: str, overrides, frequencies) -> dict:
    """Metrics of scenario ``name`` against its crossing integrated with :data:`FINER_SUBSTEPS` substeps.

    The paper's estimator and discretisation, as in Figs. 4-6: the per-wheel ``relative_rms_error``
    and ``correlation`` and, for the truck, the ``residual`` metrics with the peak frequencies of the
    estimated and the actual residual.
    """

    outcome = run_estimation(load_scenario(name, [*overrides, f"run.substeps={FINER_SUBSTEPS}"]))
    case = {"substeps": FINER_SUBSTEPS,
            **{key: outcome.metrics[key] for key in ("discretization", "relative_rms_error", "correlation")}}
    if "residual" in outcome.metrics:
        residual = dict(outcome.metrics["residual"])
        estimated, actual = _residual_peaks(outcome)
        residual["identified_frequencies"] = estimated
        residual["frequency_errors"] = [float(e) for e in match_frequencies(estimated, frequencies)]
        residual["identified_frequencies_actual"] = actual
        case["residual"] = residual
    return case


def _residual_peaks(outcome) -> tuple[list[float], list[float]]:
    """Peak frequencies (Hz) of the estimated and the actual residual, low-passed, over the crossing."""

    simulation = outcome.simulation
    spacing = float(simulation.axle_offsets[1] - simulation.axle_offsets[0])
    time, actual = residual_response(simulation.time, simulation.contact_acceleration, speed=simulation.speed,
                                     axle_spacing=spacing)
    _, estimated = residual_response(simulation.time, outcome.result.input_estimate, speed=simulation.speed,
                                     axle_spacing=spacing)
    actual, estimated = lowpass(time, actual, RESIDUAL_CUTOFF), lowpass(time, estimated, RESIDUAL_CUTOFF)
    length = outcome.scenario["bridge"]["length"]
    enter = simulation.time[0] - simulation.axle_position[0, 0] / simulation.speed
    leave = simulation.time[0] + (length - simulation.axle_position[0, 1]) / simulation.speed
    shown = (time >= enter - 0.25) & (time <= leave + 0.25)
    peaks = [identify_frequencies(time[shown], values[shown], count=3, fmin=1.0, fmax=RESIDUAL_CUTOFF)
             for values in (estimated, actual)]
    return [float(f) for f in peaks[0]], [float(f) for f in peaks[1]]


def _far_from_modes(frequency: float, modes) -> bool:
    """True if ``frequency`` (Hz) lies more than :data:`_MODE_TOLERANCE` from every mode (Hz)."""
    return bool(np.all(np.abs(np.asarray(modes, dtype=float) - frequency) > _MODE_TOLERANCE * np.asarray(modes)))


def _summary(metrics: dict, frequencies, folder: Path) -> str:
    lines = [f"{'case':<20} {'method':<7} {'wheel':<22} {'rel. RMS error':>15} {'correlation':>12}"]
    for name in PAPER_CASES:
        case = metrics[name]
        for wheel, error, corr in zip(case["wheels"], case["relative_rms_error"], case["correlation"]):
            lines.append(f"{name:<20} {case['method']:<7} {wheel:<22} {100 * error:>13.2f} % {corr:>12.5f}")
    residual = metrics["paper-two-axle"]["residual"]
    lines.append(f"{'paper-two-axle':<20} {'':<7} {'residual (<45 Hz)':<22} "
                 f"{100 * residual['relative_rms_error']:>13.1f} % {residual['correlation']:>12.4f}")
    identified = ", ".join(f"{f:.2f}" for f in residual["identified_frequencies"])
    actual = ", ".join(f"{f:.2f}" for f in residual["identified_frequencies_actual"])
    lines.append(f"bridge frequencies {', '.join(f'{f:.2f}' for f in frequencies)} Hz; residual spectrum "
                 f"peaks: estimated {identified} Hz, actual {actual} Hz")
    forced = residual.get("forced_response_peaks") or []
    if forced:
        lines.append(f"  {', '.join(f'{f:.2f}' for f in forced)} Hz: no bridge mode, the bridge's forced response "
                     f"to the road-driven axle loads (in the actual residual too)")
    identification = metrics["paper-two-axle"]["identification"]
    found = ", ".join("not found" if f is None else f"{f:.3f} ± {u:.3f}"
                      for f, u in zip(identification["identified_hz"], identification["uncertainty_hz"]))
    errors = ", ".join("-" if e is None else f"{100 * e:+.2f} %" for e in identification["relative_errors"])
    lines.append(f"identified bridge frequencies (moving-observer fit of the estimated residual): {found} Hz "
                 f"({errors})")
    lines.append(f"against a crossing integrated at 1/{FINER_SUBSTEPS} of the sampling step (run.substeps = "
                 f"{FINER_SUBSTEPS}, as a recording is), the same estimators:")
    for name in PAPER_CASES:
        case = metrics[name][FINER_KEY]
        errors = ", ".join(f"{100 * e:.2f} %" for e in case["relative_rms_error"])
        line = f"  {name:<18} {case['discretization']:<7} per wheel {errors}"
        if "residual" in case:
            peaks = ", ".join(f"{f:.2f}" for f in case["residual"]["identified_frequencies"])
            actual = ", ".join(f"{f:.2f}" for f in case["residual"]["identified_frequencies_actual"])
            line += (f"; residual (<45 Hz) {100 * case['residual']['relative_rms_error']:.1f} %, peaks: estimated "
                     f"{peaks} Hz, actual {actual} Hz")
        lines.append(line)
    lines.append(f"figures and metrics.json in {folder}/ ({metrics['total_run_time']:.1f} s)")
    return "\n".join(lines)
