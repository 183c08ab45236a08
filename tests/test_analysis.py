"""Tests of vbitools.signals.analysis against closed forms and independent computations."""

from __future__ import annotations

import json

import numpy as np
import pytest

from vbitools.signals.analysis import (
    amplitude_spectrum,
    correlation,
    delay_signal,
    identify_frequencies,
    lowpass,
    match_frequencies,
    power_spectral_density,
    relative_rms_error,
    residual_metrics,
    residual_response,
    time_window_mask,
)

# Bridge frequencies of the paper's bridge (closed form of the simply supported beam,
# f_n = n^2 pi / (2 L^2) sqrt(EI / m), L = 30 m, m = 36 t/m, EI = 205 GN m^2).
BRIDGE_FREQUENCIES = np.array([4.165, 16.66, 37.48])


def _band_limited(seed: int, *, components: int = 200, fmax: float = 120.0, rms: float = 15.0):
    """A seeded random sum of sinusoids below fmax (Hz), evaluable at any time.

    It stands in for a roughness-dominated contact acceleration (tens of m/s^2
    RMS) and lets the test evaluate the exact shifted signal g(t - dt).
    """
    rng = np.random.default_rng(seed)
    frequencies = rng.uniform(0.5, fmax, components)
    phases = rng.uniform(0.0, 2.0 * np.pi, components)
    amplitudes = rng.rayleigh(1.0, components)
    amplitudes *= rms / np.sqrt(0.5 * np.sum(amplitudes**2))

    def evaluate(t):
        t = np.asarray(t, dtype=float)
        return (amplitudes * np.sin(2.0 * np.pi * frequencies * t[..., None] + phases)).sum(axis=-1)

    return evaluate


def _bridge_like(t):
    """A small 'bridge' signal of order 1e-3 m/s^2 at the three bridge frequencies."""
    return 1e-3 * (np.sin(2 * np.pi * 4.165 * t) + 0.5 * np.sin(2 * np.pi * 16.66 * t + 1.0)
                   + 0.25 * np.sin(2 * np.pi * 37.48 * t + 2.0))


# ---------------------------------------------------------------------------
# Error metrics
# ---------------------------------------------------------------------------


def test_relative_rms_error_matches_hand_computation():
    # Hand computation: e = (0, 1), ||e|| = 1, ||actual|| = ||(3, 4)|| = 5 -> 0.2.
    assert relative_rms_error([3.0, 5.0], [3.0, 4.0]) == pytest.approx(0.2, rel=1e-15)
    # Two channels: second channel e = (1, 1, 1)/..., checked against numpy norms.
    actual = np.array([[1.0, 2.0], [2.0, -1.0], [2.0, 2.0]])
    estimate = actual + np.array([[0.0, 1.0], [0.0, 1.0], [3.0, 1.0]])
    expected = np.array([3.0 / 3.0, np.sqrt(3.0) / 3.0])   # ||(0,0,3)||/||(1,2,2)||, ||(1,1,1)||/||(2,-1,2)||
    np.testing.assert_allclose(relative_rms_error(estimate, actual), expected, rtol=1e-15)
    assert np.isnan(relative_rms_error([1.0, 1.0], [0.0, 0.0]))


def test_correlation_matches_hand_computation_and_numpy():
    # Hand computation for a = (1, 2, 3), b = (2, 4, 7): centred a = (-1, 0, 1),
    # centred b = (-7/3, -1/3, 8/3); sum ab = 5, sum a^2 = 2, sum b^2 = 114/9.
    expected = 5.0 / np.sqrt(2.0 * 114.0 / 9.0)
    assert correlation([1.0, 2.0, 3.0], [2.0, 4.0, 7.0]) == pytest.approx(expected, rel=1e-14)
    rng = np.random.default_rng(3)
    a = rng.standard_normal((50, 3))
    b = a + 0.5 * rng.standard_normal((50, 3))
    independent = [np.corrcoef(a[:, j], b[:, j])[0, 1] for j in range(3)]
    np.testing.assert_allclose(correlation(a, b), independent, rtol=1e-12)
    assert correlation([1.0, 2.0, 3.0], [-2.0, -4.0, -6.0]) == pytest.approx(-1.0, abs=1e-15)


