"""The command line: outputs as specified, one-line errors with exit status 2, no half-written files."""

import json

import numpy as np
import pytest
from cli_checks import user_error

from vbitools.cli import main
from vbitools.physics.road import road_from_spec


def test_road_command_writes_the_specified_arrays(tmp_path, capsys):
    out = tmp_path / "road.npz"
    status = main(["road", "--class", "A", "--length", "1000", "--dx", "0.05", "--seed", "3", "--out", str(out)])
    assert status == 0
    assert "->" in capsys.readouterr().out
    with np.load(out) as data:
        assert set(data.files) == {"x", "elevation", "slope", "curvature"}
        x = data["x"]
        # 1000 m at 0.05 m, both ends included
        assert x.size == 20001 and x[0] == 0.0 and x[-1] == pytest.approx(1000.0)
        # Independent evaluation of the same profile through the API (same class, seed, default band).
        profile = road_from_spec({"profile": "iso8608", "class": "A", "seed": 3})
        np.testing.assert_allclose(data["elevation"], profile.elevation(x), rtol=0, atol=1e-15)
        np.testing.assert_allclose(data["slope"], profile.slope(x), rtol=0, atol=1e-14)
        np.testing.assert_allclose(data["curvature"], profile.curvature(x), rtol=0, atol=1e-12)


def test_road_command_mat_output(tmp_path):
    from scipy.io import loadmat

    out = tmp_path / "road.mat"
    assert main(["road", "--profile", "sine", "--amplitude", "0.01", "--wavelength", "5",
                 "--length", "10", "--dx", "0.5", "--out", str(out)]) == 0
    data = loadmat(out)
    # r = amplitude sin(2 pi x / wavelength)
    np.testing.assert_allclose(data["elevation"].ravel(), 0.01 * np.sin(2 * np.pi * data["x"].ravel() / 5),
                               atol=1e-15)


@pytest.mark.parametrize("argv, fragment", [
    (["road", "--class", "Z", "--out", "{out}"], "class"),
    (["road", "--length", "-5", "--out", "{out}"], "--length"),
    (["road", "--dx", "0", "--out", "{out}"], "--dx"),
    (["simulate", "no-such-scenario", "--out", "{out}"], "no-such-scenario"),
    (["simulate", "paper-two-axle", "--set", "run.sped=3", "--out", "{out}"], "run.sped"),
    # checked before any work: the suffix, the folder of --out and of --metrics
    (["road", "--out", "{tmp}/road.txt"], ".npz or .mat"),
    (["simulate", "paper-two-axle", "--out", "{tmp}/run.csv"], ".npz or .mat"),
    (["simulate", "paper-two-axle", "--out", "{tmp}/missing/run.npz"], "does not exist"),
    (["estimate", "paper-two-axle", "--out", "{out}", "--metrics", "{tmp}/missing/m.json"], "--metrics"),
    # a request beyond any memory (1e18 samples) is a user mistake too, not a traceback
    (["road", "--length", "1e12", "--dx", "1e-6", "--out", "{out}"], "memory"),
])
def test_user_mistakes_give_one_line_and_status_2(tmp_path, argv, fragment, capsys):
    # in-process (a real process: tests/test_cli_errors.py::test_user_error_in_a_real_process)
    out = tmp_path / "out.npz"
    argv = [arg.replace("{out}", str(out)).replace("{tmp}", str(tmp_path)) for arg in argv]
    user_error(capsys, argv, fragment)
    assert not out.exists()
    assert not list(tmp_path.iterdir())


SIMULATION_ARRAYS = {
    "time", "axle_position", "vehicle_dofs", "vehicle_displacement", "vehicle_velocity", "vehicle_acceleration",
    "suspension_elongation", "contact_force", "contact_displacement", "contact_velocity", "contact_acceleration",
    "road_elevation", "bridge_midspan_displacement", "bridge_frequencies",
}


@pytest.mark.parametrize("scenario, n_axles", [("paper-sprung-mass", 1), ("paper-two-axle", 2)])
def test_simulate_writes_the_named_arrays(tmp_path, capsys, scenario, n_axles):
    out = tmp_path / "run.npz"
    # A shorter record (entry 0.5 s) keeps the test quick; shapes follow the t_end formula.
    assert main(["simulate", scenario, "--out", str(out), "--set", "run.entry_time=0.5"]) == 0
    assert str(out) in capsys.readouterr().out
    with np.load(out) as data:
        assert SIMULATION_ARRAYS <= set(data.files)
        spacing = 5.6 if n_axles == 2 else 0.0
        t_end = 0.5 + (30.0 + spacing) / 20.0 + 1.0
        n_time = int(round(t_end / 1e-3)) + 1
        assert data["time"].shape == (n_time,)
        assert data["time"][-1] == pytest.approx(t_end, abs=5e-4)
        for name in ("axle_position", "contact_force", "contact_acceleration", "road_elevation"):
            assert data[name].shape == (n_time, n_axles)
        assert data["bridge_midspan_displacement"].shape == (n_time,)
        # Frequencies of the paper's bridge: n^2 pi/(2L^2) sqrt(EI/m) = 4.165, 16.66, 37.48 Hz.
        np.testing.assert_allclose(data["bridge_frequencies"][:3], [4.165, 16.66, 37.48], rtol=1e-3)
        # Front axle at x = -speed*entry_time at t = 0.
        assert data["axle_position"][0, 0] == pytest.approx(-20.0 * 0.5)


