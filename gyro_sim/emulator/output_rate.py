r"""Output-rate integrator: the whole linear chain advanced once per output period, exactly.

:mod:`gyro_sim.emulator.period_map` gives, for a held rate ``Omega_k``, the
exact linear map of one output period from its inputs ``u_k = (s_k^+, Re F~_k,
Im F~_k, f_c)`` and noise ``xi_k`` to the next mechanical state ``s_{k+1}``
and to the LPF *head* and *tail* inputs (``e^{-i theta_k}`` factored out).
This module strings the periods together:

1. **Rate steps.** A held-rate step ``dOmega_k = Omega_k - Omega_{k-1}`` at the
   boundary is the Euler impulse (:mod:`gyro_sim.emulator.discretization`):
   ``s_k^+ = s_k + dOmega_k (E s_k + e_0)``, ``E = [[0, 0], [-M^-1 N, 0]]``,
   ``e_0 = (0, -M^-1 N x_s)``.
2. **Mechanics**, a linear time-varying recursion
   ``s_{k+1} = Phi_k (I + dOmega_k E) s_k + Phi_k e_0 dOmega_k + Psi_k F~_k + P_k f_c + nu_k``.
   Over a batch of ``n`` periods this is one block-bidiagonal lower-triangular
   system with identity diagonal, solved in one LAPACK call (``dtbtrs``, band
   width 7): forward substitution, i.e. exactly the recursion, in C.
3. **Readout.** ``head_k, tail_k = e^{-i theta_k} (H(Omega_k) u_k + nu'_k)``; the
   LPF input of period ``k`` is ``head_k + tail_{k-1}`` and the LPF itself is
   LTI, run in its eigenbasis as first-order ``lfilter`` recursions.

``M(Omega_k)`` comes from the Taylor series of :class:`~gyro_sim.emulator.period_map.RateSeries`
(truncated below ``1e-16`` of the leading term for the batch's largest ``|Omega|``),
applied as ``sum_n Omega_k^n (M_n u_k)``; a batch with a single rate per axis
sums the series once. Periods with ``|Omega| > rho / 2`` use exact maps at their
own rate (cached).

Noise
-----
The noise phasors of a period (drive and sense force, pickoff; ``6 R`` unit
normals ``xi``) enter linearly: ``w_k = G(Omega_k) xi_k`` with ``G`` the noise
columns of the period map (real form: ``s`` (4), head and tail (re, im)).
``w_k`` is Gaussian with covariance ``Sigma = G G^T``; it is sampled as
``w_k = L eta_k`` with ``Sigma = L L^T`` from the eigen-decomposition of the
correlation matrix. For the default device 16 of its 24 eigenvalues lie above
``5e-6`` of the largest and the next is ``1e-10``: the directions below
``1e-9`` are dropped, so every covariance entry is reproduced to ``1e-9``
of ``sigma_i sigma_j`` (the rank is fixed per device, the most over the rates
the series serves). Every period draws that many normals per axis in
period-major order, so one seed gives the same samples
however a run is split into calls (the node's one-period ticks and a batch
``simulate`` agree). The circular noise phasors
keep their distribution under the ``e^{i theta_k}`` rotation, so ``Sigma`` does
not depend on the carrier phase: this is exact in distribution, and the
published samples are the same Gaussian process as the carrier-resolved path's.
``Sigma`` is taken at each period's own rate (one eigen-decomposition per distinct
rate, cached) whenever a batch holds at most :attr:`OutputRateIntegrator.MAX_NOISE_RATES`
distinct rates on an axis: held and stepped rates, and every one-period call (the
node). A rate that changes every period in a long batch takes ``Sigma`` at the
batch's mean rate instead. ``Sigma`` depends on ``Omega`` at first order only
through correlations (``|d Sigma_ij| / (sigma_i sigma_j) = 1.3e-4`` per rad/s
for the default device); a rate that varies within the batch by ``dOmega``
therefore mis-states those correlations by ``1.3e-4 dOmega`` at most, and the
rate variance (a diagonal term) only at second order. This is the only
departure from exactness; in that case the realisation also depends on where
a run is split into calls (its distribution does not).
"""
from __future__ import annotations

