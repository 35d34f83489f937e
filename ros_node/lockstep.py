"""The node's side of lock-step runs: an acknowledgement of every input, offered only with ``use_sim_time``.

Why
---
In a lock-step run (:mod:`ros_node.pytest_plugin`, ``gyro_sim_node(lockstep=True)``) a harness owns
``/clock`` and advances it one output period at a time. The node assigns each input to output
periods by its *receive time on the node clock* (:mod:`ros_node.input_stream`), so the command meant
for period ``k`` must be taken by the node while its clock still stands at the period's start: if
``/clock`` reached the node first, the tick would emulate period ``k`` with the previous rate. DDS
orders messages only within one topic, so publishing the command before the clock is not enough on
a loaded machine. The harness therefore waits for this acknowledgement before it advances ``/clock``:
it is published from the input callback *after* the input is in the pacer's queue
(:meth:`ros_node.input_stream.InputStream.push`), so once the harness has it, the next tick is
guaranteed to see the command, whatever the load.

Message
-------
``~/input_ack`` (``diagnostic_msgs/DiagnosticStatus``, reliable, keep-last 100): one message per
input message handled, accepted or not.

* ``level`` OK (accepted) or WARN (rejected: non-finite, out of order, out of the validity domain
  with ``input_limit_policy=reject``, malformed); ``message`` ``"accepted"`` or ``"rejected"``;
* ``name`` ``"<node>: input ack"``, ``hardware_id`` as in ``/diagnostics``;
* ``values``: ``frame_id`` and ``stamp_ns`` (the input's own ``header``, which identifies it), ``received_ns``
  (the node clock when it was received: the time its value counts from), ``grid_t0_ns`` (the start
  of the sample grid, the first tick on ``/clock``; ``-1`` before it), ``x``, ``y``, ``z`` (the rate
  taken, after clamping, ``repr`` floats: exact).

Without ``use_sim_time`` nothing here exists: the real-time path pays nothing.
"""
from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message

from ros_node.diagnostics import stamp_ns

__all__ = ["InputAck", "ACK_TOPIC", "ACK_QOS"]

#: relative to the node's name: ``/gyro_sim/input_ack``, ``/robot1/gyro_sim/input_ack``
ACK_TOPIC = "~/input_ack"
ACK_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=100)
_OK, _WARN = b"\x00", b"\x01"


class InputAck:
    """Publishes ``~/input_ack`` for the node ``node`` (a :class:`ros_node.node.GyroSimNode`)."""

    def __init__(self, node):
        self._node = node
        self._pub = node.create_publisher(DiagnosticStatus, ACK_TOPIC, ACK_QOS)
        self._accepted = node.counters["inputs_accepted"]
        self._name = f"{node.get_fully_qualified_name().lstrip('/')}: input ack"
        self._hw = f"gyro_sim/{node.get_fully_qualified_name()}"

    @classmethod
    def create(cls, node):
        """The acknowledgement of ``node``, or None without ``use_sim_time`` (a real-time run)."""
        return cls(node) if node.get_parameter("use_sim_time").value else None

    def handled(self, msg) -> None:
        """Called by the input callback after it handled ``msg`` (a message, or its raw bytes). Never raises."""
        try:
            self._publish(msg)
        except Exception as exc:  # noqa: BLE001 - an acknowledgement never breaks the input path
            self._node.get_logger().error(f"input ack not sent: {exc!r}", throttle_duration_sec=2.0)

    def _publish(self, msg) -> None:
        node = self._node
        accepted = node.counters["inputs_accepted"] != self._accepted
        self._accepted = node.counters["inputs_accepted"]
        if isinstance(msg, bytes):  # a recording node subscribes raw
            msg = deserialize_message(msg, node._input_class)
        rx = node._input.last_rx_ns if accepted else None
        t0 = node._t0_ns
        if accepted:
            x, y, z = node._omega_cmd
        else:
            v = getattr(msg, "angular_velocity", None) or msg.vector
            x, y, z = v.x, v.y, v.z
        st = DiagnosticStatus(level=_OK if accepted else _WARN, name=self._name, hardware_id=self._hw,
                              message="accepted" if accepted else "rejected")
        st.values = [KeyValue(key="frame_id", value=msg.header.frame_id),
                     KeyValue(key="stamp_ns", value=str(stamp_ns(msg.header.stamp))),
                     KeyValue(key="received_ns", value=str(-1 if rx is None else rx)),
                     KeyValue(key="grid_t0_ns", value=str(-1 if t0 is None else t0)),
                     KeyValue(key="x", value=repr(float(x))), KeyValue(key="y", value=repr(float(y))),
                     KeyValue(key="z", value=repr(float(z)))]
        self._pub.publish(st)

    def destroy(self) -> None:
        self._node.destroy_publisher(self._pub)
