"""Augmented Kalman filter (AKF) for unknown-input estimation (Eqs. 30-35).

The unknown input :math:`\\mathbf u_k` (the contact-point accelerations
:math:`\\ddot{\\mathbf u}_{cp,k}`) of the discrete system

.. math::

    \\mathbf x_{k+1} = \\mathbf A \\mathbf x_k + \\mathbf B \\mathbf u_k + \\mathbf w_k,
    \\qquad
    \\mathbf y_k = \\mathbf C \\mathbf x_k + \\mathbf D \\mathbf u_k + \\mathbf v_k

is modelled as a random walk, :math:`\\mathbf u_{k+1} = \\mathbf u_k +
\\boldsymbol\\eta_k` (Eq. 30), and appended to the state (Eqs. 31-33):

.. math::

    \\mathbf A^a = \\begin{bmatrix} \\mathbf A & \\mathbf B \\\\ \\mathbf 0 & \\mathbf I \\end{bmatrix},
    \\quad
    \\mathbf C^a = [\\mathbf C \\;\\; \\mathbf D],
    \\quad
    \\mathbf Q_a = \\begin{bmatrix} \\mathbf Q_x & \\mathbf 0 \\\\ \\mathbf 0 & \\mathbf Q_u \\end{bmatrix}.

A standard Kalman filter on the augmented system (Eqs. 34-35) estimates the
state and the input together.

Conventions
-----------
``x0`` and ``P0`` are the prior mean and covariance of the augmented state at
the FIRST sample, before its measurement is used: the filter starts with the
measurement update of sample 0. Missing measurements are NaN; a NaN channel
at a sample is left out of that sample's update (only the finite rows of
:math:`\\mathbf C^a` and of :math:`\\mathbf R` are used).

The fast path
-------------
The covariance recursion does not depend on the data, only on which channels
are present. Within a run of samples with the same channels, the filter
iterates the covariance recursion (Joseph form) until the prior covariance
stops changing (relative change per step below ``tolerance``, 1e-15, or at
its round-off floor); from there on the gain
is constant to that tolerance, so the state recursion is the linear
time-invariant filter
:math:`\\hat{\\mathbf x}_{k+1|k} = \\mathbf A^a(\\mathbf I - \\mathbf K\\mathbf C^a)
\\hat{\\mathbf x}_{k|k-1} + \\mathbf A^a\\mathbf K\\mathbf y_k`, which is run
for the whole run at once by a blocked recursion (:func:`linear_recursion`).
The result is the time-varying filter up to round-off and the convergence
tolerance.

A change of the missing-channel pattern starts a new transient, and with
scattered missing samples the next change comes before it has decayed. After
the first run, a run of at least 4 samples whose start covariance is within
1 (each entry relative to :math:`\\sqrt{P_{ii}P_{jj}}`) of the stationary
covariance :math:`\\bar{\\mathbf P}` of its channels is computed in closed
form, vectorised over the run (:func:`_transient_run`: the stationary filter
restarted from the run's prior mean, corrected for the extra prior covariance
:math:`\\boldsymbol\\delta_0 = \\mathbf P_{s|s-1} - \\bar{\\mathbf P}`);
:math:`\\bar{\\mathbf P}` is the covariance an earlier run of the same channels
converged to, or the DARE solution polished by covariance steps. The missing
samples themselves, the first run and the first samples after a long outage
are stepped one by one.

References
----------
.. [1] E. Lourens, E. Reynders, G. De Roeck, G. Degrande and G. Lombaert,
   "An augmented Kalman filter for force identification in structural
   dynamics", Mechanical Systems and Signal Processing 27 (2012) 446-460.
.. [2] F. Naets, J. Cuadrado and W. Desmet, "Stable force identification in
   structural dynamics using Kalman filtering and dummy-measurements",
   Mechanical Systems and Signal Processing 50-51 (2015) 235-248.
.. [3] D. Simon, *Optimal State Estimation*, Wiley, 2006, §5.1 (Joseph form),
   §7.3 (steady-state filter), §10.4 (innovation likelihood).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vbitools._validation import renamed_argument
from vbitools.errors import ParameterError
from vbitools.estimation.augmented import AugmentedModel
from vbitools.estimation.covariances import (
    FLOOR_STEPS as _FLOOR_STEPS,
    FLOOR_TOLERANCE as _FLOOR_TOLERANCE,
    _covariance_step,
    _covariance_update,
    _scaled_change,
    covariance_matrix,
)
from vbitools.estimation.problem import check_measurements
from vbitools.estimation.recursion import linear_recursion
from vbitools.estimation.steady import SteadyState, _stationary_prior, steady_state

__all__ = [
    "predict",
    "update",
    "ForwardPass",
    "kalman_filter",
    "steady_state_filter",
]

_LOG_2PI = math.log(2.0 * math.pi)
# Runs of one missing-channel pattern shorter than this are stepped sample by
# sample; longer ones (after the first run) use the closed-form transient.
_TRANSIENT_MIN_RUN = 4
# Largest deviation of a run's start covariance from the stationary one, each entry
# relative to sqrt(P_ii P_jj), for the closed form: after a long outage (deviations of
# 1e10) the closed form loses digits (1e-5 of the covariance; 1e-10 at 1e4, 1e-14 at the
# 1e-1 of a one-sample gap), so the first samples after it are stepped one by one.
_TRANSIENT_MAX_DEVIATION = 1.0
# Samples of a run computed by the closed-form transient at most; a run that
# has not converged by then continues sample by sample.
_TRANSIENT_MAX_OFFSETS = 2048
# Runs at least this long are checked for convergence of the closed-form transient.
_CONVERGENCE_CHECK_MIN_RUN = 256
# Samples of a pattern's stationary-filter trajectory computed at once.
_TRAJECTORY_STRETCH = 16384


def predict(x, P, A, Q) -> tuple[np.ndarray, np.ndarray]:
    """Time update of the Kalman filter (Eq. 34).

    .. math::

        \\hat{\\mathbf x}_{k|k-1} = \\mathbf A\\hat{\\mathbf x}_{k-1|k-1}, \\qquad
        \\mathbf P_{k|k-1} = \\mathbf A\\mathbf P_{k-1|k-1}\\mathbf A^T + \\mathbf Q

    Parameters
    ----------
    x : ndarray, shape (n,)
        Posterior mean at k-1, state units.
    P : ndarray, shape (n, n)
        Posterior covariance at k-1, (state units)^2.
    A : ndarray, shape (n, n)
        State matrix.
    Q : ndarray, shape (n, n)
        Process-noise covariance, (state units)^2.

    Returns
    -------
    x, P : ndarray
        Prior mean and (symmetrised) covariance at k.
    """
    A = np.asarray(A, dtype=float)
    P_prior = A @ np.asarray(P, dtype=float) @ A.T + np.asarray(Q, dtype=float)
    return A @ np.asarray(x, dtype=float), 0.5 * (P_prior + P_prior.T)


def update(x, P, y, C=None, R=None, *, G=None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Measurement update of the Kalman filter (Eq. 35) in Joseph form.

    .. math::

        \\mathbf S = \\mathbf C\\mathbf P\\mathbf C^T + \\mathbf R, \\quad
        \\mathbf K = \\mathbf P\\mathbf C^T\\mathbf S^{-1}, \\quad
        \\hat{\\mathbf x}^+ = \\hat{\\mathbf x} + \\mathbf K(\\mathbf y - \\mathbf C\\hat{\\mathbf x}),

        \\mathbf P^+ = (\\mathbf I - \\mathbf K\\mathbf C)\\mathbf P(\\mathbf I - \\mathbf K\\mathbf C)^T
        + \\mathbf K\\mathbf R\\mathbf K^T .

    The Joseph form equals Eq. (35)'s :math:`\\mathbf P - \\mathbf K\\mathbf C\\mathbf P`
    in exact arithmetic, but it is a sum of two positive semi-definite terms,
    so round-off in K cannot make P lose symmetry or positive definiteness
    (the short form subtracts two nearly equal matrices; over 10^6 samples
    with well-observed states it can drift indefinite). Simon (2006) §5.1.

    Parameters
    ----------
    x : ndarray, shape (n,)
        Prior mean, state units.
    P : ndarray, shape (n, n)
        Prior covariance, (state units)^2.
    y : ndarray, shape (m,)
        Measurement, output units; NaN entries are skipped.
    C : ndarray, shape (m, n)
        Observation matrix.
    R : ndarray, shape (m, m)
        Measurement-noise covariance, (output units)^2.
    G : ndarray, optional
        The old name of ``C``, accepted for one release (``DeprecationWarning``).

    Returns
    -------
    x, P : ndarray
        Posterior mean and covariance.
    innovation : ndarray, shape (m,)
        :math:`\\mathbf y - \\mathbf C\\hat{\\mathbf x}`; NaN where y is NaN.
    S : ndarray, shape (m_finite, m_finite)
        Innovation covariance of the finite channels.
    """
    C = renamed_argument("update", "G", G, "C", C)
    if C is None or R is None:
        raise ParameterError("update: C (observation matrix) and R (measurement-noise covariance) are required")
    x = np.asarray(x, dtype=float)
    P = np.asarray(P, dtype=float)
    y = np.asarray(y, dtype=float)
    present = np.flatnonzero(np.isfinite(y))
    C_s = np.asarray(C, dtype=float)[present]
    R_s = np.asarray(R, dtype=float)[np.ix_(present, present)]
    K, P_post, _, S, _, _ = _covariance_update(P, C_s, R_s)
    innovation = np.full(y.shape, np.nan)
    innovation[present] = y[present] - C_s @ x
    return x + K @ innovation[present], P_post, innovation, S


