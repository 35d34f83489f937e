r"""The closed-loop drive's one-period step (the node's tick) as one compiled call.

A one-period call of :func:`~gyro_sim.emulator.closed_loop_fast.run_two_pass` does little arithmetic
(a few thousand multiply-adds per axis) behind a long interpreted preamble: two passes' worth of array
set-up, nine truncation-rule lookups, grouping the axes for the readout's product. Session 14 measured
the PLL drive's tick at 5.5x the open-loop device's, the mode-matched one at 11x (``bench_emulator.py
--only-loops``). Here the same period runs in one kernel, the whole period map applied at once: with
``u`` the period's input vector (state ``s_k``, the drive phasor ``F_0 e^{i theta_k}``, the constant forces,
the tone, the noise normals on the point's basis; :func:`~gyro_sim.emulator.closed_loop_fast._inputs`) and
the bivariate series ``M = sum_{n<n_1, m<n_2} C_nm Omega^n d^m`` (``d = w_k - w_0``),

.. math::

    s_{k+1} = \operatorname{Re} \sum_t z_t\, C_t^{[0:4]} u,\qquad
    r_k = e^{-i\theta_k} \sum_t z_t\, C_t^{[4:]} u,\qquad z_t = \Omega_k^n d_k^m\ (t = n\,n_2 + m),

after the rate step's Euler kick ``s_{2:4} += \Delta\Omega\,(-M^{-1} E)(s_{0:2} + x_s)``, then the PLL/AGC
rules (:func:`~gyro_sim.emulator.drive_kernel.drive_loops`), the FIR tails and the LPF's one-period
recursion as before. These are the two passes' equations for ``n = 1``; the differences are two, both
below the series' own truncation:

* the readout rows take the state pass' ``n_1 x n_2`` terms (the truncation rule at the NCO bound
  ``b >= 2 |d|``), where the batch takes the rule's terms at ``|d|`` itself, to ``1e-16`` for the
  deterministic columns and :data:`~gyro_sim.emulator.closed_loop_fast.NOISE_SERIES_TOL` for the noise:
  never fewer terms, so within the rule's own bound of the map, and six lookups fewer a call;
* the sums run in another order (rounding: ~1e-16 of the map).

The products are contiguous axpy loops over the readout's ``2 n_1 n_2 r_r`` coefficients per input
column, which the compiler vectorises. A period that the series do not serve (a rate beyond its reach,
an NCO offset beyond the bound, a held-rate series) returns None before anything is drawn or moved: the
caller runs the general path, which draws the same noise. Tested against the general path (the same
draws: 1e-12 of full scale) and through it against the one-pass stepping and the carrier path.
"""
from __future__ import annotations

import math

import numba
import numpy as np

from gyro_sim.emulator.drive_kernel import drive_loops

__all__ = ["run_one_period", "tick_kernel"]


def _tick_stacks(p) -> tuple:
    """The point's state-input and readout stacks of every axis for its current terms ``p.key``:
    ``(a, cols - 6, n_z 4)`` and ``(a, cols, 2 n_z r_r)`` (kept on the point: one-period calls reuse them)."""
    kept = p.__dict__.setdefault("_tick", {})
    got = kept.get(p.key)
    if got is None:
        if len(kept) >= 4:
            kept.pop(next(iter(kept)))
        got = kept[p.key] = (np.stack([x[1] for x in p.stacks]), np.stack([x[2] for x in p.stacks]))
    return got


def run_one_period(integ, omega: np.ndarray, extra, pts, n1: int, n2: int, cols: int, r):
    """One period ``omega (1, a)`` of :func:`~gyro_sim.emulator.closed_loop_fast.run_two_pass` on its single
    point ``pts[0]`` (set up for ``(n1, n2, cols, r)``), the module docstring's kernel; returns the same tuple,
    or None (before any draw or state change) where the series do not serve the period."""
    from gyro_sim.emulator.closed_loop_fast import _inputs

    p = pts[0]
    om = omega[0]
    wl = np.array(integ.w, dtype=float)
    if p.held or not (np.all(np.abs(om) <= p.max_rate) and np.all((p.b_lo <= wl) & (wl <= p.b_hi))):
        return None
    a = om.shape[0]
    st, rd = _tick_stacks(p)
    U = _inputs(integ, omega, extra, cols)[0]  # (a, cols): the draws, as the general path's
    lp = integ.loop
    target = float(lp["target_m"])
    zero = np.zeros(a)
    w_start, k_pll = zero + lp["w_start"], zero + lp["k_pll"]
    s = np.array(integ.s, dtype=float)
    th, f0, pint = np.array(integ.theta, dtype=float), np.array(integ.f0, dtype=float), np.array(integ.pll_int,
                                                                                                 dtype=float)
    th_end, err_amp, w_used = np.empty((1, a)), np.empty((1, 2, a)), wl.copy()
    rr = rd.shape[2] // (2 * n1 * n2)
    R = np.empty((a, rr), dtype=complex)
    prev = np.ascontiguousarray(integ.omega_prev, dtype=float)
    tick_kernel(n1, n2, np.ascontiguousarray(om, dtype=float), prev, integ._euler, integ._xs, U, p.c6, st, rd,
                p.w0, s, th, wl, f0, pint, th_end, err_amp, R, float(integ.T_s), w_start, k_pll, target,
                float(lp["agc_gain"]))
    integ.s, integ.theta, integ.w, integ.f0, integ.pll_int = s, th, wl, f0, pint
    integ.omega_prev = om.copy()
    nn = integ.n_iir
    bb = integ.lpf_period(R[:, :nn + 1] + integ.tail)[None]
    integ.tail = R[:, nn + 1:].copy()
    locked = ((np.abs(err_amp[:, 0]) < lp["lock_phase_rad"])
              & (np.abs(err_amp[:, 1] / target - 1) < lp["lock_amplitude_fraction"]))
    return bb, s[None].copy(), th_end, w_used[None], locked


