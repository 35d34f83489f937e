"""Built-in demo: a rate profile of steps and sines on all three axes, and its summary.

``gyro-sim demo`` starts the node (installed executable, separate process, ``record:=true``),
publishes :func:`profile` on ``angular_rate_cmd`` from this process, stops the node with
SIGINT (which finalises the MCAP file) and prints commanded vs measured rate per axis over
the settled constant segments, the noise, and where the recording is.

:func:`check_args` validates everything before the node starts: ``--duration``
(finite, > 0, at most :data:`MAX_DURATION_S`, and the recorded ``/imu`` that
the summary reads back must fit in memory), ``--rate-hz`` (the node's
``rate_hz`` range) and ``--out-dir`` (a writable directory).
"""
from __future__ import annotations

import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

BASE_DURATION_S = 20.0
#: longest demo (s): it runs in real time; longer runs: the node itself, or ``gyro-sim simulate``
MAX_DURATION_S = 86400.0
#: memory per /imu sample read back by :func:`summary` (arrays of stamps, rates, covariance, frame ids; x2)
_SUMMARY_BYTES_PER_SAMPLE = 2 * 160
#: (start, end) on the 20 s base, and either a constant rate (rad/s, per axis) or sines
#: ((amplitude rad/s, frequency Hz) per axis). Times scale with the demo duration.
SEGMENTS = (
    (0.0, 2.0, "const", (0.0, 0.0, 0.0)),
    (2.0, 5.0, "const", (0.5, -0.3, 0.2)),
    (5.0, 8.0, "const", (-0.5, 0.3, 1.0)),
    (8.0, 10.0, "const", (0.0, 0.0, 0.0)),
    (10.0, 16.0, "sine", ((0.4, 0.5), (0.3, 1.0), (0.2, 2.0))),
    (16.0, 20.0, "const", (1.0, 1.0, -1.0)),
)


def segments(duration_s: float = BASE_DURATION_S):
    k = duration_s / BASE_DURATION_S
    return [(a * k, b * k, kind, val) for a, b, kind, val in SEGMENTS]


def profile(t_s: float, duration_s: float = BASE_DURATION_S) -> tuple[float, float, float]:
    """Commanded body rate (rad/s) at ``t_s`` seconds into the demo."""
    for a, b, kind, val in segments(duration_s):
        if a <= t_s < b:
            if kind == "const":
                return tuple(float(v) for v in val)
            return tuple(amp * math.sin(2 * math.pi * f * (t_s - a)) for amp, f in val)
    return (0.0, 0.0, 0.0)


def node_command() -> list[str]:
    """How to start the node: ``<prefix>/lib/gyro_sim/node`` (as ``ros2 run``), else ``-m``."""
    try:
        from ament_index_python.packages import get_package_prefix

        exe = Path(get_package_prefix("gyro_sim")) / "lib" / "gyro_sim" / "node"
        if exe.is_file() and os.access(exe, os.X_OK):
            return [str(exe)]
    except (ImportError, LookupError, ValueError):  # PackageNotFoundError is a KeyError
        pass
    return [sys.executable, "-m", "ros_node.node"]


def node_env() -> dict:
    env = dict(os.environ)
    # as an activated venv: the executable's `#!/usr/bin/env python3` finds this interpreter
    env["PATH"] = os.path.dirname(sys.executable) + os.pathsep + env.get("PATH", "")
    env["PYTHONUNBUFFERED"] = "1"
    return env


def check_args(duration_s: float, out_dir, rate_hz: float) -> None:
    """One-line errors (``UserError``) for demo options, before any process starts (see module doc)."""
    from gyro_sim.cli.app import check_output_dir
    from gyro_sim.validation import ResourceLimitError, UserError, check_memory
    from ros_node.params import PARAMETERS

    if not (math.isfinite(duration_s) and duration_s > 0):
        raise UserError(f"--duration {duration_s!r}: must be a finite number of seconds > 0")
    if duration_s > MAX_DURATION_S:
        raise ResourceLimitError(f"--duration {duration_s:g} s: the demo runs in real time, at most "
                                 f"{MAX_DURATION_S:g} s; for longer runs use gyro-sim simulate")
    lo, hi = next(p.range for p in PARAMETERS if p.name == "rate_hz")
    if not (math.isfinite(rate_hz) and lo <= rate_hz <= hi):
        raise UserError(f"--rate-hz {rate_hz!r}: the node's rate_hz must lie in [{lo:g}, {hi:g}] Hz")
    check_memory(duration_s * rate_hz * _SUMMARY_BYTES_PER_SAMPLE,
                 f"--duration {duration_s:g} s at --rate-hz {rate_hz:g} Hz (summary of the recorded /imu)",
                 "shorten --duration")
    check_output_dir(out_dir, "--out-dir")


