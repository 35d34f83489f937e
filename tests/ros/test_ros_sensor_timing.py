"""Sensor timing of the node: sample-clock offset, receive-time stamps, FIFO bursts, and their analysis.

Noise is off where only timing matters (deterministic output, no random source but the jitter).
"""
from __future__ import annotations

import time

import numpy as np
import pytest

from gyro_sim import mcap as rec
from gyro_sim.analysis import analyze

pytestmark = pytest.mark.ros

_NS = 1_000_000_000


def _stamp(m) -> int:
    return m.header.stamp.sec * _NS + m.header.stamp.nanosec


def _subscribe(ros, topic="imu"):
    """Best-effort /imu with a deep queue; each entry (arrival time.time_ns(), stamp ns)."""
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Imu

    got: list = []
    qos = QoSProfile(depth=10000, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.BEST_EFFORT)
    ros.node.create_subscription(Imu, topic, lambda m: got.append((time.time_ns(), _stamp(m))), qos)
    return got


def _recording(d):
    files = sorted(d.glob("*.mcap"))
    assert len(files) == 1, files
    return files[0]


def test_sample_clock_ppm_shows_in_the_count_over_10_s(ros, tmp_path):
    rate_hz, ppm, window_s = 200.0, 4000.0, 10  # 8 samples more than an ideal clock's 2000
    node = ros.start_node({"rate_hz": rate_hz, "sample_clock_ppm": ppm, "noise": "off", "record": True,
                           "record_dir": str(tmp_path / "rec")})
    got = _subscribe(ros)
    ros.spin_until(lambda: len(got) >= 20, 30.0, "first /imu")
    ros.spin_for(window_s + 1.0)
    assert node.stop() == 0, node.log()

    arrival = np.array([a for a, _ in got], dtype=np.int64)
    stamps = np.array([s for _, s in got], dtype=np.int64)
    period_ns = _NS / (rate_hz * (1 + ppm * 1e-6))  # 4980079.68 ns
    d = np.diff(stamps)
    assert np.all(d > 0)
    steps = np.round(d / period_ns).astype(int)  # > 1 where the (best-effort) subscriber lost messages
    assert np.all(np.abs(d - steps * period_ns) <= 1.0 + steps * 1e-3), "stamps off the scaled grid"
    # samples due in 10 s of node time, counted on the stamps (lost messages included via the steps)
    start = 5
    end = int(np.searchsorted(stamps, stamps[start] + window_s * _NS))
    count = int(steps[start:end].sum())  # grid points in (stamps[start], last stamp < start + 10 s]
    expected = window_s * rate_hz * (1 + ppm * 1e-6)  # 2008; the ideal clock gives 2000
    assert abs(count - expected) <= 2, (count, expected)
    # ... and they arrive in node time: no drift of arrival against stamp over the run
    lag = (arrival - stamps) / _NS
    assert abs(np.median(lag[-200:]) - np.median(lag[:200])) < 0.01, (np.median(lag[:200]), np.median(lag[-200:]))
    # the subscriber's own count of arrivals over 10 s (wall clock = node clock here)
    a0 = arrival[start]
    n_arrived = int(np.searchsorted(arrival, a0 + window_s * _NS)) - start
    lost = int((steps[start:end] - 1).sum())
    # a sample delivered late (a late tick publishes a burst) can fall on either side of the window's
    # ends: allow the samples that the arrival jitter spans at both ends, measured on this run
    jitter_s = float(np.percentile(np.abs(lag - np.median(lag)), 99.9))
    tol = 3 + 2 * int(np.ceil(jitter_s * rate_hz))
    assert abs(n_arrived + lost - expected) <= tol, (n_arrived, lost, expected, tol)

    res = analyze(_recording(tmp_path / "rec"))
    clock = res["timing"]["clock"]
    assert abs(clock["clock_offset_ppm"] - ppm) < 0.01, clock
    assert res["timing"]["configured"]["sample_clock_ppm"] == ppm


