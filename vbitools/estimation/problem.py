"""The linear-Gaussian input-state estimation problem every estimator solves.

One record of measurements :math:`\\mathbf y_k` of the discrete system

.. math::

    \\mathbf x_{k+1} = \\mathbf A \\mathbf x_k + \\mathbf B \\mathbf u_k + \\mathbf w_k,
    \\qquad
    \\mathbf y_k = \\mathbf C \\mathbf x_k + \\mathbf D \\mathbf u_k + \\mathbf v_k,

with :math:`\\mathbf w_k \\sim N(\\mathbf 0, \\mathbf Q_x)`, :math:`\\mathbf v_k
\\sim N(\\mathbf 0, \\mathbf R)` and, for the estimators with an input model,
the random-walk increment of the input :math:`\\mathbf u_{k+1} - \\mathbf u_k
\\sim N(\\mathbf 0, \\mathbf Q_u)`. :class:`StateSpaceProblem` holds these
matrices, checked, with the measurements and the prior; the augmented Kalman
filter family, the moving-horizon estimator, the joint input-state, dual
Kalman and latent-force estimators all build one
(:func:`state_space_problem`, :func:`vbitools.estimation.akf.kalman_setup`).
The symbols and the settings that give them are listed in the Notation
section of the estimation guide (docs/estimation.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from vbitools.errors import ParameterError
from vbitools.estimation.augmented import AugmentedModel, system_matrices
from vbitools.estimation.covariances import covariance_matrix, measurement_noise_covariance
from vbitools.estimation.steady import SteadyState

__all__ = ["StateSpaceProblem", "state_space_problem", "check_measurements", "NOISE_SETTINGS"]

#: The settings :func:`state_space_problem` takes: :math:`\\mathbf Q_x` and :math:`\\mathbf R`.
NOISE_SETTINGS = ("state_variance", "measurement_variance", "measurement_std")


@dataclass(frozen=True)
class StateSpaceProblem:
    """A discrete system, its measurements, noise covariances and prior, checked.

    Attributes
    ----------
    A, B, C, D : ndarray
        State, input, output and feedthrough matrices of the discrete
        system (the paper's :math:`\\mathbf A_d, \\mathbf B_d, \\mathbf G_d,
        \\mathbf J_d`, Eqs. 28-29).
    dt : float or None
        Sampling time, s.
    names : tuple
        ``(state names, input names, output names)``.
    y : ndarray, shape (n_time, n_outputs)
        Measurements, output units (NaN = missing).
    R : ndarray, shape (n_outputs, n_outputs)
        Measurement-noise covariance (the paper's :math:`\\mathbf Q_y`),
        (output unit)^2.
    Q_x : ndarray, shape (n_states, n_states)
        State process-noise covariance, (state unit)^2.
    Q_u : ndarray, shape (n_inputs, n_inputs), optional
        Input process-noise covariance: the random-walk increment of the
        inputs per sample (the paper's :math:`\\mathbf Q_\\lambda`), (input
        unit)^2; None for an estimator without that input model.
    x0, P0 : ndarray, optional
        Prior mean and covariance at sample 0, before its measurement: of
        the augmented state ``[x; u]`` where :attr:`model` is set (the
        steady-state prior where none was given); None otherwise (the
        input-state estimators take theirs through
        :func:`vbitools.estimation._family.split_prior`).
    cross_covariance : ndarray, shape (n_states, n_outputs), optional
        :math:`\\mathbf S = E[\\mathbf w_k\\mathbf v_k^T]`, the covariance of
        the process and measurement noises of the same sample, (state
        unit)(output unit); None: uncorrelated (the joint input-state
        filter's one-sample-delay form builds a problem with it).
    model : AugmentedModel, optional
        The augmented system of ``(A, B, C, D)`` with the covariances
        ``(Q_x, Q_u, R)``, for the Kalman filter family.
    steady : SteadyState, optional
        Steady-state solution of :attr:`model` (None if it does not exist or
        was not asked for).
    details : dict
        Records for the result (the auto-tuning search).

    Notes
    -----
    ``KalmanSetup`` (:mod:`vbitools.estimation.akf`) and ``FamilyProblem``
    (:mod:`vbitools.estimation._family`) are other names of this class,
    kept for one release.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float | None
    names: tuple
    y: np.ndarray
    R: np.ndarray
    Q_x: np.ndarray
    Q_u: np.ndarray | None = None
    x0: np.ndarray | None = None
    P0: np.ndarray | None = None
    cross_covariance: np.ndarray | None = None
    model: AugmentedModel | None = None
    steady: SteadyState | None = None
    details: dict = field(default_factory=dict)

    @property
    def measurements(self) -> np.ndarray:
        """The measurements :attr:`y`, output units (NaN = missing)."""
        return self.y

    @property
    def n_states(self) -> int:
        """Number of vehicle states."""
        return int(self.A.shape[0])

    @property
    def n_inputs(self) -> int:
        """Number of unknown inputs."""
        return int(self.B.shape[1])

    @property
    def n_outputs(self) -> int:
        """Number of measured channels."""
        return int(self.C.shape[0])


def state_space_problem(system, measurements, *, state_variance=0.0, measurement_variance=None,
                        measurement_std=None, method: str | None = None) -> StateSpaceProblem:
    """Check the system, the measurements and the covariances of one record.

    Parameters
    ----------
    system : control.StateSpace or tuple of array_like
        Discrete system (A, B, C, D).
    measurements : array_like, shape (n_time, n_outputs)
        Measurements, output units; NaN marks a missing sample.
    state_variance : float or array_like
        :math:`\\mathbf Q_x`, (state unit)^2.
    measurement_variance : float or array_like, optional
        :math:`\\mathbf R`, (output unit)^2.
    measurement_std : float or array_like, optional
        Sensor noise std per channel, output units, giving
        :math:`\\mathbf R = \\operatorname{diag}(\\sigma^2)` (give this or
        ``measurement_variance``).
    method : str, optional
        Estimator name, for messages.

    Returns
    -------
    StateSpaceProblem
        Without an input model, prior or augmented model.
    """
    A, B, C, D, dt, names = system_matrices(system)
    n_outputs = C.shape[0]
    R = measurement_noise_covariance(n_outputs, measurement_variance=measurement_variance,
                                     measurement_std=measurement_std, method=method)
    Q_x = covariance_matrix(state_variance, A.shape[0], name="state_variance", unit="(state unit)^2")
    y = check_measurements(measurements, n_outputs)
    return StateSpaceProblem(A=A, B=B, C=C, D=D, dt=dt, names=names, y=y, R=np.array(R), Q_x=np.array(Q_x))


def check_measurements(measurements, n_outputs: int) -> np.ndarray:
    """Measurements as a float array of shape (n_time, n_outputs); NaN marks a missing sample.

    Parameters
    ----------
    measurements : array_like
        ``(n_time, n_outputs)``, or ``(n_time,)`` for one channel, output units.
    n_outputs : int
        Number of channels the system measures.

    Returns
    -------
    ndarray, shape (n_time, n_outputs)
    """
    y = np.array(measurements, dtype=float)
    if y.ndim == 1 and n_outputs == 1:
        y = y[:, None]
    if y.ndim != 2 or y.shape[1] != n_outputs:
        raise ParameterError(f"measurements must have shape (n_time, {n_outputs}), got {y.shape}")
    if np.any(np.isinf(y)):
        raise ParameterError("measurements must be finite or NaN (missing), got an infinite value")
    return y
