r"""The closed-loop drive's state pass, period by period, compiled: the state rows and the PLL/AGC rules.

:func:`gyro_sim.emulator.closed_loop_fast.run_two_pass` splits a closed-loop run into a state pass
(the four mechanical rows of each period's map, then the drive loops, which need them before the
next period can start) and a readout pass (everything else, all periods at once). The state pass is
a recursion: period ``k`` needs ``w_k`` and ``F_{0,k}``, which the loops set from ``s_k``. Its
arithmetic per period and axis is

.. math::

    s_{k+1} = \sum_t z_{k,t}\,\big(C^{(6)}_t (s_k, \operatorname{Re}, \operatorname{Im} F_0 e^{i\theta_k})
              + p_{k,t}\big),\qquad z_k = (\Omega_k^n d_k^m),\ d_k = w_k - w_0,

(the real state rows of the bivariate series, ``C6 (n_z 4, 6)`` per term, and ``p``, the inputs
known up front already applied), a rate step's Euler kick before it, ``s'_{2:4} += \Delta\Omega\,
(-M^{-1} E)(s_{0:2} + x_s)``, and after it the carrier path's loop rules
(:mod:`gyro_sim.emulator.closed_loop`):
``theta_{k+1} = (theta_k + w_k T) mod 2 pi``, ``env = (q - i q'/w_k) e^{-i theta_{k+1}}``,
``e = arg(i env)``, ``I += e T``, ``w_{k+1} = w_{start} + k_{PLL} I``,
``F_{0,k+1} = max(F_{0,k} (1 + g (a^* - |env|)/a^*), 0)``.

About 40 floating-point operations per term and axis, ~2 us per period for 3 axes in Python's
interpreter even as scalar code, ~30 us with numpy's small-array calls: the interpreter, not the
arithmetic, was the cost (issue 18, item 6). Compiled with numba (a loop over scalars, no
temporaries, the GIL released) the same recursion costs well under a microsecond per period. The
PLL's phase detector (``atan2``), its NCO phase and the AGC's clamp are not linear, so this pass
cannot be folded into a closed form as the open-loop device's batches are; it is compiled instead.

The kernel runs the periods ``[k_from, k_to)`` of one block (the series' terms, ``C6`` and ``p``
fixed through it) and stops at the first period whose rate or NCO offset leaves the series'
reach: the caller runs that period with its full map (:func:`~gyro_sim.emulator.closed_loop_fast.run_two_pass`)
and resumes. The result equals the numpy stepping to the order of its sums (tested against the
interpreted kernel, ``_state_block.py_func``, and the one-pass stepping). The compiled code has no bounds
checks, so :func:`state_block` checks every extent it indexes first.

:func:`terms_rule` is the series' truncation rule (:meth:`RateFrequencySeries.terms
<gyro_sim.emulator.period_map.RateFrequencySeries.terms>`: the largest row and column of the terms
``size_nm q_1^n q_2^m`` above ``tol``) on powers the caller computed as the rule does: the same products in
the same order, so the same numbers of terms (tested against the rule on a grid of arguments). A one-period
call asks for it ~9 times, at a rate and NCO offset that change every period; the interpreted rule took
~50 us a call.
"""
from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["state_block", "drive_loops", "terms_rule", "monomials"]


@numba.njit(cache=True, nogil=True)
def drive_loops(k, s, th, wl, f0, pint, th_end, err_amp, T, w_start, k_pll, target, agc):  # pragma: no cover
    """The loop rules of the module docstring after period ``k`` for every axis, in place; ``th_end[k]`` and
    ``err_amp[k] = (e, |env|)`` recorded, and ``(F_0, I)`` after them in rows 2-3 if ``err_amp`` has them (a batch
    that may be cut: :meth:`~gyro_sim.emulator.closed_loop.ClosedLoopIntegrator.cut_last_batch`)."""
    two_pi = 2.0 * math.pi
    for i in range(s.shape[0]):
        wi = wl[i]
        t = (th[i] + wi * T) % two_pi
        c, sn, v = math.cos(t), math.sin(t), s[i, 2] / wi
        re = s[i, 0] * c - v * sn  # env = (q - i q'/w) e^{-i theta}
        im = -s[i, 0] * sn - v * c
        amp, e = math.hypot(re, im), math.atan2(re, -im)  # |env|, arg(i env)
        th[i] = t
        pint[i] += e * T
        wl[i] = w_start[i] + k_pll[i] * pint[i]
        f0[i] = max(f0[i] * (1.0 + agc * (target - amp) / target), 0.0)
        err_amp[k, 0, i] = e
        err_amp[k, 1, i] = amp
        if err_amp.shape[1] >= 4:  # a batch's record: the period-end drive force and PLL integrator too
            err_amp[k, 2, i] = f0[i]
            err_amp[k, 3, i] = pint[i]
        th_end[k, i] = t


