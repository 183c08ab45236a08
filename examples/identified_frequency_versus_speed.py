"""How well are the bridge frequencies identified at each vehicle speed, per estimator?

The paper's two-axle case (noise-free, class A road) at speeds from 5 to
30 m/s: each pass is estimated with every estimator named and its residual
contact-point response identified by the moving-observer fit
(:func:`vbitools.identification.moving_observer.identify_bridge_frequencies`).  Prints the
identified f1, f2 with their errors against the finite-element values, and
the raw spectral peaks for comparison; with ``figure=`` it draws the errors
against speed.
"""

import numpy as np

from vbitools.identification.moving_observer import identify_bridge_frequencies
from vbitools.pipeline.scenario import load_scenario
from vbitools.pipeline.estimate import prepare_estimation, solve_estimation


def main(speeds=(5.0, 10.0, 15.0, 20.0, 25.0, 30.0), estimators=("aks", "residual"), noise=0.0,
         figure=None) -> dict:
    print(f"{'speed (m/s)':>11} {'estimator':>9} {'f1 (Hz)':>8} {'error':>8} {'f2 (Hz)':>8} {'error':>8}"
          f" {'raw f1':>7} {'raw f2':>7}")
    errors = {f"{method} f{n}": [] for method in estimators for n in (1, 2)}
    for speed in speeds:
        scenario = load_scenario("paper-two-axle", [f"run.speed={speed}", "run.entry_time=2.0",
                                                    f"sensors.noise={noise}", "sensors.seed=1"])
        problem = prepare_estimation(scenario)
        for method in estimators:
            result = identify_bridge_frequencies(solve_estimation(problem, method), modes=2)
            found, error, raw = result.identified_hz, result.relative_errors, result.raw_peaks_hz
            for n in (1, 2):
                errors[f"{method} f{n}"].append(error[n - 1])
            print(f"{speed:>11.1f} {method:>9} {found[0]:>8.3f} {100 * error[0]:>7.2f}% {found[1]:>8.3f}"
                  f" {100 * error[1]:>7.2f}% {raw[0]:>7.2f} {raw[1]:>7.2f}")
    if figure is not None:
        from vbitools.plotting import plot_identification_study

        plot_identification_study(speeds, errors, labels=list(errors), xlabel="Vehicle speed (m/s)",
                                  title=f"Identified bridge frequencies vs speed ({100 * noise:g} % noise)",
                                  path=figure)
    return {key: np.array(value) for key, value in errors.items()}


if __name__ == "__main__":
    import sys

    main(figure=sys.argv[1] if len(sys.argv) > 1 else None)
