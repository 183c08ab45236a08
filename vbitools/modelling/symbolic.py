"""Symbolic (SymPy) derivation of the contact-point state-space model.

The numeric route (:mod:`vbitools.modelling.contact_point`) works from the eigenvectors of the
modified vehicle.  This module derives the same model (Eqs. 9-27 of the
contact-point estimation paper) from symbols, for the vehicle presets of
:mod:`vbitools.physics.vehicles`, and turns the result into numbers by substitution
or :func:`sympy.lambdify`.

Two routes give the matrices :math:`\\mathbf A_c, \\mathbf B_c, \\mathbf G,
\\mathbf J` in a basis :math:`\\mathbf V` of the flexible subspace (the
M-orthogonal complement of the rigid-body null space of K), with modal mass
:math:`\\mathbf M_\\eta = \\mathbf V^T \\mathbf M \\mathbf V`:

* ``"modal"``: :math:`\\mathbf V = \\Phi_{flex}` in closed form (sprung mass:
  one flexible mode; quarter car: the 2x2 reduced eigenproblem solved with
  the quadratic formula), :math:`\\mathbf M_\\eta = \\mathbf I` -- the
  paper's formulas verbatim;
* ``"basis"``: no eigenvectors.  :math:`\\mathbf V = \\mathbf P \\mathbf E_S`,
  the M-orthogonal projector :math:`\\mathbf P = \\mathbf I - \\mathbf N
  (\\mathbf N^T \\mathbf M \\mathbf N)^{-1} \\mathbf N^T \\mathbf M` applied
  to the coordinates S that are not pivots of the rigid modes N, and
  :math:`\\mathbf M_\\eta^{-1} = \\mathbf M_S^{-1} + \\varepsilon^{-1}
  \\mathbf N_S \\mathbf N_S^T` in closed form (Woodbury, with N scaled so
  that its pivot rows are the identity).

With a general modal mass the paper's formulas become

.. math::

    \\Lambda = \\mathbf M_\\eta^{-1}\\mathbf V^T \\mathbf K \\mathbf V,\\quad
    \\mathbf Z = \\mathbf M_\\eta^{-1}\\mathbf V^T \\mathbf C \\mathbf V,\\quad
    \\mathbf I_{flex} = \\mathbf M_\\eta^{-1}\\mathbf V^T \\mathbf W \\mathbf D^{-1}
        \\mathbf W^T \\mathbf V - \\mathbf I,\\quad
    \\mathbf B_c = \\begin{bmatrix} 0 \\\\ \\mathbf M_\\eta^{-1}\\mathbf V^T \\mathbf W
        \\mathbf D^{-1}\\end{bmatrix},

    \\mathbf I_{mod} = \\mathbf M^{-1}\\mathbf W \\mathbf D^{-1}\\mathbf W^T \\mathbf V - \\mathbf V,
    \\qquad \\mathbf D = \\mathbf W^T \\mathbf M^{-1} \\mathbf W = \\varepsilon^{-1}\\mathbf I,

and A_c, G, J as in Eqs. 23 and 26; the transfer function does not depend
on the basis.  The products that cancel the contact mass are formed as
:math:`\\mathbf I_{flex}\\Lambda = -\\mathbf M_\\eta^{-1}\\mathbf V^T
\\mathbf P_v \\mathbf K \\mathbf V` and :math:`\\mathbf I_{mod}\\Lambda =
-\\mathbf M^{-1}\\mathbf P_v\\mathbf K\\mathbf V` (docs/symbolic.md); the
derivation scripts in ``derivations/`` prove these identities.

References
----------
.. [1] The method paper, "A generalized contact point response estimation
   via on-board sensing", Sections 3.1-3.2, Eqs. 9-27.
.. [2] M. A. Woodbury, "Inverting modified matrices", Memorandum Report 42,
   Statistical Research Group, Princeton University, 1950.
"""

from __future__ import annotations

import itertools
import textwrap
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Literal

import numpy as np
import sympy as sp

from vbitools._validation import check_choice, check_positive
from vbitools.errors import ParameterError
from vbitools.modelling.contact_point import _select_channels, _state_space, input_names, state_names
from vbitools.physics.vehicles import PRESET_DESCRIPTIONS, VehicleDescription, VehicleModel, vehicle_from_preset
from vbitools.physics.vehicles.description import vehicle_description_from_mapping

__all__ = [
    "SYMBOLIC_PRESETS",
    "MODAL_ROUTE_MAX_MODES",
    "PRINT_DENSE_MAX_ENTRIES",
    "SymbolicVehicle",
    "SymbolicContactPointModel",
    "symbolic_vehicle",
    "parameter_values",
    "derive_contact_point_model",
    "modified_matrices",
    "limit_is_finite",
]

#: Presets with a symbolic description (moving-force has no DOF).  The first four keep the
#: paper's symbols; the others are derived from their generic description (component symbols).
SYMBOLIC_PRESETS = ("sprung-mass", "quarter-car", "two-axle", "three-axle", "tractor-semitrailer",
                    "three-axle-walking-beam")

#: Largest number of flexible modes with closed-form eigenvectors in the modal route.  Beyond four
#: no closed form can exist (the characteristic polynomial has degree > 4; Abel-Ruffini).
MODAL_ROUTE_MAX_MODES = 2

#: The contact-mass symbol, kg.
CONTACT_MASS = sp.Symbol("epsilon", positive=True)


@dataclass(frozen=True, eq=False)
class SymbolicVehicle:
    """Symbolic matrices of a vehicle preset (the same conventions as :mod:`vbitools.physics.vehicles`).

    Attributes
    ----------
    name : str
        Preset name.
    dof_names, suspension_names : tuple of str
        As in the numeric :class:`~vbitools.physics.vehicles.VehicleModel`.
    parameters : tuple of sympy.Symbol
        The physical symbols, in a fixed order.
    descriptions : dict of str to str
        Symbol name -> meaning and unit.
    mass_matrix, stiffness_matrix, damping_matrix : sympy.ImmutableMatrix
        m_v, k_v (suspension only), c_v, shape (n, n).
    contact_matrix : sympy.ImmutableMatrix
        W_v, shape (n, p).
    tyre_stiffness, tyre_damping : sympy.ImmutableMatrix
        k_lambda and c_lambda, shape (p, 1).
    elongation_matrix : sympy.ImmutableMatrix
        Psi over [u_v; u_cp], shape (n_susp, n + p).
    rigid_modes : sympy.ImmutableMatrix
        Rigid-body motions of the modified vehicle over [u_v; u_cp]
        (heave; pitch for a pitching body), shape (n + p, m0).
    values : dict of str to float or None
        Symbol name -> number of the description the vehicle was derived
        from (generic vehicles); None for the paper presets (see
        :func:`parameter_values`).
    description : VehicleDescription or None
        The generic description, or None for the paper presets.
    """

    name: str
    dof_names: tuple[str, ...]
    suspension_names: tuple[str, ...]
    parameters: tuple[sp.Symbol, ...]
    descriptions: dict
    mass_matrix: sp.ImmutableMatrix
    stiffness_matrix: sp.ImmutableMatrix
    damping_matrix: sp.ImmutableMatrix
    contact_matrix: sp.ImmutableMatrix
    tyre_stiffness: sp.ImmutableMatrix
    tyre_damping: sp.ImmutableMatrix
    elongation_matrix: sp.ImmutableMatrix
    rigid_modes: sp.ImmutableMatrix
    values: dict | None = None
    description: object = None

    @property
    def n_dofs(self) -> int:
        """Number of vehicle DOFs n."""
        return len(self.dof_names)

    @property
    def n_axles(self) -> int:
        """Number of axles (contact points) p."""
        return int(self.contact_matrix.shape[1])


