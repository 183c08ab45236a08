"""Identification of the bridge frequencies from estimated contact responses.

The names are defined in :mod:`vbitools.identification.moving_observer` and re-exported here.
"""

from vbitools.identification.moving_observer import *  # noqa: F401, F403
from vbitools.identification.moving_observer import __all__  # noqa: F401
from vbitools._moved import moved_name


def __getattr__(name: str):
    # identify_scenario, identify_recording(s) and check_recording moved to vbitools.pipeline.identify
    return moved_name(__name__, name)
