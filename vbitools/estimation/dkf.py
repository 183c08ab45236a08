"""Dual Kalman filter (Eftekhar Azam, Chatzi & Papadimitriou 2015): ``dkf``.

Two Kalman filters run in turn at every sample: one for the input, modelled
as a random walk :math:`\\mathbf u_k = \\mathbf u_{k-1} + \\boldsymbol\\eta_k`,
:math:`\\boldsymbol\\eta_k \\sim \\mathcal N(0, \\mathbf Q_u)`, that treats the
predicted state as known; then one for the state, that treats the new input
estimate as known. In the notation of Eqs. (28)-(29)
(:math:`\\mathbf x_{k+1} = \\mathbf A\\mathbf x_k + \\mathbf B\\mathbf u_k`,
:math:`\\mathbf y_k = \\mathbf C\\mathbf x_k + \\mathbf D\\mathbf u_k`):

.. math::

    \\text{input:}\\quad
    \\mathbf P^{u-}_k = \\mathbf P^u_{k-1} + \\mathbf Q_u,\\quad
    \\mathbf K^u_k = \\mathbf P^{u-}_k\\mathbf D^T(\\mathbf D\\mathbf P^{u-}_k\\mathbf D^T + \\mathbf R)^{-1},

    \\hat{\\mathbf u}_k = \\hat{\\mathbf u}_{k-1}
      + \\mathbf K^u_k(\\mathbf y_k - \\mathbf C\\hat{\\mathbf x}_{k|k-1} - \\mathbf D\\hat{\\mathbf u}_{k-1}),\\quad
    \\mathbf P^u_k = (\\mathbf I - \\mathbf K^u_k\\mathbf D)\\mathbf P^{u-}_k;

    \\text{state:}\\quad
    \\mathbf K^x_k = \\mathbf P^x_{k|k-1}\\mathbf C^T(\\mathbf C\\mathbf P^x_{k|k-1}\\mathbf C^T + \\mathbf R)^{-1},\\quad
    \\hat{\\mathbf x}_{k|k} = \\hat{\\mathbf x}_{k|k-1}
      + \\mathbf K^x_k(\\mathbf y_k - \\mathbf C\\hat{\\mathbf x}_{k|k-1} - \\mathbf D\\hat{\\mathbf u}_k),

    \\hat{\\mathbf x}_{k+1|k} = \\mathbf A\\hat{\\mathbf x}_{k|k} + \\mathbf B\\hat{\\mathbf u}_k,\\quad
    \\mathbf P^x_{k+1|k} = \\mathbf A\\mathbf P^x_{k|k}\\mathbf A^T + \\mathbf Q_x

(Joseph form for both updates). Eftekhar Azam et al. write the input step
with the last filtered state :math:`\\hat{\\mathbf x}_{k-1}`, because their
state equation is :math:`\\mathbf x_k = \\mathbf A\\mathbf x_{k-1} + \\mathbf B\\mathbf u_k`;
in the vbitools convention the best state available before sample k's update
is :math:`\\hat{\\mathbf x}_{k|k-1}`, used here.

Regularisation of input drift
-----------------------------
:math:`\\mathbf Q_u` (``input_variance``) is the regulariser: the input
filter's own covariance ignores the state's uncertainty, and a large
:math:`\\mathbf Q_u` makes the input step an instantaneous inversion of
:math:`\\mathbf D` (drift of the input and the displacements, and, on
Tustin models, f_s/2 ringing); a small one damps the input's low-frequency
drift at the price of lag. Eftekhar Azam et al. choose it from an L-curve
of the input's roughness against the data misfit; here ``input_variance =
"auto"`` takes the value of the AKF's innovation-likelihood search
(:func:`~vbitools.estimation.tuning.tune_input_variance`), the same random-walk
model. That value suits the AKF, not this filter: on the noise-free paper
two-axle run it gives 245 % where :math:`\\mathbf Q_u = 1` (m/s^2)^2 gives
1.26 % (Tustin), which is why a scenario run starts from 1.

The input step sees the input only through the feedthrough :math:`\\mathbf D`:
a zero-order-hold model (:math:`\\mathbf D = \\mathbf 0` when no channel has a
direct feedthrough) gives it no gain and the estimate stays at zero (100 %
error), and on the first-order-hold model of the paper two-axle truck the
pair is stable only for :math:`\\mathbf Q_u \\lesssim 0.2` (1.37 % at 0.1,
divergence at 0.3). A scenario run therefore uses the Tustin model.

Speed: the two covariance recursions do not depend on the data or on each
other; once both gains have converged the pair of filters is one linear
time-invariant recursion in :math:`(\\hat{\\mathbf x}_{k|k-1}, \\hat{\\mathbf u}_{k-1})`,
run for the whole record at once. The default prior covariances are the
stationary ones (the filter starts converged).

References
----------
.. [1] S. Eftekhar Azam, E. Chatzi and C. Papadimitriou, "A dual Kalman
   filter approach for state estimation via output-only acceleration
   measurements", Mechanical Systems and Signal Processing 60-61 (2015)
   866-886.
.. [2] D. Simon, *Optimal State Estimation*, Wiley, 2006, §5.1 (Joseph form).
"""

