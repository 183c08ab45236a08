"""Symbolic derivation of generic vehicles against the numeric route, and `vbitools derive` on them."""

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from vbitools.cli import main
from vbitools.modelling.contact_point import contact_point_model, rigid_mode_basis
from vbitools.pipeline.scenario import load_scenario
from vbitools.modelling.symbolic import CONTACT_MASS, derive_contact_point_model, parameter_values, symbolic_vehicle
from vbitools.physics.vehicles import Axle, Body, Hinge, Suspension, Tyre, VehicleDescription

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "articulated_truck.toml"
FREQUENCIES = 2 * np.pi * np.logspace(-1, 2, 30)          # 0.1 - 100 Hz, rad/s


def _relative_difference(sys_a, sys_b) -> float:
    a = np.asarray(sys_a(1j * FREQUENCIES, squeeze=False))
    b = np.asarray(sys_b(1j * FREQUENCIES, squeeze=False))
    scale = np.abs(b).max(axis=(1, 2), keepdims=True)
    return float(np.max(np.abs(a - b) / scale))


@st.composite
def generic_vehicles(draw, max_bodies=3, max_axles=6):
    """1-3 bodies (heave, optionally pitch), optionally hinged in a chain, on 1-6 axles and
    optionally tyres directly under bodies; built so that every body stands (a pitching body on two
    supports at different positions, a heave-only body on one; a hinge counts for the later body)."""
    n_bodies = draw(st.integers(1, max_bodies))
    pitches = [draw(st.booleans()) for _ in range(n_bodies)]
    positions = [-6.0 * i for i in range(n_bodies)]
    hinged = [i > 0 and (pitches[i] or pitches[i - 1]) and draw(st.booleans()) for i in range(n_bodies)]
    bodies = [Body(f"b{i}", draw(st.integers(5, 60)) * 100.0,
                   draw(st.integers(5, 80)) * 100.0 if pitches[i] else None, positions[i]) for i in range(n_bodies)]
    hinges = [Hinge((f"b{i - 1}", f"b{i}"), positions[i] + 2.5) for i in range(n_bodies) if hinged[i]]
    n_axles = draw(st.integers(1, max_axles))
    carrier = [draw(st.integers(0, n_bodies - 1)) for _ in range(n_axles)]
    arms = {i: iter(draw(st.lists(st.integers(-20, 20), min_size=8, max_size=8, unique=True)))
            for i in range(n_bodies)}
    axles, suspensions, tyres = [], [], []
    supports = [int(hinged[i]) for i in range(n_bodies)]
    for j in range(n_axles):
        arm = next(arms[carrier[j]]) / 10.0
        axles.append(Axle(f"axle{j}", draw(st.integers(1, 10)) * 100.0))
        suspensions.append(Suspension(f"b{carrier[j]}", f"axle{j}", arm, draw(st.integers(1, 20)) * 1e5,
                                      draw(st.integers(1, 30)) * 1e3))
        tyres.append(Tyre(f"axle{j}", draw(st.integers(5, 30)) * 1e5, draw(st.integers(0, 5)) * 1e3,
                          position=positions[carrier[j]] + arm))
        supports[carrier[j]] += 1
    for i in range(n_bodies):
        needed = (2 if pitches[i] else 1) - supports[i]
        extra = max(needed, 0) + int(draw(st.booleans()) and pitches[i])        # optional body-resting tyre
        for _ in range(extra):
            tyres.append(Tyre(f"b{i}", draw(st.integers(5, 30)) * 1e5, draw(st.integers(1, 5)) * 1e3,
                              position=positions[i] + next(arms[i]) / 10.0))
    return VehicleDescription("random", tuple(bodies), tuple(axles), tuple(suspensions), tuple(tyres), tuple(hinges))


