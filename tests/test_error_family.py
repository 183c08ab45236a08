"""The error family: every user mistake is a ``VbitoolsError``, and the command decides by the type alone.

The source scan fails on a bare ``raise ValueError(...)`` / ``raise TypeError(...)``
anywhere in the package outside a short list of internal invariants; the CLI
checks run ``vbitools.cli.main`` in-process: a family member raised deep inside
is one line and exit status 2, a plain ``ValueError`` a traceback and status 1.
"""

import ast
import importlib
import inspect
import pkgutil
from pathlib import Path

import pytest

import vbitools
import vbitools.errors
import vbitools.cli.road
from vbitools.cli import EXIT_INTERNAL_ERROR, EXIT_USER_ERROR, UsageError, main
from vbitools.errors import ParameterError, VbitoolsError
from vbitools.physics.road import road_from_spec

PACKAGE = Path(vbitools.__file__).resolve().parent

#: Bare ``raise ValueError/TypeError`` that are not user mistakes: (module path, enclosing function) -> reason.
INTERNAL_INVARIANTS = {
    ("_io.py", "json_safe"): "the `default` hook of json.dumps, whose protocol is TypeError for an unknown type",
    ("estimation/registry.py", "estimate"): "an estimator function that returns no EstimationResult: a bug of "
                                            "that estimator's code, not of its user",
}


