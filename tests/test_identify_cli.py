"""The ``vbitools identify`` command (bridge-frequency identification issue)."""

import json

import pytest
from cli_checks import user_error

from vbitools.cli import main
from vbitools.pipeline.scenario import load_scenario

# Finite-element frequencies of the paper bridge, Hz (tests/test_identification.py).
F1, F2 = 4.164885668791712, 16.659563517010813


def test_identify_json_prints_the_identified_and_fe_frequencies(capsys):
    # aks with the paper's fixed variances (its own default, "auto", would tune them: slower)
    assert main(["identify", "paper-two-axle", "--json", "--estimator", "aks", "--set", "estimator.input_variance=1e6",
                 "--set", "estimator.state_variance=4e-11"]) == 0
    document = json.loads(capsys.readouterr().out)
    for key in ("identified_hz", "bridge_frequencies_hz", "uncertainty_hz", "spread_hz", "raw_peaks_hz"):
        assert key in document
    assert document["bridge_frequencies_hz"][:2] == pytest.approx([F1, F2], rel=1e-12)
    # Issue targets for one noise-free pass at 72 km/h: 3 % and 2 %.
    assert document["identified_hz"][0] == pytest.approx(F1, rel=0.03)
    assert document["identified_hz"][1] == pytest.approx(F2, rel=0.02)
    assert document["estimator"] == "aks" and document["passes_run"] == 1


def test_identify_writes_table_json_and_figure(tmp_path, capsys):
    out = tmp_path / "ident"
    assert main(["identify", "paper-two-axle", "--passes", "2", "--modes", "2", "--speeds", "20", "15",
                 "--out", str(out)]) == 0
    table = capsys.readouterr().out
    assert "identified (Hz)" in table and "FE (Hz)" in table
    document = json.loads((out / "identification.json").read_text())
    assert document["speeds"] == [20.0, 15.0] and len(document["passes"]) == 2
    assert document["spread_hz"][0] is not None
    assert (out / "identification_spectrum.png").stat().st_size > 0


@pytest.mark.parametrize("argv, fragment", [
    (["identify", "paper-two-axle", "--passes", "0"], "--passes"),
    (["identify", "paper-sprung-mass", "--json"], "two axles"),
    (["identify", "paper-two-axle", "--estimator", "nope"], "invalid choice"),
])
def test_identify_user_mistakes_give_one_line_and_status_2(argv, fragment, capsys):
    user_error(capsys, argv, fragment)


@pytest.mark.parametrize("supports", [
    "[{position = 0.0, kind = 'spring', stiffness = 1e9}, {position = 30.0, kind = 'pinned'}]",
    "[{position = 0.0, kind = 'pinned'}, {position = 24.0, kind = 'pinned'}]",
])
def test_identify_refuses_supports_its_fit_does_not_model_before_simulating(tmp_path, capsys, monkeypatch,
                                                                          supports):
    # The moving-observer fit models the deck ends by the slope impulses of a deck end held vertically:
    # a spring support or a free overhang at an end (the contact displacement jumps there) is refused at
    # once (the simulation must not start), with the supports named.
    def no_simulation(*args, **kwargs):
        raise AssertionError("simulated although the bridge was refused first")

    monkeypatch.setattr("vbitools.pipeline.estimate.simulate", no_simulation)   # where the pipeline calls it
    status = main(["identify", "paper-two-axle", "--set", f"bridge.supports={supports}", "--out", str(tmp_path)])
    error = capsys.readouterr().err.strip()
    assert status == 2 and len(error.splitlines()) == 1
    assert "both deck ends pinned or fixed" in error and "bridge.supports (" in error


def test_explicit_pins_at_both_ends_are_the_simply_supported_span():
    from vbitools.identification.moving_observer import check_simply_supported
    from vbitools.physics.mode_shapes import bridge_mode_shapes

    bridge = load_scenario("paper-two-axle", [
        "bridge.supports=[{position = 30.0, kind = 'pinned'}, {position = 0.0, kind = 'pinned'}]"]).bridge_model()
    check_simply_supported(bridge)          # the former name still answers
    assert bridge_mode_shapes(bridge).source == "sine"