def _check_against_numeric(description):
    vehicle = description.assemble()
    derived = derive_contact_point_model(description)
    numeric = contact_point_model(vehicle, accelerations=vehicle.dof_names, elongations=vehicle.suspension_names,
                                  contact_mass=1e-3)
    # Rigid modes from the geometry and the hinges = dimension of the null space of K of the
    # modified vehicle (SVD rank, the numeric route's own count).
    assert derived.rigid_modes.shape[1] == rigid_mode_basis(numeric.K).shape[1] == numeric.rigid_mode_count
    symbolic = derived.numeric_state_space(None, contact_mass=1e-3)
    assert symbolic.output_labels == numeric.continuous.output_labels
    assert symbolic.input_labels == numeric.continuous.input_labels
    # Same transfer function to 1e-8 relative to each output's peak (the tolerance of the preset tests).
    assert _relative_difference(symbolic, numeric.continuous) < 1e-8


@settings(max_examples=6)
@given(generic_vehicles(max_axles=4))
def test_random_generic_vehicles_symbolic_equals_numeric(description):
    _check_against_numeric(description)


@pytest.mark.slow
@settings(max_examples=40)
@given(generic_vehicles())
def test_random_generic_vehicles_symbolic_equals_numeric_many(description):
    _check_against_numeric(description)


def test_tractor_semitrailer_symbols_are_named_after_their_components():
    sv = symbolic_vehicle(load_scenario(EXAMPLE).vehicle_description())
    names = {symbol.name for symbol in sv.parameters}
    assert {"m_tractor", "I_tractor", "m_trailer", "k_suspension0", "c_tyre2", "a_suspension0",
            "a_hinge0_tractor", "a_hinge0_trailer", "m_axle4"} <= names
    assert set(sv.descriptions) == names and all(sv.descriptions[name].endswith(
        ("kg", "kg m^2", "N/m", "N s/m", ", m")) for name in names)
    # The preset and its TOML description give the same symbolic vehicle.
    preset = symbolic_vehicle("tractor-semitrailer")
    assert sp.simplify(preset.mass_matrix - sv.mass_matrix) == sp.zeros(8, 8)
    # The paper presets keep the paper's symbols.
    assert [s.name for s in symbolic_vehicle("two-axle").parameters][:4] == ["m_c", "I_c", "m_w1", "m_w2"]


def test_tractor_semitrailer_derivation_is_eps_free_and_says_why_it_uses_the_basis_route():
    derived = derive_contact_point_model("tractor-semitrailer")
    assert derived.route == "basis" and "10 flexible modes" in derived.route_note and "Abel-Ruffini" in derived.route_note
    assert all(CONTACT_MASS not in matrix.free_symbols for matrix in derived.matrices().values())
    assert derived.rigid_modes.shape == (13, 3)              # heave and the two pitches (docs/vehicles.md)
    numbers = parameter_values("tractor-semitrailer")
    vehicle = load_scenario(EXAMPLE).vehicle_model()
    # States: the 8 DOFs and 2 non-pivot contacts relative to the rigid motion fixed by 3 pivot
    # contacts (docs/symbolic.md).  The DOF rows of the lower-left block of A_c are then exactly
    # -m_v^-1 times the stiffness of the vehicle on fixed contacts (m_v is not diagonal here).
    block = np.array(derived.A_c[10:18, :8].subs(numbers), dtype=float)
    np.testing.assert_allclose(block, -np.linalg.solve(vehicle.mass_matrix, vehicle.coupled_stiffness),
                               rtol=1e-10, atol=1e-8)


def test_generic_two_axle_equals_the_paper_preset():
    description = VehicleDescription(
        "generic-two-axle", (Body("body", 4480.0, 5520.0),), (Axle("axle0", 800.0), Axle("axle1", 710.0)),
        (Suspension("body", "axle0", 2.6, 798e3, 46.42e3), Suspension("body", "axle1", -3.0, 798e3, 46.42e3)),
        (Tyre("axle0", 702e3, 1.6e3, 2.6), Tyre("axle1", 702e3, 1.6e3, -3.0)))
    generic = derive_contact_point_model(description).numeric_state_space(None, contact_mass=1e-3)
    paper = derive_contact_point_model("two-axle").numeric_state_space(None, contact_mass=1e-3)
    assert _relative_difference(generic, paper) < 1e-10


