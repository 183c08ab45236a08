"""The manifest of a monitoring service: one row per recorded pass of a vehicle over a bridge.

A manifest is a UTF-8 CSV file with a header row and the columns

=================  ========  =====================================================================
column             unit      what
=================  ========  =====================================================================
``file``           --        the recording (CSV, NPZ or MAT, :mod:`vbitools.sensing.recordings`); a relative
                             path is relative to the manifest's folder
``bridge``         --        the bridge's name (any text): the rows of one bridge form its history
``time``           --        when the pass was recorded, ISO 8601 (``2026-03-01T08:15:00``, with
                             ``Z`` or ``+01:00`` optional, the same choice on every row)
``scenario``       --        the scenario of the pass (built-in name or TOML path, relative to the
                             manifest): the bridge's design model, the vehicle, its sensors, the
                             estimator and the crossing (``run.entry_time``, ``run.speed``)
``temperature``    °C        optional: the air or deck temperature of the pass (empty: unknown)
``speed``          m/s       optional: the vehicle's speed, overriding the scenario's ``run.speed``
=================  ========  =====================================================================

Checks
------
:func:`read_manifest` checks everything it can before any recording is
processed, and raises a :class:`ManifestError` naming the manifest's line
(the header is line 1) and the field:

- a missing column, an unknown column, an empty field;
- a recording file that does not exist;
- a time that is not ISO 8601, or times with and without a time zone mixed;
- the times of one bridge not increasing down the file (unsorted), or the
  same time twice for one bridge (duplicate);
- an unknown bridge: with a list of ``bridges``, a name outside it; and in
  any case rows of one bridge whose scenarios describe different bridges
  (their ``[bridge]`` sections differ): the scenario holds the bridge's
  design model, which the frequencies of every pass are searched around, so
  all passes of a bridge must share it;
- a scenario that cannot be loaded, a ``temperature`` or ``speed`` that is
  not a finite number (a speed must be positive).

:func:`check_recordings` then reads each recording's channel names and time
column (an NPZ file's ``time`` array only) and refuses a scenario that does
not match it: a channel of the scenario's ``[sensors]`` missing from the
recording, a recording that does not last until the last axle has left the
bridge (``run.entry_time`` + (length + wheelbase) / speed; a recording with
a ``front_axle_position`` column is checked against its positions when it is
identified), or one sampled
too slowly for the identification's low-pass filter (a sampling rate below
:data:`MIN_RATE_FACTOR` times the highest bridge frequency identified).
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

import numpy as np

from vbitools._io import check_input_file
from vbitools.errors import VbitoolsError
from vbitools.pipeline.scenario import BUILTIN_SCENARIOS, load_scenario
from vbitools.sensing.crossing import POSITION_COLUMN
from vbitools.sensing.recordings import read_recording
from vbitools.sensing.sensors import SensorSpec

__all__ = [
    "ManifestError",
    "ManifestRow",
    "Manifest",
    "read_manifest",
    "check_recordings",
    "REQUIRED_COLUMNS",
    "OPTIONAL_COLUMNS",
    "MODES",
    "MIN_RATE_FACTOR",
    "scenario_digest",
]

#: Columns every manifest must have.
REQUIRED_COLUMNS = ("file", "bridge", "time", "scenario")
#: Columns a manifest may have.
OPTIONAL_COLUMNS = ("temperature", "speed")
#: Number of bridge modes identified per pass (columns ``f1_hz`` ... of ``passes.csv``).
MODES = 3
#: Lowest sampling rate of a recording, as a multiple of the highest identified bridge frequency, -:
#: the identification low-passes at 1.25 times the highest frequency and at most at 0.4 times the
#: sampling rate (:func:`vbitools.identification.moving_observer.fit_moving_observer_modes`), 1.25 / 0.4 = 3.125.
MIN_RATE_FACTOR = 3.125


class ManifestError(VbitoolsError):
    """A manifest, one of its rows or a recording it names is invalid; the message names the line and field."""


@dataclass(frozen=True)
class ManifestRow:
    """One recorded pass.

    Attributes
    ----------
    line : int
        Line of the manifest (the header is line 1).
    file : str
        The recording as written in the manifest.
    path : pathlib.Path
        The recording's path (relative paths resolved against the manifest's folder).
    bridge : str
        The bridge's name.
    time : str
        The time as written (ISO 8601).
    timestamp : datetime.datetime
        The time parsed.
    scenario : str
        The scenario as written.
    scenario_source : str
        A built-in name or the resolved TOML path.
    temperature : float
        °C; NaN when not given.
    speed : float
        m/s; NaN when not given (the scenario's ``run.speed`` applies).
    """

    line: int
    file: str
    path: Path
    bridge: str
    time: str
    timestamp: datetime
    scenario: str
    scenario_source: str
    temperature: float = math.nan
    speed: float = math.nan

    @property
    def label(self) -> str:
        """``line N`` for messages."""
        return f"line {self.line}"


@dataclass(frozen=True)
class Manifest:
    """A checked manifest (:func:`read_manifest`).

    Attributes
    ----------
    path : pathlib.Path
        The manifest file.
    rows : tuple of ManifestRow
        The rows in file order.
    scenarios : dict
        Scenario source -> the loaded scenario's data (a plain dict, picklable).
    """

    path: Path
    rows: tuple
    scenarios: dict

    @property
    def bridges(self) -> tuple[str, ...]:
        """The bridge names in order of first appearance."""
        return tuple(dict.fromkeys(row.bridge for row in self.rows))

    def rows_of(self, bridge: str) -> list[ManifestRow]:
        """The rows of one bridge, in time order."""
        return [row for row in self.rows if row.bridge == bridge]


def read_manifest(path: str | os.PathLike, *, bridges: Iterable[str] | None = None) -> Manifest:
    """Read and check a manifest (module docstring: columns, units, checks).

    Parameters
    ----------
    path : str or Path
        The manifest CSV file.
    bridges : iterable of str, optional
        The known bridges; a row naming another is an error.

    Returns
    -------
    Manifest

    Raises
    ------
    ManifestError
        The first problem found, naming the line and the field.
    vbitools.errors.DataFileError
        The manifest itself is missing or not a file.
    """

    file = check_input_file(path, name="manifest")
    label = f"manifest {str(file)!r}"
    raw = file.read_bytes()
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as error:
        raise ManifestError(f"{label} is not UTF-8 text (byte {error.start + 1}); save it as UTF-8 CSV") from None
    reader = csv.reader(io.StringIO(text))
    header = [name.strip() for name in next(reader, [])]
    if not header:
        raise ManifestError(f"{label} is empty; it needs the header {','.join(REQUIRED_COLUMNS)}")
    missing = [name for name in REQUIRED_COLUMNS if name not in header]
    if missing:
        raise ManifestError(f"{label}: column(s) {', '.join(missing)} missing (header: {', '.join(header)}); "
                            f"a manifest has {', '.join(REQUIRED_COLUMNS)} and optionally "
                            f"{', '.join(OPTIONAL_COLUMNS)}")
    unknown = [name for name in header if name not in REQUIRED_COLUMNS + OPTIONAL_COLUMNS]
    if unknown:
        raise ManifestError(f"{label}: unknown column(s) {', '.join(map(repr, unknown))}; the columns are "
                            f"{', '.join(REQUIRED_COLUMNS + OPTIONAL_COLUMNS)}")
    repeated = sorted({name for name in header if header.count(name) > 1})
    if repeated:
        raise ManifestError(f"{label}: column(s) {', '.join(repeated)} given twice")
    known = None if bridges is None else [str(name) for name in bridges]
    folder = file.parent
    scenarios: dict[str, dict] = {}
    rows: list[ManifestRow] = []
    aware: tuple[bool, int] | None = None
    for fields in reader:
        line = reader.line_num
        if not any(field.strip() for field in fields):
            continue   # a blank line
        where = f"{label} line {line}"
        if len(fields) != len(header):
            raise ManifestError(f"{where}: {len(fields)} field(s), the header has {len(header)}")
        record = {name: value.strip() for name, value in zip(header, fields)}
        for name in REQUIRED_COLUMNS:
            if not record[name]:
                raise ManifestError(f"{where}: field {name!r} is empty")
        bridge = record["bridge"]
        if known is not None and bridge not in known:
            raise ManifestError(f"{where}: unknown bridge {bridge!r} (field 'bridge'; the known bridges are "
                                f"{', '.join(map(repr, known)) or 'none'})")
        recording = Path(record["file"])
        if not recording.is_absolute():
            recording = folder / recording
        if not recording.is_file():
            state = "is a folder" if recording.is_dir() else "does not exist"
            raise ManifestError(f"{where}: recording {record['file']!r} (field 'file') {state} "
                                f"(looked for {str(recording)!r})")
        timestamp = _parse_time(record["time"], where)
        zoned = timestamp.tzinfo is not None
        if aware is None:
            aware = (zoned, line)
        elif aware[0] != zoned:
            raise ManifestError(f"{where}: time {record['time']!r} (field 'time') "
                                f"{'has' if zoned else 'has no'} time zone, the time on line {aware[1]} "
                                f"{'has none' if zoned else 'has one'}; give every time with a zone or none")
        source = _scenario_source(record["scenario"], folder)
        if source not in scenarios:
            scenarios[source] = _load_scenario(source, record["scenario"], where)
        temperature = _number(record.get("temperature", ""), "temperature", "deg C", where)
        speed = _number(record.get("speed", ""), "speed", "m/s", where)
        if not math.isnan(speed) and speed <= 0:
            raise ManifestError(f"{where}: speed = {speed!r} m/s (field 'speed') must be positive")
        rows.append(ManifestRow(line=line, file=record["file"], path=recording, bridge=bridge, time=record["time"],
                                timestamp=timestamp, scenario=record["scenario"], scenario_source=source,
                                temperature=temperature, speed=speed))
    if not rows:
        raise ManifestError(f"{label} has a header but no rows")
    _check_times(rows, label)
    _check_bridges(rows, scenarios, label)
    return Manifest(path=file, rows=tuple(rows), scenarios=scenarios)


def check_recordings(manifest: Manifest, *, skip: Iterable[int] = ()) -> None:
    """Check that every recording matches its row's scenario (module docstring), cheaply.

    Reads the channel names and the time column of each recording (an NPZ
    file's ``time`` array; a CSV or MAT file is read whole).

    Parameters
    ----------
    manifest : Manifest
        The manifest.
    skip : iterable of int
        Manifest lines not to check (e.g. rows already processed whose files
        did not change).

    Raises
    ------
    ManifestError
        Naming the line, the file and what does not match.
    """

    skipped = set(skip)
    needs: dict[str, tuple] = {}
    for row in manifest.rows:
        if row.line in skipped:
            continue
        where = f"manifest {str(manifest.path)!r} line {row.line}"
        if row.scenario_source not in needs:
            scenario = load_scenario(manifest.scenarios[row.scenario_source])
            names = SensorSpec.from_section(scenario["sensors"]).names
            vehicle = scenario.vehicle_model()
            highest = float(np.max(scenario.bridge_model().natural_frequencies(MODES)))
            wheelbase = float(np.max(vehicle.axle_offsets))
            needs[row.scenario_source] = (names, highest, wheelbase, float(scenario["bridge"]["length"]),
                                          float(scenario["run"]["entry_time"]), float(scenario["run"]["speed"]))
        names, highest, wheelbase, length, entry, speed = needs[row.scenario_source]
        channels, time = _recording_header(row.path, where, row.file)
        absent = [name for name in names if name not in channels]
        if absent:
            raise ManifestError(f"{where}: recording {row.file!r} does not match scenario {row.scenario!r}: "
                                f"channel(s) {', '.join(absent)} of its [sensors] are missing (the recording has "
                                f"{', '.join(channels) or 'none'})")
        if time.size < 2 or not np.all(np.isfinite(time)):
            raise ManifestError(f"{where}: recording {row.file!r}: its time column needs at least 2 finite samples")
        step = float((time[-1] - time[0]) / (time.size - 1))
        if step <= 0:
            raise ManifestError(f"{where}: recording {row.file!r}: its time does not increase")
        rate = 1.0 / step
        if rate < MIN_RATE_FACTOR * highest:
            raise ManifestError(f"{where}: recording {row.file!r} does not match scenario {row.scenario!r}: sampled "
                                f"at {rate:.4g} Hz, below {MIN_RATE_FACTOR:g} x {highest:.4g} Hz (the highest of "
                                f"the {MODES} bridge frequencies identified)")
        if POSITION_COLUMN in channels:   # the recording gives the positions: its crossing is checked with them
            continue
        v = speed if math.isnan(row.speed) else row.speed
        leaves = entry + (length + wheelbase) / v
        if time[-1] < leaves - step:
            raise ManifestError(f"{where}: recording {row.file!r} does not match scenario {row.scenario!r}: it ends at "
                                f"{float(time[-1]):.4g} s, before the last axle leaves the bridge at {leaves:.4g} s "
                                f"(run.entry_time {entry:g} s + ({length:g} m + {wheelbase:g} m) / {v:g} m/s)")


def scenario_digest(data: dict) -> str:
    """SHA-256 of a scenario's data (canonical JSON), hex."""
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()


# --- helpers ----------------------------------------------------------------------------------------
def _parse_time(text: str, where: str) -> datetime:
    try:
        return datetime.fromisoformat(text)
    except ValueError:
        raise ManifestError(f"{where}: time {text!r} (field 'time') is not an ISO 8601 date and time, e.g. "
                            f"2026-03-01T08:15:00 or 2026-03-01T08:15:00+01:00") from None


def _number(text: str, name: str, unit: str, where: str) -> float:
    if not text:
        return math.nan
    try:
        value = float(text)
    except ValueError:
        raise ManifestError(f"{where}: {name} {text!r} (field {name!r}) is not a number ({unit})") from None
    if not math.isfinite(value):
        raise ManifestError(f"{where}: {name} = {text!r} {unit} (field {name!r}) must be finite (leave it empty "
                            f"when unknown)")
    return value


def _scenario_source(text: str, folder: Path) -> str:

    if text in BUILTIN_SCENARIOS:
        return text
    path = Path(text)
    return str(path if path.is_absolute() else folder / path)


def _load_scenario(source: str, text: str, where: str) -> dict:

    try:
        return load_scenario(source).to_dict()
    except (VbitoolsError, OSError) as error:
        message = " ".join(str(error).split())
        raise ManifestError(f"{where}: scenario {text!r} (field 'scenario') cannot be used: {message}") from None


def _check_times(rows: Sequence[ManifestRow], label: str) -> None:
    last: dict[str, ManifestRow] = {}
    for row in rows:
        before = last.get(row.bridge)
        if before is not None:
            if row.timestamp == before.timestamp:
                raise ManifestError(f"{label} line {row.line}: duplicate time {row.time!r} (field 'time') for bridge "
                                    f"{row.bridge!r}: line {before.line} has the same time")
            if row.timestamp < before.timestamp:
                raise ManifestError(f"{label} line {row.line}: time {row.time!r} (field 'time') of bridge "
                                    f"{row.bridge!r} is before {before.time!r} on line {before.line}: the rows "
                                    f"of a bridge must be sorted by time")
        last[row.bridge] = row


def _check_bridges(rows: Sequence[ManifestRow], scenarios: dict, label: str) -> None:
    first: dict[str, ManifestRow] = {}
    for row in rows:
        reference = first.setdefault(row.bridge, row)
        if reference.scenario_source == row.scenario_source:
            continue
        ours, theirs = scenarios[row.scenario_source]["bridge"], scenarios[reference.scenario_source]["bridge"]
        if ours != theirs:
            keys = sorted(key for key in set(ours) | set(theirs) if ours.get(key) != theirs.get(key))
            differ = ", ".join(f"bridge.{key} {ours.get(key)!r} against {theirs.get(key)!r}" for key in keys[:3])
            raise ManifestError(f"{label} line {row.line}: unknown bridge: scenario {row.scenario!r} (field "
                                f"'scenario') describes another bridge than line {reference.line} does for bridge "
                                f"{row.bridge!r} ({differ}); every pass of a bridge needs the same [bridge] model")


def _recording_header(path: Path, where: str, text: str) -> tuple[list[str], np.ndarray]:
    """Channel names and the time column of a recording, reading as little as the format allows."""

    try:
        if path.suffix.lower() == ".npz":
            with np.load(path, allow_pickle=False) as data:
                names = list(data.files)
                if "time" not in names:
                    raise ManifestError(f"{where}: recording {text!r} has no array 'time' (s)")
                return [name for name in names if name != "time"], np.asarray(data["time"], dtype=float).ravel()
        recording = read_recording(path, name="recording")
        return list(recording.names), np.asarray(recording.time)
    except ManifestError:
        raise
    except (VbitoolsError, OSError, ValueError) as error:
        message = " ".join(str(error).split())
        raise ManifestError(f"{where}: recording {text!r} (field 'file') cannot be read: {message}") from None
