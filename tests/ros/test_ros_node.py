"""The node as a product: commanded rate in, sensor_msgs/Imu out (real rclpy + Fast DDS)."""
from __future__ import annotations

import functools

import numpy as np
import pytest
from conftest import diag_values

pytestmark = pytest.mark.ros

_NS = 1_000_000_000


def _stamp(m) -> int:
    return m.header.stamp.sec * _NS + m.header.stamp.nanosec


def _cmd_publisher(ros, rate=(0.0, 0.0, 0.0), topic="angular_rate_cmd", hz=50.0):
    """Publishes a (mutable) commanded rate at `hz` from the test node; returns the rate list."""
    from geometry_msgs.msg import Vector3Stamped

    pub = ros.node.create_publisher(Vector3Stamped, topic, 10)
    state = {"rate": list(rate)}

    def send():
        m = Vector3Stamped()
        m.header.stamp = ros.node.get_clock().now().to_msg()
        m.header.frame_id = "base_link"
        m.vector.x, m.vector.y, m.vector.z = state["rate"]
        pub.publish(m)

    ros.node.create_timer(1.0 / hz, send)
    return state


def figures_for(**ros_values):
    """The emulator's figures for the node's parameters (same mapping as the node), cached."""
    return _figures(tuple(sorted(ros_values.items())))


@functools.lru_cache(maxsize=None)
def _figures(items):
    from gyro_sim.emulator import GyroEmulator
    from ros_node.params import build_config

    return GyroEmulator(build_config(dict(items)), seed=0).figures()


def _first(figures, *keys, default=0.0):
    for k in keys:
        if k in figures:
            return np.asarray(figures[k], float)
    return np.asarray(default, float)


def mean_tolerance(figures: dict, rate: np.ndarray, seconds: float, k: float = 5.0) -> np.ndarray:
    """What the emulator states: scale-factor accuracy, bias, and noise of a `seconds` mean.

    The published noise is low-passed: a mean over T seconds has ~2 ENBW T independent samples.
    """
    sigma = np.sqrt(np.asarray(figures["rate_variance_rad2_s2"], float))
    enbw = float(np.max(_first(figures, "lpf_enbw_hz", "bandwidth_hz", default=50.0)))
    sf_rel = np.abs(1.0 - _first(figures, "scale_factor_calibration_ratio", default=1.0))
    sf_rel = sf_rel + np.abs(_first(figures, "error_model.scale_factor_error", default=0.0))
    bias = np.abs(_first(figures, "error_model.turn_on_bias_rad_s", default=0.0))
    return sf_rel * np.abs(rate) + bias + k * sigma / np.sqrt(2 * enbw * seconds) + 1e-9


def test_tracks_rates_stamps_covariance_frame(ros):
    rate_hz = 400.0
    node = ros.start_node({"frame_id": "gyro_test_frame", "rate_hz": rate_hz})
    imu = ros.subscribe_imu()
    cmd = _cmd_publisher(ros, (2.0, -1.0, 3.0))
    ros.wait_for_imu(imu, 20)
    ros.spin_for(0.6)  # settle on the command
    start = len(imu)
    ros.spin_for(2.0)
    window = [m for _, m in imu[start:]]
    assert node.alive(), node.log()

    figures = figures_for(rate_hz=rate_hz)
    w = np.array([[m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z] for m in window])
    true = np.array(cmd["rate"])
    tol = mean_tolerance(figures, true, len(w) / rate_hz)
    err = np.abs(w.mean(axis=0) - true)
    assert np.all(err <= tol), f"mean {w.mean(axis=0)} vs commanded {true}, |err| {err} > tol {tol}"

    # stamps: strictly monotonic on an exact 1/rate grid, delivered at the configured rate
    stamps = np.array([_stamp(m) for _, m in imu], dtype=np.int64)
    d = np.diff(stamps)
    assert np.all(d > 0), "stamps not strictly increasing"
    period = _NS / rate_hz
    assert abs(np.median(d) - period) <= 1, np.median(d)
    assert np.mean(np.abs(d - period) <= 1) >= 0.98, "stamp grid has gaps"
    span = (stamps[-1] - stamps[start]) / _NS
    assert len(window) >= 0.95 * span * rate_hz

    # covariance is the model's figure, REP-145 flags, frame
    var = np.asarray(figures["rate_variance_rad2_s2"], float)
    for m in window[:5] + window[-5:]:
        cov = np.asarray(m.angular_velocity_covariance).reshape(3, 3)
        np.testing.assert_allclose(np.diag(cov), var, rtol=1e-12)
        assert np.count_nonzero(cov - np.diag(np.diag(cov))) == 0
        assert m.orientation_covariance[0] == -1.0
        assert m.linear_acceleration_covariance[0] == -1.0
        assert m.header.frame_id == "gyro_test_frame"
    # the published samples really have that variance (+-35 %)
    resid = w - w.mean(axis=0)
    np.testing.assert_allclose(resid.var(axis=0), var, rtol=0.35)


