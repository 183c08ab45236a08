"""Scenario files: one TOML document describing a whole drive-by experiment.

A scenario names the bridge, the vehicle, the road, the run, the sensors,
the contact-point model and the estimator.  It is read from a TOML file or
from the built-in scenarios shipped in :mod:`vbitools.scenarios`
(``paper-sprung-mass``, ``paper-two-axle``), optionally modified by
``SECTION.KEY=VALUE`` overrides (the CLI's ``--set``), and checked against
the schema below: an unknown section or key is an error that names it.

.. code-block:: toml

    name = "paper-two-axle"
    [bridge]
    length = 30.0              # m
    mass_per_length = 36000.0  # kg/m
    flexural_rigidity = 205e9  # N m^2
    damping_ratio = 0.02       # Rayleigh on the first two modes
    elements = 30
    [vehicle]
    model = "two-axle"         # a preset of vbitools.physics.vehicles.PRESETS, or "generic"
    body_mass = 4480.0         # ... preset parameters, see vbitools.physics.vehicles; for "generic" the
                               # [[vehicle.bodies]], axles, suspensions, tyres, hinges tables of
                               # vbitools.physics.vehicles.description
    [road]
    profile = "iso8608"        # smooth | sine | iso8608 | measured
    class = "A"
    seed = 1
    wavenumber_band = [0.011, 2.83]  # cycle/m
    [run]
    speed = 20.0               # m/s
    time_step = 1e-3           # s
    entry_time = 5.0           # s
    tail_time = 1.0            # s
    substeps = 1               # integration steps per sample (default: time_step / 0.1 ms, 10 at 1 ms;
                               # the paper scenarios write 1, the paper's own trapezoidal rule at the sample)
    [sensors]
    accelerations = ["body", "pitch", "axle0", "axle1"]
    elongations = ["suspension0", "suspension1"]
    noise = 0.0                # std as a fraction of each channel's RMS
    seed = 0
    [model]
    contact_mass = 1e-3        # kg
    discretization = "tustin"  # tustin | zoh | foh (default: the one the estimator needs, foh; zoh for jis)
    [estimator]                # the paper's fixed settings; omitted keys take the method's defaults
    method = "akf"             # default "gplfm-smoother"; see vbitools.estimation.estimator_names()
    input_variance = 1e6       # (m/s^2)^2 per sample or "auto" (the default)
    state_variance = 4e-11     # m^2, (m/s)^2 on the model's basis coordinates (default 0)
    measurement_variance = "noise"

The ``[estimator]`` settings belong to the method they were written for.
Choosing another method (``--estimator NAME``, ``--set estimator.method=NAME``,
``vbitools compare``, a study's ``estimators``) starts the section afresh from
NAME's documented defaults (:attr:`vbitools.estimation.Estimator.scenario_defaults`)
with the ``--set estimator.KEY=VALUE`` overrides on top, checked against NAME;
and the model's discretisation becomes the one NAME needs
(:attr:`~vbitools.estimation.Estimator.discretizations`) unless the scenario's
choice is one NAME works with or ``model.discretization`` is given with
``--set``. See :meth:`Scenario.for_estimator`.
"""

from __future__ import annotations

import copy
import math
import tomllib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from vbitools.errors import ScenarioError  # re-exported: vbitools.pipeline.scenario.ScenarioError
from vbitools.estimation.registry import ESTIMATORS, check_settings, estimator_names, get_estimator
from vbitools.physics.bridge import BridgeModel, Damage, Support
from vbitools.physics.road import road_from_spec
from vbitools.physics.vehicles import PRESET_DESCRIPTIONS, PRESETS, vehicle_from_preset
from vbitools.physics.vehicles.description import vehicle_description_from_mapping
from vbitools.simulation.coupled import RunSettings

__all__ = [
    "Scenario",
    "ScenarioError",
    "BUILTIN_SCENARIOS",
    "builtin_scenarios",
    "load_scenario",
    "parse_override",
    "SELECTOR_KEYS",
    "PATH_KEYS",
    "INTEGRATION_STEP",
]


