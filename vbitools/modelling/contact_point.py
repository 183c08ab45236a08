"""Contact-point state-space model of a vehicle, its discretisation and observability.

The vehicle is MODIFIED (paper §3, Fig. 3): a contact DOF of small mass
:math:`\\varepsilon` is added under every tyre, and the contact DOFs are
driven by the (unknown) contact-point accelerations :math:`\\ddot u_{cp}`.
In the coordinates :math:`\\mathbf q = [\\mathbf u_v; \\mathbf u_{cp}]`

.. math::

    \\mathbf M = \\begin{bmatrix} \\mathbf m_v & 0 \\\\ 0 & \\varepsilon \\mathbf I \\end{bmatrix},\\quad
    \\mathbf K = \\begin{bmatrix} \\mathbf k_v + \\mathbf W_v \\mathbf k_\\lambda \\mathbf W_v^T
                 & -\\mathbf W_v \\mathbf k_\\lambda \\\\
                 -\\mathbf k_\\lambda \\mathbf W_v^T & \\mathbf k_\\lambda \\end{bmatrix},\\quad
    \\mathbf W = \\begin{bmatrix} 0 \\\\ \\mathbf I \\end{bmatrix}

(:math:`\\mathbf C` like :math:`\\mathbf K` with the dampers), and the modal
split into rigid and flexible modes (Eq. 9) gives the state-space model of
Eqs. 22-27 with the flexible modal coordinates as states:

.. math::

    \\dot{\\mathbf x} = \\mathbf A_c \\mathbf x + \\mathbf B_c \\ddot{\\mathbf u}_{cp},\\qquad
    \\mathbf y = \\mathbf G \\mathbf x + \\mathbf J \\ddot{\\mathbf u}_{cp}.

The result is a :class:`ContactPointModel` whose ``continuous`` attribute
is a named ``control.StateSpace``.  :func:`discretize` samples it (Tustin
by default, Eqs. 28-29), :func:`augmented_system` builds the augmented
matrices of Eq. 32 and :func:`observability` tests them.

The contact mass cancels exactly (the contact motion is prescribed).  The
state space is realised in *basis* coordinates -- the non-pivot coordinates
relative to the rigid motion that the pivot contacts fix -- where the
contact mass does not appear at all, so the matrices, the observability
verdict and the estimates are the same for every :math:`\\varepsilon`
(docs/model.md).  The paper's modal factors are kept as attributes.

References
----------
.. [1] The method paper, "A generalized contact point response estimation
   via on-board sensing", Sections 3.1-3.3, Eqs. 9-32.
.. [2] P. Van Dooren, "The generalized eigenstructure problem in linear
   system theory", IEEE Trans. Automatic Control 26(1), 1981 (staircase
   form used for the observability rank).
.. [3] M. L. J. Hautus, "Controllability and observability conditions of
   linear autonomous systems", Proc. KNAW A 72, 1969 (PBH test).
"""

from __future__ import annotations

import itertools
import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import scipy.linalg

from vbitools._validation import check_argument_type, check_choice, check_positive, read_only
from vbitools.errors import ParameterError, ResourceLimitError
from vbitools.physics.vehicles import VehicleModel
from vbitools.progress import report

__all__ = [
    "RIGID_MODE_RTOL",
    "OBSERVABILITY_RTOL",
    "DISCRETIZATION_METHODS",
    "UnobservableWarning",
    "ModifiedVehicle",
    "ContactPointModel",
    "ObservabilityReport",
    "SensorSetSurvey",
    "SURVEY_MAX_SENSORS",
    "minimal_observable_sensor_sets",
    "modified_vehicle",
    "rigid_mode_basis",
    "contact_point_model",
    "discretize",
    "discrete_model",
    "augmented_system",
    "observability",
    "observability_report",
    "observability_survey",
    "warn_if_unobservable",
    "state_space_to_json",
    "input_names",
    "state_names",
]

#: Relative tolerance of the rigid-mode count: singular values of the
#: modified stiffness matrix K below ``RIGID_MODE_RTOL * ||K||_2`` count as
#: zero.  K does not depend on the contact mass, so neither does the count.
RIGID_MODE_RTOL = 1e-9

#: Relative tolerance of the observability rank decisions: a singular value
#: counts as zero below ``OBSERVABILITY_RTOL`` times the 2-norm of the block
#: it comes from (``||G^a||`` for output blocks, ``||A^a - I||`` for the
#: coupling blocks of the staircase form).
OBSERVABILITY_RTOL = 1e-9

#: Discretisation methods accepted by :func:`discretize`.
DISCRETIZATION_METHODS = ("tustin", "zoh", "foh")


class UnobservableWarning(UserWarning):
    """An estimator was built on an augmented system that is not observable."""


# ---------------------------------------------------------------------------
# The modified vehicle and its modes
# ---------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class ModifiedVehicle:
    """Matrices of the modified vehicle (Fig. 3) in coordinates ``q = [u_v; u_cp]``.

    Parameters
    ----------
    coordinate_names : tuple of str
        The vehicle DOF names followed by ``contact0``, ``contact1``, ...
    mass_matrix : ndarray, shape (n + p, n + p)
        ``M = blkdiag(m_v, eps I)``, kg and kg m^2.
    stiffness_matrix : ndarray, shape (n + p, n + p)
        ``K``, suspension and tyre springs, N/m.
    damping_matrix : ndarray, shape (n + p, n + p)
        ``C``, suspension and tyre dampers, N s/m.
    contact_matrix : ndarray, shape (n + p, p)
        Modified ``W = [0; I]``: the contact force acts on the contact DOFs, -.
    contact_mass : float
        ``eps``, kg.
    """

    coordinate_names: tuple[str, ...]
    mass_matrix: np.ndarray
    stiffness_matrix: np.ndarray
    damping_matrix: np.ndarray
    contact_matrix: np.ndarray
    contact_mass: float


