"""The estimation pipeline of a scenario: measure (simulate or read), model, estimate, score.

One pipeline runs over a :class:`MeasurementSource`: a simulation or a
recording gives the measured channels, the crossing
(:class:`vbitools.sensing.crossing.Crossing`, where it is known) and, for a
simulation only, the "actual" contact-point response.
:func:`prepare_estimation` builds the source and the discrete model,
:func:`solve_estimation` runs an estimator on it and scores the estimate
against the actual response where there is one; both return one outcome
type, :class:`EstimationOutcome`.  :func:`run_estimation` (a simulation,
in the order of the paper: §2 simulation → §3.2 model → §3.3 AKF → §4
comparison with the "actual" response) and :func:`estimate_recording` (a
recording) are the two entry points.

Measurement covariance
----------------------
``estimator.measurement_variance = "noise"`` sets
:math:`\\mathbf Q_y = \\operatorname{diag}(\\max(\\sigma_j^2, (\\rho\\,
\\mathrm{RMS}_j)^2))` with the sensor noise :math:`\\sigma_j` of each channel
and a floor :math:`\\rho = 10^{-4}` of the channel RMS
(:data:`NOISE_FLOOR`), which keeps :math:`\\mathbf Q_y` positive definite
for noise-free simulations. A number sets :math:`\\mathbf Q_y = q\\mathbf I`.
"""

from __future__ import annotations

import os
import time as _time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vbitools._io import atomic_paths, check_output_path, load_arrays, write_arrays, write_csv, write_json
from vbitools._validation import check_argument_type, check_positive
from vbitools.errors import DataFileError, DivergenceError, MismatchError, ParameterError, VbitoolsError
from vbitools.estimation import Crossing as EstimatorCrossing, Crossing, estimate
from vbitools.estimation.quality import warn_if_noise_contradicts, warn_if_poor_estimate
from vbitools.modelling.contact_point import discrete_model
from vbitools.pipeline.preflight import check_observable, check_settings_finish
from vbitools.pipeline.scenario import Scenario, load_scenario
from vbitools.sensing.crossing import POSITION_COLUMN, Crossing as BridgeCrossing, crossing_for_recording
from vbitools.sensing.recordings import (
    ImplausibleRecordingWarning,
    Recording,
    check_plausibility,
    read_recording,
    sampling_interval,
)
from vbitools.sensing.sensors import Measurements, SensorSpec, channel_rms, measure
from vbitools.signals.analysis import correlation, relative_rms_error, residual_metrics, residual_response
from vbitools.simulation.coupled import SimulationResult, simulate

__all__ = ["MeasurementSource", "EstimationProblem", "EstimationOutcome", "RecordingOutcome", "prepare_estimation",
           "solve_estimation",
           "run_estimation", "estimate_recording", "recording_measurements", "check_simulation_matches", "estimator_settings",
           "measurement_covariance", "estimate_columns", "save_estimate", "NOISE_FLOOR", "ERROR_START",
           "MATCH_TOLERANCE", "CONTACT_TOLERANCE", "ESTIMATE_SUFFIXES"]

#: Floor of the measurement standard deviation, as a fraction of the channel RMS.
NOISE_FLOOR = 1e-4
#: Errors are scored after this many seconds (the filter's start-up transient).
ERROR_START = 1.0
#: Relative tolerance of :func:`check_simulation_matches` (equation residuals, loads, frequencies).
MATCH_TOLERANCE = 1e-6
#: Largest relative difference between a simulation file's contact_acceleration and the derivative of its
#: contact_velocity (5 times the largest the simulator's own records show).
CONTACT_TOLERANCE = 0.01
#: Suffixes of ``vbitools estimate --out``: NPZ, MATLAB 5, CSV.
ESTIMATE_SUFFIXES = (".npz", ".mat", ".csv")



@dataclass(frozen=True)
class EstimationOutcome:
    """Everything one estimation run produced.

    Attributes
    ----------
    scenario : vbitools.pipeline.scenario.Scenario
        The scenario that was run.
    simulation : vbitools.simulation.coupled.SimulationResult or None
        The "actual" responses; None for a recording (nothing to score against).
    measurements : vbitools.sensing.sensors.Measurements
        The measured channels.
    model : vbitools.modelling.contact_point.ContactPointModel
        The contact-point model (continuous).
    system : control.StateSpace
        The discretised model the estimator used.
    result : vbitools.estimation.EstimationResult
        The estimate.
    metrics : dict
        JSON-friendly metrics (see :func:`run_estimation`; for a recording
        :func:`estimate_recording`: no error metrics).
    source : MeasurementSource, optional
        What was estimated from (its recording and crossing).
    """

    scenario: object
    simulation: object
    measurements: object
    model: object
    system: object
    result: object
    metrics: dict = field(default_factory=dict)
    source: object = field(default=None, repr=False)

    @property
    def recording(self):
        """The recording estimated from (:class:`vbitools.sensing.recordings.Recording`), or None for a simulation."""
        return None if self.source is None else self.source.recording

    @property
    def crossing(self):
        """The crossing (:class:`vbitools.sensing.crossing.Crossing`), or None where it is not known."""
        return None if self.source is None else self.source.crossing

    @property
    def time(self) -> np.ndarray:
        """Sample times of the estimate, s."""
        return self.simulation.time if self.simulation is not None else self.measurements.time

    @property
    def scored(self) -> bool:
        """True when an "actual" response exists and the metrics hold the errors against it."""
        return self.simulation is not None

    def arrays(self) -> dict[str, np.ndarray]:
        """The arrays of ``vbitools estimate --out`` (SI units, axle 0 = front)."""
        if not self.scored:
            return {
                "time": self.time,
                "contact_acceleration_estimate": self.result.input_estimate,
                "contact_acceleration_std": self.result.input_std,
                "measurements": self.measurements.values,
                "measurement_names": np.array(self.measurements.names),
            }
        return {
            "time": self.simulation.time,
            "contact_acceleration": self.simulation.contact_acceleration,
            "contact_acceleration_estimate": self.result.input_estimate,
            "contact_acceleration_std": self.result.input_std,
            "measurements": self.measurements.values,
            "measurement_names": np.array(self.measurements.names),
            "axle_position": self.simulation.axle_position,
        }

    def save(self, path: str | os.PathLike, *, metrics_path: str | os.PathLike | None = None) -> Path:
        """Write the arrays (NPZ, or MAT by suffix) and optionally the metrics JSON, atomically.

        Parameters
        ----------
        path : str or Path
            Output file: ``.npz``, ``.mat`` (MATLAB 5) or ``.csv`` (the
            columns of :meth:`columns`).
        metrics_path : str or Path, optional
            JSON file for :attr:`metrics`.
        """
        return save_estimate(path, arrays=self.arrays(), columns=self.columns(), metrics=self.metrics,
                             metrics_path=metrics_path)

    def columns(self) -> dict[str, np.ndarray]:
        """The CSV columns of ``--out FILE.csv``: see :func:`estimate_columns`."""
        return estimate_columns(self.time, self.result.input_estimate, self.result.input_std)

    def summary_line(self, out: str | os.PathLike = "") -> str:
        """One line: scenario, method, per-wheel relative RMS error (a recording: samples, missing share and
        RMS estimate per wheel), run time.

        Parameters
        ----------
        out : str or Path
            Output file named at the end of the line (optional).
        """
        if not self.scored:
            missing = 100 * max(self.metrics["missing_fraction"].values())
            rms = ", ".join(f"{value:.4g}" for value in self.metrics["rms_estimate"])
            target = f" -> {out}" if out else ""
            return (f"{self.scenario.name}: {self.result.method} on {self.time.size} recorded samples at "
                    f"{1e3 * self.recording.time_step:g} ms ({missing:.2g} % missing at most), RMS contact-point "
                    f"acceleration per wheel {rms} m/s^2, estimation {self.result.run_time:.2f} s{target}")
        errors = ", ".join(f"{100 * e:.2f} %" for e in self.metrics["relative_rms_error"])
        target = f" -> {out}" if out else ""
        return (f"{self.scenario.name}: {self.result.method}, {self.simulation.time.size} samples, "
                f"relative RMS error per wheel {errors}, estimation {self.result.run_time:.2f} s{target}")


