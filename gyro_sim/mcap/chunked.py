"""The chunked MCAP record writer under :class:`gyro_sim.mcap.writer.McapRecorder`.

Writes the same bytes as ``mcap.writer.Writer`` with its defaults (tested
byte for byte, all three compressions): magic, Header, Metadata records
(indexed), chunks of Schema/Channel/Message records each followed by its
MessageIndex records, then DataEnd, the summary (schemas, channels,
statistics, chunk indexes, metadata indexes, summary offsets, CRC) and the
footer. Records other than Message and MessageIndex are serialised with
mcap's own record classes.

Why hand-written
----------------
A message is one ``struct.pack`` and a ``bytearray`` append, and
:meth:`ChunkedWriter.add_messages` lays out n fixed-size Message
records as one numpy structured array (one copy), where mcap's
``Writer.add_message`` builds a ``Message`` object and ``MessageIndex``
entries per message. ``benchmarks/bench_mcap.py`` measures both on the
simulate and node workloads. ChunkIndex records of closed chunks are kept
serialised (~150 B each, the bytes the summary needs) rather than as mcap
objects (~6x that in Python memory): a node records for days.
"""
from __future__ import annotations

import struct
import threading
import zlib
from typing import IO, Any, Sequence

import numpy as np
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

try:  # optional chunk codecs (both are dependencies of mcap)
    import zstandard as _zstd
except ImportError:  # pragma: no cover
    _zstd = None
try:
    import lz4.frame as _lz4
except ImportError:  # pragma: no cover
    _lz4 = None

__all__ = ["ChunkedWriter", "COMPRESSIONS", "MAGIC"]

_LOCAL = threading.local()


def _zstd_compressor():
    """This thread's ``zstandard.ZstdCompressor`` (level 3, as ``zstandard.compress``: the same bytes).

    ``zstandard.compress`` builds a compressor, and with it a compression context, for every call
    (its own docstring advises against that in a loop); a live node's writer compresses 2-3 chunks a
    second for days. One compressor per thread (a compressor is not thread-safe) allocates its
    context once."""
    zc = getattr(_LOCAL, "zstd", None)
    if zc is None:
        zc = _LOCAL.zstd = _zstd.ZstdCompressor(level=3)
    return zc


#: chunk compressions
COMPRESSIONS = ("zstd", "lz4", "none")
#: MCAP magic (start and end of a file)
MAGIC = b"\x89MCAP0\r\n"
_MSG_HDR = struct.Struct("<BQHIQQ").pack  # opcode, length, channel, sequence, log, publish
_MSG_INDEX_HDR = struct.Struct("<BQHI").pack


