"""Rival lobes of the second bridge mode: is the likelihood's model wrong, or is the information short?

Simulates ``--passes`` passes of ``paper-two-axle`` (class A road, ``run.substeps = 10``, 1 s before the
bridge to 0.3 s after it; road and sensor seeds ``--seed``, ``--seed`` + 1, ...) and evaluates each pass's
log-likelihood l_i(f2) of :mod:`vbitools.identification.likelihood` over the band f2 (1 +- 0.2), with f1
and both damping ratios at their true values (4.1649 Hz, 16.6596 Hz, 0.02: the finite-element bridge with
Rayleigh damping on modes 1 and 2). It prints

* the mean over passes of 2 (l_i(f2) - l_i(f)) and its standard error: with a right model this is twice the
  Kullback-Leibler divergence per pass, never negative, zero only at the true f2; a rival maximum of the
  mean would be a model error;
* the per-pass Fisher information of f2 at the truth, two ways: the variance of the score J and the mean
  curvature -H (central differences, 0.5 % of f2); a right model has J = -H. Their standard deviations
  1/sqrt(N J), 1/sqrt(-N H) and the sandwich sqrt(J / N) / (-H) for N passes;
* the ideal maximum-likelihood estimate of f2 for disjoint groups of ``--group`` passes (the global maximum
  of the summed profile on the grid, parabolic refinement; f1 and the damping known): the share within 2 %.

Run (one BLAS thread)::

    python benchmarks/bench_bridge_likelihood_lobes.py --noise 2 --passes 60 --group 1 20
"""

from __future__ import annotations

import os

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import argparse  # noqa: E402
import math  # noqa: E402

import numpy as np  # noqa: E402

import vbitools.identification.likelihood as bl  # noqa: E402
import vbitools.pipeline.identify as identify_pipeline  # noqa: E402
from vbitools.pipeline.scenario import load_scenario  # noqa: E402

F1, F2 = 4.164885668791712, 16.659563517010813
ZETA = 0.02
LENGTH, MASS_PER_LENGTH = 30.0, 36000.0


def problem(runs, scenario):
    """The likelihood's set-up for mode 2 as fit_bridge_likelihood builds it (model rate, static higher modes)."""
    dt = float(np.median(np.diff(runs[0]["time"])))
    speed = float(runs[0]["speed"])
    top = F2 * (1 + bl.SEARCH_BAND) + 2 * speed / (2 * LENGTH) + 3.0
    r = max(1, int(1.0 / (dt * 4.0 * top)))
    noise_std = np.mean([run["noise_std"] for run in runs], axis=0)
    prepared = [bl.prepare_pass(run, decimation=r, noise_std=noise_std) for run in runs]
    mass = np.full(2, MASS_PER_LENGTH * LENGTH / 2)
    numbers = np.arange(3, 43)
    residual = (LENGTH, numbers, 1.0 / (mass[0] * (numbers ** 2 * 2 * math.pi * F1) ** 2))
    return bl._setup(prepared, scenario.vehicle_model(), tuple(runs[0]["channels"]),
                     bl.simply_supported_shapes(LENGTH, 2), mass, 2 * math.pi / (4.0 * prepared[0].time_step),
                     16e-6, residual)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--noise", type=float, default=2.0, help="sensor noise, %%")
    parser.add_argument("--passes", type=int, default=60)
    parser.add_argument("--seed", type=int, default=1001)
    parser.add_argument("--speed", type=float, default=20.0, help="m/s")
    parser.add_argument("--grid", type=int, default=41, help="points over f2 (1 +- 0.2)")
    parser.add_argument("--group", type=int, nargs="+", default=[1, 3, 20], help="passes per ideal estimate")
    args = parser.parse_args()

    scenario = load_scenario("paper-two-axle", [
        "run.substeps=10", "run.entry_time=1.0", "run.tail_time=0.3", f"sensors.noise={args.noise / 100}",
        f"road.seed={args.seed}", f"sensors.seed={args.seed}", f"run.speed={args.speed}"])
    runs = identify_pipeline.scenario_passes(scenario, passes=args.passes)
    setup = problem(runs, scenario)
    n = args.passes
    grid = F2 * np.linspace(1 - bl.SEARCH_BAND, 1 + bl.SEARCH_BAND, args.grid)
    each = np.array([bl.log_likelihood(setup, [F1, g], [ZETA, ZETA], per_pass=True) for g in grid])
    truth = bl.log_likelihood(setup, [F1, F2], [ZETA, ZETA], per_pass=True)
    gap = 2.0 * (truth[None, :] - each)
    print(f"{args.noise:g} % noise, {args.speed:g} m/s, {n} passes (seeds {args.seed}..{args.seed + n - 1})")
    print(" f2/f2_true - 1   mean 2(l(true) - l(f)) per pass   s.e.   sd per pass")
    for g, row in zip(grid, gap):
        print(f"   {g / F2 - 1:+.3f}        {row.mean():+8.3f}               {row.std(ddof=1) / math.sqrt(n):6.3f}"
              f"  {row.std(ddof=1):6.3f}")

    step = 0.005 * F2
    plus = bl.log_likelihood(setup, [F1, F2 + step], [ZETA, ZETA], per_pass=True)
    minus = bl.log_likelihood(setup, [F1, F2 - step], [ZETA, ZETA], per_pass=True)
    score = (plus - minus) / (2 * step)
    curvature = (plus - 2 * truth + minus) / step ** 2
    J, H = float(np.var(score, ddof=1)), float(-np.mean(curvature))
    print(f"score at the truth: mean {score.mean():+.3f} +- {score.std(ddof=1) / math.sqrt(n):.3f} 1/Hz")
    print(f"per-pass information of f2: J (score variance) {J:.3f} +- {J * math.sqrt(2 / (n - 1)):.3f} 1/Hz^2, "
          f"-H (mean curvature) {H:.3f} +- {curvature.std(ddof=1) / math.sqrt(n):.3f} 1/Hz^2")
    print("  passes   sd 1/sqrt(NJ)   sd 1/sqrt(-NH)   sandwich sqrt(J/N)/(-H)   (% of f2)")
    for N in sorted(set(args.group) | {1, 3, 20}):
        print(f"  {N:6d}   {100 / math.sqrt(N * J) / F2:10.2f}   {100 / math.sqrt(N * H) / F2 if H > 0 else math.nan:12.2f}"
              f"   {100 * math.sqrt(J / N) / H / F2 if H > 0 else math.nan:14.2f}")

    total = each
    for size in args.group:
        errors = []
        for k in range(n // size):
            summed = total[:, k * size:(k + 1) * size].sum(axis=1)
            i = int(np.argmax(summed))
            x = grid[i]
            if 0 < i < grid.size - 1:
                a, b, c = summed[i - 1], summed[i], summed[i + 1]
                x += 0.5 * (a - c) / (a - 2 * b + c) * (grid[1] - grid[0])
            errors.append(x / F2 - 1)
        errors = np.array(errors)
        inside = np.abs(errors) <= 0.02
        rms = math.sqrt(np.mean(errors[inside] ** 2)) if inside.any() else math.nan
        print(f"ideal estimate from {size} passes: {inside.sum()}/{errors.size} within 2 %; RMS of those "
              f"{100 * rms:.2f} %; the others at {np.round(100 * errors[~inside], 1).tolist()} %")


if __name__ == "__main__":
    main()
