"""Recording off the pacer thread: a bounded queue and a writer thread that owns the MCAP file.

The pacer (``/imu`` samples and the emulator's internals) and the executor (raw input,
diagnostics) only append a compact item to a ``collections.deque`` (atomic, no lock); the
writer thread builds and serializes the messages and writes them with
:class:`ros_node.recorder.RunRecorder`. So a slow disk, a flush stall or a failing write never
delays a tick or a callback, the way rosbag2 writes from its own thread.

* **Bounded.** At most ``max_items`` items wait (default about 10 s of a 1 kHz node); beyond,
  an item is dropped and its messages counted as *not recorded*, never an ``/imu`` sample. The
  logger says so at the first drop, then at most every :attr:`RecordQueue.DROP_LOG_S` with the
  count since (the only work a drop adds on the pacer thread, and only then).
* **Failure.** A write error (ENOSPC, EIO, the directory removed, a read-only remount) stops the
  recording: the writer closes what it can, records the reason, and counts every later message
  as not recorded. Publishing goes on. :attr:`RecordQueue.status` tells /diagnostics. What was
  written stays readable: chunks are whole records, so a file cut by ENOSPC gives every complete
  chunk to a streaming reader (``NonSeekingReader``, ``gyro-sim analyze``, which calls it incomplete).
* **Pieces.** With ``next_piece`` (a factory of piece ``k``) the writer closes the current
  file (summary written) and opens the next before the first tick (``samples`` item) whose log
  time is ``max_duration_ns`` past the piece's first, or once the file holds ``max_bytes``: an
  item (one tick's samples, one input, one diagnostics array) lies in exactly one piece, so no
  message is lost or repeated at a boundary, and memory stays flat (a closed piece's summary
  is freed). The other items (inputs, diagnostics) go into the current piece until it is past
  *twice* a limit, which only a node that has not ticked for a whole limit reaches (inactive,
  or a paused simulation clock): so every piece of a pacing node starts with ``/imu`` samples,
  and the closing diagnostics, which come after the last tick, never open a piece of their own
  (a piece holding nothing but ``/diagnostics``, which ``read_imu_arrays`` cannot read and a
  user would not expect). A piece then overruns its limit by what arrives before the next
  tick: at most one output period of inputs and diagnostics.
* **Low disk.** With ``min_free_bytes`` the writer checks the file system's free space (at most
  every :attr:`RecordQueue.FREE_CHECK_S`) and, below it, stops cleanly before the disk is full:
  the file is finalised with its summary and the status says why.
"""
from __future__ import annotations

import os
import threading
import time
from collections import deque

import numpy as np
from geometry_msgs.msg import Vector3Stamped
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Imu

from ros_node import recorder as R

_NS = 1_000_000_000
#: internals topics in the order of an ``internals`` item's rows
_INTERNALS = (R.TRUE_RATE_TOPIC, R.IN_PHASE_TOPIC, R.QUADRATURE_TOPIC, R.DRIVE_AMPLITUDE_TOPIC)


