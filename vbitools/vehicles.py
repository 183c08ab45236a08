"""Generic linear lumped vehicle models and the presets used in vbitools.

A vehicle is a set of rigid bodies (heave, optionally pitch), axles (point
masses with a heave DOF), suspensions (parallel spring and dashpot between a
body point and an axle), tyres (parallel spring and dashpot between an
axle, or a body point, and the contact point on the road) and hinges (pin
joints between bodies: a fifth wheel, a walking-beam trunnion).  The function
:func:`assemble_vehicle` turns such a description into a
:class:`VehicleModel`, which holds the matrices of the vehicle equation of
motion (Eq. 1 of the contact-point estimation paper)

.. math::

    \\mathbf{m}_v \\ddot{\\mathbf{u}}_v + \\mathbf{c}_v \\dot{\\mathbf{u}}_v
    + \\mathbf{k}_v \\mathbf{u}_v - \\mathbf{W}_v \\boldsymbol{\\lambda}
    = \\mathbf{f}_v,
    \\qquad
    \\lambda_i = k_{\\lambda,i}(u_{cp,i} - u_{w,i})
    + c_{\\lambda,i}(\\dot u_{cp,i} - \\dot u_{w,i}),
    \\qquad
    \\mathbf{u}_w = \\mathbf{W}_v^T \\mathbf{u}_v .

Sign conventions
----------------
* Vertical displacements are positive upward and measured from the static
  equilibrium of the vehicle on a rigid flat road.
* Pitch is positive when the FRONT of the body rises: a body point ``a``
  metres in front of the centre of gravity moves by ``heave + a * pitch``.
* A suspension elongation is positive when the suspension is extended:
  ``elongation = Psi @ [u_v; u_cp]``.
* Contact forces are compression-positive (``lambda_i > 0`` pushes the
  vehicle up).
* Axle 0 is the front axle; ``axle_offsets`` are distances behind it.

References
----------
.. [1] "A generalized contact point response estimation via on-board
   sensing" (the paper vbitools implements): Eqs. 1 and 5, §4.1 (sprung
   mass) and §4.2, Table 1 (two-axle truck).
.. [2] M. W. Sayers, T. D. Gillespie and C. A. V. Queiroz, "The International
   Road Roughness Experiment: establishing correlation and a calibration
   standard for measurements", World Bank Technical Paper 45, 1986; and
   M. W. Sayers, "On the calculation of International Roughness Index from
   longitudinal road profile", Transportation Research Record 1501, 1995
   (Golden Car parameters of the quarter-car preset).
.. [3] D. Cantero, VBI_DC_v2019 vehicle-bridge interaction scripts: the
   "Truck 2-3" example inputs of ``A01_VBI_input_and_run.m`` in the public
   repository github.com/rakehsaleem/VBI_BridgeProject (tractor-semitrailer
   preset).
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.linalg

from vbitools._validation import (as_float_array, check_finite, check_nonnegative, check_plausible, check_positive,
                                  read_only)
from vbitools.errors import ParameterError

__all__ = [
    "Body",
    "Axle",
    "Suspension",
    "Tyre",
    "Hinge",
    "VehicleModel",
    "VehicleDescription",
    "VehicleLayout",
    "vehicle_layout",
    "assemble_vehicle",
    "moving_force",
    "sprung_mass",
    "quarter_car",
    "two_axle",
    "three_axle",
    "tractor_semitrailer",
    "tractor_semitrailer_description",
    "three_axle_walking_beam",
    "three_axle_walking_beam_description",
    "PRESETS",
    "PRESET_DESCRIPTIONS",
    "vehicle_from_preset",
    "GOLDEN_CAR_RATIOS",
]

#: Relative tolerance of the symmetry and semi-definiteness checks.
_MATRIX_RTOL = 1e-9

#: IRI "Golden Car" quarter-car parameters per unit sprung mass [2]:
#: suspension stiffness / body mass (1/s^2), suspension damping / body mass
#: (1/s), tyre stiffness / body mass (1/s^2), axle mass / body mass (-).
GOLDEN_CAR_RATIOS: dict[str, float] = {
    "suspension_stiffness": 63.3,
    "suspension_damping": 6.0,
    "tyre_stiffness": 653.0,
    "axle_mass": 0.15,
}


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


# ---------------------------------------------------------------------------
# The vehicle model
# ---------------------------------------------------------------------------


def _matrix(name: str, value, shape: tuple[int, int], unit: str) -> np.ndarray:
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be an array of real numbers, got {value!r} {unit}") from None
    if array.size == 0 and 0 in shape:
        array = array.reshape(shape)
    if array.shape != shape:
        raise ParameterError(f"{name} must have shape {shape}, got shape {array.shape} ({unit})")
    if not np.all(np.isfinite(array)):
        raise ParameterError(f"{name} must be finite, got {array.tolist()!r} {unit}")
    array.setflags(write=False)
    return array


def _check_symmetric(name: str, matrix: np.ndarray, unit: str) -> None:
    if matrix.size == 0:
        return
    scale = max(float(np.max(np.abs(matrix))), np.finfo(float).tiny)
    asymmetry = float(np.max(np.abs(matrix - matrix.T)))
    if asymmetry > _MATRIX_RTOL * scale:
        raise ParameterError(f"{name} must be symmetric, got max |A - A^T| = {asymmetry!r} {unit}")


def _check_semidefinite(name: str, matrix: np.ndarray, unit: str) -> None:
    if matrix.size == 0:
        return
    eigenvalues = np.linalg.eigvalsh(matrix)
    scale = max(float(np.max(np.abs(eigenvalues))), np.finfo(float).tiny)
    if eigenvalues[0] < -_MATRIX_RTOL * scale:
        raise ParameterError(
            f"{name} must be positive semi-definite, got smallest eigenvalue {eigenvalues[0]!r} {unit}")


def _check_unique(name: str, names: tuple[str, ...]) -> None:
    for entry in names:
        _check_name(name, entry)
    duplicates = sorted({entry for entry in names if names.count(entry) > 1})
    if duplicates:
        raise ParameterError(f"{name} must be unique, got duplicates {duplicates!r} in {names!r}")


@dataclass(frozen=True, eq=False)
class VehicleModel:
    """Linear lumped vehicle model: the matrices of Eq. 1 and the tyre model of Eq. 5.

    .. math::

        \\mathbf{m}_v \\ddot{\\mathbf{u}}_v + \\mathbf{c}_v \\dot{\\mathbf{u}}_v
        + \\mathbf{k}_v \\mathbf{u}_v = \\mathbf{W}_v \\boldsymbol{\\lambda},
        \\qquad
        \\boldsymbol{\\lambda} = \\mathrm{diag}(\\mathbf{k}_\\lambda)
        (\\mathbf{u}_{cp} - \\mathbf{W}_v^T \\mathbf{u}_v)
        + \\mathrm{diag}(\\mathbf{c}_\\lambda)
        (\\dot{\\mathbf{u}}_{cp} - \\mathbf{W}_v^T \\dot{\\mathbf{u}}_v)

    (dynamic part, about the static equilibrium on a rigid flat road; the
    total contact force of tyre i is ``static_axle_loads[i] + lambda_i``).

    Parameters
    ----------
    name : str
        Model name (e.g. the preset name).
    dof_names : tuple of str
        Names of the n vehicle DOFs, unique.
    mass_matrix : ndarray, shape (n, n)
        m_v, kg (translations) and kg m^2 (rotations); symmetric positive
        definite.
    stiffness_matrix : ndarray, shape (n, n)
        k_v, suspension only (tyres NOT included), N/m; symmetric PSD.
    damping_matrix : ndarray, shape (n, n)
        c_v, suspension only, N s/m; symmetric PSD.
    contact_matrix : ndarray, shape (n, n_axles)
        W_v: wheel displacements ``u_w = W_v^T u_v``; column i is the DOF
        (or body-point combination) tyre i sits under.
    tyre_stiffness : ndarray, shape (n_axles,)
        k_lambda, N/m; > 0 when n > 0 (Eq. 5).
    tyre_damping : ndarray, shape (n_axles,)
        c_lambda, N s/m; >= 0 (Eq. 5).
    axle_offsets : ndarray, shape (n_axles,)
        Distance of each axle behind the front axle, m; starts at 0,
        non-decreasing.
    translation_vector : ndarray, shape (n,)
        DOF displacements under a unit rigid upward translation of the whole
        vehicle (1 for heave and axle DOFs, 0 for pitch), -.
    suspension_names : tuple of str
        Names of the suspensions (rows of Psi), front first, unique.
    elongation_matrix : ndarray, shape (n_susp, n + n_axles)
        Psi: ``elongation = Psi @ [u_v; u_cp]``, m, positive when extended.
    axle_forces : ndarray, shape (n_axles,)
        Extra constant DOWNWARD forces at the contact points, N (the
        moving-force preset); default zeros.
    gravity : float
        Gravitational acceleration, m/s^2 (>= 0); default 9.81.

    Raises
    ------
    ValueError
        Naming the field, the value and the unit, for shapes that do not
        match, non-finite entries, non-symmetric or indefinite matrices,
        non-positive tyre stiffness, bad offsets, duplicate names, or a
        translation vector that is not a rigid-body motion of the model.
    """

    name: str
    dof_names: tuple[str, ...]
    mass_matrix: np.ndarray
    stiffness_matrix: np.ndarray
    damping_matrix: np.ndarray
    contact_matrix: np.ndarray
    tyre_stiffness: np.ndarray
    tyre_damping: np.ndarray
    axle_offsets: np.ndarray
    translation_vector: np.ndarray
    suspension_names: tuple[str, ...]
    elongation_matrix: np.ndarray
    axle_forces: np.ndarray | None = None
    gravity: float = 9.81

    def __post_init__(self) -> None:
        _check_name("name", self.name)
        dof_names = tuple(self.dof_names)
        _check_unique("dof_names", dof_names)
        object.__setattr__(self, "dof_names", dof_names)
        suspension_names = tuple(self.suspension_names)
        _check_unique("suspension_names", suspension_names)
        object.__setattr__(self, "suspension_names", suspension_names)
        n = len(dof_names)

        tyre_stiffness = as_float_array("tyre_stiffness", self.tyre_stiffness, "N/m", nonnegative=True)
        n_axles = tyre_stiffness.shape[0]
        if n_axles < 1:
            raise ParameterError(f"tyre_stiffness must have at least one entry (one per axle), got "
                                 f"{tyre_stiffness.tolist()!r} N/m")
        if n > 0 and np.any(tyre_stiffness <= 0):
            raise ParameterError(f"tyre_stiffness must be positive for a vehicle with DOFs, got "
                                 f"{tyre_stiffness.tolist()!r} N/m")
        object.__setattr__(self, "tyre_stiffness", tyre_stiffness)
        object.__setattr__(self, "tyre_damping", as_float_array(
            "tyre_damping", self.tyre_damping, "N s/m", length=n_axles, nonnegative=True))

        offsets = as_float_array("axle_offsets", self.axle_offsets, "m", length=n_axles)
        if offsets[0] != 0.0 or np.any(np.diff(offsets) < 0):
            raise ParameterError(f"axle_offsets must start at 0 and be non-decreasing (axle 0 is the front axle), "
                                 f"got {offsets.tolist()!r} m")
        object.__setattr__(self, "axle_offsets", offsets)

        if self.axle_forces is None:
            axle_forces = read_only(np.zeros(n_axles))
        else:
            axle_forces = as_float_array("axle_forces", self.axle_forces, "N", length=n_axles)
        object.__setattr__(self, "axle_forces", axle_forces)
        object.__setattr__(self, "gravity", check_nonnegative("gravity", self.gravity, "m/s^2"))

        mass = _matrix("mass_matrix", self.mass_matrix, (n, n), "kg")
        stiffness = _matrix("stiffness_matrix", self.stiffness_matrix, (n, n), "N/m")
        damping = _matrix("damping_matrix", self.damping_matrix, (n, n), "N s/m")
        for field, matrix, unit in (("mass_matrix", mass, "kg"), ("stiffness_matrix", stiffness, "N/m"),
                                    ("damping_matrix", damping, "N s/m")):
            _check_symmetric(field, matrix, unit)
        if n > 0:
            try:
                np.linalg.cholesky(mass)
            except np.linalg.LinAlgError:
                raise ParameterError(f"mass_matrix must be positive definite, got eigenvalues "
                                     f"{np.linalg.eigvalsh(mass).tolist()!r} kg") from None
        _check_semidefinite("stiffness_matrix", stiffness, "N/m")
        _check_semidefinite("damping_matrix", damping, "N s/m")
        object.__setattr__(self, "mass_matrix", mass)
        object.__setattr__(self, "stiffness_matrix", stiffness)
        object.__setattr__(self, "damping_matrix", damping)

        W_v = _matrix("contact_matrix", self.contact_matrix, (n, n_axles), "-")
        object.__setattr__(self, "contact_matrix", W_v)
        Psi = _matrix("elongation_matrix", self.elongation_matrix, (len(suspension_names), n + n_axles), "-")
        object.__setattr__(self, "elongation_matrix", Psi)
        if n == 0:
            translation = read_only(np.zeros(0)) if np.size(self.translation_vector) == 0 else None
            if translation is None:
                raise ParameterError(f"translation_vector must have length 0, got {self.translation_vector!r}")
        else:
            translation = as_float_array("translation_vector", self.translation_vector, "-", length=n)
        object.__setattr__(self, "translation_vector", translation)

        # A rigid upward translation must move every wheel by 1 and strain no suspension.
        if n > 0:
            wheel_motion = W_v.T @ translation
            if not np.allclose(wheel_motion, 1.0, rtol=0.0, atol=1e-9):
                raise ParameterError(f"translation_vector must move every wheel by 1 (W_v^T t = 1), got "
                                     f"W_v^T t = {wheel_motion.tolist()!r} m per m")
            for field, matrix, unit in (("stiffness_matrix", stiffness, "N/m"), ("damping_matrix", damping, "N s/m")):
                residual = matrix @ translation
                scale = max(float(np.max(np.abs(matrix))), 1.0)
                if np.max(np.abs(residual)) > 1e-9 * scale:
                    raise ParameterError(f"{field} must not resist a rigid translation ({field} @ t = 0), got "
                                         f"{residual.tolist()!r} {unit}")
            self._check_static_support()
        if Psi.shape[0] > 0:
            strain = Psi @ np.concatenate([translation, np.ones(n_axles)])
            if np.max(np.abs(strain)) > 1e-9:
                raise ParameterError(f"elongation_matrix must give zero elongation under a rigid translation, got "
                                     f"{strain.tolist()!r} m per m")

    def _check_static_support(self) -> None:
        # Rigid-ground eigenvalues omega^2 of (coupled_stiffness, mass_matrix); a (near) zero one is a
        # mechanism: the vehicle would not stand on its tyres and the static loads would be undefined.
        omega_squared = scipy.linalg.eigh(self.coupled_stiffness, self.mass_matrix, eigvals_only=True)
        if omega_squared[0] <= 1e-10 * omega_squared[-1]:
            raise ParameterError(
                "coupled_stiffness (stiffness_matrix + W_v diag(tyre_stiffness) W_v^T) must be positive "
                "definite so that the vehicle stands on its tyres, got rigid-ground omega^2 = "
                f"{omega_squared.tolist()!r} 1/s^2")

    # -- sizes -------------------------------------------------------------

    @property
    def n_dofs(self) -> int:
        """Number of vehicle DOFs n."""
        return len(self.dof_names)

    @property
    def n_axles(self) -> int:
        """Number of axles (contact points)."""
        return int(self.tyre_stiffness.shape[0])

    @property
    def n_suspensions(self) -> int:
        """Number of suspensions (rows of the elongation matrix)."""
        return len(self.suspension_names)

    # -- derived matrices --------------------------------------------------

    @cached_property
    def coupled_stiffness(self) -> np.ndarray:
        """Stiffness of the vehicle on rigid ground, N/m: :math:`k_v + W_v \\mathrm{diag}(k_\\lambda) W_v^T`."""
        W_v = self.contact_matrix
        return read_only(self.stiffness_matrix + (W_v * self.tyre_stiffness) @ W_v.T)

    @cached_property
    def coupled_damping(self) -> np.ndarray:
        """Damping of the vehicle on rigid ground, N s/m: :math:`c_v + W_v \\mathrm{diag}(c_\\lambda) W_v^T`."""
        W_v = self.contact_matrix
        return read_only(self.damping_matrix + (W_v * self.tyre_damping) @ W_v.T)

    # -- statics -----------------------------------------------------------

    @cached_property
    def total_mass(self) -> float:
        """Total vehicle mass :math:`t^T m_v t`, kg (0 for the moving force)."""
        t = self.translation_vector
        return float(t @ self.mass_matrix @ t)

    @property
    def weight(self) -> float:
        """Vehicle weight ``gravity * total_mass``, N."""
        return self.gravity * self.total_mass

    @cached_property
    def gravity_force(self) -> np.ndarray:
        """Gravity load on the vehicle DOFs, N (upward positive): :math:`-g\\, m_v t`."""
        return read_only(-self.gravity * (self.mass_matrix @ self.translation_vector))

    @cached_property
    def static_axle_loads(self) -> np.ndarray:
        """Static contact forces on a rigid flat road, N, compression positive.

        .. math::

            (k_v + W_v \\mathrm{diag}(k_\\lambda) W_v^T)\\, u = f_g, \\qquad
            F_i = -k_{\\lambda,i} (W_v^T u)_i + f_{a,i}

        with :math:`f_g` = :attr:`gravity_force` and :math:`f_a` =
        :attr:`axle_forces`.  The loads sum to ``weight + sum(axle_forces)``.
        """
        loads = np.array(self.axle_forces, dtype=float)
        if self.n_dofs > 0:
            deflection = scipy.linalg.solve(self.coupled_stiffness, self.gravity_force, assume_a="pos")
            loads = loads - self.tyre_stiffness * (self.contact_matrix.T @ deflection)
        return read_only(loads)

    def static_displacement(self, road_elevations) -> np.ndarray:
        """Equilibrium DOF displacement with the contact points at given elevations.

        .. math:: (k_v + W_v \\mathrm{diag}(k_\\lambda) W_v^T)\\, u_v = W_v \\mathrm{diag}(k_\\lambda)\\, r

        Parameters
        ----------
        road_elevations : array_like, shape (n_axles,)
            Contact-point elevations r, m (upward positive), relative to the
            flat road.

        Returns
        -------
        ndarray, shape (n,)
            u_v, m and rad, measured from the rigid-flat-road equilibrium.
        """
        elevations = as_float_array("road_elevations", road_elevations, "m", length=self.n_axles)
        if self.n_dofs == 0:
            return np.zeros(0)
        load = self.contact_matrix @ (self.tyre_stiffness * elevations)
        return scipy.linalg.solve(self.coupled_stiffness, load, assume_a="pos")

    # -- dynamics ----------------------------------------------------------

    def modes(self) -> tuple[np.ndarray, np.ndarray]:
        """Undamped modes of the vehicle on rigid ground.

        Solves :math:`(K_c - \\omega^2 m_v)\\phi = 0` with
        :math:`K_c` = :attr:`coupled_stiffness`.

        Returns
        -------
        angular_frequencies : ndarray, shape (n,)
            rad/s, ascending.
        shapes : ndarray, shape (n, n)
            Mass-normalised mode shapes (columns).
        """
        if self.n_dofs == 0:
            return np.zeros(0), np.zeros((0, 0))
        eigenvalues, shapes = scipy.linalg.eigh(self.coupled_stiffness, self.mass_matrix)
        return np.sqrt(np.clip(eigenvalues, 0.0, None)), shapes

    def natural_frequencies(self) -> np.ndarray:
        """Undamped natural frequencies of the vehicle on rigid ground, Hz, ascending."""
        return self.modes()[0] / (2.0 * math.pi)

    # -- kinematics helpers -------------------------------------------------

    def wheel_displacement(self, vehicle_displacement) -> np.ndarray:
        """Wheel displacements :math:`u_w = W_v^T u_v`, m.

        Parameters
        ----------
        vehicle_displacement : array_like, shape (n,) or (n_time, n)
            u_v, m and rad.

        Returns
        -------
        ndarray, shape (n_axles,) or (n_time, n_axles)
        """
        return np.asarray(vehicle_displacement, dtype=float) @ self.contact_matrix

    def suspension_elongation(self, vehicle_displacement, contact_displacement) -> np.ndarray:
        """Suspension elongations ``Psi @ [u_v; u_cp]``, m, positive when extended.

        Parameters
        ----------
        vehicle_displacement : array_like, shape (n,) or (n_time, n)
            u_v, m and rad.
        contact_displacement : array_like, shape (n_axles,) or (n_time, n_axles)
            u_cp, m.

        Returns
        -------
        ndarray, shape (n_susp,) or (n_time, n_susp)
        """
        u_v = np.asarray(vehicle_displacement, dtype=float)
        u_cp = np.asarray(contact_displacement, dtype=float)
        return np.concatenate([u_v, u_cp], axis=-1) @ self.elongation_matrix.T

    def contact_force(self, vehicle_displacement, vehicle_velocity,
                      contact_displacement, contact_velocity) -> np.ndarray:
        """Dynamic contact forces lambda (Eq. 5), N, compression positive.

        Parameters
        ----------
        vehicle_displacement, vehicle_velocity : array_like, shape (n,) or (n_time, n)
            u_v (m, rad) and its time derivative (m/s, rad/s).
        contact_displacement, contact_velocity : array_like, shape (n_axles,) or (n_time, n_axles)
            u_cp (m) and its time derivative (m/s).

        Returns
        -------
        ndarray, shape (n_axles,) or (n_time, n_axles)
            Add :attr:`static_axle_loads` for the total contact force.
        """
        relative_displacement = np.asarray(contact_displacement, float) - self.wheel_displacement(vehicle_displacement)
        relative_velocity = np.asarray(contact_velocity, float) - self.wheel_displacement(vehicle_velocity)
        return self.tyre_stiffness * relative_displacement + self.tyre_damping * relative_velocity


# ---------------------------------------------------------------------------
# Assembly from components
# ---------------------------------------------------------------------------


def assemble_vehicle(name: str, bodies: Sequence[Body], axles: Sequence[Axle] = (),
                     suspensions: Sequence[Suspension] = (), tyres: Sequence[Tyre] = (), *,
                     hinges: Sequence[Hinge] = (), gravity: float = 9.81) -> VehicleModel:
    """Assemble a :class:`VehicleModel` from bodies, axles, suspensions, tyres and hinges.

    DOFs are ordered body by body (heave ``<name>``, then pitch: ``"pitch"``
    when there is one body, ``"<name>_pitch"`` otherwise), then the axles in
    the order given.  Contact points (columns of W_v) and suspensions (rows of
    Psi) are ordered front first by longitudinal position (ties keep the
    order given; tyres directly under a body come after the suspensions).

    Each suspension with elongation row :math:`\\psi` (over u_v) adds

    .. math:: k_v \\mathrel{+}= k_s \\psi \\psi^T, \\qquad c_v \\mathrel{+}= c_s \\psi \\psi^T ;

    each tyre adds a column of W_v: the axle DOF, or ``heave + a * pitch``
    of the body point above it (a = tyre.position - body.position).  A tyre
    directly under a body is also a suspension whose Psi row is body point
    minus contact point.

    Hinges (:class:`Hinge`) are exact linear constraints.  In every group of
    hinged bodies the first body (in the order of ``bodies``) keeps its heave
    DOF; the heave of each other body follows from the joint that attaches
    it, :math:`z_B = z_A + a_A\\theta_A - a_B\\theta_B`, so that the full body
    coordinates are :math:`\\mathbf u_{full} = \\mathbf T \\mathbf u_v` and

    .. math:: \\mathbf m_v = \\mathbf T^T \\mathbf m_{full} \\mathbf T, \\quad
              \\mathbf k_v = \\mathbf T^T \\mathbf k_{full} \\mathbf T, \\quad
              \\mathbf W_v = \\mathbf T^T \\mathbf W_{full}

    (``m_v`` is then not diagonal).  The hinges of a group must form a tree
    (a closed loop of joints would weld bodies together).

    Parameters
    ----------
    name : str
        Model name.
    bodies : sequence of Body
        At least one body.
    axles : sequence of Axle
        Axles; each must carry exactly one tyre.
    suspensions : sequence of Suspension
        Body-to-axle suspensions.
    tyres : sequence of Tyre
        At least one tyre.
    hinges : sequence of Hinge
        Pin joints between bodies; default none.
    gravity : float
        Gravitational acceleration, m/s^2.

    Returns
    -------
    VehicleModel

    Raises
    ------
    ValueError
        Unknown or duplicate names, axles without exactly one tyre, no
        tyres, hinges that form a loop, join two heave-only bodies or sit at
        the centre of gravity of both bodies (zero lever arms), or a vehicle
        that does not stand on its tyres.
    """
    layout = vehicle_layout(bodies, axles, suspensions, tyres, hinges)
    matrices = layout.matrices(lambda symbol, value, description: value)
    as_float = {key: np.array(value, dtype=float) for key, value in matrices.items()}
    return VehicleModel(
        name=name,
        dof_names=layout.dof_names,
        mass_matrix=as_float["mass_matrix"],
        stiffness_matrix=as_float["stiffness_matrix"],
        damping_matrix=as_float["damping_matrix"],
        contact_matrix=as_float["contact_matrix"],
        tyre_stiffness=as_float["tyre_stiffness"],
        tyre_damping=as_float["tyre_damping"],
        axle_offsets=layout.axle_offsets,
        translation_vector=layout.translation_vector,
        suspension_names=layout.suspension_names,
        elongation_matrix=as_float["elongation_matrix"],
        gravity=gravity,
    )


@dataclass(frozen=True)
class VehicleDescription:
    """A vehicle described by its components: the input of :func:`assemble_vehicle` as one object.

    The generic form of every vehicle in vbitools: a scenario's
    ``[vehicle] model = "generic"`` table is read into one
    (:func:`vbitools.vehicle_description.vehicle_description_from_mapping`),
    :meth:`assemble` gives the numeric :class:`VehicleModel` and
    :func:`vbitools.symbolic.symbolic_vehicle` the symbolic one.  Frozen
    and hashable (derivations are cached per description).

    Parameters
    ----------
    name : str
        Model name.
    bodies : tuple of Body
        At least one body.
    axles : tuple of Axle
        Axles, each with exactly one tyre.
    suspensions : tuple of Suspension
        Body-to-axle suspensions.
    tyres : tuple of Tyre
        At least one tyre.
    hinges : tuple of Hinge
        Pin joints between bodies.
    gravity : float
        Gravitational acceleration, m/s^2; default 9.81.
    """

    name: str
    bodies: tuple
    axles: tuple = ()
    suspensions: tuple = ()
    tyres: tuple = ()
    hinges: tuple = ()
    gravity: float = 9.81

    def __post_init__(self) -> None:
        _check_name("VehicleDescription.name", self.name)
        for field in ("bodies", "axles", "suspensions", "tyres", "hinges"):
            object.__setattr__(self, field, tuple(getattr(self, field)))
        object.__setattr__(self, "gravity", check_nonnegative("gravity", self.gravity, "m/s^2"))

    def layout(self) -> VehicleLayout:
        """The topology (:func:`vehicle_layout`) of the description."""
        return vehicle_layout(self.bodies, self.axles, self.suspensions, self.tyres, self.hinges)

    def assemble(self) -> VehicleModel:
        """The numeric :class:`VehicleModel` (:func:`assemble_vehicle`)."""
        return assemble_vehicle(self.name, self.bodies, self.axles, self.suspensions, self.tyres,
                                hinges=self.hinges, gravity=self.gravity)


#: Signature of the scalar factory of :meth:`VehicleLayout.matrices`:
#: ``(symbol_name, value, description) -> scalar`` (a float or a SymPy symbol).
ScalarFactory = Callable[[str, float, str], object]


@dataclass(frozen=True, eq=False)
class VehicleLayout:
    """The topology of an assembled vehicle, before numbers (or symbols) are put in.

    Made by :func:`vehicle_layout`; :meth:`matrices` fills in the physical
    parameters through a factory, so that the numeric assembly
    (:func:`assemble_vehicle`) and the symbolic one
    (:func:`vbitools.symbolic.symbolic_vehicle`) share one code path.

    Attributes
    ----------
    bodies, axles, suspensions, tyres, hinges : tuple
        The components as given.
    dof_names : tuple of str
        Names of the independent DOFs (the model's ``dof_names``).
    full_names : tuple of str
        Heave (and pitch) of every body, then the axles: the coordinates
        before the hinge constraints.
    suspension_order : tuple of (str, int)
        Rows of Psi, front first: ``("suspension", i)`` or ``("tyre", j)``
        with indices into ``suspensions`` / ``tyres`` as given.
    tyre_order : tuple of int
        Indices into ``tyres`` of the contact points, front first.
    suspension_names : tuple of str
        ``suspension0, suspension1, ...`` (rows of Psi).
    axle_offsets : ndarray
        Distance of each contact point behind the front one, m.
    translation_vector : ndarray
        Independent-DOF motion under a unit rigid lift.
    hinge_parents : tuple of (int, int, int)
        For every hinge of the spanning forest ``(hinge index, parent body
        index, child body index)``, in the order the children's heaves are
        eliminated.
    """

    bodies: tuple
    axles: tuple
    suspensions: tuple
    tyres: tuple
    hinges: tuple
    dof_names: tuple
    full_names: tuple
    suspension_order: tuple
    tyre_order: tuple
    suspension_names: tuple
    axle_offsets: np.ndarray
    translation_vector: np.ndarray
    hinge_parents: tuple

    @property
    def tyre_names(self) -> tuple[str, ...]:
        """``tyre0, tyre1, ...``: the tyres by contact point, front first."""
        return tuple(f"tyre{k}" for k in range(len(self.tyre_order)))

    def matrices(self, scalar: ScalarFactory) -> dict[str, np.ndarray]:
        """The model matrices with the parameters made by ``scalar``.

        Parameters
        ----------
        scalar : callable
            ``scalar(symbol_name, value, description)`` returns the number or
            symbol to use for one physical parameter: ``m_<body>``,
            ``I_<body>``, ``m_<axle>``, ``k_/c_/a_suspension<i>`` (stiffness,
            damping, lever arm), ``k_/c_tyre<j>`` and ``a_tyre<j>`` (lever
            arm of a tyre under a body), ``a_hinge<h>_<body>`` (lever arm of
            the joint on that body).

        Returns
        -------
        dict of str to ndarray (dtype object)
            ``mass_matrix``, ``stiffness_matrix``, ``damping_matrix``,
            ``contact_matrix``, ``tyre_stiffness``, ``tyre_damping``,
            ``elongation_matrix``, ``constraint_matrix`` (T, full over
            independent coordinates) and ``axle_supports`` (a list per axle
            of the body-point rows of its suspensions, over u_v).
        """
        bodies, n_full = self.bodies, len(self.full_names)
        full_index = {name: i for i, name in enumerate(self.full_names)}
        dof_index = {name: i for i, name in enumerate(self.dof_names)}
        n, p = len(self.dof_names), len(self.tyre_order)

        def unit(i: int) -> np.ndarray:
            row = np.zeros(n, dtype=object)
            row[i] = 1
            return row

        # T: full coordinate -> combination of the independent DOFs.
        T = np.zeros((n_full, n), dtype=object)
        for name, i in full_index.items():
            if name in dof_index:
                T[i] = unit(dof_index[name])
        masses = [None] * n_full
        pitch_name = {}
        for index, body in enumerate(bodies):
            masses[full_index[body.name]] = scalar(f"m_{body.name}", body.mass,
                                                   f"mass of body {body.name} (bodies[{index}].mass), kg")
            if body.pitch_inertia is not None:
                pitch_name[body.name] = _pitch_dof_name(body, len(bodies))
                masses[full_index[pitch_name[body.name]]] = scalar(
                    f"I_{body.name}", body.pitch_inertia,
                    f"pitch moment of inertia of body {body.name} about its centre of gravity "
                    f"(bodies[{index}].pitch_inertia), kg m^2")
        for index, axle in enumerate(self.axles):
            masses[full_index[axle.name]] = scalar(f"m_{axle.name}", axle.mass,
                                                   f"mass of axle {axle.name} (axles[{index}].mass), kg")

        def point(body_name: str, arm) -> np.ndarray:
            row = T[full_index[body_name]].copy()
            if body_name in pitch_name:
                row = row + arm * T[full_index[pitch_name[body_name]]]
            return row

        for hinge_index, parent, child in self.hinge_parents:
            hinge = self.hinges[hinge_index]
            arms = {}
            for body_index in (parent, child):
                body = bodies[body_index]
                arms[body_index] = scalar(
                    f"a_hinge{hinge_index}_{body.name}", hinge.position - body.position,
                    f"lever arm of hinge{hinge_index} on body {body.name} (joint in front of its centre "
                    f"of gravity: hinges[{hinge_index}].position - bodies[{body_index}].position), m")
            child_body = bodies[child]
            row = point(bodies[parent].name, arms[parent])                 # z_child + a_c th_c = z_p + a_p th_p
            if child_body.name in pitch_name:
                row = row - arms[child] * T[full_index[pitch_name[child_body.name]]]
            T[full_index[child_body.name]] = row

        mass = np.zeros((n, n), dtype=object)
        for i in range(n_full):
            mass = mass + masses[i] * np.outer(T[i], T[i])

        body_by_name = {body.name: body for body in bodies}
        body_number = {body.name: i for i, body in enumerate(bodies)}
        tyre_names = self.tyre_names
        W_v = np.zeros((n, p), dtype=object)
        tyre_stiffness = np.zeros(p, dtype=object)
        tyre_damping = np.zeros(p, dtype=object)
        tyre_arm = {}
        for column, tyre_index in enumerate(self.tyre_order):
            tyre, label = self.tyres[tyre_index], tyre_names[column]
            tyre_stiffness[column] = scalar(f"k_{label}", tyre.stiffness,
                                            f"stiffness of {label} under {tyre.on} (tyres[{tyre_index}].stiffness), N/m")
            tyre_damping[column] = scalar(f"c_{label}", tyre.damping,
                                          f"damping of {label} under {tyre.on} (tyres[{tyre_index}].damping), N s/m")
            if tyre.on in body_by_name:
                body = body_by_name[tyre.on]
                arm = tyre.position - body.position
                if body.pitch_inertia is not None:
                    arm = scalar(f"a_{label}", arm, f"lever arm of {label} on body {body.name} (in front of "
                                                    f"its centre of gravity: tyres[{tyre_index}].position - "
                                                    f"bodies[{body_number[body.name]}].position), m")
                tyre_arm[tyre_index] = arm
                W_v[:, column] = point(body.name, arm)
            else:
                W_v[:, column] = T[full_index[tyre.on]]

        stiffness = np.zeros((n, n), dtype=object)
        damping = np.zeros((n, n), dtype=object)
        Psi = np.zeros((len(self.suspension_order), n + p), dtype=object)
        supports: list[list[np.ndarray]] = [[] for _ in self.axles]
        axle_position = {axle.name: i for i, axle in enumerate(self.axles)}
        column_of_tyre = {tyre_index: column for column, tyre_index in enumerate(self.tyre_order)}
        for row_index, (kind, index) in enumerate(self.suspension_order):
            label = self.suspension_names[row_index]
            if kind == "tyre":
                column = column_of_tyre[index]
                Psi[row_index, :n] = W_v[:, column]
                Psi[row_index, n + column] = -1
                continue
            suspension = self.suspensions[index]
            body = body_by_name[suspension.body]
            arm = suspension.lever_arm
            if body.pitch_inertia is not None:
                arm = scalar(f"a_{label}", arm, f"lever arm of {label} on body {body.name} (in front of its "
                                                f"centre of gravity, suspensions[{index}].lever_arm), m")
            body_point = point(body.name, arm)
            psi = body_point - T[full_index[suspension.axle]]
            k = scalar(f"k_{label}", suspension.stiffness,
                       f"stiffness of {label}, {suspension.body} to {suspension.axle} "
                       f"(suspensions[{index}].stiffness), N/m")
            c = scalar(f"c_{label}", suspension.damping,
                       f"damping of {label}, {suspension.body} to {suspension.axle} "
                       f"(suspensions[{index}].damping), N s/m")
            stiffness = stiffness + k * np.outer(psi, psi)
            damping = damping + c * np.outer(psi, psi)
            Psi[row_index, :n] = psi
            supports[axle_position[suspension.axle]].append(body_point)
        return {"mass_matrix": mass, "stiffness_matrix": stiffness, "damping_matrix": damping,
                "contact_matrix": W_v, "tyre_stiffness": tyre_stiffness, "tyre_damping": tyre_damping,
                "elongation_matrix": Psi, "constraint_matrix": T, "axle_supports": supports}


def _pitch_dof_name(body: Body, body_count: int) -> str:
    return "pitch" if body_count == 1 else f"{body.name}_pitch"


def vehicle_layout(bodies: Sequence[Body], axles: Sequence[Axle] = (), suspensions: Sequence[Suspension] = (),
                   tyres: Sequence[Tyre] = (), hinges: Sequence[Hinge] = ()) -> VehicleLayout:
    """Check the components of a vehicle and work out its DOFs, orderings and hinge tree.

    Parameters
    ----------
    bodies, axles, suspensions, tyres, hinges : sequences
        As for :func:`assemble_vehicle`.

    Returns
    -------
    VehicleLayout

    Raises
    ------
    ValueError
        As :func:`assemble_vehicle` (except the static-support check, which
        needs the numbers).
    """
    bodies, axles, suspensions, tyres, hinges = (tuple(items) for items in (bodies, axles, suspensions, tyres, hinges))
    if not bodies:
        raise ParameterError("bodies must contain at least one Body, got ()")
    if not tyres:
        raise ParameterError("tyres must contain at least one Tyre, got ()")
    for field, items, kind in (("bodies", bodies, Body), ("axles", axles, Axle),
                               ("suspensions", suspensions, Suspension), ("tyres", tyres, Tyre),
                               ("hinges", hinges, Hinge)):
        for item in items:
            if not isinstance(item, kind):
                raise ParameterError(f"{field} must contain {kind.__name__} objects, got {item!r}")
    body_index = {body.name: i for i, body in enumerate(bodies)}
    _check_unique("body names", tuple(body.name for body in bodies))

    # Hinges: a spanning forest of the bodies; the first body of each group keeps its heave.
    hinge_parents: list[tuple[int, int, int]] = []
    dependent: set[int] = set()
    adjacency: dict[int, list[tuple[int, int]]] = {i: [] for i in range(len(bodies))}
    for h, hinge in enumerate(hinges):
        for body in hinge.bodies:
            if body not in body_index:
                raise ParameterError(f"Hinge.bodies must name bodies ({sorted(body_index)}), got {body!r}")
        a, b = (body_index[body] for body in hinge.bodies)
        body_a, body_b = bodies[a], bodies[b]
        if body_a.pitch_inertia is None and body_b.pitch_inertia is None:
            raise ParameterError(f"hinge{h} joins two heave-only bodies {list(hinge.bodies)!r}: a pin joint between "
                                 f"bodies that cannot pitch welds them into one; give one a pitch_inertia (kg m^2) "
                                 f"or merge them")
        if hinge.position == body_a.position and hinge.position == body_b.position:
            raise ParameterError(f"hinge{h} between {list(hinge.bodies)!r} has zero lever arms: the joint (position "
                                 f"{hinge.position!r} m) is at the centre of gravity of both bodies; give the joint "
                                 f"and the bodies' centres of gravity their positions in the common vehicle frame, m")
        adjacency[a].append((b, h))
        adjacency[b].append((a, h))
    visited: set[int] = set()
    used: set[int] = set()
    for root in range(len(bodies)):
        if root in visited:
            continue
        visited.add(root)
        queue = [root]
        while queue:
            parent = queue.pop(0)
            for child, h in adjacency[parent]:
                if h in used:
                    continue
                used.add(h)
                if child in visited:
                    names = [bodies[i].name for i in sorted({parent, child})]
                    raise ParameterError(f"hinges form a closed loop (hinge{h} joins {names!r}, which other hinges "
                                         f"already connect): a loop of pin joints welds the bodies; remove one")
                visited.add(child)
                dependent.add(child)
                hinge_parents.append((h, parent, child))
                queue.append(child)

    # DOF numbering
    full_names: list[str] = []
    dof_names: list[str] = []
    translation: list[float] = []
    for i, body in enumerate(bodies):
        full_names.append(body.name)
        if i not in dependent:
            dof_names.append(body.name)
            translation.append(1.0)
        if body.pitch_inertia is not None:
            pitch = _pitch_dof_name(body, len(bodies))
            full_names.append(pitch)
            dof_names.append(pitch)
            translation.append(0.0)
    axle_names = [axle.name for axle in axles]
    full_names.extend(axle_names)
    dof_names.extend(axle_names)
    translation.extend([1.0] * len(axles))
    _check_unique("DOF names (bodies, pitch DOFs and axles)", tuple(full_names))

    # Tyres: contact points ordered front first.
    axle_set = set(axle_names)
    tyre_counts = {axle: 0 for axle in axle_names}
    for tyre in tyres:
        if tyre.on in axle_set:
            tyre_counts[tyre.on] += 1
        elif tyre.on not in body_index:
            raise ParameterError(f"Tyre.on must name a body or an axle ({sorted(body_index) + sorted(axle_set)}), "
                                 f"got {tyre.on!r}")
    bad = {axle: count for axle, count in tyre_counts.items() if count != 1}
    if bad:
        raise ParameterError(f"every axle must carry exactly one tyre, got tyre counts {bad!r}")
    tyre_order = sorted(range(len(tyres)), key=lambda i: -tyres[i].position)
    positions = np.array([tyres[i].position for i in tyre_order])

    # Suspension rows with their positions (body-resting tyres after the suspensions).
    rows: list[tuple[float, tuple[str, int]]] = []
    for i, suspension in enumerate(suspensions):
        if suspension.body not in body_index:
            raise ParameterError(f"Suspension.body must name a body ({sorted(body_index)}), got {suspension.body!r}")
        if suspension.axle not in axle_set:
            raise ParameterError(f"Suspension.axle must name an axle ({sorted(axle_set)}), got {suspension.axle!r}")
        rows.append((bodies[body_index[suspension.body]].position + suspension.lever_arm, ("suspension", i)))
    for column, tyre_index in enumerate(tyre_order):
        if tyres[tyre_index].on in body_index:
            rows.append((tyres[tyre_index].position, ("tyre", tyre_index)))
    row_order = sorted(range(len(rows)), key=lambda i: -rows[i][0])
    return VehicleLayout(
        bodies=bodies, axles=axles, suspensions=suspensions, tyres=tyres, hinges=hinges,
        dof_names=tuple(dof_names), full_names=tuple(full_names),
        suspension_order=tuple(rows[i][1] for i in row_order), tyre_order=tuple(tyre_order),
        suspension_names=tuple(f"suspension{i}" for i in range(len(rows))),
        axle_offsets=positions[0] - positions, translation_vector=np.array(translation),
        hinge_parents=tuple(hinge_parents))


# ---------------------------------------------------------------------------
# Presets
# ---------------------------------------------------------------------------


def _per_axle(name: str, value, count: int, unit: str, *, positive: bool = False) -> np.ndarray:
    """A scalar (applied to every axle) or a sequence of exactly ``count`` values."""
    try:
        scalar = np.ndim(value) == 0
    except ValueError:      # a ragged nested list such as [1, [2]]: as_float_array names the field
        scalar = False
    if scalar:
        value = [value] * count
    return _plausible(name, as_float_array(name, value, unit, length=count, positive=positive,
                                           nonnegative=not positive), unit)


def moving_force(*, force: float = (4480.0 + 800.0 + 710.0) * 9.81) -> VehicleModel:
    """A single constant downward force and no DOFs.

    Parameters
    ----------
    force : float
        Downward force, N (> 0).  Default: the weight of the paper's
        two-axle truck (Table 1), (4480 + 800 + 710) kg x 9.81 m/s^2
        = 58 761.9 N.

    Returns
    -------
    VehicleModel
        n_dofs = 0, n_axles = 1, ``axle_forces = [force]``, tyre arrays
        ``[0.0]``; matrices (0, 0), W_v (0, 1), Psi (0, 1).
    """
    force = check_positive("force", force, "N")
    return VehicleModel(
        name="moving-force",
        dof_names=(),
        mass_matrix=np.zeros((0, 0)),
        stiffness_matrix=np.zeros((0, 0)),
        damping_matrix=np.zeros((0, 0)),
        contact_matrix=np.zeros((0, 1)),
        tyre_stiffness=np.zeros(1),
        tyre_damping=np.zeros(1),
        axle_offsets=np.zeros(1),
        translation_vector=np.zeros(0),
        suspension_names=(),
        elongation_matrix=np.zeros((0, 1)),
        axle_forces=np.array([force]),
    )


def sprung_mass(*, body_mass: float = 5750.0, suspension_stiffness: float = 1.595e6,
                suspension_damping: float = 3.2e3) -> VehicleModel:
    """Sprung mass resting directly on the contact point (paper §4.1, Fig. 1a).

    .. math:: m \\ddot z = k (u_{cp} - z) + c (\\dot u_{cp} - \\dot z),
              \\qquad f = \\frac{1}{2\\pi}\\sqrt{k/m} = 2.651\\ \\mathrm{Hz}

    Parameters
    ----------
    body_mass : float
        m_c, kg; default 5750 (paper §4.1).
    suspension_stiffness : float
        k_p, N/m; default 1.595e6 (paper §4.1).  Enters as the tyre
        stiffness: the spring rests on the contact point.
    suspension_damping : float
        c_p, N s/m; default 3.2e3 (paper §4.1, printed "3.20 kN/m").

    Returns
    -------
    VehicleModel
        DOF ``"body"``; W_v = [[1]], k_v = c_v = [[0]], Psi = [[1, -1]],
        suspension ``"suspension0"``.
    """
    body_mass = _plausible("body_mass", check_positive("body_mass", body_mass, "kg"), "kg")
    suspension_stiffness = _plausible("suspension_stiffness",
                                      check_positive("suspension_stiffness", suspension_stiffness, "N/m"), "N/m")
    suspension_damping = _plausible("suspension_damping",
                                    check_nonnegative("suspension_damping", suspension_damping, "N s/m"), "N s/m")
    return assemble_vehicle(
        "sprung-mass",
        bodies=[Body("body", body_mass)],
        tyres=[Tyre("body", suspension_stiffness, suspension_damping, position=0.0)],
    )


def quarter_car(*, body_mass: float = 250.0, axle_masses=None, suspension_stiffness=None,
                suspension_damping=None, tyre_stiffness=None, tyre_damping=0.0) -> VehicleModel:
    """Quarter car: body on a suspension on an axle on a tyre.

    Defaults (``None``) follow the IRI "Golden Car" [2], whose parameters
    are given per unit sprung mass: ks/ms = 63.3 1/s^2, cs/ms = 6.0 1/s,
    kt/ms = 653 1/s^2, mu/ms = 0.15, no tyre damping.  They are scaled by
    ``body_mass``; the default 250 kg (a quarter of a 1 t car) is our
    choice, not part of the Golden Car.

    Parameters
    ----------
    body_mass : float
        Sprung mass ms, kg; default 250.
    axle_masses : float or sequence of 1 float, optional
        Unsprung mass mu, kg; default 0.15 * body_mass (= 37.5 kg).
    suspension_stiffness : float or sequence of 1 float, optional
        ks, N/m; default 63.3 * body_mass (= 15 825 N/m).
    suspension_damping : float or sequence of 1 float, optional
        cs, N s/m; default 6.0 * body_mass (= 1500 N s/m).
    tyre_stiffness : float or sequence of 1 float, optional
        kt, N/m; default 653 * body_mass (= 163 250 N/m).
    tyre_damping : float or sequence of 1 float
        ct, N s/m; default 0 (Golden Car).

    Returns
    -------
    VehicleModel
        DOFs ``("body", "axle0")``.
    """
    body_mass = _plausible("body_mass", check_positive("body_mass", body_mass, "kg"), "kg")
    ratios = GOLDEN_CAR_RATIOS
    axle_mass = _per_axle("axle_masses", ratios["axle_mass"] * body_mass if axle_masses is None else axle_masses,
                          1, "kg", positive=True)
    ks = _per_axle("suspension_stiffness", ratios["suspension_stiffness"] * body_mass
                   if suspension_stiffness is None else suspension_stiffness, 1, "N/m")
    cs = _per_axle("suspension_damping", ratios["suspension_damping"] * body_mass
                   if suspension_damping is None else suspension_damping, 1, "N s/m")
    kt = _per_axle("tyre_stiffness", ratios["tyre_stiffness"] * body_mass
                   if tyre_stiffness is None else tyre_stiffness, 1, "N/m", positive=True)
    ct = _per_axle("tyre_damping", tyre_damping, 1, "N s/m")
    return assemble_vehicle(
        "quarter-car",
        bodies=[Body("body", body_mass)],
        axles=[Axle("axle0", axle_mass[0])],
        suspensions=[Suspension("body", "axle0", 0.0, ks[0], cs[0])],
        tyres=[Tyre("axle0", kt[0], ct[0], position=0.0)],
    )


def _rigid_body_on_axles(name: str, *, body_mass, pitch_inertia, axle_masses, suspension_stiffness,
                         suspension_damping, tyre_stiffness, tyre_damping, lever_arms) -> VehicleModel:
    """Body (heave + pitch) on axles ``axle0, axle1, ...`` at the given lever arms (front first)."""
    count = len(lever_arms)
    body_mass = _plausible("body_mass", check_positive("body_mass", body_mass, "kg"), "kg")
    pitch_inertia = _plausible("pitch_inertia", check_positive("pitch_inertia", pitch_inertia, "kg m^2"), "kg m^2")
    masses = _per_axle("axle_masses", axle_masses, count, "kg", positive=True)
    ks = _per_axle("suspension_stiffness", suspension_stiffness, count, "N/m")
    cs = _per_axle("suspension_damping", suspension_damping, count, "N s/m")
    kt = _per_axle("tyre_stiffness", tyre_stiffness, count, "N/m", positive=True)
    ct = _per_axle("tyre_damping", tyre_damping, count, "N s/m")
    axle_names = [f"axle{i}" for i in range(count)]
    return assemble_vehicle(
        name,
        bodies=[Body("body", body_mass, pitch_inertia)],
        axles=[Axle(axle, mass) for axle, mass in zip(axle_names, masses)],
        suspensions=[Suspension("body", axle, arm, k, c) for axle, arm, k, c in zip(axle_names, lever_arms, ks, cs)],
        tyres=[Tyre(axle, k, c, position=arm) for axle, arm, k, c in zip(axle_names, lever_arms, kt, ct)],
    )


def two_axle(*, body_mass: float = 4480.0, pitch_inertia: float = 5520.0, axle_masses=(800.0, 710.0),
             suspension_stiffness=(798e3, 798e3), suspension_damping=(46.42e3, 46.42e3),
             tyre_stiffness=(702e3, 702e3), tyre_damping=(1.6e3, 1.6e3),
             axle_distances=(2.6, 3.0)) -> VehicleModel:
    """Two-axle truck, half-car model (paper §4.2, Table 1, Fig. 1b).

    DOFs ``("body", "pitch", "axle0", "axle1")``; axle 0 is the front axle,
    at l1 in front of the centre of gravity, axle 1 at l2 behind it.  With
    :math:`\\psi_1 = [1, l_1, -1, 0]`, :math:`\\psi_2 = [1, -l_2, 0, -1]`:

    .. math::

        m_v = \\mathrm{diag}(m_c, I_c, m_{w1}, m_{w2}), \\quad
        k_v = k_1 \\psi_1\\psi_1^T + k_2 \\psi_2 \\psi_2^T, \\quad
        W_v = [e_3, e_4]

    Table 1's suspension damping (46.42 kN s/m) makes the axles heavily
    over-damped; it is kept as given.

    Parameters
    ----------
    body_mass : float
        m_c, kg; default 4480.
    pitch_inertia : float
        I_c, kg m^2; default 5520.
    axle_masses : float or sequence of 2 floats
        (m_w1, m_w2), kg; default (800, 710).
    suspension_stiffness : float or sequence of 2 floats
        k, N/m; default (798e3, 798e3).
    suspension_damping : float or sequence of 2 floats
        c, N s/m; default (46.42e3, 46.42e3).
    tyre_stiffness : float or sequence of 2 floats
        k_lambda, N/m; default (702e3, 702e3).
    tyre_damping : float or sequence of 2 floats
        c_lambda, N s/m; default (1.6e3, 1.6e3).
    axle_distances : sequence of 2 floats
        (l1, l2): distances from the centre of gravity to the front and the
        rear axle, m (> 0); default (2.6, 3.0).  axle_offsets = [0, l1 + l2].
    """
    distances = _plausible("axle_distances", as_float_array("axle_distances", axle_distances, "m", length=2,
                                                            positive=True), "m")
    return _rigid_body_on_axles(
        "two-axle", body_mass=body_mass, pitch_inertia=pitch_inertia, axle_masses=axle_masses,
        suspension_stiffness=suspension_stiffness, suspension_damping=suspension_damping,
        tyre_stiffness=tyre_stiffness, tyre_damping=tyre_damping,
        lever_arms=(distances[0], -distances[1]))


def three_axle(*, body_mass: float = 17000.0, pitch_inertia: float = 90000.0,
               axle_masses=(700.0, 1100.0, 1100.0), suspension_stiffness=(400e3, 1000e3, 1000e3),
               suspension_damping=(10e3, 20e3, 20e3), tyre_stiffness=(1.75e6, 3.5e6, 3.5e6),
               tyre_damping=(3e3, 6e3, 6e3), axle_distances=(3.5, 1.0, 2.3)) -> VehicleModel:
    """Three-axle rigid truck: body (heave + pitch), a front axle and a tandem rear.

    DOFs ``("body", "pitch", "axle0", "axle1", "axle2")``; each axle has its
    own suspension and tyre (the tandem has no load-sharing walking beam).
    Axle 0 is at ``axle_distances[0]`` in front of the centre of gravity,
    axles 1 and 2 at ``axle_distances[1]`` and ``axle_distances[2]`` behind
    it; axle_offsets = [0, d0 + d1, d0 + d2] (default [0, 4.5, 5.8] m).

    The default values are REPRESENTATIVE, not taken from one publication:
    they were chosen by the vbitools developers to be typical of a loaded
    three-axle (6x4) rigid truck of about 21 t (a 17 t sprung body with a
    radius of gyration of 2.3 m, single tyres at the front and dual tyres on
    the tandem, about 1.75 MN/m per front axle and 3.5 MN/m per rear axle).
    On rigid ground they give body bounce and pitch at 1.31 and 1.88 Hz and
    axle hop at 8.8-10.2 Hz, in the ranges usual for heavy vehicles.  Its
    weights (19.9 t gross; 5.9, 7.8 and 6.1 t per axle; tandem spacing
    1.3 m) are within the limits of Council Directive 96/53/EC, Annex I, for
    a three-axle motor vehicle (a test checks this).  Check the dynamic
    properties against a measured or published vehicle before quantitative
    use.

    Parameters
    ----------
    body_mass : float
        Sprung (body) mass, kg; default 17 000.
    pitch_inertia : float
        Body pitch moment of inertia about its centre of gravity, kg m^2;
        default 90 000.
    axle_masses : float or sequence of 3 floats
        Unsprung masses, kg, front first; default (700, 1100, 1100).
    suspension_stiffness : float or sequence of 3 floats
        N/m; default (400e3, 1000e3, 1000e3).
    suspension_damping : float or sequence of 3 floats
        N s/m; default (10e3, 20e3, 20e3).
    tyre_stiffness : float or sequence of 3 floats
        N/m; default (1.75e6, 3.5e6, 3.5e6).
    tyre_damping : float or sequence of 3 floats
        N s/m; default (3e3, 6e3, 6e3).
    axle_distances : sequence of 3 floats
        Distances from the centre of gravity to the front axle (in front)
        and to the first and the second rear axle (behind), m; all >= 0
        and the second rear axle behind the first; default (3.5, 1.0, 2.3).
    """
    distances = _plausible("axle_distances", as_float_array("axle_distances", axle_distances, "m", length=3,
                                                            nonnegative=True), "m")
    if not distances[1] < distances[2]:
        raise ParameterError(f"axle_distances must put the second rear axle behind the first "
                             f"(axle_distances[1] < axle_distances[2]), got {distances.tolist()!r} m")
    return _rigid_body_on_axles(
        "three-axle", body_mass=body_mass, pitch_inertia=pitch_inertia, axle_masses=axle_masses,
        suspension_stiffness=suspension_stiffness, suspension_damping=suspension_damping,
        tyre_stiffness=tyre_stiffness, tyre_damping=tyre_damping,
        lever_arms=(distances[0], -distances[1], -distances[2]))


def tractor_semitrailer_description(
        *, body_masses=(3200.0, 10000.0), pitch_inertias=(4000.0, 123000.0),
        axle_masses=(550.0, 550.0, 800.0, 800.0, 800.0),
        suspension_stiffness=(6e6, 6e6, 10e6, 10e6, 10e6),
        suspension_damping=(20e3, 20e3, 40e3, 40e3, 40e3),
        tyre_stiffness=(1.75e6, 1.75e6, 3.5e6, 3.5e6, 3.5e6),
        tyre_damping=(5e3, 5e3, 10e3, 10e3, 10e3),
        axle_distances=(1.0, 3.5, 1.2, 2.2, 3.0), fifth_wheel_distances=(4.0, 5.0)) -> VehicleDescription:
    masses = _plausible("body_masses", as_float_array("body_masses", body_masses, "kg", length=2, positive=True),
                        "kg")
    inertias = _plausible("pitch_inertias", as_float_array("pitch_inertias", pitch_inertias, "kg m^2", length=2,
                                                           positive=True), "kg m^2")
    axle_mass = _per_axle("axle_masses", axle_masses, 5, "kg", positive=True)
    ks = _per_axle("suspension_stiffness", suspension_stiffness, 5, "N/m")
    cs = _per_axle("suspension_damping", suspension_damping, 5, "N s/m")
    kt = _per_axle("tyre_stiffness", tyre_stiffness, 5, "N/m", positive=True)
    ct = _per_axle("tyre_damping", tyre_damping, 5, "N s/m")
    d = _plausible("axle_distances", as_float_array("axle_distances", axle_distances, "m", length=5,
                                                    nonnegative=True), "m")
    hitch = _plausible("fifth_wheel_distances", as_float_array("fifth_wheel_distances", fifth_wheel_distances, "m",
                                                               length=2, positive=True), "m")
    if not (d[2] < d[3] < d[4]):
        raise ParameterError(f"axle_distances must put the trailer axles one behind the other "
                             f"(axle_distances[2] < [3] < [4]), got {d.tolist()!r} m")
    trailer_position = -hitch[0] - hitch[1]                   # tractor centre of gravity at 0
    arms = (d[0], -d[1], -d[2], -d[3], -d[4])
    carriers = ("tractor", "tractor", "trailer", "trailer", "trailer")
    origin = {"tractor": 0.0, "trailer": trailer_position}
    axles = tuple(Axle(f"axle{i}", axle_mass[i]) for i in range(5))
    return VehicleDescription(
        name="tractor-semitrailer",
        bodies=(Body("tractor", masses[0], inertias[0], 0.0), Body("trailer", masses[1], inertias[1], trailer_position)),
        axles=axles,
        suspensions=tuple(Suspension(carriers[i], f"axle{i}", arms[i], ks[i], cs[i]) for i in range(5)),
        tyres=tuple(Tyre(f"axle{i}", kt[i], ct[i], position=origin[carriers[i]] + arms[i]) for i in range(5)),
        hinges=(Hinge(("tractor", "trailer"), -hitch[0]),))


def tractor_semitrailer(**params) -> VehicleModel:
    """Five-axle tractor-semitrailer: two bodies hinged at the fifth wheel (half-vehicle model).

    The tractor (heave, pitch) has a steer axle ``axle0`` at
    ``axle_distances[0]`` in front of its centre of gravity and a drive axle
    ``axle1`` at ``axle_distances[1]`` behind it; the semitrailer (pitch; its
    heave follows from the joint) carries a tridem ``axle2``-``axle4`` at
    ``axle_distances[2:]`` behind ITS centre of gravity.  The fifth wheel is
    ``fifth_wheel_distances[0]`` behind the tractor's centre of gravity and
    ``fifth_wheel_distances[1]`` in front of the trailer's: a :class:`Hinge`,

    .. math:: z_{trailer} = z_{tractor} - d_{t}\\,\\theta_{tractor} + d_{s}\\,\\theta_{trailer}.

    DOFs ``("tractor", "tractor_pitch", "trailer_pitch", "axle0", ...,
    "axle4")``; default axle offsets [0, 4.5, 11.2, 12.2, 13.0] m.

    The default values are the "Truck 2-3" (two axles on the tractor, three
    on the semitrailer) example inputs of D. Cantero's vehicle-bridge
    interaction code VBI_DC_v2019, as published in the input script
    ``A01_VBI_input_and_run.m`` of the public repository
    github.com/rakehsaleem/VBI_BridgeProject: body masses, inertias, tyre and
    suspension stiffness, tyre damping and geometry from its stand-alone
    example, axle masses and suspension damping from its active ("fleet")
    input, whose body masses are read from elsewhere.  They were copied
    from that input file, not checked against a measured vehicle.  The
    joint, not the trailer's heave, is a DOF there too.

    Parameters
    ----------
    body_masses : sequence of 2 floats
        (tractor, semitrailer) sprung masses, kg; default (3200, 10000).
    pitch_inertias : sequence of 2 floats
        Pitch moments of inertia about each body's centre of gravity,
        kg m^2; default (4000, 123000).
    axle_masses : float or sequence of 5 floats
        kg, front first; default (550, 550, 800, 800, 800).
    suspension_stiffness : float or sequence of 5 floats
        N/m; default (6e6, 6e6, 10e6, 10e6, 10e6).
    suspension_damping : float or sequence of 5 floats
        N s/m; default (20e3, 20e3, 40e3, 40e3, 40e3).
    tyre_stiffness : float or sequence of 5 floats
        N/m; default (1.75e6, 1.75e6, 3.5e6, 3.5e6, 3.5e6).
    tyre_damping : float or sequence of 5 floats
        N s/m; default (5e3, 5e3, 10e3, 10e3, 10e3).
    axle_distances : sequence of 5 floats
        m: steer axle in front of the tractor's centre of gravity, drive
        axle behind it, then the three trailer axles behind the trailer's
        centre of gravity (increasing); default (1.0, 3.5, 1.2, 2.2, 3.0).
    fifth_wheel_distances : sequence of 2 floats
        m: the joint behind the tractor's and in front of the trailer's
        centre of gravity (> 0); default (4.0, 5.0).

    Returns
    -------
    VehicleModel
    """
    return tractor_semitrailer_description(**params).assemble()


def three_axle_walking_beam_description(
        *, body_mass: float = 16000.0, pitch_inertia: float = 90000.0, beam_mass: float = 300.0,
        beam_pitch_inertia: float = 45.0, axle_masses=(700.0, 1100.0, 1100.0),
        suspension_stiffness=(400e3, 1000e3, 1000e3), suspension_damping=(10e3, 20e3, 20e3),
        tyre_stiffness=(1.75e6, 3.5e6, 3.5e6), tyre_damping=(3e3, 6e3, 6e3),
        front_axle_distance: float = 3.5, beam_pivot_distance: float = 1.65,
        beam_half_length: float = 0.65) -> VehicleDescription:
    front = _plausible("front_axle_distance", check_positive("front_axle_distance", front_axle_distance, "m"), "m")
    pivot = _plausible("beam_pivot_distance", check_positive("beam_pivot_distance", beam_pivot_distance, "m"), "m")
    half = _plausible("beam_half_length", check_positive("beam_half_length", beam_half_length, "m"), "m")
    axle_mass = _per_axle("axle_masses", axle_masses, 3, "kg", positive=True)
    ks = _per_axle("suspension_stiffness", suspension_stiffness, 3, "N/m")
    cs = _per_axle("suspension_damping", suspension_damping, 3, "N s/m")
    kt = _per_axle("tyre_stiffness", tyre_stiffness, 3, "N/m", positive=True)
    ct = _per_axle("tyre_damping", tyre_damping, 3, "N s/m")
    positions = (front, -pivot + half, -pivot - half)
    return VehicleDescription(
        name="three-axle-walking-beam",
        bodies=(Body("body", body_mass, pitch_inertia, 0.0), Body("beam", beam_mass, beam_pitch_inertia, -pivot)),
        axles=tuple(Axle(f"axle{i}", axle_mass[i]) for i in range(3)),
        suspensions=(Suspension("body", "axle0", front, ks[0], cs[0]),
                     Suspension("beam", "axle1", half, ks[1], cs[1]),
                     Suspension("beam", "axle2", -half, ks[2], cs[2])),
        tyres=tuple(Tyre(f"axle{i}", kt[i], ct[i], position=positions[i]) for i in range(3)),
        hinges=(Hinge(("body", "beam"), -pivot),))


def three_axle_walking_beam(**params) -> VehicleModel:
    """Three-axle rigid truck whose tandem is carried by a walking beam (load-sharing bogie).

    The body (heave, pitch) carries the steer axle ``axle0`` at
    ``front_axle_distance`` in front of its centre of gravity on its own
    suspension.  The walking beam is a second body, pinned at its centre
    (the trunnion, a :class:`Hinge` ``beam_pivot_distance`` behind the
    body's centre of gravity) so that it pitches freely; ``axle1`` and
    ``axle2`` hang from its ends, ``beam_half_length`` in front of and
    behind the pivot.  The beam's heave follows from the joint; DOFs
    ``("body", "body_pitch", "beam_pitch", "axle0", "axle1", "axle2")``.
    Statically the beam is a balance: the two tandem axles carry the same
    suspension load whatever the road under them.

    The default values are REPRESENTATIVE, chosen by the vbitools
    developers (no published walking-beam parameter set could be verified
    when this preset was written): the body, axles, suspensions and tyres
    are those of :func:`three_axle` with 1000 kg of the body moved into a
    300 kg beam (two 1.3 m beams, one per side, with a uniform-bar inertia
    m L^2/12 ~ 45 kg m^2) and the rest removed; the tandem spread (1.3 m)
    and its position (centre 1.65 m behind the centre of gravity) are those
    of :func:`three_axle`.  Check them against a measured vehicle before
    quantitative use.

    Parameters
    ----------
    body_mass : float
        Sprung mass of the body (without the beam), kg; default 16 000.
    pitch_inertia : float
        Body pitch inertia about its centre of gravity, kg m^2; default 90 000.
    beam_mass : float
        Mass of the walking beam(s), kg; default 300.
    beam_pitch_inertia : float
        Pitch inertia of the beam about its pivot, kg m^2; default 45.
    axle_masses : float or sequence of 3 floats
        kg, front first; default (700, 1100, 1100).
    suspension_stiffness : float or sequence of 3 floats
        N/m: front suspension, then the two beam-end springs; default
        (400e3, 1000e3, 1000e3).
    suspension_damping : float or sequence of 3 floats
        N s/m; default (10e3, 20e3, 20e3).
    tyre_stiffness : float or sequence of 3 floats
        N/m; default (1.75e6, 3.5e6, 3.5e6).
    tyre_damping : float or sequence of 3 floats
        N s/m; default (3e3, 6e3, 6e3).
    front_axle_distance : float
        Steer axle in front of the body's centre of gravity, m; default 3.5.
    beam_pivot_distance : float
        Beam pivot behind the body's centre of gravity, m; default 1.65.
    beam_half_length : float
        Distance from the pivot to each tandem axle, m; default 0.65.

    Returns
    -------
    VehicleModel
    """
    return three_axle_walking_beam_description(**params).assemble()


def _share_parameters(preset: Callable[..., VehicleModel], description: Callable[..., VehicleDescription]) -> None:
    """Give ``preset(**params)`` the signature of its description function, and that function the
    Parameters section of the preset's docstring (one list of keywords, documented once)."""
    signature = inspect.signature(description)
    preset.__signature__ = signature.replace(return_annotation=VehicleModel)
    doc = inspect.getdoc(preset) or ""
    parameters = doc[doc.index("Parameters\n"):doc.index("Returns\n")]
    description.__doc__ = (f"The :class:`VehicleDescription` of :func:`{preset.__name__}`.\n\n{parameters}"
                           "Returns\n-------\nVehicleDescription\n")


_share_parameters(tractor_semitrailer, tractor_semitrailer_description)
_share_parameters(three_axle_walking_beam, three_axle_walking_beam_description)


PRESETS: dict[str, Callable[..., VehicleModel]] = {
    "moving-force": moving_force,
    "sprung-mass": sprung_mass,
    "quarter-car": quarter_car,
    "two-axle": two_axle,
    "three-axle": three_axle,
    "tractor-semitrailer": tractor_semitrailer,
    "three-axle-walking-beam": three_axle_walking_beam,
}

#: Presets built from a :class:`VehicleDescription` (their description functions take the same keywords).
PRESET_DESCRIPTIONS: dict[str, Callable[..., VehicleDescription]] = {
    "tractor-semitrailer": tractor_semitrailer_description,
    "three-axle-walking-beam": three_axle_walking_beam_description,
}


def vehicle_from_preset(name: str, /, **params) -> VehicleModel:
    """Build a preset vehicle by name.

    Parameters
    ----------
    name : str
        One of the keys of :data:`PRESETS`, or ``"generic"``.
    **params
        Keyword parameters of the preset function (units as documented
        there); for ``"generic"`` the keys of a generic ``[vehicle]`` table
        (:func:`vbitools.vehicle_description.vehicle_description_from_mapping`).

    Raises
    ------
    ValueError
        Unknown preset name or parameter.
    """
    if name == "generic":
        from vbitools.vehicle_description import vehicle_description_from_mapping

        return vehicle_description_from_mapping({"model": "generic", **params}).assemble()
    if name not in PRESETS:
        raise ParameterError(f"vehicle preset must be one of {', '.join(PRESETS)} or generic; got {name!r}")
    factory = PRESETS[name]
    accepted = [p for p in inspect.signature(factory).parameters]
    unknown = sorted(set(params) - set(accepted))
    if unknown:
        raise ParameterError(f"unknown parameter(s) {unknown!r} for vehicle preset {name!r}; "
                             f"accepted: {', '.join(accepted)}")
    return factory(**params)
