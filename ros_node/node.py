"""``gyro_sim`` ROS 2 node: commanded angular rate in, emulated ``sensor_msgs/Imu`` out.

Run it as ``ros2 run gyro_sim node`` (or ``gyro-sim-node``), e.g.::

    ros2 run gyro_sim node --ros-args --params-file share/gyro_sim/config/gyro_sim.params.yaml \
        -p rate_hz:=1000.0 -p record:=true

Interface
---------
Subscribes ``angular_rate_cmd`` (geometry_msgs/Vector3Stamped, rad/s, body frame), or
with ``input_type:=imu`` a ground-truth ``imu_truth`` (sensor_msgs/Imu); ``input_topic``
renames either. Both best effort (like ``qos_profile_sensor_data``: receives from reliable and
best-effort publishers), keep-last 1000 (the messages that may wait for one tick; 100 with
``use_sim_time``, where the executor takes each at once). The last accepted rate is held until the next
command. Rejected (counted, throttled warning, never fatal): non-finite values and a
stamp older than the last accepted one (a zero stamp means "unstamped" and is not
ordered). A finite command beyond the emulator's validity domain (``rate_limit_rad_s`` in its
figures, derived in :mod:`gyro_sim.emulator.domain`) never reaches the core:
``input_limit_policy=clamp`` (default) clamps each such axis to the domain edge, ``reject`` drops the
command and holds the last valid rate; either way it is counted (``out of domain``, WARN in
/diagnostics) with a throttled warning. A command older than ``input_timeout_s`` (by receive time on the node clock)
is *stale*: flagged in /diagnostics; ``stale_policy=hold`` keeps the last rate,
``stale_policy=zero`` emulates a true rate of zero until a new command arrives.

Publishes ``imu`` (sensor_msgs/Imu, ``qos_profile_sensor_data``) at ``rate_hz`` and
``/diagnostics`` (diagnostic_msgs/DiagnosticArray, every ``diagnostics_period_s``).

Timing
------
Output samples live on a fixed grid of the node clock, ``t_k = t_0 + k / rate_hz``
(integer nanoseconds, no accumulated rounding). A pacer thread wakes ``compute_ahead_s`` (``a``,
at most half a period) before each grid point, emulates every sample whose input window
``(t_{k-1} - a, t_k - a]`` has closed, sleeps to the last one's ``t_k`` and publishes them in one
batch, each stamped with its own ``t_k`` (the end of the output period it represents). So the
emulation time is not on the publish instant: ``/imu`` leaves at the grid point with the timing of
a bare publisher, and the input reaches the output ``a`` later than it would if the node
emulated at the grid point (a fixed delay; the windows still tile the time axis, so the hold
conserves the angle, :mod:`ros_node.input_stream`). A tick whose emulation ends after its stamp
is counted in /diagnostics (``computed after the stamp``): raise ``compute_ahead_s`` on a slow
machine. With ``use_sim_time`` an rclpy timer on the ROS clock drives the ticks instead and each
emulates and publishes at once (``a = 0``), as does the non-ideal output stage below. A tick
that had to publish more than one sample is a *late tick*. If the node is behind by more than ``max_catchup_s`` it skips
ahead to ``now`` (the skipped samples are counted as dropped, with a warning), so lag
never builds up. If the emulator ever fails or its output is not finite (it should not: inputs are
kept inside its domain), the node rebuilds it on the same sample grid, counts an *emulator reset*
(ERROR in /diagnostics for that window) and goes on publishing: ``/imu`` never stops while the
process lives. ``use_sim_time`` is honoured: with it the grid follows ``/clock``
(nothing is published before the first ``/clock``; a clock jump back restarts the grid).
A non-ideal sensor (``sample_clock_ppm``, ``stamp_source:=receive_time``, ``publish_batch`` > 1)
scales the grid, stamps and holds samples and bursts them: see :mod:`ros_node.timing`. With
``lifecycle:=true`` the node is a managed node: see :mod:`ros_node.lifecycle`.

Threading
---------
Three threads, none of which waits for another's work:

* the **pacer** takes the input, emulates and publishes. At the start of each tick it takes every
  input message queued since the last one from its own subscription (outside the executor, raw,
  the two fields it needs read from the bytes, each with the middleware's receive time:
  :mod:`ros_node.polled_input`), validates them and appends the accepted rates to the input
  stream (:mod:`ros_node.input_stream`), which holds, over each output period, the mean of the
  input over that period (the angle-conserving hold); so a stream faster than the output rate
  never backs up a queue. A tick spends at most ``INPUT_BUDGET`` (a quarter) of a period on
  input; a flood beyond that waits for the next tick (counted). Input never waits for a tick:
  the middleware's own thread receives and timestamps it; a tick never waits for input.
* the **executor** (main thread) runs parameter changes, /diagnostics, the environment inputs
  and the lifecycle services; it has no work per input message. With ``use_sim_time`` it also
  runs the ticks (an rclpy timer on the ROS clock) and the input is an ordinary callback that
  appends to the same stream (a lock-step harness acknowledges each input, :mod:`ros_node.lockstep`).
* the **recorder** (with ``record``) drains a bounded queue into the MCAP file
  (:mod:`ros_node.record_queue`): a slow or failing disk never delays a tick; an overflow drops
  recorded messages (counted), never ``/imu`` samples.
  Before any thread starts, ``main`` sets two glibc malloc options (:mod:`ros_node.heap`): what
  these threads allocate and free on each other's behalf then grows the heap a third as fast.

``_lock`` is held by a tick while it runs and, briefly, by a parameter change (to swap in the
emulator it built outside the lock), by the lifecycle transitions and by /diagnostics (to copy
the counters and start a new window; the message, ~1 ms of Python, is built outside it): these are
its only users. /diagnostics reports the input rate, the input-to-publish latency (mean and p99),
the queue wait (receive to tick), the ticks that left input queued and the pacer's lock wait, so
an overloaded node says so.

Topics are relative (``imu``, ``angular_rate_cmd``): ``-r __ns:=/robot1`` moves them to
``/robot1/...``; ``/diagnostics`` stays global, its status names and hardware_id carry the
node's name (:mod:`ros_node.diagnostics`). A recording keeps the node's fixed topic names
(``/imu``, ``/gyro_sim/true_rate``, ...), one file per node, the node's name in its metadata.

Parameters: see :mod:`ros_node.params` (one table) and ``config/gyro_sim.params.yaml``.
A runtime change is validated by the core (e.g. V_DC at or beyond pull-in, Q <= 0 are
rejected with the core's reason); an accepted one rebuilds the emulator in place, the
sample grid (time base) is kept.
"""
from __future__ import annotations