def _positive(name: str) -> sp.Symbol:
    return sp.Symbol(name, positive=True)


def _sprung_mass() -> SymbolicVehicle:
    m, k, c = _positive("m"), _positive("k"), _positive("c")
    return SymbolicVehicle(
        name="sprung-mass", dof_names=("body",), suspension_names=("suspension0",), parameters=(m, k, c),
        descriptions={"m": "body mass (body_mass), kg", "k": "suspension stiffness (suspension_stiffness), N/m",
                      "c": "suspension damping (suspension_damping), N s/m"},
        mass_matrix=sp.ImmutableMatrix([[m]]), stiffness_matrix=sp.ImmutableMatrix([[0]]),
        damping_matrix=sp.ImmutableMatrix([[0]]), contact_matrix=sp.ImmutableMatrix([[1]]),
        tyre_stiffness=sp.ImmutableMatrix([k]), tyre_damping=sp.ImmutableMatrix([c]),
        elongation_matrix=sp.ImmutableMatrix([[1, -1]]), rigid_modes=sp.ImmutableMatrix([[1], [1]]))


def _quarter_car() -> SymbolicVehicle:
    m_b, m_w, k_s, c_s, k_t, c_t = (_positive(s) for s in ("m_b", "m_w", "k_s", "c_s", "k_t", "c_t"))
    psi = sp.Matrix([[1, -1]])
    return SymbolicVehicle(
        name="quarter-car", dof_names=("body", "axle0"), suspension_names=("suspension0",),
        parameters=(m_b, m_w, k_s, c_s, k_t, c_t),
        descriptions={"m_b": "body mass (body_mass), kg", "m_w": "axle mass (axle_masses), kg",
                      "k_s": "suspension stiffness, N/m", "c_s": "suspension damping, N s/m",
                      "k_t": "tyre stiffness, N/m", "c_t": "tyre damping, N s/m"},
        mass_matrix=sp.ImmutableMatrix(sp.diag(m_b, m_w)),
        stiffness_matrix=sp.ImmutableMatrix(k_s * psi.T * psi),
        damping_matrix=sp.ImmutableMatrix(c_s * psi.T * psi),
        contact_matrix=sp.ImmutableMatrix([[0], [1]]),
        tyre_stiffness=sp.ImmutableMatrix([k_t]), tyre_damping=sp.ImmutableMatrix([c_t]),
        elongation_matrix=sp.ImmutableMatrix([[1, -1, 0]]), rigid_modes=sp.ImmutableMatrix([[1], [1], [1]]))


def _body_on_axles(name: str, count: int) -> SymbolicVehicle:
    """Body (heave, pitch) on ``count`` axles; symbols numbered from 1 (Table 1 of the paper)."""
    m_c, I_c = _positive("m_c"), _positive("I_c")
    m_w = [_positive(f"m_w{i + 1}") for i in range(count)]
    k = [_positive(f"k_{i + 1}") for i in range(count)]
    c = [_positive(f"c_{i + 1}") for i in range(count)]
    k_l = [_positive(f"k_lambda{i + 1}") for i in range(count)]
    c_l = [_positive(f"c_lambda{i + 1}") for i in range(count)]
    l = [_positive(f"l_{i + 1}") for i in range(count)]
    lever_arms = [l[0]] + [-value for value in l[1:]]          # front axle in front of the CG, others behind
    n = 2 + count
    psi_rows = []
    for i, arm in enumerate(lever_arms):
        row = sp.zeros(1, n)
        row[0], row[1], row[2 + i] = 1, arm, -1                 # (z + a theta) - z_axle
        psi_rows.append(row)
    k_v = sp.zeros(n, n)
    c_v = sp.zeros(n, n)
    for row, k_i, c_i in zip(psi_rows, k, c):
        k_v += k_i * row.T * row
        c_v += c_i * row.T * row
    W_v = sp.zeros(n, count)
    for i in range(count):
        W_v[2 + i, i] = 1
    Psi = sp.Matrix.vstack(*[row.row_join(sp.zeros(1, count)) for row in psi_rows])
    heave = [1, 0] + [1] * count + [1] * count
    pitch = [0, 1] + lever_arms + lever_arms
    descriptions = {"m_c": "body mass (body_mass), kg", "I_c": "pitch inertia (pitch_inertia), kg m^2"}
    for i in range(count):
        j = i + 1
        descriptions[f"m_w{j}"] = f"mass of axle{i} (axle_masses[{i}]), kg"
        descriptions[f"k_{j}"] = f"stiffness of suspension{i} (suspension_stiffness[{i}]), N/m"
        descriptions[f"c_{j}"] = f"damping of suspension{i} (suspension_damping[{i}]), N s/m"
        descriptions[f"k_lambda{j}"] = f"stiffness of tyre {i} (tyre_stiffness[{i}]), N/m"
        descriptions[f"c_lambda{j}"] = f"damping of tyre {i} (tyre_damping[{i}]), N s/m"
        side = "in front of" if i == 0 else "behind"
        descriptions[f"l_{j}"] = f"distance of axle{i} {side} the centre of gravity (axle_distances[{i}]), m"
    return SymbolicVehicle(
        name=name, dof_names=("body", "pitch") + tuple(f"axle{i}" for i in range(count)),
        suspension_names=tuple(f"suspension{i}" for i in range(count)),
        parameters=(m_c, I_c, *m_w, *k, *c, *k_l, *c_l, *l), descriptions=descriptions,
        mass_matrix=sp.ImmutableMatrix(sp.diag(m_c, I_c, *m_w)), stiffness_matrix=sp.ImmutableMatrix(k_v),
        damping_matrix=sp.ImmutableMatrix(c_v), contact_matrix=sp.ImmutableMatrix(W_v),
        tyre_stiffness=sp.ImmutableMatrix(k_l), tyre_damping=sp.ImmutableMatrix(c_l),
        elongation_matrix=sp.ImmutableMatrix(Psi),
        rigid_modes=sp.ImmutableMatrix(sp.Matrix([heave, pitch]).T))


_BUILDERS = {
    "sprung-mass": _sprung_mass,
    "quarter-car": _quarter_car,
    "two-axle": lambda: _body_on_axles("two-axle", 2),
    "three-axle": lambda: _body_on_axles("three-axle", 3),
}


def _check_preset(preset_name: str) -> str:
    if preset_name == "moving-force":
        raise ParameterError("preset_name 'moving-force' has no vehicle DOF, so no contact-point model; "
                             f"choose one of {', '.join(SYMBOLIC_PRESETS)}")
    if preset_name not in _BUILDERS:
        raise ParameterError(f"preset_name must be one of {', '.join(SYMBOLIC_PRESETS)}; got {preset_name!r}")
    return preset_name


