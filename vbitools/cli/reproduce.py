"""``vbitools reproduce``: the paper's Figs. 4-6 with their metrics."""

from __future__ import annotations

import os
from pathlib import Path

from vbitools._io import check_output_path
from vbitools.cli.common import UsageError
from vbitools.pipeline.reproduce import reproduce


def add_parser(commands, help: str) -> None:
    """Add ``vbitools reproduce`` to the sub-command parsers ``commands``, with the one-line ``help``."""
    reproduce = commands.add_parser("reproduce", help=help)
    reproduce.add_argument("--out", default="vbitools-reproduce", help="output folder (default vbitools-reproduce)")
    reproduce.set_defaults(handler=run)


def run(args) -> int:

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


#: Files `vbitools reproduce` writes into its --out folder.
_REPRODUCE_OUTPUTS = ("fig4_sprung_mass.png", "fig5_two_axle.png", "fig6_residual.png", "metrics.json")
