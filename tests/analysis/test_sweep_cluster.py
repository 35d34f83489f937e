"""`gyro-sim sweep --cluster` on a real Dask cluster on loopback: identical results, a lost worker, --resume.

The module starts ``dask scheduler`` and two ``dask worker`` processes (no nanny, one thread each, so a
worker is one OS process) on 127.0.0.1 with random ports, and kills them at teardown. Every sweep is the
``gyro-sim`` console script as a subprocess, on 24 small cases (one axis, one table level, short records).
"""
from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

BIN = Path(sys.executable).parent
GYRO_SIM = str(BIN / "gyro-sim")
DASK = str(BIN / "dask")
#: 24 cases of the fastest settings the sweep supports (~0.2 s each)
SWEEP = ["sweep", "--param", "q=100:400:6", "--param", "vdc=8,10,12,14", "--axes", "1", "--levels", "1",
         "--dwell-s", "0.1", "--noise-s", "0.3", "--no-plots"]
N_CASES = 24
LOOPBACK_ANY = "127.0.0.1:0"


def _env() -> dict:
    env = dict(os.environ)
    env.update(OPENBLAS_NUM_THREADS="1", MPLBACKEND="Agg", PYTHONUNBUFFERED="1")
    env["PATH"] = str(BIN) + os.pathsep + env.get("PATH", "")
    return env


class DaskProcesses:
    """A scheduler and named one-process workers on 127.0.0.1 (the test's own processes)."""

    def __init__(self, tmp: Path):
        self.tmp = tmp
        self.workers: dict[str, subprocess.Popen] = {}
        self.procs: list[subprocess.Popen] = []
        sched_file = tmp / "scheduler.json"
        # --no-dashboard alone still serves HTTP (health, metrics) on 0.0.0.0:8787: bind that to loopback too
        self.scheduler = self._popen([DASK, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                                      "--dashboard-address", LOOPBACK_ANY, "--scheduler-file", str(sched_file)],
                                     "scheduler")
        end = time.monotonic() + 60
        while not sched_file.exists() or not sched_file.read_text().strip():
            assert self.scheduler.poll() is None, self.log("scheduler")
            assert time.monotonic() < end, "scheduler did not start\n" + self.log("scheduler")
            time.sleep(0.1)
        time.sleep(0.1)
        self.address = json.loads(sched_file.read_text())["address"]
        assert self.address.startswith("tcp://127.0.0.1:"), self.address

    def _popen(self, argv, name) -> subprocess.Popen:
        log = open(self.tmp / f"{name}.log", "ab")
        p = subprocess.Popen(argv, env=_env(), stdout=log, stderr=subprocess.STDOUT)
        log.close()
        self.procs.append(p)
        return p

    def log(self, name) -> str:
        return (self.tmp / f"{name}.log").read_text(errors="replace")[-3000:]

    def start_worker(self, name: str) -> None:
        self.workers[name] = self._popen([DASK, "worker", self.address, "--host", "127.0.0.1", "--nthreads", "1",
                                          "--no-dashboard", "--dashboard-address", LOOPBACK_ANY, "--no-nanny",
                                          "--name", name], name)

    def listening(self) -> set:
        """Addresses the scheduler and the workers listen on."""
        import psutil

        out = set()
        for p in self.procs:
            if p.poll() is None:
                out |= {c.laddr.ip for c in psutil.Process(p.pid).net_connections("inet") if c.status == "LISTEN"}
        return out

    def client(self):
        import distributed  # the [cluster] extra, installed by `make setup` (never skipped)

        return distributed.Client(self.address, timeout=30)

    def wait_for_workers(self, n: int) -> None:
        with self.client() as c:
            c.wait_for_workers(n, timeout=90)

    def close(self) -> None:
        """Workers first (while the scheduler is there to say goodbye to), then the scheduler."""
        workers = [p for p in self.procs if p is not self.scheduler]
        for group in (workers, [self.scheduler]):
            for p in group:
                if p.poll() is None:
                    p.terminate()
            for p in group:
                try:
                    p.wait(5)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait(5)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    d = DaskProcesses(tmp_path_factory.mktemp("dask"))
    try:
        d.start_worker("w0")
        d.start_worker("w1")
        d.wait_for_workers(2)
        assert d.listening() == {"127.0.0.1"}, d.listening()  # loopback only
        yield d
    finally:
        d.close()


