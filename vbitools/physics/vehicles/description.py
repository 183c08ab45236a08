"""A generic vehicle read from a scenario's ``[vehicle]`` table (``model = "generic"``).

The arrays of tables mirror the components of :mod:`vbitools.physics.vehicles`
(:class:`~vbitools.physics.vehicles.Body`, :class:`~vbitools.physics.vehicles.Axle`,
:class:`~vbitools.physics.vehicles.Suspension`, :class:`~vbitools.physics.vehicles.Tyre`,
:class:`~vbitools.physics.vehicles.Hinge`):

.. code-block:: toml

    [vehicle]
    model = "generic"
    name = "tractor-semitrailer"
    [[vehicle.bodies]]
    name = "tractor"          # heave DOF "tractor", pitch DOF "tractor_pitch"
    mass = 3200.0             # kg
    pitch_inertia = 4000.0    # kg m^2 (omit for a body without pitch)
    position = 0.0            # m, centre of gravity, forward +
    [[vehicle.axles]]
    name = "axle0"
    mass = 550.0              # kg
    [[vehicle.suspensions]]
    body = "tractor"
    axle = "axle0"
    lever_arm = 1.0           # m in front of the body's centre of gravity
    stiffness = 6e6           # N/m
    damping = 20e3            # N s/m
    [[vehicle.tyres]]
    on = "axle0"
    stiffness = 1.75e6        # N/m
    damping = 5e3             # N s/m
    position = 1.0            # m (default: the axle's suspension point)
    [[vehicle.hinges]]
    bodies = ["tractor", "trailer"]
    position = -4.0           # m, the joint in the common frame

Every mistake is a one-line :class:`ValueError` that names the table index
and the key, for example
``vehicle.suspensions[2].axle: no axle named "axle3"; axles are axle0, axle1, axle2``.
"""

from __future__ import annotations

import re
from collections.abc import Mapping

import numpy as np
import scipy.linalg

from vbitools._validation import check_plausible
from vbitools.errors import ScenarioError
from vbitools.physics.vehicles import PLAUSIBLE_RANGES, Axle, Body, Hinge, Suspension, Tyre, VehicleDescription

__all__ = [
    "GENERIC_VEHICLE_KEYS",
    "COMPONENT_KEYS",
    "vehicle_description_from_mapping",
]

#: Keys of a ``[vehicle]`` table with ``model = "generic"`` -> meaning.
GENERIC_VEHICLE_KEYS = {
    "model": '"generic"',
    "name": "model name",
    "bodies": "[[vehicle.bodies]] tables",
    "axles": "[[vehicle.axles]] tables",
    "suspensions": "[[vehicle.suspensions]] tables",
    "tyres": "[[vehicle.tyres]] tables",
    "hinges": "[[vehicle.hinges]] tables",
    "gravity": "m/s^2",
}

