r"""The closed-loop drive's output-rate stepping split into the part the loops need and the part they do not.

:class:`~gyro_sim.emulator.closed_loop.ClosedLoopIntegrator` steps period ``k`` with the map
``M(Omega_k, w_k)`` of its held rate and NCO frequency, ``y_k = M u_k``. Only the first four rows
(the period-end mechanical state ``s_{k+1}``) feed back: the PLL and AGC read the drive pickoff
envelope from ``s_{k+1}`` and set ``w_{k+1}`` and ``F_{0,k+1}``. The readout rows (the FIR head and
tail projections of :mod:`gyro_sim.emulator.period_map`) and the LPF behind them are linear in the
period's inputs and never feed back. So a run is done in two passes, with the same arithmetic
meaning as one:

1. **State pass**, period by period: with the bivariate series ``M = sum_{n,m} C_nm Omega^n d^m``
   (``d = w - w0``; :class:`~gyro_sim.emulator.period_map.RateFrequencySeries`),
   ``s_{k+1} = Re( sum_{n,m} Omega_k^n d_k^m C_nm[:4] ) u_k`` -- ``u_k`` is real (state, the drive
   phasor's real and imaginary parts, constant forces, the unit normals ``xi_k`` of the noise), so
   the real parts of the coefficients suffice. The coefficient stack of all ``n1 n2`` terms is one
   ``(n1 n2, 4 cols)`` matrix per axis: two small products per period for all axes at once, then
   the drive loops. The period's ``u_k``, the monomials ``z_k = (Omega_k^n d_k^m)`` and the carrier
   phase ``theta_k`` are kept.
2. **Readout pass**, all periods at once: ``r_k = e^{-i theta_k} z_k . (C[4:] u_k)`` -- one real GEMM
   of the kept ``u`` against the stacked readout coefficients per block of periods -- then the FIR
   tails carried into the next period and the LPF over the periods in its exact modal form
   (:meth:`~gyro_sim.emulator.output_rate.OutputRateIntegrator._lowpass`).

The numbers of terms ``(n1, n2)`` come from the series' own truncation rule
(:meth:`~gyro_sim.emulator.period_map.RateFrequencySeries.terms`: the neglected terms below ``1e-16``
of the map) at the batch's largest ``|Omega|`` and at a frequency bound ``b``: twice the largest
``|d|`` at the batch start, at least ``0.02`` of the series' reach (the PLL's noise jitter of ``w``
is ~0.1 rad/s, the bound ~3 rad/s), at most the reach. A period whose ``|d|`` leaves ``b`` (the
start-up's pull-in, a re-tuned drive) or whose rate leaves the series' reach takes its full map as
before (the series at its own terms, or the exact map) and its readout rows at once. With the rate
held through a block of periods (:data:`READOUT_BLOCK`) the rate's powers are summed into the
block's coefficients first (``n2`` terms instead of ``n1 n2``). The inputs known up front (constant
forces, tone, the noise normals) reach the state rows through one GEMM per block; only the state
and the drive phasor are applied per period, and the PLL/AGC rules run on floats per axis. The
noise normals are drawn for the whole batch up front, period-major: the same stream as one draw per
period. The result differs from the one-pass stepping by the order of the sums only (measured
~2e-12 rad/s of the rate channel, 6e-14 of full scale, over 1200 noisy periods); the default device
keeps the one-pass code (:mod:`gyro_sim.emulator.closed_loop`; pinned bit for bit), every real
device's maps take this one.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["run_two_pass"]

#: periods per block of the readout GEMM (bounds its temporaries)
READOUT_BLOCK = 256


class SpeculationAbort(Exception):
    """A scheduled batch met a period outside its series' reach (the caller runs it window by window)."""


