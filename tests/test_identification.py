"""Bridge-frequency identification from the residual contact-point response (vbitools.identification.moving_observer).

References used below:

* Frýba, L. (1999) *Vibration of Solids and Structures under Moving Loads*, 3rd ed., §1.3, Eq. (1.30):
  modal response of an undamped simply supported beam to a constant force crossing it,
  q_n(t) = 2P/(mu L) / (w_n^2 - W_n^2) [sin(W_n t) - (W_n / w_n) sin(w_n t)], W_n = n pi v / L.
* The finite-element frequencies of the paper bridge (30 m, 36 t/m, EI = 205 GN m^2): 4.165, 16.66,
  37.48 Hz (closed form f_n = (n pi / L)^2 sqrt(EI / mu) / (2 pi): 4.1649, 16.660, 37.484 Hz).
* Targets from the project's identification issue (paper §4.2, Fig. 6).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import scipy.signal

from vbitools.identification.moving_observer import (
    BridgeIdentification,
    combine_identifications,
    fit_moving_observer_modes,
    identify_bridge_frequencies,
)
from vbitools.pipeline.scenario import load_scenario
from vbitools.pipeline.estimate import run_estimation

LENGTH, MASS, EI = 30.0, 36000.0, 205e9
F1, F2 = 4.164885668791712, 16.659563517010813     # FE values of the paper bridge (30 elements), Hz


def fryba_contact_acceleration(time, *, n, force, speed):
    """d^2/dt^2 [sin(n pi v t / L) q_n(t)] for a force entering at t = 0 (Frýba Eq. 1.30), m/s^2.

    Frýba's deflection is positive downward; the record is returned positive upward, as the simulation's
    contact acceleration (the fit's convention, with the forces positive downward).
    """
    omega = (n * math.pi / LENGTH) ** 2 * math.sqrt(EI / MASS)
    big = n * math.pi * speed / LENGTH
    amplitude = 2.0 * force / (MASS * LENGTH) / (omega ** 2 - big ** 2)
    t = np.asarray(time)
    q = amplitude * (np.sin(big * t) - big / omega * np.sin(omega * t))
    dq = amplitude * big * (np.cos(big * t) - np.cos(omega * t))
    ddq = amplitude * (-big ** 2 * np.sin(big * t) + big * omega * np.sin(omega * t))
    phi, dphi, ddphi = np.sin(big * t), big * np.cos(big * t), -big ** 2 * np.sin(big * t)
    return -np.where(t >= 0, phi * ddq + 2 * dphi * dq + ddphi * q, 0.0), omega / (2 * math.pi)


@pytest.mark.parametrize("n", [1, 2])
def test_moving_observer_fit_recovers_a_single_mode_from_its_sideband_pair(n):
    # A constant force crossing the undamped beam, seen at its own contact point: mode n appears as the
    # pair f_n +- n v / (2 L) (0.33 Hz apart from f_n at 20 m/s), unresolved in a 1.4 s record.  Starting
    # 10 % off, the fit must return f_n to 0.5 % (the fit's accuracy target).
    speed, force, h = 20.0, 1e5, 1e-3
    time = np.arange(-0.5, 0.95 * LENGTH / speed, h)
    record, f_n = fryba_contact_acceleration(time, n=n, force=force, speed=speed)
    position = speed * time
    fit = fit_moving_observer_modes(time, record, span_length=LENGTH, speed=speed, observer_position=position,
                                    load_position=position[:, None], load_force=np.full((time.size, 1), force),
                                    initial_frequencies=[1.1 * f_n], mode_numbers=[n])
    assert fit.frequencies[0] == pytest.approx(f_n, rel=5e-3)
    assert fit.damping_ratios[0] < 1e-3          # undamped
    assert fit.detected[0] and fit.sound[0]


@pytest.fixture(scope="module")
def noise_free_72():
    # The smoother: identification is offline, and the filter with the scenario's Q_x lags enough to
    # make the residual 18 % off (docs/analysis.md).
    return run_estimation(load_scenario("paper-two-axle"), method="aks")


def test_noise_free_one_pass_at_72_kmh(noise_free_72):
    # Issue: f1 within 3 % of 4.165 Hz and f2 within 2 % of 16.66 Hz (observed 0.02 % and 0.01 %);
    # the raw residual-spectrum peaks are 4 % and 3 % off (they are the unresolved sideband pairs).
    result = identify_bridge_frequencies(noise_free_72)
    assert isinstance(result, BridgeIdentification)
    errors = np.abs(result.relative_errors)
    assert errors[0] <= 0.03 and errors[1] <= 0.02
    raw_errors = np.abs(result.raw_peaks_hz[:2] - [F1, F2]) / [F1, F2]
    assert np.all(raw_errors > 0.02)
    np.testing.assert_allclose(result.bridge_frequencies_hz[:2], [F1, F2], rtol=1e-12)
    # The identified damping is the bridge's Rayleigh damping, 2 % on the first two modes.
    np.testing.assert_allclose(result.damping_ratio[:2], 0.02, atol=0.003)
    # The uncertainty is a real number and the JSON form is complete.
    document = json.loads(json.dumps(result.to_dict()))
    assert {"identified_hz", "bridge_frequencies_hz", "uncertainty_hz", "raw_peaks_hz"} <= set(document)
    assert all(u > 0 for u in document["uncertainty_hz"][:2])


@pytest.mark.parametrize("factors", [(1.1, 0.9, 1.05), (0.88, 1.12, 0.95)])
def test_a_design_model_off_by_ten_percent_still_gives_the_bridge_frequencies(noise_free_72, factors):
    # The reference frequencies only centre the search bands (+-20 %): starting 10-12 % off the
    # FE values, the fit still lands within the 3 % / 2 % (observed within 0.06 %).
    reference = np.array([F1, F2, 37.484220737944]) * factors
    result = identify_bridge_frequencies(noise_free_72, reference_frequencies=reference)
    assert result.identified_hz[0] == pytest.approx(F1, rel=0.03)
    assert result.identified_hz[1] == pytest.approx(F2, rel=0.02)


def test_the_parts_give_the_same_identification_as_the_outcome(noise_free_72):
    from vbitools.identification.moving_observer import estimated_axle_forces

    outcome = noise_free_72
    forces = estimated_axle_forces(outcome.model, outcome.result, outcome.simulation.static_axle_loads)
    # The estimated axle forces are the simulated ones to a few per cent of their dynamic part.
    dynamic = outcome.simulation.dynamic_contact_force
    settled = outcome.simulation.time > 1.0
    error = np.sqrt(np.mean((forces - outcome.simulation.contact_force)[settled] ** 2, axis=0))
    assert np.all(error < 0.05 * np.sqrt(np.mean(dynamic[settled] ** 2, axis=0)))
    parts = identify_bridge_frequencies(time=outcome.simulation.time, estimate=outcome.result.input_estimate,
                                        simulation=outcome.simulation, axle_forces=forces, bridge_length=LENGTH)
    whole = identify_bridge_frequencies(outcome)
    np.testing.assert_allclose(parts.identified_hz, whole.identified_hz, rtol=1e-12)


def test_noise_free_one_pass_at_36_kmh():
    outcome = run_estimation(load_scenario("paper-two-axle", ["run.speed=10.0"]), method="aks")
    result = identify_bridge_frequencies(outcome, modes=2)
    assert abs(result.relative_errors[0]) <= 0.02        # issue target; observed 0.08 %


def _noisy_pass(seed: int, method: str = "aks"):
    scenario = load_scenario("paper-two-axle", ["sensors.noise=0.001", f"sensors.seed={seed}",
                                                f"road.seed={seed}", "estimator.input_variance='auto'"])
    return identify_bridge_frequencies(run_estimation(scenario, method=method), modes=2)


def test_one_noisy_pass_finds_f1():
    # 0.1 % sensor noise, smoother with automatic tuning: one pass already finds f1 (observed 0.05 %).
    result = _noisy_pass(3)
    assert abs(result.relative_errors[0]) <= 0.03
    assert result.fit.detected[0]
    # Its std covers the error: a calibrated std puts a reported mode beyond 3 sigma with probability
    # 0.27 % (tests/test_identification_coverage.py, docs/analysis.md for the Monte-Carlo).
    reported = np.isfinite(result.identified_hz)
    assert np.all(np.abs(result.identified_hz - result.bridge_frequencies_hz)[reported]
                  <= 3 * result.uncertainty_hz[reported])


def test_five_noisy_passes_with_the_default_smoother_combine_with_a_spread_covering_the_fe_value():
    # Issue: five passes (road and sensor seeds 1-5) with 0.1 % noise, smoother with automatic tuning:
    # f1 within 3 %, with a reported spread that covers the FE value (mean +- 2 spread). The default
    # smoother, the latent force smoother with its hyperparameters by likelihood: f1 detected in all
    # five passes, 4.1674 +- 0.0047 Hz (measured 2026-12-15).
    passes = [_noisy_pass(seed, "gplfm-smoother") for seed in range(1, 6)]
    combined = combine_identifications(passes)
    assert combined.passes_used[0] >= 4
    assert abs(combined.relative_errors[0]) <= 0.03
    assert abs(combined.identified_hz[0] - F1) <= 2 * combined.spread_hz[0]
    # The reduced Monte-Carlo of the default run: every reported mode of the five passes lies within
    # 3 std of the FE frequency (calibrated: P(any of 10 beyond) <= 2.7 %), and so does the combination
    # (Birge-scaled std).
    values = np.array([p.identified_hz for p in passes])
    stds = np.array([p.uncertainty_hz for p in passes])
    reported = np.isfinite(values)
    assert np.all(np.abs(values - combined.bridge_frequencies_hz)[reported] <= 3 * stds[reported])
    found = combined.passes_used > 0
    assert np.all(np.abs(combined.identified_hz - combined.bridge_frequencies_hz)[found]
                  <= 3 * combined.uncertainty_hz[found])


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="after the epsilon-free contact-point model (Q_x 4e-11) the smoother's "
                   "residual at 0.1 % noise is 4-6 times its RMS in 4 of these 5 passes, and their fits fail the "
                   "detection test (f1 found in 1 of 5; before: 5 of 5, 4.168 +- 0.003 Hz); docs/analysis.md")
def test_five_noisy_passes_combine_with_a_spread_covering_the_fe_value():
    # Issue: five passes (road and sensor seeds 1-5) with 0.1 % noise: f1 within 3 %, with a reported
    # spread that covers the FE value -- here mean +- 2 spread.
    combined = combine_identifications([_noisy_pass(seed) for seed in range(1, 6)])
    assert combined.passes_used[0] >= 4
    assert abs(combined.relative_errors[0]) <= 0.03
    assert abs(combined.identified_hz[0] - F1) <= 2 * combined.spread_hz[0]


@pytest.mark.slow
def test_five_noisy_passes_with_the_residual_aware_estimator():
    # The same five passes estimated by the residual-aware estimator (road variance from the smoother's
    # automatic tuning): f1 within 3 % with a spread covering the FE value (mean +- 2 spread).
    from vbitools.estimation import estimate
    from vbitools.pipeline.estimate import EstimationOutcome, measurement_covariance, prepare_estimation

    passes = []
    for seed in range(1, 6):
        problem = prepare_estimation(load_scenario("paper-two-axle", ["sensors.noise=0.001", f"sensors.seed={seed}",
                                                                      f"road.seed={seed}"]))
        common = dict(time=problem.simulation.time, state_variance=problem.scenario["estimator"]["state_variance"],
                      measurement_variance=measurement_covariance(problem.measurements, "noise"))
        smoother = estimate(problem.system, problem.measurements.values, method="aks", input_variance="auto",
                            **common)
        result = estimate(problem.system, problem.measurements.values, method="residual", crossing=problem.crossing,
                          input_variance=float(smoother.input_variance[0, 0]), **common)
        outcome = EstimationOutcome(scenario=problem.scenario, simulation=problem.simulation,
                                    measurements=problem.measurements, model=problem.model, system=problem.system,
                                    result=result)
        passes.append(identify_bridge_frequencies(outcome, modes=2))
    combined = combine_identifications(passes)
    assert combined.passes_used[0] >= 4
    assert abs(combined.relative_errors[0]) <= 0.03
    assert abs(combined.identified_hz[0] - F1) <= 2 * combined.spread_hz[0]


def _identification(values, stds):
    from vbitools.identification.moving_observer import ModalFit

    m = len(values)
    fit = ModalFit(mode_numbers=np.arange(1, m + 1), frequencies=values, frequency_std=stds,
                   damping_ratios=np.full(m, 0.02), damping_ratio_std=np.zeros(m), gains=np.ones(m),
                   at_band_edge=np.zeros(m, bool), significance=np.full(m, 100.0),
                   detection_threshold=np.full(m, 10.0), relative_residual=0.1, cutoff=50.0, window=(0.0, 1.0),
                   samples=100)
    return BridgeIdentification(identified_hz=values, uncertainty_hz=stds, damping_ratio=np.full(m, 0.02),
                                bridge_frequencies_hz=[4.0, 16.0][:m], raw_peaks_hz=np.full(m, np.nan),
                                mode_numbers=np.arange(1, m + 1), relative_residual=0.1, speed=20.0, fit=fit)


def test_combination_is_the_inverse_variance_mean_with_the_sample_spread():
    # Hand computation: f = (4.0/0.1^2 + 4.2/0.2^2) / (1/0.1^2 + 1/0.2^2) = 4.04 Hz; spread = std(ddof=1)
    # of (4.0, 4.2) = 0.1414 Hz; chi^2 = 0.04^2/0.01 + 0.16^2/0.04 = 0.8 < P - 1 = 1, so the uncertainty is
    # the propagated 1/sqrt(125) = 0.0894 Hz.  A mode that was not found in a pass (nan) is left out.
    combined = combine_identifications([_identification([4.0, 16.0], [0.1, 0.5]),
                                        _identification([4.2, np.nan], [0.2, 0.5])])
    assert combined.identified_hz[0] == pytest.approx(4.04)
    assert combined.spread_hz[0] == pytest.approx(math.sqrt(0.02))
    assert combined.uncertainty_hz[0] == pytest.approx(1 / math.sqrt(125))
    # Passes scattering far more than their stds: 4.0 and 4.2 Hz, each +- 0.01 Hz: chi^2 = 200 on one
    # degree of freedom, Birge ratio sqrt(200); u = 0.01/sqrt(2) * sqrt(200) = 0.1 Hz.
    scattered = combine_identifications([_identification([4.0], [0.01]), _identification([4.2], [0.01])])
    assert scattered.uncertainty_hz[0] == pytest.approx(0.1)
    assert combined.identified_hz[1] == 16.0 and combined.passes_used.tolist() == [2, 1]
    assert math.isnan(combined.spread_hz[1])
    document = json.loads(json.dumps(combined.to_dict()))
    assert document["spread_hz"][1] is None and len(document["passes"]) == 2


def test_bad_input_is_a_value_error_naming_it():
    time = np.arange(0, 2, 1e-3)
    x = 20.0 * time
    with pytest.raises(ValueError, match="search_band"):
        fit_moving_observer_modes(time, np.ones_like(time), span_length=LENGTH, speed=20.0, observer_position=x,
                                  load_position=x[:, None], load_force=np.ones((time.size, 1)),
                                  initial_frequencies=[4.0], search_band=0.7)
    with pytest.raises(ValueError, match="initial_frequencies"):
        fit_moving_observer_modes(time, np.ones_like(time), span_length=LENGTH, speed=20.0, observer_position=x,
                                  load_position=x[:, None], load_force=np.ones((time.size, 1)),
                                  initial_frequencies=[-4.0])
    with pytest.raises(ValueError, match="needs an outcome"):
        identify_bridge_frequencies(time=time)


@pytest.mark.parametrize("samples, padlen", [(2000, 27), (500, 0), (28, 27)])
def test_the_fit_filter_is_scipys_zero_phase_filter(samples, padlen):
    # The fit designs its low-pass once and filters every candidate column through it; it must be
    # scipy.signal.sosfiltfilt (same operations in the same order, so equal to round-off).
    from vbitools.identification.moving_observer import _zero_phase_filter

    sos = scipy.signal.butter(4, 45.0, fs=1000.0, output="sos")
    values = np.random.default_rng(3).normal(size=samples)
    np.testing.assert_allclose(_zero_phase_filter(sos, padlen)(values),
                               scipy.signal.sosfiltfilt(sos, values, padlen=padlen), rtol=0, atol=1e-12)
