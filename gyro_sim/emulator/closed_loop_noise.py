r"""The closed-loop drive's noise on a fixed basis per operating point: ``r`` unit normals per period, not ``6 R``.

A period's noise is ``G(Omega, w) xi`` with the ``6 R`` unit normals ``xi`` of its noise phasors (force on
drive and sense, pickoff; ``R`` mid-rate intervals; :mod:`gyro_sim.emulator.period_map`). What the period
hands on is its covariance, ``G G^T`` in real form (rows ``(s, Re, Im)(head, tail)``,
:func:`~gyro_sim.emulator.axis_maps.real_form`). If the rows of ``G`` lie in the span of an orthonormal
``P (6 R, r)``, then ``L = G P`` and ``r`` unit normals ``eta`` give the same covariance,
``L L^T = G P P^T G^T = G G^T``. The open-loop device does this with a basis over its rate range
(:class:`~gyro_sim.emulator.axis_maps.AxisMaps`); the closed loop's maps also move with the NCO
frequency ``w = w_0 + d``, so here the basis spans a box in both:

* :func:`noise_basis`: ``P`` from the eigen-decomposition of the row-normalised noise rows of the
  series (:class:`~gyro_sim.emulator.period_map.RateFrequencySeries`, or a held rate's
  :class:`~gyro_sim.emulator.series_cache.HeldRateSeries`) on a :data:`GRID` x :data:`GRID` grid of
  ``|Omega| <= `` the series' rate reach and ``|d| <= `` :data:`BOX_RAD_S` (pi rad/s = 0.5 Hz; a locked
  PLL's ``d`` moves by ~0.8 rad/s in the Table-1 device with its default noise), the directions whose
  eigenvalue exceeds :data:`NOISE_REL_FLOOR` (as the open-loop basis). A function of the series' numbers
  alone: the same point gives the same basis in every path. A series at one held rate
  (:class:`~gyro_sim.emulator.series_cache.HeldRateSeries`, :class:`~gyro_sim.emulator.series_cache.HeldRateView`)
  has no rate to span, so its grid spans the whole reach below in ``d``: 30 directions, ``L L^T`` within 2e-10
  over that reach (on the box alone, 28 directions left 1.3e-9 at the reach's edge).
* the fast path serves ``|d| <= `` :data:`REACH_BOXES` box half-widths; the rows move smoothly with
  ``d``, and the covariance is reproduced to ~1e-11 of ``sigma_i sigma_j`` there (tested to 1e-9 at
  random points of that reach). Measured for the Table-1 device: rank 46 of 96 (the rate reach alone:
  36, the open-loop device's), so the noise draws and the readout product shrink by half.
* a period beyond (the start-up's pull-in, a re-tuned drive) takes its full map and :func:`eigen_factor`:
  the leading ``r`` eigen-directions of its own covariance ``G G^T`` (24 x 24), exact whenever the
  period's own rank is at most ``r`` (16-18 for these maps, against ``r`` >= 36).

The unit normals of one batch are drawn up front, ``(n, a, r)``, with ``r`` the largest rank of its
points; a basis with fewer directions is extended by its next eigenvectors (more directions can only
bring ``L L^T`` closer to ``G G^T``).
"""
from __future__ import annotations

import math

import numpy as np

from gyro_sim.emulator.axis_maps import AxisMaps, canonical_signs, real_form

__all__ = ["noise_basis", "noise_rank", "eigen_factor", "reach_rad_s", "GRID", "BOX_RAD_S", "REACH_BOXES"]

#: grid points per variable of the basis (rate and NCO offset)
GRID = 7
#: half-width of the basis' NCO-offset box (rad/s): 0.5 Hz, at most the series' own NCO reach
BOX_RAD_S = math.pi
#: the fast path's NCO-offset reach, in box half-widths (module docstring)
REACH_BOXES = 4.0
#: eigenvalues of the stacked, row-normalised Gram matrix kept (the open-loop basis' floor)
NOISE_REL_FLOOR = AxisMaps.NOISE_REL_FLOOR


def _box(ser) -> float:
    return min(BOX_RAD_S, ser.max_dw_rad_s)


def reach_rad_s(ser) -> float:
    """``|d|`` (rad/s) up to which the series' fixed basis serves its periods (within the series' own reach)."""
    return min(REACH_BOXES * _box(ser), ser.max_dw_rad_s)


def _eig(ser, n_det: int):
    """``(lam, V)`` of the series' stacked noise rows (descending), cached on the series."""
    key = ("_noise_eig", n_det)
    got = ser.__dict__.get(key)
    if got is None:
        held = getattr(ser, "held_om", None)
        om_max = 0.0 if held is not None else ser.max_rate_rad_s
        oms = np.array([held]) if held is not None else np.linspace(-om_max, om_max, GRID)
        box = _box(ser) if held is None else reach_rad_s(ser)  # one rate: the grid spans the whole reach
        ds = np.linspace(-box, box, GRID)
        n1, n2 = ser.terms(om_max, box)
        c = ser.coef[:n1, :n2, :, n_det:]  # (n1, n2, rows, 6 R)
        pw_om = (oms[:, None] ** np.arange(n1)) if held is None else np.ones((1, 1))
        g = np.einsum("an,bm,nmrc->abrc", pw_om, ds[:, None] ** np.arange(n2), c)
        G = real_form(g.reshape((-1,) + c.shape[2:]))  # (grid, rows_r, 6 R)
        d0 = np.sqrt((real_form(c[0, 0]) ** 2).sum(axis=1))  # the rows' norms at the centre
        d0 = np.where(d0 > 0, d0, 1.0)
        stack = (G / d0[:, None]).reshape(-1, G.shape[-1])
        lam, V = np.linalg.eigh(stack.T @ stack)
        got = ser.__dict__[key] = (lam[::-1], np.ascontiguousarray(canonical_signs(V[:, ::-1])))
    return got


def noise_rank(ser, n_det: int) -> int:
    """Directions of the series' basis (module docstring)."""
    lam, _ = _eig(ser, n_det)
    return max(1, int(np.count_nonzero(lam > NOISE_REL_FLOOR)))


def noise_basis(ser, n_det: int, r: int) -> np.ndarray:
    """``P (6 R, r)``, real and orthonormal: the series' leading ``r >= noise_rank`` eigen-directions."""
    return _eig(ser, n_det)[1][:, :r]


def eigen_factor(g: np.ndarray, r: int) -> np.ndarray:
    """``L (rows_r, r)`` with ``L L^T`` the covariance of the complex noise rows ``g (rows, 6 R)`` (real form) in
    its leading ``r`` eigen-directions, zero columns beyond its own rank (a period beyond the basis' reach)."""
    G = real_form(g)
    S = G @ G.T
    d = np.sqrt(np.maximum(np.diag(S), 0.0))
    d_safe = np.where(d > 0, d, 1.0)
    lam, V = np.linalg.eigh(S / np.outer(d_safe, d_safe))  # ascending
    k = min(r, len(lam))
    L = np.zeros((G.shape[0], r))
    L[:, r - k:] = d[:, None] * (canonical_signs(V[:, -k:]) * np.sqrt(np.maximum(lam[-k:], 0.0)))
    return L
