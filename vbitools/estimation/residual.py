r"""The residual-aware estimator ``residual``: one road under all wheels, delayed, plus small residuals.

Per-wheel estimators (``akf``, ``aks``, ...) give every contact-point
acceleration its own random-walk model.  But the rear wheel rolls over the
front wheel's road :math:`\tau_i = (a_i - a_0)/v` later, so the inputs of a
crossing are one road-dominated signal seen with delays, plus the
*residual* response the bridge makes in each (paper §4.2, Fig. 6):

.. math::

    u_0(t) = r(t), \qquad u_i(t) = r(t - \tau_i) + e_i(t) \quad (i \ge 1),

with :math:`r` the front wheel's input (road and bridge) as a random walk of
increment variance :math:`q_r` per sample (the AKF's Eq. 30 model) and each
residual :math:`e_i` a stationary band-limited signal of variance
:math:`\sigma_e^2` and a Butterworth-shaped spectrum of cut-off
:math:`f_e`.  The estimator is the fixed-interval smoother of this model,
computed exactly in the frequency domain: for a time-invariant model the
steady-state smoother is the non-causal Wiener filter (Kailath, Sayed &
Hassibi 2000, §7-8), and with the discrete vehicle
:math:`\mathbf H(z) = \mathbf G_d (z\mathbf I - \mathbf A_d)^{-1}\mathbf B_d + \mathbf J_d`
every DFT bin :math:`z_k = e^{2\pi i k/N}` is a small linear-Gaussian problem
in :math:`\boldsymbol\theta = [R, E_1, \dots, E_{p-1}]`:

.. math::

    \mathbf Y_k = \mathbf M_k \boldsymbol\theta_k + \mathbf V_k, \quad
    \mathbf M_k = \Bigl[\sum_i \mathbf h_{i,k} z_k^{-\tau_i/\Delta t},\ \mathbf h_{1,k}, \dots,
                   \mathbf h_{p-1,k}\Bigr], \quad
    \hat{\boldsymbol\theta}_k = (\mathbf M_k^H \mathbf Q_y^{-1} \mathbf M_k + \boldsymbol\Lambda_k^{-1})^{-1}
                                 \mathbf M_k^H \mathbf Q_y^{-1} \mathbf Y_k,

:math:`\mathbf h_{i,k}` the column of :math:`\mathbf H(z_k)` of wheel i and
:math:`\boldsymbol\Lambda_k` the prior spectra.  The delay is exact for any
(fractional) :math:`\tau_i` -- the frequency-domain form of a delay line in
the state.  The record is finite and not periodic: the transform of the state
equation over samples 0..N-1 is exactly :math:`(z\mathbf I - \mathbf A_d)\mathbf X =
\mathbf B_d \mathbf U + z(\mathbf x_0 - \mathbf x_N)`, so the boundary term
:math:`\mathbf d = \mathbf x_0 - \mathbf x_N` (n real numbers) is estimated
together with the inputs (generalised least squares after the inputs are
integrated out); the only remaining idealisation is the periodic (circulant)
form of the input priors.  Two more terms make it the smoother of the
finite record: the first :math:`\tau_i` seconds of wheel i roll over road
the front wheel saw before the record began, so there the input is a free
random-walk segment :math:`w_i` (estimated with :math:`\mathbf d`); and the
Kalman estimators' process noise :math:`\mathbf Q_x` on the vehicle states
adds :math:`\mathbf C_d(z\mathbf I - \mathbf A_d)^{-1}\mathbf Q_x(\dots)^H`
to the output noise of every bin (without it the transmission zero of the
Tustin model at z = -1 lets model error through at the Nyquist frequency,
as it does for the AKF).

The prior on the residuals sets the trade-off: a small
:math:`\sigma_e^2` shrinks the residual towards zero where the data cannot
separate it from noise (so its error never exceeds its own RMS by much,
unlike a per-wheel difference), a large one gives back the per-wheel
behaviour.  The defaults (:math:`\sigma_e^2` = 0.01 (m/s^2)^2, f_e = 20 Hz)
are a compromise measured on the paper's two-axle case
(``docs/analysis.md``).  ``"auto"`` variances
maximise the Whittle approximation of the likelihood of the measurements.

References
----------
.. [1] The method paper, "A generalized contact point response estimation
   via on-board sensing", §3.3 (the AKF model) and §4.2 (the residual
   response).
.. [2] T. Kailath, A. H. Sayed, B. Hassibi, *Linear Estimation*, Prentice
   Hall, 2000, ch. 7-8 (Wiener smoothing and its equivalence with the
   steady-state Kalman smoother).
.. [3] P. Whittle, "Estimation and information in stationary time series",
   Arkiv för Matematik 2 (1953) 423-434.
"""

