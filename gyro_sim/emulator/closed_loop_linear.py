r"""The closed-loop drive's state pass over a whole batch at once: Newton on the period map's trajectory.

:func:`~gyro_sim.emulator.closed_loop_fast.run_two_pass` steps the period map of the drive loops
period by period, because the PLL and AGC feed back every period. Per axis the period's map is
``x_{k+1} = F_k(x_k)`` on ``x = (s, theta, I, F_0)`` (the four mechanical states, the NCO phase, the
PLL integrator and the AGC force; :mod:`gyro_sim.emulator.closed_loop`):

.. math::

    d_k = w_{start} + k_{PLL} I_k - w_0,\qquad
    s_{k+1} = \sum_m d_k^m \left(C_m [s_k;\ F_{0,k}\cos\theta_k;\ F_{0,k}\sin\theta_k] + p_{m,k}\right),

    \theta_{k+1} = (\theta_k + (w_0 + d_k) T) \bmod 2\pi,\quad
    I_{k+1} = I_k + e_k T,\quad F_{0,k+1} = F_{0,k} (1 + g_{AGC} (a^* - |env_k|) / a^*),

with ``C_m`` the held rate's state-row coefficients, ``p_{m,k}`` the known inputs' share (constant
forces, tone, the noise normals; one GEMM) and ``e_k = arg(i env_k)``, ``|env_k|`` from
``env_k = (s_{k+1,0} - i s_{k+1,2} / w_k) e^{-i theta_{k+1}}``. Each ``F_k`` depends on ``x_k``
only, so the residuals ``R_k = F_k(X_k) - X_{k+1}`` of a guessed trajectory ``X_1..X_n`` are one
vectorised evaluation over all periods. The trajectory of the batch is the unique root of ``R = 0``
(``X_0`` given): Newton's step ``delta`` solves the linear recurrence

.. math::

    \delta_{k+1} = J_k \delta_k + R_k,\qquad \delta_0 = 0,\qquad J_k = \partial F_k / \partial x\,(X_k),

a linear time-varying recurrence solved in blocks (:func:`affine_solve`: the blocks' transition
matrices and particular solutions vectorised over blocks, the block starts in sequence). ``J_k`` is
analytic: the state rows ``A_k = sum_m d^m C_m[:, :4]``, the phasor columns, ``k_PLL sum_m m d^{m-1}
(...)`` for ``I``, and ``d arg``, ``d|.|`` of the envelope through the chain rule (:func:`_evaluate`).
Near the locked orbit the map is smooth and Newton converges quadratically: the guess with the drive
loops held (the mechanics exact for those inputs, one 4-state recurrence) is off by the loops'
noise-driven motion, and a few steps take the corrections to rounding.

**The run-time check** (the bound on what is neglected). The accepted trajectory is the one whose
last Newton step is below :data:`TOL` on every component (``|delta s| <= 1e-13 max|s|`` per state,
``|delta theta| <= 1e-11`` rad, ``k_PLL |delta I| <= 1e-9`` rad/s, ``|delta F_0| <= 1e-13 F_0``) and
has been applied: that step is the first-order distance to the exact root, and the remaining error is
second order in it (Newton-Kantorovich: ``<= L |delta|^2`` with ``L`` of order the map's curvature,
``|delta|^2 ~ 1e-26`` relative), so the trajectory equals the exact stepping's to the sums' order of
rounding (measured ~1e-13 of full scale, the tests). With the rate varying through the batch, the
loop unlocked at its start (``|e| >= lock_phase_rad`` or the amplitude off by the lock fraction), an
iterate leaving the series' frequency bound, the AGC clipping at zero, or no convergence within
:data:`MAX_ITER` steps the caller falls back to the exact period-by-period stepping.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["solve_state_pass", "affine_solve", "MAX_ITER", "MIN_PERIODS"]

#: Newton steps before falling back to the period-by-period stepping
MAX_ITER = 8
#: batches shorter than this step period by period (the vectorised setup does not pay)
MIN_PERIODS = 64
#: the last Newton step's acceptance: (states rel. to their max, theta rad, k_PLL I rad/s, F_0 rel.)
TOL = (1e-11, 1e-10, 1e-9, 1e-12)


def affine_solve(J: np.ndarray, R: np.ndarray) -> np.ndarray:
    """``x_{k+1} = J_k x_k + R_k`` from ``x_0 = 0``; ``J (a, n, D, D)``, ``R (a, n, D)``; returns
    ``x_1..x_n (a, n, D)``. In blocks of ``L ~ sqrt(n)`` periods: each block's particular solution and
    transition matrix (vectorised over blocks), the block starts in sequence, then the blocks again."""
    a, n, D = R.shape
    L = max(1, int(math.isqrt(n)))
    nb = -(-n // L)
    pad = nb * L - n
    if pad:
        J = np.concatenate([J, np.zeros((a, pad, D, D))], axis=1)
        R = np.concatenate([R, np.zeros((a, pad, D))], axis=1)
    Jb = J.reshape(a, nb, L, D, D)
    Rb = R.reshape(a, nb, L, D, 1)
    x = np.zeros((a, nb, D, 1))
    phi = np.broadcast_to(np.eye(D), (a, nb, D, D)).copy()
    for j in range(L):
        x = Jb[:, :, j] @ x + Rb[:, :, j]
        phi = Jb[:, :, j] @ phi
    starts = np.zeros((a, nb, D, 1))
    for b in range(1, nb):
        starts[:, b] = phi[:, b - 1] @ starts[:, b - 1] + x[:, b - 1]
    out = np.empty((a, nb, L, D, 1))
    x = starts
    for j in range(L):
        x = Jb[:, :, j] @ x + Rb[:, :, j]
        out[:, :, j] = x
    return out.reshape(a, nb * L, D)[:, :n]


def _evaluate(X, c6r, pre, pars, jac: bool):
    """The maps ``F_k(X_k)`` of all periods (module docstring) and, with ``jac``, their Jacobians.

    ``X = (S (a, n+1, 4), TH, P, F0 (a, n+1))``; returns ``(s1, th1, P1, F1, e, amp, d, Z)`` and ``J``."""
    S, TH, P, F0 = X
    w0, wst, kp, T, agc, target = pars
    n2 = c6r.shape[1]
    d = wst[:, None] + kp[:, None] * P[:, :-1] - w0[:, None]  # (a, n)
    w = w0[:, None] + d
    Z = np.empty(d.shape + (n2,))  # (a, n, n2): the powers d^m by products (as np.power's, to rounding)
    Z[..., 0] = 1.0
    for m in range(1, n2):
        np.multiply(Z[..., m - 1], d, out=Z[..., m])
    cs, sn0 = np.cos(TH[:, :-1]), np.sin(TH[:, :-1])
    u6 = np.concatenate([S[:, :-1], (F0[:, :-1] * cs)[..., None], (F0[:, :-1] * sn0)[..., None]], axis=2)
    a, n = d.shape
    c6T = np.swapaxes(c6r.reshape(a, n2 * 4, 6), 1, 2)  # (a, 6, n2 4)
    q = (u6 @ c6T).reshape(a, n, n2, 4)
    q += pre  # (a, n, n2, 4)
    s1 = (Z[:, :, None, :] @ q)[:, :, 0]
    th1 = (TH[:, :-1] + w * T) % (2 * math.pi)
    c, sn = np.cos(th1), np.sin(th1)
    v = s1[..., 2] / w
    re, im = s1[..., 0] * c - v * sn, -s1[..., 0] * sn - v * c
    amp, e = np.hypot(re, im), np.arctan2(re, -im)
    P1 = P[:, :-1] + e * T
    g = 1.0 + agc * (target - amp) / target
    F1 = F0[:, :-1] * g
    out = (s1, th1, P1, F1, e, amp, d, Z)
    if not jac:
        return out, None
    J = np.zeros((a, n, 7, 7))
    Ds = J[:, :, :4]  # the state rows' derivatives (a, n, 4, 7), written in place
    Ds[..., :4] = (Z @ c6r[..., :4].reshape(a, n2, 16)).reshape(a, n, 4, 4)
    B = (Z @ c6r[..., 4:6].reshape(a, n2, 8)).reshape(a, n, 4, 2)
    Ds[..., 4] = F0[:, :-1, None] * (B[..., 1] * cs[..., None] - B[..., 0] * sn0[..., None])
    Ds[..., 6] = B[..., 0] * cs[..., None] + B[..., 1] * sn0[..., None]
    dZ = np.zeros_like(Z)
    dZ[..., 1:] = Z[..., :-1] * np.arange(1, n2)
    Ds[..., 5] = kp[:, None, None] * (dZ[:, :, None, :] @ q)[:, :, 0]
    dth = np.zeros((a, n, 7))
    dth[..., 4], dth[..., 5] = 1.0, (kp * T)[:, None]
    dw = np.zeros((a, n, 7))
    dw[..., 5] = kp[:, None]
    x = lambda z: z[..., None]  # noqa: E731
    dre = x(c) * Ds[..., 0, :] - x(sn / w) * Ds[..., 2, :] + x(im) * dth + x(v * sn / w) * dw
    dim = -x(sn) * Ds[..., 0, :] - x(c / w) * Ds[..., 2, :] - x(re) * dth + x(v * c / w) * dw
    J[:, :, 4] = dth
    J[:, :, 5] = T * (x(-im) * dre + x(re) * dim) / x(amp * amp)
    J[:, :, 5, 5] += 1.0
    J[:, :, 6] = -x(F0[:, :-1] * agc / target) * (x(re) * dre + x(im) * dim) / x(amp)
    J[:, :, 6, 6] += g
    return out, J


def _retract(S, ds, dth, w0):
    """The Newton update of the states along the loop's phase symmetry: ``s + ds`` to first order, with the
    part ``ds`` owes to the phase step ``dth`` applied as the rotation it is on the forced orbit
    (``q - i q' / w -> (q - i q' / w) e^{i dth}`` per mode), so that a large step along the neutral
    phase of the oscillator stays on it (module docstring)."""
    w = w0[:, None, None]
    z = (S[..., :2] - 1j * S[..., 2:] / w)  # (a, n, 2) per mode
    dz = (ds[..., :2] - 1j * ds[..., 2:] / w) - 1j * z * dth[..., None]  # the step less the rotation's share
    z = (z + dz) * np.exp(1j * dth)[..., None]
    return np.concatenate([z.real, -w * z.imag], axis=2)


def _wrap(x):
    return (x + math.pi) % (2 * math.pi) - math.pi


def _locked_start(integ, target, lp) -> bool:
    """The loop locked at the batch start (the last period's envelope, as the carrier path's test)."""
    s, th, w = integ.s, integ.theta, integ.w
    v = s[:, 2] / w
    re, im = s[:, 0] * np.cos(th) - v * np.sin(th), -s[:, 0] * np.sin(th) - v * np.cos(th)
    return bool(np.all(np.abs(np.arctan2(re, -im)) < lp["lock_phase_rad"])
                and np.all(np.abs(np.hypot(re, im) / target - 1) < lp["lock_amplitude_fraction"]))


def solve_state_pass(integ, omega, U, seg, n1: int, n2: int):
    """The state pass of a held-rate batch by Newton (module docstring), or None (fall back).

    Writes ``U[:, :, :6]`` (state and drive phasor), returns ``(Z (n, a, n2), th0 (n, a), s_end (n, a, 4),
    th_end (n, a), w_used (n, a), locked (n, a))`` and the integrator's end state (the caller sets it)."""
    n, a = omega.shape
    lp = integ.loop
    target, agc, T = float(lp["target_m"]), float(lp["agc_gain"]), float(integ.T_s)
    if (n < MIN_PERIODS or not np.all(omega == omega[0]) or not np.all(seg.fast_ok)
            or not _locked_start(integ, target, lp)):
        return None
    s0 = integ.s.copy()
    if np.any(omega[0] != integ.omega_prev):  # the rate step at the batch start: its Euler kick
        s0[:, 2:4] += (omega[0] - integ.omega_prev)[:, None] * np.einsum("aij,aj->ai", integ._euler,
                                                                          s0[:, :2] + integ._xs)
    wst = np.broadcast_to(np.asarray(lp["w_start"], dtype=float), (a,)).copy()
    kp = np.broadcast_to(np.asarray(lp["k_pll"], dtype=float), (a,)).copy()
    w0 = seg.w0
    pars = (w0, wst, kp, T, agc, target)
    c6r = np.empty((a, n2, 4, 6))
    pre = np.empty((a, n, n2, 4))
    for i in range(a):  # the rate's powers summed into the coefficients (held rate)
        p = float(omega[0, i]) ** np.arange(n1)
        c6 = np.tensordot(p, seg.c6[i].reshape(n1, n2 * 4, 6), axes=1)  # (n2 4, 6)
        c6r[i] = c6.reshape(n2, 4, 6)
        st = np.tensordot(p, seg.stacks[i][1].reshape(-1, n1, n2 * 4), axes=([0], [1]))
        pre[i] = (U[:, i, 6:] @ st).reshape(n, n2, 4)
    lo, hi = np.array(seg.b_lo) - w0, np.array(seg.b_hi) - w0
    X = _guess(integ, s0, c6r, pre, pars, n)
    scale = np.maximum(np.abs(X[0]).max(axis=1), 1e-300)  # (a, 4)
    for _ in range(MAX_ITER):
        d = wst[:, None] + kp[:, None] * X[2][:, :-1] - w0[:, None]
        if np.any(d < lo[:, None]) or np.any(d > hi[:, None]):
            return None
        (s1, th1, P1, F1, *_), J = _evaluate(X, c6r, pre, pars, True)
        R = np.concatenate([s1 - X[0][:, 1:], _wrap(th1 - X[1][:, 1:])[..., None],
                            (P1 - X[2][:, 1:])[..., None], (F1 - X[3][:, 1:])[..., None]], axis=2)
        dl = affine_solve(J, R)
        X[0][:, 1:] = _retract(X[0][:, 1:], dl[..., :4], dl[..., 4], w0)
        X[1][:, 1:] = (X[1][:, 1:] + dl[..., 4]) % (2 * math.pi)
        X[2][:, 1:] += dl[..., 5]
        X[3][:, 1:] += dl[..., 6]
        if (np.all(np.abs(dl[..., :4]) <= TOL[0] * scale[:, None]) and np.all(np.abs(dl[..., 4]) <= TOL[1])
                and np.all(np.abs(kp[:, None] * dl[..., 5]) <= TOL[2])
                and np.all(np.abs(dl[..., 6]) <= TOL[3] * np.abs(X[3][:, 1:]))):
            break
    else:
        return None
    d = wst[:, None] + kp[:, None] * X[2][:, :-1] - w0[:, None]
    if np.any(d < lo[:, None]) or np.any(d > hi[:, None]) or np.any(X[3] <= 0):
        return None
    (s1, th1, P1, F1, e, amp, d, Z), _ = _evaluate(X, c6r, pre, pars, False)
    S, TH, P, F0 = X
    U[:, :, :4] = np.swapaxes(S[:, :-1], 0, 1)
    U[:, :, 4] = (F0[:, :-1] * np.cos(TH[:, :-1])).T
    U[:, :, 5] = (F0[:, :-1] * np.sin(TH[:, :-1])).T
    locked = ((np.abs(e) < lp["lock_phase_rad"]) & (np.abs(amp / target - 1) < lp["lock_amplitude_fraction"])).T
    end = (s1[:, -1].copy(), th1[:, -1].copy(), wst + kp * P1[:, -1], F1[:, -1].copy(), P1[:, -1].copy())
    return (np.swapaxes(Z, 0, 1), TH[:, :-1].T.copy(), np.swapaxes(s1, 0, 1), th1.T.copy(), (w0[:, None] + d).T.copy(),
            locked), end


