"""Where the errors come from: each real-device error's size for a device, as the README tabulates it.

Every entry is the exact steady state of :mod:`gyro_sim.emulator.error_sources` (the tests check it
against emulated runs within 1-2 %): the rate-channel bias and quadrature each imperfection adds on
its own, the scale-factor change, and the drift over a temperature step at the emulator's calibrated
electronics. ``python -m gyro_sim.runs.error_budget`` prints the README's table for the Table-1
device at 1 Pa and 1 atm (physical damping, open loop).
"""
from __future__ import annotations

import argparse
import math

from gyro_sim.emulator import EmulatorConfig, GyroEmulator
from gyro_sim.emulator.error_sources import steady_channels
from gyro_sim.physics.params import DeviceParams

__all__ = ["error_budget", "PLAUSIBLE", "markdown_table"]

#: the README's plausible imperfections: skew (rad), phase error (rad), feedthrough (F), dT (K), g (m/s^2)
PLAUSIBLE = {"skew_rad": math.radians(0.01), "phase_rad": 1e-3, "feedthrough_f": 1e-15, "dT_k": 40.0,
             "g_m_s2": 9.80665}


def _emu(base: dict, **changes):
    cfg = EmulatorConfig.make(n_axes=1, noise="off", **{**base, **changes})
    return GyroEmulator(cfg, seed=0)


def _drift(emu, dT: float) -> tuple:
    """Bias (rad/s) and scale-factor (relative) change of ``emu`` at ``T0 + dT``, electronics as calibrated."""
    real = emu._real
    T0 = float(emu.config.temperature_k)
    m0, m1 = emu.models[0], real.exact_model(0, T0 + dT)
    b0, b1 = steady_channels(emu, 0, m0)[0], steady_channels(emu, 0, m1)[0]
    sf = [(steady_channels(emu, 0, m, 0.1)[0] - steady_channels(emu, 0, m, -0.1)[0]) / 0.2 for m in (m0, m1)]
    return b1 - b0, sf[1] / sf[0] - 1.0


def error_budget(base: dict | None = None, plausible: dict | None = None) -> dict:
    """Each error's size for the device of ``base`` (EmulatorConfig fields; 1 axis, noise off).

    Returns
    -------
    dict
        ``quadrature_rad_s`` (the Q channel at ``skew``), ``phase_bias_rad_s`` and
        ``phase_scale_factor`` (``phase`` with that quadrature), ``feedthrough_rate_rad_s`` and
        ``feedthrough_quadrature_rad_s`` (``C_ft``), ``drift_bias_rad_s`` and ``drift_scale_factor``
        ``{+dT, -dT}`` of the device with all three imperfections (open loop and closed loop),
        ``g_bias_rad_s`` (1 g along the sense plane and along the drive plane, same device),
        ``vibration_rate_rad_s`` (1 g tone at the drive frequency along the sense plane),
        ``q_drive``, ``arw_rad_s_rthz``.
    """
    base = dict(base or {})
    pl = {**PLAUSIBLE, **(plausible or {})}
    skew = DeviceParams(cross_section_skew_rad=pl["skew_rad"])
    out = {}
    e_skew = _emu(base, device=skew)
    out["quadrature_rad_s"] = float(e_skew.figures()["quadrature_rate_equivalent_rad_s"][0])
    e_phase = _emu(base, device=skew, demod_phase_error_rad=pl["phase_rad"])
    out["phase_bias_rad_s"] = steady_channels(e_phase, 0, e_phase.models[0])[0] - \
        steady_channels(e_skew, 0, e_skew.models[0])[0]
    out["phase_scale_factor"] = math.cos(pl["phase_rad"])
    e_ft = _emu(base, feedthrough_capacitance_f=pl["feedthrough_f"])
    f = e_ft.figures()
    out["feedthrough_rate_rad_s"] = float(f["feedthrough_rate_equivalent_rad_s"][0])
    out["feedthrough_quadrature_rad_s"] = float(f["feedthrough_quadrature_equivalent_rad_s"][0])
    every = dict(device=skew, demod_phase_error_rad=pl["phase_rad"], feedthrough_capacitance_f=pl["feedthrough_f"])
    for mode in ("open_loop", "closed_loop"):
        e_all = _emu(base, drive_mode=mode, **every)
        for sgn in (+1, -1):
            db, dsf = _drift(e_all, sgn * pl["dT_k"])
            out[f"drift_bias_rad_s_{mode}_{'+' if sgn > 0 else '-'}"] = db
            out[f"drift_scale_factor_{mode}_{'+' if sgn > 0 else '-'}"] = dsf
        if mode == "open_loop":
            sens = e_all.figures()["bias_g_sensitivity_rad_s_per_m_s2"][0]
            out["g_bias_sense_rad_s"] = float(sens[1] * pl["g_m_s2"])
            out["g_bias_drive_rad_s"] = float(sens[2] * pl["g_m_s2"])
            out["q_drive"] = float(e_all.q_drive[0])
    e_vib = _emu(base, vibration_m_s2=pl["g_m_s2"], vibration_axis="y")
    out["vibration_rate_rad_s"] = float(e_vib.figures()["vibration_rate_error_rad_s"][0])
    noisy = GyroEmulator(EmulatorConfig.make(n_axes=1, **base), seed=0, _calibrate=False)
    out["arw_rad_s_rthz"] = float(noisy.figures()["arw_physical_rad_s_rthz"][0])
    return out