def _stacks(ser, n1: int, n2: int, cols: int):
    """A series' coefficient stacks for ``(n1, n2)`` terms and the first ``cols`` input columns, cached on
    it: the real state rows split by input, ``(6, n1 n2 4)`` for the state and drive phasor and
    ``(cols - 6, n1 n2 4)`` for the rest, and the readout rows as interleaved real ``(cols, 2 n1 n2 rr)``."""
    cache = ser.__dict__.setdefault("_two_pass", {})
    got = cache.get((n1, n2, cols))
    if got is None:
        c = ser.coef[:n1, :n2, :, :cols]  # (n1, n2, rows, cols)
        if c.shape[0] < n1:  # a held rate's series: no rate powers beyond the 0th (used at that rate only)
            c = np.concatenate([c, np.zeros((n1 - c.shape[0],) + c.shape[1:], dtype=c.dtype)])
        st = np.moveaxis(c[:, :, :4].real, 3, 0).reshape(cols, -1)  # (cols, n1 n2 4)
        rd = np.ascontiguousarray(np.moveaxis(c[:, :, 4:], 3, 0)).reshape(cols, -1)  # (cols, n1 n2 rr)
        got = cache[(n1, n2, cols)] = (np.ascontiguousarray(st[:6]), np.ascontiguousarray(st[6:]), rd.view(float))
    return got


class _Segment:
    """The periods ``[start, stop)`` of a batch on one operating point: its series per axis and their terms."""

    def __init__(self, start: int, stop: int, series: list):
        self.start, self.stop, self.series = start, stop, list(series)
        self.w0 = np.array([x.w0 for x in self.series])

    def setup(self, omega, n1: int, n2: int, bound, cols: int) -> None:
        seg = omega[self.start:self.stop]
        self.stacks = [_stacks(x, n1, n2, cols) for x in self.series]
        self.c6 = np.stack([np.ascontiguousarray(x[0].T) for x in self.stacks])  # (a, n1 n2 4, 6)
        ok = np.all(np.abs(seg) <= np.array([x.max_rate_rad_s for x in self.series]), axis=1)
        for i, x in enumerate(self.series):  # a held rate's series serves that rate only
            if getattr(x, "held_om", None) is not None:
                ok &= seg[:, i] == x.held_om
        self.fast_ok = ok
        self.b_lo, self.b_hi = (self.w0 - bound).tolist(), (self.w0 + bound).tolist()


def _terms(segs, om_abs: np.ndarray, w: np.ndarray):
    """``(n1, n2, bound)`` for the batch: the series' terms at ``|Omega|`` max and the frequency bound ``b``
    (per axis, from the first segment's centres)."""
    n1 = n2 = 1
    bound = np.empty(len(w))
    for i, ser in enumerate(segs[0].series):
        d_abs = max(abs(w[i] - sg.w0[i]) for sg in segs)
        bound[i] = min(ser.max_dw_rad_s, max(2.0 * d_abs, 0.02 * ser.max_dw_rad_s))
    for sg in segs:
        for i, ser in enumerate(sg.series):
            t1, t2 = ser.terms(float(om_abs[i]), float(bound[i]))
            n1, n2 = max(n1, t1), max(n2, t2)
    return n1, n2, bound


def _inputs(integ, omega, extra, cols: int):
    """The periods' input vectors ``(n, a, cols)`` but the state and drive phasor (written per period)."""
    n, a = omega.shape
    nd = integ.n_det
    U = np.zeros((n, a, cols))
    U[:, :, 6:8] = (omega**2)[:, :, None] * integ._cfxs[None]
    if extra is not None:
        U[:, :, 6:8] += extra[:, :, :2]
        U[:, :, 8:nd] = extra[:, :, 2:]
    if cols > nd:
        if integ._xi_source is not None:
            U[:, :, nd:] = np.swapaxes(integ._xi_source(n), 0, 1)
        else:
            U[:, :, nd:] = integ.rng.standard_normal((n, a, cols - nd))
    return U