def test_receive_time_stamps_latency_and_publication_time(ros, tmp_path):
    rate_hz, latency_s, jitter_s = 200.0, 0.004, 0.002
    node = ros.start_node({"rate_hz": rate_hz, "stamp_source": "receive_time", "latency_s": latency_s,
                           "latency_jitter_s": jitter_s, "noise": "off", "seed": 3, "record": True,
                           "record_dir": str(tmp_path / "rec")})
    got = _subscribe(ros)
    ros.spin_until(lambda: len(got) >= 20, 30.0, "first /imu")
    ros.spin_for(5.0)
    assert node.stop() == 0, node.log()

    path = _recording(tmp_path / "rec")
    imu = rec.read_imu_arrays(path)
    grid = rec.read_vector3_arrays(path, rec.TOPIC_TRUE_RATE)["t_ns"]
    assert len(imu["t_ns"]) == len(grid) >= 4 * rate_hz
    assert np.all(np.diff(grid) == _NS // int(rate_hz)), "true_rate keeps the sample grid"
    lat = (np.asarray(imu["t_ns"]) - np.asarray(grid)) / _NS
    n = lat.size
    assert np.all(np.diff(imu["t_ns"]) > 0), "receive stamps in order"
    assert lat.min() >= latency_s - 1e-9, lat.min()
    # exponential jitter: mean = sd = jitter_s; mean of n is within 4 standard errors
    se = jitter_s / np.sqrt(n)
    assert abs(lat.mean() - (latency_s + jitter_s)) < 4 * se + 2e-6, (lat.mean(), se)
    assert abs(lat.std() - jitter_s) < 0.25 * jitter_s

    # the wire carries the recorded stamps, and no message arrives before its stamp
    wire = np.array([s for _, s in got], dtype=np.int64)
    assert np.isin(wire, imu["t_ns"]).mean() > 0.99
    early = np.array([s - a for a, s in got]) / _NS  # > 0: arrived before its stamp
    assert early.max() < 0.5e-3, f"a message arrived {early.max() * 1e3:.3f} ms before its stamp"

    # gyro-sim analyze reports that latency
    t = analyze(path)["timing"]
    assert t["latency"]["samples"] == n
    assert abs(t["latency"]["mean_s"] - (latency_s + jitter_s)) < 4 * se + 2e-6, t["latency"]
    assert abs(t["latency"]["mean_s"] - lat.mean()) < 1e-9
    assert t["latency"]["min_s"] >= latency_s - 1e-9
    assert abs(t["clock"]["clock_offset_ppm"]) < 0.01


def test_publish_batch_bursts_of_four(ros):
    rate_hz, batch = 200.0, 4
    node = ros.start_node({"rate_hz": rate_hz, "publish_batch": batch, "noise": "off"})
    got = _subscribe(ros)
    ros.spin_until(lambda: len(got) >= 40, 30.0, "first /imu")
    ros.spin_for(3.0)
    assert node.alive(), node.log()
    arrival = np.array([a for a, _ in got[8:]], dtype=np.int64)
    stamps = np.array([s for _, s in got[8:]], dtype=np.int64)
    period = _NS // int(rate_hz)
    assert np.all(np.diff(stamps) == period), "each message keeps its own consecutive stamp"
    # bursts: split where the arrival gap exceeds 1.5 periods; a burst every `batch` periods
    cut = np.flatnonzero(np.diff(arrival) > 1.5 * period) + 1
    sizes = np.diff(np.concatenate([[0], cut, [arrival.size]]))[1:-1]  # full bursts only
    assert sizes.size >= 100
    assert np.mean(sizes == batch) > 0.9, np.bincount(sizes)
    firsts = stamps[cut[:-1]][sizes == batch]
    phase = ((firsts - firsts[0]) // period) % batch
    assert np.all(phase == 0), "bursts hold samples k = jB+1 .. (j+1)B"
    gaps = np.diff(arrival[cut]) / period
    assert abs(np.median(gaps) - batch) < 0.5, np.median(gaps)
