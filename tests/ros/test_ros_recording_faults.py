"""Recording faults never touch /imu (real rclpy, the node in its own process).

* **Disk full.** The node records into a 200 kB file system: a tmpfs where this machine lets
  the test mount one, otherwise the node's file wrapped to fail with ENOSPC after 200 kB
  (``GYRO_SIM_RECORD_FAULTS``, :mod:`ros_node.recorder`). /imu keeps >= 99 % of its rate over the
  window after the disk filled, the recording status turns ERROR with the reason, SIGTERM exits 0
  with no traceback, and the cut file still gives its complete chunks to mcap's
  ``NonSeekingReader`` and to ``gyro-sim analyze``, which reports it INCOMPLETE.
* **Slow disk.** Every flush stalls 200 ms: /imu keeps >= 99 % of its rate, nothing is lost
  (the bounded queue absorbs the stalls; a stall is not a failure, so the status stays OK),
  and the file is complete.
* **Low disk.** ``record_min_free_mb`` stops the recording cleanly before the disk is full: the
  file is finalised with its summary (complete), the status is WARN and says why.
* **CLI.** ``gyro-sim simulate`` onto a full disk: one ``error:`` line, exit 2.

Rates are counted from the /imu stamps received by a best-effort subscriber with a deep queue
(the node's grid stamps: 400 per second), so a 99 % bound allows 12 lost samples in 3 s.
"""
from __future__ import annotations

import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import numpy as np
import pytest
from conftest import diag_values

pytestmark = pytest.mark.ros

_NS = 1_000_000_000
RATE_HZ = 400.0


def _mount_tmpfs(path: Path, size: str) -> bool:
    path.mkdir(parents=True, exist_ok=True)
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)], capture_output=True)
    return r.returncode == 0


def _umount(path: Path) -> None:
    subprocess.run(["umount", "-l", str(path)], capture_output=True)


@pytest.fixture
def small_disk(tmp_path):
    """``(directory, env)``: a 200 kB tmpfs, else a plain directory and the ENOSPC-after-200-kB injection."""
    mnt = Path("/tmp") / f"gyro_sim_fs_{uuid.uuid4().hex[:8]}"
    if _mount_tmpfs(mnt, "200k"):
        try:
            yield mnt, {}
        finally:
            _umount(mnt)
            mnt.rmdir()
    else:
        d = tmp_path / "small"
        d.mkdir()
        yield d, {"GYRO_SIM_RECORD_FAULTS": "enospc_after_bytes=204800"}


def _rate_in(imu, t0: float, t1: float) -> float:
    """/imu rate (Hz) from the stamps of the messages received in the monotonic window ``[t0, t1]``."""
    st = np.array([m.header.stamp.sec * _NS + m.header.stamp.nanosec for t, m in imu if t0 <= t <= t1])
    assert len(st) > 10
    span = (st[-1] - st[0]) / _NS
    return (len(st) - 1) / span if span > 0 else 0.0


def _status(diags, name="gyro_sim: recording"):
    return diag_values(diags[-1]).get(name)


def _run_and_stop(ros, params, env, seconds, name):
    ros.env.update(env)
    node = ros.start_node({"rate_hz": RATE_HZ, "record": True, **params}, name=name)
    imu = ros.subscribe_imu(depth=20000)
    diags = ros.subscribe_diagnostics()
    ros.wait_for_imu(imu, 40)
    t0 = time.monotonic()
    ros.spin_for(seconds)
    rate = _rate_in(imu, t0 + 1.0, time.monotonic())  # the window after the disk filled (~0.5 s in)
    n_diag = len(diags)
    ros.spin_until(lambda: len(diags) > n_diag, 5.0, "diagnostics")
    rc = node.stop(sig=signal.SIGTERM)
    for k in env:
        ros.env.pop(k, None)
    return node, rate, diags, rc


