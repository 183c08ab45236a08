"""Baseline and control chart of identified bridge frequencies (vbitools.monitoring.chart).

The limits are compared with closed forms computed here independently
(SciPy's F and t quantiles, the EWMA weights summed directly), and the
stated per-pass false-alarm probability with seeded Monte-Carlo runs of
in-control Gaussian data, each replication learning its own baseline and
contributing one Bernoulli outcome, so that the count is binomial.
"""

import math

import numpy as np
import pytest
from scipy import stats

from vbitools.errors import MismatchError, ParameterError, VbitoolsError
from vbitools.monitoring.chart import (
    Baseline,
    control_chart,
    ewma_variance,
    learn_baseline,
    t2_limit,
)

F0 = np.array([4.165, 16.66, 37.48])          # Hz, the paper bridge's first three frequencies
SCATTER = np.array([0.004, 0.006, 0.008])     # relative per-pass scatter of the identified frequencies, -
COEFFICIENT = -0.004                           # 1/deg C, modulus temperature coefficient (docs/bridge.md)


def _modulus_law(dt):
    """Frequency factor of the model's modulus law, sqrt(1 + c dT): -0.2 %/deg C."""
    return np.sqrt(1.0 + COEFFICIENT * dt)


def _linear_law(dt):
    """A frequency falling by 0.4 % per deg C."""
    return 1.0 - 0.004 * dt


def _passes(rng, n, *, temperature=None, drop=0.0, correlated=True, law=_modulus_law):
    """Gaussian identified frequencies of n passes; frequencies f0 law(T - 20) (1 - drop)."""
    law = np.ones(n) if temperature is None else law(np.asarray(temperature) - 20.0)
    noise = rng.normal(size=(n, F0.size))
    if correlated:   # the modes' errors correlated (0.5 between neighbours), as a shared road or speed does
        mix = np.linalg.cholesky(np.array([[1.0, 0.5, 0.25], [0.5, 1.0, 0.5], [0.25, 0.5, 1.0]]))
        noise = noise @ mix.T
    return F0 * law[:, None] * (1.0 - drop) * (1.0 + SCATTER * noise)


def _binomial_band(rate, trials, sigmas=3.5):
    """Counts within `sigmas` binomial standard deviations of rate * trials (3.5: fails by chance 5e-4)."""
    mean, sd = rate * trials, math.sqrt(rate * (1 - rate) * trials)
    return mean - sigmas * sd, mean + sigmas * sd


def test_t2_limit_is_the_f_quantile_of_a_future_observation():
    # The classical limit for a future observation with mean and covariance estimated from n passes
    # (no temperature, nu = n - 1), q (n + 1)(n - 1) / (n (n - q)) F(q, n - q), once the chart's scaling
    # 1 + h = 1 + 1/n is moved to the limit.
    for q, n, alpha in ((1, 10, 0.01), (3, 20, 0.05), (3, 200, 0.001)):
        classical = q * (n + 1) * (n - 1) / (n * (n - q)) * stats.f.ppf(1 - alpha, q, n - q)
        assert t2_limit(alpha, q, n - 1) * (1 + 1 / n) == pytest.approx(classical, rel=1e-12)
    # A large baseline tends to the chi-square limit of known parameters.
    assert t2_limit(0.01, 3, 10 ** 7) == pytest.approx(stats.chi2.ppf(0.99, 3), rel=1e-5)


def test_t2_statistic_equals_the_independent_formula():
    rng = np.random.default_rng(1)
    base, new = _passes(rng, 25), _passes(rng, 5)
    chart = control_chart(learn_baseline(base), new, method="t2", false_alarm_rate=0.05)
    mean, cov = base.mean(axis=0), np.cov(base, rowvar=False, ddof=1)
    expected = [(x - mean) @ np.linalg.solve(cov, x - mean) / (1 + 1 / 25) for x in new]
    np.testing.assert_allclose(chart.statistic, expected, rtol=1e-9)
    np.testing.assert_allclose(chart.contributions.sum(axis=1), chart.statistic, rtol=1e-9)
    assert np.all(chart.limit == t2_limit(0.05, 3, 24))


