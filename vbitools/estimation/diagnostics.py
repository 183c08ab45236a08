"""Warnings about estimates that ring at the Nyquist frequency.

:func:`warn_if_ringing_estimate` (issued by :func:`vbitools.estimation.estimate`
after every estimator) measures the ringing in the estimate itself: its RMS
near f_s/2 relative to its RMS below, which is the relative error the
ringing adds (:func:`ringing_energy`).  :func:`warn_if_ringing` flags its
usual cause before any estimate: a steady-state filter pole near z = -1.
"""

from __future__ import annotations

import warnings

import numpy as np

from vbitools.estimation.augmented import AugmentedModel
from vbitools.estimation.steady import SteadyState

__all__ = ["RINGING_RADIUS", "RINGING_BAND", "RINGING_LIMIT", "RingingWarning", "filter_poles", "warn_if_ringing",
           "ringing_energy", "warn_if_ringing_estimate"]

#: A steady-state filter pole this close to the unit circle near z = -1 (an
#: oscillation at the Nyquist frequency that decays over more than 200
#: samples) makes :func:`warn_if_ringing` warn.  A pole alone says little
#: about the error: on the paper's noise-free sprung mass a pole at -0.9959
#: comes with 2.4 % error and one at -0.9976 with 16 % (docs/estimation.md);
#: :func:`warn_if_ringing_estimate` judges the estimate instead.
RINGING_RADIUS = 0.995


class RingingWarning(UserWarning):
    """The input estimate oscillates at the Nyquist frequency (see :func:`warn_if_ringing_estimate`)."""


def filter_poles(model: AugmentedModel, steady: SteadyState) -> np.ndarray:
    """Poles of the steady-state filter: eigenvalues of :math:`(\\mathbf I - \\mathbf K_\\infty\\mathbf C^a)\\mathbf A^a`.

    The filtered estimate obeys :math:`\\hat{\\mathbf x}_{k|k} = (\\mathbf I -
    \\mathbf K\\mathbf C^a)\\mathbf A^a\\hat{\\mathbf x}_{k-1|k-1} + \\mathbf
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
    return np.linalg.eigvals((np.eye(n) - steady.gain @ model.C) @ model.A)


def warn_if_ringing(model: AugmentedModel, steady: SteadyState, *, radius: float = RINGING_RADIUS,
                    stacklevel: int = 2) -> np.ndarray:
    """Warn if the filter has a slowly decaying pole near z = -1 (ringing at the Nyquist frequency).

    Tustin discretisation maps the continuous model's zeros at infinity to
    z = -1 (an accelerometer on the sprung mass, relative degree 1, gives
    one): an input oscillating at f_s/2 then leaves no trace in the
    outputs. The larger Q_u is relative to R, the closer the filter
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


#: Lower edge of the band counted as Nyquist-rate ringing, as a fraction of the sampling rate (f_s/2 = 0.5).
RINGING_BAND = 0.45
#: RMS of the estimate in the ringing band, relative to its RMS below it, above which :func:`warn_if_ringing_estimate`
#: warns: the oscillation alone then adds this much relative RMS error (the project's accuracy target is 3 %).
RINGING_LIMIT = 0.03


