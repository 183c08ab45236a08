"""On-board sensors: measurement channels taken from a simulation, with noise.

A :class:`SensorSpec` mirrors the scenario's ``[sensors]`` section: which
vehicle DOF accelerations and which suspension elongations are measured,
and how much white noise is added.  :func:`measure` picks those channels from
a :class:`~vbitools.simulation.coupled.SimulationResult` and adds seeded Gaussian
noise of two kinds: a fraction ``noise`` of each channel's RMS, and the
sensor's own noise floor in SI units, given as a noise density (what sensor
data sheets state: (m/s²)/√Hz for an accelerometer, m/√Hz for an elongation
sensor), which white noise sampled at :math:`f_s` turns into a standard
deviation :math:`d_j \\sqrt{f_s / 2}` (the one-sided density over the band
0 to :math:`f_s/2`):

.. math::

    y_{k,j} = y^{\\mathrm{true}}_{k,j} + \\sigma_j\\, n_{k,j}, \\qquad
    \\sigma_j^2 = \\Big(\\mathrm{noise}\\cdot\\sqrt{\\tfrac{1}{N}\\textstyle\\sum_k (y^{\\mathrm{true}}_{k,j})^2}\\Big)^2
    + d_j^2\\,\\frac{f_s}{2},
    \\qquad n_{k,j} \\sim \\mathcal{N}(0, 1).

The same :math:`\\sigma_j` is the measurement noise the estimators are told
(``estimator.measurement_variance = "noise"``).

Channel names follow the contact-point model's output names
(:mod:`vbitools.modelling.contact_point`): ``<dof>_acceleration`` and ``suspension<j>_elongation``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from vbitools._validation import check_nonnegative
from vbitools.errors import ParameterError

__all__ = ["SensorSpec", "Measurements", "measure", "channel_names", "channel_rms"]


@dataclass(frozen=True)
class SensorSpec:
    """Which channels are measured and how noisy they are.

    Parameters
    ----------
    accelerations : sequence of str
        Vehicle DOF names whose (absolute) acceleration is measured, m/s².
    elongations : sequence of str
        Suspension names (``suspension0``, ...) whose elongation is measured, m.
    noise : float
        White-noise standard deviation as a fraction of each channel's RMS (-).
    seed : int
        Seed of the noise generator.
    acceleration_noise_density : float or sequence of float
        Noise density of the accelerometers, (m/s²)/√Hz: one number for all,
        or one per entry of ``accelerations`` (default 0).
    elongation_noise_density : float or sequence of float
        Noise density of the elongation sensors, m/√Hz: one number for all,
        or one per entry of ``elongations`` (default 0).
    """

    accelerations: tuple[str, ...] = ()
    elongations: tuple[str, ...] = ()
    noise: float = 0.0
    seed: int = 0
    acceleration_noise_density: float | tuple[float, ...] = 0.0
    elongation_noise_density: float | tuple[float, ...] = 0.0

    def __post_init__(self):
        object.__setattr__(self, "accelerations", tuple(self.accelerations))
        object.__setattr__(self, "elongations", tuple(self.elongations))
        check_nonnegative("noise", self.noise, "(fraction of channel RMS)")
        if not self.accelerations and not self.elongations:
            raise ParameterError("sensors: at least one acceleration or elongation channel is needed")
        for group in (self.accelerations, self.elongations):
            if len(set(group)) != len(group):
                raise ParameterError(f"sensors: duplicate channel in {list(group)}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)):
            raise ParameterError(f"seed must be an integer, got {self.seed!r}")
        for key, channels, unit in (("acceleration_noise_density", self.accelerations, "(m/s^2)/sqrt(Hz)"),
                                    ("elongation_noise_density", self.elongations, "m/sqrt(Hz)")):
            value = getattr(self, key)
            values = np.atleast_1d(np.asarray(value, dtype=object))
            if values.size == 1 and np.ndim(value) == 0:
                values = np.repeat(values, len(channels))
            if values.size != len(channels):
                raise ParameterError(f"sensors.{key} must be one number or one per channel ({len(channels)}), "
                                     f"got {value!r} {unit}")
            checked = tuple(check_nonnegative(f"sensors.{key}[{index}]", item, unit)
                            for index, item in enumerate(values))
            object.__setattr__(self, key, checked)

    @classmethod
    def from_section(cls, section: Mapping) -> SensorSpec:
        """Build from a scenario ``[sensors]`` table."""
        return cls(accelerations=tuple(section.get("accelerations", ())),
                   elongations=tuple(section.get("elongations", ())),
                   noise=section.get("noise", 0.0), seed=section.get("seed", 0),
                   acceleration_noise_density=section.get("acceleration_noise_density", 0.0),
                   elongation_noise_density=section.get("elongation_noise_density", 0.0))

    @property
    def noise_densities(self) -> np.ndarray:
        """Noise density of each channel, accelerations first ((m/s²)/√Hz, then m/√Hz)."""
        return np.array(self.acceleration_noise_density + self.elongation_noise_density, dtype=float)

    def noise_std(self, rms, time_step: float) -> np.ndarray:
        """Standard deviation of each channel's noise, channel units.

        Parameters
        ----------
        rms : array_like, shape (n_channels,)
            RMS of each channel's true signal, channel units.
        time_step : float
            Sampling interval, s (the density covers 0 to half the sampling frequency).
        """
        relative = float(self.noise) * np.asarray(rms, dtype=float)
        return np.sqrt(relative ** 2 + self.noise_densities ** 2 / (2.0 * float(time_step)))

    @property
    def names(self) -> tuple[str, ...]:
        """Channel names, accelerations first."""
        return channel_names(self.accelerations, self.elongations)


@dataclass(frozen=True)
class Measurements:
    """Measured channels.

    Attributes
    ----------
    time : ndarray, shape (n_time,)
        Sample times, s.
    values : ndarray, shape (n_time, n_channels)
        Measurements (m/s² for accelerations, m for elongations); NaN marks a
        missing sample.
    names : tuple of str
        Channel names (model output names).
    noise_std : ndarray, shape (n_channels,)
        Standard deviation of the added noise per channel (same units), or of
        the known sensor noise for recorded data.
    """

    time: np.ndarray
    values: np.ndarray
    names: tuple[str, ...]
    noise_std: np.ndarray = field(default=None)

    def __post_init__(self):
        time = np.asarray(self.time, dtype=float)
        values = np.asarray(self.values, dtype=float)
        if values.ndim == 1:
            values = values[:, None]
        if time.ndim != 1 or values.shape[0] != time.size:
            raise ParameterError(f"measurements: values shape {values.shape} does not match {time.size} time samples")
        if len(self.names) != values.shape[1]:
            raise ParameterError(f"measurements: {len(self.names)} names for {values.shape[1]} channels")
        noise_std = np.zeros(values.shape[1]) if self.noise_std is None else np.asarray(self.noise_std, float)
        if noise_std.shape != (values.shape[1],) or np.any(noise_std < 0) or not np.all(np.isfinite(noise_std)):
            raise ParameterError(f"noise_std must be {values.shape[1]} non-negative numbers, got {self.noise_std!r}")
        object.__setattr__(self, "time", time)
        object.__setattr__(self, "values", values)
        object.__setattr__(self, "names", tuple(self.names))
        object.__setattr__(self, "noise_std", noise_std)


def channel_names(accelerations: Sequence[str], elongations: Sequence[str] = ()) -> tuple[str, ...]:
    """Model output names of the channels: ``<dof>_acceleration``, ``<suspension>_elongation``.

    Parameters
    ----------
    accelerations : sequence of str
        Vehicle DOF names (accelerations, m/s²).
    elongations : sequence of str
        Suspension names (elongations, m).
    """
    return tuple(f"{name}_acceleration" for name in accelerations) + tuple(
        f"{name}_elongation" for name in elongations)


def channel_rms(values) -> np.ndarray:
    """RMS of each channel over its finite samples, missing samples (NaN) left out.

    Parameters
    ----------
    values : array_like, shape (n, n_channels)
        Samples, channel units.

    Returns
    -------
    ndarray, shape (n_channels,)
        RMS per channel, channel units (0 for a channel with no finite sample).
    """

    values = np.asarray(values, dtype=float)
    finite = np.isfinite(values)
    return np.sqrt(np.sum(np.where(finite, values, 0.0) ** 2, axis=0) / np.maximum(finite.sum(axis=0), 1))


def measure(simulation, spec: SensorSpec) -> Measurements:
    """Take the channels of ``spec`` from ``simulation`` and add seeded noise.

    Parameters
    ----------
    simulation : vbitools.simulation.coupled.SimulationResult
        The "actual" responses.
    spec : SensorSpec
        Channels and noise level.

    Returns
    -------
    Measurements
    """
    dofs = [str(name) for name in np.asarray(simulation.vehicle_dofs).ravel()]
    suspensions = [str(name) for name in np.asarray(simulation.suspension_names).ravel()]
    columns = []
    for name in spec.accelerations:
        if name not in dofs:
            raise ParameterError(f"sensors.accelerations: unknown DOF {name!r} (vehicle has {', '.join(dofs) or 'none'})")
        columns.append(np.asarray(simulation.vehicle_acceleration)[:, dofs.index(name)])
    for name in spec.elongations:
        if name not in suspensions:
            raise ParameterError(
                f"sensors.elongations: unknown suspension {name!r} (vehicle has {', '.join(suspensions) or 'none'})")
        columns.append(np.asarray(simulation.suspension_elongation)[:, suspensions.index(name)])
    clean = np.column_stack(columns)
    # NaN marks a missing sample (e.g. in a loaded simulation file); it stays missing.
    rms = channel_rms(clean)
    time = np.asarray(simulation.time, float)
    noise_std = spec.noise_std(rms, time[1] - time[0]) if time.size > 1 else float(spec.noise) * rms
    rng = np.random.default_rng(spec.seed)
    values = clean + rng.standard_normal(clean.shape) * noise_std
    return Measurements(time=np.asarray(simulation.time, float), values=values, names=spec.names,
                        noise_std=noise_std)
