"""Moving-horizon estimation (MHE) of the contact-point accelerations, with optional bounds.

The MHE solves, at every sample T, the linear-Gaussian estimation problem of
the augmented model (Eqs. 31-33) over the window of the last L + 1 samples
(k = T - L ... T, L = min(N, T), N = ``horizon``) as a quadratic programme,

.. math::

    \\min_{\\boldsymbol\\xi,\\,\\mathbf e_j,\\,\\mathbf x_j}\\;
    \\tfrac12\\lVert\\boldsymbol\\xi\\rVert^2
    + \\tfrac12\\sum_{j=0}^{L-1}\\lVert\\mathbf e_j\\rVert^2
    + \\tfrac12\\sum_{j=0}^{L}\\lVert\\mathbf W_j(\\mathbf y_{T-L+j} - \\mathbf G^a\\mathbf x_j)\\rVert^2

subject to

.. math::

    \\mathbf x_0 = \\bar{\\mathbf x} + \\mathbf S\\boldsymbol\\xi,\\qquad
    \\mathbf x_{j+1} = \\mathbf A^a\\mathbf x_j + \\mathbf L_Q\\mathbf e_j,\\qquad
    \\mathbf l \\le \\mathbf x_j \\le \\mathbf u,

with :math:`\\mathbf L_Q\\mathbf L_Q^T = \\mathbf Q_a` (process noise, Eq. 33),
:math:`\\mathbf W_j^T\\mathbf W_j = \\mathbf Q_y^{-1}` on the channels present
at that sample (missing samples are left out, as in the AKF), and the
**arrival cost** :math:`\\mathcal N(\\bar{\\mathbf x}, \\mathbf S\\mathbf S^T)`:
:math:`\\bar{\\mathbf x} = \\mathbf A^a\\hat{\\mathbf x}_{T-L-1|T-L-1}` from
the MHE's own earlier estimate and :math:`\\mathbf S\\mathbf S^T =
\\mathbf P_{T-L|T-L-1}`, the prior covariance of the Kalman filter on the
same model, propagated alongside. Writing the arrival and process noise in
whitened form (:math:`\\boldsymbol\\xi`, :math:`\\mathbf e_j`) never
inverts :math:`\\mathbf P` or :math:`\\mathbf Q_a`, which for the vehicle
models span many decades (and :math:`\\mathbf Q_x` may be singular).

With this Kalman-consistent arrival cost and no active bound, the last
point of each window is exactly the Kalman filter's
:math:`\\hat{\\mathbf x}_{T|T}` (the window problem is the full-information
problem with everything before the window summarised exactly), so the MHE
reproduces the AKF; bounds (``input_bounds``, ``state_bounds``) are what it
adds. ``horizon = "full"`` solves one problem over the whole record (batch
mode), whose solution without bounds is the Rauch--Tung--Striebel smoother.

Solution: the window QP is ordered stage by stage
(:class:`vbitools.estimation.qp.window.WindowQP`: ``[xi, x_0, e_0, x_1, e_1,
..., x_L]``, the dynamics rows stage by stage, the optimal-control form of
HPIPM). The equality-constrained problem (no bound active) is solved by a
sparse LU factorisation of its KKT matrix, kept while the window length,
arrival covariance and missing-channel pattern stay the same (in a
stationary record: one factorisation for all windows). Only where that
solution violates a bound is the QP with the bounds solved, by the back-end
``solver`` (:mod:`vbitools.estimation.qp.backends`). The default is an
active-set method on the same factors (exact, warm-started from the previous
window's active set shifted by one sample), which adds the active bounds
through a Schur complement :math:`\\mathbf E_W\\mathbf K^{-1}\\mathbf E_W^T`
whose columns are kept with the factorisation
(:mod:`vbitools.estimation._active_set`); a window whose active bounds are
linearly dependent on the equalities (a degenerate window) goes to HPIPM.
Once those columns are kept whole and refined (from a shape's second bounded
window on), a window of the shape needs no sparse solve at all: its
unconstrained minimiser at the bounded variables and the last state, and its
bounded estimate, are dense products with the kept rows of the inverse KKT
matrix (:meth:`_WindowSolver.solve_last`). A window whose arrival covariance
changed, or a start-up window one sample longer than the one before, takes
its columns from the window before by the low-rank change of its KKT matrix
(one solve with 2n right-hand sides instead of one per bounded variable).
HPIPM, hot-started qpOASES and OSQP (CasADi ``conic``) can be chosen instead;
their answers are checked against the bounds and equalities. The default was
chosen by measurement (benchmarks/bench_mhe.py, docs/performance.md): on the
two-axle windows the active-set method is exact and the fastest; HPIPM meets
its answer to about 1e-9 at several times its cost; qpOASES and OSQP take
tenths of a second to seconds per window and stop short of the optimum
(differences of 1e-4 to 1e-2).

References
----------
.. [1] C. V. Rao, J. B. Rawlings and J. H. Lee, "Constrained linear state
   estimation -- a moving horizon approach", Automatica 37 (2001) 1619-1628.
.. [2] J. B. Rawlings, D. Q. Mayne and M. M. Diehl, *Model Predictive Control:
   Theory, Computation, and Design*, 2nd ed., Nob Hill, 2017, ch. 4.
.. [3] J. A. E. Andersson et al., "CasADi: a software framework for nonlinear
   optimization and optimal control", Math. Prog. Comp. 11 (2019) 1-36.
.. [4] G. Frison and M. Diehl, "HPIPM: a high-performance quadratic
   programming framework for model predictive control", IFAC-PapersOnLine
   53 (2020) 6563-6569.
"""

