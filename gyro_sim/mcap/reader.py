"""The one tolerant MCAP reader: stream records, recover what is readable, report the rest.

Every read of an MCAP in gyro_sim goes through :class:`_Scanner` (analysis,
``gyro-sim replay``, profiles from recordings, the node's recording checks).
It never seeks through the data: it streams the file record by record (the
footer and summary are only peeked at, for the expected message count and,
for :func:`list_topics`, the channels), so a truncated file (killed
recorder) or one with corrupted bytes is read up to its first unreadable
record, or past a corrupt chunk with ``skip_bad_chunks``; a
:class:`ReadReport` says whether the file was complete and, if not, what
was recovered and what went wrong.

The messages of a chunk come out as a :class:`_Block` of numpy arrays
(offsets, channel ids, log and publish times), built from the chunk's
MessageIndex records when they account for every message (vectorised,
checked), else by walking the chunk's records. On top of it:

* :func:`read_serialized`: the CDR bytes of each message, with its channel
  (for replaying them as they were recorded);
* :func:`read_messages`: each message decoded by mcap_ros2's dynamic decoder;
* :func:`gyro_sim.mcap.arrays.read_imu_arrays` /
  :func:`~gyro_sim.mcap.arrays.read_vector3_arrays`: whole topics decoded
  into numpy arrays;
* :func:`read_metadata` (mcap's ``StreamReader``: no need of tolerance
  there), :func:`list_topics`.

Why hand-written
----------------
mcap's ``StreamReader`` stops with an exception at the first truncated or
corrupt record (no offset, no count of what was lost) and turns every
message of a chunk into a ``Message`` object (``breakup_chunk``);
``benchmarks/bench_mcap.py`` compares the framing here with it.
"""
from __future__ import annotations

import logging
import os
import struct
import zlib
from dataclasses import dataclass, field
from io import BytesIO
from typing import IO, Any, Iterator, NamedTuple, Sequence

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Footer, Metadata, Schema, Statistics
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory as _Ros2DecoderFactory

from gyro_sim.mcap.chunked import MAGIC
from gyro_sim.mcap.metadata import METADATA_NAME, unflatten_metadata

try:  # optional chunk codecs (both are dependencies of mcap)
    import zstandard as _zstd
except ImportError:  # pragma: no cover
    _zstd = None
try:
    import lz4.frame as _lz4
except ImportError:  # pragma: no cover
    _lz4 = None

_log = logging.getLogger(__name__)

__all__ = ["ReadReport", "SerializedMessage", "read_serialized", "read_messages",
           "read_metadata", "list_topics"]

_REC_HDR = struct.Struct("<BQ")
_U64 = struct.Struct("<Q").unpack_from
_CHUNK_HDR = struct.Struct("<QQQII")
_OPNAMES = {int(op): op.name.lower() for op in Opcode}
_MAX_RECORD = 1 << 36  # 64 GiB: larger lengths are corruption


class _BadRecord(Exception):
    """A record whose framing is intact but whose content is unreadable."""


class _IndexIncomplete(Exception):
    """A chunk's message indexes do not cover all its messages."""