#: Keys of each array of tables -> (kind, unit, required).  Kinds: "name", "positive",
#: "nonnegative", "finite", "pair" (two names).
COMPONENT_KEYS: dict[str, dict[str, tuple[str, str, bool]]] = {
    "bodies": {"name": ("name", "", True), "mass": ("positive", "kg", True),
               "pitch_inertia": ("positive", "kg m^2", False), "position": ("finite", "m", False)},
    "axles": {"name": ("name", "", True), "mass": ("positive", "kg", True)},
    "suspensions": {"body": ("name", "", True), "axle": ("name", "", True), "lever_arm": ("finite", "m", True),
                    "stiffness": ("nonnegative", "N/m", True), "damping": ("nonnegative", "N s/m", True)},
    "tyres": {"on": ("name", "", True), "stiffness": ("positive", "N/m", True),
              "damping": ("nonnegative", "N s/m", True), "position": ("finite", "m", False)},
    "hinges": {"bodies": ("pair", "", True), "position": ("finite", "m", True)},
}

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def vehicle_description_from_mapping(section: Mapping) -> VehicleDescription:
    """Read a ``[vehicle]`` table with ``model = "generic"`` into a :class:`VehicleDescription`.

    Parameters
    ----------
    section : mapping
        The parsed table: ``model``, optional ``name`` and ``gravity``
        (m/s^2), and the arrays of tables ``bodies``, ``axles``,
        ``suspensions``, ``tyres``, ``hinges`` with the keys of
        :data:`COMPONENT_KEYS` (units there and in docs/scenarios.md).  A
        tyre's ``position`` defaults to the point of its axle's suspension
        (or to the centre of gravity of the body it is under).

    Returns
    -------
    VehicleDescription

    Raises
    ------
    ValueError
        One line naming the table index and key: unknown or missing keys,
        wrong types or signs, references to unknown bodies or axles,
        duplicate names, an axle without a tyre (or with two), degenerate
        or looping hinges, or a vehicle that does not stand on its tyres.
    """
    section = dict(section)
    for key in section:
        if key not in GENERIC_VEHICLE_KEYS:
            raise ScenarioError(f'vehicle.{key}: unknown key for model = "generic"; known keys are '
                                f"{', '.join(GENERIC_VEHICLE_KEYS)}")
    tables = {kind: _tables(section, kind) for kind in COMPONENT_KEYS}
    if not tables["bodies"]:
        raise ScenarioError("vehicle.bodies: missing; a generic vehicle needs at least one [[vehicle.bodies]] table")
    if not tables["tyres"]:
        raise ScenarioError("vehicle.tyres: missing; a generic vehicle needs at least one [[vehicle.tyres]] table")
    name = section.get("name", "generic")
    if not isinstance(name, str) or not name.strip():
        raise ScenarioError(f"vehicle.name: must be a non-empty string, got {name!r}")
    gravity = section.get("gravity", 9.81)
    if isinstance(gravity, bool) or not isinstance(gravity, (int, float)) or not np.isfinite(gravity) or gravity < 0:
        raise ScenarioError(f"vehicle.gravity: must be a non-negative number (m/s^2), got {gravity!r}")

    # Names: bodies and axles share one namespace (they name DOFs).
    seen: dict[str, str] = {}
    for kind in ("bodies", "axles"):
        for index, table in enumerate(tables[kind]):
            label = f"vehicle.{kind}[{index}].name"
            if table["name"] in seen:
                raise ScenarioError(f'{label}: duplicate name "{table["name"]}" (also {seen[table["name"]]})')
            seen[table["name"]] = label
    body_names = [table["name"] for table in tables["bodies"]]
    axle_names = [table["name"] for table in tables["axles"]]
    bodies = {table["name"]: table for table in tables["bodies"]}

    def known(what: str, names: list[str]) -> str:
        return f"{what} are {', '.join(names)}" if names else f"there are no {what}"

    suspensions_of: dict[str, list[dict]] = {axle: [] for axle in axle_names}
    for index, table in enumerate(tables["suspensions"]):
        if table["body"] not in bodies:
            raise ScenarioError(f'vehicle.suspensions[{index}].body: no body named "{table["body"]}"; '
                                f"{known('bodies', body_names)}")
        if table["axle"] not in suspensions_of:
            raise ScenarioError(f'vehicle.suspensions[{index}].axle: no axle named "{table["axle"]}"; '
                                f"{known('axles', axle_names)}")
        suspensions_of[table["axle"]].append(table)
    tyre_of: dict[str, int] = {}
    tyres = []
    for index, table in enumerate(tables["tyres"]):
        on = table["on"]
        if on not in suspensions_of and on not in bodies:
            raise ScenarioError(f'vehicle.tyres[{index}].on: no axle or body named "{on}"; '
                                f"{known('axles', axle_names)}; {known('bodies', body_names)}")
        if on in tyre_of:
            raise ScenarioError(f'vehicle.tyres[{index}].on: axle "{on}" already has a tyre (vehicle.tyres[{tyre_of[on]}]); '
                                f"an axle carries exactly one tyre (put twin tyres into one stiffness)")
        position = table.get("position")
        if position is None:
            if on in bodies:
                position = bodies[on].get("position", 0.0)
            elif len(suspensions_of[on]) == 1:
                carrier = suspensions_of[on][0]
                position = bodies[carrier["body"]].get("position", 0.0) + carrier["lever_arm"]
            else:
                raise ScenarioError(f"vehicle.tyres[{index}].position: missing; axle \"{on}\" has "
                                    f"{len(suspensions_of[on])} suspensions, so give the contact point's "
                                    f"longitudinal position, m")
        if on in suspensions_of:
            tyre_of[on] = index
        tyres.append(Tyre(on, table["stiffness"], table["damping"], position=position))
    for index, axle in enumerate(axle_names):
        if axle not in tyre_of:
            raise ScenarioError(f'vehicle.axles[{index}].name: axle "{axle}" has no tyre; add a [[vehicle.tyres]] '
                                f'table with on = "{axle}"')
    hinges = []
    for index, table in enumerate(tables["hinges"]):
        pair = table["bodies"]
        for body in pair:
            if body not in bodies:
                raise ScenarioError(f'vehicle.hinges[{index}].bodies: no body named "{body}"; '
                                    f"{known('bodies', body_names)}")
        if pair[0] == pair[1]:
            raise ScenarioError(f'vehicle.hinges[{index}].bodies: a hinge joins two different bodies, got "{pair[0]}" '
                                f"twice")
        hinges.append(Hinge(tuple(pair), table["position"]))

    description = VehicleDescription(
        name=name,
        bodies=tuple(Body(t["name"], t["mass"], t.get("pitch_inertia"), t.get("position", 0.0))
                     for t in tables["bodies"]),
        axles=tuple(Axle(t["name"], t["mass"]) for t in tables["axles"]),
        suspensions=tuple(Suspension(t["body"], t["axle"], t["lever_arm"], t["stiffness"], t["damping"])
                          for t in tables["suspensions"]),
        tyres=tuple(tyres), hinges=tuple(hinges), gravity=float(gravity))
    try:
        layout = description.layout()
    except ValueError as error:
        raise ScenarioError(_hinge_label(str(error))) from None
    _check_standing(description, layout)
    return description


