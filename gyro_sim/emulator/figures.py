"""Every configured and derived figure of a :class:`~gyro_sim.emulator.engine.GyroEmulator` (SI, units in keys).

The rate variance of the published samples integrates the rate-equivalent PSDs through the
mechanical and filter transfer (derivation in the comments below); the rest are read from the
emulator's model, operating point, validity domain and error model.
"""
from __future__ import annotations

import dataclasses as _dc

import numpy as np

from gyro_sim import __version__
from gyro_sim.emulator import dsp
from gyro_sim.emulator.readout import lpf_enbw_hz
from gyro_sim.physics.damping import MECHANISM_KEYS, PLANE_NAMES
from gyro_sim.physics.dynamics import DRIVE, SENSE

__all__ = ["compute_figures", "damping_figures", "sense_sidebands", "angular_velocity_covariance", "NUMERICAL_FLOOR_FS",
           "UNMEASURED_VARIANCE_RAD2_S2"]

#: accuracy of the integrators, as a fraction of full scale (noise-free agreement of the output-rate
#: and carrier paths, tested): the published variance never claims less than its square
NUMERICAL_FLOOR_FS = 1e-9
#: variance published for axes a 1-axis device does not measure (y, z): "huge", not 0 (REP-145:
#: all zeros would read as "covariance unknown" for the whole field) and not -1 ("no data")
UNMEASURED_VARIANCE_RAD2_S2 = 1.0e6


def angular_velocity_covariance(figures: dict) -> list:
    """Row-major 3x3 ``sensor_msgs/Imu.angular_velocity_covariance`` ((rad/s)^2) from ``figures``.

    The diagonal is ``published_variance_rad2_s2`` (the variance of the published samples,
    floored at ``(NUMERICAL_FLOOR_FS x full scale)^2`` so that ``noise='off'`` does not publish the
    all-zero "unknown" of REP-145); axes not measured get :data:`UNMEASURED_VARIANCE_RAD2_S2`.
    """
    var = np.asarray(figures["published_variance_rad2_s2"], dtype=float).reshape(-1)
    cov = [0.0] * 9
    for i in range(3):
        cov[4 * i] = float(var[i]) if i < len(var) else UNMEASURED_VARIANCE_RAD2_S2
    return cov


def compute_figures(emu) -> dict:
    """The figures dict of ``emu`` (arrays per axis)."""
    nd = emu.rate_noise_density()
    ro = emu.config.readout
    # variance of the published samples: integrate the rate-equivalent PSDs through the chain.
    # Force noise has both quadratures; the one along the Coriolis force follows the rate transfer
    # T = (h+ + conj(h-)) hl / 2, the other (h+ - conj(h-)) hl / 2, so |T|^2 + |T_perp|^2 =
    # (|h+|^2 + |h-|^2) |hl|^2 / 2. Pickoff noise only sees the LPF. Two-sided -> factor 2.
    f = np.linspace(0.0, emu.config.output_rate_hz / 2, 4001)
    hp, hm, hl = sense_sidebands(emu, f)
    mech = 0.5 * (np.abs(hp) ** 2 + np.abs(hm) ** 2) * np.abs(hl[:, None]) ** 2
    var_thermo = 2 * np.trapezoid(nd["thermomechanical"] ** 2 * mech, f, axis=0)
    var_pick = 2 * np.trapezoid(np.abs(hl) ** 2, f) * nd["pickoff"] ** 2
    var_phys = var_thermo + var_pick
    var_err = np.asarray(emu.error_model.sample_variance_rad2_s2(emu.config.output_rate_hz), dtype=float)
    bw = emu.bandwidth_hz()
    full_scale = emu.config.errors.measurement_range_rad_s or emu.rate_limit_rad_s  # rad/s
    fig = {
        "version": __version__,
        "n_axes": emu.n_axes,
        "output_rate_hz": emu.config.output_rate_hz,
        "internal_rate_hz": emu.fs_internal_hz,
        "samples_per_drive_cycle": emu.fs_internal_hz / (emu.w_drive_nominal / (2 * np.pi)),
        "mid_rate_hz": emu.f_mid_hz,
        "drive_frequency_hz": emu.w_drive_nominal / (2 * np.pi),
        "drive_resonance_hz": emu.w_drive_resonance / (2 * np.pi),
        "sense_frequency_hz": np.array([m.natural_frequencies_hz()[SENSE] for m in emu.models]),
        "mode_split_hz": np.array([m.natural_frequencies_hz()[SENSE] - m.natural_frequencies_hz()[DRIVE]
                                   for m in emu.models]),
        "v_dc_v": emu.config.v_dc_v,
        "v_dc_drive_v": emu.config.drive_bias_v,
        "v_dc_sense_v": emu.config.sense_bias_v,
        "v_ac_v": emu.v_ac_v,
        "drive_amplitude_m": emu.drive_amplitude_m,
        "drive_amplitude_over_gap": emu.drive_amplitude_m / emu.config.device.gap_m,
        "sense_amplitude_full_scale_m": emu.sense_amplitude_full_scale_m,
        "amplitude_gap_ratio": emu.amplitude_gap_ratio,
        "linearity_limit_fraction": emu.config.linearity_limit_fraction,
        "nonlinear_flag": emu.nonlinear,
        "rate_limit_rad_s": emu.rate_limit_rad_s,
        "rate_stability_limit_rad_s": emu.rate_stability_limit_rad_s,
        "rate_limit_set_by": list(emu.rate_limit_set_by),
        "pull_in_v": np.array([min(m.statics[DRIVE].pull_in_v, m.statics[SENSE].pull_in_v) for m in emu.models]),
        "pull_in_margin": np.array([min(m.summary()["drive_pull_in_margin"], m.summary()["sense_pull_in_margin"])
                                    for m in emu.models]),
        "scale_factor_rad_s_per_m": emu.scale_factor,
        "scale_factor_calibration_ratio": None if emu.calibration is None else emu.calibration["gain_ratio"],
        "reference_phase_rad": emu.phi_ref,
        "force_noise_psd_n2_hz": emu.force_psd_n2_hz,
        "pickoff_noise_m_rthz": emu.pickoff_noise_m_rthz,
        "arw_thermomechanical_rad_s_rthz": nd["thermomechanical"],
        "arw_pickoff_rad_s_rthz": nd["pickoff"],
        "arw_physical_rad_s_rthz": nd["total"],
        "lpf_cutoff_hz": ro.lpf_cutoff_hz,
        "lpf_order": ro.lpf_order,
        "lpf_enbw_hz": lpf_enbw_hz(ro.lpf_order, ro.lpf_cutoff_hz),
        "bandwidth_hz": bw,
        "rate_variance_physical_rad2_s2": var_phys,
        "rate_variance_error_model_rad2_s2": var_err,
        "rate_variance_rad2_s2": var_phys + var_err,
        "published_variance_rad2_s2": np.maximum(var_phys + var_err, (NUMERICAL_FLOOR_FS * full_scale) ** 2),
        "noise": emu.config.noise,
        "temperature_k": emu.config.temperature_k,
        "damping_model": emu.config.damping_model,
        "package_pressure_pa": emu.config.package_pressure_pa if emu.damping is not None else None,
        **damping_figures(emu),
        "drive_mode": emu.config.drive_mode,
        "fidelity": emu.fidelity,
        "seed_entropy": str(emu.seed_sequence.entropy),
    }
    fig.update(
        {f"error_model.{k}": v for k, v in emu.error_model.variance_breakdown(emu.config.output_rate_hz).items()}
    )
    fig["error_model.turn_on_bias_rad_s"] = emu.error_model.turn_on_bias_rad_s
    fig["error_model.scale_factor_error"] = emu.error_model.scale_factor_error
    fig["error_model.axis_matrix"] = emu.error_model.axis_matrix

    fig.update({f"config.errors.{k}": v for k, v in _dc.asdict(emu.config.errors).items()})
    fig.update(emu._real.figures())  # the real-device errors (gyro_sim.emulator.error_sources)
    return fig


