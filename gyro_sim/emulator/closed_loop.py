r"""Output-rate stepping of the closed-loop drive (PLL + AGC), exactly as the carrier path runs it.

The drive loops close around every output period: after period ``k`` the drive pickoff
envelope ``env = (q - i q' / w_k) e^{-i theta_{k+1}}`` (the exact period-end state) gives the
PLL phase error ``e = arg(i env)`` and the amplitude ``|env|``, and

.. math::

    I_{k+1} = I_k + e\,T,\quad w_{k+1} = w_{start} + k_{PLL} I_{k+1},\quad
    F_{0,k+1} = \max\left(F_{0,k}\,(1 + g_{AGC} (a^* - |env|) / a^*),\ 0\right),

the same rules as :class:`gyro_sim.emulator.engine.GyroEmulator`'s carrier path, with the gains
``k_PLL`` (from ``EmulatorConfig.pll_lock_rate_1_s``) and ``g_AGC`` (``agc_gain``), and locked while
``|e| < lock_phase_tol_rad`` and ``| |env| / a* - 1 | < lock_amplitude_tol_fraction``. Each period
is therefore one step, with the period map of :mod:`gyro_sim.emulator.period_map` at the held
rate ``Omega_k`` *and* the NCO frequency ``w_k``: a bivariate Taylor series
(:class:`~gyro_sim.emulator.period_map.RateFrequencySeries`), exact maps beyond its reach.

Noise enters exactly as the carrier path synthesises it: ``G(Omega_k, w_k) xi_k`` with the
``6 R`` unit normals ``xi_k`` of the period's noise phasors (the map changes every period, so
sampling ``xi`` itself is cheaper than factorising a covariance per period).
"""
from __future__ import annotations

import numpy as np

from gyro_sim.emulator.closed_loop_fast import run_two_pass
from gyro_sim.emulator.output_rate import OutputRateIntegrator, PeriodState
from gyro_sim.emulator.period_map import N_FIXED, RateFrequencySeries, period_maps
from gyro_sim.emulator.series_cache import held_view

__all__ = ["ClosedLoopIntegrator"]


