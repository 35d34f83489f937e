"""Writing gyro_sim runs as MCAP files in the ROS 2 profile, without ROS.

Files written here follow what ``ros2 bag record -s mcap`` writes on ROS 2
Jazzy, so ``ros2 bag``, Foxglove, the ``mcap`` CLI and :mod:`rosbags` read
them; nothing here imports rclpy.

Format
------
* Header profile ``ros2``, library :data:`LIBRARY`; schemas of encoding
  ``ros2msg`` named ``pkg/msg/Type`` with the full concatenated definition
  (:mod:`gyro_sim.mcap.schemas`); message encoding ``cdr`` (plain little
  endian CDR, as rmw_fastrtps writes, :mod:`gyro_sim.mcap.cdr`).
* Every channel carries ``offered_qos_profiles`` metadata
  (:mod:`gyro_sim.mcap.qos`).
* Chunked (zstd by default), with message indexes, chunk indexes,
  statistics and summary written by :meth:`McapRecorder.close`
  (:mod:`gyro_sim.mcap.chunked`).
* One Metadata record ``"gyro_sim"``, written when the file is opened, holds
  the run description (:mod:`gyro_sim.mcap.metadata`).

One run, one function
---------------------
:func:`write_run` writes a run given as blocks of series (``/imu``, any
Vector3Stamped topic, ``/diagnostics``), with the description built by
:func:`gyro_sim.mcap.metadata.run_metadata`: ``gyro-sim simulate``, the
analysis synthesiser and ``sweep --mcap`` all go through it. The ROS node,
which receives its messages one by one already serialised, writes through
:meth:`McapRecorder.write_serialized` with the same description builder.

Crash safety
------------
An MCAP writer that closes a chunk only when it reaches ``chunk_size`` bytes
(mcap's ``Writer``) makes a killed process lose everything since the last
full chunk, and the summary is only written on close.
:class:`McapRecorder` therefore closes the open chunk (and flushes the file)
as soon as *either*

* the log times of the messages in it span ``flush_period_s`` or more
  (log-time clock: bounds the loss of an offline simulation, which writes
  faster than real time, to ``flush_period_s`` of simulated time), or
* its oldest message has waited ``flush_period_s`` or more of wall-clock time
  (``time.monotonic``; bounds the loss of a live node whatever its stamps).

The check runs on every write; a writer that may go idle should call
:meth:`McapRecorder.maybe_flush` from a timer. With the default 0.5 s a
SIGKILL loses at most ~0.5 s (+ one message period) of data. The data are
handed to the OS (``flush``), which survives a killed process; pass
``fsync=True`` to survive power loss as well.
"""
from __future__ import annotations

import os
import threading
import time
from typing import Any, Iterable, Mapping, NamedTuple, Sequence

import numpy as np
from mcap.writer import LIBRARY_IDENTIFIER as _MCAP_LIBRARY
from mcap_ros2._dynamic import serialize_dynamic

from gyro_sim import __version__
from gyro_sim.mcap.cdr import (
    NS,
    check_time,
    diagnostic_array,
    finite_rows,
    imu_payloads,
    split_stamps,
    vector3_stamped_payloads,
)
from gyro_sim.mcap.chunked import COMPRESSIONS, ChunkedWriter
from gyro_sim.mcap.metadata import METADATA_NAME, VERSION_KEY, flatten_metadata, run_metadata
from gyro_sim.mcap.qos import QOS_DEFAULT, TOPIC_QOS, offered_qos_profiles_yaml
from gyro_sim.mcap.schemas import (
    DIAGNOSTIC_ARRAY_TYPE,
    IMU_TYPE,
    MESSAGE_DEFINITIONS,
    TOPIC_DIAGNOSTICS,
    TOPIC_IMU,
    VECTOR3_STAMPED_TYPE,
    full_message_definition,
    normalize_msgtype,
)
from gyro_sim.validation import ParameterError, choice, integer, naming_path, positive, real

__all__ = ["LIBRARY", "McapRecorder", "ImuSeries", "Vector3Series", "Diagnostics", "write_run"]

#: the Header record's library string
LIBRARY = f"gyro_sim/{__version__}; {_MCAP_LIBRARY}"


