"""No input can silence /imu: out-of-domain commands, a >10 kHz flood of garbage, and emulator resets."""
from __future__ import annotations

import math
import time

import numpy as np
import pytest
from conftest import diag_values

pytestmark = pytest.mark.ros

_NS = 1_000_000_000


def _msg(vec, stamp_ns=0):
    from geometry_msgs.msg import Vector3Stamped

    m = Vector3Stamped()
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(int(stamp_ns), _NS)
    m.vector.x, m.vector.y, m.vector.z = vec
    return m


def _stamps_and_rates(imu):
    st = np.array([m.header.stamp.sec * _NS + m.header.stamp.nanosec for _, m in imu])
    w = np.array([[m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z] for _, m in imu])
    return st, w


def _block_mean_se(x: np.ndarray, block: int = 25):
    """Mean and its standard error from block means (blocks >> the 50 Hz LPF's ~3 ms correlation)."""
    n = (len(x) // block) * block
    means = x[:n].reshape(-1, block, x.shape[1]).mean(axis=1)
    return means.mean(axis=0), means.std(axis=0, ddof=1) / np.sqrt(len(means))


@pytest.mark.parametrize("policy", ["clamp", "reject"])
def test_garbage_flood_then_valid_commands(ros, policy):
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.serialization import serialize_message

    rate_hz = 400.0
    node = ros.start_node({"rate_hz": rate_hz, "input_limit_policy": policy})
    imu = ros.subscribe_imu(depth=20000)
    diags = ros.subscribe_diagnostics()
    pub = ros.node.create_publisher(Vector3Stamped, "angular_rate_cmd", 100)
    ros.wait_for_imu(imu, 20)
    ros.spin_until(lambda: pub.get_subscription_count() >= 1, 10.0, "node subscription")

    good = (0.6, -0.4, 1.1)  # rad/s; the flood's clamped 1e30 reads ~2 rad/s, far from this
    garbage = [(math.nan, 0.0, 0.0), (0.0, math.inf, 0.0), (1e30, -1e30, 1e30), (1e6, 0.0, -1e6),
               (0.0, 0.0, -math.inf), good]
    raws = [serialize_message(_msg(v)) for v in garbage]  # unstamped: never out of order
    flood_s, flood_hz = 2.0, 12_000
    t0 = time.perf_counter()
    k = 0
    while (el := time.perf_counter() - t0) < flood_s:
        due = int(el * flood_hz)
        while k < due:
            pub.publish(raws[k % len(raws)])
            k += 1
        time.sleep(0.0002)
    assert k / flood_s > 10_000, k
    # then valid commands at 100 Hz for 3 s
    t_valid = ros.node.get_clock().now().nanoseconds
    raw_good = serialize_message(_msg(good))
    end = time.monotonic() + 3.0
    while time.monotonic() < end:
        pub.publish(raw_good)
        ros.spin_for(0.01)
    st, w = _stamps_and_rates(imu)
    assert np.all(np.isfinite(w))
    # within 2 s of the flood's end the node publishes at >= 80 % of its rate
    n2 = np.count_nonzero((st > t_valid) & (st <= t_valid + 2 * _NS))
    assert n2 >= 0.8 * 2.0 * rate_hz, n2
    # and tracks the valid command within the noise (after 0.5 s: drive/LPF transients are ~20 ms)
    sel = (st > t_valid + _NS // 2) & (st <= t_valid + 3 * _NS)
    mean, se = _block_mean_se(w[sel])
    assert np.all(np.abs(mean - good) < 5 * se + 1e-6), (mean, se)
    assert np.all(se < 0.1), se  # the check has power: 0.1 rad/s << the 1.4 rad/s a held 1e30 would give

    nd = len(diags)
    ros.spin_until(lambda: len(diags) >= nd + 1, 5.0, "diagnostics")
    d = diag_values(diags[-1])
    inp, rt = d["gyro_sim: input"], d["gyro_sim: real time"]
    n_out = int(inp["out of domain"])
    assert n_out > 0, inp  # counted (best effort: some flood samples may be lost on the wire)
    assert inp["input limit policy"] == policy
    assert int(inp["rejected non-finite"]) > 0
    assert int(rt["emulator resets"]) == 0 and int(rt["errors"]) == 0, rt
    warn = [diag_values(a)["gyro_sim: input"] for a in diags if int(diag_values(a)["gyro_sim: input"]
                                                                    ["out of domain in window"]) > 0]
    assert warn and all(x["_level"] == 1 for x in warn), warn  # WARN while it happens
    assert node.alive()
    log = node.log()
    assert "outside the validity domain" in log
    assert log.count("outside the validity domain") < n_out  # throttled
    assert "Traceback" not in log and "tick failed" not in log


def test_non_finite_state_rebuilds_the_emulator_and_keeps_publishing(ros):
    """Defence in depth, in process: poison the emulator state; /imu goes on within max_catchup_s."""
    from rclpy.parameter import Parameter

    from ros_node.node import GyroSimNode

    rate_hz = 400.0
    gs = GyroSimNode(context=ros.context, parameter_overrides=[Parameter("rate_hz", value=rate_hz),
                                                               Parameter("diagnostics_period_s", value=0.2)])
    ros.executor.add_node(gs)
    try:
        imu = ros.subscribe_imu()
        diags = ros.subscribe_diagnostics()
        ros.wait_for_imu(imu, 40)
        with gs._lock:
            old = gs.emulator
            if old._out_int is not None:  # what a defect in the core would do
                old._out_int.s[:] = np.nan
            else:
                old._z[:] = np.nan
            t_poison = gs.get_clock().now().nanoseconds
        ros.spin_for(1.5)
        st, w = _stamps_and_rates(imu)
        after = st > t_poison
        assert np.all(np.isfinite(w))
        assert gs.emulator is not old
        assert gs.counters["emulator_resets"] == 1, gs.counters
        gaps = np.diff(st[st > t_poison - _NS // 10])
        assert gaps.max() <= gs._values["max_catchup_s"] * _NS, gaps.max() / _NS
        assert np.count_nonzero(after) >= 0.8 * 1.5 * rate_hz * 0.8
        errs = [diag_values(a)["gyro_sim: real time"] for a in diags]
        hit = [e for e in errs if int(e["emulator resets in window"]) > 0]
        assert hit and hit[0]["_level"] == 2 and "emulator reset" in hit[0]["_message"], errs[-1]
        assert errs[-1]["emulator resets"] == "1"
    finally:
        gs.close()
        ros.executor.remove_node(gs)
        gs.destroy_node()
