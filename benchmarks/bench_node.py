"""Real-time benchmark of the gyro_sim node against a bare rclpy publisher (issues: ROS 2 node, 16).

Each case measures, **in the same run**, two publishers one after the other, each with the same
*separate-process* subscriber (same code, same warmup, same ``--duration`` window) and, in a
streaming case, the same *separate-process* input stream:

1. a **bare rclpy publisher** of a filled ``sensor_msgs/Imu`` on ``imu`` at the case's rate, the
   reference of the CPU target. It is this script itself in the hidden mode
   ``--bare-publisher RATE``. It paces like a careful bare publisher and like the gyro_sim node
   does (:mod:`ros_node.node`): a pacer thread sleeps to an integer-nanosecond grid
   ``t0 + k / rate`` of the node clock and publishes each due sample with its grid stamp (the
   node wakes ``compute_ahead_s`` earlier to emulate, then sleeps to the same grid point), with
   ``sys.setswitchinterval(0.0002)``, while the main thread spins an executor. In a streaming
   case it also subscribes to the stream (the node's input type, best effort, keep-last 100)
   through rclpy's executor, as a plain rclpy node does, and publishes the latest value it
   received. It counts ticks, late ticks and dropped samples like the node and reports them, with
   the inputs received, on a 1 Hz ``/diagnostics``. Pacing, middleware and interpreter costs are
   therefore the same in both runs; the input's are not: the node takes its input at each tick
   outside the executor (:mod:`ros_node.polled_input`), which costs less per message than the
   executor's callback, so in a streaming case the ratio is the emulation's cost less that saving;
2. the **gyro_sim node** through its installed executable (``axes`` as given, default device,
   the case's ``rate_hz`` and ``input_type``).

Cases (``--rates`` gives the held ones, ``--streams`` the streaming ones; issue 16):

* ``held<R>``: no input, the node holds its rate; output at R Hz;
* ``cmd100``: a 100 Hz sine command stream on ``angular_rate_cmd`` (Vector3Stamped), node at 400 Hz;
* ``imu400``: a truth ``sensor_msgs/Imu`` on ``imu_truth`` at 400 Hz, node at 400 Hz, ``input_type:=imu``;
* ``imu1k``: truth Imu at 1 kHz into a 1 kHz node (``rate_hz:=1000.0``, ``input_type:=imu``).

The stream comes from a third process, this script in the hidden mode ``--streamer KIND HZ``
(:func:`_common.streamer`): a paced thread, each message stamped with the current time, the rate
a sine per axis (1 rad/s; 2, 3, 5 Hz) that changes in every message.

It prints one table, two rows per case:

* input rate received (from each publisher's /diagnostics ``accepted`` counter),
* achieved publish rate (own count from /diagnostics) and delivered rate (subscriber), and the
  share of the expected samples (``rate x window``) the subscriber received,
* p50 / p99 / max period jitter: |inter-arrival time - 1/rate| at the subscriber (reception times),
* pub late: the most a sample was written after its stamp (the DDS source timestamp of the
  message minus its header stamp, both the publisher's clock): a stall of the publisher shows
  here, a stall of the subscriber only in the jitter,
* share of late ticks (ticks that had to publish more than one sample), dropped samples, stamp gaps,
* CPU share of each publisher process (utime + stime from /proc/<pid>/stat over the window,
  % of one core) and, on the node row, the ratio node / bare publisher.

Then the targets per case with PASS / FAIL (issue 16): node CPU <= 2x the bare publisher's,
>= 99.5 % of the samples received, late ticks and p99 jitter no worse than the bare publisher's;
and the node's input figures from /diagnostics (``input rate [Hz]``, ``latency mean [s]``,
``latency p99 [s]``, ``lock wait max [s]``, ``queue wait max [s]`` in "<node>: input"), where it
reports them.

    python benchmarks/bench_node.py [--duration 20] [--rates 400 1000] [--streams cmd100 imu400 imu1k]
                                    [--axes 3] [--json out.json] [--repeat N] [--busy]
                                    [--together [--aa]] [--node-param NAME:=VALUE ...]

``--together`` runs the two publishers **at once** instead of one after the other: the bare one in
the namespace ``/bench_bare``, the node in ``/bench_node`` (its input remapped to the one stream), one
subscriber each, both windows the same seconds of the system clock (the subscribers wait for the
parent's start instant). A stall of the machine -- on a VM the host's, which sets the late ticks
and the p99 jitter of any publisher here -- then falls on both, and the late-tick and jitter
comparison is paired second by second rather than between two windows a minute apart, whose
machines differ by several times. Both publishers share the CPUs with the stream and two
subscribers, so the figures are those of a loaded machine. ``--aa`` (with ``--together``) puts a
second bare publisher in the node's place: the A/A calibration, how far two identical publishers'
figures differ in the same seconds; ``--repeat`` prints the per-run paired ratios (median, range,
geometric mean), the figures to compare between an A/B and an A/A run.

The subscriber's window and jitter are over the middleware's reception timestamps
(``received_timestamp`` of the message info, system clock), not the times its own executor
handed it the messages: the subscriber's own lag on a loaded machine shows neither as a gap nor as
a burst, and a window closes on what arrived within it.

With ``--busy`` the same cases run again while a competing process spins on a core for the whole of
each case (:class:`_common.Spinner`, issue 19), and a last table gives the node's late ticks,
dropped samples and received share busy against idle (from the same run) with their ratio.

``--rates`` / ``--streams`` with no value skip that group. ``--repeat N`` runs the whole set N
times (the cases interleaved) and adds, per case and figure, the median and range over the runs and
in how many of them the node met its target: one run's p99 jitter or late-tick share of either
publisher moves by several times between runs on a 2-core machine, so a single comparison of two
such figures says little. The 1 kHz late-tick and jitter figures
of the ROS 2 node issue are over 60 s: use ``--duration 60`` for them. Loopback only, own
ROS_DOMAIN_ID.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from _common import (  # benchmarks/ is the script directory
    STREAM_TOPICS,
    Spinner,
    input_qos,
    ros_env,
    start_streamer,
    stop_streamer,
    stream_message,
    streamer,
)

_NS = 1_000_000_000
#: the limit on the CPU ratio node / bare publisher (issues: ROS 2 node, 16)
RATIO_LIMIT = 2.0
#: the least share of the expected samples the subscriber must receive (issue 16)
RECEIVED_MIN = 0.995
#: streaming cases: name -> (output rate [Hz], (stream kind, stream rate [Hz]), node parameters)
STREAMS = {
    "cmd100": (400.0, ("cmd", 100.0), {}),
    "imu400": (400.0, ("imu", 400.0), {"input_type": "imu"}),
    "imu1k": (1000.0, ("imu", 1000.0), {"input_type": "imu"}),
}
#: the node's input figures in "<node>: input" of /diagnostics (printed where present)
INPUT_FIGURES = ("input rate [Hz]", "latency mean [s]", "latency p99 [s]", "lock wait max [s]",
                 "queue wait max [s]")
BARE_NAME = "bench_bare_publisher"


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _bare_diagnostics(node, c: dict):
    """A 1 Hz /diagnostics with the bare publisher's counters, named and keyed as the node's."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    pub = node.create_publisher(DiagnosticArray, "/diagnostics", 10)
    prefix = node.get_fully_qualified_name().lstrip("/")  # as the node's: "<namespace>/<name>"

    def publish():
        arr = DiagnosticArray()
        arr.header.stamp = node.get_clock().now().to_msg()
        rt = DiagnosticStatus(name=f"{prefix}: real time", values=[
            KeyValue(key=key, value=str(c[name])) for key, name in (
                ("ticks", "ticks"), ("late ticks", "late_ticks"), ("published", "published"),
                ("dropped samples", "dropped_samples"))])
        inp = DiagnosticStatus(name=f"{prefix}: input",
                               values=[KeyValue(key="accepted", value=str(c["accepted"]))])
        arr.status = [rt, inp]
        pub.publish(arr)

    return node.create_timer(1.0, publish)


