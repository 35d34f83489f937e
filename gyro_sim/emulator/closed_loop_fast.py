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
``|d|`` at the batch start, at least :data:`BOUND_MIN_RAD_S` (pi rad/s; the PLL's noise jitter of ``w``
is ~0.8 rad/s), at most the reach. A period whose ``|d|`` leaves ``b`` (the
start-up's pull-in, a re-tuned drive) or whose rate leaves the series' reach takes its full map as
before (the series at its own terms, or the exact map) and its readout rows at once. With the rate
held through a block of periods (:data:`READOUT_BLOCK`) the rate's powers are summed into the
block's coefficients first (``n2`` terms instead of ``n1 n2``). The inputs known up front (constant
forces, tone, the noise normals) reach the state rows through one GEMM per block; only the state
and the drive phasor are applied per period, and the PLL/AGC rules run compiled
(:mod:`gyro_sim.emulator.drive_kernel`). The noise is drawn for the whole batch up front,
period-major, as ``r`` normals per period and axis on each operating point's fixed basis
(:mod:`gyro_sim.emulator.closed_loop_noise`: 46 for the Table-1 device, against the one-pass stepping's
``6 R`` = 96 phasor normals; the same covariance to 1e-9, another stream). Given the same noise phasors
(``_xi_source``, the full ``6 R`` columns) the result differs from the one-pass stepping by the order
of the sums only (measured ~6e-14 of full scale, tested to 1e-12); the default device keeps the
one-pass code (:mod:`gyro_sim.emulator.closed_loop`; pinned bit for bit), every real device's maps
take this one.
"""
from __future__ import annotations

import math

import numpy as np

from gyro_sim.emulator.axis_maps import AxisMaps
from gyro_sim.emulator.closed_loop_noise import eigen_factor, noise_basis, noise_rank, reach_rad_s

__all__ = ["run_two_pass", "BatchRecord"]

#: the frequency bound's floor (rad/s): 0.5 Hz, against a locked PLL's ~0.8 rad/s of jitter (module docstring)
BOUND_MIN_RAD_S = math.pi

#: periods per block of the state pass and per product of the readout pass (bounds their temporaries; 1024
#: was no faster)
READOUT_BLOCK = 256
#: periods per product of the readout pass in a batch whose rate every axis holds (its terms ``n2`` only, not
#: ``n1 n2``: ~2 MB of products for 3 axes; 256 / 512 / 1024 took the PLL's settled 10 s batch 17.6 / 16.7 /
#: 16.2 ms, the matched device's 23.5 / 22.7 / 22.8 ms)
HELD_READOUT_BLOCK = 1024
#: periods per block of the state pass in a batch whose rate every axis holds (:func:`_state_pass`; bounds its
#: known inputs' products, ~3 MB for 3 axes)
HELD_STATE_BLOCK = 4096


class SpeculationAbort(Exception):
    """A scheduled batch met a period outside its series' reach (the caller runs it window by window)."""


def _stacks(ser, n1: int, n2: int, cols: int, r=None):
    """A series' coefficient stacks for ``(n1, n2)`` terms and the first ``cols`` input columns, cached on
    it: the real state rows split by input, ``(6, n1 n2 4)`` for the state and drive phasor and
    ``(cols - 6, n1 n2 4)`` for the rest, and the readout rows as interleaved real ``(cols, 2 n1 n2 rr)``.
    ``r``: the noise columns on the series' basis of ``r`` directions (:mod:`gyro_sim.emulator.closed_loop_noise`;
    ``cols = n_det + r``), None: as they are."""
    cache = ser.__dict__.setdefault("_two_pass", {})
    got = cache.get((n1, n2, cols, r))
    if got is None:
        if r is None:
            c = ser.coef[:n1, :n2, :, :cols]  # (n1, n2, rows, cols)
        else:
            nd = cols - r
            c = np.concatenate([ser.coef[:n1, :n2, :, :nd],
                                ser.coef[:n1, :n2, :, nd:] @ noise_basis(ser, nd, r)], axis=3)
        if c.shape[0] < n1:  # a held rate's series: no rate powers beyond the 0th (used at that rate only)
            c = np.concatenate([c, np.zeros((n1 - c.shape[0],) + c.shape[1:], dtype=c.dtype)])
        st = np.moveaxis(c[:, :, :4].real, 3, 0).reshape(cols, -1)  # (cols, n1 n2 4)
        rd = np.ascontiguousarray(np.moveaxis(c[:, :, 4:], 3, 0)).reshape(cols, -1)  # (cols, n1 n2 rr)
        got = cache[(n1, n2, cols, r)] = (np.ascontiguousarray(st[:6]), np.ascontiguousarray(st[6:]), rd.view(float))
    return got


