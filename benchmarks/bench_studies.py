"""Wall time of a parameter study on local processes and on a Dask LocalCluster.

The study: ``--runs`` (default 100) full runs of the paper's two-axle case
(``paper-two-axle``: 1 ms step, 5 s approach, about 7 800 samples;
simulate + estimate + identify), with the speed drawn uniformly in
[15, 25] m/s and the road seed in [1, 1000]. It is run three times into
fresh folders:

1. one local worker process (``--workers 1``),
2. two local worker processes (``--workers 2``; goal: 100 runs in 60 s or less),
3. a ``dask.distributed.LocalCluster`` with two single-threaded worker
   processes (skipped without ``dask[distributed]`` or with ``--no-dask``).

Run::

    python benchmarks/bench_studies.py [--runs 100] [--no-dask]

Prints, per executor, the wall time (process start-up included, summary
figure excluded), runs per second, the speed-up over one worker, the mean
wall and CPU time of one run on its worker (on a shared machine the wall time
grows, the CPU time does not), whether the rows equal those of one worker
(every column but the two times), and the load average.
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
import time
from pathlib import Path

from vbitools.studies.study import Study, read_results, run_study


def benchmark_study(runs: int) -> Study:
    return Study(scenario="paper-two-axle", name="bench",
                 random={"run.speed": {"uniform": [15.0, 25.0]}, "road.seed": {"integers": [1, 1000]}},
                 samples=runs, seed=0)


def timed(study: Study, folder: Path, **executor) -> tuple[float, list[dict]]:
    started = time.perf_counter()
    report = run_study(study, folder, figure=False, **executor)
    elapsed = time.perf_counter() - started
    if not report.complete or report.ran != study.samples:
        raise RuntimeError(f"study did not run every run: {report}")
    return elapsed, read_results(folder)


def same_rows(a: list[dict], b: list[dict]) -> bool:
    def clean(row):
        return {k: ("nan" if isinstance(v, float) and math.isnan(v) else v) for k, v in row.items()
                if k not in ("run_time", "cpu_time")}

    return [clean(row) for row in a] == [clean(row) for row in b]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=100)
    parser.add_argument("--no-dask", action="store_true", help="skip the LocalCluster case")
    args = parser.parse_args()
    study = benchmark_study(args.runs)
    results = []
    with tempfile.TemporaryDirectory() as scratch:
        root = Path(scratch)
        for workers in (1, 2):
            elapsed, rows = timed(study, root / f"local-{workers}", workers=workers)
            results.append((f"local processes, --workers {workers}", elapsed, rows))
        if not args.no_dask:
            try:
                from distributed import LocalCluster
            except ImportError:
                print("dask[distributed] is not installed: LocalCluster case skipped")
            else:
                with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
                    elapsed, rows = timed(study, root / "dask", scheduler=cluster.scheduler_address)
                results.append(("Dask LocalCluster, 2 workers x 1 thread", elapsed, rows))
    reference_time, reference_rows = results[0][1], results[0][2]
    failed = sum(row["status"] != "ok" for row in reference_rows)
    print(f"study: {args.runs} runs of paper-two-axle (1 ms step, speed 15-25 m/s, random road seed), "
          f"{failed} failed")
    print(f"{'executor':<42} {'wall (s)':>9} {'runs/s':>8} {'speed-up':>9} {'run wall (s)':>13} "
          f"{'run CPU (s)':>12} {'same rows':>10}")
    for label, elapsed, rows in results:
        mean_run = sum(row["run_time"] for row in rows) / len(rows)
        mean_cpu = sum(row["cpu_time"] for row in rows) / len(rows)
        print(f"{label:<42} {elapsed:>9.1f} {len(rows) / elapsed:>8.2f} {reference_time / elapsed:>9.2f} "
              f"{mean_run:>13.3f} {mean_cpu:>12.3f} {'yes' if same_rows(rows, reference_rows) else 'NO':>10}")
    print(f"load average at the end: {', '.join(f'{v:.1f}' for v in os.getloadavg())} (2 would fill 2 cores)")


if __name__ == "__main__":
    main()
