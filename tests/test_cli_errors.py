"""CLI errors: one line naming file, field and value, exit status 2, no traceback; bugs exit 1; outputs never lost.

Most cases run ``main()`` in-process (fast; the
traceback a bug would print goes to the same captured stderr); the process
behaviour itself -- signals, a closed pipe -- runs in a subprocess.
"""

import json
import os
import signal
import subprocess
import sys
import warnings

import numpy as np
import pytest

from vbitools._io import save_arrays, save_csv
from vbitools.cli import main
from vbitools.pipeline.scenario import load_scenario
from vbitools.simulation.coupled import simulate

from cli_checks import user_error   # tests/cli_checks.py

SHORT = ["--set", "run.entry_time=0.2", "--set", "run.tail_time=0.1", "--set", "run.time_step=2e-3"]




@pytest.fixture(scope="module")
def short_simulation(tmp_path_factory):
    scenario = load_scenario("paper-two-axle", SHORT[1::2])
    result = simulate(scenario.bridge_model(), scenario.vehicle_model(), scenario.road_profile(),
                      scenario.run_settings())
    return result, result.save(tmp_path_factory.mktemp("sim") / "run.npz")


# --- broken input files ------------------------------------------------------------------
@pytest.mark.parametrize("name, content, fragment", [
    ("run.npz", b"", "is empty"),
    ("run.npz", b"PK\x03\x04" + b"\x00" * 40, "truncated or corrupt"),
    ("run.mat", b"MATLAB 5.0 MAT-file" + b"\x00" * 200, "truncated or corrupt"),
    ("run.npz", b"time,a\n0,1\n", "not an NPZ file"),
])
def test_broken_simulation_files(tmp_path, capsys, name, content, fragment):
    path = tmp_path / name
    path.write_bytes(content)
    user_error(capsys, ["estimate", "paper-two-axle", *SHORT, "--simulation", path, "--out", tmp_path / "e.npz"],
                name, fragment, "--simulation")


