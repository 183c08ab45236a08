"""``vbitools study``: a parameter study on local processes or a Dask cluster, or the summary of one."""

from __future__ import annotations

import sys

from vbitools.cli.common import UsageError, name_list
from vbitools.cli.progress_bar import StudyProgressBar
from vbitools.executors import WorkerLostError
from vbitools.studies.study import load_study, run_study, summarize_study


def add_parser(commands, help: str) -> None:
    """Add ``vbitools study`` to the sub-command parsers ``commands``, with the one-line ``help``."""
    study = commands.add_parser("study", help=help,
                                description="Run every simulate-estimate-identify run of a study file into "
                                "DIR/results.csv (resumable: finished runs are skipped), or print the "
                                "summary of a finished study with --summary DIR.")
    study.add_argument("study", metavar="STUDY", nargs="?", default=None, help="study TOML file")
    study.add_argument("--out", metavar="DIR", default=None, help="output folder (results.csv, summary.png)")
    study.add_argument("--workers", type=int, default=None, metavar="N",
                       help="local worker processes (default: the CPU count)")
    study.add_argument("--scheduler", metavar="ADDRESS", default=None,
                       help="run on an existing Dask scheduler, e.g. tcp://HOST:8786 (needs dask[distributed])")
    study.add_argument("--estimators", nargs="+", metavar="NAME", default=None,
                       help="estimators to run, separated by spaces or commas (one run each; replaces the "
                            "study file's list)")
    study.add_argument("--keep-arrays", action="store_true", help="also write each run's arrays to DIR/arrays/")
    study.add_argument("--force", action="store_true",
                       help="run even if DIR holds another study (its files move to DIR/previous-HASH/)")
    study.add_argument("--retry-failed", action="store_true", help="run the failed runs again")
    study.add_argument("--summary", metavar="DIR", default=None,
                       help="print mean / median / 95th percentile of each metric by key, and exit")
    study.set_defaults(handler=run)


def run(args) -> int:

    if args.summary is not None:
        if args.study is not None or args.out is not None:
            raise UsageError("--summary DIR takes no STUDY or --out")
        print(summarize_study(args.summary))
        return 0
    if args.study is None or args.out is None:
        raise UsageError("give STUDY.toml --out DIR (or --summary DIR)")
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers must be a positive number of processes, got {args.workers}")
    if args.workers is not None and args.scheduler is not None:
        raise UsageError("give --workers (local processes) or --scheduler (Dask), not both")
    study = load_study(args.study, estimators=name_list(args.estimators))

    try:
        with StudyProgressBar(f"study {study.name}") as bar:
            report = run_study(study, args.out, workers=args.workers, scheduler=args.scheduler,
                               keep_arrays=args.keep_arrays, force=args.force, retry_failed=args.retry_failed,
                               progress=bar)
    except WorkerLostError as error:
        print(f"vbitools study: error: {error}; run the same command again to continue", file=sys.stderr)
        return 1
    print(report.summary_line())
    return 0
