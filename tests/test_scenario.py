"""Scenario loading, schema checks and --set overrides."""

import pytest

from vbitools.pipeline.scenario import BUILTIN_SCENARIOS, ScenarioError, load_scenario, parse_override


@pytest.mark.parametrize("name", BUILTIN_SCENARIOS)
def test_builtin_scenarios_load_with_paper_values(name):
    scenario = load_scenario(name)
    # Paper section 4: 30 m bridge, 36 t/m, EI = 205 GN m^2, 2 % damping, 72 km/h, entry at 5 s, dt 1 ms.
    assert scenario.name == name
    assert scenario["bridge"] == {"length": 30.0, "mass_per_length": 36000.0, "flexural_rigidity": 205e9,
                                  "damping_ratio": 0.02, "elements": 30}
    assert scenario["run"]["speed"] == pytest.approx(72 / 3.6)
    assert scenario["run"]["entry_time"] == 5.0
    assert scenario["run"]["time_step"] == 1e-3
    assert scenario["road"]["class"] == "A"


def test_sensor_sets_of_the_paper():
    assert load_scenario("paper-sprung-mass")["sensors"]["accelerations"] == ["body"]
    two_axle = load_scenario("paper-two-axle")["sensors"]
    assert two_axle["accelerations"] == ["body", "pitch", "axle0", "axle1"]
    assert two_axle["elongations"] == ["suspension0", "suspension1"]


def test_overrides_parse_toml_values():
    scenario = load_scenario("paper-two-axle", ["run.speed=10", 'sensors.accelerations=["body"]',
                                                "vehicle.model=two-axle", "estimator.input_variance='auto'"])
    assert scenario["run"]["speed"] == 10
    assert scenario["sensors"]["accelerations"] == ["body"]
    assert scenario["estimator"]["input_variance"] == "auto"
    assert parse_override("road.wavenumber_band=[0.01, 3.0]") == ("road", "wavenumber_band", [0.01, 3.0])


@pytest.mark.parametrize("override, fragment", [
    ("run.sped=3", "run.sped"),
    ("bogus.key=1", "bogus"),
    ("run.speed='fast'", "run.speed"),
    ("run.speed", "SECTION.KEY=VALUE"),
    ("run.speed=[1,", "not a TOML value"),
])
def test_bad_overrides_name_the_key(override, fragment):
    with pytest.raises(ScenarioError, match=fragment.replace("[", r"\[").replace(".", r"\.")):
        load_scenario("paper-two-axle", [override])


def test_unknown_scenario_and_bad_file(tmp_path):
    with pytest.raises(ScenarioError, match="neither a built-in"):
        load_scenario("no-such-scenario")
    bad = tmp_path / "bad.toml"
    bad.write_text("name = 'x'\n[bridge\n")
    with pytest.raises(ScenarioError, match="invalid TOML"):
        load_scenario(bad)


def test_file_scenario_round_trip(tmp_path):
    import tomllib

    text = (tmp_path / "s.toml")
    base = load_scenario("paper-sprung-mass").to_dict()
    lines = [f'name = "{base["name"]}-copy"']
    for section in ("bridge", "vehicle", "road", "run"):
        lines.append(f"[{section}]")
        for key, value in base[section].items():
            lines.append(f"{key} = {value!r}".replace("'", '"'))
    text.write_text("\n".join(lines) + "\n")
    tomllib.loads(text.read_text())
    scenario = load_scenario(text)
    assert scenario.name == "paper-sprung-mass-copy"
    assert scenario["vehicle"] == base["vehicle"]
    # optional sections get their defaults: the default estimator's first discretisation, the first-order hold
    assert scenario["model"] == {"contact_mass": 1e-3, "discretization": "foh"}


def test_switching_the_vehicle_preset_drops_the_old_presets_parameters():
    # The sprung mass's body_mass (5750 kg) and suspension must not leak into the two-axle
    # truck: the switched section starts from the new preset's defaults (paper Table 1).
    import numpy as np

    from vbitools.physics.vehicles import two_axle

    switched = load_scenario("paper-sprung-mass", ["vehicle.model=two-axle"])
    assert dict(switched["vehicle"]) == {"model": "two-axle"}
    np.testing.assert_allclose(switched.vehicle_model().mass_matrix, two_axle().mass_matrix, rtol=0)
    # other overrides of the section apply on top, in either order
    for overrides in (["vehicle.model=two-axle", "vehicle.body_mass=5000"],
                      ["vehicle.body_mass=5000", "vehicle.model=two-axle"]):
        vehicle = load_scenario("paper-sprung-mass", overrides).vehicle_model()
        np.testing.assert_allclose(vehicle.mass_matrix, two_axle(body_mass=5000.0).mass_matrix, rtol=0)
    # setting the same preset keeps the base values
    same = load_scenario("paper-sprung-mass", ["vehicle.model=sprung-mass"])
    assert same["vehicle"]["body_mass"] == 5750.0


def test_switching_the_road_profile_drops_the_old_profiles_keys():
    from vbitools.physics.road import SineRoad, SmoothRoad

    assert isinstance(load_scenario("paper-two-axle", ["road.profile=smooth"]).road_profile(), SmoothRoad)
    sine = load_scenario("paper-two-axle", ["road.profile=sine", "road.amplitude=0.002",
                                            "road.wavelength=4.0"]).road_profile()
    assert isinstance(sine, SineRoad)
    assert sine.elevation(1.0) == pytest.approx(0.002)       # r = A sin(2 pi x / wavelength), x = 1 m
    # the other sections are untouched
    assert load_scenario("paper-two-axle", ["road.profile=smooth"])["vehicle"]["body_mass"] == 4480.0
