"""Streaming input (issue 16): a truth Imu that changes in every message, at the output rate.

The node (installed executable, ``input_type:=imu``, 400 Hz, 3 axes, the default noisy device)
gets a ground-truth ``sensor_msgs/Imu`` on ``imu_truth`` at 400 Hz for 10 s from a separate
process (this file run as a script, ``--stream``), each message stamped with the current time
and carrying the truth at that time: per axis ``A sin(2 pi f (t - t_ref) + phi)``, A = 1 rad/s,
f = 0.2, 0.25, 0.3 Hz. The test process collects ``/imu`` (best effort, as published) and checks:

* **delivery**: at least 99 % of the samples of the node's grid within the stream (from 0.5 s
  after its start to its end) arrive, with strictly increasing stamps, and none before its stamp
  (receive time on the system clock, the node's clock: the pacer emulates ahead of the stamp but
  publishes at it);
* **tracking**, by block standard errors. The residual is ``e(t_k) = y(t_k) - u(t_k - tau)`` at
  each sample's stamp ``t_k`` (the end of its output period on the node clock), ``u`` the input
  as streamed: the value of the last message sent at or before that time, by its stamp (same
  clock). Held so, a stall of the streamer on a loaded machine (the node then holds the last
  value too) is not counted against the node. ``tau = 11.5 ms`` is the device's own lag: the
  rate filter's group delay (4th-order Butterworth at 50 Hz: 8.3 ms at low frequency) and the
  sense resonance's (Q = 200: ~2 ms), from the middle of the output period whose mean input
  the node holds (the emulator alone, noise off, lags a 0.3 Hz sine by 10.3 ms so), plus the
  node's ``compute_ahead_s`` (1 ms here) and about a millisecond of input latency on an idle
  machine. It is fixed, not fitted: a least-squares fit on these slow sines scatters by ~5 ms
  (it is reported). The means of ``e`` over blocks of 0.25 s (100 samples)
  are compared with the block standard error of the device's noise, ``sigma_b = N / sqrt(T_b)``,
  ``N`` its angle random walk from the emulator's figures (0.0316 rad/s/sqrt(Hz), so
  sigma_b = 0.063 rad/s; measured on the emulator: 0.062-0.064). This is the stated per-sample
  noise (``angular_velocity_covariance``, 0.309 rad/s) seen through the chain's noise
  bandwidth (47.9 Hz = sigma^2 / (2 N^2)): a mean over T has variance sigma^2 / (2 B T). The
  blocks are ~100 filter time constants long, so their means are independent.

  Tolerances: every block mean within ``5 sigma_b`` plus ``max |du/dt| x 10 ms`` (<= 19 mrad/s,
  for the node's input latency), over ~37 blocks x 3 axes a false alarm < 1e-4; and
  ``chi^2 = sum (mean / sigma_b)^2`` below its 1 - 1e-4 quantile. The slow sines (1.9 rad/s^2 at
  most) keep the latency's share within the noise: checked on the emulator fed as the node
  feeds it, chi^2 stays at its dof (84-139 of 111, limit 175) with up to 30 ms of extra input
  latency and fails from 40 ms on; a gain error of 10 % fails it (5 % does not).

It can fail: a node that ignored the input (or held a stale rate) leaves the input itself, up to
1 rad/s = 16 sigma_b, in the block means (chi^2 ~ 14 000 on the emulator); one that fell
behind loses samples or lags by 40 ms or more.
"""
from __future__ import annotations

import json
import math
import subprocess
import sys
import time

import numpy as np
import pytest

pytestmark = pytest.mark.ros

_NS = 1_000_000_000
RATE_HZ = 400.0
STREAM_S = 10.0
AMPLITUDE = 1.0  # rad/s
FREQS_HZ = (0.2, 0.25, 0.3)
PHASES = (0.0, 1.0, 2.0)
SKIP_S = 0.5  # the filters' start-up and the first messages after discovery
BLOCK_S = 0.25
TAU_GRID_S = np.arange(0, 241) * 0.25e-3  # 0..60 ms
TAU_S = 0.0115  # the device's lag (module docstring)
LAG_MISFIT_S = 0.010
#: the pacer emulates 1 ms before each stamp (default 0.5 ms): publishing at the emulation instead of
#: the stamp would then put most samples ~0.5 ms before their stamps at the subscriber
COMPUTE_AHEAD_S = 0.001


