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
import pytest  # noqa: E402
from hypothesis import settings  # noqa: E402

settings.register_profile("vbitools", derandomize=True, deadline=None)
settings.load_profile("vbitools")


#: The longest test modules (measured with ``pytest --durations=0``), longest first. With the default
#: ``--dist=loadscope`` xdist hands whole modules to the workers in collection order (the scheduler below
#: keeps that order; xdist itself would put the modules with the most tests first); starting the long
#: ones first keeps both workers busy to the end instead of leaving one to finish a long module alone.
_LONG_MODULES = ("test_examples", "test_symbolic_generic", "test_studies", "test_mhe", "test_bridge_likelihood",
                 "test_compare", "test_cli", "test_identification", "test_estimator_family", "test_estimation",
                 "test_cli_errors", "test_missing_samples", "test_defaults", "test_monitor", "test_measured",
                 "test_simulation", "test_properties", "test_derivations")

#: Modules that run in one xdist work unit, one after the other in the same worker process, because
#: they share an in-process cache: the articulated-truck example and `vbitools derive` on its scenario
#: file derive the same symbolic model (``vbitools.modelling.symbolic`` keeps it, 2.6 s to derive).
_SHARED_SCOPES = {"test_symbolic_generic": "test_examples"}


def pytest_collection_modifyitems(items):
    rank = {name: index for index, name in enumerate(_LONG_MODULES)}
    items.sort(key=lambda item: rank.get(Path(str(item.fspath)).stem, len(rank)))   # stable: order kept inside


@pytest.hookimpl(optionalhook=True)   # an xdist hook: the suite also runs without xdist (-p no:xdist)
def pytest_xdist_make_scheduler(config, log):
    """``--dist=loadscope`` with the collection order above and the shared work units; other modes as xdist's."""
    if config.getvalue("dist") != "loadscope":
        return None
    try:   # xdist's scheduler classes are not a public API: without this one, xdist's own schedule runs
        from xdist.scheduler import LoadScopeScheduling
    except ImportError:
        return None

    class Scheduling(LoadScopeScheduling):
        def _split_scope(self, nodeid: str) -> str:
            path = nodeid.split("::", 1)[0]
            module = path.rsplit("/", 1)[-1].removesuffix(".py")
            if module in _SHARED_SCOPES:
                return path[:len(path) - len(module) - 3] + _SHARED_SCOPES[module] + ".py"
            return super()._split_scope(nodeid)

    config.option.loadscopereorder = False   # xdist >= 3.6 would otherwise order the units by test count
    return Scheduling(config, log)
