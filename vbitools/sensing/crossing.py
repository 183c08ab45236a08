r"""The crossing of a bridge by a vehicle: where each axle is at every sample of a record.

Identifying the bridge from the vehicle (:mod:`vbitools.identification.moving_observer`)
needs more than the measured channels: the residual response is formed at
the same *place* under the front and the rear wheel, and the modes are
driven by axle loads at known positions.  A :class:`Crossing` holds that
description for a simulation and for a recording alike:

======================  ======  ===========================================
field                   unit    what
======================  ======  ===========================================
``time``                s       the record's sample times (its own clock)
``axle_position``       m       (n_time, n_axles): each axle's distance
                                from the bridge's left support, front
                                axle first (negative before the bridge)
``speed``               m/s     mean speed of the crossing
``axle_offsets``        m       distance of each axle behind the front axle
``static_axle_loads``   N       static contact force of each axle
``bridge_length``       m       span L between the outer supports
``bridge``              --      the scenario's bridge model (supports and
                                reference frequencies), or None
======================  ======  ===========================================

A recording gives the crossing in one of two ways
(:func:`crossing_for_recording`): a ``front_axle_position`` column (m from
the left support, e.g. from a GNSS track matched to the bridge), or the
scenario's ``run.speed`` with ``run.entry_time``, the time *on the
recording's own clock* at which the front axle reaches the left support,

.. math:: x_i(t) = v\,(t - t_{entry}) - a_i .

The record must cover the crossing: the front axle at or before the left
support at the first sample and the last axle at or past the right support
at the last one (within one sample of travel).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from vbitools._validation import check_argument_type, check_finite, check_positive
from vbitools.errors import DataFileError, MismatchError, ParameterError, ScenarioError
from vbitools.estimation import Crossing as EstimatorCrossing
from vbitools.sensing.recordings import Recording, read_recording
from vbitools.simulation.coupled import SimulationResult

__all__ = ["Crossing", "crossing_for_recording", "POSITION_COLUMN", "OFFSET_TOLERANCE"]

#: Recording column holding the front axle's distance from the bridge's left support, m.
POSITION_COLUMN = "front_axle_position"
#: Largest disagreement between ``axle_position`` and the front axle's position minus the axle offsets,
#: relative to the bridge length (round-off of stored positions is far below it).
OFFSET_TOLERANCE = 1e-6


def _vector(name: str, values, unit: str) -> np.ndarray:
    array = np.array(values, dtype=float)
    if array.ndim != 1 or array.size == 0:
        raise ParameterError(f"{name} must be a non-empty vector ({unit}), got shape {array.shape}")
    bad = np.flatnonzero(~np.isfinite(array))
    if bad.size:
        raise ParameterError(f"{name} must be finite ({unit}): sample {bad[0] + 1} is {float(array[bad[0]])!r}")
    return array


def _first_not_increasing(values: np.ndarray) -> int | None:
    steps = np.diff(values)
    bad = np.flatnonzero(steps <= 0)
    return None if bad.size == 0 else int(bad[0])


@dataclass(frozen=True)
class Crossing:
    """Where each axle of the vehicle is, at every sample of a record, on the bridge it crosses.

    Parameters
    ----------
    time : array_like, shape (n_time,)
        Sample times of the record, s (its own clock); finite and increasing.
    axle_position : array_like, shape (n_time, n_axles)
        Distance of each axle from the bridge's left support, m, front axle
        first; each column increasing (the vehicle moves forward).
    speed : float
        Mean speed of the crossing, m/s (> 0).  :meth:`from_positions`
        derives it from the positions.
    axle_offsets : array_like, shape (n_axles,)
        Distance of each axle behind the front axle, m (0 first, not
        decreasing); ``axle_position[:, i] = axle_position[:, 0] - axle_offsets[i]``.
    static_axle_loads : array_like, shape (n_axles,)
        Static contact force of each axle on a rigid flat road, N (> 0).
    bridge_length : float
        Span between the outer supports, m (> 0).
    bridge : vbitools.physics.bridge.BridgeModel, optional
        The bridge as modelled (its supports, and the reference
        finite-element frequencies the identification starts from).
    bridge_frequencies : array_like, optional
        Reference natural frequencies known without the model (e.g. stored
        in a simulation file), Hz, ascending; used before ``bridge``'s.

    Raises
    ------
    vbitools.errors.ParameterError
        A field of the wrong shape, not finite, positions not increasing,
        offsets that contradict the positions.
    vbitools.errors.MismatchError
        The record does not cover the crossing (the front axle already on
        the bridge at the first sample, or the last axle still on it at the
        last sample).
    """

    time: np.ndarray
    axle_position: np.ndarray
    speed: float
    axle_offsets: np.ndarray
    static_axle_loads: np.ndarray
    bridge_length: float
    bridge: object = field(default=None, repr=False, compare=False)
    bridge_frequencies: np.ndarray | None = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:

        time = _vector("crossing time", self.time, "s")
        if time.size < 2:
            raise ParameterError(f"crossing time needs at least 2 samples (s), got {time.size}")
        bad = _first_not_increasing(time)
        if bad is not None:
            raise ParameterError(f"crossing time must increase: sample {bad + 2} ({float(time[bad + 1])!r} s) does "
                                 f"not follow sample {bad + 1} ({float(time[bad])!r} s)")
        offsets = _vector("crossing axle_offsets", self.axle_offsets, "m")
        if offsets[0] != 0.0 or np.any(np.diff(offsets) < 0):
            raise ParameterError(f"crossing axle_offsets must start at 0 m (the front axle) and not decrease, got "
                                 f"{offsets.tolist()} m")
        positions = np.array(self.axle_position, dtype=float)
        if positions.ndim == 1:
            positions = positions[:, None]
        if positions.shape != (time.size, offsets.size):
            raise ParameterError(f"crossing axle_position must be (n_time, n_axles) = ({time.size}, {offsets.size}) "
                                 f"m, got shape {positions.shape}")
        if not np.all(np.isfinite(positions)):
            row, axle = (int(i) for i in np.argwhere(~np.isfinite(positions))[0])
            raise ParameterError(f"crossing axle_position must be finite (m): axle {axle} at sample {row + 1} is "
                                 f"{float(positions[row, axle])!r}")
        bad = _first_not_increasing(positions[:, 0])
        if bad is not None:
            raise ParameterError(f"the front axle's position must increase (the vehicle moves forward): sample "
                                 f"{bad + 2} ({float(positions[bad + 1, 0])!r} m at {float(time[bad + 1])!r} s) does "
                                 f"not follow sample {bad + 1} ({float(positions[bad, 0])!r} m)")
        length = check_positive("crossing bridge_length", self.bridge_length, "m")
        if self.bridge is not None and abs(float(self.bridge.length) - length) > 1e-9 * length:
            raise MismatchError(f"crossing bridge_length = {length:g} m contradicts its bridge's length "
                                f"{float(self.bridge.length):g} m")
        expected = positions[:, :1] - offsets[None, :]
        worst = float(np.max(np.abs(positions - expected)))
        if worst > OFFSET_TOLERANCE * length + 1e-9:
            raise ParameterError(f"crossing axle_position contradicts axle_offsets {offsets.tolist()} m: the axles "
                                 f"are {worst:.3g} m away from the front axle's position minus their offsets")
        speed = check_positive("crossing speed", self.speed, "m/s")
        loads = _vector("crossing static_axle_loads", self.static_axle_loads, "N")
        if loads.size != offsets.size or np.any(loads <= 0):
            raise ParameterError(f"crossing static_axle_loads must be {offsets.size} positive forces (N, one per "
                                 f"axle), got {loads.tolist()}")
        step = float(np.max(np.diff(positions[:, 0])))         # one sample of travel
        start, end = float(positions[0, 0]), float(positions[-1, -1])
        problems = []
        if start > step:
            problems.append(f"at its first sample the front axle is already at {start:.4g} m (it must be at or "
                            f"before the left support, 0 m)")
        if end < length - step:
            problems.append(f"at its last sample the last axle is at {end:.4g} m (it must be at or past the right "
                            f"support, {length:g} m)")
        if problems:
            raise MismatchError(
                f"the record ({float(time[0]):.6g} s to {float(time[-1]):.6g} s) does not cover the crossing of the "
                f"{length:g} m bridge: {' and '.join(problems)}; check run.entry_time (s, on the recording's "
                f"clock) and run.speed, or the {POSITION_COLUMN} column")
        frequencies = self.bridge_frequencies
        if frequencies is not None:
            frequencies = _vector("crossing bridge_frequencies", frequencies, "Hz")
            frequencies.setflags(write=False)
        for array in (time, positions, offsets, loads):
            array.setflags(write=False)
        object.__setattr__(self, "time", time)
        object.__setattr__(self, "axle_position", positions)
        object.__setattr__(self, "axle_offsets", offsets)
        object.__setattr__(self, "static_axle_loads", loads)
        object.__setattr__(self, "speed", speed)
        object.__setattr__(self, "bridge_length", length)
        object.__setattr__(self, "bridge_frequencies", frequencies)

    # --- constructors --------------------------------------------------------------------------------
    @classmethod
    def from_positions(cls, time, front_axle_position, *, axle_offsets, static_axle_loads, bridge_length,
                       bridge=None) -> Crossing:
        """The crossing from the front axle's measured position at every sample.

        The other axles follow at their offsets; the speed is the mean,
        :math:`v = (x_{N-1} - x_0) / (t_{N-1} - t_0)`.

        Parameters
        ----------
        time : array_like, shape (n_time,)
            Sample times, s.
        front_axle_position : array_like, shape (n_time,)
            The front axle's distance from the left support, m; increasing.
        axle_offsets : array_like, shape (n_axles,)
            Distance of each axle behind the front axle, m.
        static_axle_loads : array_like, shape (n_axles,)
            N.
        bridge_length : float
            m.
        bridge : vbitools.physics.bridge.BridgeModel, optional
            The bridge as modelled.

        Returns
        -------
        Crossing
        """
        time = _vector("crossing time", time, "s")
        front = _vector(POSITION_COLUMN, front_axle_position, "m")
        if front.size != time.size:
            raise ParameterError(f"{POSITION_COLUMN} has {front.size} samples, time has {time.size}")
        bad = _first_not_increasing(front)
        if bad is not None:
            raise ParameterError(f"{POSITION_COLUMN} must increase (the vehicle moves forward): sample {bad + 2} "
                                 f"({float(front[bad + 1])!r} m) does not follow sample {bad + 1} "
                                 f"({float(front[bad])!r} m)")
        offsets = _vector("crossing axle_offsets", axle_offsets, "m")
        duration = float(time[-1] - time[0])
        if not duration > 0:
            raise ParameterError(f"crossing time must increase, got {float(time[0])!r} s to {float(time[-1])!r} s")
        speed = float(front[-1] - front[0]) / duration
        return cls(time=time, axle_position=front[:, None] - offsets[None, :], speed=speed, axle_offsets=offsets,
                   static_axle_loads=static_axle_loads, bridge_length=bridge_length, bridge=bridge)

    @classmethod
    def from_speed(cls, time, speed, entry_time, *, axle_offsets, static_axle_loads, bridge_length,
                   bridge=None) -> Crossing:
        """The crossing at a constant speed: :math:`x_i(t) = v (t - t_{entry}) - a_i`.

        Parameters
        ----------
        time : array_like, shape (n_time,)
            Sample times, s (the record's own clock).
        speed : float
            v, m/s.
        entry_time : float
            :math:`t_{entry}`, s on the record's clock: when the front axle
            reaches the left support.
        axle_offsets : array_like, shape (n_axles,)
            :math:`a_i`, m.
        static_axle_loads : array_like, shape (n_axles,)
            N.
        bridge_length : float
            m.
        bridge : vbitools.physics.bridge.BridgeModel, optional
            The bridge as modelled.

        Returns
        -------
        Crossing
        """

        time = _vector("crossing time", time, "s")
        v = check_positive("run.speed", speed, "m/s")
        entry = check_finite("run.entry_time", entry_time, "s")
        offsets = _vector("crossing axle_offsets", axle_offsets, "m")
        front = v * (time - entry)
        return cls(time=time, axle_position=front[:, None] - offsets[None, :], speed=v, axle_offsets=offsets,
                   static_axle_loads=static_axle_loads, bridge_length=bridge_length, bridge=bridge)

    @classmethod
    def from_simulation(cls, simulation, bridge=None, *, bridge_length: float | None = None) -> Crossing:
        """The crossing of a simulation: its own positions, speed, offsets, loads and bridge frequencies.

        Parameters
        ----------
        simulation : vbitools.simulation.coupled.SimulationResult
            A finished run.
        bridge : vbitools.physics.bridge.BridgeModel, optional
            The bridge it was simulated with; without it the span is taken
            from the positions where the wheels are on the deck (the contact
            point leaves the road profile there) and the reference
            frequencies are the simulation's ``bridge_frequencies``.
        bridge_length : float, optional
            The span, m, when no ``bridge`` is given (it must agree with
            ``bridge.length`` when both are).

        Returns
        -------
        Crossing
        """

        check_argument_type("simulation", simulation, SimulationResult, "a vbitools.simulation.coupled.SimulationResult")
        if bridge_length is None:
            length = float(bridge.length) if bridge is not None else _deck_length(simulation)
        else:
            length = check_positive("bridge_length", bridge_length, "m")
            if bridge is not None and abs(length - float(bridge.length)) > 1e-9 * length:
                raise MismatchError(f"bridge_length = {length!r} m contradicts the bridge's length "
                                    f"{float(bridge.length)!r} m; leave it out")
        return cls(time=simulation.time, axle_position=simulation.axle_position, speed=float(simulation.speed),
                   axle_offsets=simulation.axle_offsets, static_axle_loads=simulation.static_axle_loads,
                   bridge_length=length, bridge=bridge,
                   bridge_frequencies=np.asarray(simulation.bridge_frequencies, dtype=float))

    # --- derived quantities -------------------------------------------------------------------------
    @property
    def n_axles(self) -> int:
        """Number of axles."""
        return int(self.axle_offsets.size)

    @property
    def time_step(self) -> float:
        """Mean sampling interval, s."""
        return float((self.time[-1] - self.time[0]) / (self.time.size - 1))

    @property
    def entry_time(self) -> float:
        """Time at which the front axle reaches the left support, s (interpolated in the positions)."""
        return float(np.interp(0.0, self.axle_position[:, 0], self.time))

    def reference_frequencies(self, modes: int) -> np.ndarray:
        """The first ``modes`` reference natural frequencies of the bridge, Hz.

        From ``bridge_frequencies`` when it holds that many, else from the
        bridge model's finite-element eigenproblem.

        Parameters
        ----------
        modes : int
            Number of modes (>= 1).

        Raises
        ------
        vbitools.errors.ParameterError
            ``modes`` not a positive integer, or no source of reference
            frequencies.
        """
        if isinstance(modes, bool) or not isinstance(modes, (int, np.integer)) or modes < 1:
            raise ParameterError(f"modes must be a positive integer, got {modes!r}")
        stored = self.bridge_frequencies
        if stored is not None and (stored.size >= modes or self.bridge is None):
            return np.array(stored[:int(modes)])
        if self.bridge is None:
            raise ParameterError("the crossing has no bridge model and no bridge_frequencies (Hz): give the "
                                 "scenario's [bridge] or the reference frequencies")
        return np.asarray(self.bridge.natural_frequencies(int(modes)), dtype=float)

    def for_estimator(self):
        """The speed and axle offsets an estimator may use (:class:`vbitools.estimation.Crossing`)."""

        return EstimatorCrossing(speed=self.speed, axle_offsets=self.axle_offsets)

    def check_matches(self, time, *, source: str = "recording") -> None:
        """Refuse a crossing made for another record (other sample times).

        Parameters
        ----------
        time : array_like, shape (n_time,)
            The record's sample times, s.
        source : str
            The record, for the message.

        Raises
        ------
        vbitools.errors.MismatchError
        """
        time = np.asarray(time, dtype=float).reshape(-1)
        if time.size != self.time.size or not np.allclose(time, self.time, rtol=0.0,
                                                           atol=1e-6 * max(self.time_step, 1e-12)):
            raise MismatchError(f"{source}: the crossing was made for another record ({self.time.size} samples "
                                f"from {float(self.time[0]):.6g} s; the record has {time.size} from "
                                f"{float(time[0]) if time.size else float('nan'):.6g} s)")


def _deck_length(simulation) -> float:
    """The span a simulation's wheels were on: where the contact point leaves the road profile, m."""
    positions = np.asarray(simulation.axle_position, dtype=float)
    deflection = np.abs(np.asarray(simulation.contact_displacement, dtype=float)
                        - np.asarray(simulation.road_elevation, dtype=float))
    if deflection.shape != positions.shape or not np.all(np.isfinite(deflection)) or deflection.max() <= 0.0:
        raise ParameterError("the simulation does not show where its bridge is (no deflection under the wheels): "
                             "give the bridge (bridge=scenario.bridge_model())")
    seen = positions[deflection > 1e-9 * deflection.max()]
    return float(seen.max())


def crossing_for_recording(scenario, recording) -> Crossing:
    """The crossing of a recording, from its ``front_axle_position`` column or the scenario's run.

    A recording with a ``front_axle_position`` column (m from the bridge's
    left support) gives the positions (:meth:`Crossing.from_positions`);
    otherwise the scenario's ``run.speed`` (m/s) and ``run.entry_time``
    (s, on the recording's clock) give them (:meth:`Crossing.from_speed`).
    The axle offsets and static loads are the scenario vehicle's; the span
    and the reference frequencies are the scenario bridge's.

    Parameters
    ----------
    scenario : vbitools.pipeline.scenario.Scenario
        The scenario (its ``[vehicle]`` and ``[bridge]``; ``[run]`` unless
        the recording holds the positions); load a file or a built-in name
        with :func:`vbitools.pipeline.scenario.load_scenario`.
    recording : vbitools.sensing.recordings.Recording, str or Path
        The recording, or its file.

    Returns
    -------
    Crossing

    Raises
    ------
    vbitools.errors.ScenarioError
        No ``[bridge]``, or neither a position column nor ``run.speed`` and
        ``run.entry_time``.
    vbitools.errors.DataFileError
        A position column with missing samples or not increasing.
    vbitools.errors.MismatchError
        The record does not cover the crossing.
    """

    if not all(hasattr(scenario, name) for name in ("sections", "bridge_model", "vehicle_model")):
        raise ParameterError(f"scenario must be a vbitools.pipeline.scenario.Scenario (load_scenario gives one), "
                             f"got {type(scenario).__name__}")
    if not isinstance(recording, Recording):
        recording = read_recording(recording, name="--data")
    if "length" not in scenario.sections.get("bridge", {}):
        raise ScenarioError(f"scenario {scenario.name!r} has no [bridge] (bridge.length, m): the crossing of "
                            f"{recording.source} needs the bridge the vehicle crossed")
    bridge = scenario.bridge_model()
    vehicle = scenario.vehicle_model()
    common = dict(axle_offsets=vehicle.axle_offsets, static_axle_loads=vehicle.static_axle_loads,
                  bridge_length=float(bridge.length), bridge=bridge)
    if POSITION_COLUMN in recording.channels:
        front = np.asarray(recording.channels[POSITION_COLUMN], dtype=float)
        missing = np.flatnonzero(np.isnan(front))
        if missing.size:
            raise DataFileError(f"{recording.source}: column {POSITION_COLUMN!r} sample {missing[0] + 1} is missing; "
                                f"the front axle's position (m from the left support) is needed at every sample")
        try:
            return Crossing.from_positions(recording.time, front, **common)
        except MismatchError as error:
            raise MismatchError(f"{recording.source}: {error}") from None
        except ParameterError as error:
            raise DataFileError(f"{recording.source}: {error}") from None
    run = scenario.sections.get("run", {})
    absent = [f"run.{key}" for key in ("speed", "entry_time") if key not in run]
    if absent:
        raise ScenarioError(f"{recording.source} has no {POSITION_COLUMN!r} column (m from the bridge's left "
                            f"support), so the crossing needs the scenario's run.speed (m/s) and run.entry_time "
                            f"(s on the recording's clock, when the front axle reaches the left support); "
                            f"{' and '.join(absent)} {'is' if len(absent) == 1 else 'are'} missing")
    try:
        return Crossing.from_speed(recording.time, run["speed"], run["entry_time"], **common)
    except MismatchError as error:
        raise MismatchError(f"{recording.source}: {error}") from None