def measurement_covariance(measurements, variance="noise", *, floor: float = NOISE_FLOOR) -> np.ndarray:
    """Q_y for ``estimator.measurement_variance`` ("noise" or a number), (output unit)².

    Parameters
    ----------
    measurements : vbitools.sensing.sensors.Measurements
        Measured channels with their ``noise_std``.
    variance : "noise" or float
        ``"noise"``: diag(max(σ_j², (floor·RMS_j)²)); a number q > 0: q·I.
    floor : float
        Relative floor of the standard deviation (-).
    """

    n = len(measurements.names)
    if isinstance(variance, str):
        if variance != "noise":
            raise ParameterError(f"estimator.measurement_variance must be a number or 'noise', got {variance!r}")
        rms = np.sqrt(np.nanmean(measurements.values ** 2, axis=0))
        std = np.maximum(measurements.noise_std, floor * rms)
        if np.any(std <= 0):
            bad = [name for name, s in zip(measurements.names, std) if s <= 0]
            raise ParameterError(f"measurement channel(s) {', '.join(bad)} are identically zero: cannot set Q_y")
        return np.diag(std ** 2)
    return check_positive("estimator.measurement_variance", variance, "(output unit)^2") * np.eye(n)


@dataclass(frozen=True)
class MeasurementSource:
    """What an estimation runs on: measured channels, the crossing where known, the actual response where any.

    Attributes
    ----------
    measurements : vbitools.sensing.sensors.Measurements
        The measured channels, in the scenario's sensor order.
    actual : vbitools.simulation.coupled.SimulationResult or None
        The "actual" responses (a simulation); None for a recording.
    crossing : vbitools.sensing.crossing.Crossing or None
        Where each axle is at every sample; None when the source does not
        say (a recording without a position column whose scenario has no
        ``[bridge]``, ``run.speed`` or ``run.entry_time``).
    recording : vbitools.sensing.recordings.Recording or None
        The recording read; None for a simulation.
    speed : float or None
        The vehicle speed, m/s, where known (the crossing's, else a
        recording scenario's ``run.speed``).
    """

    measurements: object
    actual: object = None
    crossing: object = None
    recording: object = None
    speed: float | None = None

    @property
    def time(self) -> np.ndarray:
        """Sample times, s."""
        return self.measurements.time

    def estimator_crossing(self, axle_offsets):
        """The speed and axle offsets for the estimators (:class:`vbitools.estimation.Crossing`), or None.

        Parameters
        ----------
        axle_offsets : array_like
            The vehicle's axle offsets, m (used when there is no crossing).
        """

        if self.actual is not None:
            return EstimatorCrossing(speed=float(self.actual.speed), axle_offsets=np.asarray(self.actual.axle_offsets))
        if self.crossing is not None:
            return self.crossing.for_estimator()
        if self.speed is not None:
            return EstimatorCrossing(speed=float(self.speed), axle_offsets=np.asarray(axle_offsets, dtype=float))
        return None


@dataclass(frozen=True)
class EstimationProblem:
    """The measured record of a scenario and the discrete model, ready for any estimator.

    Attributes
    ----------
    scenario : vbitools.pipeline.scenario.Scenario
        The scenario.
    simulation : vbitools.simulation.coupled.SimulationResult or None
        The "actual" responses; None for a recording.
    measurements : vbitools.sensing.sensors.Measurements
        The measured channels.
    model : vbitools.modelling.contact_point.ContactPointModel
        The contact-point model (continuous).
    system : control.StateSpace
        The discretised model.
    crossing : vbitools.estimation.Crossing or None
        Speed and axle offsets (for estimators that use them); None for a
        recording whose speed is not known.
    timings : dict
        Wall-clock time of each stage so far, s.
    discretization : str
        How ``system`` was discretised (``model.discretization``); an
        estimator that needs another gets its own in :func:`solve_estimation`.
    observability : vbitools.modelling.contact_point.ObservabilityReport, optional
        The check of :func:`vbitools.pipeline.preflight.check_observable` (None: not
        yet made; :func:`solve_estimation` then makes it).
    source : MeasurementSource, optional
        The source (its recording and full crossing); None for a problem
        built by hand from a simulation.
    """

    scenario: object
    simulation: object
    measurements: object
    model: object
    system: object
    crossing: object
    timings: dict = field(default_factory=dict)
    discretization: str = ""
    observability: object = None
    source: object = None

    @property
    def time(self) -> np.ndarray:
        """Sample times, s."""
        return self.simulation.time if self.simulation is not None else self.measurements.time


