"""Bias and scale factor against temperature from a recording (issue 17, item 7), against a second method.

A noise-free ``gyro-sim simulate`` run with a 295..305 K ramp and a staircase of rates is analysed;
the fitted scale-factor temperature coefficient must equal the one from the emulator held at fixed
temperatures (+-1 rad/s after settling at 295 K and 305 K, a direct steady-state measurement):
within the reported 95 % interval plus 5 % of the value (the interval is the fit's, the 5 % the
curvature of SF(T) over +-5 K). A run without temperature or acceleration has no such section.
"""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np

from gyro_sim.analysis.report import analyze
from gyro_sim.emulator import EmulatorConfig, GyroEmulator

GYRO_SIM = Path(sys.executable).parent / "gyro-sim"


def _steady_sf(T_k: float) -> float:
    emu = GyroEmulator(EmulatorConfig.make(n_axes=1, noise="off"), seed=0)
    n = 400
    out = {}
    for w in (1.0, -1.0):
        y = emu.run(np.full((n, 1), w), temperature_k=np.full(n, T_k)).rate_rad_s[-100:, 0]
        out[w] = y.mean()
    return (out[1.0] - out[-1.0]) / 2


def test_scale_factor_temperature_coefficient_matches_the_steady_state(tmp_path):
    t = np.arange(0, 40, 0.5)
    w = np.tile([0.0, 1.0, -1.0, 2.0], len(t) // 4 + 1)[:len(t)]
    csv = tmp_path / "p.csv"
    csv.write_text("t_s,wx,wy,wz\n" + "".join(f"{a},{b},0,0\n" for a, b in zip(t, w, strict=True)))
    run = tmp_path / "run.mcap"
    subprocess.run([str(GYRO_SIM), "simulate", "--profile", str(csv), "--duration", "40", "--axes", "1",
                    "--temperature-ramp", "295:305", "--noise", "off", "--out", str(run), "--quiet"], check=True)
    res = analyze(run, out_dir=None, make_plots=False)
    env = res["environment"]
    assert env["temperature_range_k"][0] < 296 and env["temperature_range_k"][1] > 304
    got, ci = env["axes"]["x"]["scale_factor_tc_per_k"]
    s295, s305 = _steady_sf(295.0), _steady_sf(305.0)
    want = (s305 - s295) / 10.0 / ((s305 + s295) / 2)
    assert abs(want) > 1e-4  # the effect is there (open-loop detuning: ~ -1e-3 /K)
    assert abs(got - want) <= ci + 0.05 * abs(want), (got, ci, want)


def test_no_environment_section_without_temperature_or_acceleration(tmp_path):
    run = tmp_path / "plain.mcap"
    subprocess.run([str(GYRO_SIM), "simulate", "--profile", "step", "--duration", "3", "--axes", "1",
                    "--noise", "off", "--out", str(run), "--quiet"], check=True)
    assert "environment" not in analyze(run, out_dir=None, make_plots=False)


def test_g_sensitivity_matches_the_device_figure(tmp_path):
    """Quasi-static g steps on a device with skew and feedthrough (the terms that make the bias feel g):
    the fitted g-sensitivity equals ``figures()['bias_g_sensitivity_rad_s_per_m_s2']`` (its closed form)
    within the fit's interval plus 2 %."""
    t = np.arange(0, 24, 0.5)
    rows = "".join(f"{a},0,0,0,0,{9.81 * ((k % 3) - 1)},{5.0 * (((k // 3) % 3) - 1)}\n" for k, a in enumerate(t))
    csv = tmp_path / "g.csv"
    csv.write_text("t_s,wx,wy,wz,ax,ay,az\n" + rows)
    run = tmp_path / "g.mcap"
    skew = float(np.radians(0.01))
    subprocess.run([str(GYRO_SIM), "simulate", "--profile", str(csv), "--duration", "24", "--axes", "1",
                    "--noise", "off", "--set", f"device.cross_section_skew_rad={skew}",
                    "--set", "feedthrough_capacitance_f=1e-15", "--out", str(run), "--quiet"], check=True)
    res = analyze(run, out_dir=None, make_plots=False)
    g = res["environment"]["axes"]["x"]["g_sensitivity_rad_s_per_m_s2"]
    cfg = EmulatorConfig.make(n_axes=1, noise="off", feedthrough_capacitance_f=1e-15)
    cfg = cfg.replace(device=cfg.device.replace(cross_section_skew_rad=skew))
    want = GyroEmulator(cfg, seed=0).figures()["bias_g_sensitivity_rad_s_per_m_s2"][0]
    for j, c in ((1, "y"), (2, "z")):
        got, ci = g[c]
        assert abs(want[j]) > 1e-3
        assert abs(got - want[j]) <= ci + 0.02 * abs(want[j]), (c, got, ci, want[j])
    assert g["x"] == "not resolved (no variation)"
