"""The split recording's piece factory (:meth:`ros_node.recording.RecordingMixin._open_recorder`) on a stand-in
node: every piece carries the node's configuration, and the configuration is converted once, not per piece.

Why once: ``EmulatorConfig.to_dict`` goes through ``dataclasses.asdict``/``fields``, which build tuples of 8
and 18 items; CPython 3.11 keeps freed tuples on a free list per size, and nothing else a node does draws
from those two, so converting per piece held ~0.47 kB a piece (5 s pieces: ~0.34 MB/h) until the lists
filled at ~0.56 MB. Found in a tight loop of 4000 pieces (the lists' counts +1 and +2 a piece).
"""
from __future__ import annotations

import pytest

pytestmark = pytest.mark.ros


class _Param:
    def __init__(self, value):
        self.value = value


class _Logger:
    def __getattr__(self, name):  # warn, info, error: the factory logs nothing on this path
        return lambda *a, **k: None


def _stand_in(record_dir):
    """What ``_open_recorder`` reads of the node: its values, configuration, figures, topics and covariance."""
    from geometry_msgs.msg import Vector3Stamped
    from sensor_msgs.msg import Imu

    from gyro_sim.emulator import GyroEmulator
    from gyro_sim.emulator.figures import angular_velocity_covariance
    from ros_node import params as P
    from ros_node.accel import accel_base
    from ros_node.node import _base_config
    from ros_node.recording import RecordingMixin

    class Node(RecordingMixin):
        def get_fully_qualified_name(self):
            return "/gyro_sim"

        def resolve_topic_name(self, t):
            return t if t.startswith("/") else "/" + t

        def get_namespace(self):
            return "/"

        def get_parameter(self, name):
            return _Param(False)

        def get_logger(self):
            return _Logger()

    node = Node()
    specs = list(P.PARAMETERS)
    preset = {s.name: s for s in specs}["device_preset"].default
    base, abase = _base_config(preset), accel_base(preset)
    node._values = {s.name: P.normalize(s, P.default_value(s, base, abase)) for s in specs}
    node._values.update(record=True, record_dir=str(record_dir), record_max_duration_s=1.0)
    node._config = P.build_config(node._values, base, specs)
    node._figures = GyroEmulator(node._config, seed=node._values["seed"]).figures()
    node._input_topic, node._input_class = "angular_rate_cmd", Vector3Stamped
    node._imu_msg = Imu()
    node._imu_msg.angular_velocity_covariance = angular_velocity_covariance(node._figures)
    node._accel = type("NoAccel", (), {"enabled": False})()
    return node


def test_pieces_carry_the_config_converted_once(tmp_path, monkeypatch):
    from dataclasses import replace

    from gyro_sim.emulator.config import EmulatorConfig
    from ros_node import recorder as R

    node = _stand_in(tmp_path)
    q0 = node._config.quality_factor
    calls = []
    real = EmulatorConfig.to_dict
    monkeypatch.setattr(EmulatorConfig, "to_dict", lambda self: calls.append(1) or real(self))
    queue = node._open_recorder()
    try:
        pieces = [queue.recorder]
        for k in range(1, 6):  # what the writer does at each boundary
            pieces[-1].close()
            pieces.append(queue._next_piece(k))
        assert len(calls) == 1, f"the configuration was converted {len(calls)} times for 6 pieces"
        node._config = replace(node._config, quality_factor=2 * node._config.quality_factor)  # a parameter change
        pieces[-1].close()
        pieces.append(queue._next_piece(6))
        assert len(calls) == 2, "a new configuration must be converted again"
    finally:
        pieces[-1].close()
        queue.recorder = pieces[-1]
        queue.close()
    metas = [R.read_metadata(p.path) for p in pieces]
    assert [m["run"]["piece"]["index"] for m in metas] == list(range(7))
    assert all(m["config"] == metas[0]["config"] for m in metas[:6])
    assert metas[0]["config"]["quality_factor"] == q0  # the node's configuration, not a stale or empty one
    assert metas[6]["config"]["quality_factor"] == 2 * q0
