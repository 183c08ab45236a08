"""``vbitools simulate``: the coupled vehicle-bridge simulation of a scenario."""

from __future__ import annotations

import time as _time

import numpy as np

from vbitools._io import check_distinct_paths
from vbitools.cli.common import check_array_out, scenario_arguments, scenario_file
from vbitools.cli.progress_bar import ProgressBar
from vbitools.cli.scenarios import load_scenario_args
from vbitools.simulation.coupled import simulate


def add_parser(commands, help: str) -> None:
    """Add ``vbitools simulate`` to the sub-command parsers ``commands``, with the one-line ``help``."""
    simulate = commands.add_parser("simulate", help=help)
    scenario_arguments(simulate)
    simulate.add_argument("--out", required=True, help="output .npz (or .mat)")
    simulate.add_argument("--method", default="modal", choices=["modal", "direct"],
                          help="modal (fast, default) or direct (reference monolithic Newmark)")
    simulate.set_defaults(handler=run)


def run(args) -> int:

    check_array_out(args)
    check_distinct_paths({"--out": args.out}, {"SCENARIO": scenario_file(args)})
    scenario = load_scenario_args(args)

    with ProgressBar(f"simulate {scenario.name}", stage="simulation") as bar:
        start = _time.perf_counter()
        result = simulate(scenario.bridge_model(), scenario.vehicle_model(), scenario.road_profile(),
                          scenario.run_settings(), method=args.method, progress=bar)
        elapsed = _time.perf_counter() - start
    result.save(args.out)
    n_time = result.time.size
    peak = float(np.max(np.abs(result.bridge_midspan_displacement)))
    print(f"{scenario.name}: {n_time} samples, dt {1e3 * (result.time[1] - result.time[0]):g} ms, "
          f"{result.axle_position.shape[1]} axle(s), peak mid-span deflection {1e3 * peak:.3f} mm, "
          f"f1 {result.bridge_frequencies[0]:.3f} Hz, {n_time / max(elapsed, 1e-9):,.0f} steps/s -> {args.out}")
    return 0