def prepare_estimation(scenario, *, simulation=None, recording=None, crossing=None, progress=None,
                       method: str | None = None) -> EstimationProblem:
    """Simulate (or load, or read a recording), measure and build the discrete contact-point model of a scenario.

    Parameters
    ----------
    scenario : vbitools.pipeline.scenario.Scenario or str
        Scenario object, built-in name or TOML path.
    simulation : SimulationResult, str or Path, optional
        A finished simulation (or a ``vbitools simulate`` file) to use
        instead of simulating; its vehicle must match the scenario's.
    recording : vbitools.sensing.recordings.Recording, str or Path, optional
        A recording of the on-board sensors to estimate from instead of a
        simulation (see :func:`estimate_recording`).
    crossing : vbitools.sensing.crossing.Crossing, optional
        The recording's crossing (default
        :func:`vbitools.sensing.crossing.crossing_for_recording` where the
        recording and scenario give it).
    progress : callable, optional
        ``progress(fraction)`` for the simulation.
    method : str, optional
        The estimator that will run (default the scenario's
        ``estimator.method``), whose settings are checked before the
        simulation (:func:`vbitools.pipeline.preflight.check_settings_finish`).

    Returns
    -------
    EstimationProblem

    Raises
    ------
    vbitools.errors.ObservabilityError
        Before the simulation, when the scenario's sensors cannot determine
        the contact-point accelerations (:func:`vbitools.pipeline.preflight.check_observable`).
    vbitools.errors.ParameterError
        Before the simulation, for settings that cannot finish (the limit named).
    """

    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario, required_sections=("vehicle",) if recording is not None else
                                 ("bridge", "vehicle", "road", "run"))
    if recording is not None:
        if simulation is not None:
            raise ParameterError("give a simulation or a recording to estimate from, not both")
        return _prepare_recording(scenario, recording, crossing=crossing, method=method)
    timings: dict[str, float] = {}
    vehicle = scenario.vehicle_model()
    spec = SensorSpec.from_section(scenario["sensors"])

    start = _time.perf_counter()
    sensors = {"accelerations": spec.accelerations, "elongations": spec.elongations,
               "contact_mass": scenario["model"]["contact_mass"], "discretization": scenario["model"]["discretization"]}
    model = report = None
    if simulation is None:          # the sensors are checked before the simulation, at its sampling interval
        model, system = discrete_model(vehicle, float(scenario["run"]["time_step"]), **sensors)
        report = _check_observable(scenario, vehicle, spec, system)
    timings["model"] = _time.perf_counter() - start
    _check_settings_finish(scenario, method)

    start = _time.perf_counter()
    if simulation is None:
        simulation = simulate(scenario.bridge_model(), vehicle, scenario.road_profile(),
                              scenario.run_settings(), progress=progress)
        timings["simulation"] = _time.perf_counter() - start
    else:
        source = "simulation"
        if not isinstance(simulation, SimulationResult):
            source = f"--simulation {os.fspath(simulation)!r}"
            simulation = _load_simulation(simulation, source)
            timings["load_simulation"] = _time.perf_counter() - start
        check_simulation_matches(simulation, scenario, source=source)
        _warn_if_run_differs(simulation, scenario, source)

    measurements = measure(simulation, spec)

    start = _time.perf_counter()
    dt = float(simulation.time[1] - simulation.time[0])
    if report is None or not np.isclose(dt, float(system.dt), rtol=1e-9, atol=0.0):
        model, system = discrete_model(vehicle, dt, model=model, **sensors)
        report = _check_observable(scenario, vehicle, spec, system)
    timings["model"] += _time.perf_counter() - start
    if tuple(system.output_labels) != measurements.names:
        raise MismatchError(f"model outputs {system.output_labels} do not match measured channels {measurements.names}")
    crossing = Crossing(speed=float(simulation.speed), axle_offsets=np.asarray(simulation.axle_offsets))
    source = MeasurementSource(measurements=measurements, actual=simulation, crossing=_simulation_crossing(
        simulation, scenario), speed=float(simulation.speed))
    return EstimationProblem(scenario=scenario, simulation=simulation, measurements=measurements, model=model,
                             system=system, crossing=crossing, timings=timings,
                             discretization=scenario["model"]["discretization"], observability=report,
                             source=source)


def _simulation_crossing(simulation, scenario):
    """The crossing of a simulation on the scenario's bridge (None when the record does not cover it)."""

    try:
        return BridgeCrossing.from_simulation(simulation, bridge_length=float(scenario["bridge"]["length"]))
    except (VbitoolsError, KeyError):
        return None


def recording_measurements(spec: SensorSpec, recording: Recording, values=None) -> Measurements:
    """A recording's channels of ``spec`` with the noise std that ``spec`` gives each, as the estimators take it for R.

    Parameters
    ----------
    spec : vbitools.sensing.sensors.SensorSpec
        The scenario's sensors: the channels and their noise (a fraction of
        the channel's RMS on the recording, or absolute).
    recording : vbitools.sensing.recordings.Recording
        The recording.
    values : ndarray, shape (n, n_channels), optional
        The channels already selected from the recording, in ``spec.names``
        order.

    Returns
    -------
    vbitools.sensing.sensors.Measurements
    """

    if values is None:
        values = recording.select(spec.names, what="the scenario's sensors.accelerations and sensors.elongations")
    step = float(np.median(np.diff(recording.time))) if recording.time.size > 1 else 1.0
    return Measurements(time=recording.time, values=values, names=spec.names,
                        noise_std=spec.noise_std(channel_rms(values), step))


