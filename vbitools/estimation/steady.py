"""The steady-state (stationary) augmented Kalman filter: the filter Riccati equation.

:func:`steady_state` gives the stationary prior covariance and gain, from
SciPy's DARE solver or, where that fails (the random-walk input puts
eigenvalues of :math:`\\mathbf A^a` at 1), the Riccati recursion to
convergence by structured doubling and polishing.

References
----------
.. [1] D. Simon, *Optimal State Estimation*, Wiley, 2006, §7.3.
.. [2] E. K.-W. Chu, H.-Y. Fan and W.-W. Lin, "A structure-preserving doubling
   algorithm for continuous-time algebraic Riccati equations", Linear Algebra
   Appl. 396 (2005) 55-80.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from vbitools._validation import read_only
from vbitools.errors import EstimationError
from vbitools.estimation.augmented import AugmentedModel
from vbitools.estimation.covariances import (
    FLOOR_STEPS as _FLOOR_STEPS,
    FLOOR_TOLERANCE as _FLOOR_TOLERANCE,
    _covariance_step,
    _is_psd,
    _scaled_change,
)

__all__ = ["SteadyState", "steady_state"]

# Ordinary Riccati steps after the doubling (see _riccati_doubling).
_POLISH_STEPS = 20_000


@dataclass(frozen=True)
class SteadyState:
    """Steady-state (stationary) Kalman filter quantities.

    Parameters
    ----------
    predicted_covariance : ndarray, shape (n, n)
        :math:`\\mathbf P_\\infty`, the stationary prior covariance
        :math:`\\mathbf P_{k|k-1}`.
    filtered_covariance : ndarray, shape (n, n)
        Stationary posterior covariance :math:`\\mathbf P_{k|k}`.
    gain : ndarray, shape (n, n_outputs)
        Stationary Kalman gain :math:`\\mathbf K_\\infty`.
    innovation_covariance : ndarray, shape (n_outputs, n_outputs)
        :math:`\\mathbf S_\\infty`.
    solver : str
        ``"dare"`` (scipy.linalg.solve_discrete_are) or ``"doubling"``
        (the Riccati recursion to convergence, by doubling and polishing).
    iterations : int
        Riccati steps covered (0 for the DARE solver).
    """

    predicted_covariance: np.ndarray
    filtered_covariance: np.ndarray
    gain: np.ndarray
    innovation_covariance: np.ndarray
    solver: str
    iterations: int = 0


def steady_state(model: AugmentedModel, *, tolerance: float = 1e-13,
                 max_iterations: int = 1_000_000) -> SteadyState:
    """Steady-state prior covariance and gain of the augmented filter.

    Solves the filter algebraic Riccati equation (the dual of the control
    DARE, hence ``solve_discrete_are(A.T, C.T, Q, R)``)

    .. math::

        \\mathbf P = \\mathbf A\\mathbf P\\mathbf A^T - \\mathbf A\\mathbf P\\mathbf C^T
        (\\mathbf C\\mathbf P\\mathbf C^T + \\mathbf R)^{-1}\\mathbf C\\mathbf P\\mathbf A^T + \\mathbf Q .

    A stabilising solution exists when (A^a, C^a) is detectable and
    (A^a, Q_a^{1/2}) has no uncontrollable mode on the unit circle. The
    random-walk states put eigenvalues of A^a exactly at 1, so this needs the
    inputs to be observable through C^a and a non-zero Q_u. If the DARE
    solver fails or returns a solution with a large residual, the Riccati
    recursion is iterated from Q_a until the relative change falls below
    ``tolerance``.

    Parameters
    ----------
    model : AugmentedModel
        Augmented system and covariances.
    tolerance : float
        Convergence tolerance of the fallback: change per doubling of each
        entry relative to :math:`\\sqrt{P_{ii}P_{jj}}`, and the same measure of
        the Riccati residual. The DARE solution is accepted when its
        residual, measured the same way, is below 1e-9.
    max_iterations : int
        Limit of the Riccati steps the doubling may cover.

    Returns
    -------
    SteadyState

    Raises
    ------
    ValueError
        If neither the DARE solver nor the iteration converges (the pair is
        not detectable: some input or state cannot be seen in the outputs).
    """
    A, C, Q, R = model.A, model.C, model.Q, model.R
    solver, iterations = "dare", 0
    P = dare_solution(A, C, Q, R)
    if P is None:
        solver = "doubling"
        try:
            P, iterations, change = _riccati_doubling(A, C, Q, R, tolerance=tolerance,
                                                      max_iterations=max_iterations)
        except np.linalg.LinAlgError:
            P, change = np.full_like(Q, np.nan), np.inf
        if not np.all(np.isfinite(P)) or change > max(1e3 * tolerance, _FLOOR_TOLERANCE):
            raise EstimationError("steady_state: the Riccati recursion does not converge; the augmented "
                                  "pair (A^a, C^a) is probably not detectable (an input or a marginally "
                                  "stable state is not seen by the measured outputs)")
    K, P_filtered, _, S, _, _ = _covariance_step(P, A, C, R, Q)
    return SteadyState(predicted_covariance=read_only(P), filtered_covariance=read_only(P_filtered),
                       gain=read_only(K), innovation_covariance=read_only(S), solver=solver,
                       iterations=iterations)


# --------------------------------------------------------------------------- internals

#: Largest unit-free Riccati residual (:func:`_scaled_change` of one step) at which a DARE solution
#: is accepted.
DARE_RESIDUAL_TOLERANCE = 1e-9


def dare_solution(A, C, Q, R) -> np.ndarray | None:
    """The filter DARE's stabilising solution from SciPy, symmetrised, or None if it cannot be trusted.

    ``scipy.linalg.solve_discrete_are(A.T, C.T, Q, R)`` is accepted when it is
    finite, positive semi-definite and its Riccati residual is at most
    :data:`DARE_RESIDUAL_TOLERANCE`; None when the solver fails or the
    answer fails a check (the callers then iterate the recursion instead).
    """
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            P = scipy.linalg.solve_discrete_are(A.T, C.T, Q, R)
    except (np.linalg.LinAlgError, ValueError):
        return None
    P = 0.5 * (P + P.T)
    if not np.all(np.isfinite(P)) or not _riccati_residual(P, A, C, Q, R) <= DARE_RESIDUAL_TOLERANCE \
            or not _is_psd(P):
        return None
    return P


def _stationary_prior(A, C, Q, R, *, tolerance: float, max_steps: int = 5_000) -> np.ndarray | None:
    """Fixed point of the Joseph-form covariance step for one set of channels, or None.

    The DARE solution (accepted on the same residual and PSD checks as
    :func:`steady_state`), polished by ordinary covariance steps until the
    unit-free change per step is below ``tolerance`` or stalls below
    FLOOR_TOLERANCE for FLOOR_STEPS steps (the rule of the filter's own
    convergence test). None when the DARE solver fails, its residual is large,
    or the polishing does not converge within ``max_steps``; the caller then
    steps the covariance sample by sample.
    """
    if C.shape[0] == 0:
        return None
    P = dare_solution(A, C, Q, R)
    if P is None:
        return None
    smallest, since_smallest = np.inf, 0
    for _ in range(max_steps):
        _, _, P_next, _, _, _ = _covariance_step(P, A, C, R, Q)
        change = _scaled_change(P_next, P)
        P = P_next
        if change <= tolerance:
            return P
        if change < smallest:
            smallest, since_smallest = change, 0
        else:
            since_smallest += 1
            if change <= _FLOOR_TOLERANCE and since_smallest >= _FLOOR_STEPS:
                return P
    return None



def _riccati_doubling(A, C, Q, R, *, tolerance: float, max_iterations: int, polish_steps: int = _POLISH_STEPS):
    """Filter Riccati recursion to convergence by the structured doubling algorithm.

    For :math:`P_{k+1} = A P_k A^T - A P_k C^T (C P_k C^T + R)^{-1} C P_k A^T + Q`
    with :math:`P_0 = 0`, start from :math:`\\alpha_0 = A^T`,
    :math:`\\beta_0 = C^T R^{-1} C`, :math:`H_0 = Q` (the dual of the control
    form) and iterate

    .. math::

        W = (I + \\beta_j H_j)^{-1},\\quad
        \\alpha_{j+1} = \\alpha_j W \\alpha_j,\\quad
        \\beta_{j+1} = \\beta_j + \\alpha_j W \\beta_j \\alpha_j^T,\\quad
        H_{j+1} = H_j + \\alpha_j^T H_j W \\alpha_j;

    then :math:`H_j = P_{2^j}` (Chu, Fan & Lin 2005, Linear Algebra Appl.
    396, 55-80; Anderson & Moore, *Optimal Filtering*, 1979, §6.7).

    The doubled iterate is then polished by ordinary Riccati steps (at most
    ``polish_steps``, default ``_POLISH_STEPS``) until the change per step is
    below ``tolerance`` or stalls at the round-off floor.

    Returns
    -------
    P : ndarray
        The converged prior covariance.
    steps : int
        Riccati steps covered (2^j plus the polishing steps).
    change : float
        Last unit-free change (see :func:`_scaled_change`) or Riccati residual.
    """
    n = A.shape[0]
    identity = np.eye(n)
    R_inv = np.linalg.inv(R)
    alpha, beta, H = A.T.copy(), C.T @ R_inv @ C, Q.copy()
    beta = 0.5 * (beta + beta.T)
    steps, change = 1, np.inf
    while steps < max_iterations:
        W = np.linalg.solve(identity + beta @ H, identity)
        H_next = H + alpha.T @ H @ W @ alpha
        beta = beta + alpha @ W @ beta @ alpha.T
        alpha = alpha @ W @ alpha
        H_next = 0.5 * (H_next + H_next.T)
        beta = 0.5 * (beta + beta.T)
        steps *= 2
        if not np.all(np.isfinite(H_next)):
            return H_next, steps, np.inf
        change = _scaled_change(H_next, H)
        H = H_next
        if change <= tolerance:
            break
    # Polish with ordinary Riccati steps: with cond(P) ~ 1e19 the doubled iterate
    # carries round-off that the recursion then removes at the rate of its slowest
    # closed-loop mode (a few hundred steps for the paper's models).
    polished, smallest, since_smallest = 0, np.inf, 0
    while polished < polish_steps:
        _, _, H_next, _, _, _ = _covariance_step(H, A, C, R, Q)
        change = _scaled_change(H_next, H)
        H = H_next
        polished += 1
        if change <= tolerance:
            break
        if change < smallest:
            smallest, since_smallest = change, 0
        else:
            since_smallest += 1
            if change <= _FLOOR_TOLERANCE and since_smallest >= _FLOOR_STEPS:
                break
    steps += polished
    return H, steps, change


def _riccati_residual(P, A, C, Q, R) -> float:
    _, _, P_next, _, _, _ = _covariance_step(P, A, C, R, Q)
    return _scaled_change(P_next, P)
