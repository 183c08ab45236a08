"""Checks made before an estimation starts: can the sensors see the inputs, can the settings finish.

Every estimator of vbitools recovers the contact-point accelerations from
the measured channels through the vehicle model; when the augmented system
of Eqs. 31-32 (vehicle states and random-walk contact accelerations) is not
observable, some combination of the inputs leaves no trace in the outputs
and no estimator or tuning can recover it.  The workflow
(:func:`vbitools.pipeline.estimate.prepare_estimation`,
:func:`vbitools.pipeline.estimate.estimate_recording`) therefore calls
:func:`check_observable` before the simulation, the tuning and the
estimation: an unobservable sensor set fails in about a second, naming the
invisible combinations of the inputs and the sensors that would make the
system observable.

Each estimator's requirement was checked on the paper's two-axle truck with
the body acceleration only (observability rank 9 of 10) and with the pitch
acceleration only: the Kalman family, the MHE and the latent-force smoother
give per-wheel errors of 40 % to 10^14 % there, and the ``residual``
estimator, whose unknowns per frequency bin are the front wheel's input and
the residuals (one column of the transfer matrix each), returns a residual
response shrunk to zero (relative error 1.0, correlation 0.1) with
per-wheel errors of 40 %.  So every registered estimator needs the full
observability of the augmented pair; ``jis`` has a stricter requirement of
its own (a feedthrough of full column rank), which it checks itself.

:func:`check_settings_finish` refuses, before the simulation, the settings
whose run time or memory grows out of reach: a moving-horizon window longer
than :data:`vbitools.estimation.mhe.MAX_HORIZON` samples, a latent-force
search over more than :data:`vbitools.estimation.gplfm.MAX_SEARCH_SAMPLES`
samples (the estimators check the same limits themselves, and the MHE the
count of windows given to a CasADi solver once the record's length is known).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from vbitools.errors import ObservabilityError, ParameterError
from vbitools.estimation.gplfm import DEFAULT_SEARCH_SAMPLES, MAX_SEARCH_SAMPLES
from vbitools.estimation.mhe import DEFAULT_HORIZON, DEFAULT_SOLVER, check_cost
from vbitools.modelling.contact_point import (
    OBSERVABILITY_RTOL,
    _balanced_pair,
    augmented_system,
    discrete_model,
    observability,
)

__all__ = ["UnobservableDirection", "unobservable_directions", "observing_sensor_sets", "check_observable",
           "check_settings_finish", "FIX_SEARCH_LIMIT"]

#: Sensor sets tried when looking for the sensors that would make a system observable: all
#: single added sensors, then pairs while there are at most this many of them.
FIX_SEARCH_LIMIT = 100

# A direction's input part counts as zero below this fraction of the direction (balanced units).
_INPUT_PART_TOLERANCE = 1e-6


@dataclass(frozen=True)
class UnobservableDirection:
    """One direction of the augmented state that the outputs do not see.

    Attributes
    ----------
    inputs : dict of str to float
        Coefficients of the contact accelerations in it (largest magnitude
        1; empty when the direction is a vehicle motion only), -.
    states : tuple of str
        The vehicle states taking part in it (basis coordinates of the
        model, largest first).
    """

    inputs: dict
    states: tuple

    def describe(self) -> str:
        """The direction in words, e.g. ``"contact1_acceleration - 0.867 contact0_acceleration"``."""
        if not self.inputs:
            shown = ", ".join(self.states[:3]) + (", ..." if len(self.states) > 3 else "")
            return f"a combination of the vehicle states alone ({shown})"
        terms = []
        for name, value in self.inputs.items():
            sign = "-" if value < 0 else "+"
            size = abs(value)
            text = name if abs(size - 1.0) < 5e-3 else f"{size:.3g} {name}"
            terms.append((sign, text))
        first_sign, first = terms[0]
        line = ("-" if first_sign == "-" else "") + first
        for sign, text in terms[1:]:
            line += f" {sign} {text}"
        return line


def _unobservable_basis(F: np.ndarray, G: np.ndarray, rtol: float) -> np.ndarray:
    """Orthonormal basis (columns) of the unobservable subspace of (F, G), by the staircase form.

    The same steps and rank decisions as ``vbitools.modelling.contact_point._staircase_rank``
    (so its dimension is ``n - rank`` of :func:`vbitools.modelling.contact_point.observability`),
    with the orthogonal transformations accumulated.
    """
    n = F.shape[0]
    tolerance = rtol * max(np.linalg.norm(G, 2), np.finfo(float).tiny)
    F_scale = np.linalg.norm(F, 2)
    remaining_A, block, basis = F.copy(), G.copy(), np.eye(n)
    while remaining_A.shape[0] > 0 and block.size:
        _, singular_values, Vt = np.linalg.svd(block, full_matrices=True)
        rank = int(np.sum(singular_values > tolerance))
        if rank == 0:
            break
        if rank == remaining_A.shape[0]:
            return np.zeros((n, 0))
        V = Vt.T
        transformed = V.T @ remaining_A @ V
        block = transformed[:rank, rank:]
        remaining_A = transformed[rank:, rank:]
        basis = basis @ V[:, rank:]
        tolerance = rtol * max(F_scale, np.finfo(float).tiny)
    return basis


def unobservable_directions(sys_d, *, rtol: float | None = None) -> list[UnobservableDirection]:
    """The directions of the augmented state ``[x; u_cp]`` (Eqs. 31-32) that the outputs cannot see.

    The unobservable subspace of the balanced pair used by
    :func:`vbitools.modelling.contact_point.observability` (same rank decisions), mapped back
    to the model's coordinates; its projection on the contact accelerations
    is reduced to an orthogonal basis of input combinations (largest
    coefficient 1), the rest named by the vehicle states taking part.

    Parameters
    ----------
    sys_d : control.StateSpace
        Discrete system with named states and inputs (:func:`vbitools.modelling.contact_point.discretize`).
    rtol : float, optional
        Relative rank tolerance, - (default :data:`vbitools.modelling.contact_point.OBSERVABILITY_RTOL`).

    Returns
    -------
    list of UnobservableDirection
        Empty when the system is observable.
    """

    rtol = OBSERVABILITY_RTOL if rtol is None else rtol
    A_a, G_a = augmented_system(sys_d)
    size = A_a.shape[0]
    F = A_a - np.eye(size)
    F_balanced, G_balanced = _balanced_pair(F, G_a)
    basis = _unobservable_basis(F_balanced, G_balanced, rtol)
    # The PBH test at z = 1 is exact for that eigenvalue: its null space belongs to the unobservable
    # subspace even where the staircase decided "seen" on nearly parallel rows.
    basis = scipy.linalg.orth(np.hstack([basis, _pbh_null_space(F_balanced, G_balanced, rtol)]), rcond=1e-9)
    if basis.shape[1] == 0:
        return []
    n_u = int(np.asarray(sys_d.B).shape[1])
    n_x = size - n_u
    states = list(getattr(sys_d, "state_labels", [f"x[{i}]" for i in range(n_x)]))
    inputs = list(getattr(sys_d, "input_labels", [f"u[{i}]" for i in range(n_u)]))
    directions: list[UnobservableDirection] = []
    # Input part: an orthogonal basis of the combinations (in the balanced coordinates each column has
    # norm 1, so a part below the tolerance is a direction of the vehicle states alone).
    input_part = basis[n_x:, :]
    u, singular, vt = np.linalg.svd(input_part, full_matrices=True)
    with_inputs = int(np.sum(singular > _INPUT_PART_TOLERANCE))
    # The balancing scales the inputs alike up to powers of two: undo it so the coefficients are in m/s^2.
    _, (scaling, _) = _balanced_scaling(F)
    for j in range(with_inputs):
        combination = u[:, j] * scaling[n_x:]
        combination = combination / combination[np.argmax(np.abs(combination))]
        order = np.argsort(-np.abs(combination), kind="stable")
        coefficients = {inputs[i]: float(combination[i]) for i in order if abs(combination[i]) > 1e-2}
        state_part = basis[:n_x, :] @ vt[j]
        involved = tuple(states[i] for i in np.argsort(-np.abs(state_part), kind="stable")
                         if abs(state_part[i]) > 1e-3 * max(np.max(np.abs(state_part)), 1e-300))
        directions.append(UnobservableDirection(inputs=coefficients, states=involved))
    if with_inputs < basis.shape[1]:
        rest = basis[:n_x, :] @ vt[with_inputs:].T
        weight = np.linalg.norm(rest, axis=1)
        involved = tuple(states[i] for i in np.argsort(-weight, kind="stable") if weight[i] > 1e-3 * weight.max())
        directions.append(UnobservableDirection(inputs={}, states=involved))
    return directions


def _balanced_scaling(F: np.ndarray):
    return scipy.linalg.matrix_balance(F, permute=False, separate=True)


def _pbh_null_space(F: np.ndarray, G: np.ndarray, rtol: float) -> np.ndarray:
    """Null space of [F; G] with each block scaled to unit 2-norm (the rank decision of the PBH test at z = 1)."""
    F_norm = max(np.linalg.norm(F, 2), np.finfo(float).tiny)
    G_norm = max(np.linalg.norm(G, 2), np.finfo(float).tiny)
    _, singular, vt = np.linalg.svd(np.vstack([F / F_norm, G / G_norm]), full_matrices=True)
    rank = int(np.sum(singular > rtol * singular[0])) if singular.size else 0
    return vt[rank:].T


def observing_sensor_sets(vehicle, dt: float, *, accelerations: Sequence[str], elongations: Sequence[str],
                          contact_mass: float = 1e-3, method: str = "tustin",
                          limit: int = FIX_SEARCH_LIMIT) -> list[tuple[str, ...]]:
    """The smallest sets of sensors which, added to the given ones, make the augmented system observable.

    All single added sensors (DOF accelerations and suspension elongations
    not yet measured) are tried, then pairs if there are at most ``limit``
    of them.  One model with every sensor is built and discretised; each
    set selects its rows (the rows of the discrete output equations do not
    depend on which other rows are present).

    Parameters
    ----------
    vehicle : VehicleModel
        The vehicle.
    dt : float
        Sampling interval, s.
    accelerations, elongations : sequence of str
        The measured DOF accelerations and suspension elongations.
    contact_mass : float
        Contact mass eps, kg.
    method : str
        Discretisation method.
    limit : int
        Largest number of pairs tried.

    Returns
    -------
    list of tuple of str
        Channel names (``axle0_acceleration``, ``suspension1_elongation``)
        of each smallest set, in the vehicle's order; empty when no set of
        one or two added sensors is enough.
    """

    _, system = discrete_model(vehicle, dt, accelerations=tuple(vehicle.dof_names),
                               elongations=tuple(vehicle.suspension_names), contact_mass=contact_mass,
                               discretization=method)
    names = list(system.output_labels)
    measured = {f"{name}_acceleration" if not name.endswith("_acceleration") else name for name in accelerations}
    measured |= {f"{name}_elongation" if not name.endswith("_elongation") else name for name in elongations}
    present = [i for i, name in enumerate(names) if name in measured]
    candidates = [i for i, name in enumerate(names) if name not in measured]

    def observable(rows) -> bool:
        return observability(_subsystem(system, sorted(present + list(rows)))).observable

    for size in (1, 2):
        combinations = list(itertools.combinations(candidates, size))
        if size == 2 and len(combinations) > limit:
            break
        found = [tuple(names[i] for i in combo) for combo in combinations if observable(combo)]
        if found:
            return found
    return []


def _subsystem(system, rows):
    """The discrete system with the output rows ``rows`` only (names kept)."""
    import control

    return control.ss(system.A, system.B, np.asarray(system.C)[rows], np.asarray(system.D)[rows], system.dt,
                      states=list(system.state_labels), inputs=list(system.input_labels),
                      outputs=[system.output_labels[i] for i in rows])


def check_observable(system, *, vehicle=None, accelerations: Sequence[str] = (), elongations: Sequence[str] = (),
                     contact_mass: float = 1e-3, method: str = "tustin", estimator: str | None = None):
    """Refuse a sensor set whose augmented system (Eqs. 31-32) is not observable.

    Parameters
    ----------
    system : control.StateSpace
        The discrete model the estimator would use.
    vehicle : VehicleModel, optional
        The vehicle, to look for the sensors that would make it observable.
    accelerations, elongations : sequence of str
        The measured channels (``sensors.accelerations``, ``sensors.elongations``).
    contact_mass : float
        Contact mass eps, kg.
    method : str
        Discretisation method of ``system``.
    estimator : str, optional
        The estimator that would run, named in the message.

    Returns
    -------
    vbitools.modelling.contact_point.ObservabilityReport
        The report of an observable system.

    Raises
    ------
    vbitools.errors.ObservabilityError
        Naming the rank, the input combinations that leave no trace in the
        outputs and the sensors that would make them visible.
    """

    report = observability(system)
    if report.observable:
        return report
    directions = unobservable_directions(system)
    seen = "; ".join(direction.describe() for direction in directions[:3])
    if len(directions) > 3:
        seen += f"; and {len(directions) - 3} more"
    sensors = (f"sensors.accelerations = {list(accelerations)}, sensors.elongations = {list(elongations)}")
    who = f" for estimator {estimator!r}" if estimator else ""
    rank = f"rank {report.rank} of {report.n_states}"
    if report.pbh_rank_at_1 < report.n_states:
        rank += f", PBH rank {report.pbh_rank_at_1} at z = 1"
    message = (f"{sensors} cannot determine the contact-point accelerations{who}: the augmented system is not "
               f"observable ({rank}); invisible: {seen}")
    if report.pbh_rank_at_1 < report.n_states:
        message += " (held constant, it gives no output)" if len(directions) == 1 else \
            " (some of these, held constant, give no output)"
    if vehicle is not None:
        fixes = observing_sensor_sets(vehicle, float(system.dt), accelerations=accelerations,
                                      elongations=elongations, contact_mass=contact_mass, method=method)
        if fixes:
            shown = [" and ".join(fix) for fix in fixes[:6]]
            more = f" (or {len(fixes) - 6} other pairs)" if len(fixes) > 6 else ""
            message += f"; measure also {_either(shown)}{more}"
        else:
            message += "; no one or two added sensors make it observable: measure every axle's acceleration"
    raise ObservabilityError(message)


def _either(options: list[str]) -> str:
    if len(options) == 1:
        return options[0]
    return "one of: " + ", ".join(options)


def check_settings_finish(method: str, settings) -> None:
    """Refuse, before any work, estimator settings whose run time or memory grows out of reach.

    Parameters
    ----------
    method : str
        Registered estimator name.
    settings : mapping
        Its settings (the ``[estimator]`` keys it takes).

    Raises
    ------
    vbitools.errors.ParameterError
        Naming the setting, its value and the limit.
    """

    if method == "mhe":

        bounded = settings.get("input_bounds") is not None or settings.get("state_bounds") is not None
        check_cost(settings.get("horizon", DEFAULT_HORIZON), settings.get("solver", DEFAULT_SOLVER), bounded=bounded)
    samples = settings.get("search_samples")
    if method.startswith("gplfm") and isinstance(samples, int) and not isinstance(samples, bool):

        if samples > MAX_SEARCH_SAMPLES:
            raise ParameterError(f"estimator.search_samples = {samples!r} samples is beyond the limit of "
                                 f"{MAX_SEARCH_SAMPLES} samples (the default is {DEFAULT_SEARCH_SAMPLES})")
