"""The node's C heap settings (:mod:`ros_node.heap`): applied through glibc's ``mallopt``, the user's
environment variables left to win. Each case runs in a fresh interpreter (the settings are per process)."""
from __future__ import annotations

import json
import os
import subprocess
import sys

_PROBE = "import json; from ros_node.heap import tune_heap; print(json.dumps(tune_heap()))"


def _probe(**env) -> dict:
    e = {k: v for k, v in os.environ.items() if k not in ("MALLOC_ARENA_MAX", "MALLOC_MMAP_THRESHOLD_")}
    e.update(env)
    out = subprocess.run([sys.executable, "-c", _PROBE], env=e, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


def test_both_settings_applied():
    assert _probe() == {"MALLOC_ARENA_MAX": True, "MALLOC_MMAP_THRESHOLD_": True}


def test_the_users_environment_wins():
    assert _probe(MALLOC_ARENA_MAX="4") == {"MALLOC_ARENA_MAX": False, "MALLOC_MMAP_THRESHOLD_": True}
    assert _probe(MALLOC_MMAP_THRESHOLD_="65536") == {"MALLOC_ARENA_MAX": True, "MALLOC_MMAP_THRESHOLD_": False}


def test_the_node_tunes_its_heap_before_any_thread():
    """``main`` calls it first thing (after the GIL switch interval), before rclpy starts threads."""
    import inspect

    from ros_node import node

    src = inspect.getsource(node.main)
    assert src.index("tune_heap()") < src.index("rclpy.init(")


_TRIM_PROBE = """
import json
from ros_node.heap import trim_heap

def rss_anon_kb():
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("RssAnon:"))

blocks = [bytes(2000) for _ in range(40_000)]  # 80 MB of glibc blocks (above pymalloc's 512 B)
keep = blocks[::50]  # one in 50 pins the heap: the freed space lies inside it, not at its top
del blocks
before = rss_anon_kb()
released = trim_heap()
print(json.dumps({"before_kb": before, "after_kb": rss_anon_kb(), "released": released}))
"""


def test_trim_heap_gives_freed_pages_back():
    """80 MB freed inside the heap (every 50th block kept) stay resident until ``malloc_trim``; after it the
    resident memory falls by most of them: each 98 kB run freed between two kept blocks holds 23 whole free
    pages of 24 (> 90 %), so at least 0.8 of the 78.4 MB freed (measured: 75.9 MB)."""
    e = {k: v for k, v in os.environ.items() if k not in ("MALLOC_ARENA_MAX", "MALLOC_MMAP_THRESHOLD_")}
    out = subprocess.run([sys.executable, "-c", _TRIM_PROBE], env=e, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout)
    assert got["released"] is True
    assert got["before_kb"] > 78_400, got  # freed, still resident
    assert got["before_kb"] - got["after_kb"] > 0.8 * 78_400, got


def test_a_split_recording_trims_between_pieces(monkeypatch):
    """The piece factory trims the heap before every piece but the first (the writer thread, after a close)."""
    import inspect

    from ros_node import recording

    src = inspect.getsource(recording)
    assert "heap.trim_heap()" in src[src.index("def piece("):src.index("rec = R.RunRecorder(path")]
