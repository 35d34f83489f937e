r"""How large each real-device error is: closed forms and the exact steady state, for ``figures()`` and the README.

Steady state
------------
Noise-free, at a held rate ``Omega`` and after the transients, the sense pickoff carries the
phasor (against the carrier ``e^{i theta}``)

.. math::  p = H_{sd}(w; \Omega) F_0 + \kappa F_0 ,

``H`` the exact coupled receptance of the model (:meth:`~gyro_sim.physics.dynamics.GyroModel.frequency_response`,
full 2x2 ``K``), ``F_0`` the drive force and ``kappa F_0`` the feedthrough
(:mod:`gyro_sim.emulator.real_device`). The FIR and the LPF have unit DC gain, so the rate and
quadrature channels settle at ``SF Re(p e^{-i phi_ref})`` and ``-SF Im(p e^{-i phi_ref})`` with the
emulator's calibrated scale factor ``SF`` and reference ``phi_ref`` (phase error included). Open loop:
``w`` is the fixed drive frequency, ``F_0 = (dF/dV_AC) V_AC``. Closed loop: the PLL holds the drive
displacement at -90 deg, ``arg H_dd(w) = -pi/2`` (solved by Newton's method), and the AGC holds
``|H_dd| F_0 = a*``. (The pickoff's ``2 w`` image and the static displacement leak through the FIR's
-80 dB as a ripple of zero mean.) :func:`steady_channels` evaluates this for any model, so a
temperature, a g-load or an error's size turns into a bias and a scale factor without a run; the
tests check it against emulated runs.

Closed forms (PHYSICS-NOTES)
----------------------------
* quadrature: the channel in phase with the drive displacement reads ``-Omega_q``,
  ``Omega_q = k_vw / (2 gamma_c w_d)`` (:mod:`gyro_sim.physics.cross_section`);
* phase error ``phi``: bias ``Omega_q sin(phi)``, scale factor ``cos(phi)``;
* feedthrough: the sense displacement ``x_ft = C_ft V_AC / (V_s dC/dp)``, read as the rate
  ``SF Re(x_ft e^{-i phi_ref})`` (exact: it is in phase with the drive force);
* vibration in the sense plane at the drive frequency: a force ``-b_s A`` like the Coriolis
  force, rate error ``b_s A / (2 gamma_c w_d a_d)``, ``b_s = int m phi + M phi_c``; far from the
  drive frequency it leaves no DC.
"""
from __future__ import annotations

import numpy as np

from gyro_sim.emulator.environment import tone_planes
from gyro_sim.emulator.operating_point import accelerated_model
from gyro_sim.physics.cross_section import quadrature_rate_equivalent_rad_s
from gyro_sim.physics.dynamics import DRIVE, SENSE

__all__ = ["steady_channels", "error_figures", "G_STEP_M_S2"]

#: specific-force step of the g-sensitivity's central difference (m/s^2): the bias is linear in A to
#: ~(dx/g) ~ 1e-4 per g, so the difference quotient is the slope at 0 to that
G_STEP_M_S2 = 1.0


def _lock_frequency(model, w0: float, omega: float) -> float:
    """The NCO frequency at which ``arg H_dd(w; Omega) = -pi/2`` (Newton on ``Re H_dd = 0``)."""
    w = float(w0)
    for _ in range(30):
        h = model.frequency_response(w, omega)[0, DRIVE, DRIVE]
        dw = 1e-7 * w
        dh = (model.frequency_response(w + dw, omega)[0, DRIVE, DRIVE] - h) / dw
        step = h.real / dh.real
        w -= step
        if abs(step) < 1e-13 * w:
            break
    return w


def steady_channels(emu, i: int, model, omega_rad_s: float = 0.0, kappa: float | None = None):
    """Noise-free settled ``(rate_i, quadrature)`` (rad/s) of axis ``i`` if its device were ``model``
    (module docstring); ``kappa``: the feedthrough (m/N), default the model's."""
    real = emu._real
    k = real.kappa_m_per_n(model) if kappa is None else kappa
    if emu._closed:
        w = _lock_frequency(model, float(model.natural_frequencies_rad_s()[DRIVE]), omega_rad_s)
        H = model.frequency_response(w, omega_rad_s)[0]
        f0 = emu.drive_target_m / abs(H[DRIVE, DRIVE])
    else:
        w = float(emu.w_drive_nominal[i])
        H = model.frequency_response(w, omega_rad_s)[0]
        f0 = model.drive_force_per_vac_n_v * emu.v_ac_v
    bb = (H[SENSE, DRIVE] * f0 + k * f0) * np.exp(-1j * emu.phi_ref[i])
    return float(emu.scale_factor[i] * bb.real), float(-emu.scale_factor[i] * bb.imag)


def _slope(emu, i, model, d_om=0.1):
    hi = steady_channels(emu, i, model, d_om)[0]
    lo = steady_channels(emu, i, model, -d_om)[0]
    return (hi - lo) / (2 * d_om)


