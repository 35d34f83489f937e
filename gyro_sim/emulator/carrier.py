r"""The carrier-resolved (reference) path of :class:`~gyro_sim.emulator.engine.GyroEmulator`.

``fidelity='carrier'`` (alias ``'reference'``) and ``'envelope'`` run here: every output
period is resolved into ``R`` mid-rate intervals of ``D`` internal samples (>= 16 per drive
cycle), with the exact modal solution of the 2-DOF drive/sense dynamics at the held rate
(:mod:`gyro_sim.emulator.discretization`), and the sense signal is mixed, decimated by the
FIR and low-passed as the electronics do (:mod:`gyro_sim.emulator.readout`). It is the
reference the default output-rate integrator (:mod:`gyro_sim.emulator.output_rate`) is
tested against to ``1e-9`` of full scale.

A batch of ``S`` periods runs as stages (:meth:`CarrierPath._run_batch`):

1. **tables** -- the discretisation each period uses; a rate within
   ``omega_cache_tol_rad_s`` of the cached one reuses it, the difference entering as the
   first-order Coriolis forcing ``+-2 gamma_c (Omega - Omega_c)`` on the forced velocity
   phasors (exact rebuilds during the drive start-up);
2. **force phasors** per interval: drive ``F0`` + thermomechanical noise, sense noise;
3. **carrier phases** at every interval boundary;
4. **particular solution** at the boundaries and its jumps through the Toeplitz part of the
   modal recurrence;
5. **boundary chain** -- the one sequential part, period to period, with the exact Euler
   impulse ``s+ = s + dOmega (E s + e0)`` at each rate step;
6. **drive electronics** -- pickoff envelope, lock flags, PLL/AGC in closed loop;
7. **sense readout** -- summed in closed form (default), explicit samples
   (``keep_samples``), or the per-interval envelope (``'envelope'``).

The class is a mixin: its state (modal state ``_z``, carrier phase ``_theta``, NCO
frequency ``_w``, force amplitude ``_f0``, the cached discretisation tables) is set up by
``GyroEmulator.reset_state``.

Real-device inputs (issue 17; :mod:`gyro_sim.emulator.real_device`): the planes' cross-stiffness is
in the discretisation's full 2x2 ``K``; the drive voltage's **feedthrough** adds ``kappa F_0`` to
the steady sense phasor (it reaches the pickoff, not the mechanics); per period, ``_env_cur`` may
carry **extra constant forces** (the inertial load of a quasi-static acceleration, the static point's
thermal drift: added to ``f_c``) and the phasor ``V`` of a **vibration tone** ``Re(V e^{i w_v t})``
(m/s^2) whose force ``b_v Re(...)`` (``_tone = (w_v, b_v)``) has the modal particular solution
``1/2 b V e^{i w_v t} / (i w_v - lambda) + c.c. part`` at every interval boundary and the steady
sense response ``Re(Y e^{i w_v t})``, ``Y = [H(w_v) b_v]_p V``, in the readout (two more rows
``cos, sin (w_v k h)`` summed through the FIR in closed form).
"""
from __future__ import annotations

import math

import numpy as np

from gyro_sim.emulator.discretization import discretize_many
from gyro_sim.physics.dynamics import DRIVE, SENSE

__all__ = ["CarrierPath"]


