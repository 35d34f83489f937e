r"""The node's input subscription, taken by the pacer thread at each tick instead of by the executor.

Why
---
Through rclpy's executor every input message costs the executor's Python machinery (a wait set
rebuilt, a task, a callback: measured 0.2-0.5 ms of interpreter per message on a 2-core machine)
plus the message's conversion to a Python object (``sensor_msgs/Imu``: 47 us, its covariance
arrays built element by element). At a 1 kHz truth stream that is most of a core, and it holds the
GIL the pacer needs at its deadlines: the node's ticks were late ten times as often as a bare
publisher's (issue 16). Here the middleware receives and timestamps each message in its own
thread as before, the message waits in the subscription's queue (keep-last :data:`DEPTH`), and the
pacer takes every queued message at the start of each tick, raw, and reads the few fields the
node uses straight from the serialised bytes (:func:`read_input`, 1-2 us): no executor wake per
message, no Python message object, no GIL handed back and forth.

What is read
------------
A ROS 2 message on the wire is plain CDR (XCDR1): a 4-byte encapsulation header (``00 01`` little
endian, ``00 00`` big endian, then two option bytes), then the fields in order, each primitive
aligned to its own size *relative to the first byte after the header*. Both input types start
with ``std_msgs/Header``: ``int32 sec``, ``uint32 nanosec``, ``string frame_id`` (``uint32``
length including the terminating NUL, then the bytes). So with ``n`` the string's length field,
the first field after the header starts at

.. math::

    o = \lceil (12 + n) / 8 \rceil\, 8

(the next field is a ``float64``). ``geometry_msgs/Vector3Stamped``: the vector's ``x y z`` at
``o``, the message ends at ``o + 24``. ``sensor_msgs/Imu``: ``orientation`` (4 ``float64``) and
``orientation_covariance`` (9) come first, so ``angular_velocity`` is at ``o + 104`` and, after
its 9-element covariance, ``linear_acceleration`` at ``o + 200``; the message ends at ``o + 296``.
Any other encapsulation (XCDR2 from a non-ROS DDS writer), a truncated buffer or a length that
does not fit goes through rclpy's full deserialisation instead, so nothing the fast reader does
not understand is misread (tested against ``deserialize_message`` for both types, every
``frame_id`` length from 0 to 24, both byte orders).

Receive time
------------
Each message's receive time is the middleware's own reception timestamp (``received_timestamp``
of the message info, system clock, ns), the instant it arrived, not the instant the pacer took
it: the angle-conserving hold of :mod:`ros_node.input_stream` therefore sees the same times it
would with a callback per message, and the *queue wait* of /diagnostics is the time a message
waited for its tick (at most about one output period). A middleware that gives no timestamp
(0) gets the take time.

The subscription is an rcl subscription of the node (same name resolution, remapping and
namespace, visible in the graph: ``ros2 topic info`` counts it), created with rclpy's
``_rclpy.Subscription`` exactly as ``Node.create_subscription`` does, but not registered with
the node, so no executor ever waits on it. It is used only where a pacer thread drives the ticks
(the system clock); with ``use_sim_time`` the ticks run in the executor and the input stays an
executor callback (a lock-step harness acknowledges each input there, :mod:`ros_node.lockstep`).
"""
from __future__ import annotations

import struct
import time

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.serialization import deserialize_message
from rclpy.type_support import check_is_valid_msg_type

__all__ = ["DEPTH", "PolledInput", "decode_input", "fields_of", "read_input"]

#: queue depth of the polled subscription: the messages that may wait for one tick. 1000 holds
#: 0.5 s of a 2 kHz stream (a tick that stalls that long, e.g. a closed loop's series build,
#: loses none); a best-effort keep-last queue drops the oldest beyond it
DEPTH = 1000

_HEAD = {0: struct.Struct(">iII"), 1: struct.Struct("<iII")}  # sec, nanosec, frame_id length
_VEC = {0: struct.Struct(">3d"), 1: struct.Struct("<3d")}
_NS = 1_000_000_000
#: offsets after the header's end ``o``: (rate, acceleration or None, the message's end) per input type
_IMU_OFFSETS = (104, 200, 296)
_VEC_OFFSETS = (0, None, 24)


