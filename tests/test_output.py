"""Output a person reads: figures (their limits, labels and legends), wheel names, list syntax,
road files, MHE metrics, the text of `vbitools model` / `derive` and the observability survey.

Figures are checked through their properties (axis limits, titles, legend entries, the heights of
bars), never through pixels.
"""

from __future__ import annotations

import csv
import itertools
import json
from types import SimpleNamespace

import numpy as np
import pytest

from vbitools.physics import vehicles
from vbitools.cli import EXIT_NOT_OBSERVABLE, build_parser, main
from vbitools.cli.common import name_list
from vbitools.plotting import (plot_estimator_comparison, plot_identification, plot_time_and_spectrum,
                               plot_wheels, wheel_names)

DT = 1e-3  # s


def _legend_labels(holder) -> list[str]:
    legends = [holder.get_legend()] if hasattr(holder, "get_legend") else list(holder.legends)
    return [text.get_text() for legend in legends if legend is not None for text in legend.get_texts()]


def _record_with_startup_transient():
    """4 s of a 10 m/s^2, 5 Hz sine; the "estimate" adds a 160 m/s^2 transient in its first 0.3 s."""
    time = np.arange(0.0, 4.0, DT)
    actual = 10.0 * np.sin(2 * np.pi * 5.0 * time)
    estimate = actual + 160.0 * np.exp(-time / 0.05) * np.cos(2 * np.pi * 40.0 * time)
    return time, actual, estimate


# --- Fig. 4 / 5: start-up, y-range, panel letters, wheel names ---------------------------------------

def test_start_up_is_shaded_and_does_not_set_the_y_range():
    time, actual, estimate = _record_with_startup_transient()
    figure = plot_time_and_spectrum(time, actual, estimate, scored_from=1.0, fmax=50.0)
    time_axis, spectrum_axis = figure.axes
    low, high = time_axis.get_ylim()
    # The scored window (t >= 1 s) peaks at 10 m/s^2 (the transient has decayed by exp(-20)); the range
    # holds it with the 8 % margin and stays far below the 160 m/s^2 of the start-up.
    scored_peak = max(np.max(np.abs(actual[time >= 1.0])), np.max(np.abs(estimate[time >= 1.0])))
    assert high == pytest.approx(1.08 * scored_peak, rel=1e-9) and low == pytest.approx(-high)
    assert "start-up (not scored)" in _legend_labels(time_axis)
    assert "(t ≥ 1 s)" in spectrum_axis.get_title(loc="left")
    # The estimate is drawn over the actual (thin line above a broad one), so both stay visible.
    actual_line, estimate_line = time_axis.get_lines()[:2]
    assert estimate_line.get_zorder() > actual_line.get_zorder()
    assert estimate_line.get_linewidth() < actual_line.get_linewidth()


def test_whole_record_is_scored_without_scored_from():
    time, actual, estimate = _record_with_startup_transient()
    axis = plot_time_and_spectrum(time, actual, estimate).axes[0]
    assert axis.get_ylim()[1] >= np.max(estimate)     # matplotlib's own limits hold every sample
    assert "start-up (not scored)" not in _legend_labels(axis)


def test_wheel_panels_are_lettered_once_each_and_wheels_count_from_zero():
    time, actual, estimate = _record_with_startup_transient()
    figure = plot_wheels(time, np.column_stack([actual, actual, actual]),
                         np.column_stack([estimate, estimate, estimate]), scored_from=1.0)
    titles = [axis.get_title(loc="left") for axis in figure.axes]
    letters = [title.split(" ", 1)[0] for title in titles]
    assert letters == ["(a)", "(b)", "(c)", "(d)", "(e)", "(f)"]
    assert titles[0].startswith("(a) wheel 0 (front): time history")
    assert titles[2].startswith("(c) wheel 1: time history")
    assert titles[5].startswith("(f) wheel 2 (rear): Fourier spectrum")
    assert set(_legend_labels(figure)) == {"actual", "estimated", "start-up (not scored)"}


