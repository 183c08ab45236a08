"""Parameter studies: one row per run, resumable, deterministic on every executor.

The studies here use short runs (0.5 s approach, 2 ms step: about 1300
samples). Tests of the study machinery alone (resuming, failures, the summary
table, columns) run the paper's sprung mass, about 0.2 s of CPU a run; the
tests that read the residual or the identified bridge frequencies run the
two-axle truck, about 1.5 s a run.
"""

import csv
import hashlib
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from vbitools.cli import main
from vbitools.executors import Executor, SerialExecutor
from vbitools.pipeline.scenario import load_scenario
from vbitools.studies.study import (
    RESULTS_FILE,
    Study,
    StudyError,
    load_study,
    read_results,
    run_study,
)
from vbitools.pipeline.estimate import run_estimation

SHORT = {"run.entry_time": 0.5, "run.time_step": 2e-3}
SHORT_TOML = '[set]\n"run.entry_time" = 0.5\n"run.time_step" = 2e-3\n'
GRID_2X2 = ('scenario = "paper-two-axle"\nseed = 0\n' + SHORT_TOML
            + '[grid]\n"run.speed" = [10.0, 20.0]\n"road.seed" = [1, 2]\n')
# Columns that are not a function of the run's inputs.
NOT_DETERMINISTIC = ("run_time", "cpu_time")


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def _deterministic(rows):
    return [{k: v for k, v in row.items() if k not in NOT_DETERMINISTIC} for row in rows]


def _same_rows(a, b):
    """Rows equal column by column (NaN == NaN for an empty value)."""
    assert len(a) == len(b)
    for row_a, row_b in zip(_deterministic(a), _deterministic(b)):
        assert row_a.keys() == row_b.keys()
        for key in row_a:
            x, y = row_a[key], row_b[key]
            if isinstance(x, float) and math.isnan(x):
                assert isinstance(y, float) and math.isnan(y), key
            else:
                assert x == y, (key, x, y)


class _NoExecutor(Executor):
    """Fails the test if the study tries to execute anything."""

    description = "nothing"

    def imap_unordered(self, function, items):
        raise AssertionError(f"a finished study executed {len(items)} run(s) again")


def test_grid_study_rows_and_rerun(tmp_path):
    study_file = _write(tmp_path / "grid.toml", GRID_2X2)
    out = tmp_path / "local"
    assert main(["study", str(study_file), "--out", str(out), "--workers", "2"]) == 0
    rows = read_results(out)

    # 2 x 2 grid -> 4 rows, one per combination, in run order (first key slowest).
    assert [row["run"] for row in rows] == [0, 1, 2, 3]
    assert [(row["run.speed"], row["road.seed"]) for row in rows] == [(10.0, 1), (10.0, 2), (20.0, 1), (20.0, 2)]
    assert all(row["status"] == "ok" and row["error"] == "" for row in rows)
    # One row against an independent run of the same scenario in this process: the study
    # must report exactly what run_estimation computes (same inputs, single-threaded BLAS).
    direct = run_estimation(load_scenario("paper-two-axle", [
        "run.entry_time=0.5", "run.time_step=2e-3", "run.speed=20.0", "road.seed=2"])).metrics
    row = rows[3]
    np.testing.assert_allclose([row["rel_rms_error_contact0"], row["rel_rms_error_contact1"]],
                               direct["relative_rms_error"], rtol=1e-12)
    assert row["rel_rms_error"] == max(row["rel_rms_error_contact0"], row["rel_rms_error_contact1"])
    np.testing.assert_allclose(row["residual_rel_rms_error"], direct["residual"]["relative_rms_error"], rtol=1e-12)
    # FE frequencies of the paper's bridge, f_n = n^2 pi / (2 L^2) sqrt(EI / m) = 4.165, 16.66, 37.48 Hz
    # (closed form of the simply supported beam; the 30-element model is within 0.1 %).
    np.testing.assert_allclose([row["bridge_f1"], row["bridge_f2"], row["bridge_f3"]], [4.165, 16.66, 37.48],
                               rtol=1e-3)
    # The first bridge mode is seen in the residual within the crossing's frequency resolution
    # (about 1 / 1.8 s = 0.56 Hz at 20 m/s over 30 m plus 5.6 m axle spacing).
    assert all(abs(r["frequency_error_f1"]) * r["bridge_f1"] < 0.56 for r in rows)
    assert (out / "summary.png").stat().st_size > 0

    # Re-running the finished study runs nothing and leaves the table as it was.
    before = (out / RESULTS_FILE).read_bytes()
    report = run_study(load_study(study_file), out, executor=_NoExecutor())   # fails if anything runs
    assert (report.ran, report.resumed, report.complete) == (0, 4, True)
    assert (out / RESULTS_FILE).read_bytes() == before



