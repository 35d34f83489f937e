"""The pacer's input subscription (ros_node.polled_input): the CDR field reader against rclpy's own
deserialisation (Fast-CDR), both byte orders, and a live subscription taken outside any executor."""
from __future__ import annotations

import struct
import time

import numpy as np
import pytest

from ros_node.polled_input import PolledInput, decode_input, read_input

pytestmark = pytest.mark.ros


def _imu(rng, frame: str):
    from sensor_msgs.msg import Imu

    m = Imu()
    m.header.stamp.sec, m.header.stamp.nanosec = int(rng.integers(0, 2**31 - 1)), int(rng.integers(0, 10**9))
    m.header.frame_id = frame
    v = rng.normal(size=20)
    m.orientation.x, m.orientation.y, m.orientation.z, m.orientation.w = v[:4]
    m.orientation_covariance = list(rng.normal(size=9))
    m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z = v[4:7]
    m.angular_velocity_covariance = list(rng.normal(size=9))
    m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z = v[7:10]
    m.linear_acceleration_covariance = list(rng.normal(size=9))
    return m


def _vec(rng, frame: str):
    from geometry_msgs.msg import Vector3Stamped

    m = Vector3Stamped()
    m.header.stamp.sec, m.header.stamp.nanosec = int(rng.integers(0, 2**31 - 1)), int(rng.integers(0, 10**9))
    m.header.frame_id = frame
    m.vector.x, m.vector.y, m.vector.z = rng.normal(size=3)
    return m


def _big_endian(m, imu: bool) -> bytes:
    """The message as big-endian plain CDR, written by hand from the layout (so Fast-CDR checks it)."""
    frame = m.header.frame_id.encode() + b"\0"
    body = struct.pack(">iII", m.header.stamp.sec, m.header.stamp.nanosec, len(frame)) + frame
    body += b"\0" * (-len(body) % 8)
    if imu:
        o = m.orientation
        vals = [o.x, o.y, o.z, o.w, *m.orientation_covariance, m.angular_velocity.x, m.angular_velocity.y,
                m.angular_velocity.z, *m.angular_velocity_covariance, m.linear_acceleration.x,
                m.linear_acceleration.y, m.linear_acceleration.z, *m.linear_acceleration_covariance]
    else:
        vals = [m.vector.x, m.vector.y, m.vector.z]
    return b"\x00\x00\x00\x00" + body + struct.pack(f">{len(vals)}d", *vals)


def _expected(m, imu: bool):
    st = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
    if imu:
        a, la = m.angular_velocity, m.linear_acceleration
        return st, (a.x, a.y, a.z), (la.x, la.y, la.z)
    return st, (m.vector.x, m.vector.y, m.vector.z), None


@pytest.mark.parametrize("imu", [True, False], ids=["Imu", "Vector3Stamped"])
def test_reader_matches_rclpy_deserialisation_both_byte_orders(imu):
    """Every frame_id length from 0 to 24 (each alignment of the fields after the header), random
    values, exactly (bit for bit) what Fast-CDR reads; the big-endian bytes are written by hand from
    the layout in the module docstring, and Fast-CDR must read them back to the same message."""
    from rclpy.serialization import deserialize_message, serialize_message

    rng = np.random.default_rng(5)
    make = _imu if imu else _vec
    for n in range(25):
        m = make(rng, "f" * n)
        cls = type(m)
        le = serialize_message(m)
        assert le[:2] == b"\x00\x01"
        assert read_input(le, imu) == _expected(deserialize_message(le, cls), imu)
        be = _big_endian(m, imu)
        back = deserialize_message(be, cls)
        assert _expected(back, imu) == _expected(m, imu)  # the hand-written layout is Fast-CDR's
        assert read_input(be, imu) == _expected(m, imu)


