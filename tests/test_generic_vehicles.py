"""Generic vehicles: TOML descriptions, hinges (articulation, walking beams) and the new presets."""

import tomllib
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from vbitools.physics import vehicles
from vbitools.physics.bridge import BridgeModel
from vbitools.physics.road import SineRoad
from vbitools.pipeline.scenario import ScenarioError, load_scenario
from vbitools.simulation.coupled import RunSettings, simulate
from vbitools.physics.vehicles.description import vehicle_description_from_mapping
from vbitools.physics.vehicles import Axle, Body, Hinge, Suspension, Tyre, assemble_vehicle

G = 9.81
EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

# Every preset with a body, written out by hand as a generic [vehicle] table (values from the
# preset docstrings: paper §4.1 and Table 1, the Golden Car at 250 kg, the representative
# three-axle truck, the tractor-semitrailer and the walking-beam tandem).
PRESET_TOML = {
    "sprung-mass": """
        model = "generic"
        [[bodies]]
        name = "body"
        mass = 5750.0
        [[tyres]]
        on = "body"
        stiffness = 1.595e6
        damping = 3.2e3
    """,
    "quarter-car": """
        model = "generic"
        [[bodies]]
        name = "body"
        mass = 250.0
        [[axles]]
        name = "axle0"
        mass = 37.5
        [[suspensions]]
        body = "body"
        axle = "axle0"
        lever_arm = 0.0
        stiffness = 15825.0
        damping = 1500.0
        [[tyres]]
        on = "axle0"
        stiffness = 163250.0
        damping = 0.0
    """,
    "two-axle": """
        model = "generic"
        [[bodies]]
        name = "body"
        mass = 4480.0
        pitch_inertia = 5520.0
        [[axles]]
        name = "axle0"
        mass = 800.0
        [[axles]]
        name = "axle1"
        mass = 710.0
        [[suspensions]]
        body = "body"
        axle = "axle0"
        lever_arm = 2.6
        stiffness = 798e3
        damping = 46.42e3
        [[suspensions]]
        body = "body"
        axle = "axle1"
        lever_arm = -3.0
        stiffness = 798e3
        damping = 46.42e3
        [[tyres]]
        on = "axle0"
        stiffness = 702e3
        damping = 1.6e3
        [[tyres]]
        on = "axle1"
        stiffness = 702e3
        damping = 1.6e3
    """,
    "three-axle": """
        model = "generic"
        [[bodies]]
        name = "body"
        mass = 17000.0
        pitch_inertia = 90000.0
        [[axles]]
        name = "axle0"
        mass = 700.0
        [[axles]]
        name = "axle1"
        mass = 1100.0
        [[axles]]
        name = "axle2"
        mass = 1100.0
        [[suspensions]]
        body = "body"
        axle = "axle0"
        lever_arm = 3.5
        stiffness = 400e3
        damping = 10e3
        [[suspensions]]
        body = "body"
        axle = "axle1"
        lever_arm = -1.0
        stiffness = 1000e3
        damping = 20e3
        [[suspensions]]
        body = "body"
        axle = "axle2"
        lever_arm = -2.3
        stiffness = 1000e3
        damping = 20e3
        [[tyres]]
        on = "axle0"
        stiffness = 1.75e6
        damping = 3e3
        [[tyres]]
        on = "axle1"
        stiffness = 3.5e6
        damping = 6e3
        [[tyres]]
        on = "axle2"
        stiffness = 3.5e6
        damping = 6e3
    """,
    "three-axle-walking-beam": """
        model = "generic"
        [[bodies]]
        name = "body"
        mass = 16000.0
        pitch_inertia = 90000.0
        [[bodies]]
        name = "beam"
        mass = 300.0
        pitch_inertia = 45.0
        position = -1.65
        [[axles]]
        name = "axle0"
        mass = 700.0
        [[axles]]
        name = "axle1"
        mass = 1100.0
        [[axles]]
        name = "axle2"
        mass = 1100.0
        [[suspensions]]
        body = "body"
        axle = "axle0"
        lever_arm = 3.5
        stiffness = 400e3
        damping = 10e3
        [[suspensions]]
        body = "beam"
        axle = "axle1"
        lever_arm = 0.65
        stiffness = 1000e3
        damping = 20e3
        [[suspensions]]
        body = "beam"
        axle = "axle2"
        lever_arm = -0.65
        stiffness = 1000e3
        damping = 20e3
        [[tyres]]
        on = "axle0"
        stiffness = 1.75e6
        damping = 3e3
        [[tyres]]
        on = "axle1"
        stiffness = 3.5e6
        damping = 6e3
        [[tyres]]
        on = "axle2"
        stiffness = 3.5e6
        damping = 6e3
        [[hinges]]
        bodies = ["body", "beam"]
        position = -1.65
    """,
}