def _prepare_recording(scenario, recording, *, crossing=None, method: str | None = None) -> EstimationProblem:
    """The :class:`EstimationProblem` of a recording (see :func:`estimate_recording`)."""
    import warnings


    if not isinstance(recording, Recording):
        recording = read_recording(recording, name="--data")
    method = scenario["estimator"]["method"] if method is None else method
    scenario = scenario.for_estimator(method)   # its own settings and discretisation
    timings: dict[str, float] = {}
    spec = SensorSpec.from_section(scenario["sensors"])
    values = recording.select(spec.names, what="the scenario's sensors.accelerations and sensors.elongations")
    unused = [name for name in recording.names if name not in spec.names and name != POSITION_COLUMN]
    if unused:
        warnings.warn(f"{recording.source}: column(s) {', '.join(unused)} not used (not in the scenario's "
                      f"[sensors]: {', '.join(spec.names)})", stacklevel=3)
    measurements = recording_measurements(spec, recording, values)

    start = _time.perf_counter()
    vehicle = scenario.vehicle_model()
    model, system = discrete_model(vehicle, recording.time_step, accelerations=spec.accelerations,
                                   elongations=spec.elongations, contact_mass=scenario["model"]["contact_mass"],
                                   discretization=scenario["model"]["discretization"])
    report = _check_observable(scenario, vehicle, spec, system, method)      # before any tuning or estimation
    timings["model"] = _time.perf_counter() - start
    # gravity, mm for m, g for m/s^2: the likely unit mistake
    plausibility = check_plausibility(values, spec.names, time_step=recording.time_step, vehicle=vehicle,
                                      accelerations=spec.accelerations, elongations=spec.elongations,
                                      source=recording.source, warn=False)
    for message in plausibility.messages:
        warnings.warn(message, ImplausibleRecordingWarning, stacklevel=3)
    highest = float(np.max(np.abs(np.linalg.eigvals(np.asarray(model.continuous.A))), initial=0.0)) / (2 * np.pi)
    nyquist = 0.5 / recording.time_step
    if nyquist < highest:
        warnings.warn(f"{recording.source}: sampled at {2 * nyquist:.4g} Hz, below twice the vehicle model's highest "
                      f"natural frequency ({highest:.3g} Hz): the estimate will be poor (is 'time' in seconds?)",
                      stacklevel=3)
    # The crossing where the recording and the scenario give it; an estimator that needs only the speed
    # gets the scenario's run.speed without it. (Identification asks for the crossing itself and says
    # what is missing: vbitools.pipeline.identify.identify_recording.)
    speed = None
    if crossing is not None:

        check_argument_type("crossing", crossing, BridgeCrossing, "a vbitools.sensing.crossing.Crossing or None")
        crossing.check_matches(recording.time, source=recording.source)
    else:
        try:
            crossing = crossing_for_recording(scenario, recording)
        except VbitoolsError:
            crossing = None
    if crossing is not None:
        speed = crossing.speed
    elif isinstance(scenario.sections.get("run", {}).get("speed"), (int, float)):
        speed = float(scenario.sections["run"]["speed"])
    source = MeasurementSource(measurements=measurements, actual=None, crossing=crossing, recording=recording,
                               speed=speed)
    return EstimationProblem(scenario=scenario, simulation=None, measurements=measurements, model=model,
                             system=system, crossing=source.estimator_crossing(vehicle.axle_offsets),
                             timings=timings, discretization=scenario["model"]["discretization"],
                             observability=report, source=source)


def _check_settings_finish(scenario, method: str | None, settings=None) -> None:
    """:func:`vbitools.pipeline.preflight.check_settings_finish` for the estimator settings of a scenario."""

    method = scenario["estimator"]["method"] if method is None else method
    check_settings_finish(method, estimator_settings(scenario, method) if settings is None else settings)


def _check_finite(result, method: str, time) -> None:
    """Refuse an estimate that overflowed (the floating-point warnings are not shown by the command line)."""

    finite = np.isfinite(result.input_estimate)
    if not np.all(finite):
        row = int(np.argmin(np.all(finite, axis=1)))
        raise DivergenceError(f"estimator {method!r} diverged: its estimate is not finite from t = {float(time[row]):.4g} s "
                              f"(sample {row}); lower estimator.input_variance, raise estimator.state_variance, or "
                              f"choose another estimator or discretisation")


def _check_observable(scenario, vehicle, spec, system, method: str | None = None):
    """:func:`vbitools.pipeline.preflight.check_observable` for the sensors of a scenario."""

    return check_observable(system, vehicle=vehicle, accelerations=spec.accelerations, elongations=spec.elongations,
                            contact_mass=scenario["model"]["contact_mass"],
                            method=scenario["model"]["discretization"], estimator=method)


def estimator_settings(scenario, method: str) -> dict:
    """The ``[estimator]`` settings with which estimator ``method`` runs on a scenario.

    The scenario's own method gets its ``[estimator]`` section; another
    method (``--estimator``, ``vbitools compare``, a study's estimators)
    gets its own documented defaults with the scenario's ``--set
    estimator.KEY`` overrides on top (:meth:`vbitools.pipeline.scenario.Scenario.for_estimator`).

    Parameters
    ----------
    scenario : vbitools.pipeline.scenario.Scenario
        The scenario.
    method : str
        Registered estimator name.

    Returns
    -------
    dict
        Settings without ``method``; ``measurement_variance = "noise"`` is
        left for :func:`solve_estimation` to resolve.
    """
    section = scenario.for_estimator(method)["estimator"]
    return {key: value for key, value in section.items() if key != "method"}


