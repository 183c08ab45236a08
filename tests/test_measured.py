"""Estimating from recorded data and refusing simulation files of another experiment."""

import warnings

import numpy as np
import pytest

from vbitools._io import load_arrays, save_arrays, save_csv
from vbitools.cli import main
from vbitools.errors import DataFileError, MismatchError
from vbitools.sensing.recordings import Recording, read_recording, sampling_interval
from vbitools.pipeline.scenario import load_scenario
from vbitools.simulation.coupled import SimulationResult, simulate
from vbitools.pipeline.estimate import ERROR_START, check_simulation_matches, estimate_recording, run_estimation


def _relative_rms(estimate, actual):
    return np.sqrt(np.mean((estimate - actual) ** 2, axis=0)) / np.sqrt(np.mean(actual ** 2, axis=0))


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    """The paper-two-axle crossing, simulated once (about 3 s), and its file."""
    scenario = load_scenario("paper-two-axle")
    result = simulate(scenario.bridge_model(), scenario.vehicle_model(), scenario.road_profile(),
                      scenario.run_settings())
    path = tmp_path_factory.mktemp("paper") / "run.npz"
    result.save(path)
    return result, path


def _recording_columns(result, *, missing=0.0, seed=0):
    """The paper's six sensor channels as CSV columns, with a share of samples knocked out at random."""
    rng = np.random.default_rng(seed)
    columns = {"time": result.time}
    for i, name in enumerate(result.vehicle_dofs):
        columns[f"{name}_acceleration"] = result.vehicle_acceleration[:, i].copy()
    for i, name in enumerate(result.suspension_names):
        columns[f"{name}_elongation"] = result.suspension_elongation[:, i].copy()
    for name in list(columns)[1:]:
        columns[name][rng.random(result.time.size) < missing] = np.nan
    return columns


def test_csv_with_one_percent_missing_samples_estimates_within_5_percent(paper_run, tmp_path, capsys):
    """A CSV recording with 1 % missing samples, through the CLI, within 5 % relative RMS error."""
    result, _ = paper_run
    columns = _recording_columns(result, missing=0.01, seed=11)
    share = np.mean(np.isnan(np.column_stack(list(columns.values())[1:])))
    assert 0.008 < share < 0.012
    data = save_csv(tmp_path / "recording.csv", columns)
    out = tmp_path / "estimate.csv"
    assert main(["estimate", "paper-two-axle", "--data", str(data), "--out", str(out)]) == 0
    assert "recorded samples" in capsys.readouterr().out
    estimate = read_recording(out, name="estimate")
    assert estimate.names == ("contact0_acceleration", "contact1_acceleration",
                              "contact0_acceleration_std", "contact1_acceleration_std")
    np.testing.assert_array_equal(estimate.time, result.time)
    window = result.time >= result.time[0] + ERROR_START
    wheels = np.column_stack([estimate.channels["contact0_acceleration"], estimate.channels["contact1_acceleration"]])
    # "actual" = the simulated contact-point acceleration (Eq. 8); 5 % is the bound
    error = _relative_rms(wheels[window], result.contact_acceleration[window])
    assert np.all(error < 0.05), error
    std = np.column_stack([estimate.channels["contact0_acceleration_std"],
                           estimate.channels["contact1_acceleration_std"]])
    assert np.all(np.isfinite(std)) and np.all(std > 0)


def test_recording_estimate_equals_the_simulation_route(paper_run):
    """Same channels, same model, same filter: the recording route must give the simulation route's estimate."""
    result, _ = paper_run
    scenario = load_scenario("paper-two-axle")
    columns = _recording_columns(result)
    recording = Recording(time=columns.pop("time"), channels=columns, source="in memory")
    from_recording = estimate_recording(scenario, recording)
    from_simulation = run_estimation(scenario, simulation=result)
    # noise = 0: no noise is added on either route, and Q_y uses the same channel RMS floor
    np.testing.assert_allclose(from_recording.result.input_estimate, from_simulation.result.input_estimate,
                               rtol=0, atol=1e-9 * np.max(np.abs(result.contact_acceleration)))
    assert from_recording.system.dt == pytest.approx(1e-3, rel=1e-12)


def test_model_is_discretised_at_the_recorded_interval(paper_run):
    """A 2 ms recording (every other sample) gives a 2 ms discrete model, and a comparable estimate."""
    result, _ = paper_run
    columns = {name: values[::2] for name, values in _recording_columns(result).items()}
    recording = Recording(time=columns.pop("time") + 10.0, channels=columns, source="decimated")
    outcome = estimate_recording("paper-two-axle", recording)
    assert outcome.system.dt == pytest.approx(2e-3, rel=1e-12)
    assert outcome.metrics["start_time"] == pytest.approx(10.0)
    window = result.time[::2] >= ERROR_START
    # Tustin at 2 ms still follows the contact acceleration (class A road, 72 km/h): bound 10 %
    error = _relative_rms(outcome.result.input_estimate[window], result.contact_acceleration[::2][window])
    assert np.all(error < 0.10), error


