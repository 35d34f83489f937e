"""Memory of a long recording (issue 8 part 4): the recorder keeps no more than the summary needs.

A node records for days; what it must keep in memory until :meth:`McapRecorder.close` is the
MCAP summary, whose only part that grows with time is one ChunkIndex record per chunk (the
message indexes go to the file after each chunk). The node closes a chunk every
``flush_period_s`` (0.5 s, plus one per /diagnostics flush), 2-3 a second. The recorder used to
keep each ChunkIndex as an mcap ``ChunkIndex`` object with a dict of offsets, ~920 bytes of
Python memory for a ~150-byte record, ~2.5 kB/s, ~9 MB/h.

No ROS here: the node's recording path (``ros_node.recorder.RunRecorder.write`` with rclpy's
serialized bytes) driven with the node's topics, message sizes and 400 Hz log times, and chunks
closed by the recorder's own log-time trigger.
"""
from __future__ import annotations

import gc
import tracemalloc

from mcap.data_stream import RecordBuilder
from mcap.reader import make_reader

from ros_node import recorder as R

_NS = 1_000_000_000
RATE_HZ = 400
# the node's CDR sizes (rclpy serialize_message, frame "imu_link"): encapsulation 4, header
# 8 + 4 + 9 padded to 24; Imu + 4 * 8 + 9 * 8 + (3 * 8 + 9 * 8) * 2 = 324, Vector3Stamped + 24 = 52
IMU_CDR = bytes(324)
V3_CDR = bytes(52)


def _stand_in(module: str, name: str):
    """An object RunRecorder.add_channel takes for the rclpy message class (only its name is used)."""
    return type(name, (), {"__module__": module})


def _chunk_index_bytes(index) -> int:
    rb = RecordBuilder()
    index.write(rb)
    return rb.count


def test_retained_memory_per_chunk_is_what_the_summary_needs(tmp_path):
    # log-time trigger at 1/50 of the node's 0.5 s: the same chunks (every channel in each, so
    # index records of the node's size), 25x as many per message written, so ~3000 chunks in ~2 s
    flush_period_s = 0.02
    rec = R.RunRecorder(tmp_path / "soak.mcap", run={"test": "soak"}, flush_period_s=flush_period_s)
    imu_cls = _stand_in("sensor_msgs.msg", "Imu")
    v3_cls = _stand_in("geometry_msgs.msg", "Vector3Stamped")
    rec.add_channel("/angular_rate_cmd", v3_cls)
    rec.add_channel(R.IMU_TOPIC, imu_cls)
    internals = (R.TRUE_RATE_TOPIC, R.IN_PHASE_TOPIC, R.QUADRATURE_TOPIC, R.DRIVE_AMPLITUDE_TOPIC)
    for topic in internals:
        rec.add_channel(topic, v3_cls, reliable=True)
    period = _NS // RATE_HZ
    t0 = 1_700_000_000 * _NS

    def run(k0: int, k1: int) -> int:
        """The node's writes for samples k0..k1-1: /imu and 4 internals each, a command every 4th."""
        n = 0
        for k in range(k0, k1):
            t = t0 + k * period
            if k % 4 == 0:  # commands at 100 Hz
                rec.write("/angular_rate_cmd", V3_CDR, t - 1000)
                n += 1
            rec.write(R.IMU_TOPIC, IMU_CDR, t)
            for topic in internals:
                rec.write(topic, V3_CDR, t)
            n += 5
        return n

    warm, total = 2_000, 26_000  # samples; 8 per chunk
    tracemalloc.start()
    try:
        run(0, warm)
        rec.flush()  # measure at chunk boundaries: no open chunk, no pending message index
        gc.collect()
        before = tracemalloc.get_traced_memory()[0]
        n_msgs = run(warm, total)
        rec.flush()
        gc.collect()
        retained = tracemalloc.get_traced_memory()[0] - before
    finally:
        tracemalloc.stop()
    rec.close()

    with open(rec.path, "rb") as f:
        indexes = make_reader(f).get_summary().chunk_indexes
    measured = [ix for ix in indexes if ix.message_start_time >= t0 + warm * period - 1000]
    n_chunks = len(measured)
    need = sum(_chunk_index_bytes(ix) for ix in measured)  # what the summary gained meanwhile
    assert n_chunks > 2500, n_chunks
    assert 120 < need / n_chunks < 200, need / n_chunks  # 6 channels per chunk: ~140 B
    # Bound: the summary's own bytes, +12.5% (CPython's bytearray over-allocation, which may
    # also just have re-allocated the whole buffer: +12.5% of the warm-up part, covered by the
    # same factor since warm-up is < 1/10 of the total) + 16 kB for allocator noise (interned
    # ints, free lists). The old ChunkIndex objects retained ~6.5x `need`.
    bound = 1.25 * need + 16_384
    assert retained <= bound, (
        f"recorder retained {retained} B over {n_chunks} chunks ({n_msgs} messages): "
        f"{retained / n_chunks:.0f} B/chunk, {retained / n_msgs:.1f} B/message; the summary "
        f"needs {need / n_chunks:.0f} B/chunk, {need / n_msgs:.1f} B/message")