def test_wheel_names_follow_the_model_inputs():
    assert wheel_names(1) == ["wheel 0"]
    assert wheel_names(2) == ["wheel 0 (front)", "wheel 1 (rear)"]
    assert wheel_names(3)[1] == "wheel 1"


def test_spectrum_annotation_points_at_the_spectrum():
    time = np.arange(0.0, 2.0, DT)
    signal = np.sin(2 * np.pi * 6.0 * time)
    axis = plot_time_and_spectrum(time, signal, fmax=45.0, annotations=[(6.0, "6.00 Hz: not a bridge mode")]).axes[1]
    marks = [child for child in axis.texts if "not a bridge mode" in child.get_text()]
    assert len(marks) == 1 and marks[0].xy[0] == 6.0
    assert axis.get_xlim() == pytest.approx((0.0, 45.0))


# --- comparison.png ---------------------------------------------------------------------------------

def test_comparison_figure_plots_the_errors_and_keeps_the_actual_in_range():
    time = np.arange(0.0, 2.0, DT)
    actual = np.column_stack([np.sin(2 * np.pi * 3.0 * time), np.cos(2 * np.pi * 3.0 * time)])
    estimates = {"good": actual * 1.01, "diverging": actual + 1e3 * time[:, None] ** 2}
    errors = {"good": {"wheel 0 (front)": 0.01, "wheel 1 (rear)": 0.01, "residual": 0.05},
              "diverging": {"wheel 0 (front)": 50.0, "wheel 1 (rear)": 40.0, "residual": 80.0},
              "broken": {"wheel 0 (front)": None, "wheel 1 (rear)": None, "residual": None}}
    figure = plot_estimator_comparison(time, actual, estimates, errors=errors, shown=(0.5, 1.5))
    bars, good, diverging = figure.axes
    # Bars in %, one group per estimator (the failed one too), residual value written on its bar.
    residual = [container for container in bars.containers if container.get_label() == "residual"][0]
    assert [patch.get_height() for patch in residual] == pytest.approx([5.0, 8000.0, np.nan], nan_ok=True)
    assert [tick.get_text() for tick in bars.get_xticklabels()] == ["good", "diverging", "broken"]
    assert {"5", "8000"} <= {text.get_text() for text in bars.texts}
    assert "failed" in {text.get_text() for text in bars.texts}
    assert {"wheel 0 (front)", "wheel 1 (rear)", "residual"} <= set(_legend_labels(bars))
    # One shared y-range from the actual alone (peak 1 within the shown second, 8 % margin).
    peak = np.max(np.abs(actual[(time >= 0.5) & (time <= 1.5), 0]))
    assert good.get_ylim() == pytest.approx((-1.08 * peak, 1.08 * peak))
    assert diverging.get_ylim() == good.get_ylim()
    assert "off scale" in diverging.get_title(loc="left") and "off scale" not in good.get_title(loc="left")


def test_comparison_bars_leave_out_a_quantity_no_estimator_has():
    # A one-axle vehicle has no residual: no bar slot and no legend entry for it.
    time = np.arange(0.0, 1.0, DT)
    actual = np.sin(2 * np.pi * 3.0 * time)[:, None]
    errors = {"a": {"wheel 0": 0.02, "residual": None}, "b": {"wheel 0": 0.5, "residual": None}}
    bars = plot_estimator_comparison(time, actual, {"a": actual, "b": 2 * actual}, errors=errors).axes[0]
    assert [container.get_label() for container in bars.containers] == ["wheel 0"]
    assert [patch.get_height() for patch in bars.containers[0]] == pytest.approx([2.0, 50.0])
    assert "failed" not in {text.get_text() for text in bars.texts}


