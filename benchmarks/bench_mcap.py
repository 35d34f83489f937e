"""Hand-written MCAP parts of gyro_sim.mcap against the mcap / mcap_ros2 library paths doing the same job.

Run: ``python benchmarks/bench_mcap.py [--seconds 60] [--repeats 3]`` (no environment override:
the CLI sets none either).

Workload: a ``gyro-sim simulate`` run at 400 Hz, 3 axes: per output sample one ``/imu``
(``sensor_msgs/msg/Imu``) and five ``geometry_msgs/msg/Vector3Stamped`` (command, true rate,
rate_i, quadrature, drive amplitude), in 1 s blocks. Each row times the hand-written part and the
library path on the same input (best of ``--repeats``, wall clock, one thread) and prints
``library / hand``: a part is kept when that ratio is >= 2 where it matters (simulate's write
throughput, the analysis decode); otherwise the library replaces it.

Library paths
-------------
* writing: ``mcap.writer.Writer`` (``chunk_size`` 1 MiB; for the node's per-message path an
  explicit ``Writer.flush()`` whenever the open chunk spans 0.5 s of log time, the recorder's
  ``flush_period_s``);
* CDR: ``mcap_ros2._dynamic.serialize_dynamic`` / ``mcap_ros2.decoder.DecoderFactory``;
* framing: ``mcap.stream_reader.StreamReader`` (which splits chunks with ``breakup_chunk``),
  CRCs validated as the hand-written reader does;
* summary: ``mcap.reader.SeekingReader.get_summary``.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from _common import best_of  # noqa: E402  (benchmarks/ is the script directory)
from mcap.reader import SeekingReader  # noqa: E402
from mcap.records import Message, Metadata  # noqa: E402
from mcap.stream_reader import StreamReader  # noqa: E402
from mcap.writer import CompressionType, Writer  # noqa: E402
from mcap_ros2._dynamic import serialize_dynamic  # noqa: E402
from mcap_ros2.decoder import DecoderFactory  # noqa: E402

from gyro_sim import mcap as rec  # noqa: E402
from gyro_sim.mcap import cdr  # noqa: E402
from gyro_sim.mcap.arrays import _ArrayBuilder  # noqa: E402
from gyro_sim.mcap.reader import ReadReport, _Scanner  # noqa: E402

NS = 1_000_000_000
RATE_HZ = 400
V3_TOPICS = (rec.TOPIC_ANGULAR_RATE_CMD, rec.TOPIC_TRUE_RATE, rec.TOPIC_RATE_I, rec.TOPIC_QUADRATURE,
             rec.TOPIC_DRIVE_AMPLITUDE)


class Run:
    """The simulate workload, as arrays and as the per-message inputs the library needs."""

    def __init__(self, seconds: float):
        n = int(seconds * RATE_HZ)
        rng = np.random.default_rng(1)
        self.n = n
        self.stamps = NS + np.arange(1, n + 1, dtype=np.int64) * (NS // RATE_HZ)
        self.imu = rng.normal(scale=0.3, size=(n, 3))
        self.cov = np.diag([1e-6, 2e-6, 3e-6]).ravel()
        self.v3 = {t: rng.normal(size=(n, 3)) for t in V3_TOPICS}
        self.blocks = [(a, min(n, a + RATE_HZ)) for a in range(0, n, RATE_HZ)]
        _, sec, nsec = cdr.split_stamps(self.stamps)
        self.sec, self.nsec = sec, nsec
        self.imu_rows = cdr.imu_payloads(sec, nsec, self.imu, np.tile(self.cov, (n, 1)))
        self.v3_rows = {t: cdr.vector3_stamped_payloads(sec, nsec, v) for t, v in self.v3.items()}
        # per-message (topic, msgtype, log time, bytes) in file order, block by block
        self.messages = []
        for a, b in self.blocks:
            for t in V3_TOPICS[:2]:
                self.messages += [(t, rec.VECTOR3_STAMPED_TYPE, int(self.stamps[k]),
                                   self.v3_rows[t][k].tobytes()) for k in range(a, b)]
            self.messages += [(rec.TOPIC_IMU, rec.IMU_TYPE, int(self.stamps[k]), self.imu_rows[k].tobytes())
                              for k in range(a, b)]
            for t in V3_TOPICS[2:]:
                self.messages += [(t, rec.VECTOR3_STAMPED_TYPE, int(self.stamps[k]),
                                   self.v3_rows[t][k].tobytes()) for k in range(a, b)]

    # ---- writing -------------------------------------------------------------------------------
    def hand_write_batch(self, path, encoded: bool) -> None:
        """The recorder's batch path (simulate): pre-encoded payload arrays, or encoding included."""
        with rec.McapRecorder(path, flush_period_s=None) as r:
            for a, b in self.blocks:
                s = self.stamps[a:b]
                for t in V3_TOPICS[:2]:
                    self._v3(r, t, s, a, b, encoded)
                if encoded:
                    r._write_batch(rec.TOPIC_IMU, rec.IMU_TYPE, self.imu_rows[a:b], s)
                else:
                    r.write_imu_batch(s, self.imu[a:b], self.cov)
                for t in V3_TOPICS[2:]:
                    self._v3(r, t, s, a, b, encoded)

    def _v3(self, r, topic, s, a, b, encoded):
        if encoded:
            r._write_batch(topic, rec.VECTOR3_STAMPED_TYPE, self.v3_rows[topic][a:b], s)
        else:
            r.write_vector3_stamped_batch(topic, s, self.v3[topic][a:b])

    @staticmethod
    def _lib_writer(f):
        w = Writer(f, chunk_size=1 << 20, compression=CompressionType.ZSTD)
        w.start("ros2", rec.LIBRARY)
        w.add_metadata(rec.METADATA_NAME, rec.flatten_metadata({rec.VERSION_KEY: "bench"}))
        return w

    def lib_write(self, path, messages, flush_period_ns=None) -> None:
        """mcap's Writer on per-message bytes (+ explicit flush() at the log-time period)."""
        with open(path, "wb") as f:
            w = self._lib_writer(f)
            sids, cids, seq = {}, {}, {}
            t_open = None
            for topic, msgtype, log, data in messages:
                cid = cids.get(topic)
                if cid is None:
                    if msgtype not in sids:
                        sids[msgtype] = w.register_schema(msgtype, "ros2msg",
                                                          rec.MESSAGE_DEFINITIONS[msgtype].encode())
                    cid = cids[topic] = w.register_channel(topic, "cdr", sids[msgtype], {
                        "offered_qos_profiles": rec.offered_qos_profiles_yaml([rec.TOPIC_QOS[topic]])})
                    seq[cid] = 0
                w.add_message(cid, log, data, log, seq[cid])
                seq[cid] += 1
                if flush_period_ns is not None:
                    if t_open is None:
                        t_open = log
                    elif log - t_open >= flush_period_ns:
                        w.flush()
                        t_open = None
            w.finish()

    def hand_frame_messages(self, path, flush_period_ns=None) -> None:
        """The chunk writer alone, one message at a time (what lib_write does with mcap's Writer)."""
        from gyro_sim.mcap.chunked import ChunkedWriter

        with open(path, "wb") as f:
            w = ChunkedWriter(f, "zstd", library=rec.LIBRARY)
            w.add_metadata(rec.METADATA_NAME, rec.flatten_metadata({rec.VERSION_KEY: "bench"}))
            sids, cids, seq = {}, {}, {}
            t_open = None
            for topic, msgtype, log, data in self.messages:
                cid = cids.get(topic)
                if cid is None:
                    if msgtype not in sids:
                        sids[msgtype] = w.register_schema(msgtype, "ros2msg",
                                                          rec.MESSAGE_DEFINITIONS[msgtype].encode())
                    cid = cids[topic] = w.register_channel(topic, "cdr", sids[msgtype], {
                        "offered_qos_profiles": rec.offered_qos_profiles_yaml([rec.TOPIC_QOS[topic]])})
                    seq[cid] = 0
                w.add_message(cid, log, data, log, seq[cid])
                seq[cid] += 1
                if w.chunk_bytes > 1 << 20:
                    w.flush()
                    t_open = None
                elif flush_period_ns is not None:
                    if t_open is None:
                        t_open = log
                    elif log - t_open >= flush_period_ns:
                        w.flush()
                        t_open = None
            w.finish()

    def hand_write_serialized(self, path) -> None:
        """The node's path: one pre-serialised message at a time, 0.5 s chunks."""
        with rec.McapRecorder(path, flush_period_s=0.5) as r:
            for topic, msgtype, log, data in self.messages:
                r.write_serialized(topic, msgtype, data, log)

    # ---- CDR encoding --------------------------------------------------------------------------
    def hand_encode(self) -> int:
        n = 0
        for a, b in self.blocks:
            _, sec, nsec = cdr.split_stamps(self.stamps[a:b])
            n += len(cdr.imu_payloads(sec, nsec, cdr.finite_rows(self.imu[a:b], b - a, 3, "av"),
                                      cdr.finite_rows(self.cov, b - a, 9, "cov")))
            for t in V3_TOPICS:
                n += len(cdr.vector3_stamped_payloads(sec, nsec, cdr.finite_rows(self.v3[t][a:b], b - a, 3, "x")))
        return n

    def lib_encode(self) -> int:
        enc_imu = serialize_dynamic(rec.IMU_TYPE, rec.MESSAGE_DEFINITIONS[rec.IMU_TYPE])[rec.IMU_TYPE]
        v3t = rec.VECTOR3_STAMPED_TYPE
        enc_v3 = serialize_dynamic(v3t, rec.MESSAGE_DEFINITIONS[v3t])[v3t]
        cov = self.cov.tolist()
        n = 0
        sec, nsec = self.sec.tolist(), self.nsec.tolist()
        imu = self.imu.tolist()
        v3 = {t: v.tolist() for t, v in self.v3.items()}
        for k in range(self.n):
            hdr = {"stamp": {"sec": sec[k], "nanosec": nsec[k]}, "frame_id": "imu_link"}
            x, y, z = imu[k]
            enc_imu({"header": hdr, "orientation": {"w": 1.0}, "orientation_covariance": [-1.0] + [0.0] * 8,
                     "angular_velocity": {"x": x, "y": y, "z": z}, "angular_velocity_covariance": cov,
                     "linear_acceleration_covariance": [-1.0] + [0.0] * 8})
            for t in V3_TOPICS:
                x, y, z = v3[t][k]
                enc_v3({"header": hdr, "vector": {"x": x, "y": y, "z": z}})
            n += 6
        return n


