"""Throughput of ``vbitools monitor``: recordings identified per second and per worker.

The recordings: ``--distinct`` (default 25) passes of the paper's two-axle
truck over the 30 m bridge (``paper-two-axle``: 1 ms step, 5 s approach,
about 7,800 samples, six channels; road seed 1, 2, ... and a bridge
temperature of 5-25 deg C), each simulated once and written as an NPZ
recording, then copied until the manifest has ``--recordings`` rows (default
50) over two bridges: every copy is its own file, so every row is identified
(the cache is keyed by file). ``vbitools monitor`` then runs on
``--workers`` local worker processes (default 2) into a fresh folder.

Run::

    python benchmarks/bench_monitor.py [--recordings 50] [--workers 2] [--distinct 25]

Prints the wall time of each stage -- checking the manifest and reading the
recordings' headers, identifying (worker start-up included), writing the
outputs and figures -- the recordings per second, the mean wall and CPU time
of one identification on its worker and of its two parts (estimation of the
contact-point accelerations, fit of the bridge modes, timed in this process
on one recording), the throughput per worker, the workers a 10^6-recording
manifest needs to finish in 24 h, and the load average.
"""

from __future__ import annotations

import argparse
import csv
import os
import shutil
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from vbitools._io import save_arrays
from vbitools.monitoring.manifest import check_recordings, read_manifest
from vbitools.monitoring.runner import IDENTIFIED_FILE, identify_pass, run_monitor
from vbitools.pipeline.scenario import load_scenario
from vbitools.pipeline.estimate import prepare_estimation


def write_series(folder: Path, recordings: int, distinct: int) -> Path:
    """Simulate ``distinct`` passes and copy them into ``recordings`` manifest rows over two bridges."""
    rows = ["file,bridge,time,scenario,temperature"]
    temperatures = []
    for k in range(distinct):
        temperature = round(15.0 + 10.0 * float(np.sin(0.7 * k)), 2)
        measurements = prepare_estimation(load_scenario(
            "paper-two-axle", [f"road.seed={k + 1}", f"bridge.temperature={temperature!r}"])).measurements
        save_arrays(folder / f"pass{k}.npz", {"time": measurements.time, **{
            name: measurements.values[:, i] for i, name in enumerate(measurements.names)}})
        temperatures.append(temperature)
    for n in range(recordings):
        bridge, index = ("A", n // 2) if n % 2 == 0 else ("B", n // 2)
        source = n % distinct
        name = f"rec{n:06d}.npz"
        shutil.copy(folder / f"pass{source}.npz", folder / name)
        day, hour = divmod(index, 24)
        rows.append(f"{name},{bridge},2026-01-01T00:00:00,paper-two-axle,{temperatures[source]}".replace(
            "2026-01-01T00:00:00", f"2026-{1 + day // 28:02d}-{1 + day % 28:02d}T{hour:02d}:00:00"))
    manifest = folder / "manifest.csv"
    manifest.write_text("\n".join(rows) + "\n")
    return manifest


def stages_of_one(folder: Path) -> tuple[float, float]:
    """CPU time of the estimation and of the whole identification of one recording, in this process, s."""
    from vbitools.sensing.recordings import read_recording
    from vbitools.pipeline.estimate import estimate_recording

    scenario = load_scenario("paper-two-axle")
    recording = read_recording(folder / "pass0.npz")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        identify_pass(scenario, recording)   # warm up (imports, caches)
        started = time.thread_time()
        for _ in range(3):
            estimate_recording(scenario, recording)
        estimation = (time.thread_time() - started) / 3
        started = time.thread_time()
        for _ in range(3):
            identify_pass(scenario, recording)
        whole = (time.thread_time() - started) / 3
    return estimation, whole


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--recordings", type=int, default=50)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--distinct", type=int, default=25)
    args = parser.parse_args()
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        started = time.perf_counter()
        manifest = write_series(folder, args.recordings, min(args.distinct, args.recordings))
        print(f"simulated {min(args.distinct, args.recordings)} passes, {args.recordings} recordings: "
              f"{time.perf_counter() - started:.1f} s")
        load = os.getloadavg()[0]
        started = time.perf_counter()
        checked = read_manifest(manifest)
        check_recordings(checked)
        checking = time.perf_counter() - started
        started = time.perf_counter()
        report = run_monitor(checked, folder / "out", workers=args.workers, figures=False)
        total = time.perf_counter() - started
        started = time.perf_counter()
        run_monitor(checked, folder / "out", workers=args.workers, figures=True)   # nothing left to identify
        rerun = time.perf_counter() - started
        with open(folder / "out" / IDENTIFIED_FILE, newline="") as handle:
            rows = list(csv.DictReader(handle))
        run_time = np.mean([float(row["run_time"]) for row in rows])
        cpu_time = np.mean([float(row["cpu_time"]) for row in rows])
        ok = sum(row["status"] == "ok" for row in rows)
        estimation, whole = stages_of_one(folder)
        load_end = os.getloadavg()[0]
    rate = args.recordings / total
    per_worker = rate / args.workers
    cpu_rate = 1.0 / cpu_time
    print(f"manifest check (rows, scenarios, recording headers): {checking:.2f} s "
          f"({1e3 * checking / args.recordings:.2f} ms per recording)")
    print(f"monitor, {args.workers} workers: {total:.1f} s for {args.recordings} recordings ({ok} ok) = "
          f"{rate:.2f} recordings/s, {per_worker:.2f} per worker ({report.summary_line()[:60]}...)")
    print(f"re-run with nothing to identify, outputs and {2} figures: {rerun:.2f} s")
    print(f"one identification on its worker: wall {run_time:.3f} s, CPU {cpu_time:.3f} s "
          f"(estimation {estimation:.3f} s CPU, mode fit and the rest {whole - estimation:.3f} s CPU, "
          f"timed in this process)")
    print(f"CPU-bound throughput: {cpu_rate:.2f} recordings/s per worker with a free core; "
          f"10^6 recordings in 24 h need {1e6 * cpu_time / 86400:.0f} such workers "
          f"({1e6 / (per_worker * 86400):.0f} at the measured per-worker rate)")
    print(f"load average: {load:.1f} at the start, {load_end:.1f} at the end")


if __name__ == "__main__":
    main()