def run_two_pass(integ, omega: np.ndarray, extra=None, schedule=None):
    """:meth:`ClosedLoopIntegrator.run <gyro_sim.emulator.closed_loop.ClosedLoopIntegrator.run>` in two
    passes (module docstring); same arguments and returns. ``schedule``: ``[(start, series per axis)]``,
    the operating point from each start on (the mode-matching pilot's alternation; points that differ in
    their stiffness only: no re-referencing between them); None: the installed series throughout. A
    scheduled period outside its series' reach raises :class:`SpeculationAbort`."""
    n, a = omega.shape
    sched = schedule if schedule is not None else [(0, integ.series)]
    segs = [_Segment(st, (sched[j + 1][0] if j + 1 < len(sched) else n), sr) for j, (st, sr) in enumerate(sched)]
    noise = integ.noisy or integ._xi_source is not None
    cols = segs[0].series[0].coef.shape[3] if noise else integ.n_det
    n1, n2, bound = _terms(segs, np.abs(omega).max(axis=0), integ.w)
    for sg in segs:
        sg.setup(omega, n1, n2, bound, cols)
    U = _inputs(integ, omega, extra, cols)
    Z = np.empty((n, a, n1 * n2))
    th0 = np.empty((n, a))
    R = np.empty((n, a, segs[0].series[0].coef.shape[2] - 4), dtype=complex)
    slow = np.zeros(n, dtype=bool)
    out = _state_pass(integ, omega, U, Z, th0, R, slow, segs, n1, n2, cols, schedule is not None)
    _readout_pass(U, Z, th0, R, slow, segs, n1, n2, omega)
    nn = integ.n_iir
    v = R[:, :, :nn + 1].copy()
    v[0] += integ.tail
    v[1:] += R[:-1, :, nn + 1:]
    integ.tail = R[-1, :, nn + 1:].copy()
    bb = integ._lowpass(np.ascontiguousarray(np.transpose(v, (1, 2, 0))))
    return (bb,) + out


