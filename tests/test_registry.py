"""The estimator registry: modules found without a list, listing order, and ``estimate()`` naming the result."""

import pkgutil
import sys
from pathlib import Path

import numpy as np
import pytest

import vbitools.estimation as estimation
from vbitools.estimation import EstimationResult, estimate, estimator_names, get_estimator, register_estimator
from vbitools.estimation import registry


@pytest.fixture
def restored_registry():
    """Registrations made by a test are undone after it (the registry is global)."""
    saved = dict(registry._REGISTRY)
    yield
    registry._REGISTRY.clear()
    registry._REGISTRY.update(saved)


def _result(n_time: int, method: str) -> EstimationResult:
    zeros = np.zeros((n_time, 1))
    return EstimationResult(time=np.arange(n_time), input_estimate=zeros, input_std=zeros, states=zeros,
                            state_std=zeros, innovations=zeros, log_likelihood=0.0, input_names=("u",),
                            state_names=("x",), output_names=("y",), method=method, state_variance=[[0.0]],
                            input_variance=[[0.0]], measurement_variance=[[1.0]])


def test_every_public_module_of_the_package_is_imported():
    package = Path(estimation.__file__).parent
    public = {f"vbitools.estimation.{info.name}" for info in pkgutil.iter_modules([str(package)])
              if not info.name.startswith("_")}
    assert "vbitools.estimation.mhe" in public          # guards the listing above
    assert public - set(sys.modules) == set()


def test_the_registering_modules_are_those_that_call_register_estimator():
    # Independent of the import machinery: the source text says which modules register.
    package = Path(estimation.__file__).parent
    calling = {f"vbitools.estimation.{path.stem}" for path in package.glob("*.py")
               if path.stem != "registry" and "@register_estimator(" in path.read_text()}
    registered = {get_estimator(name).function.__module__ for name in estimator_names()}
    assert registered == calling


def test_the_listing_follows_the_order_field_not_the_import_order():
    orders = [get_estimator(name).order for name in estimator_names()]
    assert orders == sorted(orders)
    assert len(set(orders)) == len(orders)              # the built-ins do not rely on ties
    # the order the command line and `compare` have always shown
    assert estimator_names()[:4] == ("akf", "akf-steady", "aks", "mhe")


def test_a_new_estimator_is_listed_by_its_order(restored_registry):
    def function(system, measurements, *, time=None, crossing=None):
        return _result(np.shape(measurements)[0], "anything")

    register_estimator("test-first", summary="first", settings={}, order=0)(function)
    register_estimator("test-last", summary="last", settings={})(function)
    register_estimator("test-tie", summary="ties with akf", settings={}, order=get_estimator("akf").order)(function)
    names = estimator_names()
    assert names[0] == "test-first" and names[-1] == "test-last"
    assert names[names.index("akf") + 1] == "test-tie"   # equal order: registration order
    with pytest.raises(ValueError, match="order must be an integer"):
        register_estimator("test-bad", summary="bad", settings={}, order=1.5)(function)


def test_estimate_names_the_result_with_the_registered_name(restored_registry):
    def function(system, measurements, *, time=None, crossing=None):
        return _result(np.shape(measurements)[0], "what-the-function-said")

    register_estimator("test-echo", summary="returns a fixed result", settings={})(function)
    system = (np.array([[0.5]]), np.array([[1.0]]), np.array([[1.0]]), np.array([[0.0]]))
    measurements = np.zeros((20, 1))
    assert function(system, measurements).method == "what-the-function-said"
    assert estimate(system, measurements, method="test-echo").method == "test-echo"
