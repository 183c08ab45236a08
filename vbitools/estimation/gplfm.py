"""Gaussian-process latent force model: ``gplfm`` (filter) and ``gplfm-smoother``.

Each unknown input (contact-point acceleration) is a stationary Gaussian
process with a Matérn covariance,

.. math::

    k_{3/2}(\\tau) = \\sigma^2\\left(1 + \\lambda|\\tau|\\right)e^{-\\lambda|\\tau|},\\ \\lambda = \\frac{\\sqrt 3}{\\ell};
    \\qquad
    k_{5/2}(\\tau) = \\sigma^2\\left(1 + \\lambda|\\tau| + \\tfrac13\\lambda^2\\tau^2\\right)e^{-\\lambda|\\tau|},\\
    \\lambda = \\frac{\\sqrt 5}{\\ell},

with length scale :math:`\\ell` (s) and variance :math:`\\sigma^2` ((m/s^2)^2).
Both are the stationary solution of a linear stochastic differential
equation :math:`\\dot{\\mathbf z} = \\mathbf F_c\\mathbf z + \\mathbf L w(t)`,
:math:`u = \\mathbf h\\mathbf z` (Hartikainen & Särkkä 2010):

.. math::

    \\nu = \\tfrac32:\\ \\mathbf F_c = \\begin{bmatrix}0 & 1\\\\ -\\lambda^2 & -2\\lambda\\end{bmatrix},\\
    q_c = 4\\lambda^3\\sigma^2;\\qquad
    \\nu = \\tfrac52:\\ \\mathbf F_c = \\begin{bmatrix}0&1&0\\\\0&0&1\\\\-\\lambda^3&-3\\lambda^2&-3\\lambda\\end{bmatrix},\\
    q_c = \\tfrac{16}{3}\\lambda^5\\sigma^2,

:math:`\\mathbf h = [1, 0, \\dots]`, white noise :math:`w` of spectral density
:math:`q_c`. Sampled exactly at the time step Δt:
:math:`\\boldsymbol\\Phi = e^{\\mathbf F_c\\Delta t}`,
:math:`\\mathbf Q_z = \\mathbf P_\\infty - \\boldsymbol\\Phi\\mathbf P_\\infty\\boldsymbol\\Phi^T`
with the stationary covariance :math:`\\mathbf P_\\infty` of the SDE. The
latent states of every input are appended to the vehicle model
(Nayek, Chakraborty & Narasimhan 2019; Rogers, Worden & Cross 2020):

.. math::

    \\mathbf A^a = \\begin{bmatrix}\\mathbf A & \\mathbf B\\mathbf H\\\\ \\mathbf 0 & \\boldsymbol\\Phi\\end{bmatrix},\\quad
    \\mathbf C^a = [\\mathbf C\\;\\; \\mathbf D\\mathbf H],\\quad
    \\mathbf Q_a = \\begin{bmatrix}\\mathbf Q_x & \\mathbf 0\\\\ \\mathbf 0 & \\mathbf Q_z\\end{bmatrix},

(:math:`\\mathbf H = \\mathbf I\\otimes\\mathbf h`,
:math:`\\boldsymbol\\Phi = \\mathbf I\\otimes\\boldsymbol\\Phi_1`) and the
package's Kalman filter and Rauch--Tung--Striebel smoother run on it
unchanged (:func:`~vbitools.estimation.kalman.kalman_filter`,
:func:`~vbitools.estimation.smoother.rts_smoother`), with their
converged-gain fast path.

Hyperparameters
---------------
All inputs share one :math:`\\ell` and one :math:`\\sigma^2` (the wheels run
over the same road at the same speed). With ``length_scale = "auto"`` and/or
``force_variance = "auto"`` they maximise the innovation log-likelihood of
the steady-state filter (prior mean zero) on the first ``search_samples``
samples, the search record:

1. a grid (:data:`LENGTH_SCALE_GRID_STEPS` × Δt, :data:`FORCE_VARIANCE_GRID`)
   on the first :data:`GRID_SAMPLES` samples, a guide only (the whole search
   record when it is at most twice as long);
2. a climb over the same grid on the whole search record, from the guide's
   best point to one that beats its eight neighbours;
3. from there, COBYQA (a derivative-free trust-region method on quadratic
   models) on the logarithms, to a radius of 0.005 (0.5 %), on the whole
   search record; Nelder--Mead where SciPy is older than 1.14, Brent when
   one hyperparameter is fixed.

Stages 2 and 3 decide the answer and use the exact objective. Each candidate's
Riccati equation is solved by structured doubling to a relative change of
:data:`SEARCH_RICCATI_TOLERANCE` per step (noise-free records stall at their
round-off floor, 1e-9 to 1e-7, where a short polish stops), which moves the
log-likelihood by less than 1e-8 of its value; the innovations are whitened
by the Cholesky factor of :math:`\\mathbf S`. The search reports its progress
to :func:`vbitools.progress.report` as stage ``"tuning"``; its record is
``result.details["hyperparameter_search"]``. With the default prior and no
missing sample, the final filter is the steady-state one: the stationary
prior is the fixed point of the covariance recursion, so the time-varying
filter would keep it.

When it fails: the likelihood is that of the model, not of the error; a
road whose roughness is not Matérn-like (a pothole, a bump) is smoothed; with
noise-free data the likelihood rewards the smallest misfit and the estimate
approaches the AKF's near-inversion (use a small measurement variance, not
zero). Identifiability of the inputs needs the augmented pair to be
detectable, as for the AKF.

References
----------
.. [1] J. Hartikainen and S. Särkkä, "Kalman filtering and smoothing solutions
   to temporal Gaussian process regression models", IEEE International
   Workshop on Machine Learning for Signal Processing (MLSP), 2010, 379-384.
.. [2] R. Nayek, S. Chakraborty and S. Narasimhan, "A Gaussian process latent
   force model for joint input-state estimation in linear structural
   systems", Mechanical Systems and Signal Processing 128 (2019) 497-530.
.. [3] T. J. Rogers, K. Worden and E. J. Cross, "On the application of Gaussian
   process latent force models for joint input-state-parameter estimation:
   with a view to Bayesian operational identification", Mechanical Systems
   and Signal Processing 140 (2020) 106580.
.. [4] S. Särkkä and A. Solin, *Applied Stochastic Differential Equations*,
   Cambridge University Press, 2019, §12.3 (Matérn state-space forms).
.. [5] T. M. Ragonneau, *Model-Based Derivative-Free Optimization Methods and
   Software*, PhD thesis, The Hong Kong Polytechnic University, 2022
   (COBYQA).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy
import scipy.linalg
import scipy.optimize

from vbitools._validation import read_only
from vbitools.errors import EstimationError, ParameterError
from vbitools.estimation._family import COMMON_SETTINGS, family_result
from vbitools.estimation.augmented import AugmentedModel
from vbitools.estimation.covariances import _covariance_step, covariance_matrix
from vbitools.estimation.kalman import kalman_filter, steady_state_filter
from vbitools.estimation.problem import NOISE_SETTINGS, state_space_problem
from vbitools.estimation.registry import Setting, register_estimator
from vbitools.estimation.result import EstimationResult
from vbitools.estimation.smoother import rts_smoother
from vbitools.estimation.steady import SteadyState, _riccati_doubling, dare_solution, steady_state
from vbitools.progress import report

__all__ = ["KERNELS", "matern_state_space", "latent_force_model", "HyperparameterSearch",
           "fit_hyperparameters", "latent_force_filter", "latent_force_smoother", "GPLFM_SETTINGS",
           "LENGTH_SCALE_GRID_STEPS", "FORCE_VARIANCE_GRID", "DEFAULT_SEARCH_SAMPLES", "MAX_SEARCH_SAMPLES",
           "GRID_SAMPLES", "SEARCH_RICCATI_TOLERANCE"]

#: Kernel names and the order (number of latent states per input) of their state-space form.
KERNELS: dict[str, int] = {"matern32": 2, "matern52": 3}
#: Length scales of the search grid, in time steps.
LENGTH_SCALE_GRID_STEPS: tuple[float, ...] = tuple(float(v) for v in np.logspace(0, 3, 7))
#: Force variances of the search grid, (m/s^2)^2.
FORCE_VARIANCE_GRID: tuple[float, ...] = tuple(float(v) for v in np.logspace(-4, 6, 6))
#: Samples the hyperparameter search uses at most (the first ones of the record).
DEFAULT_SEARCH_SAMPLES = 20_000
#: Largest ``search_samples`` accepted, samples (50 times the default: every filter run of the search
#: is linear in the samples, and the search makes dozens of them).
MAX_SEARCH_SAMPLES = 1_000_000
#: Samples at the start of the search record on which the grid is evaluated (a guide for the climb
#: on the whole search record); a search record of at most twice as many is gridded whole.
GRID_SAMPLES = 2_000
#: Relative change per step (each entry relative to sqrt(P_ii P_jj)) to which the search solves each
#: candidate's filter Riccati equation. On the paper's noise-free records (log-likelihoods of 4e5)
#: the log-likelihood is then within 5e-5 of the one at 1e-13, the default of ``steady_state``.
SEARCH_RICCATI_TOLERANCE = 1e-10
# Riccati steps the doubling covers at most in the search, ordinary steps that polish it, and the
# largest last change accepted. Where the covariance spans 30 decades (noise-free records) the change
# stalls at its round-off floor (1e-9..1e-7) and the polish of ``steady_state`` runs 20,000 steps;
# measured on the noise-free two-axle and tractor-semitrailer records, 30 steps or 200 leave the
# log-likelihood within 2e-3 (of 4e5) and 0.05 (of 2e7) of the fully converged one.
_SEARCH_DOUBLED_STEPS = 2**14
_SEARCH_POLISH_STEPS = 30
_SEARCH_ACCEPTED_CHANGE = 1e-6
# Trust-region radii of COBYQA (first and last), natural-log units of ell and sigma^2: the last is
# 0.5 % of each hyperparameter.
_REFINE_RADII = (0.3, 0.005)
# Evaluations of the local maximisation at most, and about how many it takes (for the progress).
_REFINE_MAX_EVALUATIONS = 80
_REFINE_EVALUATIONS = 30
_LOG_2PI = math.log(2.0 * math.pi)
# Multiply-adds of one product of the search's state recursion at most (see _predicted_states).
_BLOCK_PRODUCT_SIZE = 2**17
_HAVE_COBYQA = tuple(int(part) for part in scipy.__version__.split(".")[:2]) >= (1, 14)

GPLFM_SETTINGS = {
    **COMMON_SETTINGS,
    "kernel": Setting("matern52", (str,), "",
                      "covariance of each contact-point acceleration: 'matern32' (Matérn nu = 3/2, once "
                      "differentiable paths) or 'matern52' (nu = 5/2, twice)", choices=tuple(KERNELS)),
    "length_scale": Setting("auto", (int, float, str), "s",
                            "Matérn length scale of the inputs, or 'auto' (maximum likelihood)", choices=("auto",)),
    "force_variance": Setting("auto", (int, float, str), "(m/s^2)^2",
                              "stationary variance of each input, or 'auto' (maximum likelihood)",
                              choices=("auto",)),
    "search_samples": Setting(DEFAULT_SEARCH_SAMPLES, (int,), "samples",
                              "samples at the start of the record used by the 'auto' search"),
}


def matern_state_space(kernel: str, *, length_scale: float, force_variance: float, dt: float
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sampled state-space form of one Matérn process (module notes).

    Parameters
    ----------
    kernel : {"matern32", "matern52"}
        Matérn smoothness nu = 3/2 or 5/2.
    length_scale : float
        :math:`\\ell`, s (> 0).
    force_variance : float
        :math:`\\sigma^2`, (input unit)^2 (> 0).
    dt : float
        Time step, s (> 0).

    Returns
    -------
    Phi : ndarray, shape (d, d)
        Transition over one step, :math:`e^{\\mathbf F_c\\Delta t}`.
    Q : ndarray, shape (d, d)
        Process-noise covariance of one step, (input unit and its derivatives)^2.
    P_stationary : ndarray, shape (d, d)
        Stationary covariance :math:`\\mathbf P_\\infty`.
    """
    for name, value, unit in (("length_scale", length_scale, "s"), ("force_variance", force_variance, "(m/s^2)^2"),
                              ("dt", dt, "s")):
        if not (isinstance(value, (int, float, np.floating)) and math.isfinite(value) and value > 0):
            raise ParameterError(f"{name} must be a positive finite number ({unit}), got {value!r}")
    s2 = float(force_variance)
    if kernel == "matern32":
        lam = math.sqrt(3.0) / length_scale
        F = np.array([[0.0, 1.0], [-lam**2, -2.0 * lam]])
        P = np.diag([s2, lam**2 * s2])
    elif kernel == "matern52":
        lam = math.sqrt(5.0) / length_scale
        F = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-lam**3, -3.0 * lam**2, -3.0 * lam]])
        kappa = lam**2 * s2 / 3.0
        P = np.array([[s2, 0.0, -kappa], [0.0, kappa, 0.0], [-kappa, 0.0, lam**4 * s2]])
    else:
        raise ParameterError(f"kernel must be one of {', '.join(map(repr, KERNELS))}, got {kernel!r}")
    Phi = scipy.linalg.expm(F * dt)
    Q = P - Phi @ P @ Phi.T
    return Phi, 0.5 * (Q + Q.T), P


