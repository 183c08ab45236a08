"""``vbitools model``: the contact-point state-space model of a scenario."""

from __future__ import annotations

import json

from vbitools.cli.common import print_models, scenario_arguments
from vbitools.cli.scenarios import load_scenario_args, scenario_state_space
from vbitools.modelling.contact_point import state_space_to_json


def add_parser(commands, help: str) -> None:
    """Add ``vbitools model`` to the sub-command parsers ``commands``, with the one-line ``help``."""
    model = commands.add_parser("model", help=help)
    scenario_arguments(model)
    model.add_argument("--json", action="store_true", help="print the model as JSON only")
    model.set_defaults(handler=run)


def run(args) -> int:

    scenario = load_scenario_args(args)
    continuous, discrete = scenario_state_space(scenario)
    document = state_space_to_json(continuous, discrete)
    if args.json:
        print(json.dumps(document))
    else:
        print(f"{scenario.name}: contact-point model, {len(document['states'])} states, "
              f"{len(document['inputs'])} inputs, {len(document['outputs'])} outputs")
        method, dt = scenario["model"]["discretization"], document["discrete"]["dt"]
        print_models(continuous, discrete, method, dt)
    return 0