# ---- reading ---------------------------------------------------------------------------------------
def hand_framing(path) -> int:
    return sum(len(b.offs) for b in _Scanner(path, ReadReport()).blocks())


def lib_framing(path) -> int:
    with open(path, "rb") as f:
        return sum(isinstance(r, Message) for r in StreamReader(f, validate_crcs=True).records)


def hand_decode_only(blocks, imu_cid) -> int:
    builder = _ArrayBuilder(rec.IMU_TYPE, "bench")
    for b in blocks:
        builder.add(b, np.flatnonzero(b.cids == imu_cid), None)
    return len(builder.finish(None)["t_ns"])


def lib_decode_only(payloads) -> int:
    dec = _lib_imu_decoder()
    n = len(payloads)
    t = np.empty(n, np.int64)
    av, cov = np.empty((n, 3)), np.empty((n, 9))
    for i, data in enumerate(payloads):
        m = dec(data)
        t[i] = m.header.stamp.sec * NS + m.header.stamp.nanosec
        w = m.angular_velocity
        av[i] = (w.x, w.y, w.z)
        cov[i] = m.angular_velocity_covariance
    return n


def _lib_imu_decoder():
    from mcap.records import Schema

    schema = Schema(id=1, name=rec.IMU_TYPE, encoding="ros2msg",
                    data=rec.MESSAGE_DEFINITIONS[rec.IMU_TYPE].encode())
    return DecoderFactory().decoder_for("cdr", schema)


