"""Vehicle components: rigid bodies, axles, suspensions, tyres and hinges.

Each component is a validated frozen dataclass in SI units; :mod:`vbitools.physics.vehicles.assembly`
turns a set of them into a :class:`~vbitools.physics.vehicles.model.VehicleModel`.  The sign
conventions are those of :mod:`vbitools.physics.vehicles`.
"""

from __future__ import annotations


from dataclasses import dataclass

from vbitools._validation import check_finite, check_nonnegative, check_plausible, check_positive
from vbitools.errors import ParameterError

# ---------------------------------------------------------------------------
# Components
# ---------------------------------------------------------------------------


#: Plausible ranges of vehicle parameters by unit, from a laboratory model to
#: a 1000 t vehicle: a value outside is refused as a likely unit mistake.
PLAUSIBLE_RANGES = {
    "kg": (1e-3, 1e6),          # masses
    "kg m^2": (1e-6, 1e8),      # pitch inertias
    "N/m": (None, 1e10),        # stiffnesses
    "N s/m": (None, 1e8),       # damping coefficients
    "m": (-100.0, 100.0),       # positions, lever arms and distances in the vehicle frame
}


def _plausible(name: str, value, unit: str):
    """``value`` unchanged if it lies in :data:`PLAUSIBLE_RANGES` of ``unit``; else a ParameterError naming it."""
    low, high = PLAUSIBLE_RANGES[unit]
    return check_plausible(name, value, low, high, unit)


def _check_name(field: str, value) -> str:
    if not isinstance(value, str) or not value.strip():
        raise ParameterError(f"{field} must be a non-empty string, got {value!r}")
    return value


@dataclass(frozen=True)
class Body:
    """A rigid body with a heave DOF and, if ``pitch_inertia`` is given, a pitch DOF.

    Parameters
    ----------
    name : str
        Name of the heave DOF (e.g. ``"body"``).
    mass : float
        Body mass, kg (> 0).
    pitch_inertia : float or None
        Pitch moment of inertia about the centre of gravity, kg m^2 (> 0);
        ``None`` gives a heave-only body.
    position : float
        Longitudinal position of the centre of gravity in the vehicle frame
        (forward positive), m.  Only needed when several bodies or tyres
        directly under a body are used; default 0.
    """

    name: str
    mass: float
    pitch_inertia: float | None = None
    position: float = 0.0

    def __post_init__(self) -> None:
        _check_name("Body.name", self.name)
        object.__setattr__(self, "mass", _plausible(
            f"Body {self.name!r} mass", check_positive(f"Body {self.name!r} mass", self.mass, "kg"), "kg"))
        if self.pitch_inertia is not None:
            object.__setattr__(self, "pitch_inertia", _plausible(f"Body {self.name!r} pitch_inertia", check_positive(
                f"Body {self.name!r} pitch_inertia", self.pitch_inertia, "kg m^2"), "kg m^2"))
        object.__setattr__(self, "position", _plausible(
            f"Body {self.name!r} position", check_finite(f"Body {self.name!r} position", self.position, "m"), "m"))


@dataclass(frozen=True)
class Axle:
    """An axle (wheel set): a point mass with a heave DOF named ``name``.

    Parameters
    ----------
    name : str
        Name of the axle DOF (e.g. ``"axle0"``).
    mass : float
        Unsprung mass, kg (> 0).
    """

    name: str
    mass: float

    def __post_init__(self) -> None:
        _check_name("Axle.name", self.name)
        object.__setattr__(self, "mass", _plausible(
            f"Axle {self.name!r} mass", check_positive(f"Axle {self.name!r} mass", self.mass, "kg"), "kg"))