@dataclass(frozen=True)
class ForwardPass:
    """Output of a forward Kalman-filter pass on an augmented model.

    Covariances are stored once per distinct value: sample k uses
    ``filtered_covariances[covariance_index[k]]``; in a converged run all
    samples share one entry.

    Parameters
    ----------
    predicted_states : ndarray, shape (n_time + 1, n)
        :math:`\\hat{\\mathbf x}^a_{k|k-1}` for k = 0..n_time (the last row is
        the prediction past the record).
    filtered_states : ndarray, shape (n_time, n)
        :math:`\\hat{\\mathbf x}^a_{k|k}`.
    innovations : ndarray, shape (n_time, n_outputs)
        :math:`\\mathbf y_k - \\mathbf C^a\\hat{\\mathbf x}^a_{k|k-1}`, NaN where missing.
    covariance_index : ndarray of int, shape (n_time,)
        Index of the covariances used at each sample.
    filtered_covariances : ndarray, shape (n_distinct, n, n)
        :math:`\\mathbf P_{k|k}`.
    next_predicted_covariances : ndarray, shape (n_distinct, n, n)
        :math:`\\mathbf P_{k+1|k} = \\mathbf A^a\\mathbf P_{k|k}(\\mathbf A^a)^T + \\mathbf Q_a`.
    log_likelihood : float
        Innovation log-likelihood, natural log.
    converged_at : ndarray of int
        Sample at which the covariance recursion converged in each run of
        identical missing-channel pattern (-1: did not converge in the run).
    """

    predicted_states: np.ndarray
    filtered_states: np.ndarray
    innovations: np.ndarray
    covariance_index: np.ndarray
    filtered_covariances: np.ndarray
    next_predicted_covariances: np.ndarray
    log_likelihood: float
    converged_at: np.ndarray

    @property
    def filtered_std(self) -> np.ndarray:
        """Posterior standard deviations, shape (n_time, n)."""
        table = np.sqrt(np.maximum(np.diagonal(self.filtered_covariances, axis1=1, axis2=2), 0.0))
        return table[self.covariance_index]


