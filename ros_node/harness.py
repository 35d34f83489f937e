"""The machinery behind the ``gyro_sim_node`` pytest fixture (:mod:`ros_node.pytest_plugin`, the reference).

:class:`Harness` is one test's ROS side: its own DDS domain (leased, see :class:`DomainLease`), an
rclpy context and node in the test process, and the node processes it started. :class:`NodeHandle`
is what the fixture returns for one node. Nothing here spins in the background: every call spins
the test's executor until what it waits for has arrived, so callbacks run only inside calls, in the
test's thread.
"""
from __future__ import annotations

import fcntl
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from gyro_sim.testing import ImuSamples  # noqa: F401 - re-exported: the handle returns these
from ros_node import params as P

__all__ = ["GyroSimNodeError", "ImuSamples", "Harness", "DomainLease", "ros_env", "check_params", "ros_args"]

_NS = 1_000_000_000
#: DDS domains the harness leases: 215-232 first (above Linux's ephemeral ports, and away from the
#: 1-100 that ad-hoc test harnesses pick), then 1-101; never 0, the default every ROS install shares
DOMAIN_IDS = tuple(range(215, 233)) + tuple(range(1, 102))
_SPECS = {s.name: s for s in P.PARAMETERS}
#: parameters the fixture sets itself (``lockstep`` owns ``use_sim_time``)
_RESERVED = {"use_sim_time": "use lockstep=True to run the node on a harness-owned /clock",
             "lifecycle": "gyro_sim_node starts plain nodes (it waits for the first /imu)"}


class GyroSimNodeError(AssertionError):
    """A node under test misbehaved (exited, did not answer in time, rejected a command). One clear message.

    An ``AssertionError``, so pytest reports it as a test failure, not an internal error.
    """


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


# ------------------------------------------------------------------ parameters
def check_params(values: dict, where: str = "gyro_sim_node") -> dict:
    """Node parameters ``{name: value}`` checked against the node's table; typed values (floats as floats).

    Raises ValueError (one line) for an unknown name, a reserved one or a bad value.
    """
    out = {}
    for name, value in values.items():
        if name in _RESERVED:
            raise ValueError(f"{where}: {name} is set by the fixture ({_RESERVED[name]})")
        spec = _SPECS.get(name)
        if spec is None:
            raise ValueError(f"{where}: unknown node parameter {name!r} (`python -m ros_node.params` lists them; "
                             "dotted names go as **{'errors.arw': ...})")
        if spec.type is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        value = P.normalize(spec, value)
        try:
            P.check_value(spec, value)
        except ValueError as exc:
            raise ValueError(f"{where}: {exc}") from None
        out[name] = value
    return out


def parse_param_option(text: str) -> tuple[str, object]:
    """``NAME=VALUE`` of ``--gyro-sim-param`` (VALUE read as YAML, as ``-p NAME:=VALUE`` is); ValueError."""
    import yaml

    name, sep, raw = text.partition("=")
    name = name.strip()
    if not sep or not name:
        raise ValueError(f"--gyro-sim-param {text!r}: expected NAME=VALUE, e.g. rate_hz=200.0")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError as exc:
        raise ValueError(f"--gyro-sim-param {text!r}: VALUE is not YAML ({' '.join(str(exc).split())})") from None
    spec = _SPECS.get(name)
    if spec is not None and spec.type is str and not isinstance(value, str) and spec.yaml_bools is None:
        value = raw.strip()  # e.g. frame_id=123: a string parameter takes the text
    return name, check_params({name: value}, where="--gyro-sim-param")[name]


def ros_args(values: dict) -> list[str]:
    """``-p name:=value`` for checked values, typed as the node declares them (strings quoted)."""
    out = []
    for name, v in values.items():
        if isinstance(v, bool):
            text = "true" if v else "false"
        elif isinstance(v, float):
            text = repr(v)
        elif isinstance(v, int):
            text = str(v)
        else:
            text = json.dumps(str(v))  # a YAML double-quoted scalar: rcl reads it as a string
        out += ["-p", f"{name}:={text}"]
    return out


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
        from ros_node.handle import NodeHandle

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


def signal_name(rc: int) -> str:
    """``"status 3"`` or ``"killed by SIGKILL"`` for a Popen return code."""
    if rc is not None and rc < 0:
        try:
            return f"killed by {signal.Signals(-rc).name}"
        except ValueError:
            return f"killed by signal {-rc}"
    return f"status {rc}"


def finite3(x, y, z, what: str = "command") -> tuple[float, float, float]:
    """Three finite floats (rad/s) or ValueError (one line)."""
    try:
        w = (float(x), float(y), float(z))
    except (TypeError, ValueError):
        raise ValueError(f"{what}({x!r}, {y!r}, {z!r}): rates must be numbers (rad/s)") from None
    if not all(math.isfinite(c) for c in w):
        raise ValueError(f"{what}({x!r}, {y!r}, {z!r}): rates must be finite (rad/s)")
    return w
