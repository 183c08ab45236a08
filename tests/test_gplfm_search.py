"""The latent force model's hyperparameter search against an exhaustive evaluation of its likelihood.

The search (``vbitools.estimation.gplfm.fit_hyperparameters``) maximises the
innovation log-likelihood of the steady-state filter in stages (a grid on the
start of the record, a climb and a trust-region refinement on the whole
search record). The reference here is independent of that code: the
augmented model written out again, the stationary gain from SciPy's DARE
solver, the innovations by a plain recursion, vectorised over every candidate
of an exhaustive grid (coarse over the whole search range, then fine around
its best point).
"""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
import scipy.linalg
import scipy.signal

from vbitools.modelling import contact_point as contact_model
from vbitools.physics import vehicles
from vbitools.estimation import estimate
from vbitools.estimation import gplfm
from vbitools.estimation._family import family_problem
from vbitools.estimation.gplfm import fit_hyperparameters, latent_force_model, matern_state_space
from vbitools.estimation.kalman import steady_state_filter
from vbitools.estimation.steady import steady_state
from vbitools.progress import listening

DT = 1e-3                 # s
TRUE_LENGTH_SCALE = 6e-3  # s
TRUE_VARIANCE = 100.0     # (m/s^2)^2
# The grid runs on the first GRID_SAMPLES of a record more than twice as long, the climb and the
# refinement on the whole of it: every stage of the search runs. (Shorter than the default 2000 to
# keep the reference fast.)
GRID_SAMPLES = 500
SAMPLES = 3 * GRID_SAMPLES


@pytest.fixture(scope="module")
def problem():
    """Sprung mass, body acceleration and suspension elongation, Matérn-5/2 input, 2 % noise."""
    sys_d = contact_model.discretize(contact_model.contact_point_model(
        vehicles.sprung_mass(), accelerations=["body"], elongations=["suspension0"]), DT)
    rng = np.random.default_rng(11)
    Phi, Q, P = matern_state_space("matern52", length_scale=TRUE_LENGTH_SCALE, force_variance=TRUE_VARIANCE, dt=DT)
    root = np.linalg.cholesky(Q + 1e-14 * np.abs(Q).max() * np.eye(3))
    z, u = np.linalg.cholesky(P) @ rng.standard_normal(3), np.empty(SAMPLES)
    for k in range(SAMPLES):
        u[k] = z[0]
        z = Phi @ z + root @ rng.standard_normal(3)
    _, y, _ = scipy.signal.dlsim((sys_d.A, sys_d.B, sys_d.C, sys_d.D, DT), u[:, None])
    std = 0.02 * np.sqrt(np.mean(y**2, axis=0))
    y = y + std * rng.standard_normal(y.shape)
    return family_problem(sys_d, y, measurement_variance=np.diag(std**2), method="gplfm")


def _reference_log_likelihoods(problem, log_ells, log_variances) -> np.ndarray:
    """Steady-state innovation log-likelihood from x0 = 0 at every (log ell, log sigma^2), independently."""
    A, B, C, D, R = problem.A, problem.B, problem.C, problem.D, problem.R
    n, m = A.shape[0], C.shape[0]
    y = problem.y
    models = []
    for log_ell in log_ells:
        for log_var in log_variances:
            lam = math.sqrt(5.0) / math.exp(log_ell)
            s2 = math.exp(log_var)
            F = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-lam**3, -3 * lam**2, -3 * lam]])
            kappa = lam**2 * s2 / 3.0
            P_inf = np.array([[s2, 0.0, -kappa], [0.0, kappa, 0.0], [-kappa, 0.0, lam**4 * s2]])
            Phi = scipy.linalg.expm(F * DT)
            h = np.array([[1.0, 0.0, 0.0]])
            A_a = np.block([[A, B @ h], [np.zeros((3, n)), Phi]])
            G_a = np.hstack([C, D @ h])
            Q_a = scipy.linalg.block_diag(np.zeros((n, n)), P_inf - Phi @ P_inf @ Phi.T)
            P = scipy.linalg.solve_discrete_are(A_a.T, G_a.T, Q_a, R)
            S = G_a @ P @ G_a.T + R
            K = P @ G_a.T @ np.linalg.inv(S)
            models.append((A_a, G_a, A_a @ K, np.linalg.inv(S), np.linalg.slogdet(S)[1]))
    A_s = np.array([item[0] for item in models])
    G_s = np.array([item[1] for item in models])
    AK = np.array([item[2] for item in models])
    S_inv = np.array([item[3] for item in models])
    log_det = np.array([item[4] for item in models])
    x = np.zeros((len(models), n + 3))
    quadratic = np.zeros(len(models))
    for k in range(y.shape[0]):   # x_{k+1} = A x_k + A K e_k, e_k = y_k - G x_k, for all candidates at once
        e = y[k] - np.einsum("cij,cj->ci", G_s, x)
        quadratic += np.einsum("ci,cij,cj->c", e, S_inv, e)
        x = np.einsum("cij,cj->ci", A_s, x) + np.einsum("cij,cj->ci", AK, e)
    values = -0.5 * (y.shape[0] * (m * math.log(2 * math.pi) + log_det) + quadratic)
    return values.reshape(len(log_ells), len(log_variances))