def _symbol(name: str) -> sp.Symbol:
    """The SymPy symbol of a generic parameter: masses, inertias and stiffnesses positive,
    dampings non-negative, lever arms real."""
    if name.startswith(("m_", "I_", "k_")):
        return sp.Symbol(name, positive=True)
    if name.startswith("c_"):
        return sp.Symbol(name, nonnegative=True)
    return sp.Symbol(name, real=True)


def _description_values(description) -> tuple[dict[str, float], dict[str, str]]:
    """(symbol name -> number, symbol name -> description) of a VehicleDescription."""
    values: dict[str, float] = {}
    texts: dict[str, str] = {}

    def record(name, value, text):
        values[name] = float(value)
        texts[name] = text
        return value

    description.layout().matrices(record)
    return values, texts


def _generic_vehicle(description, name: str | None = None) -> SymbolicVehicle:
    """Symbolic matrices of a VehicleDescription, one symbol per physical parameter."""
    layout = description.layout()
    symbols: dict[str, sp.Symbol] = {}
    values: dict[str, float] = {}
    texts: dict[str, str] = {}

    def scalar(symbol_name, value, text):
        if symbol_name not in symbols:
            symbols[symbol_name] = _symbol(symbol_name)
            values[symbol_name] = float(value)
            texts[symbol_name] = text
        return symbols[symbol_name]

    matrices = layout.matrices(scalar)
    slack = sorted(name for name, value in values.items() if name.startswith("k_suspension") and value == 0.0)
    if slack:
        # The rigid modes are derived for positive stiffnesses; a spring of zero stiffness changes them.
        raise ParameterError(f"symbolic derivation: {', '.join(slack)} = 0 N/m; the derivation takes every suspension "
                             f"stiffness as positive (a zero one changes the rigid modes): remove that suspension or "
                             f"give it a stiffness")
    n, p = len(layout.dof_names), len(layout.tyre_order)
    W_v = sp.Matrix(matrices["contact_matrix"].tolist()) if n else sp.zeros(0, p)
    rigid = _generic_rigid_modes(layout, matrices, W_v)
    return SymbolicVehicle(
        name=name or description.name, dof_names=layout.dof_names, suspension_names=layout.suspension_names,
        parameters=tuple(symbols.values()), descriptions=texts,
        mass_matrix=sp.ImmutableMatrix(matrices["mass_matrix"].tolist()),
        stiffness_matrix=sp.ImmutableMatrix(matrices["stiffness_matrix"].tolist()),
        damping_matrix=sp.ImmutableMatrix(matrices["damping_matrix"].tolist()),
        contact_matrix=sp.ImmutableMatrix(W_v),
        tyre_stiffness=sp.ImmutableMatrix(list(matrices["tyre_stiffness"])),
        tyre_damping=sp.ImmutableMatrix(list(matrices["tyre_damping"])),
        elongation_matrix=sp.ImmutableMatrix(matrices["elongation_matrix"].tolist()),
        rigid_modes=sp.ImmutableMatrix(rigid), values=values, description=description)


def _generic_rigid_modes(layout, matrices, W_v: sp.Matrix) -> sp.Matrix:
    """Rigid-body motions of the modified vehicle from the geometry and the hinges.

    Every independent body coordinate (heave of the first body of each hinged
    group, every pitch) is one rigid motion: each axle follows the body point
    of its suspension and each contact point its wheel, so that no spring is
    strained.  An axle without a suspension adds its own motion.  Axles hung
    from two or more body points constrain the body motions; the rigid motions
    are then the null space of the suspension rows.
    """
    n = len(layout.dof_names)
    axle_names = [axle.name for axle in layout.axles]
    axle_dof = {name: layout.dof_names.index(name) for name in axle_names}
    supports = matrices["axle_supports"]
    if all(len(rows) <= 1 for rows in supports):
        columns = []
        for j, dof in enumerate(layout.dof_names):
            if dof in axle_dof:
                continue
            u = sp.zeros(n, 1)
            u[j] = 1
            for axle, rows in zip(axle_names, supports):
                if rows:
                    u[axle_dof[axle]] = rows[0][j]
            columns.append(u)
        for axle, rows in zip(axle_names, supports):
            if not rows:
                u = sp.zeros(n, 1)
                u[axle_dof[axle]] = 1
                columns.append(u)
    else:
        strain = sp.Matrix([list(row) for row in matrices["elongation_matrix"][:, :n]])
        columns = strain.nullspace(simplify=True)
    U = sp.Matrix.hstack(*columns)
    return U.col_join(W_v.T * U)


@lru_cache(maxsize=None)
def symbolic_vehicle(vehicle) -> SymbolicVehicle:
    """Symbolic m_v, k_v, c_v, W_v, tyre parameters, Psi and rigid modes of a vehicle.

    Parameters
    ----------
    vehicle : str or VehicleDescription
        A preset name (:data:`SYMBOLIC_PRESETS`) or a generic
        :class:`~vbitools.physics.vehicles.VehicleDescription` (for example from
        :meth:`vbitools.pipeline.scenario.Scenario.vehicle_description`).  The paper
        presets keep the paper's symbols (``m_c``, ``k_1``, ...); generic
        vehicles and the other presets get one symbol per physical parameter
        named after its component: ``m_<body>``, ``I_<body>``, ``m_<axle>``,
        ``k_suspension<i>``, ``c_suspension<i>``, ``a_suspension<i>`` (lever
        arm), ``k_tyre<j>``, ``c_tyre<j>``, ``a_tyre<j>`` (a tyre under a
        body), ``a_hinge<h>_<body>`` (the joint's lever arm on that body);
        suspensions and tyres are numbered front first, as the model's
        elongation channels and contact points.

    Returns
    -------
    SymbolicVehicle
        With ``descriptions`` of every symbol (meaning and unit).
    """

    if isinstance(vehicle, VehicleDescription):
        return _generic_vehicle(vehicle)
    if isinstance(vehicle, str) and vehicle in PRESET_DESCRIPTIONS:
        return _generic_vehicle(PRESET_DESCRIPTIONS[vehicle](), name=vehicle)
    if isinstance(vehicle, str):
        return _BUILDERS[_check_preset(vehicle)]()
    raise ParameterError(f"vehicle must be a preset name ({', '.join(SYMBOLIC_PRESETS)}) or a VehicleDescription, "
                         f"got {type(vehicle).__name__}")


