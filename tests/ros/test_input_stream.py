"""The node's input hand-off (:mod:`ros_node.input_stream`) and recording queue (:mod:`ros_node.record_queue`).

Truth arrays: the per-period hold is the exact time average of the piecewise-constant input
(computed here independently by integrating on a 1 ns grid of the event times), which conserves
the angle over any number of periods; a 2 kHz stream into 400 Hz periods leaves nothing queued.
"""
from __future__ import annotations

import errno
import time

import numpy as np
import pytest

from ros_node.input_stream import InputStream

_T = 2_500_000  # 400 Hz period (ns)


def _periods(k0, n):
    starts = [k0 * _T + j * _T for j in range(n)]
    return starts, [s + _T for s in starts]


def _integral(events, held0, a, b):
    """``int_a^b Omega_in dt`` of the input held from each event's time (independent of the class)."""
    pts = sorted([(max(t, a), w) for t, w in events if t <= b])
    acc, t, h = np.zeros(3), a, np.asarray(held0, float)
    for tt, w in pts:
        acc += h * (tt - t)
        t, h = tt, np.asarray(w, float)
    return acc + h * (b - t), h


def test_period_mean_is_the_time_average_and_conserves_the_angle():
    rng = np.random.default_rng(1)
    events = sorted((int(t), tuple(rng.normal(0, 1, 3))) for t in rng.uniform(0, 40 * _T, 57))
    inp = InputStream()
    for t, w in events:
        inp.push(t, w)
    got = []
    for k0, n in ((0, 1), (1, 3), (4, 1), (5, 20), (25, 15)):  # one-period ticks and catch-up batches
        s, e = _periods(k0, n)
        got.append(inp.period_rates(s, e, e[-1]))
    got = np.concatenate(got)
    held = (0.0, 0.0, 0.0)
    for k in range(40):
        want, held = _integral(events, held, k * _T, (k + 1) * _T)
        held = tuple(held)
        events = [(t, w) for t, w in events if t > (k + 1) * _T]
        assert np.allclose(got[k], want / _T, rtol=0, atol=1e-12), k
    assert inp.pending == 0


