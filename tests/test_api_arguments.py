"""The Python API checks its arguments as the command line does: the project's error, naming the argument.

A mistake in a call -- a number given as text, measurements that hold nothing, an index or a length
that the record contradicts, arguments in the wrong order -- raises a
:class:`vbitools.errors.VbitoolsError` (a ``ValueError``) whose message names the argument, never an
``AttributeError`` from deep inside.
"""

import numpy as np
import pytest

from vbitools._validation import as_float_array, check_plausible, check_sample_times, check_samples
from vbitools.physics.bridge import Support
from vbitools.errors import MismatchError, ParameterError, VbitoolsError
from vbitools.estimation.registry import estimate
from vbitools.identification.moving_observer import _check_span_of_record, estimated_axle_forces, identify_bridge_frequencies
from vbitools.sensing.recordings import Recording
from vbitools.modelling.contact_point import contact_point_model, discretize, modified_vehicle
from vbitools.pipeline.scenario import load_scenario
from vbitools.simulation.coupled import RunSettings, SimulationResult, end_time, simulate
from vbitools.physics.vehicles import Body, Suspension, two_axle

#: A one-state discrete system (A, B, G, J) and 100 samples of its output.
SYSTEM = (np.array([[0.9]]), np.array([[0.1]]), np.array([[1.0]]), np.array([[0.0]]))
SETTINGS = {"method": "akf", "input_variance": 1.0, "measurement_variance": 1e-2}


@pytest.fixture(scope="module")
def crossing():
    """A short simulated crossing of the paper's two-axle truck over its 30 m bridge (0.3 s of CPU)."""
    scenario = load_scenario("paper-two-axle", ["run.entry_time=0.2", "run.tail_time=0.2", "run.time_step=2e-3"])
    result = simulate(scenario.bridge_model(), scenario.vehicle_model(), scenario.road_profile(),
                      scenario.run_settings())
    return scenario, result


# --- estimate() ---------------------------------------------------------------------------------------------
def test_estimate_accepts_good_measurements():
    rng = np.random.default_rng(0)
    y = rng.normal(size=(100, 1))
    y[3] = np.nan                                   # a missing sample is allowed
    result = estimate(SYSTEM, y, time=np.arange(100) * 0.01, **SETTINGS)
    assert result.input_estimate.shape == (100, 1)


@pytest.mark.parametrize("measurements, fragment", [
    (np.zeros((100, 1)) + 1j, "complex"),
    (np.full((100, 1), np.nan), "all 100 are NaN"),
    (np.zeros((0, 1)), "no samples"),
    (np.where(np.arange(100)[:, None] == 7, np.inf, 0.0), "index (7, 0)"),
    ([["1.0"]] * 100, "text"),
], ids=["complex", "all-nan", "empty", "infinite", "text"])
def test_estimate_refuses_measurements_that_hold_nothing_usable(measurements, fragment):
    with pytest.raises(ParameterError, match="measurements") as raised:
        estimate(SYSTEM, measurements, **SETTINGS)
    assert fragment in str(raised.value)


@pytest.mark.parametrize("time, fragment", [
    (np.arange(50) * 0.01, "one entry per sample (100), got 50"),
    (-np.arange(100) * 0.01, "strictly increasing"),
    (np.full(100, np.nan), "finite"),
])
def test_estimate_refuses_a_time_that_does_not_fit_the_measurements(time, fragment):
    with pytest.raises(ParameterError, match="time") as raised:
        estimate(SYSTEM, np.zeros((100, 1)), time=time, **SETTINGS)
    assert fragment in str(raised.value)


def test_estimate_refuses_a_crossing_of_another_type():
    with pytest.raises(ParameterError, match="crossing must be a vbitools.estimation.Crossing"):
        estimate(SYSTEM, np.zeros((100, 1)), crossing=(20.0, [0.0, 5.6]), **SETTINGS)


# --- identify_bridge_frequencies() --------------------------------------------------------------------------
def _identify(crossing, **arguments):
    scenario, result = crossing
    parts = {"time": result.time, "estimate": result.contact_acceleration, "simulation": result,
             "bridge_length": scenario["bridge"]["length"]}
    return identify_bridge_frequencies(**{**parts, **arguments})


