"""The machinery behind the ``gyro_sim_node`` pytest fixture (:mod:`ros_node.pytest_plugin`, the reference).

:class:`Harness` is one test's ROS side: its own DDS domain (leased, see :class:`DomainLease`), an
rclpy context and node in the test process, and the node processes it started. :class:`NodeHandle`
is what the fixture returns for one node. Imports read one way: this module -> :mod:`ros_node.handle`
-> :mod:`ros_node.fixture_params` (the error, the parameter checks and the node's arguments, which both
use). Nothing here spins in the background: every call spins
the test's executor until what it waits for has arrived, so callbacks run only inside calls, in the
test's thread.
"""
from __future__ import annotations

import fcntl
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from gyro_sim.testing import ImuSamples  # noqa: F401 - re-exported: the handle returns these
from ros_node.fixture_params import (  # noqa: F401 - re-exported (the fixture's API)
    GyroSimNodeError,
    check_params,
    parse_param_option,
    ros_args,
)
from ros_node.handle import NodeHandle

__all__ = ["GyroSimNodeError", "ImuSamples", "Harness", "DomainLease", "ros_env", "check_params", "ros_args"]

_NS = 1_000_000_000
#: DDS domains the harness leases: 215-232 first (above Linux's ephemeral ports, and away from the
#: 1-100 that ad-hoc test harnesses pick), then 1-101; never 0, the default every ROS install shares
DOMAIN_IDS = tuple(range(215, 233)) + tuple(range(1, 102))


# ------------------------------------------------------------------ environment
class DomainLease:
    """An exclusive ``ROS_DOMAIN_ID`` on this machine while held: an ``flock`` on a file per domain.

    Concurrent pytest processes (xdist workers, other CI jobs on the host) never share a domain; a
    crashed holder's lock dies with its process.
    """

    def __init__(self, start: int | None = None):
        d = Path(tempfile.gettempdir()) / "gyro_sim_pytest_domains"
        d.mkdir(exist_ok=True)
        n = len(DOMAIN_IDS)
        first = (os.getpid() * 7 if start is None else start) % n
        for i in range(n):
            dom = DOMAIN_IDS[(first + i) % n]
            f = open(d / f"{dom}.lock", "w")
            try:
                fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                f.close()
                continue
            self.domain_id, self._file = dom, f
            return
        raise GyroSimNodeError(f"no free ROS domain among {n} (locks in {d}): too many concurrent gyro_sim tests")

    def release(self) -> None:
        if self._file is not None:
            self._file.close()  # closing drops the flock
            self._file = None


