r"""Carrier-resolved reference of the force-to-rebalance sense: every internal sample, every controller step.

``fidelity='carrier'`` with ``sense_mode='force_rebalance'`` runs here, interval by interval, as the
electronics do (the loop of :mod:`gyro_sim.emulator.force_rebalance`):

1. over mid-rate interval ``j`` the forces are ``Re(a e^{i theta(t)})`` with the drive phasor
   ``F_0`` (+ thermomechanical noise) and the sense phasor ``G_{j-1}`` (+ noise), held, and the
   constant centrifugal force; the mechanics follow the exact modal solution at the held rate
   (:mod:`gyro_sim.emulator.discretization`),
   ``z(t) = z_p(t) + e^{lambda (t - t_j)} (z(t_j) - z_p(t_j))``,
   ``z_p = 1/2 b a e^{i theta} / (i w - lambda) + 1/2 b conj(a) e^{-i theta} / (-i w - lambda) - b f_c / lambda``;
2. the sense pickoff ``p = [2 Re(V z)]_p + Re((kappa F_0 + n) e^{i theta})`` (feedthrough, pickoff
   noise) at each of the ``D`` internal samples is mixed with ``2 e^{-i(theta + phi_I)}`` and pushed
   through the decimating FIR sample by sample (a delay line of ``K D`` samples);
3. at the interval end: ``z += T_m c``, ``G = -(K_p c + K_i z)``, the rate channel input
   ``r = -G e^{-i phi_F}``;
4. per output period the Butterworth LPF of the ``R`` inputs (:meth:`Demodulator.lowpass
   <gyro_sim.emulator.readout.Demodulator.lowpass>`), the Euler impulse at each rate step;
5. the environment: the period's constant forces (inertial load, the static point's thermal drift)
   add to ``f_c``; a vibration tone ``b_v Re(V_j e^{i w_v (t - t_j)})`` (``V_j = V e^{i w_v tau_j}``,
   ``V`` the phasor at the period start) adds its modal particular solution
   ``1/2 b b_v V_j e^{i w_v (t - t_j)} / (i w_v - lambda) + c.c.`` to ``z_p``; a rebuilt operating
   point re-references the state (:meth:`FtrCarrier.rebuilt`) and rediscretises the modes;
6. with the closed-loop drive, after each period the PLL and AGC update the NCO frequency and the
   drive force from the period-end state, by the rules of :mod:`gyro_sim.emulator.closed_loop`.

Nothing here shares code with the period maps (no augmented generator, no matrix exponential, no
series): noise-free the two agree to 1e-9 of full scale (tested), which checks both.
"""
from __future__ import annotations

import numpy as np

from gyro_sim.emulator.discretization import discretize
from gyro_sim.physics.dynamics import DRIVE, SENSE

__all__ = ["FtrCarrier"]


