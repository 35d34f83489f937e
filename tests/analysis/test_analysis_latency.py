"""Receive-time stamps: ``gyro-sim analyze`` pairs the truth with the samples on the sample grid, so a
step's delay includes the stamp latency (issue 19, "Also").

A synthetic run at 400 Hz: the output is the truth two samples late (y_k = w_{k-2}), the internals
(``/gyro_sim/true_rate``) stamped with the grid times, ``/imu`` with grid + L. The 50 % delay of an
ideal two-sample delay, interpolated between the samples, is ``(2 + 1/2) dt`` from the grid step
instant (the start of the period whose rate changed, ``grid(k0) - dt``), so with the latency it is
``2.5 dt + L``: for L = 1.3 ms (half a period, the case a stamp alignment hid entirely) the delays
of the same run stamped with and without latency differ by L, to rounding of the ns stamps.
"""
from __future__ import annotations

import numpy as np

from gyro_sim import mcap as rec
from gyro_sim.analysis.loading import load_run
from gyro_sim.analysis.report import analyze_data
from gyro_sim.runs import profiles

FS = 400.0
T0_NS = 1_000_000_000


def _write(path, latency_ns: int) -> str:
    w = profiles.step_table(FS, [0.5], 1.0, rest_s=2.0, axes=[0])
    y = np.zeros_like(w)
    y[2:] = w[:-2]  # two samples late
    y += 1e-6 * np.random.default_rng(0).standard_normal(y.shape)
    grid = T0_NS + (np.arange(1, len(w) + 1) * (1e9 / FS)).astype(np.int64)

    def blocks():
        for a in range(0, len(w), 400):
            b = min(len(w), a + 400)
            yield [rec.Vector3Series(rec.TOPIC_TRUE_RATE, grid[a:b], w[a:b]),
                   rec.ImuSeries(grid[a:b] + latency_ns, y[a:b], np.zeros(9))]

    rec.write_run(path, blocks(), source=rec.SOURCE_SYNTH)
    return str(path)


def _delays(path):
    data = load_run(path)
    res = analyze_data(data)
    return data, [s["delay_s"] for s in res["steps"] if s["axis"] == "x"]


def test_step_delay_includes_the_receive_latency(tmp_path):
    lat_ns = 1_300_000  # 1.3 ms: about half a period
    base, d0 = _delays(_write(tmp_path / "sample_time.mcap", 0))
    late, d1 = _delays(_write(tmp_path / "receive_time.mcap", lat_ns))
    assert base.reference_per_sample and base.reference_sample_t_s is None  # equal stamps: as before
    assert late.reference_per_sample and late.reference_sample_t_s is not None
    assert any("paired with the samples by order" in n for n in late.notes)
    assert len(d0) == len(d1) >= 2 and None not in d0 + d1
    dt = 1.0 / FS
    # the ideal two-sample delay; the 1e-6 rad/s noise on a 0.5 rad/s step moves the interpolated 50 %
    # crossing by ~ 2 * 1e-6 / 0.5 * dt = 1e-8 s at most
    assert np.allclose(d0, 2.5 * dt, rtol=0, atol=2e-8)
    # the same steps and the same noise, stamped L later: delay + L (ns-rounded grid stamps: 2e-9 s)
    assert np.allclose(np.array(d1) - np.array(d0), lat_ns * 1e-9, rtol=0, atol=2e-9), (d0, d1)


def test_latency_beyond_a_period_and_the_stamp_fallback(tmp_path):
    """3.7 periods of latency: still + L (a stamp alignment would have quantised it to 3 periods); a
    reference with a different message count falls back to the zero-order hold by stamp."""
    lat_ns = int(3.7 * 1e9 / FS)
    _, d0 = _delays(_write(tmp_path / "a.mcap", 0))
    _, d1 = _delays(_write(tmp_path / "b.mcap", lat_ns))
    assert np.allclose(np.array(d1) - np.array(d0), lat_ns * 1e-9, rtol=0, atol=2e-9), (d0, d1)
    # a reference that is not one message per sample (the IMU lost its first sample): the zero-order
    # hold by stamp, as for any commanded-rate topic
    w = profiles.step_table(FS, [0.5], 1.0, rest_s=2.0, axes=[0])
    grid = T0_NS + (np.arange(1, len(w) + 1) * (1e9 / FS)).astype(np.int64)
    rec.write_run(tmp_path / "d.mcap", [[rec.Vector3Series(rec.TOPIC_TRUE_RATE, grid, w),
                                         rec.ImuSeries(grid[1:] + lat_ns, w[1:], np.zeros(9))]],
                  source=rec.SOURCE_SYNTH)
    lossy = load_run(tmp_path / "d.mcap")
    assert lossy.reference_sample_t_s is None and not lossy.reference_per_sample