def _generic(text: str) -> dict:
    return tomllib.loads("\n".join(line.strip() for line in text.splitlines()))


def _tractor_semitrailer_section() -> dict:
    return load_scenario(EXAMPLES / "articulated_truck.toml")["vehicle"]


def _model_fields(vehicle):
    return {name: getattr(vehicle, name) for name in
            ("mass_matrix", "stiffness_matrix", "damping_matrix", "contact_matrix", "tyre_stiffness",
             "tyre_damping", "axle_offsets", "translation_vector", "elongation_matrix")}


@pytest.mark.parametrize("name", [*PRESET_TOML, "tractor-semitrailer"])
def test_each_preset_written_as_generic_toml_gives_the_same_matrices(name):
    section = _tractor_semitrailer_section() if name == "tractor-semitrailer" else _generic(PRESET_TOML[name])
    generic = vehicle_description_from_mapping(section).assemble()
    preset = vehicles.PRESETS[name]()
    assert generic.dof_names == preset.dof_names and generic.suspension_names == preset.suspension_names
    for field, value in _model_fields(preset).items():
        # Same numbers through the same formulas; 1e-12 relative to the matrix scale allows for the
        # Golden Car's ratios (63.3 * 250 etc.) typed as decimal products.
        scale = max(float(np.max(np.abs(value))), 1.0)
        np.testing.assert_allclose(getattr(generic, field), value, rtol=0, atol=1e-12 * scale, err_msg=field)


@pytest.mark.parametrize("name", [*PRESET_TOML, "tractor-semitrailer"])
def test_each_preset_written_as_generic_toml_gives_the_same_simulation(name):
    section = _tractor_semitrailer_section() if name == "tractor-semitrailer" else _generic(PRESET_TOML[name])
    generic = vehicle_description_from_mapping(section).assemble()
    preset = vehicles.PRESETS[name]()
    bridge = BridgeModel(length=20.0, mass_per_length=20000.0, flexural_rigidity=50e9, elements=10)
    road = SineRoad(amplitude=0.005, wavelength=7.0)
    run = RunSettings(speed=20.0, time_step=2e-3, entry_time=0.3, tail_time=0.1)
    a, b = simulate(bridge, generic, road, run), simulate(bridge, preset, road, run)
    for key, value in b.to_arrays().items():
        if np.asarray(value).dtype.kind in "fc":
            np.testing.assert_allclose(a.to_arrays()[key], value, rtol=1e-12, atol=1e-12 * max(
                float(np.max(np.abs(value))), 1e-300), err_msg=key)


# ---------------------------------------------------------------------------
# Hinges: the reduction against an independent Lagrange-multiplier solution
# ---------------------------------------------------------------------------


