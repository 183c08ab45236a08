"""The end of a study says how many runs are poor, failed or without an identified frequency; its figure marks them."""

import math

import numpy as np
import pytest

from vbitools.executors import SerialExecutor
from vbitools.studies.study import POOR_ERROR, Study, StudyReport, count_runs, read_results, run_study


def _row(error, f1=4.1, status="ok", estimator="akf", speed=10.0):
    return {"status": status, "rel_rms_error": error, "identified_f1": f1, "frequency_error_f1": f1 / 4.165 - 1,
            "estimator": estimator, "run.speed": speed}


ROWS = [_row(0.01), _row(0.2, f1=math.nan), _row(0.8), _row(5.79, f1=math.nan, speed=20.0),
        _row(math.nan, math.nan, status="failed", speed=20.0)]


def test_counts_of_poor_failed_and_not_identified_runs():
    counts = count_runs(ROWS)
    # poor: error above POOR_ERROR (0.8 and 5.79); not identified: ok runs with an empty f1 (0.2 and 5.79)
    assert (counts.total, counts.failed, counts.poor, counts.not_identified) == (5, 1, 2, 2)
    assert counts.worst_error == pytest.approx(5.79)
    assert counts.line() == "2 of 5 poor (worst-wheel error above 50 %, up to 579 %), 1 failed, 2 with f1 not identified"
    # the raw rows of the table (strings, empty = missing) count the same
    raw = [{key: ("" if isinstance(v, float) and math.isnan(v) else str(v)) for key, v in row.items()} for row in ROWS]
    assert count_runs(raw) == counts


def test_the_summary_line_ends_with_the_counts(tmp_path):
    report = StudyReport(folder=tmp_path, total=5, resumed=0, ran=5, failed=1, elapsed=1.0, executor="this process",
                         complete=True, first_error="ParameterError: x", counts=count_runs(ROWS))
    line = report.summary_line()
    assert line.startswith("study complete: 5 runs") and len(line.splitlines()) == 1
    assert line.endswith("2 of 5 poor (worst-wheel error above 50 %, up to 579 %), 1 failed (first: "
                         "ParameterError: x), 2 with f1 not identified")


def test_the_figure_marks_poor_and_not_identified_runs():
    from vbitools.plotting import plot_study_summary

    figure = plot_study_summary(ROWS, keys=["run.speed"], poor_error=POOR_ERROR)
    title = figure._suptitle.get_text()
    assert "2 poor" in title and "2 with f1 not identified" in title and "1 failed" in title
    error_axis, frequency_axis = figure.axes[:2]
    # poor runs ringed: one ring marker per poor run in the error panel
    rings = [line for line in error_axis.lines if line.get_markerfacecolor() == "none"]
    assert len(rings) == 1 and np.count_nonzero(np.isfinite(rings[0].get_ydata())) == 2
    # the not-identified runs are drawn (crosses on the top edge), not dropped
    crosses = [line for line in frequency_axis.lines if line.get_marker() == "x"]
    assert len(crosses) == 1 and sorted(crosses[0].get_xdata()) == [10.0, 20.0]
    import matplotlib.pyplot as plt

    plt.close(figure)


SHORT = {"run.entry_time": 0.3, "run.tail_time": 0.2, "run.time_step": 2e-3}


def test_a_study_reports_its_poor_runs(tmp_path, capsys):
    # 1 % noise with the paper's fixed Q_lambda = 1e6: hundreds of % error (docs/estimation.md); noise-free: ~1 %
    study = Study(scenario="paper-two-axle", grid={"sensors.noise": [0.0, 0.01]}, fixed=SHORT)
    report = run_study(study, tmp_path, executor=SerialExecutor(), figure=False)
    rows = read_results(tmp_path)
    assert report.counts == count_runs(rows)
    assert report.counts.poor == 1 and rows[1]["rel_rms_error"] > POOR_ERROR > rows[0]["rel_rms_error"]
    assert "1 of 2 poor" in report.summary_line()
    from vbitools.cli import main

    assert main(["study", "--summary", str(tmp_path)]) == 0
    assert "1 of 2 poor" in capsys.readouterr().out.splitlines()[1]
