"""``vbitools identify``: the bridge frequencies of a scenario's passes or of recordings."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from vbitools._io import check_input_file, save_json
from vbitools.cli.common import UsageError, scenario_arguments
from vbitools.cli.progress_bar import ProgressBar
from vbitools.cli.scenarios import estimator_help, load_scenario_args
from vbitools.estimation.registry import estimator_names
from vbitools.executors import ProcessExecutor, SerialExecutor, default_workers
from vbitools.pipeline.identify import (
    DEFAULT_IDENTIFICATION_METHOD,
    IDENTIFICATION_METHODS,
    check_recording,
    identification_method,
    identification_method_names,
    identify_recordings,
    identify_recordings_likelihood,
)
from vbitools.pipeline.scenario import load_scenario
from vbitools.plotting import plot_identification
from vbitools.sensing.recordings import read_recording


def add_parser(commands, help: str) -> None:
    """Add ``vbitools identify`` to the sub-command parsers ``commands``, with the one-line ``help``."""
    identify = commands.add_parser("identify", help=help, **estimator_help())
    scenario_arguments(identify)
    identify.add_argument("--passes", type=int, default=None,
                          help="number of passes (road and sensor seeds increase by one per pass; default 1)")
    identify.add_argument("--data", metavar="FILE", nargs="+", default=None,
                          help="identify from these recordings (.csv, .npz, .mat, as `estimate --data`; one "
                          "crossing each, combined like --passes) instead of simulating; see docs/measured-data.md")
    identify.add_argument("--estimator", choices=estimator_names(), default=None,
                          help="run this estimator (listed below) with its own defaults (not the scenario's "
                               "[estimator] settings of another method); --set estimator.KEY applies to it")
    identify.add_argument("--speeds", type=float, nargs="+", default=None, metavar="V",
                          help="vehicle speeds of the passes, m/s, used in turn (default the scenario's)")
    identify.add_argument("--modes", type=int, default=3, help="number of bridge modes (default 3)")
    identify.add_argument("--method", choices=identification_method_names(), default=DEFAULT_IDENTIFICATION_METHOD,
                          help="identification method (default %(default)s): "
                               + "; ".join(f"{m.name}: {m.summary}" for m in IDENTIFICATION_METHODS.values()))
    identify.add_argument("--out", default=None, metavar="DIR",
                          help="folder for identification.json and identification_spectrum.png "
                          "(default vbitools-identify without --json; nothing is written with --json alone)")
    identify.add_argument("--json", action="store_true", help="print the result as JSON only")
    identify.set_defaults(handler=run)


#: Recordings from which `vbitools identify --data` spreads the work over local worker processes.
IDENTIFY_PARALLEL_FROM = 4


def run(args) -> int:
    if args.data is not None:
        return _run_on_recordings(args)
    if args.passes is None:
        args.passes = 1
    if args.passes < 1:
        raise UsageError(f"--passes must be a positive integer, got {args.passes}")
    if args.modes < 1:
        raise UsageError(f"--modes must be a positive integer, got {args.modes}")
    folder = _output_folder(args)
    scenario = load_scenario_args(args, estimator=args.estimator)
    with ProgressBar(f"identify {scenario.name}", stage="passes") as bar:
        combined = identification_method(args.method).run(scenario, passes=args.passes, speeds=args.speeds,
                                                          modes=args.modes, estimator=args.estimator, progress=bar)
    method = args.estimator or scenario["estimator"]["method"]
    if args.method != "moving-observer":
        method = args.method        # no estimator runs: the raw measurements are used
    document = {"scenario": scenario.name, "estimator": method, "method": args.method, "passes_run": args.passes,
                **combined.to_dict()}
    return _report(args, folder, document, combined, f"{scenario.name}: {args.passes} pass(es), estimator {method}",
                   f"{scenario.name}: residual spectra ({args.passes} pass(es), {method})")


def _run_on_recordings(args) -> int:
    """`vbitools identify SCENARIO --data FILE ...`: the bridge frequencies from recordings, combined."""
    given = [option for option, value in (("--passes", args.passes), ("--speeds", args.speeds)) if value is not None]
    if given:
        raise UsageError(f"--data takes the passes from the recordings: give --data or {' and '.join(given)}, "
                         f"not both")
    if args.modes < 1:
        raise UsageError(f"--modes must be a positive integer, got {args.modes}")
    folder = _output_folder(args)
    for path in args.data:
        check_input_file(path, name="--data")
    scenario = load_scenario(args.scenario, args.overrides, required_sections=("vehicle", "bridge"),
                             estimator=args.estimator)
    # every file read and checked against the scenario (channels, sampling, crossing) before any estimate
    checked = [check_recording(scenario, read_recording(path, name="--data")) for path in args.data]
    recordings, crossings = [r for r, _ in checked], [c for _, c in checked]
    workers = min(default_workers(), len(recordings))
    parallel = len(recordings) >= IDENTIFY_PARALLEL_FROM and workers > 1
    if args.method == "likelihood":     # no estimator runs: the raw measurements of all recordings, jointly
        with ProgressBar(f"identify {scenario.name}", stage="likelihood"):
            combined = identify_recordings_likelihood(scenario, recordings, modes=args.modes, crossings=crossings)
        method = args.method
    else:
        with ProgressBar(f"identify {scenario.name}", stage="identification passes"), \
                (ProcessExecutor(workers=workers) if parallel else SerialExecutor()) as executor:
            combined = identify_recordings(scenario, recordings, method=args.estimator, modes=args.modes,
                                           crossings=crossings, executor=executor)
        method = args.estimator or scenario["estimator"]["method"]
    count = len(recordings)
    document = {"scenario": scenario.name, "estimator": method, "method": args.method, "passes_run": count,
                "data": [str(path) for path in args.data], **combined.to_dict()}
    return _report(args, folder, document, combined, f"{scenario.name}: {count} recording(s), estimator {method}",
                   f"{scenario.name}: residual spectra ({count} recording(s), {method})")


def _output_folder(args) -> Path:
    """The ``--out`` folder (default ``vbitools-identify``; none with ``--json`` alone), refused if it is a file."""
    folder = Path(args.out if args.out is not None else ("vbitools-identify" if not args.json else ""))
    if str(folder) not in ("", ".") and folder.exists() and not folder.is_dir():
        raise UsageError(f"--out {str(folder)!r} exists and is not a folder")
    return folder


def _report(args, folder: Path, document: dict, combined, heading: str, title: str) -> int:
    """Write identification.json and the spectra figure (unless ``--json`` alone), then print the result."""
    if args.out is not None or not args.json:
        folder.mkdir(parents=True, exist_ok=True)
        save_json(folder / "identification.json", document)
        plot_identification(combined, title=title, path=folder / "identification_spectrum.png")
    if args.json:
        print(json.dumps(document))
        return 0
    print(heading)
    _print_identification(combined)
    print(f"identification.json and identification_spectrum.png in {folder}/")
    return 0


def _print_identification(combined) -> None:
    """The table of `vbitools identify`: per mode FE, identified, uncertainty, spread, error, raw peak."""
    print(f"{'mode':>4} {'FE (Hz)':>9} {'identified (Hz)':>16} {'± (Hz)':>8} {'spread (Hz)':>12} "
          f"{'error':>8} {'raw peak (Hz)':>14}")
    for index, reference in enumerate(combined.bridge_frequencies_hz):
        value, std, spread = (combined.identified_hz[index], combined.uncertainty_hz[index],
                              combined.spread_hz[index])
        raw = np.nanmean([p.raw_peaks_hz[index] for p in combined.passes]) \
            if any(np.isfinite(p.raw_peaks_hz[index]) for p in combined.passes) else float("nan")
        shown = f"{value:16.3f}" if np.isfinite(value) else f"{'not found':>16}"
        error = f"{100 * (value - reference) / reference:7.2f}%" if np.isfinite(value) else f"{'':>8}"
        spread_text = f"{spread:12.3f}" if np.isfinite(spread) else f"{'':>12}"
        std_text = f"{std:8.3f}" if np.isfinite(std) else f"{'':>8}"
        print(f"{index + 1:>4} {reference:9.3f} {shown} {std_text} {spread_text} {error} {raw:14.3f}")
