"""Results that look fine but are not: declared-against-observed noise, unit mistakes in recordings, ringing."""

import warnings

import numpy as np
import pytest

from vbitools.estimation import RingingWarning, estimate
from vbitools.estimation.diagnostics import RINGING_LIMIT, ringing_energy, warn_if_ringing_estimate
from vbitools.estimation.quality import NoiseMismatchWarning, noise_consistency, warn_if_noise_contradicts
from vbitools.measured import ImplausibleRecordingWarning, Recording, check_plausibility
from vbitools.model import contact_point_model, discretize
from vbitools.scenario import load_scenario
from vbitools.simulation import simulate
from vbitools.vehicles import two_axle
from vbitools.workflow import estimate_recording

# The docs' truck.toml (docs/measured-data.md): noise = 0 and a fixed Q_lambda.
DOCS_TRUCK = {
    "name": "my-truck",
    "vehicle": {"model": "two-axle", "body_mass": 4480.0, "pitch_inertia": 5520.0, "axle_masses": [800.0, 710.0],
                "suspension_stiffness": [798e3, 798e3], "suspension_damping": [46.42e3, 46.42e3],
                "tyre_stiffness": [702e3, 702e3], "tyre_damping": [1.6e3, 1.6e3], "axle_distances": [2.6, 3.0]},
    "sensors": {"accelerations": ["body", "pitch", "axle0", "axle1"], "elongations": ["suspension0", "suspension1"],
                "noise": 0.0},
    "model": {"discretization": "tustin"},
    "estimator": {"method": "akf", "input_variance": 1e6, "state_variance": 4e-11, "measurement_variance": "noise"},
}


def _scenario(noise=0.0, **estimator):
    data = {key: dict(value) if isinstance(value, dict) else value for key, value in DOCS_TRUCK.items()}
    data["sensors"]["noise"] = noise
    data["estimator"].update(estimator)
    return load_scenario(data, required_sections=("vehicle",))


@pytest.fixture(scope="module")
def crossing():
    """A short paper-two-axle crossing (about 3.8 s at 1 ms) and its six sensor channels."""
    scenario = load_scenario("paper-two-axle", ["run.entry_time=1.5", "run.tail_time=0.5"])
    run = simulate(scenario.bridge_model(), scenario.vehicle_model(), scenario.road_profile(), scenario.run_settings())
    names = [f"{dof}_acceleration" for dof in run.vehicle_dofs] + [f"{s}_elongation" for s in run.suspension_names]
    values = np.column_stack([run.vehicle_acceleration, run.suspension_elongation])
    return run, names, values


def _noisy(values, level, seed=1):
    rng = np.random.default_rng(seed)
    return values + level * np.sqrt(np.mean(values ** 2, axis=0)) * rng.normal(size=values.shape)


def _recording(run, names, values):
    return Recording(time=run.time, channels={name: values[:, i] for i, name in enumerate(names)})


# --- declared against observed noise ---------------------------------------------------------------

def _random_walk_case(seed):
    """A random-walk input through the two-axle model, 2 % white noise: the filter's model holds exactly."""
    import control

    vehicle = two_axle()
    system = discretize(contact_point_model(vehicle, accelerations=vehicle.dof_names,
                                            elongations=vehicle.suspension_names), 1e-3)
    rng = np.random.default_rng(seed)
    n, q = 3000, 0.05 ** 2
    u = np.cumsum(rng.normal(scale=np.sqrt(q), size=(n, 2)), axis=0)
    y = control.forced_response(system, U=u.T).outputs.T
    std = 0.02 * np.std(y, axis=0)
    return system, y + std * rng.normal(size=y.shape), q, std ** 2


def test_innovations_of_a_correct_model_are_consistent_and_do_not_warn():
    system, y, q, variance = _random_walk_case(seed=7)
    result = estimate(system, y, method="akf", input_variance=q, measurement_variance=variance)
    with warnings.catch_warnings():
        warnings.simplefilter("error", NoiseMismatchWarning)
        check = warn_if_noise_contradicts(result, system, y, skip_time=0.5)
    # Declared = actual: N mean(z^2) is chi-square(N); its mean 1 has std sqrt(2/N) (N = 2500, so 0.028):
    # within 5 std, and the noise ratio at least the lower limit (innovation variance >= noise variance).
    np.testing.assert_allclose(check.normalised_innovation, 1.0, atol=5 * np.sqrt(2 / 2500))
    assert np.all(check.noise_ratio >= check.lower_limit)
    assert np.all(np.abs(check.lag_one_correlation) < 5 / np.sqrt(2500))


