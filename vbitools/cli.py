"""The ``vbitools`` command.

Every sub-command is a thin layer over the public Python API.  A user
mistake (bad value, unknown key, missing file) prints one line on stderr and
exits with status 2; outputs are written atomically, so a failed run leaves
no half-written file.

Sub-commands
------------
road           sample an ISO 8608 / sine / smooth road profile to NPZ
simulate       coupled vehicle-bridge simulation of a scenario
model          contact-point state-space model of a scenario (JSON)
derive         symbolic derivation of a vehicle's model (preset, scenario or TOML)
observability  observability of the augmented discrete system
estimate       simulate, measure and estimate the contact-point acceleration
identify       bridge frequencies from the estimated residual response (passes)
compare        several estimators on the same measurements, side by side
reproduce      the paper's Figs. 4-6 with metrics (the main job)
study          a parameter study on local processes or a Dask cluster
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shutil
import signal
import sys
import textwrap
import time as _time
import traceback
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from vbitools.errors import VbitoolsError

__all__ = ["main", "build_parser", "UsageError", "EXIT_USER_ERROR", "EXIT_INTERNAL_ERROR", "EXIT_NOT_OBSERVABLE"]

#: NumPy's floating-point warnings (and those of its reductions over empty or all-NaN data).
_NUMPY_FLOATING_POINT = (r"(overflow|invalid value|divide by zero|underflow) encountered|Mean of empty slice|"
                         r"All-NaN (slice|axis) encountered|Degrees of freedom <= 0")

#: Exit status of a user mistake (one line on stderr).
EXIT_USER_ERROR = 2
#: Exit status of an internal error (a bug: traceback on stderr).
EXIT_INTERNAL_ERROR = 1
#: Exit status of `vbitools observability` when the scenario's sensor set is not observable.
EXIT_NOT_OBSERVABLE = 3


class UsageError(VbitoolsError):
    """A command-line mistake: printed as one line, exit status 2."""


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit status.

    A user mistake (:class:`vbitools.errors.VbitoolsError`, an ``OSError`` on
    a file or a ``UnicodeError`` decoding one, a ``MemoryError``) prints one
    line on stderr and returns 2; any other exception -- a plain
    ``ValueError`` among them -- is a bug: its traceback is printed and 1
    returned.  SIGINT returns 130 and SIGTERM 143, after the temporary files
    of unfinished outputs are removed; a closed output pipe
    (``vbitools model --json | head -c 10``) ends quietly.  Warnings are
    shown as ``vbitools: warning: ...`` lines during the run only (the global
    ``warnings.showwarning`` is restored afterwards); NumPy's floating-point
    warnings are not shown (the code checks the results they would concern).

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments without the program name (default ``sys.argv[1:]``).
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    if not hasattr(args, "handler"):
        parser.print_help(sys.stderr)
        return EXIT_USER_ERROR
    command = f"vbitools {args.command}"
    if sys.stdout is None:  # started with stdout closed (`>&-`): nothing could be printed
        print(f"{command}: error: standard output is closed; redirect it to a file or to {os.devnull} instead",
              file=sys.stderr)
        return EXIT_USER_ERROR
    with warnings.catch_warnings(), _terminate_as_exit():
        warnings.showwarning = _show_warning
        # NumPy's floating-point warnings name a ufunc, not the cause: the code checks its results
        # (an estimate that is not finite is an error naming the estimator).
        warnings.filterwarnings("ignore", message=_NUMPY_FLOATING_POINT, category=RuntimeWarning)
        try:
            status = args.handler(args) or 0
            sys.stdout.flush()
            return status
        except BrokenPipeError:
            return _closed_pipe()
        except KeyboardInterrupt:
            print(f"{command}: interrupted", file=sys.stderr)
            return 130
        except _Terminated:
            print(f"{command}: terminated", file=sys.stderr)
            return 143
        except MemoryError as error:
            detail = str(error).splitlines()[0] if str(error) else "allocation failed"
            print(f"{command}: error: the run needs more memory than is available ({detail}); "
                  f"ask for fewer samples (a shorter run or a longer step) or a coarser mesh", file=sys.stderr)
            return EXIT_USER_ERROR
        except Exception as error:
            if not isinstance(error, _USER_ERRORS):
                traceback.print_exc()
                print(f"{command}: internal error (a bug in vbitools; please report it with the traceback "
                      f"above)", file=sys.stderr)
                return EXIT_INTERNAL_ERROR
            if isinstance(error, OSError) and error.filename is None and _raised_here(error):
                error.filename = "standard output"   # print() to a full disk or a broken device
            print(f"{command}: error: {_one_line(error)}", file=sys.stderr)
            return EXIT_USER_ERROR


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``vbitools`` command."""
    from vbitools import __version__
    from vbitools.estimation.registry import estimator_names

    parser = _ArgumentParser(
        prog="vbitools",
        description="Drive-by bridge monitoring: simulate vehicle-bridge interaction and "
        "estimate the contact-point acceleration from on-board sensors.",
    )
    parser.add_argument("--version", action="version", version=f"vbitools {__version__}")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND")

    road = commands.add_parser("road", help="sample a road profile (ISO 8608 class, sine or smooth)")
    road.add_argument("--class", dest="road_class", default="A", help="ISO 8608 class A-H (default A)")
    road.add_argument("--profile", default="iso8608", choices=["iso8608", "sine", "smooth"])
    road.add_argument("--length", type=float, default=1000.0, help="profile length, m (default 1000)")
    road.add_argument("--dx", type=float, default=0.05, help="sample spacing, m (default 0.05)")
    road.add_argument("--start", type=float, default=0.0,
                      help="position of the first sample, m (default 0; negative to cover a scenario's "
                           "approach when the file is its road.file)")
    road.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    road.add_argument("--band", type=float, nargs=2, default=(0.011, 2.83), metavar=("NMIN", "NMAX"),
                      help="wavenumber band, cycle/m (default 0.011 2.83)")
    road.add_argument("--components", type=int, default=None, help="number of cosines (iso8608)")
    road.add_argument("--amplitude", type=float, default=None, help="sine amplitude, m (required with --profile sine)")
    road.add_argument("--wavelength", type=float, default=None,
                      help="sine wavelength, m (required with --profile sine)")
    road.add_argument("--out", required=True, help="output .npz (or .mat) with x, elevation, slope, curvature")
    road.set_defaults(handler=_cmd_road)

    simulate = commands.add_parser("simulate", help="coupled vehicle-bridge simulation of a scenario")
    _scenario_arguments(simulate)
    simulate.add_argument("--out", required=True, help="output .npz (or .mat)")
    simulate.add_argument("--method", default="modal", choices=["modal", "direct"],
                          help="modal (fast, default) or direct (reference monolithic Newmark)")
    simulate.set_defaults(handler=_cmd_simulate)

    model = commands.add_parser("model", help="contact-point state-space model of a scenario")
    _scenario_arguments(model)
    model.add_argument("--json", action="store_true", help="print the model as JSON only")
    model.set_defaults(handler=_cmd_model)

    derive = commands.add_parser("derive", help="symbolic derivation of a vehicle's contact-point model")
    derive.add_argument("model", metavar="SCENARIO_OR_TOML",
                        help="a preset (sprung-mass, quarter-car, two-axle, three-axle, tractor-semitrailer, "
                             "three-axle-walking-beam), a built-in scenario or a TOML file with a [vehicle] table")
    derive.add_argument("--latex", action="store_true", help="print LaTeX instead of plain text")
    derive.add_argument("--substitute", metavar="SCENARIO", nargs="?", const="", default=None,
                        help="substitute the numbers (of SCENARIO if given, else of the vehicle itself) and "
                             "print the numeric model")
    derive.add_argument("--json", action="store_true", help="print JSON only")
    derive.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE",
                        help="override a scenario value (repeatable)")
    derive.set_defaults(handler=_cmd_derive)

    observability = commands.add_parser("observability", help="observability of the augmented discrete system")
    _scenario_arguments(observability)
    observability.add_argument("--json", action="store_true", help="print the report as JSON only")
    observability.add_argument("--survey", action="store_true",
                               help="also list the minimal observable sets of the vehicle's accelerometers "
                                    "(one per DOF) and elongation sensors (one per suspension)")
    observability.set_defaults(handler=_cmd_observability)

    estimators = dict(formatter_class=argparse.RawDescriptionHelpFormatter, epilog=_estimator_list())
    estimate = commands.add_parser("estimate", help="estimate the contact-point acceleration of a scenario",
                                   **estimators)
    _scenario_arguments(estimate)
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
    estimate.set_defaults(handler=_cmd_estimate)

    identify = commands.add_parser("identify", help="identify the bridge frequencies from the estimated "
                                   "residual contact-point response", **estimators)
    _scenario_arguments(identify)
    identify.add_argument("--passes", type=int, default=1,
                          help="number of passes (road and sensor seeds increase by one per pass; default 1)")
    identify.add_argument("--estimator", choices=estimator_names(), default=None,
                          help="run this estimator (listed below) with its own defaults (not the scenario's "
                               "[estimator] settings of another method); --set estimator.KEY applies to it")
    identify.add_argument("--speeds", type=float, nargs="+", default=None, metavar="V",
                          help="vehicle speeds of the passes, m/s, used in turn (default the scenario's)")
    identify.add_argument("--modes", type=int, default=3, help="number of bridge modes (default 3)")
    from vbitools.bridge_likelihood import DEFAULT_IDENTIFICATION_METHOD, IDENTIFICATION_METHODS
    identify.add_argument("--method", choices=tuple(IDENTIFICATION_METHODS), default=DEFAULT_IDENTIFICATION_METHOD,
                          help="identification method (default %(default)s): "
                               + "; ".join(f"{m.name}: {m.summary}" for m in IDENTIFICATION_METHODS.values()))
    identify.add_argument("--out", default=None, metavar="DIR",
                          help="folder for identification.json and identification_spectrum.png "
                          "(default vbitools-identify without --json; nothing is written with --json alone)")
    identify.add_argument("--json", action="store_true", help="print the result as JSON only")
    identify.set_defaults(handler=_cmd_identify)

    compare = commands.add_parser("compare", help="run several estimators on the same measurements and compare",
                                  **estimators)
    _scenario_arguments(compare)
    compare.add_argument("--estimators", nargs="+", default=None, metavar="NAME",
                         help=f"estimators to run, separated by spaces or commas (default all: "
                              f"{' '.join(estimator_names())})")
    compare.add_argument("--out", default=None, metavar="DIR",
                         help="write DIR/comparison.csv and DIR/comparison.png")
    compare.add_argument("--json", action="store_true", help="print the comparison as JSON only")
    compare.set_defaults(handler=_cmd_compare)

    reproduce = commands.add_parser("reproduce", help="reproduce the paper's Figs. 4-6 and metrics")
    reproduce.add_argument("--out", default="vbitools-reproduce", help="output folder (default vbitools-reproduce)")
    reproduce.set_defaults(handler=_cmd_reproduce)

    study = commands.add_parser("study", help="run a parameter study (grid / random draws) or summarise one",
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
    study.set_defaults(handler=_cmd_study)
    return parser


class _ArgumentParser(argparse.ArgumentParser):
    """An argument parser whose mistakes are one line, ``vbitools CMD: error: ...``, and exit status 2.

    argparse prints the whole usage before the message; the usage stays one
    ``--help`` away (the sub-commands are built with this class too).
    """

    def error(self, message: str):
        self.exit(EXIT_USER_ERROR, f"{self.prog}: error: {' '.join(message.split())} (see {self.prog} --help)\n")


def _estimator_list() -> str:
    """The registered estimators, one per line with the registry's summary (the epilog of a command's help)."""
    from vbitools.estimation.registry import ESTIMATORS

    width = max(60, shutil.get_terminal_size().columns - 2)
    indent = 2 + max(len(name) for name in ESTIMATORS) + 2
    lines = ["estimators (their settings: docs/scenarios.md):"]
    for name, estimator in ESTIMATORS.items():
        lines.extend(textwrap.wrap(estimator.summary, width, initial_indent=f"  {name:<{indent - 4}}  ",
                                   subsequent_indent=" " * indent))
    return "\n".join(lines)


# --- sub-commands ------------------------------------------------------------------
def _scenario_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", metavar="SCENARIO", help="built-in scenario name or TOML path")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE",
                        help="override a scenario value, VALUE in TOML syntax (repeatable)")


