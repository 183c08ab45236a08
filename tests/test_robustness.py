"""Results that are never silently wrong: sound defaults, warnings, inputs that are refused.

Each case runs the command line in a subprocess (as a user would) or the API,
and asserts the exit status, the named field or the warning text, and that no
traceback is printed.
"""

from __future__ import annotations

import contextlib
import io
import json
import re
import subprocess
import tomllib
import warnings
from importlib import resources

import numpy as np
import pytest

from vbitools.cli import main
from vbitools.errors import ParameterError
from vbitools.estimation import estimate
from vbitools.estimation.quality import PoorEstimateWarning, estimate_quality
from vbitools.estimation.tuning import TuningBoundaryWarning
from vbitools.modelling.contact_point import contact_point_model, discretize
from vbitools.pipeline.scenario import ScenarioError, load_scenario
from vbitools.physics.vehicles import two_axle


def run_cli(*argv):
    """The command in this process, its output captured as a user sees it.

    ``main`` shows warnings as ``vbitools: warning: ...`` lines on stderr and prints a bug's traceback
    there (status 1), as the installed command does; in-process saves a Python start per test (the
    real process's behaviour is covered by tests/test_cli_errors.py).
    """
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        status = main([str(arg) for arg in argv])
    return subprocess.CompletedProcess(["vbitools", *argv], status, stdout.getvalue(), stderr.getvalue())


def run_main(capsys, *argv):
    """The command in this process (for the one-line errors; cheaper than a subprocess)."""
    from vbitools.cli import main

    status = main(list(argv))
    captured = capsys.readouterr()
    return status, captured.out, captured.err


def paper_scenario_without_estimator(name="paper-two-axle") -> dict:
    data = tomllib.loads(resources.files("vbitools.scenarios").joinpath(f"{name}.toml").read_text())
    del data["estimator"]
    return data


def write_toml(path, data: dict) -> None:
    """A small TOML writer for the scenario tables used here (numbers, strings, lists)."""
    def value(item):
        if isinstance(item, str):
            return json.dumps(item)
        if isinstance(item, bool):
            return "true" if item else "false"
        if isinstance(item, list):
            return "[" + ", ".join(value(entry) for entry in item) + "]"
        return repr(item)

    lines = [f"{key} = {value(item)}" for key, item in data.items() if not isinstance(item, dict)]
    for section, table in data.items():
        if isinstance(table, dict):
            lines.append(f"[{section}]")
            lines += [f"{key} = {value(item)}" for key, item in table.items()]
    path.write_text("\n".join(lines) + "\n")


# --- defaults and the paper scenarios ---------------------------------------------------------------


def test_defaults_are_likelihood_tuning_and_a_smoother():
    scenario = load_scenario(paper_scenario_without_estimator())
    settings = scenario["estimator"]
    assert settings["method"] == "gplfm-smoother"
    # Its hyperparameters are left to the estimator, whose defaults are maximum likelihood.
    from vbitools.estimation import get_estimator
    own = get_estimator("gplfm-smoother").settings
    assert "length_scale" not in settings and own["length_scale"].default == "auto"
    assert own["force_variance"].default == "auto"
    assert settings["state_variance"] == 0.0 and settings["measurement_variance"] == "noise"
    # The AKF defaults still apply where the method takes them.
    akf = load_scenario({**paper_scenario_without_estimator(), "estimator": {"method": "aks"}})["estimator"]
    assert akf == {"method": "aks", "input_variance": "auto", "state_variance": 0.0, "measurement_variance": "noise"}


@pytest.mark.parametrize("name", ["paper-sprung-mass", "paper-two-axle"])
def test_paper_scenarios_keep_the_papers_fixed_akf_settings(name):
    # `vbitools reproduce` runs these: the AKF with fixed variances of the paper's Figs. 4-6.
    settings = load_scenario(name)["estimator"]
    assert settings["method"] == "akf" and settings["input_variance"] == 1e6
    assert settings["state_variance"] == 4e-11


def test_noisy_two_axle_with_default_estimator_settings(tmp_path):
    # paper-two-axle with 2 % sensor noise and the default estimator settings, within 15 %.
    # With the paper's fixed settings the error is 585 %. Measured with the defaults (the latent force
    # smoother, length scale and variance by likelihood): 8.4 % (seed 0); the tuned AKF smoother gives 15.4 %.
    scenario = tmp_path / "noisy.toml"
    write_toml(scenario, paper_scenario_without_estimator())
    metrics = tmp_path / "m.json"
    proc = run_cli("estimate", str(scenario), "--set", "sensors.noise=0.02", "--out", str(tmp_path / "e.npz"),
                   "--metrics", str(metrics))
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr and "warning" not in proc.stderr
    document = json.loads(metrics.read_text())
    assert document["method"] == "gplfm-smoother"
    assert max(document["relative_rms_error"]) <= 0.15
    assert document["estimate_quality"]["tuned"] is True


