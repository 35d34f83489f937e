"""Bad input never crashes the node: it is counted, warned about (throttled), and skipped."""
from __future__ import annotations

import math
import time

import numpy as np
import pytest
from conftest import diag_values

pytestmark = pytest.mark.ros

_NS = 1_000_000_000


def _msg(vec, stamp_ns):
    from geometry_msgs.msg import Vector3Stamped

    m = Vector3Stamped()
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(int(stamp_ns), _NS)
    m.vector.x, m.vector.y, m.vector.z = vec
    return m


def test_nan_inf_out_of_order_and_flood(ros):
    from geometry_msgs.msg import Vector3Stamped

    rate_hz = 400.0
    node = ros.start_node({"rate_hz": rate_hz})
    imu = ros.subscribe_imu()
    diags = ros.subscribe_diagnostics()
    pub = ros.node.create_publisher(Vector3Stamped, "angular_rate_cmd", 100)
    ros.wait_for_imu(imu, 20)
    ros.spin_until(lambda: pub.get_subscription_count() >= 1, 10.0, "node subscription")

    good = (0.1, 0.2, 0.3)
    for _ in range(30):  # the first ones may go out before the node's reader matched
        now = ros.node.get_clock().now().nanoseconds
        pub.publish(_msg(good, now))
        ros.spin_for(0.01)
    ros.spin_for(0.05)
    bad_values = [(math.nan, 0.0, 0.0), (0.0, math.inf, 0.0), (0.0, 0.0, -math.inf),
                  (math.nan, math.nan, math.nan)] * 5
    # paced (20 ms) so that a loaded machine does not lose best-effort samples on the wire
    for i, v in enumerate(bad_values):
        pub.publish(_msg(v, now + (i + 1) * 1_000_000))
        ros.spin_for(0.02)
    n_ooo = 15
    for i in range(n_ooo):  # finite, but older than the last accepted stamp
        pub.publish(_msg((5.0, 5.0, 5.0), now - (i + 1) * 10_000_000))
        ros.spin_for(0.02)
    ros.spin_for(0.3)
    w = np.array([[m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z] for _, m in imu[-60:]])
    assert np.all(np.isfinite(w))
    assert np.all(np.abs(w.mean(axis=0) - good) < 1.0), w.mean(axis=0)  # neither NaN nor 5 rad/s got in

    # flood: 10 000 commands/s for 2 s (pre-serialized, so this process can keep up); the
    # test reader's deep history keeps /imu meanwhile, counted afterwards by stamp
    from rclpy.serialization import serialize_message

    flood_s, flood_hz = 2.0, 10_000
    ros.spin_until(lambda: len(diags) >= 1, 5.0, "diagnostics before the flood")
    d_before = diags[-1]
    base = ros.node.get_clock().now().nanoseconds
    raw = serialize_message(_msg(good, base))  # equal stamps: in order, all accepted
    t0 = time.perf_counter()
    k = 0
    while (el := time.perf_counter() - t0) < flood_s:
        due = int(el * flood_hz)
        while k < due:
            pub.publish(raw)
            k += 1
        time.sleep(0.0002)
    t_flood_end = ros.node.get_clock().now().nanoseconds
    ros.spin_for(0.5)
    assert k >= 0.95 * flood_s * flood_hz, k
    stamps = np.array([m.header.stamp.sec * _NS + m.header.stamp.nanosec for _, m in imu])
    assert np.all(np.diff(stamps) > 0)
    during = np.count_nonzero((stamps > base) & (stamps <= t_flood_end))
    expected = rate_hz * (t_flood_end - base) / _NS
    nd = len(diags)
    ros.spin_until(lambda: len(diags) >= nd + 1, 5.0, "diagnostics")
    rt = diag_values(diags[-1])["gyro_sim: real time"]
    # the node published at its rate (its own counter, between diagnostics around the flood)
    def published(arr):
        return int(diag_values(arr)["gyro_sim: real time"]["published"]), (
            arr.header.stamp.sec * _NS + arr.header.stamp.nanosec)

    (p0, s0), (p1, s1) = published(d_before), published(diags[-1])
    assert (p1 - p0) >= 0.95 * rate_hz * (s1 - s0) / _NS, (p1 - p0, (s1 - s0) / _NS, rt)
    assert int(rt["dropped samples"]) == 0, rt  # never had to skip ahead
    # and kept up: its lag stayed under the catch-up limit (max_catchup_s, 0.5 s, beyond which it would skip
    # ahead and drop samples). The flood (25x the output rate, this process saturating the other core)
    # starves the pacer of the GIL for a while: six runs on a 2-core machine gave 0.01-0.36 s (a clean-clone
    # suite 0.36 s), so half the limit, the bound before, was not a property of the node
    assert float(rt["max lag in window [s]"]) < 0.5, rt
    # on the wire: best effort, and this process saturates a core with the flood while its
    # DDS threads receive, so some /imu samples may be lost here, not in the node
    assert during >= 0.5 * expected, (during, expected, rt)
    assert node.alive(), node.log()

    # the diagnostics counted every rejection; the node is still publishing at its rate
    nd = len(diags)
    ros.spin_until(lambda: len(diags) >= nd + 2, 5.0, "diagnostics")
    inp = diag_values(diags[-1])["gyro_sim: input"]
    assert int(inp["rejected non-finite"]) == len(bad_values), inp
    assert int(inp["rejected out-of-order"]) == n_ooo, inp
    assert int(inp["rejected"]) == len(bad_values) + n_ooo
    assert int(inp["accepted"]) >= 1
    rt = diag_values(diags[-1])["gyro_sim: real time"]
    assert int(rt["errors"]) == 0
    assert int(rt["dropped samples"]) == 0, rt
    assert int(inp["accepted"]) >= 1000, inp  # the flood did get in
    # still publishing at its rate: the samples stamped in one second, counted after a margin for delivery
    # (counting arrivals during a 1 s spin also counted this process's own receive hiccups)
    t_mark = ros.node.get_clock().now().nanoseconds
    ros.spin_for(1.5)
    st = np.array([m.header.stamp.sec * _NS + m.header.stamp.nanosec for _, m in imu])
    assert np.count_nonzero((st > t_mark) & (st <= t_mark + _NS)) >= 0.9 * rate_hz
    log = node.log()
    assert "rejected non-finite" in log and "out-of-order" in log
    # throttled: far fewer warnings than rejections
    assert log.count("rejected non-finite") < len(bad_values)
    assert "Traceback" not in log
