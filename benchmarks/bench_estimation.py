"""Speed and memory of the vbitools estimators, with a filterpy peer check.

Model: the paper's two-axle truck (Table 1) with all four DOF accelerations
and both suspension elongations measured (8 states + 2 augmented inputs,
6 outputs), Tustin-discretised at 1 kHz. Data: the model driven by a
random-walk contact acceleration plus white measurement noise.

Run on one core::

    OMP_NUM_THREADS=1 python benchmarks/bench_estimation.py [--samples 1000000]

Prints samples/s for our time-varying AKF, steady-state AKF, RTS smoother
and filterpy's ``KalmanFilter`` predict/update loop (on a shorter record),
the agreement with filterpy (must be below 1e-8), and the smoother's peak
memory per sample.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import argparse  # noqa: E402
import time  # noqa: E402
import tracemalloc  # noqa: E402

import numpy as np  # noqa: E402

from vbitools.modelling import contact_point as contact_model  # noqa: E402
from vbitools.physics import vehicles  # noqa: E402
from vbitools.estimation import augmented_model, kalman_filter, rts_smoother, steady_state_filter  # noqa: E402

INPUT_VARIANCE = 1.0          # (m/s^2)^2 per sample, random-walk increment
MEASUREMENT_STD = 1e-3        # m/s^2 and m, all channels


def paper_two_axle_system(dt: float = 1e-3):
    vehicle = vehicles.two_axle()
    continuous = contact_model.contact_point_model(vehicle, accelerations=vehicle.dof_names,
                                                   elongations=vehicle.suspension_names)
    return contact_model.discretize(continuous, dt)


def simulated_measurements(sys_d, n_time: int, seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    from scipy.signal import dlsim

    rng = np.random.default_rng(seed)
    inputs = np.cumsum(rng.normal(scale=np.sqrt(INPUT_VARIANCE), size=(n_time, sys_d.ninputs)), axis=0)
    _, outputs, _ = dlsim((sys_d.A, sys_d.B, sys_d.C, sys_d.D, sys_d.dt), inputs)
    outputs = outputs + rng.normal(scale=MEASUREMENT_STD, size=outputs.shape)
    return inputs, outputs


def filterpy_filter(model, measurements, x0, P0) -> np.ndarray:
    from filterpy.kalman import KalmanFilter

    kf = KalmanFilter(dim_x=model.n_augmented, dim_z=model.n_outputs)
    kf.F, kf.H, kf.Q, kf.R = model.A.copy(), model.C.copy(), model.Q.copy(), model.R.copy()
    kf.x, kf.P = x0.copy().reshape(-1, 1), P0.copy()
    out = np.empty((measurements.shape[0], model.n_augmented))
    for k, y in enumerate(measurements):
        kf.update(y)          # filterpy's update is in Joseph form, like ours
        out[k] = kf.x[:, 0]
        kf.predict()
    return out


def timed(function, repeats: int = 3):
    best = np.inf
    for _ in range(repeats):
        started = time.perf_counter()
        value = function()
        best = min(best, time.perf_counter() - started)
    return best, value


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=1_000_000)
    parser.add_argument("--filterpy-samples", type=int, default=20_000)
    args = parser.parse_args()

    sys_d = paper_two_axle_system()
    model = augmented_model(sys_d, input_variance=INPUT_VARIANCE, measurement_variance=MEASUREMENT_STD**2)
    n = args.samples
    inputs, y = simulated_measurements(sys_d, n)
    print(f"model: {model.n_states} states + {model.n_inputs} inputs, {model.n_outputs} outputs; {n} samples")

    # P0 = I: a transient start, so the time-varying recursion has work to do.
    P0 = np.eye(model.n_augmented)
    x0 = np.zeros(model.n_augmented)

    seconds, forward = timed(lambda: kalman_filter(model, y, x0=x0, P0=P0))
    print(f"ours, time-varying AKF : {n / seconds:12,.0f} samples/s  "
          f"(covariance converged at sample {forward.converged_at[0]})")
    seconds, steady = timed(lambda: steady_state_filter(model, y, x0=x0))
    print(f"ours, steady-state AKF : {n / seconds:12,.0f} samples/s")
    seconds, smoothed = timed(lambda: rts_smoother(model, kalman_filter(model, y, x0=x0, P0=P0)))
    print(f"ours, RTS smoother     : {n / seconds:12,.0f} samples/s  (forward + backward)")

    error = np.sqrt(np.mean((smoothed.smoothed_states[:, model.n_states:] - inputs) ** 2))
    print(f"RMS input error: filter {np.sqrt(np.mean((forward.filtered_states[:, model.n_states:] - inputs) ** 2)):.3e},"
          f" smoother {error:.3e} m/s^2")

    short = y[: args.filterpy_samples]
    seconds, reference = timed(lambda: filterpy_filter(model, short, x0, P0), repeats=1)
    print(f"filterpy KalmanFilter  : {short.shape[0] / seconds:12,.0f} samples/s")
    ours = kalman_filter(model, short, x0=x0, P0=P0).filtered_states
    scale = np.max(np.abs(reference), axis=0)
    agreement = float(np.max(np.abs(ours - reference) / scale))
    print(f"max |ours - filterpy| / max|filterpy| per state: {agreement:.2e}  "
          f"({'OK' if agreement < 1e-8 else 'FAIL'}, target < 1e-8)")

    tracemalloc.start()
    rts_smoother(model, kalman_filter(model, y, x0=x0, P0=P0))
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    print(f"smoother peak memory   : {peak / n:12,.0f} bytes/sample (traced numpy allocations, "
          f"input record {y.nbytes / n:.0f} bytes/sample not counted)")


if __name__ == "__main__":
    main()
