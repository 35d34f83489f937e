"""Step-response analysis on noisy runs: ensemble average of the steps, SNR gates, fitted bandwidth."""
from __future__ import annotations

import math

import numpy as np
import pytest

from gyro_sim import mcap as rec
from gyro_sim.analysis import dynamics_id as dyn
from gyro_sim.analysis.loading import RunData
from gyro_sim.analysis.report import analyze_data, render_markdown
from gyro_sim.runs import profiles, synth

FS = 400.0


def _rundata(out, emu=None):
    """The run in memory; with ``emu`` it carries the emulator's metadata (the device's settling time)."""
    pad = lambda a: np.concatenate([a, np.zeros((a.shape[0], 3 - a.shape[1]))], axis=1)  # noqa: E731
    meta = {} if emu is None else rec.run_metadata(rec.SOURCE_SYNTH, config=emu.config, figures=emu.figures())
    return RunData(path="<mem>", imu_topic="/imu", t_s=out.t_s - out.t_s[0], t0_ns=0, rate=pad(out.rate_rad_s),
                   fs_hz=FS, axes=[0], reference=pad(out.true_rate_rad_s), reference_topic="/gyro_sim/true_rate",
                   reference_per_sample=True, metadata=meta)


def _profile(level_deg_s, n_pairs, dwell_s=0.4, rest_s=1.0):
    """rest, then n_pairs x (+level, 0) on one axis: 2 n_pairs steps."""
    lv = math.radians(level_deg_s)
    return profiles.piecewise_constant(FS, [(rest_s, 0.0)] + [(dwell_s, lv), (dwell_s, 0.0)] * n_pairs, n_axes=1)