def modified_vehicle(vehicle, *, contact_mass: float = 1e-3) -> ModifiedVehicle:
    """Add a contact DOF of mass ``contact_mass`` under every tyre (paper §3, Fig. 3).

    .. math::

        \\mathbf M = \\mathrm{blkdiag}(\\mathbf m_v, \\varepsilon\\mathbf I),\\quad
        \\mathbf K = \\begin{bmatrix} \\mathbf k_v + \\mathbf W_v \\mathbf k_t \\mathbf W_v^T
                     & -\\mathbf W_v \\mathbf k_t \\\\
                     -\\mathbf k_t \\mathbf W_v^T & \\mathbf k_t \\end{bmatrix},\\quad
        \\mathbf W = \\begin{bmatrix} \\mathbf 0 \\\\ \\mathbf I \\end{bmatrix},

    with :math:`\\mathbf k_t = \\mathrm{diag}(k_{\\lambda,i})`; ``C`` likewise
    with :math:`\\mathbf c_v` and :math:`c_{\\lambda,i}`.

    Parameters
    ----------
    vehicle : VehicleModel
        The vehicle (:mod:`vbitools.physics.vehicles`), with at least one DOF.
    contact_mass : float
        Mass of each contact DOF, kg (> 0).

    Returns
    -------
    ModifiedVehicle

    Raises
    ------
    ValueError
        For a vehicle without DOFs (``moving-force``) or a non-positive
        contact mass.
    """

    check_argument_type("vehicle", vehicle, VehicleModel, "a vbitools.physics.vehicles.VehicleModel (e.g. vehicle_from_preset)")
    contact_mass = check_positive("contact_mass", contact_mass, "kg")
    n = int(vehicle.n_dofs)
    if n < 1:
        raise ParameterError(
            f"vehicle must have at least one DOF for a contact-point model, got {vehicle.name!r} with "
            f"n_dofs = {n} (a moving force has no vehicle dynamics to estimate the contact acceleration from)")
    p = int(vehicle.n_axles)
    W_v = np.asarray(vehicle.contact_matrix, dtype=float)
    k_t = np.diag(np.asarray(vehicle.tyre_stiffness, dtype=float))
    c_t = np.diag(np.asarray(vehicle.tyre_damping, dtype=float))
    M = scipy.linalg.block_diag(np.asarray(vehicle.mass_matrix, dtype=float), contact_mass * np.eye(p))
    K = np.block([[np.asarray(vehicle.stiffness_matrix, dtype=float) + W_v @ k_t @ W_v.T, -W_v @ k_t],
                  [-k_t @ W_v.T, k_t]])
    C = np.block([[np.asarray(vehicle.damping_matrix, dtype=float) + W_v @ c_t @ W_v.T, -W_v @ c_t],
                  [-c_t @ W_v.T, c_t]])
    W = np.vstack([np.zeros((n, p)), np.eye(p)])
    names = tuple(vehicle.dof_names) + tuple(f"contact{i}" for i in range(p))
    return ModifiedVehicle(names, read_only(M), read_only(K), read_only(C), read_only(W), contact_mass)


def rigid_mode_basis(stiffness_matrix, *, rtol: float = RIGID_MODE_RTOL) -> np.ndarray:
    """Orthonormal basis of the null space of a stiffness matrix (the rigid-body motions).

    The rank of ``K`` is the number of singular values above
    ``rtol * ||K||_2``.  For the modified vehicle ``K`` does not contain the
    contact mass, so the count does not depend on it -- unlike a threshold on
    the eigenvalues of ``M^-1 K``, whose contact modes grow like ``k / eps``.

    Parameters
    ----------
    stiffness_matrix : array_like, shape (m, m)
        Symmetric positive semi-definite stiffness matrix, N/m.
    rtol : float
        Relative singular-value tolerance, - (> 0).

    Returns
    -------
    ndarray, shape (m, m0)
        Orthonormal columns spanning the null space (``m0`` rigid modes).
    """
    rtol = check_positive("rtol", rtol, "")
    K = np.asarray(stiffness_matrix, dtype=float)
    _, singular_values, Vt = np.linalg.svd(K)
    scale = singular_values[0] if singular_values.size else 0.0
    rank = int(np.sum(singular_values > rtol * scale))
    return Vt[rank:].T.copy()


def _normalise_signs(modes: np.ndarray) -> np.ndarray:
    """Make the largest-magnitude entry of every column positive (a deterministic choice)."""
    modes = modes.copy()
    for j in range(modes.shape[1]):
        if modes[np.argmax(np.abs(modes[:, j])), j] < 0:
            modes[:, j] = -modes[:, j]
    return modes


