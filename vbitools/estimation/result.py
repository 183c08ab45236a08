"""The one result type shared by every vbitools estimator.

Every estimator (augmented Kalman filter, its steady-state variant, the
Rauch--Tung--Striebel smoother and the moving-horizon estimator) returns an
:class:`EstimationResult`, so analysis code never needs to know which
estimator produced an estimate.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from vbitools._validation import read_only
from vbitools.errors import ParameterError

__all__ = ["EstimationResult", "sample_times"]


def _readonly(name: str, value, ndim: int) -> np.ndarray:
    array = read_only(value)
    if array.ndim != ndim:
        raise ParameterError(f"{name} must have {ndim} dimension(s), got shape {array.shape}")
    return array


def sample_times(time, n_time: int, dt: float | None) -> np.ndarray:
    """The sample times of a result: ``time`` checked, or ``k * dt`` (the sample index without a dt).

    Parameters
    ----------
    time : array_like or None
        Sample times, s.
    n_time : int
        Number of samples.
    dt : float or None
        Sampling time, s.
    """
    if time is None:
        return np.arange(n_time) * (dt if dt is not None else 1.0)
    time = np.array(time, dtype=float)
    if time.shape != (n_time,):
        raise ParameterError(f"time must have shape ({n_time},) s, got {time.shape}")
    return time


@dataclass(frozen=True)
class EstimationResult:
    """Estimated unknown inputs (contact-point accelerations) and states.

    Parameters
    ----------
    time : ndarray, shape (n_time,)
        Sample times, s (sample index when the system has no sampling time).
    input_estimate : ndarray, shape (n_time, n_inputs)
        Estimated unknown input at each sample, in the input's unit (for the
        vbitools contact-point model: contact-point acceleration, m/s^2).
        Filters give :math:`\\hat u_{k|k}`, smoothers :math:`\\hat u_{k|N}`.
    input_std : ndarray, shape (n_time, n_inputs)
        Posterior standard deviation of ``input_estimate`` (same unit), from
        the diagonal of the posterior covariance of the augmented state.
    states : ndarray, shape (n_time, n_states)
        Estimated state of the (non-augmented) discrete system,
        :math:`\\hat{\\mathbf x}_{k|k}` or :math:`\\hat{\\mathbf x}_{k|N}`, in
        the state's units. The augmented state of Eq. (31) is
        ``numpy.hstack([states, input_estimate])``.
    state_std : ndarray, shape (n_time, n_states)
        Posterior standard deviation of ``states``.
    innovations : ndarray, shape (n_time, n_outputs)
        One-step-ahead prediction errors of the (forward) filter,
        :math:`\\mathbf y_k - \\mathbf C^a \\hat{\\mathbf x}^a_{k|k-1}`, in the
        output units; NaN where the measurement was missing. Estimators
        without a forward filter fill it with the output residual of their
        own estimate.
    log_likelihood : float
        Gaussian log-likelihood of the measurements under the model,
        :math:`\\sum_k \\log \\mathcal N(\\mathbf e_k; 0, \\mathbf S_k)`
        (dimensionless, natural log).
    input_names, state_names, output_names : tuple of str
        Signal names taken from the system.
    method : str
        Estimator that produced the result, e.g. ``"akf"``, ``"akf-steady"``,
        ``"aks"``.
    state_variance : ndarray, shape (n_states, n_states)
        Process-noise covariance :math:`\\mathbf Q_x` used (Eq. 28).
    input_variance : ndarray, shape (n_inputs, n_inputs)
        Random-walk covariance :math:`\\mathbf Q_u` used (Eq. 30),
        (input unit)^2 per sample.
    measurement_variance : ndarray, shape (n_outputs, n_outputs)
        Measurement-noise covariance :math:`\\mathbf R` used (Eq. 29).
    run_time : float
        Wall-clock time of the estimation, s.
    details : dict
        Estimator-specific extras (e.g. the steady-state gain, the auto-tuning
        search). Not part of the stable interface.

    Notes
    -----
    ``Q_x``, ``Q_u`` and ``R`` are read-only aliases with the symbols of
    the three covariances (docs/estimation.md, Notation); ``Q_lambda`` and
    ``Q_y``, the paper's names of the last two, are kept for one release
    and warn (``DeprecationWarning``).
    """

    time: np.ndarray
    input_estimate: np.ndarray
    input_std: np.ndarray
    states: np.ndarray
    state_std: np.ndarray
    innovations: np.ndarray
    log_likelihood: float
    input_names: tuple[str, ...]
    state_names: tuple[str, ...]
    output_names: tuple[str, ...]
    method: str
    state_variance: np.ndarray
    input_variance: np.ndarray
    measurement_variance: np.ndarray
    run_time: float = 0.0
    details: dict[str, Any] = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self) -> None:
        for name, ndim in (("time", 1), ("input_estimate", 2), ("input_std", 2), ("states", 2),
                           ("state_std", 2), ("innovations", 2), ("state_variance", 2),
                           ("input_variance", 2), ("measurement_variance", 2)):
            object.__setattr__(self, name, _readonly(name, getattr(self, name), ndim))
        n_time = self.time.shape[0]
        for name in ("input_estimate", "input_std", "states", "state_std", "innovations"):
            if getattr(self, name).shape[0] != n_time:
                raise ParameterError(f"{name} must have {n_time} rows (one per sample of time), "
                                     f"got shape {getattr(self, name).shape}")
        if self.input_std.shape != self.input_estimate.shape:
            raise ParameterError(f"input_std must have shape {self.input_estimate.shape}, got {self.input_std.shape}")
        if self.state_std.shape != self.states.shape:
            raise ParameterError(f"state_std must have shape {self.states.shape}, got {self.state_std.shape}")
        for name, names, width in (("input_names", self.input_names, self.input_estimate.shape[1]),
                                   ("state_names", self.state_names, self.states.shape[1]),
                                   ("output_names", self.output_names, self.innovations.shape[1])):
            names = tuple(str(item) for item in names)
            if len(names) != width:
                raise ParameterError(f"{name} must have {width} entries, got {len(names)}: {names!r}")
            object.__setattr__(self, name, names)
        object.__setattr__(self, "log_likelihood", float(self.log_likelihood))
        object.__setattr__(self, "run_time", float(self.run_time))

    # Paper names (Eqs. 28-30) for the covariances used.
    @property
    def Q_x(self) -> np.ndarray:
        """Process-noise covariance of the vehicle states (Eq. 28)."""
        return self.state_variance

    @property
    def Q_u(self) -> np.ndarray:
        """Random-walk covariance of the unknown input (Eq. 30)."""
        return self.input_variance

    @property
    def R(self) -> np.ndarray:
        """Measurement-noise covariance (Eq. 29)."""
        return self.measurement_variance

    @property
    def Q_lambda(self) -> np.ndarray:
        """Deprecated name of :attr:`Q_u` (kept for one release)."""
        warnings.warn("EstimationResult.Q_lambda is deprecated; use Q_u (or input_variance)", DeprecationWarning,
                      stacklevel=2)
        return self.input_variance

    @property
    def Q_y(self) -> np.ndarray:
        """Deprecated name of :attr:`R` (kept for one release)."""
        warnings.warn("EstimationResult.Q_y is deprecated; use R (or measurement_variance)", DeprecationWarning,
                      stacklevel=2)
        return self.measurement_variance

    @property
    def n_time(self) -> int:
        """Number of samples."""
        return int(self.time.shape[0])

    @property
    def augmented_states(self) -> np.ndarray:
        """Augmented state estimate of Eq. (31), shape (n_time, n_states + n_inputs)."""
        return np.hstack([self.states, self.input_estimate])