def _load(args, **options):
    """The scenario of ``args`` with its ``--set`` overrides; ``options`` go to ``load_scenario``
    (``estimator=`` for ``--estimator``, ``compared=`` for ``compare --estimators``)."""
    from vbitools.scenario import load_scenario

    return load_scenario(args.scenario, args.overrides, **options)


def _check_array_out(args) -> None:
    """Fail before any work if ``--out`` cannot take an array file (suffix, folder)."""
    from vbitools._io import ARRAY_SUFFIXES, check_output_path

    check_output_path(args.out, suffixes=ARRAY_SUFFIXES, name="--out")


def _cmd_road(args) -> int:
    from vbitools._io import save_arrays
    from vbitools._validation import check_positive
    from vbitools.road import road_from_spec, warn_if_undersampled

    _check_array_out(args)
    _check_road_options(args)
    length = check_positive("--length", args.length, "m")
    dx = check_positive("--dx", args.dx, "m")
    if dx > length:
        raise UsageError(f"--dx ({dx} m) must not exceed --length ({length} m)")
    spec: dict = {"profile": args.profile}
    if args.profile == "iso8608":
        spec.update({"class": args.road_class, "seed": args.seed, "wavenumber_band": list(args.band)})
        if args.components is not None:
            spec["components"] = args.components
    elif args.profile == "sine":
        missing = [flag for flag, value in (("--amplitude A", args.amplitude), ("--wavelength L", args.wavelength))
                   if value is None]
        if missing:
            raise UsageError(f"--profile sine needs {' and '.join(missing)} (amplitude and wavelength in m)")
        spec.update({"amplitude": args.amplitude, "wavelength": args.wavelength})
    profile = road_from_spec(spec)
    warn_if_undersampled(profile, dx)
    start = float(args.start)
    if not np.isfinite(start):
        raise UsageError(f"--start must be a finite position in m, got {args.start}")
    x = start + np.arange(int(round(length / dx)) + 1) * dx
    elevation, slope, curvature = profile.evaluate(x)
    save_arrays(args.out, {"x": x, "elevation": elevation, "slope": slope, "curvature": curvature})
    label = f"class {args.road_class}" if args.profile == "iso8608" else args.profile
    print(f"road {label}: {x.size} samples over {length:g} m from x = {start:g} m, RMS elevation "
          f"{1e3 * float(np.sqrt(np.mean(elevation ** 2))):.3f} mm -> {args.out}")
    return 0