@pytest.mark.parametrize("factor, fragment", [(1e-4, "larger than the declared model allows"),
                                              (25.0, "smaller than the declared sensor noise")])
def test_declared_noise_far_from_the_actual_warns_with_the_numbers(factor, fragment):
    system, y, q, variance = _random_walk_case(seed=7)
    result = estimate(system, y, method="akf", input_variance=q, measurement_variance=factor * variance)
    with pytest.warns(NoiseMismatchWarning, match=fragment) as caught:
        warn_if_noise_contradicts(result, system, y, skip_time=0.5)
    assert "false-alarm rate of 0.001" in str(caught[0].message)


def test_docs_recording_example_with_two_percent_noise_warns(crossing):
    """The docs' truck.toml (noise = 0, Q_lambda = 1e6) on a recording with 2 % noise: thousands of % error."""
    run, names, values = crossing
    recording = _recording(run, names, _noisy(values, 0.02))
    with pytest.warns(NoiseMismatchWarning, match=r"declared noise contradicts the data.*sensors.noise"):
        outcome = estimate_recording(_scenario(noise=0.0), recording)
    assert outcome.metrics["noise_consistency"]["normalised_innovation"] is not None
    # declared correctly, the same recording does not contradict its noise
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        estimate_recording(_scenario(noise=0.02), recording)
    assert not [w for w in caught if issubclass(w.category, NoiseMismatchWarning)], [str(w.message) for w in caught]


def test_noise_free_recording_declared_noise_free_does_not_warn(crossing):
    run, names, values = crossing
    with warnings.catch_warnings():
        warnings.simplefilter("error", NoiseMismatchWarning)
        warnings.simplefilter("error", ImplausibleRecordingWarning)
        estimate_recording(_scenario(noise=0.0), _recording(run, names, values))


# --- unit mistakes in recordings -------------------------------------------------------------------

def _plausibility(values, names):
    vehicle = two_axle()
    return check_plausibility(values, names, time_step=1e-3, vehicle=vehicle, accelerations=vehicle.dof_names,
                              elongations=vehicle.suspension_names, warn=False)


@pytest.mark.parametrize("noise", [0.0, 0.05, 0.1])
def test_a_correct_recording_is_plausible(crossing, noise):
    run, names, values = crossing
    check = _plausibility(_noisy(values, noise), names)
    assert check.messages == ()
    # The kinematic ratio is 1 up to the noise in the band (measured 0.96-1.02 at 10 %).
    assert all(0.85 < ratio < 1.15 for ratio in check.kinematic_ratios.values()), check.kinematic_ratios


@pytest.mark.parametrize("mistake, fragment", [
    ("gravity", "includes gravity"), ("mm", "in mm"), ("g", "in g"), ("sign", "sign is reversed")])
def test_unit_mistakes_are_named(crossing, mistake, fragment):
    run, names, values = crossing
    values = _noisy(values, 0.02)
    translational = np.array([name.endswith("_acceleration") and name != "pitch_acceleration" for name in names])
    elongation = np.array([name.endswith("_elongation") for name in names])
    acceleration = ~elongation
    if mistake == "gravity":
        values = values + 9.81 * translational
    elif mistake == "mm":
        values = values * np.where(elongation, 1000.0, 1.0)
    elif mistake == "g":
        values = values / np.where(acceleration, 9.81, 1.0)
    else:
        values = values * np.where(elongation, -1.0, 1.0)
    check = _plausibility(values, names)
    assert len(check.messages) == 1 and fragment in check.messages[0], check.messages


def test_elongations_in_mm_without_accelerations_against_the_static_deflection(crossing):
    run, names, values = crossing
    keep = [i for i, name in enumerate(names) if name.endswith("_elongation")]
    vehicle = two_axle()
    check = check_plausibility(1000.0 * values[:, keep], [names[i] for i in keep], time_step=1e-3, vehicle=vehicle,
                               accelerations=(), elongations=vehicle.suspension_names, warn=False)
    assert len(check.messages) == 1 and "static deflection" in check.messages[0]
    # static deflection of the front suspension: closed form of the two-axle truck's statics
    # (body weight shared by the lever rule, 3.0/5.6 to the front, over k_s = 798e3 N/m)
    np.testing.assert_allclose(check.static_deflections["suspension0_elongation"],
                               4480.0 * 9.81 * 3.0 / 5.6 / 798e3, rtol=2e-3)


