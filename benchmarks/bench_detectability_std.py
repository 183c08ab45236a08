"""Per-pass f1 error and reported standard deviation of the detectability study's passes.

The passes of ``benchmarks/detectability_goal.toml`` without the temperature
draw (the bridge at its reference temperature, so the design frequencies the
identification starts from are the bridge's own): paper two-axle truck at
20 m/s, 1 % sensor noise, integrated at 0.1 ms and sampled at 2 ms,
first-order hold, the ``residual`` estimator; pass k has road and sensor seed
k. Prints, for f1: the passes in which it was found and reported (sound),
the mean, standard deviation, 5 % and 1 % quantiles of the relative error
against the finite-element frequency, the median reported std, and the
normalised errors ``z = error / std`` (RMS, fraction beyond 2 and 3). Run::

    OMP_NUM_THREADS=1 python benchmarks/bench_detectability_std.py [--passes 30]

(about 3 s of wall time per pass.)
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from vbitools.studies.coverage import coverage_pass

OVERRIDES = ("run.speed=20.0", "run.time_step=2e-3", "run.substeps=20", "model.discretization='foh'")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--passes", type=int, default=30)
    parser.add_argument("--noise", type=float, default=0.01)
    args = parser.parse_args()
    started = time.perf_counter()
    rows = []
    for seed in range(1, args.passes + 1):
        ident = coverage_pass(args.noise, seed, method="residual", overrides=OVERRIDES)
        rows.append((ident.identified_hz[0], ident.uncertainty_hz[0], ident.bridge_frequencies_hz[0],
                     bool(ident.fit.sound[0]) if getattr(ident, "fit", None) is not None else True))
    f, s, fe, sound = (np.array(c) for c in zip(*rows))
    found = np.isfinite(f)
    error = f[found] / fe[found] - 1.0
    z = (f[found] - fe[found]) / s[found]
    print(f"{args.passes} passes, noise {args.noise:.2%} ({time.perf_counter() - started:.0f} s)")
    print(f"f1 found in {found.sum()}/{args.passes} (sound {int(sound[found].sum())}); relative error mean "
          f"{100 * error.mean():+.3f} %, std {100 * error.std(ddof=1):.3f} %, 5 % quantile "
          f"{100 * np.quantile(error, 0.05):+.3f} %, 1 % quantile {100 * np.quantile(error, 0.01):+.3f} %, "
          f"min {100 * error.min():+.3f} %, max {100 * error.max():+.3f} %")
    print(f"reported std: median {100 * np.median(s[found] / fe[found]):.3f} %, range "
          f"{100 * np.min(s[found] / fe[found]):.3f}-{100 * np.max(s[found] / fe[found]):.3f} % of f1")
    print(f"z = error / std: RMS {np.sqrt(np.mean(z ** 2)):.2f}, |z| > 2 in {np.mean(np.abs(z) > 2):.0%}, "
          f"|z| > 3 in {np.mean(np.abs(z) > 3):.0%}")


if __name__ == "__main__":
    main()
