"""Tuning the noise covariances of the augmented Kalman filter.

The three covariances of the paper are

* :math:`\\mathbf Q_x` -- process noise on the vehicle states (Eq. 28),
* :math:`\\mathbf Q_u` -- random-walk increment of the unknown input,
  the contact-point acceleration (Eq. 30), (m/s^2)^2 per sample,
* :math:`\\mathbf R` -- measurement noise (Eq. 29), in the output units
  squared.

Each is given as a scalar (that times the identity), a 1-D array (the
diagonal) or a full symmetric positive semi-definite matrix.
:math:`\\mathbf R` can also be built from the sensor noise standard
deviations (:func:`vbitools.estimation.covariances.measurement_covariance_from_std`), and
:math:`\\mathbf Q_u` can be chosen automatically by maximising the
innovation log-likelihood (:func:`tune_input_variance`).

References
----------
.. [1] E. Lourens, E. Reynders, G. De Roeck, G. Degrande and G. Lombaert,
   "An augmented Kalman filter for force identification in structural
   dynamics", Mechanical Systems and Signal Processing 27 (2012) 446-460.
.. [2] D. Simon, *Optimal State Estimation*, Wiley, 2006, §10.4 (the
   innovation likelihood) and §10.5 (tuning).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from vbitools.errors import EstimationError, ParameterError
from vbitools.estimation.kalman import kalman_filter
from vbitools.estimation.steady import steady_state
from vbitools.progress import report

__all__ = [
    "InputVarianceSearch",
    "TuningBoundaryWarning",
    "tune_input_variance",
    "DEFAULT_INPUT_VARIANCE_GRID",
]

#: Log-spaced candidates of the auto search, (input unit)^2 per sample: one per
#: decade from 1e-10 to 1e6 (m/s^2)^2 covers contact-point accelerations sampled
#: from 10 Hz to 10 kHz on any ISO 8608 road class.
DEFAULT_INPUT_VARIANCE_GRID: tuple[float, ...] = tuple(float(v) for v in np.logspace(-10, 6, 17))

#: Convergence tolerance of the covariances in the search's filters (the steady-state prior and
#: the filter's own transient), unit-free as in :func:`vbitools.estimation.steady.steady_state`.
#: The estimate itself is computed at the filter's default (1e-15); at 1e-10 the search's
#: log-likelihoods differ from those by less than 1e-9 of their value and the chosen Q_u
#: by less than 1e-8 relative on the paper's two-axle truck (noise-free and 2 % noise), at a
#: third to a fifth of the time.
SEARCH_TOLERANCE = 1e-10


@dataclass(frozen=True)
class InputVarianceSearch:
    """Record of the automatic :math:`\\mathbf Q_u` search.

    Parameters
    ----------
    grid : ndarray
        Candidate input variances tried first, (input unit)^2 per sample.
    grid_log_likelihoods : ndarray
        Innovation log-likelihood at each candidate (-inf where the filter
        failed).
    best : float
        Chosen scalar input variance :math:`q` (:math:`\\mathbf Q_u =
        q\\mathbf I`), (input unit)^2 per sample.
    best_log_likelihood : float
        Log-likelihood at ``best``.
    evaluations : int
        Number of filter runs.
    """

    grid: np.ndarray
    grid_log_likelihoods: np.ndarray
    best: float
    best_log_likelihood: float
    evaluations: int


class TuningBoundaryWarning(UserWarning):
    """The automatic input variance is not determined by the record (see :func:`tune_input_variance`)."""


def _warn_if_undetermined(candidates: np.ndarray, values: np.ndarray, best: float, xatol: float) -> None:
    """Warn when the likelihood is flat or its maximum lies on an end of the search range."""
    finite = values[np.isfinite(values)]
    span = f"{candidates[0]:.3g} to {candidates[-1]:.3g} (input unit)^2 per sample"
    advice = ("give input_variance explicitly (e.g. estimator.input_variance in the scenario), "
              "or use a longer record with fewer missing samples")
    if finite.size and finite.max() - finite.min() <= 1e-9 * max(1.0, abs(float(finite.max()))):
        warnings.warn(f"auto input_variance: the innovation likelihood is the same for every value from {span}, "
                      f"so the record says nothing about it (all samples missing?); the result "
                      f"{best:.3g} is arbitrary; {advice}", TuningBoundaryWarning, stacklevel=3)
        return
    for end, name, hint in ((candidates[0], "lower", "a smooth road or a very short record?"),
                            (candidates[-1], "upper", "a very rough road, a coarse time step, or a "
                                                      "measurement variance far too small?")):
        if abs(np.log10(best) - np.log10(end)) <= max(xatol, 1e-12):
            warnings.warn(f"auto input_variance ended on the {name} end of its search range ({span}) at "
                          f"{best:.3g}: the maximum likelihood lies outside the range ({hint}), so the "
                          f"estimate is not tuned; {advice}, or widen the grid", TuningBoundaryWarning,
                          stacklevel=3)
            return


#: Stage name of the progress reports (:mod:`vbitools.progress`).
_STAGE = "auto input_variance"
#: Typical filter runs of the bounded refinement (two grid intervals to 0.01 decades: 8-9 measured).
_REFINE_EVALUATIONS = 9


def tune_input_variance(model_builder, measurements, *, x0=None, P0=None,
                        grid: Sequence[float] = DEFAULT_INPUT_VARIANCE_GRID,
                        refine: bool = True, xatol: float = 0.01) -> InputVarianceSearch:
    """Choose :math:`\\mathbf Q_u = q\\mathbf I` by maximum innovation likelihood.

    The search has two stages:

    1. evaluate the innovation log-likelihood :math:`\\ell(q)` of the
       time-varying augmented Kalman filter at every ``grid`` value (its
       covariances converged to :data:`SEARCH_TOLERANCE`);
    2. refine with :func:`scipy.optimize.minimize_scalar` (bounded, on
       :math:`\\log_{10} q`) between the grid neighbours of the best grid
       point, to ``xatol`` decades.

    .. math::

        \\ell(q) = -\\tfrac12 \\sum_k \\left( m_k \\log 2\\pi
        + \\log\\det \\mathbf S_k(q) + \\mathbf e_k^T \\mathbf S_k(q)^{-1} \\mathbf e_k \\right)

    Parameters
    ----------
    model_builder : callable
        ``model_builder(q) -> AugmentedModel`` for a scalar input variance
        ``q``, (input unit)^2 per sample.
    measurements : ndarray, shape (n_time, n_outputs)
        Measurements, output units; NaN marks missing samples.
    x0, P0 : ndarray, optional
        Prior mean and covariance of the augmented state, passed to
        :func:`vbitools.estimation.kalman.kalman_filter`.
    grid : sequence of float
        Positive candidates, (input unit)^2 per sample.
    refine : bool
        Run the bounded scalar refinement.
    xatol : float
        Refinement tolerance in decades of :math:`q`.

    Returns
    -------
    InputVarianceSearch

    Warns
    -----
    TuningBoundaryWarning
        When the likelihood is the same for every candidate (an all-NaN
        record) or its maximum is within ``xatol`` decades of an end of
        ``grid`` (a smooth road or a short record at the lower end): the
        record then does not determine :math:`q`, and the message says
        what to do.

    References
    ----------
    .. [1] D. Simon, *Optimal State Estimation*, Wiley, 2006, §10.5.
    """
    from scipy.optimize import minimize_scalar

    candidates = np.array(sorted(float(q) for q in grid), dtype=float)
    if candidates.size < 2 or not np.all(np.isfinite(candidates)) or np.any(candidates <= 0):
        raise ParameterError(f"grid must hold at least two positive finite variances, got {grid!r} (input unit)^2")
    evaluations = 0
    # Progress: the grid, then the refinement (bounded Brent search: about this many filter runs).
    expected = candidates.size + (_REFINE_EVALUATIONS if refine else 0)
    report(_STAGE, 0.0)

    def log_likelihood(q: float) -> float:
        nonlocal evaluations
        evaluations += 1
        try:
            model = model_builder(q)
            prior = steady_state(model, tolerance=SEARCH_TOLERANCE).predicted_covariance if P0 is None else P0
            return kalman_filter(model, measurements, x0=x0, P0=prior, tolerance=SEARCH_TOLERANCE).log_likelihood
        except ParameterError:
            raise   # a bad argument (x0, P0, measurements) is the same for every candidate: say it
        except (np.linalg.LinAlgError, ValueError, FloatingPointError):
            return -np.inf
        finally:
            report(_STAGE, min(evaluations / expected, 0.99))

    values = np.array([log_likelihood(q) for q in candidates])
    if not np.any(np.isfinite(values)):
        raise EstimationError("auto input_variance: the filter failed for every grid value; "
                              "give input_variance explicitly")
    best_index = int(np.argmax(values))
    best, best_value = float(candidates[best_index]), float(values[best_index])
    if refine:
        low = np.log10(candidates[max(best_index - 1, 0)])
        high = np.log10(candidates[min(best_index + 1, candidates.size - 1)])
        outcome = minimize_scalar(lambda exponent: -log_likelihood(10.0**exponent),
                                  bounds=(low, high), method="bounded", options={"xatol": xatol})
        if np.isfinite(outcome.fun) and -outcome.fun > best_value:
            best, best_value = float(10.0**outcome.x), float(-outcome.fun)
    report(_STAGE, 1.0)
    _warn_if_undetermined(candidates, values, best, xatol)
    return InputVarianceSearch(grid=candidates, grid_log_likelihoods=values, best=best,
                               best_log_likelihood=best_value, evaluations=evaluations)
