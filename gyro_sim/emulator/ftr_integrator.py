r"""Output-rate integrator of the force-to-rebalance sense: the FTR period maps chained, exactly.

:func:`gyro_sim.emulator.force_rebalance.ftr_period_maps` gives, for a held rate, the exact linear map
of one output period from the carried state ``xi_k = (s, z~, G~, c~_tail)`` (real form, ``n_s`` =
14 for ``K = 4``) and the period's inputs ``u_k = (F~_k, f_c, tone)`` and noise to ``xi_{k+1}`` and
to the LPF head of the rate channel (``e^{-i theta_k}`` factored out). This module strings the periods
together like :mod:`gyro_sim.emulator.output_rate` does for the open loop:

1. **Rate steps**: the Euler impulse ``s_k^+ = s_k + dOmega_k (E s_k + e_0)`` on the mechanical part;
2. **State**: ``xi_{k+1} = Phi_k xi_k^+ + B_k u_k + L_k eta_k``, over a batch one block-bidiagonal
   unit lower-triangular system (band width ``2 n_s - 1``) solved by LAPACK ``dtbtrs``: forward
   substitution, i.e. exactly the recursion;
3. **Readout**: ``head_k = e^{-i theta_k}(C_k xi_k^+ + D_k u_k + noise)``, the LPF over the periods
   (the rate channel's inputs all lie inside their period: no tail).

The maps at a held rate are the exact maps (cached); at changing rates each period's map is summed
from the Taylor series in the rate (:class:`~gyro_sim.emulator.axis_maps.AxisMaps`), beyond the series
taken exactly. The noise is ``L(Omega_k) eta_k`` on the fixed basis of :class:`AxisMaps` (every
covariance entry to ``1e-9`` of ``sigma_i sigma_j``). :func:`published_variance` gives the exact
variance of the published rate from the same map (discrete Lyapunov equation of the state and the
LPF in the period frame).
"""
from __future__ import annotations

import numpy as np
from scipy.linalg import lapack, solve_discrete_lyapunov

from gyro_sim.emulator.axis_maps import AxisMaps, real_form
from gyro_sim.emulator.force_rebalance import ftr_layout, ftr_period_maps
from gyro_sim.emulator.output_rate import OutputRateIntegrator

__all__ = ["FtrIntegrator", "block_solve", "published_variance"]


