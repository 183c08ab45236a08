"""Tests of the stage-wise MHE window QP and its back-ends (vbitools.estimation.qp).

References are independent: the window problem written out densely here,
sample by sample, in the earlier variable order ``[xi, e_0..e_{L-1},
x_0..x_L]``, and its KKT system solved by numpy with the active bounds as
equalities (for a strictly convex QP the KKT conditions are necessary and
sufficient, so multipliers of the right signs prove the set optimal).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse.linalg
from scipy.signal import dlsim

from vbitools.modelling import contact_point as contact_model
from vbitools.physics import vehicles
from vbitools.estimation import estimate, mhe
from vbitools.estimation._active_set import SchurActiveSet
from vbitools.estimation.akf import kalman_setup
from vbitools.estimation.qp import ActiveSetBackend, CasadiBackend, KKTFactors, WindowQP, square_root

SETTINGS = dict(input_variance=1.0, state_variance=0.0, measurement_variance=1e-4)
L = 12          # window length of the small window, samples


@pytest.fixture(scope="module")
def window():
    """A small bounded window of the sprung mass (L + 1 samples, one channel missing at one sample)."""
    vehicle = vehicles.sprung_mass()
    system = contact_model.discretize(contact_model.contact_point_model(vehicle, accelerations=vehicle.dof_names),
                                      1e-3)
    rng = np.random.default_rng(5)
    inputs = np.cumsum(rng.normal(size=(L + 1, 1)), axis=0)
    _, outputs, _ = dlsim((system.A, system.B, system.C, system.D, system.dt), inputs)
    y = outputs + rng.normal(scale=1e-2, size=outputs.shape)
    y[4, 0] = np.nan
    setup = kalman_setup(system, y, **SETTINGS)
    prior_mean = rng.normal(scale=0.1, size=setup.model.n_augmented)
    qp = WindowQP(setup.model, L, square_root(setup.P0), np.isfinite(y))
    g, b = qp.vectors(y, prior_mean)
    factors = KKTFactors(qp)
    free = factors.unconstrained(g, b)
    # Input bounds at the 25/75 % quantiles of the unconstrained window: about half the inputs bind.
    lo, hi = np.quantile(qp.states(free)[:, -1], [0.25, 0.75])
    n = qp.n
    lbx, ubx = qp.variable_bounds(np.r_[np.full(n - 1, -np.inf), lo], np.r_[np.full(n - 1, np.inf), hi])
    return dict(setup=setup, y=y, prior_mean=prior_mean, qp=qp, g=g, b=b, factors=factors, free=free,
                lbx=lbx, ubx=ubx)


def dense_window(setup, y, prior_mean):
    """The window QP in the earlier order [xi, e_0..e_{L-1}, x_0..x_L], written out sample by sample."""
    model = setup.model
    A, G, R = model.A, model.G, model.R
    n = A.shape[0]
    S, L_Q = square_root(setup.P0), square_root(model.Q)
    n_xi, r = S.shape[1], L_Q.shape[1]
    n_z = n_xi + L * r + (L + 1) * n
    e = lambda j: slice(n_xi + j * r, n_xi + (j + 1) * r)               # noqa: E731
    x = lambda j: slice(n_xi + L * r + j * n, n_xi + L * r + (j + 1) * n)  # noqa: E731
    H, g = np.zeros((n_z, n_z)), np.zeros(n_z)
    H[:n_xi, :n_xi] = np.eye(n_xi)
    for j in range(L):
        H[e(j), e(j)] = np.eye(r)
    for j in range(L + 1):
        present = np.flatnonzero(np.isfinite(y[j]))
        weight = np.linalg.inv(R[np.ix_(present, present)])
        H[x(j), x(j)] = G[present].T @ weight @ G[present]
        g[x(j)] = -G[present].T @ weight @ y[j, present]
    A_eq, b = np.zeros(((L + 1) * n, n_z)), np.zeros((L + 1) * n)
    A_eq[:n, x(0)], A_eq[:n, :n_xi], b[:n] = np.eye(n), -S, prior_mean
    for j in range(L):
        rows = slice((j + 1) * n, (j + 2) * n)
        A_eq[rows, x(j + 1)], A_eq[rows, x(j)], A_eq[rows, e(j)] = np.eye(n), -A, -L_Q
    order = np.r_[np.arange(n_xi), np.concatenate([np.r_[np.arange(x(j).start, x(j).stop),
                                                         np.arange(e(j).start, e(j).stop)] for j in range(L)]),
                  np.arange(x(L).start, x(L).stop)]
    return H, g, A_eq, b, order


def dense_kkt(H, g, A_eq, b, active, values):
    """Minimiser with z[active] = values, and the bound multipliers (H z + g + A^T lambda on the set)."""
    fixed = np.zeros((active.size, H.shape[0]))
    fixed[np.arange(active.size), active] = 1.0
    n_eq = A_eq.shape[0]
    kkt = np.block([[H, A_eq.T, fixed.T],
                    [A_eq, np.zeros((n_eq, n_eq + active.size))],
                    [fixed, np.zeros((active.size, n_eq + active.size))]])
    solution = np.linalg.solve(kkt, np.r_[-g, b, values])
    return solution[:H.shape[0]], -solution[H.shape[0] + n_eq:]


def test_the_stage_wise_qp_is_the_window_problem_in_stage_order(window):
    # Same problem, other order: z_stage = z_old[order]. Entries agree to round-off of the
    # weight products (the same arithmetic in another sequence: 1e-12 relative).
    H, g, A_eq, b, order = dense_window(window["setup"], window["y"], window["prior_mean"])
    qp = window["qp"]
    np.testing.assert_allclose(qp.H.toarray(), H[np.ix_(order, order)], rtol=1e-12, atol=1e-12 * np.abs(H).max())
    np.testing.assert_allclose(qp.A_eq.toarray(), A_eq[:, order], rtol=1e-12, atol=0)
    np.testing.assert_allclose(window["g"], g[order], rtol=1e-12, atol=1e-12 * np.abs(g).max())
    np.testing.assert_array_equal(window["b"], b)
    # The stage structure HPIPM is given adds up to the variables and the dynamics rows.
    stages = qp.stages
    assert sum(stages["nx"]) + sum(stages["nu"]) == qp.n_z
    assert sum(stages["nx"][1:]) + sum(stages["ng"]) == qp.A_eq.shape[0]


def test_the_bounded_window_equals_the_dense_kkt_solve_of_the_earlier_formulation(window):
    # The active-set answer on the stage-wise QP against the dense KKT system of the earlier
    # formulation with the same bounds fixed: same minimiser (two direct solves of one linear
    # system: 1e-9 relative, the window's Hessian spans eight decades), multipliers of the
    # optimal signs, free inputs strictly inside their bounds.
    qp = window["qp"]
    z, (low, high) = ActiveSetBackend(window["factors"]).solve(window["g"], window["b"], window["lbx"],
                                                               window["ubx"], window["free"])
    assert 3 <= np.count_nonzero(low | high) <= qp.L
    H, g, A_eq, b, order = dense_window(window["setup"], window["y"], window["prior_mean"])
    active_stage = np.r_[np.flatnonzero(low), np.flatnonzero(high)]
    values = np.r_[window["lbx"][low], window["ubx"][high]]
    z_dense, multipliers = dense_kkt(H, g, A_eq, b, order[active_stage], values)
    states = qp.states(z)
    assert np.max(np.abs(states - qp.states(z_dense[order]))) < 1e-9 * np.max(np.abs(states))
    n_low = np.count_nonzero(low)
    assert np.all(multipliers[:n_low] > 0) and np.all(multipliers[n_low:] < 0)
    inputs = qp.x_index[qp.n - 1::qp.n]
    free = ~(low | high)[inputs]
    assert np.all((z_dense[order][inputs][free] > window["lbx"][inputs][free])
                  & (z_dense[order][inputs][free] < window["ubx"][inputs][free]))


# Largest state difference to the active-set answer on this window, relative to the largest state:
# HPIPM and qpOASES agree to round-off (tolerance 1e-10, two decades of room); OSQP's ADMM stops at
# 2.5e-2 (measured, tolerances 1e-10 and polished; the window's Hessian spans eight decades), so it
# is checked to 0.1 only.
@pytest.mark.parametrize("solver, tolerance", [("hpipm", 1e-10), ("qpoases", 1e-10), ("osqp", 0.1)])
def test_each_casadi_backend_gives_the_window_solution(window, solver, tolerance):
    qp = window["qp"]
    z_exact, _ = ActiveSetBackend(window["factors"]).solve(window["g"], window["b"], window["lbx"], window["ubx"],
                                                           window["free"])
    z = CasadiBackend(qp, solver).solve(window["g"], window["b"], window["lbx"], window["ubx"], window["free"])
    states = qp.states(z)
    assert np.all((z >= window["lbx"]) & (z <= window["ubx"]))
    assert np.max(np.abs(states - qp.states(z_exact))) < tolerance * np.max(np.abs(qp.states(z_exact)))


def test_a_degenerate_window_is_solved_by_hpipm(window):
    # Every state fixed (lower = upper) on a trajectory of the model: the bounds are consistent but
    # far more than the window's degrees of freedom, so the active bounds are linearly dependent on
    # the equalities and the active-set method declines (S_W singular). The answer is known: the
    # states are the trajectory, and xi and e the unique noises that produce it (S and L_Q have
    # full column rank). HPIPM meets it to 1e-7 relative (measured 1e-10).
    qp, setup = window["qp"], window["setup"]
    model = setup.model
    rng = np.random.default_rng(9)
    S, L_Q = square_root(setup.P0), square_root(model.Q)
    xi, noise = rng.normal(size=S.shape[1]), rng.normal(size=(qp.L, L_Q.shape[1]))
    x = [window["prior_mean"] + S @ xi]
    for j in range(qp.L):
        x.append(model.A @ x[-1] + L_Q @ noise[j])
    trajectory = np.zeros(qp.n_z)
    trajectory[:S.shape[1]] = xi
    trajectory[qp.x_index] = np.ravel(x)
    trajectory[qp.e_index] = noise.ravel()
    lbx, ubx = np.full(qp.n_z, -np.inf), np.full(qp.n_z, np.inf)
    lbx[qp.x_index] = ubx[qp.x_index] = trajectory[qp.x_index]
    assert ActiveSetBackend(window["factors"]).solve(window["g"], window["b"], lbx, ubx, window["free"]) is None
    z = CasadiBackend(qp, "hpipm").solve(window["g"], window["b"], lbx, ubx, window["free"])
    assert np.max(np.abs(z - trajectory)) < 1e-7 * np.max(np.abs(trajectory))


def test_degenerate_moving_windows_go_to_hpipm_within_the_bounds():
    # State and input bounds together with state_variance = 0 (suspension states and the input at
    # the 45/55 % quantiles of the filter's estimate of 300 samples), over the first 60 samples: some
    # windows' active bounds are dependent on the equalities; those go to HPIPM (they went to
    # ProxQP, minutes each), the others stay with the active-set method. Every window solved by
    # HPIPM alone gives the same estimates (HPIPM meets the active-set answer to about 1e-10),
    # tolerance 1e-7.
    vehicle = vehicles.sprung_mass()
    system = contact_model.discretize(contact_model.contact_point_model(vehicle, accelerations=vehicle.dof_names),
                                      1e-3)
    rng = np.random.default_rng(7)
    inputs = np.cumsum(rng.normal(size=(1500, 1)), axis=0)
    _, outputs, _ = dlsim((system.A, system.B, system.C, system.D, system.dt), inputs)
    y = (outputs + rng.normal(scale=1e-2, size=outputs.shape))[:300]
    free = estimate(system, y, method="akf", **SETTINGS)     # the unconstrained MHE (tests/test_mhe.py)
    bounds = dict(state_bounds=np.quantile(free.states, [0.45, 0.55], axis=0).T.tolist(),
                  input_bounds=list(np.quantile(free.input_estimate, [0.45, 0.55])))
    mixed = estimate(system, y[:60], method="mhe", horizon=10, **bounds, **SETTINGS)
    record = mixed.details["mhe"]
    assert 0 < record.fallback_windows < record.constrained_windows
    assert record.solvers_run == ("active-set", "hpipm")
    hpipm = estimate(system, y[:60], method="mhe", horizon=10, solver="hpipm", **bounds, **SETTINGS)
    both = [np.column_stack([result.states, result.input_estimate]) for result in (mixed, hpipm)]
    assert np.max(np.abs(both[0] - both[1])) < 1e-7 * np.max(np.abs(both[1]))
    lower, upper = np.array(bounds["input_bounds"])
    assert np.all((mixed.input_estimate >= lower) & (mixed.input_estimate <= upper))


def _kkt_rows(qp, bounded):
    """Rows ``bounded`` of the inverse KKT matrix, by numpy's dense inverse (the reference)."""
    return np.linalg.inv(qp.kkt.toarray())[bounded]