#: The ``vbitools road`` options of each profile (the others must keep their defaults).
_ROAD_OPTIONS = {"iso8608": ("road_class", "seed", "band", "components"), "sine": ("amplitude", "wavelength"),
                 "smooth": ()}
_ROAD_FLAGS = {"road_class": "--class", "seed": "--seed", "band": "--band", "components": "--components",
               "amplitude": "--amplitude", "wavelength": "--wavelength"}


def _check_road_options(args) -> None:
    """Refuse a profile option given with a profile it does not apply to (it would be ignored)."""
    defaults = {"road_class": "A", "seed": 0, "band": (0.011, 2.83), "components": None, "amplitude": None,
                "wavelength": None}
    for option, flag in _ROAD_FLAGS.items():
        value = getattr(args, option)
        if option not in _ROAD_OPTIONS[args.profile] and tuple(np.atleast_1d(value)) != tuple(
                np.atleast_1d(defaults[option])):
            owners = [name for name, options in _ROAD_OPTIONS.items() if option in options]
            raise UsageError(f"{flag} {value if not isinstance(value, (list, tuple)) else ' '.join(map(str, value))} "
                             f"applies to --profile {' or '.join(owners)}, not {args.profile}")


def _cmd_simulate(args) -> int:
    from vbitools._io import check_distinct_paths

    _check_array_out(args)
    check_distinct_paths({"--out": args.out}, {"SCENARIO": _scenario_file(args)})
    scenario = _load(args)
    from vbitools.simulation import simulate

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


