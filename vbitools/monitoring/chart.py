r"""Baseline and control chart of a bridge's identified frequencies over many passes.

A drive-by pass gives the bridge's frequencies with a scatter of a few tenths
of a per cent to a few per cent (road, noise, speed), and the bridge's own
frequencies move with its temperature by about as much as a local loss of
stiffness moves them.  One pass therefore says little; many passes, compared
with what the healthy bridge did, do.

:func:`learn_baseline` learns from healthy passes, mode by mode,

.. math::

    f_{pj} = a_j + b_j\,(T_p - \bar T) + e_{pj},

the frequency :math:`a_j` at the baseline's mean temperature :math:`\bar T`,
its temperature slope :math:`b_j` (Hz/°C, by least squares) and the
covariance :math:`\Sigma` of what this does not explain (identification
scatter and everything else), robust to modes not found in some passes and
to a few wrong identifications (:data:`OUTLIER_THRESHOLD`).

:func:`control_chart` compares new passes with it through their residuals
:math:`r_p = f_p - \hat a - \hat b (T_p - \bar T)`:

``method="t2"``
    Hotelling's :math:`T^2` of each pass on its own (any change, either
    sign); the limit is the F-distribution quantile of a *future*
    observation when the baseline (mean, slope and covariance) is estimated
    from :math:`n` passes.
``method="ewma"``
    An exponentially weighted moving average of each pass's residual
    projected on the direction of a stiffness loss (all frequencies down,
    weighted by :math:`\Sigma^{-1}`); one-sided; the limit follows from the
    EWMA's exact variance with the baseline's estimation error included.
    It sees small persistent drops that no single pass shows.

Both limits are set for a stated **per-pass false-alarm probability**
:math:`\alpha` (``false_alarm_rate``): on a healthy bridge each pass is above
the limit with probability :math:`\alpha`, averaged over the baselines one
might have learnt (derivations in ``docs/monitoring.md``).  For the
:math:`T^2` chart, whose passes are independent given the baseline, the
in-control average run length is about :math:`1/\alpha`; the EWMA's alarms
come in runs, so its first false alarm comes later than :math:`1/\alpha` on
average. Both closed forms assume Gaussian scatter; ``limits="bootstrap"``
sets the EWMA's limit from the baseline's own residuals instead (for a heavy
tail of the identification's errors; :func:`control_chart`).

With the passes' standard deviations (``std``, the identification's
``uncertainty_hz``) the baseline is *weighted*: each entry's variance is
:math:`s_{pj}^2 + \tau_j^2`, :math:`\tau_j^2` the scatter the stds do not
explain (Paule-Mandel), the line is fitted by weighted least squares, and
the chart standardises each new pass by its own std, so that a pass with
a large std counts less; the EWMA of the standardised residuals is clipped
at ``clip`` (Huber) and its Gaussian limit includes the
clip's moments (:func:`clipped_moments`) and the weighted fit's error.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
from scipy import optimize, stats
from scipy.signal import lfilter

from vbitools.errors import MismatchError, ParameterError

__all__ = [
    "Baseline",
    "Chart",
    "learn_baseline",
    "control_chart",
    "t2_limit",
    "ewma_variance",
    "METHODS",
    "OUTLIER_THRESHOLD",
    "DEFAULT_FALSE_ALARM_RATE",
    "DEFAULT_SMOOTHING",
    "DEFAULT_CLIP",
    "LIMITS",
    "DEFAULT_RESAMPLES",
    "clipped_moments",
]

#: Control-chart methods of :func:`control_chart`.
METHODS = ("ewma", "t2")
#: A baseline entry whose residual is more than this many robust standard deviations (1.4826 times the
#: median absolute deviation) from its mode's fit is an outlier and left out: a Gaussian entry is beyond
#: 4 standard deviations with probability 6e-5, so the rejection hardly biases the covariance, while a wrong
#: peak (tens of standard deviations away) is always caught.
OUTLIER_THRESHOLD = 4.0
#: Default per-pass false-alarm probability of the control limit, -.
DEFAULT_FALSE_ALARM_RATE = 0.01
#: Default EWMA smoothing constant lambda, -: an average over about (2 - lambda) / lambda = 19 passes.
DEFAULT_SMOOTHING = 0.1
#: The EWMA's per-pass input (a residual in standard deviations) is clipped to +- this value, so that one
#: wrong identification cannot raise an alarm on its own; a Gaussian pass exceeds it with probability 6e-5.
DEFAULT_CLIP = 4.0
#: How the EWMA's limit is set (``limits`` of :func:`control_chart`): from the Gaussian closed form, or
#: from a bootstrap of the baseline's own residuals.
LIMITS = ("gaussian", "bootstrap")
#: Bootstrap series behind a ``limits="bootstrap"`` limit: at alpha = 0.01 about 40 of them lie above
#: it, so the realised false-alarm probability of the limit has a relative standard error of about 16 %.
DEFAULT_RESAMPLES = 4000


def _frozen(value, dtype=float) -> np.ndarray:
    array = np.array(value, dtype=dtype)
    array.setflags(write=False)
    return array


@dataclass(frozen=True)
class Baseline:
    r"""What a healthy bridge's passes look like (:func:`learn_baseline`).

    Attributes
    ----------
    mean_hz : ndarray, shape (m,)
        Frequency of each mode at :attr:`reference_temperature`, Hz.
    slope_hz_per_degc : ndarray, shape (m,)
        Temperature slope of each mode, Hz/°C (zeros without temperature).
    covariance_hz2 : ndarray, shape (m, m)
        Covariance of the residuals (what mean and slope do not explain),
        Hz^2, positive definite.
    reference_temperature : float
        Mean temperature of the baseline's passes, °C (NaN without temperature).
    temperature_spread : float
        Sum of squared deviations of the baseline's temperatures from
        :attr:`reference_temperature`, °C^2 (NaN without temperature).
    passes_used : ndarray of int, shape (m,)
        Passes in which each mode was found and kept (not an outlier).
    pair_counts : ndarray of int, shape (m, m)
        Passes in which both modes of a pair were kept.
    outliers : ndarray of bool, shape (n_passes, m)
        Entries of the baseline's passes left out as outliers.
    median_std_hz : ndarray, shape (m,)
        Median of the per-pass identification standard deviations of the
        kept entries, Hz (NaN without ``std``): compare with
        ``sqrt(diag(covariance_hz2))``, the scatter actually seen.
    n_passes : int
        Passes given to the baseline.
    residuals_hz : ndarray, shape (n_passes, m)
        Residual of each entry found from its mode's line, Hz, outliers
        included (NaN where not found): what ``limits="bootstrap"``
        resamples.
    temperature_deviation : ndarray, shape (n_passes,)
        Temperature of each baseline pass less :attr:`reference_temperature`,
        °C (zeros without temperature).
    weighted : bool
        Whether the passes are weighted by their standard deviations
        (:func:`learn_baseline` with ``std``): the line is then fitted by
        weighted least squares and the chart standardises each pass by its
        own standard deviation.
    between_std_hz : ndarray, shape (m,)
        Weighted baselines: the pass-to-pass scatter :math:`\tau_j` that the
        passes' standard deviations do not explain, Hz (Paule-Mandel
        estimate; empty unweighted).
    correlation : ndarray, shape (m, m)
        Weighted baselines: correlation of the standardised residuals
        between modes, - (empty unweighted).
    estimate_covariance_hz2 : ndarray, shape (m * terms, m * terms)
        Weighted baselines: covariance of the fitted intercepts and slopes,
        ordered ``a_1, b_1, a_2, b_2, ...`` (``a_1, a_2, ...`` without
        temperature), Hz^2, Hz^2/°C and Hz^2/°C^2 (empty unweighted).
    scale_hz : ndarray, shape (n_passes, m)
        Weighted baselines: each entry's total standard deviation
        :math:`\sqrt{s_{pj}^2 + \tau_j^2}`, Hz (NaN where not found; empty
        unweighted).
    """

    mean_hz: np.ndarray
    slope_hz_per_degc: np.ndarray
    covariance_hz2: np.ndarray
    reference_temperature: float
    temperature_spread: float
    passes_used: np.ndarray
    pair_counts: np.ndarray
    outliers: np.ndarray = field(repr=False)
    median_std_hz: np.ndarray = field(repr=False)
    n_passes: int = 0
    residuals_hz: np.ndarray = field(repr=False, default_factory=lambda: np.empty((0, 0)))
    temperature_deviation: np.ndarray = field(repr=False, default_factory=lambda: np.empty(0))
    weighted: bool = False
    between_std_hz: np.ndarray = field(repr=False, default_factory=lambda: np.empty(0))
    correlation: np.ndarray = field(repr=False, default_factory=lambda: np.empty((0, 0)))
    estimate_covariance_hz2: np.ndarray = field(repr=False, default_factory=lambda: np.empty((0, 0)))
    scale_hz: np.ndarray = field(repr=False, default_factory=lambda: np.empty((0, 0)))
    _bootstrap: dict = field(repr=False, compare=False, default_factory=dict)   # resampled baselines, by seed

    def __post_init__(self) -> None:
        for name in ("mean_hz", "slope_hz_per_degc", "covariance_hz2", "median_std_hz", "residuals_hz",
                     "temperature_deviation", "between_std_hz", "correlation", "estimate_covariance_hz2",
                     "scale_hz"):
            object.__setattr__(self, name, _frozen(getattr(self, name)))
        for name in ("passes_used", "pair_counts"):
            object.__setattr__(self, name, _frozen(getattr(self, name), int))
        object.__setattr__(self, "outliers", _frozen(self.outliers, bool))

    @property
    def n_modes(self) -> int:
        """Number of modes, -."""
        return int(self.mean_hz.size)

    @property
    def with_temperature(self) -> bool:
        """Whether the baseline has a temperature model."""
        return bool(np.isfinite(self.reference_temperature))

    @property
    def effective_passes(self) -> int:
        """Fewest passes behind any entry of the covariance (the ``n`` of the limits), -."""
        return int(self.pair_counts.min())

    @property
    def degrees_of_freedom(self) -> int:
        """Degrees of freedom of the covariance: :attr:`effective_passes` less the fitted terms per mode, -."""
        return self.effective_passes - (2 if self.with_temperature else 1)

    @property
    def std_hz(self) -> np.ndarray:
        """Residual standard deviation of each mode, Hz."""
        return np.sqrt(np.diag(self.covariance_hz2))

    def predicted_hz(self, temperature=None) -> np.ndarray:
        """Frequencies the baseline expects, Hz.

        Parameters
        ----------
        temperature : array_like, shape (n,), optional
            Bridge temperatures, °C (ignored without a temperature model).

        Returns
        -------
        ndarray, shape (n, m), or (1, m) without temperatures
        """
        if temperature is None or not self.with_temperature:
            return self.mean_hz[None, :]
        t = np.asarray(temperature, dtype=float).reshape(-1, 1)
        return self.mean_hz[None, :] + self.slope_hz_per_degc[None, :] * (t - self.reference_temperature)


@dataclass(frozen=True)
class Chart:
    """A control chart of passes against a baseline (:func:`control_chart`).

    Attributes
    ----------
    method : str
        ``"t2"`` or ``"ewma"``.
    statistic : ndarray, shape (n_passes,)
        Per-pass statistic, - (T²; or the EWMA of the standardised
        projected residual, positive for lower frequencies). T²: NaN for a
        pass without any mode found; EWMA: such a pass keeps the previous
        value (NaN before the first pass with a mode).
    limit : ndarray, shape (n_passes,)
        Control limit of each pass, - (same units as ``statistic``).
    alarms : ndarray of int
        Indices of the passes whose statistic exceeds its limit.
    first_detection : int or None
        Index of the first alarm (None: none).
    contributions : ndarray, shape (n_passes, n_modes)
        Part of each pass's statistic due to each mode, -; the rows sum to
        ``statistic``.
    residuals_hz : ndarray, shape (n_passes, n_modes)
        Identified minus predicted frequencies, Hz (NaN where not found).
    false_alarm_rate : float
        Per-pass false-alarm probability the limit is set for, -.
    smoothing : float
        EWMA smoothing constant lambda, - (NaN for ``"t2"``).
    """

    method: str
    statistic: np.ndarray
    limit: np.ndarray
    alarms: np.ndarray
    first_detection: int | None
    contributions: np.ndarray = field(repr=False)
    residuals_hz: np.ndarray = field(repr=False)
    false_alarm_rate: float = DEFAULT_FALSE_ALARM_RATE
    smoothing: float = float("nan")

    def __post_init__(self) -> None:
        for name in ("statistic", "limit", "contributions", "residuals_hz"):
            object.__setattr__(self, name, _frozen(getattr(self, name)))
        object.__setattr__(self, "alarms", _frozen(self.alarms, int))

    @property
    def alarm(self) -> np.ndarray:
        """Whether each pass is above its limit, bool, shape (n_passes,)."""
        return np.nan_to_num(self.statistic, nan=-np.inf) > self.limit

    @property
    def detected(self) -> bool:
        """Whether any pass raised an alarm."""
        return self.first_detection is not None


# --- limits (closed forms) -----------------------------------------------------------------------
def t2_limit(false_alarm_rate: float, modes: int, degrees_of_freedom: int) -> float:
    r"""Upper control limit of Hotelling's T² for a future pass, -.

    With the residual covariance estimated with :math:`\nu` degrees of
    freedom and the residual scaled by its own variance (``1 + h``, see
    :func:`control_chart`), a healthy pass's statistic is distributed as
    :math:`\frac{\nu q}{\nu - q + 1} F(q, \nu - q + 1)` exactly (Gaussian
    data). Without temperature :math:`\nu = n - 1` and the limit is the
    classical :math:`\frac{q (n + 1)(n - 1)}{n (n - q)} F_{1-\alpha}(q, n - q)`
    once the factor ``1 + 1/n`` is moved to the limit.

    Parameters
    ----------
    false_alarm_rate : float
        Per-pass false-alarm probability alpha, in (0, 1).
    modes : int
        Number q of modes in the pass, >= 1.
    degrees_of_freedom : int
        Degrees of freedom nu of the covariance, >= q.

    Returns
    -------
    float
    """
    alpha = _check_rate(false_alarm_rate)
    q, nu = int(modes), int(degrees_of_freedom)
    if q < 1 or nu < q:
        raise ParameterError(f"the T2 limit needs at least one mode and degrees_of_freedom >= modes, got "
                             f"modes = {q}, degrees_of_freedom = {nu}")
    return _t2_quantile(alpha, q, nu)


@functools.lru_cache(maxsize=256)
def _t2_quantile(alpha: float, q: int, nu: int) -> float:
    return float(nu * q / (nu - q + 1) * stats.f.ppf(1.0 - alpha, q, nu - q + 1))


def ewma_variance(smoothing: float, passes: int | None = None) -> float:
    r"""Variance of an EWMA of unit-variance independent values, -.

    :math:`z_k = \lambda y_k + (1 - \lambda) z_{k-1}`, :math:`z_0 = 0`:
    :math:`\operatorname{Var} z_k = \frac{\lambda}{2 - \lambda}\,(1 - (1 - \lambda)^{2k})`,
    tending to :math:`\lambda / (2 - \lambda)`.

    Parameters
    ----------
    smoothing : float
        lambda, in (0, 1].
    passes : int, optional
        k, the number of values averaged (default: the asymptotic value).

    Returns
    -------
    float
    """
    lam = _check_smoothing(smoothing)
    asymptotic = lam / (2.0 - lam)
    if passes is None:
        return asymptotic
    return asymptotic * (1.0 - (1.0 - lam) ** (2 * int(passes)))


# --- the baseline --------------------------------------------------------------------------------
def learn_baseline(frequencies, std=None, temperature=None, *, passes=None, weighted=None) -> Baseline:
    r"""Learn a healthy bridge's frequencies, their temperature dependence and scatter.

    Mode by mode, over the passes in which the mode was found (finite
    frequency, and finite positive ``std`` where given), the line
    :math:`f = a + b (T - \bar T)` is fitted by least squares (just the mean
    :math:`a` without temperature), entries more than
    :data:`OUTLIER_THRESHOLD` robust standard deviations from it are left
    out and the fit repeated until the kept entries no longer change.  The
    covariance of the residuals is estimated pairwise: entry (j, k) from the
    passes in which both modes were kept, divided by the count less the
    fitted terms (unbiased), then made positive definite.  :math:`\bar T` is
    the mean temperature of all the baseline's passes.

    Parameters
    ----------
    frequencies : array_like, shape (n_passes, n_modes)
        Identified frequencies, Hz; NaN where a mode was not found.
    std : array_like, shape (n_passes, n_modes), optional
        Their standard deviations, Hz (e.g.
        :attr:`vbitools.identification.moving_observer.BridgeIdentification.uncertainty_hz`);
        an entry with a NaN or non-positive std counts as not found.
    temperature : array_like, shape (n_passes,), optional
        Bridge temperature of each pass, °C; without it no temperature
        model is learnt.
    passes : int, slice, bool mask or index array, optional
        The passes (rows) to learn from: an int takes the first that many
        (default: all).
    weighted : bool, optional
        Weight the passes by their ``std`` (default: when ``std`` is
        given). Mode by mode, each entry's variance is
        :math:`s_{pj}^2 + \tau_j^2`, with :math:`\tau_j^2` the scatter the
        stds do not explain (Paule-Mandel: the value at which the weighted
        residuals' sum of squares equals its expectation, the count less
        the fitted terms; zero when the stds explain all of it); the line
        is fitted by weighted least squares, the outlier rule applies to
        the standardised residuals :math:`r_{pj} / \sqrt{s_{pj}^2 +
        \tau_j^2}`, and the chart standardises each new pass by its own
        std (:func:`control_chart`). A pass with a large std then counts
        less.

    Returns
    -------
    Baseline

    Raises
    ------
    vbitools.errors.ParameterError
        Wrong shapes, non-finite temperatures, or too few passes: each mode
        needs more passes than modes plus fitted terms, and the temperatures
        must differ for a slope.
    """
    f, s, t = _inputs(frequencies, std, temperature, what="learn_baseline")
    if weighted is None:
        weighted = s is not None
    elif not isinstance(weighted, (bool, np.bool_)):
        raise ParameterError(f"learn_baseline: weighted must be True or False, got {weighted!r}")
    if weighted and s is None:
        raise ParameterError("learn_baseline: weighted=True needs the passes' std (Hz)")
    rows = _rows(passes, f.shape[0])
    f = f[rows]
    s = s[rows] if s is not None else None
    t = t[rows] if t is not None else None
    n, m = f.shape
    valid = np.isfinite(f)
    if s is not None:
        valid &= np.isfinite(s) & (s > 0)
    terms = 2 if t is not None else 1
    if t is not None:
        t_ref = float(np.mean(t))
        dt = t - t_ref
        spread = float(np.sum(dt ** 2))
        if not spread > 0:
            raise ParameterError(f"learn_baseline: the baseline's temperatures are all {t[0]!r} deg C; a "
                                 f"temperature model needs passes at different temperatures (or leave "
                                 f"temperature out)")
    else:
        t_ref, spread, dt = float("nan"), float("nan"), np.zeros(n)
    minimum = m + terms + 1
    if weighted:
        return _weighted_baseline(f, s, valid, dt, t_ref, spread, terms, minimum)
    mean = np.full(m, np.nan)
    slope = np.zeros(m)
    kept = np.zeros((n, m), dtype=bool)
    residual = np.full((n, m), np.nan)
    for j in range(m):
        ok = valid[:, j]
        if np.count_nonzero(ok) < minimum:
            raise ParameterError(f"learn_baseline: mode {j + 1} was found in {np.count_nonzero(ok)} of {n} "
                                 f"passes; a baseline of {m} mode(s) needs at least {minimum} per mode")
        keep = ok.copy()
        for _ in range(20):
            a, b = _line(dt[keep], f[keep, j], terms)
            r = f[:, j] - a - b * dt
            centre = np.median(r[keep])
            scale = 1.4826 * np.median(np.abs(r[keep] - centre))
            if not scale > 0:   # more than half the entries equal: keep every entry
                new = ok.copy()
            else:
                new = ok & (np.abs(r - centre) <= OUTLIER_THRESHOLD * scale)
            if np.count_nonzero(new) < minimum or np.array_equal(new, keep):
                break
            keep = new
        a, b = _line(dt[keep], f[keep, j], terms)
        mean[j], slope[j] = a, b
        kept[:, j] = keep
        residual[ok, j] = f[ok, j] - a - b * dt[ok]
    pairs = kept.T.astype(int) @ kept.astype(int)
    if pairs.min() < minimum:
        j, k = np.unravel_index(int(np.argmin(pairs)), pairs.shape)
        raise ParameterError(f"learn_baseline: modes {j + 1} and {k + 1} were both found in only {pairs[j, k]} "
                             f"passes; the covariance needs at least {minimum}")
    filled = np.where(kept, residual, 0.0)
    covariance = (filled.T @ filled) / (pairs - terms)
    covariance = _positive_definite(0.5 * (covariance + covariance.T))
    median_std = np.full(m, np.nan)
    if s is not None:
        median_std = np.array([np.median(s[kept[:, j], j]) for j in range(m)])
    return Baseline(mean_hz=mean, slope_hz_per_degc=slope, covariance_hz2=covariance, reference_temperature=t_ref,
                    temperature_spread=spread, passes_used=kept.sum(axis=0), pair_counts=pairs,
                    outliers=valid & ~kept, median_std_hz=median_std, n_passes=n, residuals_hz=residual,
                    temperature_deviation=dt)


def _weighted_baseline(f, s, valid, dt, t_ref, spread, terms, minimum) -> Baseline:
    """:func:`learn_baseline` with the passes weighted by their standard deviations (``weighted=True``)."""
    n, m = f.shape
    design = _design_rows(dt, terms)
    mean, slope, tau2 = np.full(m, np.nan), np.zeros(m), np.zeros(m)
    kept = np.zeros((n, m), dtype=bool)
    residual = np.full((n, m), np.nan)
    influence = np.zeros((m, terms, n))            # the estimates' weights on the entries: theta_j = H_j f_j
    for j in range(m):
        ok = valid[:, j]
        if np.count_nonzero(ok) < minimum:
            raise ParameterError(f"learn_baseline: mode {j + 1} was found in {np.count_nonzero(ok)} of {n} "
                                 f"passes; a baseline of {m} mode(s) needs at least {minimum} per mode")
        if terms == 2 and not np.ptp(dt[ok]) > 0:
            raise ParameterError("learn_baseline: the passes in which a mode was found all have the same "
                                 "temperature; a temperature model needs passes at different temperatures")
        keep = ok.copy()
        for _ in range(20):
            between = _paule_mandel(design[keep], f[keep, j], s[keep, j])
            theta = _weighted_line(design[keep], f[keep, j], 1.0 / (s[keep, j] ** 2 + between))
            standardised = (f[:, j] - design @ theta) / np.sqrt(s[:, j] ** 2 + between)
            centre = np.median(standardised[keep])
            scale = 1.4826 * np.median(np.abs(standardised[keep] - centre))
            if not scale > 0:
                new = ok.copy()
            else:
                with np.errstate(invalid="ignore"):
                    new = ok & (np.abs(standardised - centre) <= OUTLIER_THRESHOLD * scale)
            if np.count_nonzero(new) < minimum or np.array_equal(new, keep):
                break
            keep = new
        between = _paule_mandel(design[keep], f[keep, j], s[keep, j])
        w = 1.0 / (s[keep, j] ** 2 + between)
        theta = _weighted_line(design[keep], f[keep, j], w)
        normal = design[keep].T @ (w[:, None] * design[keep])
        influence[j][:, keep] = np.linalg.solve(normal, (w[:, None] * design[keep]).T)
        mean[j] = theta[0]
        slope[j] = theta[1] if terms == 2 else 0.0
        tau2[j] = between
        kept[:, j] = keep
        residual[ok, j] = f[ok, j] - design[ok] @ theta
    pairs = kept.T.astype(int) @ kept.astype(int)
    if pairs.min() < minimum:
        j, k = np.unravel_index(int(np.argmin(pairs)), pairs.shape)
        raise ParameterError(f"learn_baseline: modes {j + 1} and {k + 1} were both found in only {pairs[j, k]} "
                             f"passes; the covariance needs at least {minimum}")
    scale = np.where(valid, np.sqrt(np.where(valid, s, 0.0) ** 2 + tau2[None, :]), np.nan)
    filled = np.where(kept, residual, 0.0)
    covariance = (filled.T @ filled) / (pairs - terms)
    covariance = _positive_definite(0.5 * (covariance + covariance.T))
    standardised = np.where(kept, residual / np.where(valid, scale, 1.0), 0.0)
    correlation = (standardised.T @ standardised) / (pairs - terms)
    root = np.sqrt(np.diag(correlation))
    correlation = _positive_definite(0.5 * (correlation + correlation.T) / np.outer(root, root))
    # covariance of the estimates: entries of different passes are independent, those of one pass correlated
    # as the standardised residuals are; Cov(theta_j, theta_k) = H_j diag(R_jk rho_j rho_k [both kept]) H_k'
    rho = np.where(kept, scale, 0.0)
    blocks = np.zeros((m, terms, m, terms))
    for j in range(m):
        for k in range(m):
            weights = correlation[j, k] * rho[:, j] * rho[:, k]
            blocks[j, :, k, :] = (influence[j] * weights[None, :]) @ influence[k].T
    estimate_covariance = blocks.reshape(m * terms, m * terms)
    median_std = np.array([np.median(s[kept[:, j], j]) for j in range(m)])
    return Baseline(mean_hz=mean, slope_hz_per_degc=slope, covariance_hz2=covariance, reference_temperature=t_ref,
                    temperature_spread=spread, passes_used=kept.sum(axis=0), pair_counts=pairs,
                    outliers=valid & ~kept, median_std_hz=median_std, n_passes=n, residuals_hz=residual,
                    temperature_deviation=dt, weighted=True, between_std_hz=np.sqrt(tau2),
                    correlation=correlation, estimate_covariance_hz2=0.5 * (estimate_covariance
                                                                           + estimate_covariance.T),
                    scale_hz=scale)


def _weighted_line(design: np.ndarray, y: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Weighted least-squares coefficients of ``y`` on the columns of ``design``."""
    return np.linalg.solve(design.T @ (w[:, None] * design), design.T @ (w * y))


