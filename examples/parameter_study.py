"""How do speed, road class, sensor noise and the sensor set change the estimation error and the identified frequency?

Runs the study file ``speed_road_noise_sensors.toml`` beside this script (a
2 x 2 x 2 x 2 grid of short runs of the paper's two-axle truck, 16 runs) with
:mod:`vbitools.studies.study`, the same as::

    vbitools study examples/speed_road_noise_sensors.toml --out study-out

and prints, for each noise level and every value of the other keys, the
median (over the remaining keys) of the worst wheel's relative RMS error of
the contact-point acceleration, of the residual response's error, and of the
error of the first bridge frequency identified from the estimated residual
(and in how many runs it was found).
"""

import tempfile
from pathlib import Path

import numpy as np

from vbitools.executors import ProcessExecutor, SerialExecutor
from vbitools.studies.study import load_study, read_results, run_study

STUDY = Path(__file__).with_name("speed_road_noise_sensors.toml")


def main(out=None, workers=None) -> None:
    """Run the study (in this process unless ``workers`` is given) and print the medians by key."""
    study = load_study(STUDY)
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(out) if out is not None else Path(scratch)
        executor = SerialExecutor() if workers is None else ProcessExecutor(workers=workers)
        run_study(study, folder, executor=executor, figure=out is not None)
        rows = [row for row in read_results(folder) if row["status"] == "ok"]
    for noise in sorted({row["sensors.noise"] for row in rows}):
        print(f"sensor noise {100 * noise:g} % of each channel's RMS")
        print(f"  {'key':<20} {'value':<30} {'runs':>4} {'error (worst wheel)':>20} {'residual error':>15} "
              f"{'|f1 error|':>11}")
        noisy = [row for row in rows if row["sensors.noise"] == noise]
        for key in study.keys:
            if key == "sensors.noise":
                continue
            values = []
            for row in noisy:
                if row[key] not in values:
                    values.append(row[key])
            for value in values:
                chosen = [row for row in noisy if row[key] == value]
                error = np.median([row["rel_rms_error"] for row in chosen])
                residual = np.median([row["residual_rel_rms_error"] for row in chosen])
                # f1 is empty where no spectral peak lies within 20 % of the bridge's first frequency.
                f1 = [abs(row["frequency_error_f1"]) for row in chosen if np.isfinite(row["frequency_error_f1"])]
                f1_text = f"{100 * np.median(f1):>9.2f} %" if f1 else f"{'none':>11}"
                print(f"  {key:<20} {str(value):<30} {len(chosen):>4} {100 * error:>18.2f} % "
                      f"{100 * residual:>13.1f} % {f1_text}  ({len(f1)} found)")


if __name__ == "__main__":
    from vbitools.executors import default_workers

    main(out="speed_road_noise_sensors-out", workers=default_workers())
