"""`vbitools monitor`: a manifest of recorded passes -> identified frequencies, baselines, charts, alarms.

One series is simulated once for the module (short passes of the paper's
two-axle truck over the 30 m bridge: 1 s approach, 2 ms step, about 1,500
samples; road seed and bridge temperature change from pass to pass): bridge
A healthy for 7 passes, bridge B the same first 6 passes and then 2 passes
with a stiffness loss of 20 % over 6 m (its first frequency about 4.5 % lower,
against a pass-to-pass scatter of about 0.2 % once the temperature is
accounted for). The recordings are written with the package's own array
writer and read back as any recording.
"""

import csv
import importlib.resources
import math
import re
import shutil
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from cli_checks import user_error
from vbitools._io import load_arrays, save_arrays
from vbitools.cli import main
from vbitools.executors import Executor, SerialExecutor
from vbitools.monitoring import runner
from vbitools.monitoring.manifest import ManifestError, read_manifest
from vbitools.monitoring.runner import IDENTIFIED_FILE, run_monitor
from vbitools.pipeline.scenario import load_scenario
from vbitools.pipeline.estimate import prepare_estimation

HEALTHY_PASSES = 7
BASELINE_PASSES = 6
DAMAGED_PASSES = 2
DAMAGE = "bridge.damage=[{position=12.0, length=6.0, stiffness_loss=0.2}]"
BASELINE = "2026-01-01/2026-01-06T23:59:59"
OUTPUTS = ("passes.csv", "bridges.csv", "alarms.csv")


def _temperature(k: int) -> float:
    return round(12.0 + 6.0 * math.sin(1.3 * k), 3)


def _scenario_text() -> str:
    text = (importlib.resources.files("vbitools.scenarios") / "paper-two-axle.toml").read_text()
    for old, new in (("entry_time = 5.0", "entry_time = 1.0"), ("tail_time = 1.0", "tail_time = 0.2"),
                     ("time_step = 1e-3", "time_step = 2e-3")):
        assert old in text
        text = text.replace(old, new)
    return text


def _record(folder: Path, name: str, scenario: Path, overrides) -> None:
    measurements = prepare_estimation(load_scenario(scenario, overrides)).measurements
    save_arrays(folder / name, {"time": measurements.time,
                                **{c: measurements.values[:, i] for i, c in enumerate(measurements.names)}})


@pytest.fixture(scope="module")
def series(tmp_path_factory):
    folder = tmp_path_factory.mktemp("series")
    scenario = folder / "truck.toml"
    scenario.write_text(_scenario_text())
    rows = ["file,bridge,time,scenario,temperature"]
    for k in range(HEALTHY_PASSES):
        _record(folder, f"a{k}.npz", scenario, [f"road.seed={k + 1}", f"bridge.temperature={_temperature(k)!r}"])
        rows.append(f"a{k}.npz,A,2026-01-{k + 1:02d}T08:00:00,truck.toml,{_temperature(k)}")
    for k in range(BASELINE_PASSES):
        rows.append(f"a{k}.npz,B,2026-01-{k + 1:02d}T09:00:00,truck.toml,{_temperature(k)}")
    for k in range(DAMAGED_PASSES):
        j = HEALTHY_PASSES + k
        _record(folder, f"b{k}.npz", scenario, [f"road.seed={j + 1}", f"bridge.temperature={_temperature(j)!r}",
                                                 DAMAGE])
        rows.append(f"b{k}.npz,B,2026-01-{BASELINE_PASSES + k + 1:02d}T09:00:00,truck.toml,{_temperature(j)}")
    (folder / "manifest.csv").write_text("\n".join(rows) + "\n")
    return folder


@pytest.fixture(scope="module")
def monitored(series, tmp_path_factory):
    """The series through the command line, on a local worker process."""
    out = tmp_path_factory.mktemp("monitored") / "out"
    status = main(["monitor", str(series / "manifest.csv"), "--out", str(out), "--workers", "1",
                   "--baseline", BASELINE])
    assert status == 0
    return out


