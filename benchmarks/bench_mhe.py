"""Speed and exactness of the MHE's bounded-window solvers, side by side on the same windows.

Each case is one moving-horizon run with the default solver (the active-set
method on the window's KKT factors); every window it solves is recorded (the
arrival mean and covariance it was given) and replayed with each other
back-end (HPIPM, hot-started qpOASES, OSQP; vbitools.estimation.qp.backends)
in the same order, so that each solver sees exactly the same windows and its
hot or warm starts are those of a real run. Per window: the CPU time of the
whole window solve (``time.process_time``: the machine is shared; the
unconstrained solve from the cached KKT factors, the factorisation of a new
window shape, building a CasADi solver and the bounded solve itself), and
the largest difference of the window's states to the active-set answer
(relative to the largest state of the window); the active-set answer is
exact (its KKT conditions hold, tests/test_mhe.py, tests/test_mhe_qp.py).

Cases:

* the two-axle model (all sensors, 10 augmented states, 6 outputs, Tustin at
  1 kHz) with a random-walk input and 0.1 % noise, N + 300 samples, input
  bounds at the 30th and 70th percentile of the free estimate (every window
  bounded, most inputs at a bound), N = 10, 50, 200;
* the noise-free ``paper-two-axle`` record (7,781 samples) with
  ``input_bounds = [-5.0, 5.0]`` (active in every window), N = 50, through
  the workflow with the active-set method and with HPIPM, timed by the
  MHE's own per-window timers (``details["mhe"].cpu_seconds``,
  ``max_window_cpu_seconds``).

qpOASES and OSQP take a large fraction of a second or more per window (a
cold qpOASES start ten seconds at N = 50), so they are replayed on a stretch
of consecutive full-length windows only (the first of which builds the
solver and starts cold); HPIPM at N = 200 likewise.

Run on one core, from the checkout (its ``vbitools`` first on the path)::

    OMP_NUM_THREADS=1 PYTHONPATH=. python benchmarks/bench_mhe.py [--quick]

``--quick``: N = 10 and 50 of the synthetic record only; ``--active-set-only``: the default
solver alone. The active-set method is timed twice: as the estimator runs it (a stationary window
shape by dense products, no window log) and in the logged reference run (every window by sparse
solves: the log switches the dense path off), whose windows the other back-ends replay.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
from scipy.signal import dlsim  # noqa: E402

from vbitools.modelling import contact_point as contact_model  # noqa: E402
from vbitools.physics import vehicles  # noqa: E402
from vbitools.estimation import estimate, mhe  # noqa: E402
from vbitools.estimation.akf import kalman_setup  # noqa: E402
from vbitools.estimation.kalman import kalman_filter  # noqa: E402

SETTINGS = dict(input_variance=1.0, state_variance=0.0, measurement_std=1e-3)
# Windows replayed with the slow solvers: (first full-length window after the start-up, count).
SLOW_STRETCH = {"qpoases": 10, "osqp": 10}
SOLVERS = ("active-set", "hpipm", "qpoases", "osqp")
# --active-set-only: the default solver alone (the others are slow to replay).
ACTIVE_SET_ONLY = False


def synthetic(n_time: int, seed: int = 0):
    vehicle = vehicles.two_axle()
    system = contact_model.discretize(contact_model.contact_point_model(
        vehicle, accelerations=vehicle.dof_names, elongations=vehicle.suspension_names), 1e-3)
    rng = np.random.default_rng(seed)
    inputs = np.cumsum(rng.normal(size=(n_time, 2)), axis=0)
    _, outputs, _ = dlsim((system.A, system.B, system.C, system.D, system.dt), inputs)
    return system, outputs + rng.normal(scale=1e-3, size=outputs.shape)


def reference_run(setup, lower, upper, horizon):
    """The active-set run, every window recorded: [(arguments, states, cpu seconds), ...]."""
    forward = kalman_filter(setup.model, setup.measurements, x0=setup.x0, P0=setup.P0)
    mhe._window_log = []
    try:
        windows = mhe._WindowSolver(setup, lower, upper, "active-set")
        mhe._sliding(windows, setup, forward, horizon)
        return mhe._window_log, windows
    finally:
        mhe._window_log = None


def timed_run(setup, lower, upper, horizon):
    """The active-set run as the estimator makes it (no window log, so a stationary window shape takes
    the dense path): (mean, max) CPU seconds per window from the MHE's own timers, and the run's windows."""
    forward = kalman_filter(setup.model, setup.measurements, x0=setup.x0, P0=setup.P0)
    windows = mhe._WindowSolver(setup, lower, upper, "active-set")
    mhe._sliding(windows, setup, forward, horizon)
    return windows.cpu_seconds / windows.count, windows.max_cpu_seconds, windows


def replay(setup, lower, upper, solver, log, selection):
    """CPU seconds and largest relative state difference of ``solver`` on the windows ``selection``."""
    windows = mhe._WindowSolver(setup, lower, upper, solver)
    seconds, errors = [], []
    mhe._window_log = []
    try:
        for index in selection:
            arguments, reference, _ = log[index]
            states = windows.solve(*arguments)
            seconds.append(mhe._window_log[-1][2])
            errors.append(float(np.max(np.abs(states - reference)) / max(np.max(np.abs(reference)), 1e-300)))
    finally:
        mhe._window_log = None
    return np.array(seconds), np.array(errors), windows


def compare(label, setup, lower, upper, horizon, slow_stretch=SLOW_STRETCH, hpipm_stretch=None):
    started = time.process_time()
    log, reference = reference_run(setup, lower, upper, horizon)
    print(f"{label}, N = {horizon}: {len(log)} windows, {reference.constrained} bounded, "
          f"{reference.factorisations} factorisations, {reference.fallbacks} degenerate (to HPIPM); "
          f"reference run {time.process_time() - started:.1f} s CPU", flush=True)
    rows = []
    mean, slowest, run = timed_run(setup, lower, upper, horizon)
    print(f"    active-set as run ({run.dense_windows} of {run.constrained} bounded windows by the dense path): "
          f"mean {1e3 * mean:8.2f} ms, max {1e3 * slowest:8.2f} ms CPU per window", flush=True)
    rows.append(("active-set (as run)", f"all {run.count}", 1e3 * mean, 1e3 * slowest, 0.0))
    for solver in (("active-set",) if ACTIVE_SET_ONLY else SOLVERS):
        if solver == "active-set":
            # The logged run: every window by sparse solves (the window log switches the dense path off).
            seconds = np.array([entry[2] for entry in log])
            errors = np.zeros(len(log))
            what = f"all {len(log)}"
        else:
            count = slow_stretch.get(solver) if solver != "hpipm" else hpipm_stretch
            first = min(horizon + 50, len(log) - 1)
            selection = range(len(log)) if count is None else range(first, min(first + count, len(log)))
            what = f"all {len(log)}" if count is None else f"{len(selection)} full-length from #{first}"
            try:
                seconds, errors, _ = replay(setup, lower, upper, solver, log, selection)
            except FloatingPointError as error:
                print(f"    {solver:>10}: answer rejected ({str(error)[:80]}...)", flush=True)
                continue
        rows.append((solver, what, 1e3 * seconds.mean(), 1e3 * seconds.max(), errors.max()))
        print(f"    {solver:>10} ({what}): mean {1e3 * seconds.mean():8.2f} ms, max {1e3 * seconds.max():8.2f} ms "
              f"CPU per window; largest state difference to the active-set answer {errors.max():.1e}", flush=True)
    return rows


def main() -> None:
    global ACTIVE_SET_ONLY
    quick = "--quick" in sys.argv
    ACTIVE_SET_ONLY = "--active-set-only" in sys.argv
    print(f"load average at start: {os.getloadavg()}")
    for horizon in ((10, 50) if quick else (10, 50, 200)):
        system, y = synthetic(horizon + 300)
        free = estimate(system, y, method="mhe", horizon=horizon, **SETTINGS).input_estimate
        lo, hi = np.quantile(free[horizon:], [0.3, 0.7])
        setup = kalman_setup(system, y, **SETTINGS)
        lower, upper = mhe._bounds(setup.model, [lo, hi], None)
        slow = {} if horizon == 200 else SLOW_STRETCH
        compare("two-axle, random walk", setup, lower, upper, horizon, slow_stretch=slow,
                hpipm_stretch=50 if horizon == 200 else None)
    if quick:
        return

    from vbitools.pipeline.scenario import load_scenario
    from vbitools.pipeline.estimate import prepare_estimation, solve_estimation

    # The paper record through the workflow, with the MHE's own per-window timers (a replay of its
    # 7,781 windows grew the process to 2 GB and was stopped).
    for solver in (("active-set",) if ACTIVE_SET_ONLY else ("active-set", "hpipm")):
        problem = prepare_estimation(load_scenario("paper-two-axle", [
            "estimator.method=mhe", "estimator.input_bounds=[-5.0, 5.0]", f"estimator.solver={solver}"]))
        try:
            record = solve_estimation(problem, "mhe").result.details["mhe"]
        except FloatingPointError as error:
            print(f"paper-two-axle, input_bounds = [-5, 5], N = 50, {solver}: answer rejected ({str(error)[:90]}...)")
            continue
        print(f"paper-two-axle, input_bounds = [-5, 5], N = {record.horizon}, {solver}: {record.windows} windows, "
              f"{record.constrained_windows} bounded, {record.fallback_windows} degenerate; mean "
              f"{1e3 * record.cpu_seconds / record.windows:.2f} ms, max {1e3 * record.max_window_cpu_seconds:.2f} ms "
              f"CPU per window", flush=True)
    print(f"load average at end: {os.getloadavg()}")


if __name__ == "__main__":
    main()
