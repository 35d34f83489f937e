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
* **Queue full.** A writer stuck in a write: recorded items beyond the bound are dropped and
  counted as not recorded; queuing never blocks; the logger says so once, then at most once per
  ``DROP_LOG_S`` with the count.
* **SIGINT** after a disk failure exits 0 with no traceback, as SIGTERM does.
* **CLI.** ``gyro-sim simulate``, ``sweep`` and ``replay`` onto a full disk: one ``error:`` line
  naming the file (standard output for ``replay``) and saying the disk is full, exit 2; ``sweep``
  keeps its finished cases, says to rerun with ``--resume``, leaves no temporary file, and
  ``--resume`` completes it. Any ``OSError`` of a command: the path and the hint of its errno.

Rates are counted from the /imu stamps received by a best-effort subscriber with a deep queue
(the node's grid stamps: 400 per second), so a 99 % bound allows 12 lost samples in 3 s.
"""
from __future__ import annotations

import errno
import os
import resource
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


def _run_and_stop(ros, params, env, seconds, name, sig=signal.SIGTERM):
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
    rc = node.stop(sig=sig)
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
    assert r.stderr.count("INCOMPLETE") == 1, r.stderr  # said once, not once per read of the file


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


def test_a_tiny_disk_stops_cleanly_even_when_5_percent_is_less_than_a_chunk(tmp_path, monkeypatch):
    """A 100 kB disk, the default floor min(100 MB, 5 %) = 5 kB: less than what closing the file
    writes. The floor is then the writer's own reserve (the buffered chunk at the compression seen so
    far, its indexes, the summary, and twice one check interval's writes), so the recording stops
    with a complete file whose size never passed the disk's capacity, and not long before it. The
    disk is emulated (its free space is the capacity minus this file's size); the data are a node's
    at 400 Hz in real time (an /imu and four internal series per sample, random rates)."""
    from geometry_msgs.msg import Vector3Stamped
    from sensor_msgs.msg import Imu

    from gyro_sim import mcap as rec
    from ros_node import record_queue as RQ
    from ros_node import recorder as R

    capacity, path = 100_000, tmp_path / "tiny.mcap"
    rr = R.RunRecorder(path)
    rr.add_channel(R.IMU_TOPIC, Imu)
    for k in ("TRUE_RATE_TOPIC", "IN_PHASE_TOPIC", "QUADRATURE_TOPIC", "DRIVE_AMPLITUDE_TOPIC"):
        rr.add_channel(getattr(R, k), Vector3Stamped)

    class _Disk:
        f_frsize, f_blocks = 1, capacity

        @property
        def f_bavail(self):
            return capacity - os.path.getsize(path)

    monkeypatch.setattr(RQ.os, "statvfs", lambda _d: _Disk())
    q = RQ.RecordQueue(rr, "imu", min_free_bytes=capacity // 20)
    rng = np.random.default_rng(5)
    t, peak, end = 10**9, 0, time.monotonic() + 20.0
    while q.stopped is None and q.failure is None and time.monotonic() < end:
        stamps = [t + k * 2_500_000 for k in range(4)]  # a 10 ms tick at 400 Hz
        rows = rng.standard_normal((4, 3)).tolist()
        q.samples(stamps, rows, [rows] * 4)
        t += 4 * 2_500_000
        time.sleep(0.01)
        peak = max(peak, os.path.getsize(path))
    q.close()
    assert q.failure is None and q.status["state"] == "stopped", q.status
    size = os.path.getsize(path)
    assert peak <= size <= capacity and size > 0.6 * capacity, (peak, size, capacity)
    report = rec.ReadReport()
    n = sum(1 for _ in rec.read_serialized(path, topics=[rec.TOPIC_IMU], report=report))
    assert report.complete and n > 400, (report, n)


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
    # the 64 kB tmpfs is refused before the run (its directory named); /dev/full fails at the first write
    assert (str(mnt) if mounted else str(target)) in lines[0] and "permissions" not in lines[0], lines[0]


def test_simulate_whose_writes_fail_with_enospc_names_the_file_and_the_full_disk():
    """/dev/full passes the size check (its file system has room) and then fails every write with ENOSPC,
    which names no file: the line names the output and says the disk is full, not "permissions"."""
    r = subprocess.run([_gyro_sim(), "simulate", "--profile", "sine", "--duration", "1", "--out", "/dev/full",
                        "--quiet"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert lines[0] == ("gyro-sim simulate: error: /dev/full: No space left on device; the disk is full: "
                        "free space or choose another --out"), lines[0]


@pytest.mark.parametrize("code, hint", [
    (errno.ENOSPC, "the disk is full: free space or choose another --out"),
    (errno.EDQUOT, "the disk is full: free space or choose another --out"),
    (errno.EACCES, "check the permissions"),
    (errno.EPERM, "check the permissions"),
    (errno.EROFS, "the file system is read-only"),
    (errno.ENOENT, "the directory does not exist"),
    (errno.EIO, None),
])
@pytest.mark.parametrize("named", [True, False])
def test_an_os_error_is_one_line_with_its_path_and_the_hint_of_its_errno(code, hint, named, capsys):
    """``dispatch`` maps any ``OSError`` of a command: the file (``filename``, or the one its writer
    named with ``naming_path``), the system's reason, then the hint of the errno (none: the reason alone)."""
    import argparse

    from gyro_sim.cli.app import dispatch
    from gyro_sim.validation import naming_path

    def cmd(args):
        exc = OSError(code, os.strerror(code), "/x/out.mcap") if named else OSError(code, os.strerror(code))
        with naming_path("/x/out.mcap"):  # a writer's failed write (no file name) gets its path
            raise exc

    parser = argparse.ArgumentParser(prog="gyro-sim")
    sub = parser.add_subparsers(dest="command")
    p = sub.add_parser("simulate")
    p.add_argument("--out")
    p.set_defaults(func=cmd)
    assert dispatch(parser, ["simulate"]) == 2
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    want = f"gyro-sim simulate: error: /x/out.mcap: {os.strerror(code)}" + (f"; {hint}" if hint else "")
    assert lines == [want], lines


def test_sigint_after_a_disk_failure_exits_0(ros):
    """The failed state ended by SIGINT (Ctrl-C), not only SIGTERM: exit 0, no traceback."""
    d = ros.tmp_path / "failing"
    node, rate, diags, rc = _run_and_stop(ros, {"record_dir": str(d), "record_min_free_mb": 0.0},
                                          {"GYRO_SIM_RECORD_FAULTS": "enospc_after_bytes=30000"}, 2.5, "sigint",
                                          sig=signal.SIGINT)
    log = node.log_path.read_text(errors="replace")
    assert rc == 0 and "Traceback" not in log, log
    st = _status(diags)
    assert st["_level"] == 2 and st["state"] == "failed" and "errno 28" in st["reason"], st


class _StuckRecorder:
    """A recorder whose first write blocks until released (a disk that hangs)."""

    def __init__(self, path):
        import threading

        self.path, self.writes = path, 0
        self.entered, self.release = threading.Event(), threading.Event()

    def write(self, topic, data, log_ns, publish_time_ns=None):
        self.entered.set()
        self.release.wait(10.0)
        self.writes += 1

    def maybe_flush(self):
        pass

    def flush(self):
        pass

    def close(self):
        pass


class _Logger:
    """A stand-in for the node's logger: the lines, by level."""

    def __init__(self):
        self.lines = []

    def info(self, msg):
        self.lines.append(("info", msg))

    def warn(self, msg):
        self.lines.append(("warn", msg))

    warning = warn

    def error(self, msg):
        self.lines.append(("error", msg))


def test_a_full_queue_drops_recorded_messages_and_counts_them(tmp_path):
    from ros_node.record_queue import RecordQueue

    rec = _StuckRecorder(tmp_path / "stuck.mcap")
    log = _Logger()
    q = RecordQueue(rec, "imu", max_items=5, period_s=0.005, logger=log)
    stamps, rates = [1, 2, 3, 4], [(0.0, 0.0, 0.0)] * 4  # 4 /imu messages an item
    q.samples(stamps, rates)
    assert rec.entered.wait(5.0)  # the writer is stuck in the first item's write
    t0 = time.monotonic()
    for _ in range(20):
        q.samples(stamps, rates)
    assert time.monotonic() - t0 < 0.5  # queuing never waits for the writer
    st = q.status
    assert st["queued"] == 5 and st["not_recorded"] == 15 * 4 and st["state"] == "recording", st
    # 15 drops, one line (the first; the next no sooner than DROP_LOG_S later), naming the file
    assert len(log.lines) == 1, log.lines
    level, line = log.lines[0]
    assert level == "warn" and "queue full" in line and "4 recorded message(s) dropped" in line, line
    assert str(rec.path) in line and "/imu goes on" in line, line
    q.DROP_LOG_S = 0.0  # the throttle's time has passed: the next drop logs the count since the first line
    q.samples(stamps, rates)
    assert len(log.lines) == 2, log.lines
    assert f"{15 * 4} recorded message(s) dropped in the last" in log.lines[1][1], log.lines[1]
    assert f"{16 * 4} not recorded in all" in log.lines[1][1], log.lines[1]
    rec.release.set()
    q.close()
    st = q.status
    assert st["recorded"] == 6 * 4 and st["recorded"] + st["not_recorded"] == 22 * 4, st


def _gyro_sim() -> str:
    return str(Path(sys.executable).parent / "gyro-sim")


def _error_lines(stderr: str) -> list[str]:
    return [ln for ln in stderr.splitlines() if "error" in ln.lower() or "Traceback" in ln]


def test_sweep_onto_a_full_disk_keeps_its_resumable_state(tmp_path):
    """On a 600 kB tmpfs (two cases' MCAPs fit), else with files limited to 3 kB (RLIMIT_FSIZE, EFBIG:
    results.csv holds its header and about two rows): one error line, exit 2, the finished cases kept,
    ``--resume`` (with room again) runs only the rest."""
    mnt = Path("/tmp") / f"gyro_sim_fs_{uuid.uuid4().hex[:8]}"
    mounted = _mount_tmpfs(mnt, "600k")
    out = mnt / "sw" if mounted else tmp_path / "sw"
    args = [_gyro_sim(), "sweep", "--param", "q=100,200,300,400", "--axes", "1", "--noise-s", "1",
            "--batch-size", "1", "--no-plots", "--out", str(out)] + (["--mcap"] if mounted else [])

    def small_files():  # in the child: writes past 3 kB fail with EFBIG instead of a SIGXFSZ kill
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (3000, resource.RLIM_INFINITY))

    env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")
    try:
        r = subprocess.run(args, capture_output=True, text=True, timeout=300, env=env,
                           preexec_fn=None if mounted else small_files)
        assert r.returncode == 2, (r.returncode, r.stderr)
        errs = _error_lines(r.stderr)
        assert len(errs) == 1 and "error:" in errs[0], r.stderr
        # the file that did not fit, why, where the finished cases are and how to go on
        assert f"{out}/cases/case_" in errs[0] or f"{out}/results.csv:" in errs[0], errs[0]
        assert ("No space left on device; the disk is full" if mounted else "File too large") in errs[0], errs[0]
        assert f"kept in {out}/results.csv: rerun with --resume once there is space" in errs[0], errs[0]
        assert "permissions" not in errs[0], errs[0]
        saved = sum(1 for ln in r.stderr.splitlines() if ln.startswith("[") and " ok;" in ln)
        assert 1 <= saved < 4, r.stderr
        assert not list(out.glob(".*.tmp")), list(out.iterdir())
        if mounted:
            subprocess.run(["mount", "-o", "remount,size=8m", str(mnt)], check=True, capture_output=True)
        r2 = subprocess.run(args + ["--resume"], capture_output=True, text=True, timeout=300, env=env)
        assert r2.returncode == 0, r2.stderr
        assert f"{saved} already in" in r2.stderr or saved == 0, r2.stderr
        from gyro_sim.analysis.sweep_store import read_csv

        rows, _ = read_csv(out / "results.csv", ["quality_factor"])
        assert sorted(row.case for row in rows) == [0, 1, 2, 3], rows
    finally:
        if mounted:
            _umount(mnt)
            mnt.rmdir()


def test_sweep_whose_final_results_rewrite_hits_enospc_leaves_no_temporary(tmp_path, monkeypatch, capsys):
    """Every case done, then the atomic rewrite of results.csv at the end fails (ENOSPC at its fsync): the
    temporary is removed, results.csv keeps the appended cases, the line says how to go on, and
    ``--resume`` (with room again) finishes the report."""
    import gyro_sim.analysis.sweep_report as report
    from gyro_sim.analysis.sweep_store import read_csv
    from gyro_sim.cli.app import main

    real_fsync, real_write_csv = os.fsync, report.write_csv
    final = {"on": False}

    def write_csv(*a, **k):  # the report's rewrite, not the store's
        final["on"] = True
        return real_write_csv(*a, **k)

    def fsync(fd):
        if final["on"] and os.readlink(f"/proc/self/fd/{fd}").endswith(".tmp"):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real_fsync(fd)

    monkeypatch.setattr(report, "write_csv", write_csv)
    monkeypatch.setattr(os, "fsync", fsync)
    out = tmp_path / "sw"
    args = ["sweep", "--param", "q=100,200", "--axes", "1", "--noise-s", "1", "--batch-size", "1", "--no-plots",
            "--out", str(out)]
    assert main(args) == 2
    assert final["on"]
    errs = _error_lines(capsys.readouterr().err)
    assert errs == [f"gyro-sim sweep: error: {out}/results.csv: No space left on device; the disk is full; the "
                    f"finished cases are kept in {out}/results.csv: rerun with --resume once there is space"], errs
    assert not list(out.glob(".*.tmp")), list(out.iterdir())
    rows, _ = read_csv(out / "results.csv", ["quality_factor"])
    assert sorted(row.case for row in rows) == [0, 1], rows
    monkeypatch.undo()
    assert main(args + ["--resume"]) == 0
    assert "2 already in" in capsys.readouterr().err
    assert (out / "report.md").exists() and not list(out.glob(".*.tmp"))


def test_replay_onto_a_full_output_is_one_error_line(ros, tmp_path):
    """replay writes nothing but its report on stdout: stdout on a full device is one line, exit 2."""
    rec_path = tmp_path / "short.mcap"
    subprocess.run([_gyro_sim(), "simulate", "--profile", "sine", "--duration", "0.5", "--out", str(rec_path),
                    "--quiet"], check=True, capture_output=True, timeout=300)
    with open("/dev/full", "w") as full:
        r = subprocess.run([_gyro_sim(), "replay", str(rec_path), "--rate", "10"], stdout=full,
                           stderr=subprocess.PIPE, text=True, timeout=120, env=ros.env)
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "error:" in lines[0] and "Traceback" not in r.stderr, r.stderr
    assert lines[0] == ("gyro-sim replay: error: <stdout>: No space left on device; the disk is full: free space "
                        "or redirect standard output elsewhere"), lines[0]
