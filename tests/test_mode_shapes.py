"""Mode shapes of the moving-observer fit (vbitools.physics.mode_shapes) and a fixed-fixed span identified with its own.

References used below:

* Blevins, R. D. (1979) *Formulas for Natural Frequency and Mode Shape*, Table 8-1, clamped-clamped beam:
  phi(x) = cosh(b x) - cos(b x) - s (sinh(b x) - sin(b x)), s = (cosh bL - cos bL) / (sinh bL - sin bL),
  b L = 4.73004074, 7.85320462, 10.9956078, f = (b L)^2 / (2 pi L^2) sqrt(EI / m); int_0^L phi^2 dx = L.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from vbitools.physics.bridge import BridgeModel, Support
from vbitools.errors import ParameterError
from vbitools.physics.mode_shapes import ModeShapes, bridge_mode_shapes, simply_supported_shapes

LENGTH, MASS, EI = 30.0, 36000.0, 205e9
BETA_L = (4.730040745, 7.853204624, 10.995607838)
FIXED = (Support(0.0, "fixed"), Support(LENGTH, "fixed"))


def clamped_clamped(n: int, x: np.ndarray):
    """Blevins' clamped-clamped shape n scaled to int phi^2 dx = L / 2, and its two x-derivatives."""
    beta = BETA_L[n - 1] / LENGTH
    bl = BETA_L[n - 1]
    s = (math.cosh(bl) - math.cos(bl)) / (math.sinh(bl) - math.sin(bl))
    bx = beta * x
    scale = 1.0 / math.sqrt(2.0)
    phi = np.cosh(bx) - np.cos(bx) - s * (np.sinh(bx) - np.sin(bx))
    dphi = beta * (np.sinh(bx) + np.sin(bx) - s * (np.cosh(bx) - np.cos(bx)))
    ddphi = beta ** 2 * (np.cosh(bx) + np.cos(bx) - s * (np.sinh(bx) + np.sin(bx)))
    return scale * phi, scale * dphi, scale * ddphi


@pytest.mark.parametrize("n", [1, 2, 3])
def test_fixed_fixed_finite_element_shapes_are_the_clamped_clamped_beam(n):
    # 30 Hermite elements, element length h: the shape interpolated by the element cubics differs from
    # the continuum one by O((b h)^4) in phi, O((b h)^3) in phi' and O((b h)^2) in phi'' (interpolation
    # error of a cubic); b h = 0.16-0.37 for modes 1-3, so (b h)^2 / 12 = 0.2-1.1 % is the curvature's
    # scale and 10 times less the slope's.  Observed: phi 1e-6-2.5e-5, phi' 5e-5-4e-4, phi'' 0.16-0.84 %.
    shapes = bridge_mode_shapes(BridgeModel(LENGTH, MASS, EI, supports=FIXED))
    assert shapes.source == "finite-element"
    x = np.linspace(0.0, LENGTH, 2001)
    bh = BETA_L[n - 1] / 30
    reference = clamped_clamped(n, x)
    for order, (value, exact) in enumerate(zip(shapes.evaluate(n, x), reference)):
        tolerance = {0: 1e-3, 1: bh ** 2 / 12, 2: bh ** 2 / 4}[order]
        assert np.max(np.abs(value - exact)) <= tolerance * np.max(np.abs(exact)), order
    # Same normalisation as the sines: int phi^2 dx = L / 2.
    assert np.trapezoid(shapes.evaluate(n, x)[0] ** 2, x) == pytest.approx(LENGTH / 2, rel=1e-4)
    # A clamped end has no slope: the deck-end impulses vanish.
    assert shapes.end_slopes(n) == pytest.approx((0.0, 0.0), abs=1e-9)


def test_the_simply_supported_span_uses_the_exact_sines_and_its_fe_shapes_agree():
    # Pinned at both ends only, no damage: the closed form; the FE eigenvectors of the same span agree
    # with it to the Hermite interpolation error (phi'' to (n pi h / L)^2 / 12 = 1 % for n = 3).
    bridge = BridgeModel(LENGTH, MASS, EI)
    assert bridge_mode_shapes(bridge).source == "sine"
    fe = ModeShapes(LENGTH, "finite-element", bridge)
    sine = simply_supported_shapes(LENGTH)
    x = np.linspace(-1.0, LENGTH + 1.0, 1501)
    for n in (1, 2, 3):
        k = n * math.pi / LENGTH
        for order, (a, b) in enumerate(zip(fe.evaluate(n, x), sine.evaluate(n, x))):
            assert np.max(np.abs(a - b)) <= (1e-4, 1e-3 * k, (k * LENGTH / 30) ** 2 / 12 * k * k)[order]
        assert fe.end_slopes(n) == pytest.approx(sine.end_slopes(n), rel=1e-3)
        assert fe.wavenumber(n) == pytest.approx(k, rel=1e-3)
    # Damage changes the shapes: the FE shapes are used.
    from vbitools.physics.bridge import Damage

    assert bridge_mode_shapes(BridgeModel(LENGTH, MASS, EI, damage=(Damage(10.0, 2.0, 0.3),))).source \
        == "finite-element"