def test_cli_names_the_mistake(crossing, tmp_path, capsys):
    from vbitools._io import save_csv
    from vbitools.cli import main

    run, names, values = crossing
    columns = {"time": run.time, **{name: values[:, i] for i, name in enumerate(names)}}
    columns["suspension0_elongation"] = 1000.0 * columns["suspension0_elongation"]
    columns["suspension1_elongation"] = 1000.0 * columns["suspension1_elongation"]
    data = save_csv(tmp_path / "recording.csv", columns)
    assert main(["estimate", "paper-two-axle", "--data", str(data), "--out", str(tmp_path / "e.csv")]) == 0
    err = capsys.readouterr().err
    assert "vbitools: warning:" in err and "appear to be in mm" in err


# --- ringing ---------------------------------------------------------------------------------------

class _Result:
    def __init__(self, estimate):
        self.time = np.arange(estimate.shape[0]) * 1e-3
        self.input_estimate = estimate
        self.input_names = tuple(f"u{i}" for i in range(estimate.shape[1]))


def test_ringing_energy_of_a_signal_with_a_nyquist_oscillation():
    # closed form: a 5 Hz sine of amplitude 1 plus (-1)^k c has ringing RMS c over signal RMS 1/sqrt(2)
    time = np.arange(4000) * 1e-3
    signal = np.sin(2 * np.pi * 5.0 * time)
    for c, warn in [(0.005, False), (0.05, True)]:
        result = _Result(np.column_stack([signal + c * (-1.0) ** np.arange(time.size)]))
        np.testing.assert_allclose(ringing_energy(result), c * np.sqrt(2.0), rtol=1e-6)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            warn_if_ringing_estimate(result)
        assert any(issubclass(w.category, RingingWarning) for w in caught) == (c * np.sqrt(2) > RINGING_LIMIT)
        assert (c * np.sqrt(2) > RINGING_LIMIT) == warn


def test_ringing_warning_fires_where_the_error_is_large_and_not_where_it_is_small(crossing):
    run, names, values = crossing
    recording = _recording(run, names, values)
    actual = run.contact_acceleration
    window = run.time >= run.time[0] + 1.0

    def error(outcome):
        e = outcome.result.input_estimate[window] - actual[window]
        return np.sqrt(np.mean(e ** 2, axis=0) / np.mean(actual[window] ** 2, axis=0))

    # Q_x = 4e-11 (the paper scenario's): about 1 % error, no ringing warning
    with warnings.catch_warnings():
        warnings.simplefilter("error", RingingWarning)
        good = estimate_recording(_scenario(), recording)
    assert np.all(error(good) < 0.03)
    # Q_x = 1e-12 (what the docs page had): the estimate rings at f_s/2, tens of % of error
    with pytest.warns(RingingWarning, match="rings at the Nyquist rate"):
        poor = estimate_recording(_scenario(state_variance=1e-12), recording)
    ringing = ringing_energy(poor.result)
    assert np.max(error(poor)) > 0.1 and np.max(ringing) > RINGING_LIMIT
    # the ringing it reports is the error it costs (both relative to the RMS; within a third)
    worst = int(np.argmax(error(poor)))
    assert 0.67 < ringing[worst] / error(poor)[worst] < 1.5


# --- the worked example of docs/measured-data.md, as written -----------------------------------------