def _read(path: Path) -> list[dict]:
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def test_the_damaged_bridge_alarms_after_the_change_and_the_healthy_one_does_not(monitored):
    passes = _read(monitored / "passes.csv")
    bridges = {row["bridge"]: row for row in _read(monitored / "bridges.csv")}
    alarms = _read(monitored / "alarms.csv")
    assert [row["file"] for row in passes][:HEALTHY_PASSES] == [f"a{k}.npz" for k in range(HEALTHY_PASSES)]
    assert len(passes) == HEALTHY_PASSES + BASELINE_PASSES + DAMAGED_PASSES
    assert all(row["status"] == "ok" for row in passes)
    # Every pass found the first mode near the healthy bridge's 4.165 Hz (closed form of the simply
    # supported beam at 20 deg C; -0.2 %/deg C with temperature, -4.5 % with the damage): within 10 %.
    f1 = np.array([float(row["f1_hz"]) for row in passes])
    assert np.all(np.abs(f1 / 4.165 - 1) < 0.1)
    assert all(float(row["f1_std_hz"]) > 0 for row in passes)

    assert bridges["A"]["state"] == "healthy" and bridges["B"]["state"] == "alarm"
    assert bridges["A"]["baseline_passes"] == bridges["B"]["baseline_passes"] == str(BASELINE_PASSES)
    # One alarm, on bridge B, first raised by a pass after the change (not by a baseline pass).
    assert [row["bridge"] for row in alarms] == ["B"]
    changed = f"2026-01-{BASELINE_PASSES + 1:02d}T09:00:00"
    assert alarms[0]["time"] >= changed and bridges["B"]["first_alarm"] == alarms[0]["time"]
    assert float(alarms[0]["statistic"]) > float(alarms[0]["limit"])
    assert alarms[0]["mode"] in {"1", "2", "3"}
    # The damage lowers the frequencies: B's current estimate is below its baseline by more than
    # 2 % (about 4.5 % expected), A's within 1 % of it.
    for name, low, high in (("A", -0.01, 0.01), ("B", -0.08, -0.02)):
        change = float(bridges[name]["f1_current_hz"]) / float(bridges[name]["f1_baseline_hz"]) - 1
        assert low < change < high, (name, change)
    for bridge in ("A", "B"):
        assert (monitored / "figures" / f"{bridge}.png").stat().st_size > 0


class _KilledAfter(Executor):
    """Runs in this process and stops the run (as a kill would) after ``rows`` results."""

    description = "this process, stopped"

    def __init__(self, rows: int):
        self.rows = rows

    def imap_unordered(self, function, items):
        for index, item in enumerate(items):
            if index == self.rows:
                raise SystemExit("killed")
            yield index, function(item)


class _Counting(SerialExecutor):
    def __init__(self):
        self.items = 0

    def imap_unordered(self, function, items):
        self.items += len(items)
        return super().imap_unordered(function, items)


def _replay(monitored: Path):
    """A stand-in for the identification: what the command-line run identified for each file."""
    found = {row["file"]: row for row in _read(monitored / "passes.csv")}

    def identify(scenario, recording, *, speed=None):
        row = found[Path(recording.source.split("'")[1]).name]
        return SimpleNamespace(identified_hz=[float(row[f"f{j}_hz"] or "nan") for j in (1, 2, 3)],
                               uncertainty_hz=[float(row[f"f{j}_std_hz"] or "nan") for j in (1, 2, 3)])

    return identify


def test_a_run_stopped_mid_way_resumes_to_the_same_outputs(monitored, series, tmp_path, monkeypatch):
    monkeypatch.setattr(runner, "identify_pass", _replay(monitored))
    out = tmp_path / "out"
    with pytest.raises(SystemExit):
        run_monitor(series / "manifest.csv", out, executor=_KilledAfter(4), baseline=BASELINE, figures=False)
    cache = (out / IDENTIFIED_FILE).read_text()
    assert cache.count("\n") == 1 + 4 and not (out / "passes.csv").exists()
    # A row cut short by the kill is dropped and done again.
    with open(out / IDENTIFIED_FILE, "a") as handle:
        handle.write(cache.splitlines()[1][:30])
    again = _Counting()
    report = run_monitor(series / "manifest.csv", out, executor=again, baseline=BASELINE, figures=False)
    unique = HEALTHY_PASSES + DAMAGED_PASSES   # bridge B's first passes are bridge A's recordings
    assert again.items == unique - 4 and report.resumed == 2 * 4 and report.complete
    for name in OUTPUTS:
        assert (out / name).read_bytes() == (monitored / name).read_bytes(), name
    # A finished run identifies nothing again and rewrites the same outputs.
    idle = _Counting()
    run_monitor(series / "manifest.csv", out, executor=idle, baseline=BASELINE, figures=False)
    assert idle.items == 0
    for name in OUTPUTS:
        assert (out / name).read_bytes() == (monitored / name).read_bytes(), name