def test_the_span_seen_in_the_record_is_the_simulated_bridge(crossing):
    scenario, result = crossing
    _check_span_of_record(30.0, result)             # the scenario's span: accepted


@pytest.mark.parametrize("length", [40.0, 20.0, 29.5])
def test_identify_refuses_a_bridge_length_the_record_contradicts(crossing, length):
    # the record's wheels are on the deck from 0 to 30 m, to one sample (20 m/s x 2 ms = 4 cm)
    with pytest.raises(MismatchError, match=f"bridge_length = {length!r} m contradicts the record") as raised:
        _identify(crossing, bridge_length=length)
    assert "to 29.9" in str(raised.value)


@pytest.mark.parametrize("axle, index", [("front", 5), ("rear", -3), ("front", 2), ("rear", 1.0)])
def test_identify_refuses_an_axle_index_outside_the_record(crossing, axle, index):
    with pytest.raises(ParameterError, match=f"{axle} ") as raised:
        _identify(crossing, **{axle: index})
    assert "2 axles" in str(raised.value) or "integer" in str(raised.value)


def test_identify_refuses_arguments_of_another_type(crossing):
    with pytest.raises(ParameterError, match="outcome must be a vbitools.pipeline.estimate.EstimationOutcome"):
        identify_bridge_frequencies("x")
    with pytest.raises(ParameterError, match="simulation must be a vbitools.simulation.coupled.SimulationResult"):
        _identify(crossing, simulation=crossing[0])


# --- numbers given as text ----------------------------------------------------------------------------------
@pytest.mark.parametrize("make, name", [
    (lambda: RunSettings(speed="20", time_step=1e-3), "speed"),
    (lambda: RunSettings(speed=20.0, time_step=b"1e-3"), "time_step"),
    (lambda: Support(position="0", kind="pinned"), "position"),
    (lambda: two_axle(body_mass="4480"), "body_mass"),
    (lambda: two_axle(axle_masses=["800", 710.0]), "axle_masses"),
], ids=["speed", "time-step-bytes", "support-position", "body-mass", "axle-masses"])
def test_numbers_given_as_text_are_refused(make, name):
    with pytest.raises(ParameterError, match=f"^{name} must be") as raised:
        make()
    assert "text" in str(raised.value)


def test_discretize_refuses_a_time_step_given_as_text():
    model = contact_point_model(two_axle(), accelerations=["body"])
    with pytest.raises(ParameterError, match="dt must be a real number, got the text '1e-3'"):
        discretize(model, "1e-3")


# --- arguments in the wrong order ---------------------------------------------------------------------------
def test_simulate_names_an_argument_given_in_the_wrong_place(crossing):
    scenario, _ = crossing
    bridge, vehicle, road, run = (scenario.bridge_model(), scenario.vehicle_model(), scenario.road_profile(),
                                  scenario.run_settings())
    with pytest.raises(ParameterError, match="^bridge must be a vbitools.physics.bridge.BridgeModel, got VehicleModel"):
        simulate(vehicle, bridge, road, run)
    with pytest.raises(ParameterError, match="^road must be a vbitools.physics.road.RoadProfile, got RunSettings"):
        simulate(bridge, vehicle, run, road)


@pytest.mark.parametrize("call, fragment", [
    (lambda: contact_point_model(None, accelerations=["body"]), "vehicle must be a vbitools.physics.vehicles.VehicleModel"),
    (lambda: modified_vehicle(None), "vehicle must be a vbitools.physics.vehicles.VehicleModel"),
    (lambda: Recording(time=np.arange(20) * 0.01, channels=[1, 2, 3]), "channels must be a mapping"),
    (lambda: estimated_axle_forces(None, None, [1.0, 2.0]), "model must be a vbitools.modelling.contact_point.ContactPointModel"),
    (lambda: SimulationResult.load(None), "path must be a file name"),
    (lambda: end_time(two_axle(), RunSettings(speed=20.0, time_step=1e-3), None), "bridge must be a"),
], ids=["contact-point-model", "modified-vehicle", "recording", "axle-forces", "load", "end-time"])
def test_objects_of_another_type_name_the_argument(call, fragment):
    with pytest.raises(VbitoolsError, match=fragment):
        call()


