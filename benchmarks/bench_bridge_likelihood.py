"""Bridge frequencies from the likelihood of the raw measurements: error and detection against passes and noise.

For every (noise, passes) cell, ``--trials`` independent trials (road and
sensor seeds 1 + 100 t, ..., one per pass) of ``paper-two-axle`` at the
given speed, class A road, ``run.substeps = 10``, each recording from 1 s
before the bridge to 0.3 s after it, are identified jointly by
:func:`vbitools.identification.likelihood.fit_bridge_likelihood`. The script prints,
per mode, the detection rate (the mode reported), the RMS error of the
reported frequencies, the share within the target tolerance (1 % for f1,
2 % for f2) and the mean Cramér-Rao standard deviation, and saves the figure
``docs/figures/bridge_likelihood_passes_noise.png``.

Run (one BLAS thread: the matrices are small)::

    python benchmarks/bench_bridge_likelihood.py [--passes 1 3 10 30] [--noise 0.5 1 2 5] [--trials 5]
"""

from __future__ import annotations

import os

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TOLERANCE = (0.01, 0.02)


def run_cell(noise: float, passes: int, trials: int, speed: float, modes: int) -> dict:
    import vbitools.identification.likelihood as bl
    import vbitools.pipeline.identify as identify_pipeline
    from vbitools.pipeline.scenario import load_scenario

    rows = []
    for trial in range(trials):
        seed = 1 + 100 * trial
        scenario = load_scenario("paper-two-axle", ["run.substeps=10", "run.entry_time=1.0", "run.tail_time=0.3",
                                                    f"sensors.noise={noise / 100}", f"road.seed={seed}",
                                                    f"sensors.seed={seed}", f"run.speed={speed}"])
        runs = identify_pipeline.scenario_passes(scenario, passes=passes)
        reference = runs[0]["bridge_frequencies"][:modes]
        started = time.process_time()
        fit = bl.fit_bridge_likelihood(runs, vehicle_model=scenario.vehicle_model(), channels=runs[0]["channels"],
                                       noise_std=np.mean([r["noise_std"] for r in runs], axis=0),
                                       reference_frequencies=reference, mass_per_length=36000.0)
        rows.append({"found": fit.sound.tolist(), "error": (fit.frequencies / reference - 1).tolist(),
                     "std": (fit.frequency_std / reference).tolist(), "ambiguous": fit.ambiguous.tolist(),
                     "rival_t": fit.rival_statistic.tolist(),
                     "cpu_s": time.process_time() - started, "evaluations": fit.evaluations})
    out = {"noise": noise, "passes": passes, "trials": rows}
    for j in range(modes):
        found = np.array([r["found"][j] for r in rows])
        error = np.array([r["error"][j] for r in rows])
        std = np.array([r["std"][j] for r in rows])
        out[f"mode{j + 1}"] = {
            "detection_rate": float(found.mean()),
            "rms_error": float(np.sqrt(np.mean(error[found] ** 2))) if found.any() else None,
            "within_target": float(np.mean(found & (np.abs(error) <= TOLERANCE[j]))),
            "mean_bound": float(np.nanmean(std)) if np.isfinite(std).any() else None,
        }
    return out


def figure(cells: list, modes: int, path: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(5.0 * modes, 3.8))
    FigureCanvasAgg(fig)
    noises = sorted({c["noise"] for c in cells})
    for j in range(modes):
        ax = fig.add_subplot(1, modes, j + 1)
        for k, noise in enumerate(noises):
            mine = sorted((c for c in cells if c["noise"] == noise), key=lambda c: c["passes"])
            p = [c["passes"] for c in mine]
            rms = [np.nan if c[f"mode{j + 1}"]["rms_error"] is None else 100 * c[f"mode{j + 1}"]["rms_error"]
                   for c in mine]
            bound = [np.nan if c[f"mode{j + 1}"]["mean_bound"] is None else 100 * c[f"mode{j + 1}"]["mean_bound"]
                     for c in mine]
            colour = f"C{k}"
            ax.loglog(p, rms, "o-", color=colour, label=f"{noise:g} % noise: RMS error")
            ax.loglog(p, bound, "--", color=colour, label=f"{noise:g} %: Cramér-Rao std")
        ax.axhline(100 * TOLERANCE[j], color="k", lw=0.8)
        ax.set_xlabel("passes")
        ax.set_ylabel(f"f{j + 1} error (%)")
        ax.set_title(f"mode {j + 1}")
        ax.legend(fontsize=6)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--passes", type=int, nargs="+", default=[1, 3, 10, 30])
    parser.add_argument("--noise", type=float, nargs="+", default=[0.5, 1.0, 2.0, 5.0], help="sensor noise, %%")
    parser.add_argument("--trials", type=int, default=5)
    parser.add_argument("--speed", type=float, default=20.0, help="m/s")
    parser.add_argument("--modes", type=int, default=2)
    parser.add_argument("--figure", default=str(ROOT / "docs" / "figures" / "bridge_likelihood_passes_noise.png"))
    parser.add_argument("--json", default=None, help="also write the cells here")
    args = parser.parse_args()

    cells = []
    print(f"{'noise %':>7} {'passes':>6} " + " ".join(
        f"{'f%d found' % (j + 1):>9} {'RMS err %':>9} {'in tol':>6} {'CRB %':>7}" for j in range(args.modes))
        + f" {'CPU s/fit':>9}")
    for noise in args.noise:
        for passes in args.passes:
            cell = run_cell(noise, passes, args.trials, args.speed, args.modes)
            cells.append(cell)
            parts = []
            for j in range(args.modes):
                m = cell[f"mode{j + 1}"]
                rms = "-" if m["rms_error"] is None else f"{100 * m['rms_error']:.3f}"
                bound = "-" if m["mean_bound"] is None else f"{100 * m['mean_bound']:.3f}"
                parts.append(f"{m['detection_rate']:9.2f} {rms:>9} {m['within_target']:6.2f} {bound:>7}")
            cpu = np.mean([r["cpu_s"] for r in cell["trials"]])
            print(f"{noise:7.2f} {passes:6d} " + " ".join(parts) + f" {cpu:9.1f}", flush=True)
            if args.json:
                Path(args.json).write_text(json.dumps(cells, indent=1))
    figure(cells, args.modes, Path(args.figure))
    print(f"figure: {args.figure}")


if __name__ == "__main__":
    main()
