"""Real-time benchmark of the gyro_sim node against a bare rclpy publisher (issue: ROS 2 node).

For each output rate (default 400 and 1000 Hz), **in the same run**, this script measures two
publishers one after the other, each with the same *separate-process* subscriber (same code,
same warmup, same ``--duration`` window):

1. a **bare rclpy publisher** of a filled ``sensor_msgs/Imu`` on ``imu`` at the same rate, the
   reference of the issue's CPU requirement. It is this script itself in the hidden mode
   ``--bare-publisher RATE``. It paces like a careful bare publisher and like the gyro_sim node
   does (:mod:`ros_node.node`): a pacer thread sleeps to an integer-nanosecond grid
   ``t0 + k / rate`` of the node clock and publishes each due sample with its grid stamp, with
   ``sys.setswitchinterval(0.0002)``, while the main thread spins an executor. Pacing,
   middleware and interpreter costs are therefore the same in both runs, and the ratio
   isolates what the emulation costs;
2. the **gyro_sim node** through its installed executable (``axes`` as given, default
   device otherwise).

It prints one table, with two rows per rate:

* achieved publish rate (node only: its own count from /diagnostics) and delivered rate
  (subscriber),
* p50 / p99 / max period jitter: |inter-arrival time - 1/rate| at the subscriber,
* share of late ticks (ticks that had to publish more than one sample) and dropped samples,
  node only (from /diagnostics; the bare publisher has none, shown as ``-``), and stamp gaps,
* CPU share of each publisher process (utime + stime from /proc/<pid>/stat over the window,
  % of one core) and, on the node row, the ratio node / bare publisher.

A CPU summary follows (node, bare, ratio, against the issue's limit ratio <= 2).

    python benchmarks/bench_node.py [--duration 20] [--rates 400 1000] [--axes 3] [--json out.json]

The issue's 1 kHz figures (late ticks <= 0.1 %, jitter p99 <= 0.5 ms) are over 60 s: use
``--duration 60`` for them. Loopback only, own ROS_DOMAIN_ID.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from _common import ros_env  # benchmarks/ is the script directory

_NS = 1_000_000_000
#: the issue's limit on the CPU ratio node / bare publisher
RATIO_LIMIT = 2.0


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def bare_publisher(rate: float) -> int:
    """Hidden mode ``--bare-publisher RATE``: the reference a bare rclpy Imu publisher costs.

    A minimal rclpy node (like demo_nodes_py's talker) publishing a filled ``sensor_msgs/Imu``
    on ``imu`` with ``qos_profile_sensor_data``. It is paced exactly like the gyro_sim node
    (so that the CPU comparison isolates the emulation cost, not a different pacing scheme):
    a pacer thread sleeps to the grid ``t0 + k / rate`` (integer nanoseconds, node clock) and
    publishes every due sample, each stamped with its grid time, the main thread spins a
    single-threaded executor, and the GIL switch interval is 0.2 ms. SIGINT / SIGTERM stop it
    cleanly (exit 0).
    """
    import threading

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import qos_profile_sensor_data
    from rclpy.signals import SignalHandlerOptions
    from sensor_msgs.msg import Imu

    sys.setswitchinterval(0.0002)  # as the node: the pacer gets the GIL back quickly
    rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)  # not a context manager in Jazzy
    stop = threading.Event()

    def on_signal(signum, frame):
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    node = rclpy.create_node("bench_bare_publisher")
    pub = node.create_publisher(Imu, "imu", qos_profile_sensor_data)
    msg = Imu()
    msg.header.frame_id = "imu_link"
    msg.orientation_covariance[0] = -1.0
    msg.linear_acceleration_covariance[0] = -1.0
    msg.angular_velocity_covariance = [1e-6, 0.0, 0.0, 0.0, 1e-6, 0.0, 0.0, 0.0, 1e-6]
    st, av = msg.header.stamp, msg.angular_velocity
    clock = node.get_clock()
    rate_uhz = round(rate * 1_000_000)
    max_n = max(1, int(0.5 * rate))  # the node's default max_catchup_s = 0.5 s

    def pace():
        t0 = clock.now().nanoseconds
        k = 0
        while not stop.is_set():
            now = clock.now().nanoseconds
            wait_ns = t0 + (k + 1) * _NS * 1_000_000 // rate_uhz - now
            if wait_ns > 0:
                stop.wait(wait_ns / _NS)
                continue
            k_last = k + 1
            while t0 + (k_last + 1) * _NS * 1_000_000 // rate_uhz <= now:
                k_last += 1
            if k_last - k > max_n:  # too far behind: skip ahead (as the node)
                k = k_last - 1
            for j in range(k + 1, k_last + 1):
                st.sec, st.nanosec = divmod(t0 + j * _NS * 1_000_000 // rate_uhz, _NS)
                av.x, av.y, av.z = 0.01, -0.02, 0.03
                pub.publish(msg)
            k = k_last

    pacer = threading.Thread(target=pace, name="bare_pacer", daemon=True)
    pacer.start()
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.05)
    finally:
        stop.set()
        pacer.join(timeout=2.0)
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def subscriber(duration: float, warmup: float) -> dict:
    """Runs in its own process: /imu arrivals and /diagnostics counters over the window.

    The same code serves both publishers. Without any /diagnostics (the bare publisher) the
    ``diag_*`` fields are None and no extra wait for a last diagnostics is made.
    """
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Imu

    rclpy.init(args=[])
    node = rclpy.create_node("bench_subscriber")
    arr, stamps, diags = [], [], []
    qos = QoSProfile(depth=2000, history=HistoryPolicy.KEEP_LAST,
                     reliability=ReliabilityPolicy.BEST_EFFORT)

    def on_imu(m):
        arr.append(time.monotonic_ns())
        stamps.append(m.header.stamp.sec * _NS + m.header.stamp.nanosec)

    def on_diag(m):
        for st in m.status:
            if st.name.endswith("real time"):
                d = {kv.key: kv.value for kv in st.values}
                diags.append((time.monotonic_ns(), d))

    node.create_subscription(Imu, "imu", on_imu, qos)
    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 50)
    end = time.monotonic() + 60
    while not arr and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    t_w0 = time.monotonic() + warmup
    while time.monotonic() < t_w0:
        rclpy.spin_once(node, timeout_sec=0.01)
    i0, d0 = len(arr), len(diags)
    print("WINDOW_START", flush=True)
    t_end = time.monotonic() + duration
    while time.monotonic() < t_end:
        rclpy.spin_once(node, timeout_sec=0.01)
    print("WINDOW_END", flush=True)
    i1 = len(arr)
    n_d = len(diags)
    end = time.monotonic() + 2.5  # one more diagnostics (if the publisher has any)
    while n_d and len(diags) <= n_d and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.01)
    node.destroy_node()
    rclpy.try_shutdown()
    return {"arrivals_ns": arr[i0:i1], "stamps_ns": stamps[i0:i1], "window_s": duration,
            "diag_first": diags[d0 - 1][1] if d0 else None, "diag_last": diags[-1][1] if d0 else None,
            "diag_span_s": ((diags[-1][0] - diags[d0 - 1][0]) / 1e9) if d0 else None}


def _measure(cmd: list, rate: float, duration: float, env: dict, warmup: float) -> dict:
    """Start ``cmd`` (a publisher) and the subscriber; the publisher's CPU over the window."""
    import numpy as np

    pub = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    sub = subprocess.Popen([sys.executable, __file__, "--subscriber", "--duration", str(duration),
                            "--warmup", str(warmup)], env=env, stdout=subprocess.PIPE, text=True)
    try:
        line = sub.stdout.readline()
        if "WINDOW_START" not in line:
            raise RuntimeError(f"subscriber failed: {line!r} (publisher exit code {pub.poll()})")
        c0, w0 = _cpu_s(pub.pid), time.monotonic()
        line = sub.stdout.readline()
        c1, w1 = _cpu_s(pub.pid), time.monotonic()
        res = json.loads(sub.stdout.read())
        sub.wait(30)
    finally:
        if sub.poll() is None:
            sub.kill()
            sub.wait()
        pub.send_signal(signal.SIGINT)
        try:
            pub.wait(15)
        except subprocess.TimeoutExpired:
            pub.kill()
            pub.wait()
    arr = np.asarray(res["arrivals_ns"], dtype=np.int64)
    st = np.asarray(res["stamps_ns"], dtype=np.int64)
    period = 1.0 / rate
    jit = np.abs(np.diff(arr) / 1e9 - period) if len(arr) > 2 else np.array([np.nan])
    out = {"rate_hz": rate, "window_s": res["window_s"],
           "delivered_hz": len(arr) / res["window_s"],
           "stamp_span_hz": (len(st) - 1) / ((st[-1] - st[0]) / 1e9) if len(st) > 1 else float("nan"),
           "stamp_gaps": int(np.sum(np.diff(st) > 1.5 * period * _NS)) if len(st) > 1 else 0,
           "jitter_p50_ms": float(np.percentile(jit, 50) * 1e3),
           "jitter_p99_ms": float(np.percentile(jit, 99) * 1e3),
           "jitter_max_ms": float(np.max(jit) * 1e3),
           "cpu_percent_of_one_core": 100.0 * (c1 - c0) / (w1 - w0),
           "published_hz": None, "late_tick_share": None, "dropped_samples": None}
    a, b = res["diag_first"], res["diag_last"]
    if a and b and res["diag_span_s"]:
        dticks = int(b["ticks"]) - int(a["ticks"])
        out["published_hz"] = (int(b["published"]) - int(a["published"])) / res["diag_span_s"]
        out["late_tick_share"] = (int(b["late ticks"]) - int(a["late ticks"])) / max(dticks, 1)
        out["dropped_samples"] = int(b["dropped samples"]) - int(a["dropped samples"])
    return out


def run_rate(rate: float, axes: int, duration: float, domain: int, warmup: float = 2.0) -> dict:
    """The gyro_sim node (installed executable) at ``rate`` with ``axes`` axes."""
    from ament_index_python.packages import get_package_prefix

    env = ros_env(domain)
    os.environ["AMENT_PREFIX_PATH"] = env["AMENT_PREFIX_PATH"]
    exe = Path(get_package_prefix("gyro_sim")) / "lib" / "gyro_sim" / "node"
    cmd = [str(exe), "--ros-args", "-p", f"rate_hz:={float(rate)!r}", "-p", f"axes:={axes}"]
    out = _measure(cmd, rate, duration, env, warmup)
    out.update(publisher="node", axes=axes)
    return out


def run_bare(rate: float, duration: float, domain: int, warmup: float = 2.0) -> dict:
    """The bare rclpy Imu publisher (this script, ``--bare-publisher``) at ``rate``."""
    cmd = [sys.executable, __file__, "--bare-publisher", repr(float(rate))]
    out = _measure(cmd, rate, duration, ros_env(domain), warmup)
    out.update(publisher="bare")
    return out


def _f(v, fmt: str, width: int, unit: str = "") -> str:
    return (format(v, fmt) + unit if v is not None else "-").rjust(width)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--duration", type=float, default=20.0,
                   help="measurement window per publisher and rate [s] (the issue's 1 kHz figures: 60)")
    p.add_argument("--rates", type=float, nargs="+", default=[400.0, 1000.0])
    p.add_argument("--axes", type=int, default=3)
    p.add_argument("--warmup", type=float, default=2.0)
    p.add_argument("--json", help="also write the results (node and bare rows) here")
    p.add_argument("--subscriber", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--bare-publisher", type=float, metavar="RATE", help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.subscriber:
        print(json.dumps(subscriber(a.duration, a.warmup)))
        return 0
    if a.bare_publisher is not None:
        return bare_publisher(a.bare_publisher)
    domain = int(os.environ.get("ROS_DOMAIN_ID", os.getpid() % 90 + 5))
    rows, summary = [], []
    print(f"gyro_sim node vs bare rclpy Imu publisher: {a.axes} axes, {a.duration:g} s per publisher "
          f"and rate, {os.cpu_count()} CPUs, separate-process subscriber")
    hdr = (f"{'rate':>6} {'pub':>4} {'published':>10} {'delivered':>10} {'jitter p50':>10} {'p99':>8} "
           f"{'max':>8} {'late ticks':>10} {'dropped':>8} {'gaps':>5} {'CPU':>7} {'node/bare':>9}")
    print(hdr)
    for r in a.rates:
        bare = run_bare(r, a.duration, domain, a.warmup)
        node = run_rate(r, a.axes, a.duration, domain, a.warmup)
        ratio = (node["cpu_percent_of_one_core"] / bare["cpu_percent_of_one_core"]
                 if bare["cpu_percent_of_one_core"] > 0 else None)
        node["bare_cpu_percent_of_one_core"] = bare["cpu_percent_of_one_core"]
        node["cpu_ratio_node_over_bare"] = ratio
        rows += [bare, node]
        summary.append((r, node["cpu_percent_of_one_core"], bare["cpu_percent_of_one_core"], ratio))
        for row in (bare, node):
            late = row["late_tick_share"]
            print(f"{r:6.0f} {row['publisher']:>4} {_f(row['published_hz'], '.1f', 10, 'Hz')} "
                  f"{row['delivered_hz']:8.1f}Hz {row['jitter_p50_ms']:8.3f}ms {row['jitter_p99_ms']:6.3f}ms "
                  f"{row['jitter_max_ms']:6.2f}ms {_f(None if late is None else 100 * late, '.2f', 10, '%')} "
                  f"{_f(row['dropped_samples'], 'd', 8)} {row['stamp_gaps']:5d} "
                  f"{row['cpu_percent_of_one_core']:6.1f}% "
                  f"{_f(ratio if row is node else None, '.2f', 9)}", flush=True)
    print(f"\nCPU, % of one core (issue: node <= {RATIO_LIMIT:g}x the bare publisher)")
    print(f"{'rate':>6} {'node CPU':>9} {'bare CPU':>9} {'node/bare':>9} {'<= ' + format(RATIO_LIMIT, 'g') + 'x':>6}")
    for r, cn, cb, ratio in summary:
        ok = "-" if ratio is None else ("yes" if ratio <= RATIO_LIMIT else "no")
        print(f"{r:6.0f} {cn:8.1f}% {cb:8.1f}% {_f(ratio, '.2f', 9)} {ok:>6}")
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
