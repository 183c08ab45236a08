"""``vbitools estimate``: estimate the contact-point acceleration of a scenario, from a simulation or a recording."""

from __future__ import annotations


from vbitools._io import check_distinct_paths, check_input_file, check_output_path
from vbitools.cli.common import UsageError, scenario_arguments, scenario_file
from vbitools.cli.progress_bar import ProgressBar
from vbitools.cli.scenarios import estimator_help, load_scenario_args
from vbitools.estimation.registry import estimator_names
from vbitools.pipeline.estimate import ESTIMATE_SUFFIXES, estimate_recording, run_estimation
from vbitools.pipeline.scenario import load_scenario


def add_parser(commands, help: str) -> None:
    """Add ``vbitools estimate`` to the sub-command parsers ``commands``, with the one-line ``help``."""
    estimate = commands.add_parser("estimate", help=help,
                                   **estimator_help())
    scenario_arguments(estimate)
    estimate.add_argument("--out", required=True, help="output .npz, .mat or .csv (time, contact<i>_acceleration, "
                          "contact<i>_acceleration_std)")
    estimate.add_argument("--data", metavar="FILE", default=None,
                          help="estimate from this recording (.csv, .npz, .mat: time in s and the scenario's "
                          "sensor channels) instead of simulating; see docs/measured-data.md")
    estimate.add_argument("--estimator", choices=estimator_names(), default=None,
                          help="run this estimator (listed below) with its own defaults (not the scenario's "
                               "[estimator] settings of another method); --set estimator.KEY applies to it")
    estimate.add_argument("--simulation", metavar="RUN", default=None,
                          help="use this `vbitools simulate` file instead of simulating")
    estimate.add_argument("--metrics", metavar="JSON", default=None, help="write metrics JSON here")
    estimate.set_defaults(handler=run)


def run(args) -> int:

    if args.data is not None and args.simulation is not None:
        raise UsageError("give --data (a recording) or --simulation (a simulation file), not both")
    check_output_path(args.out, suffixes=ESTIMATE_SUFFIXES, name="--out")
    if args.metrics is not None:
        check_output_path(args.metrics, name="--metrics")
    inputs = {"--data": args.data, "--simulation": args.simulation}
    for option, path in inputs.items():
        if path is not None:
            check_input_file(path, name=option)
    check_distinct_paths({"--out": args.out, "--metrics": args.metrics}, {**inputs, "SCENARIO": scenario_file(args)})
    if args.data is not None:

        # a recording needs the vehicle, sensors, model and estimator only: no bridge, road or run
        scenario = load_scenario(args.scenario, args.overrides, required_sections=("vehicle",),
                                 estimator=args.estimator)
        with ProgressBar(f"estimate {scenario.name}"):
            outcome = estimate_recording(scenario, args.data, method=args.estimator)
    else:
        scenario = load_scenario_args(args, estimator=args.estimator)
        with ProgressBar(f"estimate {scenario.name}", stage="simulation") as bar:
            outcome = run_estimation(scenario, method=args.estimator, simulation=args.simulation, progress=bar)
    outcome.save(args.out, metrics_path=args.metrics)
    print(outcome.summary_line(args.out))
    return 0
