"""Tests of vbitools.estimation: AKF (Eqs. 30-35), steady-state AKF, RTS smoother, tuning.

Every reference is an independent computation: a closed form (scalar
Riccati equation, harmonic base excitation), a batch least-squares / Gaussian
computation of the same linear-Gaussian problem, a plain per-sample loop, or
filterpy (peer code).
"""

from __future__ import annotations

import control
import warnings

import numpy as np
import pytest
import scipy.linalg
import scipy.stats
from scipy.signal import dlsim

from vbitools.modelling import contact_point as contact_model
from vbitools.physics import vehicles
from vbitools.estimation import (
    EstimationResult,
    RingingWarning,
    augmented_model,
    detectability,
    estimate,
    filter_poles,
    kalman_filter,
    linear_recursion,
    predict,
    rts_smoother,
    steady_state,
    steady_state_filter,
    update,
    warn_if_ringing,
)
from vbitools.estimation.covariances import covariance_matrix, measurement_covariance_from_std

DT = 1e-3  # s


# --------------------------------------------------------------------------- helpers

@pytest.fixture(scope="module")
def two_axle_system():
    """Paper two-axle truck (Table 1), all 4 DOF accelerations + 2 elongations, Tustin at 1 kHz."""
    vehicle = vehicles.two_axle()
    continuous = contact_model.contact_point_model(vehicle, accelerations=vehicle.dof_names,
                                                   elongations=vehicle.suspension_names)
    return contact_model.discretize(continuous, DT)


def random_walk_data(sys_d, n_time, *, input_variance, noise_std, seed):
    """Simulate Eqs. (28)-(30) with Q_x = 0: random-walk inputs, white measurement noise."""
    rng = np.random.default_rng(seed)
    inputs = np.cumsum(rng.normal(scale=np.sqrt(input_variance), size=(n_time, sys_d.ninputs)), axis=0)
    _, outputs, _ = dlsim((sys_d.A, sys_d.B, sys_d.C, sys_d.D, sys_d.dt), inputs)
    return inputs, outputs + rng.normal(scale=noise_std, size=outputs.shape)


def scalar_random_walk(q, r):
    """No vehicle state; y_k = u_k + v_k with u a random walk: the textbook scalar filter."""
    return (np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.ones((1, 1)))


def reference_filter(model, y, x0, P0):
    """Plain loop over the public predict/update step functions (missing channels dropped by hand)."""
    x, P = np.array(x0, float), np.array(P0, float)
    filtered, predicted, P_filtered, P_next = [], [x], [], []
    for y_k in y:
        rows = np.flatnonzero(np.isfinite(y_k))
        x, P, _, _ = update(x, P, y_k[rows], model.C[rows], model.R[np.ix_(rows, rows)])
        filtered.append(x)
        P_filtered.append(P)
        x, P = predict(x, P, model.A, model.Q)
        predicted.append(x)
        P_next.append(P)
    return np.array(filtered), np.array(predicted), np.array(P_filtered), np.array(P_next)


def reference_smoother(model, filtered, predicted, P_filtered, P_next):
    """Plain-loop RTS (Rauch, Tung & Striebel 1965; Simon 2006 Eq. 9.87)."""
    N = filtered.shape[0]
    smoothed = filtered.copy()
    P_s = P_filtered[-1]
    variances = np.empty_like(filtered)
    variances[-1] = np.diag(P_s)
    for k in range(N - 2, -1, -1):
        C = P_filtered[k] @ model.A.T @ np.linalg.inv(P_next[k])
        smoothed[k] = filtered[k] + C @ (smoothed[k + 1] - predicted[k + 1])
        P_s = P_filtered[k] + C @ (P_s - P_next[k]) @ C.T
        variances[k] = np.diag(P_s)
    return smoothed, variances


# --------------------------------------------------------------------------- closed forms

def test_scalar_random_walk_steady_state_matches_riccati_closed_form():
    # Scalar DARE P = P - P^2/(P + r) + q  =>  P = (q + sqrt(q^2 + 4 q r)) / 2, K = P / (P + r)
    # (Simon 2006, Example 7.2); posterior covariance P r / (P + r).
    q, r = 0.3, 2.0
    model = augmented_model(scalar_random_walk(q, r), input_variance=q, measurement_variance=r)
    steady = steady_state(model)
    P = (q + np.sqrt(q**2 + 4 * q * r)) / 2
    assert steady.predicted_covariance[0, 0] == pytest.approx(P, rel=1e-12)
    assert steady.gain[0, 0] == pytest.approx(P / (P + r), rel=1e-12)
    assert steady.filtered_covariance[0, 0] == pytest.approx(P * r / (P + r), rel=1e-12)