def test_ewma_variance_and_limit_match_the_closed_form():
    lam = 0.2
    weights = [lam * (1 - lam) ** k for k in range(200)]
    assert ewma_variance(lam) == pytest.approx(lam / (2 - lam), rel=1e-12)
    assert ewma_variance(lam, 7) == pytest.approx(sum(w ** 2 for w in weights[:7]), rel=1e-12)
    # One mode, no temperature: V_p = sum w^2 + (sum w)^2 / n exactly, the limit t_{1-a}(n - 1) sqrt(V_p).
    rng = np.random.default_rng(2)
    n = 30
    base = 4.0 + 0.02 * rng.normal(size=(n, 1))
    chart = control_chart(learn_baseline(base), 4.0 + 0.02 * rng.normal(size=(40, 1)), method="ewma",
                          smoothing=lam, false_alarm_rate=0.01)
    k = np.arange(1, 41)
    variance = lam / (2 - lam) * (1 - (1 - lam) ** (2 * k)) + (1 - (1 - lam) ** k) ** 2 / n
    np.testing.assert_allclose(chart.limit, stats.t.ppf(0.99, n - 1) * np.sqrt(variance), rtol=1e-9)
    # The statistic: the EWMA of the standardised residuals (the direction's sign: lower frequency positive).
    y = -(chart.residuals_hz[:, 0]) / math.sqrt(float(np.var(base, ddof=1)))
    z, expected = 0.0, []
    for value in y:
        z = lam * value + (1 - lam) * z
        expected.append(z)
    np.testing.assert_allclose(chart.statistic, expected, rtol=1e-9, atol=1e-12)


@pytest.fixture(scope="module")
def rng_seed():
    return 20261218


def test_t2_false_alarm_rate_is_the_stated_one(rng_seed):
    # alpha = 0.1 so that 400 replications resolve it (expected 40 alarms, binomial sd 6); with the
    # chi-square limit of known parameters, 20 baseline passes would give about 0.19.
    rng = np.random.default_rng(rng_seed)
    alpha, n, replications = 0.1, 20, 400
    alarms = 0
    for _ in range(replications):
        baseline = learn_baseline(_passes(rng, n))
        alarms += control_chart(baseline, _passes(rng, 1), method="t2", false_alarm_rate=alpha).detected
    low, high = _binomial_band(alpha, replications)
    assert low <= alarms <= high


def test_ewma_false_alarm_rate_with_temperature_is_the_stated_one(rng_seed):
    # Each replication: a baseline of 30 passes at 20 +- 10 deg C, then 25 passes; the 25th pass's alarm
    # is one Bernoulli outcome of probability alpha (the EWMA's marginal per-pass false-alarm probability,
    # its estimation error of mean and slope included). Three correlated modes: the limit is
    # approximate there (t quantile), so the band also covers its approximation.
    rng = np.random.default_rng(rng_seed + 1)
    alpha, n, replications = 0.1, 30, 400
    alarms = 0
    for _ in range(replications):
        t_base, t_new = rng.uniform(10, 30, n), rng.uniform(10, 30, 25)
        baseline = learn_baseline(_passes(rng, n, temperature=t_base), None, t_base)
        chart = control_chart(baseline, _passes(rng, 25, temperature=t_new), None, t_new, method="ewma",
                              smoothing=0.2, false_alarm_rate=alpha)
        alarms += bool(chart.alarm[-1])
    low, high = _binomial_band(alpha, replications)
    assert low <= alarms <= high


