"""Tests of the moving-horizon estimator (vbitools.estimation.mhe) and the estimator registry contract.

References are independent computations: the recursive augmented Kalman
filter and the Rauch-Tung-Striebel smoother solve the same linear-Gaussian
problem by recursions instead of a quadratic programme, and two different QP
solvers (ProxQP and the ADMM solver OSQP) must agree on the
bounded problem.
"""

from __future__ import annotations

import subprocess
import sys
import warnings

import numpy as np
import pytest
from scipy.signal import dlsim

from vbitools.modelling import contact_point as contact_model
from vbitools.physics import vehicles
from vbitools.estimation import Crossing, EstimationResult, estimate, estimator_names, get_estimator, mhe
from vbitools.estimation.akf import kalman_setup
from vbitools.estimation.kalman import kalman_filter

DT = 1e-3  # s
SETTINGS = dict(input_variance=1.0, state_variance=0.0, measurement_variance=1e-4)


@pytest.fixture(scope="module")
def sprung_record():
    """Sprung mass (paper §4.1) with a random-walk input and white noise, 1,500 samples."""
    vehicle = vehicles.sprung_mass()
    system = contact_model.discretize(contact_model.contact_point_model(vehicle, accelerations=vehicle.dof_names), DT)
    rng = np.random.default_rng(7)
    inputs = np.cumsum(rng.normal(scale=1.0, size=(1500, 1)), axis=0)
    _, outputs, _ = dlsim((system.A, system.B, system.C, system.D, system.dt), inputs)
    return system, outputs + rng.normal(scale=1e-2, size=outputs.shape), inputs


def relative(a, b) -> float:
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / np.max(np.abs(b)))


def test_unconstrained_mhe_equals_the_akf(sprung_record):
    # Kalman-consistent arrival cost: the last point of every window is the filter's x_{T|T}.
    system, y, _ = sprung_record
    akf = estimate(system, y, method="akf", **SETTINGS)
    mhe = estimate(system, y, method="mhe", horizon=20, **SETTINGS)
    assert relative(mhe.input_estimate, akf.input_estimate) < 1e-6
    assert relative(mhe.states, akf.states) < 1e-6
    assert mhe.details["mhe"].constrained_windows == 0
    assert mhe.log_likelihood == pytest.approx(akf.log_likelihood, rel=1e-12)


def test_full_horizon_equals_the_smoother(sprung_record):
    system, y, _ = sprung_record
    aks = estimate(system, y, method="aks", **SETTINGS)
    batch = estimate(system, y, method="mhe", horizon="full", **SETTINGS)
    assert relative(batch.input_estimate, aks.input_estimate) < 1e-6
    assert batch.details["mhe"].windows == 1


def test_missing_samples_are_skipped_as_in_the_akf(sprung_record):
    system, y, _ = sprung_record
    y = y[:800].copy()
    rng = np.random.default_rng(3)
    y[rng.random(y.shape[0]) < 0.02, 0] = np.nan
    akf = estimate(system, y, method="akf", **SETTINGS)
    mhe = estimate(system, y, method="mhe", horizon=10, **SETTINGS)
    assert relative(mhe.input_estimate, akf.input_estimate) < 1e-6


def test_bounds_are_respected(sprung_record):
    system, y, _ = sprung_record
    free = estimate(system, y, method="mhe", horizon=10, **SETTINGS).input_estimate
    lo, hi = np.quantile(free, [0.2, 0.8])  # active for 40 % of the samples
    bounded = estimate(system, y, method="mhe", horizon=10, input_bounds=[lo, hi], **SETTINGS)
    assert np.all(bounded.input_estimate >= lo) and np.all(bounded.input_estimate <= hi)
    assert bounded.details["mhe"].constrained_windows > 0
    assert np.isnan(bounded.log_likelihood)  # no Gaussian likelihood once a bound is active