def _bare_raises(root=PACKAGE):
    """(module path, enclosing function, line, exception name) of every bare ValueError/TypeError raise."""
    if root == PACKAGE and _PACKAGE_RAISES:
        return _PACKAGE_RAISES
    found = []
    for path in sorted(root.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        stack = []

        def visit(node):
            named = isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
            if named:
                stack.append(node.name)
            if isinstance(node, ast.Raise) and node.exc is not None:
                target = node.exc.func if isinstance(node.exc, ast.Call) else node.exc
                if isinstance(target, ast.Name) and target.id in ("ValueError", "TypeError"):
                    found.append((path.relative_to(root).as_posix(), stack[-1] if stack else "<module>",
                                  node.lineno, target.id))
            for child in ast.iter_child_nodes(node):
                visit(child)
            if named:
                stack.pop()

        visit(tree)
    if root == PACKAGE:
        _PACKAGE_RAISES.extend(found)
    return found


_PACKAGE_RAISES: list = []   # the package's scan, made once


def test_no_bare_value_or_type_error_outside_the_internal_invariants():
    offenders = [f"vbitools/{path}:{line} ({function}): raise {name}"
                 for path, function, line, name in _bare_raises() if (path, function) not in INTERNAL_INVARIANTS]
    assert not offenders, ("a user mistake must raise a member of vbitools.errors.VbitoolsError's family "
                           "(an internal invariant: RuntimeError, or an entry with its reason above):\n"
                           + "\n".join(offenders))


def test_the_internal_invariant_list_has_no_stale_entries():
    present = {(path, function) for path, function, _, _ in _bare_raises()}
    assert set(INTERNAL_INVARIANTS) <= present, sorted(set(INTERNAL_INVARIANTS) - present)


def test_the_scan_finds_bare_raises_and_only_those(tmp_path):
    # The scanner on a small tree: bare raises with and without a call, in a method, a function and at module
    # level, are found with their function; a family member, a re-raise and RuntimeError are not.
    (tmp_path / "sub").mkdir()
    (tmp_path / "a.py").write_text("class C:\n    def m(self, x):\n        if x:\n"
                                   "            raise ValueError(f'bad {x}')\n"
                                   "        raise ParameterError('fine')\n"
                                   "def f():\n    try:\n        pass\n    except ValueError:\n        raise\n"
                                   "    raise RuntimeError('invariant')\n")
    (tmp_path / "sub" / "b.py").write_text("import sys\nif sys:\n    raise TypeError\n")
    assert sorted(_bare_raises(tmp_path)) == [("a.py", "m", 4, "ValueError"), ("sub/b.py", "<module>", 3, "TypeError")]


def _exception_classes():
    """Every exception class defined in a vbitools module (imported as the package imports them)."""
    classes = {}
    for info in pkgutil.walk_packages(vbitools.__path__, "vbitools."):
        try:
            module = importlib.import_module(info.name)
        except ImportError:          # an optional heavy dependency (matplotlib, casadi) is missing
            continue
        for _, value in inspect.getmembers(module, inspect.isclass):
            if issubclass(value, BaseException) and value.__module__.startswith("vbitools"):
                classes[f"{value.__module__}.{value.__qualname__}"] = value
    return classes


def test_every_value_error_subclass_of_the_package_is_in_the_family():
    classes = _exception_classes()
    assert {"vbitools.studies.study.StudyError", "vbitools.cli.common.UsageError"} <= set(classes)
    outside = [name for name, cls in classes.items() if issubclass(cls, ValueError)
               and not issubclass(cls, VbitoolsError)]
    assert not outside, outside


def test_family_members_are_value_errors_so_existing_handlers_keep_working():
    for name in vbitools.errors.__all__:
        cls = getattr(vbitools.errors, name)
        assert issubclass(cls, VbitoolsError) and issubclass(cls, ValueError), name
    with pytest.raises(ValueError, match="road_class must be one of"):
        road_from_spec({"profile": "iso8608", "class": "Z", "seed": 1})


def _run_road(tmp_path, capsys):
    status = main(["road", "--profile", "smooth", "--length", "10", "--dx", "0.5", "--out", str(tmp_path / "r.npz")])
    return status, capsys.readouterr().err


def _family():
    from vbitools.estimation.mhe import MHESolverError
    from vbitools.studies.study import StudyError

    return [getattr(vbitools.errors, name) for name in vbitools.errors.__all__] + [StudyError, UsageError,
                                                                                   MHESolverError]


@pytest.mark.parametrize("cls", _family(), ids=lambda cls: cls.__name__)
def test_a_family_member_raised_deep_inside_is_one_line_and_status_2(cls, tmp_path, capsys, monkeypatch):
    def deep(profile, dx):
        raise cls("road.dx: the message names the field, 0.5 m\nand a second line that is not shown")

    monkeypatch.setattr(vbitools.cli.road, "warn_if_undersampled", deep)   # called by `vbitools road`
    status, err = _run_road(tmp_path, capsys)
    assert status == EXIT_USER_ERROR
    assert err == "vbitools road: error: road.dx: the message names the field, 0.5 m\n"
    assert not (tmp_path / "r.npz").exists()


def test_a_real_user_mistake_deep_inside_is_a_parameter_error_and_status_2(tmp_path, capsys):
    with pytest.raises(ParameterError, match="road_class"):
        road_from_spec({"profile": "iso8608", "class": "Z", "seed": 1})
    status = main(["road", "--class", "Z", "--out", str(tmp_path / "r.npz")])
    err = capsys.readouterr().err
    assert status == EXIT_USER_ERROR
    assert err.splitlines() == ["vbitools road: error: road_class must be one of A, B, C, D, E, F, G, H "
                                "(ISO 8608); got 'Z'"]


@pytest.mark.parametrize("raiser", ["python", "builtin"])
def test_a_plain_value_error_is_a_bug_traceback_and_status_1(raiser, tmp_path, capsys, monkeypatch):
    if raiser == "python":
        def deep(profile, dx):
            raise ValueError("a plain ValueError: an internal check")
    else:
        # A C function that raises ValueError: the innermost Python frame of the traceback is vbitools' own
        # (the command's), the case a rule by the raising frame would take for a user mistake.
        deep = "{1:q}".format          # float.__format__ with the unknown code 'q' raises ValueError
    monkeypatch.setattr(vbitools.cli.road, "warn_if_undersampled", deep)
    status, err = _run_road(tmp_path, capsys)
    assert status == EXIT_INTERNAL_ERROR
    assert "Traceback (most recent call last)" in err and "ValueError" in err
    assert err.rstrip().splitlines()[-1].startswith("vbitools road: internal error (a bug in vbitools")


@pytest.mark.parametrize("exception", [TypeError("bad operand"), RuntimeError("invariant"), KeyError("key")],
                         ids=lambda error: type(error).__name__)
def test_other_exceptions_are_bugs(exception, tmp_path, capsys, monkeypatch):
    def deep(profile, dx):
        raise exception

    monkeypatch.setattr(vbitools.cli.road, "warn_if_undersampled", deep)
    status, err = _run_road(tmp_path, capsys)
    assert status == EXIT_INTERNAL_ERROR and "Traceback" in err


def test_a_file_error_is_a_user_mistake(tmp_path, capsys, monkeypatch):
    def deep(profile, dx):
        raise FileNotFoundError(2, "No such file or directory", str(tmp_path / "road.csv"))

    monkeypatch.setattr(vbitools.cli.road, "warn_if_undersampled", deep)
    status, err = _run_road(tmp_path, capsys)
    assert status == EXIT_USER_ERROR
    assert err == f"vbitools road: error: No such file or directory: {str(tmp_path / 'road.csv')!r}\n"
