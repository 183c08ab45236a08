"""Joint input-state estimation (Gillijns & De Moor 2007): ``jis``, ``jis-smoother``.

No model of the input: at every sample the input is the minimum-variance
unbiased (generalised least-squares) estimate from the measurement, given the
predicted state. The system takes one of two forms (:func:`feedthrough_form`):
with a feedthrough of full column rank the input of sample k is estimated from
y_k ("direct", Automatica 43(5)); without one (D = 0, a zero-order-hold
model) from y_(k+1) ("delayed", Automatica 43(1)). For the direct form,

.. math::

    \\mathbf x_{k+1} = \\mathbf A\\mathbf x_k + \\mathbf B\\mathbf u_k + \\mathbf w_k,\\qquad
    \\mathbf y_k = \\mathbf C\\mathbf x_k + \\mathbf D\\mathbf u_k + \\mathbf v_k

with :math:`\\operatorname{rank}\\mathbf D = n_u` the recursion of Gillijns
& De Moor is

.. math::

    \\tilde{\\mathbf R}_k = \\mathbf C\\mathbf P_{k|k-1}\\mathbf C^T + \\mathbf R,\\quad
    \\mathbf M_k = (\\mathbf D^T\\tilde{\\mathbf R}_k^{-1}\\mathbf D)^{-1}\\mathbf D^T\\tilde{\\mathbf R}_k^{-1},\\quad
    \\hat{\\mathbf u}_k = \\mathbf M_k(\\mathbf y_k - \\mathbf C\\hat{\\mathbf x}_{k|k-1}),\\quad
    \\mathbf P^u_k = (\\mathbf D^T\\tilde{\\mathbf R}_k^{-1}\\mathbf D)^{-1},

    \\mathbf K_k = \\mathbf P_{k|k-1}\\mathbf C^T\\tilde{\\mathbf R}_k^{-1},\\quad
    \\hat{\\mathbf x}_{k|k} = \\hat{\\mathbf x}_{k|k-1}
      + \\mathbf K_k(\\mathbf y_k - \\mathbf C\\hat{\\mathbf x}_{k|k-1} - \\mathbf D\\hat{\\mathbf u}_k),

    \\hat{\\mathbf x}_{k+1|k} = \\mathbf A\\hat{\\mathbf x}_{k|k} + \\mathbf B\\hat{\\mathbf u}_k .

How it is computed here
-----------------------
The same estimates come from an ordinary Kalman filter on a reduced model
(tested against the recursion above to round-off). Whiten the outputs with
:math:`\\mathbf R = \\mathbf L\\mathbf L^T` and split the whitened
feedthrough :math:`\\mathbf L^{-1}\\mathbf D = \\mathbf U_1\\boldsymbol\\Sigma\\mathbf V^T`
(thin SVD; :math:`\\mathbf U_2` spans the rest). With
:math:`\\mathbf M_0 = \\mathbf V\\boldsymbol\\Sigma^{-1}\\mathbf U_1^T` (the
left inverse) the input is :math:`\\mathbf u_k = \\mathbf M_0(\\bar{\\mathbf y}_k
- \\bar{\\mathbf C}\\mathbf x_k - \\bar{\\mathbf v}_k)` (bars: whitened), so

.. math::

    \\mathbf x_{k+1} = \\underbrace{(\\mathbf A - \\mathbf B\\mathbf M_0\\bar{\\mathbf C})}_{\\mathbf F}\\mathbf x_k
      + \\mathbf B\\mathbf M_0\\bar{\\mathbf y}_k + \\mathbf w_k - \\mathbf B\\mathbf M_0\\bar{\\mathbf v}_k,
    \\qquad
    \\mathbf z_k = \\mathbf U_2^T\\bar{\\mathbf y}_k = \\mathbf U_2^T\\bar{\\mathbf C}\\mathbf x_k + \\mathbf U_2^T\\bar{\\mathbf v}_k,

whose noises :math:`\\mathbf M_0\\bar{\\mathbf v}_k` and
:math:`\\mathbf U_2^T\\bar{\\mathbf v}_k` are uncorrelated. The filter on this
model has a time-invariant gain that converges; from there the state
recursion is run for the whole record at once
(:func:`~vbitools.estimation.recursion.linear_recursion`), as in the AKF.
Then :math:`\\hat{\\mathbf u}_k = \\mathbf M_0(\\bar{\\mathbf y}_k -
\\bar{\\mathbf C}\\hat{\\mathbf x}_{k|k})`, with covariance
:math:`\\mathbf M_0\\mathbf M_0^T + \\mathbf M_0\\bar{\\mathbf C}\\mathbf P_{k|k}\\bar{\\mathbf C}^T\\mathbf M_0^T`
(equal to :math:`\\mathbf P^u_k`).

The smoother (``jis-smoother``) is the Rauch--Tung--Striebel pass on the
reduced model plus the smoothed measurement noise of the input equation:
with :math:`\\mathbf r_k = \\hat{\\mathbf x}_{k+1|N} - \\hat{\\mathbf x}_{k+1|k}`,

.. math::

    \\hat{\\mathbf u}_{k|N} = \\mathbf M_0(\\bar{\\mathbf y}_k - \\bar{\\mathbf C}\\hat{\\mathbf x}_{k|N})
      + \\mathbf M_0\\mathbf M_0^T\\mathbf B^T\\mathbf P_{k+1|k}^{-1}\\mathbf r_k,

because :math:`\\mathbf M_0\\bar{\\mathbf v}_k` reaches later data only
through :math:`\\mathbf x_{k+1}`.

The delayed form (D = 0)
--------------------------
With :math:`\\mathbf D = \\mathbf 0` the input first shows in the next
sample, :math:`\\mathbf y_{k+1} = \\mathbf C\\mathbf A\\mathbf x_k + \\mathbf C\\mathbf B\\mathbf u_k
+ \\mathbf C\\mathbf w_k + \\mathbf v_{k+1}`, and Gillijns & De Moor's filter for
systems without feedthrough estimates :math:`\\mathbf u_{k}` from it
(:math:`\\operatorname{rank}\\mathbf C\\mathbf B = n_u`). Here it is the direct
form on the shifted problem :math:`(\\mathbf A, \\mathbf B, \\mathbf C\\mathbf A,
\\mathbf C\\mathbf B)` with measurements :math:`\\mathbf y_{1\\ldots N-1}`, measurement
noise :math:`\\mathbf C\\mathbf Q_x\\mathbf C^T + \\mathbf R` and its correlation
:math:`\\mathbf S = \\mathbf Q_x\\mathbf C^T` with the process noise, removed by
rewriting the state equation with :math:`\\mathbf T = \\mathbf S\\tilde{\\mathbf Q}_y^{-1}`
(:math:`\\mathbf A - \\mathbf T\\mathbf C\\mathbf A`, :math:`\\mathbf B - \\mathbf T\\mathbf C\\mathbf B`,
known input :math:`\\mathbf T\\mathbf y_{k+1}`, process noise
:math:`\\mathbf Q_x - \\mathbf T\\mathbf S^T`); the prior is first updated with
:math:`\\mathbf y_0`, which no input reaches (tested against the literal
recursion to round-off). The filtered state at sample k uses
:math:`\\mathbf y_0\\ldots\\mathbf y_k`, the input :math:`\\mathbf u_k` also
:math:`\\mathbf y_{k+1}`; the last input is held.

In a zero-order-hold model :math:`\\mathbf u_k` is the value held over
:math:`[t_k, t_{k+1})`, close to the mean of a smooth input over that interval.
``input_estimate`` is the input at the sample instants, the mean of the two
intervals that meet there, :math:`(\\hat{\\mathbf u}_{k-1} + \\hat{\\mathbf u}_k)/2`
(second-order accurate; it has no f_s/2 component, which interval values do
not determine); its std uses the correlation of the two errors
(:func:`_consecutive_correlation`, the filter's also for the smoother). The
interval values and their std are ``details["interval_inputs"]`` and
``details["interval_input_std"]``.

Missing samples
---------------
A sample with missing channels uses the reduced model of the channels
present. If those do not determine the input (rank of their feedthrough below
:math:`n_u`, e.g. a whole sample missing), the last input estimate is held
and its covariance is added to the state prediction (an approximation: the
unbiased estimator does not exist there); ``details["held_samples"]``
counts them.

When it fails
-------------
* :math:`0 < \\operatorname{rank}\\mathbf D < n_u`, or :math:`\\mathbf D = \\mathbf 0`
  and :math:`\\operatorname{rank}\\mathbf C\\mathbf B < n_u`: not defined
  (``ValueError``).
* Invariant zeros of :math:`(\\mathbf A, \\mathbf B, \\mathbf C, \\mathbf D)`
  on or outside the unit circle are poles of the filter: the estimate then
  drifts or diverges (:class:`UnstableInversionWarning`; a ``ValueError``
  naming the pole where the estimate overflows). The Tustin model of
  a vehicle has such zeros at z = -1 (an input alternating at the Nyquist
  rate leaves no trace in its outputs), so on Tustin models the input
  estimate is dominated by an undamped f_s/2 oscillation. Sampling zeros
  depend on the relative degree r of the channels that see the input: a
  zero-order hold gives none for r = 1 (axle accelerations, through the tyre
  damping) and one near -1 for r = 2 (body accelerations, elongations); a
  first-order hold gives zeros on the negative real axis even for r = 1
  (-0.88 on the paper's two-axle truck: a lightly damped f_s/2 mode that
  model mismatch excites). So the ZOH model with the acceleration of every
  axle is the stable and accurate choice for the paper's vehicles.
* Noise: the input is the inverse of a feedthrough of order Δt, so the
  sensor noise is amplified by about 1/σ_min(L^-1 D) (delayed form:
  1/σ_min of the whitened C B, also of order Δt).

References
----------
.. [1] S. Gillijns and B. De Moor, "Unbiased minimum-variance input and state
   estimation for linear discrete-time systems with direct feedthrough",
   Automatica 43(5) (2007) 934-937.
.. [2] E. Lourens, C. Papadimitriou, S. Gillijns, E. Reynders, G. De Roeck and
   G. Lombaert, "Joint input-response estimation for structural systems based
   on reduced-order models and vibration data from a limited number of
   sensors", Mechanical Systems and Signal Processing 29 (2012) 310-327.
.. [3] K. Maes, A. W. Smyth, G. De Roeck and G. Lombaert, "Joint input-state
   estimation in structural dynamics", Mechanical Systems and Signal
   Processing 70-71 (2016) 445-466 (stability and the invariant zeros).
.. [4] H. E. Rauch, F. Tung and C. T. Striebel, AIAA Journal 3(8) (1965) 1445-1450.
.. [5] S. Gillijns and B. De Moor, "Unbiased minimum-variance input and state
   estimation for linear discrete-time systems", Automatica 43(1) (2007)
   111-116 (the form without feedthrough).
.. [6] K. J. Astrom, P. Hagander and J. Sternby, "Zeros of sampled systems",
   Automatica 20(1) (1984) 31-38.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from vbitools.errors import DivergenceError, EstimationError
from vbitools.estimation._family import (
    COMMON_SETTINGS,
    GAIN_TOLERANCE,
    MAX_TRANSIENT_STEPS,
    family_result,
    gain_change,
    split_prior,
)
from vbitools.estimation.covariances import FLOOR_STEPS, FLOOR_TOLERANCE, _covariance_step, _scaled_change
from vbitools.estimation.kalman import _pattern_runs, update
from vbitools.estimation.problem import NOISE_SETTINGS, StateSpaceProblem, state_space_problem
from vbitools.estimation.recursion import linear_recursion
from vbitools.estimation.registry import register_estimator
from vbitools.estimation.result import EstimationResult

__all__ = ["joint_input_state_filter", "joint_input_state_smoother", "JointInputStateModel",
           "joint_input_state_model", "feedthrough_form", "delayed_problem", "UnstableInversionWarning",
           "FEEDTHROUGH_RANK_RTOL", "UNIT_CIRCLE_MARGIN"]

_LOG_2PI = math.log(2.0 * math.pi)
#: A singular value of the whitened feedthrough below this times the largest
#: counts as zero (rank D < n_inputs: the estimator is not defined).
FEEDTHROUGH_RANK_RTOL = 1e-10
#: A filter pole with modulus above 1 - UNIT_CIRCLE_MARGIN counts as on the unit circle.
UNIT_CIRCLE_MARGIN = 1e-6
_VECTORISE_MIN_RUN = 64
# Prior variance of the states at the first sample, (state unit)^2: the basis coordinates of the
# contact-point model are displacements of order 1e-4 m, so a prior of 1 m^2 makes the first
# covariance steps lose every digit of the inputs (LinAlgError on the paper truck).
_DEFAULT_PRIOR_VARIANCE = 1e-8


class UnstableInversionWarning(UserWarning):
    """The joint input-state filter has a pole on or outside the unit circle (an invariant zero)."""


@dataclass(frozen=True)
class JointInputStateModel:
    """The reduced model of the joint input-state filter (see the module notes).

    Attributes
    ----------
    F : ndarray, shape (n, n)
        :math:`\\mathbf A - \\mathbf B\\mathbf M_0\\bar{\\mathbf C}`.
    input_gain : ndarray, shape (n, p)
        :math:`\\mathbf B\\mathbf M_0`, applied to the whitened measurement
        (with correlated noises, ``cross_covariance`` S, the decorrelated
        :math:`(\\mathbf B - \\mathbf S\\mathbf R^{-1}\\mathbf D)\\mathbf M_0 + \\mathbf S\\mathbf R^{-1}\\mathbf L`).
    H : ndarray, shape (p - n_u, n)
        :math:`\\mathbf U_2^T\\bar{\\mathbf C}`, the input-free measurement.
    Q : ndarray, shape (n, n)
        :math:`\\mathbf Q_x + \\mathbf B\\mathbf M_0\\mathbf M_0^T\\mathbf B^T`.
    M0 : ndarray, shape (n_u, p)
        Left inverse of the whitened feedthrough.
    U2 : ndarray, shape (p, p - n_u)
        Basis of the whitened outputs the input does not reach.
    whitening : ndarray, shape (p, p)
        :math:`\\mathbf L^{-1}`, with :math:`\\mathbf R = \\mathbf L\\mathbf L^T`.
    C_white : ndarray, shape (p, n)
        :math:`\\bar{\\mathbf C} = \\mathbf L^{-1}\\mathbf C`.
    input_noise : ndarray, shape (n_u, n_u)
        :math:`\\mathbf M_0\\mathbf M_0^T = (\\mathbf D^T\\mathbf R^{-1}\\mathbf D)^{-1}`, (input unit)^2.
    feedthrough_singular_values : ndarray
        Singular values of :math:`\\mathbf L^{-1}\\mathbf D`.
    noise_gain : ndarray, shape (n, p)
        :math:`\\mathbf B\\mathbf M_0`: how the noise of the input equation
        reaches the next state (equal to ``input_gain`` unless the process
        and measurement noises are correlated).
    """

    F: np.ndarray
    input_gain: np.ndarray
    H: np.ndarray
    Q: np.ndarray
    M0: np.ndarray
    U2: np.ndarray
    whitening: np.ndarray
    C_white: np.ndarray
    input_noise: np.ndarray
    feedthrough_singular_values: np.ndarray
    noise_gain: np.ndarray


def joint_input_state_model(problem: StateSpaceProblem, channels=None) -> JointInputStateModel:
    """Build the reduced model of the joint input-state filter.

    Parameters
    ----------
    problem : StateSpaceProblem
        Checked system and covariances.
    channels : array_like of int, optional
        The measured channels to use (default all): a sample with missing
        channels uses the model of the channels present.

    Returns
    -------
    JointInputStateModel

    Raises
    ------
    ValueError
        If :math:`\\mathbf D` does not have full column rank.
    """
    channels = np.arange(problem.n_outputs) if channels is None else np.asarray(channels, dtype=int)
    L = np.linalg.cholesky(problem.R[np.ix_(channels, channels)])
    whitening = np.linalg.inv(L)
    C, D = problem.C[channels], problem.D[channels]
    A, B, Q_x = problem.A, problem.B, problem.Q_x
    correlation = np.zeros((problem.n_states, channels.size))
    if problem.cross_covariance is not None:
        # Decorrelate: x_{k+1} = A x_k + B u_k + w_k - T (y_k - C x_k - D u_k - v_k) with
        # T = S R^-1, whose noise w_k - T v_k is uncorrelated with v_k (cov Q_x - T S^T).
        S = problem.cross_covariance[:, channels]
        correlation = S @ whitening.T @ whitening               # T = S R^-1
        A, B = A - correlation @ C, B - correlation @ D
        Q_x = Q_x - correlation @ S.T
    C_white = whitening @ C
    D_white = whitening @ D
    m, p = problem.n_inputs, channels.size
    if p == 0:
        raise EstimationError("jis needs at least one measured channel")
    if p < m:
        raise EstimationError(f"jis needs at least as many measured channels as inputs: {p} channels, {m} inputs")
    U, singular, Vt = np.linalg.svd(D_white)
    if singular[-1] <= FEEDTHROUGH_RANK_RTOL * _feedthrough_scale(singular, C_white, B):
        raise EstimationError(
            f"jis needs a feedthrough of full column rank ({m}) in one of its two forms (D, or C B "
            f"where D = 0): its whitened singular values are {', '.join(f'{s:.3g}' for s in singular)}; "
            "some input reaches no measured channel within one sample (e.g. body accelerations or "
            "elongations only); measure the acceleration of every axle, or use an estimator with an input "
            "model (akf, dkf, gplfm)")
    M0 = Vt.T @ (U[:, :m] / singular).T
    U2 = U[:, m:]
    F = A - B @ M0 @ C_white
    noise_gain = B @ M0
    input_noise = M0 @ M0.T
    Q = Q_x + noise_gain @ noise_gain.T
    return JointInputStateModel(F=F, input_gain=noise_gain + correlation @ L, H=U2.T @ C_white, Q=0.5 * (Q + Q.T),
                                M0=M0, U2=U2, whitening=whitening, C_white=C_white, input_noise=input_noise,
                                feedthrough_singular_values=singular, noise_gain=noise_gain)


def _feedthrough_scale(singular: np.ndarray, C_white: np.ndarray, B: np.ndarray) -> float:
    """Reference for the rank of a whitened feedthrough: its largest singular value or |C||B|.

    The second is the size of a feedthrough that one sample of the state
    equation produces (C B, or D of a Tustin or FOH model), so a
    feedthrough of round-off size against it counts as zero.
    """
    return max(float(singular.max(initial=0.0)), float(np.linalg.norm(C_white, 2) * np.linalg.norm(B, 2)),
               np.finfo(float).tiny)


def feedthrough_form(problem: StateSpaceProblem) -> str:
    """Which form of the joint input-state filter the system takes.

    Parameters
    ----------
    problem : StateSpaceProblem
        Checked system and covariances.

    Returns
    -------
    str
        ``"direct"`` where the whitened :math:`\\mathbf D` has full column
        rank (Gillijns & De Moor 2007, Automatica 43(5)); ``"delayed"`` where
        :math:`\\mathbf D = \\mathbf 0` (rank 0, e.g. a zero-order-hold
        model): then :math:`\\mathbf u_{k}` is estimated from
        :math:`\\mathbf y_{k+1}` through :math:`\\mathbf C\\mathbf B`
        (Gillijns & De Moor 2007, Automatica 43(1)).

    Raises
    ------
    ValueError
        If :math:`0 < \\operatorname{rank}\\mathbf D < n_u` (neither form applies).
    """
    whitening = np.linalg.inv(np.linalg.cholesky(problem.R))
    direct = np.linalg.svd(whitening @ problem.D, compute_uv=False)
    scale = _feedthrough_scale(direct, whitening @ problem.C, problem.B)
    rank = int(np.count_nonzero(direct > FEEDTHROUGH_RANK_RTOL * scale))
    if rank == problem.n_inputs:
        return "direct"
    if rank == 0:
        return "delayed"
    raise EstimationError(
        f"jis needs a feedthrough D of full column rank ({problem.n_inputs}) or D = 0; its whitened singular "
        f"values are {', '.join(f'{s:.3g}' for s in direct)} (rank {rank}): the general-rank extension is not "
        "implemented; use an estimator with an input model (akf, dkf, gplfm)")


def delayed_problem(problem: StateSpaceProblem) -> StateSpaceProblem:
    """The one-sample-delay form as a direct-feedthrough problem.

    With :math:`\\mathbf D = \\mathbf 0` the next measurement is
    :math:`\\tilde{\\mathbf y}_k = \\mathbf y_{k+1} = \\mathbf C\\mathbf A\\mathbf x_k
    + \\mathbf C\\mathbf B\\mathbf u_k + \\mathbf C\\mathbf w_k + \\mathbf v_{k+1}`:
    a system :math:`(\\mathbf A, \\mathbf B, \\mathbf C\\mathbf A, \\mathbf C\\mathbf B)`
    with measurement noise covariance :math:`\\mathbf C\\mathbf Q_x\\mathbf C^T + \\mathbf R`
    correlated with the process noise by :math:`\\mathbf S = \\mathbf Q_x\\mathbf C^T`.

    Parameters
    ----------
    problem : StateSpaceProblem
        Checked system with :math:`\\mathbf D = \\mathbf 0`, at least two samples.

    Returns
    -------
    StateSpaceProblem
        Measurements ``y[1:]``; its filter at index k is the estimate from
        :math:`\\mathbf y_0 \\ldots \\mathbf y_{k+1}`.
    """
    A, B, C, Q_x = problem.A, problem.B, problem.C, problem.Q_x
    R = C @ Q_x @ C.T + problem.R
    return StateSpaceProblem(A=A, B=B, C=C @ A, D=C @ B, dt=problem.dt, names=problem.names, y=problem.y[1:],
                         R=0.5 * (R + R.T), Q_x=Q_x, cross_covariance=Q_x @ C.T)


@dataclass(frozen=True)
class _Forward:
    predicted: np.ndarray           # x_{k|k-1}, (N + 1, n)
    filtered: np.ndarray            # x_{k|k}, (N, n)
    inputs: np.ndarray              # u_{k|k}, (N, m)
    index: np.ndarray               # covariance index per sample
    P_filtered: np.ndarray          # (n_distinct, n, n)
    P_next: np.ndarray              # (n_distinct, n, n)
    input_std: np.ndarray           # (n_distinct, m)
    models: tuple                   # model of each covariance index (None: input held)
    log_likelihood: float
    converged_at: np.ndarray        # per run of equal missing-channel pattern (-1: not converged)
    covariance_converged: bool
    poles: np.ndarray               # of the filter of the most frequent channel pattern
    held_samples: int


def _forward(problem: StateSpaceProblem, x0: np.ndarray, P0: np.ndarray, *, tolerance: float = 1e-15) -> _Forward:
    y = problem.y
    N, n, m = y.shape[0], problem.n_states, problem.n_inputs
    present = np.isfinite(y)
    starts, ends = _pattern_runs(present)
    x_pred = np.empty((N + 1, n))
    x_filt = np.empty((N, n))
    inputs = np.zeros((N, m))
    x_pred[0] = x0
    index = np.zeros(N, dtype=np.intp)
    filtered_list, next_list, std_list, model_list = [], [], [], []
    cache: dict[bytes, JointInputStateModel | None] = {}
    counts: dict[bytes, int] = {}
    gains: dict[bytes, np.ndarray] = {}
    P = np.array(P0, dtype=float)
    log_likelihood = 0.0
    converged_at = np.full(len(starts), -1, dtype=np.intp)
    covariance_converged = True
    u_last, Pu_last = np.zeros(m), np.zeros((m, m))
    held = 0
    for run, (start, end) in enumerate(zip(starts, ends)):
        key = present[start].tobytes()
        channels = np.flatnonzero(present[start])
        counts[key] = counts.get(key, 0) + end - start
        if key not in cache:
            try:
                cache[key] = joint_input_state_model(problem, channels)
            except ValueError:
                if channels.size == problem.n_outputs:
                    raise
                cache[key] = None   # the present channels do not determine the input
        model = cache[key]
        if model is None:
            # No input estimate from these channels: hold the last one (with its covariance).
            held += end - start
            for k in range(start, end):
                inputs[k] = u_last
                x_filt[k] = x_pred[k]
                x_pred[k + 1] = problem.A @ x_pred[k] + problem.B @ u_last
                P_n = problem.A @ P @ problem.A.T + problem.Q_x + problem.B @ Pu_last @ problem.B.T
                filtered_list.append(P)
                next_list.append(0.5 * (P_n + P_n.T))
                std_list.append(np.sqrt(np.maximum(np.diagonal(Pu_last), 0.0)))
                model_list.append(None)
                index[k] = len(filtered_list) - 1
                P = next_list[-1]
            continue
        F, H, Q = model.F, model.H, model.Q
        q = H.shape[0]
        y_white = y[start:end][:, channels] @ model.whitening.T
        z = y_white @ model.U2
        forcing_input = y_white @ model.input_gain.T
        MG = model.M0 @ model.C_white
        R_z = np.eye(q)
        K_old = None
        smallest, since_smallest, gain_steady = np.inf, 0, 0
        converged = False
        k = start
        while k < end:
            K, P_f, P_n, _, S_inv, log_det = _covariance_step(P, F, H, R_z, Q)
            filtered_list.append(P_f)
            next_list.append(P_n)
            u_cov = model.input_noise + MG @ P_f @ MG.T
            std_list.append(np.sqrt(np.maximum(np.diagonal(u_cov), 0.0)))
            model_list.append(model)
            index[k] = len(filtered_list) - 1
            e = z[k - start] - H @ x_pred[k]
            x_filt[k] = x_pred[k] + K @ e
            x_pred[k + 1] = F @ x_filt[k] + forcing_input[k - start]
            log_likelihood -= 0.5 * (q * _LOG_2PI + log_det + e @ S_inv @ e)
            change = _scaled_change(P_n, P)
            if change < smallest:
                smallest, since_smallest = change, 0
            else:
                since_smallest += 1
            converged = change <= tolerance or (change <= FLOOR_TOLERANCE and since_smallest >= FLOOR_STEPS)
            # With an invariant zero on the unit circle P grows without bound in the
            # unobservable direction while the gain still converges: hold the gain then.
            gain_steady = gain_steady + 1 if K_old is not None and gain_change(K, K_old) <= GAIN_TOLERANCE else 0
            K_old = K
            P = P_n
            k += 1
            if k < end and (converged or gain_steady >= FLOOR_STEPS or k - start >= MAX_TRANSIENT_STEPS):
                converged_at[run] = k
                transition = F @ (np.eye(n) - K @ H)
                forcing = z[k - start:] @ (F @ K).T + forcing_input[k - start:]
                try:
                    x_pred[k:end + 1] = linear_recursion(transition, forcing, x_pred[k])
                except FloatingPointError:
                    poles = np.linalg.eigvals(transition)
                    pole = poles[np.argmax(np.abs(poles))]
                    raise DivergenceError(
                        f"jis diverged: the estimate overflowed because the filter has a pole outside the unit "
                        f"circle (z = {pole.real:.5g}{pole.imag:+.3g}j, |z| = {abs(pole):.5g}), an invariant zero "
                        "of the discrete model (a first-order hold or Tustin model has such zeros on the negative "
                        "real axis); use discretization 'zoh' with accelerations of every axle, or an estimator "
                        "with an input model (akf, dkf, gplfm)") from None
                e = z[k - start:] - x_pred[k:end] @ H.T
                x_filt[k:end] = x_pred[k:end] + e @ K.T
                index[k:end] = len(filtered_list) - 1
                quadratic = np.einsum("ki,ij,kj->", e, S_inv, e) if q else 0.0
                log_likelihood -= 0.5 * ((end - k) * (q * _LOG_2PI + log_det) + quadratic)
                break
        covariance_converged &= bool(converged)
        inputs[start:end] = (y_white - x_filt[start:end] @ model.C_white.T) @ model.M0.T
        u_last = inputs[end - 1]
        Pu_last = model.input_noise + MG @ filtered_list[index[end - 1]] @ MG.T
        gains[key] = K_old if K_old is not None else np.zeros((n, q))
    usable = [key for key in counts if cache[key] is not None]
    main = max(usable, key=counts.get) if usable else None
    poles = (np.linalg.eigvals(cache[main].F @ (np.eye(n) - gains[main] @ cache[main].H))
             if main is not None else np.zeros(0))
    stack = (lambda items, shape: np.array(items) if items else np.zeros((0,) + shape))
    return _Forward(predicted=x_pred, filtered=x_filt, inputs=inputs, index=index,
                    P_filtered=stack(filtered_list, (n, n)), P_next=stack(next_list, (n, n)),
                    input_std=stack(std_list, (m,)), models=tuple(model_list),
                    log_likelihood=float(log_likelihood), converged_at=converged_at,
                    covariance_converged=covariance_converged, poles=poles, held_samples=held)


def _check_stability(forward: _Forward, form: str, *, stacklevel: int) -> None:
    poles = forward.poles
    outside = poles[np.abs(poles) >= 1.0 - UNIT_CIRCLE_MARGIN]
    if outside.size:
        pole = outside[np.argmax(np.abs(outside))]
        system = "(A, B, C, D)" if form == "direct" else "(A, B, C A, C B) (one sample of delay)"
        warnings.warn(
            f"jis: the filter has {outside.size} pole(s) on or outside the unit circle (largest "
            f"z = {pole.real:.5g}{pole.imag:+.3g}j): the system {system} has invariant zeros there, "
            "so the input estimate drifts or diverges (Tustin models put such zeros at z = -1); use "
            "discretization 'zoh' with accelerations of every axle, or an estimator with an input model "
            "(akf, dkf, gplfm)", UnstableInversionWarning, stacklevel=stacklevel)


@dataclass(frozen=True)
class _Solution:
    states: np.ndarray
    state_std: np.ndarray
    inputs: np.ndarray
    input_std: np.ndarray
    innovations: np.ndarray
    log_likelihood: float
    details: dict


def _prior(problem: StateSpaceProblem, x0, P0) -> tuple[np.ndarray, np.ndarray]:
    x0_state, _, P0_state, _ = split_prior(problem, x0, P0)
    if P0_state is None:
        # Without a prior: a wide state prior; the record's first samples absorb it.
        P0_state = _DEFAULT_PRIOR_VARIANCE * np.eye(problem.n_states)
    return x0_state, P0_state


def _first_update(problem: StateSpaceProblem, x: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Kalman update of the prior with y_0, which (D = 0) no input reaches, and its log-likelihood."""
    x, P, innovation, S = update(x, P, problem.y[0], problem.C, problem.R)
    present = np.isfinite(innovation)
    if not present.any():
        return x, P, 0.0
    _, log_det = np.linalg.slogdet(S)
    e = innovation[present]
    return x, P, float(-0.5 * (present.sum() * _LOG_2PI + log_det + e @ np.linalg.solve(S, e)))


