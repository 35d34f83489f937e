"""Offline analysis (gyro_sim.analysis): Allan figures, exact scale-factor fits, emulator ARW, dynamics."""
from __future__ import annotations

import numpy as np
import pytest

from gyro_sim.analysis.loading import RunData
from gyro_sim.analysis.report import analyze, analyze_data
from gyro_sim.analysis.scale_factor import detect_segments, fit_axis, segment_means
from gyro_sim.emulator.errors import ErrorModelConfig, ImuErrorModel
from gyro_sim.runs import profiles, synth


def _rundata(t, y, ref=None):
    return RunData(path="<mem>", imu_topic="/imu", t_s=t, t0_ns=0, rate=y, fs_hz=1.0 / (t[1] - t[0]),
                   axes=[0, 1, 2], reference=ref, reference_topic=None if ref is None else "/gyro_sim/true_rate",
                   reference_per_sample=ref is not None)


# ---------------------------------------------------------------- Allan figures on synthetic data
# IEEE-952 error model (gyro_sim.emulator.errors), 2 h at 10 Hz, 3 axes, fixed seed. Tolerances: ARW 3 % (thousands of
# EDF), bias instability 15 % (floor read as the minimum of a noisy curve), rate random walk 25 % (read from the
# last few octaves: ~10 EDF per point).
_N = 1e-3
_ALLAN_CASES = {
    "white": (dict(angle_random_walk_rad_s_rthz=_N), {"arw_rad_s_rthz": (_N, 0.03)}),
    "white+flicker": (dict(angle_random_walk_rad_s_rthz=_N, bias_instability_rad_s=1e-3, bias_instability_tau_min_s=0.3,
                           bias_instability_tau_max_s=3000.0),
                      {"arw_rad_s_rthz": (_N, 0.03), "bias_instability_rad_s": (1e-3, 0.15)}),
    "white+rrw": (dict(angle_random_walk_rad_s_rthz=_N, rate_random_walk_rad_s_rts=1e-4),
                  {"arw_rad_s_rthz": (_N, 0.03), "rrw_rad_s_rts": (1e-4, 0.25)}),
}


@pytest.mark.parametrize("case", list(_ALLAN_CASES))
def test_allan_terms_recovered_from_synthetic_data(case):
    kw, expect = _ALLAN_CASES[case]
    fs = 10.0
    n = int(2 * 3600 * fs)
    y = ImuErrorModel(ErrorModelConfig(**kw), n_axes=3, seed=1).apply(np.zeros((n, 3)), fs)
    res = analyze_data(_rundata(np.arange(n) / fs, y))
    for ax, a in res["noise"]["axes"].items():
        for key, (truth, tol) in expect.items():
            assert a[key] is not None, (ax, key)
            assert a[key]["value"] == pytest.approx(truth, rel=tol), (ax, key)
            assert a[key]["ci_low"] < a[key]["value"] < a[key]["ci_high"]
        if "bias_instability_rad_s" not in expect:
            assert a["bias_instability_rad_s"] is None  # no floor where there is none


def test_allan_through_an_mcap_without_reference(tmp_path):
    fs = 100.0
    n = int(120 * fs)
    y = ImuErrorModel(ErrorModelConfig(angle_random_walk_rad_s_rthz=3e-3), n_axes=3, seed=2).apply(np.zeros((n, 3)), fs)
    path = synth.write_run_mcap(tmp_path / "noise.mcap", np.arange(n) / fs, y)
    res = analyze(path, out_dir=tmp_path / "rep")
    assert res["reference_topic"] is None and "scale_factor" not in res
    assert any("no reference topic" in n for n in res["notes"])
    for a in res["noise"]["axes"].values():
        assert a["arw_rad_s_rthz"]["value"] == pytest.approx(3e-3, rel=0.03)
    assert (tmp_path / "rep" / "allan.png").exists() and not (tmp_path / "rep" / "scale_factor.png").exists()


# ---------------------------------------------------------------- exact scale factor / nonlinearity
def test_exact_scale_factor_and_nonlinearity_of_cubic_response():
    fs = 100.0
    A = 2.0
    levels = A * np.array([0, 1, -1, 2, -2, 3, -3], float)
    S, b, c = 1.02, 3e-3, 4e-4
    x = np.repeat(levels, 50)
    t = np.arange(len(x)) / fs
    ref = np.zeros((len(x), 3))
    ref[:, 0] = x
    y = np.zeros_like(ref)
    y[:, 0] = b + S * x + c * x**3
    y[:, 1] = 1e-4  # constant: other axes silent
    y[:, 2] = -2e-4
    res = analyze_data(_rundata(t, y, ref), settle_s=0.1)
    f = res["scale_factor"]["x"]
    s2, s4 = np.sum(levels**2), np.sum(levels**4)
    slope = S + c * s4 / s2
    resid = c * (levels**3 - levels * s4 / s2)
    assert f["scale_factor"] == pytest.approx(slope, rel=1e-12)
    assert f["bias_rad_s"] == pytest.approx(b, rel=1e-9)
    nl = 100 * np.max(np.abs(resid)) / (slope * 3 * A)
    assert f["nonlinearity_pct_fs"] == pytest.approx(nl, rel=1e-9)
    # one-sided fits (zero shared): independent polyfits
    pos, neg = levels[levels >= 0], levels[levels <= 0]
    sp = np.polyfit(pos, b + S * pos + c * pos**3, 1)[0]
    sn = np.polyfit(neg, b + S * neg + c * neg**3, 1)[0]
    assert f["scale_factor_positive"] == pytest.approx(sp, rel=1e-10)
    assert f["asymmetry_pct"] == pytest.approx(100 * (sp - sn) / ((sp + sn) / 2), abs=1e-9)
    assert res["scale_factor"]["y"] is None  # not exercised