# section -> {key: (expected python types, unit or note)}; None means "any key the
# builder validates" (the vehicle keys depend on the preset).
_NUMBER = (int, float)
_SCHEMA: dict[str, dict[str, tuple[tuple[type, ...], str]] | None] = {
    "bridge": {
        "length": (_NUMBER, "m"),
        "mass_per_length": (_NUMBER, "kg/m"),
        "flexural_rigidity": (_NUMBER, "N m^2"),
        "damping_ratio": (_NUMBER, ""),
        "elements": ((int,), ""),
        "supports": ((list,), "list of {position (m), kind, stiffness (N/m)}"),
        "damping_modes": ((list,), "two 1-based mode numbers"),
        "damage": ((list,), "list of {position (m), length (m), stiffness_loss (fraction of EI)}"),
        "temperature": (_NUMBER, "deg C"),
        "modulus_temperature_coefficient": (_NUMBER, "1/deg C"),
        "reference_temperature": (_NUMBER, "deg C"),
    },
    "vehicle": None,
    "road": {
        "profile": ((str,), "smooth | sine | iso8608 | measured"),
        "class": ((str,), "ISO 8608 class A-H"),
        "seed": ((int,), ""),
        "wavenumber_band": ((list,), "cycle/m"),
        "components": ((int,), ""),
        "amplitude": (_NUMBER, "m"),
        "wavelength": (_NUMBER, "m"),
        "frequency_jitter": (_NUMBER, "fraction of the wavenumber bin"),
        "file": ((str,), "path of a two-column (x m, r m) text file, or of an NPZ / MAT file with x and "
                         "elevation (as `vbitools road --out` writes)"),
        "spline_degree": ((int,), "3 or 5 (measured)"),
    },
    "run": {
        "speed": (_NUMBER, "m/s"),
        "time_step": (_NUMBER, "s"),
        "entry_time": (_NUMBER, "s"),
        "tail_time": (_NUMBER, "s"),
        "substeps": ((int,), "integration steps per sample"),
    },
    "sensors": {
        "accelerations": ((list,), "vehicle DOF names"),
        "elongations": ((list,), "suspension names"),
        "noise": (_NUMBER, "fraction of channel RMS"),
        "seed": ((int,), ""),
        "acceleration_noise_density": (_NUMBER + (list,), "(m/s^2)/sqrt(Hz), one or one per acceleration"),
        "elongation_noise_density": (_NUMBER + (list,), "m/sqrt(Hz), one or one per elongation"),
    },
    "model": {
        "contact_mass": (_NUMBER, "kg"),
        "discretization": ((str,), "tustin | zoh | foh"),
    },
    # Checked against the settings of the chosen estimator (vbitools.estimation.registry).
    "estimator": None,
}
_TOP_LEVEL = {"name": (str,), "description": (str,)}
_REQUIRED_SECTIONS = ("bridge", "vehicle", "road", "run")

#: Keys that hold file paths. In a scenario file a relative path is relative to
#: the folder of that file (not to the working folder); a ``--set`` override is
#: relative to the working folder, like any command-line path.
PATH_KEYS = (("road", "file"),)

# Lists whose items have one type: (section, key) -> (item types or None, what an item is, required length).
# (Numbers inside lists are left to the numeric checks and to the model builders.)
_LIST_ITEMS: dict[tuple[str, str], tuple[tuple[type, ...] | None, str, int | None]] = {
    ("bridge", "supports"): ((dict,), "a table {position = m, kind = 'pinned' | 'fixed' | 'spring', "
                                      "stiffness = N/m}", None),
    ("bridge", "damping_modes"): (None, "a 1-based mode number", 2),
    ("bridge", "damage"): ((dict,), "a table {position = m, length = m, stiffness_loss = fraction of EI}", None),
    ("road", "wavenumber_band"): (None, "a wavenumber in cycle/m", 2),
    ("sensors", "accelerations"): ((str,), "a vehicle DOF name", None),
    ("sensors", "elongations"): ((str,), "a suspension name", None),
}

#: Integration step of a scenario that does not give ``run.substeps``, s: ``substeps`` is
#: ``ceil(time_step / INTEGRATION_STEP)`` (10 at the paper's 1 ms). At 1 ms the rear-minus-front
#: residual of the paper truck's crossing (the quantity the bridge frequencies come from) moves by
#: 2.8 % between 1 and 80 substeps, by 0.11 % at 5 and by 0.03 % at 10 (second order in the step, as
#: the trapezoidal rule is), so 0.1 ms stands for the continuous world of a recording
#: (docs/simulation.md).
INTEGRATION_STEP = 1e-4

# Defaults for the optional sections.
_DEFAULTS: dict[str, dict[str, Any]] = {
    "sensors": {"noise": 0.0, "seed": 0},
    # model.discretization: the one the estimator needs (vbitools.estimation.Estimator.discretizations).
    "model": {"contact_mass": 1e-3},
    # Not the paper's: a sound estimate from noisy field data (a smoother whose input model is tuned
    # by likelihood: the latent force smoother, 8 % error at 2 % noise on the paper truck where the
    # tuned AKF smoother gives 15 %). The other settings are the method's own documented defaults
    # (vbitools.estimation.Estimator.scenario_defaults). The paper scenarios name their own settings
    # (docs/estimation.md, "Defaults").
    "estimator": {"method": "gplfm-smoother"},
}