def _paule_mandel(design: np.ndarray, y: np.ndarray, s: np.ndarray) -> float:
    r"""The between-pass variance :math:`\tau^2` of the Paule-Mandel estimator, Hz^2.

    The root of :math:`Q(\tau^2) = \sum_p (y_p - x_p^\top \hat\theta)^2 / (s_p^2 + \tau^2) = k - t`
    (k entries, t fitted terms; :math:`\hat\theta` the weighted fit at that :math:`\tau^2`), which
    decreases in :math:`\tau^2`; zero when :math:`Q(0) \le k - t` (the stds explain the scatter). The
    iterated DerSimonian-Laird estimator of meta-analysis ("Consensus values and weighting factors").
    """
    target = y.size - design.shape[1]

    def excess(tau2: float) -> float:
        w = 1.0 / (s ** 2 + tau2)
        r = y - design @ _weighted_line(design, y, w)
        return float(np.sum(w * r ** 2)) - target

    if excess(0.0) <= 0:
        return 0.0
    ordinary = y - design @ np.linalg.lstsq(design, y, rcond=None)[0]
    # Q(upper) < target: the weighted fit minimises the weighted sum of squares, and every weight is below
    # 1 / upper, so Q(upper) <= sum(w r_ordinary^2) < sum(r_ordinary^2) / upper = target (doubled for rounding)
    upper = float(np.sum(ordinary ** 2)) / target
    if not excess(upper) < 0:
        upper *= 2.0
    return float(optimize.brentq(excess, 0.0, upper, xtol=1e-12 * upper, rtol=1e-10))