from __future__ import annotations

import math
import time as _time

import numpy as np
import scipy.linalg
import scipy.optimize

from vbitools.errors import ParameterError
from vbitools.estimation.augmented import system_matrices
from vbitools.estimation.covariances import covariance_matrix, measurement_covariance_from_std
from vbitools.estimation.registry import Setting, register_estimator
from vbitools.estimation.result import EstimationResult

__all__ = ["residual_estimator", "RESIDUAL_SETTINGS"]

# Relative eigenvalue below which a direction of the nuisance unknowns counts as undetermined.
_PSEUDO_INVERSE_RCOND = 1e-11

_NUMBER = (int, float)
_ARRAY = (list, tuple, np.ndarray)

#: The settings of the ``residual`` estimator (keys of a scenario's ``[estimator]`` section).
RESIDUAL_SETTINGS = {
    "input_variance": Setting(
        None, _NUMBER + _ARRAY + (str,), "(m/s^2)^2 per sample",
        "q_r, the random-walk increment variance of the front wheel's (road-dominated) input; a number, "
        "or 'auto' (maximum Whittle likelihood); an array gives its first diagonal entry",
        choices=("auto",)),
    "state_variance": Setting(
        0.0, _NUMBER + _ARRAY, "(state unit)^2",
        "Q_x, the process-noise covariance of the vehicle states (Eq. 28), as for the Kalman estimators"),
    "measurement_variance": Setting(
        None, _NUMBER + _ARRAY + (str,), "(output unit)^2",
        "Q_y, the measurement-noise covariance (Eq. 29); in a scenario 'noise' sets it from the sensor noise",
        choices=("noise",)),
    "measurement_std": Setting(
        None, _NUMBER + _ARRAY, "output unit",
        "sensor noise standard deviation per channel, giving Q_y = diag(std^2) (Python API)"),
    "residual_variance": Setting(
        0.01, _NUMBER + (str,), "(m/s^2)^2",
        "sigma_e^2, the prior variance of each residual input e_i; a number or 'auto' (maximum Whittle "
        "likelihood; see docs/estimation-residual notes in docs/analysis.md)",
        choices=("auto",)),
    "residual_bandwidth": Setting(
        20.0, _NUMBER, "Hz",
        "f_e, the cut-off of the residuals' 4th-order Butterworth-shaped prior spectrum"),
}



@register_estimator("residual", summary="residual-aware smoother: one road under all wheels (delayed by "
                    "axle spacing / speed) plus band-limited residuals, exact in the frequency domain",
                    settings=RESIDUAL_SETTINGS, offline=True, order=60)