@pytest.fixture(scope="module")
def exhaustive(problem):
    """Best (log ell, log sigma^2) of the reference: a grid over the whole search range, then three finer
    grids, each spanning one cell either side of the best point of the one before."""
    ells = np.log(np.logspace(0, 3, 7) * DT)          # the search range, 1-1000 samples
    variances = np.log(np.logspace(-4, 6, 11))        # (m/s^2)^2
    for _ in range(4):
        values = _reference_log_likelihoods(problem, ells, variances)
        i, j = np.unravel_index(np.argmax(values), values.shape)
        steps = (ells[1] - ells[0], variances[1] - variances[0])
        best = {"log_ell": ells[i], "log_var": variances[j], "value": values[i, j], "steps": steps,
                "interior": 0 < i < ells.size - 1 and 0 < j < variances.size - 1}
        ells = ells[i] + np.linspace(-1, 1, 9) * steps[0]
        variances = variances[j] + np.linspace(-1, 1, 9) * steps[1]
    assert best["interior"]
    return best


@pytest.fixture(scope="module")
def search(problem):
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(gplfm, "GRID_SAMPLES", GRID_SAMPLES)
        return fit_hyperparameters(problem, kernel="matern52")


def test_the_search_finds_the_maximum_of_an_exhaustive_evaluation(problem, exhaustive, search):
    assert search.samples == SAMPLES and search.grid_samples == GRID_SAMPLES
    # Within one cell of the finest grid (0.018 in natural log of ell, 0.036 of sigma^2) of its best
    # point: the search stops at a trust-region radius of 0.005.
    assert abs(math.log(search.length_scale) - exhaustive["log_ell"]) <= exhaustive["steps"][0]
    assert abs(math.log(search.force_variance) - exhaustive["log_var"]) <= exhaustive["steps"][1]
    # The search's point, evaluated by the reference, is at least as likely as every point of the
    # finest grid, less 0.01: near the maximum the likelihood falls by about |H| d^2 / 2, with a
    # curvature |H| of about 1e2 per (natural log)^2 on this record (from the finest grid) and the
    # search's last radius d = 0.005 that is 1e-3.
    found = _reference_log_likelihoods(problem, [math.log(search.length_scale)], [math.log(search.force_variance)])
    assert found[0, 0] >= exhaustive["value"] - 0.01
    # The search reports its own log-likelihood: the same quantity, to the Riccati tolerance.
    assert search.log_likelihood == pytest.approx(found[0, 0], rel=1e-9, abs=1e-3)
    # The grid record: the start of the search record only.
    assert search.grid_log_likelihoods.shape == (7, 6)


def test_one_fixed_hyperparameter_the_search_finds_the_exhaustive_maximum_of_the_other(problem):
    variances = np.log(TRUE_VARIANCE) + np.linspace(-2.0, 2.0, 81)     # 0.05 apart in natural log
    reference = _reference_log_likelihoods(problem, [math.log(TRUE_LENGTH_SCALE)], variances)[0]
    best = int(np.argmax(reference))
    assert 0 < best < variances.size - 1
    found = fit_hyperparameters(problem, kernel="matern52", length_scale=TRUE_LENGTH_SCALE)
    assert found.length_scale == TRUE_LENGTH_SCALE and found.grid_samples == SAMPLES  # gridded whole
    # Brent to 0.01: within one grid step (0.05) of the grid's best point.
    assert abs(math.log(found.force_variance) - variances[best]) <= 0.05 + 0.01