def markdown_table(columns: dict) -> str:
    """The README's table from ``{column title: error_budget(...)}``."""
    rows = [
        ("quadrature, skew 0.01 deg (Q channel)", "quadrature_rad_s", "rad/s"),
        ("phase error 1 mrad: bias (with that quadrature)", "phase_bias_rad_s", "rad/s"),
        ("phase error 1 mrad: scale factor", "phase_scale_factor", "x"),
        ("feedthrough 1 fF: rate channel", "feedthrough_rate_rad_s", "rad/s"),
        ("feedthrough 1 fF: Q channel", "feedthrough_quadrature_rad_s", "rad/s"),
        ("+40 K, all three, open loop: bias / scale factor", ("drift_bias_rad_s_open_loop_+",
                                                             "drift_scale_factor_open_loop_+"), "rad/s, rel."),
        ("-40 K, all three, open loop: bias / scale factor", ("drift_bias_rad_s_open_loop_-",
                                                             "drift_scale_factor_open_loop_-"), "rad/s, rel."),
        ("+40 K, all three, closed loop: bias / scale factor", ("drift_bias_rad_s_closed_loop_+",
                                                               "drift_scale_factor_closed_loop_+"), "rad/s, rel."),
        ("-40 K, all three, closed loop: bias / scale factor", ("drift_bias_rad_s_closed_loop_-",
                                                               "drift_scale_factor_closed_loop_-"), "rad/s, rel."),
        ("1 g quasi-static along the sense plane: bias (all three)", "g_bias_sense_rad_s", "rad/s"),
        ("1 g quasi-static along the drive plane: bias (all three)", "g_bias_drive_rad_s", "rad/s"),
        ("1 g tone at the drive frequency, sense plane: rate error", "vibration_rate_rad_s", "rad/s"),
        ("Q (drive), physical damping", "q_drive", "-"),
        ("physical ARW", "arw_rad_s_rthz", "rad/s/sqrt(Hz)"),
    ]
    titles = list(columns)
    lines = ["| effect | unit | " + " | ".join(titles) + " |", "|---|---|" + "---|" * len(titles)]
    for label, key, unit in rows:
        cells = []
        for t in titles:
            d = columns[t]
            if isinstance(key, tuple):
                cells.append(f"{d[key[0]]:+.3g} / {d[key[1]]:+.2e}")
            else:
                cells.append(f"{d[key]:.4g}" if key != "phase_scale_factor" else f"{d[key]:.7f}")
        lines.append(f"| {label} | {unit} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--pressures-pa", type=float, nargs="+", default=[1.0, 101325.0])
    args = ap.parse_args(argv)
    cols = {f"{p:g} Pa": error_budget(dict(damping_model="physical", package_pressure_pa=p))
            for p in args.pressures_pa}
    print(markdown_table(cols))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
