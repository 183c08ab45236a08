"""Detectability studies (vbitools.studies.detectability): rates from resampled series of identified passes.

The resampling is checked against what it must reproduce: for the T² chart,
whose passes are independent given the baseline, the probability of an
alarm within N passes drawn from a pool is 1 - (1 - p)^N with p the fraction
of the pool's passes above the limit, computed here by charting the pool
directly. The example study file runs end to end on the paper's sprung mass
(a fraction of a second of CPU a run).
"""

import math
from pathlib import Path

import numpy as np
import pytest

from vbitools.physics.bridge import BridgeModel
from vbitools.studies.detectability import (
    DETECTABILITY_FIGURE,
    DETECTABILITY_TABLE,
    DetectabilitySettings,
    design_frequencies,
    detectability,
    pass_rows,
    plot_detectability,
)
from vbitools.errors import VbitoolsError
from vbitools.executors import SerialExecutor
from vbitools.monitoring.chart import control_chart
from vbitools.pipeline.scenario import load_scenario
from vbitools.studies.study import load_study, read_results, run_study

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "detectability_small.toml"
F0 = np.array([4.165, 16.66, 37.48])   # Hz
ZONE = {"position": 15.0, "length": 3.0, "stiffness_loss": 0.1}


def _rows(rng, n, *, drop, start=0, damage=()):
    """Study rows of n passes at 20 +- 10 deg C: f0 sqrt(1 - 0.004 (T - 20)) (1 - drop), 0.4 % scatter."""
    t = rng.uniform(10, 30, n)
    f = F0 * np.sqrt(1 - 0.004 * (t - 20))[:, None] * (1 - drop) * (1 + 0.004 * rng.normal(size=(n, 3)))
    f[rng.random((n, 3)) < 0.1] = np.nan      # a mode not found in a tenth of the passes
    return [{"run": start + k, "status": "ok", "bridge.damage": [dict(z) for z in damage],
             "bridge.temperature": float(t[k]), **{f"identified_f{j + 1}": float(f[k, j]) for j in range(3)}}
            for k in range(n)]


@pytest.fixture(scope="module")
def rows():
    rng = np.random.default_rng(11)
    return _rows(rng, 120, drop=0.0) + _rows(rng, 60, drop=0.004, start=120, damage=[ZONE])


def test_resampled_t2_detection_rate_is_that_of_independent_draws(rows):
    settings = DetectabilitySettings(monitoring_passes=(1, 3), method="t2", false_alarm_rate=0.05, series=600,
                                     false_alarm_series=2, false_alarm_passes=200)
    result = detectability(rows, settings)
    data = pass_rows(rows)
    assert result.baseline.n_passes == 60 and result.modes == (1, 2, 3)
    damaged = np.flatnonzero(np.array(data.condition) != "healthy")
    chart = control_chart(result.baseline, data.frequencies[damaged], None, data.temperature[damaged],
                          method="t2", false_alarm_rate=0.05)
    p = float(np.mean(chart.alarm))
    assert 0.1 < p < 0.9          # the drop is neither invisible nor obvious in one pass: a real check
    for entry in result.table:
        if entry["condition"] == "healthy":
            continue
        expected = 1 - (1 - p) ** entry["passes"]
        sd = math.sqrt(expected * (1 - expected) / entry["series"])
        assert abs(entry["detection_rate"] - expected) < 4 * sd, entry   # binomial spread of 600 series
        assert entry["rate_low"] <= entry["detection_rate"] <= entry["rate_high"]
        assert entry["shift_f1"] == pytest.approx(-0.004, abs=0.002)     # the mean drop, 60 passes of 0.4 %


def test_ewma_detects_the_small_drop_faster_than_t2(rows):
    # A 0.4 % drop is one standard deviation of a pass: the EWMA averages it out of the scatter.
    settings = DetectabilitySettings(monitoring_passes=(20,), series=150, false_alarm_series=2,
                                     false_alarm_passes=200)
    ewma = detectability(rows, settings)
    t2 = detectability(rows, DetectabilitySettings(**{**settings.__dict__, "method": "t2"}))
    rate = {r.settings.method: next(e["detection_rate"] for e in r.table if e["condition"] != "healthy")
            for r in (ewma, t2)}
    assert rate["ewma"] > 0.9 and rate["ewma"] > rate["t2"]
    assert 0.0 <= ewma.per_pass_false_alarm_rate < 0.2
    figure = plot_detectability(ewma)                       # detection curves and one series per condition
    assert [len(axis.lines) for axis in figure.axes] == [2 * 3, 2 * 2]   # errorbar line + 2 caps; statistic, limit


