"""Tests of vbitools.physics.vehicles: matrices, statics, frequencies, conventions, validation.

Sources of reference values are named next to each check: the
contact-point estimation paper (§4.1 sprung mass, Table 1 two-axle truck),
closed forms (single- and two-DOF oscillators, lever rule), and equations of
motion written out by hand in this file.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vbitools.physics.vehicles import (
    GOLDEN_CAR_RATIOS,
    PRESETS,
    Axle,
    Body,
    Suspension,
    Tyre,
    VehicleModel,
    assemble_vehicle,
    moving_force,
    quarter_car,
    sprung_mass,
    three_axle,
    two_axle,
    vehicle_from_preset,
)

G = 9.81

# Paper, Table 1 (two-axle truck).
MC, IC, MW1, MW2 = 4480.0, 5520.0, 800.0, 710.0
KS, CS, KT, CT = 798e3, 46.42e3, 702e3, 1.6e3
L1, L2 = 2.6, 3.0


def _hand_two_axle_matrices():
    """EOM of the Table 1 truck written from Newton's laws (not via assemble_vehicle).

    Suspension forces (compression positive, acting up on the body):
    F1 = k (z1 - z - l1 th), F2 = k (z2 - z + l2 th); tyre forces
    T_i = kt (r_i - z_i).
        mc z''  = F1 + F2
        Ic th'' = l1 F1 - l2 F2
        m1 z1'' = -F1 + T1
        m2 z2'' = -F2 + T2
    Moving everything displacement-dependent to the left gives K below
    (on rigid ground, r = 0).
    """
    M = np.diag([MC, IC, MW1, MW2])
    K = np.array([
        [2 * KS, KS * (L1 - L2), -KS, -KS],
        [KS * (L1 - L2), KS * (L1**2 + L2**2), -KS * L1, KS * L2],
        [-KS, -KS * L1, KS + KT, 0.0],
        [-KS, KS * L2, 0.0, KS + KT],
    ])
    C_suspension = np.array([
        [2 * CS, CS * (L1 - L2), -CS, -CS],
        [CS * (L1 - L2), CS * (L1**2 + L2**2), -CS * L1, CS * L2],
        [-CS, -CS * L1, CS, 0.0],
        [-CS, CS * L2, 0.0, CS],
    ])
    return M, K, C_suspension


# ---------------------------------------------------------------------------
# Sprung mass (paper §4.1)
# ---------------------------------------------------------------------------


def test_sprung_mass_frequency_matches_paper_and_formula():
    vehicle = sprung_mass()
    frequency = vehicle.natural_frequencies()
    # Closed form f = sqrt(k/m)/(2 pi) with k = 1.595 MN/m, m = 5.75 t (paper §4.1) = 2.651 Hz.
    np.testing.assert_allclose(frequency, [2.651], rtol=1e-3)
    np.testing.assert_allclose(frequency, [math.sqrt(1.595e6 / 5750.0) / (2 * math.pi)], rtol=1e-12)


def test_sprung_mass_matrices_follow_contract():
    # Contract (docs/developer/interfaces.md): body rests directly on the contact point.
    vehicle = sprung_mass()
    assert vehicle.dof_names == ("body",)
    assert vehicle.suspension_names == ("suspension0",)
    np.testing.assert_array_equal(vehicle.mass_matrix, [[5750.0]])
    np.testing.assert_array_equal(vehicle.stiffness_matrix, [[0.0]])
    np.testing.assert_array_equal(vehicle.damping_matrix, [[0.0]])
    np.testing.assert_array_equal(vehicle.contact_matrix, [[1.0]])
    np.testing.assert_array_equal(vehicle.tyre_stiffness, [1.595e6])
    np.testing.assert_array_equal(vehicle.tyre_damping, [3.2e3])
    np.testing.assert_array_equal(vehicle.elongation_matrix, [[1.0, -1.0]])
    np.testing.assert_array_equal(vehicle.axle_offsets, [0.0])
    np.testing.assert_array_equal(vehicle.translation_vector, [1.0])
    assert vehicle.n_dofs == 1 and vehicle.n_axles == 1


def test_moving_force_shapes_and_load():
    vehicle = moving_force()
    default_force = (4480 + 800 + 710) * 9.81  # paper Table 1 truck weight
    assert vehicle.n_dofs == 0 and vehicle.n_axles == 1
    assert vehicle.mass_matrix.shape == (0, 0)
    assert vehicle.stiffness_matrix.shape == (0, 0)
    assert vehicle.damping_matrix.shape == (0, 0)
    assert vehicle.contact_matrix.shape == (0, 1)
    assert vehicle.elongation_matrix.shape == (0, 1)
    np.testing.assert_array_equal(vehicle.tyre_stiffness, [0.0])
    np.testing.assert_array_equal(vehicle.tyre_damping, [0.0])
    np.testing.assert_allclose(vehicle.axle_forces, [default_force], rtol=1e-15)
    np.testing.assert_allclose(vehicle.static_axle_loads, [default_force], rtol=1e-15)
    assert vehicle.natural_frequencies().shape == (0,)
    assert vehicle.static_displacement([0.01]).shape == (0,)
    np.testing.assert_allclose(moving_force(force=1e5).static_axle_loads, [1e5], rtol=1e-15)


# ---------------------------------------------------------------------------
# Two-axle truck (paper Table 1)
# ---------------------------------------------------------------------------


def test_two_axle_layout():
    vehicle = two_axle()
    assert vehicle.dof_names == ("body", "pitch", "axle0", "axle1")
    assert vehicle.suspension_names == ("suspension0", "suspension1")
    np.testing.assert_allclose(vehicle.axle_offsets, [0.0, 5.6], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(vehicle.contact_matrix, np.eye(4)[:, 2:])
    np.testing.assert_array_equal(vehicle.translation_vector, [1.0, 0.0, 1.0, 1.0])
    np.testing.assert_array_equal(vehicle.tyre_stiffness, [KT, KT])
    np.testing.assert_array_equal(vehicle.tyre_damping, [CT, CT])


def test_two_axle_matrices_match_hand_written_equations():
    M, K, C_suspension = _hand_two_axle_matrices()
    vehicle = two_axle()
    np.testing.assert_allclose(vehicle.mass_matrix, M, rtol=1e-14)
    np.testing.assert_allclose(vehicle.coupled_stiffness, K, rtol=1e-13, atol=1e-6)
    np.testing.assert_allclose(vehicle.damping_matrix, C_suspension, rtol=1e-13, atol=1e-8)
    # k_v excludes the tyres: K minus the tyre springs on the axle diagonal.
    np.testing.assert_allclose(vehicle.stiffness_matrix, K - np.diag([0, 0, KT, KT]), rtol=1e-13, atol=1e-6)


def test_two_axle_frequencies_match_independent_eigensolution():
    M, K, _ = _hand_two_axle_matrices()
    # Independent route: eigenvalues of M^-1 K (non-symmetric solver), omega = sqrt(lambda).
    eigenvalues = np.sort(np.real(np.linalg.eigvals(np.linalg.solve(M, K))))
    reference = np.sqrt(eigenvalues) / (2 * np.pi)
    np.testing.assert_allclose(two_axle().natural_frequencies(), reference, rtol=1e-10)


def test_two_axle_static_loads_follow_lever_rule():
    vehicle = two_axle()
    weight = (MC + MW1 + MW2) * G
    # Body weight shared by the lever rule, axle weights go straight down.
    front = MC * G * L2 / (L1 + L2) + MW1 * G
    rear = MC * G * L1 / (L1 + L2) + MW2 * G
    np.testing.assert_allclose(vehicle.static_axle_loads, [front, rear], rtol=1e-12)
    np.testing.assert_allclose(vehicle.static_axle_loads.sum(), weight, rtol=1e-12)
    np.testing.assert_allclose(vehicle.total_mass, MC + MW1 + MW2, rtol=1e-15)
    np.testing.assert_allclose(vehicle.gravity_force, [-MC * G, 0.0, -MW1 * G, -MW2 * G], rtol=1e-15)


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_static_loads_sum_to_weight_for_every_preset(name):
    vehicle = PRESETS[name]()
    expected = vehicle.gravity * vehicle.total_mass + vehicle.axle_forces.sum()
    np.testing.assert_allclose(vehicle.static_axle_loads.sum(), expected, rtol=1e-12)
    assert np.all(vehicle.static_axle_loads > 0)


# ---------------------------------------------------------------------------
# Static displacement on a displaced road
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["sprung-mass", "quarter-car", "two-axle", "three-axle"])
def test_uniform_road_lift_translates_vehicle_rigidly(name):
    vehicle = PRESETS[name]()
    lift = 0.012
    displacement = vehicle.static_displacement(np.full(vehicle.n_axles, lift))
    # Raising every contact by the same amount is a rigid translation: u = lift * t, no spring strains.
    np.testing.assert_allclose(displacement, lift * vehicle.translation_vector, rtol=0, atol=1e-14)
    np.testing.assert_allclose(vehicle.static_displacement(np.zeros(vehicle.n_axles)), 0.0, atol=0)


def test_two_axle_front_lift_pitches_body_nose_up():
    vehicle = two_axle()
    lift = 0.01
    u = vehicle.static_displacement([lift, 0.0])
    # Statically determinate (two supports): the axle loads cannot change, so no spring changes
    # length; axle0 and the body point above it rise by the lift, the rear stays, and the body
    # rotates nose-up about the rear axle by lift / (l1 + l2).
    np.testing.assert_allclose(u[0] + L1 * u[1], lift, rtol=1e-12)
    np.testing.assert_allclose(u[0] - L2 * u[1], 0.0, atol=1e-15)
    np.testing.assert_allclose(u[1], lift / (L1 + L2), rtol=1e-12)
    np.testing.assert_allclose(u[2:], [lift, 0.0], rtol=1e-12, atol=1e-15)


# ---------------------------------------------------------------------------
# Sign conventions
# ---------------------------------------------------------------------------


def test_elongation_signs_two_axle():
    vehicle = two_axle()
    no_contact = np.zeros(2)
    front_axle_up = np.array([0.0, 0.0, 1e-3, 0.0])
    elongation = vehicle.suspension_elongation(front_axle_up, no_contact)
    # Pushing the front axle up shortens suspension0, leaves suspension1 alone.
    np.testing.assert_allclose(elongation, [-1e-3, 0.0], rtol=0, atol=1e-18)
    body_up = np.array([1e-3, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(vehicle.suspension_elongation(body_up, no_contact), [1e-3, 1e-3], rtol=1e-15)
    nose_up = np.array([0.0, 1e-3, 0.0, 0.0])
    # Pitch positive = front rises: front suspension extends by l1*theta, rear shortens by l2*theta.
    np.testing.assert_allclose(vehicle.suspension_elongation(nose_up, no_contact), [L1 * 1e-3, -L2 * 1e-3],
                               rtol=1e-15)
    # Contact points do not enter an axle suspension.
    np.testing.assert_array_equal(vehicle.elongation_matrix[:, 4:], 0.0)


def test_elongation_signs_sprung_mass():
    vehicle = sprung_mass()
    np.testing.assert_allclose(vehicle.suspension_elongation([1e-3], [0.0]), [1e-3], rtol=1e-15)
    np.testing.assert_allclose(vehicle.suspension_elongation([0.0], [1e-3]), [-1e-3], rtol=1e-15)
    # Time histories (n_time, n) work too.
    history = vehicle.suspension_elongation(np.array([[1.0], [2.0]]), np.array([[0.5], [0.5]]))
    np.testing.assert_allclose(history, [[0.5], [1.5]], rtol=1e-15)


def test_contact_force_is_compression_positive():
    vehicle = two_axle()
    zero = np.zeros(4)
    force = vehicle.contact_force(zero, zero, [1e-3, 0.0], [0.0, 0.0])
    # Eq. 5: lambda = k (u_cp - u_w) + c (du_cp - du_w); road pushed up -> more compression.
    np.testing.assert_allclose(force, [KT * 1e-3, 0.0], rtol=1e-15)
    force = vehicle.contact_force(zero, [0, 0, 1.0, 0], [0.0, 0.0], [0.0, 0.0])
    np.testing.assert_allclose(force, [-CT, 0.0], rtol=1e-15)


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_rigid_translation_strains_nothing(name):
    vehicle = PRESETS[name]()
    t = vehicle.translation_vector
    np.testing.assert_allclose(vehicle.contact_matrix.T @ t, np.ones(vehicle.n_axles) if vehicle.n_dofs else 0.0)
    np.testing.assert_allclose(vehicle.elongation_matrix @ np.concatenate([t, np.ones(vehicle.n_axles)]), 0.0,
                               atol=1e-15)
    np.testing.assert_allclose(vehicle.stiffness_matrix @ t, 0.0, atol=1e-8)


# ---------------------------------------------------------------------------
# Matrix properties
# ---------------------------------------------------------------------------


def _assert_physical(vehicle: VehicleModel) -> None:
    for matrix in (vehicle.mass_matrix, vehicle.stiffness_matrix, vehicle.damping_matrix,
                   vehicle.coupled_stiffness, vehicle.coupled_damping):
        np.testing.assert_array_equal(matrix, matrix.T)
    if vehicle.n_dofs == 0:
        return
    assert np.linalg.eigvalsh(vehicle.mass_matrix).min() > 0
    for matrix in (vehicle.stiffness_matrix, vehicle.damping_matrix, vehicle.coupled_damping):
        eigenvalues = np.linalg.eigvalsh(matrix)
        assert eigenvalues.min() >= -1e-9 * max(1.0, np.abs(eigenvalues).max())
    assert np.linalg.eigvalsh(vehicle.coupled_stiffness).min() > 0


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_matrices_symmetric_semidefinite_for_every_preset(name):
    vehicle = PRESETS[name]()
    _assert_physical(vehicle)
    assert vehicle.name == name


positive = st.floats(min_value=0.1, max_value=10.0, allow_nan=False)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(scales=st.lists(positive, min_size=10, max_size=10))
def test_random_two_axle_vehicles_are_physical(scales):
    # Every parameter of Table 1 multiplied by a random factor in [0.1, 10].
    s = scales
    vehicle = two_axle(body_mass=MC * s[0], pitch_inertia=IC * s[1], axle_masses=(MW1 * s[2], MW2 * s[3]),
                       suspension_stiffness=(KS * s[4], KS * s[5]), suspension_damping=(CS * s[6], CS * s[7]),
                       tyre_stiffness=(KT * s[8], KT * s[9]), tyre_damping=(CT * s[0], CT * s[1]),
                       axle_distances=(L1 * s[2], L2 * s[3]))
    _assert_physical(vehicle)
    weight = G * (MC * s[0] + MW1 * s[2] + MW2 * s[3])
    np.testing.assert_allclose(vehicle.static_axle_loads.sum(), weight, rtol=1e-12)
    l1, l2 = L1 * s[2], L2 * s[3]
    np.testing.assert_allclose(vehicle.static_axle_loads[0], MC * s[0] * G * l2 / (l1 + l2) + MW1 * s[2] * G,
                               rtol=1e-10)
    assert np.all(np.isfinite(vehicle.natural_frequencies()))


@settings(max_examples=30, deadline=None, derandomize=True)
@given(scales=st.lists(positive, min_size=8, max_size=8))
def test_random_three_axle_vehicles_are_physical(scales):
    s = scales
    vehicle = three_axle(body_mass=17000 * s[0], pitch_inertia=9e4 * s[1],
                         axle_masses=(700 * s[2], 1100 * s[3], 1100 * s[4]),
                         suspension_stiffness=(4e5 * s[5], 1e6 * s[6], 1e6 * s[7]),
                         tyre_stiffness=(1.75e6 * s[7], 3.5e6 * s[6], 3.5e6 * s[5]),
                         axle_distances=(3.5 * s[0], 1.0 * s[1], 1.0 * s[1] + 1.3 * s[2]))
    _assert_physical(vehicle)
    np.testing.assert_allclose(vehicle.static_axle_loads.sum(), G * vehicle.total_mass, rtol=1e-12)
    assert np.all(np.diff(vehicle.axle_offsets) > 0)


# ---------------------------------------------------------------------------
# Quarter car and three-axle truck
# ---------------------------------------------------------------------------


def test_quarter_car_golden_car_frequencies_match_two_dof_closed_form():
    vehicle = quarter_car()
    ms = 250.0
    mu = GOLDEN_CAR_RATIOS["axle_mass"] * ms
    ks = GOLDEN_CAR_RATIOS["suspension_stiffness"] * ms
    kt = GOLDEN_CAR_RATIOS["tyre_stiffness"] * ms
    assert vehicle.dof_names == ("body", "axle0")
    np.testing.assert_allclose(np.diag(vehicle.mass_matrix), [ms, mu], rtol=1e-15)
    # Closed form of the undamped 2-DOF quarter car (e.g. Gillespie, Fundamentals of Vehicle Dynamics):
    # w^4 - w^2 (ks/ms + (ks+kt)/mu) + ks kt / (ms mu) = 0.
    b = ks / ms + (ks + kt) / mu
    c = ks * kt / (ms * mu)
    w2 = np.array([(b - math.sqrt(b * b - 4 * c)) / 2, (b + math.sqrt(b * b - 4 * c)) / 2])
    np.testing.assert_allclose(vehicle.natural_frequencies(), np.sqrt(w2) / (2 * np.pi), rtol=1e-12)
    # Golden Car ratios (Sayers 1995): k2 = 63.3, c = 6, k1 = 653 per unit sprung mass.
    np.testing.assert_allclose(vehicle.stiffness_matrix[0, 0] / ms, 63.3, rtol=1e-14)
    np.testing.assert_allclose(vehicle.damping_matrix[0, 0] / ms, 6.0, rtol=1e-14)
    np.testing.assert_allclose(vehicle.tyre_stiffness / ms, [653.0], rtol=1e-14)
    np.testing.assert_array_equal(vehicle.tyre_damping, [0.0])
    np.testing.assert_array_equal(vehicle.elongation_matrix, [[1.0, -1.0, 0.0]])


def test_quarter_car_scales_with_body_mass_and_accepts_overrides():
    # Golden Car parameters are per unit sprung mass: frequencies do not depend on body_mass.
    np.testing.assert_allclose(quarter_car(body_mass=1000.0).natural_frequencies(),
                               quarter_car().natural_frequencies(), rtol=1e-12)
    vehicle = quarter_car(axle_masses=[40.0], suspension_stiffness=2e4, tyre_damping=100.0)
    np.testing.assert_allclose(vehicle.mass_matrix[1, 1], 40.0, rtol=0)
    np.testing.assert_allclose(vehicle.stiffness_matrix[0, 0], 2e4, rtol=0)
    np.testing.assert_allclose(vehicle.tyre_damping, [100.0], rtol=0)


def test_three_axle_layout():
    vehicle = three_axle()
    assert vehicle.dof_names == ("body", "pitch", "axle0", "axle1", "axle2")
    assert vehicle.suspension_names == ("suspension0", "suspension1", "suspension2")
    np.testing.assert_allclose(vehicle.axle_offsets, [0.0, 4.5, 5.8], rtol=1e-15)
    np.testing.assert_array_equal(vehicle.contact_matrix, np.eye(5)[:, 2:])
    np.testing.assert_allclose(vehicle.elongation_matrix[:, :5],
                               [[1, 3.5, -1, 0, 0], [1, -1.0, 0, -1, 0], [1, -2.3, 0, 0, -1]], rtol=1e-15)


def test_three_axle_static_loads_from_hand_equilibrium():
    # Independent route (statically indeterminate, so compliances matter): each axle is a
    # series spring k_e = ks kt/(ks+kt) whose support settles by s_i = m_i g / kt_i under the
    # axle's own weight. The suspension force F_i (compression) satisfies
    # F_i = -k_e,i (w_i + s_i), w_i = heave + a_i pitch; body: sum F = m_b g, sum a F = 0.
    vehicle = three_axle()
    body, axles = 17000.0, np.array([700.0, 1100.0, 1100.0])
    ks = np.array([400e3, 1000e3, 1000e3])
    kt = np.array([1.75e6, 3.5e6, 3.5e6])
    arms = np.array([3.5, -1.0, -2.3])
    ke = ks * kt / (ks + kt)
    settlement = axles * G / kt
    A = np.array([[ke.sum(), (ke * arms).sum()], [(ke * arms).sum(), (ke * arms**2).sum()]])
    rhs = [-body * G - (ke * settlement).sum(), -(ke * arms * settlement).sum()]
    heave, pitch = np.linalg.solve(A, rhs)
    loads = -ke * (heave + arms * pitch + settlement) + axles * G
    np.testing.assert_allclose(loads.sum(), (body + axles.sum()) * G, rtol=1e-12)
    np.testing.assert_allclose(vehicle.static_axle_loads, loads, rtol=1e-12)


def test_three_axle_defaults_are_a_legal_eu_rigid_truck():
    # The defaults are representative, not published (docs/vehicles.md); this checks
    # them against an external source: Council Directive 96/53/EC, Annex I, for a
    # three-axle motor vehicle with a tandem of spacing 1.3 m <= d < 1.8 m:
    # 2.2.1 gross weight <= 25 t; 3.1 single non-driving axle <= 10 t;
    # 3.2 driving axle <= 11.5 t; 3.4(iii) tandem sum <= 18 t. g = 9.81 m/s^2.
    vehicle = three_axle()
    tonnes = vehicle.static_axle_loads / G / 1000.0
    spacing = vehicle.axle_offsets[2] - vehicle.axle_offsets[1]
    assert 1.3 - 1e-9 <= spacing < 1.8          # 1.3 m, up to rounding of 5.8 - 4.5
    assert vehicle.total_mass / 1000.0 <= 25.0
    assert tonnes[0] <= 10.0
    assert np.all(tonnes[1:] <= 11.5)
    assert tonnes[1:].sum() <= 18.0
    # and a loaded truck, not an empty one: at least 70 % of the 25 t limit
    assert vehicle.total_mass / 1000.0 >= 0.7 * 25.0


# ---------------------------------------------------------------------------
# Generic assembly
# ---------------------------------------------------------------------------


def test_assembly_orders_contacts_and_suspensions_front_first():
    # Components given rear first; the model must still put axle 0 / suspension0 at the front.
    vehicle = assemble_vehicle(
        "reversed",
        bodies=[Body("body", 4480.0, 5520.0)],
        axles=[Axle("rear", 710.0), Axle("front", 800.0)],
        suspensions=[Suspension("body", "rear", -3.0, 798e3, 46.42e3),
                     Suspension("body", "front", 2.6, 798e3, 46.42e3)],
        tyres=[Tyre("rear", 702e3, 1.6e3, position=-3.0), Tyre("front", 702e3, 1.6e3, position=2.6)],
    )
    assert vehicle.dof_names == ("body", "pitch", "rear", "front")
    np.testing.assert_allclose(vehicle.axle_offsets, [0.0, 5.6], rtol=1e-15)
    np.testing.assert_array_equal(vehicle.contact_matrix[:, 0], [0, 0, 0, 1])
    np.testing.assert_allclose(vehicle.elongation_matrix[0, :4], [1, 2.6, 0, -1], rtol=1e-15)
    # Same physics as the preset: same frequencies and front/rear loads.
    np.testing.assert_allclose(vehicle.natural_frequencies(), two_axle().natural_frequencies(), rtol=1e-12)
    np.testing.assert_allclose(vehicle.static_axle_loads, two_axle().static_axle_loads, rtol=1e-12)


def test_assembly_two_bodies_names_pitch_dofs_per_body():
    vehicle = assemble_vehicle(
        "two-bodies",
        bodies=[Body("cab", 2000.0, position=4.0), Body("load", 8000.0, 20000.0, position=0.0)],
        axles=[Axle("axle0", 500.0), Axle("axle1", 800.0)],
        suspensions=[Suspension("cab", "axle0", 0.5, 3e5, 1e4), Suspension("load", "axle1", -2.0, 8e5, 2e4)],
        tyres=[Tyre("axle0", 1e6, 0.0, position=4.5), Tyre("axle1", 2e6, 0.0, position=-2.0),
               Tyre("load", 2e6, 0.0, position=2.0)],
    )
    # Several bodies: pitch DOFs are named "<body>_pitch"; the cab is heave-only.
    assert vehicle.dof_names == ("cab", "load", "load_pitch", "axle0", "axle1")
    assert vehicle.n_axles == 3
    np.testing.assert_allclose(vehicle.axle_offsets, [0.0, 2.5, 6.5], rtol=1e-15)
    # The tyre directly under the load body is a suspension: body point minus contact.
    assert vehicle.n_suspensions == 3
    np.testing.assert_allclose(vehicle.elongation_matrix[1], [0, 1, 2.0, 0, 0, 0, -1, 0], rtol=1e-15)
    np.testing.assert_allclose(vehicle.static_axle_loads.sum(), G * vehicle.total_mass, rtol=1e-12)


@pytest.mark.parametrize("kwargs, match", [
    ({"tyres": [Tyre("nowhere", 1e6, 0.0)]}, "nowhere"),
    ({"suspensions": [Suspension("ghost", "axle0", 0.0, 1e5, 0.0)]}, "ghost"),
    ({"tyres": []}, "tyres"),
    ({"tyres": [Tyre("axle0", 1e6, 0.0), Tyre("axle0", 1e6, 0.0)]}, "exactly one tyre"),
])
def test_assembly_rejects_bad_topology(kwargs, match):
    arguments = {"bodies": [Body("body", 100.0)], "axles": [Axle("axle0", 10.0)],
                 "suspensions": [Suspension("body", "axle0", 0.0, 1e4, 0.0)],
                 "tyres": [Tyre("axle0", 1e5, 0.0)]}
    arguments.update(kwargs)
    with pytest.raises(ValueError, match=match):
        assemble_vehicle("bad", **arguments)


def test_assembly_rejects_unsupported_vehicle():
    # A pitching body on a single support point has a zero-stiffness mode on rigid ground.
    with pytest.raises(ValueError, match="coupled_stiffness"):
        assemble_vehicle("wobbly", bodies=[Body("body", 100.0, 10.0)], tyres=[Tyre("body", 1e5, 0.0, 1.0)])


# ---------------------------------------------------------------------------
# Presets registry and validation
# ---------------------------------------------------------------------------


def test_vehicle_from_preset_matches_direct_call():
    assert set(PRESETS) == {"moving-force", "sprung-mass", "quarter-car", "two-axle", "three-axle",
                            "tractor-semitrailer", "three-axle-walking-beam"}
    built = vehicle_from_preset("two-axle", body_mass=5000.0, axle_distances=[2.0, 3.5])
    direct = two_axle(body_mass=5000.0, axle_distances=(2.0, 3.5))
    np.testing.assert_array_equal(built.coupled_stiffness, direct.coupled_stiffness)
    np.testing.assert_array_equal(built.mass_matrix, direct.mass_matrix)


@pytest.mark.parametrize("call, fragments", [
    (lambda: vehicle_from_preset("bus"), ["bus", "two-axle"]),
    (lambda: vehicle_from_preset("two-axle", mass=1.0), ["mass", "two-axle"]),
    (lambda: sprung_mass(body_mass=-1.0), ["body_mass", "-1.0", "kg"]),
    (lambda: sprung_mass(body_mass=0.0), ["body_mass", "0.0", "kg"]),
    (lambda: sprung_mass(suspension_stiffness=float("nan")), ["suspension_stiffness", "nan", "N/m"]),
    (lambda: two_axle(suspension_stiffness=(-1.0, 798e3)), ["suspension_stiffness", "-1.0", "N/m"]),
    (lambda: two_axle(tyre_damping=(float("nan"), 1.6e3)), ["tyre_damping", "nan", "N s/m"]),
    (lambda: two_axle(axle_masses=(800.0,)), ["axle_masses", "length 2", "800.0", "kg"]),
    (lambda: two_axle(axle_masses=(800.0, 0.0)), ["axle_masses", "0.0", "kg"]),
    (lambda: two_axle(pitch_inertia=-5.0), ["pitch_inertia", "-5.0", "kg m^2"]),
    (lambda: two_axle(axle_distances=(2.6, -3.0)), ["axle_distances", "-3.0", "m"]),
    (lambda: two_axle(tyre_stiffness=(0.0, 702e3)), ["tyre_stiffness", "0.0", "N/m"]),
    (lambda: three_axle(axle_distances=(3.5, 1.0)), ["axle_distances", "length 3", "m"]),
    (lambda: three_axle(axle_distances=(3.5, 2.0, 1.0)), ["axle_distances", "2.0", "m"]),
    (lambda: quarter_car(axle_masses=(30.0, 30.0)), ["axle_masses", "length 1", "kg"]),
    (lambda: moving_force(force=-1.0), ["force", "-1.0", "N"]),
    (lambda: Body("body", float("inf")), ["mass", "inf", "kg"]),
    (lambda: Suspension("body", "axle0", 0.0, -2.0, 0.0), ["stiffness", "-2.0", "N/m"]),
    (lambda: Tyre("axle0", 1e6, -3.0), ["damping", "-3.0", "N s/m"]),
])
def test_bad_values_raise_value_error_naming_field_value_unit(call, fragments):
    with pytest.raises(ValueError) as error:
        call()
    for fragment in fragments:
        assert fragment in str(error.value)


def _two_axle_fields(**changes):
    vehicle = two_axle()
    fields = {name: getattr(vehicle, name) for name in (
        "name", "dof_names", "mass_matrix", "stiffness_matrix", "damping_matrix", "contact_matrix",
        "tyre_stiffness", "tyre_damping", "axle_offsets", "translation_vector", "suspension_names",
        "elongation_matrix", "axle_forces", "gravity")}
    fields.update(changes)
    return fields


def test_vehicle_model_round_trip_accepts_its_own_fields():
    rebuilt = VehicleModel(**_two_axle_fields())
    np.testing.assert_array_equal(rebuilt.static_axle_loads, two_axle().static_axle_loads)


@pytest.mark.parametrize("changes, fragments", [
    ({"mass_matrix": np.diag([MC, IC, MW1, -1.0])}, ["mass_matrix", "positive definite", "kg"]),
    ({"mass_matrix": np.diag([MC, IC, MW1])}, ["mass_matrix", "shape", "(4, 4)"]),
    ({"stiffness_matrix": np.triu(two_axle().stiffness_matrix)}, ["stiffness_matrix", "symmetric", "N/m"]),
    ({"damping_matrix": -two_axle().damping_matrix}, ["damping_matrix", "semi-definite", "N s/m"]),
    ({"damping_matrix": np.full((4, 4), np.nan)}, ["damping_matrix", "finite", "N s/m"]),
    ({"tyre_stiffness": np.array([0.0, KT])}, ["tyre_stiffness", "positive", "N/m"]),
    ({"tyre_damping": np.array([CT])}, ["tyre_damping", "length 2", "N s/m"]),
    ({"axle_offsets": np.array([1.0, 5.6])}, ["axle_offsets", "1.0", "m"]),
    ({"axle_offsets": np.array([0.0, -5.6])}, ["axle_offsets", "-5.6", "m"]),
    ({"dof_names": ("body", "body", "axle0", "axle1")}, ["dof_names", "body"]),
    ({"suspension_names": ("s", "s")}, ["suspension_names", "s"]),
    ({"translation_vector": np.array([1.0, 1.0, 1.0, 1.0])}, ["stiffness_matrix", "rigid translation", "N/m"]),
    ({"elongation_matrix": np.ones((2, 6))}, ["elongation_matrix", "rigid translation", "m"]),
    ({"gravity": -9.81}, ["gravity", "-9.81", "m/s^2"]),
])
def test_vehicle_model_validation(changes, fragments):
    with pytest.raises(ValueError) as error:
        VehicleModel(**_two_axle_fields(**changes))
    for fragment in fragments:
        assert fragment in str(error.value)


def test_model_is_immutable():
    vehicle = two_axle()
    with pytest.raises(ValueError):
        vehicle.mass_matrix[0, 0] = 1.0
    with pytest.raises(AttributeError):
        vehicle.name = "other"  # frozen dataclass
    with pytest.raises(ValueError):
        vehicle.coupled_stiffness[0, 0] = 1.0


def test_a_ragged_per_axle_value_is_a_parameter_error_naming_the_field():
    # [1, [2]] is not an array: NumPy's own ValueError must not escape as if it were a bug of vbitools.
    from vbitools.errors import ParameterError

    with pytest.raises(ParameterError, match="tyre_stiffness must be an array of real numbers"):
        two_axle(tyre_stiffness=[1, [2]])
