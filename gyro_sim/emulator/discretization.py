r"""Exact modal discretisation of the 2-DOF gyroscope over one output period.

Within an output period the rate ``Omega`` is held (zero-order hold) and the
system ``s' = A(Omega) s + B f(t)``, ``s = (q, p, q', p')``, is LTI. The
forces are sinusoids at the drive frequency ``w`` whose complex amplitude is
held over each of ``R`` mid-rate intervals (``f = Re[a_j e^{i theta(t)}]``,
``theta' = w``), plus a constant force. With ``A = V Lambda V^-1`` the two
modes with positive imaginary part ``lambda_m`` carry the whole real solution
(``s = 2 Re(V_+ z_+)``, the other two are their conjugates), and each obeys

.. math::

    z(t) = z_p(t) + e^{\lambda (t - t_j)} (z(t_j) - z_p(t_j)),\qquad
    z_p(t) = \tfrac12 \frac{b a_j}{i w - \lambda} e^{i\theta}
           + \tfrac12 \frac{b \bar a_j}{-i w - \lambda} e^{-i\theta}
           - \frac{b f_c}{\lambda},

which is exact (no time-stepping error at all): the emulator only evaluates
closed forms at the internal sample times. The only recurrence is across the
``R`` interval boundaries, ``c_{j+1} = e^{\lambda D h} c_j + d_j`` with
``d_j`` the jump of the particular solution; it is solved in one shot with a
lower-triangular Toeplitz matrix of powers of ``e^{\lambda D h}``.

A change of the held rate between periods is a step in ``Omega``, i.e. an
impulse in ``dOmega/dt``: the Euler term ``dOmega/dt N x`` of the equations of
motion then makes the velocities jump by ``-M^-1 N x Delta Omega``
(:meth:`Discretization.euler_kick`), applied at the period boundary.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gyro_sim.physics.dynamics import GyroModel

__all__ = ["Discretization", "discretize"]


@dataclass(frozen=True)
class Discretization:
    """Cached modal quantities for one axis at one held rate (SI)."""

    omega_rad_s: float
    lam: np.ndarray  # (2,) eigenvalues with positive imaginary part (1/s)
    Vp: np.ndarray  # (4, 2) their eigenvectors
    Wp: np.ndarray  # (2, 4) matching rows of V^-1
    b: np.ndarray  # (2 modes, 2 forces) modal input matrix Wp B
    mu_d: np.ndarray  # (2,) e^{lambda D h}
    powers: np.ndarray  # (2, D) e^{lambda k h}, k = 0..D-1
    toeplitz: np.ndarray  # (2, R, R) T[j, i] = mu_d^(j-1-i), i < j
    mu_pow: np.ndarray  # (2, R) mu_d^j
    k_inv: np.ndarray  # (2, 2) static compliance K(Omega)^-1 (m/N)
    euler_jump: np.ndarray  # (2, 2) -M^-1 N (1/rad, per unit Delta Omega)
    model_K: np.ndarray
    model_M: np.ndarray
    model_CG: np.ndarray

    def receptance(self, w_rad_s: float) -> np.ndarray:
        """``H(i w) = (K - w^2 M + i w (C + G))^-1`` (m/N), 2x2."""
        Z = self.model_K - w_rad_s**2 * self.model_M + 1j * w_rad_s * self.model_CG
        return np.linalg.inv(Z)

    def to_modal(self, s: np.ndarray) -> np.ndarray:
        return self.Wp @ s

    def to_state(self, z: np.ndarray) -> np.ndarray:
        return 2.0 * (self.Vp @ z).real


def discretize(model: GyroModel, omega_rad_s: float, h_s: float, D: int, R: int) -> Discretization:
    """Modal discretisation of ``model`` at held rate ``omega_rad_s`` for sample step ``h_s``."""
    A, B, _, _ = model.state_space(omega_rad_s)
    lam_all, V = np.linalg.eig(A)
    idx = np.argsort(-lam_all.imag)[:2]
    if np.any(lam_all.imag[idx] <= 0):
        raise ValueError("modes are not underdamped at this operating point")
    Vinv = np.linalg.inv(V)
    lam = lam_all[idx]
    Vp = V[:, idx]
    Wp = Vinv[idx, :]
    b = Wp @ B
    mu_d = np.exp(lam * D * h_s)
    powers = np.exp(lam[:, None] * h_s * np.arange(D)[None, :])
    j = np.arange(R)
    expo = j[:, None] - 1 - j[None, :]
    mask = expo >= 0
    toeplitz = np.where(mask[None], mu_d[:, None, None] ** np.where(mask, expo, 0)[None], 0.0)
    mu_pow = mu_d[:, None] ** j[None, :]
    K = model.K(omega_rad_s)
    k_inv = np.linalg.inv(K)
    euler_jump = -(1.0 / model.mass_kg)[:, None] * model.euler_kg
    return Discretization(
        omega_rad_s=float(omega_rad_s), lam=lam, Vp=Vp, Wp=Wp, b=b, mu_d=mu_d, powers=powers,
        toeplitz=toeplitz, mu_pow=mu_pow, k_inv=k_inv, euler_jump=euler_jump,
        model_K=K, model_M=model.M, model_CG=model.C + model.G(omega_rad_s),
    )


def _geometric_powers(q: np.ndarray, n: int) -> np.ndarray:
    """``q**k`` for ``k = 0..n-1`` along a new last axis, by repeated doubling (log2(n) multiplies).

    Rounding grows like ``log2(n)`` ulps, against ``n`` for a running product.
    """
    out = np.empty(q.shape + (n,), dtype=complex)
    out[..., 0] = 1.0
    if n > 1:
        out[..., 1] = q
    k, qk = 2, q * q
    while k < n:
        m = min(k, n - k)
        out[..., k:k + m] = out[..., :m] * qk[..., None]
        k += m
        qk = qk * qk
    return out


def _gyro_eig(mass: np.ndarray, K: np.ndarray, CG: np.ndarray, iterations: int = 4):
    """Vectorised eigen-decomposition of the gyroscopic 2-DOF system (the two modes with Im > 0).

    The eigenvalues are the roots of ``det Z(l) = Z11 Z22 - Z12 Z21``, ``Z(l) = K + l CG + l^2 M``
    (a quartic). Start from the undamped roots (a quadratic in ``l^2``) and polish by Newton on the
    damped quartic. Right eigenvectors of ``A`` are ``(u, l u)`` with ``Z u = 0``; the rows of
    ``V^-1`` are the left eigenvectors ``(y^T (l M + CG), y^T M)`` with ``y^T Z = 0``, normalised so
    that ``w v = 1`` (biorthogonality of distinct eigenvalues). Non-converged entries are NaN.
    """
    m1, m2 = mass[:, 0:1], mass[:, 1:2]  # (N, 1)
    k1, k2 = K[:, 0, 0], K[:, 1, 1]
    c1, c2 = CG[:, 0, 0], CG[:, 1, 1]
    g = CG[:, 0, 1]  # 2 gamma_c Omega; CG[1, 0] = -g
    # undamped: m1 m2 s^2 + (k1 m2 + k2 m1 + g^2) s + k1 k2 = 0 with s = l^2 < 0
    mm1, mm2 = m1[:, 0], m2[:, 0]
    bq = k1 * mm2 + k2 * mm1 + g**2
    disc = np.sqrt(np.maximum(bq**2 - 4 * mm1 * mm2 * k1 * k2, 0.0))
    s_lo = (-bq - disc) / (2 * mm1 * mm2)
    s_hi = (-bq + disc) / (2 * mm1 * mm2)
    lam = 1j * np.sqrt(-np.stack([s_hi, s_lo], axis=1)).astype(complex)  # (N, 2)
    lam = lam - 0.25 * (c1 / mm1 + c2 / mm2)[:, None]  # first-order damping shift: Newton then converges fast

    def zparts(l):
        l2 = l * l  # (complex ** 2 goes through pow: several times slower)
        z11 = k1[:, None] + l * c1[:, None] + l2 * m1
        z22 = k2[:, None] + l * c2[:, None] + l2 * m2
        z12 = l * g[:, None]
        return z11, z22, z12

    for _ in range(iterations):
        z11, z22, z12 = zparts(lam)
        f = z11 * z22 + z12 * z12  # Z21 = -Z12
        df = (c1[:, None] + 2 * lam * m1) * z22 + z11 * (c2[:, None] + 2 * lam * m2) + 2 * z12 * g[:, None]
        step = f / df
        lam = lam - step
    z11, z22, z12 = zparts(lam)
    ok = (np.abs(step) <= 1e-13 * np.abs(lam)) & (lam.imag > 0)
    ok = ok.all(axis=1) & (np.abs(lam[:, 0] - lam[:, 1]) > 1e-9 * np.abs(lam[:, 0]))
    # right null vector of Z: (-Z12, Z11) or (Z22, -Z21) = (Z22, Z12), the better conditioned one
    use_a = np.abs(z11) >= np.abs(z22)
    u = np.where(use_a[..., None], np.stack([-z12, z11], -1), np.stack([z22, z12], -1))  # (N, 2 modes, 2)
    # left null vector y^T Z = 0: y = (Z21, -Z11) = (-Z12, -Z11) or (Z22, -Z12)
    y = np.where(use_a[..., None], np.stack([-z12, -z11], -1), np.stack([z22, -z12], -1))
    v = np.concatenate([u, lam[..., None] * u], axis=-1)  # (N, 2, 4)
    M = mass[:, None, :]  # (N, 1, 2) diagonal entries
    lamM = lam[..., None] * M  # (N, 2, 2)
    yCG = y @ CG
    w = np.concatenate([y * lamM + yCG, y * M], axis=-1)  # (N, 2, 4)
    w = w / np.einsum("nmi,nmi->nm", w, v)[..., None]
    Vp = np.swapaxes(v, 1, 2).copy()  # (N, 4, 2)
    Wp = w.copy()  # (N, 2, 4)
    lam = np.where(ok[:, None], lam, np.nan)
    return lam, Vp, Wp


def discretize_many(model, omegas, h_s: float, D: int, R: int, powers: bool = True, which=None) -> dict:
    """Vectorised :func:`discretize` for many held rates.

    ``model`` is one :class:`GyroModel`, or a sequence of them with ``which`` giving the model
    index of each rate (several axes discretised in one call). Returns a dict of stacked arrays
    with leading dimension ``len(omegas)``:
    ``omega, lam, Vp, Wp, b, mu_d, powers, toeplitz, mu_pow, kinv_s, K, CG``.
    """
    W = np.atleast_1d(np.asarray(omegas, dtype=float))
    N = len(W)
    models = [model] if isinstance(model, GyroModel) else list(model)
    idx_m = np.zeros(N, dtype=int) if which is None else np.asarray(which, dtype=int)
    mass = np.array([m.mass_kg for m in models])[idx_m]  # (N, 2)
    kd = np.array([m.stiffness_bending_n_m + m.stiffness_electrostatic_n_m for m in models])[idx_m]
    cf = np.array([m.centrifugal_kg for m in models])[idx_m]
    damp = np.array([m.damping_n_s_m for m in models])[idx_m]
    cor = np.array([m.coriolis_kg for m in models])[idx_m]
    kvw = np.array([getattr(m, "stiffness_coupling_n_m", 0.0) for m in models])[idx_m]  # a skewed section
    Minv = 1.0 / mass
    K = np.zeros((N, 2, 2))
    K[:, 0, 0] = kd[:, 0] - W**2 * cf[:, 0]
    K[:, 1, 1] = kd[:, 1] - W**2 * cf[:, 1]
    coupled = bool(np.any(kvw))
    if coupled:
        K[:, 0, 1] = K[:, 1, 0] = kvw
    g = 2.0 * cor * W
    CG = np.zeros((N, 2, 2))
    CG[:, 0, 0] = damp[:, 0]
    CG[:, 1, 1] = damp[:, 1]
    CG[:, 0, 1] = g
    CG[:, 1, 0] = -g
    A = np.zeros((N, 4, 4))
    A[:, 0, 2] = A[:, 1, 3] = 1.0
    A[:, 2:4, 0:2] = -Minv[:, :, None] * K
    A[:, 2:4, 2:4] = -Minv[:, :, None] * CG
    lam, Vp, Wp = _gyro_eig(mass, K, CG)
    bad = ~np.isfinite(lam).all(axis=1)
    if coupled:  # the quartic of _gyro_eig assumes a diagonal K: the general eigensolver for every rate
        bad[:] = True
    if bad.any():  # Newton did not converge (e.g. very low Q): general eigensolver for those
        lam_all, V = np.linalg.eig(A[bad])
        idx = np.argsort(-lam_all.imag, axis=1)[:, :2]
        lam[bad] = np.take_along_axis(lam_all, idx, axis=1)
        Vinv = np.linalg.inv(V)
        Vp[bad] = np.take_along_axis(V, idx[:, None, :], axis=2)
        Wp[bad] = np.take_along_axis(Vinv, idx[:, :, None], axis=1)
    if np.any(lam.imag <= 0):
        raise ValueError("modes are not underdamped at this operating point")
    b = Wp[:, :, 2:4] * Minv[:, None, :]  # Wp B with B = [0; M^-1]
    mu_d = np.exp(lam * D * h_s)
    if powers:  # e^{lambda k h} within an interval (only the carrier-resolved synthesis needs it)
        powers = _geometric_powers(np.exp(lam * h_s), D)
    else:
        powers = np.zeros((N, 2, 0), dtype=complex)
    j = np.arange(R)
    mu_pow = _geometric_powers(mu_d, R)
    expo = j[:, None] - 1 - j[None, :]
    mask = expo >= 0
    toeplitz = np.where(mask, mu_pow[..., np.where(mask, expo, 0)], 0.0)
    kinv_s = np.zeros((N, 2))  # the sense row of K^-1: static sense displacement per constant force
    if coupled:
        det = K[:, 0, 0] * K[:, 1, 1] - kvw * kvw
        kinv_s[:, 0], kinv_s[:, 1] = -kvw / det, K[:, 0, 0] / det
    else:
        kinv_s[:, 1] = 1.0 / K[:, 1, 1]
    return {"omega": W, "lam": lam, "Vp": Vp, "Wp": Wp, "b": b, "mu_d": mu_d, "powers": powers,
            "toeplitz": toeplitz, "mu_pow": mu_pow, "kinv_s": kinv_s, "K": K, "CG": CG}