def residual_estimator(system, measurements, *, time=None, crossing=None, input_variance=None,
                       state_variance=0.0, measurement_variance=None, measurement_std=None,
                       residual_variance=0.01, residual_bandwidth: float = 20.0) -> EstimationResult:
    r"""Estimate all contact-point accelerations as one delayed road input plus residuals.

    See the module docstring for the model and the method.

    Parameters
    ----------
    system : control.StateSpace or tuple of array_like
        Discrete contact-point model (A_d, B_d, G_d, J_d); inputs
        ``contact<i>_acceleration`` (m/s^2), front axle first.
    measurements : array_like, shape (n_time, n_outputs)
        Measured outputs; NaN marks a missing sample of a channel (an unknown
        with a flat prior, i.e. left out).
    time : array_like, shape (n_time,), optional
        Sample times, s; needed when ``system`` has no sampling time.
    crossing : vbitools.estimation.Crossing
        Vehicle speed and axle offsets (required: they give the delays); the
        pipeline gives it for a simulation and for a recording with its
        crossing (:func:`vbitools.workflow.estimate_recording`).
    input_variance : float or "auto"
        :math:`q_r`, (m/s^2)^2 per sample.
    state_variance : float or array_like
        :math:`\mathbf Q_x`, (state unit)^2: process noise on the vehicle
        states, as in the Kalman estimators.
    measurement_variance : float or array_like, optional
        :math:`\mathbf Q_y`, (output unit)^2.
    measurement_std : float or array_like, optional
        Sensor noise std per channel (give this or ``measurement_variance``).
    residual_variance : float or "auto"
        :math:`\sigma_e^2`, (m/s^2)^2.
    residual_bandwidth : float
        :math:`f_e`, Hz.

    Returns
    -------
    EstimationResult
        ``input_estimate`` for every wheel; ``details["residual"]`` holds
        the estimated residuals :math:`\hat e_i` (n_time, n_axles - 1),
        ``details["road"]`` :math:`\hat r`; ``input_std`` is the stationary
        posterior std; ``states`` are the vehicle states driven by the
        estimated inputs from rest; ``log_likelihood`` is the Whittle value.
    """
    started = _time.perf_counter()
    if crossing is None:
        raise ParameterError("estimator 'residual' needs the crossing (vehicle speed and axle offsets): for a "
                             "recording, a front_axle_position column (m) or the scenario's run.speed (m/s)")
    A, B, C, D, dt, names = system_matrices(system)
    n_states, n_inputs, n_outputs = A.shape[0], B.shape[1], C.shape[0]
    offsets = np.asarray(crossing.axle_offsets, dtype=float)
    if offsets.size != n_inputs:
        raise ParameterError(f"crossing axle_offsets has {offsets.size} axles, the model {n_inputs} inputs")
    if n_inputs < 2:
        raise ParameterError("estimator 'residual' needs a vehicle with two or more axles")
    y = np.array(measurements, dtype=float)
    if y.ndim != 2 or y.shape[1] != n_outputs:
        raise ParameterError(f"measurements must be (n_time, {n_outputs}), got shape {y.shape}")
    missing = ~np.isfinite(y)
    if np.any(np.all(missing, axis=0)):
        raise ParameterError("a measurement channel is missing (NaN) at every sample")
    y = np.where(missing, 0.0, y)
    n_time = y.shape[0]
    if time is not None:
        time = np.array(time, dtype=float).reshape(-1)
        if time.size != n_time:
            raise ParameterError(f"time must have {n_time} samples, got {time.size}")
    if dt is None or dt <= 0:
        if time is None or time.size < 2:
            raise ParameterError("estimator 'residual' needs the sampling time: a discrete system or time")
        dt = float(time[1] - time[0])
    if (measurement_variance is None) == (measurement_std is None):
        raise ParameterError("give exactly one of measurement_variance ((output unit)^2) and measurement_std "
                             f"(output unit); got {measurement_variance!r} and {measurement_std!r}")
    if measurement_std is not None:
        Q_y = measurement_covariance_from_std(measurement_std, n_outputs=n_outputs)
    else:
        Q_y = covariance_matrix(measurement_variance, n_outputs, name="measurement_variance",
                                unit="(output unit)^2", positive_definite=True)
    Q_x = covariance_matrix(state_variance, n_states, name="state_variance", unit="(state unit)^2")
    bandwidth = float(residual_bandwidth)
    if not math.isfinite(bandwidth) or bandwidth <= 0:
        raise ParameterError(f"residual_bandwidth must be positive, got {residual_bandwidth!r} Hz")
    delays = (offsets - offsets[0]) / float(crossing.speed) / dt          # samples, >= 0

    # Transform.  For the record k = 0..N-1 the DFT of x_{k+1} = A x_k + B u_k is exactly
    # (zI - A) X = B U + z (x_0 - x_N): the boundary term d = x_0 - x_N is estimated with the inputs.
    n_ext = n_time
    Y = np.fft.rfft(y, axis=0)                                              # (n_f, n_y)
    k = np.arange(Y.shape[0])
    z = np.exp(2j * np.pi * k / n_ext)
    apply_resolvent, CR = _resolvent(A, C, z)                               # (zI - A)^-1 and C (zI - A)^-1
    H = np.einsum("fyn,np->fyp", CR, B) + D                                 # (n_f, n_y, p)
    boundary = CR * z[:, None, None]                                        # (n_f, n_y, n)
    shifts = z[:, None] ** (-delays[None, :])                               # e^{-i w tau_i}
    road_column = np.sum(H * shifts[:, None, :], axis=2)                    # (n_f, n_y)
    M = np.concatenate([road_column[:, :, None], H[:, :, 1:]], axis=2)      # (n_f, n_y, p)
    # Output noise per bin: sensor noise plus the process noise w_k ~ N(0, Q_x) of the vehicle states
    # seen through C (zI - A)^-1 (the Kalman estimators' Q_x; it keeps the transmission zero of the
    # Tustin model at z = -1 from amplifying model error).  Whitened with S_V = Lc Lc^H, L = Lc^-1:
    # every bin is then a stable stacked least-squares problem.
    S_V = Q_y + CR @ Q_x @ np.conj(np.swapaxes(CR, 1, 2))
    Lc = np.linalg.cholesky(S_V)
    logdet_S = 2.0 * np.sum(np.log(np.real(np.diagonal(Lc, axis1=1, axis2=2))), axis=1)
    eye_y = np.eye(n_outputs)
    L = np.linalg.solve(Lc, np.broadcast_to(eye_y, Lc.shape))              # (n_f, n_y, n_y)
    Mw = L @ M                                                              # (n_f, n_y, p)
    Yw = np.einsum("fyz,fz->fy", L, Y)                                      # (n_f, n_y)
    weights = np.full(z.size, 2.0)
    weights[0] = 1.0
    if n_ext % 2 == 0:
        weights[-1] = 1.0
    frequency = k / (n_ext * dt)
    increment = np.abs(1.0 - 1.0 / z) ** 2                                  # |1 - z^-1|^2
    shape = 1.0 / (1.0 + (frequency / bandwidth) ** 8)
    shape /= _full_grid_mean(shape, n_ext)

    def prior_inverse(q_r: float, sigma2: float) -> np.ndarray:
        inverse = np.empty((z.size, n_inputs))
        inverse[:, 0] = increment / q_r                                      # 0 at DC: flat prior
        inverse[:, 1:] = 1.0 / (sigma2 * shape)[:, None]
        return inverse

    # Nuisance unknowns besides d, each a set of samples with one DFT column shape:
    # * the rear wheels' first tau_i seconds roll over road the front wheel saw before the record
    #   began: free random-walk inputs w_i there (column h_i);
    # * a missing measurement (NaN) is an unknown value of that channel at that sample with a flat
    #   prior (column e_c), which is the same as leaving it out of the estimate.
    # A group's columns are column_g e^{-2 pi i f k / N}, k in its samples, so its normal-equation
    # blocks are one irfft each, taken at the sample-index differences.
    heads = [int(math.ceil(delay - 1e-9)) for delay in delays[1:]]
    if max(heads, default=0) >= n_time:
        raise ParameterError(f"the axle delays {delays * dt} s must be shorter than the record ({n_time * dt} s)")
    group_columns = [H[:, :, 1 + i] for i in range(n_inputs - 1)]
    groups = [(np.arange(count), True) for count in heads]                  # (samples, random walk?)
    for channel in np.flatnonzero(np.any(missing, axis=0)):
        unit = np.zeros((z.size, n_outputs), dtype=complex)
        unit[:, channel] = 1.0
        group_columns.append(unit)
        groups.append((np.flatnonzero(missing[:, channel]), False))
    Gw = L @ np.concatenate([boundary] + [column[:, :, None] for column in group_columns], axis=2)

    def irfft_sum(values: np.ndarray) -> np.ndarray:
        """sum over the full DFT grid of values_f e^{+2 pi i f j / N}, j = 0..N-1 (values on rfft bins)."""
        return n_ext * np.fft.irfft(values, n=n_ext, axis=0)

    def solve(q_r: float, sigma2: float):
        """Nuisance (d, w), posterior mean and covariance of theta, and the Whittle log-likelihood.

        Per bin, with the prior spectra Lambda: QR of [L M; Lambda^-1/2] = [Q1; Q2] R, so that
        P = (R^H R)^-1 and the whitened S^-1 = I - Q1 Q1^H (no normal equations, no loss of digits).
        """
        inverse = prior_inverse(q_r, sigma2)
        stacked = np.concatenate([Mw, np.sqrt(inverse)[:, :, None] * np.eye(n_inputs)], axis=1)
        Q_full, R_factor = np.linalg.qr(stacked)
        Q1 = Q_full[:, :n_outputs, :]                                       # (n_f, n_y, p)
        # whitened S^-1 = I - Q1 Q1^H
        SG = Gw - Q1 @ (np.conj(np.swapaxes(Q1, 1, 2)) @ Gw)
        c = np.conj(np.swapaxes(Gw, 1, 2)) @ SG                             # (n_f, g, g)
        g = np.einsum("fyg,fy->fg", np.conj(SG), Yw)                        # G^H S^-1 Y
        n_d = n_states
        size = n_d + sum(samples.size for samples, _ in groups)
        normal = np.zeros((size, size))
        right = np.zeros(size)
        normal[:n_d, :n_d] = np.real(np.einsum("f,fnm->nm", weights, c[:, :n_d, :n_d]))
        right[:n_d] = np.real(np.einsum("f,fn->n", weights, g[:, :n_d]))
        starts = np.cumsum([n_d] + [samples.size for samples, _ in groups])
        for a, (samples_a, random_walk) in enumerate(groups):
            if samples_a.size == 0:
                continue
            rows = slice(starts[a], starts[a] + samples_a.size)
            column = n_d + a
            cross = irfft_sum(np.conj(c[:, :n_d, column]))[samples_a]      # (count, n)
            normal[:n_d, rows] = cross.T
            normal[rows, :n_d] = cross
            right[rows] = irfft_sum(g[:, column])[samples_a]
            for b, (samples_b, _) in enumerate(groups):
                if samples_b.size == 0:
                    continue
                rows_b = slice(starts[b], starts[b] + samples_b.size)
                lag = np.subtract.outer(samples_a, samples_b) % n_ext
                normal[rows, rows_b] = irfft_sum(c[:, column, n_d + b])[lag]
            if random_walk and samples_a.size > 1:
                # The free segment is a random walk too (increments of variance q_r): precision D^T D / q_r.
                difference = np.diff(np.eye(samples_a.size), axis=0)
                normal[rows, rows] += difference.T @ difference / q_r
        scale = np.sqrt(np.abs(np.diagonal(normal)))
        scale[scale == 0] = 1.0
        # Symmetric pseudo-inverse: directions the data and priors do not determine (for example an
        # initial state that a rear-wheel start segment can mimic) get the minimum-norm value.
        eigenvalues, vectors = np.linalg.eigh(normal / np.outer(scale, scale))
        keep = eigenvalues > _PSEUDO_INVERSE_RCOND * eigenvalues[-1]
        beta = (vectors[:, keep] @ ((vectors[:, keep].T @ (right / scale)) / eigenvalues[keep])) / scale
        Yd = Yw - Gw[:, :, :n_d] @ beta[:n_d]
        for a, (samples_a, _) in enumerate(groups):
            if samples_a.size:
                placed = np.zeros(n_ext)
                placed[samples_a] = beta[starts[a]:starts[a] + samples_a.size]
                Yd = Yd - Gw[:, :, n_d + a] * np.fft.rfft(placed)[:, None]
        projected = np.einsum("fyp,fy->fp", np.conj(Q1), Yd)                # Q1^H Y
        theta = np.linalg.solve(R_factor, projected[:, :, None])[..., 0]
        quadratic = np.real(np.einsum("fy,fy->f", np.conj(Yd), Yd) - np.einsum("fp,fp->f", np.conj(projected),
                                                                                projected))
        logdet_post = 2.0 * np.sum(np.log(np.abs(np.diagonal(R_factor[1:], axis1=1, axis2=2))), axis=1)
        logdet_prior = -np.sum(np.log(inverse[1:]), axis=1)
        value = logdet_S[1:] + logdet_prior + logdet_post + quadratic[1:] / n_ext
        misfit = Yd - np.einsum("fyp,fp->fy", Mw, theta)                    # whitened L (Y - M theta - G beta)
        return beta, theta, R_factor, misfit, -0.5 * float(np.sum(weights[1:] * value))

    q_r = _scalar_variance(input_variance, "input_variance")
    sigma2 = _scalar_variance(residual_variance, "residual_variance")
    tuning = {}
    if q_r is None or sigma2 is None:
        q_r, sigma2, tuning = _maximise(lambda q, s2: solve(q, s2)[4], q_r, sigma2)
    beta, theta, R_factor, misfit, log_likelihood = solve(q_r, sigma2)
    d = beta[:n_states]
    R_inverse = np.linalg.inv(R_factor)
    covariance = R_inverse @ np.conj(np.swapaxes(R_inverse, 1, 2))          # (R^H R)^-1, (n_f, p, p)
    # Inputs: u_0 = R, u_i = shift_i R + E_i.
    selector = np.zeros((z.size, n_inputs, n_inputs), dtype=complex)       # u = S theta
    selector[:, :, 0] = shifts
    selector[:, np.arange(1, n_inputs), np.arange(1, n_inputs)] = 1.0
    U = np.einsum("fip,fp->fi", selector, theta)
    position = n_states
    for i, count in enumerate(heads):                  # the rear wheels' free start segments
        padded = np.zeros(n_ext)
        padded[:count] = beta[position:position + count]
        U[:, i + 1] += np.fft.rfft(padded)
        position += count
    inputs = np.fft.irfft(U, n=n_ext, axis=0)
    road = np.fft.irfft(theta[:, 0], n=n_ext)
    residual = np.fft.irfft(theta[:, 1:], n=n_ext, axis=0)
    input_psd = np.real(np.einsum("fip,fpq,fiq->fi", selector, covariance, np.conj(selector)))
    input_std = np.sqrt(np.array([_full_grid_mean(input_psd[:, i], n_ext) for i in range(n_inputs)]))
    # Vehicle states: X = (zI - A)^-1 (B U + z d), exactly consistent with the estimate.
    # Posterior mean of the process noise: W = Q_x R_x^H C^H S_V^-1 (Y - M theta - G beta).
    noise_part = np.einsum("fyz,fz->fy", np.conj(np.swapaxes(L, 1, 2)), misfit)   # S_V^-1 (...)
    W = np.einsum("nm,fym,fy->fn", Q_x, np.conj(CR), noise_part)
    X = apply_resolvent(U @ B.T + W + z[:, None] * d[None, :])
    states = np.fft.irfft(X, n=n_ext, axis=0)
    innovations = np.where(missing, np.nan, y - states @ C.T - inputs @ D.T)
    state_names, input_names, output_names = names
    if time is None:
        time = np.arange(n_time) * dt
    details = {"road": road, "residual": residual, "residual_variance": float(sigma2),
               "road_increment_variance": float(q_r), "residual_bandwidth": bandwidth,
               "delays": delays * dt, **tuning}
    nan_states = np.full((n_time, n_states), np.nan)
    return EstimationResult(
        time=time, input_estimate=inputs, input_std=np.broadcast_to(input_std, inputs.shape).copy(),
        states=states, state_std=nan_states, innovations=innovations, log_likelihood=log_likelihood,
        input_names=input_names, state_names=state_names, output_names=output_names, method="residual",
        state_variance=Q_x, input_variance=np.diag(
            [q_r] + [sigma2] * (n_inputs - 1)),
        measurement_variance=Q_y, run_time=_time.perf_counter() - started, details=details)