def test_a_2khz_stream_into_400hz_periods_averages_five_values_and_never_backs_up():
    inp = InputStream()
    for k in range(200):  # 2 kHz: 5 values per period, the first at the period start
        for j in range(5):
            v = float(5 * k + j)
            inp.push(k * _T + j * _T // 5 + 1, (v, -v, 2 * v))
        s, e = _periods(k, 1)
        w = inp.period_rates(s, e, e[-1])
        assert inp.pending == 0 and len(inp.taken) == 5
        # held values: the previous period's last (for 1 ns), then 5k .. 5k + 4 for T/5 each
        prev = 5 * k - 1 if k else 0.0
        want = (prev * 1 + sum((5 * k + j) * (_T // 5) for j in range(5)) - (5 * k + 4) * 1) / _T
        assert w[0, 0] == pytest.approx(want, abs=1e-9) and w[0, 1] == pytest.approx(-want, abs=1e-9)


def test_later_inputs_stay_queued_and_a_late_one_counts_from_the_period_start():
    inp = InputStream()
    inp.push(10 * _T + 7, (1.0, 2.0, 3.0))  # after the periods asked for
    s, e = _periods(0, 2)
    assert np.array_equal(inp.period_rates(s, e, e[-1]), np.zeros((2, 3)))
    assert inp.pending == 1
    inp.push(3 * _T, (4.0, 0.0, 0.0))  # a race: received before this tick's first period start
    s, e = _periods(11, 1)
    w = inp.period_rates(s, e, e[-1])
    assert np.allclose(w[0], (4.0, 0.0, 0.0))  # both taken; the later one counts from the start
    assert inp.pending == 0


def test_a_clock_jump_back_holds_the_newest_input_instead_of_waiting_for_the_old_clock():
    inp = InputStream()
    inp.push(100 * _T, (1.0, 2.0, 3.0))
    inp.push(101 * _T, (4.0, 5.0, 6.0))  # received on the old clock, "later" than the new one
    s, e = _periods(0, 2)
    assert np.array_equal(inp.period_rates(s, e, e[-1]), np.zeros((2, 3)))  # they would wait
    inp.restart()
    assert inp.pending == 0 and inp.held == (4.0, 5.0, 6.0)
    assert np.array_equal(inp.period_rates(s, e, e[-1]), np.full((2, 3), (4.0, 5.0, 6.0)))
    inp.restart()  # nothing queued: the held rate stays
    assert inp.held == (4.0, 5.0, 6.0)


def test_beyond_the_fast_limit_the_period_holds_the_last_value():
    inp = InputStream()
    inp.push(_T // 2, (200.0, 0.0, 0.0))
    inp.push(_T // 2 + 10, (150.0, 0.0, 0.0))
    s, e = _periods(0, 1)  # mean ~75 > 50: the last value received
    assert np.array_equal(inp.period_rates(s, e, e[-1], fast_limit=50.0), [[150.0, 0.0, 0.0]])
    inp.push(_T + _T // 2, (10.0, 0.0, 0.0))  # (pushed in receive order, as the callback does)
    inp.push(2 * _T + _T // 2, (20.0, 0.0, 0.0))
    s, e = _periods(1, 2)  # 150 then 10: mean 80, the last value; then 10 .. 20: a mean within the limit
    w = inp.period_rates(s, e, e[-1], fast_limit=50.0)
    assert w[0, 0] == 10.0 and w[1, 0] == pytest.approx(15.0)


class _FailingRecorder:
    """A recorder whose disk fills after ``n_ok`` writes (ENOSPC), as a full SD card does."""

    def __init__(self, path, n_ok):
        self.path, self.n_ok, self.writes, self.closed_calls = path, n_ok, 0, 0

    def write(self, topic, data, log_ns, publish_time_ns=None):
        if self.writes >= self.n_ok:
            raise OSError(errno.ENOSPC, "No space left on device")
        self.writes += 1

    def maybe_flush(self):
        pass

    def flush(self):
        pass

    def close(self):
        self.closed_calls += 1


def test_a_failing_disk_stops_the_recording_and_counts_what_was_not_recorded(tmp_path):
    from ros_node.record_queue import RecordQueue

    fake = _FailingRecorder(tmp_path / "x.mcap", n_ok=30)
    q = RecordQueue(fake, "imu_link", period_s=0.005)
    stamps = list(range(1000, 1010))
    for _ in range(20):  # 20 ticks of 10 samples + internals: 1000 messages offered
        q.samples(stamps, [(0.1, 0.2, 0.3)] * 10, [[(0.0, 0.0, 0.0)] * 10] * 4)
    deadline = time.monotonic() + 5.0
    while q.failure is None and time.monotonic() < deadline:
        time.sleep(0.01)
    assert q.failure is not None and "errno 28" in q.failure
    q.samples(stamps, [(0.1, 0.2, 0.3)] * 10)  # after the failure: counted, never raised
    q.close()  # idempotent, never raises
    q.close()
    st = q.status
    assert st["state"] == "failed" and st["recorded"] == 30
    assert st["recorded"] + st["not_recorded"] == 1000 + 10
    assert fake.closed_calls >= 1


class _Node:
    """What NodeEnvironment and NodeAccelerometer use of the node: its clock and logger (no ROS)."""

    def __init__(self):
        self.now = 0
        self._env = None

    def _now_ns(self):
        return self.now

    def get_logger(self):
        return self

    def warn(self, *a, **k):
        pass


def _a(x, y, z):
    return (x, y, z)


def test_acceleration_truth_is_the_velocity_conserving_period_mean():
    """The accelerometer's truth (and the gyro's g input) per output period is the mean of the held
    acceleration input over the period, by the rate's own code (ros_node.environment): checked against
    the independent integral above, and the velocity change over the whole run is conserved."""
    from ros_node.accel import NodeAccelerometer, accel_base
    from ros_node.environment import NodeEnvironment

    node = _Node()
    env = node._env = NodeEnvironment(node, {"temperature_k": 300.0, "acceleration_input": "imu"})
    acc = NodeAccelerometer(node, {"accel_model": "passthrough", "acceleration_input": "imu", "input_type": "imu",
                                   "rate_hz": 400.0, "seed": 0}, accel_base(""))
    env.from_imu(_a(0.0, 0.0, 9.81), rx_ns=-1)  # before the first tick: the held value, nothing queued
    assert env.period_accel(2).tolist() == [[0.0, 0.0, 9.81]] * 2 and env.run_kwargs()["acceleration_m_s2"] == \
        (0.0, 0.0, 9.81)
    assert env.take_periods(*_periods(-1, 1), 0).tolist() == [[0.0, 0.0, 9.81]]  # the first tick: queued from here
    rng = np.random.default_rng(7)
    events = sorted((int(t), tuple(rng.normal(0, 3, 3))) for t in rng.uniform(0, 40 * _T, 90))
    held0 = (0.0, 0.0, 9.81)
    got, truth = [], []
    i = 0
    for k0, n in ((0, 1), (1, 4), (5, 1), (6, 20), (26, 14)):  # one-period ticks and catch-up batches
        s, e = _periods(k0, n)
        while i < len(events) and events[i][0] <= e[-1]:  # the inputs received before this tick
            env.from_imu(_a(*events[i][1]), rx_ns=events[i][0])
            i += 1
        got.append(env.take_periods(s, e, e[-1]).copy())
        assert np.array_equal(env.run_kwargs()["acceleration_m_s2"], got[-1])  # the gyro's g input
        truth += acc.measure(n)[1]  # the accelerometer's truth rows
    got = np.concatenate(got)
    assert np.array_equal(np.array(truth), got)
    held, rest = held0, events
    for k in range(40):
        want, held = _integral(rest, held, k * _T, (k + 1) * _T)
        rest = [(t, w) for t, w in rest if t > (k + 1) * _T]
        assert np.allclose(got[k], want / _T, rtol=0, atol=1e-12), k
    dv, _ = _integral(events, held0, 0, 40 * _T)  # velocity change over the run (m/s * ns)
    assert np.allclose(got.sum(0) * _T, dv, rtol=1e-12, atol=1e-6)