def test_compare_lists_every_estimators_error_when_all_fail(monkeypatch, capsys):
    import vbitools.cli.compare
    import vbitools.pipeline.compare as comparison

    problem = SimpleNamespace(scenario=SimpleNamespace(name="paper-sprung-mass"),
                              model=SimpleNamespace(continuous=SimpleNamespace(input_labels=("contact0_acceleration",))))
    rows = tuple(comparison.ComparisonRow(name=name, relative_rms_error=[], residual_error=float("nan"),
                                          run_time=float("nan"), error=error)
                 for name, error in (("akf", "input_variance is required"), ("mhe", "solver diverged")))
    monkeypatch.setattr(vbitools.cli.compare, "compare_estimators",
                        lambda *args, **kwargs: comparison.EstimatorComparison(problem=problem, rows=rows))
    assert main(["compare", "paper-sprung-mass", "--estimators", "akf", "mhe", "--json"]) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and error[0].startswith("vbitools compare: error: every estimator failed")
    assert "akf: input_variance is required" in error[0] and "mhe: solver diverged" in error[0]


# --- the identification figure ------------------------------------------------------------------------

def _identification(identified):
    frequency = np.linspace(0.0, 50.0, 501)
    amplitude = 1e-3 * np.exp(-((frequency - 4.2) / 0.4) ** 2) + 1e-5
    single = SimpleNamespace(spectrum_frequency=frequency, spectrum_amplitude=amplitude,
                             raw_peaks_hz=np.array([4.2, np.nan, np.nan]), speed=20.0,
                             fit=SimpleNamespace(cutoff=45.0))
    return SimpleNamespace(passes=(single,), identified_hz=np.asarray(identified, dtype=float),
                           uncertainty_hz=np.array([0.01, 0.04, np.nan]),
                           bridge_frequencies_hz=np.array([4.165, 16.66, 37.48]))


def test_identification_figure_shows_fe_lines_over_identified_and_names_modes_not_found():
    axis = plot_identification(_identification([4.17, 16.65, np.nan])).axes[0]
    texts = [text.get_text() for text in axis.texts]
    assert "f3: FE 37.48 Hz, not found" in texts
    assert "f1: FE 4.17 Hz, identified 4.17 Hz" in texts and "f2: FE 16.66 Hz, identified 16.65 Hz" in texts
    assert "1 of 3 mode(s) not found" in _legend_labels(axis)
    vertical = [line for line in axis.get_lines() if len(line.get_xdata()) and np.ptp(line.get_xdata()) == 0]
    fe = [line for line in vertical if line.get_linestyle() == "--"]
    identified = [line for line in vertical if line.get_linestyle() == "-"]
    assert len(fe) == 3 and len(identified) == 2
    # Dashed FE lines above broader identified lines: where they coincide, both remain visible.
    assert min(line.get_zorder() for line in fe) > max(line.get_zorder() for line in identified)
    assert min(line.get_linewidth() for line in identified) > max(line.get_linewidth() for line in fe)


def test_identification_figure_without_missing_modes_says_nothing_about_them():
    axis = plot_identification(_identification([4.17, 16.65, 37.4])).axes[0]
    assert not any("not found" in label for label in _legend_labels(axis))


# --- one list syntax ------------------------------------------------------------------------------------

@pytest.mark.parametrize("given", [["akf,aks"], ["akf", "aks"], ["akf,", "aks"], ["akf, aks"]])
def test_estimator_lists_read_alike_in_compare_and_study(given):
    parser = build_parser()
    compare = parser.parse_args(["compare", "paper-two-axle", "--estimators", *given])
    study = parser.parse_args(["study", "s.toml", "--out", "d", "--estimators", *given])
    assert name_list(compare.estimators) == name_list(study.estimators) == ["akf", "aks"]


# --- road.file reads what `vbitools road` writes -----------------------------------------------------------

