"""Speed of bridge-frequency identification and of the residual-aware estimator.

Two figures of the bridge-frequency identification issue:

* ``vbitools identify paper-two-axle --passes 5`` wall time (the command as a
  user runs it: five passes of simulate + measure + estimate (the scenario's
  AKF) + moving-observer identification); target under 30 s on 2 cores;
* the ``residual`` estimator's throughput in samples/s on the paper
  two-axle case (7,781 samples at 1 kHz, and a longer record made by
  repeating the road), target >= 100,000 samples/s; plus the identification
  alone per pass.

Run (the estimator timing on one BLAS thread, as benchmarks/bench_estimation.py;
multi-threaded BLAS only adds contention on these small per-bin matrices)::

    python benchmarks/bench_identification.py [--passes 5] [--repeat 5]
"""

from __future__ import annotations

import os

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import argparse  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def _identify_command(passes: int) -> float:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        env.pop(name, None)                  # the command as a user runs it
    started = time.perf_counter()
    subprocess.run([sys.executable, "-m", "vbitools.cli", "identify", "paper-two-axle", "--passes", str(passes),
                    "--json"], check=True, capture_output=True, env=env)
    return time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--passes", type=int, default=5)
    parser.add_argument("--repeat", type=int, default=10, help="repetitions of the estimator timing")
    args = parser.parse_args()

    from vbitools.estimation import estimate
    from vbitools.identification.moving_observer import identify_bridge_frequencies
    from vbitools.pipeline.scenario import load_scenario
    from vbitools.pipeline.estimate import measurement_covariance, prepare_estimation, solve_estimation

    wall = _identify_command(args.passes)
    print(f"vbitools identify paper-two-axle --passes {args.passes}: {wall:.1f} s wall")

    for tail in (1.0, 31.0):
        problem = prepare_estimation(load_scenario("paper-two-axle", [f"run.tail_time={tail}"]))
        Q_y = measurement_covariance(problem.measurements, "noise")
        n = problem.measurements.values.shape[0]
        times = []
        for _ in range(args.repeat):
            started = time.perf_counter()
            estimate(problem.system, problem.measurements.values, method="residual", crossing=problem.crossing,
                     time=problem.simulation.time, input_variance=1e6, state_variance=1e-12,
                     measurement_variance=Q_y)
            times.append(time.perf_counter() - started)
        best = min(times)
        print(f"residual estimator, {n} samples: best {best * 1e3:.0f} ms of {args.repeat} -> "
              f"{n / best:,.0f} samples/s (median {n / np.median(times):,.0f})")
    outcome = solve_estimation(prepare_estimation(load_scenario("paper-two-axle")))
    times = []
    for _ in range(3):
        started = time.perf_counter()
        identify_bridge_frequencies(outcome)
        times.append(time.perf_counter() - started)
    print(f"identify_bridge_frequencies (3 modes, one pass): best {min(times):.2f} s of 3")


if __name__ == "__main__":
    main()
