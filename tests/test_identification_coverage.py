"""Calibration of the moving-observer fit: its standard deviation covers the error, its detection rule
holds its false-alarm rate (vbitools.identification.moving_observer, vbitools.studies.coverage).

References used below:

* Frýba, L. (1999) *Vibration of Solids and Structures under Moving Loads*, §1.3, Eq. (1.30): the
  contact acceleration of a constant force crossing the undamped simply supported beam.
* Binomial tail probabilities, stated where used: a calibrated std puts |z| <= 2 with probability 0.954
  and |z| > 3 with 0.0027.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.signal

import vbitools.identification.moving_observer as identification
from vbitools.identification.moving_observer import fit_moving_observer_modes

LENGTH, SPEED, FORCE, STEP = 30.0, 20.0, 1e5, 2e-3


def _crossing():
    """Upward contact acceleration of a force entering at t = 0 (Frýba Eq. 1.30, whose deflection is positive
    downward: minus d^2/dt^2 [sin(pi v t / L) q_1(t)]), m/s^2, and f_1, Hz."""
    mass, rigidity = 36000.0, 205e9
    time = np.arange(-0.5, 0.95 * LENGTH / SPEED, STEP)
    omega = (math.pi / LENGTH) ** 2 * math.sqrt(rigidity / mass)
    big = math.pi * SPEED / LENGTH
    amplitude = 2.0 * FORCE / (mass * LENGTH) / (omega ** 2 - big ** 2)
    q = amplitude * (np.sin(big * time) - big / omega * np.sin(omega * time))
    dq = amplitude * big * (np.cos(big * time) - np.cos(omega * time))
    ddq = amplitude * (-big ** 2 * np.sin(big * time) + big * omega * np.sin(omega * time))
    phi, dphi, ddphi = np.sin(big * time), big * np.cos(big * time), -big ** 2 * np.sin(big * time)
    record = -np.where(time >= 0, phi * ddq + 2 * dphi * dq + ddphi * q, 0.0)
    return time, record, omega / (2 * math.pi)


def _coloured_noise(rng, size, rms, colour="low-pass"):
    # Low-pass coloured noise: a critically damped AR(2) at 4.5 Hz, so its spectrum falls by a factor
    # of about 20 between the mode (4.2 Hz) and the cutoff (25 Hz) -- far from the white noise that
    # the least-squares covariance s^2 (J^T J)^-1 assumes.
    if colour == "white":
        values = rng.normal(size=size)
    else:
        radius = math.exp(-2 * math.pi * 4.5 * STEP)
        values = scipy.signal.lfilter([1.0], [1.0, -2 * radius, radius * radius], rng.normal(size=size))
    return values * rms / values.std()


def _fits(count, *, with_mode=True, seed=7, colour="low-pass"):
    time, clean, f_n = _crossing()
    position = SPEED * time
    rng = np.random.default_rng(seed)
    fits = []
    for _ in range(count):
        record = (clean if with_mode else 0.0) + _coloured_noise(rng, time.size, 0.3 * clean.std(), colour)
        fits.append(fit_moving_observer_modes(time, record, span_length=LENGTH, speed=SPEED,
                                              observer_position=position, load_position=position[:, None],
                                              load_force=np.full((time.size, 1), FORCE),
                                              initial_frequencies=[f_n], cutoff=25.0))
    return fits, f_n


def _normalised_errors(fits, f_n):
    return np.array([(fit.frequencies[0] - f_n) / fit.frequency_std[0] for fit in fits if fit.sound[0]])


def test_the_frequency_std_covers_the_error_under_coloured_noise(monkeypatch):
    # A reduced Monte-Carlo: 12 noisy records of one crossing (noise 30 % of the signal's RMS, coloured):
    # the mode is found in every one, and its std, from the fit error's own autocovariance, covers the
    # error.  For a calibrated std, P(fewer than 10 of 12 within 2 sigma) = 1.6 % and P(two or more
    # beyond 3 sigma) = 0.05 %.  (40 records: 90 % within 2 sigma, none beyond 3, RMS z 1.17.)
    fits, f_n = _fits(12)
    z = _normalised_errors(fits, f_n)
    assert z.size == 12
    assert np.count_nonzero(np.abs(z) <= 2) >= 10
    assert np.count_nonzero(np.abs(z) > 3) <= 1
    # The white-noise covariance (one lag: s^2 I) on the same records is several times too small
    # (40 records: RMS z 2.9, 48 % within 2 sigma; P(10 or more of 12 | 0.5) = 1.9 %).
    monkeypatch.setattr(identification, "_NOISE_LAGS", 1)
    white, _ = _fits(12)
    z_white = _normalised_errors(white, f_n)
    assert np.count_nonzero(np.abs(z_white) <= 2) < 10


def test_noise_alone_does_not_report_the_mode():
    # White noise without the bridge's response.  After the fit's low-pass and decimation it is no longer
    # white (the filter's pass band is half the decimated band), so the white-noise rule reports the
    # mode in 7 of 24 such records; with the fit error's own autocovariance the rule keeps its false-alarm
    # probability of at most 1 % per mode and pass: P(two or more of 8 reported) = 0.3 %.  (Noise
    # concentrated in the mode's own band is harder: a low-pass noise with its corner at 10 Hz gave 3
    # of 24, docs/analysis.md.)
    fits, _ = _fits(8, with_mode=False, seed=11, colour="white")
    assert sum(bool(fit.sound[0]) for fit in fits) <= 1


def _binomial_limit(count: int, rate: float) -> int:
    """Largest number of misses out of ``count`` consistent (at the 1 % level) with a miss rate of ``rate``."""
    from scipy.stats import binom

    return int(binom.ppf(0.99, count, rate))


@pytest.mark.slow
@pytest.mark.parametrize("noise", [0.005, 0.02])
def test_monte_carlo_coverage_of_the_reported_modes(noise):
    # 50 passes per noise level (benchmarks/bench_identification_coverage.py prints the same figures).
    # Target: at least 90 % of the reported modes within 2 std and at most 5 % beyond 3 std, per pass and
    # for the groups of five passes combined.  With few reported modes a fraction is coarse, so the test
    # asks that the misses be consistent with those rates: no more than the binomial 99 % quantile
    # (2 of 4, 8 of 32 beyond 2 std; 2 of 4, 5 of 32 beyond 3 std).  Measured (docs/analysis.md):
    # 0.5 %: 32 modes reported, 32 within 2 std; 2 %: 4 reported, 3 within 2 std, none beyond 3.
    from vbitools.studies.coverage import coverage_study

    summary = coverage_study(noise, range(1, 51))
    assert summary.z.size >= 1, "no mode reported: the coverage would hold vacuously"
    assert np.count_nonzero(np.abs(summary.z) > 2) <= _binomial_limit(summary.z.size, 0.10)
    assert np.count_nonzero(np.abs(summary.z) > 3) <= _binomial_limit(summary.z.size, 0.05)
    combined = summary.combined_z
    assert np.count_nonzero(np.abs(combined) > 2) <= _binomial_limit(combined.size, 0.10)
