"""The MHE window's quadratic programme, its variables ordered stage by stage.

The window of samples ``T - L ... T`` has the variables

.. math::

    \\mathbf z = [\\boldsymbol\\xi,\\; \\mathbf x_0,\\, \\mathbf e_0,\\;
    \\mathbf x_1,\\, \\mathbf e_1,\\; \\dots,\\; \\mathbf x_{L-1},\\, \\mathbf e_{L-1},\\; \\mathbf x_L]

(:math:`\\boldsymbol\\xi`: the whitened arrival deviation, :math:`\\mathbf
e_j`: the whitened process noise, :math:`\\mathbf x_j`: the augmented
states), the cost :math:`\\tfrac12\\mathbf z^T\\mathbf H\\mathbf z +
\\mathbf g^T\\mathbf z` and the equalities :math:`\\mathbf A\\mathbf z =
\\mathbf b`, one block of rows per stage:

.. math::

    \\mathbf x_0 - \\mathbf S\\boldsymbol\\xi = \\bar{\\mathbf x},\\qquad
    \\mathbf x_{j+1} - \\mathbf A^a\\mathbf x_j - \\mathbf L_Q\\mathbf e_j = \\mathbf 0 .

That is the optimal-control form of a structure-exploiting QP solver
(HPIPM's OCP QP): ``L + 1`` stages with the states
:math:`(\\varnothing, \\mathbf x_0, \\dots, \\mathbf x_L)` (``nx = [0, n, ...,
n]``) and the controls :math:`(\\boldsymbol\\xi, \\mathbf e_0, \\dots,
\\mathbf e_{L-1}, \\varnothing)` (``nu = [n_xi, r, ..., r, 0]``), the
dynamics rows of stage ``k`` followed by no general constraint (``ng = 0``),
a block-diagonal Hessian (identity on the controls, :math:`\\mathbf C^T
\\mathbf W_j^T\\mathbf W_j\\mathbf C` on :math:`\\mathbf x_j`) and simple
bounds on the states only. The KKT matrix of this ordering is banded, so its
sparse LU factorisation has little fill.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
import scipy.sparse

__all__ = ["WindowQP", "square_root"]


def square_root(covariance: np.ndarray) -> np.ndarray:
    """A factor F with F F^T = covariance, without the directions of zero variance.

    Negative eigenvalues of round-off size count as zero; the arrival and
    process-noise covariances of the vehicle models are singular or nearly
    so (a condition number of 1e19 is usual), which is why the MHE never
    inverts them.

    Parameters
    ----------
    covariance : ndarray, shape (n, n)
        Symmetric positive semi-definite matrix (its symmetric part is used).

    Returns
    -------
    ndarray, shape (n, k)
        The factor, one column per positive eigenvalue.
    """
    covariance = np.asarray(covariance, dtype=float)
    eigenvalues, vectors = scipy.linalg.eigh(0.5 * (covariance + covariance.T))
    keep = eigenvalues > 0
    return vectors[:, keep] * np.sqrt(eigenvalues[keep])


class WindowQP:
    """The QP data of one window shape: length L, arrival factor S, missing-channel pattern.

    Parameters
    ----------
    model : AugmentedModel
        The augmented model (``A``, ``C``, ``R``, ``Q``).
    L : int
        Window length, samples (the window holds L + 1 samples).
    S : ndarray, shape (n, n_xi)
        Arrival covariance factor, :math:`\\mathbf S\\mathbf S^T = \\mathbf P`.
    present : bool ndarray, shape (L + 1, n_outputs)
        Channels present at each sample of the window.
    shared : dict, optional
        Cache shared by the windows of one record: the process-noise factor
        and the measurement weights of each missing-channel pattern.

    Attributes
    ----------
    H, A_eq : scipy.sparse.csc_matrix
        Hessian (n_z x n_z) and equality matrix ((L + 1) n x n_z).
    x_index : ndarray of int, shape ((L + 1) n,)
        Where ``x_0 .. x_L`` sit in ``z`` (``z[x_index].reshape(L + 1, n)``).
    stages : dict
        HPIPM's structure: ``N`` (stages), ``nx``, ``nu``, ``ng`` (lists of N + 1).
    """

    def __init__(self, model, L: int, S: np.ndarray, present: np.ndarray, shared: dict | None = None):
        A, G, R = model.A, model.C, model.R
        n, m = A.shape[0], G.shape[0]
        shared = {} if shared is None else shared
        if "L_Q" not in shared:
            shared["L_Q"] = square_root(model.Q)
        L_Q = shared["L_Q"]
        r = L_Q.shape[1]
        n_xi = S.shape[1]
        self.S = S
        self.n, self.r, self.L, self.n_xi = n, r, L, n_xi
        self.n_z = n_xi + L * (n + r) + n
        stage = np.arange(L + 1)
        x_start = n_xi + stage * (n + r)                       # first entry of x_j
        e_start = x_start[:L] + n                              # first entry of e_j
        self.x_index = (x_start[:, None] + np.arange(n)).ravel()
        self.e_index = (e_start[:, None] + np.arange(r)).ravel()
        self.stages = {"N": L + 1, "nx": [0] + [n] * (L + 1), "nu": [n_xi] + [r] * L + [0],
                       "ng": [0] * (L + 2)}
        # Measurement weights per sample: G_s^T R_s^-1 G_s (Hessian) and G_s^T R_s^-1
        # (gradient), computed once per missing-channel pattern (``shared`` keeps them).
        weights = np.empty((L + 1, n, m))
        blocks = np.empty((L + 1, n, n))
        for j in range(L + 1):
            key = present[j].tobytes()
            if key not in shared:
                channels = np.flatnonzero(present[j])
                weight = np.zeros((n, m))
                if channels.size:
                    weight[:, channels] = G[channels].T @ np.linalg.inv(R[np.ix_(channels, channels)])
                shared[key] = (weight, weight @ G)
            weights[j], blocks[j] = shared[key]
        self.weight_stack = weights
        # Hessian: identity on xi and the e_j, the blocks on the x_j (COO, all at once).
        unit = np.r_[np.arange(n_xi), self.e_index]
        block_rows = np.broadcast_to(x_start[:, None, None] + np.arange(n)[None, :, None], (L + 1, n, n)).ravel()
        block_cols = np.broadcast_to(x_start[:, None, None] + np.arange(n)[None, None, :], (L + 1, n, n)).ravel()
        h_rows = np.concatenate([unit, block_rows])
        h_cols = np.concatenate([unit, block_cols])
        h_vals = np.concatenate([np.ones(unit.size), blocks.ravel()])
        self._h_entries = (h_vals, h_rows, h_cols)
        self._H = self._A_eq = None     # built when first used (the KKT matrix is what a window needs)
        # Equalities, rows of stage j: x_0 - S xi = x_bar; x_{j+1} - A x_j - L_Q e_j = 0.
        i_n, k_n = np.divmod(np.arange(n * n), n)
        i_r, k_r = np.divmod(np.arange(n * r), r)
        i_s, k_s = np.divmod(np.arange(n * n_xi), max(n_xi, 1))
        step = np.arange(L)[:, None]
        rows = [i_s, np.arange(n),
                ((step + 1) * n + i_n).ravel(), ((step + 1) * n + np.arange(n)).ravel(),
                ((step + 1) * n + i_r).ravel()]
        cols = [k_s, x_start[0] + np.arange(n),
                (x_start[:L, None] + k_n).ravel(), (x_start[1:, None] + np.arange(n)).ravel(),
                (e_start[:, None] + k_r).ravel()]
        vals = [-S.ravel(), np.ones(n), np.tile(-A.ravel(), L), np.ones(L * n), np.tile(-L_Q.ravel(), L)]
        a_rows, a_cols, a_vals = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
        n_eq = (L + 1) * n
        self.n_eq = n_eq
        self._a_entries = (a_vals, a_rows, a_cols)
        # KKT matrix [[H, A_eq^T], [A_eq, 0]], from the same entries.
        kkt_vals = np.concatenate([h_vals, a_vals, a_vals])
        size = (self.n_z + n_eq, self.n_z + n_eq)
        # Its compressed structure depends on L and n_xi only: kept in ``shared`` (with the order of
        # the entries above in it; the last length's alone, the start-up windows' are used once), a
        # window shape of that length then needs no conversion of coordinates.
        key = (L, n_xi)
        cached = shared.get("kkt")
        structure = cached[1] if cached is not None and cached[0] == key else None
        if structure is None:
            kkt_rows = np.concatenate([h_rows, self.n_z + a_rows, a_cols])
            kkt_cols = np.concatenate([h_cols, a_cols, self.n_z + a_rows])
            probe = scipy.sparse.csc_matrix((np.arange(1.0, kkt_vals.size + 1.0), (kkt_rows, kkt_cols)), shape=size)
            # (Without repeated coordinates every entry keeps its own place.)
            structure = ((probe.indices, probe.indptr, probe.data.astype(np.intp) - 1)
                         if probe.nnz == kkt_vals.size else False)
            shared["kkt"] = (key, structure)
        if structure:
            indices, indptr, order = structure
            self.kkt = scipy.sparse.csc_matrix((kkt_vals[order], indices.copy(), indptr.copy()), shape=size)
        else:
            kkt_rows = np.concatenate([h_rows, self.n_z + a_rows, a_cols])
            kkt_cols = np.concatenate([h_cols, a_cols, self.n_z + a_rows])
            self.kkt = scipy.sparse.csc_matrix((kkt_vals, (kkt_rows, kkt_cols)), shape=size)

    @property
    def H(self) -> scipy.sparse.csc_matrix:
        """The Hessian, n_z x n_z."""
        if self._H is None:
            vals, rows, cols = self._h_entries
            self._H = scipy.sparse.csc_matrix((vals, (rows, cols)), shape=(self.n_z, self.n_z))
        return self._H

    @property
    def A_eq(self) -> scipy.sparse.csc_matrix:
        """The equality matrix, (L + 1) n x n_z."""
        if self._A_eq is None:
            vals, rows, cols = self._a_entries
            self._A_eq = scipy.sparse.csc_matrix((vals, (rows, cols)), shape=(self.n_eq, self.n_z))
        return self._A_eq

    def vectors(self, y_window: np.ndarray, prior_mean: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Gradient g and equality right-hand side b of the window's measurements and arrival mean.

        Parameters
        ----------
        y_window : ndarray, shape (L + 1, n_outputs)
            Measurements of the window, output units (NaN: missing, left out).
        prior_mean : ndarray, shape (n,)
            Arrival mean :math:`\\bar{\\mathbf x}`, augmented state units.

        Returns
        -------
        g : ndarray, shape (n_z,)
        b : ndarray, shape ((L + 1) n,)
        """
        y = np.where(np.isfinite(y_window), y_window, 0.0)
        g = np.zeros(self.n_z)
        g[self.x_index] = -np.einsum("jnm,jm->jn", self.weight_stack, y).ravel()
        b = np.zeros(self.n_eq)
        b[: self.n] = prior_mean
        return g, b

    def variable_bounds(self, lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Bounds on z from the bounds on the augmented state (the same at every sample; xi and e are free).

        Parameters
        ----------
        lower, upper : ndarray, shape (n,)
            Bounds on the augmented state, state units (infinite: none).

        Returns
        -------
        lbx, ubx : ndarray, shape (n_z,)
        """
        lbx, ubx = np.full(self.n_z, -np.inf), np.full(self.n_z, np.inf)
        lbx[self.x_index] = np.tile(lower, self.L + 1)
        ubx[self.x_index] = np.tile(upper, self.L + 1)
        return lbx, ubx

    def states(self, z: np.ndarray) -> np.ndarray:
        """The states x_0 .. x_L of a solution z, shape (L + 1, n)."""
        return z[self.x_index].reshape(self.L + 1, self.n)

    def shift(self, z: np.ndarray, steps: int) -> np.ndarray:
        """A start for the window ``steps`` samples later of the same shape: z's stages moved back by ``steps``.

        The stages the earlier window did not hold repeat its last state
        (zero process noise); the arrival deviation is zero.
        """
        x = self.states(z)
        e = z[self.e_index].reshape(self.L, self.r) if self.L else np.zeros((0, self.r))
        steps = int(min(max(steps, 0), self.L + 1))
        x_new = np.vstack([x[steps:], np.repeat(x[-1:], steps, axis=0)])
        e_new = np.vstack([e[steps:], np.zeros((min(steps, self.L), self.r))])
        shifted = np.zeros(self.n_z)
        shifted[self.x_index] = x_new.ravel()
        shifted[self.e_index] = e_new.ravel()
        return shifted