def _cmd_model(args) -> int:
    from vbitools.model import state_space_to_json

    scenario = _load(args)
    continuous, discrete = _scenario_state_space(scenario)
    document = state_space_to_json(continuous, discrete)
    if args.json:
        print(json.dumps(document))
    else:
        print(f"{scenario.name}: contact-point model, {len(document['states'])} states, "
              f"{len(document['inputs'])} inputs, {len(document['outputs'])} outputs")
        method, dt = scenario["model"]["discretization"], document["discrete"]["dt"]
        _print_models(continuous, discrete, method, dt)
    return 0


def _print_models(continuous, discrete, method: str, dt: float) -> None:
    """The continuous model, then the discrete one with its discretisation and step (``model``, ``derive``)."""
    import textwrap

    width = _text_width()
    for label, names in (("states", continuous.state_labels), ("inputs", continuous.input_labels),
                         ("outputs", continuous.output_labels)):
        print(textwrap.fill(f"{label} ({len(names)}): {', '.join(names)}", width=width, subsequent_indent="    "))
    for heading, system in (("continuous model: dx/dt = A x + B u, y = C x + D u", continuous),
                            (f"discrete model ({method}, dt = {dt:g} s): x[k+1] = A x[k] + B u[k], "
                             f"y[k] = C x[k] + D u[k]", discrete)):
        print(f"\n== {heading} ==")
        for name in ("A", "B", "C", "D"):
            matrix = np.asarray(getattr(system, name), dtype=float)
            print(f"{name} = " + np.array2string(matrix, max_line_width=width, prefix=f"{name} = ",
                                                 precision=6))


def _cmd_derive(args) -> int:
    import time as clock

    from vbitools import symbolic
    from vbitools.model import discretize, state_space_to_json

    target = _derive_target(args.model, args.overrides)
    if args.overrides and target["scenario"] is None and target["numbers"] is None and not args.substitute:
        raise UsageError(f"--set {args.overrides[0]} needs --substitute SCENARIO (it overrides that scenario's "
                         f"values; {args.model} is a preset with no values of its own)")
    source = target
    if args.substitute:                                      # numbers (and sensors) of another scenario
        source = _derive_target(args.substitute, args.overrides)
        if source["scenario"] is None:
            raise UsageError(f"--substitute {args.substitute}: not a scenario (a built-in name or a TOML file)")
        if isinstance(target["key"], str) and source["key"] != target["key"]:
            raise UsageError(f"scenario {source['label']!r} has vehicle.model = {source['model']!r}, "
                             f"not {target['key']!r}")
    accelerations, elongations = source["accelerations"], source["elongations"]
    start = clock.perf_counter()
    derived = symbolic.derive_contact_point_model(target["key"], accelerations=accelerations, elongations=elongations)
    elapsed = clock.perf_counter() - start
    if args.substitute is None:
        if args.json:
            print(json.dumps(derived.to_json()))
        else:
            print(_wrap_latex(derived.latex(), _text_width()) if args.latex else derived.pretty(width=_text_width()))
            print(f"\n% derived in {elapsed:.1f} s" if args.latex else f"\nderived in {elapsed:.1f} s")
        return 0
    scenario = source["scenario"]
    model_settings = scenario["model"] if scenario is not None else {"contact_mass": 1e-3, "discretization": "tustin"}
    time_step = scenario["run"]["time_step"] if scenario is not None else 1e-3
    continuous = derived.numeric_state_space(source["numbers"], contact_mass=model_settings["contact_mass"])
    discrete = discretize(continuous, time_step, method=model_settings["discretization"])
    if args.json:
        print(json.dumps(state_space_to_json(continuous, discrete)))
        return 0
    note = "" if scenario is not None else " (no scenario: contact mass 1e-3 kg, dt 1e-3 s, tustin)"
    print(f"{derived.preset}: numeric model from the symbolic derivation{note}")
    _print_models(continuous, discrete, model_settings["discretization"], time_step)
    return 0


def _wrap_latex(text: str, width: int) -> str:
    """LaTeX lines longer than ``width`` broken where TeX reads a newline as a space.

    A matrix breaks after each row separator ``\\\\`` and, where a row is still too
    long, after column separators ``&``; a ``%`` comment continues as a new comment
    line.  Nothing else is changed, so the result typesets as before.
    """
    import textwrap

    lines = []
    for line in text.splitlines():
        if len(line) <= width:
            lines.append(line)
        elif line.lstrip().startswith("%"):
            lines.extend(textwrap.wrap(line, width=width, subsequent_indent="% ", break_long_words=False,
                                       break_on_hyphens=False))
        else:
            for row in line.replace("\\\\", "\\\\\n").splitlines():
                current = ""
                for cell in row.split(" & "):      # then after column separators, if still too long
                    piece = cell if not current else " & " + cell
                    if current and len(current) + len(piece) + 2 > width:   # room for the " &"
                        lines.append(current + " &")
                        current = cell
                    else:
                        current += piece
                lines.append(current)
    return "\n".join(lines)


def _text_width() -> int:
    """Width of wrapped text output: the terminal's columns when stdout is one, else 100."""
    import shutil

    if sys.stdout.isatty():
        return max(40, shutil.get_terminal_size((100, 24)).columns)
    return 100


