"""Up to what sensor noise are the bridge frequencies still found, per estimator?

The paper's two-axle case at 72 km/h with sensor noise from 0 to 2 % of each
channel's RMS; at each level ``passes`` passes (road and sensor seeds 1, 2,
...) are estimated with every estimator named (the per-wheel smoother with
automatic tuning, and the residual-aware estimator with the smoother's tuned
road variance), identified by the moving-observer fit and combined
(:func:`vbitools.identification.moving_observer.combine_identifications`).  Prints the
combined f1, f2 and their errors, and the largest noise level at which each
is still found within 3 %; with ``figure=`` it draws the errors against noise.
"""

import numpy as np

from vbitools.estimation import estimate
from vbitools.identification.moving_observer import combine_identifications, identify_bridge_frequencies
from vbitools.pipeline.scenario import load_scenario
from vbitools.pipeline.estimate import EstimationOutcome, measurement_covariance, prepare_estimation

TOLERANCE = 0.03


def _outcome(problem, result):
    return EstimationOutcome(scenario=problem.scenario, simulation=problem.simulation,
                             measurements=problem.measurements, model=problem.model, system=problem.system,
                             result=result)


def main(noise_levels=(0.0, 0.001, 0.002, 0.005, 0.01, 0.02), estimators=("aks", "residual"), passes=3,
         figure=None) -> dict:
    print(f"{'noise (%)':>9} {'estimator':>9} {'f1 (Hz)':>8} {'error':>8} {'f2 (Hz)':>8} {'error':>8} {'found':>6}")
    errors = {f"{method} f{n}": [] for method in estimators for n in (1, 2)}
    for noise in noise_levels:
        per_method = {method: [] for method in estimators}
        for seed in range(1, passes + 1):
            problem = prepare_estimation(load_scenario("paper-two-axle", [
                f"sensors.noise={noise}", f"sensors.seed={seed}", f"road.seed={seed}"]))
            common = dict(time=problem.simulation.time,
                          state_variance=problem.scenario["estimator"]["state_variance"],
                          measurement_variance=measurement_covariance(problem.measurements, "noise"))
            smoother = estimate(problem.system, problem.measurements.values, method="aks", input_variance="auto",
                                **common)
            for method in estimators:
                if method == "aks":
                    result = smoother
                else:
                    result = estimate(problem.system, problem.measurements.values, method=method,
                                      crossing=problem.crossing,
                                      input_variance=float(smoother.input_variance[0, 0]), **common)
                per_method[method].append(identify_bridge_frequencies(_outcome(problem, result), modes=2))
        for method in estimators:
            combined = combine_identifications(per_method[method])
            error = combined.relative_errors
            for n in (1, 2):
                errors[f"{method} f{n}"].append(error[n - 1])
            found = "/".join(str(int(u)) for u in combined.passes_used)
            print(f"{100 * noise:>9.2f} {method:>9} {combined.identified_hz[0]:>8.3f} {100 * error[0]:>7.2f}%"
                  f" {combined.identified_hz[1]:>8.3f} {100 * error[1]:>7.2f}% {found:>6}")
    levels = np.asarray(noise_levels)
    for key, values in errors.items():
        within = np.abs(np.asarray(values)) <= TOLERANCE            # nan (not found) counts as outside
        # The largest level up to which every level is within tolerance.
        last = int(np.argmin(within)) - 1 if not np.all(within) else levels.size - 1
        text = f"{100 * levels[last]:g} %" if last >= 0 else "none"
        print(f"{key}: within {100 * TOLERANCE:g} % up to noise {text}")
    if figure is not None:
        from vbitools.plotting import plot_identification_study

        plot_identification_study(100 * levels, errors, labels=list(errors), xlabel="Sensor noise (% of RMS)",
                                  title=f"Identified bridge frequencies vs noise ({passes} passes)", path=figure)
    return {key: np.array(value) for key, value in errors.items()}


if __name__ == "__main__":
    import sys

    main(figure=sys.argv[1] if len(sys.argv) > 1 else None)
