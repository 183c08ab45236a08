"""Checks of a finished estimate that show when the estimator settings were poor.

Without the "actual" contact-point acceleration (field data) the estimate
itself has to show whether it can be trusted.  Three figures, each per
channel and after a start-up transient:

* the *roughness* of the estimate, :math:`\\mathrm{RMS}(\\Delta\\hat u)/
  \\mathrm{RMS}(\\hat u)` with :math:`\\Delta\\hat u_k = \\hat u_{k+1} - \\hat
  u_k`.  A signal whose content lies below a frequency :math:`f` has at most
  :math:`2\\pi f\\Delta t`; a contact acceleration that the sampling resolves
  stays well below 1 (0.27 on the paper's scenarios at 1 kHz), white noise
  gives :math:`\\sqrt 2`, and an estimate that alternates from sample to
  sample up to 2.  Above :data:`ROUGHNESS_LIMIT` the estimate is mostly
  noise: the input variance is too large for the measurement noise (the
  paper's fixed settings with 0.5-5 % sensor noise give 1.8-1.95 and errors
  of 300-2000 %; likelihood tuning gives 0.24-0.30);
* the *relative posterior std*, :math:`\\mathrm{RMS}(\\sigma_{\\hat u})/
  \\mathrm{RMS}(\\hat u)`.  It is calibrated only when the covariances fit
  the data, so it is judged only after likelihood tuning
  (``input_variance = "auto"``); above :data:`POSTERIOR_STD_LIMIT` the
  measurements do not pin the input down;
* the *relative innovation* of each measured channel,
  :math:`\\mathrm{RMS}(\\mathbf e_j)/\\mathrm{RMS}(\\mathbf y_j)`, reported in
  the messages and metrics.

:func:`warn_if_poor_estimate` turns these into a
:class:`PoorEstimateWarning` that says what to change.  The roughness is
the trigger for poor settings because the other two alone raise false
alarms: on the noise-free paper run with the paper's fixed settings (1.2 %
error) the posterior std is 240 % of the estimate's RMS (Q_u = 1e6 is
far above what the data support, so the std is not calibrated) and the
axle channels' innovations are 50 times the 1e-4 noise floor.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from vbitools.estimation.augmented import augmented_model
from vbitools.estimation.gplfm import latent_force_model
from vbitools.estimation.problem import state_space_problem
from vbitools.estimation.registry import ESTIMATORS
from vbitools.estimation.steady import steady_state

__all__ = [
    "ROUGHNESS_LIMIT",
    "POSTERIOR_STD_LIMIT",
    "PoorEstimateWarning",
    "EstimateQuality",
    "estimate_quality",
    "warn_if_poor_estimate",
    "FALSE_ALARM_RATE",
    "NEGLIGIBLE_NOISE",
    "MODEL_ALLOWANCE",
    "CHECKED_METHODS",
    "NoiseMismatchWarning",
    "NoiseConsistency",
    "innovation_model",
    "noise_consistency",
    "warn_if_noise_contradicts",
]

#: Roughness RMS(diff)/RMS above which the estimate counts as noise-dominated, -.
ROUGHNESS_LIMIT = 1.0
#: Relative posterior std above which a likelihood-tuned estimate counts as uncertain, -.
POSTERIOR_STD_LIMIT = 0.5


class PoorEstimateWarning(UserWarning):
    """The estimate is dominated by noise or poorly determined (see :func:`warn_if_poor_estimate`)."""


@dataclass(frozen=True)
class EstimateQuality:
    """Figures of merit of an estimate that need no "actual" response.

    Parameters
    ----------
    input_names : tuple of str
        The estimated inputs.
    roughness : ndarray, shape (n_inputs,)
        RMS of the first difference over the RMS of the estimate, -.
    relative_posterior_std : ndarray, shape (n_inputs,)
        RMS posterior std over the RMS of the estimate, - (NaN where the
        estimator gives no std).
    output_names : tuple of str
        The measured channels.
    relative_innovation : ndarray, shape (n_outputs,)
        RMS innovation over the RMS measurement of each channel, -.
    tuned : bool
        True if the input variance was chosen by maximum likelihood.
    samples : int
        Number of samples the figures are computed over (after the skip).
    """

    input_names: tuple[str, ...]
    roughness: np.ndarray
    relative_posterior_std: np.ndarray
    output_names: tuple[str, ...]
    relative_innovation: np.ndarray
    tuned: bool
    samples: int

    def to_dict(self) -> dict:
        """JSON-ready dict (NaN becomes None)."""
        def floats(values):
            return [float(v) if np.isfinite(v) else None for v in np.ravel(values)]

        return {"roughness": floats(self.roughness), "relative_posterior_std": floats(self.relative_posterior_std),
                "relative_innovation": floats(self.relative_innovation), "tuned": bool(self.tuned),
                "samples": int(self.samples)}


def _rms(values: np.ndarray) -> np.ndarray:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)                  # all-NaN columns give NaN
        return np.sqrt(np.nanmean(np.asarray(values, dtype=float) ** 2, axis=0))


def _ratio(numerator: np.ndarray, denominator: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(denominator > 0, numerator / np.where(denominator > 0, denominator, 1.0), np.nan)


def estimate_quality(result, measurements, *, skip_time: float = 1.0) -> EstimateQuality:
    """Roughness, relative posterior std and relative innovation of an estimate.

    .. math::

        r_i = \\frac{\\mathrm{RMS}_k(\\hat u_{i,k+1} - \\hat u_{i,k})}{\\mathrm{RMS}_k(\\hat u_{i,k})},\\qquad
        s_i = \\frac{\\mathrm{RMS}_k(\\sigma_{i,k})}{\\mathrm{RMS}_k(\\hat u_{i,k})},\\qquad
        e_j = \\frac{\\mathrm{RMS}_k(y_{j,k} - \\hat y_{j,k|k-1})}{\\mathrm{RMS}_k(y_{j,k})}

    Parameters
    ----------
    result : EstimationResult
        The estimate (:func:`vbitools.estimation.estimate`).
    measurements : array_like, shape (n_time, n_outputs)
        The measurements it was computed from, output units (NaN = missing).
    skip_time : float
        Start-up transient left out, s (measured from ``result.time[0]``);
        nothing is left out when the record is shorter than twice this.

    Returns
    -------
    EstimateQuality
    """
    time = np.asarray(result.time, dtype=float)
    start = 0
    if time.size and time[-1] - time[0] >= 2.0 * float(skip_time):
        start = int(np.searchsorted(time, time[0] + float(skip_time)))
    estimate = np.asarray(result.input_estimate, dtype=float)[start:]
    std = np.asarray(result.input_std, dtype=float)[start:]
    y = np.asarray(measurements, dtype=float)[start:]
    innovations = np.asarray(result.innovations, dtype=float)[start:]
    level = _rms(estimate)
    steps = _rms(np.diff(estimate, axis=0)) if estimate.shape[0] > 1 else np.full(estimate.shape[1], np.nan)
    details = result.details if isinstance(result.details, dict) else {}
    tuned = any(details.get(key) is not None for key in ("input_variance_search", "hyperparameter_search"))
    return EstimateQuality(
        input_names=tuple(result.input_names), roughness=_ratio(steps, level),
        relative_posterior_std=_ratio(_rms(std), level), output_names=tuple(result.output_names),
        relative_innovation=_ratio(_rms(innovations), _rms(y)), tuned=bool(tuned), samples=int(estimate.shape[0]))


def warn_if_poor_estimate(result, measurements, *, skip_time: float = 1.0, stacklevel: int = 2) -> EstimateQuality:
    """Warn (:class:`PoorEstimateWarning`) if the estimate shows that the settings were poor.

    Two checks (see the module docstring): the roughness of any input above
    :data:`ROUGHNESS_LIMIT` (noise-dominated estimate: lower the input
    variance, best by ``input_variance = "auto"``, and use the smoother),
    and, after likelihood tuning, a relative posterior std above
    :data:`POSTERIOR_STD_LIMIT` (the measurements do not determine the
    input; more or better sensors are needed).

    Parameters
    ----------
    result : EstimationResult
        The estimate.
    measurements : array_like, shape (n_time, n_outputs)
        The measurements, output units.
    skip_time : float
        Start-up transient left out, s.
    stacklevel : int
        Passed to :func:`warnings.warn`.

    Returns
    -------
    EstimateQuality
    """
    quality = estimate_quality(result, measurements, skip_time=skip_time)
    innovation = np.nanmax(quality.relative_innovation) if np.any(np.isfinite(quality.relative_innovation)) \
        else float("nan")
    rough = [i for i, value in enumerate(quality.roughness) if np.isfinite(value) and value > ROUGHNESS_LIMIT]
    if rough:
        worst = max(rough, key=lambda i: quality.roughness[i])
        std = quality.relative_posterior_std[worst]
        std_text = f", posterior std {100 * std:.0f} % of its RMS" if np.isfinite(std) else ""
        if _takes_input_variance(result.method):
            advice = ("input_variance is too large for the measurement noise: set estimator.input_variance = "
                      "\"auto\" and estimator.method = \"aks\", or leave [estimator] out for the defaults "
                      "(the latent force smoother, tuned by likelihood)")
        else:
            advice = (f"estimator {result.method!r} has no input model to damp it (see docs/estimation.md for "
                      f"when it fails); leave [estimator] out for the defaults (the latent force smoother, "
                      f"tuned by likelihood)")
        warnings.warn(
            f"the {quality.input_names[worst]} estimate is dominated by noise: its sample-to-sample change is "
            f"{quality.roughness[worst]:.2f} times its RMS (a contact acceleration the sampling resolves stays "
            f"below {ROUGHNESS_LIMIT:g}; white noise gives 1.41){std_text}, relative innovation up to "
            f"{innovation:.3g}; {advice}",
            PoorEstimateWarning, stacklevel=stacklevel)
        return quality
    if quality.tuned:
        uncertain = [i for i, value in enumerate(quality.relative_posterior_std)
                     if np.isfinite(value) and value > POSTERIOR_STD_LIMIT]
        if uncertain:
            worst = max(uncertain, key=lambda i: quality.relative_posterior_std[i])
            warnings.warn(
                f"the {quality.input_names[worst]} estimate is poorly determined: its posterior std is "
                f"{100 * quality.relative_posterior_std[worst]:.0f} % of its RMS after likelihood tuning "
                f"(relative innovation up to {innovation:.3g}); the measurements do not pin the contact "
                f"acceleration down (sensor noise too high or too few sensors): expect errors of that order",
                PoorEstimateWarning, stacklevel=stacklevel)
    return quality


def _takes_input_variance(method: str) -> bool:
    """Whether the registered estimator ``method`` has an ``input_variance`` setting (the advice differs)."""

    estimator = ESTIMATORS.get(method)
    return estimator is None or "input_variance" in estimator.settings


# --------------------------------------------------------------------------------------------------------------
# Declared against observed noise: the normalised innovations
# --------------------------------------------------------------------------------------------------------------

#: False-alarm rate of :func:`warn_if_noise_contradicts`, per channel and per test (two tests), -.
FALSE_ALARM_RATE = 1e-3
#: Smallest upper limit of the mean squared normalised innovation, -.  The input model (a random walk, a
#: Matérn process) only approximates a contact acceleration, so even with the noise declared right the figure
#: departs from 1: up to 1.12 on the paper's sprung mass with 10-20 % sensor noise and tuned settings.  Declared
#: noise that is too small gives 1.8-40 on the paper's trucks.
MODEL_ALLOWANCE = 1.5
#: Lags of the innovation autocorrelation used for the effective sample count.
CORRELATION_LAGS = 20
#: Estimators whose ``innovations`` are one-step-ahead prediction errors of a Kalman filter whose model
#: :func:`innovation_model` can rebuild from the result (random-walk or latent-force input).
CHECKED_METHODS = ("akf", "akf-steady", "aks", "gplfm", "gplfm-smoother")
#: Declared noise std, as a fraction of the channel RMS, below which the "declared noise too large" test is not
#: made: such a channel is declared practically noise-free (the 1e-4 floor of ``measurement_variance = "noise"``
#: with ``sensors.noise = 0``), and the filter trusts it whatever the test would say.
NEGLIGIBLE_NOISE = 1e-3


class NoiseMismatchWarning(PoorEstimateWarning):
    """The declared measurement or input variance contradicts the innovations (see :func:`warn_if_noise_contradicts`)."""


@dataclass(frozen=True)
class NoiseConsistency:
    """Declared noise against what the innovations show, per measured channel.

    Parameters
    ----------
    output_names : tuple of str
        The measured channels.
    normalised_innovation : ndarray, shape (n_outputs,)
        :math:`\\overline{e_j^2}/S_{jj}`: mean squared innovation over the
        variance the filter's model predicts for it, - (1 when the declared
        model holds).
    noise_ratio : ndarray, shape (n_outputs,)
        :math:`\\overline{e_j^2}/R_{jj}`: mean squared innovation over the
        declared measurement variance, - (at least 1 when the declared noise
        is not larger than the actual one).
    effective_samples : ndarray, shape (n_outputs,)
        Number of independent samples the means are worth, -.
    upper_limit, lower_limit : ndarray, shape (n_outputs,)
        The thresholds the two ratios were compared with, -.
    lag_one_correlation : ndarray, shape (n_outputs,)
        Lag-1 autocorrelation of the innovations, - (0 for an optimal filter).
    tested_noise : ndarray of bool, shape (n_outputs,)
        Channels whose declared noise std is at least :data:`NEGLIGIBLE_NOISE`
        of their RMS (the only ones the lower test is made on).
    """

    output_names: tuple[str, ...]
    normalised_innovation: np.ndarray
    noise_ratio: np.ndarray
    effective_samples: np.ndarray
    upper_limit: np.ndarray
    lower_limit: np.ndarray
    lag_one_correlation: np.ndarray
    tested_noise: np.ndarray

    @property
    def too_small(self) -> np.ndarray:
        """Channels whose innovations are larger than the declared model allows (variances too small)."""
        return np.isfinite(self.normalised_innovation) & (self.normalised_innovation > self.upper_limit)

    @property
    def too_large(self) -> np.ndarray:
        """Channels whose innovations are smaller than the declared measurement noise alone."""
        return self.tested_noise & np.isfinite(self.noise_ratio) & (self.noise_ratio < self.lower_limit)

    def to_dict(self) -> dict:
        """JSON-ready dict (NaN becomes None)."""
        def floats(values):
            return [float(v) if np.isfinite(v) else None for v in np.ravel(values)]

        return {"normalised_innovation": floats(self.normalised_innovation), "noise_ratio": floats(self.noise_ratio),
                "effective_samples": floats(self.effective_samples), "upper_limit": floats(self.upper_limit),
                "lower_limit": floats(self.lower_limit), "lag_one_correlation": floats(self.lag_one_correlation)}


def innovation_model(result, system, measurements):
    """The augmented model of the filter that produced ``result``'s innovations, or None.

    Rebuilt from the covariances the result records: the random-walk input
    of the augmented Kalman filter and smoother (paper Eqs. 28-31), or the
    Matérn latent force model of ``gplfm`` (its kernel, length scale and
    force variance are in ``result.details``).

    Parameters
    ----------
    result : EstimationResult
        The estimate.
    system : control.StateSpace
        The discrete system it was computed with.
    measurements : array_like, shape (n_time, n_outputs)
        The measurements, output units.

    Returns
    -------
    AugmentedModel or None
        None for estimators not in :data:`CHECKED_METHODS`.
    """

    if result.method not in CHECKED_METHODS:
        return None
    if result.method.startswith("gplfm"):

        details = result.details if isinstance(result.details, dict) else {}
        if not all(key in details for key in ("kernel", "length_scale", "force_variance")):
            return None
        problem = state_space_problem(system, measurements, state_variance=result.state_variance,
                                      measurement_variance=result.measurement_variance, method=result.method)
        return latent_force_model(problem, kernel=details["kernel"], length_scale=float(details["length_scale"]),
                                  force_variance=float(details["force_variance"]))
    return augmented_model(system, input_variance=result.input_variance, state_variance=result.state_variance,
                           measurement_variance=result.measurement_variance, check=False)


def _effective_samples(z: np.ndarray, lags: int) -> float:
    """N / (1 + 2 sum_k rho_k^2): the independent samples a mean of squares of a Gaussian sequence is worth.

    For a stationary Gaussian sequence with autocorrelation rho_k,
    var(mean(z^2)) = 2 sigma^4 (1 + 2 sum_k rho_k^2) / N.
    """
    z = z[np.isfinite(z)]
    n = z.size
    if n < 2 * lags + 2:
        return float(n)
    z = z - np.mean(z)
    c0 = float(np.dot(z, z))
    if c0 <= 0:
        return float(n)
    rho = np.array([np.dot(z[:-k], z[k:]) / c0 for k in range(1, lags + 1)])
    return float(n / (1.0 + 2.0 * np.sum(rho ** 2)))


def noise_consistency(result, system, measurements, *, skip_time: float = 1.0,
                      false_alarm_rate: float = FALSE_ALARM_RATE, lags: int = CORRELATION_LAGS):
    """Compare the declared noise with the innovations of the filter, channel by channel.

    Two statistics per measured channel j, over the samples after
    ``skip_time``, with the steady-state innovation covariance
    :math:`\\mathbf S = \\mathbf C^a\\mathbf P\\mathbf C^{aT} + \\mathbf R`
    of the filter's declared model (:func:`innovation_model`):

    * :math:`\\overline{e_j^2}/S_{jj}`.  If the declared model holds, the
      innovations are white with variance :math:`S_{jj}` and
      :math:`N\\,\\overline{e_j^2}/S_{jj}` is chi-square with N degrees of
      freedom.  Far above 1, the data vary more than the declared model
      allows: ``measurement_variance`` (or ``input_variance``) is too small.
      Real contact accelerations are not a random walk, so the input model
      never holds exactly; tuned and fixed settings with the right noise
      leave this ratio near or below 1 (0.3-0.9 on the paper's truck at
      0.5-5 % noise, up to 1.12 on its sprung mass at 10-20 % noise), which
      is why only the upper tail is tested, and never below
      :data:`MODEL_ALLOWANCE`.
    * :math:`\\overline{e_j^2}/Q_{y,jj}`.  The innovation
      :math:`e_k = \\mathbf C^a(\\mathbf x_k - \\hat{\\mathbf x}_{k|k-1}) + \\mathbf v_k`
      contains the sensor noise of sample k, which the prediction has not
      seen, so its variance is at least the actual noise variance whatever
      the input model: a mean square below :math:`Q_{y,jj}` (beyond chance)
      shows that the declared noise is larger than the actual one.  Not
      tested on channels declared practically noise-free (declared std below
      :data:`NEGLIGIBLE_NOISE` of the channel RMS).

    Each is compared with the chi-square quantile of
    :math:`N_\\mathrm{eff}` degrees of freedom, scaled by
    :math:`1/N_\\mathrm{eff}`, at ``false_alarm_rate``: upper
    :math:`\\max(\\chi^2_{1-\\alpha}(N_\\mathrm{eff})/N_\\mathrm{eff},`
    :data:`MODEL_ALLOWANCE` :math:`)` (the chi-square quantile bounds the
    false alarms of sampling, the allowance those of the input model), lower
    :math:`\\chi^2_{\\alpha}(N_\\mathrm{eff})/N_\\mathrm{eff}`.  A filter with
    wrong settings has correlated innovations, which makes a mean of squares
    worth fewer samples: :math:`N_\\mathrm{eff} = N/(1 + 2\\sum_{k=1}^{L}
    \\rho_k^2)` with the innovations' autocorrelation :math:`\\rho_k` up to
    ``lags`` (the variance of the mean of squares of a Gaussian sequence).

    Parameters
    ----------
    result : EstimationResult
        The estimate.
    system : control.StateSpace
        The discrete system it was computed with.
    measurements : array_like, shape (n_time, n_outputs)
        The measurements, output units (NaN = missing).
    skip_time : float
        Start-up transient left out, s (none when the record is shorter than twice this).
    false_alarm_rate : float
        Probability per channel and test of a warning when the declared model holds, -.
    lags : int
        Autocorrelation lags for the effective sample count.

    Returns
    -------
    NoiseConsistency or None
        None when the estimator's model cannot be rebuilt (:data:`CHECKED_METHODS`)
        or has no steady state.
    """
    import scipy.stats


    model = innovation_model(result, system, measurements)
    if model is None:
        return None
    try:
        S = np.asarray(steady_state(model).innovation_covariance, dtype=float)
    except (ValueError, np.linalg.LinAlgError):
        return None
    time = np.asarray(result.time, dtype=float)
    start = 0
    if time.size and time[-1] - time[0] >= 2.0 * float(skip_time):
        start = int(np.searchsorted(time, time[0] + float(skip_time)))
    e = np.asarray(result.innovations, dtype=float)[start:]
    R = np.diag(np.asarray(result.measurement_variance, dtype=float))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        square = np.nanmean(e ** 2, axis=0)
    z = e / np.sqrt(np.where(np.diag(S) > 0, np.diag(S), np.nan))
    effective = np.array([_effective_samples(z[:, j], lags) for j in range(e.shape[1])])
    lag_one = np.array([_lag_one(z[:, j]) for j in range(e.shape[1])])
    tested = np.sqrt(R) >= NEGLIGIBLE_NOISE * _rms(np.asarray(measurements, dtype=float)[start:])
    dof = np.maximum(effective, 1.0)
    upper = np.maximum(scipy.stats.chi2.ppf(1.0 - false_alarm_rate, dof) / dof, MODEL_ALLOWANCE)
    lower = scipy.stats.chi2.ppf(false_alarm_rate, dof) / dof
    return NoiseConsistency(output_names=tuple(result.output_names), normalised_innovation=_ratio(square, np.diag(S)),
                            noise_ratio=_ratio(square, R), effective_samples=effective, upper_limit=upper,
                            lower_limit=lower, lag_one_correlation=lag_one, tested_noise=tested)


def _lag_one(z: np.ndarray) -> float:
    pairs = np.isfinite(z[1:]) & np.isfinite(z[:-1])
    if pairs.sum() < 3:
        return float("nan")
    a, b = z[1:][pairs], z[:-1][pairs]
    denominator = np.sqrt(np.dot(a - a.mean(), a - a.mean()) * np.dot(b - b.mean(), b - b.mean()))
    return float(np.dot(a - a.mean(), b - b.mean()) / denominator) if denominator > 0 else float("nan")


def warn_if_noise_contradicts(result, system, measurements, *, skip_time: float = 1.0, stacklevel: int = 2):
    """Warn (:class:`NoiseMismatchWarning`) when the declared noise contradicts the innovations.

    See :func:`noise_consistency` for the two tests and their false-alarm
    rate.  One warning names the channels, the observed and the allowed
    ratios and the setting to change.

    Parameters
    ----------
    result : EstimationResult
        The estimate.
    system : control.StateSpace
        The discrete system it was computed with.
    measurements : array_like, shape (n_time, n_outputs)
        The measurements, output units.
    skip_time : float
        Start-up transient left out, s.
    stacklevel : int
        Passed to :func:`warnings.warn`.

    Returns
    -------
    NoiseConsistency or None
    """
    check = noise_consistency(result, system, measurements, skip_time=skip_time)
    if check is None:
        return None
    names = check.output_names
    small, large = np.flatnonzero(check.too_small), np.flatnonzero(check.too_large)
    total = len(names)
    if small.size:
        j = small[np.argmax(check.normalised_innovation[small] / check.upper_limit[small])]
        warnings.warn(
            f"the declared noise contradicts the data: on {small.size} of {total} channels the innovations are "
            f"larger than the declared model allows; worst {names[j]}: mean squared innovation "
            f"{check.normalised_innovation[j]:.3g} times its predicted variance (1 if the declared settings hold; "
            f"limit {check.upper_limit[j]:.3g}, the chi-square limit at a false-alarm rate of {FALSE_ALARM_RATE:g} "
            f"or the input model's allowance {MODEL_ALLOWANCE:g}), innovation RMS "
            f"{np.sqrt(check.noise_ratio[j] * result.measurement_variance[j, j]):.3g} against a declared noise std "
            f"of {np.sqrt(result.measurement_variance[j, j]):.3g} (output units); the declared measurement_variance "
            f"(sensors.noise) is too small for these data, or input_variance is: declare the sensors' actual "
            f"noise, or set estimator.input_variance = \"auto\"",
            NoiseMismatchWarning, stacklevel=stacklevel)
    if large.size:
        j = large[np.argmin(check.noise_ratio[large] / check.lower_limit[large])]
        warnings.warn(
            f"the declared noise contradicts the data: on {large.size} of {total} channels the innovations are "
            f"smaller than the declared sensor noise alone; worst {names[j]}: innovation RMS "
            f"{np.sqrt(check.noise_ratio[j] * result.measurement_variance[j, j]):.3g} against a declared noise std "
            f"of {np.sqrt(result.measurement_variance[j, j]):.3g} (output units; an innovation contains the sensor "
            f"noise, so it cannot be smaller, limit {np.sqrt(check.lower_limit[j]):.3g} times the declared std at a "
            f"false-alarm rate of {FALSE_ALARM_RATE:g}); lower sensors.noise (or estimator.measurement_variance) "
            f"to the sensors' actual noise",
            NoiseMismatchWarning, stacklevel=stacklevel)
    return check
