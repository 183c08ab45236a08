"""Solvers of the bounded MHE window QP (:class:`vbitools.estimation.qp.window.WindowQP`).

Every window is first solved without its bounds, from the sparse LU factors
of its KKT matrix (:class:`KKTFactors`, kept with the window shape). Only a
window whose unconstrained minimiser violates a bound goes to a back-end:

``"active-set"``
    the primal-dual active-set method on the same factors, the active
    bounds through a Schur complement
    (:class:`vbitools.estimation._active_set.SchurActiveSet`), warm-started
    from the previous window's active set shifted by one sample. Exact (the
    KKT conditions hold to round-off). Where its active bounds are linearly
    dependent on the equalities (a degenerate window), the window goes to
    HPIPM, which does not need independent active constraints.
``"hpipm"``
    HPIPM's interior-point method for optimal-control QPs through
    ``casadi.conic``, given the stage structure (``N``, ``nx``, ``nu``,
    ``ng``) of the stage-wise ordering; a fixed number of iterations
    (:data:`HPIPM_ITERATIONS`, or half the window length if more: on these
    windows HPIPM reaches the active-set answer to about 1e-12 in 30
    iterations at N = 50 and 100 at N = 200, but does not meet its own
    stopping test, so it always reports the iteration limit).
``"qpoases"``
    qpOASES (sparse), hot-started: CasADi keeps one qpOASES instance per
    window shape and starts each call from the working set of the previous
    call of that shape (the previous window's; CasADi passes no working set
    in, so it is not shifted by one sample).
``"osqp"``
    OSQP (ADMM, polished, tolerances 1e-10), warm-started from the previous
    window's solution shifted by one sample.

A CasADi answer is checked (bounds and equalities to
:data:`ANSWER_TOLERANCE` relative) before it is used; one that fails is a
:class:`MHESolverError` naming the solver.
"""

from __future__ import annotations

import contextlib
import os
import sys

import numpy as np
import scipy.sparse
import scipy.sparse.linalg

from vbitools.errors import ParameterError, VbitoolsError
from vbitools.estimation._active_set import SchurActiveSet
from vbitools.estimation.qp.window import WindowQP

__all__ = ["BACKENDS", "ANSWER_TOLERANCE", "HPIPM_ITERATIONS", "MHESolverError", "KKTFactors",
           "ActiveSetBackend", "CasadiBackend", "make_backend", "to_dm"]

#: Back-ends of the bounded windows, the default first.
BACKENDS = ("active-set", "hpipm", "qpoases", "osqp")
#: A CasADi answer must meet the bounds and equalities to this (relative) tolerance.
ANSWER_TOLERANCE = 1e-5
#: Interior-point iterations of HPIPM per window of at most 100 samples, half the window length beyond
#: (its stopping test is never met on these windows; on a two-axle window 30 iterations reach the
#: active-set answer to about 1e-12 at N = 50, 20 do not; at N = 200, 100 reach 1e-13, 50 do not).
HPIPM_ITERATIONS = 50
#: Iteration limit of qpOASES and OSQP per window (the answer is checked afterwards).
_MAX_ITERATIONS = 10000


class MHESolverError(VbitoolsError, FloatingPointError):
    """A bounded MHE window's QP solver gave no acceptable answer (bounds or equalities violated, or it stopped)."""


class KKTFactors:
    """Sparse LU factors of a window's KKT matrix, with refined solves.

    Parameters
    ----------
    qp : WindowQP
        The window; its ``kkt`` matrix is factorised on first use.
    """

    def __init__(self, qp: WindowQP):
        self.qp = qp
        self._lu = None
        self.last = None        # (rhs, whole solution [z; lambda]) of the last unconstrained solve

    @property
    def lu(self):
        """The ``scipy.sparse.linalg.SuperLU`` factors."""
        if self._lu is None:
            self._lu = scipy.sparse.linalg.splu(self.qp.kkt)
        return self._lu

    def unconstrained(self, g: np.ndarray, b: np.ndarray) -> np.ndarray:
        """The minimiser with the equalities only (no bound), shape (n_z,)."""
        rhs = np.concatenate([-g, b])
        solution = self.lu.solve(rhs)
        # One step of iterative refinement: a noise-free record's KKT matrix spans many
        # decades (Q_y at 1e-4 of the channel RMS), and a plain LU solve loses digits.
        solution += self.lu.solve(rhs - self.qp.kkt @ solution)
        self.last = (rhs, solution, g, b)
        return solution[: self.qp.n_z]