def test_simulate_mat_output(tmp_path):
    from scipy.io import loadmat

    out = tmp_path / "run.mat"
    assert main(["simulate", "paper-sprung-mass", "--out", str(out), "--set", "run.entry_time=0.2",
                 "--set", "run.tail_time=0"]) == 0
    data = loadmat(out)
    assert SIMULATION_ARRAYS <= set(data)


def test_estimate_writes_arrays_and_metrics(tmp_path, capsys):
    run, out, metrics = tmp_path / "run.npz", tmp_path / "est.npz", tmp_path / "m.json"
    assert main(["simulate", "paper-two-axle", "--out", str(run), "--set", "run.entry_time=1"]) == 0
    # aks with the paper's fixed variances (its own default, "auto", would tune them: slower)
    assert main(["estimate", "paper-two-axle", "--estimator", "aks", "--simulation", str(run),
                 "--out", str(out), "--metrics", str(metrics), "--set", "run.entry_time=1",
                 "--set", "estimator.input_variance=1e6", "--set", "estimator.state_variance=4e-11"]) == 0
    with np.load(out) as data:
        for name in ("time", "contact_acceleration", "contact_acceleration_estimate", "contact_acceleration_std",
                     "measurements", "measurement_names"):
            assert name in data.files
        assert data["contact_acceleration_estimate"].shape == data["contact_acceleration"].shape
        assert list(data["measurement_names"]) == [
            "body_acceleration", "pitch_acceleration", "axle0_acceleration", "axle1_acceleration",
            "suspension0_elongation", "suspension1_elongation"]
    document = json.loads(metrics.read_text())
    assert document["method"] == "aks"
    assert len(document["relative_rms_error"]) == len(document["correlation"]) == 2
    assert max(document["relative_rms_error"]) <= 0.03
    for key in ("state_variance", "input_variance", "measurement_variance", "run_time"):
        assert key in document


def test_model_json_is_the_only_stdout(capsys):
    assert main(["model", "paper-two-axle", "--json"]) == 0
    document = json.loads(capsys.readouterr().out)
    assert set(document) >= {"continuous", "discrete", "inputs", "outputs", "states"}
    assert document["inputs"] == ["contact0_acceleration", "contact1_acceleration"]
    assert len(document["states"]) == 8  # four flexible modes of the two-axle truck
    assert document["discrete"]["dt"] == 1e-3
    A = np.array(document["continuous"]["A"])
    assert A.shape == (8, 8)


def test_observability_json(capsys):
    assert main(["observability", "paper-two-axle", "--json"]) == 0
    document = json.loads(capsys.readouterr().out)
    assert set(document) >= {"observable", "rank", "n_states", "pbh_rank_at_1", "condition_number"}
    assert document["n_states"] == 10  # 8 states + 2 augmented inputs
    assert document["observable"] is True and document["rank"] == 10


def test_reproduce_writes_figures_and_metrics(tmp_path, capsys):
    out = tmp_path / "rep"
    assert main(["reproduce", "--out", str(out)]) == 0
    summary = capsys.readouterr().out
    assert "residual" in summary
    for name in ("fig4_sprung_mass.png", "fig5_two_axle.png", "fig6_residual.png", "metrics.json"):
        assert (out / name).stat().st_size > 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert max(metrics["paper-two-axle"]["relative_rms_error"]) <= 0.03
    assert metrics["paper-two-axle"]["residual"]["correlation"] >= 0.95
    # The residual's spectral peaks from the estimate are those of the "actual" residual
    # (same peak picking on the simulated truth) to 2 %: the estimator adds no peak.
    residual = metrics["paper-two-axle"]["residual"]
    estimated, actual = residual["identified_frequencies"], residual["identified_frequencies_actual"]
    assert len(estimated) == len(actual) == 3
    np.testing.assert_allclose(sorted(estimated), sorted(actual), rtol=0.02)
    assert "actual" in summary
    # Beyond peak picking: the moving-observer identification (targets: f1 within 3 %, f2 within 2 %).
    identification = metrics["paper-two-axle"]["identification"]
    assert abs(identification["relative_errors"][0]) <= 0.03 and abs(identification["relative_errors"][1]) <= 0.02
    assert "identified bridge frequencies" in summary and (out / "identification_spectrum.png").stat().st_size > 0
    # The same metrics against the crossing integrated at a tenth of the step (as a recording is), written
    # beside the paper's and printed. Per wheel the contact acceleration is the road's (the finer crossing
    # moves it by less than 1e-5), so the paper's 3 % target still holds; the residual is the bridge's part,
    # which the Tustin model matches exactly only on the simulator's own trapezoidal rule: it is worse.
    assert "run.substeps = 10" in summary
    for name, wheels in (("paper-sprung-mass", 1), ("paper-two-axle", 2)):
        finer = metrics[name]["substeps_10"]
        assert finer["substeps"] == 10 and finer["discretization"] == "tustin"
        assert len(finer["relative_rms_error"]) == wheels and max(finer["relative_rms_error"]) <= 0.03
    finer = metrics["paper-two-axle"]["substeps_10"]["residual"]
    assert finer["relative_rms_error"] > residual["relative_rms_error"]
    assert len(finer["identified_frequencies"]) == len(finer["identified_frequencies_actual"]) == 3