def test_time_window_mask_is_closed_interval():
    time = np.arange(0.0, 1.01, 0.1)
    mask = time_window_mask(time, 0.2, 0.5)
    np.testing.assert_array_equal(np.flatnonzero(mask), [2, 3, 4, 5])
    assert time_window_mask(time).all()
    assert time_window_mask(time, stop=0.0).sum() == 1


# ---------------------------------------------------------------------------
# Residual response
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("axle_spacing", [5.6, 5.6 + 0.37 * 20.0 * 1e-3])
def test_residual_recovers_added_signal(axle_spacing):
    """a_rear(t) = a_front(t - dt) + s(t)  =>  residual = s (integer and non-integer shift)."""
    speed, step = 20.0, 1e-3
    delay = axle_spacing / speed                     # 0.28 s (280 samples) or 280.37 samples
    time = np.arange(0.0, 3.0, step)
    roughness = _band_limited(seed=11)
    front = roughness(time)
    rear = roughness(time - delay) + _bridge_like(time)
    returned_time, residual = residual_response(time, np.column_stack([front, rear]),
                                                speed=speed, axle_spacing=axle_spacing)
    # Only samples where a_front(t - dt) is defined are returned.
    assert returned_time[0] >= time[0] + delay - 1e-12
    assert returned_time[0] - step < time[0] + delay
    np.testing.assert_array_equal(returned_time, time[time >= time[0] + delay - 1e-12])
    error = residual - _bridge_like(returned_time)
    samples = delay / step
    if abs(samples - round(samples)) < 1e-9:
        # Integer shift: an exact index shift; what is left is the round-off of the
        # reference itself (time - delay differs from time[k - 280] by ~1 ulp, and the
        # 15 m/s^2 RMS signal changes at ~1e4 m/s^3; plus a 200-term sum).
        np.testing.assert_allclose(error, 0.0, atol=1e-10)
    else:
        # Windowed sinc (M = 64, beta = 18): passband gain error < 5e-9 (see
        # delay_signal docstring) times ~15 m/s^2 RMS -> < 1e-7 m/s^2 after the
        # first M samples, i.e. 1e-4 of the 1e-3 m/s^2 residual.
        interior = error[64:]
        assert np.max(np.abs(interior)) < 1e-7
        # The first M samples lean on the odd extension before t0: larger, bounded error.
        assert np.max(np.abs(error[:64])) < 1.0


def test_linear_interpolation_error_is_comparable_to_residual():
    """Why linear is not the default: at half a sample its error ~ (pi f dt)^2 / 2 x amplitude."""
    speed, step = 20.0, 1e-3
    axle_spacing = 5.6 + 0.5 * speed * step          # half-sample fractional delay
    time = np.arange(0.0, 3.0, step)
    roughness = _band_limited(seed=5)
    front = roughness(time)
    rear = roughness(time - axle_spacing / speed) + _bridge_like(time)
    accelerations = np.column_stack([front, rear])
    errors = {}
    for method in ("linear", "cubic", "fft", "sinc"):
        returned_time, residual = residual_response(time, accelerations, speed=speed,
                                                    axle_spacing=axle_spacing, method=method)
        interior = slice(100, -100)
        errors[method] = np.sqrt(np.mean((residual - _bridge_like(returned_time))[interior] ** 2))
    # Linear: RMS error far above the 1e-3 m/s^2 residual (components up to 120 Hz:
    # 1/8 (2 pi f dt)^2 ~ 7e-2 relative at 120 Hz).
    assert errors["linear"] > 1e-2
    assert errors["cubic"] < errors["linear"] / 10
    assert errors["fft"] < 1e-5
    assert errors["sinc"] < 1e-7


def test_delay_signal_integer_and_fractional_sine():
    # Closed form: sin(2 pi f (t - d)).
    step = 1e-3
    time = np.arange(0.0, 2.0, step)
    frequency = 33.0
    for delay in (0.1, 0.1003721):
        for method in ("sinc", "fft"):
            delayed = delay_signal(time, np.sin(2 * np.pi * frequency * time), delay, method=method)
            first = int(np.ceil(delay / step - 1e-9))
            assert np.all(np.isnan(delayed[:first]))
            expected = np.sin(2 * np.pi * frequency * (time - delay))
            np.testing.assert_allclose(delayed[first + 64:], expected[first + 64:], atol=2e-7)