def test_bootstrap_limit_keeps_the_rates_of_gaussian_passes(rows):
    # On Gaussian passes the bootstrap limit is the closed form's within its quantile error (test of the
    # chart), so the per-pass false-alarm rate stays near the stated 0.05 (one baseline, EWMA alarms in
    # runs: 0.15 is far above what a baseline of 60 passes gives) and the 0.4 % drop is still detected.
    settings = DetectabilitySettings(monitoring_passes=(20,), series=30, false_alarm_series=2,
                                     false_alarm_passes=200, false_alarm_rate=0.05, limits="bootstrap")
    result = detectability(rows, settings)
    rate = next(e["detection_rate"] for e in result.table if e["condition"] != "healthy")
    assert rate > 0.9
    assert 0.0 <= result.per_pass_false_alarm_rate < 0.15
    with pytest.raises(VbitoolsError, match="detectability.limits"):
        DetectabilitySettings(limits="empirical")
    with pytest.raises(VbitoolsError, match="method = 'ewma'"):
        DetectabilitySettings(method="t2", limits="bootstrap")


def test_design_frequencies_leave_out_damage_and_temperature():
    scenario = load_scenario("paper-two-axle", ["bridge.temperature=30.0",
                                                "bridge.damage=[{position = 15.0, length = 3.0, "
                                                "stiffness_loss = 0.1}]"])
    design = BridgeModel(length=30.0, mass_per_length=36e3, flexural_rigidity=205e9, elements=30)
    np.testing.assert_allclose(design_frequencies(scenario, 3), design.natural_frequencies(3), rtol=1e-12)
    damaged = design_frequencies(scenario, 3, damage=[ZONE])
    # the stepped-beam values of docs/bridge.md: f1 and f3 about 1 % lower, f2 (node at mid-span) hardly
    np.testing.assert_allclose(damaged / design.natural_frequencies(3) - 1, [-0.0109, -0.0004, -0.0100],
                               atol=5e-4)


def test_settings_and_rows_are_checked(rows, tmp_path):
    with pytest.raises(VbitoolsError, match="unknown key"):
        DetectabilitySettings.from_table({"passes": [5]})
    with pytest.raises(VbitoolsError, match="monitoring_passes"):
        DetectabilitySettings(monitoring_passes=(0,))
    with pytest.raises(VbitoolsError, match="healthy"):
        detectability([row for row in rows if row["bridge.damage"]])
    study = tmp_path / "bad.toml"
    study.write_text(EXAMPLE.read_text().replace("series = 100", "series = -1"))
    with pytest.raises(VbitoolsError, match="detectability.series"):
        load_study(study)


def test_example_study_writes_the_table_and_figure(tmp_path):
    study = load_study(EXAMPLE)
    report = run_study(study, tmp_path / "out", executor=SerialExecutor(), figure=False)
    assert report.complete and report.failed == 0
    assert not (tmp_path / "out" / DETECTABILITY_FIGURE).exists()   # figure=False (drawn in another test)
    text = (tmp_path / "out" / DETECTABILITY_TABLE).read_text().splitlines()
    header = text[0].split(",")
    assert header[:5] == ["condition", "stiffness_loss", "passes", "series", "detection_rate"]
    assert len(text) == 1 + 2 * 4          # two conditions x four horizons
    assert [line.split(",")[8] for line in text[1:]] == ["2"] * 4 + ["6"] * 4   # pools: held-out, damaged
    data = pass_rows(read_results(tmp_path / "out"))
    assert data.conditions == ["healthy", "50 % over 10 m at 15 m"]
    assert data.std is None     # one axle: peak picking gives no std, and the chart uses the frequencies alone
    assert data.temperature is not None and np.ptp(data.temperature) > 5
    # the finite-element shift of the damage is in the table: the 50 % loss lowers every monitored mode
    shifts = [cell for name, cell in zip(header, text[-1].split(",")) if name.startswith("fe_shift_f")]
    assert shifts and all(float(value) < -0.01 for value in shifts)


