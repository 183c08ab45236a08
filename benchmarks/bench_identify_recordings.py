"""Wall time of ``vbitools identify SCENARIO --data FILE ...`` on many recordings (the whole command).

Data: one crossing of the paper's two-axle truck (``paper-two-axle`` with
``run.entry_time = 1.5``, ``run.tail_time = 0.5``, ``run.substeps = 10``:
3781 samples at 1 ms), measured ``--recordings`` times with 0.2 % sensor
noise and a new noise seed each time, written as CSV files (time plus the
six sensor channels, no position column: the crossing comes from
``run.speed`` and ``run.entry_time``).  Then the command runs once in a
fresh process, as a user would start it, over all the files (spread over
the local worker processes of :class:`vbitools.executors.ProcessExecutor`
from four files on, with the first-order-hold model a recording calls
for), and its wall time is printed with the CPU time of the command and its
workers and the machine's CPU count and load (the wall time on a busy
machine is the CPU time shared with the other processes; on an idle one it
is about the CPU time over the cores).

Run::

    python benchmarks/bench_identify_recordings.py [--recordings 20] [--estimator akf]
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

OVERRIDES = ("run.entry_time=1.5", "run.tail_time=0.5", "run.substeps=10")


def write_recordings(folder: Path, count: int, noise: float = 0.002) -> list[Path]:
    """``count`` CSV recordings of one crossing, each with its own sensor-noise seed."""
    from vbitools.pipeline.scenario import load_scenario
    from vbitools.sensing.sensors import SensorSpec, measure
    from vbitools.simulation.coupled import simulate

    scenario = load_scenario("paper-two-axle", list(OVERRIDES))
    run = simulate(scenario.bridge_model(), scenario.vehicle_model(), scenario.road_profile(),
                   scenario.run_settings())
    paths = []
    for seed in range(count):
        spec = SensorSpec.from_section({**scenario["sensors"], "noise": noise, "seed": seed})
        measured = measure(run, spec)
        path = folder / f"crossing{seed:02d}.csv"
        np.savetxt(path, np.column_stack([run.time, measured.values]), delimiter=",",
                   header=",".join(["time", *measured.names]), comments="", fmt="%.10g")
        paths.append(path)
    return paths


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recordings", type=int, default=20)
    parser.add_argument("--estimator", default=None)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        paths = write_recordings(Path(folder), args.recordings)
        command = [sys.executable, "-m", "vbitools.cli", "identify", "paper-two-axle",
                   "--set", "run.entry_time=1.5", "--set", 'model.discretization="foh"', "--json",
                   "--data", *map(str, paths)]
        if args.estimator:
            command[5:5] = ["--estimator", args.estimator]
        load = os.getloadavg()[0]
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        started = time.perf_counter()
        finished = subprocess.run(command, capture_output=True, text=True, check=False)
        elapsed = time.perf_counter() - started
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if finished.returncode != 0:
        sys.exit(finished.stderr)
    import json

    document = json.loads(finished.stdout)
    print(f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}, "
          f"load average {load:.1f} at the start")
    print(f"vbitools identify paper-two-axle --data ({args.recordings} CSV recordings of 3781 samples), "
          f"estimator {document['estimator']}: {elapsed:.1f} s wall, {cpu:.1f} s CPU (command and workers)")
    print(f"identified {document['identified_hz']} Hz, passes used {document['passes_used']}")


if __name__ == "__main__":
    main()