def kalman_filter(model: AugmentedModel, measurements, *, x0=None, P0=None, fast: bool = True,
                  tolerance: float = 1e-15) -> ForwardPass:
    """Run the time-varying augmented Kalman filter (Eqs. 34-35).

    Parameters
    ----------
    model : AugmentedModel
        Augmented system and covariances.
    measurements : array_like, shape (n_time, n_outputs)
        Measurements :math:`\\mathbf y_k`, output units; NaN marks a missing
        sample of a channel.
    x0 : array_like, shape (n,), optional
        Prior mean of the augmented state at sample 0. Default zeros.
    P0 : array_like, shape (n, n), optional
        Prior covariance at sample 0. Default: the steady-state prior
        covariance (:func:`steady_state`), i.e. the filter starts in its
        stationary regime.
    fast : bool
        Use the converged-gain fast path (see the module notes). ``False``
        runs the plain per-sample recursion (the reference).
    tolerance : float
        Change of :math:`\\mathbf P_{k+1|k}` per step, each entry relative to
        :math:`\\sqrt{P_{ii}P_{jj}}` (so independent of the state units),
        below which the covariance recursion counts as converged. The
        recursion also counts as converged when the change is below 1e-12
        and has not reached a new minimum for 500 steps (it is then at its
        round-off floor). A change :math:`\\delta` per step with
        convergence rate :math:`\\rho` leaves the gain off by about
        :math:`\\delta/(1-\\rho)`, hence the strict default.

    Returns
    -------
    ForwardPass
    """
    y = check_measurements(measurements, model.n_outputs)
    x0, P0 = _prior(model, x0, P0)
    if fast:
        return _forward_transients(model, y, x0, P0, tolerance=tolerance)
    return _forward(model, y, x0, P0, tolerance=tolerance, converge=False, steady_prior=None)


