"""The input-state estimator family: jis, jis-smoother, dkf, gplfm, gplfm-smoother.

References for the checks:
- Gillijns & De Moor, Automatica 43(5) (2007) 934-937: the recursion written out
  literally in ``_gillijns_de_moor`` below (Eqs. of their Section 3), its input
  covariance (J^T R~^-1 J)^-1, and unbiasedness.
- The AKF with an infinitely wide random walk has a flat prior on every new
  input, which is the joint input-state filter (Lourens et al., MSSP 29 (2012),
  Section 3): the difference must shrink like 1/Q_u.
- Hartikainen & Sarkka (2010): the sampled Matern state-space form reproduces
  the kernel's autocovariance exactly.
- Eftekhar Azam et al., MSSP 60-61 (2015): the dual filter written out per sample
  in ``_dual_kalman_loop``.
Accuracy bounds on the paper's two-axle truck: the AKF's 3 % (noise-free) and
15 % (2 % noise) targets, as in tests/test_estimation_accuracy.py.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from vbitools.modelling import contact_point as contact_model
from vbitools.physics import vehicles
from vbitools.estimation import estimate, estimator_names, get_estimator, linear_recursion
from vbitools.estimation._family import family_problem
from vbitools.estimation.gplfm import fit_hyperparameters, matern_state_space
from vbitools.estimation.jis import UnstableInversionWarning
from vbitools.pipeline.estimate import prepare_estimation, solve_estimation

FAMILY = ("jis", "jis-smoother", "dkf", "gplfm", "gplfm-smoother")
#: The paper-two-axle case on a short record: 1 s of approach (the scoring starts after the estimators'
#: 1 s start-up, vbitools.pipeline.estimate.ERROR_START) and 0.2 s after the bridge instead of 5 s and
#: 1 s. The estimators whose covariance never settles (Q_x = 0) then take a third of the time.
SHORT_RECORD = ("run.entry_time=1.0", "run.tail_time=0.2")


def _random_system(seed=3, n=4, m=2, p=3):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    A *= 0.9 / np.max(np.abs(np.linalg.eigvals(A)))
    return A, rng.standard_normal((n, m)), rng.standard_normal((p, n)), rng.standard_normal((p, m)), rng


def _simulate(A, B, C, D, u, rng, *, relative_noise, state_noise=0.0):
    """Outputs of x_{k+1} = A x_k + B u_k + w_k, y_k = C x_k + D u_k, plus white noise relative to the RMS."""
    forcing = u @ B.T + state_noise * rng.standard_normal((u.shape[0], A.shape[0]))
    x = linear_recursion(A, forcing, np.zeros(A.shape[0]))[:-1]
    y = x @ C.T + u @ D.T
    std = relative_noise * np.sqrt(np.mean(y**2, axis=0))
    return y + std * rng.standard_normal(y.shape), np.diag(std**2)


def _sprung_mass_foh():
    # Body acceleration and suspension elongation, first-order hold: J_d has full
    # column rank and the system has no invariant zero on the unit circle.
    return contact_model.discretize(contact_model.contact_point_model(
        vehicles.sprung_mass(), accelerations=["body"], elongations=["suspension0"]), 1e-3, method="foh")


def _gillijns_de_moor(A, B, C, D, y, R, Q, P0):
    """The GDM (2007) recursion, literally: input from the innovation, then the state update."""
    n, m = B.shape
    x, P = np.zeros(n), P0.copy()
    inputs, input_var = [], []
    for yk in y:
        R_tilde = C @ P @ C.T + R
        R_inv = np.linalg.inv(R_tilde)
        P_u = np.linalg.inv(D.T @ R_inv @ D)
        M = P_u @ D.T @ R_inv
        u = M @ (yk - C @ x)
        K = P @ C.T @ R_inv
        x_f = x + K @ (yk - C @ x - D @ u)
        P_f = P - K @ (R_tilde - D @ P_u @ D.T) @ K.T
        P_xu = -K @ D @ P_u
        AB = np.hstack([A, B])
        x = A @ x_f + B @ u
        P = AB @ np.block([[P_f, P_xu], [P_xu.T, P_u]]) @ AB.T + Q
        inputs.append(u)
        input_var.append(np.diag(P_u))
    return np.array(inputs), np.sqrt(np.array(input_var))


def test_every_family_member_is_registered():
    names = estimator_names()
    assert all(name in names for name in FAMILY)
    assert [get_estimator(name).offline for name in FAMILY] == [False, True, False, False, True]
    assert get_estimator("gplfm").settings["kernel"].choices == ("matern32", "matern52")


def test_jis_is_the_gillijns_de_moor_recursion():
    A, B, C, D, rng = _random_system()
    y, R = _simulate(A, B, C, D, rng.standard_normal((3000, 2)), rng, relative_noise=0.1, state_noise=0.01)
    reference, reference_std = _gillijns_de_moor(A, B, C, D, y, R, 1e-4 * np.eye(4), np.eye(4))
    result = estimate((A, B, C, D), y, method="jis", measurement_variance=R, state_variance=1e-4, P0=np.eye(4))
    # Same estimator computed two ways (reduced Kalman filter + converged-gain fast path): round-off only.
    np.testing.assert_allclose(result.input_estimate, reference, rtol=0, atol=1e-9 * np.abs(reference).max())
    np.testing.assert_allclose(result.input_std, reference_std, rtol=1e-8)
    assert result.details["converged_at"] > 0


def _gillijns_de_moor_delayed(A, B, C, y, R, Q, P0):
    """GDM (2007, Automatica 43(1)) for J = 0, literally: u_(k-1) from y_k, then the constrained update.

    Their Section 4: time update without the input, input from the innovation through F = C B,
    x* = x_(k|k-1) + B u, and the minimum-variance gain K = (P* C^T - B M R) R*^+ on y_k - C x*.
    y_0 (no input reaches it) updates the prior as in an ordinary Kalman filter.
    """
    n = A.shape[0]
    S = C @ P0 @ C.T + R
    K = P0 @ C.T @ np.linalg.inv(S)
    x, P = K @ y[0], P0 - K @ S @ K.T
    states, inputs, input_var = [x], [], []
    F = C @ B
    for yk in y[1:]:
        x_pred, P_pred = A @ x, A @ P @ A.T + Q
        R_inv = np.linalg.inv(C @ P_pred @ C.T + R)
        P_u = np.linalg.inv(F.T @ R_inv @ F)
        M = P_u @ F.T @ R_inv
        u = M @ (yk - C @ x_pred)
        x_star = x_pred + B @ u
        I_BMC = np.eye(n) - B @ M @ C
        P_star = I_BMC @ P_pred @ I_BMC.T + B @ M @ R @ M.T @ B.T
        R_star = C @ P_star @ C.T + R - C @ B @ M @ R - R @ M.T @ B.T @ C.T
        K = (P_star @ C.T - B @ M @ R) @ np.linalg.pinv(R_star, rcond=1e-10, hermitian=True)
        x, P = x_star + K @ (yk - C @ x_star), P_star - K @ R_star @ K.T
        states.append(x)
        inputs.append(u)
        input_var.append(np.diag(P_u))
    return np.array(states), np.array(inputs), np.sqrt(np.array(input_var))


def test_jis_without_feedthrough_is_the_delayed_gillijns_de_moor_recursion():
    # J = 0: jis takes the one-sample-delay form; Q_x != 0 makes the shifted measurement noise
    # correlated with the process noise, which the reduced model removes (module notes).
    A, B, C, _, rng = _random_system()
    D = np.zeros((3, 2))
    y, R = _simulate(A, B, C, D, rng.standard_normal((3000, 2)), rng, relative_noise=0.1, state_noise=0.01)
    states, reference, reference_std = _gillijns_de_moor_delayed(A, B, C, y, R, 1e-4 * np.eye(4), np.eye(4))
    for method in ("jis", "jis-smoother"):
        result = estimate((A, B, C, D), y, method=method, measurement_variance=R, state_variance=1e-4, P0=np.eye(4))
        assert result.details["form"] == "delayed"
        interval = result.details["interval_inputs"]
        # The sample instants are the means of the two intervals that meet there; the last input is held.
        np.testing.assert_array_equal(result.input_estimate[1:], 0.5 * (interval[:-1] + interval[1:]))
        np.testing.assert_array_equal(interval[-1], interval[-2])
    filtered = estimate((A, B, C, D), y, method="jis", measurement_variance=R, state_variance=1e-4, P0=np.eye(4))
    # Same estimator computed two ways (shifted reduced Kalman filter + fast path vs the literal loop).
    interval = filtered.details["interval_inputs"][:-1]
    np.testing.assert_allclose(interval, reference, rtol=0, atol=1e-9 * np.abs(reference).max())
    np.testing.assert_allclose(filtered.states, states, rtol=0, atol=1e-9 * np.abs(states).max())
    np.testing.assert_allclose(filtered.details["interval_input_std"][:-1], reference_std, rtol=1e-8)


def _sprung_mass_zoh():
    # Body acceleration, zero-order hold: J_d = 0, and the body acceleration reaches the contact
    # acceleration with relative degree 1 (suspension damping), so G_d B_d has full rank and the
    # ZOH model has no sampling zero (Astrom, Hagander & Sternby, Automatica 20(1) (1984) 31-38).
    return contact_model.discretize(contact_model.contact_point_model(
        vehicles.sprung_mass(), accelerations=["body"]), 1e-3, method="zoh")


def test_delayed_jis_input_is_unbiased_and_its_std_is_the_error_std():
    # Deterministic input (offset, ramp and a 3 Hz sine) held over each sample through the ZOH sprung
    # mass (so the model is exact), 40 000 samples.
    sys_d = _sprung_mass_zoh()
    A, B, C, D = (np.array(getattr(sys_d, name)) for name in "ABCD")
    t = np.arange(40_000) * 1e-3
    u = (2.0 + 0.5 * t + 3.0 * np.sin(2 * np.pi * 3.0 * t))[:, None]
    y, R = _simulate(A, B, C, D, u, np.random.default_rng(11), relative_noise=1e-5)
    at_instants = 0.5 * (u[:-1] + u[1:])       # the input at t_k of the sequence the intervals hold
    for method in ("jis", "jis-smoother"):
        result = estimate(sys_d, y, method=method, measurement_variance=R)
        for error, std in (((result.details["interval_inputs"] - u)[400:-1, 0],
                            result.details["interval_input_std"][20_000, 0]),
                           ((result.input_estimate[1:] - at_instants)[400:-1, 0], result.input_std[20_001, 0])):
            # Mean error within 3 standard errors (batch means over 40 batches: the errors are correlated).
            batches = error[: error.size // 40 * 40].reshape(40, -1).mean(axis=1)
            assert abs(error.mean()) <= 3 * batches.std(ddof=1) / np.sqrt(40), method
            # The estimator's own std is the spread of its error (10 %); at the instants it needs the
            # correlation of consecutive interval errors (about -0.5 here: without it, 2x too large).
            assert std == pytest.approx(error.std(), rel=0.1), method


def test_jis_input_is_unbiased_and_its_std_is_the_error_std():
    # Deterministic input (offset, ramp and a 3 Hz sine) through the FOH sprung mass, 40 000 samples.
    sys_d = _sprung_mass_foh()
    A, B, C, D = (np.array(getattr(sys_d, name)) for name in "ABCD")
    t = np.arange(40_000) * 1e-3
    u = (2.0 + 0.5 * t + 3.0 * np.sin(2 * np.pi * 3.0 * t))[:, None]
    rng = np.random.default_rng(11)
    y, R = _simulate(A, B, C, D, u, rng, relative_noise=1e-5)
    for method in ("jis", "jis-smoother"):
        result = estimate(sys_d, y, method=method, measurement_variance=R)
        error = (result.input_estimate - u)[400:, 0]
        # Mean error within 3 standard errors (batch means over 40 batches: the errors are correlated).
        batches = error[: error.size // 40 * 40].reshape(40, -1).mean(axis=1)
        standard_error = batches.std(ddof=1) / np.sqrt(40)
        assert abs(error.mean()) <= 3 * standard_error, method
        # The estimator's own std is the spread of its error (10 %).
        assert result.input_std[20_000, 0] == pytest.approx(error.std(), rel=0.1), method
    # Power of the check: an AKF with a too-narrow random walk lags the ramp and fails it.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        lagging = estimate(sys_d, y, method="akf", input_variance=1e-6, measurement_variance=R)
    error = (lagging.input_estimate - u)[400:, 0]
    batches = error[: error.size // 40 * 40].reshape(40, -1).mean(axis=1)
    assert abs(error.mean()) > 3 * batches.std(ddof=1) / np.sqrt(40)


def test_akf_tends_to_jis_as_the_input_variance_grows():
    # Sprung mass (FOH), Matern input, sensor noise 1e-4 of the channel RMS; both start from a known state.
    sys_d = _sprung_mass_foh()
    A, B, C, D = (np.array(getattr(sys_d, name)) for name in "ABCD")
    rng = np.random.default_rng(7)
    Phi, Q, P = matern_state_space("matern52", length_scale=0.02, force_variance=100.0, dt=1e-3)
    z, u = rng.multivariate_normal(np.zeros(3), P), np.empty((4000, 1))
    w, V = np.linalg.eigh(Q)
    for k in range(u.shape[0]):
        u[k] = z[0]
        z = Phi @ z + (V * np.sqrt(np.maximum(w, 0.0))) @ rng.standard_normal(3)
    y, R = _simulate(A, B, C, D, u, rng, relative_noise=1e-4)
    n = A.shape[0]
    jis = estimate(sys_d, y, method="jis", measurement_variance=R, P0=np.full(n, 1e-20)).input_estimate[200:]
    differences = []
    for q in (1e6, 1e8, 1e10):
        akf = estimate(sys_d, y, method="akf", input_variance=q, measurement_variance=R,
                       P0=np.array([1e-20] * n + [1e8])).input_estimate[200:]
        differences.append(np.sqrt(np.mean((akf - jis) ** 2)) / np.sqrt(np.mean(jis**2)))
    # Measured 3.6e-2, 3.7e-4, 3.7e-6: the gap closes like 1/Q_u.
    assert differences[1] <= 1e-3
    assert differences[2] <= 1e-5
    assert 50 <= differences[1] / differences[2] <= 200


def test_jis_needs_a_feedthrough_of_full_column_rank():
    A, B, C, _, _ = _random_system(seed=4)
    y = np.ones((50, 3))
    # 0 < rank J_d < n_u: neither the direct form (rank J_d = n_u) nor the delayed one (J_d = 0) applies.
    D = np.zeros((3, 2))
    D[0, 0] = 1.0
    with pytest.raises(ValueError, match="full column rank"):
        estimate((A, B, C, D), y, method="jis", measurement_variance=1e-2)
    # J_d = 0 and G_d B_d of rank 1 (two equal input columns): the delayed form does not apply either.
    with pytest.raises(ValueError, match="full column rank"):
        estimate((A, np.hstack([B[:, :1], B[:, :1]]), C, np.zeros((3, 2))), y, method="jis",
                 measurement_variance=1e-2)


def test_jis_on_a_zoh_model_without_axle_accelerations_warns_of_the_sampling_zero():
    # Body and pitch accelerations reach the inputs with relative degree 2: the ZOH model has a sampling
    # zero near z = -1 (Astrom, Hagander & Sternby, Automatica 20(1) (1984) 31-38: -1 for degree 2 as
    # dt -> 0) and G_d B_d of order dt^2, so the delayed form exists but is unstable.
    sys_d = contact_model.discretize(contact_model.contact_point_model(
        vehicles.two_axle(), accelerations=["body", "pitch"]), 1e-3, method="zoh")  # J_d = 0
    with pytest.warns(UnstableInversionWarning, match="one sample of delay"):
        result = estimate(sys_d, np.ones((50, 2)), method="jis", measurement_variance=1e-8)
    assert result.details["form"] == "delayed"
    assert np.min(np.abs(result.details["filter_poles"] + 1.0)) < 0.2


def test_jis_warns_of_the_tustin_zero_at_minus_one():
    # Tustin maps the vehicle's zeros at infinity to z = -1: JIS has a pole there and its error is a
    # Nyquist-rate oscillation (compare tests/test_estimation_accuracy.py's ringing test).
    from vbitools.pipeline.scenario import load_scenario

    # Tustin given explicitly: jis would otherwise run on the ZOH model it needs (Scenario.for_estimator)
    problem = prepare_estimation(load_scenario("paper-sprung-mass", ["model.discretization=tustin"]))
    with pytest.warns(UnstableInversionWarning, match="z = -1"):
        outcome = solve_estimation(problem, "jis")
    window = problem.simulation.time >= problem.simulation.time[0] + 1.0
    error = outcome.result.input_estimate[window, 0] - problem.simulation.contact_acceleration[window, 0]
    spectrum = np.abs(np.fft.rfft(error)) ** 2
    assert spectrum[np.fft.rfftfreq(error.size) >= 0.45].sum() / spectrum.sum() > 0.9
    assert outcome.metrics["relative_rms_error"][0] > 1.0


@pytest.mark.parametrize("kernel", ["matern32", "matern52"])
def test_matern_state_space_reproduces_the_kernel(kernel):
    ell, variance, dt = 0.02, 3.0, 1e-3
    Phi, Q, P = matern_state_space(kernel, length_scale=ell, force_variance=variance, dt=dt)
    lags = np.arange(0, 60) * dt
    # Autocovariance of the sampled process: h Phi^k P_inf h^T; closed forms of the kernels (Rasmussen &
    # Williams, Gaussian Processes for Machine Learning, 2006, Eq. 4.17).
    sampled = [(np.linalg.matrix_power(Phi, k) @ P)[0, 0] for k in range(lags.size)]
    r = (np.sqrt(3.0) if kernel == "matern32" else np.sqrt(5.0)) * lags / ell
    closed = variance * ((1 + r) if kernel == "matern32" else (1 + r + r**2 / 3)) * np.exp(-r)
    np.testing.assert_allclose(sampled, closed, rtol=1e-10, atol=1e-12 * variance)
    np.testing.assert_allclose(Phi @ P @ Phi.T + Q, P, atol=1e-12 * np.abs(P).max())  # stationary


@pytest.mark.parametrize(("kernel", "true_length_scale"), [("matern32", 0.02), ("matern52", 0.005)])
def test_latent_force_likelihood_peaks_at_the_true_length_scale(kernel, true_length_scale):
    sys_d = contact_model.discretize(contact_model.contact_point_model(
        vehicles.sprung_mass(), accelerations=["body"], elongations=["suspension0"]), 1e-3)
    A, B, C, D = (np.array(getattr(sys_d, name)) for name in "ABCD")
    rng = np.random.default_rng(5)
    Phi, Q, P = matern_state_space(kernel, length_scale=true_length_scale, force_variance=100.0, dt=1e-3)
    d = Phi.shape[0]
    z, u = rng.multivariate_normal(np.zeros(d), P), np.empty((10_000, 1))
    w, V = np.linalg.eigh(Q)
    for k in range(u.shape[0]):
        u[k] = z[0]
        z = Phi @ z + (V * np.sqrt(np.maximum(w, 0.0))) @ rng.standard_normal(d)
    y, R = _simulate(A, B, C, D, u, rng, relative_noise=0.01)
    problem = family_problem(sys_d, y, measurement_variance=R, method="gplfm")
    candidates = true_length_scale * np.logspace(-0.6, 0.6, 13)
    profile = [fit_hyperparameters(problem, kernel=kernel, length_scale=ell, force_variance=100.0).log_likelihood
               for ell in candidates]
    peak = candidates[int(np.argmax(profile))]
    assert true_length_scale / 1.5 <= peak <= 1.5 * true_length_scale
    result = estimate(sys_d, y, method="gplfm", kernel=kernel, measurement_variance=R)
    found = result.details["length_scale"]
    assert true_length_scale / 1.5 <= found <= 1.5 * true_length_scale
    assert 100.0 / 1.5 <= result.details["force_variance"] <= 150.0


def _dual_kalman_loop(A, B, C, D, y, R, Q_x, Q_u, Px, Pu):
    """Eftekhar Azam et al. (2015), one sample at a time (standard-form covariance updates)."""
    n, m = B.shape
    x, u = np.zeros(n), np.zeros(m)
    inputs = []
    for yk in y:
        Pu_prior = Pu + Q_u
        Ku = Pu_prior @ D.T @ np.linalg.inv(D @ Pu_prior @ D.T + R)
        u = u + Ku @ (yk - C @ x - D @ u)
        Pu = (np.eye(m) - Ku @ D) @ Pu_prior
        Kx = Px @ C.T @ np.linalg.inv(C @ Px @ C.T + R)
        x_f = x + Kx @ (yk - C @ x - D @ u)
        Px_f = (np.eye(n) - Kx @ C) @ Px
        x, Px = A @ x_f + B @ u, A @ Px_f @ A.T + Q_x
        inputs.append(u)
    return np.array(inputs)


def test_dkf_is_the_dual_filter_recursion():
    A, B, C, D, rng = _random_system(seed=5)   # a system on which the dual filter is stable
    y, R = _simulate(A, B, C, D, np.cumsum(0.1 * rng.standard_normal((3000, 2)), axis=0), rng,
                     relative_noise=0.05, state_noise=0.01)
    P0 = np.diag([1.0] * 4 + [0.5] * 2)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        result = estimate((A, B, C, D), y, method="dkf", input_variance=0.01, state_variance=1e-4,
                          measurement_variance=R, P0=P0)
    assert result.details["converged_at"] > 0   # the converged-gain fast path ran
    reference = _dual_kalman_loop(A, B, C, D, y, R, 1e-4 * np.eye(4), 0.01 * np.eye(2), np.eye(4), 0.5 * np.eye(2))
    np.testing.assert_allclose(result.input_estimate, reference, atol=1e-8 * np.abs(reference).max())
    assert np.isnan(result.log_likelihood)


def test_a_channel_missing_throughout_equals_the_system_without_it():
    # Missing samples are left out of the updates: with channel 2 missing at every sample the estimate
    # is that of the system without channel 2 (jis, dkf, gplfm: same check, one closed reference each).
    import control

    A, B, C, D, rng = _random_system(p=4)
    y, R = _simulate(A, B, C, D, np.cumsum(0.1 * rng.standard_normal((1500, 2)), axis=0), rng,
                     relative_noise=0.05, state_noise=0.01)
    gappy = y.copy()
    gappy[:, 2] = np.nan
    keep = [0, 1, 3]
    # A given prior: the default ones are stationary for the channels of the system.
    settings = {"jis": {"P0": np.eye(4)}, "dkf": {"input_variance": 0.01, "P0": np.eye(6)},
                "gplfm": {"length_scale": 0.02, "force_variance": 1.0, "P0": np.eye(4)}}
    for method, extra in settings.items():
        with warnings.catch_warnings():
            warnings.simplefilter("error")      # Q_x = 1e-2: a system on which the dual filter is stable
            full = estimate(control.ss(A, B, C, D, 1e-3), gappy, method=method, measurement_variance=R,
                            state_variance=1e-2, **extra)
            reduced = estimate(control.ss(A, B, C[keep], D[keep], 1e-3), y[:, keep], method=method,
                               measurement_variance=R[np.ix_(keep, keep)], state_variance=1e-2, **extra)
        np.testing.assert_allclose(full.input_estimate, reduced.input_estimate, rtol=1e-7,
                                   atol=1e-9 * np.abs(reduced.input_estimate).max(), err_msg=method)
        assert np.all(np.isnan(full.innovations[:, 2])), method


def _offset_sine_record(sys_d):
    """2 s of the input 2 + sin(2 pi 3 t) m/s^2 through sys_d, noise 1e-6 of each channel's RMS."""
    A, B, C, D = (np.array(getattr(sys_d, name)) for name in "ABCD")
    t = np.arange(2000) * 1e-3
    return _simulate(A, B, C, D, (2.0 + np.sin(2 * np.pi * 3.0 * t))[:, None], np.random.default_rng(2),
                     relative_noise=1e-6)