def _derive_target(name: str, overrides) -> dict:
    """What `vbitools derive` works on: a preset name, or the [vehicle] and [sensors] of a TOML file."""
    import tomllib
    from pathlib import Path

    from vbitools import symbolic
    from vbitools.scenario import BUILTIN_SCENARIOS, load_scenario, parse_override

    target = {"key": None, "numbers": None, "scenario": None, "accelerations": None, "elongations": None,
              "label": name, "model": None}
    if name in symbolic.SYMBOLIC_PRESETS or name == "moving-force":
        target.update(key=name, model=name)
        return target
    if name in BUILTIN_SCENARIOS:
        data = None
    elif Path(name).is_file():
        try:
            data = tomllib.loads(Path(name).read_text())
        except tomllib.TOMLDecodeError as error:
            raise UsageError(f"{name}: invalid TOML: {error}") from None
    else:
        raise UsageError(f"{name!r} is neither a preset ({', '.join(symbolic.SYMBOLIC_PRESETS)}), a built-in "
                         f"scenario ({', '.join(BUILTIN_SCENARIOS)}) nor a TOML file")
    if data is None or any(section in data for section in ("bridge", "road", "run")):
        scenario = load_scenario(name, overrides)
        vehicle, sensors = dict(scenario["vehicle"]), dict(scenario["sensors"])
        target["scenario"], target["label"] = scenario, scenario.name
    else:                                                    # a file with a [vehicle] table (and [sensors])
        for override in overrides:
            section, key, value = parse_override(override)
            data.setdefault(section, {})[key] = value
        unknown = sorted(set(data) - {"name", "description", "vehicle", "sensors"})
        if unknown or "vehicle" not in data:
            raise UsageError(f"{name}: a vehicle file has a [vehicle] table and optionally [sensors] "
                             f"(or is a whole scenario); got {', '.join(unknown) or 'no [vehicle]'}")
        vehicle, sensors = dict(data["vehicle"]), dict(data.get("sensors", {}))
    model = vehicle.get("model")
    target["model"] = model
    if model == "generic":
        from vbitools.vehicle_description import vehicle_description_from_mapping

        target["key"] = vehicle_description_from_mapping(vehicle)
    elif model in symbolic.SYMBOLIC_PRESETS or model == "moving-force":
        target["key"] = model
    else:
        raise UsageError(f"{name}: vehicle.model must be a preset ({', '.join(symbolic.SYMBOLIC_PRESETS)}) or "
                         f"generic, got {model!r}")
    target["numbers"] = vehicle
    target["accelerations"] = sensors.get("accelerations")
    target["elongations"] = sensors.get("elongations")
    if target["accelerations"] is not None and target["elongations"] is None:
        target["elongations"] = ()
    if target["elongations"] is not None and target["accelerations"] is None:
        target["accelerations"] = ()
    return target


def _cmd_observability(args) -> int:
    from vbitools.model import minimal_observable_sensor_sets, observability

    scenario = _load(args)
    _, discrete = _scenario_state_space(scenario)
    report = observability(discrete)
    survey = None
    if args.survey:
        with ProgressBar(f"observability survey {scenario.name}") as bar, _progress_listener(bar):
            survey = minimal_observable_sensor_sets(scenario.vehicle_model(), scenario["run"]["time_step"],
                                                    contact_mass=scenario["model"]["contact_mass"],
                                                    method=scenario["model"]["discretization"])
    if args.json:
        document = report.to_dict()
        if survey is not None:
            document["survey"] = survey.to_dict()
        print(json.dumps(document))
    else:
        import textwrap

        print(textwrap.fill(f"{scenario.name}: {report.verdict}", width=_text_width(), subsequent_indent="    "))
        print(f"rank {report.rank} of {report.n_states}, PBH rank at z=1 {report.pbh_rank_at_1}, "
              f"condition number {report.condition_number:.3g}")
        if survey is not None:
            _print_survey(survey)
    return 0 if report.observable else EXIT_NOT_OBSERVABLE


@contextlib.contextmanager
def _progress_listener(bar):
    """Send :func:`vbitools.progress.report` calls of the block to ``bar(fraction)``."""
    from vbitools.progress import listening

    with listening(lambda stage, fraction: bar(fraction)):
        yield


def _print_survey(survey) -> None:
    import textwrap

    width = _text_width()
    available = (f"accelerometers {', '.join(survey.accelerations) or '(none)'}; elongation sensors "
                 f"{', '.join(survey.elongations) or '(none)'}")
    print(textwrap.fill(f"available sensors: {available}", width=width, subsequent_indent="    "))
    if not survey.minimal:
        print("no set of these sensors makes the augmented system observable")
        return
    print(f"{len(survey.minimal)} minimal observable sensor set(s) (observable, and no proper subset is; "
          f"{survey.subsets_checked} subsets checked):")
    for accelerations, elongations in survey.minimal[:_SURVEY_LINES]:
        parts = ([f"accelerations {', '.join(accelerations)}"] if accelerations else []) + (
            [f"elongations {', '.join(elongations)}"] if elongations else [])
        print(textwrap.fill("  " + "; ".join(parts), width=width, subsequent_indent="      "))
    if len(survey.minimal) > _SURVEY_LINES:
        print(f"  ... and {len(survey.minimal) - _SURVEY_LINES} more (--json lists them all)")