def _line(dt: np.ndarray, y: np.ndarray, terms: int) -> tuple[float, float]:
    """Least-squares intercept and slope of ``y`` on ``dt`` (slope 0 with one term)."""
    if terms == 1:
        return float(np.mean(y)), 0.0
    x = dt - np.mean(dt)
    sxx = float(np.sum(x ** 2))
    if not sxx > 0:
        raise ParameterError("learn_baseline: the passes in which a mode was found all have the same temperature; "
                             "a temperature model needs passes at different temperatures")
    b = float(np.sum(x * (y - np.mean(y))) / sxx)
    return float(np.mean(y) - b * np.mean(dt)), b


def _positive_definite(matrix: np.ndarray) -> np.ndarray:
    """The nearest symmetric matrix with eigenvalues at least 1e-9 of the largest (pairwise estimates may not be)."""
    values, vectors = np.linalg.eigh(matrix)
    if not values.max() > 0:
        raise ParameterError("learn_baseline: the baseline's frequencies do not scatter at all (zero covariance); "
                             "identified frequencies always vary from pass to pass")
    floor = 1e-9 * values.max()
    if values.min() >= floor:
        return matrix
    return (vectors * np.maximum(values, floor)) @ vectors.T


# --- the chart -----------------------------------------------------------------------------------
def control_chart(baseline: Baseline, frequencies, std=None, temperature=None, *,
                  false_alarm_rate: float = DEFAULT_FALSE_ALARM_RATE, method: str = "ewma",
                  smoothing: float = DEFAULT_SMOOTHING, direction=None, clip: float = DEFAULT_CLIP,
                  limits: str = "gaussian", resamples: int = DEFAULT_RESAMPLES, seed: int = 0) -> Chart:
    r"""Chart new passes against a baseline: per-pass statistic, limit and alarms.

    Each pass's residual :math:`r_p = f_p - \hat a - \hat b (T_p - \bar T)`
    over the modes found in it (set :math:`S`, :math:`q = |S|`) has
    covariance :math:`(1 + h_p) \Sigma_{SS}` on a healthy bridge: the
    scatter plus the baseline's estimation error, with the leverage
    :math:`h_p = 1/n + (T_p - \bar T)^2 / S_{TT}` (:math:`n` =
    :attr:`Baseline.effective_passes`, :math:`S_{TT}` =
    :attr:`Baseline.temperature_spread`; :math:`h_p = 1/n` without
    temperature).

    ``"t2"``: :math:`T^2_p = r_S^\top \hat\Sigma_{SS}^{-1} r_S / (1 + h_p)`,
    limit :func:`t2_limit` (``false_alarm_rate``, q,
    :attr:`Baseline.degrees_of_freedom`); contribution of mode j:
    :math:`r_j (\hat\Sigma_{SS}^{-1} r_S)_j / (1 + h_p)`.

    ``"ewma"``: :math:`y_p = u_p^\top r_p` with
    :math:`u_p = \hat\Sigma_{SS}^{-1} d_S / \sqrt{d_S^\top \hat\Sigma_{SS}^{-1} d_S}`,
    :math:`d` the ``direction`` of a stiffness loss (default
    :math:`-\hat a`: every frequency down in proportion), clipped to
    ``±clip``; :math:`z_p = \lambda y_p + (1 - \lambda) z_{p-1}`,
    :math:`z_{-1} = 0`. Its variance on a healthy bridge is, exactly,
    :math:`V_p = \sum_k w_k^2 + \alpha_p^\top \Sigma \alpha_p / n +
    \beta_p^\top \Sigma \beta_p / S_{TT}` with :math:`w_k` the EWMA weights
    (:func:`ewma_variance`) and :math:`\alpha_p, \beta_p` the EWMAs of
    :math:`u_k` and :math:`(T_k - \bar T) u_k` (the baseline's mean and
    slope errors, which do not average out); the limit is
    :math:`t_{1-\alpha}(\nu) \sqrt{V_p}` (Student's t with the covariance's
    :math:`\nu` degrees of freedom: exact for one mode, close for several).
    A pass without any mode found leaves :math:`z` as it was.

    A *weighted* baseline (:func:`learn_baseline` with ``std``) needs the
    passes' ``std``: each pass is standardised by its own
    :math:`\rho_{pj} = \sqrt{s_{pj}^2 + \tau_j^2}`,
    :math:`\varepsilon_{pj} = r_{pj} / \rho_{pj}`, and
    :math:`y_p = u_p^\top \varepsilon_p` with
    :math:`u_p = R_{SS}^{-1} \delta_p / \sqrt{\delta_p^\top R_{SS}^{-1} \delta_p}`,
    :math:`\delta_{pj} = d_j / \rho_{pj}` and :math:`R` the standardised
    residuals' correlation; clipped to ``±clip`` (Huber's
    :math:`\psi_c`). The Gaussian limit is
    :math:`z_{1-\alpha} \sqrt{V_p}`,
    :math:`V_p = \kappa(c) \sum_k w_k^2 + P(c)^2 c_p^\top C c_p`, with
    :math:`\kappa, P` from :func:`clipped_moments`, :math:`c_p` the EWMA
    of :math:`(u_k / \rho_k) \otimes (1, T_k - \bar T)` and :math:`C`
    :attr:`Baseline.estimate_covariance_hz2` (first order in the
    baseline's error); the bootstrap resamples the standardised residuals
    and refits the weighted line. ``"t2"``:
    :math:`r_S^\top (D_p R_{SS} D_p + L_p)^{-1} r_S`, :math:`D_p =
    \mathrm{diag}(\rho_p)` and :math:`L_p` the baseline's error at the
    pass's temperature, against the chi-square quantile.

    ``limits="bootstrap"`` (``"ewma"`` only) drops the Gaussian assumption,
    which under-covers when the identification's errors have a heavy tail:
    the limit of pass p is the :math:`1 - \alpha` quantile of
    :math:`z^*_p` over ``resamples`` bootstrap repetitions of the whole
    procedure. Each repetition draws a baseline of :math:`n` residual
    vectors with replacement from the baseline's own complete residual
    rows (scaled by :math:`\sqrt{n/(n - \text{terms})}`, which undoes the
    fit's shrinkage), refits mode by mode the line on them at the baseline's
    temperatures (its intercept and slope are the repetition's baseline
    error :math:`\delta a^*, \delta b^*`), draws each charted pass's
    residual :math:`e^*_p` from the same rows and charts
    :math:`r^*_p = e^*_p - \delta a^* - \delta b^* (T_p - \bar T)` with the
    chart's own projections, clip and smoothing. The stated probability is
    thus the per-pass false-alarm probability averaged over baselines, as
    for the Gaussian limit, under the residuals' empirical distribution
    instead of a Gaussian one (docs/monitoring.md). Seeded (``seed``): a
    chart is reproducible.

    Parameters
    ----------
    baseline : Baseline
        From :func:`learn_baseline` on healthy passes (not these).
    frequencies : array_like, shape (n_passes, n_modes)
        Identified frequencies of the passes to chart, Hz, in time order;
        NaN where not found.
    std : array_like, shape (n_passes, n_modes), optional
        Their standard deviations, Hz; an entry with a NaN or non-positive
        std counts as not found.
    temperature : array_like, shape (n_passes,), optional
        Bridge temperature of each pass, °C; required when the baseline
        has a temperature model.
    false_alarm_rate : float
        Per-pass false-alarm probability alpha on a healthy bridge, in (0, 0.5).
    method : str
        ``"ewma"`` or ``"t2"``.
    smoothing : float
        EWMA smoothing constant lambda, in (0, 1] (``"ewma"`` only).
    direction : array_like, shape (n_modes,), optional
        Frequency change of a stiffness loss, Hz (any scale; ``"ewma"`` only).
    clip : float
        Bound of the EWMA's per-pass input, standard deviations (``"ewma"``
        only): Huber's :math:`\psi_c`; a smaller one (2, 1.5) bounds a heavy
        tail more tightly but slows the detection of a large sudden change
        (after k passes the EWMA is at most :math:`c (1 - (1 - \lambda)^k)`).
    limits : str
        ``"gaussian"`` (closed form) or ``"bootstrap"`` (``"ewma"`` only).
    resamples : int
        Bootstrap repetitions (``limits="bootstrap"``), >= 100.
    seed : int
        Seed of the bootstrap, >= 0.

    Returns
    -------
    Chart

    Raises
    ------
    vbitools.errors.ParameterError
        Bad values or shapes, an unknown method.
    vbitools.errors.MismatchError
        Passes with another number of modes than the baseline, or
        temperatures missing for a baseline with a temperature model (or
        given for one without).
    """
    if not isinstance(baseline, Baseline):
        raise ParameterError(f"baseline must be a vbitools.monitoring.chart.Baseline (from learn_baseline), got "
                             f"{type(baseline).__name__}")
    if method not in METHODS:
        raise ParameterError(f"method must be one of {', '.join(repr(m) for m in METHODS)}, got {method!r}")
    alpha = _check_rate(false_alarm_rate)
    if limits not in LIMITS:
        raise ParameterError(f"limits must be one of {', '.join(repr(m) for m in LIMITS)}, got {limits!r}")
    if limits == "bootstrap" and method != "ewma":
        raise ParameterError(f"limits='bootstrap' is for method='ewma', got method={method!r}")
    if limits == "bootstrap":
        if isinstance(resamples, bool) or not isinstance(resamples, (int, np.integer)) or resamples < 100:
            raise ParameterError(f"resamples must be an integer >= 100 (bootstrap series), got {resamples!r}")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ParameterError(f"seed must be a non-negative integer, got {seed!r}")
    f, s, t = _inputs(frequencies, std, temperature, what="control_chart")
    n, m = f.shape
    if m != baseline.n_modes:
        raise MismatchError(f"control_chart: the passes have {m} mode(s), the baseline {baseline.n_modes}")
    if baseline.with_temperature and t is None:
        raise MismatchError("control_chart: the baseline has a temperature model; give the passes' temperature "
                            "(deg C)")
    if not baseline.with_temperature and t is not None:
        raise MismatchError("control_chart: the baseline was learnt without temperature; leave temperature out "
                            "or learn the baseline with it")
    valid = np.isfinite(f)
    if s is not None:
        valid &= np.isfinite(s) & (s > 0)
    residual = np.where(valid, f - baseline.predicted_hz(t), np.nan)
    if baseline.weighted:
        if s is None:
            raise MismatchError("control_chart: the baseline weights the passes by their std; give the passes' "
                                "std (Hz), or learn the baseline with weighted=False")
        return _weighted_chart(baseline, residual, s, valid, t, method=method, alpha=alpha, smoothing=smoothing,
                               direction=direction, clip=clip, limits=limits, resamples=int(resamples),
                               seed=int(seed))
    n_base = baseline.effective_passes
    nu = baseline.degrees_of_freedom
    dt = (t - baseline.reference_temperature) if t is not None else np.zeros(n)
    inverse_spread = 1.0 / baseline.temperature_spread if t is not None else 0.0
    leverage = 1.0 / n_base + dt ** 2 * inverse_spread
    cov = baseline.covariance_hz2
    statistic = np.full(n, np.nan)
    limit = np.full(n, np.inf)
    contributions = np.zeros((n, m))
    lam = float("nan")
    # the passes grouped by the modes found in them: one solve per group
    patterns, group = np.unique(valid, axis=0, return_inverse=True)
    group = group.ravel()
    filled = np.where(valid, residual, 0.0)
    if method == "t2":
        for index, pattern in enumerate(patterns):
            S = np.flatnonzero(pattern)
            rows = np.flatnonzero(group == index)
            if S.size == 0 or S.size > nu:
                continue
            r = filled[np.ix_(rows, S)]
            weighted = np.linalg.solve(cov[np.ix_(S, S)], r.T).T
            part = r * weighted / (1.0 + leverage[rows, None])
            contributions[np.ix_(rows, S)] = part
            statistic[rows] = part.sum(axis=1)
            limit[rows] = _t2_quantile(alpha, int(S.size), nu)
    else:
        lam = _check_smoothing(smoothing)
        bound = _check_positive_number("clip", clip, "standard deviations")
        d = -baseline.mean_hz if direction is None else np.asarray(direction, dtype=float).reshape(-1)
        if d.size != m or not np.all(np.isfinite(d)) or not np.any(d != 0):
            raise ParameterError(f"direction must be {m} finite frequency changes (Hz), not all zero, got "
                                 f"{direction!r}")
        quantile = float(stats.t.ppf(1.0 - alpha, nu))
        u = np.zeros((n, m))        # each pass's unit projection (unit variance on a healthy bridge)
        for index, pattern in enumerate(patterns):
            S = np.flatnonzero(pattern)
            if S.size == 0:
                continue
            weighted = np.linalg.solve(cov[np.ix_(S, S)], d[S])
            norm = math.sqrt(max(float(d[S] @ weighted), 0.0))
            if norm > 0:
                rows = np.flatnonzero(group == index)
                u[np.ix_(rows, S)] = weighted / norm
        seen = np.flatnonzero(valid.any(axis=1))     # passes without any mode leave the EWMA as it was
        if seen.size:
            y, terms = _clipped_inputs(u[seen] * filled[seen], bound)

            def smooth(values, gain=lam, pole=1.0 - lam):
                return lfilter([gain], [1.0, -pole], values, axis=0)

            z = smooth(y)
            part = smooth(terms)
            noise = smooth(np.ones(seen.size), lam ** 2, (1.0 - lam) ** 2)
            a_vec = smooth(u[seen])
            b_vec = smooth(dt[seen, None] * u[seen])
            variance = (noise + np.einsum("pi,ij,pj->p", a_vec, cov, a_vec) / n_base
                        + np.einsum("pi,ij,pj->p", b_vec, cov, b_vec) * inverse_spread)
            latest = np.searchsorted(seen, np.arange(n), side="right") - 1   # last pass seen, -1: none yet
            on = latest >= 0
            statistic[on] = z[latest[on]]
            contributions[on] = part[latest[on]]
            if limits == "bootstrap":
                bound_z = _bootstrap_limit(baseline, u[seen], dt[seen], lam, bound, alpha, int(resamples),
                                           int(seed))
                limit[on] = bound_z[latest[on]]
            else:
                limit[on] = quantile * np.sqrt(variance[latest[on]])
    return _finish(method, statistic, limit, contributions, residual, alpha, lam)


