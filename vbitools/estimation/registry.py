"""The estimator registry: every estimator of vbitools by name, behind one call.

An estimator is a function

.. code-block:: python

    def my_estimator(system, measurements, *, time=None, crossing=None, **settings) -> EstimationResult

registered under a name with the settings it accepts (the keys of a
scenario's ``[estimator]`` section). :func:`estimate` looks the name up,
rejects unknown settings, fills the defaults and calls the function; the
scenario loader, the command line (``--estimator``, ``vbitools compare``)
and the workflow read the same registry, so adding an estimator is one new
module (see ``docs/developer/extending.md``).

Examples
--------
>>> from vbitools.estimation import estimator_names, get_estimator
>>> "akf" in estimator_names() and "mhe" in estimator_names()
True
>>> get_estimator("aks").offline
True
"""

from __future__ import annotations

import time as _time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from vbitools._validation import check_argument_type, check_memory, check_sample_times, check_samples
from vbitools.errors import ParameterError
from vbitools.estimation.augmented import system_matrices
from vbitools.estimation.diagnostics import warn_if_ringing_estimate
from vbitools.estimation.result import EstimationResult

__all__ = [
    "Setting",
    "Crossing",
    "DISCRETIZATIONS",
    "Estimator",
    "register_estimator",
    "get_estimator",
    "estimator_names",
    "ESTIMATORS",
    "KALMAN_SETTINGS",
    "check_settings",
    "estimate",
]

_NUMBER = (int, float)
_ARRAY = (list, tuple, np.ndarray)

#: The discretisations of ``vbitools.modelling.contact_point.discretize`` (``model.discretization``).
DISCRETIZATIONS = ("tustin", "foh", "zoh")

#: Scenario defaults of an estimator that declares none (those of its settings it takes): Q_u by
#: maximum likelihood, the model trusted (Q_x = 0), R from the sensor noise (docs/estimation.md,
#: "Defaults").
_SCENARIO_DEFAULTS = {"input_variance": "auto", "state_variance": 0.0, "measurement_variance": "noise"}

#: The discretisations an estimator works with unless it says otherwise, the default first: the
#: first-order hold, then the trapezoidal rule (a zero-order hold's input is held over the sample:
#: half a sample of lag). Against a crossing integrated at 0.1 ms and sampled at 1 ms, as a recording
#: is, the first-order hold gives 0.7 % per wheel and 1.3 % on the rear-minus-front residual of the
#: paper truck (latent force smoother), Tustin 1.2 % and 102 % (docs/measured-data.md).
_DEFAULT_DISCRETIZATIONS = ("foh", "tustin")

#: Listing position of an estimator that gives none: after the built-in ones (:attr:`Estimator.order`).
DEFAULT_ORDER = 1000


@dataclass(frozen=True)
class Setting:
    """One setting of an estimator (a key of the scenario's ``[estimator]`` section).

    Parameters
    ----------
    default : object
        Value used when none is given (None: not set).
    types : tuple of type
        Accepted types; ``bool`` never counts as a number.
    unit : str
        Unit or short note shown in errors and docs, e.g. ``"(m/s^2)^2 per sample"``.
    description : str
        One sentence for the docs and ``--help``.
    choices : tuple of str, optional
        The strings allowed, where strings are accepted.
    """

    default: Any
    types: tuple[type, ...]
    unit: str = ""
    description: str = ""
    choices: tuple[str, ...] | None = None

    def check(self, name: str, value: Any) -> Any:
        """Return ``value`` if it has an accepted type, else raise a ``ValueError`` naming ``name``.

        Parameters
        ----------
        name : str
            Full name for the message, e.g. ``"estimator.horizon"``.
        value : object
            The value to check.
        """
        if value is None and self.default is None:
            return value
        if not _accepts(self.types, value):
            names = list(dict.fromkeys(_type_name(t) for t in self.types))
            if "a number" in names and "an integer" in names:
                names.remove("an integer")
            unit = f" ({self.unit})" if self.unit else ""
            raise ParameterError(f"{name} must be {' or '.join(names)}{unit}, got {value!r}")
        if isinstance(value, str) and self.choices is not None and value not in self.choices:
            number = " or a number" if float in self.types or int in self.types else ""
            raise ParameterError(f"{name} must be {' or '.join(map(repr, self.choices))}{number} "
                                 f"({self.unit}), got {value!r}".replace(" ()", ""))
        return value


