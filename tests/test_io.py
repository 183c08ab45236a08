"""Atomic outputs, output-path checks, strict JSON and the readers' behaviour on broken files."""

import io
import json
import os
import zipfile

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vbitools._io import (
    atomic_path,
    atomic_paths,
    check_distinct_paths,
    check_output_path,
    json_safe,
    load_arrays,
    save_arrays,
    save_csv,
    save_json,
)
from vbitools.errors import DataFileError, OutputPathError, VbitoolsError
from vbitools.sensing.recordings import read_recording


def _leftovers(folder):
    """Temporary files of the atomic writer (hidden names) still in ``folder``."""
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


# --- atomic writing ------------------------------------------------------------------
def test_failed_write_keeps_the_previous_file_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "run.npz"
    save_arrays(target, {"x": np.arange(3.0)})
    before = target.read_bytes()
    with pytest.raises(RuntimeError):
        with atomic_path(target) as temporary:
            temporary.write_bytes(b"half")
            raise RuntimeError("the run failed while writing")
    assert target.read_bytes() == before
    assert _leftovers(tmp_path) == []


def test_keyboard_interrupt_while_writing_leaves_no_temporary(tmp_path):
    target = tmp_path / "m.json"
    with pytest.raises(KeyboardInterrupt):
        with atomic_path(target) as temporary:
            temporary.write_text("{")
            raise KeyboardInterrupt
    assert not target.exists() and _leftovers(tmp_path) == []


def test_a_group_of_outputs_changes_together_or_not_at_all(tmp_path):
    out, metrics = tmp_path / "e.npz", tmp_path / "m.json"
    out.write_bytes(b"old estimate")
    with pytest.raises(OSError):
        with atomic_paths([out, metrics], names=["--out", "--metrics"]) as (first, second):
            first.write_bytes(b"new estimate")
            raise OSError("disk full while writing --metrics")
    # the first output was complete, but the run failed: it is not replaced
    assert out.read_bytes() == b"old estimate" and not metrics.exists()
    assert _leftovers(tmp_path) == []
    with atomic_paths([out, metrics]) as (first, second):
        first.write_bytes(b"new estimate")
        second.write_text("{}")
    assert out.read_bytes() == b"new estimate" and metrics.read_text() == "{}"


def test_written_files_get_the_umask_mode_not_mkstemp_0600(tmp_path):
    umask = os.umask(0o022)
    try:
        path = save_json(tmp_path / "a.json", {"a": 1})
    finally:
        os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o644


def test_npz_and_mat_round_trip(tmp_path):
    arrays = {"time": np.linspace(0, 1, 5), "values": np.arange(10.0).reshape(5, 2), "names": np.array(["a", "bc"])}
    for suffix in (".npz", ".mat"):
        loaded = load_arrays(save_arrays(tmp_path / f"f{suffix}", arrays))
        np.testing.assert_array_equal(loaded["time"], arrays["time"])
        np.testing.assert_array_equal(loaded["values"], arrays["values"])
        assert list(loaded["names"]) == ["a", "bc"]


# --- output checks -------------------------------------------------------------------
def test_output_checks(tmp_path):
    (tmp_path / "folder").mkdir()
    with pytest.raises(OutputPathError, match="is a folder"):
        check_output_path(tmp_path / "folder", name="--out")
    with pytest.raises(OutputPathError, match="does not exist"):
        check_output_path(tmp_path / "missing" / "a.npz", name="--out")
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputPathError, match="is a file, not a folder"):
        check_output_path(tmp_path / "file" / "a.npz", name="--out")
    with pytest.raises(OutputPathError, match=r"\.npz or \.mat"):
        check_output_path(tmp_path / "a.txt", suffixes=(".npz", ".mat"), name="--out")


def test_symbolic_link_output_is_not_replaced(tmp_path):
    target = tmp_path / "real.npz"
    target.write_bytes(b"keep")
    link = tmp_path / "link.npz"
    link.symlink_to(target)
    with pytest.raises(OutputPathError, match="symbolic link"):
        save_arrays(link, {"x": np.zeros(2)})
    assert link.is_symlink() and target.read_bytes() == b"keep"


def test_read_only_output_is_not_replaced(tmp_path):
    target = tmp_path / "locked.json"
    target.write_text("keep")
    target.chmod(0o444)
    try:
        # os.replace would silently replace a read-only file (only the folder's mode counts): refuse.
        with pytest.raises(OutputPathError, match="read-only"):
            save_json(target, {"a": 1})
        assert target.read_text() == "keep"
    finally:
        target.chmod(0o644)