def test_residual_rejects_bad_input():
    time = np.arange(0.0, 1.0, 1e-3)
    accelerations = np.zeros((time.size, 2))
    with pytest.raises(ValueError, match=r"speed.*-20\.0 m/s"):
        residual_response(time, accelerations, speed=-20.0, axle_spacing=5.6)
    with pytest.raises(ValueError, match=r"axle_spacing.*0\.0 m"):
        residual_response(time, accelerations, speed=20.0, axle_spacing=0.0)
    with pytest.raises(ValueError, match=r"rear.*\[0, 1\].*2"):
        residual_response(time, accelerations, speed=20.0, axle_spacing=5.6, rear=2)
    with pytest.raises(ValueError, match=r"rear must differ"):
        residual_response(time, accelerations, speed=20.0, axle_spacing=5.6, rear=0)
    with pytest.raises(ValueError, match=r"axle_spacing / speed.*s"):
        residual_response(time, accelerations, speed=1.0, axle_spacing=5.6)
    with pytest.raises(ValueError, match=r"method"):
        residual_response(time, accelerations, speed=20.0, axle_spacing=5.6, method="spline")
    uneven = time.copy()
    uneven[10] += 3e-4
    with pytest.raises(ValueError, match=r"uniformly sampled.* s"):
        residual_response(uneven, accelerations, speed=20.0, axle_spacing=5.6)
    with pytest.raises(ValueError, match=r"contact_acceleration must be 2-D"):
        residual_response(time, np.zeros(time.size), speed=20.0, axle_spacing=5.6)


# ---------------------------------------------------------------------------
# Spectra
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("window", ["hann", None, "hamming"])
def test_amplitude_spectrum_recovers_on_bin_sine(window):
    # On-bin sine A sin(2 pi f0 t + phi): coherent-gain-corrected amplitude equals A exactly.
    step, n_time = 2e-3, 2000                     # resolution 1 / (n dt) = 0.25 Hz
    time = np.arange(n_time) * step
    amplitude, f0 = 2.5, 12.5                     # bin 50
    values = amplitude * np.sin(2 * np.pi * f0 * time + 0.4) + 0.7   # offset removed by detrend
    frequency, spectrum = amplitude_spectrum(time, values, window=window)
    assert frequency[1] - frequency[0] == pytest.approx(0.25, rel=1e-12)
    peak = np.argmax(spectrum)
    assert frequency[peak] == pytest.approx(f0, rel=1e-12)
    assert spectrum[peak] == pytest.approx(amplitude, rel=1e-10)


