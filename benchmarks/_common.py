"""Helpers every benchmark shares: best-of timing, the loopback-only ROS environment, the streamed input."""
from __future__ import annotations

import math
import os
import sys
import time

_NS = 1_000_000_000


def best_of(fn, repeats: int) -> float:
    """The shortest wall time of ``repeats`` calls of ``fn`` (s)."""
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def ros_env(domain: int) -> dict:
    """This process's environment for a ROS child: loopback discovery, its own domain, the venv prefix."""
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_DOMAIN_ID"] = str(domain)
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    paths = [p for p in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    if sys.prefix not in paths:
        paths.insert(0, sys.prefix)
    env["AMENT_PREFIX_PATH"] = os.pathsep.join(paths)
    env["PATH"] = os.path.dirname(sys.executable) + os.pathsep + env.get("PATH", "")
    env["PYTHONUNBUFFERED"] = "1"
    return env


# --------------------------------------------------------------------------- the streamed input
#: input kind -> (node input_type, topic): what the node subscribes with that input_type
STREAM_TOPICS = {"cmd": ("rate", "angular_rate_cmd"), "imu": ("imu", "imu_truth")}
#: the streamed rate: per axis a sine of this amplitude (rad/s) and frequency (Hz, distinct integers,
#: so ``stream_rate`` is exact from the time modulo one second)
STREAM_AMPLITUDE_RAD_S = 1.0
STREAM_FREQS_HZ = (2.0, 3.0, 5.0)


def stream_rate(t_ns: int) -> tuple[float, float, float]:
    """The streamed body rate (rad/s, x y z) at node time ``t_ns``: it changes in every message."""
    t = (t_ns % _NS) / _NS
    return tuple(STREAM_AMPLITUDE_RAD_S * math.sin(2.0 * math.pi * f * t) for f in STREAM_FREQS_HZ)


def input_qos():
    """The node's input QoS: best effort, keep-last 100 (what a subscriber of the stream uses)."""
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data

    return QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=qos_profile_sensor_data.durability)


def stream_message(kind: str):
    """``(message class, a message, its rate vector)`` for input ``kind`` ('cmd' or 'imu')."""
    if kind == "imu":
        from sensor_msgs.msg import Imu

        msg = Imu()
        msg.orientation_covariance[0] = -1.0
        msg.linear_acceleration_covariance[0] = -1.0
        vec = msg.angular_velocity
    else:
        from geometry_msgs.msg import Vector3Stamped

        msg = Vector3Stamped()
        vec = msg.vector
    msg.header.frame_id = "base_link"
    return type(msg), msg, vec


def streamer(kind: str, hz: float) -> dict:
    """Hidden mode ``--streamer KIND HZ`` of a benchmark: the streamed input, until SIGINT / SIGTERM.

    ``kind`` 'cmd': geometry_msgs/Vector3Stamped on ``angular_rate_cmd``; 'imu': a truth
    sensor_msgs/Imu on ``imu_truth``. Published with ``qos_profile_sensor_data`` at ``hz`` by a
    paced thread like the bare publisher's (sleep to the integer-nanosecond grid ``t0 + k / hz``
    of the node clock, publish every due message, skip ahead beyond 0.5 s of backlog), each
    message stamped with the current time and carrying :func:`stream_rate` at that time.
    Returns the count sent and the elapsed time.
    """
    import signal
    import threading

    import rclpy
    from rclpy.qos import qos_profile_sensor_data
    from rclpy.signals import SignalHandlerOptions

    sys.setswitchinterval(0.0002)
    rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)  # not a context manager in Jazzy
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    node = rclpy.create_node("bench_streamer")
    cls, msg, vec = stream_message(kind)
    pub = node.create_publisher(cls, STREAM_TOPICS[kind][1], qos_profile_sensor_data)
    st, clock = msg.header.stamp, node.get_clock()
    hz_u = round(hz * 1_000_000)
    max_n = max(1, int(0.5 * hz))
    sent = [0]

    def pace():
        t0 = clock.now().nanoseconds
        k = 0
        while not stop.is_set():
            now = clock.now().nanoseconds
            wait_ns = t0 + (k + 1) * _NS * 1_000_000 // hz_u - now
            if wait_ns > 0:
                stop.wait(wait_ns / _NS)
                continue
            k_last = k + 1
            while t0 + (k_last + 1) * _NS * 1_000_000 // hz_u <= now:
                k_last += 1
            if k_last - k > max_n:
                k = k_last - 1
            for _ in range(k_last - k):
                now = clock.now().nanoseconds
                st.sec, st.nanosec = divmod(now, _NS)
                vec.x, vec.y, vec.z = stream_rate(now)
                pub.publish(msg)
                sent[0] += 1
            k = k_last

    t_start = time.monotonic()
    pacer = threading.Thread(target=pace, name="streamer_pacer", daemon=True)
    pacer.start()
    try:
        while not stop.is_set():
            stop.wait(0.1)
    finally:
        stop.set()
        pacer.join(timeout=2.0)
        node.destroy_node()
        rclpy.try_shutdown()
    elapsed = time.monotonic() - t_start
    return {"kind": kind, "hz": hz, "sent": sent[0], "seconds": elapsed, "sent_hz": sent[0] / elapsed}


def start_streamer(script: str, kind: str, hz: float, env: dict):
    """``script --streamer KIND HZ`` as a child process (its summary on stdout at the end)."""
    import subprocess

    return subprocess.Popen([sys.executable, script, "--streamer", kind, repr(float(hz))], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def stop_streamer(proc) -> dict | None:
    """SIGINT the streamer; its summary (``None`` if it failed)."""
    import json
    import signal
    import subprocess

    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        out, err = proc.communicate(timeout=15)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        return None
    try:
        return json.loads(out.strip().splitlines()[-1])
    except (ValueError, IndexError):
        sys.stderr.write(f"streamer failed (exit {proc.returncode}): {err[-2000:]}\n")
        return None


# --------------------------------------------------------------------------- one core busy
_SPIN = "import sys\nprint('spinning', flush=True)\nwhile True:\n    pass\n"


class Spinner:
    """A competing process spinning on a core (a busy loop, default priority, not pinned) while in use.

    What a simulator beside the node does to a small machine: on 2 cores it holds one. ``with
    Spinner() as s: ...`` starts it (returns once it spins) and stops it at the end; ``s.cpu_share``
    is its CPU time over its wall time (about 1.0 when it had its core), read when it stops.
    """

    #: seconds it spins before ``with`` hands over (the scheduler has placed it by then)
    SETTLE_S = 0.2

    def __init__(self):
        self.proc = None
        self.cpu_share = float("nan")

    def __enter__(self):
        import subprocess

        self.proc = subprocess.Popen([sys.executable, "-c", _SPIN], stdout=subprocess.PIPE, text=True)
        self.proc.stdout.readline()  # it spins from here
        self._t0, self._c0 = time.monotonic(), self._cpu_s()
        time.sleep(self.SETTLE_S)  # on its core before the measurement starts
        return self

    def _cpu_s(self) -> float:
        fields = open(f"/proc/{self.proc.pid}/stat").read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

    def __exit__(self, *exc):
        try:
            self.cpu_share = (self._cpu_s() - self._c0) / max(time.monotonic() - self._t0, 1e-9)
        except OSError:
            pass
        self.proc.kill()
        self.proc.wait()
        self.proc.stdout.close()
        return False