@pytest.mark.parametrize("supports, end", [
    ((Support(0.0, "spring", 1e9), Support(LENGTH, "pinned")), "0 m"),
    ((Support(0.0, "pinned"), Support(24.0, "pinned")), "30 m"),
])
def test_a_deck_end_that_moves_is_refused_naming_it(supports, end):
    with pytest.raises(ParameterError, match=f"end at {end} free to move"):
        bridge_mode_shapes(BridgeModel(LENGTH, MASS, EI, supports=supports))


@pytest.fixture(scope="module")
def fixed_fixed_crossing():
    # Noise-free crossing of the fixed-fixed span; a short record (1 s before entry, the smoother's
    # start-up, and 0.5 s after exit) keeps it fast: the fit's window is the rear wheel's crossing.
    from vbitools.pipeline.scenario import load_scenario
    from vbitools.pipeline.estimate import run_estimation

    supports = "[{position = 0.0, kind = 'fixed'}, {position = 30.0, kind = 'fixed'}]"
    return run_estimation(load_scenario("paper-two-axle", [f"bridge.supports={supports}", "run.entry_time=1.0",
                                                           "run.tail_time=0.5"]), method="aks")


def test_a_fixed_fixed_crossing_is_identified_with_its_own_mode_shapes(fixed_fixed_crossing):
    from vbitools.identification.moving_observer import estimated_axle_forces, identify_bridge_frequencies

    outcome = fixed_fixed_crossing
    fe = outcome.scenario.bridge_model().natural_frequencies(2)
    # Blevins' clamped-clamped frequencies, to the FE discretisation error (30 elements: < 1e-4).
    closed = [(bl / LENGTH) ** 2 * math.sqrt(EI / MASS) / (2 * math.pi) for bl in BETA_L[:2]]
    np.testing.assert_allclose(fe, closed, rtol=1e-4)
    own = identify_bridge_frequencies(outcome, modes=2)
    # Targets 1 % and 2 % (the simply supported span's); observed +0.11 % and +0.01 %.
    assert own.identified_hz[0] == pytest.approx(fe[0], rel=0.01)
    assert own.identified_hz[1] == pytest.approx(fe[1], rel=0.02)
    # The same record fitted with the sines of a simply supported span (the parts, without the scenario):
    # the shapes are wrong, and the misfit shows it -- about 0.3 of the record against 0.03 with its own.
    simulation = outcome.simulation
    forces = estimated_axle_forces(outcome.model, outcome.result, simulation.static_axle_loads)
    sines = identify_bridge_frequencies(time=simulation.time, estimate=outcome.result.input_estimate,
                                        simulation=simulation, axle_forces=forces, bridge_length=LENGTH, modes=2)
    assert own.relative_residual < 0.1 < sines.relative_residual


def test_two_equal_continuous_spans_have_the_single_span_mode_first():
    # Pinned at 0, L/2 and L: the first mode is the simply supported mode of each half, in anti-phase,
    # sin(2 pi x / L) (already normalised to int phi^2 = L/2), at the frequency of a 15 m span, i.e. the
    # 30 m span's second, 16.66 Hz (Blevins Table 8-1).  Hermite interpolation error as above (2 pi h / L
    # = 0.21: phi'' to 0.4 %).
    supports = (Support(0.0, "pinned"), Support(LENGTH / 2, "pinned"), Support(LENGTH, "pinned"))
    bridge = BridgeModel(LENGTH, MASS, EI, supports=supports)
    shapes = bridge_mode_shapes(bridge)
    assert shapes.source == "finite-element"
    k = 2 * math.pi / LENGTH
    assert bridge.natural_frequencies(1)[0] == pytest.approx(k ** 2 * math.sqrt(EI / MASS) / (2 * math.pi), rel=1e-4)
    x = np.linspace(0.0, LENGTH, 1201)
    phi, dphi, ddphi = shapes.evaluate(1, x)
    assert np.max(np.abs(phi - np.sin(k * x))) <= 1e-4
    assert np.max(np.abs(ddphi + k * k * np.sin(k * x))) <= (k * LENGTH / 30) ** 2 / 12 * k * k
    # The interior support has a slope but no jump; the deck ends have the sine's slopes.
    assert shapes.end_slopes(1) == pytest.approx((k, k), rel=1e-3)