def test_a_dask_cluster_identifies_the_rows_of_local_processes(monitored, series, tmp_path):
    distributed = pytest.importorskip("distributed")
    # Three recordings (one bridge, two healthy and one damaged pass) on the cluster: the cached rows
    # must equal those the local worker process wrote for the same recordings (same code, one BLAS
    # thread on both).
    lines = (series / "manifest.csv").read_text().splitlines()
    subset = tmp_path / "manifest.csv"
    subset.write_text("\n".join([lines[0], *[line.replace("truck.toml", str(series / "truck.toml"))
                                              .replace("b0.npz", str(series / "b0.npz"))
                                              .replace("a0.npz", str(series / "a0.npz"))
                                              .replace("a1.npz", str(series / "a1.npz"))
                                             for line in lines if line.startswith(("a0.npz,B", "a1.npz,B",
                                                                                   "b0.npz,B"))]]) + "\n")
    # One worker thread in this process: the Dask path (submission, keys, completion order) without the
    # start-up of worker processes; a cluster of worker processes is tested with the studies.
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        report = run_monitor(subset, tmp_path / "dask", scheduler=cluster.scheduler_address, figures=False)
    assert report.identified == 3 and report.complete
    local = {row["key"]: row for row in _read(monitored / IDENTIFIED_FILE)}
    columns = [f"f{j}_{what}" for j in (1, 2, 3) for what in ("hz", "std_hz")] + ["status", "error"]
    for row in _read(tmp_path / "dask" / IDENTIFIED_FILE):
        assert {name: row[name] for name in columns} == {name: local[row["key"]][name] for name in columns}
    # Three passes are too few for a baseline: the state says so instead of charting.
    assert _read(tmp_path / "dask" / "bridges.csv")[0]["state"] == "insufficient baseline"


# --- bad manifests -----------------------------------------------------------------------------------
def _manifest(series: Path, tmp_path: Path, lines) -> Path:
    for name in ("truck.toml", *[f"a{k}.npz" for k in range(3)]):
        if not (tmp_path / name).exists():
            shutil.copy(series / name, tmp_path / name)
    # The same truck on another bridge (a 40 m span).
    (tmp_path / "other.toml").write_text((series / "truck.toml").read_text().replace("length = 30.0", "length = 40.0"))
    path = tmp_path / "manifest.csv"
    path.write_text("\n".join(["file,bridge,time,scenario,temperature", *lines]) + "\n")
    return path


GOOD = ["a0.npz,A,2026-01-01T08:00:00,truck.toml,12.0", "a1.npz,A,2026-01-02T08:00:00,truck.toml,13.0"]


@pytest.mark.parametrize("lines, fragments", [
    (GOOD[:1] + ["missing.npz,A,2026-01-02T08:00:00,truck.toml,13.0"],
     ["line 3", "recording 'missing.npz' (field 'file') does not exist"]),
    ([GOOD[1], GOOD[0].replace("a0", "a2")], ["line 3", "field 'time'", "must be sorted by time"]),
    ([GOOD[0], GOOD[1].replace("01-02", "01-01")], ["line 3", "duplicate time '2026-01-01T08:00:00'", "line 2"]),
    ([GOOD[0], GOOD[1].replace("2026-01-02T08:00:00", "02/01/2026 08:00")],
     ["line 3", "time '02/01/2026 08:00' (field 'time') is not an ISO 8601"]),
    ([GOOD[0], GOOD[1].replace("truck.toml", "other.toml")],
     ["line 3", "unknown bridge", "field 'scenario'", "another bridge than line 2", "bridge 'A'",
      "bridge.length 40.0 against 30.0"]),
    ([GOOD[0], GOOD[1].replace(",13.0", ",warm")], ["line 3", "temperature 'warm' (field 'temperature')"]),
    ([GOOD[0], GOOD[1].replace("T08:00:00", "T08:00:00+01:00")],
     ["line 3", "has time zone, the time on line 2 has none"]),
])
def test_bad_manifests_are_one_error_line_naming_the_row_and_field(series, tmp_path, capsys, lines, fragments):
    manifest = _manifest(series, tmp_path, lines)
    user_error(capsys, ["monitor", manifest, "--out", tmp_path / "out"], *fragments)
    assert not (tmp_path / "out").exists()   # refused before any work


def test_a_bridge_outside_the_known_list_is_refused(series, tmp_path, capsys):
    manifest = _manifest(series, tmp_path, [GOOD[0], GOOD[1].replace(",A,", ",C,")])
    user_error(capsys, ["monitor", manifest, "--out", tmp_path / "out", "--bridges", "A,B"],
               "line 3", "unknown bridge 'C' (field 'bridge'", "'A', 'B'")