def ros_env(domain_id: int, base: dict | None = None) -> dict:
    """The environment of a node process (and of the test's own rclpy): loopback only, own domain.

    The venv (``sys.prefix``) is put on ``AMENT_PREFIX_PATH`` (the Jazzy wheels are an ament prefix)
    and its ``bin`` on ``PATH``.
    """
    env = dict(os.environ if base is None else base)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env.pop("ROS_STATIC_PEERS", None)  # never a non-loopback peer
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    # Fast DDS over loopback UDP only, no shared memory: a node killed mid-test (SIGKILL, a crash)
    # leaves shared-memory segments that can crash the next participant that touches them
    # (eProsima/Fast-DDS#1144, #5469); the tests' traffic is small, UDP costs them nothing
    env.setdefault("FASTDDS_BUILTIN_TRANSPORTS", "UDPv4")
    paths = [p for p in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    if sys.prefix not in paths:
        paths.insert(0, sys.prefix)
    env["AMENT_PREFIX_PATH"] = os.pathsep.join(paths)
    env["PATH"] = os.path.dirname(sys.executable) + os.pathsep + env.get("PATH", "")
    env["PYTHONUNBUFFERED"] = "1"
    return env


def node_command() -> list[str]:
    """The installed node: ``<prefix>/lib/gyro_sim/node`` (what ``ros2 run gyro_sim node`` runs), else the module."""
    try:
        from ament_index_python.packages import get_package_prefix

        exe = Path(get_package_prefix("gyro_sim")) / "lib" / "gyro_sim" / "node"
        if exe.is_file() and os.access(exe, os.X_OK):
            return [sys.executable, str(exe)]
    except Exception:  # noqa: BLE001 - not laid out as an ament package: run the module
        pass
    return [sys.executable, "-m", "ros_node.node"]


# ------------------------------------------------------------------ the test's ROS side
class Harness:
    """One test's ROS side: leased domain, rclpy context, test node and executor, node processes.

    Parameters
    ----------
    workdir : Path
        Where node logs (and default recording directories) go.
    defaults : dict
        Parameters every node of this test gets (``--gyro-sim-param``), overridden per node.
    timeout_s : float
        Longest single wait (a node start, one reply) before the test fails.
    keep_logs : bool
        Keep every node log (else a node's log is deleted after a clean stop).
    """

    def __init__(self, workdir: Path, defaults: dict | None = None, timeout_s: float = 120.0,
                 keep_logs: bool = False):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        self.workdir = Path(workdir)
        self.defaults = dict(defaults or {})
        self.timeout_s = float(timeout_s)
        self.keep_logs = keep_logs
        self.workdir.mkdir(parents=True, exist_ok=True)
        self._lease = DomainLease()
        self.domain_id = self._lease.domain_id
        self.env = ros_env(self.domain_id)
        self._saved_env = {k: os.environ.get(k) for k in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID",
                                                            "AMENT_PREFIX_PATH", "RMW_IMPLEMENTATION",
                                                            "FASTDDS_BUILTIN_TRANSPORTS")}
        for k in self._saved_env:  # the rmw of this process reads them at init
            os.environ[k] = self.env[k]
        self.context = Context()
        try:
            rclpy.init(context=self.context, domain_id=self.domain_id)
        except Exception:
            self._restore()
            raise
        self.node = rclpy.create_node(f"gyro_sim_pytest_{os.getpid()}", context=self.context,
                                      enable_rosout=False, start_parameter_services=False)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.handles: list = []
        self.kept_logs: list[Path] = []
        self._diag_sub = None
        self._diag_listeners: list = []

    def start(self, params: dict, lockstep: bool = False, namespace: str | None = None, ready: bool = True):
        """Start one node process; returns its :class:`ros_node.handle.NodeHandle` once it is ready."""
        __tracebackhide__ = True  # pytest: the failure points at the test's line
        values = check_params({**self.defaults, **params})
        i = len(self.handles)
        ns = _namespace(f"/gyro_sim_{i}" if namespace is None and i else (namespace or ""))
        if any(h.namespace == ns for h in self.handles):
            raise ValueError(f"gyro_sim_node: namespace {ns or '/'!r} is taken by another node of this test")
        handle = NodeHandle(self, values, lockstep, ns, i)
        self.handles.append(handle)
        handle.start(ready=ready)
        return handle

    def spawn(self, args: list[str], label: str):
        log = self.workdir / f"{label}.log"
        f = open(log, "wb")
        # the test's working directory: relative paths in parameters mean what they mean to the test
        proc = subprocess.Popen(node_command() + args, env=self.env, stdout=f, stderr=subprocess.STDOUT)
        return proc, f, log

    def diagnostics_listener(self, callback) -> None:
        """``callback(DiagnosticArray)`` for every /diagnostics (one shared subscription)."""
        if self._diag_sub is None:
            from diagnostic_msgs.msg import DiagnosticArray

            def fan_out(msg):
                for cb in self._diag_listeners:
                    cb(msg)

            self._diag_sub = self.node.create_subscription(DiagnosticArray, "/diagnostics", fan_out, 100)
        self._diag_listeners.append(callback)

    def spin_until(self, done, what: str, handle=None, timeout_s: float | None = None, every=None,
                   every_s: float = 1.0) -> None:
        """Spin the test's executor until ``done()``; GyroSimNodeError naming ``what`` on timeout or a node death.

        ``every()`` (e.g. a resend) runs each ``every_s`` seconds while waiting.
        """
        __tracebackhide__ = True  # pytest: the failure points at the test's line
        if done():
            return
        timeout_s = self.timeout_s if timeout_s is None else timeout_s
        t0 = time.monotonic()
        end, nxt = t0 + timeout_s, t0 + every_s
        spin = self.executor.spin_once
        while not done():
            for h in ([handle] if handle is not None else self.handles):
                h.check_alive(what)
            now = time.monotonic()
            if now > end:
                who = handle.describe() if handle is not None else "the gyro_sim nodes"
                raise GyroSimNodeError(f"{who}: timed out after {timeout_s:g} s waiting for {what}"
                                       + (handle.log_tail() if handle is not None else ""))
            if every is not None and now >= nxt:
                every()
                nxt = now + every_s
            spin(timeout_sec=0.05)

    def spin_some(self, seconds: float = 0.0) -> None:
        """Handle what has arrived (and keep spinning for ``seconds``)."""
        end = time.monotonic() + seconds
        while True:
            self.executor.spin_once(timeout_sec=0.0 if seconds <= 0 else min(0.01, max(0.0, end - time.monotonic())))
            if time.monotonic() >= end:
                return

    def close(self) -> list[str]:
        """Stop every node (SIGINT), shut rclpy down, release the domain; the problems found, one line each."""
        import rclpy

        problems = []
        for h in self.handles:
            problem = h.stop(check=False)
            if problem:
                problems.append(problem)
        try:
            self.executor.shutdown(timeout_sec=1.0)
            self.node.destroy_node()
        finally:
            rclpy.try_shutdown(context=self.context)
            self._restore()
        return problems

    def _restore(self) -> None:
        """The test process's environment as it was; the domain released."""
        for k, v in self._saved_env.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
        self._lease.release()


def _namespace(ns: str) -> str:
    """``""`` (root) or ``/a/b``; ValueError for a name ROS would refuse."""
    ns = ns.strip()
    if ns in ("", "/"):
        return ""
    ns = "/" + ns.strip("/")
    for part in ns[1:].split("/"):
        if not part or not (part[0].isalpha() or part[0] == "_") or not all(c.isalnum() or c == "_" for c in part):
            raise ValueError(f"gyro_sim_node: namespace {ns!r}: ROS names are letters, digits and '_', "
                             "not starting with a digit")
    return ns