def test_road_file_reads_the_output_of_vbitools_road(tmp_path, capsys):
    from vbitools.physics.road import road_from_spec

    path = tmp_path / "road.npz"
    assert main(["road", "--class", "B", "--start", "-20", "--length", "60", "--dx", "0.05", "--seed", "4",
                 "--out", str(path)]) == 0
    assert "from x = -20 m" in capsys.readouterr().out
    written = np.load(path)
    profile = road_from_spec({"profile": "measured", "file": str(path)})
    # The spline interpolates its samples: equal there to round-off (1e-12 of the 1e-2 m elevations).
    elevation, _, _ = profile.evaluate(written["x"])
    np.testing.assert_allclose(elevation, written["elevation"], rtol=0, atol=1e-12)
    assert written["x"][0] == pytest.approx(-20.0)
    np.savez(tmp_path / "other.npz", position=written["x"])
    with pytest.raises(ValueError, match=r"no array 'x' or 'elevation'.*vbitools road"):
        road_from_spec({"profile": "measured", "file": str(tmp_path / "other.npz")})


# --- study results: one wheel name, older results still read ---------------------------------------------

def test_older_study_results_are_read_and_resumed_under_the_current_names(tmp_path):
    from vbitools.studies import study as studies

    columns = studies._columns(["run.speed"], 2)
    assert "rel_rms_error_contact1" in columns and not any("axle" in name for name in columns)
    old = [name.replace("_contact", "_axle") for name in columns]
    row = {name: "" for name in old}
    row.update({"run": "0", "run_id": "abc", "run.speed": "20.0", "estimator": "akf", "rel_rms_error": "0.02",
                "rel_rms_error_axle0": "0.01", "rel_rms_error_axle1": "0.02", "status": "ok"})
    path = tmp_path / studies.RESULTS_FILE
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=old, lineterminator="\n")
        writer.writeheader()
        writer.writerow(row)
    [read] = studies.read_results(tmp_path)
    assert read["rel_rms_error_contact0"] == 0.01 and read["rel_rms_error_contact1"] == 0.02
    table = studies._ResultsTable(path, columns)
    assert table.readable()
    assert table.load()["abc"]["rel_rms_error_contact1"] == "0.02"
    with open(path, newline="") as handle:
        assert next(csv.reader(handle)) == columns     # rewritten under the current names


# --- MHE metrics ---------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def sprung_mhe():
    """The sprung mass with a random-walk input, 300 samples; the MHE with and without input bounds."""
    from scipy.signal import dlsim

    from vbitools.modelling import contact_point as contact_model
    from vbitools.estimation import estimate

    vehicle = vehicles.sprung_mass()
    system = contact_model.discretize(contact_model.contact_point_model(vehicle, accelerations=vehicle.dof_names),
                                      DT)
    rng = np.random.default_rng(11)
    inputs = np.cumsum(rng.normal(size=(300, 1)), axis=0)
    _, outputs, _ = dlsim((system.A, system.B, system.C, system.D, system.dt), inputs)
    y = outputs + rng.normal(scale=1e-2, size=outputs.shape)
    settings = dict(input_variance=1.0, state_variance=0.0, measurement_variance=1e-4, horizon=10)
    free = estimate(system, y, method="mhe", **settings)
    lo, hi = (float(value) for value in np.quantile(free.input_estimate, [0.2, 0.8]))
    bounded = estimate(system, y, method="mhe", input_bounds=[lo, hi], **settings)
    return free, bounded, (lo, hi)


def test_mhe_metrics_record_the_solver_the_bounds_and_the_active_windows(sprung_mhe):
    from vbitools.pipeline.estimate import _estimator_record

    free, bounded, (lo, hi) = sprung_mhe
    record = json.loads(json.dumps(_estimator_record(bounded)))["mhe"]
    assert record["input_bounds"] == [[lo, hi]] and record["state_bounds"] is None
    assert record["solver"] == "active-set" and record["solvers_run"] in (["active-set"], ["active-set", "hpipm"])
    # One window per sample; the bounds cut 40 % of the free estimate, so some windows, not all, are bounded.
    assert record["windows"] == 300 and 0 < record["constrained_windows"] < 300
    assert record["fallback_windows"] <= record["constrained_windows"]
    unbounded = _estimator_record(free)["mhe"]
    assert unbounded["input_bounds"] is None and unbounded["constrained_windows"] == 0
    assert unbounded["solvers_run"] == []
    assert _estimator_record(SimpleNamespace(details={})) == {}