def _clipped_inputs(terms: np.ndarray, bound: float) -> tuple[np.ndarray, np.ndarray]:
    """Each pass's EWMA input, the sum of its modes' ``terms``, clipped to ``±bound``, each mode's share alike.

    Returns ``(y, terms)``: the clipped inputs, shape (p,), and the modes' terms scaled as their pass's
    input, shape (p, m).
    """
    y = terms.sum(axis=1)
    scale = np.minimum(1.0, bound / np.maximum(np.abs(y), 1e-300))
    return y * scale, terms * scale[:, None]


def _bootstrap_rows(baseline: Baseline) -> tuple[np.ndarray, np.ndarray, float]:
    r"""The bootstrap's baseline rows: ``(complete, clean, inflation)``.

    ``complete``: the passes with every mode found (the future passes' pool); ``clean``: those of them
    with no mode an outlier (what a baseline fit keeps); ``inflation``: :math:`\sqrt{k / (k - terms)}`
    over the ``k`` clean rows, which undoes the fit's shrinkage of the residuals.
    """
    residual = baseline.residuals_hz
    found = np.all(np.isfinite(residual), axis=1) if residual.size else np.zeros(0, bool)
    complete = np.flatnonzero(found)
    clean = np.flatnonzero(found & ~baseline.outliers.any(axis=1))
    minimum = baseline.n_modes + 3
    if clean.size < minimum:
        raise ParameterError(f"limits='bootstrap' needs at least {minimum} baseline passes with every mode kept, "
                             f"the baseline has {clean.size}")
    terms = 2 if baseline.with_temperature else 1
    return complete, clean, math.sqrt(clean.size / (clean.size - terms))


