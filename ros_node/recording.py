"""The node's recording: the MCAP file (or its pieces), its channels and the writer queue (a mixin).

:meth:`RecordingMixin._open_recorder` names the file ``gyro_sim_<UTC>_<pid>.mcap`` in
``record_dir`` (``<base>_<k>.mcap`` pieces with ``record_max_duration_s`` /
``record_max_size_mb``), records the topics by their fully resolved names
(:func:`recorded_topics`: ``/robot1/imu``, ``/robot1/gyro_sim/true_rate`` under a namespace),
stores the run description (node, parameters, middleware, host, the piece's index and base)
with :func:`gyro_sim.mcap.run_metadata`'s layout, declares the channels, and hands the file to
:class:`ros_node.record_queue.RecordQueue`, whose writer thread owns it from then on (bounded
queue, write failures, low disk: see there).
"""
from __future__ import annotations

import os
import socket
from datetime import datetime, timezone
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Vector3Stamped
from sensor_msgs.msg import Imu

from ros_node import recorder as R
from ros_node.record_queue import RecordQueue

_NS = 1_000_000_000


def recorded_topics(namespace: str, imu_topic: str) -> dict:
    """The recorded names, fully resolved as rosbag2 records them: ``/imu`` as the node publishes it
    (``/robot1/imu`` under ``__ns:=/robot1``) and the internals under the same namespace
    (``/robot1/gyro_sim/true_rate``); ``/diagnostics`` is global."""
    ns = namespace.rstrip("/")
    return {"imu": imu_topic, "internals": [ns + t for t in (R.TRUE_RATE_TOPIC, R.IN_PHASE_TOPIC,
                                                             R.QUADRATURE_TOPIC, R.DRIVE_AMPLITUDE_TOPIC)],
            "namespace": namespace}


class RecordingMixin:
    """Opens the node's recording (uses the node's values, config, figures, input and clock)."""

    def _open_recorder(self) -> RecordQueue:
        """The recording: the file with its channels, drained by the writer thread (:mod:`ros_node.record_queue`)."""
        v = self._values
        d = Path(v["record_dir"]).expanduser()
        stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
        split = v["record_max_duration_s"] > 0 or v["record_max_size_mb"] > 0
        base, n = f"gyro_sim_{stamp}_{os.getpid()}", 1
        while (d / f"{base}.mcap").exists() or (d / f"{base}_0.mcap").exists():  # configured again this second
            base, n = f"gyro_sim_{stamp}_{os.getpid()}_{n}", n + 1
        run = {  # the rest of the description is gyro_sim.mcap.run_metadata's (config, figures, seed)
            "node": self.get_fully_qualified_name(),
            "parameters": self._values,
            "input_topic": self.resolve_topic_name(self._input_topic),
            "input_type": self._values["input_type"],
            "rmw_implementation": os.environ.get("RMW_IMPLEMENTATION", ""),
            "ros_domain_id": os.environ.get("ROS_DOMAIN_ID", ""),
            "host": socket.gethostname(),
            "started_utc": stamp,
            "use_sim_time": bool(self.get_parameter("use_sim_time").value),
        }
        self._rec_input_topic = self.resolve_topic_name(self._input_topic)
        topics = recorded_topics(self.get_namespace(), self.resolve_topic_name("imu"))
        if self._accel.enabled:  # the accelerometer's truth per sample (ros_node.accel)
            topics["linear_acceleration"] = self.get_namespace().rstrip("/") + R.LINEAR_ACCELERATION_TOPIC
        run["topics"] = topics
        #: the configuration's flat dict, made once per configuration (a parameter change makes another):
        #: ``EmulatorConfig.to_dict`` (``dataclasses.asdict``/``fields``) builds tuples of 8 and 18 items that
        #: CPython 3.11 parks on free lists nothing else draws from, ~0.47 kB a piece until those fill (~0.56 MB)
        config_dict = {}

        def piece(k: int) -> R.RunRecorder:
            """Piece ``k`` of the run (the whole run when not splitting): its file, metadata and channels."""
            path = d / (f"{base}_{k}.mcap" if split else f"{base}.mcap")
            desc = dict(run, piece={"index": k, "base": base, "split": split})
            if config_dict.get("of") is not self._config:
                config_dict.update(of=self._config, flat=self._config.to_dict())
            rec = R.RunRecorder(path, config=config_dict["flat"], figures=self._figures, seed=v["seed"], run=desc)
            rec.add_channel(self._rec_input_topic, self._input_class, reliable=False)
            rec.add_channel(topics["imu"], Imu, reliable=False)
            for topic in topics["internals"]:
                rec.add_channel(topic, Vector3Stamped, reliable=True)
            if "linear_acceleration" in topics:
                rec.add_channel(topics["linear_acceleration"], Vector3Stamped, reliable=True)
            rec.add_channel(R.DIAGNOSTICS_TOPIC, DiagnosticArray, reliable=True)
            return rec

        try:
            rec = piece(0)
        except OSError as exc:
            raise ValueError(f"record_dir={str(d)!r}: cannot write {base}.mcap there "
                             f"({exc.strerror or exc}); choose a writable directory") from None
        queue = RecordQueue(rec, v["frame_id"], logger=self.get_logger(), topics=topics,
                            min_free_bytes=_min_free_bytes(d, v["record_min_free_mb"]),
                            next_piece=piece if split else None,
                            max_duration_ns=int(v["record_max_duration_s"] * _NS),
                            max_bytes=int(v["record_max_size_mb"] * 1e6))
        queue.imu_static(self._imu_msg.angular_velocity_covariance, self._values["frame_id"],
                         self._imu_msg.linear_acceleration_covariance)
        return queue

    @property
    def recording_path(self):
        return None if self._recorder is None else self._recorder.path



def _min_free_bytes(directory: Path, min_free_mb: float) -> int:
    """``record_min_free_mb`` as bytes: the smaller of it and 5 % of the file system (0: no check)."""
    if min_free_mb <= 0:
        return 0
    try:
        st = os.statvfs(directory)
    except OSError:
        return int(min_free_mb * 1e6)
    return int(min(min_free_mb * 1e6, 0.05 * st.f_blocks * st.f_frsize))
