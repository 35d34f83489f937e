"""The node's environment (issue 17, part B): an ambient temperature on the ``temperature`` topic
(sensor_msgs/Temperature, degC) or the ``temperature_k`` parameter, a linear acceleration on
``accel_cmd``, the device state in /diagnostics, and the real-device errors as parameters, through
real messages over Fast DDS."""
from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import diag_values

pytestmark = pytest.mark.ros


def _gyro(diags):
    for arr in reversed(diags):
        vals = diag_values(arr)
        for name, d in vals.items():
            if name.endswith(": gyroscope"):
                return d
    return None


def _wait_device_temperature(ros, diags, want_k, timeout=30.0, tol=0.05):
    def close():
        d = _gyro(diags)
        return d is not None and abs(float(d["device temperature [K]"]) - want_k) < tol
    ros.spin_until(close, timeout, f"device temperature {want_k} K in /diagnostics")
    return _gyro(diags)


def test_temperature_topic_and_accel_cmd_move_the_device(ros):
    """40 degC on ``temperature`` (sensor_msgs/Temperature): the device temperature in /diagnostics
    reaches 313.15 K and the drive frequency drops by the model's ~-30 ppm/K;
    1 g on ``accel_cmd`` is reported. The published rate stays finite throughout."""
    from geometry_msgs.msg import Vector3Stamped
    from sensor_msgs.msg import Temperature

    ros.start_node({"rate_hz": 200.0, "axes": 1, "noise": "off", "temperature_input": "topic",
                    "acceleration_input": "accel_cmd", "cross_section_skew_rad": 1.745e-4,
                    "diagnostics_period_s": 0.2})
    imu = ros.subscribe_imu()
    diags = ros.subscribe_diagnostics()
    ros.wait_for_imu(imu, 40)
    d0 = _wait_device_temperature(ros, diags, 300.0)
    f0 = float(d0["drive natural frequency [Hz]"])
    pub_t = ros.node.create_publisher(Temperature, "temperature", 10)
    pub_a = ros.node.create_publisher(Vector3Stamped, "accel_cmd", 10)
    msg_t, msg_a = Temperature(), Vector3Stamped()
    msg_t.temperature = 40.0
    msg_a.vector.z = 9.81

    def send():
        pub_t.publish(msg_t)
        pub_a.publish(msg_a)
        return False

    def both_arrived(d) -> bool:  # the two topics are matched apart: on a busy host one can lag the other
        return (d is not None and abs(float(d["device temperature [K]"]) - 313.15) < 0.05
                and d["linear acceleration [m/s^2]"].split()[-1] == "9.81")

    end = ros.node.get_clock().now().nanoseconds + 30 * 10**9
    while ros.node.get_clock().now().nanoseconds < end:
        send()
        ros.spin_for(0.2)
        if both_arrived(_gyro(diags)):
            break
    d = _wait_device_temperature(ros, diags, 313.15, timeout=5.0)
    f1 = float(d["drive natural frequency [Hz]"])
    assert (f1 / f0 - 1) / 13.15 == pytest.approx(-3.0e-5, rel=0.05)  # the model's TCF at 10 V
    assert int(d["operating-point rebuilds"]) >= 1
    assert d["linear acceleration [m/s^2]"].split()[-1] == "9.81"
    w = np.array([m.angular_velocity.x for _, m in imu[-50:]])
    assert np.isfinite(w).all()


def test_temperature_parameter_is_the_ambient_without_a_rebuild(ros):
    """temperature_input=param: a change of temperature_k moves the ambient (the device follows with
    thermal_time_constant_s) instead of rebuilding the emulator (no emulator reset, no parameter
    rebuild: the device temperature moves gradually)."""
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    ros.start_node({"rate_hz": 200.0, "axes": 1, "noise": "off", "thermal_time_constant_s": 1.0,
                    "diagnostics_period_s": 0.2})
    imu = ros.subscribe_imu()
    diags = ros.subscribe_diagnostics()
    ros.wait_for_imu(imu, 40)
    client = AsyncParameterClient(ros.node, "gyro_sim")
    assert client.wait_for_services(timeout_sec=20.0)
    fut = client.set_parameters([Parameter("temperature_k", value=310.0)])
    ros.spin_until(fut.done, 20.0, "set temperature_k")
    assert fut.result().results[0].successful
    seen = []

    def moving():
        d = _gyro(diags)
        if d is not None:
            seen.append(float(d["device temperature [K]"]))
        return len(seen) > 0 and seen[-1] > 309.0
    ros.spin_until(moving, 30.0, "the device temperature following the ambient")
    mid = [t for t in seen if 300.5 < t < 309.0]
    assert mid, seen  # it passed through intermediate temperatures: a lag, not a jump
    d = _gyro(diags)
    assert float(d["ambient temperature [K]"]) == pytest.approx(310.0)
    assert math.isfinite(imu[-1][1].angular_velocity.x)