def test_a_dask_cluster_gives_the_rows_of_local_processes(tmp_path):
    # The same study on a Dask LocalCluster with a worker process and on this process gives
    # the same rows (the study machinery only: the sprung mass's runs are the cheapest; the runs
    # travel to another process and back, which is what a cluster of any size does).
    distributed = pytest.importorskip("distributed")
    study_file = _write(tmp_path / "grid.toml", GRID_2X2.replace("paper-two-axle", "paper-sprung-mass"))
    run_study(load_study(study_file), tmp_path / "local", executor=SerialExecutor(), figure=False)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        report = run_study(load_study(study_file), tmp_path / "dask", scheduler=cluster.scheduler_address,
                           figure=False)
    assert report.complete and report.ran == 4
    _same_rows(read_results(tmp_path / "dask"), read_results(tmp_path / "local"))


def test_sigkill_then_restart_loses_and_duplicates_nothing(tmp_path):
    # Eight runs of ~0.2 s: the kill comes within 20 ms of the second row, long before the last.
    speeds = [10.0 + i for i in range(8)]
    study_file = _write(tmp_path / "speeds.toml", 'scenario = "paper-sprung-mass"\n' + SHORT_TOML
                        + f'[grid]\n"run.speed" = {speeds}\n')
    out = tmp_path / "out"
    results = out / RESULTS_FILE
    process = subprocess.Popen([sys.executable, "-m", "vbitools.cli", "study", str(study_file), "--out", str(out),
                                "--workers", "1"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                               start_new_session=True)
    try:
        deadline = time.monotonic() + 120.0
        while time.monotonic() < deadline and process.poll() is None:
            if results.exists() and results.read_text().count("\n") >= 3:  # header + 2 rows
                break
            time.sleep(0.02)
        assert process.poll() is None, process.stderr.read().decode()
        # SIGKILL to the study and its worker process (its own process group), as a batch
        # system does when a job runs out of time.
        os.killpg(process.pid, signal.SIGKILL)
    finally:
        process.wait(timeout=30)
        process.stderr.close()
    text = results.read_text()
    written = text.splitlines()[1:]
    assert 2 <= len(written) < len(speeds)
    # A row cut short by the kill: the restart must drop it and run that run again.
    with open(results, "a") as handle:
        handle.write(written[0].replace("0,", "9,", 1)[:25])

    report = run_study(load_study(study_file), out, executor=SerialExecutor(), figure=False)
    assert report.complete and report.resumed == len(written) and report.ran == len(speeds) - len(written)
    rows = read_results(out)
    assert [row["run"] for row in rows] == list(range(len(speeds)))
    assert len({row["run_id"] for row in rows}) == len(speeds)
    assert [row["run.speed"] for row in rows] == speeds
    assert all(row["status"] == "ok" for row in rows)
    # The rows written before the kill are kept as they were (not run again).
    final = (out / RESULTS_FILE).read_text().splitlines()
    assert set(written) <= set(final)
    assert len(final) == len(speeds) + 1


def test_random_draws_are_reproducible_from_seed(tmp_path):
    random = {"sensors.noise": {"uniform": [0.0, 0.05]}, "vehicle.body_mass": {"normal": [4480.0, 200.0]},
              "road.seed": {"integers": [1, 3]}, "road.class": {"choice": ["A", "B"]}}
    study = Study(scenario="paper-two-axle", random=random, samples=50, seed=7, fixed=SHORT)
    again = Study(scenario="paper-two-axle", random=dict(reversed(list(random.items()))), samples=50, seed=7,
                  fixed=SHORT)
    other = Study(scenario="paper-two-axle", random=random, samples=50, seed=8, fixed=SHORT)
    draws = study.draws()
    assert draws == again.draws()             # same seed: same draws, whatever the key order
    assert draws != other.draws()
    # The documented recipe, computed here with numpy directly (module docstring of vbitools.studies.study).
    entropy = int.from_bytes(hashlib.sha256(b"sensors.noise").digest()[:8], "little")
    expected = np.random.default_rng(np.random.SeedSequence([7, entropy])).uniform(0.0, 0.05, size=50)
    assert draws["sensors.noise"] == [float(v) for v in expected]
    assert all(isinstance(v, int) and 1 <= v <= 3 for v in draws["road.seed"])
    assert set(draws["road.seed"]) == {1, 2, 3}   # both ends included (50 draws of 3 values)
    assert set(draws["road.class"]) == {"A", "B"}
    # More samples keep the first draws (so the finished runs are reused).
    longer = Study(scenario="paper-two-axle", random=random, samples=80, seed=7, fixed=SHORT).draws()
    assert all(longer[key][:50] == draws[key] for key in draws)
    # Every run's scenario carries its draws, and equal runs have equal ids.
    run = study.runs[17]
    assert run.scenario["vehicle"]["body_mass"] == draws["vehicle.body_mass"][17]
    assert run.scenario["road"]["class"] == draws["road.class"][17]
    assert [r.run_id for r in study.runs] == [r.run_id for r in again.runs]

    # Grid x random: sample s of the draws is used with every grid point (common random numbers).
    crossed = Study(scenario="paper-two-axle", grid={"run.speed": [10.0, 20.0]}, random=random, samples=3, seed=7,
                    fixed=SHORT)
    assert len(crossed.runs) == 6
    assert [r.values["sensors.noise"] for r in crossed.runs] == 2 * draws["sensors.noise"][:3]


def test_failed_run_is_a_row_with_its_error_and_retry(tmp_path):
    study = Study(scenario="paper-sprung-mass", grid={"run.speed": [20.0, -5.0]}, fixed=SHORT)
    report = run_study(study, tmp_path, executor=SerialExecutor(), figure=False)
    assert report.complete and report.failed == 1
    assert "1 failed (first: ParameterError: speed must be positive, got -5.0 m/s)" in report.summary_line()
    ok, failed = read_results(tmp_path)
    assert ok["status"] == "ok" and math.isfinite(ok["rel_rms_error"])
    # RunSettings' own message, on one line, with the error type.
    assert failed["status"] == "failed"
    assert failed["error"] == "ParameterError: speed must be positive, got -5.0 m/s"
    assert math.isnan(failed["rel_rms_error"]) and math.isnan(failed["identified_f1"])
    report = run_study(study, tmp_path, executor=SerialExecutor(), retry_failed=True, figure=False)
    assert (report.ran, report.resumed) == (1, 1)
    assert [row["status"] for row in read_results(tmp_path)] == ["ok", "failed"]


def test_changed_study_is_refused_unless_forced(tmp_path, capsys):
    study_file = _write(tmp_path / "s.toml", 'scenario = "paper-sprung-mass"\n' + SHORT_TOML
                        + '[grid]\n"run.speed" = [20.0]\n')
    out = tmp_path / "out"
    run_study(load_study(study_file), out, executor=SerialExecutor(), figure=False)
    first = read_results(out)
    _write(study_file, study_file.read_text().replace("[20.0]", "[20.0, 15.0]"))
    assert main(["study", str(study_file), "--out", str(out)]) == 2
    message = capsys.readouterr().err.strip()
    assert len(message.splitlines()) == 1 and "another study" in message and "--force" in message
    with pytest.raises(StudyError, match="another study"):
        run_study(load_study(study_file), out, executor=_NoExecutor())
    # --force: the old files move aside, the unchanged run is reused and only the new one runs.
    report = run_study(load_study(study_file), out, executor=SerialExecutor(), force=True, figure=False)
    assert (report.resumed, report.ran) == (1, 1)
    archived = list(out.glob("previous-*"))
    assert len(archived) == 1 and (archived[0] / RESULTS_FILE).is_file()
    rows = read_results(out)
    assert [row["run.speed"] for row in rows] == [20.0, 15.0]
    _same_rows(rows[:1], first)


def test_summary_table_statistics(tmp_path, capsys):
    study_file = _write(tmp_path / "s.toml", 'scenario = "paper-sprung-mass"\n' + SHORT_TOML
                        + '[grid]\n"run.speed" = [15.0, 20.0]\n"sensors.noise" = [0.0, 0.02, 0.05]\n')
    run_study(load_study(study_file), tmp_path / "out", executor=SerialExecutor(), figure=False)
    assert main(["study", "--summary", str(tmp_path / "out")]) == 0
    text = capsys.readouterr().out
    rows = read_results(tmp_path / "out")
    # Independent check of one block: numpy statistics of the rows with run.speed = 20.0.
    errors = np.array([row["rel_rms_error"] for row in rows if row["run.speed"] == 20.0])
    block = text.split("run.speed = 20.0")[1]
    line = next(line for line in block.splitlines() if line.strip().startswith("rel_rms_error "))
    n, mean, median, p95 = line.split()[1:]
    assert int(n) == 3
    np.testing.assert_allclose([float(mean), float(median), float(p95)],
                               [errors.mean(), np.median(errors), np.percentile(errors, 95)], rtol=1e-3)
    assert "sensors.noise = 0.05  (2 runs, 0 failed)" in text


def test_keep_arrays_and_list_valued_keys(tmp_path):
    study = Study(scenario="paper-two-axle", fixed=SHORT,
                  grid={"sensors.elongations": [["suspension0"], ["suspension0", "suspension1"]]})
    run_study(study, tmp_path, executor=SerialExecutor(), keep_arrays=True, figure=False)
    rows = read_results(tmp_path)
    assert [row["sensors.elongations"] for row in rows] == [["suspension0"], ["suspension0", "suspension1"]]
    with np.load(tmp_path / "arrays" / "run-00001.npz") as arrays:
        assert list(arrays["measurement_names"]) == ["body_acceleration", "pitch_acceleration",
                                                     "axle0_acceleration", "axle1_acceleration",
                                                     "suspension0_elongation", "suspension1_elongation"]
        estimate, actual = arrays["contact_acceleration_estimate"], arrays["contact_acceleration"]
    # The stored arrays are those the row was scored on: recompute the worst-wheel error after
    # the filter start-up (vbitools.pipeline.estimate.ERROR_START = 1 s) from them.
    with np.load(tmp_path / "arrays" / "run-00001.npz") as arrays:
        window = arrays["time"] >= arrays["time"][0] + 1.0
    error = np.linalg.norm(estimate[window] - actual[window], axis=0) / np.linalg.norm(actual[window], axis=0)
    np.testing.assert_allclose(error.max(), rows[1]["rel_rms_error"], rtol=1e-9)


@pytest.mark.parametrize("text, message", [
    ('scenario = "paper-two-axle"\n[grid]\n"run.sped" = [1.0]\n', "run.sped"),
    ('scenario = "paper-two-axle"\n[grid]\n"run.speed" = []\n', "grid.run.speed"),
    ('scenario = "paper-two-axle"\n[random]\n"run.speed" = { uniform = [1.0, 2.0] }\n', "random.samples"),
    ('scenario = "paper-two-axle"\n[random]\nsamples = 2\n"run.speed" = { gamma = [1.0] }\n', "run.speed"),
    ('scenario = "paper-two-axle"\n[random]\nsamples = 2\n"road.seed" = { uniform = [1.0, 5.0] }\n', "road.seed"),
    ('scenario = "paper-two-axle"\nestimators = ["kalman"]\n', "kalman"),
    ('scenario = "no-such-scenario"\n', "no-such-scenario"),
    ('[grid]\n"run.speed" = [1.0]\n', "scenario"),
])
def test_bad_study_file_is_one_line_and_writes_nothing(tmp_path, capsys, text, message):
    study_file = _write(tmp_path / "bad.toml", text)
    out = tmp_path / "out"
    assert main(["study", str(study_file), "--out", str(out)]) == 2
    error = capsys.readouterr().err.strip()
    assert len(error.splitlines()) == 1 and message in error
    assert not out.exists()


def test_results_file_has_one_column_per_key(tmp_path):
    study = Study(scenario="paper-sprung-mass", grid={"run.speed": [20.0]}, fixed=SHORT,
                  random={"sensors.noise": {"uniform": [0.0, 0.01]}}, samples=1, estimators=("akf", "aks"))
    run_study(study, tmp_path, executor=SerialExecutor(), figure=False)
    with open(tmp_path / RESULTS_FILE, newline="") as handle:
        header = next(csv.reader(handle))
    assert header[:5] == ["run", "run_id", "run.speed", "sensors.noise", "estimator"]
    rows = read_results(tmp_path)
    assert [row["estimator"] for row in rows] == ["akf", "aks"]
    assert rows[0]["sensors.noise"] == rows[1]["sensors.noise"]


@pytest.mark.parametrize("argv, message", [
    (["study"], "STUDY.toml --out DIR"),
    (["study", "s.toml"], "STUDY.toml --out DIR"),
    (["study", "s.toml", "--out", "o", "--workers", "0"], "--workers"),
    (["study", "s.toml", "--out", "o", "--workers", "2", "--scheduler", "tcp://h:1"], "not both"),
    (["study", "s.toml", "--summary", "o"], "--summary"),
    (["study", "--summary", "no-such-folder"], "no-such-folder"),
])
def test_cli_usage_errors_are_one_line(tmp_path, monkeypatch, capsys, argv, message):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    error = capsys.readouterr().err.strip()
    assert len(error.splitlines()) == 1 and message in error
    assert not (tmp_path / "o").exists()


def test_progress_bar_shows_runs_and_eta():
    import io

    from vbitools.cli.progress_bar import StudyProgressBar
    from vbitools.studies.study import StudyProgress

    stream = io.StringIO()  # not a terminal: one line per report, at most every `interval` s
    with StudyProgressBar("study s", stream=stream, interval=0.0) as bar:
        # 10 runs, 4 done before this invocation, 2 more in 3 s: 1.5 s per run, 4 left -> 6 s.
        bar(StudyProgress(done=6, total=10, failed=1, resumed=4, elapsed=3.0))
        bar(StudyProgress(done=10, total=10, failed=1, resumed=4, elapsed=9.0))
    first, last = stream.getvalue().splitlines()
    assert first == "study s [##################............] 6/10 runs, 1 failed, 3 s, ETA 6 s"
    assert last.startswith("study s [" + "#" * 30 + "] 10/10 runs") and last.endswith("ETA 0 s")


def test_repeated_runs_each_get_a_row(tmp_path):
    # A grid value listed twice (or equal random draws) is two runs: two rows, two ids, equal results.
    study = Study(scenario="paper-sprung-mass", grid={"run.speed": [20.0, 20.0]}, fixed=SHORT,
                  estimators=("akf", "aks"))
    assert len({run.run_id for run in study.runs}) == 4
    report = run_study(study, tmp_path, executor=SerialExecutor(), figure=False)
    assert report.complete and report.ran == 4
    rows = read_results(tmp_path)
    assert [row["estimator"] for row in rows] == ["akf", "aks", "akf", "aks"]
    _same_rows([{**row, "run": 0, "run_id": ""} for row in rows[:2]],
               [{**row, "run": 0, "run_id": ""} for row in rows[2:]])


def test_local_workers_run_single_threaded_blas(monkeypatch):
    from vbitools.executors import SINGLE_THREAD_ENVIRONMENT, ProcessExecutor

    # The parent asks for 4 BLAS threads; the workers must still start with 1 (they are spawned
    # with SINGLE_THREAD_ENVIRONMENT), and the parent's own setting must come back unchanged.
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "4")
    names = list(SINGLE_THREAD_ENVIRONMENT)
    with ProcessExecutor(workers=1) as pool:
        seen = dict(pool.imap_unordered(os.getenv, names))
    assert [seen[i] for i in range(len(names))] == ["1"] * len(names)
    assert os.environ["OPENBLAS_NUM_THREADS"] == "4"