@pytest.mark.parametrize("suffix", [".npz", ".mat"])
def test_truncated_simulation_file(short_simulation, tmp_path, capsys, suffix):
    result, _ = short_simulation
    data = result.save(tmp_path / f"whole{suffix}").read_bytes()
    (tmp_path / f"cut{suffix}").write_bytes(data[: len(data) * 2 // 3])
    user_error(capsys, ["estimate", "paper-two-axle", *SHORT, "--simulation", tmp_path / f"cut{suffix}",
                         "--out", tmp_path / "e.npz"], f"cut{suffix}", "truncated or corrupt")


def test_matlab_v73_data_file(tmp_path, capsys):
    path = tmp_path / "rec.mat"
    path.write_bytes(b"MATLAB 7.3 MAT-file, Platform: GLNXA64".ljust(512, b" ") + b"\x89HDF\r\n\x1a\n" + b"\0" * 64)
    user_error(capsys, ["estimate", "paper-two-axle", "--data", path, "--out", tmp_path / "e.csv"],
                "rec.mat", "v7.3", "-v7")


@pytest.mark.parametrize("content, fragments", [
    (b"", ("is empty",)),
    (b"time,body_acceleration\n0,1\n", ("1 sample",)),
    (b"time,body_acceleration\n0,1\n0.001,inf\n", ("'body_acceleration'", "sample 2", "inf")),
    (b"time,body_acceleration\n0,1\n0.001,-inf\n0.002,1\n", ("'body_acceleration'", "-inf")),
    (b"time,body_acceleration\n0,1\nnan,2\n", ("'time'", "sample 2")),
    (b"time,body_acceleration\n0,1\n0.001,1.2.3\n", ("line 3", "'body_acceleration'", "'1.2.3'")),
])
def test_broken_data_files(tmp_path, capsys, content, fragments):
    path = tmp_path / "rec.csv"
    path.write_bytes(content)
    user_error(capsys, ["estimate", "paper-two-axle", "--data", path, "--out", tmp_path / "e.csv"],
                "rec.csv", *fragments)


def test_one_sample_simulation_file(short_simulation, tmp_path, capsys):
    result, _ = short_simulation
    arrays = result.to_arrays()
    n_time = result.time.size
    one = {key: (np.asarray(value)[:1] if np.ndim(value) and np.shape(value)[0] == n_time else value)
           for key, value in arrays.items()}
    path = save_arrays(tmp_path / "one.npz", one)
    user_error(capsys, ["estimate", "paper-two-axle", *SHORT, "--simulation", path, "--out", tmp_path / "e.npz"],
                "one.npz", "1 sample")


def test_inf_in_simulation_file(short_simulation, tmp_path, capsys):
    result, _ = short_simulation
    arrays = result.to_arrays()
    arrays["suspension_elongation"] = np.array(arrays["suspension_elongation"])
    arrays["suspension_elongation"][3, 1] = np.inf
    path = save_arrays(tmp_path / "inf.npz", arrays)
    user_error(capsys, ["estimate", "paper-two-axle", *SHORT, "--simulation", path, "--out", tmp_path / "e.npz"],
                "inf.npz", "'suspension_elongation'", "(3, 1)")


# --- a folder where a file belongs ---------------------------------------------------------
@pytest.mark.parametrize("argv, fragments", [
    (["estimate", "paper-two-axle", "--simulation", "{dir}", "--out", "{tmp}/e.npz"], ("--simulation", "is a folder")),
    (["estimate", "paper-two-axle", "--data", "{dir}", "--out", "{tmp}/e.csv"], ("--data", "is a folder")),
    (["estimate", "paper-two-axle", "--out", "{dir}"], ("--out", "is a folder")),
    (["simulate", "paper-two-axle", "--out", "{dir}"], ("--out", "is a folder")),
    (["estimate", "paper-two-axle", "--out", "{tmp}/e.npz", "--metrics", "{dir}"], ("--metrics", "is a folder")),
    (["model", "{dir}"], ("is a folder",)),
    (["estimate", "paper-two-axle", "--out", "{tmp}/e.txt"], ("--out", ".npz or .mat or .csv")),
    (["estimate", "paper-two-axle", "--data", "{tmp}/none.csv", "--out", "{tmp}/e.csv"], ("--data", "does not exist")),
    (["estimate", "paper-two-axle", "--data", "{tmp}/a.csv", "--simulation", "{tmp}/b.npz", "--out", "{tmp}/e.csv"],
     ("--data", "--simulation", "not both")),
])
def test_folders_and_paths(tmp_path, capsys, argv, fragments):
    folder = tmp_path / "folder.npz"
    folder.mkdir()
    argv = [arg.replace("{dir}", str(folder)).replace("{tmp}", str(tmp_path)) for arg in argv]
    user_error(capsys, argv, *fragments)


# --- scenario files ----------------------------------------------------------------------
def _scenario_text():
    from importlib import resources

    return resources.files("vbitools.scenarios").joinpath("paper-two-axle.toml").read_text(encoding="utf-8")


@pytest.mark.parametrize("encode, fragment", [
    (lambda text: text.encode("utf-16"), "UTF-16"),
    (lambda text: text.encode("utf-16-le"), "binary"),   # no BOM: NUL bytes give it away
    (lambda text: b"\x7fELF\x02\x01\x01\x00" + bytes(range(256)), "binary"),
    (lambda text: text.encode("latin-1") + "é".encode("latin-1"), "not UTF-8"),
])
def test_scenario_file_encodings_refused(tmp_path, capsys, encode, fragment):
    path = tmp_path / "case.toml"
    path.write_bytes(encode(_scenario_text()))
    user_error(capsys, ["model", path, "--json"], "case.toml", fragment)


def test_scenario_file_with_utf8_bom_is_accepted(tmp_path, capsys):
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + _scenario_text().encode("utf-8"))
    assert main(["model", str(path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["inputs"] == ["contact0_acceleration", "contact1_acceleration"]


@pytest.mark.parametrize("override, fragments", [
    ("bridge.supports=[1,2]", ("bridge.supports[0]", "must be a table", "got 1")),
    ('bridge.supports=[{position=0.0}, "x"]', ("bridge.supports[1]", "'x'")),
    ("road.wavenumber_band=[0.011]", ("road.wavenumber_band", "2 items")),
    ("sensors.accelerations=[1]", ("sensors.accelerations[0]", "DOF name")),
    ("road.seed=-1", ("road.seed", "non-negative", "-1")),
    ("sensors.seed=-5", ("sensors.seed", "-5")),
])
def test_scenario_values(tmp_path, capsys, override, fragments):
    user_error(capsys, ["simulate", "paper-two-axle", "--set", override, "--out", tmp_path / "s.npz"], *fragments)
    assert not (tmp_path / "s.npz").exists()


def test_missing_required_key(tmp_path, capsys):
    text = _scenario_text().replace("length = 30.0", "")
    path = tmp_path / "nolength.toml"
    path.write_text(text, encoding="utf-8")
    user_error(capsys, ["simulate", path, "--out", tmp_path / "s.npz"], "bridge.length", "missing")
    text = _scenario_text().replace("speed = 20.0", "")
    path.write_text(text, encoding="utf-8")
    user_error(capsys, ["simulate", path, "--out", tmp_path / "s.npz"], "run.speed", "missing")


def _must_not_run(what):
    """A stand-in that fails the test if the work it replaces is started."""
    def run(*args, **kwargs):
        raise AssertionError(f"{what} ran although the input was refused first")
    return run


def test_mesh_too_large_for_memory_is_refused_before_allocating(tmp_path, capsys, monkeypatch):
    import vbitools.cli.simulate
    import vbitools.physics.bridge

    # 2 GiB available: 10000 elements need 8 * 12 * 20002^2 B = 36 GiB (DENSE_WORKSPACE arrays)
    monkeypatch.setattr(vbitools.physics.bridge, "available_memory", lambda: 2 * 2 ** 30)
    # Refused when the bridge model is built, before the simulation (which would assemble it).
    monkeypatch.setattr("vbitools.cli.simulate.simulate", _must_not_run("the simulation"))   # where the command calls it
    line = user_error(capsys, ["simulate", "paper-two-axle", "--set", "bridge.elements=10000",
                                "--out", tmp_path / "s.npz"], "bridge.elements = 10000", "GiB")
    assert "35.8 GiB" in line


# --- outputs -----------------------------------------------------------------------------
def test_output_equal_to_an_input_is_refused(short_simulation, tmp_path, capsys):
    _, path = short_simulation
    before = path.read_bytes()
    user_error(capsys, ["estimate", "paper-two-axle", *SHORT, "--simulation", path, "--out", path],
                "--out", "same file as --simulation")
    user_error(capsys, ["estimate", "paper-two-axle", *SHORT, "--simulation", path, "--out", tmp_path / "e.npz",
                         "--metrics", path], "--metrics", "same file as --simulation")
    user_error(capsys, ["estimate", "paper-two-axle", *SHORT, "--out", tmp_path / "x.npz",
                         "--metrics", tmp_path / "x.npz"], "--metrics", "same file as --out")
    assert path.read_bytes() == before


def test_symlink_and_read_only_outputs_are_not_replaced(tmp_path, capsys):
    target = tmp_path / "target.npz"
    target.write_bytes(b"precious")
    (tmp_path / "link.npz").symlink_to(target)
    user_error(capsys, ["simulate", "paper-two-axle", *SHORT, "--out", tmp_path / "link.npz"], "symbolic link")
    target.chmod(0o444)
    try:
        user_error(capsys, ["simulate", "paper-two-axle", *SHORT, "--out", target], "read-only")
    finally:
        target.chmod(0o644)
    assert target.read_bytes() == b"precious"


def test_a_failed_run_changes_no_earlier_output(short_simulation, tmp_path, capsys, monkeypatch):
    _, path = short_simulation
    out, metrics = tmp_path / "e.npz", tmp_path / "m.json"
    out.write_bytes(b"earlier estimate")
    metrics.write_text("{}")
    # checked before any work: the --metrics folder does not exist
    user_error(capsys, ["estimate", "paper-two-axle", *SHORT, "--simulation", path, "--out", out,
                         "--metrics", tmp_path / "missing" / "m.json"], "--metrics", "does not exist")
    assert out.read_bytes() == b"earlier estimate"

    # the metrics write fails after the estimate file is complete: neither output changes
    import vbitools.pipeline.estimate

    def failing_write_json(target, document):
        raise OSError(28, "No space left on device", str(target))

    monkeypatch.setattr(vbitools.pipeline.estimate, "write_json", failing_write_json)   # where the pipeline calls it
    user_error(capsys, ["estimate", "paper-two-axle", *SHORT, "--simulation", path, "--out", out,
                         "--metrics", metrics], "No space left on device")
    assert out.read_bytes() == b"earlier estimate" and metrics.read_text() == "{}"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["e.npz", "m.json", "missing"] or \
        sorted(p.name for p in tmp_path.iterdir()) == ["e.npz", "m.json"]


def test_metrics_json_is_strict(short_simulation, tmp_path, capsys):
    _, path = short_simulation
    metrics = tmp_path / "m.json"
    assert main(["estimate", "paper-two-axle", *SHORT, "--simulation", str(path), "--out", str(tmp_path / "e.csv"),
                 "--metrics", str(metrics)]) == 0
    document = json.loads(metrics.read_text(), parse_constant=lambda name: pytest.fail(f"bare {name}"))
    assert len(document["relative_rms_error"]) == 2
    # the simulation route writes the same CSV columns as the recording route
    header = (tmp_path / "e.csv").read_text().splitlines()[0]
    assert header == ("time,contact0_acceleration,contact1_acceleration,"
                      "contact0_acceleration_std,contact1_acceleration_std")


# --- bugs, warnings, process behaviour -----------------------------------------------------
def test_an_internal_error_shows_a_traceback_and_exits_1(monkeypatch, capsys, tmp_path):
    import vbitools.cli.estimate

    def broken(*args, **kwargs):
        return np.linalg.inv(np.zeros((2, 2)))    # LinAlgError is a ValueError, but raised inside NumPy: a bug

    monkeypatch.setattr(vbitools.cli.estimate, "run_estimation", broken)
    status = main(["estimate", "paper-two-axle", "--out", str(tmp_path / "e.npz")])
    err = capsys.readouterr().err
    assert status == 1 and "Traceback" in err and "LinAlgError" in err and "internal error" in err


def test_main_does_not_replace_showwarning_globally(capsys):
    before = warnings.showwarning
    assert main(["model", "paper-two-axle", "--json"]) == 0
    assert warnings.showwarning is before


def test_warnings_are_one_line_during_the_run(short_simulation, tmp_path, capsys):
    result, _ = short_simulation
    columns = {"time": result.time, "body_acceleration": result.vehicle_acceleration[:, 0],
               "pitch_acceleration": result.vehicle_acceleration[:, 1], "unused": np.zeros(result.time.size)}
    path = save_csv(tmp_path / "r.csv", columns)
    assert main(["estimate", "paper-two-axle", "--set", 'sensors.accelerations=["body", "pitch"]',
                 "--set", "sensors.elongations=[]", "--data", str(path), "--out", str(tmp_path / "e.csv")]) == 0
    err = capsys.readouterr().err
    assert "vbitools: warning: " in err and "'unused'" not in err and "unused" in err
    assert "measured.py" not in err and "workflow.py" not in err     # no source location


def _run(argv, **kwargs):
    return subprocess.run([sys.executable, "-m", "vbitools.cli", *map(str, argv)], capture_output=True, text=True,
                          **kwargs)


def test_user_error_in_a_real_process(tmp_path):
    proc = _run(["simulate", "paper-two-axle", "--set", "bridge.supports=[1,2]", "--out", tmp_path / "s.npz"])
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert "bridge.supports[0]" in proc.stderr


def test_closed_pipe_ends_quietly(tmp_path):
    """``vbitools road ... | head -c 0``: the reader is gone; no traceback, no 'Exception ignored', status 141."""
    read, write = os.pipe()
    os.close(read)                            # nobody will ever read stdout
    # `road` (its one line of summary) rather than a command that builds a model: the same handler of a
    # closed stdout, without the seconds of a model in the new process.
    try:
        proc = subprocess.run([sys.executable, "-m", "vbitools.cli", "road", "--profile", "smooth", "--length", "10",
                               "--out", str(tmp_path / "road.npz")],
                              stdout=write, stderr=subprocess.PIPE, text=True, timeout=60)
    finally:
        os.close(write)
    assert proc.returncode == 141 and proc.stderr == "", proc.stderr


@pytest.mark.parametrize("signum, status, word", [
    (signal.SIGTERM, 143, "terminated"),
    pytest.param(signal.SIGINT, 130, "interrupted", marks=pytest.mark.slow),   # same clean-up path as SIGTERM
])
def test_killed_simulation_keeps_the_previous_output_and_leaves_no_temporary(tmp_path, signum, status, word):
    """A simulation killed mid-run leaves the previous output intact and no temporary file."""
    out = tmp_path / "run.npz"
    out.write_bytes(b"the previous run")
    # The direct solver reports progress every 1 % of its step loop; with 60 s of tail at 1 ms the run
    # takes far longer than the 2 s after which the progress bar appears.
    proc = subprocess.Popen([sys.executable, "-m", "vbitools.cli", "simulate", "paper-two-axle", "--method", "direct",
                             "--set", "run.tail_time=60", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    first = proc.stderr.read(1)               # blocks until the progress bar starts: the run is under way
    assert proc.poll() is None, "the run ended before it could be interrupted"
    proc.send_signal(signum)
    _, rest = proc.communicate(timeout=120)
    err = (first + rest).decode()
    assert proc.returncode == status, err
    assert f"vbitools simulate: {word}" in err and "Traceback" not in err
    assert out.read_bytes() == b"the previous run"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.npz"]


def test_reproduce_checks_its_outputs_before_any_work(tmp_path, capsys, monkeypatch):
    folder = tmp_path / "figures"
    folder.mkdir()
    locked = folder / "fig5_two_axle.png"
    locked.write_bytes(b"an earlier figure")
    locked.chmod(0o444)
    # refused before the two simulations (which take several seconds)
    monkeypatch.setattr("vbitools.cli.reproduce.reproduce", _must_not_run("reproduce"))   # where the command calls it
    try:
        user_error(capsys, ["reproduce", "--out", folder], "fig5_two_axle.png", "read-only")
    finally:
        locked.chmod(0o644)
    assert sorted(p.name for p in folder.iterdir()) == [locked.name]
    (tmp_path / "plain").write_text("x")
    user_error(capsys, ["reproduce", "--out", tmp_path / "plain"], "not a folder")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="address-space limit via resource (Linux)")
def test_mesh_too_large_under_an_address_space_limit_in_a_real_process(tmp_path):
    """With ``ulimit -v`` 4 GiB, 5000 elements (8.9 GiB estimated) stop at once with one line, no crash."""
    import resource

    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (4 * 2 ** 30, 4 * 2 ** 30))

    proc = subprocess.run([sys.executable, "-m", "vbitools.cli", "simulate", "paper-two-axle",
                           "--set", "bridge.elements=5000", "--out", str(tmp_path / "s.npz")],
                          capture_output=True, text=True, preexec_fn=limit, timeout=120)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    assert "bridge.elements = 5000" in proc.stderr and "4.0 GiB available" in proc.stderr