from __future__ import annotations

import time
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from vbitools.errors import ParameterError
from vbitools.estimation._active_set import ColumnUpdate
from vbitools.estimation.akf import kalman_setup, result_from_estimates
from vbitools.estimation.covariances import _scaled_change
from vbitools.estimation.problem import StateSpaceProblem
from vbitools.estimation.kalman import kalman_filter
from vbitools.estimation.qp.backends import BACKENDS, KKTFactors, MHESolverError, make_backend, to_dm
from vbitools.estimation.qp.window import WindowQP, square_root as _square_root
from vbitools.estimation.registry import KALMAN_SETTINGS, Setting, register_estimator
from vbitools.estimation.smoother import rts_smoother
from vbitools.progress import report

__all__ = ["DEFAULT_HORIZON", "MHE_SOLVERS", "MAX_HORIZON", "MAX_CASADI_WINDOWS", "MAX_CASADI_SIZE", "MHESolverError",
           "DEFAULT_SOLVER", "check_cost", "MovingHorizonRecord", "moving_horizon_estimate", "window_problem"]

#: Default window length N, samples (chosen by benchmarks/bench_mhe.py: see docs/performance.md).
DEFAULT_HORIZON = 50
#: Solvers of the bounded windows (:mod:`vbitools.estimation.qp.backends`): the active-set method on
#: the window's KKT factors, HPIPM, hot-started qpOASES or OSQP (CasADi), on the stage-wise window QP.
MHE_SOLVERS = BACKENDS
#: Longest window accepted, samples.  Every start-up window (and every missing-sample pattern) is
#: a KKT factorisation of its own, so time and memory grow like N^2: on the two-axle model
#: (10 augmented states, 6 channels) N = 200 took 6 s and 0.5 GB, N = 500 39 s and 2 GB on two
#: shared cores (with the dense path and the column updates: 400 samples, input bounds, N = 200,
#: 2.2–2.7 s and a resident peak of 0.86–0.96 GB, against 0.48 GB before them);
#: ``horizon = "full"`` is the one batch problem over the record.
MAX_HORIZON = 250
#: Most windows a record may have when its bounded windows go to qpOASES or OSQP with a moving
#: horizon: each bounded window takes them a large fraction of a second or more (two-axle model,
#: N = 50: qpOASES hot-started about 0.5 s, cold 10 s; OSQP about 1 s; benchmarks/bench_mhe.py).
#: HPIPM (milliseconds per window) and the active-set method have no such limit.
MAX_CASADI_WINDOWS = 50
#: Largest bounded batch problem (``horizon = "full"``) given to qpOASES or OSQP, samples times
#: augmented states (200 samples of the two-axle model took OSQP 37 s).
MAX_CASADI_SIZE = 1000
#: Longest bounded batch problem (``horizon = "full"``) given to the active-set method, samples:
#: each active bound adds a column to the Schur complement of the whole record's KKT system, so
#: with bounds active at most samples the time grows steeply with the record (the two-axle model
#: with input bounds of +-5 m/s^2 at 2 % noise: 200 samples 0.6 s, 400 samples 24 s, 800 samples
#: 70 s of CPU on two shared cores). A moving horizon solves any record length.
MAX_ACTIVE_SET_BATCH = 250
#: Default solver of the bounded windows, chosen by measurement (benchmarks/bench_mhe.py,
#: docs/performance.md): the active-set method on the window's cached KKT factors is exact (the
#: KKT conditions of its active set hold to round-off, tests/test_mhe.py) and the fastest of the
#: four on the two-axle windows; HPIPM reaches the same minimiser to about 1e-12 in a few
#: milliseconds per window, qpOASES and OSQP take a large fraction of a second or more.
DEFAULT_SOLVER = "active-set"
#: Solver of the degenerate bounded windows of the active-set method (active bounds linearly
#: dependent on the equalities): HPIPM's interior-point method needs no independent active set.
_FALLBACK_SOLVER = "hpipm"
#: HPIPM's iterations on a degenerate window: rare, so with room (``solver = "hpipm"`` takes 50, or
#: half the window length if more; 100 reach the exact answer to 1e-13 on a two-axle window at N = 200).
_FALLBACK_ITERATIONS = 300
#: The solvers whose time per bounded window limits the record (:data:`MAX_CASADI_WINDOWS`).
_SLOW_SOLVERS = ("qpoases", "osqp")

# A bound counts as violated by the unconstrained solution beyond this fraction of the
# bound interval's scale (the solver is then called).
_BOUND_TOLERANCE = 1e-12
# Window shapes (KKT factorisations) kept (one per window length and missing pattern).
_CACHE_SIZE = 64
# An arrival covariance that differs from the factorised one by at most this (each entry
# relative to sqrt(P_ii P_jj)) reuses the factorisation: the change of the solution is of
# the same relative order, far below the estimate's own uncertainty.
_REUSE_TOLERANCE = 1e-10
# A list to which every window solve is appended as ((start, stop, prior_mean, covariance_key,
# covariance), states, CPU seconds), or None (benchmarks/bench_mhe.py replays the windows of one run
# with every back-end).
_window_log: list | None = None
# Kept for callers of the earlier name.
_to_dm = to_dm

