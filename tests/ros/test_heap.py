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