def _predicted_step(emu):
    """Continuous unit step response of emu.rate_transfer (FFT synthesis on a fine grid), plus the decimation
    FIR's pure delay ((taps - 1) / 2 internal samples, ~0.31 ms) that rate_transfer leaves out."""
    fsf, n = 51200.0, 2**17
    f = np.fft.rfftfreq(n, 1 / fsf)
    h = emu.rate_transfer(f)[:, 0] / emu.rate_transfer([0.0])[0, 0].real
    s = np.cumsum(np.fft.irfft(h, n=n) * fsf) / fsf
    t = np.arange(n) / fsf + (len(emu.demod.fir_taps) - 1) / 2 / emu.fs_internal_hz
    return t[: n // 4], s[: n // 4]


def test_noise_free_metrics_match_the_predicted_transfer():
    out, fig, emu = synth.emulate(_profile(100.0, 3, dwell_s=0.3, rest_s=0.5), seed=2, thermomechanical_noise=False,
                                  pickoff_noise_f_rthz=0.0)
    res = analyze_data(_rundata(out), settle_s=0.1)
    (e,) = res["step_response"]
    assert e["n_steps"] == 6 and e["snr"] > 1e4
    tt, s = _predicted_step(emu)
    pred = dyn._crossing_metrics(tt, s, 0.02)
    m = {k: v["value"] for k, v in e["metrics"].items()}
    assert all(v["resolved"] for v in e["metrics"].values())
    # sampled at 2.5 ms: crossings by linear interpolation between samples
    assert m["delay_s"] == pytest.approx(pred["delay_s"], abs=0.1e-3)
    assert m["rise_time_s"] == pytest.approx(pred["rise_time_s"], rel=0.10)
    assert m["overshoot_pct"] == pytest.approx(pred["overshoot_pct"], abs=1.5)  # peak between samples
    assert m["settling_time_s"] == pytest.approx(pred["settling_time_s"], abs=1.0 / FS)
    # the 2nd-order + dead-time fit: bandwidth within 5 % of the model's, low-frequency group delay within 10 %
    ph = np.unwrap(np.angle(emu.rate_transfer(np.array([0.5, 1.0]))[:, 0]))
    gd_model = -(ph[1] - ph[0]) / (2 * np.pi * 0.5)
    (fr,) = res["frequency_response"]
    assert fr["bandwidth_hz"] == pytest.approx(float(emu.bandwidth_hz()[0]), rel=0.05)
    assert fr["group_delay_s"] == pytest.approx(gd_model, rel=0.10)
    assert e["fit"]["resolved"] and e["fit"]["values"]["overshoot_pct"] == pytest.approx(pred["overshoot_pct"], abs=3)


def test_default_noise_ensemble_bandwidth_within_15_percent():
    """Default device noise (sigma ~0.3 rad/s per sample), 24 steps of 100 deg/s: SNR ~27."""
    out, fig, emu = synth.emulate(_profile(100.0, 12, dwell_s=0.4), seed=7)
    sigma = float(np.sqrt(fig["rate_variance_rad2_s2"][0]))
    assert sigma > 0.2  # the realistic noisy device
    res = analyze_data(_rundata(out, emu))
    (e,) = res["step_response"]
    assert e["n_steps"] == 24
    assert e["noise_sigma_rad_s"] == pytest.approx(sigma, rel=0.15)
    assert e["snr"] == pytest.approx(math.radians(100) * math.sqrt(24) / sigma, rel=0.15)
    (fr,) = res["frequency_response"]
    bw = float(emu.bandwidth_hz()[0])
    if e["snr"] < dyn.SNR_MIN["bandwidth"]:
        assert fr["bandwidth_hz"] is None and "not resolved (step/noise SNR" in fr["reason"]
    else:
        assert e["fit"]["resolved"], e["fit"]["reason"]
        assert fr["bandwidth_hz"] == pytest.approx(bw, rel=0.15)
        assert 0 < fr["bandwidth_sigma_hz"] < dyn.FIT_REL_SIGMA_MAX * fr["bandwidth_hz"]
        assert abs(fr["bandwidth_hz"] - bw) < 3 * fr["bandwidth_sigma_hz"] + 0.05 * bw  # honest error bar
    # per-step SNR ~5.6: no single-step overshoot/rise/settling is reported, overshoot only where resolved
    assert all(s["overshoot_pct"] is None and s["rise_time_s"] is None for s in res["steps"])
    assert e["metrics"]["overshoot_pct"]["resolved"] == (e["snr"] >= 20)
    if e["metrics"]["overshoot_pct"]["resolved"]:
        assert e["metrics"]["overshoot_pct"]["value"] < 30


def test_pure_noise_with_tiny_steps_is_not_resolved():
    out, fig, emu = synth.emulate(_profile(1.0, 4, dwell_s=0.4), seed=11)
    res = analyze_data(_rundata(out), settle_s=0.1)
    (e,) = res["step_response"]
    assert e["snr"] < dyn.SNR_MIN["delay"]
    assert not any(m["resolved"] for m in e["metrics"].values())
    assert all(m["value"] is None and m["reason"].startswith("not resolved (step/noise SNR = ")
               for m in e["metrics"].values())
    assert not e["fit"]["resolved"] and "not resolved (step/noise SNR = " in e["fit"]["reason"]
    assert res["steps"] == [] and res["steps_dropped"] == 6  # step_metrics keeps at most 6 steps per axis
    (fr,) = res["frequency_response"]
    assert fr["bandwidth_hz"] is None and fr["group_delay_s"] is None
    md = render_markdown(res, {})
    sec = md[md.index("## Step response"):]
    assert "not resolved (step/noise SNR = " in sec and "%" in sec
    assert "6 single step(s) with SNR < 5 left out" in sec


def test_steps_with_a_per_period_mean_transition_sample():
    """A recorder holding the per-period mean of the input gives the period of each step an intermediate value
    (here the edge at mid-period: 0.5 of the step). The steps are still found, and the instant read from that
    value (end of the transition less 0.5 period) gives the delay of the edge-aligned steps within 0.1 ms."""
    base = _profile(100.0, 3, dwell_s=0.3, rest_s=0.5)
    mid = base.copy()
    edges = np.flatnonzero(np.diff(base[:, 0]) != 0) + 1
    mid[edges, 0] = 0.5 * (base[edges - 1, 0] + base[edges, 0])
    delays = []
    for prof in (base, mid):
        out, fig, emu = synth.emulate(prof, seed=2, thermomechanical_noise=False, pickoff_noise_f_rthz=0.0)
        res = analyze_data(_rundata(out, emu), settle_s=0.1)
        (e,) = res["step_response"]
        assert e["n_steps"] == 6
        delays.append(e["metrics"]["delay_s"]["value"])
    # the edge of the mid-period case is half a period later than the start of its transition period
    assert delays[1] == pytest.approx(delays[0], abs=0.1e-3)