class McapRecorder:
    """Write a gyro_sim run as an MCAP file in the ROS 2 profile (see module doc).

    Parameters
    ----------
    path : str or os.PathLike
        Output file (created or truncated).
    metadata : mapping, optional
        Run description: every parameter, the seeds, ...; nested mappings
        allowed (a run's: :func:`gyro_sim.mcap.metadata.run_metadata`). Stored
        flattened (:func:`~gyro_sim.mcap.metadata.flatten_metadata`) in the
        Metadata record ``"gyro_sim"`` when the file is opened, with
        ``gyro_sim_version`` (package version) added unless given.
    flush_period_s : float or None
        Close the open chunk once its messages span this much log time, or its
        oldest message is this old in wall-clock time (s). ``None`` closes
        chunks by size only (a killed process then loses up to a chunk).
    chunk_size : int
        Close the open chunk once its records reach this size (bytes).
    compression : {"zstd", "lz4", "none"}
        Chunk compression.
    fsync : bool
        ``os.fsync`` after every chunk (survives power loss, costs latency).
    opener : callable, optional
        ``opener(path) -> binary file`` instead of ``open(path, "wb")`` (fault injection in tests).

    Notes
    -----
    Messages are stored in call order; log times default to the header
    stamp (set ``log_time_ns`` to the receive time for a live node). One
    channel per topic, registered on first write, with the offered QoS of
    :data:`~gyro_sim.mcap.qos.TOPIC_QOS` (or ``qos=`` of :meth:`write`). Thread safe. Use as a
    context manager, or call :meth:`close`, to get the summary, indexes and
    statistics; without them the file is still readable by the readers of
    :mod:`gyro_sim.mcap.reader`.

    Raises
    ------
    gyro_sim.validation.ParameterError
        ``flush_period_s``, ``chunk_size`` or ``compression`` out of range.
    TypeError, ValueError
        A metadata key or value that cannot be stored (the message names it);
        the file is then not created.
    """

    def __init__(self, path: str | os.PathLike, metadata: Mapping[str, Any] | None = None,
                 flush_period_s: float | None = 0.5, *, chunk_size: int = 1 << 20,
                 compression: str = "zstd", fsync: bool = False, opener=None):
        if flush_period_s is not None:
            flush_period_s = positive("flush_period_s", flush_period_s)
        chunk_size = integer("chunk_size", chunk_size, minimum=1)
        choice("compression", compression, COMPRESSIONS)
        if not isinstance(metadata, (Mapping, type(None))):
            raise TypeError(f"metadata={metadata!r}: expected a mapping")
        meta = dict(metadata or {})
        meta.setdefault(VERSION_KEY, __version__)
        flat = flatten_metadata(meta)  # validate before creating the file

        self.path = os.fspath(path)
        self._flush_period_s = None if flush_period_s is None else float(flush_period_s)
        self._flush_period_ns = (None if flush_period_s is None
                                 else int(round(float(flush_period_s) * NS)))
        self._chunk_size = chunk_size
        self._fsync = bool(fsync)
        self._lock = threading.Lock()
        self._closed = False
        self._file = open(self.path, "wb") if opener is None else opener(self.path)
        try:
            self._writer = ChunkedWriter(self._file, compression, library=LIBRARY)
            self._writer.add_metadata(METADATA_NAME, flat)
            self._file.flush()
        except BaseException:
            self._file.close()
            raise
        self._schemas: dict[str, int] = {}
        self._schema_texts: dict[str, str] = {}
        self._channels: dict[str, tuple[int, str]] = {}
        self._encoders: dict[str, Any] = {}
        self._sequence: dict[int, int] = {}
        self._counts: dict[str, int] = {}
        self._pending_n = 0
        self._pending_log0 = 0
        self._pending_wall0 = 0.0

    # -- context manager ---------------------------------------------------
    def __enter__(self) -> McapRecorder:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    @property
    def closed(self) -> bool:
        """True once :meth:`close` ran."""
        return self._closed

    @property
    def close_bytes_bound(self) -> int:
        """At most the bytes :meth:`close` still writes (B): the buffered chunk, its indexes and the
        summary (0 once closed). A writer that stops while this much space is free ends with a
        complete file."""
        with self._lock:
            return 0 if self._closed else self._writer.finish_bytes_bound

    @property
    def message_counts(self) -> dict[str, int]:
        """Messages written so far, per topic."""
        with self._lock:
            return dict(self._counts)

    # -- channels ----------------------------------------------------------
    def _channel(self, topic: str, msgtype: str, schema_text: str | None = None,
                 qos: Mapping | Sequence[Mapping] | None = None) -> int:
        entry = self._channels.get(topic)
        if entry is not None:
            if entry[1] != msgtype:
                raise ValueError(f"topic {topic!r} already carries {entry[1]!r}, "
                                 f"cannot write {msgtype!r}")
            return entry[0]
        if not isinstance(topic, str) or not topic:
            raise ValueError(f"topic={topic!r}: expected a non-empty str")
        schema_id = self._schemas.get(msgtype)
        if schema_id is None:
            text = schema_text if schema_text is not None else MESSAGE_DEFINITIONS.get(msgtype)
            if text is None:
                try:
                    text = full_message_definition(msgtype)
                except KeyError:
                    raise ValueError(f"msgtype {msgtype!r} has no embedded definition: pass "
                                     "schema_text= (the full concatenated .msg text)") from None
            schema_id = self._writer.register_schema(msgtype, "ros2msg", text.encode("utf-8"))
            self._schemas[msgtype] = schema_id
            self._schema_texts[msgtype] = text
            if self._writer.chunk_bytes > self._chunk_size:
                self._flush_locked()
        if qos is None:
            profiles: Sequence[Mapping] = [TOPIC_QOS.get(topic, QOS_DEFAULT)]
        elif isinstance(qos, Mapping):
            profiles = [qos]
        else:
            profiles = list(qos)
        cid = self._writer.register_channel(
            topic=topic, message_encoding="cdr", schema_id=schema_id,
            metadata={"offered_qos_profiles": offered_qos_profiles_yaml(profiles)})
        self._channels[topic] = (cid, msgtype)
        self._sequence[cid] = 0
        self._counts[topic] = 0
        if self._writer.chunk_bytes > self._chunk_size:  # as mcap's Writer does
            self._flush_locked()
        return cid

    # -- core write ----------------------------------------------------------
    def _add(self, topic: str, cid: int, log_time: int, publish_time: int, data: bytes) -> None:
        # caller holds the lock
        seq = self._sequence[cid]
        self._sequence[cid] = (seq + 1) & 0xFFFFFFFF
        w = self._writer
        w.add_message(cid, log_time, data, publish_time, seq)
        self._counts[topic] += 1
        if self._pending_n == 0:
            self._pending_log0 = log_time
            self._pending_wall0 = time.monotonic()
        self._pending_n += 1
        if len(w._chunk) > self._chunk_size:
            self._flush_locked()
        elif self._flush_period_ns is not None and (
                abs(log_time - self._pending_log0) >= self._flush_period_ns
                or time.monotonic() - self._pending_wall0 >= self._flush_period_s):
            self._flush_locked()

    def _flush_locked(self) -> None:
        self._writer.flush()  # closes the chunk, writes it and flushes the file
        self._pending_n = 0
        if self._fsync:
            os.fsync(self._file.fileno())

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError(f"McapRecorder({self.path!r}) is closed")

    def flush(self) -> None:
        """Close the open chunk (if any) and hand the file's data to the OS."""
        with self._lock:
            self._check_open()
            self._flush_locked()

    def maybe_flush(self) -> bool:
        """Close the open chunk if its oldest message waited ``flush_period_s`` (wall).

        For a writer that may go idle: call it from a timer (e.g. every 0.1 s).

        Returns
        -------
        bool
            True if a chunk was closed.
        """
        with self._lock:
            if self._closed or not self._pending_n or self._flush_period_s is None:
                return False
            if time.monotonic() - self._pending_wall0 < self._flush_period_s:
                return False
            self._flush_locked()
            return True

    # -- typed writers ---------------------------------------------------------
    def write_imu(self, stamp_ns: int, angular_velocity_xyz: Sequence[float],
                  angular_velocity_covariance: Sequence[float], frame_id: str = "imu_link",
                  log_time_ns: int | None = None, *, topic: str = TOPIC_IMU) -> None:
        """Write one ``sensor_msgs/msg/Imu`` carrying a rate only (REP-145).

        The one-message case of :meth:`write_imu_batch` (same bytes).

        Parameters
        ----------
        stamp_ns : int
            ``header.stamp`` (ns; int32 seconds).
        angular_velocity_xyz : sequence of 3 float
            Measured body rate (rad/s), finite.
        angular_velocity_covariance : sequence of 9 float (or 3x3)
            Row-major covariance of the rate ((rad/s)^2), finite.
        frame_id : str
            ``header.frame_id``.
        log_time_ns : int, optional
            MCAP log (receive) time (ns, >= 0), also the publish time; default
            `stamp_ns`.
        topic : str
            Default ``/imu``.
        """
        av = _one_row(angular_velocity_xyz, 3, "angular_velocity_xyz")
        cov = _one_row(angular_velocity_covariance, 9, "angular_velocity_covariance")
        stamp, logs = _one_stamp(stamp_ns, log_time_ns)
        self.write_imu_batch(stamp, av, cov, frame_id, logs, topic=topic)

    def write_vector3_stamped(self, topic: str, stamp_ns: int, xyz: Sequence[float],
                              frame_id: str = "imu_link", log_time_ns: int | None = None) -> None:
        """Write one ``geometry_msgs/msg/Vector3Stamped`` (one-message :meth:`write_vector3_stamped_batch`).

        Parameters
        ----------
        topic : str
            E.g. ``/gyro_sim/true_rate`` (rad/s) or ``/gyro_sim/drive_amplitude`` (m).
        stamp_ns : int
            ``header.stamp`` (ns).
        xyz : sequence of 3 float
            One value per axis, in the topic's unit, finite.
        frame_id : str
        log_time_ns : int, optional
            As for :meth:`write_imu`.
        """
        v = _one_row(xyz, 3, "xyz")
        stamp, logs = _one_stamp(stamp_ns, log_time_ns)
        self.write_vector3_stamped_batch(topic, stamp, v, frame_id, logs)

    def _write_batch(self, topic: str, msgtype: str, payload: np.ndarray,
                     log_times: np.ndarray) -> None:
        with self._lock:
            self._check_open()
            cid = self._channel(topic, msgtype)
            self._add_fixed(topic, cid, np.ascontiguousarray(log_times, dtype=np.uint64), payload)

    def _add_fixed(self, topic: str, cid: int, logs: np.ndarray, payload: np.ndarray) -> None:
        """Many :meth:`_add` calls at once, with the same chunk boundaries (caller holds the lock).

        The size and log-time flush criteria are evaluated exactly where :meth:`_add` would (the
        records have a fixed size); the wall-clock one once per run of messages.
        """
        w = self._writer
        rec_size = 31 + payload.dtype.itemsize
        i, n = 0, len(logs)
        while i < n:
            if self._pending_n == 0:
                self._pending_log0 = int(logs[i])
                self._pending_wall0 = time.monotonic()
            k = n - i
            room = self._chunk_size - len(w._chunk)
            k_size = max(room // rec_size + 1, 1)  # the message after which the chunk exceeds the size
            k = min(k, k_size)
            flush = k == k_size
            if self._flush_period_ns is not None:
                late = np.nonzero(np.abs(logs[i:i + k].astype(np.int64) - self._pending_log0)
                                  >= self._flush_period_ns)[0]
                if len(late):
                    k, flush = int(late[0]) + 1, True
                if time.monotonic() - self._pending_wall0 >= self._flush_period_s:
                    k, flush = 1, True
            seq = self._sequence[cid]
            w.add_messages(cid, logs[i:i + k], payload[i:i + k], seq)
            self._sequence[cid] = (seq + k) & 0xFFFFFFFF
            self._counts[topic] += k
            self._pending_n += k
            i += k
            if flush:
                self._flush_locked()

    def _batch_log_times(self, stamps: np.ndarray, log_times_ns: Any) -> np.ndarray:
        logs = stamps if log_times_ns is None else np.asarray(log_times_ns)
        if logs.shape != stamps.shape or not (np.issubdtype(logs.dtype, np.integer)
                                              or logs.size == 0):
            raise ValueError(f"log_times_ns: expected {stamps.shape[0]} integer ns, got dtype "
                             f"{logs.dtype} shape {logs.shape}")
        if logs.size and int(logs.min()) < 0:
            i = int(np.argmin(logs))
            raise ValueError(f"log_times_ns[{i}]={int(logs[i])}: must be >= 0")
        return logs.astype(np.uint64)

    def write_imu_batch(self, stamps_ns: Any, angular_velocity: Any, covariance: Any,
                        frame_id: str = "imu_link", log_times_ns: Any = None, *,
                        topic: str = TOPIC_IMU) -> None:
        """Write n Imu messages at once (vectorised encoding; same bytes as :meth:`write_imu`).

        Parameters
        ----------
        stamps_ns : (n,) int array
            Header stamps (ns).
        angular_velocity : (n, 3) float array
            Rates (rad/s).
        covariance : (9,), (3, 3), (n, 9) or (n, 3, 3) float array
            Row-major rate covariance ((rad/s)^2), one for all or one per message.
        frame_id : str
        log_times_ns : (n,) int array, optional
            Default the stamps.
        topic : str

        Notes
        -----
        Messages are stored in array order; to keep several topics interleaved
        in time, write them in blocks (e.g. one per output period or per second).
        """
        stamps, sec, nsec = split_stamps(stamps_ns)
        n = stamps.shape[0]
        av = finite_rows(angular_velocity, n, 3, "angular_velocity")
        if av.shape != (n, 3) or np.ndim(angular_velocity) != 2:
            raise ValueError(f"angular_velocity: expected shape ({n}, 3), "
                             f"got {np.shape(angular_velocity)}")
        cov = finite_rows(covariance, n, 9, "covariance")
        logs = self._batch_log_times(stamps, log_times_ns)
        payload = imu_payloads(sec, nsec, av, cov, frame_id)
        self._write_batch(topic, IMU_TYPE, payload, logs)

    def write_vector3_stamped_batch(self, topic: str, stamps_ns: Any, xyz: Any,
                                    frame_id: str = "imu_link", log_times_ns: Any = None) -> None:
        """Write n Vector3Stamped messages at once (same bytes as :meth:`write_vector3_stamped`).

        Parameters
        ----------
        topic : str
        stamps_ns : (n,) int array
            Header stamps (ns).
        xyz : (n, 3) float array
            One row per message, x y z = the three axes, in the topic's unit.
        frame_id : str
        log_times_ns : (n,) int array, optional
            Default the stamps.
        """
        stamps, sec, nsec = split_stamps(stamps_ns)
        n = stamps.shape[0]
        if np.ndim(xyz) != 2:
            raise ValueError(f"xyz: expected shape ({n}, 3), got {np.shape(xyz)}")
        v = finite_rows(xyz, n, 3, "xyz")
        logs = self._batch_log_times(stamps, log_times_ns)
        payload = vector3_stamped_payloads(sec, nsec, v, frame_id)
        self._write_batch(topic, VECTOR3_STAMPED_TYPE, payload, logs)

    def write_diagnostics(self, stamp_ns: int, statuses: Sequence[Mapping[str, Any]],
                          frame_id: str = "", log_time_ns: int | None = None, *,
                          topic: str = TOPIC_DIAGNOSTICS) -> None:
        """Write one ``diagnostic_msgs/msg/DiagnosticArray`` (mcap_ros2's serialiser).

        Parameters
        ----------
        stamp_ns : int
            ``header.stamp`` (ns).
        statuses : sequence of mapping
            See :func:`gyro_sim.mcap.cdr.diagnostic_array` (put units in the
            value keys, e.g. ``"f_drive_hz"``).
        frame_id : str
        log_time_ns : int, optional
            Default `stamp_ns`.
        topic : str
        """
        msg = diagnostic_array(stamp_ns, statuses, frame_id)
        self.write(topic, DIAGNOSTIC_ARRAY_TYPE, msg,
                   stamp_ns if log_time_ns is None else log_time_ns)

    # -- generic writers -------------------------------------------------------
    def write(self, topic: str, msgtype: str, msg: Any, log_time_ns: int,
              publish_time_ns: int | None = None, *, schema_text: str | None = None,
              qos: Mapping | Sequence[Mapping] | None = None) -> None:
        """Write any ROS 2 message given as a dict (or attribute object).

        Parameters
        ----------
        topic : str
        msgtype : str
            ``pkg/msg/Type``.
        msg : mapping or object
            Field values by name (nested mappings for nested messages, missing
            fields take their defaults), encoded with mcap_ros2's serializer.
        log_time_ns : int
            MCAP log time (ns, >= 0).
        publish_time_ns : int, optional
            Default `log_time_ns`.
        schema_text : str, optional
            Full concatenated ``ros2msg`` definition; needed the first time a
            type without an embedded definition is written.
        qos : mapping or sequence of mapping, optional
            Offered QoS profile(s) (:func:`qos_profile`) for a new topic.
        """
        msgtype = normalize_msgtype(msgtype)
        log_time = check_time(log_time_ns, "log_time_ns")
        publish = log_time if publish_time_ns is None else check_time(publish_time_ns,
                                                                       "publish_time_ns")
        with self._lock:
            self._check_open()
            cid = self._channel(topic, msgtype, schema_text, qos)
            encoder = self._encoders.get(msgtype)
            if encoder is None:
                text = self._schema_texts[msgtype]
                try:
                    encoders = serialize_dynamic(msgtype, text)
                    encoder = encoders[msgtype]
                except Exception as exc:
                    raise ValueError(f"definition of {msgtype!r} does not parse: {exc}") from exc
                self._encoders[msgtype] = encoder
            try:
                data = encoder(msg)
            except Exception as exc:
                raise ValueError(f"cannot encode {msgtype!r} message {msg!r} for topic "
                                 f"{topic!r}: {exc}") from exc
            self._add(topic, cid, log_time, publish, data)

    def write_serialized(self, topic: str, msgtype: str, data: bytes, log_time_ns: int,
                         publish_time_ns: int | None = None, *, schema_text: str | None = None,
                         qos: Mapping | Sequence[Mapping] | None = None) -> None:
        """Write an already CDR-serialised message (e.g. replayed from another bag).

        Parameters are those of :meth:`write`, with `data` the CDR payload
        (including its 4-byte encapsulation header).
        """
        msgtype = normalize_msgtype(msgtype)
        if not isinstance(data, (bytes, bytearray, memoryview)) or len(data) < 4:
            raise ValueError(f"data: expected CDR bytes (>= 4), got {type(data).__name__}")
        log_time = check_time(log_time_ns, "log_time_ns")
        publish = log_time if publish_time_ns is None else check_time(publish_time_ns,
                                                                       "publish_time_ns")
        with self._lock:
            self._check_open()
            cid = self._channel(topic, msgtype, schema_text, qos)
            self._add(topic, cid, log_time, publish, bytes(data))

    def close(self) -> None:
        """Close the chunk, write summary, indexes and statistics, close the file.

        Idempotent.
        """
        with self._lock:
            if self._closed:
                return
            self._closed = True
            try:
                self._writer.finish()
                self._file.flush()
                if self._fsync:
                    os.fsync(self._file.fileno())
            finally:
                self._file.close()


def _one_row(values: Any, n: int, name: str) -> np.ndarray:
    """(1, n) finite floats of a one-message write; errors name the element (``xyz[1]``)."""
    if isinstance(values, np.ndarray):
        values = values.ravel().tolist()
    try:
        items = list(values)
    except TypeError:
        raise ParameterError(name, values, f"expected a sequence of {n} floats") from None
    if len(items) != n:
        raise ValueError(f"{name}: expected {n} values, got {len(items)}")
    return np.array([[real(f"{name}[{i}]", v) for i, v in enumerate(items)]], dtype=np.float64)


def _one_stamp(stamp_ns: Any, log_time_ns: Any) -> tuple[np.ndarray, np.ndarray]:
    stamp = integer("stamp_ns", stamp_ns)
    log = check_time(stamp if log_time_ns is None else log_time_ns, "log_time_ns")
    return np.array([stamp], dtype=np.int64), np.array([log], dtype=np.uint64)


# ---------------------------------------------------------------------------
# one run, one function
# ---------------------------------------------------------------------------

def _pad3(values: Any) -> np.ndarray:
    """(n, k <= 3) (or (n,)) values as (n, 3), the missing axes zero."""
    a = np.asarray(values, dtype=np.float64)
    if a.ndim == 1:
        a = a[:, None]
    if a.ndim != 2 or a.shape[1] > 3:
        raise ValueError(f"expected (n, 1..3) per-axis values, got shape {a.shape}")
    if a.shape[1] == 3:
        return a
    out = np.zeros((a.shape[0], 3))
    out[:, :a.shape[1]] = a
    return out


class ImuSeries(NamedTuple):
    """``sensor_msgs/msg/Imu`` messages of a block.

    Attributes
    ----------
    stamps_ns : (n,) int array
        Header stamps (ns), also the log times.
    angular_velocity_rad_s : (n, k) float array, k <= 3
        Published rate (rad/s); axes beyond k are written as 0.
    covariance_rad2_s2 : (9,), (3, 3) or (n, 9) float array
        Row-major rate covariance ((rad/s)^2).
    topic : str
    """

    stamps_ns: np.ndarray
    angular_velocity_rad_s: np.ndarray
    covariance_rad2_s2: np.ndarray
    topic: str = TOPIC_IMU


class Vector3Series(NamedTuple):
    """``geometry_msgs/msg/Vector3Stamped`` messages of a block.

    Attributes
    ----------
    topic : str
    stamps_ns : (n,) int array
        Header stamps (ns), also the log times.
    xyz : (n, k) float array, k <= 3
        One row per message in the topic's unit (rad/s, m); axes beyond k are 0.
    """

    topic: str
    stamps_ns: np.ndarray
    xyz: np.ndarray


class Diagnostics(NamedTuple):
    """One ``diagnostic_msgs/msg/DiagnosticArray`` (see :meth:`McapRecorder.write_diagnostics`)."""

    stamp_ns: int
    statuses: Sequence[Mapping[str, Any]]


def write_run(path: str | os.PathLike, blocks: Iterable[Sequence[Any]], *, source: str,
              config: Any = None, figures: Mapping[str, Any] | None = None, seed: Any = None,
              run: Mapping[str, Any] | None = None, frame_id: str = "imu_link",
              flush_period_s: float | None = None, compression: str = "zstd",
              chunk_size: int = 1 << 20) -> dict[str, int]:
    """Write a run to `path`: its description, then its blocks of messages, in order.

    Parameters
    ----------
    path : str or os.PathLike
    blocks : iterable of sequences of ImuSeries, Vector3Series or Diagnostics
        Consumed lazily (a generator emulating block by block keeps the
        memory flat); the items of a block are written in order, so topics
        interleave in time block by block (e.g. one second per block).
    source, config, figures, seed, run
        The description, see :func:`gyro_sim.mcap.metadata.run_metadata`.
    frame_id : str
        ``header.frame_id`` of the Imu and Vector3Stamped messages.
    flush_period_s, compression, chunk_size
        See :class:`McapRecorder`. The default ``flush_period_s=None`` closes
        chunks by size only: an offline run writes far faster than real time,
        and fewer chunks keep the summary small.

    Returns
    -------
    dict of str to int
        Messages written per topic.
    """
    meta = run_metadata(source, config=config, figures=figures, seed=seed, run=run)
    with naming_path(path), McapRecorder(path, meta, flush_period_s=flush_period_s, compression=compression,
                                         chunk_size=chunk_size) as rec:  # a failed write names the file
        for block in blocks:
            for item in block:
                if isinstance(item, ImuSeries):
                    rec.write_imu_batch(item.stamps_ns, _pad3(item.angular_velocity_rad_s),
                                        item.covariance_rad2_s2, frame_id, topic=item.topic)
                elif isinstance(item, Vector3Series):
                    rec.write_vector3_stamped_batch(item.topic, item.stamps_ns, _pad3(item.xyz),
                                                    frame_id)
                elif isinstance(item, Diagnostics):
                    rec.write_diagnostics(int(item.stamp_ns), item.statuses)
                else:
                    raise TypeError(f"block item {item!r}: expected ImuSeries, Vector3Series "
                                    "or Diagnostics")
        return rec.message_counts
