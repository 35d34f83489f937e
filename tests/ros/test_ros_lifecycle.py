"""lifecycle:=true: the node as a managed node, driven through the real lifecycle_msgs services.

The node is its own process; this test process is the lifecycle manager (an rclpy client).
"""
from __future__ import annotations

import time

import numpy as np
import pytest
from conftest import diag_values

pytestmark = pytest.mark.ros

_NS = 1_000_000_000
RATE_HZ = 200.0
PERIOD_NS = _NS // int(RATE_HZ)


class Manager:
    """Client side of /gyro_sim/change_state and /gyro_sim/get_state."""

    def __init__(self, ros, node="/gyro_sim"):
        from lifecycle_msgs.srv import ChangeState, GetState

        self.ros = ros
        self.change = ros.node.create_client(ChangeState, f"{node}/change_state")
        self.get = ros.node.create_client(GetState, f"{node}/get_state")
        ros.spin_until(lambda: self.change.service_is_ready() and self.get.service_is_ready(), 30.0,
                       "lifecycle services")

    def _call(self, client, req):
        fut = client.call_async(req)
        self.ros.spin_until(fut.done, 15.0, "lifecycle service response")
        return fut.result()

    def state(self) -> str:
        from lifecycle_msgs.srv import GetState

        return self._call(self.get, GetState.Request()).current_state.label

    def transition(self, label: str) -> bool:
        from lifecycle_msgs.srv import ChangeState

        req = ChangeState.Request()
        req.transition.label = label
        return self._call(self.change, req).success


def _subscribe_rosout(ros):
    from rcl_interfaces.msg import Log
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    got: list = []
    qos = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
    ros.node.create_subscription(Log, "/rosout", got.append, qos)
    return got


def _stamps(imu, start=0):
    return np.array([m.header.stamp.sec * _NS + m.header.stamp.nanosec for _, m in imu[start:]], dtype=np.int64)


def test_managed_node_through_its_states(ros):
    node = ros.start_node({"lifecycle": True, "rate_hz": RATE_HZ, "noise": "off"})
    mgr = Manager(ros)
    imu = ros.subscribe_imu()
    diags = ros.subscribe_diagnostics()
    assert mgr.state() == "unconfigured"
    ros.spin_for(1.0)
    assert not imu and not diags, "an unconfigured node publishes nothing"

    assert mgr.transition("configure") and mgr.state() == "inactive"
    ros.spin_for(1.0)
    assert not imu and not diags, "an inactive node publishes nothing"

    assert mgr.transition("activate") and mgr.state() == "active"
    ros.spin_until(lambda: len(imu) >= 20, 10.0, "/imu after activate")
    # the rate from the stamps of 1.5 s, counted after a margin for delivery (not from arrivals, which
    # also count this process's own receive hiccups on a loaded machine)
    t_mark = ros.node.get_clock().now().nanoseconds
    ros.spin_for(2.0)
    st = _stamps(imu)
    rate = np.count_nonzero((st > t_mark) & (st <= t_mark + 1_500_000_000)) / 1.5
    assert 0.9 * RATE_HZ <= rate <= 1.1 * RATE_HZ, rate
    ros.spin_until(lambda: len(diags) >= 1, 5.0, "/diagnostics while active")

    assert mgr.transition("deactivate") and mgr.state() == "inactive"
    ros.spin_for(0.3)  # messages already in flight
    before = _stamps(imu)
    n_before, d_before = len(imu), len(diags)
    ros.spin_for(1.5)
    assert len(imu) == n_before, f"{len(imu) - n_before} /imu messages while inactive"
    assert len(diags) == d_before

    t_act = time.time_ns()
    assert mgr.transition("activate")
    ros.spin_until(lambda: len(imu) >= n_before + 100, 10.0, "/imu after re-activate")
    after = _stamps(imu, n_before)
    # the time base is kept: the same 5 ms grid (integer ns) before and after
    assert np.all((after - before[0]) % PERIOD_NS == 0), "stamps after re-activate off the old grid"
    assert np.all(np.diff(after) == PERIOD_NS)
    # no catch-up burst: the first sample after re-activate is a fresh grid point, not the inactive time
    assert after[0] - before[-1] >= 1.5 * _NS, (after[0] - before[-1]) / _NS
    assert after[0] >= t_act - 2 * PERIOD_NS
    ros.spin_until(lambda: len(diags) > d_before, 5.0, "/diagnostics after re-activate")
    rt = diag_values(diags[-1])["gyro_sim: real time"]
    assert int(rt["skipped while inactive"]) >= 1.5 * RATE_HZ, rt

    assert mgr.transition("deactivate") and mgr.transition("cleanup") and mgr.state() == "unconfigured"
    assert mgr.transition("shutdown") and mgr.state() == "finalized"
    assert node.alive(), node.log()
    assert node.stop() == 0, node.log()


def test_configure_failure_stays_unconfigured_with_the_reason(ros):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    rosout = _subscribe_rosout(ros)
    node = ros.start_node({"lifecycle": True, "rate_hz": RATE_HZ, "v_dc": 40.0})
    mgr = Manager(ros)
    assert mgr.state() == "unconfigured"
    assert not mgr.transition("configure")
    assert mgr.state() == "unconfigured"
    ros.spin_until(lambda: any("configure failed" in m.msg for m in rosout), 10.0, "the reason on /rosout")
    reason = next(m for m in rosout if "configure failed" in m.msg)
    assert "pull-in" in reason.msg and "v_dc" in reason.msg, reason.msg
    assert reason.level == 40  # ERROR
    assert "pull-in" in node.log()

    # fix the parameter, configure again, publish; SIGINT while active ends the process cleanly
    client = ros.node.create_client(SetParameters, "/gyro_sim/set_parameters")
    ros.spin_until(client.service_is_ready, 10.0, "set_parameters")
    p = Parameter(name="v_dc", value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=10.0))
    fut = client.call_async(SetParameters.Request(parameters=[p]))
    ros.spin_until(fut.done, 10.0, "set v_dc")
    assert fut.result().results[0].successful
    assert mgr.transition("configure") and mgr.transition("activate") and mgr.state() == "active"
    imu = ros.subscribe_imu()
    ros.spin_until(lambda: len(imu) >= 20, 10.0, "/imu after the fixed configure")
    assert node.stop() == 0, node.log()


def test_sigint_in_unconfigured_state_exits_cleanly(ros):
    node = ros.start_node({"lifecycle": True})
    mgr = Manager(ros)
    assert mgr.state() == "unconfigured"
    assert node.stop() == 0, node.log_path.read_text()
    assert "Traceback" not in node.log_path.read_text()
