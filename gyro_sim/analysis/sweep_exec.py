"""Where a sweep's cases run: this process, a local process pool, or any executor (a Dask cluster).

Executors
---------
:func:`run_cases` takes any ``concurrent.futures.Executor``-like object with
``submit(fn, *args) -> Future`` (a ``ProcessPoolExecutor``, Dask's
``Client.get_executor()``, Ray's ``ray.util.multiprocessing.Pool``-backed
adapters, ...). ``gyro-sim sweep --jobs N`` uses :func:`local_pool`,
``--cluster ADDRESS`` uses :func:`dask_executor` (Dask is imported on that
path only; ``pip install 'gyro_sim[cluster]'``).

Batching
--------
Cases go to the executor in batches of consecutive indices (one task per
batch), since at ~1e5 cases the per-task overhead of a scheduler dominates
(dask/distributed#2181). The first ``min(workers, missing)`` cases run one
per task as a probe (each worker warms up); the batch size is then
:func:`choose_batch_size`: ``round(target_s / t_case)`` cases, with
``t_case`` the median wall time of the probe cases, capped so each worker
gets at least ``min_batches_per_worker`` batches of what is left, and at
least 1. At most ``2 x workers`` batches are in flight (a Dask cluster's
workers are recounted every 5 s, so workers that join later get work); each finished batch
is handed to the store (:class:`~gyro_sim.analysis.sweep_store.SweepStore`,
appended and fsync-ed) as it completes, in completion order.

Seeds
-----
Case ``i`` runs with the emulator seed
:func:`~gyro_sim.analysis.sweep.case_seed` ``(settings.seed, i)`` (``SeedSequence(seed, spawn_key=(i,))``),
whatever worker, batch or order it runs in: a sweep's metrics are identical
bit for bit with ``--jobs 1``, ``--jobs N`` and any cluster.

Faults
------
A worker lost mid-batch: the executor reruns the batch (Dask reschedules it
on another worker); the store keeps the first row of a case, so none is
duplicated. A batch that fails on the executor itself (Dask's
``KilledWorker`` after repeated losses, a lost scheduler) stops the sweep
with :class:`SweepAborted`; an interrupt (``KeyboardInterrupt``) cancels
the batches in flight. Either way every case that finished is on disk and
``--resume`` runs the rest.
"""
from __future__ import annotations

import concurrent.futures as cf
import os
import signal
import statistics
import sys
import time
from contextlib import contextmanager

from gyro_sim.analysis.sweep import CaseResult, SweepSettings, run_case
from gyro_sim.validation import UserError, integer

__all__ = ["run_sweep", "run_cases", "run_batch", "noop_batch", "choose_batch_size", "executor_workers", "local_pool",
           "dask_executor", "parse_cluster", "SweepAborted", "TARGET_BATCH_S", "MIN_BATCHES_PER_WORKER"]

