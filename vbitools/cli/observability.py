"""``vbitools observability``: the observability of the augmented discrete system."""

from __future__ import annotations

import json
import textwrap

from vbitools.cli.common import EXIT_NOT_OBSERVABLE, progress_listener, scenario_arguments, text_width
from vbitools.cli.progress_bar import ProgressBar
from vbitools.cli.scenarios import load_scenario_args, scenario_state_space
from vbitools.modelling.contact_point import minimal_observable_sensor_sets, observability


def add_parser(commands, help: str) -> None:
    """Add ``vbitools observability`` to the sub-command parsers ``commands``, with the one-line ``help``."""
    observability = commands.add_parser("observability", help=help)
    scenario_arguments(observability)
    observability.add_argument("--json", action="store_true", help="print the report as JSON only")
    observability.add_argument("--survey", action="store_true",
                               help="also list the minimal observable sets of the vehicle's accelerometers "
                                    "(one per DOF) and elongation sensors (one per suspension)")
    observability.set_defaults(handler=run)


def run(args) -> int:

    scenario = load_scenario_args(args)
    _, discrete = scenario_state_space(scenario)
    report = observability(discrete)
    survey = None
    if args.survey:
        with ProgressBar(f"observability survey {scenario.name}") as bar, progress_listener(bar):
            survey = minimal_observable_sensor_sets(scenario.vehicle_model(), scenario["run"]["time_step"],
                                                    contact_mass=scenario["model"]["contact_mass"],
                                                    method=scenario["model"]["discretization"])
    if args.json:
        document = report.to_dict()
        if survey is not None:
            document["survey"] = survey.to_dict()
        print(json.dumps(document))
    else:
        print(textwrap.fill(f"{scenario.name}: {report.verdict}", width=text_width(), subsequent_indent="    "))
        print(f"rank {report.rank} of {report.n_states}, PBH rank at z=1 {report.pbh_rank_at_1}, "
              f"condition number {report.condition_number:.3g}")
        if survey is not None:
            _print_survey(survey)
    return 0 if report.observable else EXIT_NOT_OBSERVABLE


def _print_survey(survey) -> None:
    width = text_width()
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
