"""The bridge-aware likelihood identification (vbitools.identification.likelihood)."""

import json
import math

import numpy as np
import pytest
import scipy.stats

import vbitools.identification.likelihood as bl
import vbitools.pipeline.identify as identify_pipeline
from vbitools.cli import main
from vbitools.pipeline.scenario import load_scenario

# Finite-element frequencies of the paper bridge, Hz (tests/test_identification.py).
F1, F2 = 4.164885668791712, 16.659563517010813
# The recordings of the targets: 1 s before the bridge, 0.3 s after it, integrated at 0.1 ms.
RECORDING = ["run.substeps=10", "run.entry_time=1.0", "run.tail_time=0.3"]


def _scenario(noise, seed=1, speed=20.0):
    return load_scenario("paper-two-axle", RECORDING + [f"sensors.noise={noise}", f"road.seed={seed}",
                                                        f"sensors.seed={seed}", f"run.speed={speed}"])


def _fit(runs, scenario, modes=1, **options):
    return bl.fit_bridge_likelihood(runs, vehicle_model=scenario.vehicle_model(), channels=runs[0]["channels"],
                                    noise_std=runs[0]["noise_std"], reference_frequencies=[F1, F2][:modes],
                                    mass_per_length=36000.0, **options)


def _passes(scenario, passes=1):
    return identify_pipeline.scenario_passes(scenario, passes=passes)


@pytest.fixture(scope="module")
def noisy_pass():
    scenario = _scenario(0.005)
    return scenario, _passes(scenario)


def test_simply_supported_shapes_are_sines_and_vanish_off_the_span():
    shape = bl.simply_supported_shapes(30.0, 2)[1]
    x = np.array([-1.0, 0.0, 7.5, 15.0, 31.0])
    assert shape(x) == pytest.approx([0.0, 0.0, 1.0, 0.0, 0.0], abs=1e-12)
    assert shape(x, 1) == pytest.approx([0.0, 2 * math.pi / 30, 0.0, -2 * math.pi / 30, 0.0], abs=1e-12)