import numpy as np
from scipy import signal
from scipy.linalg import lapack

from gyro_sim.emulator.period_map import N_FIXED, RateSeries, period_maps

__all__ = ["OutputRateIntegrator"]



def _ltv_solve(phi: np.ndarray, rhs: np.ndarray, s0: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """Solve ``s_{k+1} = phi_k s_k + rhs_k`` for independent segments stacked along ``k``, in one band solve.

    ``phi (N, 4, 4)``, ``rhs (N, 4)``; segment ``g`` starts at row ``starts[g]`` from the state
    ``s0[g]``. Returns ``s_{k+1}`` for every row ``(N, 4)``.
    """
    n = phi.shape[0]
    b = rhs.copy()
    b[starts] += np.einsum("gij,gj->gi", phi[starts], s0)
    ab = np.zeros((8, n, 4))  # band storage, column 4 k + c -> [k, c]
    ab[0] = 1.0
    if n > 1:
        sub = phi[1:]
        cut = starts[starts > 0] - 1  # no coupling across segments
        for r in range(4):
            for c in range(4):
                ab[4 + r - c, :n - 1, c] = -sub[:, r, c]
        if len(cut):
            for r in range(4):
                for c in range(4):
                    ab[4 + r - c, cut, c] = 0.0
    ab = ab.reshape(8, 4 * n)
    x, info = lapack.dtbtrs(ab, b.reshape(-1, 1), uplo="L", diag="U")
    if info != 0:  # pragma: no cover - unit diagonal: never singular
        raise RuntimeError(f"dtbtrs failed (info={info})")
    return x.reshape(n, 4)


def _rows(axes, n: int, n_axes: int):
    """Rows of ``axes`` in the axis-major stacking: a slice (a view, no copy) when they are contiguous."""
    if list(axes) == list(range(axes[0], axes[-1] + 1)):
        return slice(axes[0] * n, (axes[-1] + 1) * n)
    return np.concatenate([np.arange(i * n, (i + 1) * n) for i in axes])


class _AxisMaps:
    """Period maps of one device (Taylor series + exact fallback) and its noise factors."""

    def __init__(self, fn, rho_rad_s: float):
        self.fn = fn
        self.series = RateSeries(fn, rho_rad_s)
        self._exact: dict[float, np.ndarray] = {}
        self._noise: dict[float, np.ndarray] = {}
        self._gemm: dict = {}
        c = self.series.coef
        self.n_rows = c.shape[1]
        self._phi = np.ascontiguousarray(c[:, 0:4, 0:4].real.reshape(c.shape[0], 16))
        self._det_re = np.ascontiguousarray(np.transpose(c.real, (2, 0, 1)))  # (cols, n_points, rows)
        self._det_im = np.ascontiguousarray(np.transpose(c.imag, (2, 0, 1)))

    def exact(self, om: float) -> np.ndarray:
        m = self._exact.get(om)
        if m is None:
            if len(self._exact) > 256:
                self._exact.clear()
            m = self._exact[om] = self.fn(np.array([om]))[0]
        return m

    def at(self, om: float) -> np.ndarray:
        """Full map (rows, cols) at one rate."""
        if abs(om) > self.series.max_rate_rad_s:
            return self.exact(om)
        nt = self.series.n_terms(abs(om))
        return np.tensordot(om ** np.arange(nt), self.series.coef[:nt], axes=1)

    def _noise_eig(self, om: float):
        G = self.at(om)[:, N_FIXED:]
        G = np.concatenate([G[:4].real, G[4:].real, G[4:].imag])  # (24, 6R)
        S = G @ G.T
        d = np.sqrt(np.maximum(np.diag(S), 0.0))
        d_safe = np.where(d > 0, d, 1.0)
        lam, V = np.linalg.eigh(S / np.outer(d_safe, d_safe))  # ascending
        return d, lam, V

    #: eigen-directions of the noise correlation matrix below this fraction of the largest are dropped
    NOISE_REL_FLOOR = 1e-9

    @property
    def noise_rank(self) -> int:
        """Directions above :attr:`NOISE_REL_FLOOR`, the most over the series' rates (fixed per device)."""
        if getattr(self, "_noise_rank", None) is None:
            r = 1
            for om in (0.0, 0.5 * self.series.max_rate_rad_s, self.series.max_rate_rad_s):
                _, lam, _ = self._noise_eig(om)
                r = max(r, int(np.count_nonzero(lam > self.NOISE_REL_FLOOR * lam.max())))
            self._noise_rank = r
        return self._noise_rank

    def noise_factor(self, om: float) -> np.ndarray:
        """``L (24, noise_rank)`` with ``L L^T`` the covariance of the period's noise (real form).

        The leading eigen-directions of the correlation matrix; the dropped ones carry less than
        ``NOISE_REL_FLOOR`` of it, so every covariance entry is reproduced to that fraction of
        ``sigma_i sigma_j`` (tested over the series' range).
        """
        L = self._noise.get(om)
        if L is None:
            if len(self._noise) > 64:
                self._noise.clear()
            d, lam, V = self._noise_eig(om)
            r = self.noise_rank
            L = self._noise[om] = d[:, None] * (V[:, -r:] * np.sqrt(np.maximum(lam[-r:], 0.0)))
        return L

    def powers(self, om: np.ndarray):
        """Rate powers ``(N, nt)`` for the series (0 where the exact map is used) and the out-of-series mask."""
        outside = np.abs(om) > self.series.max_rate_rad_s
        inside = np.where(outside, 0.0, om)
        nt = self.series.n_terms(float(np.abs(inside).max()) if len(om) else 0.0)
        pw = np.empty((len(om), nt))
        pw[:, 0] = 1.0
        for i in range(1, nt):
            pw[:, i] = pw[:, i - 1] * inside
        return pw, outside

    def phi(self, om: np.ndarray, pw, outside) -> np.ndarray:
        """``Phi_k (N, 4, 4)``: the period's mechanical transition at each rate."""
        n, nt = pw.shape
        ph = (pw @ self._phi[:nt]).reshape(n, 4, 4)
        for k in np.nonzero(outside)[0]:
            ph[k] = self.exact(float(om[k]))[:4, :4].real
        return ph

    def apply(self, om: np.ndarray, pw, outside, u: np.ndarray, cols: slice, rows: slice) -> np.ndarray:
        """``M(Omega_k)[rows, cols] u_k`` for every period (complex ``(N, n_rows)``).

        One GEMM: ``sum_n Omega_k^n M_n u_k = [Omega_k^n u_k]_{(n, c)} . [M_n]_{(n, c), r}``.
        """
        n, nt = pw.shape
        c0, c1, _ = cols.indices(self._det_re.shape[0])
        key = (c0, c1, rows.start, rows.stop, nt)
        mats = self._gemm.get(key)
        if mats is None:
            # (nt, cols, rows) stacked to (nt * cols, rows), real and imaginary parts side by side
            blk = self.series.coef[:nt, rows, c0:c1]  # (nt, rows, cols)
            blk = np.swapaxes(blk, 1, 2).reshape(nt * (c1 - c0), -1)
            mats = self._gemm[key] = np.ascontiguousarray(np.concatenate([blk.real, blk.imag], axis=1))
        x = (pw[:, :, None] * u[:, None, :]).reshape(n, -1)
        yy = x @ mats
        h = yy.shape[1] // 2
        y = yy[:, :h] + 1j * yy[:, h:]
        for k in np.nonzero(outside)[0]:
            y[k] = self.exact(float(om[k]))[rows, cols] @ u[k]
        return y


class PeriodState:
    """The state both output-rate integrators carry between periods, per axis.

    ``s`` mechanical state (4), ``x`` LPF state (``n_iir``, complex), ``tail`` the FIR part that
    reaches into the next period (``n_iir + 1``, complex), ``theta`` carrier phase (rad),
    ``omega_prev`` the last held rate (rad/s, for the Euler kick of the next step).
    """

    def reset_period_state(self) -> None:
        a, n = self.n_axes, self.n_iir
        self.s = np.zeros((a, 4))
        self.x = np.zeros((a, n), dtype=complex)
        self.tail = np.zeros((a, n + 1), dtype=complex)
        self.theta = np.zeros(a)
        self.omega_prev = np.zeros(a)

    def clone_noise_free(self):
        """Same device and maps, fresh state, no noise (start-up calibration)."""
        new = type(self).__new__(type(self))
        new.__dict__.update(self.__dict__)
        new.rng, new.noisy = None, False
        new.reset()
        return new


class OutputRateIntegrator(PeriodState):
    """Exact output-rate stepping of ``n_axes`` open-loop devices (see module docstring).

    Parameters
    ----------
    models : sequence of GyroModel
        One per axis.
    w_drive_rad_s : ndarray (a,)
        Drive frequency per axis (rad/s), fixed (open loop).
    f0_n : ndarray (a,)
        Drive force amplitude per axis (N).
    h_s, D, R
        Internal step (s), samples per mid-rate interval, intervals per output period.
    demod : Demodulator
        Its FIR blocks and LPF state-space matrices are used (not its state).
    phi_ref_rad : ndarray (a,)
        Rate-channel reference phase per axis (rad).
    force_sigma_n : ndarray (a, 2)
        Std of each quadrature of the drive/sense force-noise phasor per interval (N).
    pick_sigma_m : ndarray (a,)
        Std of each quadrature of the pickoff-noise phasor per interval (m).
    rho_rad_s : float
        Taylor contour radius (rad/s); the series serves ``|Omega| <= rho / 2``.
    rng : numpy.random.Generator or None
        Noise stream; ``None`` or zero sigmas: noise-free.
    """

    def __init__(self, models, w_drive_rad_s, f0_n, h_s, D, R, demod, phi_ref_rad, force_sigma_n, pick_sigma_m,
                 rho_rad_s: float, rng=None, _maps=None):
        self.models = list(models)
        self.n_axes = len(self.models)
        self.w = np.asarray(w_drive_rad_s, dtype=float).copy()
        self.f0 = np.asarray(f0_n, dtype=float).copy()
        self.T_s = h_s * D * R
        self.demod = demod
        self.n_iir = demod._n_iir
        self.force_sigma = np.asarray(force_sigma_n, dtype=float)
        self.pick_sigma = np.asarray(pick_sigma_m, dtype=float)
        self.rng = rng
        self.noisy = rng is not None and bool(np.any(self.force_sigma) or np.any(self.pick_sigma))
        self._euler = np.array([-(1.0 / m.mass_kg)[:, None] * m.euler_kg for m in self.models])  # (a, 2, 2)
        self._xs = np.array([m.static_offset_m for m in self.models])
        self._cfxs = np.array([m.centrifugal_kg * m.static_offset_m for m in self.models])
        if _maps is None:
            _maps, shared = [], {}
            for i, m in enumerate(self.models):
                key = (repr(m.mass_kg.tolist()), repr(m.stiffness_electrostatic_n_m.tolist()),
                       repr(m.damping_n_s_m.tolist()), float(self.w[i]), float(phi_ref_rad[i]),
                       tuple(self.force_sigma[i]), float(self.pick_sigma[i]))
                if key not in shared:
                    fn = _map_fn(m, float(self.w[i]), h_s, D, R, demod, float(phi_ref_rad[i]),
                                 self.force_sigma[i], float(self.pick_sigma[i]))
                    shared[key] = _AxisMaps(fn, rho_rad_s)
                _maps.append(shared[key])
        self.maps = _maps
        self.reset()

    def reset(self):
        self._one_key = None
        self._eigcache = {}
        self._out_x = self.demod._out_x.astype(complex)
        self.reset_period_state()

    def run(self, omega: np.ndarray):
        """Advance ``n`` periods at held rates ``omega (n, a)``.

        Returns
        -------
        bb : ndarray (n, a) complex
            LPF output at each period end (m; ``SF Re`` is the rate channel, ``-SF Im`` quadrature).
        s_end : ndarray (n, a, 4)
            Mechanical state at each period end.
        theta_end : ndarray (n, a)
            Carrier phase at each period end (rad).
        """
        n, a = omega.shape
        if n == 1 and self._xi_source is None:
            return self._step_one(omega[0])
        step = self.w * self.T_s
        k = np.arange(n + 1, dtype=float)[:, None]
        theta = np.mod(self.theta[None, :] + step[None, :] * k, 2 * np.pi)  # (n + 1, a)
        # axis-major rows: row i n + k is period k of axis i
        om = np.ascontiguousarray(omega.T).reshape(-1)
        dW = np.diff(np.concatenate([self.omega_prev[:, None], omega.T], axis=1), axis=1).reshape(-1)
        th = np.ascontiguousarray(theta[:-1].T).reshape(-1)
        rot = np.exp(1j * th)
        F = np.repeat(self.f0, n) * rot
        ax = np.repeat(np.arange(a), n)
        N = n * a
        u = np.zeros((N, 4))
        u[:, 0] = F.real
        u[:, 1] = F.imag
        u[:, 2:4] = (om**2)[:, None] * self._cfxs[ax]
        phi = np.empty((N, 4, 4))
        y_forced = np.empty((N, self.maps[0].n_rows), dtype=complex)
        groups = self._groups()
        cache = []
        for mp, axes in groups:
            sel = _rows(axes, n, self.n_axes)
            o = om[sel]
            if np.all(o == o[0]):  # held rate: the series summed once
                M = mp.at(float(o[0]))
                phi[sel] = M[:4, :4].real
                y_forced[sel] = u[sel] @ M[:, 4:N_FIXED].T
                cache.append((mp, sel, None, M))
            else:
                pw, outside = mp.powers(o)
                phi[sel] = mp.phi(o, pw, outside)
                y_forced[sel] = mp.apply(o, pw, outside, u[sel], slice(4, N_FIXED), slice(None))
                cache.append((mp, sel, (pw, outside), None))
        nu_s, nu_r = self._noise(om, n, groups)
        # Euler kicks: s_k^+ = (I + dW E) s_k + dW e0, E = [[0, 0], [eul, 0]], e0 = (0, eul x_s)
        rhs = y_forced[:, :4].real + nu_s
        starts = np.arange(a) * n
        if all(M is not None for _, _, _, M in cache) and not np.any(dW.reshape(a, n)[:, 1:]):
            s_next, s_prev = self._solve_held(phi, rhs, dW, starts, n)
        else:
            s_next, s_prev = self._solve_varying(phi, rhs, dW, starts, n)
        # readout: forced part + free part from s_k^+, then the carrier phase factor
        r = y_forced[:, 4:] + nu_r
        for mp, sel, pwo, M in cache:
            if M is not None:
                r[sel] += s_prev[sel] @ M[4:, 0:4].T
            else:
                r[sel] += mp.apply(om[sel], pwo[0], pwo[1], s_prev[sel], slice(0, 4), slice(4, None))
        r *= np.conj(rot)[:, None]
        m1 = self.n_iir + 1
        head = r[:, :m1].reshape(a, n, m1)
        tail = r[:, m1:].reshape(a, n, m1)
        v = head.copy()
        v[:, 0] += self.tail
        v[:, 1:] += tail[:, :-1]
        self.tail = tail[:, -1].copy()
        self.s = s_next.reshape(a, n, 4)[:, -1].copy()
        bb = self._lowpass(v)
        self.theta = theta[-1].copy()
        self.omega_prev = omega[-1].copy()
        self._one_key = None  # the one-period cache must see the rate step from here
        return bb, np.swapaxes(s_next.reshape(a, n, 4), 0, 1), theta[1:]

    def _step_one(self, om: np.ndarray):
        """One period for all axes (what the node calls every tick): the same maps, few operations.

        Identical equations to :meth:`run` with ``n = 1`` (tested equal to rounding): the map at the
        held rate is cached as one complex ``(a, rows, 7)`` array acting on ``(s, F, conj F, 1)``,
        and the LPF and the tail as one ``(9, 5)`` map of ``(x, v)``.
        """
        if om.tobytes() != self._one_key:
            self._prepare_one(om)
        s = self.s
        if self._one_kick:
            s = s.copy()
            s[:, 2:4] += self._one_dW[:, None] * np.einsum("aij,aj->ai", self._euler, s[:, :2] + self._xs)
            self._one_kick = False
        rot = np.exp(1j * self.theta)
        u = self._one_u
        u[:, :4] = s
        u[:, 4] = F = self.f0 * rot
        u[:, 5] = F.conjugate()
        y = np.einsum("arc,ac->ar", self._one_M7, u)
        if self.noisy:
            y += np.einsum("arj,aj->ar", self._one_L, self.rng.standard_normal((self.n_axes, self._r_noise)))
        nn = self.n_iir
        z = self._one_z  # (x, v) -> (x', out): one product for the LPF period step and its output
        z[:, :nn] = self.x
        z[:, nn:] = y[:, 4:5 + nn] * rot.conjugate()[:, None] + self.tail
        xo = z @ self._one_Q
        self.x = xo[:, :nn]
        self.tail = y[:, 5 + nn:] * rot.conjugate()[:, None]
        self.s = s_new = y[:, :4].real
        self.theta = np.mod(self.theta + self._one_step, 2 * np.pi)
        return xo[None, :, nn], s_new[None], self.theta[None, :]

    def _prepare_one(self, om: np.ndarray) -> None:
        """Cache the maps of a new held rate (and the Euler kick of the step to it)."""
        a = self.n_axes
        M = np.stack([self.maps[i].at(float(om[i]))[:, :N_FIXED] for i in range(a)])  # (a, rows, 8)
        self._one_Ms = np.ascontiguousarray(M[:, :, :4])
        # real-linear in (Re F, Im F): M4 Re F + M5 Im F = (M4 - i M5)/2 F + (M4 + i M5)/2 conj(F)
        self._one_MF = 0.5 * (M[:, :, 4] - 1j * M[:, :, 5])
        self._one_MFc = 0.5 * (M[:, :, 4] + 1j * M[:, :, 5])
        fc = (om**2)[:, None] * self._cfxs
        self._one_c = np.einsum("arc,ac->ar", M[:, :, 6:8], fc)
        self._one_M7 = np.concatenate([self._one_Ms, self._one_MF[:, :, None], self._one_MFc[:, :, None],
                                       self._one_c[:, :, None]], axis=2)
        self._one_u = np.zeros((a, 7), dtype=complex)
        self._one_u[:, 6] = 1.0
        nn = self.n_iir
        Q = np.zeros((2 * nn + 1, nn + 1), dtype=complex)  # [x, v] -> [x A^R + v[:n], x c + v[n]]
        Q[:nn, :nn] = self.demod._AR_T
        Q[:nn, nn] = self.demod._out_x
        Q[nn:2 * nn, :nn] = np.eye(nn)
        Q[2 * nn, nn] = 1.0
        self._one_Q = Q
        self._one_z = np.empty((a, 2 * nn + 1), dtype=complex)
        self._one_step = self.w * self.T_s
        if self.noisy:
            L = np.stack([self._padded_factor(i, float(om[i])) for i in range(a)])  # (a, 24, 24)
            nr = self.n_iir + 1
            Lc = np.empty((a, 4 + 2 * nr, L.shape[2]), dtype=complex)
            Lc[:, :4] = L[:, :4]
            Lc[:, 4:] = L[:, 4:4 + 2 * nr] + 1j * L[:, 4 + 2 * nr:]
            self._one_L = Lc
        self._one_dW = om - self.omega_prev
        self._one_kick = bool(np.any(self._one_dW))
        self.omega_prev = om.copy()
        self._one_key = om.tobytes()

    def _kick(self, i: int, s: np.ndarray, dw) -> np.ndarray:
        """``s^+ = s + dW (E s + e0)``: the velocities jump by ``-M^-1 N (x + x_s) dW``."""
        out = np.array(s, dtype=float)
        out[..., 2:4] += np.asarray(dw)[..., None] * ((out[..., 0:2] + self._xs[i]) @ self._euler[i].T)
        return out

    def _solve_varying(self, phi, rhs, dW, starts, n):
        """Mechanics with a different ``Phi_k`` each period: one LAPACK band solve for all axes."""
        a = self.n_axes
        phit = phi
        kicked = np.any(dW != 0)
        if kicked:
            phit = phi.copy()
            for i in range(a):
                sl = slice(i * n, (i + 1) * n)
                eul = self._euler[i]
                phit[sl, :, 0:2] += dW[sl, None, None] * (phi[sl, :, 2:4] @ eul)
                rhs[sl] += dW[sl, None] * (phi[sl, :, 2:4] @ (eul @ self._xs[i]))
        s_next = _ltv_solve(phit, rhs, self.s, starts)
        s_prev = np.empty_like(s_next)
        s_prev[1:] = s_next[:-1]
        s_prev[starts] = self.s
        if kicked:
            for i in range(a):
                sl = slice(i * n, (i + 1) * n)
                s_prev[sl] = self._kick(i, s_prev[sl], dW[sl])
        return s_next, s_prev

    def _solve_held(self, phi, rhs, dW, starts, n):
        """Held rate per axis (a kick at most at the first period): ``s_{k+1} = Phi s_k^+ + rhs_k``
        is LTI, run in the eigenbasis of ``Phi`` as first-order ``lfilter`` recursions."""
        s_next = np.empty_like(rhs)
        s_prev = np.empty_like(rhs)
        for i in range(self.n_axes):
            sl = slice(i * n, (i + 1) * n)
            s0 = self._kick(i, self.s[i], dW[starts[i]])
            P = phi[starts[i]]
            key = P.tobytes()
            eig = self._eigcache.get(key)
            if eig is None:
                mu, V = np.linalg.eig(P)
                eig = self._eigcache[key] = (mu, V, np.linalg.inv(V))
                if len(self._eigcache) > 64:
                    self._eigcache.clear()
            mu, V, W = eig
            z0 = W @ s0
            zin = rhs[sl] @ W.T  # modal inputs (n, 4)
            z = np.empty_like(zin)
            for j in range(4):
                z[:, j], _ = signal.lfilter([1.0], [1.0, -mu[j]], zin[:, j], zi=[mu[j] * z0[j]])
            s_next[sl] = (z @ V.T).real
            s_prev[sl.start] = s0
            s_prev[sl.start + 1:sl.stop] = s_next[sl.start:sl.stop - 1]
        return s_next, s_prev

    @property
    def _r_noise(self) -> int:
        """Normals per axis and period: the largest noise rank over the axes."""
        return max(mp.noise_rank for mp in self.maps)

    def _padded_factor(self, i: int, om: float) -> np.ndarray:
        L = self.maps[i].noise_factor(om)
        r = self._r_noise
        return L if L.shape[1] == r else np.concatenate([np.zeros((L.shape[0], r - L.shape[1])), L], axis=1)

    def _groups(self):
        """Axes that share one device map: ``[(maps, [axes])]``."""
        out = {}
        for i, mp in enumerate(self.maps):
            out.setdefault(id(mp), (mp, []))[1].append(i)
        return list(out.values())

    def _noise(self, om: np.ndarray, n: int, groups):
        """Noise of every period: mechanical ``(N, 4)`` and readout ``(N, 2 (n_iir + 1))`` (before the phase factor)."""
        if self._xi_source is not None:  # given noise phasors (tests): w_k = G(Omega_k) xi_k, exactly
            return self._noise_from_phasors(om, n, groups)
        if not self.noisy:
            return 0.0, 0.0
        N = len(om)
        w = np.empty((N, 24))
        eta = self.rng.standard_normal((n, self.n_axes, self._r_noise))  # period-major: independent of the split
        for i in range(self.n_axes):
            o = om[i * n:(i + 1) * n]
            uniq, inv = np.unique(o, return_inverse=True)
            if len(uniq) <= self.MAX_NOISE_RATES:  # each period at its own rate: exact
                Ls = np.stack([self._padded_factor(i, float(x)) for x in uniq])
                if len(uniq) == 1:
                    w[i * n:(i + 1) * n] = eta[:, i] @ Ls[0].T
                else:
                    w[i * n:(i + 1) * n] = np.einsum("kij,kj->ki", Ls[inv], eta[:, i])
            else:  # a rate that changes every period: the covariance at the batch's mean rate
                w[i * n:(i + 1) * n] = eta[:, i] @ self._padded_factor(i, float(np.mean(o))).T
        nr = 2 * (self.n_iir + 1)
        return w[:, :4], w[:, 4:4 + nr] + 1j * w[:, 4 + nr:4 + 2 * nr]

    #: a batch with at most this many distinct rates on an axis takes each period's noise at its own rate
    MAX_NOISE_RATES = 16

    #: ``callable(n) -> (a, n, 6 R)`` unit normals of the noise phasors in the period frame, or None (sampled)
    _xi_source = None

    def _noise_from_phasors(self, om, n, groups):
        xi = self._xi_source(n)  # (a, n, 6R)
        N = len(om)
        y = np.empty((N, self.maps[0].n_rows), dtype=complex)
        for mp, axes in groups:
            sel = _rows(axes, n, self.n_axes)
            pw, outside = mp.powers(om[sel])
            u = np.concatenate([xi[i] for i in axes])
            y[sel] = mp.apply(om[sel], pw, outside, u, slice(N_FIXED, None), slice(None))
        return y[:, :4].real, y[:, 4:]

    def _lowpass(self, v):
        """LPF over periods, all axes: ``x_{k+1} = x_k A^R + v_k[:n]``, ``out_k = x_k c + v_k[n]`` (modal lfilter).

        ``v (a, n, n_iir + 1)``; returns the outputs ``(n, a)``.
        """
        T, Tinv, mu = self.demod._modal
        nn = self.n_iir
        xi0 = self.x @ T  # (a, nn)
        vin = v[:, :, :nn] @ T  # (a, n, nn)
        xi = np.empty_like(vin)
        for j in range(nn):
            xi[:, :, j], _ = signal.lfilter([1.0], [1.0, -mu[j]], vin[:, :, j], axis=1, zi=(mu[j] * xi0[:, j])[:, None])
        prev = np.concatenate([xi0[:, None, :], xi[:, :-1, :]], axis=1)
        out = prev @ (Tinv @ self.demod._out_x) + v[:, :, nn]
        self.x = xi[:, -1, :] @ Tinv
        return out.T


def _map_fn(model, w, h_s, D, R, demod, phi_ref, force_sigma, pick_sigma):
    def fn(omegas):
        return period_maps(model, omegas, w, h_s, D, R, demod._h_blocks, demod._Gam_T, demod._out_u, phi_ref,
                           force_sigma, pick_sigma)
    return fn