#: Minimal sensor sets `vbitools observability --survey` prints as text (--json gives every one).
_SURVEY_LINES = 40


def _cmd_estimate(args) -> int:
    from vbitools._io import check_distinct_paths, check_input_file, check_output_path
    from vbitools.workflow import ESTIMATE_SUFFIXES, estimate_recording, run_estimation

    if args.data is not None and args.simulation is not None:
        raise UsageError("give --data (a recording) or --simulation (a simulation file), not both")
    check_output_path(args.out, suffixes=ESTIMATE_SUFFIXES, name="--out")
    if args.metrics is not None:
        check_output_path(args.metrics, name="--metrics")
    inputs = {"--data": args.data, "--simulation": args.simulation}
    for option, path in inputs.items():
        if path is not None:
            check_input_file(path, name=option)
    check_distinct_paths({"--out": args.out, "--metrics": args.metrics}, {**inputs, "SCENARIO": _scenario_file(args)})
    if args.data is not None:
        from vbitools.scenario import load_scenario

        # a recording needs the vehicle, sensors, model and estimator only: no bridge, road or run
        scenario = load_scenario(args.scenario, args.overrides, required_sections=("vehicle",),
                                 estimator=args.estimator)
        with ProgressBar(f"estimate {scenario.name}"):
            outcome = estimate_recording(scenario, args.data, method=args.estimator)
    else:
        scenario = _load(args, estimator=args.estimator)
        with ProgressBar(f"estimate {scenario.name}", stage="simulation") as bar:
            outcome = run_estimation(scenario, method=args.estimator, simulation=args.simulation, progress=bar)
    outcome.save(args.out, metrics_path=args.metrics)
    print(outcome.summary_line(args.out))
    return 0


def _cmd_identify(args) -> int:
    from pathlib import Path

    from vbitools._io import save_json
    from vbitools.identification import identify_scenario

    if args.passes < 1:
        raise UsageError(f"--passes must be a positive integer, got {args.passes}")
    if args.modes < 1:
        raise UsageError(f"--modes must be a positive integer, got {args.modes}")
    folder = Path(args.out if args.out is not None else ("vbitools-identify" if not args.json else ""))
    if str(folder) not in ("", ".") and folder.exists() and not folder.is_dir():
        raise UsageError(f"--out {str(folder)!r} exists and is not a folder")
    scenario = _load(args, estimator=args.estimator)
    identification = getattr(args, "method", "moving-observer")
    with ProgressBar(f"identify {scenario.name}", stage="passes") as bar:
        if identification == "moving-observer":
            combined = identify_scenario(scenario, passes=args.passes, method=args.estimator, speeds=args.speeds,
                                         modes=args.modes, progress=bar)
        else:
            from vbitools.bridge_likelihood import identification_method

            combined = identification_method(identification).run(scenario, passes=args.passes, speeds=args.speeds,
                                                                  modes=args.modes, estimator=args.estimator,
                                                                  progress=bar)
    method = args.estimator or scenario["estimator"]["method"]
    if identification != "moving-observer":
        method = identification     # no estimator runs: the raw measurements are used
    document = {"scenario": scenario.name, "estimator": method, "method": identification, "passes_run": args.passes,
                **combined.to_dict()}
    write = args.out is not None or not args.json
    if write:
        from vbitools.plotting import plot_identification

        folder.mkdir(parents=True, exist_ok=True)
        save_json(folder / "identification.json", document)
        plot_identification(combined, title=f"{scenario.name}: residual spectra ({args.passes} pass(es), {method})",
                            path=folder / "identification_spectrum.png")
    if args.json:
        print(json.dumps(document))
        return 0
    print(f"{scenario.name}: {args.passes} pass(es), estimator {method}")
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
    print(f"identification.json and identification_spectrum.png in {folder}/")
def _cmd_compare(args) -> int:
    from pathlib import Path

    from vbitools.comparison import compare_estimators

    names = _name_list(args.estimators)
    out = None
    if args.out is not None:
        out = Path(args.out)
        if out.exists() and not out.is_dir():
            raise UsageError(f"--out {args.out}: exists and is not a folder")
        if not out.parent.is_dir():
            raise UsageError(f"--out {args.out}: folder {out.parent} does not exist")
        if out.is_dir():
            from vbitools._io import check_output_path

            for name in ("comparison.csv", "comparison.png"):   # refused before the work, not after it
                check_output_path(out / name, name="--out")
    from vbitools.estimation import estimator_names

    scenario = _load(args, compared=names if names else estimator_names())
    with ProgressBar(f"compare {scenario.name}", stage="estimators") as bar:
        comparison = compare_estimators(scenario, names, progress=bar)
    if out is not None:
        from vbitools.plotting import plot_estimator_comparison

        out.mkdir(exist_ok=True)
        comparison.save_csv(out / "comparison.csv")
        from vbitools.workflow import ERROR_START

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


def _name_list(items) -> list[str] | None:
    """``--estimators a b``, ``--estimators a,b`` and ``--estimators a, b`` alike: the names in order."""
    if items is None:
        return None
    return [name.strip() for item in items for name in item.split(",") if name.strip()]


def _scenario_file(args) -> str | None:
    """The scenario argument if it names a file (not a built-in scenario)."""
    return args.scenario if Path(args.scenario).is_file() else None


#: Files `vbitools reproduce` writes into its --out folder.
_REPRODUCE_OUTPUTS = ("fig4_sprung_mass.png", "fig5_two_axle.png", "fig6_residual.png", "metrics.json")