def solve_estimation(problem: EstimationProblem, method: str | None = None) -> EstimationOutcome:
    """Run one registered estimator on a prepared problem and score it against the "actual" response, if any.

    Parameters
    ----------
    problem : EstimationProblem
        From :func:`prepare_estimation` (a simulation or a recording).
    method : str, optional
        Registered estimator name; default the scenario's ``estimator.method``.

    Returns
    -------
    EstimationOutcome
        See :func:`run_estimation` for the metrics of a simulation and
        :func:`estimate_recording` for those of a recording (no errors:
        nothing to score against).
    """

    simulation, measurements = problem.simulation, problem.measurements
    time = problem.time
    method = problem.scenario["estimator"]["method"] if method is None else method
    scenario = problem.scenario.for_estimator(method)   # its own settings and discretisation
    system = problem.system
    discretization = scenario["model"]["discretization"]
    checked = problem.observability is not None
    if discretization != (problem.discretization or problem.scenario["model"]["discretization"]):

        step = float(time[1] - time[0]) if simulation is not None else problem.source.recording.time_step
        _, system = discrete_model(None, step, model=problem.model, discretization=discretization)
        checked = False
    if not checked:      # a problem built by hand, or another discretisation: checked before any tuning

        _check_observable(scenario, scenario.vehicle_model(), SensorSpec.from_section(scenario["sensors"]),
                          system, method)
    settings = estimator_settings(scenario, method)
    _check_settings_finish(scenario, method, settings)
    if "measurement_variance" in settings:
        settings["measurement_variance"] = measurement_covariance(measurements, settings["measurement_variance"])
    result = estimate(system, measurements.values, method=method, time=time, crossing=problem.crossing, **settings)
    _check_finite(result, method, time)

    # noise-dominated or undetermined estimate; declared noise that the innovations contradict
    quality = warn_if_poor_estimate(result, measurements.values, skip_time=ERROR_START, stacklevel=2)
    consistency = warn_if_noise_contradicts(result, system, measurements.values, skip_time=ERROR_START,
                                            stacklevel=2)
    timings = {**problem.timings, "estimation": result.run_time}
    source = problem.source
    if simulation is None:                  # a recording: nothing to score against
        metrics = _recording_metrics(scenario, method, source.recording, measurements, problem.model, result,
                                     timings, quality, consistency)
        return EstimationOutcome(scenario=scenario, simulation=None, measurements=measurements, model=problem.model,
                                 system=system, result=result, metrics=metrics, source=source)

    actual = simulation.contact_acceleration
    window = simulation.time >= simulation.time[0] + ERROR_START
    metrics = {
        "scenario": scenario.name,
        "method": method,
        "discretization": discretization,
        "samples": int(simulation.time.size),
        "time_step": float(simulation.time[1] - simulation.time[0]),
        "error_window_start": float(simulation.time[0] + ERROR_START),
        "wheels": list(problem.model.continuous.input_labels),
        "relative_rms_error": _floats(relative_rms_error(result.input_estimate[window], actual[window])),
        "correlation": _floats(correlation(result.input_estimate[window], actual[window])),
        "rms_actual": _floats(np.sqrt(np.mean(actual[window] ** 2, axis=0))),
        "state_variance": _floats(np.diag(result.state_variance)),
        "input_variance": _floats(np.diag(result.input_variance)),
        "measurement_variance": _floats(np.diag(result.measurement_variance)),
        "measurement_names": list(measurements.names),
        "noise": float(scenario["sensors"].get("noise", 0.0)),
        "log_likelihood": float(result.log_likelihood),
        "run_time": timings,
        "bridge_frequencies": _floats(simulation.bridge_frequencies),
        "estimate_quality": quality.to_dict(),
        "noise_consistency": None if consistency is None else consistency.to_dict(),
        **_estimator_record(result),
    }
    if actual.shape[1] >= 2:
        metrics["residual"] = residual_comparison(simulation, result.input_estimate,
                                                  bridge_length=scenario["bridge"]["length"])
    if source is None:
        source = MeasurementSource(measurements=measurements, actual=simulation, speed=float(simulation.speed),
                                   crossing=_simulation_crossing(simulation, scenario))
    return EstimationOutcome(scenario=scenario, simulation=simulation, measurements=measurements,
                             model=problem.model, system=system, result=result, metrics=metrics, source=source)


def _recording_metrics(scenario, method, recording, measurements, model, result, timings, quality,
                       consistency) -> dict:
    """The metrics of an estimate from a recording: the run, no errors (see :func:`estimate_recording`)."""

    spec = SensorSpec.from_section(scenario["sensors"])
    estimate_values, std = result.input_estimate, result.input_std
    return {
        "scenario": scenario.name,
        "method": method,
        "discretization": scenario["model"]["discretization"],
        "data": recording.source,
        "samples": int(recording.time.size),
        "time_step": recording.time_step,
        "start_time": float(recording.time[0]),
        "wheels": list(model.continuous.input_labels),
        "measurement_names": list(measurements.names),
        "missing_fraction": {name: recording.missing_fraction(name) for name in spec.names},
        "rms_estimate": _floats(np.sqrt(np.mean(estimate_values ** 2, axis=0))),
        "mean_estimate_std": _floats(np.mean(std, axis=0)),
        "state_variance": _floats(np.diag(result.state_variance)),
        "input_variance": _floats(np.diag(result.input_variance)),
        "measurement_variance": _floats(np.diag(result.measurement_variance)),
        "noise": float(spec.noise),
        "log_likelihood": float(result.log_likelihood),
        "run_time": timings,
        "estimate_quality": quality.to_dict(),
        "noise_consistency": None if consistency is None else consistency.to_dict(),
        **_estimator_record(result),
    }


def _estimator_record(result) -> dict:
    """What the estimator reports of its own run, for the metrics: ``{"mhe": ...}`` (solver, bounds, windows
    with an active bound) for the moving-horizon estimator, else nothing."""
    record = result.details.get("mhe")
    return {"mhe": record.to_dict()} if record is not None and hasattr(record, "to_dict") else {}


def run_estimation(scenario, *, method: str | None = None, simulation=None, progress=None) -> EstimationOutcome:
    """Simulate (or load), measure, build the model and estimate the contact-point acceleration.

    :func:`prepare_estimation` followed by :func:`solve_estimation`.

    Parameters
    ----------
    scenario : vbitools.pipeline.scenario.Scenario or str
        Scenario object, built-in name or TOML path.
    method : str, optional
        Registered estimator name (``vbitools.estimation.estimator_names()``);
        overrides ``[estimator].method``: another method than the scenario's
        runs with its own documented defaults and discretisation
        (:meth:`vbitools.pipeline.scenario.Scenario.for_estimator`).
    simulation : SimulationResult, str or Path, optional
        A finished simulation (or a ``vbitools simulate`` file) to use
        instead of simulating; its vehicle must match the scenario's.
    progress : callable, optional
        ``progress(fraction)`` for the simulation.

    Returns
    -------
    EstimationOutcome
        ``metrics`` holds ``relative_rms_error`` and ``correlation`` per
        wheel (front first) after :data:`ERROR_START` s, the covariances used
        (``state_variance``, ``input_variance``, ``measurement_variance``
        diagonals), the ``log_likelihood``, ``run_time`` per stage (s) and,
        for vehicles with two or more axles, ``residual`` metrics (rear minus
        front wheel, low-passed at 45 Hz, while both axles are on the
        bridge).
    """
    problem = prepare_estimation(scenario, simulation=simulation, progress=progress, method=method)
    return solve_estimation(problem, method)