def parameter_values(preset_name, vehicle_or_params=None) -> dict[sp.Symbol, float]:
    """Numbers for the symbols of a vehicle, read from the numeric vehicle or its description.

    Parameters
    ----------
    preset_name : str or VehicleDescription
        What :func:`symbolic_vehicle` was given.
    vehicle_or_params : VehicleModel, VehicleDescription or mapping, optional
        Paper presets: a numeric vehicle built from the preset, or its
        keyword parameters (a scenario's ``[vehicle]`` section; units as in
        :mod:`vbitools.physics.vehicles`).  Generic vehicles: a description with the
        same components, a ``model = "generic"`` ``[vehicle]`` section, or
        (for a preset built from a description) its keyword parameters.
        Default: the preset's defaults or the description's own numbers.

    Returns
    -------
    dict of sympy.Symbol to float
    """

    sv = symbolic_vehicle(preset_name)
    if sv.description is not None:
        return _generic_parameter_values(sv, preset_name, vehicle_or_params, PRESET_DESCRIPTIONS,
                                         VehicleDescription, VehicleModel)
    if isinstance(vehicle_or_params, VehicleModel):
        vehicle = vehicle_or_params
    else:
        params = dict(vehicle_or_params or {})
        params.pop("model", None)
        vehicle = vehicle_from_preset(preset_name, **params)
    if tuple(vehicle.dof_names) != sv.dof_names:
        raise ParameterError(f"vehicle has DOFs {tuple(vehicle.dof_names)!r}, not those of preset "
                             f"{preset_name!r} {sv.dof_names!r}")
    M = np.asarray(vehicle.mass_matrix, dtype=float)
    K = np.asarray(vehicle.stiffness_matrix, dtype=float)
    C = np.asarray(vehicle.damping_matrix, dtype=float)
    k_t = np.asarray(vehicle.tyre_stiffness, dtype=float)
    c_t = np.asarray(vehicle.tyre_damping, dtype=float)
    if preset_name == "sprung-mass":
        numbers = [M[0, 0], k_t[0], c_t[0]]
    elif preset_name == "quarter-car":
        numbers = [M[0, 0], M[1, 1], K[0, 0], C[0, 0], k_t[0], c_t[0]]
    else:
        count = vehicle.n_axles
        arms = np.asarray(vehicle.elongation_matrix, dtype=float)[:, 1]
        distances = [arms[0]] + [-a for a in arms[1:]]
        numbers = ([M[0, 0], M[1, 1]] + [M[2 + i, 2 + i] for i in range(count)]
                   + [K[2 + i, 2 + i] for i in range(count)] + [C[2 + i, 2 + i] for i in range(count)]
                   + list(k_t) + list(c_t) + distances)
    return {symbol: float(value) for symbol, value in zip(sv.parameters, numbers)}


def _generic_parameter_values(sv, key, source, preset_descriptions, description_type, model_type):
    if source is None:
        numbers = sv.values
    elif isinstance(source, description_type):
        numbers = _description_values(source)[0]
    elif isinstance(source, model_type):
        raise ParameterError(f"vehicle_or_params: the symbols of {sv.name!r} are those of its components; give its "
                             f"VehicleDescription or [vehicle] section, not an assembled VehicleModel")
    elif isinstance(source, Mapping):
        params = dict(source)
        model = params.pop("model", None)
        if model == "generic":

            numbers = _description_values(vehicle_description_from_mapping(source))[0]
        elif isinstance(key, str) and key in preset_descriptions and model in (None, key):
            numbers = _description_values(preset_descriptions[key](**params))[0]
        else:
            raise ParameterError(f"vehicle_or_params: vehicle.model = {model!r} does not describe {sv.name!r}")
    else:
        raise ParameterError(f"vehicle_or_params must be a VehicleDescription or a mapping, got {type(source).__name__}")
    names = [symbol.name for symbol in sv.parameters]
    if set(numbers) != set(names):
        extra, missing = sorted(set(numbers) - set(names)), sorted(set(names) - set(numbers))
        raise ParameterError(f"vehicle_or_params: its components do not match those of {sv.name!r} "
                             f"(symbols missing: {', '.join(missing) or 'none'}; unexpected: {', '.join(extra) or 'none'})")
    return {symbol: float(numbers[symbol.name]) for symbol in sv.parameters}


# ---------------------------------------------------------------------------
# Derivation
# ---------------------------------------------------------------------------


def modified_matrices(sv: SymbolicVehicle, contact_mass=CONTACT_MASS):
    """Symbolic M, K, C, W of the modified vehicle (Fig. 3) over ``q = [u_v; u_cp]``.

    Parameters
    ----------
    sv : SymbolicVehicle
    contact_mass : sympy expression
        The contact mass eps, kg (default the symbol ``epsilon``).

    Returns
    -------
    tuple of sympy.Matrix
        ``(M, K, C, W)``.
    """
    n, p = sv.n_dofs, sv.n_axles
    W_v = sp.Matrix(sv.contact_matrix)
    k_t = sp.diag(*sv.tyre_stiffness)
    c_t = sp.diag(*sv.tyre_damping)
    M = sp.diag(sp.Matrix(sv.mass_matrix), contact_mass * sp.eye(p))
    K = sp.Matrix(sp.BlockMatrix([[sp.Matrix(sv.stiffness_matrix) + W_v * k_t * W_v.T, -W_v * k_t],
                                  [-k_t * W_v.T, k_t]]).as_explicit())
    C = sp.Matrix(sp.BlockMatrix([[sp.Matrix(sv.damping_matrix) + W_v * c_t * W_v.T, -W_v * c_t],
                                  [-c_t * W_v.T, c_t]]).as_explicit())
    W = sp.zeros(n, p).col_join(sp.eye(p))
    return M, K, C, W


def _simplify_matrix(matrix, *, how: str = "cancel"):
    function = {"cancel": sp.cancel, "simplify": sp.simplify, "none": lambda e: e}[how]
    return sp.ImmutableMatrix(matrix.shape[0], matrix.shape[1], [function(entry) for entry in matrix])


def limit_is_finite(matrix, symbol=CONTACT_MASS) -> bool:
    """True if every entry (a rational function) has a finite limit as ``symbol`` -> 0.

    Each entry is reduced by :func:`sympy.cancel` to ``p / q`` with no
    common factor; the limit is finite exactly when ``q`` does not vanish
    identically at ``symbol = 0``.

    Parameters
    ----------
    matrix : sympy.Matrix or array_like of sympy expressions
        Entries to check.
    symbol : sympy.Symbol
        The variable that goes to zero (default the contact mass epsilon, kg).
    """
    for entry in sp.Matrix(matrix):
        numerator, denominator = sp.fraction(sp.cancel(sp.together(entry)))
        if sp.expand(denominator.subs(symbol, 0)) == 0:
            return False
    return True


#: Matrices with more entries than this are printed entry by entry (non-zero entries only).
PRINT_DENSE_MAX_ENTRIES = 64

_LATEX_NAMES = {"W_v": r"\mathbf{W}_v", "rigid_modes": r"\mathbf{N}", "A_c": r"\mathbf{A}_c",
                "B_c": r"\mathbf{B}_c", "G": r"\mathbf{G}", "J": r"\mathbf{J}"}


def _nonzero_entries(matrix):
    for i in range(matrix.shape[0]):
        for j in range(matrix.shape[1]):
            if matrix[i, j] != 0:
                yield (i, j), matrix[i, j]


