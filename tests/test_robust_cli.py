"""No hangs, no leftovers, no tracebacks: killed studies, stale temporary files, damaged folders, limits, messages.

Every user mistake below ends with exit status 2 and one line ``vbitools CMD: error: ...`` naming the field,
the value or the limit, without a traceback, and changes no file. The cases run ``main()`` in this process;
only the kill tests start real processes (they must outlive or not outlive a parent that is killed).
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import vbitools._io
import vbitools.cli.compare
import vbitools._validation
from vbitools._io import remove_stale_temporaries, save_arrays
from vbitools.cli import main
from vbitools.studies.study import MAX_RUNS, load_study

from cli_checks import user_error   # tests/cli_checks.py


def _snapshot(folder: Path) -> dict:
    """Every file below ``folder`` with its bytes (to show that nothing changed)."""
    return {str(path.relative_to(folder)): path.read_bytes() for path in sorted(folder.rglob("*")) if path.is_file()}


# --- processes that must die with their parent ------------------------------------------------------------
_POOL_SCRIPT = """
import sys, time
import vbitools.executors as executors
if sys.argv[1] == "watchdog":          # the portable path: no PR_SET_PDEATHSIG
    executors._spawns_from_main_thread = lambda: False
pool = executors.ProcessExecutor(workers=2)
list(pool.imap_unordered(time.sleep, [0.0, 0.0]))   # both workers started, now idle on the pool's queue
print(" ".join(str(pid) for pid in pool._pool._processes), flush=True)
time.sleep(60)
"""


def _alive(pid: int) -> bool:
    """Whether process ``pid`` runs (a zombie, dead but not yet reaped by its new parent, does not)."""
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii") as handle:
            return handle.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False
    except OSError:  # no /proc: ask the kernel
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        return True


@pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="needs SIGKILL")
@pytest.mark.parametrize("path", ["kernel", "watchdog"])
def test_local_workers_do_not_outlive_a_killed_parent(path):
    parent = subprocess.Popen([sys.executable, "-c", _POOL_SCRIPT, path], stdout=subprocess.PIPE, text=True)
    workers = []
    try:
        workers = [int(pid) for pid in parent.stdout.readline().split()]
        assert len(workers) == 2 and all(_alive(pid) for pid in workers)
        parent.kill()                      # SIGKILL: the parent cannot shut its pool down
        parent.wait()
        # the kernel ends them at once, the watchdog within PARENT_CHECK_INTERVAL (0.5 s); the deadline
        # is generous for a busy machine, not a timing requirement
        deadline = time.monotonic() + 20.0
        while any(_alive(pid) for pid in workers) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not any(_alive(pid) for pid in workers), f"workers {workers} outlived their parent"
    finally:
        parent.kill()
        for pid in workers:
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)


# --- temporary files of killed writers ---------------------------------------------------------------------
_WRITER_SCRIPT = """
import sys, time
from vbitools._io import atomic_path
with atomic_path(sys.argv[1]) as temporary:
    temporary.write_bytes(b"half")
    print(temporary, flush=True)
    time.sleep(60)