def test_imu_truth_input_stale_zero_policy_and_diagnostics(ros):
    from sensor_msgs.msg import Imu

    node = ros.start_node({"input_type": "imu", "input_topic": "truth", "stale_policy": "zero",
                           "input_timeout_s": 0.3, "rate_hz": 200.0})
    imu = ros.subscribe_imu()
    diags = ros.subscribe_diagnostics()
    pub = ros.node.create_publisher(Imu, "truth", 10)

    def send():
        m = Imu()
        m.header.stamp = ros.node.get_clock().now().to_msg()
        m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z = 0.0, 0.0, 2.0
        pub.publish(m)

    timer = ros.node.create_timer(0.02, send)
    ros.wait_for_imu(imu, 20)
    ros.spin_for(2.0)
    figures = figures_for(rate_hz=200.0)
    z_on = np.mean([m.angular_velocity.z for _, m in imu[-300:]])
    assert abs(z_on - 2.0) < mean_tolerance(figures, np.full(3, 2.0), 1.5)[2], z_on
    fresh = [diag_values(a) for a in diags]
    assert fresh and fresh[-1]["gyro_sim: input"]["stale"] == "False"
    assert fresh[-1]["gyro_sim: input"]["type"] == "Imu"
    timer.cancel()  # input goes stale: policy zero
    n0 = len(diags)
    ros.spin_for(1.0)
    ros.spin_until(lambda: len(diags) > n0 + 1, 5.0, "diagnostics after staleness")
    z_off = np.mean([m.angular_velocity.z for _, m in imu[-100:]])
    assert abs(z_off) < mean_tolerance(figures, np.zeros(3), 0.5)[2], z_off
    last = diag_values(diags[-1])
    inp = last["gyro_sim: input"]
    assert inp["stale"] == "True" and inp["_level"] == 1 and "stale" in inp["_message"]
    gyro = last["gyro_sim: gyroscope"]
    for key in ("x: drive amplitude [m]", "x: drive frequency [Hz]", "x: locked", "x: quadrature [rad/s]",
                "pull-in margin [-]"):
        assert key in gyro, key
    rt = last["gyro_sim: real time"]
    for key in ("lag [s]", "late ticks", "dropped samples"):
        assert key in rt, key
    assert float(rt["lag [s]"]) < 0.5
    assert node.alive()


def test_use_sim_time_stamps_follow_clock(ros):
    from builtin_interfaces.msg import Time
    from rclpy.qos import QoSProfile
    from rosgraph_msgs.msg import Clock

    node = ros.start_node({"use_sim_time": True, "rate_hz": 200.0})
    imu = ros.subscribe_imu()
    clock_pub = ros.node.create_publisher(Clock, "/clock", QoSProfile(depth=10))
    sim = {"t": 1000 * _NS}

    def tick():
        sim["t"] += 10_000_000  # 10 ms of sim time per 10 ms of wall time
        s, ns = divmod(sim["t"], _NS)
        clock_pub.publish(Clock(clock=Time(sec=s, nanosec=ns)))

    ros.node.create_timer(0.01, tick)
    ros.wait_for_imu(imu, 30)
    ros.spin_for(0.5)
    assert len(imu) > 50
    stamps = np.array([_stamp(m) for _, m in imu], dtype=np.int64)
    assert np.all(np.diff(stamps) > 0)
    assert stamps[0] > 1000 * _NS and stamps[-1] <= sim["t"]
    assert abs(stamps[-1] - sim["t"]) < 0.5 * _NS  # sim time, nowhere near wall time
    assert np.median(np.diff(stamps)) == 5_000_000
    assert node.alive()
