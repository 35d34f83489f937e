"""Shared fixtures. The ROS fixtures start the real node (installed executable) over Fast DDS.

Every ROS test gets ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and its own ROS_DOMAIN_ID, leased
exclusively on this machine (:class:`ros_node.harness.DomainLease`, an ``flock`` per domain, 215-232
tried first: away from the 0-101 that ad-hoc tools and soaks pick), so two suites on one host never
share a domain, and no traffic leaves loopback.
"""
from __future__ import annotations

import collections
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

#: the leases :func:`_unique_domain_id` handed out, the most recent held (a test that calls it is over
#: long before eight more have been taken)
_held_leases = collections.deque()
_HELD_MAX = 8


def _lease():
    from ros_node.harness import DomainLease  # here: the core's tests never load the ROS layer

    return DomainLease()


def _unique_domain_id() -> int:
    """A domain no other process on this machine holds, kept while the next few are taken."""
    lease = _lease()
    _held_leases.append(lease)
    while len(_held_leases) > _HELD_MAX:
        _held_leases.popleft().release()
    return lease.domain_id


def ros_base_env(domain_id: int) -> dict:
    """The environment of a node process: :func:`ros_node.harness.ros_env` (the pytest plugin's), one copy.

    Loopback discovery, this domain, Fast DDS over UDPv4 only (a node a test kills leaves
    shared-memory segments that can crash this process's participant at teardown), the venv on
    ``AMENT_PREFIX_PATH`` and ``PATH``, unbuffered output, never a ``ROS_STATIC_PEERS`` peer.
    """
    from ros_node.harness import ros_env  # imported here: the core's tests never load the ROS layer

    return ros_env(domain_id)


def node_executable() -> Path:
    """``<prefix>/lib/gyro_sim/node``, resolved as ``ros2 run gyro_sim node`` does."""
    from ament_index_python.packages import get_package_prefix

    return Path(get_package_prefix("gyro_sim")) / "lib" / "gyro_sim" / "node"


def ros_arg(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


class NodeProcess:
    """The gyro_sim node as a separate OS process."""

    def __init__(self, args, env, log_path: Path):
        self.log_path = log_path
        self._log = open(log_path, "wb")
        self.proc = subprocess.Popen(args, env=env, stdout=self._log, stderr=subprocess.STDOUT)
        self.stopped = False

    @property
    def pid(self) -> int:
        return self.proc.pid

    def log(self) -> str:
        self._log.flush()
        return self.log_path.read_text(errors="replace")

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self, sig=signal.SIGINT, timeout=15.0) -> int:
        self.stopped = True
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        self._log.close()
        return self.proc.returncode


class RosHarness:
    """Test-side rclpy context + node, and the node processes it started."""

    def __init__(self, tmp_path: Path, domain_id: int):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        self.tmp_path = tmp_path
        self.domain_id = domain_id
        self.env = ros_base_env(domain_id)
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node(f"tester_{os.getpid()}", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.processes: list[NodeProcess] = []

    # -- node processes
    def start_node(self, params: dict | None = None, extra_args=(), name="node") -> NodeProcess:
        args = [str(node_executable()), "--ros-args"]
        for k, v in (params or {}).items():
            args += ["-p", f"{k}:={ros_arg(v)}"]
        args += list(extra_args)
        log = self.tmp_path / f"{name}_{len(self.processes)}.log"
        p = NodeProcess(args, self.env, log)
        self.processes.append(p)
        return p

    def run_cli(self, *args, timeout=60.0, **kw) -> subprocess.CompletedProcess:
        cmd = [sys.executable, "-m", "ros_node.cli", *map(str, args)]
        return subprocess.run(cmd, env=self.env, capture_output=True, text=True, timeout=timeout, **kw)

    def popen_cli(self, *args, **kw) -> subprocess.Popen:
        cmd = [sys.executable, "-m", "ros_node.cli", *map(str, args)]
        return subprocess.Popen(cmd, env=self.env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True, **kw)

    # -- spinning
    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=min(0.01, max(0.0, end - time.monotonic())))

    def spin_until(self, predicate, timeout: float, what: str = "condition") -> None:
        end = time.monotonic() + timeout
        while not predicate():
            dead = [p for p in self.processes if not p.alive() and not p.stopped]
            if time.monotonic() > end or dead:
                logs = "\n".join(f"--- {p.log_path.name}\n{p.log()[-3000:]}" for p in self.processes)
                why = "a node process exited" if dead else f"timed out after {timeout} s"
                raise AssertionError(f"{why} waiting for {what}\n{logs}")
            self.executor.spin_once(timeout_sec=0.01)

    # -- common subscriptions
    def subscribe_imu(self, topic="imu", depth=5000, source_time=False):
        """Best effort (as the node publishes) with a deep history so the test loses nothing.

        Each entry is ``(t_s, msg)``: ``t_s`` is this process's monotonic time when the callback ran,
        or with ``source_time=True`` the publisher's own send time (the DDS source timestamp, system
        clock, s), which a stall of this test process does not move.
        """
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import Imu

        got: list = []
        qos = QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.BEST_EFFORT)
        if source_time:
            def on_imu(m, info):
                got.append((info["source_timestamp"] / 1e9, m))
        else:
            def on_imu(m):
                got.append((time.monotonic(), m))
        self.node.create_subscription(Imu, topic, on_imu, qos)
        return got

    def subscribe_diagnostics(self):
        from diagnostic_msgs.msg import DiagnosticArray

        got: list = []
        self.node.create_subscription(DiagnosticArray, "/diagnostics", got.append, 50)
        return got

    def wait_for_imu(self, got, n=20, timeout=30.0):
        self.spin_until(lambda: len(got) >= n, timeout, f"{n} /imu messages")

    def close(self) -> None:
        import rclpy

        for p in self.processes:
            p.stop()
        try:
            self.executor.shutdown(timeout_sec=1.0)
            self.node.destroy_node()
        finally:
            rclpy.try_shutdown(context=self.context)


def diag_values(array_msg) -> dict:
    """DiagnosticArray -> {status name: {key: value}} (plus '_level', '_message')."""
    out = {}
    for st in array_msg.status:
        d = {kv.key: kv.value for kv in st.values}
        d["_level"] = st.level[0] if isinstance(st.level, (bytes, bytearray)) else int(st.level)
        d["_message"] = st.message
        out[st.name] = d
    return out


@pytest.fixture
def ament_prefix(monkeypatch):
    """AMENT_PREFIX_PATH includes this venv (a venv with the Jazzy wheels is an ament prefix)."""
    env = ros_base_env(0)
    monkeypatch.setenv("AMENT_PREFIX_PATH", env["AMENT_PREFIX_PATH"])
    return sys.prefix


@pytest.fixture
def ros_domain_id(monkeypatch):
    lease = _lease()  # held for the test, released after its teardown
    dom = lease.domain_id
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("ROS_DOMAIN_ID", str(dom))
    monkeypatch.setenv("RMW_IMPLEMENTATION", os.environ.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp"))
    monkeypatch.setenv("FASTDDS_BUILTIN_TRANSPORTS", os.environ.get("FASTDDS_BUILTIN_TRANSPORTS", "UDPv4"))
    monkeypatch.setenv("AMENT_PREFIX_PATH", ros_base_env(dom)["AMENT_PREFIX_PATH"])
    try:
        yield dom
    finally:
        lease.release()


@pytest.fixture
def ros(tmp_path, ros_domain_id):
    h = RosHarness(tmp_path, ros_domain_id)
    try:
        yield h
    finally:
        h.close()
