r"""The one-map steps of :func:`~gyro_sim.emulator.period_map_fast.fast_period_maps`, compiled.

A rebuilt operating point rents an exact map per period until its series pays for itself
(:class:`~gyro_sim.emulator.series_cache.SeriesCache`); under one-period calls (the node's tick) each of
those maps is a call of :func:`~gyro_sim.emulator.period_map_fast.fast_period_maps` with one ``(Omega, w)``
pair, ~1.3 ms, most of it numpy's per-call overhead on 10 x 10 matrices: the batched matrix exponential's
~25 products (:func:`~gyro_sim.emulator.period_map_fast._expm`) took ~0.3 ms of a map, the noise columns'
dozens of small einsums ~0.8 ms. Here the same algorithm runs as plain loops:

.. math::

    e^{A} = \big(T_{16}(A / 2^s)\big)^{2^s},\qquad
    T_{16}(X) = I + X (I + \tfrac{X}{2} (I + \dots (I + \tfrac{X}{16}))),

one scaling ``s`` for the whole batch (the largest infinity norm brought to 1/2: the remainder
``< 2 (1/2)^{17} / 17! ~ 4e-20`` relative), Horner's scheme in the same order, then the squarings. The
sums of each product run in another order than numpy's, so the result equals
:func:`~gyro_sim.emulator.period_map_fast._expm` to rounding (tested to 1e-14 of the norm against it and
against :func:`scipy.linalg.expm`). The map's ``6 R`` noise columns run as loops too (:func:`noise_columns`:
the same terms, each product's sums in loop order; a whole map tested against the numpy steps to 1e-12 of the
row/column scale). Measured: a rented map ~1.26 -> ~0.63 ms, a bivariate series' 256 maps ~308 -> ~78 ms
(the FIR rows' and LPF projections' einsums as BLAS products besides: a rented map ~0.46 ms). The numpy steps
stay as the tests' second method (:data:`MAX_BATCH` = 0).
"""
from __future__ import annotations

import cmath
import math

import numba
import numpy as np

__all__ = ["expm_taylor", "noise_columns", "MAX_BATCH"]

#: the largest batch of maps the compiled steps take (every batch the emulator makes: a rented map, a held rate's
#: 12, a series' 256); beyond, and with 0 (the tests' second method), numpy's batched steps
MAX_BATCH = 1 << 20


def expm_taylor(A: np.ndarray, order: int) -> np.ndarray:
    """``e^A`` of each matrix of ``A (N, d, d)`` (module docstring), ``order`` Taylor terms; real in, real out."""
    A = np.ascontiguousarray(A, dtype=complex if np.iscomplexobj(A) else float)
    if A.ndim != 3 or A.shape[1] != A.shape[2]:
        raise ValueError(f"expm_taylor: A must be (N, d, d), got {A.shape}")
    if order < 1:
        raise ValueError(f"expm_taylor: order must be >= 1, got {order}")
    norm = float(np.abs(A).sum(axis=-1).max()) if A.size else 0.0
    sq = max(0, int(math.ceil(math.log2(norm / 0.5)))) if norm > 0.5 else 0
    out = np.empty_like(A)
    _expm_taylor(A, 1.0 / 2.0**sq, sq, int(order), out)
    return out


@numba.njit(cache=True, nogil=True)
def _matmul(X, Y, out):  # pragma: no cover
    """``out = X @ Y`` for square matrices (``out`` not ``X`` or ``Y``)."""
    d = X.shape[0]
    for i in range(d):
        for j in range(d):
            out[i, j] = 0.0
        for k in range(d):
            x = X[i, k]
            for j in range(d):
                out[i, j] += x * Y[k, j]


@numba.njit(cache=True, nogil=True)
def _expm_taylor(A, scale, sq, order, out):  # pragma: no cover
    """:func:`expm_taylor`'s loops: ``X = A scale``, ``E = I + X / order``, ``E <- I + (X E) / k`` for
    ``k = order - 1 .. 1``, then ``sq`` squarings."""
    N = A.shape[0]
    X = np.empty_like(A[0])
    E = np.empty_like(A[0])
    P = np.empty_like(A[0])
    d = X.shape[0]
    for n in range(N):
        for i in range(d):
            for j in range(d):
                X[i, j] = A[n, i, j] * scale
                E[i, j] = X[i, j] / order
            E[i, i] += 1.0
        for k in range(order - 1, 0, -1):
            _matmul(X, E, P)
            for i in range(d):
                for j in range(d):
                    E[i, j] = P[i, j] / k
                E[i, i] += 1.0
        for _ in range(sq):
            _matmul(E, E, P)
            for i in range(d):
                for j in range(d):
                    E[i, j] = P[i, j]
        for i in range(d):
            for j in range(d):
                out[n, i, j] = E[i, j]