@dataclass(frozen=True)
class Crossing:
    """What an estimator may know of the run besides the vehicle model.

    Parameters
    ----------
    speed : float
        Vehicle speed, m/s.
    axle_offsets : array_like
        Distance of each axle behind the front axle, m, front axle first
        (``VehicleModel.axle_offsets``).
    """

    speed: float
    axle_offsets: np.ndarray

    def __post_init__(self) -> None:
        speed = float(self.speed)
        if not np.isfinite(speed) or speed <= 0:
            raise ParameterError(f"crossing speed must be positive and finite, got {self.speed!r} m/s")
        offsets = np.array(self.axle_offsets, dtype=float).reshape(-1)
        if offsets.size == 0 or not np.all(np.isfinite(offsets)):
            raise ParameterError(f"crossing axle_offsets must be finite, got {self.axle_offsets!r} m")
        offsets.setflags(write=False)
        object.__setattr__(self, "speed", speed)
        object.__setattr__(self, "axle_offsets", offsets)

    @property
    def delays(self) -> np.ndarray:
        """Time for each axle to reach the front axle's position, s (0 for the front axle)."""
        return self.axle_offsets / self.speed


@dataclass(frozen=True)
class Estimator:
    """A registered estimator.

    Parameters
    ----------
    name : str
        Registry name (``--estimator NAME``, ``estimator.method``).
    summary : str
        One line for the docs and the command line.
    function : callable
        ``function(system, measurements, *, time, crossing, **settings) -> EstimationResult``.
    settings : mapping of str to Setting
        The settings the function takes, with their defaults.
    offline : bool
        True if the estimate at a sample uses later samples (smoothers, batch).
    scenario_defaults : mapping of str to object
        The estimator's documented defaults for a scenario run (``vbitools
        estimate``, ``--estimator NAME``, ``vbitools compare``, studies):
        the values a scenario's ``[estimator]`` section starts from for this
        estimator, over the settings' own defaults.  By default
        ``input_variance = "auto"``, ``state_variance = 0`` and
        ``measurement_variance = "noise"``, where the estimator takes them.
    discretizations : tuple of str
        The discretisations of the contact-point model
        (``model.discretization``) the estimator is documented to work with,
        the one it needs first: a scenario that does not choose one, or
        whose choice was made for another estimator and is not in this
        list, gets the first.
    order : int
        Position in the listings (:func:`estimator_names`, ``--help``,
        ``vbitools compare``, the docs' tables): lower first, estimators of
        equal order in registration order. The built-in estimators use 10-60;
        the default, 1000, lists an estimator after them.
    """

    name: str
    summary: str
    function: Callable[..., EstimationResult] = field(repr=False)
    settings: Mapping[str, Setting] = field(repr=False)
    offline: bool = False
    scenario_defaults: Mapping[str, Any] = field(default=None, repr=False)
    discretizations: tuple[str, ...] = _DEFAULT_DISCRETIZATIONS
    order: int = DEFAULT_ORDER

    def __post_init__(self) -> None:
        object.__setattr__(self, "settings", MappingProxyType(dict(self.settings)))
        if isinstance(self.order, bool) or not isinstance(self.order, (int, np.integer)):
            raise ParameterError(f"estimator {self.name!r}: order must be an integer, got {self.order!r}")
        object.__setattr__(self, "order", int(self.order))
        defaults = self.scenario_defaults
        if defaults is None:
            defaults = {key: value for key, value in _SCENARIO_DEFAULTS.items() if key in self.settings}
        unknown = [key for key in defaults if key not in self.settings]
        if unknown:
            raise ParameterError(f"estimator {self.name!r}: scenario_defaults {', '.join(unknown)} are not its settings")
        for key, value in defaults.items():
            self.settings[key].check(f"{self.name}: scenario_defaults {key}", value)
        object.__setattr__(self, "scenario_defaults", MappingProxyType(dict(defaults)))
        methods = tuple(self.discretizations)
        if not methods or any(method not in DISCRETIZATIONS for method in methods):
            raise ParameterError(f"estimator {self.name!r}: discretizations must be some of "
                                 f"{', '.join(DISCRETIZATIONS)}, got {self.discretizations!r}")
        object.__setattr__(self, "discretizations", methods)

    def defaults(self) -> dict[str, Any]:
        """The default value of every setting."""
        return {key: setting.default for key, setting in self.settings.items()}

    @property
    def discretization(self) -> str:
        """The discretisation the estimator needs by default (the first of :attr:`discretizations`)."""
        return self.discretizations[0]

    def auto_settings(self) -> tuple[str, ...]:
        """The settings that accept ``"auto"`` (tuned from the data)."""
        return tuple(key for key, setting in self.settings.items() if "auto" in (setting.choices or ()))