def steady_state_filter(model: AugmentedModel, measurements, *, x0=None,
                        steady: SteadyState | None = None) -> ForwardPass:
    """Run the steady-state augmented Kalman filter.

    Every sample uses the stationary prior covariance :math:`\\mathbf
    P_\\infty` of :func:`steady_state`; with all channels present the gain is
    the constant :math:`\\mathbf K_\\infty`. At a sample with missing channels
    the gain is recomputed from :math:`\\mathbf P_\\infty` for the present
    channels only (an approximation: the exact filter would let the
    covariance grow during the gap; use :func:`kalman_filter` for that).

    Parameters
    ----------
    model : AugmentedModel
        Augmented system and covariances.
    measurements : array_like, shape (n_time, n_outputs)
        Measurements, output units; NaN marks missing.
    x0 : array_like, shape (n,), optional
        Prior mean at sample 0 (default zeros).
    steady : SteadyState, optional
        Precomputed steady state (default: computed here).

    Returns
    -------
    ForwardPass
    """
    y = check_measurements(measurements, model.n_outputs)
    steady = steady_state(model) if steady is None else steady
    x0, _ = _prior(model, x0, steady.predicted_covariance)
    return _forward(model, y, x0, steady.predicted_covariance, tolerance=0.0, converge=True,
                    steady_prior=steady.predicted_covariance)


# --------------------------------------------------------------------------- internals

def _forward(model: AugmentedModel, y: np.ndarray, x0: np.ndarray, P0: np.ndarray, *, tolerance: float,
             converge: bool, steady_prior: np.ndarray | None) -> ForwardPass:
    A, C, Q, R = model.A, model.C, model.Q, model.R
    N, m = y.shape
    n = A.shape[0]
    present = np.isfinite(y)
    x_pred = np.empty((N + 1, n))
    x_filt = np.empty((N, n))
    innovations = np.full((N, m), np.nan)
    covariance_index = np.empty(N, dtype=np.intp)
    filtered_list: list[np.ndarray] = []
    next_list: list[np.ndarray] = []
    pattern_cache: dict[bytes, tuple] = {}
    log_likelihood = 0.0
    x_pred[0] = x0
    P = np.array(P0, dtype=float)
    starts, ends = _pattern_runs(present)
    converged_at = np.full(len(starts), -1, dtype=np.intp)
    for run, (start, end) in enumerate(zip(starts, ends)):
        channels = np.flatnonzero(present[start])
        C_s = C[channels]
        R_s = R[np.ix_(channels, channels)]
        y_run = y[start:end][:, channels]
        if steady_prior is not None:
            key = present[start].tobytes()
            if key not in pattern_cache:
                K, P_filt, P_next, _, S_inv, log_det = _covariance_step(steady_prior, A, C_s, R_s, Q)
                filtered_list.append(P_filt)
                next_list.append(P_next)
                pattern_cache[key] = (K, S_inv, log_det, len(filtered_list) - 1)
            K, S_inv, log_det, index = pattern_cache[key]
            log_likelihood += _constant_gain_run(A, C_s, K, S_inv, log_det, y_run, x_pred, x_filt,
                                                 innovations, start, end, channels)
            covariance_index[start:end] = index
            converged_at[run] = start
            continue
        k = start
        smallest_change, since_smallest = np.inf, 0
        while k < end:
            K, P_filt, P_next, _, S_inv, log_det = _covariance_step(P, A, C_s, R_s, Q)
            filtered_list.append(P_filt)
            next_list.append(P_next)
            index = len(filtered_list) - 1
            innovation = y_run[k - start] - C_s @ x_pred[k]
            x_filt[k] = x_pred[k] + K @ innovation
            x_pred[k + 1] = A @ x_filt[k]
            innovations[k, channels] = innovation
            log_likelihood -= 0.5 * (channels.size * _LOG_2PI + log_det + innovation @ S_inv @ innovation)
            covariance_index[k] = index
            converged = False
            if converge:
                change = _scaled_change(P_next, P)
                if change < smallest_change:
                    smallest_change, since_smallest = change, 0
                else:
                    since_smallest += 1
                # Converged: below the tolerance, or stuck at the round-off floor
                # (below _FLOOR_TOLERANCE without a new minimum for _FLOOR_STEPS steps).
                converged = change <= tolerance or (change <= _FLOOR_TOLERANCE and since_smallest >= _FLOOR_STEPS)
            P = P_next
            k += 1
            if converged and k < end:
                converged_at[run] = k
                log_likelihood += _constant_gain_run(A, C_s, K, S_inv, log_det, y_run[k - start:], x_pred,
                                                     x_filt, innovations, k, end, channels)
                covariance_index[k:end] = index
                k = end
    if filtered_list:
        filtered = np.array(filtered_list)
        following = np.array(next_list)
    else:
        filtered = following = np.zeros((0, n, n))
    return ForwardPass(predicted_states=x_pred, filtered_states=x_filt, innovations=innovations,
                       covariance_index=covariance_index, filtered_covariances=filtered,
                       next_predicted_covariances=following, log_likelihood=float(log_likelihood),
                       converged_at=converged_at)