def held_input(sent: np.ndarray, t0_ns: int, t_ns: np.ndarray) -> np.ndarray:
    """The input as streamed (rad/s, shape (n, 3)) at node times ``t_ns``: the last value sent at or
    before each time (0 before the first: the node starts at rest)."""
    stamps = t0_ns + sent[:, 0].astype(np.int64)
    j = np.searchsorted(stamps, t_ns, side="right") - 1
    return np.where(j[:, None] >= 0, sent[np.maximum(j, 0), 1:], 0.0)


def stream(rate_hz: float, seconds: float, t_ref_ns: int, out: str) -> dict:
    """``--stream``: truth Imu on ``imu_truth`` once the node's reader matched; paced on a grid.

    Every due message is published (a late wake-up catches up), stamped with the current time,
    with the truth at that time. What was sent, ``(stamp [ns], x, y, z)`` per message, goes to
    ``out`` (``.npy``).
    """
    import rclpy
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import Imu

    rclpy.init(args=[])  # not a context manager in Jazzy
    try:
        node = rclpy.create_node("truth_streamer")
        pub = node.create_publisher(Imu, "imu_truth", qos_profile_sensor_data)
        clock = node.get_clock()
        end = time.monotonic() + 30.0
        while pub.get_subscription_count() < 1 and time.monotonic() < end:
            time.sleep(0.01)
        msg = Imu()
        msg.header.frame_id = "base_link"
        msg.orientation_covariance[0] = -1.0
        msg.linear_acceleration_covariance[0] = -1.0
        period_ns = round(_NS / rate_hz)
        t0 = clock.now().nanoseconds
        n_total, sent = int(round(seconds * rate_hz)), 0
        log = np.zeros((n_total, 4))
        while sent < n_total:
            now = clock.now().nanoseconds
            due = min(n_total, (now - t0) // period_ns + 1)
            if sent >= due:
                time.sleep((t0 + sent * period_ns - now) / _NS)
                continue
            for _ in range(due - sent):
                now = clock.now().nanoseconds
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(now, _NS)
                t = (now - t_ref_ns) / _NS
                w = [AMPLITUDE * math.sin(2 * math.pi * f * t + p) for f, p in zip(FREQS_HZ, PHASES, strict=True)]
                msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z = w
                pub.publish(msg)
                log[sent] = (now - t0, *w)
                sent += 1
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
    np.save(out, log)
    return {"sent": sent, "t_first_ns": t0, "t_last_ns": t0 + int(log[sent - 1, 0])}


def _collect(ros) -> tuple[dict, np.ndarray, list]:
    """Start the node and the stream; the stream's summary, what it sent and the /imu messages received."""
    ros.start_node({"input_type": "imu", "rate_hz": RATE_HZ, "axes": 3, "compute_ahead_s": COMPUTE_AHEAD_S})
    imu = ros.subscribe_imu()
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import Imu

    rx: list = []  # (receive time on the system clock, stamp) [ns]
    ros.node.create_subscription(Imu, "imu", lambda m: rx.append(
        (time.time_ns(), m.header.stamp.sec * _NS + m.header.stamp.nanosec)), qos_profile_sensor_data)
    ros.wait_for_imu(imu, 20, timeout=60.0)
    t_ref = ros.node.get_clock().now().nanoseconds
    sent_path = ros.tmp_path / "sent.npy"
    proc = subprocess.Popen([sys.executable, __file__, "--stream", repr(RATE_HZ), repr(STREAM_S), str(t_ref),
                             str(sent_path)],
                            env=ros.env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        ros.spin_until(lambda: proc.poll() is not None, STREAM_S + 40.0, "the truth stream to end")
        ros.spin_for(0.3)  # the last samples of the stream's end
        out, err = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err[-3000:]
    res = json.loads(out.strip().splitlines()[-1])
    return res, np.load(sent_path), imu, np.array(rx, dtype=np.int64)


def _block_means(t_ns: np.ndarray, e: np.ndarray, a_ns: int) -> tuple[np.ndarray, np.ndarray]:
    """Means of ``e`` over consecutive BLOCK_S blocks from ``a_ns`` (full blocks with >= 90 % of
    their samples), and the number of samples in each."""
    idx = (t_ns - a_ns) // round(BLOCK_S * _NS)
    per_block = int(round(BLOCK_S * RATE_HZ))
    means, counts = [], []
    for b in range(int(idx.max())):  # the last block may be partial
        sel = idx == b
        if sel.sum() >= 0.9 * per_block:
            means.append(e[sel].mean(axis=0))
            counts.append(int(sel.sum()))
    return np.array(means), np.array(counts)


def tracking(t: np.ndarray, y: np.ndarray, sent: np.ndarray, t0_ns: int, a_ns: int, arw: np.ndarray) -> dict:
    """The fitted lag, the block means of output minus input and their standard errors, chi^2."""
    from scipy.stats import chi2

    sse = [np.sum((y - held_input(sent, t0_ns, t - round(tau * _NS))) ** 2) for tau in TAU_GRID_S]
    tau_fit = float(TAU_GRID_S[int(np.argmin(sse))])  # reported only: its scatter is ~5 ms
    means, counts = _block_means(t, y - held_input(sent, t0_ns, t - round(TAU_S * _NS)), a_ns)
    sigma_b = arw[None, :] / np.sqrt(counts[:, None] / RATE_HZ)
    slope = AMPLITUDE * 2 * np.pi * np.asarray(FREQS_HZ)
    z = means / sigma_b
    out = {"tau_fit_s": tau_fit, "means": means, "n_blocks": len(means),
           "tol": 5.0 * sigma_b + slope[None, :] * LAG_MISFIT_S,
           "chi2": float(np.sum(z ** 2)), "chi2_limit": float(chi2.ppf(1.0 - 1e-4, z.size))}
    out["report"] = (f"lag {TAU_S * 1e3:g} ms (least squares: {tau_fit * 1e3:.2f} ms), {len(means)} blocks, "
                     f"sigma_b {sigma_b.mean(axis=0)}, "
                     f"block means of output - input: max |.| {np.abs(means).max(axis=0)}, "
                     f"mean {means.mean(axis=0)}, chi2 {out['chi2']:.1f} (limit {out['chi2_limit']:.1f}, "
                     f"dof {z.size})")
    return out


def test_streamed_truth_imu_is_delivered_and_tracked(ros):
    from gyro_sim.emulator import GyroEmulator
    from ros_node.params import build_config

    res, sent, imu, rx = _collect(ros)
    early = rx[:, 1] - rx[:, 0]
    assert len(rx) and early.max() <= 0, f"{int((early > 0).sum())} of {len(rx)} samples received before their stamp"
    assert res["sent"] >= 0.99 * STREAM_S * RATE_HZ, res
    a_ns, b_ns = res["t_first_ns"] + round(SKIP_S * _NS), res["t_last_ns"]
    msgs = [m for _, m in imu]
    t_all = np.array([m.header.stamp.sec * _NS + m.header.stamp.nanosec for m in msgs], dtype=np.int64)
    assert np.all(np.diff(t_all) > 0), "stamps not strictly increasing"
    sel = (t_all > a_ns) & (t_all <= b_ns)
    expected = (b_ns - a_ns) * RATE_HZ / _NS
    got = int(sel.sum())
    assert got >= 0.99 * expected, f"{got} of {expected:.0f} samples within the stream ({got / expected:.2%})"

    figures = GyroEmulator(build_config({"rate_hz": RATE_HZ}), seed=0).figures()
    var = np.asarray(figures["rate_variance_rad2_s2"], float)
    cov = np.array([np.asarray(m.angular_velocity_covariance).reshape(3, 3).diagonal() for m in msgs[-5:]])
    np.testing.assert_allclose(cov, np.broadcast_to(var, cov.shape), rtol=1e-12)  # the stated noise
    y = np.array([[m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z]
                  for m, s in zip(msgs, sel, strict=True) if s])
    tr = tracking(t_all[sel], y, sent, res["t_first_ns"], a_ns,
                  np.asarray(figures["arw_physical_rad_s_rthz"], float))
    print(f"{got} of {expected:.0f} samples; " + tr["report"])  # shown with pytest -rP
    assert tr["n_blocks"] >= 0.9 * (b_ns - a_ns) / _NS / BLOCK_S, tr["report"]
    assert np.all(np.abs(tr["means"]) <= tr["tol"]), tr["report"]
    assert tr["chi2"] <= tr["chi2_limit"], tr["report"]


if __name__ == "__main__":
    if len(sys.argv) == 6 and sys.argv[1] == "--stream":
        print(json.dumps(stream(float(sys.argv[2]), float(sys.argv[3]), int(sys.argv[4]), sys.argv[5])), flush=True)
        sys.exit(0)
    sys.exit(f"usage: {sys.argv[0]} --stream RATE_HZ SECONDS T_REF_NS OUT.npy")
