"""Test-suite configuration.

The models here are small (tens of states), where multi-threaded BLAS only
adds overhead and, on a shared 2-core machine, contention. One thread per
process keeps the suite's run time predictable. Set before numpy loads.
"""

import os
from pathlib import Path

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

# Scripts the tests start in a subprocess (derivations, examples, the CLI) import
# the vbitools of this checkout, also when it is run without `pip install -e .`
# or next to another installed copy.
_ROOT = str(Path(__file__).resolve().parents[1])
os.environ["PYTHONPATH"] = os.pathsep.join(
    p for p in (_ROOT, os.environ.get("PYTHONPATH", "")) if p)

# Property-based tests draw their examples deterministically, so every run of the
# suite sees the same cases (the project's "seed every random generator" rule).
from hypothesis import settings  # noqa: E402

settings.register_profile("vbitools", derandomize=True, deadline=None)
settings.load_profile("vbitools")


#: The longest test modules (measured with ``pytest --durations=0``), longest first. With the default
#: ``--dist=loadscope`` xdist hands whole modules to the workers in collection order; starting the long
#: ones first keeps both workers busy to the end instead of leaving one to finish a long module alone.
_LONG_MODULES = ("test_cli", "test_examples", "test_studies", "test_derivations", "test_mhe",
                 "test_symbolic_generic", "test_cli_errors", "test_compare", "test_bridge_likelihood",
                 "test_identification", "test_estimator_family", "test_monitor", "test_robustness",
                 "test_identify_cli", "test_estimation", "test_defaults")


def pytest_collection_modifyitems(items):
    rank = {name: index for index, name in enumerate(_LONG_MODULES)}
    items.sort(key=lambda item: rank.get(Path(str(item.fspath)).stem, len(rank)))   # stable: order kept inside
