"""Paper accuracy targets through the Python API (paper §4.1, §4.2, Figs. 4-5).

Noise-free simulated measurements of the paper's vehicles crossing the paper's
bridge (L = 30 m, 36 t/m, EI = 205 GN m^2, 2 % damping, 30 elements) on an
ISO 8608 class A road at 20 m/s; the AKF must recover the "actual" contact-point
acceleration to a relative RMS error <= 3 % after the first second (the
paper's figures show visually indistinguishable curves; 3 % is the project's
target). Measured with the settings below: sprung mass 1.7 %, two-axle 1.3 % /
1.3 % (filter), 1.2 % (smoother).

Covariances: Q_u = 100 (m/s^2)^2 per sample, R = 1e-8 (m/s^2)^2 and m^2,
Q_x = 0. The ratio Q_u/R matters more than the values: above ~1e12
the filter approaches the inverse of the Tustin model, whose transmission
zero at z = -1 makes a closed-loop pole approach -1 (undamped Nyquist-rate
ringing; 50 % error at 1e14 for the sprung mass).
"""

from __future__ import annotations

import numpy as np
import pytest

from vbitools.physics import bridge

from vbitools.physics import road

from vbitools.simulation import coupled as simulation

from vbitools.physics import vehicles
from vbitools.modelling import contact_point as contact_model
from vbitools.estimation import RingingWarning, estimate

INPUT_VARIANCE = 100.0        # (m/s^2)^2 per sample
MEASUREMENT_VARIANCE = 1e-8   # (m/s^2)^2 and m^2


def _estimation_error(vehicle, accelerations, elongations, method, input_variance=INPUT_VARIANCE):
    """Estimate minus "actual" contact-point acceleration after the first second, and the actual."""
    paper_bridge = bridge.BridgeModel(length=30.0, mass_per_length=36000.0, flexural_rigidity=205e9,
                                      damping_ratio=0.02, elements=30)
    run = simulation.RunSettings(speed=20.0, time_step=1e-3, entry_time=5.0, tail_time=1.0)
    result = simulation.simulate(paper_bridge, vehicle, road.iso8608_road("A", seed=1), run)
    sys_d = contact_model.discretize(contact_model.contact_point_model(
        vehicle, accelerations=accelerations, elongations=elongations), run.time_step)
    dofs = list(result.vehicle_dofs)
    suspensions = list(result.suspension_names)
    y = np.column_stack([result.vehicle_acceleration[:, dofs.index(name)] for name in accelerations]
                        + [result.suspension_elongation[:, suspensions.index(name)] for name in elongations])
    estimated = estimate(sys_d, y, method=method, input_variance=input_variance,
                         measurement_variance=MEASUREMENT_VARIANCE)
    settled = result.time >= result.time[0] + 1.0
    return estimated.input_estimate[settled] - result.contact_acceleration[settled], \
        result.contact_acceleration[settled]


def _relative_rms_error(vehicle, accelerations, elongations, method):
    error, actual = _estimation_error(vehicle, accelerations, elongations, method)
    return np.sqrt(np.mean(error**2, axis=0)) / np.sqrt(np.mean(actual**2, axis=0))


# The paper settings must not trigger the ringing warning (it would be a false alarm).
@pytest.mark.filterwarnings("error::vbitools.estimation.RingingWarning")
@pytest.mark.parametrize("method", ["akf", "aks"])
def test_paper_sprung_mass_body_acceleration_only(method):
    error = _relative_rms_error(vehicles.sprung_mass(), ["body"], [], method)
    assert error.shape == (1,)
    assert error[0] <= 0.03


@pytest.mark.filterwarnings("error::vbitools.estimation.RingingWarning")
@pytest.mark.parametrize("method", ["akf", "aks"])
def test_paper_two_axle_all_accelerations_and_elongations(method):
    vehicle = vehicles.two_axle()
    error = _relative_rms_error(vehicle, list(vehicle.dof_names), list(vehicle.suspension_names), method)
    assert error.shape == (2,)
    assert np.all(error <= 0.03)


def test_ringing_warning_flags_a_real_nyquist_oscillation():
    # Q_u/R = 1e18 on the sprung mass: the filter puts a pole at about -0.9999, next to
    # the Tustin transmission zero at z = -1. The warning must fire, and the error it warns of
    # must be real: large, and mostly above 0.45 f_s (the f_s/2 oscillation), unlike at the
    # paper settings, where the error is small and the warning silent (test above).
    with pytest.warns(RingingWarning, match="Nyquist"):
        error, actual = _estimation_error(vehicles.sprung_mass(), ["body"], [], "akf", input_variance=1e10)
    relative = np.sqrt(np.mean(error**2)) / np.sqrt(np.mean(actual**2))
    spectrum = np.abs(np.fft.rfft(error[:, 0])) ** 2
    frequency = np.fft.rfftfreq(error.shape[0])            # cycles per sample; f_s/2 = 0.5
    near_nyquist = spectrum[frequency >= 0.45].sum() / spectrum.sum()
    assert relative > 0.2
    assert near_nyquist > 0.5


def test_against_a_finer_simulation_the_foh_model_recovers_the_residual():
    # The crossing integrated at 0.1 ms and sampled at 1 ms (run.substeps = 10) matches no 1 ms discrete
    # model exactly (as a recording); the Tustin model is exact only for the trapezoidal rule at its own
    # step. Residual (rear minus front, below 45 Hz) while both axles are on the bridge, 0.1 s in from
    # each end (the deck-end impulses depend on the time step): measured 2.8 % on FOH, 9.1 % on Tustin
    # (docs/estimation.md).
    from vbitools.signals.analysis import relative_rms_error, residual_metrics, residual_response
    from vbitools.pipeline.scenario import load_scenario
    from vbitools.pipeline.estimate import measurement_covariance, prepare_estimation

    problem = prepare_estimation(load_scenario("paper-two-axle", ["run.substeps=10"]))
    run, measurements = problem.simulation, problem.measurements
    time, actual = run.time, run.contact_acceleration
    assert time[1] - time[0] == pytest.approx(1e-3, rel=1e-12)
    speed, spacing = float(run.speed), float(run.axle_offsets[1] - run.axle_offsets[0])
    start = time[0] - float(run.axle_position[0, 1]) / speed + 0.1
    stop = time[0] + (30.0 - float(run.axle_position[0, 0])) / speed - 0.1
    residual_time, actual_residual = residual_response(time, actual, speed=speed, axle_spacing=spacing)
    errors = {}
    for method in ("tustin", "foh"):
        result = estimate(contact_model.discretize(problem.model, 1e-3, method=method), measurements.values,
                          method="aks", input_variance=1e6, state_variance=4e-11,
                          measurement_variance=measurement_covariance(measurements, "noise"))
        assert np.all(relative_rms_error(result.input_estimate[time >= 1.0], actual[time >= 1.0]) <= 0.03)
        _, residual = residual_response(time, result.input_estimate, speed=speed, axle_spacing=spacing)
        errors[method] = residual_metrics(residual_time, residual, actual_residual, start=start, stop=stop,
                                          cutoff=45.0)["relative_rms_error"]
    assert errors["foh"] <= 0.05
    assert errors["tustin"] >= 2 * errors["foh"]