def test_cross_axis_sensitivity_exact():
    rng = np.random.default_rng(0)
    vals = rng.uniform(-1, 1, (12, 3))
    x = np.repeat(vals, 20, axis=0)
    M = np.array([[1.0, 0.01, -0.02], [0.005, 0.98, 0.0], [0.0, -0.03, 1.01]])
    y = x @ M.T + np.array([1e-3, 0, -1e-3])
    segs = detect_segments(x, 100.0, settle_s=0.0, min_settled_s=0.01)
    assert len(segs) == 12
    X, Y, _, w = segment_means(segs, x, y)
    for i in range(3):
        f = fit_axis(X, Y, w, i)
        assert f.scale_factor == pytest.approx(M[i, i], rel=1e-12)
        for j in range(3):
            if j != i:
                assert f.cross_axis["xyz"[j]] == pytest.approx(M[i, j] / M[i, i], abs=1e-12)
        assert f.nonlinearity_pct_fs < 1e-9


# ---------------------------------------------------------------- emulator runs
@pytest.fixture(scope="module")
def emulated_run(tmp_path_factory):
    """Emulator, 3 axes, physical noise off, configured ARW: 20 s rest + a step table, written as MCAP."""
    fs = 400.0
    prof = profiles.step_table(fs, np.radians([20, 100]), 0.3, rest_s=20.0)
    out, fig, emu = synth.emulate(prof, seed=5, thermomechanical_noise=False, pickoff_noise_f_rthz=0.0,
                                  angle_random_walk_rad_s_rthz=2e-3)
    path = tmp_path_factory.mktemp("emu") / "run.mcap"
    synth.emulator_mcap(path, out, fig, emu.config, 5)
    return path, fig


def test_emulator_arw_recovered_within_10_percent(emulated_run, tmp_path):
    path, fig = emulated_run
    res = analyze(path, out_dir=tmp_path / "rep")
    assert res["complete"] and res["reference_topic"] == "/gyro_sim/true_rate"
    for ax, a in res["noise"]["axes"].items():
        assert a["arw_rad_s_rthz"]["value"] == pytest.approx(2e-3, rel=0.10), ax
    for ax, f in res["scale_factor"].items():
        assert f["scale_factor"] == pytest.approx(1.0, abs=0.01)
    # step-derived bandwidth near the model's
    for fr in res["frequency_response"]:
        assert fr["bandwidth_hz"] == pytest.approx(float(fig["bandwidth_hz"][0]), rel=0.08)
    for s in res["steps"]:  # single steps: rise time only where that step's SNR resolves it
        assert (s["rise_time_s"] is None) == (s["snr"] < 10)
        assert s["rise_time_s"] is None or 0.003 < s["rise_time_s"] < 0.02
    assert len(res["step_response"]) == 3
    for e in res["step_response"]:  # ensemble of all steps of the axis
        assert e["snr"] > 20 and 0.003 < e["metrics"]["rise_time_s"]["value"] < 0.02
    for name in ("report.md", "report.json", "allan.png", "scale_factor.png", "steps.png", "frequency_response.png"):
        assert (tmp_path / "rep" / name).stat().st_size > 0
    assert "Allan" in (tmp_path / "rep" / "report.md").read_text()


def test_chirp_bandwidth_and_group_delay_match_the_model():
    fs = 400.0
    prof = np.concatenate([np.zeros((80, 3)), profiles.chirp(fs, 4.0, 1.0, 150.0, 0.5)])
    out, fig, emu = synth.emulate(prof, seed=3, thermomechanical_noise=False, pickoff_noise_f_rthz=0.0,
                                  angle_random_walk_rad_s_rthz=1e-4)
    res = analyze_data(_rundata(out.t_s - out.t_s[0], out.rate_rad_s, out.true_rate_rad_s))
    ph = np.unwrap(np.angle(emu.rate_transfer(np.array([1.0, 2.0]))[:, 0]))
    gd_model = -(ph[1] - ph[0]) / (2 * np.pi)
    assert len(res["frequency_response"]) == 3
    for fr in res["frequency_response"]:
        assert fr["method"].startswith("cross-spectral")
        assert fr["bandwidth_hz"] == pytest.approx(float(fig["bandwidth_hz"][0]), rel=0.03)
        # sampled data: the output stamp is the end of the held period, so the delay is within a period
        assert abs(fr["group_delay_s"] - gd_model) < 1.0 / fs
