"""Safe reading and atomic writing of the files vbitools exchanges (NPZ, MAT, CSV, JSON).

Writing
-------
A file is first written to a temporary file in the destination folder (a
hidden name ``.<name>.<pid>@<host>.<random><suffix>``, with the writer's
process id and host name) and then moved into place with
:func:`os.replace`, which is atomic within one file system: a reader sees the
old file or the new one, never a half-written one.  :class:`atomic_paths`
does this for several files at once, so a run that fails while writing its
second output (say ``--metrics``) leaves the first (``--out``) untouched.
On any exception -- including ``KeyboardInterrupt`` and the ``SystemExit``
the command raises on SIGTERM -- the temporary files are removed.  A process
killed outright (SIGKILL, out of memory, power loss) cannot remove its
temporary files; the next writer of the same output removes those whose
writer, on this host, is no longer running (:func:`remove_stale_temporaries`).

Before any work starts, :func:`check_output_path` checks that an output can
be written: its folder exists and is writable, it is not a folder, not a
symbolic link (a link is not silently replaced by a file) and not a
read-only file; :func:`check_distinct_paths` refuses an output that is the
same file as an input or as another output.

Reading
-------
:func:`load_arrays` reads NPZ and MATLAB 5 files and turns every way such a
file can be broken -- missing, empty, a folder, truncated, corrupt, MATLAB
v7.3 (HDF5), object arrays -- into one :class:`vbitools.errors.DataFileError`
that names the file.  NaN and infinite values are left to the caller, which
knows whether a missing sample is allowed.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import socket
import stat
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from vbitools.errors import DataFileError, OutputPathError

__all__ = [
    "ARRAY_SUFFIXES",
    "atomic_path",
    "atomic_paths",
    "remove_stale_temporaries",
    "check_output_path",
    "check_input_file",
    "check_distinct_paths",
    "save_arrays",
    "load_arrays",
    "save_json",
    "save_csv",
    "json_safe",
    "write_arrays",
    "write_json",
    "folder_lock",
    "write_csv",
]

#: File suffixes :func:`save_arrays` writes: NumPy NPZ and MATLAB 5.
ARRAY_SUFFIXES = (".npz", ".mat")

#: Prefix of the temporary files (hidden, and recognisable if a run is killed with SIGKILL).
TEMPORARY_PREFIX = "."


def _host() -> str:
    """This host's name as it appears in temporary file names (letters, digits and ``-`` only)."""
    return re.sub(r"[^A-Za-z0-9-]", "-", socket.gethostname() or "host")[:32]


#: Longest file name most file systems take, bytes.
_NAME_MAX = 255


def _temporary_prefix(path: Path, suffix: str) -> str:
    """The start of this process's temporary file names for ``path``: ``.<name>.<pid>@<host>.``.

    A name so long that the writer's id would not fit gets the plain prefix
    ``.<name>.`` (its temporary file cannot be told stale later).
    """
    prefix = f"{TEMPORARY_PREFIX}{path.name}.{os.getpid()}@{_host()}."
    if len(os.fsencode(prefix + "x" * 8 + suffix)) > _NAME_MAX:
        prefix = f"{TEMPORARY_PREFIX}{path.name}."
    return prefix


def _process_alive(pid: int) -> bool:
    """Whether process ``pid`` runs on this host (when that cannot be told, assume it does)."""
    if os.name == "nt":  # os.kill(pid, 0) would terminate the process on Windows
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError):  # it exists (another user's), or the check is not possible
        return True
    return True