def test_dense_path_of_a_stationary_window_shape_equals_the_sparse_solves(sprung_record, monkeypatch):
    # From a window shape's second bounded window on, the moving horizon solves the window by
    # products with the refined columns the active-set method keeps, without sparse solves or the
    # window's other states (_WindowSolver.solve_last). The window log switches it off, so a run
    # with the log is the sparse path (unconstrained minimiser and answer from the KKT factors) on
    # the same windows. Both are accurate to about 1e-13 relative on this record (measured
    # difference 1e-13, the arrival means feeding each difference on); 1e-9 leaves room.
    system, y, _ = sprung_record
    y = y[:400]
    free = estimate(system, y, method="mhe", horizon=10, **SETTINGS).input_estimate
    lo, hi = np.quantile(free, [0.2, 0.8])
    setup = kalman_setup(system, y, **SETTINGS)
    forward = kalman_filter(setup.model, setup.measurements, x0=setup.x0, P0=setup.P0)
    lower, upper = mhe._bounds(setup.model, [lo, hi], None)
    dense = mhe._WindowSolver(setup, lower, upper, "active-set")
    x_dense = mhe._sliding(dense, setup, forward, 10)
    monkeypatch.setattr(mhe, "_window_log", [])
    sparse = mhe._WindowSolver(setup, lower, upper, "active-set")
    x_sparse = mhe._sliding(sparse, setup, forward, 10)
    assert sparse.dense_windows == 0 and dense.dense_windows > 0.8 * dense.constrained
    assert dense.constrained == sparse.constrained > 100
    assert relative(x_dense, x_sparse) < 1e-9
    assert dense.objective == pytest.approx(sparse.objective, rel=1e-9)


def test_bounds_that_are_never_active_change_nothing(sprung_record):
    system, y, _ = sprung_record
    free = estimate(system, y, method="mhe", horizon=10, **SETTINGS)
    wide = 10.0 * float(np.max(np.abs(free.input_estimate)))
    bounded = estimate(system, y, method="mhe", horizon=10, input_bounds=[-wide, wide], **SETTINGS)
    assert bounded.details["mhe"].constrained_windows == 0
    np.testing.assert_array_equal(bounded.input_estimate, free.input_estimate)


def test_three_qp_solvers_agree_on_the_bounded_batch_problem(sprung_record):
    # The default active-set method on the window's KKT factors against two CasADi solvers on the
    # stage-wise batch QP: HPIPM (interior point for optimal-control QPs) and OSQP (ADMM, polished,
    # tolerances 1e-10), independent checks of the bounded optimum. The problem is ill-conditioned
    # (Hessian entries from 1 to 1e12). HPIPM reaches the active-set minimiser to 4e-14 and the
    # objective to 1e-16 relative (measured): tolerances 1e-9 and 1e-12. OSQP's ADMM stops at its
    # tolerance: objective to 6e-13 (tolerance 1e-9), states to 2e-4 relative (measured; the
    # directions the cost hardly sees are poorly determined), tolerance 1e-2.
    system, y, _ = sprung_record
    y = y[:150]
    free = estimate(system, y, method="mhe", horizon="full", **SETTINGS).input_estimate
    lo, hi = np.quantile(free, [0.1, 0.9])
    results = {solver: estimate(system, y, method="mhe", horizon="full", input_bounds=[lo, hi], solver=solver,
                                **SETTINGS) for solver in ("active-set", "hpipm", "osqp")}
    objectives = {solver: result.details["mhe"].objective for solver, result in results.items()}
    assert objectives["hpipm"] == pytest.approx(objectives["active-set"], rel=1e-12)
    assert objectives["osqp"] == pytest.approx(objectives["active-set"], rel=1e-9)
    states = {solver: np.column_stack([result.states, result.input_estimate]) for solver, result in results.items()}
    assert relative(states["hpipm"], states["active-set"]) < 1e-9
    assert relative(states["osqp"], states["active-set"]) < 1e-2
    for result in results.values():
        assert np.all(result.input_estimate >= lo) and np.all(result.input_estimate <= hi)
        assert result.details["mhe"].solvers_run == (result.details["mhe"].solver,)
    # The bounds bind: the bounded batch solution is not the clipped smoother, and costs more.
    estimate_ = results["active-set"].input_estimate
    assert relative(np.clip(free, lo, hi), estimate_) > 1e-3
    unbounded = estimate(system, y, method="mhe", horizon="full", **SETTINGS).details["mhe"].objective
    assert unbounded < objectives["active-set"]


def _window_qp(system, y, lower_per_sample, upper_per_sample):
    """The batch window QP of the record (vbitools.estimation.mhe.window_problem) and its variable bounds."""
    from vbitools.estimation.akf import kalman_setup
    from vbitools.estimation.mhe import window_problem

    setup = kalman_setup(system, y, **SETTINGS)
    prior_mean = np.zeros(setup.model.n_augmented)
    H, g, A_eq, b, x_slice = window_problem(setup, 0, y.shape[0] - 1, prior_mean, setup.P0)
    n = setup.model.n_augmented
    lower, upper = np.full(H.shape[0], -np.inf), np.full(H.shape[0], np.inf)
    lower[x_slice] = np.tile(lower_per_sample, y.shape[0])
    upper[x_slice] = np.tile(upper_per_sample, y.shape[0])
    return H, g, A_eq, b, x_slice, lower, upper


