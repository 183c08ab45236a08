"""Speed and accuracy of the default estimator (``gplfm-smoother``) on every vehicle preset.

Scenario per preset: the bridge, road and run of the built-in
``paper-two-axle`` scenario (30 m bridge, class A road, 20 m/s, 1 ms step,
7,781 samples), the preset's own vehicle values, every DOF acceleration and
every suspension elongation measured, and no ``[estimator]`` section, so the
default estimator runs with its default settings (length scale and force
variance ``"auto"``). ``articulated-truck`` is ``examples/articulated_truck.toml``
(the tractor-semitrailer described component by component) without its
``[estimator]`` section. ``moving-force`` has no sensor to measure and is
left out.

Run::

    python benchmarks/bench_default_estimator.py [--noise 0 0.02] [--presets two-axle ...]
        [--reference aks [--reference-set estimator.input_variance=1e6 ...]] [--repeats 1]

For each preset and noise level it prints the estimation time (wall and CPU
of the process, all threads, of ``vbitools.pipeline.estimate.solve_estimation``; the
simulation is not counted), the relative RMS error per wheel after the first
second, the hyperparameters found, their log-likelihood and the number of
likelihood evaluations; with ``--reference NAME`` the same figures for the
estimator NAME with its defaults (``aks``: ``input_variance = "auto"``) and
the ``--reference-set`` settings, on the same simulation.
BLAS threads are left as they are; set ``OMP_NUM_THREADS=1`` for the
single-threaded figures. It times the vbitools that Python imports: run it
with the checkout to measure first on the path (``PYTHONPATH=.``).
"""

from __future__ import annotations

import argparse
import copy
import time
import tomllib
import warnings
from pathlib import Path

import numpy as np

from vbitools.pipeline.scenario import load_scenario
from vbitools.physics.vehicles import PRESETS
from vbitools.pipeline.estimate import prepare_estimation, solve_estimation

ROOT = Path(__file__).resolve().parent.parent
ARTICULATED = ROOT / "examples" / "articulated_truck.toml"


def _base() -> dict:
    scenario = load_scenario("paper-two-axle").to_dict()
    scenario.pop("estimator", None)
    return scenario


def scenario_for(name: str) -> dict:
    """The benchmark scenario of preset ``name`` (or ``articulated-truck``), without ``[estimator]``."""
    if name == "articulated-truck":
        data = tomllib.loads(ARTICULATED.read_text(encoding="utf-8"))
        data.pop("estimator", None)
        return data
    vehicle = PRESETS[name]()
    data = copy.deepcopy(_base())
    data["name"] = f"bench-{name}"
    data["vehicle"] = {"model": name}
    data["sensors"] = {"accelerations": list(vehicle.dof_names), "elongations": list(vehicle.suspension_names),
                       "noise": 0.0, "seed": 0}
    return data


def names() -> list[str]:
    return [name for name in PRESETS if PRESETS[name]().dof_names] + ["articulated-truck"]


def measure(problem, method: str | None, repeats: int) -> dict:
    best = None
    for _ in range(repeats):
        wall, cpu = time.perf_counter(), time.process_time()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            outcome = solve_estimation(problem, method)
        figures = {"wall": time.perf_counter() - wall, "cpu": time.process_time() - cpu, "outcome": outcome}
        if best is None or figures["wall"] < best["wall"]:
            best = figures
    return best


def line(label: str, figures: dict) -> str:
    outcome = figures["outcome"]
    errors = " ".join(f"{100 * e:.2f}" for e in outcome.metrics["relative_rms_error"])
    text = f"{label:<36} {figures['wall']:7.2f} s {figures['cpu']:7.2f} s   error % {errors}"
    search = outcome.result.details.get("hyperparameter_search")
    if search is not None:
        text += (f"   ell {1e3 * search.length_scale:.4g} ms, sigma2 {search.force_variance:.4g}, "
                 f"loglik {search.log_likelihood:.6f}, {search.evaluations} evaluations")
    tuned = outcome.result.details.get("input_variance_search")
    if tuned is not None:
        text += f"   Q_lambda {tuned.best:.3g}, {tuned.evaluations} evaluations"
    return text


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--noise", type=float, nargs="+", default=[0.0, 0.02])
    parser.add_argument("--presets", nargs="+", default=None, help=f"default: {' '.join(names())}")
    parser.add_argument("--reference", default=None, help="another estimator to time beside the default")
    parser.add_argument("--reference-set", nargs="*", default=[], metavar="SECTION.KEY=VALUE",
                        help="settings of the reference (e.g. estimator.input_variance=1e6)")
    parser.add_argument("--repeats", type=int, default=1)
    args = parser.parse_args(argv)
    print(f"{'preset, noise, estimator':<36} {'wall':>9} {'CPU':>9}")
    for name in args.presets or names():
        for noise in args.noise:
            scenario = load_scenario(scenario_for(name), [f"sensors.noise={noise}"])
            problem = prepare_estimation(scenario)
            print(line(f"{name}, {noise:g}, gplfm-smoother", measure(problem, None, args.repeats)), flush=True)
            if args.reference:
                reference = scenario_for(name)
                reference["estimator"] = {"method": args.reference}
                reference = load_scenario(reference, [f"sensors.noise={noise}", *args.reference_set])
                problem = prepare_estimation(reference, simulation=problem.simulation)
                print(line(f"{name}, {noise:g}, {args.reference}", measure(problem, None, args.repeats)), flush=True)


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