def _sweep(out: Path, *extra, wait=True, timeout=120):
    argv = [GYRO_SIM, *SWEEP, "--out", str(out), *extra]
    if not wait:
        return subprocess.Popen(argv, env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    return subprocess.run(argv, env=_env(), capture_output=True, text=True, timeout=timeout)


def _rows(out: Path) -> list[list[str]]:
    """Complete rows of results.csv (a torn last line left out), without the wall-time column."""
    with open(out / "results.csv", newline="") as fh:
        lines = list(csv.reader(fh))
    head, body = lines[0], lines[1:]
    k = head.index("wall_s")
    return [r[:k] + r[k + 1:] for r in body if len(r) == len(head)]


def _wait_rows(out: Path, n: int, proc: subprocess.Popen, timeout=90.0) -> int:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        assert proc.poll() is None, f"sweep exited early ({proc.returncode}): {proc.stderr.read()}"
        if (out / "results.csv").exists() and len(_rows(out)) >= n:
            return len(_rows(out))
        time.sleep(0.05)
    raise AssertionError(f"fewer than {n} rows after {timeout} s")


def _once(rows) -> dict:
    """{case: row}, asserting that no case appears twice."""
    cases = [int(r[0]) for r in rows]
    assert len(cases) == len(set(cases)), sorted(cases)
    return {int(r[0]): r for r in rows}


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The sweep with --jobs 1 (in one process): rows by case."""
    out = tmp_path_factory.mktemp("ref")
    p = _sweep(out, "--jobs", "1")
    assert p.returncode == 0, p.stderr
    rows = _once(_rows(out))
    assert sorted(rows) == list(range(N_CASES))
    return rows


def test_cluster_sweep_is_bit_identical_to_jobs_1(cluster, reference, tmp_path):
    p = _sweep(tmp_path, "--cluster", cluster.address)
    assert p.returncode == 0, p.stderr
    rows = _rows(tmp_path)
    assert [int(r[0]) for r in rows] == list(range(N_CASES))  # the final CSV is sorted by case
    assert _once(rows) == reference  # every metric, as written (shortest round-trip repr), bit for bit
    assert f"Dask scheduler {cluster.address}, 2 worker(s)" in p.stderr
    assert "case/s" in p.stderr or "s/case" in p.stderr  # the progress bar's rate
    assert "Traceback" not in p.stderr
    report = json.loads((tmp_path / "results.json").read_text())
    assert report["n_cases"] == N_CASES and report["n_ok"] == N_CASES


@pytest.mark.parametrize("backend", [("--jobs", "2"), ("--cluster", "local:2")], ids=["jobs-2", "local-2"])
def test_local_backends_are_bit_identical_to_jobs_1(backend, reference, tmp_path):
    p = _sweep(tmp_path, *backend)
    assert p.returncode == 0, p.stderr
    assert [int(r[0]) for r in _rows(tmp_path)] == list(range(N_CASES))
    assert _once(_rows(tmp_path)) == reference


def test_a_worker_killed_mid_sweep_loses_no_case(cluster, reference, tmp_path):
    """SIGKILL the worker that is running a batch once a few results are on disk: Dask reruns its batch
    on the other worker; every case is in the CSV exactly once, identical to --jobs 1."""
    proc = _sweep(tmp_path, "--cluster", cluster.address, "--batch-size", "1", wait=False)
    try:
        _wait_rows(tmp_path, 4, proc)
        with cluster.client() as c:
            names = {a: w["name"] for a, w in c.scheduler_info(n_workers=-1)["workers"].items()}
            busy = [names[a] for a, keys in c.processing().items() if keys]
        victim = busy[0] if busy else "w0"
        cluster.workers[victim].send_signal(signal.SIGKILL)
        cluster.workers[victim].wait(10)
        done_at_kill = len(_rows(tmp_path))
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        cluster.start_worker("w0" if victim == "w0" else "w1")
        cluster.wait_for_workers(2)
    assert proc.returncode == 0, err
    assert done_at_kill < N_CASES, "the sweep ended before the kill: nothing was tested"
    rows = _once(_rows(tmp_path))
    assert rows == reference
    print(f"killed {victim} (busy: {busy}) with {done_at_kill} of {N_CASES} cases on disk")


def test_resume_after_the_client_is_stopped_then_killed(cluster, reference, tmp_path):
    """SIGTERM mid-sweep: one line, exit 143, the finished cases kept; --resume, SIGKILL mid-sweep;
    --resume to the end: every case exactly once, identical to the uninterrupted --jobs 1 sweep."""
    args = ("--cluster", cluster.address, "--batch-size", "1")
    p1 = _sweep(tmp_path, *args, wait=False)
    try:
        _wait_rows(tmp_path, 4, p1)
        p1.send_signal(signal.SIGTERM)
        _, err1 = p1.communicate(timeout=60)
    finally:
        if p1.poll() is None:
            p1.kill()
    assert p1.returncode == 128 + signal.SIGTERM, err1
    assert "Traceback" not in err1
    last = err1.strip().splitlines()[-1]
    assert last.startswith("gyro-sim sweep: interrupted (SIGTERM); ") and "--resume" in last, err1
    first = _once(_rows(tmp_path))
    assert f"{len(first)} of {N_CASES} cases saved" in last
    assert 0 < len(first) < N_CASES
    assert all(reference[i] == r for i, r in first.items())

    p2 = _sweep(tmp_path, *args, "--resume", wait=False)
    try:
        _wait_rows(tmp_path, len(first) + max(1, (N_CASES - len(first)) // 3), p2)
        p2.send_signal(signal.SIGKILL)  # nothing flushed on the way out: only what each batch fsync-ed
        p2.wait(30)
    finally:
        if p2.poll() is None:
            p2.kill()
    second = _once(_rows(tmp_path))
    assert len(first) < len(second) and set(first) <= set(second)
    assert all(reference[i] == r for i, r in second.items())

    p3 = _sweep(tmp_path, *args, "--resume")
    assert p3.returncode == 0, p3.stderr
    assert f"{N_CASES} cases, Dask cluster {cluster.address}; " in p3.stderr
    rows = _rows(tmp_path)
    assert [int(r[0]) for r in rows] == list(range(N_CASES))
    assert _once(rows) == reference
    print(f"SIGTERM after {len(first)} cases, SIGKILL after {len(second)}, resumed to {N_CASES}")