# --- text output of `model` and `derive` ---------------------------------------------------------------------

def test_model_prints_the_discrete_model_with_its_method_and_step(capsys):
    assert main(["model", "paper-sprung-mass"]) == 0
    out = capsys.readouterr().out
    assert "== continuous model" in out and "== discrete model (tustin, dt = 0.001 s)" in out
    assert out.count("A = ") == 2 and out.count("D = ") == 2
    assert max(map(len, out.splitlines())) <= 100


def test_derive_wraps_to_100_columns_off_a_terminal(capsys):
    # Unwrapped, the quarter car's derivation has lines of about 200 columns.
    assert main(["derive", "quarter-car"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert max(map(len, lines)) <= 100
    assert any(line.startswith("A_c") for line in lines) and any(line.startswith("symbols:") for line in lines)
    # LaTeX: broken only where TeX reads a newline as a space (after \\ and &), comments as comments.
    from vbitools.modelling import symbolic

    assert main(["derive", "quarter-car", "--latex"]) == 0
    wrapped = capsys.readouterr().out.splitlines()
    assert max(map(len, wrapped)) <= 100 and all(len(line) <= 100 for line in wrapped)
    original = symbolic.derive_contact_point_model("quarter-car").latex().splitlines()
    assert max(map(len, original)) > 100          # the case the wrapping is for

    def body(text_lines):
        return "".join("".join(line.split()) for line in text_lines if not line.startswith("%"))

    assert body(wrapped) == body(original)


# --- observability: exit status and survey ---------------------------------------------------------------------

def test_observability_exit_status_says_whether_the_set_is_observable(capsys):
    assert main(["observability", "paper-two-axle"]) == 0
    assert main(["observability", "paper-two-axle", "--set", 'sensors.accelerations=["body"]',
                 "--set", "sensors.elongations=[]"]) == EXIT_NOT_OBSERVABLE == 3
    assert "NOT observable" in capsys.readouterr().out


def test_survey_lists_exactly_the_minimal_observable_sets(capsys):
    from vbitools.modelling.contact_point import contact_point_model, discretize, observability

    assert main(["observability", "paper-two-axle", "--survey", "--json"]) == 0
    survey = json.loads(capsys.readouterr().out)["survey"]
    found = {(tuple(entry["accelerations"]), tuple(entry["elongations"])) for entry in survey["minimal"]}
    # Independently: every subset of the six sensors, its own model and observability(), then the
    # minimal ones by definition (observable, no observable proper subset).
    from vbitools.pipeline.scenario import load_scenario

    vehicle = load_scenario("paper-two-axle").vehicle_model()
    sensors = [("a", name) for name in vehicle.dof_names] + [("e", name) for name in vehicle.suspension_names]
    observable = set()
    for size in range(1, len(sensors) + 1):
        for chosen in itertools.combinations(sensors, size):
            accelerations = tuple(name for kind, name in chosen if kind == "a")
            elongations = tuple(name for kind, name in chosen if kind == "e")
            built = contact_point_model(vehicle, accelerations=accelerations, elongations=elongations)
            if observability(discretize(built, DT)).observable:
                observable.add(frozenset(chosen))
    minimal = {subset for subset in observable if not any(other < subset for other in observable)}
    expected = {(tuple(name for kind, name in sensors if (kind, name) in subset and kind == "a"),
                 tuple(name for kind, name in sensors if (kind, name) in subset and kind == "e"))
                for subset in minimal}
    assert found == expected and len(found) > 0


def test_survey_text_names_the_sets(capsys):
    assert main(["observability", "paper-sprung-mass", "--survey"]) == 0
    out = capsys.readouterr().out
    assert "minimal observable sensor set(s)" in out and "accelerations body" in out