@pytest.mark.parametrize("suffix", [".npz", ".mat"])
def test_npz_and_mat_recordings(paper_run, tmp_path, suffix):
    result, _ = paper_run
    columns = _recording_columns(result, missing=0.01, seed=3)
    path = save_arrays(tmp_path / f"recording{suffix}", columns)
    recording = read_recording(path)
    assert recording.time_step == pytest.approx(1e-3, rel=1e-9)
    np.testing.assert_array_equal(recording.channels["body_acceleration"], columns["body_acceleration"])
    out = tmp_path / "estimate.npz"
    assert main(["estimate", "paper-two-axle", "--data", str(path), "--out", str(out)]) == 0
    arrays = load_arrays(out)
    assert arrays["contact_acceleration_estimate"].shape == (result.time.size, 2)
    assert list(arrays["measurement_names"])[:2] == ["body_acceleration", "pitch_acceleration"]


def test_missing_channel_and_extra_channel(paper_run, tmp_path, capsys):
    result, _ = paper_run
    columns = _recording_columns(result)
    del columns["pitch_acceleration"]
    path = save_csv(tmp_path / "no_pitch.csv", columns)
    assert main(["estimate", "paper-two-axle", "--data", str(path), "--out", str(tmp_path / "e.csv")]) == 2
    error = capsys.readouterr().err
    assert "'pitch_acceleration'" in error and "no_pitch.csv" in error and len(error.splitlines()) == 1
    # The same file is fine once the scenario does not ask for that channel; an unused column is a warning.
    columns["gps_speed"] = np.full(result.time.size, 20.0)
    path = save_csv(tmp_path / "extra.csv", columns)
    sensors = '--set=sensors.accelerations=["body", "axle0", "axle1"]'
    assert main(["estimate", "paper-two-axle", sensors, "--data", str(path), "--out", str(tmp_path / "e.csv")]) == 0
    assert "warning: " in capsys.readouterr().err


def test_a_channel_without_samples_is_refused(paper_run):
    result, _ = paper_run
    columns = _recording_columns(result)
    columns["axle1_acceleration"][:] = np.nan
    recording = Recording(time=columns.pop("time"), channels=columns, source="dead sensor")
    with pytest.raises(DataFileError, match="'axle1_acceleration' holds no sample"):
        estimate_recording("paper-two-axle", recording)


def test_sampling_interval_tolerance():
    time = np.arange(100) * 1e-3
    assert sampling_interval(time) == pytest.approx(1e-3, rel=1e-12)
    # CSV rounding to 6 decimals is far inside the 1 % tolerance
    assert sampling_interval(np.round(time + 3e-7, 6)) == pytest.approx(1e-3, rel=1e-9)
    jittered = time.copy()
    jittered[40] += 0.02e-3           # 2 % of the interval off the grid
    with pytest.raises(DataFileError, match="sample 41 .* 0.02 intervals"):
        sampling_interval(jittered)
    jittered[40] = time[40] + 0.005e-3  # 0.5 %: accepted
    assert sampling_interval(jittered) == pytest.approx(1e-3, rel=1e-9)
    with pytest.raises(DataFileError, match="1 sample"):
        sampling_interval(time[:1])


# --- --simulation files ----------------------------------------------------------------
def test_simulation_file_with_missing_samples_is_accepted(paper_run, tmp_path):
    result, _ = paper_run
    arrays = result.to_arrays()
    rng = np.random.default_rng(5)
    for name in ("vehicle_acceleration", "suspension_elongation"):
        values = arrays[name].copy()
        values[rng.random(values.shape) < 0.01] = np.nan
        arrays[name] = values
    path = save_arrays(tmp_path / "holes.npz", arrays)
    outcome = run_estimation("paper-two-axle", simulation=path)
    assert np.isnan(outcome.measurements.values).any()
    assert np.all(np.asarray(outcome.metrics["relative_rms_error"]) < 0.05)


def test_simulation_file_with_nan_elsewhere_or_inf_is_refused(paper_run, tmp_path):
    result, _ = paper_run
    for name, value in (("contact_acceleration", np.nan), ("vehicle_acceleration", np.inf), ("time", np.nan)):
        arrays = result.to_arrays()
        values = np.array(arrays[name], dtype=float)
        values.flat[7] = value
        arrays[name] = values
        path = save_arrays(tmp_path / f"bad_{name}.npz", arrays)
        with pytest.raises(DataFileError, match=f"'{name}'"):
            run_estimation("paper-two-axle", simulation=path)


@pytest.fixture(scope="module")
def short_run():
    """A 1.8 s crossing at 2 ms (fast) and its scenario overrides."""
    overrides = ["run.entry_time=0.2", "run.tail_time=0.1", "run.time_step=2e-3"]
    scenario = load_scenario("paper-two-axle", overrides)
    result = simulate(scenario.bridge_model(), scenario.vehicle_model(), scenario.road_profile(),
                      scenario.run_settings())
    return result, overrides