@dataclass(frozen=True, eq=False)
class SymbolicContactPointModel:
    """Symbolic contact-point state-space model (Eqs. 22-27) of a preset.

    Attributes
    ----------
    preset : str
        Preset name.
    route : {"modal", "basis"}
        ``"modal"``: closed-form mass-normalised modes (the paper's basis);
        ``"basis"``: a basis of the flexible subspace without eigenvectors.
    vehicle : SymbolicVehicle
        The symbolic vehicle.
    symbols : tuple of sympy.Symbol
        Physical parameters, then the contact mass if it is kept.
    contact_mass_symbol : sympy.Symbol or None
        ``epsilon`` (kg), or None when the limit eps -> 0 was taken.
    W_v : sympy.ImmutableMatrix
        Contact matrix of the vehicle, (n, p).
    M, K, C, W : sympy.ImmutableMatrix
        Modified-vehicle matrices.
    rigid_modes : sympy.ImmutableMatrix
        Rigid-body null space of K, scaled to the identity on its pivot
        contact coordinates, (n + p, m0).
    basis : sympy.ImmutableMatrix
        V, the flexible-subspace basis (Phi_flex in the modal route), (n + p, m_f).
    modal_mass_inverse : sympy.ImmutableMatrix
        M_eta^-1 = (V^T M V)^-1 (the identity in the modal route), (m_f, m_f).
    left_inverse : sympy.ImmutableMatrix
        L with L V = I and L N = 0: the basis-route coordinates are
        eta = L q = q_S - N_S q_R, and M_eta^-1 V^T = L M^-1, (m_f, n + p).
    Phi : sympy.ImmutableMatrix or None
        ``[Phi_rigid, Phi_flex]`` (modal route only).
    Lambda_flex, Z_flex, I_flex, I_mod : sympy.ImmutableMatrix
        The paper's factors in this basis (Eqs. 13, 24, 27).
    A_c, B_c, G, J : sympy.ImmutableMatrix
        Eqs. 23 and 26.
    accelerations, elongations : tuple of str
        Measured channels.
    input_names, output_names, state_names : tuple of str
        Signal names, as in the numeric route.
    route_note : str
        Which route was taken and why (printed by the CLI).
    key : str or VehicleDescription
        What the model was derived from (a preset name or a description).
    """

    preset: str
    route: str
    vehicle: SymbolicVehicle
    symbols: tuple
    contact_mass_symbol: object
    W_v: sp.ImmutableMatrix
    M: sp.ImmutableMatrix
    K: sp.ImmutableMatrix
    C: sp.ImmutableMatrix
    W: sp.ImmutableMatrix
    rigid_modes: sp.ImmutableMatrix
    left_inverse: sp.ImmutableMatrix
    Phi: object
    A_c: sp.ImmutableMatrix
    B_c: sp.ImmutableMatrix
    G: sp.ImmutableMatrix
    J: sp.ImmutableMatrix
    accelerations: tuple[str, ...]
    elongations: tuple[str, ...]
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    state_names: tuple[str, ...]
    route_note: str = ""
    key: object = None
    _parts: dict = field(default_factory=dict, repr=False)
    _functions: dict = field(default_factory=dict, repr=False)

    def _part(self, name: str) -> sp.ImmutableMatrix:
        # The basis V and the paper's factors (Lambda_flex, Z_flex, I_flex, I_mod, M_eta^-1) of a
        # generic vehicle are formed on first use: A_c, B_c, G, J do not need them, and for an
        # articulated vehicle they are most of the work.
        value = self._parts[name]
        if callable(value):
            value = sp.ImmutableMatrix(value())
            self._parts[name] = value
        return value

    basis = property(lambda self: self._part("basis"), doc="V, the flexible-subspace basis.")
    modal_mass_inverse = property(lambda self: self._part("modal_mass_inverse"), doc="M_eta^-1 = (V^T M V)^-1.")
    Lambda_flex = property(lambda self: self._part("Lambda_flex"), doc="Lambda_flex in this basis (Eq. 13).")
    Z_flex = property(lambda self: self._part("Z_flex"), doc="Z_flex in this basis (Eq. 13).")
    I_flex = property(lambda self: self._part("I_flex"), doc="I_flex in this basis (Eq. 24).")
    I_mod = property(lambda self: self._part("I_mod"), doc="I_mod in this basis (Eq. 27).")

    def matrices(self) -> dict[str, sp.ImmutableMatrix]:
        """``{"A_c", "B_c", "G", "J"}``."""
        return {"A_c": self.A_c, "B_c": self.B_c, "G": self.G, "J": self.J}

    def symbol_descriptions(self) -> dict[str, str]:
        """Symbol name -> meaning and unit, for every symbol of the model (the contact mass last)."""
        table = {symbol.name: self.vehicle.descriptions.get(symbol.name, "") for symbol in self.vehicle.parameters}
        if self.contact_mass_symbol is not None:
            table[self.contact_mass_symbol.name] = ("contact mass of the modified vehicle, kg (the model does not "
                                                    "depend on it)")
        return table

    def _printed_matrices(self) -> dict[str, sp.ImmutableMatrix]:
        return {"W_v": self.W_v, "rigid_modes": self.rigid_modes, **self.matrices()}

    def latex(self) -> str:
        """The symbols (as comments) and W_v, the rigid modes and A_c, B_c, G, J as LaTeX, one per line.

        Matrices with more than :data:`PRINT_DENSE_MAX_ENTRIES` entries are
        printed entry by entry (non-zero entries only).
        """
        lines = [f"% {self.preset} contact-point model ({self.route} route)", f"% {self.route_note}"]
        lines += [f"% {name}: {text}" for name, text in self.symbol_descriptions().items()]
        for name, matrix in self._printed_matrices().items():
            symbol = _LATEX_NAMES[name]
            if len(matrix) <= PRINT_DENSE_MAX_ENTRIES:
                lines.append(f"{symbol} = {sp.latex(matrix)}")
                continue
            lines.append(f"% {symbol}: {matrix.shape[0]} x {matrix.shape[1]}, non-zero entries (0-based indices)")
            for (i, j), entry in _nonzero_entries(matrix):
                lines.append(f"{symbol}_{{{i},{j}}} = {sp.latex(entry)}")
        return "\n".join(lines)

    def pretty(self, width: int | None = 100) -> str:
        """The symbols with their descriptions, then the matrices in SymPy's plain-text form.

        Matrices with more than :data:`PRINT_DENSE_MAX_ENTRIES` entries, or
        whose dense form is wider than ``width``, are listed entry by entry
        (non-zero entries only).

        Parameters
        ----------
        width : int or None
            Longest line, characters (default 100; ``vbitools derive`` passes
            the terminal's width); text and long entries are wrapped, with an
            indented continuation.  None: no wrapping.
        """
        def wrap(text: str, indent: str = "    ") -> str:
            if width is None or len(text) <= width:
                return text
            return textwrap.fill(text, width=max(int(width), 20), subsequent_indent=indent,
                                 break_long_words=True, break_on_hyphens=False)

        blocks = [wrap(f"{self.preset} contact-point model ({self.route} route); inputs "
                       f"{', '.join(self.input_names)}; outputs {', '.join(self.output_names)}; states "
                       f"{', '.join(self.state_names)}"),
                  wrap(self.route_note, "")]
        descriptions = self.symbol_descriptions()
        column = max(len(name) for name in descriptions)
        blocks.append("symbols:\n" + "\n".join(wrap(f"  {name:<{column}}  {text}", " " * (column + 4))
                                                for name, text in descriptions.items()))
        for name, matrix in self._printed_matrices().items():
            if len(matrix) <= PRINT_DENSE_MAX_ENTRIES:
                dense = sp.pretty(matrix, use_unicode=False, wrap_line=False)
                if width is None or max(map(len, dense.splitlines() or [""])) <= width:
                    blocks.append(f"{name} =\n{dense}")
                    continue
            entries = "\n".join(wrap(f"  {name}[{i}, {j}] = {sp.sstr(entry)}", "      ")
                                for (i, j), entry in _nonzero_entries(matrix))
            blocks.append(f"{name}: {matrix.shape[0]} x {matrix.shape[1]}, non-zero entries:\n{entries}")
        return "\n\n".join(blocks)

    def to_json(self) -> dict:
        """The derivation as a JSON-ready dict (expressions as SymPy strings).

        Returns
        -------
        dict
            ``{"vehicle", "route", "route_note", "symbols": {name:
            description}, "dof_names", "suspension_names", "inputs",
            "outputs", "states", "matrices": {"W_v", "rigid_modes", "A_c",
            "B_c", "G", "J"}}``, matrices as lists of rows of strings
            (``rigid_modes``: the rigid-body motions N of the modified
            vehicle, scaled to the identity on the pivot contacts).
        """
        return {
            "vehicle": self.preset, "route": self.route, "route_note": self.route_note,
            "symbols": self.symbol_descriptions(), "dof_names": list(self.vehicle.dof_names),
            "suspension_names": list(self.vehicle.suspension_names), "inputs": list(self.input_names),
            "outputs": list(self.output_names), "states": list(self.state_names),
            "matrices": {name: [[sp.sstr(entry) for entry in matrix.row(i)] for i in range(matrix.shape[0])]
                         for name, matrix in self._printed_matrices().items()},
        }

    def __str__(self) -> str:
        return self.pretty()

    def _lambdified(self, name: str):
        if name not in self._functions:
            self._functions[name] = sp.lambdify(self.symbols, getattr(self, name), modules="numpy", cse=True)
        return self._functions[name]

    def _ordered_values(self, values: Mapping) -> list[float]:
        by_name = {}
        for key, value in values.items():
            by_name[key.name if isinstance(key, sp.Symbol) else str(key)] = value
        missing = [symbol.name for symbol in self.symbols if symbol.name not in by_name]
        if missing:
            raise ParameterError(f"values: missing value(s) for symbol(s) {', '.join(missing)} "
                                 f"(units: {'; '.join(self.vehicle.descriptions.get(m, m + ': contact mass, kg') for m in missing)})")
        return [float(by_name[symbol.name]) for symbol in self.symbols]

    def substitute(self, values: Mapping) -> dict[str, np.ndarray]:
        """Numeric A_c, B_c, G, J for given symbol values (lambdified once, then cached).

        Parameters
        ----------
        values : mapping
            Symbol (or symbol name) -> value, in the units of
            ``vehicle.descriptions``; ``epsilon`` (kg) if the contact mass
            is kept as a symbol.

        Returns
        -------
        dict of str to ndarray
        """
        ordered = self._ordered_values(values)
        result = {}
        for name, matrix in self.matrices().items():
            array = np.array(self._lambdified(name)(*ordered), dtype=float).reshape(matrix.shape)
            result[name] = array
        return result

    def numeric_state_space(self, vehicle_params=None, *, contact_mass: float = 1e-3):
        """Substitute a vehicle and return a named continuous ``control.StateSpace``.

        Parameters
        ----------
        vehicle_params : VehicleModel or mapping, optional
            A numeric vehicle of this preset, or the preset's keyword
            parameters (e.g. a scenario's ``[vehicle]`` section); default
            the preset defaults.
        contact_mass : float
            eps, kg (> 0); ignored when the limit eps -> 0 was taken.

        Returns
        -------
        control.StateSpace
            The same signal names as :func:`vbitools.modelling.contact_point.contact_point_model`.
        """

        values = dict(parameter_values(self.preset if self.key is None else self.key, vehicle_params))
        if self.contact_mass_symbol is not None:
            values[self.contact_mass_symbol] = check_positive("contact_mass", contact_mass, "kg")
        numbers = self.substitute(values)
        return _state_space(numbers["A_c"], numbers["B_c"], numbers["G"], numbers["J"],
                            inputs=self.input_names, outputs=self.output_names, states=self.state_names,
                            name=f"{self.preset}_contact_point_symbolic")


