"""The settling margin: the recorded rate transfer, its 2 % settling time, the transient bound, the rule."""
from __future__ import annotations

import functools

import numpy as np
import pytest
from scipy import signal

from gyro_sim import mcap as rec
from gyro_sim.analysis import settling as S
from gyro_sim.emulator import EmulatorConfig, GyroEmulator

FS = 400.0
CASES = {
    "default": {},
    "vacuum Q=1e4": {"quality_factor": 10000.0},
    "LPF 20 Hz order 2": {"lpf_cutoff_hz": 20.0, "lpf_order": 2},
    "LPF 100 Hz order 1": {"lpf_cutoff_hz": 100.0, "lpf_order": 1},
}


@functools.lru_cache(maxsize=None)
def _cached(case: str):
    cfg = EmulatorConfig.make(n_axes=1, **CASES[case])
    emu = GyroEmulator(cfg, seed=0)
    return cfg, emu, rec.run_metadata(rec.SOURCE_SYNTH, config=cfg, figures=emu.figures())


def _device(case: str = "default"):
    return _cached(case)


@pytest.mark.parametrize("case", list(CASES))
def test_recorded_transfer_is_the_emulators(case):
    """The single-mode sideband form from the metadata, times the decimation FIR's magnitude it leaves out, is
    GyroEmulator.rate_transfer (the full 2-DOF model) to 1e-9."""
    _, emu, meta = _device(case)
    tr = S.device_transfer(meta)
    f = np.linspace(0.0, 200.0, 801)
    _, h_fir = signal.freqz(emu.demod.fir_taps, worN=f, fs=emu.fs_internal_hz)
    assert np.max(np.abs(tr.transfer(f) * np.abs(h_fir) - emu.rate_transfer(f)[:, 0])) < 1e-9
    assert tr.transfer([0.0])[0] == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("case", list(CASES))
def test_settling_margin_against_the_noise_free_emulator(case):
    """A noise-free unit step through the emulator: every sample from ``margin_samples(t_2)`` on is inside the
    2 % band, and the margin is at most one sample longer than the first index after which all are."""
    cfg, _, meta = _device(case)
    t2 = S.settling_time_s(S.device_transfer(meta))
    n_settle = S.margin_samples(t2, FS)
    emu = GyroEmulator(cfg.replace(noise="off"), seed=0)
    k0 = int(FS)
    w = np.zeros((k0 + int(FS * max(1.0, 4 * t2)), 1))
    w[k0:] = 1.0
    y = emu.run(w).rate_rad_s[k0:, 0]
    out = np.flatnonzero(np.abs(y - 1.0) > S.SETTLING_BAND)
    first_in = int(out[-1]) + 1 if len(out) else 0
    assert first_in <= n_settle <= first_in + 1, (t2, first_in, n_settle)


def test_default_device_settles_in_33_ms():
    """The paper's device in air: 32.7 ms (4th-order 50 Hz Butterworth, 1.57 / 50 Hz = 31.4 ms, plus the
    mechanical sidebands); the issue's fallback margin was 4.5 ms."""
    _, _, meta = _device()
    assert S.settling_time_s(S.device_transfer(meta)) == pytest.approx(0.0327, abs=0.0005)


def test_foreign_default_is_an_8th_order_butterworth_at_5_hz():
    """DEFAULT_SETTLE_S covers every Butterworth response of order 1-8 with a cut-off >= 5.13 Hz (scipy's step)."""
    t = np.linspace(0.0, 10.0, 10001)
    t2 = []
    for order in range(1, 9):
        _, s = signal.step(signal.butter(order, 2 * np.pi, analog=True), T=t)
        t2.append(t[np.flatnonzero(np.abs(s - 1) > S.SETTLING_BAND)[-1] + 1])
    assert max(t2) == pytest.approx(2.564, abs=0.002) and np.argmax(t2) == 7
    assert max(t2) / S.DEFAULT_SETTLE_S == pytest.approx(5.13, abs=0.01)  # Hz
    assert S.device_transfer({}) is None and S.device_transfer({"figures": {"x": 1}}) is None


def test_margin_rule():
    assert S.settling_margin(0.2, 0.03, 0.5).settle_s == 0.2  # given wins
    m = S.settling_margin(None, 0.03, 0.05)
    assert m.settle_s == 0.05 and "longer than the device" in m.rule
    assert S.settling_margin(None, 0.03, 0.01).settle_s == 0.03  # never shorter than the device
    assert S.settling_margin(None, None, 0.01).settle_s == 0.01  # foreign, resolved by the ensemble
    m = S.settling_margin(None, None, None)
    assert m.settle_s == S.DEFAULT_SETTLE_S and "default" in m.rule
    assert S.margin_samples(0.035, 400.0) == 14 and S.margin_samples(0.0351, 400.0) == 15


