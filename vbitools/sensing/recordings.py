"""Recorded vehicle data: reading CSV, NPZ and MAT recordings of the on-board sensors.

A recording holds a ``time`` column (s) and one column per channel, named
as the outputs of the contact-point model (:mod:`vbitools.modelling.contact_point`):

===============================  ======  ==============================================
channel                          unit    what
===============================  ======  ==============================================
``<dof>_acceleration``           m/s²    absolute acceleration of a vehicle DOF, e.g.
                                         ``body_acceleration``, ``axle0_acceleration``
``pitch_acceleration``           rad/s²  angular acceleration of a pitch DOF
``suspension<j>_elongation``     m       suspension elongation, positive when extended,
                                         about the static equilibrium
``time``                         s       sample times, increasing, uniform
``front_axle_position``          m       optional: the front axle's distance from the
                                         bridge's left support at every sample, for the
                                         crossing (:mod:`vbitools.sensing.crossing`)
===============================  ======  ==============================================

Vertical quantities are positive upward (the vehicle's DOF convention,
measured from the static equilibrium on a flat road).

Formats
-------
``.csv``
    UTF-8 text (a byte-order mark is accepted), a header row (``time`` then
    channel names), then one row per sample; comma, semicolon or tab
    separated.  An empty cell, ``nan`` or ``NA`` is a missing sample.
``.npz``
    :func:`numpy.savez` with a 1-D array per name.
``.mat``
    MATLAB 5/7 (``save(..., '-v7')``) with a vector per name; v7.3 (HDF5) is
    refused with a message saying how to save it.

Missing samples (NaN) are skipped by the estimator's measurement update.
The sampling interval is inferred from ``time``: the first and last sample
give :math:`\\Delta t = (t_{N-1} - t_0)/(N-1)`, and every sample must lie
within :data:`SAMPLING_TOLERANCE` :math:`\\cdot\\Delta t` of the uniform grid
:math:`t_0 + k\\,\\Delta t`.  An infinite value anywhere, a missing time, or
a channel without a single sample is an error naming the file, the column
and the sample (1-based; in a CSV file sample k is on line k + 1).
"""

from __future__ import annotations

import csv
import io
import os
import re
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType

import numpy as np

from vbitools._io import check_input_file, load_arrays
from vbitools._validation import check_argument_type
from vbitools.errors import DataFileError

__all__ = [
    "Recording",
    "read_recording",
    "recording_from_arrays",
    "sampling_interval",
    "RECORDING_SUFFIXES",
    "SAMPLING_TOLERANCE",
    "MISSING_CELLS",
    "MIN_SAMPLES",
    "GRAVITY",
    "PLAUSIBILITY_BAND",
    "CONSISTENT_RATIO",
    "ImplausibleRecordingWarning",
    "Plausibility",
    "check_plausibility",
]

#: Suffixes :func:`read_recording` reads.
RECORDING_SUFFIXES = (".csv", ".npz", ".mat")
#: Largest deviation of a sample time from the uniform grid, as a fraction of the interval (-).
SAMPLING_TOLERANCE = 0.01
#: CSV cells (case-insensitive, stripped) read as a missing sample.
MISSING_CELLS = ("", "nan", "na", "n/a", "null")
#: Fewest samples a recording may hold (two give the interval; the filter needs more to settle).
MIN_SAMPLES = 2


