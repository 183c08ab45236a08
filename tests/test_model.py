"""Tests of vbitools.modelling.contact_point: the contact-point state space, discretisation, observability."""

import json
import warnings

import control
import numpy as np
import pytest
import scipy.linalg

from vbitools.modelling.contact_point import (
    UnobservableWarning,
    augmented_system,
    contact_point_model,
    discretize,
    modified_vehicle,
    observability,
    observability_survey,
    rigid_mode_basis,
    state_space_to_json,
    warn_if_unobservable,
)
from vbitools.physics.vehicles import PRESETS

DOF_PRESETS = ("sprung-mass", "quarter-car", "two-axle", "three-axle")
FREQUENCIES = 2 * np.pi * np.logspace(-1, 2, 60)          # 0.1 - 100 Hz, rad/s


def full_model(name, contact_mass=1e-3, **params):
    vehicle = PRESETS[name](**params)
    return contact_point_model(vehicle, accelerations=vehicle.dof_names, elongations=vehicle.suspension_names,
                               contact_mass=contact_mass)


def frequency_response(sys, omega=FREQUENCIES):
    return np.asarray(sys(1j * omega, squeeze=False))          # (n_outputs, n_inputs, n_frequencies)


def clamped_poles(vehicle):
    """Poles of the vehicle with its contact points held fixed (independent of the modified vehicle)."""
    n = vehicle.n_dofs
    m_inverse = np.linalg.inv(vehicle.mass_matrix)
    A = np.block([[np.zeros((n, n)), np.eye(n)],
                  [-m_inverse @ vehicle.coupled_stiffness, -m_inverse @ vehicle.coupled_damping]])
    return np.linalg.eigvals(A)


def sorted_complex(values):
    values = np.asarray(values, dtype=complex)
    return values[np.lexsort((values.imag, values.real))]


# --- the modified vehicle -------------------------------------------------------------------------


def test_modified_vehicle_matrices_follow_fig_3_for_the_quarter_car():
    # Closed form of Fig. 3: M = diag(m_b, m_w, eps); the tyre spring joins axle and contact.
    vehicle = PRESETS["quarter-car"]()
    modified = modified_vehicle(vehicle, contact_mass=0.01)
    m_b, m_w = np.diag(vehicle.mass_matrix)
    k_s, k_t = vehicle.stiffness_matrix[0, 0], vehicle.tyre_stiffness[0]
    np.testing.assert_allclose(modified.mass_matrix, np.diag([m_b, m_w, 0.01]), rtol=0, atol=0)
    expected_K = np.array([[k_s, -k_s, 0], [-k_s, k_s + k_t, -k_t], [0, -k_t, k_t]])
    np.testing.assert_allclose(modified.stiffness_matrix, expected_K, rtol=1e-15)
    np.testing.assert_array_equal(modified.contact_matrix, [[0], [0], [1]])
    assert modified.coordinate_names == ("body", "axle0", "contact0")


@pytest.mark.parametrize("name, rigid", [("sprung-mass", 1), ("quarter-car", 1), ("two-axle", 2), ("three-axle", 2)])
def test_rigid_mode_count_does_not_depend_on_contact_mass(name, rigid):
    # Heave for every vehicle, plus pitch for a pitching body; the count comes from null(K), eps-free.
    for contact_mass in (1e-6, 1e-3, 1.0):
        model = full_model(name, contact_mass)
        assert model.rigid_mode_count == rigid
        assert model.A_c.shape == (2 * (model.M.shape[0] - rigid),) * 2


def test_eigenvalue_threshold_would_miscount_at_small_contact_mass():
    # Why the count uses null(K): relative to the largest eigenvalue of (K, M) (~ k/eps = 7e11 1/s^2)
    # the two real flexible modes of the two-axle truck (omega^2 = 1.4e3 and 3.4e3 1/s^2) fall under
    # a 1e-8 relative threshold at eps = 1e-6 kg and would be counted as rigid.
    vehicle = PRESETS["two-axle"]()
    modified = modified_vehicle(vehicle, contact_mass=1e-6)
    eigenvalues = scipy.linalg.eigh(modified.stiffness_matrix, modified.mass_matrix, eigvals_only=True)
    naive = int(np.sum(np.abs(eigenvalues) < 1e-8 * eigenvalues.max()))
    assert naive == 4
    assert rigid_mode_basis(modified.stiffness_matrix).shape[1] == 2


