"""Tests of the bound-constrained QP solver on a factorised KKT matrix (vbitools.estimation._active_set).

Reference: the Karush-Kuhn-Tucker conditions, which for a strictly convex QP
are necessary and sufficient. For the active set a solver returns, the KKT
system with the active bounds as equalities is assembled densely and solved
by numpy; its bound multipliers must have the signs of an optimum and the
free variables must meet their bounds. That proves the set optimal, and the
solver's minimiser must equal the dense solution.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse
import scipy.sparse.linalg

from vbitools.estimation._active_set import SchurActiveSet


def random_box_qp(seed: int, n_z: int = 40, n_eq: int = 12, n_bounded: int = 26):
    """Strictly convex QP min 1/2 z^T H z + g^T z, A z = b, |z_i| <= 0.3 on n_bounded variables.

    n_bounded <= n_z - n_eq: any set of active bounds is independent of the equalities.
    """
    rng = np.random.default_rng(seed)
    factor = rng.normal(size=(n_z, n_z))
    H = factor @ factor.T / n_z + 0.1 * np.eye(n_z)
    g = rng.normal(scale=3.0, size=n_z)            # an unconstrained minimiser far outside the box
    A = rng.normal(size=(n_eq, n_z))
    b = rng.normal(scale=0.1, size=n_eq)
    bounded = np.sort(rng.choice(n_z, size=n_bounded, replace=False))
    lower, upper = np.full(n_bounded, -0.3), np.full(n_bounded, 0.3)
    upper[:3] = np.inf                              # a few one-sided bounds
    return H, g, A, b, bounded, lower, upper


def kkt_certificate(H, g, A, b, bounded, lower, upper, low, high):
    """Dense solution with the bounds of (low, high) as equalities; asserts that the set is optimal."""
    n_z, n_eq = H.shape[0], A.shape[0]
    active = np.r_[bounded[low], bounded[high]]
    values = np.r_[lower[low], upper[high]]
    fixed = np.zeros((active.size, n_z))
    fixed[np.arange(active.size), active] = 1.0
    kkt = np.block([[H, A.T, fixed.T],
                    [A, np.zeros((n_eq, n_eq + active.size))],
                    [fixed, np.zeros((active.size, n_eq + active.size))]])
    solution = np.linalg.solve(kkt, np.r_[-g, b, values])
    z, gradient = solution[:n_z], -solution[n_z + n_eq:]   # gradient H z + g + A^T lambda on the set
    n_low = int(np.count_nonzero(low))
    assert np.all(gradient[:n_low] >= 0) and np.all(gradient[n_low:] <= 0)
    free = ~(low | high)
    # Free variables within their bounds (to round-off of the dense solve, 1e-12).
    assert np.all(z[bounded[free]] >= lower[free] - 1e-12) and np.all(z[bounded[free]] <= upper[free] + 1e-12)
    return z


def factorised(H, A):
    kkt = scipy.sparse.csc_matrix(np.block([[H, A.T], [A, np.zeros((A.shape[0], A.shape[0]))]]))
    return kkt, scipy.sparse.linalg.splu(kkt)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_primal_dual_and_dual_active_set_reach_the_kkt_optimum(seed):
    H, g, A, b, bounded, lower, upper = random_box_qp(seed)
    kkt, factors = factorised(H, A)
    rhs = np.r_[-g, b]
    unconstrained = factors.solve(rhs)
    solver = SchurActiveSet(kkt, factors, bounded)
    w, (low, high) = solver.solve(rhs, unconstrained, lower, upper)
    assert np.count_nonzero(low | high) >= 5            # the bounds matter
    reference = kkt_certificate(H, g, A, b, bounded, lower, upper, low, high)
    # Two direct solves of one well-conditioned system (cond ~ 1e3): 1e-10 relative.
    np.testing.assert_allclose(w[:H.shape[0]], reference, rtol=0, atol=1e-10 * np.max(np.abs(reference)))
    # The dual method from the empty set (the unconstrained minimiser) finds the same set.
    none = np.zeros(bounded.size, dtype=bool)
    dual_low, dual_high = solver.dual_active_set(unconstrained[bounded], lower, upper, none, none)
    np.testing.assert_array_equal(dual_low, low)
    np.testing.assert_array_equal(dual_high, high)


@pytest.mark.parametrize("seed", [3, 4])
def test_a_wrong_warm_start_still_ends_at_the_optimum(seed):
    # Every bounded variable started at its upper bound: most of that set is wrong.
    H, g, A, b, bounded, lower, upper = random_box_qp(seed)
    kkt, factors = factorised(H, A)
    rhs = np.r_[-g, b]
    unconstrained = factors.solve(rhs)
    solver = SchurActiveSet(kkt, factors, bounded)
    start = (np.zeros(bounded.size, dtype=bool), np.isfinite(upper))
    w, (low, high) = solver.solve(rhs, unconstrained, lower, upper, start)
    reference = kkt_certificate(H, g, A, b, bounded, lower, upper, low, high)
    np.testing.assert_allclose(w[:H.shape[0]], reference, rtol=0, atol=1e-10 * np.max(np.abs(reference)))


@pytest.mark.parametrize("seed", [0, 5])
def test_the_dual_method_finishes_from_where_the_primal_dual_iteration_stopped(seed, monkeypatch):
    # One primal-dual iteration only (as where its sets cycle): the dual method continues from
    # that iteration's set, which is neither empty nor optimal, and must reach the optimum.
    import vbitools.estimation._active_set as active_set

    monkeypatch.setattr(active_set, "ACTIVE_SET_ITERATIONS", 1)
    monkeypatch.setattr(active_set, "_box_active_set", lambda *args: None)   # no reduced-problem start
    H, g, A, b, bounded, lower, upper = random_box_qp(seed)
    kkt, factors = factorised(H, A)
    rhs = np.r_[-g, b]
    unconstrained = factors.solve(rhs)
    solver = SchurActiveSet(kkt, factors, bounded)
    called = []
    dual = solver.dual_active_set
    monkeypatch.setattr(solver, "dual_active_set", lambda *args: called.append(args) or dual(*args))
    w, (low, high) = solver.solve(rhs, unconstrained, lower, upper)
    assert len(called) == 1 and np.any(called[0][3] | called[0][4])
    reference = kkt_certificate(H, g, A, b, bounded, lower, upper, low, high)
    np.testing.assert_allclose(w[:H.shape[0]], reference, rtol=0, atol=1e-10 * np.max(np.abs(reference)))


@pytest.mark.parametrize("seed", [6, 7, 8])
def test_the_reduced_problem_gives_the_optimal_sets_from_any_start(seed, monkeypatch):
    # The box-constrained problem in the bounded variables (their precision matrix), with the
    # primal-dual rule stopped at once so that the primal active-set method does the work from a
    # wrong start (every bound at its upper side): its sets must pass the dense KKT certificate.
    import vbitools.estimation._active_set as active_set

    monkeypatch.setattr(active_set, "BOX_ITERATIONS", 1)
    H, g, A, b, bounded, lower, upper = random_box_qp(seed)
    kkt, factors = factorised(H, A)
    rhs = np.r_[-g, b]
    unconstrained = factors.solve(rhs)
    solver = SchurActiveSet(kkt, factors, bounded)
    precision = solver._precision()
    start = (np.zeros(bounded.size, dtype=bool), np.isfinite(upper))
    low, high = active_set._box_active_set(precision, unconstrained[bounded], lower, upper, *start)
    assert np.count_nonzero(low | high) >= 5
    kkt_certificate(H, g, A, b, bounded, lower, upper, low, high)