from __future__ import annotations

import warnings

import numpy as np
import scipy.linalg

from vbitools.errors import DivergenceError, ParameterError
from vbitools.estimation._family import GAIN_TOLERANCE, MAX_TRANSIENT_STEPS, family_result, gain_change, split_prior
from vbitools.estimation.augmented import augmented_model
from vbitools.estimation.covariances import (
    FLOOR_STEPS,
    FLOOR_TOLERANCE,
    _covariance_update,
    _scaled_change,
    covariance_matrix,
)
from vbitools.estimation.kalman import _pattern_runs
from vbitools.estimation.problem import NOISE_SETTINGS, state_space_problem
from vbitools.estimation.recursion import linear_recursion
from vbitools.estimation.registry import KALMAN_SETTINGS, Setting, register_estimator
from vbitools.estimation.result import EstimationResult
from vbitools.estimation.tuning import tune_input_variance

__all__ = ["dual_kalman_filter", "DKF_SETTINGS", "DEFAULT_STATE_VARIANCE"]

#: Default Q_x of the dual filter, (state unit)^2 (the paper scenarios' value): with Q_x = 0 the
#: state filter has no gain, the state runs open loop on the input estimates and drifts.
DEFAULT_STATE_VARIANCE = 4e-11


#: Q_u of a scenario run, (m/s^2)^2 per sample: 1.26 % per wheel on the noise-free paper two-axle run
#: (Tustin). The AKF's likelihood choice ("auto") is far too large for the dual filter there (245 %):
#: the input filter ignores the state's uncertainty, so Q_u regularises its inversion of D.
SCENARIO_INPUT_VARIANCE = 1.0

#: The dual filter's settings: the Kalman ones, but a positive default Q_x (module notes).
DKF_SETTINGS = {
    **KALMAN_SETTINGS,
    "state_variance": Setting(
        DEFAULT_STATE_VARIANCE, KALMAN_SETTINGS["state_variance"].types, "(state unit)^2",
        "Q_x, the process-noise covariance of the vehicle states (Eq. 28); must be positive for the dual "
        "filter, whose state filter otherwise has no gain and drifts"),
}


@register_estimator("dkf", summary="dual Kalman filter (Eftekhar Azam et al. 2015): input and state filters in "
                    "turn, random-walk input", settings=DKF_SETTINGS,
                    scenario_defaults={"input_variance": SCENARIO_INPUT_VARIANCE, "measurement_variance": "noise"},
                    discretizations=("tustin",), order=40)
