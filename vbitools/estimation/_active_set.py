"""Bound-constrained QP on a fixed KKT factorisation: a primal-dual active-set method with a Schur complement.

The problem is

.. math::

    \\min_{\\mathbf z}\\; \\tfrac12\\mathbf z^T\\mathbf H\\mathbf z + \\mathbf g^T\\mathbf z
    \\quad\\text{s.t.}\\quad \\mathbf A\\mathbf z = \\mathbf b,\\qquad
    l_i \\le z_i \\le u_i \\;(i \\in \\mathcal B),

whose equality-constrained KKT matrix :math:`\\mathbf K = [\\mathbf H,\\,
\\mathbf A^T;\\, \\mathbf A,\\, \\mathbf 0]` is factorised once (sparse LU).
Fixing the variables of an active set :math:`\\mathcal W \\subseteq
\\mathcal B` at their bounds :math:`\\mathbf v` adds the rows
:math:`\\mathbf E_{\\mathcal W}\\mathbf z = \\mathbf v`; with
:math:`\\mathbf w = [\\mathbf z; \\boldsymbol\\lambda]` the extended system

.. math::

    \\begin{bmatrix}\\mathbf K & \\mathbf E_{\\mathcal W}^T\\\\ \\mathbf E_{\\mathcal W} & \\mathbf 0\\end{bmatrix}
    \\begin{bmatrix}\\mathbf w\\\\ \\boldsymbol\\nu\\end{bmatrix}
    = \\begin{bmatrix}\\mathbf r\\\\ \\mathbf v\\end{bmatrix}

is solved through the Schur complement :math:`\\mathbf S_{\\mathcal W} =
\\mathbf E_{\\mathcal W}\\mathbf K^{-1}\\mathbf E_{\\mathcal W}^T` (the
:math:`|\\mathcal W| \\times |\\mathcal W|` block of the posterior covariance
of the bounded variables): :math:`\\mathbf S_{\\mathcal W}\\boldsymbol\\nu =
\\mathbf E_{\\mathcal W}\\mathbf w_0 - \\mathbf v` with :math:`\\mathbf w_0 =
\\mathbf K^{-1}\\mathbf r` (the unconstrained minimiser), then
:math:`\\mathbf w = \\mathbf w_0 - \\mathbf K^{-1}\\mathbf E_{\\mathcal W}^T
\\boldsymbol\\nu`. The columns :math:`\\mathbf K^{-1}\\mathbf e_i` are
computed from the cached factors the first time variable :math:`i` enters
an active set and kept (only their rows in :math:`\\mathcal B`), so a
sequence of problems with the same :math:`\\mathbf K` (the windows of a
stationary record) pays for each column once; an iteration of the
active-set method is then a dense solve of size :math:`|\\mathcal W|`, or,
with most bounded variables fixed, of the size of the free ones (from the
inverse of the whole block, :meth:`SchurActiveSet._schur_solver`).

The active set is updated by the primal-dual active-set rule of
Hintermueller, Ito & Kunisch [1]_ with the bound multipliers
:math:`\\mu_{\\mathcal W} = -\\boldsymbol\\nu` (:math:`\\mu = \\mathbf
H\\mathbf z + \\mathbf g + \\mathbf A^T\\boldsymbol\\lambda`, zero off the
set), in its limit of a large weight :math:`c`: a free variable that
violates a bound enters the set at that bound, a fixed one whose multiplier
has the wrong sign (:math:`\\mu_i \\le 0` at a lower bound, :math:`\\mu_i
\\ge 0` at an upper one) leaves it, and an unchanged set is optimal (the
KKT conditions hold). (With a weight :math:`c \\sim 1` a variable can jump
between its two bounds for ever; measured on the two-axle windows.) With
more than half the bounded variables in the starting set, the set is first
found on the reduced problem in the bounded variables alone (their
precision matrix, :func:`_box_active_set`: dense steps of the size of the
bounded variables, no solve with the factors), and the rule then checks it
with the factors, normally settling at once. From a
warm start the rule settles in a few iterations; where it cycles
(windows with nearly every variable at one of its bounds), the dual
active-set method of Goldfarb and Idnani (:meth:`SchurActiveSet.dual_active_set`)
continues from its last set and terminates. The answer of the final set is
:math:`\\mathbf w = \\mathbf K^{-1}(\\mathbf r - \\mathbf E_{\\mathcal
W}^T\\boldsymbol\\nu)` from the factors, or, from a matrix's second problem
on (when the whole columns :math:`\\mathbf K^{-1}\\mathbf e_i` are kept)
and given the whole unconstrained solution :math:`\\mathbf w_0`,
:math:`\\mathbf w_0 - \\mathbf K^{-1}\\mathbf E_{\\mathcal W}^T\\boldsymbol\\nu`,
a product without a refinement step (the multipliers fix the active
variables through the same columns; a refinement with K alone moved the
answer away from the exact minimiser, by 1e-5 of the states on noise-free
two-axle windows). A matrix that differs from one whose columns are kept by
a low-rank change :math:`\\mathbf P\\mathbf M\\mathbf P^T` (``update``:
another arrival covariance, or one more sample) takes its columns from
those, :math:`\\mathbf K^{-1}\\mathbf E^T = \\mathbf K_{old}^{-1}\\mathbf
E^T - (\\mathbf K^{-1}\\mathbf P)\\mathbf M(\\mathbf P^T\\mathbf
K_{old}^{-1}\\mathbf E^T)`, one solve with the |P| columns of
:math:`\\mathbf P`. Every solve with the factors
takes one step of iterative refinement (the window KKT matrices span many
decades), except the columns for the first problem with a matrix: the
start-up windows of a record each have a matrix of their own, so those
columns come from a plain solve and the multipliers take one refinement
step on the extended system instead; a second problem with the matrix
refines the columns it uses (one more solve, from the kept first ones).

References
----------
.. [1] M. Hintermueller, K. Ito and K. Kunisch, "The primal-dual active set
   strategy as a semismooth Newton method", SIAM J. Optim. 13 (2003) 865-888.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.linalg import blas, lapack

__all__ = ["ACTIVE_SET_ITERATIONS", "ColumnUpdate", "SchurActiveSet"]

#: Iterations of the primal-dual active-set rule after which the dual method takes over.
ACTIVE_SET_ITERATIONS = 30
#: Most low-rank updates of refined columns in a row (SchurActiveSet's ``update``) before the next
#: matrix's columns are refined by a solve again.
UPDATE_DEPTH = 64
# A first problem with at most this many bounded variables computes its columns refined.
_REFINED_FIRST = 8
#: Iterations of the primal-dual rule on the reduced problem before its primal active-set method.
BOX_ITERATIONS = 30
# The dual method stops when no bound is violated by more than this fraction of the bound
# interval (its round-off; an interval without a finite width counts as 1).
_VIOLATION_TOLERANCE = 1e-12


class ColumnUpdate(NamedTuple):
    """The kept columns of an earlier KKT matrix and its low-rank change, K = K_old + P M P^T.

    Attributes
    ----------
    columns : ndarray, shape (len(bounded), n_kkt)
        Whole columns :math:`\\mathbf K_{old}^{-1}\\mathbf e_i` of the bounded variables, as rows.
    index : ndarray of int
        The indices :math:`\\mathbf P` of the change (into the KKT matrix).
    change : ndarray, shape (len(index), len(index))
        The symmetric block :math:`\\mathbf M` of the change.
    refined : bool
        Whether ``columns`` are refined (else a first problem's plain solves).
    depth : int
        Updates in a row that the refined ``columns`` came from.
    owned : bool
        Whether ``columns`` were made for this matrix alone (then updated in place).
    """

    columns: np.ndarray
    index: np.ndarray
    change: np.ndarray
    refined: bool
    depth: int
    owned: bool


class SchurActiveSet:
    """Bounded minimiser on a factorised KKT matrix, for one matrix and many right-hand sides.

    Parameters
    ----------
    kkt : scipy.sparse matrix, shape (n_kkt, n_kkt)
        The KKT matrix :math:`\\mathbf K` of the equality-constrained problem
        (variables first, then the equality multipliers).
    factors : scipy.sparse.linalg.SuperLU
        Its LU factorisation.
    bounded : ndarray of int
        Indices :math:`\\mathcal B` of the variables that have a finite bound.
    update : ColumnUpdate, optional
        The columns of an earlier matrix that this one changes by low rank: the first
        problem's columns then come from them (``_updated_columns``).
    """

    def __init__(self, kkt, factors, bounded: np.ndarray, update: ColumnUpdate | None = None):
        self.kkt, self.factors = kkt, factors
        if update is not None and update.refined and update.depth >= UPDATE_DEPTH:
            # Refined columns carry the error of every update before: after UPDATE_DEPTH of them,
            # these are taken as rough, and a second problem refines them.
            update = update._replace(refined=False)
        self._update = update
        self._update_solve = None
        # Updates since refined columns were last computed by solves (their error grows by about
        # 1e-10 relative per update on the two-axle windows, 7e-9 after 80).
        self.depth = 0 if update is None or not update.refined else update.depth + 1
        self.bounded = np.asarray(bounded, dtype=np.intp)
        size = self.bounded.size
        # Rows B of K^-1 e_i, stored as row i (K is symmetric: a row per variable keeps the memory
        # touched to the variables that were ever active), filled when first needed.
        self._rows = np.empty((size, size))
        self._known = np.zeros(size, dtype=bool)
        # Columns from a plain LU solve (first problem with this matrix); a later problem
        # recomputes those it uses with refinement, so a matrix used once pays half.
        self._rough = np.zeros(size, dtype=bool)
        self._problems = 0
        self._precision_matrix = None
        # Whole refined columns K^-1 e_i (row i), kept from a matrix's second problem on (a
        # matrix used again is a stationary record's): the final answer is then a product.
        self._full = None
        # Whole rough columns (row i) of the first problem, so that a second problem refines them
        # with one more solve instead of two; dropped by release_rough (the matrix no longer used).
        self._rough_full = None

    def solve_kkt(self, rhs: np.ndarray) -> np.ndarray:
        """:math:`\\mathbf K^{-1}` times ``rhs`` (a vector or columns), with one step of iterative refinement.

        Parameters
        ----------
        rhs : ndarray, shape (n_kkt,) or (n_kkt, k)
            Right-hand side(s).

        Returns
        -------
        ndarray
            The solution(s), same shape as ``rhs``.
        """
        solution = self.factors.solve(rhs)
        # The window KKT matrices span many decades; a plain LU solve loses digits.
        solution += self.factors.solve(rhs - self.kkt @ solution)
        return solution

    def _schur_columns(self, positions: np.ndarray) -> np.ndarray:
        """Rows B of K^-1 e_i for the bounded variables at ``positions`` (indices into B)."""
        self._compute_columns(positions)
        return self._rows[positions].T

    def _compute_columns(self, positions: np.ndarray) -> None:
        """Compute the columns of ``positions`` not yet known (or known without refinement only)."""
        missing = positions[~self._known[positions] | (self._rough[positions] & (self._problems > 1))]
        if missing.size and self._update is not None and (self._update.refined or self._problems <= 1):
            # From the columns of the matrix before (_updated_columns). From refined ones, with a
            # refined solve, as accurate as refined columns (measured on the two-axle windows:
            # 1e-10 relative, as a refined solve), so kept as refined from the first problem on.
            refined = self._update.refined
            rows = self._updated_columns(missing)
            store = self._full if refined else self._rough_full
            if store is None:
                # All columns at once (the usual case) are kept as computed, without a copy.
                store = rows if missing.size == self.bounded.size else np.zeros((self.bounded.size, self.kkt.shape[0]))
                if refined:
                    self._full = store
                else:
                    self._rough_full = store
            if store is not rows:
                store[missing] = rows
            self._rows[missing] = rows[:, self.bounded]
            self._known[missing] = True
            self._rough[missing] = not refined
            self._precision_matrix = None
            if self._known.all():
                self._update = self._update_solve = None     # the earlier matrix's columns are not kept
        elif missing.size:
            unit = np.zeros((self.kkt.shape[0], missing.size))
            unit[self.bounded[missing], np.arange(missing.size)] = 1.0
            # A first problem's columns are rough, except for a matrix with few bounded variables
            # (cheap either way): the windows grown from it then keep refined columns.
            rough = self._problems <= 1 and self.bounded.size > _REFINED_FIRST
            if rough:
                columns = self.factors.solve(unit)
                if self._rough_full is None:
                    self._rough_full = np.zeros((self.bounded.size, self.kkt.shape[0]))   # (products use all rows)
                self._rough_full[missing] = columns.T
            else:
                # solve_kkt's two solves, the first of them kept from the first problem if it was made.
                kept = self._rough[missing] if self._rough_full is not None else np.zeros(missing.size, dtype=bool)
                columns = np.empty_like(unit)
                if np.any(kept):
                    columns[:, kept] = self._rough_full[missing[kept]].T
                if not np.all(kept):
                    columns[:, ~kept] = self.factors.solve(unit[:, ~kept])
                columns += self.factors.solve(unit - self.kkt @ columns)
            self._rows[missing] = columns[self.bounded].T
            if not rough:
                if self._full is None:
                    self._full = np.zeros((self.bounded.size, self.kkt.shape[0]))
                self._full[missing] = columns.T
            self._known[missing] = True
            self._rough[missing] = rough
            self._precision_matrix = None         # from the new columns when next needed

    def _updated_columns(self, positions: np.ndarray) -> np.ndarray:
        """Whole columns of ``positions`` (as rows) from those of K_old: K^-1 = K_old^-1 - K^-1 P M P^T K_old^-1.

        With the columns :math:`\\mathbf C_{old} = \\mathbf K_{old}^{-1}\\mathbf E^T` kept,
        :math:`\\mathbf K^{-1}\\mathbf E^T = \\mathbf C_{old} - (\\mathbf K^{-1}\\mathbf P)
        \\mathbf M (\\mathbf P^T\\mathbf C_{old})`: one solve with |P| right-hand sides (the
        arrival's: 2 n for a window whose arrival covariance changed) instead of one per column.
        From rough columns the result is as accurate as a plain solve (rough, refined by a second
        problem); from refined ones, with a refined solve, as a refined solve.
        """
        old, index, change, refined, _, owned = self._update
        if self._update_solve is None:
            unit = np.zeros((self.kkt.shape[0], index.size))
            unit[index, np.arange(index.size)] = 1.0
            self._update_solve = self.solve_kkt(unit) if refined else self.factors.solve(unit)
        # A copy of the rows (the earlier matrix's stay as they are), all of them (positions 0, 1, ...)
        # or those asked for.
        if positions.size != old.shape[0]:
            rows = old[positions]
        else:
            rows = old if owned else old.copy()     # owned: made for this matrix alone (then dropped)
        # As rows: C_old^T - (P^T C_old)^T M^T (K^-1 P)^T with M symmetric, in place: the columns
        # C^T (Fortran order) -= (K^-1 P) (M P^T C_old).
        return blas.dgemm(-1.0, self._update_solve, change @ rows[:, index].T, beta=1.0, c=rows.T,
                          overwrite_c=True).T

    def whole_columns(self):
        """``(columns, refined, depth)``: the whole columns of all bounded variables (as rows: refined if kept
        so, else those of the first problem), or None if some were never computed or were dropped."""
        if not self._known.all():
            return None
        if self._full is not None and not self._rough.any():
            return self._full, True, self.depth
        if self._rough_full is not None and self._rough.all():
            return self._rough_full, False, 0
        return None

    def release_rough(self, everything: bool = False) -> None:
        """Drop the whole rough columns kept for a second problem (call when the matrix is no longer in use),
        and with ``everything`` the whole refined ones too (a later problem then solves with the factors)."""
        self._rough_full = None       # a later problem recomputes the rough columns it uses afresh
        self._update = self._update_solve = None
        if everything:
            self._full = None

    def _precision(self):
        """Inverse of the matrix of all columns (the precision of the bounded variables), or None."""
        if self._precision_matrix is None:
            factor = _cholesky(self._schur_columns(np.arange(self.bounded.size)))
            self._precision_matrix = (False if factor is None
                                      else _symmetric(_cholesky_solve(factor, np.eye(self.bounded.size))))
        return None if self._precision_matrix is False else self._precision_matrix

    def _schur_solver(self, active: np.ndarray):
        """A function r -> S_W^-1 r for the set ``active`` (indices into B), or None if S_W is singular.

        With more than half the bounded variables fixed, S_W^-1 comes from
        the precision matrix :math:`\\boldsymbol\\Lambda = \\mathbf
        S_{\\mathcal B}^{-1}` (computed once per matrix) and the small block
        of the free variables :math:`\\mathcal F`: :math:`\\mathbf
        S_{\\mathcal W}^{-1} = \\boldsymbol\\Lambda_{\\mathcal W\\mathcal W} -
        \\boldsymbol\\Lambda_{\\mathcal W\\mathcal F}\\boldsymbol\\Lambda_{\\mathcal
        F\\mathcal F}^{-1}\\boldsymbol\\Lambda_{\\mathcal F\\mathcal W}`; else
        from the Cholesky factor of :math:`\\mathbf S_{\\mathcal W}` itself.
        """
        size = self.bounded.size
        if 2 * active.size > size:
            precision = self._precision()
            if precision is not None:
                free = np.ones(size, dtype=bool)
                free[active] = False
                free = np.flatnonzero(free)
                free_rows = precision[free]
                free_factor = _cholesky(free_rows[:, free]) if free.size else None
                if free_factor is not None or not free.size:
                    def solve(r):
                        # delta = S_B nu padded: r on W, -Lambda_FF^-1 Lambda_FW r on F; nu = (Lambda delta)_W.
                        delta = np.zeros((size,) + r.shape[1:])
                        delta[active] = r
                        if free.size:
                            delta[free] = -_cholesky_solve(free_factor, free_rows @ delta)
                        return (precision @ delta)[active]
                    return solve
        self._compute_columns(active)
        factor = _cholesky(self._rows[np.ix_(active, active)])
        if factor is None:
            return None
        return lambda r: _cholesky_solve(factor, r)

    def _fixed(self, z0: np.ndarray, active: np.ndarray, values: np.ndarray):
        """Bounded variables and multipliers nu with the variables ``active`` fixed at ``values``.

        Returns ``(z, nu)``, or ``None`` if S_W is not positive definite (the fixed variables are
        dependent on the equalities).
        """
        z = z0.copy()
        if not active.size:
            return z, np.empty(0)
        schur_solve = self._schur_solver(active)
        if schur_solve is None:
            return None
        self._compute_columns(active)
        nu = schur_solve(z0[active] - values)
        # One refinement step on S_W nu = z0_W - v with S_W from the columns themselves (the
        # solve from the precision matrix loses digits to its explicit inverse).
        nu += schur_solve(z0[active] - values - self._times_columns(active, nu)[active])
        z -= self._times_columns(active, nu)
        z[active] = values
        return z, nu

    def _times_columns(self, active: np.ndarray, nu: np.ndarray) -> np.ndarray:
        """Rows B of K^-1 E_W^T nu (the columns of ``active`` already computed)."""
        if self._known.all():
            # All columns known: one product with the whole matrix is cheaper than gathering.
            full = np.zeros(self.bounded.size)
            full[active] = nu
            return full @ self._rows
        return nu @ self._rows[active]

    def solve(self, rhs: np.ndarray, unconstrained: np.ndarray, lower: np.ndarray, upper: np.ndarray,
              warm: tuple[np.ndarray, np.ndarray] | None = None):
        """Minimiser with the bounds.

        The primal-dual active-set iteration runs from ``warm``; if its set
        repeats (it can cycle on windows where most variables sit at one of
        their bounds) or does not settle within :data:`ACTIVE_SET_ITERATIONS`
        iterations, the dual active-set method (:meth:`dual_active_set`)
        continues from its last set, which terminates.

        Parameters
        ----------
        rhs : ndarray, shape (n_kkt,)
            Right-hand side :math:`\\mathbf r = [-\\mathbf g; \\mathbf b]` of the KKT system.
        unconstrained : ndarray, shape (n_z,) or longer
            The minimiser without bounds, :math:`\\mathbf K^{-1}\\mathbf r` (its first n_z entries;
            given whole, shape (n_kkt,), it also gives the final answer without a new solve).
        lower, upper : ndarray, shape (len(bounded),)
            Bounds of the bounded variables (infinite on a side without bound).
        warm : tuple of two bool ndarrays, optional
            Starting lower and upper active sets over the bounded variables; without it, the bounds
            the unconstrained minimiser violates.

        Returns
        -------
        tuple or None
            ``(w, (low, high))``: the solution :math:`[\\mathbf z; \\boldsymbol\\lambda]` with the
            active variables exactly at their bounds, and the final lower and upper sets (bool over
            the bounded variables); ``None`` if the active bounds are linearly dependent on the
            equalities (:math:`\\mathbf S_{\\mathcal W}` not positive definite) or the dual
            method exceeds its iteration limit.
        """
        found = self.find(np.asarray(unconstrained)[self.bounded], lower, upper, warm)
        if found is None:
            return None
        low, high, active, values, nu = found
        if not active.size:
            return self.solve_kkt(rhs), (low, high)
        # The answer of the final set: w = K^-1 (r - E_W^T nu) = w_0 - K^-1 E_W^T nu, from the
        # refined columns if kept and the whole unconstrained solution w_0 was given.
        index = self.bounded[active]
        if (self._full is not None and np.asarray(unconstrained).size == rhs.size
                and not np.any(self._rough[active])):
            padded = np.zeros(self.bounded.size)
            padded[active] = nu                   # a product with all rows: no copy of the active ones
            w = np.asarray(unconstrained) - padded @ self._full
            # No step of iterative refinement with K here: nu is consistent with the columns (it
            # puts z_W at its bounds through them), a refinement with K alone is not, and on the
            # noise-free two-axle windows it moved the window's states by 1e-5 (relative) away
            # from the exact minimiser, to which this product is within 3e-9.
            w[index] = values
            return w, (low, high)
        extended = rhs.copy()
        extended[index] -= nu
        w = self.solve_kkt(extended)
        if np.any(self._rough[active]):
            # Columns without refinement: one refinement step of nu on the extended system,
            # S_W d = E_W w - v.
            correction = self._schur_solver(active)(w[index] - values)
            if self._rough_full is not None and np.all(self._rough[active]):
                # w - K^-1 E_W^T d from the whole columns of this problem: d is a correction (the
                # columns' own error enters the answer times |d|, not |nu|), so no new solve.
                padded = np.zeros(self.bounded.size)
                padded[active] = correction       # a product with all rows: no copy of the active ones
                w -= padded @ self._rough_full
            else:
                extended[index] -= correction
                w = self.solve_kkt(extended)
        w[index] = values
        return w, (low, high)

    def find(self, z0: np.ndarray, lower: np.ndarray, upper: np.ndarray,
             warm: tuple[np.ndarray, np.ndarray] | None = None):
        """The optimal active sets and their multipliers (:meth:`solve` without the final answer).

        Parameters
        ----------
        z0 : ndarray, shape (len(bounded),)
            The bounded variables of the minimiser without bounds.
        lower, upper, warm
            As for :meth:`solve`.

        Returns
        -------
        tuple or None
            ``(low, high, active, values, nu)``: the lower and upper sets (bool over the bounded
            variables), the indices of the active ones (into the bounded variables), their bound
            values and the multipliers :math:`\\boldsymbol\\nu` of the fixed variables; ``None``
            as for :meth:`solve`.
        """
        self._problems += 1
        has_lower, has_upper = np.isfinite(lower), np.isfinite(upper)
        if warm is None:
            low, high = z0 < lower, z0 > upper
        else:
            low, high = warm[0] & has_lower, warm[1] & has_upper
        # With most bounded variables fixed (the windows where the rule below tends to cycle), the
        # reduced problem is small in its free variables; with few, the Schur solves are small.
        precision = self._precision() if 2 * np.count_nonzero(low | high) > z0.size else None
        if precision is not None:
            # The optimal sets of the reduced problem in the bounded variables alone (cheap, dense,
            # no Schur solve with the factors); the iteration below then checks them with the
            # factors, normally settling at once.
            sets = _box_active_set(precision, z0, lower, upper, low, high)
            if sets is not None:
                low, high = sets
        seen = set()
        settled = False
        for _ in range(ACTIVE_SET_ITERATIONS):
            key = low.tobytes() + high.tobytes()
            if key in seen:
                break
            seen.add(key)
            active = np.flatnonzero(low | high)
            values = np.where(low, lower, upper)[active]
            fixed = self._fixed(z0, active, values)
            if fixed is None:
                # Too many bounds for the equalities (S_W singular): start the dual method afresh.
                low, high = np.zeros_like(low), np.zeros_like(high)
                break
            z, nu = fixed
            mu = np.zeros(z0.size)
            mu[active] = -nu
            # A variable at one bound with the wrong multiplier sign is released, never moved to
            # the other bound (the rule with c = inf): with c ~ 1 a variable can flip between
            # its two bounds for ever.
            new_low = has_lower & ~high & ((mu > 0) | (~low & (z < lower)))
            new_high = has_upper & ~low & ((mu < 0) | (~high & (z > upper)))
            if np.array_equal(new_low, low) and np.array_equal(new_high, high):
                settled = True
                break
            low, high = new_low, new_high
        if not settled:
            sets = self.dual_active_set(z0, lower, upper, low, high)
            if sets is None:
                return None
            low, high = sets
            active = np.flatnonzero(low | high)
            values = np.where(low, lower, upper)[active]
            fixed = self._fixed(z0, active, values)
            if fixed is None:
                return None
            z, nu = fixed
        return low, high, active, values, nu

    def dense_ready(self) -> bool:
        """Whether every column is kept whole and refined (from a matrix's second problem on, normally)."""
        return self._full is not None and bool(self._known.all()) and not bool(self._rough.any())

    def refined_rows(self, indices: np.ndarray) -> np.ndarray:
        """Rows ``indices`` of :math:`\\mathbf K^{-1}` (whole, refined), shape (len(indices), n_kkt)."""
        unit = np.zeros((self.kkt.shape[0], len(indices)))
        unit[indices, np.arange(len(indices))] = 1.0
        return self.solve_kkt(unit).T

    def full_rows(self) -> np.ndarray:
        """The whole refined rows :math:`\\mathbf K^{-1}` of the bounded variables (:meth:`dense_ready`)."""
        return self._full

    def dual_active_set(self, z0: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                        low: np.ndarray, high: np.ndarray):
        """Optimal active sets by the dual active-set method of Goldfarb and Idnani [2]_.

        From the given sets, the bounds whose multipliers have the wrong
        sign are released until all signs are right (a dual-feasible start;
        from no bound at all if the given bounds are dependent);
        then the most violated bound :math:`p` is enforced by moving
        :math:`z_p` to it along the minimisers with the set fixed and
        :math:`z_p` prescribed, releasing on the way any bound whose
        multiplier reaches zero. The dual objective increases at every step,
        so no set repeats and the method terminates.

        Parameters
        ----------
        z0 : ndarray, shape (len(bounded),)
            Bounded variables of the unconstrained minimiser.
        lower, upper : ndarray, shape (len(bounded),)
            Their bounds.
        low, high : bool ndarray, shape (len(bounded),)
            Starting lower and upper sets.

        Returns
        -------
        tuple or None
            The optimal ``(low, high)``, or ``None`` if a bound to be added is linearly dependent
            on the equalities and the active bounds (:math:`\\mathbf S_{\\mathcal W}` singular; this
            simple form of the method does not handle that case) or the method takes more than
            ``10 len(bounded) + 100`` steps.

        References
        ----------
        .. [2] D. Goldfarb and A. Idnani, "A numerically stable dual method for solving strictly
           convex quadratic programs", Math. Program. 27 (1983) 1-33.
        """
        side = np.where(low, 1, np.where(high, -1, 0))   # +1: at the lower bound, -1: at the upper
        target = np.where(side > 0, lower, upper)
        while True:
            active = np.flatnonzero(side)
            fixed = self._fixed(z0, active, target[active])
            if fixed is None:
                side[:] = 0             # a start with dependent bounds: from the unconstrained minimiser
                continue
            z, nu = fixed
            wrong = -side[active] * nu < 0      # bound multipliers lambda = -side nu >= 0
            if not np.any(wrong):
                break
            side[active[wrong]] = 0
        width = upper - lower
        scale = np.where(np.isfinite(width) & (width > 0), width, 1.0)   # lower = upper: absolute
        tolerance = _VIOLATION_TOLERANCE * scale
        for _ in range(10 * z0.size + 100):
            violation = np.maximum(lower - z, z - upper)
            violation[side != 0] = -np.inf
            p = int(np.argmax(violation / scale))
            if violation[p] <= tolerance[p]:
                return side > 0, side < 0
            sigma = 1 if z[p] < lower[p] else -1
            goal = lower[p] if sigma > 0 else upper[p]
            prescribed = z[p]
            while True:
                active = np.flatnonzero(side)
                with_p = np.append(active, p)
                values = np.append(target[active], prescribed)
                schur_solve = self._schur_solver(with_p)
                if schur_solve is None:
                    return None
                nu = schur_solve(z0[with_p] - values)
                unit = np.zeros(with_p.size)
                unit[-1] = -sigma                # d nu / d tau, z_p = prescribed + sigma tau
                slope = schur_solve(unit)
                multiplier = -side[active] * nu[:-1]
                decrease = side[active] * slope[:-1]   # -d lambda / d tau
                full_step = abs(goal - prescribed)
                blocking = np.flatnonzero(decrease > 0)
                steps = np.maximum(multiplier[blocking], 0.0) / decrease[blocking]
                if blocking.size and np.min(steps) < full_step:
                    j = int(np.argmin(steps))
                    prescribed += sigma * steps[j]
                    side[active[blocking[j]]] = 0
                    continue
                side[p] = sigma
                target[p] = goal
                break
            active = np.flatnonzero(side)
            fixed = self._fixed(z0, active, target[active])
            if fixed is None:
                return None
            z = fixed[0]
        return None


def _box_active_set(precision: np.ndarray, z0: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                    low: np.ndarray, high: np.ndarray):
    """Optimal sets of the box-constrained problem in the bounded variables alone.

    With the other variables minimised out, the window QP is
    :math:`\\min_{\\mathbf x}\\;\\tfrac12(\\mathbf x - \\mathbf z_0)^T
    \\boldsymbol\\Lambda(\\mathbf x - \\mathbf z_0)` subject to :math:`\\mathbf l
    \\le \\mathbf x \\le \\mathbf u`, with :math:`\\boldsymbol\\Lambda =
    \\mathbf S_{\\mathcal B}^{-1}` the precision of the bounded variables; its
    gradient :math:`\\boldsymbol\\Lambda(\\mathbf x - \\mathbf z_0)` on a fixed
    variable is that variable's bound multiplier. The primal-dual rule runs
    first (it settles in a few steps from a good start); if it repeats a set,
    a primal active-set method continues from its last point projected on the
    box: a Newton step on the free variables, cut at the first bound it meets
    (which is fixed), and, at a minimiser on the free variables, the fixed
    variable with the most wrong-signed multiplier is released (ties by the
    lowest index, Bland's rule, which excludes cycling). Every matrix is at
    most the size of the bounded variables, so a step costs microseconds;
    the sets found are checked by the caller with the factors.

    Returns
    -------
    tuple or None
        ``(low, high)``, or ``None`` after ``10 len(z0) + 100`` steps or with a
        singular free block.
    """
    # (Written for few numpy calls per step: the windows take thousands of steps. np.minimum of
    # np.maximum is np.clip, without its wrapper; products and comparisons are those of the rule.)
    size = z0.size
    has_lower, has_upper = np.isfinite(lower), np.isfinite(upper)
    best, best_objective = None, np.inf
    for _ in range(BOX_ITERATIONS):
        x = _box_minimiser(precision, z0, np.where(low, lower, upper), low | high)
        if x is None:
            return None
        # The rule is not monotone (it can wander far from a nearly optimal start): it stops
        # at the first set whose point, projected on the box, is no better than the best so far.
        projected = np.minimum(np.maximum(x, lower), upper)
        d = projected - z0
        objective = float(d @ (precision @ d))
        if objective >= best_objective:
            break
        best, best_objective = projected, objective
        gradient = precision @ (x - z0)
        not_low, not_high = ~low, ~high
        new_low = has_lower & not_high & ((low & (gradient > 0)) | (not_low & (x < lower)))
        new_high = has_upper & not_low & ((high & (gradient < 0)) | (not_high & (x > upper)))
        if not (new_low ^ low).any() and not (new_high ^ high).any():
            return low, high
        low, high = new_low, new_high
    # Primal active-set method from the last point, projected on the box.
    x = np.minimum(np.maximum(z0, lower), upper) if best is None else best
    at_lower = x <= lower
    low, high = has_lower & at_lower, has_upper & ~at_lower & (x >= upper)
    for _ in range(10 * size + 100):
        fixed = low | high
        newton = _box_minimiser(precision, z0, x, fixed)
        if newton is None:
            return None
        step = newton - x
        free = (~fixed).nonzero()[0]
        # Ratio test: the first bound the step meets.
        s = step[free]
        x_free = x[free]
        ratio = np.full(free.size, np.inf)
        np.divide(lower[free] - x_free, s, out=ratio, where=s < 0)
        np.divide(upper[free] - x_free, s, out=ratio, where=s > 0)
        j = int(ratio.argmin()) if free.size else -1
        if free.size and ratio[j] < 1.0:
            # The Newton step projected on the box fixes every bound it crosses at once; taken
            # if it lowers the objective more than the step cut at the first bound.
            projected = np.minimum(np.maximum(newton, lower), upper)
            cut = x.copy()
            cut[free] += max(ratio[j], 0.0) * s
            if _box_objective(precision, z0, projected) < _box_objective(precision, z0, cut):
                x = projected
                at_lower = x <= lower
                low, high = has_lower & at_lower, has_upper & ~at_lower & (x >= upper)
                continue
            alpha = max(ratio[j], 0.0)
            x[free] += alpha * s
            i = free[j]
            if s[j] < 0:
                x[i], low[i] = lower[i], True
            else:
                x[i], high[i] = upper[i], True
            continue
        x = newton
        gradient = precision @ (x - z0)
        wrong = np.where(low, -gradient, np.where(high, gradient, 0.0))
        k = int(wrong.argmax())
        if wrong[k] <= 0:
            return low, high
        low[k] = high[k] = False
    return None


def _box_objective(precision: np.ndarray, z0: np.ndarray, x: np.ndarray) -> float:
    d = x - z0
    return float(d @ (precision @ d))


def _box_minimiser(precision: np.ndarray, z0: np.ndarray, values: np.ndarray, fixed: np.ndarray):
    """Minimiser of 1/2 (x - z0)^T Lambda (x - z0) with x fixed at ``values`` where ``fixed``; None if singular."""
    x = np.where(fixed, values, z0)
    free = (~fixed).nonzero()[0]
    if free.size and free.size < z0.size:
        rows = precision[free]
        # Lambda is symmetric (from _precision), so its block is factorised as it is.
        factor, info = lapack.dpotrf(rows[:, free], lower=1, clean=0)
        if info != 0:
            return None
        solution, _ = lapack.dpotrs(factor, rows @ (x - z0), lower=1)
        x[free] -= solution
    return x


def _cholesky(matrix: np.ndarray):
    """Lower Cholesky factor of the symmetric part of ``matrix``, or ``None`` if it is not positive definite."""
    factor, info = lapack.dpotrf(_symmetric(matrix), lower=1, clean=0)
    return factor if info == 0 else None


def _cholesky_solve(factor: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    solution, info = lapack.dpotrs(factor, rhs, lower=1)
    return solution


def _symmetric(matrix: np.ndarray) -> np.ndarray:
    return 0.5 * (matrix + matrix.T)