def test_reader_declines_what_it_does_not_understand():
    """Another encapsulation (XCDR2), a truncated buffer or a string length beyond the buffer give None,
    so PolledInput.decode falls back to the full deserialisation."""
    from rclpy.serialization import serialize_message

    rng = np.random.default_rng(6)
    m = _imu(rng, "imu_link")
    raw = serialize_message(m)
    assert read_input(raw, True) is not None
    assert read_input(b"\x00\x07" + raw[2:], True) is None  # XCDR2 little endian
    assert read_input(raw[:-1], True) is None
    assert read_input(raw[:12] + struct.pack("<I", 10**6) + raw[16:], True) is None
    assert read_input(b"", True) is None


def test_live_subscription_in_namespace_taken_in_order_with_receive_times(ros):
    """A PolledInput on a namespaced node: resolved name, counted by the graph, messages taken oldest
    first with the middleware's receive times (ascending, not after the take), none for the executor."""
    import rclpy
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
    from sensor_msgs.msg import Imu

    node = rclpy.create_node("polled_probe", namespace="/robot7", context=ros.context)
    qos = QoSProfile(reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST, depth=1000)
    poll = PolledInput(node, Imu, "imu_truth", qos)
    try:
        assert poll.topic_name == "/robot7/imu_truth"
        pub = ros.node.create_publisher(Imu, "/robot7/imu_truth", qos_profile_sensor_data)
        deadline = time.monotonic() + 10.0
        while poll.get_publisher_count() == 0 or pub.get_subscription_count() == 0:
            assert time.monotonic() < deadline, "no match"
            time.sleep(0.05)
        time.sleep(0.3)
        m = Imu()
        for i in range(200):
            m.angular_velocity.x = float(i)
            pub.publish(m)
        time.sleep(0.3)
        got = []
        while (t := poll.take()) is not None:
            got.append((decode_input(t[0], poll.msg_type)[1][0], t[1]))
        now = time.time_ns()
        assert [g[0] for g in got] == [float(i) for i in range(200)]
        rx = [g[1] for g in got]
        assert all(b >= a for a, b in zip(rx[:-1], rx[1:], strict=True)) and rx[-1] <= now and now - rx[0] < 5e9
        assert all(s.topic_name != poll.topic_name for s in node.subscriptions)  # no executor sees it
    finally:
        poll.destroy()
        poll.destroy()  # idempotent
        node.destroy_node()


def test_tick_takes_input_within_its_budget_then_defers():
    """GyroSimNode._take_inputs on a stub: with a 1 ms budget and 0.3 ms per message it takes the
    messages, oldest first, until the budget is spent (at most 4: after the 4th, >= 1.2 ms), counts one
    deferred tick and leaves the rest queued; an empty queue costs nothing and defers nothing."""
    from types import SimpleNamespace

    from ros_node.node import GyroSimNode

    queue = [(b"m%d" % i, i) for i in range(10)]
    taken = []

    def input_one(raw, rx):
        t_end = time.perf_counter_ns() + 300_000
        while time.perf_counter_ns() < t_end:
            pass
        taken.append((raw, rx))

    stub = SimpleNamespace(_poll=SimpleNamespace(take=lambda: queue.pop(0) if queue else None),
                           _input_one=input_one, _input_budget_ns=1_000_000,
                           counters={"input_deferred_ticks": 0}, _window={"input_deferred": 0})
    GyroSimNode._take_inputs(stub)
    n = len(taken)  # each message takes >= 0.3 ms, so the 4th at the latest overruns 1 ms (fewer if preempted)
    assert 1 <= n <= 4 and [r for r, _ in taken] == [b"m%d" % i for i in range(n)]
    assert stub.counters["input_deferred_ticks"] == 1 and stub._window["input_deferred"] == 1
    assert queue[0] == (b"m%d" % n, n) and len(queue) == 10 - n
    queue.clear()
    taken.clear()
    GyroSimNode._take_inputs(stub)
    assert taken == [] and stub.counters["input_deferred_ticks"] == 1
