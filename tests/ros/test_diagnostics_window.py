"""/diagnostics takes its window under the lock and builds the message outside it (ros_node.diagnostics)."""
from __future__ import annotations

from types import SimpleNamespace

import pytest

pytestmark = pytest.mark.ros


def test_take_window_copies_the_counters_and_ends_the_window():
    """The snapshot is the pacer's counters as they were and the window that ended (with its end
    time); the pacer's later writes go to a fresh window and do not reach the snapshot."""
    from ros_node.diagnostics import DiagnosticsMixin

    stub = SimpleNamespace(counters={"published": 7, "input_deferred_ticks": 1})
    stub._end_window = lambda: DiagnosticsMixin._end_window(stub)
    stub._end_window()
    stub._window["inputs"] = 40
    stub._window["latency"].append(1_000_000)
    counters, window = DiagnosticsMixin._take_window(stub)
    stub.counters["published"] += 1  # the pacer goes on
    stub._window["inputs"] += 1
    stub._window["latency"].append(2_000_000)
    assert counters == {"published": 7, "input_deferred_ticks": 1}
    assert window["inputs"] == 40 and list(window["latency"]) == [1_000_000]
    assert window["t1_ns"] >= window["t0_ns"] and "t1_ns" not in stub._window
    assert stub._window["inputs"] == 1 and stub._window is not window
