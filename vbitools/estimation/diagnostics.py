"""Warnings about estimator settings that will give a poor estimate.

:func:`warn_if_ringing` flags a steady-state filter pole near z = -1 (the
estimate then rings at the Nyquist frequency).
"""

from __future__ import annotations

import warnings

import numpy as np

from vbitools.estimation.augmented import AugmentedModel
from vbitools.estimation.steady import SteadyState

__all__ = ["RINGING_RADIUS", "RingingWarning", "filter_poles", "warn_if_ringing"]

#: A steady-state filter pole this close to the unit circle near z = -1 (an
#: oscillation at the Nyquist frequency that decays over more than 200
#: samples) makes :func:`warn_if_ringing` warn. On the paper's sprung mass
#: the error of the estimate after the first second grows from 1.2 % (pole
#: -0.9937) to 3.7 % (-0.9964) and 25 % (-0.998) as Q_lambda/Q_y grows.
RINGING_RADIUS = 0.995


class RingingWarning(UserWarning):
    """The input estimate will oscillate at the Nyquist frequency (see :func:`warn_if_ringing`)."""


def filter_poles(model: AugmentedModel, steady: SteadyState) -> np.ndarray:
    """Poles of the steady-state filter: eigenvalues of :math:`(\\mathbf I - \\mathbf K_\\infty\\mathbf G^a)\\mathbf A^a`.

    The filtered estimate obeys :math:`\\hat{\\mathbf x}_{k|k} = (\\mathbf I -
    \\mathbf K\\mathbf G^a)\\mathbf A^a\\hat{\\mathbf x}_{k-1|k-1} + \\mathbf
    K\\mathbf y_k`; a pole of modulus r decays by 1/e in :math:`-1/\\ln r`
    samples and oscillates at :math:`\\arg(z)/(2\\pi\\,\\Delta t)` Hz.

    Parameters
    ----------
    model : AugmentedModel
        Augmented system and covariances.
    steady : SteadyState
        From :func:`steady_state`.

    Returns
    -------
    ndarray, shape (n_augmented,), complex
    """
    n = model.n_augmented
    return np.linalg.eigvals((np.eye(n) - steady.gain @ model.G) @ model.A)


def warn_if_ringing(model: AugmentedModel, steady: SteadyState, *, radius: float = RINGING_RADIUS,
                    stacklevel: int = 2) -> np.ndarray:
    """Warn if the filter has a slowly decaying pole near z = -1 (ringing at the Nyquist frequency).

    Tustin discretisation maps the continuous model's zeros at infinity to
    z = -1 (an accelerometer on the sprung mass, relative degree 1, gives
    one): an input oscillating at f_s/2 then leaves no trace in the
    outputs. The larger Q_lambda is relative to Q_y, the closer the filter
    moves a pole to that zero, and the input estimate then carries a slowly
    decaying oscillation at f_s/2 that the data cannot correct. A :class:`RingingWarning` is issued for any pole with modulus
    at least ``radius`` and argument within 10 % of pi.

    Parameters
    ----------
    model : AugmentedModel
        Augmented system and covariances.
    steady : SteadyState
        From :func:`steady_state`.
    radius : float
        Pole modulus from which to warn; default :data:`RINGING_RADIUS`
        (decay over more than 200 samples).
    stacklevel : int
        Passed to :func:`warnings.warn` (the caller to blame).

    Returns
    -------
    ndarray
        The poles that triggered the warning (empty if none).
    """
    poles = filter_poles(model, steady)
    near = poles[(np.abs(poles) >= radius) & (np.abs(np.angle(poles)) >= 0.9 * np.pi)]
    if near.size:
        pole = near[np.argmax(np.abs(near))]
        decay = -1.0 / np.log(min(abs(pole), 1.0 - 1e-16))
        where = f" (f_s/2 = {0.5 / model.dt:.4g} Hz)" if model.dt else ""
        warnings.warn(
            f"the filter has a pole at z = {pole.real:.5g} near -1: the input estimate will ring at "
            f"the Nyquist frequency{where}, decaying over {decay:.0f} samples, because the model "
            f"cannot see inputs there (transmission zero at z = -1); lower input_variance relative "
            f"to measurement_variance, or use discretization 'zoh' (its input is the value held over "
            f"each sample interval, half a sample after the sample instant)", RingingWarning, stacklevel=stacklevel)
    return near
