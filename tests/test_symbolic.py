"""Tests of vbitools.modelling.symbolic: the SymPy route against the numeric route and closed forms."""

import numpy as np
import pytest
import sympy as sp

from vbitools.modelling.contact_point import contact_point_model
from vbitools.modelling.symbolic import (
    CONTACT_MASS,
    derive_contact_point_model,
    limit_is_finite,
    parameter_values,
    symbolic_vehicle,
)
from vbitools.physics.vehicles import PRESETS

FREQUENCIES = 2 * np.pi * np.logspace(-1, 2, 40)          # 0.1 - 100 Hz, rad/s


def response(sys):
    return np.asarray(sys(1j * FREQUENCIES, squeeze=False))


@pytest.mark.parametrize("name", ["sprung-mass", "quarter-car", "two-axle", "three-axle"])
def test_symbolic_vehicle_matrices_equal_the_numeric_preset(name):
    # Substituting the preset's parameter values reproduces vehicles.py exactly (same conventions).
    vehicle = PRESETS[name]()
    sv = symbolic_vehicle(name)
    values = parameter_values(name, vehicle)
    for symbolic, numeric in [(sv.mass_matrix, vehicle.mass_matrix), (sv.stiffness_matrix, vehicle.stiffness_matrix),
                              (sv.damping_matrix, vehicle.damping_matrix), (sv.contact_matrix, vehicle.contact_matrix),
                              (sv.elongation_matrix, vehicle.elongation_matrix)]:
        np.testing.assert_allclose(np.array(symbolic.subs(values), dtype=float), numeric, rtol=1e-14, atol=1e-9)
    np.testing.assert_allclose(np.array(sv.tyre_stiffness.subs(values), dtype=float).ravel(), vehicle.tyre_stiffness)
    assert sv.dof_names == vehicle.dof_names and sv.suspension_names == vehicle.suspension_names


@pytest.mark.parametrize("name", ["sprung-mass", "quarter-car", "two-axle", "three-axle"])
@pytest.mark.parametrize("contact_mass", [1e-6, 1e-3])
def test_symbolic_and_numeric_transfer_functions_agree(name, contact_mass):
    vehicle = PRESETS[name]()
    derived = derive_contact_point_model(name)
    symbolic_sys = derived.numeric_state_space(vehicle, contact_mass=contact_mass)
    numeric_sys = contact_point_model(vehicle, accelerations=vehicle.dof_names, elongations=vehicle.suspension_names,
                                      contact_mass=contact_mass).continuous
    assert symbolic_sys.input_labels == numeric_sys.input_labels
    assert symbolic_sys.output_labels == numeric_sys.output_labels
    assert symbolic_sys.state_labels == numeric_sys.state_labels
    expected = response(numeric_sys)
    scale = np.abs(expected).max(axis=(1, 2), keepdims=True)
    assert np.max(np.abs(response(symbolic_sys) - expected) / scale) < 1e-8


def test_quarter_car_closed_form_modes_agree_with_numeric_route():
    # Route "modal": closed-form Phi (quadratic formula) of the quarter car.
    vehicle = PRESETS["quarter-car"]()
    derived = derive_contact_point_model("quarter-car", route="modal")
    assert derived.Phi is not None and derived.Phi.shape == (3, 3)
    symbolic_sys = derived.numeric_state_space(vehicle, contact_mass=1e-3)
    numeric_sys = contact_point_model(vehicle, accelerations=vehicle.dof_names, elongations=vehicle.suspension_names,
                                      contact_mass=1e-3).continuous
    expected = response(numeric_sys)
    scale = np.abs(expected).max(axis=(1, 2), keepdims=True)
    assert np.max(np.abs(response(symbolic_sys) - expected) / scale) < 1e-8


