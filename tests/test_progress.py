"""The progress reports of long steps reach the listener of their context only."""

import threading

from vbitools.progress import listening, report


def test_reports_reach_the_listener_and_are_clipped_to_the_unit_interval():
    heard = []
    with listening(lambda stage, fraction: heard.append((stage, fraction))):
        report("tuning", 0.25)
        report("tuning", 1.5)
        report("windows", -1)
    report("after", 0.5)   # nobody listens any more
    assert heard == [("tuning", 0.25), ("tuning", 1.0), ("windows", 0.0)]


def test_nested_listeners_and_threads_are_independent():
    outer, inner, other = [], [], []
    with listening(lambda s, f: outer.append(f)):
        with listening(lambda s, f: inner.append(f)):
            report("a", 0.1)
        report("a", 0.2)

        def worker():
            with listening(lambda s, f: other.append(f)):
                report("b", 0.3)
        thread = threading.Thread(target=worker)
        thread.start()
        thread.join()
        with listening(None):
            report("a", 0.4)
    assert (outer, inner, other) == ([0.2], [0.1], [0.3])


# --------------------------------------------------------------------------- the command line's progress line

import io  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


class _Clock:
    """A settable perf_counter for the progress bar (the tests make no timing assumptions)."""

    def __init__(self):
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


@pytest.fixture
def clock(monkeypatch):
    import vbitools.cli.progress_bar

    fake = _Clock()
    monkeypatch.setattr(vbitools.cli.progress_bar._time, "perf_counter", fake)
    return fake


def test_a_terminal_line_is_redrawn_in_place_with_the_time_left(clock):
    from vbitools.cli.progress_bar import ProgressBar

    stream = _Terminal()
    with ProgressBar("estimate s", stage="simulation", delay=0.0, redraw=0.0, stream=stream) as bar:
        clock.now += 4.0
        bar(0.25)                                   # 4 s for a quarter: 12 s left
        clock.now += 1.0
        report("auto input_variance", 0.0)
        clock.now += 10.0
        report("auto input_variance", 0.5)          # 10 s for half of the tuning: 10 s left
    text = stream.getvalue()
    draws = text.split("\r")[1:]
    assert draws[0] == "estimate s: simulation [#######.......................] 25% (about 12 s left); 4 s so far\x1b[K"
    # the inner step gets the bar while it runs, the unfinished outer one its fraction
    assert draws[-1] == ("estimate s: simulation 25% (about 45 s left), auto input_variance "
                         "[###############...............] 50% (about 10 s left); 15 s so far\x1b[K\n")
    assert text.endswith("\x1b[K\n")               # the line is ended when the bar closes


def test_a_log_gets_whole_lines_only_and_at_most_one_per_interval(clock):
    from vbitools.cli.progress_bar import ProgressBar

    stream = io.StringIO()                          # not a terminal
    with ProgressBar("identify s", stage="passes", delay=0.0, interval=10.0, stream=stream) as bar:
        for k in range(1, 5):
            clock.now += 4.0
            bar(k / 4)                              # every 4 s: lines at 4 s and 16 s only
    lines = stream.getvalue().split("\n")
    assert "\r" not in stream.getvalue() and lines[-1] == ""
    assert lines[:-1] == ["identify s: passes [#######.......................] 25% (about 12 s left); 4 s so far",
                          "identify s: passes [##############################] 100%; 16 s so far"]


def test_nothing_is_shown_for_a_short_run(clock):
    from vbitools.cli.progress_bar import ProgressBar

    stream = _Terminal()
    with ProgressBar("simulate s", stage="simulation", delay=2.0, stream=stream) as bar:
        clock.now += 1.0
        bar(1.0)
    assert stream.getvalue() == ""


def test_a_warning_ends_the_progress_line_first(clock, capsys):
    # On a terminal the progress line has no newline while it is drawn; the warning must not share it.
    from vbitools.cli.main import show_warning
    from vbitools.cli.progress_bar import ProgressBar

    stream = _Terminal()
    with warnings.catch_warnings():
        warnings.showwarning = lambda message, category, filename, lineno, file=None, line=None: show_warning(
            message, category, filename, lineno, file=stream)
        with ProgressBar("estimate s", stage="simulation", delay=0.0, redraw=0.0, stream=stream) as bar:
            clock.now += 1.0
            bar(0.5)
            warnings.warn("the estimate is poor")
            clock.now += 1.0
            bar(0.75)
    lines = stream.getvalue().split("\n")
    assert lines[1] == "vbitools: warning: the estimate is poor"
    assert lines[0].startswith("\restimate s: simulation") and lines[2].startswith("\restimate s: simulation")


def test_numpy_floating_point_warnings_are_not_shown_but_other_warnings_are(monkeypatch, capsys):
    import vbitools.cli
    import vbitools.cli.road

    def handler(args):
        np.array([1.0]) / np.array([0.0])            # "divide by zero encountered in divide"
        np.exp(np.array([1e4]))                      # "overflow encountered in exp"
        warnings.warn("a warning of vbitools")
        return 0

    monkeypatch.setattr(vbitools.cli.road, "run", handler)
    assert vbitools.cli.main(["road", "--out", "unused.npz"]) == 0
    err = capsys.readouterr().err
    assert err == "vbitools: warning: a warning of vbitools\n"


def test_the_input_variance_search_and_the_mhe_windows_report_their_progress():
    from scipy.signal import dlsim

    from vbitools.physics import vehicles
    from vbitools.estimation import augmented_model, estimate, tune_input_variance
    from vbitools.modelling.contact_point import contact_point_model, discretize

    system = discretize(contact_point_model(vehicles.sprung_mass(), accelerations=["body"]).continuous, 1e-3)
    rng = np.random.default_rng(2)
    inputs = np.cumsum(rng.normal(size=(150, 1)), axis=0)
    _, y, _ = dlsim((system.A, system.B, system.C, system.D, system.dt), inputs)
    heard: dict[str, list[float]] = {}
    with listening(lambda stage, fraction: heard.setdefault(stage, []).append(fraction)):
        tune_input_variance(lambda q: augmented_model(system, input_variance=q, measurement_variance=1e-4), y,
                            grid=[1e-2, 1.0, 1e2, 1e4])
        estimate(system, y, method="mhe", input_variance=1.0, measurement_variance=1e-4, horizon=10)
    for stage in ("auto input_variance", "MHE windows"):
        fractions = heard[stage]
        assert fractions[0] == 0.0 and fractions[-1] == 1.0 and len(fractions) > 5
        assert np.all(np.diff(fractions) >= 0)