_REGISTRY: dict[str, Estimator] = {}

#: Read-only view of the registry, name -> :class:`Estimator`, in listing order (:attr:`Estimator.order`).
ESTIMATORS: Mapping[str, Estimator] = MappingProxyType(_REGISTRY)

#: The settings shared by the Kalman-type estimators (the paper's Eqs. 28-33).
KALMAN_SETTINGS: Mapping[str, Setting] = MappingProxyType({
    "input_variance": Setting(
        None, _NUMBER + _ARRAY + (str,), "(m/s^2)^2 per sample",
        "Q_u, the random-walk increment covariance of the inputs (Eq. 30): a number (times I), "
        "a diagonal, a matrix, or 'auto' (maximum innovation likelihood)", choices=("auto",)),
    "state_variance": Setting(
        0.0, _NUMBER + _ARRAY, "(state unit)^2",
        "Q_x, the process-noise covariance of the vehicle states (Eq. 28)"),
    "measurement_variance": Setting(
        None, _NUMBER + _ARRAY + (str,), "(output unit)^2",
        "R, the measurement-noise covariance (Eq. 29); in a scenario 'noise' sets it from the "
        "sensor noise", choices=("noise",)),
    "measurement_std": Setting(
        None, _NUMBER + _ARRAY, "output unit",
        "sensor noise standard deviation per channel, giving R = diag(std^2) (Python API; give "
        "this or measurement_variance)"),
    "x0": Setting(None, _ARRAY, "augmented state units",
                  "prior mean of the augmented state at the first sample (default 0)"),
    "P0": Setting(None, _ARRAY, "(augmented state units)^2",
                  "prior covariance of the augmented state at the first sample (default: the "
                  "steady-state prior)"),
})


def register_estimator(name: str, *, summary: str, settings: Mapping[str, Setting],
                       offline: bool = False, scenario_defaults: Mapping[str, Any] | None = None,
                       discretizations: tuple[str, ...] = _DEFAULT_DISCRETIZATIONS,
                       order: int = DEFAULT_ORDER) -> Callable:
    """Decorator that registers an estimator function under ``name``.

    Parameters
    ----------
    name : str
        Registry name; must be new.
    summary : str
        One-line description.
    settings : mapping of str to Setting
        The keyword settings the function takes.
    offline : bool
        True if it uses later samples (a smoother or batch method).
    scenario_defaults : mapping, optional
        Its documented defaults for a scenario run (:attr:`Estimator.scenario_defaults`).
    discretizations : tuple of str
        The discretisations it works with, the one it needs first
        (:attr:`Estimator.discretizations`); default the first-order hold, then Tustin.
    order : int
        Position in the listings, lower first (:attr:`Estimator.order`);
        default after the built-in estimators.

    Returns
    -------
    callable
        The decorator; it returns the function unchanged.
    """
    if not isinstance(name, str) or not name or name in _REGISTRY:
        raise ParameterError(f"estimator name must be a new non-empty string, got {name!r} "
                             f"(registered: {', '.join(_REGISTRY)})")

    def decorator(function: Callable) -> Callable:
        estimator = Estimator(name=name, summary=summary, function=function, settings=settings,
                              offline=offline, scenario_defaults=scenario_defaults,
                              discretizations=discretizations, order=order)
        # Keep the registry sorted by order (a stable sort: registration order among equals), whatever
        # order the modules were imported in.
        listed = sorted([*_REGISTRY.values(), estimator], key=lambda item: item.order)
        _REGISTRY.clear()
        _REGISTRY.update((item.name, item) for item in listed)
        return function

    return decorator