def test_sprung_mass_closed_form():
    # Paper §4.1 (docs/model.md): I_flex Lambda_flex = -k/m, I_flex Z_flex = -c/m for every eps.
    derived = derive_contact_point_model("sprung-mass")
    m, k, c = derived.vehicle.parameters
    assert derived.route == "modal"
    assert sp.simplify(derived.A_c - sp.Matrix([[0, 1], [-k / m, -c / m]])) == sp.zeros(2, 2)
    assert sp.simplify(derived.I_flex * derived.Lambda_flex - sp.Matrix([[-k / m]])) == sp.zeros(1, 1)
    assert sp.simplify(derived.I_flex * derived.Z_flex - sp.Matrix([[-c / m]])) == sp.zeros(1, 1)
    assert CONTACT_MASS in derived.B_c.free_symbols      # the modal basis depends on eps, the model does not


def test_two_axle_limit_of_vanishing_contact_mass_is_finite_and_basis_is_eps_free():
    derived = derive_contact_point_model("two-axle")
    assert derived.route == "basis"
    assert all(CONTACT_MASS not in matrix.free_symbols for matrix in derived.matrices().values())
    assert all(limit_is_finite(matrix) for matrix in derived.matrices().values())
    limit = derive_contact_point_model("two-axle", contact_mass_symbol=False)
    assert limit.contact_mass_symbol is None and CONTACT_MASS not in limit.symbols
    # Lower-left block is -m_v^-1 times the stiffness of the vehicle on fixed contacts.
    vehicle = PRESETS["two-axle"]()
    values = parameter_values("two-axle", vehicle)
    numbers = np.array(limit.A_c[4:, :4].subs(values), dtype=float)
    np.testing.assert_allclose(numbers, -np.linalg.solve(vehicle.mass_matrix, vehicle.coupled_stiffness), rtol=1e-12)


def test_limit_is_finite_detects_a_pole():
    assert not limit_is_finite(sp.Matrix([[1 / CONTACT_MASS]]))
    assert limit_is_finite(sp.Matrix([[CONTACT_MASS / (CONTACT_MASS + 1)]]))


def test_substitute_accepts_a_scenario_vehicle_section():
    # A scenario's [vehicle] section: preset keyword parameters (plus "model", ignored).
    section = {"model": "two-axle", "body_mass": 5000.0, "axle_distances": [2.0, 3.5]}
    derived = derive_contact_point_model("two-axle", accelerations=["body", "pitch"], elongations=[])
    sys = derived.numeric_state_space(section, contact_mass=1e-3)
    params = {key: value for key, value in section.items() if key != "model"}
    vehicle = PRESETS["two-axle"](**params)
    expected = contact_point_model(vehicle, accelerations=["body", "pitch"]).continuous
    np.testing.assert_allclose(response(sys), response(expected), rtol=1e-8, atol=1e-12)
    values = parameter_values("two-axle", params)
    assert values[sp.Symbol("m_c", positive=True)] == 5000.0
    assert values[sp.Symbol("l_2", positive=True)] == 3.5


def test_substitute_reports_missing_symbols():
    derived = derive_contact_point_model("sprung-mass")
    with pytest.raises(ValueError, match="epsilon"):
        derived.substitute({"m": 1.0, "k": 2.0, "c": 3.0})
    numbers = derived.substitute({"m": 2.0, "k": 8.0, "c": 1.0, "epsilon": 1e-3})
    np.testing.assert_allclose(numbers["A_c"], [[0, 1], [-4.0, -0.5]], rtol=1e-14)


def test_printing():
    derived = derive_contact_point_model("sprung-mass")
    assert r"\mathbf{A}_c" in derived.latex() and r"\frac{k}{m}" in derived.latex()
    assert "A_c =" in derived.pretty() and str(derived) == derived.pretty()


def test_errors():
    with pytest.raises(ValueError, match="no vehicle DOF"):
        derive_contact_point_model("moving-force")
    with pytest.raises(ValueError, match="preset_name must be one of"):
        derive_contact_point_model("bicycle")
    with pytest.raises(ValueError, match="no closed-form"):
        derive_contact_point_model("two-axle", route="modal")
    with pytest.raises(ValueError, match="'roof'"):
        derive_contact_point_model("two-axle", accelerations=["roof"])