def test_two_axle_has_8_states_4_flexible_modes_and_2_rigid_modes():
    model = full_model("two-axle")
    assert model.rigid_mode_count == 2
    assert model.flexible_mode_count == 4
    assert model.continuous.nstates == 8
    assert model.continuous.state_labels == ["xi0", "xi1", "xi2", "xi3", "xi0_rate", "xi1_rate", "xi2_rate",
                                             "xi3_rate"]


@pytest.mark.parametrize("name", DOF_PRESETS)
def test_modes_are_mass_normalised_and_split_exactly(name):
    model = full_model(name, 1e-2)
    size = model.M.shape[0]
    np.testing.assert_allclose(model.Phi.T @ model.M @ model.Phi, np.eye(size), atol=1e-9)        # Eq. 9
    np.testing.assert_allclose(model.Phi @ model.Phi.T @ model.M, np.eye(size), atol=1e-9)        # Phi Phi^T = M^-1
    np.testing.assert_allclose(model.K @ model.Phi_rigid, 0, atol=1e-6 * np.linalg.norm(model.K))
    np.testing.assert_allclose(model.W_Phi_Phi_W, np.eye(model.W.shape[1]) / 1e-2, rtol=1e-12)   # Eq. 16


@pytest.mark.parametrize("name", ("sprung-mass", "two-axle", "three-axle"))
def test_paper_literal_products_equal_the_state_matrix_in_modal_coordinates(name):
    # The states are the basis coordinates eta = T xi; at a moderate eps (where the literal products
    # keep their digits) the paper's modal matrices (Eqs. 23, 26) are blkdiag(T, T)^-1 A_c blkdiag(T, T),
    # blkdiag(T, T)^-1 B_c and G blkdiag(T, T).
    model = full_model(name, 0.1)
    m_f = model.flexible_mode_count
    T2 = scipy.linalg.block_diag(model.modal_transform, model.modal_transform)
    A_modal = np.linalg.solve(T2, model.A_c @ T2)
    B_modal = np.linalg.solve(T2, model.B_c)
    G_modal = model.G @ T2
    scale = np.abs(A_modal).max()
    np.testing.assert_allclose(A_modal[:m_f], np.hstack([np.zeros((m_f, m_f)), np.eye(m_f)]), atol=1e-9 * scale)
    np.testing.assert_allclose(model.I_flex @ model.Lambda_flex, A_modal[m_f:, :m_f], atol=1e-9 * scale)
    np.testing.assert_allclose(model.I_flex @ model.Z_flex, A_modal[m_f:, m_f:], atol=1e-9 * scale)
    n_acc = len(model.accelerations)
    np.testing.assert_allclose(model.H @ model.I_mod @ model.Lambda_flex, G_modal[:n_acc, :m_f],
                               atol=1e-9 * np.abs(G_modal).max())
    np.testing.assert_allclose(model.Phi_flex.T @ model.W @ np.linalg.inv(model.W_Phi_Phi_W), B_modal[m_f:],
                               atol=1e-9 * np.abs(B_modal).max())
    np.testing.assert_allclose(B_modal[:m_f], 0, atol=1e-9 * np.abs(B_modal).max())


def test_basis_coordinates_follow_the_pivot_contacts():
    # eta = L q = q_S - N_S q_R: L annihilates the rigid modes, is the identity on the non-pivot
    # coordinates, and N is the identity on the pivots (the rigid motion those contacts fix).
    model = full_model("two-axle")
    assert model.pivot_coordinates == ("contact0", "contact1")
    pivots = [model.coordinate_names.index(name) for name in model.pivot_coordinates]
    others = [i for i in range(len(model.coordinate_names)) if i not in pivots]
    np.testing.assert_allclose(model.left_inverse @ model.rigid_modes, 0, atol=1e-12)
    np.testing.assert_allclose(model.left_inverse[:, others], np.eye(len(others)), atol=1e-12)
    np.testing.assert_allclose(model.rigid_modes[pivots], np.eye(2), atol=1e-12)
    np.testing.assert_allclose(model.K @ model.rigid_modes, 0, atol=1e-6 * np.linalg.norm(model.K))


