r"""The exact linear map of one output period of the whole signal chain, and its expansion in the rate.

Within output period ``k`` (length ``T = R D h``) the rate ``Omega`` and the
drive (NCO) frequency ``w`` are held, and every block of the chain is linear:
the mechanics ``s' = A(Omega) s + B f`` (``s = (q, p, q', p')`` from the static
equilibrium), the forces ``f = Re(a_j e^{i theta(t)}) + f_c`` held per
mid-rate interval ``j``, the mixer ``2 p(t) e^{-i(theta(t) + phi_I)}``, the
decimating FIR (``K`` blocks of ``D`` taps ``h_b``) and the Butterworth LPF at
the mid rate (:mod:`gyro_sim.emulator.readout`).

The carrier phase at the period start, ``theta_k``, is factored out. With
``a~_j = a_j e^{i theta_k}`` (drive ``F~ = F_0 e^{i theta_k}`` plus the noise
phasors; circular Gaussian noise keeps its distribution under the rotation) and
``tau = t - t_k``, the force in interval ``j`` is
``Re(a~_j e^{i w tau})``: the phasor is the state ``u = (Re, Im)(a~_j e^{i w tau})``
of a rotation ``u' = w J u``. The augmented state ``X = (s, u_d, u_s, f_c)``
then obeys the LTI system

.. math::

    X' = \mathcal A X,\quad
    \mathcal A = \begin{pmatrix} A(\Omega) & B e_1 e_1^T & B e_2 e_1^T & B \\
                 0 & wJ & 0 & 0 \\ 0 & 0 & wJ & 0 \\ 0 & 0 & 0 & 0\end{pmatrix},

so ``X(tau_j + i h) = e^{\mathcal A h i} X(tau_j^+)`` exactly at every internal
sample, and ``s(tau_{j+1}) = [e^{\mathcal A D h}]_{s,:} X(tau_j^+)`` (``u`` is
reset to the next interval's phasor, ``rot(w tau_j) a~_j``). The mixer output
is ``e^{-i theta_k} * 2 p e^{-i w tau} e^{-i phi_I}``, and the FIR output at
mid-rate point ``m`` takes block ``b = j - m + K - 1`` of interval ``j``:

.. math::

    c_m = e^{-i\phi_I} \sum_j \left[ 2 e^{-i w \tau_j} W_b X(\tau_j^+)
          + S^0_b \tilde n_j + S^2_b e^{-2 i w \tau_j} \bar{\tilde n}_j \right],
    \quad W_b = \sum_i h_b[i] e^{-i w i h} [e^{\mathcal A i h}]_{p,:},

with the pickoff noise phasor ``n~_j`` and ``S^0_b = sum_i h_b[i]``,
``S^2_b = sum_i h_b[i] e^{-2 i w i h}`` (the ``2w`` image of the real pickoff
signal is kept: the FIR attenuates it by ~80 dB, not infinitely). Outputs
``m = 0 .. R-1`` belong to this period (the *head*), ``m = R .. R+K-2`` to
the first ``K-1`` mid-rate points of the next one (the *tail*). The LPF is
advanced per period in exact state-space form, ``x <- x A^R + sum_m c_m Gamma_m``,
output ``x c + sum_m g_m c_m`` (row vectors), so only the projections
``head = (c_{0..R-1} Gamma, c_{0..R-1} g)`` and
``tail = (c_{R..} Gamma_{0..K-2}, c_{R..} g_{0..K-2})`` matter. Every one of
``s_{k+1}``, ``head``, ``tail`` is one linear map of the period's inputs
``(s_k, F~, f_c, xi)`` (``xi``: the unit normals of the noise phasors), with
no approximation: :func:`period_maps` builds them by these closed forms.

Rate dependence
---------------
The maps are entire functions of ``Omega`` (``A(Omega) = A_0 + Omega A_1 +
Omega^2 A_2``, the matrix exponential is entire). Their Taylor coefficients
``M_n`` are taken from ``M`` on a circle ``|Omega| = rho`` in the complex plane
(Cauchy's integral as an FFT over ``N`` points, aliasing error
``~ |M_{n+N}| rho^N``), and a period at rate ``Omega_k`` uses
``M(Omega_k) = sum_{n < n_k} M_n Omega_k^n`` with ``n_k`` chosen from the
coefficients' decay so that the truncation is below ``1e-15`` relative
(:class:`RateSeries`). For ``|Omega| > rho / 2`` the series is not used; such
periods get the exact maps at their own rate.
"""
from __future__ import annotations

