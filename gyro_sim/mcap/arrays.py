"""Whole topics of ``sensor_msgs/msg/Imu`` / ``geometry_msgs/msg/Vector3Stamped`` as numpy arrays.

:func:`read_imu_arrays` and :func:`read_vector3_arrays` take the message
blocks of :class:`gyro_sim.mcap.reader._Scanner` (tolerant of truncation and
corruption, see :mod:`gyro_sim.mcap.reader`) and decode the CDR payloads
with numpy, a batch of up to 65536 messages at a time: the rows of equal
length are gathered (a strided view when the messages repeat evenly in a
chunk), the stamp and frame-id length read at fixed offsets, the doubles at
the offset the frame-id padding gives.

The fast path applies to a channel whose schema has, section by section,
the field lines of the standard Jazzy definition, in plain little-endian CDR;
a payload it cannot read (big endian, too short) and any channel with another
definition go through mcap_ros2's dynamic decoder instead, with the same
results (tested value for value, bit for bit).

Why hand-written
----------------
The per-message decoder of mcap_ros2 builds a Python object per message;
``benchmarks/bench_mcap.py`` measures both on a recorded run.
"""
from __future__ import annotations

from typing import Any

import numpy as np
from mcap.records import Channel
from mcap_ros2.decoder import DecoderFactory as _Ros2DecoderFactory

from gyro_sim.mcap.cdr import NS
from gyro_sim.mcap.reader import ReadReport, _Block, _gather, _Scanner
from gyro_sim.mcap.schemas import IMU_TYPE, SECTIONS, TOPIC_IMU, VECTOR3_STAMPED_TYPE, definition_sections

__all__ = ["read_imu_arrays", "read_vector3_arrays"]

def _frames(rows: np.ndarray, slen: np.ndarray) -> np.ndarray:
    """Object array of the frame_id strings of CDR `rows` (chars at 16, length incl. NUL)."""
    out = np.empty(rows.shape[0], dtype=object)
    for length in np.unique(slen).tolist():
        sel = np.flatnonzero(slen == length) if out.size > 1 else np.zeros(1, dtype=np.int64)
        if length <= 1:
            out[sel] = ""
            continue
        raw = rows[sel, 16:15 + length]
        if (raw == raw[0]).all():
            out[sel] = raw[0].tobytes().decode("utf-8", "replace")
            continue
        strs = np.ascontiguousarray(raw).view(f"S{length - 1}")[:, 0]
        uniq, inv = np.unique(strs, return_inverse=True)
        # np.unique on bytes drops trailing NULs; the CDR string has none (length incl. NUL)
        names = np.array([u.decode("utf-8", "replace") for u in uniq], dtype=object)
        out[sel] = names[inv]
    return out


def _fast_ok(scanner: _Scanner, ch: Channel, msgtype: str) -> bool:
    schema = scanner.schemas.get(ch.schema_id)
    if schema is None or ch.message_encoding != "cdr" or schema.encoding != "ros2msg":
        return False
    try:
        theirs = definition_sections(schema.name, schema.data.decode("utf-8"))
    except UnicodeDecodeError:
        return False
    return all(theirs.get(k) == v for k, v in SECTIONS[msgtype].items())


