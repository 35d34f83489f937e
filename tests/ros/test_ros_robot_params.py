"""The node's noise switch and device presets, through real parameters over Fast DDS."""
from __future__ import annotations

import numpy as np
import pytest

from gyro_sim.design.presets import emulator_config
from gyro_sim.emulator import GyroEmulator
from gyro_sim.emulator.figures import NUMERICAL_FLOOR_FS

pytestmark = pytest.mark.ros


def _rates(imu):
    return np.array([[m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z] for _, m in imu])


def test_noise_off_publishes_a_deterministic_rate_and_the_accuracy_floor(ros):
    """noise:=off with the IEEE terms configured: no random source is left, so at a held zero rate
    every sample is the same to 1e-9 of full scale, and the covariance is the accuracy floor."""
    ros.start_node({"rate_hz": 200.0, "noise": "off", "errors.arw": 0.01, "errors.turn_on_bias": 0.5, "seed": 7})
    imu = ros.subscribe_imu()
    ros.wait_for_imu(imu, 150)
    w = _rates(imu[50:])
    full_scale = 34.90658503988659  # errors.range default (rad/s)
    assert np.ptp(w, axis=0).max() < 1e-9 * full_scale, np.ptp(w, axis=0)
    cov = np.reshape(imu[-1][1].angular_velocity_covariance, (3, 3))
    np.testing.assert_allclose(np.diag(cov), (NUMERICAL_FLOOR_FS * full_scale) ** 2)
    assert np.count_nonzero(cov - np.diag(np.diag(cov))) == 0


def test_device_preset_sets_the_device_and_its_operating_point(ros):
    """device_preset:=consumer_1deg_rt_h: the parameters start from the preset (v_dc, Q) and the
    published covariance is the preset device's; a parameter given explicitly still wins."""
    from rclpy.parameter import parameter_value_to_python
    from rclpy.parameter_client import AsyncParameterClient

    ros.start_node({"rate_hz": 200.0, "device_preset": "consumer_1deg_rt_h", "lpf_cutoff_hz": 40.0})
    imu = ros.subscribe_imu()
    ros.wait_for_imu(imu, 20)
    client = AsyncParameterClient(ros.node, "gyro_sim")
    assert client.wait_for_services(timeout_sec=20.0)
    fut = client.get_parameters(["v_dc", "quality_factor", "lpf_cutoff_hz"])
    ros.spin_until(fut.done, 30.0, "parameters")
    got = [parameter_value_to_python(v) for v in fut.result().values]
    want = emulator_config("consumer_1deg_rt_h", output_rate_hz=200.0, lpf_cutoff_hz=40.0)
    assert got == [want.v_dc_v, want.quality_factor, 40.0]
    var = GyroEmulator(want, seed=0).figures()["published_variance_rad2_s2"]
    cov = np.reshape(imu[-1][1].angular_velocity_covariance, (3, 3))
    np.testing.assert_allclose(np.diag(cov), var, rtol=1e-9)