class _PatternTransient:
    """Stationary filter of one set of channels and the tables of its closed-form transient.

    With :math:`\\bar{\\mathbf P}` the fixed point of the covariance step for
    these channels, :math:`\\bar{\\mathbf K}` its gain,
    :math:`\\bar{\\mathbf F} = \\mathbf A(\\mathbf I - \\bar{\\mathbf K}\\mathbf C)`,
    the tables hold :math:`\\mathbf V_j = \\bar{\\mathbf F}^j`,
    :math:`\\mathbf W_j = (\\mathbf I - \\bar{\\mathbf K}\\mathbf C)\\mathbf V_j` and the
    Gramians :math:`\\mathbf O_j = \\sum_{i<j}\\mathbf V_i^T\\mathbf C^T
    \\bar{\\mathbf S}^{-1}\\mathbf C\\mathbf V_i`.
    """

    def __init__(self, A, C_s, R_s, Q, P_bar, channels):
        n = A.shape[0]
        K, P_filt, _, _, S_inv, log_det = _covariance_step(P_bar, A, C_s, R_s, Q)
        self.channels = channels
        self.C = C_s
        self.P = P_bar
        self.P_filtered = P_filt
        self.K = K
        self.S_inv = S_inv
        self.log_det = log_det
        self.I_KC = np.eye(n) - K @ C_s
        self.F = A @ self.I_KC
        self.AK = A @ K
        self.S_inv_C = S_inv @ C_s
        self.H = C_s.T @ self.S_inv_C
        scale = np.sqrt(np.maximum(np.diagonal(P_bar), np.finfo(float).tiny))
        self.inverse_scale = 1.0 / np.outer(scale, scale)
        self.powers = np.eye(n)[None]
        self.filtered_powers = self.I_KC[None]
        self.gramians = np.zeros((1, n, n))
        self.trajectory = None    # (start, stop, x_pred, x_filt, innovations) of the stationary filter

    def near(self, P) -> bool:
        """Whether P is within _TRANSIENT_MAX_DEVIATION of the stationary covariance (unit-free)."""
        return bool(np.max(np.abs(P - self.P) * self.inverse_scale) <= _TRANSIENT_MAX_DEVIATION)

    def extend(self, T: int) -> None:
        """Make the tables hold offsets 0..T."""
        have = self.powers.shape[0] - 1
        if have >= T:
            return
        T = max(T, 2 * have)
        n = self.F.shape[0]
        powers = np.empty((T + 1, n, n))
        gramians = np.empty((T + 1, n, n))
        powers[:have + 1] = self.powers
        gramians[:have + 1] = self.gramians
        for j in range(have, T):
            powers[j + 1] = self.F @ powers[j]
            term = powers[j].T @ self.H @ powers[j]
            gramians[j + 1] = gramians[j] + 0.5 * (term + term.T)
        self.powers, self.gramians = powers, gramians
        self.filtered_powers = self.I_KC @ powers

    def trajectory_for(self, y, start: int, end: int, x_start):
        """The stationary filter's trajectory over samples start..end (any initial state)."""
        if self.trajectory is not None and self.trajectory[0] <= start and end <= self.trajectory[1]:
            return self.trajectory
        stop = min(y.shape[0], max(end, start + _TRAJECTORY_STRETCH))
        y_seg = np.array(y[start:stop][:, self.channels])
        # Outside this pattern's runs its channels may be missing: hold the last
        # value (the trajectory there only needs to stay finite; each run
        # restarts it from the filter's own state).
        finite = np.isfinite(y_seg)
        if not np.all(finite):
            rows = np.where(finite, np.arange(y_seg.shape[0])[:, None], 0)
            np.maximum.accumulate(rows, axis=0, out=rows)
            y_seg = y_seg[rows, np.arange(y_seg.shape[1])]
            y_seg[~np.isfinite(y_seg)] = 0.0
        x_pred = linear_recursion(self.F, y_seg @ self.AK.T, x_start)
        innovation = y_seg - x_pred[:-1] @ self.C.T
        x_filt = x_pred[:-1] + innovation @ self.K.T
        self.trajectory = (start, stop, x_pred, x_filt, innovation)
        return self.trajectory