# --- contact-mass independence ---------------------------------------------------------------------


@pytest.mark.parametrize("name", DOF_PRESETS)
def test_transfer_function_does_not_depend_on_contact_mass(name):
    # The contact motion is prescribed, so eps cancels exactly (docs/model.md): frequency responses
    # from 1e-6 kg to 1 kg agree to 1e-6 relative (to the largest response of each output).
    reference = frequency_response(full_model(name, 1.0).continuous)
    scale = np.abs(reference).max(axis=(1, 2), keepdims=True)
    for contact_mass in (1e-6, 1e-4, 1e-2):
        response = frequency_response(full_model(name, contact_mass).continuous)
        assert np.max(np.abs(response - reference) / scale) < 1e-6


@pytest.mark.parametrize("name", ("sprung-mass", "quarter-car", "two-axle"))
def test_poles_are_those_of_the_vehicle_on_fixed_contacts(name):
    # Independent: eigenvalues of the vehicle clamped at the contact points (coupled k, c).
    for contact_mass in (1e-6, 1.0):
        model = full_model(name, contact_mass)
        vehicle = PRESETS[name]()
        expected = sorted_complex(clamped_poles(vehicle))
        actual = sorted_complex(np.linalg.eigvals(model.A_c))
        np.testing.assert_allclose(actual, expected, rtol=1e-7)


def test_three_axle_has_a_double_integrator_for_the_non_rigid_contact_motion():
    # Three contacts, two rigid modes: one contact-motion pattern is not a rigid motion, so its
    # displacement is a state (two eigenvalues at 0) besides the clamped vehicle's 10 poles.
    model = full_model("three-axle")
    eigenvalues = sorted_complex(np.linalg.eigvals(model.A_c))
    small = eigenvalues[np.abs(eigenvalues) < 1e-3]
    assert small.size == 2
    vehicle = PRESETS["three-axle"]()
    rest = sorted_complex(eigenvalues[np.abs(eigenvalues) >= 1e-3])
    np.testing.assert_allclose(rest, sorted_complex(clamped_poles(vehicle)), rtol=1e-7)


# --- closed forms ----------------------------------------------------------------------------------


def test_sprung_mass_state_matrix_is_the_base_excited_oscillator():
    # A_c similar to [[0, 1], [-k/m, -c/m]]: same characteristic polynomial s^2 + (c/m) s + k/m.
    vehicle = PRESETS["sprung-mass"]()
    m, k, c = vehicle.mass_matrix[0, 0], vehicle.tyre_stiffness[0], vehicle.tyre_damping[0]
    for contact_mass in (1e-6, 1e-3, 1.0):
        model = contact_point_model(vehicle, accelerations=["body"], contact_mass=contact_mass)
        np.testing.assert_allclose(np.poly(model.A_c), [1.0, c / m, k / m], rtol=1e-9)
        np.testing.assert_allclose(model.A_c[1, 0], -k / m, rtol=1e-9)   # eta = u_body - u_cp: -k/m
        np.testing.assert_allclose(model.A_c[1, 1], -c / m, rtol=1e-9)   # and -c/m, any eps
        np.testing.assert_allclose(model.B_c[:, 0], [0.0, -1.0], atol=1e-12)   # eta'' = ... - u_cp''


def test_sprung_mass_transfer_functions_match_closed_form():
    # Base excitation: a_body/a_cp = (c s + k)/(m s^2 + c s + k), elongation/a_cp = -m/(m s^2 + c s + k).
    vehicle = PRESETS["sprung-mass"]()
    m, k, c = vehicle.mass_matrix[0, 0], vehicle.tyre_stiffness[0], vehicle.tyre_damping[0]
    model = full_model("sprung-mass", 1e-6)
    s = 1j * FREQUENCIES
    response = frequency_response(model.continuous)
    np.testing.assert_allclose(response[0, 0], (c * s + k) / (m * s**2 + c * s + k), rtol=1e-9)
    np.testing.assert_allclose(response[1, 0], -m / (m * s**2 + c * s + k), rtol=1e-9)


