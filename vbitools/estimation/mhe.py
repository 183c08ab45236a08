"""Moving-horizon estimation (MHE) of the contact-point accelerations, with CasADi.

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

Solution: the equality-constrained problem (no bound active) is solved by a
sparse LU factorisation of its KKT matrix, kept while the window length,
arrival covariance and missing-channel pattern stay the same (in a
stationary record: one factorisation for all windows). Only where that
solution violates a bound is the QP with the bounds solved: by default by an
active-set method on the same factors (exact, warm-started from the previous
window's active set shifted by one sample), which adds the active bounds
through a Schur complement :math:`\\mathbf E_W\\mathbf K^{-1}\\mathbf E_W^T`
whose columns are kept with the factorisation
(:mod:`vbitools.estimation._active_set`); or by a CasADi conic solver
(``solver``) built once per window structure and warm-started from the
projected unconstrained solution. A CasADi answer is checked against the
bounds and equalities and projected onto the bounds to remove the solver's
tolerance; a window the active-set method cannot finish (active bounds
linearly dependent on the equalities) goes to ProxQP.

References
----------
.. [1] C. V. Rao, J. B. Rawlings and J. H. Lee, "Constrained linear state
   estimation -- a moving horizon approach", Automatica 37 (2001) 1619-1628.
.. [2] J. B. Rawlings, D. Q. Mayne and M. M. Diehl, *Model Predictive Control:
   Theory, Computation, and Design*, 2nd ed., Nob Hill, 2017, ch. 4.
.. [3] J. A. E. Andersson et al., "CasADi: a software framework for nonlinear
   optimization and optimal control", Math. Prog. Comp. 11 (2019) 1-36.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.sparse
import scipy.sparse.linalg

from vbitools.estimation._active_set import SchurActiveSet
from vbitools.estimation.akf import KalmanSetup, kalman_setup, result_from_estimates
from vbitools.estimation.covariances import _scaled_change
from vbitools.estimation.kalman import kalman_filter
from vbitools.estimation.registry import KALMAN_SETTINGS, Setting, register_estimator
from vbitools.estimation.smoother import rts_smoother
from vbitools.errors import ParameterError, VbitoolsError
from vbitools.progress import report

__all__ = ["DEFAULT_HORIZON", "MHE_SOLVERS", "MAX_HORIZON", "MAX_CASADI_WINDOWS", "MAX_CASADI_SIZE", "MHESolverError",
           "DEFAULT_SOLVER", "check_cost", "MovingHorizonRecord", "moving_horizon_estimate", "window_problem"]

#: Default window length N, samples (chosen by benchmarks/bench_mhe.py: see docs/performance.md).
DEFAULT_HORIZON = 50
#: Solvers of the bounded windows: the active-set method on the window's KKT system, or a
#: CasADi conic solver.
MHE_SOLVERS = ("active-set", "proxqp", "osqp", "ipopt")
#: Longest window accepted, samples.  Every start-up window (and every missing-sample pattern) is
#: a KKT factorisation of its own, so time and memory grow like N^2: on the two-axle model
#: (10 augmented states, 6 channels) N = 200 took 6 s and 0.5 GB, N = 500 39 s and 2 GB on two
#: shared cores; ``horizon = "full"`` is the one batch problem over the record.
MAX_HORIZON = 250
#: Most windows a record may have when its bounded windows go to a CasADi solver (``solver`` other
#: than "active-set" with a moving horizon): each bounded window takes seconds there (OSQP and
#: ProxQP 4-5 s per window of at most 21 samples of the two-axle model on two shared cores).
MAX_CASADI_WINDOWS = 50
#: Largest bounded batch problem (``horizon = "full"``) given to a CasADi solver, samples times
#: augmented states: on the two-axle model (10 augmented states) 200 samples took Ipopt 3 s,
#: OSQP 37 s and ProxQP over 150 s on two shared cores, 1,000 samples ProxQP over 5 minutes.
MAX_CASADI_SIZE = 1000
#: Longest bounded batch problem (``horizon = "full"``) given to the active-set method, samples:
#: each active bound adds a column to the Schur complement of the whole record's KKT system, so
#: with bounds active at most samples the time grows steeply with the record (the two-axle model
#: with input bounds of +-5 m/s^2 at 2 % noise: 200 samples 0.6 s, 400 samples 24 s, 800 samples
#: 70 s of CPU on two shared cores). A moving horizon solves any record length.
MAX_ACTIVE_SET_BATCH = 250
#: Iteration and time limits of one CasADi solve; the answer is checked afterwards, so a solver that
#: stops early ends in a clear error instead of a run without end.
_CASADI_MAX_ITERATIONS = 10000
_CASADI_MAX_SECONDS = 60.0
#: Default solver of the bounded windows, chosen by measurement (benchmarks/bench_mhe.py,
#: docs/performance.md): the active-set method on the window's cached KKT factors reaches the
#: optimum exactly (the objective of qpOASES to 1e-13, tests/test_mhe.py) in well under 1 ms per
#: full-length bounded window of the two-axle model at N = 50, where ProxQP, the fastest CasADi
#: solver whose answers pass the check, takes seconds (the windows span twelve decades); CasADi's
#: qrqp reports success with violated bounds, and OSQP needs tolerances of 1e-10. A window the
#: active-set method cannot finish goes to ProxQP.
DEFAULT_SOLVER = "active-set"
#: Solvers refused with the reason (CasADi's qrqp reports success on the MHE windows with bounds
#: violated by metres per second squared).
_REFUSED_SOLVERS = {"qrqp": "CasADi's qrqp reports success on these ill-conditioned windows with the bounds "
                            "violated (its answers fail the check)"}


class MHESolverError(VbitoolsError, FloatingPointError):
    """A bounded MHE window's QP solver gave no acceptable answer (bounds or equalities violated, or it stopped)."""