def test_an_output_equal_to_an_input_or_another_output_is_refused(tmp_path):
    run = tmp_path / "run.npz"
    run.write_bytes(b"x")
    with pytest.raises(OutputPathError, match="--out .* same file as --simulation"):
        check_distinct_paths({"--out": run}, {"--simulation": run})
    # the same file under another name (./, .., a symlink) is the same file
    alias = tmp_path / "sub"
    alias.mkdir()
    with pytest.raises(OutputPathError, match="same file as --simulation"):
        check_distinct_paths({"--out": alias / ".." / "run.npz"}, {"--simulation": run})
    (tmp_path / "alias.npz").symlink_to(run)
    with pytest.raises(OutputPathError, match="same file as --simulation"):
        check_distinct_paths({"--out": tmp_path / "alias.npz"}, {"--simulation": run})
    with pytest.raises(OutputPathError, match="--metrics .* same file as --out"):
        check_distinct_paths({"--out": tmp_path / "a.json", "--metrics": tmp_path / "a.json"})
    check_distinct_paths({"--out": tmp_path / "a.npz", "--metrics": None}, {"--simulation": run})


# --- JSON ----------------------------------------------------------------------------
def test_json_is_strict_nan_and_inf_become_null(tmp_path):
    path = save_json(tmp_path / "m.json", {"a": float("nan"), "b": [1.0, float("inf"), np.float64(-np.inf)],
                                           "c": np.array([np.nan, 2.0]), "d": np.int64(3), "e": (True, None)})
    text = path.read_text()
    assert "NaN" not in text and "Infinity" not in text
    # json.loads with a hook that rejects the non-standard constants proves the file is strict JSON
    document = json.loads(text, parse_constant=lambda name: pytest.fail(f"bare {name} in JSON"))
    assert document == {"a": None, "b": [1.0, None, None], "c": [None, 2.0], "d": 3, "e": [True, None]}
    with pytest.raises(TypeError):
        json_safe({"x": object()})


def test_csv_round_trip_is_exact_and_nan_is_an_empty_cell(tmp_path):
    rng = np.random.default_rng(4)
    columns = {"time": np.arange(6) * 1e-3, "a": rng.standard_normal(6) * 1e-7, "b": rng.standard_normal(6) * 1e5}
    columns["a"][2] = np.nan
    path = save_csv(tmp_path / "x.csv", columns)
    lines = path.read_text().splitlines()
    assert lines[0] == "time,a,b" and lines[3].split(",")[1] == ""
    recording = read_recording(path)
    # repr() is the shortest text that reads back to the same double: exact round trip
    np.testing.assert_array_equal(recording.time, columns["time"])
    np.testing.assert_array_equal(recording.channels["a"], columns["a"])
    np.testing.assert_array_equal(recording.channels["b"], columns["b"])


# --- broken input files --------------------------------------------------------------
def _valid_npz() -> bytes:
    buffer = io.BytesIO()
    np.savez(buffer, time=np.arange(50) * 1e-3, body_acceleration=np.sin(np.arange(50.0)))
    return buffer.getvalue()


def _valid_mat() -> bytes:
    from scipy.io import savemat

    buffer = io.BytesIO()
    savemat(buffer, {"time": np.arange(50) * 1e-3, "body_acceleration": np.sin(np.arange(50.0))})
    return buffer.getvalue()


def _valid_csv() -> bytes:
    rows = ["time,body_acceleration"] + [f"{k * 1e-3!r},{float(np.sin(k))!r}" for k in range(50)]
    return ("\n".join(rows) + "\n").encode()


_VALID = {".npz": _valid_npz(), ".mat": _valid_mat(), ".csv": _valid_csv()}


@pytest.mark.parametrize("suffix", sorted(_VALID))
def test_valid_files_read(tmp_path, suffix):
    path = tmp_path / f"rec{suffix}"
    path.write_bytes(_VALID[suffix])
    recording = read_recording(path)
    # 50 samples at 1 ms; sin(k) written exactly
    assert recording.time_step == pytest.approx(1e-3, rel=1e-12)
    np.testing.assert_allclose(recording.channels["body_acceleration"], np.sin(np.arange(50.0)), rtol=0, atol=0)


