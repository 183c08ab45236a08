"""Bridge frequencies from recordings: the crossing description, `identify --data`, `residual` on a recording."""

import json

import numpy as np
import pytest

from cli_checks import user_error
from vbitools.cli import main
from vbitools.sensing.crossing import POSITION_COLUMN, Crossing, crossing_for_recording
from vbitools.errors import DataFileError, MismatchError, ParameterError, ScenarioError
from vbitools.sensing.recordings import read_recording
from vbitools.pipeline.scenario import load_scenario

# A crossing integrated at 0.1 ms and sampled at 1 ms (a finer world than the estimators' model, as a
# recording is), with a short lead-in: the front axle reaches the bridge 1 s after the first sample.
RUN = ["run.substeps=10", "run.entry_time=1.0", "run.tail_time=0.2"]
CHANNELS = ("body", "pitch", "axle0", "axle1")


def _write(path, run, values, names, *, positions=False, missing=0.0, seed=0):
    """A CSV recording: time, the channels (a share ``missing`` of their cells empty), optionally the positions."""
    table = np.column_stack([run.time, values] + ([run.axle_position[:, 0]] if positions else []))
    header = ["time", *names] + ([POSITION_COLUMN] if positions else [])
    rng = np.random.default_rng(seed)
    lost = np.zeros(table.shape, bool)
    lost[:, 1:1 + len(names)] = rng.random((table.shape[0], len(names))) < missing
    rows = [",".join("" if gone else f"{value:.17g}" for value, gone in zip(row, mask))
            for row, mask in zip(table, lost)]
    path.write_text(",".join(header) + "\n" + "\n".join(rows) + "\n", encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def crossing_run(tmp_path_factory):
    """One substeps-10 crossing of paper-two-axle, written as recordings: noise-free, and 2 % noise with 1 %
    empty cells, each with and without the front_axle_position column."""
    from vbitools.sensing.sensors import SensorSpec, measure
    from vbitools.simulation.coupled import simulate

    scenario = load_scenario("paper-two-axle", RUN)
    run = simulate(scenario.bridge_model(), scenario.vehicle_model(), scenario.road_profile(),
                   scenario.run_settings())
    folder = tmp_path_factory.mktemp("recordings")
    clean = measure(run, SensorSpec.from_section(scenario["sensors"]))
    noisy = measure(run, SensorSpec.from_section({**scenario["sensors"], "noise": 0.02, "seed": 3}))
    files = {
        "clean": _write(folder / "clean.csv", run, clean.values, clean.names, positions=True),
        "noisy": _write(folder / "noisy.csv", run, noisy.values, noisy.names, missing=0.01),
        "noisy_positions": _write(folder / "noisy_positions.csv", run, noisy.values, noisy.names, positions=True,
                                  missing=0.01),
    }
    return scenario, run, files


# --- the crossing description ---------------------------------------------------------------------------

def test_positions_and_speed_with_entry_time_give_the_same_crossing(crossing_run):
    scenario, run, files = crossing_run
    from_speed = crossing_for_recording(scenario, read_recording(files["noisy"]))
    from_positions = crossing_for_recording(scenario, read_recording(files["noisy_positions"]))
    # Both against the simulator's own positions: the CSV holds 17 digits, so they agree far below the
    # travel of one sample (20 m/s x 1 ms = 2 cm); 1e-6 of a sample is the bound.
    travel = run.speed * (run.time[1] - run.time[0])
    for crossing in (from_speed, from_positions):
        np.testing.assert_allclose(crossing.axle_position, run.axle_position, rtol=0, atol=1e-6 * travel)
        assert crossing.speed == pytest.approx(run.speed, rel=1e-9)
        np.testing.assert_allclose(crossing.axle_offsets, run.axle_offsets)
        np.testing.assert_allclose(crossing.static_axle_loads, run.static_axle_loads)
        assert crossing.bridge_length == 30.0 and crossing.entry_time == pytest.approx(1.0, abs=1e-9)
    # reference frequencies: the scenario bridge's FE model, as the simulation stored them
    np.testing.assert_allclose(from_speed.reference_frequencies(3), run.bridge_frequencies[:3], rtol=1e-9)
    simulated = Crossing.from_simulation(run, scenario.bridge_model())
    np.testing.assert_array_equal(simulated.axle_position, run.axle_position)


def test_crossing_validation_names_field_value_and_unit():
    time = np.arange(100) * 0.05                                    # 5 s at 20 Hz
    common = dict(axle_offsets=[0.0, 5.6], static_axle_loads=[3e4, 3e4], bridge_length=30.0)
    ok = Crossing.from_speed(time, 20.0, 1.0, **common)
    assert ok.axle_position[0, 0] == pytest.approx(-20.0)
    backwards = 20.0 * (time - 1.0)
    backwards[50] = backwards[48]
    with pytest.raises(ParameterError, match=r"front_axle_position must increase.*sample 51 .* m"):
        Crossing.from_positions(time, backwards, **common)
    with pytest.raises(MismatchError, match=r"does not cover the crossing of the 30 m bridge.*front axle is already "
                                            r"at 2 m"):
        Crossing.from_positions(time, 2.0 + 10.0 * time, **common)
    with pytest.raises(MismatchError, match=r"last axle is at 4\.3 m"):
        Crossing.from_speed(time, 2.0, 0.0, **common)               # 10 m in 5 s: never leaves the bridge
    with pytest.raises(ParameterError, match=r"run.speed must be.*-20.*m/s"):
        Crossing.from_speed(time, -20.0, 1.0, **common)
    with pytest.raises(ParameterError, match=r"axle_offsets must start at 0 m"):
        Crossing.from_speed(time, 20.0, 1.0, **{**common, "axle_offsets": [1.0, 5.6]})
    with pytest.raises(ParameterError, match=r"static_axle_loads must be 2 positive forces \(N"):
        Crossing.from_speed(time, 20.0, 1.0, **{**common, "static_axle_loads": [3e4]})
    with pytest.raises(ParameterError, match=r"axle_position contradicts axle_offsets"):
        Crossing(time=time, axle_position=ok.axle_position + [0.0, 1.0], speed=20.0, **common)
    with pytest.raises(ParameterError, match=r"no bridge model and no bridge_frequencies \(Hz\)"):
        ok.reference_frequencies(2)
    with pytest.raises(MismatchError, match=r"bridge_length = 30 m contradicts its bridge's length 40 m"):
        Crossing.from_speed(time, 20.0, 1.0, **common,
                            bridge=load_scenario("paper-two-axle", ["bridge.length=40.0"]).bridge_model())


def test_a_recording_without_positions_needs_run_speed_and_entry_time(crossing_run, tmp_path):
    scenario, _, files = crossing_run
    data = scenario.to_dict()
    del data["run"]["entry_time"]
    with pytest.raises(ScenarioError, match=r"no 'front_axle_position' column.*run.entry_time is missing"):
        crossing_for_recording(load_scenario(data), read_recording(files["noisy"]))
    # the positions make the run's speed and entry time unnecessary
    assert crossing_for_recording(load_scenario(data), read_recording(files["noisy_positions"])).speed > 0
    # a position column with a hole is refused, naming the sample (line 3 of the file is sample 2)
    lines = files["noisy_positions"].read_text().splitlines()
    lines[2] = lines[2].rsplit(",", 1)[0] + ","
    holed = tmp_path / "holed.csv"
    holed.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataFileError, match=r"'front_axle_position' sample 2 is missing"):
        crossing_for_recording(scenario, read_recording(holed))