class _ArrayBuilder:
    """Collects message payloads of one topic, decodes them in vectorised batches."""

    BATCH = 1 << 16

    def __init__(self, msgtype: str, path: str):
        self.imu = msgtype == IMU_TYPE
        self.width = 24 if self.imu else 3  # Imu: angular velocity, its covariance, linear acceleration, its covariance
        self.body = 296 if self.imu else 24  # bytes from the first double to the end
        self.path = path
        self.n = 0
        self._pending: dict[int, list[tuple[np.ndarray, np.ndarray]]] = {}  # len -> rows, idx
        self._pending_n = 0
        self._slow: list[tuple[int, bytes, Any]] = []
        self.idx: list[np.ndarray] = []
        self.head: list[np.ndarray] = []
        self.vals: list[np.ndarray] = []
        self.frames: list[np.ndarray] = []
        self.log: list[np.ndarray] = []
        self.pub: list[np.ndarray] = []

    def add(self, block: _Block, sel: np.ndarray, decoders: dict[int, Any] | None) -> None:
        """Queue messages `sel` of `block`; `decoders` (cid -> decoder) forces the slow path."""
        m = sel.size
        gidx = np.arange(self.n, self.n + m, dtype=np.int64)
        self.n += m
        self.log.append(block.log_times[sel].astype(np.int64))
        self.pub.append(block.publish_times[sel].astype(np.int64))
        d0, dl = block.data_off[sel], block.data_len[sel]
        if decoders is not None:
            cids = block.cids[sel].tolist()
            for j in range(m):
                a = int(d0[j])
                self._slow.append((int(gidx[j]), block.buf[a:a + int(dl[j])], decoders[cids[j]]))
            return
        lengths = np.unique(dl).tolist() if m > 1 else [int(dl[0])]
        for length in lengths:
            rows_sel = np.flatnonzero(dl == length) if len(lengths) > 1 else slice(None)
            starts = d0[rows_sel]
            rows = _gather(block.u8, starts, length, np.uint8) if length else \
                np.zeros((starts.size, 0), dtype=np.uint8)
            self._pending.setdefault(length, []).append((rows, gidx[rows_sel]))
            self._pending_n += starts.size
        if self._pending_n >= self.BATCH:
            self._decode_pending()

    def _decode_pending(self) -> None:
        for length, parts in self._pending.items():
            rows = np.concatenate([p[0] for p in parts]) if len(parts) > 1 else parts[0][0]
            gidx = np.concatenate([p[1] for p in parts]) if len(parts) > 1 else parts[0][1]
            self._decode_rows(length, rows, gidx)
        self._pending.clear()
        self._pending_n = 0

    def _decode_rows(self, length: int, rows: np.ndarray, gidx: np.ndarray) -> None:
        n = rows.shape[0]
        ok = np.zeros(n, dtype=bool)
        if length >= 16:
            ok = (rows[:, 0] == 0) & (rows[:, 1] == 1)  # plain CDR, little endian
        head = rows[:, 4:16] if length >= 16 else np.zeros((n, 12), dtype=np.uint8)
        h = np.ascontiguousarray(head).view("<u4")
        sec = h[:, 0].view("<i4").astype(np.int64)
        nsec = h[:, 1].astype(np.int64)
        slen = h[:, 2].astype(np.int64)
        dstart = 4 + ((12 + slen + 7) // 8) * 8
        ok &= (dstart + self.body <= length) & (16 + slen <= length)
        bad = np.flatnonzero(~ok)
        if bad.size:
            for j in bad.tolist():
                self._slow.append((int(gidx[j]), rows[j].tobytes(), None))
            keep = np.flatnonzero(ok)
            rows, gidx, sec, nsec, slen, dstart = (a[keep] for a in
                                                  (rows, gidx, sec, nsec, slen, dstart))
        if not rows.shape[0]:
            return
        first = 104 if self.imu else 0
        vals = np.empty((rows.shape[0], self.width), dtype=np.float64)
        for d in np.unique(dstart).tolist():
            sel = dstart == d
            block = rows[sel, d + first:d + first + 8 * self.width] if not sel.all() else \
                rows[:, d + first:d + first + 8 * self.width]
            vals[sel] = np.ascontiguousarray(block).view("<f8")
        self.idx.append(gidx)
        self.head.append(sec * NS + nsec)
        self.vals.append(vals)
        self.frames.append(_frames(rows, slen))

    def finish(self, default_decoder: Any) -> dict[str, np.ndarray]:
        self._decode_pending()
        n = self.n
        t = np.zeros(n, dtype=np.int64)
        vals = np.zeros((n, self.width), dtype=np.float64)
        frames = np.empty(n, dtype=object)
        for gidx, head, v, fr in zip(self.idx, self.head, self.vals, self.frames, strict=False):
            t[gidx], vals[gidx], frames[gidx] = head, v, fr
        for j, data, dec in self._slow:  # mcap_ros2's dynamic decoder
            try:
                msg = (dec or default_decoder)(data)
            except Exception as exc:
                raise ValueError(f"{self.path}: message #{j} of the topic does not decode: "
                                 f"{type(exc).__name__}: {exc}") from exc
            t[j] = msg.header.stamp.sec * NS + msg.header.stamp.nanosec
            frames[j] = msg.header.frame_id
            if self.imu:
                w = msg.angular_velocity
                a = msg.linear_acceleration
                vals[j] = [w.x, w.y, w.z, *msg.angular_velocity_covariance, a.x, a.y, a.z,
                           *msg.linear_acceleration_covariance]
            else:
                v = msg.vector
                vals[j] = [v.x, v.y, v.z]
        out = {"t_ns": t,
               "log_time_ns": np.concatenate(self.log) if self.log else np.zeros(0, np.int64),
               "publish_time_ns": (np.concatenate(self.pub) if self.pub
                                   else np.zeros(0, np.int64)),
               "frame_id": frames}
        if self.imu:
            out["angular_velocity"] = np.ascontiguousarray(vals[:, :3])
            out["covariance"] = np.ascontiguousarray(vals[:, 3:12])
            out["linear_acceleration"] = np.ascontiguousarray(vals[:, 12:15])
            out["linear_acceleration_covariance"] = np.ascontiguousarray(vals[:, 15:])
        else:
            out["xyz"] = vals
        return out


def _read_arrays(path: Any, topic: str, msgtype: str, report: ReadReport | None,
                 skip_bad_chunks: bool, warn: bool = True) -> dict[str, np.ndarray]:
    rep = report if report is not None else ReadReport()
    scanner = _Scanner(path, rep, skip_bad_chunks=skip_bad_chunks, quiet=not warn)
    builder = _ArrayBuilder(msgtype, rep.path)
    factory = _Ros2DecoderFactory()
    default_decoder = None
    known: dict[int, Any] = {}  # cid -> None (fast path) or a decoder (slow path)
    seen_topic = False
    target = np.zeros(0, dtype=np.uint16)
    for block in scanner.blocks():
        if len(known) != sum(1 for ch in scanner.channels.values() if ch.topic == topic):
            for cid, ch in scanner.channels.items():
                if ch.topic != topic or cid in known:
                    continue
                schema = scanner.schemas.get(ch.schema_id)
                name = schema.name if schema is not None else "<no schema>"
                if name.replace("/msg/", "/") != msgtype.replace("/msg/", "/"):
                    raise ValueError(f"topic {topic!r} in {rep.path} carries {name!r}, "
                                     f"not {msgtype!r}")
                dec = factory.decoder_for(ch.message_encoding, schema)
                if dec is None:
                    raise ValueError(f"topic {topic!r} in {rep.path} is not ROS 2 CDR "
                                     f"(message encoding {ch.message_encoding!r}, schema "
                                     f"encoding {schema.encoding!r})")
                default_decoder = default_decoder or dec
                known[cid] = None if _fast_ok(scanner, ch, msgtype) else dec
            target = np.fromiter(known, dtype=np.uint16)
            seen_topic = True
        if not target.size:
            continue
        cids = block.cids
        if target.size == 1:
            sel = np.flatnonzero(cids == target[0])
        else:
            sel = np.flatnonzero(np.isin(cids, target))
        if not sel.size:
            continue
        slow = {c: d for c, d in known.items() if d is not None}
        if not slow:
            builder.add(block, sel, None)
        else:
            is_slow = np.isin(cids[sel], np.fromiter(slow, dtype=np.uint16))
            # keep file order: split the block into runs of one kind
            edges = np.flatnonzero(np.diff(is_slow.astype(np.int8))) + 1
            for run in np.split(sel, edges):
                if not run.size:
                    continue
                builder.add(block, run, slow if cids[run[0]] in slow else None)
    if not seen_topic and rep.complete:
        present = sorted({ch.topic for ch in scanner.channels.values()})
        raise LookupError(f"topic {topic!r} not found in {rep.path} (topics: {present})")
    return builder.finish(default_decoder)


def read_imu_arrays(path: Any, topic: str = TOPIC_IMU, *, report: ReadReport | None = None,
                    skip_bad_chunks: bool = False, warn: bool = True) -> dict[str, np.ndarray]:
    """Decode every ``sensor_msgs/msg/Imu`` of `topic` into numpy arrays (fast path).

    Parameters
    ----------
    path : str, os.PathLike or binary file object
    topic : str
    report : ReadReport, optional
        Filled in (see :func:`gyro_sim.mcap.reader.read_serialized`).
    skip_bad_chunks, warn : bool
        See :func:`gyro_sim.mcap.reader.read_serialized` (``warn=False``: a caller that reads the
        file several times and reports it incomplete itself logs nothing).

    Returns
    -------
    dict
        ``t_ns`` (n,) int64 header stamps (ns); ``log_time_ns``,
        ``publish_time_ns`` (n,) int64 (ns); ``angular_velocity`` (n, 3)
        float64 (rad/s); ``covariance`` (n, 9) float64 row-major
        ((rad/s)^2); ``linear_acceleration`` (n, 3) (m/s^2) and
        ``linear_acceleration_covariance`` (n, 9) ((m/s^2)^2; ``[0] = -1``: unknown,
        REP-145); ``frame_id`` (n,) object array of str. File order.

    Raises
    ------
    LookupError
        A complete file has no channel of that topic (an incomplete one gives
        empty arrays: the topic may have been in the lost part).
    ValueError
        The topic carries another type, or a message does not decode.
    """
    return _read_arrays(path, topic, IMU_TYPE, report, skip_bad_chunks, warn)


def read_vector3_arrays(path: Any, topic: str, *, report: ReadReport | None = None,
                        skip_bad_chunks: bool = False, warn: bool = True) -> dict[str, np.ndarray]:
    """Decode every ``geometry_msgs/msg/Vector3Stamped`` of `topic` into numpy arrays.

    Returns
    -------
    dict
        ``t_ns``, ``log_time_ns``, ``publish_time_ns`` (n,) int64 (ns);
        ``xyz`` (n, 3) float64 in the topic's unit; ``frame_id`` (n,) object.

    Raises
    ------
    LookupError, ValueError
        As :func:`read_imu_arrays`.
    """
    return _read_arrays(path, topic, VECTOR3_STAMPED_TYPE, report, skip_bad_chunks, warn)