def estimator_names() -> tuple[str, ...]:
    """Names of the registered estimators, in listing order (:attr:`Estimator.order`)."""
    return tuple(_REGISTRY)


def get_estimator(name: str) -> Estimator:
    """The registered estimator called ``name``.

    Parameters
    ----------
    name : str
        Registry name.

    Raises
    ------
    ValueError
        Unknown name; the message lists the registered ones.
    """
    if not isinstance(name, str) or name not in _REGISTRY:
        raise ParameterError(f"unknown estimator method {name!r}; estimators are {', '.join(_REGISTRY)}")
    return _REGISTRY[name]


def check_settings(method: str, settings: Mapping[str, Any], *, prefix: str = "estimator",
                   fill_defaults: bool = True) -> dict[str, Any]:
    """Check the settings of an estimator and fill in its defaults.

    Parameters
    ----------
    method : str
        Registry name.
    settings : mapping
        Setting name -> value (without ``method``).
    prefix : str
        Prefix of the names in messages (the scenario section).
    fill_defaults : bool
        Add the default of every setting not given.

    Returns
    -------
    dict
        The checked settings.

    Raises
    ------
    ValueError
        A setting the estimator does not take (it would be ignored) or a
        value of the wrong type; the message names ``prefix.key``.
    """
    estimator = get_estimator(method)
    checked = estimator.defaults() if fill_defaults else {}
    for key, value in settings.items():
        if key not in estimator.settings:
            known = ", ".join(estimator.settings) or "none"
            raise ParameterError(f"{prefix}.{key} is not a setting of estimator {method!r} "
                                 f"(its settings: {known}){_auto_note(estimator, value, prefix)}")
        try:
            checked[key] = estimator.settings[key].check(f"{prefix}.{key}", value)
        except ValueError as error:
            raise ParameterError(f"{error}{_auto_note(estimator, value, prefix)}") from None
    return checked


def _auto_note(estimator: Estimator, value: Any, prefix: str) -> str:
    """For a refused ``"auto"``: which settings of the estimator are tuned from the data."""
    if not (isinstance(value, str) and value == "auto"):
        return ""
    tuned = estimator.auto_settings()
    if not tuned:
        return f"; {estimator.name!r} tunes no setting from the data ('auto')"
    return f"; 'auto' (tuned from the data) is accepted by {', '.join(f'{prefix}.{key}' for key in tuned)}"