def _dense_kkt_solution(H, g, A_eq, b, active, values):
    """Minimiser with the variables ``active`` fixed at ``values``, and the gradient H z + g + A^T lambda there.

    The KKT system assembled densely and solved by scipy.linalg.solve with one refinement step
    (the system the previous active-set method solved by sparse LU).
    """
    import scipy.linalg

    fixed = np.zeros((active.size, H.shape[0]))
    fixed[np.arange(active.size), active] = 1.0
    n_eq = A_eq.shape[0]
    kkt = np.block([[H.toarray(), A_eq.T.toarray(), fixed.T],
                    [A_eq.toarray(), np.zeros((n_eq, n_eq + active.size))],
                    [fixed, np.zeros((active.size, n_eq + active.size))]])
    rhs = np.r_[-g, b, values]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", scipy.linalg.LinAlgWarning)   # unscaled: rcond ~ 1e-19, refined below
        solution = scipy.linalg.solve(kkt, rhs)
        solution += scipy.linalg.solve(kkt, rhs - kkt @ solution)
    return solution[:H.shape[0]], -solution[H.shape[0] + n_eq:]


def _qpoases_solution(H, g, A_eq, b, lower, upper):
    import casadi

    from vbitools.estimation.qp import to_dm as _to_dm

    qpoases = casadi.conic("window", "qpoases", {"h": _to_dm(H).sparsity(), "a": _to_dm(A_eq).sparsity()},
                           {"printLevel": "none", "sparse": True})
    z = np.asarray(qpoases(h=_to_dm(H), g=g, a=_to_dm(A_eq), lba=b, uba=b, lbx=lower, ubx=upper)["x"]).ravel()
    assert qpoases.stats()["success"]
    return z


@pytest.mark.parametrize("quantile", [0.1, 0.3])
def test_bounded_window_equals_qpoases_and_the_kkt_system_of_its_active_set(sprung_record, quantile):
    # The default solver of a bounded window (active-set iterations through a Schur complement on
    # the unconstrained KKT factors) against two independent answers on an 80-sample batch window:
    # 1. qpOASES (CasADi), an exact active-set QP solver: same objective and minimiser;
    # 2. the KKT system with the active bounds as equalities, assembled densely and solved by
    #    scipy.linalg.solve (the system the previous active-set method solved, by sparse LU): same
    #    minimiser, and its bound multipliers have the signs that make the active set optimal.
    # Bounds at the 10/90 % quantiles fix 23 of the 80 inputs, at 30/70 % 59 of 80: the two ways
    # the Schur system is solved (its own Cholesky factor; the precision of all bounded variables
    # with the few free ones eliminated).
    system, y, _ = sprung_record
    y = y[:80]
    free = estimate(system, y, method="mhe", horizon="full", **SETTINGS).input_estimate
    lo, hi = np.quantile(free, [quantile, 1.0 - quantile])
    ours = estimate(system, y, method="mhe", horizon="full", input_bounds=[lo, hi], **SETTINGS)
    x_ours = np.column_stack([ours.states, ours.input_estimate])
    at_lower, at_upper = ours.input_estimate[:, 0] == lo, ours.input_estimate[:, 0] == hi
    n_active = int(np.count_nonzero(at_lower | at_upper))
    assert (n_active > 40) == (quantile == 0.3) and n_active >= 10
    n = x_ours.shape[1]
    H, g, A_eq, b, x_slice, lower, upper = _window_qp(system, y, np.r_[np.full(n - 1, -np.inf), lo],
                                                      np.r_[np.full(n - 1, np.inf), hi])

    # 1. qpOASES stops at its own KKT tolerance: the objective agrees to 1e-13 and the minimiser
    #    to 5e-11 relative (measured); 1e-10 and 1e-8 leave room for other platforms.
    z = _qpoases_solution(H, g, A_eq, b, lower, upper)
    objective = 0.5 * z @ (H @ z) + g @ z
    assert ours.details["mhe"].objective == pytest.approx(objective, rel=1e-10)
    assert relative(x_ours, z[x_slice].reshape(-1, n)) < 1e-8

    # 2. The KKT system of our active set. Both are direct solves of one linear system (one step of
    #    refinement each); they agree to 1e-14 relative (measured), the tolerance is 1e-10.
    inputs = np.flatnonzero(np.isfinite(lower))
    z_kkt, gradient = _dense_kkt_solution(H, g, A_eq, b, np.r_[inputs[at_lower], inputs[at_upper]],
                                          np.r_[np.full(np.count_nonzero(at_lower), lo),
                                                np.full(np.count_nonzero(at_upper), hi)])
    assert relative(x_ours, z_kkt[x_slice].reshape(-1, n)) < 1e-10
    # Optimality of the set: gradient H z + g + A^T lambda points into the box (> 0 at a lower
    # bound, < 0 at an upper one); the free inputs meet the bounds.
    lower_count = np.count_nonzero(at_lower)
    assert np.all(gradient[:lower_count] > 0) and np.all(gradient[lower_count:] < 0)
    free_inputs = z_kkt[inputs][~(at_lower | at_upper)]
    assert np.all((free_inputs > lo) & (free_inputs < hi))