#: What each key means, for the table of docs/scenarios.md (:func:`scenario_table`): "section.key" ->
#: (default where neither ``_DEFAULTS`` nor the section's dataclass gives one, meaning). The type and
#: unit come from ``_SCHEMA``; the keys of the free sections (vehicle, estimator) are listed here.
_KEY_NOTES: dict[str, tuple[str, str]] = {
    "name": ("file stem", "scenario name"),
    "description": ("", "free text"),
    "bridge.length": ("", "span length"),
    "bridge.mass_per_length": ("", ""),
    "bridge.flexural_rigidity": ("", "EI"),
    "bridge.damping_ratio": ("", "Rayleigh damping on `damping_modes`"),
    "bridge.elements": ("", "Hermite beam elements"),
    "bridge.supports": ("pinned at both ends", "continuous spans: `kind` is `pinned`, `fixed` or `spring`"),
    "bridge.damping_modes": ("", "modes the Rayleigh fit uses"),
    "bridge.damage": ("", "local losses of flexural rigidity, `[[bridge.damage]]` tables "
                          "([bridge](bridge.md#damage-and-temperature))"),
    "bridge.temperature": ("the reference temperature", "scales the elastic modulus: "
                                                        "E(T) = E(T_ref) (1 + c (T − T_ref))"),
    "bridge.modulus_temperature_coefficient": ("", "c of that relation (a documented choice; set the bridge's own)"),
    "bridge.reference_temperature": ("", "T_ref, at which `flexural_rigidity` holds"),
    "vehicle.model": ("required", "preset, or a vehicle described component by component "
                                  "([below](#generic-vehicles))"),
    "vehicle.*": ("paper values", "`body_mass` (kg), `pitch_inertia` (kg m²), `axle_masses` (kg), "
                                  "`suspension_stiffness` (N/m), `suspension_damping` (N s/m), `tyre_stiffness` "
                                  "(N/m), `tyre_damping` (N s/m), `axle_distances` (m, centre of gravity to front "
                                  "and to rear axle), `force` (N, moving-force); the keywords of "
                                  "`tractor_semitrailer` and `three_axle_walking_beam` for those presets — see "
                                  "[vehicles](vehicles.md)"),
    "road.profile": ("required", ""),
    "road.class": ("–", "ISO 8608"),
    "road.seed": ("–", "ISO 8608"),
    "road.wavenumber_band": ("[0.011, 2.83]", "ISO 8608"),
    "road.components": ("2000", "ISO 8608"),
    "road.amplitude": ("", "sine"),
    "road.wavelength": ("", "sine"),
    "road.frequency_jitter": ("0", "ISO 8608: moves each component's wavenumber inside its bin, 0–1, so a long "
                                   "profile does not repeat ([road](road.md))"),
    "road.file": ("", "measured profile; relative to the scenario file's folder"),
    "road.spline_degree": ("5", "degree of the interpolating B-spline"),
    "run.speed": ("", "constant speed"),
    "run.time_step": ("", "sampling step (and integration step when `substeps` = 1)"),
    "run.entry_time": ("", "time at which the front axle reaches the left support; for a recording without a "
                           "`front_axle_position` column, that time on the recording's own clock (the crossing of "
                           "`identify --data`, [measured data](measured-data.md#identifying-the-bridge-from-recordings))"),
    "run.tail_time": ("", "time simulated after the last axle leaves the bridge"),
    "run.substeps": ("`time_step` / 0.1 ms rounded up (10 at 1 ms); the paper scenarios `1`",
                     "≥ 1: integrate at `time_step / substeps`, sample at `time_step`: a finer world than "
                     "the estimators' model, as a recording is (docs/simulation.md)"),
    "sensors.accelerations": ("", "measured absolute DOF accelerations (m/s²)"),
    "sensors.elongations": ("", "measured suspension elongations (m)"),
    "sensors.noise": ("", "white-noise std"),
    "sensors.seed": ("", "noise seed"),
    "sensors.acceleration_noise_density": ("0", "the accelerometers' noise floor: σ² adds d² f_s/2 "
                                               "([sensors](sensors.md))"),
    "sensors.elongation_noise_density": ("0", "the elongation sensors' noise floor"),
    "model.contact_mass": ("", "ε of the modified vehicle (cancels exactly)"),
    "model.discretization": ("the estimator's (`foh`; `tustin` for `dkf`, `zoh` for `jis`); the paper "
                             "scenarios `tustin`", "Eqs. 28–29; the first-order hold is the accurate one "
                                                   "against recordings (docs/measured-data.md)"),
    "estimator.method": ("", "the other `estimator.*` keys must be settings of this method (a key it does not "
                             "take is an error) and start from its defaults (the table below); the paper "
                             "scenarios use `akf` (docs/estimation.md, \"Defaults\")"),
}

#: Keys whose default the loader derives from other keys (the table shows the note's rule).
_DERIVED_DEFAULTS = {"run.substeps"}

BUILTIN_SCENARIOS = ("paper-sprung-mass", "paper-two-axle")


def builtin_scenarios() -> tuple[str, ...]:
    """Names of the scenarios shipped with vbitools."""
    return BUILTIN_SCENARIOS