def _cmd_reproduce(args) -> int:
    from vbitools._io import check_output_path
    from vbitools.reproduce import reproduce

    folder = Path(args.out)
    if folder.exists() and not folder.is_dir():
        raise UsageError(f"--out {str(folder)!r} exists and is not a folder")
    if folder.is_dir():
        for name in _REPRODUCE_OUTPUTS:
            check_output_path(folder / name, name="--out")
    else:
        existing = next(parent for parent in folder.absolute().parents if parent.exists())
        if not existing.is_dir() or not os.access(existing, os.W_OK | os.X_OK):
            raise UsageError(f"--out {str(folder)!r} cannot be created: {str(existing)!r} is not a writable folder")
    summary = reproduce(args.out)
    print(summary)
    return 0


def _cmd_study(args) -> int:
    from vbitools.studies import load_study, run_study, summarize_study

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
    study = load_study(args.study, estimators=_name_list(args.estimators))
    from vbitools.executors import WorkerLostError

    try:
        with _StudyProgressBar(f"study {study.name}") as bar:
            report = run_study(study, args.out, workers=args.workers, scheduler=args.scheduler,
                               keep_arrays=args.keep_arrays, force=args.force, retry_failed=args.retry_failed,
                               progress=bar)
    except WorkerLostError as error:
        print(f"vbitools study: error: {error}; run the same command again to continue", file=sys.stderr)
        return 1
    print(report.summary_line())
    return 0


class _StudyProgressBar:
    """Runs done / total with the ETA on stderr: redrawn on a terminal, a line every 10 s in a log."""

    def __init__(self, label: str, *, stream=None, interval: float = 10.0):
        self.label, self.interval = label, interval
        self.stream = sys.stderr if stream is None else stream
        self._terminal = hasattr(self.stream, "isatty") and self.stream.isatty()
        self._last = -float("inf")
        self._shown = False

    def __enter__(self):
        return self

    def __call__(self, progress) -> None:
        now = _time.perf_counter()
        last = progress.done == progress.total
        if not self._terminal and not last and now - self._last < self.interval:
            return
        self._last = now
        filled = int(30 * progress.done / max(progress.total, 1))
        eta = progress.eta
        eta_text = "" if eta != eta else f", ETA {_duration(eta)}"
        failed = f", {progress.failed} failed" if progress.failed else ""
        line = (f"{self.label} [{'#' * filled}{'.' * (30 - filled)}] {progress.done}/{progress.total} runs"
                f"{failed}, {_duration(progress.elapsed)}{eta_text}")
        if self._terminal:
            self.stream.write(f"\r{line}\x1b[K")
            self._open = True
            if self not in _OPEN_LINES:
                _OPEN_LINES.append(self)
        else:
            self.stream.write(line + "\n")
        self.stream.flush()
        self._shown = True

    def end_line(self) -> None:
        """End the line drawn on a terminal (before a warning or at the end)."""
        if getattr(self, "_open", False):
            self.stream.write("\n")
            self.stream.flush()
            self._open = False
        if self in _OPEN_LINES:
            _OPEN_LINES.remove(self)

    def __exit__(self, *exc) -> bool:
        self.end_line()
        return False


def _duration(seconds: float) -> str:
    seconds = max(0.0, float(seconds))
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.1f} min"
    return f"{seconds / 3600:.1f} h"


def _scenario_state_space(scenario):
    from vbitools.model import contact_point_model, discretize

    sensors, model = scenario["sensors"], scenario["model"]
    vehicle = scenario.vehicle_model()
    built = contact_point_model(vehicle, accelerations=sensors.get("accelerations", ()),
                                elongations=sensors.get("elongations", ()), contact_mass=model["contact_mass"])
    discrete = discretize(built.continuous, scenario["run"]["time_step"], method=model["discretization"])
    return built.continuous, discrete


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """Warnings as one line on stderr, without the source location (users are not debugging)."""
    stream = sys.stderr if file is None else file
    try:
        _end_progress_lines()
        stream.write(f"vbitools: warning: {_one_line(message)}\n")
    except (OSError, ValueError):  # stderr closed: warnings are not worth a crash
        pass


class _Terminated(BaseException):
    """Raised by the SIGTERM handler so that unfinished outputs clean up like on Ctrl-C."""


