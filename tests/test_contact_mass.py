"""The contact mass eps must not change any answer (results are never silently wrong).

The contact motion is prescribed, so eps cancels exactly from the contact-point
model ("A generalized contact point response estimation via on-board sensing",
§3, Fig. 3); the numeric model is built in the eps-free basis coordinates, so
the state-space matrices, the observability verdict and the estimate must be the
same from 1e-9 kg to 1e6 kg.  Before, at 1e-5 kg the full sensor set of the
two-axle truck was reported unobservable (rank 8 of 10), and the estimate had
12 % error at 1e-6 kg and 265 % at 1e6 kg.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from vbitools.cli import main
from vbitools.modelling.contact_point import contact_point_model, discretize, observability, observability_survey
from vbitools.pipeline.scenario import load_scenario
from vbitools.simulation.coupled import simulate
from vbitools.physics.vehicles import PRESETS
from vbitools.pipeline.estimate import run_estimation

CONTACT_MASSES = (1e-9, 1e-6, 1e-5, 1e-3, 1.0, 1e3, 1e6)      # kg
DOF_PRESETS = ("sprung-mass", "quarter-car", "two-axle", "three-axle")
FREQUENCIES = 2 * np.pi * np.logspace(-1, 2.5, 50)              # 0.1 - 316 Hz, rad/s


def _full_model(name, contact_mass):
    vehicle = PRESETS[name]()
    return contact_point_model(vehicle, accelerations=vehicle.dof_names, elongations=vehicle.suspension_names,
                               contact_mass=contact_mass)


@pytest.mark.parametrize("name", DOF_PRESETS)
def test_state_space_matrices_do_not_depend_on_the_contact_mass(name):
    # The basis coordinates contain no eps: the matrices agree to round-off (1e-12 of their scale).
    reference = _full_model(name, 1e-3)
    for contact_mass in CONTACT_MASSES:
        model = _full_model(name, contact_mass)
        for key in ("A_c", "B_c", "G", "J"):
            scale = max(np.abs(getattr(reference, key)).max(), 1.0)
            np.testing.assert_allclose(getattr(model, key), getattr(reference, key), atol=1e-12 * scale,
                                       err_msg=f"{name} {key} at {contact_mass} kg")


@pytest.mark.parametrize("name", DOF_PRESETS)
def test_transfer_function_does_not_depend_on_the_contact_mass(name):
    # Independent of the realisation: the frequency response from the contact accelerations to the
    # outputs agrees to 1e-9 relative to each output's largest response.
    reference = np.asarray(_full_model(name, 1e-3).continuous(1j * FREQUENCIES, squeeze=False))
    scale = np.abs(reference).max(axis=(1, 2), keepdims=True)
    for contact_mass in CONTACT_MASSES:
        response = np.asarray(_full_model(name, contact_mass).continuous(1j * FREQUENCIES, squeeze=False))
        assert np.max(np.abs(response - reference) / scale) < 1e-9, contact_mass


@pytest.mark.parametrize("name", DOF_PRESETS)
def test_observability_verdicts_do_not_depend_on_the_contact_mass(name):
    # The survey of docs/model.md (dt = 1 ms, Tustin): the same rank for every sensor set and eps.
    reference = {label: report.rank for label, report in
                 observability_survey(PRESETS[name](), 1e-3, contact_mass=1e-3).items()}
    for contact_mass in CONTACT_MASSES:
        ranks = {label: report.rank for label, report in
                 observability_survey(PRESETS[name](), 1e-3, contact_mass=contact_mass).items()}
        assert ranks == reference, contact_mass


def test_full_two_axle_sensor_set_is_observable_at_every_contact_mass():
    # The case of the issue: rank 8 of 10 at 1e-5 kg before.
    for contact_mass in CONTACT_MASSES:
        report = observability(discretize(_full_model("two-axle", contact_mass), 1e-3))
        assert report.observable and report.rank == 10, (contact_mass, report.verdict)


@pytest.fixture(scope="module")
def two_axle_run():
    scenario = load_scenario("paper-two-axle")
    return simulate(scenario.bridge_model(), scenario.vehicle_model(), scenario.road_profile(),
                    scenario.run_settings())


@pytest.mark.parametrize("contact_mass", (1e-9, 1e-6, 1.0, 1e6))
def test_paper_two_axle_estimate_does_not_depend_on_the_contact_mass(two_axle_run, contact_mass):
    # The estimate at eps equals the one at the paper scenario's 1e-3 kg to 1e-9 of its RMS, and its
    # error stays within the project's 3 % target (12 % at 1e-6 kg and 265 % at 1e6 kg before).
    reference = run_estimation(load_scenario("paper-two-axle"), simulation=two_axle_run)
    outcome = run_estimation(load_scenario("paper-two-axle", [f"model.contact_mass={contact_mass!r}"]),
                             simulation=two_axle_run)
    rms = np.sqrt(np.mean(reference.result.input_estimate ** 2))
    np.testing.assert_allclose(outcome.result.input_estimate, reference.result.input_estimate, atol=1e-9 * rms)
    assert max(outcome.metrics["relative_rms_error"]) <= 0.03


@pytest.mark.parametrize("name", DOF_PRESETS)
def test_numeric_model_equals_the_symbolic_basis_route(name):
    # Independent derivation: SymPy's basis route (vbitools.modelling.symbolic, same pivot rule) substituted
    # with the preset's numbers gives the same A_c, B_c, G, J to 1e-12 of their scale.
    from vbitools.modelling.symbolic import derive_contact_point_model

    vehicle = PRESETS[name]()
    symbolic = derive_contact_point_model(name, route="basis").numeric_state_space(vehicle, contact_mass=1e-3)
    model = _full_model(name, 1e-6)
    for numeric, key in ((model.A_c, "A"), (model.B_c, "B"), (model.G, "C"), (model.J, "D")):
        scale = max(np.abs(numeric).max(), 1.0)
        np.testing.assert_allclose(numeric, np.asarray(getattr(symbolic, key)), atol=1e-12 * scale)


def test_observability_command_at_a_contact_mass_of_ten_milligrams(capsys):
    # `vbitools observability paper-two-axle --set model.contact_mass=1e-5` said rank 8 of 10 before.
    # In-process: the command's report is the claim, not the process.
    status = main(["observability", "paper-two-axle", "--set", "model.contact_mass=1e-5", "--json"])
    captured = capsys.readouterr()
    assert status == 0 and "Traceback" not in captured.err
    report = json.loads(captured.out)
    assert report["observable"] is True and report["rank"] == 10 and report["n_states"] == 10
