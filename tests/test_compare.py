"""Tests of `vbitools compare` and vbitools.pipeline.compare: several estimators on one record."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from vbitools.cli import main
from vbitools.pipeline.compare import compare_estimators
from vbitools.pipeline.estimate import run_estimation


#: The paper's fixed variances for every compared estimator (each would otherwise start from its own
#: defaults, "auto": slower, and not the paper's setting).
PAPER_VARIANCES = ["--set", "estimator.input_variance=1e6", "--set", "estimator.state_variance=4e-11"]
#: A short record: 1 s of approach (the scoring starts after the estimators' 1 s start-up,
#: vbitools.pipeline.estimate.ERROR_START), the crossing and 0.2 s after it, instead of the paper's 5 s and
#: 1 s. What the tests check (the rows, the files, the accuracy targets) does not depend on the record's
#: length, and the comparison then takes about half the time.
SHORT = ["--set", "run.entry_time=1.0", "--set", "run.tail_time=0.2"]


def test_compare_json_on_the_sprung_mass_matches_single_runs(capsys):
    from vbitools.pipeline.scenario import load_scenario

    status = main(["compare", "paper-sprung-mass", "--estimators", "akf,aks,mhe", "--json", *PAPER_VARIANCES,
                   *SHORT])
    assert status == 0
    document = json.loads(capsys.readouterr().out)
    assert [entry["name"] for entry in document["estimators"]] == ["akf", "aks", "mhe"]
    # Independent check: each row equals a separate `estimate` run of the same scenario
    # (same simulation, same sensors: the comparison adds nothing of its own).
    scenario = load_scenario("paper-sprung-mass", [*PAPER_VARIANCES[1::2], *SHORT[1::2]], estimator="aks")
    single = run_estimation(scenario, method="aks").metrics["relative_rms_error"]
    aks = document["estimators"][1]
    np.testing.assert_allclose(aks["relative_rms_error"], single, rtol=1e-12)
    for entry in document["estimators"]:
        assert entry["run_time"] > 0
        assert all(np.isfinite(entry["relative_rms_error"]))
        assert max(entry["relative_rms_error"]) <= 0.03   # paper accuracy bound, noise-free


def test_compare_writes_table_csv_and_figure_on_the_two_axle_case(tmp_path, capsys):
    out = tmp_path / "cmp"
    status = main(["compare", "paper-two-axle", "--estimators", "akf,mhe", "--out", str(out), *PAPER_VARIANCES,
                   *SHORT])
    assert status == 0
    printed = capsys.readouterr().out
    assert "akf" in printed and "mhe" in printed and "residual" in printed
    with open(out / "comparison.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert [row["estimator"] for row in rows] == ["akf", "mhe"]
    for row in rows:
        assert float(row["relative_rms_error_contact0"]) <= 0.03 and float(row["relative_rms_error_contact1"]) <= 0.03
    assert (out / "comparison.png").stat().st_size > 10_000
    assert not list(out.glob("*.tmp*"))


def test_compare_refuses_an_output_it_may_not_replace_before_any_work(tmp_path, capsys, monkeypatch):
    import vbitools.cli.compare

    out = tmp_path / "cmp"
    out.mkdir()
    (tmp_path / "elsewhere.csv").write_text("keep\n")
    (out / "comparison.csv").symlink_to(tmp_path / "elsewhere.csv")
    called = []
    monkeypatch.setattr(vbitools.cli.compare, "compare_estimators", lambda *a, **k: called.append(1))   # where the command calls it
    status = main(["compare", "paper-sprung-mass", "--estimators", "akf", "--out", str(out)])
    assert status == 2 and not called
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "symbolic link" in err
    assert (tmp_path / "elsewhere.csv").read_text() == "keep\n"


def test_compare_lists_the_whole_family_with_two_percent_noise(capsys):
    # Every registered estimator is a row of `compare` on the noisy paper two-axle case (2 % noise, short
    # record), each with finite errors, and the best within 15 % (measured: the latent force smoother, 9 %).
    from vbitools.estimation import estimator_names

    status = main(["compare", "paper-two-axle", "--set", "sensors.noise=0.02", "--json", *SHORT])
    assert status == 0
    rows = json.loads(capsys.readouterr().out)["estimators"]
    assert [row["name"] for row in rows] == list(estimator_names())
    assert all("error" not in row and None not in row["relative_rms_error"] for row in rows), rows
    assert all(np.all(np.isfinite(row["relative_rms_error"])) for row in rows)
    assert min(max(row["relative_rms_error"]) for row in rows) <= 0.15
    worst = {row["name"]: max(row["relative_rms_error"]) for row in rows}
    assert worst["gplfm-smoother"] <= 0.15   # the default estimator; measured 9 %


@pytest.mark.parametrize("argv, message", [
    (["--estimators", "akf,ukf"], "ukf"),
    (["--estimators", "akf,akf"], "twice"),
    (["--estimators", ","], "at least one"),
])
def test_compare_bad_estimator_lists_are_one_line_errors(argv, message, capsys):
    status = main(["compare", "paper-sprung-mass", *argv])
    assert status == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err and "Traceback" not in err


def test_a_failing_estimator_is_a_row_with_its_error():
    # input_bounds of the wrong shape (two pairs for the sprung mass's one wheel) is only
    # seen when the MHE runs; the other estimators still run and the row says why.
    from vbitools.pipeline.scenario import load_scenario

    scenario = load_scenario("paper-sprung-mass", ["estimator.method=mhe", "estimator.horizon=5",
                                                   "estimator.input_bounds=[[-1e3, 1e3], [-1e3, 1e3]]"])
    comparison = compare_estimators(scenario, ["akf", "mhe"])
    akf, mhe = comparison.rows
    assert akf.error == "" and "input_bounds" in mhe.error
    assert comparison.to_dict()["estimators"][1]["relative_rms_error"] == []
    assert "failed" in comparison.table()