import numpy as np
from scipy.linalg import expm

__all__ = ["period_maps", "RateSeries", "N_FIXED"]

#: input columns before the noise: s (4), F~ (re, im), f_c (drive, sense)
N_FIXED = 8


def _state_matrix(model, omegas: np.ndarray) -> np.ndarray:
    """``A(Omega)`` (N, 4, 4), complex ``Omega`` allowed (for the Cauchy integral)."""
    om = np.asarray(omegas)
    N = om.shape[0]
    m = model.mass_kg
    k0 = model.stiffness_bending_n_m + model.stiffness_electrostatic_n_m
    kk = k0[None, :] - (om**2)[:, None] * model.centrifugal_kg[None, :]
    g = 2.0 * model.coriolis_kg * om
    A = np.zeros((N, 4, 4), dtype=complex)
    A[:, 0, 2] = A[:, 1, 3] = 1.0
    A[:, 2, 0] = -kk[:, 0] / m[0]
    A[:, 3, 1] = -kk[:, 1] / m[1]
    A[:, 2, 2] = -model.damping_n_s_m[0] / m[0]
    A[:, 3, 3] = -model.damping_n_s_m[1] / m[1]
    A[:, 2, 3] = -g / m[0]  # CG[0, 1] = +g
    A[:, 3, 2] = g / m[1]  # CG[1, 0] = -g
    return A


def _augmented_generator(model, om: np.ndarray, w) -> np.ndarray:
    """``A_aug (N, 10, 10)`` of ``X = (s, u_d, u_s, f_c)``: the mechanics, two phasor rotations, constants."""
    Aug = np.zeros((len(om), 10, 10), dtype=complex)
    Aug[:, 0:4, 0:4] = _state_matrix(model, om)
    minv = 1.0 / model.mass_kg
    Aug[:, 2, 4] = minv[0]  # drive force = u_d[0]
    Aug[:, 3, 6] = minv[1]  # sense force = u_s[0]
    Aug[:, 2, 8] = minv[0]  # constant forces
    Aug[:, 3, 9] = minv[1]
    wJ = np.array([[0.0, -w], [w, 0.0]])
    Aug[:, 4:6, 4:6] = wJ
    Aug[:, 6:8, 6:8] = wJ
    return Aug


def _rot(phi: float) -> np.ndarray:
    c, s = np.cos(phi), np.sin(phi)
    return np.array([[c, -s], [s, c]])