def dual_kalman_filter(system, measurements, *, time=None, crossing=None, **settings) -> EstimationResult:
    """Dual Kalman filter: successive input and state filters (module notes).

    Parameters
    ----------
    system : control.StateSpace or tuple of array_like
        Discrete system (A, B, C, D).
    measurements : array_like, shape (n_time, n_outputs)
        Measurements, output units; NaN marks a missing sample of a channel,
        which both filters then leave out.
    time : array_like, optional
        Sample times, s.
    crossing : Crossing, optional
        Not used.
    **settings
        :data:`DKF_SETTINGS` (the Kalman settings, default ``state_variance``
        :data:`DEFAULT_STATE_VARIANCE`):
        ``input_variance`` is :math:`\\mathbf Q_u`, (input unit)^2 per sample
        (number, diagonal, matrix, or ``"auto"``); ``x0`` the prior mean of
        :math:`[\\mathbf x; \\mathbf u]` (or of the state alone); ``P0`` a
        covariance of the same size (default: the stationary covariances of
        the two filters).

    Returns
    -------
    EstimationResult
        ``input_std`` and ``state_std`` are the two filters' own posterior
        std (each ignores the other's uncertainty); ``innovations`` are
        :math:`\\mathbf y_k - \\mathbf C\\hat{\\mathbf x}_{k|k-1} - \\mathbf D\\hat{\\mathbf u}_{k-1}`;
        ``log_likelihood`` is NaN (the dual filter defines none).

    References
    ----------
    .. [1] S. Eftekhar Azam, E. Chatzi and C. Papadimitriou, MSSP 60-61 (2015) 866-886.
    """
    problem = state_space_problem(system, measurements, method="dkf", **{k: settings[k] for k in NOISE_SETTINGS})
    input_variance = settings["input_variance"]
    details: dict = {}
    if input_variance is None:
        raise ParameterError("dkf: input_variance is required: a number, an array ((input unit)^2 per sample) or 'auto'")
    if isinstance(input_variance, str):
        if input_variance != "auto":
            raise ParameterError(f"input_variance must be a number, an array or 'auto', got {input_variance!r}")

        def builder(q: float):
            return augmented_model(system, input_variance=q, state_variance=problem.Q_x,
                                   measurement_variance=problem.R, check=False)

        search = tune_input_variance(builder, problem.y)
        details["input_variance_search"] = search
        input_variance = search.best
    Q_u = covariance_matrix(input_variance, problem.n_inputs, name="input_variance",
                            unit="(input unit)^2 per sample")
    A, B, C, D, R, Q_x = problem.A, problem.B, problem.C, problem.D, problem.R, problem.Q_x
    if not np.any(Q_x):
        warnings.warn("dkf: state_variance = 0 gives the state filter no gain: the state runs open loop on "
                      "the input estimates and drifts; give a small positive state_variance (default "
                      f"{DEFAULT_STATE_VARIANCE:g})", UserWarning, stacklevel=3)
    n, m = problem.n_states, problem.n_inputs
    x_prior, u_prior, Px, Pu = split_prior(problem, settings["x0"], settings["P0"])
    if Px is None:
        Px = _stationary(A, C, Q_x, R, name="state")
    if Pu is None:
        Pu = _stationary(np.eye(m), D, Q_u, R, name="input", posterior=True)
    y = problem.y
    N = y.shape[0]
    present = np.isfinite(y)
    starts, ends = _pattern_runs(present)
    x_pred = np.empty((N + 1, n))
    u_filt = np.empty((N, m))
    x_filt = np.empty((N, n))
    x_pred[0] = x_prior
    u_last = np.array(u_prior)
    Px_pred = np.array(Px)
    Pu_post = np.array(Pu)
    state_var, input_var = [], []
    index = np.zeros(N, dtype=np.intp)
    converged_at = np.full(len(starts), -1, dtype=np.intp)
    Ku = Kx = None
    for run, (start, end) in enumerate(zip(starts, ends)):
        # A channel missing at a sample is left out of both updates (its rows of C, D, R).
        channels = np.flatnonzero(present[start])
        C_s, D_s, R_s = C[channels], D[channels], R[np.ix_(channels, channels)]
        y_run = y[start:end][:, channels]
        Ku_old = Kx_old = None
        steady_steps = 0
        smallest, since = np.inf, 0
        k = start
        while k < end:
            Pu_prior = Pu_post + Q_u
            Ku, Pu_new, *_ = _covariance_update(Pu_prior, D_s, R_s)
            Kx, Px_post, *_ = _covariance_update(Px_pred, C_s, R_s)
            y_k = y_run[k - start]
            u_filt[k] = u_last + Ku @ (y_k - C_s @ x_pred[k] - D_s @ u_last)
            x_filt[k] = x_pred[k] + Kx @ (y_k - C_s @ x_pred[k] - D_s @ u_filt[k])
            x_pred[k + 1] = A @ x_filt[k] + B @ u_filt[k]
            u_last = u_filt[k]
            Px_next = A @ Px_post @ A.T + Q_x
            Px_next = 0.5 * (Px_next + Px_next.T)
            state_var.append(np.diagonal(Px_post).copy())
            input_var.append(np.diagonal(Pu_new).copy())
            index[k] = len(state_var) - 1
            change = max(_scaled_change(Px_next, Px_pred), _scaled_change(Pu_new, Pu_post))
            if change < smallest:
                smallest, since = change, 0
            else:
                since += 1
            steady = Ku_old is not None and max(gain_change(Ku, Ku_old), gain_change(Kx, Kx_old)) <= GAIN_TOLERANCE
            steady_steps = steady_steps + 1 if steady else 0
            Ku_old, Kx_old = Ku, Kx
            Px_pred, Pu_post = Px_next, Pu_new
            k += 1
            converged = change <= 1e-15 or (change <= FLOOR_TOLERANCE and since >= FLOOR_STEPS)
            if k < end and (converged or steady_steps >= FLOOR_STEPS or k - start >= MAX_TRANSIENT_STEPS):
                converged_at[run] = k
                _constant_gain_run(A, B, C_s, D_s, Ku, Kx, y_run[k - start:], x_pred, u_filt, x_filt, k)
                index[k:end] = len(state_var) - 1
                u_last = u_filt[end - 1]
                break
    innovations = np.empty_like(y)
    innovations[0] = y[0] - C @ x_pred[0] - D @ u_prior
    innovations[1:] = y[1:] - x_pred[1:N] @ C.T - u_filt[:-1] @ D.T
    stack = (lambda rows, width: np.sqrt(np.maximum(np.array(rows), 0.0)) if rows else np.zeros((0, width)))
    details.update({"converged_at": converged_at, "input_gain": Ku, "state_gain": Kx})
    return family_result(problem, method="dkf", time=time, input_estimate=u_filt,
                         input_std=stack(input_var, m)[index], states=x_filt, state_std=stack(state_var, n)[index],
                         innovations=innovations, log_likelihood=np.nan, input_variance=Q_u, details=details)


