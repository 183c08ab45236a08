"""Shared plumbing of the joint input-state, dual Kalman and latent-force estimators.

The settings these estimators share with the augmented Kalman filter
(``state_variance``, ``measurement_variance`` or ``measurement_std``,
``x0``, ``P0``) mean the same thing for all of them; this module turns them
into checked arrays, and the estimates into an :class:`EstimationResult`.
"""

from __future__ import annotations

import numpy as np

from vbitools.errors import ParameterError
from vbitools.estimation.covariances import covariance_matrix
from vbitools.estimation.problem import StateSpaceProblem, state_space_problem
from vbitools.estimation.registry import KALMAN_SETTINGS
from vbitools.estimation.result import EstimationResult, sample_times

__all__ = ["COMMON_SETTINGS", "FamilyProblem", "family_problem", "split_prior", "family_result",
           "gain_change", "GAIN_TOLERANCE", "MAX_TRANSIENT_STEPS"]

#: The Kalman settings every member of the family takes (all but ``input_variance``).
COMMON_SETTINGS = {key: value for key, value in KALMAN_SETTINGS.items() if key != "input_variance"}

#: Relative change of a gain per step below which it counts as converged
#: (max |K_new - K_old| / max |K_new|).
GAIN_TOLERANCE = 1e-13
#: Covariance steps after which a gain that still changes is held anyway.
MAX_TRANSIENT_STEPS = 20_000


#: The checked problem of one record, :class:`vbitools.estimation.problem.StateSpaceProblem`
#: (this name is kept for one release).
FamilyProblem = StateSpaceProblem
#: :func:`vbitools.estimation.problem.state_space_problem` (this name is kept for one release).
family_problem = state_space_problem


def split_prior(problem: StateSpaceProblem, x0, P0) -> tuple[np.ndarray, np.ndarray, np.ndarray | None,
                                                          np.ndarray | None]:
    """Split ``x0``/``P0`` into their vehicle-state and input parts.

    ``x0`` may have length n_states (vehicle state only) or n_states +
    n_inputs (the augmented state of Eq. 31, as for the AKF); ``P0``
    likewise (a scalar, a diagonal or a matrix).

    Parameters
    ----------
    problem : StateSpaceProblem
        The checked problem.
    x0 : array_like or None
        Prior mean at sample 0 (default 0).
    P0 : float, array_like or None
        Prior covariance at sample 0 (None: left to the estimator).

    Returns
    -------
    x0_state, x0_input : ndarray
        Prior means, state and input units.
    P0_state, P0_input : ndarray or None
        Prior covariance blocks (None where P0 is None).
    """
    n, m = problem.n_states, problem.n_inputs
    if x0 is None:
        x0 = np.zeros(n + m)
    x0 = np.array(x0, dtype=float).reshape(-1)
    if x0.shape[0] not in (n, n + m) or not np.all(np.isfinite(x0)):
        raise ParameterError(f"x0 must be a finite vector of length {n} (states) or {n + m} (states and "
                             f"inputs), got shape {x0.shape}")
    x0 = np.concatenate([x0, np.zeros(n + m - x0.shape[0])])
    if P0 is None:
        return x0[:n], x0[n:], None, None
    size = n + m if np.ndim(P0) and np.shape(P0)[0] == n + m else n
    P = covariance_matrix(P0, size, name="P0", unit="(state units)^2")
    return x0[:n], x0[n:], np.array(P[:n, :n]), (np.array(P[n:, n:]) if size == n + m else None)


def family_result(problem: StateSpaceProblem, *, method: str, time, input_estimate, input_std, states, state_std,
                  innovations, log_likelihood: float, input_variance, details: dict) -> EstimationResult:
    """Wrap the estimates of one record into an :class:`EstimationResult`.

    Parameters
    ----------
    problem : StateSpaceProblem
        The checked problem.
    method : str
        Registry name.
    time : array_like or None
        Sample times, s (default ``k * dt``).
    input_estimate, input_std : ndarray, shape (n_time, n_inputs)
        Input estimate and its std (NaN where none), input units.
    states, state_std : ndarray, shape (n_time, n_states)
        State estimate and its std, state units.
    innovations : ndarray, shape (n_time, n_outputs)
        Innovations or output residuals, output units.
    log_likelihood : float
        Log-likelihood (NaN where not defined).
    input_variance : ndarray, shape (n_inputs, n_inputs)
        The input covariance the estimator assumed, (input unit)^2 (NaN where none).
    details : dict
        Estimator-specific records.
    """
    n_time = problem.y.shape[0]
    time = sample_times(time, n_time, problem.dt)
    state_names, input_names, output_names = problem.names
    return EstimationResult(
        time=time, input_estimate=input_estimate, input_std=input_std, states=states, state_std=state_std,
        innovations=innovations, log_likelihood=log_likelihood, input_names=input_names,
        state_names=state_names, output_names=output_names, method=method, state_variance=problem.Q_x,
        input_variance=input_variance, measurement_variance=problem.R, details=details)


def gain_change(new: np.ndarray, old: np.ndarray) -> float:
    """max |new - old| / max |new| (0 for empty gains)."""
    if new.size == 0:
        return 0.0
    return float(np.max(np.abs(new - old)) / max(float(np.max(np.abs(new))), np.finfo(float).tiny))
