"""Soak benchmark of the gyro_sim node's memory (issue 8 part 4) under a streaming input (issue 16).

For each case (default: with and without recording) starts the node through its installed
executable (``rate_hz:=400``, three axes), a separate-process **streamer** (this script in the
hidden mode ``--streamer cmd HZ``, :func:`_common.streamer`, the same as ``bench_node.py``'s):
``angular_rate_cmd`` (geometry_msgs/Vector3Stamped) at ``--cmd-hz`` (100 Hz), stamped with the
current time, a sine per axis (1 rad/s; 2, 3, 5 Hz) that changes in every message; and a
separate-process client that subscribes ``/imu`` with ``qos_profile_sensor_data`` (the node
publishes best effort: a reliable subscriber gets nothing). ``--held`` runs every case without
the stream (the node holds its rate). Samples the node's ``/proc/<pid>/status`` every
``--sample-s`` seconds for ``--minutes`` minutes and prints, per case, the RSS slope after
warm-up (least-squares line
through the second half of the samples, in bytes per hour, +- its standard error) of VmRSS and
of its anonymous part (RssAnon: heap, what a leak grows; VmRSS adds mapped files and shared
memory), next to the growth the MCAP summary needs: the recorder must keep the summary
until the file is closed, and the only part of it that grows is one ChunkIndex record per
chunk, so the need is (bytes of the file's ChunkIndex records) / (recorded duration); without
recording it is 0.

Target (issue 16), per case with PASS / FAIL: the VmRSS slope no more than the summary's need
plus 100 kB/h.

    python benchmarks/bench_soak.py [--minutes 5] [--cases record norecord] [--held]
                                    [--rate 400] [--cmd-hz 100] [--sample-s 3] [--split-s 60]

Cases: ``record`` / ``norecord`` (stream on, unless ``--held``), ``record-split`` (recording
in pieces of ``record_max_duration_s`` = 60 s (``--split-s``), issue 19: each piece's summary is written and
freed when it closes, so its need is 0 and memory must stay flat across pieces), ``record-nocmd`` /
``norecord-nocmd`` (no stream). Cases run one after the other (``--parallel``: at the
same time, on domains ``--domain``, ``--domain`` + 1, ...; shares the CPUs). Loopback only
(ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST), own ROS_DOMAIN_ID (``--domain``, default
$ROS_DOMAIN_ID or one from the process id).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import signal
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import ros_env, start_streamer, stop_streamer, streamer  # benchmarks/ is the script directory

_NS = 1_000_000_000
#: the target's allowance over the MCAP summary's need (issue 16) [B/h]
SLACK_B_PER_H = 100e3
#: the split case's piece length (issue 19 part 1) [s]
SPLIT_S = 60.0
CASES = {  # name: (record, stream the commands, record_max_duration_s: 0 = one file)
    "record": (True, True, 0.0),
    "norecord": (False, True, 0.0),
    "record-split": (True, True, SPLIT_S),
    "record-nocmd": (True, False, 0.0),
    "norecord-nocmd": (False, False, 0.0),
}


def _node_executable(env: dict) -> Path:
    os.environ["AMENT_PREFIX_PATH"] = env["AMENT_PREFIX_PATH"]
    from ament_index_python.packages import get_package_prefix

    return Path(get_package_prefix("gyro_sim")) / "lib" / "gyro_sim" / "node"


def _status_kb(pid: int) -> dict[str, int]:
    out = {}
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        key, _, rest = line.partition(":")
        if key in ("VmRSS", "RssAnon", "RssFile", "RssShmem"):
            out[key] = int(rest.split()[0])
    return out


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _slope_b_per_h(t_s, kb) -> tuple[float, float]:
    """Least-squares slope of kb(t) in bytes/hour and its standard error."""
    import numpy as np

    t = np.asarray(t_s, float)
    y = np.asarray(kb, float) * 1024.0
    if len(t) < 3:
        return float("nan"), float("nan")
    A = np.vstack([t, np.ones_like(t)]).T
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    resid = y - A @ coef
    se = math.sqrt(resid @ resid / (len(t) - 2) / np.sum((t - t.mean()) ** 2))
    return float(coef[0] * 3600.0), float(se * 3600.0)


def summary_need(path: Path) -> dict:
    """ChunkIndex bytes of a finalised MCAP file, its summary size and recorded duration."""
    from mcap.data_stream import RecordBuilder
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        f.seek(-8 - 29, os.SEEK_END)  # Footer: opcode, length, summary_start, offset_start, crc
        summary_start = struct.unpack("<BQQQI", f.read(29))[2]
    if summary is None or summary.statistics is None:
        raise RuntimeError(f"{path}: no summary (was the node stopped cleanly?)")
    ci_bytes = 0
    for ix in summary.chunk_indexes:
        rb = RecordBuilder()
        ix.write(rb)
        ci_bytes += rb.count
    st = summary.statistics
    duration_s = (st.message_end_time - st.message_start_time) / _NS
    size = path.stat().st_size
    summary_bytes = size - 8 - 29 - summary_start if summary_start else 0
    return {"chunks": len(summary.chunk_indexes), "chunk_index_bytes": ci_bytes,
            "summary_bytes": summary_bytes, "duration_s": duration_s, "messages": st.message_count,
            "file_bytes": size,
            "need_b_per_h": ci_bytes / duration_s * 3600.0 if duration_s > 0 else float("nan")}


# --------------------------------------------------------------------------- client process
def client(seconds: float) -> dict:
    """Runs in its own process: /imu counted (best effort, as the node publishes)."""
    import rclpy
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import Imu

    rclpy.init(args=[])
    node = rclpy.create_node("soak_client")
    got = [0]
    node.create_subscription(Imu, "imu", lambda m: got.__setitem__(0, got[0] + 1),
                             qos_profile_sensor_data)
    stop = [False]
    signal.signal(signal.SIGTERM, lambda *_: stop.__setitem__(0, True))
    t_end = time.monotonic() + seconds
    print("CLIENT_READY", flush=True)
    while not stop[0] and time.monotonic() < t_end:
        rclpy.spin_once(node, timeout_sec=0.05)
    node.destroy_node()
    rclpy.try_shutdown()
    return {"imu_received": got[0], "seconds": seconds}


# --------------------------------------------------------------------------- one case
class Case:
    def __init__(self, name: str, domain: int, a, workdir: Path):
        self.name, self.domain, self.a = name, domain, a
        self.record, self.cmds, self.split_s = CASES[name]
        self.cmds = self.cmds and not a.held
        self.env = ros_env(domain)
        self.dir = workdir / name
        self.dir.mkdir(parents=True, exist_ok=True)
        self.samples: list[tuple[float, dict]] = []
        self.node = self.client = self.feed = None

    def start(self) -> None:
        exe = _node_executable(self.env)
        args = [str(exe), "--ros-args", "-p", f"rate_hz:={float(self.a.rate)!r}",
                "-p", f"record:={'true' if self.record else 'false'}",
                "-p", f"record_dir:={self.dir / 'rec'}"]
        if self.split_s:
            args += ["-p", f"record_max_duration_s:={self.split_s!r}"]
        self._log = open(self.dir / "node.log", "wb")
        self.node = subprocess.Popen(args, env=self.env, stdout=self._log, stderr=subprocess.STDOUT)
        self.t0 = time.monotonic()
        self.t_end = self.t0 + 60.0 * self.a.minutes
        self.client = subprocess.Popen(
            [sys.executable, __file__, "--client", "--seconds", str(60.0 * self.a.minutes + 30)],
            env=self.env, stdout=subprocess.PIPE, text=True)
        if self.cmds:
            self.feed = start_streamer(__file__, "cmd", self.a.cmd_hz, self.env)
        self.next_sample = self.t0

    def poll(self, now: float) -> bool:
        """Take a sample if due; False once the case is over."""
        if self.node.poll() is not None:
            raise RuntimeError(f"{self.name}: node exited ({self.node.returncode}), see "
                               f"{self.dir / 'node.log'}")
        if now >= self.next_sample:
            s = _status_kb(self.node.pid)
            s["cpu_s"] = _cpu_s(self.node.pid)
            self.samples.append((now - self.t0, s))
            self.next_sample += self.a.sample_s
        return now < self.t_end

    def finish(self) -> dict:
        self.client.send_signal(signal.SIGTERM)
        try:
            out, _ = self.client.communicate(timeout=30)
            res = json.loads(out.strip().splitlines()[-1])
        except (subprocess.TimeoutExpired, ValueError, IndexError):
            self.client.kill()
            res = {"imu_received": -1}
        fed = stop_streamer(self.feed) if self.feed is not None else {"sent_hz": 0.0}
        self.node.send_signal(signal.SIGINT)
        try:
            self.node.wait(30)
        except subprocess.TimeoutExpired:
            self.node.kill()
            self.node.wait(5)
        self._log.close()
        elapsed = self.samples[-1][0] if self.samples else float("nan")
        half = [(t, s) for t, s in self.samples if t >= elapsed / 2]
        row = {"case": self.name, "minutes": elapsed / 60.0, "samples": len(self.samples),
               "rss_half_kb": half[0][1]["VmRSS"], "rss_end_kb": half[-1][1]["VmRSS"],
               "node_cpu_percent": 100.0 * (self.samples[-1][1]["cpu_s"] - self.samples[0][1]["cpu_s"])
               / elapsed,
               "imu_hz": res["imu_received"] / elapsed if res["imu_received"] >= 0 else float("nan"),
               "cmd_hz": fed["sent_hz"] if fed else float("nan")}
        for key in ("VmRSS", "RssAnon", "RssFile", "RssShmem"):
            row[f"{key}_slope_b_per_h"], row[f"{key}_se_b_per_h"] = _slope_b_per_h(
                [t for t, _ in half], [s.get(key, 0) for _, s in half])
        if self.record and self.split_s:  # each piece's summary is written and freed when it closes
            files = sorted((self.dir / "rec").glob("*.mcap"))
            row.update({"need_b_per_h": 0.0, "pieces": len(files)})
            row["mcap"] = str(files[-1]) if files else None
        elif self.record:
            files = sorted((self.dir / "rec").glob("*.mcap"))
            row.update(summary_need(files[-1]) if files else {"need_b_per_h": float("nan")})
            row["mcap"] = str(files[-1]) if files else None
        else:
            row["need_b_per_h"] = 0.0
        row["target_b_per_h"] = row["need_b_per_h"] + SLACK_B_PER_H
        row["target_met"] = bool(row["VmRSS_slope_b_per_h"] <= row["target_b_per_h"])
        row["samples_raw"] = [(t, s) for t, s in self.samples]
        return row


def _fmt_bh(x: float) -> str:
    return "nan" if x != x else f"{x / 1e6:+.2f}M" if abs(x) >= 1e6 else f"{x / 1e3:+.0f}k"


def print_table(rows) -> None:
    print()
    print(f"{'case':<15} {'min':>5} {'VmRSS MB half->end':>19} {'VmRSS slope B/h':>18} "
          f"{'RssAnon slope B/h':>18} {'summary need B/h':>17} {'excess B/h':>11} {'chunks/s':>9} "
          f"{'/imu Hz':>8} {'cmd Hz':>7} {'node CPU':>8} {'target':>7}")
    for r in rows:
        excess = r["RssAnon_slope_b_per_h"] - r["need_b_per_h"]
        cps = r["chunks"] / r["duration_s"] if r.get("chunks") else 0.0
        print(f"{r['case']:<15} {r['minutes']:5.1f} "
              f"{r['rss_half_kb'] / 1024:8.1f} ->{r['rss_end_kb'] / 1024:7.1f} "
              f"{_fmt_bh(r['VmRSS_slope_b_per_h']):>9} +-{_fmt_bh(r['VmRSS_se_b_per_h'])[1:]:>6} "
              f"{_fmt_bh(r['RssAnon_slope_b_per_h']):>9} +-{_fmt_bh(r['RssAnon_se_b_per_h'])[1:]:>6} "
              f"{_fmt_bh(r['need_b_per_h']):>17} {_fmt_bh(excess):>11} {cps:9.2f} "
              f"{r['imu_hz']:8.1f} {r['cmd_hz']:7.1f} {r['node_cpu_percent']:7.0f}% "
              f"{'PASS' if r['target_met'] else 'FAIL':>7}")
    print("slopes: least squares over the second half of the samples (+- standard error); "
          "summary need: ChunkIndex bytes / recorded duration; excess = RssAnon slope - need")
    print(f"target (issue 16): VmRSS slope <= summary need + {SLACK_B_PER_H / 1e3:.0f} kB/h")
    for r in rows:
        print(f"  {r['case']}: VmRSS slope {_fmt_bh(r['VmRSS_slope_b_per_h'])}B/h "
              f"(+-{_fmt_bh(r['VmRSS_se_b_per_h'])[1:]}) <= {_fmt_bh(r['target_b_per_h'])[1:]}B/h "
              f"{'PASS' if r['target_met'] else 'FAIL'}")
    for r in rows:
        if r.get("pieces"):
            print(f"  {r['case']}: {r['pieces']} pieces of {CASES[r['case']][2]:g} s, each complete with its summary")
    for r in rows:
        if r.get("chunks"):
            print(f"  {r['case']}: {r['chunks']} chunks, {r['chunk_index_bytes'] / r['chunks']:.0f} B "
                  f"per ChunkIndex, summary section {r['summary_bytes']} B, file "
                  f"{r['file_bytes'] / 1e6:.1f} MB, {r['messages']} messages")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--minutes", type=float, default=5.0, help="soak duration per case [min]")
    p.add_argument("--cases", nargs="+", default=["record", "norecord"], choices=list(CASES))
    p.add_argument("--rate", type=float, default=400.0, help="node rate_hz")
    p.add_argument("--cmd-hz", type=float, default=100.0, help="streamed command rate [Hz]")
    p.add_argument("--held", action="store_true", help="no input stream in any case (the node holds its rate)")
    p.add_argument("--sample-s", type=float, default=3.0, help="RSS sampling period [s]")
    p.add_argument("--split-s", type=float, default=SPLIT_S,
                   help="record-split: the piece length, record_max_duration_s [s]")
    p.add_argument("--domain", type=int, default=int(os.environ.get("ROS_DOMAIN_ID", os.getpid() % 90 + 5)))
    p.add_argument("--parallel", action="store_true", help="run the cases at the same time")
    p.add_argument("--workdir", help="node logs and recordings (default: a temporary directory)")
    p.add_argument("--json", help="also write the results (with the raw samples) here")
    p.add_argument("--client", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--seconds", type=float, default=0.0, help=argparse.SUPPRESS)
    p.add_argument("--streamer", nargs=2, metavar=("KIND", "HZ"), help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.split_s <= 0:
        p.error(f"--split-s={a.split_s:g}: must be > 0 s")
    CASES["record-split"] = (True, True, a.split_s)
    if a.client:
        print(json.dumps(client(a.seconds)), flush=True)
        return 0
    if a.streamer:
        print(json.dumps(streamer(a.streamer[0], float(a.streamer[1]))), flush=True)
        return 0
    workdir = Path(a.workdir) if a.workdir else Path(tempfile.mkdtemp(prefix="gyro_sim_soak_"))
    print(f"gyro_sim soak: node at {a.rate:g} Hz, {a.minutes:g} min per case, input "
          f"{'held' if a.held else f'streamed sine commands at {a.cmd_hz:g} Hz'}, RSS every {a.sample_s:g} s, "
          f"{os.cpu_count()} CPUs, "
          f"{'parallel' if a.parallel else 'sequential'}, domain {a.domain}, files in {workdir}",
          flush=True)
    cases = [Case(name, a.domain + (i if a.parallel else 0), a, workdir)
             for i, name in enumerate(a.cases)]
    groups = [cases] if a.parallel else [[c] for c in cases]
    rows = []
    for group in groups:
        for c in group:
            c.start()
        try:
            live = list(group)
            last_print = time.monotonic()
            while live:
                now = time.monotonic()
                live = [c for c in live if c.poll(now)]
                if now - last_print >= 60:
                    last_print = now
                    print("  " + ", ".join(f"{c.name} {c.samples[-1][0] / 60:.0f} min "
                                           f"VmRSS {c.samples[-1][1]['VmRSS'] / 1024:.1f} MB"
                                           for c in group), flush=True)
                time.sleep(0.2)
        except BaseException:
            for c in group:
                for proc in (c.client, c.node, c.feed):
                    if proc is not None and proc.poll() is None:
                        proc.kill()
            raise
        for c in group:
            rows.append(c.finish())
    print_table(rows)
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
