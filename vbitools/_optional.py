"""The heavy dependencies that vbitools imports only where they are used.

``import vbitools`` and the commands that do not need them stay fast: CasADi
(the moving-horizon estimator's solvers), Dask (the distributed executor, an
optional extra), SymPy (the symbolic derivation) and Matplotlib (figures) are
imported inside the functions that use them, through :func:`require`.  Every
other import sits at its module's top (a test checks both).
"""

from __future__ import annotations

import importlib
from types import ModuleType

from vbitools.errors import ParameterError

#: Top-level package names imported where used, with what needs them and how to get them.
HEAVY = {
    "casadi": "the moving-horizon estimator's CasADi solvers (installed with vbitools)",
    "dask": "the Dask executor: pip install 'vbitools[dask]'",
    "distributed": "the Dask executor: pip install 'vbitools[dask]'",
    "sympy": "the symbolic derivation (installed with vbitools)",
    "matplotlib": "figures (installed with vbitools)",
    # vbitools modules that import one of the above at their top
    "vbitools.modelling.symbolic": "the symbolic derivation (SymPy)",
}


def is_heavy(module: str) -> bool:
    """Whether ``module`` is (or is inside) one of :data:`HEAVY`."""
    return any(module == name or module.startswith(name + ".") for name in HEAVY)


def require(module: str) -> ModuleType:
    """Import ``module`` (a heavy dependency or one of its submodules), or say how to install it."""
    if not is_heavy(module):
        raise RuntimeError(f"{module} is not one of the heavy optional dependencies {sorted(HEAVY)}")
    top = next(name for name in HEAVY if module == name or module.startswith(name + "."))
    try:
        return importlib.import_module(module)
    except ImportError as error:
        raise ParameterError(f"{module} is not installed; it is needed for {HEAVY[top]} ({error})") from None
