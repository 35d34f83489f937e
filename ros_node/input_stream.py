r"""The node's input stream: accepted rates handed to the pacer's ticks without a lock.

Threading
---------
The node's input path validates a message and appends ``(rx_ns, rate)`` to a
``collections.deque``; the pacer's tick pops them. With the system clock both run in the pacer
thread (each tick first takes the messages the middleware queued, :mod:`ros_node.polled_input`);
with ``use_sim_time`` the input is an executor callback. ``deque.append`` and ``popleft`` are
atomic in CPython, so neither side ever waits for the other: a tick never waits for input, and
input never waits for a tick (measured in /diagnostics as ``queue wait``, the age of an input
when a tick took it, and the callback time).

Hold per output period
----------------------
The emulator holds one rate over each output period ``(t_{k-1}, t_k]`` (a zero-order hold). The
input is read as the piecewise-constant signal that takes each accepted value from the moment it
was received (node clock) until the next one. The physically right hold is that signal's mean
over the period,

.. math::

    \bar\Omega_k = \frac{1}{T} \int_{t_{k-1}}^{t_k} \Omega_{in}(t)\, dt ,

because it conserves the rotation angle ``int Omega dt`` over every period: the emulated device
turns through the same angle as the stream says the body did (a mid-period sample or the last
value would not, and at a stream faster than the output rate the last value aliases). With input
slower than the output rate most periods hold one value (``bar Omega = Omega_in``); with a 2 kHz
stream into a 400 Hz node each period averages its ~5 values, and the queue never grows beyond
one period's messages. An input received before ``t_{k-1}`` but not yet taken (a race with the
tick) counts from ``t_{k-1}``. A period that holds one value throughout (every input it took came
at or before its start) holds that value exactly: the mean is not recomputed as ``w T / T``, which
could round one ulp away, so a lock-step run feeds the emulator the very rates ``gyro-sim simulate``
does (:mod:`ros_node.lockstep`).

Beyond the emulator's fast range (``GyroEmulator.fast_rate_limit_rad_s``, where its rate series
ends: twice the measurement range for the default device) every new rate costs exact period maps
(milliseconds each), so a period whose mean lies beyond it holds the last value received instead:
the distinct rates are then the distinct inputs (cached), and the angle is conserved to within
one input interval. Within the range (every real body rate) the mean is exact.

The node's pacer emulates ahead of the stamps (``compute_ahead_s = a``, :mod:`ros_node.node`):
it passes the windows ``(t_{k-1} - a, t_k - a]``, each exactly one period long, so the hold above
is the mean of the input delayed by ``a``; the windows tile the time axis, and the angle is
conserved as before.
"""
from __future__ import annotations

from collections import deque

import numpy as np

__all__ = ["InputStream"]


class InputStream:
    """Accepted input rates, from the callback to the pacer (lock-free), averaged per output period.

    Parameters
    ----------
    held : sequence of float
        The rate held before any input (rad/s, 3 components).
    """

    def __init__(self, held=(0.0, 0.0, 0.0)):
        self._q: deque = deque()
        self.held = tuple(float(x) for x in held)  # pacer-owned from here on
        self._held_arr = np.array([self.held])
        #: (rx_ns, taken_ns) of the inputs the last :meth:`period_rates` took (latency figures)
        self.taken: list[tuple[int, int]] = []
        self.last_rx_ns: int | None = None

    # -- executor thread
    def push(self, rx_ns: int, rate) -> None:
        """Hand an accepted rate (rad/s, 3 floats) received at ``rx_ns`` (node clock) to the pacer."""
        self._q.append((rx_ns, rate))
        self.last_rx_ns = rx_ns

    @property
    def pending(self) -> int:
        """Inputs not yet taken by a tick."""
        return len(self._q)

    def clear(self) -> None:
        """Drop queued inputs (the pacer restarts)."""
        self._q.clear()

    def restart(self) -> None:
        """The node clock jumped back (pacer thread): inputs received "later" than the new clock would
        wait until it caught up, so the newest queued value becomes the held rate and the queue is emptied."""
        q = self._q
        if q:
            self.set_held(q[-1][1])
            q.clear()

    # -- pacer thread
    def period_rates(self, starts_ns, ends_ns, now_ns: int, fast_limit: float = float("inf")) -> np.ndarray:
        """Mean input rate over each period ``(starts_ns[j], ends_ns[j]]`` (ascending), ``(n, 3)`` rad/s.

        Takes (pops) every queued input received at or before the last period end; later ones stay
        for the next tick. ``now_ns`` stamps when they were taken (:attr:`taken`); a mean beyond
        ``fast_limit`` (rad/s) on any axis gives way to the last value received in the period.
        """
        q = self._q
        n = len(ends_ns)
        self.taken = []
        if not q or q[0][0] > ends_ns[-1]:  # nothing new within these periods: the held rate throughout
            return self._held_arr if n == 1 else np.repeat(self._held_arr, n, axis=0)
        out = np.empty((n, 3))
        held = self.held
        for j in range(n):
            a, b = starts_ns[j], ends_ns[j]
            if not q or q[0][0] > b:
                out[j] = held
                continue
            acc = [0.0, 0.0, 0.0]
            t = a
            while q and q[0][0] <= b:
                rx, w = q.popleft()
                self.taken.append((rx, now_ns))
                t1 = max(rx, a)
                dt = t1 - t
                if dt > 0:
                    acc[0] += held[0] * dt
                    acc[1] += held[1] * dt
                    acc[2] += held[2] * dt
                    t = t1
                held = w
            if t == a:  # one value over the whole period: that value, exactly (no rounding of w T / T)
                out[j] = held
                continue
            dt = b - t
            span = float(b - a)
            m = ((acc[0] + held[0] * dt) / span, (acc[1] + held[1] * dt) / span, (acc[2] + held[2] * dt) / span)
            out[j] = held if max(abs(m[0]), abs(m[1]), abs(m[2])) > fast_limit else m
        self.held = held
        self._held_arr = np.array([held])
        return out

    def set_held(self, rate) -> None:
        """Replace the held rate (pacer thread: e.g. clamped to a narrowed domain)."""
        self.held = tuple(float(x) for x in rate)
        self._held_arr = np.array([self.held])
