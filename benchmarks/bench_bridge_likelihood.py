"""Bridge frequencies from the likelihood of the raw measurements: error and detection against passes and noise.

Each trial t simulates ``max(--passes)`` noise-free crossings of
``paper-two-axle`` at the given speed, class A road, ``run.substeps = 10``,
each recording from 1 s before the bridge to 0.3 s after it, pass k of
trial t on road seed 1 + 100 t + k. The pass sets are nested: the fit of P
passes uses the trial's first P crossings (so the 30 passes of a trial
contain its 10, 3 and 1). Every crossing is simulated once; the sensor
noise of each level is added afterwards by :func:`vbitools.sensing.sensors.measure`
— the function the simulation pipeline measures with, so the same white
noise of a fraction of each channel's RMS — with the sensor seed
``--noise-seed`` + 1 + 100 t + k (one generator per pass, the same draws at
every level, only scaled: the noise levels are compared on common random
numbers). Each (noise, passes) cell of each trial is identified jointly by
:func:`vbitools.identification.likelihood.fit_bridge_likelihood`.

The script prints, per cell and mode, how many trials reported the mode,
how many of those are within 1 % (f1) or 2 % (f2) and beyond the tolerance
or beyond three reported standard deviations ("wrong"), the RMS error of
the reported frequencies and the mean reported standard deviation of the
reported ones (the Cramér–Rao bound; from five passes on the larger of it
and the sandwich), in brackets over every trial with a finite one, and saves the figure
``docs/figures/bridge_likelihood_passes_noise.png``. ``--json`` keeps every
fit as it ends; ``--from-json`` redraws the table and figure from such a
file (only trials complete in every cell are counted).

Run (one BLAS thread per worker: the matrices are small)::

    OMP_NUM_THREADS=1 python benchmarks/bench_bridge_likelihood.py [--passes 1 3 10 30] \\
        [--noise 0.5 1 2 5] [--trials 3] [--workers 2] [--json cells.json]

(about 11 s of CPU per fit whatever the number of passes, and 0.5-3.5 s per
simulated crossing.)
"""

from __future__ import annotations

import os

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import multiprocessing  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TOLERANCE = (0.01, 0.02)
SCENARIO = "paper-two-axle"
MASS_PER_LENGTH = 36000.0


def _scenario(speed: float, road_seed: int):
    from vbitools.pipeline.scenario import load_scenario

    return load_scenario(SCENARIO, ["run.substeps=10", "run.entry_time=1.0", "run.tail_time=0.3",
                                    f"road.seed={road_seed}", f"run.speed={speed}"])


def simulate_pass(task) -> dict:
    """One noise-free crossing, measured at every noise level (noise added to the same simulation)."""
    from vbitools.sensing.sensors import SensorSpec, measure
    from vbitools.simulation.coupled import simulate

    trial, k, speed, noises, noise_seed = task
    road_seed = 1 + 100 * trial + k
    run = _scenario(speed, road_seed)
    simulation = simulate(run.bridge_model(), run.vehicle_model(), run.road_profile(), run.run_settings())
    section = dict(run["sensors"])
    measured = {}
    for noise in noises:
        spec = SensorSpec.from_section({**section, "noise": noise / 100, "seed": noise_seed + road_seed})
        m = measure(simulation, spec)
        measured[noise] = (m.values, m.noise_std)
    return {"trial": trial, "k": k, "time": simulation.time, "axle_position": simulation.axle_position,
            "speed": simulation.speed, "axle_offsets": simulation.axle_offsets,
            "static_axle_loads": simulation.static_axle_loads, "bridge_length": float(run["bridge"]["length"]),
            "channels": m.names, "bridge_frequencies": simulation.bridge_frequencies, "measured": measured}


def fit_cell(task) -> dict:
    """The joint likelihood fit of a trial's first ``passes`` crossings at one noise level."""
    import vbitools.identification.likelihood as bl

    trial, noise, passes, crossings, speed, modes = task
    runs = []
    for c in crossings[:passes]:
        values, noise_std = c["measured"][noise]
        runs.append({key: c[key] for key in ("time", "axle_position", "speed", "axle_offsets", "static_axle_loads",
                                             "bridge_length")} | {"measurements": values, "noise_std": noise_std})
    reference = np.asarray(crossings[0]["bridge_frequencies"][:modes], float)
    started = time.process_time()
    fit = bl.fit_bridge_likelihood(runs, vehicle_model=_scenario(speed, 1).vehicle_model(),
                                   channels=crossings[0]["channels"],
                                   noise_std=np.mean([r["noise_std"] for r in runs], axis=0),
                                   reference_frequencies=reference, mass_per_length=MASS_PER_LENGTH)
    return {"trial": trial, "noise": noise, "passes": passes, "found": fit.sound.tolist(),
            "error": (fit.frequencies / reference - 1).tolist(), "std": (fit.frequency_std / reference).tolist(),
            "detected": fit.detected.tolist(), "ambiguous": fit.ambiguous.tolist(),
            "at_band_edge": fit.at_band_edge.tolist(), "rival_t": [float(x) for x in fit.rival_statistic],
            "cpu_s": time.process_time() - started, "evaluations": fit.evaluations}


