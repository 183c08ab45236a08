"""Coverage of the moving-observer identification's standard deviation, and its detection rate.

A seeded Monte-Carlo (``vbitools.studies.coverage``): paper two-axle
case at 20 m/s on class A roads, ``run.substeps = 10`` with the first-order-hold
discretisation, the per-wheel smoother (``aks``) with automatic tuning; pass k
has road and sensor seed k.  For each noise level it prints how many passes
reported each mode, the fraction of reported modes whose error against the
finite-element frequency is within 2 standard deviations and beyond 3, the
RMS normalised error per mode, and the same for groups of
passes combined by ``combine_identifications``.

Run::

    python benchmarks/bench_identification_coverage.py [--passes 50] [--noise 0.005 0.02] [--group 5]

(about 3-4 s of CPU per pass.)
"""

from __future__ import annotations

import argparse
import time


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--passes", type=int, default=50, help="passes per noise level (seeds 1..N)")
    parser.add_argument("--noise", type=float, nargs="+", default=[0.005, 0.02], help="sensor noise, fraction of RMS")
    parser.add_argument("--group", type=int, default=5, help="passes per combined group")
    args = parser.parse_args()

    from vbitools.studies.coverage import coverage_study

    for noise in args.noise:
        started = time.process_time()
        summary = coverage_study(noise, range(1, args.passes + 1), group_size=args.group)
        for line in summary.lines():
            print(line)
        print(f"  ({time.process_time() - started:.0f} s CPU)")


if __name__ == "__main__":
    main()
