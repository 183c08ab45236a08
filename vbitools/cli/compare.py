"""``vbitools compare``: several estimators on the same measurements, side by side."""

from __future__ import annotations

import json
from pathlib import Path

from vbitools._io import check_output_path
from vbitools.cli.common import UsageError, name_list, scenario_arguments
from vbitools.cli.progress_bar import ProgressBar
from vbitools.cli.scenarios import estimator_help, load_scenario_args
from vbitools.estimation.registry import estimator_names
from vbitools.pipeline.compare import compare_estimators
from vbitools.pipeline.estimate import ERROR_START
from vbitools.plotting import plot_estimator_comparison


def add_parser(commands, help: str) -> None:
    """Add ``vbitools compare`` to the sub-command parsers ``commands``, with the one-line ``help``."""
    compare = commands.add_parser("compare", help=help,
                                  **estimator_help())
    scenario_arguments(compare)
    compare.add_argument("--estimators", nargs="+", default=None, metavar="NAME",
                         help=f"estimators to run, separated by spaces or commas (default all: "
                              f"{' '.join(estimator_names())})")
    compare.add_argument("--out", default=None, metavar="DIR",
                         help="write DIR/comparison.csv and DIR/comparison.png")
    compare.add_argument("--json", action="store_true", help="print the comparison as JSON only")
    compare.set_defaults(handler=run)


def run(args) -> int:
    names = name_list(args.estimators)
    out = None
    if args.out is not None:
        out = Path(args.out)
        if out.exists() and not out.is_dir():
            raise UsageError(f"--out {args.out}: exists and is not a folder")
        if not out.parent.is_dir():
            raise UsageError(f"--out {args.out}: folder {out.parent} does not exist")
        if out.is_dir():

            for name in ("comparison.csv", "comparison.png"):   # refused before the work, not after it
                check_output_path(out / name, name="--out")

    scenario = load_scenario_args(args, compared=names if names else estimator_names())
    with ProgressBar(f"compare {scenario.name}", stage="estimators") as bar:
        comparison = compare_estimators(scenario, names, progress=bar)
    if out is not None:

        out.mkdir(exist_ok=True)
        comparison.save_csv(out / "comparison.csv")

        simulation = comparison.problem.simulation
        # After the filters' start-up (as the error metrics), and one second of the crossing drawn.
        scored = simulation.time >= simulation.time[0] + ERROR_START
        estimates = {row.name: row.outcome.result.input_estimate[scored] for row in comparison.rows if row.outcome}
        if estimates:
            entry = simulation.time[0] - float(simulation.axle_position[0, 0]) / float(simulation.speed)
            first = max(entry, float(simulation.time[scored][0]))
            plot_estimator_comparison(simulation.time[scored], simulation.contact_acceleration[scored], estimates,
                                      errors=comparison.errors(), shown=(first, first + 1.0),
                                      path=out / "comparison.png",
                                      title=f"{scenario.name}: estimators compared (errors after the "
                                            f"{ERROR_START:g} s start-up; wheel 0 from the front axle's entry)")
    if args.json:
        print(json.dumps(comparison.to_dict()))
    else:
        print(comparison.table())
        if out is not None:
            print(f"-> {out / 'comparison.csv'}, {out / 'comparison.png'}")
    if all(row.error for row in comparison.rows):
        raise UsageError("every estimator failed on this record: "
                         + "; ".join(f"{row.name}: {row.error}" for row in comparison.rows))
    return 0
