"""Augmented Kalman smoother (Rauch--Tung--Striebel) for offline estimation.

After the forward augmented Kalman filter (:mod:`vbitools.estimation.kalman`)
the backward pass

.. math::

    \\mathbf C_k = \\mathbf P_{k|k}(\\mathbf A^a)^T\\mathbf P_{k+1|k}^{-1},

    \\hat{\\mathbf x}^a_{k|N} = \\hat{\\mathbf x}^a_{k|k}
    + \\mathbf C_k(\\hat{\\mathbf x}^a_{k+1|N} - \\hat{\\mathbf x}^a_{k+1|k}),

    \\mathbf P_{k|N} = \\mathbf P_{k|k}
    + \\mathbf C_k(\\mathbf P_{k+1|N} - \\mathbf P_{k+1|k})\\mathbf C_k^T

runs from :math:`k = N-2` down to 0 with :math:`\\hat{\\mathbf x}^a_{N-1|N} =
\\hat{\\mathbf x}^a_{N-1|N-1}`. The smoothed mean is the posterior mean of the
whole record given all measurements (the batch generalised-least-squares
solution of the linear-Gaussian problem).

Fast path: where the forward covariance has converged, :math:`\\mathbf C_k`
is constant and the backward state recursion is a linear time-invariant
recursion, evaluated for the run at once by
:func:`vbitools.estimation.recursion.linear_recursion`; the backward covariance
recursion is iterated until it stops changing and then held. Stretches of
distinct forward covariances (transients between scattered missing samples)
run through the blocked time-varying recursions
(:func:`~vbitools.estimation.recursion.time_varying_recursion`,
:func:`~vbitools.estimation.recursion.smoothed_covariance_recursion`), all
gains coming from one batched, equilibrated solve. The state recursion runs
on the smoothing correction :math:`\\mathbf e_k = \\hat{\\mathbf x}^a_{k|N} -
\\hat{\\mathbf x}^a_{k|k-1} = \\mathbf C_k\\mathbf e_{k+1} + (\\hat{\\mathbf
x}^a_{k|k} - \\hat{\\mathbf x}^a_{k|k-1})`, whose forcing is small. Memory: the
forward states (prior and posterior), the covariance index, and the outputs,
about ``(3 n + 2 n_u + m + 1) * 8`` bytes per sample, plus one covariance
pair and one gain per distinct forward covariance (every sample of a transient).

References
----------
.. [1] H. E. Rauch, F. Tung and C. T. Striebel, "Maximum likelihood estimates
   of linear dynamic systems", AIAA Journal 3(8) (1965) 1445-1450.
.. [2] D. Simon, *Optimal State Estimation*, Wiley, 2006, §9.4.3.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vbitools.estimation.augmented import AugmentedModel
from vbitools.estimation.covariances import FLOOR_STEPS, FLOOR_TOLERANCE, _scaled_change
from vbitools.estimation.kalman import ForwardPass
from vbitools.estimation.recursion import linear_recursion, smoothed_covariance_recursion, time_varying_recursion

__all__ = ["SmoothedPass", "rts_smoother"]

# Runs of constant smoother gain shorter than this join the time-varying segments.
_VECTORISE_MIN_RUN = 64
# Covariances per batch of the gain computation.
_GAIN_CHUNK = 2048


@dataclass(frozen=True)
class SmoothedPass:
    """Output of the RTS backward pass.

    Parameters
    ----------
    smoothed_states : ndarray, shape (n_time, n)
        :math:`\\hat{\\mathbf x}^a_{k|N}`.
    smoothed_std : ndarray, shape (n_time, n)
        Square roots of the diagonal of :math:`\\mathbf P_{k|N}`.
    final_covariance : ndarray, shape (n, n)
        :math:`\\mathbf P_{0|N}`, the smoothed covariance of the first sample.
    """

    smoothed_states: np.ndarray
    smoothed_std: np.ndarray
    final_covariance: np.ndarray


def rts_smoother(model: AugmentedModel, forward: ForwardPass, *, tolerance: float = 1e-14) -> SmoothedPass:
    """Rauch--Tung--Striebel backward pass over a forward filter pass.

    Parameters
    ----------
    model : AugmentedModel
        The augmented model the forward pass used.
    forward : ForwardPass
        Output of :func:`vbitools.estimation.kalman.kalman_filter` (or of the
        steady-state filter).
    tolerance : float
        Change of :math:`\\mathbf P_{k|N}` per step, each entry relative to
        :math:`\\sqrt{P_{ii}P_{jj}}`, below which the backward covariance
        recursion counts as converged inside a run of constant smoother gain
        (or when the change stays below
        :data:`~vbitools.estimation.covariances.FLOOR_TOLERANCE` without a new
        minimum for :data:`~vbitools.estimation.covariances.FLOOR_STEPS`
        steps: the round-off floor).

    Returns
    -------
    SmoothedPass
    """
    A = model.A
    n = A.shape[0]
    x_filt = forward.filtered_states
    x_pred = forward.predicted_states
    index = forward.covariance_index
    N = x_filt.shape[0]
    x_smooth = np.empty((N, n))
    std = np.empty((N, n))
    if N == 0:
        return SmoothedPass(x_smooth, std, np.zeros((n, n)))
    # J = P_f A^T P_n^{-1}, from the solve P_n J^T = A P_f (P_n, P_f symmetric), for every
    # distinct forward covariance at once. The solve is equilibrated, D^-1 P_n D^-1 with
    # D = diag(P_n)^(1/2): its condition is that of the correlation matrix (~1e7 for the
    # two-axle model) instead of cond(P_n) (~1e16), which makes J about 50 times more accurate.
    P_filtered = forward.filtered_covariances
    P_next = forward.next_predicted_covariances
    gains = _smoother_gains(A, P_filtered, P_next)

    x_smooth[N - 1] = x_filt[N - 1]
    P_smooth = np.array(P_filtered[index[N - 1]])
    std[N - 1] = np.sqrt(np.maximum(np.diagonal(P_smooth), 0.0))
    # Runs of equal covariance index over k = 0..N-2; short runs next to each other
    # (a time-varying stretch, e.g. between scattered missing samples) form one
    # segment of the time-varying blocked recursions.
    if N > 1:
        body = index[: N - 1]
        change = np.flatnonzero(body[1:] != body[:-1]) + 1
        run_starts = np.concatenate([[0], change])
        run_ends = np.concatenate([change, [N - 1]])
    else:
        run_starts = run_ends = np.zeros(0, dtype=int)
    segments: list[tuple[int, int, bool]] = []
    for start, end in zip(run_starts, run_ends):
        constant = end - start >= _VECTORISE_MIN_RUN
        if segments and not constant and not segments[-1][2]:
            segments[-1] = (segments[-1][0], end, False)
        else:
            segments.append((start, end, constant))
    # The state recursion runs on the smoothing correction of the prediction,
    # e_k = x_{k|N} - x_{k|k-1} = C_k e_{k+1} + (x_{k|k} - x_{k|k-1}): its forcing is the
    # filter's update. (The textbook form x_{k|N} = C_k x_{k+1|N} + (x_{k|k} - C_k x_{k+1|k})
    # has a forcing of the order of |J| |x|, 10^3 times the states on the two-axle model,
    # which costs the blocked recursions 10^-8 of accuracy in cancellation.)
    correction = x_filt - x_pred[:N]
    for start, end, constant in segments[::-1]:  # samples start..end-1, backwards
        if not constant:
            rows = index[start:end][::-1]
            backward = time_varying_recursion(gains, rows, correction[start:end][::-1],
                                              x_smooth[end] - x_pred[end])
            x_smooth[start:end] = x_pred[start:end] + backward[1:][::-1]
            segment_std, P_smooth = smoothed_covariance_recursion(gains, P_filtered, P_next, rows, P_smooth)
            std[start:end] = segment_std[::-1]
            continue
        i = int(index[start])
        J = gains[i]
        P_f = P_filtered[i]
        P_n = P_next[i]
        backward = linear_recursion(J, correction[start:end][::-1], x_smooth[end] - x_pred[end])
        x_smooth[start:end] = x_pred[start:end] + backward[1:][::-1]
        k = end - 1
        smallest, since_smallest = np.inf, 0
        while k >= start:
            P_new = P_f + J @ (P_smooth - P_n) @ J.T
            P_new = 0.5 * (P_new + P_new.T)
            change = _scaled_change(P_new, P_smooth)
            if change < smallest:
                smallest, since_smallest = change, 0
            else:
                since_smallest += 1
            # Converged: below the tolerance, or stuck at its round-off floor (as the forward pass).
            converged = change <= tolerance or (change <= FLOOR_TOLERANCE and since_smallest >= FLOOR_STEPS)
            P_smooth = P_new
            std[k] = np.sqrt(np.maximum(np.diagonal(P_smooth), 0.0))
            k -= 1
            if converged and k >= start:
                std[start:k + 1] = std[k + 1]
                k = start - 1
    return SmoothedPass(smoothed_states=x_smooth, smoothed_std=std, final_covariance=P_smooth)


def _smoother_gains(A, P_filtered, P_next) -> np.ndarray:
    """:math:`\\mathbf J = \\mathbf P_f\\mathbf A^T\\mathbf P_n^{-1}` for stacks of covariances (equilibrated solve)."""
    gains = np.empty(P_next.shape)
    for first in range(0, P_next.shape[0], _GAIN_CHUNK):  # chunks: small temporaries
        P_n = P_next[first:first + _GAIN_CHUNK]
        inverse = 1.0 / np.sqrt(np.maximum(np.diagonal(P_n, axis1=1, axis2=2), np.finfo(float).tiny))
        equilibrated = P_n * inverse[:, :, None]
        equilibrated *= inverse[:, None, :]
        right = A @ P_filtered[first:first + _GAIN_CHUNK]
        right *= inverse[:, :, None]
        solution = np.linalg.solve(equilibrated, right)
        solution *= inverse[:, :, None]
        gains[first:first + _GAIN_CHUNK] = solution.transpose(0, 2, 1)
    return gains
