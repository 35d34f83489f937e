"""The node's pacer: the sample grid on the node clock and the ticks that emulate and publish on it.

:class:`PacerMixin` is the real-time part of :class:`ros_node.node.GyroSimNode` (the module
docstring there, *Timing* and *Threading*, is the reference). With the system clock a pacer thread
wakes ``compute_ahead_s`` (``a``, at most half a period) before each grid point
``t_k = t_0 + k num // den`` (integer ns, :func:`ros_node.timing.grid_fraction`), emulates every
sample whose input window ``(t_{k-1} - a, t_k - a]`` has closed (:meth:`PacerMixin._tick_impl`),
sleeps to the last one's ``t_k`` and publishes them (:meth:`PacerMixin._publish_deferred`); with
``use_sim_time`` an rclpy timer on the ROS clock runs :meth:`PacerMixin._tick`, which emulates and
publishes at once (``a = 0``), as the non-ideal output stage's pacer
(:meth:`PacerMixin._pace_staged`, :mod:`ros_node.timing`) does.

The host class provides the input (``_take_inputs``: the queued messages, taken at the start of
each tick from the pacer's own subscription, :mod:`ros_node.polled_input`), the emulator call
(``_run_emulator``), the per-period input hold (``_period_rates``), the publishing (``_emit``,
``_publish_batch``, ``_release``), the lock, the counters and the diagnostics window.
"""
from __future__ import annotations

import threading
import time

_NS = 1_000_000_000

__all__ = ["PacerMixin"]


