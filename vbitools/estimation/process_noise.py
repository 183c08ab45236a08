"""Process noise of the vehicle states in vehicle-independent units.

The states of the contact-point model are its ε-free basis coordinates
(docs/model.md): relative displacements and rates whose size depends on the
vehicle (a trailer's pitch coordinate is not a quarter car's axle
coordinate). A state covariance :math:`\\mathbf Q_x = q\\,\\mathbf I` given as
a number therefore means a different thing on every vehicle. Scaled to each
state's stationary variance it does not:

.. math::

    \\mathbf Q_x = \\rho\\,\\operatorname{diag}(\\boldsymbol\\Sigma_N), \\qquad
    \\boldsymbol\\Sigma_N = \\sum_{k=0}^{N-1}\\mathbf A^k\\mathbf B\\mathbf B^T(\\mathbf A^k)^T,

:math:`\\boldsymbol\\Sigma_N` the covariance the states reach from rest after
:math:`N` samples (``horizon`` = N Δt, default 1 s) when every contact-point
acceleration is white with unit variance per sample, 1 (m/s²)². For the
damped states (time constants well below the horizon) it is their
stationary variance; states without one (the articulated truck's contact
coordinates beyond the three that fix its rigid motion are double
integrators of the contact accelerations) get the variance they reach over
the horizon. Then :math:`\\rho`, in (m/s²)², is the variance of the white
contact-point acceleration that would move each state as much as its
process noise does, whatever the vehicle: the same :math:`\\rho` is the same
distrust of the model on every vehicle.
"""

from __future__ import annotations

import numpy as np

from vbitools.errors import ParameterError

__all__ = ["state_variance_scale", "relative_state_variance", "HORIZON"]

#: Horizon of :func:`state_variance_scale`, s: the start-up of the estimators that is not scored
#: (``vbitools.pipeline.estimate.ERROR_START``).
HORIZON = 1.0


def _matrices(system) -> tuple[np.ndarray, np.ndarray, float | None]:
    if isinstance(system, (tuple, list)):
        A, B, dt = system[0], system[1], None
    else:
        A, B, dt = system.A, system.B, getattr(system, "dt", None)
    A = np.atleast_2d(np.asarray(A, dtype=float))
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    dt = float(dt) if dt not in (None, True) and float(dt) > 0 else None
    return A, B, dt


def state_variance_scale(system, *, horizon: float = HORIZON, time_step: float | None = None) -> np.ndarray:
    """Variance of each state after ``horizon`` seconds of white unit contact-point accelerations.

    Parameters
    ----------
    system : control.StateSpace or tuple of array_like
        Discrete system (A, B, ...).
    horizon : float
        N Δt, s (> 0); default :data:`HORIZON`.
    time_step : float, optional
        Δt, s; default the system's sampling time (required for a tuple).

    Returns
    -------
    ndarray, shape (n_states,)
        :math:`\\operatorname{diag}(\\boldsymbol\\Sigma_N)` (module notes), (state unit)² per
        (m/s²)² of input variance per sample.

    Raises
    ------
    ParameterError
        A horizon or time step that is not positive, or a variance that is not finite (an
        unstable state matrix).
    """
    A, B, dt = _matrices(system)
    dt = dt if time_step is None else float(time_step)
    if dt is None or not np.isfinite(dt) or dt <= 0:
        raise ParameterError(f"time_step must be a positive number of seconds, got {time_step!r}")
    horizon = float(horizon)
    if not np.isfinite(horizon) or horizon <= 0:
        raise ParameterError(f"horizon must be a positive number of seconds, got {horizon!r}")
    steps = max(1, int(round(horizon / dt)))
    # Doubling: Sigma_{2n} = Sigma_n + A^n Sigma_n (A^n)^T, Sigma_{n+1} = A Sigma_n A^T + B B^T.
    sigma, power, done = np.zeros_like(A), np.eye(A.shape[0]), 0
    step_sigma, step_power, size = B @ B.T, A.copy(), 1
    remaining = steps
    while remaining:
        if remaining & 1:
            sigma = sigma + power @ step_sigma @ power.T
            power = power @ step_power
            done += size
        remaining >>= 1
        if remaining:
            step_sigma = step_sigma + step_power @ step_sigma @ step_power.T
            step_power = step_power @ step_power
            size *= 2
    variance = np.diag(0.5 * (sigma + sigma.T)).copy()
    if not np.all(np.isfinite(variance)):
        raise ParameterError("the state variance over the horizon is not finite (an unstable model); give "
                             "estimator.state_variance as a number")
    return np.maximum(variance, 0.0)


def relative_state_variance(system, fraction: float, *, horizon: float = HORIZON,
                            time_step: float | None = None) -> np.ndarray:
    """:math:`\\mathbf Q_x = \\rho\\,\\operatorname{diag}(\\boldsymbol\\Sigma_N)` (module notes).

    Parameters
    ----------
    system : control.StateSpace or tuple of array_like
        Discrete system (A, B, ...).
    fraction : float
        :math:`\\rho`, (m/s²)² (>= 0): the white contact-point acceleration
        variance per sample that moves each state as much as Q_x does.
    horizon, time_step : float
        As for :func:`state_variance_scale`.

    Returns
    -------
    ndarray, shape (n_states,)
        The diagonal of Q_x, (state unit)² (``estimator.state_variance`` takes it as a list).
    """
    rho = float(fraction)
    if not np.isfinite(rho) or rho < 0:
        raise ParameterError(f"the relative state variance must be a non-negative number ((m/s^2)^2), got {fraction!r}")
    return rho * state_variance_scale(system, horizon=horizon, time_step=time_step)