def _bootstrap_limit(baseline: Baseline, u: np.ndarray, dt: np.ndarray, lam: float, bound: float, alpha: float,
                     resamples: int, seed: int) -> np.ndarray:
    """The 1 - alpha quantile of the EWMA of each charted pass under the bootstrap (:func:`control_chart`)."""
    residual = baseline.residuals_hz
    complete, clean, inflation = _bootstrap_rows(baseline)
    terms = 2 if baseline.with_temperature else 1
    k = clean.size
    fitted = residual[clean] * inflation
    pool = residual[complete] * inflation
    t_base = baseline.temperature_deviation[clean]
    cached = baseline._bootstrap.get((resamples, seed))
    if cached is None:     # the resampled baselines' errors: the same for every chart of this baseline
        rng = np.random.default_rng(seed)
        draw = rng.integers(0, k, size=(resamples, k))
        sample = fitted[draw]                                  # (B, k, m): a resampled baseline
        mean_error = sample.mean(axis=1)                       # (B, m): its intercept error at the mean dt
        if terms == 2:
            x = t_base[draw]
            xc = x - x.mean(axis=1, keepdims=True)
            sxx = np.maximum(np.sum(xc ** 2, axis=1), 1e-300)
            slope_error = np.einsum("bk,bkm->bm", xc, sample) / sxx[:, None]
            intercept_error = mean_error - slope_error * x.mean(axis=1)[:, None]   # at dt = 0
        else:
            slope_error = np.zeros_like(mean_error)
            intercept_error = mean_error
        cached = baseline._bootstrap[(resamples, seed)] = (intercept_error, slope_error)
    intercept_error, slope_error = cached
    rng = np.random.default_rng([seed, 1])
    passes = u.shape[0]
    # y*_p = u_p . (e*_p - da* - db* dt_p), the passes' draws projected one mode at a time (memory B x passes)
    index = rng.integers(0, pool.shape[0], size=(resamples, passes))
    y = np.zeros((resamples, passes))
    for j in range(baseline.n_modes):
        y += (pool[index, j] - intercept_error[:, j, None] - slope_error[:, j, None] * dt[None, :]) * u[None, :, j]
    z = lfilter([lam], [1.0, -(1.0 - lam)], np.clip(y, -bound, bound), axis=1)
    return np.quantile(z, 1.0 - alpha, axis=0)


