"""Parameter studies: many simulate–estimate–identify runs on local processes or a Dask cluster.

The names are defined in :mod:`vbitools.studies.study` and re-exported here.
"""

from vbitools.studies.study import *  # noqa: F401, F403
from vbitools.studies.study import __all__  # noqa: F401
