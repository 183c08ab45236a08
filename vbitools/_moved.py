"""Old import paths of modules that moved into the layered subpackages.

Each former top-level module (``vbitools.bridge``, ``vbitools.workflow``, ...)
is now a small file that calls :func:`alias_module`: importing the old path
warns once with a :class:`DeprecationWarning` and gives the module at its new
path itself (the same object, so attributes set on one are seen on the
other).  The old paths are kept for one release.
"""

from __future__ import annotations

import importlib
import sys
import warnings

#: Former module path -> its current path.
MOVED_MODULES = {
    "vbitools.bridge": "vbitools.physics.bridge",
    "vbitools.road": "vbitools.physics.road",
    "vbitools.vehicles": "vbitools.physics.vehicles",
    "vbitools.vehicle_description": "vbitools.physics.vehicles.description",
    "vbitools.model": "vbitools.modelling.contact_point",
    "vbitools.symbolic": "vbitools.modelling.symbolic",
    "vbitools.sensors": "vbitools.sensing.sensors",
    "vbitools.measured": "vbitools.sensing.recordings",
    "vbitools.analysis": "vbitools.signals.analysis",
    "vbitools.scenario": "vbitools.pipeline.scenario",
    "vbitools.workflow": "vbitools.pipeline.estimate",
    "vbitools.preflight": "vbitools.pipeline.preflight",
    "vbitools.comparison": "vbitools.pipeline.compare",
    "vbitools.reproduce": "vbitools.pipeline.reproduce",
}


#: Former location of a name -> its current module (names that moved between modules).
MOVED_NAMES = {
    ("vbitools.identification", "identify_scenario"): "vbitools.pipeline.identify",
    ("vbitools.identification", "identify_recording"): "vbitools.pipeline.identify",
    ("vbitools.identification", "identify_recordings"): "vbitools.pipeline.identify",
    ("vbitools.identification", "check_recording"): "vbitools.pipeline.identify",
}


def moved_name(module: str, name: str):
    """The object ``name`` that used to be in ``module`` (a module ``__getattr__``), with a warning.

    Raises ``AttributeError`` for a name that did not move, as a module attribute lookup does.
    """
    new = MOVED_NAMES.get((module, name))
    if new is None:
        raise AttributeError(f"module {module!r} has no attribute {name!r}")
    warnings.warn(f"{module}.{name} moved to {new}.{name}; the old path will be removed in the next release",
                  DeprecationWarning, stacklevel=3)
    return getattr(importlib.import_module(new), name)


def alias_module(old: str) -> None:
    """Make the former module path ``old`` name its module's current path."""
    new = MOVED_MODULES[old]
    warnings.warn(f"{old} moved to {new}; the old path will be removed in the next release",
                  DeprecationWarning, stacklevel=3)
    sys.modules[old] = importlib.import_module(new)