def _mass_normalised_modes(M: np.ndarray, K: np.ndarray, rigid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(Phi_rigid, Phi_flex), both mass-normalised, M-orthogonal to each other.

    Phi_rigid is the null space of K made M-orthonormal; the flexible modes
    are the eigenvectors of (K, M) restricted to the M-orthogonal complement
    of the null space, so that the split is exact whatever the contact mass.
    """
    m0 = rigid.shape[1]
    size = M.shape[0]
    if m0:
        cholesky = np.linalg.cholesky(rigid.T @ M @ rigid)
        Phi_rigid = np.linalg.solve(cholesky, rigid.T).T          # N L^-T: Phi_r^T M Phi_r = I
        _, _, Vt = np.linalg.svd((M @ rigid).T)
        complement = Vt[m0:].T                                    # (M N)^T V = 0
    else:
        Phi_rigid = np.zeros((size, 0))
        complement = np.eye(size)
    _, Y = scipy.linalg.eigh(complement.T @ K @ complement, complement.T @ M @ complement)
    Phi_flex = complement @ Y                                     # Y^T (V^T M V) Y = I
    return _normalise_signs(Phi_rigid), _normalise_signs(Phi_flex)


# ---------------------------------------------------------------------------
# The contact-point model
# ---------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class ContactPointModel:
    """State-space model of the modified vehicle with the contact-point acceleration as input.

    All matrices keep the paper's names (Eqs. 9-27); they are read-only.
    ``q = [u_v; u_cp]`` are the modified-vehicle coordinates (n vehicle DOFs
    then p contact DOFs), ``m_f`` the number of flexible modes.

    Attributes
    ----------
    vehicle_name : str
        Name of the vehicle model.
    coordinate_names : tuple of str
        Names of the modified-vehicle coordinates.
    accelerations, elongations : tuple of str
        Measured DOF accelerations and suspension elongations (channel order).
    contact_mass : float
        eps, kg.
    rigid_mode_count : int
        m_0, the number of rigid-body modes (null space of K).
    M, K, C, W : ndarray
        Modified mass, stiffness, damping and contact matrices.
    pivot_coordinates : tuple of str
        The m_0 coordinates (contact DOFs when possible) whose motion fixes
        the rigid-body motion; the other m_f coordinates are the states.
    rigid_modes : ndarray, shape (n + p, m_0)
        Rigid-body modes N (null space of K), scaled to the identity on the
        pivot coordinates, m/m.
    left_inverse : ndarray, shape (m_f, n + p)
        L, the basis coordinates of the states: ``eta = L q = q_S - N_S q_R``
        (``L N = 0``); ``xi<i>`` is ``eta_i``, m or rad.
    modal_transform : ndarray, shape (m_f, m_f)
        ``T = L Phi_flex``: ``eta = T xi_modal`` maps the paper's modal
        coordinates (Eq. 22) to the states; depends on the contact mass.
    Phi, Phi_rigid, Phi_flex : ndarray
        The paper's mass-normalised mode shapes, ``Phi = [Phi_rigid,
        Phi_flex]`` (Eq. 9), ``Phi Phi^T = M^-1``; the contact-mode
        columns grow like eps^-1/2.
    flexible_angular_frequencies : ndarray, shape (m_f,)
        Undamped angular frequencies of the flexible modes of the FREE
        modified vehicle, rad/s (the contact modes grow like sqrt(k/eps)).
    Lambda_flex, Z_flex : ndarray, shape (m_f, m_f)
        ``Phi_flex^T K Phi_flex`` (diagonal) and ``Phi_flex^T C Phi_flex``
        (in general not diagonal), Eq. 13, in the modal coordinates.
    W_Phi_Phi_W : ndarray, shape (p, p)
        ``W^T Phi Phi^T W = W^T M^-1 W = I / eps`` (Eq. 16).
    I_flex : ndarray, shape (m_f, m_f)
        Eq. 24, modal coordinates.
    I_mod : ndarray, shape (n + p, m_f)
        Eq. 27, modal coordinates.
    A_c, B_c : ndarray
        State and input matrices in the basis coordinates, shapes
        (2 m_f, 2 m_f) and (2 m_f, p); similar to Eq. 23 by
        ``blkdiag(T, T)`` (see :func:`contact_point_model`).
    H, S : ndarray
        Selection matrices of the measured DOF accelerations (over q) and
        of the measured suspensions (over the suspensions).
    Psi : ndarray
        Elongation matrix over q (Eq. 21).
    G, J : ndarray
        Output and feedthrough matrices in the basis coordinates (Eq. 26
        times ``blkdiag(T, T)^-1``), shapes (N_o, 2 m_f) and (N_o, p).
    input_names, output_names, state_names : tuple of str
        Signal names of :attr:`continuous`.
    continuous : control.StateSpace
        ``(A_c, B_c, G, J)`` with named inputs, outputs and states.
    """

    vehicle_name: str
    coordinate_names: tuple[str, ...]
    accelerations: tuple[str, ...]
    elongations: tuple[str, ...]
    contact_mass: float
    rigid_mode_count: int
    M: np.ndarray
    K: np.ndarray
    C: np.ndarray
    W: np.ndarray
    pivot_coordinates: tuple[str, ...]
    rigid_modes: np.ndarray
    left_inverse: np.ndarray
    modal_transform: np.ndarray
    Phi: np.ndarray
    Phi_rigid: np.ndarray
    Phi_flex: np.ndarray
    flexible_angular_frequencies: np.ndarray
    Lambda_flex: np.ndarray
    Z_flex: np.ndarray
    W_Phi_Phi_W: np.ndarray
    I_flex: np.ndarray
    I_mod: np.ndarray
    A_c: np.ndarray
    B_c: np.ndarray
    H: np.ndarray
    S: np.ndarray
    Psi: np.ndarray
    G: np.ndarray
    J: np.ndarray
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    state_names: tuple[str, ...]
    continuous: object = field(repr=False)

    @property
    def flexible_mode_count(self) -> int:
        """m_f, the number of flexible modes (half the number of states)."""
        return int(self.Phi_flex.shape[1])


def input_names(n_axles: int) -> tuple[str, ...]:
    """Input names ``contact0_acceleration``, ``contact1_acceleration``, ... (front first).

    Parameters
    ----------
    n_axles : int
        Number of contact points (axles).
    """
    return tuple(f"contact{i}_acceleration" for i in range(int(n_axles)))


def state_names(flexible_mode_count: int) -> tuple[str, ...]:
    """State names ``xi0, ..., xi<m_f-1>, xi0_rate, ..., xi<m_f-1>_rate`` (Eq. 22).

    Parameters
    ----------
    flexible_mode_count : int
        Number of flexible modes m_f.
    """
    count = int(flexible_mode_count)
    return tuple(f"xi{i}" for i in range(count)) + tuple(f"xi{i}_rate" for i in range(count))


def _select_channels(field_name: str, requested, valid: Sequence[str], suffix: str) -> tuple[str, ...]:
    """Validate channel names; accept ``name`` or ``name<suffix>``; return the bare names."""
    if isinstance(requested, str):
        raise ParameterError(f"{field_name} must be a sequence of names, got the string {requested!r}; "
                             f"use [{requested!r}]")
    chosen: list[str] = []
    for entry in requested:
        name = entry[: -len(suffix)] if isinstance(entry, str) and entry.endswith(suffix) else entry
        if name not in valid:
            raise ParameterError(f"{field_name}: unknown channel {entry!r}; valid names are "
                                 f"{', '.join(valid) if valid else '(none)'}")
        if name in chosen:
            raise ParameterError(f"{field_name}: channel {entry!r} is given twice")
        chosen.append(name)
    return tuple(chosen)


def _pivot_rows(rigid: np.ndarray, n: int, p: int) -> list[int]:
    """Rows of the rigid-mode basis that fix the rigid-body motion: contact coordinates first.

    The first set of ``m0`` contact coordinates (in order) on which the rigid
    modes are well conditioned (reciprocal condition number above 1e-8)
    -- the choice of the symbolic basis route, so that both give the same
    matrices.  A vehicle with a rigid motion that leaves every contact
    still (a DOF with no spring path to a tyre) falls back to the rows
    chosen by a pivoted QR decomposition of ``rigid^T``.
    """
    m0 = rigid.shape[1]
    if m0 == 0:
        return []
    for rows in itertools.combinations(range(n, n + p), m0):
        block = rigid[list(rows)]
        singular_values = np.linalg.svd(block, compute_uv=False)
        if singular_values[-1] > 1e-8 * singular_values[0]:
            return list(rows)
    _, _, columns = scipy.linalg.qr(rigid.T, pivoting=True)
    return sorted(int(i) for i in columns[:m0])


def contact_point_model(vehicle, *, accelerations: Sequence[str], elongations: Sequence[str] = (),
                        contact_mass: float = 1e-3) -> ContactPointModel:
    """Build the contact-point state-space model of a vehicle (paper §3.1-3.2, Eqs. 9-27).

    The states are the flexible coordinates in the *basis* form, which
    contains no contact mass.  With the rigid-body modes
    :math:`\\mathbf N` scaled to the identity on ``m0`` pivot contact
    coordinates R (the rigid motion fixed by those contacts) and S the
    other coordinates,

    .. math::

        \\boldsymbol\\eta = \\mathbf L\\mathbf q = \\mathbf q_S - \\mathbf N_S\\mathbf q_R,\\qquad
        \\mathbf q = \\mathbf N\\mathbf q_R + \\mathbf E_S\\boldsymbol\\eta ,

    i.e. each non-pivot coordinate relative to the rigid motion that
    follows the pivot contacts (m, rad).  Eliminating the contact force
    with the prescribed contact acceleration
    :math:`\\ddot{\\mathbf u}_{cp} = \\mathbf W^T\\ddot{\\mathbf q}` gives,
    with :math:`\\mathbf M^{-1}\\mathbf P_v = \\mathrm{blkdiag}(\\mathbf m_v^{-1},
    \\mathbf 0)` (:math:`\\mathbf P_v = \\mathbf I - \\mathbf W\\mathbf W^T`),

    .. math::

        \\mathbf A_c = \\begin{bmatrix} \\mathbf 0 & \\mathbf I \\\\
            -\\mathbf L\\mathbf M^{-1}\\mathbf P_v\\mathbf K\\mathbf E_S &
            -\\mathbf L\\mathbf M^{-1}\\mathbf P_v\\mathbf C\\mathbf E_S \\end{bmatrix},\\quad
        \\mathbf B_c = \\begin{bmatrix} \\mathbf 0 \\\\ \\mathbf L\\mathbf W \\end{bmatrix},

        \\mathbf G = \\begin{bmatrix} -\\mathbf H\\mathbf M^{-1}\\mathbf P_v\\mathbf K\\mathbf E_S
            & -\\mathbf H\\mathbf M^{-1}\\mathbf P_v\\mathbf C\\mathbf E_S \\\\
            \\mathbf S\\Psi\\mathbf E_S & \\mathbf 0 \\end{bmatrix},\\quad
        \\mathbf J = \\begin{bmatrix} \\mathbf H\\mathbf W \\\\ \\mathbf 0 \\end{bmatrix}.

    This is the paper's model (Eqs. 23 and 26) in other state coordinates:
    with the modal coordinates :math:`\\boldsymbol\\xi` of Eq. 22,
    :math:`\\boldsymbol\\eta = \\mathbf T\\boldsymbol\\xi`,
    :math:`\\mathbf T = \\mathbf L\\Phi_{flex}`
    (:attr:`ContactPointModel.modal_transform`), and

    .. math::

        \\begin{bmatrix} \\mathbf 0 & \\mathbf I \\\\
            \\mathbf I_{flex}\\Lambda_{flex} & \\mathbf I_{flex}\\mathbf Z_{flex} \\end{bmatrix}
        = \\mathbf T_2^{-1}\\mathbf A_c\\mathbf T_2,\\quad
        \\begin{bmatrix} \\mathbf 0 \\\\
            \\Phi_{flex}^T\\mathbf W(\\mathbf W^T\\Phi\\Phi^T\\mathbf W)^{-1} \\end{bmatrix}
        = \\mathbf T_2^{-1}\\mathbf B_c,\\quad
        \\mathbf T_2 = \\mathrm{blkdiag}(\\mathbf T, \\mathbf T),

    the same transfer function.  The modal coordinates scale with the
    contact mass (the contact modes have
    :math:`\\omega^2 \\approx k_\\lambda/\\varepsilon`); the basis coordinates do
    not, so A_c, B_c, G, J, the observability verdict and an estimator's
    state covariance mean the same thing for every ``contact_mass``.  The
    paper's modal factors (``Phi``, ``Lambda_flex``, ``Z_flex``,
    ``I_flex``, ``I_mod``, ``W_Phi_Phi_W``) are kept as attributes; they
    depend on the contact mass.

    Parameters
    ----------
    vehicle : VehicleModel
        The vehicle (:mod:`vbitools.physics.vehicles`), with at least one DOF.
    accelerations : sequence of str
        Vehicle DOF names whose absolute acceleration is measured (Eq. 20),
        e.g. ``["body", "pitch"]``; ``"body_acceleration"`` is accepted too.
        Output unit m/s^2 (rad/s^2 for pitch).
    elongations : sequence of str
        Suspension names (``"suspension0"``, ...) whose elongation is
        measured (Eq. 21), m, positive when extended.
    contact_mass : float
        Mass eps of each contact DOF, kg (> 0).  A_c, B_c, G and J do not
        depend on it; only the modal attributes do.

    Returns
    -------
    ContactPointModel

    Raises
    ------
    ValueError
        For a vehicle without DOFs, a non-positive contact mass, unknown,
        repeated or no channels, or a vehicle whose damping or elongation
        matrix does not vanish on the rigid-body modes of its stiffness.

    References
    ----------
    "A generalized contact point response estimation via on-board
    sensing", §3.1-3.2, Eqs. 9-27.
    """

    check_argument_type("vehicle", vehicle, VehicleModel, "a vbitools.physics.vehicles.VehicleModel (e.g. vehicle_from_preset)")
    modified = modified_vehicle(vehicle, contact_mass=contact_mass)
    accelerations = _select_channels("accelerations", accelerations, tuple(vehicle.dof_names), "_acceleration")
    elongations = _select_channels("elongations", elongations, tuple(vehicle.suspension_names), "_elongation")
    if not accelerations and not elongations:
        raise ParameterError("accelerations and elongations: at least one measured channel is needed, got none")

    n, p = int(vehicle.n_dofs), int(vehicle.n_axles)
    M, K, C, W = modified.mass_matrix, modified.stiffness_matrix, modified.damping_matrix, modified.contact_matrix
    Psi = np.asarray(vehicle.elongation_matrix, dtype=float).reshape(-1, n + p)

    rigid = rigid_mode_basis(K)
    m0 = rigid.shape[1]
    if m0:
        damping_scale = max(np.linalg.norm(C, 2), np.finfo(float).tiny)
        if np.linalg.norm(C @ rigid, 2) > 1e-8 * damping_scale:
            raise ParameterError(f"vehicle {vehicle.name!r}: the damping matrix does not vanish on the rigid-body "
                                 f"modes of the stiffness matrix (a damper without a parallel spring?); the "
                                 f"rigid/flexible split of Eqs. 12-13 needs C Phi_rigid = 0")
        if Psi.size and np.linalg.norm(Psi @ rigid, 2) > 1e-8 * max(np.linalg.norm(Psi, 2), 1.0):
            raise ParameterError(f"vehicle {vehicle.name!r}: the elongation matrix Psi does not vanish on the "
                                 f"rigid-body modes; Eq. 21 needs Psi Phi_rigid = 0")

    # The basis coordinates (no contact mass anywhere): eta = L q = q_S - N_S q_R.
    pivots = _pivot_rows(rigid, n, p)
    others = [i for i in range(n + p) if i not in pivots]
    m_f = len(others)
    N = np.linalg.solve(rigid[pivots].T, rigid.T).T if m0 else np.zeros((n + p, 0))   # N_R = I
    N[pivots] = np.eye(m0)
    E_S = np.eye(n + p)[:, others]
    L = E_S.T - N[others] @ np.eye(n + p)[pivots]                                  # L N = 0, L E_S = I
    Minv_P = scipy.linalg.block_diag(np.linalg.inv(np.asarray(vehicle.mass_matrix, dtype=float)),
                                     np.zeros((p, p)))                              # M^-1 P_v
    K_S, C_S = K @ E_S, C @ E_S                                                     # K q = K E_S eta
    A_c = np.block([[np.zeros((m_f, m_f)), np.eye(m_f)],
                    [-L @ Minv_P @ K_S, -L @ Minv_P @ C_S]])
    B_c = np.vstack([np.zeros((m_f, p)), L @ W])

    coordinate_index = {name: i for i, name in enumerate(modified.coordinate_names)}
    H = np.zeros((len(accelerations), n + p))
    for row, name in enumerate(accelerations):
        H[row, coordinate_index[name]] = 1.0
    suspension_index = {name: i for i, name in enumerate(vehicle.suspension_names)}
    S = np.zeros((len(elongations), Psi.shape[0]))
    for row, name in enumerate(elongations):
        S[row, suspension_index[name]] = 1.0
    G = np.vstack([np.hstack([-H @ Minv_P @ K_S, -H @ Minv_P @ C_S]),
                   np.hstack([S @ Psi @ E_S, np.zeros((len(elongations), m_f))])])
    J = np.vstack([H @ W, np.zeros((len(elongations), p))])

    # The paper's modal factors (Eqs. 9-27), for reference; they depend on the contact mass.
    Phi_rigid, Phi_flex = _mass_normalised_modes(M, K, rigid)
    Phi = np.hstack([Phi_rigid, Phi_flex])                                   # Eq. 9
    Lambda_flex = np.diag(np.diag(Phi_flex.T @ K @ Phi_flex))                # Eq. 13, diagonal by construction
    Z_flex = Phi_flex.T @ C @ Phi_flex                                       # Eq. 13
    Minv_W = np.linalg.solve(M, W)                                           # Phi Phi^T W = M^-1 W
    W_Phi_Phi_W = W.T @ Minv_W                                               # Eq. 16 (= I / eps)
    gain = np.linalg.solve(W_Phi_Phi_W, np.eye(p))                           # (W^T Phi Phi^T W)^-1
    I_flex = Phi_flex.T @ W @ gain @ W.T @ Phi_flex - np.eye(m_f)            # Eq. 24
    I_mod = Minv_W @ gain @ W.T @ Phi_flex - Phi_flex                        # Eq. 27
    modal_transform = L @ Phi_flex                                           # eta = T xi

    inputs = input_names(p)
    outputs = tuple(f"{name}_acceleration" for name in accelerations) + tuple(
        f"{name}_elongation" for name in elongations)
    states = state_names(m_f)
    continuous = _state_space(A_c, B_c, G, J, inputs=inputs, outputs=outputs, states=states,
                              name=f"{vehicle.name}_contact_point")
    omega = np.sqrt(np.clip(np.diag(Lambda_flex), 0.0, None))
    return ContactPointModel(
        vehicle_name=vehicle.name, coordinate_names=modified.coordinate_names,
        accelerations=accelerations, elongations=elongations, contact_mass=modified.contact_mass,
        rigid_mode_count=m0, M=M, K=K, C=C, W=W,
        pivot_coordinates=tuple(modified.coordinate_names[i] for i in pivots),
        rigid_modes=read_only(N), left_inverse=read_only(L), modal_transform=read_only(modal_transform),
        Phi=read_only(Phi), Phi_rigid=read_only(Phi_rigid), Phi_flex=read_only(Phi_flex),
        flexible_angular_frequencies=read_only(omega),
        Lambda_flex=read_only(Lambda_flex), Z_flex=read_only(Z_flex), W_Phi_Phi_W=read_only(W_Phi_Phi_W),
        I_flex=read_only(I_flex), I_mod=read_only(I_mod), A_c=read_only(A_c), B_c=read_only(B_c),
        H=read_only(H), S=read_only(S), Psi=read_only(Psi), G=read_only(G), J=read_only(J),
        input_names=inputs, output_names=outputs, state_names=states, continuous=continuous)


def _state_space(A, B, C, D, *, inputs, outputs, states, name, dt=0):
    import control

    return control.ss(np.asarray(A, dtype=float), np.asarray(B, dtype=float), np.asarray(C, dtype=float),
                      np.asarray(D, dtype=float), dt, inputs=list(inputs), outputs=list(outputs),
                      states=list(states), name=name)


# ---------------------------------------------------------------------------
# Discretisation
# ---------------------------------------------------------------------------


def discretize(model_or_sys, dt: float, *, method: Literal["tustin", "zoh", "foh"] = "tustin"):
    """Sample a continuous contact-point model (Eqs. 28-29), keeping the signal names.

    With ``method="tustin"`` (the paper's choice, python-control's
    ``'tustin'`` = ``scipy.signal.cont2discrete`` bilinear, alpha = 1/2):

    .. math::

        \\mathbf A_d = (\\mathbf I - \\tfrac{\\Delta t}{2}\\mathbf A_c)^{-1}
                       (\\mathbf I + \\tfrac{\\Delta t}{2}\\mathbf A_c),\\quad
        \\mathbf B_d = (\\mathbf I - \\tfrac{\\Delta t}{2}\\mathbf A_c)^{-1}\\mathbf B_c\\,\\Delta t,

        \\mathbf G_d = \\mathbf G (\\mathbf I - \\tfrac{\\Delta t}{2}\\mathbf A_c)^{-1},\\quad
        \\mathbf J_d = \\mathbf J + \\tfrac12 \\mathbf G \\mathbf B_d,

    so ``J_d`` is non-zero even where ``J = 0``.  ``"zoh"`` and ``"foh"``
    are the zero- and first-order-hold samplings (exact for piecewise
    constant and piecewise linear inputs).

    Parameters
    ----------
    model_or_sys : ContactPointModel or control.StateSpace
        A contact-point model (its ``continuous`` system is used) or any
        continuous-time state-space system.
    dt : float
        Sampling interval, s (> 0).
    method : {"tustin", "zoh", "foh"}
        Discretisation method.

    Returns
    -------
    control.StateSpace
        Discrete-time system with ``dt`` and the same input, output and
        state names.

    References
    ----------
    The contact-point estimation paper, Eqs. 28-29; python-control
    ``StateSpace.sample``; ``scipy.signal.cont2discrete``.
    """
    dt = check_positive("dt", dt, "s")
    check_choice("method", method, DISCRETIZATION_METHODS)
    sys = model_or_sys.continuous if isinstance(model_or_sys, ContactPointModel) else model_or_sys
    if not hasattr(sys, "sample") or not hasattr(sys, "A"):
        raise ParameterError(f"model_or_sys must be a ContactPointModel or a control.StateSpace, got "
                             f"{type(model_or_sys).__name__}")
    if not sys.isctime(strict=True):
        raise ParameterError(f"model_or_sys must be a continuous-time system, got dt = {sys.dt!r} s")
    name = f"{sys.name}_{method}"
    return sys.sample(dt, method=method, name=name)


# ---------------------------------------------------------------------------
# Observability of the augmented system
# ---------------------------------------------------------------------------


def discrete_model(vehicle, time_step: float, *, accelerations: Sequence[str] = (), elongations: Sequence[str] = (),
                   contact_mass: float = 1e-3, discretization: str = "tustin", model=None):
    """The contact-point model of a vehicle's sensors and its discretisation: the system an estimator uses.

    The estimation pipeline, its recording form, the preflight checks and
    the estimator comparison build the discrete model of a scenario here
    (its ``[sensors]``, ``model.contact_mass`` and ``model.discretization``).

    Parameters
    ----------
    vehicle : Vehicle or None
        The vehicle (:meth:`vbitools.pipeline.scenario.Scenario.vehicle_model`); None
        with ``model``.
    time_step : float
        Sampling interval, s.
    accelerations, elongations : sequence of str
        Measured channels (:func:`contact_point_model`).
    contact_mass : float
        Contact mass, kg (:func:`contact_point_model`).
    discretization : {"tustin", "zoh", "foh"}
        Discretisation method (:func:`discretize`).
    model : ContactPointModel, optional
        A model already built: only discretised (``vehicle``, the sensors
        and ``contact_mass`` are not used).

    Returns
    -------
    model : ContactPointModel
        The continuous model.
    system : control.StateSpace
        Its discretisation at ``time_step``, with the signal names.
    """
    if model is None:
        model = contact_point_model(vehicle, accelerations=accelerations, elongations=elongations,
                                    contact_mass=contact_mass)
    return model, discretize(model.continuous, time_step, method=discretization)


def _check_discrete(sys_d, field_name: str = "sys_d") -> None:
    if not hasattr(sys_d, "A") or not hasattr(sys_d, "isdtime"):
        raise ParameterError(f"{field_name} must be a discrete control.StateSpace, got {type(sys_d).__name__}")
    if not sys_d.isdtime(strict=True):
        raise ParameterError(f"{field_name} must be a discrete-time system (use discretize first), "
                             f"got dt = {sys_d.dt!r} s")


def augmented_system(sys_d) -> tuple[np.ndarray, np.ndarray]:
    """Augmented matrices of the random-walk input model (Eqs. 31-32).

    .. math::

        \\mathbf A^a = \\begin{bmatrix} \\mathbf A_d & \\mathbf B_d \\\\
                       \\mathbf 0 & \\mathbf I \\end{bmatrix},\\qquad
        \\mathbf G^a = [\\mathbf G_d \\;\\; \\mathbf J_d]

    for the augmented state :math:`\\mathbf x^a_k = [\\mathbf x_k; \\ddot{\\mathbf u}_{cp,k}]`.

    This is the one place that builds them; every estimator and the
    observability test call it.

    Parameters
    ----------
    sys_d : control.StateSpace or tuple of array_like
        Discrete system ``(A_d, B_d, G_d, J_d)``, as a ``control.StateSpace``
        with a sampling time or as a tuple of the four matrices.

    Returns
    -------
    A_a : ndarray, shape (n_x + n_u, n_x + n_u)
    G_a : ndarray, shape (n_y, n_x + n_u)
    """
    if isinstance(sys_d, tuple):
        A_d, B_d, G_d, J_d = (np.atleast_2d(np.asarray(matrix, dtype=float)) for matrix in sys_d)
    else:
        _check_discrete(sys_d)
        A_d, B_d = np.asarray(sys_d.A, dtype=float), np.asarray(sys_d.B, dtype=float)
        G_d, J_d = np.asarray(sys_d.C, dtype=float), np.asarray(sys_d.D, dtype=float)
    n_x, n_u = B_d.shape
    A_a = np.block([[A_d, B_d], [np.zeros((n_u, n_x)), np.eye(n_u)]])       # Eq. 32
    G_a = np.hstack([G_d, J_d])                                               # Eq. 32
    return A_a, G_a


@dataclass(frozen=True, eq=False)
class ObservabilityReport:
    """Observability of the augmented discrete system (Eqs. 31-32).

    Attributes
    ----------
    observable : bool
        ``rank == n_states`` and ``pbh_rank_at_1 == n_states``.
    rank : int
        Rank of the observability matrix of ``(A^a, G^a)``, from the
        orthogonal staircase form (rank decisions by SVD with relative
        tolerance ``rtol``).
    n_states : int
        Augmented state dimension ``n_x + n_u``.
    pbh_rank_at_1 : int
        Rank of ``[A^a - I; G^a]`` (Popov-Belevitch-Hautus test at z = 1,
        the eigenvalue of the random-walk input).
    condition_number : float
        sigma_max / sigma_min of the block-normalised observability matrix
        (inf when rank-deficient), -.
    singular_values : ndarray
        Singular values of the block-normalised observability matrix
        ``[G; G F / ||G F||; ...]``, ``F = A^a - I``, descending, -.
    rtol : float
        The relative tolerance used, -.
    verdict : str
        One line in plain words.
    """

    observable: bool
    rank: int
    n_states: int
    pbh_rank_at_1: int
    condition_number: float
    singular_values: np.ndarray
    rtol: float
    verdict: str

    def to_dict(self) -> dict:
        """JSON-ready dict (plain Python types; an infinite condition number becomes None)."""
        condition = float(self.condition_number)
        return {
            "observable": bool(self.observable),
            "rank": int(self.rank),
            "n_states": int(self.n_states),
            "pbh_rank_at_1": int(self.pbh_rank_at_1),
            "condition_number": condition if np.isfinite(condition) else None,
            "singular_values": [float(value) for value in self.singular_values],
            "rtol": float(self.rtol),
            "verdict": self.verdict,
        }


def _staircase_rank(F: np.ndarray, G: np.ndarray, rtol: float) -> int:
    """Dimension of the observable subspace of (F, G) by the orthogonal staircase algorithm.

    At each step the current output block is reduced by an SVD; the
    directions it sees are split off and the coupling block of the rest
    becomes the next output block.  Rank decisions: singular values above
    ``rtol * ||G||_2`` for the first block and ``rtol * ||F||_2`` after.
    The same subspace as the rank of [G; G F; G F^2; ...], without forming
    powers (whose rows are nearly parallel when dt is small).
    """
    n = F.shape[0]
    tolerance = rtol * max(np.linalg.norm(G, 2), np.finfo(float).tiny)
    F_scale = np.linalg.norm(F, 2)
    remaining_A, block = F.copy(), G.copy()
    observed = 0
    while remaining_A.shape[0] > 0 and block.size:
        _, singular_values, Vt = np.linalg.svd(block, full_matrices=True)
        rank = int(np.sum(singular_values > tolerance))
        if rank == 0:
            break
        observed += rank
        if rank == remaining_A.shape[0]:
            break
        V = Vt.T
        transformed = V.T @ remaining_A @ V
        block = transformed[:rank, rank:]
        remaining_A = transformed[rank:, rank:]
        tolerance = rtol * max(F_scale, np.finfo(float).tiny)
    return min(observed, n)


def _pbh_rank_at_1(F: np.ndarray, G: np.ndarray, rtol: float) -> int:
    """Rank of [F; G] with each block scaled to unit 2-norm (the PBH test at z = 1, F = A^a - I)."""
    F_norm = max(np.linalg.norm(F, 2), np.finfo(float).tiny)
    G_norm = max(np.linalg.norm(G, 2), np.finfo(float).tiny)
    singular = np.linalg.svd(np.vstack([F / F_norm, G / G_norm]), compute_uv=False)
    return int(np.sum(singular > rtol * singular[0])) if singular.size else 0


def _balanced_pair(F: np.ndarray, G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(D^-1 F D, S G D): a diagonal state similarity and output scaling that leave observability alone.

    D balances F (:func:`scipy.linalg.matrix_balance`, powers of two, no
    permutation), so states in different units (m, m/s, m/s^2) weigh
    alike; S scales each output row of G D to unit 2-norm, so channels in
    m and in m/s^2 weigh alike.  Both are invertible, so the rank of the
    observability matrix is unchanged.
    """
    if F.size:
        _, (scaling, _) = scipy.linalg.matrix_balance(F, permute=False, separate=True)
        F = F * (1.0 / scaling)[:, None] * scaling[None, :]
        G = G * scaling[None, :]
    norms = np.linalg.norm(G, axis=1)
    G = G / np.where(norms > 0, norms, 1.0)[:, None]
    return F, G