def read_input(buf: bytes, imu: bool):
    """``(stamp_ns, rate, accel)`` read from a serialised input message, or None if it is not plain CDR.

    ``rate`` is ``angular_velocity`` (Imu) or ``vector`` (Vector3Stamped), ``accel`` the Imu's
    ``linear_acceleration`` (None for a Vector3Stamped): tuples of 3 floats. ``stamp_ns`` is the
    header stamp in ns (may be negative for a negative ``sec``, as rclpy's conversion gives).
    """
    if len(buf) < 16 or buf[0] != 0 or buf[1] > 1:
        return None
    order = buf[1]
    sec, nsec, n = _HEAD[order].unpack_from(buf, 4)
    o = 4 + ((12 + n + 7) & ~7)
    off_w, off_a, end = _IMU_OFFSETS if imu else _VEC_OFFSETS
    if n < 1 or o + end > len(buf):  # a truncated message is malformed, as for Fast-CDR
        return None
    vec = _VEC[order]
    rate = vec.unpack_from(buf, o + off_w)
    accel = vec.unpack_from(buf, o + off_a) if imu else None
    return sec * _NS + nsec, rate, accel


def decode_input(raw: bytes, msg_type):
    """``(stamp_ns, rate, accel)`` of a raw input message of ``msg_type``: :func:`read_input`, else
    rclpy's full deserialisation (what the fast reader declines)."""
    imu = msg_type.__name__ == "Imu"
    f = read_input(raw, imu)
    return f if f is not None else fields_of(deserialize_message(raw, msg_type), imu)


def fields_of(msg, imu: bool):
    """``(stamp_ns, rate, accel)`` of a deserialised input message (as :func:`read_input`)."""
    st = msg.header.stamp
    v = msg.angular_velocity if imu else msg.vector
    a = (msg.linear_acceleration.x, msg.linear_acceleration.y, msg.linear_acceleration.z) if imu else None
    return st.sec * _NS + st.nanosec, (v.x, v.y, v.z), a


class PolledInput:
    """An input subscription of ``node`` that the pacer drains with :meth:`take` (module docstring).

    Parameters
    ----------
    node : rclpy.node.Node
        The node whose name resolution, remapping and namespace the topic follows.
    msg_type : type
        ``sensor_msgs.msg.Imu`` or ``geometry_msgs.msg.Vector3Stamped``.
    topic : str
        The topic as the user gave it (relative names resolve in the node's namespace).
    qos : rclpy.qos.QoSProfile
        The subscription's QoS (its depth is the queue a tick drains).
    """

    def __init__(self, node, msg_type, topic: str, qos):
        check_is_valid_msg_type(msg_type)  # imports the type support
        with node.handle:
            self._handle = _rclpy.Subscription(node.handle, msg_type, topic, qos.get_c_qos_profile())
        self.msg_type = msg_type
        self.imu = msg_type.__name__ == "Imu"
        self.topic_name = self._handle.get_topic_name()

    def take(self):
        """The oldest queued message as ``(raw bytes, receive time ns)``, or None if none is queued."""
        got = self.take_raw()
        if got is None:
            return None
        rx = got[1].get("received_timestamp") or 0
        return got[0], (rx if rx > 0 else time.time_ns())

    def take_raw(self):
        """The oldest queued message as ``(raw bytes, message info)`` (rclpy's info dict: ``received_timestamp``,
        ``source_timestamp``, ns), or None if none is queued."""
        h = self._handle
        with h:
            return h.take_message(self.msg_type, True)

    def get_publisher_count(self) -> int:
        with self._handle:
            return self._handle.get_publisher_count()

    def destroy(self) -> None:
        """Release the rcl subscription (idempotent)."""
        if self._handle is not None:
            self._handle.destroy_when_not_in_use()
            self._handle = None
