"""``vbitools monitor``: identify every recording of a manifest, chart each bridge and raise alarms."""

from __future__ import annotations

import sys

from vbitools.cli.common import UsageError, name_list
from vbitools.cli.progress_bar import ProgressBar
from vbitools.executors import WorkerLostError
from vbitools.monitoring.runner import parse_baseline, run_monitor


def add_parser(commands, help: str) -> None:
    """Add ``vbitools monitor`` to the sub-command parsers ``commands``, with the one-line ``help``."""
    monitor = commands.add_parser("monitor", help=help, description="Identify the bridge frequencies of every recording "
                                  "of MANIFEST (CSV: file, bridge, time, scenario[, temperature, speed]), learn "
                                  "each bridge's baseline, chart the other passes and write DIR/passes.csv, "
                                  "bridges.csv, alarms.csv and figures/ (resumable: identified recordings are "
                                  "kept in DIR/identified.csv and not done again).")
    monitor.add_argument("manifest", metavar="MANIFEST", help="manifest CSV file")
    monitor.add_argument("--out", metavar="DIR", required=True, help="output folder")
    monitor.add_argument("--workers", type=int, default=None, metavar="N",
                         help="local worker processes (default: the CPU count)")
    monitor.add_argument("--scheduler", metavar="ADDRESS", default=None,
                         help="run on an existing Dask scheduler, e.g. tcp://HOST:8786 (needs dask[distributed])")
    monitor.add_argument("--baseline", metavar="START/END", default=None,
                         help="baseline period, ISO 8601, both ends included, either may be empty (default: the "
                              "first 20 passes of each bridge)")
    monitor.add_argument("--bridges", nargs="+", metavar="NAME", default=None,
                         help="the known bridges, separated by spaces or commas (a row naming another is refused)")
    monitor.add_argument("--no-figures", action="store_true", help="do not write the figures")
    monitor.set_defaults(handler=run)


def run(args) -> int:
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers must be a positive number of processes, got {args.workers}")
    if args.workers is not None and args.scheduler is not None:
        raise UsageError("give --workers (local processes) or --scheduler (Dask), not both")
    period = parse_baseline(args.baseline)
    try:
        with ProgressBar("monitor", stage="recordings"):
            report = run_monitor(args.manifest, args.out, workers=args.workers, scheduler=args.scheduler,
                                 baseline=period, bridges=name_list(args.bridges), figures=not args.no_figures)
    except WorkerLostError as error:
        print(f"vbitools monitor: error: {error}; run the same command again to continue", file=sys.stderr)
        return 1
    print(report.summary_line())
    return 0 if report.complete else 1
