"""Speed of reading and writing recordings, and of estimating from one.

Data: a synthetic recording of the paper's six sensor channels (time plus
six columns of normal random numbers, 1 % of the cells missing), written
and read as CSV and NPZ; then ``estimate_recording`` on the paper-two-axle
vehicle and sensors for the same number of samples (the filter's cost; its
answer on random data is meaningless, only the time counts).

Run::

    OMP_NUM_THREADS=1 python benchmarks/bench_recording.py [--samples 1000000]

Prints rows/s for CSV write (``vbitools._io.save_csv``), CSV read (the
numpy.loadtxt path of ``vbitools.sensing.recordings.read_recording``), the careful
cell-by-cell CSV parser (forced by a quoted header), NPZ write and read,
and samples/s of ``estimate_recording`` with the scenario's AKF on the
first ``--estimate-samples`` rows, complete and with the 1 % missing cells.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import argparse  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

CHANNELS = ("body_acceleration", "pitch_acceleration", "axle0_acceleration", "axle1_acceleration",
            "suspension0_elongation", "suspension1_elongation")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=1_000_000, help="rows of the recording (default 1e6)")
    parser.add_argument("--estimate-samples", type=int, default=100_000,
                        help="samples given to estimate_recording (default 1e5)")
    args = parser.parse_args()

    from vbitools._io import load_arrays, save_arrays, save_csv
    from vbitools.sensing.recordings import Recording, read_recording
    from vbitools.pipeline.estimate import estimate_recording

    n = args.samples
    rng = np.random.default_rng(0)
    columns = {"time": np.arange(n) * 1e-3}
    for name in CHANNELS:
        values = rng.standard_normal(n)
        values[rng.random(n) < 0.01] = np.nan
        columns[name] = values

    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        start = time.perf_counter()
        csv_path = save_csv(folder / "recording.csv", columns)
        csv_write = time.perf_counter() - start
        start = time.perf_counter()
        recording = read_recording(csv_path)
        csv_read = time.perf_counter() - start
        exact = all(np.array_equal(recording.channels[name], columns[name], equal_nan=True) for name in CHANNELS)

        careful_rows = min(n, 200_000)
        text = csv_path.read_text()
        lines = text.split("\n", careful_rows + 1)[: careful_rows + 1]
        quoted = folder / "quoted.csv"
        quoted.write_text('"time"' + "\n".join(lines)[4:] + "\n")
        start = time.perf_counter()
        read_recording(quoted)
        careful = time.perf_counter() - start

        start = time.perf_counter()
        npz_path = save_arrays(folder / "recording.npz", columns)
        npz_write = time.perf_counter() - start
        start = time.perf_counter()
        load_arrays(npz_path)
        npz_read = time.perf_counter() - start
        size = csv_path.stat().st_size

    m = min(n, args.estimate_samples)
    timings = {}
    warm_up = {k: np.nan_to_num(columns[k][:1000]) for k in CHANNELS}   # imports and first model build
    estimate_recording("paper-two-axle", Recording(time=columns["time"][:1000], channels=warm_up))
    for label, fill in (("complete", True), ("1 % missing", False)):
        channels = {k: np.nan_to_num(columns[k][:m]) if fill else columns[k][:m] for k in CHANNELS}
        start = time.perf_counter()
        outcome = estimate_recording("paper-two-axle", Recording(time=columns["time"][:m], channels=channels))
        timings[label] = time.perf_counter() - start

    print(f"recording: {n:,} rows x {len(columns)} columns, CSV {size / 1e6:.1f} MB, round trip exact: {exact}")
    print(f"CSV write (save_csv)                 {n / csv_write:12,.0f} rows/s")
    print(f"CSV read (loadtxt path)              {n / csv_read:12,.0f} rows/s")
    print(f"CSV read (careful parser, {careful_rows:,} rows) {careful_rows / careful:12,.0f} rows/s")
    print(f"NPZ write                            {n / npz_write:12,.0f} rows/s")
    print(f"NPZ read                             {n / npz_read:12,.0f} rows/s")
    for label, seconds in timings.items():
        print(f"estimate_recording ({outcome.result.method}, {m:,} samples, {label}) {m / seconds:12,.0f} samples/s")


if __name__ == "__main__":
    main()