def run(duration_s: float = BASE_DURATION_S, out_dir="recordings", rate_hz: float = 400.0,
        cmd_hz: float = 100.0, node_args=(), out=print) -> int:
    check_args(duration_s, out_dir, rate_hz)
    import rclpy
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.qos import qos_profile_sensor_data
    from rclpy.signals import SignalHandlerOptions
    from sensor_msgs.msg import Imu

    out_dir = Path(out_dir).resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    log_path = out_dir / "gyro_sim_demo_node.log"
    args = node_command() + ["--ros-args", "-p", "record:=true", "-p", f"record_dir:={out_dir}",
                             "-p", f"rate_hz:={float(rate_hz)!r}", *node_args]
    out(f"starting node: {' '.join(args)}  (ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID')}, "
        f"log {log_path})")
    log = open(log_path, "wb")
    proc = subprocess.Popen(args, env=node_env(), stdout=log, stderr=subprocess.STDOUT)
    rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)
    interrupted = False
    try:
        node = rclpy.create_node("gyro_sim_demo")
        pub = node.create_publisher(Vector3Stamped, "angular_rate_cmd", 10)
        got = []
        node.create_subscription(Imu, "imu", lambda m: got.append(1), qos_profile_sensor_data)
        end = time.monotonic() + 60.0
        while not got or pub.get_subscription_count() < 1:
            if proc.poll() is not None:
                raise ValueError(f"node exited with status {proc.returncode}:\n"
                                 + log_path.read_text(errors="replace")[-2000:])
            if time.monotonic() > end:
                raise ValueError("node did not come up within 60 s:\n"
                                 + log_path.read_text(errors="replace")[-2000:])
            rclpy.spin_once(node, timeout_sec=0.05)
        clock = node.get_clock()
        t0_ns = clock.now().nanoseconds
        out(f"node up; publishing the demo profile for {duration_s:g} s")
        period = 1.0 / cmd_hz
        wall0 = time.monotonic()
        k = 0
        msg = Vector3Stamped()
        msg.header.frame_id = "base_link"
        try:
            while True:
                now_ns = clock.now().nanoseconds
                t = (now_ns - t0_ns) / 1e9
                if t >= duration_s:
                    break
                msg.header.stamp = clock.now().to_msg()
                msg.vector.x, msg.vector.y, msg.vector.z = profile(t, duration_s)
                pub.publish(msg)
                k += 1
                rclpy.spin_once(node, timeout_sec=0.0)
                delay = wall0 + k * period - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                if proc.poll() is not None:
                    raise ValueError(f"node exited during the demo with status {proc.returncode}")
        except KeyboardInterrupt:
            interrupted = True
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        log.close()
    text = log_path.read_text(errors="replace")
    m = re.findall(r"recording finalised: (\S+\.mcap)", text) or re.findall(r"recording to (\S+\.mcap)", text)
    if not m:
        raise ValueError("the node wrote no recording:\n" + text[-2000:])
    path = Path(m[-1])
    out(summary(path, t0_ns, duration_s))
    return 130 if interrupted else 0


def summary(path, t0_ns: int, duration_s: float) -> str:
    """Commanded vs measured per axis over settled constant segments, noise, file."""
    from ros_node import recorder as R

    stamps, rates, cov, _ = R.read_imu(path)
    try:
        bw = float(np.min(R.read_metadata(path)["figures"]["bandwidth_hz"]))
    except (LookupError, TypeError, ValueError):
        bw = None
    settle = max(0.3, 5.0 / (2 * math.pi * bw)) if bw else 0.5
    t = (stamps - t0_ns) / 1e9
    lines = [f"gyro-sim demo: {len(stamps)} /imu samples recorded in {path}",
             f"  settled constant segments (first {settle:.2f} s after each step skipped), rad/s:",
             "    t [s]          commanded (x, y, z)        measured mean (x, y, z)         error"]
    resid = []
    for a, b, kind, val in segments(duration_s):
        if kind != "const":
            continue
        sel = (t >= a + settle) & (t < b - 0.05)
        if sel.sum() < 5:
            continue
        meas = rates[sel].mean(axis=0)
        cmd = np.asarray(val, float)
        resid.append(rates[sel] - meas)
        lines.append(f"    {a:5.1f}-{b:5.1f}  ({cmd[0]:+.3f}, {cmd[1]:+.3f}, {cmd[2]:+.3f})  "
                     f"({meas[0]:+.4f}, {meas[1]:+.4f}, {meas[2]:+.4f})  "
                     f"max |err| {np.max(np.abs(meas - cmd)):.2e}")
    if resid:
        r = np.concatenate(resid)
        std = r.std(axis=0)
        stated = np.sqrt(np.median(cov, axis=0)) if len(cov) else np.full(3, np.nan)
        lines.append(f"  noise std (x, y, z): {std[0]:.3e}, {std[1]:.3e}, {std[2]:.3e} rad/s "
                     f"(covariance states {stated[0]:.3e}, {stated[1]:.3e}, {stated[2]:.3e})")
    if len(stamps) > 1:
        d = np.diff(stamps) / 1e9
        lines.append(f"  output rate {1 / np.median(d):.1f} Hz, samples missing "
                     f"{max(0, int(round((stamps[-1] - stamps[0]) / 1e9 / np.median(d))) + 1 - len(stamps))}")
    lines.append(f"  MCAP: {path}  (replay: gyro-sim replay {path})")
    return "\n".join(lines)