def _state_pass(integ, omega, U, Z, th0, R, slow, segs, n1, n2, cols, abort):
    """Pass 1 (module docstring): the state and the drive loops, period by period; the inputs known up
    front (constant forces, tone, noise) through the state rows per block of periods as one GEMM, the
    drive loops' scalar rules per axis in floats."""
    n, a = omega.shape
    pre_buf = np.empty((a, min(n, READOUT_BLOCK), n1 * n2 * 4))
    s_end = np.empty((n, a, 4))
    th_end = np.empty((n, a))
    w_used = np.empty((n, a))
    err_amp = np.empty((n, 2, a))
    lp = integ.loop
    target, agc, T = float(lp["target_m"]), float(lp["agc_gain"]), integ.T_s
    w_start, k_pll = np.broadcast_to(lp["w_start"], (a,)).tolist(), np.broadcast_to(lp["k_pll"], (a,)).tolist()
    om_pw = omega[:, :, None, None] ** np.arange(n1)[:, None]  # (n, a, n1, 1)
    prev = np.concatenate([integ.omega_prev[None], omega[:-1]])
    kick = np.any(omega != prev, axis=1)
    m_pw = np.arange(n2)
    s = integ.s.copy()
    th, wl, f0, pint = integ.theta.tolist(), integ.w.tolist(), integ.f0.tolist(), integ.pll_int.tolist()
    two_pi, cos, sin, hypot, atan2 = 2 * math.pi, math.cos, math.sin, math.hypot, math.atan2
    ax = range(a)
    nxt, b0, sg = 0, 0, segs[0]
    for k in range(n):
        if k == nxt:  # a new block: within one segment and READOUT_BLOCK periods
            sg = next(x for x in segs if x.start <= k < x.stop)
            b0, nxt = k, min(k + READOUT_BLOCK, sg.stop)
            held = bool(np.all(omega[k:nxt] == omega[k]))
            c6, pre, nz = _block_terms(sg.stacks, sg.c6, pre_buf, U[k:nxt], omega[k], held, n1, n2)
            w0, b_lo, b_hi, fast_ok = sg.w0, sg.b_lo, sg.b_hi, sg.fast_ok[k - sg.start:nxt - sg.start]
        j = k - b0
        if kick[k]:
            s[:, 2:4] += (omega[k] - prev[k])[:, None] * np.einsum("aij,aj->ai", integ._euler, s[:, :2] + integ._xs)
        u = U[k]
        u[:, :4] = s
        u[:, 4:6] = [(f0[i] * cos(th[i]), f0[i] * sin(th[i])) for i in ax]
        th0[k] = th
        w_used[k] = wl
        if fast_ok[j] and all(b_lo[i] <= wl[i] <= b_hi[i] for i in ax):
            z = Z[k]
            if held:  # the rate's powers are in the block's coefficients: z = d^m
                np.power((w_used[k] - w0)[:, None], m_pw, out=z[:, :n2])
                zz = z[:, None, :n2]
            else:
                np.multiply(om_pw[k], (w_used[k] - w0)[:, None, None] ** m_pw, out=z.reshape(a, n1, n2))
                zz = z[:, None, :]
            q = np.matmul(c6, u[:, :6, None]).reshape(a, nz, 4)
            q += pre[:, j].reshape(a, nz, 4)
            s = np.matmul(zz, q)[:, 0]
        elif abort:
            raise SpeculationAbort(k)
        else:  # the full map of the period, its readout rows at once
            slow[k] = True
            y = np.stack([integ._map(i, float(omega[k, i]), wl[i])[:, :cols] @ u[i] for i in ax])
            R[k] = y[:, 4:] * np.exp(-1j * th0[k])[:, None]
            s = np.ascontiguousarray(y[:, :4].real)
        s_end[k] = s
        sl = s.tolist()
        for i in ax:  # the drive loops, as the carrier path: PLL on the phase, AGC on the amplitude
            wi = wl[i]
            t = (th[i] + wi * T) % two_pi
            c, sn, v = cos(t), sin(t), sl[i][2] / wi
            re, im = sl[i][0] * c - v * sn, -sl[i][0] * sn - v * c  # env = (q - i q'/w) e^{-i theta}
            amp, e = hypot(re, im), atan2(re, -im)  # |env|, arg(i env)
            th[i] = t
            pint[i] += e * T
            wl[i] = w_start[i] + k_pll[i] * pint[i]
            f0[i] = max(f0[i] * (1.0 + agc * (target - amp) / target), 0.0)
            err_amp[k, 0, i], err_amp[k, 1, i] = e, amp
        th_end[k] = th
    integ.s, integ.theta, integ.w, integ.f0, integ.pll_int = s, np.array(th), np.array(wl), np.array(f0), np.array(pint)
    integ.omega_prev = omega[-1].copy()
    locked = ((np.abs(err_amp[:, 0]) < lp["lock_phase_rad"])
              & (np.abs(err_amp[:, 1] / target - 1) < lp["lock_amplitude_fraction"]))
    return s_end, th_end, w_used, locked


def _block_terms(stacks, c6_full, pre_buf, U_blk, om, held: bool, n1: int, n2: int):
    """A block's state-row terms: the phasor/state coefficients ``c6 (a, nz 4, 6)``, the known inputs'
    share ``pre (a, m, nz 4)`` and ``nz`` (``n2`` with the rate held through the block: its powers
    summed into the coefficients, else ``n1 n2``)."""
    a, m = U_blk.shape[1], U_blk.shape[0]
    if not held:
        for i in range(a):
            np.matmul(U_blk[:, i, 6:], stacks[i][1], out=pre_buf[i, :m])
        return c6_full, pre_buf, n1 * n2
    c6 = np.empty((a, n2 * 4, 6))
    pre = pre_buf.reshape(-1)[:a * pre_buf.shape[1] * n2 * 4].reshape(a, pre_buf.shape[1], n2 * 4)
    for i in range(a):
        p = float(om[i]) ** np.arange(n1)
        c6[i] = np.tensordot(p, c6_full[i].reshape(n1, n2 * 4, 6), axes=1)
        st = np.tensordot(p, stacks[i][1].reshape(-1, n1, n2 * 4), axes=([0], [1]))
        np.matmul(U_blk[:, i, 6:], st, out=pre[i, :m])
    return c6, pre, n2