@pytest.mark.parametrize("change", ["arrival", "growth"])
def test_schur_columns_from_the_window_before_equal_the_inverse_kkt_matrix(window, change):
    # A window whose arrival covariance changed (same length), or a start-up window one sample
    # longer than the one before (same arrival), takes the columns K^-1 E_B^T of its bounded
    # variables from the earlier window's by a low-rank change (mhe._arrival_change,
    # mhe._growth_change) instead of a solve per column. Reference: numpy's dense inverse of the
    # window's KKT matrix. Both are refined (a refined solve with the 2n changed indices; the earlier
    # columns refined): they agree to 1e-15 relative here (measured); 1e-9 leaves room.
    setup, y = window["setup"], window["y"]
    present = np.isfinite(y)
    S = mhe._arrival_factor(setup.P0)
    if change == "arrival":
        # Another arrival covariance of the same window: one Kalman prediction step from P0.
        model = setup.model
        P = model.A @ setup.P0 @ model.A.T + model.Q
        before, after = WindowQP(model, L, S, present), WindowQP(model, L, mhe._arrival_factor(P), present)
        update = mhe._arrival_change
        argument = S
    else:
        before, after = WindowQP(setup.model, L - 1, S, present[:-1]), WindowQP(setup.model, L, S, present)
        update = mhe._growth_change
        argument = before

    def bounded(qp):
        return qp.x_index.reshape(qp.L + 1, qp.n)[:, -1]       # the input at every sample

    earlier = SchurActiveSet(before.kkt, scipy.sparse.linalg.splu(before.kkt), bounded(before))
    rows = earlier.refined_rows(bounded(before))
    fitted = update(after, (rows, True, 0), argument)(bounded(after))
    assert fitted is not None
    later = SchurActiveSet(after.kkt, scipy.sparse.linalg.splu(after.kkt), bounded(after), update=fitted)
    later._compute_columns(np.arange(bounded(after).size))
    assert later.dense_ready()                 # refined from the first problem on
    reference = _kkt_rows(after, bounded(after))
    assert np.max(np.abs(later.full_rows() - reference)) < 1e-9 * np.max(np.abs(reference))
