"""Speed of the moving-horizon estimator and the choice of its QP solver.

Model: the paper's two-axle truck with all four DOF accelerations and both
suspension elongations (8 states + 2 augmented inputs, 6 outputs), Tustin at
1 kHz; data: a random-walk contact acceleration plus white noise (as in
bench_estimation.py).

Run on one core::

    OMP_NUM_THREADS=1 python benchmarks/bench_mhe.py

Prints, for N = 10, 50, 200: the time per window without an active bound
(cached KKT factorisation) and with input bounds active in nearly every
window, for the active-set method and (at N = 10 only: ProxQP took over 5
minutes for 90 windows at N = 50) each CasADi solver, with the objective each
solver reaches (a solver whose answer is rejected by the MHE's check is
reported as such). The bounded figures (active-set: best of three runs) are
given twice: per full-length window (N + 1 samples), as the difference of
two runs over N + 200 and N samples divided by 200 -- the steady state of a
long record; and per window over the N + 200 windows of one run, whose
first N start-up windows (0 ... N - 1 samples before them) each have a KKT
matrix of their own to factorise. Last, the whole noise-free
`paper-two-axle` MHE run (7,781 samples) next to the AKF.

Run from the checkout with its ``vbitools`` first on the path (a script's
own folder comes first otherwise, and an installed copy would be timed).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import time  # noqa: E402

import numpy as np  # noqa: E402
from scipy.signal import dlsim  # noqa: E402

from vbitools.modelling import contact_point as contact_model  # noqa: E402
from vbitools.physics import vehicles  # noqa: E402
from vbitools.estimation import estimate  # noqa: E402

SETTINGS = dict(input_variance=1.0, state_variance=0.0, measurement_std=1e-3)
# Full-length windows (N + 1 samples) after the N start-up windows in the bounded runs.
FULL_WINDOWS = 200


def record(n_time: int, seed: int = 0):
    vehicle = vehicles.two_axle()
    system = contact_model.discretize(contact_model.contact_point_model(
        vehicle, accelerations=vehicle.dof_names, elongations=vehicle.suspension_names), 1e-3)
    rng = np.random.default_rng(seed)
    inputs = np.cumsum(rng.normal(size=(n_time, 2)), axis=0)
    _, outputs, _ = dlsim((system.A, system.B, system.C, system.D, system.dt), inputs)
    return system, outputs + rng.normal(scale=1e-3, size=outputs.shape)


def per_window(system, y, horizon, **extra):
    started = time.perf_counter()
    result = estimate(system, y, method="mhe", horizon=horizon, **SETTINGS, **extra)
    elapsed = time.perf_counter() - started
    record_ = result.details["mhe"]
    return elapsed / record_.windows, record_, result


def main() -> None:
    from vbitools.estimation import mhe

    mhe.MAX_CASADI_WINDOWS = 10**6   # a measurement of the CasADi solvers' window times, beyond the run limit
    system, y = record(2000)
    print("MHE time per window, two-axle model (10 states, 6 outputs)")
    for horizon in (10, 50, 200):
        free, info, result = per_window(system, y, horizon)
        print(f"  N = {horizon:3d}: no active bound  {1e3 * free:7.3f} ms/window "
              f"({info.factorisations} factorisations over {info.windows} windows)")
        # Bounds that bind in every window: the 30th-70th percentile of the free estimate.
        lo, hi = np.quantile(result.input_estimate[200:], [0.3, 0.7])
        # Every solver on the same windows: the first N (growing) and FULL_WINDOWS full-length ones.
        for solver in ("active-set", "proxqp", "osqp"):
            if solver != "active-set" and horizon > 10:
                continue   # ProxQP took over 5 minutes for the 90 windows at N = 50 (2026-12-15)
            try:
                # Best of three for the active-set method (the machine is shared); one run of each
                # CasADi solver (ProxQP takes minutes).
                best = None
                for _ in range(3 if solver == "active-set" else 1):
                    started = time.perf_counter()
                    per_start_up, _, _ = per_window(system, y[:horizon], horizon, input_bounds=[lo, hi],
                                                    solver=solver)
                    start_up = time.perf_counter() - started
                    started = time.perf_counter()
                    seconds, info, _ = per_window(system, y[: horizon + FULL_WINDOWS], horizon,
                                                  input_bounds=[lo, hi], solver=solver)
                    full_length = (time.perf_counter() - started - start_up) / FULL_WINDOWS
                    run = (full_length, seconds, per_start_up)
                    best = run if best is None else tuple(map(min, best, run))
                full_length, seconds, per_start_up = best
            except FloatingPointError as error:
                print(f"          {solver:>10}: answer rejected ({str(error)[:70]}...)")
                continue
            print(f"          {solver:>10}: bounds active {1e3 * full_length:7.2f} ms per full-length window, "
                  f"{1e3 * seconds:7.2f} ms/window over all {info.windows} ({1e3 * per_start_up:.2f} ms per "
                  f"start-up window); {info.constrained_windows}/{info.windows} bounded, last objective "
                  f"{info.objective:.10g}")

    from vbitools.pipeline.scenario import load_scenario
    from vbitools.pipeline.estimate import prepare_estimation, solve_estimation

    problem = prepare_estimation(load_scenario("paper-two-axle", ["estimator.method=mhe"]))
    for method in ("akf", "mhe"):
        started = time.perf_counter()
        outcome = solve_estimation(problem, method)
        elapsed = time.perf_counter() - started
        errors = ", ".join(f"{100 * e:.3f} %" for e in outcome.metrics["relative_rms_error"])
        print(f"paper-two-axle {method}: {problem.simulation.time.size} samples in {elapsed:.2f} s, error {errors}")


if __name__ == "__main__":
    main()
