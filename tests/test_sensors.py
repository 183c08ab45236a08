"""Sensor channels and seeded noise."""

from types import SimpleNamespace

import numpy as np
import pytest

from vbitools.sensing.sensors import Measurements, SensorSpec, measure


def _fake_simulation(n_time=20000):
    rng = np.random.default_rng(11)
    return SimpleNamespace(
        time=np.arange(n_time) * 1e-3,
        vehicle_dofs=np.array(["body", "pitch"]),
        vehicle_acceleration=rng.standard_normal((n_time, 2)) * [2.0, 0.5],
        suspension_names=np.array(["suspension0"]),
        suspension_elongation=rng.standard_normal((n_time, 1)) * 1e-3,
    )


def test_channels_and_names():
    sim = _fake_simulation(100)
    y = measure(sim, SensorSpec(accelerations=("pitch",), elongations=("suspension0",)))
    assert y.names == ("pitch_acceleration", "suspension0_elongation")
    np.testing.assert_array_equal(y.values[:, 0], sim.vehicle_acceleration[:, 1])
    np.testing.assert_array_equal(y.values[:, 1], sim.suspension_elongation[:, 0])
    np.testing.assert_array_equal(y.noise_std, [0.0, 0.0])


def test_noise_std_is_fraction_of_channel_rms_and_seeded():
    sim = _fake_simulation()
    spec = SensorSpec(accelerations=("body", "pitch"), noise=0.02, seed=4)
    first, again = measure(sim, spec), measure(sim, spec)
    np.testing.assert_array_equal(first.values, again.values)  # same seed, bit for bit
    rms = np.sqrt(np.mean(sim.vehicle_acceleration ** 2, axis=0))
    np.testing.assert_allclose(first.noise_std, 0.02 * rms, rtol=1e-12)
    # Sample std of 20000 Gaussian draws: relative standard error 1/sqrt(2N) = 0.5 %; allow 3 %.
    noise = first.values - sim.vehicle_acceleration
    np.testing.assert_allclose(noise.std(axis=0), 0.02 * rms, rtol=0.03)
    other = measure(sim, SensorSpec(accelerations=("body", "pitch"), noise=0.02, seed=5))
    assert not np.array_equal(other.values, first.values)


@pytest.mark.parametrize("kwargs, fragment", [
    ({"accelerations": ("wheel",)}, "wheel"),
    ({"elongations": ("suspension7",)}, "suspension7"),
])
def test_unknown_channel_names(kwargs, fragment):
    with pytest.raises(ValueError, match=fragment):
        measure(_fake_simulation(10), SensorSpec(**kwargs))


def test_spec_validation():
    with pytest.raises(ValueError, match="noise"):
        SensorSpec(accelerations=("body",), noise=-0.1)
    with pytest.raises(ValueError, match="at least one"):
        SensorSpec()
    with pytest.raises(ValueError, match="noise_std"):
        Measurements(time=np.arange(3.0), values=np.zeros((3, 1)), names=("a",), noise_std=[-1.0])
