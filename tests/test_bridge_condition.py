"""Damage and temperature in the bridge model, against independent solutions of the beam.

The reference for local damage is the exact solution of a simply supported
Euler-Bernoulli beam made of uniform segments (the stepped beam): in each
segment w'''' = (m w^2 / EI) w is integrated exactly by the matrix exponential
of its first-order form, and w, w', EI w'' and EI w''' are continuous at the
steps; a natural frequency is a root of the 2 x 2 determinant left by the
support conditions w = EI w'' = 0 at both ends. No finite elements enter it.
"""

import numpy as np
import pytest
import scipy.linalg
import scipy.optimize

from vbitools.physics.bridge import MODULUS_TEMPERATURE_COEFFICIENT, BridgeModel, Damage
from vbitools.cli import main
from vbitools.pipeline.scenario import load_scenario

LENGTH, MASS, EI = 30.0, 36e3, 205e9   # the paper's bridge: 30 m, 36 t/m, 205 GN m^2


def stepped_beam_frequencies(segments, mass_per_length, guesses):
    """Natural frequencies (Hz) of a simply supported beam of uniform segments [(length m, EI N m^2), ...]."""
    def determinant(omega):
        transfer = np.eye(4)
        for length, rigidity in segments:
            companion = np.zeros((4, 4))
            companion[0, 1] = companion[1, 2] = companion[2, 3] = 1.0
            companion[3, 0] = mass_per_length * omega ** 2 / rigidity
            scale = np.diag([1.0, 1.0, rigidity, rigidity])        # (w, w', w'', w''') -> (w, w', M, V)
            transfer = scale @ scipy.linalg.expm(companion * length) @ np.linalg.inv(scale) @ transfer
        return np.linalg.det(transfer[np.ix_([0, 2], [1, 3])])     # w(L), M(L) from w'(0), V(0)

    return np.array([scipy.optimize.brentq(determinant, 2 * np.pi * 0.97 * f, 2 * np.pi * 1.03 * f,
                                           xtol=1e-12) / (2 * np.pi) for f in guesses])


def bridge(**kwargs):
    return BridgeModel(length=LENGTH, mass_per_length=MASS, flexural_rigidity=EI, **kwargs)


def test_the_stepped_beam_reference_gives_the_closed_form_of_the_uniform_beam():
    # f_n = n^2 pi / (2 L^2) sqrt(EI / m): the reference itself, checked against the closed form.
    closed = np.arange(1, 4) ** 2 * np.pi / (2 * LENGTH ** 2) * np.sqrt(EI / MASS)
    np.testing.assert_allclose(stepped_beam_frequencies([(LENGTH, EI)], MASS, closed * 1.01), closed, rtol=1e-9)


def test_a_local_stiffness_loss_against_the_exact_stepped_beam():
    # 10 % of EI lost over 10 % of the span at mid-span (the monitoring target case).
    zone = Damage(position=15.0, length=3.0, stiffness_loss=0.1)
    exact = stepped_beam_frequencies([(13.5, EI), (3.0, 0.9 * EI), (13.5, EI)], MASS, bridge().natural_frequencies(3))
    # Zone ends on nodes (0.5 m elements): only the Hermite elements' discretisation error remains, which
    # for the undamaged beam at this mesh is below 1e-6 for the first three modes (h^4 convergence).
    on_nodes = bridge(elements=60, damage=(zone,)).natural_frequencies(3)
    np.testing.assert_allclose(on_nodes, exact, rtol=2e-6)
    # Zone ends inside elements (1 m elements): the rigidity is averaged over the element, an approximation
    # of about 4e-4 here, still a small part of the change it must resolve (1.1 % for f1, 1 % for f3).
    smeared = bridge(elements=30, damage=(zone,)).natural_frequencies(3)
    np.testing.assert_allclose(smeared, exact, rtol=1e-3)
    healthy = bridge(elements=30).natural_frequencies(3)
    change, exact_change = smeared / healthy - 1, exact / healthy - 1
    assert exact_change[0] == pytest.approx(-0.0106, abs=5e-4)
    np.testing.assert_allclose(change[[0, 2]], exact_change[[0, 2]], rtol=0.1)
    # Mode 2 has a node at mid-span: its curvature is small there and it hardly changes.
    assert abs(exact_change[1]) < 0.1 * abs(exact_change[0])