@dataclass(frozen=True)
class Scenario:
    """A validated scenario: plain section dictionaries plus builders.

    Use :func:`load_scenario` to create one.  The sections are deep copies;
    the builders return the immutable model objects of the other modules.

    Attributes
    ----------
    name : str
        Scenario name.
    sections : dict
        ``{"bridge": {...}, "vehicle": {...}, "road": {...}, "run": {...},
        "sensors": {...}, "model": {...}, "estimator": {...}}`` with defaults
        filled in for the optional sections.
    source : str
        Where it came from (built-in name or file path).
    origin : tuple or None
        What :func:`load_scenario` read and applied (the data, overrides and
        options), from which :meth:`for_estimator` derives the scenario of
        another estimator; not compared.
    """

    name: str
    sections: dict[str, dict[str, Any]] = field(repr=False)
    source: str = ""
    #: What the scenario was loaded from (data, overrides, options), for :meth:`for_estimator`.
    origin: tuple | None = field(default=None, repr=False, compare=False)

    def __getitem__(self, section: str) -> dict[str, Any]:
        return self.sections[section]

    @property
    def method(self) -> str:
        """The scenario's estimator, ``estimator.method``."""
        return self.sections["estimator"]["method"]

    def for_estimator(self, method: str) -> Scenario:
        """The scenario as it applies to estimator ``method``.

        The scenario's own method returns it unchanged. Another method starts
        the ``[estimator]`` section afresh: the settings the scenario file
        wrote were chosen for its own method and are dropped; ``method``'s
        documented defaults (:attr:`vbitools.estimation.Estimator.scenario_defaults`)
        apply, with the ``--set estimator.KEY=VALUE`` overrides the scenario
        was loaded with on top. The discretisation becomes the one ``method``
        needs (the first of its :attr:`~vbitools.estimation.Estimator.discretizations`)
        unless ``model.discretization`` was given as an override or the
        scenario's is one ``method`` works with.

        Parameters
        ----------
        method : str
            Registered estimator name.

        Returns
        -------
        Scenario

        Raises
        ------
        ScenarioError
            Unknown method, or an ``estimator.KEY`` override that ``method``
            does not take, unless the scenario's own method takes it (or one
            of the ``compared`` estimators it was loaded with): it is meant
            for that one and left out.
        """
        if method == self.method:
            return self
        if self.origin is None:
            return load_scenario(self.to_dict(), estimator=method)
        data, source, overrides, required, compared = self.origin
        # an override meant for the scenario's own method (or another compared one) is not for this one
        return _load(copy.deepcopy(data), source, overrides, required, method, (*compared, self.method))

    def to_dict(self) -> dict[str, Any]:
        """The scenario as a TOML-like nested dict (a deep copy)."""
        return {"name": self.name, **copy.deepcopy(self.sections)}

    # --- builders -------------------------------------------------------------
    def bridge_model(self):
        """The :class:`vbitools.physics.bridge.BridgeModel` of the ``[bridge]`` section."""

        spec = dict(self.sections["bridge"])
        supports = spec.pop("supports", None)
        if supports is not None:
            try:
                spec["supports"] = tuple(Support(**dict(item)) for item in supports)
            except TypeError as error:
                raise ScenarioError(f"bridge.supports: {error}") from None
        if "damping_modes" in spec:
            spec["damping_modes"] = tuple(spec["damping_modes"])
        if "damage" in spec:
            zones = []
            for index, item in enumerate(spec["damage"]):
                keys = set(dict(item))
                if keys != set(_DAMAGE_NUMBERS):
                    unknown, missing = sorted(keys - set(_DAMAGE_NUMBERS)), sorted(set(_DAMAGE_NUMBERS) - keys)
                    what = "; ".join(part for part in (
                        f"unknown key(s) {', '.join(unknown)}" if unknown else "",
                        f"missing {', '.join(missing)}" if missing else "") if part)
                    raise ScenarioError(f"bridge.damage[{index}]: {what} (a zone is {{position = m, length = m, "
                                        f"stiffness_loss = fraction of EI}})")
                try:
                    zones.append(Damage(**dict(item)))
                except ValueError as error:
                    raise ScenarioError(f"bridge.damage[{index}]: {error}") from None
            spec["damage"] = tuple(zones)
        return _build("bridge", BridgeModel, spec)

    def vehicle_model(self):
        """The :class:`vbitools.physics.vehicles.VehicleModel` of the ``[vehicle]`` section."""

        spec = dict(self.sections["vehicle"])
        model = spec.pop("model", None)
        if model is None:
            raise ScenarioError(f"vehicle.model is missing ({', '.join(PRESETS)} or generic)")
        if model == "generic":
            return self.vehicle_description().assemble()
        params = {key: tuple(value) if isinstance(value, list) else value for key, value in spec.items()}
        try:
            return vehicle_from_preset(model, **params)
        except TypeError as error:
            raise ScenarioError(f"vehicle: {error}") from None

    def vehicle_description(self):
        """The :class:`vbitools.physics.vehicles.VehicleDescription` of the ``[vehicle]`` section.

        For ``model = "generic"`` (see :mod:`vbitools.physics.vehicles.description`
        for the keys; a mistake is a :class:`ScenarioError` naming the table
        index and key) and for the presets built from a description
        (:data:`vbitools.physics.vehicles.PRESET_DESCRIPTIONS`).
        """

        spec = self.sections["vehicle"]
        model = spec.get("model")
        if model in PRESET_DESCRIPTIONS:                      # presets built from a description
            params = {key: value for key, value in spec.items() if key != "model"}
            try:
                return PRESET_DESCRIPTIONS[model](**params)
            except TypeError as error:
                raise ScenarioError(f"vehicle: {error}") from None
        if model != "generic":
            raise ScenarioError(f"vehicle.model is {model!r}: a preset without a generic description "
                                f"(generic vehicles: model = \"generic\"; or {', '.join(PRESET_DESCRIPTIONS)})")
        try:
            return vehicle_description_from_mapping(spec)
        except ScenarioError:
            raise
        except ValueError as error:
            raise ScenarioError(str(error)) from None

    def road_profile(self):
        """The :class:`vbitools.physics.road.RoadProfile` of the ``[road]`` section."""

        try:
            return road_from_spec(self.sections["road"])
        except UnicodeDecodeError as error:
            raise ScenarioError(f"road.file {self.sections['road'].get('file')!r} is not UTF-8 text (invalid byte "
                                f"at offset {error.start}); save it as UTF-8") from None
        except ValueError as error:
            file = self.sections["road"].get("file")
            if file is None or str(file) in str(error):
                raise
            raise ScenarioError(f"road.file {file!r}: {str(error).splitlines()[0]}") from None

    def run_settings(self):
        """The :class:`vbitools.simulation.coupled.RunSettings` of the ``[run]`` section."""

        return _build("run", RunSettings, dict(self.sections["run"]))