def _readout_pass(U, Z, th0, R, slow, segs, n1: int, n2: int, omega):
    """Pass 2 (module docstring): the readout rows of the series periods, one GEMM per block, segment and
    axis (a rate held through the block: the coefficients summed over its powers first, ``n2`` terms)."""
    rr = R.shape[2]
    for sg in segs:
        fast = sg.start + np.nonzero(~slow[sg.start:sg.stop])[0]
        for b0 in range(0, len(fast), READOUT_BLOCK):
            idx = fast[b0:b0 + READOUT_BLOCK]
            m = len(idx)
            for i in range(U.shape[1]):
                rd = sg.stacks[i][2]  # (cols, 2 n1 n2 rr)
                om = omega[idx, i]
                if np.all(om == om[0]):
                    rd = np.tensordot(float(om[0]) ** np.arange(n1), rd.reshape(-1, n1, 2 * n2 * rr), axes=([0], [1]))
                    P = (U[idx, i, :] @ rd).view(complex).reshape(m, n2, rr)
                    y = np.matmul(Z[idx, i, :n2][:, None, :], P)[:, 0]  # z[0, m] = d^m
                else:
                    P = (U[idx, i, :] @ rd).view(complex).reshape(m, n1 * n2, rr)
                    y = np.matmul(Z[idx, i][:, None, :], P)[:, 0]
                R[idx, i] = y * np.exp(-1j * th0[idx, i])[:, None]


def model_key(model, *extra) -> bytes:
    """A key of everything a model's period maps depend on (its numbers, exactly) and ``extra``."""
    parts = [repr(model.op).encode(), repr(extra).encode()]
    for name in ("mass_kg", "stiffness_bending_n_m", "stiffness_electrostatic_n_m", "centrifugal_kg", "damping_n_s_m",
                 "euler_kg", "static_offset_m"):
        parts.append(np.asarray(getattr(model, name), dtype=float).tobytes())
    parts.append(np.array([model.coriolis_kg, model.drive_force_per_vac_n_v, model.stiffness_coupling_n_m]).tobytes())
    return b"|".join(parts)


class SeriesCache:
    r"""The bivariate series of the operating points a closed-loop run stays at (rent or buy).

    After a rebuild (:meth:`RealDevice._swap_closed <gyro_sim.emulator.real_device.RealDevice._swap_closed>`)
    each period's map is exact at its own rate and NCO frequency (one map per period and axis, ~1.6 ms;
    the "rent"). An operating point's :class:`~gyro_sim.emulator.period_map.RateFrequencySeries` costs
    ``16 x 16`` exact maps on its Cauchy circles, about :attr:`BUY_PERIODS` periods' worth (the "buy").
    The cache counts the periods each point has been rented for (over all its visits: the mode-matching
    pilot alternates between two points, like axes share a point, a temperature hold stays at one) and
    buys the series once they reach :attr:`BUY_PERIODS`: a point never costs more than twice its
    cheaper option (the ski-rental bound), a point used long is served by its series from then on, a
    point seen for a few periods (a temperature ramp's, a noisy loop's command) keeps the exact maps.
    A batch at a held rate (the loops' update windows at a held input) rents and buys the cheaper
    :class:`HeldRateSeries` of that rate instead (16 maps, after :attr:`HELD_BUY_PERIODS` periods at
    that rate: the same bound). At most :attr:`MAX` held-rate series (~0.4 MB each with noise) and
    :attr:`MAX_BIVARIATE` bivariate ones (~6 MB each) are kept, first in, first out.
    """

    MAX = 16
    MAX_BIVARIATE = 4
    #: periods of exact maps worth one series (0.2 s against ~1.6 ms per map, measured)
    BUY_PERIODS = 128
    #: periods of exact maps worth one held rate's series (16 maps)
    HELD_BUY_PERIODS = 16

    def __init__(self):
        self.rented = {}
        self.series = {}
        self.held = {}

    def get(self, key: bytes, fn2, w0: float, rho_om: float, rho_w: float, periods: int = 0, held_om=None):
        """The key's series, after ``periods`` more periods rented at it; with the rate held at ``held_om``
        (rad/s) through them, the held rate's :class:`HeldRateSeries` from :attr:`HELD_BUY_PERIODS` on; None
        while it is rented."""
        from gyro_sim.emulator.period_map import RateFrequencySeries

        got = self.series.get(key)
        if got is not None:
            return got
        if held_om is not None:  # a held rate: its own series (rented by rate)
            hk = (key, float(held_om))
            got = self.held.get(hk)
            if got is None:
                self.rented[hk] = self.rented.get(hk, 0) + int(periods)
                if self.rented[hk] < self.HELD_BUY_PERIODS:
                    return None
                if len(self.held) >= self.MAX:
                    self.held.pop(next(iter(self.held)))
                got = self.held[hk] = HeldRateSeries(fn2, float(held_om), w0, rho_w)
            return got
        self.rented[key] = self.rented.get(key, 0) + int(periods)
        if self.rented[key] < self.BUY_PERIODS:
            return None
        if len(self.series) >= self.MAX_BIVARIATE:
            self.series.pop(next(iter(self.series)))
        got = self.series[key] = RateFrequencySeries(fn2, w0, rho_om, rho_w)
        return got