def test_linked_grid_keys_vary_vehicle_and_sensors_together(tmp_path):
    study_file = _write(tmp_path / "vehicles.toml", 'scenario = "paper-two-axle"\n' + SHORT_TOML + '''
[grid]
"run.speed" = [20.0]
vehicle = [
    { "vehicle.model" = "two-axle", "sensors.accelerations" = ["body", "pitch", "axle0", "axle1"] },
    { vehicle.model = "three-axle", sensors.accelerations = ["body", "pitch", "axle0", "axle1", "axle2"], sensors.elongations = ["suspension0", "suspension1", "suspension2"] },
]
''')
    with pytest.raises(StudyError, match="same keys"):
        load_study(study_file)
    _write(study_file, study_file.read_text().replace(
        '"sensors.accelerations" = ["body", "pitch", "axle0", "axle1"] }',
        '"sensors.accelerations" = ["body", "pitch", "axle0", "axle1"], '
        '"sensors.elongations" = ["suspension0", "suspension1"] }'))
    study = load_study(study_file)
    assert study.keys == ("run.speed", "vehicle.model", "sensors.accelerations", "sensors.elongations")
    run_study(study, tmp_path / "out", executor=SerialExecutor(), figure=False)
    two, three = read_results(tmp_path / "out")
    assert (two["vehicle.model"], three["vehicle.model"]) == ("two-axle", "three-axle")
    assert two["status"] == three["status"] == "ok"
    # One column per wheel of the largest vehicle; the two-axle truck has no third wheel.
    assert math.isnan(two["rel_rms_error_contact2"]) and math.isfinite(three["rel_rms_error_contact2"])
    assert three["rel_rms_error"] == max(three[f"rel_rms_error_contact{i}"] for i in range(3))