#: The key that chooses the model of a section. An override that changes it drops
#: the section's other keys of the base scenario (see :func:`load_scenario`).
SELECTOR_KEYS = {"vehicle": "model", "road": "profile", "estimator": "method"}


def load_scenario(scenario: str | Path | Mapping, overrides: Iterable[str] = (), *,
                  required_sections: Iterable[str] = _REQUIRED_SECTIONS, estimator: str | None = None,
                  compared: Iterable[str] = ()) -> Scenario:
    """Load a built-in scenario, a TOML file or a mapping, apply overrides and validate.

    Parameters
    ----------
    scenario : str, Path or mapping
        A built-in name (see :data:`BUILTIN_SCENARIOS`), the path of a TOML
        file, or an already parsed mapping.
    overrides : iterable of str
        ``"SECTION.KEY=VALUE"`` strings; VALUE is a TOML value
        (``run.speed=10``, ``'sensors.accelerations=["body"]'``); a bare word
        that is not valid TOML is taken as a string (``vehicle.model=two-axle``).
        An override that changes ``vehicle.model`` or ``road.profile`` starts
        that section afresh: the base scenario's other keys of the section
        are dropped and the new preset's defaults apply, with the section's
        other overrides (in any order) on top.
    required_sections : iterable of str
        Sections the scenario must have; default ``bridge``, ``vehicle``,
        ``road`` and ``run``.  Estimating from a recording needs only
        ``("vehicle",)``: the bridge, road and run are not used.
    estimator : str, optional
        The estimator to run (the CLI's ``--estimator NAME``): as an override
        ``estimator.method=NAME`` after the others. A method other than the
        scenario file's starts ``[estimator]`` afresh from its documented
        defaults, and may change the discretisation (module notes,
        :meth:`Scenario.for_estimator`); the ``estimator.KEY`` overrides are
        checked against it.
    compared : iterable of str
        Estimators run on this scenario side by side (``vbitools compare``,
        a study's ``estimators``): an ``estimator.KEY`` override is applied
        to those of them that take it and is an error only if none does.

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        Unknown scenario; a file that is not UTF-8 TOML (binary, UTF-16);
        unknown section or key; wrong type, also of a list item; a
        negative seed; a missing required key.

    Notes
    -----
    Paths inside a scenario file (:data:`PATH_KEYS`, e.g. ``road.file``) are
    relative to the folder of that file; a UTF-8 byte-order mark is accepted.
    """
    if isinstance(scenario, Mapping):
        data, source = copy.deepcopy(dict(scenario)), "<mapping>"
    else:
        data, source = _read(scenario)
        if source not in BUILTIN_SCENARIOS:
            _resolve_paths(data, Path(source).parent)
    return _load(data, source, tuple(overrides), tuple(required_sections), estimator, tuple(compared))


def _load(data: dict, source: str, overrides: tuple[str, ...], required_sections: tuple[str, ...],
          estimator: str | None, compared: tuple[str, ...]) -> Scenario:
    """:func:`load_scenario` after reading: apply the overrides and the estimator, validate."""
    origin = (copy.deepcopy(data), source, overrides, required_sections, compared)
    base = copy.deepcopy(data)
    overridden: dict[str, set[str]] = {}
    for override in overrides + ((f"estimator.method={estimator}",) if estimator is not None else ()):
        section, key, value = parse_override(override)
        if section is None:
            data[key] = value
        else:
            target = data.setdefault(section, {})
            if not isinstance(target, dict):
                raise ScenarioError(f"{section} is not a section")
            target[key] = value
            overridden.setdefault(section, set()).add(key)
    # Switching the vehicle preset or the road profile starts that section afresh: the base
    # scenario's other keys describe the old model (a sprung mass's body_mass must not
    # silently become a truck's), so only the keys given as overrides are kept.
    # The same holds for the estimator: the file's settings were chosen for its own method.
    switched: set[str] = set()
    for section, selector in SELECTOR_KEYS.items():
        old = base.get(section, {})
        new = data.get(section, {})
        if (isinstance(old, dict) and isinstance(new, dict) and selector in overridden.get(section, ())
                and old.get(selector, _DEFAULTS.get(section, {}).get(selector)) != new.get(selector)):
            data[section] = {key: new[key] for key in new if key in overridden[section]}
            switched.add(section)
    _choose_discretization(data, switched="estimator" in switched,
                           given="discretization" in overridden.get("model", ()))
    _choose_substeps(data)
    try:
        scenario = _validate(data, source, required_sections, overridden=overridden.get("estimator", set()),
                             compared=compared)
    except ScenarioError as error:
        if source in BUILTIN_SCENARIOS or source == "<mapping>":
            raise
        raise ScenarioError(f"scenario {source!r}: {error}") from None
    object.__setattr__(scenario, "origin", origin)
    return scenario


def _choose_discretization(data: dict, *, switched: bool, given: bool) -> None:
    """Set ``model.discretization`` to the one the estimator needs where the scenario leaves it open.

    Not given: the estimator's first discretisation. Written in the file for another method (the
    estimator was switched) and not one this estimator works with: its first, too. Given with
    ``--set``: kept, whatever the estimator.
    """

    section = data.get("estimator", {})
    model = data.get("model", {})
    if not isinstance(section, dict) or not isinstance(model, dict):
        return   # _validate names the mistake
    method = section.get("method", _DEFAULTS["estimator"]["method"])
    if not isinstance(method, str) or method not in ESTIMATORS:
        return
    needed = ESTIMATORS[method].discretizations
    if "discretization" not in model:
        data["model"] = {**model, "discretization": needed[0]}
    elif switched and not given and model["discretization"] not in needed:
        data["model"] = {**model, "discretization": needed[0]}


