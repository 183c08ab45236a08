"""Covariance matrices of the estimators and the Joseph-form covariance step.

The three covariances of the paper are :math:`\\mathbf Q_x` (process noise on
the vehicle states, Eq. 28), :math:`\\mathbf Q_u` (random-walk
increment of the unknown input, Eq. 30) and :math:`\\mathbf R` (measurement
noise, Eq. 29). Each is given as a scalar (that times the identity), a 1-D
array (the diagonal) or a full symmetric positive semi-definite matrix, and
checked by :func:`covariance_matrix`.

This module is the lowest layer of :mod:`vbitools.estimation`: the filter,
the Riccati solver, the smoother and the tuning all build on it, and it
imports none of them.
"""

from __future__ import annotations

import numpy as np

from vbitools._validation import read_only
from vbitools.errors import ParameterError

__all__ = [
    "covariance_matrix",
    "measurement_covariance_from_std",
    "measurement_noise_covariance",
    "FLOOR_TOLERANCE",
    "FLOOR_STEPS",
]

#: Round-off floor of the covariance convergence tests: a recursion whose
#: unit-free change per step (:func:`_scaled_change`) is below this and has not
#: reached a new minimum for :data:`FLOOR_STEPS` steps counts as converged.
FLOOR_TOLERANCE = 1e-9
#: See :data:`FLOOR_TOLERANCE`.
FLOOR_STEPS = 500


def covariance_matrix(value, size: int, *, name: str, unit: str = "", positive_definite: bool = False) -> np.ndarray:
    """Turn a scalar, a diagonal or a matrix into a checked covariance matrix.

    Parameters
    ----------
    value : float or array_like
        Scalar :math:`q` (gives :math:`q\\mathbf I`), 1-D array of length
        ``size`` (the diagonal), or a ``(size, size)`` symmetric positive
        semi-definite matrix, in ``unit``.
    size : int
        Dimension of the covariance.
    name : str
        Argument name for error messages.
    unit : str
        Unit for error messages, e.g. ``"(m/s^2)^2"``.
    positive_definite : bool
        Require a positive definite matrix (measurement noise must be).

    Returns
    -------
    ndarray, shape (size, size)
        Read-only symmetric covariance matrix.
    """
    if isinstance(value, str):
        raise ParameterError(f"{name} must be a number or an array, got {value!r}")
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a real number or array, got {value!r} {unit}".rstrip()) from None
    if not np.all(np.isfinite(array)):
        raise ParameterError(f"{name} must be finite, got {value!r} {unit}".rstrip())
    if array.ndim == 0:
        matrix = float(array) * np.eye(size)
    elif array.ndim == 1:
        if array.shape[0] != size:
            raise ParameterError(f"{name} must have length {size}, got {array.shape[0]} ({value!r} {unit})".rstrip())
        matrix = np.diag(array)
    elif array.ndim == 2:
        if array.shape != (size, size):
            raise ParameterError(f"{name} must have shape ({size}, {size}), got {array.shape}")
        scale = max(np.max(np.abs(array)), np.finfo(float).tiny) if size else 1.0
        if size and np.max(np.abs(array - array.T)) > 1e-12 * scale:
            raise ParameterError(f"{name} must be symmetric, got {value!r} {unit}".rstrip())
        matrix = 0.5 * (array + array.T)
    else:
        raise ParameterError(f"{name} must be a scalar, a 1-D or a 2-D array, got shape {array.shape}")
    if size:
        eigenvalues = np.linalg.eigvalsh(matrix)
        scale = max(np.max(np.abs(eigenvalues)), np.finfo(float).tiny)
        if positive_definite and eigenvalues[0] <= 0.0:
            raise ParameterError(f"{name} must be positive definite, got smallest eigenvalue "
                                 f"{eigenvalues[0]!r} {unit}".rstrip())
        if eigenvalues[0] < -1e-12 * scale:
            raise ParameterError(f"{name} must be positive semi-definite, got smallest eigenvalue "
                                 f"{eigenvalues[0]!r} {unit}".rstrip())
    return read_only(matrix)


