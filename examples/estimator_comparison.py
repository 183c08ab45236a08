"""How do the AKF, its smoother and the moving-horizon estimator compare as sensor noise grows?

The paper's two-axle case (shorter approach, 1 s), sensor noise from 0 to
5 % of each channel's RMS, Q_lambda tuned by maximum likelihood at each
level ("auto"). The MHE runs twice: as the AKF's equivalent (no bounds) and
with bounds on the contact-point acceleration of +-3 times its actual RMS
(what a user who knows the road class could assume). Prints the worst
wheel's relative RMS error per estimator and noise level, and draws error
against noise (``estimator_comparison.png``): (a) the errors, each
estimator with its own marker and line style and a small sideways offset
(the unbounded MHE lies on the AKF), (b) each error relative to the AKF's.
"""

from pathlib import Path

import numpy as np

from vbitools.pipeline.scenario import load_scenario
from vbitools.pipeline.estimate import prepare_estimation, solve_estimation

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

        # Estimators that agree (the MHE without bounds is the AKF) would hide one another: each gets
        # its own marker and line style and a small sideways offset, and panel (b) shows how far each
        # lies from the AKF.
        styles = {"akf": ("o", "-", 7), "aks": ("s", "--", 6), "mhe": ("D", ":", 9), "mhe bounded": ("^", "-.", 7)}
        figure = _new_figure((7.0, 6.5))
        top, bottom = figure.subplots(2, 1, sharex=True)
        levels = 100 * np.asarray(noise_levels, dtype=float)
        step = 0.012 * max(float(np.ptp(levels)), 1.0)
        reference = np.asarray(errors["akf"], dtype=float)
        for index, name in enumerate(ESTIMATORS):
            marker, line, size = styles[name]
            x = levels + (index - (len(ESTIMATORS) - 1) / 2) * step
            values = np.asarray(errors[name], dtype=float)
            common = {"marker": marker, "linestyle": line, "markersize": size, "markerfacecolor": "none",
                      "markeredgewidth": 1.3, "color": f"C{index}", "label": name}
            top.plot(x, 100 * values, **common)
            bottom.plot(x, 100 * (values / reference - 1.0), **common)
        top.set_ylabel("Relative RMS error, worst wheel (%)")
        top.set_yscale("log")
        top.grid(True, alpha=0.3, which="both")
        top.legend(title="markers offset sideways", fontsize="small", title_fontsize="small")
        top.set_title("(a) error against noise", loc="left", fontsize="medium")
        bottom.axhline(0.0, color="black", linewidth=0.6)
        bottom.set_yscale("symlog", linthresh=0.1)   # linear within +-0.1 %: the MHE's small departures show
        bottom.set_xlabel("Sensor noise (% of channel RMS)")
        bottom.set_ylabel("Error relative to akf (%)")
        bottom.grid(True, alpha=0.3)
        bottom.set_title("(b) difference from the akf (the unbounded mhe is the akf: 0 %)", loc="left",
                         fontsize="medium")
        save_figure(figure, Path(out))
        print(f"-> {out}")
    return errors


if __name__ == "__main__":
    main()
