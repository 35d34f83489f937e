"""Benchmark of `gyro-sim sweep` backends, and the predicted wall time of a 1e5-case sweep on N workers.

Measured in one run, on the CLI's default case (3 axes, 3 levels per sign, 0.25 s dwell, 3 s noise
record; ``--axes/--noise-s`` change it), each case appended to a results.csv as the CLI does:

- ``t_case``: median wall time of one case (s), from the ``--jobs 1`` run;
- cases/s of ``--jobs 1`` (this process), ``--jobs 2`` (a local process pool) and ``--cluster local:2``
  (a Dask ``LocalCluster`` of 2 one-thread workers on 127.0.0.1; its start-up ``t_start``, up to the
  first case done on each worker, apart);
- the scheduling overhead per case through the Dask path: no-op batches (:func:`noop_batch`) through
  the same executor, batching and store, at batch size 1 and at the batch size the sweep would choose
  for 1e5 cases (:func:`choose_batch_size` from ``t_case``): ``o_case = wall / cases``.

Prediction (printed for N = 1 ... 256 workers)::

    T(n, N) = t_start + n * t_case / (N * eta) + n * o_case(b)

with ``eta`` the parallel efficiency measured on ``local:2`` (cases/s of ``local:2`` over twice the
cases/s of ``--jobs 1``, at most 1) and ``o_case(b)`` the no-op overhead per case at the chosen batch
size ``b``, counted as serial (the client and the scheduler handle every task one after the other).
With ~1 s cases and b ~ 4 the serial term stays far below the compute term up to hundreds of workers;
at b = 1 it is what dask/distributed#2181 describes.

    .venv/bin/python benchmarks/bench_sweep.py [--cases 16] [--noop 2000] [--axes 3] [--noise-s 3]
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from gyro_sim.analysis import sweep as sw  # noqa: E402
from gyro_sim.analysis import sweep_exec as ex  # noqa: E402
from gyro_sim.analysis.sweep_store import SweepStore  # noqa: E402

N_TOTAL = 100_000


def _timed(cases, settings, **kw):
    """(wall s, rows) of a sweep of ``cases`` into a fresh results.csv."""
    with tempfile.TemporaryDirectory() as d:
        store = SweepStore.open(d, cases, ["quality_factor"], settings)
        t0 = time.perf_counter()
        rows = ex.run_sweep(cases, settings, store=store, progress=None, **kw)
        return time.perf_counter() - t0, rows


def _noop(executor, n, settings, batch):
    cases = [{"quality_factor": 100.0 + i} for i in range(n)]
    with tempfile.TemporaryDirectory() as d:
        store = SweepStore.open(d, cases, ["quality_factor"], settings)
        t0 = time.perf_counter()
        ex.run_cases(cases, settings, executor=executor, store=store, progress=None, fn=ex.noop_batch,
                     batch_size=batch)
        return (time.perf_counter() - t0) / n


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=16, help="cases per backend (default 16)")
    ap.add_argument("--noop", type=int, default=2000, help="no-op cases for the overhead (default 2000)")
    ap.add_argument("--axes", type=int, default=3, choices=(1, 3))
    ap.add_argument("--noise-s", type=float, default=3.0)
    a = ap.parse_args(argv)
    settings = sw.SweepSettings(n_axes=a.axes, noise_s=a.noise_s)
    cases = [{"quality_factor": q} for q in (100.0 + 300.0 * i / max(1, a.cases - 1) for i in range(a.cases))]
    results = {}
    wall, rows = _timed(cases, settings, jobs=1)
    t_case = statistics.median(r.wall_s for r in rows)
    ref = [{k: v for k, v in r.as_row().items() if k != "wall_s"} for r in rows]
    results["--jobs 1"] = (wall, len(rows))
    wall, rows = _timed(cases, settings, jobs=2)
    results["--jobs 2"] = (wall, len(rows))
    t0 = time.perf_counter()
    with ex.dask_executor("local:2", stream=sys.stderr) as executor:
        for f in [executor.submit(ex.run_batch, [(0, cases[0])], settings) for _ in range(2)]:
            f.result()  # workers up, gyro_sim imported, first-use caches built
        t_start = time.perf_counter() - t0
        wall, rows2 = _timed(cases, settings, executor=executor)
        results["--cluster local:2"] = (wall, len(rows2))
        same = [{k: v for k, v in r.as_row().items() if k != "wall_s"} for r in rows2] == ref
        b = ex.choose_batch_size(t_case, N_TOTAL, 2)
        o1 = _noop(executor, min(a.noop, 500), settings, 1)
        ob = _noop(executor, a.noop, settings, b)
    print(f"\nper-case time t_case = {t_case:.3f} s ({a.axes} axes, {settings.profile_steps()} samples per case); "
          f"LocalCluster(2) start-up t_start = {t_start:.1f} s; local:2 bit-identical to --jobs 1: {same}\n")
    print("| backend | cases | wall (s) | cases/s |\n|---|---|---|---|")
    for k, (w, n) in results.items():
        print(f"| `{k}` | {n} | {w:.2f} | {n / w:.2f} |")
    eta = min(1.0, (results["--cluster local:2"][1] / results["--cluster local:2"][0])
              / (2 * results["--jobs 1"][1] / results["--jobs 1"][0]))
    print(f"\nscheduling overhead per case through the Dask path (no-op cases, results.csv appended):\n"
          f"| batch size | overhead per case (ms) |\n|---|---|\n| 1 | {1e3 * o1:.2f} |\n"
          f"| {b} (chosen for 1e5 cases of {t_case:.2f} s) | {1e3 * ob:.3f} |")
    print(f"\npredicted wall time of {N_TOTAL:.0e} cases, T = t_start + n t_case / (N eta) + n o_case "
          f"(eta = {eta:.2f}, measured on local:2):\n| workers N | T, batch {b} | T, batch 1 |\n|---|---|---|")
    for n_w in (1, 2, 8, 32, 128, 256):
        tb = t_start + N_TOTAL * t_case / (n_w * eta) + N_TOTAL * ob
        t1 = t_start + N_TOTAL * t_case / (n_w * eta) + N_TOTAL * o1
        print(f"| {n_w} | {tb / 3600:.2f} h ({tb:.0f} s) | {t1 / 3600:.2f} h ({t1:.0f} s) |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
