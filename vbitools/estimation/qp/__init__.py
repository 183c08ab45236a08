"""The MHE window's quadratic programme ordered stage by stage, and its solvers.

:mod:`~vbitools.estimation.qp.window` builds the window QP (variables
``[xi, x_0, e_0, x_1, e_1, ..., x_L]``, the dynamics rows stage by stage: the
optimal-control form HPIPM takes); :mod:`~vbitools.estimation.qp.backends`
holds its solvers: the active-set method on the cached KKT factors (the
default), HPIPM, hot-started qpOASES and OSQP (CasADi). CasADi is imported
only when a CasADi back-end is built.
"""

from vbitools.estimation.qp.backends import (
    ANSWER_TOLERANCE,
    BACKENDS,
    HPIPM_ITERATIONS,
    ActiveSetBackend,
    CasadiBackend,
    KKTFactors,
    MHESolverError,
    make_backend,
    to_dm,
)
from vbitools.estimation.qp.window import WindowQP, square_root

__all__ = ["WindowQP", "square_root", "BACKENDS", "ANSWER_TOLERANCE", "HPIPM_ITERATIONS", "MHESolverError",
           "KKTFactors", "ActiveSetBackend", "CasadiBackend", "make_backend", "to_dm"]
