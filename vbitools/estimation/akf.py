"""The augmented Kalman filter family as registered estimators: ``akf``, ``akf-steady``, ``aks``.

``"akf"``
    time-varying augmented Kalman filter (Eqs. 34-35, Joseph form);
``"akf-steady"``
    steady-state augmented Kalman filter (gain from the algebraic Riccati
    equation);
``"aks"``
    augmented Kalman smoother (Rauch--Tung--Striebel), offline.

:func:`kalman_setup` turns the settings shared by every Kalman-type
estimator (``input_variance`` including ``"auto"``, ``state_variance``,
``measurement_variance`` or ``measurement_std``, ``x0``, ``P0``) into the
augmented model and its prior; the moving-horizon estimator uses it too, so
that both solve the same estimation problem.

References
----------
.. [1] E. Lourens et al., "An augmented Kalman filter for force
   identification in structural dynamics", MSSP 27 (2012) 446-460.
.. [2] H. E. Rauch, F. Tung and C. T. Striebel, AIAA Journal 3(8) (1965).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from vbitools.errors import ParameterError
from vbitools.estimation.augmented import AugmentedModel, augmented_model
from vbitools.estimation.kalman import ForwardPass, kalman_filter, steady_state_filter
from vbitools.estimation.problem import StateSpaceProblem, state_space_problem
from vbitools.estimation.registry import KALMAN_SETTINGS, register_estimator
from vbitools.estimation.result import EstimationResult, sample_times
from vbitools.estimation.smoother import rts_smoother
from vbitools.estimation.steady import steady_state
from vbitools.estimation.tuning import tune_input_variance

__all__ = ["KalmanSetup", "kalman_setup", "result_from_estimates"]


#: The augmented estimation problem of one record (Eqs. 30-33) and its prior: a
#: :class:`vbitools.estimation.problem.StateSpaceProblem` with its ``model``,
#: ``x0``, ``P0`` and ``steady`` set (this name is kept for one release).
KalmanSetup = StateSpaceProblem


def kalman_setup(system, measurements, *, input_variance, state_variance=0.0, measurement_variance=None,
                 measurement_std=None, x0=None, P0=None, need_steady: bool = False) -> StateSpaceProblem:
    """Build the augmented model and prior of a record from the Kalman settings.

    Parameters
    ----------
    system : control.StateSpace or tuple of array_like
        Discrete system (A, B, C, D).
    measurements : array_like, shape (n_time, n_outputs)
        Measurements, output units; NaN marks missing samples.
    input_variance : float, array_like or "auto"
        :math:`\\mathbf Q_u`, (input unit)^2 per sample; ``"auto"``
        maximises the innovation likelihood (:func:`tune_input_variance`).
    state_variance : float or array_like
        :math:`\\mathbf Q_x`, (state unit)^2.
    measurement_variance : float or array_like, optional
        :math:`\\mathbf R`, (output unit)^2.
    measurement_std : float or array_like, optional
        Sensor noise std per channel (output units), giving
        :math:`\\mathbf R = \\operatorname{diag}(\\sigma^2)`; give exactly one
        of the two.
    x0, P0 : array_like, optional
        Prior mean and covariance of the augmented state at sample 0.
    need_steady : bool
        The steady state is required (the steady-state filter): an error if
        it does not exist, even with a given P0.

    Returns
    -------
    StateSpaceProblem
        With the augmented ``model``, ``Q_u``, ``x0``, ``P0`` and ``steady`` set.
    """
    if input_variance is None:
        raise ParameterError("input_variance is required: a number, an array ((input unit)^2 per sample) or 'auto'")
    problem = state_space_problem(system, measurements, state_variance=state_variance,
                                  measurement_variance=measurement_variance, measurement_std=measurement_std)
    measurement_variance, y = problem.R, problem.y
    details: dict = {}
    if isinstance(input_variance, str):
        if input_variance != "auto":
            raise ParameterError(f"input_variance must be a number, an array or 'auto', got {input_variance!r}")

        def builder(q: float) -> AugmentedModel:
            return augmented_model(system, input_variance=q, state_variance=state_variance,
                                   measurement_variance=measurement_variance, check=False)

        search = tune_input_variance(builder, y, x0=x0, P0=P0)
        details["input_variance_search"] = search
        input_variance = search.best
    model = augmented_model(system, input_variance=input_variance, state_variance=state_variance,
                            measurement_variance=measurement_variance)
    # The steady state gives the default prior; without a
    # given P0 an undetectable model is an error (no prior), with one it is not.
    if need_steady or P0 is None:
        steady = steady_state(model)
        if P0 is None:
            P0 = steady.predicted_covariance
    else:
        try:
            steady = steady_state(model)
        except ValueError:
            steady = None
    return dataclasses.replace(problem, Q_u=model.input_variance, model=model, steady=steady, details=details,
                               x0=None if x0 is None else np.asarray(x0, dtype=float), P0=np.asarray(P0, dtype=float))


def result_from_estimates(setup: StateSpaceProblem, estimates: np.ndarray, std: np.ndarray, *, method: str, time,
                          innovations: np.ndarray, log_likelihood: float, details: dict | None = None
                          ) -> EstimationResult:
    """Wrap augmented-state estimates of a :class:`~vbitools.estimation.problem.StateSpaceProblem` into an :class:`EstimationResult`.

    Parameters
    ----------
    setup : StateSpaceProblem
        The problem that was solved.
    estimates, std : ndarray, shape (n_time, n_augmented)
        Augmented state estimates and their posterior std (NaN where none).
    method : str
        Registry name.
    time : array_like or None
        Sample times, s (default ``k * dt``).
    innovations : ndarray, shape (n_time, n_outputs)
        Innovations (or output residuals), output units.
    log_likelihood : float
        Log-likelihood (NaN where not defined).
    details : dict, optional
        Extra records, merged with the setup's.
    """
    model = setup.model
    n_time = estimates.shape[0]
    time = sample_times(time, n_time, model.dt)
    ns = model.n_states
    return EstimationResult(
        time=time, input_estimate=estimates[:, ns:], input_std=std[:, ns:], states=estimates[:, :ns],
        state_std=std[:, :ns], innovations=innovations, log_likelihood=log_likelihood,
        input_names=model.input_names, state_names=model.state_names, output_names=model.output_names,
        method=method, state_variance=model.state_variance, input_variance=model.input_variance,
        measurement_variance=model.R, details={**setup.details, **(details or {})})


def _forward_result(setup: StateSpaceProblem, forward: ForwardPass, estimates, std, *, method, time, details=None):
    return result_from_estimates(setup, estimates, std, method=method, time=time,
                                 innovations=forward.innovations, log_likelihood=forward.log_likelihood,
                                 details={"converged_at": forward.converged_at, **(details or {})})


@register_estimator("akf", summary="augmented Kalman filter (Eqs. 30-35), time-varying gain, Joseph form",
                    settings=KALMAN_SETTINGS, order=10)
def augmented_kalman_filter(system, measurements, *, time=None, crossing=None, **settings) -> EstimationResult:
    """Time-varying augmented Kalman filter (Eqs. 34-35): :math:`\\hat{\\mathbf x}^a_{k|k}`.

    Parameters
    ----------
    system : control.StateSpace or tuple of array_like
        Discrete system (A, B, C, D).
    measurements : array_like, shape (n_time, n_outputs)
        Measurements; NaN marks missing samples.
    time : array_like, optional
        Sample times, s.
    crossing : Crossing, optional
        Not used.
    **settings
        :data:`vbitools.estimation.registry.KALMAN_SETTINGS`.
    """
    setup = kalman_setup(system, measurements, **settings)
    forward = kalman_filter(setup.model, setup.measurements, x0=setup.x0, P0=setup.P0)
    return _forward_result(setup, forward, forward.filtered_states, forward.filtered_std, method="akf", time=time)


@register_estimator("akf-steady", summary="steady-state augmented Kalman filter (gain from the Riccati equation)",
                    settings=KALMAN_SETTINGS, order=11)
def steady_augmented_kalman_filter(system, measurements, *, time=None, crossing=None,
                                   **settings) -> EstimationResult:
    """Steady-state augmented Kalman filter: the stationary gain at every sample.

    Parameters
    ----------
    system : control.StateSpace or tuple of array_like
        Discrete system (A, B, C, D).
    measurements : array_like, shape (n_time, n_outputs)
        Measurements; NaN marks missing samples.
    time : array_like, optional
        Sample times, s.
    crossing : Crossing, optional
        Not used.
    **settings
        :data:`vbitools.estimation.registry.KALMAN_SETTINGS` (``P0`` is not used).
    """
    setup = kalman_setup(system, measurements, need_steady=True, **settings)
    forward = steady_state_filter(setup.model, setup.measurements, x0=setup.x0, steady=setup.steady)
    return _forward_result(setup, forward, forward.filtered_states, forward.filtered_std, method="akf-steady",
                           time=time, details={"steady_state": setup.steady})


@register_estimator("aks", summary="augmented Kalman smoother (Rauch-Tung-Striebel), offline",
                    settings=KALMAN_SETTINGS, offline=True, order=12)
def augmented_kalman_smoother(system, measurements, *, time=None, crossing=None, **settings) -> EstimationResult:
    """Augmented Kalman filter followed by the RTS backward pass: :math:`\\hat{\\mathbf x}^a_{k|N}`.

    Parameters
    ----------
    system : control.StateSpace or tuple of array_like
        Discrete system (A, B, C, D).
    measurements : array_like, shape (n_time, n_outputs)
        Measurements; NaN marks missing samples.
    time : array_like, optional
        Sample times, s.
    crossing : Crossing, optional
        Not used.
    **settings
        :data:`vbitools.estimation.registry.KALMAN_SETTINGS`.
    """
    setup = kalman_setup(system, measurements, **settings)
    forward = kalman_filter(setup.model, setup.measurements, x0=setup.x0, P0=setup.P0)
    smoothed = rts_smoother(setup.model, forward)
    return _forward_result(setup, forward, smoothed.smoothed_states, smoothed.smoothed_std, method="aks",
                           time=time)
