"""Sensor noise in SI units: a noise density per channel, used to simulate and as the declared noise.

White noise of one-sided density d (unit/sqrt(Hz)) sampled at f_s has the
variance d^2 f_s / 2 (its power spread evenly over 0 to f_s / 2), and a
Welch estimate of its one-sided PSD is d^2 at every frequency.
"""

import numpy as np
import pytest
import scipy.signal

from vbitools.cli import main
from vbitools.pipeline.scenario import load_scenario
from vbitools.sensing.sensors import SensorSpec
from vbitools.pipeline.estimate import measurement_covariance, prepare_estimation

DENSITY_ACC, DENSITY_ELONG = 1e-3, [1e-6, 2e-6]   # (m/s^2)/sqrt(Hz); m/sqrt(Hz)
OVERRIDES = [f"sensors.acceleration_noise_density={DENSITY_ACC}",
             f"sensors.elongation_noise_density={DENSITY_ELONG}", "run.entry_time=0.5"]


@pytest.fixture(scope="module")
def noisy_and_clean():
    noisy = prepare_estimation(load_scenario("paper-two-axle", OVERRIDES)).measurements
    clean = prepare_estimation(load_scenario("paper-two-axle", ["run.entry_time=0.5"])).measurements
    return noisy, clean


def test_the_added_noise_has_the_density_of_the_data_sheet(noisy_and_clean):
    noisy, clean = noisy_and_clean
    fs = 1.0 / (noisy.time[1] - noisy.time[0])
    density = np.array([DENSITY_ACC] * 4 + DENSITY_ELONG)
    expected_std = density * np.sqrt(fs / 2)
    np.testing.assert_allclose(noisy.noise_std, expected_std, rtol=1e-12)
    noise = noisy.values - clean.values
    # Sample std of N ~ 5,000 white samples: relative standard error 1/sqrt(2N) = 1 %; 5 % is 5 sigma.
    np.testing.assert_allclose(np.std(noise, axis=0), expected_std, rtol=0.05)
    # One-sided Welch PSD averaged over the band: d^2 (16 segments averaged per bin, then ~100 bins).
    _, psd = scipy.signal.welch(noise, fs=fs, nperseg=256, axis=0)
    np.testing.assert_allclose(np.mean(psd[1:-1], axis=0), density ** 2, rtol=0.05)


def test_the_estimators_are_told_the_same_noise(noisy_and_clean):
    noisy, _ = noisy_and_clean
    np.testing.assert_allclose(np.sqrt(np.diag(measurement_covariance(noisy, "noise"))), noisy.noise_std,
                               rtol=1e-12)


def test_a_density_and_a_fraction_of_the_rms_add_in_variance():
    spec = SensorSpec(accelerations=("body",), elongations=("suspension0",), noise=0.02,
                      acceleration_noise_density=0.01, elongation_noise_density=0.0)
    std = spec.noise_std(rms=[3.0, 1e-3], time_step=1e-3)
    np.testing.assert_allclose(std, [np.hypot(0.02 * 3.0, 0.01 * np.sqrt(500.0)), 0.02 * 1e-3], rtol=1e-12)


@pytest.mark.parametrize("override, message", [
    ("sensors.elongation_noise_density=[1e-6]", "one number or one per channel (2)"),
    ("sensors.acceleration_noise_density=-1e-3", "acceleration_noise_density"),
    ("sensors.acceleration_noise_density='low'", "acceleration_noise_density"),
])
def test_bad_densities_are_one_line(tmp_path, capsys, override, message):
    out = tmp_path / "e.npz"
    assert main(["estimate", "paper-two-axle", "--set", override, "--out", str(out)]) == 2
    error = capsys.readouterr().err.strip()
    assert len(error.splitlines()) == 1 and message in error and not out.exists()