def bare_publisher(rate: float, kind: str | None, namespace: str = "") -> int:
    """Hidden mode ``--bare-publisher RATE [--bare-input KIND]``: what a bare rclpy Imu publisher costs.

    A minimal rclpy node (like demo_nodes_py's talker) publishing a filled ``sensor_msgs/Imu``
    on ``imu`` with ``qos_profile_sensor_data``. It is paced exactly like the gyro_sim node
    (so that the CPU comparison isolates the emulation cost, not a different pacing scheme):
    a pacer thread sleeps to the grid ``t0 + k / rate`` (integer nanoseconds, node clock) and
    publishes every due sample, each stamped with its grid time, the main thread spins a
    single-threaded executor, and the GIL switch interval is 0.2 ms. With ``kind`` it subscribes
    to that stream (the node's input type, topic and QoS) and publishes the latest value. Ticks,
    late ticks (more than one sample due) and dropped samples (skip ahead beyond 0.5 s, the
    node's default ``max_catchup_s``) go to a 1 Hz /diagnostics. SIGINT / SIGTERM stop it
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
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    node = rclpy.create_node(BARE_NAME, namespace=namespace or None)
    pub = node.create_publisher(Imu, "imu", qos_profile_sensor_data)
    c = dict(ticks=0, late_ticks=0, published=0, dropped_samples=0, accepted=0)
    latest = [(0.01, -0.02, 0.03)]  # the latest input, swapped whole (one reference)
    if kind:
        cls, _, _ = stream_message(kind)
        field = "angular_velocity" if kind == "imu" else "vector"

        def on_input(m):
            v = getattr(m, field)
            latest[0] = (v.x, v.y, v.z)
            c["accepted"] += 1

        node.create_subscription(cls, "/" + STREAM_TOPICS[kind][1], on_input, input_qos())
    _bare_diagnostics(node, c)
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
            c["ticks"] += 1
            k_last = k + 1
            while t0 + (k_last + 1) * _NS * 1_000_000 // rate_uhz <= now:
                k_last += 1
            if k_last - k > max_n:  # too far behind: skip ahead (as the node)
                c["dropped_samples"] += k_last - k - 1
                k = k_last - 1
            if k_last - k > 1:
                c["late_ticks"] += 1
            for j in range(k + 1, k_last + 1):
                st.sec, st.nanosec = divmod(t0 + j * _NS * 1_000_000 // rate_uhz, _NS)
                av.x, av.y, av.z = latest[0]
                pub.publish(msg)
            c["published"] += k_last - k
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


def subscriber(duration: float, warmup: float, topic: str = "imu", prefix: str | None = None,
               sync: bool = False) -> dict:
    """Runs in its own process: ``topic`` arrivals and /diagnostics counters over the window.

    The same code serves both publishers: from each /diagnostics it keeps the "real time" and
    "input" statuses (the node's and the bare publisher's have the same keys where it matters),
    only those named ``<prefix>: ...`` if a prefix is given. The window is over the middleware's
    reception timestamps (system clock), so that this process's own lag shows neither as a gap nor
    as a burst. The samples are taken raw from a polled subscription every 5 ms
    (:class:`ros_node.polled_input.PolledInput`, the stamp read from the bytes), not through the
    executor: a Python message and an executor wake per sample cost a 400 Hz subscriber ~25 % of a
    core, and two of them with ``--together`` saturated the 2-core machine, so that the
    measurement loaded what it measured (at 1 kHz they fell behind and lost a third of the
    samples from the queue, for both publishers alike). With ``sync`` it prints ``READY`` after
    the warmup and starts its window at the system time (ns) it then reads from stdin, so that two
    subscribers measure the same seconds (``--together``).
    """
    import numpy as np
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Imu

    from ros_node.polled_input import PolledInput, decode_input

    rclpy.init(args=[])
    node = rclpy.create_node("bench_subscriber")
    arr, stamps, diags = [], [], []
    qos = QoSProfile(depth=2000, history=HistoryPolicy.KEEP_LAST,
                     reliability=ReliabilityPolicy.BEST_EFFORT)

    sources = []
    imu_sub = PolledInput(node, Imu, topic, qos)  # raw, polled: no executor wake or Python message per sample

    def drain() -> None:
        while (got := imu_sub.take_raw()) is not None:
            raw, info = got
            arr.append(info["received_timestamp"])  # when the middleware got it (system clock), not when taken
            stamps.append(decode_input(raw, Imu)[0])
            sources.append(info["source_timestamp"])  # when the publisher wrote it (its clock = the stamps')

    def spin(until_ns: int, poll_s: float = 0.005) -> None:
        """Drain the samples every ``poll_s`` and spin the executor (/diagnostics only) every 50 ms, until
        ``until_ns`` (system clock)."""
        next_spin = 0
        while True:
            drain()
            now = time.time_ns()
            if now >= until_ns:
                return
            if now >= next_spin:
                rclpy.spin_once(node, timeout_sec=0.0)
                next_spin = now + 50_000_000
            time.sleep(poll_s)

    def on_diag(m):
        by = {st.name.rsplit(": ", 1)[-1]: {kv.key: kv.value for kv in st.values} for st in m.status
              if prefix is None or st.name.startswith(prefix + ": ")}
        if "real time" in by:
            diags.append((time.time_ns(), {"rt": by["real time"], "input": by.get("input", {})}))

    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 50)
    end = time.monotonic() + 60
    while not arr and time.monotonic() < end:
        spin(time.time_ns() + 50_000_000)
    spin(time.time_ns() + int(warmup * _NS))
    if sync:  # the window starts when the parent says (both subscribers of --together alike)
        print("READY", flush=True)
        t_start = int(sys.stdin.readline())
    else:
        t_start = time.time_ns()
    t_end = t_start + int(duration * _NS)
    print("WINDOW_START", flush=True)
    spin(t_end + _NS // 2)  # then half a second more: what the queue still holds
    print("WINDOW_END", flush=True)
    n_d = len(diags)
    end = time.monotonic() + 2.5  # one more diagnostics
    while n_d and len(diags) <= n_d and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.01)
    # the window by reception time: the subscriber's own executor lag is neither a gap nor a burst
    order = np.argsort(np.asarray(arr, dtype=np.int64), kind="stable")
    rx = np.asarray(arr, dtype=np.int64)[order]
    i0, i1 = int(np.searchsorted(rx, t_start)), int(np.searchsorted(rx, t_end))
    arr = rx.tolist()
    stamps = np.asarray(stamps, dtype=np.int64)[order].tolist()
    sources = np.asarray(sources, dtype=np.int64)[order].tolist()
    d0 = sum(1 for t, _ in diags if t < t_start)
    imu_sub.destroy()  # not the node's: destroy_node would leave it
    node.destroy_node()
    rclpy.try_shutdown()
    return {"arrivals_ns": arr[i0:i1], "stamps_ns": stamps[i0:i1], "sources_ns": sources[i0:i1], "window_s": duration,
            "diag_first": diags[d0 - 1][1] if d0 else None, "diag_last": diags[-1][1] if d0 else None,
            "diag_span_s": ((diags[-1][0] - diags[d0 - 1][0]) / 1e9) if d0 else None}


def _stop(proc, sig=signal.SIGINT, timeout=15.0) -> None:
    if proc.poll() is None:
        proc.send_signal(sig)
    try:
        proc.wait(timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def _diag_figures(res: dict) -> dict:
    """Rates and counts from the first and last /diagnostics around the window."""
    out = {"published_hz": None, "late_tick_share": None, "dropped_samples": None, "input_hz": None,
           "input_figures": {}}
    a, b, span = res["diag_first"], res["diag_last"], res["diag_span_s"]
    if not (a and b and span):
        return out
    ra, rb = a["rt"], b["rt"]
    dticks = int(rb["ticks"]) - int(ra["ticks"])
    out["published_hz"] = (int(rb["published"]) - int(ra["published"])) / span
    out["late_tick_share"] = (int(rb["late ticks"]) - int(ra["late ticks"])) / max(dticks, 1)
    out["dropped_samples"] = int(rb["dropped samples"]) - int(ra["dropped samples"])
    if "accepted" in a["input"] and "accepted" in b["input"]:
        out["input_hz"] = (int(b["input"]["accepted"]) - int(a["input"]["accepted"])) / span
    out["input_figures"] = {k: b["input"][k] for k in INPUT_FIGURES if k in b["input"]}
    return out


def _measure(cmd: list, rate: float, duration: float, env: dict, warmup: float, stream=None) -> dict:
    """Start the stream (if any), ``cmd`` (a publisher) and the subscriber; the publisher's CPU over the window."""
    import tempfile

    feed = start_streamer(__file__, *stream, env) if stream else None
    log = tempfile.TemporaryFile()
    pub = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=log)
    sub = subprocess.Popen([sys.executable, __file__, "--subscriber", "--duration", str(duration),
                            "--warmup", str(warmup)], env=env, stdout=subprocess.PIPE, text=True)
    try:
        line = sub.stdout.readline()
        if "WINDOW_START" not in line:
            log.seek(0)
            raise RuntimeError(f"subscriber failed: {line!r} (publisher exit code {pub.poll()}): "
                               f"{log.read()[-3000:].decode(errors='replace')}")
        c0, w0 = _cpu_s(pub.pid), time.monotonic()
        line = sub.stdout.readline()
        c1, w1 = _cpu_s(pub.pid), time.monotonic()
        res = json.loads(sub.stdout.read())
        sub.wait(30)
    finally:
        _stop(sub, signal.SIGKILL, 5.0)
        _stop(pub)
        fed = stop_streamer(feed) if feed else None
        log.close()
    return _figures(res, rate, 100.0 * (c1 - c0) / (w1 - w0), fed)