def observability(sys_d, *, rtol: float = OBSERVABILITY_RTOL) -> ObservabilityReport:
    """Observability of the augmented system ``(A^a, G^a)`` of Eqs. 31-32.

    The augmented state (vehicle states and contact accelerations) is
    observable when the observability matrix

    .. math::

        \\mathcal O = \\begin{bmatrix} \\mathbf G^a \\\\ \\mathbf G^a \\mathbf A^a \\\\ \\vdots \\\\
                      \\mathbf G^a (\\mathbf A^a)^{N-1} \\end{bmatrix}

    has rank N.  Its row space equals that of the same matrix built with
    :math:`\\mathbf F = \\mathbf A^a - \\mathbf I` instead of
    :math:`\\mathbf A^a` (binomial expansion).  The rank is computed by the
    orthogonal staircase algorithm [2] on ``(F, G^a)`` after a diagonal
    balancing of the states and a scaling of each output to unit norm
    (neither changes the rank; both make the test independent of the units
    of the states and channels), SVD rank decisions
    with relative tolerance ``rtol`` (module constant
    :data:`OBSERVABILITY_RTOL` = 1e-9); the singular values and condition
    number reported are those of the block-normalised matrix
    ``[G^a; G^a F / ||G^a F||; ...]``, which can be large for an observable
    system with widely spread poles.  The PBH rank at z = 1 [3]

    .. math:: \\operatorname{rank}\\begin{bmatrix} \\mathbf A^a - \\mathbf I \\\\ \\mathbf G^a \\end{bmatrix}

    (each block scaled to unit norm) is below N exactly when some constant
    input with its steady state gives zero output, i.e. the DC gain from
    the contact accelerations to the outputs is rank-deficient.

    Parameters
    ----------
    sys_d : control.StateSpace
        Discrete system ``(A_d, B_d, G_d, J_d)``, e.g. from :func:`discretize`.
    rtol : float
        Relative rank tolerance, - (> 0).

    Returns
    -------
    ObservabilityReport
    """
    rtol = check_positive("rtol", rtol, "")
    A_a, G_a = augmented_system(sys_d)
    size = A_a.shape[0]
    F, G_a = _balanced_pair(A_a - np.eye(size), G_a)
    rank = _staircase_rank(F, G_a, rtol)

    F_norm = max(np.linalg.norm(F, 2), np.finfo(float).tiny)
    G_norm = max(np.linalg.norm(G_a, 2), np.finfo(float).tiny)
    pbh = np.vstack([F / F_norm, G_a / G_norm])
    pbh_singular = np.linalg.svd(pbh, compute_uv=False)
    pbh_rank = int(np.sum(pbh_singular > rtol * pbh_singular[0])) if pbh_singular.size else 0

    blocks, block = [], G_a.copy()
    for _ in range(size):
        norm = np.linalg.norm(block, 2)
        if norm == 0.0:
            break
        block = block / norm
        blocks.append(block)
        block = block @ F
    singular_values = np.linalg.svd(np.vstack(blocks), compute_uv=False) if blocks else np.zeros(0)
    singular_values = singular_values[:size]
    if rank == size and singular_values.size == size and singular_values[-1] > 0:
        condition = float(singular_values[0] / singular_values[-1])
    else:
        condition = float("inf")

    n_inputs = int(np.asarray(sys_d.B).shape[1])
    # The PBH test at z = 1 is exact for that eigenvalue: a rank-deficient [A^a - I; G^a] proves
    # unobservability, whatever the staircase decided on nearly parallel rows (fewer sensors than
    # wheels can reach a numerically full staircase rank at a condition number of 1e18).
    observable = rank == size and pbh_rank == size
    if observable:
        verdict = (f"observable: the augmented system (states and {n_inputs} contact acceleration(s)) has "
                   f"full observability rank {rank} of {size}")
    elif rank == size:
        condition = float("inf")
        verdict = (f"NOT observable: PBH rank at z = 1 is {pbh_rank} of {size} (the observability matrix is "
                   f"numerically full, but some constant contact acceleration gives no steady output: too few "
                   f"or ill-placed sensors for {n_inputs} input(s))")
    else:
        verdict = (f"NOT observable: observability rank {rank} of {size}, "
                   f"{size - rank} direction(s) of the augmented state cannot be seen in the outputs")
        if pbh_rank < size:
            verdict += (f"; PBH rank at z = 1 is {pbh_rank} of {size}: some constant contact acceleration "
                        f"gives no steady output (too few or ill-placed sensors for {n_inputs} input(s))")
    return ObservabilityReport(observable=observable, rank=rank, n_states=size, pbh_rank_at_1=pbh_rank,
                               condition_number=condition, singular_values=read_only(singular_values),
                               rtol=rtol, verdict=verdict)