@dataclass
class ReadReport:
    """What a streaming read of an MCAP file found.

    Attributes
    ----------
    path : str
    complete : bool
        Footer and statistics read, no error, no skipped chunk, and the
        message count equals the statistics' (a cleanly closed file).
    footer_present, summary_present : bool
    error : str or None
        Why reading stopped early (truncation, corruption), else None.
    error_offset : int or None
        Byte offset of the first unreadable record (None when reading stopped
        at a message whose payload does not decode).
    file_size : int or None
        Bytes in the file (None for a non-seekable stream).
    bytes_recovered : int
        End of the last record read successfully (bytes).
    messages_recovered : int
        Message records read successfully, all topics.
    messages_expected : int or None
        Message count in the file's statistics, when readable (a file with a
        corrupted middle still has it; a truncated one does not).
    chunks_recovered, chunks_skipped : int
    skipped : list of (int, str)
        (offset, reason) of each chunk skipped with ``skip_bad_chunks``.
    first_log_time_ns, last_log_time_ns : int or None
        Log-time range of the recovered messages (ns).
    topic_counts : dict of str to int
        Recovered messages per topic.
    finished : bool
        The read ran to its end (False while a generator is being consumed).
    """

    path: str = ""
    complete: bool = False
    footer_present: bool = False
    summary_present: bool = False
    error: str | None = None
    error_offset: int | None = None
    file_size: int | None = None
    bytes_recovered: int = 0
    messages_recovered: int = 0
    messages_expected: int | None = None
    chunks_recovered: int = 0
    chunks_skipped: int = 0
    skipped: list = field(default_factory=list)
    first_log_time_ns: int | None = None
    last_log_time_ns: int | None = None
    topic_counts: dict = field(default_factory=dict)
    finished: bool = False

    @property
    def messages_lost(self) -> int | None:
        """Messages in the statistics but not recovered (None when unknown)."""
        if self.messages_expected is None:
            return None
        return max(self.messages_expected - self.messages_recovered, 0)

    @property
    def bytes_lost(self) -> int | None:
        """File bytes after the last readable record (None when unknown)."""
        if self.file_size is None:
            return None
        return max(self.file_size - self.bytes_recovered, 0)

    def describe(self) -> str:
        """One line for a human."""
        if self.complete:
            return f"{self.path}: complete, {self.messages_recovered} messages"
        lost = self.messages_lost
        span = ""
        if self.first_log_time_ns is not None:
            span = (f", log time {self.first_log_time_ns * 1e-9:.3f}.."
                    f"{self.last_log_time_ns * 1e-9:.3f} s")
        return (f"{self.path}: INCOMPLETE, recovered {self.messages_recovered} messages"
                f"{span} in {self.bytes_recovered} bytes"
                + (f" of {self.file_size}" if self.file_size is not None else "")
                + (f", {lost} messages lost" if lost is not None else ", loss unknown")
                + (f", {self.chunks_skipped} chunks skipped" if self.chunks_skipped else "")
                + f": {self.error}")


_MSG_REC_DT = np.dtype({"names": ["op", "len", "cid", "seq", "log", "pub"],
                        "formats": ["u1", "<u8", "<u2", "<u4", "<u8", "<u8"],
                        "offsets": [0, 1, 9, 11, 15, 23], "itemsize": 31})


class _Block:
    """Message records of one chunk (or one loose message record), as arrays."""

    __slots__ = ("buf", "u8", "offs", "cids", "log_times", "publish_times", "data_off",
                 "data_len")

    def __init__(self, buf: bytes, offs: Any, rec: np.ndarray | None = None):
        self.buf = buf
        self.u8 = np.frombuffer(buf, dtype=np.uint8)
        o = np.asarray(offs, dtype=np.int64)
        self.offs = o
        if rec is None:
            rec = _gather(self.u8, o, 31, np.uint8).view(_MSG_REC_DT)[:, 0]
        self.cids = rec["cid"]
        self.log_times = rec["log"]
        self.publish_times = rec["pub"]
        self.data_off = o + 31
        self.data_len = rec["len"].astype(np.int64) - 22


def _gather(u8: np.ndarray, offs: np.ndarray, nbytes: int, dtype: Any) -> np.ndarray:
    """(n, nbytes/itemsize) array of `dtype` read at byte offsets `offs` of `u8`.

    Evenly spaced offsets (the usual case: a message pattern repeating in a
    chunk) give a zero-copy strided view; others a fancy-indexed copy.
    """
    n = offs.shape[0]
    if n >= 2:
        stride = int(offs[1] - offs[0])
        if stride > 0 and int(offs[-1]) - int(offs[0]) == stride * (n - 1) and \
                (n == 2 or bool((np.diff(offs) == stride).all())):
            view = np.lib.stride_tricks.as_strided(u8[int(offs[0]):], shape=(n, nbytes),
                                                   strides=(stride, 1), writeable=False)
            return view.view(dtype)
    idx = offs[:, None] + np.arange(nbytes, dtype=np.int64)
    return u8[idx].view(dtype)