def test_transient_bound_is_an_upper_bound_and_keeps_big_steps_out():
    """Noise-free emulator on a table of large steps (up to 20 rad/s): the bound B of the reference history is
    never below the actual transient (the output's distance from the level it settles to: the device's static
    response has a cubic term, -3.4e-4 of the rate at 10 rad/s, and the transfer is linearised at zero rate,
    its transient 0.14 % smaller than the emulator's at 10 rad/s: hence the 1 % allowance on B), and where
    B <= 0.1 sigma of a quiet device (ARW 1e-4, sigma 2 mrad/s) the transient is too; the 2 % margin alone
    leaves about one sigma."""
    cfg, emu, meta = _device()
    tr = S.device_transfer(meta)
    env = S.residual_envelope(tr, FS)
    levels, n = [0.0, 10.0, -10.0, 3.0, 0.0, 0.5], int(0.5 * FS)
    ref = np.repeat(np.asarray(levels), n)[:, None] * np.ones((1, 3))
    y = GyroEmulator(cfg.replace(noise="off"), seed=0).run(ref[:, :1]).rate_rad_s[:, 0]
    settled = np.repeat([np.mean(y[k + n - 50:k + n]) for k in range(0, len(y), n)], n)
    resid = np.abs(y - settled)
    bound = S.transient_bound(ref, env)[:, 0]
    floor = 1e-9 * 34.9  # the integrators' accuracy, 1e-9 of full scale
    assert np.all(resid <= 1.01 * bound + floor)
    sigma = 2e-3
    ok = bound <= S.TRANSIENT_KAPPA * sigma
    assert ok.sum() > 0.3 * len(ok) and np.all(resid[ok] <= S.TRANSIENT_KAPPA * sigma)
    n2 = S.margin_samples(S.settling_time_s(tr), FS)
    assert max(resid[k + n2] for k in range(n, len(ref), n)) > 5 * S.TRANSIENT_KAPPA * sigma


def test_transient_bound_never_binds_on_the_default_device():
    """sigma = 0.31 rad/s, steps <= 1.5 rad/s: the bound is met wherever the 2 % margin is."""
    _, emu, meta = _device()
    tr = S.device_transfer(meta)
    sigma = S.noise_sigma(meta, 3)
    assert sigma == pytest.approx(np.full(3, 0.309), rel=0.01)
    ref = np.repeat(np.array([0.0, 1.5, 0.0, -1.5, 1.0]), 200)[:, None] * np.ones((1, 3))
    bound = S.transient_bound(ref, S.residual_envelope(tr, FS))
    n2 = S.margin_samples(S.settling_time_s(tr), FS)
    for k in range(200, len(ref), 200):
        assert np.all(bound[k + n2:k + 200] <= S.TRANSIENT_KAPPA * sigma)


def test_foreign_recording_of_short_holds_gets_the_stated_default():
    """The issue's failure on a recording without gyro_sim metadata: the default device's output, long holds and
    a streamed sine held 12.5 ms a command (the median segment). The step ensemble does not resolve a settling
    time at this noise, so the margin is the stated 0.5 s default (never 0.3 x the 12.5 ms median segment), the
    sine's holds are left out as transients, and each scale factor lies within its interval of 1 (widened from
    95 % to the family-wise 1 - 0.001 / 3 level with the report's own standard error and degrees of freedom)."""
    from scipy import stats

    from gyro_sim.analysis.loading import RunData
    from gyro_sim.analysis.report import analyze_data, render_summary
    from gyro_sim.runs import profiles

    head = profiles.piecewise_constant(FS, [(2.0, (0, 0, 0)), (3.0, (0.5, -0.3, 0.2)), (3.0, (-0.5, 0.3, 1.0)),
                                            (2.0, (0, 0, 0))], n_axes=3)
    k = np.arange(500)  # commands every 12.5 ms, each held 5 output periods
    sine = np.column_stack([0.8 * np.sin(2 * np.pi * f * k * 0.0125) for f in (0.5, 1.0, 2.0)])
    prof = np.concatenate([head, np.repeat(sine, 5, axis=0),
                           profiles.piecewise_constant(FS, [(4.0, (1.0, 1.0, -1.0))], n_axes=3)])
    o = GyroEmulator(EmulatorConfig.make(n_axes=3), seed=0).run(prof)
    data = RunData(path="<foreign>", imu_topic="/imu", t_s=np.arange(len(prof)) / FS, t0_ns=0, rate=o.rate_rad_s,
                   fs_hz=FS, axes=[0, 1, 2], reference=o.true_rate_rad_s, reference_topic="/angular_rate_cmd",
                   reference_per_sample=True, metadata=None)
    res = analyze_data(data)
    seg = res["segments"]
    assert seg["device_settling_time_s"] is None and seg["ensemble_settling_time_s"] is None, seg
    assert seg["settle_s"] == pytest.approx(S.DEFAULT_SETTLE_S) and seg["settle_rule"].startswith("default 0.5 s")
    assert seg["median_segment_s"] == pytest.approx(0.0125)
    assert seg["count"] == 5 and seg["excluded"]["transient"]["count"] >= 490 and seg["excluded"]["short"]["count"] == 0
    assert "settling margin 500 ms (default 0.5 s" in render_summary(res, {})
    for ax, f in res["scale_factor"].items():
        q = stats.t.ppf(1 - 1e-3 / 3 / 2, f["ci_dof"])
        assert abs(f["scale_factor"] - 1.0) <= q * f["scale_factor_se"], (ax, f["scale_factor"], f["scale_factor_se"])
