"""Run recorder of the node: serialized ROS messages -> MCAP (ros2 profile, CDR).

The node serializes each message once with rclpy (C, fast) and hands the CDR
bytes here, so recording costs no Python-level CDR encoding. Everything else
is :mod:`gyro_sim.mcap`: the file format, schemas, QoS metadata and topic
names, the run description (:func:`gyro_sim.mcap.run_metadata`, the layout
every gyro_sim MCAP shares, source ``"gyro_sim node"``) and the one tolerant
reader. The file is flushed (a chunk closed and written) at least every
``flush_period_s`` so a SIGKILL loses at most about that much, and
:meth:`RunRecorder.close` writes the summary.

Fault injection (tests)
-----------------------
``GYRO_SIM_RECORD_FAULTS="enospc_after_bytes=N,flush_stall_s=S"`` in the node's environment
wraps the file in :class:`FaultyFile`: after ``N`` bytes a write fails with ENOSPC (the bytes
that fit are written, as the kernel does), and every flush first sleeps ``S`` seconds (a slow
SD card). Used by the recording-fault tests where no small file system can be mounted.
"""
from __future__ import annotations

import errno
import os
import time
from pathlib import Path
from typing import Any, Mapping

from gyro_sim import mcap as _rec

#: recorded topics (the names of gyro_sim.mcap)
IMU_TOPIC = _rec.TOPIC_IMU
TRUE_RATE_TOPIC = _rec.TOPIC_TRUE_RATE
IN_PHASE_TOPIC = _rec.TOPIC_RATE_I
QUADRATURE_TOPIC = _rec.TOPIC_QUADRATURE
DRIVE_AMPLITUDE_TOPIC = _rec.TOPIC_DRIVE_AMPLITUDE
DIAGNOSTICS_TOPIC = _rec.TOPIC_DIAGNOSTICS
LINEAR_ACCELERATION_TOPIC = _rec.TOPIC_LINEAR_ACCELERATION


def _msg_type_name(msg_class) -> str:
    """sensor_msgs.msg.Imu -> 'sensor_msgs/msg/Imu'."""
    module = msg_class.__module__.split(".")
    return f"{module[0]}/msg/{msg_class.__name__}"


class RunRecorder:
    """The node's recording: serialized (CDR) messages into a :class:`gyro_sim.mcap.McapRecorder`.

    Parameters
    ----------
    path : str or os.PathLike
        Output file; its directory is created.
    config : EmulatorConfig, optional
    figures : mapping, optional
        ``GyroEmulator.figures()``.
    seed : int, optional
    run : mapping, optional
        What only the node knows (node name, ROS parameters, middleware, host).
    flush_period_s : float
        See :class:`gyro_sim.mcap.McapRecorder` (s).

    Notes
    -----
    The description is :func:`gyro_sim.mcap.run_metadata` of these, as for
    every gyro_sim MCAP. A channel is declared with :meth:`add_channel` (type
    and offered QoS) and written with :meth:`write`.
    """

    def __init__(self, path, *, config: Any = None, figures: Mapping[str, Any] | None = None,
                 seed: Any = None, run: Mapping[str, Any] | None = None,
                 flush_period_s: float = 0.5):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        meta = _rec.run_metadata(_rec.SOURCE_NODE, config=config, figures=figures, seed=seed, run=run)
        self._rec = _rec.McapRecorder(self.path, meta, flush_period_s=flush_period_s, opener=_fault_opener())
        self._types: dict[str, tuple[str, dict]] = {}

    @property
    def closed(self) -> bool:
        return self._rec.closed

    @property
    def bytes_written(self) -> int:
        """Bytes in the file so far (closed chunks; the open chunk is buffered in memory)."""
        try:
            return self._rec._file.tell()
        except (OSError, ValueError):
            return 0

    @property
    def close_bytes_bound(self) -> int:
        """At most the bytes :meth:`close` still writes (the buffered chunk, indexes and summary)."""
        return self._rec.close_bytes_bound

    def add_channel(self, topic: str, msg_class, reliable: bool = False, depth: int = 10) -> None:
        """Declare `topic` of rclpy message class `msg_class` (one of the embedded definitions).

        Raises
        ------
        ValueError
            The type has no embedded definition in :data:`gyro_sim.mcap.MESSAGE_DEFINITIONS`.
        """
        type_name = _msg_type_name(msg_class)
        if type_name not in _rec.MESSAGE_DEFINITIONS:
            raise ValueError(f"topic {topic!r}: type {type_name!r} has no embedded definition "
                             f"(recordable: {sorted(_rec.MESSAGE_DEFINITIONS)})")
        qos = _rec.qos_profile(reliability="reliable" if reliable else "best_effort", depth=depth)
        self._types[topic] = (type_name, qos)

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int | None = None):
        """Write rclpy's CDR bytes of a message on a declared topic (no-op once closed)."""
        if self._rec.closed:
            return
        type_name, qos = self._types[topic]
        self._rec.write_serialized(topic, type_name, data, int(log_time_ns), publish_time_ns, qos=qos)

    def maybe_flush(self) -> None:
        if not self._rec.closed:
            self._rec.maybe_flush()

    def flush(self) -> None:
        if not self._rec.closed:
            self._rec.flush()

    def close(self) -> None:
        self._rec.close()


class FaultyFile:
    """A binary file that runs out of space after ``enospc_after_bytes`` and stalls on every flush."""

    def __init__(self, path, enospc_after_bytes: int | None = None, flush_stall_s: float = 0.0):
        self._f = open(path, "wb")
        self._left = enospc_after_bytes
        self._stall_s = flush_stall_s

    def write(self, data) -> int:
        if self._left is not None and len(data) > self._left:
            self._f.write(bytes(data[:self._left]))
            self._left = 0
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        if self._left is not None:
            self._left -= len(data)
        return self._f.write(data)

    def flush(self) -> None:
        if self._stall_s:
            time.sleep(self._stall_s)
        self._f.flush()

    def tell(self) -> int:
        return self._f.tell()

    def fileno(self) -> int:
        return self._f.fileno()

    def close(self) -> None:
        self._f.close()


def _fault_opener():
    """The :class:`FaultyFile` opener from ``GYRO_SIM_RECORD_FAULTS``, or None (the plain file)."""
    spec = os.environ.get("GYRO_SIM_RECORD_FAULTS", "").strip()
    if not spec:
        return None
    kw = dict(part.split("=", 1) for part in spec.split(",") if part)
    n = int(kw["enospc_after_bytes"]) if "enospc_after_bytes" in kw else None
    stall = float(kw.get("flush_stall_s", 0.0))
    return lambda path: FaultyFile(path, n, stall)


# --- reading: the tolerant reader of gyro_sim.mcap ----------------------------------------------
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
    for _ in _rec.read_serialized(path, topics=["/nonexistent"], report=rep):
        pass
    return bool(rep.complete)


has_summary = is_complete