def _transient_run(pattern: _PatternTransient, y, start: int, length: int, x_start, P_start, *,
                   tolerance: float, x_pred, x_filt, A, Q):
    """Closed-form time-varying filter over (a prefix of) one run.

    For a run whose stationary filter is known, with :math:`\\boldsymbol\\delta_0 =
    \\mathbf P_{s|s-1} - \\bar{\\mathbf P}` and the stationary filter restarted from
    the run's prior mean (trajectory :math:`\\bar{\\mathbf x}_j`, innovations
    :math:`\\boldsymbol\\varepsilon_j`), the time-varying filter is exactly

    .. math::

        \\mathbf X_j = (\\mathbf I + \\boldsymbol\\delta_0\\mathbf O_j)^{-1}\\boldsymbol\\delta_0, \\quad
        \\boldsymbol\\xi_j = \\sum_{i<j}\\mathbf V_i^T\\mathbf C^T\\bar{\\mathbf S}^{-1}\\boldsymbol\\varepsilon_i,

        \\mathbf P_{s+j|s+j-1} = \\bar{\\mathbf P} + \\mathbf V_j\\mathbf X_j\\mathbf V_j^T, \\quad
        \\hat{\\mathbf x}_{s+j|s+j-1} = \\bar{\\mathbf x}_j + \\mathbf V_j\\mathbf X_j\\boldsymbol\\xi_j,

    (the initial-covariance correction of the stationary filter: its error from
    the extra prior uncertainty is :math:`\\mathbf V_j\\boldsymbol\\eta`, and
    :math:`\\mathbf X_j\\boldsymbol\\xi_j` is the least-squares estimate of
    :math:`\\boldsymbol\\eta` from the innovations). Returns the number of
    samples done (all, or up to convergence), the index of convergence (-1:
    none), the covariance chunks, the log-likelihood of the samples done and
    the prior covariance after them.
    """
    n = pattern.F.shape[0]
    t_start, _, xg, xfg, eg = pattern.trajectory_for(y, start, start + length, x_start)
    o = start - t_start
    J = min(length, _TRANSIENT_MAX_OFFSETS)
    pattern.extend(J)
    V = pattern.powers[:J + 1]
    W = pattern.filtered_powers[:J]
    O = pattern.gramians[1:J + 1]
    delta0 = P_start - pattern.P
    shift = x_start - xg[o]
    innovation = eg[o:o + J] - (V[:J] @ shift) @ pattern.C.T
    h = innovation @ pattern.S_inv_C
    xi = np.zeros((J + 1, n))
    np.cumsum(np.matmul(V[:J].transpose(0, 2, 1), h[:, :, None])[:, :, 0], axis=0, out=xi[1:])
    M = np.eye(n) + delta0 @ O
    X = np.empty((J + 1, n, n))
    X[0] = delta0
    X[1:] = np.linalg.solve(M, np.broadcast_to(delta0, M.shape))
    P_filt = pattern.P_filtered + W @ X[1:] @ W.transpose(0, 2, 1)
    # Each entry's prediction from its own filtered covariance, as the per-sample step
    # (the smoother's gain needs the pair consistent: the stationary P is a fixed point
    # only to the round-off floor of the covariance step).
    P_following = A @ P_filt @ A.T + Q
    P_following = 0.5 * (P_following + P_following.transpose(0, 2, 1))
    converged = -1
    if length > _CONVERGENCE_CHECK_MIN_RUN:
        # Convergence, the rule of the per-sample path: change of the prior per step
        # (a shorter run ends before a transient started at a gap has decayed).
        previous = np.concatenate([P_start[None], P_following[:-1]])
        scale = np.sqrt(np.maximum(np.diagonal(P_following, axis1=1, axis2=2), np.finfo(float).tiny))
        change = np.max(np.abs(P_following - previous) / (scale[:, :, None] * scale[:, None, :]), axis=(1, 2))
        below = np.flatnonzero(change <= tolerance)
        if below.size and below[0] + 1 < length:
            converged = int(below[0])
    done = converged if converged >= 0 else J
    correction = shift + np.matmul(X[:done + 1], xi[:done + 1, :, None])[:, :, 0]
    x_pred[start:start + done + 1] = xg[o:o + done + 1] + np.matmul(V[:done + 1], correction[:, :, None])[:, :, 0]
    x_filt[start:start + done] = xfg[o:o + done] + np.matmul(W[:done], correction[1:, :, None])[:, :, 0]
    # Log-likelihood of the samples done: the stationary filter's innovations, corrected
    # for the extra prior covariance (determinant lemma and Woodbury identity).
    m_s = pattern.channels.size
    quadratic = float(np.sum(innovation[:done] * (innovation[:done] @ pattern.S_inv)))
    sign, log_det_M = np.linalg.slogdet(M[done - 1]) if done else (1.0, 0.0)
    log_likelihood = (-0.5 * (done * (m_s * _LOG_2PI + pattern.log_det) + quadratic)
                      - 0.5 * log_det_M + 0.5 * float(xi[done] @ X[done] @ xi[done]))
    if not (sign > 0 and np.isfinite(log_likelihood) and np.all(np.isfinite(P_following[-1]))):
        raise np.linalg.LinAlgError("closed-form transient is not well defined")
    prior_after = P_following[done - 1] if done else P_start
    return done, converged, P_filt[:done], P_following[:done], log_likelihood, prior_after