@pytest.mark.parametrize("name", ("sprung-mass", "quarter-car", "two-axle"))
def test_dc_gain_follows_the_road_and_elongations_carry_the_inertial_load(name):
    # A constant contact acceleration a moves the vehicle rigidly with it (every DOF gets the rigid
    # interpolation of a) and deflects the suspensions statically by the inertial load -m a / k.
    vehicle = PRESETS[name]()
    model = full_model(name)
    gain = control.dcgain(model.continuous)
    gain = np.asarray(gain).reshape(len(model.output_names), vehicle.n_axles)
    n_acc = len(model.accelerations)
    same_at_all_contacts = gain[:, :].sum(axis=1)       # unit acceleration at every contact
    np.testing.assert_allclose(same_at_all_contacts[:n_acc], vehicle.translation_vector, atol=1e-9)
    if name == "sprung-mass":
        m, k = vehicle.mass_matrix[0, 0], vehicle.tyre_stiffness[0]
        np.testing.assert_allclose(gain[1, 0], -m / k, rtol=1e-9)
    if name == "quarter-car":
        m_b, k_s = vehicle.mass_matrix[0, 0], vehicle.stiffness_matrix[0, 0]
        np.testing.assert_allclose(gain[n_acc, 0], -m_b / k_s, rtol=1e-9)
    if name == "two-axle":
        # Rigid interpolation of (a_front, a_rear): heave l2/L, l1/L; pitch (front up positive) 1/L, -1/L.
        l1, l2 = 2.6, 3.0
        L = l1 + l2
        np.testing.assert_allclose(gain[0], [l2 / L, l1 / L], rtol=1e-9)
        np.testing.assert_allclose(gain[1], [1 / L, -1 / L], rtol=1e-9)
        np.testing.assert_allclose(gain[2:4], np.eye(2), atol=1e-9)
        # Static suspension deflection under a unit upward acceleration of both contacts:
        # body load shared by the lever rule, m_c l2 / L on the front suspension (Table 1 values).
        m_c, k = 4480.0, 798e3
        np.testing.assert_allclose(same_at_all_contacts[4], -m_c * l2 / L / k, rtol=1e-9)
        np.testing.assert_allclose(same_at_all_contacts[5], -m_c * l1 / L / k, rtol=1e-9)


# --- signals and errors ----------------------------------------------------------------------------


def test_signal_names():
    vehicle = PRESETS["two-axle"]()
    model = contact_point_model(vehicle, accelerations=["body", "pitch_acceleration"], elongations=["suspension1"])
    sys = model.continuous
    assert sys.input_labels == ["contact0_acceleration", "contact1_acceleration"]
    assert sys.output_labels == ["body_acceleration", "pitch_acceleration", "suspension1_elongation"]
    assert model.accelerations == ("body", "pitch")
    np.testing.assert_array_equal(model.S, [[0.0, 1.0]])


def test_feedthrough_of_dof_accelerations_is_zero():
    # J = H Phi Phi^T W (W^T Phi Phi^T W)^-1 = H W = 0: no vehicle DOF is rigidly tied to a contact DOF.
    model = full_model("two-axle")
    np.testing.assert_array_equal(model.J, np.zeros_like(model.J))


def test_moving_force_raises_a_clear_error():
    vehicle = PRESETS["moving-force"]()
    with pytest.raises(ValueError, match="at least one DOF"):
        contact_point_model(vehicle, accelerations=[])


def test_bad_arguments_raise():
    vehicle = PRESETS["two-axle"]()
    with pytest.raises(ValueError, match=r"'roof'.*body, pitch, axle0, axle1"):
        contact_point_model(vehicle, accelerations=["roof"])
    with pytest.raises(ValueError, match=r"'suspension7'.*suspension0, suspension1"):
        contact_point_model(vehicle, accelerations=["body"], elongations=["suspension7"])
    with pytest.raises(ValueError, match="contact_mass must be positive, got 0.0 kg"):
        contact_point_model(vehicle, accelerations=["body"], contact_mass=0.0)
    with pytest.raises(ValueError, match="twice"):
        contact_point_model(vehicle, accelerations=["body", "body"])
    with pytest.raises(ValueError, match="at least one measured channel"):
        contact_point_model(vehicle, accelerations=[])
    with pytest.raises(ValueError, match="sequence of names"):
        contact_point_model(vehicle, accelerations="body")


