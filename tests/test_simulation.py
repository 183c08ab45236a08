"""Tests of the coupled vehicle-bridge simulation (vbitools.simulation.coupled).

References used below:

* Frýba, L. (1999) *Vibration of Solids and Structures under Moving Loads*,
  3rd ed., §1.3, Eq. (1.30): modal series for a constant force crossing a
  simply supported undamped beam.
* Closed-form static mid-span deflection of a simply supported beam under a
  central point load, P L^3 / (48 EI) (any strength-of-materials text).
* Base excitation of a single-DOF oscillator, e.g. Chopra, *Dynamics of
  Structures*, 4th ed., §3.6: |u/u_g| = sqrt((k^2 + (c w)^2) / ((k - m w^2)^2 + (c w)^2)).
* Newmark (1959): the average-acceleration method is second-order accurate.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from vbitools.physics.bridge import BridgeModel
from vbitools.physics.road import SineRoad, SmoothRoad, iso8608_road
from vbitools.simulation.coupled import (
    MIN_STEPS_PER_PERIOD,
    CoarseTimeStepWarning,
    RunSettings,
    SimulationConvergenceWarning,
    SimulationResult,
    end_time,
    modal_truncation_error,
    simulate,
)
from vbitools.physics.vehicles import moving_force, quarter_car, sprung_mass, two_axle

# Paper §4: 30 m simply supported bridge, 36 t/m, EI = 205 GN m^2, 2 % damping.
LENGTH, MASS, EI = 30.0, 36000.0, 205e9


def paper_bridge(**changes) -> BridgeModel:
    parameters = dict(length=LENGTH, mass_per_length=MASS, flexural_rigidity=EI, damping_ratio=0.02,
                      elements=30)
    parameters.update(changes)
    return BridgeModel(**parameters)


def relative_rms(estimate, reference) -> float:
    estimate, reference = np.asarray(estimate), np.asarray(reference)
    return float(np.sqrt(np.mean((estimate - reference) ** 2)) / np.sqrt(np.mean(reference ** 2)))


def fryba_midspan_deflection(time, *, force, speed, length, mass_per_length, flexural_rigidity, terms=99):
    """Mid-span deflection (DOWNWARD positive) of an undamped simply supported beam, Frýba (1999) Eq. 1.30.

    While the force is on the beam (0 <= t <= L/c), with the modal forcing
    frequency Omega_n = n pi c / L and omega_n = (n pi / L)^2 sqrt(EI / mu):

        q_n(t) = 2 P / (mu L) / (omega_n^2 - Omega_n^2) [sin(Omega_n t) - (Omega_n / omega_n) sin(omega_n t)]
               = (2 P L^3 / (pi^4 EI)) [sin(n w t) - (alpha / n) sin(omega_n t)] / (n^2 (n^2 - alpha^2)),

    alpha = c L / pi sqrt(mu / EI); w(x, t) = sum_n q_n(t) sin(n pi x / L).  After
    the force has left (t > L/c) every mode vibrates freely from its state at t = L/c.
    """
    time = np.asarray(time, dtype=float)
    leave = length / speed
    deflection = np.zeros_like(time)
    for n in range(1, terms + 1):
        omega_n = (n * math.pi / length) ** 2 * math.sqrt(flexural_rigidity / mass_per_length)
        big_omega = n * math.pi * speed / length
        amplitude = 2.0 * force / (mass_per_length * length) / (omega_n ** 2 - big_omega ** 2)

        def forced(t):
            return amplitude * (np.sin(big_omega * t) - big_omega / omega_n * np.sin(omega_n * t))

        def forced_rate(t):
            return amplitude * big_omega * (np.cos(big_omega * t) - np.cos(omega_n * t))

        q_leave, dq_leave = forced(leave), forced_rate(leave)
        after = time - leave
        q = np.where(time <= leave, forced(np.minimum(time, leave)),
                     q_leave * np.cos(omega_n * after) + dq_leave / omega_n * np.sin(omega_n * after))
        deflection += q * math.sin(n * math.pi / 2.0)
    return deflection


# ---------------------------------------------------------------------------
# Closed forms and literature
# ---------------------------------------------------------------------------


def test_moving_force_matches_fryba_series_on_undamped_bridge():
    # Frýba (1999) Eq. 1.30 (forced + free terms while on the beam, free vibration after); 1 % relative RMS.
    force = 58761.9
    bridge = paper_bridge(damping_ratio=0.0)
    run = RunSettings(speed=20.0, time_step=1e-3, entry_time=0.0, tail_time=1.0)
    result = simulate(bridge, moving_force(force=force), SmoothRoad(), run)
    reference = -fryba_midspan_deflection(result.time, force=force, speed=20.0, length=LENGTH,
                                          mass_per_length=MASS, flexural_rigidity=EI)
    assert relative_rms(result.bridge_midspan_displacement, reference) < 0.01
    # The moving force carries no dynamics: its contact force is the constant axle force.
    np.testing.assert_allclose(result.contact_force, force, rtol=0, atol=1e-9 * force)


def test_crawling_force_peak_equals_static_deflection():
    # P L^3 / (48 EI) at mid-span (static beam formula); the dynamic amplification at 0.5 m/s is ~1e-3.
    force = 1e5
    run = RunSettings(speed=0.5, time_step=0.01)
    result = simulate(paper_bridge(), moving_force(force=force), SmoothRoad(), run)
    static = force * LENGTH ** 3 / (48.0 * EI)
    assert -result.bridge_midspan_displacement.min() == pytest.approx(static, rel=0.01)


def test_sprung_mass_on_sine_road_follows_base_excitation_transfer_function():
    # Base-excited SDOF (Chopra §3.6): H = (k + i c w) / (k - m w^2 + i c w), w = 2 pi v / lambda; 1 %.
    # The vehicle stays on the rigid approach road (entry_time beyond the analysed window).
    mass, stiffness, damping = 5750.0, 1.595e6, 30e3          # zeta = 0.157: transient gone after ~3 s
    vehicle = sprung_mass(body_mass=mass, suspension_stiffness=stiffness, suspension_damping=damping)
    speed = 20.0
    natural = math.sqrt(stiffness / mass)
    for ratio in (0.8, 1.0, 1.6):
        omega = ratio * natural
        wavelength = 2.0 * math.pi * speed / omega
        amplitude = 0.005
        run = RunSettings(speed=speed, time_step=1e-3, entry_time=8.0, tail_time=0.0)
        result = simulate(paper_bridge(elements=4), vehicle, SineRoad(amplitude, wavelength), run)
        window = (result.time > 4.0) & (result.time < 8.0) & (result.axle_position[:, 0] < 0)
        t = result.time[window]
        # Road under the wheel: amplitude sin(w t + phase0) with the wheel at x = v (t - entry).
        phase0 = -2.0 * math.pi * speed * 8.0 / wavelength
        basis = np.column_stack([np.sin(omega * t + phase0), np.cos(omega * t + phase0)])
        coefficients, *_ = np.linalg.lstsq(basis, result.vehicle_displacement[window, 0], rcond=None)
        measured = complex(coefficients[0], coefficients[1]) / amplitude   # sin -> real, cos -> imag
        expected = (stiffness + 1j * damping * omega) / (stiffness - mass * omega ** 2 + 1j * damping * omega)
        # measured = |H| e^{i phi} as body = |H| A sin(w t + phase0 + phi) = A (Re H sin + Im H cos)
        assert abs(measured) == pytest.approx(abs(expected), rel=0.01)
        assert abs(measured - expected) < 0.01 * abs(expected)


# ---------------------------------------------------------------------------
# Numerical properties
# ---------------------------------------------------------------------------


def test_time_step_convergence_is_second_order():
    # Newmark average acceleration is second order (Newmark 1959): halving dt divides the error by ~4.
    bridge, vehicle, road = paper_bridge(elements=10), two_axle(), SineRoad(0.002, 5.0)
    settings = dict(speed=20.0, entry_time=0.2, tail_time=0.2)      # t_end = 2.18 s, a multiple of every dt
    reference = simulate(bridge, vehicle, road, RunSettings(time_step=2.5e-4, **settings))
    errors = {}
    for dt in (4e-3, 2e-3):
        result = simulate(bridge, vehicle, road, RunSettings(time_step=dt, **settings))
        stride = int(round(dt / 2.5e-4))
        assert np.allclose(reference.time[::stride], result.time)
        errors[dt] = [np.max(np.abs(result.contact_force - reference.contact_force[::stride])),
                      np.max(np.abs(result.bridge_midspan_displacement
                                    - reference.bridge_midspan_displacement[::stride])),
                      np.max(np.abs(result.vehicle_acceleration - reference.vehicle_acceleration[::stride]))]
    ratios = np.array(errors[4e-3]) / np.array(errors[2e-3])
    # The reference has its own error (dt/8 -> 1/64 of the coarse one), so the ratio is ~4 (3 .. 5).
    assert np.all((ratios > 3.0) & (ratios < 5.0)), ratios


@pytest.fixture(scope="module")
def fine_sine_run():
    """Two-axle truck over a 4 m sine road on a 10-element bridge at dt = 0.2 ms (derivative checks)."""
    bridge = paper_bridge(elements=10)
    road = SineRoad(0.001, 4.0)
    run = RunSettings(speed=20.0, time_step=2e-4, entry_time=0.05, tail_time=0.05)
    return bridge, road, run, simulate(bridge, two_axle(), road, run)


def test_contact_acceleration_is_second_derivative_of_contact_displacement(fine_sine_run):
    # Eq. 8 vs central differences of Eq. 6.  N'' of Hermite elements jumps at element boundaries, so
    # samples within two steps of a node crossing are excluded (with them the RMS error is ~1e-2, all
    # from those few samples); the comparison is in RMS: 1e-4 (total), 2e-3 (bridge part, ~1 % of the total).
    bridge, road, run, result = fine_sine_run
    dt = run.time_step
    u, a = result.contact_displacement, result.contact_acceleration
    finite_difference = (u[2:] - 2.0 * u[1:-1] + u[:-2]) / dt ** 2
    x = result.axle_position[1:-1]
    nodes = bridge.node_positions
    distance = np.min(np.abs(x[..., None] - nodes), axis=-1)
    keep = distance > 2.5 * run.speed * dt
    for axle in range(2):
        mask = keep[:, axle]
        error = relative_rms(finite_difference[mask, axle], a[1:-1][mask, axle])
        assert error < 1e-4, error
    # The bridge part alone (road part removed: v^2 r'') is also reproduced.
    bridge_part = a - run.speed ** 2 * road.curvature(result.axle_position)
    on = (result.axle_position > 0.5) & (result.axle_position < LENGTH - 0.5)
    u_bridge = u - road.elevation(result.axle_position)
    fd_bridge = (u_bridge[2:] - 2.0 * u_bridge[1:-1] + u_bridge[:-2]) / dt ** 2
    for axle in range(2):
        mask = keep[:, axle] & on[1:-1, axle]
        assert relative_rms(fd_bridge[mask, axle], bridge_part[1:-1][mask, axle]) < 2e-3


def test_vehicle_equations_of_motion_hold_at_every_sample():
    # Eq. 1 with lambda from Eq. 5, recomputed here from the result's displacements and velocities.
    vehicle = two_axle()
    run = RunSettings(speed=20.0, time_step=1e-3, entry_time=0.3, tail_time=0.3)
    result = simulate(paper_bridge(), vehicle, iso8608_road("A", seed=3), run)
    W_v = vehicle.contact_matrix
    lam = (vehicle.tyre_stiffness * (result.contact_displacement - result.vehicle_displacement @ W_v)
           + vehicle.tyre_damping * (result.contact_velocity - result.vehicle_velocity @ W_v))
    np.testing.assert_allclose(lam, result.contact_force - vehicle.static_axle_loads, rtol=0,
                               atol=1e-8 * np.max(np.abs(lam)))
    residual = (result.vehicle_acceleration @ vehicle.mass_matrix.T + result.vehicle_velocity @ vehicle.damping_matrix.T
                + result.vehicle_displacement @ vehicle.stiffness_matrix.T - lam @ W_v.T)
    assert np.max(np.abs(residual)) < 1e-8 * np.max(np.abs(lam @ W_v.T))
    # Momentum: sum_i int lambda_i dt = m_total (heave velocity change); exact for trapezoidal quadrature.
    t = vehicle.translation_vector
    impulse = np.trapezoid(lam.sum(axis=1), result.time)
    momentum = t @ vehicle.mass_matrix @ (result.vehicle_velocity[-1] - result.vehicle_velocity[0])
    assert impulse == pytest.approx(momentum, rel=1e-6, abs=1e-8 * vehicle.weight)
    # ... hence the mean total contact force is the static load.
    mean_total = result.contact_force.sum(axis=1).mean()
    assert mean_total == pytest.approx(vehicle.static_axle_loads.sum(), rel=1e-3)


def test_modal_and_direct_methods_agree():
    # The modal iteration's fixed point is the monolithic Newmark solution (docs/simulation.md): 1e-9.
    bridge, vehicle, road = paper_bridge(), two_axle(), iso8608_road("A", seed=1)
    run = RunSettings(speed=20.0, time_step=2e-3, entry_time=0.1, tail_time=0.2)
    modal = simulate(bridge, vehicle, road, run, method="modal")
    direct = simulate(bridge, vehicle, road, run, method="direct")
    # The direct method computes the bridge acceleration from K u in physical coordinates, so it carries
    # a round-off of order eps * omega_max^2 * |u_b| (~3e-11 m/s^2 here, 1.5e-9 of the small free-vibration
    # mid-span acceleration); the modal method evaluates it mode by mode and is far more accurate.
    omega_max = bridge.modes()[0][-1]
    acceleration_roundoff = 64 * np.finfo(float).eps * omega_max ** 2 \
        * np.max(np.abs(direct.bridge_midspan_displacement))
    for name, value in direct.to_arrays().items():
        if value.dtype.kind == "f" and value.size:
            scale = max(float(np.max(np.abs(value))), 1e-300)
            allowed = 1e-9 * scale
            if name == "bridge_midspan_acceleration":
                allowed = max(allowed, acceleration_roundoff)
            error = float(np.max(np.abs(getattr(modal, name) - value)))
            assert error < allowed, (name, error / scale)


def test_initial_state_and_sampling():
    # Vehicle at rest in static equilibrium on the road beneath it; bridge at rest, undeformed.
    bridge, vehicle = paper_bridge(), two_axle()
    road = SineRoad(0.003, 7.0)
    run = RunSettings(speed=15.0, time_step=1.3e-3, entry_time=0.4, tail_time=0.25)
    result = simulate(bridge, vehicle, road, run)
    t_end = 0.4 + (LENGTH + 5.6) / 15.0 + 0.25
    assert end_time(bridge, vehicle, run) == pytest.approx(t_end)
    n_steps = round(t_end / 1.3e-3)
    assert result.time.shape == (n_steps + 1,)
    np.testing.assert_allclose(result.time, np.arange(n_steps + 1) * 1.3e-3, rtol=0, atol=1e-12)
    x0 = np.array([-15.0 * 0.4, -15.0 * 0.4 - 5.6])
    np.testing.assert_allclose(result.axle_position[0], x0, atol=1e-12)
    r, slope, _ = road.evaluate(x0)
    np.testing.assert_allclose(result.vehicle_displacement[0], vehicle.static_displacement(r), atol=1e-15)
    np.testing.assert_array_equal(result.vehicle_velocity[0], 0.0)
    np.testing.assert_allclose(result.contact_displacement[0], r, atol=1e-15)
    np.testing.assert_allclose(result.contact_velocity[0], 15.0 * slope, atol=1e-15)
    expected_force = (vehicle.static_axle_loads + vehicle.tyre_stiffness * (r - vehicle.contact_matrix.T
                      @ result.vehicle_displacement[0]) + vehicle.tyre_damping * 15.0 * slope)
    np.testing.assert_allclose(result.contact_force[0], expected_force, rtol=1e-12)
    assert result.bridge_midspan_displacement[0] == 0.0
    assert result.bridge_frequencies[0] == pytest.approx(4.165, rel=1e-3)     # closed form, simply supported beam
    np.testing.assert_allclose(result.road_elevation, road.elevation(result.axle_position), atol=1e-15)


# A crawl (quasi-static) run: 12 steps per period of the first mode is enough and intended.
@pytest.mark.filterwarnings("ignore::vbitools.simulation.coupled.CoarseTimeStepWarning")
def test_modal_truncation_error_estimate():
    # Simply supported beam, load and response at mid-span: e = 1 - (96/pi^4) sum_{n<=m, odd} n^-4.
    bridge = paper_bridge()
    assert modal_truncation_error(bridge, 1, [15.0])[0] == pytest.approx(1 - 96 / math.pi ** 4, rel=1e-3)
    # The truncated simulation's quasi-static peak misses exactly that fraction (crawl speed).
    run = RunSettings(speed=1.0, time_step=0.02)
    vehicle = moving_force(force=1e5)
    full = simulate(bridge, vehicle, SmoothRoad(), run)
    truncated = simulate(bridge, vehicle, SmoothRoad(), run, bridge_modes=1)
    relative = 1.0 - truncated.bridge_midspan_displacement.min() / full.bridge_midspan_displacement.min()
    assert relative == pytest.approx(modal_truncation_error(bridge, 1, [15.0])[0], rel=0.05)


@pytest.mark.parametrize("vehicle, which", [(moving_force(), "bridge"), (quarter_car(), "vehicle")])
def test_coarse_time_step_warns_just_below_the_step_limit(vehicle, which):
    # Warn below MIN_STEPS_PER_PERIOD steps per period of the bridge's first mode and of the
    # vehicle's highest mode (the quarter car's wheel hop, far above the bridge's 4.2 Hz),
    # and stay silent just above the limit.
    bridge = paper_bridge(elements=6)
    frequency = (bridge.natural_frequencies(1)[0] if which == "bridge"
                 else vehicle.natural_frequencies().max())
    for steps, expect in [(0.95 * MIN_STEPS_PER_PERIOD, True), (1.05 * MIN_STEPS_PER_PERIOD, False)]:
        run = RunSettings(speed=20.0, time_step=1.0 / (steps * frequency), entry_time=0.0, tail_time=0.05)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            simulate(bridge, vehicle, SmoothRoad(), run)
        messages = [str(w.message) for w in caught if issubclass(w.category, CoarseTimeStepWarning)]
        assert bool(messages) == expect, messages
        if expect:
            assert which in messages[0] and "time_step <=" in messages[0]


def test_non_convergence_falls_back_to_direct_with_warning():
    bridge, vehicle, road = paper_bridge(elements=8), sprung_mass(), SineRoad(0.002, 6.0)
    run = RunSettings(speed=20.0, time_step=4e-3, entry_time=0.05, tail_time=0.05)
    with pytest.warns(SimulationConvergenceWarning):
        fallback = simulate(bridge, vehicle, road, run, max_iterations=1)
    direct = simulate(bridge, vehicle, road, run, method="direct")
    np.testing.assert_array_equal(fallback.contact_force, direct.contact_force)


def test_diverging_iteration_on_flexible_light_bridge_still_gives_the_newmark_solution():
    # A heavy vehicle on a very light, flexible span: block Gauss-Seidel need not contract; the result
    # must still be the monolithic Newmark solution (with a warning if the fallback was used).
    bridge = BridgeModel(length=10.0, mass_per_length=50.0, flexural_rigidity=2e5, elements=6)
    vehicle = sprung_mass(body_mass=5750.0, suspension_stiffness=1.595e6)
    run = RunSettings(speed=10.0, time_step=2e-3, entry_time=0.02, tail_time=0.05)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SimulationConvergenceWarning)
        modal = simulate(bridge, vehicle, SmoothRoad(), run)
    direct = simulate(bridge, vehicle, SmoothRoad(), run, method="direct")
    scale = np.max(np.abs(direct.contact_force))
    assert np.max(np.abs(modal.contact_force - direct.contact_force)) < 1e-9 * scale


# ---------------------------------------------------------------------------
# API
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("field, value, unit", [
    ("speed", 0.0, "m/s"), ("speed", -3.0, "m/s"), ("time_step", 0.0, "s"),
    ("entry_time", -1.0, "s"), ("tail_time", float("nan"), "s"),
])
def test_run_settings_reject_bad_values(field, value, unit):
    parameters = dict(speed=20.0, time_step=1e-3, entry_time=0.0, tail_time=0.0)
    parameters[field] = value
    with pytest.raises(ValueError, match=field) as error:
        RunSettings(**parameters)
    assert unit in str(error.value)


def test_simulate_rejects_bad_options():
    bridge, vehicle, road = paper_bridge(elements=4), sprung_mass(), SmoothRoad()
    run = RunSettings(speed=20.0, time_step=0.01)
    with pytest.raises(ValueError, match="method"):
        simulate(bridge, vehicle, road, run, method="euler")
    with pytest.raises(ValueError, match="newmark_beta"):
        simulate(bridge, vehicle, road, run, newmark_beta=0.3)          # modal is average acceleration only
    with pytest.raises(ValueError, match="bridge_modes"):
        simulate(bridge, vehicle, road, run, bridge_modes=0)
    with pytest.raises(ValueError, match="time_step"):
        simulate(bridge, vehicle, road, RunSettings(speed=20.0, time_step=100.0))


def test_direct_method_accepts_other_newmark_schemes():
    # Dissipative Newmark (gamma = 0.6, beta = (gamma + 1/2)^2 / 4: unconditionally stable, first
    # order; Hughes, The Finite Element Method, 1987, §9.1) agrees with average acceleration to
    # discretisation accuracy on a well-resolved run (1 % of the response).
    bridge, vehicle, road = paper_bridge(elements=6), sprung_mass(), SineRoad(0.001, 10.0)
    run = RunSettings(speed=20.0, time_step=1e-3, entry_time=0.05, tail_time=0.05)
    average = simulate(bridge, vehicle, road, run, method="direct")
    dissipative = simulate(bridge, vehicle, road, run, method="direct", newmark_gamma=0.6,
                           newmark_beta=(0.6 + 0.5) ** 2 / 4)
    scale = np.max(np.abs(average.vehicle_displacement))
    difference = np.max(np.abs(dissipative.vehicle_displacement - average.vehicle_displacement))
    assert 1e-6 * scale < difference < 1e-2 * scale      # different schemes, same solution


def test_progress_is_reported_and_ends_at_one():
    fractions = []
    run = RunSettings(speed=20.0, time_step=2e-3, entry_time=0.1, tail_time=0.1)
    simulate(paper_bridge(elements=6), two_axle(), SineRoad(0.002, 5.0), run, progress=fractions.append)
    assert fractions and fractions[-1] == 1.0
    assert all(0.0 <= value <= 1.0 for value in fractions)


def test_result_arrays_and_files_round_trip(tmp_path):
    vehicle = two_axle()
    run = RunSettings(speed=20.0, time_step=5e-3, entry_time=0.1, tail_time=0.1)
    result = simulate(paper_bridge(elements=6), vehicle, SineRoad(0.002, 5.0), run)
    arrays = result.to_arrays()
    for name in ("time", "axle_position", "vehicle_dofs", "vehicle_displacement", "vehicle_velocity",
                 "vehicle_acceleration", "suspension_names", "suspension_elongation", "contact_force",
                 "contact_displacement", "contact_velocity", "contact_acceleration", "road_elevation",
                 "bridge_midspan_displacement", "bridge_frequencies", "speed", "axle_offsets"):
        assert name in arrays
    n_time = result.time.size
    assert result.vehicle_displacement.shape == (n_time, 4)
    assert result.contact_force.shape == (n_time, 2)
    assert list(result.vehicle_dofs) == list(vehicle.dof_names)
    elongation = np.concatenate([result.vehicle_displacement, result.contact_displacement], axis=1) \
        @ vehicle.elongation_matrix.T
    np.testing.assert_allclose(result.suspension_elongation, elongation, rtol=0, atol=1e-15)
    for suffix in (".npz", ".mat"):
        path = tmp_path / f"run{suffix}"
        result.save(path)
        loaded = SimulationResult.load(path)
        for name, value in arrays.items():
            np.testing.assert_array_equal(np.asarray(getattr(loaded, name)), value, err_msg=name)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.mat", "run.npz"]   # no temporary leftovers
    with pytest.raises(ValueError):
        result.save(tmp_path / "missing-folder" / "run.npz")
    with pytest.raises(ValueError, match="missing"):
        SimulationResult.from_arrays({"time": result.time})


def test_moving_force_result_has_empty_vehicle_arrays_and_round_trips(tmp_path):
    run = RunSettings(speed=20.0, time_step=5e-3, entry_time=0.0, tail_time=0.1)
    result = simulate(paper_bridge(elements=6), moving_force(), SmoothRoad(), run)
    assert result.vehicle_displacement.shape == (result.time.size, 0)
    assert result.suspension_elongation.shape == (result.time.size, 0)
    for suffix in (".npz", ".mat"):
        result.save(tmp_path / f"force{suffix}")
        loaded = SimulationResult.load(tmp_path / f"force{suffix}")
        assert loaded.vehicle_dofs.shape == (0,)
        np.testing.assert_array_equal(loaded.bridge_midspan_displacement, result.bridge_midspan_displacement)


def test_contact_velocity_is_first_derivative_of_contact_displacement(fine_sine_run):
    # Eq. 7 (including the v W_b'^T u_b term) vs central differences of Eq. 6. The central
    # difference errs by dt^2/6 times the third derivative (6.6e-6 relative for the 5 Hz road
    # signal here); the contact velocity also has a kink where an axle passes a support (N' jumps
    # from 0 to w'(0)), so the total is compared at 1e-4. The bridge part alone, away from the
    # supports, is compared at 1e-4 too: the v N' u_b term is of order v |w'| ~ 20 m/s * 1.6e-5
    # = 3e-4 m/s, the size of the bridge part's RMS (3e-4 m/s), so leaving it out fails by O(1).
    bridge, road, run, result = fine_sine_run
    dt = run.time_step
    u, v = result.contact_displacement, result.contact_velocity
    finite_difference = (u[2:] - u[:-2]) / (2.0 * dt)
    for axle in range(2):
        assert relative_rms(finite_difference[:, axle], v[1:-1, axle]) < 1e-4
    on = (result.axle_position > 0.5) & (result.axle_position < LENGTH - 0.5)
    u_bridge = u - road.elevation(result.axle_position)
    v_bridge = v - run.speed * road.slope(result.axle_position)
    fd_bridge = (u_bridge[2:] - u_bridge[:-2]) / (2.0 * dt)
    for axle in range(2):
        mask = on[1:-1, axle]
        assert relative_rms(fd_bridge[mask, axle], v_bridge[1:-1][mask, axle]) < 1e-4


def _two_forces(force: float, spacing: float):
    """Two constant downward forces ``spacing`` apart and no DOFs (a 'moving force' pair)."""
    from vbitools.physics.vehicles import VehicleModel

    return VehicleModel(
        name="two-forces", dof_names=(), mass_matrix=np.zeros((0, 0)), stiffness_matrix=np.zeros((0, 0)),
        damping_matrix=np.zeros((0, 0)), contact_matrix=np.zeros((0, 2)), tyre_stiffness=np.zeros(2),
        tyre_damping=np.zeros(2), axle_offsets=np.array([0.0, spacing]), translation_vector=np.zeros(0),
        suspension_names=(), elongation_matrix=np.zeros((0, 2)), axle_forces=np.array([force, force]))


@pytest.mark.parametrize(("method", "substeps"), [("modal", 1), ("direct", 1), ("modal", 4)])
def test_rear_wheel_entry_impulse_matches_static_support_slope(method, substeps):
    # A slowly moving pair of forces (quasi-static: v / (2 f1 L) = 1/250, heavy damping): when the rear
    # force reaches the left support, the deck there already has the slope of a simply supported beam
    # under the front force P at a = s, theta_A = P a b (L + b) / (6 EI L), b = L - a (any
    # strength-of-materials text, e.g. Roark's Formulas for Stress and Strain, Table 8.1 case 1e).
    # The rear contact velocity jumps by v * w'(0) = -v theta_A (upward positive, the deck slopes down)
    # and the contact acceleration must hold that jump as an impulse: h * sum(a) over the step.
    force, spacing, speed = 1e5, 5.6, 1.0
    bridge = paper_bridge(damping_ratio=0.5, elements=30)
    # With substeps the impulse is sampled at the output step (its area must not depend on the substeps).
    run = RunSettings(speed=speed, time_step=5e-3, entry_time=0.1, tail_time=0.0, substeps=substeps)
    result = simulate(bridge, _two_forces(force, spacing), SmoothRoad(), run, method=method)
    a, b = spacing, LENGTH - spacing
    theta = force * a * b * (LENGTH + b) / (6.0 * EI * LENGTH)
    expected = -speed * theta
    crossing = run.entry_time + spacing / speed
    k = int(np.searchsorted(result.time, crossing))
    window = slice(k - 3, k + 3)
    h = run.time_step
    impulse = h * float(np.sum(result.contact_acceleration[window, 1]))
    velocity_jump = float(result.contact_velocity[k + 2, 1] - result.contact_velocity[k - 3, 1])
    # 1 %: the residual dynamic response at this speed and damping is ~0.1 % of the static slope.
    assert impulse == pytest.approx(expected, rel=1e-2)
    assert velocity_jump == pytest.approx(expected, rel=1e-2)
    # The front force enters an undeformed deck: no impulse there (what is left over these six samples
    # is the smooth quasi-static acceleration under the load, ~0.1 % of the rear impulse).
    k0 = int(np.searchsorted(result.time, run.entry_time))
    assert abs(h * np.sum(result.contact_acceleration[k0 - 3:k0 + 3, 0])) < 1e-2 * abs(expected)


def test_contact_acceleration_integrates_to_contact_velocity_across_the_deck_ends():
    # Trapezoidal integral of the contact acceleration over +-5 steps around every deck-end crossing vs
    # the change of the contact velocity there (paper truck, smooth road so that only the bridge moves
    # the contact points).  With the end impulses they agree to 2 % of the largest jump (observed
    # <= 1 %, the trapezoidal rule on the smooth part); without them the rear-entry and front-exit
    # increments would miss ~100 % of their jumps.
    bridge = paper_bridge()
    run = RunSettings(speed=20.0, time_step=1e-3, entry_time=0.2, tail_time=0.2)
    result = simulate(bridge, two_axle(), SmoothRoad(), run)
    h = run.time_step
    a, du = result.contact_acceleration, result.contact_velocity
    increments, changes = [], []
    for axle in range(2):
        for x_end in (0.0, LENGTH):
            crossing = run.entry_time + (x_end + result.axle_offsets[axle]) / run.speed
            k = int(np.searchsorted(result.time, crossing))
            increments.append(0.5 * h * np.sum(a[k - 5:k + 5, axle] + a[k - 4:k + 6, axle]))
            changes.append(du[k + 5, axle] - du[k - 5, axle])
    increments, changes = np.array(increments), np.array(changes)
    largest = np.max(np.abs(changes))
    assert largest > 5e-5             # rear entry and front exit: v * slope ~ 1.1e-4 m/s
    assert np.max(np.abs(increments - changes)) < 2e-2 * largest, increments - changes


def test_substeps_integrate_finer_and_sample_at_the_time_step():
    # run.substeps = 5 at 1 ms is the 0.2 ms integration sampled every fifth step: every output but the
    # contact acceleration is that run decimated (same arithmetic: round-off only); the contact
    # acceleration too, except at the deck-end impulses, which are sampled at the output step (their area
    # is checked against the closed form in test_rear_wheel_entry_impulse_matches_static_support_slope), and
    # where a wheel is on an FE node: the Hermite elements' curvature w'' jumps there, and the two runs'
    # sample times differ by round-off (1180 * 1e-3 against 5900 * 2e-4), so each may take either side.
    bridge = paper_bridge()
    coarse = simulate(bridge, two_axle(), SmoothRoad(), RunSettings(speed=20.0, time_step=1e-3, entry_time=0.2,
                                                                     tail_time=0.2, substeps=5))
    fine = simulate(bridge, two_axle(), SmoothRoad(), RunSettings(speed=20.0, time_step=2e-4, entry_time=0.2,
                                                                   tail_time=0.2))
    assert coarse.time.size == (fine.time.size - 1) // 5 + 1
    np.testing.assert_allclose(coarse.time, np.arange(coarse.time.size) * 1e-3, rtol=0, atol=1e-15)
    for name in ("vehicle_acceleration", "vehicle_displacement", "contact_force", "contact_velocity",
                 "suspension_elongation", "bridge_midspan_acceleration"):
        reference = getattr(fine, name)[::5]
        np.testing.assert_allclose(getattr(coarse, name), reference, rtol=0,
                                   atol=1e-10 * np.abs(reference).max(), err_msg=name)
    near_an_end = np.zeros(coarse.time.shape, dtype=bool)
    for axle in range(2):
        for x_end in (0.0, LENGTH):
            crossing = 0.2 + (x_end + coarse.axle_offsets[axle]) / 20.0
            near_an_end |= np.abs(coarse.time - crossing) <= 2e-3
    on_a_node = np.any(np.abs(coarse.axle_position / (LENGTH / bridge.elements)
                              - np.round(coarse.axle_position / (LENGTH / bridge.elements))) < 1e-9, axis=1)
    assert 0 < on_a_node.sum() < 0.1 * on_a_node.size
    near_an_end |= on_a_node
    reference = fine.contact_acceleration[::5]
    np.testing.assert_allclose(coarse.contact_acceleration[~near_an_end], reference[~near_an_end], rtol=0,
                               atol=1e-10 * np.abs(reference).max())


def test_substeps_must_be_a_positive_integer():
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="substeps must be an integer >= 1"):
            RunSettings(speed=20.0, time_step=1e-3, substeps=bad)


@pytest.mark.parametrize("speed", [20.0, 19.3])
def test_the_road_under_the_axles_is_the_road_at_their_positions(speed):
    # At 20 m/s and 0.1 ms every axle of the tractor-semitrailer lies a whole number of integration steps
    # behind the front one, and the road is evaluated once on the front axle's path; at 19.3 m/s they do
    # not, and each axle's positions are evaluated. Either way: the road's own values at the positions,
    # to round-off (a 1e-14 m shift of a position moves r'' by about 1e-13 of its largest).
    from vbitools.simulation.coupled import _Setup
    from vbitools.physics.vehicles import tractor_semitrailer

    bridge = BridgeModel(length=30.0, mass_per_length=36000.0, flexural_rigidity=205e9, elements=10)
    road = iso8608_road("A", seed=1)
    setup = _Setup.build(bridge, tractor_semitrailer(), road,
                         RunSettings(speed=speed, time_step=1e-3, entry_time=0.5, tail_time=0.0, substeps=10))
    for got, expected in zip((setup.road, setup.road_slope, setup.road_curvature), road.evaluate(setup.position)):
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-11 * np.max(np.abs(expected)))