def damping_figures(emu) -> dict:
    """``{"drive": {...}, "sense": {...}}``: each plane's Q per mechanism and in total, per axis.

    With ``damping_model='physical'`` the keys of
    :meth:`~gyro_sim.physics.damping.PlaneDamping.figures` (``q_squeeze_film``, ``q_thermoelastic``,
    ``q_anchor``, ``q_total``, the film's damping, spring, squeeze and Knudsen numbers) as arrays
    over the axes; with ``'constant_q'`` only ``q_total`` (the configured ``quality_factor``) is a
    number and the mechanisms are ``None`` (not modelled).
    """
    out = {}
    for i, plane in enumerate(PLANE_NAMES):
        if emu.damping is None:
            q = emu.q_drive if i == DRIVE else emu.q_sense
            out[plane] = {**{k: None for k in MECHANISM_KEYS}, "q_total": q.copy()}
        else:
            per_axis = [planes[i].figures() for _, planes in emu.damping]
            out[plane] = {k: np.array([f[k] for f in per_axis]) for k in per_axis[0]}
    return out


def sense_sidebands(emu, f_hz):
    """Sense receptance at ``w +- 2 pi f`` (Hz ``f``) normalised at the carrier, and the readout response.

    Returns ``h+ (n, a)``, ``h- (n, a)`` and the LPF x |FIR| magnitude-phase ``(n,)``
    (:meth:`GyroEmulator.rate_transfer` combines them).
    """
    f = np.atleast_1d(np.asarray(f_hz, dtype=float))
    ro = emu.config.readout
    b, a_ = dsp.butter_analog_ba(ro.lpf_order, 2 * np.pi * ro.lpf_cutoff_hz)  # scipy.signal.butter, analog
    hl = dsp.freqs(b, a_, 2 * np.pi * f)
    hfir = dsp.freqz(emu.demod.fir_taps, f, emu.fs_internal_hz)
    hl = hl * np.abs(hfir)  # the FIR's linear phase is a pure delay of (K D - 1) / 2 samples
    hp = np.empty((len(f), emu.n_axes), dtype=complex)
    hm = np.empty_like(hp)
    done = {}  # identical axes (the usual case) are solved once: the same inputs give the same bits
    for i, d in enumerate(emu._disc0):
        w = emu.w_drive_nominal[i]
        key = (float(w), d.model_K.tobytes(), d.model_M.tobytes(), d.model_CG.tobytes())
        if key in done:
            hp[:, i], hm[:, i] = hp[:, done[key]], hm[:, done[key]]
            continue
        done[key] = i
        h0 = d.receptance(w)[SENSE, SENSE]
        for sign, dest in ((1.0, hp), (-1.0, hm)):
            ww = (w + sign * 2 * np.pi * f)[:, None, None]
            Z = d.model_K[None] - ww**2 * d.model_M[None] + 1j * ww * d.model_CG[None]
            dest[:, i] = np.linalg.inv(Z)[:, SENSE, SENSE] / h0
    return hp, hm, hl
