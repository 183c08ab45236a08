"""The defaults of a scenario that states only the experiment: they fit recordings on every vehicle.

A scenario without ``run.substeps``, ``model.discretization`` and ``[estimator]`` integrates its
crossing at 0.1 ms (10 substeps at the 1 ms sampling step, a finer world than any discrete model,
as a recording is), models the vehicle with the first-order hold and estimates with the latent force
smoother, Q_x = 0. Checked on every vehicle preset that carries sensors (the moving force has no
vehicle DOF, nothing to measure), with a 1 s lead-in before the bridge (the articulated truck's
trailer states are the slowest to settle), noise-free: the paper's accuracy target is 3 % per wheel,
the bound here 5 % (measured 0.7-1.5 %; the bound leaves room for other BLAS builds and CPUs).
"""

from __future__ import annotations

import numpy as np
import pytest

from vbitools.pipeline.scenario import load_scenario
from vbitools.physics.vehicles import PRESETS
from vbitools.pipeline.estimate import ERROR_START, run_estimation

#: Presets with vehicle DOFs (sensors); the moving force has none.
MEASURED_PRESETS = tuple(name for name in PRESETS if PRESETS[name]().n_dofs > 0)


def _scenario(preset: str):
    vehicle = PRESETS[preset]()
    # The paper's bridge and road; a short record: 1 s lead-in (the estimators' start-up, not scored),
    # the crossing, no tail.
    return load_scenario({
        "name": f"defaults-{preset}",
        "bridge": {"length": 30.0, "mass_per_length": 36000.0, "flexural_rigidity": 205e9},
        "vehicle": {"model": preset},
        "road": {"profile": "iso8608", "class": "A", "seed": 1},
        "run": {"speed": 20.0, "time_step": 1e-3, "entry_time": 1.0, "tail_time": 0.0},
        "sensors": {"accelerations": list(vehicle.dof_names), "elongations": list(vehicle.suspension_names)},
    })


@pytest.fixture(scope="module")
def outcomes():
    """One default run per preset, shared by the tests below."""
    return {preset: run_estimation(_scenario(preset)) for preset in MEASURED_PRESETS}


def test_a_scenario_that_states_only_the_experiment_gets_the_recordings_defaults():
    scenario = _scenario("two-axle")
    assert scenario["run"]["substeps"] == 10          # ceil(1 ms / 0.1 ms)
    assert scenario.run_settings().integration_step == pytest.approx(1e-4, rel=1e-12)
    assert scenario["model"]["discretization"] == "foh"
    assert scenario["estimator"]["method"] == "gplfm-smoother" and scenario["estimator"]["state_variance"] == 0.0
    # another sampling step keeps the integration step at 0.1 ms or below
    assert load_scenario({**scenario.to_dict(), "run": {**scenario["run"], "time_step": 2.5e-3}})["run"][
        "substeps"] == 10      # given: kept
    run = {key: value for key, value in scenario["run"].items() if key != "substeps"}
    assert load_scenario({**scenario.to_dict(), "run": {**run, "time_step": 2.5e-3}})["run"]["substeps"] == 25
    # the paper scenarios keep the paper's own settings
    for name in ("paper-sprung-mass", "paper-two-axle"):
        paper = load_scenario(name)
        assert paper["run"]["substeps"] == 1 and paper["model"]["discretization"] == "tustin"
        assert paper["estimator"]["method"] == "akf" and paper["estimator"]["state_variance"] == 4e-11


@pytest.mark.parametrize("preset", MEASURED_PRESETS)
def test_every_preset_within_5_percent_per_wheel_with_the_defaults(outcomes, preset):
    metrics = outcomes[preset].metrics
    assert metrics["discretization"] == "foh" and metrics["method"] == "gplfm-smoother"
    assert len(metrics["relative_rms_error"]) == PRESETS[preset]().n_axles
    assert max(metrics["relative_rms_error"]) <= 0.05, metrics["relative_rms_error"]


def test_the_posterior_std_covers_the_error_on_the_articulated_truck(outcomes):
    # The smoother's own input std must not claim more accuracy than it has: per wheel the RMS error
    # over the scored window is at most the RMS of the posterior std (a ratio of 1 is the limit by
    # definition; measured 0.33-0.50).
    outcome = outcomes["tractor-semitrailer"]
    simulation, result = outcome.simulation, outcome.result
    window = simulation.time >= simulation.time[0] + ERROR_START
    error = result.input_estimate[window] - simulation.contact_acceleration[window]
    ratio = np.sqrt(np.mean(error ** 2, axis=0)) / np.sqrt(np.mean(result.input_std[window] ** 2, axis=0))
    assert ratio.shape == (5,) and np.all(ratio <= 1.0), ratio


def _two_axle_system(method: str = "foh"):
    from vbitools.modelling.contact_point import contact_point_model, discretize

    vehicle = PRESETS["two-axle"]()
    model = contact_point_model(vehicle, accelerations=vehicle.dof_names, elongations=vehicle.suspension_names)
    return discretize(model.continuous, 1e-3, method=method)


def test_state_variance_scale_is_the_covariance_white_unit_inputs_build_from_rest():
    import scipy.linalg

    from vbitools.estimation.process_noise import relative_state_variance, state_variance_scale

    system = _two_axle_system()
    A, B = np.asarray(system.A), np.asarray(system.B)
    # N samples: the explicit sum of A^k B B^T A^kT (the doubling adds the same terms in another order)
    total, power = np.zeros_like(A), np.eye(A.shape[0])
    for _ in range(37):
        total += power @ B @ B.T @ power.T
        power = A @ power
    np.testing.assert_allclose(state_variance_scale(system, horizon=0.037), np.diag(total), rtol=1e-10)
    # a horizon far beyond the slowest time constant: the stationary (Lyapunov) variance
    stationary = np.diag(scipy.linalg.solve_discrete_lyapunov(A, B @ B.T))
    np.testing.assert_allclose(state_variance_scale(system, horizon=200.0), stationary, rtol=1e-8)
    np.testing.assert_allclose(relative_state_variance(system, 1e-4), 1e-4 * state_variance_scale(system),
                               rtol=1e-15)
    # tuple systems need the step; nonsense is refused, naming the value
    with pytest.raises(ValueError, match="time_step"):
        state_variance_scale((A, B))
    with pytest.raises(ValueError, match="non-negative"):
        relative_state_variance(system, -1.0)


def test_state_variance_scale_is_finite_for_the_articulated_trucks_double_integrators():
    # Two of the tractor-semitrailer's states are double integrators of the contact accelerations (no
    # stationary variance): over the horizon they get the variance they reach, finite and positive.
    from vbitools.estimation.process_noise import state_variance_scale
    from vbitools.modelling.contact_point import contact_point_model, discretize

    vehicle = PRESETS["tractor-semitrailer"]()
    model = contact_point_model(vehicle, accelerations=vehicle.dof_names, elongations=vehicle.suspension_names)
    system = discretize(model.continuous, 1e-3, method="foh")
    assert np.max(np.abs(np.linalg.eigvals(np.asarray(system.A)))) == pytest.approx(1.0, abs=1e-9)
    one, two = state_variance_scale(system, horizon=1.0), state_variance_scale(system, horizon=2.0)
    assert np.all(np.isfinite(one)) and np.all(one > 0)
    # a double integrator's displacement variance grows as the horizon cubed: the largest grows ~8 times
    assert 6.0 < np.max(two / one) < 8.5