class ActiveSetBackend:
    """The active-set method on a window's cached KKT factors (exact; the default).

    Parameters
    ----------
    factors : KKTFactors
        The window's factors.
    """

    name = "active-set"

    def __init__(self, factors: KKTFactors):
        self.factors = factors
        self._active_set = None
        self._bounds = None         # (lbx, ubx, bounded indices, their bounds) of the last call
        self._dense = None          # the maps of the dense path (:meth:`dense_unconstrained`)
        # bounded -> ColumnUpdate: the whole columns of the shape before and the change P M P^T of
        # the KKT matrix since (SchurActiveSet's update; None if they do not fit), or None.
        self.predecessor = None

    def whole_columns(self):
        """The whole columns of the bounded variables kept by the active-set method (rows, refined or
        not), or None if not all are kept (a low-rank update of them gives a replacing shape's)."""
        return None if self._active_set is None else self._active_set.whole_columns()

    def release(self, everything: bool = False) -> None:
        """Free what is kept only for the next problem of this window shape (its rough columns), and
        with ``everything`` the whole columns and the dense path's maps too (a shape not used again)."""
        if self._active_set is not None:
            self._active_set.release_rough(everything)
        if everything:
            self._dense = None

    def bounded_variables(self, lbx, ubx):
        """(bounded indices, their lower and upper bounds), kept for the bound arrays of the last call."""
        cached = self._bounds
        if cached is None or cached[0] is not lbx or cached[1] is not ubx:
            # The same bound arrays are passed for every window of a shape: their indices are kept.
            bounded = np.flatnonzero(np.isfinite(lbx) | np.isfinite(ubx))
            cached = self._bounds = (lbx, ubx, bounded, lbx[bounded], ubx[bounded])
        return cached[2:]

    def dense_ready(self) -> bool:
        """Whether the dense path can solve this shape's windows (:meth:`dense_unconstrained`):
        every refined column of the bounded variables is kept (from the shape's second bounded window on)."""
        return self._active_set is not None and self._active_set.dense_ready()

    def dense_unconstrained(self, g, b) -> tuple[np.ndarray, np.ndarray]:
        """The bounded variables and the last state of the minimiser without bounds, by dense products.

        The rows of :math:`\\mathbf K^{-1}` of the bounded variables (kept by the active-set
        method) and of the last state (computed once, refined) at the entries where the right-hand
        side :math:`[-\\mathbf g; \\mathbf b]` can be non-zero (the states' gradients and the
        arrival mean) replace the two sparse solves of :meth:`KKTFactors.unconstrained`: a window
        then needs no solve with the factors. Only for :meth:`dense_ready` shapes.

        Returns
        -------
        z0 : ndarray, shape (len(bounded),)
        x_last : ndarray, shape (n,)
        """
        qp = self.factors.qp
        if self._dense is None:
            last = qp.x_index[-qp.n:]
            rows = np.vstack([self._active_set.full_rows(), self._active_set.refined_rows(last)])
            self._dense = (np.ascontiguousarray(rows[:, qp.x_index]),
                           np.ascontiguousarray(rows[:, qp.n_z:qp.n_z + qp.n]),
                           np.ascontiguousarray(self._active_set.full_rows()[:, last]), last[0])
        states, arrival = self._dense[:2]
        # rhs = [-g; b]: -g on the states, the arrival mean in b's first n entries (the rest zero).
        z = arrival @ b[:qp.n] - states @ g[qp.x_index]
        size = self._active_set.bounded.size
        return z[:size], z[size:]

    def dense_solve_last(self, lbx, ubx, z0, x_last, warm=None):
        """The last state of the bounded minimiser from :meth:`dense_unconstrained` (no solve with the factors).

        Returns
        -------
        tuple or None
            ``(x_last, (lower_set, upper_set), (active, values, nu))`` (the sets as masks over z;
            ``active`` indices into the bounded variables, the fixed values and their multipliers),
            or ``None`` as for :meth:`solve`.
        """
        bounded, lower, upper = self.bounded_variables(lbx, ubx)
        found = self._active_set.find(z0, lower, upper,
                                      None if warm is None else (warm[0][bounded], warm[1][bounded]))
        if found is None:
            return None
        low, high, active, values, nu = found
        columns, first = self._dense[2:]
        # x_L - (K^-1 E_W^T nu) at the last state: the rows of the active bounded variables there.
        x = x_last - nu @ columns[active]
        index = bounded[active]
        at_last = index >= first
        x[index[at_last] - first] = values[at_last]
        return x, self._masks(bounded, low, high), (active, values, nu)

    def dense_window(self, g, b, active, values, nu) -> np.ndarray:
        """The whole solution z of a window solved by :meth:`dense_solve_last` (for its objective)."""
        qp = self.factors.qp
        w0 = self._active_set.solve_kkt(np.concatenate([-g, b]))
        padded = np.zeros(self._active_set.bounded.size)
        padded[active] = nu
        w = w0 - padded @ self._active_set.full_rows()
        w[self._active_set.bounded[active]] = values
        return w[: qp.n_z]

    def _masks(self, bounded, low, high):
        masks = []
        for mask in (low, high):
            full = np.zeros(self.factors.qp.n_z, dtype=bool)
            full[bounded] = mask
            masks.append(full)
        return tuple(masks)

    def solve(self, g, b, lbx, ubx, unconstrained, warm=None):
        """Bounded minimiser.

        Parameters
        ----------
        g, b : ndarray
            The window's gradient and equality right-hand side.
        lbx, ubx : ndarray, shape (n_z,)
            Variable bounds (infinite: none).
        unconstrained : ndarray, shape (n_z,)
            The minimiser without bounds.
        warm : tuple of two bool ndarrays, optional
            Starting lower and upper active sets, masks over z.

        Returns
        -------
        tuple or None
            ``(z, (lower_set, upper_set))`` (the sets as masks over z), or ``None`` if
            the active bounds are linearly dependent on the equalities (a degenerate
            window) or the dual active-set method exceeds its step limit.
        """
        qp = self.factors.qp
        bounded, lower, upper = self.bounded_variables(lbx, ubx)
        if self._active_set is None or not np.array_equal(self._active_set.bounded, bounded):
            update = None if self.predecessor is None else self.predecessor(bounded)
            self._active_set = SchurActiveSet(qp.kkt, self.factors.lu, bounded, update=update)
            self.predecessor = None
        last = self.factors.last
        if last is not None and last[2] is g and last[3] is b:
            rhs = last[0]
            unconstrained = last[1]           # with the multipliers: the final answer is then a product
        else:
            rhs = np.concatenate([-g, b])
            if last is not None and np.array_equal(last[0], rhs):
                unconstrained = last[1]
        solved = self._active_set.solve(rhs, unconstrained, lower, upper,
                                        None if warm is None else (warm[0][bounded], warm[1][bounded]))
        if solved is None:
            return None
        w, (low, high) = solved
        return w[: qp.n_z], self._masks(bounded, low, high)


