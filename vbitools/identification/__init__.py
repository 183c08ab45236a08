"""Identification of the bridge frequencies from estimated contact responses.

The names are defined in :mod:`vbitools.identification.moving_observer` and re-exported here.
"""

from vbitools.identification.moving_observer import *  # noqa: F401, F403
from vbitools.identification.moving_observer import __all__  # noqa: F401