def lib_read_imu(path) -> int:
    """StreamReader + mcap_ros2's decoder + numpy arrays: the library's read_imu_arrays."""
    dec = _lib_imu_decoder()
    t, av, cov = [], [], []
    imu_cids = set()
    with open(path, "rb") as f:
        for r in StreamReader(f, validate_crcs=True).records:
            if getattr(r, "topic", None) == rec.TOPIC_IMU:
                imu_cids.add(r.id)
            elif isinstance(r, Message) and r.channel_id in imu_cids:
                m = dec(r.data)
                t.append(m.header.stamp.sec * NS + m.header.stamp.nanosec)
                w = m.angular_velocity
                av.append((w.x, w.y, w.z))
                cov.append(m.angular_velocity_covariance)
    return len(np.array(t)) + 0 * len(np.array(av)) + 0 * len(np.array(cov))


def lib_topics(path) -> dict:
    with open(path, "rb") as f:
        s = SeekingReader(f).get_summary()
    return {c.topic: s.schemas[c.schema_id].name for c in s.channels.values()}


def lib_metadata(path) -> dict:
    with open(path, "rb") as f:
        for r in StreamReader(f).records:
            if isinstance(r, Metadata) and r.name == rec.METADATA_NAME:
                return rec.unflatten_metadata(r.metadata)
    raise LookupError


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="simulated seconds at 400 Hz (default 60)")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    run = Run(args.seconds)
    n_msgs = len(run.messages)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        p_hand, p_lib = d / "hand.mcap", d / "lib.mcap"

        def row(name, where, n, hand, lib):
            th, tl = best_of(hand, args.repeats), best_of(lib, args.repeats)
            rows.append((name, where, n, th, tl))

        row("write framing, batch (chunked.ChunkedWriter.add_messages)", "simulate", n_msgs,
            lambda: run.hand_write_batch(p_hand, encoded=True), lambda: run.lib_write(p_lib, run.messages))
        row("write framing, per message (ChunkedWriter.add_message)", "node", n_msgs,
            lambda: run.hand_frame_messages(p_hand, flush_period_ns=NS // 2),
            lambda: run.lib_write(p_lib, run.messages, flush_period_ns=NS // 2))
        row("node recording, end to end (McapRecorder.write_serialized)", "node", n_msgs,
            lambda: run.hand_write_serialized(p_hand),
            lambda: run.lib_write(p_lib, run.messages, flush_period_ns=NS // 2))
        row("CDR encode Imu + Vector3Stamped (cdr.*_payloads)", "simulate", n_msgs,
            run.hand_encode, run.lib_encode)
        lib_enc_write = {"t": None}

        def lib_end_to_end():
            t0 = time.perf_counter()
            run.lib_encode()
            run.lib_write(p_lib, run.messages)
            lib_enc_write["t"] = time.perf_counter() - t0

        row("simulate write, end to end (encode + frame + zstd)", "simulate", n_msgs,
            lambda: run.hand_write_batch(p_hand, encoded=False), lib_end_to_end)
        run.hand_write_batch(p_hand, encoded=False)  # the file the readers read
        assert hand_framing(p_hand) == lib_framing(p_hand) == n_msgs
        row("read framing, all messages (reader._Scanner)", "analysis", n_msgs,
            lambda: hand_framing(p_hand), lambda: lib_framing(p_hand))
        scanner = _Scanner(p_hand, ReadReport())
        blocks = list(scanner.blocks())
        imu_cid = next(c for c, ch in scanner.channels.items() if ch.topic == rec.TOPIC_IMU)
        payloads = [m[3] for m in run.messages if m[0] == rec.TOPIC_IMU]
        row("decode /imu payloads to arrays (arrays._ArrayBuilder)", "analysis", run.n,
            lambda: hand_decode_only(blocks, imu_cid), lambda: lib_decode_only(payloads))
        assert len(rec.read_imu_arrays(p_hand)["t_ns"]) == lib_read_imu(p_hand) == run.n
        row("read_imu_arrays, end to end", "analysis", run.n,
            lambda: rec.read_imu_arrays(p_hand), lambda: lib_read_imu(p_hand))
        assert rec.list_topics(p_hand) == lib_topics(p_hand)
        row("list_topics, complete file (reader summary probe)", "-", 7,
            lambda: rec.list_topics(p_hand), lambda: lib_topics(p_hand))
        assert rec.read_metadata(p_hand) == lib_metadata(p_hand)
        row("read_metadata (replaced: StreamReader on both sides)", "-", 1,
            lambda: rec.read_metadata(p_hand), lambda: lib_metadata(p_hand))
        size = p_hand.stat().st_size

    print(f"gyro_sim.mcap vs mcap/mcap_ros2: {args.seconds:g} s at {RATE_HZ} Hz, {n_msgs} messages "
          f"({size / 1e6:.1f} MB zstd), best of {args.repeats}, OPENBLAS_NUM_THREADS="
          f"{os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}")
    print(f"| {'part':<58} | {'matters for':<11} | {'hand (ms)':>9} | {'library (ms)':>12} | "
          f"{'hand Mmsg/s':>11} | {'lib/hand':>8} |")
    print(f"|{'-' * 60}|{'-' * 13}|{'-' * 11}|{'-' * 14}|{'-' * 13}|{'-' * 10}|")
    for name, where, n, th, tl in rows:
        print(f"| {name:<58} | {where:<11} | {th * 1e3:9.1f} | {tl * 1e3:12.1f} | {n / th / 1e6:11.2f} | "
              f"{tl / th:7.1f}x |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