def test_the_search_without_cobyqa_falls_back_to_nelder_mead_and_agrees(problem, search, monkeypatch):
    monkeypatch.setattr(gplfm, "_HAVE_COBYQA", False)
    monkeypatch.setattr(gplfm, "GRID_SAMPLES", GRID_SAMPLES)
    fallback = fit_hyperparameters(problem, kernel="matern52")
    # Both stop about 0.01 (natural log) from the maximum.
    assert math.log(fallback.length_scale) == pytest.approx(math.log(search.length_scale), abs=0.03)
    assert math.log(fallback.force_variance) == pytest.approx(math.log(search.force_variance), abs=0.03)
    assert fallback.log_likelihood == pytest.approx(search.log_likelihood, abs=0.05)


def test_the_search_reports_its_progress(problem, monkeypatch):
    monkeypatch.setattr(gplfm, "GRID_SAMPLES", GRID_SAMPLES)
    reports = []
    with listening(lambda stage, fraction: reports.append((stage, fraction))):
        found = fit_hyperparameters(problem, kernel="matern52", force_variance=TRUE_VARIANCE)
    assert {stage for stage, _ in reports} == {"tuning"}
    fractions = [fraction for _, fraction in reports]
    assert len(fractions) == found.evaluations + 1   # one per filter run, then the end
    assert all(0.0 <= value <= 1.0 for value in fractions)
    assert np.all(np.diff(fractions) >= 0) and fractions[-1] == 1.0 and fractions[-2] < 1.0


def test_the_likelihood_of_a_candidate_is_that_of_the_steady_state_filter(problem):
    model = latent_force_model(problem, kernel="matern52", length_scale=4e-3, force_variance=50.0)
    steady = steady_state(model)
    expected = steady_state_filter(model, problem.y, steady=steady).log_likelihood
    # Same quantity by another order of operations: round-off of the sum of 4500 terms.
    assert gplfm._steady_log_likelihood(model, problem.y, steady) == pytest.approx(expected, rel=1e-10)
    gappy = problem.y.copy()
    gappy[100:110, 1] = np.nan
    assert gplfm._steady_log_likelihood(model, gappy, steady) == pytest.approx(
        steady_state_filter(model, gappy, steady=steady).log_likelihood, rel=1e-12)


def test_the_stationary_prior_makes_the_steady_state_forward_pass_that_of_the_time_varying_filter(problem):
    settings = {"length_scale": 4e-3, "force_variance": 50.0, "measurement_variance": problem.R}
    system = control.ss(problem.A, problem.B, problem.C, problem.D, DT)
    default = estimate(system, problem.y, method="gplfm-smoother", **settings)
    model = latent_force_model(problem, kernel="matern52", length_scale=4e-3, force_variance=50.0)
    prior = steady_state(model).predicted_covariance     # given, so the time-varying filter runs from it
    given = estimate(system, problem.y, method="gplfm-smoother", P0=prior, **settings)
    scale = np.sqrt(np.mean(given.input_estimate**2))
    # The two differ by the round-off of a covariance recursion held at its fixed point.
    np.testing.assert_allclose(default.input_estimate, given.input_estimate, rtol=0, atol=1e-8 * scale)
    np.testing.assert_allclose(default.input_std, given.input_std, rtol=1e-6)



@pytest.mark.parametrize(("samples", "states"), [(7, 3), (1001, 5), (3001, 40)])
def test_the_blocked_state_recursion_is_the_plain_one(samples, states):
    # 40 states: blocks longer than sqrt(samples), so that each product stays small.
    rng = np.random.default_rng(states)
    F = rng.standard_normal((states, states))
    F *= 0.97 / np.max(np.abs(np.linalg.eigvals(F)))
    forcing = rng.standard_normal((samples, states))
    z, plain = np.zeros(states), np.empty((samples, states))
    for k in range(samples):
        plain[k] = z
        z = F @ z + forcing[k]
    # Round-off of sums of up to a few hundred terms of a stable recursion.
    np.testing.assert_allclose(gplfm._predicted_states(F, forcing), plain, rtol=0, atol=1e-12 * np.abs(plain).max())