def _full_tractor_semitrailer():
    """Unconstrained equations of the tractor-semitrailer preset written from Newton's laws.

    Coordinates [z1, th1, z2, th2, w0..w4] (two free bodies and five axles); springs between
    body points (z + a th) and axles, tyres under the axles; the fifth wheel as the constraint
    row A u = 0: (z1 + a1 th1) - (z2 + a2 th2) = 0.  Values: the preset's defaults.
    """
    m1, I1, m2, I2 = 3200.0, 4000.0, 10000.0, 123000.0
    axle_mass = [550.0, 550.0, 800.0, 800.0, 800.0]
    ks, kt = [6e6, 6e6, 10e6, 10e6, 10e6], [1.75e6, 1.75e6, 3.5e6, 3.5e6, 3.5e6]
    arms = [1.0, -3.5, -1.2, -2.2, -3.0]             # on the tractor (0, 1) and on the trailer (2-4)
    M = np.diag([m1, I1, m2, I2, *axle_mass])
    K = np.zeros((9, 9))
    for i in range(5):
        row = np.zeros(9)
        body = 0 if i < 2 else 2
        row[body], row[body + 1], row[4 + i] = 1.0, arms[i], -1.0
        K += ks[i] * np.outer(row, row)
        K[4 + i, 4 + i] += kt[i]
    A = np.zeros((1, 9))
    A[0, :4] = [1.0, -4.0, -1.0, -5.0]              # joint 4 m behind the tractor, 5 m ahead of the trailer
    gravity_load = -G * np.array([m1, 0.0, m2, 0.0, *axle_mass])
    return M, K, A, gravity_load, np.array(kt)


def test_tractor_semitrailer_static_loads_match_a_lagrange_multiplier_solution_and_sum_to_the_weight():
    vehicle = vehicles.tractor_semitrailer()
    M, K, A, f, kt = _full_tractor_semitrailer()
    # KKT system of the constrained statics (independent of the elimination used by vbitools).
    kkt = np.block([[K, A.T], [A, np.zeros((1, 1))]])
    u = np.linalg.solve(kkt, np.concatenate([f, [0.0]]))[:9]
    loads = -kt * u[4:]
    np.testing.assert_allclose(vehicle.static_axle_loads, loads, rtol=1e-10)
    # 16 700 kg in all: the loads sum to the weight (rtol: round-off of the solve).
    np.testing.assert_allclose(vehicle.static_axle_loads.sum(), G * 16700.0, rtol=1e-12)
    np.testing.assert_allclose(vehicle.weight, G * 16700.0, rtol=1e-15)


def test_tractor_semitrailer_frequencies_are_positive_and_match_the_constrained_eigenproblem():
    vehicle = vehicles.tractor_semitrailer()
    M, K, A, _, _ = _full_tractor_semitrailer()
    basis = scipy.linalg.null_space(A)                              # another basis of the constraint
    omega2 = scipy.linalg.eigh(basis.T @ K @ basis, basis.T @ M @ basis, eigvals_only=True)
    expected = np.sqrt(omega2) / (2 * np.pi)
    frequencies = vehicle.natural_frequencies()
    assert np.all(frequencies > 0.5)                                # stands on its tyres: no mechanism
    np.testing.assert_allclose(frequencies, expected, rtol=1e-10)
    assert vehicle.dof_names == ("tractor", "tractor_pitch", "trailer_pitch", "axle0", "axle1", "axle2",
                                 "axle3", "axle4")
    np.testing.assert_allclose(vehicle.axle_offsets, [0.0, 4.5, 11.2, 12.2, 13.0], rtol=1e-15)


