r"""Coupled vehicle–bridge interaction (VBI) simulation (paper §2, Eqs. 1–8).

The vehicle (Eq. 1) and the finite-element bridge (Eq. 2) are coupled through
a compliance contact at every tyre (Eq. 5),

.. math::

    \lambda_i = k_{\lambda,i}\,(u_{cp,i} - u_{w,i})
              + c_{\lambda,i}\,(\dot u_{cp,i} - \dot u_{w,i}),
    \qquad u_w = W_v^T u_v,

with the contact-point motion of Eqs. (6)–(8),

.. math::

    u_{cp,i} &= N(x_i)\,u_b + r(x_i) \\
    \dot u_{cp,i} &= N(x_i)\,\dot u_b + v N'(x_i)\,u_b + v\,r'(x_i) \\
    \ddot u_{cp,i} &= N(x_i)\,\ddot u_b + 2 v N'(x_i)\,\dot u_b
                     + v^2 N''(x_i)\,u_b + v^2 r''(x_i),

:math:`x_i(t) = -v\,t_{entry} + v\,t - a_i` (:math:`a_i` the axle offset).
The vehicle DOFs are measured from the static equilibrium on a rigid flat
road (so gravity does not appear in Eq. 1); the bridge DOFs from its
self-weight configuration, loaded by the moving static axle loads and the
dynamic contact forces: the force on the bridge at axle i is
:math:`-(F_{s,i} + \lambda_i)` (upward positive).

Two solvers give the same numbers (the fixed point of the second *is* the
first, see ``docs/simulation.md``):

``method="direct"``
    Monolithic Newmark integration of the coupled, time-varying system
    (Eq. 3) with the coupling matrices rebuilt every step; any
    :math:`(\beta, \gamma)`.  Slow (a dense solve per step) and obviously
    right: the reference.
``method="modal"`` (default)
    Newmark average acceleration (:math:`\beta = 1/4, \gamma = 1/2`), which
    for a linear system is the trapezoidal rule on the first-order form.
    The bridge (modal coordinates; all FE modes by default, so nothing is
    truncated) and the vehicle are solved alternately over the whole time
    history (waveform relaxation, block Gauss–Seidel) until the contact
    forces stop changing.  Each sub-solve is a linear time-invariant
    trapezoidal recursion run for the whole record at once as first-order
    complex recursions (:func:`scipy.signal.lfilter`) in Schur coordinates.

References
----------
.. [1] N. M. Newmark, "A method of computation for structural dynamics",
   *J. Eng. Mech. Div. ASCE* 85(EM3), 67–94, 1959.
.. [2] L. Frýba, *Vibration of Solids and Structures under Moving Loads*,
   3rd ed., Thomas Telford, 1999, §1.
.. [3] Y. B. Yang, J. D. Yau and Y. S. Wu, *Vehicle–Bridge Interaction
   Dynamics*, World Scientific, 2004.
.. [4] The method paper, "A generalized contact point response estimation
   via on-board sensing", Section 2 (vehicle-bridge system modelling),
   Eqs. (1)–(8).
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields, replace
from typing import Literal

import numpy as np
import scipy.linalg
import scipy.signal
import scipy.sparse

from vbitools._io import load_arrays, save_arrays
from vbitools._validation import check_argument_type, check_choice, check_memory, check_nonnegative, check_positive
from vbitools.errors import DataFileError, ParameterError
from vbitools.physics.bridge import BridgeModel
from vbitools.physics.road import RoadProfile, highest_wavenumber
from vbitools.physics.vehicles import VehicleModel

__all__ = [
    "SIMULATION_METHODS",
    "RunSettings",
    "SimulationResult",
    "SimulationConvergenceWarning",
    "CoarseTimeStepWarning",
    "MIN_STEPS_PER_PERIOD",
    "UnresolvedInputWarning",
    "MESH_FREQUENCY_TOLERANCE",
    "simulate",
    "end_time",
    "modal_truncation_error",
]

SIMULATION_METHODS: tuple[str, ...] = ("modal", "direct")


class SimulationConvergenceWarning(RuntimeWarning):
    """The modal iteration did not converge; the result comes from ``method="direct"``."""


# ---------------------------------------------------------------------------
# Parameters
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class RunSettings:
    """How the vehicle crosses the bridge and how the run is sampled.

    The front axle reaches the left support at ``entry_time``; the run ends
    ``tail_time`` after the last axle leaves the right support:

    .. math:: t_{end} = t_{entry} + (L + a_{last}) / v + t_{tail},
              \\qquad n_{steps} = \\mathrm{round}(t_{end} / \\Delta t)

    Parameters
    ----------
    speed : float
        Vehicle speed v, m/s (> 0), constant.
    time_step : float
        Sampling and integration step :math:`\\Delta t`, s (> 0).
    entry_time : float
        Time at which the front axle is at the left support, s (>= 0).
        Before that the vehicle runs on the approach road.
    tail_time : float
        Time simulated after the last axle leaves the bridge, s (>= 0).
    substeps : int
        Integration steps per sample (>= 1): the crossing is integrated at
        ``time_step / substeps`` and sampled at ``time_step``. With 1 (the
        default here) the estimators' Tustin model is exactly the simulator's
        trapezoidal rule, which flatters them; a finer integration stands for
        the continuous world of a recording (docs/simulation.md). A scenario
        that does not give ``run.substeps`` integrates at 0.1 ms
        (:data:`vbitools.pipeline.scenario.INTEGRATION_STEP`: 10 at 1 ms).

    Raises
    ------
    ValueError
        Naming the field, the value and the unit.
    """

    speed: float
    time_step: float
    entry_time: float = 0.0
    tail_time: float = 0.0
    substeps: int = 1

    def __post_init__(self) -> None:
        object.__setattr__(self, "speed", check_positive("speed", self.speed, "m/s"))
        object.__setattr__(self, "time_step", check_positive("time_step", self.time_step, "s"))
        object.__setattr__(self, "entry_time", check_nonnegative("entry_time", self.entry_time, "s"))
        object.__setattr__(self, "tail_time", check_nonnegative("tail_time", self.tail_time, "s"))
        if isinstance(self.substeps, bool) or not isinstance(self.substeps, (int, np.integer)) or self.substeps < 1:
            raise ParameterError(f"substeps must be an integer >= 1 (integration steps per sample), got "
                                 f"{self.substeps!r}")
        object.__setattr__(self, "substeps", int(self.substeps))

    @property
    def integration_step(self) -> float:
        """The integration step ``time_step / substeps``, s."""
        return self.time_step / self.substeps


def end_time(bridge, vehicle, run: RunSettings) -> float:
    """Nominal end of the run :math:`t_{entry} + (L + a_{last})/v + t_{tail}`, s.

    Parameters
    ----------
    bridge : vbitools.physics.bridge.BridgeModel
        The bridge (its ``length``, m).
    vehicle : vbitools.physics.vehicles.VehicleModel
        The vehicle (its ``axle_offsets``, m).
    run : RunSettings
        Speed (m/s), entry and tail times (s).

    Returns
    -------
    float
        s.  The samples are ``k * time_step`` for ``k = 0 .. round(t_end / time_step)``.
    """

    check_argument_type("bridge", bridge, BridgeModel, "a vbitools.physics.bridge.BridgeModel")
    check_argument_type("vehicle", vehicle, VehicleModel, "a vbitools.physics.vehicles.VehicleModel")
    check_argument_type("run", run, RunSettings, "a vbitools.simulation.coupled.RunSettings")
    wheelbase = float(np.max(vehicle.axle_offsets))
    return run.entry_time + (bridge.length + wheelbase) / run.speed + run.tail_time


# ---------------------------------------------------------------------------
# Result
# ---------------------------------------------------------------------------

_STRING_FIELDS = ("vehicle_dofs", "suspension_names")
_SCALAR_FIELDS = ("speed",)
_VECTOR_FIELDS = ("time", "bridge_midspan_displacement", "bridge_midspan_acceleration",
                  "bridge_frequencies", "axle_offsets", "static_axle_loads")


@dataclass(frozen=True)
class SimulationResult:
    """Time histories of a coupled VBI run ("actual" responses), SI units, upward positive.

    Arrays are ``(n_time, n)`` unless noted; axle 0 is the front axle.

    Parameters
    ----------
    time : ndarray, shape (n_time,)
        Sample times ``k * time_step``, s.
    axle_position : ndarray, shape (n_time, n_axles)
        x of each axle from the left support, m.
    vehicle_dofs : ndarray of str, shape (n,)
        Names of the vehicle DOFs (columns of the vehicle arrays).
    vehicle_displacement, vehicle_velocity, vehicle_acceleration : ndarray, shape (n_time, n)
        u_v (m, rad) from the static equilibrium on a rigid flat road, and its
        first two time derivatives (m/s, rad/s; m/s^2, rad/s^2); the
        acceleration satisfies Eq. (1) at every sample.
    suspension_names : ndarray of str, shape (n_susp,)
        Names of the suspensions (columns of ``suspension_elongation``).
    suspension_elongation : ndarray, shape (n_time, n_susp)
        ``Psi @ [u_v; u_cp]``, m, positive when extended (Eq. 21).
    contact_force : ndarray, shape (n_time, n_axles)
        Total contact force ``static_axle_loads + lambda`` (Eq. 5), N,
        compression positive.
    contact_displacement, contact_velocity, contact_acceleration : ndarray, shape (n_time, n_axles)
        u_cp, du_cp/dt, d2u_cp/dt2 (Eqs. 6–8), m, m/s, m/s^2.
    road_elevation : ndarray, shape (n_time, n_axles)
        r(x_i) under each wheel, m.
    bridge_midspan_displacement, bridge_midspan_acceleration : ndarray, shape (n_time,)
        Bridge deflection at x = L/2 (m) about the self-weight configuration
        and its acceleration (m/s^2).
    bridge_frequencies : ndarray, shape (<= 5,)
        Natural frequencies of the first five bridge modes, Hz.
    speed : float
        Vehicle speed, m/s.
    axle_offsets : ndarray, shape (n_axles,)
        Distance of each axle behind the front axle, m.
    static_axle_loads : ndarray, shape (n_axles,)
        Static contact forces on a rigid flat road, N (compression positive);
        ``contact_force - static_axle_loads`` is the dynamic force lambda.
    """

    time: np.ndarray
    axle_position: np.ndarray
    vehicle_dofs: np.ndarray
    vehicle_displacement: np.ndarray
    vehicle_velocity: np.ndarray
    vehicle_acceleration: np.ndarray
    suspension_names: np.ndarray
    suspension_elongation: np.ndarray
    contact_force: np.ndarray
    contact_displacement: np.ndarray
    contact_velocity: np.ndarray
    contact_acceleration: np.ndarray
    road_elevation: np.ndarray
    bridge_midspan_displacement: np.ndarray
    bridge_midspan_acceleration: np.ndarray
    bridge_frequencies: np.ndarray
    speed: float
    axle_offsets: np.ndarray
    static_axle_loads: np.ndarray

    def __post_init__(self) -> None:
        for name in _STRING_FIELDS:
            value = np.array([str(item) for item in np.asarray(self.__dict__[name]).ravel()], dtype=str)
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        object.__setattr__(self, "speed", check_positive("speed", np.asarray(self.speed).item(), "m/s"))
        for name in _VECTOR_FIELDS:
            value = np.array(self.__dict__[name], dtype=float).ravel()
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        n_time = self.time.shape[0]
        n_axles = self.axle_offsets.shape[0]
        expected = {
            "axle_position": n_axles, "vehicle_displacement": self.vehicle_dofs.size,
            "vehicle_velocity": self.vehicle_dofs.size, "vehicle_acceleration": self.vehicle_dofs.size,
            "suspension_elongation": self.suspension_names.size, "contact_force": n_axles,
            "contact_displacement": n_axles, "contact_velocity": n_axles,
            "contact_acceleration": n_axles, "road_elevation": n_axles,
        }
        for name, columns in expected.items():
            value = np.array(self.__dict__[name], dtype=float)
            if value.size == 0:
                value = value.reshape(n_time, columns)
            if value.shape != (n_time, columns):
                raise ParameterError(f"{name} must have shape ({n_time}, {columns}), got {value.shape}")
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        for name in ("bridge_midspan_displacement", "bridge_midspan_acceleration"):
            if self.__dict__[name].shape != (n_time,):
                raise ParameterError(f"{name} must have shape ({n_time},), got {self.__dict__[name].shape}")
        if self.static_axle_loads.shape != (n_axles,):
            raise ParameterError(f"static_axle_loads must have shape ({n_axles},), got {self.static_axle_loads.shape}")

    @property
    def time_step(self) -> float:
        """Sampling step, s."""
        return float(self.time[1] - self.time[0]) if self.time.size > 1 else float("nan")

    @property
    def dynamic_contact_force(self) -> np.ndarray:
        """lambda = contact_force - static_axle_loads (Eq. 5), N, compression positive."""
        return self.contact_force - self.static_axle_loads

    def to_arrays(self) -> dict[str, np.ndarray]:
        """All fields as a dict of arrays (for :func:`numpy.savez` / :func:`scipy.io.savemat`)."""
        return {item.name: np.asarray(getattr(self, item.name)) for item in fields(self)}

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, np.ndarray]) -> SimulationResult:
        """Rebuild a result from :meth:`to_arrays` output (or a loaded NPZ/MAT file).

        Parameters
        ----------
        arrays : mapping of str to array_like
            Must hold every field name; extra keys are ignored.

        Raises
        ------
        ValueError
            Naming a missing field or a field with the wrong shape.
        """
        names = [item.name for item in fields(cls)]
        missing = [name for name in names if name not in arrays]
        if missing:
            raise DataFileError(f"simulation arrays are missing field(s) {', '.join(missing)}")
        values = {}
        for name in names:
            value = np.asarray(arrays[name])
            if name in _STRING_FIELDS:
                value = np.array([str(item).rstrip() for item in value.ravel()], dtype=str)
            values[name] = value
        return cls(**values)

    def save(self, path: str | os.PathLike) -> os.PathLike:
        """Write the result to ``path``: ``.mat`` (scipy.io) if the suffix says so, else NPZ.

        The file is written to a temporary file in the same folder and moved
        into place, so a failed write never leaves a half-written file.

        Parameters
        ----------
        path : str or Path
            Destination file.

        Returns
        -------
        Path
            The written file.
        """

        return save_arrays(path, self.to_arrays())

    @classmethod
    def load(cls, path: str | os.PathLike) -> SimulationResult:
        """Read a result written by :meth:`save` (NPZ or MAT).

        Parameters
        ----------
        path : str or Path
            The file.
        """

        check_argument_type("path", path, (str, os.PathLike), "a file name (str or path)")
        arrays = load_arrays(path)
        # MAT files keep (n_time, n) arrays 2-D but turn empty ones into (0, 0).
        return cls.from_arrays(arrays)


# ---------------------------------------------------------------------------
# Public solver
# ---------------------------------------------------------------------------


def simulate(bridge, vehicle, road, run: RunSettings, *,
             method: Literal["modal", "direct"] = "modal",
             progress: Callable[[float], object] | None = None,
             bridge_modes: int | None = None,
             newmark_beta: float = 0.25,
             newmark_gamma: float = 0.5,
             tolerance: float = 1e-12,
             max_iterations: int = 50) -> SimulationResult:
    r"""Simulate the vehicle crossing the bridge (coupled Eqs. 1–8).

    Initial state: at t = 0 the vehicle is at rest in static equilibrium on
    the road beneath its wheels (``vehicle.static_displacement(r(x_i(0)))``,
    zero velocity) and the bridge is at rest, undeformed (about its
    self-weight configuration).  Samples ``t_k = k * time_step``,
    ``k = 0 .. round(t_end / time_step)``, see :func:`end_time`.

    The Newmark scheme (Newmark 1959) at every step :math:`t_{k+1}`:

    .. math::

        \left(M + \gamma\Delta t\, C_{k+1} + \beta\Delta t^2 K_{k+1}\right)\ddot u_{k+1}
        = f_{k+1} - C_{k+1}\tilde{\dot u} - K_{k+1}\tilde u,

    :math:`\tilde u = u_k + \Delta t\,\dot u_k + (1/2 - \beta)\Delta t^2 \ddot u_k`,
    :math:`\tilde{\dot u} = \dot u_k + (1 - \gamma)\Delta t\,\ddot u_k`, with the
    coupled, time-varying M, C(t), K(t), f(t) of Eq. (3) including the tyre
    coupling (Eq. 5) and the moving shape functions (Eqs. 6–7).

    Parameters
    ----------
    bridge : vbitools.physics.bridge.BridgeModel
        The FE bridge (m_b, c_b, k_b of Eq. 2, modes, shape functions).
    vehicle : vbitools.physics.vehicles.VehicleModel
        The vehicle (m_v, c_v, k_v, W_v of Eq. 1; tyres of Eq. 5).
    road : vbitools.physics.road.RoadProfile
        Road profile r(x), m, with exact r'(x) and r''(x); it covers both
        the approach and the bridge deck.
    run : RunSettings
        Speed (m/s), time step (s), entry and tail times (s).
    method : {"modal", "direct"}
        Solver; both give the same Newmark average-acceleration solution
        (to ~1e-9 relative).  ``"direct"`` also accepts other Newmark
        parameters.
    progress : callable, optional
        Called as ``progress(fraction)`` with fraction in [0, 1] from time to
        time, and with 1.0 at the end.
    bridge_modes : int, optional
        ``"modal"`` only: keep the first ``bridge_modes`` bridge modes
        (default: all, which is exact).  See :func:`modal_truncation_error`.
    newmark_beta, newmark_gamma : float
        Newmark parameters (-); default 1/4, 1/2 (average acceleration,
        unconditionally stable, second order).  Other values need
        ``method="direct"``.
    tolerance : float
        ``"modal"`` only: stop when the largest change of the contact forces
        between two iterations is below ``tolerance`` times the largest total
        contact force (-).
    max_iterations : int
        ``"modal"`` only: if the iteration has not converged after this many
        vehicle–bridge sweeps, warn (:class:`SimulationConvergenceWarning`)
        and fall back to ``"direct"``.

    Returns
    -------
    SimulationResult

    Raises
    ------
    ValueError
        For a bad method, Newmark parameters, truncation or tolerance.

    References
    ----------
    .. [1] N. M. Newmark, *J. Eng. Mech. Div. ASCE* 85(EM3), 67–94, 1959.
    .. [2] Y. B. Yang, J. D. Yau and Y. S. Wu, *Vehicle–Bridge Interaction
       Dynamics*, World Scientific, 2004, ch. 2–3.
    """

    check_argument_type("bridge", bridge, BridgeModel, "a vbitools.physics.bridge.BridgeModel")
    check_argument_type("vehicle", vehicle, VehicleModel, "a vbitools.physics.vehicles.VehicleModel")
    check_argument_type("road", road, RoadProfile, "a vbitools.physics.road.RoadProfile")
    check_argument_type("run", run, RunSettings, "a vbitools.simulation.coupled.RunSettings")
    check_choice("method", method, SIMULATION_METHODS)
    beta = check_nonnegative("newmark_beta", newmark_beta, "")
    gamma = check_positive("newmark_gamma", newmark_gamma, "")
    tolerance = check_positive("tolerance", tolerance, "")
    if isinstance(max_iterations, bool) or not isinstance(max_iterations, (int, np.integer)) \
            or max_iterations < 1:
        raise ParameterError(f"max_iterations must be an integer >= 1, got {max_iterations!r}")
    if bridge_modes is not None:
        if method != "modal":
            raise ParameterError(f"bridge_modes applies to method='modal' only, got method={method!r}")
        if isinstance(bridge_modes, bool) or not isinstance(bridge_modes, (int, np.integer)) \
                or not 1 <= bridge_modes <= bridge.n_dofs:
            raise ParameterError(f"bridge_modes must be an integer in [1, {bridge.n_dofs}] (bridge free DOFs) "
                                 f"or None, got {bridge_modes!r}")
    if method == "modal" and (beta != 0.25 or gamma != 0.5):
        raise ParameterError(f"method='modal' integrates with newmark_beta=0.25, newmark_gamma=0.5 only, got "
                             f"{beta!r}, {gamma!r}; use method='direct' for other Newmark schemes")

    setup = _Setup.build(bridge, vehicle, road, run)
    _warn_if_coarse(bridge, vehicle, run.integration_step)
    _warn_if_unresolved(bridge, road, run)
    if method == "direct":
        return _simulate_direct(setup, beta, gamma, progress)
    outcome, iterations, change = _simulate_modal(setup, bridge_modes, tolerance, int(max_iterations), progress)
    if outcome is not None:
        return outcome
    warnings.warn(f"modal vehicle-bridge iteration did not converge to {tolerance:g} (relative change of the "
                  f"contact forces {change:.3g} after {iterations} iteration(s)); falling back to "
                  f"method='direct'", SimulationConvergenceWarning, stacklevel=2)
    return _simulate_direct(setup, 0.25, 0.5, progress)


#: Fewest time steps per period of the bridge's first mode and of the vehicle's
#: highest mode below which :func:`simulate` warns.  Newmark's average
#: acceleration lengthens a period T by about (pi h/T)^2/3: 0.8 % at 20 steps.
MIN_STEPS_PER_PERIOD = 20


class CoarseTimeStepWarning(UserWarning):
    """The time step resolves a bridge or vehicle mode with too few steps (see :data:`MIN_STEPS_PER_PERIOD`)."""


def _warn_if_coarse(bridge, vehicle, time_step: float) -> None:
    frequencies = {"the bridge's first mode": float(bridge.natural_frequencies(1)[0])}
    if vehicle.n_dofs > 0:
        frequencies["the vehicle's highest mode"] = float(np.max(vehicle.natural_frequencies()))
    for what, frequency in frequencies.items():
        steps = 1.0 / (frequency * time_step)
        if steps < MIN_STEPS_PER_PERIOD:
            warnings.warn(f"time_step {time_step:g} s gives {steps:.1f} steps per period of {what} "
                          f"({frequency:.3g} Hz), fewer than {MIN_STEPS_PER_PERIOD}: the response will be "
                          f"inaccurate; use time_step <= {1.0 / (MIN_STEPS_PER_PERIOD * frequency):.3g} s",
                          CoarseTimeStepWarning, stacklevel=3)


#: Relative change of the bridge's first natural frequency when the mesh is halved above which
#: :func:`simulate` warns that the mesh is too coarse (one element: 10.5 %; two: 0.4 %).
MESH_FREQUENCY_TOLERANCE = 0.01


class UnresolvedInputWarning(UserWarning):
    """The road excitation, the bridge mesh or the mid-span output cannot show what the user expects."""


def _warn_if_unresolved(bridge, road, run) -> None:
    """Warn about road excitation above the sampling Nyquist frequency, a mesh too coarse for the
    first mode, and a mid-span that is a support (its deflection is zero)."""
    from dataclasses import replace


    highest = highest_wavenumber(road)
    nyquist = 0.5 / run.time_step
    if highest is not None and run.speed * highest > nyquist * (1.0 + 1e-12):
        warnings.warn(f"at speed {run.speed:g} m/s the road's shortest wavelength {1.0 / highest:.4g} m excites "
                      f"the vehicle at {run.speed * highest:.4g} Hz, above the sampling Nyquist frequency "
                      f"{nyquist:.4g} Hz (time_step {run.time_step:g} s): the contact-point response aliases; "
                      f"use time_step <= {0.5 / (run.speed * highest):.3g} s, a lower speed or a lower upper "
                      f"wavenumber", UnresolvedInputWarning, stacklevel=3)
    if bridge.elements <= 16:
        coarse = float(bridge.natural_frequencies(1)[0])
        fine = float(replace(bridge, elements=2 * bridge.elements).natural_frequencies(1)[0])
        change = abs(coarse - fine) / fine
        if change > MESH_FREQUENCY_TOLERANCE:
            warnings.warn(f"bridge.elements = {bridge.elements} is too coarse for the first mode: its frequency "
                          f"{coarse:.4g} Hz changes by {100 * change:.1f} % on a mesh twice as fine "
                          f"({fine:.4g} Hz); use more elements (the error falls like elements^-4)",
                          UnresolvedInputWarning, stacklevel=3)
    midspan = 0.5 * bridge.length
    for support in bridge.effective_supports:
        if support.kind != "spring" and abs(support.position - midspan) <= 1e-9 * bridge.length:
            warnings.warn(f"the bridge's mid-span (x = {midspan:g} m) is a {support.kind} support: "
                          f"bridge_midspan_displacement and bridge_midspan_acceleration are those of the support "
                          f"(zero deflection), not the largest deflection; the spans' own mid-points deflect "
                          f"most", UnresolvedInputWarning, stacklevel=3)
            break


def modal_truncation_error(bridge, modes: int, positions) -> np.ndarray:
    r"""Relative static-flexibility error of keeping only the first ``modes`` bridge modes.

    For a unit load at x, the static deflection under the load is
    :math:`\sum_n \phi_n(x)^2 / \omega_n^2` (modal expansion of
    :math:`k_b^{-1}`).  The fraction missing from the truncated sum,

    .. math:: e(x) = \frac{\sum_{n > m} \phi_n(x)^2/\omega_n^2}
                          {\sum_{n} \phi_n(x)^2/\omega_n^2},

    estimates the relative error of the quasi-static part of the bridge
    response at the contact point (the part a truncated modal model misses;
    for a simply supported beam at mid-span it is about
    :math:`1 - \sum_{n\le m,\ odd} n^{-4} / (\pi^4/96)`, 1.4e-3 for m = 2).
    Dynamic amplification of the omitted (high) modes is negligible when
    their periods are short compared with the crossing time.

    Parameters
    ----------
    bridge : vbitools.physics.bridge.BridgeModel
        The bridge.
    modes : int
        Number of retained modes m, 1 <= m <= n_dofs.
    positions : array_like
        Positions x on the bridge, m.

    Returns
    -------
    ndarray
        e(x), -, in [0, 1] (0 where the bridge does not deflect, e.g. on a support).
    """
    omega, Phi = bridge.modes()
    if isinstance(modes, bool) or not isinstance(modes, (int, np.integer)) or not 1 <= modes <= omega.size:
        raise ParameterError(f"modes must be an integer in [1, {omega.size}], got {modes!r}")
    shapes = bridge.shape_functions(np.atleast_1d(np.asarray(positions, dtype=float))) @ Phi
    flexibility = shapes ** 2 / np.where(omega > 0, omega, np.inf) ** 2
    total = flexibility.sum(axis=1)
    missing = flexibility[:, modes:].sum(axis=1)
    return np.divide(missing, total, out=np.zeros_like(total), where=total > 0)


# ---------------------------------------------------------------------------
# Shared set-up
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class _Setup:
    bridge: object
    vehicle: object
    run: RunSettings            # the integration grid: time_step is the integration step, substeps 1
    time: np.ndarray            # (n_time,)
    position: np.ndarray        # (n_time, n_axles)
    road: np.ndarray            # r   (n_time, n_axles)
    road_slope: np.ndarray      # r'
    road_curvature: np.ndarray  # r''
    initial_vehicle: np.ndarray  # u_v(0)
    sample_every: int = 1       # integration steps per output sample (RunSettings.substeps)

    @classmethod
    def build(cls, bridge, vehicle, road, run: RunSettings) -> _Setup:
        dt = run.time_step
        t_end = end_time(bridge, vehicle, run)
        n_samples = int(round(t_end / dt))
        if n_samples < 1:
            raise ParameterError(f"time_step must be shorter than the run ({t_end!r} s), got {dt!r} s")
        every = run.substeps
        step = run.integration_step
        steps = n_samples * every + 1
        check_memory(steps * _bytes_per_step(bridge, vehicle),
                     what=f"a run of {steps:,} integration steps ({t_end:.4g} s at run.time_step = {dt!r} s"
                          f"{f' / {every} substeps' if every > 1 else ''})",
                     remedy="use a longer run.time_step, fewer run.substeps or a shorter run")
        time = np.arange(steps) * step
        time[::every] = np.arange(n_samples + 1) * dt            # the samples exactly on the sampling grid
        position = (-run.speed * run.entry_time + run.speed * time)[:, None] - vehicle.axle_offsets[None, :]
        r, r1, r2 = _road_under_axles(road, position, run, step, every)
        initial_vehicle = np.asarray(vehicle.static_displacement(r[0]), dtype=float)
        integration = replace(run, time_step=step, substeps=1)
        return cls(bridge, vehicle, integration, time, position, r, r1, r2, initial_vehicle, every)

    @property
    def n_time(self) -> int:
        return self.time.shape[0]

    def sampled(self) -> _Setup:
        """The same set-up on the output samples (every ``sample_every``-th integration step)."""
        if self.sample_every == 1:
            return self
        every = self.sample_every
        run = replace(self.run, time_step=self.run.time_step * every)
        return replace(self, run=run, time=self.time[::every], position=self.position[::every],
                       road=self.road[::every], road_slope=self.road_slope[::every],
                       road_curvature=self.road_curvature[::every], sample_every=1)


def _road_under_axles(road, position: np.ndarray, run: RunSettings, step: float, every: int):
    """Road elevation, slope and curvature under every axle at the integration steps, (n_time, n_axles) each.

    Where every axle lies a whole number of integration steps behind the front one (``a_i / (v h)``
    an integer to 1e-9, as for the presets at 20 m/s and 0.1 ms), the axles run over the same
    positions and the road is evaluated once on the front axle's path, extended back by the
    largest delay (about ``1 / n_axles`` of the evaluations). The positions of that path differ
    from ``position`` by round-off only, and the road values by 4e-13 of their largest (the
    presets' runs). Otherwise each axle's positions are evaluated.
    """
    n_time, n_axles = position.shape
    delays = np.asarray(position[0, 0] - position[0], dtype=float) / (run.speed * step)
    whole = np.rint(delays)
    if n_axles > 1 and np.all(np.abs(delays - whole) <= 1e-9 * np.maximum(whole, 1.0)) and np.all(whole >= 0):
        shift = whole.astype(int)
        longest = int(shift.max())
        if longest < n_time:
            path = np.empty(n_time + longest)
            path[longest:] = position[:, 0]
            path[:longest] = position[0, 0] - run.speed * step * np.arange(longest, 0, -1)
            values = [np.asarray(a, dtype=float) for a in road.evaluate(path)]
            return tuple(np.stack([a[longest - d:longest - d + n_time] for d in shift], axis=1) for a in values)
    return tuple(np.asarray(a, dtype=float).reshape(position.shape) for a in road.evaluate(position))


def _bytes_per_step(bridge, vehicle) -> int:
    """Peak memory of a simulation per integration step, bytes (an upper estimate).

    The displacements, velocities and accelerations of every DOF, the road
    and contact arrays of every axle and their copies in the result: about
    ``5 (n_bridge + n_vehicle) + 16 n_axles`` float64 numbers (352 for the
    paper's two-axle run, 64 DOFs and 2 axles, whose measured peak is about
    290 per step).
    """
    return 8 * (5 * (int(bridge.n_dofs) + int(vehicle.n_dofs)) + 16 * int(vehicle.n_axles))


def _midspan_rows(bridge, Phi: np.ndarray | None = None):
    """Shape-function row at x = L/2 (dense over free dofs, or projected on Phi)."""
    row = bridge.shape_functions(np.array([0.5 * bridge.length]))[0]
    return row if Phi is None else row @ Phi


def _end_slope_rows(bridge) -> np.ndarray:
    """Rows (2, n_free_dofs) mapping the bridge DOFs to the deck slope w'(0) and w'(L), -."""
    return bridge.shape_functions(np.array([0.0, bridge.length]), derivative=1)


def _end_slope_impulses(setup: _Setup, end_slopes: np.ndarray) -> np.ndarray:
    r"""Sampled impulses of the contact acceleration where a wheel crosses a deck end, m/s^2.

    On the approach the wheel follows the rigid road; on the deck it also
    follows :math:`w(x, t)`, so at a deck end :math:`x_e` (0 or L) its path
    has a kink and the contact velocity jumps by

    .. math:: \Delta\dot u_{cp} = \pm v\, w'(x_e, t_c)
              \qquad (+ \text{ entering at } x_e = 0,\ - \text{ leaving at } x_e = L),

    :math:`t_c` the crossing time.  The acceleration holds
    :math:`\Delta\dot u_{cp}\,\delta(t - t_c)`; sampled, it becomes the
    average over the step that holds :math:`t_c`, shared linearly between
    its two samples (hat-function weights, which keep the impulse's area
    and its centre :math:`t_c`): with :math:`t_k \le t_c < t_{k+1}`,
    :math:`\theta = (t_c - t_k)/\Delta t`,

    .. math:: \ddot u_k \mathrel{+}= (1 - \theta)\,\Delta\dot u_{cp} / \Delta t, \qquad
              \ddot u_{k+1} \mathrel{+}= \theta\,\Delta\dot u_{cp} / \Delta t,

    so :math:`\Delta t\sum_k \ddot u_k` holds the jump exactly.
    :math:`w'(x_e, t_c)` is interpolated linearly between the samples.
    ``end_slopes`` is (n_time, 2): w'(0) and w'(L) at the samples.
    """
    run = setup.run
    h, v, n_time = run.time_step, run.speed, setup.n_time
    impulses = np.zeros((n_time, setup.position.shape[1]))
    for end, (x_end, sign) in enumerate(((0.0, 1.0), (setup.bridge.length, -1.0))):
        for axle in range(setup.position.shape[1]):
            # x_i(t) = -v t_entry + v t - a_i = x_end at t_c
            crossing = run.entry_time + (x_end + float(setup.vehicle.axle_offsets[axle])) / v
            k = int(math.floor(crossing / h + 1e-9))
            theta = min(max(crossing / h - k, 0.0), 1.0)
            if k < 0 or k >= n_time:
                continue
            after = end_slopes[k + 1, end] if k + 1 < n_time else end_slopes[k, end]
            slope = (1.0 - theta) * end_slopes[k, end] + theta * after
            jump = sign * v * slope
            impulses[k, axle] += (1.0 - theta) * jump / h
            if k + 1 < n_time:
                impulses[k + 1, axle] += theta * jump / h
    return impulses


def _result(setup: _Setup, u_v, du_v, ddu_v, u_cp, du_cp, ddu_cp, lam, midspan, midspan_acc,
            end_slopes) -> SimulationResult:
    """The result on the output samples; the deck-end impulses are added there (their sampled form
    depends on the sampling step, :func:`_end_slope_impulses`)."""
    if setup.sample_every > 1:
        every = setup.sample_every
        u_v, du_v, ddu_v, u_cp, du_cp, ddu_cp, lam, midspan, midspan_acc, end_slopes = (
            np.ascontiguousarray(a[::every]) for a in
            (u_v, du_v, ddu_v, u_cp, du_cp, ddu_cp, lam, midspan, midspan_acc, end_slopes))
        setup = setup.sampled()
    ddu_cp = ddu_cp + _end_slope_impulses(setup, end_slopes)
    vehicle, bridge = setup.vehicle, setup.bridge
    static = np.asarray(vehicle.static_axle_loads, dtype=float)
    elongation = np.concatenate([u_v, u_cp], axis=1) @ vehicle.elongation_matrix.T
    return SimulationResult(
        time=setup.time, axle_position=setup.position,
        vehicle_dofs=np.array(vehicle.dof_names, dtype=str),
        vehicle_displacement=u_v, vehicle_velocity=du_v, vehicle_acceleration=ddu_v,
        suspension_names=np.array(vehicle.suspension_names, dtype=str),
        suspension_elongation=elongation,
        contact_force=static[None, :] + lam,
        contact_displacement=u_cp, contact_velocity=du_cp, contact_acceleration=ddu_cp,
        road_elevation=setup.road,
        bridge_midspan_displacement=midspan, bridge_midspan_acceleration=midspan_acc,
        bridge_frequencies=bridge.natural_frequencies(5),
        speed=setup.run.speed, axle_offsets=vehicle.axle_offsets, static_axle_loads=static)


# ---------------------------------------------------------------------------
# Direct (monolithic) Newmark
# ---------------------------------------------------------------------------


def _simulate_direct(setup: _Setup, beta: float, gamma: float, progress) -> SimulationResult:
    bridge, vehicle, run = setup.bridge, setup.vehicle, setup.run
    v, h = run.speed, run.time_step
    n, nb, n_axles, n_time = vehicle.n_dofs, bridge.n_dofs, vehicle.n_axles, setup.n_time
    size = n + nb
    k_t = np.asarray(vehicle.tyre_stiffness, dtype=float)
    c_t = np.asarray(vehicle.tyre_damping, dtype=float)
    static = np.asarray(vehicle.static_axle_loads, dtype=float)
    W_v = np.asarray(vehicle.contact_matrix, dtype=float)

    M = scipy.linalg.block_diag(vehicle.mass_matrix, bridge.mass_matrix)        # Eq. 4
    C0 = scipy.linalg.block_diag(vehicle.damping_matrix, bridge.damping_matrix)
    K0 = scipy.linalg.block_diag(vehicle.stiffness_matrix, bridge.stiffness_matrix)

    rows = [bridge.shape_function_rows(setup.position[:, i]) for i in range(n_axles)]

    def dense(i: int, k: int, which: int) -> np.ndarray:
        dofs, values = rows[i][0][k], rows[i][1 + which][k]
        out = np.zeros(nb)
        active = dofs >= 0
        np.add.at(out, dofs[active], values[active])
        return out

    def system(k: int):
        """C(t_k), K(t_k), f(t_k) of the coupled system (Eq. 3 with Eqs. 5-7)."""
        C, K = C0.copy(), K0.copy()
        f = np.zeros(size)
        for i in range(n_axles):
            e = np.zeros(size)                       # column of W_c = [-W_v; W_b]  (Eq. 3)
            e[:n] = -W_v[:, i]
            e[n:] = dense(i, k, 0)
            d = np.zeros(size)
            d[n:] = dense(i, k, 1)
            C += c_t[i] * np.outer(e, e)
            K += k_t[i] * np.outer(e, e) + c_t[i] * v * np.outer(e, d)
            f -= e * (k_t[i] * setup.road[k, i] + c_t[i] * v * setup.road_slope[k, i])
            f[n:] -= e[n:] * static[i]                # moving static axle load, Eq. 2
        return C, K, f

    u = np.zeros((n_time, size))
    du = np.zeros((n_time, size))
    ddu = np.zeros((n_time, size))
    u[0, :n] = setup.initial_vehicle
    C, K, f = system(0)
    ddu[0] = np.linalg.solve(M, f - C @ du[0] - K @ u[0])
    report_every = max(1, n_time // 100)
    for k in range(n_time - 1):
        C, K, f = system(k + 1)
        u_pred = u[k] + h * du[k] + (0.5 - beta) * h * h * ddu[k]
        du_pred = du[k] + (1.0 - gamma) * h * ddu[k]
        ddu[k + 1] = np.linalg.solve(M + gamma * h * C + beta * h * h * K, f - C @ du_pred - K @ u_pred)
        u[k + 1] = u_pred + beta * h * h * ddu[k + 1]
        du[k + 1] = du_pred + gamma * h * ddu[k + 1]
        if progress is not None and (k + 1) % report_every == 0:
            progress((k + 1) / n_time)

    u_b, du_b, ddu_b = u[:, n:], du[:, n:], ddu[:, n:]
    u_cp = setup.road.copy()
    du_cp = v * setup.road_slope
    ddu_cp = v * v * setup.road_curvature
    for i in range(n_axles):
        dofs, N, dN, d2N = rows[i]
        active = dofs >= 0
        idx = np.where(active, dofs, 0)

        def at(field, values):
            return np.sum(np.where(active, values * np.take_along_axis(field, idx, axis=1), 0.0), axis=1)

        u_cp[:, i] += at(u_b, N)                                              # Eq. 6
        du_cp[:, i] += at(du_b, N) + v * at(u_b, dN)                          # Eq. 7
        ddu_cp[:, i] += at(ddu_b, N) + 2 * v * at(du_b, dN) + v * v * at(u_b, d2N)   # Eq. 8
    u_v, du_v, ddu_v = u[:, :n], du[:, :n], ddu[:, :n]
    lam = k_t * (u_cp - u_v @ W_v) + c_t * (du_cp - du_v @ W_v)              # Eq. 5
    mid = _midspan_rows(bridge)
    if progress is not None:
        progress(1.0)
    return _result(setup, u_v, du_v, ddu_v, u_cp, du_cp, ddu_cp, lam, u_b @ mid, ddu_b @ mid,
                   u_b @ _end_slope_rows(bridge).T)


# ---------------------------------------------------------------------------
# Modal waveform relaxation
# ---------------------------------------------------------------------------


def _trapezoidal_schur(A: np.ndarray, forcing: np.ndarray, x0: np.ndarray, h: float) -> np.ndarray:
    r"""Trapezoidal rule for :math:`\dot x = A x + g(t)` on all samples at once.

    With the complex Schur form :math:`A = Z T Z^H` (T upper triangular) and
    :math:`y = Z^H x`, the trapezoidal step
    :math:`(I - \tfrac{h}{2}T) y_{k+1} = (I + \tfrac{h}{2}T) y_k + \tfrac{h}{2}(b_k + b_{k+1})`
    is solved component by component from the last, each component being a
    first-order recursion run by :func:`scipy.signal.lfilter`.  The rule is
    invariant under the change of variables, so this *is* the trapezoidal
    rule on x (to round-off).

    Parameters
    ----------
    A : ndarray, shape (m, m)
    forcing : ndarray, shape (n_time, m)
        g at the samples.
    x0 : ndarray, shape (m,)
    h : float
        Step, s.

    Returns
    -------
    ndarray, shape (n_time, m)
        x at the samples (real part).
    """
    T, Z = scipy.linalg.schur(A, output="complex")
    b = forcing @ Z.conj()                           # rows are (Z^H g_k)^T
    y0 = Z.conj().T @ x0
    diag = np.diag(T)
    mu = (1.0 + 0.5 * h * diag) / (1.0 - 0.5 * h * diag)
    kappa = (0.5 * h) / (1.0 - 0.5 * h * diag)
    y = np.empty_like(b)
    m = A.shape[0]
    for j in range(m - 1, -1, -1):
        e = b[:, j] + y[:, j + 1:] @ T[j, j + 1:] if j < m - 1 else b[:, j]
        y[:, j] = scipy.signal.lfilter([kappa[j], kappa[j]], [1.0, -mu[j]], e,
                                       zi=np.array([y0[j] - kappa[j] * e[0]]))[0]
    x = (y @ Z.T).real
    x[0] = x0                                        # exactly, not Z Z^H x0
    return x


@dataclass(frozen=True)
class _ModalBridge:
    r"""Trapezoidal recursions of the bridge modes :math:`\ddot q + d\,\dot q + \omega^2 q = g`.

    Each mode's first-order system ``[q, q']' = [[0, 1], [-w^2, -d]] [q, q'] + [0, g]``
    (d = alpha + beta w^2, Rayleigh) is decoupled exactly:

    * under-damped (zeta < 0.9): one complex recursion, ``q = 2 Re y``,
      ``q' = 2 Re(s y)``, ``y' = s y + g / (s - conj(s))``;
    * over-damped (zeta > 1.1): two real recursions on the real eigenvalues;
    * near critical damping (and rigid modes): a unitary triangularisation
      (2x2 complex Schur form), two coupled complex recursions.

    The trapezoidal rule is invariant under these changes of variables, so
    all three give the trapezoidal (Newmark average-acceleration) solution.
    """

    omega: np.ndarray
    d: np.ndarray
    kind: np.ndarray        # 0 under-damped, 1 over-damped, 2 Schur
    s1: np.ndarray          # eigenvalue(s), complex
    s2: np.ndarray
    Z: np.ndarray           # (m, 2, 2) unitary (Schur kind only)
    T12: np.ndarray
    h: float

    @classmethod
    def build(cls, omega: np.ndarray, d: np.ndarray, h: float) -> _ModalBridge:
        # Roots of s^2 + d s + w^2 without cancellation: q = -(d + sqrt(d^2 - 4 w^2))/2, s_small = w^2/q.
        disc = np.sqrt((d * d - 4.0 * omega * omega).astype(complex))
        big = -0.5 * (d + disc)
        safe = np.abs(big) > 0
        small = np.where(safe, omega * omega / np.where(safe, big, 1.0), 0.0)
        zeta = np.divide(d, 2.0 * omega, out=np.full(omega.shape, np.inf), where=omega > 0)
        kind = np.where(zeta < 0.9, 0, np.where(zeta > 1.1, 1, 2))
        kind[omega <= 0] = 2
        # Schur data (all modes; used only where kind == 2).
        norm = np.sqrt(1.0 + np.abs(small) ** 2)
        v1 = np.stack([np.ones_like(small), small], axis=1) / norm[:, None]
        v2 = np.stack([-np.conj(small), np.ones_like(small)], axis=1) / norm[:, None]
        Av2 = np.stack([v2[:, 1], -omega ** 2 * v2[:, 0] - d * v2[:, 1]], axis=1)
        T12 = np.sum(np.conj(v1) * Av2, axis=1)
        T22 = np.sum(np.conj(v2) * Av2, axis=1)
        # Under-damped: s1 = the root with positive imaginary part.
        s1 = np.where(kind == 0, np.where(small.imag >= 0, small, np.conj(small)), small)
        s2 = np.where(kind == 2, T22, big)
        return cls(omega, d, kind, s1, s2, np.stack([v1, v2], axis=2), T12, h)

    def _recursion(self, s, gain, e):
        """y' = s y + gain e, trapezoidal, y(0) = 0; coefficients may be complex."""
        denominator = 1.0 - 0.5 * self.h * s
        mu = (1.0 + 0.5 * self.h * s) / denominator
        c = gain * 0.5 * self.h / denominator
        return scipy.signal.lfilter([c, c], [1.0, -mu], e, zi=np.array([-c * e[0]]))[0]

    def response(self, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Modal q, q' of shape (m, n_w) under modal forces g (m, n_w), zero initial state."""
        q = np.empty_like(g)
        dq = np.empty_like(g)
        lfilter = scipy.signal.lfilter
        h = self.h
        # Row by row (each row stays in cache; whole-array temporaries cost more than the loop).
        under = np.flatnonzero(self.kind == 0)
        if under.size:
            # y' = s y + g / (s - conj s): one complex recursion per mode; q = 2 Re y, q' = 2 Re(s y).
            s = self.s1[under]
            denominator = 1.0 - 0.5 * h * s
            mu = (1.0 + 0.5 * h * s) / denominator
            c = 0.5 * h / denominator / (s - np.conj(s))
            for row, mode in enumerate(under):
                e = g[mode]
                y = lfilter([c[row], c[row]], [1.0, -mu[row]], e, zi=np.array([-c[row] * e[0]]))[0]
                q[mode] = 2.0 * y.real
                dq[mode] = 2.0 * (s[row] * y).real
        over = np.flatnonzero(self.kind == 1)
        if over.size:
            # Two real first-order recursions y_j' = s_j y_j +- g / (s2 - s1), q = y1 + y2,
            # q' = s1 y1 + s2 y2, run as one real biquad: with E_k = g_k + g_{k+1} and
            # sigma = E / ((1 - mu1 z^-1)(1 - mu2 z^-1)), y_j = c_j z^-1 (1 - mu_other z^-1) sigma.
            s1, s2 = self.s1[over].real, self.s2[over].real
            mu1 = (1.0 + 0.5 * h * s1) / (1.0 - 0.5 * h * s1)
            mu2 = (1.0 + 0.5 * h * s2) / (1.0 - 0.5 * h * s2)
            c1 = -0.5 * h / (1.0 - 0.5 * h * s1) / (s2 - s1)
            c2 = 0.5 * h / (1.0 - 0.5 * h * s2) / (s2 - s1)
            # q_k = A sigma_{k-1} + B sigma_{k-2},  q'_k = C sigma_{k-1} + D sigma_{k-2}  (sigma_{-1} = 0)
            A, B = c1 + c2, -(c1 * mu2 + c2 * mu1)
            C, D = s1 * c1 + s2 * c2, -(s1 * c1 * mu2 + s2 * c2 * mu1)
            a1, a2 = -(mu1 + mu2), mu1 * mu2
            n_w = g.shape[1]
            sigma = np.zeros(n_w + 1)
            for row, mode in enumerate(over):
                e = g[mode]
                sigma[2:] = lfilter([1.0], [1.0, a1[row], a2[row]], e[:-1] + e[1:])
                previous, before = sigma[1:], sigma[:-1]
                q[mode] = A[row] * previous + B[row] * before
                dq[mode] = C[row] * previous + D[row] * before
        for mode in np.flatnonzero(self.kind == 2):
            Z = self.Z[mode]
            e = g[mode]
            y2 = self._recursion(self.s2[mode], np.conj(Z[1, 1]), e)
            y1 = self._recursion(self.s1[mode], 1.0, np.conj(Z[1, 0]) * e + self.T12[mode] * y2)
            q[mode] = (Z[0, 0] * y1 + Z[0, 1] * y2).real
            dq[mode] = (Z[1, 0] * y1 + Z[1, 1] * y2).real
        return q, dq


@dataclass(frozen=True)
class _AxleModalRows:
    """Modal shape values of one axle on the samples first..stop-1 where it is on the bridge.

    ``S0, S1, S2`` are :math:`N^{(d)}(x_i(t_k))\\,\\Phi`, stored transposed, (m, n_on).
    """
    first: int
    stop: int
    S0: np.ndarray
    S1: np.ndarray
    S2: np.ndarray

    @classmethod
    def build(cls, bridge, Phi: np.ndarray, x: np.ndarray) -> _AxleModalRows:
        on = np.flatnonzero((x >= 0.0) & (x <= bridge.length))     # contiguous: x_i(t) increases
        m = Phi.shape[1]
        if on.size == 0:
            empty = np.zeros((m, 0))
            return cls(0, 0, empty, empty, empty)
        first, stop = int(on[0]), int(on[-1]) + 1
        dofs, N, dN, d2N = bridge.shape_function_rows(x[first:stop])
        count = stop - first
        active = dofs >= 0
        columns = np.where(active, dofs, 0).ravel()
        indptr = np.arange(0, 4 * count + 1, 4)
        out = []
        for values in (N, dN, d2N):                          # S = sum_j N_j(x) Phi[dof_j, :]
            rows = scipy.sparse.csr_matrix((np.where(active, values, 0.0).ravel(), columns, indptr),
                                           shape=(count, Phi.shape[0]))
            out.append(np.ascontiguousarray((rows @ Phi).T))
        return cls(first, stop, *out)


def _simulate_modal(setup: _Setup, bridge_modes, tolerance: float, max_iterations: int,
                    progress) -> tuple[SimulationResult | None, int, float]:
    bridge, vehicle, run = setup.bridge, setup.vehicle, setup.run
    v, h = run.speed, run.time_step
    n, n_axles, n_time = vehicle.n_dofs, vehicle.n_axles, setup.n_time
    k_t = np.asarray(vehicle.tyre_stiffness, dtype=float)
    c_t = np.asarray(vehicle.tyre_damping, dtype=float)
    static = np.asarray(vehicle.static_axle_loads, dtype=float)
    W_v = np.asarray(vehicle.contact_matrix, dtype=float)

    # Bridge in modal coordinates (Eq. 2 with u_b = Phi q, Phi^T m_b Phi = I):
    # q'' + (alpha + beta w^2) q' + w^2 q = Phi^T W_b f  -- Rayleigh damping is diagonal in the modes.
    omega, Phi = bridge.modes(bridge_modes)
    alpha, beta_r = bridge.rayleigh_coefficients
    d = alpha + beta_r * omega ** 2
    modal = _ModalBridge.build(omega, d, h)
    axles = [_AxleModalRows.build(bridge, Phi, setup.position[:, i]) for i in range(n_axles)]
    loaded = [rows for rows in axles if rows.stop > rows.first]
    if loaded:
        # Window of samples in which the bridge carries a load; before it the bridge state is zero.
        start = max(min(rows.first for rows in loaded) - 1, 0)
        last = max(rows.stop for rows in loaded) - 1
    else:
        start = last = n_time - 1

    def bridge_response(lam: np.ndarray, stop: int):
        """Modal q, q' (m, stop + 1 - start) under the forces -(static + lambda) on the bridge."""
        g = np.zeros((omega.size, stop + 1 - start))
        for i, rows in enumerate(axles):
            hi = min(rows.stop, stop + 1)
            if hi <= rows.first:
                continue
            g[:, rows.first - start:hi - start] -= rows.S0[:, :hi - rows.first] * (
                static[i] + lam[rows.first:hi, i])
        q, dq = modal.response(g)
        return g, q, dq

    def contact_motion(q: np.ndarray, dq: np.ndarray, stop: int):
        """u_cp, du_cp on samples start..stop (Eqs. 6-7)."""
        u_cp = setup.road[start:stop + 1].copy()
        du_cp = v * setup.road_slope[start:stop + 1]
        for i, rows in enumerate(axles):
            hi = min(rows.stop, stop + 1)
            if hi <= rows.first:
                continue
            local = slice(rows.first - start, hi - start)
            count = hi - rows.first
            u_cp[local, i] += np.einsum("mk,mk->k", rows.S0[:, :count], q[:, local])                     # Eq. 6
            du_cp[local, i] += (np.einsum("mk,mk->k", rows.S0[:, :count], dq[:, local])
                                + v * np.einsum("mk,mk->k", rows.S1[:, :count], q[:, local]))            # Eq. 7
        return u_cp, du_cp

    # Vehicle on a prescribed contact-point motion: first-order form x = [u_v; du_v].
    if n > 0:
        M_inv = np.linalg.inv(vehicle.mass_matrix)
        A = np.block([[np.zeros((n, n)), np.eye(n)],
                      [-M_inv @ vehicle.coupled_stiffness, -M_inv @ vehicle.coupled_damping]])
        force_map = (M_inv @ W_v).T                       # rows: tyre i -> accelerations of the dofs

    def vehicle_response(u_cp: np.ndarray, du_cp: np.ndarray, x0: np.ndarray):
        """u_v, du_v, lambda on the samples of u_cp, from the state x0 at the first of them."""
        if n == 0:
            empty = np.zeros((u_cp.shape[0], 0))
            return empty, empty, np.zeros_like(u_cp)
        forcing = np.zeros((u_cp.shape[0], 2 * n))
        forcing[:, n:] = (k_t * u_cp + c_t * du_cp) @ force_map        # M^-1 W_v (k u_cp + c du_cp)
        x = _trapezoidal_schur(A, forcing, x0, h)
        u_v, du_v = x[:, :n], x[:, n:]
        lam = k_t * (u_cp - u_v @ W_v) + c_t * (du_cp - du_v @ W_v)                                    # Eq. 5
        return u_v, du_v, lam

    # 1. Vehicle over the whole record on a rigid bridge (the road alone); exact before `start`.
    x_initial = np.concatenate([setup.initial_vehicle, np.zeros(n)])
    u_v, du_v, lam = vehicle_response(setup.road, v * setup.road_slope, x_initial)
    x_start = np.concatenate([u_v[start], du_v[start]]) if n > 0 else x_initial
    converged = n == 0 or not loaded
    # 2. Waveform relaxation (block Gauss-Seidel) on the loaded window start..last.
    window = slice(start, last + 1)
    lam_window = lam[window]
    first_change = None
    iterations, change = 0, 0.0
    for iterations in range(1, max_iterations + 1):
        if converged:
            break
        full = np.zeros((last + 1, n_axles))
        full[window] = lam_window
        _, q, dq = bridge_response(full, last)
        u_cp, du_cp = contact_motion(q, dq, last)
        _, _, lam_new = vehicle_response(u_cp, du_cp, x_start)
        scale = max(float(np.max(np.abs(static + lam_new))), float(np.max(np.abs(static))), 1e-300)
        change = float(np.max(np.abs(lam_new - lam_window))) / scale
        lam_window = lam_new
        if not math.isfinite(change) or (first_change is not None and change > 1e3 * first_change):
            break                                       # diverging: stop early, fall back to direct
        if change <= tolerance:
            converged = True
            break
        first_change = change if first_change is None else first_change
        if progress is not None and first_change > tolerance and change > 0:
            done = math.log(first_change / change) / math.log(first_change / tolerance)
            progress(min(max(done, 0.0), 0.95))
    if not converged:
        return None, iterations, change
    lam[window] = lam_window

    # 3. Final pass start..end: bridge under the converged forces (with the free vibration after the
    #    vehicle has left), contact-point motion, and the vehicle on that motion.
    end = n_time - 1
    g, q, dq = bridge_response(lam, end)
    u_cp_tail, du_cp_tail = contact_motion(q, dq, end)
    u_v_tail, du_v_tail, lam_tail = vehicle_response(u_cp_tail, du_cp_tail, x_start)
    u_cp = setup.road.copy()
    du_cp = v * setup.road_slope
    u_cp[start:], du_cp[start:], lam[start:] = u_cp_tail, du_cp_tail, lam_tail
    if n > 0:
        u_v[start:], du_v[start:] = u_v_tail, du_v_tail
        ddu_v = (lam @ W_v.T - du_v @ vehicle.damping_matrix.T - u_v @ vehicle.stiffness_matrix.T) @ M_inv.T  # Eq. 1
    else:
        ddu_v = np.zeros((n_time, 0))
    # Bridge modal accelerations from the modal equations at every sample, with the forces that drove
    # the bridge (the converged ones; the vehicle's newest lambda differs by less than the tolerance).
    ddq = g - d[:, None] * dq - (omega ** 2)[:, None] * q
    ddu_cp = v * v * setup.road_curvature
    for i, rows in enumerate(axles):
        if rows.stop > rows.first:
            local = slice(rows.first - start, rows.stop - start)
            ddu_cp[rows.first:rows.stop, i] += (
                np.einsum("mk,mk->k", rows.S0, ddq[:, local])
                + 2 * v * np.einsum("mk,mk->k", rows.S1, dq[:, local])
                + v * v * np.einsum("mk,mk->k", rows.S2, q[:, local]))                                 # Eq. 8
    end_slopes = np.zeros((n_time, 2))
    end_slopes[start:] = (_end_slope_rows(bridge) @ Phi @ q).T
    mid = _midspan_rows(bridge, Phi)
    midspan = np.zeros(n_time)
    midspan_acc = np.zeros(n_time)
    midspan[start:] = mid @ q
    midspan_acc[start:] = mid @ ddq
    if progress is not None:
        progress(1.0)
    return (_result(setup, u_v, du_v, ddu_v, u_cp, du_cp, ddu_cp, lam, midspan, midspan_acc, end_slopes),
            iterations, change)
