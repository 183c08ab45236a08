"""Fail fast: unobservable sensor sets and settings that cannot finish are refused before any work.

The checks come before the simulation, the tuning and the estimation, so the
tests replace those with functions that fail the test if they are called
(no timing assertions).  The invisible input combinations are compared with
closed forms of the rigid vehicle and with an independent null-space
computation; the suggested sensors with models built with those sensors.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

import vbitools.estimation.tuning
import vbitools.pipeline.estimate
from vbitools.physics import vehicles
from vbitools.errors import DivergenceError, ObservabilityError, ParameterError
from vbitools.estimation import estimate, estimator_names
from vbitools.sensing.recordings import Recording
from vbitools.modelling.contact_point import augmented_system, contact_point_model, discretize, observability
from vbitools.pipeline.preflight import check_observable, observing_sensor_sets, unobservable_directions
from vbitools.pipeline.scenario import load_scenario
from vbitools.pipeline.estimate import estimate_recording, run_estimation

BODY_ONLY = ['sensors.accelerations=["body"]', "sensors.elongations=[]"]
THREE_AXLE_ACCELERATIONS = ["vehicle.model=three-axle", 'sensors.accelerations=["body", "pitch", "axle0", "axle1", '
                            '"axle2"]', "sensors.elongations=[]"]


@pytest.fixture
def no_work(monkeypatch):
    """Simulation and tuning that fail the test when called: the checks must come first."""
    def forbidden(*args, **kwargs):
        raise AssertionError("work started although the run was to be refused first")

    monkeypatch.setattr(vbitools.pipeline.estimate, "simulate", forbidden)   # where the pipeline calls it
    monkeypatch.setattr(vbitools.estimation.tuning, "kalman_filter", forbidden)


def _system(vehicle, accelerations, elongations=(), method="tustin"):
    model = contact_point_model(vehicle, accelerations=accelerations, elongations=elongations)
    return discretize(model.continuous, 1e-3, method=method)


# --------------------------------------------------------------------------- the pipeline refuses

@pytest.mark.parametrize("method", estimator_names())
def test_every_estimator_refuses_the_body_only_two_axle_truck_before_simulating(no_work, method):
    # Every estimator needs the augmented pair observable (see vbitools.pipeline.preflight for the evidence,
    # including the residual estimator, whose residual response is shrunk to zero there).
    with pytest.raises(ObservabilityError, match=r"not observable \(rank 9 of 10, PBH rank 9 at z = 1\)") as caught:
        run_estimation(load_scenario("paper-two-axle", BODY_ONLY + ["estimator.input_variance='auto'"]),
                       method=method)
    message = str(caught.value)
    assert "contact1_acceleration" in message and "contact0_acceleration" in message
    assert "pitch_acceleration" in message and "\n" not in message


def test_three_axle_accelerations_only_names_the_elongations_that_fix_it(no_work):
    with pytest.raises(ObservabilityError, match=r"rank 13 of 15") as caught:
        run_estimation(load_scenario("paper-two-axle", THREE_AXLE_ACCELERATIONS))
    message = str(caught.value)
    assert "suspension0_elongation, suspension1_elongation, suspension2_elongation" in message


def test_a_recording_with_an_unobservable_sensor_set_is_refused_before_tuning(no_work):
    rng = np.random.default_rng(3)
    time = np.arange(500) * 1e-3
    recording = Recording(time=time, channels={"body_acceleration": rng.normal(size=time.size)}, source="r.csv")
    scenario = load_scenario("paper-two-axle", BODY_ONLY + ["estimator.method=aks", "estimator.input_variance='auto'"],
                             required_sections=("vehicle",))
    with pytest.raises(ObservabilityError, match="estimator 'aks'"):
        estimate_recording(scenario, recording)


def test_the_command_line_refuses_it_in_one_line_with_exit_status_2(no_work, tmp_path, capsys):
    from vbitools.cli import main

    out = tmp_path / "e.npz"
    assert main(["estimate", "paper-two-axle", "--estimator", "residual", *sum((["--set", s] for s in BODY_ONLY), []),
                 "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("vbitools estimate: error: ") and "not observable" in err[0]
    assert not out.exists()


def test_an_observable_set_passes_the_check():
    vehicle = vehicles.two_axle()
    system = _system(vehicle, vehicle.dof_names)
    assert check_observable(system, vehicle=vehicle, accelerations=vehicle.dof_names).observable
    assert unobservable_directions(system) == []


# --------------------------------------------------------------------------- what the message names

def test_the_invisible_combination_of_the_body_accelerometer_is_the_lever_rule():
    # A constant contact acceleration held long enough moves the body rigidly; its centre-of-gravity
    # acceleration is (b u0 + a u1)/(a + b), with a = 2.6 m (front) and b = 3.0 m (rear), so the
    # invisible combination is u1 - (a/b) u0. The tolerance covers the tyre and suspension compliance
    # terms of the discrete model at round-off level only.
    a, b = 2.6, 3.0
    (direction,) = unobservable_directions(_system(vehicles.two_axle(), ["body"]))
    assert set(direction.inputs) == {"contact0_acceleration", "contact1_acceleration"}
    assert direction.inputs["contact1_acceleration"] == 1.0
    assert direction.inputs["contact0_acceleration"] == pytest.approx(-a / b, rel=1e-6)


def test_the_pitch_accelerometer_misses_equal_heave_of_both_wheels():
    (direction,) = unobservable_directions(_system(vehicles.two_axle(), ["pitch"]))
    values = sorted(direction.inputs.values())
    assert values == pytest.approx([1.0, 1.0], rel=1e-6)


def test_the_direction_matches_the_null_space_of_the_pbh_matrix():
    # Independent computation: the null space of [A^a - I; G^a] (PBH at z = 1) by SciPy's SVD, for a
    # sensor set whose only defect is a constant input combination.
    system = _system(vehicles.three_axle(), ["body"], ["suspension0"])
    (direction,) = unobservable_directions(system)
    A_a, G_a = augmented_system(system)
    null = scipy.linalg.null_space(np.vstack([A_a - np.eye(A_a.shape[0]), G_a]), rcond=1e-9)
    assert null.shape[1] == 1
    expected = null[-3:, 0] / null[-3:, 0][np.argmax(np.abs(null[-3:, 0]))]
    ours = np.array([direction.inputs.get(f"contact{i}_acceleration", 0.0) for i in range(3)])
    # coefficients below 1e-2 are left out of the message: compare the ones kept
    kept = np.abs(expected) > 1e-2
    np.testing.assert_allclose(ours[kept], expected[kept], rtol=1e-6)


@pytest.mark.parametrize("preset, accelerations, elongations", [
    ("two_axle", ["body"], []),
    ("three_axle", ["body", "pitch", "axle0", "axle1", "axle2"], []),
])
def test_every_suggested_sensor_makes_the_system_observable_and_no_other_does(preset, accelerations, elongations):
    # The suggestions select rows of one model with every sensor; here each candidate gets a model
    # built with the sensors themselves.
    vehicle = getattr(vehicles, preset)()
    fixes = observing_sensor_sets(vehicle, 1e-3, accelerations=accelerations, elongations=elongations)
    assert fixes and all(len(fix) == 1 for fix in fixes)
    suggested = {fix[0] for fix in fixes}
    for dof in vehicle.dof_names:
        if dof not in accelerations:
            report = observability(_system(vehicle, accelerations + [dof], elongations))
            assert report.observable == (f"{dof}_acceleration" in suggested)
    for suspension in vehicle.suspension_names:
        report = observability(_system(vehicle, accelerations, elongations + [suspension]))
        assert report.observable == (f"{suspension}_elongation" in suggested)


# --------------------------------------------------------------------------- settings that cannot finish

@pytest.mark.parametrize("overrides, limit", [
    (["estimator.method=mhe", "estimator.horizon=1000000000"], "limit of 250 samples"),
    (["estimator.method='gplfm-smoother'", "estimator.search_samples=1000000000000",
      "estimator.length_scale='auto'"], "limit of 1000000 samples"),
])
def test_settings_that_cannot_finish_are_refused_before_simulating(no_work, overrides, limit):
    scenario = load_scenario("paper-two-axle", ["estimator={}"] + overrides)
    with pytest.raises(ParameterError, match=limit):
        run_estimation(scenario)


def test_qrqp_is_not_a_solver_choice():
    with pytest.raises(ValueError, match="estimator.solver must be 'active-set' or 'hpipm' or 'qpoases' or 'osqp'"):
        load_scenario("paper-two-axle", ["estimator={}", "estimator.method=mhe", "estimator.solver=qrqp"])


def test_an_unstable_inversion_is_an_error_naming_the_pole():
    # The FOH model of the sprung mass has an invariant zero outside the unit circle (z = -1.18):
    # the joint input-state filter's estimate grows like 1.18^k and overflows.
    system = _system(vehicles.sprung_mass(), ["body"], method="foh")
    rng = np.random.default_rng(5)
    y = rng.normal(size=(6000, 1))
    with pytest.raises(ValueError, match=r"jis diverged.*pole outside the unit circle \(z = -1\.1"):
        estimate(system, y, method="jis", measurement_variance=1e-2)


def test_an_estimate_that_is_not_finite_is_a_divergence_error():
    from types import SimpleNamespace

    from vbitools.pipeline.estimate import _check_finite

    estimate_values = np.zeros((4, 2))
    estimate_values[2, 1] = np.inf
    with pytest.raises(DivergenceError, match=r"'akf' diverged.*t = 0.002 s \(sample 2\)"):
        _check_finite(SimpleNamespace(input_estimate=estimate_values), "akf", np.arange(4) * 1e-3)


def test_a_bounded_batch_problem_beyond_the_active_set_limit_is_refused():
    # horizon = 'full' with bounds is one problem over the record; beyond MAX_ACTIVE_SET_BATCH samples
    # the active-set method's time grows steeply (24 s at 400 samples), so it is refused at once
    # and a moving horizon is suggested; unbounded batch problems (a smoother) stay allowed.
    from vbitools.estimation.mhe import MAX_ACTIVE_SET_BATCH, check_cost

    check_cost("full", "active-set", bounded=True, n_time=MAX_ACTIVE_SET_BATCH, n_states=10)
    check_cost("full", "active-set", bounded=False, n_time=100 * MAX_ACTIVE_SET_BATCH, n_states=10)
    with pytest.raises(ParameterError, match=f"limit of {MAX_ACTIVE_SET_BATCH} samples.*moving horizon"):
        check_cost("full", "active-set", bounded=True, n_time=MAX_ACTIVE_SET_BATCH + 1, n_states=10)