@contextlib.contextmanager
def _terminate_as_exit():
    """While the command runs, SIGTERM raises :class:`_Terminated` (default handler restored after)."""
    def handler(signum, frame):
        raise _Terminated()

    try:
        previous = signal.signal(signal.SIGTERM, handler)
    except (ValueError, OSError):  # not the main thread: leave signals alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _closed_pipe() -> int:
    """stdout's reader went away: stop quietly, as a Unix tool killed by SIGPIPE would (status 141)."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())   # no second BrokenPipeError when Python flushes at exit
    except (OSError, ValueError):
        pass
    return 128 + 13


#: What a user can cause: the project's error family, and a file that cannot be opened, written or decoded.
_USER_ERRORS = (VbitoolsError, OSError, UnicodeError)


def _raised_here(error: BaseException) -> bool:
    """Whether ``error`` was raised by a statement of this module (a ``print`` of a command)."""
    frames = traceback.extract_tb(error.__traceback__)
    return bool(frames) and Path(frames[-1].filename).resolve() == Path(__file__).resolve()


def _one_line(error) -> str:
    """The first line of an error message; an OSError gets its file name and reason."""
    if isinstance(error, OSError) and error.strerror:
        name = f" {error.filename!r}" if error.filename else ""
        return f"{error.strerror}:{name}".rstrip(":") if name else error.strerror
    text = str(error).strip()
    return text.splitlines()[0] if text else type(error).__name__


#: Progress lines now drawn on a terminal without their newline (a warning ends them first).
_OPEN_LINES: list = []


def _end_progress_lines() -> None:
    """End every progress line still open on a terminal, so that the next message starts a line of its own."""
    for bar in list(_OPEN_LINES):
        bar.end_line()


class ProgressBar:
    """Progress of a command on stderr, with the time left, for runs longer than ``delay`` seconds.

    Call it with the completed fraction (0-1) of the command's own stage
    (``stage``: the simulation, the passes, the estimators); inside the
    ``with`` block it also listens to :func:`vbitools.progress.report`, so
    the long steps deep inside (tuning, searches, MHE windows) show their
    own fraction and time left.  On a terminal the line is redrawn in place
    (``\\r``) at most every ``redraw`` seconds; anywhere else (a log file, a
    pipe) it writes whole lines only, one at most every ``interval`` seconds
    per stage.  A warning printed meanwhile ends the line first.

    Parameters
    ----------
    label : str
        Start of the line, e.g. ``"estimate paper-two-axle"``.
    stage : str
        Name of the fractions given by calling the bar.
    delay : float
        Nothing is shown before this many seconds, s.
    stream : file, optional
        Default ``sys.stderr``.
    interval : float
        Seconds between two lines of one stage when the stream is not a terminal, s.
    redraw : float
        Seconds between two redraws on a terminal, s.
    """

    def __init__(self, label: str, *, stage: str = "", delay: float = 2.0, stream=None, interval: float = 10.0,
                 redraw: float = 0.2):
        self.label, self.stage, self.delay, self.interval, self.redraw = label, stage, delay, interval, redraw
        self.stream = sys.stderr if stream is None else stream
        self._terminal = bool(getattr(self.stream, "isatty", lambda: False)())
        self._shown = False          # a line was written
        self._open = False           # a terminal line is drawn without its newline
        self._stages: dict[str, list] = {}   # stage -> [fraction, start time, last line time]
        self._inner: str | None = None
        self._drawn = -float("inf")

    def __enter__(self) -> ProgressBar:
        from vbitools.progress import listening

        self._start = _time.perf_counter()
        self._listening = listening(self.report)
        self._listening.__enter__()
        return self

    def __call__(self, fraction: float) -> None:
        self.report(self.stage, fraction, outer=True)

    def report(self, stage: str, fraction: float, *, outer: bool = False) -> None:
        """Record that ``stage`` is ``fraction`` (0-1) done and redraw when due (a progress listener)."""
        now = _time.perf_counter()
        fraction = min(max(float(fraction), 0.0), 1.0)
        state = self._stages.get(stage)
        if state is None or (fraction < state[0] and not outer):   # a stage run again (one pass after another)
            state = self._stages[stage] = [fraction, self._start if outer else now, -float("inf")]
        state[0] = fraction
        if not outer:
            self._inner = stage if fraction < 1.0 else None
        if now - self._start < self.delay:
            return
        if self._terminal:
            if now - self._drawn < self.redraw and fraction < 1.0:
                return
            self._drawn = now
            self.stream.write(f"\r{self._line(now)}\x1b[K")
            self._open = True
            if self not in _OPEN_LINES:
                _OPEN_LINES.append(self)
        else:
            shown = stage if not outer or self._inner is None else self._inner
            if now - self._stages[shown][2] < self.interval:
                return
            self._stages[shown][2] = now
            self.stream.write(self._line(now) + "\n")
        self.stream.flush()
        self._shown = True

    def _line(self, now: float) -> str:
        texts = []
        outer = self._stages.get(self.stage)
        inner = self._stages.get(self._inner) if self._inner is not None else None
        if outer is not None and (inner is None or outer[0] < 1.0):
            texts.append(self._stage_text(self.stage, outer, now, bar=inner is None))
        if inner is not None:
            texts.append(self._stage_text(self._inner, inner, now, bar=True))
        return f"{self.label}: {', '.join(texts)}; {_duration(now - self._start)} so far"

    @staticmethod
    def _stage_text(stage: str, state, now: float, *, bar: bool) -> str:
        fraction, start = state[0], state[1]
        text = f"{stage} " if stage else ""
        if bar:
            filled = int(30 * fraction)
            text += f"[{'#' * filled}{'.' * (30 - filled)}] "
        text += f"{100 * fraction:.0f}%"
        left = _time_left(fraction, now - start)
        if left is not None:
            text += f" (about {_duration(left)} left)"
        return text

    def end_line(self) -> None:
        """End the line drawn on a terminal (before a warning or at the end)."""
        if self._open:
            self.stream.write("\n")
            self.stream.flush()
            self._open = False
        if self in _OPEN_LINES:
            _OPEN_LINES.remove(self)

    def __exit__(self, *exc) -> bool:
        self._listening.__exit__(*exc)
        self.end_line()
        return False


def _time_left(fraction: float, elapsed: float) -> float | None:
    """Seconds left if the rest goes at the pace so far (None until 1 % and half a second are done, and at the end)."""
    if fraction >= 1.0 or fraction < 0.01 or elapsed < 0.5:
        return None
    return elapsed * (1.0 - fraction) / fraction


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