# The solver's answer must meet the bounds and equalities to these (relative) tolerances,
# else the window is an error naming the solver.
_ANSWER_TOLERANCE = 1e-5
# A bound counts as violated by the unconstrained solution beyond this fraction of the
# bound interval's scale (the solver is then called).
_BOUND_TOLERANCE = 1e-12
# KKT factorisations kept (one per window length and missing pattern).
_CACHE_SIZE = 64
# An arrival covariance that differs from the factorised one by at most this (each entry
# relative to sqrt(P_ii P_jj)) reuses the factorisation: the change of the solution is of
# the same relative order, far below the estimate's own uncertainty.
_REUSE_TOLERANCE = 1e-10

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
    "solver": Setting(DEFAULT_SOLVER, (str,), "", "solver for windows with an active bound: the active-set "
                      "method on the window's KKT system, or a CasADi conic solver",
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
        Solver of the bounded windows (``"active-set"`` or a CasADi conic solver).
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
        Bounded windows the active-set method could not finish, solved by
        ProxQP instead.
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

    @property
    def solvers_run(self) -> tuple[str, ...]:
        """The solvers that solved bounded windows: ``()`` if no bound was active, else
        ``solver`` and, after a fallback, ``"proxqp"``."""
        if self.constrained_windows == 0:
            return ()
        run = () if self.fallback_windows >= self.constrained_windows else (self.solver,)
        return run + (("proxqp",) if self.fallback_windows and "proxqp" not in run else ())

    def to_dict(self) -> dict:
        """JSON-friendly fields (the workflow's metrics ``"mhe"``); bounds as ``[lo, hi]`` lists, ``null`` for
        an open side."""
        def pairs(bounds):
            return None if bounds is None else [list(pair) for pair in bounds]

        return {"horizon": self.horizon, "solver": self.solver, "solvers_run": list(self.solvers_run),
                "windows": int(self.windows), "constrained_windows": int(self.constrained_windows),
                "fallback_windows": int(self.fallback_windows), "factorisations": int(self.factorisations),
                "objective": float(self.objective) if np.isfinite(self.objective) else None,
                "input_bounds": pairs(self.input_bounds), "state_bounds": pairs(self.state_bounds)}


@register_estimator("mhe", summary="moving-horizon estimator on the augmented model, optional bounds "
                           "(exact active-set QP; CasADi solvers selectable)",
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
        Solver for bounded windows (:data:`MHE_SOLVERS`): "active-set" (default) or a CasADi conic solver.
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
    if solver in _REFUSED_SOLVERS:
        raise ParameterError(f"estimator.solver = {solver!r} is not offered: {_REFUSED_SOLVERS[solver]}; use one "
                             f"of {', '.join(MHE_SOLVERS)}")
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
                                 fallback_windows=windows.fallbacks)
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
    casadi = bounded and solver != "active-set" and n_time is not None
    if isinstance(horizon, str):
        if bounded and solver == "active-set" and n_time is not None and n_time > MAX_ACTIVE_SET_BATCH:
            raise ParameterError(f"estimator.horizon = 'full' with bounds solves one problem over the record's "
                                 f"{n_time} samples, beyond the limit of {MAX_ACTIVE_SET_BATCH} samples for the "
                                 f"active-set method (its time grows steeply with the active bounds); use a moving "
                                 f"horizon, e.g. estimator.horizon = {DEFAULT_HORIZON}")
        if casadi and n_states is not None and n_time * n_states > MAX_CASADI_SIZE:
            raise ParameterError(f"estimator.solver = {solver!r} on the bounded batch problem (horizon = 'full') of "
                                 f"{n_time} samples x {n_states} augmented states is beyond the limit of "
                                 f"{MAX_CASADI_SIZE} (CasADi's solvers take minutes there); use "
                                 f"estimator.solver = 'active-set' (the default) or a shorter record")
        return
    if isinstance(horizon, bool) or not isinstance(horizon, (int, float, np.integer)):
        return
    if horizon > MAX_HORIZON:
        raise ParameterError(f"estimator.horizon = {horizon!r} samples is beyond the limit of {MAX_HORIZON} samples "
                             f"(time and memory grow with the square of the window length); use "
                             f"estimator.horizon = 'full' for one batch problem over the record")
    if casadi and n_time > MAX_CASADI_WINDOWS:
        raise ParameterError(f"estimator.solver = {solver!r} with a moving horizon solves every bounded window in "
                             f"CasADi, seconds each: the record's {n_time} windows are beyond the limit of "
                             f"{MAX_CASADI_WINDOWS}; use estimator.solver = 'active-set' (the default) or "
                             f"estimator.horizon = 'full' (one batch problem)")


def window_problem(setup: KalmanSetup, start: int, stop: int, prior_mean, prior_covariance):
    """The sparse QP of the window of samples ``start`` ... ``stop`` (inclusive).

    Variables ``z = [xi (n), e_0..e_{L-1} (r each), x_0..x_L (n each)]``;
    cost :math:`\\tfrac12 z^T H z + g^T z`; equalities :math:`A_{eq} z = b`.

    Parameters
    ----------
    setup : KalmanSetup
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
    x_slice : slice
        Where ``x_0..x_L`` sit in ``z`` (reshape to (L + 1, n)).
    """
    structure = _Structure(setup, stop - start, _square_root(prior_covariance),
                           np.isfinite(setup.measurements[start:stop + 1]))
    g, b = structure.vectors(setup.measurements[start:stop + 1], prior_mean)
    return structure.H, g, structure.A_eq, b, structure.x_slice


# --------------------------------------------------------------------------- internals

class _Structure:
    """KKT data of one window shape: length L, arrival factor S, missing pattern."""

    def __init__(self, setup: KalmanSetup, L: int, S: np.ndarray, present: np.ndarray,
                 shared: dict | None = None):
        model = setup.model
        A, G, R = model.A, model.G, model.R
        n, m = A.shape[0], G.shape[0]
        shared = {} if shared is None else shared
        if "L_Q" not in shared:
            shared["L_Q"] = _square_root(model.Q)
        L_Q = shared["L_Q"]
        r = L_Q.shape[1]
        self.n, self.r, self.L = n, r, L
        n_xi, n_e, n_x = S.shape[1], L * r, (L + 1) * n
        self.n_z = n_xi + n_e + n_x
        self.x_slice = slice(n_xi + n_e, self.n_z)
        # Measurement weights per sample: G_s^T R_s^-1 G_s (Hessian) and G_s^T R_s^-1
        # (gradient), computed once per missing-channel pattern (``shared`` keeps them).
        weights = np.empty((L + 1, n, m))
        blocks = np.empty((L + 1, n, n))
        for j in range(L + 1):
            key = present[j].tobytes()
            if key not in shared:
                channels = np.flatnonzero(present[j])
                weight = np.zeros((n, m))
                if channels.size:
                    weight[:, channels] = G[channels].T @ np.linalg.inv(R[np.ix_(channels, channels)])
                shared[key] = (weight, weight @ G)
            weights[j], blocks[j] = shared[key]
        self.weight_stack = weights
        # Hessian: identity on [xi, e], the blocks on x (COO, all at once).
        x0 = n_xi + n_e
        block_rows = (x0 + np.arange(L + 1)[:, None, None] * n + np.arange(n)[None, :, None]
                      + np.zeros((1, 1, n), dtype=int)).ravel()
        block_cols = (x0 + np.arange(L + 1)[:, None, None] * n + np.arange(n)[None, None, :]
                      + np.zeros((1, n, 1), dtype=int)).ravel()
        h_rows = np.concatenate([np.arange(x0), block_rows])
        h_cols = np.concatenate([np.arange(x0), block_cols])
        h_vals = np.concatenate([np.ones(x0), blocks.ravel()])
        self.H = scipy.sparse.csc_matrix((h_vals, (h_rows, h_cols)), shape=(self.n_z, self.n_z))
        # Equalities: x_0 - S xi = x_bar; x_{j+1} - A x_j - L_Q e_j = 0 (COO, all at once).
        i_n, k_n = np.divmod(np.arange(n * n), n)
        i_r, k_r = np.divmod(np.arange(n * r), r)
        i_s, k_s = np.divmod(np.arange(n * n_xi), max(n_xi, 1))
        stage = np.arange(L)[:, None]
        rows = [i_s, np.arange(n),
                ((stage + 1) * n + i_n).ravel(), ((stage + 1) * n + np.arange(n)).ravel(),
                ((stage + 1) * n + i_r).ravel()]
        cols = [k_s, x0 + np.arange(n),
                (x0 + stage * n + k_n).ravel(), (x0 + (stage + 1) * n + np.arange(n)).ravel(),
                (n_xi + stage * r + k_r).ravel()]
        vals = [-S.ravel(), np.ones(n), np.tile(-A.ravel(), L), np.ones(L * n), np.tile(-L_Q.ravel(), L)]
        a_rows, a_cols, a_vals = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
        self.A_eq = scipy.sparse.csc_matrix((a_vals, (a_rows, a_cols)), shape=(n_x, self.n_z))
        # KKT matrix [[H, A_eq^T], [A_eq, 0]], from the same entries.
        kkt_rows = np.concatenate([h_rows, self.n_z + a_rows, a_cols])
        kkt_cols = np.concatenate([h_cols, a_cols, self.n_z + a_rows])
        self._kkt = scipy.sparse.csc_matrix((np.concatenate([h_vals, a_vals, a_vals]), (kkt_rows, kkt_cols)),
                                            shape=(self.n_z + n_x, self.n_z + n_x))
        self.covariance = self.covariance_key = None
        self._lu = None
        self._active_set = None
        self._conic = None

    def vectors(self, y_window: np.ndarray, prior_mean: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        y = np.where(np.isfinite(y_window), y_window, 0.0)
        g = np.zeros(self.n_z)
        g[self.x_slice] = -np.einsum("jnm,jm->jn", self.weight_stack, y).ravel()
        b = np.zeros(self.A_eq.shape[0])
        b[: self.n] = prior_mean
        return g, b

    def solve_unconstrained(self, g: np.ndarray, b: np.ndarray) -> np.ndarray:
        """The minimiser with the equalities only (no bound), from the cached LU factors."""
        if self._lu is None:
            self._lu = scipy.sparse.linalg.splu(self._kkt)
        rhs = np.concatenate([-g, b])
        solution = self._lu.solve(rhs)
        # One step of iterative refinement: a noise-free record's KKT matrix spans many
        # decades (Q_y at 1e-4 of the channel RMS), and a plain LU solve loses digits.
        solution += self._lu.solve(rhs - self._kkt @ solution)
        return solution[: self.n_z]

    def solve_active_set(self, g, b, lower, upper, start, warm=None):
        """Bounded minimiser by the active-set method on the cached KKT factors.

        The active bounds enter through a Schur complement on the factors of
        the window's equality-constrained KKT matrix
        (:class:`vbitools.estimation._active_set.SchurActiveSet`), whose
        columns are kept with the structure, so windows of the same shape
        share them.

        Returns ``(z, (lower_set, upper_set))`` (the sets as masks over
        ``z``), or ``None`` if the active bounds are linearly dependent on
        the equalities or the dual active-set method exceeds its step limit.
        """
        if self._lu is None:
            self.solve_unconstrained(g, b)
        n_z = self.n_z
        lbx, ubx = np.full(n_z, -np.inf), np.full(n_z, np.inf)
        lbx[self.x_slice] = np.tile(lower, self.L + 1)
        ubx[self.x_slice] = np.tile(upper, self.L + 1)
        bounded = np.flatnonzero(np.isfinite(lbx) | np.isfinite(ubx))
        if self._active_set is None or not np.array_equal(self._active_set.bounded, bounded):
            self._active_set = SchurActiveSet(self._kkt, self._lu, bounded)
        rhs = np.concatenate([-g, b])
        solved = self._active_set.solve(rhs, start, lbx[bounded], ubx[bounded],
                                        None if warm is None else (warm[0][bounded], warm[1][bounded]))
        if solved is None:
            return None
        w, (low, high) = solved
        masks = []
        for mask in (low, high):
            full = np.zeros(n_z, dtype=bool)
            full[bounded] = mask
            masks.append(full)
        return w[:n_z], tuple(masks)

    def solve_bounded(self, g, b, lower, upper, start, solver: str) -> np.ndarray:
        import casadi

        if self._conic is None:
            self._H_dm = _to_dm(self.H)
            self._A_dm = _to_dm(self.A_eq)
            options = {"proxqp": {"proxqp": {"max_iter": _CASADI_MAX_ITERATIONS}, "error_on_fail": False},
                       "osqp": {"osqp": {"verbose": False, "eps_abs": 1e-10, "eps_rel": 1e-10,
                                         "polish": True, "max_iter": 200000}, "error_on_fail": False},
                       "ipopt": {"nlpsol": "ipopt", "error_on_fail": False,
                                 "nlpsol_options": {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False,
                                                    "ipopt.tol": 1e-12,
                                                    "ipopt.max_iter": _CASADI_MAX_ITERATIONS,
                                                    "ipopt.max_wall_time": _CASADI_MAX_SECONDS}}}[solver]
            plugin = "nlpsol" if solver == "ipopt" else solver
            self._conic = casadi.conic("mhe_window", plugin, {"h": self._H_dm.sparsity(),
                                                               "a": self._A_dm.sparsity()}, options)
        lbx = np.full(self.n_z, -np.inf)
        ubx = np.full(self.n_z, np.inf)
        lbx[self.x_slice] = np.tile(lower, self.L + 1)
        ubx[self.x_slice] = np.tile(upper, self.L + 1)
        solution = self._conic(h=self._H_dm, g=g, a=self._A_dm, lba=b, uba=b, lbx=lbx, ubx=ubx,
                               x0=np.clip(start, lbx, ubx))
        z = np.asarray(solution["x"]).ravel()
        # Check the answer, not the solver's word for it (qrqp reports success on
        # these problems with bounds violated by metres per second squared).
        scale = np.where(np.isfinite(ubx - lbx), np.abs(ubx - lbx), 1.0)
        bound_error = np.max(np.maximum(lbx - z, z - ubx) / scale, initial=0.0)
        equality_error = np.max(np.abs(self.A_eq @ z - b)) / max(np.max(np.abs(b)), np.max(np.abs(z)), 1e-300)
        if not np.all(np.isfinite(z)) or bound_error > _ANSWER_TOLERANCE or equality_error > _ANSWER_TOLERANCE:
            raise MHESolverError(
                f"the MHE window QP has no acceptable solution from solver {solver!r} (bounds violated by "
                f"{bound_error:.2g}, equalities by {equality_error:.2g} relative, within its limits of "
                f"{_CASADI_MAX_ITERATIONS} iterations); try estimator.solver = 'active-set' or 'proxqp', "
                f"or wider bounds")
        return z


class _WindowSolver:
    """Solves window problems, caching the KKT structures."""

    def __init__(self, setup: KalmanSetup, lower: np.ndarray, upper: np.ndarray, solver: str):
        self.setup, self.lower, self.upper, self.solver = setup, lower, upper, solver
        self.bounded = bool(np.any(np.isfinite(lower)) or np.any(np.isfinite(upper)))
        self.scale = np.where(np.isfinite(upper - lower), np.abs(upper - lower), 1.0)
        self.count = self.constrained = self.factorisations = self.fallbacks = 0
        self._active = None
        self.objective = float("nan")
        self.cache: OrderedDict = OrderedDict()
        self.shared: dict = {}   # process-noise factor and per-pattern measurement weights

    def structure(self, start: int, stop: int, covariance_key, covariance: np.ndarray) -> _Structure:
        """The KKT structure of a window; reused while the arrival covariance changes by round-off only."""
        present = np.isfinite(self.setup.measurements[start:stop + 1])
        key = (stop - start, present.tobytes())
        cached = self.cache.get(key)
        if cached is not None and (cached.covariance_key == covariance_key
                                   or _scaled_change(covariance, cached.covariance) <= _REUSE_TOLERANCE):
            self.cache.move_to_end(key)
            return cached
        built = _Structure(self.setup, stop - start, _square_root(covariance), present, self.shared)
        built.covariance, built.covariance_key = covariance, covariance_key
        self.factorisations += 1
        self.cache[key] = built
        self.cache.move_to_end(key)
        if len(self.cache) > _CACHE_SIZE:
            self.cache.popitem(last=False)
        return built

    def _warm(self, structure: _Structure, start: int, unconstrained: np.ndarray):
        """The previous bounded window's active set, moved to this window's samples.

        Samples the previous window did not hold (the new last sample) start
        with the bounds that the unconstrained minimiser violates there.
        """
        if self._active is None:
            return None
        previous_start, previous, (low, high) = self._active
        shift = start - previous_start
        n = structure.n
        x = unconstrained[structure.x_slice].reshape(-1, n)
        result = []
        for mask, violated in ((low, x < self.lower), (high, x > self.upper)):
            x_old = mask[previous.x_slice].reshape(-1, n)
            x_new = violated.copy()
            kept = x_old[max(shift, 0):shift + structure.L + 1]
            x_new[:kept.shape[0]] = kept
            full = np.zeros(structure.n_z, dtype=bool)
            full[structure.x_slice] = x_new.ravel()
            result.append(full)
        return tuple(result)

    def solve(self, start: int, stop: int, prior_mean: np.ndarray, covariance_key="P0",
              covariance: np.ndarray | None = None) -> np.ndarray:
        """All states x_0..x_L of the window, shape (L + 1, n).

        ``covariance_key`` identifies the arrival covariance (equal keys: equal covariances).
        """
        covariance = self.setup.P0 if covariance is None else covariance
        structure = self.structure(start, stop, covariance_key, covariance)
        g, b = structure.vectors(self.setup.measurements[start:stop + 1], prior_mean)
        z = structure.solve_unconstrained(g, b)
        self.count += 1
        x = z[structure.x_slice].reshape(-1, structure.n)
        if self.bounded and np.any((x < self.lower - _BOUND_TOLERANCE * self.scale)
                                   | (x > self.upper + _BOUND_TOLERANCE * self.scale)):
            self.constrained += 1
            solved = None
            if self.solver == "active-set":
                solved = structure.solve_active_set(g, b, self.lower, self.upper, z,
                                                    self._warm(structure, start, z))
            if solved is not None:
                z, active = solved
                self._active = (start, structure, active)
            else:
                # Dependent active bounds or the dual method's step limit (or a CasADi solver was asked for).
                solver = "proxqp" if self.solver == "active-set" else self.solver
                self.fallbacks += self.solver == "active-set"
                z = structure.solve_bounded(g, b, self.lower, self.upper, z, solver)
            x = np.clip(z[structure.x_slice].reshape(-1, structure.n), self.lower, self.upper)
        self.objective = float(0.5 * z @ (structure.H @ z) + g @ z)
        return x


def _sliding(windows: _WindowSolver, setup: KalmanSetup, forward, horizon: int) -> np.ndarray:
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
        filtered[T] = windows.solve(start, T, mean, key, covariance)[-1]
    report("MHE windows", 1.0)
    return filtered


def _prior_mean(setup: KalmanSetup) -> np.ndarray:
    return np.zeros(setup.model.n_augmented) if setup.x0 is None else np.asarray(setup.x0, dtype=float)


def _innovations(setup: KalmanSetup, filtered: np.ndarray) -> np.ndarray:
    """y_k - G A x_{k-1|k-1} (x_{0|-1} = the prior mean), NaN where missing."""
    model = setup.model
    predicted = np.vstack([_prior_mean(setup)[None, :], filtered[:-1] @ model.A.T])
    return setup.measurements - predicted @ model.G.T


def _output_residuals(setup: KalmanSetup, estimates: np.ndarray) -> np.ndarray:
    return setup.measurements - estimates @ setup.model.G.T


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


def _square_root(covariance: np.ndarray) -> np.ndarray:
    """A factor F with F F^T = covariance, without the directions of zero variance.

    Negative eigenvalues of round-off size count as zero; the arrival and
    process-noise covariances of the vehicle models are singular or nearly
    so (a condition number of 1e19 is usual), which is why the MHE never
    inverts them.
    """
    covariance = np.asarray(covariance, dtype=float)
    eigenvalues, vectors = scipy.linalg.eigh(0.5 * (covariance + covariance.T))
    keep = eigenvalues > 0
    return vectors[:, keep] * np.sqrt(eigenvalues[keep])


def _to_dm(matrix):
    import casadi

    csc = scipy.sparse.csc_matrix(matrix)
    csc.sort_indices()
    sparsity = casadi.Sparsity(csc.shape[0], csc.shape[1], csc.indptr.tolist(), csc.indices.tolist())
    return casadi.DM(sparsity, csc.data.tolist())