def latent_force_model(problem, *, kernel: str, length_scale: float, force_variance: float) -> AugmentedModel:
    """The vehicle model augmented with the Matérn latent states of every input.

    Parameters
    ----------
    problem : vbitools.estimation.problem.StateSpaceProblem
        Checked system and covariances (needs the sampling time).
    kernel : {"matern32", "matern52"}
        Matérn kernel.
    length_scale : float
        s.
    force_variance : float
        (input unit)^2.

    Returns
    -------
    AugmentedModel
        ``n_states`` vehicle states, then ``order`` latent states per input
        (value, rate, ...), input by input.
    """
    if problem.dt is None:
        raise ParameterError("gplfm needs the sampling time of the system (a control.StateSpace with dt > 0 s)")
    Phi_1, Q_1, _ = matern_state_space(kernel, length_scale=length_scale, force_variance=force_variance,
                                       dt=problem.dt)
    d = Phi_1.shape[0]
    m, n = problem.n_inputs, problem.n_states
    H = np.kron(np.eye(m), np.eye(1, d))
    A = np.block([[problem.A, problem.B @ H], [np.zeros((m * d, n)), np.kron(np.eye(m), Phi_1)]])
    C = np.hstack([problem.C, problem.D @ H])
    Q = scipy.linalg.block_diag(problem.Q_x, np.kron(np.eye(m), Q_1))
    state_names, input_names, output_names = problem.names
    suffixes = ("", "_rate", "_rate2")[:d]
    latent = tuple(f"{name}{suffix}" for name in input_names for suffix in suffixes)
    return AugmentedModel(A=A, C=C, Q=Q, R=problem.R, n_states=n, state_names=state_names, input_names=latent,
                          output_names=output_names, dt=problem.dt)