#: ``--together``: each publisher in its own namespace, its /diagnostics statuses named by this prefix
TOGETHER = {"bare": ("/bench_bare", f"bench_bare/{BARE_NAME}"), "node": ("/bench_node", "bench_node/gyro_sim")}
#: ``--aa``: the second bare publisher takes the node's place (namespace and subscriber)
AA_PREFIX = f"bench_node/{BARE_NAME}"


def _measure_together(cmds: dict, rate: float, duration: float, env: dict, warmup: float,
                      stream=None, prefixes: dict | None = None) -> dict:
    """``--together``: both publishers at once, one subscriber each, the same window and stream.

    ``cmds`` maps "bare" / "node" to a publisher's command (already in its :data:`TOGETHER`
    namespace). Both subscribers report ``READY`` after their warmup; the window then starts at
    one instant of the system clock for both, so a stall of
    the machine falls on both publishers alike and the comparison is paired second by second.
    """
    import tempfile

    prefixes = prefixes or {}
    feed = start_streamer(__file__, *stream, env) if stream else None
    logs = {k: tempfile.TemporaryFile() for k in cmds}
    pubs = {k: subprocess.Popen(c, env=env, stdout=subprocess.DEVNULL, stderr=logs[k]) for k, c in cmds.items()}
    subs = {k: subprocess.Popen([sys.executable, __file__, "--subscriber", "--duration", str(duration),
                                 "--warmup", str(warmup), "--topic", TOGETHER[k][0] + "/imu",
                                 "--diag-prefix", prefixes.get(k, TOGETHER[k][1]), "--sync"],
                                env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
            for k in cmds}
    try:
        for k, sub in subs.items():
            line = sub.stdout.readline()
            if "READY" not in line:
                logs[k].seek(0)
                raise RuntimeError(f"{k} subscriber failed: {line!r} (publisher exit code {pubs[k].poll()}): "
                                   f"{logs[k].read()[-3000:].decode(errors='replace')}")
        t_go = time.time_ns() + _NS // 5  # the subscribers' window (reception times, system clock)
        for sub in subs.values():
            sub.stdin.write(f"{t_go}\n")
            sub.stdin.flush()
        time.sleep(max(0.0, (t_go - time.time_ns()) / _NS))
        c0, w0 = {k: _cpu_s(p.pid) for k, p in pubs.items()}, time.monotonic()
        time.sleep(duration)
        c1, w1 = {k: _cpu_s(p.pid) for k, p in pubs.items()}, time.monotonic()
        res = {}
        for k, sub in subs.items():
            out = sub.communicate(timeout=60)[0]
            res[k] = json.loads(out.split("WINDOW_END", 1)[1])
    finally:
        for sub in subs.values():
            _stop(sub, signal.SIGKILL, 5.0)
        for p in pubs.values():
            _stop(p)
        fed = stop_streamer(feed) if feed else None
        for log in logs.values():
            log.close()
    return {k: _figures(res[k], rate, 100.0 * (c1[k] - c0[k]) / (w1 - w0), fed) for k in cmds}


def _figures(res: dict, rate: float, cpu_percent: float, fed) -> dict:
    """One publisher's row: the subscriber's arrivals and stamps, its CPU over the window, its /diagnostics."""
    import numpy as np

    arr = np.asarray(res["arrivals_ns"], dtype=np.int64)
    st = np.asarray(res["stamps_ns"], dtype=np.int64)
    period = 1.0 / rate
    jit = np.abs(np.diff(arr) / 1e9 - period) if len(arr) > 2 else np.array([np.nan])
    out = {"rate_hz": rate, "window_s": res["window_s"],
           "delivered_hz": len(arr) / res["window_s"],
           "received_share": len(arr) / (rate * res["window_s"]),
           "stamp_span_hz": (len(st) - 1) / ((st[-1] - st[0]) / 1e9) if len(st) > 1 else float("nan"),
           "stamp_gaps": int(np.sum(np.diff(st) > 1.5 * period * _NS)) if len(st) > 1 else 0,
           "jitter_p50_ms": float(np.percentile(jit, 50) * 1e3),
           "jitter_p99_ms": float(np.percentile(jit, 99) * 1e3),
           "jitter_max_ms": float(np.max(jit) * 1e3),
           # written this long after its stamp at most: a publisher's stall shows here, a subscriber's not
           "publish_late_max_ms": float(np.max(np.asarray(res["sources_ns"], dtype=np.int64) - st) / 1e6)
           if len(st) else float("nan"),
           "cpu_percent_of_one_core": cpu_percent,
           "stream": fed}
    out.update(_diag_figures(res))
    return out


def run_case(name: str, rate: float, stream, params: dict, axes: int, duration: float, domain: int,
             warmup: float, together: bool = False, aa: bool = False) -> tuple[dict, dict]:
    """One case: the bare publisher, then the gyro_sim node (installed executable), same stream;
    with ``together`` both at once (:func:`_measure_together`); with ``aa`` (and ``together``) a
    second bare publisher in the node's place: the A/A calibration of the paired comparison."""
    from ament_index_python.packages import get_package_prefix

    env = ros_env(domain)
    os.environ["AMENT_PREFIX_PATH"] = env["AMENT_PREFIX_PATH"]
    bare_cmd = [sys.executable, __file__, "--bare-publisher", repr(float(rate))]
    if stream:
        bare_cmd += ["--bare-input", stream[0]]
    exe = Path(get_package_prefix("gyro_sim")) / "lib" / "gyro_sim" / "node"
    node_cmd = [str(exe), "--ros-args", "-p", f"rate_hz:={float(rate)!r}", "-p", f"axes:={axes}"]
    for k, v in params.items():
        node_cmd += ["-p", f"{k}:={v}"]
    if together:
        if aa:
            node_cmd = bare_cmd + ["--bare-namespace", TOGETHER["node"][0]]
        bare_cmd += ["--bare-namespace", TOGETHER["bare"][0]]
        if not aa:
            node_cmd += ["-r", f"__ns:={TOGETHER['node'][0]}"]
            if stream:  # the node's input topic is relative: the one stream for both
                topic = STREAM_TOPICS[stream[0]][1]
                node_cmd += ["-r", f"{topic}:=/{topic}"]
        both = _measure_together({"bare": bare_cmd, "node": node_cmd}, rate, duration, env, warmup, stream,
                                 {"node": AA_PREFIX} if aa else None)
        bare, node = both["bare"], both["node"]
    else:
        bare = _measure(bare_cmd, rate, duration, env, warmup, stream)
        node = _measure(node_cmd, rate, duration, env, warmup, stream)
    bare.update(case=name, publisher="bare", together=together)
    node.update(case=name, publisher="bare2" if aa else "node", axes=axes, together=together)
    cb = bare["cpu_percent_of_one_core"]
    node["bare_cpu_percent_of_one_core"] = cb
    node["cpu_ratio_node_over_bare"] = node["cpu_percent_of_one_core"] / cb if cb > 0 else None
    node["targets"] = targets(bare, node)
    return bare, node


def targets(bare: dict, node: dict) -> dict:
    """Issue 16's targets for one case: name -> (node value, limit, met); None where not measured."""
    def check(v, limit, ok):
        return None if v is None or limit is None else (v, limit, bool(ok(v, limit)))

    le = lambda v, lim: v <= lim
    return {"cpu_ratio": check(node["cpu_ratio_node_over_bare"], RATIO_LIMIT, le),
            "received_share": check(node["received_share"], RECEIVED_MIN, lambda v, lim: v >= lim),
            "late_tick_share": check(node["late_tick_share"], bare["late_tick_share"], le),
            "jitter_p99_ms": check(node["jitter_p99_ms"], bare["jitter_p99_ms"], le)}


def _f(v, fmt: str, width: int, unit: str = "") -> str:
    return (format(v, fmt) + unit if v is not None else "-").rjust(width)


def print_row(row: dict) -> None:
    late, ratio = row["late_tick_share"], row.get("cpu_ratio_node_over_bare")
    print(f"{row['case']:>8} {row['publisher']:>4} {_f(row['input_hz'], '.1f', 8, 'Hz')} "
          f"{_f(row['published_hz'], '.1f', 10, 'Hz')} {row['delivered_hz']:8.1f}Hz "
          f"{100 * row['received_share']:8.2f}% {row['jitter_p50_ms']:8.3f}ms {row['jitter_p99_ms']:6.3f}ms "
          f"{row['jitter_max_ms']:6.2f}ms {row['publish_late_max_ms']:8.2f}ms "
          f"{_f(None if late is None else 100 * late, '.2f', 10, '%')} "
          f"{_f(row['dropped_samples'], 'd', 8)} {row['stamp_gaps']:5d} "
          f"{row['cpu_percent_of_one_core']:6.1f}% {_f(ratio, '.2f', 9)}", flush=True)


def print_targets(nodes: list) -> None:
    fmt = {"cpu_ratio": ("CPU node/bare", lambda v: f"{v:.2f}x", "<="),
           "received_share": ("received", lambda v: f"{100 * v:.2f}%", ">="),
           "late_tick_share": ("late ticks", lambda v: f"{100 * v:.3f}%", "<="),
           "jitter_p99_ms": ("p99 jitter", lambda v: f"{v:.3f}ms", "<=")}
    print(f"\ntargets (issue 16): node CPU <= {RATIO_LIMIT:g}x the bare publisher's, >= "
          f"{100 * RECEIVED_MIN:g}% of the samples received, late ticks and p99 jitter <= the bare publisher's")
    for node in nodes:
        parts = []
        for key, (label, show, op) in fmt.items():
            t = node["targets"][key]
            parts.append(f"{label} -" if t is None else
                         f"{label} {show(t[0])} {op} {show(t[1])} {'PASS' if t[2] else 'FAIL'}")
        print(f"{node['case']:>8}: " + " | ".join(parts))
    shown = [n for n in nodes if n["input_figures"]]
    if shown:
        print("\nnode input figures (its last /diagnostics of the window, status '<node>: input')")
        for n in shown:
            print(f"{n['case']:>8}: " + ", ".join(f"{k} {v}" for k, v in n["input_figures"].items()))
    else:
        print("\nnode input figures: none in its /diagnostics (keys " + ", ".join(INPUT_FIGURES) + ")")


def print_repeats(runs: dict) -> None:
    """``--repeat N``: per case and figure the medians over the N runs (node / bare) and in how many runs
    the node met its target, so that a comparison within the run-to-run scatter is read as such."""
    keys = (("cpu_ratio", "CPU node/bare", lambda v: f"{v:.2f}x"),
            ("late_tick_share", "late ticks", lambda v: f"{100 * v:.3f}%"),
            ("jitter_p99_ms", "p99 jitter", lambda v: f"{v:.3f}ms"),
            ("received_share", "received", lambda v: f"{100 * v:.2f}%"))
    n = len(next(iter(runs.values())))
    print(f"\nover {n} runs per case (cases interleaved): median node [range] vs median bare [range], "
          "runs that met the target")
    for name, pairs in runs.items():
        parts = []
        for key, label, show in keys:
            ts = [node["targets"][key] for _, node in pairs if node["targets"][key] is not None]
            if not ts:
                continue
            v = sorted(t[0] for t in ts)
            lim = sorted(t[1] for t in ts)
            met = sum(t[2] for t in ts)
            ref = "" if key in ("cpu_ratio", "received_share") else (
                f" vs {show(lim[len(lim) // 2])} [{show(lim[0])}-{show(lim[-1])}]")
            parts.append(f"{label} {show(v[len(v) // 2])} [{show(v[0])}-{show(v[-1])}]{ref} met {met}/{len(ts)}")
        print(f"{name:>8}: " + " | ".join(parts))
    print("paired ratios node / bare per run (--together: the same seconds; --aa: two bare publishers, the "
          "spread two identical ones show here)")
    for name, pairs in runs.items():
        parts = []
        for key, label in (("late_tick_share", "late ticks"), ("jitter_p99_ms", "p99 jitter")):
            r = sorted(n[key] / b[key] for b, n in pairs if n.get(key) is not None and b.get(key))
            if r:
                gm = math.exp(sum(math.log(x) for x in r if x > 0) / max(1, sum(x > 0 for x in r)))
                parts.append(f"{label} median {r[len(r) // 2]:.2f} [{r[0]:.2f}-{r[-1]:.2f}] geometric mean {gm:.2f}")
        print(f"{name:>8}: " + " | ".join(parts))


def busy_pass(cases: list, a, domain: int, idle: list) -> list:
    """``--busy``: every case again with a process spinning on a core throughout; node busy vs idle."""
    print("\none core busy (issue 19): the same cases, a process spinning on a core for the whole of each case")
    rows, pairs = [], []
    for (name, rate, stream, params), node_idle in zip(cases, idle, strict=True):
        with Spinner() as sp:
            bare, node = run_case(name, rate, stream, params, a.axes, a.duration, domain, a.warmup, a.together,
                                  a.aa)
        for r in (bare, node):
            r.update(busy=True, spinner_cpu_share=sp.cpu_share)
            print_row(r)
        rows += [bare, node]
        pairs.append((node_idle, node))
    print(f"\n{'case':>8} {'late ticks idle':>16} {'busy':>8} {'busy/idle':>9} {'dropped idle':>13} {'busy':>6} "
          f"{'received idle':>14} {'busy':>8} {'spinner CPU':>12}")
    for i, b in pairs:
        li, lb = i["late_tick_share"], b["late_tick_share"]
        ratio = lb / li if li and lb is not None else None
        print(f"{b['case']:>8} {_f(None if li is None else 100 * li, '.3f', 16, '%')} "
              f"{_f(None if lb is None else 100 * lb, '.3f', 8, '%')} {_f(ratio, '.1f', 9, 'x')} "
              f"{_f(i['dropped_samples'], 'd', 13)} {_f(b['dropped_samples'], 'd', 6)} "
              f"{100 * i['received_share']:13.2f}% {100 * b['received_share']:7.2f}% "
              f"{100 * b['spinner_cpu_share']:11.0f}%")
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--duration", type=float, default=20.0,
                   help="measurement window per publisher and case [s] (the 1 kHz figures: 60)")
    p.add_argument("--rates", type=float, nargs="*", default=[400.0, 1000.0], help="held cases: output rates")
    p.add_argument("--streams", nargs="*", default=list(STREAMS), choices=list(STREAMS),
                   help="streaming cases")
    p.add_argument("--axes", type=int, default=3)
    p.add_argument("--warmup", type=float, default=2.0)
    p.add_argument("--json", help="also write the results (node and bare rows) here")
    p.add_argument("--repeat", type=int, default=1,
                   help="run the whole set of cases this many times, interleaved; print medians and ranges")
    p.add_argument("--node-param", action="append", default=[], metavar="NAME:=VALUE",
                   help="one more node parameter for every case (repeatable), e.g. compute_ahead_s:=0.0005")
    p.add_argument("--busy", action="store_true", help="then every case again with one core busy (issue 19)")
    p.add_argument("--together", action="store_true",
                   help="run the bare publisher and the node at once (own namespaces, one window), so that "
                        "the machine's stalls fall on both: the late-tick and jitter comparison is paired")
    p.add_argument("--aa", action="store_true",
                   help="with --together: a second bare publisher instead of the node (the A/A calibration: how "
                        "far two identical publishers' late ticks and jitter differ on this machine)")
    p.add_argument("--subscriber", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--topic", default="imu", help=argparse.SUPPRESS)
    p.add_argument("--diag-prefix", help=argparse.SUPPRESS)
    p.add_argument("--sync", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--bare-namespace", default="", help=argparse.SUPPRESS)
    p.add_argument("--bare-publisher", type=float, metavar="RATE", help=argparse.SUPPRESS)
    p.add_argument("--bare-input", choices=list(STREAM_TOPICS), help=argparse.SUPPRESS)
    p.add_argument("--streamer", nargs=2, metavar=("KIND", "HZ"), help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.aa and not a.together:
        p.error("--aa needs --together (the two bare publishers run at once)")
    if a.subscriber:
        print(json.dumps(subscriber(a.duration, a.warmup, a.topic, a.diag_prefix, a.sync)))
        return 0
    if a.bare_publisher is not None:
        return bare_publisher(a.bare_publisher, a.bare_input, a.bare_namespace)
    if a.streamer:
        print(json.dumps(streamer(a.streamer[0], float(a.streamer[1]))), flush=True)
        return 0
    domain = int(os.environ.get("ROS_DOMAIN_ID", os.getpid() % 90 + 5))
    cases = [(f"held{r:g}", r, None, {}) for r in a.rates] + [(s, *STREAMS[s]) for s in a.streams]
    extra = dict(kv.split(":=", 1) for kv in a.node_param)
    cases = [(n, r, st, {**prm, **extra}) for n, r, st, prm in cases]
    print(f"gyro_sim node vs bare rclpy Imu publisher: {a.axes} axes, {a.duration:g} s per publisher "
          f"and case, {os.cpu_count()} CPUs, separate-process subscriber and stream")
    print(f"{'case':>8} {'pub':>4} {'input':>8} {'published':>10} {'delivered':>10} {'received':>9} "
          f"{'jitter p50':>10} {'p99':>8} {'max':>8} {'pub late':>10} {'late ticks':>10} {'dropped':>8} {'gaps':>5} "
          f"{'CPU':>7} {'node/bare':>9}")
    rows, nodes, runs = [], [], {name: [] for name, *_ in cases}
    for rep in range(a.repeat):  # the cases in turn, again and again: drifts of the machine hit all alike
        for name, rate, stream, params in cases:
            bare, node = run_case(name, rate, stream, params, a.axes, a.duration, domain, a.warmup,
                                  a.together, a.aa)
            bare["repeat"] = node["repeat"] = rep
            rows += [bare, node]
            runs[name].append((bare, node))
            if rep == 0:
                nodes.append(node)
            print_row(bare)
            print_row(node)
    print_targets(nodes)
    if a.repeat > 1:
        print_repeats(runs)
    if a.busy:
        rows += busy_pass(cases, a, domain, nodes)
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