def remove_stale_temporaries(path: str | os.PathLike) -> list[Path]:
    """Remove the temporary files of ``path`` left by writers that were killed.

    A temporary file of ``path`` is named ``.<name>.<pid>@<host>.<random><suffix>``
    (see :class:`atomic_paths`); it is stale when it was written on this host
    by a process that no longer runs.  Temporary files of running writers,
    of other hosts (a shared folder), and files of any other name are left
    alone.

    Parameters
    ----------
    path : str or Path
        The output whose stale temporary files are removed.

    Returns
    -------
    list of Path
        The files removed.
    """
    path = Path(path)
    pattern = re.compile(re.escape(f"{TEMPORARY_PREFIX}{path.name}.") + r"(\d+)@" + re.escape(_host())
                         + r"\.[A-Za-z0-9_]+(\.[^/\\]*)?")
    removed = []
    try:
        candidates = list(path.parent.glob(f"{TEMPORARY_PREFIX}{_glob_escape(path.name)}.*@*"))
    except OSError:
        return removed
    for candidate in candidates:
        match = pattern.fullmatch(candidate.name)
        if match is None or int(match.group(1)) == os.getpid() or _process_alive(int(match.group(1))):
            continue
        try:
            if candidate.is_file() and not candidate.is_symlink():
                candidate.unlink()
                removed.append(candidate)
        except OSError:  # removed by another writer meanwhile, or not ours to remove
            pass
    return removed


def _glob_escape(text: str) -> str:
    """``text`` with the wildcard characters of :meth:`pathlib.Path.glob` escaped."""
    return re.sub(r"([*?[])", r"[\1]", text)


class atomic_paths:
    """Context manager yielding temporary paths that replace ``paths`` together on success.

    Every destination is checked with :func:`check_output_path` first.  On a
    clean exit the temporary files are renamed into place (in the order
    given); on an exception they are removed and no destination changes.

    Parameters
    ----------
    paths : sequence of str or Path
        Final destinations.
    names : sequence of str, optional
        What each path is, for messages (e.g. ``"--out"``); default ``"output"``.
    suffixes : sequence of str, optional
        Suffix of each temporary file; default the destination's (libraries
        such as numpy append ``.npz`` when it is missing).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> with atomic_paths([folder / "a.txt", folder / "b.txt"]) as (a, b):
    ...     _ = a.write_text("first"); _ = b.write_text("second")
    >>> sorted(p.name for p in folder.iterdir())
    ['a.txt', 'b.txt']
    """

    def __init__(self, paths: Sequence[str | os.PathLike], *, names: Sequence[str] | None = None,
                 suffixes: Sequence[str] | None = None):
        self.paths = [Path(path) for path in paths]
        self.names = list(names) if names is not None else ["output"] * len(self.paths)
        self.suffixes = list(suffixes) if suffixes is not None else [path.suffix for path in self.paths]
        self._temporaries: list[Path] = []

    def __enter__(self) -> list[Path]:
        for index, (path, name) in enumerate(zip(self.paths, self.names)):
            check_output_path(path, name=name)
            check_distinct_paths({name: path}, dict(zip(self.names[:index], self.paths[:index])))
        try:
            for path, suffix in zip(self.paths, self.suffixes):
                remove_stale_temporaries(path)
                handle, temporary = tempfile.mkstemp(prefix=_temporary_prefix(path, suffix),
                                                     suffix=suffix, dir=path.parent)
                self._temporaries.append(Path(temporary))
                os.close(handle)
        except BaseException:
            self._remove_temporaries()
            raise
        return list(self._temporaries)

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is not None:
            self._remove_temporaries()
            if isinstance(exc, OSError):
                self._name_destination(exc)
            return False
        try:
            # mkstemp creates 0600 files; give the results the usual umask-based mode.
            umask = os.umask(0)
            os.umask(umask)
            for temporary in self._temporaries:
                os.chmod(temporary, 0o666 & ~umask)
            for temporary, path in zip(self._temporaries, self.paths):
                os.replace(temporary, path)
        finally:
            self._remove_temporaries()
        return False

    def _name_destination(self, error: OSError) -> None:
        """Let an error of writing a temporary file (disk full, quota) name the output instead.

        A failed ``write`` raises an ``OSError`` without a file name ("No space
        left on device"); one naming a temporary file names a hidden file the
        user never asked for.
        """
        temporaries = {os.fspath(temporary): path for temporary, path in zip(self._temporaries, self.paths)}
        if error.filename is not None and os.fspath(error.filename) in temporaries:
            error.filename = os.fspath(temporaries[os.fspath(error.filename)])
        elif error.filename is None:
            error.filename = ", ".join(os.fspath(path) for path in self.paths)

    def _remove_temporaries(self) -> None:
        for temporary in self._temporaries:
            try:
                temporary.unlink(missing_ok=True)
            except OSError:
                pass