def test_linked_grid_errors():
    with pytest.raises(StudyError, match="must be a table of SECTION.KEY"):
        Study(scenario="paper-two-axle", grid={"vehicle": [1, 2]})
    with pytest.raises(StudyError, match="two \\[grid\\] entries"):
        Study(scenario="paper-two-axle", grid={"run.speed": [1.0], "pair": [{"run.speed": 2.0}]})


def test_dead_worker_process_stops_the_pool_with_a_clear_error():
    from vbitools.executors import ProcessExecutor, TaskLost, WorkerLostError

    # os._exit ends the worker process without a word, as the kernel's OOM killer would.
    with ProcessExecutor(workers=1) as pool:
        with pytest.raises(WorkerLostError, match="worker process died"):
            list(pool.imap_unordered(os._exit, [3]))
    # An error raised by the function itself comes back as a lost task, not as a crash.
    with ProcessExecutor(workers=1) as pool:
        (index, result), = pool.imap_unordered(math.sqrt, [-1.0])
    assert index == 0 and result == TaskLost("ValueError: math domain error")


def test_summary_figure_panels(tmp_path):
    from vbitools.plotting import plot_study_summary

    rows = [{"run": i, "status": "ok" if i < 3 else "failed", "estimator": "akf", "run.speed": speed,
             "sensors.elongations": sensors, "rel_rms_error": error, "frequency_error_f1": f1}
            for i, (speed, sensors, error, f1) in enumerate([(10.0, [], 0.01, -0.02), (20.0, [], 0.05, 0.03),
                                                             (20.0, ["suspension0"], 0.04, math.nan),
                                                             (10.0, ["suspension0"], math.nan, math.nan)])]
    figure = plot_study_summary(rows, keys=["run.speed", "sensors.elongations"], path=tmp_path / "s.png")
    axes = figure.axes
    assert len(axes) == 4 and (tmp_path / "s.png").stat().st_size > 0
    # Column 2 is categorical: one tick per sensor set; the error is shown in %, |f1 error| too.
    assert [t.get_text() for t in axes[1].get_xticklabels()] == ["(none)", "suspension0"]
    dots = axes[0].lines[0].get_xydata()
    np.testing.assert_allclose(dots, [[10.0, 1.0], [20.0, 5.0], [20.0, 4.0]])
    np.testing.assert_allclose(axes[2].lines[0].get_ydata()[:2], [2.0, 3.0])
    assert figure.get_suptitle() == ("3 runs: 0 poor (error > 50 %, red rings); 1 with f1 not identified "
                                     "(crosses at the top); 1 failed, not shown")


def test_the_dask_executor_keeps_a_bounded_number_of_tasks_in_flight():
    # Ten items through a window of two: every result comes back once, with its index, and when
    # the k-th result arrives at most k + 2 items have been submitted.
    distributed = pytest.importorskip("distributed")
    from vbitools.executors import DaskExecutor

    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster.scheduler_address, set_as_default=False) as client:
        executor = DaskExecutor(client, max_in_flight=2)
        submitted, submit = [], client.submit
        client.submit = lambda *args, **kwargs: submitted.append(1) or submit(*args, **kwargs)
        seen = []
        for done, (index, value) in enumerate(executor.imap_unordered(abs, list(range(-10, 0))), start=1):
            seen.append((index, value))
            assert len(submitted) <= done + 2
        assert sorted(seen) == [(i, 10 - i) for i in range(10)]
        with pytest.raises(ValueError, match="max_in_flight"):
            DaskExecutor(client, max_in_flight=0)