_ARRAY = (list, tuple, np.ndarray)
MHE_SETTINGS = {
    **KALMAN_SETTINGS,
    "horizon": Setting(DEFAULT_HORIZON, (int, str), "samples, or 'full'",
                       "window length N of the moving horizon (window of N + 1 samples), or 'full' for one "
                       "batch problem over the whole record", choices=("full",)),
    "input_bounds": Setting(None, _ARRAY, "m/s^2",
                            "bounds [lo, hi] on every contact-point acceleration, or one [lo, hi] pair per wheel"),
    "state_bounds": Setting(None, _ARRAY, "state units",
                            "one [lo, hi] pair per state of the discrete model (inf for none)"),
    "solver": Setting(DEFAULT_SOLVER, (str,), "", "solver for windows with an active bound: the exact active-set "
                      "method on the window's KKT factors (fastest, measured), or HPIPM, hot-started qpOASES or "
                      "OSQP through CasADi on the stage-wise window QP",
                      choices=MHE_SOLVERS),
}


@dataclass(frozen=True)
class MovingHorizonRecord:
    """What the MHE did (``EstimationResult.details["mhe"]``).

    Attributes
    ----------
    horizon : int or str
        Window length N, samples, or ``"full"``.
    solver : str
        Solver of the bounded windows (:data:`MHE_SOLVERS`).
    windows : int
        Number of window problems solved.
    constrained_windows : int
        Windows in which a bound was active (solved by ``solvers_run``).
    factorisations : int
        KKT factorisations computed.
    objective : float
        Objective value of the last window problem (dimensionless; the
        whitened cost without its constant term).
    input_bounds : tuple of (float or None, float or None), optional
        The ``[lo, hi]`` applied to each contact-point acceleration, m/s^2,
        front wheel first (None: unbounded on that side); None if no input
        bound was given.
    state_bounds : tuple of (float or None, float or None), optional
        The ``[lo, hi]`` applied to each vehicle state (state units); None
        if no state bound was given.
    fallback_windows : int
        Bounded windows the active-set method could not finish (active
        bounds linearly dependent on the equalities), solved by HPIPM instead.
    cpu_seconds : float
        CPU time of all window solves, s (``time.process_time``; with the
        whole solution of the last window, computed once for ``objective``).
    max_window_cpu_seconds : float
        CPU time of the slowest window, s.
    """

    horizon: int | str
    solver: str
    windows: int
    constrained_windows: int
    factorisations: int
    objective: float = float("nan")
    input_bounds: tuple | None = None
    state_bounds: tuple | None = None
    fallback_windows: int = 0
    cpu_seconds: float = 0.0
    max_window_cpu_seconds: float = 0.0

    @property
    def solvers_run(self) -> tuple[str, ...]:
        """The solvers that solved bounded windows: ``()`` if no bound was active, else
        ``solver`` and, after a fallback, ``"hpipm"``."""
        if self.constrained_windows == 0:
            return ()
        run = () if self.fallback_windows >= self.constrained_windows else (self.solver,)
        return run + ((_FALLBACK_SOLVER,) if self.fallback_windows and _FALLBACK_SOLVER not in run else ())

    def to_dict(self) -> dict:
        """JSON-friendly fields (the workflow's metrics ``"mhe"``); bounds as ``[lo, hi]`` lists, ``null`` for
        an open side."""
        def pairs(bounds):
            return None if bounds is None else [list(pair) for pair in bounds]

        return {"horizon": self.horizon, "solver": self.solver, "solvers_run": list(self.solvers_run),
                "windows": int(self.windows), "constrained_windows": int(self.constrained_windows),
                "fallback_windows": int(self.fallback_windows), "factorisations": int(self.factorisations),
                "objective": float(self.objective) if np.isfinite(self.objective) else None,
                "input_bounds": pairs(self.input_bounds), "state_bounds": pairs(self.state_bounds),
                "cpu_seconds": float(self.cpu_seconds), "max_window_cpu_seconds": float(self.max_window_cpu_seconds)}


@register_estimator("mhe", summary="moving-horizon estimator on the augmented model, optional bounds "
                           "(stage-wise window QP; bounded windows by an exact active-set method on the "
                           "KKT factors, the fastest measured; HPIPM, qpOASES, OSQP selectable)",
                    settings=MHE_SETTINGS, order=20)