@dataclass(frozen=True)
class Recording:
    """A uniformly sampled recording of named channels.

    Parameters
    ----------
    time : array_like, shape (n_time,)
        Sample times, s; finite, increasing and uniform within
        :data:`SAMPLING_TOLERANCE` of the interval.
    channels : mapping of str to array_like
        Channel name -> samples, shape (n_time,), in the units of the module
        table (m/s², rad/s², m); NaN marks a missing sample.
    source : str
        Where it came from (file name), for messages.

    Attributes
    ----------
    time_step : float
        The inferred sampling interval, s.
    """

    time: np.ndarray
    channels: Mapping[str, np.ndarray]
    source: str = "recording"
    time_step: float = field(init=False)

    def __post_init__(self) -> None:
        check_argument_type("channels", self.channels, Mapping, "a mapping of channel name to samples")
        label = self.source
        time = _as_vector(self.time, label, "time")
        if time.size < MIN_SAMPLES:
            raise DataFileError(f"{label}: {time.size} sample(s); a recording needs at least {MIN_SAMPLES}")
        bad = np.flatnonzero(~np.isfinite(time))
        if bad.size:
            raise DataFileError(f"{label}: column 'time' sample {bad[0] + 1} is {float(time[bad[0]])!r}; every sample "
                                f"needs a finite time (s) -- mark missing channel values instead")
        step = sampling_interval(time, name=f"{label}: column 'time'")
        channels = {}
        for name, values in self.channels.items():
            values = _as_vector(values, label, name)
            if values.size != time.size:
                raise DataFileError(f"{label}: column {name!r} has {values.size} samples, 'time' has {time.size}")
            infinite = np.flatnonzero(np.isinf(values))
            if infinite.size:
                raise DataFileError(f"{label}: column {name!r} sample {infinite[0] + 1} is {float(values[infinite[0]])!r}; "
                                    f"values must be finite (leave the cell empty or NaN for a missing sample)")
            values.setflags(write=False)
            channels[str(name)] = values
        time.setflags(write=False)
        object.__setattr__(self, "time", time)
        object.__setattr__(self, "channels", MappingProxyType(channels))
        object.__setattr__(self, "time_step", step)

    def __reduce__(self):
        """Pickled as its constructor's arguments (the read-only channel mapping is not picklable itself)."""
        return (type(self), (np.asarray(self.time), dict(self.channels), self.source))

    @property
    def names(self) -> tuple[str, ...]:
        """Channel names in file order."""
        return tuple(self.channels)

    def missing_fraction(self, name: str) -> float:
        """Fraction of missing (NaN) samples of channel ``name`` (-).

        Parameters
        ----------
        name : str
            Channel name.
        """
        return float(np.mean(np.isnan(self.channels[name])))

    def select(self, names: Sequence[str], *, what: str = "the scenario's sensors") -> np.ndarray:
        """The channels ``names`` as an ``(n_time, len(names))`` array, in that order.

        Parameters
        ----------
        names : sequence of str
            Channel names (model output names).
        what : str
            Where the names come from, for the message.

        Raises
        ------
        vbitools.errors.DataFileError
            A channel is absent or has no sample at all.
        """
        missing = [name for name in names if name not in self.channels]
        if missing:
            raise DataFileError(f"{self.source}: no column {', '.join(map(repr, missing))} for {what} "
                                f"(columns: {', '.join(self.names) or 'none'})")
        empty = [name for name in names if np.all(np.isnan(self.channels[name]))]
        if empty:
            raise DataFileError(f"{self.source}: column {', '.join(map(repr, empty))} holds no sample (all missing)")
        return np.column_stack([self.channels[name] for name in names])


def sampling_interval(time, *, tolerance: float = SAMPLING_TOLERANCE, name: str = "time") -> float:
    """The uniform sampling interval of ``time``, s, or an error saying where it is not uniform.

    .. math:: \\Delta t = \\frac{t_{N-1} - t_0}{N - 1}, \\qquad
              \\max_k \\left| t_k - t_0 - k\\,\\Delta t \\right| \\le \\tau\\,\\Delta t

    Parameters
    ----------
    time : array_like, shape (n,)
        Sample times, s (n >= 2, finite).
    tolerance : float
        :math:`\\tau`, allowed deviation from the uniform grid as a fraction
        of the interval (-); default :data:`SAMPLING_TOLERANCE`.
    name : str
        What the times are, for the message.

    Returns
    -------
    float
        :math:`\\Delta t`, s.

    Raises
    ------
    vbitools.errors.DataFileError
        Fewer than two samples, times not increasing, or not uniform.
    """
    time = np.asarray(time, dtype=float).ravel()
    if time.size < 2:
        raise DataFileError(f"{name}: {time.size} sample(s); the sampling interval needs at least 2")
    steps = np.diff(time)
    backwards = np.flatnonzero(steps <= 0)
    if backwards.size:
        k = int(backwards[0])
        raise DataFileError(f"{name} must increase: sample {k + 2} ({float(time[k + 1])!r} s) does not follow "
                            f"sample {k + 1} ({float(time[k])!r} s)")
    step = float((time[-1] - time[0]) / (time.size - 1))
    deviation = np.abs(time - (time[0] + step * np.arange(time.size)))
    worst = int(np.argmax(deviation))
    if deviation[worst] > tolerance * step:
        raise DataFileError(f"{name} is not uniformly sampled: sample {worst + 1} ({float(time[worst])!r} s) is "
                            f"{deviation[worst] / step:.3g} intervals off the grid of {step:.6g} s (tolerance "
                            f"{tolerance:g}); resample the record, or keep every row and leave missing values empty")
    return step


