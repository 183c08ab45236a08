"""Run the derivation scripts: each proves its identities and exits non-zero if one fails."""

import contextlib
import io
import runpy
import subprocess
import sys
import traceback
from pathlib import Path

import pytest

DERIVATIONS = Path(__file__).resolve().parents[1] / "derivations"


_OUTPUTS: dict[str, subprocess.CompletedProcess] = {}


def run(script: str) -> subprocess.CompletedProcess:
    """Run a derivation script once per test run (several tests read its output)."""
    if script not in _OUTPUTS:
        _OUTPUTS[script] = _run(DERIVATIONS / script)
    return _OUTPUTS[script]


def _run(path: Path) -> subprocess.CompletedProcess:
    """``python PATH`` with derivations/ importable, in this process (a new interpreter would spend more
    time importing SymPy and vbitools than the quick scripts take): the exit status is that of the
    script's ``sys.exit`` (1 for an exception, whose traceback goes to stderr), its output is captured,
    and each run gets a new ``_proofs`` module (the record of failed identities)."""
    stdout, stderr = io.StringIO(), io.StringIO()
    saved_path, saved_proofs = sys.path[:], sys.modules.pop("_proofs", None)
    sys.path.insert(0, str(DERIVATIONS))
    try:
        with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
            try:
                runpy.run_path(str(path), run_name="__main__")
                status = 0
            except SystemExit as exit:
                status = exit.code if isinstance(exit.code, int) else int(exit.code is not None)
            except Exception:
                traceback.print_exc()
                status = 1
    finally:
        sys.path[:] = saved_path
        sys.modules.pop("_proofs", None)
        if saved_proofs is not None:
            sys.modules["_proofs"] = saved_proofs
    return subprocess.CompletedProcess([sys.executable, str(path)], status, stdout.getvalue(), stderr.getvalue())


@pytest.mark.parametrize("script", [
    "sprung_mass.py", "quarter_car.py",
    # 8 s of exact proofs: slow. The default run keeps the two-axle model's checks that are fast:
    # symbolic = numeric matrices and transfer functions, and the eps-free limit
    # (tests/test_symbolic.py), and the script machinery through the other two scripts.
    pytest.param("two_axle.py", marks=pytest.mark.slow),
])
def test_derivation_script_proves_its_identities(script):
    result = run(script)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    assert "all identities proved" in result.stdout
    assert "FAILED" not in result.stdout
    assert "LaTeX:" in result.stdout            # expressions printed in plain text and LaTeX


def test_sprung_mass_script_proves_the_contact_mass_cancellation():
    output = run("sprung_mass.py").stdout
    assert "[PROVED] I_flex Lambda_flex = -k/m for every epsilon" in output
    assert "[PROVED] I_flex Z_flex = -c/m for every epsilon" in output


def test_a_failing_identity_gives_a_nonzero_exit_status(tmp_path):
    script = tmp_path / "bad.py"
    # Each reduction must report a non-zero difference: a polynomial, a rational function, and a
    # constant in radicals that differs from zero by 1e-30 (no floating-point test would see it).
    script.write_text("import sympy as sp\nfrom _proofs import finish, prove\n"
                      "x = sp.Symbol('x')\nprove('x = x + 1', sp.Integer(1))\n"
                      "prove('expand', (x + 1)**2 - x**2 - 2*x, how='expand')\n"
                      "prove('cancel', 1 / (x + 1) - 1 / x, how='cancel')\n"
                      "prove('radicals', sp.sqrt(2) * sp.sqrt(3) - sp.sqrt(6) + sp.Rational(1, 10**30), "
                      "how='algebraic')\n"
                      "prove('radicals hold', sp.sqrt(2) * sp.sqrt(3) - sp.sqrt(6), how='algebraic')\n"
                      "finish()\n")
    result = _run(script)
    assert result.returncode == 1, result.stdout[-3000:] + result.stderr[-3000:]
    for label in ("x = x + 1", "expand", "cancel", "radicals"):
        assert f"[FAILED] {label} (" in result.stdout
    assert "[PROVED] radicals hold (" in result.stdout


@pytest.mark.slow
def test_three_axle_script():
    result = run("three_axle.py")
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]


@pytest.mark.slow
def test_articulated_truck_script():
    # ~15 s; the default suite covers generic vehicles in tests/test_symbolic_generic.py.
    result = run("articulated_truck.py")
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    assert "all identities proved" in result.stdout
    assert "[PROVED] m_v = Hessian of the kinetic energy (trailer heave from the pin)" in result.stdout