def _pivot_contacts(N: sp.Matrix, n: int, p: int, values: Mapping | None = None) -> list[int]:
    """A set of m0 contact coordinates on which the rigid modes are invertible.

    Without numbers, the first such set (front first).  With the numbers of a
    description (generic vehicles), the set whose rows of N are best
    conditioned at those numbers (largest ``|det|``), so that the basis is
    well defined for the vehicle at hand, not only for generic symbols.
    """
    m0 = N.shape[1]
    if values:
        numeric = np.array(N.subs({_symbol(name): value for name, value in values.items()}), dtype=float)
        best, best_rows = 0.0, None
        for rows in itertools.combinations(range(n, n + p), m0):
            size = abs(float(np.linalg.det(numeric[list(rows)])))
            if size > best * (1 + 1e-12):
                best, best_rows = size, list(rows)
        if best_rows is not None and sp.simplify(N.extract(best_rows, list(range(m0))).det()) != 0:
            return best_rows
    for rows in itertools.combinations(range(n, n + p), m0):
        if sp.simplify(N.extract(list(rows), list(range(m0))).det()) != 0:
            return list(rows)
    raise ParameterError("rigid modes: no set of contact coordinates determines the rigid-body motion")


def _closed_form_modes(V: sp.Matrix, M_eta: sp.Matrix, K_eta: sp.Matrix) -> sp.Matrix:
    """Closed-form Y with Y^T M_eta Y = I and Y^T K_eta Y diagonal, for 1 or 2 flexible modes."""
    size = V.shape[1]
    if size == 1:
        return sp.Matrix([[1 / sp.sqrt(M_eta[0, 0])]])
    if size != 2:
        raise ParameterError(f"route 'modal' needs at most 2 flexible modes for a closed form, got {size}")
    A = M_eta.inv() * K_eta                                   # eigenvalues omega^2 of (K_eta, M_eta)
    trace, determinant = A.trace(), A.det()
    discriminant = sp.sqrt(trace**2 - 4 * determinant)
    columns = []
    for sign in (-1, 1):
        omega2 = (trace + sign * discriminant) / 2            # quadratic formula
        y = sp.Matrix([A[0, 1], omega2 - A[0, 0]])            # (A - omega2 I) y = 0, first row
        norm = sp.sqrt((y.T * M_eta * y)[0, 0])
        columns.append(y / norm)
    return sp.Matrix.hstack(*columns)