def test_jis_holds_the_input_where_the_present_channels_do_not_determine_it():
    sys_d = _sprung_mass_foh()
    y, R = _offset_sine_record(sys_d)
    complete = estimate(sys_d, y, method="jis", measurement_variance=R)
    y[1000:1003] = np.nan                      # three whole samples missing
    result = estimate(sys_d, y, method="jis", measurement_variance=R)
    assert result.details["held_samples"] == 3
    np.testing.assert_array_equal(result.input_estimate[1000:1003], result.input_estimate[[999, 999, 999]])
    # Before the gap: the same filter (up to the round-off of where the fast path starts).
    np.testing.assert_allclose(result.input_estimate[:1000], complete.input_estimate[:1000], atol=1e-9)
    # The gap's effect dies out (filter poles inside the unit circle): 0.1 s later the estimate is the
    # gap-free one to 1e-6 of the input's scale.
    np.testing.assert_allclose(result.input_estimate[1100:], complete.input_estimate[1100:], atol=1e-6 * 3.0)


def test_delayed_jis_holds_the_input_where_the_next_sample_is_missing():
    # J_d = 0: u_k comes from y_(k+1), so three whole samples missing from 1000 hold u_999 .. u_1001.
    sys_d = _sprung_mass_zoh()
    y, R = _offset_sine_record(sys_d)
    complete = estimate(sys_d, y, method="jis", measurement_variance=R)
    y[1000:1003] = np.nan
    y[0] = np.nan                              # and the first sample: the prior is then not updated
    result = estimate(sys_d, y, method="jis", measurement_variance=R)
    interval = result.details["interval_inputs"]
    assert result.details["held_samples"] == 3 + 1      # the gap and the last sample
    np.testing.assert_array_equal(interval[999:1002], interval[[998, 998, 998]])
    # After the gap the filter forgets it (stable poles): 0.1 s later the gap-free estimate to 1e-6 of
    # the input's scale.
    np.testing.assert_allclose(interval[1100:], complete.details["interval_inputs"][1100:], atol=1e-6 * 3.0)
    assert np.all(np.isnan(result.innovations[1000:1003]))


