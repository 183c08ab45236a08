"""How does the estimation error change with the vehicle's speed?

Runs the paper's two-axle case at several speeds (shorter approach, 1 s)
with 2 % sensor noise and the smoother, Q_lambda tuned by maximum
likelihood at each speed ("auto"), and prints the per-wheel relative RMS
error of the contact-point acceleration and the tuned Q_lambda.
"""

from vbitools.pipeline.scenario import load_scenario
from vbitools.pipeline.estimate import run_estimation


def main(speeds=(10.0, 15.0, 20.0, 25.0)) -> None:
    print(f"{'speed (m/s)':>11} {'front wheel':>12} {'rear wheel':>11}")
    speeds = tuple(speeds)
    for speed in speeds:
        scenario = load_scenario("paper-two-axle", [f"run.speed={speed}", "run.entry_time=2.0",
                                                    "sensors.noise=0.02", "sensors.seed=1",
                                                    "estimator.input_variance='auto'"])
        metrics = run_estimation(scenario, method="aks").metrics
        errors = metrics["relative_rms_error"]
        print(f"{speed:>11.1f} {100 * errors[0]:>10.2f} % {100 * errors[1]:>9.2f} %"
              f"   Q_lambda {metrics['input_variance'][0]:.3g} (m/s^2)^2")


if __name__ == "__main__":
    main()