@dataclass(frozen=True)
class HyperparameterSearch:
    """Record of the maximum-likelihood search of the latent force model.

    Attributes
    ----------
    length_scale : float
        Chosen :math:`\\ell`, s.
    force_variance : float
        Chosen :math:`\\sigma^2`, (input unit)^2.
    log_likelihood : float
        Innovation log-likelihood at the choice (on the search record).
    grid_length_scales, grid_force_variances : ndarray
        The grid, s and (input unit)^2.
    grid_log_likelihoods : ndarray, shape (n_length_scales, n_force_variances)
        Log-likelihood on the grid record (the first ``grid_samples``
        samples; -inf where the filter failed).
    evaluations : int
        Filter runs (on the grid record and on the search record).
    samples : int
        Samples of the search record.
    grid_samples : int
        Samples of the record the grid was evaluated on (the first ones).
    """

    length_scale: float
    force_variance: float
    log_likelihood: float
    grid_length_scales: np.ndarray
    grid_force_variances: np.ndarray
    grid_log_likelihoods: np.ndarray
    evaluations: int
    samples: int
    grid_samples: int = 0


def fit_hyperparameters(problem, *, kernel: str, length_scale="auto", force_variance="auto",
                        search_samples: int = DEFAULT_SEARCH_SAMPLES) -> HyperparameterSearch:
    """Maximum-likelihood length scale and/or variance of the latent force model.

    The objective is the innovation log-likelihood of the steady-state
    filter on the first ``search_samples`` samples (the search record), in
    three stages (module notes, "Hyperparameters"):

    1. the grid (:data:`LENGTH_SCALE_GRID_STEPS` × Δt ×
       :data:`FORCE_VARIANCE_GRID`) on the first :data:`GRID_SAMPLES`
       samples (on the whole search record if it has at most twice as many);
    2. a climb over the same grid on the whole search record, from the best
       point of stage 1 to a grid point that beats its eight neighbours;
    3. a local maximisation on the whole search record from there: the
       quadratic-model trust-region method COBYQA on the logarithms
       (Nelder--Mead where SciPy is older than 1.14), or a bounded Brent
       search when one hyperparameter is fixed.

    Every candidate's filter Riccati equation is solved to a relative
    change of :data:`SEARCH_RICCATI_TOLERANCE` per step (the doubled
    recursion with a short polish, or the DARE solver). Progress goes to
    :func:`vbitools.progress.report` as stage ``"tuning"``.

    Parameters
    ----------
    problem : vbitools.estimation.problem.StateSpaceProblem
        Checked system, measurements and covariances.
    kernel : {"matern32", "matern52"}
        Matérn kernel.
    length_scale : float or "auto"
        Fixed :math:`\\ell` (s) or ``"auto"`` to search it.
    force_variance : float or "auto"
        Fixed :math:`\\sigma^2` ((input unit)^2) or ``"auto"``.
    search_samples : int
        Use at most this many samples (the first ones).

    Returns
    -------
    HyperparameterSearch
    """
    if problem.dt is None:
        raise ParameterError("gplfm needs the sampling time of the system (a control.StateSpace with dt > 0 s)")
    if not isinstance(search_samples, (int, np.integer)) or isinstance(search_samples, bool) or search_samples < 2:
        raise ParameterError(f"search_samples must be an integer >= 2 (samples), got {search_samples!r}")
    if search_samples > MAX_SEARCH_SAMPLES:   # each of the search's filter runs is linear in it
        raise ParameterError(f"estimator.search_samples = {search_samples!r} samples is beyond the limit of "
                             f"{MAX_SEARCH_SAMPLES} samples (the default is {DEFAULT_SEARCH_SAMPLES})")
    y = problem.y[: int(search_samples)]
    grid_y = y[:GRID_SAMPLES] if y.shape[0] > 2 * GRID_SAMPLES else y
    log_ells = np.log(np.array(LENGTH_SCALE_GRID_STEPS) * problem.dt if length_scale == "auto"
                      else np.array([float(length_scale)]))
    log_variances = np.log(np.array(FORCE_VARIANCE_GRID) if force_variance == "auto"
                           else np.array([float(force_variance)]))
    free = np.array([length_scale == "auto", force_variance == "auto"])
    n_grid = log_ells.size * log_variances.size
    # Progress in samples filtered: the grid, then about 9 climbing and _REFINE_EVALUATIONS refining runs.
    planned = n_grid * grid_y.shape[0] + (9 * (grid_y is not y) + _REFINE_EVALUATIONS * bool(free.any())) * y.shape[0]
    evaluations, filtered = 0, 0

    def log_likelihood(log_ell: float, log_var: float, record: np.ndarray) -> float:
        nonlocal evaluations, filtered
        evaluations += 1
        try:
            # A candidate whose filter overflows is a failed one (-inf), not a NumPy warning.
            with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
                model = latent_force_model(problem, kernel=kernel, length_scale=math.exp(log_ell),
                                           force_variance=math.exp(log_var))
                value = _steady_log_likelihood(model, record, _search_steady_state(model))
        except (ValueError, np.linalg.LinAlgError, FloatingPointError, OverflowError):
            value = -np.inf
        filtered += record.shape[0]
        report("tuning", min(filtered / planned, 0.99))
        return value if np.isfinite(value) else -np.inf

    grid = np.array([[log_likelihood(a, b, grid_y) for b in log_variances] for a in log_ells])
    if not np.any(np.isfinite(grid)):
        raise EstimationError("gplfm: the filter failed for every length scale and force variance of the search "
                              "grid; give length_scale and force_variance explicitly")
    i, j = (int(v) for v in np.unravel_index(np.argmax(grid), grid.shape))
    best_value = float(grid[i, j])
    if grid_y is not y:
        i, j, best_value = _climb(lambda a, b: log_likelihood(log_ells[a], log_variances[b], y), grid.shape, (i, j))
        if not np.isfinite(best_value):
            raise EstimationError("gplfm: the filter failed on the search record at the best points of the grid; give "
                                  "length_scale and force_variance explicitly")
    best = np.array([log_ells[i], log_variances[j]])
    if free.any():
        steps = np.array([_grid_step(log_ells, i), _grid_step(log_variances, j)])[free]

        def objective(free_values) -> float:
            point = best.copy()
            point[free] = free_values
            return -log_likelihood(point[0], point[1], y)

        start = best[free]
        x_best, value = _refine(objective, start, steps)
        if np.isfinite(value) and value > best_value:
            best[free] = x_best
            best_value = value
    report("tuning", 1.0)
    return HyperparameterSearch(length_scale=float(math.exp(best[0]) if free[0] else length_scale),
                                force_variance=float(math.exp(best[1]) if free[1] else force_variance),
                                log_likelihood=best_value, grid_length_scales=np.exp(log_ells),
                                grid_force_variances=np.exp(log_variances), grid_log_likelihoods=grid,
                                evaluations=evaluations, samples=int(y.shape[0]), grid_samples=int(grid_y.shape[0]))