def _g_sensitivity(emu, i, model) -> np.ndarray:
    """d(bias)/dA along each body axis (rad/s per m/s^2): central difference of the steady bias."""
    out = np.zeros(3)
    for j in range(3):
        e = np.zeros(3)
        e[j] = G_STEP_M_S2
        planes = np.array([e[(i + 2) % 3], e[(i + 1) % 3]])  # (drive, sense) of device i
        if not planes.any():
            continue  # the axial component bends nothing
        hi = steady_channels(emu, i, accelerated_model(model, planes))[0]
        lo = steady_channels(emu, i, accelerated_model(model, -planes))[0]
        out[j] = (hi - lo) / (2 * G_STEP_M_S2)
    return out


def _thermal(real, i: int) -> tuple:
    """Bias (rad/s per K), scale factor (1/K) and drive, sense frequency (1/K) temperature coefficients
    of axis ``i`` at its temperature, from exact models at +-0.5 K (the electronics as calibrated)."""
    emu = real.emu
    T = float(emu.config.temperature_k)
    if T <= 0.5:
        return np.nan, np.nan, np.full(2, np.nan)
    lo, hi = real.exact_model(i, T - 0.5), real.exact_model(i, T + 0.5)
    bias = steady_channels(emu, i, hi)[0] - steady_channels(emu, i, lo)[0]
    sf0 = _slope(emu, i, emu.models[i])
    sf = (_slope(emu, i, hi) - _slope(emu, i, lo)) / sf0
    tcf = hi.natural_frequencies_hz() / lo.natural_frequencies_hz() - 1.0
    return bias, sf, tcf


def error_figures(real) -> dict:
    """The ``figures()`` entries of the real-device errors (SI, units in keys, arrays per axis)."""
    emu = real.emu
    cfg = emu.config
    a = emu.n_axes
    models = real.base_models
    w = emu.w_drive_nominal
    kvw = np.array([m.stiffness_coupling_n_m for m in models])
    q_eq = np.array([quadrature_rate_equivalent_rad_s(kvw[i], models[i].coriolis_kg, w[i]) for i in range(a)])
    phi = real.phase_error_rad
    f0 = np.array([steady_force(emu, i, m) for i, m in enumerate(models)])
    x_ft = real.kappa * f0
    ft = x_ft * np.exp(-1j * emu.phi_ref)
    steady = [steady_channels(emu, i, m) for i, m in enumerate(models)]
    thermal = [_thermal(real, i) for i in range(a)]
    fig = {
        "cross_section_skew_rad": cfg.device.cross_section_skew_rad,
        "cross_stiffness_n_m": kvw,
        "quadrature_rate_equivalent_rad_s": q_eq,
        "demod_phase_error_rad": phi,
        "phase_error_bias_rad_s": -q_eq * np.sin(phi),
        "phase_error_scale_factor": np.cos(phi),
        "feedthrough_capacitance_f": real.c_ft_f,
        "feedthrough_displacement_m": x_ft,
        "feedthrough_rate_equivalent_rad_s": emu.scale_factor * ft.real,
        "feedthrough_quadrature_equivalent_rad_s": -emu.scale_factor * ft.imag,
        "zero_rate_bias_rad_s": np.array([s[0] for s in steady]),
        "zero_rate_quadrature_rad_s": np.array([s[1] for s in steady]),
        "bias_g_sensitivity_rad_s_per_m_s2": np.array([_g_sensitivity(emu, i, m) for i, m in enumerate(models)]),
        "bias_temperature_coefficient_rad_s_per_k": np.array([t[0] for t in thermal]),
        "scale_factor_temperature_coefficient_per_k": np.array([t[1] for t in thermal]),
        "frequency_temperature_coefficient_per_k": np.array([t[2] for t in thermal]),
        "thermal_time_constant_s": cfg.thermal_time_constant_s,
        "temperature_tol_k": cfg.temperature_tol_k,
        "acceleration_tol_m_s2": cfg.acceleration_tol_m_s2,
        "vibration_m_s2": cfg.vibration_m_s2,
        "vibration_frequency_hz": None if real.tone is None else real.tone[0] / (2 * np.pi),
        "vibration_axis": cfg.vibration_axis,
        "vibration_rate_error_rad_s": _vibration_closed_form(emu, models),
    }
    return fig


def steady_force(emu, i: int, model) -> float:
    """The settled drive force amplitude of axis ``i`` (N): ``(dF/dV_AC) V_AC`` open loop, the AGC's
    ``a* / |H_dd(w_lock)|`` closed loop."""
    if emu._closed:
        wl = _lock_frequency(model, float(model.natural_frequencies_rad_s()[DRIVE]), 0.0)
        return float(emu.drive_target_m / abs(model.frequency_response(wl, 0.0)[0, DRIVE, DRIVE]))
    return float(model.drive_force_per_vac_n_v * emu.v_ac_v)


def _vibration_closed_form(emu, models) -> np.ndarray:
    """``b_s A_s / (2 gamma_c w_d a_d)`` of the configured tone's sense-plane share (rad/s), per axis."""
    cfg = emu.config
    share = tone_planes(cfg.vibration_axis, emu.n_axes)[:, 1]
    b = np.array([m.inertial_coupling_kg[SENSE] for m in models])
    cor = np.array([m.coriolis_kg for m in models])
    return share * b * cfg.vibration_m_s2 / (2 * cor * emu.w_drive_nominal * emu.drive_amplitude_m)
