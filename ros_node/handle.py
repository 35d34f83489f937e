"""One node under test: what ``gyro_sim_node(**params)`` returns (:mod:`ros_node.pytest_plugin` is the reference).

Real time: the node runs on the system clock; :meth:`NodeHandle.imu` collects the next samples as
they come. Lock-step (``lockstep=True``): the handle owns the node's ``/clock`` and emulates one
output period per step (:meth:`NodeHandle._step`): confirm the period's command, advance ``/clock``
to the period's end, wait for that period's ``/imu``.
"""
from __future__ import annotations

import bisect
import time
from pathlib import Path

import numpy as np

from gyro_sim.testing import ImuSamples
from ros_node.fixture_params import GyroSimNodeError, check_params, finite3, ros_args, signal_name
from ros_node.timing import grid_fraction

_NS = 1_000_000_000
#: lock-step sim time of the first /clock (the node reads 0 as "no clock yet"): the grid starts here
LOCKSTEP_T0_NS = 1 * _NS
_LOCKSTEP_TIMING = {"sample_clock_ppm": 0.0, "stamp_source": "sample_time", "publish_batch": 1}


class NodeHandle:
    """A gyro_sim node process and the test's side of its topics (see :mod:`ros_node.pytest_plugin`)."""

    def __init__(self, harness, values: dict, lockstep: bool, namespace: str, index: int):
        from ros_node.params import PARAMETERS

        self._h = harness
        self.params = dict(values)
        self.lockstep = bool(lockstep)
        self.namespace = namespace
        self.name = f"{namespace}/gyro_sim"
        self.index = index
        self._p = {s.name: s.default for s in PARAMETERS if s.default is not None} | self.params
        if self.lockstep:
            bad = [f"{k}={self._p[k]!r}" for k, v in _LOCKSTEP_TIMING.items() if self._p[k] != v]
            if bad:
                raise ValueError(f"gyro_sim_node(lockstep=True): {', '.join(bad)}: lock-step runs the ideal sensor "
                                 "timing (one sample per period, stamped with its grid time)")
        self.rate_hz = float(self._p["rate_hz"])
        self._num, self._den = grid_fraction(self.rate_hz, 0.0)
        if self._p.get("record") and "record_dir" not in self.params:
            self.params["record_dir"] = str(harness.workdir / f"recording_{index}")
        self._stamps: list[int] = []
        self._rates: list = []
        self._covs: list = []
        self._diag: dict | None = None
        self._acks: dict[str, dict] = {}  # lock-step: the node's input_ack by the command's frame_id
        self._seq = 0
        self._proc = self._log_file = None
        self.log_path: Path | None = None
        self.returncode: int | None = None
        self._stopped = False
        self._reported = False  # its death already failed a call: teardown does not report it again
        self._k = 0  # lock-step: periods emulated
        self._sent: tuple | None = None  # lock-step: the last command confirmed, and its sim time
        self._sent_at = 0
        self._figures = None

    # ------------------------------------------------------------------ process
    def start(self, ready: bool = True) -> None:
        __tracebackhide__ = True  # pytest: the failure points at the test's line
        args = ["--ros-args", "-r", f"__ns:={self.namespace or '/'}"] + ros_args(self.params)
        if self.lockstep:
            args += ["-p", "use_sim_time:=true"]
            if self.namespace:
                args += ["-r", f"/clock:={self.namespace}/clock"]
        self._make_entities()
        self._proc, self._log_file, self.log_path = self._h.spawn(args, f"node_{self.index}")
        self._ready = False
        if ready:
            self.wait_ready()

    def wait_ready(self) -> "NodeHandle":
        """Wait until the node is ready (``gyro_sim_node(wait=False)`` starts several nodes at once)."""
        __tracebackhide__ = True  # pytest: the failure points at the test's line
        if not self._ready:
            self._start_lockstep() if self.lockstep else self._wait_first_imu()
            self._ready = True
        return self

    def _topic(self, name: str) -> str:
        return name if name.startswith("/") else f"{self.namespace}/{name}"

    def _make_entities(self) -> None:
        from geometry_msgs.msg import Vector3Stamped
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import Imu

        node = self._h.node
        imu_qos = QoSProfile(depth=10000, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.BEST_EFFORT)
        self._imu_sub = node.create_subscription(Imu, self._topic("imu"), self._on_imu, imu_qos)
        self._input_imu = self._p["input_type"] == "imu"
        self._cmd_class = Imu if self._input_imu else Vector3Stamped
        topic = self._p["input_topic"] or ("imu_truth" if self._input_imu else "angular_rate_cmd")
        self._cmd_pub = node.create_publisher(self._cmd_class, self._topic(topic), 10)
        self._h.diagnostics_listener(self._on_diagnostics)
        if self.lockstep:
            from builtin_interfaces.msg import Time  # noqa: F401 - message types load here, not per step
            from diagnostic_msgs.msg import DiagnosticStatus
            from rosgraph_msgs.msg import Clock

            from ros_node.lockstep import ACK_QOS

            self._clock_pub = node.create_publisher(Clock, self._topic("clock"), 10)
            self._clock_msg = Clock()
            self._ack_sub = node.create_subscription(DiagnosticStatus, f"{self.name}/input_ack", self._on_ack,
                                                     ACK_QOS)

    def _on_imu(self, m) -> None:
        st = m.header.stamp
        av = m.angular_velocity
        self._stamps.append(st.sec * _NS + st.nanosec)
        self._rates.append((av.x, av.y, av.z))
        self._covs.append(m.angular_velocity_covariance)

    def _on_diagnostics(self, arr) -> None:
        hw = f"gyro_sim/{self.name}"
        mine = [st for st in arr.status if st.hardware_id == hw]
        if mine:
            from ros_node.diagnostics import stamp_ns

            out = {"_stamp_ns": stamp_ns(arr.header.stamp)}
            for st in mine:
                d = {kv.key: kv.value for kv in st.values}
                d["_level"] = st.level[0] if isinstance(st.level, (bytes, bytearray)) else int(st.level)
                d["_message"] = st.message
                out[st.name] = d
            self._diag = out

    def _on_ack(self, st) -> None:
        d = {kv.key: kv.value for kv in st.values}
        d["_message"] = st.message
        self._acks[d["frame_id"]] = d

    @property
    def pid(self) -> int:
        return self._proc.pid

    def alive(self) -> bool:
        return self._proc is not None and self._proc.poll() is None

    def describe(self) -> str:
        return f"gyro_sim node {self.name} (pid {self._proc.pid if self._proc else '-'})"

    def log(self) -> str:
        if self._log_file is not None and not self._log_file.closed:
            self._log_file.flush()
        return self.log_path.read_text(errors="replace") if self.log_path and self.log_path.exists() else ""

    def log_tail(self, lines: int = 30) -> str:
        text = self.log().rstrip().splitlines()[-lines:]
        where = f" (full log: {self.log_path})" if self._h.keep_logs else ""
        if not text:
            return "\n(its log is empty)"
        return f"\n--- last {len(text)} lines of its log{where}:\n" + "\n".join(text)

    def check_alive(self, what: str) -> None:
        __tracebackhide__ = True  # pytest: the failure points at the test's line
        if self._stopped or self._proc is None:
            return
        rc = self._proc.poll()
        if rc is not None:
            self._stopped, self.returncode, self._reported = True, rc, True
            self._log_file.close()
            raise GyroSimNodeError(f"{self.describe()} exited ({signal_name(rc)}) while the test was waiting for "
                                   f"{what}" + self.log_tail())

    def stop(self, check: bool = True, timeout_s: float = 20.0) -> str | None:
        """SIGINT, wait; the problem (a non-zero exit, a traceback in the log) or None; raised if ``check``."""
        __tracebackhide__ = True  # pytest: the failure points at the test's line
        problem = None
        if self._proc is None:
            return None
        if not self._stopped:
            self._stopped = True
            if self._proc.poll() is None:
                self._proc.send_signal(2)  # SIGINT, as Ctrl-C and `ros2 launch` do
                try:
                    self._proc.wait(timeout_s)
                except Exception:  # noqa: BLE001 - subprocess.TimeoutExpired: it did not stop
                    self._proc.kill()
                    self._proc.wait(5)
                    problem = f"did not exit within {timeout_s:g} s of SIGINT (killed)"
            self.returncode = self._proc.returncode
            self._log_file.close()
        rc = self.returncode
        text = self.log()
        if problem is None and rc != 0:
            problem = f"exited ({signal_name(rc)}), not with status 0"
        if problem is None and "Traceback (most recent call last)" in text:
            problem = "logged a traceback"
        if problem is not None:
            problem = f"{self.describe()} {problem}" + self.log_tail()
        elif not self._h.keep_logs and self.log_path is not None:
            self.log_path.unlink(missing_ok=True)
        if self._h.keep_logs and self.log_path is not None and self.log_path.exists():
            self._h.kept_logs.append(self.log_path)
        if problem and check:
            raise GyroSimNodeError(problem)
        return None if self._reported else problem

    # ------------------------------------------------------------------ real time
    def _wait_first_imu(self) -> None:
        __tracebackhide__ = True  # pytest: the failure points at the test's line
        self._h.spin_until(lambda: len(self._stamps) > 0, "its first /imu", self)

    def _samples(self, i0: int, i1: int) -> ImuSamples:
        return ImuSamples.from_lists(self._stamps[i0:i1], self._rates[i0:i1], self._covs[i0:i1])

    def _first_after(self, t_ns: int) -> int:
        """Index of the first received sample stamped after ``t_ns`` (or the end; stamps only increase)."""
        return bisect.bisect_right(self._stamps, t_ns)

    def _publish_command(self, w, stamp_ns: int, frame_id: str = "base_link") -> None:
        msg = self._cmd_class()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp_ns), _NS)
        msg.header.frame_id = frame_id
        v = msg.angular_velocity if self._input_imu else msg.vector
        v.x, v.y, v.z = w
        self._cmd_pub.publish(msg)

    # ------------------------------------------------------------------ public API
    def command(self, x, y, z) -> None:
        """Command the body rate (rad/s), held by the node until the next command.

        Real time: published now. Lock-step: taken from the current sim time (the start of the next
        period), confirmed by the node before the clock moves on.
        """
        __tracebackhide__ = True  # pytest: the failure points at the test's line
        w = finite3(x, y, z)
        if self.lockstep:
            self._confirm(w)
        else:
            self._publish_command(w, time.time_ns())

    def imu(self, seconds: float | None = None, n: int | None = None) -> ImuSamples:
        """The next ``n`` samples (or ``seconds`` of them, ``round(seconds * rate_hz)``), as arrays.

        Real time: the samples of the periods that end after the call. Lock-step: the next ``n``
        periods, emulated one at a time (the rate is the last command's).
        """
        __tracebackhide__ = True  # pytest: the failure points at the test's line
        n = self._count(seconds, n)
        if self.lockstep:
            i0 = len(self._stamps)
            for _ in range(n):
                self._step()
            return self._samples(i0, i0 + n)
        t_call = time.time_ns()  # the node clock (system time): samples of periods ending after the call
        self._h.spin_until(lambda: len(self._stamps) - self._first_after(t_call) >= n, f"{n} /imu samples", self)
        i0 = self._first_after(t_call)
        return self._samples(i0, i0 + n)

    def _count(self, seconds, n) -> int:
        if (seconds is None) == (n is None):
            raise ValueError("imu(): give exactly one of seconds= and n=")
        if n is None:
            try:
                ok = float(seconds) > 0 and np.isfinite(float(seconds))
            except (TypeError, ValueError):
                ok = False
            if not ok:
                raise ValueError(f"imu(seconds={seconds!r}): must be a finite number > 0")
            n = max(1, int(round(float(seconds) * self.rate_hz)))
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f"imu(n={n!r}): must be an integer >= 1")
        return int(n)

    def stream(self, profile, rate_hz: float | None = None, seconds: float | None = None) -> ImuSamples:
        """Stream a rate profile as commands at ``rate_hz`` (default the node's rate); returns its samples.

        ``profile`` is an array ``(n, 3)`` (rad/s, row ``i`` from ``t = i / rate_hz`` on) or a callable
        ``profile(t) -> (x, y, z)`` of the time since the stream's start (s), sampled at ``i / rate_hz``
        for ``seconds``. Each command is held until the next (the node's input semantics).
        """
        __tracebackhide__ = True  # pytest: the failure points at the test's line
        from ros_node.profile_stream import period_holds, sample_profile

        rate_hz = self.rate_hz if rate_hz is None else rate_hz
        values = sample_profile(profile, rate_hz, seconds)
        if self.lockstep:
            holds = period_holds(values, rate_hz, self.rate_hz)
            i0 = len(self._stamps)
            for w in holds:
                self._step(tuple(w))
            return self._samples(i0, i0 + len(holds))
        return self._stream_real_time(values, rate_hz)

    def _stream_real_time(self, values, rate_hz: float) -> ImuSamples:
        __tracebackhide__ = True  # pytest: the failure points at the test's line
        h = self._h
        h.spin_some()
        rows = [tuple(map(float, r)) for r in values]
        t_start, stamp0 = time.monotonic(), time.time_ns()
        for i, w in enumerate(rows):
            due = t_start + i / rate_hz
            while True:
                wait = due - time.monotonic()
                if wait <= 0:
                    break
                h.executor.spin_once(timeout_sec=min(wait, 0.005))
            self._publish_command(w, time.time_ns())
        self.check_alive("the stream")
        end = stamp0 + int(round(len(rows) / rate_hz * _NS))
        h.spin_until(lambda: bool(self._stamps) and self._stamps[-1] >= end, "the stream's last /imu", self)
        return self._samples(self._first_after(stamp0), self._first_after(end))

    def diagnostics(self) -> dict:
        """The node's latest ``/diagnostics``: ``{status name: {key: value, "_level", "_message"}}``.

        Waits for the first one (real time: within ``diagnostics_period_s``; lock-step: the node
        publishes one when its sim time starts and each ``diagnostics_period_s`` of sim time).
        """
        __tracebackhide__ = True  # pytest: the failure points at the test's line
        self._h.spin_some()
        self._h.spin_until(lambda: self._diag is not None, "its first /diagnostics", self)
        return dict(self._diag)

    def set_params(self, **values) -> None:
        """Set node parameters at run time through its ``set_parameters`` service (rcl_interfaces/SetParameters).

        Raises ValueError (one line, the node's reason) if the node rejects one. Dotted names:
        ``set_params(**{"errors.arw": 0.01})``. A change that rebuilds the emulator re-seeds it with
        a child stream of ``seed`` (the node's rule), so a lock-step run no longer matches
        ``gyro-sim simulate`` after it.
        """
        __tracebackhide__ = True  # pytest: the failure points at the test's line
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        checked = check_params(values, where="set_params")
        if not checked:
            return
        client = self._h.node.create_client(SetParameters, f"{self.name}/set_parameters")
        try:
            self._h.spin_until(client.service_is_ready, "its set_parameters service", self)
            req = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg()
                                                    for k, v in checked.items()])
            fut = client.call_async(req)
            self._h.spin_until(fut.done, "the set_parameters reply", self)
            for (k, v), res in zip(checked.items(), fut.result().results, strict=True):
                if not res.successful:
                    raise ValueError(f"set_params: {k}={v!r} rejected by {self.name}: {res.reason}")
                self._p[k] = self.params[k] = v
        finally:
            self._h.node.destroy_client(client)
        self._figures = None

    @property
    def recording(self) -> Path | None:
        """The node's MCAP recording (``record=True``), else None. Finalised once the node has stopped."""
        if not self._p.get("record"):
            return None
        files = sorted(Path(self.params["record_dir"]).glob("*.mcap"))
        return files[-1] if files else None

    def figures(self) -> dict:
        """The emulator's figures for this node's parameters (ARW, bandwidth, variances...), from the core."""
        if self._figures is None:
            from gyro_sim.emulator import GyroEmulator
            from ros_node.node import _base_config
            from ros_node.params import build_config

            base = _base_config(self._p.get("device_preset", ""))
            self._figures = GyroEmulator(build_config(self._p, base), seed=int(self._p["seed"])).figures()
        return self._figures

    # ------------------------------------------------------------------ lock-step
    def grid_ns(self, k: int) -> int:
        """Lock-step: the sim time (ns) of grid point ``k`` (``k = 0``: the start; sample ``k`` is stamped here)."""
        return LOCKSTEP_T0_NS + k * self._num // self._den

    def _start_lockstep(self) -> None:
        """Discovery, then /clock at T0 until the node confirms its grid started there; no sample yet."""
        __tracebackhide__ = True  # pytest: the failure points at the test's line
        h = self._h
        def discovered():
            return (self._clock_pub.get_subscription_count() > 0 and self._cmd_pub.get_subscription_count() > 0
                    and self._ack_sub.get_publisher_count() > 0 and self._imu_sub.get_publisher_count() > 0)

        h.spin_until(discovered, "discovery of its /clock, input, input_ack and imu topics", self)
        t0 = LOCKSTEP_T0_NS
        probe = (0.0, 0.0, 0.0)  # the node's initial held rate: a probe changes nothing

        def started():
            return any(int(a["grid_t0_ns"]) == t0 for a in self._acks.values())

        def poke():
            self._publish_clock(t0)
            self._publish_command(probe, t0, "lockstep/probe")

        poke()
        h.spin_until(started, "its sample grid to start on the first /clock", self, every=poke, every_s=0.2)
        self._acks.clear()
        self._sent, self._sent_at = probe, t0

    def _publish_clock(self, t_ns: int) -> None:
        c = self._clock_msg.clock
        c.sec, c.nanosec = divmod(t_ns, _NS)
        self._clock_pub.publish(self._clock_msg)

    def _confirm(self, w) -> None:
        """Lock-step: publish command ``w`` stamped now (sim time) and wait until the node has queued it."""
        __tracebackhide__ = True  # pytest: the failure points at the test's line
        now = self.grid_ns(self._k)
        self._seq += 1
        fid = f"lockstep/{self._seq}"
        self._publish_command(w, now, fid)
        self._h.spin_until(lambda: fid in self._acks, f"the node to take the command {w}", self,
                           every=lambda: self._publish_command(w, now, fid))
        ack = self._acks.pop(fid)
        if ack["_message"] != "accepted":
            raise GyroSimNodeError(f"{self.describe()} rejected the command {w} at sim time {now / _NS:.9f} s "
                                   "(see its log)" + self.log_tail(10))
        rx = int(ack["received_ns"])
        if rx not in (0, now):  # 0: taken before the first /clock reached it (counts from the grid start)
            raise GyroSimNodeError(f"lock-step broken: {self.name} took the command at {rx} ns, not {now} ns")
        self._sent, self._sent_at = w, now

    def _step(self, w=None) -> None:
        """Lock-step: emulate one output period (after confirming ``w``, when given and new), wait for its /imu."""
        __tracebackhide__ = True  # pytest: the failure points at the test's line
        start = self.grid_ns(self._k)
        if w is not None and (w != self._sent or start - self._sent_at >= self._resend_ns()):
            self._confirm(w)
        end = self.grid_ns(self._k + 1)
        i = len(self._stamps)
        self._publish_clock(end)
        self._h.spin_until(lambda: len(self._stamps) > i, f"the /imu of the period ending at {end / _NS:.9f} s",
                           self, every=lambda: self._publish_clock(end))
        got = self._stamps[i:]
        if got != [end]:
            raise GyroSimNodeError(f"lock-step broken: {self.name} published stamps {got} for the period ending "
                                   f"at {end} ns")
        self._k += 1

    def _resend_ns(self) -> int:
        """A stream repeats an unchanged command this often (sim time), so the node never sees it stale."""
        return int(float(self._p["input_timeout_s"]) * _NS) // 4
