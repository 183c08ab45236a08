"""Entry point of the ``vbitools`` command: argument parsing, warnings, signals and the one-line errors."""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import signal
import sys
import traceback
import warnings
from collections.abc import Sequence
from pathlib import Path

from vbitools import __version__
from vbitools.cli.common import EXIT_INTERNAL_ERROR, EXIT_USER_ERROR, one_line
from vbitools.cli.progress_bar import end_progress_lines
from vbitools.errors import VbitoolsError


#: NumPy's floating-point warnings (and those of its reductions over empty or all-NaN data).
_NUMPY_FLOATING_POINT = (r"(overflow|invalid value|divide by zero|underflow) encountered|Mean of empty slice|"
                         r"All-NaN (slice|axis) encountered|Degrees of freedom <= 0")


#: The sub-commands and their one-line help, in the order ``vbitools --help`` lists them. Command NAME
#: is the module ``vbitools.cli.NAME``, imported only when NAME runs (or for the whole parser), so that a
#: command loads only what it uses.
COMMANDS = {
    'road': 'sample a road profile (ISO 8608 class, sine or smooth)',
    'simulate': 'coupled vehicle-bridge simulation of a scenario',
    'model': 'contact-point state-space model of a scenario',
    'derive': "symbolic derivation of a vehicle's contact-point model",
    'observability': 'observability of the augmented discrete system',
    'estimate': 'estimate the contact-point acceleration of a scenario',
    'identify': 'identify the bridge frequencies from the estimated residual contact-point response',
    'compare': 'run several estimators on the same measurements and compare',
    'reproduce': "reproduce the paper's Figs. 4-6 and metrics",
    'study': 'run a parameter study (grid / random draws) or summarise one',
    'monitor': 'identify every recording of a manifest, chart each bridge, raise alarms',
}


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
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(_command_of(argv) or "")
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
        warnings.showwarning = show_warning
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
            print(f"{command}: error: {one_line(error)}", file=sys.stderr)
            return EXIT_USER_ERROR


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The argument parser of the ``vbitools`` command.

    Parameters
    ----------
    command : str, optional
        Build the full parser of this sub-command only (the others are listed
        with their help line): what :func:`main` does for the command it runs.
        Default: every sub-command in full.
    """
    parser = _ArgumentParser(
        prog="vbitools",
        description="Drive-by bridge monitoring: simulate vehicle-bridge interaction and "
        "estimate the contact-point acceleration from on-board sensors.",
    )
    parser.add_argument("--version", action="version", version=f"vbitools {__version__}")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, help in COMMANDS.items():
        if command is None or name == command:
            importlib.import_module(f"vbitools.cli.{name}").add_parser(commands, help)
        else:
            commands.add_parser(name, help=help)
    return parser


def _command_of(argv: Sequence[str]) -> str | None:
    """The sub-command named in ``argv`` (its first argument that is not an option), if any."""
    for argument in argv:
        if not argument.startswith("-"):
            return argument if argument in COMMANDS else None
    return None


class _ArgumentParser(argparse.ArgumentParser):
    """An argument parser whose mistakes are one line, ``vbitools CMD: error: ...``, and exit status 2.

    argparse prints the whole usage before the message; the usage stays one
    ``--help`` away (the sub-commands are built with this class too).
    """

    def error(self, message: str):
        self.exit(EXIT_USER_ERROR, f"{self.prog}: error: {' '.join(message.split())} (see {self.prog} --help)\n")


def show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """Warnings as one line on stderr, without the source location (users are not debugging)."""
    stream = sys.stderr if file is None else file
    try:
        end_progress_lines()
        stream.write(f"vbitools: warning: {one_line(message)}\n")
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
    """Whether ``error`` was raised by a statement of the command line itself (a ``print`` of a command)."""
    frames = traceback.extract_tb(error.__traceback__)
    return bool(frames) and Path(frames[-1].filename).resolve().parent == Path(__file__).resolve().parent