class PacerMixin:
    """Sample grid, ticks and pacing threads of the node (see the module docstring)."""

    def _grid(self, k: int) -> int:
        return self._t0_ns + (k * self._grid_num // self._grid_den)

    def _tick(self) -> None:
        try:
            t0 = time.perf_counter_ns()
            with self._lock:
                wait = time.perf_counter_ns() - t0
                if wait > self._window["lock_wait_max_ns"]:
                    self._window["lock_wait_max_ns"] = wait
                if self._poll is not None:  # the inputs queued since the last tick (ros_node.polled_input)
                    self._take_inputs()
                self._tick_impl()
        except Exception as exc:  # keep publishing whatever happens
            self.counters["errors"] += 1
            self.get_logger().error(f"tick failed: {exc!r}", throttle_duration_sec=2.0)

    def _pace(self) -> None:
        """Pacer thread: wake ``compute_ahead_s`` before each grid point, emulate, sleep to the grid
        point and publish (the emulation time is off the publish instant; module docstring, Timing)."""
        lead = self._lead_ns
        while not self._stop.is_set():
            if self._t0_ns is not None:
                wait_ns = self._grid(self._k + 1) - lead - self._now_ns()
                if wait_ns > 0:
                    self._stop.wait(wait_ns / _NS)
                    continue
            self._tick()
            d = self._deferred
            if d is not None:
                wait_ns = d[0][-1] - self._now_ns()
                if wait_ns > 0:
                    self._stop.wait(wait_ns / _NS)
                else:
                    self._window["late_computes"] += 1
                self._publish_deferred()
            if self._t0_ns is None:
                self._stop.wait(0.001)

    def _publish_deferred(self) -> None:
        """Publish the samples the last tick emulated ahead of their stamps (pacer thread)."""
        try:
            with self._lock:
                d, self._deferred = self._deferred, None
                if d is None:
                    return
                if not getattr(self, "_active", True):  # a managed node deactivated meanwhile
                    self.counters["skipped_inactive"] += len(d[0])
                    return
                self._publish_batch(d[0], d[1], d[2])
                self._published(d[0], d[3])
        except Exception as exc:  # keep publishing whatever happens
            self.counters["errors"] += 1
            self.get_logger().error(f"publish failed: {exc!r}", throttle_duration_sec=2.0)

    def stop_pacing(self) -> None:
        self._stop.set()
        if self._pacer is not None and self._pacer is not threading.current_thread():
            self._pacer.join(timeout=2.0)

    def _now_ns(self) -> int:
        """Node clock (ns): the system clock directly unless ``use_sim_time`` (same value, no Time object)."""
        return self.get_clock().now().nanoseconds if self._sim_time else time.time_ns()

    def _restart_grid_if_needed(self, now: int) -> bool:
        """Start the grid at ``now`` (first tick, or the node clock jumped back); True if it did."""
        if self._t0_ns is None or now < self._grid(self._k) - _NS // 10:
            self._restart_grid(now)
            return True
        return False

    def _restart_grid(self, now: int) -> None:
        if self._t0_ns is not None:
            self.counters["clock_resets"] += 1
            self.get_logger().warn("node clock jumped back: sample grid restarted")
            if self._stage is not None:
                self._stage.drop_all()
            self._input.restart()  # inputs stamped by the old clock would otherwise wait for it
            self._env.restart_holds()
        self._t0_ns, self._k = now, 0

    def _last_due(self, now: int) -> int:
        """Index of the last grid point at or before ``now`` (not before the last emulated one).

        :meth:`_tick_impl` has this search inlined (the hot path); this is for the inactive path.
        """
        k_last = self._k + int((now - self._grid(self._k)) // self._period_ns)
        while self._grid(k_last + 1) <= now:
            k_last += 1
        while k_last > self._k and self._grid(k_last) > now:
            k_last -= 1
        return k_last

    def _tick_impl(self) -> None:
        now = self._now_ns()
        if now <= 0:  # use_sim_time and no /clock yet
            return
        self.counters["ticks"] += 1
        if self._t0_ns is None or now < self._grid(self._k) - _NS // 10:
            self._restart_grid(now)
            return
        lead = self._lead_ns
        cut = now + lead  # the samples whose input window (t_{k-1} - lead, t_k - lead] has closed
        k_last = self._k + int((cut - self._grid(self._k)) // self._period_ns)
        while self._grid(k_last + 1) <= cut:
            k_last += 1
        while k_last > self._k and self._grid(k_last) > cut:
            k_last -= 1
        n = k_last - self._k
        if n <= 0:
            self.counters["idle_ticks"] += 1
            return
        max_n = max(1, int(self._values["max_catchup_s"] * self._rate_hz))
        if n > max_n:  # too far behind: skip ahead, publish only the newest sample
            dropped = n - 1
            self.counters["dropped_samples"] += dropped
            self.get_logger().warn(
                f"{(now - self._grid(self._k)) / _NS:.3f} s behind (> max_catchup_s): skipped "
                f"{dropped} samples ({self.counters['dropped_samples']} so far)",
                throttle_duration_sec=2.0)
            self._k = k_last - 1
            n = 1
        if n > 1:
            self.counters["late_ticks"] += 1
            self._window["late_ticks"] += 1
        grid = [self._grid(k) for k in range(self._k, k_last + 1)]  # period starts, then ends
        stamps = grid[1:]
        cuts = [g - lead for g in grid] if lead else grid  # the input windows
        w = self._period_rates(cuts[:-1], cuts[1:], now)  # (n, 3)
        out = self._run_emulator(w if self._n_axes == 3 else w[:, :1])
        self._k = k_last
        self._last_out = out
        if lead:  # published by the pacer at stamps[-1] (_publish_deferred)
            self._deferred = (stamps, out, w, self._input.taken)
            return
        self._emit(stamps, out, w)  # _publish_batch, or _stage_batch for a non-ideal output stage
        self._published(stamps, self._input.taken)

    def _published(self, stamps, taken) -> None:
        """Counters and window figures of one published batch (latency of the inputs it took, lag)."""
        if taken:
            self._input_latency(taken)
        n = len(stamps)
        self.counters["published"] += n
        self._window["published"] += n
        self._window["max_batch"] = max(self._window["max_batch"], n)
        lag = self._now_ns() - stamps[-1]
        self._lag_ns = lag
        self._window["max_lag_ns"] = max(self._window["max_lag_ns"], lag)

    def _input_latency(self, taken) -> None:
        """Window figures of the inputs this tick took: queue wait (receive -> tick), latency (receive -> publish)."""
        pub = self._now_ns()
        w = self._window
        lat = w["latency"]
        for rx, tk in taken:
            lat.append(pub - rx)
            if tk - rx > w["qwait_max_ns"]:
                w["qwait_max_ns"] = tk - rx

    # -- the non-ideal output stage (stamp_source receive_time, publish_batch > 1: ros_node.timing)
    def _tick_staged(self) -> None:
        try:
            with self._lock:
                if self._poll is not None:
                    self._take_inputs()
                self._tick_impl()
                if self._stage is not None:
                    self._release(self._stage.due(self._now_ns()))
        except Exception as exc:  # keep publishing whatever happens
            self.counters["errors"] += 1
            self.get_logger().error(f"tick failed: {exc!r}", throttle_duration_sec=2.0)

    def _pace_staged(self) -> None:
        """Pacer thread of the output stage: wake at the next grid point or the next release."""
        while not self._stop.is_set():
            if self._t0_ns is not None and self._stage is not None:
                due = self._grid(self._k + 1)
                nxt = self._stage.next_release_ns()
                if nxt is not None and nxt < due:
                    due = nxt
                wait_ns = due - self._now_ns()
                if wait_ns > 0:
                    self._stop.wait(wait_ns / _NS)
                    continue
            self._tick_staged()
            if self._t0_ns is None:
                self._stop.wait(0.001)
