"""The examples run and answer their question (every example is run by the tests)."""

import re
import runpy
from pathlib import Path

import numpy as np
import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _run(name, capsys, **kwargs):
    namespace = runpy.run_path(str(EXAMPLES / name))
    namespace["main"](**kwargs)
    return capsys.readouterr().out


def test_every_example_is_covered():
    covered = {"observability_of_sensor_sets.py", "bridge_frequencies_from_residual.py",
               "error_versus_speed.py", "road_class_spectrum.py", "three_axle_truck.py",
               "estimator_comparison.py", "estimator_family.py", "parameter_study.py",
               "articulated_truck.py",
               "identified_frequency_versus_speed.py", "identified_frequency_versus_noise.py"}
    assert {path.name for path in EXAMPLES.glob("*.py")} == covered


def test_observability_example(capsys):
    out = _run("observability_of_sensor_sets.py", capsys)
    # Paper §4.2 sensor set (all accelerations + elongations) is observable for the two-axle truck.
    line = next(row for row in out.splitlines() if row.startswith("two-axle") and "accelerations + elongations" in row)
    assert line.endswith(" observable")


def test_bridge_frequency_example(capsys):
    out = _run("bridge_frequencies_from_residual.py", capsys)
    fe = [float(v) for v in re.search(r"frequencies \(Hz\):\s+\[([^\]]+)\]", out).group(1).split()]
    peaks = [float(v) for v in re.search(r"residual \(Hz\):\s*\[([^\]]+)\]", out).group(1).split()]
    # The first bridge mode (4.165 Hz) shows in the estimated residual within the
    # frequency resolution of the ~1.8 s crossing (1/1.8 s = 0.56 Hz).
    assert min(abs(np.array(peaks) - fe[0])) < 0.56


def test_speed_example(capsys):
    out = _run("error_versus_speed.py", capsys, speeds=(20.0,))
    errors = [float(v) for v in re.findall(r"([\d.]+) %", out)]
    # Same bound as the noisy-smoother accuracy target (15 %).
    assert len(errors) == 2 and max(errors) <= 15.0


def test_road_example(capsys):
    out = _run("road_class_spectrum.py", capsys)
    ratios = [float(v) for row in out.splitlines() if row.startswith("class")
              for v in row.split("[")[1].rstrip("]").split()]
    # Welch estimate vs ISO 8608 PSD: within 35 % (the road tests' octave-band tolerance).
    assert len(ratios) == 20 and all(0.65 <= r <= 1.35 for r in ratios)


def test_three_axle_example(capsys):
    out = _run("three_axle_truck.py", capsys)
    # Accelerometers alone: not observable (docs/model.md finding); with elongations: observable,
    # and every wheel within the paper's 3 % target, the residual correlated >= 0.95 (as the two-axle).
    assert re.search(r"accelerations only\s+rank 13/15\s+NOT observable", out)
    assert re.search(r"accelerations \+ elongations\s+rank 15/15\s+observable", out)
    errors = [float(v) for v in re.findall(r"relative RMS error ([\d.]+) %", out)]
    assert len(errors) == 3 and max(errors) <= 3.0
    assert float(re.search(r"correlation ([\d.]+)$", out.strip()).group(1)) >= 0.95


def test_estimator_comparison_example(capsys, tmp_path):
    figure = tmp_path / "comparison.png"
    namespace = runpy.run_path(str(EXAMPLES / "estimator_comparison.py"))
    errors = namespace["main"](noise_levels=(0.02,), out=str(figure))
    # The MHE without bounds is the AKF (same problem, Kalman-consistent arrival cost);
    # the smoother beats the filter at 2 % noise; all finite; the figure is written.
    assert errors["mhe"][0] == pytest.approx(errors["akf"][0], rel=1e-3)
    assert errors["aks"][0] < errors["akf"][0]
    assert all(np.isfinite(v[0]) for v in errors.values())
    assert figure.stat().st_size > 10_000