def read_recording(path: str | os.PathLike, *, name: str = "recording") -> Recording:
    """Read a CSV, NPZ or MAT recording (see the module docstring for the layout and units).

    Parameters
    ----------
    path : str or Path
        The file; its suffix selects the format (:data:`RECORDING_SUFFIXES`).
    name : str
        What the file is, for messages (e.g. ``"--data"``).

    Returns
    -------
    Recording

    Raises
    ------
    vbitools.errors.DataFileError
        Naming the file, and where it applies the column and sample: missing,
        empty or corrupt file, no ``time``, a cell that is not a number, an
        infinite value, non-uniform sampling, fewer than :data:`MIN_SAMPLES`
        samples.
    """

    path = check_input_file(path, name=name)
    suffix = path.suffix.lower()
    label = f"{name} {str(path)!r}"
    if suffix == ".csv":
        time, channels = _read_csv(path, label)
        return Recording(time=time, channels=channels, source=label)
    if suffix in (".npz", ".mat"):
        arrays = load_arrays(path, name=name)
        return recording_from_arrays(arrays, source=label)
    raise DataFileError(f"{label}: unknown format {path.suffix or '(no suffix)'!r}; "
                        f"use {', '.join(RECORDING_SUFFIXES)}")


def recording_from_arrays(arrays: Mapping[str, np.ndarray], *, source: str = "recording") -> Recording:
    """A :class:`Recording` from named arrays (an NPZ or MAT file's contents).

    Parameters
    ----------
    arrays : mapping of str to array_like
        ``time`` and one vector per channel; numeric arrays that are not
        vectors (e.g. a ``(n, m)`` matrix) and string arrays are ignored
        with a warning.
    source : str
        Where they came from, for messages.
    """
    if "time" not in arrays:
        raise DataFileError(f"{source}: no array 'time' (s) (arrays: {', '.join(arrays) or 'none'})")
    channels, ignored = {}, []
    for key, value in arrays.items():
        if key == "time":
            continue
        value = np.asarray(value)
        if value.dtype.kind not in "biuf" or np.squeeze(value).ndim > 1:
            ignored.append(key)
            continue
        channels[key] = value
    if ignored:
        warnings.warn(f"{source}: ignored array(s) {', '.join(ignored)} (not numeric vectors)", stacklevel=2)
    return Recording(time=arrays["time"], channels=channels, source=source)


# --- private helpers ---------------------------------------------------------------
def _as_vector(values, label: str, name: str) -> np.ndarray:
    array = np.asarray(values)
    if array.dtype.kind not in "biuf":
        raise DataFileError(f"{label}: column {name!r} is not numeric (dtype {array.dtype})")
    array = np.array(array, dtype=float)
    if array.ndim > 1 and sum(size > 1 for size in array.shape) > 1:
        raise DataFileError(f"{label}: {name!r} must be a vector, got shape {array.shape}")
    return array.ravel()


def _read_csv(path: Path, label: str) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    raw = path.read_bytes()
    if raw.startswith((b"\xff\xfe", b"\xfe\xff")):
        raise DataFileError(f"{label} is UTF-16 encoded; save it as UTF-8 CSV")
    if b"\x00" in raw:
        raise DataFileError(f"{label} is a binary file (it holds NUL bytes), not CSV text")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as error:
        raise DataFileError(f"{label} is not UTF-8 text (invalid byte {raw[error.start]:#04x} at offset "
                            f"{error.start})") from None
    fast = _read_plain_csv(text)
    if fast is not None:
        return fast
    # The careful parser: cell by cell, naming the line and column of the first problem.
    lines = text.splitlines()
    header_line = next((i for i, line in enumerate(lines) if line.strip()), None)
    if header_line is None:
        raise DataFileError(f"{label} is empty (no header row)")
    header_text = lines[header_line]
    delimiter = max(",;\t", key=header_text.count)
    reader = csv.reader(io.StringIO(text), delimiter=delimiter)
    try:
        rows = [(number, row) for number, row in enumerate(reader, 1) if any(cell.strip() for cell in row)]
    except csv.Error as error:
        raise DataFileError(f"{label} line {reader.line_num}: not valid CSV ({error})") from None
    (header_number, header), body = rows[0], rows[1:]
    names = [cell.strip() for cell in header]
    if "time" not in names:
        raise DataFileError(f"{label} line {header_number}: the header must name a 'time' column (s), "
                            f"got {', '.join(map(repr, names))}")
    unnamed = [i + 1 for i, cell in enumerate(names) if not cell]
    if unnamed:
        raise DataFileError(f"{label} line {header_number}: column {unnamed[0]} has no name")
    duplicates = sorted({cell for cell in names if names.count(cell) > 1})
    if duplicates:
        raise DataFileError(f"{label} line {header_number}: duplicate column {duplicates[0]!r}")
    if not body:
        raise DataFileError(f"{label} has a header but no samples")
    values = np.empty((len(body), len(names)))
    for index, (number, row) in enumerate(body):
        if len(row) != len(names):
            raise DataFileError(f"{label} line {number}: {len(row)} cells, the header has {len(names)}")
        for column, cell in enumerate(row):
            values[index, column] = _parse_cell(cell, label, number, names[column])
    columns = {name: values[:, i] for i, name in enumerate(names)}
    time = columns.pop("time")
    return time, columns


