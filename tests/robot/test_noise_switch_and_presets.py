"""Robotics workflows, core and CLI side: the noise switch, device presets, the MCAP topic pick.

The ROS side (node parameters ``noise`` and ``device_preset``) is in ``tests/ros/test_ros_robot_params.py``.
"""
from __future__ import annotations

import numpy as np
import pytest

from gyro_sim import mcap as rec
from gyro_sim.cli import app
from gyro_sim.design.presets import emulator_config, load_preset
from gyro_sim.emulator import EmulatorConfig, GyroEmulator
from gyro_sim.emulator.figures import NUMERICAL_FLOOR_FS, angular_velocity_covariance
from gyro_sim.runs.profiles import profile_from_mcap
from gyro_sim.validation import ParameterError, UserError

#: every seeded source configured on, so that "off" has something to switch off
LOUD = dict(angle_random_walk_rad_s_rthz=2e-3, bias_instability_rad_s=1e-3, rate_random_walk_rad_s_rts=1e-4,
            turn_on_bias_sigma_rad_s=0.05, scale_factor_sigma_ppm=500.0, misalignment_sigma_rad=1e-3,
            cross_axis_sigma=1e-3, axis_mismatch_fraction=0.01)


def _run(seed, n=800, **kw):
    emu = GyroEmulator(EmulatorConfig.make(**kw), seed=seed)
    return emu, emu.run(np.tile([0.3, -0.2, 0.1], (n, 1))).rate_rad_s


def test_noise_off_is_deterministic_and_seed_independent():
    _, a = _run(1, noise="off", **LOUD)
    _, b = _run(2, noise="off", **LOUD)
    assert np.array_equal(a, b)
    _, c = _run(1, noise="physical", **LOUD)
    _, d = _run(2, noise="physical", **LOUD)
    assert not np.array_equal(c, d)
    # and "off" reads the true rate once settled (no mismatch, no seeded scale-factor error)
    assert np.allclose(a[-1], [0.3, -0.2, 0.1], atol=1e-4)


def test_noise_off_publishes_the_accuracy_floor_not_unknown():
    """REP-145: an all-zero covariance means "unknown"; a deterministic output publishes the
    integrators' accuracy floor (1e-9 of full scale) squared instead."""
    emu, _ = _run(1, n=10, noise="off")
    figs = emu.figures()
    fs = emu.config.errors.measurement_range_rad_s
    assert np.all(figs["rate_variance_rad2_s2"] == 0.0)
    assert np.allclose(figs["published_variance_rad2_s2"], (NUMERICAL_FLOOR_FS * fs) ** 2)
    cov = angular_velocity_covariance(figs)
    assert all(cov[4 * i] > 0 for i in range(3)) and cov[1] == 0.0


def test_ieee_only_keeps_the_configured_terms_and_drops_the_physics():
    """White ARW N alone: per-sample variance N^2 fs, checked against 5 standard errors of 10
    block variances; the physical noise (0.31 rad/s per sample) would be 240x larger."""
    n_arw = 2e-3  # rad/s/sqrt(Hz)
    emu, x = _run(4, n=40400, noise="ieee_only", angle_random_walk_rad_s_rthz=n_arw)
    blocks = x[400:].reshape(10, -1, 3).var(axis=1).ravel()
    want = n_arw**2 * 400.0
    assert abs(blocks.mean() - want) < 5 * blocks.std(ddof=1) / np.sqrt(len(blocks))
    assert np.allclose(emu.figures()["published_variance_rad2_s2"], want, rtol=1e-6)
    assert emu.figures()["arw_physical_rad_s_rthz"].max() == 0.0


def test_noise_mode_is_validated():
    with pytest.raises(ParameterError, match="noise"):
        EmulatorConfig(noise="quiet")


def test_simulate_noise_and_device_options(tmp_path):
    outs = []
    for seed in (1, 2):
        out = tmp_path / f"off{seed}.mcap"
        assert app.main(["simulate", "--profile", "step", "--duration", "1", "--noise", "off", "--seed", str(seed),
                         "--out", str(out), "--quiet"]) == 0
        outs.append(rec.read_imu_arrays(str(out))["angular_velocity"])
    assert np.array_equal(outs[0], outs[1])
    out = tmp_path / "consumer.mcap"
    assert app.main(["simulate", "--profile", "zero", "--duration", "1", "--device", "consumer_1deg_rt_h",
                     "--out", str(out), "--quiet"]) == 0
    meta = rec.read_metadata(str(out))
    design = load_preset("consumer_1deg_rt_h")
    want = emulator_config("consumer_1deg_rt_h")
    assert meta["config"]["v_dc_v"] == want.v_dc_v and meta["config"]["quality_factor"] == want.quality_factor
    assert meta["config"]["device"]["gap_m"] == pytest.approx(design["device"].gap_m)
    # an option given on the command line wins over the preset
    out2 = tmp_path / "consumer_q.mcap"
    assert app.main(["simulate", "--profile", "zero", "--duration", "1", "--device", "consumer_1deg_rt_h",
                     "--q", "150", "--out", str(out2), "--quiet"]) == 0
    meta2 = rec.read_metadata(str(out2))
    assert meta2["config"]["quality_factor"] == 150.0 and meta2["config"]["damping_model"] == "constant_q"
    assert meta["config"]["damping_model"] == want.damping_model == "physical"  # the preset's own damping


def _recording(path, topics):
    with rec.McapRecorder(path) as r:
        t = np.arange(1, 101) * 10_000_000
        for topic, kind in topics:
            if kind == "imu":
                r.write_imu_batch(t, np.full((100, 3), 0.25), np.zeros(9), topic=topic)
            else:
                for k in range(100):
                    r.write_vector3_stamped(topic, int(t[k]), [0.25, 0.0, 0.0])


def test_mcap_profile_picks_the_only_rate_topic_or_lists_the_candidates(tmp_path):
    one = tmp_path / "one.mcap"
    _recording(one, [("/imu_truth", "imu")])
    w = profile_from_mcap(one, 400.0, 3)
    assert np.allclose(w[-1], 0.25)
    two = tmp_path / "two.mcap"
    _recording(two, [("/imu_truth", "imu"), ("/robot/rate", "vec")])
    with pytest.raises(UserError) as info:
        profile_from_mcap(two, 400.0, 3)
    msg = str(info.value)
    assert "/imu_truth (sensor_msgs/msg/Imu)" in msg and "/robot/rate (geometry_msgs/msg/Vector3Stamped)" in msg
    assert "--topic" in msg and "\n" not in msg