def moving_horizon_estimate(system, measurements, *, time=None, crossing=None, horizon=DEFAULT_HORIZON,
                            input_bounds=None, state_bounds=None, solver=DEFAULT_SOLVER,
                            **kalman_settings):
    """Moving-horizon estimate of the augmented state (see the module notes).

    Parameters
    ----------
    system : control.StateSpace or tuple of array_like
        Discrete system (A_d, B_d, G_d, J_d).
    measurements : array_like, shape (n_time, n_outputs)
        Measurements, output units; NaN marks missing samples.
    time : array_like, optional
        Sample times, s.
    crossing : Crossing, optional
        Not used.
    horizon : int or "full"
        Window length N, samples (the window holds N + 1 samples), or
        ``"full"`` for one batch problem over the record.
    input_bounds : array_like, optional
        ``[lo, hi]`` for every input, or ``[[lo, hi], ...]`` per input, m/s^2.
    state_bounds : array_like, optional
        ``[[lo, hi], ...]`` per state of the discrete model, state units.
    solver : str
        Solver for bounded windows (:data:`MHE_SOLVERS`): "active-set" (default), "hpipm", "qpoases" or
        "osqp".
    **kalman_settings
        :data:`vbitools.estimation.registry.KALMAN_SETTINGS` (the same
        Q_x, Q_lambda, Q_y, prior as the AKF).

    Returns
    -------
    EstimationResult
        Windowed: the last point of each window, :math:`\\hat{\\mathbf
        x}_{T|T}`; ``"full"``: the whole batch solution. ``input_std`` is
        the Kalman filter's (windowed) or smoother's (full) posterior std,
        exact without active bounds. ``log_likelihood`` is the innovation
        likelihood when no bound was active, else NaN.
    """
    setup = kalman_setup(system, measurements, **kalman_settings)
    model = setup.model
    n = model.n_augmented
    full = isinstance(horizon, str)
    if full and horizon != "full":
        raise ParameterError(f"estimator.horizon must be a positive integer (samples) or 'full', got {horizon!r}")
    if not full and (isinstance(horizon, bool) or int(horizon) != horizon or horizon < 1):
        raise ParameterError(f"estimator.horizon must be a positive integer (samples) or 'full', got {horizon!r}")
    if solver not in MHE_SOLVERS:
        raise ParameterError(f"estimator.solver must be one of {', '.join(MHE_SOLVERS)}, got {solver!r}")
    lower, upper = _bounds(model, input_bounds, state_bounds)
    bounded = bool(np.any(np.isfinite(lower)) or np.any(np.isfinite(upper)))
    check_cost(horizon, solver, bounded=bounded, n_time=setup.measurements.shape[0], n_states=n)
    forward = kalman_filter(model, setup.measurements, x0=setup.x0, P0=setup.P0)
    windows = _WindowSolver(setup, lower, upper, solver)
    if full:
        estimates = windows.solve(0, setup.measurements.shape[0] - 1, _prior_mean(setup))
        std = rts_smoother(model, forward).smoothed_std
        innovations = forward.innovations if not windows.constrained else _output_residuals(setup, estimates)
    else:
        estimates = _sliding(windows, setup, forward, int(horizon))
        std = forward.filtered_std
        innovations = _innovations(setup, estimates)
    ns = model.n_states
    record = MovingHorizonRecord(horizon=horizon if full else int(horizon), solver=solver,
                                 windows=windows.count, constrained_windows=windows.constrained,
                                 factorisations=windows.factorisations, objective=windows.objective,
                                 input_bounds=None if input_bounds is None else _pairs(lower[ns:], upper[ns:]),
                                 state_bounds=None if state_bounds is None else _pairs(lower[:ns], upper[:ns]),
                                 fallback_windows=windows.fallbacks, cpu_seconds=windows.cpu_seconds,
                                 max_window_cpu_seconds=windows.max_cpu_seconds)
    log_likelihood = forward.log_likelihood if windows.constrained == 0 else float("nan")
    return result_from_estimates(setup, estimates, std, method="mhe", time=time, innovations=innovations,
                                 log_likelihood=log_likelihood, details={"mhe": record})


def check_cost(horizon, solver: str, *, bounded: bool, n_time: int | None = None,
               n_states: int | None = None) -> None:
    """Refuse a window length, or a solver for the windows, whose run time or memory grows out of reach.

    Parameters
    ----------
    horizon : int or "full"
        ``estimator.horizon``, samples.
    solver : str
        ``estimator.solver``.
    bounded : bool
        Whether bounds are given (``input_bounds`` or ``state_bounds``).
    n_time : int, optional
        Samples of the record (None: not known yet; the problem sizes are then not checked).
    n_states : int, optional
        Augmented states of the model.

    Raises
    ------
    vbitools.errors.ParameterError
        Naming the setting, its value and the limit (:data:`MAX_HORIZON`, :data:`MAX_CASADI_WINDOWS`,
        :data:`MAX_CASADI_SIZE`, :data:`MAX_ACTIVE_SET_BATCH`).
    """
    casadi = bounded and solver in _SLOW_SOLVERS and n_time is not None
    if isinstance(horizon, str):
        if bounded and solver == "active-set" and n_time is not None and n_time > MAX_ACTIVE_SET_BATCH:
            raise ParameterError(f"estimator.horizon = 'full' with bounds solves one problem over the record's "
                                 f"{n_time} samples, beyond the limit of {MAX_ACTIVE_SET_BATCH} samples for the "
                                 f"active-set method (its time grows steeply with the active bounds); use a moving "
                                 f"horizon, e.g. estimator.horizon = {DEFAULT_HORIZON}")
        if casadi and n_states is not None and n_time * n_states > MAX_CASADI_SIZE:
            raise ParameterError(f"estimator.solver = {solver!r} on the bounded batch problem (horizon = 'full') of "
                                 f"{n_time} samples x {n_states} augmented states is beyond the limit of "
                                 f"{MAX_CASADI_SIZE} (it takes minutes there); use "
                                 f"estimator.solver = 'active-set' (the default) or a shorter record")
        return
    if isinstance(horizon, bool) or not isinstance(horizon, (int, float, np.integer)):
        return
    if horizon > MAX_HORIZON:
        raise ParameterError(f"estimator.horizon = {horizon!r} samples is beyond the limit of {MAX_HORIZON} samples "
                             f"(time and memory grow with the square of the window length); use "
                             f"estimator.horizon = 'full' for one batch problem over the record")
    if casadi and n_time > MAX_CASADI_WINDOWS:
        raise ParameterError(f"estimator.solver = {solver!r} with a moving horizon takes a large fraction of a "
                             f"second or more per bounded window: the record's {n_time} windows are beyond the limit of "
                             f"{MAX_CASADI_WINDOWS}; use estimator.solver = 'active-set' (the default) or "
                             f"estimator.horizon = 'full' (one batch problem)")