#: The name in docs/developer/interfaces.md.
observability_report = observability


def warn_if_unobservable(sys_d, *, rtol: float = OBSERVABILITY_RTOL) -> ObservabilityReport:
    """Check the augmented system and warn (:class:`UnobservableWarning`) if it is not observable.

    Parameters
    ----------
    sys_d : control.StateSpace
        Discrete system ``(A_d, B_d, G_d, J_d)``.
    rtol : float
        Relative rank tolerance, -.

    Returns
    -------
    ObservabilityReport
    """
    report = observability(sys_d, rtol=rtol)
    if not report.observable:
        warnings.warn(f"augmented system is {report.verdict}; the contact-acceleration estimate will not "
                      f"converge to the truth", UnobservableWarning, stacklevel=2)
    return report


def _default_sensor_sets(vehicle) -> dict[str, tuple[tuple[str, ...], tuple[str, ...]]]:
    dofs, suspensions = tuple(vehicle.dof_names), tuple(vehicle.suspension_names)
    body = "body" if "body" in dofs else dofs[0]
    sets = {f"{body} acceleration": ((body,), ()), "all accelerations": (dofs, ())}
    if suspensions:
        sets["elongations"] = ((), suspensions)
        sets["accelerations + elongations"] = (dofs, suspensions)
    return sets


