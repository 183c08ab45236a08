"""Fast evaluation of linear recursions.

Where a Kalman gain has converged, the filter's (and the smoother's) state
recursion is time-invariant; :func:`linear_recursion` runs it for a whole
record at once. Where it has not (transients between scattered missing
samples), :func:`time_varying_recursion` and
:func:`smoothed_covariance_recursion` run the smoother's time-varying state
and covariance recursions, blocked in the same way.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["linear_recursion", "time_varying_recursion", "smoothed_covariance_recursion"]


def linear_recursion(F, forcing, z0, *, block: int | None = None) -> np.ndarray:
    """All states of the recursion :math:`\\mathbf z_{k+1} = \\mathbf F\\mathbf z_k + \\mathbf b_k`.

    Blocked evaluation: the record is cut into blocks of length L (about
    :math:`\\sqrt{N}`); the zero-initial-state response inside every block is
    computed for all blocks at once (L matrix products of shape (N/L, n)), the
    block start states by a short recursion with :math:`\\mathbf F^L`, and
    their free response with the stored powers :math:`\\mathbf F^j`. Real
    arithmetic, no eigen-decomposition, so no conditioning guard is needed;
    agrees with the plain loop to round-off.

    Parameters
    ----------
    F : ndarray, shape (n, n)
        Transition matrix.
    forcing : ndarray, shape (N, n)
        :math:`\\mathbf b_k`.
    z0 : ndarray, shape (n,)
        Initial state.
    block : int, optional
        Block length (default about sqrt(N)).

    Returns
    -------
    ndarray, shape (N + 1, n)
        :math:`\\mathbf z_0, \\dots, \\mathbf z_N`.
    """
    F = np.asarray(F, dtype=float)
    forcing = np.asarray(forcing, dtype=float)
    N, n = forcing.shape
    if N < 256:
        out = np.empty((N + 1, n))
        out[0] = z0
        state = np.array(z0, dtype=float)
        F_T = F.T
        for k in range(N):
            state = state @ F_T + forcing[k]
            out[k + 1] = state
        return out
    L = int(block) if block else max(16, int(math.sqrt(N)))
    n_blocks = -(-N // L)
    # The zero-state responses are written straight into the output buffer.
    buffer = np.empty((n_blocks * L + 1, n))
    buffer[0] = z0
    response = buffer[1:].reshape(n_blocks, L, n)
    if n_blocks * L == N:
        blocked = forcing.reshape(n_blocks, L, n)
    else:
        blocked = np.zeros((n_blocks * L, n))
        blocked[:N] = forcing
        blocked = blocked.reshape(n_blocks, L, n)
    F_T = F.T
    accumulated = np.zeros((n_blocks, n))
    for j in range(L):
        accumulated = accumulated @ F_T
        accumulated += blocked[:, j]
        response[:, j] = accumulated
    powers = np.empty((L, n, n))  # powers[j] = F^(j+1)
    power = F.copy()
    for j in range(L):
        powers[j] = power
        power = F @ power
    F_L = powers[-1]
    starts = np.empty((n_blocks, n))
    state = np.array(z0, dtype=float)
    with np.errstate(over="ignore", invalid="ignore"):   # an unstable F overflows: checked below
        for b in range(n_blocks):
            starts[b] = state
            state = F_L @ state + response[b, -1]
        # z at block b after j+1 steps: F^(j+1) start_b + response[b, j]; in
        # chunks of blocks to keep the temporary small.
        stacked_T = powers.reshape(L * n, n).T
        chunk = 64
        for b in range(0, n_blocks, chunk):
            response[b:b + chunk] += (starts[b:b + chunk] @ stacked_T).reshape(-1, L, n)
    out = buffer[: N + 1]
    if not np.all(np.isfinite(out)):
        raise FloatingPointError("linear_recursion overflowed: the transition matrix is unstable")
    return out


def time_varying_recursion(transitions, index, forcing, z0, *, block: int | None = None) -> np.ndarray:
    """All states of :math:`\\mathbf z_{k+1} = \\mathbf F_{i_k}\\mathbf z_k + \\mathbf b_k`.

    The transition matrix of step k is ``transitions[index[k]]``, one of a
    table. Blocked like :func:`linear_recursion`: the record is cut into
    blocks of about :math:`\\sqrt N` steps; the zero-initial-state response
    and the transition matrix of every block are accumulated for all blocks
    at once (batched matrix products over the blocks), the block start states
    follow from a short recursion over the blocks, and a second batched pass
    runs every block again from its true start state. Exact in exact
    arithmetic; agrees with the plain loop to round-off for a bounded
    product of transitions.

    Parameters
    ----------
    transitions : ndarray, shape (n_table, n, n)
        Table of transition matrices :math:`\\mathbf F_i`.
    index : array_like of int, shape (N,)
        Row of ``transitions`` used at each step.
    forcing : ndarray, shape (N, n)
        :math:`\\mathbf b_k`.
    z0 : ndarray, shape (n,)
        Initial state.
    block : int, optional
        Block length (default about sqrt(N)).

    Returns
    -------
    ndarray, shape (N + 1, n)
        :math:`\\mathbf z_0, \\dots, \\mathbf z_N`.
    """
    transitions = np.asarray(transitions, dtype=float)
    index = np.asarray(index, dtype=np.intp)
    forcing = np.asarray(forcing, dtype=float)
    N, n = forcing.shape
    if index.shape != (N,):
        raise RuntimeError(f"index must have shape ({N},) like the forcing rows, got {index.shape}")
    out = np.empty((N + 1, n))
    out[0] = z0
    if N < 64:
        state = np.array(z0, dtype=float)
        for k in range(N):
            state = transitions[index[k]] @ state + forcing[k]
            out[k + 1] = state
        return out
    L = int(block) if block else max(16, int(math.sqrt(N)))
    n_blocks = -(-N // L)
    padded = n_blocks * L
    # Padding steps (after the last sample) reuse row 0 with zero forcing; their
    # states are past the record and are dropped.
    blocked_index = np.zeros(padded, dtype=np.intp)
    blocked_index[:N] = index
    blocked_index = blocked_index.reshape(n_blocks, L)
    blocked = np.zeros((padded, n))
    blocked[:N] = forcing
    blocked = blocked.reshape(n_blocks, L, n)
    response = np.zeros((n_blocks, n, 1))
    product = np.broadcast_to(np.eye(n), (n_blocks, n, n))
    for j in range(L):
        F_j = transitions[blocked_index[:, j]]
        response = F_j @ response
        response[:, :, 0] += blocked[:, j]
        product = F_j @ product
    starts = np.empty((n_blocks, n))
    state = np.array(z0, dtype=float)
    for b in range(n_blocks):
        starts[b] = state
        state = product[b] @ state + response[b, :, 0]
    states = np.empty((n_blocks, L, n))
    current = starts[:, :, None]
    for j in range(L):
        current = transitions[blocked_index[:, j]] @ current
        current[:, :, 0] += blocked[:, j]
        states[:, j] = current[:, :, 0]
    out[1:] = states.reshape(padded, n)[:N]
    if not np.all(np.isfinite(out)):
        raise FloatingPointError("time_varying_recursion overflowed: the product of transitions is unbounded")
    return out


def smoothed_covariance_recursion(gains, filtered, predicted, index, P_end, *,
                                  block: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Backward RTS covariance recursion with a table of gains, blocked.

    For steps t = 0..N-1 with table row :math:`i_t`,

    .. math::

        \\mathbf P_{t+1} = \\mathbf P^f_{i_t} + \\mathbf C_{i_t}(\\mathbf P_t
        - \\mathbf P^p_{i_t})\\mathbf C_{i_t}^T ,

    an affine map of :math:`\\mathbf P_t`; with ``index`` in backward time
    order this is the Rauch--Tung--Striebel covariance recursion
    (:math:`\\mathbf P^f = \\mathbf P_{k|k}`, :math:`\\mathbf P^p =
    \\mathbf P_{k+1|k}`). Blocked as :func:`time_varying_recursion`: the image
    of a reference matrix (the block's first :math:`\\mathbf P^f`) and the
    product :math:`\\boldsymbol\\Psi` of the gains are accumulated for all
    blocks at once, the block start matrices follow from
    :math:`\\mathbf P_{out} = \\mathbf P_{ref,out} + \\boldsymbol\\Psi(\\mathbf
    P_{in} - \\mathbf P_{ref})\\boldsymbol\\Psi^T`, and a second batched pass
    runs every block from its true start.

    Parameters
    ----------
    gains : ndarray, shape (n_table, n, n)
        Smoother gains :math:`\\mathbf C_i`.
    filtered : ndarray, shape (n_table, n, n)
        :math:`\\mathbf P^f_i`, (state units)^2.
    predicted : ndarray, shape (n_table, n, n)
        :math:`\\mathbf P^p_i`, (state units)^2.
    index : array_like of int, shape (N,)
        Table row of each step.
    P_end : ndarray, shape (n, n)
        :math:`\\mathbf P_0`, the covariance the recursion starts from.
    block : int, optional
        Block length (default about sqrt(N)).

    Returns
    -------
    std : ndarray, shape (N, n)
        Square roots of the diagonals of :math:`\\mathbf P_1, \\dots, \\mathbf P_N`.
    last : ndarray, shape (n, n)
        :math:`\\mathbf P_N`.
    """
    index = np.asarray(index, dtype=np.intp)
    N = index.shape[0]
    n = P_end.shape[0]
    std = np.empty((N, n))
    if N < 64:
        P = np.array(P_end, dtype=float)
        for t in range(N):
            i = index[t]
            C = gains[i]
            P = filtered[i] + C @ (P - predicted[i]) @ C.T
            P = 0.5 * (P + P.T)
            std[t] = np.sqrt(np.maximum(np.diagonal(P), 0.0))
        return std, P
    L = int(block) if block else max(16, int(math.sqrt(N)))
    n_blocks = -(-N // L)
    padded = n_blocks * L
    blocked_index = np.zeros(padded, dtype=np.intp)
    blocked_index[:N] = index
    blocked_index = blocked_index.reshape(n_blocks, L)
    reference = np.array(filtered[blocked_index[:, 0]])
    image = reference.copy()
    product = np.broadcast_to(np.eye(n), (n_blocks, n, n))
    for j in range(L):
        rows = blocked_index[:, j]
        C = gains[rows]
        image = filtered[rows] + C @ (image - predicted[rows]) @ C.transpose(0, 2, 1)
        product = C @ product
    starts = np.empty((n_blocks, n, n))
    P = np.array(P_end, dtype=float)
    for b in range(n_blocks):
        starts[b] = P
        P = image[b] + product[b] @ (P - reference[b]) @ product[b].T
        P = 0.5 * (P + P.T)
    blocked_std = np.empty((n_blocks, L, n))
    current = starts
    last_block, last_step = divmod(N - 1, L)
    last = None
    for j in range(L):
        rows = blocked_index[:, j]
        C = gains[rows]
        current = filtered[rows] + C @ (current - predicted[rows]) @ C.transpose(0, 2, 1)
        current = 0.5 * (current + current.transpose(0, 2, 1))
        blocked_std[:, j] = np.sqrt(np.maximum(np.diagonal(current, axis1=1, axis2=2), 0.0))
        if j == last_step:
            last = np.array(current[last_block])
    std[:] = blocked_std.reshape(padded, n)[:N]
    return std, last