def estimate(system, measurements, *, method: str = "akf", time=None, crossing: Crossing | None = None,
             **settings) -> EstimationResult:
    """Estimate the unknown inputs (contact-point accelerations) with a registered estimator.

    .. math::

        \\mathbf x_{k+1} = \\mathbf A\\mathbf x_k + \\mathbf B\\mathbf u_k + \\mathbf w_k,
        \\quad
        \\mathbf y_k = \\mathbf C\\mathbf x_k + \\mathbf D\\mathbf u_k + \\mathbf v_k

    (Eqs. 28-29); each estimator adds its own model of the unknown
    :math:`\\mathbf u_k` (the AKF and MHE: a random walk, Eq. 30).

    Parameters
    ----------
    system : control.StateSpace or tuple of array_like
        Discrete system (A, B, C, D), e.g. from
        ``vbitools.modelling.contact_point.discretize``; its inputs are the unknown inputs
        (contact-point accelerations, m/s^2).
    measurements : array_like, shape (n_time, n_outputs)
        Measured outputs in the system's output units (m/s^2, m); NaN marks
        a missing sample of a channel.
    method : str
        Registered estimator name (:func:`estimator_names`): ``"akf"``,
        ``"akf-steady"``, ``"aks"``, ``"mhe"``, ...
    time : array_like, shape (n_time,), optional
        Sample times, s. Default ``k * dt``.
    crossing : Crossing, optional
        Vehicle speed and axle offsets, for estimators that use them.
    **settings
        The estimator's settings (see ``get_estimator(method).settings``),
        e.g. ``input_variance``, ``state_variance``,
        ``measurement_variance`` for the Kalman family.

    Returns
    -------
    EstimationResult
        ``method`` is the registered name ``method`` (whatever the function
        set), ``run_time`` covers the whole call.

    Examples
    --------
    >>> import numpy as np
    >>> system = (np.array([[0.9]]), np.array([[0.1]]), np.array([[1.0]]), np.array([[0.0]]))
    >>> y = np.zeros((100, 1))
    >>> result = estimate(system, y, method="akf", input_variance=1.0, measurement_variance=1e-2)
    >>> result.input_estimate.shape
    (100, 1)
    """
    estimator = get_estimator(method)
    checked = check_settings(method, settings)
    samples = check_samples("measurements", measurements, "the system's output units")
    if time is not None:
        check_sample_times("time", time, samples.shape[0])
    _check_estimate_memory(system, samples)
    if crossing is not None:
        check_argument_type("crossing", crossing, Crossing, "a vbitools.estimation.Crossing or None")
    started = _time.perf_counter()
    result = estimator.function(system, measurements, time=time, crossing=crossing, **checked)
    if not isinstance(result, EstimationResult):
        raise TypeError(f"estimator {method!r} returned {type(result).__name__}, not an EstimationResult")
    object.__setattr__(result, "run_time", float(_time.perf_counter() - started))
    object.__setattr__(result, "method", estimator.name)

    warn_if_ringing_estimate(result, stacklevel=3)
    return result


#: Upper estimate of an estimator's memory per sample, in float64 numbers per
#: ``(n + m)^2 + n + m + p`` (n states, m inputs, p outputs). The family
#: measures 5-7 of them per ``n + m + p`` for the Kalman filters and
#: smoothers, and 23 for ``jis`` (about 3.7 per ``(n + m)^2``) on the paper's
#: two-axle model.
ESTIMATE_NUMBERS_PER_SAMPLE = 4


def _check_estimate_memory(system, samples: np.ndarray) -> None:
    """Refuse, before any estimator allocates, a record whose estimate cannot fit in memory."""

    try:
        A, B, C, _, _, _ = system_matrices(system)
    except ValueError:
        return  # the estimator reports the malformed system itself
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    count = samples.shape[0]
    check_memory(8 * ESTIMATE_NUMBERS_PER_SAMPLE * count * ((n + m) ** 2 + n + m + p),
                 what=f"estimating {count:,} samples of a system of {n} states and {m} inputs",
                 remedy="estimate a shorter record, or resample it at a longer time step")


def _accepts(types: tuple[type, ...], value: Any) -> bool:
    if isinstance(value, (bool, np.bool_)):
        return bool in types
    if isinstance(value, (int, np.integer)):
        return int in types or float in types
    if isinstance(value, (float, np.floating)):
        return float in types
    return isinstance(value, types)


def _type_name(kind: type) -> str:
    return {int: "an integer", float: "a number", str: "a string", list: "a list", tuple: "a list",
            np.ndarray: "an array", dict: "a table", bool: "true or false"}.get(kind, kind.__name__)


# -- The docs' tables, generated from the registry (``python docs/_generate.py`` writes them) --

