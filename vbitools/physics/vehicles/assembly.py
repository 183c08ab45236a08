"""Assembly of a vehicle description into a :class:`~vbitools.physics.vehicles.model.VehicleModel`.

:func:`assemble_vehicle` builds the matrices of the vehicle equation of motion from
bodies, axles, suspensions, tyres and hinges; :class:`VehicleDescription` holds such a
description and :func:`vehicle_layout` the degrees of freedom and their names.
"""

from __future__ import annotations


from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from vbitools._validation import check_nonnegative
from vbitools.errors import ParameterError
from vbitools.physics.vehicles.components import Axle, Body, Hinge, Suspension, Tyre, _check_name
from vbitools.physics.vehicles.model import VehicleModel, _check_unique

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
    (:func:`vbitools.physics.vehicles.description.vehicle_description_from_mapping`),
    :meth:`assemble` gives the numeric :class:`VehicleModel` and
    :func:`vbitools.modelling.symbolic.symbolic_vehicle` the symbolic one.  Frozen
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
    (:func:`vbitools.modelling.symbolic.symbolic_vehicle`) share one code path.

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


