"""Identification pipelines: the bridge frequencies of a scenario's simulated passes or of recordings.

Each pass is estimated by the estimation pipeline (:mod:`vbitools.pipeline.estimate`) and identified
by the moving-observer fit (:func:`vbitools.identification.moving_observer.identify_bridge_frequencies`);
the passes combine with :func:`vbitools.identification.moving_observer.combine_identifications`.
A recording's crossing comes from :func:`vbitools.sensing.crossing.crossing_for_recording`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from vbitools._validation import check_argument_type, check_positive
from vbitools.errors import MismatchError, ParameterError, ScenarioError, VbitoolsError
from vbitools.executors import SerialExecutor, TaskLost
from vbitools.identification.likelihood import identify_bridge_likelihood
from vbitools.identification.moving_observer import (
    BridgeIdentification,
    CombinedIdentification,
    check_simply_supported,
    combine_identifications,
    estimated_axle_forces,
    identify_bridge_frequencies,
)
from vbitools.modelling.contact_point import contact_point_model, discretize
from vbitools.pipeline.estimate import (
    _check_observable,
    _check_settings_finish,
    estimate_recording,
    recording_measurements,
    run_estimation,
)
from vbitools.pipeline.scenario import Scenario, load_scenario
from vbitools.progress import report
from vbitools.sensing.crossing import Crossing, crossing_for_recording
from vbitools.sensing.recordings import Recording, read_recording
from vbitools.sensing.sensors import SensorSpec, measure
from vbitools.simulation.coupled import simulate

__all__ = [
    "identify_scenario",
    "identify_recording",
    "identify_recordings",
    "check_recording",
    "scenario_passes",
    "identify_scenario_likelihood",
    "identify_recordings_likelihood",
    "IdentificationMethod",
    "IDENTIFICATION_METHODS",
    "DEFAULT_IDENTIFICATION_METHOD",
    "identification_method",
    "identification_method_names",
]


def identify_scenario(scenario, *, passes: int = 1, method: str | None = None, speeds=None, modes: int = 3,
                      progress=None) -> CombinedIdentification:
    """Run several passes of a scenario, identify the bridge frequencies of each and combine them.

    Pass k (k = 0, 1, ...) is the scenario with ``road.seed`` (a random
    road only) and ``sensors.seed`` increased by k, and with speed
    ``speeds[k % len(speeds)]`` if ``speeds`` is given; each is simulated,
    measured, estimated (:func:`vbitools.pipeline.estimate.run_estimation`) and
    identified (:func:`identify_bridge_frequencies`); the passes are
    combined by :func:`combine_identifications`.

    Parameters
    ----------
    scenario : vbitools.pipeline.scenario.Scenario or str
        Scenario object, built-in name or TOML path.
    passes : int
        Number of passes (>= 1).
    method : str, optional
        Registered estimator name; default the scenario's ``estimator.method``
        (another method runs with its own defaults,
        :meth:`vbitools.pipeline.scenario.Scenario.for_estimator`).
    speeds : sequence of float, optional
        Vehicle speeds of the passes, m/s, used in turn (default the scenario's).
    modes : int
        Number of bridge modes to identify.
    progress : callable, optional
        ``progress(fraction)`` after each pass (default: reported to the
        :mod:`vbitools.progress` listener as ``"identification passes"``).

    Returns
    -------
    CombinedIdentification
    """

    if isinstance(passes, bool) or not isinstance(passes, (int, np.integer)) or passes < 1:
        raise ParameterError(f"passes must be a positive integer, got {passes!r}")
    base = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    if method is not None:
        base = base.for_estimator(method)   # its own defaults and discretisation, the --set overrides kept
    n_axles = base.vehicle_model().n_axles
    if n_axles < 2:
        raise ParameterError("identifying bridge frequencies needs the residual of two axles; scenario "
                             f"{base.name!r} has a vehicle with {n_axles} axle(s)")
    check_simply_supported(base.bridge_model())     # before any simulation
    speed_list = None
    if speeds is not None:
        speed_list = [check_positive("speeds", value, "m/s") for value in np.ravel(speeds)]
        if not speed_list:
            raise ParameterError("speeds must hold at least one speed (m/s)")
    results = []
    for k in range(int(passes)):
        overrides = [f"sensors.seed={int(base['sensors'].get('seed', 0)) + k}"]
        if "seed" in base["road"]:
            overrides.append(f"road.seed={int(base['road']['seed']) + k}")
        if speed_list is not None:
            overrides.append(f"run.speed={speed_list[k % len(speed_list)]!r}")
        run = load_scenario(base.to_dict(), overrides)
        outcome = run_estimation(run, method=method, progress=lambda fraction: report("simulation", fraction))
        results.append(identify_bridge_frequencies(outcome, modes=modes))
        if progress is not None:
            progress((k + 1) / passes)
        else:   # a progress listener (vbitools.progress) hears the passes instead
            report("identification passes", (k + 1) / passes)
    return combine_identifications(results)


def _recording_scenario(scenario, method: str | None):
    """The scenario of a recording's identification (vehicle and bridge needed), checked before any work."""

    base = scenario if isinstance(scenario, Scenario) else load_scenario(scenario,
                                                                          required_sections=("vehicle", "bridge"))
    if "length" not in base.sections.get("bridge", {}):

        raise ScenarioError(f"scenario {base.name!r} has no [bridge] (bridge.length, m): identifying the bridge "
                            f"from a recording needs the bridge the vehicle crossed (its span, supports and "
                            f"reference frequencies)")
    if method is not None:
        base = base.for_estimator(method)
    n_axles = base.vehicle_model().n_axles
    if n_axles < 2:
        raise ParameterError("identifying bridge frequencies needs the residual of two axles; scenario "
                             f"{base.name!r} has a vehicle with {n_axles} axle(s)")
    check_simply_supported(base.bridge_model())
    return base


def check_recording(scenario, recording, *, crossing=None):
    """Read a recording and check it against a scenario before any estimation: channels, sampling, crossing.

    Parameters
    ----------
    scenario : vbitools.pipeline.scenario.Scenario
        The scenario (vehicle, sensors, bridge; run unless the recording
        holds the positions).
    recording : vbitools.sensing.recordings.Recording, str or Path
        The recording or its file.
    crossing : vbitools.sensing.crossing.Crossing, optional
        Its crossing (default :func:`vbitools.sensing.crossing.crossing_for_recording`).

    Returns
    -------
    tuple
        ``(recording, crossing)``.

    Raises
    ------
    vbitools.errors.DataFileError
        A channel of the scenario's sensors absent or empty, a bad file.
    vbitools.errors.MismatchError
        The record does not cover the crossing, or the crossing is another record's.
    vbitools.errors.ScenarioError
        Neither positions nor ``run.speed`` and ``run.entry_time``.
    """

    if not isinstance(recording, Recording):
        recording = read_recording(recording, name="--data")
    spec = SensorSpec.from_section(scenario["sensors"])
    recording.select(spec.names, what="the scenario's sensors.accelerations and sensors.elongations")
    if crossing is None:
        crossing = crossing_for_recording(scenario, recording)
    else:
        check_argument_type("crossing", crossing, Crossing, "a vbitools.sensing.crossing.Crossing")
        crossing.check_matches(recording.time, source=recording.source)
    vehicle = scenario.vehicle_model()
    if crossing.n_axles != vehicle.n_axles:
        raise MismatchError(f"{recording.source}: the crossing has {crossing.n_axles} axles, the scenario's vehicle "
                            f"{vehicle.n_axles}")
    # The fit needs the first mode and its moving-observer side band below the Nyquist frequency; the
    # estimate needs the vehicle's modes below it (a 'time' in ms instead of s shows here too).
    nyquist = 0.5 / recording.time_step
    first = float(crossing.reference_frequencies(1)[0]) + crossing.speed / (2 * crossing.bridge_length)
    if nyquist <= 1.25 * first:
        raise MismatchError(f"{recording.source}: sampled at {2 * nyquist:.4g} Hz (time step "
                            f"{recording.time_step:.6g} s), too coarse for the bridge's first mode "
                            f"({first:.3g} Hz with its moving-observer side band; at least {2.5 * first:.3g} Hz "
                            f"is needed): is 'time' in seconds?")
    return recording, crossing


def _check_estimable(scenario, method: str | None, time_steps) -> None:
    """Before any estimate: the sensors determine the inputs at each sampling interval, the settings can finish."""

    method = scenario["estimator"]["method"] if method is None else method
    scenario = scenario.for_estimator(method)
    _check_settings_finish(scenario, method)
    spec = SensorSpec.from_section(scenario["sensors"])
    vehicle = scenario.vehicle_model()
    model = contact_point_model(vehicle, accelerations=spec.accelerations, elongations=spec.elongations,
                                contact_mass=scenario["model"]["contact_mass"])
    for step in sorted(time_steps):
        system = discretize(model.continuous, step, method=scenario["model"]["discretization"])
        _check_observable(scenario, vehicle, spec, system, method)


def identify_recording(scenario, recording, *, crossing=None, method: str | None = None,
                       modes: int = 3) -> BridgeIdentification:
    """Identify the bridge frequencies from one recording of the on-board sensors.

    The recording is estimated (:func:`vbitools.pipeline.estimate.estimate_recording`,
    the scenario's vehicle, sensors, model and estimator), the axle forces
    follow from the estimate and the scenario's static axle loads
    (:func:`estimated_axle_forces`), and the residual is fitted over the
    crossing (:func:`identify_bridge_frequencies`) from the reference
    frequencies of the scenario's bridge.

    Parameters
    ----------
    scenario : vbitools.pipeline.scenario.Scenario or str
        Scenario object, built-in name or TOML path; it needs ``[vehicle]``
        and ``[bridge]``, and ``run.speed`` and ``run.entry_time`` (s on the
        recording's clock) unless the recording has a ``front_axle_position``
        column.
    recording : vbitools.sensing.recordings.Recording, str or Path
        The recording or its CSV/NPZ/MAT file (:func:`vbitools.sensing.recordings.read_recording`).
    crossing : vbitools.sensing.crossing.Crossing, optional
        Its crossing (default :func:`vbitools.sensing.crossing.crossing_for_recording`).
    method : str, optional
        Registered estimator name; default the scenario's ``estimator.method``.
    modes : int
        Number of bridge modes to identify.

    Returns
    -------
    BridgeIdentification
        ``nan`` for a mode not found (not detected above the noise, or not
        sound): a single noisy pass may find none.
    """
    base = _recording_scenario(scenario, method)
    recording, crossing = check_recording(base, recording, crossing=crossing)
    return _identify_checked(base, recording, crossing, method, modes)


def _identify_checked(scenario, recording, crossing, method, modes) -> BridgeIdentification:
    """Estimate and identify one recording already checked by :func:`check_recording`."""

    outcome = estimate_recording(scenario, recording, method=method, crossing=crossing)
    forces = estimated_axle_forces(outcome.model, outcome.result, crossing.static_axle_loads)
    return identify_bridge_frequencies(time=recording.time, estimate=outcome.result.input_estimate,
                                       crossing=crossing, axle_forces=forces, modes=modes)


def _identify_task(item):
    """One recording of :func:`identify_recordings` in a worker: ``(scenario dict, recording, crossing, method,
    modes)`` -> ``(BridgeIdentification or the user error, [(warning category, message)])``; the caller issues
    the warnings again."""
    import warnings


    data, recording, crossing, method, modes = item
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            scenario = load_scenario(data, required_sections=("vehicle", "bridge"))
            result = _identify_checked(scenario, recording, crossing, method, modes)
        except VbitoolsError as error:
            result = error
    return result, [(w.category, str(w.message)) for w in caught]


def identify_recordings(scenario, recordings, *, method: str | None = None, modes: int = 3, crossings=None,
                        executor=None) -> CombinedIdentification:
    """Identify the bridge frequencies from several recordings and combine them into one estimate with a spread.

    Every recording is checked against the scenario first (channels,
    sampling, crossing: :func:`check_recording`), then each is identified
    (:func:`identify_recording`) and the passes are combined by
    :func:`combine_identifications`, exactly as the simulated passes of
    :func:`identify_scenario`.

    Parameters
    ----------
    scenario : vbitools.pipeline.scenario.Scenario or str
        Scenario object, built-in name or TOML path (see :func:`identify_recording`).
    recordings : sequence of Recording, str or Path
        The recordings (one crossing each).
    method : str, optional
        Registered estimator name; default the scenario's ``estimator.method``.
    modes : int
        Number of bridge modes to identify.
    crossings : sequence of Crossing, optional
        One per recording (default from each recording and the scenario).
    executor : vbitools.executors.Executor, optional
        Where the recordings are estimated and fitted (default: this
        process, one after the other; a
        :class:`~vbitools.executors.ProcessExecutor` spreads them over
        worker processes).  Progress is reported to the
        :mod:`vbitools.progress` listener as ``"identification passes"``.

    Returns
    -------
    CombinedIdentification
    """

    base = _recording_scenario(scenario, method)
    recordings = list(recordings)
    if not recordings:
        raise ParameterError("identify_recordings needs at least one recording")
    if isinstance(modes, bool) or not isinstance(modes, (int, np.integer)) or modes < 1:
        raise ParameterError(f"modes must be a positive integer, got {modes!r}")
    if crossings is None:
        crossings = [None] * len(recordings)
    else:
        crossings = list(crossings)
        if len(crossings) != len(recordings):
            raise ParameterError(f"crossings must hold one crossing per recording ({len(recordings)}), "
                                 f"got {len(crossings)}")
    checked = [check_recording(base, recording, crossing=crossing)
               for recording, crossing in zip(recordings, crossings)]       # every file before any heavy work
    _check_estimable(base, method, {recording.time_step for recording, _ in checked})
    results: list = [None] * len(checked)
    if executor is None or isinstance(executor, SerialExecutor):
        for index, (recording, crossing) in enumerate(checked):
            results[index] = _identify_checked(base, recording, crossing, method, modes)
            report("identification passes", (index + 1) / len(checked))
    else:
        items = [(base.to_dict(), recording, crossing, method, modes) for recording, crossing in checked]
        import warnings

        for done, (index, answer) in enumerate(executor.imap_unordered(_identify_task, items), 1):
            if isinstance(answer, TaskLost):
                raise RuntimeError(f"{checked[index][0].source}: the worker lost the identification "
                                   f"({answer.message})")
            result, caught = answer
            for category, message in caught:
                warnings.warn(message, category, stacklevel=2)
            if isinstance(result, Exception):
                raise result
            results[index] = result
            report("identification passes", done / len(checked))
    return combine_identifications(results)


# ---------------------------------------------------------------------------
# The bridge-aware likelihood over a scenario's simulated passes
# ---------------------------------------------------------------------------


def scenario_passes(scenario, *, passes: int = 1, speeds=None, progress=None):
    """Simulate and measure the passes of a scenario (road and sensor seeds increased by one per pass).

    Parameters
    ----------
    scenario : vbitools.pipeline.scenario.Scenario or str
        Scenario object, built-in name or TOML path.
    passes : int
        Number of passes.
    speeds : sequence of float, optional
        Speeds of the passes, m/s, used in turn (default the scenario's).
    progress : callable, optional
        ``progress(fraction)`` after each pass.

    Returns
    -------
    list of dict
        One per pass, the keys :func:`identify_bridge_likelihood` reads, plus
        ``noise_std`` and ``channels``.
    """

    base = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    out = []
    for k in range(int(passes)):
        overrides = [f"sensors.seed={int(base['sensors'].get('seed', 0)) + k}"]
        if "seed" in base["road"]:
            overrides.append(f"road.seed={int(base['road']['seed']) + k}")
        if speeds is not None:
            speed_list = list(np.ravel(speeds))
            overrides.append(f"run.speed={float(speed_list[k % len(speed_list)])!r}")
        run = load_scenario(base.to_dict(), overrides)
        simulation = simulate(run.bridge_model(), run.vehicle_model(), run.road_profile(), run.run_settings())
        measured = measure(simulation, SensorSpec.from_section(run["sensors"]))
        out.append({"time": simulation.time, "measurements": measured.values, "axle_position": simulation.axle_position,
                    "speed": simulation.speed, "axle_offsets": simulation.axle_offsets,
                    "static_axle_loads": simulation.static_axle_loads, "bridge_length": float(run["bridge"]["length"]),
                    "noise_std": measured.noise_std, "channels": measured.names,
                    "bridge_frequencies": simulation.bridge_frequencies})
        if progress is not None:
            progress((k + 1) / passes)
    return out


def _scenario_shapes(bridge, count):
    """Sine shapes for a simply supported span, else the FE model's mass-normalised shapes (modal mass 1)."""

    try:
        check_simply_supported(bridge)
        return None, None
    except ParameterError:
        length = float(bridge.length)

        def make(n):
            def shape(x, derivative: int = 0):
                x = np.asarray(x, dtype=float)
                on = (x >= 0.0) & (x <= length)
                return np.where(on, bridge.mode_shape(np.clip(x, 0.0, length), n, derivative=derivative), 0.0)
            return shape
        return [make(n) for n in range(1, count + 1)], 1.0


def identify_scenario_likelihood(scenario, *, passes: int = 1, speeds=None, modes: int = 2, progress=None, **options):
    """Simulate ``passes`` passes of a scenario and identify the bridge jointly by :func:`identify_bridge_likelihood`.

    Parameters
    ----------
    scenario : vbitools.pipeline.scenario.Scenario or str
    passes : int
    speeds : sequence of float, optional
        m/s, used in turn.
    modes : int
    progress : callable, optional
    **options
        Passed to :func:`identify_bridge_likelihood`.

    Returns
    -------
    vbitools.identification.moving_observer.CombinedIdentification
    """

    if isinstance(passes, bool) or not isinstance(passes, (int, np.integer)) or passes < 1:
        raise ParameterError(f"passes must be a positive integer, got {passes!r}")
    base = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    vehicle = base.vehicle_model()
    if vehicle.n_axles < 1 or len(vehicle.dof_names) == 0:
        raise ParameterError(f"the likelihood identification needs a vehicle with DOFs; scenario {base.name!r} "
                             f"has {vehicle.name!r}")
    bridge = base.bridge_model()
    shapes, unit_mass = _scenario_shapes(bridge, int(modes))

    def tell(stage, scale, offset):
        return lambda fraction: (progress(offset + scale * fraction) if progress is not None
                                 else report(stage, fraction))

    runs = scenario_passes(base, passes=passes, speeds=speeds, progress=tell("simulation", 0.3, 0.0))
    return identify_bridge_likelihood(runs, vehicle_model=vehicle, channels=runs[0]["channels"],
                                      noise_std=np.mean([r["noise_std"] for r in runs], axis=0), modes=modes,
                                      reference_frequencies=bridge.natural_frequencies(int(modes)),
                                      mode_shapes=shapes, modal_mass=unit_mass,
                                      mass_per_length=float(bridge.mass_per_length),
                                      progress=tell("likelihood", 0.7, 0.3), **options)


def identify_recordings_likelihood(scenario, recordings, *, modes: int = 2, crossings=None, progress=None,
                                   **options):
    """Identify the bridge jointly from recordings by :func:`identify_bridge_likelihood` (no estimator runs).

    Every recording is checked against the scenario first (channels,
    sampling, crossing: :func:`check_recording`); the raw channels of all
    recordings then enter one likelihood, maximised over the modal
    frequencies and damping ratios. The measurement noise of each channel
    is the scenario's ``[sensors]`` noise (its fraction of the channel's RMS
    on the recording, or its absolute std or density), as the estimators
    take it for R.

    Parameters
    ----------
    scenario : vbitools.pipeline.scenario.Scenario or str
        Scenario object, built-in name or TOML path, with ``[vehicle]``,
        ``[sensors]`` and ``[bridge]`` (see :func:`identify_recording`).
    recordings : sequence of Recording, str or Path
        The recordings (one crossing each).
    modes : int
        Number of bridge modes searched, around the scenario bridge's
        frequencies.
    crossings : sequence of Crossing, optional
        One per recording (default from each recording and the scenario).
    progress : callable, optional
        ``progress(fraction)``; default the :mod:`vbitools.progress` listener.
    **options
        Passed to :func:`identify_bridge_likelihood`.

    Returns
    -------
    vbitools.identification.moving_observer.CombinedIdentification
    """

    base = _recording_scenario(scenario, None)
    recordings = list(recordings)
    if not recordings:
        raise ParameterError("identify_recordings_likelihood needs at least one recording")
    if isinstance(modes, bool) or not isinstance(modes, (int, np.integer)) or modes < 1:
        raise ParameterError(f"modes must be a positive integer, got {modes!r}")
    crossings = [None] * len(recordings) if crossings is None else list(crossings)
    if len(crossings) != len(recordings):
        raise ParameterError(f"crossings must hold one crossing per recording ({len(recordings)}), "
                             f"got {len(crossings)}")
    checked = [check_recording(base, recording, crossing=crossing)
               for recording, crossing in zip(recordings, crossings)]       # every file before any heavy work
    spec = SensorSpec.from_section(base["sensors"])
    measured = [recording_measurements(spec, recording) for recording, _ in checked]
    pairs = [(crossing, m.values) for m, (_, crossing) in zip(measured, checked)]
    bridge = base.bridge_model()
    shapes, unit_mass = _scenario_shapes(bridge, int(modes))
    tell = progress if progress is not None else (lambda fraction: report("likelihood", fraction))
    return identify_bridge_likelihood(pairs, vehicle_model=base.vehicle_model(), channels=spec.names,
                                      noise_std=np.mean([m.noise_std for m in measured], axis=0), modes=modes,
                                      reference_frequencies=bridge.natural_frequencies(int(modes)),
                                      bridge_length=float(bridge.length), mode_shapes=shapes,
                                      modal_mass=unit_mass, mass_per_length=float(bridge.mass_per_length),
                                      progress=tell, **options)


# ---------------------------------------------------------------------------
# Registry of identification methods
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class IdentificationMethod:
    """A registered identification method.

    Parameters
    ----------
    name : str
        Its ``vbitools identify --method`` name.
    run : callable
        ``run(scenario, *, passes, speeds, modes, estimator, progress) -> CombinedIdentification``.
    summary : str
        One line.
    """

    name: str
    run: Callable
    summary: str


def _moving_observer(scenario, *, passes, speeds, modes, estimator=None, progress=None):
    return identify_scenario(scenario, passes=passes, method=estimator, speeds=speeds, modes=modes,
                             progress=progress)


def _likelihood(scenario, *, passes, speeds, modes, estimator=None, progress=None):
    return identify_scenario_likelihood(scenario, passes=passes, speeds=speeds, modes=modes, progress=progress)


IDENTIFICATION_METHODS: dict[str, IdentificationMethod] = {
    "moving-observer": IdentificationMethod(
        "moving-observer", _moving_observer,
        "fit moving-observer modal responses to the estimated rear-minus-front residual, pass by pass"),
    "likelihood": IdentificationMethod(
        "likelihood", _likelihood,
        "maximise the Kalman likelihood of the raw measurements under a vehicle-bridge-road model, all passes"),
}

#: The method ``vbitools identify`` uses without ``--method``.
DEFAULT_IDENTIFICATION_METHOD = "moving-observer"


def identification_method_names() -> tuple[str, ...]:
    """Registered identification method names."""
    return tuple(IDENTIFICATION_METHODS)


def identification_method(name: str) -> IdentificationMethod:
    """The registered method ``name`` (a ParameterError naming the choices otherwise).

    Parameters
    ----------
    name : str
        A name of :data:`IDENTIFICATION_METHODS`.
    """
    if name not in IDENTIFICATION_METHODS:
        raise ParameterError(f"identification method {name!r} is not registered; choose one of "
                             f"{', '.join(IDENTIFICATION_METHODS)}")
    return IDENTIFICATION_METHODS[name]