class _Point:
    """An operating point of a batch: its series per axis, their coefficient stacks and NCO bounds. A run keeps
    its last few points (:func:`_points`), so a one-period call at the same point reuses their stacks."""

    def __init__(self, series: list):
        self.series = list(series)
        self.w0 = np.array([x.w0 for x in self.series])
        self.max_rate = np.array([x.max_rate_rad_s for x in self.series])
        self.held = [(i, x.held_om) for i, x in enumerate(self.series) if getattr(x, "held_om", None) is not None]
        self._setups, self._ranks = {}, {}

    def rank(self, n_det: int) -> int:
        """The largest noise rank of its series (:func:`~gyro_sim.emulator.closed_loop_noise.noise_rank`)."""
        got = self._ranks.get(n_det)
        if got is None:
            got = self._ranks[n_det] = max(noise_rank(x, n_det) for x in self.series)
        return got

    def setup(self, n1: int, n2: int, bound, cols: int, r=None) -> None:
        self.key = (n1, n2, cols, r)
        got = self._setups.get(self.key)
        if got is None:
            stacks = [_stacks(x, n1, n2, cols, r) for x in self.series]
            got = self._setups[self.key] = (stacks, np.stack([np.ascontiguousarray(x[0].T) for x in stacks]))
        self.stacks, self.c6 = got  # c6: (a, n1 n2 4, 6)
        self.b_lo, self.b_hi = self.w0 - bound, self.w0 + bound

    def fast_ok(self, om: np.ndarray) -> np.ndarray:
        """Which of the periods ``om (m, a)`` its series serve (the rate within reach, a held rate's own)."""
        ok = np.all(np.abs(om) <= self.max_rate, axis=1)
        for i, held_om in self.held:  # a held rate's series serves that rate only
            ok &= om[:, i] == held_om
        return ok


#: operating points a run keeps for its next calls (:func:`_points`): the pilot alternates two. No more: a kept
#: point holds its series, and these two are the most recently used of the :class:`SeriesCache`'s
POINTS_KEPT = 2


def _points(schedule, n: int, kept=None):
    """The distinct operating points of a schedule ``[(start, series per axis)]`` (the pilot alternates two) and
    the point of every period ``(n,)``. ``kept``: a run's dict of its last :data:`POINTS_KEPT` points (by their
    series), reused."""
    pts, index, keys = [], {}, {}
    pt = np.empty(n, dtype=np.intp)
    for j, (start, series) in enumerate(schedule):
        stop = schedule[j + 1][0] if j + 1 < len(schedule) else n
        key = keys.get(id(series))  # the pilot's schedule repeats its two lists of series
        if key is None:
            key = keys[id(series)] = tuple(id(x) for x in series)
        if key not in index:
            index[key] = len(pts)
            p = None if kept is None else kept.pop(key, None)
            if p is None or any(a is not b for a, b in zip(p.series, series, strict=True)):
                p = _Point(series)
            if kept is not None:
                kept[key] = p  # the most recent last
                while len(kept) > POINTS_KEPT:
                    kept.pop(next(iter(kept)))
            pts.append(p)
        pt[start:stop] = index[key]
    return pts, pt


