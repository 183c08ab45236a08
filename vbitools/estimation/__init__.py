"""Estimators of the unknown contact-point accelerations (paper §3.3, Eqs. 30-35).

One interface, :func:`estimate`, one result type, :class:`EstimationResult`,
and a registry of estimators by name (:func:`estimator_names`,
:func:`get_estimator`, :func:`register_estimator`); the registered
estimators, each with its one-line summary, are listed below the modules
(read from the registry when the package is imported).

The modules, one concern each: :mod:`~vbitools.estimation.covariances`
(checked covariance matrices, the Joseph step), :mod:`~.problem` (the
checked problem of one record, :class:`StateSpaceProblem`), :mod:`~.augmented`
(the augmented model of Eqs. 31-33), :mod:`~.kalman` (the filter),
:mod:`~.steady` (the Riccati equation), :mod:`~.smoother`, :mod:`~.tuning`
(maximum-likelihood Q_u), :mod:`~.diagnostics` (warnings),
:mod:`~.recursion`, :mod:`~.registry`, and the modules that register the
estimators (every public module of the package is imported, so each is found
without a list). The building blocks are public for step-by-step use.

References
----------
.. [1] E. Lourens et al., "An augmented Kalman filter for force
   identification in structural dynamics", MSSP 27 (2012) 446-460.
.. [2] H. E. Rauch, F. Tung and C. T. Striebel, AIAA Journal 3(8) (1965).
"""

from __future__ import annotations

import importlib
import pkgutil

from vbitools.estimation.augmented import AugmentedModel, augmented_model, detectability, system_matrices
from vbitools.estimation.covariances import covariance_matrix, measurement_covariance_from_std
from vbitools.estimation.diagnostics import (
    RINGING_LIMIT,
    RINGING_RADIUS,
    RingingWarning,
    filter_poles,
    ringing_energy,
    warn_if_ringing,
    warn_if_ringing_estimate,
)
from vbitools.estimation.kalman import ForwardPass, kalman_filter, predict, steady_state_filter, update
from vbitools.estimation.problem import StateSpaceProblem, state_space_problem
from vbitools.estimation.recursion import linear_recursion
from vbitools.estimation.registry import (
    ESTIMATORS,
    KALMAN_SETTINGS,
    Crossing,
    Estimator,
    Setting,
    check_settings,
    estimate,
    estimator_names,
    get_estimator,
    register_estimator,
)
from vbitools.estimation.result import EstimationResult
from vbitools.estimation.smoother import SmoothedPass, rts_smoother
from vbitools.estimation.steady import SteadyState, steady_state
from vbitools.estimation.tuning import InputVarianceSearch, tune_input_variance

__all__ = [
    "estimate",
    "EstimationResult",
    "ESTIMATORS",
    "Estimator",
    "Setting",
    "Crossing",
    "KALMAN_SETTINGS",
    "register_estimator",
    "get_estimator",
    "estimator_names",
    "check_settings",
    "StateSpaceProblem",
    "state_space_problem",
    "AugmentedModel",
    "augmented_model",
    "system_matrices",
    "predict",
    "update",
    "ForwardPass",
    "kalman_filter",
    "SteadyState",
    "steady_state",
    "steady_state_filter",
    "detectability",
    "filter_poles",
    "warn_if_ringing",
    "warn_if_ringing_estimate",
    "ringing_energy",
    "RINGING_LIMIT",
    "RingingWarning",
    "RINGING_RADIUS",
    "linear_recursion",
    "SmoothedPass",
    "rts_smoother",
    "InputVarianceSearch",
    "covariance_matrix",
    "measurement_covariance_from_std",
    "tune_input_variance",
]

def _import_estimator_modules() -> None:
    """Import every public module of this package, so that the estimators they register are known.

    No list to keep: a new module of this folder that calls
    :func:`register_estimator` is found without being named anywhere. The
    modules are imported in sorted order; the estimators are listed by their
    ``order`` (:attr:`Estimator.order`), not by the import order. Private
    modules (``_name``) are helpers, imported by the modules that use them;
    heavy optional packages (CasADi) are imported inside functions, so this
    import stays light.
    """
    names = sorted(info.name for info in pkgutil.iter_modules(__path__, prefix=f"{__name__}."))
    for name in names:
        if not name.rpartition(".")[2].startswith("_"):
            importlib.import_module(name)


_import_estimator_modules()

if __doc__ is not None:   # python -OO drops docstrings
    _head, _references, _tail = __doc__.partition("\nReferences\n")
    __doc__ = (_head + "\nThe registered estimators:\n\n"
               + "".join(f"``{name!r}``\n    {estimator.summary}.\n" for name, estimator in ESTIMATORS.items())
               + _references + _tail)
    del _head, _references, _tail
