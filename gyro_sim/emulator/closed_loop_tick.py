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
column, which the compiler vectorises; the input vector, the FIR tails, the LPF's recursion
``out = x c + v_n``, ``x <- x A^R + v_{0:n}`` and the lock flags are in the same kernel.

The interpreted part is a plan per operating point (:class:`_Plan`, the last few kept on the integrator by
their series): the NCO bound is the general path's floor ``b = min(pi, reach)`` (a locked PLL's ``|d|``
stays below ``b / 2``, where the general path takes that floor too), and the terms are the truncation rule's
at ``|Omega|`` rounded up to a power of two (never fewer terms; an axis' key is its rate's binary exponent),
the coefficient stacks kept once per distinct terms. A period that the plan does not serve (a rate beyond the
series' reach, an NCO offset beyond ``b / 2``: the start-up's pull-in, a re-tuned drive; a held-rate series;
given noise phasors) returns None before anything is drawn or moved: the caller runs the general path, which
draws the same noise. The kernel's extents are checked (:func:`tick_kernel`, ~12 us) at a plan's first tick and
again whenever one that can change between ticks has (the terms, the inputs', the noise draw's, the LPF's and FIR
tails', the device terms'); the plan's stacks and the integrator's filter arrays are made once with theirs.
Tested against the general path (the same draws: 1e-12 of full scale) and through it against the one-pass
stepping and the carrier path.
"""
from __future__ import annotations

import math

import numba
import numpy as np

from gyro_sim.emulator.drive_kernel import drive_loops, monomials

__all__ = ["run_one_period", "tick_kernel"]

#: binary exponent of the smallest rate key (``|Omega| < 2^-40`` rad/s takes the terms at ``2^-40``)
MIN_EXPONENT = -40


class _Plan:
    """The one-period calls' plan at one operating point (the installed series of every axis): its point, noise
    rank and columns, NCO bound, and per rate key (the axes' binary exponents of ``|Omega|``) the terms and the
    coefficient stacks the kernel takes."""

    def __init__(self, integ):
        from gyro_sim.emulator.closed_loop_fast import BOUND_MIN_RAD_S, _points
        from gyro_sim.emulator.closed_loop_noise import reach_rad_s

        self.series = list(integ.series)
        #: the extents :func:`tick_kernel` last checked with this plan (:func:`run_one_period`)
        self.checked = None
        pts, _ = _points([(0, self.series)], 1, integ.__dict__.setdefault("_points_kept", {}))
        self.point = p = pts[0]
        self.serves = not p.held and integ._xi_source is None
        self.r = p.rank(integ.n_det) if integ.noisy else None
        self.cols = integ.n_det + (self.r or 0)
        bound = [min(x.max_dw_rad_s, BOUND_MIN_RAD_S, reach_rad_s(x) if integ.noisy else math.inf)
                 for x in self.series]
        self.bound = np.array(bound)
        #: |d| below which the general path's bound is this floor (2 |d| <= pi) and the series serve it
        self.d_max = [min(b, 0.5 * BOUND_MIN_RAD_S) for b in bound]
        self.w0, self.max_rate = p.w0.tolist(), p.max_rate.tolist()
        self.keys, self.stacks = {}, {}

    #: rate keys kept (their terms: four ints each) and coefficient stacks kept (one per distinct terms, ~1.3 MB
    #: each for the Table-1 device's 3 axes: a streamed rate's keys number hundreds, their terms a few)
    MAX_KEYS = 4096
    MAX_STACKS = 6

    def at(self, key: tuple) -> tuple:
        """``(n1, n2, t1n, t2n, c6, st, rdd, rdn)`` for the rate key ``key``: the state's and the deterministic
        readout's terms ``n1 x n2``, the noise readout's ``t1n x t2n`` (the rule to
        :data:`~gyro_sim.emulator.closed_loop_fast.NOISE_SERIES_TOL`, as the general path's noise rows), and the
        stacks of those terms: ``rdd (a, n_d, 2 n1 n2 r_r)``, ``rdn (a, r, 2 t1n t2n r_r)`` (:data:`MAX_KEYS`
        keys' terms and :data:`MAX_STACKS` stacks kept)."""
        terms = self.keys.get(key)
        if terms is None:
            if len(self.keys) >= self.MAX_KEYS:
                self.keys.clear()
            terms = self.keys[key] = self._terms(key)
        got = self.stacks.get(terms)
        if got is None:
            if len(self.stacks) >= self.MAX_STACKS:
                self.stacks.pop(next(iter(self.stacks)))
            got = self.stacks[terms] = terms + self._stacks(*terms)
        return got

    def _terms(self, key: tuple) -> tuple:
        from gyro_sim.emulator.closed_loop_fast import NOISE_SERIES_TOL, _series_terms

        n1 = n2 = t1n = t2n = 1
        for i, ser in enumerate(self.series):
            t1, t2 = _series_terms(ser, 2.0 ** key[i], float(self.bound[i]))
            n1, n2 = max(n1, t1), max(n2, t2)
            if self.r:
                t1, t2 = _series_terms(ser, 2.0 ** key[i], float(self.bound[i]), NOISE_SERIES_TOL)
                t1n, t2n = max(t1n, t1), max(t2n, t2)
        return n1, n2, min(t1n, n1), min(t2n, n2)

    def _stacks(self, n1: int, n2: int, t1n: int, t2n: int) -> tuple:
        p, nd = self.point, self.cols - (self.r or 0)
        p.setup(n1, n2, self.bound, self.cols, self.r)
        st = np.stack([x[1] for x in p.stacks])
        # the readout rows (a, cols, n1, n2, rr): the deterministic columns on all terms, the noise on its own
        rdc = np.stack([x[2].view(complex).reshape(self.cols, n1, n2, -1) for x in p.stacks])
        a = rdc.shape[0]
        rdd = np.ascontiguousarray(rdc[:, :nd]).view(float).reshape(a, nd, -1)
        rdn = np.ascontiguousarray(rdc[:, nd:, :t1n, :t2n]).view(float).reshape(a, self.cols - nd,
                                                                               2 * t1n * t2n * rdc.shape[4])
        return p.c6, st, rdd, rdn


#: plans an integrator keeps (the mode-matching pilot alternates two points every update window)
PLANS_KEPT = 4


def _plan(integ):
    """The integrator's plan at its installed series, kept by their identities (the last :data:`PLANS_KEPT`)."""
    plans = integ.__dict__.setdefault("_tick_plans", {})
    key = tuple(id(x) for x in integ.series)
    plan = plans.get(key)
    if plan is None or any(a is not b for a, b in zip(plan.series, integ.series, strict=True)):
        plan = _Plan(integ)
        if len(plans) >= PLANS_KEPT:
            plans.pop(next(iter(plans)))
    else:
        del plans[key]  # the most recently used last
    plans[key] = plan
    return plan


def _loop_arrays(integ) -> tuple:
    """The drive loops' gains as the kernel takes them, ``(w_start, k_pll) (2, a)`` and ``par`` (kept on the
    integrator for its loop dict's values)."""
    lp = integ.loop
    vals = (lp["w_start"], lp["k_pll"], lp["target_m"], lp["agc_gain"], lp["lock_phase_rad"],
            lp["lock_amplitude_fraction"], integ.T_s)
    got = integ.__dict__.get("_tick_loop")
    if got is None or any(a is not b for a, b in zip(got[0], vals, strict=True)):
        zero = np.zeros(len(integ.w))
        loop = np.stack([zero + vals[0], zero + vals[1]])
        par = np.array([vals[6], vals[2], vals[3], vals[4], vals[5]], dtype=float)
        got = integ._tick_loop = (vals, loop, par)
    return got[1], got[2]


def run_one_period(integ, omega: np.ndarray, extra):
    """One period ``omega (1, a)`` of :func:`~gyro_sim.emulator.closed_loop_fast.run_two_pass` in the module
    docstring's kernel; returns the same tuple, or None (before any draw or state change) where the plan does
    not serve the period."""
    plan = _plan(integ)
    om = omega[0]
    if not plan.serves:
        return None
    key = []
    for i, (o, w) in enumerate(zip(om.tolist(), integ.w.tolist(), strict=True)):
        if abs(o) > plan.max_rate[i] or abs(w - plan.w0[i]) > plan.d_max[i]:
            return None
        key.append(max(math.frexp(o)[1], MIN_EXPONENT) if o else MIN_EXPONENT)  # frexp(0) is 0: 1 rad/s's terms
    n1, n2, t1n, t2n, c6, st, rdd, rdn = plan.at(tuple(key))
    a, nd = om.shape[0], integ.n_det
    xi = integ.rng.standard_normal((1, a, plan.r))[0] if plan.r else np.empty((a, 0))  # the general path's draw
    ex = np.zeros((a, nd - 6)) if extra is None else extra[0]
    loop, par = _loop_arrays(integ)
    s = np.array(integ.s, dtype=float)
    th, wl = np.array(integ.theta, dtype=float), np.array(integ.w, dtype=float)
    f0, pint = np.array(integ.f0, dtype=float), np.array(integ.pll_int, dtype=float)
    x, tail = np.array(integ.x, dtype=complex), np.array(integ.tail, dtype=complex)
    w_used = wl.copy()
    bb, th_end, err_amp = np.empty((1, a), dtype=complex), np.empty((1, a)), np.empty((1, 2, a))
    locked = np.empty((1, a), dtype=np.bool_)
    # the extents are checked (tick_kernel) at a plan's first tick and whenever an array that can change shape
    # between ticks has: the plan's own arrays and the integrator's constant ones keep theirs (module docstring)
    sig = (n1, n2, t1n, t2n, ex.shape, xi.shape, x.shape, tail.shape, integ._euler.shape, integ._cfxs.shape)
    kernel = _tick if plan.checked == sig else tick_kernel
    kernel(n1, n2, t1n, t2n, np.ascontiguousarray(om, dtype=float),
           np.ascontiguousarray(integ.omega_prev, dtype=float), integ._euler, integ._xs, integ._cfxs, ex, xi,
           np.empty((a, plan.cols)), c6, st, rdd, rdn,
           np.asarray(plan.point.w0, dtype=float), s, th, wl, f0, pint, x, tail, integ._out_x,
           np.ascontiguousarray(integ.demod._AR_T), loop, par, bb, th_end, err_amp, locked)
    plan.checked = sig
    integ.s, integ.theta, integ.w, integ.f0, integ.pll_int, integ.x, integ.tail = s, th, wl, f0, pint, x, tail
    integ.omega_prev = om.copy()
    return bb, s[None].copy(), th_end, w_used[None], locked


def tick_kernel(n1, n2, t1n, t2n, om, prev, euler, xs, cfxs, ex, xi, U, c6, st, rdd, rdn, w0, s, th, wl, f0, pint, x,
                tail, out_x, ar_t, loop, par, bb, th_end, err_amp, locked) -> None:
    """:func:`_tick` after a check of every extent it indexes (compiled code has none); ``ValueError`` names the
    array. Per axis (``a``): ``cfxs (a, 2)`` the centrifugal load per rate squared, ``ex (a, n_d - 6)`` the real
    device's inputs, ``xi (a, r)`` the noise normals, ``U (a, cols = n_d + r)`` the input vector's buffer;
    ``c6 (a, n_z 4, 6)``, ``st (a, cols - 6, n_z 4)`` (``n_z = n1 n2``), the readout's ``rdd (a, n_d, 2 n_z r_r)``
    and ``rdn (a, r, 2 t1n t2n r_r)`` (``t1n <= n1, t2n <= n2``); the state ``s (a, 4), th, wl, f0, pint (a,)``,
    the LPF's ``x (a, n)`` and the FIR tails ``tail (a, r_r - n - 1)``, updated in place (``n``: ``ar_t (n, n)``,
    ``out_x (n,)``); ``loop (2, a)``: ``w_start`` and ``k_pll``; ``par``: ``T, target, agc, lock phase, lock
    amplitude fraction``; written: ``bb, th_end, locked (1, a)``, ``err_amp (1, 2, a)``."""
    a, nz, nd = om.shape[0], n1 * n2, 6 + ex.shape[1]
    cols, nn = U.shape[1], ar_t.shape[0]
    rr = rdd.shape[2] // max(1, 2 * nz)
    n_tail = max(nn + 1, rr - nn - 1)
    for name, arr, ax, need in (("prev", prev, 0, a), ("euler", euler, 0, a), ("xs", xs, 0, a), ("cfxs", cfxs, 0, a),
                                ("ex", ex, 0, a), ("xi", xi, 0, a), ("xi cols", xi, 1, cols - nd), ("U", U, 0, a),
                                ("U cols", U, 1, nd), ("c6", c6, 0, a), ("c6 rows", c6, 1, nz * 4),
                                ("c6 cols", c6, 2, 6), ("st", st, 0, a), ("st cols", st, 1, cols - 6),
                                ("st rows", st, 2, nz * 4), ("rdd", rdd, 0, a), ("rdd cols", rdd, 1, nd),
                                ("rdn", rdn, 0, a), ("rdn cols", rdn, 1, cols - nd),
                                ("rdn rows", rdn, 2, 2 * t1n * t2n * rr),
                                ("w0", w0, 0, a), ("s", s, 0, a), ("s rows", s, 1, 4), ("th", th, 0, a),
                                ("wl", wl, 0, a), ("f0", f0, 0, a), ("pint", pint, 0, a), ("x", x, 0, a),
                                ("x cols", x, 1, nn), ("tail", tail, 0, a), ("tail cols", tail, 1, n_tail),
                                ("out_x", out_x, 0, nn), ("ar_t cols", ar_t, 1, nn), ("loop", loop, 0, 2),
                                ("loop axes", loop, 1, a), ("par", par, 0, 5), ("bb", bb, 1, a),
                                ("th_end", th_end, 1, a), ("err_amp", err_amp, 2, a), ("locked", locked, 1, a)):
        if arr.shape[ax] < need:
            raise ValueError(f"tick_kernel: {name} has {arr.shape[ax]} along axis {ax}, needs {need}")
    if rdd.shape[2] != 2 * nz * rr or rr <= nn:
        raise ValueError(f"tick_kernel: rdd has {rdd.shape[2]} rows, not 2 x {nz} terms x r_r readout rows (> {nn})")
    if not (1 <= t1n <= n1 and 1 <= t2n <= n2) or cols < nd:
        raise ValueError(f"tick_kernel: noise terms {t1n} x {t2n} beyond {n1} x {n2}, or {cols} columns below {nd}")
    _tick(n1, n2, t1n, t2n, om, prev, euler, xs, cfxs, ex, xi, U, c6, st, rdd, rdn, w0, s, th, wl, f0, pint, x, tail,
          out_x, ar_t, loop, par, bb, th_end, err_amp, locked)


@numba.njit(cache=True, nogil=True)
def _tick(n1, n2, t1n, t2n, om, prev, euler, xs, cfxs, ex, xi, U, c6, st, rdd, rdn, w0, s, th, wl, f0, pint, x, tail,
          out_x, ar_t, loop, par, bb, th_end, err_amp, locked):  # pragma: no cover
    """The module docstring's period for every axis, then the drive loops, the FIR tails and the LPF."""
    a, nz, nd = om.shape[0], n1 * n2, 6 + ex.shape[1]
    cols, nn = U.shape[1], ar_t.shape[0]
    rr = rdd.shape[2] // (2 * nz)
    nzn = t1n * t2n
    z = np.empty(nz)
    q = np.empty(nz * 4)
    acc = np.empty(2 * nz * rr)
    accn = np.empty(2 * nzn * rr)
    R = np.empty(rr, dtype=np.complex128)
    xn = np.empty(nn, dtype=np.complex128)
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
        o2 = om[i] ** 2
        for c in range(2):
            u[6 + c] = o2 * cfxs[i, c]
        for c in range(nd - 6):
            u[6 + c] = u[6 + c] + ex[i, c] if c < 2 else ex[i, c]
        for c in range(cols - nd):
            u[nd + c] = xi[i, c]
        monomials(z, n1, n2, om[i], wl[i] - w0[i])
        for j in range(nz * 4):  # the state rows: the six per-period columns, then the known inputs
            v = 0.0
            for c in range(6):
                v += c6[i, j, c] * u[c]
            q[j] = v
        for c in range(cols - 6):
            uc = u[6 + c]
            for j in range(nz * 4):
                q[j] += st[i, c, j] * uc
        for j in range(2 * nz * rr):  # the readout rows: an axpy per input column, deterministic then noise
            acc[j] = 0.0
        for c in range(nd):
            uc = u[c]
            for j in range(2 * nz * rr):
                acc[j] += rdd[i, c, j] * uc
        for j in range(2 * nzn * rr):
            accn[j] = 0.0
        for c in range(cols - nd):
            uc = u[nd + c]
            for j in range(2 * nzn * rr):
                accn[j] += rdn[i, c, j] * uc
        cs, sn = math.cos(th[i]), math.sin(th[i])
        for k in range(rr):
            yr, yi = 0.0, 0.0
            for t in range(nz):
                yr += z[t] * acc[2 * (t * rr + k)]
                yi += z[t] * acc[2 * (t * rr + k) + 1]
            for n in range(t1n):
                for m in range(t2n):
                    zt, t = z[n * n2 + m], n * t2n + m
                    yr += zt * accn[2 * (t * rr + k)]
                    yi += zt * accn[2 * (t * rr + k) + 1]
            R[k] = complex(yr * cs + yi * sn, yi * cs - yr * sn)  # (yr + i yi) e^{-i theta}
        for k in range(nn + 1):  # this period's FIR head and the last one's tail, then the LPF
            R[k] += tail[i, k]
        out = R[nn]
        for k in range(nn):
            out += x[i, k] * out_x[k]
        for k in range(nn):
            v2 = R[k]
            for j in range(nn):
                v2 += x[i, j] * ar_t[j, k]
            xn[k] = v2
        for k in range(nn):
            x[i, k] = xn[k]
        for k in range(rr - nn - 1):
            tail[i, k] = R[nn + 1 + k]
        bb[0, i] = out
        for r in range(4):
            v = 0.0
            for t in range(nz):
                v += z[t] * q[t * 4 + r]
            s[i, r] = v
    drive_loops(0, s, th, wl, f0, pint, th_end, err_amp, par[0], loop[0], loop[1], par[1], par[2])
    for i in range(a):
        locked[0, i] = abs(err_amp[0, 0, i]) < par[3] and abs(err_amp[0, 1, i] / par[1] - 1.0) < par[4]