def _search_steady_state(model: AugmentedModel) -> SteadyState:
    """Stationary prior and gain of one candidate of the search (and of the final run's default prior).

    The filter Riccati recursion by structured doubling
    (:func:`vbitools.estimation.steady._riccati_doubling`) to a relative
    change of :data:`SEARCH_RICCATI_TOLERANCE` per step, polished by at most
    ``_SEARCH_POLISH_STEPS`` ordinary steps; accepted when the last change is
    below ``_SEARCH_ACCEPTED_CHANGE`` (the round-off floor of a covariance
    spanning 30 decades is 1e-9..1e-7). Otherwise SciPy's DARE solver, accepted
    on the residual and PSD checks of :func:`~vbitools.estimation.steady.steady_state`.

    Raises
    ------
    ValueError
        Neither converges (the pair is probably not detectable), so that a
        candidate costs at most 2^14 doubled steps and one DARE solution.
    """
    A, C, Q, R = model.A, model.C, model.Q, model.R
    try:
        P, steps, change = _riccati_doubling(A, C, Q, R, tolerance=SEARCH_RICCATI_TOLERANCE,
                                             max_iterations=_SEARCH_DOUBLED_STEPS, polish_steps=_SEARCH_POLISH_STEPS)
    except np.linalg.LinAlgError:
        P, steps, change = None, 0, np.inf
    solver = "doubling"
    if P is None or not np.all(np.isfinite(P)) or not change <= _SEARCH_ACCEPTED_CHANGE:
        solver, steps = "dare", 0
        P = dare_solution(A, C, Q, R)
        if P is None:
            raise EstimationError("gplfm: the filter Riccati equation has no stabilising solution for these "
                                  "hyperparameters (the augmented pair is probably not detectable)")
    K, P_filtered, _, S, _, _ = _covariance_step(P, A, C, R, Q)
    return SteadyState(predicted_covariance=read_only(P), filtered_covariance=read_only(P_filtered), gain=read_only(K),
                       innovation_covariance=read_only(S), solver=solver, iterations=int(steps))