def observability_survey(vehicle, dt: float, *, contact_mass: float = 1e-3,
                         method: Literal["tustin", "zoh", "foh"] = "tustin",
                         sensor_sets: Mapping[str, tuple[Sequence[str], Sequence[str]]] | None = None,
                         rtol: float = OBSERVABILITY_RTOL) -> dict[str, ObservabilityReport]:
    """Observability of the augmented system for several sensor sets of one vehicle.

    Parameters
    ----------
    vehicle : VehicleModel
        The vehicle, with at least one DOF.
    dt : float
        Sampling interval, s (> 0).
    contact_mass : float
        Contact mass eps, kg (> 0).
    method : {"tustin", "zoh", "foh"}
        Discretisation method.
    sensor_sets : mapping of str to (accelerations, elongations), optional
        Label -> (DOF names, suspension names).  Default: body acceleration
        only; all DOF accelerations; all elongations; all accelerations and
        all elongations (the last two only if the vehicle has suspensions).
    rtol : float
        Relative rank tolerance, -.

    Returns
    -------
    dict of str to ObservabilityReport
        In the order of the sensor sets.
    """
    sets = _default_sensor_sets(vehicle) if sensor_sets is None else dict(sensor_sets)
    reports: dict[str, ObservabilityReport] = {}
    for label, (accelerations, elongations) in sets.items():
        built = contact_point_model(vehicle, accelerations=accelerations, elongations=elongations,
                                    contact_mass=contact_mass)
        reports[label] = observability(discretize(built, dt, method=method), rtol=rtol)
    return reports