def _series_terms(ser, om_abs: float, d_abs: float, tol: float = 1e-16):
    """``ser.terms(om_abs, d_abs, tol)`` at the arguments rounded up to the next 1/16 octave (4.4 %), cached on the
    series (never fewer terms: the truncation rule holds; a quarter octave took the frequency bound pi to
    3.36 rad/s and one more term). A miss evaluates the rule compiled
    (:func:`~gyro_sim.emulator.drive_kernel.terms_rule`, on the powers the rule itself computes): a one-period
    call's rate and NCO offset are new nearly every period, and the cache's keys then number thousands."""
    q = (math.ceil(16 * math.log2(om_abs)) if om_abs > 1e-300 else -16000,
         math.ceil(16 * math.log2(d_abs)) if d_abs > 1e-300 else -16000, tol)
    cache = ser.__dict__.setdefault("_terms_q", {})
    got = cache.get(q)
    if got is None:
        if len(cache) > 4096:
            cache.clear()
        got = cache[q] = _terms_rule(ser, 2.0 ** (q[0] / 16), 2.0 ** (q[1] / 16), tol)
    return got


def _terms_rule(ser, om_abs: float, d_abs: float, tol: float):
    """``ser.terms(om_abs, d_abs, tol)`` (:class:`~gyro_sim.emulator.period_map.RateFrequencySeries`, or a held
    rate's :class:`~gyro_sim.emulator.series_cache.HeldRateSeries` or
    :class:`~gyro_sim.emulator.series_cache.HeldRateView`), the powers as the rule computes them, the rest compiled:
    the same terms."""
    from gyro_sim.emulator.drive_kernel import terms_rule

    size = ser._size
    q2 = max(d_abs, 1e-300) / ser.max_dw_rad_s
    if size.ndim == 1:  # a held rate's series: (1, n_w) terms, the rate's powers none
        ar = ser.__dict__.get("_terms_ar")
        if ar is None:
            ar = ser.__dict__["_terms_ar"] = (np.ones(1), np.arange(len(size)), size[None])
        return terms_rule(ar[2], ar[0], q2 ** ar[1], tol, 1, len(size) // 2 + 2)
    ar = ser.__dict__.get("_terms_ar")
    if ar is None:
        ar = ser.__dict__["_terms_ar"] = (np.arange(size.shape[0]), np.arange(size.shape[1]))
    q1 = max(om_abs, 1e-300) / ser.max_rate_rad_s
    return terms_rule(size, q1 ** ar[0], q2 ** ar[1], tol, size.shape[0] // 2 + 2, size.shape[1] // 2 + 2)


def _terms(pts, om_abs: np.ndarray, w: np.ndarray, reduced: bool = False):
    """``(n1, n2, bound)`` for the batch: the series' terms at ``|Omega|`` max and the frequency bound ``b``
    (per axis, from the points' centres; ``reduced``: within the noise basis' reach too)."""
    n1 = n2 = 1
    bound = np.empty(len(w))
    for i, ser in enumerate(pts[0].series):
        d_abs = max(abs(w[i] - p.w0[i]) for p in pts)
        bound[i] = min(ser.max_dw_rad_s, max(2.0 * d_abs, BOUND_MIN_RAD_S))
        if reduced:
            bound[i] = min([bound[i]] + [reach_rad_s(p.series[i]) for p in pts])
    for p in pts:
        for i, ser in enumerate(p.series):
            t1, t2 = _series_terms(ser, float(om_abs[i]), float(bound[i]))
            n1, n2 = max(n1, t1), max(n2, t2)
    return n1, n2, bound


def _inputs(integ, omega, extra, cols: int):
    """The periods' input vectors ``(n, a, cols)`` but the state and drive phasor (written per period)."""
    n, a = omega.shape
    nd = integ.n_det
    U = np.empty((n, a, cols))  # columns 0-5 (state, drive phasor): written by the state pass, period by period
    np.multiply((omega**2)[:, :, None], integ._cfxs[None], out=U[:, :, 6:8])
    if extra is not None:
        U[:, :, 6:8] += extra[:, :, :2]
        U[:, :, 8:nd] = extra[:, :, 2:]
    else:
        U[:, :, 8:nd] = 0.0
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
    if n == 1 and schedule is None:  # a one-period call (the node's tick): one compiled kernel where it serves
        from gyro_sim.emulator.closed_loop_tick import run_one_period

        got = run_one_period(integ, omega, extra)
        if got is not None:
            return got
    pts, pt = _points(schedule if schedule is not None else [(0, integ.series)], n,
                      integ.__dict__.setdefault("_points_kept", {}))
    noise = integ.noisy or integ._xi_source is not None
    cols = pts[0].series[0].coef.shape[3] if noise else integ.n_det
    r = None  # the noise on each point's fixed basis of r directions (closed_loop_noise); given phasors: as they are
    if noise and integ._xi_source is None:
        r = max(p.rank(integ.n_det) for p in pts)
        cols = integ.n_det + r
    n1, n2, bound = _terms(pts, np.abs(omega).max(axis=0), integ.w, r is not None)
    draws = r is not None and integ.rng is not None
    rng0 = integ.rng.bit_generator.state if draws else None  # the batch's record (BatchRecord): its stream's start
    fast_ok = np.empty(n, dtype=bool)
    for j, p in enumerate(pts):
        p.setup(n1, n2, bound, cols, r)
        fast_ok[pt == j] = p.fast_ok(omega[pt == j])
    U = _inputs(integ, omega, extra, cols)
    Z = np.empty((n, a, n1 * n2))
    th0 = np.empty((n, a))
    R = np.empty((n, a, pts[0].series[0].coef.shape[2] - 4), dtype=complex)
    slow = np.zeros(n, dtype=bool)
    held = n > 1 and bool(np.all(omega == omega[0]))  # every axis holds its rate through the batch
    out = _state_pass(integ, omega, U, Z, th0, R, slow, pts, pt, fast_ok, n1, n2, cols, schedule is not None, r, held)
    _readout_pass(U, Z, th0, R, slow, pts, pt, n1, n2, omega, out[2], integ.n_det, held)
    nn = integ.n_iir
    v = R[:, :, :nn + 1].copy()
    v[0] += integ.tail
    v[1:] += R[:-1, :, nn + 1:]
    integ.tail = R[-1, :, nn + 1:].copy()
    if n == 1:  # a one-period call (the node's tick): the LPF's recursion once, as the one-pass stepping
        bb = integ.lpf_period(v[0])[None]
        return (bb,) + out[:4]
    x0, vt = integ.x, np.ascontiguousarray(np.transpose(v, (1, 2, 0)))
    bb = integ._lowpass(vt)
    integ._last_batch = BatchRecord(n, x0, vt, R[:, :, nn + 1:], out[0], out[1], out[2], out[4], omega,
                                    rng0, (a, cols - integ.n_det) if draws else None)
    return (bb,) + out[:4]


class BatchRecord:
    """What a batch of :func:`run_two_pass` leaves for a cut after its first ``e`` periods
    (:meth:`ClosedLoopIntegrator.cut_last_batch <gyro_sim.emulator.closed_loop.ClosedLoopIntegrator.cut_last_batch>`):
    the period-end states it computed anyway, the LPF's start state and inputs ``vt (a, n_iir + 1, n)``, the FIR
    tails ``(n, a, rr - n_iir - 1)``, ``ends (n, 2, a)`` (the drive force and PLL integrator), the rates, the noise
    stream's state at the batch start and the shape ``(a, r)`` of a period's draw (None: nothing drawn). Valid until
    the next run (the arrays are the batch's own)."""

    __slots__ = ("n", "x0", "vt", "tails", "s_end", "th_end", "w_used", "ends", "omega", "rng_state", "draw")

    def __init__(self, n, x0, vt, tails, s_end, th_end, w_used, ends, omega, rng_state, draw):
        self.n, self.x0, self.vt, self.tails = n, x0, vt, tails
        self.s_end, self.th_end, self.w_used, self.ends = s_end, th_end, w_used, ends
        self.omega, self.rng_state, self.draw = omega, rng_state, draw


def _state_pass(integ, omega, U, Z, th0, R, slow, pts, pt, fast_ok, n1, n2, cols, abort, r=None, held_all=False):
    """Pass 1 (module docstring): the state and the drive loops, period by period, in the compiled kernel
    (:mod:`gyro_sim.emulator.drive_kernel`) block by block, each period on its point ``pt``; the inputs known
    up front (constant forces, tone, noise) through the state rows per block of periods and point as one GEMM;
    a period outside the series' reach here, with its full map."""
    from gyro_sim.emulator.drive_kernel import check_batch, drive_loops, state_block  # numba: with a closed loop

    n, a = omega.shape
    # a batch at a held rate takes its state rows' terms in blocks of HELD_STATE_BLOCK periods: the same
    # coefficients throughout, the known inputs' products one GEMM per point and axis (the pilot's two points
    # interleaved: 96 GEMMs of 128 rows per 10 s became 6)
    blk = HELD_STATE_BLOCK if held_all else READOUT_BLOCK
    pre_buf = np.empty((a, min(n, blk), n1 * n2 * 4))
    s_end = np.empty((n, a, 4))
    th_end = np.empty((n, a))
    w_used = np.empty((n, a))
    err_amp = np.empty((n, 4 if n > 1 else 2, a))  # (e, |env|) and, for a batch's record, (F_0, I) at period end
    lp = integ.loop
    target, agc, T = float(lp["target_m"]), float(lp["agc_gain"]), float(integ.T_s)
    w_start = np.ascontiguousarray(np.broadcast_to(lp["w_start"], (a,)), dtype=float)
    k_pll = np.ascontiguousarray(np.broadcast_to(lp["k_pll"], (a,)), dtype=float)
    prev = np.concatenate([integ.omega_prev[None], omega[:-1]])
    kick = np.any(omega != prev, axis=1)
    omega = np.ascontiguousarray(omega, dtype=float)
    euler, xs = np.ascontiguousarray(integ._euler), np.ascontiguousarray(integ._xs, dtype=float)
    s = np.array(integ.s, dtype=float)
    th, wl = np.array(integ.theta, dtype=float), np.array(integ.w, dtype=float)
    f0, pint = np.array(integ.f0, dtype=float), np.array(integ.pll_int, dtype=float)
    check_batch(n1, n2, omega, prev, kick, euler, xs, U, Z, th0, w_used, s_end, s, th, wl, f0, pint, th_end, err_amp,
                w_start, k_pll, fast_ok, pt)
    bounds = tuple(np.ascontiguousarray([getattr(p, x) for p in pts]) for x in ("w0", "b_lo", "b_hi"))  # (P, a)
    loop_args = (T, w_start, k_pll, target, agc)
    k = 0
    while k < n:  # a block of READOUT_BLOCK periods
        b0, nxt = k, min(k + blk, n)
        held = held_all or (nxt - k > 1 and bool(np.all(omega[k:nxt] == omega[k])))  # one period: its own powers
        c6, pre = _block_terms(pts, pt[k:nxt], pre_buf, U[k:nxt], omega[k], held, n1, n2)
        while k < nxt:
            k = state_block(k, nxt, b0, held, n1, n2, omega, prev, kick, euler, xs, c6, pre, *bounds, fast_ok, pt,
                            U, Z, th0, w_used, s_end, s, th, wl, f0, pint, th_end, err_amp, *loop_args)
            if k == nxt:
                break
            if abort:
                raise SpeculationAbort(k)
            _full_map_period(integ, k, omega, prev, kick, U, th0, w_used, R, slow, s, th, wl, f0, cols, r)
            s_end[k] = s
            drive_loops(k, s, th, wl, f0, pint, th_end, err_amp, *loop_args)
            k += 1
    integ.s, integ.theta, integ.w, integ.f0, integ.pll_int = s, th, wl, f0, pint
    integ.omega_prev = omega[-1].copy()
    locked = ((np.abs(err_amp[:, 0]) < lp["lock_phase_rad"])
              & (np.abs(err_amp[:, 1] / target - 1) < lp["lock_amplitude_fraction"]))
    return s_end, th_end, w_used, locked, err_amp[:, 2:4]


def _full_map_period(integ, k, omega, prev, kick, U, th0, w_used, R, slow, s, th, wl, f0, cols, r=None) -> None:
    """Period ``k`` outside the series' reach (the start-up's pull-in, a re-tuned drive): its full map (the
    series at its own terms, or the exact map) and its readout rows at once; ``s`` updated in place. ``r``:
    the noise drawn as ``r`` normals, through the period's own eigen factor
    (:func:`~gyro_sim.emulator.closed_loop_noise.eigen_factor`)."""
    if kick[k]:
        s[:, 2:4] += (omega[k] - prev[k])[:, None] * np.einsum("aij,aj->ai", integ._euler, s[:, :2] + integ._xs)
    u = U[k]
    u[:, :4] = s
    u[:, 4], u[:, 5] = f0 * np.cos(th), f0 * np.sin(th)
    th0[k] = th
    w_used[k] = wl
    slow[k] = True
    if r is None:
        y = np.stack([integ._map(i, float(omega[k, i]), float(wl[i]))[:, :cols] @ u[i] for i in range(len(wl))])
    else:
        nd, y = cols - r, np.empty((len(wl), R.shape[2] + 4), dtype=complex)
        for i in range(len(wl)):
            M = integ._map(i, float(omega[k, i]), float(wl[i]))
            ln = eigen_factor(M[:, nd:], r) @ u[i, nd:]  # real form: s, Re(rows), Im(rows)
            rr = M.shape[0] - 4
            y[i] = M[:, :nd] @ u[i, :nd]
            y[i, :4] += ln[:4]
            y[i, 4:] += ln[4:4 + rr] + 1j * ln[4 + rr:]
    R[k] = y[:, 4:] * np.exp(-1j * th0[k])[:, None]
    s[:] = y[:, :4].real


def _held(ser, key, om: float, build):
    """``build()`` cached on the series for ``key`` at the held rate ``om`` (a few rates kept)."""
    cache = ser.__dict__.setdefault("_held_terms", {})
    got = cache.get((key, om))
    if got is None:
        if len(cache) > 32:
            cache.clear()
        got = cache[(key, om)] = build()
    return got


def _block_terms(pts, pt_blk, pre_buf, U_blk, om, held: bool, n1: int, n2: int):
    """A block's state-row terms: the phasor/state coefficients ``c6 (P, a, nz 4, 6)`` of every point and the
    known inputs' share ``pre (a, m, nz 4)``, each period's through its own point (``nz``: ``n2`` with the rate
    held through the block, its powers summed into the coefficients once per rate and point, else ``n1 n2``)."""
    a, m = U_blk.shape[1], U_blk.shape[0]
    nz = n2 if held else n1 * n2
    pre = pre_buf.reshape(-1)[:a * pre_buf.shape[1] * nz * 4].reshape(a, pre_buf.shape[1], nz * 4)
    rows = [slice(0, m)] if len(pts) == 1 else [np.nonzero(pt_blk == j)[0] for j in range(len(pts))]
    c6 = np.empty((len(pts), a, nz * 4, 6))
    for j, p in enumerate(pts):
        for i in range(a):
            if held:
                def build(p=p, i=i):
                    pw = float(om[i]) ** np.arange(n1)
                    return (np.tensordot(pw, p.c6[i].reshape(n1, n2 * 4, 6), axes=1),
                            np.tensordot(pw, p.stacks[i][1].reshape(-1, n1, n2 * 4), axes=([0], [1])))
                c6[j, i], st = _held(p.series[i], ("state",) + p.key, float(om[i]), build)
            else:
                c6[j, i], st = p.c6[i], p.stacks[i][1]
            if len(pts) == 1:
                np.matmul(U_blk[:, i, 6:], st, out=pre[i, :m])
            elif len(rows[j]):
                pre[i, rows[j]] = U_blk[rows[j], i, 6:] @ st
    return c6, pre


#: truncation of the noise columns' series in the readout pass, relative (the open-loop noise series' rule,
#: :attr:`~gyro_sim.emulator.axis_maps.AxisMaps.NOISE_SERIES_TOL`: within the basis' own 1e-9 of the covariance)
NOISE_SERIES_TOL = AxisMaps.NOISE_SERIES_TOL


def _readout_matrices(pt, i: int, om, terms, nd: int, n1: int, n2: int, rr: int):
    """Axis ``i``'s readout rows as two real matrices, ``(nd, T_d 2 rr)`` for the deterministic input columns
    and ``(cols - nd, T_n 2 rr)`` for the noise, over the terms ``t1d x t2d`` and ``t1n x t2n`` (``terms``;
    ``T = t1 t2``); at the held rate ``om`` the rate's ``n1`` powers summed in (``T = t2``), else ``om``
    None. Cached on the series."""
    t1d, t2d, t1n, t2n = terms

    def build():
        rdc = pt.stacks[i][2].view(complex).reshape(-1, n1, n2, rr)  # (cols, n1, n2, rr)
        if om is not None:
            h = np.tensordot(float(om) ** np.arange(n1), rdc, axes=([0], [1]))  # (cols, n2, rr)
            parts = (h[:nd, :t2d], h[nd:, :t2n])
        else:
            parts = (rdc[:nd, :t1d, :t2d], rdc[nd:, :t1n, :t2n])
        return tuple(np.ascontiguousarray(x).view(float).reshape(x.shape[0], 2 * math.prod(x.shape[1:])) for x in parts)
    return _held(pt.series[i], ("readout", terms) + pt.key, None if om is None else float(om), build)


def _readout_pass(U, Z, th0, R, slow, pts, pt, n1: int, n2: int, omega, w_used, nd: int, held_all: bool = False):
    """Pass 2 (module docstring): the readout rows of the series periods, point by point (all of a point's
    periods together, wherever the pilot put them) in blocks: for the axes that share a series, a rate and
    terms at once, ``P = u @ C`` (the deterministic and the noise columns apart, :func:`_readout_matrices`; a
    rate held through the block: its powers summed first), then ``y_k = z_k . P_k``. The terms are the series'
    own rule at the point's largest ``|Omega|`` and ``|d|`` (``Z`` holds all ``n1 n2``; not the state pass'
    bound), to 1e-16 for the deterministic columns and to :data:`NOISE_SERIES_TOL` for the noise."""
    rr = R.shape[2]
    noisy = U.shape[2] > nd
    blk = HELD_READOUT_BLOCK if held_all else READOUT_BLOCK
    for j, p in enumerate(pts):
        fast = np.nonzero(~slow & (pt == j))[0]
        if not len(fast):
            continue
        om_abs = np.abs(omega[fast]).max(axis=0)
        d_abs = np.abs(w_used[fast] - p.w0).max(axis=0)
        each = []  # every axis of the point takes the largest terms of its axes (one product for them all)
        for i, ser in enumerate(p.series):
            t1d, t2d = _series_terms(ser, float(om_abs[i]), float(d_abs[i]))
            t1n, t2n = _series_terms(ser, float(om_abs[i]), float(d_abs[i]), NOISE_SERIES_TOL) if noisy else (1, 1)
            each.append((t1d, t2d, t1n, t2n))
        big = np.max(np.array(each), axis=0)
        terms = (min(int(big[0]), n1), min(int(big[1]), n2), min(int(big[2]), n1), min(int(big[3]), n2))
        for b0 in range(0, len(fast), blk):
            idx = fast[b0:b0 + blk]
            sel = slice(int(idx[0]), int(idx[-1]) + 1) if idx[-1] - idx[0] == len(idx) - 1 else idx
            _readout_block(U, Z, th0, R, p, sel, len(idx), terms, omega, n1, n2, nd, rr, noisy)


def _stacked(p, mats: list) -> tuple:
    """The axes' readout matrices ``mats`` stacked ``(g, cols, T 2 rr)``, deterministic and noise columns apart,
    kept on the point for those matrices (a few sets: each axis on its own tuning, one-period calls stack the same
    ones every period; a copy each time cost ~60 us of a ~1.4 ms tick)."""
    kept = p.__dict__.setdefault("_mat_stacks", {})
    key = tuple(id(x) for x in mats)
    got = kept.get(key)
    if got is None or any(a is not b for a, b in zip(got[0], mats, strict=True)):
        if len(kept) >= 4:
            kept.pop(next(iter(kept)))
        got = kept[key] = (list(mats), np.stack([x[0] for x in mats]), np.stack([x[1] for x in mats]))
    return got[1], got[2]


def _readout_block(U, Z, th0, R, p, sel, m: int, terms, omega, n1, n2, nd, rr, noisy) -> None:
    """One block ``sel`` (a slice, or the indices of a point's periods) of :func:`_readout_pass`, every axis on
    the point's ``terms``: the axes grouped by their held rate (or none); a group on one series as ``g m`` rows
    of one product, a group on several (each axis its own tuning and nulling commands) as one batched product
    over its axes; then the terms' contraction, the carrier's rotation and the scatter into ``R``, compiled
    (:func:`~gyro_sim.emulator.readout_kernel.contract`)."""
    from gyro_sim.emulator.readout_kernel import contract  # numba: with a closed loop

    groups = {}
    for i in range(U.shape[1]):
        om = omega[sel, i]
        groups.setdefault(float(om[0]) if m > 1 and np.all(om == om[0]) else None, []).append(i)
    t1d, t2d, t1n, t2n = terms
    rows = np.arange(sel.start, sel.stop) if isinstance(sel, slice) else sel
    for om0, ax in groups.items():
        g = len(ax)

        def take(A, ax=ax, g=g):  # all axes or one: views, or a copy of those axes' periods only
            if isinstance(sel, slice):
                return A[sel] if g == A.shape[1] else A[sel, ax[0]:ax[0] + 1] if g == 1 else A[sel][:, ax]
            if g == A.shape[1]:
                return A[sel]
            return A[sel, ax[0]][:, None] if g == 1 else A[np.ix_(sel, ax)]
        u, z = take(U), take(Z).reshape(m, g, n1, n2)
        zd = z[:, :, 0, :t2d] if om0 is not None else z[:, :, :t1d, :t2d].reshape(m, g, -1)
        zn = z[:, :, 0, :t2n] if om0 is not None else z[:, :, :t1n, :t2n].reshape(m, g, -1)
        mats = [_readout_matrices(p, i, om0, terms, nd, n1, n2, rr) for i in ax]
        kmajor = all(p.series[i] is p.series[ax[0]] for i in ax)
        if kmajor:  # one series: g m rows of one product, row k g + j
            cd, cn = mats[0]
            uu = u.reshape(m * g, -1)
            pd = (uu[:, :nd] @ cd).reshape(m * g, zd.shape[2], 2 * rr)
            pn = (uu[:, nd:] @ cn).reshape(m * g, zn.shape[2], 2 * rr) if noisy else None
        else:  # a batched product over the axes: (g, m, cols) @ (g, cols, T 2 rr), row j m + k
            ug = np.swapaxes(u, 0, 1)
            cd, cn = _stacked(p, mats)
            pd = np.matmul(ug[:, :, :nd], cd).reshape(g * m, zd.shape[2], 2 * rr)
            pn = np.matmul(ug[:, :, nd:], cn).reshape(g * m, zn.shape[2], 2 * rr) if noisy else None
        if pn is None:  # noise-free: no noise terms
            pn, zn = np.empty((m * g, 0, 2 * rr)), zd[:, :, :0]
        contract(pd, pn, zd, zn, take(th0).reshape(m, g), rows, np.asarray(ax, dtype=np.intp), kmajor, R)