@dataclass(frozen=True)
class Suspension:
    """A linear spring and a viscous dashpot in parallel between a body point and an axle.

    The elongation (positive when extended) is

    .. math:: e = (z_b + a\\,\\theta_b) - z_a

    with ``z_b``, ``theta_b`` the heave and pitch of the body, ``a`` the
    lever arm and ``z_a`` the axle displacement.

    Parameters
    ----------
    body : str
        Name of the :class:`Body`.
    axle : str
        Name of the :class:`Axle`.
    lever_arm : float
        Distance of the body point IN FRONT of the body's centre of gravity,
        m (negative behind it).
    stiffness : float
        Spring stiffness, N/m (>= 0).
    damping : float
        Dashpot coefficient, N s/m (>= 0).
    """

    body: str
    axle: str
    lever_arm: float
    stiffness: float
    damping: float

    def __post_init__(self) -> None:
        _check_name("Suspension.body", self.body)
        _check_name("Suspension.axle", self.axle)
        label = f"Suspension {self.body!r}-{self.axle!r}"
        object.__setattr__(self, "lever_arm", _plausible(
            f"{label} lever_arm", check_finite(f"{label} lever_arm", self.lever_arm, "m"), "m"))
        object.__setattr__(self, "stiffness", _plausible(
            f"{label} stiffness", check_nonnegative(f"{label} stiffness", self.stiffness, "N/m"), "N/m"))
        object.__setattr__(self, "damping", _plausible(
            f"{label} damping", check_nonnegative(f"{label} damping", self.damping, "N s/m"), "N s/m"))


@dataclass(frozen=True)
class Tyre:
    """A linear spring and dashpot in parallel between a wheel and its contact point.

    A tyre sits either under an axle (``on`` names an :class:`Axle`) or
    directly under a body point (``on`` names a :class:`Body`; the sprung
    mass of the paper, §4.1).  In the second case the spring is also the
    body's suspension: it gets a row of the elongation matrix Psi
    (body point minus contact point) and a suspension name.

    Parameters
    ----------
    on : str
        Name of the axle or body the tyre supports.
    stiffness : float
        Contact (tyre) stiffness k_lambda, N/m (> 0), Eq. 5.
    damping : float
        Contact (tyre) damping c_lambda, N s/m (>= 0), Eq. 5.
    position : float
        Longitudinal position of the contact point in the vehicle frame
        (forward positive), m.  For a tyre under a body, the lever arm of the
        body point is ``position - body.position``.
    """

    on: str
    stiffness: float
    damping: float
    position: float = 0.0

    def __post_init__(self) -> None:
        _check_name("Tyre.on", self.on)
        label = f"Tyre on {self.on!r}"
        object.__setattr__(self, "stiffness", _plausible(
            f"{label} stiffness", check_positive(f"{label} stiffness", self.stiffness, "N/m"), "N/m"))
        object.__setattr__(self, "damping", _plausible(
            f"{label} damping", check_nonnegative(f"{label} damping", self.damping, "N s/m"), "N s/m"))
        object.__setattr__(self, "position", _plausible(
            f"{label} position", check_finite(f"{label} position", self.position, "m"), "m"))


@dataclass(frozen=True)
class Hinge:
    """A pin joint between two bodies: the two body points at ``position`` share their vertical motion.

    The joint is one linear constraint on the heave and pitch of the two
    bodies ``A`` and ``B``:

    .. math:: z_A + a_A\\,\\theta_A = z_B + a_B\\,\\theta_B,
              \\qquad a_X = x_{joint} - x_X

    (a fifth wheel, a kingpin, the trunnion of a walking beam).  The bodies
    keep independent pitch; the heave of the body that is not the first of
    its group of hinged bodies (in the order of ``bodies`` given to
    :func:`assemble_vehicle`) follows from the constraint and is not a DOF.

    Parameters
    ----------
    bodies : tuple of 2 str
        Names of the two :class:`Body` objects joined, distinct.
    position : float
        Longitudinal position of the joint in the common vehicle frame
        (forward positive), m.
    """

    bodies: tuple[str, str]
    position: float

    def __post_init__(self) -> None:
        bodies = tuple(self.bodies) if isinstance(self.bodies, (list, tuple)) else None
        if bodies is None or len(bodies) != 2:
            raise ParameterError(f"Hinge.bodies must be two body names, got {self.bodies!r}")
        for body in bodies:
            _check_name("Hinge.bodies", body)
        if bodies[0] == bodies[1]:
            raise ParameterError(f"Hinge.bodies must name two different bodies, got {list(bodies)!r}")
        object.__setattr__(self, "bodies", bodies)
        label = f"Hinge {bodies[0]!r}-{bodies[1]!r} position"
        object.__setattr__(self, "position", _plausible(label, check_finite(label, self.position, "m"), "m"))