def test_detectability_runs_identify_from_the_design_bridge(monkeypatch):
    # _identify passes the design bridge's frequencies (no damage, reference temperature) as the start of
    # the fit, instead of those of the bridge simulated, when the study is a detectability study.
    import types

    import vbitools.studies.study
    from vbitools.studies.study import _identify

    seen = []

    def fake(outcome, **options):
        seen.append(options.get("reference_frequencies"))
        return types.SimpleNamespace(identified_hz=np.zeros(3), uncertainty_hz=np.zeros(3))

    monkeypatch.setattr(vbitools.studies.study, "identify_bridge_frequencies", fake)   # where the study calls it
    scenario = load_scenario("paper-two-axle", ["bridge.temperature=30.0", "bridge.damage=[{position = 15.0, "
                                                "length = 3.0, stiffness_loss = 0.1}]"]).to_dict()
    outcome = types.SimpleNamespace(result=types.SimpleNamespace(input_estimate=np.zeros((10, 2))),
                                    scenario=scenario)
    _identify(outcome)
    _identify(outcome, design_reference=True)
    design = BridgeModel(length=30.0, mass_per_length=36e3, flexural_rigidity=205e9, elements=30)
    assert seen[0] is None
    np.testing.assert_allclose(seen[1], design.natural_frequencies(3), rtol=1e-12)


def test_a_detectability_study_has_its_own_run_ids(tmp_path):
    # Its runs identify differently, so a folder of the same study without [detectability] is not resumed.
    plain = tmp_path / "plain.toml"
    text = EXAMPLE.read_text()
    plain.write_text(text[:text.index("[detectability]")])
    with_table, without = load_study(EXAMPLE), load_study(plain)
    assert len(with_table.runs) == len(without.runs) == 12
    assert not {run.run_id for run in with_table.runs} & {run.run_id for run in without.runs}
    assert with_table.hash != without.hash


def test_passes_weighted_by_their_std_keep_the_false_alarm_rate():
    # One mode whose identification has a heavy tail that its reported std explains: a fifth of the passes
    # have a std five times the others' (errors drawn with it). Weighting standardises each pass by its own
    # std, so the per-pass false-alarm rate of held-out healthy passes stays near alpha = 0.05; the
    # unweighted chart, whose limit sees one pooled scatter, alarms in the tails (about 2.5 times as often).
    # One study's rate is that of one baseline and one held-out pool of 150 passes, whose mean errors each
    # move the EWMA by about 0.35 of its standard deviation; the average of 8 studies lies within a factor
    # of 2.5 of alpha (and the unweighted one above 1.5 times it).
    weighted, plain = [], []
    for seed in range(8):
        rng = np.random.default_rng([5, seed])
        n = 300
        t = rng.uniform(10, 30, n)
        s = np.where(rng.random(n) < 0.2, 0.10, 0.02)          # Hz
        f = 4.165 * np.sqrt(1 - 0.004 * (t - 20)) + s * rng.normal(size=n)
        rows = [{"run": k, "status": "ok", "bridge.damage": [], "bridge.temperature": float(t[k]),
                 "identified_f1": float(f[k]), "identified_std_f1": float(s[k])} for k in range(n)]
        data = pass_rows(rows, modes=1)
        assert data.std is not None
        settings = {"monitoring_passes": [10], "series": 10, "false_alarm_rate": 0.05, "false_alarm_series": 10}
        result = detectability(data, settings)
        other = detectability(data, {**settings, "weighted": False})
        assert result.baseline.weighted and not other.baseline.weighted
        weighted.append(result.per_pass_false_alarm_rate)
        plain.append(other.per_pass_false_alarm_rate)
    assert 0.02 <= np.mean(weighted) <= 0.125
    assert np.mean(plain) > 1.5 * np.mean(weighted)


def test_results_without_the_std_columns_are_read_and_resumed(tmp_path):
    # A results table of an older version (no identified_std_f<n>) is resumed: rewritten with the columns,
    # empty; and its passes are charted on the frequencies alone.
    from vbitools.studies import study as studies

    columns = studies._columns(["bridge.temperature"], 2)
    old = [name for name in columns if not name.startswith("identified_std_f")]
    assert len(old) == len(columns) - studies.IDENTIFIED_MODES
    path = tmp_path / studies.RESULTS_FILE
    path.write_text(",".join(old) + "\n" + ",".join("abc" if name == "run_id" else "0" if name == "run" else
                                                    "ok" if name == "status" else "4.1" if name == "identified_f1"
                                                    else "" for name in old) + "\n")
    table = studies._ResultsTable(path, columns)
    assert table.readable()
    loaded = table.load()["abc"]
    assert loaded["identified_f1"] == "4.1" and loaded["identified_std_f1"] == ""
    assert path.read_text().splitlines()[0].split(",") == columns
    [row] = read_results(tmp_path)
    assert math.isnan(row["identified_std_f1"])
