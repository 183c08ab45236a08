"""The augmented model of Eqs. (31)-(33): system, input model and noise covariances.

The unknown input :math:`\\mathbf u_k` (the contact-point accelerations) of
the discrete system

.. math::

    \\mathbf x_{k+1} = \\mathbf A \\mathbf x_k + \\mathbf B \\mathbf u_k + \\mathbf w_k,
    \\qquad
    \\mathbf y_k = \\mathbf C \\mathbf x_k + \\mathbf D \\mathbf u_k + \\mathbf v_k

is modelled as a random walk, :math:`\\mathbf u_{k+1} = \\mathbf u_k +
\\boldsymbol\\eta_k` (Eq. 30), and appended to the state. The matrices
:math:`\\mathbf A^a, \\mathbf C^a` (Eq. 32) come from
:func:`vbitools.modelling.contact_point.augmented_system`, the one place that builds them;
this module adds the covariances (Eq. 33), the signal names and the
detectability test every Kalman-type estimator needs.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from vbitools._validation import read_only, renamed_argument
from vbitools.errors import ParameterError
from vbitools.estimation.covariances import covariance_matrix
from vbitools.modelling.contact_point import augmented_system, warn_if_unobservable

__all__ = ["AugmentedModel", "augmented_model", "detectability", "system_matrices"]


@dataclass(frozen=True)
class AugmentedModel:
    """The augmented system of Eqs. (31)-(33) with its noise covariances.

    Parameters
    ----------
    A : ndarray, shape (n, n)
        Augmented state matrix :math:`\\mathbf A^a` (Eq. 32), n = n_states + n_inputs.
    C : ndarray, shape (n_outputs, n)
        Augmented observation matrix :math:`\\mathbf C^a = [\\mathbf C\\;\\; \\mathbf D]`
        (the paper's :math:`\\mathbf G^a`, Eq. 32).
    Q : ndarray, shape (n, n)
        Augmented process-noise covariance :math:`\\mathbf Q_a =
        \\operatorname{blockdiag}(\\mathbf Q_x, \\mathbf Q_u)` (Eq. 33).
    R : ndarray, shape (n_outputs, n_outputs)
        Measurement-noise covariance :math:`\\mathbf R`, positive definite.
    n_states : int
        Number of states of the non-augmented system; the last
        ``n - n_states`` augmented states are the inputs.
    state_names, input_names, output_names : tuple of str
        Signal names.
    dt : float or None
        Sampling time, s (None if unknown).
    G : ndarray, optional
        The old name of ``C``, accepted for one release
        (``DeprecationWarning``); the attribute ``G`` reads :attr:`C`.
    """

    A: np.ndarray
    C: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    n_states: int
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    dt: float | None = None

    def __init__(self, A, C=None, Q=None, R=None, n_states=None, state_names=(), input_names=(), output_names=(),
                 dt=None, *, G=None) -> None:
        # ``G``, the old name of ``C``, is accepted for one release.
        C = renamed_argument("AugmentedModel", "G", G, "C", C)
        for name, value in (("C", C), ("Q", Q), ("R", R), ("n_states", n_states)):
            if value is None:
                raise ParameterError(f"AugmentedModel: {name} is required")
        for name, value in (("A", A), ("C", C), ("Q", Q), ("R", R), ("n_states", n_states),
                            ("state_names", state_names), ("input_names", input_names),
                            ("output_names", output_names), ("dt", dt)):
            object.__setattr__(self, name, value)
        self.__post_init__()

    def __post_init__(self) -> None:
        A = np.array(self.A, dtype=float)
        n = A.shape[0] if A.ndim == 2 else -1
        if A.ndim != 2 or A.shape != (n, n):
            raise ParameterError(f"A must be a square matrix, got shape {A.shape}")
        C = np.array(self.C, dtype=float)
        if C.ndim != 2 or C.shape[1] != n:
            raise ParameterError(f"C must have shape (n_outputs, {n}), got {C.shape}")
        if not (np.all(np.isfinite(A)) and np.all(np.isfinite(C))):
            raise ParameterError("A and C must be finite")
        if not 0 <= int(self.n_states) < n:
            raise ParameterError(f"n_states must lie in [0, {n - 1}], got {self.n_states!r}")
        Q = covariance_matrix(self.Q, n, name="Q")
        R = covariance_matrix(self.R, C.shape[0], name="R", positive_definite=True)
        object.__setattr__(self, "A", read_only(A, copy=False))
        object.__setattr__(self, "C", read_only(C, copy=False))
        object.__setattr__(self, "Q", Q)
        object.__setattr__(self, "R", R)
        object.__setattr__(self, "n_states", int(self.n_states))
        for name, count in (("state_names", self.n_states), ("input_names", n - self.n_states),
                            ("output_names", C.shape[0])):
            names = tuple(str(item) for item in getattr(self, name))
            if len(names) != count:
                raise ParameterError(f"{name} must have {count} entries, got {len(names)}: {names!r}")
            object.__setattr__(self, name, names)

    @property
    def G(self) -> np.ndarray:
        """Another name of :attr:`C` (the paper's :math:`\\mathbf G^a`), kept for one release."""
        return self.C

    @property
    def n_augmented(self) -> int:
        """Number of augmented states, n_states + n_inputs."""
        return int(self.A.shape[0])

    @property
    def n_inputs(self) -> int:
        """Number of unknown inputs."""
        return self.n_augmented - self.n_states

    @property
    def n_outputs(self) -> int:
        """Number of measured channels."""
        return int(self.C.shape[0])

    @property
    def state_variance(self) -> np.ndarray:
        """:math:`\\mathbf Q_x`, the state block of :math:`\\mathbf Q_a`."""
        return self.Q[: self.n_states, : self.n_states]

    @property
    def input_variance(self) -> np.ndarray:
        """:math:`\\mathbf Q_u`, the input block of :math:`\\mathbf Q_a`."""
        return self.Q[self.n_states:, self.n_states:]


def augmented_model(system, *, input_variance, state_variance=0.0, measurement_variance,
                    check: bool = True) -> AugmentedModel:
    """Build the augmented model of Eqs. (31)-(33) from a discrete system.

    Parameters
    ----------
    system : control.StateSpace or tuple of array_like
        Discrete system (A, B, C, D) of Eqs. (28)-(29), as a
        ``control.StateSpace`` with a sampling time, or as a tuple of the four
        matrices. Its inputs are the unknown inputs (contact-point
        accelerations, m/s^2).
    input_variance : float or array_like
        :math:`\\mathbf Q_u` (Eq. 30): random-walk increment covariance
        of the inputs, (input unit)^2 per sample. Scalar, diagonal or matrix.
    state_variance : float or array_like
        :math:`\\mathbf Q_x` (Eq. 28), in (state unit)^2. Scalar, diagonal or
        matrix. Default 0.
    measurement_variance : float or array_like
        :math:`\\mathbf R` (Eq. 29), (output unit)^2; must be positive
        definite.
    check : bool
        Warn when the augmented pair (A^a, C^a) is not detectable (the inputs
        then cannot be recovered from the outputs; the steady-state filter
        does not exist).

    Returns
    -------
    AugmentedModel
    """
    A, B, C, D, dt, names = _system_matrices(system)
    n_states, n_inputs = B.shape
    A_a, C_a = augmented_system((A, B, C, D))  # Eq. (32)
    Q_x = covariance_matrix(state_variance, n_states, name="state_variance", unit="(state unit)^2")
    Q_u = covariance_matrix(input_variance, n_inputs, name="input_variance", unit="(input unit)^2")
    R = covariance_matrix(measurement_variance, C.shape[0], name="measurement_variance",
                            unit="(output unit)^2", positive_definite=True)
    Q_a = scipy.linalg.block_diag(Q_x, Q_u)  # Eq. (33)
    model = AugmentedModel(A=A_a, C=C_a, Q=Q_a, R=R, n_states=n_states, state_names=names[0],
                           input_names=names[1], output_names=names[2], dt=dt)
    if check:
        _warn_if_undetectable(system, model)
    return model


def detectability(model: AugmentedModel, *, radius_tolerance: float = 1e-9) -> tuple[bool, bool]:
    """PBH tests of the conditions for a stabilising steady-state filter.

    Parameters
    ----------
    model : AugmentedModel
        Augmented system and covariances.
    radius_tolerance : float
        Eigenvalues with modulus above ``1 - radius_tolerance`` count as
        not asymptotically stable.

    Returns
    -------
    detectable : bool
        Every eigenvalue :math:`\\mu` of A^a with :math:`|\\mu| \\ge 1` has
        :math:`\\operatorname{rank}[\\mu\\mathbf I - \\mathbf A^a;\\, \\mathbf C^a] = n`.
    stabilisable : bool
        Every such eigenvalue has :math:`\\operatorname{rank}[\\mu\\mathbf I -
        \\mathbf A^a,\\; \\mathbf Q_a^{1/2}] = n` (noise reaches the mode).
    """
    A, C, Q = model.A, model.C, model.Q
    n = A.shape[0]
    w, V = np.linalg.eigh(Q)
    Q_half = V * np.sqrt(np.maximum(w, 0.0))
    detectable = stabilisable = True
    for mu in np.linalg.eigvals(A):
        if abs(mu) < 1.0 - radius_tolerance:
            continue
        shifted = mu * np.eye(n) - A
        # Rank tests on row- (column-) normalised matrices, so that the
        # measurement units (m/s^2 vs m) do not set the threshold. Repeated
        # eigenvalues of A are only known to round-off, hence 1e-9.
        detectable &= _full_rank(_normalise_rows(np.vstack([shifted, C])), n)
        stabilisable &= _full_rank(_normalise_rows(np.hstack([shifted, Q_half]).T), n)
    return detectable, stabilisable


def system_matrices(system):
    """The matrices, sampling time and signal names of a discrete system.

    Parameters
    ----------
    system : control.StateSpace or tuple of array_like
        Discrete system (A, B, C, D), as a ``control.StateSpace``
        with a sampling time or as a tuple of the four matrices.

    Returns
    -------
    A, B, C, D : ndarray
        :math:`\\mathbf A, \\mathbf B, \\mathbf C, \\mathbf D`.
    dt : float or None
        Sampling time, s (None when unknown).
    names : tuple
        ``(state names, input names, output names)``.
    """
    return _system_matrices(system)


# --------------------------------------------------------------------------- internals

def _normalise_rows(matrix: np.ndarray) -> np.ndarray:
    norms = np.linalg.norm(matrix, axis=1)
    keep = norms > 0
    return matrix[keep] / norms[keep, None]


def _full_rank(matrix: np.ndarray, n: int, relative: float = 1e-9) -> bool:
    if matrix.shape[0] < n:
        return False
    singular = np.linalg.svd(matrix, compute_uv=False)
    return bool(singular[n - 1] > relative * singular[0])


def _system_matrices(system):
    """(A, B, C, D, dt, (state, input, output names)) of a discrete system."""
    if _is_state_space(system):
        dt = system.dt
        if dt is None or (not isinstance(dt, bool) and dt == 0):
            raise ParameterError(f"system must be discrete (dt > 0 s or True), got dt={dt!r} s; "
                                 "discretise it first (vbitools.modelling.contact_point.discretize)")
        A, B, C, D = (np.array(getattr(system, name), dtype=float) for name in ("A", "B", "C", "D"))
        names = (tuple(system.state_labels), tuple(system.input_labels), tuple(system.output_labels))
        dt = None if isinstance(dt, bool) else float(dt)
    else:
        try:
            A, B, C, D = (np.atleast_2d(np.array(matrix, dtype=float)) for matrix in system)
        except (TypeError, ValueError):
            raise ParameterError("system must be a discrete control.StateSpace or a tuple (A, B, C, D) "
                                 f"of arrays, got {type(system).__name__}") from None
        dt = None
        names = (tuple(f"x[{i}]" for i in range(A.shape[0])), tuple(f"u[{i}]" for i in range(B.shape[1])),
                 tuple(f"y[{i}]" for i in range(C.shape[0])))
    n = A.shape[0]
    if A.shape != (n, n) or B.shape[0] != n or C.shape[1] != n or D.shape != (C.shape[0], B.shape[1]):
        raise ParameterError(f"system matrices have inconsistent shapes: A {A.shape}, B {B.shape}, "
                             f"C {C.shape}, D {D.shape}")
    if B.shape[1] == 0:
        raise ParameterError("system must have at least one (unknown) input, got 0")
    return A, B, C, D, dt, names


def _is_state_space(system) -> bool:
    return hasattr(system, "A") and hasattr(system, "dt")


def _warn_if_undetectable(system, model: AugmentedModel) -> None:
    detectable, stabilisable = detectability(model)
    if _is_state_space(system):
        # vbitools.modelling.contact_point's observability check of the augmented pair (UnobservableWarning)
        warn_if_unobservable(system)
    elif not detectable:
        warnings.warn("the augmented pair (A^a, C^a) is not detectable: some input or marginally "
                      "stable state cannot be recovered from the measured outputs; the estimate "
                      "will drift and no steady-state filter exists", UserWarning, stacklevel=3)
    if detectable and not stabilisable:
        warnings.warn("a marginally stable mode of A^a receives no process noise (Q_a); the "
                      "steady-state filter may not be stabilising", UserWarning, stacklevel=3)