def tick_kernel(n1, n2, om, prev, euler, xs, U, c6, st, rd, w0, s, th, wl, f0, pint, th_end, err_amp, R, T, w_start,
                k_pll, target, agc) -> None:
    """:func:`_tick` after a check of every extent it indexes (compiled code has none); ``ValueError`` names the
    array. ``c6 (a, n_z 4, 6)``, ``st (a, cols - 6, n_z 4)``, ``rd (a, cols, 2 n_z r_r)`` (``n_z = n1 n2``),
    ``U (a, cols)``, ``R (a, r_r)`` complex; the state ``s (a, 4), th, wl, f0, pint (a,)`` updated in place."""
    a, nz = om.shape[0], n1 * n2
    cols, rr = U.shape[1], R.shape[1]
    for name, arr, ax, need in (("prev", prev, 0, a), ("euler", euler, 0, a), ("xs", xs, 0, a), ("U", U, 0, a),
                                ("c6", c6, 0, a), ("c6 rows", c6, 1, nz * 4), ("c6 cols", c6, 2, 6), ("st", st, 0, a),
                                ("st cols", st, 1, cols - 6), ("st rows", st, 2, nz * 4), ("rd", rd, 0, a),
                                ("rd cols", rd, 1, cols), ("rd rows", rd, 2, 2 * nz * rr), ("w0", w0, 0, a),
                                ("s", s, 0, a), ("s rows", s, 1, 4), ("th", th, 0, a), ("wl", wl, 0, a),
                                ("f0", f0, 0, a), ("pint", pint, 0, a), ("th_end", th_end, 1, a),
                                ("err_amp", err_amp, 2, a), ("R", R, 0, a), ("w_start", w_start, 0, a),
                                ("k_pll", k_pll, 0, a)):
        if arr.shape[ax] < need:
            raise ValueError(f"tick_kernel: {name} has {arr.shape[ax]} along axis {ax}, needs {need}")
    if cols < 6:
        raise ValueError(f"tick_kernel: U has {cols} columns, needs at least 6")
    _tick(n1, n2, om, prev, euler, xs, U, c6, st, rd, w0, s, th, wl, f0, pint, th_end, err_amp, R, T, w_start,
          k_pll, target, agc)


@numba.njit(cache=True, nogil=True)
def _tick(n1, n2, om, prev, euler, xs, U, c6, st, rd, w0, s, th, wl, f0, pint, th_end, err_amp, R, T, w_start,
          k_pll, target, agc):  # pragma: no cover
    """The module docstring's period for every axis, then the drive loops."""
    a, nz = om.shape[0], n1 * n2
    cols, rr = U.shape[1], R.shape[1]
    z = np.empty(nz)
    q = np.empty(nz * 4)
    acc = np.empty(2 * nz * rr)
    for i in range(a):
        dw = om[i] - prev[i]
        if dw != 0.0:
            x0, x1 = s[i, 0] + xs[i, 0], s[i, 1] + xs[i, 1]
            s[i, 2] += dw * (euler[i, 0, 0] * x0 + euler[i, 0, 1] * x1)
            s[i, 3] += dw * (euler[i, 1, 0] * x0 + euler[i, 1, 1] * x1)
        u = U[i]
        for c in range(4):
            u[c] = s[i, c]
        u[4] = f0[i] * math.cos(th[i])
        u[5] = f0[i] * math.sin(th[i])
        d = wl[i] - w0[i]
        pn = 1.0
        for n in range(n1):
            pw = pn
            for m in range(n2):
                z[n * n2 + m] = pw
                pw *= d
            pn *= om[i]
        for j in range(nz * 4):  # the state rows: the six per-period columns, then the known inputs
            v = 0.0
            for c in range(6):
                v += c6[i, j, c] * u[c]
            q[j] = v
        for c in range(cols - 6):
            uc = u[6 + c]
            for j in range(nz * 4):
                q[j] += st[i, c, j] * uc
        for j in range(2 * nz * rr):  # the readout rows: an axpy per input column
            acc[j] = 0.0
        for c in range(cols):
            uc = u[c]
            for j in range(2 * nz * rr):
                acc[j] += rd[i, c, j] * uc
        cs, sn = math.cos(th[i]), math.sin(th[i])
        for k in range(rr):
            yr, yi = 0.0, 0.0
            for t in range(nz):
                yr += z[t] * acc[2 * (t * rr + k)]
                yi += z[t] * acc[2 * (t * rr + k) + 1]
            R[i, k] = complex(yr * cs + yi * sn, yi * cs - yr * sn)  # (yr + i yi) e^{-i theta}
        for r in range(4):
            v = 0.0
            for t in range(nz):
                v += z[t] * q[t * 4 + r]
            s[i, r] = v
    drive_loops(0, s, th, wl, f0, pint, th_end, err_amp, T, w_start, k_pll, target, agc)