def _choose_substeps(data: dict) -> None:
    """Set ``run.substeps`` where the scenario leaves it open: ``ceil(time_step / INTEGRATION_STEP)``.

    A scenario stands for a recording unless it says otherwise (the paper scenarios write
    ``substeps = 1``), so its crossing is integrated at :data:`INTEGRATION_STEP` or finer and
    sampled at ``run.time_step``. A missing or malformed time step is left for :func:`_validate`
    and :class:`~vbitools.simulation.coupled.RunSettings` to name.
    """
    run = data.get("run")
    if not isinstance(run, dict) or "substeps" in run:
        return
    step = run.get("time_step")
    if isinstance(step, bool) or not isinstance(step, (int, float)) or not math.isfinite(step) or step <= 0:
        return
    data["run"] = {**run, "substeps": max(1, math.ceil(step / INTEGRATION_STEP - 1e-9))}


def parse_override(text: str) -> tuple[str | None, str, Any]:
    """Split ``"SECTION.KEY=VALUE"`` into its parts, parsing VALUE as TOML.

    Parameters
    ----------
    text : str
        The override, e.g. ``"run.speed=10"`` or ``'sensors.accelerations=["body"]'``.

    Returns
    -------
    tuple
        ``(section, key, value)``; section is None for a top-level key such
        as ``name``.
    """
    if "=" not in text:
        raise ScenarioError(f"--set expects SECTION.KEY=VALUE, got {text!r}")
    target, raw = text.split("=", 1)
    target, raw = target.strip(), raw.strip()
    if "." in target:
        section, key = target.split(".", 1)
    else:
        section, key = None, target
    if not key or (section is not None and not section):
        raise ScenarioError(f"--set expects SECTION.KEY=VALUE, got {text!r}")
    try:
        value = tomllib.loads(f"value = {raw}")["value"]
    except tomllib.TOMLDecodeError:
        if raw and all(ch.isalnum() or ch in "-_./" for ch in raw):
            value = raw
        else:
            raise ScenarioError(f"--set {target}: {raw!r} is not a TOML value") from None
    return section, key, value


# --- private helpers ---------------------------------------------------------------
def _read(scenario: str | Path) -> tuple[dict, str]:
    name = str(scenario)
    if name in BUILTIN_SCENARIOS:
        text = resources.files("vbitools.scenarios").joinpath(f"{name}.toml").read_text(encoding="utf-8")
        source = name
    else:
        path = Path(name)
        if path.is_dir():
            raise ScenarioError(f"scenario {name!r} is a folder, not a TOML file")
        if not path.is_file():
            raise ScenarioError(
                f"scenario {name!r} is neither a built-in scenario ({', '.join(BUILTIN_SCENARIOS)}) nor a file"
            )
        try:
            raw = path.read_bytes()
        except OSError as error:
            raise ScenarioError(f"scenario {name!r} cannot be read: {error.strerror or error}") from None
        text = _decode(raw, name)
        source = str(path)
    try:
        return tomllib.loads(text), source
    except tomllib.TOMLDecodeError as error:
        raise ScenarioError(f"{source}: invalid TOML: {error}") from None


def _decode(raw: bytes, name: str) -> str:
    """The text of a scenario file: UTF-8, with or without a byte-order mark."""
    if raw.startswith((b"\xff\xfe", b"\xfe\xff")):
        raise ScenarioError(f"scenario {name!r} is UTF-16 encoded; save it as UTF-8")
    if not raw.strip():
        raise ScenarioError(f"scenario {name!r} is empty")
    if b"\x00" in raw:
        raise ScenarioError(f"scenario {name!r} is a binary file (it holds NUL bytes), not a TOML text file")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as error:
        raise ScenarioError(f"scenario {name!r} is not UTF-8 text (invalid byte {raw[error.start]:#04x} at "
                            f"offset {error.start}); save it as UTF-8") from None


def _resolve_paths(data: dict, folder: Path) -> None:
    """Make the relative paths of :data:`PATH_KEYS` relative to ``folder`` (the scenario file's)."""
    for section, key in PATH_KEYS:
        table = data.get(section)
        if isinstance(table, dict) and isinstance(table.get(key), str):
            path = Path(table[key]).expanduser()
            if not path.is_absolute():
                table[key] = str(folder / path)


def _check_list(section: str, key: str, value: list) -> None:
    """Item types (tables, names) and length of a list-valued key."""
    if (section, key) not in _LIST_ITEMS:
        return
    types, what, length = _LIST_ITEMS[(section, key)]
    if length is not None and len(value) != length:
        raise ScenarioError(f"{section}.{key} must be a list of {length} items (each {what}), "
                            f"got {len(value)}: {value!r}")
    for index, item in enumerate(value):
        if types is not None and (isinstance(item, bool) or not isinstance(item, types)):
            raise ScenarioError(f"{section}.{key}[{index}] must be {what}, got {item!r}")


