r"""Force-to-rebalance (FTR) sense: a digital PI loop that holds the sense mode at rest, folded exactly
into the output-rate period maps.

``sense_mode='force_rebalance'`` (:class:`~gyro_sim.emulator.config.EmulatorConfig`) closes a loop
around the sense mode. The demodulated sense pickoff ``c_m`` (the decimating FIR's output at mid-rate
point ``m``, :mod:`gyro_sim.emulator.readout`) drives a complex PI controller at the mid rate
``f_mid = R f_out`` (step ``T_m = D h``), whose output is remodulated onto the carrier and applied to
the sense electrode as the rebalance force. The same force, demodulated, is the rate output.

The loop
--------
All signals are baseband phasors in the frame of the NCO phase ``theta(t)`` (a real signal
``x(t) = Re(X e^{i theta(t)})``). Per mid-rate point ``m`` (at the end of interval ``m``):

.. math::

    z_{m+1} = z_m + T_m c_m,\qquad G_m = -(K_p c_m + K_i z_{m+1}),\qquad
    f_s(t) = \mathrm{Re}\big(G_m e^{i\theta(t)}\big),\ t \in \text{interval } m + 1,

``c_m = FIR[2 p(t) e^{-i(theta(t) + phi_I)}]`` the I - iQ demodulator output (m), ``z`` the
integrator (m s), ``G`` the force phasor (N), held over the next interval while the carrier runs on:
exactly what a digital loop with an NCO-driven remodulator does. The rate channel is the force,
read in the electronics' Coriolis phase ``phi_F = phi_q + pi/2 (+ phase error)`` (``phi_q`` the drive
displacement's phase to its force):

.. math::

    r_m = -G_m e^{-i\phi_F},\qquad \Omega_{out} = \mathrm{Re}\,\mathrm{LPF}(r) / (2\gamma_c\omega_d a_d),
    \quad \text{quadrature} = -\mathrm{Im}\,\mathrm{LPF}(r) / (2\gamma_c\omega_d a_d).

Steady state: at a held rate every force is a pure tone at ``omega_d``; the integrator drives
``c -> 0``, so the sense tone vanishes and ``G = -(F_cor + F_quad + ...)`` exactly: the Coriolis force
``F_cor = 2 gamma_c Omega (i omega_d) Q_d`` (``|Q_d| = a_d``, phase ``phi_q``) gives
``r = 2 gamma_c omega_d a_d Omega e^{-i phi_err}``. The **scale factor** is ``2 gamma_c omega_d a_d``
newton per rad/s, independent of Q and of the mode split (PHYSICS-NOTES, "Force-to-rebalance"); a
phase error ``phi`` still reads the quadrature force as the bias ``Omega_q sin(phi)`` and scales the rate
by ``cos(phi)``.

Gain design (bandwidth independent of Q)
----------------------------------------
For a force phasor varying as ``e^{s t}`` (``s`` at baseband) the sense displacement phasor is
``X = H_ss(omega_d - i s) G``; to first order in ``s / omega_d``
``1 / H_ss(omega_d - i s) = Z_ss + (2 i m_s omega_d + c_s) s``, so the demodulated plant is

.. math::

    c = e^{-i\phi_I} P(s) G,\qquad P(s) = \frac{g}{s + a},\quad g = \frac{1}{2 i m_s\omega_d + c_s},
    \quad a = \frac{g}{H_{ss}(\omega_d)}

(``H_ss`` the exact 2x2 receptance's sense entry at the operating point, so ``P(0) = H_ss``;
``Re a = omega_s / 2Q``, ``Im a ~ -(omega_s - omega_d)``: the envelope pole of the mismatched sense
mode). The PI ``C(s) = K_p + K_i / s`` with

.. math::

    K_p = \frac{\omega_c}{g} e^{i\phi_{I,0}},\qquad K_i = \rho\, K_p\, a

(``phi_I0`` the designed reference phase, ``rho = ftr_integral_ratio``, default 1) cancels the plant
pole: the loop gain is ``L(s) = omega_c e^{-i phi_err} / s`` whatever Q and the split are, and the
closed loop ``L / (1 + L)`` is first order with bandwidth ``omega_c``. The digital loop adds the
delay ``T_d`` from the FIR's centre to the centre of the interval the force is held over,

.. math::

    T_d = h\left(\frac{D (K + 1)}{2} + \frac12\right)

(FIR group delay ``(K D - 1) h / 2`` from the interval's last sample, one sample to the interval end,
half an interval of hold). With ``L = omega_c e^{-s T_d} / s`` the -3 dB point ``omega_b`` solves
``omega_b^2 - 2 omega_b omega_c sin(omega_b T_d) = omega_c^2``, so ``ftr_bandwidth_hz`` is met with

.. math::

    \omega_c = \omega_b\left(\sqrt{1 + \sin^2 x} - \sin x\right),\quad x = \omega_b T_d

(:func:`crossover_rad_s`). Validated from a chirp through ``gyro-sim analyze`` at Q = 200 and 10 000.
The rebalance force (the rate) settles to 1 % in ``ln(100) / omega_c`` (``ftr_lock_time_s``). The
cancelled pole stays in the path from a force disturbance to the displacement,
``c = g F / ((s + a)(s + omega_c))``: after a rate step the sense displacement keeps a residual of
``~ |a| / omega_c`` of the open-loop amplitude that decays with the sense envelope time constant
``1 / Re a = 2 Q / omega_s`` (``ftr_sense_residual_time_constant_s``); the force does not see it.

Exact folding into the period maps
----------------------------------
Inside an output period the rate and the NCO frequency are held, and every block of the loop is
linear; the only time dependence is the carrier ``e^{+-i w tau}`` of the mixer and remodulator.
In the period frame (every phasor times ``e^{i theta_k}``, as in
:mod:`gyro_sim.emulator.period_map`), the remodulated force of interval ``j`` is
``Re(G~_{j-1} e^{i w tau})``: the phasor state ``u_s`` of the augmented generator, reset at each
interval start to ``rot(w tau_j) (Re, Im) G~_{j-1}`` exactly like the drive phasor. The FIR output
``c~_m`` is, as in the open-loop map, ``rot_ref e^{-i w tau_j} W_b X(tau_j^+)`` summed over the
blocks; the controller is linear in ``(c~, z~)``. So the map is built by one exact sequential pass
over the ``R`` intervals, each an exact matrix exponential of the augmented LTI generator
(:func:`ftr_period_maps`): no approximation, the loop runs at the mid rate inside the period.

The period's carried state grows from ``s`` (4) to ``xi = (s, z~, G~_{R-1}, c~_{R..R+K-2})``: the
integrator, the force held into the next period's first interval, and the FIR's partial sums of the
next period's first ``K - 1`` outputs (complex). Carried across the boundary they are rotated into
the next period's frame by ``e^{i w T}`` inside the map, so the map stays time invariant. Complex
quantities are carried as (re, im) pairs of entire functions of the rate (real on the real axis), so
the Taylor series in the rate (:class:`~gyro_sim.emulator.period_map.RateSeries`) and the noise factor
of :class:`~gyro_sim.emulator.axis_maps.AxisMaps` apply unchanged. The output-rate stepping is
:mod:`gyro_sim.emulator.ftr_integrator`; the carrier reference, every internal sample and every
controller step explicitly, is :mod:`gyro_sim.emulator.ftr_carrier` (noise-free agreement to 1e-9 of
full scale, tested, with the real-device errors on).
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from gyro_sim.emulator.period_map_fast import _expm_balanced, _generator, _row_powers
from gyro_sim.physics.dynamics import DRIVE, SENSE
from gyro_sim.validation import ParameterError

__all__ = ["FtrGains", "design_gains", "loop_delay_s", "crossover_rad_s", "ftr_period_maps",
           "ftr_layout", "check_bandwidth"]


@dataclass(frozen=True)
class FtrGains:
    """The FTR controller of one axis (module docstring).

    ``kp`` (N/m) and ``ki`` (N/(m s)) complex PI gains on the demodulated displacement; ``t_mid_s`` the
    controller step (s); ``readout_rot = e^{-i phi_F}``; ``omega_c_rad_s`` the loop crossover (rad/s);
    ``delay_s`` the loop delay ``T_d`` (s); ``scale_n_per_rad_s = 2 gamma_c omega_d a_d``.
    """

    kp: complex
    ki: complex
    t_mid_s: float
    readout_rot: complex
    omega_c_rad_s: float
    delay_s: float
    scale_n_per_rad_s: float
    pole_rad_s: complex


def loop_delay_s(h_s: float, D: int, K: int) -> float:
    """``T_d = h (D (K + 1) / 2 + 1/2)`` (s): FIR centre to the centre of the held force's interval."""
    return h_s * (D * (K + 1) / 2.0 + 0.5)