def test_a_full_disk_stops_the_recording_not_imu(ros, small_disk, tmp_path):
    from mcap.reader import NonSeekingReader

    directory, env = small_disk
    node, rate, diags, rc = _run_and_stop(ros, {"record_dir": str(directory), "record_min_free_mb": 0.0},
                                          env, 4.0, "full")
    log = node.log_path.read_text(errors="replace")
    assert rc == 0, log
    assert "Traceback" not in log, log
    assert rate >= 0.99 * RATE_HZ, rate
    st = _status(diags)
    assert st["_level"] == 2 and st["state"] == "failed" and "errno 28" in st["reason"], st
    assert int(st["messages not recorded"]) > 0 and int(st["bytes"]) > 100_000, st
    assert log.count("recording stopped:") == 1, log  # said once, in one line
    rt = diag_values(diags[-1])["gyro_sim: real time"]
    assert int(rt["errors"]) == 0 and rt["_level"] == 0, rt  # the tick never failed
    (path,) = list(directory.glob("*.mcap"))
    n = 0
    with open(path, "rb") as f:  # every complete chunk, then the cut
        try:
            for _ in NonSeekingReader(f).iter_messages(log_time_order=False):
                n += 1
        except Exception:  # noqa: BLE001 - the truncated last chunk
            pass
    assert n > 1000, n
    out = tmp_path / "analysis"
    r = subprocess.run([str(Path(sys.executable).parent / "gyro-sim"), "analyze", str(path), "--summary",
                        "--no-plots", "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "INCOMPLETE" in r.stdout + r.stderr


def test_a_slow_disk_stalls_the_writer_not_imu(ros, tmp_path):
    from gyro_sim import mcap as rec

    d = tmp_path / "slow"
    node, rate, diags, rc = _run_and_stop(ros, {"record_dir": str(d)}, {"GYRO_SIM_RECORD_FAULTS": "flush_stall_s=0.2"},
                                          4.0, "slow")
    log = node.log_path.read_text(errors="replace")
    assert rc == 0 and "Traceback" not in log, log
    assert rate >= 0.99 * RATE_HZ, rate
    st = _status(diags)
    assert st["state"] == "recording" and int(st["messages not recorded"]) == 0, st
    (path,) = list(d.glob("*.mcap"))
    report = rec.ReadReport()
    n = sum(1 for _ in rec.read_serialized(path, topics=[rec.TOPIC_IMU], report=report))
    assert report.complete and n >= 4.0 * RATE_HZ, (report, n)


def test_low_free_space_stops_the_recording_cleanly(tmp_path):
    """In process, the writer alone: below the free-space floor the file is finalised (complete)."""
    import os

    from gyro_sim import mcap as rec
    from ros_node import recorder as R
    from ros_node.record_queue import RecordQueue

    path = tmp_path / "low.mcap"
    rr = R.RunRecorder(path)
    rr.add_channel(R.IMU_TOPIC, __import__("sensor_msgs.msg", fromlist=["Imu"]).Imu)
    for k in ("TRUE_RATE_TOPIC", "IN_PHASE_TOPIC", "QUADRATURE_TOPIC", "DRIVE_AMPLITUDE_TOPIC"):
        rr.add_channel(getattr(R, k), __import__("geometry_msgs.msg", fromlist=["Vector3Stamped"]).Vector3Stamped)
    free = os.statvfs(tmp_path).f_bavail * os.statvfs(tmp_path).f_frsize
    q = RecordQueue(rr, "imu", period_s=0.005, min_free_bytes=free + 10**12)  # always below the floor
    q.FREE_CHECK_S = 0.0
    q.samples([1, 2, 3], [(0.0, 0.0, 0.0)] * 3)
    deadline = time.monotonic() + 5.0
    while q.stopped is None and time.monotonic() < deadline:
        time.sleep(0.01)
    q.close()
    assert q.status["state"] == "stopped" and "record_min_free_mb" in q.status["reason"], q.status
    report = rec.ReadReport()
    list(rec.read_serialized(path, report=report))
    assert report.complete  # finalised with its summary


def test_simulate_onto_a_full_disk_is_one_error_line(tmp_path):
    mnt = Path("/tmp") / f"gyro_sim_fs_{uuid.uuid4().hex[:8]}"
    target = mnt / "run.mcap"
    mounted = _mount_tmpfs(mnt, "64k")
    if not mounted:
        target = Path("/dev/full")  # every write: ENOSPC
    try:
        r = subprocess.run([str(Path(sys.executable).parent / "gyro-sim"), "simulate", "--profile", "sine",
                            "--duration", "5", "--out", str(target), "--quiet"],
                           capture_output=True, text=True, timeout=300)
    finally:
        if mounted:
            _umount(mnt)
            mnt.rmdir()
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "error:" in lines[0] and "Traceback" not in r.stderr, r.stderr
