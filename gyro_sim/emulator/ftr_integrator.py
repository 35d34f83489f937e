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

The carrier phase ``theta_k`` follows the open loop's rule (:mod:`gyro_sim.emulator.output_rate`,
"Carrier phase"; :meth:`~gyro_sim.emulator.output_rate.PeriodState.carrier_phases`): one function of
the period count, so a batch and one-period calls rotate the drive and the noise by the same
``e^{i theta_k}`` bit for bit, however the periods are split.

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


#: work arrays of :func:`block_solve` per shape (the entries it never writes stay 0)
_BAND_BUF: dict = {}


def block_solve(phi: np.ndarray, rhs: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """Solve ``x_{k+1} = phi_k x_k + rhs_k`` (``k = 0 .. n-1``) from ``x_0 = x0`` in one band solve.

    ``phi (n, ns, ns)`` per period or ``(ns, ns)`` held; ``rhs (n, ns)``. Returns ``x_{k+1} (n, ns)``.
    The system's column ``j = (k - 1) ns + c`` holds ``-phi_k[r, c]`` at band row ``ns + r - c`` (LAPACK
    lower band storage, ``kd = 2 ns - 1``, built in Fortran order through one strided view); the unit
    diagonal is not stored.
    """
    n, ns = rhs.shape
    rhs = rhs.copy()
    rhs[0] += (phi if phi.ndim == 2 else phi[0]) @ x0
    if n == 1:
        return rhs
    kd = 2 * ns - 1
    base = _BAND_BUF.get((n, ns))  # C (n ns, kd + 1) = Fortran (kd + 1, n ns); only the band rows written below
    if base is None:
        if len(_BAND_BUF) > 8:
            _BAND_BUF.clear()
        base = _BAND_BUF[(n, ns)] = np.zeros((n, ns, kd + 1))
    # base[k - 1, c, ns - c + r] = -phi_k[r, c] is, in the flat buffer, (k - 1) S + c kd + ns + r: one strided view
    S = ns * (kd + 1) * base.itemsize
    view = np.lib.stride_tricks.as_strided(base.reshape(-1)[ns:], shape=(n - 1, ns, ns),
                                           strides=(S, kd * base.itemsize, base.itemsize))
    np.negative(np.swapaxes(phi, -1, -2) if phi.ndim == 2 else np.swapaxes(phi[1:], 1, 2), out=view)
    ab = base.reshape(n * ns, kd + 1).T
    x, info = lapack.dtbtrs(ab, rhs.reshape(-1, 1), uplo="L", diag="U")
    if info != 0:  # pragma: no cover - unit diagonal: never singular
        raise RuntimeError(f"dtbtrs failed (info={info})")
    return x.reshape(n, ns)


class FtrIntegrator(OutputRateIntegrator):
    """Exact output-rate stepping of ``n_axes`` open-loop-driven devices with FTR sense.

    Parameters as :class:`~gyro_sim.emulator.output_rate.OutputRateIntegrator`, plus ``gains`` (one
    :class:`~gyro_sim.emulator.force_rebalance.FtrGains` per axis), ``kappa`` (feedthrough, m/N, per
    axis) and ``tone`` (``(w_v, b_v (a, 2))`` of a vibration tone, or None). The period's inputs
    ``u`` are ``(F~, f_c)`` and, with the tone, its phasor ``(Re V, Im V)``; ``run``'s ``extra (n, a,
    2 [+ 2])`` (the environment's constant forces, then the tone) adds to ``f_c`` and fills the tone.
    """

    def __init__(self, models, w_drive_rad_s, f0_n, h_s, D, R, demod, phi_ref_rad, force_sigma_n, pick_sigma_m,
                 rho_rad_s: float, gains, kappa=None, rng=None, tone=None):
        K = demod.K
        self.lay = ftr_layout(K, demod._n_iir, tone is not None)
        self.lay["rows_split"] = np.r_[self.lay["state_rows_real"], self.lay["head_re"], self.lay["head_im"]]
        self.n_u = 4 + (2 if tone is not None else 0)  # (F~, f_c[, V])
        kappa = np.zeros(len(models)) if kappa is None else np.asarray(kappa, dtype=float)
        shared = {}

        def factory(i, m):
            key = (repr(m.mass_kg.tolist()), repr(m.stiffness_electrostatic_n_m.tolist()),
                   repr(m.damping_n_s_m.tolist()), float(getattr(m, "stiffness_coupling_n_m", 0.0)),
                   float(w_drive_rad_s[i]), float(phi_ref_rad[i]), tuple(force_sigma_n[i]), float(pick_sigma_m[i]),
                   gains[i], float(kappa[i]))
            if key not in shared:
                tn = None if tone is None else (tone[0], tone[1][i])

                def fn(omegas, i=i, m=m, tn=tn):
                    return ftr_period_maps(m, omegas, float(w_drive_rad_s[i]), h_s, D, R, demod._h_blocks,
                                           demod._Gam_T, demod._out_u, float(phi_ref_rad[i]), force_sigma_n[i],
                                           float(pick_sigma_m[i]), gains[i], feedthrough_m_per_n=float(kappa[i]),
                                           tone=tn)
                mp = AxisMaps(fn, rho_rad_s)
                mp.n_det = self.lay["n_det"]
                shared[key] = mp
            return shared[key]

        super().__init__(models, w_drive_rad_s, f0_n, h_s, D, R, demod, phi_ref_rad, force_sigma_n, pick_sigma_m,
                         rho_rad_s, rng=rng, maps_factory=factory)

    def reset(self):
        super().reset()
        self.xi = np.zeros((self.n_axes, self.lay["n_state"]))
        self.s = self.xi[:, :4]
        self._one_ftr = {}  # per axis: (rate, factor, noise factor) of the one-period step

    def _split(self, M: np.ndarray) -> np.ndarray:
        """Real-form map rows ``M (m, rows_r, n_det)`` as one stacked right factor ``(m, ns + n_u, ns + 2 m1)``:
        columns ``xi^+`` then ``u = (F~, f_c[, V])``; rows ``xi'`` (``ns``), then the head's real and imaginary
        parts (``m1`` each), so that ``[xi^+, u] @ F`` is one product per period."""
        lay = self.lay
        rows, cols = lay["rows_split"], lay.get("split_cols")
        if cols is None:
            cols = lay["split_cols"] = np.r_[lay["state_cols"], 4:4 + self.n_u]
        return np.ascontiguousarray(np.swapaxes(M[:, rows][:, :, cols], 1, 2))

    def _factor(self, i: int, o: np.ndarray, held: bool) -> np.ndarray:
        """The stacked factor of :meth:`_split` at a held rate ``(1, ...)`` or per period ``(n, ...)``."""
        mp, nd = self.maps[i], self.lay["n_det"]
        if held:
            key = ("ftr_held", id(mp), float(o[0]))  # like axes share their map object: one factor
            got = self._mat_cache.get(key)
            if got is None or got[0] is not mp:
                if len(self._mat_cache) > 64:
                    self._mat_cache.clear()
                got = self._mat_cache[key] = (mp, self._split(real_form(mp.at(float(o[0]))[:, :nd])[None]))
            return got[1]
        pw, outside = mp.powers(o)
        nt = pw.shape[1]
        key = ("ftr_series", i, nt)
        coef = self._mat_cache.get(key)
        if coef is None:
            coef = self._mat_cache[key] = self._split(real_form(mp.series.coef[:nt, :, :nd]))
        F = (pw @ coef.reshape(nt, -1)).reshape((len(o),) + coef.shape[1:])
        for k in np.nonzero(outside)[0]:
            F[k] = self._split(real_form(mp.exact(float(o[k]))[:, :nd])[None])[0]
        return F

    def run(self, omega: np.ndarray, extra=None):
        """Advance ``n`` periods at held rates ``omega (n, a)``; returns ``(bb (n, a), s_end (n, a, 4),
        theta_end (n, a))`` as :meth:`OutputRateIntegrator.run` (``bb``: the LPF output of the force
        channel ``r``, N)."""
        omega = np.asarray(omega, dtype=float)
        n, a = omega.shape
        if self._ser_max < 0:  # a rebuilt point's exact maps, then its series (one_period, "Rebuilt operating points")
            got = self._split_at_switch(omega, extra, self.run)
            if got is not None:
                return got
        if n == 1 and extra is None and self.n_u == 4:
            return self._one(omega[0])
        theta, phase = self.carrier_phases(n)  # the open loop's phase rule: the one-period calls' bits
        rot = np.exp(1j * theta[:, :-1])  # (a, n)
        eta = self.rng.standard_normal((n, a, self._r_noise)) if self.noisy else None
        m1 = self.n_iir + 1
        v = np.empty((a, m1, n), dtype=complex)
        s_end = np.empty((n, a, 4))
        for i in range(a):
            xi_next, head = self._axis_ftr(i, omega[:, i], rot[i], eta, None if extra is None else extra[:, i])
            v[i] = (head * rot[i].conj()[:, None]).T
            s_end[:, i] = xi_next[:, :4]
        bb = self._lowpass(v) if n > self.SHORT_BATCH else self._lowpass_short(v)
        self.set_phase(phase)
        self.omega_prev = omega[-1].copy()
        self.s = self.xi[:, :4]  # a view: a rebuild's re-reference of s moves xi
        return bb, s_end, theta[:, 1:].T

    #: up to this many periods the LPF runs as its recurrence (a loop's update window, an epoch of the
    #: environment), beyond as the parallel sections of :meth:`OutputRateIntegrator._lowpass`
    SHORT_BATCH = 32

    def _lowpass_short(self, v: np.ndarray) -> np.ndarray:
        """The LPF recurrence ``out_k = x_k c + v_k[n]``, ``x_{k+1} = x_k A^R + v_k[:n]`` period by period
        (the equations of :meth:`OutputRateIntegrator._lowpass`); ``v (a, n_iir + 1, n)``, returns ``(n, a)``."""
        nn, n = self.n_iir, v.shape[2]
        AR, c = self.demod._AR_T, self.demod._out_x
        x = self.x
        bb = np.empty((n, v.shape[0]), dtype=complex)
        for k in range(n):
            bb[k] = x @ c + v[:, nn, k]
            x = x @ AR + v[:, :nn, k]
        self.x = x
        return bb

    def _kicked(self, i: int, xi: np.ndarray, dw: float) -> np.ndarray:
        """``xi^+``: the Euler impulse ``dOmega (E s + e_0)`` of a rate step on the mechanical part."""
        if not dw:
            return xi
        out = xi.copy()
        e, q = self._euler[i], xi[0:2] + self._xs[i]
        out[2] += dw * (e[0, 0] * q[0] + e[0, 1] * q[1])
        out[3] += dw * (e[1, 0] * q[0] + e[1, 1] * q[1])
        return out

    def _one(self, om: np.ndarray):
        """One period for every axis (the node's tick): one product per axis with the factor at its rate
        (summed from the series at a new rate, no decomposition; kept while the rate is held)."""
        a, ns, m1 = self.n_axes, self.lay["n_state"], self.n_iir + 1
        c, sn = np.cos(self.theta), np.sin(self.theta)
        eta = self.rng.standard_normal((1, a, self._r_noise)) if self.noisy else None
        r = np.empty((a, m1), dtype=complex)
        cache = self._one_ftr
        for i in range(a):
            o = float(om[i])
            got = cache.get(i)
            if got is None or got[0] != o:
                got = cache[i] = (o,) + self._one_factors(i, o, eta is not None)
            _, F, L = got
            x = np.empty(ns + self.n_u)
            x[:ns] = self._kicked(i, self.xi[i], o - float(self.omega_prev[i]))
            x[ns] = self.f0[i] * c[i]
            x[ns + 1] = self.f0[i] * sn[i]
            x[ns + 2:] = o * o * self._cfxs[i]
            y = x @ F
            if L is not None:
                y += eta[0, i] @ L
            self.xi[i] = y[:ns]
            r[i] = (y[ns:ns + m1] + 1j * y[ns + m1:]) * (c[i] - 1j * sn[i])
        z = self._one_z
        nn = self.n_iir
        z[:, :nn] = self.x
        z[:, nn:] = r
        xo = z @ self._one_Q
        self.x = xo[:, :nn]
        self.next_phase(self._one_step)  # the batch's phase of the next period, bit for bit
        self.omega_prev = om.copy()
        self.s = self.xi[:, :4]  # a view: a rebuild's re-reference of s moves xi
        return xo[None, :, nn], self.s[None].copy(), self.theta[None, :].copy()

    def _one_factors(self, i: int, om: float, noisy: bool):
        """The factor of :meth:`_split` ``(ns + n_u, ns + 2 m1)`` and the noise factor ``(r, ns + 2 m1)`` (or
        None) at one rate: Taylor sums within the series (terms from the table of the open-loop one-period
        step, for the map's tolerance; the noise factor's series decays alike), the exact ones beyond."""
        mp = self.maps[i]
        rows = self.lay["rows_split"]
        if abs(om) > mp.series.max_rate_rad_s:
            F = self._factor(i, np.array([om]), True)[0]
            L = self._padded_factor(i, om)[rows].T.copy() if noisy else None
            return F, L
        nt = self._n_terms_fast(abs(om))
        pw = om ** self._ar[:nt]
        C = self._series_blocks(i, nt)[3]
        F = (pw @ C.reshape(nt, -1)).reshape(C.shape[1:])
        L = None
        if noisy:
            key = ("ftr_noise_series", i)
            Ls = self._mat_cache.get(key)
            if Ls is None:
                Lc = mp.noise_coef
                r = self._r_noise
                if Lc.shape[2] < r:
                    Lc = np.concatenate([np.zeros(Lc.shape[:2] + (r - Lc.shape[2],)), Lc], axis=2)
                Ls = self._mat_cache[key] = np.ascontiguousarray(np.swapaxes(Lc[:, rows], 1, 2))
            ntn = min(nt, Ls.shape[0])
            L = (pw[:ntn] @ Ls[:ntn].reshape(ntn, -1)).reshape(Ls.shape[1:])
        return F, L

    def _series_blocks(self, i: int, nt: int):
        """The first ``nt`` Taylor terms of :meth:`_split` as GEMM right factors (cached): ``Phi_n`` in
        column form ``(nt, ns ns)``, the state rows of ``u`` ``(n_u, nt ns)``, the head ``(ns + n_u, nt 2 m1)``."""
        key = ("ftr_blocks", i, nt)
        got = self._mat_cache.get(key)
        if got is None:
            ns, nd = self.lay["n_state"], self.lay["n_det"]
            C = self._split(real_form(self.maps[i].series.coef[:nt, :, :nd]))  # (nt, ns + n_u, ns + 2 m1)
            phi = np.swapaxes(C[:, :ns, :ns], 1, 2).reshape(nt, -1)
            got = self._mat_cache[key] = (np.ascontiguousarray(phi),
                                          np.ascontiguousarray(np.moveaxis(C[:, ns:, :ns], 0, 1).reshape(self.n_u, -1)),
                                          np.ascontiguousarray(np.moveaxis(C[:, :, ns:], 0, 1).reshape(ns + self.n_u,
                                                                                                       -1)),
                                          C)
        return got

    def _axis_ftr(self, i: int, o: np.ndarray, rot: np.ndarray, eta, extra=None):
        """Axis ``i`` over the batch: the states ``xi_{k+1} (n, n_s)`` and the heads ``(n, n_iir + 1)``.

        A held rate: one factor for the batch. Changing rates: every period's ``Phi_k``, right-hand side
        and head summed from the series by GEMMs on the rows ``Omega_k^n x_k`` (periods beyond the series
        from their exact maps)."""
        ns, m1 = self.lay["n_state"], self.n_iir + 1
        n = len(o)
        held = bool(np.all(o == o[0]))
        u = np.zeros((n, self.n_u))  # F~ (re, im), f_c[, the tone's phasor]
        u[:, 0] = self.f0[i] * rot.real
        u[:, 1] = self.f0[i] * rot.imag
        u[:, 2:4] = (o**2)[:, None] * self._cfxs[i][None]
        if extra is not None:  # the environment's constant forces, then the tone
            u[:, 2:4] += extra[:, :2]
            u[:, 4:] = extra[:, 2:2 + self.n_u - 4]
        dW = np.diff(np.concatenate([[self.omega_prev[i]], o]))
        eul, xs = self._euler[i], self._xs[i]
        x0 = self.xi[i]
        if held:
            F = self._factor(i, o, True)[0]
            rhs = u @ F[ns:, :ns]
            x0 = self._kicked(i, x0, float(dW[0]))  # only the first period can carry a rate step
            phi = F[:ns, :ns].T
        else:
            pw, outside = self.maps[i].powers(o)
            nt = pw.shape[1]
            Pc, Bc, Hc, _ = self._series_blocks(i, nt)
            phi = (pw @ Pc).reshape(n, ns, ns)
            rhs = np.einsum("kn,kns->ks", pw, (u @ Bc).reshape(n, nt, ns))
            Fx = {int(k): self._split(real_form(self.maps[i].exact(float(o[k]))[:, :self.lay["n_det"]])[None])[0]
                  for k in np.nonzero(outside)[0]}
            for k, Fk in Fx.items():
                phi[k] = Fk[:ns, :ns].T
                rhs[k] = u[k] @ Fk[ns:, :ns]
            if np.any(dW):  # Phi_k (I + dW E), Phi_k e_0 dW: columns q', p' of Phi through the Euler matrix
                p2, p3 = phi[:, :, 2] * dW[:, None], phi[:, :, 3] * dW[:, None]
                phi[:, :, 0] += p2 * eul[0, 0] + p3 * eul[1, 0]
                phi[:, :, 1] += p2 * eul[0, 1] + p3 * eul[1, 1]
                e0 = eul @ xs
                rhs += p2 * e0[0] + p3 * e0[1]
        noise = None
        if eta is not None:
            noise = self.maps[i].noise_rows(o, eta[:, i]) if not held else \
                eta[:, i] @ self._padded_factor(i, float(o[0])).T
            noise = noise[:, self.lay["rows_split"]]
            rhs += noise[:, :ns]
        xs_all = block_solve(phi, rhs, x0)
        cols = np.empty((n, ns + self.n_u))  # xi_k^+, then u
        cols[0, :ns] = x0
        cols[1:, :ns] = xs_all[:-1]
        if not held:
            if dW[0]:
                cols[0, :ns] = self._kicked(i, x0, float(dW[0]))
            k = np.nonzero(dW[1:])[0] + 1
            cols[k, 2:4] += dW[k, None] * ((cols[k, 0:2] + xs[None]) @ eul.T)
        cols[:, ns:] = u
        if held:
            hh = cols @ F[:, ns:]
        else:
            hh = np.einsum("kn,knr->kr", pw, (cols @ Hc).reshape(n, pw.shape[1], -1))  # sum_n Omega^n (x C_n)
            for k, Fk in Fx.items():
                hh[k] = cols[k] @ Fk[:, ns:]
        if noise is not None:
            hh += noise[:, ns:]
        self.xi[i] = xs_all[-1]
        return xs_all, hh[:, :m1] + 1j * hh[:, m1:]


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
    # balanced (states in m, m/s, N, m s): scale each by its per-period noise, then the 22 x 22 Kronecker solve
    d = np.sqrt((G**2).sum(axis=1))
    d = np.where(d > 0, d, d.max() if d.max() > 0 else 1.0)
    Sb = solve_discrete_lyapunov(F * d[None, :] / d[:, None], (G / d[:, None]) @ (G / d[:, None]).T, method="direct")
    S = Sb * np.outer(d, d)
    c = demod._out_x
    y_re = np.zeros(ns + 2 * n)
    y_im = np.zeros(ns + 2 * n)
    y_re[:ns], y_im[:ns] = Mfull[hr[n]][sc], Mfull[hi[n]][sc]
    y_re[ns:ns + n], y_im[ns + n:] = c, c
    l_re, l_im = Lf[hr[n]], Lf[hi[n]]
    e2 = y_re @ S @ y_re + l_re @ l_re + y_im @ S @ y_im + l_im @ l_im
    return float(scale**2 * e2 / 2)