def ringing_energy(result, *, skip_time: float = 1.0, band: float = RINGING_BAND) -> np.ndarray:
    """RMS of each input estimate's excess in the Nyquist-rate band over its RMS below that band.

    .. math::

        \\rho_i = \\sqrt{\\frac{\\max\\big(0,\\ \\sum_{b f_s \\le f \\le f_s/2} |\\hat U_i(f)|^2
                   - \\sum_{(2b - 1/2) f_s \\le f < b f_s} |\\hat U_i(f)|^2\\big)}
                   {\\sum_{f < b f_s} |\\hat U_i(f)|^2}}

    with :math:`\\hat U_i` the discrete Fourier transform of the estimate
    after ``skip_time`` (mean removed, one-sided power) and b = ``band``:
    the power near f_s/2 in excess of the neighbouring band of the same
    width, so that broadband content (an input that is white up to f_s/2)
    does not count.  A contact acceleration that the sampling resolves has
    next to nothing there (the paper's crossings: 0.1-0.4 %); an
    oscillation at f_s/2 that the measurements cannot see shows up in
    full, and since the actual input has no such content,
    :math:`\\rho_i` is the relative RMS error it adds.

    Parameters
    ----------
    result : EstimationResult
        The estimate.
    skip_time : float
        Start-up transient left out, s (none when the record is shorter than twice this).
    band : float
        Lower edge of the band, fraction of the sampling rate.

    Returns
    -------
    ndarray, shape (n_inputs,)
        -, NaN where the estimate is missing or constant.
    """
    time = np.asarray(result.time, dtype=float)
    start = 0
    if time.size and time[-1] - time[0] >= 2.0 * float(skip_time):
        start = int(np.searchsorted(time, time[0] + float(skip_time)))
    estimate = np.asarray(result.input_estimate, dtype=float)[start:]
    ratios = np.full(estimate.shape[1], np.nan)
    if estimate.shape[0] < 8:
        return ratios
    frequency = np.fft.rfftfreq(estimate.shape[0])                     # cycles per sample
    weight = np.where((frequency > 0) & (frequency < 0.5), 2.0, 1.0)   # one-sided spectrum: both signs but 0, f_s/2
    for i in range(estimate.shape[1]):
        values = estimate[:, i]
        if not np.all(np.isfinite(values)):
            continue
        power = weight * np.abs(np.fft.rfft(values - values.mean())) ** 2
        below = power[frequency < band].sum()
        # excess over the neighbouring band of the same width: broadband content (a white input) is not ringing
        excess = power[frequency >= band].sum() - power[(frequency >= 2 * band - 0.5) & (frequency < band)].sum()
        if below > 0:
            ratios[i] = np.sqrt(max(excess, 0.0) / below)
    return ratios


def warn_if_ringing_estimate(result, *, limit: float = RINGING_LIMIT, skip_time: float = 1.0,
                             stacklevel: int = 2) -> np.ndarray:
    """Warn (:class:`RingingWarning`) if an input estimate rings at the Nyquist rate enough to cost accuracy.

    The figure is :func:`ringing_energy`: the estimate's RMS above
    :data:`RINGING_BAND` times the sampling rate over its RMS below.  Above
    ``limit`` the oscillation adds more than that relative RMS error.
    The usual cause: the Tustin model's transmission zero at z = -1 hides
    inputs at f_s/2 from the measurements, and a large input variance
    relative to the measurement variance moves a filter pole next to it
    (:func:`filter_poles`, :func:`warn_if_ringing`).

    Parameters
    ----------
    result : EstimationResult
        The estimate.
    limit : float
        Ringing RMS over signal RMS from which to warn, - (default :data:`RINGING_LIMIT`).
    skip_time : float
        Start-up transient left out, s.
    stacklevel : int
        Passed to :func:`warnings.warn`.

    Returns
    -------
    ndarray, shape (n_inputs,)
        The ratios (see :func:`ringing_energy`).
    """
    ratios = ringing_energy(result, skip_time=skip_time)
    flagged = [i for i, value in enumerate(ratios) if np.isfinite(value) and value > limit]
    if flagged:
        worst = max(flagged, key=lambda i: ratios[i])
        dt = float(result.time[1] - result.time[0]) if result.time.size > 1 else 0.0
        where = f" (f_s/2 = {0.5 / dt:.4g} Hz)" if dt > 0 else ""
        warnings.warn(
            f"the {result.input_names[worst]} estimate rings at the Nyquist rate{where}: its RMS above "
            f"{RINGING_BAND:g} f_s is {100 * ratios[worst]:.3g} % of its RMS below (limit {100 * limit:g} %), an error "
            f"the actual input cannot have; the model cannot see inputs at f_s/2 (Tustin's transmission zero at "
            f"z = -1): lower input_variance relative to measurement_variance, or use discretization 'zoh' or "
            f"'foh'", RingingWarning, stacklevel=stacklevel)
    return ratios