def summarise(fits: list, noises, passes_list, modes: int) -> tuple[list, list]:
    """Cells over the trials complete in every (noise, passes) cell."""
    wanted = {(float(n), int(p)) for n in noises for p in passes_list}
    by_trial: dict = {}
    for r in fits:
        by_trial.setdefault(r["trial"], {})[(float(r["noise"]), int(r["passes"]))] = r
    complete = sorted(t for t, cells in by_trial.items() if wanted <= set(cells))
    cells = []
    for noise in noises:
        for passes in passes_list:
            rows = [by_trial[t][(float(noise), int(passes))] for t in complete]
            cell = {"noise": float(noise), "passes": int(passes), "trials": len(rows)}
            for j in range(modes):
                found = np.array([r["found"][j] for r in rows], bool)
                error = np.array([r["error"][j] for r in rows], float)
                std = np.array([r["std"][j] for r in rows], float)
                off = np.abs(error)
                cell[f"mode{j + 1}"] = {
                    "found": int(found.sum()),
                    "within_1": int(np.sum(found & (off <= 0.01))),
                    "within_2": int(np.sum(found & (off <= 0.02))),
                    "wrong": int(np.sum(found & (off > TOLERANCE[j]))),
                    "beyond_3_std": int(np.sum(found & (off > 3 * std))),
                    "rms_error": float(np.sqrt(np.mean(error[found] ** 2))) if found.any() else None,
                    "mean_bound": float(np.mean(std[found])) if found.any() else None,
                    "mean_bound_all": float(np.mean(std[np.isfinite(std)])) if np.isfinite(std).any() else None,
                    "maximum_within_tol": int(np.sum(off <= TOLERANCE[j])),
                }
            cell["cpu_s"] = float(np.mean([r["cpu_s"] for r in rows])) if rows else None
            cells.append(cell)
    return cells, complete


def table(cells: list, modes: int) -> str:
    head = "| noise | passes | trials | " + " | ".join(
        f"f{j + 1} found | f{j + 1} within 1 % / 2 % | f{j + 1} beyond tol. / 3σ | f{j + 1} RMS error | f{j + 1} CRB"
        for j in range(modes)) + " |"
    lines = [head, "|" + "---|" * (3 + 5 * modes)]
    for c in cells:
        parts = []
        for j in range(modes):
            m = c[f"mode{j + 1}"]
            rms = "—" if m["rms_error"] is None else f"{100 * m['rms_error']:.2f} %"
            bound = ("—" if m["mean_bound"] is None else f"{100 * m['mean_bound']:.2f} %") + (
                "" if m["mean_bound_all"] is None else f" ({100 * m['mean_bound_all']:.2f} %)")
            parts.append(f"{m['found']}/{c['trials']} | {m['within_1']} / {m['within_2']} | {m['wrong']} / {m['beyond_3_std']} | {rms} "
                         f"| {bound}")
        lines.append(f"| {c['noise']:g} % | {c['passes']} | {c['trials']} | " + " | ".join(parts) + " |")
    return "\n".join(lines)