def _block_inverse(M: sp.Matrix, *, dense: bool = False) -> sp.Matrix:
    """Inverse of a symmetric matrix block by block (the blocks of its sparsity pattern).

    The modified mass matrix is diagonal except for the bodies joined by hinges, whose
    heave and pitch DOFs form small dense blocks; each block is inverted by its adjugate.
    ``dense=True`` treats the whole matrix as one block (a small dense matrix).
    """
    size = M.shape[0]
    inverse = sp.zeros(size, size)
    unassigned = set(range(size))
    while unassigned:
        block, frontier = set(), [min(unassigned)]
        while frontier:
            i = frontier.pop()
            if i in block:
                continue
            block.add(i)
            frontier.extend(j for j in range(size) if j not in block and (dense or M[i, j] != 0))
        unassigned -= block
        rows = sorted(block)
        if len(rows) == 1:
            inverse[rows[0], rows[0]] = 1 / M[rows[0], rows[0]]
            continue
        sub = M.extract(rows, rows)
        determinant = sp.factor(sub.det(method="berkowitz"))
        adjugate = sub.adjugate(method="berkowitz")
        for a, i in enumerate(rows):
            for b, j in enumerate(rows):
                inverse[i, j] = sp.cancel(adjugate[a, b] / determinant)
    return inverse


def _route_note(route: str, flexible: int) -> str:
    if route == "modal":
        return (f"modal route: closed-form mass-normalised modes Phi ({flexible} flexible), the paper's "
                f"formulas verbatim")
    if flexible > 4:
        reason = (f"the {flexible} flexible modes have no closed-form eigenvectors (their characteristic "
                  f"polynomial has degree {flexible} > 4, so no formula in radicals exists: Abel-Ruffini)")
    elif flexible > MODAL_ROUTE_MAX_MODES:
        reason = (f"closed forms for {flexible} flexible modes exist (degree <= 4) but are unwieldy and not "
                  f"implemented")
    else:
        reason = "chosen (route='modal' gives the closed-form modes)"
    return (f"basis route: {reason}; the model is written in an eigenvector-free basis V of the flexible "
            f"subspace, which gives the same transfer function as the modal form")


@lru_cache(maxsize=64)
def _derive_cached(preset_name: str, accelerations: tuple, elongations: tuple, keep_contact_mass: bool,
                   route: str) -> SymbolicContactPointModel:

    sv = symbolic_vehicle(preset_name)
    n, p = sv.n_dofs, sv.n_axles
    eps = CONTACT_MASS
    M, K, C, W = modified_matrices(sv, eps)
    Psi = sp.Matrix(sv.elongation_matrix)
    N = sp.Matrix(sv.rigid_modes)
    for label, matrix in (("K", K), ("C", C), ("Psi", Psi)):
        if any(sp.expand(entry) != 0 for entry in matrix * N):
            raise ParameterError(f"symbolic vehicle {sv.name!r}: {label} does not vanish on the rigid modes")
    m0 = N.shape[1]
    pivots = _pivot_contacts(N, n, p, sv.values)
    N = sp.Matrix(N * N.extract(pivots, list(range(m0))).inv()).applyfunc(sp.cancel)   # identity on pivots
    N_scaled = N
    others = [i for i in range(n + p) if i not in pivots]
    identity = sp.eye(n + p)
    E_S = identity.extract(list(range(n + p)), others)
    E_R = identity.extract(list(range(n + p)), pivots)
    N_S = N.extract(others, list(range(m0)))
    # V: M-orthogonal projection of the non-pivot coordinates onto the complement of the rigid modes.
    def flexible_basis():
        if sv.description is None:
            return E_S - N_scaled * ((N_scaled.T * M * N_scaled).inv() * N_scaled.T * M * E_S)
        # P = I - N (N^T M N)^-1 N^T M does not depend on how the columns of N are scaled: use the
        # unscaled rigid modes, whose entries are polynomials (adjugate / determinant stay polynomial;
        # with the rational pivot-scaled N the determinant alone takes minutes).
        N_poly = sp.Matrix(sv.rigid_modes)
        gram = (N_poly.T * M * N_poly).applyfunc(sp.expand)
        determinant = sp.expand(gram.det(method="berkowitz"))
        X_poly = (gram.adjugate(method="berkowitz") * (N_poly.T * M * E_S)).applyfunc(sp.expand) / determinant
        return E_S - N_poly * X_poly

    # L: the left inverse of V that annihilates the rigid modes, eta = L q = q_S - N_S q_R;
    # M_eta^-1 V^T = L M^-1 (docs/symbolic.md), M_eta^-1 by Woodbury (M diagonal, N_R = I).
    L = E_S.T - N_S * E_R.T
    M_inverse = _block_inverse(M)                             # m_v is not diagonal with hinges

    def modal_mass_inverse_basis():
        if sv.description is None:                            # diagonal M: Woodbury with N_R = I
            return (sp.diag(*[1 / M[i, i] for i in others]) + N_S * N_S.T / eps).applyfunc(sp.cancel)
        return (L * M_inverse * L.T).applyfunc(sp.cancel)

    Phi = None
    contacts = list(range(n, n + p))
    parts: dict = {}
    if route == "modal":
        V = flexible_basis()
        M_eta = (V.T * M * V).applyfunc(sp.cancel)
        K_eta = (E_S.T * K * E_S).applyfunc(sp.cancel)        # V^T K V = E_S^T K E_S since K N = 0
        Y = _closed_form_modes(V, M_eta, K_eta)
        basis = V * Y if V.shape[1] > 1 else (V * Y).applyfunc(sp.simplify)
        Phi_rigid = N * sp.Matrix(N.T * M * N).cholesky(hermitian=False).T.inv()
        Phi = sp.ImmutableMatrix(sp.Matrix.hstack(Phi_rigid.applyfunc(sp.simplify), basis))
        m_f = basis.shape[1]
        Q = basis.T                                          # M_eta^-1 basis^T with M_eta = I
        KB, CB, PsiB = K * basis, C * basis, Psi * basis
        how = "simplify" if basis.shape[1] == 1 else "none"
        W_basis = basis.extract(contacts, list(range(m_f)))  # W^T Phi_flex
        parts = {"basis": basis, "modal_mass_inverse": sp.eye(m_f),
                 "I_flex": Q * W * eps * W_basis - sp.eye(m_f),                     # Eq. 24
                 "I_mod": W * W_basis - basis}                                      # Eq. 27: M^-1 W eps = W
    else:
        m_f = E_S.shape[1]
        Q = L * M_inverse
        KB, CB, PsiB = K * E_S, C * E_S, Psi * E_S          # K V = K E_S etc. (K N = C N = Psi N = 0)
        how = "cancel"
        memo: dict = {}

        def V_once():
            if "V" not in memo:
                memo["V"] = sp.Matrix(flexible_basis())
            return memo["V"]

        parts = {"basis": V_once, "modal_mass_inverse": modal_mass_inverse_basis,
                 # Eq. 24 with Q W eps = L W; Eq. 27 with M^-1 W eps = W; W^T V = contact rows of V.
                 "I_flex": lambda: (L.extract(list(range(m_f)), contacts)
                                    * V_once().extract(contacts, list(range(m_f))) - sp.eye(m_f)),
                 "I_mod": lambda: W * V_once().extract(contacts, list(range(m_f))) - V_once()}
        if sv.description is None:                            # the paper presets: everything at once
            parts = {name: value() for name, value in parts.items()}
    parts["Lambda_flex"] = (lambda: Q * KB) if sv.description is not None else Q * KB   # Eq. 13
    parts["Z_flex"] = (lambda: Q * CB) if sv.description is not None else Q * CB

    P_v = identity - W * W.T                                  # keeps the vehicle rows
    # contact-mass cancellation done algebraically (proved in derivations/):
    A_c = sp.Matrix(sp.BlockMatrix([[sp.zeros(m_f, m_f), sp.eye(m_f)],
                                    [-Q * P_v * KB, -Q * P_v * CB]]).as_explicit())       # Eq. 23
    B_c = sp.zeros(m_f, p).col_join(Q * W * eps)                                          # Eq. 23
    dof_index = {name: i for i, name in enumerate(sv.dof_names)}
    H = sp.zeros(len(accelerations), n + p)
    for row, name in enumerate(accelerations):
        H[row, dof_index[name]] = 1
    suspension_index = {name: i for i, name in enumerate(sv.suspension_names)}
    S = sp.zeros(len(elongations), len(sv.suspension_names))
    for row, name in enumerate(elongations):
        S[row, suspension_index[name]] = 1
    G = (-H * M_inverse * P_v * KB).row_join(-H * M_inverse * P_v * CB).col_join(
        (S * PsiB).row_join(sp.zeros(len(elongations), m_f)))                             # Eq. 26
    J = (H * M_inverse * W * eps).col_join(sp.zeros(len(elongations), p))                # Eq. 26

    simplified = {name: _simplify_matrix(matrix, how=how) for name, matrix in
                  {"A_c": A_c, "B_c": B_c, "G": G, "J": J}.items()}
    symbols = tuple(sv.parameters)
    if keep_contact_mass:
        symbols = symbols + (eps,)
        contact_symbol = eps
    else:
        for name, matrix in simplified.items():
            if not limit_is_finite(matrix, eps):
                raise ParameterError(f"{sv.name}: {name} has no finite limit as the contact mass -> 0 "
                                     f"in the {route} route")
        simplified = {name: _simplify_matrix(matrix.subs(eps, 0), how="cancel") for name, matrix in simplified.items()}
        contact_symbol = None
    outputs = tuple(f"{name}_acceleration" for name in accelerations) + tuple(
        f"{name}_elongation" for name in elongations)
    parts_model = SymbolicContactPointModel(
        preset=sv.name, route=route, vehicle=sv, symbols=symbols, contact_mass_symbol=contact_symbol,
        W_v=sv.contact_matrix, M=sp.ImmutableMatrix(M), K=sp.ImmutableMatrix(K), C=sp.ImmutableMatrix(C),
        W=sp.ImmutableMatrix(W), rigid_modes=sp.ImmutableMatrix(N), left_inverse=sp.ImmutableMatrix(L), Phi=Phi,
        A_c=simplified["A_c"], B_c=simplified["B_c"], G=simplified["G"], J=simplified["J"],
        accelerations=accelerations, elongations=elongations, input_names=input_names(p),
        output_names=outputs, state_names=state_names(m_f), route_note=_route_note(route, m_f), key=preset_name,
        _parts=parts)
    return parts_model