def settings_table(method: str | None = None) -> str:
    """The ``[estimator]`` settings as a Markdown table, generated from the registered :class:`Setting` objects.

    Parameters
    ----------
    method : str, optional
        One registered estimator: its settings only. Default: every key of
        every registered estimator, one row per distinct setting (a key whose
        definition or scenario default differs between estimators has a row
        for each, naming the estimators).

    Returns
    -------
    str
        The table (Markdown, no trailing newline). *Default* is a scenario
        run's (:attr:`Estimator.scenario_defaults` over the setting's own);
        where the Python default of :func:`estimate` differs it follows in
        brackets.
    """
    estimators = [get_estimator(method)] if method is not None else list(_REGISTRY.values())
    rows: list[tuple[str, Setting, Any, list[str]]] = []
    for estimator in estimators:
        for key, setting in estimator.settings.items():
            default = estimator.scenario_defaults.get(key, setting.default)
            for row_key, row_setting, row_default, names in rows:
                if row_key == key and row_setting == setting and _same(row_default, default):
                    names.append(estimator.name)
                    break
            else:
                rows.append((key, setting, default, [estimator.name]))
    keys = list(dict.fromkeys(key for key, _, _, _ in rows))
    rows.sort(key=lambda row: keys.index(row[0]))          # stable: a key's rows in estimator order
    every = [estimator.name for estimator in estimators]
    header = ["Key", "Accepts", "Unit", "Default", "Meaning"]
    if method is None:
        header.insert(1, "Estimators")
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for key, setting, default, names in rows:
        shown = _doc_value(default)
        if not _same(default, setting.default):
            shown += f" ({_doc_value(setting.default)} in Python)"
        cells = [f"`estimator.{key}`", _accepted(setting), setting.unit, shown, setting.description]
        if method is None:
            cells.insert(1, "all" if names == every else ", ".join(f"`{name}`" for name in names))
        lines.append("| " + " | ".join(_cell(cell) for cell in cells) + " |")
    return "\n".join(lines)


def estimators_table() -> str:
    """The registered estimators as a Markdown table: summary, offline, scenario defaults, discretisations.

    Returns
    -------
    str
        One row per estimator in listing order (Markdown, no trailing newline).
    """
    lines = ["| Estimator | Summary | Uses later samples | Scenario defaults (over the settings' own) | "
             "Discretisations (first: default) |", "|---|---|---|---|---|"]
    for estimator in _REGISTRY.values():
        defaults = ", ".join(f"`{key} = {_doc_value(value, code=False)}`"
                             for key, value in estimator.scenario_defaults.items()) or "—"
        cells = [f"`{estimator.name}`", estimator.summary, "yes" if estimator.offline else "no", defaults,
                 ", ".join(f"`{name}`" for name in estimator.discretizations)]
        lines.append("| " + " | ".join(_cell(cell) for cell in cells) + " |")
    return "\n".join(lines)


def _same(a: Any, b: Any) -> bool:
    """Equal defaults of the same type (``0`` and ``0.0`` differ in a table only by type; arrays compare whole)."""
    if type(a) is not type(b):
        return False
    if a is None or isinstance(a, (str, bool, int, float)):
        return a == b
    return bool(np.array_equal(a, b))


def _doc_value(value: Any, *, code: bool = True) -> str:
    """A value as a scenario file writes it (TOML), in backticks unless ``code`` is False; None is "none"."""
    if value is None:
        return "none"
    if isinstance(value, (bool, np.bool_)):
        text = "true" if value else "false"
    elif isinstance(value, str):
        text = f'"{value}"'
    elif isinstance(value, (float, np.floating)):
        text = f"{float(value):g}"
    elif isinstance(value, (int, np.integer)):
        text = str(int(value))
    else:
        text = repr(np.asarray(value).tolist())
    return f"`{text}`" if code else text


def _accepted(setting: Setting) -> str:
    """What a setting accepts, e.g. ``number | array | "auto"``."""
    kinds = []
    for kind in setting.types:
        if kind is str:
            kinds.extend(f'`"{choice}"`' for choice in setting.choices) if setting.choices else kinds.append("string")
        elif kind is int:
            kinds.append("number" if float in setting.types else "integer")
        elif kind in (list, tuple, np.ndarray):
            kinds.append("array")
        else:
            kinds.append({float: "number", bool: "true/false", dict: "table"}.get(kind, kind.__name__))
    return " | ".join(dict.fromkeys(kinds))


def _cell(text: str) -> str:
    """Text for a Markdown table cell (a bar would end the cell)."""
    return " ".join(str(text).split()).replace("|", "\\|")