def crossover_rad_s(bandwidth_rad_s: float, delay_s: float) -> float:
    """Crossover ``omega_c`` of ``L = omega_c e^{-s T_d} / s`` whose closed loop has its -3 dB point at
    ``bandwidth_rad_s``: ``omega_b (sqrt(1 + sin^2 x) - sin x)``, ``x = omega_b T_d`` (rad/s)."""
    x = math.sin(bandwidth_rad_s * delay_s)
    return bandwidth_rad_s * (math.sqrt(1.0 + x * x) - x)


def design_gains(model, w_rad_s: float, phi_ref0_rad: float, phi_force_rad: float, amp_m: float,
                 bandwidth_hz: float, integral_ratio: float, h_s: float, D: int, K: int) -> FtrGains:
    """The PI gains of one axis for ``bandwidth_hz`` (module docstring: pole cancellation + delay).

    Parameters
    ----------
    model : GyroModel
    w_rad_s : float
        Drive (carrier) frequency (rad/s).
    phi_ref0_rad : float
        Designed demodulation reference phase ``phi_I0`` (rad, without a phase error).
    phi_force_rad : float
        The electronics' Coriolis force phase ``phi_F`` (rad, with the phase error).
    amp_m : float
        Drive amplitude ``a_d`` (m).
    bandwidth_hz, integral_ratio : float
        ``ftr_bandwidth_hz`` (Hz), ``ftr_integral_ratio``.
    h_s, D, K
        Internal step (s), samples per interval, FIR length in intervals.
    """
    Z = model.K(0.0) - w_rad_s**2 * model.M + 1j * w_rad_s * (model.C + model.G(0.0))
    h_ss = Z[DRIVE, DRIVE] / (Z[0, 0] * Z[1, 1] - Z[0, 1] * Z[1, 0])
    g = 1.0 / (2j * model.mass_kg[SENSE] * w_rad_s + model.damping_n_s_m[SENSE])
    a = g / h_ss
    t_d = loop_delay_s(h_s, D, K)
    wc = crossover_rad_s(2 * math.pi * bandwidth_hz, t_d)
    kp = wc / g * np.exp(1j * phi_ref0_rad)
    return FtrGains(kp=complex(kp), ki=complex(integral_ratio * kp * a), t_mid_s=h_s * D,
                    readout_rot=complex(np.exp(-1j * phi_force_rad)), omega_c_rad_s=wc, delay_s=t_d,
                    scale_n_per_rad_s=float(2 * model.coriolis_kg * w_rad_s * amp_m), pole_rad_s=complex(a))