def test_jis_smoother_refuses_a_backward_pass_that_overflows():
    # Body accelerations and elongations only, ZOH: the inputs reach the outputs with relative degree 2,
    # G_d B_d is of order dt^2 and the forward covariance reaches a condition number of 1e19; the RTS
    # pass overflows, which must be an error, not an estimate full of NaN.
    from vbitools.pipeline.scenario import load_scenario
    from vbitools.pipeline.estimate import measurement_covariance

    problem = prepare_estimation(load_scenario("paper-two-axle", [
        'sensors.accelerations=["body", "pitch"]', "sensors.noise=0.0", "model.discretization=zoh", *SHORT_RECORD]))
    with pytest.raises(ValueError, match="backward pass overflowed"):
        estimate(problem.system, problem.measurements.values, method="jis-smoother", state_variance=4e-11,
                 measurement_variance=measurement_covariance(problem.measurements, "noise"))


# ------------------------------------------------------------------- paper two-axle accuracy

# Settings of each family member for the noise-free paper-two-axle case (scenario noise floor R), on a
# short record (SHORT_RECORD): measured 0.98 / 0.96 % (jis, ZOH: the one-sample-delay form),
# 0.97 / 0.96 % (jis-smoother, ZOH), 1.08 / 0.73 % (jis-smoother, FOH: the direct form), 1.28 / 1.28 %
# (dkf), 1.15 / 1.09 % (gplfm), 1.16 / 1.16 % (gplfm-smoother); see docs/estimation.md.
NOISE_FREE = {
    "jis": ("jis", ["model.discretization=zoh"], {}),
    "jis-smoother": ("jis-smoother", ["model.discretization=zoh"], {}),
    "jis-smoother-foh": ("jis-smoother", ["model.discretization=foh"], {"state_variance": 0.0}),
    "dkf": ("dkf", [], {"input_variance": 1.0}),
    "gplfm": ("gplfm", [], {"length_scale": 5e-4, "force_variance": 1e6}),
    "gplfm-smoother": ("gplfm-smoother", [], {"length_scale": 2e-3, "force_variance": 1e3}),
}