def estimate_recording(scenario, recording, *, method: str | None = None, crossing=None) -> EstimationOutcome:
    """Estimate the contact-point accelerations from a recording of the on-board sensors.

    The scenario supplies the vehicle model (``[vehicle]``), the measured
    channels and their noise level (``[sensors]``), the model settings
    (``[model]``) and the estimator (``[estimator]``); its road is not used,
    and its bridge and run only for the crossing (below).  The model is
    discretised at the recording's sampling
    interval (paper Section 3.2, Eqs. 28-29) and the augmented Kalman filter
    or smoother (Section 3.3) runs over the recorded channels; missing
    samples (NaN) are left out of the measurement update.

    ``sensors.noise`` is read as the sensors' noise standard deviation as a
    fraction of each channel's RMS (nothing is added to recorded data); with
    ``estimator.measurement_variance = "noise"`` it sets
    :math:`\\mathbf Q_y` as in :func:`measurement_covariance`.

    The crossing (:class:`vbitools.sensing.crossing.Crossing`) is the one given, or
    :func:`vbitools.sensing.crossing.crossing_for_recording` where the recording (a
    ``front_axle_position`` column) or the scenario (``[bridge]``,
    ``run.speed`` and ``run.entry_time``) gives it; estimators that use the
    speed and the axle offsets (``residual``) get them from it, or from
    ``run.speed`` alone.

    Parameters
    ----------
    scenario : vbitools.pipeline.scenario.Scenario or str
        Scenario object, built-in name or TOML path.
    recording : vbitools.sensing.recordings.Recording, str or Path
        A recording, or a CSV/NPZ/MAT file (:func:`vbitools.sensing.recordings.read_recording`).
    method : str, optional
        Overrides ``[estimator].method`` (with that method's own defaults,
        :meth:`vbitools.pipeline.scenario.Scenario.for_estimator`).
    crossing : vbitools.sensing.crossing.Crossing, optional
        The recording's crossing (its sample times must be the recording's).

    Returns
    -------
    EstimationOutcome
        ``simulation`` is None and ``recording`` the recording; ``metrics``
        hold the run (``data``, ``samples``, ``time_step``,
        ``missing_fraction`` per channel, ``rms_estimate`` and
        ``mean_estimate_std`` per wheel, the covariances, ``log_likelihood``,
        ``run_time``) and no errors: a recording has no "actual"
        contact-point response.

    Raises
    ------
    vbitools.errors.ObservabilityError
        Before any tuning or estimation, when the scenario's sensors cannot
        determine the contact-point accelerations
        (:func:`vbitools.pipeline.preflight.check_observable`).

    Warns
    -----
    UserWarning
        When the recording holds columns the scenario's sensors do not use,
        or is sampled below twice the highest natural frequency of the
        contact-point model (a ``time`` in ms instead of s shows this way).
    """

    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario, required_sections=("vehicle",))
    problem = prepare_estimation(scenario, recording=recording, crossing=crossing, method=method)
    return solve_estimation(problem, method)


#: The outcome of :func:`estimate_recording`: the one outcome type of the pipeline (its ``simulation`` is None,
#: its ``recording`` the recording; its metrics hold no errors).
RecordingOutcome = EstimationOutcome


def estimate_columns(time, estimate, std) -> dict[str, np.ndarray]:
    """CSV columns of an estimate: ``time``, ``contact<i>_acceleration``, then ``contact<i>_acceleration_std``.

    Parameters
    ----------
    time : array_like, shape (n_time,)
        s.
    estimate : array_like, shape (n_time, n_axles)
        Estimated contact-point accelerations, m/s², wheel 0 = front.
    std : array_like, shape (n_time, n_axles)
        Their posterior standard deviations, m/s².
    """
    estimate, std = np.atleast_2d(np.asarray(estimate, float)), np.atleast_2d(np.asarray(std, float))
    columns = {"time": np.asarray(time, float)}
    columns.update({f"contact{i}_acceleration": estimate[:, i] for i in range(estimate.shape[1])})
    columns.update({f"contact{i}_acceleration_std": std[:, i] for i in range(std.shape[1])})
    return columns


def save_estimate(path: str | os.PathLike, *, arrays, columns, metrics=None,
                  metrics_path: str | os.PathLike | None = None) -> Path:
    """Write an estimate and its metrics together: both files change, or neither does.

    Parameters
    ----------
    path : str or Path
        ``.npz`` / ``.mat`` (``arrays``) or ``.csv`` (``columns``).
    arrays : mapping of str to ndarray
        Arrays for NPZ/MAT.
    columns : mapping of str to ndarray
        1-D columns for CSV.
    metrics : dict, optional
        Metrics document (strict JSON; NaN becomes null).
    metrics_path : str or Path, optional
        Where to write ``metrics``.
    """

    path = check_output_path(path, suffixes=ESTIMATE_SUFFIXES, name="--out")
    targets, names = [path], ["--out"]
    if metrics_path is not None:
        targets.append(Path(metrics_path))
        names.append("--metrics")
    with atomic_paths(targets, names=names) as temporaries:
        if path.suffix.lower() == ".csv":
            write_csv(temporaries[0], columns)
        else:
            write_arrays(temporaries[0], arrays, suffix=path.suffix)
        if metrics_path is not None:
            write_json(temporaries[1], metrics)
    return path


