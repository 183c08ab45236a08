"""Simulation of a vehicle crossing a bridge (coupled vehicle–bridge integration).

The names are defined in :mod:`vbitools.simulation.coupled` and re-exported here.
"""

from vbitools.simulation.coupled import *  # noqa: F401, F403
from vbitools.simulation.coupled import __all__  # noqa: F401