def _read_plain_csv(text: str):
    """A plain CSV file at C speed (:func:`numpy.loadtxt`), or None for the careful parser.

    Only plain files take this path: a header of distinct names including
    ``time``, no quotes, missing cells empty or ``nan``, and at least
    :data:`MIN_SAMPLES` rows.  Anything unusual returns None and the
    cell-by-cell parser finds and names the problem.
    """
    if '"' in text or "'" in text:
        return None
    lines = [line for line in text.split("\n") if line.strip()]
    if len(lines) < MIN_SAMPLES + 1:
        return None
    delimiter = max(",;\t", key=lines[0].count)
    names = [cell.strip() for cell in lines[0].split(delimiter)]
    if "time" not in names or "" in names or len(set(names)) != len(names):
        return None
    body = "\n".join(lines[1:])
    d = re.escape(delimiter)
    blank = "" if delimiter == "\t" else "[ ]*"
    body = re.sub(rf"(?m)(^|{d}){blank}(?={d}|\r?$)", r"\g<1>nan", body)   # empty cell -> nan
    try:
        values = np.loadtxt(io.StringIO(body), delimiter=delimiter, ndmin=2, dtype=float, comments=None)
    except (ValueError, IndexError):
        return None
    if values.shape != (len(lines) - 1, len(names)):
        return None
    columns = {name: values[:, i] for i, name in enumerate(names)}
    return columns.pop("time"), columns


def _parse_cell(cell: str, label: str, line: int, column: str) -> float:
    text = cell.strip()
    if text.lower() in MISSING_CELLS:
        return np.nan
    try:
        return float(text)
    except ValueError:
        hint = " (a decimal comma? write 1.5, not 1,5)" if "," in text else ""
        raise DataFileError(f"{label} line {line}, column {column!r}: {text[:40]!r} is not a number{hint}") from None


# --------------------------------------------------------------------------------------------------------------
# Plausibility of a recording against the vehicle model: the likely unit mistakes
# --------------------------------------------------------------------------------------------------------------

#: Standard gravity, m/s^2 (the offset of a DC-coupled accelerometer at rest).
GRAVITY = 9.80665
#: Band over which elongations and accelerations are compared, Hz (lower edge; the upper edge is
#: ``min(PLAUSIBILITY_BAND[1], 0.1 / time_step)``): it holds the vehicle's body and axle modes, and excludes
#: offsets, drift and the high-frequency noise that a second difference amplifies.
PLAUSIBILITY_BAND = (0.5, 30.0)
#: Kinematic ratio band counted as consistent units (the ratio is 1 for a consistent recording; noise and
#: the band edges move it by a few per cent).
CONSISTENT_RATIO = (0.7, 1.4)


class ImplausibleRecordingWarning(UserWarning):
    """A recording's levels contradict the vehicle model: a likely unit or sign mistake (see :func:`check_plausibility`)."""


