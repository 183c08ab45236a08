"""Every public function and method documents every parameter (numpydoc, as python-control does)."""

import importlib
import inspect
import re

import pytest

MODULES = ["vbitools.physics.bridge", "vbitools.physics.road", "vbitools.physics.vehicles", "vbitools.simulation.coupled", "vbitools.modelling.contact_point",
           "vbitools.modelling.symbolic", "vbitools.sensing.sensors", "vbitools.estimation", "vbitools.signals.analysis",
           "vbitools.plotting", "vbitools.identification.likelihood", "vbitools.pipeline.scenario", "vbitools.pipeline.estimate", "vbitools.pipeline.reproduce",
           "vbitools.sensing.recordings", "vbitools.errors", "vbitools._io",
           "vbitools.studies.study", "vbitools.executors", "vbitools.identification.moving_observer",
           "vbitools.monitoring.chart", "vbitools.studies.detectability"]


def _documented_names(doc: str) -> set[str]:
    """Names listed in the numpydoc Parameters (and Attributes) sections."""
    names = set()
    for section in re.finditer(r"\n\s*(Parameters|Attributes|Other Parameters)\n\s*-+\n(.*?)(?=\n\s*\w[\w ]*\n\s*-{3,}|\Z)",
                               doc, flags=re.S):
        for line in section.group(2).splitlines():
            match = re.match(r"\s*(\*{0,2}[A-Za-z_][\w, *]*?)\s*(:|$)", line)
            if match and not line.startswith(" " * 8):
                for name in match.group(1).split(","):
                    names.add(name.strip().lstrip("*"))
    return names


def _public_callables():
    for module_name in MODULES:
        module = importlib.import_module(module_name)
        for name in getattr(module, "__all__", []):
            obj = getattr(module, name)
            if inspect.isfunction(obj):
                yield f"{module_name}.{name}", obj, obj
            elif inspect.isclass(obj):
                # Dataclasses document their fields in the class docstring.
                yield f"{module_name}.{name}", obj, obj.__init__ if "__init__" in vars(obj) else None
                for attribute, member in vars(obj).items():
                    if inspect.isfunction(member) and not attribute.startswith("_"):
                        yield f"{module_name}.{name}.{attribute}", member, member


CASES = list(_public_callables())


@pytest.mark.parametrize("qualified, documented, signature_of", CASES, ids=[case[0] for case in CASES])
def test_public_parameters_are_documented(qualified, documented, signature_of):
    doc = inspect.getdoc(documented) or ""
    assert doc, f"{qualified} has no docstring"
    if signature_of is None:
        return
    parameters = [p for p in inspect.signature(signature_of).parameters.values()
                  if p.name not in ("self", "cls") and not p.name.startswith("_")
                  and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]
    if not parameters:
        return
    if inspect.isclass(documented) and signature_of is documented.__init__:
        doc = inspect.getdoc(documented) or ""
    missing = [p.name for p in parameters if p.name not in _documented_names("\n" + doc)]
    assert not missing, f"{qualified}: parameters not in its docstring: {missing}"