@numba.njit(cache=True, nogil=True)
def monomials(z, n1, n2, om, d):  # pragma: no cover
    """``z[n n2 + m] = Omega^n d^m`` for ``n < n1, m < n2``, the powers by repeated products."""
    pn = 1.0
    for n in range(n1):
        p = pn
        for m in range(n2):
            z[n * n2 + m] = p
            p *= d
        pn *= om


@numba.njit(cache=True, nogil=True)
def terms_rule(size, p1, p2, tol, cap1, cap2):  # pragma: no cover
    """``(n1, n2)``: the largest ``n, m`` with ``size[n, m] (p1[n] p2[m]) > tol``, plus 2, at most ``cap1, cap2``;
    ``(1, 1)`` if none (``size (n1, n2)``; ``p1, p2`` the powers of the two relative arguments)."""
    r_max, c_max = -1, -1
    for n in range(size.shape[0]):
        for m in range(size.shape[1]):
            if size[n, m] * (p1[n] * p2[m]) > tol:
                if n > r_max:
                    r_max = n
                if m > c_max:
                    c_max = m
    if r_max < 0:
        return 1, 1
    return min(cap1, r_max + 2), min(cap2, c_max + 2)


def check_batch(n1, n2, omega, prev, kick, euler, xs, U, Z, th0, w_used, s_end, s, th, wl, f0, pint, th_end,
                err_amp, w_start, k_pll, fast_ok, pt) -> None:
    """The extents :func:`_state_block` indexes in a batch's arrays (compiled code has no bounds checks: a short
    array would be written past its end); ``ValueError`` names the array. Once per batch; :func:`state_block`
    checks its block's own arrays."""
    n, a = omega.shape
    for name, arr, ax, need in (("prev", prev, 0, n), ("kick", kick, 0, n), ("U", U, 0, n), ("U cols", U, 2, 6),
                                ("Z", Z, 0, n), ("Z terms", Z, 2, n1 * n2), ("th0", th0, 0, n),
                                ("w_used", w_used, 0, n), ("s_end", s_end, 0, n), ("th_end", th_end, 0, n),
                                ("err_amp", err_amp, 0, n), ("fast_ok", fast_ok, 0, n), ("pt", pt, 0, n),
                                ("s rows", s, 1, 4), ("s_end rows", s_end, 2, 4), ("err_amp rows", err_amp, 1, 2)):
        if arr.shape[ax] < need:
            raise ValueError(f"state_block: {name} has {arr.shape[ax]} along axis {ax}, needs {need}")
    for name, arr, ax in (("euler", euler, 0), ("xs", xs, 0), ("th", th, 0), ("wl", wl, 0), ("f0", f0, 0),
                          ("pint", pint, 0), ("w_start", w_start, 0), ("k_pll", k_pll, 0), ("prev", prev, 1),
                          ("U", U, 1), ("Z", Z, 1), ("th0", th0, 1), ("w_used", w_used, 1), ("s_end", s_end, 1),
                          ("th_end", th_end, 1), ("err_amp", err_amp, 2), ("s", s, 0)):
        if arr.shape[ax] < a:
            raise ValueError(f"state_block: {name} has {arr.shape[ax]} axes along axis {ax}, needs {a}")


