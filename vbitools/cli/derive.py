"""``vbitools derive``: the symbolic derivation of a vehicle's contact-point model."""

from __future__ import annotations

import json
import textwrap
import time
import tomllib
from pathlib import Path

from vbitools._optional import require
from vbitools.cli.common import UsageError, print_models, text_width
from vbitools.modelling.contact_point import discretize, state_space_to_json
from vbitools.physics.vehicles.description import vehicle_description_from_mapping
from vbitools.pipeline.scenario import BUILTIN_SCENARIOS, load_scenario, parse_override


def add_parser(commands, help: str) -> None:
    """Add ``vbitools derive`` to the sub-command parsers ``commands``, with the one-line ``help``."""
    derive = commands.add_parser("derive", help=help)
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
    derive.set_defaults(handler=run)


def run(args) -> int:
    symbolic = require("vbitools.modelling.symbolic")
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
    start = time.perf_counter()
    derived = symbolic.derive_contact_point_model(target["key"], accelerations=accelerations, elongations=elongations)
    elapsed = time.perf_counter() - start
    if args.substitute is None:
        if args.json:
            print(json.dumps(derived.to_json()))
        else:
            print(_wrap_latex(derived.latex(), text_width()) if args.latex else derived.pretty(width=text_width()))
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
    print_models(continuous, discrete, model_settings["discretization"], time_step)
    return 0


def _wrap_latex(text: str, width: int) -> str:
    """LaTeX lines longer than ``width`` broken where TeX reads a newline as a space.

    A matrix breaks after each row separator ``\\\\`` and, where a row is still too
    long, after column separators ``&``; a ``%`` comment continues as a new comment
    line.  Nothing else is changed, so the result typesets as before.
    """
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


def _derive_target(name: str, overrides) -> dict:
    """What `vbitools derive` works on: a preset name, or the [vehicle] and [sensors] of a TOML file."""
    symbolic = require("vbitools.modelling.symbolic")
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