# --- the chart of a weighted baseline ------------------------------------------------------------
def clipped_moments(clip: float) -> tuple[float, float]:
    r"""Variance and mean slope of a standard normal value clipped to :math:`\pm c` (Huber's :math:`\psi_c`), -.

    :math:`E\,\psi_c(Y)^2 = 2\Phi(c) - 1 - 2c\varphi(c) + 2c^2(1 - \Phi(c))` and
    :math:`E\,\psi_c'(Y) = 2\Phi(c) - 1` for :math:`Y \sim N(0, 1)`: the first scales the EWMA's variance
    due to the passes' own scatter, the second (squared) that due to a small baseline error, which
    shifts the clipped value by :math:`\psi_c'` times itself on average.

    Parameters
    ----------
    clip : float
        c, standard deviations, > 0.

    Returns
    -------
    tuple of float
        ``(variance, slope)``.
    """
    c = _check_positive_number("clip", clip, "standard deviations")
    inside = 2.0 * stats.norm.cdf(c) - 1.0
    variance = inside - 2.0 * c * stats.norm.pdf(c) + 2.0 * c * c * stats.norm.sf(c)
    return float(variance), float(inside)


def _design_rows(dt: np.ndarray, terms: int) -> np.ndarray:
    return np.ones((dt.size, 1)) if terms == 1 else np.column_stack([np.ones(dt.size), dt])


