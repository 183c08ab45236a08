"""The preset vehicles of vbitools and :func:`vehicle_from_preset`.

References
----------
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
from collections.abc import Callable

import numpy as np

from vbitools._validation import as_float_array, check_nonnegative, check_positive
from vbitools.errors import ParameterError
from vbitools.physics.vehicles.assembly import VehicleDescription, assemble_vehicle
from vbitools.physics.vehicles.components import Axle, Body, Hinge, Suspension, Tyre, _plausible
from vbitools.physics.vehicles.description import vehicle_description_from_mapping
from vbitools.physics.vehicles.model import VehicleModel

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
        (:func:`vbitools.physics.vehicles.description.vehicle_description_from_mapping`).

    Raises
    ------
    ValueError
        Unknown preset name or parameter.
    """
    if name == "generic":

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