class CasadiBackend:
    """A CasADi conic solver of one window shape, built once and called for every window of that shape.

    Parameters
    ----------
    qp : WindowQP
        The window shape (its H and A fix the sparsity; HPIPM also gets the stage structure).
    plugin : str
        ``"hpipm"``, ``"qpoases"`` or ``"osqp"``.
    iterations : int, optional
        HPIPM's iteration count (default: :data:`HPIPM_ITERATIONS`, or half the window length if more).
    """

    def __init__(self, qp: WindowQP, plugin: str, iterations: int | None = None):
        import casadi

        self.qp, self.name = qp, plugin
        self._H, self._A = to_dm(qp.H), to_dm(qp.A_eq)
        if plugin == "hpipm":
            stages = qp.stages
            options = {"N": stages["N"], "nx": stages["nx"], "nu": stages["nu"], "ng": stages["ng"],
                       "hpipm": {"iter_max": int(iterations or max(HPIPM_ITERATIONS, qp.L // 2)), "mode": "speed"}}
        elif plugin == "qpoases":
            options = {"printLevel": "none", "sparse": True, "nWSR": _MAX_ITERATIONS}
        elif plugin == "osqp":
            options = {"osqp": {"verbose": False, "eps_abs": 1e-10, "eps_rel": 1e-10, "polish": True,
                                "max_iter": 20 * _MAX_ITERATIONS}, "warm_start_primal": True}
        else:
            raise ParameterError(f"estimator.solver must be one of {', '.join(BACKENDS)}, got {plugin!r}")
        with _quiet_stdout(plugin == "qpoases"):   # qpOASES prints its licence banner on stdout when built
            self._conic = casadi.conic(f"mhe_window_{plugin}", plugin,
                                       {"h": self._H.sparsity(), "a": self._A.sparsity()},
                                       {**options, "error_on_fail": False})

    def solve(self, g, b, lbx, ubx, start) -> np.ndarray:
        """Bounded minimiser from the start ``start`` (used by OSQP; qpOASES hot-starts itself).

        Raises
        ------
        MHESolverError
            If the answer violates the bounds or equalities beyond :data:`ANSWER_TOLERANCE`.
        """
        solution = self._conic(h=self._H, g=g, a=self._A, lba=b, uba=b, lbx=lbx, ubx=ubx,
                               x0=np.clip(start, lbx, ubx))
        z = np.asarray(solution["x"]).ravel()
        # Check the answer, not the solver's word for it (HPIPM always reports its iteration
        # limit on these windows; CasADi's qrqp reported success with bounds violated).
        width = np.abs(ubx - lbx)
        # Relative to the bound interval; to the bound itself where lower = upper, to 1 where open.
        scale = np.where(np.isfinite(width) & (width > 0), width,
                         np.where(np.isfinite(lbx), np.maximum(np.abs(lbx), 1.0), 1.0))
        bound_error = np.max(np.maximum(lbx - z, z - ubx) / scale, initial=0.0)
        equality_error = (np.max(np.abs(self.qp.A_eq @ z - b))
                          / max(np.max(np.abs(b)), np.max(np.abs(z)), 1e-300))
        if not np.all(np.isfinite(z)) or bound_error > ANSWER_TOLERANCE or equality_error > ANSWER_TOLERANCE:
            raise MHESolverError(
                f"the MHE window QP has no acceptable solution from solver {self.name!r} (bounds violated by "
                f"{bound_error:.2g}, equalities by {equality_error:.2g} relative); try "
                f"estimator.solver = 'active-set' (the default), or wider bounds")
        return np.clip(z, lbx, ubx)


@contextlib.contextmanager
def _quiet_stdout(quiet: bool):
    """Send what C code writes to the standard output (file descriptor 1) to the null device, if ``quiet``."""
    if not quiet:
        yield
        return
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            try:
                yield
            finally:
                os.dup2(saved, 1)
    finally:
        os.close(saved)


def make_backend(name: str, qp: WindowQP, factors: KKTFactors, iterations: int | None = None):
    """The back-end ``name`` (:data:`BACKENDS`) for the window shape ``qp`` (``iterations``: HPIPM's)."""
    if name == "active-set":
        return ActiveSetBackend(factors)
    return CasadiBackend(qp, name, iterations)


def to_dm(matrix):
    """A scipy sparse matrix as a ``casadi.DM`` of the same sparsity."""
    import casadi

    csc = scipy.sparse.csc_matrix(matrix)
    csc.sort_indices()
    sparsity = casadi.Sparsity(csc.shape[0], csc.shape[1], csc.indptr.tolist(), csc.indices.tolist())
    return casadi.DM(sparsity, csc.data.tolist())