@dataclass(frozen=True)
class Plausibility:
    """The figures :func:`check_plausibility` judged a recording by.

    Attributes
    ----------
    acceleration_means : dict of str to float
        Mean of each translational acceleration channel, m/s².
    kinematic_ratios : dict of str to float
        For each elongation channel whose suspension's end points are all
        measured: least-squares factor between its second derivative and the
        same combination of the measured accelerations (1 when the units
        agree), -.
    kinematic_correlations : dict of str to float
        Correlation of the two signals (the ratio is judged only above 0.5), -.
    static_deflections : dict of str to float
        Static deflection of each measured suspension under the vehicle's
        weight, m.
    elongation_rms : dict of str to float
        RMS of each elongation channel about its mean, m.
    messages : tuple of str
        The findings (each also issued as an :class:`ImplausibleRecordingWarning`).
    """

    acceleration_means: dict
    kinematic_ratios: dict
    kinematic_correlations: dict
    static_deflections: dict
    elongation_rms: dict
    messages: tuple


def _filled(values: np.ndarray) -> np.ndarray:
    """Missing samples (NaN) linearly interpolated (edge values held), for the spectral band-pass only."""
    values = np.array(values, dtype=float)
    good = np.isfinite(values)
    if good.all() or not good.any():
        return values
    index = np.arange(values.size)
    values[~good] = np.interp(index[~good], index[good], values[good])
    return values


def _band(values: np.ndarray, time_step: float, low: float, high: float) -> np.ndarray:
    spectrum = np.fft.rfft(values - np.mean(values))
    frequency = np.fft.rfftfreq(values.size, time_step)
    spectrum[(frequency < low) | (frequency > high)] = 0.0
    return np.fft.irfft(spectrum, n=values.size)