def _validate(data: dict, source: str, required_sections: tuple[str, ...] = _REQUIRED_SECTIONS, *,
              overridden: set[str] = frozenset(), compared: tuple[str, ...] = ()) -> Scenario:
    for key, value in data.items():
        if key in _SCHEMA:
            if not isinstance(value, dict):
                raise ScenarioError(f"[{key}] must be a table")
            continue
        if key not in _TOP_LEVEL:
            known = ", ".join(list(_TOP_LEVEL) + [f"[{s}]" for s in _SCHEMA])
            raise ScenarioError(f"unknown key {key!r} in scenario (known: {known})")
        if not isinstance(value, _TOP_LEVEL[key]):
            raise ScenarioError(f"{key} must be a string, got {value!r}")
    for section in required_sections:
        if section not in data:
            raise ScenarioError(f"scenario has no [{section}] section")
    sections: dict[str, dict[str, Any]] = {}
    for section, schema in _SCHEMA.items():
        values = {**_DEFAULTS.get(section, {}), **data.get(section, {})}
        if schema is not None:
            for key, value in values.items():
                if key not in schema:
                    raise ScenarioError(
                        f"unknown key {section}.{key} (known: {', '.join(sorted(schema))})"
                    )
                types, unit = schema[key]
                if isinstance(value, bool) or not isinstance(value, types):
                    expected = " or ".join(t.__name__ for t in types)
                    raise ScenarioError(
                        f"{section}.{key} must be {expected} ({unit}), got {value!r}".replace(" ()", "")
                    )
                if isinstance(value, float) and not math.isfinite(value):
                    raise ScenarioError(f"{section}.{key} must be finite, got {value!r} {unit}".rstrip())
        for key, value in values.items():
            if isinstance(value, list):
                _check_list(section, key, value)
            elif key == "seed" and isinstance(value, int) and not isinstance(value, bool) and value < 0:
                raise ScenarioError(f"{section}.seed must be a non-negative integer, got {value}")
        if section == "estimator":
            values = _check_estimator(data.get(section, {}), overridden=overridden, compared=compared)
        _check_numbers_inside(section, values)
        sections[section] = copy.deepcopy(values)
    name = data.get("name", Path(source).stem if source not in BUILTIN_SCENARIOS else source)
    return Scenario(name=name, sections=sections, source=source)


def _check_estimator(given: dict, *, overridden: set[str] = frozenset(), compared: tuple[str, ...] = ()) -> dict:
    """The [estimator] section: a registered method, its documented defaults and only the settings it takes.

    ``overridden`` are the keys given with ``--set``; one the method does not take is dropped when
    another of the ``compared`` estimators takes it (it is meant for that one).
    """

    method = given.get("method", _DEFAULTS["estimator"]["method"])
    if not isinstance(method, str) or method not in estimator_names():
        raise ScenarioError(f"estimator.method must be one of {', '.join(estimator_names())}, got {method!r}")
    estimator = get_estimator(method)
    accepted = estimator.settings
    others = [get_estimator(name) for name in compared if name in estimator_names() and name != method]
    settings = dict(estimator.scenario_defaults)
    for key, value in given.items():
        if key == "method":
            continue
        if key not in accepted and key in overridden and compared:
            if any(key in other.settings for other in others):
                continue   # a setting of another compared estimator, meant for that one
            takers = ", ".join(repr(name) for name in compared)
            raise ScenarioError(f"estimator.{key} is not a setting of any estimator compared ({takers})")
        settings[key] = value
    for key, value in settings.items():
        if isinstance(value, float) and not math.isfinite(value):
            raise ScenarioError(f"estimator.{key} must be finite, got {value!r}")
    try:
        checked = check_settings(method, settings, fill_defaults=False)
    except ValueError as error:
        raise ScenarioError(str(error)) from None
    return {"method": method, **checked}


# Keys whose value is a number or a (nested) list of numbers although the schema only says "list"
# (or has no schema: every [vehicle] key but ``model`` is a number or a list of numbers).
_NUMERIC_LISTS = {("road", "wavenumber_band"): "cycle/m", ("bridge", "damping_modes"): "1-based mode numbers",
                  ("sensors", "acceleration_noise_density"): "(m/s^2)/sqrt(Hz)",
                  ("sensors", "elongation_noise_density"): "m/sqrt(Hz)"}
_SUPPORT_NUMBERS = {"position": "m", "stiffness": "N/m"}
_DAMAGE_NUMBERS = {"position": "m", "length": "m", "stiffness_loss": "fraction of EI"}
_VEHICLE_UNITS = {"body_mass": "kg", "pitch_inertia": "kg m^2", "axle_masses": "kg", "suspension_stiffness": "N/m",
                  "suspension_damping": "N s/m", "tyre_stiffness": "N/m", "tyre_damping": "N s/m",
                  "axle_distances": "m", "force": "N"}


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _check_number_tree(name: str, value, unit: str) -> None:
    """Raise if ``value`` is not a finite number or a (nested) list of finite numbers."""
    if isinstance(value, list):
        for index, item in enumerate(value):
            _check_number_tree(f"{name}[{index}]", item, unit)
        return
    if not _is_number(value):
        raise ScenarioError(f"{name} must be a number ({unit}), got {value!r}".replace(" ()", ""))
    if isinstance(value, float) and not math.isfinite(value):
        raise ScenarioError(f"{name} must be finite, got {value!r} {unit}".rstrip())