def check_simulation_matches(simulation, scenario, *, source: str = "simulation",
                             tolerance: float = MATCH_TOLERANCE) -> None:
    """Refuse a simulation that was not made with the scenario's vehicle and bridge.

    The simulation file stores the responses but not the vehicle's matrices,
    so the vehicle is checked through its equations: the scenario vehicle's
    equation of motion (paper Eq. 1, about the static equilibrium),

    .. math:: \\mathbf m_v\\ddot{\\mathbf u}_v + \\mathbf c_v\\dot{\\mathbf u}_v
              + \\mathbf k_v\\mathbf u_v - \\mathbf W_v\\boldsymbol\\lambda = 0,

    and the tyre law (Eq. 5) :math:`\\lambda_i = k_{\\lambda,i}(u_{cp,i} - u_{w,i})
    + c_{\\lambda,i}(\\dot u_{cp,i} - \\dot u_{w,i})` must hold for the
    stored histories to ``tolerance`` relative to their largest term; the
    axle offsets (m) and static axle loads (N) must agree, and the stored
    bridge frequencies (Hz) must be those of the scenario's bridge (its
    length, mass, rigidity and supports: the residual-response window is
    taken from ``bridge.length``).  DOF names must agree too; nothing else
    of the vehicle may differ.  The "actual" contact-point acceleration,
    which no equation of the vehicle constrains, must be the time derivative
    of the stored contact velocity (band 0.5-10 Hz, least-squares factor
    within :data:`CONTACT_TOLERANCE` of 1).

    Parameters
    ----------
    simulation : vbitools.simulation.coupled.SimulationResult
        The loaded simulation (NaN allowed in the measured channels only).
    scenario : vbitools.pipeline.scenario.Scenario
        The scenario it is used with.
    source : str
        What the simulation is, for messages (e.g. ``"--simulation 'run.npz'"``).
    tolerance : float
        Relative tolerance (-), default :data:`MATCH_TOLERANCE`.

    Raises
    ------
    vbitools.errors.MismatchError
        Naming what differs, the file's value and the scenario's.
    """

    vehicle = scenario.vehicle_model()
    dofs = tuple(str(name) for name in np.asarray(simulation.vehicle_dofs).ravel())
    if dofs != tuple(vehicle.dof_names):
        raise MismatchError(f"{source}: vehicle DOFs {list(dofs)} do not match the scenario's vehicle "
                            f"{list(vehicle.dof_names)} (vehicle.model = {scenario['vehicle'].get('model')!r})")
    suspensions = tuple(str(name) for name in np.asarray(simulation.suspension_names).ravel())
    if suspensions != tuple(vehicle.suspension_names):
        raise MismatchError(f"{source}: suspensions {list(suspensions)} do not match the scenario's "
                            f"{list(vehicle.suspension_names)}")
    offsets = np.asarray(simulation.axle_offsets, float)
    if offsets.shape != vehicle.axle_offsets.shape or not np.allclose(offsets, vehicle.axle_offsets,
                                                                       rtol=tolerance, atol=1e-9):
        raise MismatchError(f"{source}: axle_offsets {offsets.tolist()} m differ from the scenario vehicle's "
                            f"{vehicle.axle_offsets.tolist()} m (vehicle.axle_distances)")
    loads = np.asarray(simulation.static_axle_loads, float)
    if not np.allclose(loads, vehicle.static_axle_loads, rtol=tolerance, atol=1e-9):
        raise MismatchError(f"{source}: static_axle_loads {_rounded(loads)} N differ from the scenario vehicle's "
                            f"{_rounded(vehicle.static_axle_loads)} N (masses or axle distances differ)")
    if vehicle.n_dofs:
        u, du, ddu = (np.asarray(a, float) for a in (simulation.vehicle_displacement, simulation.vehicle_velocity,
                                                      simulation.vehicle_acceleration))
        lam = np.asarray(simulation.contact_force, float) - loads
        W = vehicle.contact_matrix
        rows = np.all(np.isfinite(ddu), axis=1)
        terms = [ddu[rows] @ vehicle.mass_matrix.T, du[rows] @ vehicle.damping_matrix.T,
                 u[rows] @ vehicle.stiffness_matrix.T, -lam[rows] @ W.T]
        mismatch = _relative_residual(terms)
        if mismatch > tolerance:
            raise MismatchError(f"{source}: the stored vehicle motion does not satisfy the scenario vehicle's "
                                f"equation of motion (relative residual {mismatch:.2g} > {tolerance:g}): its masses, "
                                f"inertia, suspension stiffness or damping differ from the file's vehicle")
        tyre = [np.asarray(simulation.contact_displacement, float) - u @ W,
                np.asarray(simulation.contact_velocity, float) - du @ W]
        terms = [tyre[0] * vehicle.tyre_stiffness, tyre[1] * vehicle.tyre_damping, -lam]
        mismatch = _relative_residual(terms)
        if mismatch > tolerance:
            raise MismatchError(f"{source}: the stored contact forces do not follow the scenario vehicle's tyres "
                                f"(relative residual {mismatch:.2g} > {tolerance:g}): tyre_stiffness or "
                                f"tyre_damping differ from the file's vehicle")
    ratio = _contact_derivative_ratio(simulation)
    if ratio is not None and abs(ratio - 1.0) > CONTACT_TOLERANCE:
        raise MismatchError(f"{source}: its contact_acceleration is {1.0 / ratio:.3g} times the time derivative of "
                            f"its own contact_velocity (0.5-10 Hz, tolerance {100 * CONTACT_TOLERANCE:g} %): the "
                            f"\"actual\" response does not hold together, so an error scored against it would be "
                            f"wrong; use the file as `vbitools simulate` wrote it")
    stored = np.asarray(simulation.bridge_frequencies, float)
    bridge = scenario.bridge_model()
    expected = np.asarray(bridge.natural_frequencies(stored.size), float)
    if stored.shape != expected.shape or not np.allclose(stored, expected, rtol=tolerance, atol=0.0):
        raise MismatchError(f"{source} was made with another bridge: its natural frequencies "
                            f"{_rounded(stored[:3])} Hz differ from the scenario bridge's {_rounded(expected[:3])} Hz "
                            f"(bridge.length = {bridge.length:g} m, mass_per_length, flexural_rigidity, supports); "
                            f"use the scenario the file was simulated with")