# --- identify --data ---------------------------------------------------------------------------------------

def test_identify_data_with_and_without_positions_reports_the_json_keys(crossing_run, capsys):
    _, _, files = crossing_run
    argv = ["identify", "paper-two-axle", *sum((["--set", o] for o in RUN), []), "--set", "sensors.noise=0.02",
            "--json", "--data", str(files["noisy"]), str(files["noisy_positions"])]
    assert main(argv) == 0
    document = json.loads(capsys.readouterr().out)
    for key in ("identified_hz", "uncertainty_hz", "spread_hz", "passes_used", "bridge_frequencies_hz",
                "raw_peaks_hz", "speeds", "passes"):
        assert key in document, key
    assert document["passes_run"] == 2 and len(document["passes"]) == 2 and document["data"][1].endswith(
        "noisy_positions.csv")
    assert len(document["identified_hz"]) == 3
    assert all(value is None or isinstance(value, float) for value in document["identified_hz"])
    np.testing.assert_allclose(document["bridge_frequencies_hz"], [4.16488567, 16.6595635, 37.4842207], rtol=1e-6)
    # The two files hold the same samples; only how the crossing is given differs (in the last digits of the
    # speed), so the two passes are the same identification: the same modes found (or not), the same
    # significance to the fit optimiser's stopping tolerance (it moves the optimum by parts per million).
    first, second = document["passes"]
    assert [v is None for v in first["identified_hz"]] == [v is None for v in second["identified_hz"]]
    np.testing.assert_allclose(np.array(first["significance"]), np.array(second["significance"]), rtol=1e-3)
    found = [v is not None for v in first["identified_hz"]]     # (a mode not found may sit anywhere in its band)
    np.testing.assert_allclose(np.array(first["identified_hz"])[found].astype(float),
                               np.array(second["identified_hz"])[found].astype(float), rtol=1e-4)
    assert document["speeds"] == [pytest.approx(20.0), pytest.approx(20.0)]