#: Most sensors :func:`minimal_observable_sensor_sets` surveys (2^n - 1 subsets at worst).
SURVEY_MAX_SENSORS = 16


@dataclass(frozen=True)
class SensorSetSurvey:
    """The minimal observable sensor sets of a vehicle (:func:`minimal_observable_sensor_sets`).

    Attributes
    ----------
    accelerations : tuple of str
        The accelerometers surveyed (DOF names).
    elongations : tuple of str
        The elongation sensors surveyed (suspension names).
    minimal : tuple of (tuple of str, tuple of str)
        Every minimal observable set as ``(accelerations, elongations)``:
        the augmented system is observable with it and with none of its
        proper subsets; fewest sensors first.
    subsets_checked : int
        Sensor subsets whose observability was computed (supersets of a
        minimal set are observable and not checked).
    """

    accelerations: tuple[str, ...]
    elongations: tuple[str, ...]
    minimal: tuple[tuple[tuple[str, ...], tuple[str, ...]], ...]
    subsets_checked: int

    def to_dict(self) -> dict:
        """``{"accelerations", "elongations", "minimal": [{"accelerations", "elongations"}], "subsets_checked"}``."""
        return {"accelerations": list(self.accelerations), "elongations": list(self.elongations),
                "minimal": [{"accelerations": list(a), "elongations": list(e)} for a, e in self.minimal],
                "subsets_checked": int(self.subsets_checked)}