def test_step_change_is_detected_after_it_and_not_before():
    rng = np.random.default_rng(5)
    baseline = learn_baseline(_passes(rng, 100))
    series = np.vstack([_passes(rng, 60), _passes(rng, 40, drop=0.02)])
    for method in ("ewma", "t2"):
        # alpha = 1e-4: 60 healthy passes raise a false alarm with probability below 1 %.
        chart = control_chart(baseline, series, method=method, false_alarm_rate=1e-4)
        assert chart.detected
        assert 60 <= chart.first_detection <= 65, method
    # The EWMA's contributions: the modes with the smallest relative scatter carry the drop.
    chart = control_chart(baseline, series, method="ewma", false_alarm_rate=1e-4)
    np.testing.assert_allclose(chart.contributions.sum(axis=1), chart.statistic, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("law, slope", [(_modulus_law, COEFFICIENT / 2), (_linear_law, -0.004)],
                         ids=["modulus-0.4%", "frequency-0.4%"])
def test_temperature_dependence_is_removed(law, slope):
    rng = np.random.default_rng(6)
    t_base = rng.uniform(10, 30, 200)
    healthy_base = _passes(rng, 200, temperature=t_base, law=law)
    baseline = learn_baseline(healthy_base, None, t_base)
    # the learnt slope is the law's at 20 deg C, d f / d T = f0 slope, within its standard error (the square
    # root's curvature shifts a least-squares slope over +-10 deg C by far less: 1e-3 of it)
    error = baseline.std_hz / math.sqrt(baseline.temperature_spread)
    assert np.all(np.abs(baseline.slope_hz_per_degc - F0 * slope) < 4 * error + 1e-3 * np.abs(F0 * slope))
    t_new = rng.uniform(10, 30, 300)
    healthy = _passes(rng, 300, temperature=t_new, law=law)
    alpha = 0.001
    for method in ("ewma", "t2"):
        chart = control_chart(baseline, healthy, None, t_new, method=method, false_alarm_rate=alpha)
        # no more alarms than a healthy bridge gives at this rate (expected 0.3 of 300; 3 is beyond the
        # binomial 1e-2 tail of independent passes; the EWMA's alarms come in runs, so allow one run)
        assert np.count_nonzero(chart.alarm) <= (3 if method == "t2" else 10), method
    # a 2 % drop at changing temperature is detected at once by both
    damaged = _passes(rng, 30, temperature=t_new[:30], drop=0.02, law=law)
    for method in ("ewma", "t2"):
        chart = control_chart(baseline, damaged, None, t_new[:30], method=method, false_alarm_rate=alpha)
        assert chart.detected and chart.first_detection <= 3, method
        assert np.mean(chart.alarm) > 0.9, method
    # without the temperature model the baseline's scatter holds the +-2 or 4 % of +-10 deg C, along the very
    # direction of a stiffness loss (every frequency down): the same drop passes almost unseen
    blind = control_chart(learn_baseline(healthy_base), damaged, method="t2", false_alarm_rate=alpha)
    assert np.mean(blind.alarm) < 0.2


def test_baseline_is_robust_to_missing_modes_and_outliers():
    rng = np.random.default_rng(7)
    n = 120
    t = rng.uniform(10, 30, n)
    clean = _passes(rng, n, temperature=t)
    dirty = clean.copy()
    dirty[rng.random((n, 3)) < 0.2] = np.nan          # a mode not found in a fifth of the passes
    wrong = rng.choice(n, 4, replace=False)
    dirty[wrong, 1] = 0.83 * F0[1]                     # a wrong peak 17 % low in four passes
    std = np.where(np.isfinite(dirty), 0.01, np.nan)
    robust = learn_baseline(dirty, std, t)
    reference = learn_baseline(clean, None, t)
    # the wrong peaks are flagged, and the fit equals that of the clean passes to within the scatter's
    # standard error (the robust fit uses about 80 % of them)
    assert set(np.flatnonzero(robust.outliers[:, 1])) >= set(wrong[np.isfinite(dirty[wrong, 1])])
    scale = reference.std_hz / math.sqrt(0.8 * n)
    assert np.all(np.abs(robust.mean_hz - reference.mean_hz) < 4 * scale)
    assert np.all(np.abs(robust.std_hz / reference.std_hz - 1) < 0.25)
    assert np.all(robust.passes_used <= n) and robust.effective_passes < n
    # a pass with a mode missing is charted on the others (the baseline is weighted: the pass gives its std)
    chart = control_chart(robust, np.array([[np.nan, F0[1], F0[2]]]), [[np.nan, 0.01, 0.01]], [20.0], method="t2")
    assert chart.contributions[0, 0] == 0 and np.isfinite(chart.statistic[0])
    plain = control_chart(reference, np.array([[np.nan, F0[1], F0[2]]]), None, [20.0], method="t2")
    assert plain.contributions[0, 0] == 0 and np.isfinite(plain.statistic[0])


def test_user_mistakes_raise_the_project_errors():
    rng = np.random.default_rng(8)
    base = _passes(rng, 20)
    baseline = learn_baseline(base)
    assert isinstance(baseline, Baseline)
    with pytest.raises(ParameterError, match="needs at least"):
        learn_baseline(base[:4])
    with pytest.raises(ParameterError, match="temperature"):
        learn_baseline(base, None, np.full(20, 15.0))
    with pytest.raises(ParameterError, match="std"):
        learn_baseline(base, np.ones(3))
    with pytest.raises(MismatchError, match="temperature"):
        control_chart(baseline, base, None, np.zeros(20))
    with pytest.raises(MismatchError, match="mode"):
        control_chart(baseline, base[:, :2])
    with pytest.raises(ParameterError, match="false_alarm_rate"):
        control_chart(baseline, base, false_alarm_rate=1.5)
    with pytest.raises(ParameterError, match="method"):
        control_chart(baseline, base, method="cusum")
    with pytest.raises(VbitoolsError, match="smoothing"):
        control_chart(baseline, base, smoothing=0.0)


def _skewed(rng, n):
    """One mode whose identification has a heavy lower tail: 90 % N(0, 1 %), 10 % N(-3.5 %, 1.5 %)."""
    e = rng.normal(size=n)
    tail = rng.random(n) < 0.1
    e[tail] = rng.normal(-3.5, 1.5, size=int(tail.sum()))
    return (4.0 * (1.0 + 0.01 * e))[:, None]


def test_bootstrap_limit_matches_the_gaussian_closed_form_on_gaussian_data():
    # With Gaussian residuals and a large baseline the bootstrap quantile must approach the exact
    # t-quantile * sqrt(V_k). Its error: the quantile of 4000 draws at alpha = 0.05 has a relative
    # standard error of about 2 % and the baseline's 400-pass scale one of 3.5 %; 12 % is over 3 of both.
    rng = np.random.default_rng(11)
    baseline = learn_baseline(4.0 * (1.0 + 0.01 * rng.normal(size=(400, 1))))
    new = 4.0 * (1.0 + 0.01 * rng.normal(size=(30, 1)))
    gaussian = control_chart(baseline, new, method="ewma", false_alarm_rate=0.05)
    boot = control_chart(baseline, new, method="ewma", false_alarm_rate=0.05, limits="bootstrap")
    np.testing.assert_allclose(boot.limit, gaussian.limit, rtol=0.12)
    np.testing.assert_array_equal(boot.statistic, gaussian.statistic)   # the limit changes, not the statistic
    again = control_chart(baseline, new, method="ewma", false_alarm_rate=0.05, limits="bootstrap")
    np.testing.assert_array_equal(again.limit, boot.limit)              # seeded


def test_bootstrap_limit_keeps_the_false_alarm_rate_of_heavy_tailed_passes():
    # Each replication learns its own 40-pass baseline (with temperature) of heavy-tailed passes and charts
    # 20 new ones; the last pass's alarm is one Bernoulli outcome of probability alpha averaged over
    # baselines, so the count of 100 replications is binomial: within 3.5 standard deviations (fails by
    # chance 5e-4) plus the bootstrap's own quantile error (400 series: relative 25 % of alpha at most).
    # (The Gaussian limit gives about twice alpha on such passes: docs/monitoring.md.)
    rng = np.random.default_rng(3)
    alpha, replications = 0.1, 100
    boot = 0
    for seed in range(replications):
        t_base, t_new = rng.uniform(10, 30, 40), rng.uniform(10, 30, 20)
        baseline = learn_baseline(_skewed(rng, 40), None, t_base)
        new = _skewed(rng, 20)
        boot += control_chart(baseline, new, None, t_new, false_alarm_rate=alpha, limits="bootstrap",
                              resamples=400, seed=seed).alarm[-1]
    low, high = _binomial_band(alpha, replications)
    assert 0.75 * low <= boot <= 1.25 * high


def test_bootstrap_limit_refuses_bad_settings():
    rng = np.random.default_rng(0)
    baseline = learn_baseline(_passes(rng, 20))
    with pytest.raises(ParameterError, match="limits"):
        control_chart(baseline, _passes(rng, 3), limits="empirical")
    with pytest.raises(ParameterError, match="method='ewma'"):
        control_chart(baseline, _passes(rng, 3), method="t2", limits="bootstrap")
    with pytest.raises(ParameterError, match="resamples"):
        control_chart(baseline, _passes(rng, 3), limits="bootstrap", resamples=10)


# --- weighted baselines: each pass standardised by its own std --------------------------------------------

def _weighted_passes(rng, n, *, temperature=None, between=0.0, spread=0.6, median=0.04):
    """One mode at 4.2 Hz (-0.2 %/deg C) whose passes have stds (Hz) varying lognormally about `median`,
    errors N(0, std^2 + between^2): a reported std that is right, plus scatter it does not explain."""
    s = median * np.exp(spread * rng.normal(size=n))
    dt = np.zeros(n) if temperature is None else np.asarray(temperature) - 20.0
    f = 4.2 * (1.0 - 0.002 * dt) + rng.normal(size=n) * np.sqrt(s ** 2 + between ** 2)
    return f[:, None], s[:, None]


def test_between_pass_variance_is_the_paule_mandel_root():
    # With equal stds s the Paule-Mandel equation sum r^2 / (s^2 + tau^2) = k - terms has the closed-form
    # root tau^2 = max(0, sample variance about the fitted line - s^2), and the weighted line is the ordinary one.
    rng = np.random.default_rng(21)
    n = 40
    t = rng.uniform(10, 30, n)
    f = 4.2 * (1.0 - 0.002 * (t - 20.0)) + 0.05 * rng.normal(size=n)
    for s in (0.02, 0.08):       # tau^2 > 0, then tau^2 = 0 (the stds explain more than the scatter)
        baseline = learn_baseline(f[:, None], np.full((n, 1), s), t)
        slope, intercept = np.polyfit(t - t.mean(), f, 1)
        variance = np.sum((f - intercept - slope * (t - t.mean())) ** 2) / (n - 2)
        assert baseline.weighted and baseline.outliers.sum() == 0
        assert baseline.between_std_hz[0] ** 2 == pytest.approx(max(0.0, variance - s ** 2), rel=1e-7, abs=1e-12)
        assert baseline.mean_hz[0] == pytest.approx(intercept, rel=1e-12)
        assert baseline.slope_hz_per_degc[0] == pytest.approx(slope, rel=1e-9)
        # the estimates' covariance is the weighted least-squares one, (X' W X)^-1
        x = np.column_stack([np.ones(n), t - t.mean()])
        expected = np.linalg.inv(x.T @ x / (s ** 2 + baseline.between_std_hz[0] ** 2))
        # (the off-diagonal is zero: dt is centred; the atol is rounding of the variances' size)
        np.testing.assert_allclose(baseline.estimate_covariance_hz2, expected, rtol=1e-9,
                                   atol=1e-12 * expected.max())


def test_weighted_ewma_statistic_and_limit_match_the_closed_form():
    # One mode, no temperature, stds that explain all the scatter (tau = 0): the weighted mean
    # a = sum(f / s^2) / sum(1 / s^2) has variance 1 / sum(1 / s^2); the chart's input is the clipped
    # -r_k / s_k and its EWMA has variance kappa(c) sum w^2 + P(c)^2 (sum_k w_k / s_k)^2 / sum(1 / s_i^2),
    # kappa and P the clipped normal's variance and slope (computed here from their integrals).
    rng = np.random.default_rng(22)
    n, lam, clip = 50, 0.1, 2.0
    s_base = 0.04 * np.exp(0.6 * rng.normal(size=n))
    f_base = 4.2 + 0.5 * s_base * rng.normal(size=n)      # scatter below the stds: tau = 0
    baseline = learn_baseline(f_base[:, None], s_base[:, None])
    assert baseline.between_std_hz[0] == 0.0
    weights = 1.0 / s_base ** 2
    assert baseline.mean_hz[0] == pytest.approx(np.sum(weights * f_base) / np.sum(weights), rel=1e-12)
    f_new, s_new = _weighted_passes(rng, 30)
    chart = control_chart(baseline, f_new, s_new, smoothing=lam, clip=clip, false_alarm_rate=0.01)
    y = np.clip(-(f_new[:, 0] - baseline.mean_hz[0]) / s_new[:, 0], -clip, clip)
    z, w_sum, g_sum, expected, limit = 0.0, 0.0, 0.0, [], []
    kappa = (stats.norm.expect(lambda v: np.clip(v, -clip, clip) ** 2, lb=-12, ub=12))
    slope = stats.norm.cdf(clip) - stats.norm.cdf(-clip)
    for k in range(30):
        z = lam * y[k] + (1 - lam) * z
        w_sum = (1 - lam) ** 2 * w_sum + lam ** 2
        g_sum = (1 - lam) * g_sum + lam / s_new[k, 0]
        expected.append(z)
        limit.append(stats.norm.ppf(0.99) * math.sqrt(kappa * w_sum + slope ** 2 * g_sum ** 2 / np.sum(weights)))
    np.testing.assert_allclose(chart.statistic, expected, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(chart.limit, limit, rtol=1e-7)
    np.testing.assert_allclose(chart.contributions[:, 0], chart.statistic, rtol=1e-9, atol=1e-12)
    with pytest.raises(MismatchError, match="std"):
        control_chart(baseline, f_new)
    with pytest.raises(ParameterError, match="weighted"):
        learn_baseline(f_base[:, None], None, weighted=True)


def test_weighted_ewma_false_alarm_rate_is_the_stated_one(rng_seed):
    # Each replication learns its own 50-pass weighted baseline at 20 +- 10 deg C (stds varying over a
    # factor of about 10, scatter they do not explain tau = 0.02 Hz) and charts 25 new passes with the
    # Huber-clipped EWMA (clip 2); the 25th pass's alarm is one Bernoulli outcome of probability alpha.
    # The limit neglects the error of tau's estimate and uses the first-order effect of the baseline's error
    # on the clipped input: the band (3.5 binomial sd) is wide enough to hold that, not a factor 1.5.
    rng = np.random.default_rng(rng_seed + 5)
    alpha, n, replications = 0.1, 50, 300
    weighted = 0
    for _ in range(replications):
        t_base, t_new = rng.uniform(10, 30, n), rng.uniform(10, 30, 25)
        f_base, s_base = _weighted_passes(rng, n, temperature=t_base, between=0.02, spread=0.8)
        f_new, s_new = _weighted_passes(rng, 25, temperature=t_new, between=0.02, spread=0.8)
        chart = control_chart(learn_baseline(f_base, s_base, t_base), f_new, s_new, t_new, clip=2.0,
                              false_alarm_rate=alpha)
        weighted += chart.alarm[-1]
    low, high = _binomial_band(alpha, replications)
    assert low <= weighted <= high