def noise_columns(c, out, Y, W, E_D, R: int, K: int, n_det: int, tau_step, rot_ref, e_j, e2_j, S0, S2, sig_d: float,
                  sig_s: float, sig_p: float) -> None:
    """:func:`~gyro_sim.emulator.period_map_fast._noise_columns` compiled: the same terms (read that function's
    comments), each product's sums in loop order; ``tau_step`` real or complex (a Cauchy contour in the NCO
    frequency). The extents are checked first (compiled code has none); ``ValueError`` names the array."""
    N, n_in = c.shape[0], c.shape[2]
    for name, arr, ax, need in (("c rows", c, 1, R + K - 1), ("c cols", c, 2, n_det + 6 * R), ("out", out, 0, N),
                                ("out cols", out, 2, n_det + 6 * R), ("Y", Y, 0, N), ("Y powers", Y, 1, R + 1),
                                ("Y dim", Y, 2, 8), ("W", W, 0, N), ("W blocks", W, 1, K), ("W dim", W, 2, 8),
                                ("E_D", E_D, 0, N), ("E_D dim", E_D, 1, 8), ("E_D cols", E_D, 2, 8),
                                ("tau_step", tau_step, 0, N), ("e_j", e_j, 0, N), ("e_j intervals", e_j, 1, R),
                                ("e2_j", e2_j, 0, N), ("e2_j intervals", e2_j, 1, R), ("S0", S0, 0, K),
                                ("S2", S2, 0, N), ("S2 blocks", S2, 1, K)):
        if arr.shape[ax] < need:
            raise ValueError(f"noise_columns: {name} has {arr.shape[ax]} along axis {ax}, needs {need}")
    if n_in < n_det + 6 * R or out.shape[1] < 4:
        raise ValueError(f"noise_columns: {n_in} input columns, needs {n_det + 6 * R}")
    _noise_columns(c, out, Y, W, E_D, R, K, n_det, np.ascontiguousarray(tau_step, dtype=complex), complex(rot_ref),
                   e_j, e2_j, np.ascontiguousarray(S0, dtype=complex), S2, float(sig_d), float(sig_s), float(sig_p))


@numba.njit(cache=True, nogil=True)
def _power_times(Y, n, p, S, i, T):  # pragma: no cover
    """``T = [Y_n^p]_{s,s} S_i``: the mechanical block of the ``p``-th interval power times interval ``i``'s
    state response (4 x 4)."""
    for r in range(4):
        for q in range(4):
            v = 0.0j
            for u in range(4):
                v += Y[n, p, r, u] * S[i, u, q]
            T[r, q] = v


@numba.njit(cache=True, nogil=True)
def _noise_columns(c, out, Y, W, E_D, R, K, n_det, tau_step, rot_ref, e_j, e2_j, S0, S2, sig_d, sig_s,
                   sig_p):  # pragma: no cover
    """The loops of :func:`noise_columns`, map by map."""
    N = c.shape[0]
    U = np.zeros((R, 4, 4), dtype=np.complex128)
    S = np.empty((R, 4, 4), dtype=np.complex128)
    Zs = np.empty((K, 4), dtype=np.complex128)
    T = np.empty((4, 4), dtype=np.complex128)
    col = np.empty((R, 4), dtype=np.int64)  # drive (re, im) x R, then sense (re, im) x R
    for i in range(R):
        col[i, 0], col[i, 1] = n_det + 2 * i, n_det + 2 * i + 1
        col[i, 2], col[i, 3] = n_det + 2 * R + 2 * i, n_det + 2 * R + 2 * i + 1
    for n in range(N):
        for i in range(R):  # U: interval i's normals into the phasors, rot(w tau_i); S_i = [E_D]_{s,u} U_i
            cs, sn = cmath.cos(tau_step[n] * i), cmath.sin(tau_step[n] * i)
            U[i, 0, 0], U[i, 0, 1], U[i, 1, 0], U[i, 1, 1] = sig_d * cs, -sig_d * sn, sig_d * sn, sig_d * cs
            U[i, 2, 2], U[i, 2, 3], U[i, 3, 2], U[i, 3, 3] = sig_s * cs, -sig_s * sn, sig_s * sn, sig_s * cs
            for r in range(4):
                for q in range(4):
                    v = 0.0j
                    for u in range(4):
                        v += E_D[n, r, 4 + u] * U[i, u, q]
                    S[i, r, q] = v
        for j in range(R):
            f = rot_ref * e_j[n, j]
            for i in range(R):
                if i > j - 1 and i != j:
                    continue
                for b in range(K):
                    for q in range(4):
                        Zs[b, q] = 0.0
                if i <= j - 1:  # T = Phi_D^{j-1-i} S_i, read by the FIR rows W[:, 0:4]
                    _power_times(Y, n, j - 1 - i, S, i, T)
                    for b in range(K):
                        for q in range(4):
                            v = 0.0j
                            for u in range(4):
                                v += W[n, b, u] * T[u, q]
                            Zs[b, q] = v
                if i == j:  # the interval's own phasors, read by W[:, 4:8]
                    for b in range(K):
                        for q in range(4):
                            v = 0.0j
                            for u in range(4):
                                v += W[n, b, 4 + u] * U[i, u, q]
                            Zs[b, q] += v
                for b in range(K):
                    row = j + K - 1 - b
                    for q in range(4):
                        c[n, row, col[i, q]] += Zs[b, q] * f
        for j in range(R):  # the pickoff noise of interval j, in its own interval only
            for b in range(K):
                row = j + K - 1 - b
                a2 = S2[n, b] * e2_j[n, j]
                c[n, row, n_det + 4 * R + 2 * j] += 0.5 * rot_ref * sig_p * (S0[b] + a2)
                c[n, row, n_det + 4 * R + 2 * j + 1] += 0.5j * rot_ref * sig_p * (S0[b] - a2)
        for i in range(R):  # the period-end state: Phi_D^{R-1-i} S_i
            _power_times(Y, n, R - 1 - i, S, i, T)
            for r in range(4):
                for q in range(4):
                    out[n, r, col[i, q]] = T[r, q]
        for r in range(4):  # the pickoff noise does not move the mechanics
            for q in range(2 * R):
                out[n, r, n_det + 4 * R + q] = 0.0