#: wall time aimed at per batch (s)
TARGET_BATCH_S = 4.0
#: each worker gets at least this many batches of the cases left after the probe
MIN_BATCHES_PER_WORKER = 4
#: seconds to reach a Dask scheduler
CONNECT_TIMEOUT_S = 20.0
#: Dask settings of the ``local:N`` workers. A case is numpy-heavy Python: the worker's statistical
#: profiler (every 10 ms) and the nanny's ``MALLOC_TRIM_THRESHOLD_=65536`` (which turns off glibc's dynamic
#: mmap threshold, so every large array is a fresh mmap) made a case ~1.7x slower than in a plain process.
LOCAL_CLUSTER_CONFIG = {"distributed.worker.profile.enabled": False,
                        "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}


class SweepAborted(UserError):
    """The executor failed a batch (not a case): the sweep stopped; finished cases are saved."""


def run_batch(items: list, settings: SweepSettings) -> list:
    """Run the cases ``items`` = ``[(index, params), ...]`` one after the other (one executor task).

    Returns
    -------
    list of CaseResult
        In the order of ``items``.
    """
    return [run_case(i, p, settings) for i, p in items]


def noop_batch(items: list, settings: SweepSettings) -> list:
    """A batch that does no work: ``ok=False`` results (measures the scheduling overhead per case)."""
    return [CaseResult(i, dict(p), error="no-op") for i, p in items]


def choose_batch_size(case_s: float, remaining: int, workers: int, target_s: float = TARGET_BATCH_S,
                      min_batches_per_worker: int = MIN_BATCHES_PER_WORKER) -> int:
    """Cases per task: ``round(target_s / case_s)``, at most ``remaining / (workers x min_batches_per_worker)``.

    Parameters
    ----------
    case_s : float
        Measured wall time of one case (s).
    remaining : int
        Cases left to schedule.
    workers : int
        Workers (processes or threads) of the executor.
    target_s : float
        Wall time aimed at per batch (s).
    min_batches_per_worker : int
        Batches each worker should get at least (load balance, progress, little lost on a failure).

    Returns
    -------
    int
        At least 1.
    """
    by_time = max(1, round(target_s / max(case_s, 1e-6)))
    cap = max(1, remaining // max(1, workers * min_batches_per_worker))
    return int(min(by_time, cap))


def executor_workers(executor) -> int:
    """Workers of an executor: Dask's total threads, a stdlib pool's ``_max_workers``, else the CPU count."""
    client = getattr(executor, "_client", None)
    if client is not None:
        try:
            return max(1, sum(client.nthreads().values()))
        except Exception:  # noqa: BLE001 - a count is only advice
            return 1
    n = getattr(executor, "_max_workers", None) or getattr(executor, "max_workers", None)
    return int(n) if isinstance(n, int) and n > 0 else (os.cpu_count() or 1)


class _Lines:
    """Today's progress: a line per finished case (``[k/n] case i ok; ... elapsed, ~... left``)."""

    def __init__(self, total: int, initial: int, stream):
        self.total, self.k, self.k0, self.stream, self.t0 = total, initial, initial, stream, time.perf_counter()

    def update(self, rows: list) -> None:
        for r in rows:
            self.k += 1
            el = time.perf_counter() - self.t0
            eta = el / (self.k - self.k0) * (self.total - self.k)
            msg = "ok" if r.ok else f"FAILED ({r.error})"
            print(f"[{self.k}/{self.total}] case {r.case} {msg}; {el:.1f} s elapsed, ~{eta:.0f} s left",
                  file=self.stream, flush=True)

    def close(self) -> None:
        pass


class _Bar:
    """A progress bar with cases/s and ETA: tqdm on ``stream``, else a line at most every 2 s."""

    def __init__(self, total: int, initial: int, stream):
        self.total, self.k, self.k0, self.stream, self.failed = total, initial, initial, stream, 0
        self.t0 = self._last = time.perf_counter()
        try:
            from tqdm import tqdm
        except ImportError:
            self.bar = None
        else:
            self.bar = tqdm(total=total, initial=initial, unit="case", file=stream, mininterval=0.5, smoothing=0.05,
                            desc="sweep", dynamic_ncols=True)

    def update(self, rows: list) -> None:
        self.k += len(rows)
        self.failed += sum(1 for r in rows if not r.ok)
        if self.bar is not None:
            if self.failed:
                self.bar.set_postfix(refused=self.failed, refresh=False)
            self.bar.update(len(rows))
            return
        now = time.perf_counter()
        if now - self._last >= 2.0 or self.k == self.total:
            self._last = now
            rate = (self.k - self.k0) / max(now - self.t0, 1e-9)
            eta = (self.total - self.k) / rate if rate > 0 else float("inf")
            print(f"sweep: {self.k}/{self.total} cases, {rate:.2f} cases/s, ETA {eta:.0f} s", file=self.stream,
                  flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _reporter(progress, total: int, initial: int):
    if progress is None:
        return None
    if progress in ("stderr", "bar"):
        return (_Bar if progress == "bar" else _Lines)(total, initial, sys.stderr)
    return _Lines(total, initial, progress)


def _collect(fut, items, store, results, reporter, n_total) -> None:
    """The rows of a finished batch future: into ``results``, the store and the progress."""
    try:
        rows = fut.result()
    except UserError:
        raise
    except Exception as exc:  # noqa: BLE001 - the executor failed the batch, not the case
        done = len(store.done) if store is not None else len(results)
        raise SweepAborted(f"the batch of cases {items[0][0]}..{items[-1][0]} failed on the executor "
                           f"({type(exc).__name__}: {exc}); {done} of {n_total} cases are saved") from None
    rows = [r for r in rows if r.case not in results]
    for r in rows:
        results[r.case] = r
    if store is not None and rows:
        store.append(rows)
    if reporter is not None:
        reporter.update(rows)


def _run_pool(executor, fn, items: list, settings, batch_size, workers, collect) -> None:
    """Probe, batch and stream ``items`` through ``executor`` (see the module doc)."""
    fixed = workers is not None
    workers = workers or executor_workers(executor)
    inflight = {}
    seen = {"workers": workers, "at": time.monotonic()}

    def window():  # 2 batches per worker in flight; a cluster's workers recounted every 5 s (they may join)
        if not fixed and time.monotonic() - seen["at"] > 5.0:
            seen["workers"], seen["at"] = executor_workers(executor), time.monotonic()
        return max(2, 2 * seen["workers"])

    def submit(chunk):
        inflight[executor.submit(fn, chunk, settings)] = chunk

    def drain(block_until):
        while len(inflight) > block_until:
            fin, _ = cf.wait(list(inflight), return_when=cf.FIRST_COMPLETED)
            for f in fin:
                collect(f, inflight.pop(f))

    try:
        pos = 0
        if batch_size is None:  # probe: one case per worker, one per task
            probe = items[:max(1, min(workers, len(items)))]
            for it in probe:
                submit([it])
            times = []
            for f in cf.as_completed(list(inflight)):
                collect(f, inflight.pop(f))
                times += [r.wall_s for r in f.result() if r.ok] or [r.wall_s for r in f.result()]
            pos = len(probe)
            batch_size = choose_batch_size(statistics.median(times) if times else 1.0, len(items) - pos, workers)
        for lo in range(pos, len(items), batch_size):
            drain(window() - 1)
            submit(items[lo:lo + batch_size])
        drain(0)
    except BaseException:
        for f in inflight:
            f.cancel()
        raise


def run_cases(cases: list, settings: SweepSettings, *, jobs: int = 1, executor=None, store=None,
              progress="stderr", batch_size: int | None = None, workers: int | None = None,
              fn=run_batch) -> list:
    """Run the cases of a sweep that are not yet in ``store``, here, in a local pool or on ``executor``.

    Parameters
    ----------
    cases : list of dict
        Parameters of every case (:func:`gyro_sim.analysis.sweep.sample_cases`).
    settings : SweepSettings
        Shared profile and settings (case ``i`` is seeded ``case_seed(settings.seed, i)``).
    jobs : int
        Without ``executor``: worker processes of a local pool (1: in this process, no batching).
    executor : concurrent.futures.Executor-like, optional
        Any object with ``submit(fn, *args) -> Future`` (e.g. ``distributed.Client.get_executor()``);
        the caller owns it (it is not shut down).
    store : SweepStore, optional
        Receives each finished batch at once; its :attr:`done` cases are skipped.
    progress : "stderr", "bar", stream or None
        A line per case on stderr or the stream, a progress bar on stderr (cases/s, ETA), or none.
    batch_size : int, optional
        Cases per task (default: :func:`choose_batch_size` after a probe).
    workers : int, optional
        Workers of ``executor`` (default :func:`executor_workers`).
    fn : callable
        ``fn(items, settings) -> list of CaseResult`` run per task (:func:`run_batch`; :func:`noop_batch`
        measures overhead).

    Returns
    -------
    list of CaseResult
        Every case (those of the store included), in case order.
    """
    done = dict(store.done) if store is not None else {}
    items = [(i, c) for i, c in enumerate(cases) if i not in done]
    results = dict(done)
    reporter = _reporter(progress, len(cases), len(done))

    def collect(fut, chunk):
        _collect(fut, chunk, store, results, reporter, len(cases))

    try:
        if executor is None and (jobs <= 1 or len(items) <= 1):
            for it in items:
                f = cf.Future()
                f.set_result(fn([it], settings))
                collect(f, [it])
        elif executor is None:
            with local_pool(jobs) as ex:
                _run_pool(ex, fn, items, settings, batch_size, min(jobs, len(items)), collect)
        else:
            _run_pool(executor, fn, items, settings, batch_size, workers, collect)
    finally:
        if reporter is not None:
            reporter.close()
    return [results[i] for i in sorted(results)]


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole group: the parent handles it


@contextmanager
def local_pool(jobs: int):
    """A ``ProcessPoolExecutor`` of ``jobs`` processes that leave Ctrl-C to the parent; on an error or an
    interrupt the queued tasks are cancelled (running ones finish)."""
    ex = cf.ProcessPoolExecutor(max_workers=jobs, initializer=_ignore_sigint)
    try:
        yield ex
    except BaseException:
        ex.shutdown(wait=False, cancel_futures=True)
        raise
    ex.shutdown(wait=True)


def parse_cluster(text: str) -> tuple[str, object]:
    """``--cluster`` value: ``("local", n_workers)`` for ``local:N``, else ``("address", "tcp://host:port")``.

    Raises
    ------
    UserError
        Not ``local:N`` (N >= 1) nor a scheduler address ``[tcp://]host:port``.
    """
    text = text.strip()
    if text.startswith("local:"):
        try:
            return "local", integer("--cluster local:N", int(text[6:]), minimum=1, maximum=1024)
        except ValueError as exc:
            raise UserError(f"--cluster {text!r}: expected local:N with N workers, 1..1024 ({exc})") from None
    addr = text if "://" in text else f"tcp://{text}"
    scheme, _, rest = addr.partition("://")
    host, _, port = rest.rpartition(":")
    if scheme not in ("tcp", "tls", "ucx", "inproc") or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise UserError(f"--cluster {text!r}: expected a Dask scheduler address tcp://host:port or local:N")
    return "address", addr


def _main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def _dashboard(client) -> str | None:
    try:
        if "dashboard" not in client.scheduler_info().get("services", {}):
            return None
        return client.dashboard_link
    except Exception:  # noqa: BLE001 - informational only
        return None


@contextmanager
def dask_executor(address: str, stream=sys.stderr):
    """An executor on a Dask cluster: ``local:N`` starts a ``LocalCluster`` of N one-thread worker
    processes on 127.0.0.1 (with :data:`LOCAL_CLUSTER_CONFIG`), anything else connects to that
    scheduler. Prints the scheduler, its workers and the dashboard (when it has one) on ``stream``;
    closes what it opened.

    Raises
    ------
    UserError
        Dask is not installed, the address is malformed or the scheduler cannot be reached.
    """
    kind, value = parse_cluster(address)
    try:
        import dask
        from distributed import Client, LocalCluster
    except ImportError:
        raise UserError("--cluster needs Dask: pip install 'gyro_sim[cluster]' (dask[distributed])") from None
    cluster = None
    try:
        if kind == "local":
            # the worker processes inherit an ignored SIGINT: Ctrl-C (sent to the whole group) is the client's
            old = signal.signal(signal.SIGINT, signal.SIG_IGN) if _main_thread() else None
            try:
                with dask.config.set(LOCAL_CLUSTER_CONFIG):
                    cluster = LocalCluster(n_workers=value, threads_per_worker=1, processes=True, host="127.0.0.1",
                                           dashboard_address="127.0.0.1:0")
            finally:
                if old is not None:
                    signal.signal(signal.SIGINT, old)
            client = Client(cluster)
        else:
            client = Client(value, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError, RuntimeError) as exc:  # RuntimeError: a LocalCluster worker did not start
        if cluster is not None:
            cluster.close()
        raise UserError(f"--cluster {address}: cannot reach a Dask scheduler ({type(exc).__name__}: {exc}); "
                        "start one (dask scheduler) or use local:N") from None
    try:
        n = len(client.scheduler_info(n_workers=-1).get("workers", {}))
        dash = _dashboard(client)
        print(f"gyro-sim sweep: Dask scheduler {client.scheduler.address}, {n} worker(s)"
              + (f"; dashboard {dash}" if dash else "; no dashboard (install bokeh for one)")
              + ("" if n else "; waiting for workers to join"), file=stream, flush=True)
        yield client.get_executor(pure=False)
    finally:
        if sys.exc_info()[0] is not None:  # interrupted: Dask's shutdown warnings would bury the one-line message
            import logging

            logging.getLogger("distributed").setLevel(logging.ERROR)
        client.close()
        if cluster is not None:
            cluster.close()


def run_sweep(cases: list, settings: SweepSettings, jobs: int = 1, progress="stderr", executor=None,
              store=None, batch_size: int | None = None) -> list:
    """Run all cases: here (``jobs`` 1), in a local pool of ``jobs`` processes, or on ``executor``.

    Parameters
    ----------
    cases : list of dict
        Parameters of each case (:func:`sample_cases`).
    settings : SweepSettings
        Shared profile and settings; case ``i`` is seeded :func:`case_seed` ``(settings.seed, i)`` wherever it runs.
    jobs : int
        Worker processes without ``executor`` (1: in this process).
    progress : "stderr", "bar", stream or None
        A line per finished case (stderr or the stream), a progress bar on stderr, or nothing.
    executor : concurrent.futures.Executor-like, optional
        Anything with ``submit`` returning a ``concurrent.futures.Future`` (``distributed.Client.get_executor()``,
        a stdlib pool, ...); cases go to it in batches (module docstring).
    store : gyro_sim.analysis.sweep_store.SweepStore, optional
        Each finished case is appended to it at once; the cases it holds are not run again.
    batch_size : int, optional
        Cases per executor task (default: chosen from a probe's per-case time).

    Returns
    -------
    list of CaseResult
        In case order.
    """
    return run_cases(cases, settings, jobs=jobs, executor=executor, store=store, progress=progress,
                     batch_size=batch_size)
