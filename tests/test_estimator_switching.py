"""Switching estimators: ``--estimator NAME``, ``compare --estimators`` and studies use NAME's own defaults.

The settings of a scenario's ``[estimator]`` section belong to the method they
were written for; another method starts from its documented defaults
(``Estimator.scenario_defaults``) and the discretisation it needs
(``Estimator.discretizations``), with the ``--set estimator.KEY`` overrides on
top, checked against it.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from vbitools.cli import main
from vbitools.errors import ScenarioError
from vbitools.estimation import estimator_names, get_estimator
from vbitools.pipeline.scenario import load_scenario

#: The paper scenario's own [estimator] settings (fixed Q_u and Q_x chosen for its AKF).
PAPER_AKF = {"method": "akf", "input_variance": 1e6, "state_variance": 4e-11, "measurement_variance": "noise"}


def _without_estimator_section(tmp_path: Path) -> Path:
    """paper-two-axle as a file without its [estimator] section (and without [model])."""
    from importlib import resources

    text = resources.files("vbitools.scenarios").joinpath("paper-two-axle.toml").read_text(encoding="utf-8")
    kept = text.split("[model]")[0]
    path = tmp_path / "no-estimator.toml"
    path.write_text(kept, encoding="utf-8")
    return path


# --- the rule, on the scenario --------------------------------------------------------------------
def test_the_paper_scenario_keeps_its_own_settings():
    scenario = load_scenario("paper-two-axle")
    assert scenario["estimator"] == PAPER_AKF
    assert scenario["model"]["discretization"] == "tustin"
    assert scenario.for_estimator("akf") is scenario


@pytest.mark.parametrize("name", estimator_names())
def test_another_method_starts_from_its_own_documented_defaults(name):
    estimator = get_estimator(name)
    scenario = load_scenario("paper-two-axle", estimator=name)
    if name == "akf":
        assert scenario["estimator"] == PAPER_AKF   # the file's own method
        return
    # Exactly NAME's documented defaults: nothing of the file's AKF settings (Q_u = 1e6, Q_x = 4e-11).
    assert scenario["estimator"] == {"method": name, **estimator.scenario_defaults}
    # The file's Tustin model is kept where NAME works with it, else NAME's first choice.
    expected = "tustin" if "tustin" in estimator.discretizations else estimator.discretizations[0]
    assert scenario["model"]["discretization"] == expected
    # The same through --set estimator.method and through Scenario.for_estimator.
    assert load_scenario("paper-two-axle", [f"estimator.method={name}"]).sections == scenario.sections
    assert load_scenario("paper-two-axle").for_estimator(name).sections == scenario.sections


def test_documented_defaults_of_the_estimators_that_need_their_own():
    assert get_estimator("jis").discretizations == ("zoh",)           # no invariant zero at -1
    assert get_estimator("jis-smoother").discretizations == ("zoh",)
    assert get_estimator("dkf").discretizations == ("tustin",)        # needs a feedthrough J_d
    assert get_estimator("dkf").scenario_defaults["input_variance"] == 1.0
    assert get_estimator("aks").scenario_defaults["input_variance"] == "auto"


def test_set_estimator_settings_are_checked_against_the_chosen_method():
    scenario = load_scenario("paper-two-axle", ["estimator.input_bounds=[-5.0, 5.0]"], estimator="mhe")
    assert scenario["estimator"]["input_bounds"] == [-5.0, 5.0]
    assert scenario["estimator"]["input_variance"] == "auto" and scenario["estimator"]["state_variance"] == 0.0
    with pytest.raises(ScenarioError, match=r"estimator\.input_bounds is not a setting of estimator 'akf'"):
        load_scenario("paper-two-axle", ["estimator.input_bounds=[-5.0, 5.0]"])
    # A user's own values for the new method apply over its defaults.
    aks = load_scenario("paper-two-axle", ["estimator.input_variance=10.0", "estimator.state_variance=1e-12"],
                        estimator="aks")
    assert aks["estimator"] == {"method": "aks", "measurement_variance": "noise", "input_variance": 10.0,
                                "state_variance": 1e-12}


def test_a_scenario_without_estimator_section_gives_every_method_its_defaults(tmp_path):
    path = _without_estimator_section(tmp_path)
    scenario = load_scenario(path)
    assert scenario["estimator"]["method"] == "gplfm-smoother"
    for name in ("akf", "aks", "mhe"):
        section = load_scenario(path, estimator=name)["estimator"]
        assert section["input_variance"] == "auto" and section["measurement_variance"] == "noise"
    assert load_scenario(path, estimator="jis")["model"]["discretization"] == "zoh"
    # the recordings' default: the first-order hold (the paper files write Tustin themselves)
    assert load_scenario(path)["model"]["discretization"] == "foh"


def test_the_discretisation_rule():
    # Given with --set: kept, whatever the method (the user asked for it).
    assert load_scenario("paper-two-axle", ["model.discretization=foh"], estimator="jis")["model"][
        "discretization"] == "foh"
    assert load_scenario("paper-two-axle", ["model.discretization=zoh"], estimator="aks")["model"][
        "discretization"] == "zoh"
    # Written in the file for its own method: kept for that method, and for another that works with it ...
    foh = load_scenario("paper-two-axle", ["model.discretization=foh"]).to_dict()
    assert load_scenario(foh, estimator="aks")["model"]["discretization"] == "foh"
    # ... replaced by the one the new method needs where it does not.
    assert load_scenario(foh, estimator="jis")["model"]["discretization"] == "zoh"
    assert load_scenario(foh, estimator="dkf")["model"]["discretization"] == "tustin"
    jis_file = load_scenario("paper-two-axle", estimator="jis").to_dict()
    assert load_scenario(jis_file)["model"]["discretization"] == "zoh"
    assert load_scenario(jis_file, estimator="aks")["model"]["discretization"] == "foh"


def test_compared_estimators_share_the_overrides_that_each_takes():
    scenario = load_scenario("paper-two-axle", ["estimator.horizon=20"], compared=["akf", "mhe"])
    assert "horizon" not in scenario["estimator"]
    assert scenario.for_estimator("mhe")["estimator"]["horizon"] == 20
    assert scenario.for_estimator("aks")["estimator"]["input_variance"] == "auto"
    with pytest.raises(ScenarioError, match=r"estimator\.horizn is not a setting of any estimator compared"):
        load_scenario("paper-two-axle", ["estimator.horizn=20"], compared=["akf", "mhe"])


def test_study_runs_get_their_estimators_settings_and_share_one_simulation(tmp_path):
    from vbitools.studies.study import _group_by_scenario, load_study

    study_file = tmp_path / "study.toml"
    study_file.write_text('scenario = "paper-two-axle"\nestimators = ["akf", "jis", "mhe"]\n'
                          '[set]\n"estimator.horizon" = 20\n[grid]\n"run.speed" = [15.0, 20.0]\n', encoding="utf-8")
    runs = load_study(study_file).runs
    assert [run.estimator for run in runs] == ["akf", "jis", "mhe"] * 2
    akf, jis, mhe = runs[:3]
    assert akf.scenario["estimator"] == PAPER_AKF
    assert jis.scenario["estimator"] == {"method": "jis", "state_variance": 0.0, "measurement_variance": "noise"}
    assert jis.scenario["model"]["discretization"] == "zoh"
    assert mhe.scenario["estimator"]["horizon"] == 20 and mhe.scenario["estimator"]["input_variance"] == "auto"
    # One simulation per speed, shared by the three estimators.
    assert [[run.index for run in group] for group in _group_by_scenario(runs)] == [[0, 1, 2], [3, 4, 5]]


# --- "auto" -----------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", estimator_names())
def test_every_tuned_setting_accepts_auto(name):
    estimator = get_estimator(name)
    for key in estimator.auto_settings():
        assert load_scenario("paper-two-axle", [f'estimator.{key}="auto"'], estimator=name)[
            "estimator"][key] == "auto"


@pytest.mark.parametrize("name, key, accepted", [
    ("gplfm-smoother", "input_variance", "estimator.length_scale, estimator.force_variance"),
    ("aks", "state_variance", "estimator.input_variance"),
    ("residual", "residual_bandwidth", "estimator.input_variance, estimator.residual_variance"),
])
def test_auto_where_no_tuning_exists_is_one_line_naming_the_tuned_settings(name, key, accepted, capsys, tmp_path):
    status = main(["estimate", "paper-two-axle", "--estimator", name, "--set", f'estimator.{key}="auto"',
                   "--out", str(tmp_path / "e.csv")])
    assert status == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert f"estimator.{key}" in err and f"'auto' (tuned from the data) is accepted by {accepted}" in err


def test_auto_for_an_estimator_that_tunes_nothing_says_so(capsys, tmp_path):
    assert main(["estimate", "paper-two-axle", "--estimator", "jis", "--set", 'estimator.state_variance="auto"',
                 "--out", str(tmp_path / "e.csv")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "'jis' tunes no setting from the data" in err


# --- through the command line, on the noise-free paper record ------------------------------------------
@pytest.fixture(scope="module")
def paper_simulation(tmp_path_factory):
    """One `vbitools simulate paper-two-axle` output, shared by every estimate below."""
    path = tmp_path_factory.mktemp("switching") / "paper-two-axle.npz"
    assert main(["simulate", "paper-two-axle", "--out", str(path)]) == 0
    return path


#: Estimators whose defaults tune nothing on this scenario: quick enough for the default run (about 1 s
#: each; akf is the scenario file's own method and keeps its fixed variances).
QUICK = ("akf", "jis", "jis-smoother", "dkf")
#: The others tune Q_u or the latent force's hyperparameters by likelihood (several seconds to a
#: minute each on two cores): run with ``-m slow``.
TUNED = tuple(name for name in estimator_names() if name not in QUICK)


def _estimate(name: str, simulation: Path, tmp_path: Path, *extra: str) -> dict:
    metrics = tmp_path / f"{name}.json"
    assert main(["estimate", "paper-two-axle", "--estimator", name, "--simulation", str(simulation),
                 "--out", str(tmp_path / f"{name}.csv"), "--metrics", str(metrics), *extra]) == 0
    return json.loads(metrics.read_text())


def _check_noise_free_accuracy(name: str, document: dict) -> None:
    assert document["method"] == name
    # paper-two-axle writes the paper's Tustin: kept by every method that works with it
    needed = get_estimator(name).discretizations
    assert document["discretization"] == ("tustin" if "tustin" in needed else needed[0])
    # The paper's accuracy target, met by every estimator with its own defaults (docs/estimation.md:
    # 0.9-1.4 % per wheel, second order in the time step; the bound leaves room for other BLAS/CPUs).
    assert max(document["relative_rms_error"]) <= 0.03, document["relative_rms_error"]


@pytest.mark.parametrize("name", QUICK)
def test_noise_free_accuracy_with_the_estimators_own_defaults(name, paper_simulation, tmp_path, capsys):
    document = _estimate(name, paper_simulation, tmp_path)
    _check_noise_free_accuracy(name, document)
    assert re.search(rf"paper-two-axle: {name}, 7781 samples", capsys.readouterr().out)


@pytest.mark.slow
@pytest.mark.parametrize("name", TUNED)
def test_noise_free_accuracy_of_the_tuned_estimators_with_their_own_defaults(name, paper_simulation, tmp_path):
    _check_noise_free_accuracy(name, _estimate(name, paper_simulation, tmp_path))


def test_set_values_for_the_switched_method_reach_it(paper_simulation, tmp_path):
    # aks with the user's fixed variances (no tuning, hence quick): the metrics show the values given.
    document = _estimate("aks", paper_simulation, tmp_path, "--set", "estimator.input_variance=1e6",
                         "--set", "estimator.state_variance=4e-11")
    assert document["input_variance"] == [1e6, 1e6]
    assert max(document["relative_rms_error"]) <= 0.03


def test_a_setting_the_chosen_method_does_not_take_is_one_line_naming_it(capsys, tmp_path):
    # Refused when the scenario is loaded, before any simulation: the check is against --estimator's method.
    status = main(["estimate", "paper-two-axle", "--estimator", "aks", "--set", "estimator.input_bounds=[-5.0, 5.0]",
                   "--out", str(tmp_path / "e.csv")])
    assert status == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "estimator.input_bounds is not a setting of estimator 'aks'" in err


@pytest.mark.slow
def test_mhe_with_bounds_from_set_runs_on_the_paper_record(paper_simulation, tmp_path):
    # The command of the report, on the full record (MHE windows: about a minute on two cores).
    document = _estimate("mhe", paper_simulation, tmp_path, "--set", "estimator.input_bounds=[-5.0, 5.0]")
    assert document["method"] == "mhe" and len(document["relative_rms_error"]) == 2


#: A shorter crossing (2.5 s instead of 7.8 s) for the command paths below: same bridge, truck and road.
SHORT = ["--set", "run.entry_time=0.5", "--set", "run.tail_time=0.2"]


def test_compare_runs_each_estimator_on_the_model_it_needs(capsys):
    # One simulation, discretised for the scenario's AKF (Tustin); jis is re-discretised on ZOH for its
    # row. On the Tustin model it would ring at the Nyquist rate (hundreds of per cent).
    assert main(["compare", "paper-two-axle", "--estimators", "jis,dkf", "--json", *SHORT]) == 0
    rows = {row["name"]: row for row in json.loads(capsys.readouterr().out)["estimators"]}
    for name in ("jis", "dkf"):
        assert max(rows[name]["relative_rms_error"]) <= 0.03, rows[name]


def test_study_worker_runs_each_estimator_with_its_own_scenario(tmp_path):
    from vbitools.studies.study import _execute_runs, _group_by_scenario, load_study

    study_file = tmp_path / "study.toml"
    study_file.write_text('scenario = "paper-two-axle"\nestimators = ["akf", "jis"]\n[set]\n'
                          '"run.entry_time" = 0.5\n"run.tail_time" = 0.2\n', encoding="utf-8")
    (group,) = _group_by_scenario(load_study(study_file).runs)
    results = _execute_runs({"scenario": group[0].scenario, "methods": [run.method for run in group],
                             "scenarios": [run.scenario for run in group], "keep_arrays": False, "n_axles": 2})
    assert [result["status"] for result in results] == ["ok", "ok"], results
    # jis on the ZOH model of its own run scenario, akf on the file's Tustin model: both at the paper target
    assert [result["metrics"]["rel_rms_error"] <= 0.03 for result in results] == [True, True], results