def block_solve(phi: np.ndarray, rhs: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """Solve ``x_{k+1} = phi_k x_k + rhs_k`` (``k = 0 .. n-1``) from ``x_0 = x0`` in one band solve.

    ``phi (n, ns, ns)`` per period or ``(ns, ns)`` held; ``rhs (n, ns)``. Returns ``x_{k+1} (n, ns)``.
    The system's column block ``k - 1`` holds ``-phi_k`` at band rows ``ns + r - c`` (LAPACK lower band
    storage, ``kd = 2 ns - 1``); the unit diagonal is not stored.
    """
    n, ns = rhs.shape
    rhs = rhs.copy()
    rhs[0] += (phi if phi.ndim == 2 else phi[0]) @ x0
    if n == 1:
        return rhs
    kd = 2 * ns - 1
    ab = np.zeros((kd + 1, n, ns))
    r, c = np.meshgrid(np.arange(ns), np.arange(ns), indexing="ij")
    ph = np.broadcast_to(phi, (n - 1, ns, ns)) if phi.ndim == 2 else phi[1:]
    ab[ns + r - c, :n - 1, c] = -np.moveaxis(ph, 0, -1)
    x, info = lapack.dtbtrs(ab.reshape(kd + 1, n * ns), rhs.reshape(-1, 1), uplo="L", diag="U")
    if info != 0:  # pragma: no cover - unit diagonal: never singular
        raise RuntimeError(f"dtbtrs failed (info={info})")
    return x.reshape(n, ns)


class FtrIntegrator(OutputRateIntegrator):
    """Exact output-rate stepping of ``n_axes`` open-loop-driven devices with FTR sense.

    Parameters as :class:`~gyro_sim.emulator.output_rate.OutputRateIntegrator`, plus ``gains`` (one
    :class:`~gyro_sim.emulator.force_rebalance.FtrGains` per axis) and ``kappa`` (feedthrough, m/N, per
    axis).
    """

    def __init__(self, models, w_drive_rad_s, f0_n, h_s, D, R, demod, phi_ref_rad, force_sigma_n, pick_sigma_m,
                 rho_rad_s: float, gains, kappa=None, rng=None):
        K = demod.K
        self.lay = ftr_layout(K, demod._n_iir, False)
        kappa = np.zeros(len(models)) if kappa is None else np.asarray(kappa, dtype=float)
        shared = {}

        def factory(i, m):
            key = (repr(m.mass_kg.tolist()), repr(m.stiffness_electrostatic_n_m.tolist()),
                   repr(m.damping_n_s_m.tolist()), float(getattr(m, "stiffness_coupling_n_m", 0.0)),
                   float(w_drive_rad_s[i]), float(phi_ref_rad[i]), tuple(force_sigma_n[i]), float(pick_sigma_m[i]),
                   gains[i], float(kappa[i]))
            if key not in shared:
                def fn(omegas, i=i, m=m):
                    return ftr_period_maps(m, omegas, float(w_drive_rad_s[i]), h_s, D, R, demod._h_blocks,
                                           demod._Gam_T, demod._out_u, float(phi_ref_rad[i]), force_sigma_n[i],
                                           float(pick_sigma_m[i]), gains[i], feedthrough_m_per_n=float(kappa[i]))
                mp = AxisMaps(fn, rho_rad_s)
                mp.n_det = self.lay["n_det"]
                shared[key] = mp
            return shared[key]

        super().__init__(models, w_drive_rad_s, f0_n, h_s, D, R, demod, phi_ref_rad, force_sigma_n, pick_sigma_m,
                         rho_rad_s, rng=rng, maps_factory=factory)

    def reset(self):
        super().reset()
        self.xi = np.zeros((self.n_axes, self.lay["n_state"]))

    def _real_maps(self, i: int, o: np.ndarray, held: bool) -> np.ndarray:
        """The deterministic columns of the map in real form: ``(1 or n, rows_r, n_det)``."""
        mp, nd = self.maps[i], self.lay["n_det"]
        if held:
            key = ("ftr_held", i, float(o[0]))
            got = self._mat_cache.get(key)
            if got is None:
                if len(self._mat_cache) > 64:
                    self._mat_cache.clear()
                got = self._mat_cache[key] = real_form(mp.at(float(o[0]))[:, :nd])[None]
            return got
        pw, outside = mp.powers(o)
        nt = pw.shape[1]
        coef = real_form(mp.series.coef[:nt, :, :nd])  # (nt, rows_r, n_det)
        M = (pw @ coef.reshape(nt, -1)).reshape((len(o),) + coef.shape[1:])
        for k in np.nonzero(outside)[0]:
            M[k] = real_form(mp.exact(float(o[k]))[:, :nd])
        return M

    def run(self, omega: np.ndarray, extra=None):
        """Advance ``n`` periods at held rates ``omega (n, a)``; returns ``(bb (n, a), s_end (n, a, 4),
        theta_end (n, a))`` as :meth:`OutputRateIntegrator.run` (``bb``: the LPF output of the force
        channel ``r``, N)."""
        if extra is not None and np.any(extra):
            raise NotImplementedError("sense_mode='force_rebalance' with an environment (temperature, acceleration, "
                                      "vibration tone) is not supported yet")
        omega = np.asarray(omega, dtype=float)
        n, a = omega.shape
        step = self.w * self.T_s
        theta = self.theta[:, None] + step[:, None] * np.arange(n + 1, dtype=float)
        rot = np.exp(1j * theta[:, :-1])  # (a, n)
        eta = self.rng.standard_normal((n, a, self._r_noise)) if self.noisy else None
        m1 = self.n_iir + 1
        v = np.empty((a, m1, n), dtype=complex)
        s_end = np.empty((n, a, 4))
        for i in range(a):
            xi_next, head = self._axis_ftr(i, omega[:, i], rot[i], eta)
            v[i] = (head * rot[i].conj()[:, None]).T
            s_end[:, i] = xi_next[:, :4]
        bb = self._lowpass(v)
        self.theta = np.mod(theta[:, -1], 2 * np.pi)
        self.omega_prev = omega[-1].copy()
        self.s = self.xi[:, :4].copy()
        return bb, s_end, theta[:, 1:].T

    def _axis_ftr(self, i: int, o: np.ndarray, rot: np.ndarray, eta):
        """Axis ``i`` over the batch: the states ``xi_{k+1} (n, n_s)`` and the heads ``(n, n_iir + 1)``."""
        lay = self.lay
        n = len(o)
        held = bool(np.all(o == o[0]))
        M = self._real_maps(i, o, held)  # (1 or n, rows_r, n_det)
        sr, sc = lay["state_rows_real"], lay["state_cols"]
        hr, hi = lay["head_re"], lay["head_im"]
        phi = M[:, sr][:, :, sc]  # (1 or n, ns, ns)
        u = np.zeros((n, 4))  # F~ (re, im), f_c
        u[:, 0] = self.f0[i] * rot.real
        u[:, 1] = self.f0[i] * rot.imag
        u[:, 2:4] = (o**2)[:, None] * self._cfxs[i][None]
        B = M[:, sr, 4:8]
        rhs = np.einsum("nrc,nc->nr", B, u) if not held else u @ B[0].T
        dW = np.diff(np.concatenate([[self.omega_prev[i]], o]))
        eul, xs = self._euler[i], self._xs[i]
        x0 = self.xi[i].copy()
        if held:
            if dW[0]:
                x0[2:4] += dW[0] * (eul @ (x0[0:2] + xs))
            phi_eff = phi[0]
        else:
            phi_eff = phi.copy()
            kick = dW != 0
            phi_eff[kick, :, 0:2] += dW[kick, None, None] * (phi[kick][:, :, 2:4] @ eul)
            rhs[kick] += dW[kick, None] * (phi[kick][:, :, 2:4] @ (eul @ xs))
        noise = None
        if eta is not None:
            noise = self.maps[i].noise_rows(o, eta[:, i]) if not held else \
                eta[:, i] @ self._padded_factor(i, float(o[0])).T
            rhs += noise[:, sr]
        if held:
            xs_all = block_solve(phi_eff, rhs, x0)
        else:
            xs_all = block_solve(phi_eff, rhs, self.xi[i])
        prev = np.concatenate([self.xi[i][None], xs_all[:-1]])  # xi_k before the kick
        prev_k = prev.copy()  # xi_k^+
        prev_k[:, 2:4] += dW[:, None] * ((prev[:, 0:2] + xs[None]) @ eul.T)
        if held:
            prev_k[0] = x0
            prev_k[1:] = prev[1:]
        cols = np.concatenate([prev_k, u], axis=1)  # (n, ns + 4): xi^+, then u
        Mh_re = M[:, hr][:, :, np.r_[sc, 4:8]]
        Mh_im = M[:, hi][:, :, np.r_[sc, 4:8]]
        if held:
            h_re, h_im = cols @ Mh_re[0].T, cols @ Mh_im[0].T
        else:
            h_re = np.einsum("nrc,nc->nr", Mh_re, cols)
            h_im = np.einsum("nrc,nc->nr", Mh_im, cols)
        if noise is not None:
            h_re = h_re + noise[:, hr]
            h_im = h_im + noise[:, hi]
        self.xi[i] = xs_all[-1]
        return xs_all, h_re + 1j * h_im


def published_variance(mp: AxisMaps, lay: dict, demod, w_rad_s: float, T_s: float, scale: float) -> float:
    """Exact variance of the published rate ((rad/s)^2) at a held rate 0 from the map's noise.

    In the period frame the noise state ``xi`` and the LPF state ``x^ = x e^{i theta_k}`` obey one real
    LTI recursion, ``xi' = Phi xi + L_s eta``, ``x^' = e^{i w T}(x^ A^R + head[:n])``; the published rate is
    ``scale Re(e^{-i theta_k} y^)``, ``y^ = x^ c + head[n]``, whose variance over the carrier phases is
    ``scale^2 E|y^|^2 / 2`` (the ``2 w`` pseudo-covariance averages out and is ~80 dB down anyway).
    """
    Mfull = real_form(mp.at(0.0))
    Lf = mp.noise_factor(0.0)  # (rows_r, r)
    sr, sc = lay["state_rows_real"], lay["state_cols"]
    hr, hi = lay["head_re"], lay["head_im"]
    ns = len(sr)
    n = demod._n_iir
    Ar = demod._AR_T.T  # column form: x^T' = Ar x^T
    cr, ci = np.cos(w_rad_s * T_s), np.sin(w_rad_s * T_s)
    Rot = np.array([[cr, -ci], [ci, cr]])
    F = np.zeros((ns + 2 * n, ns + 2 * n))
    F[:ns, :ns] = Mfull[sr][:, sc]
    # [Re x^; Im x^]' = Rot (x) (blockdiag(Ar, Ar) [Re x^; Im x^] + [Re h; Im h])
    Cre, Cim = Mfull[hr[:n]][:, sc], Mfull[hi[:n]][:, sc]
    for a_ in range(2):
        for b_ in range(2):
            F[ns + a_ * n:ns + (a_ + 1) * n, ns + b_ * n:ns + (b_ + 1) * n] = Rot[a_, b_] * Ar
    F[ns:ns + n, :ns] = cr * Cre - ci * Cim
    F[ns + n:, :ns] = ci * Cre + cr * Cim
    G = np.zeros((ns + 2 * n, Lf.shape[1]))
    G[:ns] = Lf[sr]
    G[ns:ns + n] = cr * Lf[hr[:n]] - ci * Lf[hi[:n]]
    G[ns + n:] = ci * Lf[hr[:n]] + cr * Lf[hi[:n]]
    S = solve_discrete_lyapunov(F, G @ G.T)
    c = demod._out_x
    y_re = np.zeros(ns + 2 * n)
    y_im = np.zeros(ns + 2 * n)
    y_re[:ns], y_im[:ns] = Mfull[hr[n]][sc], Mfull[hi[n]][sc]
    y_re[ns:ns + n], y_im[ns + n:] = c, c
    l_re, l_im = Lf[hr[n]], Lf[hi[n]]
    e2 = y_re @ S @ y_re + l_re @ l_re + y_im @ S @ y_im + l_im @ l_im
    return float(scale**2 * e2 / 2)
