"""Euler–Bernoulli finite-element model of the bridge.

The bridge is a straight prismatic Euler–Bernoulli beam divided into equal
two-node Hermite cubic elements with a consistent mass matrix.  Each node
carries two degrees of freedom (DOFs), the vertical displacement ``w`` (m,
positive upward) and the rotation ``theta = dw/dx`` (rad).  The *full* DOF
vector is ``[w0, theta0, w1, theta1, ...]``; supports remove DOFs (pinned:
``w``; fixed: ``w`` and ``theta``) or add a vertical spring, and every matrix
and vector returned here refers to the *free* DOFs only, in the order of
:attr:`BridgeModel.free_dofs`.

This module gives the bridge matrices :math:`m_b, c_b, k_b` of Eq. (2) of the
paper, its modes, Rayleigh damping, and the Hermite shape functions
:math:`N(x), N'(x), N''(x)` that form the columns of the contact direction
matrix :math:`W_b` and its derivatives in Eqs. (6)–(8).

References
----------
.. [1] J. S. Przemieniecki, *Theory of Matrix Structural Analysis*,
   McGraw-Hill, 1968 (Dover 1985), §5.6 and §11.3 (beam stiffness and
   consistent mass matrices).
.. [2] R. W. Clough and J. Penzien, *Dynamics of Structures*, 2nd ed.,
   McGraw-Hill, 1993, §12-5 (Rayleigh damping).
.. [3] R. D. Blevins, *Formulas for Natural Frequency and Mode Shape*,
   Van Nostrand Reinhold, 1979, Table 8-1 (beam frequencies).
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass
from functools import cached_property
from typing import Literal

import numpy as np
import scipy.linalg

from vbitools._validation import (
    available_memory,
    check_choice,
    check_finite,
    check_nonnegative,
    check_positive,
    read_only,
)
from vbitools.errors import ParameterError, ResourceLimitError

__all__ = ["Support", "SUPPORT_KINDS", "Damage", "BridgeModel", "DENSE_WORKSPACE", "available_memory",
           "REFERENCE_TEMPERATURE", "MODULUS_TEMPERATURE_COEFFICIENT"]

#: Dense ``n_dofs x n_dofs`` float64 arrays held at once, at the peak, while the
#: matrices are assembled and the modes solved (full and free M and K, the
#: Cholesky factor, C^-1 M C^-T, eigenvectors, LAPACK workspace, shapes, damping).
DENSE_WORKSPACE = 12

SUPPORT_KINDS: tuple[str, ...] = ("pinned", "fixed", "spring")
"""Allowed values of :attr:`Support.kind`."""

# Relative tolerance for a support position to count as lying on a node.
_NODE_TOLERANCE = 1e-9

#: Temperature at which ``flexural_rigidity`` holds, deg C.
REFERENCE_TEMPERATURE = 20.0
#: Default relative change of the elastic modulus per deg C, 1/deg C: E(T) = E(T_ref) (1 + c (T - T_ref)).
#: The order reported for concrete bridges (frequencies falling by about 0.1-0.3 % per deg C above
#: freezing, i.e. a modulus falling by 0.2-0.6 %); a documented choice, not a property of any one
#: bridge: set ``modulus_temperature_coefficient`` from the bridge's own records.
MODULUS_TEMPERATURE_COEFFICIENT = -0.004


@dataclass(frozen=True)
class Support:
    """A support of the bridge at a node.

    Parameters
    ----------
    position : float
        Distance of the support from the left end of the bridge, m.  It must
        coincide with a node of the mesh (within ``1e-9 * length``); this is
        checked by :class:`BridgeModel`.
    kind : {"pinned", "fixed", "spring"}
        ``"pinned"`` removes the vertical displacement ``w`` of the node,
        ``"fixed"`` removes ``w`` and the rotation ``theta``, ``"spring"``
        adds a vertical spring of stiffness ``stiffness`` between the node
        and the ground (both DOFs stay free).
    stiffness : float
        Vertical spring stiffness, N/m.  Must be positive for
        ``kind="spring"`` and zero otherwise.
    """

    position: float
    kind: Literal["pinned", "fixed", "spring"] = "pinned"
    stiffness: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", check_nonnegative("position", self.position, "m"))
        check_choice("kind", self.kind, SUPPORT_KINDS)
        if self.kind == "spring":
            stiffness = check_positive("stiffness", self.stiffness, "N/m")
        else:
            stiffness = check_nonnegative("stiffness", self.stiffness, "N/m")
            if stiffness != 0.0:
                raise ParameterError(
                    f"stiffness applies only to kind='spring'; got {self.stiffness!r} N/m "
                    f"for kind={self.kind!r}"
                )
        object.__setattr__(self, "stiffness", stiffness)


@dataclass(frozen=True)
class Damage:
    r"""A local loss of flexural rigidity (a crack zone, corrosion, a damaged girder).

    Parameters
    ----------
    position : float
        Centre of the damaged zone, m from the left end of the bridge.
    length : float
        Length of the zone, m (> 0).  The zone must lie on the bridge.
    stiffness_loss : float
        Fraction of EI lost over the zone, in [0, 1): ``0.1`` leaves 90 % of
        the rigidity there.

    Notes
    -----
    Each element gets the rigidity averaged over its length,
    :math:`EI_e = EI\,(1 - \delta\,\ell_e / h)` with :math:`\ell_e` the
    part of the element inside the zone: exact for zones whose ends lie on
    nodes, a smeared approximation otherwise (refine the mesh, or put the
    zone's ends on nodes).
    """

    position: float
    length: float
    stiffness_loss: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", check_finite("damage position", self.position, "m"))
        object.__setattr__(self, "length", check_positive("damage length", self.length, "m"))
        loss = check_finite("damage stiffness_loss", self.stiffness_loss, "(fraction of EI)")
        if not 0.0 <= loss < 1.0:
            raise ParameterError(f"damage stiffness_loss must lie in [0, 1) (fraction of EI), got {self.stiffness_loss!r}")
        object.__setattr__(self, "stiffness_loss", loss)

    @property
    def start(self) -> float:
        """Left end of the zone, m."""
        return self.position - 0.5 * self.length

    @property
    def end(self) -> float:
        """Right end of the zone, m."""
        return self.position + 0.5 * self.length


@dataclass(frozen=True)
class BridgeModel:
    r"""Euler–Bernoulli beam bridge discretised with Hermite cubic elements.

    Parameters
    ----------
    length : float
        Total length of the beam, m.
    mass_per_length : float
        Mass per unit length :math:`\bar m`, kg/m.
    flexural_rigidity : float
        Flexural rigidity :math:`EI`, N m^2.
    damping_ratio : float
        Rayleigh damping ratio :math:`\zeta`, held exactly on the two modes
        ``damping_modes``; in [0, 1), dimensionless.  Zero gives ``C = 0``.
    elements : int
        Number of equal beam elements, >= 1.
    supports : tuple of Support, optional
        Supports, each at a node.  ``None`` (the default) means simply
        supported: pinned at 0 and at ``length``.  ``None`` is kept as given
        (not replaced by explicit supports) so that
        ``dataclasses.replace(bridge, length=...)`` stays simply supported.
    damping_modes : tuple of int
        The two distinct 1-based mode numbers on which the Rayleigh damping
        is fitted, each <= the number of free DOFs.
    damage : tuple of Damage
        Local losses of flexural rigidity (default none); zones may overlap,
        their losses then multiply.
    temperature : float or None
        Temperature of the bridge, deg C; None (the default) means
        ``reference_temperature``.  The elastic modulus, and so every
        element's EI, is scaled by
        :math:`1 + c\,(T - T_{ref})` with ``c`` =
        ``modulus_temperature_coefficient``.
    modulus_temperature_coefficient : float
        ``c``, 1/deg C (default :data:`MODULUS_TEMPERATURE_COEFFICIENT`).
    reference_temperature : float
        :math:`T_{ref}`, deg C, at which ``flexural_rigidity`` holds (default
        :data:`REFERENCE_TEMPERATURE`).

    Notes
    -----
    Element stiffness and consistent mass matrices for an element of length
    :math:`h` with local DOFs :math:`[w_1, \theta_1, w_2, \theta_2]`
    ([1]_, §5.6 and §11.3):

    .. math::

        k_e = \frac{EI}{h^3}\begin{bmatrix}
            12 & 6h & -12 & 6h \\ 6h & 4h^2 & -6h & 2h^2 \\
            -12 & -6h & 12 & -6h \\ 6h & 2h^2 & -6h & 4h^2 \end{bmatrix},
        \qquad
        m_e = \frac{\bar m h}{420}\begin{bmatrix}
            156 & 22h & 54 & -13h \\ 22h & 4h^2 & 13h & -3h^2 \\
            54 & 13h & 156 & -22h \\ -13h & -3h^2 & -22h & 4h^2 \end{bmatrix}.

    Rayleigh damping :math:`C = \alpha M + \beta K` gives the modal damping
    ratio :math:`\zeta_n = \alpha/(2\omega_n) + \beta\omega_n/2`; holding
    :math:`\zeta` on modes :math:`i, j` gives ([2]_, §12-5)

    .. math::

        \alpha = \frac{2\zeta\,\omega_i\omega_j}{\omega_i + \omega_j}, \qquad
        \beta = \frac{2\zeta}{\omega_i + \omega_j}.

    Rigid-body motion :math:`w = a + b x` is removed if and only if there is
    a fixed support, or vertical restraints (pinned or spring) at two or more
    distinct nodes.

    All matrices are dense, read-only numpy arrays over the free DOFs; copy
    them before modifying.

    References
    ----------
    .. [1] J. S. Przemieniecki, *Theory of Matrix Structural Analysis*,
       McGraw-Hill, 1968, §5.6 and §11.3.
    .. [2] R. W. Clough and J. Penzien, *Dynamics of Structures*, 2nd ed.,
       McGraw-Hill, 1993, §12-5.

    Examples
    --------
    >>> bridge = BridgeModel(length=30.0, mass_per_length=36e3, flexural_rigidity=205e9)
    >>> bridge.natural_frequencies(3).round(3)
    array([ 4.165, 16.66 , 37.484])
    """

    length: float
    mass_per_length: float
    flexural_rigidity: float
    damping_ratio: float = 0.02
    elements: int = 30
    supports: tuple[Support, ...] | None = None
    damping_modes: tuple[int, int] = (1, 2)
    damage: tuple[Damage, ...] = ()
    temperature: float | None = None
    modulus_temperature_coefficient: float = MODULUS_TEMPERATURE_COEFFICIENT
    reference_temperature: float = REFERENCE_TEMPERATURE

    def __post_init__(self) -> None:
        set_field = object.__setattr__
        set_field(self, "length", check_positive("length", self.length, "m"))
        set_field(self, "mass_per_length", check_positive("mass_per_length", self.mass_per_length, "kg/m"))
        set_field(self, "flexural_rigidity",
                  check_positive("flexural_rigidity", self.flexural_rigidity, "N m^2"))
        damping_ratio = check_finite("damping_ratio", self.damping_ratio, "(dimensionless)")
        if not 0.0 <= damping_ratio < 1.0:
            raise ParameterError(
                f"damping_ratio must lie in [0, 1) (dimensionless), got {self.damping_ratio!r}"
            )
        set_field(self, "damping_ratio", damping_ratio)
        if isinstance(self.elements, bool) or not isinstance(self.elements, numbers.Integral) \
                or self.elements < 1:
            raise ParameterError(f"elements must be an integer >= 1, got {self.elements!r}")
        set_field(self, "elements", int(self.elements))
        if self.supports is not None:
            try:
                supports = tuple(self.supports)
            except TypeError:
                raise ParameterError(
                    f"supports must be a sequence of Support or None, got {self.supports!r}"
                ) from None
            for index, support in enumerate(supports):
                if not isinstance(support, Support):
                    raise ParameterError(f"supports[{index}] must be a Support, got {support!r}")
            set_field(self, "supports", supports)
        self._check_damage_and_temperature()
        # Checks node positions, duplicates and rigid-body restraint.
        self._support_nodes  # noqa: B018
        if self.n_dofs < 2:
            raise ParameterError(
                f"elements={self.elements} leaves {self.n_dofs} free DOF(s) with these supports; "
                "at least 2 are needed (use more elements)"
            )
        self._check_damping_modes()
        self._check_memory()

    def _check_damage_and_temperature(self) -> None:
        set_field = object.__setattr__
        try:
            damage = tuple(self.damage)
        except TypeError:
            raise ParameterError(f"damage must be a sequence of Damage, got {self.damage!r}") from None
        for index, zone in enumerate(damage):
            if not isinstance(zone, Damage):
                raise ParameterError(f"damage[{index}] must be a Damage, got {zone!r}")
            tolerance = _NODE_TOLERANCE * self.length
            if zone.start < -tolerance or zone.end > self.length + tolerance:
                raise ParameterError(f"damage[{index}] spans {zone.start:g} to {zone.end:g} m, beyond the bridge "
                                     f"(0 to {self.length:g} m)")
        set_field(self, "damage", damage)
        set_field(self, "modulus_temperature_coefficient",
                  check_finite("modulus_temperature_coefficient", self.modulus_temperature_coefficient, "1/deg C"))
        set_field(self, "reference_temperature",
                  check_finite("reference_temperature", self.reference_temperature, "deg C"))
        if self.temperature is not None:
            set_field(self, "temperature", check_finite("temperature", self.temperature, "deg C"))
        if self.modulus_factor <= 0.0:
            raise ParameterError(f"temperature = {self.temperature!r} deg C with modulus_temperature_coefficient = "
                                 f"{self.modulus_temperature_coefficient!r} 1/deg C leaves no stiffness "
                                 f"(modulus factor {self.modulus_factor:g})")

    @property
    def modulus_factor(self) -> float:
        """Elastic modulus at ``temperature`` over that at ``reference_temperature``, 1 + c (T - T_ref)."""
        if self.temperature is None:
            return 1.0
        return 1.0 + self.modulus_temperature_coefficient * (self.temperature - self.reference_temperature)

    @cached_property
    def element_rigidity(self) -> np.ndarray:
        """Flexural rigidity of each element, N m^2, shape ``(elements,)``: EI with temperature and damage."""
        h = self.element_length
        left = np.arange(self.elements) * h
        factors = np.full(self.elements, self.modulus_factor)
        for zone in self.damage:
            inside = np.clip(np.minimum(left + h, zone.end) - np.maximum(left, zone.start), 0.0, h)
            factors *= 1.0 - zone.stiffness_loss * inside / h
        return read_only(self.flexural_rigidity * factors, dtype=None, copy=False)

    @property
    def memory_estimate(self) -> int:
        """Peak memory of assembling the matrices and solving the modes, bytes.

        .. math:: 8\\,N_w\\,n_{dofs}^2

        with :math:`N_w` = :data:`DENSE_WORKSPACE` dense float64 arrays.
        """
        return 8 * DENSE_WORKSPACE * self.n_full_dofs ** 2

    def _check_memory(self) -> None:
        """Refuse, before allocating anything, a mesh whose dense matrices cannot fit in memory."""
        available = available_memory()
        needed = self.memory_estimate
        if available is not None and needed > available:
            raise ResourceLimitError(
                f"bridge.elements = {self.elements} needs about {needed / 2**30:.1f} GiB for its dense "
                f"matrices and modes ({self.n_full_dofs} DOFs), more than the {available / 2**30:.1f} GiB "
                f"available; use fewer elements (a few hundred resolve the first modes far below 0.1 %)")

    # ------------------------------------------------------------------ mesh
    @cached_property
    def node_positions(self) -> np.ndarray:
        """Node positions from the left end, m, shape ``(elements + 1,)``."""
        return read_only(np.linspace(0.0, self.length, self.elements + 1), dtype=None, copy=False)

    @cached_property
    def element_length(self) -> float:
        """Length of one element, m."""
        return self.length / self.elements

    @cached_property
    def effective_supports(self) -> tuple[Support, ...]:
        """The supports in use: ``supports``, or pinned at 0 and ``length`` if ``None``."""
        if self.supports is None:
            return (Support(0.0, "pinned"), Support(self.length, "pinned"))
        return self.supports

    @cached_property
    def _support_nodes(self) -> tuple[tuple[int, Support], ...]:
        """``(node index, support)`` pairs, validated."""
        spacing = self.length / self.elements
        tolerance = _NODE_TOLERANCE * self.length
        result: list[tuple[int, Support]] = []
        used: dict[int, int] = {}
        for index, support in enumerate(self.effective_supports):
            label = f"supports[{index}].position"
            if support.position > self.length + tolerance:
                raise ParameterError(
                    f"{label} must lie on the bridge [0, {self.length!r}] m, "
                    f"got {support.position!r} m"
                )
            node = int(round(support.position / spacing))
            node = min(max(node, 0), self.elements)
            if abs(node * spacing - support.position) > tolerance:
                raise ParameterError(
                    f"{label} must coincide with a node (node spacing {spacing!r} m, "
                    f"nearest node at {node * spacing!r} m), got {support.position!r} m"
                )
            if node in used:
                raise ParameterError(
                    f"{label} duplicates supports[{used[node]}] at node {node} "
                    f"({node * spacing!r} m); got {support.position!r} m"
                )
            used[node] = index
            result.append((node, support))
        fixed = any(support.kind == "fixed" for _, support in result)
        if not fixed and len(result) < 2:
            raise ParameterError(
                "supports must prevent rigid-body motion: give a fixed support, or pinned/spring "
                f"supports at two or more nodes; got {self.effective_supports!r}"
            )
        return tuple(result)

    def _check_damping_modes(self) -> None:
        modes = self.damping_modes
        try:
            modes = tuple(modes)
        except TypeError:
            raise ParameterError(f"damping_modes must be two mode numbers, got {modes!r}") from None
        if len(modes) != 2 or any(
            isinstance(mode, bool) or not isinstance(mode, numbers.Integral) for mode in modes
        ):
            raise ParameterError(f"damping_modes must be two integer mode numbers, got {self.damping_modes!r}")
        modes = (int(modes[0]), int(modes[1]))
        if modes[0] == modes[1] or min(modes) < 1 or max(modes) > self.n_dofs:
            raise ParameterError(
                f"damping_modes must be two distinct 1-based mode numbers <= {self.n_dofs} "
                f"(the number of free DOFs), got {self.damping_modes!r}"
            )
        object.__setattr__(self, "damping_modes", modes)

    # ------------------------------------------------------------------ DOFs
    @cached_property
    def n_full_dofs(self) -> int:
        """Number of DOFs before constraints, ``2 * (elements + 1)``."""
        return 2 * (self.elements + 1)

    @cached_property
    def free_dofs(self) -> np.ndarray:
        """Indices of the free DOFs in the full vector ``[w0, th0, w1, th1, ...]``, ascending."""
        constrained = np.zeros(self.n_full_dofs, dtype=bool)
        for node, support in self._support_nodes:
            if support.kind in ("pinned", "fixed"):
                constrained[2 * node] = True
            if support.kind == "fixed":
                constrained[2 * node + 1] = True
        return read_only(np.flatnonzero(~constrained), dtype=None, copy=False)

    @cached_property
    def n_dofs(self) -> int:
        """Number of free DOFs (size of every matrix returned)."""
        return int(self.free_dofs.size)

    @cached_property
    def _full_to_free(self) -> np.ndarray:
        """Map from a full DOF index to its free index, -1 where constrained."""
        mapping = np.full(self.n_full_dofs, -1, dtype=np.intp)
        mapping[self.free_dofs] = np.arange(self.n_dofs)
        return mapping

    @cached_property
    def _element_full_dofs(self) -> np.ndarray:
        """Full DOF indices of each element, shape ``(elements, 4)``."""
        first = 2 * np.arange(self.elements)
        return first[:, None] + np.arange(4)[None, :]

    @cached_property
    def _element_free_dofs(self) -> np.ndarray:
        """Free DOF indices of each element, -1 where constrained, shape ``(elements, 4)``."""
        return read_only(self._full_to_free[self._element_full_dofs], dtype=None, copy=False)

    # -------------------------------------------------------------- matrices
    @cached_property
    def element_stiffness_matrix(self) -> np.ndarray:
        """Element stiffness matrix :math:`k_e` (Przemieniecki 1968, §5.6), N/m etc., shape (4, 4)."""
        h = self.element_length
        matrix = np.array([
            [12.0, 6.0 * h, -12.0, 6.0 * h],
            [6.0 * h, 4.0 * h * h, -6.0 * h, 2.0 * h * h],
            [-12.0, -6.0 * h, 12.0, -6.0 * h],
            [6.0 * h, 2.0 * h * h, -6.0 * h, 4.0 * h * h],
        ]) * (self.flexural_rigidity / h**3)
        return read_only(matrix, dtype=None, copy=False)

    @cached_property
    def element_mass_matrix(self) -> np.ndarray:
        """Consistent element mass matrix :math:`m_e` (Przemieniecki 1968, §11.3), kg etc., shape (4, 4)."""
        h = self.element_length
        matrix = np.array([
            [156.0, 22.0 * h, 54.0, -13.0 * h],
            [22.0 * h, 4.0 * h * h, 13.0 * h, -3.0 * h * h],
            [54.0, 13.0 * h, 156.0, -22.0 * h],
            [-13.0 * h, -3.0 * h * h, -22.0 * h, 4.0 * h * h],
        ]) * (self.mass_per_length * h / 420.0)
        return read_only(matrix, dtype=None, copy=False)

    def _assemble(self, element_matrix: np.ndarray, scale: np.ndarray | None = None) -> np.ndarray:
        """Assemble element matrices (``element_matrix`` times ``scale[e]`` for element e) into the full matrix."""
        full = np.zeros((self.n_full_dofs, self.n_full_dofs))
        dofs = self._element_full_dofs
        matrices = np.broadcast_to(element_matrix, (self.elements, 4, 4))
        if scale is not None:
            matrices = matrices * scale[:, None, None]
        np.add.at(full, (dofs[:, :, None], dofs[:, None, :]), matrices)
        return full

    @cached_property
    def mass_matrix(self) -> np.ndarray:
        """Mass matrix :math:`m_b` of Eq. (2) over the free DOFs, shape ``(n_dofs, n_dofs)``."""
        full = self._assemble(self.element_mass_matrix)
        return read_only(full[np.ix_(self.free_dofs, self.free_dofs)], dtype=None, copy=False)

    @cached_property
    def stiffness_matrix(self) -> np.ndarray:
        """Stiffness matrix :math:`k_b` of Eq. (2) over the free DOFs, with spring supports."""
        # k_e is that of the nominal EI; each element's is scaled to its own rigidity (damage, temperature).
        scale = self.element_rigidity / self.flexural_rigidity
        full = self._assemble(self.element_stiffness_matrix, None if np.all(scale == 1.0) else scale)
        for node, support in self._support_nodes:
            if support.kind == "spring":
                full[2 * node, 2 * node] += support.stiffness
        return read_only(full[np.ix_(self.free_dofs, self.free_dofs)], dtype=None, copy=False)

    @cached_property
    def rayleigh_coefficients(self) -> tuple[float, float]:
        r"""Rayleigh coefficients ``(alpha, beta)``, 1/s and s: :math:`C = \alpha M + \beta K`.

        .. math::

            \alpha = \frac{2\zeta\,\omega_i\omega_j}{\omega_i + \omega_j}, \qquad
            \beta = \frac{2\zeta}{\omega_i + \omega_j}

        with :math:`\omega_i, \omega_j` the angular frequencies of
        ``damping_modes`` (Clough & Penzien, §12-5).
        """
        if self.damping_ratio == 0.0:
            return (0.0, 0.0)
        omega = self._eigen[0]
        omega_i, omega_j = omega[self.damping_modes[0] - 1], omega[self.damping_modes[1] - 1]
        alpha = 2.0 * self.damping_ratio * omega_i * omega_j / (omega_i + omega_j)
        beta = 2.0 * self.damping_ratio / (omega_i + omega_j)
        return (float(alpha), float(beta))

    @cached_property
    def damping_matrix(self) -> np.ndarray:
        """Rayleigh damping matrix :math:`c_b = \\alpha m_b + \\beta k_b` of Eq. (2), N s/m etc."""
        alpha, beta = self.rayleigh_coefficients
        return read_only(alpha * self.mass_matrix + beta * self.stiffness_matrix, dtype=None, copy=False)

    # ----------------------------------------------------------------- modes
    @cached_property
    def _eigen(self) -> tuple[np.ndarray, np.ndarray]:
        omega, shapes = _flexibility_eigen(self.stiffness_matrix, self.mass_matrix)
        # Deterministic sign: the first clearly non-zero displacement DOF is positive.
        is_w = (self.free_dofs % 2) == 0
        w_part = np.abs(shapes[is_w]) if np.any(is_w) else np.abs(shapes)
        significant = w_part > 1e-6 * w_part.max(axis=0, keepdims=True)
        first = np.argmax(significant, axis=0)
        source = shapes[is_w] if np.any(is_w) else shapes
        signs = np.sign(source[first, np.arange(shapes.shape[1])])
        signs[signs == 0.0] = 1.0
        shapes = shapes * signs
        return read_only(omega, dtype=None, copy=False), read_only(shapes, dtype=None, copy=False)

    def modes(self, count: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        r"""Natural angular frequencies and mass-normalised mode shapes, ascending.

        Solves :math:`k_b \phi = \omega^2 m_b \phi` in its flexibility form
        (see :func:`_flexibility_eigen`, accurate for the low modes of fine
        meshes); the shapes satisfy :math:`\Phi^T m_b \Phi = I`.  The sign of each shape is chosen so
        that its first clearly non-zero displacement DOF (from the left) is
        positive.

        Parameters
        ----------
        count : int, optional
            Number of modes, 1 <= count <= n_dofs; ``None`` gives all.

        Returns
        -------
        angular_frequencies : ndarray, shape (count,)
            rad/s, ascending.
        shapes : ndarray, shape (n_dofs, count)
            Mass-normalised mode shapes over the free DOFs, 1/sqrt(kg).
        """
        count = self._check_count(count)
        omega, shapes = self._eigen
        return omega[:count].copy(), shapes[:, :count].copy()

    def natural_frequencies(self, count: int | None = 5) -> np.ndarray:
        r"""Natural frequencies :math:`f_n = \omega_n / 2\pi`, Hz, ascending.

        Parameters
        ----------
        count : int, optional
            Number of frequencies (default 5).  Capped at ``n_dofs`` so that
            the default works on coarse meshes; ``None`` gives all.

        Returns
        -------
        ndarray, shape (min(count, n_dofs),)
            Hz.
        """
        if count is not None:
            if isinstance(count, bool) or not isinstance(count, numbers.Integral) or count < 1:
                raise ParameterError(f"count must be an integer >= 1, got {count!r}")
            count = min(int(count), self.n_dofs)
        count = self._check_count(count)
        return self._eigen[0][:count] / (2.0 * np.pi)

    def _check_count(self, count: int | None) -> int:
        if count is None:
            return self.n_dofs
        if isinstance(count, bool) or not isinstance(count, numbers.Integral) \
                or not 1 <= count <= self.n_dofs:
            raise ParameterError(f"count must be an integer in [1, {self.n_dofs}] (free DOFs), got {count!r}")
        return int(count)

    # ------------------------------------------------------- shape functions
    @cached_property
    def _shape_coefficients(self) -> np.ndarray:
        """Polynomial coefficients of N, dN/dx, d2N/dx2 in powers of xi, shape (4, 12).

        Column ``4 * d + k`` holds the coefficients of ``d``-th derivative of
        shape function ``k`` in powers ``[1, xi, xi^2, xi^3]``.
        """
        h = self.element_length
        value = np.array([[1.0, 0.0, -3.0, 2.0],      # 1 - 3 xi^2 + 2 xi^3
                          [0.0, h, -2.0 * h, h],      # h (xi - 2 xi^2 + xi^3)
                          [0.0, 0.0, 3.0, -2.0],      # 3 xi^2 - 2 xi^3
                          [0.0, 0.0, -h, h]])         # h (xi^3 - xi^2)
        # d/dx = (1/h) d/dxi;  d/dxi of sum c_p xi^p = sum p c_p xi^(p-1)
        lower = np.diag(np.arange(1.0, 4.0), k=1)     # maps coefficients to those of the derivative
        first = value @ lower.T / h
        second = first @ lower.T / h
        coefficients = np.concatenate([value, first, second], axis=0).T
        return read_only(np.ascontiguousarray(coefficients), dtype=None, copy=False)

    def shape_function_rows(self, x) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        r"""Hermite shape functions at points ``x`` in sparse (per-element) form.

        For the element :math:`e` holding :math:`x`, with
        :math:`\xi = (x - x_e)/h`,

        .. math::

            N = \left[1 - 3\xi^2 + 2\xi^3,\; h(\xi - 2\xi^2 + \xi^3),\;
                      3\xi^2 - 2\xi^3,\; h(\xi^3 - \xi^2)\right]

        so that :math:`w(x) = \sum_k N_k(x)\, u_{dofs_k}` (Eq. 6 with
        :math:`W_{b,i} = N(x_i)`); ``dN`` and ``d2N`` are :math:`dN/dx` and
        :math:`d^2N/dx^2` (Eqs. 7–8).  A point on an interior node belongs
        to the element on its right; ``x == length`` to the last element.
        ``w`` and ``w'`` are continuous across nodes, ``w''`` is not.

        Parameters
        ----------
        x : float or array_like, shape (n,)
            Positions from the left end, m.  Points with ``x < 0`` or
            ``x > length`` are off the bridge.

        Returns
        -------
        dofs : ndarray of int, shape (n, 4)
            Free-DOF indices of the element's local DOFs
            ``[w_left, theta_left, w_right, theta_right]``; -1 where the
            local DOF is constrained or the point is off the bridge.
        N, dN, d2N : ndarray, shape (n, 4)
            Shape functions (-, m), first derivatives (1/m, -) and second
            derivatives (1/m^2, 1/m); zero wherever ``dofs`` is -1.
        """
        x = self._as_points(x)
        h = self.element_length
        element = np.searchsorted(self.node_positions, x, side="right") - 1
        element = np.clip(element, 0, self.elements - 1)
        xi = (x - self.node_positions[element]) / h
        on_bridge = (x >= 0.0) & (x <= self.length)
        powers = xi[:, None] ** np.arange(4.0)          # [1, xi, xi^2, xi^3]
        values = (powers @ self._shape_coefficients).reshape(x.size, 3, 4)
        N, dN, d2N = values[:, 0].copy(), values[:, 1].copy(), values[:, 2].copy()
        dofs = self._element_free_dofs[element].copy()
        dofs[~on_bridge] = -1
        inactive = dofs < 0
        N[inactive] = 0.0
        dN[inactive] = 0.0
        d2N[inactive] = 0.0
        return dofs, N, dN, d2N

    def shape_functions(self, x, derivative: int = 0) -> np.ndarray:
        r"""Dense shape-function matrix: row i maps the free DOFs to :math:`w^{(d)}(x_i)`.

        Row ``i`` is :math:`W_{b}^T(x_i)` (``derivative=0``),
        :math:`W_{b}'^T(x_i)` (1) or :math:`W_{b}''^T(x_i)` (2) of
        Eqs. (6)–(8); see :meth:`shape_function_rows` for the functions.

        Parameters
        ----------
        x : float or array_like, shape (n,)
            Positions from the left end, m; rows are zero off the bridge.
        derivative : {0, 1, 2}
            Order of the derivative with respect to x.

        Returns
        -------
        ndarray, shape (n, n_dofs)
            -, 1/m or 1/m^2 for ``w`` DOFs (times m for ``theta`` DOFs).
        """
        if isinstance(derivative, bool) or derivative not in (0, 1, 2):
            raise ParameterError(f"derivative must be 0, 1 or 2, got {derivative!r}")
        dofs, *values = self.shape_function_rows(x)
        value = values[derivative]
        dense = np.zeros((dofs.shape[0], self.n_dofs))
        rows, columns = np.nonzero(dofs >= 0)
        dense[rows, dofs[rows, columns]] = value[rows, columns]
        return dense

    def displacement_at(self, x, displacement, *, derivative: int = 0) -> np.ndarray:
        """Beam displacement (or its x-derivative) at points from free-DOF vectors.

        Parameters
        ----------
        x : float or array_like, shape (n,)
            Positions from the left end, m; zero off the bridge.
        displacement : array_like, shape (n_dofs,) or (n_time, n_dofs)
            Free-DOF displacement vector(s), m and rad.
        derivative : {0, 1, 2}
            Order of the x-derivative.

        Returns
        -------
        ndarray, shape (n,) or (n_time, n)
            w (m), w' (-) or w'' (1/m).
        """
        u = np.asarray(displacement, dtype=float)
        if u.ndim not in (1, 2) or u.shape[-1] != self.n_dofs:
            raise ParameterError(
                f"displacement must have shape ({self.n_dofs},) or (n_time, {self.n_dofs}), "
                f"got {u.shape}"
            )
        return u @ self.shape_functions(x, derivative).T

    def mode_shape(self, x, mode: int, *, derivative: int = 0) -> np.ndarray:
        """Mass-normalised mode shape ``mode`` (1-based) evaluated at points.

        Parameters
        ----------
        x : float or array_like, shape (n,)
            Positions from the left end, m.
        mode : int
            1-based mode number, <= n_dofs.
        derivative : {0, 1, 2}
            Order of the x-derivative.

        Returns
        -------
        ndarray, shape (n,)
            1/sqrt(kg) (times 1/m per derivative).
        """
        if isinstance(mode, bool) or not isinstance(mode, numbers.Integral) \
                or not 1 <= mode <= self.n_dofs:
            raise ParameterError(f"mode must be an integer in [1, {self.n_dofs}], got {mode!r}")
        return self.shape_functions(x, derivative) @ self._eigen[1][:, int(mode) - 1]

    # ----------------------------------------------------------------- loads
    def load_vector(self, positions, forces) -> np.ndarray:
        r"""Consistent free-DOF load vector of point forces, :math:`W_b f`.

        .. math:: F = \sum_i N^T(x_i) f_i

        Parameters
        ----------
        positions : float or array_like, shape (n,)
            Positions of the forces from the left end, m; forces off the
            bridge contribute nothing.
        forces : float or array_like, shape (n,)
            Vertical forces, N, upward positive.

        Returns
        -------
        ndarray, shape (n_dofs,)
            N (and N m for rotation DOFs).
        """
        dofs, N, _, _ = self.shape_function_rows(positions)
        forces = np.atleast_1d(np.asarray(forces, dtype=float))
        if forces.ndim != 1 or forces.shape[0] != dofs.shape[0]:
            raise ParameterError(
                f"forces must be a 1-D array matching positions ({dofs.shape[0]}), got shape "
                f"{forces.shape} N"
            )
        if not np.all(np.isfinite(forces)):
            raise ParameterError(f"forces must be finite, got {forces!r} N")
        active = dofs >= 0
        vector = np.zeros(self.n_dofs)
        np.add.at(vector, dofs[active], (N * forces[:, None])[active])
        return vector

    def static_deflection(self, positions, forces) -> np.ndarray:
        r"""Free-DOF static displacement under point forces, :math:`k_b^{-1} W_b f`.

        Hermite elements give nodally exact deflections for point loads,
        also between nodes (consistent load vector).

        Parameters
        ----------
        positions : float or array_like, shape (n,)
            Positions of the forces from the left end, m.
        forces : float or array_like, shape (n,)
            Vertical forces, N, upward positive.

        Returns
        -------
        ndarray, shape (n_dofs,)
            Free-DOF displacements, m and rad.
        """
        load = self.load_vector(positions, forces)
        return scipy.linalg.cho_solve(self._stiffness_cholesky, load)

    @cached_property
    def _stiffness_cholesky(self):
        return scipy.linalg.cho_factor(self.stiffness_matrix)

    # --------------------------------------------------------------- helpers
    @staticmethod
    def _as_points(x) -> np.ndarray:
        points = np.asarray(x, dtype=float)
        if points.ndim == 0:
            points = points.reshape(1)
        elif points.ndim != 1:
            raise ParameterError(f"x must be a scalar or 1-D array of positions in m, got shape {points.shape}")
        if not np.all(np.isfinite(points)):
            raise ParameterError(f"x must be finite, got {points!r} m")
        return points


def _flexibility_eigen(K: np.ndarray, M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    r"""Eigenpairs of :math:`K\phi = \omega^2 M\phi` from the flexibility form, ascending.

    The problem of a fine FE beam is stiff (:math:`\omega_{max}^2/\omega_1^2
    \approx 10^{10}` for 200 elements); ``eigh(K, M)`` then gives the low modes
    with errors of order :math:`\epsilon\,\omega_{max}^2/\omega_1^2` (5e-8
    relative in the modal static deflection at 200 elements). With
    :math:`K = C C^T` (Cholesky) the equivalent symmetric problem
    :math:`C^{-1} M C^{-T} z = \omega^{-2} z`, :math:`\phi = C^{-T} z`, gives
    the low modes to the accuracy of a Cholesky solve (2e-10). Falls back to
    ``eigh(K, M)`` when K is not positive definite.

    Returns (omega (rad/s, ascending), M-normalised shapes (n, n)).
    """
    try:
        C = np.linalg.cholesky(K)
    except np.linalg.LinAlgError:
        eigenvalues, shapes = scipy.linalg.eigh(K, M)
        return np.sqrt(np.clip(eigenvalues, 0.0, None)), shapes
    solve = scipy.linalg.solve_triangular
    G = solve(C, solve(C, M, lower=True).T, lower=True)          # C^-1 M C^-T
    flexibility, Z = scipy.linalg.eigh(0.5 * (G + G.T))
    order = np.argsort(flexibility)[::-1]                        # largest 1/omega^2 first
    flexibility, Z = flexibility[order], Z[:, order]
    shapes = solve(C.T, Z, lower=False)
    # M-orthonormalise (Cholesky of the modal mass, ~I + 1e-10): removes the
    # round-off of the back-substitution without disturbing the low modes.
    L = np.linalg.cholesky(0.5 * (shapes.T @ M @ shapes + (shapes.T @ M @ shapes).T))
    shapes = solve(L, shapes.T, lower=True).T
    return 1.0 / np.sqrt(flexibility), shapes