def check_plausibility(values, names, *, time_step: float, vehicle, accelerations, elongations,
                       source: str = "recording", warn: bool = True) -> Plausibility:
    """Compare a recording's levels with what the vehicle model allows; warn of the likely unit mistake.

    Three checks, each with a bound that a correctly recorded crossing
    stays far inside whatever the road, the speed and the sensor noise:

    * **Gravity.**  The mean of a translational acceleration over a record
      of T seconds is the change of vertical velocity over T; a vehicle
      whose vertical speed changes by 1 m/s over a few seconds has left the
      road.  A mean of at least half of g (4.9 m/s²) is therefore a
      mistake, and one within 20 % of ±g is the 1 g offset of a DC-coupled
      accelerometer (the recording includes gravity).
    * **Elongations against accelerations.**  A suspension's elongation
      :math:`e_j = \\boldsymbol\\Psi_j\\mathbf u_v` is a fixed combination
      of the vehicle DOFs it connects, so :math:`\\ddot e_j =
      \\boldsymbol\\Psi_j\\ddot{\\mathbf u}_v`.  When every DOF a suspension
      connects is measured as an acceleration, the least-squares factor
      between the second difference of the elongation and that combination
      of accelerations, both band-passed to :data:`PLAUSIBILITY_BAND`, is 1
      for consistent units: near 1000 the elongations are in mm, near
      9.81 the accelerations are in g, near -1 the elongation's sign is
      reversed (positive when compressed).  It is judged only where the
      two signals correlate (above 0.5).
    * **Elongations against the static deflection.**  The dynamic
      elongation of a suspension (RMS about its mean) beyond its static
      deflection under the vehicle's weight would lift the body off that
      spring; above it the elongations are in mm (or not elongations).

    Parameters
    ----------
    values : array_like, shape (n_time, n_channels)
        The channels, in the order of ``names`` (NaN = missing).
    names : sequence of str
        Channel names (``<dof>_acceleration``, ``<suspension>_elongation``).
    time_step : float
        Sampling interval, s.
    vehicle : vbitools.physics.vehicles.VehicleModel
        The vehicle the recording is of.
    accelerations, elongations : sequence of str
        The DOF and suspension names measured.
    source : str
        The recording, for messages.
    warn : bool
        Issue an :class:`ImplausibleRecordingWarning` per finding.

    Returns
    -------
    Plausibility
    """
    import scipy.linalg

    values = np.asarray(values, dtype=float)
    names = tuple(names)
    column = {name: values[:, i] for i, name in enumerate(names)}
    dofs = tuple(vehicle.dof_names)
    translation = np.asarray(vehicle.translation_vector, dtype=float)
    messages = []
    means, gravity, offset = {}, [], []
    for dof in accelerations:
        if dof not in dofs or translation[dofs.index(dof)] == 0:
            continue                                                     # rotations: rad/s^2, no gravity
        name = f"{dof}_acceleration"
        mean = float(np.nanmean(column[name]))
        means[name] = mean
        if abs(mean) >= 0.5 * GRAVITY:
            (gravity if abs(abs(mean) - GRAVITY) <= 0.2 * GRAVITY else offset).append(f"{name} {mean:.3g}")
    if gravity:
        messages.append(f"{source}: the mean of {', '.join(gravity)} m/s² is close to ±g ({GRAVITY:g} m/s²): "
                        f"the recording includes gravity; subtract the 1 g offset (the mean over a stand-still) "
                        f"from every acceleration (a vehicle on the road averages near 0)")
    if offset:
        messages.append(f"{source}: the mean of {', '.join(offset)} m/s² is far from 0 (the vertical speed would "
                        f"change by that many m/s every second): check the unit (m/s²) and the offset")
    ratios, correlations, rms, static = {}, {}, {}, {}
    kinematic, large = {}, []
    n = len(dofs)
    Psi = np.asarray(vehicle.elongation_matrix, dtype=float)
    suspensions = tuple(vehicle.suspension_names)
    deflection = np.zeros(n)
    if n:
        deflection = scipy.linalg.solve(vehicle.coupled_stiffness, vehicle.gravity_force, assume_a="pos")
    low, high = PLAUSIBILITY_BAND[0], min(PLAUSIBILITY_BAND[1], 0.1 / float(time_step))
    for suspension in elongations:
        if suspension not in suspensions:
            continue
        name = f"{suspension}_elongation"
        row = Psi[suspensions.index(suspension)]
        e = column[name]
        static[name] = float(abs(row[:n] @ deflection))
        rms[name] = float(np.sqrt(np.nanmean((e - np.nanmean(e)) ** 2)))
        connected = [dofs[k] for k in np.flatnonzero(row[:n])]
        covered = (not np.any(row[n:])) and connected and all(d in accelerations for d in connected)
        ratio = None
        if covered and values.shape[0] >= 64 and high > low:
            combination = sum(row[dofs.index(d)] * _filled(column[f"{d}_acceleration"]) for d in connected)
            filled = _filled(e)
            second = np.empty_like(filled)
            second[1:-1] = (filled[2:] - 2.0 * filled[1:-1] + filled[:-2]) / float(time_step) ** 2
            second[0], second[-1] = second[1], second[-2]
            p = _band(second, time_step, low, high)[2:-2]
            q = _band(combination, time_step, low, high)[2:-2]
            pq, qq, pp = float(p @ q), float(q @ q), float(p @ p)
            if qq > 0 and pp > 0:
                ratio = pq / qq
                ratios[name] = ratio
                correlations[name] = pq / np.sqrt(pp * qq)
        if ratio is not None and abs(correlations[name]) >= 0.5:
            lo, hi = CONSISTENT_RATIO
            if lo <= ratio <= hi:
                continue
            if 600.0 <= ratio <= 1600.0:
                cause = "the elongations appear to be in mm: divide them by 1000 (metres are expected)"
            elif 6.0 <= ratio <= 16.0:
                cause = f"the accelerations appear to be in g: multiply them by {GRAVITY:g} (m/s² are expected)"
            elif -hi <= ratio <= -lo:
                cause = "the elongations' sign is reversed: they are positive when the suspension extends"
            else:
                cause = "the units of the elongations (m) or of the accelerations (m/s²) are not the expected ones"
            kinematic.setdefault(cause, []).append(f"{name} is {ratio:.3g} times what "
                                                   f"{' and '.join(f'{d}_acceleration' for d in connected)} give")
        elif static[name] > 0 and rms[name] > static[name]:
            large.append(f"{name} RMS {rms[name]:.3g} against a static deflection of {static[name]:.3g} m")
    for cause, found in kinematic.items():
        messages.append(f"{source}: the second derivative of {'; '.join(found)} (1 for consistent units, "
                        f"band {low:g}-{high:g} Hz): {cause}")
    if large:
        messages.append(f"{source}: the elongations vary more than the suspensions' static deflection under the "
                        f"vehicle's weight ({'; '.join(large)}): they appear to be in mm, not m; divide them by 1000")
    if warn:
        for message in messages:
            warnings.warn(message, ImplausibleRecordingWarning, stacklevel=2)
    return Plausibility(acceleration_means=means, kinematic_ratios=ratios, kinematic_correlations=correlations,
                        static_deflections=static, elongation_rms=rms, messages=tuple(messages))