def figure(cells: list, modes: int, path: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import FormatStrFormatter, NullFormatter

    fig = Figure(figsize=(4.6 * modes, 7.0))
    FigureCanvasAgg(fig)
    noises = sorted({c["noise"] for c in cells})
    trials = cells[0]["trials"] if cells else 0
    for j in range(modes):
        share = fig.add_subplot(2, modes, j + 1)
        err = fig.add_subplot(2, modes, modes + j + 1)
        for k, noise in enumerate(noises):
            mine = sorted((c for c in cells if c["noise"] == noise), key=lambda c: c["passes"])
            p = np.array([c["passes"] for c in mine], float)
            m = [c[f"mode{j + 1}"] for c in mine]
            colour = f"C{k}"
            share.semilogx(p * (1 + 0.03 * (k - 1.5)), [x["found"] / max(c["trials"], 1) for x, c in zip(m, mine)],
                           "o-", color=colour, label=f"{noise:g} % noise")
            rms = np.array([np.nan if x["rms_error"] is None else 100 * x["rms_error"] for x in m])
            bound = np.array([np.nan if x["mean_bound"] is None else 100 * x["mean_bound"] for x in m])
            err.loglog(p, rms, "o-", color=colour)
            err.loglog(p, bound, "s--", color=colour, lw=1.0, ms=3, mfc="none")
        share.set_ylim(-0.05, 1.05)
        share.set_xlim(0.8, 40)
        share.xaxis.set_minor_formatter(NullFormatter())
        share.set_xticks([1, 3, 10, 30], ["1", "3", "10", "30"])
        share.set_ylabel(f"share of trials reporting f{j + 1}")
        share.set_title(f"mode {j + 1} ({trials} trials per cell)")
        share.legend(fontsize=7)
        err.axhline(100 * TOLERANCE[j], color="k", lw=0.8)
        err.set_xticks([1, 3, 10, 30], ["1", "3", "10", "30"])
        err.set_xlabel("passes")
        err.set_ylabel(f"f{j + 1} error, std (% of f{j + 1})")
        err.set_xlim(0.8, 40)
        err.yaxis.set_major_formatter(FormatStrFormatter("%g"))
        err.yaxis.set_minor_formatter(NullFormatter())
        err.xaxis.set_minor_formatter(NullFormatter())
        err.plot([], [], "ko-", label="RMS error of the reported")
        err.plot([], [], "ks--", lw=1.0, ms=3, mfc="none", label="mean reported std (CRB)")
        err.plot([], [], "k-", lw=0.8, label=f"{100 * TOLERANCE[j]:g} % target")
        err.legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)


def run(args) -> list:
    """Simulate and fit every trial on ``args.workers`` processes; the fits in the order they end."""
    top = max(args.passes)
    fits: list = []
    context = multiprocessing.get_context("fork")
    started = time.time()
    with context.Pool(args.workers) as pool:
        pending = []
        for trial in range(args.first_trial, args.first_trial + args.trials):
            crossings = pool.map(simulate_pass, [(trial, k, args.speed, args.noise, args.noise_seed)
                                                 for k in range(top)])
            print(f"trial {trial}: {top} crossings simulated ({time.time() - started:.0f} s)", flush=True)

            def done(result, fits=fits):
                fits.append(result)
                print(f"  trial {result['trial']} noise {result['noise']:g} % passes {result['passes']}: "
                      f"found {result['found']} error {np.round(100 * np.array(result['error']), 2).tolist()} % "
                      f"({result['cpu_s']:.0f} s CPU, {time.time() - started:.0f} s)", flush=True)
                if args.json:
                    tmp = Path(args.json + ".tmp")
                    tmp.write_text(json.dumps({"args": vars(args), "fits": fits}, indent=0))
                    tmp.replace(args.json)

            for noise in args.noise:
                for passes in sorted(args.passes, reverse=True):
                    pending.append(pool.apply_async(fit_cell, ((trial, noise, passes, crossings, args.speed,
                                                                args.modes),), callback=done))
        for item in pending:
            item.get()
    return fits


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--passes", type=int, nargs="+", default=[1, 3, 10, 30])
    parser.add_argument("--noise", type=float, nargs="+", default=[0.5, 1.0, 2.0, 5.0], help="sensor noise, %%")
    parser.add_argument("--trials", type=int, default=3)
    parser.add_argument("--first-trial", type=int, default=0)
    parser.add_argument("--speed", type=float, default=20.0, help="m/s")
    parser.add_argument("--modes", type=int, default=2)
    parser.add_argument("--noise-seed", type=int, default=500000,
                        help="sensor seed offset: pass k of trial t uses noise_seed + 1 + 100 t + k")
    parser.add_argument("--workers", type=int, default=2, help="processes (at most 2 on a shared machine)")
    parser.add_argument("--figure", default=str(ROOT / "docs" / "figures" / "bridge_likelihood_passes_noise.png"))
    parser.add_argument("--json", default=None, help="write every fit here as it ends")
    parser.add_argument("--from-json", nargs="+", default=None, help="summarise these files instead of running")
    args = parser.parse_args()

    if args.from_json:
        fits = []
        for name in args.from_json:
            fits += json.loads(Path(name).read_text())["fits"]
    else:
        fits = run(args)
    cells, complete = summarise(fits, args.noise, args.passes, args.modes)
    print(f"trials complete in every cell: {complete}")
    print(table(cells, args.modes))
    cpu = [c["cpu_s"] for c in cells if c["cpu_s"] is not None]
    if cpu:
        print(f"mean CPU per fit: {np.mean(cpu):.1f} s")
    if complete:
        figure(cells, args.modes, Path(args.figure))
        print(f"figure: {args.figure}")


if __name__ == "__main__":
    main()