def _frequency_response(document, section, frequencies):
    A, B, C, D = (np.array(document[section][key], dtype=float) for key in "ABCD")
    out = []
    for f in frequencies:
        s = 2j * np.pi * f
        if section == "discrete":
            s = np.exp(s * document["discrete"]["dt"])
        out.append(C @ np.linalg.solve(s * np.eye(A.shape[0]) - A, B) + D)
    return np.array(out)


@pytest.mark.parametrize("scenario, preset", [("paper-sprung-mass", "sprung-mass"), ("paper-two-axle", "two-axle")])
def test_derive_substitute_json_matches_model_json(capsys, scenario, preset):
    assert main(["model", scenario, "--json"]) == 0
    numeric = json.loads(capsys.readouterr().out)
    assert main(["derive", preset, "--substitute", scenario, "--json"]) == 0
    symbolic = json.loads(capsys.readouterr().out)
    for key in ("inputs", "outputs"):
        assert symbolic[key] == numeric[key]
    assert len(symbolic["states"]) == len(numeric["states"])
    # The modal coordinates differ between the routes; the transfer functions must not
    # (continuous and Tustin-discretised), compared on a grid from 0.1 to 200 Hz.
    grid = np.geomspace(0.1, 200.0, 25)
    for section in ("continuous", "discrete"):
        H_numeric = _frequency_response(numeric, section, grid)
        H_symbolic = _frequency_response(symbolic, section, grid)
        np.testing.assert_allclose(H_symbolic, H_numeric, rtol=1e-7, atol=1e-9 * np.max(np.abs(H_numeric)))


def test_derive_prints_matrices(capsys):
    assert main(["derive", "sprung-mass"]) == 0
    assert "A_c" in capsys.readouterr().out
    assert main(["derive", "sprung-mass", "--latex"]) == 0
    assert "\\frac" in capsys.readouterr().out


def test_derive_rejects_mismatched_scenario(capsys):
    assert main(["derive", "two-axle", "--substitute", "paper-sprung-mass", "--json"]) == 2
    assert "sprung-mass" in capsys.readouterr().err


def test_unobservable_sensor_set_fails_cleanly_before_the_simulation(tmp_path, capsys, monkeypatch):
    # Two-axle truck with the body accelerometer only: one constant combination of the two
    # contact accelerations is invisible (PBH rank 9 of 10); the check comes before the simulation.
    import vbitools.pipeline.estimate

    def no_simulation(*args, **kwargs):
        raise AssertionError("simulated although the sensor set cannot be estimated from")

    monkeypatch.setattr(vbitools.pipeline.estimate, "simulate", no_simulation)   # where the pipeline calls it
    out = tmp_path / "est.npz"
    assert main(["estimate", "paper-two-axle", "--set", 'sensors.accelerations=["body"]',
                 "--set", "sensors.elongations=[]", "--out", str(out)]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("vbitools estimate: error:")
    assert "not observable (rank 9 of 10, PBH rank 9 at z = 1)" in lines[0] and "contact1_acceleration" in lines[0]
    assert "pitch_acceleration" in lines[0]      # a sensor that makes it observable
    assert not out.exists()


@pytest.mark.parametrize("command", ["estimate", "identify", "compare"])
def test_help_lists_every_registered_estimator_with_its_summary(capsys, monkeypatch, command):
    from vbitools.estimation import ESTIMATORS

    monkeypatch.setenv("COLUMNS", "400")        # one line per estimator: no wrapping to compare against
    with pytest.raises(SystemExit) as exit_info:
        main([command, "--help"])
    assert exit_info.value.code == 0
    lines = capsys.readouterr().out.splitlines()
    listed = lines[lines.index("estimators (their settings: docs/scenarios.md):") + 1:]
    assert [line.split(None, 1) for line in listed] == [[name, estimator.summary]
                                                        for name, estimator in ESTIMATORS.items()]