def state_block(k_from, k_to, b0, held, n1, n2, omega, prev, kick, euler, xs, c6, pre, w0, b_lo, b_hi, fast_ok, pt,
                U, Z, th0, w_used, s_end, s, th, wl, f0, pint, th_end, err_amp, T, w_start, k_pll, target, agc):
    """:func:`_state_block` after a check of its block's arrays (the batch's: :func:`check_batch`, once):
    ``c6 (P, a, nz 4, 6)`` and ``w0, b_lo, b_hi (P, a)`` per operating point, ``pre (a, m, nz 4)`` of the block
    from ``b0``, the points ``pt`` of its periods below ``P``; ``ValueError`` names the array."""
    nz, a, npt = (n2 if held else n1 * n2), s.shape[0], c6.shape[0]
    for name, arr, ax, need in (("c6 rows", c6, 2, nz * 4), ("c6 axes", c6, 1, a), ("pre", pre, 1, k_to - b0),
                                ("pre rows", pre, 2, nz * 4), ("pre axes", pre, 0, a), ("w0", w0, 1, a),
                                ("b_lo", b_lo, 1, a), ("b_hi", b_hi, 1, a), ("w0 points", w0, 0, npt),
                                ("b_lo points", b_lo, 0, npt), ("b_hi points", b_hi, 0, npt)):
        if arr.shape[ax] < need:
            raise ValueError(f"state_block: {name} has {arr.shape[ax]} along axis {ax}, needs {need}")
    if not (b0 <= k_from <= k_to <= min(len(pt), len(fast_ok))):
        raise ValueError(f"state_block: periods [{k_from}, {k_to}) not in the block from {b0}")
    if k_to > k_from and not (0 <= pt[k_from:k_to].min() and pt[k_from:k_to].max() < npt):
        raise ValueError(f"state_block: a point index outside the {npt} points")
    return _state_block(k_from, k_to, b0, held, n1, n2, omega, prev, kick, euler, xs, c6, pre, w0, b_lo, b_hi,
                        fast_ok, pt, U, Z, th0, w_used, s_end, s, th, wl, f0, pint, th_end, err_amp,
                        T, w_start, k_pll, target, agc)


@numba.njit(cache=True, nogil=True)
def _state_block(k_from, k_to, b0, held, n1, n2, omega, prev, kick, euler, xs, c6, pre, w0, b_lo, b_hi, fast_ok,
                 pt, U, Z, th0, w_used, s_end, s, th, wl, f0, pint, th_end, err_amp,
                 T, w_start, k_pll, target, agc):  # pragma: no cover
    """Periods ``[k_from, k_to)`` of the block starting at ``b0`` (module docstring), period ``k`` on the
    operating point ``pt[k]`` (its ``c6``, ``w0`` and bounds); returns the first period it did not run
    (``k_to``: all of them). ``z[n n2 + m] = Omega^n d^m`` (``n1 n2`` terms); ``held``: the rate's powers
    are in ``c6``/``pre``, whose ``n2`` terms take the first ``n2``, ``d^m``. Writes ``U[k, :, :6]``,
    ``Z[k]``, ``th0[k]``, ``w_used[k]``, ``s_end[k]`` and the state ``s, th, wl, f0, pint`` in place."""
    a = s.shape[0]
    nz = n2 if held else n1 * n2
    q = np.empty(nz * 4)
    for k in range(k_from, k_to):
        j, q_pt = k - b0, pt[k]
        if not fast_ok[k]:
            return k
        for i in range(a):
            if not (b_lo[q_pt, i] <= wl[i] <= b_hi[q_pt, i]):
                return k
        if kick[k]:
            for i in range(a):
                dw = omega[k, i] - prev[k, i]
                x0, x1 = s[i, 0] + xs[i, 0], s[i, 1] + xs[i, 1]
                s[i, 2] += dw * (euler[i, 0, 0] * x0 + euler[i, 0, 1] * x1)
                s[i, 3] += dw * (euler[i, 1, 0] * x0 + euler[i, 1, 1] * x1)
        for i in range(a):
            u = U[k, i]
            for r in range(4):
                u[r] = s[i, r]
            u[4] = f0[i] * math.cos(th[i])
            u[5] = f0[i] * math.sin(th[i])
            th0[k, i] = th[i]
            w_used[k, i] = wl[i]
            z = Z[k, i]  # always all n1 n2 terms; with the rate held the first n2 (n = 0) are d^m
            monomials(z, n1, n2, omega[k, i], wl[i] - w0[q_pt, i])
            for r in range(nz * 4):
                acc = pre[i, j, r]
                for c in range(6):
                    acc += c6[q_pt, i, r, c] * u[c]
                q[r] = acc
            for r in range(4):
                acc = 0.0
                for t in range(nz):
                    acc += z[t] * q[t * 4 + r]
                s[i, r] = acc
            for r in range(4):
                s_end[k, i, r] = s[i, r]
        drive_loops(k, s, th, wl, f0, pint, th_end, err_amp, T, w_start, k_pll, target, agc)
    return k_to