# --- plausibility of vehicle parameters ---------------------------------------------------------------------
@pytest.mark.parametrize("make, fragment", [
    (lambda: two_axle(body_mass=1e30), "body_mass = 1e+30 kg is not plausible"),
    (lambda: two_axle(axle_distances=(1e6, 3.0)), "axle_distances = 1000000.0 m"),
    (lambda: two_axle(tyre_stiffness=(702e3, 1e20)), "tyre_stiffness = 1e+20 N/m"),
    (lambda: Suspension("body", "axle0", lever_arm=1e6, stiffness=1e5, damping=1e3), "lever_arm = 1000000.0 m"),
    (lambda: Body("body", mass=1e-6), "mass = 1e-06 kg"),
])
def test_implausible_vehicle_parameters_are_refused_naming_them(make, fragment):
    with pytest.raises(ParameterError, match="check the value and its unit") as raised:
        make()
    assert fragment in str(raised.value)


def test_plausible_vehicle_parameters_at_the_ends_of_the_ranges_are_accepted():
    # a laboratory model (kg and cm) and a heavy vehicle stay inside the ranges
    assert Body("body", mass=1e-3, pitch_inertia=1e-6, position=-100.0).mass == 1e-3
    assert two_axle(body_mass=1e6, pitch_inertia=1e8, axle_masses=(1e4, 1e4)).n_dofs == 4


# --- the helpers --------------------------------------------------------------------------------------------
def test_check_plausible_names_the_first_value_outside_the_range():
    assert check_plausible("x", [1.0, 2.0], 0.0, 3.0, "m") == [1.0, 2.0]
    with pytest.raises(ParameterError, match=r"^x = 5.0 m is not plausible for a road vehicle \(expected 0 to 3 m\)"):
        check_plausible("x", [1.0, 5.0, 7.0], 0.0, 3.0, "m")
    with pytest.raises(ParameterError, match=r"expected at least 1 kg"):
        check_plausible("m", 0.5, 1.0, None, "kg")


def test_helper_messages_stay_on_one_line_for_large_arrays():
    with pytest.raises(ParameterError) as raised:
        as_float_array("x", np.full(10_000, np.nan), "m")
    assert "\n" not in str(raised.value) and len(str(raised.value)) < 120
    with pytest.raises(ParameterError) as raised:
        check_sample_times("time", np.full(10_000, np.nan), 10_000)
    assert "\n" not in str(raised.value)


def test_check_samples_returns_a_float_copy_and_keeps_nan():
    values = check_samples("y", [[1], [np.nan], [3]])
    assert values.dtype == float and np.isnan(values[1, 0]) and values[2, 0] == 3.0


def test_estimate_refuses_a_record_beyond_the_available_memory(monkeypatch):
    import vbitools._validation

    monkeypatch.setattr(vbitools._validation, "available_memory", lambda: 2 ** 20)   # 1 MiB
    # 100,000 samples of a 1-state, 1-input, 1-output system: 8 x 4 x 100,000 x 7 bytes = 21 MiB
    with pytest.raises(VbitoolsError, match="estimating 100,000 samples of a system of 1 states") as raised:
        estimate(SYSTEM, np.zeros((100_000, 1)), **SETTINGS)
    assert "21 MiB" in str(raised.value) and "1 MiB available" in str(raised.value)


def test_identify_refuses_a_bridge_length_that_contradicts_the_outcomes_scenario(crossing):
    from vbitools.pipeline.estimate import EstimationOutcome

    scenario, result = crossing
    # only the scenario is read before the refusal: the other parts are not needed for this check
    outcome = EstimationOutcome(scenario=scenario, simulation=result, measurements=None, model=None, system=None,
                                result=None)
    with pytest.raises(MismatchError, match=r"bridge_length = 40.0 m contradicts the outcome's scenario "
                                            r"\(bridge.length = 30.0 m\)"):
        identify_bridge_frequencies(outcome, bridge_length=40.0)