def check_bandwidth(bandwidth_hz: float, f_mid_hz: float, delay_s: float) -> None:
    """``ftr_bandwidth_hz`` must leave the digital loop a phase margin: ``omega_b T_d <= 0.5`` rad."""
    lim = 0.5 / (2 * math.pi * delay_s)
    if bandwidth_hz > lim:
        raise ParameterError("ftr_bandwidth_hz", bandwidth_hz,
                             f"must be <= {lim:.4g} Hz at this mid rate ({f_mid_hz:g} Hz): the loop delay "
                             f"{delay_s * 1e6:.1f} us would leave too little phase margin; raise mid_rate_factor "
                             "or output_rate_hz")


def ftr_layout(K: int, n_iir: int, tone: bool) -> dict:
    """Row and column layout of :func:`ftr_period_maps` (a fresh dict of the cached one; :func:`_layout`)."""
    return dict(_layout(int(K), int(n_iir), bool(tone)))


@functools.lru_cache(maxsize=16)
def _layout(K: int, n_iir: int, tone: bool) -> dict:
    """Row and column layout of :func:`ftr_period_maps`.

    Columns (real inputs): ``s`` (4), ``Re F~, Im F~``, ``f_c`` (2), the tone ``(Re V, Im V)`` if any,
    then the complex carried states ``(z~, G~, c~_0 .. c~_{K-2})`` as all real parts then all imaginary
    parts (``2 nc``), then ``6 R`` noise normals. Rows (complex): ``s`` (4), the carried states (``nc``),
    the LPF head (``n_iir + 1``). In real form (``s``, real parts, imaginary parts) the state rows
    line up with the state columns.
    """
    nc = 2 + (K - 1)
    c0 = 8 + (2 if tone else 0)
    n_det = c0 + 2 * nc
    nq = nc + n_iir + 1
    state_cols = np.r_[0:4, c0:c0 + 2 * nc]
    state_rows_real = np.r_[0:4, 4:4 + nc, 4 + nq:4 + nq + nc]
    return {"nc": nc, "c0": c0, "n_det": n_det, "nq": nq, "n_state": 4 + 2 * nc, "state_cols": state_cols,
            "state_rows_real": state_rows_real, "head_re": np.r_[4 + nc:4 + nq],
            "head_im": np.r_[4 + nq + nc:4 + 2 * nq]}