def _forward_transients(model: AugmentedModel, y: np.ndarray, x0: np.ndarray, P0: np.ndarray, *,
                        tolerance: float) -> ForwardPass:
    """The fast path of :func:`kalman_filter` (see the module notes)."""
    A, C, Q, R = model.A, model.C, model.Q, model.R
    N, m = y.shape
    n = A.shape[0]
    present = np.isfinite(y)
    x_pred = np.empty((N + 1, n))
    x_filt = np.empty((N, n))
    innovations = np.empty((N, m))   # scratch of the constant-gain runs; recomputed at the end
    covariance_index = np.empty(N, dtype=np.intp)
    filtered_chunks: list[np.ndarray] = []
    next_chunks: list[np.ndarray] = []
    n_entries = 0
    patterns: dict[bytes, _PatternTransient | None] = {}
    log_likelihood = 0.0
    x_pred[0] = x0
    P = np.array(P0, dtype=float)
    starts, ends = _pattern_runs(present)
    converged_at = np.full(len(starts), -1, dtype=np.intp)

    def add_entries(P_filt, P_next) -> int:
        nonlocal n_entries
        filtered_chunks.append(P_filt)
        next_chunks.append(P_next)
        first = n_entries
        n_entries += P_filt.shape[0]
        return first

    selections: dict[bytes, tuple] = {}
    for run, (start, end) in enumerate(zip(starts, ends)):
        key = present[start].tobytes()
        if key not in selections:
            channels = np.flatnonzero(present[start])
            selections[key] = (channels, C[channels], R[np.ix_(channels, channels)])
        channels, C_s, R_s = selections[key]
        k = start
        pattern = None
        if run > 0 and end - start >= _TRANSIENT_MIN_RUN:
            if key not in patterns:
                P_bar = _stationary_prior(A, C_s, Q, R_s, tolerance=tolerance)
                patterns[key] = None if P_bar is None else _PatternTransient(A, C_s, R_s, Q, P_bar, channels)
            pattern = patterns[key]
        smallest_change, since_smallest = np.inf, 0
        while k < end:
            if pattern is not None and end - k >= _TRANSIENT_MIN_RUN and pattern.near(P):
                # The closed form, once per run (a run it leaves unconverged goes on per sample).
                try:
                    done, converged, P_filt, P_next, run_likelihood, P_after = _transient_run(
                        pattern, y, k, end - k, x_pred[k], P, tolerance=tolerance,
                        x_pred=x_pred, x_filt=x_filt, A=A, Q=Q)
                except np.linalg.LinAlgError:
                    patterns[key] = pattern = None
                    continue
                pattern = None
                if done:
                    first = add_entries(P_filt, P_next)
                    covariance_index[k:k + done] = np.arange(first, first + done)
                log_likelihood += run_likelihood
                P = P_after
                k += done
                if converged >= 0:
                    # The converged sample and the rest of the run: its gain held, as in
                    # the per-sample path.
                    K, P_filt, P_next, _, S_inv, log_det = _covariance_step(P, A, C_s, R_s, Q)
                    index = add_entries(P_filt[None], P_next[None])
                    converged_at[run] = k + 1
                    log_likelihood += _constant_gain_run(A, C_s, K, S_inv, log_det, y[k:end][:, channels],
                                                         x_pred, x_filt, innovations, k, end, channels)
                    covariance_index[k:end] = index
                    P = P_next
                    k = end
                continue
            # Sample by sample: the first run, short runs, a covariance still far from the
            # stationary one (after a long outage), and what the closed form left.
            K, P_filt, P_next, _, S_inv, log_det = _covariance_step(P, A, C_s, R_s, Q)
            index = add_entries(P_filt[None], P_next[None])
            innovation = y[k, channels] - C_s @ x_pred[k]
            x_filt[k] = x_pred[k] + K @ innovation
            x_pred[k + 1] = A @ x_filt[k]
            log_likelihood -= 0.5 * (channels.size * _LOG_2PI + log_det + innovation @ S_inv @ innovation)
            covariance_index[k] = index
            P_prior, P = P, P_next
            k += 1
            if k == end:      # (convergence at the run's last sample changes nothing)
                break
            change = _scaled_change(P_next, P_prior)
            if change < smallest_change:
                smallest_change, since_smallest = change, 0
            else:
                since_smallest += 1
            converged = change <= tolerance or (change <= _FLOOR_TOLERANCE and since_smallest >= _FLOOR_STEPS)
            if converged:
                converged_at[run] = k
                if patterns.get(key) is None and channels.size:
                    patterns[key] = _PatternTransient(A, C_s, R_s, Q, P, channels)
                y_run = y[k:end][:, channels]
                log_likelihood += _constant_gain_run(A, C_s, K, S_inv, log_det, y_run, x_pred, x_filt,
                                                     innovations, k, end, channels)
                covariance_index[k:end] = index
                k = end
    if filtered_chunks:
        filtered = np.concatenate(filtered_chunks)
        following = np.concatenate(next_chunks)
    else:
        filtered = following = np.zeros((0, n, n))
    innovations = y - x_pred[:N] @ C.T
    return ForwardPass(predicted_states=x_pred, filtered_states=x_filt, innovations=innovations,
                       covariance_index=covariance_index, filtered_covariances=filtered,
                       next_predicted_covariances=following, log_likelihood=float(log_likelihood),
                       converged_at=converged_at)


