r"""Bridge frequencies from the likelihood of the raw vehicle measurements.

The residual contact-point response (:mod:`vbitools.identification.moving_observer`)
differences two estimates, each with its own estimation error; from about
0.5 % sensor noise on, those independent errors bury the residual. This
module models the measurements themselves instead: one state-space model
holds

* the vehicle (its lumped model, :class:`vbitools.physics.vehicles.VehicleModel`,
  with the tyres as springs and dampers to the contact points),
* the bridge's modal coordinates :math:`y_n` seen through the mode shapes
  :math:`\phi_n(x_i(t))` at the moving contact points and driven by the
  axle loads (static plus dynamic tyre forces),
* the road as one latent input under every axle: the front axle's road
  :math:`\rho(t)` is a random process (its rate an Ornstein-Uhlenbeck
  process), and axle i sees :math:`\rho(t - \tau_i)`, :math:`\tau_i =
  a_i / v`, kept in a delay chain on the model's (decimated) time grid.

The Kalman filter of this time-varying model gives the exact Gaussian
log-likelihood of the (anti-alias filtered and decimated) measurements;
it is summed over passes and maximised over the modal frequencies and
damping ratios. The numerical Hessian of the log-likelihood at its
maximum is the observed Fisher information: its inverse is the
Cramér-Rao bound, reported as the standard deviation (from five passes on
the sandwich of the passes' scores when it is larger). A mode is reported
only where a likelihood-ratio test against the model without it passes
(false-alarm probability :data:`FALSE_ALARM`, corrected for the search
over the band) and no other lobe of the band is nearly as likely -- from
five passes on judged by the scatter of the passes' own log-likelihood
ratios, a paired t test [5], and with the sandwich standard deviation [6]
when it is the larger. See ``docs/analysis.md``.

References
----------
.. [1] F. C. Schweppe, "Evaluation of likelihood functions for Gaussian
   signals", IEEE Trans. Information Theory 11(1) (1965) 61-70.
.. [2] C. F. Van Loan, "Computing integrals involving the matrix
   exponential", IEEE Trans. Automatic Control 23(3) (1978) 395-404.
.. [3] ISO 8608:2016, Mechanical vibration -- Road surface profiles.
.. [4] R. B. Davies, "Hypothesis testing when a nuisance parameter is
   present only under the alternative", Biometrika 74(1) (1987) 33-43.
.. [5] Q. H. Vuong, "Likelihood ratio tests for model selection and
   non-nested hypotheses", Econometrica 57(2) (1989) 307-333.
.. [6] P. J. Huber, "The behavior of maximum likelihood estimates under
   nonstandard conditions", Proc. Fifth Berkeley Symposium 1 (1967) 221-233.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.optimize
import scipy.signal
import scipy.stats

from vbitools._validation import check_positive
from vbitools.errors import ParameterError
from vbitools.identification.moving_observer import BridgeIdentification, CombinedIdentification, ModalFit
from vbitools.sensing.sensors import channel_rms

__all__ = [
    "FALSE_ALARM",
    "LikelihoodFit",
    "PreparedPass",
    "prepare_pass",
    "log_likelihood",
    "identify_bridge_likelihood",
    "fit_bridge_likelihood",
    "simply_supported_shapes",
]

#: False-alarm probability of the likelihood-ratio detection test of a mode (over its whole band).
FALSE_ALARM = 0.01
#: Default half-width of each frequency search band (relative).
SEARCH_BAND = 0.2
# Damping ratios searched (the bounds of the fit), -.
_DAMPING_BOUNDS = (0.002, 0.2)
_START_DAMPING = 0.02
# Passes from which their scatter (paired rival test, sandwich std) is used: fewer give too rough a scatter.
_PAIRED_PASSES = 5
# A standard deviation above this fraction of the frequency is not sound.
_MAX_RELATIVE_STD = 0.05
# Road: ISO 8608 reference wavenumber (cycle/m) and class A geometric mean G_d(n0) (m^3).
_N0 = 0.1
_CLASS_A = 16e-6


def simply_supported_shapes(length: float, modes: int):
    r"""Mode shapes :math:`\sin(n\pi x/L)` of a simply supported span and their slopes.

    Parameters
    ----------
    length : float
        Span L, m.
    modes : int
        Number of modes.

    Returns
    -------
    list of callable
        ``shape(x, derivative=0)`` per mode: the shape (-) or its slope
        (1/m) at positions ``x`` (m); zero off the span.
    """
    length = check_positive("bridge_length", length, "m")

    def make(n: int):
        k = n * math.pi / length

        def shape(x, derivative: int = 0):
            x = np.asarray(x, dtype=float)
            on = (x >= 0.0) & (x <= length)
            value = np.sin(k * x) if derivative == 0 else k * np.cos(k * x)
            return np.where(on, value, 0.0)

        return shape

    return [make(n) for n in range(1, int(modes) + 1)]


# ---------------------------------------------------------------------------
# Passes: anti-alias filter, decimation
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class PreparedPass:
    """One pass on the model's time grid (:func:`prepare_pass`).

    Parameters
    ----------
    time : ndarray, shape (n,)
        Decimated sample times, s.
    values : ndarray, shape (n, n_channels)
        Anti-alias filtered, decimated measurements (channel units); NaN
        where missing.
    noise_scale : ndarray, shape (n_channels,)
        Standard deviation of each channel on the model grid (filtered
        sensor noise and model-error floor), channel units.
    axle_position : ndarray, shape (n, n_axles)
        Axle positions from the left support at the decimated times, m.
    speed : float
        m/s.
    axle_offsets : ndarray, shape (n_axles,)
        m behind the front axle.
    static_axle_loads : ndarray, shape (n_axles,)
        N, compression positive.
    time_step : float
        Model step h, s.
    """

    time: np.ndarray
    values: np.ndarray
    noise_scale: np.ndarray
    axle_position: np.ndarray
    speed: float
    axle_offsets: np.ndarray
    static_axle_loads: np.ndarray
    time_step: float

    def key(self) -> bytes:
        """Passes with equal keys share the covariance recursion of the Kalman filter."""
        return (np.round(self.axle_position, 6).tobytes() + np.isnan(self.values).tobytes()
                + np.float64(self.speed).tobytes())


def _get(item, *names, default=None):
    for name in names:
        if isinstance(item, Mapping) and name in item:
            return item[name]
        if hasattr(item, name):
            return getattr(item, name)
    return default


def _bridge_short_gaps(values: np.ndarray, longest: int) -> np.ndarray:
    """``values`` (n, channels) with runs of at most ``longest`` missing samples between two finite ones
    filled by linear interpolation; longer runs, and runs at either end, stay NaN."""

    out = np.array(values, dtype=float, copy=True)
    index = np.arange(out.shape[0])
    for column in out.T:
        missing = ~np.isfinite(column)
        if not missing.any() or missing.all():
            continue
        edges = np.diff(np.concatenate(([0], missing.astype(np.int8), [0])))
        starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)     # run [start, end)
        short = (ends - starts <= longest) & (starts > 0) & (ends < column.size)
        if not short.any():
            continue
        fill = np.zeros(column.size, bool)
        for start, end in zip(starts[short], ends[short]):
            fill[start:end] = True
        column[fill] = np.interp(index[fill], index[~missing], column[~missing])
    return out


def prepare_pass(item, *, decimation: int, noise_std, floor: float = 1e-3) -> PreparedPass:
    """Anti-alias filter and decimate one pass.

    Gaps of at most ``decimation // 4`` missing samples between finite ones
    are bridged by linear interpolation before the filter; a decimated
    sample whose filter window reaches a longer gap (or the record's ends)
    is missing (NaN).

    Parameters
    ----------
    item : object or mapping, or (crossing, measurements)
        With ``time`` (s), ``measurements`` (n, n_channels) (or
        ``values``), ``axle_position`` (n, n_axles) m, ``speed`` m/s,
        ``axle_offsets`` m, ``static_axle_loads`` N.
    decimation : int
        Keep every ``decimation``-th sample after a zero-phase FIR low-pass
        at 0.8 of the new Nyquist frequency.
    noise_std : array_like, shape (n_channels,)
        Sensor noise standard deviation per channel at the recorded rate.
    floor : float
        Model-error floor added to each channel's noise, as a fraction of
        the channel's RMS, -.
    """
    if isinstance(item, tuple) and len(item) == 2:
        crossing, measured = item
    else:
        crossing = measured = item
    time = np.asarray(_get(crossing, "time"), dtype=float)
    values = measured if isinstance(measured, np.ndarray) else _get(measured, "measurements", "values")
    if hasattr(values, "values") and not isinstance(values, np.ndarray):
        values = values.values
    values = np.asarray(values, dtype=float)
    if values.ndim == 1:
        values = values[:, None]
    if time.ndim != 1 or values.shape[0] != time.size:
        raise ParameterError(f"measurements must be (len(time), n_channels) = ({time.size}, ...), got "
                             f"{values.shape}")
    positions = np.asarray(_get(crossing, "axle_position"), dtype=float)
    if positions.ndim != 2 or positions.shape[0] != time.size:
        raise ParameterError(f"axle_position must be ({time.size}, n_axles) m, got {positions.shape}")
    speed = check_positive("speed", float(_get(crossing, "speed")), "m/s")
    offsets = np.asarray(_get(crossing, "axle_offsets"), dtype=float).reshape(-1)
    loads = np.asarray(_get(crossing, "static_axle_loads"), dtype=float).reshape(-1)
    if offsets.size != positions.shape[1] or loads.size != positions.shape[1]:
        raise ParameterError(f"axle_offsets and static_axle_loads need {positions.shape[1]} entries (axles), "
                             f"got {offsets.size} and {loads.size}")
    sigma = np.asarray(noise_std, dtype=float).reshape(-1)
    if sigma.size != values.shape[1] or np.any(sigma < 0) or not np.all(np.isfinite(sigma)):
        raise ParameterError(f"noise_std must be {values.shape[1]} non-negative numbers (channel units), "
                             f"got {noise_std!r}")
    dt = float(np.median(np.diff(time)))
    r = int(decimation)
    if r > 1:
        taps = scipy.signal.firwin(40 * r + 1, 0.5 / r)      # cutoff half the new Nyquist frequency
        # Short gaps (a quarter of a model step at most, as scattered empty cells are) are bridged by linear
        # interpolation: below the filter's cutoff, a quarter of the new sampling rate, a straight line over
        # h/4 misses the signal by less than 1 - cos(pi/8) = 8 % of its amplitude there, on a few samples
        # of the filter's 40 r; otherwise every filtered sample within 20 r of an empty cell would be lost.
        bridged = _bridge_short_gaps(values, max(1, r // 4))
        missing = ~np.isfinite(bridged)
        filled = np.where(missing, 0.0, bridged)
        filtered = scipy.signal.fftconvolve(filled, taps[:, None], mode="same", axes=0)
        touched = scipy.signal.fftconvolve(missing.astype(float), np.abs(taps)[:, None], mode="same", axes=0)
        filtered[touched > 1e-9] = np.nan
        half = 20 * r
        filtered[:half] = np.nan
        filtered[-half:] = np.nan
        gain = float(np.sum(taps ** 2))
    else:
        filtered, gain = values.copy(), 1.0
    keep = slice(0, None, r)
    decimated = filtered[keep]
    rms = channel_rms(values)
    scale = np.sqrt(sigma ** 2 * gain + (floor * rms) ** 2)
    scale = np.where(scale > 0, scale, 1.0)
    return PreparedPass(time=time[keep], values=decimated, noise_scale=scale,
                        axle_position=positions[keep], speed=speed, axle_offsets=offsets,
                        static_axle_loads=loads, time_step=dt * r)


# ---------------------------------------------------------------------------
# The model
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class _Structure:
    """Everything of the state-space model that does not depend on the bridge parameters."""

    n_v: int                # vehicle DOFs
    n_axles: int
    n_modes: int
    n_head: int             # [q, dq, y, dy, rho, drho] (rho one step ahead of the front axle)
    n_state: int            # head + delay chain
    M_inv: np.ndarray
    K_tot: np.ndarray
    C_tot: np.ndarray
    W: np.ndarray
    k_t: np.ndarray
    c_t: np.ndarray
    H_acc: np.ndarray       # selects measured DOF accelerations (rows)
    H_el: np.ndarray        # elongation rows of Psi (n_el, n_v + n_axles)
    delays: np.ndarray      # per axle, lag of its road in steps (float, >= 1)
    road_corner: float      # rad/s
    road_intensity: float   # m^2/s (two-sided intensity of d rho/dt at low frequency)

    def lag(self, j: int) -> tuple[int, int]:
        """State indices of (rho, drho) j steps ago (0 = now, in the head)."""
        if j == 0:
            return self.n_head - 2, self.n_head - 1
        base = self.n_head + 2 * (j - 1)
        return base, base + 1

    def delayed_road(self, axle: int, lag_offset: int, h: float) -> np.ndarray:
        """Map (2, n_state) from the state to (rho, drho) at t - tau_axle + lag_offset*h... (Hermite)."""
        position = self.delays[axle] - lag_offset      # steps back from now
        out = np.zeros((2, self.n_state))
        j = int(math.floor(position + 1e-9))
        frac = position - j
        if frac < 1e-9:
            a, b = self.lag(j)
            out[0, a] = 1.0
            out[1, b] = 1.0
            return out
        # between lag j+1 (s = 0) and lag j (s = 1): s = 1 - frac
        s = 1.0 - frac
        a0, b0 = self.lag(j + 1)
        a1, b1 = self.lag(j)
        h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
        d00, d10, d01, d11 = 6 * s**2 - 6 * s, 3 * s**2 - 4 * s + 1, -6 * s**2 + 6 * s, 3 * s**2 - 2 * s
        out[0, a0] += h00
        out[0, b0] += h10 * h
        out[0, a1] += h01
        out[0, b1] += h11 * h
        out[1, a0] += d00 / h
        out[1, b0] += d10
        out[1, a1] += d01 / h
        out[1, b1] += d11
        return out


def _structure(vehicle, channels, n_modes, h, speed, offsets, road_corner, road_intensity) -> _Structure:
    M = np.asarray(vehicle.mass_matrix, float)
    K = np.asarray(vehicle.stiffness_matrix, float)
    C = np.asarray(vehicle.damping_matrix, float)
    W = np.asarray(vehicle.contact_matrix, float)
    k_t = np.asarray(vehicle.tyre_stiffness, float)
    c_t = np.asarray(vehicle.tyre_damping, float)
    n_v, n_axles = W.shape
    dofs = list(vehicle.dof_names)
    suspensions = list(vehicle.suspension_names)
    psi = np.asarray(vehicle.elongation_matrix, float)
    acc_rows, el_rows = [], []
    for name in channels:
        if name.endswith("_acceleration") and name[:-len("_acceleration")] in dofs:
            row = np.zeros(n_v)
            row[dofs.index(name[:-len("_acceleration")])] = 1.0
            acc_rows.append((len(acc_rows) + len(el_rows), row))
        elif name.endswith("_elongation") and name[:-len("_elongation")] in suspensions:
            el_rows.append((len(acc_rows) + len(el_rows), psi[suspensions.index(name[:-len("_elongation")])]))
        else:
            raise ParameterError(f"channels: {name!r} is neither '<dof>_acceleration' of {dofs} nor "
                                 f"'<suspension>_elongation' of {suspensions}")
    order = [i for i, _ in acc_rows] + [i for i, _ in el_rows]
    if order != list(range(len(channels))):
        raise ParameterError("channels must list the accelerations first, then the elongations "
                             f"(as vbitools.sensing.sensors does), got {list(channels)!r}")
    # The head holds the road one step ahead of the front axle, so every axle's road over a step is the
    # cubic Hermite path between two stored (rho, drho) nodes: axle i reads lag tau_i / h + 1.
    delays = np.asarray(offsets, float) / speed / h + 1.0
    chain = int(math.floor(float(np.max(delays)) + 1e-9)) + 1
    n_head = 2 * n_v + 2 * n_modes + 2
    return _Structure(n_v=n_v, n_axles=n_axles, n_modes=n_modes, n_head=n_head, n_state=n_head + 2 * chain,
                      M_inv=np.linalg.inv(M), K_tot=K + W @ np.diag(k_t) @ W.T, C_tot=C + W @ np.diag(c_t) @ W.T,
                      W=W, k_t=k_t, c_t=c_t,
                      H_acc=np.array([row for _, row in acc_rows]).reshape(-1, n_v),
                      H_el=np.array([row for _, row in el_rows]).reshape(-1, n_v + n_axles),
                      delays=delays, road_corner=float(road_corner), road_intensity=float(road_intensity))


def _contact_maps(st: _Structure, phi, dphi, v, road):
    """Linear maps (n_axles, n_state) of u_cp and du_cp from the state, given road maps per axle."""
    n_v, m = st.n_v, st.n_modes
    iy = 2 * n_v
    u = np.zeros((st.n_axles, st.n_state))
    du = np.zeros((st.n_axles, st.n_state))
    u[:, iy:iy + m] = phi
    du[:, iy + m:iy + 2 * m] = phi
    du[:, iy:iy + m] += v * dphi
    for i in range(st.n_axles):
        u[i] += road[i][0]
        du[i] += road[i][1]
    return u, du


def _road_now(st: _Structure, h: float):
    """(rho, drho) maps of each axle at the current time (front from the head, others from the chain)."""
    maps = []
    for i in range(st.n_axles):
        maps.append(st.delayed_road(i, 0, h))
    return maps


@dataclass(frozen=True)
class _Grid:
    """Per-step shape values of a pass group (independent of the bridge parameters)."""

    phi: np.ndarray         # (n, n_axles, m) at the samples
    dphi: np.ndarray
    phi_mid: np.ndarray     # (n-1, n_axles, m) at the step midpoints
    dphi_mid: np.ndarray
    H: np.ndarray           # (n, n_channels, n_state) measurement maps
    # known tyre force (n-1, n_axles) of the truncated modes' static deflection, N, at the step midpoints
    residual_force: np.ndarray | None = None
    offset: np.ndarray | None = None          # (n, n_channels) its share of the measurements


def _residual_deflection(positions, loads, length, numbers, inv_stiffness):
    r"""Static deflection (n, n_axles) m under the axles from the sine modes left out of the model.

    Mode ``numbers[j]`` has :math:`1 / (m_n \omega_n^2)` = ``inv_stiffness[j]`` (m/N); upward positive (the
    loads push down).
    """
    x = np.asarray(positions, dtype=float)
    on = (x >= 0.0) & (x <= length)
    out = np.zeros(x.shape)
    for n, flexibility in zip(numbers, inv_stiffness):
        shape = np.where(on, np.sin(n * np.pi * x / length), 0.0)
        out -= flexibility * shape * (shape @ np.asarray(loads, dtype=float))[:, None]
    return out


def _grid(st: _Structure, shapes, positions: np.ndarray, v: float, h: float) -> _Grid:
    n = positions.shape[0]
    mid = 0.5 * (positions[1:] + positions[:-1])
    phi = np.stack([shape(positions) for shape in shapes], axis=-1)
    dphi = np.stack([shape(positions, 1) for shape in shapes], axis=-1)
    phi_mid = np.stack([shape(mid) for shape in shapes], axis=-1)
    dphi_mid = np.stack([shape(mid, 1) for shape in shapes], axis=-1)
    road = _road_now(st, h)
    n_v = st.n_v
    rows_acc = st.H_acc.shape[0]
    H = np.zeros((n, rows_acc + st.H_el.shape[0], st.n_state))
    q = np.zeros((n_v, st.n_state))
    q[:, :n_v] = np.eye(n_v)
    dq = np.zeros((n_v, st.n_state))
    dq[:, n_v:2 * n_v] = np.eye(n_v)
    for k in range(n):
        u, du = _contact_maps(st, phi[k], dphi[k], v, road)
        acc = st.M_inv @ (-st.C_tot @ dq - st.K_tot @ q + st.W @ (st.k_t[:, None] * u + st.c_t[:, None] * du))
        H[k, :rows_acc] = st.H_acc @ acc
        H[k, rows_acc:] = st.H_el[:, :n_v] @ q + st.H_el[:, n_v:] @ u
    return _Grid(phi=phi, dphi=dphi, phi_mid=phi_mid, dphi_mid=dphi_mid, H=H)


def _continuous(st: _Structure, phi, dphi, v, omega, zeta, inv_mass, static_loads, extra=None):
    """Plant matrices on [q, dq, y, dy]: A, B (road inputs rho_i, drho_i of every axle), b (static loads)."""
    n_v, m = st.n_v, st.n_modes
    n_p = 2 * n_v + 2 * m
    iq, idq, iy, idy = 0, n_v, 2 * n_v, 2 * n_v + m
    A = np.zeros((n_p, n_p))
    A[iq:iq + n_v, idq:idq + n_v] = np.eye(n_v)
    A[iy:iy + m, idy:idy + m] = np.eye(m)
    # lambda = k_t (phi y + rho - W^T q) + c_t (phi dy + v dphi y + drho - W^T dq)
    lam = np.zeros((st.n_axles, n_p))
    lam[:, iq:iq + n_v] = -st.k_t[:, None] * st.W.T
    lam[:, idq:idq + n_v] = -st.c_t[:, None] * st.W.T
    lam[:, iy:iy + m] = st.k_t[:, None] * phi + st.c_t[:, None] * v * dphi
    lam[:, idy:idy + m] = st.c_t[:, None] * phi
    lam_road = np.zeros((st.n_axles, 2 * st.n_axles))     # lambda from (rho_i, drho_i)
    for i in range(st.n_axles):
        lam_road[i, 2 * i] = st.k_t[i]
        lam_road[i, 2 * i + 1] = st.c_t[i]
    # m q'' + c q' + k q = W lambda (suspension only: the tyres are in lambda)
    A[idq:idq + n_v, iq:iq + n_v] = -st.M_inv @ (st.K_tot - st.W @ np.diag(st.k_t) @ st.W.T)
    A[idq:idq + n_v, idq:idq + n_v] = -st.M_inv @ (st.C_tot - st.W @ np.diag(st.c_t) @ st.W.T)
    A[idq:idq + n_v] += st.M_inv @ st.W @ lam
    bridge_force = -(inv_mass[:, None] * phi.T)            # (m, n_axles): y'' per unit (upward-positive) load
    A[idy:idy + m] += bridge_force @ lam
    A[idy:idy + m, iy:iy + m] -= np.diag(omega ** 2)
    A[idy:idy + m, idy:idy + m] -= np.diag(2 * zeta * omega)
    B = np.zeros((n_p, 2 * st.n_axles))
    B[idq:idq + n_v] = st.M_inv @ st.W @ lam_road
    B[idy:idy + m] = bridge_force @ lam_road
    b = np.zeros(n_p)
    b[idy:idy + m] = bridge_force @ static_loads
    if extra is not None:           # known tyre force of the left-out modes' static deflection
        b[idq:idq + n_v] += st.M_inv @ st.W @ extra
        b[idy:idy + m] += bridge_force @ extra
    return A, B, b


# Hermite basis as polynomials in s (columns: s^0..s^3) for (rho0, h drho0, rho1, h drho1), and its derivative.
_HERMITE = np.array([[1, 0, -3, 2], [0, 1, -2, 1], [0, 0, 3, -2], [0, 0, -1, 1]], dtype=float)
_HERMITE_D = np.array([[0, -6, 6, 0], [1, -4, 3, 0], [0, 6, -6, 0], [0, -2, 3, 0]], dtype=float)


def _discrete_step(st, A, B, b, h, start_maps, end_maps):
    """Plant rows (n_p x n_state) and static input (n_p,) of one step: exact for the cubic road path."""
    n_p = A.shape[0]
    n_in = B.shape[1] + 1
    size = n_p + 4 * n_in
    Mx = np.zeros((size, size))
    Mx[:n_p, :n_p] = A * h
    Mx[:n_p, n_p:n_p + n_in] = np.column_stack([B, b]) * h
    for j in range(3):
        Mx[n_p + j * n_in:n_p + (j + 1) * n_in, n_p + (j + 1) * n_in:n_p + (j + 2) * n_in] = np.eye(n_in)
    E = scipy.linalg.expm(Mx)
    gammas = np.stack([math.factorial(j) * E[:n_p, n_p + j * n_in:n_p + (j + 1) * n_in] for j in range(4)])
    F = np.zeros((n_p, st.n_state))
    F[:, :n_p] = E[:n_p, :n_p]
    u = gammas[0][:, -1].copy()               # static loads (constant over the step)
    for i in range(st.n_axles):
        e0, e1 = start_maps[i], end_maps[i]
        nodes = np.vstack([e0[0], h * e0[1], e1[0], h * e1[1]])        # (4, n_state)
        coeff_rho = _HERMITE.T @ nodes                                  # (4 powers, n_state)
        coeff_drho = (_HERMITE_D.T @ nodes) / h
        F += np.einsum("pn,ps->ns", gammas[:, :, 2 * i], coeff_rho) \
            + np.einsum("pn,ps->ns", gammas[:, :, 2 * i + 1], coeff_drho)
    return F, u


def _road_generator(st: _Structure, h: float):
    """Transition (2x2) and covariance (2x2) of (rho, drho) over one step (exact OU discretisation)."""
    a = np.array([[0.0, 1.0], [0.0, -st.road_corner]])
    q = st.road_intensity * st.road_corner ** 2          # white-noise intensity driving drho
    V = np.zeros((4, 4))
    V[:2, :2] = -a * h
    V[:2, 2:] = np.array([[0.0, 0.0], [0.0, q]]) * h
    V[2:, 2:] = a.T * h
    EV = scipy.linalg.expm(V)
    Fr = EV[2:, 2:].T
    Q = Fr @ EV[:2, 2:]
    return Fr, 0.5 * (Q + Q.T)


def _transition(st: _Structure, grid: _Grid, k: int, v, h, omega, zeta, inv_mass, static_loads, cache):
    """Plant rows F_p (n_p x n_state) and static input u_p of step k -> k+1 (cached off the span)."""
    phi, dphi = grid.phi_mid[k], grid.dphi_mid[k]
    extra = None if grid.residual_force is None else grid.residual_force[k]
    off = not (np.any(phi) or np.any(dphi) or (extra is not None and np.any(extra)))
    if off and "off" in cache:
        return cache["off"]
    if "start" not in cache:
        cache["start"] = [st.delayed_road(i, 0, h) for i in range(st.n_axles)]
        cache["end"] = [st.delayed_road(i, 1, h) for i in range(st.n_axles)]
    A, B, b = _continuous(st, phi, dphi, v, omega, zeta, inv_mass, static_loads, extra)
    out = _discrete_step(st, A, B, b, h, cache["start"], cache["end"])
    if off:
        cache["off"] = out
    return out


def _shift_source(st: _Structure) -> np.ndarray:
    """For the rows after the plant: the state index each comes from (road generator rows: itself)."""
    n_p = st.n_head - 2
    source = np.arange(st.n_state)
    for j in range(1, (st.n_state - st.n_head) // 2 + 1):
        a1, c1 = st.lag(j)
        a0, c0 = st.lag(j - 1)
        source[a1], source[c1] = a0, c0
    return source[n_p:]


def _propagate(P, X, F_p, u_p, Fr, Qr, source, n_p):
    """P <- F P F^T + Q and X <- F X + u for the structured F (plant rows, road generator, shift)."""
    T = np.empty_like(P)
    T[:n_p] = F_p @ P
    T[n_p:] = P[source]
    T[n_p:n_p + 2] = Fr @ P[n_p:n_p + 2]
    out = np.empty_like(P)
    out[:, :n_p] = T @ F_p.T
    out[:, n_p:] = T[:, source]
    out[:, n_p:n_p + 2] = T[:, n_p:n_p + 2] @ Fr.T
    out[n_p:n_p + 2, n_p:n_p + 2] += Qr
    Xn = np.empty_like(X)
    Xn[:n_p] = F_p @ X + u_p[:, None]
    Xn[n_p:] = X[source]
    Xn[n_p:n_p + 2] = Fr @ X[n_p:n_p + 2]
    return 0.5 * (out + out.T), Xn


def _initial(st: _Structure):
    """Prior mean and covariance before the warm-up: vehicle loose, bridge at rest, road diffuse."""
    N = st.n_state
    P = np.zeros((N, N))
    n_v = st.n_v
    P[:n_v, :n_v] = np.eye(n_v) * 1e-4
    P[n_v:2 * n_v, n_v:2 * n_v] = np.eye(n_v) * 1e-2
    ir, idr = st.lag(0)
    P[ir, ir] = 1e-4
    P[idr, idr] = st.road_intensity * st.road_corner / 2.0
    for j in range(1, (N - st.n_head) // 2 + 1):
        a, c = st.lag(j)
        P[a, a] = 1e-4
        P[c, c] = P[idr, idr]
    return np.zeros(N), P


# ---------------------------------------------------------------------------
# The likelihood
# ---------------------------------------------------------------------------


@dataclass
class _Problem:
    structure: _Structure
    groups: list            # [(grid, Y (n, n_ch, P), h, v, static_loads, n_warm)]
    shapes: list
    modal_mass: np.ndarray
    evaluations: int = 0
    members: list = None    # per group, the indices of its passes in the order given


def _setup(passes: Sequence[PreparedPass], vehicle, channels, shapes, modal_mass, road_corner, road_roughness,
           residual=None):
    first = passes[0]
    h, v = first.time_step, first.speed
    indices = {}          # group key -> the indices of its passes, in the order given
    for index, p in enumerate(passes):
        shared = math.isclose(p.time_step, h, rel_tol=1e-9) and math.isclose(p.speed, v, rel_tol=1e-12)
        indices.setdefault(p.key() if shared else id(p), []).append(index)
    groups = {key: [passes[i] for i in members] for key, members in indices.items()}
    st_cache = {}
    out = []
    structure = None
    for members in groups.values():
        p0 = members[0]
        skey = (p0.time_step, p0.speed, tuple(p0.axle_offsets))
        if skey not in st_cache:
            st_cache[skey] = _structure(vehicle, channels, len(shapes), p0.time_step, p0.speed, p0.axle_offsets,
                                        road_corner, 2 * math.pi ** 2 * road_roughness * _N0 ** 2 * p0.speed)
        st = st_cache[skey]
        structure = structure or st
        grid = _grid(st, shapes, p0.axle_position, p0.speed, p0.time_step)
        scale = np.mean([m.noise_scale for m in members], axis=0)       # one R for the shared recursion
        residual_force = offset = None
        if residual is not None:
            length, numbers, inv_stiffness = residual
            deflection = _residual_deflection(p0.axle_position, p0.static_axle_loads, length, numbers, inv_stiffness)
            rate = np.gradient(deflection, p0.time_step, axis=0)
            force = st.k_t * deflection + st.c_t * rate              # tyre force it adds, N
            residual_force = 0.5 * (force[1:] + force[:-1])
            n_v = st.n_v
            acc = (st.M_inv @ st.W @ force.T).T                       # (n, n_v)
            offset = np.column_stack([acc @ st.H_acc.T, deflection @ st.H_el[:, n_v:].T]) / scale
        grid = _Grid(phi=grid.phi, dphi=grid.dphi, phi_mid=grid.phi_mid, dphi_mid=grid.dphi_mid,
                     H=grid.H / scale[None, :, None], residual_force=residual_force, offset=offset)
        Y = np.stack([m.values / scale for m in members], axis=-1)
        out.append((st, grid, Y, p0.time_step, p0.speed, p0.static_axle_loads))
    return _Problem(structure=structure, groups=out, shapes=list(shapes), modal_mass=np.asarray(modal_mass, float),
                    members=list(indices.values()))


def _group_log_likelihood(st, grid, Y, h, v, loads, omega, zeta, inv_mass, record=None) -> np.ndarray:
    """Log-likelihood of each pass of a group (shape (P,)), one shared covariance recursion."""
    cache = {}
    x, P = _initial(st)
    X = np.repeat(x[:, None], Y.shape[2], axis=1)
    n_p = st.n_head - 2
    source = _shift_source(st)
    Fr, Qr = _road_generator(st, h)
    # warm-up: fill the delay chain with road consistent with the front axle's (no bridge, no data)
    warm = int(math.ceil(float(np.max(st.delays)))) + 1
    zero = np.zeros((1,) + grid.phi.shape[1:])
    F_p, u_p = _transition(st, _Grid(zero, zero, zero, zero, grid.H[:1]), 0, v, h, omega, zeta, inv_mass,
                           np.zeros_like(loads), {})
    for _ in range(warm):
        P, X = _propagate(P, X, F_p, u_p, Fr, Qr, source, n_p)
    n_bridge = 2 * st.n_v
    m = st.n_modes
    P[n_bridge:n_bridge + 2 * m] = 0.0          # the bridge is at rest before the vehicle arrives
    P[:, n_bridge:n_bridge + 2 * m] = 0.0
    total = np.zeros(Y.shape[2])
    n = Y.shape[0]
    for k in range(n):
        y = Y[k]
        seen = np.isfinite(y[:, 0])
        if np.any(seen):
            H = grid.H[k][seen]
            PHt = P @ H.T
            S = H @ PHt + np.eye(H.shape[0])
            S_inv = np.linalg.inv(S)
            sign, logdet = np.linalg.slogdet(S)
            e = y[seen] - H @ X
            if grid.offset is not None:
                e = e - grid.offset[k][seen][:, None]
            if record is not None:
                record.append((k, seen, e / np.sqrt(np.diag(S))[:, None]))
            gain = PHt @ S_inv
            X = X + gain @ e
            P = P - gain @ PHt.T
            total -= 0.5 * (logdet + H.shape[0] * math.log(2 * math.pi) + np.sum(e * (S_inv @ e), axis=0))
        if k < n - 1:
            F_p, u_p = _transition(st, grid, k, v, h, omega, zeta, inv_mass, loads, cache)
            P, X = _propagate(P, X, F_p, u_p, Fr, Qr, source, n_p)
    return total


def log_likelihood(problem: _Problem, frequencies, damping_ratios, *, active=None, per_pass: bool = False):
    """Gaussian log-likelihood of the prepared passes for given modal parameters.

    Parameters
    ----------
    problem : the set-up passes (internal, from :func:`identify_bridge_likelihood`).
    frequencies : array_like, shape (m,)
        Undamped natural frequencies, Hz.
    damping_ratios : array_like, shape (m,)
        -.
    active : array_like of bool, optional
        Modes in the model; an inactive mode is decoupled (the "no mode" model).
    per_pass : bool
        Return the log-likelihood of each pass (ndarray, in the order of
        the passes) instead of their sum (float).
    """
    omega = 2 * np.pi * np.asarray(frequencies, float)
    zeta = np.asarray(damping_ratios, float)
    inv_mass = 1.0 / problem.modal_mass
    if active is not None:
        inv_mass = np.where(np.asarray(active, bool), inv_mass, 0.0)
    problem.evaluations += 1
    parts = [_group_log_likelihood(st, grid, Y, h, v, loads, omega, zeta, inv_mass)
             for st, grid, Y, h, v, loads in problem.groups]
    if not per_pass:
        return float(sum(float(np.sum(part)) for part in parts))
    out = np.empty(sum(part.size for part in parts))
    for part, members in zip(parts, problem.members):
        out[members] = part
    return out


# ---------------------------------------------------------------------------
# The fit
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class LikelihoodFit:
    """Result of :func:`fit_bridge_likelihood`.

    Parameters
    ----------
    frequencies : ndarray, shape (m,)
        Maximum-likelihood undamped natural frequencies, Hz.
    frequency_std : ndarray, shape (m,)
        Standard deviations, Hz: the Cramér-Rao bound (inverse observed Fisher
        information), or from five passes on the sandwich of the passes'
        scores where it is larger.
    damping_ratios, damping_ratio_std : ndarray, shape (m,)
        -.
    log_likelihood : float
        At the maximum (sum over passes), -.
    statistic : ndarray, shape (m,)
        Likelihood-ratio statistic 2 (l_max - l_without_mode) of each mode.
    threshold : ndarray, shape (m,)
        Detection threshold 2 ln(N/p) of each mode.
    at_band_edge : ndarray of bool, shape (m,)
    reference_frequencies : ndarray, shape (m,)
        Centres of the search bands, Hz.
    sample_rate : float
        Model sampling rate after decimation, Hz.
    passes : int
    samples : int
        Decimated samples summed over passes.
    evaluations : int
        Likelihood evaluations used.
    window : tuple of float
        First and last decimated time of the first pass, s.
    ambiguous : ndarray of bool, shape (m,)
        Another lobe of the band's scan, beyond half the sideband spacing
        n v/(2L), is within 2 ln(1/p) of the maximum (2 x log-likelihood),
        or (five passes or more) is not ruled out by the passes' paired
        t test (``rival_statistic``).
    rival_statistic : ndarray, shape (m,)
        Smallest t statistic over the rival lobes of the passes' paired
        log-likelihood ratios (``inf`` with fewer than five passes or no
        rival).
    """

    frequencies: np.ndarray
    frequency_std: np.ndarray
    damping_ratios: np.ndarray
    damping_ratio_std: np.ndarray
    log_likelihood: float
    statistic: np.ndarray
    threshold: np.ndarray
    at_band_edge: np.ndarray
    reference_frequencies: np.ndarray
    sample_rate: float
    passes: int
    samples: int
    evaluations: int
    window: tuple
    ambiguous: np.ndarray = None
    rival_statistic: np.ndarray = None

    @property
    def detected(self) -> np.ndarray:
        """Modes whose likelihood-ratio statistic reaches the threshold (bool)."""
        return self.statistic >= self.threshold

    @property
    def sound(self) -> np.ndarray:
        """Detected, inside the band, not ambiguous and with a standard deviation below 5 % (bool)."""
        std = np.where(np.isfinite(self.frequency_std), self.frequency_std, np.inf)
        ambiguous = np.zeros(self.frequencies.shape, bool) if self.ambiguous is None else self.ambiguous
        return self.detected & ~self.at_band_edge & ~ambiguous & (std <= _MAX_RELATIVE_STD * self.frequencies)


def _mode_shapes(count, bridge_length, mode_shapes, modal_mass, mass_per_length, bridge):
    """Shapes (callables) and modal masses (kg) from the arguments."""
    if mode_shapes is not None:
        shapes = list(mode_shapes)
        if len(shapes) < count:
            raise ParameterError(f"mode_shapes holds {len(shapes)} shapes; {count} modes were asked for")
        shapes = shapes[:count]
        if modal_mass is None:
            raise ParameterError("modal_mass (kg) is needed with mode_shapes (1 for mass-normalised shapes)")
    else:
        shapes = simply_supported_shapes(bridge_length, count)
        if modal_mass is None:
            if mass_per_length is None and bridge is not None:
                mass_per_length = getattr(bridge, "mass_per_length", None)
            if mass_per_length is None:
                raise ParameterError("give modal_mass (kg) or mass_per_length (kg/m) of the bridge")
            modal_mass = check_positive("mass_per_length", mass_per_length, "kg/m") * bridge_length / 2.0
    mass = np.broadcast_to(np.asarray(modal_mass, dtype=float), (count,)).copy()
    if np.any(~np.isfinite(mass)) or np.any(mass <= 0):
        raise ParameterError(f"modal_mass must be positive and finite, got {modal_mass!r} kg")
    return shapes, mass


def fit_bridge_likelihood(passes, *, vehicle_model, channels, noise_std, reference_frequencies, bridge_length=None,
                          mode_shapes=None, modal_mass=None, mass_per_length=None, search_band: float = SEARCH_BAND,
                          decimation: int | None = None, road_roughness: float = _CLASS_A,
                          model_floor: float = 1e-3, false_alarm: float = FALSE_ALARM, scan_points: int = 17,
                          residual_modes: int = 40,
                          progress: Callable[[float], object] | None = None) -> LikelihoodFit:
    r"""Maximise the likelihood of the raw measurements of several passes over the modal parameters.

    Modes are fitted in ascending order: mode j in the model of modes 1..j
    (the lower ones at their estimates, the higher ones as their static
    deflection), on the grid mode j needs; a scan of its band, then bounded
    Brent refinement of :math:`f_j`, :math:`\ln\zeta_j` and :math:`f_j`.

    Parameters
    ----------
    passes : sequence
        The passes, as for :func:`identify_bridge_likelihood`.
    vehicle_model : vbitools.physics.vehicles.VehicleModel
        The vehicle's physical lumped model.
    channels : sequence of str
        Channel names, accelerations first, then elongations.
    noise_std : array_like, shape (n_channels,)
        Sensor noise standard deviation per channel at the recorded rate.
    reference_frequencies : array_like, shape (m,)
        Centres of the search bands :math:`[1 - b, 1 + b] f_{ref}`, Hz.
    bridge_length : float, optional
        Span L, m.
    mode_shapes : sequence of callable, optional
        ``shape(x, derivative)`` per mode; default sine shapes.
    modal_mass : float or array_like, optional
        kg per mode.
    mass_per_length : float, optional
        kg/m.
    search_band : float
        Relative half-width b of the bands.
    decimation : int, optional
        Decimation factor for every mode (default: per mode, see
        :func:`identify_bridge_likelihood`).
    road_roughness : float
        ISO 8608 :math:`G_d(n_0)` of the road model, m^3.
    model_floor : float
        Model-error floor, fraction of each channel's RMS.
    false_alarm : float
        False-alarm probability of the detection test.
    scan_points : int
        Points of the scan of each band.
    residual_modes : int
        Sine modes above the fitted ones kept as static deflection (0: none;
        used with the default shapes only).
    progress : callable, optional
        ``progress(fraction)``.

    Returns
    -------
    LikelihoodFit
    """
    items = list(passes)
    if not items:
        raise ParameterError("passes must hold at least one pass")
    reference = np.asarray(reference_frequencies, dtype=float).reshape(-1)
    if reference.size == 0 or np.any(~np.isfinite(reference)) or np.any(reference <= 0):
        raise ParameterError(f"reference_frequencies must be positive and finite, got {reference_frequencies!r} Hz")
    band = float(search_band)
    if not 0.0 < band < 0.5:
        raise ParameterError(f"search_band must lie in (0, 0.5) (relative), got {search_band!r}")
    first = items[0][0] if isinstance(items[0], tuple) else items[0]
    if bridge_length is None:
        bridge_length = _get(first, "bridge_length")
        if bridge_length is None and _get(first, "bridge") is not None:
            bridge_length = getattr(_get(first, "bridge"), "length", None)
    length = check_positive("bridge_length", bridge_length, "m")
    m = reference.size
    shapes, mass = _mode_shapes(m, length, mode_shapes, modal_mass, mass_per_length, _get(first, "bridge"))
    time = np.asarray(_get(first, "time"), dtype=float)
    speed = float(_get(first, "speed"))
    duration = (length + float(np.max(np.asarray(_get(first, "axle_offsets"), dtype=float)))) / speed
    dt = float(np.median(np.diff(time)))
    lo, hi = reference * (1 - band), reference * (1 + band)
    f = reference.copy()
    z = np.full(m, _START_DAMPING)
    f_std = np.full(m, np.nan)
    z_std = np.full(m, np.nan)
    statistic = np.full(m, np.nan)
    calls = [0]
    budget = m * (scan_points + 45)
    best = -np.inf
    rates = []
    rival = np.full(m, -np.inf)
    rival_t = np.full(m, np.inf)
    ambiguous = np.zeros(m, dtype=bool)
    samples = 0
    window = (float("nan"), float("nan"))
    # Mode by mode, ascending: mode j is fitted in the model of modes 1..j (the lower ones at their estimates,
    # the higher ones as static deflection), on a grid fast enough for mode j alone.
    for j in range(m):
        if decimation is None:
            # the model grid keeps up to a quarter of its rate: the top of band j plus its sidebands and 3 Hz
            top = float(reference[j] * (1 + band) + (j + 1) * speed / (2 * length)) + 3.0
            r = max(1, int(1.0 / (dt * 4.0 * top)))
        else:
            r = int(decimation)
        prepared = [prepare_pass(item, decimation=r, noise_std=noise_std, floor=model_floor) for item in items]
        residual = None
        if mode_shapes is None and residual_modes > 0:
            # static deflection of the sine modes left out, omega_n = n^2 omega_1 (uniform simply supported span)
            numbers = np.arange(j + 2, j + 2 + int(residual_modes))
            omega_1 = 2 * math.pi * float(reference[0])
            residual = (length, numbers, 1.0 / (mass[0] * (numbers ** 2 * omega_1) ** 2))
        problem = _setup(prepared, vehicle_model, tuple(channels), shapes[:j + 1], mass[:j + 1],
                         2 * math.pi / (4.0 * prepared[0].time_step), road_roughness, residual)
        rates.append(1.0 / prepared[0].time_step)
        samples = int(sum(p.time.size for p in prepared))
        window = (float(prepared[0].time[0]), float(prepared[0].time[-1]))

        memo = {}

        def ll(fj, zj, active=True, j=j, problem=problem, memo=memo):
            calls[0] += 1
            if progress is not None:
                progress(min(calls[0] / budget, 0.99))
            trial_f = np.append(f[:j], fj)
            trial_z = np.append(z[:j], zj)
            each = log_likelihood(problem, trial_f, trial_z, active=np.append(np.ones(j, bool), active),
                                  per_pass=True)
            memo[(float(fj), float(zj), bool(active))] = each
            return float(np.sum(each))

        grid = np.linspace(lo[j], hi[j], int(scan_points))
        values = [ll(g, z[j]) for g in grid]
        i = int(np.argmax(values))
        step = grid[1] - grid[0]
        f[j], z[j], best = _climb(ll, grid[i], z[j], values[i], step, lo[j], hi[j])
        # Other lobes of the band (beyond half the sideband spacing n v / (2L)) nearly as likely make the frequency
        # ambiguous: the local curvature would then give a confident wrong answer. Each lobe of the scan that is
        # not clearly worse is climbed like the best one (frequency and damping), so lobes are compared at their
        # peaks; a lobe that climbs above the best one becomes the best.
        lobes = _rival_lobes(ll, memo, grid, np.asarray(values), f[j], z[j], best, step, lo[j], hi[j],
                             max(0.5 * (j + 1) * speed / (2 * length), 1.5 * step), float(false_alarm), len(items))
        f[j], z[j], best, rival[j], rival_t[j] = lobes
        ambiguous[j] = 2.0 * (best - rival[j]) < 2.0 * math.log(1.0 / float(false_alarm))
        # The same across passes (independent roads and noise): a rival lobe is ruled out only when the passes'
        # log-likelihood ratios d_i = 2 (l_i(best) - l_i(rival)) are positive beyond their own scatter, a paired
        # one-sided t test at level p (the ratio test of non-nested models, Vuong 1989). It needs no correct model:
        # where the likelihood's curvature overstates the information, the scatter of d_i says so.
        if len(items) >= _PAIRED_PASSES:
            ambiguous[j] |= rival_t[j] < scipy.stats.t.ppf(1.0 - float(false_alarm), len(items) - 1)
        # Observed Fisher information on (f_j, zeta_j), central differences.
        hf, hz = 2e-3 * f[j], 0.15 * z[j]
        fpp, fmm = ll(f[j] + hf, z[j]), ll(f[j] - hf, z[j])
        zpp, zmm = ll(f[j], z[j] + hz), ll(f[j], z[j] - hz)
        c_pp, c_pm = ll(f[j] + hf, z[j] + hz), ll(f[j] + hf, z[j] - hz)
        c_mp, c_mm = ll(f[j] - hf, z[j] + hz), ll(f[j] - hf, z[j] - hz)
        h_ff = (fpp - 2 * best + fmm) / hf ** 2
        h_zz = (zpp - 2 * best + zmm) / hz ** 2
        h_fz = (c_pp - c_pm - c_mp + c_mm) / (4 * hf * hz)
        info = -np.array([[h_ff, h_fz], [h_fz, h_zz]])
        if np.all(np.isfinite(info)) and info[0, 0] > 0 and info[1, 1] > 0 and np.linalg.det(info) > 0:
            cov = np.linalg.inv(info)
            if len(items) >= _PAIRED_PASSES:
                # sandwich (Huber 1967): the scatter of the passes' scores J against the curvature; the larger
                # of the two is reported, so a model that overstates its information does not shrink the std
                score = np.column_stack([(memo[(f[j] + hf, z[j], True)] - memo[(f[j] - hf, z[j], True)]) / (2 * hf),
                                         (memo[(f[j], z[j] + hz, True)] - memo[(f[j], z[j] - hz, True)]) / (2 * hz)])
                J = np.cov(score, rowvar=False) * len(items)
                robust = cov @ J @ cov
                f_std[j] = math.sqrt(max(cov[0, 0], robust[0, 0]))
                z_std[j] = math.sqrt(max(cov[1, 1], robust[1, 1]))
            else:
                f_std[j], z_std[j] = math.sqrt(cov[0, 0]), math.sqrt(cov[1, 1])
        # Likelihood-ratio test against the model without mode j (the lower modes at their estimates).
        statistic[j] = 2.0 * (best - ll(f[j], z[j], active=False))
    trials = np.maximum(2.0 * band * reference * duration, 1.0)
    threshold = 2.0 * np.log(trials / float(false_alarm))
    edge = (np.abs(f - lo) < 0.02 * (hi - lo)) | (np.abs(hi - f) < 0.02 * (hi - lo))
    if progress is not None:
        progress(1.0)
    return LikelihoodFit(frequencies=f, frequency_std=f_std, damping_ratios=z, damping_ratio_std=z_std,
                         log_likelihood=best, statistic=statistic, threshold=threshold, at_band_edge=edge,
                         reference_frequencies=reference, sample_rate=float(rates[-1]), passes=len(items),
                         samples=samples, evaluations=calls[0], window=window, ambiguous=ambiguous,
                         rival_statistic=rival_t)


def _climb(ll, f0, z0, value, step, lo, hi):
    """From a scan point: bounded Brent on the frequency, on log damping, and on the frequency again."""
    f, best = _refine(lambda g: ll(g, z0), float(f0), step, lo, hi, float(value))
    log_z, best = _refine(lambda a: ll(f, math.exp(a)), math.log(z0), 1.0, math.log(_DAMPING_BOUNDS[0]),
                          math.log(_DAMPING_BOUNDS[1]), best)
    z = math.exp(log_z)
    f, best = _refine(lambda g: ll(g, z), f, 0.25 * step, lo, hi, best)
    return f, z, best


def _rival_lobes(ll, memo, grid, values, f_best, z_best, best, step, lo, hi, spacing, p, passes):
    """Compare the best lobe with the other lobes of the scan, each climbed to its peak.

    Returns ``(f, zeta, l, l_rival, t)``: the best peak (a climbed lobe may take over), the highest rival peak's
    log-likelihood, and the smallest paired t statistic of the passes' ratios 2 (l_i(best) - l_i(rival)) over
    the rivals (``inf`` with fewer than :data:`_PAIRED_PASSES` passes or no rival). The lobes are taken from the
    likeliest down; one is climbed unless its scan point is already far below the best (by more than three times
    2 ln(1/p) in 2 x log-likelihood and, with enough passes, with a t statistic above three times the critical
    one) or a lobe before it has already made the mode ambiguous (the others then keep their scan values).
    """
    def each_at(fj, zj):
        key = (float(fj), float(zj), True)
        if key not in memo:
            ll(fj, zj)
        return memo[key]

    paired = passes >= _PAIRED_PASSES
    critical = scipy.stats.t.ppf(1.0 - p, passes - 1) if paired else np.inf
    margin = 3.0 * 2.0 * math.log(1.0 / p)

    def t_of(each, best_each):
        if not paired:
            return np.inf
        d = 2.0 * (best_each - each)
        spread = float(np.std(d, ddof=1))
        return float(np.mean(d) / (spread / math.sqrt(passes))) if spread > 0 else math.copysign(np.inf, np.mean(d))

    peaks = [i for i in range(grid.size)
             if (i == 0 or values[i] >= values[i - 1]) and (i == grid.size - 1 or values[i] >= values[i + 1])]
    peaks.sort(key=lambda i: -values[i])      # the likeliest lobes first
    climbed = {}          # scan index -> (f, zeta, l) at its lobe's peak
    for _ in range(3):    # a climbed lobe that beats the best becomes the best; then the others are checked again
        best_each = each_at(f_best, z_best)
        moved = settled = False
        for i in peaks:
            if abs(grid[i] - f_best) <= spacing:
                continue
            if i in climbed:
                g, zg, value = climbed[i]
            else:
                g, zg, value = float(grid[i]), float(_START_DAMPING), float(values[i])
                # once one rival makes the mode ambiguous, the others need not be climbed
                if not settled and (2.0 * (best - value) < margin
                                    or t_of(each_at(g, zg), best_each) < 3.0 * critical):
                    g, zg, value = _climb(ll, g, zg, value, step, lo, hi)
                    climbed[i] = (g, zg, value)
            if value > best:
                climbed[int(np.argmin(np.abs(grid - f_best)))] = (f_best, z_best, best)
                f_best, z_best, best, moved = g, zg, value, True
                break
            settled |= (2.0 * (best - value) < 2.0 * math.log(1.0 / p)
                        or t_of(each_at(g, zg), best_each) < critical)
        if not moved:
            break
    # rivals: the climbed lobes and the other scan points, away from the best
    best_each = each_at(f_best, z_best)
    rival, smallest = -np.inf, np.inf
    for i in range(grid.size):
        g, zg, value = climbed.get(i, (float(grid[i]), float(_START_DAMPING), float(values[i])))
        if abs(g - f_best) > spacing and abs(grid[i] - f_best) > spacing:
            rival = max(rival, value)
            smallest = min(smallest, t_of(each_at(g, zg), best_each))
    return f_best, z_best, best, rival, smallest


def _refine(function, x0, step, lo, hi, best):
    """Bounded scalar maximisation around ``x0`` (Brent in [x0 - step, x0 + step] within [lo, hi])."""
    a, b = max(lo, x0 - step), min(hi, x0 + step)
    if b <= a:
        return x0, best
    result = scipy.optimize.minimize_scalar(lambda x: -function(x), bounds=(a, b), method="bounded",
                                            options={"xatol": 1e-4 * max(abs(x0), step), "maxiter": 12})
    if -result.fun > best:
        return float(result.x), float(-result.fun)
    return x0, best


def identify_bridge_likelihood(passes, *, vehicle_model, channels, noise_std, modes: int = 2,
                               reference_frequencies=None, bridge_length=None, mode_shapes=None, modal_mass=None,
                               mass_per_length=None, search_band: float = SEARCH_BAND, decimation: int | None = None,
                               road_roughness: float = _CLASS_A, model_floor: float = 1e-3,
                               false_alarm: float = FALSE_ALARM, progress=None):
    r"""Identify bridge frequencies from the raw vehicle measurements of one or more passes.

    Parameters
    ----------
    passes : sequence
        Each pass an object or mapping with ``time`` (n,) s,
        ``measurements`` (n, n_channels) in channel units (NaN = missing),
        ``axle_position`` (n, n_axles) m from the left support, ``speed``
        m/s, ``axle_offsets`` (n_axles,) m behind the front axle and
        ``static_axle_loads`` (n_axles,) N; or a pair ``(crossing,
        measurements)`` of a crossing description with those attributes
        (and optionally ``bridge_length``, ``bridge``) and the measured
        array (or an object with ``values``).
    vehicle_model : vbitools.physics.vehicles.VehicleModel
        The vehicle's physical lumped model.
    channels : sequence of str
        Channel names, accelerations first (``<dof>_acceleration``, m/s^2)
        then elongations (``<suspension>_elongation``, m).
    noise_std : array_like, shape (n_channels,)
        Sensor noise standard deviation of each channel at the recorded
        rate, channel units.
    modes : int
        Number of modes (used when ``reference_frequencies`` is not given).
    reference_frequencies : array_like, shape (m,)
        Design-model frequencies, Hz: the centres of the search bands.
    bridge_length : float, optional
        Span L, m (default from the first pass: ``bridge_length`` or
        ``bridge.length``).
    mode_shapes : sequence of callable, optional
        ``shape(x, derivative)`` per mode (x in m from the left support,
        zero off the span); default :func:`simply_supported_shapes`.
    modal_mass : float or array_like, optional
        Modal mass of each shape, kg (needed with ``mode_shapes``; 1 for
        mass-normalised shapes). Default :math:`\mu L / 2`.
    mass_per_length : float, optional
        :math:`\mu`, kg/m (default from ``bridge.mass_per_length``).
    search_band : float
        Relative half-width of each search band.
    decimation : int, optional
        Decimation factor (default: the model rate is four times the top of
        the highest band plus its sidebands and 3 Hz).
    road_roughness : float
        ISO 8608 :math:`G_d(n_0)` of the road model, m^3 (default class A).
    model_floor : float
        Model-error floor added to each channel's noise, fraction of its RMS.
    false_alarm : float
        False-alarm probability of each mode's detection test.
    progress : callable, optional
        ``progress(fraction)``.

    Returns
    -------
    vbitools.identification.moving_observer.CombinedIdentification
        ``identified_hz`` the joint maximum-likelihood frequencies (``nan``
        where the mode is not sound), ``uncertainty_hz`` their standard
        deviations (Cramér-Rao, or the sandwich), ``spread_hz`` ``nan`` (one joint fit),
        ``passes_used`` the number of passes where the mode is sound, and
        one :class:`~vbitools.identification.moving_observer.BridgeIdentification` holding
        the fit (its ``fit.significance`` the likelihood-ratio statistic).
    """

    items = list(passes)
    if reference_frequencies is None:
        raise ParameterError("reference_frequencies (Hz) are needed: the design model's first frequencies")
    reference = np.asarray(reference_frequencies, dtype=float).reshape(-1)
    if isinstance(modes, bool) or not isinstance(modes, (int, np.integer)) or modes < 1:
        raise ParameterError(f"modes must be a positive integer, got {modes!r}")
    reference = reference[:int(modes)]
    fit = fit_bridge_likelihood(items, vehicle_model=vehicle_model, channels=channels, noise_std=noise_std,
                                reference_frequencies=reference, bridge_length=bridge_length, mode_shapes=mode_shapes,
                                modal_mass=modal_mass, mass_per_length=mass_per_length, search_band=search_band,
                                decimation=decimation, road_roughness=road_roughness, model_floor=model_floor,
                                false_alarm=false_alarm, progress=progress)
    sound = fit.sound
    identified = np.where(sound, fit.frequencies, np.nan)
    modal = ModalFit(mode_numbers=np.arange(1, reference.size + 1), frequencies=fit.frequencies,
                     frequency_std=np.nan_to_num(fit.frequency_std, nan=np.inf), damping_ratios=fit.damping_ratios,
                     damping_ratio_std=fit.damping_ratio_std, gains=np.full(reference.size, np.nan),
                     at_band_edge=fit.at_band_edge, significance=fit.statistic, detection_threshold=fit.threshold,
                     relative_residual=float("nan"), cutoff=fit.sample_rate / 4.0, window=fit.window,
                     samples=fit.samples)
    first = items[0][0] if isinstance(items[0], tuple) else items[0]
    single = BridgeIdentification(identified_hz=identified, uncertainty_hz=fit.frequency_std,
                                  damping_ratio=fit.damping_ratios, bridge_frequencies_hz=reference,
                                  raw_peaks_hz=np.full(reference.size, np.nan), mode_numbers=modal.mode_numbers,
                                  relative_residual=float("nan"), speed=float(_get(first, "speed")), fit=modal)
    return CombinedIdentification(identified_hz=identified, uncertainty_hz=np.where(sound, fit.frequency_std, np.nan),
                                  spread_hz=np.full(reference.size, np.nan),
                                  passes_used=np.where(sound, fit.passes, 0), bridge_frequencies_hz=reference,
                                  passes=(single,))
