"""The assembled vehicle: :class:`VehicleModel`, the matrices of the vehicle equation of motion.

See :mod:`vbitools.physics.vehicles` for the equation (Eq. 1 of the method paper, "A generalized
contact point response estimation via on-board sensing") and the sign conventions.
"""

from __future__ import annotations


import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.linalg

from vbitools._validation import as_float_array, check_nonnegative, read_only
from vbitools.errors import ParameterError
from vbitools.physics.vehicles.components import _check_name

#: Relative tolerance of the symmetry and semi-definiteness checks.
_MATRIX_RTOL = 1e-9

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