def _state_std(covariances: np.ndarray) -> np.ndarray:
    return np.sqrt(np.maximum(np.diagonal(covariances, axis1=1, axis2=2), 0.0))


def _details(forward: _Forward, model: JointInputStateModel, form: str, held: int) -> dict:
    return {"form": form, "converged_at": forward.converged_at, "covariance_converged": forward.covariance_converged,
            "filter_poles": forward.poles, "held_samples": held,
            "feedthrough_singular_values": model.feedthrough_singular_values}


def _smooth(problem: StateSpaceProblem, forward: _Forward) -> tuple:
    """The backward pass (:func:`_backward`), or a ValueError where it overflowed."""
    with np.errstate(over="ignore", invalid="ignore"):
        smoothed = _backward(problem, forward)
    if all(np.all(np.isfinite(array)) for array in smoothed):
        return smoothed
    worst = max(float(np.linalg.cond(P)) for P in forward.P_next[:: max(1, len(forward.P_next) // 50)])
    raise DivergenceError(
        "jis-smoother: the backward pass overflowed (forward covariance "
        f"{'converged' if forward.covariance_converged else 'not converged'}, condition number up to "
        f"{worst:.3g}): the measured channels barely determine the inputs within one sample (e.g. no axle "
        "acceleration); measure the acceleration of every axle, or use an estimator with an input model "
        "(aks, gplfm-smoother)")


def _consecutive_correlation(forward: _Forward) -> np.ndarray:
    """Correlation of the filter's errors of consecutive inputs, shape (n_time - 1, n_inputs).

    With :math:`\\boldsymbol\\epsilon_k = \\hat{\\mathbf x}_{k|k} - \\mathbf x_k` on the
    reduced model the input error is :math:`-\\mathbf M_0\\bar{\\mathbf C}\\boldsymbol\\epsilon_k
    + \\mathbf M_0\\bar{\\mathbf v}_k`, and

    .. math::

        \\operatorname{cov}(\\tilde{\\mathbf u}_{k+1}, \\tilde{\\mathbf u}_k)
        = (\\mathbf M_0\\bar{\\mathbf C})_{k+1}(\\mathbf I - \\mathbf K_{k+1}\\mathbf H)
          (\\mathbf F\\mathbf P_{k|k}\\bar{\\mathbf C}^T\\mathbf M_0^T - \\mathbf B\\mathbf M_0\\mathbf M_0^T)_k .

    Samples with a held input get 0.
    """
    index = forward.index
    m = forward.input_std.shape[1]
    if index.size < 2:
        return np.zeros((0, m))
    pairs, inverse = np.unique(np.stack([index[:-1], index[1:]], axis=1), axis=0, return_inverse=True)
    rho = np.zeros((pairs.shape[0], m))
    for j, (now, following) in enumerate(pairs):
        model, next_model = forward.models[now], forward.models[following]
        if model is None or next_model is None:
            continue
        P_pred = forward.P_next[now]
        H = next_model.H
        K = np.linalg.solve(H @ P_pred @ H.T + np.eye(H.shape[0]), H @ P_pred).T
        cross = (next_model.M0 @ next_model.C_white @ (np.eye(P_pred.shape[0]) - K @ H)
                 @ (model.F @ forward.P_filtered[now] @ (model.M0 @ model.C_white).T - model.noise_gain @ model.M0.T))
        scale = forward.input_std[now] * forward.input_std[following]
        rho[j] = np.clip(np.diagonal(cross) / np.maximum(scale, np.finfo(float).tiny), -1.0, 1.0)
    return rho[np.reshape(inverse, -1)]


def _solve(problem: StateSpaceProblem, x0, P0, *, smooth: bool, stacklevel: int) -> _Solution:
    """The filter (or smoother) in the form the system takes (:func:`feedthrough_form`)."""
    form = feedthrough_form(problem)
    x0, P0 = _prior(problem, x0, P0)
    if form == "direct":
        model = joint_input_state_model(problem)   # the checks on all channels
        forward = _forward(problem, x0, P0)
        _check_stability(forward, form, stacklevel=stacklevel)
        innovations = problem.y - forward.predicted[:-1] @ problem.C.T - forward.inputs @ problem.D.T
        if smooth:
            states, inputs, state_std, input_std = _smooth(problem, forward)
        else:
            states, inputs = forward.filtered, forward.inputs
            state_std = _state_std(forward.P_filtered)[forward.index]
            input_std = forward.input_std[forward.index]
        return _Solution(states=states, state_std=state_std, inputs=inputs, input_std=input_std,
                         innovations=innovations, log_likelihood=forward.log_likelihood,
                         details=_details(forward, model, form, forward.held_samples))

    # D = 0: u_k from y_{k+1} (Gillijns & De Moor 2007, Automatica 43(1)), as the direct form on the
    # shifted problem; its filter at index k holds x_{k|k} in `predicted[k]` and u_k in `inputs[k]`.
    N = problem.y.shape[0]
    if N < 2:
        raise EstimationError(f"jis: without feedthrough (D = 0) the input u_k is estimated from y_(k+1), so at "
                              f"least 2 samples are needed, got {N}")
    x00, P00, log_likelihood = _first_update(problem, x0, P0)
    shifted = delayed_problem(problem)
    model = joint_input_state_model(shifted)
    forward = _forward(shifted, x00, P00)
    _check_stability(forward, form, stacklevel=stacklevel)
    next_std = _state_std(forward.P_next)
    filtered = forward.predicted                                  # x_{k|k}, k = 0 .. N-1
    if smooth:
        states, interval, state_std, interval_std = _smooth(shifted, forward)
        states = np.vstack([states, filtered[-1:]])
        state_std = np.vstack([state_std, next_std[forward.index[-1:]]])
    else:
        states, interval = filtered, forward.inputs
        state_std = np.vstack([_state_std(P00[None]), next_std[forward.index]])
        interval_std = forward.input_std[forward.index]
    # The last input acts only on the unmeasured x_N: hold the one before.
    interval = np.vstack([interval, interval[-1:]])
    interval_std = np.vstack([interval_std, interval_std[-1:]])
    # Interval values (the hold model's u_k, acting over [t_k, t_k+1)) to the sample instants: the mean of
    # the two intervals that meet there, second-order accurate for a smooth input. Its variance needs the
    # correlation of the two errors (the filter's; the smoother's is taken equal to it).
    inputs = np.array(interval)
    inputs[1:] = 0.5 * (interval[:-1] + interval[1:])
    rho = np.vstack([_consecutive_correlation(forward), np.ones((1, problem.n_inputs))])
    input_std = np.array(interval_std)
    input_std[1:] = 0.5 * np.sqrt(np.maximum(interval_std[:-1] ** 2 + interval_std[1:] ** 2
                                             + 2.0 * rho * interval_std[:-1] * interval_std[1:], 0.0))
    innovations = np.empty_like(problem.y)
    innovations[0] = problem.y[0] - problem.C @ x0
    innovations[1:] = problem.y[1:] - (filtered[:-1] @ problem.A.T + forward.inputs @ problem.B.T) @ problem.C.T
    details = _details(forward, model, form, forward.held_samples + 1)
    details.update(interval_inputs=interval, interval_input_std=interval_std)
    return _Solution(states=states, state_std=state_std, inputs=inputs, input_std=input_std,
                     innovations=innovations, log_likelihood=log_likelihood + forward.log_likelihood,
                     details=details)


@register_estimator("jis", summary="joint input-state filter (Gillijns & De Moor 2007), no input model; direct "
                    "or, where D = 0 (zoh), one-sample-delay form", settings=COMMON_SETTINGS,
                    discretizations=("zoh",), order=30)
def joint_input_state_filter(system, measurements, *, time=None, crossing=None, **settings) -> EstimationResult:
    """Joint input-state filter of Gillijns & De Moor (2007): :math:`\\hat{\\mathbf u}_{k}`, :math:`\\hat{\\mathbf x}_{k|k}`.

    See the module notes for the equations and when the filter fails.

    Parameters
    ----------
    system : control.StateSpace or tuple of array_like
        Discrete system (A, B, C, D); D of full column rank (direct
        form), or D = 0 with C B of full column rank (delayed form).
    measurements : array_like, shape (n_time, n_outputs)
        Measurements, output units; NaN marks a missing sample of a channel
        (the sample then uses the reduced model of the channels present; where
        those do not determine the input, the last input estimate is held).
    time : array_like, optional
        Sample times, s.
    crossing : Crossing, optional
        Not used.
    **settings
        ``state_variance`` (Q_x), ``measurement_variance`` or
        ``measurement_std`` (R), ``x0`` (length n_states or n_states +
        n_inputs; the input part is not used: there is no input prior),
        ``P0`` (default the identity on the states).

    Returns
    -------
    EstimationResult
        ``log_likelihood`` is that of the input-free part of the data
        (:math:`\\mathbf z_k`), comparable between runs of this estimator on
        the same channels; ``innovations`` are
        :math:`\\mathbf y_k - \\mathbf C\\hat{\\mathbf x}_{k|k-1} - \\mathbf D\\hat{\\mathbf u}_k`
        (delayed form: :math:`\\mathbf y_k - \\mathbf C(\\mathbf A\\hat{\\mathbf x}_{k-1|k-1}
        + \\mathbf B\\hat{\\mathbf u}_{k-1})`); ``input_variance`` is NaN (no input
        model). ``details["form"]`` is ``"direct"`` or ``"delayed"``; the
        delayed form reports the input at the sample instants and keeps the
        interval values in ``details["interval_inputs"]`` (module notes).

    References
    ----------
    .. [1] S. Gillijns and B. De Moor, Automatica 43(5) (2007) 934-937.
    .. [2] S. Gillijns and B. De Moor, Automatica 43(1) (2007) 111-116.
    """
    problem = state_space_problem(system, measurements, method="jis", **{k: settings[k] for k in NOISE_SETTINGS})
    solution = _solve(problem, settings["x0"], settings["P0"], smooth=False, stacklevel=5)  # the caller of estimate()
    return _result(problem, "jis", time, solution)


def _result(problem: StateSpaceProblem, method: str, time, solution: _Solution) -> EstimationResult:
    return family_result(problem, method=method, time=time, input_estimate=solution.inputs,
                         input_std=solution.input_std, states=solution.states, state_std=solution.state_std,
                         innovations=solution.innovations, log_likelihood=solution.log_likelihood,
                         input_variance=np.full((problem.n_inputs,) * 2, np.nan), details=solution.details)


@register_estimator("jis-smoother", summary="joint input-state smoother: Gillijns-De Moor filter and an RTS pass, "
                    "offline", settings=COMMON_SETTINGS, offline=True, discretizations=("zoh",),
                    order=31)
def joint_input_state_smoother(system, measurements, *, time=None, crossing=None, **settings) -> EstimationResult:
    """Joint input-state smoother: the filter of :func:`joint_input_state_filter` and an RTS backward pass.

    Parameters
    ----------
    system : control.StateSpace or tuple of array_like
        Discrete system (A, B, C, D); D of full column rank (direct
        form), or D = 0 with C B of full column rank (delayed form).
    measurements : array_like, shape (n_time, n_outputs)
        Measurements, output units; NaN marks a missing sample of a channel
        (the sample then uses the reduced model of the channels present; where
        those do not determine the input, the last input estimate is held).
    time : array_like, optional
        Sample times, s.
    crossing : Crossing, optional
        Not used.
    **settings
        As for ``jis``.

    Returns
    -------
    EstimationResult
        :math:`\\hat{\\mathbf u}_{k|N}`, :math:`\\hat{\\mathbf x}_{k|N}` and their std.

    References
    ----------
    .. [1] S. Gillijns and B. De Moor, Automatica 43(5) (2007) 934-937 and 43(1) (2007) 111-116.
    .. [2] H. E. Rauch, F. Tung and C. T. Striebel, AIAA Journal 3(8) (1965) 1445-1450.
    """
    problem = state_space_problem(system, measurements, method="jis-smoother", **{k: settings[k] for k in NOISE_SETTINGS})
    solution = _solve(problem, settings["x0"], settings["P0"], smooth=True, stacklevel=5)  # the caller of estimate()
    return _result(problem, "jis-smoother", time, solution)


def _backward(problem: StateSpaceProblem, forward: _Forward, *, tolerance: float = 1e-14):
    """RTS pass on the reduced model, with the smoothed input (module notes)."""
    x_f, x_p, idx = forward.filtered, forward.predicted, forward.index
    N, n = x_f.shape
    m = problem.n_inputs
    states = np.empty((N, n))
    inputs = np.array(forward.inputs)
    state_std = np.empty((N, n))
    input_std = np.empty((N, m))
    filter_input_std = forward.input_std
    if N == 0:
        return states, inputs, state_std, input_std
    cache: dict[int, tuple] = {}

    def gains(i: int):
        if i not in cache:
            P_f, P_n = forward.P_filtered[i], forward.P_next[i]
            model = forward.models[i]
            if model is None:   # input held: x_{k+1} = A x_k + B u_held
                cache[i] = (np.linalg.solve(P_n, problem.A @ P_f).T, np.zeros((m, n)))
            else:
                J = np.linalg.solve(P_n, model.F @ P_f).T                          # P_f F^T P_n^-1
                Gamma = np.linalg.solve(P_n, model.noise_gain @ model.M0.T).T      # M0 M0^T B^T P_n^-1
                cache[i] = (J, Gamma - model.M0 @ model.C_white @ J)               # input gain on r_k
        return cache[i]

    states[N - 1] = x_f[N - 1]
    P_s = np.array(forward.P_filtered[idx[N - 1]])
    state_std[N - 1] = np.sqrt(np.maximum(np.diagonal(P_s), 0.0))
    input_std[N - 1] = filter_input_std[idx[N - 1]]
    body = idx[: N - 1]
    change = np.flatnonzero(body[1:] != body[:-1]) + 1 if N > 1 else np.zeros(0, dtype=int)
    starts = np.concatenate([[0], change]) if N > 1 else np.zeros(0, dtype=int)
    ends = np.concatenate([change, [N - 1]]) if N > 1 else np.zeros(0, dtype=int)
    for start, end in zip(starts[::-1], ends[::-1]):
        i = int(idx[start])
        J, Gu = gains(i)
        P_f, P_n = forward.P_filtered[i], forward.P_next[i]
        if end - start >= _VECTORISE_MIN_RUN:
            forcing = x_f[start:end][::-1] - x_p[start + 1:end + 1][::-1] @ J.T
            states[start:end] = linear_recursion(J, forcing, states[end])[1:][::-1]
        else:
            for k in range(end - 1, start - 1, -1):
                states[k] = x_f[k] + J @ (states[k + 1] - x_p[k + 1])
        r = states[start + 1:end + 1] - x_p[start + 1:end + 1]
        inputs[start:end] += r @ Gu.T
        k = end - 1
        smallest, since, steps = np.inf, 0, 0
        while k >= start:
            difference = P_s - P_n
            P_new = P_f + J @ difference @ J.T
            P_new = 0.5 * (P_new + P_new.T)
            u_var = filter_input_std[i] ** 2 + np.einsum("ij,jk,ik->i", Gu, difference, Gu)
            change = _scaled_change(P_new, P_s)
            if change < smallest:
                smallest, since = change, 0
            else:
                since += 1
            steps += 1
            # converged, at the round-off floor, or (growing covariance) held after the cap
            converged = (change <= tolerance or (change <= FLOOR_TOLERANCE and since >= FLOOR_STEPS)
                         or steps >= MAX_TRANSIENT_STEPS // 10)
            P_s = P_new
            state_std[k] = np.sqrt(np.maximum(np.diagonal(P_s), 0.0))
            input_std[k] = np.sqrt(np.maximum(u_var, 0.0))
            k -= 1
            if converged and k >= start:
                state_std[start:k + 1] = state_std[k + 1]
                input_std[start:k + 1] = input_std[k + 1]
                k = start - 1
    return states, inputs, state_std, input_std