class _PicklingExecutor:
    """An executor that sends every item through pickle, as the worker processes get them, and runs it here."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def imap_unordered(self, function, items):
        import pickle

        for index, item in enumerate(items):
            yield index, pickle.loads(pickle.dumps(function))(pickle.loads(pickle.dumps(item)))


def test_noise_free_substeps_10_recording_finds_f1_and_f2_with_foh(crossing_run):
    from vbitools.identification.moving_observer import identify_bridge_frequencies
    from vbitools.pipeline.identify import identify_recordings
    from vbitools.pipeline.estimate import prepare_estimation, solve_estimation

    _, run, files = crossing_run
    foh = load_scenario("paper-two-axle", [*RUN, 'model.discretization="foh"'])
    combined = identify_recordings(foh, [files["clean"]], executor=_PicklingExecutor())
    errors = np.abs(combined.relative_errors[:2])
    # The FOH model against a crossing integrated 10 times finer: the first two modes to well inside 1 % / 2 %.
    assert errors[0] < 0.01 and errors[1] < 0.02, combined.identified_hz
    # The same samples through the simulation's path (its own crossing and noise level): the same answer, to
    # the 17 digits of the CSV file carried through the estimate and the fit's optimiser (1e-6 relative).
    simulated = identify_bridge_frequencies(solve_estimation(prepare_estimation(foh, simulation=run)))
    np.testing.assert_allclose(combined.identified_hz, simulated.identified_hz, rtol=1e-6)


def test_residual_estimator_runs_on_a_recording(crossing_run):
    from vbitools.estimation import Crossing as EstimatorCrossing, estimate
    from vbitools.pipeline.estimate import EstimationOutcome, estimate_recording, measurement_covariance

    _, run, files = crossing_run
    # fixed variances (no likelihood tuning): the paper's q_r and the estimator's default sigma_e^2
    scenario = load_scenario("paper-two-axle", [*RUN, 'estimator.method="residual"', "estimator.input_variance=1e6",
                                                "estimator.residual_variance=0.01"])
    recording = read_recording(files["clean"])
    outcome = estimate_recording(scenario, recording)
    assert isinstance(outcome, EstimationOutcome) and outcome.simulation is None and not outcome.scored
    assert outcome.crossing.speed == pytest.approx(20.0)
    # the same estimator on the same channels with the simulation's own crossing (an independent path)
    system = outcome.system
    settings = {key: value for key, value in scenario.for_estimator("residual")["estimator"].items()
                if key != "method"}
    settings["measurement_variance"] = measurement_covariance(outcome.measurements, "noise")
    direct = estimate(system, outcome.measurements.values, method="residual", time=recording.time,
                      crossing=EstimatorCrossing(speed=run.speed, axle_offsets=run.axle_offsets), **settings)
    np.testing.assert_allclose(outcome.result.input_estimate, direct.input_estimate, rtol=0,
                               atol=1e-9 * np.max(np.abs(direct.input_estimate)))
    # and it estimates the contact-point accelerations (the per-wheel error of docs/estimation.md is ~1 %)
    after = run.time >= 1.0
    error = np.sqrt(np.mean((outcome.result.input_estimate[after] - run.contact_acceleration[after]) ** 2, axis=0)
                    / np.mean(run.contact_acceleration[after] ** 2, axis=0))
    assert np.all(error < 0.1), error
    # the outcome of a recording carries its crossing, so it identifies like a simulation's outcome
    from vbitools.identification.moving_observer import identify_bridge_frequencies

    identification = identify_bridge_frequencies(outcome)
    np.testing.assert_allclose(identification.bridge_frequencies_hz, run.bridge_frequencies[:3], rtol=1e-9)
    # the residual estimate of the noise-free recording finds the first mode (within 1 %, as the FOH AKF does)
    assert abs(identification.relative_errors[0]) < 0.01, identification.identified_hz


def test_residual_on_a_recording_without_speed_says_what_it_needs(crossing_run, tmp_path):
    from vbitools.pipeline.estimate import estimate_recording

    scenario, _, files = crossing_run
    vehicle_only = load_scenario({key: scenario.to_dict()[key] for key in ("vehicle", "sensors", "model")},
                                 required_sections=("vehicle",))
    with pytest.raises(ParameterError, match=r"needs the crossing.*front_axle_position column.*run.speed"):
        estimate_recording(vehicle_only, files["noisy"], method="residual")


# --- command-line mistakes: one line, exit 2, before any estimate -------------------------------------------

def test_identify_data_mistakes_are_one_line(crossing_run, tmp_path, capsys):
    _, run, files = crossing_run
    base = ["identify", "paper-two-axle", *sum((["--set", o] for o in RUN), [])]
    user_error(capsys, [*base, "--data", files["noisy"], "--passes", "2"], "give --data or --passes, not both")
    user_error(capsys, [*base, "--speeds", "15", "--data", files["noisy"]], "--speeds, not both")
    user_error(capsys, [*base, "--data", tmp_path / "absent.csv"], "--data", "absent.csv")
    text = files["noisy"].read_text().splitlines()
    # a recording without a channel of the scenario's sensors: named, with the file's columns
    lacking = tmp_path / "lacking.csv"
    lacking.write_text("\n".join(line.rsplit(",", 1)[0] for line in text) + "\n")
    user_error(capsys, [*base, "--data", files["noisy"], lacking], "lacking.csv",
               "no column 'suspension1_elongation'")
    # a record that starts after the front axle reached the bridge (the first 1.5 s cut off)
    late = tmp_path / "late.csv"
    late.write_text("\n".join([text[0]] + text[1 + 1500:]) + "\n")
    user_error(capsys, [*base, "--data", late], "late.csv", "does not cover the crossing",
               "front axle is already at 10 m")
    # sensors that cannot determine the inputs: refused before any of the recordings is estimated
    user_error(capsys, [*base, "--set", 'sensors.accelerations=["body"]', "--set", "sensors.elongations=[]",
                        "--data", files["noisy"], files["clean"]], "not observable")
    # time in ms instead of s: sampled at 1 Hz, far too coarse for the bridge
    coarse = tmp_path / "ms.csv"
    rows = [line.split(",", 1) for line in text[1:]]
    coarse.write_text(text[0] + "\n" + "\n".join(f"{1000 * float(t):.6g},{rest}" for t, rest in rows) + "\n")
    user_error(capsys, [*base, "--set", "run.entry_time=1000.0", "--set", "run.speed=0.02", "--data", coarse],
               "sampled at 1 Hz", "is 'time' in seconds?")


# --- the likelihood method on recordings -----------------------------------------------------------------

def test_identify_data_by_likelihood_finds_f1_through_empty_cells(crossing_run, capsys):
    # The 2 % noise recording with 1 % of its cells empty, without and with the position column, jointly.
    # One pass at 2 % noise (docs/analysis.md, the likelihood grid): f1 reported in every trial, RMS error
    # 1.1 %, reported std about 0.85 % and 1.3 times too small from one pass; two copies of the same samples
    # carry no more information than one, so the std is of that order: 3 reported std and 3 % bound the error.
    _, _, files = crossing_run
    argv = ["identify", "paper-two-axle", *sum((["--set", o] for o in RUN), []), "--set", "sensors.noise=0.02",
            "--method", "likelihood", "--modes", "1", "--json", "--data", str(files["noisy"])]
    assert main(argv) == 0
    document = json.loads(capsys.readouterr().out)
    assert document["method"] == "likelihood" and document["passes_run"] == 1
    f1, std = document["identified_hz"][0], document["uncertainty_hz"][0]
    reference = document["bridge_frequencies_hz"][0]
    assert f1 is not None and abs(f1 - reference) <= min(3 * std, 0.03 * reference), (f1, std)


def test_short_gaps_are_bridged_before_the_anti_alias_filter():
    from vbitools.identification.likelihood import _bridge_short_gaps

    # A straight line is interpolated exactly; a gap longer than the limit and one at the end stay empty.
    line = 0.5 * np.arange(12.0)
    values = line.copy()
    values[[2, 5, 6, 9, 10, 11]] = np.nan
    bridged = _bridge_short_gaps(values[:, None], 2)[:, 0]
    np.testing.assert_allclose(bridged[:9], line[:9], rtol=0, atol=1e-15)
    assert np.isnan(bridged[9:]).all()
    assert np.isnan(_bridge_short_gaps(values[:, None], 1)[5:7, 0]).all()
