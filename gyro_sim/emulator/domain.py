r"""Validity domain of the emulated rate: the largest ``|Omega|`` the linearised model covers.

The emulator integrates the *linearised* equations of motion about the static
equilibrium at ``Omega = 0`` (:mod:`gyro_sim.physics.dynamics`),

.. math::

    M \ddot x + (C + \Omega G_1) \dot x + (K_0 - \Omega^2 S) x
    = F_0 \cos(w t) e_d + \Omega^2 S x_s ,

(``G_1 = N - N^T``; the last term is the centrifugal force on the static
deflection ``x_s``). Two physical conditions bound the rate for which this
model means anything:

1. **Stability.** For a damped gyroscopic system (``C > 0``, ``G``
   skew-symmetric) the equilibrium is asymptotically stable if and only if the
   stiffness ``K(Omega) = K_0 - Omega^2 S`` is positive definite
   (Kelvin-Tait-Chetaev). ``K`` is diagonal, so stability holds for
   ``|Omega| < Omega_c = min_i sqrt(K_0,ii / S_ii)``; since ``S ~ M`` this is
   essentially the first bending frequency (~216 600 rad/s for Table 1).
   Beyond it the spinning beam diverges and the state overflows: the defect
   that made one absurd command silence the node.
2. **Small displacements.** The model is linear (electrostatic force and beam
   bending both linearised), which the emulator accepts while every
   displacement stays within ``linearity_limit_fraction`` of the gap ``g``
   (the same criterion the constructor applies at ``Omega = 0``). At a held
   rate the displacements are the centrifugal static shift
   ``dx = K(Omega)^{-1} Omega^2 S x_s`` and the steady drive and sense
   amplitudes ``|X| = |H(w, Omega) e_d| F_0`` with the exact coupled
   receptance ``H = (K(Omega) - w^2 M + i w (C + Omega G_1))^{-1}``
   (closed loop: the AGC holds ``|X_d|`` at its target, so
   ``|X_s| = |H_sd / H_dd| a_target``). The limit is the first ``Omega`` at which
   ``max(|dx_i|, |X_d|, |X_s|) = linearity_limit_fraction * g``.

The domain edge ``Omega_max`` is the smaller of the two, found by a log-spaced
scan from ``1e-6 Omega_c`` to ``Omega_c`` and bisection to ``1e-9`` relative.
The criterion is even in ``Omega`` (``|H_sd(-Omega)| = |H_sd(Omega)|`` because
``G`` is skew), so the domain is ``|Omega| <= Omega_max``. A held-rate step
of up to ``2 Omega_max`` kicks the velocities by ``M^-1 N x_s dOmega``
(:mod:`gyro_sim.emulator.discretization`), a free oscillation of amplitude
``~ |x_s| dOmega / w``, which stays below ``2 |x_s|`` everywhere in the domain.

For the Table 1 device at its default operating point the sense amplitude
never reaches the limit (it peaks near ``Omega ~`` the mode split and then
falls as the Coriolis coupling detunes the modes): the centrifugal static
shift sets ``Omega_max ~ 0.91 Omega_c``, about 198 000 rad/s, far beyond the
2000 deg/s measurement range (the published output saturates there).
"""
from __future__ import annotations

import numpy as np

__all__ = ["stability_limit_rad_s", "rate_domain_rad_s", "displacement_ratio"]


def stability_limit_rad_s(model) -> float:
    """``Omega_c = min_i sqrt(K0_ii / S_ii)`` (rad/s): the rate at which ``K(Omega)`` loses definiteness.

    With the planes' elastic cross-stiffness ``k_vw`` (a skewed section) ``K(Omega)`` is a full 2x2
    and loses definiteness at the smaller root ``Omega^2`` of ``det(K_0 - Omega^2 S) = 0``, slightly
    below the diagonal bound (by ``~ k_vw^2 / (k (k_d - k_s) ...)``, negligible for a small skew).
    """
    k0 = model.stiffness_bending_n_m + model.stiffness_electrostatic_n_m
    s = np.asarray(model.centrifugal_kg, dtype=float)
    lim = [np.sqrt(k / si) if si > 0 else np.inf for k, si in zip(k0, s, strict=False)]
    kvw = getattr(model, "stiffness_coupling_n_m", 0.0)
    if kvw and np.all(s > 0):
        # (k_d - x S_d)(k_s - x S_s) - k_vw^2 = 0, x = Omega^2: the smaller positive root
        qa, qb, qc = s[0] * s[1], -(k0[0] * s[1] + k0[1] * s[0]), k0[0] * k0[1] - kvw**2
        x = (-qb - np.sqrt(qb * qb - 4 * qa * qc)) / (2 * qa)
        return float(np.sqrt(x)) if x > 0 else 0.0
    return float(np.min(lim))