@pytest.mark.parametrize("change, fragments", [
    ("drop", ["line 3", "does not match scenario 'truck.toml'", "axle1_acceleration", "missing"]),
    ("decimate", ["line 3", "does not match scenario 'truck.toml'", "sampled at 100 Hz", "bridge frequencies"]),
    ("truncate", ["line 3", "does not match scenario 'truck.toml'", "before the last axle leaves the bridge"]),
])
def test_a_recording_that_does_not_match_its_scenario_is_refused(series, tmp_path, capsys, change, fragments):
    arrays = load_arrays(series / "a1.npz")
    if change == "drop":
        del arrays["axle1_acceleration"]
    elif change == "decimate":   # 500 Hz -> 100 Hz: below 3.125 x the third frequency, 37.5 Hz
        arrays = {name: values[::5] for name, values in arrays.items()}
    else:   # the crossing ends at 1 s + (30 m + 5.6 m) / 20 m/s = 2.78 s
        arrays = {name: values[:1000] for name, values in arrays.items()}
    manifest = _manifest(series, tmp_path, GOOD)
    save_arrays(tmp_path / "a1.npz", arrays)
    user_error(capsys, ["monitor", manifest, "--out", tmp_path / "out"], *fragments)


def test_the_speed_column_replaces_the_scenario_speed(series, tmp_path, capsys):
    # At 5 m/s instead of the scenario's 20 m/s the last axle leaves the 30 m bridge at
    # 1 s + (30 m + 5.6 m) / 5 m/s = 8.1 s, after the 2.98 s recording ends.
    manifest = _manifest(series, tmp_path, [])
    manifest.write_text("file,bridge,time,scenario,speed\na0.npz,A,2026-01-01T08:00:00,truck.toml,5.0\n")
    user_error(capsys, ["monitor", manifest, "--out", tmp_path / "out"], "line 2", "/ 5 m/s", "at 8.12 s")
    manifest.write_text("file,bridge,time,scenario,speed\na0.npz,A,2026-01-01T08:00:00,truck.toml,-5.0\n")
    user_error(capsys, ["monitor", manifest, "--out", tmp_path / "out"], "line 2", "speed = -5.0 m/s (field 'speed')")


def test_manifest_columns_and_baseline_argument(series, tmp_path, capsys):
    manifest = _manifest(series, tmp_path, GOOD)
    text = manifest.read_text()
    manifest.write_text(text.replace("temperature", "temprature"))
    user_error(capsys, ["monitor", manifest, "--out", tmp_path / "out"], "unknown column(s) 'temprature'")
    manifest.write_text(text.replace("file,", "recording,"))
    user_error(capsys, ["monitor", manifest, "--out", tmp_path / "out"], "column(s) file missing")
    manifest.write_text(text)
    user_error(capsys, ["monitor", manifest, "--out", tmp_path / "out", "--baseline", "2026-01-01"],
               "--baseline '2026-01-01' must be START/END")
    rows = read_manifest(manifest).rows
    assert [row.line for row in rows] == [2, 3] and rows[0].temperature == 12.0 and math.isnan(rows[0].speed)
    with pytest.raises(ManifestError, match="header but no rows"):
        manifest.write_text(text.splitlines()[0] + "\n")
        read_manifest(manifest)
    assert re.match(r"^[0-9a-f]{32}$", runner._row_key(rows[0], read_manifest(_manifest(series, tmp_path, GOOD))))


@pytest.mark.slow   # a real SIGKILL of a process group; the in-process stop above covers the same resume logic fast
def test_sigkill_of_the_command_and_its_worker_then_a_rerun_gives_the_same_outputs(monitored, series, tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "out"
    cache = out / IDENTIFIED_FILE
    process = subprocess.Popen([sys.executable, "-m", "vbitools.cli", "monitor", str(series / "manifest.csv"),
                                "--out", str(out), "--workers", "1", "--baseline", BASELINE],
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    try:
        deadline = time.monotonic() + 300.0
        while time.monotonic() < deadline and process.poll() is None:
            if cache.exists() and cache.read_text().count("\n") >= 3:   # header + 2 identified recordings
                break
            time.sleep(0.02)
        assert process.poll() is None, process.stderr.read().decode()
        os.killpg(process.pid, signal.SIGKILL)      # the command and its worker, as a batch system does
    finally:
        process.wait(timeout=30)
        process.stderr.close()
    kept = cache.read_text().splitlines()[1:]
    assert 2 <= len(kept) < HEALTHY_PASSES + DAMAGED_PASSES and not (out / "passes.csv").exists()
    assert main(["monitor", str(series / "manifest.csv"), "--out", str(out), "--workers", "1",
                 "--baseline", BASELINE]) == 0
    assert set(kept) <= set(cache.read_text().splitlines())   # identified before the kill: kept, not redone
    for name in OUTPUTS:
        assert (out / name).read_bytes() == (monitored / name).read_bytes(), name