def window_problem(setup: StateSpaceProblem, start: int, stop: int, prior_mean, prior_covariance):
    """The sparse QP of the window of samples ``start`` ... ``stop`` (inclusive), ordered stage by stage.

    Variables ``z = [xi (n_xi), x_0 (n), e_0 (r), x_1, e_1, ..., x_L]``
    (:class:`vbitools.estimation.qp.window.WindowQP`); cost
    :math:`\\tfrac12 z^T H z + g^T z`; equalities :math:`A_{eq} z = b`.

    Parameters
    ----------
    setup : StateSpaceProblem
        The augmented model and measurements.
    start, stop : int
        First and last sample of the window.
    prior_mean : ndarray, shape (n,)
        Arrival mean :math:`\\bar{\\mathbf x}` at ``start``.
    prior_covariance : ndarray, shape (n, n)
        Arrival covariance at ``start``.

    Returns
    -------
    H : scipy.sparse.csc_matrix
    g : ndarray
    A_eq : scipy.sparse.csc_matrix
    b : ndarray
    x_index : ndarray of int
        Where ``x_0..x_L`` sit in ``z`` (``z[x_index].reshape(L + 1, n)``).
    """
    qp = WindowQP(setup.model, stop - start, _square_root(prior_covariance),
                  np.isfinite(setup.measurements[start:stop + 1]))
    g, b = qp.vectors(setup.measurements[start:stop + 1], prior_mean)
    return qp.H, g, qp.A_eq, b, qp.x_index


# --------------------------------------------------------------------------- internals

