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
monitor        many recordings of many bridges: baselines, control charts, alarms

Each sub-command is one module of this package (``vbitools.cli.road``, ...)
with ``add_parser(commands)`` and ``run(args)``; :mod:`vbitools.cli.main`
builds the parser and turns errors into one line and an exit status.
"""

from vbitools.cli.common import EXIT_INTERNAL_ERROR, EXIT_NOT_OBSERVABLE, EXIT_USER_ERROR, UsageError
from vbitools.cli.main import build_parser, main

__all__ = ["main", "build_parser", "UsageError", "EXIT_USER_ERROR", "EXIT_INTERNAL_ERROR", "EXIT_NOT_OBSERVABLE"]
