"""Speed of ``akf`` and ``aks`` on a record with scattered missing samples.

Model: the ``paper-two-axle`` scenario's discrete contact-point model
(``prepare_estimation``: 8 states + 2 augmented inputs, all four DOF
accelerations and both suspension elongations, 1 kHz). Data: a synthetic
record through that system (random-walk contact accelerations, white noise of
2 % of each channel's standard deviation). "Scattered": 1 % of the samples,
drawn at random (seeded), miss one random channel.

Run on one core::

    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 python benchmarks/bench_missing_samples.py [--samples 100000]

Prints, for ``akf`` and ``aks`` through ``estimate``, samples/s on the
complete and on the scattered record (best of ``--repeats``, CPU time of this
process, so other load on a shared machine counts less) and their ratio, and
the agreement of the fast path with the per-sample recursion
(``kalman_filter(..., fast=False)``) on the first ``--reference-samples``
samples of the scattered record.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import argparse  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
from scipy.signal import dlsim  # noqa: E402

from vbitools.estimation import augmented_model, estimate, kalman_filter  # noqa: E402
from vbitools.pipeline.scenario import load_scenario  # noqa: E402
from vbitools.pipeline.estimate import prepare_estimation  # noqa: E402

MISSING_FRACTION = 0.01      # of the samples, one random channel each
NOISE_FRACTION = 0.02        # noise std / channel std


def records(system, n_time: int, seed: int = 3):
    """A complete synthetic record, the same with scattered gaps, and the estimator settings."""
    rng = np.random.default_rng(seed)
    inputs = np.cumsum(rng.normal(size=(n_time, system.ninputs)), axis=0)
    _, outputs, _ = dlsim((system.A, system.B, system.C, system.D, system.dt), inputs)
    noise_std = NOISE_FRACTION * np.std(outputs, axis=0)
    complete = outputs + rng.normal(size=outputs.shape) * noise_std
    scattered = complete.copy()
    rows = rng.choice(n_time, size=int(MISSING_FRACTION * n_time), replace=False)
    scattered[rows, rng.integers(0, complete.shape[1], size=rows.size)] = np.nan
    settings = dict(input_variance=1.0, state_variance=4e-11, measurement_variance=np.diag(noise_std**2))
    return complete, scattered, settings


def cpu_seconds(function, repeats: int) -> float:
    best = np.inf
    for _ in range(repeats):
        started = time.process_time()
        function()
        best = min(best, time.process_time() - started)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=100_000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--reference-samples", type=int, default=5_000)
    args = parser.parse_args()

    system = prepare_estimation(load_scenario("paper-two-axle")).system
    complete, scattered, settings = records(system, args.samples)
    n = args.samples
    print(f"paper-two-axle model: {system.nstates} states + {system.ninputs} inputs, {system.noutputs} outputs; "
          f"{n} samples, {np.count_nonzero(np.isnan(scattered))} missing values")
    for method in ("akf", "aks"):
        full = cpu_seconds(lambda: estimate(system, complete, method=method, **settings), args.repeats)
        gaps = cpu_seconds(lambda: estimate(system, scattered, method=method, **settings), args.repeats)
        print(f"{method}: complete {n / full:12,.0f} samples/s   1 % scattered {n / gaps:12,.0f} samples/s   "
              f"time ratio {gaps / full:5.2f} (goal <= 3)")

    short = scattered[: args.reference_samples]
    model = augmented_model(system, **settings)
    fast = kalman_filter(model, short)
    started = time.process_time()
    plain = kalman_filter(model, short, fast=False)
    plain_seconds = time.process_time() - started
    scale = np.max(np.abs(plain.filtered_states), axis=0)
    agreement = float(np.max(np.max(np.abs(fast.filtered_states - plain.filtered_states), axis=0) / scale))
    print(f"per-sample recursion (fast=False): {short.shape[0] / plain_seconds:12,.0f} samples/s on "
          f"{short.shape[0]} scattered samples; max |fast - per-sample| / max|per-sample| per state: "
          f"{agreement:.1e} ({'OK' if agreement < 1e-8 else 'FAIL'}, target < 1e-8)")


if __name__ == "__main__":
    main()