def _cmul(alpha: complex, pair):
    """``alpha * (re + i im)`` as a (re, im) pair (``alpha`` a constant)."""
    re, im = pair
    return alpha.real * re - alpha.imag * im, alpha.real * im + alpha.imag * re


def _pmul(a, b):
    """``a b`` of two (re, im) pairs, each part analytic in the rate and the NCO frequency."""
    return a[0] * b[0] - a[1] * b[1], a[0] * b[1] + a[1] * b[0]


def _controller(gains: FtrGains, cj, z):
    """One mid-rate step of the loop on (re, im) rows: ``z += T c``, ``G = -(K_p c + K_i z)``, and the rate
    channel's input ``r = -G e^{-i phi_F}`` (the LPF head sums it after the pass). Returns ``(z, G, r)``."""
    z = (z[0] + gains.t_mid_s * cj[0], z[1] + gains.t_mid_s * cj[1])
    p1, p2 = _cmul(gains.kp, cj), _cmul(gains.ki, z)
    G = (-(p1[0] + p2[0]), -(p1[1] + p2[1]))
    return z, G, _cmul(-gains.readout_rot, G)


def _interval_constants(tau_step, kh, fir_blocks, rot_ref, R: int, n_in: int, n_det: int, kappa: float,
                        sigma_pick_m: float):
    """Per interval ``j``: ``(cos, sin)(w tau_j)``, the pair of ``rot_ref e^{-i w tau_j}`` and the FIR's
    constant inputs (feedthrough ``kappa F~`` and the pickoff noise, ``al A + beta_b conj(A)``) as pairs
    ``(R, K, n_in)``; every pair analytic in ``w``."""
    js = np.arange(R)
    cs, sn = np.cos(tau_step * js), np.sin(tau_step * js)
    rho = _cmul(rot_ref, (cs, -sn))
    ph2 = 2.0 * (kh[None, :] + tau_step * js[:, None])  # (R, D)
    br, bi = _cmul(0.5 * rot_ref, (np.cos(ph2) @ fir_blocks.T, -(np.sin(ph2) @ fir_blocks.T)))  # (R, K)
    al = 0.5 * rot_ref * fir_blocks.sum(axis=1)  # (K,)
    a_re = np.zeros((R, n_in))
    a_im = np.zeros((R, n_in))
    a_re[:, 4] = a_im[:, 5] = kappa  # kappa (Re F~ + i Im F~)
    a_re[js, n_det + 4 * R + 2 * js] = sigma_pick_m
    a_im[js, n_det + 4 * R + 2 * js + 1] = sigma_pick_m
    k_re = ((al.real[None] + br)[:, :, None] * a_re[:, None] + (bi - al.imag[None])[:, :, None] * a_im[:, None])
    k_im = ((al.imag[None] + bi)[:, :, None] * a_re[:, None] + (al.real[None] - br)[:, :, None] * a_im[:, None])
    return cs, sn, rho, k_re, k_im


