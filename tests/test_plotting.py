"""Tests of vbitools.plotting: figures build headless, PNGs are written atomically."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from vbitools.plotting import plot_time_and_spectrum, plot_wheels, save_figure

# Paper's bridge: f_n = n^2 pi / (2 L^2) sqrt(EI / m) (closed form of the simply supported beam).
BRIDGE_FREQUENCIES = (4.165, 16.66, 37.48)
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"   # PNG specification, section 5.2


def _signals(n_axles: int = 2, seed: int = 4):
    rng = np.random.default_rng(seed)
    time = np.arange(0.0, 2.0, 2e-3)
    actual = np.column_stack([np.sin(2 * np.pi * f * time) for f in (4.165, 16.66)[:n_axles]])
    estimate = actual + 0.05 * rng.standard_normal(actual.shape)
    return time, actual, estimate


@pytest.mark.slow   # a new interpreter (1.5 s); tests/test_project.py::test_import_does_not_load_casadi_or_matplotlib
def test_importing_analysis_and_plotting_does_not_import_matplotlib():   # imports these two modules there too
    # matplotlib is imported inside the plotting functions only.
    code = "import vbitools.signals.analysis, vbitools.plotting, sys; print('matplotlib' in sys.modules)"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert result.stdout.strip() == "False"


def test_time_and_spectrum_figure_builds_and_saves_png(tmp_path):
    time, actual, estimate = _signals()
    path = tmp_path / "figures" / "residual.png"          # parent created on save
    figure = plot_time_and_spectrum(time, actual[:, 0], estimate[:, 0], title="Residual",
                                    bridge_frequencies=BRIDGE_FREQUENCIES, fmax=50.0, path=path)
    time_axis, spectrum_axis = figure.axes
    assert time_axis.get_xlabel() == "Time (s)"
    assert time_axis.get_ylabel() == "Acceleration (m/s²)"
    assert spectrum_axis.get_xlabel() == "Frequency (Hz)"
    assert spectrum_axis.get_ylabel() == "Fourier amplitude (m/s²)"
    assert spectrum_axis.get_xlim() == pytest.approx((0.0, 50.0))
    # Two spectra plus one dashed vertical line per bridge frequency.
    dashed_vertical = [line for line in spectrum_axis.get_lines()
                       if np.ptp(line.get_xdata()) == 0 and line.get_linestyle() == "--"]
    assert sorted(line.get_xdata()[0] for line in dashed_vertical) == pytest.approx(BRIDGE_FREQUENCIES)
    assert len(time_axis.get_lines()) == 2
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE and len(data) > 10_000
    # Atomic write leaves no temporary file behind.
    assert [entry.name for entry in path.parent.iterdir()] == ["residual.png"]


def test_time_and_spectrum_peak_height_is_sine_amplitude():
    # The spectrum panel uses the window-corrected amplitude spectrum: a 3 m/s^2 on-bin sine peaks at 3.
    time = np.arange(0.0, 2.0, 2e-3)
    figure = plot_time_and_spectrum(time, 3.0 * np.sin(2 * np.pi * 10.0 * time))
    spectrum_line = figure.axes[1].get_lines()[0]
    assert np.max(spectrum_line.get_ydata()) == pytest.approx(3.0, rel=1e-10)
    assert len(figure.axes[0].get_lines()) == 1         # no estimate given


def test_wheels_figure_has_one_row_per_wheel(tmp_path):
    time, actual, estimate = _signals(n_axles=2)
    path = tmp_path / "wheels.png"
    figure = plot_wheels(time, actual, estimate, title="Contact-point acceleration",
                         bridge_frequencies=BRIDGE_FREQUENCIES, fmax=60.0, path=path)
    assert len(figure.axes) == 4
    titles = [axis.get_title(loc="left") for axis in figure.axes]
    assert titles[0].startswith("(a) wheel 0 (front)") and titles[2].startswith("(c) wheel 1 (rear)")
    assert figure.axes[3].get_xlabel() == "Frequency (Hz)"
    assert figure.axes[2].get_xlabel() == "Time (s)"
    assert path.read_bytes()[:8] == PNG_SIGNATURE and path.stat().st_size > 10_000


def test_save_figure_replaces_existing_file(tmp_path):
    time, actual, _ = _signals(n_axles=1)
    path = tmp_path / "figure.png"
    path.write_bytes(b"old")
    save_figure(plot_time_and_spectrum(time, actual[:, 0]), path, dpi=50)
    assert path.read_bytes()[:8] == PNG_SIGNATURE


def test_plotting_rejects_bad_input(tmp_path):
    time, actual, estimate = _signals()
    with pytest.raises(ValueError, match=r"estimate must have the shape"):
        plot_wheels(time, actual, estimate[:, :1])
    with pytest.raises(ValueError, match=r"wheel_labels must have 2 entries"):
        plot_wheels(time, actual, wheel_labels=["front"])
    with pytest.raises(ValueError, match=r"fmax must be positive.*-5\.0 Hz"):
        plot_time_and_spectrum(time, actual[:, 0], fmax=-5.0)
    with pytest.raises(ValueError, match=r"bridge_frequencies.*Hz"):
        plot_time_and_spectrum(time, actual[:, 0], bridge_frequencies=[-1.0])
    with pytest.raises(ValueError, match=r"actual must have shape \(n_time,\)"):
        plot_time_and_spectrum(time, actual)
    # A failed save leaves neither the target nor a temporary file.
    with pytest.raises(ValueError):
        save_figure(plot_time_and_spectrum(time, actual[:, 0]), tmp_path / "figure.unknownformat")
    assert list(tmp_path.iterdir()) == []
