"""``gyro_sim.testing.emulate``: the ROS-free twin of the lock-step node (its node-side equality is in
tests/ros/test_pytest_plugin_lockstep.py). Here: against a batch run of the emulator (the same
process, 1e-12 rad/s: the batch and the one-period path differ only in rounding), a
callable profile equals its array, the covariance is the stated one, and bad input is one line."""
from __future__ import annotations

import numpy as np
import pytest

from gyro_sim.emulator import EmulatorConfig, GyroEmulator
from gyro_sim.emulator.figures import angular_velocity_covariance
from gyro_sim.testing import emulate


def _profile(t):
    return (0.5 * np.sin(2 * np.pi * 3 * t), -0.2, 0.1 * t)


def test_emulate_is_the_emulator_one_period_at_a_time():
    rows = np.array([_profile(k / 400.0) for k in range(300)])
    got = emulate(_profile, seconds=0.75, seed=4)
    np.testing.assert_array_equal(got.rate_rad_s, emulate(rows, seed=4).rate_rad_s)
    batch = GyroEmulator(EmulatorConfig.make(), seed=4).run(rows)
    assert np.max(np.abs(got.rate_rad_s - batch.rate_rad_s)) <= 1e-12
    assert np.std(got.rate_rad_s) > 0.1  # the noise is there: the draws line up
    np.testing.assert_array_equal(got.stamp_ns, (np.arange(1, 301) * 2_500_000))
    cov = np.asarray(angular_velocity_covariance(GyroEmulator(EmulatorConfig.make(), seed=4).figures()))
    np.testing.assert_array_equal(got.covariance[0].ravel(), cov)


@pytest.mark.parametrize("args, kw, match", [
    ((lambda t: (0, 0, 0),), {}, "give seconds="),
    ((np.zeros((5, 2)),), {}, r"expected \(n, 3\)"),
    ((np.full((5, 3), np.nan),), {}, "finite"),
])
def test_bad_profiles_are_one_line_errors(args, kw, match):
    with pytest.raises(ValueError, match=match):
        emulate(*args, **kw)