def test_measured_data_worked_example_gives_what_the_page_says(tmp_path, monkeypatch, capsys):
    """Every block of the page's worked example in order: the TOML, the commands, the Python, the printed errors."""
    import re
    import shlex
    from pathlib import Path

    from vbitools.cli import main

    page = (Path(__file__).resolve().parents[1] / "docs" / "measured-data.md").read_text(encoding="utf-8")
    section = page[page.index("## Worked example"):page.index("## From Python")]
    blocks = re.findall(r"```(\w+)\n(.*?)```", section, re.S)
    monkeypatch.chdir(tmp_path)
    printed, expected = "", None
    for kind, text in blocks:
        if kind == "toml":
            (tmp_path / "truck.toml").write_text(text, encoding="utf-8")
        elif kind == "console":
            for line in text.splitlines():
                if line.startswith("$ vbitools "):
                    assert main(shlex.split(line[len("$ vbitools "):])) == 0, line
            capsys.readouterr()
        elif kind == "python":
            exec(compile(text, "measured-data.md", "exec"), {})
            printed = capsys.readouterr().out
        elif kind == "text" and printed and "relative RMS error" in text:
            expected = text
    assert expected is not None and printed
    stated = [float(v) for v in re.findall(r"error ([0-9.]+) %", expected)]
    got = [float(v) for v in re.findall(r"error ([0-9.]+) %", printed)]
    # The page prints three significant digits; BLAS and platform differences are far below 5 % of the error.
    assert len(got) == len(stated) == 2
    np.testing.assert_allclose(got, stated, rtol=0.05)

    # The page's identification section continues the example on the same files: the TOML block is added to
    # truck.toml, the command's table and the Python's line must show the frequencies printed on the page.
    section = page[page.index("## Identifying the bridge from recordings"):page.index("## Simulation files with gaps")]
    blocks = re.findall(r"```(\w+)\n(.*?)```", section, re.S)
    shown = {}
    for kind, text in blocks:
        if kind == "toml":
            with open(tmp_path / "truck.toml", "a", encoding="utf-8") as toml:
                toml.write(text)
        elif kind == "console":
            command, *table = text.splitlines()
            capsys.readouterr()
            assert main(shlex.split(command[len("$ vbitools "):])) == 0, command
            shown["table"] = ("\n".join(table), capsys.readouterr().out)
        elif kind == "python":
            capsys.readouterr()
            exec(compile(text, "measured-data.md", "exec"), {})
            shown["python"] = capsys.readouterr().out
        elif kind == "text" and "python" in shown:
            shown["python"] = (text, shown["python"])

    def numbers(text, pattern):
        return [float(v) for v in re.findall(pattern, text)]

    # Identified frequencies (column 3 of the table): the fit's optimum moves with BLAS and platform by far
    # less than 0.5 %; a mode "not found" must stay not found.
    row = r"(?m)^\s+\d\s+[0-9.]+\s+([0-9.]+|not found)"
    stated_table, printed_table = shown["table"]
    assert re.findall(row, stated_table) and [v == "not found" for v in re.findall(row, printed_table)] == \
        [v == "not found" for v in re.findall(row, stated_table)]
    found = [float(v) for v in re.findall(row, stated_table) if v != "not found"]
    np.testing.assert_allclose([float(v) for v in re.findall(row, printed_table) if v != "not found"], found,
                               rtol=0.005)
    stated_line, printed_line = shown["python"]
    np.testing.assert_allclose(numbers(printed_line, r"([0-9.]+) Hz"), numbers(stated_line, r"([0-9.]+) Hz"),
                               rtol=0.005)


# --- simulation files: the file's speed, and an "actual" that does not hold together ------------------

@pytest.fixture(scope="module")
def short_file(tmp_path_factory):
    """A 1.8 s crossing at 2 ms (fast), its overrides and its file."""
    overrides = ["run.entry_time=0.2", "run.tail_time=0.1", "run.time_step=2e-3"]
    scenario = load_scenario("paper-two-axle", overrides)
    run = simulate(scenario.bridge_model(), scenario.vehicle_model(), scenario.road_profile(), scenario.run_settings())
    path = run.save(tmp_path_factory.mktemp("short") / "run.npz")
    return run, overrides, path


def test_simulations_own_contact_acceleration_is_its_velocitys_derivative(short_file):
    from vbitools.workflow import CONTACT_TOLERANCE, _contact_derivative_ratio

    run, _, _ = short_file
    # central difference exact to (2 pi 10 Hz 2 ms)^2/6 = 0.26 % in the band; the tolerance is 1 %
    assert abs(_contact_derivative_ratio(run) - 1.0) < 0.3 * CONTACT_TOLERANCE


def test_a_file_whose_actual_was_scaled_is_refused(short_file, tmp_path, capsys):
    import dataclasses

    from vbitools.cli import main

    run, overrides, _ = short_file
    scaled = dataclasses.replace(run, contact_acceleration=1.05 * run.contact_acceleration)
    path = scaled.save(tmp_path / "scaled.npz")
    argv = ["estimate", "paper-two-axle", *sum((["--set", o] for o in overrides), []), "--simulation", str(path),
            "--out", str(tmp_path / "e.npz")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "contact_acceleration is 1.05 times the time derivative" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "e.npz").exists()


def test_run_speed_with_a_simulation_file_is_said_to_be_the_files(short_file, tmp_path, capsys):
    from vbitools.cli import main

    run, overrides, path = short_file
    argv = ["estimate", "paper-two-axle", *sum((["--set", o] for o in overrides), []), "--set", "run.speed=15",
            "--simulation", str(path), "--out", str(tmp_path / "e.npz")]
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert "run.speed = 15 m/s (the file's: 20 m/s) not used" in err
    # the file's own speed: nothing to say
    assert main(argv[:-6] + argv[-4:]) == 0
    assert "not used" not in capsys.readouterr().err
