"""Split recordings (``record_max_duration_s``, ``record_max_size_mb``): complete pieces, nothing lost.

The node records 1 s pieces for ~3.5 s. Every piece is a complete MCAP (summary written before
the next is opened) named ``<base>_<k>.mcap`` with its index and base in the metadata; the /imu
stamps of all pieces together are the node's sample grid without a gap or a repeat (no message
lost or duplicated at a boundary). The size limit is tested on the writer alone with a recorder
whose size is known.
"""
from __future__ import annotations

import re
import time

import numpy as np
import pytest

from gyro_sim import mcap as rec

pytestmark = pytest.mark.ros
_NS = 1_000_000_000


def test_duration_split_gives_complete_pieces_and_loses_nothing(ros, tmp_path):
    d = tmp_path / "rec"
    node = ros.start_node({"rate_hz": 400.0, "record": True, "record_dir": str(d), "record_max_duration_s": 1.0,
                           "noise": "off"})
    imu = ros.subscribe_imu()
    ros.wait_for_imu(imu, 20)
    ros.spin_for(3.5)
    assert node.stop() == 0, node.log_path.read_text()
    pieces = sorted(d.glob("*.mcap"), key=lambda p: int(re.search(r"_(\d+)\.mcap$", p.name).group(1)))
    assert len(pieces) >= 3, pieces
    bases = set()
    stamps = []
    for k, path in enumerate(pieces):
        assert path.name.endswith(f"_{k}.mcap")
        report = rec.ReadReport()
        list(rec.read_serialized(path, topics=[rec.TOPIC_DIAGNOSTICS], report=report))
        assert report.complete, (path, report)
        piece = rec.read_metadata(path)["run"]["piece"]
        assert piece["index"] == k and piece["split"] is True
        bases.add(piece["base"])
        t = np.asarray(rec.read_imu_arrays(path)["t_ns"], dtype=np.int64)
        if k < len(pieces) - 1:  # a closed piece spans about the limit
            assert 0.8 * _NS <= t[-1] - t[0] <= 1.1 * _NS, (k, (t[-1] - t[0]) / _NS)
        stamps.append(t)
    assert len(bases) == 1 and pieces[0].name.startswith(bases.pop())
    allt = np.concatenate(stamps)
    assert np.all(np.diff(allt) == _NS // 400), "one grid across the pieces: no gap, no repeat"


class _SizedRecorder:
    """Stands in for RunRecorder: grows 1000 bytes per message written."""

    def __init__(self, path):
        self.path, self.bytes_written, self.closed_at = path, 0, None

    def write(self, topic, data, log_ns, publish_time_ns=None):
        self.bytes_written += 1000

    def maybe_flush(self):
        pass

    def flush(self):
        pass

    def close(self):
        self.closed_at = self.bytes_written


def test_size_split_closes_each_piece_at_the_limit(tmp_path):
    from ros_node.record_queue import RecordQueue

    made = []

    def piece(k):
        made.append(_SizedRecorder(tmp_path / f"b_{k}.mcap"))
        return made[-1]

    first = piece(0)
    q = RecordQueue(first, "imu", period_s=0.005, next_piece=piece, max_bytes=50_000)
    for k in range(40):  # 40 ticks of 2 samples with internals: 10 messages, 10 kB each
        q.samples([k * 10, k * 10 + 5], [(0.0, 0.0, 0.0)] * 2, [[(0.0, 0.0, 0.0)] * 2] * 4)
    deadline = time.monotonic() + 5
    while q.pending and time.monotonic() < deadline:
        time.sleep(0.01)
    q.close()
    assert len(made) == 8 and q.piece == 7 and q.path == made[-1].path
    assert all(m.closed_at == 50_000 for m in made)  # items never split: 5 ticks per piece
    assert q.recorded == 400 and q.not_recorded == 0


class _LogRecorder(_SizedRecorder):
    """Stands in for RunRecorder: keeps the topic of each message written."""

    def __init__(self, path):
        super().__init__(path)
        self.topics = []

    def write(self, topic, data, log_ns, publish_time_ns=None):
        super().write(topic, data, log_ns)
        self.topics.append(topic)


def _diagnostics_split(ticks_ns, diagnostics_ns):
    """The topics of each piece of a 1 s split of ticks (one sample each) and raw /diagnostics items."""
    from ros_node.record_queue import RecordQueue

    made = []

    def piece(k):
        made.append(_LogRecorder(f"b_{k}.mcap"))
        return made[-1]

    q = RecordQueue(piece(0), "imu", period_s=0.005, next_piece=piece, max_duration_ns=_NS)
    items = sorted([(t, "tick") for t in ticks_ns] + [(t, "diag") for t in diagnostics_ns])
    for t, kind in items:
        if kind == "tick":
            q.samples([t], [(0.0, 0.0, 0.0)])
        else:
            q.write("/diagnostics", b"", t)
    q.close()
    assert q.recorded == len(items) and q.not_recorded == 0
    return [m.topics for m in made]


def test_closing_diagnostics_never_open_a_piece_of_their_own():
    """The last tick at 0.9975 s, the closing /diagnostics 3 ms later (past the 1 s limit): they close
    piece 0 instead of opening a piece holding nothing but /diagnostics (record_queue, *Pieces*)."""
    ticks = [k * (_NS // 400) for k in range(400)]  # 0 .. 0.9975 s at 400 Hz
    pieces = _diagnostics_split(ticks, [ticks[-1] + 3_000_000])
    assert len(pieces) == 1 and pieces[0][-1] == "/diagnostics" and pieces[0].count("/imu") == 400
    # with ticks after it, the first tick past the limit still opens piece 1
    more = ticks + [_NS + k * (_NS // 400) for k in range(10)]
    pieces = _diagnostics_split(more, [ticks[-1] + 1_000_000, more[-1] + 1_000_000])
    assert [p.count("/imu") for p in pieces] == [400, 10]
    assert all(p[0] == "/imu" for p in pieces), "every piece of a pacing node starts with /imu"


def test_a_node_that_stopped_ticking_still_splits_at_twice_the_limit():
    """Inactive after 0.5 s, /diagnostics at 1 Hz until 5 s: a piece is closed once past 2 s (twice the
    limit), so a node left inactive for days still writes bounded pieces (of /diagnostics only)."""
    ticks = [k * (_NS // 400) for k in range(200)]
    pieces = _diagnostics_split(ticks, [k * _NS for k in range(1, 6)])
    # piece 0 from 0 s: ticks, diagnostics at 1 s (past the limit, not twice); 2 s opens piece 1,
    # 4 s (2 s past 2 s) opens piece 2
    assert [(p.count("/imu"), p.count("/diagnostics")) for p in pieces] == [(200, 1), (0, 2), (0, 2)]
