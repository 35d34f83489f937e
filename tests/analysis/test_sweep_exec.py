"""Sweep backends without Dask: batching rule, a user's own executor, Dask only imported on its path."""
from __future__ import annotations

import subprocess
import sys
from concurrent.futures import ProcessPoolExecutor

import pytest

from gyro_sim.analysis import sweep as sw
from gyro_sim.analysis import sweep_exec as ex
from gyro_sim.analysis.sweep_store import SweepStore
from gyro_sim.validation import UserError

SETTINGS = sw.SweepSettings(n_axes=1, n_levels=1, dwell_s=0.1, noise_s=0.3)
CASES = [{"quality_factor": q} for q in (100.0, 150.0, 200.0, 250.0, 300.0)]


def test_batch_size_rule():
    assert ex.choose_batch_size(1.0, 100_000, 100) == 4  # ~TARGET_BATCH_S of work per task
    assert ex.choose_batch_size(0.01, 100_000, 10) == 400
    assert ex.choose_batch_size(0.01, 1000, 10) == 25  # each worker gets >= MIN_BATCHES_PER_WORKER batches
    assert ex.choose_batch_size(10.0, 100, 2) == 1
    assert ex.choose_batch_size(0.0, 3, 8) == 1


def test_parse_cluster():
    assert ex.parse_cluster("local:3") == ("local", 3)
    assert ex.parse_cluster("tcp://127.0.0.1:8786") == ("address", "tcp://127.0.0.1:8786")
    assert ex.parse_cluster("10.0.0.5:8786") == ("address", "tcp://10.0.0.5:8786")
    for bad in ("local:0", "local:x", "nohost", "tcp://h:99999", "http://h:80"):
        with pytest.raises(UserError, match="--cluster"):
            ex.parse_cluster(bad)


def test_a_users_executor_gives_the_in_process_results_and_fills_the_store(tmp_path):
    ref = ex.run_sweep(CASES, SETTINGS, jobs=1, progress=None)
    store = SweepStore.open(tmp_path, CASES, ["quality_factor"], SETTINGS)
    with ProcessPoolExecutor(2) as pool:
        rows = ex.run_sweep(CASES, SETTINGS, executor=pool, store=store, progress=None)
    def strip(r):
        return {k: v for k, v in r.as_row().items() if k != "wall_s"}

    assert [strip(r) for r in rows] == [strip(r) for r in ref]
    assert [strip(r) for r in store.rows()] == [strip(r) for r in ref]  # as read back from results.csv
    # resume: nothing left to run, the executor is never asked
    again = SweepStore.open(tmp_path, CASES, ["quality_factor"], SETTINGS, resume=True)

    class Refuse:
        def submit(self, *a, **k):
            raise AssertionError("no case should run")

    assert [strip(r) for r in ex.run_sweep(CASES, SETTINGS, executor=Refuse(), store=again, progress=None)] == \
        [strip(r) for r in ref]


def test_noop_batches_measure_overhead():
    with ProcessPoolExecutor(1) as pool:
        rows = ex.run_cases(CASES, SETTINGS, executor=pool, fn=ex.noop_batch, batch_size=2, progress=None)
    assert [r.case for r in rows] == list(range(len(CASES))) and not any(r.ok for r in rows)


def test_core_and_sweep_help_do_not_import_dask():
    code = ("import sys\nimport gyro_sim.analysis.sweep, gyro_sim.analysis.sweep_exec, gyro_sim.analysis.sweep_store\n"
            "from gyro_sim.cli import main\n"
            "try:\n    main(['sweep', '--help'])\nexcept SystemExit:\n    pass\n"
            "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('dask', 'distributed', 'tqdm'))\n"
            "assert not bad, bad\nprint('clean')\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0 and p.stdout.strip().endswith("clean"), p.stderr
    assert "--cluster" in p.stdout and "--resume" in p.stdout