class ChunkedWriter:
    """MCAP writer with a fast message path; output byte-identical to mcap's ``Writer``.

    Same layout as ``mcap.writer.Writer`` with its defaults (chunked, all
    indexes, repeated schemas and channels, statistics, summary offsets,
    CRCs of chunks and summary, no data-section CRC): a test writes the same
    sequence through both and compares the bytes. mcap's ``add_message``
    costs ~8 us (a Message object, six BytesIO writes, a MessageIndex tuple)
    which alone would cap a recorder near 50k msg/s; here a message is one
    ``struct.pack`` and a ``bytearray`` append. Schemas, channels, chunks and
    the summary are serialised with mcap's own record classes.
    """

    def __init__(self, stream: IO[bytes], compression: str, library: str, profile: str = "ros2"):
        if compression == "zstd" and _zstd is None:  # pragma: no cover
            raise ValueError("compression='zstd' needs the zstandard package")
        if compression == "lz4" and _lz4 is None:  # pragma: no cover
            raise ValueError("compression='lz4' needs the lz4 package")
        self._stream = stream
        self._compression = compression
        self._rb = RecordBuilder()
        self._chunk = bytearray()
        self._chunk_n = 0
        self._chunk_t0 = 0
        self._chunk_t1 = 0
        self._mi: dict[int, list[int]] = {}
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        # ChunkIndex records of the closed chunks, already serialised (the bytes the summary
        # will hold): a long recording keeps one per chunk (2-3 per second for a live node),
        # and a ChunkIndex object with its offsets dict costs ~6x its ~150 serialised bytes
        self._chunk_index_records = bytearray()
        self._metadata_indexes: list[MetadataIndex] = []
        self._counts: dict[int, int] = {}
        self.message_count = 0
        self._t0 = 0
        self._t1 = 0
        self.chunk_count = 0
        self._ratio_bound = 1.01  # of the open chunk's compressed size to its size (finish_bytes_bound)
        self._ratio_max = 0.0
        stream.write(MAGIC)
        Header(profile, library).write(self._rb)
        self._flush_rb()

    def _flush_rb(self) -> None:
        self._stream.write(self._rb.end())

    def _into_chunk(self, record: Any) -> None:
        rb = RecordBuilder()
        record.write(rb)
        self._chunk += rb.end()

    @property
    def chunk_bytes(self) -> int:
        """Bytes of records in the open chunk."""
        return len(self._chunk)

    @property
    def finish_bytes_bound(self) -> int:
        """An upper bound of the bytes :meth:`finish` will write (B): the open chunk compressed with
        its record headers (its size times 1.25 x the worst compression ratio of the chunks closed so
        far, capped at 1.01: compression expands incompressible data by < 1 %, zstd's frame bound; the
        same data stream does not turn incompressible from one chunk to the next, and if it did the
        bound would be short by that chunk only), its MessageIndex records (8 B per entry + 15 B
        per channel), DataEnd, the summary (schemas and channels as registered, the statistics,
        the ChunkIndex records kept, the metadata indexes, the summary offsets), the footer and
        the magic."""
        if not self._ratio_max and len(self._chunk) > 4096 and self._compression != "none":
            self._note_ratio(len(self._compress(bytes(self._chunk))[0]), len(self._chunk))  # no chunk closed yet
        entries = sum(len(v) for v in self._mi.values())
        chunk = int(len(self._chunk) * self._ratio_bound) + 512 + 8 * entries + 15 * len(self._mi)
        schemas = sum(64 + len(x.name) + len(x.encoding) + len(x.data) for x in self._schemas.values())
        channels = sum(64 + len(c.topic) + len(c.message_encoding)
                       + sum(8 + len(k) + len(v) for k, v in c.metadata.items()) for c in self._channels.values())
        stats = 64 + 10 * len(self._channels)
        meta = sum(64 + len(m.name) for m in self._metadata_indexes)
        return chunk + 13 + schemas + channels + stats + len(self._chunk_index_records) + meta + 7 * 26 + 29 + 8

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._flush_rb()
        offset = self._stream.tell()
        Metadata(name=name, metadata=data).write(self._rb)
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=self._rb.count,
                                                    name=name))
        self._flush_rb()

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        sid = len(self._schemas) + 1
        schema = Schema(id=sid, data=data, encoding=encoding, name=name)
        self._schemas[sid] = schema
        self._into_chunk(schema)
        return sid

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: dict[str, str]) -> int:
        cid = len(self._channels) + 1
        channel = Channel(id=cid, topic=topic, message_encoding=message_encoding,
                          schema_id=schema_id, metadata=metadata)
        self._channels[cid] = channel
        self._into_chunk(channel)
        return cid

    def add_message(self, cid: int, log_time: int, data: bytes, publish_time: int,
                    sequence: int) -> None:
        chunk = self._chunk
        offset = len(chunk)
        chunk += _MSG_HDR(5, 22 + len(data), cid, sequence, log_time, publish_time)
        chunk += data
        index = self._mi.get(cid)
        if index is None:
            index = self._mi[cid] = []
        index.append(log_time)
        index.append(offset)
        if self._chunk_n:
            if log_time < self._chunk_t0:
                self._chunk_t0 = log_time
            if log_time > self._chunk_t1:
                self._chunk_t1 = log_time
        else:
            self._chunk_t0 = log_time
            self._chunk_t1 = max(log_time, 0)
        self._chunk_n += 1
        if self.message_count:
            if log_time < self._t0:
                self._t0 = log_time
            if log_time > self._t1:
                self._t1 = log_time
        else:
            self._t0 = log_time
            self._t1 = max(self._t1, log_time)
        self.message_count += 1
        self._counts[cid] = self._counts.get(cid, 0) + 1

    def add_messages(self, cid: int, log_times: np.ndarray, payload: np.ndarray, seq0: int) -> None:
        """Append ``n`` fixed-size messages at once: the same bytes as ``n`` :meth:`add_message` calls.

        ``log_times (n,)`` uint64 (also the publish times), ``payload (n,)`` a structured array of
        the CDR bytes, ``seq0`` the first sequence number (then +1 mod 2^32). The Message records
        are laid out as one structured array and appended in one copy.
        """
        n = len(log_times)
        if n == 0:
            return
        size = payload.dtype.itemsize
        rec = np.dtype({"names": ["op", "len", "cid", "seq", "log", "pub", "data"],
                        "formats": ["u1", "<u8", "<u2", "<u4", "<u8", "<u8", f"V{size}"],
                        "offsets": [0, 1, 9, 11, 15, 23, 31], "itemsize": 31 + size})
        block = np.empty(n, dtype=rec)
        block["op"] = 5
        block["len"] = 22 + size
        block["cid"] = cid
        block["seq"] = (seq0 + np.arange(n, dtype=np.uint64)) & 0xFFFFFFFF
        block["log"] = log_times
        block["pub"] = log_times
        block["data"] = payload.view(f"V{size}")
        chunk = self._chunk
        offsets = len(chunk) + (31 + size) * np.arange(n, dtype=np.uint64)
        chunk += block.tobytes()
        index = self._mi.get(cid)
        if index is None:
            index = self._mi[cid] = []
        index.extend(np.column_stack([log_times.astype(np.uint64), offsets]).ravel().tolist())
        lo, hi = int(log_times.min()), int(log_times.max())
        if self._chunk_n:
            self._chunk_t0 = min(self._chunk_t0, lo)
            self._chunk_t1 = max(self._chunk_t1, hi)
        else:
            self._chunk_t0, self._chunk_t1 = lo, max(hi, 0)
        self._chunk_n += n
        if self.message_count:
            self._t0 = min(self._t0, lo)
            self._t1 = max(self._t1, hi)
        else:
            self._t0, self._t1 = lo, max(self._t1, hi)
        self.message_count += n
        self._counts[cid] = self._counts.get(cid, 0) + n

    def _compress(self, data: bytes) -> tuple[bytes, str]:
        if self._compression == "zstd":
            return _zstd_compressor().compress(data), "zstd"
        if self._compression == "lz4":
            return _lz4.compress(data), "lz4"
        return data, ""

    def _note_ratio(self, compressed: int, size: int) -> None:
        self._ratio_max = max(self._ratio_max, compressed / max(size, 1))
        self._ratio_bound = min(1.01, 1.25 * self._ratio_max)

    def finalize_chunk(self) -> None:
        """Close the open chunk (if it has messages): Chunk + MessageIndex records."""
        if not self._chunk_n:
            return
        self.chunk_count += 1
        chunk_data = bytes(self._chunk)
        compressed, name = self._compress(chunk_data)
        self._note_ratio(len(compressed), len(chunk_data))
        chunk = Chunk(compression=name, data=compressed, message_start_time=self._chunk_t0,
                      message_end_time=self._chunk_t1, uncompressed_crc=zlib.crc32(chunk_data),
                      uncompressed_size=len(chunk_data))
        self._flush_rb()
        start = self._stream.tell()
        chunk.write(self._rb)
        index = ChunkIndex(message_start_time=chunk.message_start_time,
                           message_end_time=chunk.message_end_time, chunk_start_offset=start,
                           chunk_length=self._rb.count, message_index_offsets={},
                           message_index_length=0, compression=name,
                           compressed_size=len(compressed), uncompressed_size=len(chunk_data))
        self._flush_rb()
        mi_start = self._stream.tell()
        parts = []
        pos = mi_start
        for cid, entries in self._mi.items():
            index.message_index_offsets[cid] = pos
            body = struct.pack(f"<{len(entries)}Q", *entries)
            parts.append(_MSG_INDEX_HDR(7, 6 + len(body), cid, len(body)))
            parts.append(body)
            pos += 15 + len(body)
        index.message_index_length = pos - mi_start
        self._stream.write(b"".join(parts))
        rb = RecordBuilder()
        index.write(rb)
        self._chunk_index_records += rb.end()
        self._chunk = bytearray()
        self._chunk_n = 0
        self._chunk_t0 = self._chunk_t1 = 0
        self._mi = {}

    def flush(self) -> None:
        self.finalize_chunk()
        self._flush_rb()
        self._stream.flush()

    def finish(self) -> None:
        """Close the chunk, write DataEnd, the summary section, the footer and magic."""
        self.finalize_chunk()
        DataEnd(0).write(self._rb)
        self._flush_rb()
        summary_start = self._stream.tell()
        sb = RecordBuilder()
        offsets: list[SummaryOffset] = []

        def group(opcode: Opcode, records: Sequence[Any]) -> None:
            g0 = sb.count
            for record in records:
                record.write(sb)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + g0,
                                         group_length=sb.count - g0))

        stats = Statistics(attachment_count=0, channel_count=len(self._channels),
                           channel_message_counts=dict(self._counts),
                           chunk_count=self.chunk_count, message_count=self.message_count,
                           message_start_time=self._t0, message_end_time=self._t1,
                           metadata_count=len(self._metadata_indexes),
                           schema_count=len(self._schemas))
        group(Opcode.SCHEMA, list(self._schemas.values()))
        group(Opcode.CHANNEL, list(self._channels.values()))
        group(Opcode.STATISTICS, [stats])
        g0 = sb.count  # the chunk indexes, serialised as they were closed
        sb.write(self._chunk_index_records)
        offsets.append(SummaryOffset(group_opcode=Opcode.CHUNK_INDEX, group_start=summary_start + g0,
                                     group_length=sb.count - g0))
        group(Opcode.ATTACHMENT_INDEX, [])
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        summary_offset_start = summary_start + sb.count
        for offset in offsets:
            offset.write(sb)
        summary = sb.end()
        crc = zlib.crc32(summary)
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 20,
                                     summary_start if summary else 0, summary_offset_start), crc)
        self._stream.write(summary)
        Footer(summary_start=summary_start if summary else 0,
               summary_offset_start=summary_offset_start, summary_crc=crc).write(self._rb)
        self._flush_rb()
        self._stream.write(MAGIC)