def _weighted_chart(baseline: Baseline, residual, s, valid, t, *, method, alpha, smoothing, direction, clip,
                    limits, resamples, seed) -> Chart:
    """:func:`control_chart` of a weighted baseline: each pass standardised by its own std."""
    n, m = residual.shape
    terms = 2 if baseline.with_temperature else 1
    dt = (t - baseline.reference_temperature) if t is not None else np.zeros(n)
    tau2 = baseline.between_std_hz ** 2
    scale = np.where(valid, np.sqrt(np.where(valid, s, 0.0) ** 2 + tau2[None, :]), 1.0)
    standardised = np.where(valid, residual / scale, 0.0)
    correlation = baseline.correlation
    estimates = baseline.estimate_covariance_hz2.reshape(m, terms, m, terms)
    x = _design_rows(dt, terms)                                     # (n, terms)
    statistic = np.full(n, np.nan)
    limit = np.full(n, np.inf)
    contributions = np.zeros((n, m))
    lam = float("nan")
    patterns, group = np.unique(valid, axis=0, return_inverse=True)
    group = group.ravel()
    if method == "t2":
        # Var r_p = D_p R D_p + X_p C X_p' (scatter + the baseline's error at the pass's temperature)
        error = np.einsum("pa,jakb,pb->pjk", x, estimates, x)       # (n, m, m)
        for index, pattern in enumerate(patterns):
            S = np.flatnonzero(pattern)
            rows = np.flatnonzero(group == index)
            if S.size == 0:
                continue
            d = scale[np.ix_(rows, S)]
            total = correlation[np.ix_(S, S)][None] * d[:, :, None] * d[:, None, :] + error[np.ix_(rows, S, S)]
            r = residual[np.ix_(rows, S)]
            weighted = np.linalg.solve(total, r[:, :, None])[:, :, 0]
            part = r * weighted
            contributions[np.ix_(rows, S)] = part
            statistic[rows] = part.sum(axis=1)
            limit[rows] = float(stats.chi2.ppf(1.0 - alpha, S.size))
        return _finish("t2", statistic, limit, contributions, residual, alpha, lam)
    lam = _check_smoothing(smoothing)
    bound = _check_positive_number("clip", clip, "standard deviations")
    d = -baseline.mean_hz if direction is None else np.asarray(direction, dtype=float).reshape(-1)
    if d.size != m or not np.all(np.isfinite(d)) or not np.any(d != 0):
        raise ParameterError(f"direction must be {m} finite frequency changes (Hz), not all zero, got "
                             f"{direction!r}")
    u = np.zeros((n, m))       # each pass's unit projection of its standardised residual
    for index, pattern in enumerate(patterns):
        S = np.flatnonzero(pattern)
        rows = np.flatnonzero(group == index)
        if S.size == 0:
            continue
        shift = d[S][None, :] / scale[np.ix_(rows, S)]              # the loss's direction in standard deviations
        weighted = np.linalg.solve(correlation[np.ix_(S, S)], shift.T).T
        norm = np.sqrt(np.maximum(np.sum(shift * weighted, axis=1), 0.0))
        good = norm > 0
        u[np.ix_(rows[good], S)] = weighted[good] / norm[good, None]
    seen = np.flatnonzero(valid.any(axis=1))
    if seen.size:
        y, terms_y = _clipped_inputs(u[seen] * standardised[seen], bound)     # Huber's clip

        def smooth(values, gain=lam, pole=1.0 - lam):
            return lfilter([gain], [1.0, -pole], values, axis=0)

        z = smooth(y)
        part = smooth(terms_y)
        latest = np.searchsorted(seen, np.arange(n), side="right") - 1
        on = latest >= 0
        statistic[on] = z[latest[on]]
        contributions[on] = part[latest[on]]
        if limits == "bootstrap":
            bound_z = _weighted_bootstrap_limit(baseline, u[seen], scale[seen], dt[seen], lam, bound, alpha,
                                                resamples, seed)
        else:
            spread, slope = clipped_moments(bound)
            noise = smooth(np.ones(seen.size), lam ** 2, (1.0 - lam) ** 2)
            # the baseline's error enters pass k's input as -(u_k / rho_k) . (da + db dt_k)
            g = u[seen] / scale[seen]                                            # (p, m)
            c = smooth(g[:, :, None] * x[seen][:, None, :])                      # (p, m, terms)
            error = np.einsum("pja,jakb,pkb->p", c, estimates, c)
            bound_z = float(stats.norm.ppf(1.0 - alpha)) * np.sqrt(spread * noise + slope ** 2 * error)
        limit[on] = bound_z[latest[on]]
    return _finish("ewma", statistic, limit, contributions, residual, alpha, lam)


