"""The AKF and the smoother on records with scattered missing samples.

With a few per cent of the samples missing a channel, the filter covariance
never settles between two gaps (a transient decays over ~450 samples on the
two-axle model), and `kalman_filter` computes those transients in closed form
(vectorised) instead of sample by sample. These tests compare that path with
a plain per-sample Kalman filter and Rauch--Tung--Striebel smoother written
out here from the textbook equations, independently of vbitools' own step
functions.

Tolerances. The two implementations round differently at every one of
thousands of steps of an ill-conditioned recursion (cond(P) ~ 1e16 on the
two-axle model), so they cannot agree to machine precision. How far round-off
alone can move the answer was measured by running the textbook filter again
with P0 and R perturbed by one unit in the last place: the filtered stds move
by up to 1.1e-9 relative. Between the two implementations the measured
differences are: states 7.5e-10 of each state's largest magnitude, filtered
stds 1.1e-8 relative, smoothed stds 6.2e-7 relative (the smoothed covariance
subtracts nearly equal matrices, which costs about six digits in either
implementation), log-likelihood 7e-12 relative. The tolerances are about a
hundred times these (states 1e-7, filtered stds 1e-6, smoothed stds 1e-5,
log-likelihood 1e-9), so that other CPUs and BLAS builds, which round
differently, pass. A real defect is far larger: a wrong gain at one sample,
or a transient started from the wrong covariance, changes the estimates and
their stds by 1e-4 or more.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import dlsim

from vbitools.modelling import contact_point as contact_model
from vbitools.physics import vehicles
from vbitools.estimation import augmented_model, estimate, kalman_filter, rts_smoother, steady_state

DT = 1e-3  # s


@pytest.fixture(scope="module")
def two_axle_system():
    """Paper two-axle truck (Table 1), all 4 DOF accelerations + 2 elongations, Tustin at 1 kHz."""
    vehicle = vehicles.two_axle()
    continuous = contact_model.contact_point_model(vehicle, accelerations=vehicle.dof_names,
                                                   elongations=vehicle.suspension_names)
    return contact_model.discretize(continuous, DT)


def scattered_record(sys_d, n_time, *, fraction, seed, channels_missing=1):
    """Random-walk inputs through the system, white noise, and `fraction` of the samples missing channels."""
    rng = np.random.default_rng(seed)
    inputs = np.cumsum(rng.normal(scale=np.sqrt(0.5), size=(n_time, sys_d.ninputs)), axis=0)
    _, outputs, _ = dlsim((sys_d.A, sys_d.B, sys_d.C, sys_d.D, sys_d.dt), inputs)
    y = outputs + rng.normal(scale=1e-3, size=outputs.shape)
    rows = rng.choice(np.arange(50, n_time), size=int(fraction * n_time), replace=False)
    for row in rows:
        y[row, rng.choice(y.shape[1], size=channels_missing, replace=False)] = np.nan
    return y


def textbook_filter(A, G, Q, R, y, x0, P0):
    """Per-sample Kalman filter, Simon (2006) Eqs. 5.17-5.19 with the Joseph update (Eq. 5.19).

    S = H P H^T + R, K = P H^T S^-1, x+ = x + K (y - H x),
    P+ = (I - K H) P (I - K H)^T + K R K^T, then x = A x+, P = A P+ A^T + Q;
    a NaN channel drops its row of H and its row/column of R. Also returns the
    innovation log-likelihood sum of log N(y - H x; 0, S) (Simon 2006, §10.4).
    """
    n = A.shape[0]
    x, P = np.array(x0, float), np.array(P0, float)
    filtered, predicted, P_filtered, P_next = [], [x], [], []
    log_likelihood = 0.0
    for y_k in y:
        rows = np.flatnonzero(np.isfinite(y_k))
        H, R_k = G[rows], R[np.ix_(rows, rows)]
        S = H @ P @ H.T + R_k
        K = P @ H.T @ np.linalg.inv(S)
        innovation = y_k[rows] - H @ x
        log_likelihood -= 0.5 * (rows.size * np.log(2 * np.pi) + np.linalg.slogdet(S)[1]
                                 + innovation @ np.linalg.solve(S, innovation))
        x = x + K @ innovation
        I_KH = np.eye(n) - K @ H
        P = I_KH @ P @ I_KH.T + K @ R_k @ K.T
        filtered.append(x)
        P_filtered.append(P)
        x = A @ x
        P = A @ P @ A.T + Q
        predicted.append(x)
        P_next.append(P)
    return (np.array(filtered), np.array(predicted), np.array(P_filtered), np.array(P_next),
            log_likelihood)


def textbook_smoother(A, filtered, predicted, P_filtered, P_next):
    """Rauch, Tung & Striebel (1965), Simon (2006) Eqs. 9.87-9.89, one sample at a time.

    C_k = P_k|k A^T P_k+1|k^-1, x_k|N = x_k|k + C_k (x_k+1|N - x_k+1|k),
    P_k|N = P_k|k + C_k (P_k+1|N - P_k+1|k) C_k^T.
    """
    N = filtered.shape[0]
    smoothed = filtered.copy()
    P_s = P_filtered[-1]
    variances = np.empty_like(filtered)
    variances[-1] = np.diag(P_s)
    for k in range(N - 2, -1, -1):
        C = np.linalg.solve(P_next[k], A @ P_filtered[k]).T
        smoothed[k] = filtered[k] + C @ (smoothed[k + 1] - predicted[k + 1])
        P_s = P_filtered[k] + C @ (P_s - P_next[k]) @ C.T
        variances[k] = np.diag(P_s)
    return smoothed, variances


def assert_states_close(actual, reference, relative=1e-7):
    scale = np.max(np.abs(reference), axis=0)
    np.testing.assert_array_less(np.max(np.abs(actual - reference), axis=0), relative * scale)


def check_against_textbook(model, y, *, x0=None, P0=None, tolerance=1e-15, std_rtol=1e-6,
                           smoothed_std_rtol=1e-5):
    n = model.n_augmented
    x0 = np.zeros(n) if x0 is None else x0
    P0 = steady_state(model).predicted_covariance if P0 is None else P0
    fast = kalman_filter(model, y, x0=x0, P0=P0, tolerance=tolerance)
    filtered, predicted, P_filtered, P_next, log_likelihood = textbook_filter(
        model.A, model.C, model.Q, model.R, y, x0, P0)
    assert_states_close(fast.filtered_states, filtered)
    assert_states_close(fast.predicted_states, predicted)
    np.testing.assert_allclose(fast.filtered_std, np.sqrt(np.diagonal(P_filtered, axis1=1, axis2=2)),
                               rtol=std_rtol)
    # Innovations: NaN exactly where the channel is missing, equal elsewhere.
    present = np.isfinite(y)
    assert np.array_equal(np.isfinite(fast.innovations), present)
    # Relative to the measured signal (the innovations themselves are at the noise level).
    reference_innovations = y - predicted[:-1] @ model.C.T
    error = np.nanmax(np.abs(fast.innovations - reference_innovations), axis=0)
    np.testing.assert_array_less(error, 1e-7 * np.nanmax(np.abs(y), axis=0))
    # A relative 1e-9 of a likelihood of ~1e4-1e5 nats: far below any change of
    # the estimates, far above the round-off of the sum (measured 7e-12).
    assert fast.log_likelihood == pytest.approx(log_likelihood, rel=1e-9)
    smoothed = rts_smoother(model, fast)
    reference_states, reference_variances = textbook_smoother(model.A, filtered, predicted, P_filtered, P_next)
    assert_states_close(smoothed.smoothed_states, reference_states)
    # The smoothed covariance subtracts nearly equal matrices where the next sample carries
    # little information (P_k+1|N ~ P_k+1|k before a sample with no data), which costs
    # ~6 digits in either implementation (see the module notes for the tolerance).
    np.testing.assert_allclose(smoothed.smoothed_std, np.sqrt(reference_variances), rtol=smoothed_std_rtol)
    return fast


def test_one_percent_scattered_single_channel_gaps(two_axle_system):
    # The benchmark's case: 1 % of the samples miss one random channel.
    model = augmented_model(two_axle_system, input_variance=0.5, state_variance=0.0, measurement_variance=1e-6)
    y = scattered_record(two_axle_system, 4000, fraction=0.01, seed=11)
    fast = check_against_textbook(model, y)
    # Gaps ~100 samples apart: no run re-converges, every sample has its own covariance.
    assert fast.filtered_covariances.shape[0] >= 0.95 * y.shape[0]


def test_dense_gaps_of_several_channels_and_empty_samples(two_axle_system):
    # 5 % of the samples miss two channels, a few miss all six (pure predictions),
    # one channel is out for 400 samples (its own stationary filter, by the DARE).
    model = augmented_model(two_axle_system, input_variance=0.5, state_variance=0.0, measurement_variance=1e-6)
    y = scattered_record(two_axle_system, 3000, fraction=0.05, seed=12, channels_missing=2)
    y[[700, 1500, 1501, 2200], :] = np.nan
    y[1800:2200, 3] = np.nan
    check_against_textbook(model, y)


def test_transient_start_far_from_stationary(two_axle_system):
    # P0 = 100 P_inf: the first run is stepped per sample and has not converged at the
    # first gap; the later runs start from a covariance far from stationary.
    model = augmented_model(two_axle_system, input_variance=0.5, state_variance=0.0, measurement_variance=1e-6)
    y = scattered_record(two_axle_system, 3000, fraction=0.01, seed=13)
    y[[150, 260, 400], 1] = np.nan
    P0 = 100.0 * steady_state(model).predicted_covariance
    check_against_textbook(model, y, P0=P0)


def test_runs_longer_than_the_closed_form_stretch(two_axle_system, monkeypatch):
    # A run longer than the closed form's stretch (2,048 samples; 40 here) continues
    # sample by sample from where the closed form stopped.
    import vbitools.estimation.kalman as kalman

    monkeypatch.setattr(kalman, "_TRANSIENT_MAX_OFFSETS", 40)
    model = augmented_model(two_axle_system, input_variance=0.5, state_variance=0.0, measurement_variance=1e-6)
    y = scattered_record(two_axle_system, 2000, fraction=0.01, seed=16)
    check_against_textbook(model, y)


def test_sparse_gaps_reconverge_and_hold_the_gain(two_axle_system):
    # Gaps 1,500 samples apart: each transient converges and the rest of the run holds
    # its gain (the blocked constant-gain recursion), as on a complete record.
    model = augmented_model(two_axle_system, input_variance=0.5, state_variance=0.0, measurement_variance=1e-6)
    y = scattered_record(two_axle_system, 6000, fraction=0.0, seed=14)
    y[[1500, 3000, 4500], [0, 2, 5]] = np.nan
    fast = check_against_textbook(model, y)
    runs_after_gaps = fast.converged_at[2::2]
    assert np.all(runs_after_gaps > 0)


def test_estimators_on_scattered_gaps_match_the_functions(two_axle_system):
    # `akf` and `aks` through the registry use the same fast path.
    y = scattered_record(two_axle_system, 2000, fraction=0.01, seed=15)
    settings = dict(input_variance=0.5, state_variance=0.0, measurement_variance=1e-6)
    model = augmented_model(two_axle_system, **settings)
    forward = kalman_filter(model, y)
    filtered = estimate(two_axle_system, y, method="akf", **settings)
    smoothed = estimate(two_axle_system, y, method="aks", **settings)
    np.testing.assert_array_equal(filtered.augmented_states, forward.filtered_states)
    np.testing.assert_array_equal(smoothed.augmented_states, rts_smoother(model, forward).smoothed_states)


def test_pattern_runs_keeps_its_meaning():
    # Imported by jis.py and dkf.py: start and end (exclusive) of each run of equal
    # missing-channel pattern.
    from vbitools.estimation.kalman import _pattern_runs

    present = np.array([[1, 1], [1, 1], [1, 0], [1, 1], [1, 1], [1, 1]], dtype=bool)
    starts, ends = _pattern_runs(present)
    assert starts.tolist() == [0, 2, 3] and ends.tolist() == [2, 3, 6]
    starts, ends = _pattern_runs(np.zeros((0, 2), dtype=bool))
    assert starts.size == 0 and ends.size == 0


def test_long_outage_then_scattered_gaps(two_axle_system):
    # 600 samples without data, then 600 without the elongations: the covariance after the
    # outage is 1e10 times the stationary one in some directions; those first samples are
    # stepped one by one before the closed form takes over. (Q_x = 1e-10: with Q_x = 0 the
    # covariance after the outage is so ill-conditioned that two per-sample implementations,
    # Cholesky- and inverse-based, already differ by 1e-7.)
    model = augmented_model(two_axle_system, input_variance=0.5, state_variance=1e-10, measurement_variance=1e-6)
    y = scattered_record(two_axle_system, 3000, fraction=0.01, seed=23)
    y[1000:1600, :] = np.nan
    y[2000:2600, [4, 5]] = np.nan
    check_against_textbook(model, y)


@pytest.mark.parametrize("N", [10, 1000])
def test_time_varying_recursions_equal_plain_loops(N):
    # z_{k+1} = F_{i_k} z_k + b_k and P_{t+1} = Pf_i + C_i (P_t - Pp_i) C_i^T written out as
    # loops; N = 10 takes the short path, N = 1000 the blocked one (blocks of 31).
    from vbitools.estimation.recursion import smoothed_covariance_recursion, time_varying_recursion

    rng = np.random.default_rng(17)
    n, table = 4, 7
    F = rng.normal(size=(table, n, n))
    F *= 0.9 / np.max(np.abs(np.linalg.eigvals(F)), axis=1)[:, None, None]
    index = rng.integers(0, table, size=N)
    forcing = rng.normal(size=(N, n))
    z0 = rng.normal(size=n)
    expected = [z0]
    for k in range(N):
        expected.append(F[index[k]] @ expected[-1] + forcing[k])
    np.testing.assert_allclose(time_varying_recursion(F, index, forcing, z0), np.array(expected),
                               rtol=1e-12, atol=1e-12)
    # RTS-consistent entries (P_p = A P_f A^T + Q, C = P_f A^T P_p^-1), so that every
    # step maps a covariance to a covariance (P_f - C P_p C^T is a Schur complement).
    roots = rng.normal(size=(table, n, n))
    filtered = roots @ roots.transpose(0, 2, 1)
    A = F[0]
    predicted = A @ filtered @ A.T + np.eye(n)
    gains = np.linalg.solve(predicted, A @ filtered).transpose(0, 2, 1)
    P = filtered[0].copy()
    std = []
    for k in range(N):
        i = index[k]
        P = filtered[i] + gains[i] @ (P - predicted[i]) @ gains[i].T
        std.append(np.sqrt(np.diag(P)))
    result_std, last = smoothed_covariance_recursion(gains, filtered, predicted, index, filtered[0])
    np.testing.assert_allclose(result_std, np.array(std), rtol=1e-10)
    np.testing.assert_allclose(last, P, rtol=1e-10, atol=1e-12)