def test_papers_fixed_settings_with_noisy_sensors_warn(tmp_path):
    # 1 % noise with input_variance = 1e6: 412 % error before, in silence. The estimate alternates from
    # sample to sample (roughness 1.93 against 0.27 for the actual contact acceleration).
    proc = run_cli("estimate", "paper-two-axle", "--set", "sensors.noise=0.01", "--set", "run.entry_time=2.0",
                   "--out", str(tmp_path / "e.npz"))
    assert proc.returncode == 0
    assert re.search(r"vbitools: warning: the contact[01]_acceleration estimate is dominated by noise", proc.stderr)
    assert 'estimator.input_variance = "auto"' in proc.stderr
    assert "Traceback" not in proc.stderr


def test_noise_free_paper_run_does_not_warn():
    from vbitools.pipeline.estimate import run_estimation

    with warnings.catch_warnings():
        warnings.simplefilter("error", PoorEstimateWarning)
        outcome = run_estimation(load_scenario("paper-two-axle", ["run.entry_time=2.0"]))
    assert max(outcome.metrics["estimate_quality"]["roughness"]) < 0.5


# --- the quality figures ----------------------------------------------------------------------------


def _two_axle_system():
    vehicle = two_axle()
    model = contact_point_model(vehicle, accelerations=vehicle.dof_names, elongations=vehicle.suspension_names)
    return discretize(model, 1e-3)


def test_roughness_of_white_noise_and_of_a_slow_sine():
    # Closed forms: RMS(diff)/RMS is sqrt(2) for white noise and 2 sin(pi f dt) for a sine.
    class Result:
        pass

    rng = np.random.default_rng(3)
    n = 20000
    time = np.arange(n) * 1e-3
    result = Result()
    result.time = time
    result.input_estimate = np.column_stack([rng.normal(size=n), np.sin(2 * np.pi * 10.0 * time)])
    result.input_std = np.full((n, 2), np.nan)
    result.innovations = np.zeros((n, 1))
    result.input_names, result.output_names, result.details = ("a", "b"), ("y",), {}
    quality = estimate_quality(result, np.ones((n, 1)))
    np.testing.assert_allclose(quality.roughness[0], np.sqrt(2.0), rtol=0.02)
    np.testing.assert_allclose(quality.roughness[1], 2 * np.sin(np.pi * 10.0 * 1e-3), rtol=1e-3)
    assert np.isnan(quality.relative_posterior_std).all() and quality.tuned is False


def test_poor_estimate_warning_from_the_api():
    # A random-walk input seen through noisy outputs, estimated with Q_lambda 1e8 times too large.
    system = _two_axle_system()
    rng = np.random.default_rng(5)
    n = 3000
    u = np.cumsum(rng.normal(scale=0.05, size=(n, 2)), axis=0)
    import control

    y = control.forced_response(system, U=u.T).outputs.T
    y = y + 0.02 * np.std(y, axis=0) * rng.normal(size=y.shape)
    variance = (0.02 * np.std(y, axis=0)) ** 2
    from vbitools.estimation.quality import warn_if_poor_estimate

    poor = estimate(system, y, method="akf", input_variance=1e6, measurement_variance=variance)
    with pytest.warns(PoorEstimateWarning, match="dominated by noise.*input_variance is too large"):
        warn_if_poor_estimate(poor, y)
    # An estimator without an input model (JIS on this Tustin model rings at the Nyquist rate) gets
    # advice that fits it, not a setting it does not have.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        ringing = estimate(system, y, method="jis", measurement_variance=variance)
    with pytest.warns(PoorEstimateWarning, match="estimator 'jis' has no input model"):
        warn_if_poor_estimate(ringing, y)
    good = estimate(system, y, method="aks", input_variance=0.0025, measurement_variance=variance)
    with warnings.catch_warnings():
        warnings.simplefilter("error", PoorEstimateWarning)
        quality = warn_if_poor_estimate(good, y)
    assert np.all(quality.roughness < 1.0)


# --- the input-variance search ending on its boundary ------------------------------------------------


