"""``vbitools road``: sample a road profile (ISO 8608 class, sine or smooth) to a file."""

from __future__ import annotations


import numpy as np

from vbitools._io import save_arrays
from vbitools._validation import check_positive
from vbitools.cli.common import UsageError, check_array_out
from vbitools.physics.road import road_from_spec, warn_if_undersampled


def add_parser(commands, help: str) -> None:
    """Add ``vbitools road`` to the sub-command parsers ``commands``, with the one-line ``help``."""
    road = commands.add_parser("road", help=help)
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
    road.set_defaults(handler=run)


def run(args) -> int:

    check_array_out(args)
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
