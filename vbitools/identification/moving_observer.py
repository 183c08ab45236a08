r"""Bridge-frequency identification from a moving observer (residual contact-point response).

A wheel at :math:`x(t)` on a bridge of length L sees mode n as
:math:`\phi_n(x(t))\,q_n(t)` (:math:`\phi_n(x) = \sin(n\pi x/L)` on a
simply supported span; the bridge's own shapes otherwise,
:mod:`vbitools.physics.mode_shapes`).  Its contact acceleration holds the second time derivative of that
product (Eq. 8 of the method paper),

.. math::

    \frac{d^2}{dt^2}\bigl[\phi_n(x)\,q_n\bigr]
      = \phi_n\,\ddot q_n + 2 v\,\phi_n'\,\dot q_n + v^2 \phi_n''\,q_n ,

so a mode of frequency :math:`f_n` shows in a one-pass record as the pair
:math:`f_n \pm n v/(2L)`, and a 1.5 s record cannot resolve either by peak
picking.  This module fits instead the modal responses themselves: the
bridge starts at rest, each mode is driven by the known moving axle loads,

.. math::

    \ddot q_n + 2\sigma_n \dot q_n + (\omega_{d,n}^2 + \sigma_n^2)\, q_n
      = -\sum_i F_i(t)\,\phi_n(x_i(t)),

(:math:`F_i` the total contact force of axle i, compression positive,
estimated from the on-board sensors by :func:`estimated_axle_forces`), and
the record is modelled as :math:`\sum_n g_n\,D_n[\phi_n\,\Delta q_n] +`
a low-order polynomial, with :math:`\Delta q_n(t) = q_n(t) - q_n(t -
\tau)` for the residual response (rear wheel minus front wheel at the same
place, delay :math:`\tau = s/v`) and :math:`\Delta q_n = q_n` for a single
wheel.  The frequencies and decay rates :math:`(\omega_{d,n}, \sigma_n)` are
found by separable nonlinear least squares (variable projection: the gains
:math:`g_n` and the polynomial are solved linearly for every trial); the
reported frequency is the undamped natural frequency
:math:`f_n = \sqrt{\omega_{d,n}^2 + \sigma_n^2}/2\pi`.  See
``docs/analysis.md`` for the method, its uncertainty and its limits.

References
----------
.. [1] The method paper, "A generalized contact point response estimation
   via on-board sensing", §2 (Eqs. 6-8) and §4.2 (Fig. 6).
.. [2] Y. B. Yang, B. Zhang, Y. Qian, Y. Wu, "Contact-point response for
   modal identification of bridges by a moving test vehicle", Int. J.
   Structural Stability and Dynamics 18(5) (2018) 1850073.
.. [3] G. H. Golub, V. Pereyra, "The differentiation of pseudo-inverses and
   nonlinear least squares problems whose variables separate", SIAM J.
   Numer. Anal. 10(2) (1973) 413-432.
.. [4] L. Frýba, *Vibration of Solids and Structures under Moving Loads*,
   3rd ed., Thomas Telford, 1999, §1.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
import scipy.optimize
import scipy.signal

from vbitools._io import json_safe
from vbitools._validation import check_argument_type, check_positive
from vbitools.errors import MismatchError, ParameterError
from vbitools.estimation.result import EstimationResult
from vbitools.modelling.contact_point import ContactPointModel
from vbitools.physics.bridge import BridgeModel
from vbitools.physics.mode_shapes import ModeShapes, bridge_mode_shapes, check_deck_ends, simply_supported_shapes
from vbitools.sensing.crossing import Crossing
from vbitools.signals.analysis import time_vector, uniform_step, amplitude_spectrum, lowpass, residual_response
from vbitools.simulation.coupled import SimulationResult

__all__ = [
    "ModalFit",
    "fit_moving_observer_modes",
    "estimated_axle_forces",
    "BridgeIdentification",
    "check_fit_supports",
    "check_simply_supported",
    "identify_bridge_frequencies",
    "CombinedIdentification",
    "combine_identifications",
    "SEARCH_BAND",
]

#: Default half-width of the frequency search band around each reference frequency (relative).
SEARCH_BAND = 0.2
# Largest damping ratio the fit may take.
_MAX_DAMPING_RATIO = 0.2
# Starting damping ratio of the fit (typical of bridges).
_START_DAMPING_RATIO = 0.02
# Points of the initial scan across each search band.
_SCAN_POINTS = 41
# A fitted frequency this close to a band edge (fraction of the band) is "at the edge": not sound.
_EDGE_FRACTION = 0.02
# A frequency whose standard deviation exceeds this fraction of it is not sound.
_MAX_RELATIVE_STD = 0.05
# False-alarm probability of the detection test of a mode.
_FALSE_ALARM = 0.01
# Lags of the lag-window estimate of the fit error's autocovariance (decimated samples).
_NOISE_LAGS = 24


# ---------------------------------------------------------------------------
# The modal fit
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class ModalFit:
    r"""Result of :func:`fit_moving_observer_modes`.

    Parameters
    ----------
    mode_numbers : ndarray of int, shape (m,)
        Mode number n of each fitted mode (the bridge's n-th mode in ascending
        frequency; :math:`\sin(n\pi x/L)` on a simply supported span).
    frequencies : ndarray, shape (m,)
        Undamped natural frequencies :math:`f_n`, Hz.
    frequency_std : ndarray, shape (m,)
        Their standard deviations, Hz: the sandwich covariance of the
        linearised fit with the fit error's own (coloured) autocovariance
        (docs/analysis.md).
    damping_ratios : ndarray, shape (m,)
        :math:`\zeta_n = \sigma_n / \omega_n`, -.
    damping_ratio_std : ndarray, shape (m,)
        Their standard deviations, -.
    gains : ndarray, shape (m,)
        Linear gain :math:`g_n` of each mode, 1/kg (the shapes are scaled to
        :math:`\int\phi_n^2 dx = L/2`, so for a uniform beam it is
        :math:`2/(\bar m L)`).
    at_band_edge : ndarray of bool, shape (m,)
        The frequency ended on (within 2 % of) an edge of its search band,
        or within one frequency resolution 1/T (T the window) of the
        low-pass cutoff: the record cannot tell it from that edge.
    significance : ndarray, shape (m,)
        Wald statistic of the mode's gain, :math:`\hat g^2/\mathrm{var}(\hat g)`
        with the variance from the fit error's own autocovariance (white
        noise: the increase of the misfit when the mode is left out, in
        noise variances); about 1 for a mode that only fits noise at a
        fixed frequency.
    detection_threshold : ndarray, shape (m,)
        The significance above which the mode counts as detected:
        :math:`2\ln(N/p)`, N = 2 b f_ref T independent trial frequencies in
        the band (T the window), p = 0.01 the false-alarm probability per
        mode and pass.
    relative_residual : float
        RMS of the fit error over RMS of the record in the window, both
        low-passed, decimated and whitened, -.
    cutoff : float
        Low-pass cutoff applied to record and model, Hz.
    window : tuple of float
        First and last time of the fitted samples, s.
    samples : int
        Number of fitted (decimated) samples.
    """

    mode_numbers: np.ndarray
    frequencies: np.ndarray
    frequency_std: np.ndarray
    damping_ratios: np.ndarray
    damping_ratio_std: np.ndarray
    gains: np.ndarray
    at_band_edge: np.ndarray
    significance: np.ndarray
    detection_threshold: np.ndarray
    relative_residual: float
    cutoff: float
    window: tuple[float, float]
    samples: int

    @property
    def detected(self) -> np.ndarray:
        """Modes with a positive gain whose significance reaches the detection threshold (bool, per mode).

        The gain of a bridge mode is its inverse modal mass, positive for a record
        positive upward and forces positive downward; a negative gain is an
        oscillation in anti-phase with the response the loads force, not the mode.
        """
        return (self.significance >= self.detection_threshold) & (self.gains > 0)

    @property
    def sound(self) -> np.ndarray:
        """Detected, inside its band and with a standard deviation below 5 % (bool, per mode)."""
        return self.detected & ~self.at_band_edge & (self.frequency_std <= _MAX_RELATIVE_STD * self.frequencies)

    def __post_init__(self) -> None:
        for name in ("frequencies", "frequency_std", "damping_ratios", "damping_ratio_std", "gains",
                     "significance", "detection_threshold"):
            value = np.array(getattr(self, name), dtype=float).ravel()
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        for name, kind in (("mode_numbers", int), ("at_band_edge", bool)):
            value = np.array(getattr(self, name), dtype=kind).ravel()
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        if len({getattr(self, name).size for name in ("mode_numbers", "frequencies", "frequency_std",
                                                       "damping_ratios", "damping_ratio_std", "gains",
                                                       "at_band_edge")}) != 1:
            raise ParameterError("ModalFit arrays must all have one entry per mode")


def fit_moving_observer_modes(time, record, *, span_length: float, speed: float, observer_position,
                              load_position, load_force, initial_frequencies, delay: float = 0.0,
                              mode_numbers: Sequence[int] | None = None, search_band: float = SEARCH_BAND,
                              cutoff: float | None = None, nuisance_degree: int = 2,
                              mode_shapes=None) -> ModalFit:
    r"""Fit damped modal responses seen by a moving observer to a contact-point record.

    The model of the record :math:`a(t)` while the observer is on the span
    (and for a few samples either side, where it is zero but for the
    filter's spread of the end impulses) is

    .. math::

        a(t) \approx \sum_n g_n \Bigl[\phi_n \Delta\ddot y_n + 2v\,\phi_n'\,\Delta\dot y_n
                     + v^2\phi_n''\,\Delta y_n\Bigr]_{x = x_o(t)}
                     \pm v\,\phi_n'(x_e)\,\Delta y_n(t_e)\,\delta(t - t_e)
                     + \sum_{j \le d} c_j P_j(t),

    :math:`y_n` the response from rest of
    :math:`\ddot y + 2\sigma_n\dot y + (\omega_{d,n}^2 + \sigma_n^2) y =
    -\sum_i F_i\,\phi_n(x_i)` (exact for forces linear between samples),
    :math:`\Delta y_n(t) = y_n(t) - y_n(t - \tau)` (:math:`\tau` =
    ``delay``; ``delay = 0`` gives :math:`\Delta y_n = y_n`), the impulses
    at the times :math:`t_e` the observer crosses the span ends (+ at
    x = 0, − at x = L; see ``docs/simulation.md``) and Legendre polynomials
    :math:`P_j` for what the modes leave (the quasi-static response of
    higher modes).  Record and model are low-passed at ``cutoff`` and
    decimated to about 2.5 samples per cutoff period, so that the
    least-squares covariance of the fitted samples is meaningful.

    The search starts from a scan of each mode's band
    :math:`[1 - b, 1 + b]\,f_{ref}` and ends with a bounded trust-region
    least-squares fit of all :math:`(\omega_{d,n}, \sigma_n)` together.

    Uncertainty and detection use the fit error's own autocovariance
    :math:`\hat\Sigma` (Bartlett lag window of 24 decimated samples, scaled
    by N/(N − parameters)), because the error is coloured: the standard
    deviations are the sandwich :math:`B J^T\hat\Sigma J B`,
    :math:`B = (J^TJ)^{-1}`, J the Jacobian of the variable-projection
    residual; a mode is detected when the Wald statistic of its gain
    exceeds :math:`2\ln(N_f/p)`, :math:`N_f = 2 b f_{ref} T`, p = 0.01; see
    :attr:`ModalFit.sound` for what is reported.

    Parameters
    ----------
    time : array_like, shape (n_time,)
        Uniform sample times, s.
    record : array_like, shape (n_time,)
        Observed contact-point (or residual) acceleration, m/s^2, positive
        upward (as the simulation's); finite from the first load's entry to
        the observer's exit.
    span_length : float
        Deck length L, m (the observer is on the deck for 0 <= x <= L).
    speed : float
        Observer speed v, m/s.
    observer_position : array_like, shape (n_time,)
        Observer position :math:`x_o(t)` from the left support, m.
    load_position : array_like, shape (n_time, n_loads)
        Positions of the moving loads, m (off the span outside [0, L]).
    load_force : array_like, shape (n_time, n_loads)
        Downward forces of the loads on the bridge (total contact forces,
        compression positive), N.
    initial_frequencies : array_like, shape (m,)
        Reference frequency of each mode to fit (e.g. a design model's), Hz;
        the centre of its search band.
    delay : float
        :math:`\tau` of a residual record (rear minus front wheel at the same
        place), s; 0 for a single wheel.
    mode_numbers : sequence of int, optional
        Mode number of each entry of ``initial_frequencies`` (default 1, 2, ...).
    search_band : float
        Relative half-width b of each search band, in (0, 0.5).
    cutoff : float, optional
        Low-pass cutoff, Hz; default 1.25 max(f_ref,n + n v/(2L)), capped at
        0.4 of the sampling rate (it does not depend on the search band: the
        estimate's error grows fast with frequency).
    nuisance_degree : int
        Degree d of the Legendre nuisance polynomial (>= 0, or -1 for none).
    mode_shapes : vbitools.physics.mode_shapes.ModeShapes or vbitools.physics.bridge.BridgeModel, optional
        The shapes :math:`\phi_n` of the bridge (a bridge model gives
        :func:`vbitools.physics.mode_shapes.bridge_mode_shapes`: fixed ends,
        intermediate supports, damage); default the simply supported span's
        :math:`\sin(n\pi x/L)`.  ``mode_numbers`` count its modes in
        ascending frequency.

    Returns
    -------
    ModalFit

    Raises
    ------
    ValueError
        Naming the argument, value and unit.
    """

    t = time_vector(time, minimum_length=8)
    h = uniform_step(t)
    n_time = t.size
    length = check_positive("span_length", span_length, "m")
    v = check_positive("speed", speed, "m/s")
    tau = float(delay)
    if not math.isfinite(tau) or tau < 0:
        raise ParameterError(f"delay must be finite and >= 0, got {delay!r} s")
    band = float(search_band)
    if not 0.0 < band < 0.5:
        raise ParameterError(f"search_band must lie in (0, 0.5) (relative), got {search_band!r}")
    a = np.asarray(record, dtype=float).reshape(-1)
    x_obs = np.asarray(observer_position, dtype=float).reshape(-1)
    if a.size != n_time or x_obs.size != n_time:
        raise ParameterError(f"record and observer_position must have {n_time} samples (len(time)), "
                             f"got {a.size} and {x_obs.size}")
    x_load = np.asarray(load_position, dtype=float)
    f_load = np.asarray(load_force, dtype=float)
    if x_load.ndim == 1:
        x_load, f_load = x_load[:, None], f_load.reshape(-1, 1) if f_load.ndim == 1 else f_load
    if x_load.shape != f_load.shape or x_load.shape[0] != n_time:
        raise ParameterError(f"load_position and load_force must both be ({n_time}, n_loads), got "
                             f"{x_load.shape} m and {f_load.shape} N")
    reference = np.asarray(initial_frequencies, dtype=float).reshape(-1)
    if reference.size == 0 or not np.all(np.isfinite(reference)) or np.any(reference <= 0):
        raise ParameterError(f"initial_frequencies must be positive and finite, got {initial_frequencies!r} Hz")
    modes = np.arange(1, reference.size + 1) if mode_numbers is None else np.asarray(mode_numbers).reshape(-1)
    if modes.size != reference.size or np.any(modes < 1) or not np.all(modes == np.round(modes)):
        raise ParameterError(f"mode_numbers must be one positive integer per initial frequency, got {mode_numbers!r}")
    modes = modes.astype(int)
    shapes = _fit_mode_shapes(mode_shapes, length, modes)
    if isinstance(nuisance_degree, bool) or not isinstance(nuisance_degree, (int, np.integer)) \
            or nuisance_degree < -1:
        raise ParameterError(f"nuisance_degree must be an integer >= -1, got {nuisance_degree!r}")
    fs = 1.0 / h
    if cutoff is None:
        sideband = np.array([v * shapes.wavenumber(int(n)) / (2 * math.pi) for n in modes])
        cutoff_value = min(1.25 * float(np.max(reference + sideband)), 0.4 * fs)
    else:
        cutoff_value = check_positive("cutoff", cutoff, "Hz")
        if cutoff_value >= 0.5 * fs:
            raise ParameterError(f"cutoff must be below the Nyquist frequency {0.5 * fs!r} Hz, got {cutoff!r} Hz")

    on = np.flatnonzero((x_obs >= 0.0) & (x_obs <= length))
    if on.size < 8:
        raise ParameterError(f"the observer is on the span (0 <= x <= {length!r} m) for {on.size} samples; "
                             "at least 8 are needed")
    margin = int(math.ceil(2.0 / cutoff_value / h))
    stop = min(int(on[-1]) + margin, n_time - 1)
    loaded = np.flatnonzero(np.any((x_load >= 0.0) & (x_load <= length), axis=1))
    first_load = int(loaded[0]) if loaded.size else int(on[0])
    begin = max(min(first_load, int(on[0])) - 4 * margin, 0)
    fit_start = max(int(on[0]) - margin, begin)
    span = slice(begin, stop + 1)
    if not np.all(np.isfinite(a[span])):
        raise ParameterError("record must be finite from the first load's entry to the observer's exit (m/s^2)")
    if not (np.all(np.isfinite(x_load[span])) and np.all(np.isfinite(f_load[span]))):
        raise ParameterError("load_position and load_force must be finite while the loads are on the span")

    local_t = t[span] - t[begin]
    xo = x_obs[span]
    xl, fl = x_load[span], f_load[span]
    on_local = (xo >= 0.0) & (xo <= length)
    on_loads = (xl >= 0.0) & (xl <= length)
    shift = tau / h
    whole_shift = int(round(shift))
    integer_shift = abs(shift - whole_shift) < 1e-9
    crossings = _crossings(xo, (0.0, length))
    sos = scipy.signal.butter(4, cutoff_value, btype="lowpass", fs=fs, output="sos")
    padlen = min(3 * (2 * sos.shape[0] + 1), local_t.size - 1)

    smooth = _zero_phase_filter(sos, padlen)

    decimation = max(int(fs / (4.0 * cutoff_value)), 1)
    rows = np.arange(fit_start - begin, stop + 1 - begin, decimation)
    filtered = smooth(a[span])[rows]
    scale = float(np.sqrt(np.mean(filtered ** 2)))
    if scale == 0.0:
        raise ParameterError("record is identically zero while the observer is on the span")
    u = np.linspace(-1.0, 1.0, rows.size)
    nuisance = [np.polynomial.legendre.Legendre.basis(j)(u) for j in range(nuisance_degree + 1)]
    # Noise model: where the observer is off the span and no load has reached it, the record holds only
    # the estimation error; an autoregressive fit to it (plus a white floor for the model error) whitens
    # record and model alike, so the least squares weighs each band by its noise (docs/analysis.md).
    whitener = _whitening_filter(t, a, x_obs, x_load, length, cutoff_value, decimation, filtered,
                                 skip=begin + rows[0])
    if whitener is not None:
        filtered = scipy.signal.lfilter(whitener, [1.0], filtered)
        nuisance = [scipy.signal.lfilter(whitener, [1.0], column) for column in nuisance]
        scale = float(np.sqrt(np.mean(filtered ** 2)))

    def delayed(values: np.ndarray) -> np.ndarray:
        if tau == 0.0:
            return np.zeros_like(values)
        out = np.zeros_like(values)
        if integer_shift:
            if whole_shift < values.size:
                out[whole_shift:] = values[:values.size - whole_shift]
            return out
        return np.interp(local_t - tau, local_t, values, left=0.0)

    # What depends on the mode alone (its modal force and the shape seen by the observer), computed
    # once: the fit evaluates hundreds of candidate columns per mode.
    shape_terms: dict[int, tuple[np.ndarray, ...]] = {}

    def mode_terms(index: int) -> tuple[np.ndarray, ...]:
        if index not in shape_terms:
            n = int(modes[index])
            load_phi = shapes.evaluate(n, xl.ravel())[0].reshape(xl.shape)
            forcing = -np.sum(np.where(on_loads, fl * load_phi, 0.0), axis=1)
            phi, dphi, ddphi = shapes.evaluate(n, xo)
            shape_terms[index] = (forcing, phi, 2 * v * dphi, v ** 2 * ddphi, shapes.end_slopes(n))
        return shape_terms[index]

    def column(index: int, omega_d: float, sigma: float) -> np.ndarray:
        forcing, phi, velocity_term, curvature_term, end_slopes = mode_terms(index)
        y, dy, ddy = _oscillator_response(forcing, h, omega_d, sigma)
        if tau > 0.0 and not integer_shift:
            y_d, dy_d = _cubic_delay(local_t, y, dy, tau)
            _, ddy_d = _cubic_delay(local_t, dy, ddy, tau)
        else:
            y_d, dy_d, ddy_d = delayed(y), delayed(dy), delayed(ddy)
        Y, dY, ddY = y - y_d, dy - dy_d, ddy - ddy_d
        seen = np.where(on_local, phi * ddY + velocity_term * dY + curvature_term * Y, 0.0)
        for (sample, theta, which) in crossings:
            slope = end_slopes[which]
            sign = 1.0 if which == 0 else -1.0
            value = (1.0 - theta) * Y[sample] + theta * Y[min(sample + 1, Y.size - 1)]
            jump = sign * v * slope * value
            seen[sample] += (1.0 - theta) * jump / h
            if sample + 1 < seen.size:
                seen[sample + 1] += theta * jump / h
        out = smooth(seen)[rows]
        return out if whitener is None else scipy.signal.lfilter(whitener, [1.0], out)

    n_modes = modes.size
    omega_ref = 2 * math.pi * reference

    def solve(columns: list[np.ndarray]):
        basis = np.column_stack(columns + nuisance)
        norms = np.linalg.norm(basis, axis=0)
        norms[norms == 0] = 1.0
        coefficients, *_ = np.linalg.lstsq(basis / norms, filtered / scale, rcond=None)
        fit_error = filtered / scale - (basis / norms) @ coefficients
        return fit_error, coefficients / norms * scale

    # 1. Scan each band (others held), twice over the modes.
    omega = omega_ref.copy()
    sigma = _START_DAMPING_RATIO * omega_ref
    columns = [column(j, omega[j], sigma[j]) for j in range(n_modes)]
    for _ in range(2):
        for j in range(n_modes):
            trials = omega_ref[j] * np.linspace(1 - band, 1 + band, _SCAN_POINTS)
            costs = []
            for trial in trials:
                candidate = list(columns)
                candidate[j] = column(j, trial, _START_DAMPING_RATIO * trial)
                costs.append(float(np.sum(solve(candidate)[0] ** 2)))
            omega[j] = trials[int(np.argmin(costs))]
            sigma[j] = _START_DAMPING_RATIO * omega[j]
            columns[j] = column(j, omega[j], sigma[j])

    # 2. Joint bounded least squares on (omega_d, sigma).
    def residuals(p: np.ndarray) -> np.ndarray:
        return solve([column(j, p[j], p[n_modes + j]) for j in range(n_modes)])[0]

    lower = np.concatenate([omega_ref * (1 - band), np.zeros(n_modes)])
    upper = np.concatenate([omega_ref * (1 + band), _MAX_DAMPING_RATIO * omega_ref * (1 + band)])
    start = np.clip(np.concatenate([omega, sigma]), lower, upper)
    solution = scipy.optimize.least_squares(residuals, start, bounds=(lower, upper), x_scale="jac",
                                            diff_step=1e-7)
    p = solution.x
    error, coefficients = solve([column(j, p[j], p[n_modes + j]) for j in range(n_modes)])
    omega_d, sigma = p[:n_modes], p[n_modes:]
    omega_n = np.sqrt(omega_d ** 2 + sigma ** 2)
    # Noise covariance of the fitted samples: the fit error is coloured (the whitener is fitted off the
    # span and the model error is not white), so a lag-window (Bartlett) estimate of its autocovariance
    # replaces the white-noise s^2 I, with a degrees-of-freedom correction for the fitted parameters.
    final_columns = [column(j, p[j], p[n_modes + j]) for j in range(n_modes)]
    basis = np.column_stack(final_columns + nuisance)
    norms = np.linalg.norm(basis, axis=0)
    norms[norms == 0] = 1.0
    basis = basis / norms
    fitted_parameters = p.size + basis.shape[1]
    noise = _noise_covariance(error, fitted_parameters)
    # Frequencies and decay rates: sandwich covariance of the linearised variable-projection estimate,
    # delta p = -(J^T J)^-1 J^T e  ->  B J^T Sigma J B with B = (J^T J)^-1.
    jacobian = solution.jac
    bread = np.linalg.pinv(jacobian.T @ jacobian)
    covariance = bread @ (jacobian.T @ noise @ jacobian) @ bread
    frequency_std = np.empty(n_modes)
    damping_std = np.empty(n_modes)
    for j in range(n_modes):
        block = covariance[np.ix_([j, n_modes + j], [j, n_modes + j])]
        grad_f = np.array([omega_d[j], sigma[j]]) / omega_n[j] / (2 * math.pi)
        grad_z = np.array([-sigma[j] * omega_d[j], omega_d[j] ** 2]) / omega_n[j] ** 3
        frequency_std[j] = math.sqrt(max(float(grad_f @ block @ grad_f), 0.0))
        damping_std[j] = math.sqrt(max(float(grad_z @ block @ grad_z), 0.0))
    # Significance of each mode: Wald statistic of its gain, g^2 / var(g), var(g) = a^T Sigma a with
    # a = A (A^T A)^-1 e_j the gain's weights on the samples; with white noise it is the increase of
    # the misfit when the mode is left out, in units of the noise variance.
    weights = basis @ np.linalg.pinv(basis.T @ basis)
    estimates = weights.T @ (filtered / scale)
    significance = np.empty(n_modes)
    for j in range(n_modes):
        variance_j = float(weights[:, j] @ noise @ weights[:, j])
        significance[j] = estimates[j] ** 2 / max(variance_j, 1e-300)
    # Detection threshold: a mode that fits only noise gives a Wald statistic like a chi-square,
    # maximised over the independent frequencies of its band (look-elsewhere):
    # 2 ln(trials / p) with trials = 2 b f_ref T and a false-alarm probability p = 1 %.
    duration = (rows[-1] - rows[0]) * h
    trials = np.maximum(2.0 * band * reference * duration, 1.0)
    threshold = 2.0 * np.log(trials / _FALSE_ALARM)
    # A minimum on a band edge is the edge, not a mode; and one within the frequency resolution 1/T of
    # the low-pass cutoff may be the filter's edge (the record cannot tell frequencies 1/T apart).
    edge = _EDGE_FRACTION * band * omega_ref
    at_edge = ((omega_d <= lower[:n_modes] + edge) | (omega_d >= upper[:n_modes] - edge)
               | (omega_n >= 2 * math.pi * (cutoff_value - 1.0 / duration)))
    return ModalFit(mode_numbers=modes, frequencies=omega_n / (2 * math.pi), frequency_std=frequency_std,
                    damping_ratios=sigma / omega_n, damping_ratio_std=damping_std,
                    gains=coefficients[:n_modes], at_band_edge=at_edge, significance=significance,
                    detection_threshold=threshold,
                    relative_residual=float(np.sqrt(np.mean(error ** 2))),
                    cutoff=float(cutoff_value),
                    window=(float(t[begin + rows[0]]), float(t[begin + rows[-1]])), samples=int(rows.size))


def _noise_covariance(error: np.ndarray, parameters: int, lags: int | None = None) -> np.ndarray:
    """Toeplitz covariance of the fit error from its Bartlett-windowed autocovariance (PSD), data units^2.

    gamma_l = sum_t e_t e_(t+l) / (N - parameters) for l < M, weighted by 1 - l / M;
    M = ``lags`` (default ``_NOISE_LAGS``, at most N / 4).
    """
    n = error.size
    m = max(1, min(_NOISE_LAGS if lags is None else int(lags), n // 4))
    dof = max(n - parameters, 1)
    acov = np.array([float(np.dot(error[:n - k], error[k:])) for k in range(m)]) / dof
    acov *= 1.0 - np.arange(m) / m
    column_values = np.zeros(n)
    column_values[:m] = acov
    return scipy.linalg.toeplitz(column_values)


def _fit_mode_shapes(mode_shapes, length: float, modes: np.ndarray):
    """The fit's :class:`vbitools.physics.mode_shapes.ModeShapes`: ``mode_shapes``, a bridge's, or the sines of ``length``."""

    if mode_shapes is None:
        return simply_supported_shapes(length)
    shapes = bridge_mode_shapes(mode_shapes) if isinstance(mode_shapes, BridgeModel) else mode_shapes
    if not isinstance(shapes, ModeShapes):
        raise ParameterError("mode_shapes must be a vbitools.physics.mode_shapes.ModeShapes or a vbitools.physics.bridge.BridgeModel, "
                             f"got {type(mode_shapes).__name__}")
    if not math.isclose(shapes.length, length, rel_tol=1e-9):
        raise MismatchError(f"mode_shapes are those of a {shapes.length!r} m deck, but span_length = {length!r} m")
    if shapes.max_mode is not None and int(np.max(modes)) > shapes.max_mode:
        raise ParameterError(f"mode_numbers reach {int(np.max(modes))}, beyond the {shapes.max_mode} modes of "
                             "the finite-element bridge")
    return shapes


def _whitening_filter(t, a, x_obs, x_load, length, cutoff, decimation, fitted, *, skip: int,
                      order: int = 12, floor: float = 0.05):
    """FIR prediction-error filter A(z) of the record's noise at the decimated rate, or None.

    The noise segment is the record before any load is on the span (after the first second, a filter's
    start-up) and after the observer has left it (once it is quiet: 0.5 s later); both are low-passed and
    decimated like the fitted samples.  Yule-Walker AR(order) on their autocovariance plus a white floor
    of ``floor`` times the fitted record's RMS (the model error, which is not in the noise segment).
    """

    h = t[1] - t[0]
    any_load = np.any((x_load >= 0.0) & (x_load <= length), axis=1)
    before = np.flatnonzero((t >= t[0] + 1.0) & (np.cumsum(any_load) == 0))
    gone = np.flatnonzero(x_obs > length)
    after = gone[gone > (gone[0] + int(0.5 / h))] if gone.size else gone
    pieces = []
    for index in (before, after):
        if index.size > 8 * decimation * order:
            segment = lowpass(t[index], a[index], cutoff)[::decimation]
            pieces.append(segment - segment.mean())
    if not pieces:
        return None
    acov = np.zeros(order + 1)
    count = 0
    for piece in pieces:
        n = piece.size
        acov += np.array([np.dot(piece[:n - k], piece[k:]) for k in range(order + 1)])
        count += n
    acov /= count
    acov[0] += (floor * float(np.sqrt(np.mean(fitted ** 2)))) ** 2
    if acov[0] <= 0:
        return None
    from scipy.linalg import solve_toeplitz

    coefficients = solve_toeplitz(acov[:order], acov[1:order + 1])
    return np.concatenate([[1.0], -coefficients])


def _zero_phase_filter(sos: np.ndarray, padlen: int):
    """``values -> scipy.signal.sosfiltfilt(sos, values, padlen=padlen)`` for 1-D records, designed once.

    The same steps as SciPy's (odd extension by ``padlen`` samples, forward
    and backward passes started from the steady state of a step), with the
    steady-state initial conditions computed once instead of at every call:
    the fit filters hundreds of candidate columns through the same filter.
    """
    zi = scipy.signal.sosfilt_zi(sos)

    def smooth(values: np.ndarray) -> np.ndarray:
        x = np.asarray(values, dtype=float)
        if padlen > 0:
            x = np.concatenate([2 * x[0] - x[padlen:0:-1], x, 2 * x[-1] - x[-2:-(padlen + 2):-1]])
        y, _ = scipy.signal.sosfilt(sos, x, zi=zi * x[0])
        y, _ = scipy.signal.sosfilt(sos, y[::-1], zi=zi * y[-1])
        y = y[::-1]
        return y[padlen:y.size - padlen] if padlen > 0 else y

    return smooth


def _oscillator_response(forcing: np.ndarray, h: float, omega_d: float, sigma: float):
    """y, y', y'' of y'' + 2 sigma y' + (omega_d^2 + sigma^2) y = forcing from rest, forcing linear per step.

    Complex first-order form z' = s z + forcing / (s - conj s), s = -sigma + i omega_d, y = 2 Re z,
    stepped exactly for a piecewise-linear forcing (first-order hold).
    """
    s = complex(-sigma, omega_d)
    E = np.exp(s * h)
    I0 = (E - 1.0) / s
    I1 = (E - 1.0 - s * h) / (s * s)
    b = 1.0 / (s - s.conjugate())
    z = scipy.signal.lfilter([b * I1 / h, b * (I0 - I1 / h)], [1.0, -E], forcing.astype(complex))
    y = 2.0 * z.real
    dy = 2.0 * (s * z).real
    ddy = forcing - 2.0 * sigma * dy - (omega_d ** 2 + sigma ** 2) * y
    return y, dy, ddy


def _cubic_delay(t: np.ndarray, y: np.ndarray, dy: np.ndarray, tau: float):
    """y(t - tau), y'(t - tau) by cubic Hermite interpolation (zero before the record)."""
    from scipy.interpolate import CubicHermiteSpline

    spline = CubicHermiteSpline(t, y, dy)
    shifted = t - tau
    inside = shifted >= t[0]
    y_d = np.zeros_like(y)
    dy_d = np.zeros_like(dy)
    y_d[inside] = spline(shifted[inside])
    dy_d[inside] = spline(shifted[inside], 1)
    return y_d, dy_d


def _crossings(x: np.ndarray, ends: tuple[float, float]) -> list[tuple[int, float, int]]:
    """(sample k, fraction theta, end index) where x crosses each end between samples k and k+1."""
    out = []
    for which, x_end in enumerate(ends):
        before = x[:-1] < x_end if which == 0 else x[:-1] <= x_end
        after = x[1:] >= x_end if which == 0 else x[1:] > x_end
        for k in np.flatnonzero(before & after):
            theta = (x_end - x[k]) / (x[k + 1] - x[k])
            if which == 0 and theta >= 1.0 - 1e-12:
                k, theta = k + 1, 0.0
            out.append((int(k), float(min(max(theta, 0.0), 1.0)), which))
    return out


# ---------------------------------------------------------------------------
# Axle forces from the estimate
# ---------------------------------------------------------------------------


def estimated_axle_forces(model, result, static_axle_loads) -> np.ndarray:
    r"""Total contact force of every axle from an estimate of the vehicle's states, N.

    The tyre of axle i is the spring and damper between wheel and contact
    point of the modified vehicle (paper §3.1); with the estimated states
    :math:`\hat\eta, \dot{\hat\eta}` of the contact-point model (the
    deformation coordinates :math:`\eta = \mathbf L q`, ``model.left_inverse``)
    and :math:`\hat q = \mathbf L^+\hat\eta`,

    .. math::

        \hat F_i = F_{s,i} + \hat\lambda_i, \qquad
        \hat{\boldsymbol\lambda} = \mathbf W^T (\mathbf K\,\hat q + \mathbf C\,\dot{\hat q})

    (the contact rows of the modified vehicle's stiffness and damping
    forces; rigid-body modes do not strain the tyres).

    Parameters
    ----------
    model : vbitools.modelling.contact_point.ContactPointModel
        The model the estimator used.
    result : vbitools.estimation.EstimationResult
        The estimate (its ``states``, ``[xi..., xi_rate...]``, the model's
        state order).
    static_axle_loads : array_like, shape (n_axles,)
        Static contact forces on a rigid flat road, N (compression positive).

    Returns
    -------
    ndarray, shape (n_time, n_axles)
        Estimated total contact forces, N, compression positive.
    """

    check_argument_type("model", model, ContactPointModel, "a vbitools.modelling.contact_point.ContactPointModel")
    check_argument_type("result", result, EstimationResult, "a vbitools.estimation.EstimationResult")
    modes = model.flexible_mode_count
    states = np.asarray(result.states, dtype=float)
    if states.shape[1] != 2 * modes:
        raise ParameterError(f"result.states must have {2 * modes} columns (the model's states), got {states.shape[1]}")
    # Coordinates q with the estimated deformation: the states are eta = L q (L N = 0 for the rigid
    # modes N); any q with L q = eta has the same tyre forces (K N = 0, C N = 0), e.g. q = L^+ eta.
    left_inverse = getattr(model, "left_inverse", None)
    basis = np.linalg.pinv(np.asarray(left_inverse)) if left_inverse is not None else np.asarray(model.Phi_flex)
    q = states[:, :modes] @ basis.T
    dq = states[:, modes:] @ basis.T
    dynamic = (q @ np.asarray(model.K).T + dq @ np.asarray(model.C).T) @ np.asarray(model.W)
    static = np.asarray(static_axle_loads, dtype=float).reshape(-1)
    if static.size != dynamic.shape[1]:
        raise ParameterError(f"static_axle_loads must have {dynamic.shape[1]} entries (axles), got {static.size} N")
    return static[None, :] + dynamic


# ---------------------------------------------------------------------------
# One pass, several passes
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class BridgeIdentification:
    """Bridge frequencies identified from one pass (:func:`identify_bridge_frequencies`).

    Parameters
    ----------
    identified_hz : ndarray, shape (m,)
        Identified natural frequency of each mode, Hz; ``nan`` where the fit
        is not sound (:attr:`ModalFit.sound`: not detected above the noise,
        on a band edge or a standard deviation above 5 %).
    uncertainty_hz : ndarray, shape (m,)
        Standard deviation of each, Hz (:attr:`ModalFit.frequency_std`: the
        sandwich covariance with the fit error's own autocovariance).
    damping_ratio : ndarray, shape (m,)
        Identified damping ratios, -.
    bridge_frequencies_hz : ndarray, shape (m,)
        Reference (finite-element) frequencies the search started from, Hz.
    raw_peaks_hz : ndarray, shape (m,)
        The largest peak of the residual's zero-padded Hann spectrum in each
        mode's search band (no moving-observer correction), Hz; ``nan``
        where the band holds no peak.
    mode_numbers : ndarray of int, shape (m,)
        Mode number of each entry.
    relative_residual : float
        Relative RMS misfit of the modal model, -.
    speed : float
        Vehicle speed of the pass, m/s.
    fit : ModalFit
        The full fit.
    spectrum_frequency, spectrum_amplitude : ndarray
        Zero-padded Hann amplitude spectrum of the residual over the window
        (Hz, m/s^2), for figures.
    """

    identified_hz: np.ndarray
    uncertainty_hz: np.ndarray
    damping_ratio: np.ndarray
    bridge_frequencies_hz: np.ndarray
    raw_peaks_hz: np.ndarray
    mode_numbers: np.ndarray
    relative_residual: float
    speed: float
    fit: ModalFit = field(repr=False)
    spectrum_frequency: np.ndarray = field(default_factory=lambda: np.empty(0), repr=False, compare=False)
    spectrum_amplitude: np.ndarray = field(default_factory=lambda: np.empty(0), repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("identified_hz", "uncertainty_hz", "damping_ratio", "bridge_frequencies_hz", "raw_peaks_hz",
                     "spectrum_frequency", "spectrum_amplitude"):
            value = np.array(getattr(self, name), dtype=float).ravel()
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        modes = np.array(self.mode_numbers, dtype=int).ravel()
        modes.setflags(write=False)
        object.__setattr__(self, "mode_numbers", modes)

    @property
    def relative_errors(self) -> np.ndarray:
        """(identified − reference) / reference per mode, -."""
        return (self.identified_hz - self.bridge_frequencies_hz) / self.bridge_frequencies_hz

    def to_dict(self) -> dict:
        """JSON-friendly dict (lists of floats; ``None`` for ``nan``)."""
        return json_safe({
            "identified_hz": np.ravel(self.identified_hz).astype(float),
            "uncertainty_hz": np.ravel(self.uncertainty_hz).astype(float),
            "damping_ratio": np.ravel(self.damping_ratio).astype(float),
            "bridge_frequencies_hz": np.ravel(self.bridge_frequencies_hz).astype(float),
            "relative_errors": np.ravel(self.relative_errors).astype(float),
            "raw_peaks_hz": np.ravel(self.raw_peaks_hz).astype(float),
            "mode_numbers": [int(n) for n in self.mode_numbers],
            "relative_residual": float(self.relative_residual),
            "significance": np.ravel(self.fit.significance).astype(float),
            "detection_threshold": np.ravel(self.fit.detection_threshold).astype(float),
            "speed": float(self.speed),
            "cutoff_hz": float(self.fit.cutoff),
            "window_s": [float(self.fit.window[0]), float(self.fit.window[1])],
        })


def check_fit_supports(bridge) -> None:
    r"""Refuse a bridge whose supports the moving-observer fit cannot represent.

    The fit uses the bridge's own mode shapes
    (:func:`vbitools.physics.mode_shapes.bridge_mode_shapes`: the sines of a simply
    supported span, the finite-element shapes of fixed ends, intermediate
    supports and damage), and models the deck ends by the impulses
    :math:`\pm v\,\phi_n'(x_e)\,q_n`.  That needs both deck ends held
    vertically (pinned or fixed): a spring support or a free overhang at an
    end makes the contact displacement itself jump where a wheel enters or
    leaves the deck, which it does not model.

    Parameters
    ----------
    bridge : vbitools.physics.bridge.BridgeModel
        The bridge as modelled.

    Raises
    ------
    vbitools.errors.ParameterError
        Naming the supports and the deck end that moves.
    """

    check_deck_ends(bridge)


def check_simply_supported(bridge) -> None:
    """Former name of :func:`check_fit_supports` (the fit now takes any supports it can represent).

    Parameters
    ----------
    bridge : vbitools.physics.bridge.BridgeModel
        The bridge as modelled.
    """
    check_fit_supports(bridge)


def identify_bridge_frequencies(outcome=None, *, time=None, estimate=None, simulation=None, crossing=None,
                                axle_forces=None, bridge_length: float | None = None, reference_frequencies=None,
                                modes: int = 3, search_band: float = SEARCH_BAND, cutoff: float | None = None,
                                front: int = 0, rear: int = -1) -> BridgeIdentification:
    r"""Identify the bridge frequencies of one pass from the estimated residual contact-point response.

    Give either an estimation ``outcome`` or the parts: ``time``,
    ``estimate``, the ``crossing`` (:class:`vbitools.sensing.crossing.Crossing`:
    the axle positions, speed, static loads, span and reference
    frequencies) and, for the best accuracy, ``axle_forces``.  A
    ``simulation`` with ``bridge_length`` stands for the crossing
    (:meth:`vbitools.sensing.crossing.Crossing.from_simulation`).

    The residual :math:`\Delta\ddot u(t) = \ddot u_{rear}(t) - \ddot
    u_{front}(t - \tau)` (:func:`vbitools.signals.analysis.residual_response`)
    cancels the road; what is left is the bridge seen by two observers at
    the same place :math:`\tau = s/v` apart.  It is fitted by
    :func:`fit_moving_observer_modes` over the rear wheel's crossing with the
    modes driven by the axle forces.  With an ``outcome`` these forces are
    :func:`estimated_axle_forces` of its estimate (on-board information only);
    without ``axle_forces`` the static axle loads are used, which ignores
    the roughness-driven dynamic forces and is several per cent less accurate
    (``docs/analysis.md``).

    Parameters
    ----------
    outcome : vbitools.pipeline.estimate.EstimationOutcome, optional
        An estimation run (of a simulation or of a recording with its
        crossing); supplies everything below not given.
    time : array_like, shape (n_time,), optional
        Sample times, s.
    estimate : array_like, shape (n_time, n_axles), optional
        Estimated contact-point accelerations, m/s^2, front axle first.
    simulation : vbitools.simulation.coupled.SimulationResult, optional
        A simulated run, for the crossing (axle positions, speed, static
        axle loads, FE frequencies); give ``bridge_length`` with it.
    crossing : vbitools.sensing.crossing.Crossing, optional
        The crossing of the record (instead of ``simulation``).
    axle_forces : array_like, shape (n_time, n_axles), optional
        Total contact forces of the axles, N, compression positive.
    bridge_length : float, optional
        Span L, m (with ``simulation``; a crossing holds its own).
    reference_frequencies : array_like, optional
        Frequencies to start from, Hz (default: the first ``modes``
        finite-element frequencies of the crossing's bridge).
    modes : int
        Number of modes to identify (used without ``reference_frequencies``).
    search_band : float
        Relative half-width of each search band.
    cutoff : float, optional
        Low-pass cutoff of the fit, Hz (see :func:`fit_moving_observer_modes`).
    front, rear : int
        Axle indices of the residual pair (default first and last).

    Returns
    -------
    BridgeIdentification

    Raises
    ------
    ValueError
        A single-axle vehicle (no residual), missing parts, bad values.
    """

    if outcome is not None:
        if not all(hasattr(outcome, name) for name in ("scenario", "result", "model", "time")):
            raise ParameterError(f"outcome must be a vbitools.pipeline.estimate.EstimationOutcome (or give time, "
                                 f"estimate and crossing), got {type(outcome).__name__}")
        if "length" not in outcome.scenario.sections.get("bridge", {}):
            raise ParameterError(f"the outcome's scenario {outcome.scenario.name!r} has no [bridge] (bridge.length, "
                                 f"m): identification needs the bridge the vehicle crossed")
        scenario_length = float(outcome.scenario["bridge"]["length"])
        if bridge_length is not None:
            given = check_positive("bridge_length", bridge_length, "m")
            if not math.isclose(given, scenario_length, rel_tol=1e-9):
                raise MismatchError(f"bridge_length = {given!r} m contradicts the outcome's scenario "
                                    f"(bridge.length = {scenario_length!r} m); leave it out")
        if simulation is None and crossing is None:
            if outcome.simulation is not None:
                simulation = outcome.simulation
            else:
                crossing = outcome.crossing
                if crossing is None:
                    raise ParameterError("the outcome's recording has no crossing (no front_axle_position column, "
                                         "and no run.speed and run.entry_time in its scenario): give crossing= "
                                         "(vbitools.sensing.crossing.Crossing)")
        time = outcome.time if time is None else time
        estimate = outcome.result.input_estimate if estimate is None else estimate
        if axle_forces is None:
            loads = crossing.static_axle_loads if crossing is not None else simulation.static_axle_loads
            axle_forces = estimated_axle_forces(outcome.model, outcome.result, loads)
        if bridge_length is None:
            bridge_length = scenario_length
        check_simply_supported(outcome.scenario.bridge_model())
    if crossing is None:
        if simulation is None or time is None or estimate is None or bridge_length is None:
            raise ParameterError("identify_bridge_frequencies needs an outcome, or time, estimate and crossing "
                                 "(or time, estimate, simulation and bridge_length)")
        check_argument_type("simulation", simulation, SimulationResult, "a vbitools.simulation.coupled.SimulationResult")
        length = check_positive("bridge_length", bridge_length, "m")
        _check_span_of_record(length, simulation)
        crossing = Crossing.from_simulation(simulation, bridge_length=length)
    else:
        check_argument_type("crossing", crossing, Crossing, "a vbitools.sensing.crossing.Crossing")
        if time is None or estimate is None:
            raise ParameterError("identify_bridge_frequencies needs an outcome, or time, estimate and crossing")
        if bridge_length is not None and not math.isclose(check_positive("bridge_length", bridge_length, "m"),
                                                          crossing.bridge_length, rel_tol=1e-9):
            raise MismatchError(f"bridge_length = {bridge_length!r} m contradicts the crossing's bridge "
                                f"({crossing.bridge_length!r} m); leave it out")
        if crossing.bridge is not None:
            check_simply_supported(crossing.bridge)
    t = time_vector(time, minimum_length=8)
    values = np.asarray(estimate, dtype=float)
    if values.ndim != 2 or values.shape[0] != t.size:
        raise ParameterError(f"estimate must be ({t.size}, n_axles) m/s^2, got shape {values.shape}")
    n_axles = values.shape[1]
    if n_axles < 2:
        raise ParameterError("identifying bridge frequencies needs the residual of two axles; the vehicle has "
                             f"{n_axles} axle(s)")
    front_index, rear_index = (_axle_index(name, index, n_axles) for name, index in (("front", front),
                                                                                     ("rear", rear)))
    if front_index == rear_index:
        raise ParameterError(f"rear ({rear}) and front ({front}) must be different axles")
    positions = crossing.axle_position
    if positions.shape != values.shape:
        raise MismatchError(f"the crossing's axle_position {positions.shape} does not match estimate {values.shape}")
    crossing.check_matches(t, source="estimate")
    speed = crossing.speed
    offsets = crossing.axle_offsets
    spacing = float(offsets[rear_index] - offsets[front_index])
    if spacing <= 0:
        raise ParameterError(f"the rear axle ({rear_index}) must be behind the front axle ({front_index}); "
                             f"spacing {spacing!r} m")
    length = crossing.bridge_length
    if axle_forces is None:
        forces = np.broadcast_to(crossing.static_axle_loads, values.shape)
    else:
        forces = np.asarray(axle_forces, dtype=float)
        if forces.shape != values.shape:
            raise ParameterError(f"axle_forces must have shape {values.shape} (N), got {forces.shape}")
    if reference_frequencies is None:
        reference = crossing.reference_frequencies(modes)
    else:
        reference = np.asarray(reference_frequencies, dtype=float).reshape(-1)

    residual_time, residual = residual_response(t, values, speed=speed, axle_spacing=spacing, rear=rear_index,
                                                front=front_index)
    record = np.zeros(t.size)
    record[t.size - residual.size:] = residual
    fit = fit_moving_observer_modes(t, record, span_length=length, speed=speed,
                                    observer_position=positions[:, rear_index], load_position=positions,
                                    load_force=forces, initial_frequencies=reference, delay=spacing / speed,
                                    search_band=search_band, cutoff=cutoff,
                                    mode_shapes=None if outcome is None else outcome.scenario.bridge_model())
    identified = np.where(fit.sound, fit.frequencies, np.nan)

    # Raw spectrum of the residual while the rear wheel is on the span (no moving-observer model).
    on = (positions[:, rear_index] >= 0) & (positions[:, rear_index] <= length)
    shown = on[t.size - residual.size:]
    raw = np.full(reference.size, np.nan)
    frequency = amplitude = np.empty(0)
    if np.count_nonzero(shown) >= 8:
        window_time, window_values = residual_time[shown], residual[shown]
        n_fft = 1 << int(math.ceil(math.log2(8 * window_time.size)))
        frequency, amplitude = amplitude_spectrum(window_time, window_values, n_fft=n_fft)
        band = float(search_band)
        raw = np.array([_band_peak(frequency, amplitude, f * (1 - band), f * (1 + band)) for f in reference])
    return BridgeIdentification(identified_hz=identified, uncertainty_hz=fit.frequency_std,
                                damping_ratio=fit.damping_ratios, bridge_frequencies_hz=reference,
                                raw_peaks_hz=raw, mode_numbers=fit.mode_numbers,
                                relative_residual=fit.relative_residual, speed=speed, fit=fit,
                                spectrum_frequency=frequency, spectrum_amplitude=amplitude)


def _band_peak(frequency: np.ndarray, amplitude: np.ndarray, low: float, high: float) -> float:
    """Frequency of the largest local maximum of ``amplitude`` in [low, high] (parabolic vertex), Hz."""
    inside = np.flatnonzero((frequency >= low) & (frequency <= high))
    inside = inside[(inside >= 1) & (inside <= amplitude.size - 2)]
    if inside.size == 0:
        return float("nan")
    peaks = inside[(amplitude[inside] >= amplitude[inside - 1]) & (amplitude[inside] > amplitude[inside + 1])]
    if peaks.size == 0:
        return float("nan")
    k = int(peaks[np.argmax(amplitude[peaks])])
    before, centre, after = amplitude[k - 1:k + 2]
    curvature = before - 2.0 * centre + after
    delta = 0.5 * (before - after) / curvature if curvature < 0 else 0.0
    return float(frequency[k] + delta * (frequency[1] - frequency[0]))


@dataclass(frozen=True)
class CombinedIdentification:
    """Several passes combined (:func:`combine_identifications`).

    Parameters
    ----------
    identified_hz : ndarray, shape (m,)
        Inverse-variance weighted mean of the sound per-pass frequencies, Hz.
    uncertainty_hz : ndarray, shape (m,)
        Standard deviation of that mean, Hz: the propagated per-pass
        uncertainties, scaled up by the Birge ratio where the passes scatter
        more than those uncertainties say.
    spread_hz : ndarray, shape (m,)
        Standard deviation of the per-pass frequencies (ddof = 1), Hz.
    passes_used : ndarray of int, shape (m,)
        Number of passes whose fit of that mode was sound.
    bridge_frequencies_hz : ndarray, shape (m,)
        Reference (finite-element) frequencies, Hz.
    passes : tuple of BridgeIdentification
        The single passes.
    """

    identified_hz: np.ndarray
    uncertainty_hz: np.ndarray
    spread_hz: np.ndarray
    passes_used: np.ndarray
    bridge_frequencies_hz: np.ndarray
    passes: tuple = field(repr=False)

    def __post_init__(self) -> None:
        for name in ("identified_hz", "uncertainty_hz", "spread_hz", "bridge_frequencies_hz"):
            value = np.array(getattr(self, name), dtype=float).ravel()
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        used = np.array(self.passes_used, dtype=int).ravel()
        used.setflags(write=False)
        object.__setattr__(self, "passes_used", used)
        object.__setattr__(self, "passes", tuple(self.passes))

    @property
    def relative_errors(self) -> np.ndarray:
        """(identified − reference) / reference per mode, -."""
        return (self.identified_hz - self.bridge_frequencies_hz) / self.bridge_frequencies_hz

    def to_dict(self) -> dict:
        """JSON-friendly dict with the combined values and every pass."""
        return json_safe({
            "identified_hz": np.ravel(self.identified_hz).astype(float),
            "uncertainty_hz": np.ravel(self.uncertainty_hz).astype(float),
            "spread_hz": np.ravel(self.spread_hz).astype(float),
            "passes_used": [int(n) for n in self.passes_used],
            "bridge_frequencies_hz": np.ravel(self.bridge_frequencies_hz).astype(float),
            "relative_errors": np.ravel(self.relative_errors).astype(float),
            "raw_peaks_hz": [np.ravel(p.raw_peaks_hz).astype(float) for p in self.passes],
            "speeds": [float(p.speed) for p in self.passes],
            "passes": [p.to_dict() for p in self.passes],
        })


def combine_identifications(identifications: Sequence[BridgeIdentification]) -> CombinedIdentification:
    r"""Combine the identifications of several passes into one estimate with a spread.

    For each mode, over the passes whose fit is sound (finite
    :math:`\hat f_p`, standard deviation :math:`s_p`):

    .. math::

        \bar f = \frac{\sum_p \hat f_p / s_p^2}{\sum_p 1 / s_p^2},\qquad
        \mathrm{spread} = \sqrt{\frac{\sum_p (\hat f_p - \bar f_u)^2}{P - 1}},\qquad
        u = \Bigl(\textstyle\sum_p s_p^{-2}\Bigr)^{-1/2}
            \max\Bigl(1, \sqrt{\chi^2/(P - 1)}\Bigr),\quad
        \chi^2 = \sum_p \frac{(\hat f_p - \bar f)^2}{s_p^2},

    :math:`\bar f_u` the unweighted mean.  The per-pass standard deviations
    are calibrated (:func:`fit_moving_observer_modes`), so :math:`\chi^2`
    is about P − 1; passes that scatter more (model error the single pass
    does not see, different speeds) raise u by the Birge ratio
    :math:`\sqrt{\chi^2/(P-1)}`.

    Parameters
    ----------
    identifications : sequence of BridgeIdentification
        One per pass, all with the same modes.

    Returns
    -------
    CombinedIdentification
    """
    passes = tuple(identifications)
    if not passes:
        raise ParameterError("combine_identifications needs at least one pass")
    modes = passes[0].mode_numbers
    if any(p.mode_numbers.shape != modes.shape or np.any(p.mode_numbers != modes) for p in passes):
        raise ParameterError("all passes must identify the same modes")
    values = np.array([p.identified_hz for p in passes])
    stds = np.array([p.uncertainty_hz for p in passes])
    m = modes.size
    mean = np.full(m, np.nan)
    uncertainty = np.full(m, np.nan)
    spread = np.full(m, np.nan)
    used = np.zeros(m, dtype=int)
    for j in range(m):
        ok = np.isfinite(values[:, j]) & np.isfinite(stds[:, j]) & (stds[:, j] > 0)
        used[j] = int(np.count_nonzero(ok))
        if not used[j]:
            continue
        weights = 1.0 / stds[ok, j] ** 2
        mean[j] = float(np.sum(weights * values[ok, j]) / np.sum(weights))
        propagated = float(1.0 / math.sqrt(np.sum(weights)))
        if used[j] >= 2:
            spread[j] = float(np.std(values[ok, j], ddof=1))
            # Birge ratio: the passes' scatter about the mean against their own standard deviations;
            # above 1 they scatter more than their stds say (model error), and the mean's std grows with it.
            chi_square = float(np.sum(weights * (values[ok, j] - mean[j]) ** 2))
            uncertainty[j] = propagated * max(1.0, math.sqrt(chi_square / (used[j] - 1)))
        else:
            uncertainty[j] = propagated
    return CombinedIdentification(identified_hz=mean, uncertainty_hz=uncertainty, spread_hz=spread,
                                  passes_used=used, bridge_frequencies_hz=passes[0].bridge_frequencies_hz,
                                  passes=passes)


def _axle_index(name: str, index, n_axles: int) -> int:
    """``index`` as an axle number in ``[0, n_axles)``; negative counts from the last axle, as in Python."""
    if isinstance(index, bool) or not isinstance(index, (int, np.integer)):
        raise ParameterError(f"{name} must be an axle index (an integer), got {index!r}")
    if not -n_axles <= index < n_axles:
        raise ParameterError(f"{name} = {index} is not an axle of the record: it has {n_axles} axles "
                             f"(indices 0 to {n_axles - 1}, or -{n_axles} to -1 from the last)")
    return int(index) % n_axles


def _check_span_of_record(length: float, simulation) -> None:
    """Refuse a ``bridge_length`` that the record contradicts.

    A wheel is on the deck exactly where its contact point leaves the road
    profile (the deck deflects beneath it, and the deflection is zero off the
    deck), so the positions with ``contact_displacement != road_elevation``
    span the deck, to one sample. Records without that difference (all zero
    or not finite) are not checked.
    """
    positions = np.asarray(simulation.axle_position, dtype=float)
    deflection = np.abs(np.asarray(simulation.contact_displacement, dtype=float)
                        - np.asarray(simulation.road_elevation, dtype=float))
    if deflection.shape != positions.shape or not np.all(np.isfinite(deflection)) or deflection.max() <= 0.0:
        return
    on_deck = deflection > 1e-9 * deflection.max()
    seen = positions[on_deck]
    # One sample of travel (speed x time step) on each side, and round-off of the positions.
    step = float(simulation.speed) * float(np.median(np.diff(simulation.time))) if simulation.time.size > 1 else 0.0
    tolerance = 2.0 * step + 1e-6 * length
    if seen.min() < -tolerance or abs(seen.max() - length) > tolerance:
        raise MismatchError(f"bridge_length = {length!r} m contradicts the record: its wheels are on the deck from "
                            f"{max(seen.min(), 0.0):.3f} m to {seen.max():.3f} m (where the contact point leaves "
                            f"the road profile); give the span of the simulated bridge")