import math
import os
import signal
import sys
import threading
import time

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Vector3Stamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.serialization import serialize_message
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import Imu

import gyro_sim
from gyro_sim.emulator import EmulatorConfig, GyroEmulator
from gyro_sim.emulator.figures import angular_velocity_covariance
from ros_node import params as P
from ros_node import recorder as R
from ros_node import timing as T
from ros_node.accel import NodeAccelerometer, accel_base, publish_with_accel
from ros_node.diagnostics import DiagnosticsMixin
from ros_node.diagnostics import stamp_ns as _stamp_ns
from ros_node.environment import NodeEnvironment
from ros_node.heap import tune_heap
from ros_node.input_stream import InputStream
from ros_node.lockstep import InputAck
from ros_node.pacer import PacerMixin
from ros_node.polled_input import DEPTH, PolledInput, decode_input, fields_of
from ros_node.recording import RecordingMixin

#: input subscription: best effort like ``qos_profile_sensor_data`` (so both reliable and best-effort
#: publishers are received) but keep-last 100 instead of 5, so that a burst of commands arriving
#: while the executor is busy is queued rather than dropped (every rejection is then counted)
_INPUT_QOS = QoSProfile(reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST, depth=100,
                        durability=qos_profile_sensor_data.durability)

#: the same, deeper, for the input the pacer takes at each tick (ros_node.polled_input.DEPTH)
_POLLED_QOS = QoSProfile(reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST, depth=DEPTH,
                         durability=qos_profile_sensor_data.durability)

#: the share of an output period a tick may spend taking queued input (the rest waits for the next tick)
INPUT_BUDGET = 0.25
#: at most one warning about rejected input per kind in this period [s] (each rejection is counted)
_INPUT_WARN_PERIOD_S = 2.0

NODE_NAME = "gyro_sim"
_NS = 1_000_000_000