def _check_numbers_inside(section: str, values: dict) -> None:
    """Strings (or booleans) where numbers belong are an error in every section alike.

    The schema checks the top-level type; this checks the numbers inside lists and tables
    and the [vehicle] parameters, which the builders would otherwise convert silently
    (``"4480"`` -> 4480.0, ``true`` -> 1.0).
    """
    if section == "vehicle" and values.get("model") == "generic":
        return  # the generic description checks every table key itself (vbitools.physics.vehicles.description)
    for key, value in values.items():
        name = f"{section}.{key}"
        if section == "vehicle" and key != "model":
            _check_number_tree(name, value, _VEHICLE_UNITS.get(key, ""))
        elif (section, key) in _NUMERIC_LISTS:
            _check_number_tree(name, value, _NUMERIC_LISTS[section, key])
        elif section == "estimator" and isinstance(value, list):
            _check_number_tree(name, value, "covariance entries")
        elif (section, key) in (("bridge", "supports"), ("bridge", "damage")) and isinstance(value, list):
            numbers = _SUPPORT_NUMBERS if key == "supports" else _DAMAGE_NUMBERS
            for index, item in enumerate(value):
                if isinstance(item, dict):
                    for field_name, unit in numbers.items():
                        if field_name in item:
                            _check_number_tree(f"{name}[{index}].{field_name}", item[field_name], unit)


def _build(section: str, cls, spec: dict):
    import dataclasses

    required = [item.name for item in dataclasses.fields(cls) if item.init
                and item.default is dataclasses.MISSING and item.default_factory is dataclasses.MISSING]
    missing = [name for name in required if name not in spec]
    if missing:
        raise ScenarioError(f"{', '.join(f'{section}.{name}' for name in missing)} "
                            f"{'is' if len(missing) == 1 else 'are'} missing (required in [{section}])")
    try:
        return cls(**spec)
    except TypeError as error:
        raise ScenarioError(f"[{section}]: {error}") from None


def scenario_table() -> str:
    """The keys of a scenario file as a Markdown table (docs/scenarios.md), generated from the schema.

    The type and unit of a key come from the loader's schema, its default from
    the loader's defaults or the field of the dataclass the section builds
    (``[bridge]``: :class:`~vbitools.physics.bridge.BridgeModel`, ``[run]``:
    :class:`~vbitools.simulation.coupled.RunSettings`; "required" for a field
    without one), otherwise from ``_KEY_NOTES``, which holds the meaning.
    The presets of ``vehicle.model`` and the estimators of
    ``estimator.method`` are those registered.

    Returns
    -------
    str
        The table (Markdown, no trailing newline).

    Raises
    ------
    ValueError
        A key of the schema without a note, or a note for no key.
    """
    import dataclasses


    fields = {section: {item.name: item for item in dataclasses.fields(cls) if item.init}
              for section, cls in (("bridge", BridgeModel), ("run", RunSettings))}
    choices = {"vehicle.model": " | ".join(f"`{name}`" for name in (*PRESETS, "generic")),
               "vehicle.*": "preset parameters",
               "estimator.method": "a registered estimator: " + " | ".join(f"`{name}`" for name in estimator_names())}
    keys = [(key, _TOP_LEVEL[key], "") for key in _TOP_LEVEL]
    for section, schema in _SCHEMA.items():
        if schema is None:
            keys += [(key, None, "") for key in _KEY_NOTES if key.partition(".")[0] == section]
        else:
            keys += [(f"{section}.{key}", types, unit) for key, (types, unit) in schema.items()]
    unknown = set(_KEY_NOTES) - {key for key, _, _ in keys}
    missing = [key for key, _, _ in keys if key not in _KEY_NOTES]
    if unknown or missing:
        raise RuntimeError(f"scenario keys without a note: {', '.join(missing) or 'none'}; notes for no key: "
                         f"{', '.join(sorted(unknown)) or 'none'}")
    lines = ["| Section.key | Type / unit | Default | Meaning |", "|---|---|---|---|"]
    for key, types, unit in keys:
        section, _, name = key.rpartition(".")
        default, meaning = _KEY_NOTES[key]
        field_ = fields.get(section, {}).get(name)
        if name in _DEFAULTS.get(section, {}):
            default = _table_value(_DEFAULTS[section][name])
        elif key in _DERIVED_DEFAULTS:
            pass                                      # set by the loader from other keys: the note says how
        elif field_ is not None and field_.default is dataclasses.MISSING:
            default = "required"
        elif field_ is not None and field_.default is not None:
            default = _table_value(field_.default)
        kind = choices.get(key) or ", ".join(part for part in (_type_text(types), unit) if part)
        cells = [f"`{key}`", kind, default, meaning]
        lines.append("| " + " | ".join(" ".join(cell.split()).replace("|", "\\|") for cell in cells) + " |")
    return "\n".join(lines)


def _type_text(types: tuple[type, ...]) -> str:
    names = {int: "integer", float: "number", str: "string", list: "list", dict: "table"}
    kinds = list(dict.fromkeys(names.get(kind, kind.__name__) for kind in types))
    if "integer" in kinds and "number" in kinds:
        kinds.remove("integer")                       # an integer is a number
    return " or ".join(kinds)


def _table_value(value: Any) -> str:
    """A default as a scenario file writes it: ``0.02``, ``[1, 2]``, ``"gplfm-smoother"`` (in backticks)."""
    if isinstance(value, str):
        return f'`"{value}"`'
    if isinstance(value, (tuple, list)):
        return "`[" + ", ".join(_table_value(item).strip("`") for item in value) + "]`"
    if isinstance(value, float):
        return f"`{value:g}`"
    return f"`{value}`"