def _warn_if_run_differs(simulation, scenario, source: str) -> None:
    """Say that the scenario's run.speed / run.time_step are not used with a simulation file (the file's are)."""
    import warnings

    run = scenario.sections.get("run", {}) if hasattr(scenario, "sections") else {}
    given = {"run.speed": (run.get("speed"), float(simulation.speed), "m/s"),
             "run.time_step": (run.get("time_step"), float(simulation.time[1] - simulation.time[0]), "s")}
    differ = [f"{key} = {value:g} {unit} (the file's: {actual:g} {unit})" for key, (value, actual, unit)
              in given.items() if isinstance(value, (int, float)) and not np.isclose(value, actual, rtol=1e-9)]
    if differ:
        warnings.warn(f"{source}: {'; '.join(differ)} not used: the crossing's speed and time step are those the "
                      f"file was simulated with; to estimate at another speed, simulate it first "
                      f"(vbitools simulate --set run.speed=...)", stacklevel=3)


def _contact_derivative_ratio(simulation, band=(0.5, 10.0)) -> float | None:
    """Least-squares factor between d/dt contact_velocity and contact_acceleration, both band-passed (None: no test).

    The central difference is exact to (2 pi f dt)^2/6 at frequency f (0.26 % at 10 Hz and 2 ms); the
    simulator's own records give factors within 0.2 % of 1 (0.998-1.0006 on the presets at 1-2 ms).
    """
    time = np.asarray(simulation.time, float)
    velocity = np.asarray(simulation.contact_velocity, float)
    acceleration = np.asarray(simulation.contact_acceleration, float)
    if time.size < 64 or velocity.shape != acceleration.shape or velocity.ndim != 2:
        return None
    dt = float(time[1] - time[0])
    low, high = max(band[0], 2.0 / (time[-1] - time[0])), min(band[1], 0.05 / dt)
    if not (dt > 0 and high > 2 * low) or not (np.all(np.isfinite(velocity)) and np.all(np.isfinite(acceleration))):
        return None
    frequency = np.fft.rfftfreq(time.size, dt)
    outside = (frequency < low) | (frequency > high)

    def passed(values):
        spectrum = np.fft.rfft(values - values.mean(axis=0), axis=0)
        spectrum[outside] = 0.0
        return np.fft.irfft(spectrum, n=time.size, axis=0)[5:-5]

    derivative = np.gradient(velocity, dt, axis=0)
    p, q = passed(derivative), passed(acceleration)
    qq = float(np.sum(q * q))
    if qq <= 0 or float(np.sum(p * p)) <= 1e-12 * qq:
        return None
    return float(np.sum(p * q)) / qq


def residual_comparison(simulation, estimate, *, bridge_length: float, cutoff: float = 45.0,
                        rear: int = 1, front: int = 0) -> dict:
    """Estimated vs actual residual response (rear minus front wheel at the same position).

    Both residuals are low-passed at ``cutoff`` Hz and compared while both
    axles are on the bridge (paper §4.2, Fig. 6).

    Parameters
    ----------
    simulation : SimulationResult
        The "actual" run.
    estimate : ndarray, shape (n_time, n_axles)
        Estimated contact-point accelerations, m/s².
    bridge_length : float
        Bridge length, m (sets the end of the comparison window).
    cutoff : float
        Low-pass cutoff, Hz.

    Returns
    -------
    dict
        :func:`vbitools.signals.analysis.residual_metrics` output for the window in
        which the front axle has not yet left the bridge and the rear axle is
        already on it, plus ``axle_spacing`` (m) and ``time_shift`` (s).
    """

    spacing = float(simulation.axle_offsets[rear] - simulation.axle_offsets[front])
    speed = float(simulation.speed)
    time, actual = residual_response(simulation.time, simulation.contact_acceleration, speed=speed,
                                     axle_spacing=spacing, rear=rear, front=front)
    _, estimated = residual_response(simulation.time, estimate, speed=speed, axle_spacing=spacing,
                                     rear=rear, front=front)
    # Both axles on the bridge: rear axle past the left support, front axle not yet past the right one.
    x_rear0 = float(simulation.axle_position[0, rear])
    start = simulation.time[0] + (0.0 - x_rear0) / speed
    stop = simulation.time[0] + (bridge_length - float(simulation.axle_position[0, front])) / speed
    metrics = residual_metrics(time, estimated, actual, start=start, stop=stop, cutoff=cutoff)
    metrics.update({"axle_spacing": spacing, "time_shift": spacing / speed})
    return metrics


def _floats(values) -> list[float]:
    return [float(v) for v in np.ravel(values)]


def _rounded(values) -> list[float]:
    return [float(f"{v:.6g}") for v in np.ravel(values)]


def _relative_residual(terms) -> float:
    """max |sum of terms| / max sum |term| over all samples and rows (0 when everything is zero)."""
    total = sum(terms)
    scale = float(np.max(sum(np.abs(term) for term in terms), initial=0.0))
    return float(np.max(np.abs(total), initial=0.0)) / scale if scale > 0 else 0.0


#: Arrays of a simulation file in which NaN marks a missing (measured) sample.
_MAY_MISS = ("vehicle_acceleration", "suspension_elongation")


def _load_simulation(path, source: str):
    """Load a ``vbitools simulate`` file; NaN only in the measured channels, nothing infinite."""

    arrays = load_arrays(path, name="--simulation")
    try:
        simulation = SimulationResult.from_arrays(arrays)
    except (ValueError, TypeError) as error:
        raise DataFileError(f"{source} is not a `vbitools simulate` file: {error}") from None
    if simulation.time.size < 2:
        raise DataFileError(f"{source}: {simulation.time.size} sample(s); a run needs at least 2")
    for name, value in simulation.to_arrays().items():
        value = np.asarray(value)
        if value.dtype.kind not in "biuf":
            continue
        bad = ~np.isfinite(value) if name not in _MAY_MISS else np.isinf(value)
        if np.any(bad):
            index = tuple(int(i) for i in np.argwhere(bad)[0])
            what = "infinite" if name in _MAY_MISS else "not finite"
            raise DataFileError(f"{source}: array {name!r} is {what} at index {index} ({value[index]!r}); "
                                f"NaN may mark a missing sample only in {' and '.join(_MAY_MISS)}")

    sampling_interval(simulation.time, name=f"{source}: array 'time'")
    return simulation