class CarrierPath:
    """The reference integrator's methods (see module docstring); mixed into ``GyroEmulator``."""

    #: real-device inputs (set by :mod:`gyro_sim.emulator.real_device`): the feedthrough ``kappa`` per axis
    #: (m/N) or None, the tone ``(w_v, b_v (a, 2))`` or None, and this batch's ``{"fc": (S, a, 2),
    #: "tone": (S, a) complex}`` or None
    _ft_kappa = None
    _tone = None
    _env_cur = None

    #: per-rate discretisation tables gathered for each period of a batch
    _KEYS = ("omega", "lam", "Vp", "Wp", "b", "mu_d", "powers", "toeplitz", "mu_pow", "kinv_s", "K", "CG", "gpow")

    def _summed_readout(self, Xp, c, eb, st, wdrv, fc, out):
        """Carrier-resolved readout, summed in closed form (identical to the explicit samples).

        Within interval ``j`` the sense signal at internal sample ``k`` is
        ``p_jk = sum_r L_jr R_rk`` with rows ``R = (cos wkh, sin wkh, Re P_1k, Re P_2k, Im P_1k, Im P_2k, 1)``
        (``P_mk = e^{lambda_m k h}``) and per-interval coefficients ``L`` (steady phasor, transient modal
        amplitudes, constant). The decimating FIR output of the mixed signal ``2 p e^{-i(theta + phi_I)}``
        is therefore ``y_m = sum_b e^{-i theta_j} sum_r L_jr G_br``, ``j = m - K + 1 + b``, with
        ``G_br = 2 sum_k h_b[k] R_rk e^{-i w k h}``: every internal sample enters with its exact weight,
        only the order of the sums differs from sample-by-sample processing (tested equal to 1e-12).
        """
        a, R, D = self.n_axes, self.R, self.D
        S = Xp.shape[0]
        dm = self.demod
        K = dm.K
        # fixed rows (cos, sin, 1), per axis and drive frequency: (a, K, 3)
        key = wdrv.tobytes()
        if getattr(self, "_gfix_key", None) != key:
            kh = self.h_s * np.arange(D)
            e = np.exp(-1j * wdrv[:, None] * kh)  # (a, D)
            rows = np.stack([np.cos(wdrv[:, None] * kh), np.sin(wdrv[:, None] * kh), np.ones((a, D))], axis=1)
            self._gfix = 2.0 * np.einsum("bk,ark->abr", dm._h_blocks, rows * e[:, None, :])
            self._gfix_e = e
            self._gfix_key = key
        e = self._gfix_e
        if self._closed:  # the NCO frequency moved since the discretisation was built
            gp = self._gpow(st["powers"], np.broadcast_to(wdrv, (S, a)))
        else:
            gp = st["gpow"]  # (S, a, K, 4): Re P_1, Re P_2, Im P_1, Im P_2 rows, built with the discretisation
        G = np.concatenate([np.broadcast_to(self._gfix[None, :, :, :2], (S, a, K, 2)), gp,
                            np.broadcast_to(self._gfix[None, :, :, 2:], (S, a, K, 1))], axis=-1)  # (S, a, K, 7)
        Y = Xp * eb[..., :R]  # (S, a, R) steady phasor at each interval's absolute start phase
        Vc = st["Vp"][:, :, SENSE, :, None] * c  # (S, a, 2, R)
        pc = (st["kinv_s"] * fc).sum(-1)  # (S, a)
        L = np.concatenate([Y.real[:, :, None, :], -Y.imag[:, :, None, :], 2.0 * Vc.real, -2.0 * Vc.imag,
                            np.broadcast_to(pc[:, :, None, None], (S, a, 1, R))], axis=2)  # (S, a, 7, R)
        if self._tone is not None and self._env_cur is not None:  # the tone's steady response: two more rows
            Yv = self._tone_sense(st)  # (S, a, R)
            L = np.concatenate([L, Yv.real[:, :, None, :], -Yv.imag[:, :, None, :]], axis=2)
            G = np.concatenate([G, np.broadcast_to(self._tone_rows(wdrv)[None], (S, a, K, 2))], axis=-1)
        U = np.swapaxes(L, 2, 3) @ np.swapaxes(G, 2, 3)  # (S, a, R, K)
        U *= np.conj(eb[..., :R])[..., None]  # e^{-i theta_j}
        Uf = np.concatenate([dm._sum_hist, np.swapaxes(U, 0, 1).reshape(a, S * R, K)], axis=1)  # (a, K-1+n, K)
        n = S * R
        y = Uf[:, 0:n, 0].copy()
        for b in range(1, K):
            y += Uf[:, b:b + n, b]
        dm._sum_hist = Uf[:, n:, :].copy()
        y *= np.conj(self._ref_rot)[:, None]
        bb = dm.lowpass(y)
        out[0] = (self.scale_factor[:, None] * bb.real).T
        out[1] = (-self.scale_factor[:, None] * bb.imag).T

    def _tone_rows(self, wdrv):
        """FIR weights of the tone's rows ``2 sum_k h_b[k] (cos, sin)(w_v k h) e^{-i w k h}``: ``(a, K, 2)``."""
        kh = self.h_s * np.arange(self.D)
        w_v = self._tone[0]
        e = np.exp(-1j * wdrv[:, None] * kh)  # (a, D)
        rows = np.stack([np.cos(w_v * kh), np.sin(w_v * kh)])  # (2, D)
        return 2.0 * np.einsum("bk,rk,ak->abr", self.demod._h_blocks, rows, e)

    def _envelope_readout(self, Xp, c, eb, st, wdrv, out):
        """Envelope fidelity: per-interval mean of the analytic baseband of ``2 p e^{-i theta}``.

        ``2 p e^{-i theta} = X + 2 e^{-i theta_j} sum_m V_m c_mj e^{(lambda_m - i w) k h}`` plus terms at
        ``-w`` and ``-2 w`` that the FIR rejects; the mean over an interval of the exponential is the
        geometric sum ``(1 - q^D) / (D (1 - q))``, ``q = e^{(lambda - i w) h}``.
        """
        a, R, D = self.n_axes, self.R, self.D
        S = Xp.shape[0]
        q = np.exp((st["lam"] - 1j * wdrv[None, :, None]) * self.h_s)  # (S, a, 2)
        G = (1 - q**D) / (D * (1 - q))
        trans = 2.0 * np.conj(eb[..., :R]) * np.einsum("sam,samj->saj", st["Vp"][:, :, SENSE, :] * G, c)
        if self._tone is not None and self._env_cur is not None:  # its near-carrier part, interval mean
            qv = np.exp(1j * (self._tone[0] - wdrv) * self.h_s)  # (a,)
            dq = 1 - qv
            far = np.abs(dq) > 1e-12
            gv = np.where(far, (1 - qv**D) / (D * np.where(far, dq, 1.0)), 1.0)
            trans = trans + self._tone_sense(st) * np.conj(eb[..., :R]) * gv[None, :, None]
        ybar = np.swapaxes(Xp + trans, 0, 1).reshape(a, S * R)  # (a, S R)
        y = self.demod.fir_intervals(ybar) * np.conj(self._ref_rot)[:, None]
        bb = self.demod.lowpass(y)
        out[0] = (self.scale_factor[:, None] * bb.real).T
        out[1] = (-self.scale_factor[:, None] * bb.imag).T

    def _carrier_template(self, w: np.ndarray, S: int):
        """cos, sin and -sin of ``w (t - t0)`` at the internal samples of ``S`` periods, ``(a, S, R, D)`` (cached)."""
        key = (w.tobytes(), S)
        if getattr(self, "_tpl_key", None) != key:
            n = np.arange(S * self.R * self.D, dtype=float)
            ph = (w[:, None] * self.h_s) * n[None, :]
            shape = (self.n_axes, S, self.R, self.D)
            sin = np.sin(ph).reshape(shape)
            self._tpl = (np.cos(ph).reshape(shape), sin, -sin)
            self._tpl_key = key
        return self._tpl

    @property
    def _cur(self) -> list:
        """Current discretisation of each axis (views into the stacked table)."""
        return [{k: v[i:i + 1] for k, v in self._cur_stack.items()} for i in range(self.n_axes)]

    def _discretize_axes(self, omegas, axes) -> dict:
        d = discretize_many(self.models, omegas, self.h_s, self.D, self.R, powers=not self._envelope, which=axes)
        d["gpow"] = self._gpow(d["powers"], self._w[np.asarray(axes, dtype=int)]) if not self._envelope else \
            np.zeros((len(d["omega"]), self.demod.K, 4), dtype=complex)
        return d

    def _gpow(self, powers: np.ndarray, w: np.ndarray) -> np.ndarray:
        """Summed-readout FIR weights of the modal rows: ``2 sum_k h_b[k] (Re|Im) P_mk e^{-i w k h}`` -> (..., K, 4)."""
        e = np.exp(-1j * w[..., None] * self.h_s * np.arange(self.D))  # (..., D)
        PP = np.concatenate([powers.real * e[..., None, :], powers.imag * e[..., None, :]], axis=-2)  # (..., 4, D)
        return 2.0 * np.swapaxes(PP @ self.demod._h_blocks.T, -1, -2)

    def _run_batch(self, wb: np.ndarray, out: np.ndarray):
        """Advance ``S = len(wb)`` output periods (exact), synthesise, demodulate; fill ``out`` (6, S, a).

        The carrier-resolved (reference) path, as its stages: the discretisation each period
        uses, the force phasors, the carrier phases, the particular solution, the sequential
        period-boundary chain, the drive electronics, and the sense readout.
        """
        S = wb.shape[0]
        st, dW = self._batch_tables(wb)
        wdrv = self._w  # (a,) drive (NCO) frequency, constant over the batch
        A, fc, h_sd, h_ss = self._force_phasors(wb, st, wdrv)
        theta0, eb, ebc = self._carrier_phases(S, wdrv)
        start0, g_end, mR, Td = self._particular_solution(st, A, fc, eb, ebc, wdrv)
        c0, z_end = self._boundary_chain(st, dW, start0, g_end, mR)
        c = st["mu_pow"] * c0[..., None] + Td  # (S, a, 2, R) modal amplitudes in every interval
        self._drive_electronics(st, z_end, ebc, wdrv, out)
        self._steps += S
        self._sense_readout(st, A, fc, h_sd, h_ss, c, eb, theta0, wdrv, out)

    def _batch_tables(self, wb: np.ndarray):
        """Which discretisation each period uses (stacked ``(S, a, ...)`` tables) and the rate steps ``dW (S, a)``.

        A rate within ``omega_cache_tol_rad_s`` of the current discretisation's reuses it (the
        difference enters as Coriolis forcing in :meth:`_force_phasors`); the first-order
        correction assumes a steady drive, so during start-up every change is rebuilt exactly.
        """
        S, a = wb.shape
        tol_run = self.config.omega_cache_tol_rad_s
        n_start = max(0, int(math.ceil(self.startup_s / self.dt_s)) - self._steps)  # periods still in start-up
        dW = np.zeros((S, a))
        # gid[s, i]: row of the table [current discretisations (a rows); new ones] used by axis i in period s
        gid = np.tile(np.arange(a), (S, 1))
        new_om, new_ax = [], []
        cur = self._cur_stack
        for i in range(a):
            cached, prev = cur["omega"][i], self._omega_prev[i]
            col = wb[:, i]
            if np.all(col == prev):  # common case: held rate, nothing to do for this axis
                continue
            row = i
            for s_ in range(S):
                om = col[s_]
                if om != prev:
                    dW[s_, i] = om - prev
                    prev = om
                    if abs(om - cached) > (0.0 if s_ < n_start else tol_run):
                        row = a + len(new_om)
                        new_om.append(om)
                        new_ax.append(i)
                        cached = om
                gid[s_, i] = row
            self._omega_prev[i] = prev
        if not new_om:  # every period of the batch uses the current discretisation of each axis
            st = self._bcast.get(S)
            if st is None:
                if len(self._bcast) >= 8:  # batch sizes vary with scheduling: keep a few, never grow
                    self._bcast.clear()
                st = self._bcast[S] = {k: np.broadcast_to(v[None], (S,) + v.shape) for k, v in cur.items()}
        else:  # one vectorised discretisation for every new rate of every axis, then one gather per key
            nd = self._discretize_axes(new_om, new_ax)
            table = {k: np.concatenate([cur[k], nd[k]]) for k in self._KEYS}
            st = {k: v[gid] for k, v in table.items()}  # (S, a, ...)
            self._cur_stack = {k: v[gid[-1]] for k, v in table.items()}
            self._bcast = {}
        return st, dW

    def _force_phasors(self, wb, st, wdrv):
        """Force phasors per interval ``A (S, a, 2, R)`` (drive ``F0`` + noise, sense noise, the Coriolis
        correction of a cached discretisation), the centrifugal force ``fc (S, a, 2)`` and the
        sense receptances ``h_sd``, ``h_ss`` at the drive frequency."""
        S, a = wb.shape
        R = self.R
        Z = st["K"] - (wdrv**2)[None, :, None, None] * self._M[None] + 1j * wdrv[None, :, None, None] * st["CG"]
        det = Z[..., 0, 0] * Z[..., 1, 1] - Z[..., 0, 1] * Z[..., 1, 0]
        h_sd = -Z[..., 1, 0] / det  # sense response to drive force (S, a)
        h_ss = Z[..., 0, 0] / det  # sense response to sense force
        A = np.zeros((S, a, 2, R), dtype=complex)
        A[:, :, DRIVE, :] = self._f0[None, :, None]
        self._f0_batch = self._f0.copy()  # the drive force of this batch (the loops update _f0 before the readout)
        if self._noisy_force:
            nd_ = self._rng_drive_noise.standard_normal((S, 2, a, R))
            ns_ = self._rng_sense_noise.standard_normal((S, 2, a, R))
            A[:, :, DRIVE, :] += self._force_sigma[None, :, DRIVE, None] * (nd_[:, 0] + 1j * nd_[:, 1])
            A[:, :, SENSE, :] += self._force_sigma[None, :, SENSE, None] * (ns_[:, 0] + 1j * ns_[:, 1])
        fc = (wb**2)[..., None] * self._cf_xs[None]  # (S, a, 2) centrifugal force on the static deflection
        if self._env_cur is not None:  # a quasi-static acceleration's inertial load, the static point's drift
            fc = fc + self._env_cur["fc"]
        # rate within the cache tolerance of the discretisation's: the Coriolis difference as forcing,
        # F_s += 2 gamma_c dW q', F_d -= 2 gamma_c dW p', with the forced (steady) velocity phasors at w
        d_om = wb - st["omega"]  # (S, a)
        if np.any(d_om):
            h_dd = Z[..., 1, 1] / det
            h_ds = -Z[..., 0, 1] / det
            Xq = h_dd[..., None] * A[:, :, DRIVE, :] + h_ds[..., None] * A[:, :, SENSE, :]
            Xs = h_sd[..., None] * A[:, :, DRIVE, :] + h_ss[..., None] * A[:, :, SENSE, :]
            k = (2j * self._coriolis[None, :] * wdrv[None, :] * d_om)[..., None]  # (S, a, 1)
            A[:, :, SENSE, :] += k * Xq
            A[:, :, DRIVE, :] -= k * Xs
        return A, fc, h_sd, h_ss

    def _carrier_phases(self, S: int, wdrv):
        """Carrier phase at each period start ``theta0 (S, a)`` and ``e^{+-i theta}`` at every interval
        boundary ``(S, a, R + 1)``; advances the emulator's phase by ``S`` periods."""
        step_phase = wdrv * self.h_s * self.D * self.R
        theta0 = np.empty((S, self.n_axes))
        th = self._theta
        for s_ in range(S):
            theta0[s_] = th
            th = np.mod(th + step_phase, 2 * np.pi)
        self._theta = th
        eb = np.exp(1j * (theta0[..., None] + (wdrv * self.h_s * self.D)[None, :, None] * self._jR1))
        return theta0, eb, np.conj(eb)

    def _particular_solution(self, st, A, fc, eb, ebc, wdrv):
        """Particular (forced) modal solution at the interval boundaries, its jumps through the
        Toeplitz part of the recurrence, and the per-period affine map ``z_end = g_end + mR c0``."""
        R = self.R
        lam, bmat = st["lam"], st["b"]
        up = (bmat @ A) / (1j * wdrv[None, :, None] - lam)[..., None]  # (S, a, 2, R)
        um = (bmat @ np.conj(A)) / (-1j * wdrv[None, :, None] - lam)[..., None]
        zc = -(bmat @ fc[..., None])[..., 0] / lam  # (S, a, 2)
        zp_start = 0.5 * (up * eb[:, :, None, :R] + um * ebc[:, :, None, :R])
        zp_end = 0.5 * (up * eb[:, :, None, 1:] + um * ebc[:, :, None, 1:])
        d = np.zeros_like(zp_start)
        d[..., :-1] = zp_end[..., :-1] - zp_start[..., 1:]
        Td = (st["toeplitz"] @ d[..., None])[..., 0]  # (S, a, 2, R)
        if self._tone is not None and self._env_cur is not None:  # the tone's particular solution
            tp = self._tone_particular(st)
            zp_start = zp_start + tp[..., :R]
            zp_end = zp_end + tp[..., 1:]
            d[..., :-1] = zp_end[..., :-1] - zp_start[..., 1:]
            Td = (st["toeplitz"] @ d[..., None])[..., 0]
        start0 = zp_start[..., 0] + zc  # (S, a, 2)
        mR = st["mu_d"] * st["mu_pow"][..., -1]
        g_end = zp_end[..., -1] + zc + st["mu_d"] * Td[..., -1]
        return start0, g_end, mR, Td

    def _tone_phasors(self, S: int):
        """``V e^{i w_v tau_j}`` at the interval boundaries ``j = 0 .. R`` of each period ``(S, a, R + 1)``."""
        w_v = self._tone[0]
        tau = self.h_s * self.D * self._jR1
        return self._env_cur["tone"][..., None] * np.exp(1j * w_v * tau)[None, None, :]

    def _tone_particular(self, st):
        """Modal particular solution of the tone force ``b_v Re(V e^{i w_v t})`` at the boundaries
        ``(S, a, 2, R + 1)``."""
        w_v, b_v = self._tone
        ev = self._tone_phasors(st["lam"].shape[0])
        bb = (st["b"] @ b_v[None, :, :, None])[..., 0]  # (S, a, 2 modes)
        lam = st["lam"][..., None]
        return 0.5 * (bb[..., None] * ev[:, :, None, :] / (1j * w_v - lam)
                      + bb[..., None] * np.conj(ev)[:, :, None, :] / (-1j * w_v - lam))

    def _tone_sense(self, st):
        """Steady sense displacement phasor of the tone at each interval start ``(S, a, R)``:
        ``[H(w_v) b_v]_p V e^{i w_v tau_j}``."""
        w_v, b_v = self._tone
        Z = st["K"] - w_v**2 * self._M[None] + 1j * w_v * st["CG"]
        y = np.linalg.solve(Z, np.broadcast_to(b_v[None, :, :, None], Z.shape[:2] + (2, 1)).astype(complex))[..., 0]
        return y[..., SENSE][..., None] * self._tone_phasors(Z.shape[0])[..., :self.R]

    def _euler_kicks(self, st, dW):
        """The Euler impulse of each rate step as a linear map on the modal state (kicked periods only).

        ``z' = Wp_new [(I + dW E_ext)(Vp_old z + conj(Vp_old z)) + dW j0]``; returns
        ``{period: (kz, kc, k0)}`` with ``z' = kz z + kc conj(z) + k0``.
        """
        kick_rows = np.nonzero(dW.any(axis=1))[0]
        if not len(kick_rows):
            return {}
        a = self.n_axes
        vp_old = np.concatenate([self._vp_last[None], st["Vp"][:-1]])[kick_rows]  # (k, a, 4, 2)
        wp_new = st["Wp"][kick_rows]  # (k, a, 2, 4)
        dwk = dW[kick_rows]  # (k, a)
        J = np.zeros((len(kick_rows), a, 4, 4))
        J[..., 0, 0] = J[..., 1, 1] = J[..., 2, 2] = J[..., 3, 3] = 1.0
        J[..., 2:4, 0:2] += dwk[..., None, None] * self._euler[None]
        j0 = np.zeros((len(kick_rows), a, 4))
        j0[..., 2:4] = dwk[..., None] * np.einsum("aij,aj->ai", self._euler, self._xs)[None]
        WJ = wp_new @ J
        kz, kc = WJ @ vp_old, WJ @ np.conj(vp_old)
        k0 = (wp_new @ j0[..., None])[..., 0]
        return {int(r): (kz[n], kc[n], k0[n]) for n, r in enumerate(kick_rows)}

    def _boundary_chain(self, st, dW, start0, g_end, mR):
        """The only sequential part: the modal state from period boundary to boundary (+ Euler kicks).

        Returns the transient amplitudes at each period start ``c0 (S, a, 2)`` and the modal
        state at each period end ``z_end (S, a, 2)``.
        """
        S = start0.shape[0]
        c0 = np.empty_like(start0)
        z_end = np.empty_like(start0)
        kicks = self._euler_kicks(st, dW)
        z = self._z
        for s_ in range(S):
            kick = kicks.get(s_)
            if kick is not None:
                kz, kc, k0 = kick
                z = (kz @ z[..., None])[..., 0] + (kc @ np.conj(z)[..., None])[..., 0] + k0
            c0[s_] = z - start0[s_]
            z = g_end[s_] + mR[s_] * c0[s_]
            z_end[s_] = z
        self._z = z
        self._vp_last = st["Vp"][-1].copy()
        return c0, z_end

    def _drive_electronics(self, st, z_end, ebc, wdrv, out):
        """Drive pickoff (exact state at each period end), lock flags, and in closed loop the PLL/AGC
        update (``S == 1``: the loops feed back every period). Fills ``out[2:6]``."""
        s_end = 2.0 * np.einsum("saij,saj->sai", st["Vp"], z_end).real  # (S, a, 4)
        env = (s_end[..., DRIVE] - 1j * s_end[..., 2 + DRIVE] / wdrv) * ebc[..., self.R]
        amp = np.abs(env)
        out[2] = amp
        out[3] = np.angle(env)
        out[4] = wdrv / (2 * np.pi)
        cfg = self.config
        if self._closed:
            err = np.angle(env[-1] * 1j)  # 0 at resonance (displacement lags force by 90 deg)
            self._pll_int += err * self.dt_s
            self._w = self._w_start + self._k_pll * self._pll_int
            # AGC: integral control of the force amplitude towards the target drive amplitude
            self._f0 = np.maximum(
                self._f0 * (1.0 + cfg.agc_gain * (self.drive_target_m - amp[-1]) / self.drive_target_m), 0.0
            )
            out[5] = (np.abs(err) < cfg.lock_phase_tol_rad) & (
                np.abs(amp / self.drive_target_m - 1) < cfg.lock_amplitude_tol_fraction
            )
        else:
            out[5] = np.abs(amp / self.drive_amplitude_m - 1) < cfg.lock_amplitude_tol_fraction

    def _sense_readout(self, st, A, fc, h_sd, h_ss, c, eb, theta0, wdrv, out):
        """Sense pickoff (forced + transient response, pickoff noise), mixing, FIR decimation and
        low-pass: fills ``out[0]`` (in-phase rate) and ``out[1]`` (quadrature)."""
        Xp = h_sd[..., None] * A[:, :, DRIVE, :] + h_ss[..., None] * A[:, :, SENSE, :]  # (S, a, R)
        if self._ft_kappa is not None:  # the drive voltage read by the pickoff: kappa F_0, in phase with F_0
            Xp = Xp + (self._ft_kappa * self._f0_batch)[None, :, None]
        if self._noisy_pickoff:
            S, a = theta0.shape
            npk = self._rng_pickoff.standard_normal((S, 2, a, self.R))
            Xp = Xp + self._pick_sigma[None, :, None] * (npk[:, 0] + 1j * npk[:, 1])
        if self._envelope:
            self._envelope_readout(Xp, c, eb, st, wdrv, out)
        elif not self.keep_samples:
            self._summed_readout(Xp, c, eb, st, wdrv, fc, out)
        else:
            self._explicit_readout(Xp, c, st, theta0, wdrv, fc, out)

    def _explicit_readout(self, Xp, c, st, theta0, wdrv, fc, out):
        """Explicit carrier-rate samples (what ``keep_samples`` records), mixed, decimated, filtered.

        Real arithmetic, axis order ``(a, S, R, D)``, written straight into the FIR buffer. Within
        the batch ``e^{i theta(t)} = e^{i theta0} E_t(t)`` with a cached template
        ``E_t = e^{i w (t - t0)}``: the per-axis factor ``e^{i theta0}`` goes into the phasors here
        and back out after the (linear) FIR.
        """
        S, a = theta0.shape
        R = self.R
        Er, Ei, nEi = self._carrier_template(wdrv, S)  # (a, S, R, D) cos, sin, -sin of w (t - t0)
        rot0 = np.exp(1j * theta0[0])  # (a,)
        Xt = np.swapaxes(Xp, 0, 1) * rot0[:, None, None]  # (a, S, R)
        p = Xt.real[..., None] * Er
        p -= Xt.imag[..., None] * Ei  # steady (forced) response Re(X e^{i theta})
        Vc = np.swapaxes(st["Vp"][:, :, SENSE, :, None] * c, 0, 1)  # (a, S, 2, R)
        Pt = np.swapaxes(st["powers"], 0, 1)  # (a, S, 2, D)
        Lm = np.concatenate([Vc.real, -Vc.imag], axis=2)  # (a, S, 4, R)
        Rm = np.concatenate([Pt.real, Pt.imag], axis=2)  # (a, S, 4, D)
        p += 2.0 * (np.swapaxes(Lm, 2, 3) @ Rm)  # transient (free) modal response 2 Re(V c e^{lambda t})
        p += np.swapaxes((st["kinv_s"] * fc).sum(-1), 0, 1)[..., None, None]
        if self._tone is not None and self._env_cur is not None:  # the tone at every sample
            Yv = np.swapaxes(self._tone_sense(st), 0, 1)  # (a, S, R)
            ph = self._tone[0] * self.h_s * np.arange(self.D)
            p += Yv.real[..., None] * np.cos(ph) - Yv.imag[..., None] * np.sin(ph)
        self.last_samples = {"p_m": np.swapaxes(p, 0, 1).copy(), "t0_s": self.time_s}
        # mixing: 2 p e^{-i (theta + phi_I)} = 2 e^{-i (theta0 + phi_I)} [p E_t^*]
        buf, new = self.demod.mix_buffer(S * R)
        new5 = new.reshape(2, a, S, R, self.D)
        np.multiply(p, Er, out=new5[0])
        np.multiply(p, nEi, out=new5[1])
        rot = 2.0 * np.conj(rot0 * self._ref_rot)
        y = self.demod.fir(buf, S * R, rot)  # (a, S R) mid-rate baseband I - iQ (m)
        bb = self.demod.lowpass(y)  # (a, S) at the period ends
        out[0] = (self.scale_factor[:, None] * bb.real).T
        out[1] = (-self.scale_factor[:, None] * bb.imag).T
