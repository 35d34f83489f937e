r"""Output-rate stepping of the force-to-rebalance sense with the closed-loop drive (PLL + AGC).

The FTR period map (:func:`~gyro_sim.emulator.force_rebalance.ftr_period_maps`) is exact for a held
rate ``Omega_k`` *and* a held NCO frequency ``w_k``: the mixer, the remodulator and every carried phasor
rotate with ``w``, and the controller constants (the PI gains designed at the drive resonance) do
not. The drive loops close around every output period exactly as the open-sense closed loop does
(:mod:`gyro_sim.emulator.closed_loop`): from the period-end state ``s_{k+1}``,

.. math::

    env = (q - i q'/w_k) e^{-i\theta_{k+1}},\quad I_{k+1} = I_k + \arg(i\,env) T,\quad
    w_{k+1} = w_{start} + k_{PLL} I_{k+1},\quad F_{0,k+1} = \max(F_{0,k}(1 + g_{AGC}(a^* - |env|)/a^*), 0).

So each period is one step ``xi_{k+1} = M_k [s_k^+, F~_k, f_c, V, c_k] + L_k eta_k`` with
``M_k = M(Omega_k, w_k)``. Every (re, im) pair of the map is an entire function of ``w`` too (its
``w``-dependent constants are built as analytic pairs, cos/sin of ``w``), so ``M`` comes from the same
bivariate Taylor series in ``(Omega, w - w_0)`` as the open-sense closed loop
(:class:`~gyro_sim.emulator.period_map.RateFrequencySeries`), exact maps beyond its reach. The complex
rows of the map are (re + i im) packed pairs and the inputs are real, so ``M x`` *is* the packed
next state: its mechanical rows' real parts, the carried phasors' real and imaginary parts, the
rate channel's LPF head (``e^{-i theta_k}`` factored out, no tail). The carrier reference
(:mod:`gyro_sim.emulator.ftr_carrier`) runs the same drive loops on its own sample-by-sample state:
noise-free the two agree to 1e-9 of full scale (tested, with the environment on).
"""
from __future__ import annotations

import numpy as np

from gyro_sim.emulator.closed_loop import ClosedLoopIntegrator
from gyro_sim.emulator.period_map import RateFrequencySeries

__all__ = ["FtrClosedLoopIntegrator"]


class FtrClosedLoopIntegrator(ClosedLoopIntegrator):
    """FTR sense, closed-loop drive, one step per output period (module docstring).

    Parameters as :class:`~gyro_sim.emulator.closed_loop.ClosedLoopIntegrator` (``fn_factory`` gives the
    FTR maps and their series), plus ``lay`` (:func:`~gyro_sim.emulator.force_rebalance.ftr_layout`).
    The mechanical state ``s`` is kept apart from the carried loop phasors ``xc`` (``2 nc`` reals), so
    that a rebuild's re-reference of ``s`` needs nothing of the loop.
    """

    #: exact maps at one rebuilt operating point before its bivariate series is built: the series costs
    #: about 16 x 16 single-rate maps in 16 calls, ~40 single maps; beyond, each period sums the series
    SERIES_AFTER = 40

    def __init__(self, *args, lay: dict, **kwargs):
        self.lay = lay
        self._w0 = np.asarray(args[1], dtype=float).copy()
        self._rho = (float(kwargs["rho_rad_s"]), float(kwargs["rho_w_rad_s"]))
        self._exact_calls = {}
        super().__init__(*args, **kwargs)

    def _map(self, i: int, om: float, w: float) -> np.ndarray:
        """As :meth:`ClosedLoopIntegrator._map`; at an operating point a rebuild left without a series (the
        environment's), the exact map per period, and the series once the point has lasted
        :attr:`SERIES_AFTER` periods (the cost of the two is then within 2x of the cheaper one)."""
        if self.series[i] is None:
            fn = self._fns[i]
            k = self._exact_calls.get(i)
            k = 0 if k is None or k[0] is not fn else k[1]
            self._exact_calls[i] = (fn, k + 1)
            if k + 1 >= self.SERIES_AFTER:
                self.series[i] = RateFrequencySeries(fn, float(self._w0[i]), *self._rho)
        return super()._map(i, om, w)

    def reset(self):
        super().reset()
        self.xc = np.zeros((self.n_axes, 2 * self.lay["nc"]))

    def run(self, omega: np.ndarray, extra=None):
        """As :meth:`ClosedLoopIntegrator.run`: ``bb (n, a)`` (the LPF output of the force channel, N),
        ``s_end``, ``theta_end``, ``w`` and ``locked`` per period."""
        n, a = omega.shape
        lay = self.lay
        nc, c0, nd = lay["nc"], lay["c0"], self.n_det
        bb = np.empty((n, a), dtype=complex)
        s_end = np.empty((n, a, 4))
        th_end = np.empty((n, a))
        w_used = np.empty((n, a))
        locked = np.empty((n, a), dtype=bool)
        nn = self.n_iir
        target = self.loop["target_m"]
        u = np.zeros((a, nd))
        for k in range(n):
            om = omega[k]
            dW = om - self.omega_prev
            s = self.s.copy()
            if np.any(dW):
                s[:, 2:4] += dW[:, None] * np.einsum("aij,aj->ai", self._euler, s[:, :2] + self._xs)
            rot = np.exp(1j * self.theta)
            F = self.f0 * rot
            u[:, :4] = s
            u[:, 4], u[:, 5] = F.real, F.imag
            u[:, 6:8] = (om**2)[:, None] * self._cfxs
            if extra is not None:  # the environment's constant forces, then the tone's phasor
                u[:, 6:8] += extra[k][:, :2]
                u[:, 8:c0] = extra[k][:, 2:2 + c0 - 8]
            u[:, c0:] = self.xc
            M = [self._map(i, float(om[i]), float(self.w[i])) for i in range(a)]
            y = np.stack([M[i][:, :nd] @ u[i] for i in range(a)])
            if self._xi_source is not None or self.noisy:
                xi = (self._xi_source(1)[:, 0] if self._xi_source is not None
                      else self.rng.standard_normal((a, M[0].shape[1] - nd)))
                y += np.stack([M[i][:, nd:] @ xi[i] for i in range(a)])
            self.s = y[:, :4].real
            self.xc = np.concatenate([y[:, 4:4 + nc].real, y[:, 4:4 + nc].imag], axis=1)
            r = y[:, 4 + nc:] * np.conj(rot)[:, None]
            bb[k] = self.x @ self._out_x + r[:, nn]
            self.x = self.x @ self.demod._AR_T + r[:, :nn]
            w_used[k] = self.w
            locked[k] = self._drive_loops_step(target)
            s_end[k] = self.s
            th_end[k] = self.theta
            self.omega_prev = om.copy()
        return bb, s_end, th_end, w_used, locked