def test_amplitude_spectrum_channels_and_nyquist():
    step, n_time = 1e-3, 1000
    time = np.arange(n_time) * step
    nyquist_tone = np.cos(np.pi * np.arange(n_time))           # 500 Hz, amplitude 1
    two = np.column_stack([np.sin(2 * np.pi * 100 * time), nyquist_tone])
    frequency, spectrum = amplitude_spectrum(time, two, window=None, detrend=False)
    assert spectrum.shape == (n_time // 2 + 1, 2)
    assert spectrum[100, 0] == pytest.approx(1.0, rel=1e-12)
    assert frequency[-1] == pytest.approx(500.0)
    assert spectrum[-1, 1] == pytest.approx(1.0, rel=1e-12)   # Nyquist bin not doubled


def test_amplitude_spectrum_odd_length_last_bin_is_doubled():
    # Odd N: the last rfft bin (N - 1) / 2 is not the Nyquist bin, so a unit sine there reads 1.
    n_time = 101
    time = np.arange(n_time) * 1.0
    frequency, spectrum = amplitude_spectrum(time, np.sin(2 * np.pi * 50 / n_time * time), window=None)
    assert frequency[-1] == pytest.approx(50 / 101, rel=1e-12)
    assert spectrum[-1] == pytest.approx(1.0, rel=1e-10)


def test_power_spectral_density_integrates_to_variance():
    # Parseval for an on-bin sine (bin > 1) under a Hann window: integral = A^2 / 2 exactly.
    step, n_time = 1e-3, 4000
    time = np.arange(n_time) * step
    amplitude = 3.0
    frequency, psd = power_spectral_density(time, amplitude * np.sin(2 * np.pi * 20.0 * time))
    assert np.sum(psd) * (frequency[1] - frequency[0]) == pytest.approx(amplitude**2 / 2, rel=1e-10)
    # Welch with segments: white noise of variance sigma^2 -> flat PSD 2 sigma^2 / fs.
    rng = np.random.default_rng(8)
    noise = 0.5 * rng.standard_normal(n_time)
    frequency, psd = power_spectral_density(time, noise, segment_duration=0.25)
    assert np.sum(psd) * (frequency[1] - frequency[0]) == pytest.approx(0.25, rel=0.05)


def test_lowpass_matches_butterworth_closed_form():
    """Forward-backward Butterworth: |H|^2 = 1 / (1 + (tan(pi f/fs)/tan(pi fc/fs))^(2N))."""
    step = 1e-3
    fs = 1.0 / step
    time = np.arange(0.0, 4.0, step)
    cutoff, order = 40.0, 4
    middle = slice(1000, 3000)                   # away from the filter's end transients
    for tone in (10.0, 40.0, 60.0, 90.0):
        filtered = lowpass(time, np.sin(2 * np.pi * tone * time), cutoff, order=order)
        # Amplitude by least squares on sin/cos (independent of the spectrum code).
        basis = np.column_stack([np.sin(2 * np.pi * tone * time), np.cos(2 * np.pi * tone * time)])[middle]
        coefficients, *_ = np.linalg.lstsq(basis, filtered[middle], rcond=None)
        measured = np.hypot(*coefficients)
        warped = (np.tan(np.pi * tone / fs) / np.tan(np.pi * cutoff / fs)) ** (2 * order)
        expected = 1.0 / (1.0 + warped)          # squared gain, bilinear transform
        assert measured == pytest.approx(expected, rel=1e-4)
        assert abs(coefficients[1]) < 1e-6 * max(measured, 1e-3) + 1e-9   # zero phase
        # The analogue prototype 1 / (1 + (f/fc)^(2N)) is close only for f << fs:
        # within 6 % up to 0.06 fs (frequency warping tan(pi f / fs) ~ pi f / fs).
        if tone <= 60.0:
            assert measured == pytest.approx(1.0 / (1.0 + (tone / cutoff) ** (2 * order)), rel=0.06)


def test_lowpass_rejects_cutoff_above_nyquist():
    time = np.arange(0.0, 1.0, 1e-3)
    with pytest.raises(ValueError, match=r"cutoff.*Nyquist.*500\.0 Hz.*600\.0 Hz"):
        lowpass(time, np.zeros(time.size), 600.0)
    with pytest.raises(ValueError, match=r"cutoff must be positive.*-1\.0 Hz"):
        lowpass(time, np.zeros(time.size), -1.0)


# ---------------------------------------------------------------------------
# Frequency identification
# ---------------------------------------------------------------------------


def _three_tones(step=1e-3, duration=10.0):
    time = np.arange(0.0, duration, step)
    values = (1.0 * np.sin(2 * np.pi * BRIDGE_FREQUENCIES[0] * time + 0.1)
              + 0.6 * np.sin(2 * np.pi * BRIDGE_FREQUENCIES[1] * time + 0.7)
              + 0.3 * np.sin(2 * np.pi * BRIDGE_FREQUENCIES[2] * time + 1.9))
    return time, values


def test_identify_frequencies_three_tones_within_tenth_of_bin():
    time, values = _three_tones()
    resolution = 1.0 / (time.size * (time[1] - time[0]))      # 0.1 Hz
    # Offsets from the nearest bin: 4.165 -> +0.35, 16.66 -> -0.4, 37.48 -> -0.2 bin.
    for interpolation, tolerance in (("parabolic", 0.1), ("jacobsen", 0.01)):
        found = identify_frequencies(time, values, count=3, interpolation=interpolation)
        assert found.shape == (3,)
        assert np.all(np.diff(found) > 0)                      # ascending
        np.testing.assert_allclose(found, BRIDGE_FREQUENCIES, atol=tolerance * resolution)
    plain = identify_frequencies(time, values, count=3, interpolation="none")
    np.testing.assert_allclose(plain, np.round(BRIDGE_FREQUENCIES / resolution) * resolution, atol=1e-9)


def test_parabolic_bias_matches_closed_form_for_hann():
    # For one tone under a Hann window (large N), bins k-1, k, k+1 are proportional to
    # 2 - 3d + d^2, 4 - d^2, 2 + 3d + d^2, so the parabola's vertex is 3d / (4 (1 - d^2))
    # (docs/analysis.md); the Jacobsen-type Hann estimator returns d itself.
    step, n_time = 1e-3, 4000
    time = np.arange(n_time) * step
    resolution = 1.0 / (n_time * step)
    for d in (-0.4, -0.25, 0.1, 0.29, 0.45):
        f0 = (200 + d) * resolution
        values = np.sin(2 * np.pi * f0 * time + 0.5)
        parabolic = identify_frequencies(time, values, count=1, interpolation="parabolic")[0]
        jacobsen = identify_frequencies(time, values, count=1, interpolation="jacobsen")[0]
        assert parabolic / resolution - 200 == pytest.approx(3 * d / (4 * (1 - d**2)), abs=2e-3)
        assert jacobsen / resolution - 200 == pytest.approx(d, abs=2e-3)


def test_identify_frequencies_band_and_prominence():
    time, values = _three_tones()
    found = identify_frequencies(time, values, count=5, fmin=10.0, fmax=30.0)
    np.testing.assert_allclose(found, [BRIDGE_FREQUENCIES[1]], atol=0.01)
    # Rectangular window with Jacobsen's complex estimator.
    found = identify_frequencies(time, values, count=3, window=None, prominence=0.2)
    np.testing.assert_allclose(found, BRIDGE_FREQUENCIES, atol=0.01)
    with pytest.raises(ValueError, match=r"fmax must exceed fmin.*Hz"):
        identify_frequencies(time, values, fmin=5.0, fmax=2.0)
    with pytest.raises(ValueError, match=r"count"):
        identify_frequencies(time, values, count=0)


def test_match_frequencies_hand_values():
    errors = match_frequencies([16.0, 4.0, 40.0, 100.0], BRIDGE_FREQUENCIES)
    expected = (np.array([4.0, 16.0, 40.0]) - BRIDGE_FREQUENCIES) / BRIDGE_FREQUENCIES
    np.testing.assert_allclose(errors, expected, rtol=1e-15)
    assert np.all(np.isnan(match_frequencies([], BRIDGE_FREQUENCIES)))
    with pytest.raises(ValueError, match=r"reference.*Hz"):
        match_frequencies([1.0], [0.0])


# ---------------------------------------------------------------------------
# Summary
# ---------------------------------------------------------------------------


def test_residual_metrics_json_and_values():
    step = 1e-3
    time = np.arange(0.0, 4.0, step)
    actual = _bridge_like(time)
    metrics = residual_metrics(time, 1.1 * actual, actual, start=1.0, stop=3.0)
    json.dumps(metrics)                                       # JSON-friendly
    assert metrics["relative_rms_error"] == pytest.approx(0.1, rel=1e-12)
    assert metrics["correlation"] == pytest.approx(1.0, abs=1e-12)
    assert metrics["samples"] == int(time_window_mask(time, 1.0, 3.0).sum())
    assert isinstance(metrics["correlation"], float)
    # A 200 Hz disturbance is removed by a 50 Hz low-pass (|H|^2 = 1/(1+4^8) ~ 1.5e-5),
    # while the bridge band (< 40 Hz) passes with gain >= 1/(1 + 0.75^8) = 0.91 at 37.5 Hz.
    noisy = actual + 5e-3 * np.sin(2 * np.pi * 200.0 * time)
    raw = residual_metrics(time, noisy, actual, start=1.0, stop=3.0)
    filtered = residual_metrics(time, noisy, actual, start=1.0, stop=3.0, cutoff=50.0)
    assert raw["relative_rms_error"] > 3.0
    assert filtered["relative_rms_error"] < 1e-3
    assert filtered["cutoff"] == 50.0
    with pytest.raises(ValueError, match=r"stop must not be before start"):
        residual_metrics(time, actual, actual, start=3.0, stop=1.0)