def _resolvent(A: np.ndarray, C: np.ndarray, z: np.ndarray):
    """(zI - A)^-1 applied to vectors, and C (zI - A)^-1, at every bin z.

    By the eigen-decomposition A = V diag(s) V^-1 when V is well conditioned (one matrix product per
    bin instead of a solve), else by batched solves.
    """
    n = A.shape[0]
    s, V = np.linalg.eig(A)
    if np.linalg.cond(V) < 1e8:
        V_inv = np.linalg.inv(V)
        poles = 1.0 / (z[:, None] - s[None, :])                             # (n_f, n)
        CV = C @ V
        CR = ((CV[None, :, :] * poles[:, None, :]).reshape(-1, n) @ V_inv).reshape(z.size, C.shape[0], n)

        def apply(vectors: np.ndarray) -> np.ndarray:
            return (poles * (vectors @ V_inv.T)) @ V.T

        return apply, CR
    shifted = z[:, None, None] * np.eye(n) - A
    inverse = np.linalg.inv(shifted)

    def apply_solved(vectors: np.ndarray) -> np.ndarray:
        return np.einsum("fnm,fm->fn", inverse, vectors)

    return apply_solved, C @ inverse


def _full_grid_mean(half: np.ndarray, n: int) -> float:
    """Mean over the full DFT grid of a real, even spectrum given on the rfft grid."""
    weights = np.full(half.shape, 2.0)
    weights[0] = 1.0
    if n % 2 == 0:
        weights[-1] = 1.0
    return float(np.sum(weights * half) / n)


