"""gyro_sim.analysis.timing: latency and sample-clock offset, and the report's timing section."""
from __future__ import annotations

import numpy as np
import pytest

from gyro_sim.analysis import analyze
from gyro_sim.analysis.timing import TimingInput, analyze_timing, period_fit

_NS = 1_000_000_000


def _grid(n, rate_hz, ppm, t0=5 * _NS):
    """The node's sample grid (integer ns; same formula as ros_node.timing.grid_fraction)."""
    rate_uhz = round(rate_hz * 1e6)
    num, den = _NS * 10**12, rate_uhz * 10**6 + round(rate_uhz * ppm)
    return np.array([t0 + k * num // den for k in range(1, n + 1)], dtype=np.int64)


@pytest.mark.parametrize("ppm", [-5000.0, 0.0, 37.5, 2000.0])
def test_clock_offset_from_the_grid(ppm):
    g = _grid(4000, 200.0, ppm)
    t = analyze_timing(TimingInput(g, g.copy(), g, 200.0, {}))
    assert abs(t["clock"]["clock_offset_ppm"] - ppm) < 1e-3
    assert t["clock"]["source"] == "/gyro_sim/true_rate"
    assert t["latency"]["mean_s"] == 0.0 and t["latency"]["max_s"] == 0.0
    assert abs(t["stamp_vs_log_time_ppm"]) < 1e-6


def test_period_fit_ignores_dropped_samples():
    g = _grid(5000, 400.0, 150.0)
    keep = np.ones(g.size, bool)
    keep[1000:1100] = False
    keep[3000] = False
    p, se = period_fit(g[keep])
    assert abs((1 / (p * 400.0) - 1) * 1e6 - 150.0) < 1e-3 and se < 1e-12


def test_latency_matched_by_order_with_its_standard_error():
    rng = np.random.default_rng(1)
    g = _grid(3000, 200.0, 0.0)
    lat_s, jit_s = 0.004, 0.001
    imu = g + int(lat_s * _NS) + np.round(rng.exponential(jit_s * _NS, g.size)).astype(np.int64)
    t = analyze_timing(TimingInput(imu, imu.copy(), g, 200.0, {"stamp_source": "receive_time"}))
    lat = t["latency"]
    assert lat["samples"] == g.size and lat["min_s"] >= lat_s
    assert abs(lat["mean_s"] - (lat_s + jit_s)) < 4 * lat["mean_se_s"]
    assert lat["p50_s"] < lat["p95_s"] < lat["p99_s"] <= lat["max_s"]
    assert t["configured"] == {"stamp_source": "receive_time"}


def test_unequal_counts_and_no_sample_topic():
    g = _grid(100, 200.0, 0.0)
    t = analyze_timing(TimingInput(g[:-3], g[:-3], g, None, {}))
    assert t["latency"] is None and "not matched by order" in t["latency_reason"]
    assert "clock_offset_ppm" not in t["clock"]  # no nominal rate known
    t = analyze_timing(TimingInput(g, g, None, 200.0, {}))
    assert t["latency"] is None and "not recorded" in t["latency_reason"]
    assert t["clock"]["source"] == "IMU stamps" and abs(t["clock"]["clock_offset_ppm"]) < 1e-3


def test_report_has_a_timing_section_and_works_without_the_topics(tmp_path):
    from gyro_sim.runs import synth

    n, fs = 2000, 400.0
    t_s = np.arange(n) / fs
    y = 1e-3 * np.random.default_rng(0).standard_normal((n, 3))
    with_ref = synth.write_run_mcap(tmp_path / "ref.mcap", t_s, y, np.zeros((n, 3)))
    res = analyze(with_ref, out_dir=tmp_path / "out")
    assert res["timing"]["latency"]["samples"] == n
    assert abs(res["timing"]["latency"]["mean_s"]) < 1e-12
    md = (tmp_path / "out" / "report.md").read_text()
    assert "## Timing" in md and "Stamp latency" in md
    import json

    assert "timing" in json.loads((tmp_path / "out" / "report.json").read_text())
    # a foreign recording: only /imu, no true sample times, no metadata rate
    bare = synth.write_run_mcap(tmp_path / "bare.mcap", t_s, y)
    res = analyze(bare, out_dir=tmp_path / "out2", make_plots=False)
    assert res["timing"]["latency"] is None
    assert res["timing"]["clock"]["rate_hz"] == pytest.approx(fs, rel=1e-9)
    assert "not computed" in (tmp_path / "out2" / "report.md").read_text()