def test_auto_input_variance_on_a_short_record_warns():
    system = _two_axle_system()
    y = np.random.default_rng(0).normal(scale=1e-3, size=(10, 6))
    with pytest.warns(TuningBoundaryWarning, match="lower end of its search range.*give input_variance explicitly"):
        estimate(system, y, method="aks", input_variance="auto", measurement_variance=1e-6)


def test_an_all_missing_record_is_refused_before_tuning():
    # a record without one measured sample says nothing about anything: refused before the search runs
    system = _two_axle_system()
    y = np.full((200, 6), np.nan)
    with pytest.raises(ParameterError, match="measurements holds no sample that is a number"):
        estimate(system, y, method="aks", input_variance="auto", measurement_variance=1e-6)


def test_auto_input_variance_on_a_smooth_road_warns_in_the_cli(tmp_path):
    # No roughness: the contact acceleration is the bridge's alone, and the likelihood keeps rising
    # towards the smallest input variance of the grid (1e-10).
    proc = run_cli("estimate", "paper-two-axle", "--set", "road.profile=smooth", "--set",
                   "estimator.input_variance='auto'", "--set", "run.entry_time=2.0", "--out", str(tmp_path / "e.npz"))
    assert proc.returncode == 0
    assert "vbitools: warning: auto input_variance ended on the lower end of its search range" in proc.stderr
    assert "Traceback" not in proc.stderr


# --- keys that were accepted and ignored -------------------------------------------------------------


@pytest.mark.parametrize("override, field", [
    ("estimator.initial_input_variance=1.0", "estimator.initial_input_variance"),
    ("estimator.horizon=50", "estimator.horizon"),
    ("road.amplitude=0.01", "'amplitude'"),
    ("road.spline_degree=3", "'spline_degree'"),
])
def test_keys_that_do_not_apply_are_errors(tmp_path, capsys, override, field):
    status, _, err = run_main(capsys, "simulate", "paper-two-axle", "--set", override, "--out",
                              str(tmp_path / "s.npz"))
    assert status == 2
    assert field in err and len(err.strip().splitlines()) == 1
    assert "Traceback" not in err and not (tmp_path / "s.npz").exists()


@pytest.mark.parametrize("argv, flag", [
    (["--profile", "smooth", "--amplitude", "0.5"], "--amplitude 0.5 applies to --profile sine, not smooth"),
    (["--profile", "sine", "--class", "C"], "--class C applies to --profile iso8608, not sine"),
    (["--profile", "iso8608", "--wavelength", "3"], "--wavelength 3.0 applies to --profile sine"),
    (["--profile", "sine", "--seed", "4"], "--seed 4 applies to --profile iso8608"),
])
def test_road_command_options_of_another_profile_are_errors(tmp_path, capsys, argv, flag):
    out = tmp_path / "r.npz"
    status, _, err = run_main(capsys, "road", *argv, "--out", str(out))
    assert status == 2 and flag in err and len(err.strip().splitlines()) == 1
    assert "Traceback" not in err and not out.exists()


def test_derive_set_without_substitute_is_an_error(capsys):
    status, out, err = run_main(capsys, "derive", "two-axle", "--set", "vehicle.body_mass=5000")
    assert status == 2
    assert "--set vehicle.body_mass=5000 needs --substitute SCENARIO" in err
    assert "Traceback" not in err and out == ""


@pytest.mark.parametrize("override, message", [
    ('bridge.length="30"', "bridge.length must be int or float (m), got '30'"),
    ('vehicle.body_mass="4480"', "vehicle.body_mass must be a number (kg), got '4480'"),
    ('vehicle.axle_masses=["800", 710]', "vehicle.axle_masses[0] must be a number (kg), got '800'"),
    ("vehicle.axle_masses=[true, 710.0]", "vehicle.axle_masses[0] must be a number (kg), got True"),
    ('road.wavenumber_band=["0.011", 2.83]', "road.wavenumber_band[0] must be a number (cycle/m), got '0.011'"),
    ('road.seed="1"', "road.seed must be int, got '1'"),
    ('run.speed="20"', "run.speed must be int or float (m/s), got '20'"),
    ('sensors.noise="0.01"', "sensors.noise must be int or float"),
    ('model.contact_mass="1e-3"', "model.contact_mass must be int or float (kg)"),
    ('bridge.supports=[{position="0", kind="pinned"}]', "bridge.supports[0].position must be a number (m)"),
    ('bridge.damping_modes=["1", 2]', "bridge.damping_modes[0] must be a number"),
    ('estimator.input_variance="1e6"', "estimator.input_variance must be 'auto' or a number"),
    ('estimator.state_variance=["1e-11", 0]', "estimator.state_variance[0] must be a number"),
])
def test_strings_where_numbers_belong_are_rejected_alike(override, message):
    with pytest.raises(ScenarioError) as error:
        load_scenario("paper-two-axle", [override])
    assert message in str(error.value)


