"""Coverage of the moving-observer identification's standard deviation, and its detection rate.

A seeded Monte-Carlo (``vbitools.studies.coverage``): paper two-axle
case at 20 m/s on class A roads, ``run.substeps = 10`` with the first-order-hold
discretisation, the per-wheel smoother (``aks``) with automatic tuning; pass k
has road and sensor seed k.  For each noise level it prints how many passes
reported each mode, the fraction of reported modes whose error against the
finite-element frequency is within 2 standard deviations and beyond 3, the
RMS normalised error per mode, and the same for groups of
passes combined by ``combine_identifications``.

Run::

    python benchmarks/bench_identification_coverage.py [--passes 50] [--noise 0.005 0.02] [--group 5]

(about 3-4 s of CPU per pass.)

``--method likelihood`` runs the same check on the likelihood method
(:func:`vbitools.identification.likelihood.fit_bridge_likelihood`, two modes,
the search bands centred on the finite-element frequencies): pass k is
``paper-two-axle`` at 20 m/s, class A road of seed k, ``run.substeps = 10``,
recorded from 1 s before the bridge to 0.3 s after it, simulated once and
measured at every noise level by :func:`vbitools.sensing.sensors.measure`
(sensor seed k), one pass per fit; ``--workers`` processes (about 11 s of
CPU per fit)::

    OMP_NUM_THREADS=1 python benchmarks/bench_identification_coverage.py --method likelihood --workers 2
"""

from __future__ import annotations

import argparse
import multiprocessing
import time

import numpy as np

LIKELIHOOD_OVERRIDES = ("run.substeps=10", "run.entry_time=1.0", "run.tail_time=0.3", "run.speed=20.0")


def likelihood_pass(task) -> list:
    """One seeded crossing identified by the likelihood method at every noise level: (noise, f, std, sound, truth)."""
    from vbitools.identification.likelihood import fit_bridge_likelihood
    from vbitools.pipeline.scenario import load_scenario
    from vbitools.sensing.sensors import SensorSpec, measure
    from vbitools.simulation.coupled import simulate

    seed, noises = task
    run = load_scenario("paper-two-axle", [*LIKELIHOOD_OVERRIDES, f"road.seed={seed}"])
    simulation = simulate(run.bridge_model(), run.vehicle_model(), run.road_profile(), run.run_settings())
    truth = np.asarray(simulation.bridge_frequencies[:2], float)
    out = []
    for noise in noises:
        measured = measure(simulation, SensorSpec.from_section({**dict(run["sensors"]), "noise": noise, "seed": seed}))
        crossing = {"time": simulation.time, "measurements": measured.values, "axle_position": simulation.axle_position,
                    "speed": simulation.speed, "axle_offsets": simulation.axle_offsets,
                    "static_axle_loads": simulation.static_axle_loads, "bridge_length": float(run["bridge"]["length"])}
        fit = fit_bridge_likelihood([crossing], vehicle_model=run.vehicle_model(), channels=measured.names,
                                    noise_std=measured.noise_std, reference_frequencies=truth,
                                    mass_per_length=float(run["bridge"]["mass_per_length"]))
        out.append((noise, fit.frequencies.tolist(), fit.frequency_std.tolist(), fit.sound.tolist(), truth.tolist()))
    return out


def likelihood_coverage(passes: int, noises, workers: int) -> None:
    """Print, per noise level and mode, the detection rate and the coverage of the reported std."""
    started = time.time()
    with multiprocessing.get_context("fork").Pool(workers) as pool:
        results = pool.map(likelihood_pass, [(seed, list(noises)) for seed in range(1, passes + 1)], chunksize=1)
    for i, noise in enumerate(noises):
        rows = [r[i] for r in results]
        f = np.array([r[1] for r in rows])
        std = np.array([r[2] for r in rows])
        sound = np.array([r[3] for r in rows], bool)
        truth = np.array([r[4] for r in rows])
        z = (f - truth) / std
        print(f"noise {noise:.2%}: {passes} passes (likelihood method)")
        for j in range(f.shape[1]):
            zj, rel = z[sound[:, j], j], (f[sound[:, j], j] / truth[sound[:, j], j] - 1)
            if not zj.size:
                print(f"  f{j + 1}: reported 0/{passes}")
                continue
            print(f"  f{j + 1}: reported {zj.size}/{passes}; |z| <= 2 for {np.sum(np.abs(zj) <= 2)}/{zj.size}, "
                  f"|z| > 3 for {np.sum(np.abs(zj) > 3)}/{zj.size}; RMS z {np.sqrt(np.mean(zj ** 2)):.2f}; "
                  f"RMS error {100 * np.sqrt(np.mean(rel ** 2)):.3f} %, mean std "
                  f"{100 * np.mean(std[sound[:, j], j] / truth[sound[:, j], j]):.3f} %")
    print(f"  ({time.time() - started:.0f} s wall on {workers} processes)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--passes", type=int, default=50, help="passes per noise level (seeds 1..N)")
    parser.add_argument("--noise", type=float, nargs="+", default=[0.005, 0.02], help="sensor noise, fraction of RMS")
    parser.add_argument("--group", type=int, default=5, help="passes per combined group")
    parser.add_argument("--method", choices=("moving-observer", "likelihood"), default="moving-observer")
    parser.add_argument("--workers", type=int, default=2, help="processes for --method likelihood (at most 2)")
    args = parser.parse_args()

    if args.method == "likelihood":
        likelihood_coverage(args.passes, args.noise, args.workers)
        return

    from vbitools.studies.coverage import coverage_study

    for noise in args.noise:
        started = time.process_time()
        summary = coverage_study(noise, range(1, args.passes + 1), group_size=args.group)
        for line in summary.lines():
            print(line)
        print(f"  ({time.process_time() - started:.0f} s CPU)")


if __name__ == "__main__":
    main()