def _scalar_variance(value, name: str) -> float | None:
    if isinstance(value, str):
        if value != "auto":
            raise ParameterError(f"{name} must be a number or 'auto', got {value!r}")
        return None
    if value is None:
        raise ParameterError(f"{name} is required: a number ((m/s^2)^2) or 'auto'")
    array = np.asarray(value, dtype=float)
    scalar = float(array.ravel()[0] if array.ndim < 2 else array[0, 0])
    if not math.isfinite(scalar) or scalar <= 0:
        raise ParameterError(f"{name} must be positive, got {value!r} (m/s^2)^2")
    return scalar


def _maximise(whittle, q_r, sigma2):
    """Maximise the Whittle likelihood over the variances not given (log10 scale)."""
    free = [q_r is None, sigma2 is None]
    # Start: the AKF-scale road increment and a residual 1e-3 of the measured acceleration level.
    q_start = 1e6 if q_r is None else q_r
    sigma_start = 1e-5 if sigma2 is None else sigma2

    def unpack(p):
        values = [q_start, sigma_start]
        index = 0
        for j in range(2):
            if free[j]:
                values[j] = 10.0 ** p[index]
                index += 1
        return values

    def cost(p):
        return -whittle(*unpack(p))

    starts = np.log10([v for v, f in zip((q_start, sigma_start), free) if f])
    # Coarse scan of each free log-variance (others at their start), then Nelder-Mead.
    best = starts.copy()
    for j in range(best.size):
        grid = best[j] + np.arange(-6.0, 6.5, 1.0)
        trial_costs = []
        for value in grid:
            trial = best.copy()
            trial[j] = value
            trial_costs.append(cost(trial))
        best[j] = grid[int(np.argmin(trial_costs))]
    solution = scipy.optimize.minimize(cost, best, method="Nelder-Mead",
                                       options={"xatol": 0.02, "fatol": 1e-3, "maxiter": 200})
    q_value, sigma_value = unpack(solution.x)
    return q_value, sigma_value, {"tuning_evaluations": int(solution.nfev),
                                  "tuned_log10": [float(v) for v in solution.x]}