@pytest.mark.parametrize("case", list(NOISE_FREE))
def test_noise_free_paper_two_axle_within_three_percent(case):
    from vbitools.signals.analysis import relative_rms_error
    from vbitools.pipeline.scenario import load_scenario
    from vbitools.pipeline.estimate import ERROR_START, measurement_covariance

    method, overrides, settings = NOISE_FREE[case]
    problem = prepare_estimation(load_scenario("paper-two-axle", [*overrides, *SHORT_RECORD]))
    result = estimate(problem.system, problem.measurements.values, method=method,
                      measurement_variance=measurement_covariance(problem.measurements, "noise"),
                      **{"state_variance": 4e-11, **settings})
    window = problem.simulation.time >= problem.simulation.time[0] + ERROR_START
    error = relative_rms_error(result.input_estimate[window], problem.simulation.contact_acceleration[window])
    assert error.shape == (2,)
    assert np.all(error <= 0.03)


def test_noise_free_jis_filter_on_the_sprung_mass_within_three_percent():
    # The direct form of the filter meets 3 % on the sprung mass with a stable inverse (FOH, body
    # acceleration + elongation: 0.68 %); on the two-axle truck FOH leaves a filter pole near -1 and
    # 16-23 %, so there the ZOH model and the delayed form are the choice (docs/estimation.md).
    from vbitools.pipeline.scenario import load_scenario

    scenario = load_scenario("paper-sprung-mass", ["model.discretization=foh", 'sensors.elongations=["suspension0"]',
                                                   "estimator.state_variance=0"])
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnstableInversionWarning)
        outcome = solve_estimation(prepare_estimation(scenario), "jis")
    assert outcome.metrics["relative_rms_error"][0] <= 0.03


@pytest.mark.slow   # the same five members, defaults and bounds: tests/test_compare.py::
def test_family_with_two_percent_noise_on_paper_two_axle():   # test_compare_lists_the_whole_family_with_two_percent_noise
    # Every member runs with its own documented defaults (Scenario.for_estimator: Q_u and gplfm's
    # hyperparameters by maximum likelihood, jis on ZOH, dkf with Q_u = 1); all errors are finite and the
    # best is within the noisy-smoother target, 15 %.
    from vbitools.pipeline.scenario import load_scenario

    problem = prepare_estimation(load_scenario("paper-two-axle", ["sensors.noise=0.02"]))
    errors = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for method in FAMILY:
            errors[method] = max(solve_estimation(problem, method).metrics["relative_rms_error"])
    assert all(np.isfinite(value) for value in errors.values())
    assert min(errors.values()) <= 0.15
    assert errors["gplfm-smoother"] <= 0.15  # measured 6.6 %