def _constant_gain_run(A, C_s, K, S_inv, log_det, y_run, x_pred, x_filt, innovations, start, end,
                       channels) -> float:
    """Constant-gain state recursion for samples start..end-1 (in place); returns log-likelihood."""
    I_KC = np.eye(A.shape[0]) - K @ C_s
    F = A @ I_KC                      # x_{k+1|k} = A (I - K C) x_{k|k-1} + A K y_k
    forcing = y_run @ (A @ K).T
    x_pred[start:end + 1] = linear_recursion(F, forcing, x_pred[start])
    innovation = y_run - x_pred[start:end] @ C_s.T
    x_filt[start:end] = x_pred[start:end] + innovation @ K.T
    innovations[start:end, channels] = innovation
    quadratic = np.einsum("ki,ij,kj->", innovation, S_inv, innovation) if channels.size else 0.0
    return -0.5 * ((end - start) * (channels.size * _LOG_2PI + log_det) + quadratic)


def _pattern_runs(present: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start and end (exclusive) of each run of samples with the same channels present."""
    N = present.shape[0]
    if not N:
        return np.zeros(0, dtype=int), np.zeros(0, dtype=int)
    change = np.flatnonzero(np.any(present[1:] != present[:-1], axis=1)) + 1
    return np.concatenate([[0], change]), np.concatenate([change, [N]])


def _prior(model: AugmentedModel, x0, P0) -> tuple[np.ndarray, np.ndarray]:
    n = model.n_augmented
    if x0 is None:
        x0 = np.zeros(n)
    else:
        x0 = np.array(x0, dtype=float).reshape(-1)
        if x0.shape != (n,) or not np.all(np.isfinite(x0)):
            raise ParameterError(f"x0 must be a finite vector of length {n} (augmented state), got shape {x0.shape}")
    if P0 is None:
        P0 = steady_state(model).predicted_covariance
    else:
        P0 = covariance_matrix(P0, n, name="P0", unit="(augmented state units)^2")
    return x0, np.array(P0, dtype=float)