def displacement_ratio(model, omega_rad_s, w_drive_rad_s: float, f0_n: float, gap_m: float,
                       drive_target_m: float | None = None) -> np.ndarray:
    """``max(|dx|, |X_d|, |X_s|) / gap`` at each held rate ``omega_rad_s`` (array, rad/s).

    ``drive_target_m`` set: closed loop (the AGC holds the drive amplitude there).
    """
    om = np.atleast_1d(np.asarray(omega_rad_s, dtype=float))
    k0 = model.stiffness_bending_n_m + model.stiffness_electrostatic_n_m
    s = model.centrifugal_kg
    m = model.mass_kg
    c = model.damping_n_s_m
    g = 2.0 * model.coriolis_kg * om  # G[0, 1] = g, G[1, 0] = -g
    kk = k0[None, :] - om[:, None] ** 2 * s[None, :]  # (n, 2) diagonal K(Omega)
    dx = np.abs(om[:, None] ** 2 * s[None, :] * model.static_offset_m[None, :] / kk)
    w = w_drive_rad_s
    z11 = kk[:, 0] - w**2 * m[0] + 1j * w * c[0]
    z22 = kk[:, 1] - w**2 * m[1] + 1j * w * c[1]
    kvw = getattr(model, "stiffness_coupling_n_m", 0.0)
    if kvw:  # a skewed section: the elastic cross-stiffness on both off-diagonals
        z12, z21 = kvw + 1j * w * g, kvw - 1j * w * g
        det = z11 * z22 - z12 * z21
        h_dd = z22 / det
        h_sd = -z21 / det
        kfull = np.zeros((len(om), 2, 2))
        kfull[:, 0, 0], kfull[:, 1, 1], kfull[:, 0, 1], kfull[:, 1, 0] = kk[:, 0], kk[:, 1], kvw, kvw
        fc = om[:, None] ** 2 * s[None, :] * model.static_offset_m[None, :]
        dx = np.abs(np.linalg.solve(kfull, fc[..., None])[..., 0])
    else:
        z12 = 1j * w * g
        det = z11 * z22 + z12 * z12  # Z21 = -Z12
        h_dd = z22 / det
        h_sd = z12 / det  # -Z21 / det
    if drive_target_m is None:
        a_d = np.abs(h_dd) * f0_n
        a_s = np.abs(h_sd) * f0_n
    else:
        a_d = np.full_like(om, drive_target_m)
        a_s = np.abs(h_sd / h_dd) * drive_target_m
    return np.maximum(np.maximum(dx[:, 0], dx[:, 1]), np.maximum(a_d, a_s)) / gap_m


def rate_domain_rad_s(model, w_drive_rad_s: float, f0_n: float, gap_m: float, limit_fraction: float,
                      drive_target_m: float | None = None) -> dict:
    """Domain edge ``Omega_max`` (rad/s) of one device, and which condition sets it.

    Returns ``{"rate_limit_rad_s", "stability_limit_rad_s", "limited_by"}`` with
    ``limited_by`` one of ``'stability'`` or ``'linearity'``.
    """
    om_c = stability_limit_rad_s(model)
    if not np.isfinite(om_c):  # no centrifugal softening: bound the scan by the drive frequency
        om_c = 10.0 * w_drive_rad_s

    def excess(om):
        return displacement_ratio(model, om, w_drive_rad_s, f0_n, gap_m, drive_target_m) - limit_fraction

    grid = om_c * np.concatenate([[0.0], np.logspace(-6, 0, 1201)[:-1], [1 - 1e-12]])
    ex = excess(grid)
    bad = np.nonzero(ex > 0)[0]
    if len(bad) == 0:
        return {"rate_limit_rad_s": float(om_c * (1 - 1e-9)), "stability_limit_rad_s": float(om_c),
                "limited_by": "stability"}
    i = int(bad[0])
    if i == 0:
        return {"rate_limit_rad_s": 0.0, "stability_limit_rad_s": float(om_c), "limited_by": "linearity"}
    lo, hi = float(grid[i - 1]), float(grid[i])
    while hi - lo > 1e-9 * hi:
        mid = 0.5 * (lo + hi)
        if excess(mid)[0] > 0:
            hi = mid
        else:
            lo = mid
    return {"rate_limit_rad_s": lo, "stability_limit_rad_s": float(om_c), "limited_by": "linearity"}
