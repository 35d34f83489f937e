"""record:=true: SIGINT finalises the MCAP, SIGKILL leaves it readable, replay reproduces /imu."""
from __future__ import annotations

import signal
import time

import numpy as np
import pytest

from gyro_sim import mcap as rec
from ros_node import recorder as R

pytestmark = pytest.mark.ros

_NS = 1_000_000_000


def _recording(d):
    files = sorted(d.glob("*.mcap"))
    assert len(files) == 1, files
    return files[0]


def _record_run(ros, tmp_path, seconds, **params):
    from geometry_msgs.msg import Vector3Stamped

    rec_dir = tmp_path / "rec"
    node = ros.start_node({"record": True, "record_dir": str(rec_dir), **params})
    imu = ros.subscribe_imu()
    pub = ros.node.create_publisher(Vector3Stamped, "angular_rate_cmd", 10)

    def send():
        m = Vector3Stamped()
        m.header.stamp = ros.node.get_clock().now().to_msg()
        m.vector.x, m.vector.y, m.vector.z = 0.3, -0.1, 0.7
        pub.publish(m)

    ros.node.create_timer(0.02, send)
    ros.wait_for_imu(imu, 20)
    ros.spin_for(seconds)
    return node, rec_dir, imu


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_finalises_recording(ros, tmp_path, sig):
    node, rec_dir, imu = _record_run(ros, tmp_path, 2.5, rate_hz=200.0, seed=7)
    assert node.stop(sig) == 0, node.log()
    path = _recording(rec_dir)
    assert R.has_summary(path), "no summary: file not finalised"
    topics = {m.topic for m in rec.read_serialized(path)}
    assert {"/imu", "/angular_rate_cmd", "/diagnostics", R.TRUE_RATE_TOPIC, R.IN_PHASE_TOPIC,
            R.QUADRATURE_TOPIC, R.DRIVE_AMPLITUDE_TOPIC} <= topics, topics
    stamps, rates, cov, frames = R.read_imu(path)
    assert len(stamps) >= 2.5 * 200 * 0.9 and np.all(np.diff(stamps) == _NS // 200)
    assert frames[0] == "imu_link"
    ts, true = R.read_vector3(path, R.TRUE_RATE_TOPIC)
    np.testing.assert_array_equal(ts, stamps)
    np.testing.assert_allclose(true[-1], [0.3, -0.1, 0.7])
    meta = R.read_metadata(path)
    assert set(meta) == set(rec.RUN_KEYS)  # the one run layout
    assert meta["source"] == rec.SOURCE_NODE and meta["metadata_version"] == rec.METADATA_VERSION
    assert meta["seed"] == 7 and meta["config"]["output_rate_hz"] == 200.0
    assert meta["config"]["errors"]["angle_random_walk_rad_s_rthz"] == 0.0
    params = meta["run"]["parameters"]
    assert params["rate_hz"] == 200.0 and params["record"] is True
    assert "arw" in params["noise"] or "errors" in params
    assert meta["gyro_sim_version"]
    assert "rate_variance_rad2_s2" in meta["figures"]
    # the last diagnostics are written at shutdown
    from gyro_sim.mcap import read_messages

    last = [m for _, _, _, m in read_messages(path, "/diagnostics")][-1]
    names = [st.name for st in last.status]
    assert "gyro_sim: real time" in names
    # everything the node published to the test was recorded (same stamps and values)
    wire = {m.header.stamp.sec * _NS + m.header.stamp.nanosec: m.angular_velocity.x for _, m in imu}
    idx = {int(s): i for i, s in enumerate(stamps)}
    common = [s for s in wire if s in idx]
    assert len(common) >= 0.9 * len(wire)
    assert all(rates[idx[s], 0] == wire[s] for s in common)


def test_recorded_rate_i_is_the_pre_error_model_rate(ros, tmp_path):
    """/gyro_sim/rate_i holds the in-phase channel *before* the error model (as gyro-sim simulate
    writes it), not the published /imu rate: with a turn-on bias the two differ by exactly the
    bias the metadata reports, sample for sample."""
    node, rec_dir, _ = _record_run(ros, tmp_path, 1.5, rate_hz=200.0, seed=11,
                                   **{"errors.turn_on_bias": 0.5})
    assert node.stop(signal.SIGINT) == 0, node.log()
    path = _recording(rec_dir)
    stamps, rates, _, _ = R.read_imu(path)
    ts, rate_i = R.read_vector3(path, R.IN_PHASE_TOPIC)
    np.testing.assert_array_equal(ts, stamps)
    bias = np.asarray(R.read_metadata(path)["figures"]["error_model"]["turn_on_bias_rad_s"])
    assert bias.shape == (3,) and np.abs(bias).max() > 1e-3
    diff = rates - rate_i
    np.testing.assert_allclose(diff, np.broadcast_to(bias, diff.shape), rtol=0, atol=1e-12)


def test_sigkill_leaves_readable_file(ros, tmp_path):
    node, rec_dir, imu = _record_run(ros, tmp_path, 3.0, rate_hz=400.0)
    t_kill = time.monotonic()
    last_wire = max(m.header.stamp.sec * _NS + m.header.stamp.nanosec for _, m in imu)
    node.stopped = True
    node.proc.send_signal(signal.SIGKILL)
    node.proc.wait(10)
    path = _recording(rec_dir)
    assert not R.has_summary(path)
    stamps, rates, _, _ = R.read_imu(path)
    assert len(stamps) > 0 and np.all(np.diff(stamps) == _NS // 400)
    lost = (last_wire - stamps[-1]) / _NS
    assert lost <= 1.2, f"lost {lost:.2f} s of /imu at SIGKILL"
    assert R.read_metadata(path)["gyro_sim_version"]
    assert t_kill  # recorded before the kill


def test_replay_reproduces_imu_on_the_wire(ros, tmp_path):
    node, rec_dir, _ = _record_run(ros, tmp_path, 1.5, rate_hz=400.0)
    assert node.stop(signal.SIGINT) == 0
    path = _recording(rec_dir)
    stamps, rates, cov, _ = R.read_imu(path)

    imu = ros.subscribe_imu(depth=10000, source_time=True)  # the replayer's send times
    proc = ros.popen_cli("replay", path, "--topics", "/imu", "--rate", "2.0",
                         "--wait-for-subscribers", "1", "--delay", "0.3")
    t0 = time.monotonic()
    ros.spin_until(lambda: proc.poll() is not None, 60.0, "replay to finish")
    ros.spin_for(0.3)
    out, err = proc.communicate()
    assert proc.returncode == 0, err
    assert "published" in out
    got_stamps = np.array([m.header.stamp.sec * _NS + m.header.stamp.nanosec for _, m in imu])
    got = np.array([[m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z] for _, m in imu])
    np.testing.assert_array_equal(got_stamps, stamps)  # same samples, same order
    np.testing.assert_array_equal(got, rates)
    np.testing.assert_array_equal([m.angular_velocity_covariance[0] for _, m in imu], cov[:, 0])
    # original timing at x2, judged on the replayer's send times (the DDS source timestamps: a stall of
    # this test process moved a third of its receive times by > 50 ms in CI once): over the middle
    # 80 % of the samples, and 90 % of the samples within 50 ms of the x2 schedule
    arrivals = np.array([t for t, _ in imu])
    i, j = len(arrivals) // 10, len(arrivals) - 1 - len(arrivals) // 10
    span = arrivals[j] - arrivals[i]
    expect = (stamps[j] - stamps[i]) / _NS / 2.0
    assert abs(span - expect) < 0.25 * expect + 0.05, (span, expect)
    off = arrivals - (stamps - stamps[0]) / _NS / 2.0
    assert np.mean(np.abs(off - np.median(off)) < 0.05) >= 0.9, off
    assert time.monotonic() - t0 < 30


def test_replayed_ground_truth_is_re_emulated(ros, tmp_path):
    """A recorded ground-truth Imu topic, replayed, is re-emulated by a node listening to it."""
    from sensor_msgs.msg import Imu

    truth = (0.3, -0.1, 0.7)
    rec_dir = tmp_path / "rec"
    node = ros.start_node({"record": True, "record_dir": str(rec_dir), "input_type": "imu",
                           "rate_hz": 200.0})
    imu = ros.subscribe_imu()
    pub = ros.node.create_publisher(Imu, "imu_truth", 10)

    def send():
        m = Imu()
        m.header.stamp = ros.node.get_clock().now().to_msg()
        m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z = truth
        pub.publish(m)

    timer = ros.node.create_timer(0.01, send)
    ros.wait_for_imu(imu, 20)
    ros.spin_for(1.5)
    timer.cancel()
    assert node.stop(signal.SIGINT) == 0
    path = _recording(rec_dir)
    assert "/imu_truth" in {m.topic for m in rec.read_serialized(path)}

    node2 = ros.start_node({"input_type": "imu", "input_topic": "/imu_truth", "rate_hz": 200.0},
                           extra_args=["-r", "__ns:=/reemu"])  # output /reemu/imu
    out = ros.subscribe_imu("/reemu/imu")
    ros.wait_for_imu(out, 20)
    proc = ros.popen_cli("replay", path, "--topics", "/imu_truth", "--wait-for-subscribers", "1")
    ros.spin_until(lambda: proc.poll() is not None, 60.0, "replay to finish")
    assert proc.returncode == 0, proc.communicate()[1]
    t_end = time.monotonic()
    w = np.array([[m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z]
                  for t, m in out if t_end - 1.0 < t < t_end - 0.2])
    assert len(w) > 50
    from test_ros_node import figures_for, mean_tolerance

    tol = mean_tolerance(figures_for(rate_hz=200.0), np.abs(truth), 0.8)
    assert np.all(np.abs(w.mean(axis=0) - truth) <= tol), (w.mean(axis=0), tol)
    assert node2.alive()