class ClosedLoopIntegrator(PeriodState):
    """Closed-loop drive, one step per output period (see module docstring).

    Parameters
    ----------
    models, h_s, D, R, demod, phi_ref_rad, force_sigma_n, pick_sigma_m
        As :class:`~gyro_sim.emulator.output_rate.OutputRateIntegrator`.
    w_nominal_rad_s : ndarray (a,)
        Drive resonance per axis: the centre of the frequency expansion (rad/s).
    loop : dict
        ``w_start`` (a,), ``k_pll`` (a,), ``f0_start`` (a,), ``target_m`` (the AGC set-point, m),
        ``agc_gain``, ``lock_phase_rad`` and ``lock_amplitude_fraction`` (from the EmulatorConfig).
    rho_rad_s : float
        Rate contour radius (rad/s).
    rho_w_rad_s : float
        NCO-offset contour radius (rad/s).
    rng : numpy.random.Generator or None
    fn_factory : callable or None
        ``fn_factory(i, model) -> (fn2, series)`` for a real device's maps (exact map function
        ``fn2(om, w)`` and its bivariate series, shared between like axes by the factory); None: today's.
    n_det : int
        Deterministic input columns of those maps (``N_FIXED``, + 2 with a vibration tone).
    """

    def __init__(self, models, w_nominal_rad_s, h_s, D, R, demod, phi_ref_rad, force_sigma_n, pick_sigma_m,
                 loop: dict, rho_rad_s: float, rho_w_rad_s: float, rng=None, fn_factory=None, n_det: int = N_FIXED):
        self.n_det = int(n_det)
        #: a real device's maps: the two-pass stepping (:mod:`gyro_sim.emulator.closed_loop_fast`)
        self.two_pass = fn_factory is not None
        self._mat_cache = {}
        self.rho = (float(rho_rad_s), float(rho_w_rad_s))
        self.models = list(models)
        self.n_axes = len(self.models)
        self.T_s = h_s * D * R
        self.demod = demod
        self.n_iir = demod._n_iir
        self.loop = loop
        self.rng = rng
        sig_f = np.asarray(force_sigma_n, dtype=float)
        sig_p = np.asarray(pick_sigma_m, dtype=float)
        self.noisy = rng is not None and bool(np.any(sig_f) or np.any(sig_p))
        self._euler = np.array([-(1.0 / m.mass_kg)[:, None] * m.euler_kg for m in self.models])
        self._xs = np.array([m.static_offset_m for m in self.models])
        self._cfxs = np.array([m.centrifugal_kg * m.static_offset_m for m in self.models])
        self._fns, self.series, shared = [], [], {}
        for i, m in enumerate(self.models if fn_factory is not None else ()):
            fn2, ser = fn_factory(i, m)
            self._fns.append(fn2)
            self.series.append(ser)
        for i, m in enumerate(self.models if fn_factory is None else ()):
            def fn2(om, w, m=m, i=i):
                return period_maps(m, om, w, h_s, D, R, demod._h_blocks, demod._Gam_T, demod._out_u,
                                   float(phi_ref_rad[i]), sig_f[i], float(sig_p[i]))
            key = (repr(m.mass_kg.tolist()), repr(m.stiffness_electrostatic_n_m.tolist()), float(w_nominal_rad_s[i]),
                   float(phi_ref_rad[i]), tuple(sig_f[i]), float(sig_p[i]))
            if key not in shared:
                shared[key] = RateFrequencySeries(fn2, float(w_nominal_rad_s[i]), rho_rad_s, rho_w_rad_s)
            self.series.append(shared[key])
            self._fns.append(fn2)
        self._out_x = demod._out_x.astype(complex)
        #: per axis after a rebuild: (SeriesCache, key, fn2, w0) of its operating point, None: its series is set
        self.point = [None] * self.n_axes
        self.reset()

    def reset(self):
        a = self.n_axes
        self.reset_period_state()
        self.w = np.asarray(self.loop["w_start"], dtype=float).copy()
        self.f0 = np.asarray(self.loop["f0_start"], dtype=float).copy()
        self.pll_int = np.zeros(a)

    #: ``callable(n) -> (a, n, 6 R)`` given noise phasors in the period frame (tests), or None
    _xi_source = None
    #: ``[(start, series per axis)]`` for the next run (the loops' pilot batch), or None
    _schedule = None

    def _map(self, i: int, om: float, w: float) -> np.ndarray:
        """The period map at ``(om, w)``: all columns with noise, the 8 deterministic ones without."""
        ser = self.series[i]
        noise = self.noisy or self._xi_source is not None
        if ser is None:  # an operating point moved by the environment: the exact map of the period
            return self._fns[i](np.array([om]), w)[0]
        if abs(om) <= ser.max_rate_rad_s and abs(w - ser.w0) <= ser.max_dw_rad_s:
            return ser.at(om, w, slice(None) if noise else slice(0, self.n_det))
        return self._fns[i](np.array([om]), w)[0]

    #: deterministic input columns of the maps (``N_FIXED``, more with a vibration tone)
    n_det = N_FIXED

    # the LPF over a batch of periods in its exact modal form, as the open-loop integrator's
    LPF_BLOCK = OutputRateIntegrator.LPF_BLOCK
    _lpf_sections = OutputRateIntegrator._lpf_sections
    _lpf_powers = OutputRateIntegrator._lpf_powers
    _lowpass = OutputRateIntegrator._lowpass
    _lpf_advance = OutputRateIntegrator._lpf_advance

    def run(self, omega: np.ndarray, extra=None):
        """Advance ``n`` periods; returns ``bb (n, a)``, ``s_end (n, a, 4)``, ``theta_end (n, a)``,
        ``w (n, a)`` (the NCO frequency of each period), ``locked (n, a)``.

        ``extra (n, a, n_det - 6)``: the real device's inputs per period (added constant forces on
        drive and sense, then the vibration tone's phasor), or None (today's device)."""
        self._last_batch = None  # a cut (cut_last_batch) takes this run's record only
        if self._schedule is not None:  # the loops' pilot batch (control_loops): the given points' series
            return run_two_pass(self, omega, extra, self._schedule)
        for i, p in enumerate(self.point):  # a rebuilt point: its series once its rented periods pay for it
            if p is not None:
                held = (float(omega[0, i]) if len(omega) > 1 and np.all(omega[:, i] == omega[0, i])
                        else None)  # one period says nothing of a held rate (a node streams a new one each tick)
                ser = self.series[i] = p[0].get(p[1], p[2], p[3], *self.rho, periods=omega.shape[0], held_om=held)
                self.point[i] = None if isinstance(ser, RateFrequencySeries) else p
        if self.two_pass and omega.shape[0] and all(s is not None for s in self.series):
            views = self._held_views(omega)
            if views is None:
                return run_two_pass(self, omega, extra)
            installed, self.series = self.series, views
            try:
                return run_two_pass(self, omega, extra)
            finally:
                self.series = installed
        n, a = omega.shape
        bb = np.empty((n, a), dtype=complex)
        s_end = np.empty((n, a, 4))
        th_end = np.empty((n, a))
        w_used = np.empty((n, a))
        locked = np.empty((n, a), dtype=bool)
        nn = self.n_iir
        target = self.loop["target_m"]
        for k in range(n):
            om = omega[k]
            dW = om - self.omega_prev
            s = self.s.copy()
            if np.any(dW):
                s[:, 2:4] += dW[:, None] * np.einsum("aij,aj->ai", self._euler, s[:, :2] + self._xs)
            rot = np.exp(1j * self.theta)
            F = self.f0 * rot
            u = np.empty((a, self.n_det))
            u[:, :4] = s
            u[:, 4], u[:, 5] = F.real, F.imag
            u[:, 6:8] = (om**2)[:, None] * self._cfxs
            if extra is not None:  # the real device's inputs: constant forces, then the vibration tone
                u[:, 6:8] += extra[k][:, :2]
                u[:, 8:] = extra[k][:, 2:]
            M = [self._map(i, float(om[i]), float(self.w[i])) for i in range(a)]
            y = np.stack([M[i][:, :self.n_det] @ u[i] for i in range(a)])
            if self._xi_source is not None or self.noisy:
                xi = (self._xi_source(1)[:, 0] if self._xi_source is not None
                      else self.rng.standard_normal((a, M[0].shape[1] - self.n_det)))
                y += np.stack([M[i][:, self.n_det:] @ xi[i] for i in range(a)])
            r = y[:, 4:] * np.conj(rot)[:, None]
            bb[k] = self.lpf_period(r[:, :nn + 1] + self.tail)
            self.tail = r[:, nn + 1:]
            self.s = y[:, :4].real
            w_used[k] = self.w
            locked[k] = self._drive_loops_step(target)
            s_end[k] = self.s
            th_end[k] = self.theta
            self.omega_prev = om.copy()
        return bb, s_end, th_end, w_used, locked

    def _held_views(self, omega: np.ndarray):
        """The series per axis for a noisy batch whose rate every axis holds: each bivariate series' view at its
        axis' rate (:class:`~gyro_sim.emulator.series_cache.HeldRateView`: its own, smaller noise basis) once that
        rate has run long enough to pay for it (:func:`~gyro_sim.emulator.series_cache.held_view`); None: the
        installed series (a streamed rate, a one-period call, a noise-free or given-noise run, a held-rate series
        already, a view not yet paid for)."""
        if not self.noisy or self._xi_source is not None or len(omega) < 2 or np.any(omega != omega[0]):
            return None
        if not all(isinstance(x, RateFrequencySeries) for x in self.series):
            return None
        got = {}  # axes on one series at one rate: one view, its periods counted once
        for i, x in enumerate(self.series):
            key = (id(x), float(omega[0, i]))
            if key not in got:
                got[key] = held_view(x, key[1], len(omega))
        views = [got[(id(x), float(omega[0, i]))] for i, x in enumerate(self.series)]
        return None if any(v is None for v in views) else views

    #: the last run's :class:`~gyro_sim.emulator.closed_loop_fast.BatchRecord` (a two-pass batch), or None
    _last_batch = None

    def cut_last_batch(self, e: int, n: int) -> bool:
        """The state as if the last run, a batch of ``n`` periods, had run its first ``e`` only: the loops' speculative
        batch cut at a rebuild after period ``e`` (:mod:`gyro_sim.emulator.control_loops`) without running those
        periods again. From the batch's record: the state, NCO phase and frequency, drive force, PLL integrator
        and FIR tail at the end of period ``e - 1`` (computed there anyway), the LPF state
        ``x_e = x_0 A^e + sum_{j<e} v_j A^(e-1-j)`` (:meth:`_lpf_advance`, the blocks a run of ``e`` periods
        takes), and the noise stream put where ``e`` periods leave it (its start restored, ``e`` periods' normals
        drawn again: the draws are period-major). The outputs of those periods are the batch's; a run of ``e``
        periods gives the same to the rounding of its sums (its numbers of terms follow its own largest
        ``|Omega|`` and ``|d|``; tested). Returns False (nothing changed) without a record of such a batch: the
        caller runs the periods again."""
        rec = self._last_batch
        if rec is None or rec.n != n or not 1 <= e <= n:
            return False
        self._last_batch = None
        if e == n:
            return True
        k = e - 1
        self.s, self.theta, self.w = rec.s_end[k].copy(), rec.th_end[k].copy(), rec.w_used[e].copy()
        self.f0, self.pll_int = rec.ends[k, 0].copy(), rec.ends[k, 1].copy()
        self.omega_prev, self.tail = np.array(rec.omega[k], dtype=float), rec.tails[k].copy()
        self.x = self._lpf_advance(rec.x0, rec.vt[:, :, :e])
        if rec.draw is not None:
            self.rng.bit_generator.state = rec.rng_state
            self.rng.standard_normal((e,) + rec.draw)
        return True

    def lpf_period(self, v: np.ndarray) -> np.ndarray:
        """One period of the LPF in state-space form: the output ``x c + v[:, n]`` (a,), then ``x <- x A^R + v[:, :n]``
        (``v (a, n_iir + 1)``: this period's head plus the last one's tail; both steppings' one-period path)."""
        nn = self.n_iir
        out = self.x @ self._out_x + v[:, nn]
        self.x = self.x @ self.demod._AR_T + v[:, :nn]
        return out

    def _drive_loops_step(self, target) -> np.ndarray:
        """Period end: advance the NCO phase, then the PLL on the pickoff envelope's phase and the AGC on
        its amplitude (the module docstring's rules, as the carrier path); returns the lock flags (a,)."""
        self.theta = np.mod(self.theta + self.w * self.T_s, 2 * np.pi)
        env = (self.s[:, 0] - 1j * self.s[:, 2] / self.w) * np.exp(-1j * self.theta)
        amp = np.abs(env)
        err = np.angle(env * 1j)
        self.pll_int += err * self.T_s
        self.w = self.loop["w_start"] + self.loop["k_pll"] * self.pll_int
        self.f0 = np.maximum(self.f0 * (1.0 + self.loop["agc_gain"] * (target - amp) / target), 0.0)
        return ((np.abs(err) < self.loop["lock_phase_rad"])
                & (np.abs(amp / target - 1) < self.loop["lock_amplitude_fraction"]))
