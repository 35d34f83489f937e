"""Bias and scale factor against temperature from a recording (issue 17, item 7), against a second method.

A noise-free ``gyro-sim simulate`` run with a 295..305 K ramp and a staircase of rates is analysed;
the fitted scale-factor temperature coefficient must equal the one from the emulator held at fixed
temperatures (+-1 rad/s after settling at 295 K and 305 K, a direct steady-state measurement):
within the reported 95 % interval plus 5 % of the value (the interval is the fit's, the 5 % the
curvature of SF(T) over +-5 K); the report draws temperature.png. A run without temperature or
acceleration has no such section.
"""
from __future__ import annotations

import json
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
    res = analyze(run, out_dir=tmp_path / "an", make_plots=True)
    env = res["environment"]
    assert env["temperature_range_k"][0] < 296 and env["temperature_range_k"][1] > 304
    # the plot of bias and scale factor against temperature, listed in report.json
    assert json.loads((tmp_path / "an" / "report.json").read_text())["plots"]["temperature"] == "temperature.png"
    assert (tmp_path / "an" / "temperature.png").stat().st_size > 10_000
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


def test_g_sensitivity_of_a_namespaced_recording(tmp_path):
    """A node under ``/robot1`` records ``/robot1/imu`` and ``/robot1/gyro_sim/linear_acceleration`` (and a
    second robot's truth is in the file too): the fit finds robot1's truth without options.

    Synthetic, written by the project's own writer: ``y = b + g a_y + e`` at 400 Hz for 10 s, ``a_y``
    stepping over -9.81, 0, +9.81 m/s^2 every 0.5 s, ``a_z = 9.81`` fixed, white ``e`` of ``sigma =
    1e-3`` rad/s. Independent check: the OLS standard error of ``g`` for white noise is ``sigma /
    sqrt(sum (a_y - mean)^2)`` (2.0e-6 here); the fit's sandwich interval must be that within 30 %
    (its relative spread over 100 blocks is ~ 1 / sqrt(2 * 100) = 7 %: 4 sigma), and the estimate
    within 2.5 of its 95 % half-widths (5 sigma) of the true ``g``.
    """
    from gyro_sim import mcap as rec
    from gyro_sim.analysis.accel_report import _truth
    from gyro_sim.analysis.environment_fit import environment_fit
    from gyro_sim.analysis.loading import load_run, namespaced_topic

    n, fs, g, b, sigma = 4000, 400.0, 2e-4, 1e-3, 1e-3
    st = (1 + np.arange(n)) * int(1e9 / fs)
    a = np.zeros((n, 3))
    a[:, 1] = 9.81 * ((np.arange(n) // 200) % 3 - 1)
    a[:, 2] = 9.81
    w = np.zeros((n, 3))
    w[:, 0] = b + g * a[:, 1] + sigma * np.random.default_rng(3).standard_normal(n)
    run = tmp_path / "ns.mcap"
    with rec.McapRecorder(run) as r:
        r.write_imu_batch(st, w, np.zeros(9), topic="/robot1/imu")
        r.write_vector3_stamped_batch("/robot1" + rec.TOPIC_LINEAR_ACCELERATION, st, a)
        r.write_vector3_stamped_batch("/robot2" + rec.TOPIC_LINEAR_ACCELERATION, st, -a)
    data = load_run(run, reference_topic="none")
    assert data.imu_topic == "/robot1/imu"
    assert namespaced_topic(data.topics, rec.TOPIC_LINEAR_ACCELERATION, data.imu_topic) == \
        "/robot1/gyro_sim/linear_acceleration"
    assert namespaced_topic(data.topics, rec.TOPIC_LINEAR_ACCELERATION) is None  # two: not guessed
    assert np.array_equal(_truth(data), a)  # the accelerometer report reads the same truth
    env = environment_fit(data, margin_s=0.0)
    gs = env["axes"]["x"]["g_sensitivity_rad_s_per_m_s2"]
    got, ci = gs["y"]
    se = sigma / np.sqrt(np.sum((a[:, 1] - a[:, 1].mean()) ** 2))
    assert 0.7 < ci / (1.959963984540054 * se) < 1.3, (ci, se)
    assert abs(got - g) <= 2.5 * ci, (got, ci, g)
    assert gs["z"] == gs["x"] == "not resolved (no variation)"