def test_measurement_map_reproduces_the_simulated_channels():
    # The model's outputs from the simulator's own states (vehicle DOFs, road before the bridge) must be the
    # simulated channels: both evaluate Eq. 1 and Psi [u_v; u_cp] -- to round-off (1e-9 relative).
    from vbitools.simulation.coupled import simulate

    scenario = load_scenario("paper-two-axle", ["run.entry_time=1.0", "run.tail_time=0.0", "run.speed=25.0"])
    sim = simulate(scenario.bridge_model(), scenario.vehicle_model(), scenario.road_profile(),
                   scenario.run_settings())
    channels = ("body_acceleration", "pitch_acceleration", "axle0_acceleration", "axle1_acceleration",
                "suspension0_elongation", "suspension1_elongation")
    step = 4                                          # every 4th sample: a 4 ms model grid
    h = step * sim.time_step
    st = bl._structure(scenario.vehicle_model(), channels, 2, h, sim.speed, sim.axle_offsets, 1.0, 1.0)
    clean = np.column_stack([sim.vehicle_acceleration, sim.suspension_elongation])
    n_v = st.n_v
    for k in (300, 600, 900):            # samples of 1 ms; the rear axle's delay is 224; the bridge starts at 1000
        grid = bl._grid(st, bl.simply_supported_shapes(30.0, 2), sim.axle_position[[k]], sim.speed, h)
        state = np.zeros(st.n_state)
        state[:n_v], state[n_v:2 * n_v] = sim.vehicle_displacement[k], sim.vehicle_velocity[k]
        for lag in range((st.n_state - st.n_head) // 2 + 1):
            a, b = st.lag(lag)
            state[a] = sim.road_elevation[k + step * (1 - lag), 0]
            state[b] = sim.contact_velocity[k + step * (1 - lag), 0]
        assert grid.H[0] @ state == pytest.approx(clean[k], rel=1e-9, abs=1e-12)


def test_three_passes_at_two_percent_noise_find_f1():
    # Reduced form of the 2 % target (20 passes): three passes share one covariance recursion. The bound is
    # about 0.85 % for one pass and 0.24 % for three (measured); 1 % is four of the latter.
    scenario = _scenario(0.02, seed=7)
    fit = _fit(_passes(scenario, 3), scenario, search_band=0.1, scan_points=9)
    assert fit.sound[0] and fit.frequencies[0] == pytest.approx(F1, rel=0.01)


def test_one_pass_at_ten_metres_per_second_and_one_percent_finds_f1():
    # Reduced form of the 10 m/s target (one pass at 1 %, f1 within 1 %): the same, first mode only.
    scenario = _scenario(0.01, seed=3, speed=10.0)
    fit = _fit(_passes(scenario), scenario, search_band=0.1, scan_points=9)
    assert fit.sound[0] and fit.frequencies[0] == pytest.approx(F1, rel=0.01)


def test_per_pass_log_likelihoods_of_a_shared_recursion_are_those_of_each_pass_alone(noisy_pass):
    # Two passes share one covariance recursion (same positions and missing samples); the log-likelihood of
    # each must be the one of its own set-up, and their sum the total -- to round-off (the Kalman recursion
    # with one or two data columns).
    scenario, runs = noisy_pass
    rng = np.random.default_rng(3)
    other = runs[0]["measurements"] + rng.standard_normal(runs[0]["measurements"].shape) * runs[0]["noise_std"]
    second = dict(runs[0], measurements=other)                                       # other data, same positions
    # floor 0: the noise scale is the sensors' alone, the same for both (the shared recursion uses their mean)
    passes = [bl.prepare_pass(item, decimation=20, noise_std=runs[0]["noise_std"], floor=0.0)
              for item in (runs[0], second)]
    corner = 2 * math.pi / (4.0 * passes[0].time_step)
    shapes, mass = bl.simply_supported_shapes(30.0, 1), [36000.0 * 15.0]

    def setup(members):
        return bl._setup(members, scenario.vehicle_model(), tuple(runs[0]["channels"]), shapes, mass, corner, 16e-6)

    joint = setup(passes)
    assert len(joint.groups) == 1
    each = bl.log_likelihood(joint, [F1], [0.02], per_pass=True)
    alone = [bl.log_likelihood(setup([p]), [F1], [0.02]) for p in passes]
    assert each == pytest.approx(alone, rel=1e-9)
    assert bl.log_likelihood(joint, [F1], [0.02]) == pytest.approx(sum(alone), rel=1e-9)
    assert each[0] != pytest.approx(each[1], rel=1e-3)            # the passes' own values, not one shared


def _two_lobes(heights):
    """Per-pass log-likelihoods of two Gaussian lobes at 10 and 12 (width 0.2): pass i peaks heights[i] higher
    at 10 than at 12 (the damping argument is ignored). Returns ll(f, z) -> sum and its per-pass memo."""
    heights = np.asarray(heights, float)
    memo = {}

    def ll(f, z, active=True):
        each = (heights * np.exp(-0.5 * ((f - 10.0) / 0.2) ** 2) + 5.0 * np.exp(-0.5 * ((f - 12.0) / 0.2) ** 2)
                - 5.0)
        memo[(float(f), float(z), bool(active))] = each
        return float(np.sum(each))
    return ll, memo


@pytest.mark.parametrize("spread, ambiguous", [(0.1, False), (20.0, True)])
def test_a_rival_lobe_is_ruled_out_only_beyond_the_scatter_of_the_passes(spread, ambiguous):
    # Twenty passes prefer the lobe at 10 over the one at 12 by 2 (l_10 - l_12) = 2 (h_i - 5), on average 2.
    # Consistent passes (spread 0.1): t = 2 / (0.2 / sqrt(20)) ~ 45, the rival is ruled out. Scattered passes
    # (spread 20, the mean the same): t ~ 2 / (40 / sqrt(20)) ~ 0.2, far below t_0.99(19) = 2.54: ambiguous,
    # though the summed 2 x log-likelihood gap (40) is far beyond the absolute rule's 2 ln(1/p) = 9.2.
    rng = np.random.default_rng(5)
    noise = rng.standard_normal(20)
    heights = 6.0 + spread * (noise - noise.mean()) / noise.std(ddof=1)
    ll, memo = _two_lobes(heights)
    grid = np.linspace(9.0, 13.0, 21)
    values = np.array([ll(g, bl._START_DAMPING) for g in grid])
    f, z, best, rival, t = bl._rival_lobes(ll, memo, grid, values, grid[5], bl._START_DAMPING, values[5],
                                           grid[1] - grid[0], 9.0, 13.0, 0.5, 0.01, 20)
    assert f == pytest.approx(10.0, abs=1e-6)                       # the best lobe stays the best
    assert 2 * (best - rival) == pytest.approx(2 * 20.0, rel=1e-3)
    assert (t < scipy.stats.t.ppf(0.99, 19)) == ambiguous


def test_a_rival_lobe_that_climbs_above_the_best_becomes_the_best():
    # Started on the lower lobe (12; every pass 1 lower there than at 10), the comparison climbs the lobe at 10,
    # finds it higher, and moves there: the reported maximum is the band's, the lobe at 12 its rival.
    ll, memo = _two_lobes(np.full(20, 6.0))
    grid = np.linspace(9.0, 13.0, 21)
    values = np.array([ll(g, bl._START_DAMPING) for g in grid])
    f, z, best, rival, t = bl._rival_lobes(ll, memo, grid, values, grid[15], bl._START_DAMPING, values[15],
                                           grid[1] - grid[0], 9.0, 13.0, 0.5, 0.01, 20)
    assert f == pytest.approx(10.0, abs=1e-3) and 2 * (best - rival) == pytest.approx(2 * 20.0, rel=1e-3)


@pytest.mark.slow
def test_five_passes_judge_the_rival_lobes_of_f1_by_their_scatter(noisy_pass):
    # Five recordings of one crossing with independent sensor noise (0.5 %): from five passes on the fit compares
    # the lobes by the passes' paired t test. f1 is sharp there (one pass: std 0.3 %), every pass prefers it by
    # far, so the rivals are ruled out (t beyond t_0.99(4) = 3.75) and f1 is reported. Slow (several seconds);
    # the comparison itself is checked in the default run on known lobes (the tests above).
    scenario, runs = noisy_pass
    rng = np.random.default_rng(11)
    passes = [dict(runs[0], measurements=runs[0]["measurements"]
                   + rng.standard_normal(runs[0]["measurements"].shape) * runs[0]["noise_std"]) for _ in range(5)]
    fit = _fit(passes, scenario, search_band=0.06, scan_points=5)
    assert np.isfinite(fit.rival_statistic[0]) and fit.rival_statistic[0] > scipy.stats.t.ppf(0.99, 4)
    assert fit.sound[0] and fit.frequencies[0] == pytest.approx(F1, rel=0.01)


def test_a_mode_outside_its_band_is_not_reported(noisy_pass):
    # The first mode searched in 2.5 Hz +- 10 %: the bridge has no mode there; the fit ends on a band edge or
    # fails the test, and is reported as not found rather than as a frequency.
    scenario, runs = noisy_pass
    result = bl.identify_bridge_likelihood(runs, vehicle_model=scenario.vehicle_model(),
                                           channels=runs[0]["channels"], noise_std=runs[0]["noise_std"], modes=1,
                                           reference_frequencies=[2.5], mass_per_length=36000.0, search_band=0.1)
    assert np.isnan(result.identified_hz[0]) and result.passes_used[0] == 0


def test_registry_names_and_unknown_method():
    assert identify_pipeline.identification_method_names() == ("moving-observer", "likelihood")
    assert identify_pipeline.DEFAULT_IDENTIFICATION_METHOD == "moving-observer"
    with pytest.raises(ValueError, match="not registered"):
        identify_pipeline.identification_method("nope")


def test_identify_method_likelihood_json(capsys):
    assert main(["identify", "paper-two-axle", "--method", "likelihood", "--modes", "1", "--json",
                 *[item for setting in RECORDING + ["sensors.noise=0.005"] for item in ("--set", setting)]]) == 0
    document = json.loads(capsys.readouterr().out)
    assert document["method"] == "likelihood" and document["passes_run"] == 1
    for key in ("identified_hz", "bridge_frequencies_hz", "uncertainty_hz", "spread_hz", "raw_peaks_hz"):
        assert key in document
    # The reduced form of the 0.5 % target (3 passes, f1 within 1 %): one pass, the first mode. Measured:
    # error 0.08 %, Cramer-Rao std 0.32 %; 1 % is three of those standard deviations.
    assert document["identified_hz"][0] == pytest.approx(F1, rel=0.01)
    assert abs(document["identified_hz"][0] - F1) <= 3 * document["uncertainty_hz"][0]


def test_identify_rejects_an_unknown_method(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["identify", "paper-two-axle", "--method", "nope"])
    assert stop.value.code == 2


# ---------------------------------------------------------------------------
# The targets, full Monte-Carlo (slow)
# ---------------------------------------------------------------------------


def _trials(noise, passes, trials, speed=20.0, modes=2):
    out = []
    for trial in range(trials):
        scenario = _scenario(noise, seed=1 + 100 * trial, speed=speed)
        runs = identify_pipeline.scenario_passes(scenario, passes=passes)
        out.append(_fit(runs, scenario, modes=modes))
    return out


def _share_within(fits, mode, reference, tolerance):
    return np.mean([fit.sound[mode] and abs(fit.frequencies[mode] / reference - 1) <= tolerance for fit in fits])


@pytest.mark.slow
def test_target_two_percent_noise_twenty_passes():
    # f1 meets the target; a reported f2 must not be confidently wrong (see the 0.5 % test). The trial of seed
    # 101 has its global maximum on a rival lobe, f2 = 15.59 Hz (-6.4 %); the passes' paired test of the lobes
    # (t = 0.3 against 2.54) makes it not found (docs/analysis.md).
    fits = _trials(0.02, 20, 6)
    assert _share_within(fits, 0, F1, 0.01) >= 0.9
    for fit in fits:
        if fit.sound[1]:
            assert abs(fit.frequencies[1] - F2) <= 3 * fit.frequency_std[1]


@pytest.mark.slow
def test_target_half_percent_noise_three_passes():
    # f1 meets the target. f2 does not (docs/analysis.md: its band holds rival lobes nearly as likely, and the
    # fit then reports it as not found); what must hold is that a reported f2 is not confidently wrong.
    fits = _trials(0.005, 3, 10)
    assert _share_within(fits, 0, F1, 0.01) >= 0.9
    for fit in fits:
        if fit.sound[1]:
            assert abs(fit.frequencies[1] - F2) <= 3 * fit.frequency_std[1]


@pytest.mark.slow
def test_target_ten_metres_per_second_one_pass_one_percent():
    # f1 meets the target; f2 is not identifiable there (docs/analysis.md): it must then not be reported
    # with a confident wrong value -- every reported f2 within three of its standard deviations.
    fits = _trials(0.01, 1, 10, speed=10.0)
    assert _share_within(fits, 0, F1, 0.01) >= 0.9
    for fit in fits:
        if fit.sound[1]:
            assert abs(fit.frequencies[1] - F2) <= 3 * fit.frequency_std[1]


@pytest.mark.slow
def test_coverage_of_the_cramer_rao_std():
    fits = _trials(0.02, 1, 20, modes=1)
    reported = [fit for fit in fits if fit.sound[0]]
    covered = [abs(fit.frequencies[0] - F1) <= 2 * fit.frequency_std[0] for fit in reported]
    assert len(reported) >= 10 and np.mean(covered) >= 0.9
