"""What the commands of the ``vbitools`` tool share: exit statuses, the usage error, scenario
arguments and text output."""

from __future__ import annotations

import argparse
import contextlib
import shutil
import sys
import textwrap
from pathlib import Path

import numpy as np

from vbitools._io import ARRAY_SUFFIXES, check_output_path
from vbitools.errors import VbitoolsError
from vbitools.progress import listening


#: Exit status of a user mistake (one line on stderr).
EXIT_USER_ERROR = 2


#: Exit status of an internal error (a bug: traceback on stderr).
EXIT_INTERNAL_ERROR = 1


#: Exit status of `vbitools observability` when the scenario's sensor set is not observable.
EXIT_NOT_OBSERVABLE = 3


class UsageError(VbitoolsError):
    """A command-line mistake: printed as one line, exit status 2."""


def scenario_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", metavar="SCENARIO", help="built-in scenario name or TOML path")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE",
                        help="override a scenario value, VALUE in TOML syntax (repeatable)")


def check_array_out(args) -> None:
    """Fail before any work if ``--out`` cannot take an array file (suffix, folder)."""

    check_output_path(args.out, suffixes=ARRAY_SUFFIXES, name="--out")


def name_list(items) -> list[str] | None:
    """``--estimators a b``, ``--estimators a,b`` and ``--estimators a, b`` alike: the names in order."""
    if items is None:
        return None
    return [name.strip() for item in items for name in item.split(",") if name.strip()]


def scenario_file(args) -> str | None:
    """The scenario argument if it names a file (not a built-in scenario)."""
    return args.scenario if Path(args.scenario).is_file() else None


def print_models(continuous, discrete, method: str, dt: float) -> None:
    """The continuous model, then the discrete one with its discretisation and step (``model``, ``derive``)."""
    width = text_width()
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


def text_width() -> int:
    """Width of wrapped text output: the terminal's columns when stdout is one, else 100."""
    if sys.stdout.isatty():
        return max(40, shutil.get_terminal_size((100, 24)).columns)
    return 100


@contextlib.contextmanager
def progress_listener(bar):
    """Send :func:`vbitools.progress.report` calls of the block to ``bar(fraction)``."""

    with listening(lambda stage, fraction: bar(fraction)):
        yield


def one_line(error) -> str:
    """The first line of an error message; an OSError gets its file name and reason."""
    if isinstance(error, OSError) and error.strerror:
        name = f" {error.filename!r}" if error.filename else ""
        return f"{error.strerror}:{name}".rstrip(":") if name else error.strerror
    text = str(error).strip()
    return text.splitlines()[0] if text else type(error).__name__