@pytest.mark.parametrize("suffix, damage, fragment", [
    *[(suffix, lambda data: b"", "empty") for suffix in sorted(_VALID)],
    (".npz", lambda data: data[: len(data) // 2], "truncated or corrupt"),
    (".mat", lambda data: data[: len(data) // 2], "truncated or corrupt"),
    (".npz", lambda data: data[:10], "truncated or corrupt"),
    (".mat", lambda data: data[:10], "too short"),
    # a CSV cut in the middle of a row: that row lacks cells
    (".csv", lambda data: data[: data.index(b",", len(data) // 2)], r"line \d+: 1 cells, the header has 2"),
    (".npz", lambda data: b"\x00" * len(data), "not an NPZ"),
    (".mat", lambda data: b"\x00" * len(data), "not a MATLAB 5/7 MAT file"),
    (".csv", lambda data: b"\x00" * len(data), "binary"),
    (".csv", lambda data: "time,a\n0,1\n".encode("utf-16"), "UTF-16"),
    (".csv", lambda data: data.split(b"\n")[0] + b"\n", "no samples"),
    (".csv", lambda data: b"time,a\n0,1\n", "1 sample"),
    (".csv", lambda data: b"time,a\n0,1\n0.001,inf\n", "sample 2 is inf"),
    (".csv", lambda data: b"time,a\n0,1\n,2\n", "'time' sample 2"),
    (".csv", lambda data: b"time,a\n0,1\n0.001,x\n", "line 3, column 'a': 'x' is not a number"),
    (".csv", lambda data: b"a,b\n0,1\n", "'time' column"),
    (".csv", lambda data: b"time;a\n0;1,5\n0,001;2\n", "decimal comma"),
    (".csv", lambda data: b"time,a\n0,1\n0.001,1\n0.003,1\n", "not uniformly sampled"),
    (".csv", lambda data: b"time,a\n0,1\n0.001,1\n0.001,1\n", "must increase"),
])
def test_damaged_files_give_a_data_file_error_naming_the_file(tmp_path, suffix, damage, fragment):
    path = tmp_path / f"broken{suffix}"
    path.write_bytes(damage(_VALID[suffix]))
    with pytest.raises(DataFileError, match=fragment) as info:
        read_recording(path)
    assert "broken" + suffix in str(info.value) and "\n" not in str(info.value)


def test_matlab_v73_is_recognised(tmp_path):
    # A v7.3 MAT file is HDF5 with a 512-byte MATLAB header; the HDF5 signature follows at byte 512.
    header = b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Mon Jan  1 00:00:00 2024 HDF5 schema 1.00 ."
    data = header.ljust(116, b" ") + b"\x00" * 8 + b"\x00\x02IM" + b"\x00" * (512 - 128)
    path = tmp_path / "v73.mat"
    path.write_bytes(data + b"\x89HDF\r\n\x1a\n" + b"\x00" * 64)
    with pytest.raises(DataFileError, match="v7.3"):
        load_arrays(path)


def test_npy_and_pickled_object_arrays_are_refused(tmp_path):
    np.save(tmp_path / "single.npz", np.zeros(3))        # .npy content under an .npz name
    os.replace(tmp_path / "single.npz.npy", tmp_path / "single.npz")
    with pytest.raises(DataFileError, match="single-array .npy"):
        load_arrays(tmp_path / "single.npz")
    np.savez(tmp_path / "objects.npz", a=np.array([{"x": 1}], dtype=object))
    with pytest.raises(DataFileError, match="objects.npz"):
        load_arrays(tmp_path / "objects.npz")


def test_a_folder_and_a_missing_file_are_data_file_errors(tmp_path):
    with pytest.raises(DataFileError, match="is a folder"):
        load_arrays(tmp_path)
    with pytest.raises(DataFileError, match="does not exist"):
        read_recording(tmp_path / "nothing.csv")


@settings(max_examples=60, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(suffix=st.sampled_from(sorted(_VALID)), data=st.data())
def test_random_corruption_never_escapes_as_another_exception(tmp_path, suffix, data):
    """Random byte edits, cuts and insertions: the reader either reads or raises DataFileError."""
    raw = bytearray(_VALID[suffix])
    for _ in range(data.draw(st.integers(1, 6), label="edits")):
        kind = data.draw(st.sampled_from(["flip", "cut", "insert"]), label="kind")
        position = data.draw(st.integers(0, max(len(raw) - 1, 0)), label="position")
        if kind == "flip" and raw:
            raw[position] = data.draw(st.integers(0, 255), label="byte")
        elif kind == "cut":
            del raw[position: position + data.draw(st.integers(1, 64), label="length")]
        else:
            raw[position:position] = data.draw(st.binary(min_size=1, max_size=16), label="bytes")
    path = tmp_path / f"fuzz{suffix}"
    path.write_bytes(bytes(raw))
    try:
        recording = read_recording(path)
    except VbitoolsError as error:
        assert isinstance(error, ValueError) and str(error) and "\n" not in str(error)
    else:
        # what was read is a valid recording: finite, uniform time
        assert np.all(np.isfinite(recording.time)) and recording.time_step > 0


def test_zip_with_a_bad_crc_is_reported(tmp_path):
    raw = bytearray(_valid_npz())
    with zipfile.ZipFile(io.BytesIO(bytes(raw))) as archive:
        info = archive.infolist()[0]
    # flip a byte inside the first member's data: the CRC check must catch it
    raw[info.header_offset + 30 + len(info.filename) + info.file_size // 2] ^= 0xFF
    path = tmp_path / "crc.npz"
    path.write_bytes(bytes(raw))
    with pytest.raises(DataFileError, match="truncated or corrupt"):
        load_arrays(path)


@pytest.mark.parametrize("delimiter", [",", ";", "\t"])
def test_fast_and_careful_csv_parsers_agree(tmp_path, delimiter):
    """Plain files go through numpy.loadtxt; a quote anywhere forces the cell-by-cell parser: same numbers."""
    rng = np.random.default_rng(8)
    table = rng.standard_normal((40, 3))
    table[:, 0] = np.arange(40) * 0.01
    table[3, 1] = table[0, 2] = table[39, 2] = table[17, 1] = np.nan
    rows = [delimiter.join("" if v != v else repr(float(v)) for v in row) for row in table]
    rows[5] = rows[5].replace(delimiter, f" {delimiter} ")                        # spaces around cells
    text = delimiter.join(["time", "a", "b"]) + "\r\n" + "\r\n".join(rows) + "\r\n\r\n"   # CRLF, blank end
    plain, quoted = tmp_path / "plain.csv", tmp_path / "quoted.csv"
    plain.write_text(text, newline="")
    quoted.write_text(text.replace("time", '"time"', 1), newline="")
    from vbitools.sensing.recordings import _read_plain_csv

    assert _read_plain_csv(text) is not None and _read_plain_csv(quoted.read_text()) is None
    fast, careful = read_recording(plain), read_recording(quoted)
    np.testing.assert_array_equal(fast.time, careful.time)
    for name in ("a", "b"):
        np.testing.assert_array_equal(fast.channels[name], careful.channels[name])
        np.testing.assert_array_equal(fast.channels[name], table[:, 1 + ("a", "b").index(name)])


@pytest.mark.parametrize("compress", [False, True])
def test_mat_structure_check_accepts_plain_arrays_and_refuses_cells_and_structs(tmp_path, compress):
    """The MAT pre-check (which keeps scipy's reader away from files that can crash it) accepts every plain type."""
    from scipy.io import savemat

    plain = {"d": np.linspace(0, 1, 7), "i8": np.arange(5, dtype=np.int8), "u16": np.arange(3, dtype=np.uint16),
             "i64": np.arange(4, dtype=np.int64), "f32": np.ones(3, np.float32), "flag": np.array([True, False]),
             "z": np.array([1 + 2j, 3j]), "text": np.array(["ab", "cd"]), "empty": np.zeros((0, 3)),
             "small": np.array([7.0]), "matrix": np.arange(12.0).reshape(3, 4)}
    path = tmp_path / "plain.mat"
    savemat(path, plain, do_compression=compress)
    loaded = load_arrays(path)
    np.testing.assert_array_equal(loaded["d"], plain["d"])
    np.testing.assert_array_equal(loaded["z"], plain["z"])
    np.testing.assert_array_equal(loaded["matrix"], plain["matrix"])
    assert list(loaded["text"]) == ["ab", "cd"]
    for name, value in (("cell", np.array([np.zeros(2), "x"], dtype=object)), ("struct", {"a": 1.0})):
        savemat(tmp_path / f"{name}.mat", {"time": np.arange(3.0), name: value}, do_compression=compress)
        with pytest.raises(DataFileError, match="cell array, struct"):
            load_arrays(tmp_path / f"{name}.mat")


def test_mat_files_with_inconsistent_sizes_are_refused_before_scipy_reads_them(tmp_path):
    """Sizes that disagree with the file (scipy's reader can crash on such files) give a DataFileError."""
    import struct

    raw = bytearray(_valid_mat())            # uncompressed: variables at byte 128 and after the first
    first_size = struct.unpack("<I", raw[132:136])[0]
    cases = {}
    bad_type = bytearray(raw)
    bad_type[128:132] = struct.pack("<I", 99)                       # unknown element type
    cases["type"] = bad_type
    too_long = bytearray(raw)
    too_long[132:136] = struct.pack("<I", first_size + 10_000)       # variable runs past the end of the file
    cases["size"] = too_long
    # the first variable's dimensions (after the 16-byte flags element) say 10^6 x 1 values: no data for them
    dims = bytearray(raw)
    dims[136 + 16 + 8:136 + 16 + 16] = struct.pack("<ii", 1_000_000, 1)
    cases["dims"] = dims
    for name, data in cases.items():
        path = tmp_path / f"{name}.mat"
        path.write_bytes(bytes(data))
        with pytest.raises(DataFileError, match="truncated or corrupt"):
            load_arrays(path)