class HeldRateSeries:
    r"""The period map at one held rate ``Omega_h`` as a Taylor series in the NCO offset ``d = w - w0`` only:
    ``M(Omega_h, w0 + d) = sum_m C_m d^m``, the coefficients from 16 exact maps on the circle ``|d| = rho_w``
    (Cauchy's integral as an FFT, as :class:`~gyro_sim.emulator.period_map.RateFrequencySeries` in its
    second variable; the map is entire in ``w``). It serves ``Omega = Omega_h`` exactly and
    ``|d| <= rho_w / 2``; at any other rate :meth:`at` gives the exact map. ``coef`` has the bivariate
    layout with one rate power, ``(1, n_w, rows, cols)``.
    """

    max_rate_rad_s = float("inf")

    def __init__(self, fn2, om_rad_s: float, w0_rad_s: float, rho_w_rad_s: float, n_w: int = 16):
        self.fn2, self.held_om, self.w0 = fn2, float(om_rad_s), float(w0_rad_s)
        self.rho_w = float(rho_w_rad_s)
        z = self.rho_w * np.exp(2j * np.pi * np.arange(n_w) / n_w)
        vals = np.stack([fn2(np.array([self.held_om]), self.w0 + dz)[0] for dz in z])  # (n_w, rows, cols)
        coef = np.fft.fft(vals, axis=0) / n_w  # the terms' sizes at |d| = rho_w
        size = np.abs(coef).reshape(n_w, -1).max(axis=1)
        coef *= (self.rho_w ** -np.arange(n_w, dtype=float)).reshape((n_w,) + (1,) * (coef.ndim - 1))
        self.coef = coef[None]
        self._size = size / size.max() * 0.5 ** np.arange(n_w)
        self.max_dw_rad_s = 0.5 * self.rho_w

    def terms(self, om_abs: float, dw_abs: float, tol: float = 1e-16):
        """``(1, n_w)`` terms for ``|d| <= dw_abs`` (the rule of ``RateFrequencySeries.terms``)."""
        q = max(dw_abs, 1e-300) / self.max_dw_rad_s
        big = np.nonzero(self._size * q ** np.arange(len(self._size)) > tol)[0]
        return 1, int(min(len(self._size) // 2 + 2, big.max() + 2)) if len(big) else 1

    def at(self, om: float, w: float, cols: slice = slice(None)) -> np.ndarray:
        d = w - self.w0
        if om != self.held_om or abs(d) > self.max_dw_rad_s:
            return self.fn2(np.array([om]), w)[0][:, cols]
        n2 = self.terms(0.0, abs(d))[1]
        return np.tensordot(d ** np.arange(n2), self.coef[0, :n2, :, cols], axes=1)