"""


@pytest.mark.skipif(not hasattr(signal, "SIGKILL") or os.name == "nt", reason="needs SIGKILL and os.kill(pid, 0)")
def test_the_next_writer_removes_the_temporary_file_of_a_killed_one(tmp_path):
    out = tmp_path / "run.npz"
    writer = subprocess.Popen([sys.executable, "-c", _WRITER_SCRIPT, str(out)], stdout=subprocess.PIPE, text=True)
    try:
        stale = Path(writer.stdout.readline().strip())
    finally:
        writer.kill()
        writer.wait()
    assert stale.exists() and stale.parent == tmp_path and str(writer.pid) in stale.name
    host = vbitools._io._host()
    running = tmp_path / f".run.npz.{os.getppid()}@{host}.abcdefgh.npz"   # a writer that still runs
    elsewhere = tmp_path / f".run.npz.{writer.pid}@another-host.abcdefgh.npz"  # a writer on another host
    unrelated = tmp_path / ".run.npz.notes"
    for path in (running, elsewhere, unrelated):
        path.write_bytes(b"keep")

    save_arrays(out, {"x": np.arange(3.0)})
    assert not stale.exists()
    assert running.exists() and elsewhere.exists() and unrelated.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([out.name, running.name, elsewhere.name,
                                                                 unrelated.name])
    assert remove_stale_temporaries(out) == []      # nothing left to remove


# --- tracebacks ---------------------------------------------------------------------------------------------
def test_model_json_with_a_closed_stdout_is_one_line(capsys, monkeypatch):
    monkeypatch.setattr(sys, "stdout", None)      # what Python sets when started with `>&-`
    status = main(["model", "paper-two-axle", "--json"])
    err = capsys.readouterr().err
    assert status == 2 and "Traceback" not in err
    assert err.strip().splitlines() == [err.strip()] and err.startswith("vbitools model: error: standard output")


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full (a device that is always full)")
def test_printing_to_a_full_disk_names_standard_output(tmp_path, capsys, monkeypatch):
    full = open("/dev/full", "w", encoding="utf-8")      # `vbitools road ... > /dev/full`
    monkeypatch.setattr(sys, "stdout", full)
    status = main(["road", "--length", "10", "--out", str(tmp_path / "road.npz")])
    monkeypatch.undo()
    err = capsys.readouterr().err
    with pytest.raises(OSError):
        full.close()                                     # the line still buffered cannot be written either
    assert status == 2 and "Traceback" not in err
    assert err.strip() == "vbitools road: error: No space left on device: 'standard output'"


def _study_folder(folder: Path) -> Path:
    """A finished study folder of two runs, written by hand (running one takes seconds)."""
    folder.mkdir()
    columns = ["run", "run_id", "run.speed", "estimator", "rel_rms_error", "run_time", "cpu_time", "status",
               "error", "warnings"]
    (folder / "study.json").write_text(json.dumps({"name": "s", "keys": ["run.speed"], "runs": 2,
                                                   "columns": columns}))
    (folder / "results.csv").write_text(",".join(columns) + "\n"
                                        + "0,aaaa,10.0,akf,0.01,1.0,1.0,ok,,\n1,bbbb,20.0,akf,0.02,1.0,1.0,ok,,\n")
    return folder


def test_summary_of_an_intact_study_folder(tmp_path, capsys):
    folder = _study_folder(tmp_path / "study")
    assert main(["study", "--summary", str(folder)]) == 0
    out = capsys.readouterr().out
    assert "2 of 2 runs (2 ok, 0 failed)" in out and "run.speed = 10.0" in out


@pytest.mark.parametrize("damage, fragments", [
    (lambda f: (f / "results.csv").write_bytes(bytes(range(128, 256))), ["results.csv", "damaged"]),
    (lambda f: (f / "study.json").write_text("[1, 2]"), ["study.json", "not a study manifest"]),
    (lambda f: (f / "study.json").write_text('{"keys": [1]}'), ["study.json", "keys"]),
    (lambda f: (f / "study.json").write_text('{"keys": ['), ["study.json", "not a study manifest"]),
    (lambda f: (f / "results.csv").write_text((f / "results.csv").read_text().replace("\n1,", "\nx,")),
     ["results.csv line 3", "'x'"]),
    (lambda f: (f / "results.csv").write_text((f / "results.csv").read_text().replace("status", "stat")),
     ["results.csv", "status"]),
], ids=["binary-csv", "manifest-a-list", "keys-not-names", "truncated-manifest", "bad-run-number",
        "no-status-column"])
def test_summary_of_a_damaged_study_folder_is_one_line(tmp_path, capsys, damage, fragments):
    folder = _study_folder(tmp_path / "study")
    damage(folder)
    before = _snapshot(folder)
    user_error(capsys, ["study", "--summary", folder], *fragments)
    assert _snapshot(folder) == before


# --- memory and time ----------------------------------------------------------------------------------------
def test_a_road_of_1e8_components_is_refused_before_any_allocation(tmp_path, capsys):
    user_error(capsys, ["simulate", "paper-two-axle", "--set", "road.components=100000000",
                         "--out", tmp_path / "run.npz"], "components", "100,000,000", "at most 1,000,000")
    assert list(tmp_path.iterdir()) == []


def test_a_road_beyond_the_available_memory_names_the_field_and_the_memory(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(vbitools._validation, "available_memory", lambda: 2 ** 20)   # 1 MiB
    # 10,000 components need about 2.4 MiB (ROAD_BYTES_PER_COMPONENT = 256 bytes each)
    user_error(capsys, ["road", "--components", "10000", "--out", tmp_path / "road.npz"],
                "road components = 10,000", "2 MiB", "1 MiB available")
    assert list(tmp_path.iterdir()) == []


def test_a_run_beyond_the_available_memory_names_the_time_step(tmp_path, capsys):
    user_error(capsys, ["simulate", "paper-two-axle", "--set", "run.time_step=1e-9", "--out", tmp_path / "r.npz"],
                "run.time_step = 1e-09 s", "GiB available")
    assert list(tmp_path.iterdir()) == []


def test_a_study_of_a_million_random_samples_is_refused_at_once(tmp_path, capsys):
    study = tmp_path / "study.toml"
    study.write_text('scenario = "paper-two-axle"\n[random]\nsamples = 1000000\n'
                     '"run.speed" = { uniform = [10.0, 20.0] }\n')
    user_error(capsys, ["study", study, "--out", tmp_path / "out"], "1,000,000 runs", f"{MAX_RUNS:,}",
                "random.samples")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["study.toml"]


# --- messages -----------------------------------------------------------------------------------------------
def test_a_full_disk_names_the_output(tmp_path, capsys, monkeypatch):
    def full_disk(path, arrays, *, suffix=None):
        raise OSError(28, "No space left on device")   # what a failed write raises: no file name

    monkeypatch.setattr(vbitools._io, "write_arrays", full_disk)
    out = tmp_path / "road.npz"
    user_error(capsys, ["road", "--out", out], "No space left on device", str(out))
    assert list(tmp_path.iterdir()) == []            # no temporary file left either


@pytest.mark.parametrize("setting, fragments", [
    ("vehicle.body_mass=1e30", ["body_mass = 1e+30 kg", "not plausible"]),
    ("vehicle.axle_distances=[1e6, 3.0]", ["axle_distances = 1000000.0 m", "not plausible"]),
    ("vehicle.suspension_stiffness=[1e20, 798e3]", ["suspension_stiffness = 1e+20 N/m", "at most 1e+10 N/m"]),
    ("vehicle.pitch_inertia=1e12", ["pitch_inertia = 1000000000000.0 kg m^2", "not plausible"]),
])
def test_implausible_vehicle_parameters_name_field_value_and_unit(capsys, setting, fragments):
    line = user_error(capsys, ["model", "paper-two-axle", "--set", setting], *fragments)
    assert "stand on its tyres" not in line


@pytest.mark.parametrize("argv, message", [
    (["study", "--workers", "x"], "vbitools study: error: argument --workers: invalid int value: 'x'"),
    (["simulate"], "vbitools simulate: error: the following arguments are required: SCENARIO, --out"),
    (["frobnicate"], "vbitools: error: argument COMMAND: invalid choice: 'frobnicate'"),
])
def test_argparse_mistakes_are_one_line_with_exit_2(capsys, argv, message):
    with pytest.raises(SystemExit) as stop:
        main(argv)
    err = capsys.readouterr().err
    assert stop.value.code == 2
    assert len(err.strip().splitlines()) == 1 and err.startswith(message) and "usage:" not in err, err
    assert "--help" in err


def test_help_still_shows_the_usage(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["study", "--help"])
    assert stop.value.code == 0 and capsys.readouterr().out.startswith("usage: vbitools study")


def test_a_study_file_with_a_byte_order_mark_is_read_like_one_without(tmp_path):
    text = 'scenario = "paper-two-axle"\n[grid]\n"run.speed" = [10.0, 20.0]\n'
    plain, marked = tmp_path / "plain.toml", tmp_path / "marked.toml"
    plain.write_text(text, encoding="utf-8")
    marked.write_bytes(b"\xef\xbb\xbf" + text.encode())
    assert load_study(marked).hash == load_study(plain).hash


def test_a_study_file_that_is_not_utf8_is_one_line(tmp_path, capsys):
    study = tmp_path / "study.toml"
    study.write_bytes(b'scenario = "paper-two-axle"\nname = "\xff"\n')
    user_error(capsys, ["study", study, "--out", tmp_path / "out"], "study.toml", "not UTF-8", "0xff")


@pytest.mark.parametrize("given, missing", [
    ([], "--amplitude A and --wavelength L"),
    (["--amplitude", "0.01"], "--wavelength L"),
    (["--wavelength", "5"], "--amplitude A"),
])
def test_a_sine_road_needs_its_amplitude_and_wavelength(tmp_path, capsys, given, missing):
    user_error(capsys, ["road", "--profile", "sine", *given, "--out", tmp_path / "road.npz"],
                f"--profile sine needs {missing}")
    assert list(tmp_path.iterdir()) == []


def test_a_sine_road_with_both_options_is_written(tmp_path, capsys):
    out = tmp_path / "road.npz"
    assert main(["road", "--profile", "sine", "--amplitude", "0.02", "--wavelength", "5", "--length", "10",
                 "--out", str(out)]) == 0
    with np.load(out) as data:
        # sampled sine: the peak is the amplitude to the sampling's rounding (dx = 0.05 m puts a sample on it)
        assert np.max(data["elevation"]) == pytest.approx(0.02, rel=1e-9)


def test_compare_names_the_error_of_every_failed_estimator(capsys, monkeypatch):
    import vbitools.pipeline.compare
    from vbitools.pipeline.compare import ComparisonRow, EstimatorComparison

    rows = [ComparisonRow(name=name, relative_rms_error=[], residual_error=float("nan"), run_time=float("nan"),
                          error=error) for name, error in (("akf", "input_variance is required"),
                                                           ("mhe", "the window problem is infeasible"))]

    def failing(scenario, names=None, *, progress=None):   # the comparison's result when every estimator fails
        return EstimatorComparison(problem=None, rows=tuple(rows))

    monkeypatch.setattr(vbitools.cli.compare, "compare_estimators", failing)   # where the command calls it
    monkeypatch.setattr(EstimatorComparison, "to_dict", lambda self: {"estimators": []})
    line = user_error(capsys, ["compare", "paper-two-axle", "--json"], "every estimator failed",
                       "akf: input_variance is required", "mhe: the window problem is infeasible")
    assert line.count(";") == 1


@pytest.mark.parametrize("line, replacement, fragment", [
    ("mass = 10000.0", "mass = 1e30", "vehicle.bodies[1].mass = 1e+30 kg is not plausible"),
    ("position = -9.0 ", "position = -9e6 ", "vehicle.bodies[1].position = -9000000.0 m is not plausible"),
])
def test_implausible_parameters_of_a_generic_vehicle_name_the_toml_key(tmp_path, capsys, line, replacement,
                                                                       fragment):
    source = (Path(__file__).resolve().parents[1] / "examples" / "articulated_truck.toml").read_text()
    assert source.count(line) == 1
    scenario = tmp_path / "truck.toml"
    scenario.write_text(source.replace(line, replacement))
    user_error(capsys, ["model", scenario], fragment)


def test_an_output_name_near_the_length_limit_is_still_written(tmp_path):
    # 240 characters leave no room for the writer's id in the temporary name: the plain prefix is used
    out = tmp_path / ("r" * 236 + ".npz")
    save_arrays(out, {"x": np.arange(3.0)})
    assert sorted(p.name for p in tmp_path.iterdir()) == [out.name]
