"""What the commands that work on a scenario or run estimators share: loading the scenario with its
``--set`` overrides, its state-space model, and the list of estimators in the help."""

from __future__ import annotations

import argparse
import shutil
import textwrap

from vbitools.estimation.registry import ESTIMATORS
from vbitools.modelling.contact_point import discrete_model
from vbitools.pipeline.scenario import load_scenario


def estimator_list() -> str:
    """The registered estimators, one per line with the registry's summary (the epilog of a command's help)."""

    width = max(60, shutil.get_terminal_size().columns - 2)
    indent = 2 + max(len(name) for name in ESTIMATORS) + 2
    lines = ["estimators (their settings: docs/scenarios.md):"]
    for name, estimator in ESTIMATORS.items():
        lines.extend(textwrap.wrap(estimator.summary, width, initial_indent=f"  {name:<{indent - 4}}  ",
                                   subsequent_indent=" " * indent))
    return "\n".join(lines)


def load_scenario_args(args, **options):
    """The scenario of ``args`` with its ``--set`` overrides; ``options`` go to ``load_scenario``
    (``estimator=`` for ``--estimator``, ``compared=`` for ``compare --estimators``)."""

    return load_scenario(args.scenario, args.overrides, **options)


def scenario_state_space(scenario):
    sensors, model = scenario["sensors"], scenario["model"]
    built, discrete = discrete_model(scenario.vehicle_model(), scenario["run"]["time_step"],
                                     accelerations=sensors.get("accelerations", ()),
                                     elongations=sensors.get("elongations", ()), contact_mass=model["contact_mass"],
                                     discretization=model["discretization"])
    return built.continuous, discrete


def estimator_help() -> dict:
    """The help layout and epilog (the registered estimators) of a command that runs estimators."""
    return dict(formatter_class=argparse.RawDescriptionHelpFormatter, epilog=estimator_list())