def ftr_period_maps(model, omegas, w_rad_s: float, h_s: float, D: int, R: int, fir_blocks: np.ndarray,
                    gam: np.ndarray, g_out: np.ndarray, phi_ref_rad: float, sigma_force_n, sigma_pick_m: float,
                    gains: FtrGains, *, feedthrough_m_per_n: float = 0.0, tone=None) -> np.ndarray:
    """Exact FTR period maps at each rate of ``omegas`` (N,), complex allowed (module docstring).

    Parameters as :func:`gyro_sim.emulator.period_map_fast.fast_period_maps`, plus ``gains``.

    Returns
    -------
    ndarray (N, 4 + nc + n_iir + 1, n_det + 6 R), complex
        Layout of :func:`ftr_layout`; the head rows lack the factor ``e^{-i theta_k}``.
    """
    om = np.atleast_1d(np.asarray(omegas))
    N = len(om)
    K = fir_blocks.shape[0]
    n_iir = gam.shape[1]
    lay = ftr_layout(K, n_iir, tone is not None)
    nc, c0, n_det = lay["nc"], lay["c0"], lay["n_det"]
    n_in = n_det + 6 * R
    w, h = complex(w_rad_s), float(h_s)  # complex w: the NCO-frequency series (every pair analytic in w)
    if w.imag == 0.0:
        w = w.real
    # real rates and frequency (an exact map): every pair is real, the pass runs in real arithmetic
    dt = float if isinstance(w, float) and not np.any(np.imag(om)) else complex
    Aug = _generator(model, om, w, tone)
    if dt is float:
        Aug = Aug.real
    na = Aug.shape[1]
    E_h, E_D = _expm_balanced(Aug, model, (h, h * D))
    e_p = np.zeros((N, na), dtype=complex)
    e_p[:, 1] = 1.0
    P = _row_powers(e_p, E_h, D)  # (N, D, na): rows [e^{A i h}]_{p,:}, real on the real axis
    if dt is float:
        P = P.real
    kh = w * h * np.arange(D)
    # constant FIR x mixer weights kappa = h_b e^{-i w k h} as the pair (Re, Im) continued analytically in w
    W_re = np.einsum("bi,nij->nbj", fir_blocks * np.cos(kh)[None, :], P)
    W_im = np.einsum("bi,nij->nbj", -fir_blocks * np.sin(kh)[None, :], P)
    rot_ref = 2.0 * np.exp(-1j * phi_ref_rad)
    sig_d, sig_s = (float(x) for x in np.asarray(sigma_force_n, dtype=float))
    tau_step = w * h * D
    cs, sn, rho, k_re, k_im = _interval_constants(tau_step, kh, fir_blocks, rot_ref, R, n_in, n_det,
                                                  float(feedthrough_m_per_n), float(sigma_pick_m))
    if dt is float:
        cs, sn, rho, k_re, k_im = (np.real(x) for x in (cs, sn, rho, k_re, k_im))

    def unit(col, val=1.0):
        v = np.zeros((N, n_in), dtype=dt)
        v[:, col] = val
        return v

    def cstate(q):  # the complex carried input q as a (re, im) pair of rows
        return unit(c0 + q), unit(c0 + nc + q)

    X = np.zeros((N, na, n_in), dtype=dt)
    X[:, np.arange(4), np.arange(4)] = 1.0
    X[:, 8, 6] = X[:, 9, 7] = 1.0  # f_c
    if tone is not None:
        X[:, 10, 8] = X[:, 11, 9] = 1.0  # the tone's phasor at the period start
    z = cstate(0)
    G = cstate(1)
    c_re = np.zeros((N, R + K - 1, n_in), dtype=dt)
    c_im = np.zeros_like(c_re)
    for m in range(K - 1):
        c_re[:, m], c_im[:, m] = cstate(2 + m)
    r_re = np.empty((R, N, n_in), dtype=dt)  # the rate channel's input of every mid-rate point
    r_im = np.empty_like(r_re)
    for j in range(R):
        cj, sj = cs[j], sn[j]
        nd, ns = n_det + 2 * j, n_det + 2 * R + 2 * j  # the interval's drive and sense noise columns
        # the phasor states reset to rot(w tau_j) (F~ + drive noise) and rot(w tau_j) (G + sense noise)
        X[:, 4:6] = 0.0
        X[:, 4, 4], X[:, 4, 5], X[:, 5, 4], X[:, 5, 5] = cj, -sj, sj, cj
        X[:, 4, nd], X[:, 4, nd + 1], X[:, 5, nd], X[:, 5, nd + 1] = cj * sig_d, -sj * sig_d, sj * sig_d, cj * sig_d
        X[:, 6] = cj * G[0] - sj * G[1]
        X[:, 7] = sj * G[0] + cj * G[1]
        X[:, 6, ns] += cj * sig_s
        X[:, 6, ns + 1] -= sj * sig_s
        X[:, 7, ns] += sj * sig_s
        X[:, 7, ns + 1] += cj * sig_s
        dr, di = _pmul((rho[0][j], rho[1][j]), (W_re @ X, W_im @ X))  # (N, K, n_in): every block at once
        m_out = j + K - 1 - np.arange(K)  # block b feeds the output j + K - 1 - b
        c_re[:, m_out] += dr + k_re[j][None]
        c_im[:, m_out] += di + k_im[j][None]
        # mid-rate point j: c_j is complete -> integrator, force for interval j + 1, rate channel input
        z, G, (r_re[j], r_im[j]) = _controller(gains, (c_re[:, j], c_im[:, j]), z)
        X = E_D @ X
    head_re, head_im = (np.concatenate([np.einsum("jk,jnc->nkc", gam[:R], r),  # the LPF head: sum_j (gam_j, g_j) r_j
                                        np.einsum("j,jnc->nc", g_out[:R], r)[:, None]], axis=1) for r in (r_re, r_im))
    out = np.empty((N, 4 + lay["nq"], n_in), dtype=complex)
    out[:, 0:4] = X[:, 0:4]
    nxt = (np.cos(tau_step * R), np.sin(tau_step * R))  # e^{i w T}: into the next period's frame
    for q, pair in enumerate([z, G] + [(c_re[:, R + m], c_im[:, R + m]) for m in range(K - 1)]):
        re, im = _pmul(nxt, pair)
        out[:, 4 + q] = re + 1j * im
    out[:, 4 + nc:] = head_re + 1j * head_im
    return out
