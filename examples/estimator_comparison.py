"""How do the AKF, its smoother and the moving-horizon estimator compare as sensor noise grows?

The paper's two-axle case (shorter approach, 1 s), sensor noise from 0 to
5 % of each channel's RMS, Q_lambda tuned by maximum likelihood at each
level ("auto"). The MHE runs twice: as the AKF's equivalent (no bounds) and
with bounds on the contact-point acceleration of +-3 times its actual RMS
(what a user who knows the road class could assume). Prints the worst
wheel's relative RMS error per estimator and noise level, and draws error
against noise (``estimator_comparison.png``).
"""

from pathlib import Path

import numpy as np

from vbitools.scenario import load_scenario
from vbitools.workflow import prepare_estimation, solve_estimation

ESTIMATORS = ("akf", "aks", "mhe", "mhe bounded")


def main(noise_levels=(0.0, 0.01, 0.02, 0.05), out="estimator_comparison.png") -> dict:
    errors = {name: [] for name in ESTIMATORS}
    print(f"{'noise':>6} " + " ".join(f"{name:>12}" for name in ESTIMATORS))
    for noise in noise_levels:
        # The same settings for every estimator (each would otherwise start from its own defaults):
        # Q_lambda tuned, the paper's Q_x.
        base = ["run.entry_time=1.0", f"sensors.noise={noise}", "sensors.seed=1", "estimator.method=mhe",
                "estimator.input_variance='auto'", "estimator.state_variance=4e-11"]
        problem = prepare_estimation(load_scenario("paper-two-axle", base))
        bound = 3.0 * float(np.sqrt(np.mean(problem.simulation.contact_acceleration ** 2)))
        bounded = load_scenario("paper-two-axle", base + [f"estimator.input_bounds=[{-bound}, {bound}]"])
        for name in ESTIMATORS:
            if name == "mhe bounded":
                outcome = solve_estimation(problem.__class__(**{**problem.__dict__, "scenario": bounded}), "mhe")
            else:
                outcome = solve_estimation(problem, name)
            errors[name].append(max(outcome.metrics["relative_rms_error"]))
        print(f"{100 * noise:>5.1f}% " + " ".join(f"{100 * errors[name][-1]:>10.2f} %" for name in ESTIMATORS))
    if out:
        from vbitools.plotting import _new_figure, save_figure

        figure = _new_figure((6.5, 4.0))
        axis = figure.subplots()
        for name in ESTIMATORS:
            axis.plot(100 * np.asarray(noise_levels), 100 * np.asarray(errors[name]), marker="o", label=name)
        axis.set_xlabel("Sensor noise (% of channel RMS)")
        axis.set_ylabel("Relative RMS error, worst wheel (%)")
        axis.set_yscale("log")
        axis.grid(True, alpha=0.3, which="both")
        axis.legend()
        save_figure(figure, Path(out))
        print(f"-> {out}")
    return errors


if __name__ == "__main__":
    main()