def period_maps(model, omegas, w_rad_s: float, h_s: float, D: int, R: int, fir_blocks: np.ndarray,
                gam: np.ndarray, g_out: np.ndarray, phi_ref_rad: float, sigma_force_n, sigma_pick_m: float):
    """Exact per-period maps at each rate of ``omegas`` (N,), complex allowed.

    Parameters
    ----------
    model : GyroModel
    omegas : array_like (N,)
        Held rates (rad/s).
    w_rad_s : float
        Drive (NCO) frequency (rad/s).
    h_s, D, R
        Internal step (s), samples per mid-rate interval, intervals per period.
    fir_blocks : ndarray (K, D)
        Decimation FIR taps per interval block (``Demodulator._h_blocks``).
    gam : ndarray (R, n_iir)
        LPF input map of one period (``Demodulator._Gam_T``).
    g_out : ndarray (R,)
        LPF output weights of the period's mid-rate inputs (``Demodulator._out_u``).
    phi_ref_rad : float
        Rate-channel reference phase ``phi_I`` (rad).
    sigma_force_n : array_like (2,)
        Std of each quadrature of the drive and sense force-noise phasors per interval (N).
    sigma_pick_m : float
        Std of each quadrature of the pickoff-noise phasor per interval (m).

    Returns
    -------
    ndarray (N, 4 + 2 (n_iir + 1), N_FIXED + 6 R), complex
        Rows ``s_{k+1}`` (4), ``head`` (n_iir + 1), ``tail`` (n_iir + 1); columns
        ``s_k`` (4), ``Re F~, Im F~``, ``f_c`` (2), then the unit normals
        ``xi``: drive force (re, im) x R, sense force (re, im) x R, pickoff (re, im) x R.
        The head and tail rows still lack the factor ``e^{-i theta_k}``.
    """
    om = np.atleast_1d(np.asarray(omegas))
    N = len(om)
    K = fir_blocks.shape[0]
    n_iir = gam.shape[1]
    w = complex(w_rad_s) if np.iscomplexobj(w_rad_s) else float(w_rad_s)  # complex: Cauchy integral in w
    h = float(h_s)
    n_in = N_FIXED + 6 * R
    Aug = _augmented_generator(model, om, w)
    E_h = expm(Aug * h)
    E_D = expm(Aug * (h * D))
    # rows [e^{A i h}]_{p,:}, i = 0..D-1 (p = sense displacement, state index 1)
    P = np.empty((N, D, 10), dtype=complex)
    row = np.zeros((N, 10), dtype=complex)
    row[:, 1] = 1.0
    for i in range(D):
        P[:, i] = row
        row = np.einsum("nj,njk->nk", row, E_h)
    ph = np.exp(-1j * w * h * np.arange(D))
    W = np.einsum("bi,i,nij->nbj", fir_blocks, ph, P)  # (N, K, 10)
    S0 = fir_blocks.sum(axis=1)  # (K,)
    S2 = fir_blocks @ np.exp(-2j * w * h * np.arange(D))  # (K,)
    rot_ref = 2.0 * np.exp(-1j * phi_ref_rad)
    # input selection
    sig_d, sig_s = (float(x) for x in np.asarray(sigma_force_n, dtype=float))
    Xs = np.zeros((N, 4, n_in), dtype=complex)
    Xs[:, np.arange(4), np.arange(4)] = 1.0
    c = np.zeros((N, R + K - 1, n_in), dtype=complex)
    tau_step = w * h * D
    for j in range(R):
        Xp = np.zeros((N, 10, n_in), dtype=complex)
        Xp[:, 0:4] = Xs
        ad = np.zeros((2, n_in))  # (re, im) of the drive phasor as a function of the inputs
        ad[0, 4] = ad[1, 5] = 1.0
        ad[0, N_FIXED + 2 * j] = ad[1, N_FIXED + 2 * j + 1] = sig_d
        as_ = np.zeros((2, n_in))
        as_[0, N_FIXED + 2 * R + 2 * j] = as_[1, N_FIXED + 2 * R + 2 * j + 1] = sig_s
        rj = _rot(tau_step * j)
        Xp[:, 4:6] = rj @ ad
        Xp[:, 6:8] = rj @ as_
        Xp[:, 8, 6] = Xp[:, 9, 7] = 1.0
        npk = np.zeros(n_in, dtype=complex)  # pickoff phasor n~_j
        npk[N_FIXED + 4 * R + 2 * j] = sigma_pick_m
        npk[N_FIXED + 4 * R + 2 * j + 1] = 1j * sigma_pick_m
        e_j = np.exp(-1j * tau_step * j)
        e2_j = np.exp(-2j * tau_step * j)
        for b in range(K):
            m_out = j + K - 1 - b
            c[:, m_out] += rot_ref * e_j * np.einsum("nk,nkc->nc", W[:, b], Xp)
            # pickoff: 2 Re(n~ e^{i w tau}) e^{-i w tau} = n~ + conj(n~) e^{-2 i w tau}, no carrier factor left
            c[:, m_out] += 0.5 * rot_ref * (S0[b] * npk + S2[b] * e2_j * np.conj(npk))
        Xs = np.einsum("nij,njc->nic", E_D[:, 0:4], Xp)
    out = np.empty((N, 4 + 2 * (n_iir + 1), n_in), dtype=complex)
    out[:, 0:4] = Xs
    out[:, 4:4 + n_iir] = np.einsum("nmc,mi->nic", c[:, :R], gam)
    out[:, 4 + n_iir] = np.einsum("nmc,m->nc", c[:, :R], g_out)
    t0 = 4 + n_iir + 1
    out[:, t0:t0 + n_iir] = np.einsum("nmc,mi->nic", c[:, R:], gam[:K - 1])
    out[:, t0 + n_iir] = np.einsum("nmc,m->nc", c[:, R:], g_out[:K - 1])
    return out