def test_estimator_family_example(capsys):
    # Quick version: 2 s approach, one sensor set, 0 and 2 % noise (the script's default: 0-5 %, three sets).
    out = _run("estimator_family.py", capsys, noise_levels=(0.0, 0.02), sensor_sets=("all",), quick=True)
    rows = {line.split()[0]: [float(v) for v in re.findall(r"([\d.]+) %", line)]
            for line in out.splitlines() if line.startswith("  ") and line.split()[0] in
            ("akf", "aks", "dkf", "jis", "jis-smoother", "gplfm", "gplfm-smoother")}
    assert len(rows) == 7 and all(len(values) == 2 for values in rows.values())
    # Noise-free: the 3 % target for every member tuned as in the accuracy tests (jis on the ZOH model);
    # 2 % noise: the best within the noisy-smoother target, 15 %.
    assert all(values[0] <= 3.0 for values in rows.values())
    assert min(values[1] for values in rows.values()) <= 15.0


@pytest.mark.slow   # 7 s; the study machinery it shows (a grid, its rows, the summary) is in tests/test_studies.py
def test_parameter_study_example(capsys):
    out = _run("parameter_study.py", capsys)
    tables = out.split("sensor noise ")[1:]
    assert [table.split(" ", 1)[0] for table in tables] == ["0", "0.1"]

    def medians(table):
        rows = {}
        for line in table.splitlines()[2:]:
            key, rest = line.split(maxsplit=1)
            value, numbers = rest.split("  ", 1)
            runs, error, _, residual, _, *f1, found, _ = numbers.split()
            f1 = float(f1[0]) if len(f1) == 2 else float("nan")
            rows[key, value.strip()] = (int(runs), float(error), float(residual), f1, int(found.lstrip("(")))
        return rows

    clean, noisy = medians(tables[0]), medians(tables[1])
    assert len(clean) == 6 and clean.keys() == noisy.keys()   # speed, road class, sensor set: 2 values each
    for row, (runs, error, residual, f1, found) in clean.items():
        assert runs == 4 and found == 4   # noise-free: the first mode is found in every run
        # Noise-free: the paper's 3 % target; 6 % leaves room for the shortened runs (0.5 s
        # approach, so the filter's start-up weighs more) on the class B road.
        assert error <= 6.0, row
        # The first bridge mode is seen in the estimated residual within the frequency resolution of
        # the crossing (1 / 1.8 s = 0.56 Hz at 20 m/s, i.e. 13 % of 4.165 Hz).
        assert f1 <= 13.0, row
        # 0.1 % sensor noise (paper: none) raises every median error.
        assert noisy[row][1] > 2.0 * error, row


def test_articulated_truck_example(capsys):
    out = _run("articulated_truck.py", capsys)
    # The symbolic route (substituted) and the numeric route agree to 1e-8 (the symbolic tests' bound).
    assert float(re.search(r"max relative difference ([\d.e+-]+)", out).group(1)) < 1e-8
    assert "basis route" in out
    # Accelerometers alone do not see the tractor-semitrailer's contact inputs; with the elongations
    # the augmented system is observable, and every wheel is within the paper's 3 % target.
    assert re.search(r"all accelerations\s+rank \d+/25\s+NOT observable", out)
    assert re.search(r"accelerations \+ elongations\s+rank 25/25\s+observable", out)
    errors = [float(v) for v in re.findall(r"relative RMS error ([\d.]+) %", out)]
    assert len(errors) == 5 and max(errors) <= 3.0


def test_identified_frequency_versus_speed_example(capsys, tmp_path):
    figure = tmp_path / "speed.png"
    errors = runpy.run_path(str(EXAMPLES / "identified_frequency_versus_speed.py"))["main"](
        speeds=(15.0,), estimators=("aks",), figure=figure)
    out = capsys.readouterr().out
    # Noise-free, 15 m/s: f1 within 3 % and f2 within 2 % (the one-pass targets at 72 km/h).
    assert abs(errors["aks f1"][0]) <= 0.03 and abs(errors["aks f2"][0]) <= 0.02
    assert "15.0" in out and figure.stat().st_size > 0


def test_identified_frequency_versus_noise_example(capsys):
    errors = runpy.run_path(str(EXAMPLES / "identified_frequency_versus_noise.py"))["main"](
        noise_levels=(0.001,), estimators=("residual",), passes=1)
    out = capsys.readouterr().out
    # 0.1 % noise, one pass, residual-aware estimator: f1 within 3 % (docs/analysis.md table).
    assert abs(errors["residual f1"][0]) <= 0.03
    assert "residual f1: within 3 % up to noise 0.1 %" in out