def _parse(cls: Any, body: bytes, what: str) -> Any:
    try:
        return cls.read(ReadDataStream(BytesIO(body)))
    except Exception as exc:
        raise _BadRecord(f"unreadable {what} record ({type(exc).__name__}: {exc})") from None


class _Scanner:
    """Stream an MCAP file record by record, never seeking through the data."""

    def __init__(self, source: Any, report: ReadReport, *, skip_bad_chunks: bool = False,
                 quiet: bool = False):
        self.report = report
        self.skip_bad_chunks = skip_bad_chunks
        self.quiet = quiet
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.metadata: list[Metadata] = []
        self.statistics: Statistics | None = None
        self._cid_counts: dict[int, int] = {}
        self._source = source

    def _open(self) -> tuple[IO[bytes], bool]:
        src = self._source
        if isinstance(src, (str, os.PathLike)):
            self.report.path = os.fspath(src)
            return open(src, "rb"), True
        self.report.path = str(getattr(src, "name", "<stream>"))
        return src, False

    def _probe_summary(self, f: IO[bytes], want_channels: bool = False) -> bool:
        """Peek at the summary of a seekable file: expected message count (and channels).

        Returns True if a summary section was read. Never raises; the stream
        position is restored.
        """
        try:
            if not f.seekable():
                return False
            start = f.tell()
        except (AttributeError, OSError, ValueError):
            return False
        try:
            size = f.seek(0, os.SEEK_END)
            self.report.file_size = size - start
            if size - start < 8 + 9 + 20 + 8 + 8:
                return False
            f.seek(size - 8 - 29)
            tail = f.read(37)  # footer record + closing magic
            if tail[-8:] != MAGIC or tail[0] != Opcode.FOOTER:
                return False
            summary_start = _U64(tail, 9)[0]  # relative to the start of the MCAP data
            if not 0 < summary_start < size - start - 37:
                return False
            f.seek(start + summary_start)
            body = f.read(size - start - 37 - summary_start)
            crc = struct.unpack_from("<I", tail, 25)[0]
            if crc and zlib.crc32(tail[:25], zlib.crc32(body)) != crc:
                return False  # a damaged summary: do not trust it
            off = 0
            schemas, channels = {}, {}
            while off + 9 <= len(body):
                op, ln = _REC_HDR.unpack_from(body, off)
                if off + 9 + ln > len(body):
                    return False
                rec = body[off + 9:off + 9 + ln]
                if op == Opcode.STATISTICS:
                    self.report.messages_expected = Statistics.read(
                        ReadDataStream(BytesIO(rec))).message_count
                elif op == Opcode.SCHEMA and want_channels:
                    sch = Schema.read(ReadDataStream(BytesIO(rec)))
                    schemas[sch.id] = sch
                elif op == Opcode.CHANNEL and want_channels:
                    chan = Channel.read(ReadDataStream(BytesIO(rec)))
                    channels[chan.id] = chan
                off += 9 + ln
            if want_channels:
                self.schemas.update(schemas)
                self.channels.update(channels)
            return True
        except Exception:  # a damaged tail: nothing to learn from it
            return False
        finally:
            try:
                f.seek(start)
            except Exception:
                pass

    def probe_channels(self) -> bool:
        """Fill schemas/channels from the summary of a complete file; True if found."""
        f, owned = self._open()
        try:
            return self._probe_summary(f, want_channels=True) and bool(self.channels)
        finally:
            if owned:
                f.close()

    def _fail(self, pos: int, msg: str) -> None:
        self.report.error = msg
        self.report.error_offset = pos

    def blocks(self) -> Iterator[_Block]:
        """Yield the message records block by block; fill the report as it goes."""
        f, owned = self._open()
        done = False
        try:
            yield from self._blocks(f)
            done = True
        finally:
            if owned:
                f.close()
            self._finish(done)

    def _blocks(self, f: IO[bytes]) -> Iterator[_Block]:
        rep = self.report
        self._probe_summary(f)
        size = rep.file_size
        magic = f.read(8)
        if magic != MAGIC:
            if len(magic) < 8 and MAGIC.startswith(magic):
                self._fail(0, f"file ends after {len(magic)} bytes, inside the magic "
                              "(recorder killed at start)")
                return
            raise ValueError(f"{rep.path}: not an MCAP file (starts with {magic!r})")
        pos = 8
        rep.bytes_recovered = pos
        # a chunk is turned into a block once the MessageIndex records after it are read
        pending: tuple[bytes, int, int, list[bytes]] | None = None
        while True:
            hdr = f.read(9)
            if not hdr:
                self._fail(pos, f"file ends at byte {pos} without a footer "
                                "(recorder killed or file truncated)")
                break
            if len(hdr) < 9:
                self._fail(pos, f"truncated record header at byte {pos}")
                break
            op, ln = _REC_HDR.unpack(hdr)
            what = _OPNAMES.get(op, f"opcode 0x{op:02x}")
            remain = None if size is None else size - pos - 9
            if ln > _MAX_RECORD or (remain is not None and ln > remain):
                self._fail(pos, f"{what} record at byte {pos} declares {ln} bytes but "
                                + (f"only {remain} remain (truncated)" if remain is not None
                                   and ln <= _MAX_RECORD else "that is implausible (corrupt)"))
                break
            body = f.read(ln)
            if len(body) < ln:
                self._fail(pos, f"{what} record at byte {pos} declares {ln} bytes but only "
                                f"{len(body)} remain (truncated)")
                break
            if op == Opcode.MESSAGE_INDEX and pending is not None:
                pending[3].append(body)
                pos += 9 + ln
                rep.bytes_recovered = pos
                continue
            if pending is not None:
                block = self._settle(pending)
                pending = None
                if block is not None:
                    yield block
                if rep.error is not None:
                    break
            block = None
            try:
                if op == Opcode.CHUNK:
                    pending = (self._decompress(body), pos, ln, [])
                elif op == Opcode.MESSAGE:
                    if ln < 22:
                        raise _BadRecord(f"message record of {ln} bytes (< 22)")
                    block = _Block(hdr + body, [0])
                else:
                    self._record(op, body)
            except _BadRecord as exc:
                if op == Opcode.CHUNK and self.skip_bad_chunks:
                    self._skip_chunk(pos, exc)
                    pos += 9 + ln
                    rep.bytes_recovered = pos
                    continue
                self._fail(pos, f"{what} record at byte {pos}: {exc}")
                break
            pos += 9 + ln
            rep.bytes_recovered = pos
            if block is not None:
                self._count(block)
                yield block
            if op == Opcode.FOOTER:
                tail = f.read(8)
                if tail != MAGIC:
                    self._fail(pos, f"footer at byte {pos - 9 - ln} not followed by the "
                                    "closing magic")
                    break
                rep.footer_present = True
                rep.bytes_recovered = pos + 8
                break
        if pending is not None:
            error = rep.error, rep.error_offset
            rep.error = rep.error_offset = None
            block = self._settle(pending)
            if rep.error is None:  # keep the error that stopped the loop
                rep.error, rep.error_offset = error
            if block is not None:
                yield block

    def _skip_chunk(self, pos: int, exc: Exception) -> None:
        self.report.chunks_skipped += 1
        self.report.skipped.append((pos, str(exc)))
        if not self.quiet:
            _log.warning("%s: skipping chunk at byte %d: %s", self.report.path, pos, exc)

    def _settle(self, pending: tuple[bytes, int, int, list[bytes]]) -> _Block | None:
        """Block of a decompressed chunk (via its message indexes, else by scanning)."""
        out, pos, ln, indexes = pending
        try:
            block = self._indexed_block(out, indexes) if indexes else None
            if block is None:
                block = self._scan_block(out)
        except _BadRecord as exc:
            if self.skip_bad_chunks:
                self._skip_chunk(pos, exc)
                return None
            self._fail(pos, f"chunk record at byte {pos}: {exc}")
            self.report.bytes_recovered = pos
            return None
        self.report.chunks_recovered += 1
        if block is not None:
            self._count(block)
        return block

    def _record(self, op: int, body: bytes) -> None:
        if op == Opcode.SCHEMA:
            s = _parse(Schema, body, "schema")
            self.schemas[s.id] = s
        elif op == Opcode.CHANNEL:
            c = _parse(Channel, body, "channel")
            if c.schema_id != 0 and c.schema_id not in self.schemas:
                raise _BadRecord(f"channel {c.id} ({c.topic!r}) refers to unknown schema "
                                 f"{c.schema_id}")
            self.channels[c.id] = c
        elif op == Opcode.METADATA:
            self.metadata.append(_parse(Metadata, body, "metadata"))
        elif op == Opcode.STATISTICS:
            self.statistics = _parse(Statistics, body, "statistics")
            self.report.summary_present = True
        elif op == Opcode.FOOTER:
            _parse(Footer, body, "footer")

    @staticmethod
    def _decompress(body: bytes) -> bytes:
        """Records of a chunk record's body, decompressed and CRC-checked."""
        if len(body) < 40:
            raise _BadRecord(f"chunk record of {len(body)} bytes (< 40)")
        _start, _end, usize, crc, clen = _CHUNK_HDR.unpack_from(body, 0)
        if 40 + clen > len(body):
            raise _BadRecord(f"compression name length {clen} runs past the record")
        try:
            comp = body[32:32 + clen].decode("utf-8")
        except UnicodeDecodeError:
            raise _BadRecord("compression name is not UTF-8") from None
        dlen = _U64(body, 32 + clen)[0]
        d0 = 40 + clen
        if d0 + dlen != len(body):
            raise _BadRecord(f"chunk data length {dlen} does not match the record")
        data = body[d0:]
        try:
            if comp == "":
                out = data
            elif comp == "zstd" and _zstd is not None:
                out = _zstd.ZstdDecompressor().decompress(data, max_output_size=usize)
            elif comp == "lz4" and _lz4 is not None:
                out = _lz4.decompress(data)
            else:
                raise _BadRecord(f"unsupported chunk compression {comp!r}")
        except _BadRecord:
            raise
        except Exception as exc:
            raise _BadRecord(f"{comp} decompression failed ({exc})") from None
        if len(out) != usize:
            raise _BadRecord(f"chunk decompresses to {len(out)} bytes, header says {usize}")
        if crc and zlib.crc32(out) != crc:
            raise _BadRecord(f"chunk CRC mismatch (stored 0x{crc:08x}, "
                             f"computed 0x{zlib.crc32(out):08x})")
        return out

    def _scan_records(self, out: bytes, off: int, stop: int, messages: list[int] | None) -> None:
        """Walk the records of out[off:stop]; register schemas/channels; collect message offsets.

        With ``messages=None`` a message record raises ``_IndexIncomplete``.
        """
        append = messages.append if messages is not None else None
        try:
            while off < stop:
                op = out[off]
                ln = _U64(out, off + 1)[0]
                end = off + 9 + ln
                if end > stop:
                    raise _BadRecord(f"record at chunk byte {off} runs past the chunk end")
                if op == 5:  # Opcode.MESSAGE
                    if append is None:
                        raise _IndexIncomplete
                    if ln < 22:
                        raise _BadRecord(f"message record of {ln} bytes (< 22)")
                    append(off)
                elif op == 3 or op == 4:
                    self._record(op, out[off + 9:end])
                off = end
        except struct.error:
            raise _BadRecord(f"record header at chunk byte {off} runs past the chunk end") from None

    def _scan_block(self, out: bytes) -> _Block | None:
        offs: list[int] = []
        self._scan_records(out, 0, len(out), offs)
        return _Block(out, offs) if offs else None

    def _indexed_block(self, out: bytes, indexes: list[bytes]) -> _Block | None:
        """Block from the chunk's MessageIndex records, vectorised.

        Checked: each entry points at a message record of its channel, the
        messages do not overlap, and the bytes between them hold only
        schema/channel records (so no message is missing). None if any check
        fails (the caller then scans the chunk).
        """
        n = len(out)
        parts, chans = [], []
        for body in indexes:
            if len(body) < 6:
                return None
            cid, rlen = struct.unpack_from("<HI", body, 0)
            if rlen % 16 or 6 + rlen > len(body):
                return None
            entries = np.frombuffer(body, dtype="<u8", count=rlen // 8, offset=6)
            parts.append(entries[1::2])
            chans.append(np.full(rlen // 16, cid, dtype=np.uint16))
        if not parts:
            return None
        offs_u = np.concatenate(parts)
        if not offs_u.size or int(offs_u.max()) > n - 31:
            return None
        offs = offs_u.astype(np.int64)
        if len(parts) > 1:
            order = np.argsort(offs, kind="stable")
            offs = offs[order]
            chan = np.concatenate(chans)[order]
        else:
            chan = chans[0]
            if offs.size > 1 and (offs[1:] <= offs[:-1]).any():
                return None
        u8 = np.frombuffer(out, dtype=np.uint8)
        rec = _gather(u8, offs, 31, np.uint8).view(_MSG_REC_DT)[:, 0]
        if (rec["op"] != 5).any() or (rec["cid"] != chan).any():
            return None
        lens = rec["len"]
        if int(lens.max()) > n or int(lens.min()) < 22:
            return None
        ends = offs + 9 + lens.astype(np.int64)
        if ends[-1] > n or (offs[1:] < ends[:-1]).any():
            return None
        prev = np.concatenate(([0], ends))
        nxt = np.concatenate((offs, [n]))
        gaps = np.flatnonzero(nxt > prev)
        try:
            for a, b in zip(prev[gaps].tolist(), nxt[gaps].tolist(), strict=False):
                self._scan_records(out, a, b, None)
        except (_IndexIncomplete, _BadRecord):
            return None
        return _Block(out, offs, rec)

    def _count(self, block: _Block) -> None:
        rep = self.report
        n = len(block.offs)
        if not n:
            return
        rep.messages_recovered += n
        lo, hi = int(block.log_times.min()), int(block.log_times.max())
        if rep.first_log_time_ns is not None:
            lo, hi = min(lo, rep.first_log_time_ns), max(hi, rep.last_log_time_ns)
        rep.first_log_time_ns, rep.last_log_time_ns = lo, hi
        counts = np.bincount(block.cids)
        for cid in np.flatnonzero(counts).tolist():
            self._cid_counts[cid] = self._cid_counts.get(cid, 0) + int(counts[cid])

    def _finish(self, done: bool = True) -> None:
        rep = self.report
        topic_counts: dict[str, int] = {}
        for cid, count in self._cid_counts.items():
            ch = self.channels.get(cid)
            name = ch.topic if ch is not None else f"<unknown channel {cid}>"
            topic_counts[name] = topic_counts.get(name, 0) + count
        rep.topic_counts = topic_counts
        if self.statistics is not None:
            rep.messages_expected = self.statistics.message_count
        rep.complete = (rep.error is None and rep.footer_present and rep.summary_present
                        and rep.chunks_skipped == 0
                        and rep.messages_expected == rep.messages_recovered)
        if rep.error is None and rep.footer_present and not rep.complete:
            rep.error = (f"file closed but recovered {rep.messages_recovered} messages of "
                         f"{rep.messages_expected} in its statistics" if rep.summary_present
                         else "file has a footer but no statistics")
        rep.finished = done
        if done and not rep.complete and not self.quiet:
            _log.warning("%s", rep.describe())


def _topic_channels(scanner: _Scanner, topics: set[str] | None) -> dict[int, Channel]:
    return {cid: ch for cid, ch in scanner.channels.items()
            if topics is None or ch.topic in topics}


class SerializedMessage(NamedTuple):
    """One message as stored: its CDR bytes and where it was recorded.

    Attributes
    ----------
    topic : str
    msgtype : str
        Schema name, ``pkg/msg/Type`` ("" without a schema).
    log_time_ns, publish_time_ns : int
        MCAP times (ns).
    data : bytes
        The payload (for ROS 2 CDR: encapsulation header included).
    channel : mcap.records.Channel
        Its channel (``channel.metadata["offered_qos_profiles"]``: the QoS).
    schema : mcap.records.Schema or None
    """

    topic: str
    msgtype: str
    log_time_ns: int
    publish_time_ns: int
    data: bytes
    channel: Channel
    schema: Schema | None


def read_serialized(path: Any, topics: str | Sequence[str] | None = None, *,
                    report: ReadReport | None = None, skip_bad_chunks: bool = False,
                    warn: bool = True) -> Iterator[SerializedMessage]:
    """Stream the messages of an MCAP file undecoded, robust to truncation and corruption.

    Parameters
    ----------
    path : str, os.PathLike or binary file object
        The file (a non-seekable stream works too).
    topics : str or sequence of str, optional
        Only these topics (default all).
    report : ReadReport, optional
        Filled in while reading; complete once the generator is exhausted.
    skip_bad_chunks : bool
        Skip a chunk whose framing is intact but whose content is corrupt
        (CRC, decompression) and go on, instead of stopping there.
    warn : bool
        Log a warning when the file turns out incomplete, and one per corrupt chunk skipped (the
        report says it anyway).

    Yields
    ------
    SerializedMessage
        In file order (for files written here, write order). Reading stops at
        the first unreadable record; the report says why and what was
        recovered, and (with `warn`) a warning is logged.
    """
    rep = report if report is not None else ReadReport()
    wanted = {topics} if isinstance(topics, str) else (None if topics is None else set(topics))
    scanner = _Scanner(path, rep, skip_bad_chunks=skip_bad_chunks, quiet=not warn)
    blocks = scanner.blocks()
    try:
        for block in blocks:
            chans = _topic_channels(scanner, wanted)
            buf = block.buf
            for i, cid in enumerate(block.cids.tolist()):
                ch = chans.get(cid)
                if ch is None:
                    continue
                schema = scanner.schemas.get(ch.schema_id)
                d0 = int(block.data_off[i])
                yield SerializedMessage(ch.topic, schema.name if schema is not None else "",
                                        int(block.log_times[i]), int(block.publish_times[i]),
                                        buf[d0:d0 + int(block.data_len[i])], ch, schema)
    finally:
        blocks.close()


def read_messages(path: Any, topics: str | Sequence[str] | None = None, *,
                  report: ReadReport | None = None,
                  skip_bad_chunks: bool = False) -> Iterator[tuple[str, str, int, Any]]:
    """Stream the messages of an MCAP file, decoded, robust to truncation and corruption.

    Parameters are those of :func:`read_serialized`.

    Yields
    ------
    topic : str
    msgtype : str
        ``pkg/msg/Type``.
    log_time_ns : int
        MCAP log time (ns).
    msg : object
        mcap_ros2's decoded message (attributes by field name), or the raw
        bytes for a channel that is not ROS 2 CDR.

    Notes
    -----
    Reading also stops at the first message that does not decode (its
    framing was fine: the report has no byte offset for it).
    """
    rep = report if report is not None else ReadReport()
    factory = _Ros2DecoderFactory()
    decoders: dict[int, Any] = {}
    raw = read_serialized(path, topics, report=rep, skip_bad_chunks=skip_bad_chunks)
    for m in raw:
        cid = m.channel.id
        dec = decoders.get(cid)
        if dec is None:
            try:
                dec = factory.decoder_for(m.channel.message_encoding, m.schema)
            except Exception as exc:
                _stop_reading(rep, raw, f"schema {m.schema.name!r} of {m.topic!r} does not "
                                        f"parse: {type(exc).__name__}: {exc}")
                return
            dec = dec if dec is not None else bytes
            decoders[cid] = dec
        try:
            msg = dec(m.data)
        except Exception as exc:
            _stop_reading(rep, raw, f"message on {m.topic!r} (log time {m.log_time_ns} ns) "
                                    f"does not decode: {type(exc).__name__}: {exc}")
            return
        yield m.topic, m.msgtype, m.log_time_ns, msg


def _stop_reading(rep: ReadReport, raw: Any, error: str) -> None:
    """End a read at an undecodable message (its framing was fine: no byte offset)."""
    raw.close()
    rep.error, rep.error_offset = error, None
    rep.complete, rep.finished = False, True
    _log.warning("%s", rep.describe())


def read_metadata(path: Any, name: str = METADATA_NAME) -> dict[str, Any]:
    """The run description stored by :class:`gyro_sim.mcap.McapRecorder`, decoded.

    mcap's ``StreamReader`` (chunks emitted, not decompressed) up to the first
    Metadata record named `name`: it comes right after the header in files
    written here, so a truncated file still has it.

    Returns
    -------
    dict
        As given to the recorder (nested), see :mod:`gyro_sim.mcap.metadata`.

    Raises
    ------
    LookupError
        The file has no such record (or lost it, or is not readable up to it).
    """
    owned = isinstance(path, (str, os.PathLike))
    f = open(path, "rb") if owned else path
    where = os.fspath(path) if owned else str(getattr(path, "name", "<stream>"))
    try:
        for record in StreamReader(f, emit_chunks=True, record_size_limit=_MAX_RECORD).records:
            if isinstance(record, Metadata) and record.name == name:
                return unflatten_metadata(record.metadata)
        why = ""
    except Exception as exc:  # noqa: BLE001 - truncated or corrupt before the record
        why = f" ({type(exc).__name__}: {exc})" if str(exc) else f" ({type(exc).__name__})"
    finally:
        if owned:
            f.close()
    raise LookupError(f"no metadata record named {name!r} in {where}{why}")


def list_topics(path: Any) -> dict[str, str]:
    """``{topic: msgtype}`` of every channel: from the summary of a complete file, else streamed (a
    truncated file gives its recovered chunks' channels); unparseable: one ``InputFileError`` line."""
    from gyro_sim.validation import InputFileError

    try:
        rep = ReadReport()
        scanner = _Scanner(path, rep, quiet=True)
        if not scanner.probe_channels():
            for _ in scanner.blocks():
                pass
    except Exception as exc:  # noqa: BLE001 - any failure to parse is a one-line user error
        detail = str(exc).removeprefix(f"{path}: ") or type(exc).__name__
        raise InputFileError(f"{path}: {detail}; expected an MCAP recording" if detail.startswith("not an MCAP file")
                             else f"{path}: not a readable MCAP file ({detail})") from None
    out = {}
    for ch in scanner.channels.values():
        schema = scanner.schemas.get(ch.schema_id)
        out[ch.topic] = schema.name if schema is not None else ""
    return out
