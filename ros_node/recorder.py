"""Run recorder of the node: serialized ROS messages -> MCAP (ros2 profile, CDR).

The node serializes each message once with rclpy (C, fast) and hands the CDR
bytes here, so recording costs no Python-level CDR encoding. The file format,
schemas and topic names are those of :mod:`gyro_sim.mcap`; the file is
flushed (a chunk closed and written) at least every ``flush_period_s`` so a
SIGKILL loses at most about that much, and :meth:`close` writes the summary.
"""
from __future__ import annotations

from pathlib import Path

from gyro_sim import mcap as _rec

#: recorded topics (the names of gyro_sim.mcap)
IMU_TOPIC = _rec.TOPIC_IMU
TRUE_RATE_TOPIC = _rec.TOPIC_TRUE_RATE
IN_PHASE_TOPIC = _rec.TOPIC_RATE_I
QUADRATURE_TOPIC = _rec.TOPIC_QUADRATURE
DRIVE_AMPLITUDE_TOPIC = _rec.TOPIC_DRIVE_AMPLITUDE
DIAGNOSTICS_TOPIC = _rec.TOPIC_DIAGNOSTICS


def _msg_type_name(msg_class) -> str:
    """sensor_msgs.msg.Imu -> 'sensor_msgs/msg/Imu'."""
    module = msg_class.__module__.split(".")
    return f"{module[0]}/msg/{msg_class.__name__}"


def _msg_definition(type_name: str) -> str:
    """ros2msg schema text from the installed .msg files (for types gyro_sim.mcap lacks)."""
    import importlib

    from ament_index_python.packages import get_package_share_directory

    def text_of(name: str) -> str:
        pkg, _, typ = name.split("/")
        return (Path(get_package_share_directory(pkg)) / "msg" / f"{typ}.msg").read_text()

    def deps(name: str, seen: list[str]):
        pkg, _, typ = name.split("/")
        cls = getattr(importlib.import_module(f"{pkg}.msg"), typ)
        for ftype in cls.get_fields_and_field_types().values():
            base = ftype.split("<")[-1].rstrip(">").split("[")[0]
            if "/" not in base:
                continue
            p, t = base.split("/")
            full = f"{p}/msg/{t}"
            if full not in seen:
                seen.append(full)
                deps(full, seen)
        return seen

    parts = [text_of(type_name)]
    for dep in deps(type_name, []):
        pkg, _, typ = dep.split("/")
        parts.append("=" * 80 + f"\nMSG: {pkg}/{typ}\n" + text_of(dep))
    return "\n".join(parts)


def nest(flat: dict) -> dict:
    """{'noise.arw': 1} -> {'noise': {'arw': 1}} (metadata keys may not hold dots)."""
    out: dict = {}
    for key, value in flat.items():
        d = out
        *heads, leaf = key.split(".")
        for h in heads:
            d = d.setdefault(h, {})
        d[leaf] = value
    return out


class RunRecorder:
    """The node's recording: serialized (CDR) messages into a :class:`gyro_sim.mcap.McapRecorder`.

    The node serializes each message once with rclpy (C, fast) and hands the bytes
    here, so recording costs no Python-level CDR encoding. McapRecorder closes a chunk
    at least every ``flush_period_s`` (SIGKILL loses at most about that much);
    :meth:`close` writes summary and indexes.
    """

    def __init__(self, path, metadata: dict, flush_period_s: float = 0.5):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._rec = _rec.McapRecorder(self.path, metadata, flush_period_s=flush_period_s)
        self._types: dict[str, tuple[str, dict, str | None]] = {}

    @property
    def closed(self) -> bool:
        return self._rec.closed

    def add_channel(self, topic: str, msg_class, reliable: bool = False, depth: int = 10) -> None:
        type_name = _msg_type_name(msg_class)
        text = None if type_name in _rec.MESSAGE_DEFINITIONS else _msg_definition(type_name)
        qos = _rec.qos_profile(reliability="reliable" if reliable else "best_effort", depth=depth)
        self._types[topic] = (type_name, qos, text)

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int | None = None):
        if self._rec.closed:
            return
        type_name, qos, text = self._types[topic]
        self._rec.write_serialized(topic, type_name, data, int(log_time_ns), publish_time_ns,
                                   schema_text=text, qos=qos)

    def maybe_flush(self) -> None:
        if not self._rec.closed:
            self._rec.maybe_flush()

    def flush(self) -> None:
        if not self._rec.closed:
            self._rec.flush()

    def close(self) -> None:
        self._rec.close()


# --- reading (tolerant of a file cut short by SIGKILL) ------------------------------------------
def read_raw(path, topics=None):
    """All messages of an MCAP file as ``(log_time_ns, topic, schema_name, data, channel_metadata)``
    in file order. A file without summary (killed writer) is read up to its last complete chunk.
    """
    from mcap.reader import NonSeekingReader

    wanted = None if not topics else set(topics)
    out = []
    with open(path, "rb") as fh:
        reader = NonSeekingReader(fh, validate_crcs=True)
        try:
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                if wanted is not None and channel.topic not in wanted:
                    continue
                out.append((message.log_time, channel.topic, schema.name if schema else "",
                            message.data, dict(channel.metadata)))
        except Exception as exc:  # truncated tail: keep everything read so far
            if not _is_truncation(exc):
                raise
    return out


def _is_truncation(exc) -> bool:
    from mcap import exceptions as mx

    return isinstance(exc, (EOFError, mx.McapError, ValueError, IndexError, struct_error()))


def struct_error():
    import struct

    return struct.error


def message_class(schema_name: str):
    """'sensor_msgs/msg/Imu' -> the rclpy message class."""
    import importlib

    pkg, kind, typ = schema_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), typ)


def read_imu(path, topic=IMU_TOPIC):
    """(stamps_ns (n,), rates (n, 3), covariance diag (n, 3), frame_ids) of the recorded /imu."""
    import numpy as np

    a = _rec.read_imu_arrays(path, topic)
    cov = np.asarray(a["covariance"]).reshape(-1, 9)[:, [0, 4, 8]]
    return (np.asarray(a["t_ns"], dtype=np.int64), np.asarray(a["angular_velocity"]), cov,
            list(a["frame_id"]))


def read_vector3(path, topic):
    """(stamps_ns, values (n, 3)) of a Vector3Stamped topic."""
    import numpy as np

    a = _rec.read_vector3_arrays(path, topic)
    return np.asarray(a["t_ns"], dtype=np.int64), np.asarray(a["xyz"])


def read_metadata(path) -> dict:
    """The run description the node stored (nested dict), see :func:`gyro_sim.mcap.read_metadata`."""
    return _rec.read_metadata(path)


def is_complete(path) -> bool:
    """True if the file was finalised (summary, statistics, every message present)."""
    rep = _rec.ReadReport()
    for _ in _rec.read_messages(path, topics=["/nonexistent"], report=rep):
        pass
    return bool(rep.complete)


has_summary = is_complete