class FtrCarrier:
    """The FTR carrier reference (its state lives on the emulator, ``emu._ftr_state``: a start-up clone
    that resets its own leaves the emulator's alone)."""

    def __init__(self, gains, kappa):
        self.gains = list(gains)
        self.kappa = np.asarray(kappa, dtype=float)

    @staticmethod
    def _state(emu) -> dict:
        st = getattr(emu, "_ftr_state", None)
        if st is None:
            a = emu.n_axes
            st = emu._ftr_state = {"s": np.zeros((a, 4)), "z": np.zeros(a, dtype=complex),
                                   "G": np.zeros(a, dtype=complex), "theta": np.zeros(a),
                                   "buf": np.zeros((a, emu.demod.K * emu.D), dtype=complex),
                                   "om_prev": np.zeros(a), "disc": {}}
        return st

    @staticmethod
    def _disc(emu, st, i: int, om: float):
        key = (i, om)
        d = st["disc"].get(key)
        if d is None:
            if len(st["disc"]) > 64:
                st["disc"].clear()
            d = st["disc"][key] = discretize(emu.models[i], om, emu.h_s, emu.D, 1)
        return d

    def run(self, emu, w: np.ndarray, extra=None) -> tuple:
        """The channels ``(rate_i, quad, amp, phase, freq, locked)`` of ``emu`` over the held rates ``w (n, a)``;
        ``extra (n, a, 2 [+ 2])`` the environment's constant forces and the tone's phasor, or None."""
        n, a = w.shape
        out = np.empty((6, n, a))
        for k in range(n):
            self._period(emu, w[k], out[:, k], None if extra is None else extra[k])
        rate_i, quad, amp, phase, freq, locked = out
        return rate_i, quad, amp, phase, freq, locked.astype(bool)

    def rebuilt(self, emu, dxs: np.ndarray) -> None:
        """A rebuilt operating point: the state re-referenced to its static point (``dxs (a, 2)``, m), the
        modes rediscretised on their next use."""
        st = self._state(emu)
        st["s"][:, :2] += dxs
        st["disc"].clear()

    def _period(self, emu, om: np.ndarray, out: np.ndarray, ex=None) -> None:
        st = self._state(emu)
        a, R, D, h = emu.n_axes, emu.R, emu.D, emu.h_s
        wd = emu._w
        kh = h * np.arange(D)
        taps_rev = emu.demod.fir_taps[::-1]
        dW = om - st["om_prev"]
        s = st["s"]
        for i in range(a):
            if dW[i]:
                s[i, 2:4] += dW[i] * (emu._euler[i] @ (s[i, 0:2] + emu._xs[i]))
        st["om_prev"] = om.copy()
        discs = [self._disc(emu, st, i, float(om[i])) for i in range(a)]
        fc = (om**2)[:, None] * emu._cf_xs  # (a, 2)
        tone = None
        if ex is not None:
            fc = fc + ex[:, :2]
            if emu._tone is not None and ex.shape[1] > 2:
                w_v = emu._tone[0]
                tone = (ex[:, 2] + 1j * ex[:, 3])[:, None] * np.exp(1j * w_v * h * D * np.arange(R))[None]  # V_j
                ev = np.exp(1j * w_v * h * np.arange(D + 1))  # e^{i w_v (t - t_j)} at the samples and the end
        kappa = emu._ft_kappa if emu._ft_kappa is not None else self.kappa
        r = np.empty((a, R), dtype=complex)
        sig_f, sig_p = emu._force_sigma, emu._pick_sigma
        for j in range(R):
            ad = emu._f0.astype(complex)
            as_ = st["G"].copy()
            npk = np.zeros(a, dtype=complex)
            if emu._noisy_force:
                nd = emu._rng_drive_noise.standard_normal((2, a))
                ns = emu._rng_sense_noise.standard_normal((2, a))
                ad = ad + sig_f[:, DRIVE] * (nd[0] + 1j * nd[1])
                as_ = as_ + sig_f[:, SENSE] * (ns[0] + 1j * ns[1])
            if emu._noisy_pickoff:
                npk_ = emu._rng_pickoff.standard_normal((2, a))
                npk = sig_p * (npk_[0] + 1j * npk_[1])
            th = st["theta"]
            for i in range(a):
                d = discs[i]
                A = np.array([ad[i], as_[i]])
                up = (d.b @ A) / (1j * wd[i] - d.lam)
                um = (d.b @ np.conj(A)) / (-1j * wd[i] - d.lam)
                zc = -(d.b @ fc[i]) / d.lam
                e = np.exp(1j * (th[i] + wd[i] * kh))  # carrier at the interval's samples
                zp = 0.5 * (up[:, None] * e[None] + um[:, None] * np.conj(e)[None]) + zc[:, None]  # (2, D)
                zv = 0.0
                if tone is not None:  # the tone's particular solution at the samples and the interval end
                    bv = d.b @ emu._tone[1][i]
                    vt = tone[i, j] * ev
                    zv = 0.5 * (bv[:, None] * vt[None] / (1j * w_v - d.lam)[:, None]
                                + bv[:, None] * np.conj(vt)[None] / (-1j * w_v - d.lam)[:, None])
                    zp = zp + zv[:, :D]
                z0 = d.Wp @ s[i]
                zt = zp + d.powers * (z0 - zp[:, 0])[:, None]  # (2 modes, D)
                p = 2.0 * (d.Vp[SENSE] @ zt).real + ((kappa[i] * emu._f0[i] + npk[i]) * e).real
                mixed = 2.0 * p * np.conj(e) * np.conj(emu._ref_rot[i])
                buf = st["buf"][i]
                buf[:-D] = buf[D:]
                buf[-D:] = mixed
                c = buf @ taps_rev
                g = self.gains[i]
                st["z"][i] += g.t_mid_s * c
                G = -(g.kp * c + g.ki * st["z"][i])
                st["G"][i] = G
                r[i, j] = -G * g.readout_rot
                e_end = np.exp(1j * (th[i] + wd[i] * h * D))
                zpe = 0.5 * (up * e_end + um * np.conj(e_end)) + zc + (zv[:, D] if tone is not None else 0.0)
                z_end = zpe + d.mu_d * (z0 - zp[:, 0])
                s[i] = 2.0 * (d.Vp @ z_end).real
            st["theta"] = np.mod(th + wd * h * D, 2 * np.pi)
        emu._z = np.array([d.Wp @ s[i] for i, d in enumerate(discs)])  # for GyroEmulator.state()
        emu._vp_last = np.array([d.Vp for d in discs])
        bb = emu.demod.lowpass(r)[:, 0]
        out[0] = emu.scale_factor * bb.real
        out[1] = -emu.scale_factor * bb.imag
        env = (s[:, DRIVE] - 1j * s[:, 2 + DRIVE] / wd) * np.exp(-1j * st["theta"])
        out[2] = np.abs(env)
        out[3] = np.angle(env)
        out[4] = wd / (2 * np.pi)
        cfg = emu.config
        if emu._closed:  # PLL on the phase, AGC on the amplitude (the rules of closed_loop)
            err = np.angle(env * 1j)
            emu._pll_int = emu._pll_int + err * emu.dt_s
            emu._w = emu._w_start + emu._k_pll * emu._pll_int
            tgt = emu.drive_target_m
            emu._f0 = np.maximum(emu._f0 * (1.0 + cfg.agc_gain * (tgt - out[2]) / tgt), 0.0)
            out[5] = (np.abs(err) < cfg.lock_phase_tol_rad) & (
                np.abs(out[2] / tgt - 1) < cfg.lock_amplitude_tol_fraction)
        else:
            out[5] = np.abs(out[2] / emu.drive_amplitude_m - 1) < cfg.lock_amplitude_tol_fraction