class GyroSimNode(PacerMixin, RecordingMixin, DiagnosticsMixin, Node):
    """The emulated gyroscope. All physics lives in :class:`gyro_sim.emulator.GyroEmulator`.

    Construction declares and checks the parameters (type, range, choices) and, unless the class
    is managed (:class:`ros_node.lifecycle.ManagedGyroSimNode`), runs :meth:`_setup`: emulator,
    publishers, input, recording, pacing. :meth:`_teardown` undoes it.
    """

    #: managed (lifecycle) subclass: :meth:`_setup` runs on configure, not at construction
    MANAGED = False

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self._declare_parameters()
        self._lock = threading.RLock()  # pacer thread vs executor callbacks
        self._emu = self._recorder = self._pacer = self._timer = self._diag_timer = None
        self._imu_pub = self._diag_pub = self._sub = self._poll = self._stage = self._ack = None
        self._stop = threading.Event()
        self._builds = 0
        self.counters = dict(
            published=0, ticks=0, late_ticks=0, idle_ticks=0, dropped_samples=0, clock_resets=0,
            skipped_inactive=0, inputs_accepted=0, rejected_non_finite=0, rejected_out_of_order=0,
            rejected_other=0, out_of_domain=0, emulator_resets=0, input_deferred_ticks=0,
            param_changes_accepted=0, param_changes_rejected=0, errors=0,
        )
        self.add_on_set_parameters_callback(self._on_set_parameters)
        if not self.MANAGED:
            self._setup()

    def _declare_parameters(self) -> None:
        """Declare every row of :data:`ros_node.params.PARAMETERS`; table checks (ValueError: bad start)."""
        self._specs = list(P.PARAMETERS)
        self._spec_by_name = {s.name: s for s in self._specs}
        preset = self._spec_by_name["device_preset"]
        self.declare_parameter(preset.name, preset.default, P.descriptor(preset))
        self._base = base = _base_config(self.get_parameter(preset.name).value)  # the other defaults
        self._accel_base = accel_base(self.get_parameter(preset.name).value)  # accel.* defaults (ros_node.accel)
        for spec in self._specs:
            if spec is not preset:
                self.declare_parameter(spec.name, P.default_value(spec, base, self._accel_base), P.descriptor(spec))
        self._values = {s.name: P.normalize(s, self.get_parameter(s.name).value) for s in self._specs}
        for spec in self._specs:  # choices are not checked by rclpy
            P.check_value(spec, self._values[spec.name])
        self._sim_time = bool(self.get_parameter("use_sim_time").value)

    def _setup(self) -> None:
        """Build the emulator and every entity; ValueError (the core's reason) on a bad configuration."""
        self._config = P.build_config(self._values, self._base, self._specs)  # ValueError: bad params
        try:
            self._emu = self._make_emulator(self._config, self._values["seed"])
        except ValueError as exc:  # e.g. pull-in: named as the user set it
            raise ValueError(P.user_error_text(exc, self._values, self._specs)) from None
        v = self._values
        # state
        self._n_axes = self._config.n_axes
        self._rate_hz = float(v["rate_hz"])
        # the node-time sample grid, exact in integers: grid(k) = t0 + k * num // den (ros_node.timing)
        self._grid_num, self._grid_den = T.grid_fraction(self._rate_hz, float(v["sample_clock_ppm"]))
        self._period_ns = self._grid_num / self._grid_den
        self._input_budget_ns = int(INPUT_BUDGET * self._period_ns)
        self._omega_cmd = (0.0, 0.0, 0.0)  # the last accepted command (diagnostics)
        self._input = InputStream()
        self._input_warned: dict[str, float] = {}  # kind -> monotonic time of its last warning
        self._clip_emu = self._emu  # the emulator whose domain the held rate was clamped to
        self._last_input_stamp_ns: int | None = None
        self._last_input_rx_ns: int | None = None
        self._t0_ns: int | None = None
        self._k = 0  # index of the last emulated sample
        self._last_out = None
        self._stop = threading.Event()
        self._end_window()
        self._lag_ns = 0
        self._stale = True
        ideal = T.is_ideal(v)
        self._stage = None if ideal else T.OutputStage(v["stamp_source"], v["latency_s"], v["latency_jitter_s"],
                                                       v["publish_batch"], v["seed"])
        # outputs
        self._imu_pub = self.create_publisher(Imu, "imu", qos_profile_sensor_data)
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self._imu_msg = Imu()
        self._imu_msg.orientation_covariance[0] = -1.0
        self._accel = NodeAccelerometer(self, v, self._accel_base, self._specs)  # accel_model (ros_node.accel)
        self._imu_msg.linear_acceleration_covariance = self._accel.covariance()
        self._update_static_fields()
        # input
        input_type = v["input_type"]
        self._input_class = Imu if input_type == "imu" else Vector3Stamped
        topic = v["input_topic"] or ("imu_truth" if input_type == "imu" else "angular_rate_cmd")
        self._input_topic = topic
        if v["record"]:
            self._recorder = self._open_recorder()
        if self._sim_time:  # ticks in the executor: the input is an executor callback (lock-step acks)
            self._sub = self.create_subscription(self._input_class, topic, self._on_input, _INPUT_QOS,
                                                 raw=self._recorder is not None)
        else:  # a pacer thread: it takes the queued inputs at each tick (ros_node.polled_input)
            self._poll = PolledInput(self, self._input_class, topic, _POLLED_QOS)
        self._ack = InputAck.create(self)  # use_sim_time only: lock-step harnesses (ros_node.lockstep)
        self._env = NodeEnvironment(self, v)  # temperature and acceleration inputs (ros_node.environment)
        # Pacing: with the system clock a dedicated thread sleeps to each grid point (no
        # executor overhead per sample); with use_sim_time an rclpy timer on the ROS clock
        # (it fires as /clock advances). A non-ideal output stage also wakes for its releases.
        # the ideal pacer emulates each sample compute_ahead_s before its stamp (at most half a period)
        self._deferred = None
        self._lead_ns = (min(int(round(v["compute_ahead_s"] * _NS)), int(self._period_ns // 2))
                         if ideal and not self._sim_time else 0)
        tick = self._tick if ideal else self._tick_staged
        self._emit = self._publish_batch if ideal else self._stage_batch
        if self._sim_time:
            self._timer = self.create_timer(1.0 / self._rate_hz, tick)
        else:
            self._pacer = threading.Thread(target=self._pace if ideal else self._pace_staged,
                                           name="gyro_sim_pacer", daemon=True)
            self._pacer.start()
        self._diag_timer = self.create_timer(v["diagnostics_period_s"], self._publish_diagnostics)
        self.get_logger().info(
            f"gyro_sim {gyro_sim.__version__}: {self._n_axes} axes at {self._rate_hz:g} Hz, "
            f"input {self._input_class.__name__} on '{self.resolve_topic_name(topic)}', "
            f"output on '{self.resolve_topic_name('imu')}'"
            + ("" if ideal else f", stamps {v['stamp_source']}, bursts of {v['publish_batch']}")
            + (f", sample clock {v['sample_clock_ppm']:+g} ppm" if v["sample_clock_ppm"] else "")
            + (f", recording to {self._recorder.path}" if self._recorder else "")
        )

    def _teardown(self) -> None:
        """Stop pacing, finalise the recording, destroy the entities, drop the emulator. Idempotent."""
        self.close()
        if getattr(self, "_env", None) is not None:
            self._env.destroy()
            self._env = None
        for name, destroy in (("_timer", self.destroy_timer), ("_diag_timer", self.destroy_timer),
                              ("_sub", self.destroy_subscription), ("_poll", PolledInput.destroy),
                              ("_imu_pub", self.destroy_publisher),
                              ("_diag_pub", self.destroy_publisher), ("_ack", InputAck.destroy)):
            entity = getattr(self, name)
            if entity is not None:
                destroy(entity)
                setattr(self, name, None)
        with self._lock:
            self._emu = self._recorder = self._stage = self._pacer = None

    # ------------------------------------------------------------------ emulator
    def _make_emulator(self, config, seed: int) -> GyroEmulator:
        ss = seed if self._builds == 0 else np.random.SeedSequence(int(seed), spawn_key=(self._builds,))
        emu = GyroEmulator(config, seed=ss)
        self._builds += 1
        return emu

    def _rate_limits(self) -> np.ndarray:
        """Validity domain edge per command axis (rad/s); axes the device does not sense are unlimited."""
        emu = self._emu
        if getattr(self, "_limits_of", None) is not emu:  # cached per emulator (rebuilt on parameter changes)
            lim = np.full(3, np.inf)
            lim[:self._n_axes] = np.asarray(emu.rate_limit_rad_s, dtype=float)[:self._n_axes]
            self._limits, self._limits_of = lim, emu
        return self._limits

    def _update_static_fields(self, figs=None) -> None:
        figs = self._emu.figures() if figs is None else figs
        self._imu_msg.angular_velocity_covariance = angular_velocity_covariance(figs)
        self._imu_msg.header.frame_id = self._values["frame_id"]
        self._figures = figs
        if getattr(self, "_recorder", None) is not None:  # the recorded /imu follows
            self._recorder.imu_static(self._imu_msg.angular_velocity_covariance, self._values["frame_id"])

    @property
    def emulator(self) -> GyroEmulator:
        return self._emu

    # ------------------------------------------------------------------ parameters
    def _on_set_parameters(self, parameters) -> SetParametersResult:
        # runs in the executor thread; the (possibly slow) rebuild happens without the pacing
        # lock, so /imu keeps flowing from the old emulator until the new one is swapped in
        try:
            return self._validate_and_apply(parameters)
        except Exception as exc:  # never let a parameter change crash the node
            self.counters["param_changes_rejected"] += 1
            return SetParametersResult(successful=False, reason=f"internal error: {exc!r}")

    def _validate_and_apply(self, parameters) -> SetParametersResult:
        new = dict(self._values)
        changed = []
        for p in parameters:
            spec = self._spec_by_name.get(p.name)
            if spec is None:
                continue  # e.g. use_sim_time: handled by rclpy
            raw = P.normalize(spec, p.value)
            try:
                P.check_value(spec, raw)
            except ValueError as exc:
                return self._reject(str(exc))
            value = float(raw) if spec.type is float else raw
            if new[p.name] != value:
                new[p.name] = value
                changed.append(spec)
        if not changed:
            return SetParametersResult(successful=True)
        if self._emu is None:  # managed node, not configured: configure builds (and validates) it
            with self._lock:
                self._values = new
                self.counters["param_changes_accepted"] += 1
            return SetParametersResult(successful=True)
        if self._env is not None and self._env.takes_parameter(changed, new):  # the ambient, no rebuild
            with self._lock:
                self._values = new
                self.counters["param_changes_accepted"] += 1
            return SetParametersResult(successful=True)
        emu, config, figures = self._emu, self._config, self._figures
        if any(s.field is not None or s.name == "seed" for s in changed):
            try:
                config = P.build_config(new, self._base, self._specs)
                emu = self._make_emulator(config, new["seed"])
                figures = emu.figures()
            except ValueError as exc:  # named as the user set it: v_dc=40.0 V, not v_dc_v
                return self._reject(P.user_error_text(exc, new, self._specs))
        # accepted: apply without restart; the sample grid (time base) is kept
        with self._lock:
            self._values, self._config, self._emu = new, config, emu
            self._update_static_fields(figures)
            self.counters["param_changes_accepted"] += 1
        desc = ", ".join(f"{s.name}={new[s.name]!r}" for s in changed)
        self.get_logger().info(f"parameters changed: {desc}")
        if self._recorder is not None:  # the change goes into the recording as a status
            self._record_event("parameter change", desc)
        return SetParametersResult(successful=True)

    def _reject(self, reason: str) -> SetParametersResult:
        with self._lock:
            self.counters["param_changes_rejected"] += 1
        self.get_logger().warn(f"parameter change rejected: {reason}")
        return SetParametersResult(successful=False, reason=reason)

    # ------------------------------------------------------------------ input
    def _on_input(self, msg) -> None:
        """Input callback (executor thread, ``use_sim_time``): validate, then hand the rate to the pacer."""
        self._input_one(msg, None)
        if self._ack is not None:  # after the push: the next tick sees this input (ros_node.lockstep)
            self._ack.handled(msg)

    def _take_inputs(self) -> None:
        """Pacer thread, at the start of each tick: the queued inputs, oldest first (ros_node.polled_input).

        At most :data:`INPUT_BUDGET` of a period's time: a flood of input beyond what the node can
        validate waits for the next tick (the subscription keeps its newest ``DEPTH``), counted as
        ``input deferred`` in /diagnostics, and the tick goes on.
        """
        take = self._poll.take
        deadline = time.perf_counter_ns() + self._input_budget_ns
        got = take()
        while got is not None:
            self._input_one(got[0], got[1])
            if time.perf_counter_ns() > deadline:
                self.counters["input_deferred_ticks"] += 1
                self._window["input_deferred"] += 1
                return
            got = take()

    def _input_one(self, msg, rx_ns) -> None:
        """One input message (raw bytes or a message), received at ``rx_ns`` (None: now). No lock."""
        t0 = time.perf_counter_ns()
        try:
            self._accept_input(msg, rx_ns)
        except Exception as exc:  # malformed input never crashes the node
            self.counters["rejected_other"] += 1
            self.get_logger().error(f"input rejected: {exc!r}", throttle_duration_sec=2.0)
        w = self._window
        w["inputs"] += 1
        w["cb_max_ns"] = max(w["cb_max_ns"], time.perf_counter_ns() - t0)

    def _accept_input(self, msg, rx_ns=None) -> None:
        now = self._now_ns() if rx_ns is None else rx_ns
        imu = self._input_class is Imu
        if isinstance(msg, bytes):
            if self._recorder is not None:
                self._recorder.write(self._rec_input_topic, msg, now if now > 0 else time.time_ns())
            stamp, w, acc = decode_input(msg, self._input_class)  # the fast reader, else deserialised
        else:
            stamp, w, acc = fields_of(msg, imu)
        if acc is not None and self._env is not None:
            self._env.from_imu(acc, now)  # with acceleration_input:=imu (ros_node.environment)
        if not all(math.isfinite(c) for c in w):
            c = self.counters
            c["rejected_non_finite"] += 1
            self._warn_input("non-finite", lambda: f"rejected non-finite angular rate {w} on '{self._input_topic}' "
                                                   f"({c['rejected_non_finite']} so far)")
            return
        last = self._last_input_stamp_ns
        if stamp != 0 and last is not None and stamp < last:
            c = self.counters
            c["rejected_out_of_order"] += 1
            self._warn_input("out-of-order", lambda: (
                f"rejected out-of-order command: stamp {stamp // _NS}.{stamp % _NS:09d} s < last "
                f"{last // _NS}.{last % _NS:09d} s ({c['rejected_out_of_order']} so far)"))
            return
        lim = self._rate_limits()
        if abs(w[0]) > lim[0] or abs(w[1]) > lim[1] or abs(w[2]) > lim[2]:
            w = self._out_of_domain(w, lim)
            if w is None:
                return
        if stamp != 0:
            self._last_input_stamp_ns = stamp
            if now > 0:
                self._window["delays"].append(now - stamp)
        self._input.push(now, w)
        self._omega_cmd = w
        self._last_input_rx_ns = now
        self.counters["inputs_accepted"] += 1

    def _out_of_domain(self, w, lim):
        """A command beyond the validity domain: clamped (returned) or rejected (None); counted, warned."""
        c = self.counters
        c["out_of_domain"] += 1
        self._window["out_of_domain"] += 1
        clamp = self._values["input_limit_policy"] == "clamp"

        def text():
            over = np.abs(w) > lim
            return (f"command {w} rad/s outside the validity domain |omega| <= "
                    f"{np.array2string(lim[over], precision=6)} rad/s on axis "
                    f"{''.join(a for a, o in zip('xyz', over, strict=False) if o)}: "
                    + ("clamped to the domain edge" if clamp else "rejected, last valid rate held")
                    + f" ({c['out_of_domain']} so far)")

        self._warn_input("out-of-domain", text)
        if not clamp:
            return None
        return tuple(float(min(max(x, -m), m)) for x, m in zip(w, lim.tolist(), strict=True))

    def _warn_input(self, kind: str, text) -> None:
        """A warning about rejected input, at most one per kind every 2 s; ``text()`` is built only then
        (a flood of bad input costs the pacer a counter increment per message, not a formatted line)."""
        now = time.monotonic()
        last = self._input_warned.get(kind)
        if last is None or now - last >= _INPUT_WARN_PERIOD_S:
            self._input_warned[kind] = now
            self.get_logger().warn(text())

    def _period_rates(self, starts, ends, now_ns: int) -> np.ndarray:
        """The true rate held over each output period ``(starts[j], ends[j]]`` (n, 3) rad/s: the mean of
        the input over it (:mod:`ros_node.input_stream`), zero while stale with ``stale_policy=zero``."""
        inp = self._input
        self._env.take_periods(starts, ends, now_ns)  # the acceleration held over the same periods
        rates = inp.period_rates(starts, ends, now_ns, self._emu.fast_rate_limit_rad_s)
        rx = inp.last_rx_ns
        self._stale = rx is None or now_ns - rx > self._values["input_timeout_s"] * _NS
        if self._stale and self._values["stale_policy"] == "zero":
            return np.zeros((len(ends), 3))
        if self._clip_emu is not self._emu:  # a parameter change may have narrowed the domain
            lim = self._rate_limits()
            inp.set_held(np.clip(inp.held, -lim, lim))
            rates = np.clip(rates, -lim, lim)
            self._clip_emu = self._emu
        elif inp.taken:  # a mean of values at the domain edge may round one ulp beyond it
            lim = self._rate_limits()
            np.clip(rates, -lim, lim, out=rates)
        return rates

    # ------------------------------------------------------------------ output
    def _stage_batch(self, grid, out, w) -> None:
        """Queue the samples of one tick: stamps from the stage, rows kept for publishing and recording."""
        stage = self._stage
        stamps = stage.stamps(grid)
        n = len(grid)
        rates = out.rate_rad_s.tolist()
        if self._recorder is not None:
            rows = zip(*self._internals(out, w), strict=True)
        else:
            rows = ((None, None, None, None),) * n
        acc = self._accel.measure(n)  # (measured, truth) rows, or None (ros_node.accel)
        accs = zip(*acc, strict=True) if acc is not None else (None,) * n
        samples = [(s, g, r, i, a) for s, g, r, i, a in zip(stamps, grid, rates, rows, accs, strict=True)]
        stage.add(self._k - n + 1, samples)

    def _release(self, samples) -> None:
        """Publish released samples back-to-back with their own stamps; record /imu and the internals."""
        if not samples:
            return
        acc = None if samples[0][4] is None else ([smp[4][0] for smp in samples], [smp[4][1] for smp in samples])
        self._publish_imu([smp[0] for smp in samples], [smp[2] for smp in samples], acc)
        rec = self._recorder
        if rec is not None:  # /imu at its stamps, the internals at their grid times
            rec.samples([smp[0] for smp in samples], [self._row3(smp[2]) for smp in samples],
                        [[smp[3][j] for smp in samples] for j in range(4)], [smp[1] for smp in samples], acc)

    def _publish_batch(self, stamps, out, w) -> None:
        """Publish the samples of a tick at their grid stamps; hand them and the internals to the recorder."""
        rates = out.rate_rad_s.tolist()
        acc = self._accel.measure(len(stamps))  # (measured, truth) rows, or None (ros_node.accel)
        self._publish_imu(stamps, rates, acc)
        rec = self._recorder
        if rec is not None:
            rec.samples(stamps, rates if self._n_axes == 3 else [self._row3(r) for r in rates],
                        self._internals(out, w), None, acc)

    def _row3(self, r):
        return r if len(r) == 3 else (r[0], 0.0, 0.0)

    def _internals(self, out, w):
        """The recorded internals, one (4, n, 3) array (a copy: the recorder's thread turns it into
        rows; a queued tick then holds ~0.3 kB, not ~2.5 kB of Python floats): true rate, in-phase
        (before the error model, as ``gyro-sim simulate``), quadrature, drive amplitude."""
        na = self._n_axes
        rows = np.zeros((4, len(w), 3))
        rows[0] = w
        rows[1, :, :na], rows[2, :, :na] = out.rate_i_rad_s, out.quadrature_rad_s
        rows[3, :, :na] = out.drive_amplitude_m
        return rows

    def _publish_imu(self, stamps, rates, acc=None) -> None:
        """One ``/imu`` message per ``(stamp_ns, rate)``, back to back (``acc``: see ros_node.accel)."""
        msg = self._imu_msg
        st = msg.header.stamp
        av = msg.angular_velocity
        three = self._n_axes == 3
        pub = self._imu_pub.publish
        if acc is not None:
            return publish_with_accel(msg, pub, stamps, rates if three else [self._row3(r) for r in rates], acc)
        for s, r in zip(stamps, rates, strict=True):
            st.sec, st.nanosec = divmod(s, _NS)
            if three:
                av.x, av.y, av.z = r
            else:
                av.x, av.y, av.z = r[0], 0.0, 0.0
            pub(msg)

    def _run_emulator(self, omega: np.ndarray):
        """``emulator.run`` with defence in depth: a failure or a non-finite output rebuilds the emulator.

        The rebuilt emulator (same configuration and seed, next build's child seed) starts on the
        same sample grid and emulates the same samples, so the tick still publishes; a reset is
        counted and reported as ERROR in /diagnostics.
        """
        try:
            out = self._emu.run(omega, **self._env.run_kwargs())  # {} until an environment input moves
            # a non-finite state shows in the next period's output at the latest: checking the
            # published rate is enough for nothing non-finite ever to reach /imu
            if np.isfinite(out.rate_rad_s).all():
                return out
            why = "non-finite emulator state"
        except Exception as exc:  # noqa: BLE001 - any failure of the core must not stop /imu
            why = f"emulator failed: {exc!r}"
        self.counters["emulator_resets"] += 1
        self._window["resets"] += 1
        self.get_logger().error(f"{why}; emulator rebuilt on the same time base "
                                f"({self.counters['emulator_resets']} resets so far)", throttle_duration_sec=2.0)
        self._emu = self._make_emulator(self._config, self._values["seed"])
        return self._emu.run(np.clip(omega, -self._emu.rate_limit_rad_s, self._emu.rate_limit_rad_s),
                             **self._env.run_kwargs())

    def _record_event(self, what: str, text: str) -> None:
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        st = DiagnosticStatus(name=f"{NODE_NAME}: {what}", message=text,
                              hardware_id=f"gyro_sim/{self.get_fully_qualified_name()}")
        arr.status = [st]
        self._recorder.write(R.DIAGNOSTICS_TOPIC, serialize_message(arr), _stamp_ns(arr.header.stamp))

    def close(self) -> None:
        """Stop pacing, finalise the recording (last diagnostics, summary, index). Idempotent."""
        self.stop_pacing()
        rec = self._recorder
        if rec is not None and not rec.finished:
            try:
                arr = self.build_diagnostics()
                rec.write(R.DIAGNOSTICS_TOPIC, serialize_message(arr), _stamp_ns(arr.header.stamp))
            except Exception as exc:  # noqa: BLE001 - the file is still finalised below
                self.get_logger().error(f"last diagnostics not recorded: {exc!r}")
            rec.close()  # never raises: a failure is recorded in its status
            reason = rec.failure or rec.stopped
            if reason is None:
                self.get_logger().info(f"recording finalised: {rec.path}")
            else:
                self.get_logger().warn(f"recording ended early ({reason}): {rec.path} holds what was written")


def _base_config(device_preset: str) -> EmulatorConfig:
    """The configuration the parameters start from: the preset's (``device_preset``), else the defaults."""
    if not device_preset:
        return EmulatorConfig()
    from gyro_sim.design.presets import emulator_config

    try:
        return emulator_config(device_preset)
    except (OSError, ValueError) as exc:  # InputFileError is a ValueError: one line, named parameter
        raise ValueError(f"device_preset={device_preset!r}: {exc}") from None


def _quiet_fd2(fn):
    """Run ``fn`` with the process's stderr (fd 2, where rcl's C logging goes) captured.

    Returns ``(captured text, exception or None)``: on failure the caller prints one line instead
    of rcl's own log lines; on success the captured text is passed on.
    """
    import tempfile

    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 2)
        failure = None
        try:
            fn()
        except Exception as exc:  # noqa: BLE001 - reported by the caller as one line
            failure = exc
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        tmp.seek(0)
        return tmp.read().decode(errors="replace"), failure


def _rcl_init_reason(exc: Exception) -> str:
    """rcl's init error as one line for a user: the file and the parser's reason, without C source locations."""
    import re

    text = " ".join(str(exc).split())
    m = re.search(r"Couldn't parse params file: '(?:--params-file )?([^']*)'\. Error: (.*)", text)
    if m:
        path, why = m.group(1), re.sub(r", at /\S+:\d+", "", m.group(2)).rstrip(". ")
        hint = ("give an existing ROS 2 parameter YAML file" if "opening" in why.lower()
                else "fix the YAML (see config/gyro_sim.params.yaml for the layout)")
        return f"--params-file {path}: {why}; {hint}"
    return re.sub(r", at /\S+:\d+", "", text)


def _wants_lifecycle() -> bool:
    """The ``lifecycle`` parameter, read before the node exists (it decides the node's class).

    A probe node of the same name (no rosout, no parameter services) sees the same overrides
    (``-p``, ``--params-file``, remapping) as the real node and is destroyed at once.
    """
    spec = next(s for s in P.PARAMETERS if s.name == "lifecycle")
    probe = rclpy.create_node(NODE_NAME, enable_rosout=False, start_parameter_services=False)
    try:
        probe.declare_parameter(spec.name, spec.default, P.descriptor(spec))
        return bool(probe.get_parameter(spec.name).value)
    finally:
        probe.destroy_node()


def main(args=None) -> int:
    # the pacer thread must get the GIL back quickly while callbacks run (default 5 ms)
    sys.setswitchinterval(0.0002)
    tune_heap()  # before any thread: two malloc settings that keep a recording node flat (ros_node.heap)
    captured, failure = _quiet_fd2(lambda: rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO))
    if failure is not None:  # e.g. a missing or malformed --params-file: rcl refuses to start
        print(f"gyro-sim node: error: {_rcl_init_reason(failure)}", file=sys.stderr)
        return 2
    if captured:
        sys.stderr.write(captured)
    stop = threading.Event()

    def on_signal(signum, frame):
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    try:
        if _wants_lifecycle():
            from ros_node.lifecycle import managed_node_class

            node = managed_node_class(GyroSimNode)()
        else:
            node = GyroSimNode()
    except Exception as exc:  # bad parameters at start: one clear line, exit 2
        print(f"gyro-sim node: error: {' '.join(str(exc).split())}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.05)
    finally:
        node.close()
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