def _finish(method, statistic, limit, contributions, residual, alpha, lam) -> Chart:
    above = np.nan_to_num(statistic, nan=-np.inf) > limit
    alarms = np.flatnonzero(above)
    return Chart(method=method, statistic=statistic, limit=limit, alarms=alarms,
                 first_detection=int(alarms[0]) if alarms.size else None, contributions=contributions,
                 residuals_hz=residual, false_alarm_rate=alpha, smoothing=lam)


def _weighted_bootstrap_limit(baseline: Baseline, u, scale, dt, lam, bound, alpha, resamples, seed) -> np.ndarray:
    """``limits="bootstrap"`` of a weighted baseline: the standardised residuals resampled."""
    m = baseline.n_modes
    terms = 2 if baseline.with_temperature else 1
    complete, clean, inflation = _bootstrap_rows(baseline)
    k = clean.size
    rho = baseline.scale_hz
    standardised = baseline.residuals_hz / np.where(np.isfinite(rho), rho, 1.0)
    pool = standardised[complete] * inflation
    cached = baseline._bootstrap.get(("weighted", resamples, seed))
    if cached is None:     # the resampled baselines' intercept and slope errors, by weighted least squares
        rng = np.random.default_rng(seed)
        draw = clean[rng.integers(0, k, size=(resamples, k))]
        intercept_error = np.zeros((resamples, m))
        slope_error = np.zeros((resamples, m))
        x = baseline.temperature_deviation[draw]
        for j in range(m):
            w = 1.0 / rho[draw, j] ** 2
            r = standardised[draw, j] * inflation * rho[draw, j]
            s0, t0 = w.sum(axis=1), (w * r).sum(axis=1)
            if terms == 2:
                s1, s2, t1 = (w * x).sum(axis=1), (w * x * x).sum(axis=1), (w * x * r).sum(axis=1)
                det = np.maximum(s0 * s2 - s1 * s1, 1e-300)
                intercept_error[:, j] = (s2 * t0 - s1 * t1) / det
                slope_error[:, j] = (s0 * t1 - s1 * t0) / det
            else:
                intercept_error[:, j] = t0 / s0
        cached = baseline._bootstrap[("weighted", resamples, seed)] = (intercept_error, slope_error)
    intercept_error, slope_error = cached
    rng = np.random.default_rng([seed, 1])
    passes = u.shape[0]
    index = rng.integers(0, pool.shape[0], size=(resamples, passes))
    y = np.zeros((resamples, passes))
    for j in range(m):
        shift = (intercept_error[:, j, None] + slope_error[:, j, None] * dt[None, :]) / scale[None, :, j]
        y += (pool[index, j] - shift) * u[None, :, j]
    z = lfilter([lam], [1.0, -(1.0 - lam)], np.clip(y, -bound, bound), axis=1)
    return np.quantile(z, 1.0 - alpha, axis=0)


# --- checks --------------------------------------------------------------------------------------
def _check_rate(value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)) \
            or not 0.0 < float(value) < 0.5:
        raise ParameterError(f"false_alarm_rate must be a probability per pass in (0, 0.5), got {value!r}")
    return float(value)


def _check_smoothing(value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)) \
            or not 0.0 < float(value) <= 1.0:
        raise ParameterError(f"smoothing (EWMA lambda) must be in (0, 1], got {value!r}")
    return float(value)


def _check_positive_number(name: str, value, unit: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)) \
            or not float(value) > 0 or not math.isfinite(float(value)):
        raise ParameterError(f"{name} must be a positive number ({unit}), got {value!r}")
    return float(value)


def _inputs(frequencies, std, temperature, *, what: str):
    try:
        f = np.array(frequencies, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{what}: frequencies must be an (n_passes, n_modes) array of Hz, got "
                             f"{type(frequencies).__name__}") from None
    if f.ndim == 1:
        f = f[:, None]
    if f.ndim != 2 or f.shape[0] < 1 or f.shape[1] < 1:
        raise ParameterError(f"{what}: frequencies must be an (n_passes, n_modes) array of Hz, got shape {f.shape}")
    if np.any(np.isinf(f)) or np.any(f[np.isfinite(f)] <= 0):
        raise ParameterError(f"{what}: frequencies must be positive (Hz) or NaN for a mode not found")
    s = None
    if std is not None:
        try:
            s = np.array(std, dtype=float).reshape(f.shape) if np.size(std) == f.size else None
        except (TypeError, ValueError):
            s = None
        if s is None:
            raise ParameterError(f"{what}: std must be an array of Hz of the frequencies' shape {f.shape}, got "
                                 f"{np.shape(std)}")
    t = None
    if temperature is not None:
        try:
            t = np.array(temperature, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise ParameterError(f"{what}: temperature must be one value per pass (deg C)") from None
        if t.size != f.shape[0]:
            raise ParameterError(f"{what}: temperature has {t.size} values (deg C), the frequencies "
                                 f"{f.shape[0]} passes")
        if not np.all(np.isfinite(t)):
            raise ParameterError(f"{what}: temperature must be finite (deg C) for every pass")
    return f, s, t


def _rows(passes, n: int) -> np.ndarray:
    if passes is None:
        return np.arange(n)
    if isinstance(passes, slice):
        return np.arange(n)[passes]
    if isinstance(passes, (int, np.integer)) and not isinstance(passes, bool):
        if not 1 <= passes <= n:
            raise ParameterError(f"passes = {passes!r} must be between 1 and the {n} passes given")
        return np.arange(int(passes))
    index = np.asarray(passes)
    if index.dtype == bool:
        if index.shape != (n,):
            raise ParameterError(f"passes as a mask must have one entry per pass ({n}), got shape {index.shape}")
        return np.flatnonzero(index)
    if not np.issubdtype(index.dtype, np.integer) or index.ndim != 1 or index.size == 0 \
            or index.min() < -n or index.max() >= n:
        raise ParameterError(f"passes must be a count, a slice, a mask or pass indices in [0, {n}), got {passes!r}")
    return index
