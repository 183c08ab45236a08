"""Scenario files: paths relative to the file, and the loader on random edits."""

from importlib import resources

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vbitools.cli import main
from vbitools.errors import ScenarioError, VbitoolsError
from vbitools.pipeline.scenario import load_scenario

_TEXT = resources.files("vbitools.scenarios").joinpath("paper-two-axle.toml").read_text(encoding="utf-8")


def _measured_road_scenario(folder, road_file="profile.txt"):
    text = _TEXT.replace('profile = "iso8608"\nclass = "A"\nseed = 1\nwavenumber_band = [0.011, 2.83]  # cycle/m',
                         f'profile = "measured"\nfile = "{road_file}"')
    assert 'profile = "measured"' in text
    path = folder / "case.toml"
    path.write_text(text, encoding="utf-8")
    return path


def _write_profile(path, amplitude=0.002):
    x = np.linspace(-200.0, 400.0, 6001)
    path.write_text("\n".join(f"{float(xi)!r},{float(amplitude * np.sin(xi / 3.0))!r}" for xi in x) + "\n")


def test_road_file_is_relative_to_the_scenario_file(tmp_path, monkeypatch):
    folder = tmp_path / "experiment"
    folder.mkdir()
    _write_profile(folder / "profile.txt")
    scenario_path = _measured_road_scenario(folder)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)                 # no profile.txt here
    scenario = load_scenario(scenario_path)
    assert scenario["road"]["file"] == str(folder / "profile.txt")
    # r(x) = 0.002 sin(x/3) read from the file next to the scenario (spline of a 0.1 m grid)
    np.testing.assert_allclose(scenario.road_profile().elevation(np.array([1.5, 10.0])),
                               0.002 * np.sin(np.array([1.5, 10.0]) / 3.0), atol=1e-9)


def test_road_file_given_with_set_is_relative_to_the_working_folder(tmp_path, monkeypatch):
    folder = tmp_path / "experiment"
    folder.mkdir()
    _write_profile(folder / "profile.txt")
    _write_profile(tmp_path / "other.txt", amplitude=0.004)
    scenario_path = _measured_road_scenario(folder)
    monkeypatch.chdir(tmp_path)
    scenario = load_scenario(scenario_path, ["road.file=other.txt"])
    assert scenario["road"]["file"] == "other.txt"
    np.testing.assert_allclose(scenario.road_profile().elevation(np.array([1.5])), 0.004 * np.sin(0.5), atol=1e-9)


def test_absolute_road_file_is_kept(tmp_path):
    _write_profile(tmp_path / "profile.txt")
    folder = tmp_path / "sub"
    folder.mkdir()
    path = _measured_road_scenario(folder, road_file=str(tmp_path / "profile.txt"))
    assert load_scenario(path)["road"]["file"] == str(tmp_path / "profile.txt")


def test_road_file_with_nan_is_a_one_line_error(tmp_path, capsys):
    (tmp_path / "profile.txt").write_text("0,0\n1,nan\n2,0\n3,0\n4,0\n5,0\n6,0\n")
    path = _measured_road_scenario(tmp_path)
    status = main(["simulate", str(path), "--out", str(tmp_path / "s.npz")])
    err = capsys.readouterr().err
    assert status == 2 and len(err.splitlines()) == 1 and "Traceback" not in err, err


def test_road_file_that_is_not_utf8_is_a_one_line_error(tmp_path, capsys):
    (tmp_path / "profile.txt").write_bytes(b"0,0\n1,\xff\xfe\n")
    path = _measured_road_scenario(tmp_path)
    status = main(["simulate", str(path), "--out", str(tmp_path / "s.npz")])
    err = capsys.readouterr().err
    assert status == 2 and len(err.splitlines()) == 1 and "Traceback" not in err, err


# --- random edits ------------------------------------------------------------------------
_LINES = _TEXT.splitlines()
_REPLACEMENTS = ["", "=", "[", "]", '"', "-1", "1e400", "nan", "inf", "[1, 2]", '["a"]', "{}", "true", "0",
                 "x = 1", "[bridge]", "[nosuch]", "elements = 0", "length = -3", 'model = "three-axle"',
                 "\ufeff", "\x00", "speed = \"fast\"", "supports = [1, 2]", "seed = -4"]


@settings(max_examples=80, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_random_edits_are_accepted_or_raise_the_projects_error(tmp_path, data):
    """On random line edits of a valid file the loader accepts or raises ScenarioError only."""
    lines = list(_LINES)
    for _ in range(data.draw(st.integers(1, 4), label="edits")):
        index = data.draw(st.integers(0, len(lines) - 1), label="line")
        kind = data.draw(st.sampled_from(["replace", "insert", "delete", "cut", "value"]), label="kind")
        text = data.draw(st.sampled_from(_REPLACEMENTS), label="text")
        if kind == "replace":
            lines[index] = text
        elif kind == "insert":
            lines.insert(index, text)
        elif kind == "delete" and len(lines) > 1:
            del lines[index]
        elif kind == "cut":
            lines[index] = lines[index][: data.draw(st.integers(0, max(len(lines[index]), 0)), label="at")]
        elif "=" in lines[index]:
            lines[index] = lines[index].split("=", 1)[0] + "= " + text
    path = tmp_path / "edited.toml"
    path.write_bytes("\n".join(lines).encode("utf-8", errors="surrogatepass"))
    try:
        scenario = load_scenario(path)
    except ScenarioError as error:
        assert str(error) and "\n" not in str(error)
        return
    # An accepted scenario builds, or its builders raise a ValueError that names the problem.
    for build in (scenario.vehicle_model, scenario.bridge_model, scenario.run_settings, scenario.road_profile):
        try:
            build()
        except ValueError as error:
            assert str(error) and "\n" not in str(error)


@pytest.mark.parametrize("text, fragment", [
    ("", "empty"),
    ("   \n\n", "empty"),
    ("name = 'x'\n[bridge\n", "invalid TOML"),
])
def test_degenerate_files(tmp_path, text, fragment):
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(VbitoolsError, match=fragment):
        load_scenario(path)
