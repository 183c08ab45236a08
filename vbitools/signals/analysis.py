"""Analysis of contact-point responses: errors, residual response, spectra, frequencies.

Everything here works on plain numpy arrays: a 1-D ``time`` vector in s and
time histories shaped ``(n_time, n_channels)`` (a 1-D signal is treated as
one channel and returned 1-D).  The module is pure numpy/scipy; it imports no
plotting library.

Contents
--------
* error metrics: :func:`relative_rms_error`, :func:`correlation`,
  :func:`time_window_mask`;
* the residual contact-point response of a multi-axle vehicle (rear wheel
  minus front wheel at the same road position): :func:`residual_response`,
  with the band-limited time shift :func:`delay_signal`;
* spectra: :func:`amplitude_spectrum`, :func:`power_spectral_density`,
  :func:`lowpass`;
* bridge-frequency identification: :func:`identify_frequencies`,
  :func:`match_frequencies`;
* :func:`residual_metrics`, a JSON-friendly summary of an estimated versus an
  "actual" residual;
* the moving-observer identification of :mod:`vbitools.identification.moving_observer`,
  importable from here: :func:`identify_bridge_frequencies` (one pass),
  :func:`combine_identifications` (several passes),
  :func:`fit_moving_observer_modes` (the fit itself) and
  :func:`estimated_axle_forces`.

References
----------
.. [1] Y. B. Yang, B. Zhang, Y. Qian, Y. Wu, "Contact-point response for
   modal identification of bridges by a moving test vehicle", International
   Journal of Structural Stability and Dynamics 18(5) (2018) 1850073; and
   the residual-response papers of Yang et al. (the method paper's refs.
   [20-22]).
.. [2] N. Jin et al., subspace identification of bridge frequencies from
   residual contact-point responses (the method paper's refs. [17-19]).
.. [3] The method paper, "A generalized contact point response estimation
   via on-board sensing", Section 4.2 and Figs. 4-6.
.. [4] E. Jacobsen, P. Kootsookos, "Fast, accurate frequency estimators",
   IEEE Signal Processing Magazine 24(3) (2007) 123-125.
.. [5] T. I. Laakso, V. Valimaki, M. Karjalainen, U. K. Laine, "Splitting the
   unit delay: tools for fractional delay filter design", IEEE Signal
   Processing Magazine 13(1) (1996) 30-60.
.. [6] T. Grandke, "Interpolation algorithms for discrete Fourier transforms
   of weighted signals", IEEE Trans. Instrumentation and Measurement 32(2)
   (1983) 350-355.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from scipy import fft as _scipy_fft, signal as _signal, special as _special

from vbitools._validation import check_choice, check_finite, check_nonnegative, check_positive
from vbitools.errors import ParameterError

__all__ = [
    "SHIFT_METHODS",
    "PEAK_INTERPOLATIONS",
    "relative_rms_error",
    "correlation",
    "time_window_mask",
    "delay_signal",
    "residual_response",
    "amplitude_spectrum",
    "power_spectral_density",
    "lowpass",
    "identify_frequencies",
    "match_frequencies",
    "residual_metrics",
    "time_vector",
    "uniform_step",
]


#: Interpolation used by :func:`delay_signal` / :func:`residual_response`
#: for a delay that is not a whole number of samples.
SHIFT_METHODS = ("sinc", "fft", "cubic", "linear")

#: Peak-bin interpolation used by :func:`identify_frequencies`.
PEAK_INTERPOLATIONS = ("jacobsen", "parabolic", "none")

ShiftMethod = Literal["sinc", "fft", "cubic", "linear"]
PeakInterpolation = Literal["jacobsen", "parabolic", "none"]

# Relative tolerance on the sampling interval for a grid to count as uniform.
_UNIFORM_RTOL = 1e-6
# A delay within this many samples of an integer is treated as an integer shift.
_INTEGER_SHIFT_TOL = 1e-9


# ---------------------------------------------------------------------------
# Error metrics
# ---------------------------------------------------------------------------


def relative_rms_error(estimate, actual, *, axis: int = 0) -> np.ndarray | float:
    r"""Relative RMS (2-norm) error of an estimate, per channel.

    .. math::

        \varepsilon_j = \frac{\lVert \hat a_j - a_j \rVert_2}{\lVert a_j \rVert_2}

    Parameters
    ----------
    estimate : array_like
        Estimated time history, any unit (same as ``actual``), e.g. m/s².
    actual : array_like
        Reference ("actual") time history, same shape and unit as ``estimate``.
    axis : int
        Axis along which the norms are taken (the time axis, default 0).

    Returns
    -------
    float or ndarray
        Dimensionless relative error per channel (a float for 1-D input).
        A channel whose reference is identically zero gives ``nan``.

    References
    ----------
    .. [1] The method paper, Section 4 (comparisons of "actual" and estimated
       contact-point accelerations).
    """
    estimate_array, actual_array = _same_shape("estimate", estimate, "actual", actual)
    error_norm = np.linalg.norm(estimate_array - actual_array, axis=axis)
    actual_norm = np.linalg.norm(actual_array, axis=axis)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(actual_norm > 0.0, error_norm / np.where(actual_norm > 0.0, actual_norm, 1.0), np.nan)
    return float(ratio) if np.ndim(ratio) == 0 else ratio


def correlation(a, b, *, axis: int = 0) -> np.ndarray | float:
    r"""Pearson correlation coefficient of two time histories, per channel.

    .. math::

        \rho_j = \frac{\sum_k (a_{kj} - \bar a_j)(b_{kj} - \bar b_j)}
                      {\sqrt{\sum_k (a_{kj} - \bar a_j)^2 \sum_k (b_{kj} - \bar b_j)^2}}

    Parameters
    ----------
    a, b : array_like
        Time histories of the same shape (any unit).
    axis : int
        Time axis (default 0).

    Returns
    -------
    float or ndarray
        Correlation in [-1, 1] per channel (a float for 1-D input); ``nan``
        for a channel that is constant in either signal.

    References
    ----------
    .. [1] K. Pearson, "Notes on regression and inheritance in the case of two
       parents", Proc. Royal Society of London 58 (1895) 240-242.
    """
    a_array, b_array = _same_shape("a", a, "b", b)
    if a_array.shape[axis] < 2:
        raise ParameterError(f"a must have at least 2 samples along axis {axis}, got {a_array.shape[axis]}")
    a_centred = a_array - a_array.mean(axis=axis, keepdims=True)
    b_centred = b_array - b_array.mean(axis=axis, keepdims=True)
    numerator = np.sum(a_centred * b_centred, axis=axis)
    denominator = np.sqrt(np.sum(a_centred**2, axis=axis) * np.sum(b_centred**2, axis=axis))
    with np.errstate(divide="ignore", invalid="ignore"):
        rho = np.where(denominator > 0.0, numerator / np.where(denominator > 0.0, denominator, 1.0), np.nan)
    rho = np.clip(rho, -1.0, 1.0)
    return float(rho) if np.ndim(rho) == 0 else rho


def time_window_mask(time, start: float | None = None, stop: float | None = None) -> np.ndarray:
    r"""Boolean mask of the samples with ``start <= time <= stop``.

    Parameters
    ----------
    time : array_like
        1-D time vector, s.
    start : float, optional
        Start of the window, s (default: no lower bound).
    stop : float, optional
        End of the window, s (default: no upper bound).

    Returns
    -------
    ndarray of bool
        Same length as ``time``.

    Notes
    -----
    The window is closed, :math:`t_\mathrm{start} \le t \le t_\mathrm{stop}`.

    References
    ----------
    .. [1] The method paper, Section 4.2 (errors concentrate where the wheels
       enter and leave the bridge, so metrics are taken over windows).
    """
    time_array = time_vector(time, minimum_length=1)
    lower = -np.inf if start is None else check_finite("start", start, "s")
    upper = np.inf if stop is None else check_finite("stop", stop, "s")
    if lower > upper:
        raise ParameterError(f"stop must not be before start ({lower!r} s), got {upper!r} s")
    return (time_array >= lower) & (time_array <= upper)


# ---------------------------------------------------------------------------
# Residual contact-point response
# ---------------------------------------------------------------------------


def delay_signal(
    time,
    signal,
    delay: float,
    *,
    method: ShiftMethod = "sinc",
    half_width: int = 64,
    kaiser_beta: float = 18.0,
) -> np.ndarray:
    r"""Delay a uniformly sampled signal by ``delay`` seconds.

    Returns :math:`y(t_k) = x(t_k - \Delta t)` on the same grid.  A delay that
    is a whole number of samples (to 1e-9 of a sample) is an exact index
    shift; otherwise ``x`` is interpolated with ``method``:

    ``"sinc"`` (default)
        Kaiser-windowed sinc fractional-delay filter with ``2 * half_width``
        taps [1]_:

        .. math::

            y_k = \sum_{m=-M+1}^{M} x_{k-K-m}\,
                  \operatorname{sinc}(m - d)\, w_\mathrm{K}(m - d),
            \qquad \Delta t = (K + d)\,\Delta t_s,\ 0 < d < 1,

        with the Kaiser window :math:`w_\mathrm{K}(u) = I_0(\beta\sqrt{1 -
        (u/M)^2}) / I_0(\beta)`.  With the defaults M = 64, β = 18 the
        filter's complex gain differs from :math:`e^{-2\pi i f \Delta t}` by
        less than 5e-9 up to 0.45 of the sampling rate (1e-9 up to 0.3).  It
        is local: the first and last M samples use an odd-symmetric extension
        of the record and carry a larger (edge) error.
    ``"fft"``
        Phase shift :math:`X(f)\,e^{-2\pi i f \Delta t}` of the whole record
        after odd-symmetric extension at both ends, tapered to zero so the
        periodic continuation has no jump.  About 1e-8 relative error in the
        interior on a roughness signal; global, so costlier and edge errors
        spread further than with "sinc".
    ``"cubic"``
        Not-a-knot cubic spline (fourth order).
    ``"linear"``
        Linear interpolation (second order).  Kept for comparison only: with
        a roughness-dominated contact acceleration its error is of the order
        of the residual response itself (see ``docs/analysis.md``).

    Samples that need values before ``time[0]`` are ``nan``.

    Parameters
    ----------
    time : array_like
        Uniform 1-D time vector, s.
    signal : array_like
        Time history ``(n_time,)`` or ``(n_time, n_channels)``, any unit.
    delay : float
        Delay :math:`\Delta t \ge 0`, s.
    method : {"sinc", "fft", "cubic", "linear"}
        Interpolation for a fractional delay.
    half_width : int
        Half length M of the windowed-sinc filter, samples (method "sinc").
    kaiser_beta : float
        Kaiser window shape β (method "sinc"); larger β lowers the passband
        error but narrows the band, which is about 0.5 - sqrt(β² + π²) /
        (2πM) of the sampling rate.

    Returns
    -------
    ndarray
        Delayed signal, same shape as ``signal``.

    References
    ----------
    .. [1] T. I. Laakso, V. Valimaki, M. Karjalainen, U. K. Laine, "Splitting
       the unit delay", IEEE Signal Processing Magazine 13(1) (1996) 30-60.
    """
    time_array = time_vector(time, minimum_length=2)
    step = uniform_step(time_array)
    values, was_1d = _signal_matrix(signal, time_array.size)
    delay_value = check_nonnegative("delay", delay, "s")
    check_choice("method", method, SHIFT_METHODS)
    if isinstance(half_width, bool) or not isinstance(half_width, (int, np.integer)) or half_width < 2:
        raise ParameterError(f"half_width must be an integer >= 2, got {half_width!r} samples")
    beta = check_positive("kaiser_beta", kaiser_beta, "")

    n_time = time_array.size
    samples = delay_value / step
    whole = round(samples)
    delayed = np.full_like(values, np.nan)
    if abs(samples - whole) <= _INTEGER_SHIFT_TOL * max(1.0, samples):
        if whole < n_time:
            delayed[whole:] = values[: n_time - whole]
        return delayed[:, 0] if was_1d else delayed

    if method == "linear":
        for channel in range(values.shape[1]):
            delayed[:, channel] = np.interp(time_array - delay_value, time_array, values[:, channel],
                                            left=np.nan)
    elif method == "cubic":
        from scipy.interpolate import CubicSpline

        spline = CubicSpline(time_array, values, axis=0)
        shifted_time = time_array - delay_value
        inside = shifted_time >= time_array[0]
        delayed[inside] = spline(shifted_time[inside])
    elif method == "fft":
        delayed = _fft_delay(values, samples)
    else:
        delayed = _sinc_delay(values, samples, half_width, beta)
    # x(t - delay) is undefined before the record starts.
    first_defined = int(math.ceil(samples - _INTEGER_SHIFT_TOL))
    delayed[: min(first_defined, n_time)] = np.nan
    return delayed[:, 0] if was_1d else delayed


def residual_response(
    time,
    contact_acceleration,
    *,
    speed: float,
    axle_spacing: float,
    rear: int = 1,
    front: int = 0,
    method: ShiftMethod = "sinc",
) -> tuple[np.ndarray, np.ndarray]:
    r"""Residual contact-point response: rear wheel minus front wheel at the same place.

    The rear wheel passes a road position :math:`\Delta t = s / v` after the
    front wheel (axle spacing :math:`s`, speed :math:`v`), so

    .. math::

        \Delta\ddot u(t) = \ddot u_{cp,\mathrm{rear}}(t)
                         - \ddot u_{cp,\mathrm{front}}(t - \Delta t),
        \qquad t \ge t_0 + \Delta t .

    The road-roughness term :math:`v^2 r''(x)` is common to both wheels at
    the same position and cancels; what is left is the difference of the
    bridge's response seen by the two wheels, which carries the bridge
    frequencies free of roughness and vehicle frequencies (paper §4.2,
    Fig. 6).

    The front-wheel history is delayed with :func:`delay_signal`; a delay
    that is not a whole number of samples is interpolated with ``method``
    (default band-limited windowed sinc, see ``docs/analysis.md`` for why
    linear interpolation is not good enough).

    Parameters
    ----------
    time : array_like
        Uniform 1-D time vector, s.
    contact_acceleration : array_like
        Contact-point accelerations ``(n_time, n_axles)``, m/s²; axle 0 is
        the front axle.
    speed : float
        Constant vehicle speed v > 0, m/s.
    axle_spacing : float
        Distance s > 0 between the front and rear axles used, m.
    rear, front : int
        Column indices of the rear and front wheels (default 1 and 0).
    method : {"sinc", "fft", "cubic", "linear"}
        Fractional-delay interpolation.

    Returns
    -------
    time : ndarray
        The samples with :math:`t \ge t_0 + \Delta t`, s.
    residual : ndarray
        Residual acceleration at those samples, m/s².

    References
    ----------
    .. [1] Y. B. Yang, B. Zhang, Y. Qian, Y. Wu, "Contact-point response for
       modal identification of bridges by a moving test vehicle", Int. J.
       Structural Stability and Dynamics 18(5) (2018) 1850073.
    .. [2] The method paper, Section 4.2 and Fig. 6; residual responses after
       Jin et al. and Yang et al. (its refs. [17-22]).
    """
    time_array = time_vector(time, minimum_length=2)
    speed_value = check_positive("speed", speed, "m/s")
    spacing_value = check_positive("axle_spacing", axle_spacing, "m")
    values = np.asarray(contact_acceleration, dtype=float)
    if values.ndim != 2:
        raise ParameterError(
            f"contact_acceleration must be 2-D (n_time, n_axles), got shape {values.shape} m/s^2"
        )
    if values.shape[0] != time_array.size:
        raise ParameterError(
            f"contact_acceleration must have {time_array.size} rows (len(time)), got {values.shape[0]}"
        )
    n_axles = values.shape[1]
    rear_index = _channel_index("rear", rear, n_axles)
    front_index = _channel_index("front", front, n_axles)
    if rear_index == front_index:
        raise ParameterError(f"rear must differ from front ({front_index}), got {rear_index}")
    if not np.all(np.isfinite(values[:, [front_index, rear_index]])):
        raise ParameterError("contact_acceleration must be finite in the front and rear columns (m/s^2)")

    delay = spacing_value / speed_value
    step = uniform_step(time_array)
    if delay >= time_array[-1] - time_array[0] + step * _INTEGER_SHIFT_TOL:
        raise ParameterError(
            f"axle_spacing / speed = {delay!r} s must be shorter than the record "
            f"({time_array[-1] - time_array[0]!r} s); axle_spacing={spacing_value!r} m, speed={speed_value!r} m/s"
        )
    delayed_front = delay_signal(time_array, values[:, front_index], delay, method=method)
    keep = time_array >= time_array[0] + delay - step * _INTEGER_SHIFT_TOL
    keep &= np.isfinite(delayed_front)
    residual = values[keep, rear_index] - delayed_front[keep]
    return time_array[keep].copy(), residual


# ---------------------------------------------------------------------------
# Spectra and filtering
# ---------------------------------------------------------------------------


def amplitude_spectrum(
    time,
    signal,
    *,
    window: str | None = "hann",
    detrend: bool | Literal["constant", "linear"] = True,
    n_fft: int | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    r"""Single-sided Fourier amplitude spectrum, corrected for the window.

    .. math::

        A(f_k) = \frac{c_k\,\lvert X_k \rvert}{\sum_n w_n},\qquad
        X_k = \sum_{n=0}^{N-1} w_n\, x_n\, e^{-2\pi i k n / N_\mathrm{fft}},\qquad
        f_k = \frac{k}{N_\mathrm{fft}\,\Delta t},

    with :math:`c_k = 2` except at 0 Hz and the Nyquist frequency
    (:math:`c_k = 1`).  A sinusoid :math:`A_0\sin(2\pi f_0 t)` with
    :math:`f_0` on a bin gives :math:`A(f_0) = A_0` for any window (the
    coherent-gain correction); off bin, the peak is lower (scalloping) and
    :func:`identify_frequencies` interpolates it.

    Parameters
    ----------
    time : array_like
        Uniform 1-D time vector, s.
    signal : array_like
        ``(n_time,)`` or ``(n_time, n_channels)``, any unit (e.g. m/s²).
    window : str or None
        Window name for :func:`scipy.signal.get_window` (periodic form);
        ``None`` or ``"boxcar"`` for none.  Default ``"hann"``.
    detrend : bool or {"constant", "linear"}
        ``True`` (default) or ``"constant"`` removes the mean before the
        window, ``"linear"`` a least-squares line, ``False`` nothing.
    n_fft : int, optional
        FFT length >= n_time (zero padding interpolates the spectrum; it does
        not improve the resolution 1/(N Δt)).

    Returns
    -------
    frequency : ndarray
        ``(n_fft // 2 + 1,)``, Hz.
    amplitude : ndarray
        ``(n_freq,)`` or ``(n_freq, n_channels)``, unit of ``signal``.

    References
    ----------
    .. [1] F. J. Harris, "On the use of windows for harmonic analysis with the
       discrete Fourier transform", Proc. IEEE 66(1) (1978) 51-83.
    """
    frequency, spectrum, weight_sum, was_1d, n_fft_used = _windowed_fft(time, signal, window=window,
                                                                        detrend=detrend, n_fft=n_fft)
    amplitude = np.abs(spectrum) / weight_sum
    amplitude[1:] *= 2.0
    if n_fft_used % 2 == 0:
        amplitude[-1] /= 2.0  # the Nyquist bin (even n_fft only) is not doubled
    return frequency, (amplitude[:, 0] if was_1d else amplitude)


def power_spectral_density(
    time,
    signal,
    *,
    segment_duration: float | None = None,
    window: str = "hann",
    overlap: float = 0.5,
    detrend: Literal["constant", "linear", False] = "constant",
) -> tuple[np.ndarray, np.ndarray]:
    r"""One-sided power spectral density by Welch's method.

    .. math::

        \int_0^{f_s/2} S(f)\,df \approx \operatorname{var}(x)

    Parameters
    ----------
    time : array_like
        Uniform 1-D time vector, s.
    signal : array_like
        ``(n_time,)`` or ``(n_time, n_channels)``, unit U (e.g. m/s²).
    segment_duration : float, optional
        Length of each Welch segment, s (default: the whole record, a
        single modified periodogram).
    window : str
        Window name for :func:`scipy.signal.get_window` (default "hann").
    overlap : float
        Fraction of a segment shared with the next, in [0, 1).
    detrend : {"constant", "linear", False}
        Detrending of each segment.

    Returns
    -------
    frequency : ndarray
        Hz.
    psd : ndarray
        ``(n_freq,)`` or ``(n_freq, n_channels)``, U²/Hz.

    References
    ----------
    .. [1] P. D. Welch, "The use of fast Fourier transform for the estimation
       of power spectra", IEEE Trans. Audio Electroacoustics 15(2) (1967)
       70-73.
    """
    time_array = time_vector(time, minimum_length=2)
    step = uniform_step(time_array)
    values, was_1d = _signal_matrix(signal, time_array.size)
    if segment_duration is None:
        segment_samples = time_array.size
    else:
        duration = check_positive("segment_duration", segment_duration, "s")
        segment_samples = int(round(duration / step))
        if not 2 <= segment_samples <= time_array.size:
            raise ParameterError(
                f"segment_duration must span 2 to {time_array.size} samples "
                f"(<= {time_array[-1] - time_array[0] + step!r} s), got {duration!r} s"
            )
    overlap_value = check_finite("overlap", overlap, "")
    if not 0.0 <= overlap_value < 1.0:
        raise ParameterError(f"overlap must lie in [0, 1) (fraction of a segment), got {overlap!r}")
    if detrend is not False:
        check_choice("detrend", detrend, ("constant", "linear"))
    frequency, psd = _signal.welch(
        values,
        fs=1.0 / step,
        window=window,
        nperseg=segment_samples,
        noverlap=int(overlap_value * segment_samples),
        detrend=detrend,
        scaling="density",
        axis=0,
    )
    return frequency, (psd[:, 0] if was_1d else psd)


def lowpass(time, signal, cutoff: float, *, order: int = 4) -> np.ndarray:
    r"""Zero-phase Butterworth low-pass filter (forward-backward).

    A digital Butterworth filter of order N (bilinear transform with
    pre-warping, second-order sections) is run forward and backward, so the
    phase is zero and the gain is squared:

    .. math::

        \lvert H(f) \rvert^2 = \frac{1}{1 + \left(\dfrac{\tan(\pi f/f_s)}
                                              {\tan(\pi f_c/f_s)}\right)^{2N}}
        \;\approx\; \frac{1}{1 + (f/f_c)^{2N}} \quad (f \ll f_s).

    Parameters
    ----------
    time : array_like
        Uniform 1-D time vector, s.
    signal : array_like
        ``(n_time,)`` or ``(n_time, n_channels)``, any unit.
    cutoff : float
        -3 dB frequency :math:`f_c` of one pass (so -6 dB after both), Hz;
        0 < cutoff < Nyquist = 1 / (2 Δt).
    order : int
        Butterworth order N per pass (default 4).

    Returns
    -------
    ndarray
        Filtered signal, same shape as ``signal``.

    References
    ----------
    .. [1] S. Butterworth, "On the theory of filter amplifiers", Wireless
       Engineer 7 (1930) 536-541.
    .. [2] F. Gustafsson, "Determining the initial states in forward-backward
       filtering", IEEE Trans. Signal Processing 44(4) (1996) 988-992
       (:func:`scipy.signal.sosfiltfilt`).
    """
    time_array = time_vector(time, minimum_length=2)
    step = uniform_step(time_array)
    values, was_1d = _signal_matrix(signal, time_array.size)
    nyquist = 0.5 / step
    cutoff_value = check_positive("cutoff", cutoff, "Hz")
    if cutoff_value >= nyquist:
        raise ParameterError(f"cutoff must be below the Nyquist frequency {nyquist!r} Hz, got {cutoff!r} Hz")
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 1:
        raise ParameterError(f"order must be a positive integer, got {order!r}")
    sos = _signal.butter(int(order), cutoff_value, btype="lowpass", fs=1.0 / step, output="sos")
    padlen = min(3 * (2 * sos.shape[0] + 1), time_array.size - 1)
    filtered = _signal.sosfiltfilt(sos, values, axis=0, padlen=padlen)
    return filtered[:, 0] if was_1d else filtered


# ---------------------------------------------------------------------------
# Frequency identification
# ---------------------------------------------------------------------------


def identify_frequencies(
    time,
    signal,
    *,
    count: int = 3,
    fmin: float = 0.5,
    fmax: float | None = None,
    prominence: float = 0.05,
    window: str | None = "hann",
    interpolation: PeakInterpolation = "jacobsen",
    n_fft: int | None = None,
) -> np.ndarray:
    r"""Peak frequencies of a signal's amplitude spectrum, interpolated between bins.

    The ``count`` largest local maxima of :func:`amplitude_spectrum` in
    ``[fmin, fmax]`` whose prominence exceeds ``prominence`` times the
    largest amplitude in the band are kept; each peak bin k is refined by a
    fractional offset δ from its neighbours :math:`X_{k-1}, X_k, X_{k+1}`:

    ``"jacobsen"`` (default)
        For the Hann window, the three-bin magnitude estimator that is exact
        for one tone in the large-N limit [2]_, [3]_:

        .. math::

            \delta = \frac{2(\lvert X_{k+1}\rvert - \lvert X_{k-1}\rvert)}
                          {\lvert X_{k-1}\rvert + 2\lvert X_k\rvert + \lvert X_{k+1}\rvert};

        for the rectangular window Jacobsen's complex estimator [1]_
        :math:`\delta = -\operatorname{Re}\{(X_{k+1} - X_{k-1}) /
        (2X_k - X_{k-1} - X_{k+1})\}`.  Other windows fall back to
        ``"parabolic"``.
    ``"parabolic"``
        Vertex of the parabola through the three magnitudes,
        :math:`\delta = \tfrac12 (\lvert X_{k-1}\rvert - \lvert X_{k+1}\rvert)
        / (\lvert X_{k-1}\rvert - 2\lvert X_k\rvert + \lvert X_{k+1}\rvert)`;
        biased by up to about 0.06 bin for the Hann window.
    ``"none"``
        The bin frequency.

    The frequency is :math:`(k + \delta) / (N_\mathrm{fft}\Delta t)`.

    Parameters
    ----------
    time : array_like
        Uniform 1-D time vector, s.
    signal : array_like
        1-D signal ``(n_time,)`` (or ``(n_time, 1)``), any unit.
    count : int
        Maximum number of peaks returned.
    fmin : float
        Lowest frequency searched, Hz (default 0.5 Hz, above the quasi-static
        content of a crossing).
    fmax : float, optional
        Highest frequency searched, Hz (default Nyquist).
    prominence : float
        Minimum peak prominence as a fraction of the largest amplitude in the
        band, in [0, 1).
    window : str or None
        Window for the spectrum (default "hann").
    interpolation : {"jacobsen", "parabolic", "none"}
        Peak-bin interpolation.
    n_fft : int, optional
        FFT length (zero padding); the estimators above assume ``n_fft =
        n_time``, "parabolic" is still usable with padding.

    Returns
    -------
    ndarray
        Up to ``count`` frequencies, Hz, ascending.

    References
    ----------
    .. [1] E. Jacobsen, P. Kootsookos, "Fast, accurate frequency estimators",
       IEEE Signal Processing Magazine 24(3) (2007) 123-125.
    .. [2] T. Grandke, "Interpolation algorithms for discrete Fourier
       transforms of weighted signals", IEEE Trans. Instrum. Meas. 32(2)
       (1983) 350-355.
    .. [3] Derivation in ``docs/analysis.md``.
    """
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 1:
        raise ParameterError(f"count must be a positive integer, got {count!r}")
    check_choice("interpolation", interpolation, PEAK_INTERPOLATIONS)
    prominence_value = check_finite("prominence", prominence, "")
    if not 0.0 <= prominence_value < 1.0:
        raise ParameterError(f"prominence must lie in [0, 1) (fraction of the largest amplitude), got {prominence!r}")
    time_array = time_vector(time, minimum_length=4)
    step = uniform_step(time_array)
    values, _ = _signal_matrix(signal, time_array.size)
    if values.shape[1] != 1:
        raise ParameterError(f"signal must be a single channel, got shape {np.shape(signal)}")
    nyquist = 0.5 / step
    fmin_value = check_nonnegative("fmin", fmin, "Hz")
    fmax_value = nyquist if fmax is None else check_positive("fmax", fmax, "Hz")
    if fmax_value <= fmin_value:
        raise ParameterError(f"fmax must exceed fmin ({fmin_value!r} Hz), got {fmax_value!r} Hz")

    frequency, spectrum, weight_sum, _, _ = _windowed_fft(time_array, values, window=window, detrend=True,
                                                          n_fft=n_fft)
    spectrum = spectrum[:, 0]
    magnitude = np.abs(spectrum) / weight_sum
    band = np.flatnonzero((frequency >= fmin_value) & (frequency <= fmax_value))
    if band.size < 3:
        return np.empty(0)
    # Pad with zeros so a maximum at the band edge can still count as a peak only
    # if it is a true local maximum of the full spectrum.
    low, high = band[0], band[-1]
    search = magnitude[max(low - 1, 0): high + 2]
    offset = max(low - 1, 0)
    largest = magnitude[low: high + 1].max()
    if largest <= 0.0:
        return np.empty(0)
    peaks, _ = _signal.find_peaks(search, prominence=prominence_value * largest)
    peaks = peaks + offset
    inside = (peaks >= low) & (peaks <= high) & (peaks >= 1) & (peaks <= magnitude.size - 2)
    peaks = peaks[inside]
    if peaks.size == 0:
        return np.empty(0)
    strongest = peaks[np.argsort(magnitude[peaks])[::-1][:count]]

    resolution = frequency[1] - frequency[0]
    window_name = _window_name(window)
    found = []
    for k in strongest:
        delta = _peak_offset(spectrum[k - 1: k + 2], interpolation, window_name)
        found.append((k + delta) * resolution)
    return np.sort(np.asarray(found, dtype=float))


def match_frequencies(identified, reference) -> np.ndarray:
    r"""Relative error of the identified frequency nearest to each reference mode.

    .. math::

        e_n = \frac{\hat f_{m(n)} - f_n}{f_n},\qquad
        m(n) = \arg\min_m \lvert \hat f_m - f_n \rvert

    Parameters
    ----------
    identified : array_like
        Identified frequencies, Hz (any order; may be empty).
    reference : array_like
        Reference (e.g. finite-element) frequencies :math:`f_n > 0`, Hz.

    Returns
    -------
    ndarray
        Signed relative error per reference mode (dimensionless), ``nan``
        where nothing was identified.  Take ``abs`` for a magnitude.

    References
    ----------
    .. [1] The method paper, Section 4.2 (first three bridge modes seen in the
       residual spectrum, Fig. 6).
    """
    identified_array = np.asarray(identified, dtype=float).ravel()
    reference_array = np.asarray(reference, dtype=float).ravel()
    if reference_array.size == 0 or not np.all(np.isfinite(reference_array)) or np.any(reference_array <= 0):
        raise ParameterError(f"reference must be non-empty, finite and positive, got {reference!r} Hz")
    if not np.all(np.isfinite(identified_array)):
        raise ParameterError(f"identified must be finite, got {identified!r} Hz")
    if identified_array.size == 0:
        return np.full(reference_array.shape, np.nan)
    nearest = np.argmin(np.abs(identified_array[None, :] - reference_array[:, None]), axis=1)
    return (identified_array[nearest] - reference_array) / reference_array


# ---------------------------------------------------------------------------
# Summary metrics
# ---------------------------------------------------------------------------


def residual_metrics(
    time,
    estimate,
    actual,
    *,
    start: float | None = None,
    stop: float | None = None,
    cutoff: float | None = None,
    order: int = 4,
) -> dict:
    r"""Correlation and relative RMS error of an estimated residual in a window.

    The whole records are first low-pass filtered (if ``cutoff`` is given,
    with :func:`lowpass`, so the filter's end transients stay outside a window
    placed away from the ends), then cut to ``start <= t <= stop``, then
    compared with :func:`correlation` and :func:`relative_rms_error`.

    Parameters
    ----------
    time : array_like
        Uniform 1-D time vector, s.
    estimate, actual : array_like
        Estimated and "actual" residual, ``(n_time,)`` or ``(n_time,
        n_channels)``, m/s².
    start, stop : float, optional
        Comparison window, s.
    cutoff : float, optional
        Low-pass cutoff, Hz (e.g. 50 Hz, above the bridge modes of interest).
    order : int
        Butterworth order of the low-pass.

    Returns
    -------
    dict
        ``{"correlation", "relative_rms_error", "rms_actual", "rms_error",
        "start", "stop", "cutoff", "samples"}``; values are Python floats
        (lists of floats for several channels), times in s, cutoff in Hz,
        RMS values in the unit of the inputs; ``None`` where not given.

    References
    ----------
    .. [1] The method paper, Section 4.2 and Fig. 6.
    """
    time_array = time_vector(time, minimum_length=2)
    estimate_array, actual_array = _same_shape("estimate", estimate, "actual", actual)
    if estimate_array.shape[0] != time_array.size:
        raise ParameterError(f"estimate must have {time_array.size} samples (len(time)), got {estimate_array.shape[0]}")
    if cutoff is not None:
        estimate_array = lowpass(time_array, estimate_array, cutoff, order=order)
        actual_array = lowpass(time_array, actual_array, cutoff, order=order)
    mask = time_window_mask(time_array, start, stop)
    samples = int(mask.sum())
    if samples < 2:
        raise ParameterError(f"the window [{start!r}, {stop!r}] s holds {samples} sample(s); at least 2 are needed")
    estimate_window = estimate_array[mask]
    actual_window = actual_array[mask]

    def _json(value):
        array = np.asarray(value, dtype=float)
        return float(array) if array.ndim == 0 else [float(item) for item in array]

    return {
        "correlation": _json(correlation(estimate_window, actual_window)),
        "relative_rms_error": _json(relative_rms_error(estimate_window, actual_window)),
        "rms_actual": _json(np.sqrt(np.mean(actual_window**2, axis=0))),
        "rms_error": _json(np.sqrt(np.mean((estimate_window - actual_window) ** 2, axis=0))),
        "start": None if start is None else float(start),
        "stop": None if stop is None else float(stop),
        "cutoff": None if cutoff is None else float(cutoff),
        "samples": samples,
    }


# ---------------------------------------------------------------------------
# Private helpers
# ---------------------------------------------------------------------------


def time_vector(time, *, minimum_length: int) -> np.ndarray:
    """``time`` as a 1-D float array of at least ``minimum_length`` samples.

    Parameters
    ----------
    time : array_like
        Sample times, s.
    minimum_length : int
        Fewest samples accepted.
    """
    try:
        array = np.asarray(time, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"time must be an array of real numbers, got {time!r} s") from None
    if array.ndim != 1:
        raise ParameterError(f"time must be 1-D, got shape {array.shape} (s)")
    if array.size < minimum_length:
        raise ParameterError(f"time must have at least {minimum_length} samples, got {array.size}")
    if not np.all(np.isfinite(array)):
        raise ParameterError("time must be finite (s)")
    if array.size > 1 and np.any(np.diff(array) <= 0.0):
        raise ParameterError("time must be strictly increasing (s)")
    return array


def uniform_step(time_array: np.ndarray) -> float:
    """The sampling step of a uniformly sampled record, s (a ParameterError if it is not uniform).

    Parameters
    ----------
    time_array : numpy.ndarray
        Sample times, s, increasing (as :func:`time_vector` gives them).
    """
    steps = np.diff(time_array)
    step = (time_array[-1] - time_array[0]) / (time_array.size - 1)
    if np.max(np.abs(steps - step)) > _UNIFORM_RTOL * step + 1e-12 * max(abs(time_array[-1]), 1.0):
        raise ParameterError(
            f"time must be uniformly sampled; steps range from {steps.min()!r} to {steps.max()!r} s"
        )
    return float(step)


def _signal_matrix(signal, n_time: int) -> tuple[np.ndarray, bool]:
    try:
        array = np.array(signal, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError("signal must be an array of real numbers") from None
    was_1d = array.ndim == 1
    if was_1d:
        array = array[:, None]
    if array.ndim != 2:
        raise ParameterError(f"signal must be (n_time,) or (n_time, n_channels), got shape {array.shape}")
    if array.shape[0] != n_time:
        raise ParameterError(f"signal must have {n_time} samples (len(time)), got {array.shape[0]}")
    if not np.all(np.isfinite(array)):
        raise ParameterError("signal must be finite")
    return array, was_1d


def _same_shape(name_a: str, a, name_b: str, b) -> tuple[np.ndarray, np.ndarray]:
    a_array = np.asarray(a, dtype=float)
    b_array = np.asarray(b, dtype=float)
    if a_array.shape != b_array.shape:
        raise ParameterError(f"{name_a} and {name_b} must have the same shape, got {a_array.shape} and {b_array.shape}")
    if a_array.size == 0:
        raise ParameterError(f"{name_a} must not be empty")
    if not (np.all(np.isfinite(a_array)) and np.all(np.isfinite(b_array))):
        raise ParameterError(f"{name_a} and {name_b} must be finite")
    return a_array, b_array


def _channel_index(name: str, index, n_channels: int) -> int:
    if isinstance(index, bool) or not isinstance(index, (int, np.integer)):
        raise ParameterError(f"{name} must be an integer axle index, got {index!r}")
    if not -n_channels <= index < n_channels:
        raise ParameterError(f"{name} must be an axle index in [0, {n_channels - 1}], got {index!r}")
    return int(index) % n_channels


def _odd_extension(values: np.ndarray, length: int) -> np.ndarray:
    """Odd-symmetric extension about both end samples (continuous value and slope)."""
    length = min(length, values.shape[0] - 1)
    head = 2.0 * values[:1] - values[length:0:-1]
    tail = 2.0 * values[-1:] - values[-2: -length - 2: -1]
    return np.concatenate([head, values, tail], axis=0)


def _sinc_delay(values: np.ndarray, samples: float, half_width: int, kaiser_beta: float) -> np.ndarray:
    # x(t_k - Delta) = x at fractional index k - K - d, Delta = (K + d) dt.
    whole = math.floor(samples)
    fraction = samples - whole
    taps_index = np.arange(-half_width + 1, half_width + 1)      # m
    argument = taps_index - fraction                              # m - d in (-M, M)
    kaiser = _special.i0(kaiser_beta * np.sqrt(np.clip(1.0 - (argument / half_width) ** 2, 0.0, None)))
    taps = np.sinc(argument) * kaiser / _special.i0(kaiser_beta)
    # (No renormalisation to unit DC gain: it would trade the window's uniform
    # 1e-9 passband error for a larger one at high frequency.)
    n_time = values.shape[0]
    extended = _odd_extension(values, half_width + 1)
    pad = min(half_width + 1, n_time - 1)
    delayed = np.full_like(values, np.nan)
    # fractional part: z_k = sum_m taps[m] * x_{k - m}, on the extended grid
    fractional = _signal.oaconvolve(extended, taps[:, None], mode="full", axes=0)
    # full convolution index j corresponds to output sample j + taps_index[0] on extended grid
    start = pad - taps_index[0]       # row of fractional for original sample 0
    z = fractional[start: start + n_time]
    if whole < n_time:
        delayed[whole:] = z[: n_time - whole]
    return delayed


def _fft_delay(values: np.ndarray, samples: float) -> np.ndarray:
    n_time = values.shape[0]
    pad = n_time - 1
    extended = _odd_extension(values, pad)
    # Taper the extensions to zero so the periodic continuation has no jump
    # (the wrap-around jump would leak ~1/distance into the whole record).
    ramp = 0.5 - 0.5 * np.cos(np.pi * np.arange(pad) / pad)
    taper = np.ones(extended.shape[0])
    taper[:pad] = ramp
    taper[-pad:] = ramp[::-1]
    extended = extended * taper[:, None]
    n_ext = extended.shape[0]
    n_fft = _scipy_fft.next_fast_len(n_ext, real=True)
    spectrum = np.fft.rfft(extended, n=n_fft, axis=0)
    frequency_index = np.fft.rfftfreq(n_fft)                    # cycles per sample
    phase = np.exp(-2j * np.pi * frequency_index * samples)
    if n_fft % 2 == 0:
        phase[-1] = np.cos(np.pi * samples)                       # keep the Nyquist bin real
    shifted = np.fft.irfft(spectrum * phase[:, None], n=n_fft, axis=0)
    return shifted[pad: pad + n_time]


def _windowed_fft(time, signal, *, window, detrend, n_fft):
    time_array = time_vector(time, minimum_length=2)
    step = uniform_step(time_array)
    values, was_1d = _signal_matrix(signal, time_array.size)
    n_time = time_array.size
    if detrend is True or detrend == "constant":
        values = values - values.mean(axis=0)
    elif detrend == "linear":
        values = _signal.detrend(values, type="linear", axis=0)
    elif detrend is not False:
        raise ParameterError(f"detrend must be True, False, 'constant' or 'linear', got {detrend!r}")
    name = _window_name(window)
    if name == "boxcar":
        weights = np.ones(n_time)
    else:
        try:
            weights = _signal.get_window(window, n_time, fftbins=True)
        except (ValueError, TypeError) as error:
            raise ParameterError(f"window must be a scipy.signal window name, got {window!r} ({error})") from None
    if n_fft is None:
        n_fft_value = n_time
    else:
        if isinstance(n_fft, bool) or not isinstance(n_fft, (int, np.integer)) or n_fft < n_time:
            raise ParameterError(f"n_fft must be an integer >= n_time ({n_time}), got {n_fft!r} samples")
        n_fft_value = int(n_fft)
    spectrum = np.fft.rfft(values * weights[:, None], n=n_fft_value, axis=0)
    frequency = np.fft.rfftfreq(n_fft_value, d=step)
    return frequency, spectrum, float(weights.sum()), was_1d, n_fft_value


def _window_name(window) -> str:
    if window is None:
        return "boxcar"
    if isinstance(window, str):
        lowered = window.lower()
        if lowered in ("hann", "hanning", "han"):
            return "hann"
        if lowered in ("boxcar", "rect", "rectangular", "ones", "box"):
            return "boxcar"
        return lowered
    return "other"


def _peak_offset(three_bins: np.ndarray, interpolation: str, window_name: str) -> float:
    """Fractional bin offset in (-1, 1) of a peak from bins (k-1, k, k+1)."""
    if interpolation == "none":
        return 0.0
    before, centre, after = three_bins
    magnitudes = np.abs(three_bins)
    if interpolation == "jacobsen" and window_name == "hann":
        # Exact for one tone under a Hann window (large N); docs/analysis.md.
        denominator = magnitudes[0] + 2.0 * magnitudes[1] + magnitudes[2]
        delta = 2.0 * (magnitudes[2] - magnitudes[0]) / denominator if denominator > 0 else 0.0
    elif interpolation == "jacobsen" and window_name == "boxcar":
        # Jacobsen & Kootsookos (2007), rectangular window.
        denominator = 2.0 * centre - before - after
        delta = float(-np.real((after - before) / denominator)) if denominator != 0 else 0.0
    else:
        curvature = magnitudes[0] - 2.0 * magnitudes[1] + magnitudes[2]
        delta = 0.5 * (magnitudes[0] - magnitudes[2]) / curvature if curvature < 0 else 0.0
    return float(np.clip(delta, -1.0, 1.0))