def test_derive_cli_prints_every_symbol_description_of_the_example(capsys):
    assert main(["derive", str(EXAMPLE)]) == 0
    out = capsys.readouterr().out
    sv = symbolic_vehicle(load_scenario(EXAMPLE).vehicle_description())
    # The text is wrapped to the output width: compare word sequences, not lines.
    words = " ".join(out.split())
    for name, text in sv.descriptions.items():
        assert f"{name}  " in out and " ".join(text.split()) in words
    assert "basis route" in out and "A_c" in out


def test_derive_cli_substitute_json_matches_the_numeric_model(capsys):
    assert main(["model", str(EXAMPLE), "--json"]) == 0
    numeric = json.loads(capsys.readouterr().out)
    assert main(["derive", str(EXAMPLE), "--substitute", "--json"]) == 0
    symbolic = json.loads(capsys.readouterr().out)
    assert symbolic["outputs"] == numeric["outputs"] and symbolic["inputs"] == numeric["inputs"]
    s = 2j * np.pi * np.array([0.3, 2.0, 9.0, 40.0])

    def response(document):
        A, B, C, D = (np.array(document["continuous"][key]) for key in "ABCD")
        return np.array([C @ np.linalg.solve(x * np.eye(A.shape[0]) - A, B) + D for x in s])

    expected = response(numeric)
    np.testing.assert_allclose(response(symbolic), expected, rtol=1e-7, atol=1e-9 * np.abs(expected).max())


def test_derive_cli_json_lists_symbols_and_matrices(capsys):
    assert main(["derive", "three-axle-walking-beam", "--json"]) == 0
    document = json.loads(capsys.readouterr().out)
    assert "a_hinge0_body" in document["symbols"] and document["route"] == "basis"
    # A_c is square in the states; the walking beam has 6 DOFs + 3 contacts - 3 rigid modes = 6 flexible.
    assert len(document["states"]) == 12
    assert all(len(row) == 12 for row in document["matrices"]["A_c"]) and len(document["matrices"]["A_c"]) == 12
    assert len(document["matrices"]["rigid_modes"][0]) == 3


def test_derive_cli_dangling_reference_exits_2_with_one_line(tmp_path, capsys):
    # In-process (a user mistake is decided before any process-level behaviour matters; the real
    # process's exit status for a user error is checked in tests/test_cli_errors.py).
    text = EXAMPLE.read_text().replace('axle = "axle4"', 'axle = "axle9"', 1)
    assert text != EXAMPLE.read_text() and tomllib.loads(text)
    path = tmp_path / "dangling.toml"
    path.write_text(text)
    assert main(["derive", str(path)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in captured.err
    assert lines[0] == ('vbitools derive: error: vehicle.suspensions[4].axle: no axle named "axle9"; '
                        "axles are axle0, axle1, axle2, axle3, axle4")


def test_zero_suspension_stiffness_is_rejected_by_the_symbolic_route():
    # A slack spring changes the rigid modes (the axle would float free); the numeric route counts
    # them from K, the symbolic one assumes positive springs and must say so instead of disagreeing.
    description = VehicleDescription("slack", (Body("body", 100.0),), (Axle("axle0", 10.0),),
                                     (Suspension("body", "axle0", 0.0, 0.0, 0.0),),
                                     (Tyre("axle0", 1e5, 0.0), Tyre("body", 1e5, 0.0)))
    with pytest.raises(ValueError, match="k_suspension0 = 0 N/m"):
        symbolic_vehicle(description)


@pytest.mark.parametrize("name", ["tractor-semitrailer", "three-axle-walking-beam"])
def test_new_presets_symbolic_equals_numeric(name):
    from vbitools.physics.vehicles import PRESETS

    vehicle = PRESETS[name]()
    derived = derive_contact_point_model(name)
    numeric = contact_point_model(vehicle, accelerations=vehicle.dof_names, elongations=vehicle.suspension_names,
                                  contact_mass=1e-6)
    # Same bound as the paper presets (tests/test_symbolic.py), at a contact mass of 1e-6 kg.
    assert _relative_difference(derived.numeric_state_space(None, contact_mass=1e-6), numeric.continuous) < 1e-8
    assert derived.rigid_modes.shape[1] == numeric.rigid_mode_count == 3