def test_hinged_model_keeps_the_vehicle_model_identities():
    # Rigid lift: every wheel moves by 1, no spring strained (VehicleModel checks it; verify here).
    vehicle = vehicles.tractor_semitrailer()
    t = vehicle.translation_vector
    np.testing.assert_allclose(vehicle.contact_matrix.T @ t, 1.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(vehicle.stiffness_matrix @ t, 0.0, atol=1e-6)
    np.testing.assert_allclose(vehicle.mass_matrix, vehicle.mass_matrix.T, rtol=0, atol=0)
    # The hinge couples the bodies' inertia: m_v is not diagonal (trailer mass seen by tractor pitch).
    assert vehicle.mass_matrix[0, 1] == pytest.approx(10000.0 * -4.0, rel=1e-15)


def test_hinge_with_zero_lever_arms_is_rejected():
    bodies = [Body("front", 1000.0, 500.0), Body("rear", 1000.0, 500.0)]   # both at position 0 (default)
    axles = [Axle("axle0", 100.0), Axle("axle1", 100.0)]
    parts = dict(bodies=bodies, axles=axles,
                 suspensions=[Suspension("front", "axle0", 1.0, 1e5, 1e3), Suspension("rear", "axle1", -1.0, 1e5, 1e3)],
                 tyres=[Tyre("axle0", 1e6, 0.0, 1.0), Tyre("axle1", 1e6, 0.0, -1.0)])
    with pytest.raises(ValueError, match="zero lever arms"):
        assemble_vehicle("bad", **parts, hinges=[Hinge(("front", "rear"), 0.0)])
    section = _tractor_semitrailer_section()
    section["bodies"] = [dict(body, position=-4.0) for body in section["bodies"]]
    with pytest.raises(ValueError, match=r"^vehicle\.hinges\[0\]\.position: .*zero lever arms"):
        vehicle_description_from_mapping(section)


def test_hinges_that_form_a_loop_or_weld_heave_only_bodies_are_rejected():
    section = _tractor_semitrailer_section()
    section["hinges"] = section["hinges"] + [{"bodies": ["trailer", "tractor"], "position": -3.0}]
    with pytest.raises(ValueError, match=r"^vehicle\.hinges\[1\]\.bodies: hinges form a closed loop"):
        vehicle_description_from_mapping(section)
    with pytest.raises(ValueError, match="two heave-only bodies"):
        assemble_vehicle("weld", [Body("a", 1.0), Body("b", 1.0, position=1.0)], [], [],
                         [Tyre("a", 1e5, 0.0), Tyre("b", 1e5, 0.0, 1.0)], hinges=[Hinge(("a", "b"), 0.5)])


# ---------------------------------------------------------------------------
# Walking beam
# ---------------------------------------------------------------------------


def test_walking_beam_shares_the_tandem_load_and_makes_the_truck_statically_determinate():
    beam = vehicles.three_axle_walking_beam()
    loads = beam.static_axle_loads
    # The beam is a balance pivoted at its middle: equal suspension loads, so the tandem tyre loads
    # differ by nothing (equal axle masses).  Sum = weight (19 200 kg).
    np.testing.assert_allclose(loads[1], loads[2], rtol=1e-12)
    np.testing.assert_allclose(loads.sum(), G * 19200.0, rtol=1e-12)
    # Lever rule on the body: the front axle carries body weight x pivot distance / wheelbase to the
    # pivot (1.65 / 5.15) plus its own axle; the beam and tandem axles go to the rear.
    np.testing.assert_allclose(loads[0], G * (16000.0 * 1.65 / 5.15 + 700.0), rtol=1e-12)
    # Three supports (front axle, beam pivot, the beam balance) for a body with heave and pitch:
    # a bump under one tandem wheel changes no static load (the indeterminate three-axle does).
    for vehicle, changes in ((beam, False), (vehicles.three_axle(), True)):
        bump = np.array([0.0, 0.01, 0.0])
        u = vehicle.static_displacement(bump)
        delta = vehicle.tyre_stiffness * (bump - vehicle.contact_matrix.T @ u)
        assert (np.max(np.abs(delta)) > 1.0) == changes
    assert beam.dof_names == ("body", "body_pitch", "beam_pitch", "axle0", "axle1", "axle2")


# ---------------------------------------------------------------------------
# TOML errors name the table index and key
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("edit, message", [
    (lambda s: s["suspensions"][2].update(axle="axle7"),
     'vehicle.suspensions[2].axle: no axle named "axle7"; axles are axle0, axle1, axle2, axle3, axle4'),
    (lambda s: s["suspensions"][0].update(body="cab"),
     'vehicle.suspensions[0].body: no body named "cab"; bodies are tractor, trailer'),
    (lambda s: s["tyres"][1].update(on="wheel"), 'vehicle.tyres[1].on: no axle or body named "wheel"'),
    (lambda s: s["tyres"].pop(3), 'vehicle.axles[3].name: axle "axle3" has no tyre'),
    (lambda s: s["tyres"].append(dict(s["tyres"][0])), 'vehicle.tyres[5].on: axle "axle0" already has a tyre'),
    (lambda s: s["bodies"][0].update(mas=1.0), "vehicle.bodies[0].mas: unknown key; known keys are name, mass"),
    (lambda s: s["bodies"][1].pop("mass"), "vehicle.bodies[1].mass: missing (kg)"),
    (lambda s: s["axles"][2].update(mass=-5.0), "vehicle.axles[2].mass: must be positive, got -5.0 kg"),
    (lambda s: s["suspensions"][4].update(stiffness="stiff"),
     "vehicle.suspensions[4].stiffness: must be a number (N/m), got 'stiff'"),
    (lambda s: s["axles"][1].update(name="axle0"), 'vehicle.axles[1].name: duplicate name "axle0"'),
    (lambda s: s["hinges"][0].update(bodies=["tractor", "dolly"]), 'vehicle.hinges[0].bodies: no body named "dolly"'),
    (lambda s: s.update(wheels=[]), 'vehicle.wheels: unknown key for model = "generic"'),
    (lambda s: [s.pop("hinges"), s["suspensions"][3].update(body="tractor"), s["suspensions"][4].update(body="tractor")],
     'vehicle.bodies[1]: body "trailer" does not stand on its tyres'),      # no fifth wheel, one trailer axle
])
def test_toml_mistakes_are_one_line_naming_table_index_and_key(edit, message):
    section = _tractor_semitrailer_section()
    edit(section)
    with pytest.raises(ValueError) as error:
        vehicle_description_from_mapping(section)
    text = str(error.value)
    assert text.startswith(message) and "\n" not in text


def test_scenario_builds_the_generic_vehicle_and_wraps_errors():
    scenario = load_scenario(EXAMPLES / "articulated_truck.toml")
    assert scenario.vehicle_model().n_axles == 5
    broken = load_scenario(EXAMPLES / "articulated_truck.toml", ['vehicle.name="x"'])
    assert broken.vehicle_model().name == "x"
    data = tomllib.loads((EXAMPLES / "articulated_truck.toml").read_text())
    data["vehicle"]["suspensions"][2]["axle"] = "axle9"
    with pytest.raises(ScenarioError, match=r'^vehicle\.suspensions\[2\]\.axle: no axle named "axle9"'):
        load_scenario(data).vehicle_model()


def test_tractor_semitrailer_noise_free_estimation_on_the_paper_bridge_within_3_percent():
    # Paper §4.2 set-up (30 m bridge, class A road, 72 km/h, 1 ms) with the five-axle preset, every
    # DOF accelerometer and every elongation, no noise: the paper's 3 % target on every wheel.
    from vbitools.pipeline.estimate import run_estimation

    accelerations = ["tractor", "tractor_pitch", "trailer_pitch"] + [f"axle{i}" for i in range(5)]
    elongations = [f"suspension{i}" for i in range(5)]
    # Q_x is in the units of the epsilon-free basis coordinates, so its value is vehicle-specific: the
    # paper truck's 4e-11 leaves the articulated vehicle's trailer states almost unmodelled (38 % on
    # wheel 2, measured), 3e-10 ... 1e-9 gives 1.2-1.4 % on every wheel.
    scenario = load_scenario("paper-two-axle", ["vehicle.model=tractor-semitrailer", "run.entry_time=1.0",
                                                f"sensors.accelerations={accelerations}",
                                                f"sensors.elongations={elongations}",
                                                "estimator.state_variance=1e-9"])
    metrics = run_estimation(scenario).metrics
    assert len(metrics["relative_rms_error"]) == 5
    assert max(metrics["relative_rms_error"]) <= 0.03
