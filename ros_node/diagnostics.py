"""The node's ``/diagnostics``: gyroscope, real time and input status (a mixin of the node).

Status names are ``"<node>: gyroscope"``, ``"<node>: real time"``, ``"<node>: input"`` with
``<node>`` the node's fully qualified name without the leading ``/`` (``gyro_sim`` in the root
namespace, ``robot1/gyro_sim`` under ``__ns:=/robot1``); ``hardware_id`` is
``gyro_sim/<fully qualified name>``. ``/diagnostics`` is global by ROS convention, so several
nodes share it and these two fields tell them apart.
"""
from __future__ import annotations

import time
from collections import deque

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.serialization import serialize_message

from ros_node import recorder as R

_NS = 1_000_000_000
_OK, _WARN, _ERROR = 0, 1, 2  # DiagnosticStatus levels (the msg constants are bytes)


def stamp_ns(stamp) -> int:
    """A ``builtin_interfaces/Time`` as integer nanoseconds."""
    return int(stamp.sec) * _NS + int(stamp.nanosec)


def kv(key: str, value) -> KeyValue:
    """A diagnostics key/value; floats to 6 significant digits."""
    if isinstance(value, float):
        value = f"{value:.6g}"
    return KeyValue(key=key, value=str(value))


class DiagnosticsMixin:
    """Builds and publishes the node's /diagnostics (uses the node's state, counters and window)."""

    def _status_prefix(self) -> str:
        return self.get_fully_qualified_name().lstrip("/")

    def build_diagnostics(self, counters: dict | None = None, window: dict | None = None) -> DiagnosticArray:
        """The /diagnostics message of a window: ``counters`` and ``window`` as taken by
        :meth:`_take_window` (default: the live ones; reads state only, see :meth:`_end_window`)."""
        c = self.counters if counters is None else counters
        w = self._window if window is None else window
        now = self.get_clock().now()
        arr = DiagnosticArray()
        arr.header.stamp = now.to_msg()
        hw = f"gyro_sim/{self.get_fully_qualified_name()}"
        arr.status = [self._device_status(hw), self._realtime_status(hw, c, w),
                      self._input_status(now, hw, c, w, kv)]
        if self._recorder is not None:
            arr.status.append(self._recording_status(hw))
        if getattr(self, "_accel", None) is not None and self._accel.enabled:  # accel_model (ros_node.accel)
            arr.status.append(self._accel.status(f"{self._status_prefix()}: accelerometer", hw))
        return arr

    def _take_window(self) -> tuple[dict, dict]:
        """Under the lock: a copy of the counters and the window that ends now (a new one starts).

        What the pacer writes (counters, the window's figures and deques) is then read outside the
        lock: building the message (~1 ms of Python, 4 ms on a loaded machine) no longer holds up a tick.
        """
        counters, window = dict(self.counters), self._window
        window["t1_ns"] = time.monotonic_ns()
        self._end_window()
        return counters, window

    def _end_window(self) -> None:
        """Start a new diagnostics window: the per-window counters return to zero."""
        self._window = dict(max_lag_ns=0, late_ticks=0, published=0, max_batch=0, resets=0, out_of_domain=0,
                            inputs=0, input_deferred=0, late_computes=0, cb_max_ns=0, qwait_max_ns=0,
                            lock_wait_max_ns=0,
                            latency=deque(maxlen=8192), delays=deque(maxlen=8192), t0_ns=time.monotonic_ns())

    def _device_status(self, hw: str) -> DiagnosticStatus:
        """The gyroscope part: drive loop, quadrature, saturation per axis, and the device figures."""
        st = DiagnosticStatus(name=f"{self._status_prefix()}: gyroscope", hardware_id=hw)
        out = self._last_out
        level, msgs = _OK, []
        if out is not None:
            amp, freq = out.drive_amplitude_m[-1], out.drive_frequency_hz[-1]
            locked, quad = out.locked[-1], out.quadrature_rad_s[-1]
            sat = out.saturated.any(axis=0)
            for i, a in enumerate("xyz" if self._n_axes == 3 else "x"):
                st.values += [
                    kv(f"{a}: drive amplitude [m]", float(amp[i])),
                    kv(f"{a}: drive frequency [Hz]", float(freq[i])),
                    kv(f"{a}: locked", bool(locked[i])),
                    kv(f"{a}: quadrature [rad/s]", float(quad[i])),
                    kv(f"{a}: saturated", bool(sat[i])),
                ]
            if not np.all(locked):
                level, msgs = _ERROR, msgs + ["drive loop not locked"]
            if np.any(sat):
                level = max(level, _WARN)
                msgs.append("output saturated")
        else:
            level, msgs = _WARN, ["no sample yet"]
        figs = self._figures
        st.values += [kv("pull-in margin [-]", float(np.min(figs["pull_in_margin"]))),
                      kv("bandwidth_hz", float(np.min(figs["bandwidth_hz"]))),
                      kv("v_dc [V]", float(self._config.v_dc_v)),
                      kv("v_dc drive [V]", float(self._config.drive_bias_v)),
                      kv("v_dc sense [V]", float(self._config.sense_bias_v)),
                      kv("mode split [Hz]", float(np.mean(figs["mode_split_hz"]))),
                      kv("quality_factor [-]", float(self._config.quality_factor))]
        st.values += [kv(k, v) for k, v in self._env.status_values(self._emu)]  # temperature, f, Q (environment)
        loops = getattr(self._emu, "_loops", None)  # mode matching / quadrature nulling (issue 18)
        if loops is not None:
            vals = loops.status_values()
            st.values += [kv(k, v) for k, v in vals.items()]
            if "False" in (vals.get("mode_match_locked"), vals.get("quadrature_locked")):
                level = max(level, _WARN)
                msgs.append("control loop not locked")
        ftr = getattr(self._emu, "_ftr", None)  # force-to-rebalance sense (issue 18)
        if ftr is not None:
            st.values += [kv(k, v) for k, v in ftr.status_values(self._emu).items()]
        st.level, st.message = bytes([level]), ", ".join(msgs) or "ok"
        return st

    def _realtime_status(self, hw: str, c: dict, w: dict) -> DiagnosticStatus:
        """The real-time part: published samples, lag, late ticks, drops, errors, resets and timing."""
        rt = DiagnosticStatus(name=f"{self._status_prefix()}: real time", hardware_id=hw)
        v = self._values
        rt.values = [
            kv("rate [Hz]", self._rate_hz),
            kv("node-time rate [Hz]", self._rate_hz * (1.0 + v["sample_clock_ppm"] * 1e-6)),
            kv("sample clock offset [ppm]", float(v["sample_clock_ppm"])),
            kv("stamp source", v["stamp_source"]),
            kv("publish batch", v["publish_batch"]),
            kv("published", c["published"] - (self._stage.queued if self._stage is not None else 0)),
            kv("published in window", w["published"]),
            kv("queued", 0 if self._stage is None else self._stage.queued),
            kv("lag [s]", self._lag_ns / _NS),
            kv("max lag in window [s]", w["max_lag_ns"] / _NS),
            kv("late ticks", c["late_ticks"]),
            kv("late ticks in window", w["late_ticks"]),
            kv("compute ahead [s]", self._lead_ns / _NS),
            kv("computed after the stamp in window", w["late_computes"]),
            kv("max batch in window", w["max_batch"]),
            kv("ticks", c["ticks"]),
            kv("dropped samples", c["dropped_samples"]),
            kv("skipped while inactive", c["skipped_inactive"]),
            kv("clock resets", c["clock_resets"]),
            kv("errors", c["errors"]),
            kv("emulator resets", c["emulator_resets"]),
            kv("emulator resets in window", w["resets"]),
            kv("lock wait max [s]", w["lock_wait_max_ns"] / _NS),
        ]
        level, msg = _OK, "ok"
        if w["resets"]:
            level, msg = _ERROR, f"emulator reset ({c['emulator_resets']} so far): state was not finite"
        elif c["errors"]:
            level, msg = _ERROR, "tick errors"
        elif w["max_lag_ns"] > v["max_catchup_s"] * _NS:
            level, msg = _WARN, "falling behind"
        rt.level, rt.message = bytes([level]), msg
        return rt

    def _input_status(self, now, hw: str, c: dict, w: dict, kv) -> DiagnosticStatus:
        """The input part of /diagnostics: counts, age, policies, the validity domain."""
        inp = DiagnosticStatus(name=f"{self._status_prefix()}: input", hardware_id=hw)
        age = (None if self._last_input_rx_ns is None
               else (now.nanoseconds - self._last_input_rx_ns) / _NS)
        stale = age is None or age > self._values["input_timeout_s"]
        rejected = c["rejected_non_finite"] + c["rejected_out_of_order"] + c["rejected_other"]
        inp.values = [
            kv("topic", self.resolve_topic_name(self._input_topic)),
            kv("type", self._input_class.__name__),
            kv("accepted", c["inputs_accepted"]),
            kv("rejected", rejected),
            kv("rejected non-finite", c["rejected_non_finite"]),
            kv("rejected out-of-order", c["rejected_out_of_order"]),
            kv("rejected other", c["rejected_other"]),
            kv("out of domain", c["out_of_domain"]),
            kv("out of domain in window", w["out_of_domain"]),
            kv("input limit policy", self._values["input_limit_policy"]),
            kv("rate limit [rad/s]", " ".join(f"{x:.6g}" for x in self._rate_limits()[:self._n_axes])),
            kv("age [s]", "none" if age is None else f"{age:.6g}"),
            kv("stale", stale),
            kv("stale policy", self._values["stale_policy"]),
            kv("commanded rate [rad/s]", " ".join(f"{x:.6g}" for x in self._omega_cmd)),
            *self._stream_figures(w),
            kv("input deferred ticks", c["input_deferred_ticks"]),
            kv("parameter changes accepted", c["param_changes_accepted"]),
            kv("parameter changes rejected", c["param_changes_rejected"]),
        ]
        if stale:
            inp.level = bytes([_WARN])
            inp.message = ("no input yet" if age is None else f"stale ({age:.3g} s old), "
                           f"policy {self._values['stale_policy']}")
        elif w["out_of_domain"]:
            inp.level = bytes([_WARN])
            inp.message = (f"{w['out_of_domain']} commands outside the validity domain in this window "
                           f"({c['out_of_domain']} in all, policy {self._values['input_limit_policy']})")
        elif rejected:
            inp.level, inp.message = bytes([_OK]), f"{rejected} inputs rejected"
        else:
            inp.level, inp.message = bytes([_OK]), "ok"
        return inp

    def _recording_status(self, hw: str) -> DiagnosticStatus:
        """The recording part: OK while recording, ERROR after a write failure, WARN after a low-disk stop."""
        st = DiagnosticStatus(name=f"{self._status_prefix()}: recording", hardware_id=hw)
        rs = self._recorder.status
        st.values = [kv("state", rs["state"]), kv("path", rs["path"]), kv("bytes", rs["bytes"]),
                     kv("messages recorded", rs["recorded"]), kv("messages not recorded", rs["not_recorded"]),
                     kv("queued", rs["queued"]), kv("reason", rs["reason"] or "none")]
        if rs["state"] == "failed":
            level, msg = _ERROR, f"recording failed: {rs['reason']} ({rs['not_recorded']} messages not recorded)"
        elif rs["state"] == "stopped":
            level, msg = _WARN, rs["reason"]
        elif rs["not_recorded"]:
            level, msg = _WARN, f"{rs['not_recorded']} messages not recorded (queue full)"
        else:
            level, msg = _OK, "recording"
        st.level, st.message = bytes([level]), msg
        return st

    def _stream_figures(self, w: dict) -> list:
        """Input stream figures of the window: rate, input-to-publish latency, queue and callback times."""
        span = max(w.get("t1_ns", time.monotonic_ns()) - w["t0_ns"], 1) / _NS
        lat = np.fromiter(w["latency"], dtype=float, count=len(w["latency"])) / _NS
        dly = np.fromiter(w["delays"], dtype=float, count=len(w["delays"])) / _NS
        return [
            kv("input rate [Hz]", w["inputs"] / span),
            kv("latency mean [s]", float(lat.mean()) if lat.size else "none"),
            kv("latency p99 [s]", float(np.percentile(lat, 99)) if lat.size else "none"),
            kv("queue wait max [s]", w["qwait_max_ns"] / _NS),
            kv("callback time max [s]", w["cb_max_ns"] / _NS),
            kv("receive delay p99 [s]", float(np.percentile(dly, 99)) if dly.size else "none"),
            kv("queued inputs", self._input.pending),
            kv("input deferred ticks in window", w["input_deferred"]),
        ]

    def _publish_diagnostics(self) -> None:
        try:
            with self._lock:  # only the snapshot: the message is built outside (the pacer goes on)
                counters, window = self._take_window()
            arr = self.build_diagnostics(counters, window)
            self._diag_pub.publish(arr)
            if self._recorder is not None:  # queued: the writer thread writes it (never this thread)
                self._recorder.write(R.DIAGNOSTICS_TOPIC, serialize_message(arr), stamp_ns(arr.header.stamp))
                self._recorder.flush()
        except Exception as exc:
            self.counters["errors"] += 1
            self.get_logger().error(f"diagnostics failed: {exc!r}", throttle_duration_sec=5.0)