@pytest.mark.parametrize("override, message", [
    ('vehicle.axle_masses=["800", 710]', "vehicle.axle_masses[0] must be a number (kg), got '800'"),
    ('bridge.supports=[{position="0", kind="pinned"}]', "bridge.supports[0].position must be a number (m)"),
])
def test_strings_where_numbers_belong_give_one_line_in_the_cli(capsys, override, message):
    status, _, err = run_main(capsys, "model", "paper-two-axle", "--set", override)
    assert status == 2 and message in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


# --- warnings about the sampling, the mesh and the mid-span -------------------------------------------


def test_road_sampled_below_its_nyquist_wavenumber_warns():
    from vbitools.physics.road import SineRoad, UndersampledRoadWarning, iso8608_road, warn_if_undersampled

    # A 0.05 m sine sampled every 0.05 m reads as zero everywhere: the warning names the limit 0.025 m.
    with pytest.warns(UndersampledRoadWarning, match="use a spacing <= 0.025 m"):
        assert warn_if_undersampled(SineRoad(0.01, 0.05), 0.05)
    with pytest.warns(UndersampledRoadWarning, match="Nyquist wavenumber 10 cycle/m"):
        warn_if_undersampled(iso8608_road("A", seed=1, wavenumber_band=(0.01, 20.0)), 0.05)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UndersampledRoadWarning)
        assert not warn_if_undersampled(iso8608_road("A", seed=1), 0.05)        # 2.83 < 10 cycle/m


def test_road_command_warns_when_its_spacing_aliases_the_profile(tmp_path):
    out = tmp_path / "r.npz"
    proc = run_cli("road", "--profile", "sine", "--amplitude", "0.01", "--wavelength", "0.05", "--dx", "0.05",
                   "--length", "10",
                   "--out", str(out))
    assert proc.returncode == 0 and out.exists()
    assert "vbitools: warning: the road's shortest wavelength 0.05 m" in proc.stderr
    assert "Traceback" not in proc.stderr


def _paper_parts(overrides=()):
    scenario = load_scenario("paper-two-axle", ["run.entry_time=0.2", "run.tail_time=0.0", *overrides])
    return scenario.bridge_model(), scenario.vehicle_model(), scenario.road_profile(), scenario.run_settings()


def test_road_excitation_above_the_sampling_nyquist_frequency_warns():
    from vbitools.simulation.coupled import UnresolvedInputWarning, simulate

    # 40 m/s over the 0.353 m shortest ISO wavelength (2.83 cycle/m) is 113 Hz, above 100 Hz at a 5 ms step.
    with pytest.warns(UnresolvedInputWarning, match="113.2 Hz, above the sampling Nyquist frequency 100 Hz"):
        simulate(*_paper_parts(["run.time_step=0.005", "run.speed=40.0"]))


def test_a_mesh_too_coarse_for_the_first_mode_warns():
    from vbitools.simulation.coupled import UnresolvedInputWarning, simulate

    # One Hermite element: f1 = 4.62 Hz against 4.165 Hz (pi/(2 L^2) sqrt(EI/m), Euler-Bernoulli).
    with pytest.warns(UnresolvedInputWarning, match="bridge.elements = 1 is too coarse.*10.6 %"):
        simulate(*_paper_parts(["bridge.elements=1"]))


def test_the_paper_run_gives_no_sampling_or_mesh_warning():
    from vbitools.simulation.coupled import UnresolvedInputWarning, simulate

    with warnings.catch_warnings():
        warnings.simplefilter("error", UnresolvedInputWarning)
        simulate(*_paper_parts())


def test_a_support_at_mid_span_is_reported(tmp_path):
    out = tmp_path / "s.npz"
    proc = run_cli("simulate", "paper-two-axle", "--set", "bridge.supports=[{position=0.0},{position=15.0},"
                   "{position=30.0}]", "--set", "run.entry_time=0.2", "--out", str(out))
    assert proc.returncode == 0 and out.exists()
    assert "vbitools: warning: the bridge's mid-span (x = 15 m) is a pinned support" in proc.stderr
    assert "Traceback" not in proc.stderr