def test_filter_pole_of_scalar_random_walk_is_one_minus_gain():
    # x_{k|k} = (1 - K) x_{k-1|k-1} + K y_k for A = G = 1, K from the closed form above:
    # one real pole 1 - K in (0, 1), far from -1, so no ringing warning.
    q, r = 0.3, 2.0
    model = augmented_model(scalar_random_walk(q, r), input_variance=q, measurement_variance=r)
    steady = steady_state(model)
    P = (q + np.sqrt(q**2 + 4 * q * r)) / 2
    np.testing.assert_allclose(filter_poles(model, steady), [1 - P / (P + r)], rtol=1e-12)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RingingWarning)
        assert warn_if_ringing(model, steady).size == 0


def test_ringing_warning_for_a_pole_next_to_minus_one():
    # x_{k+1} = u_k, y_k = x_k + u_k, i.e. y_k = u_k + u_{k-1} (the trapezoidal sum): transfer
    # 1 + 1/z with its zero at z = -1, so u_k = (-1)^k c leaves no trace in y. A large
    # Q_u/R drives a filter pole to -1. Warn when it is within RINGING_RADIUS, not otherwise.
    system = (np.array([[0.0]]), np.array([[1.0]]), np.array([[1.0]]), np.array([[1.0]]))
    for input_variance, expect in [(1e-4, False), (1e6, True)]:
        model = augmented_model(system, input_variance=input_variance, state_variance=1e-12,
                                measurement_variance=1.0, check=False)
        steady = steady_state(model)
        poles = filter_poles(model, steady)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            flagged = warn_if_ringing(model, steady)
        assert (flagged.size > 0) == expect, poles
        assert any(issubclass(w.category, RingingWarning) for w in caught) == expect


def test_steady_state_doubling_fallback_matches_closed_form(monkeypatch):
    # Force the DARE solver to fail: the doubled Riccati recursion must reach the same closed form.
    def failing(*args, **kwargs):
        raise np.linalg.LinAlgError("forced")

    monkeypatch.setattr(scipy.linalg, "solve_discrete_are", failing)
    q, r = 0.3, 2.0
    model = augmented_model(scalar_random_walk(q, r), input_variance=q, measurement_variance=r)
    steady = steady_state(model)
    assert steady.solver == "doubling"
    assert steady.predicted_covariance[0, 0] == pytest.approx((q + np.sqrt(q**2 + 4 * q * r)) / 2, rel=1e-11)


def test_time_varying_gain_converges_to_steady_state(two_axle_system):
    model = augmented_model(two_axle_system, input_variance=1.0, measurement_variance=1e-6)
    steady = steady_state(model)
    _, y = random_walk_data(two_axle_system, 3000, input_variance=1.0, noise_std=1e-3, seed=3)
    forward = kalman_filter(model, y, P0=np.eye(model.n_augmented), fast=False)
    # The Riccati recursion from any P0 > 0 converges to the stabilising DARE solution
    # (Simon 2006 §7.3); relative agreement to 1e-9 after 3000 steps.
    P_last = forward.next_predicted_covariances[-1]
    np.testing.assert_allclose(P_last, steady.predicted_covariance,
                               atol=1e-9 * np.max(np.abs(steady.predicted_covariance)))
    assert steady.solver == "dare"


def test_joseph_form_keeps_covariances_symmetric_positive_definite(two_axle_system):
    # Plain loop (no fast path) over 5000 samples from a diffuse start: every stored
    # covariance is exactly symmetric and positive definite (Cholesky succeeds; the
    # smallest eigenvalue is positive beyond eigvalsh's own round-off, 1e-14 of the largest).
    model = augmented_model(two_axle_system, input_variance=1.0, measurement_variance=1e-6)
    _, y = random_walk_data(two_axle_system, 5000, input_variance=1.0, noise_std=1e-3, seed=4)
    forward = kalman_filter(model, y, P0=np.eye(model.n_augmented), fast=False)
    for stack in (forward.filtered_covariances, forward.next_predicted_covariances):
        assert np.array_equal(stack, stack.transpose(0, 2, 1))
        np.linalg.cholesky(stack)  # raises LinAlgError unless every matrix is positive definite
        eigenvalues = np.linalg.eigvalsh(stack)
        assert np.all(eigenvalues[:, 0] > -1e-14 * eigenvalues[:, -1])


