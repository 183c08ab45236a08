"""Speed of the input-state estimator family beside the augmented Kalman filter.

Model: the paper's two-axle truck (Table 1), all four DOF accelerations and
both suspension elongations (8 states, 2 inputs, 6 outputs), sampled at
1 kHz. Data: the model driven by a Matérn-5/2 contact acceleration (length
scale 6 ms, variance 400 (m/s^2)^2, about what the latent force model finds
on the paper's road) plus white noise of 2 % of each channel's RMS. The
joint input-state estimators run on the zero-order-hold model (their
one-sample-delay form) and on the first-order-hold model (the direct form;
the Tustin model has invariant zeros at z = -1, see docs/estimation.md), the
others on the Tustin model.

Run on one core::

    OMP_NUM_THREADS=1 python benchmarks/bench_estimator_family.py [--samples 1000000]

Prints samples/s of every estimator through ``vbitools.estimation.estimate``
(the latent force model with given hyperparameters), and the wall time of the
latent force model's maximum-likelihood hyperparameter search on a
10^4-sample record (goal: under 10 s), each the best of three runs.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import argparse  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402

from vbitools.modelling import contact_point as contact_model  # noqa: E402
from vbitools.physics import vehicles  # noqa: E402
from vbitools.estimation import estimate, linear_recursion  # noqa: E402
from vbitools.estimation.gplfm import matern_state_space  # noqa: E402

LENGTH_SCALE = 6e-3        # s
FORCE_VARIANCE = 400.0     # (m/s^2)^2
RELATIVE_NOISE = 0.02


def paper_two_axle_system(method: str, dt: float = 1e-3):
    vehicle = vehicles.two_axle()
    continuous = contact_model.contact_point_model(vehicle, accelerations=vehicle.dof_names,
                                                   elongations=vehicle.suspension_names)
    return contact_model.discretize(continuous, dt, method=method)


def matern_input(n_time: int, n_inputs: int, rng) -> np.ndarray:
    Phi, Q, P = matern_state_space("matern52", length_scale=LENGTH_SCALE, force_variance=FORCE_VARIANCE, dt=1e-3)
    w, V = np.linalg.eigh(Q)
    root = V * np.sqrt(np.maximum(w, 0.0))
    inputs = np.empty((n_time, n_inputs))
    for i in range(n_inputs):
        states = linear_recursion(Phi, rng.standard_normal((n_time, 3)) @ root.T,
                                  np.linalg.cholesky(P) @ rng.standard_normal(3))
        inputs[:, i] = states[:-1, 0]
    return inputs


def measurements(sys_d, inputs, rng) -> tuple[np.ndarray, np.ndarray]:
    A, B, C, D = (np.asarray(getattr(sys_d, name)) for name in "ABCD")
    x = linear_recursion(A, inputs @ B.T, np.zeros(A.shape[0]))[:-1]
    y = x @ C.T + inputs @ D.T
    std = RELATIVE_NOISE * np.sqrt(np.mean(y**2, axis=0))
    return y + std * rng.standard_normal(y.shape), np.diag(std**2)


def timed(function, repeats: int = 3):
    best, value = np.inf, None
    for _ in range(repeats):
        started = time.perf_counter()
        value = function()
        best = min(best, time.perf_counter() - started)
    return best, value


ESTIMATORS = (
    ("akf", "tustin", {"input_variance": 100.0}),
    ("aks", "tustin", {"input_variance": 100.0}),
    ("jis", "zoh", {}),            # the one-sample-delay form (J_d = 0)
    ("jis-smoother", "zoh", {}),
    ("jis", "foh", {}),            # the direct form
    ("jis-smoother", "foh", {}),
    # the dual filter diverges here below Q_x of about 1e-7 (basis coordinates of the contact-point model)
    ("dkf", "tustin", {"input_variance": 30.0, "state_variance": 1e-6}),
    ("gplfm", "tustin", {"length_scale": LENGTH_SCALE, "force_variance": FORCE_VARIANCE}),
    ("gplfm-smoother", "tustin", {"length_scale": LENGTH_SCALE, "force_variance": FORCE_VARIANCE}),
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--samples", type=int, default=1_000_000)
    parser.add_argument("--search-samples", type=int, default=10_000)
    args = parser.parse_args()
    rng = np.random.default_rng(1)
    systems = {method: paper_two_axle_system(method) for method in ("tustin", "zoh", "foh")}
    inputs = matern_input(args.samples, 2, rng)
    data = {method: measurements(sys_d, inputs, rng) for method, sys_d in systems.items()}
    print(f"paper two-axle model, {args.samples} samples, 2 % noise, OMP_NUM_THREADS="
          f"{os.environ.get('OMP_NUM_THREADS')}")
    for name, discretisation, settings in ESTIMATORS:
        y, R = data[discretisation]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            seconds, result = timed(lambda: estimate(systems[discretisation], y, method=name, measurement_variance=R,
                                                     **{"state_variance": 1e-12, **settings}))
        error = np.sqrt(np.mean((result.input_estimate - inputs) ** 2)) / np.sqrt(np.mean(inputs**2))
        print(f"  {name:15s} ({discretisation:6s}) {args.samples / seconds:12,.0f} samples/s   "
              f"relative RMS error {100 * error:6.1f} %")
    y, R = data["tustin"]
    short = y[: args.search_samples]
    seconds, result = timed(lambda: estimate(systems["tustin"], short, method="gplfm", measurement_variance=R))
    search = result.details["hyperparameter_search"]
    print(f"  gplfm hyperparameter search on {args.search_samples} samples: {seconds:.2f} s "
          f"({search.evaluations} filter runs; length scale {1e3 * search.length_scale:.2f} ms, "
          f"force variance {search.force_variance:.0f} (m/s^2)^2; true {1e3 * LENGTH_SCALE:.1f} ms, "
          f"{FORCE_VARIANCE:.0f})")


if __name__ == "__main__":
    main()
