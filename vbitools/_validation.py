"""Argument checks shared by the parameter dataclasses and the public functions.

Every check raises :class:`vbitools.errors.ParameterError` (a
:class:`ValueError`) with a message that names the field,
the offending value and the unit, e.g. ``"body_mass must be positive, got
-1.0 kg"``.  These are the only argument checks in vbitools: ``assert`` is
never used for user input.

- numbers: :func:`check_finite`, :func:`check_positive`,
  :func:`check_nonnegative`, :func:`check_in_range` (text such as ``"20"``
  is refused, not converted), :func:`check_plausible` (a range beyond which
  a value is a unit mistake);
- arrays: :func:`as_float_array`, :func:`check_samples` (measurements: NaN
  marks a missing sample), :func:`check_sample_times`;
- objects: :func:`check_argument_type` (arguments in the wrong order),
  :func:`check_choice`;
- memory: :func:`check_memory` compares an estimate of a request with
  :func:`available_memory` before anything is allocated and raises
  :class:`vbitools.errors.ResourceLimitError`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence

import numpy as np

from vbitools.errors import ParameterError, ResourceLimitError

__all__ = [
    "check_finite",
    "check_positive",
    "check_nonnegative",
    "check_in_range",
    "check_choice",
    "as_float_array",
    "read_only",
    "renamed_argument",
    "check_plausible",
    "check_samples",
    "check_sample_times",
    "check_argument_type",
    "available_memory",
    "check_memory",
]


def _shown(value, width: int = 60) -> str:
    """A one-line representation of ``value`` of at most ``width`` characters (arrays summarised)."""
    if isinstance(value, np.ndarray):
        text = np.array2string(value, threshold=6, edgeitems=2, max_line_width=10 ** 6, separator=", ")
    else:
        text = repr(value)
    text = " ".join(text.split())
    return text if len(text) <= width else text[:width - 3] + "..."


def _fmt(value, unit: str) -> str:
    return f"{_shown(value)} {unit}".rstrip()


def check_finite(name: str, value, unit: str = "") -> float:
    """Return ``value`` as a float, or raise if it is not a finite real number.

    Text is refused even when it reads as a number (``"20"``): a number
    given as a string is a mistake in the caller (a value read from a file
    and not converted), and ``float`` would hide it.
    """
    if isinstance(value, (str, bytes, np.str_, np.bytes_)):
        raise ParameterError(f"{name} must be a real number, got the text {value!r}"
                             + (f" (unit {unit})" if unit else ""))
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a real number, got {_fmt(value, unit)}") from None
    if isinstance(value, bool) or not math.isfinite(number):
        raise ParameterError(f"{name} must be a finite real number, got {_fmt(value, unit)}")
    return number


def check_positive(name: str, value, unit: str = "") -> float:
    """Return ``value`` as a float, or raise unless it is finite and > 0."""
    number = check_finite(name, value, unit)
    if number <= 0.0:
        raise ParameterError(f"{name} must be positive, got {_fmt(value, unit)}")
    return number


def check_nonnegative(name: str, value, unit: str = "") -> float:
    """Return ``value`` as a float, or raise unless it is finite and >= 0."""
    number = check_finite(name, value, unit)
    if number < 0.0:
        raise ParameterError(f"{name} must be non-negative, got {_fmt(value, unit)}")
    return number


def check_in_range(name: str, value, low: float, high: float, unit: str = "",
                   *, inclusive: tuple[bool, bool] = (True, True)) -> float:
    """Return ``value`` as a float, or raise unless ``low <= value <= high``.

    ``inclusive`` selects closed or open ends.
    """
    number = check_finite(name, value, unit)
    above = number >= low if inclusive[0] else number > low
    below = number <= high if inclusive[1] else number < high
    if not (above and below):
        left = "[" if inclusive[0] else "("
        right = "]" if inclusive[1] else ")"
        interval = f"{left}{low}, {high}{right} {unit}".rstrip()
        raise ParameterError(f"{name} must lie in {interval}, got {_fmt(value, unit)}")
    return number


def _holds_text(value) -> bool:
    """Whether a nested sequence or array holds a string anywhere."""
    if isinstance(value, (str, bytes, np.str_, np.bytes_)):
        return True
    if isinstance(value, np.ndarray):
        return value.dtype.kind in "US" or (value.dtype.kind == "O" and any(_holds_text(v) for v in value.flat))
    if isinstance(value, (list, tuple)):
        return any(_holds_text(item) for item in value)
    return False


def check_samples(name: str, value, unit: str = "") -> np.ndarray:
    """Return sampled values (e.g. measurements) as a float array, or raise naming them.

    NaN marks a missing sample and is allowed, but not in every entry.

    Parameters
    ----------
    name : str
        Argument name used in the message.
    value : array_like
        The samples, first axis time.
    unit : str
        Unit used in the message.

    Raises
    ------
    vbitools.errors.ParameterError
        Text, complex numbers, no sample, only NaN, or an infinite value.
    """
    where = f" ({unit})" if unit else ""
    if _holds_text(value):
        raise ParameterError(f"{name} must be real numbers{where}, got text")
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError) as error:
        raise ParameterError(f"{name} must be an array of real numbers{where}: {error}") from None
    if np.iscomplexobj(raw):
        raise ParameterError(f"{name} must be real numbers{where}, got complex values")
    try:
        array = raw.astype(float)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be an array of real numbers{where}, got {raw.dtype} values") from None
    if array.ndim == 0 or array.shape[0] == 0 or array.size == 0:
        raise ParameterError(f"{name} holds no samples (shape {array.shape})")
    finite = np.isfinite(array)
    if not finite.any():
        raise ParameterError(f"{name} holds no sample that is a number: all {array.size} are NaN or infinite")
    infinite = np.isinf(array)
    if infinite.any():
        first = np.unravel_index(int(np.argmax(infinite)), array.shape)
        raise ParameterError(f"{name} must be finite (NaN marks a missing sample), got {array[first]} at index "
                             f"{tuple(int(i) for i in first)}")
    return array


def check_sample_times(name: str, value, length: int) -> np.ndarray:
    """Return sample times as a float array, or raise unless they are 1-D, finite, increasing and ``length`` long.

    Parameters
    ----------
    name : str
        Argument name used in the message.
    value : array_like
        Sample times, s.
    length : int
        Number of samples they must time.
    """
    times = as_float_array(name, value, "s")
    if times.shape[0] != length:
        raise ParameterError(f"{name} must have one entry per sample ({length}), got {times.shape[0]}")
    steps = np.diff(times)
    if np.any(steps <= 0.0):
        first = int(np.argmax(steps <= 0.0))
        raise ParameterError(f"{name} must be strictly increasing, got {float(times[first])!r} s followed by "
                             f"{float(times[first + 1])!r} s at index {first + 1}")
    return times


def check_argument_type(name: str, value, types: type | tuple[type, ...], expected: str):
    """Return ``value`` if it is an instance of ``types``; else raise naming the argument.

    For the objects the API passes around (a bridge, a vehicle, a road, a
    model): arguments given in the wrong order would otherwise fail deep
    inside with an ``AttributeError``.

    Parameters
    ----------
    name : str
        Argument name used in the message.
    value : object
        The argument.
    types : type or tuple of type
        Accepted types.
    expected : str
        What the argument should be, for the message (e.g. ``"a
        vbitools.physics.bridge.BridgeModel"``).
    """
    if not isinstance(value, types):
        shown = repr(value)
        shown = shown if len(shown) <= 60 else shown[:57] + "..."
        raise ParameterError(f"{name} must be {expected}, got {type(value).__name__} {shown}")
    return value


def check_plausible(name: str, value, low: float | None, high: float | None, unit: str = "", *,
                    what: str = "a road vehicle"):
    """Return ``value`` unchanged, or raise if it (or an entry of it) lies outside ``[low, high]``.

    For values that are valid numbers but far beyond anything physical, the
    usual sign of a unit mistake (a mass in grams, a stiffness in N/mm, a
    length in mm) or a typo in the exponent.  Call it after the type and
    sign checks.

    Parameters
    ----------
    name : str
        Field name used in the message.
    value : float or array_like
        The checked value(s).
    low, high : float or None
        The plausible range (None: no bound on that side).
    unit : str
        Unit of the value and the range.
    what : str
        What the range is plausible for, for the message.
    """
    array = np.asarray(value, dtype=float).ravel()
    bad = np.zeros(array.shape, dtype=bool)
    if low is not None:
        bad |= array < low
    if high is not None:
        bad |= array > high
    if np.any(bad):
        if low is None:
            expected = f"at most {high:g}"
        elif high is None:
            expected = f"at least {low:g}"
        else:
            expected = f"{low:g} to {high:g}"
        shown = _fmt(float(array[bad][0]), unit)
        raise ParameterError(f"{name} = {shown} is not plausible for {what} (expected {expected} {unit}".rstrip()
                             + "); check the value and its unit")
    return value


def check_choice(name: str, value, choices: Sequence[str]) -> str:
    """Return ``value`` if it is one of ``choices``, else raise naming them."""
    if value not in choices:
        raise ParameterError(f"{name} must be one of {', '.join(map(str, choices))}; got {value!r}")
    return value


def as_float_array(name: str, value, unit: str = "", *, length: int | None = None,
                   ndim: int = 1, positive: bool = False, nonnegative: bool = False) -> np.ndarray:
    """Convert ``value`` to a read-only float array and check it.

    Parameters
    ----------
    name : str
        Field name used in error messages.
    value : array_like
        The values.
    unit : str
        Unit used in error messages.
    length : int, optional
        Required length of the first axis.
    ndim : int
        Required number of dimensions (default 1).
    positive, nonnegative : bool
        Require every entry > 0 (or >= 0).
    """
    if _holds_text(value):
        raise ParameterError(f"{name} must be an array of real numbers, got text {_shown(value)} {unit}".rstrip())
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be an array of real numbers, got {_shown(value)} {unit}".rstrip()) from None
    if array.ndim != ndim:
        raise ParameterError(f"{name} must have {ndim} dimension(s), got shape {array.shape}")
    if length is not None and array.shape[0] != length:
        raise ParameterError(f"{name} must have length {length}, got {array.shape[0]} "
                             f"({_shown(value)} {unit})".rstrip())
    if not np.all(np.isfinite(array)):
        raise ParameterError(f"{name} must be finite, got {_shown(value)} {unit}".rstrip())
    if positive and np.any(array <= 0):
        raise ParameterError(f"{name} must be positive, got {_shown(value)} {unit}".rstrip())
    if nonnegative and np.any(array < 0):
        raise ParameterError(f"{name} must be non-negative, got {_shown(value)} {unit}".rstrip())
    return read_only(array, copy=False)


def read_only(value, *, dtype=float, copy: bool = True) -> np.ndarray:
    """``value`` as a read-only NumPy array (the arrays a frozen dataclass hands out).

    Parameters
    ----------
    value : array_like
        The values.
    dtype : data-type or None
        The array's type (default float; None keeps the array's own, e.g.
        the integers of an index array).
    copy : bool
        Copy ``value`` (default), so that the caller's array stays writable;
        False marks ``value`` itself read-only when it is already an array
        of ``dtype``.

    Returns
    -------
    ndarray
        An array whose ``flags.writeable`` is False.
    """
    array = np.array(value, dtype=dtype) if copy else np.asarray(value, dtype=dtype)
    array.setflags(write=False)
    return array


def renamed_argument(function: str, old: str, old_value, new: str, new_value, *, stacklevel: int = 3):
    """The value of a keyword argument that was renamed, accepting the old name for one release.

    Parameters
    ----------
    function : str
        The function's name, for the messages.
    old, new : str
        The old and the new name of the argument.
    old_value, new_value : object
        What the caller passed under each name (None: not given).
    stacklevel : int
        Where the ``DeprecationWarning`` points (3: the caller of the
        function that calls this one).

    Returns
    -------
    object
        ``new_value``, or ``old_value`` (with a ``DeprecationWarning``) when
        only the old name was given.

    Raises
    ------
    vbitools.errors.ParameterError
        When both names are given.
    """
    if old_value is None:
        return new_value
    if new_value is not None:
        raise ParameterError(f"{function}: give {new} only ({old} is its old name)")
    import warnings

    warnings.warn(f"{function}: the argument {old} is now called {new}; {old} is accepted for one release",
                  DeprecationWarning, stacklevel=stacklevel)
    return old_value


def available_memory() -> int | None:
    """Memory available to a new allocation, bytes, or None if unknown.

    The smallest of Linux's ``MemAvailable``, the room left under a cgroup
    (v2 or v1) memory limit and the address-space limit (``ulimit -v``).
    """
    candidates = []
    try:
        with open("/proc/meminfo", encoding="ascii") as handle:
            for line in handle:
                if line.startswith("MemAvailable:"):
                    candidates.append(int(line.split()[1]) * 1024)
    except (OSError, ValueError, IndexError):
        try:
            candidates.append(int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE")))
        except (AttributeError, ValueError, OSError):
            pass
    for limit_file, usage_file in (("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory.current"),  # cgroup v2
                                   ("/sys/fs/cgroup/memory/memory.limit_in_bytes",               # cgroup v1
                                    "/sys/fs/cgroup/memory/memory.usage_in_bytes")):
        try:
            with open(limit_file, encoding="ascii") as handle:
                limit = handle.read().strip()
            if limit != "max" and int(limit) < 2 ** 60:          # v1 writes a huge number for "no limit"
                with open(usage_file, encoding="ascii") as handle:
                    used = int(handle.read().strip())
                candidates.append(max(int(limit) - used, 0))
        except (OSError, ValueError):
            pass
    try:
        import resource  # Unix only

        soft, _ = resource.getrlimit(resource.RLIMIT_AS)
        if soft not in (resource.RLIM_INFINITY, -1):
            candidates.append(int(soft))
    except (ImportError, OSError, ValueError):
        pass
    return min(candidates) if candidates else None


def check_memory(needed: float, *, what: str, remedy: str) -> None:
    """Refuse, before allocating anything, a request for more memory than is available.

    Parameters
    ----------
    needed : float
        Estimated peak memory of the request, bytes.
    what : str
        The request, naming the field and its value (e.g.
        ``"road.components = 100000000"``).
    remedy : str
        What to ask for instead, for the message.

    Raises
    ------
    vbitools.errors.ResourceLimitError
        ``needed`` exceeds :func:`available_memory` (nothing is checked when
        the available memory is unknown).
    """
    available = available_memory()
    if available is not None and needed > available:
        raise ResourceLimitError(f"{what} needs about {_gib(needed)} of memory, more than the "
                                 f"{_gib(available)} available; {remedy}")


def _gib(size: float) -> str:
    return f"{size / 2 ** 30:.1f} GiB" if size >= 2 ** 28 else f"{size / 2 ** 20:.0f} MiB"