def _constant_gain_run(A, B, C, D, Ku, Kx, y, x_pred, u_filt, x_filt, start) -> None:
    """Samples start..start+len(y)-1 with constant gains: one LTI recursion in s_k = [x_{k|k-1}; u_{k-1}]."""
    n, m = B.shape
    # u_k = E_u s_k + f_u y_k ; x_{k|k} = E_x s_k + f_x y_k ; s_{k+1} = [A E_x + B E_u; E_u] s_k + [...] y_k
    E_u = np.hstack([-Ku @ C, np.eye(m) - Ku @ D])
    f_u = Ku
    E_x = np.hstack([np.eye(n) - Kx @ C, np.zeros((n, m))]) - Kx @ D @ E_u
    f_x = Kx - Kx @ D @ f_u
    transition = np.vstack([A @ E_x + B @ E_u, E_u])
    drive = np.vstack([A @ f_x + B @ f_u, f_u])
    s0 = np.concatenate([x_pred[start], u_filt[start - 1]])
    radius = float(np.max(np.abs(np.linalg.eigvals(transition))))
    if radius > 1.0 + 1e-9:
        warnings.warn(f"dkf: the dual filter is unstable (pole of modulus {radius:.6g}): the state filter "
                      "cannot correct the drift of the input filter for this sensor set; lower input_variance "
                      "or raise state_variance", UserWarning, stacklevel=4)
    try:
        s = linear_recursion(transition, y @ drive.T, s0)
    except FloatingPointError:
        raise DivergenceError(f"dkf diverged (filter pole of modulus {radius:.6g} > 1): lower input_variance or "
                              "raise state_variance, or measure more channels") from None
    stop = start + y.shape[0]
    x_pred[start:stop + 1] = s[:, :n]
    u_filt[start:stop] = s[:-1] @ E_u.T + y @ f_u.T
    x_filt[start:stop] = s[:-1] @ E_x.T + y @ f_x.T


def _stationary(A, C, Q, R, *, name: str, posterior: bool = False) -> np.ndarray:
    """Stationary prior (or posterior) covariance of a filter; the identity if the DARE has no solution."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            P = scipy.linalg.solve_discrete_are(A.T, C.T, Q, R)
        P = 0.5 * (P + P.T)
        if not np.all(np.isfinite(P)):
            raise np.linalg.LinAlgError(name)
    except (np.linalg.LinAlgError, ValueError):
        return np.eye(A.shape[0])
    if posterior:
        _, P, *_ = _covariance_update(P, C, R)
    return P