class _Shape:
    """One window shape (length, arrival factor, missing pattern): its QP, KKT factors and back-ends."""

    def __init__(self, setup: StateSpaceProblem, L: int, S: np.ndarray, present: np.ndarray, shared: dict,
                 previous: "_Shape | None" = None):
        self.qp = WindowQP(setup.model, L, S, present, shared)
        self.present = present
        self.factors = KKTFactors(self.qp)
        # The shape this one replaces (same length and missing pattern, another arrival covariance):
        # its active-set columns give this shape's by a low-rank update (ActiveSetBackend.predecessor).
        # Or the shape of the window before, one sample shorter with the same arrival (start-up).
        self.predecessor = None
        backend = None if previous is None else previous.backends.get(("active-set", None))
        columns = None if backend is None else backend.whole_columns()      # (columns, refined, depth)
        if columns is not None:
            if previous.qp.L == L and previous.qp.S.shape == S.shape:
                self.predecessor = (_arrival_change, columns, previous.qp.S)
            elif previous.qp.L == L - 1 and previous.qp.S is S:
                self.predecessor = (_growth_change, columns, previous.qp)
        self.covariance = self.covariance_key = None
        self.backends: dict = {}
        self.last = None        # the last bounded solution of this shape (start of the next one)
        self.bounds = None      # (lbx, ubx) of the record's bounds on this shape's variables
        self._bound_scale = None

    def variable_bounds(self, lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The bounds on z (the same for every window of the shape: computed once)."""
        if self.bounds is None:
            self.bounds = self.qp.variable_bounds(lower, upper)
        return self.bounds

    def bound_scale(self, scale: np.ndarray) -> np.ndarray:
        """The scale of each state's bound interval (``scale``, per state) on z, 1 off the states."""
        if self._bound_scale is None:
            self._bound_scale = np.ones(self.qp.n_z)
            self._bound_scale[self.qp.x_index] = np.tile(scale, self.qp.L + 1)
        return self._bound_scale

    def release(self, everything: bool = False) -> None:
        """Free what the back-ends keep only for the next window of this shape (``everything``: also
        the whole columns kept for its later windows, for a start-up shape, not used again)."""
        for backend in self.backends.values():
            if hasattr(backend, "release"):
                backend.release(everything)

    def backend(self, name: str, iterations: int | None = None):
        if (name, iterations) not in self.backends:
            self.backends[name, iterations] = make_backend(name, self.qp, self.factors, iterations)
            if name == "active-set" and self.predecessor is not None:
                change, columns, before = self.predecessor
                self.backends[name, iterations].predecessor = change(self.qp, columns, before)
            self.predecessor = None
        return self.backends[name, iterations]


class _WindowSolver:
    """Solves window problems, caching the window shapes and their factors."""

    def __init__(self, setup: StateSpaceProblem, lower: np.ndarray, upper: np.ndarray, solver: str):
        self.setup, self.lower, self.upper, self.solver = setup, lower, upper, solver
        self.bounded = bool(np.any(np.isfinite(lower)) or np.any(np.isfinite(upper)))
        self.scale = np.where(np.isfinite(upper - lower), np.abs(upper - lower), 1.0)
        self.count = self.constrained = self.factorisations = self.fallbacks = 0
        self.dense_windows = 0      # bounded windows solved by the dense path (:meth:`solve_last`)
        self.cpu_seconds = self.max_cpu_seconds = 0.0
        self._active = None
        self._last_solution = None     # (qp, z, g) of the last window: its objective when asked
        self._shape = None             # the shape of the last window
        self.cache: OrderedDict = OrderedDict()
        self.shared: dict = {}   # process-noise factor and per-pattern measurement weights
        self.present = np.isfinite(setup.measurements)     # the channels present at each sample

    @property
    def objective(self) -> float:
        """Objective value of the last window solved (NaN before the first), computed when asked."""
        if self._last_solution is None:
            return float("nan")
        qp, z, g = self._last_solution
        if callable(z):
            # A window solved by the dense path: its whole solution when asked (counted in
            # cpu_seconds, not as a window).
            started = time.process_time()
            z = z()
            self._last_solution = (qp, z, g)
            self.cpu_seconds += time.process_time() - started
        return float(0.5 * z @ (qp.H @ z) + g @ z)

    def structure(self, start: int, stop: int, covariance_key, covariance: np.ndarray) -> _Shape:
        """The window shape; reused while the arrival covariance changes by round-off only."""
        present = self.present[start:stop + 1]
        key = (stop - start, present.tobytes())
        cached = self.cache.get(key)
        if cached is not None and (cached.covariance_key == covariance_key
                                   or _scaled_change(covariance, cached.covariance) <= _REUSE_TOLERANCE):
            self.cache.move_to_end(key)
            return cached
        previous = cached
        if (cached is None and self._shape is not None and self._shape.qp.L == stop - start - 1
                and self._shape.covariance_key == covariance_key and start == 0
                and np.array_equal(self._shape.present, present[:-1])):
            # A start-up window (from the first sample, one sample longer than the window before).
            previous = self._shape
            S = previous.qp.S
        else:
            S = _arrival_factor(covariance)
        built = _Shape(self.setup, stop - start, S, present, self.shared, previous)
        built.covariance, built.covariance_key = covariance, covariance_key
        self.factorisations += 1
        self.cache[key] = built
        self.cache.move_to_end(key)
        if len(self.cache) > _CACHE_SIZE:
            self.cache.popitem(last=False)
        return built

    def _warm(self, qp: WindowQP, start: int, unconstrained: np.ndarray):
        """The previous bounded window's active set, moved to this window's samples.

        Samples the previous window did not hold (the new last sample) start
        with the bounds that the unconstrained minimiser violates there.
        """
        if self._active is None:
            return None
        previous_start, previous, (low, high) = self._active
        shift = start - previous_start
        x = qp.states(unconstrained)
        result = []
        for mask, violated in ((low, x < self.lower), (high, x > self.upper)):
            x_old = previous.states(mask)
            x_new = violated.copy()
            kept = x_old[max(shift, 0):shift + qp.L + 1]
            x_new[:kept.shape[0]] = kept
            full = np.zeros(qp.n_z, dtype=bool)
            full[qp.x_index] = x_new.ravel()
            result.append(full)
        return tuple(result)

    def solve(self, start: int, stop: int, prior_mean: np.ndarray, covariance_key="P0",
              covariance: np.ndarray | None = None) -> np.ndarray:
        """All states x_0..x_L of the window, shape (L + 1, n).

        ``covariance_key`` identifies the arrival covariance (equal keys: equal covariances).
        """
        return self._solve(start, stop, prior_mean, covariance_key, covariance, last_only=False)

    def solve_last(self, start: int, stop: int, prior_mean: np.ndarray, covariance_key="P0",
                   covariance: np.ndarray | None = None) -> np.ndarray:
        """The last state x_L of the window, shape (n,) (the moving horizon's estimate).

        Where the active-set method keeps every refined column of the window shape
        (from its second bounded window on: a stationary record's windows), by dense
        products alone (:meth:`ActiveSetBackend.dense_unconstrained`), without the
        window's other states.
        """
        return self._solve(start, stop, prior_mean, covariance_key, covariance, last_only=True)

    def _dense_last(self, shape: _Shape, start: int, g: np.ndarray, b: np.ndarray):
        """The last state by the dense path, or None (not applicable to the shape, or a degenerate window)."""
        backend = shape.backends.get(("active-set", None))
        if backend is None or not backend.dense_ready():
            return None
        qp = shape.qp
        lbx, ubx = shape.variable_bounds(self.lower, self.upper)
        bounded, lower, upper = backend.bounded_variables(lbx, ubx)
        z0, x_last = backend.dense_unconstrained(g, b)
        scale = shape.bound_scale(self.scale)[bounded]
        if not np.any((z0 < lower - _BOUND_TOLERANCE * scale) | (z0 > upper + _BOUND_TOLERANCE * scale)):
            self.count += 1
            self._last_solution = (qp, lambda: shape.factors.unconstrained(g, b), g)
            return x_last
        unconstrained = np.zeros(qp.n_z)
        unconstrained[bounded] = z0             # the bounded variables are all _warm reads
        solved = backend.dense_solve_last(lbx, ubx, z0, x_last, self._warm(qp, start, unconstrained))
        if solved is None:
            return None
        x_last, masks, answer = solved
        self.count += 1
        self.constrained += 1
        self.dense_windows += 1
        self._active = (start, qp, masks)
        self._last_solution = (qp, lambda: backend.dense_window(g, b, *answer), g)
        return np.clip(x_last, self.lower, self.upper)

    def _solve(self, start: int, stop: int, prior_mean: np.ndarray, covariance_key, covariance,
               last_only: bool) -> np.ndarray:
        started = time.process_time()
        covariance = self.setup.P0 if covariance is None else covariance
        shape = self.structure(start, stop, covariance_key, covariance)
        if shape is not self._shape:
            if self._shape is not None:
                # A shorter window before this one is a start-up window: no later window has its shape.
                self._shape.release(everything=self._shape.qp.L < shape.qp.L)
            self._shape = shape
        qp = shape.qp
        g, b = qp.vectors(self.setup.measurements[start:stop + 1], prior_mean)
        if (last_only and self.bounded and self.solver == "active-set" and _window_log is None
                and (x := self._dense_last(shape, start, g, b)) is not None):
            self._timed(started)
            return x
        z = shape.factors.unconstrained(g, b)
        self.count += 1
        x = qp.states(z)
        if self.bounded and np.any((x < self.lower - _BOUND_TOLERANCE * self.scale)
                                   | (x > self.upper + _BOUND_TOLERANCE * self.scale)):
            self.constrained += 1
            lbx, ubx = shape.variable_bounds(self.lower, self.upper)
            if self.solver == "active-set":
                solved = shape.backend("active-set").solve(g, b, lbx, ubx, z, self._warm(qp, start, z))
                if solved is not None:
                    z, active = solved
                    self._active = (start, qp, active)
                else:
                    # Degenerate window (active bounds dependent on the equalities) or the dual
                    # method's step limit: HPIPM, which needs no independent active set.
                    self.fallbacks += 1
                    z = shape.backend(_FALLBACK_SOLVER, _FALLBACK_ITERATIONS).solve(g, b, lbx, ubx, z)
            else:
                # Warm start: this shape's previous bounded solution moved on by the samples since.
                warm = z if shape.last is None else qp.shift(shape.last[1], start - shape.last[0])
                z = shape.backend(self.solver).solve(g, b, lbx, ubx, warm)
                shape.last = (start, z)
            x = np.clip(qp.states(z), self.lower, self.upper)
        self._last_solution = (qp, z, g)
        elapsed = self._timed(started)
        if _window_log is not None:
            _window_log.append(((start, stop, prior_mean, covariance_key, covariance), x, elapsed))
        return x[-1] if last_only else x

    def _timed(self, started: float) -> float:
        """Add the CPU time since ``started`` to the window timers; returns it, s."""
        elapsed = time.process_time() - started
        self.cpu_seconds += elapsed
        self.max_cpu_seconds = max(self.max_cpu_seconds, elapsed)
        return elapsed


def _arrival_factor(covariance: np.ndarray) -> np.ndarray:
    """The arrival factor S (S S^T = covariance), n x n: the directions of zero variance as zero columns.

    Every arrival covariance then gives the window the same variables (xi of n entries; one whose
    column is zero has the minimiser 0 and no other effect), so a window whose covariance changed
    differs from the one before only in the entries of S (:func:`_arrival_change`), even where
    round-off moves an eigenvalue of a singular covariance across zero.
    """
    factor = _square_root(covariance)
    n = covariance.shape[0]
    if factor.shape[1] == n:
        return factor
    # square_root keeps the positive eigenvalues, the last ones in eigh's ascending order.
    padded = np.zeros((n, n))
    padded[:, n - factor.shape[1]:] = factor
    return padded


def _arrival_change(qp: WindowQP, kept: tuple, S_old: np.ndarray):
    """What changes in the KKT matrix from a window of the same shape with the arrival factor ``S_old``.

    Only the entries :math:`-\\mathbf S` of the arrival rows (``x_0 - S xi = x_bar``) differ: the
    change is :math:`\\mathbf P\\mathbf M\\mathbf P^T` on the indices ``P`` of xi and of those rows.

    ``kept`` is the earlier window's ``(columns, refined, depth)`` (``SchurActiveSet.whole_columns``).

    Returns
    -------
    callable
        ``bounded ->`` :class:`vbitools.estimation._active_set.ColumnUpdate` for
        :class:`vbitools.estimation._active_set.SchurActiveSet`, or None if the columns are not those
        of ``bounded``.
    """
    columns, refined, depth = kept
    n, n_xi = qp.n, qp.n_xi
    index = np.r_[np.arange(n_xi), qp.n_z + np.arange(n)]
    change = np.zeros((index.size, index.size))
    delta = -(qp.S - S_old)
    change[n_xi:, :n_xi] = delta
    change[:n_xi, n_xi:] = delta.T
    return lambda bounded: (ColumnUpdate(columns, index, change, refined, depth, owned=False)
                            if columns.shape == (bounded.size, qp.kkt.shape[0]) else None)


def _growth_change(qp: WindowQP, kept: tuple, before: WindowQP):
    """What changes in the KKT matrix from the window one sample shorter (``before``, same arrival).

    The window adds ``e_{L-1}``, ``x_L`` (appended to z) and the rows of the new stage (appended to
    the multipliers). The block-diagonal matrix of the earlier KKT matrix and the block D of the new
    entries has the columns of the earlier one (moved to this window's indices) and those of D^-1;
    the window's matrix differs from it by :math:`\\mathbf P\\mathbf M\\mathbf P^T`, the couplings
    :math:`-\\mathbf A^a` of ``x_{L-1}`` to the new rows.

    ``kept`` is the earlier window's ``(columns, refined, depth)`` (``SchurActiveSet.whole_columns``).

    Returns
    -------
    callable
        ``bounded ->`` :class:`vbitools.estimation._active_set.ColumnUpdate` for
        :class:`vbitools.estimation._active_set.SchurActiveSet`, or None if the bounded variables do
        not extend the earlier ones.
    """
    columns, refined, depth = kept
    n, n_before, n_kkt = qp.n, before.n_z, qp.kkt.shape[0]
    new_rows = qp.n_z + before.n_eq + np.arange(n)                  # the new stage's multipliers
    fresh = np.r_[np.arange(n_before, qp.n_z), new_rows]            # e_{L-1}, x_L; the new rows
    coupled = np.r_[before.x_index[-n:], new_rows]                  # x_{L-1} and the new rows

    def update(bounded: np.ndarray):
        earlier = int(np.count_nonzero(bounded < n_before))
        if earlier != columns.shape[0] or columns.shape[1] != before.kkt.shape[0]:
            return None
        rows = np.zeros((bounded.size, n_kkt))
        rows[:earlier, :n_before] = columns[:, :n_before]
        rows[:earlier, qp.n_z:qp.n_z + before.n_eq] = columns[:, n_before:]
        inverse = np.linalg.inv(qp.kkt[:, fresh].toarray()[fresh])     # (column slices of a CSC matrix)
        rows[earlier:, fresh] = inverse[:, np.searchsorted(fresh, bounded[earlier:])].T
        change = qp.kkt[:, coupled].toarray()[coupled]
        change[:n, :n] = 0.0                     # x_{L-1}'s own block is the earlier matrix's
        return ColumnUpdate(rows, coupled, change, refined, depth, owned=True)

    return update


def _sliding(windows: _WindowSolver, setup: StateSpaceProblem, forward, horizon: int) -> np.ndarray:
    """Last point of every window T = 0 .. n_time - 1 (``forward``: the Kalman pass for the arrival covariances)."""
    model = setup.model
    y = setup.measurements
    n_time, n = y.shape[0], model.n_augmented
    filtered = np.empty((n_time, n))
    prior0 = _prior_mean(setup)
    step = max(n_time // 200, 1)       # progress every 0.5 % of the windows
    for T in range(n_time):
        if T % step == 0:
            report("MHE windows", T / n_time)
        start = max(T - horizon, 0)
        if start == 0:
            mean, key, covariance = prior0, "P0", setup.P0
        else:
            # Arrival at `start`: the MHE's own estimate before it, the filter's prior covariance.
            mean = model.A @ filtered[start - 1]
            key = int(forward.covariance_index[start - 1])
            covariance = forward.next_predicted_covariances[key]
        filtered[T] = windows.solve_last(start, T, mean, key, covariance)
    report("MHE windows", 1.0)
    return filtered


def _prior_mean(setup: StateSpaceProblem) -> np.ndarray:
    return np.zeros(setup.model.n_augmented) if setup.x0 is None else np.asarray(setup.x0, dtype=float)


def _innovations(setup: StateSpaceProblem, filtered: np.ndarray) -> np.ndarray:
    """y_k - G A x_{k-1|k-1} (x_{0|-1} = the prior mean), NaN where missing."""
    model = setup.model
    predicted = np.vstack([_prior_mean(setup)[None, :], filtered[:-1] @ model.A.T])
    return setup.measurements - predicted @ model.C.T


def _output_residuals(setup: StateSpaceProblem, estimates: np.ndarray) -> np.ndarray:
    return setup.measurements - estimates @ setup.model.C.T


def _pairs(lower: np.ndarray, upper: np.ndarray) -> tuple:
    """((lo, hi), ...) of bound vectors, None for an infinite side (the record's JSON-friendly bounds)."""
    return tuple((float(lo) if np.isfinite(lo) else None, float(hi) if np.isfinite(hi) else None)
                 for lo, hi in zip(lower, upper))


def _bounds(model, input_bounds, state_bounds) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bounds on the augmented state [x; u]."""
    n, ns, nu = model.n_augmented, model.n_states, model.n_inputs
    lower, upper = np.full(n, -np.inf), np.full(n, np.inf)
    for name, value, offset, count, unit in (("state_bounds", state_bounds, 0, ns, "state units"),
                                             ("input_bounds", input_bounds, ns, nu, "m/s^2")):
        if value is None:
            continue
        try:
            pairs = np.array(value, dtype=float)
        except (TypeError, ValueError):
            raise ParameterError(f"estimator.{name} must be [lo, hi] or a list of [lo, hi] pairs ({unit}), "
                                 f"got {value!r}") from None
        if pairs.shape == (2,) and name == "input_bounds":
            pairs = np.tile(pairs, (count, 1))
        if pairs.shape != (count, 2):
            raise ParameterError(f"estimator.{name} must be {'[lo, hi] or ' if name == 'input_bounds' else ''}"
                                 f"{count} [lo, hi] pair(s) ({unit}), got {value!r}")
        if np.any(np.isnan(pairs)) or np.any(pairs[:, 0] > pairs[:, 1]):
            raise ParameterError(f"estimator.{name} needs lo <= hi in every pair ({unit}), got {value!r}")
        lower[offset:offset + count], upper[offset:offset + count] = pairs[:, 0], pairs[:, 1]
    return lower, upper