def test_state_bounds_give_the_qp_optimum(sprung_record):
    # Bounds on the vehicle states (suspension displacement and velocity at their 10/90 % quantiles;
    # the previous active-set method stopped here with "Factor is exactly singular"). qpOASES fails
    # on this window, so the reference is the dense KKT system of the active bounds, as above: same
    # minimiser (tolerance 1e-10, as above), and multipliers that make the set optimal.
    system, y, _ = sprung_record
    y = y[:80]
    free = estimate(system, y, method="mhe", horizon="full", **SETTINGS)
    state_bounds = np.quantile(free.states, [0.1, 0.9], axis=0).T
    ours = estimate(system, y, method="mhe", horizon="full", state_bounds=state_bounds.tolist(), **SETTINGS)
    x_ours = np.column_stack([ours.states, ours.input_estimate])
    H, g, A_eq, b, x_slice, lower, upper = _window_qp(system, y, np.r_[state_bounds[:, 0], -np.inf],
                                                      np.r_[state_bounds[:, 1], np.inf])
    z_ours = np.zeros(H.shape[0])
    z_ours[x_slice] = x_ours.ravel()
    at_lower, at_upper = z_ours == lower, z_ours == upper
    assert np.count_nonzero(at_lower | at_upper) >= 10
    z_kkt, gradient = _dense_kkt_solution(H, g, A_eq, b, np.r_[np.flatnonzero(at_lower), np.flatnonzero(at_upper)],
                                          np.r_[lower[at_lower], upper[at_upper]])
    assert relative(x_ours, z_kkt[x_slice].reshape(y.shape[0], -1)) < 1e-10
    lower_count = np.count_nonzero(at_lower)
    assert np.all(gradient[:lower_count] > 0) and np.all(gradient[lower_count:] < 0)
    free_states = ~(at_lower | at_upper) & np.isfinite(lower)
    assert np.all((z_kkt[free_states] > lower[free_states]) & (z_kkt[free_states] < upper[free_states]))


def test_qrqp_is_refused_with_the_solvers_offered(sprung_record):
    # CasADi's qrqp reports "success" on ill-conditioned MHE windows with the bounds violated; it is
    # not offered, and asking for it is one clear error naming the setting and the solvers offered.
    system, y, _ = sprung_record
    with pytest.raises(ValueError, match="estimator.solver must be 'active-set' or 'hpipm' or 'qpoases' or 'osqp'") as caught:
        estimate(system, y[:50], method="mhe", input_bounds=[-1.0, 1.0], solver="qrqp", **SETTINGS)
    assert "qrqp" in str(caught.value) and "a number" not in str(caught.value)


@pytest.mark.parametrize("samples, settings, limit", [
    (150, dict(horizon=1_000_000_000), "limit of 250 samples"),
    (150, dict(horizon=10, input_bounds=[-1.0, 1.0], solver="osqp"), "limit of 50"),
    # 400 samples x 3 augmented states of the sprung mass: 1,200 > 1,000
    (400, dict(horizon="full", input_bounds=[-1.0, 1.0], solver="osqp"), "limit of 1000"),
])
def test_settings_that_cannot_finish_are_refused_with_the_limit(sprung_record, samples, settings, limit):
    # Refused before any window is solved (150 samples are 3 x the CasADi window limit).
    system, y, _ = sprung_record
    from vbitools.errors import ParameterError

    with pytest.raises(ParameterError, match=limit):
        estimate(system, y[:samples], method="mhe", **SETTINGS, **settings)


@pytest.mark.parametrize("settings, field", [
    (dict(horizon=0), "horizon"),
    (dict(horizon="long"), "horizon"),
    (dict(input_bounds=[[0.0, 1.0], [0.0, 1.0]]), "input_bounds"),
    (dict(input_bounds=[1.0, -1.0]), "input_bounds"),
    (dict(state_bounds=[0.0, 1.0]), "state_bounds"),
    (dict(solver="cplex"), "solver"),
])
def test_bad_mhe_settings_name_the_field(sprung_record, settings, field):
    system, y, _ = sprung_record
    with pytest.raises(ValueError, match=field):
        estimate(system, y[:50], method="mhe", **SETTINGS, **settings)


