"""The package's layer order (docs/developer/architecture.md), checked on the source.

Each module belongs to one layer; a module may import from its own layer and
the layers below it, never from a layer above.  Inside a layer the import
graph has no cycle.  Modules import at their top, except the optional heavy
dependencies named in :data:`vbitools._optional.HEAVY` (imported where they
are needed, so that ``import vbitools`` stays light).  The former flat module
paths (:data:`vbitools._moved.MOVED_MODULES`) are aliases for users; the
package itself never imports them.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from vbitools._moved import MOVED_MODULES
from vbitools._optional import HEAVY, is_heavy

ROOT = Path(__file__).resolve().parent.parent / "vbitools"

#: Layers from the bottom up; a module is in the layer of its longest matching prefix.
LAYERS = (
    ("base", ("vbitools", "vbitools._version", "vbitools.errors", "vbitools._validation", "vbitools._io",
              "vbitools.progress", "vbitools.executors", "vbitools._moved", "vbitools._optional",
              "vbitools.scenarios")),
    ("physics", ("vbitools.physics",)),
    ("simulation", ("vbitools.simulation",)),
    ("modelling", ("vbitools.modelling",)),
    ("signals", ("vbitools.signals",)),
    ("estimation", ("vbitools.estimation",)),
    ("sensing", ("vbitools.sensing",)),
    ("identification", ("vbitools.identification",)),
    ("plotting", ("vbitools.plotting",)),
    ("pipeline", ("vbitools.pipeline",)),
    ("monitoring", ("vbitools.monitoring",)),
    ("studies", ("vbitools.studies",)),
    ("cli", ("vbitools.cli",)),
)
RANK = {name: rank for rank, (name, _) in enumerate(LAYERS)}


def layer_of(module: str) -> str:
    best, length = None, -1
    for name, prefixes in LAYERS:
        for prefix in prefixes:
            if (module == prefix or module.startswith(prefix + ".")) and len(prefix) > length:
                best, length = name, len(prefix)
    if best is None:
        raise AssertionError(f"{module} is in no layer: add it to LAYERS and docs/developer/architecture.md")
    return best


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def package_modules() -> dict[str, Path]:
    modules = {module_name(p): p for p in sorted(ROOT.rglob("*.py"))}
    return {name: path for name, path in modules.items() if name not in MOVED_MODULES}


def imports(path: Path):
    """(imported module, line, at module top) of every vbitools or heavy import in the file."""
    tree = ast.parse(path.read_text(), filename=str(path))
    top = {id(node) for node in tree.body}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
            if node.module == "vbitools":
                names = [f"vbitools.{alias.name}" for alias in node.names]
        else:
            continue
        for name in names:
            yield name, node.lineno, id(node) in top or _in_guard(tree, node)


def _in_guard(tree, node) -> bool:
    # `if TYPE_CHECKING:` and `try: ... except ImportError` blocks at module top count as the top.
    for statement in tree.body:
        if isinstance(statement, (ast.If, ast.Try)) and any(n is node for n in ast.walk(statement)):
            return True
    return False


def _internal(name: str, modules) -> str | None:
    """The package module an imported name refers to (a submodule or the package), or None."""
    while name:
        if name in modules or name in MOVED_MODULES:
            return name
        name = name.rpartition(".")[0]
    return None


@pytest.fixture(scope="module")
def graph():
    modules = package_modules()
    edges = {}
    for name, path in modules.items():
        edges[name] = [(target, line, at_top, raw) for raw, line, at_top in imports(path)
                       for target in [_internal(raw, modules)] if target or is_heavy(raw)]
    return modules, edges


def test_every_module_is_in_a_layer(graph):
    modules, _ = graph
    for name in modules:
        layer_of(name)


def test_no_import_against_the_layer_order(graph):
    modules, edges = graph
    wrong = [f"{name}:{line} imports {target} ({layer_of(name)} -> {layer_of(target)})"
             for name, targets in edges.items() for target, line, _, _ in targets
             if target and target != "vbitools" and RANK[layer_of(target)] > RANK[layer_of(name)]]
    assert not wrong, "imports against the layer order:\n" + "\n".join(wrong)


def test_the_package_never_imports_a_former_path(graph):
    _, edges = graph
    old = [f"{name}:{line} imports {target}" for name, targets in edges.items()
           for target, line, _, _ in targets if target in MOVED_MODULES]
    assert not old, "use the current module paths:\n" + "\n".join(old)


def test_no_import_cycle(graph):
    modules, edges = graph
    children = {name: {t for t, _, _, _ in targets if t in modules and t != name} for name, targets in edges.items()}
    # A package's __init__ importing its own submodules is how re-exports work: not a cycle.
    for name in children:
        children[name] = {t for t in children[name] if not t.startswith(name + ".")}
    state, cycles = {}, []

    def visit(node, stack):
        state[node] = "open"
        stack.append(node)
        for child in sorted(children.get(node, ())):
            if state.get(child) == "open":
                cycles.append(" -> ".join(stack[stack.index(child):] + [child]))
            elif child not in state:
                visit(child, stack)
        stack.pop()
        state[node] = "done"

    for node in sorted(children):
        if node not in state:
            visit(node, [])
    assert not cycles, "import cycles:\n" + "\n".join(cycles)


def test_imports_are_at_module_top_except_the_heavy_optional_ones(graph):
    _, edges = graph
    inside = [f"{name}:{line} imports {raw} inside a function" for name, targets in edges.items()
              for target, line, at_top, raw in targets if not at_top and not is_heavy(raw)]
    assert not inside, ("import at the module top (only the heavy dependencies of vbitools._optional.HEAVY "
                        "are imported where used):\n" + "\n".join(inside))


def test_the_layer_check_finds_an_upward_import(tmp_path):
    # The check itself: a physics module importing the pipeline is reported.
    path = tmp_path / "m.py"
    path.write_text("from vbitools.pipeline.scenario import load_scenario\n")
    (target, line, at_top), = [(t, ln, top) for t, ln, top in imports(path)]
    assert (target, line, at_top) == ("vbitools.pipeline.scenario", 1, True)
    assert RANK[layer_of("vbitools.pipeline.scenario")] > RANK[layer_of("vbitools.physics.bridge")]


@pytest.mark.parametrize("old", sorted(MOVED_MODULES))
def test_a_former_path_warns_and_gives_the_module_itself(old):
    import importlib
    import sys
    import warnings

    sys.modules.pop(old, None)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        module = importlib.import_module(old)
    assert module is importlib.import_module(MOVED_MODULES[old])
    assert any(issubclass(w.category, DeprecationWarning) and MOVED_MODULES[old] in str(w.message) for w in caught)