def test_a_loss_over_the_whole_span_scales_every_frequency_by_the_root_of_the_rigidity():
    # f ~ sqrt(EI): losing a fraction d everywhere multiplies every frequency by sqrt(1 - d).
    damaged = bridge(damage=(Damage(position=15.0, length=30.0, stiffness_loss=0.19),)).natural_frequencies(4)
    np.testing.assert_allclose(damaged / bridge().natural_frequencies(4), np.sqrt(0.81), rtol=1e-10)


def test_overlapping_zones_multiply_their_remaining_rigidity():
    zones = (Damage(15.0, 30.0, 0.1), Damage(15.0, 30.0, 0.2))
    np.testing.assert_allclose(bridge(damage=zones).element_rigidity, EI * 0.9 * 0.8, rtol=1e-15)


@pytest.mark.parametrize("temperature", [-10.0, 20.0, 35.0])
def test_temperature_scales_the_modulus_linearly(temperature):
    # E(T) = E(T_ref) (1 + c (T - T_ref)) and f ~ sqrt(E).
    factor = 1.0 + MODULUS_TEMPERATURE_COEFFICIENT * (temperature - 20.0)
    ratio = bridge(temperature=temperature).natural_frequencies(3) / bridge().natural_frequencies(3)
    np.testing.assert_allclose(ratio, np.sqrt(factor), rtol=1e-10)
    own = bridge(temperature=temperature, modulus_temperature_coefficient=-0.01, reference_temperature=0.0)
    np.testing.assert_allclose(own.natural_frequencies(1) / bridge().natural_frequencies(1),
                               np.sqrt(1.0 - 0.01 * temperature), rtol=1e-10)


@pytest.mark.parametrize("kwargs, message", [
    ({"damage": (Damage(29.0, 3.0, 0.1),)}, "beyond the bridge"),
    ({"damage": ("crack",)}, "damage\\[0\\] must be a Damage"),
    ({"temperature": 400.0}, "leaves no stiffness"),
    ({"temperature": "20"}, "temperature"),
])
def test_bad_damage_or_temperature_is_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        bridge(**kwargs)


@pytest.mark.parametrize("loss", [1.0, -0.1, float("nan")])
def test_a_stiffness_loss_outside_zero_to_one_is_refused(loss):
    with pytest.raises(ValueError, match="stiffness_loss"):
        Damage(position=15.0, length=3.0, stiffness_loss=loss)


def test_scenario_keys_reach_the_model_and_the_simulation(tmp_path, capsys):
    overrides = ["bridge.damage=[{position = 15.0, length = 3.0, stiffness_loss = 0.1}]", "bridge.elements=60",
                 "bridge.temperature=5.0"]
    model = load_scenario("paper-two-axle", overrides).bridge_model()
    expected = stepped_beam_frequencies([(13.5, EI), (3.0, 0.9 * EI), (13.5, EI)], MASS,
                                        bridge().natural_frequencies(2)) * np.sqrt(1.0 + 15.0 * 0.004)
    np.testing.assert_allclose(model.natural_frequencies(2), expected, rtol=2e-6)
    out = tmp_path / "run.npz"
    assert main(["simulate", "paper-two-axle", "--set", "run.entry_time=0.2", "--out", str(out)]
                + [item for override in overrides for item in ("--set", override)]) == 0
    with np.load(out) as run:
        np.testing.assert_allclose(run["bridge_frequencies"][:2], expected, rtol=2e-6)


@pytest.mark.parametrize("override, message", [
    ("bridge.damage=[{position = 15.0, length = 3.0, loss = 0.1}]", "unknown key(s) loss; missing stiffness_loss"),
    ("bridge.damage=[{position = 15.0, length = 3.0, stiffness_loss = 'x'}]", "stiffness_loss must be a number"),
    ("bridge.damage=[{position = 15.0, length = 3.0, stiffness_loss = 1.5}]", "must lie in [0, 1)"),
    ("bridge.damage=[1.0]", "bridge.damage"),
])
def test_bad_damage_in_a_scenario_is_one_line_and_writes_nothing(tmp_path, capsys, override, message):
    out = tmp_path / "run.npz"
    assert main(["simulate", "paper-two-axle", "--set", override, "--out", str(out)]) == 2
    error = capsys.readouterr().err.strip()
    assert len(error.splitlines()) == 1 and message in error and not out.exists()
