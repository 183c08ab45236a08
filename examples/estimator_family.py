"""Which input-state estimator recovers the contact-point acceleration best, and how does noise change that?

The paper's two-axle case (30 m bridge, class A road, 20 m/s) with sensor noise
from 0 to 5 % of each channel's RMS and three sensor sets, estimated by every
registered estimator of the Kalman family except the moving-horizon estimator
(``mhe``, which solves the same problem as ``aks`` far more slowly):

* ``akf``, ``aks``, ``dkf``: random-walk input, Q_lambda by maximum innovation
  likelihood (the AKF's ``"auto"``; the dual filter takes the same value);
* ``gplfm``, ``gplfm-smoother``: Matérn-5/2 latent force, length scale and
  variance by maximum likelihood (``"auto"``);
* without noise, where the likelihood has nothing to balance, the settings of
  the accuracy tests (:data:`NOISE_FREE_SETTINGS`);
* ``jis``, ``jis-smoother``: no input model, on the zero-order-hold model, where
  they take the one-sample-delay form (the Tustin model has invariant zeros at
  z = -1, where the joint input-state filter cannot work; docs/estimation.md).
  On the body+elongations set the ZOH model has a sampling zero near -1 too
  (relative degree 2), and the errors show it.

Prints the larger of the two wheels' relative RMS errors (after the first
second) per estimator and noise level, and draws error against noise, one
panel per sensor set (``--figure``). The test suite runs a quick version
(``main(quick=True, ...)``: a 2 s approach instead of 5 s, fewer noise levels,
one sensor set, no figure).
"""

from __future__ import annotations

import argparse
import warnings

import numpy as np

from vbitools.signals.analysis import relative_rms_error
from vbitools.estimation import estimate
from vbitools.pipeline.scenario import load_scenario
from vbitools.pipeline.estimate import ERROR_START, measurement_covariance, prepare_estimation

SENSOR_SETS = {
    "all": ('["body", "pitch", "axle0", "axle1"]', '["suspension0", "suspension1"]'),
    "accelerations": ('["body", "pitch", "axle0", "axle1"]', "[]"),
    "body+elongations": ('["body", "pitch"]', '["suspension0", "suspension1"]'),
}
ESTIMATORS = ("akf", "aks", "dkf", "jis", "jis-smoother", "gplfm", "gplfm-smoother")
STATE_VARIANCE = 4e-11   # the paper scenarios' Q_x (basis coordinates of the contact-point model)
#: Without noise the likelihood has nothing to balance (docs/estimation.md): the settings of the
#: accuracy tests (tests/test_estimation_accuracy.py, tests/test_estimator_family.py) instead.
NOISE_FREE_SETTINGS = {
    "akf": {"input_variance": 1e6}, "aks": {"input_variance": 1e6}, "dkf": {"input_variance": 1.0},
    "gplfm": {"length_scale": 5e-4, "force_variance": 1e6},
    "gplfm-smoother": {"length_scale": 2e-3, "force_variance": 1e3},
}


def errors_for(sensor_set: str, noise: float, *, quick: bool) -> dict[str, float]:
    """Larger per-wheel relative RMS error of every estimator on one sensor set and noise level."""
    accelerations, elongations = SENSOR_SETS[sensor_set]
    overrides = [f"sensors.accelerations={accelerations}", f"sensors.elongations={elongations}",
                 f"sensors.noise={noise}", "sensors.seed=1"] + (["run.entry_time=2.0"] if quick else [])
    errors: dict[str, float] = {}
    tuned: dict[str, dict] = {}
    for discretization in ("tustin", "zoh"):
        problem = prepare_estimation(load_scenario("paper-two-axle",
                                                   overrides + [f"model.discretization={discretization}"]))
        R = measurement_covariance(problem.measurements, "noise")
        window = problem.simulation.time >= problem.simulation.time[0] + ERROR_START
        actual = problem.simulation.contact_acceleration[window]
        names = ("jis", "jis-smoother") if discretization == "zoh" else \
            tuple(name for name in ESTIMATORS if not name.startswith("jis"))
        for name in names:
            if noise == 0.0:
                settings = NOISE_FREE_SETTINGS.get(name, {})
            elif name in ("akf", "gplfm"):
                settings = {"input_variance": "auto"} if name == "akf" else {}
            elif name in ("aks", "dkf"):
                settings = tuned["akf"]
            elif name == "gplfm-smoother":
                settings = tuned["gplfm"]
            else:
                settings = {}
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")   # ringing / unstable-inversion warnings: the errors show them
                try:
                    result = estimate(problem.system, problem.measurements.values, method=name,
                                      measurement_variance=R,
                                      state_variance=STATE_VARIANCE,
                                      **settings)
                except ValueError:
                    errors[name] = np.inf   # e.g. the dual filter diverges
                    continue
            if name == "akf" and noise > 0.0:
                tuned["akf"] = {"input_variance": result.details["input_variance_search"].best}
            if name == "gplfm" and noise > 0.0:
                tuned["gplfm"] = {"length_scale": result.details["length_scale"],
                                  "force_variance": result.details["force_variance"]}
            errors[name] = float(np.max(relative_rms_error(result.input_estimate[window], actual)))
    return {name: errors[name] for name in ESTIMATORS}


def main(noise_levels=(0.0, 0.01, 0.02, 0.05), sensor_sets=tuple(SENSOR_SETS), quick: bool = False,
         figure: str | None = None) -> dict:
    noise_levels, sensor_sets = tuple(noise_levels), tuple(sensor_sets)
    table = {}
    for sensor_set in sensor_sets:
        print(f"sensor set: {sensor_set}")
        print(f"  {'estimator':15s}" + "".join(f"{f'{100 * noise:.0f} % noise':>14s}" for noise in noise_levels))
        results = [errors_for(sensor_set, noise, quick=quick) for noise in noise_levels]
        for name in ESTIMATORS:
            row = [result[name] for result in results]
            table[sensor_set, name] = row
            print(f"  {name:15s}" + "".join(f"{100 * value:12.2f} %" for value in row))
        for noise, result in zip(noise_levels, results):
            best = min(result, key=result.get)
            print(f"  best at {100 * noise:.0f} % noise: {best} ({100 * result[best]:.2f} %)")
    if figure:
        _plot(table, noise_levels, sensor_sets, figure)
        print(f"figure: {figure}")
    return table


def _plot(table, noise_levels, sensor_sets, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from vbitools.plotting import save_figure
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(sensor_sets), figsize=(4.2 * len(sensor_sets), 3.6), sharey=True, squeeze=False)
    percent = 100 * np.array(noise_levels)
    for axis, sensor_set in zip(axes[0], sensor_sets):
        for name in ESTIMATORS:
            values = 100 * np.array(table[sensor_set, name])
            axis.semilogy(percent, np.where(np.isfinite(values), values, np.nan), marker="o", label=name)
        axis.axhline(3.0, color="0.6", lw=0.8, ls=":")
        axis.axhline(15.0, color="0.6", lw=0.8, ls="--")
        axis.set_title(sensor_set)
        axis.set_xlabel("sensor noise (% of channel RMS)")
    axes[0][0].set_ylabel("relative RMS error, worse wheel (%)")
    axes[0][-1].legend(fontsize="small")
    fig.tight_layout()
    save_figure(fig, path)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--figure", default="estimator_family.png", help="output figure (PNG)")
    parser.add_argument("--quick", action="store_true", help="short approach, as in the test suite")
    arguments = parser.parse_args()
    main(quick=arguments.quick, figure=arguments.figure)