@pytest.mark.parametrize("override, fragment", [
    ("vehicle.body_mass=4500", "static_axle_loads"),                        # weight changes the static loads
    ("vehicle.pitch_inertia=6000", "equation of motion"),                  # inertia only in the dynamics
    ("vehicle.suspension_stiffness=[798e3, 790e3]", "equation of motion"),
    ("vehicle.suspension_damping=[46.42e3, 46.5e3]", "equation of motion"),
    ("vehicle.tyre_stiffness=[702e3, 710e3]", "tyres"),
    ("vehicle.tyre_damping=[1.6e3, 1.7e3]", "tyres"),
    ("vehicle.axle_distances=[2.6, 3.1]", "axle_offsets"),
    ("bridge.length=31", "another bridge"),
    ("bridge.flexural_rigidity=200e9", "another bridge"),
])
def test_simulation_of_another_vehicle_or_bridge_is_refused(short_run, override, fragment):
    result, overrides = short_run
    check_simulation_matches(result, load_scenario("paper-two-axle", overrides))  # its own scenario: fine
    other = load_scenario("paper-two-axle", [*overrides, override])
    with pytest.raises(MismatchError, match=fragment):
        check_simulation_matches(result, other, source="--simulation 'run.npz'")


def test_settings_that_do_not_change_the_experiment_are_allowed(short_run):
    """Sensors, estimator, road and run keys are not part of the vehicle or bridge: no mismatch."""
    result, overrides = short_run
    scenario = load_scenario("paper-two-axle", [*overrides, "road.seed=7", "run.speed=10", "sensors.noise=0.01",
                                                "bridge.damping_ratio=0.05"])
    check_simulation_matches(result, scenario)


def test_cli_reports_a_mismatch_in_one_line(short_run, tmp_path, capsys):
    result, overrides = short_run
    path = result.save(tmp_path / "run.npz")
    argv = ["estimate", "paper-two-axle", *sum((["--set", o] for o in overrides), []), "--set", "bridge.length=25",
            "--simulation", str(path), "--out", str(tmp_path / "e.npz")]
    assert main(argv) == 2
    error = capsys.readouterr().err
    assert "another bridge" in error and "bridge.length = 25 m" in error and len(error.splitlines()) == 1
    assert not (tmp_path / "e.npz").exists()


def test_reloaded_simulation_round_trip(short_run, tmp_path):
    result, overrides = short_run
    for suffix in (".npz", ".mat"):
        loaded = SimulationResult.load(result.save(tmp_path / f"run{suffix}"))
        check_simulation_matches(loaded, load_scenario("paper-two-axle", overrides))


def test_simulation_loader_survives_random_array_damage(short_run, tmp_path):
    """Arrays of the wrong shape, type or length in a simulation file: one DataFileError, never another exception."""
    from hypothesis import given, settings
    from hypothesis import strategies as st

    from vbitools.errors import VbitoolsError
    from vbitools.pipeline.estimate import _load_simulation

    result, _ = short_run
    arrays = result.to_arrays()
    names = sorted(arrays)
    damage = st.sampled_from([
        lambda v: np.asarray(v).ravel()[:-1],                   # one sample short
        lambda v: np.asarray(v, dtype=float).reshape(-1)[:0],   # empty
        lambda v: np.array(["x"] * max(np.size(v), 1)),         # strings
        lambda v: np.full(np.shape(v), np.inf),                 # infinite
        lambda v: np.asarray(v)[..., None],                     # an extra dimension
        lambda v: np.ones((3, 3, 3)),                           # unrelated shape
    ])

    @settings(max_examples=40)
    @given(name=st.sampled_from(names), change=damage, drop=st.booleans())
    def check(name, change, drop):
        edited = dict(arrays)
        if drop:
            del edited[name]
        else:
            edited[name] = change(edited[name])
        path = save_arrays(tmp_path / "damaged.npz", edited)
        try:
            _load_simulation(path, "--simulation 'damaged.npz'")
        except VbitoolsError as error:
            assert "\n" not in str(error)

    check()


def test_coarse_sampling_is_warned(paper_run):
    """50 Hz sampling: its Nyquist frequency 25 Hz is below the truck model's highest mode (27.8 Hz)."""
    result, _ = paper_run
    columns = {name: values[::20] for name, values in _recording_columns(result).items()}
    recording = Recording(time=columns.pop("time"), channels=columns, source="50 Hz logger")
    with pytest.warns(UserWarning, match=r"sampled at 50 Hz, below twice .* \(27.8 Hz\)"):
        try:
            estimate_recording("paper-two-axle", recording)
        except ValueError:   # the filter itself may also give up on so coarse a model; the warning came first
            pass
    # 1 kHz: no warning
    columns = _recording_columns(result)
    recording = Recording(time=columns.pop("time")[:3000], channels={k: v[:3000] for k, v in columns.items()})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        estimate_recording("paper-two-axle", recording)
