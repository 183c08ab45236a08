"""How close the MHE's answers on the bounded paper record are to the exact minimisers of their active sets.

Runs ``paper-two-axle`` with ``input_bounds = [-5.0, 5.0]`` at N = 50 twice:

1. as the estimator runs it;
2. as a reference: every bounded window's final active set (the one the
   active-set method found) re-solved accurately, its KKT system with the
   active bounds as equalities by iterative refinement with the residuals
   in extended precision (``numpy.longdouble``), and the estimates fed on to
   the next windows' arrival means as in a run. The window log is on in
   this run, so every window goes through the sparse path whose answer is
   replaced.

Prints the largest and the RMS difference of the input estimates to the
reference (relative to the largest and the RMS estimate), whether the two
runs found the same active set in every window, and the last objectives.
``--save FILE.npz`` keeps the run's estimates and active sets, and
``--compare A.npz B.npz`` compares two saved runs (e.g. of two checkouts).

The reference takes a few minutes of CPU. Run on one core, from the checkout::

    OMP_NUM_THREADS=1 PYTHONPATH=. python benchmarks/check_mhe_reference.py [--save run.npz]
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import sys  # noqa: E402

import numpy as np  # noqa: E402
import scipy.sparse  # noqa: E402
import scipy.sparse.linalg  # noqa: E402

from vbitools.estimation import mhe  # noqa: E402
from vbitools.estimation.qp import backends  # noqa: E402
from vbitools.pipeline.estimate import prepare_estimation, solve_estimation  # noqa: E402
from vbitools.pipeline.scenario import load_scenario  # noqa: E402


def accurate(qp, g, b, lbx, ubx, low, high, steps: int = 4) -> np.ndarray:
    """The minimiser with the bounds of ``low``/``high`` as equalities, refined in extended precision."""
    active = np.flatnonzero(low | high)
    values = np.where(low, lbx, ubx)[active]
    n_kkt = qp.kkt.shape[0]
    fixed = scipy.sparse.csc_matrix((np.ones(active.size), (np.arange(active.size), active)),
                                    shape=(active.size, n_kkt))
    system = scipy.sparse.bmat([[qp.kkt, fixed.T], [fixed, None]]).tocoo()
    rhs = np.concatenate([-g, b, values])
    factors = scipy.sparse.linalg.splu(system.tocsc())
    rows, cols, data = system.row, system.col, system.data.astype(np.longdouble)
    target = rhs.astype(np.longdouble)
    solution = factors.solve(rhs).astype(np.longdouble)
    for _ in range(steps):
        residual = target.copy()
        np.subtract.at(residual, rows, data * solution[cols])
        solution = solution + factors.solve(residual.astype(float)).astype(np.longdouble)
    z = solution.astype(float)[: qp.n_z]
    z[active] = values
    return z


def run(reference: bool):
    """(input estimates, active sets per window as bool rows over the window's states, last objective)."""
    sets = []
    name = "_solve" if hasattr(mhe._WindowSolver, "_solve") else "solve"
    original_window = getattr(mhe._WindowSolver, name)
    original_backend = backends.ActiveSetBackend.solve

    def window(self, start, *args, **kwargs):
        x = original_window(self, start, *args, **kwargs)
        kept = self._active
        sets.append(None if kept is None or kept[0] != start else
                    np.concatenate([kept[2][0][kept[1].x_index], kept[2][1][kept[1].x_index]]))
        return x

    def replaced(self, g, b, lbx, ubx, unconstrained, warm=None):
        solved = original_backend(self, g, b, lbx, ubx, unconstrained, warm)
        if solved is None:
            return None
        z, (low, high) = solved
        return accurate(self.factors.qp, g, b, lbx, ubx, low, high), (low, high)

    setattr(mhe._WindowSolver, name, window)
    if reference:
        backends.ActiveSetBackend.solve = replaced
        mhe._window_log = []
    try:
        problem = prepare_estimation(load_scenario("paper-two-axle", [
            "estimator.method=mhe", "estimator.input_bounds=[-5.0, 5.0]"]))
        result = solve_estimation(problem, "mhe").result
    finally:
        setattr(mhe._WindowSolver, name, original_window)
        backends.ActiveSetBackend.solve = original_backend
        mhe._window_log = None
    return result.input_estimate, sets, result.details["mhe"].objective


def same_sets(a, b) -> bool:
    return len(a) == len(b) and all((x is None and y is None) or (x is not None and y is not None
                                                                   and np.array_equal(x, y)) for x, y in zip(a, b))


def report(label, estimate, sets, objective, other, other_sets, other_objective) -> None:
    difference = estimate - other
    print(f"{label}: largest difference {np.max(np.abs(difference)) / np.max(np.abs(other)):.2e} of the largest "
          f"estimate, RMS {np.sqrt(np.mean(difference ** 2)) / np.sqrt(np.mean(other ** 2)):.2e} of the RMS; "
          f"same active sets in every window: {same_sets(sets, other_sets)}; last objectives {objective!r} and "
          f"{other_objective!r}", flush=True)


def main() -> None:
    if "--compare" in sys.argv:
        first, second = (np.load(path, allow_pickle=True) for path in sys.argv[sys.argv.index("--compare") + 1:][:2])
        report("first against second", first["estimate"], list(first["sets"]), float(first["objective"]),
               second["estimate"], list(second["sets"]), float(second["objective"]))
        return
    estimate, sets, objective = run(reference=False)
    if "--save" in sys.argv:
        sets_array = np.empty(len(sets), dtype=object)
        sets_array[:] = sets
        np.savez(sys.argv[sys.argv.index("--save") + 1], estimate=estimate, sets=sets_array, objective=objective)
    exact, exact_sets, exact_objective = run(reference=True)
    report("run against the accurate reference", estimate, sets, objective, exact, exact_sets, exact_objective)


if __name__ == "__main__":
    main()