def derive_contact_point_model(preset_name, *, accelerations: Sequence[str] | None = None,
                               elongations: Sequence[str] | None = None, contact_mass_symbol: bool = True,
                               route: Literal["auto", "modal", "basis"] = "auto") -> SymbolicContactPointModel:
    """Derive A_c, B_c, G, J of a preset symbolically (Eqs. 22-27).

    .. math::

        \\mathbf A_c = \\begin{bmatrix} 0 & \\mathbf I \\\\ -\\mathbf M_\\eta^{-1}\\mathbf V^T
            \\mathbf P_v\\mathbf K\\mathbf V & -\\mathbf M_\\eta^{-1}\\mathbf V^T\\mathbf P_v
            \\mathbf C\\mathbf V \\end{bmatrix},\\quad
        \\mathbf B_c = \\begin{bmatrix} 0 \\\\ \\varepsilon\\,\\mathbf M_\\eta^{-1}\\mathbf V^T
            \\mathbf W \\end{bmatrix}

    (equal to Eq. 23 with :math:`\\mathbf V = \\Phi_{flex}`,
    :math:`\\mathbf M_\\eta = \\mathbf I`).

    Parameters
    ----------
    preset_name : str or VehicleDescription
        A preset of :data:`SYMBOLIC_PRESETS` or a generic vehicle
        description (see :func:`symbolic_vehicle` for the symbols).
    accelerations : sequence of str, optional
        Measured DOF accelerations (DOF names); default all DOFs.
    elongations : sequence of str, optional
        Measured suspension elongations; default all suspensions.
    contact_mass_symbol : bool
        Keep the contact mass as the symbol ``epsilon`` (kg); False takes
        the limit eps -> 0 (basis route; raises if it is not finite).
    route : {"auto", "modal", "basis"}
        ``"modal"`` uses closed-form mass-normalised modes (at most
        :data:`MODAL_ROUTE_MAX_MODES` flexible modes: sprung mass, quarter
        car); ``"basis"`` needs no
        eigenvectors; ``"auto"`` is ``"modal"`` for the sprung mass when
        the contact mass is kept, else ``"basis"`` (the quarter car's
        closed-form modes are long expressions; ask for them explicitly).

    Returns
    -------
    SymbolicContactPointModel
        Results are cached per (preset, channels, options).

    Raises
    ------
    ValueError
        For ``moving-force`` (no DOF), an unknown preset, unknown channels,
        no channels, or the modal route where no closed form is available.
    """

    sv = symbolic_vehicle(preset_name)
    check_choice("route", route, ("auto", "modal", "basis"))
    accelerations = sv.dof_names if accelerations is None else _select_channels(
        "accelerations", accelerations, sv.dof_names, "_acceleration")
    elongations = sv.suspension_names if elongations is None else _select_channels(
        "elongations", elongations, sv.suspension_names, "_elongation")
    if not accelerations and not elongations:
        raise ParameterError("accelerations and elongations: at least one measured channel is needed, got none")
    if route == "auto":
        route = "modal" if preset_name == "sprung-mass" and contact_mass_symbol else "basis"
    flexible = sv.n_dofs + sv.n_axles - sv.rigid_modes.shape[1]
    if route == "modal" and flexible > MODAL_ROUTE_MAX_MODES:
        raise ParameterError(f"route 'modal' has no closed-form eigenvectors for {sv.name!r} ({flexible} flexible "
                             f"modes; closed forms are implemented for at most {MODAL_ROUTE_MAX_MODES}); "
                             f"use route='basis'")
    if route == "modal" and not contact_mass_symbol:
        raise ParameterError("contact_mass_symbol=False (limit eps -> 0) needs route='basis': mass-normalised modes "
                             "of the contact DOFs have no finite limit")
    return _derive_cached(preset_name, tuple(accelerations), tuple(elongations), bool(contact_mass_symbol), route)
