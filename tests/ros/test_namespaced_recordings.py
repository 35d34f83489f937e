"""A namespaced node's recording (``/robot1/imu``): analysed without --imu-topic, replayed as recorded,
with its namespace stripped or replaced (no ROS needed: the topic choice and the remapping)."""
from __future__ import annotations

import pytest

from gyro_sim.analysis.loading import choose_imu_topic, choose_reference_topic
from gyro_sim.validation import UserError
from ros_node.replay import remap_namespace

TOPICS = {"/robot1/imu": "sensor_msgs/msg/Imu", "/robot1/gyro_sim/true_rate": "geometry_msgs/msg/Vector3Stamped",
          "/robot1/gyro_sim/rate_in_phase": "geometry_msgs/msg/Vector3Stamped",
          "/robot1/angular_rate_cmd": "geometry_msgs/msg/Vector3Stamped",
          "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray"}


def test_analysis_finds_the_namespaced_topics_without_options():
    assert choose_imu_topic(TOPICS, None, "f.mcap")[0] == "/robot1/imu"
    assert choose_reference_topic(TOPICS, None, "f.mcap") == "/robot1/gyro_sim/true_rate"
    two = dict(TOPICS, **{"/robot2/gyro_sim/true_rate": "geometry_msgs/msg/Vector3Stamped"})
    # two true_rate topics: not guessed; the only command topic is the reference then
    assert choose_reference_topic(two, None, "f.mcap") == "/robot1/angular_rate_cmd"


def test_replay_remaps_the_recorded_namespace():
    msgs = [(1, t, b"x") for t in TOPICS]
    chans = {t: ("type", {}) for t in TOPICS}
    m, c = remap_namespace((msgs, chans), "/robot1", "")
    assert {t for _, t, _ in m} == {"/imu", "/gyro_sim/true_rate", "/gyro_sim/rate_in_phase", "/angular_rate_cmd",
                                     "/diagnostics"}
    assert set(c) == {t for _, t, _ in m}
    m, _ = remap_namespace((msgs, chans), "/robot1", "/robot7")
    assert "/robot7/imu" in {t for _, t, _ in m} and "/diagnostics" in {t for _, t, _ in m}
    m, _ = remap_namespace(([(1, "/imu", b"x"), (2, "/diagnostics", b"y")], {}), "/", "/robot3")
    assert [t for _, t, _ in m] == ["/robot3/imu", "/diagnostics"]  # a root recording moved under robot3
    with pytest.raises(UserError, match="not a ROS namespace"):
        remap_namespace((msgs, chans), "/robot1", "robot 2")