def measurement_covariance_from_std(std, *, n_outputs: int | None = None) -> np.ndarray:
    """Diagonal measurement-noise covariance :math:`\\mathbf R` from sensor noise.

    Parameters
    ----------
    std : float or array_like
        Noise standard deviation of each channel, in the channel's unit
        (m/s^2 for accelerations, m for elongations). A scalar applies to all
        ``n_outputs`` channels.
    n_outputs : int, optional
        Number of channels (required when ``std`` is a scalar).

    Returns
    -------
    ndarray, shape (n_outputs, n_outputs)
        :math:`\\mathbf R = \\operatorname{diag}(\\sigma_i^2)`.
    """
    array = np.atleast_1d(np.array(std, dtype=float))
    if array.ndim != 1:
        raise ParameterError(f"std must be a scalar or a 1-D array, got shape {array.shape}")
    if array.shape[0] == 1 and n_outputs is not None:
        array = np.full(n_outputs, array[0])
    if n_outputs is not None and array.shape[0] != n_outputs:
        raise ParameterError(f"std must have length {n_outputs}, got {array.shape[0]} ({std!r})")
    if not np.all(np.isfinite(array)) or np.any(array <= 0):
        raise ParameterError(f"std must be finite and positive, got {std!r} (output units)")
    return covariance_matrix(array**2, array.shape[0], name="std**2", positive_definite=True)


def measurement_noise_covariance(n_outputs: int, *, measurement_variance=None, measurement_std=None,
                                 method: str | None = None) -> np.ndarray:
    """The measurement-noise covariance :math:`\\mathbf R` from exactly one of its two settings.

    Parameters
    ----------
    n_outputs : int
        Number of measured channels.
    measurement_variance : float or array_like, optional
        :math:`\\mathbf R` itself, (output unit)^2: a scalar, the diagonal or
        a positive definite matrix (:func:`covariance_matrix`).
    measurement_std : float or array_like, optional
        Sensor noise std per channel, output units, giving :math:`\\mathbf R =
        \\operatorname{diag}(\\sigma_i^2)` (:func:`measurement_covariance_from_std`).
    method : str, optional
        Estimator name, put before the message of a missing or doubled setting.

    Returns
    -------
    ndarray, shape (n_outputs, n_outputs)
        Read-only :math:`\\mathbf R`, (output unit)^2.

    Raises
    ------
    vbitools.errors.ParameterError
        When neither or both settings are given, or the one given is not a
        valid covariance.
    """
    if (measurement_variance is None) == (measurement_std is None):
        prefix = f"{method}: " if method else ""
        raise ParameterError(f"{prefix}give exactly one of measurement_variance ((output unit)^2) and "
                             f"measurement_std (output unit); got {measurement_variance!r} and {measurement_std!r}")
    if measurement_std is not None:
        return measurement_covariance_from_std(measurement_std, n_outputs=n_outputs)
    return covariance_matrix(measurement_variance, n_outputs, name="measurement_variance", unit="(output unit)^2",
                             positive_definite=True)


# --------------------------------------------------------------------------- internals

def _covariance_update(P, C, R):
    """Joseph-form measurement update; returns K, P_filt, P (unused), S, S_inv, log det S."""
    n = P.shape[0]
    PCt = P @ C.T
    S = C @ PCt + R
    S = 0.5 * (S + S.T)
    if S.shape[0]:
        L = np.linalg.cholesky(S)  # raises LinAlgError if S is not positive definite
        log_det = 2.0 * float(np.sum(np.log(np.diagonal(L))))
        # numpy's inv of the triangular factor: scipy's solve_triangular is
        # ~100x slower for 6x6 under a multi-threaded OpenBLAS.
        L_inv = np.linalg.inv(L)
        S_inv = L_inv.T @ L_inv
    else:
        log_det = 0.0
        S_inv = S
    K = PCt @ S_inv
    I_KC = np.eye(n) - K @ C
    # Joseph form (Simon 2006, Eq. 5.19): stays symmetric positive definite
    # under round-off, unlike P - K C P.
    P_filt = I_KC @ P @ I_KC.T + K @ R @ K.T
    return K, 0.5 * (P_filt + P_filt.T), None, S, S_inv, log_det


def _covariance_step(P, A, C, R, Q):
    """One covariance step: K, P_{k|k}, P_{k+1|k}, S, S^-1, log det S."""
    K, P_filt, _, S, S_inv, log_det = _covariance_update(P, C, R)
    P_next = A @ P_filt @ A.T + Q
    return K, P_filt, 0.5 * (P_next + P_next.T), S, S_inv, log_det


def _scaled_change(P_new, P_old) -> float:
    """max |P_new - P_old|_ij / sqrt(P_new_ii P_new_jj): unit-free, every entry relative."""
    scale = np.sqrt(np.maximum(np.diagonal(P_new), np.finfo(float).tiny))
    return float(np.max(np.abs(P_new - P_old) / np.outer(scale, scale)))


def _is_psd(P) -> bool:
    eigenvalues = np.linalg.eigvalsh(P)
    return bool(eigenvalues[0] >= -1e-10 * max(abs(eigenvalues[-1]), np.finfo(float).tiny))