class RateSeries:
    """Taylor expansion ``M(Omega) = sum_n M_n Omega^n`` of a map, from a Cauchy integral.

    Parameters
    ----------
    fn : callable
        ``fn(omegas) -> (N, ...)`` the exact map at complex rates.
    rho_rad_s : float
        Radius of the contour (rad/s). The series serves ``|Omega| <= rho / 2``.
    n_points : int
        Points on the contour (FFT length); coefficients beyond are not formed.
    """

    def __init__(self, fn, rho_rad_s: float, n_points: int = 32):
        self.rho_rad_s = float(rho_rad_s)
        z = self.rho_rad_s * np.exp(2j * np.pi * np.arange(n_points) / n_points)
        vals = fn(z)  # (n_points, ...)
        coef = np.fft.fft(vals, axis=0) / n_points  # c_n rho^n
        scale = self.rho_rad_s ** -np.arange(n_points, dtype=float)
        self.coef = coef * scale.reshape((-1,) + (1,) * (coef.ndim - 1))  # M_n
        # per-term size at |Omega| = rho / 2, relative to the largest
        size = np.abs(coef).reshape(n_points, -1).max(axis=1) * 0.5 ** np.arange(n_points)
        self._size = size / size.max()
        self.max_rate_rad_s = 0.5 * self.rho_rad_s
        self.n_points = n_points

    def n_terms(self, max_abs_rate_rad_s: float, tol: float = 1e-16) -> int:
        """Terms needed for ``|Omega| <= max_abs_rate`` (truncation below ``tol`` of the largest term)."""
        q = max(float(max_abs_rate_rad_s), 1e-300) / self.max_rate_rad_s
        size = self._size * q ** np.arange(self.n_points)
        big = np.nonzero(size > tol)[0]
        return int(min(self.n_points // 2, (big[-1] + 2) if len(big) else 1))


class RateFrequencySeries:
    """Bivariate Taylor expansion ``M(Omega, w0 + d) = sum_{n,m} C_nm Omega^n d^m`` (closed loop).

    The NCO frequency of the PLL moves every period, so the period map is expanded in both the
    rate and the frequency offset ``d = w - w0`` from a 2-D Cauchy integral (FFT over
    ``n_om x n_w`` points on two circles); the map is entire in both. Serves
    ``|Omega| <= rho_om / 2`` and ``|d| <= rho_w / 2``.
    """

    def __init__(self, fn2, w0_rad_s: float, rho_om_rad_s: float, rho_w_rad_s: float,
                 n_om: int = 16, n_w: int = 16):
        self.w0 = float(w0_rad_s)
        self.rho_om, self.rho_w = float(rho_om_rad_s), float(rho_w_rad_s)
        z_om = self.rho_om * np.exp(2j * np.pi * np.arange(n_om) / n_om)
        z_w = self.rho_w * np.exp(2j * np.pi * np.arange(n_w) / n_w)
        vals = np.stack([fn2(z_om, self.w0 + dw) for dw in z_w], axis=1)  # (n_om, n_w, ...)
        coef = np.fft.fft2(vals, axes=(0, 1)) / (n_om * n_w)
        s_om = self.rho_om ** -np.arange(n_om, dtype=float)
        s_w = self.rho_w ** -np.arange(n_w, dtype=float)
        self.coef = coef * (s_om[:, None] * s_w[None, :]).reshape((n_om, n_w) + (1,) * (coef.ndim - 2))
        size = np.abs(coef).reshape(n_om, n_w, -1).max(axis=2)
        self._size = size / size.max() * np.outer(0.5 ** np.arange(n_om), 0.5 ** np.arange(n_w))
        self.max_rate_rad_s, self.max_dw_rad_s = 0.5 * self.rho_om, 0.5 * self.rho_w

    def terms(self, om_abs: float, dw_abs: float, tol: float = 1e-16):
        """Numbers of terms ``(n_om, n_w)`` for ``|Omega| <= om_abs``, ``|d| <= dw_abs``."""
        q1 = max(om_abs, 1e-300) / self.max_rate_rad_s
        q2 = max(dw_abs, 1e-300) / self.max_dw_rad_s
        n1, n2 = self._size.shape
        size = self._size * np.outer(q1 ** np.arange(n1), q2 ** np.arange(n2))
        big = np.argwhere(size > tol)
        if not len(big):
            return 1, 1
        return int(min(n1 // 2 + 2, big[:, 0].max() + 2)), int(min(n2 // 2 + 2, big[:, 1].max() + 2))

    def _terms_table(self, om_abs: np.ndarray, dw_abs: np.ndarray, tol: float = 1e-16) -> np.ndarray:
        """:meth:`terms` at every pair of ``om_abs (A,)`` and ``dw_abs (B,)``, ``(A, B, 2)``: the same products in
        the same order, all pairs at once (a new series' lookup table: 41 x 41 calls took ~60 ms)."""
        q1 = np.maximum(om_abs, 1e-300) / self.max_rate_rad_s
        q2 = np.maximum(dw_abs, 1e-300) / self.max_dw_rad_s
        n1, n2 = self._size.shape
        p1 = q1[:, None] ** np.arange(n1)[None, :]  # (A, n1), each power as the scalar rule takes it
        p2 = q2[:, None] ** np.arange(n2)[None, :]
        big = self._size[None, None] * (p1[:, None, :, None] * p2[None, :, None, :]) > tol  # (A, B, n1, n2)
        rows, cols = big.any(axis=3), big.any(axis=2)
        r_max = np.where(rows.any(axis=2), n1 - 1 - np.argmax(rows[..., ::-1], axis=2), -1)
        c_max = np.where(cols.any(axis=2), n2 - 1 - np.argmax(cols[..., ::-1], axis=2), -1)
        out = np.stack([np.minimum(n1 // 2 + 2, r_max + 2), np.minimum(n2 // 2 + 2, c_max + 2)], axis=2)
        out[r_max < 0] = 1
        return out

    def _terms_fast(self, om_abs: float, dw_abs: float):
        """:meth:`terms` from a lookup table on a 1/16-octave grid of both arguments (conservative)."""
        tab = getattr(self, "_tab", None)
        if tab is None:
            g = 2.0 ** (np.arange(-40 * 16, 1) / 16.0)  # relative to the maxima: 2^-40 .. 1
            self._tab_g = g
            self._tab = tab = self._terms_table(g[::16] * self.max_rate_rad_s, g[::16] * self.max_dw_rad_s)
        i = min(int(np.searchsorted(self._tab_g[::16], om_abs / self.max_rate_rad_s)), tab.shape[0] - 1)
        j = min(int(np.searchsorted(self._tab_g[::16], dw_abs / self.max_dw_rad_s)), tab.shape[1] - 1)
        return int(tab[i, j, 0]), int(tab[i, j, 1])

    def at(self, om: float, w: float, cols: slice = slice(None)) -> np.ndarray:
        d = w - self.w0
        n1, n2 = self._terms_fast(abs(om), abs(d))
        c = np.tensordot(d ** np.arange(n2), self.coef[:n1, :n2, :, cols], axes=([0], [1]))  # (n1, rows, cols)
        return np.tensordot(om ** np.arange(n1), c, axes=1)