def test_paper_two_axle_with_noise_mhe_is_as_good_as_the_akf():
    # Issue requirement: with 2 % sensor noise, MHE error <= 1.2 x AKF error + 0.01.
    from vbitools.pipeline.scenario import load_scenario
    from vbitools.pipeline.estimate import prepare_estimation, solve_estimation

    problem = prepare_estimation(load_scenario("paper-two-axle", [
        "sensors.noise=0.02", "estimator.input_variance=1e3", "estimator.method=mhe"]))
    akf = solve_estimation(problem, "akf").metrics["relative_rms_error"]
    mhe = solve_estimation(problem, "mhe").metrics["relative_rms_error"]
    assert all(np.isfinite(mhe))
    assert max(mhe) <= 1.2 * max(akf) + 0.01


@pytest.mark.slow   # a new interpreter; test_project's import check covers vbitools.cli and vbitools.estimation
def test_import_of_the_cli_does_not_import_casadi():
    code = "import sys, vbitools.cli, vbitools.estimation; print('casadi' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


# --------------------------------------------------------------------------- registry contract

@pytest.fixture(scope="module")
def two_axle_record():
    """Paper two-axle truck, all sensors, 600 samples of a random-walk input, a few NaN samples."""
    vehicle = vehicles.two_axle()
    continuous = contact_model.contact_point_model(vehicle, accelerations=vehicle.dof_names,
                                                   elongations=vehicle.suspension_names)
    system = contact_model.discretize(continuous, DT)
    rng = np.random.default_rng(11)
    inputs = np.cumsum(rng.normal(scale=0.5, size=(600, 2)), axis=0)
    _, outputs, _ = dlsim((system.A, system.B, system.C, system.D, system.dt), inputs)
    std = 1e-3 * np.std(outputs, axis=0)
    y = outputs + rng.normal(size=outputs.shape) * std
    y[[150, 151, 400], 0] = np.nan      # one channel missing
    y[300, :] = np.nan                  # a whole sample missing
    crossing = Crossing(speed=20.0, axle_offsets=vehicle.axle_offsets)
    return system, y, std, crossing, inputs


@pytest.mark.filterwarnings("ignore:jis. the filter has:UserWarning")
@pytest.mark.parametrize("name", estimator_names())
def test_every_registered_estimator_keeps_the_contract(two_axle_record, name):
    system, y, std, crossing, inputs = two_axle_record
    estimator = get_estimator(name)
    assert estimator.summary and estimator.function.__doc__
    offered = {"input_variance": 0.25, "measurement_std": std}
    settings = {key: value for key, value in offered.items() if key in estimator.settings}
    time = np.arange(y.shape[0]) * DT
    result = estimate(system, y, method=name, time=time, crossing=crossing, **settings)
    assert isinstance(result, EstimationResult)
    assert result.method == name
    n_time = y.shape[0]
    assert result.input_estimate.shape == (n_time, 2) and result.input_std.shape == (n_time, 2)
    assert result.states.shape == (n_time, system.nstates)
    assert result.innovations.shape == y.shape
    assert result.input_names == ("contact0_acceleration", "contact1_acceleration")
    assert np.all(np.isfinite(result.input_estimate))        # NaN samples are skipped, not propagated
    np.testing.assert_array_equal(result.time, time)
    assert result.run_time > 0
    assert isinstance(result.log_likelihood, float)           # NaN allowed where not defined
    # The estimate follows the true input (a random walk): correlation after a start-up of 0.1 s.
    # Not for the joint input-state estimators: without an input model they invert the Tustin model,
    # whose zeros at z = -1 leave an undamped Nyquist error (tests/test_estimator_family.py checks
    # them where their conditions hold; docs/estimation.md).
    # ("residual" ties the rear wheel to the front wheel's input 0.28 s earlier; in the record's first
    # 0.28 s the rear input is a free segment, weakly determined at the record start -- docs/analysis.md
    # -- so its start-up is 0.1 s + 0.28 s.)
    start = 100 + (280 if name == "residual" else 0)
    for wheel in range(2 if name not in ("jis", "jis-smoother") else 0):
        assert np.corrcoef(result.input_estimate[start:, wheel], inputs[start:, wheel])[0, 1] > 0.9
    with pytest.raises(ValueError, match="not a setting"):
        estimate(system, y, method=name, crossing=crossing, no_such_setting=1.0, **settings)
