"""Figures of the bridge-frequency identification (vbitools.plotting additions)."""

import numpy as np
import pytest

from vbitools.plotting import plot_identification, plot_identification_study


@pytest.fixture(scope="module")
def identification():
    from vbitools.identification.moving_observer import identify_bridge_frequencies
    from vbitools.pipeline.scenario import load_scenario
    from vbitools.pipeline.estimate import run_estimation

    return identify_bridge_frequencies(run_estimation(load_scenario("paper-two-axle"), method="aks"), modes=2)


def test_identification_figure_marks_fe_and_identified_frequencies(identification, tmp_path):
    path = tmp_path / "spectrum.png"
    figure = plot_identification(identification, title="t", path=path)
    axis = figure.axes[0]
    vertical = [line.get_xdata()[0] for line in axis.get_lines() if len(set(line.get_xdata())) == 1]
    # Two FE lines and two identified lines (the identification is within 0.1 % of the FE values).
    assert len(vertical) == 4
    np.testing.assert_allclose(sorted(vertical)[::2], identification.bridge_frequencies_hz, rtol=2e-3)
    assert axis.get_xlabel() == "Frequency (Hz)" and path.stat().st_size > 0


def test_study_figure_draws_one_curve_per_label(tmp_path):
    figure = plot_identification_study([5.0, 10.0], {"a": [0.01, np.nan], "b": [0.0, 0.02]}, labels=["a", "b"],
                                       xlabel="Speed (m/s)", path=tmp_path / "study.png")
    labels = [line.get_label() for line in figure.axes[0].get_lines()]
    assert "a" in labels and "b" in labels
    with pytest.raises(ValueError, match="entries"):
        plot_identification_study([1.0], {"a": [0.1, 0.2]}, labels=["a"], xlabel="x")