def minimal_observable_sensor_sets(vehicle, dt: float, *, contact_mass: float = 1e-3,
                                   method: Literal["tustin", "zoh", "foh"] = "tustin",
                                   accelerations: Sequence[str] | None = None,
                                   elongations: Sequence[str] | None = None,
                                   rtol: float = OBSERVABILITY_RTOL) -> SensorSetSurvey:
    """Every minimal set of accelerometers and elongation sensors that makes the augmented system observable.

    A set is *minimal* when the augmented system (Eqs. 31-32) is
    observable with it (:func:`observability`) and with none of its proper
    subsets.  Adding an output never lowers the observability rank, so the
    subsets are checked by increasing size and the supersets of a minimal
    set are skipped: a set of size k that is observable and holds no smaller
    minimal set is minimal.  Sets of fewer sensors than wheels are never
    observable (the PBH rank at z = 1 is at most the number of vehicle
    states plus the number of outputs) and are not checked.  The model is built and discretised once with
    every sensor; a sensor subset is a subset of the discrete outputs (each
    output row of ``G_d``, ``J_d`` depends on its own row of ``G``, ``J``
    only, for every discretisation method).

    Parameters
    ----------
    vehicle : VehicleModel
        The vehicle.
    dt : float
        Sampling interval, s (> 0).
    contact_mass : float
        Contact mass eps, kg (> 0).
    method : {"tustin", "zoh", "foh"}
        Discretisation method.
    accelerations : sequence of str, optional
        Accelerometers available (DOF names); default every DOF.
    elongations : sequence of str, optional
        Elongation sensors available (suspension names); default every
        suspension.
    rtol : float
        Relative rank tolerance, -.

    Returns
    -------
    SensorSetSurvey

    Raises
    ------
    vbitools.errors.ResourceLimitError
        More than :data:`SURVEY_MAX_SENSORS` sensors to survey.
    """

    rtol = check_positive("rtol", rtol, "")
    dofs = tuple(vehicle.dof_names) if accelerations is None else tuple(accelerations)
    suspensions = tuple(vehicle.suspension_names) if elongations is None else tuple(elongations)
    count = len(dofs) + len(suspensions)
    if count > SURVEY_MAX_SENSORS:
        raise ResourceLimitError(f"the survey of {count} sensors would check up to {2 ** count - 1} subsets; "
                                 f"at most {SURVEY_MAX_SENSORS} sensors are surveyed (name fewer in "
                                 f"accelerations and elongations)")
    built = contact_point_model(vehicle, accelerations=dofs, elongations=suspensions, contact_mass=contact_mass)
    A_a, G_a = augmented_system(discretize(built, dt, method=method))
    size = A_a.shape[0]
    # The balancing depends on F alone and the output scaling row by row, so balancing once and
    # selecting rows gives what observability() computes for each subset.
    F, G_all = _balanced_pair(A_a - np.eye(size), G_a)
    sensors = [("a", name) for name in dofs] + [("e", name) for name in suspensions]
    minimal: list[tuple[int, ...]] = []
    checked = 0
    total = 2 ** count - 1
    # Fewer sensors than wheels cannot be observable: rank [A^a - I; G^a] <= n_x + (number of outputs)
    # (the last n_u rows of A^a - I are zero), below n_x + n_u (PBH at z = 1).
    fewest = int(np.asarray(built.continuous.B).shape[1])
    visited = sum(math.comb(count, k) for k in range(1, min(fewest, count + 1)))
    for k in range(fewest, count + 1):
        for rows in itertools.combinations(range(count), k):
            visited += 1
            chosen = set(rows)
            if any(chosen.issuperset(found) for found in minimal):
                continue
            checked += 1
            if _pbh_rank_at_1(F, G_all[list(rows)], rtol) == size and _staircase_rank(F, G_all[list(rows)],
                                                                                       rtol) == size:
                minimal.append(rows)
            if checked % 64 == 0:
                report("observability survey", visited / total)
    report("observability survey", 1.0)
    sets = tuple((tuple(sensors[i][1] for i in rows if sensors[i][0] == "a"),
                  tuple(sensors[i][1] for i in rows if sensors[i][0] == "e")) for rows in minimal)
    return SensorSetSurvey(accelerations=dofs, elongations=suspensions, minimal=sets, subsets_checked=checked)


# ---------------------------------------------------------------------------
# JSON
# ---------------------------------------------------------------------------


def state_space_to_json(continuous, discrete) -> dict:
    """Continuous and discrete state-space matrices as a JSON-ready dict.

    Parameters
    ----------
    continuous : control.StateSpace
        Continuous system ``(A_c, B_c, G, J)``.
    discrete : control.StateSpace
        Its discretisation ``(A_d, B_d, G_d, J_d)``, with ``dt`` in s.

    Returns
    -------
    dict
        ``{"continuous": {"A", "B", "C", "D"}, "discrete": {"A", "B", "C",
        "D", "dt"}, "inputs": [...], "outputs": [...], "states": [...]}``,
        matrices as lists of lists of float.
    """
    _check_discrete(discrete, "discrete")
    if not continuous.isctime(strict=True):
        raise ParameterError(f"continuous must be a continuous-time system, got dt = {continuous.dt!r} s")

    def matrices(sys) -> dict:
        return {key: np.asarray(getattr(sys, key), dtype=float).tolist() for key in ("A", "B", "C", "D")}

    document = {"continuous": matrices(continuous), "discrete": matrices(discrete)}
    document["discrete"]["dt"] = float(discrete.dt)
    document["inputs"] = list(continuous.input_labels)
    document["outputs"] = list(continuous.output_labels)
    document["states"] = list(continuous.state_labels)
    return document