# --- discretisation --------------------------------------------------------------------------------


def test_tustin_matches_the_bilinear_formulas():
    # python-control 'tustin' = scipy cont2discrete gbt with alpha = 1/2:
    # A_d = (I - A dt/2)^-1 (I + A dt/2), B_d = (I - A dt/2)^-1 B dt,
    # G_d = G (I - A dt/2)^-1, J_d = J + G B_d / 2.
    model = full_model("two-axle")
    dt = 2e-3
    A, B, G, J = model.A_c, model.B_c, model.G, model.J
    left = np.eye(A.shape[0]) - A * dt / 2
    A_d = np.linalg.solve(left, np.eye(A.shape[0]) + A * dt / 2)
    B_d = np.linalg.solve(left, B * dt)
    G_d = np.linalg.solve(left.T, G.T).T
    J_d = J + G @ B_d / 2
    sys_d = discretize(model, dt)
    np.testing.assert_allclose(sys_d.A, A_d, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(sys_d.B, B_d, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(sys_d.C, G_d, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(sys_d.D, J_d, rtol=1e-12, atol=1e-14)
    assert sys_d.dt == dt


def test_tustin_gives_nonzero_feedthrough_where_j_is_zero():
    # Sprung-mass body acceleration: J = 0, but J_d = G B_d / 2 != 0 (Tustin, docs/model.md).
    vehicle = PRESETS["sprung-mass"]()
    model = contact_point_model(vehicle, accelerations=["body"])
    assert model.J[0, 0] == 0.0
    dt = 1e-3
    sys_d = discretize(model, dt)
    # J_d = J + G (I - A dt/2)^-1 B dt/2 = T(2/dt): the continuous transfer function
    # T(s) = (c s + k)/(m s^2 + c s + k) at s = 2/dt (closed form, = 3.47e-4 here).
    m, k, c = vehicle.mass_matrix[0, 0], vehicle.tyre_stiffness[0], vehicle.tyre_damping[0]
    s = 2 / dt
    np.testing.assert_allclose(sys_d.D[0, 0], (c * s + k) / (m * s**2 + c * s + k), rtol=1e-9)
    assert sys_d.D[0, 0] > 3e-4


@pytest.mark.parametrize("method", ["tustin", "zoh", "foh"])
def test_discretisation_keeps_names_and_matches_at_low_frequency(method):
    model = full_model("quarter-car")
    dt = 1e-3
    sys_d = discretize(model.continuous, dt, method=method)
    assert sys_d.input_labels == model.continuous.input_labels
    assert sys_d.output_labels == model.continuous.output_labels
    assert sys_d.state_labels == model.continuous.state_labels
    omega = 2 * np.pi * np.array([0.5, 2.0, 5.0])            # far below Nyquist (500 Hz)
    continuous = frequency_response(model.continuous, omega)
    discrete = np.asarray(sys_d(np.exp(1j * omega * dt), squeeze=False))
    if method == "zoh":
        # A zero-order hold delays by half a sample to first order in omega dt.
        continuous = continuous * np.exp(-0.5j * omega * dt)
    np.testing.assert_allclose(discrete, continuous, rtol=2e-3, atol=1e-6 * np.abs(continuous).max())


def test_discretize_rejects_bad_arguments():
    model = full_model("sprung-mass")
    with pytest.raises(ValueError, match="dt must be positive"):
        discretize(model, 0.0)
    with pytest.raises(ValueError, match="method must be one of tustin, zoh, foh"):
        discretize(model, 1e-3, method="euler")
    with pytest.raises(ValueError, match="continuous-time"):
        discretize(discretize(model, 1e-3), 1e-3)


# --- observability ---------------------------------------------------------------------------------


def test_augmented_system_follows_eq_32():
    model = full_model("two-axle")
    sys_d = discretize(model, 1e-3)
    A_a, G_a = augmented_system(sys_d)
    n_x, n_u = 8, 2
    np.testing.assert_array_equal(A_a[:n_x, :n_x], sys_d.A)
    np.testing.assert_array_equal(A_a[:n_x, n_x:], sys_d.B)
    np.testing.assert_array_equal(A_a[n_x:, :n_x], np.zeros((n_u, n_x)))
    np.testing.assert_array_equal(A_a[n_x:, n_x:], np.eye(n_u))
    np.testing.assert_array_equal(G_a, np.hstack([sys_d.C, sys_d.D]))


def test_observability_rank_agrees_with_the_plain_observability_matrix_for_a_small_system():
    # Independent check on the sprung mass (3 augmented states, well conditioned): control.obsv.
    model = full_model("sprung-mass")
    sys_d = discretize(model, 1e-2)
    A_a, G_a = augmented_system(sys_d)
    plain_rank = np.linalg.matrix_rank(control.obsv(A_a, G_a))
    report = observability(sys_d)
    assert report.rank == plain_rank == 3


def test_sprung_mass_observability_survey():
    # One contact and one output: the DC gains of body acceleration (1) and elongation (-m/k) are
    # non-zero, so every sensor set sees the constant input (PBH at z = 1) and the whole augmented state.
    reports = observability_survey(PRESETS["sprung-mass"](), 1e-3)
    assert list(reports) == ["body acceleration", "all accelerations", "elongations", "accelerations + elongations"]
    for report in reports.values():
        assert report.observable and report.rank == report.n_states == 3
        assert report.pbh_rank_at_1 == 3


def test_two_axle_observability_survey():
    reports = observability_survey(PRESETS["two-axle"](), 1e-3)
    # Body acceleration alone: one output cannot separate two constant contact accelerations (the
    # DC gain [l2/L, l1/L] has rank 1 < 2), so the PBH test at z = 1 fails: NOT observable.
    body = reports["body acceleration"]
    assert not body.observable
    assert body.pbh_rank_at_1 == body.n_states - 1 == 9
    assert body.rank == 9
    assert "NOT observable" in body.verdict
    # All four DOF accelerations, both elongations, or both together: DC gain of rank 2 and full rank.
    for label in ("all accelerations", "elongations", "accelerations + elongations"):
        assert reports[label].observable, label
        assert reports[label].rank == reports[label].n_states == 10


def test_three_axle_accelerations_cannot_see_the_contact_geometry():
    # Accelerations only: the static and uniformly drifting non-rigid contact displacement (the double
    # integrator) produce no steady acceleration, so two directions are unobservable; elongations see it.
    reports = observability_survey(PRESETS["three-axle"](), 1e-3)
    assert reports["all accelerations"].rank == reports["all accelerations"].n_states - 2
    assert reports["elongations"].observable


def test_observability_report_to_dict_is_json_ready():
    report = observability(discretize(full_model("two-axle"), 1e-3))
    document = report.to_dict()
    json.dumps(document)
    assert {"observable", "rank", "n_states", "pbh_rank_at_1", "condition_number"} <= set(document)
    assert document["observable"] is True and document["n_states"] == 10


def test_warn_if_unobservable():
    vehicle = PRESETS["two-axle"]()
    body_only = discretize(contact_point_model(vehicle, accelerations=["body"]), 1e-3)
    with pytest.warns(UnobservableWarning, match="NOT observable"):
        warn_if_unobservable(body_only)
    everything = discretize(full_model("two-axle"), 1e-3)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert warn_if_unobservable(everything).observable


def test_observability_needs_a_discrete_system():
    with pytest.raises(ValueError, match="discrete-time"):
        observability(full_model("sprung-mass").continuous)


# --- JSON ------------------------------------------------------------------------------------------


def test_state_space_to_json():
    model = full_model("sprung-mass")
    sys_d = discretize(model, 1e-3)
    document = json.loads(json.dumps(state_space_to_json(model.continuous, sys_d)))
    assert set(document) == {"continuous", "discrete", "inputs", "outputs", "states"}
    np.testing.assert_allclose(document["continuous"]["A"], model.A_c, rtol=0)
    np.testing.assert_allclose(document["discrete"]["D"], sys_d.D, rtol=0)
    assert document["discrete"]["dt"] == 1e-3
    assert document["inputs"] == ["contact0_acceleration"]
    assert document["outputs"] == ["body_acceleration", "suspension0_elongation"]
    assert document["states"] == ["xi0", "xi0_rate"]