def _steady_log_likelihood(model: AugmentedModel, y: np.ndarray, steady: SteadyState) -> float:
    """Innovation log-likelihood of the steady-state filter from x0 = 0 (as :func:`steady_state_filter`).

    With every channel present: the predicted states
    :math:`\\hat{\\mathbf x}_{k+1|k} = \\mathbf A(\\mathbf I - \\mathbf K\\mathbf C)\\hat{\\mathbf x}_{k|k-1}
    + \\mathbf A\\mathbf K\\mathbf y_k` by a blocked recursion (``_predicted_states``),
    the innovations whitened by the Cholesky factor of :math:`\\mathbf S`;
    no filtered states are formed. With missing samples,
    :func:`steady_state_filter`.
    """
    if not np.all(np.isfinite(y)):
        return steady_state_filter(model, y, steady=steady).log_likelihood
    A, C = model.A, model.C
    K, S = steady.gain, steady.innovation_covariance
    L = np.linalg.cholesky(0.5 * (S + S.T))   # LinAlgError if S is not positive definite
    AK = A @ K
    # The products over the record by einsum, not BLAS: a multi-threaded BLAS gains nothing on
    # matrices this narrow and, on a busy machine, its spinning threads slow every later call.
    predicted = _predicted_states(A - AK @ C, np.einsum("kj,ij->ki", y, AK))
    innovations = y - np.einsum("kj,ij->ki", predicted, C)
    whitened = np.einsum("kj,ij->ki", innovations, np.linalg.inv(L))
    log_det = 2.0 * float(np.sum(np.log(np.diagonal(L))))
    return -0.5 * (y.shape[0] * (y.shape[1] * _LOG_2PI + log_det) + float(np.einsum("ki,ki->", whitened, whitened)))