def _long_record_check(system, n_time, fast):
    model = augmented_model(system, input_variance=1.0, measurement_variance=1e-6)
    inputs, y = random_walk_data(system, n_time, input_variance=1.0, noise_std=1e-3, seed=5)
    forward = kalman_filter(model, y, P0=np.eye(model.n_augmented), fast=fast)
    for stack in (forward.filtered_covariances[-10:], forward.next_predicted_covariances[-10:]):
        assert np.array_equal(stack, stack.transpose(0, 2, 1))
        np.linalg.cholesky(stack)  # positive definite
    error = forward.filtered_states[:, model.n_states:] - inputs
    std = forward.filtered_std[:, model.n_states:]
    # No drift: the error stays consistent with the filter's own posterior std
    # (Gaussian: |e| > 5 sigma has probability 6e-7) and its RMS in the last
    # tenth of the record equals that of the second tenth to within 10 %.
    settled = slice(n_time // 10, None)
    assert np.mean(np.abs(error[settled]) > 5 * std[settled]) < 1e-5
    tenth = n_time // 10
    early = np.sqrt(np.mean(error[tenth:2 * tenth] ** 2))
    late = np.sqrt(np.mean(error[-tenth:] ** 2))
    assert late == pytest.approx(early, rel=0.1)


def test_long_record_no_drift(two_axle_system):
    # Default run: 2e5 samples through the fast path; the 1e6-sample versions are below.
    _long_record_check(two_axle_system, 200_000, fast=True)


@pytest.mark.slow
@pytest.mark.parametrize("fast", [True, False])
def test_million_sample_record_no_drift(two_axle_system, fast):
    _long_record_check(two_axle_system, 1_000_000, fast=fast)


# --------------------------------------------------------------------------- equivalence with references

def test_fast_path_equals_plain_loop_with_missing_pattern_changes(two_axle_system):
    # Q_x = 0: on the model's basis coordinates a Q_x of 1e-12 keeps a slow covariance direction
    # from converging (to 1e-13) before the first gap, and the test needs a converged stretch.
    model = augmented_model(two_axle_system, input_variance=0.5, state_variance=0.0,
                            measurement_variance=1e-6)
    _, y = random_walk_data(two_axle_system, 6000, input_variance=0.5, noise_std=1e-3, seed=6)
    y[2500:3200, 1] = np.nan          # a long gap in one channel: covariance re-converges
    y[4000, :] = np.nan               # one sample with no data at all
    y[4500:4503, [0, 4]] = np.nan     # a short two-channel gap
    # A transient start that is well scaled in every state (P0 = I is 1e9 times the
    # stationary variance of some modal states; the smoother's P_{0|N} then loses ~6
    # digits to cancellation in any implementation).
    P0 = 100.0 * steady_state(model).predicted_covariance
    x0 = np.zeros(model.n_augmented)
    fast = kalman_filter(model, y, x0=x0, P0=P0)
    filtered, predicted, P_filtered, P_next = reference_filter(model, y, x0, P0)
    assert np.all(fast.converged_at[:1] > 0)
    scale = np.max(np.abs(filtered), axis=0)
    # Equality up to round-off and the 1e-13 convergence tolerance: 1e-8 relative.
    np.testing.assert_array_less(np.max(np.abs(fast.filtered_states - filtered), axis=0), 1e-8 * scale)
    np.testing.assert_array_less(np.max(np.abs(fast.predicted_states - predicted), axis=0), 1e-8 * scale)
    np.testing.assert_allclose(fast.filtered_std, np.sqrt(np.diagonal(P_filtered, axis1=1, axis2=2)),
                               rtol=1e-8)
    slow = kalman_filter(model, y, x0=x0, P0=P0, fast=False)
    assert fast.log_likelihood == pytest.approx(slow.log_likelihood, rel=1e-10)

    smoothed = rts_smoother(model, fast)
    reference_states, reference_variances = reference_smoother(model, filtered, predicted, P_filtered, P_next)
    scale = np.max(np.abs(reference_states), axis=0)
    np.testing.assert_array_less(np.max(np.abs(smoothed.smoothed_states - reference_states), axis=0),
                                 1e-8 * scale)
    # 2e-7: the sample before the all-missing one (k = 3999) differs by 1.04e-7 on the basis coordinates.
    np.testing.assert_allclose(smoothed.smoothed_std, np.sqrt(reference_variances), rtol=2e-7)


def test_agrees_with_filterpy(two_axle_system):
    # Peer code: filterpy.kalman.KalmanFilter (Labbe), predict/update loop, Joseph-form update.
    from filterpy.kalman import KalmanFilter

    model = augmented_model(two_axle_system, input_variance=1.0, measurement_variance=1e-6)
    _, y = random_walk_data(two_axle_system, 2000, input_variance=1.0, noise_std=1e-3, seed=7)
    P0 = steady_state(model).predicted_covariance
    kf = KalmanFilter(dim_x=model.n_augmented, dim_z=model.n_outputs)
    kf.F, kf.H, kf.Q, kf.R = model.A.copy(), model.C.copy(), model.Q.copy(), model.R.copy()
    kf.x, kf.P = np.zeros((model.n_augmented, 1)), np.array(P0)
    reference = np.empty((y.shape[0], model.n_augmented))
    log_likelihood = 0.0
    for k, y_k in enumerate(y):
        kf.update(y_k)
        reference[k] = kf.x[:, 0]
        log_likelihood += kf.log_likelihood
        kf.predict()
    ours = estimate(two_axle_system, y, input_variance=1.0, measurement_variance=1e-6, P0=P0)
    scale = np.max(np.abs(reference), axis=0)
    np.testing.assert_array_less(np.max(np.abs(ours.augmented_states - reference), axis=0), 1e-8 * scale)
    assert ours.log_likelihood == pytest.approx(log_likelihood, rel=1e-8)


def test_smoother_equals_batch_generalised_least_squares():
    # The RTS mean is the posterior mean of all augmented states given all data:
    # minimise |x_0 - m0|^2_{P0^-1} + sum |x_{k+1} - A x_k|^2_{Q^-1} + sum |y_k - G x_k|^2_{R^-1}
    # (Rauch, Tung & Striebel 1965); solved here as one dense normal-equation system.
    a, b, g, j = 0.95, 0.1, 1.5, 0.4
    system = (np.array([[a]]), np.array([[b]]), np.array([[g]]), np.array([[j]]))
    model = augmented_model(system, input_variance=0.2, state_variance=0.05, measurement_variance=0.3)
    rng = np.random.default_rng(8)
    N = 60
    y = rng.normal(size=(N, 1))
    y[17, 0] = np.nan
    x0 = np.array([0.2, -0.1])
    P0 = np.array([[1.0, 0.2], [0.2, 2.0]])
    n = 2
    rows, weights, targets = [], [], []

    def add(block_columns, target, covariance):
        row = np.zeros((len(target), N * n))
        for column, matrix in block_columns:
            row[:, column * n:(column + 1) * n] = matrix
        rows.append(row)
        weights.append(np.linalg.inv(covariance))
        targets.append(target)

    add([(0, np.eye(n))], x0, P0)
    for k in range(N - 1):
        add([(k + 1, np.eye(n)), (k, -model.A)], np.zeros(n), model.Q)
    for k in range(N):
        if np.isfinite(y[k, 0]):
            add([(k, model.C)], y[k], model.R)
    H = np.vstack(rows)
    W = scipy.linalg.block_diag(*weights)
    information = H.T @ W @ H
    mean = np.linalg.solve(information, H.T @ W @ np.concatenate(targets)).reshape(N, n)
    variance = np.diag(np.linalg.inv(information)).reshape(N, n)

    result = estimate(system, y, method="aks", input_variance=0.2, state_variance=0.05,
                      measurement_variance=0.3, x0=x0, P0=P0)
    np.testing.assert_allclose(result.augmented_states, mean, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(np.hstack([result.state_std, result.input_std]) ** 2, variance, rtol=1e-8)


def test_log_likelihood_equals_stacked_multivariate_normal():
    # The innovation log-likelihood is the exact log-density of the stacked measurements
    # (Schweppe 1965; Simon 2006 §10.4). Independent: build mean and covariance of all y_k
    # from the augmented model and evaluate scipy.stats.multivariate_normal.
    system = (np.array([[0.9, 0.1], [-0.2, 0.8]]), np.array([[0.0], [0.3]]),
              np.array([[1.0, 0.0], [0.5, 1.0]]), np.array([[0.0], [0.7]]))
    model = augmented_model(system, input_variance=0.1, state_variance=[0.02, 0.03],
                            measurement_variance=[[0.2, 0.05], [0.05, 0.4]])
    rng = np.random.default_rng(9)
    N = 12
    y = rng.normal(size=(N, 2))
    y[4, 1] = np.nan
    y[7, :] = np.nan
    x0 = np.array([0.1, 0.0, 0.3])
    P0 = np.diag([0.5, 0.4, 1.0])
    A, G, Q, R = model.A, model.C, model.Q, model.R
    means, Sigma = [x0], [P0]
    for _ in range(N - 1):
        means.append(A @ means[-1])
        Sigma.append(A @ Sigma[-1] @ A.T + Q)
    blocks = np.empty((N, N, 2, 2))
    for i in range(N):
        for k in range(N):
            low, high = min(i, k), max(i, k)
            cross = np.linalg.matrix_power(A, high - low) @ Sigma[low]   # Cov(x_high, x_low)
            cov_x = cross if i >= k else cross.T
            blocks[i, k] = G @ cov_x @ G.T + (R if i == k else 0.0)
    mean = np.concatenate([G @ m for m in means])
    covariance = blocks.transpose(0, 2, 1, 3).reshape(2 * N, 2 * N)
    keep = np.isfinite(y.reshape(-1))
    expected = scipy.stats.multivariate_normal(mean[keep], covariance[np.ix_(keep, keep)]).logpdf(
        y.reshape(-1)[keep])
    forward = kalman_filter(model, y, x0=x0, P0=P0)
    assert forward.log_likelihood == pytest.approx(expected, rel=1e-10)


def test_missing_channel_equals_filter_without_that_channel(two_axle_system):
    # Channel 2 missing on samples 100..199: those samples must match a filter that uses
    # C^a and R without row/column 2 (done by hand with update()).
    model = augmented_model(two_axle_system, input_variance=1.0, measurement_variance=1e-6)
    _, y = random_walk_data(two_axle_system, 400, input_variance=1.0, noise_std=1e-3, seed=10)
    y_missing = y.copy()
    y_missing[100:200, 2] = np.nan
    P0 = steady_state(model).predicted_covariance
    x, P = np.zeros(model.n_augmented), P0
    keep = np.array([0, 1, 3, 4, 5])
    expected = []
    for k, y_k in enumerate(y):
        if 100 <= k < 200:
            x, P, _, _ = update(x, P, y_k[keep], model.C[keep], model.R[np.ix_(keep, keep)])
        else:
            x, P, _, _ = update(x, P, y_k, model.C, model.R)
        expected.append(x)
        x, P = predict(x, P, model.A, model.Q)
    result = estimate(two_axle_system, y_missing, input_variance=1.0, measurement_variance=1e-6, P0=P0)
    expected = np.array(expected)
    np.testing.assert_array_less(np.max(np.abs(result.augmented_states - expected), axis=0),
                                 1e-8 * np.max(np.abs(expected), axis=0))
    assert np.all(np.isnan(result.innovations[100:200, 2]))
    assert np.all(np.isfinite(result.innovations[200:, 2]))


def test_linear_recursion_equals_loop():
    rng = np.random.default_rng(11)
    F = rng.normal(size=(6, 6))
    F *= 0.999 / np.max(np.abs(np.linalg.eigvals(F)))
    forcing = rng.normal(size=(10_007, 6))
    z0 = rng.normal(size=6)
    expected = np.empty((10_008, 6))
    expected[0] = z0
    for k in range(10_007):
        expected[k + 1] = F @ expected[k] + forcing[k]
    np.testing.assert_allclose(linear_recursion(F, forcing, z0), expected, rtol=0,
                               atol=1e-10 * np.max(np.abs(expected)))


def test_steady_state_filter_equals_time_varying_after_convergence(two_axle_system):
    _, y = random_walk_data(two_axle_system, 5000, input_variance=1.0, noise_std=1e-3, seed=12)
    common = dict(input_variance=1.0, measurement_variance=1e-6)
    # Default P0 is the steady-state covariance, so the two filters coincide from sample 0.
    varying = estimate(two_axle_system, y, method="akf", **common)
    steady = estimate(two_axle_system, y, method="akf-steady", **common)
    np.testing.assert_allclose(steady.input_estimate, varying.input_estimate, rtol=0,
                               atol=1e-8 * np.max(np.abs(varying.input_estimate)))
    assert steady.log_likelihood == pytest.approx(varying.log_likelihood, rel=1e-9)
    assert steady.details["steady_state"].solver == "dare"


# --------------------------------------------------------------------------- input estimation

def test_recovers_harmonic_base_acceleration_of_a_mass_spring():
    # Mass-spring on a moving base, relative coordinate q = z - z_base:
    #   q'' + 2 zeta w q' + w^2 q = -a(t),   measured absolute acceleration z'' = -w^2 q - 2 zeta w q'.
    # For a(t) = a0 sin(W t) the steady-state response is closed form:
    #   q = Im(-a0 e^{iWt} / (w^2 - W^2 + 2 i zeta w W)).
    w, zeta, a0, W = 2 * np.pi * 5.0, 0.05, 2.0, 2 * np.pi * 1.5
    continuous = control.ss([[0, 1], [-w**2, -2 * zeta * w]], [[0], [-1]], [[-w**2, -2 * zeta * w]], [[0]],
                            inputs=["base_acceleration"], outputs=["body_acceleration"], states=["q", "dq"])
    sys_d = contact_model.discretize(continuous, DT)
    time = np.arange(8000) * DT
    H = 1.0 / (w**2 - W**2 + 2j * zeta * w * W)
    q = np.imag(-a0 * np.exp(1j * W * time) * H)
    dq = np.imag(-a0 * 1j * W * np.exp(1j * W * time) * H)
    y = (-w**2 * q - 2 * zeta * w * dq)[:, None]
    truth = a0 * np.sin(W * time)
    for method, tolerance in (("akf", 0.01), ("aks", 0.001)):
        result = estimate(sys_d, y, method=method, input_variance=1e-2, measurement_variance=1e-8)
        settled = time > 1.0
        error = result.input_estimate[settled, 0] - truth[settled]
        # relative RMS error after 1 s; the residual is the random-walk lag (filter) and
        # the Tustin O(dt^2) phase error (both), measured ~0.5 % and ~0.02 %.
        assert np.sqrt(np.mean(error**2)) / np.sqrt(np.mean(truth[settled] ** 2)) < tolerance, method
        assert result.input_names == ("base_acceleration",)


def test_auto_input_variance_finds_true_random_walk_variance(two_axle_system):
    # Maximum likelihood is consistent: with 4000 samples the estimate of the
    # random-walk variance (true 0.5 (m/s^2)^2) lands within a factor 1.5 (0.18 decade).
    inputs, y = random_walk_data(two_axle_system, 4000, input_variance=0.5, noise_std=3e-3, seed=13)
    result = estimate(two_axle_system, y, input_variance="auto", measurement_std=3e-3)
    search = result.details["input_variance_search"]
    assert abs(np.log10(search.best / 0.5)) < np.log10(1.5)
    np.testing.assert_allclose(result.input_variance, search.best * np.eye(2))
    assert search.best_log_likelihood >= np.max(search.grid_log_likelihoods)
    assert result.log_likelihood == pytest.approx(search.best_log_likelihood, rel=1e-9)



def test_the_search_likelihoods_are_those_of_the_exact_filter(two_axle_system):
    # The search converges its covariances to SEARCH_TOLERANCE (1e-10) instead of the filter's 1e-15;
    # its log-likelihoods must still be the exact filter's (a relative 1e-9 is far below the
    # differences between neighbouring candidates, which are 1e-3 relative or more).
    from vbitools.estimation import augmented_model, kalman_filter
    from vbitools.estimation.tuning import tune_input_variance

    _, y = random_walk_data(two_axle_system, 2000, input_variance=0.5, noise_std=3e-3, seed=13)

    def builder(q):
        return augmented_model(two_axle_system, input_variance=q, state_variance=0.0,
                               measurement_variance=9e-6)

    grid = (0.05, 0.5, 5.0)
    search = tune_input_variance(builder, y, grid=grid, refine=False)
    exact = [kalman_filter(builder(q), y).log_likelihood for q in grid]
    np.testing.assert_allclose(search.grid_log_likelihoods, exact, rtol=1e-9)


def test_a_bad_prior_is_named_by_the_search_not_hidden_as_a_failed_filter(two_axle_system):
    # The search skips candidates whose filter fails, but an argument error is the same for every
    # candidate: it must reach the user as itself.
    from vbitools.errors import ParameterError

    _, y = random_walk_data(two_axle_system, 300, input_variance=0.5, noise_std=3e-3, seed=13)
    with pytest.raises(ParameterError, match="x0 must be a finite vector of length 10"):
        estimate(two_axle_system, y, method="aks", input_variance="auto", measurement_std=3e-3, x0=[1.0, 2.0])

# --------------------------------------------------------------------------- interface and errors

def test_result_type_and_aliases(two_axle_system):
    _, y = random_walk_data(two_axle_system, 300, input_variance=1.0, noise_std=1e-3, seed=14)
    result = estimate(two_axle_system, y, method="aks", input_variance=[1.0, 2.0], state_variance=0.0,
                      measurement_std=1e-3)
    assert isinstance(result, EstimationResult)
    assert result.input_estimate.shape == result.input_std.shape == (300, 2)
    assert result.states.shape == (300, 8) and result.innovations.shape == (300, 6)
    np.testing.assert_allclose(result.time, np.arange(300) * DT)
    np.testing.assert_allclose(result.Q_u, np.diag([1.0, 2.0]))
    np.testing.assert_allclose(result.R, 1e-6 * np.eye(6))
    # the paper's names of the last two are kept for one release, with a warning
    with pytest.warns(DeprecationWarning, match="Q_u"):
        assert result.Q_lambda is result.input_variance
    with pytest.warns(DeprecationWarning, match="use R"):
        assert result.Q_y is result.measurement_variance
    assert result.Q_x.shape == (8, 8) and result.method == "aks" and result.run_time > 0
    assert not result.input_estimate.flags.writeable


def test_undetectable_system_warns():
    # Output sees neither the state nor the input: the random walk is not detectable.
    system = (np.array([[0.5]]), np.array([[1.0]]), np.array([[0.0]]), np.array([[0.0]]))
    model = augmented_model(system, input_variance=1.0, measurement_variance=1.0, check=False)
    assert detectability(model) == (False, True)
    with pytest.warns(UserWarning, match="not detectable"):
        augmented_model(system, input_variance=1.0, measurement_variance=1.0)


@pytest.mark.parametrize("kwargs, match", [
    (dict(input_variance=-1.0, measurement_variance=1e-6), "input_variance"),
    (dict(input_variance=1.0, measurement_variance=0.0), "measurement_variance"),
    (dict(input_variance=1.0), "exactly one"),
    (dict(input_variance="big", measurement_variance=1e-6), "auto"),
    (dict(input_variance=1.0, measurement_variance=1e-6, method="ukf"), "method"),
    (dict(input_variance=1.0, measurement_variance=1e-6, x0=[1.0]), "x0"),
])
def test_bad_arguments_raise(two_axle_system, kwargs, match):
    y = np.zeros((10, 6))
    with pytest.raises(ValueError, match=match):
        estimate(two_axle_system, y, **kwargs)


def test_bad_system_and_measurements_raise(two_axle_system):
    continuous = control.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]])
    with pytest.raises(ValueError, match="discrete"):
        estimate(continuous, np.zeros((5, 1)), input_variance=1.0, measurement_variance=1.0)
    with pytest.raises(ValueError, match="measurements"):
        estimate(two_axle_system, np.zeros((5, 4)), input_variance=1.0, measurement_variance=1.0)
    with pytest.raises(ValueError, match="symmetric"):
        covariance_matrix([[1.0, 2.0], [0.0, 1.0]], 2, name="Q")
    with pytest.raises(ValueError, match="std"):
        measurement_covariance_from_std([1.0, -1.0])
