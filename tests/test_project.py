"""Project-level promises: README's commands, CI script, import hygiene, CLI basics."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _readme_commands():
    text = (ROOT / "README.md").read_text()
    return re.findall(r"```bash\n(.+?)\n```", text, flags=re.S)


def test_readme_opens_with_the_two_setup_commands():
    # README opens with the main-job command and the test command.
    first, second = _readme_commands()[:2]
    assert first.strip() == "pip install -e . && vbitools reproduce"
    assert second.strip() == 'pip install -e ".[test]" && pytest'


def test_ci_runs_readme_test_command_verbatim():
    test_command = _readme_commands()[1].strip()
    ci_lines = [line.strip() for line in (ROOT / ".ci/run").read_text().splitlines()]
    assert test_command in ci_lines


#: Modules that must not load the heavy optional packages when imported (matplotlib is imported inside
#: the plotting functions, casadi inside the MHE's solver).
_LIGHT_MODULES = ("vbitools", "vbitools.physics.bridge", "vbitools.physics.road", "vbitools.physics.vehicles",
                  "vbitools.pipeline.scenario", "vbitools.sensing.sensors", "vbitools.cli",
                  "vbitools.estimation", "vbitools.signals.analysis", "vbitools.plotting")


@pytest.fixture(scope="module")
def fresh_interpreter():
    """One new interpreter (this one has loaded everything): what importing the light modules loads,
    then the number of top-level names that resolve and what resolving them all has loaded."""
    code = ("import importlib, sys; heavy = lambda: sorted(m for m in ('casadi', 'matplotlib') if m in sys.modules); "
            f"[importlib.import_module(m) for m in {_LIGHT_MODULES!r}]; print(heavy()); "
            "import vbitools; names = [n for n in vbitools.__all__ if n != '__version__']; "
            "loaded = [getattr(vbitools, n) for n in names]; print(len(loaded), heavy())")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    return out.splitlines()


def test_import_does_not_load_casadi_or_matplotlib(fresh_interpreter):
    assert fresh_interpreter[0].strip() == "[]"


def test_version():
    import vbitools

    assert re.fullmatch(r"\d+\.\d+\.\d+.*", vbitools.__version__)


def test_top_level_names_resolve_lazily(fresh_interpreter):
    # Resolved after the light modules were imported: what loads casadi or matplotlib would show here.
    out = fresh_interpreter[1]
    import vbitools

    assert out.split()[0] == str(len(vbitools.__all__) - 1)
    assert out.strip().endswith("[]")
    with pytest.raises(AttributeError, match="no_such_name"):
        vbitools.no_such_name  # noqa: B018


def test_the_project_refers_to_nothing_outside_its_repository():
    # Code, tests, docs and examples cite files of the repository or public works by their title:
    # no planning documents, issue numbers or folders beside the checkout.
    root = Path(__file__).resolve().parents[1]
    # (The names are split so that this file does not itself hold them.)
    banned = re.compile(r"ARCHI" r"TECTURE\.md|STY" r"LE\.md|DEVEL" r"OPERS(?!\w)|(?i:project br" r"ief|"
                        r"\biss" r"ues? \d+|\(iss" r"ue\b)|\.\./sha" r"red|/wo" r"rk/")
    files = [path for folder in ("vbitools", "tests", "docs", "examples", "benchmarks", "derivations")
             for path in (root / folder).rglob("*") if path.suffix in (".py", ".md", ".toml")
             and "_build" not in path.parts]
    files += [root / "README.md", root / "pyproject.toml"]
    found = [f"{path.relative_to(root)}:{number}" for path in files
             for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1)
             if banned.search(line)]
    assert found == []