def _predicted_states(F: np.ndarray, forcing: np.ndarray) -> np.ndarray:
    """:math:`\\mathbf z_0 = \\mathbf 0,\\ \\mathbf z_{k+1} = \\mathbf F\\mathbf z_k + \\mathbf b_k` for k < N - 1.

    Blocked as :func:`~vbitools.estimation.recursion.linear_recursion` (blocks
    of L samples: the zero-state response of every block at once, the block
    starts by a short recursion with :math:`\\mathbf F^L`, then their free
    response), but every product has one row per block, at most
    ``_BLOCK_PRODUCT_SIZE`` multiply-adds (L grows with the state instead):
    products that small run on one thread in any BLAS, where a
    multi-threaded one would spin its threads on each larger product and
    slow the calls that follow on a busy machine.
    """
    N, n = forcing.shape
    L = max(16, math.isqrt(N), -(-N * n * n // _BLOCK_PRODUCT_SIZE))
    n_blocks = -(-N // L)
    blocked = np.zeros((n_blocks * L, n))
    blocked[1:N] = forcing[:N - 1]            # z_k is driven by b_0 .. b_{k-1}
    blocked = blocked.reshape(n_blocks, L, n)
    response = np.empty_like(blocked)
    F_T = F.T
    accumulated = np.zeros((n_blocks, n))
    for j in range(L):                        # zero-state response of every block
        accumulated = accumulated @ F_T + blocked[:, j]
        response[:, j] = accumulated
    F_L = np.linalg.matrix_power(F, L)
    starts = np.zeros((n_blocks, n))          # the state the free response of each block starts from
    for b in range(1, n_blocks):
        starts[b] = F_L @ starts[b - 1] + response[b - 1, -1]
    free = starts
    for j in range(L):                        # plus the free response of each block's start
        free = free @ F_T
        response[:, j] += free
    # response[b, j] is z at sample b L + j.
    out = response.reshape(-1, n)[:N]
    if not np.all(np.isfinite(out)):
        raise FloatingPointError("the steady-state filter overflowed: its closed loop is unstable")
    return out


def _climb(value, shape: tuple[int, int], start: tuple[int, int]) -> tuple[int, int, float]:
    """Grid point (i, j) that beats its eight neighbours, climbing from ``start``; ``value(i, j)`` is cached."""
    cache: dict[tuple[int, int], float] = {}

    def at(point):
        if point not in cache:
            cache[point] = value(*point)
        return cache[point]

    current = start
    while True:
        i, j = current
        neighbours = [(a, b) for a in range(max(i - 1, 0), min(i + 2, shape[0]))
                      for b in range(max(j - 1, 0), min(j + 2, shape[1]))]
        best = max(neighbours, key=lambda point: (at(point), point == current))
        if best == current or not np.isfinite(at(best)):
            return i, j, at(current)
        current = best


def _grid_step(axis: np.ndarray, index: int) -> float:
    """Spacing of a log grid next to ``index`` (1 for a one-point axis)."""
    if axis.size < 2:
        return 1.0
    return float(max(axis[min(index + 1, axis.size - 1)] - axis[index], axis[index] - axis[max(index - 1, 0)]))


def _refine(objective, start: np.ndarray, steps: np.ndarray) -> tuple[np.ndarray, float]:
    """Local minimum of ``objective`` (of the log hyperparameters) near ``start``; returns (x, -value).

    ``steps`` are the grid spacings at the start. One hyperparameter: Brent
    between the start's grid neighbours (half a step more for slack), where
    the climb left the maximum. Two: COBYQA within three grid steps either
    side (the trust region keeps it local; the room lets it follow a
    likelihood that is flat beyond the grid, as for a length scale far below
    the time step).
    """
    if start.size == 1:
        outcome = scipy.optimize.minimize_scalar(lambda v: objective(np.array([v])),
                                                 bounds=(start[0] - 1.5 * steps[0], start[0] + 1.5 * steps[0]),
                                                 method="bounded", options={"xatol": 0.01})
        return np.array([outcome.x]), float(-outcome.fun)
    low, high = start - 3.0 * steps, start + 3.0 * steps
    finite: list[float] = []

    def bounded_objective(x) -> float:
        value = objective(x)
        if np.isfinite(value):
            finite.append(value)
            return value
        # A failed filter: worse than anything seen, finite so that the quadratic models stay finite.
        worst = max(finite, default=0.0)
        return worst + abs(worst) + 1.0

    if _HAVE_COBYQA:
        outcome = scipy.optimize.minimize(bounded_objective, start, method="COBYQA",
                                          bounds=scipy.optimize.Bounds(low, high),
                                          options={"initial_tr_radius": _REFINE_RADII[0],
                                                   "final_tr_radius": _REFINE_RADII[1],
                                                   "maxfev": _REFINE_MAX_EVALUATIONS, "scale": False})
    else:
        outcome = scipy.optimize.minimize(bounded_objective, start, method="Nelder-Mead",
                                          options={"xatol": 0.01, "fatol": 1e-3, "maxfev": _REFINE_MAX_EVALUATIONS,
                                                   "initial_simplex": start + np.array([[0, 0], [0.7, 0], [0, 1.5]])})
    value = float(outcome.fun)
    return np.asarray(outcome.x, dtype=float), (-value if value in finite else -np.inf)


def _check_hyperparameter(name: str, value, unit: str):
    if isinstance(value, str):
        if value != "auto":
            raise ParameterError(f"{name} must be a positive number ({unit}) or 'auto', got {value!r}")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) or not math.isfinite(value) \
            or value <= 0:
        raise ParameterError(f"{name} must be a positive number ({unit}) or 'auto', got {value!r}")
    return float(value)


def _run(system, measurements, *, method: str, smooth: bool, time, settings) -> EstimationResult:
    problem = state_space_problem(system, measurements, method=method, **{k: settings[k] for k in NOISE_SETTINGS})
    kernel = settings["kernel"]
    if kernel not in KERNELS:
        raise ParameterError(f"kernel must be one of {', '.join(map(repr, KERNELS))}, got {kernel!r}")
    length_scale = _check_hyperparameter("length_scale", settings["length_scale"], "s")
    force_variance = _check_hyperparameter("force_variance", settings["force_variance"], "(m/s^2)^2")
    details: dict = {"kernel": kernel}
    if "auto" in (length_scale, force_variance):
        search = fit_hyperparameters(problem, kernel=kernel, length_scale=length_scale,
                                     force_variance=force_variance, search_samples=settings["search_samples"])
        details["hyperparameter_search"] = search
        length_scale, force_variance = search.length_scale, search.force_variance
    details.update(length_scale=length_scale, force_variance=force_variance)
    model = latent_force_model(problem, kernel=kernel, length_scale=length_scale, force_variance=force_variance)
    steady = None
    if settings["P0"] is None:
        try:
            steady = _search_steady_state(model)
        except ValueError:
            steady = steady_state(model)   # the full recursion, or its error naming the cause
    x0, P0 = _prior(problem, model, kernel, length_scale, force_variance, settings["x0"], settings["P0"], steady)
    if steady is not None and np.all(np.isfinite(problem.y)):
        # The prior is the stationary one, the fixed point of the covariance recursion: with every
        # channel present the time-varying filter keeps it, so it is the steady-state filter.
        forward = steady_state_filter(model, problem.y, x0=x0, steady=steady)
    else:
        forward = kalman_filter(model, problem.y, x0=x0, P0=P0)
    if smooth:
        smoothed = rts_smoother(model, forward)
        estimates, std = smoothed.smoothed_states, smoothed.smoothed_std
    else:
        estimates, std = forward.filtered_states, forward.filtered_std
    n, m, d = problem.n_states, problem.n_inputs, KERNELS[kernel]
    values = n + d * np.arange(m)
    details.update(converged_at=forward.converged_at, latent_states=estimates[:, n:], latent_std=std[:, n:])
    return family_result(problem, method=method, time=time, input_estimate=estimates[:, values],
                         input_std=std[:, values], states=estimates[:, :n], state_std=std[:, :n],
                         innovations=forward.innovations, log_likelihood=forward.log_likelihood,
                         input_variance=force_variance * np.eye(m), details=details)


def _prior(problem, model: AugmentedModel, kernel, length_scale, force_variance, x0, P0,
           steady: SteadyState | None = None):
    """x0/P0 of length n_states, n_states + n_inputs or the full augmented size (default: ``steady``'s prior)."""
    n, m, d = problem.n_states, problem.n_inputs, KERNELS[kernel]
    size = model.n_augmented
    values = n + d * np.arange(m)
    if x0 is not None:
        given = np.array(x0, dtype=float).reshape(-1)
        if given.shape[0] == size:
            x0 = given
        elif given.shape[0] in (n, n + m):
            x0 = np.zeros(size)
            x0[:n] = given[:n]
            if given.shape[0] == n + m:
                x0[values] = given[n:]
        else:
            raise ParameterError(f"x0 must have length {n} (states), {n + m} (states and inputs) or {size} "
                                 f"(states and latent states), got {given.shape[0]}")
    if P0 is None:
        return x0, (steady_state(model) if steady is None else steady).predicted_covariance
    shape0 = np.shape(P0)[0] if np.ndim(P0) else None
    if shape0 == size:
        return x0, covariance_matrix(P0, size, name="P0", unit="(augmented state units)^2")
    if shape0 is None or shape0 == n:
        _, _, P_latent = matern_state_space(kernel, length_scale=length_scale, force_variance=force_variance,
                                            dt=problem.dt)
        P_states = covariance_matrix(P0, n, name="P0", unit="(state units)^2")
        return x0, scipy.linalg.block_diag(P_states, np.kron(np.eye(m), P_latent))
    raise ParameterError(f"P0 must be a scalar or have size {n} (states, the latent prior is the stationary one) "
                         f"or {size} (states and latent states), got shape {np.shape(P0)}")


@register_estimator("gplfm", summary="Gaussian-process latent force model: Matérn inputs in state-space form, "
                    "Kalman filter", settings=GPLFM_SETTINGS, order=50)
def latent_force_filter(system, measurements, *, time=None, crossing=None, **settings) -> EstimationResult:
    """Latent force model, filtered: :math:`\\hat u_{k|k}` (module notes).

    Parameters
    ----------
    system : control.StateSpace
        Discrete system (A, B, C, D) with its sampling time.
    measurements : array_like, shape (n_time, n_outputs)
        Measurements, output units; NaN marks missing samples.
    time : array_like, optional
        Sample times, s.
    crossing : Crossing, optional
        Not used.
    **settings
        :data:`GPLFM_SETTINGS`: ``kernel``, ``length_scale``,
        ``force_variance``, ``search_samples`` and the common Kalman keys
        (``x0`` of length n_states, n_states + n_inputs or the augmented
        size; ``P0`` of size n_states, with the stationary latent prior, or
        the augmented size; default the steady-state prior).

    Returns
    -------
    EstimationResult
        ``input_variance`` is :math:`\\sigma^2\\mathbf I`; ``details`` holds
        the kernel, the hyperparameters, their search and the latent states.

    References
    ----------
    .. [1] R. Nayek, S. Chakraborty and S. Narasimhan, MSSP 128 (2019) 497-530.
    """
    return _run(system, measurements, method="gplfm", smooth=False, time=time, settings=settings)


@register_estimator("gplfm-smoother", summary="Gaussian-process latent force model, Rauch-Tung-Striebel smoother, "
                    "offline", settings=GPLFM_SETTINGS, offline=True, order=51)
def latent_force_smoother(system, measurements, *, time=None, crossing=None, **settings) -> EstimationResult:
    """Latent force model, smoothed: :math:`\\hat u_{k|N}` (module notes).

    Parameters
    ----------
    system : control.StateSpace
        Discrete system (A, B, C, D) with its sampling time.
    measurements : array_like, shape (n_time, n_outputs)
        Measurements, output units; NaN marks missing samples.
    time : array_like, optional
        Sample times, s.
    crossing : Crossing, optional
        Not used.
    **settings
        As for ``gplfm``.

    References
    ----------
    .. [1] J. Hartikainen and S. Särkkä, MLSP 2010, 379-384.
    """
    return _run(system, measurements, method="gplfm-smoother", smooth=True, time=time, settings=settings)