class RecordQueue:
    """Queue of recording items and the writer thread that drains it into a :class:`~ros_node.recorder.RunRecorder`.

    Parameters
    ----------
    recorder : RunRecorder
        Open recording, owned by the writer thread from here on.
    frame_id : str
        Frame of the recorded messages.
    max_items : int
        Queue bound (items; an item is one tick's samples, one input, or one diagnostics array).
    period_s : float
        How often the writer drains the queue (s).
    """

    #: seconds between free-space checks
    FREE_CHECK_S = 0.5
    #: the window of the file's growth rate behind the free-space floor (s)
    RATE_WINDOW_S = 3.0
    #: at most one "queue full" log line per this many seconds (the first drop is logged at once)
    DROP_LOG_S = 10.0

    def __init__(self, recorder, frame_id: str, max_items: int = 20000, period_s: float = 0.02, logger=None,
                 min_free_bytes: int = 0, next_piece=None, max_duration_ns: int = 0, max_bytes: int = 0,
                 topics: dict | None = None):
        self.recorder = recorder
        self.path = recorder.path
        self.max_items = int(max_items)
        self._q: deque = deque()
        self._imu = Imu()
        self._imu.orientation_covariance[0] = -1.0
        self._imu.linear_acceleration_covariance[0] = -1.0
        self._imu.header.frame_id = frame_id
        self._vec = Vector3Stamped()
        self._vec.header.frame_id = frame_id
        self._period_s = period_s
        self._logger = logger
        self._stop = threading.Event()
        self.recorded = 0  # messages written
        self.not_recorded = 0  # messages dropped (queue full, or after a failure)
        self._full_dropped = 0  # messages dropped on a full queue since the last log line
        self._full_logged: float | None = None  # time.monotonic() of that line (None: none yet)
        self.failure: str | None = None
        self.stopped: str | None = None  # a clean stop (low disk): the file is finalised
        self.finished = False
        self.min_free_bytes = int(min_free_bytes)
        self._free_checked = 0.0
        self._marks: deque = deque()  # (time, bytes written) at the free-space checks
        self._imu_topic = R.IMU_TOPIC if topics is None else topics["imu"]
        self._internal_topics = _INTERNALS if topics is None else tuple(topics["internals"])
        self._accel_topic = None if topics is None else topics.get("linear_acceleration")
        self._next_piece = next_piece
        self._max_duration_ns = int(max_duration_ns) if next_piece is not None else 0
        self._max_bytes = int(max_bytes) if next_piece is not None else 0
        self.piece = 0  # the current piece's index (its path: ``path``); no list of them: a node records for weeks
        self._piece_t0: int | None = None
        self._thread = threading.Thread(target=self._run, name="gyro_sim_recorder", daemon=True)
        self._thread.start()

    # -- producers (pacer, executor)
    def submit(self, item: tuple, n_messages: int = 1) -> None:
        """Queue one item (never blocks); dropped and counted if the queue is full or recording stopped."""
        if self.failure is not None or self.stopped is not None or self.finished:
            self.not_recorded += n_messages
            return
        if len(self._q) >= self.max_items:
            self.not_recorded += n_messages
            self._full_dropped += n_messages
            if self._logger is not None:
                self._log_full()
            return
        self._q.append(item)

    def _log_full(self) -> None:
        """The throttled line of a full queue: the first drop, then at most every :attr:`DROP_LOG_S`."""
        now = time.monotonic()
        last = self._full_logged
        if last is not None and now - last < self.DROP_LOG_S:
            return
        n, self._full_dropped, self._full_logged = self._full_dropped, 0, now
        since = "" if last is None else f" in the last {now - last:.0f} s"
        self._logger.warn(f"recording queue full ({self.max_items} items, the writer is behind): {n} recorded "
                          f"message(s) dropped{since}, {self.not_recorded} not recorded in all; /imu goes on "
                          f"({self.path})")

    def imu_static(self, covariance, frame_id: str, accel_covariance=None) -> None:
        """The recorded /imu's covariance, frame and (when given) linear-acceleration covariance."""
        self.submit(("static", tuple(covariance), frame_id,
                     None if accel_covariance is None else tuple(accel_covariance)), 0)

    def samples(self, stamps, rates, internals=None, internal_stamps=None, accel=None) -> None:
        """One tick's ``/imu`` samples (stamps ns, rates rows) and, if given, the internals rows
        ``(true, in-phase, quadrature, drive amplitude)``, each ``n`` rows of 3, at
        ``internal_stamps`` (the grid times; default the /imu stamps); ``accel``: ``(measured, truth)``
        linear-acceleration rows (m/s^2, :mod:`ros_node.accel`): the measured in the /imu messages,
        the truth on the linear-acceleration topic at the internals' stamps."""
        self.submit(("samples", stamps, rates, internals, internal_stamps or stamps, accel),
                    _messages(("samples", stamps, rates, internals, None, accel)))

    def write(self, topic: str, data: bytes, log_ns: int) -> None:
        """Serialized bytes of a message on a declared topic (input, diagnostics, events)."""
        self.submit(("raw", topic, data, log_ns))

    @property
    def closed(self) -> bool:
        return self.finished or self.failure is not None

    @property
    def pending(self) -> int:
        return len(self._q)

    @property
    def status(self) -> dict:
        """For /diagnostics: state, reason, messages recorded, not recorded, queued, path."""
        state = ("failed" if self.failure is not None else "stopped" if self.stopped is not None
                 else "finished" if self.finished else "recording")
        try:
            size = os.path.getsize(self.path)
        except OSError:
            size = -1
        return dict(state=state, reason=self.failure or self.stopped or "", recorded=self.recorded,
                    not_recorded=self.not_recorded, queued=len(self._q), path=str(self.path), bytes=size)

    # -- the writer thread
    def _run(self) -> None:
        while not self._stop.is_set():
            self._stop.wait(self._period_s)
            self._drain()

    def _drain(self) -> None:
        q = self._q
        item, before = None, 0
        if self.min_free_bytes and self.failure is None and self.stopped is None and not self.finished:
            self._check_free_space()
        try:
            while q:
                item, before = q.popleft(), self.recorded
                if self._next_piece is not None:
                    self._maybe_next_piece(item)
                self._write(item)
            item = None
            if self.failure is None and self.stopped is None and not self.finished:
                self.recorder.maybe_flush()
        except Exception as exc:  # noqa: BLE001 - any write failure stops the recording, never the node
            if item is not None:  # the part of the item that did not reach the file
                self.not_recorded += _messages(item) - (self.recorded - before)
            self._fail(exc)

    def _write(self, item: tuple) -> None:
        if self.failure is not None or self.stopped is not None:
            self.not_recorded += _messages(item)
            return
        kind = item[0]
        rec = self.recorder
        if kind == "raw":
            rec.write(item[1], item[2], item[3])
            self.recorded += 1
        elif kind == "static":
            self._imu.angular_velocity_covariance = list(item[1])
            self._imu.header.frame_id = self._vec.header.frame_id = item[2]
            if item[3] is not None:
                self._imu.linear_acceleration_covariance = list(item[3])
        elif kind == "flush":
            rec.flush()
        else:
            self._write_samples(*item[1:])

    def _write_samples(self, stamps, rates, internals, istamps, accel=None) -> None:
        rec, msg, v = self.recorder, self._imu, self._vec
        st, av, la = msg.header.stamp, msg.angular_velocity, msg.linear_acceleration
        meas = accel[0] if accel is not None else (None,) * len(stamps)
        for s, r, a in zip(stamps, rates, meas, strict=True):
            st.sec, st.nanosec = divmod(s, _NS)
            av.x, av.y, av.z = r
            if a is not None:
                la.x, la.y, la.z = a
            rec.write(self._imu_topic, serialize_message(msg), s)
            self.recorded += 1
        if isinstance(internals, np.ndarray):  # the node's (4, n, 3) array: rows here, off the pacer
            internals = internals.tolist()
        series = list(zip(self._internal_topics, internals, strict=True)) if internals is not None else []
        if accel is not None and self._accel_topic is not None:
            series.append((self._accel_topic, accel[1]))
        vs, vec = v.header.stamp, v.vector
        for topic, rows in series:
            for s, r in zip(istamps, rows, strict=True):
                vs.sec, vs.nanosec = divmod(s, _NS)
                vec.x, vec.y, vec.z = r
                rec.write(topic, serialize_message(v), s)
                self.recorded += 1

    def _maybe_next_piece(self, item: tuple) -> None:
        """Close the piece and open the next before ``item`` if the piece is long or big enough: at the
        limits for a tick's samples, at twice them for any other item (module docstring, *Pieces*)."""
        t = _log_time(item)
        if t is None:
            return
        if self._piece_t0 is None:
            self._piece_t0 = t
            return
        over = 1 if item[0] == "samples" else 2
        long_enough = self._max_duration_ns and t - self._piece_t0 >= over * self._max_duration_ns
        big_enough = self._max_bytes and self.recorder.bytes_written >= over * self._max_bytes
        if not (long_enough or big_enough) or self.failure is not None or self.stopped is not None:
            return
        self.recorder.close()  # the summary of this piece; an error here is a write failure
        self.piece += 1
        self.recorder = self._next_piece(self.piece)
        self.path = self.recorder.path
        self._piece_t0 = t  # the /imu template (covariance, frame) carries over

    def close_reserve_bytes(self, step_bytes: int) -> int:
        """The least free space the recording keeps (B), whatever ``record_min_free_mb`` says: what
        closing the file writes (:attr:`RunRecorder.close_bytes_bound`: the buffered chunk, its
        indexes, the summary) plus twice ``step_bytes``, what reaches the disk in one check interval
        (a chunk is written whole, so the interval may end with the next chunk buffered). On a disk of
        a few hundred kB, 5 % of it is less than one chunk: below this floor the next check could come
        too late for a whole file."""
        return max(self.min_free_bytes, self.recorder.close_bytes_bound + 2 * step_bytes)

    def _interval_bytes(self, now: float) -> int:
        """Bytes written per check interval (at least the writer's 0.5 s flush period), from the file's
        growth over the last :data:`RATE_WINDOW_S` (chunks arrive whole: a single interval reads 0 or
        a chunk)."""
        marks, written = self._marks, self.recorder.bytes_written
        if marks and written < marks[-1][1]:
            marks.clear()  # a new piece
        marks.append((now, written))
        while len(marks) > 2 and now - marks[1][0] >= self.RATE_WINDOW_S:
            marks.popleft()
        span = now - marks[0][0]
        rate = (written - marks[0][1]) / span if span > 0 else 0.0
        return int(rate * max(self.FREE_CHECK_S, 0.5))

    def _free_bytes(self) -> int | None:
        try:
            st = os.statvfs(os.path.dirname(os.path.abspath(self.path)))
        except OSError:
            return None  # the write itself will tell
        return st.f_bavail * st.f_frsize

    def _check_free_space(self) -> None:
        now = time.monotonic()
        if now - self._free_checked < self.FREE_CHECK_S:
            return
        self._free_checked = now
        step = self._interval_bytes(now)
        free = self._free_bytes()
        if free is None or free >= self.close_reserve_bytes(step):
            return
        if free >= self.recorder.close_bytes_bound:  # room for the buffered chunk: write it, look again
            self.recorder.flush()  # (the floor then holds only the summary and the next interval)
            free = self._free_bytes()
            if free is None or free >= self.close_reserve_bytes(step):
                return
        floor = self.close_reserve_bytes(step)
        self.stopped = (f"free space {free / 1e6:.3g} MB below the recording's floor "
                        f"({floor / 1e6:.3g} MB: record_min_free_mb or what closing the file needs): "
                        "recording stopped, file finalised")
        while self._q:
            self.not_recorded += _messages(self._q.popleft())
        try:
            self.recorder.close()
        except Exception as exc:  # noqa: BLE001 - the summary did not fit after all: a failure
            self._fail(exc)
            return
        if self._logger is not None:
            self._logger.warn(f"{self.stopped}; /imu goes on ({self.path})")

    def _fail(self, exc: BaseException) -> None:
        reason = f"{type(exc).__name__}: {getattr(exc, 'strerror', None) or exc}"
        if isinstance(exc, OSError) and exc.errno is not None:
            reason = f"{exc.strerror} (errno {exc.errno})"
        self.failure = reason
        while self._q:
            self.not_recorded += _messages(self._q.popleft())
        try:
            self.recorder.close()
        except Exception:  # noqa: BLE001 - closing a failed file may fail again; what was written stays
            pass
        if self._logger is not None:
            self._logger.error(f"recording stopped: {reason}; /imu goes on ({self.path})")

    def flush(self) -> None:
        """Ask the writer to close the current chunk (e.g. after each diagnostics)."""
        self.submit(("flush",), 0)

    def close(self, timeout_s: float = 10.0) -> None:
        """Drain the queue, write the summary and close the file (idempotent; errors are recorded, not raised)."""
        if self.finished:
            return
        self._stop.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout=timeout_s)
        self._drain()
        if self.failure is None and self.stopped is None:
            try:
                self.recorder.close()
            except Exception as exc:  # noqa: BLE001
                self._fail(exc)
        self.finished = True


def _log_time(item: tuple) -> int | None:
    """The log time (ns) an item starts at, or None (no message)."""
    if item[0] == "samples":
        return item[1][0] if len(item[1]) else None
    if item[0] == "raw":
        return item[3]
    return None


def _messages(item: tuple) -> int:
    if item[0] == "samples":
        return len(item[1]) * (1 + (4 if item[3] is not None else 0) + (1 if item[5] is not None else 0))
    return 1 if item[0] == "raw" else 0
