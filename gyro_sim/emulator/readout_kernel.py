r"""The two-pass readout's last step, compiled: the terms' contraction, the carrier's rotation and the scatter.

The readout pass of :func:`~gyro_sim.emulator.closed_loop_fast.run_two_pass` forms, per block of periods and
axis, the products of the period inputs with the stacked readout coefficients of every term (one BLAS GEMM
each for the deterministic and the noise columns, :func:`~gyro_sim.emulator.closed_loop_fast._readout_block`):

.. math::

    P^{d}_{k,t} = C^{d\,T}_t u^{d}_k,\qquad P^{n}_{k,t} = C^{n\,T}_t u^{n}_k,

real ``2 rr`` rows each (the complex readout rows interleaved). The period's readout is then

.. math::

    r_k = e^{-i\theta_k} \Big(\sum_{t < T_d} z^{d}_{k,t} P^{d}_{k,t} + \sum_{t < T_n} z^{n}_{k,t} P^{n}_{k,t}\Big),

``z`` the period's monomials of its rate and NCO offset (:mod:`gyro_sim.emulator.drive_kernel`), ``theta_k`` its
carrier phase at the start. With numpy this last step was two batched ``(1, T) @ (T, 2 rr)`` products per
period, a complex exponential, a complex product and a fancy-indexed scatter into ``R`` (the pilot's periods
of one point lie interleaved with the other's): ~150 us of a ~450 us block of 256 periods x 3 axes, most of
it numpy's per-call and per-matrix overhead on 6 x 20 matrices. Here it is one loop over the periods, the same
terms in the same order (each sum in loop order, so equal to the numpy products to rounding: tested against the
interpreted kernel and against the numpy expression, and the readout pass against the one-pass stepping).

The compiled code has no bounds checks, so :func:`contract` checks every extent it indexes first.
"""
from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["contract"]


@numba.njit(cache=True, nogil=True)
def _contract(Pd, Pn, zd, zn, th, rows, axes, kmajor, R, acc):  # pragma: no cover
    """The module docstring's ``r_k`` for the block's axes ``j`` (``Pd (m g, T_d, 2 rr)``, row ``k g + j`` with
    ``kmajor``, else ``j m + k``; ``zd (m, g, T_d)``, the noise likewise, ``th (m, g)``), written to
    ``R[rows[k], axes[j]]``; ``acc (2 rr,)`` scratch. The innermost loop runs along a row's ``2 rr`` contiguous
    numbers."""
    g, m = zd.shape[1], zd.shape[0]
    td, tn, w = Pd.shape[1], Pn.shape[1], Pd.shape[2]
    for j in range(g):
        ax = axes[j]
        for k in range(m):
            q = k * g + j if kmajor else j * m + k
            for o in range(w):
                acc[o] = 0.0
            for t in range(td):
                z = zd[k, j, t]
                for o in range(w):
                    acc[o] += z * Pd[q, t, o]
            for t in range(tn):
                z = zn[k, j, t]
                for o in range(w):
                    acc[o] += z * Pn[q, t, o]
            c, s = math.cos(th[k, j]), -math.sin(th[k, j])
            row = rows[k]
            for o in range(w // 2):
                re, im = acc[2 * o], acc[2 * o + 1]
                R[row, ax, o] = complex(re * c - im * s, re * s + im * c)


def contract(Pd: np.ndarray, Pn: np.ndarray, zd: np.ndarray, zn: np.ndarray, th: np.ndarray, rows: np.ndarray,
             axes: np.ndarray, kmajor: bool, R: np.ndarray) -> None:
    """``R[rows[k], axes[j]] = r_k`` of the module docstring, in place.

    Parameters
    ----------
    Pd, Pn : ndarray, shape (m g, T_d or T_n, 2 rr), C-contiguous
        The deterministic and the noise columns' products per period, axis and term (real, interleaved), row
        ``k g + j`` (``kmajor``: one product over the periods of all axes) or ``j m + k`` (a batched product
        per axis); a noise-free run passes ``T_n = 0``.
    zd, zn : ndarray, shape (m, g, T_d or T_n)
        The periods' monomials on those terms.
    th : ndarray, shape (m, g)
        The carrier phase at each period's start (rad).
    rows : ndarray of intp, shape (m,)
        The periods' rows of ``R``.
    axes : ndarray of intp, shape (g,)
        The block's axes (columns of ``R``).
    kmajor : bool
        The rows' order in ``Pd`` and ``Pn``.
    R : ndarray of complex, shape (n, a, rr)
        The readout rows, written.

    Raises
    ------
    ValueError
        An extent the compiled loop would index past (the array named).
    """
    m, g = th.shape
    rr = R.shape[2]
    td, tn = Pd.shape[1] if Pd.ndim == 3 else -1, Pn.shape[1] if Pn.ndim == 3 else -1
    for name, arr, want in (("Pd", Pd, (m * g, td, 2 * rr)), ("Pn", Pn, (m * g, tn, 2 * rr)), ("zd", zd, (m, g, td)),
                            ("zn", zn, (m, g, tn)), ("rows", rows, (m,)), ("axes", axes, (g,))):
        if arr.shape != want:
            raise ValueError(f"contract: {name} has shape {arr.shape}, needs {want}")
    if m and (rows.min() < 0 or rows.max() >= R.shape[0]):
        raise ValueError(f"contract: rows span {rows.min()}..{rows.max()}, R has {R.shape[0]}")
    if g and (axes.min() < 0 or axes.max() >= R.shape[1]):
        raise ValueError(f"contract: axes span {axes.min()}..{axes.max()}, R has {R.shape[1]}")
    _contract(np.ascontiguousarray(Pd), np.ascontiguousarray(Pn), np.ascontiguousarray(zd), np.ascontiguousarray(zn),
              np.ascontiguousarray(th), rows, axes, bool(kmajor), R, np.empty(2 * rr))