# --- private helpers ---------------------------------------------------------------
def _tables(section: dict, kind: str) -> list[dict]:
    value = section.get(kind, [])
    if not isinstance(value, list) or not all(isinstance(item, Mapping) for item in value):
        raise ScenarioError(f"vehicle.{kind}: must be an array of tables ([[vehicle.{kind}]]), got {value!r}")
    schema = COMPONENT_KEYS[kind]
    checked = []
    for index, table in enumerate(value):
        label = f"vehicle.{kind}[{index}]"
        for key in table:
            if key not in schema:
                raise ScenarioError(f"{label}.{key}: unknown key; known keys are {', '.join(schema)}")
        entry = {}
        for key, (check, unit, required) in schema.items():
            if key not in table:
                if required:
                    what = f" ({unit})" if unit else ""
                    raise ScenarioError(f"{label}.{key}: missing{what}")
                continue
            entry[key] = _checked(f"{label}.{key}", table[key], check, unit)
        checked.append(entry)
    return checked


def _checked(label: str, value, check: str, unit: str):
    if check == "name":
        if not isinstance(value, str) or not _NAME.match(value):
            raise ScenarioError(f"{label}: must be a name of letters, digits and _ (not starting with a digit), "
                                f"got {value!r}")
        return value
    if check == "pair":
        if (not isinstance(value, list) or len(value) != 2
                or not all(isinstance(item, str) for item in value)):
            raise ScenarioError(f"{label}: must be a list of two body names, got {value!r}")
        return list(value)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(f"{label}: must be a number ({unit}), got {value!r}")
    number = float(value)
    if not np.isfinite(number):
        raise ScenarioError(f"{label}: must be finite, got {value!r} {unit}")
    if check == "positive" and number <= 0:
        raise ScenarioError(f"{label}: must be positive, got {value!r} {unit}")
    if check == "nonnegative" and number < 0:
        raise ScenarioError(f"{label}: must be non-negative, got {value!r} {unit}")
    if unit in PLAUSIBLE_RANGES:
        low, high = PLAUSIBLE_RANGES[unit]
        check_plausible(label, number, low, high, unit)
    return number


def _hinge_label(message: str) -> str:
    match = re.match(r"^(?:hinges form a closed loop \(hinge(\d+)|hinge(\d+) )", message)
    if match:
        index = match.group(1) or match.group(2)
        key = "position" if "zero lever arms" in message else "bodies"
        return f"vehicle.hinges[{index}].{key}: {message}"
    return f"vehicle: {message}"


def _check_standing(description: VehicleDescription, layout) -> None:
    """Name the body that a rigid-ground zero-frequency mode moves (the vehicle would not stand)."""
    matrices = layout.matrices(lambda symbol, value, text: value)
    M = np.array(matrices["mass_matrix"], dtype=float)
    W_v = np.array(matrices["contact_matrix"], dtype=float)
    K = np.array(matrices["stiffness_matrix"], dtype=float) + (W_v * np.array(matrices["tyre_stiffness"],
                                                                                dtype=float)) @ W_v.T
    omega_squared, shapes = scipy.linalg.eigh(K, M)
    if omega_squared[0] > 1e-10 * omega_squared[-1]:
        return
    T = np.array(matrices["constraint_matrix"], dtype=float)
    motion = T @ shapes[:, 0]
    energy = {}
    names = layout.full_names
    for index, body in enumerate(description.bodies):
        share = body.mass * motion[names.index(body.name)] ** 2
        if body.pitch_inertia is not None:
            pitch = "pitch" if len(description.bodies) == 1 else f"{body.name}_pitch"
            share += body.pitch_inertia * motion[names.index(pitch)] ** 2
        energy[index] = share
    index = max(energy, key=energy.get)
    body = description.bodies[index]
    support = "two points at different positions" if body.pitch_inertia is not None else "one point"
    raise ScenarioError(f'vehicle.bodies[{index}]: body "{body.name}" does not stand on its tyres (a rigid-ground '
                        f"motion of zero frequency strains no spring); support it by suspensions, tyres or hinges at "
                        f"{support} at least")