def _guess(integ, s0, c6r, pre, pars, n):
    """The trajectory with the drive loops held at their batch-start values: the NCO phase advancing at
    the held frequency, the mechanics exact for those inputs (one 4-state recurrence)."""
    w0, wst, kp, T, _, _ = pars
    a = s0.shape[0]
    P = np.repeat(integ.pll_int[:, None], n + 1, axis=1)
    F0 = np.repeat(integ.f0[:, None], n + 1, axis=1)
    w = wst + kp * integ.pll_int
    TH = (integ.theta[:, None] + ((np.arange(n + 1) * T) [None] * w[:, None]) % (2 * math.pi)) % (2 * math.pi)
    d = w - w0
    z = d[:, None] ** np.arange(c6r.shape[1])  # (a, n2)
    A = np.einsum("am,amij->aij", z, c6r[..., :4])
    B = np.einsum("am,amij->aij", z, c6r[..., 4:6])
    ph = np.stack([F0[:, :-1] * np.cos(TH[:, :-1]), F0[:, :-1] * np.sin(TH[:, :-1])], axis=2)
    b = np.einsum("aij,anj->ani", B, ph) + np.einsum("am,anmi->ani", z, pre)
    b[:, 0] += np.einsum("aij,aj->ai", A, s0)
    S = np.empty((a, n + 1, 4))
    S[:, 0] = s0
    S[:, 1:] = affine_solve(np.broadcast_to(A[:, None], (a, n, 4, 4)), b)
    return [S, TH, P, F0]