class atomic_path:
    """Context manager yielding one temporary path that replaces ``path`` on success.

    Parameters
    ----------
    path : str or Path
        Final destination (checked with :func:`check_output_path`).
    suffix : str, optional
        Suffix of the temporary file; default the destination's (libraries
        such as numpy append ``.npz`` when it is missing).
    name : str
        What the path is, for messages (e.g. ``"--out"``).
    """

    def __init__(self, path: str | os.PathLike, *, suffix: str | None = None, name: str = "output"):
        self.path = Path(path)
        self.suffix = self.path.suffix if suffix is None else suffix
        self._group = atomic_paths([self.path], names=[name], suffixes=[self.suffix])

    def __enter__(self) -> Path:
        (temporary,) = self._group.__enter__()
        return temporary

    def __exit__(self, exc_type, exc, tb) -> bool:
        return self._group.__exit__(exc_type, exc, tb)


def check_output_path(path: str | os.PathLike, *, suffixes: tuple[str, ...] | None = None,
                      name: str = "output") -> Path:
    """Check, before any work is done, that ``path`` can be written and may be replaced.

    Parameters
    ----------
    path : str or Path
        Destination file.
    suffixes : tuple of str, optional
        Allowed suffixes (case-insensitive), e.g. :data:`ARRAY_SUFFIXES`.
    name : str
        What the path is, for the message (e.g. ``"--out"``).

    Returns
    -------
    Path

    Raises
    ------
    vbitools.errors.OutputPathError
        The suffix is not allowed; the folder does not exist, is not a folder
        or is not writable; the path is a folder, a symbolic link, or a
        read-only file.
    """
    path = Path(path)
    if suffixes is not None and path.suffix.lower() not in suffixes:
        raise OutputPathError(f"{name} {str(path)!r} must end in {' or '.join(suffixes)}, "
                              f"got suffix {path.suffix or '(none)'!r}")
    folder = path.parent                   # Path("x.npz").parent is Path(".")
    if not folder.exists():
        raise OutputPathError(f"{name}: output folder {str(folder)!r} does not exist")
    if not folder.is_dir():
        raise OutputPathError(f"{name}: {str(folder)!r} is a file, not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise OutputPathError(f"{name}: output folder {str(folder)!r} is not writable")
    if path.is_symlink():
        raise OutputPathError(f"{name} {str(path)!r} is a symbolic link; vbitools does not replace links "
                              f"(write to its target {os.path.realpath(path)!r} or remove the link)")
    if path.is_dir():
        raise OutputPathError(f"{name} {str(path)!r} is a folder, not a file")
    if path.exists():
        mode = path.stat().st_mode
        if not stat.S_ISREG(mode):
            raise OutputPathError(f"{name} {str(path)!r} exists and is not a regular file")
        if not mode & (stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH):
            raise OutputPathError(f"{name} {str(path)!r} is read-only; vbitools does not replace it "
                                  f"(make it writable or choose another name)")
    return path


def check_input_file(path: str | os.PathLike, *, name: str = "file") -> Path:
    """Check that ``path`` is an existing, non-empty regular file.

    Parameters
    ----------
    path : str or Path
        Input file.
    name : str
        What the file is, for the message (e.g. ``"--data"``).

    Raises
    ------
    vbitools.errors.DataFileError
        Missing, a folder, or empty.
    """
    path = Path(path)
    if path.is_dir():
        raise DataFileError(f"{name} {str(path)!r} is a folder, not a file")
    if not path.exists():
        raise DataFileError(f"{name} {str(path)!r} does not exist")
    if not path.is_file():
        raise DataFileError(f"{name} {str(path)!r} is not a regular file")
    if path.stat().st_size == 0:
        raise DataFileError(f"{name} {str(path)!r} is empty (0 bytes)")
    return path


def check_distinct_paths(outputs: Mapping[str, str | os.PathLike | None],
                         inputs: Mapping[str, str | os.PathLike | None] | None = None) -> None:
    """Refuse an output that is the same file as an input or as another output.

    Parameters
    ----------
    outputs : mapping of str to path or None
        Output paths by option name (``{"--out": ..., "--metrics": ...}``);
        None entries are skipped.
    inputs : mapping of str to path or None, optional
        Input paths by option name (``{"--simulation": ...}``).

    Raises
    ------
    vbitools.errors.OutputPathError
        Naming both options and the path.
    """
    seen: dict[str, str] = {}
    for label, path in (inputs or {}).items():
        if path is not None:
            seen.setdefault(_identity(path), label)
    for label, path in outputs.items():
        if path is None:
            continue
        key = _identity(path)
        if key in seen:
            raise OutputPathError(f"{label} {os.fspath(path)!r} is the same file as {seen[key]}; "
                                  f"choose another output name")
        seen[key] = label


def write_arrays(path: str | os.PathLike, arrays: Mapping[str, np.ndarray], *, suffix: str | None = None) -> None:
    """Write ``arrays`` to ``path`` directly (no temporary file): NPZ, or MAT 5 if the suffix is ``.mat``.

    Parameters
    ----------
    path : str or Path
        File to write (usually a temporary path of :class:`atomic_paths`).
    arrays : mapping of str to array_like
        Named arrays (SI units).
    suffix : str, optional
        Format selector, default ``path``'s suffix.
    """
    suffix = (Path(path).suffix if suffix is None else suffix).lower()
    if suffix == ".mat":
        from scipy.io import savemat

        savemat(path, {key: np.asarray(value) for key, value in arrays.items()}, do_compression=True)
    else:
        with open(path, "wb") as handle:
            np.savez(handle, **{key: np.asarray(value) for key, value in arrays.items()})


def save_arrays(path: str | os.PathLike, arrays: Mapping[str, np.ndarray], *, name: str = "array file") -> Path:
    """Write ``arrays`` atomically to ``path`` as ``.npz`` or, when the suffix is ``.mat``, MATLAB 5 (scipy.io).

    Parameters
    ----------
    path : str or Path
        Destination ending in ``.npz`` (:func:`numpy.savez`) or ``.mat``
        (:func:`scipy.io.savemat`); another suffix is an error.
    arrays : mapping of str to array_like
        Named arrays (SI units).
    name : str
        What the path is, for messages.

    Returns
    -------
    Path
        The written file.
    """
    path = check_output_path(path, suffixes=ARRAY_SUFFIXES, name=name)
    with atomic_path(path, name=name) as temporary:
        write_arrays(temporary, arrays, suffix=path.suffix)
    return path


def load_arrays(path: str | os.PathLike, *, name: str = "file") -> dict[str, np.ndarray]:
    """Read an NPZ or MATLAB 5 file into a dict of arrays, with one clear error for any broken file.

    MAT files store vectors as 2-D and strings as padded char arrays; both
    are converted back (a ``(1, n)`` row to 1-D, stripped string arrays).

    Parameters
    ----------
    path : str or Path
        ``.mat`` is read with :func:`scipy.io.loadmat`, anything else as NPZ.
    name : str
        What the file is, for messages (e.g. ``"--simulation"``).

    Raises
    ------
    vbitools.errors.DataFileError
        The file is missing, a folder, empty, truncated or corrupt, a MATLAB
        v7.3 (HDF5) file, or holds object arrays.
    """
    path = check_input_file(path, name=name)
    label = f"{name} {str(path)!r}"
    if path.suffix.lower() == ".mat":
        return _load_mat(path, label)
    with open(path, "rb") as handle:
        magic = handle.read(4)
    if magic != b"PK\x03\x04":
        if magic[:1] == b"\x93" or magic.startswith(b"\x93NUM"):
            raise DataFileError(f"{label} is a single-array .npy file, not an NPZ archive of named arrays")
        raise DataFileError(f"{label} is not an NPZ file (no zip signature; save it with numpy.savez)")
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {key: np.asarray(data[key]) for key in data.files}
    except MemoryError:
        raise DataFileError(f"{label} is corrupt: it declares an array larger than the available memory") from None
    except Exception as error:  # any failure to parse a broken archive is a broken file
        raise DataFileError(f"{label} is truncated or corrupt and cannot be read as NPZ "
                            f"({_first_line(error)})") from None
    if not arrays:
        raise DataFileError(f"{label} holds no arrays")
    return arrays


def save_json(path: str | os.PathLike, document, *, name: str = "JSON file") -> Path:
    """Write ``document`` atomically as indented, strictly valid JSON.

    Non-finite numbers (NaN, ±inf), which JSON cannot represent, are written
    as ``null`` (see :func:`json_safe`).

    Parameters
    ----------
    path : str or Path
        Destination.
    document : object
        Dicts, lists, strings, numbers, NumPy arrays and scalars.
    name : str
        What the path is, for messages (e.g. ``"--metrics"``).
    """
    path = Path(path)
    with atomic_path(path, name=name) as temporary:
        write_json(temporary, document)
    return path


def write_json(path: str | os.PathLike, document) -> None:
    """Write ``document`` as JSON directly to ``path`` (no temporary file); NaN and inf become null.

    Parameters
    ----------
    path : str or Path
        File to write.
    document : object
        JSON-like data (NumPy arrays and scalars allowed).
    """
    Path(path).write_text(json.dumps(json_safe(document), indent=2, allow_nan=False) + "\n", encoding="utf-8")


def json_safe(value):
    """A copy of ``value`` that :func:`json.dumps` accepts with ``allow_nan=False``.

    NumPy arrays become lists, NumPy scalars Python numbers, tuples lists,
    and NaN or ±inf become None (``null``: "not defined").

    Parameters
    ----------
    value : object
        Nested dicts, lists, tuples, numbers, strings, NumPy arrays.
    """
    if isinstance(value, Mapping):
        return {str(key): json_safe(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(item) for item in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, (np.bool_, np.integer, np.floating)):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    raise TypeError(f"cannot serialise {type(value).__name__} to JSON")


def write_csv(path: str | os.PathLike, columns: Mapping[str, np.ndarray]) -> None:
    """Write equal-length 1-D columns as CSV directly to ``path``: a header row, then one row per sample.

    Numbers are written in the shortest form that reads back to the same
    float (``repr``); NaN is an empty cell.

    Parameters
    ----------
    path : str or Path
        File to write.
    columns : mapping of str to array_like
        Column name -> 1-D values.
    """
    names = list(columns)
    values = [np.asarray(columns[name], dtype=float).ravel() for name in names]
    lengths = {column.size for column in values}
    if len(lengths) > 1:
        raise RuntimeError(f"CSV columns must have equal lengths, got {dict(zip(names, map(len, values)))}")
    cells = [["" if item != item else repr(item) for item in column.tolist()] for column in values]
    with open(path, "w", encoding="utf-8", newline="") as handle:
        handle.write(",".join(names) + "\n")
        rows = list(zip(*cells))
        for start in range(0, len(rows), 65536):          # bounded memory for the joined text
            handle.write("".join(",".join(row) + "\n" for row in rows[start:start + 65536]))


def save_csv(path: str | os.PathLike, columns: Mapping[str, np.ndarray], *, name: str = "CSV file") -> Path:
    """Write columns atomically as CSV (see :func:`write_csv`).

    Parameters
    ----------
    path : str or Path
        Destination ending in ``.csv``.
    columns : mapping of str to array_like
        Column name -> 1-D values.
    name : str
        What the path is, for messages.
    """
    path = check_output_path(path, suffixes=(".csv",), name=name)
    with atomic_path(path, name=name) as temporary:
        write_csv(temporary, columns)
    return path


# --- private helpers ---------------------------------------------------------------
def _identity(path: str | os.PathLike) -> str:
    """A key equal for two names of the same file (symlinks and ``..`` resolved)."""
    return os.path.normcase(os.path.realpath(os.fspath(path)))


def _first_line(error: BaseException) -> str:
    text = str(error).strip()
    return (text.splitlines()[0] if text else type(error).__name__)[:200]


def _load_mat(path: Path, label: str) -> dict[str, np.ndarray]:
    with open(path, "rb") as handle:
        header = handle.read(128)
    if b"MATLAB 7.3" in header[:116] or _is_hdf5(path):
        raise DataFileError(f"{label} is a MATLAB v7.3 (HDF5) file, which vbitools cannot read; "
                            f"save it in MATLAB with save(..., '-v7') or write an NPZ/CSV file")
    if not header.startswith(b"MATLAB 5.0 MAT-file") and len(header) < 128:
        raise DataFileError(f"{label} is too short to be a MAT file ({path.stat().st_size} bytes)")
    # scipy's MAT reader can crash the interpreter (segmentation fault) on some corrupted files,
    # so the file's structure is checked here first: every size must agree with the file.
    _check_mat5_structure(path.read_bytes(), label)
    from scipy.io import loadmat

    try:
        raw = loadmat(path, squeeze_me=False, chars_as_strings=True)
    except MemoryError:
        raise DataFileError(f"{label} is corrupt: it declares an array larger than the available memory") from None
    except Exception as error:  # any failure to parse a broken file is a broken file
        raise DataFileError(f"{label} is truncated or corrupt and cannot be read as a MATLAB 5 file "
                            f"({_first_line(error)})") from None
    arrays = {}
    for key, value in raw.items():
        if key.startswith("__"):
            continue
        value = np.asarray(value)
        if value.dtype.kind == "O":
            raise DataFileError(f"{label}: variable {key!r} is a cell array or struct; "
                                f"store plain numeric arrays or char arrays")
        if value.dtype.kind in "US":
            value = np.array([str(item).rstrip() for item in value.ravel()])
        elif value.ndim == 2 and value.shape[0] == 1:
            value = value[0]
        arrays[key] = value
    if not arrays:
        raise DataFileError(f"{label} holds no variables")
    return arrays


# MAT-file level 5 data types (element type -> item size, bytes) and array classes
# (MathWorks, "MAT-File Format", version 7, chapter 1).
_MAT_ITEM_SIZE = {1: 1, 2: 1, 3: 2, 4: 2, 5: 4, 6: 4, 7: 4, 9: 8, 12: 8, 13: 8, 16: 1, 17: 2, 18: 4}
_MAT_MATRIX, _MAT_COMPRESSED = 14, 15
_MAT_CHAR_CLASS, _MAT_NUMERIC_CLASSES = 4, range(6, 16)


def _check_mat5_structure(raw: bytes, label: str) -> None:
    """Walk a MAT 5/7 file's data elements and refuse any whose sizes disagree with the file.

    Only what vbitools reads is accepted: full numeric, logical and char
    arrays (cell arrays, structs, objects and sparse matrices are refused).
    """
    import struct
    import zlib

    corrupt = f"{label} is truncated or corrupt and cannot be read as a MATLAB 5 file"
    if len(raw) < 128:
        raise DataFileError(f"{label} is too short to be a MAT file ({len(raw)} bytes)")
    order = {b"IM": "<", b"MI": ">"}.get(raw[126:128])
    if order is None or struct.unpack(order + "H", raw[124:126])[0] != 0x0100:
        if raw.startswith(b"MATLAB 5.0 MAT-file"):
            raise DataFileError(f"{corrupt} (bad version or byte-order mark in its header)")
        raise DataFileError(f"{label} is not a MATLAB 5/7 MAT file (save it with save(..., '-v7'))")
    position = 128
    while position < len(raw):
        if len(raw) - position < 8:
            raise DataFileError(f"{corrupt} (a data element tag is cut at byte {position})")
        kind, size = struct.unpack(order + "II", raw[position:position + 8])
        end = position + 8 + size
        if kind not in (_MAT_MATRIX, _MAT_COMPRESSED) or end > len(raw):
            raise DataFileError(f"{corrupt} (bad data element at byte {position})")
        body = raw[position + 8:end]
        if kind == _MAT_COMPRESSED:
            try:
                body = zlib.decompress(body)
            except zlib.error as error:
                raise DataFileError(f"{corrupt} (compressed variable at byte {position}: {error})") from None
            if len(body) < 8:
                raise DataFileError(f"{corrupt} (empty compressed variable at byte {position})")
            inner_kind, inner_size = struct.unpack(order + "II", body[:8])
            if inner_kind != _MAT_MATRIX or 8 + inner_size > len(body):
                raise DataFileError(f"{corrupt} (bad compressed variable at byte {position})")
            body = body[8:8 + inner_size]
        _check_mat5_matrix(body, order, label, corrupt, position)
        position = end


def _mat5_elements(body: bytes, order: str, corrupt: str, where: int) -> list[tuple[int, bytes]]:
    """The sub-elements (type, data) of a matrix element, sizes checked against ``body``."""
    import struct

    elements, position = [], 0
    while position + 8 <= len(body):
        word, size = struct.unpack(order + "II", body[position:position + 8])
        if word >> 16:                                   # small data element: size and type in one word
            small_size, kind = word >> 16, word & 0xFFFF
            if small_size > 4:
                raise DataFileError(f"{corrupt} (bad small element in the variable at byte {where})")
            elements.append((kind, body[position + 4:position + 4 + small_size]))
            position += 8
            continue
        if position + 8 + size > len(body):
            raise DataFileError(f"{corrupt} (an element of the variable at byte {where} runs past its end)")
        elements.append((word, body[position + 8:position + 8 + size]))
        position += 8 + (size + 7) // 8 * 8
    return elements


def _check_mat5_matrix(body: bytes, order: str, label: str, corrupt: str, where: int) -> None:
    import struct

    elements = _mat5_elements(body, order, corrupt, where)
    if len(elements) < 4 or elements[0][0] != 6 or len(elements[0][1]) != 8 or elements[1][0] != 5:
        raise DataFileError(f"{corrupt} (the variable at byte {where} has no valid header)")
    flags = struct.unpack(order + "I", elements[0][1][:4])[0]
    array_class, is_complex = flags & 0xFF, bool(flags & 0x800)
    if array_class != _MAT_CHAR_CLASS and array_class not in _MAT_NUMERIC_CLASSES:
        raise DataFileError(f"{label}: the variable at byte {where} is a cell array, struct, object or sparse "
                            f"matrix; store plain numeric or char arrays")
    dims_data = elements[1][1]
    if len(dims_data) % 4 or len(dims_data) < 8:
        raise DataFileError(f"{corrupt} (bad dimensions of the variable at byte {where})")
    dims = struct.unpack(order + f"{len(dims_data) // 4}i", dims_data)
    if any(d < 0 for d in dims):
        raise DataFileError(f"{corrupt} (negative dimension of the variable at byte {where})")
    count = 1
    for d in dims:
        count *= d
    parts = elements[3:5] if is_complex else elements[3:4]
    if len(parts) != (2 if is_complex else 1):
        raise DataFileError(f"{corrupt} (the variable at byte {where} lacks its data)")
    for kind, data in parts:
        item = _MAT_ITEM_SIZE.get(kind)
        if item is None:
            raise DataFileError(f"{corrupt} (unknown data type {kind} in the variable at byte {where})")
        variable_width = array_class == _MAT_CHAR_CLASS and kind in (16, 17)   # UTF-8 / UTF-16 text
        if (len(data) != count * item) if not variable_width else (len(data) > 4 * count or len(data) % item):
            raise DataFileError(f"{corrupt} (the variable at byte {where} holds {len(data)} bytes for "
                                f"{'x'.join(map(str, dims))} values)")


def _is_hdf5(path: Path) -> bool:
    """HDF5 files (MATLAB v7.3) carry their signature at byte 0 or 512 (user block)."""
    signature = b"\x89HDF\r\n\x1a\n"
    with open(path, "rb") as handle:
        start = handle.read(8)
        handle.seek(512)
        return start == signature or handle.read(8) == signature


@contextlib.contextmanager
def folder_lock(folder: Path, *, error, what: str):
    """Hold an exclusive lock on ``folder/.lock`` for a run that writes ``folder`` (a study, a monitor).

    The OS releases the lock when the process ends, killed or not, so a stale
    lock never blocks a rerun.  Without POSIX locks (``fcntl``) nothing is
    locked.

    Parameters
    ----------
    folder : Path
        The output folder (it exists).
    error : type
        The exception raised when another process holds the lock (a member of
        the :class:`vbitools.errors.VbitoolsError` family).
    what : str
        What runs there, for the message (``"study"``, ``"monitor"``).
    """
    try:
        import fcntl
    except ImportError:  # not POSIX: no lock
        yield
        return
    with open(Path(folder) / ".lock", "a+") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise error(f"{folder} is in use by another running {what}") from None
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)
