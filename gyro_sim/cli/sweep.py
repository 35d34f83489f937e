"""``gyro-sim sweep``: the emulator over a parameter sample (see :mod:`gyro_sim.analysis.sweep`).

Units at this edge: ``--rate-max-deg-s`` in deg/s, ``--dwell-s`` and
``--noise-s`` in s; ``--param`` / ``--set`` values in the units of the named
field (SI). Before the first case runs the command checks every option, the
parameter names, the first case's configuration, the sweep's size
(:func:`gyro_sim.analysis.sweep.check_size`) and that ``--out`` is a writable
directory.

Backends: in this process (default), ``--jobs N`` local processes, or
``--cluster ADDRESS`` (a Dask scheduler ``tcp://host:8786``, or ``local:N``
for a ``LocalCluster`` of N workers on 127.0.0.1; needs the ``[cluster]``
extra). Each finished case is appended to ``OUT/results.csv`` at once
(:mod:`gyro_sim.analysis.sweep_store`); ``--resume`` runs only the cases
missing from it. The report files are made from the full CSV at the end.

Exit codes: 0 when at least one case ran, 1 when every case was refused, 2
user error (one line; a full disk too: finished cases saved, ``--resume`` once
there is space), 3 the executor failed (finished cases saved), 130 / 143
interrupted by SIGINT / SIGTERM (finished cases saved; ``--resume``).
"""
from __future__ import annotations

import contextlib
import errno
import math
import os
import signal
import sys
import threading

from gyro_sim.validation import DISK_FULL_ERRNOS, UserError, os_error_text

__all__ = ["register", "cmd_sweep", "add_sweep_arguments"]


def _check_settings(args) -> None:
    """Profile options: finite, positive (one line naming the option)."""
    for opt, value, lo in (("--dwell-s", args.dwell_s, 0.0), ("--noise-s", args.noise_s, 0.0),
                           ("--rate-max-deg-s", args.rate_max_deg_s, 0.0)):
        if not (math.isfinite(value) and value > lo):
            raise UserError(f"{opt} {value!r}: must be a finite number > 0")
    if args.levels < 1:
        raise UserError(f"--levels {args.levels}: must be >= 1")


@contextlib.contextmanager
def _sigterm_as_interrupt():
    """SIGTERM raises KeyboardInterrupt (as SIGINT does) while the sweep runs; yields the signal seen."""
    seen = {"sig": signal.SIGINT}
    if threading.current_thread() is not threading.main_thread():
        yield seen
        return

    def handler(signum, frame):
        seen["sig"] = signum
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, handler)
    try:
        yield seen
    finally:
        signal.signal(signal.SIGTERM, old)


def _backend(args):
    """(jobs, cluster address or None, jobs for the memory check) of the options; checked before any work."""
    from gyro_sim.analysis.sweep_exec import parse_cluster

    if args.batch_size is not None and args.batch_size < 1:
        raise UserError(f"--batch-size {args.batch_size}: must be >= 1")
    if args.cluster is None:
        jobs = args.jobs if args.jobs is not None else 1
        jobs = jobs if jobs > 0 else (os.cpu_count() or 1)
        return jobs, None, jobs
    if args.jobs is not None:
        raise UserError("--jobs and --cluster: choose one (--jobs for local processes, --cluster for Dask)")
    kind, value = parse_cluster(args.cluster)
    return 1, args.cluster, value if kind == "local" else 1


def _mcap_dir(args, cluster) -> str | None:
    """OUT/cases for ``--mcap``; absolute on a cluster, whose workers do not share this working directory."""
    if not args.mcap:
        return None
    path = os.path.join(args.out, "cases")
    return os.path.abspath(path) if cluster else path


def _run(sw, cases, settings, store, args, jobs, cluster) -> int | None:
    """Run the missing cases into ``store``; an exit status when the sweep stopped early, else None."""
    from gyro_sim.analysis.sweep_exec import SweepAborted, dask_executor, run_sweep

    n = len(cases)
    with _sigterm_as_interrupt() as seen:
        try:
            if cluster:
                with dask_executor(cluster) as ex:
                    run_sweep(cases, settings, executor=ex, store=store, progress="bar",
                                 batch_size=args.batch_size)
            else:
                run_sweep(cases, settings, jobs=jobs, store=store, batch_size=args.batch_size)
        except KeyboardInterrupt:
            store.close()
            name = signal.Signals(seen["sig"]).name
            print(f"gyro-sim sweep: interrupted ({name}); {len(store.done)} of {n} cases saved in "
                  f"{store.csv_path}; rerun with --resume to finish", file=sys.stderr)
            return 128 + int(seen["sig"])
        except SweepAborted as exc:
            store.close()
            print(f"gyro-sim sweep: stopped: {exc} in {store.csv_path}; rerun with --resume to finish",
                  file=sys.stderr)
            return 3
    return None


@contextlib.contextmanager
def _resumable_on_a_full_disk(store):
    """A full disk (ENOSPC, EDQUOT) or a file past the size limit (EFBIG) while the cases run or the
    report is written: one line naming the file, that the finished cases are kept and how to go on."""
    try:
        yield
    except OSError as exc:
        if exc.errno not in DISK_FULL_ERRNOS and exc.errno != errno.EFBIG:
            raise
        try:
            store.close()
        except OSError:
            pass  # what was appended before is on disk; a torn last line is dropped on --resume
        why = "the disk is full; " if exc.errno in DISK_FULL_ERRNOS else ""
        raise UserError(f"{os_error_text(exc)}; {why}the finished cases are kept in {store.csv_path}: "
                        "rerun with --resume once there is space") from None


def cmd_sweep(args) -> int:
    """Run ``gyro-sim sweep``: every option, the output directory and the size checked before the first case.

    Parameters
    ----------
    args : argparse.Namespace
        The options of :func:`add_sweep_arguments`.

    Returns
    -------
    int
        0 when at least one case ran, 1 when none did, 3 / 130 / 143 when the sweep stopped early.
    """
    from gyro_sim.analysis import sweep as sw
    from gyro_sim.analysis.sweep_report import write_sweep_outputs
    from gyro_sim.analysis.sweep_store import SweepStore
    from gyro_sim.cli.app import check_output_dir

    _check_settings(args)
    specs = [sw.parse_param(t) for t in args.param]
    names = [s.name for s in specs]
    if len(set(names)) != len(names):
        raise UserError("--param: a parameter is given twice")
    base = dict(sw.parse_fixed(t) for t in args.set)
    if "excitation_ratio" in names and sw.drive_frequency_hook() is None:
        raise UserError("excitation_ratio needs an explicit drive frequency in the emulator "
                        "(EmulatorConfig.drive_frequency_hz), which this core does not have")
    jobs, cluster, mem_jobs = _backend(args)
    settings = sw.SweepSettings(n_axes=args.axes, rate_max_rad_s=math.radians(args.rate_max_deg_s),
                                n_levels=args.levels, dwell_s=args.dwell_s, noise_s=args.noise_s, seed=args.seed,
                                base=base, mcap_dir=_mcap_dir(args, cluster))
    n_cases = sw.case_count(specs, args.sample, args.n)
    if args.sample == "grid" or args.n is not None:
        sw.check_size(n_cases, settings, mem_jobs)
    cases = sw.sample_cases(specs, args.sample, args.n, args.seed)
    # validate the first case here (one clear line instead of N worker errors)
    try:
        sw.config_for(cases[0], settings)
    except (TypeError, ValueError) as exc:
        raise UserError(f"case 0 ({cases[0]}): {exc}") from None
    check_output_dir(args.out, "--out")
    if settings.mcap_dir:
        check_output_dir(settings.mcap_dir, "--out")
    store = SweepStore.open(args.out, cases, names, settings, resume=args.resume)
    where = f"Dask cluster {cluster}" if cluster else f"{jobs} job(s)"
    print(f"gyro-sim sweep: {len(cases)} cases, {where}"
          + (f"; {len(store.done)} already in {store.csv_path}" if args.resume else ""), file=sys.stderr)
    with _resumable_on_a_full_disk(store):
        status = _run(sw, cases, settings, store, args, jobs, cluster)
        if status is not None:
            return status
        rows = store.rows()  # the report is made from the full CSV
        paths = write_sweep_outputs(rows, names, args.out, settings, make_plots=not args.no_plots)
    print(open(paths["report_md"]).read())
    return 0 if any(r.ok for r in rows) else 1


def add_sweep_arguments(p) -> None:
    """Add the ``gyro-sim sweep`` options to the parser ``p`` (building it does not import the analysis)."""
    p.add_argument("--param", action="append", default=[], metavar="NAME=SPEC",
                   help="swept parameter: name=lo:hi[:n][:log] or name=v1,v2,... (repeatable); names: EmulatorConfig "
                        "/ readout / error-model fields, device.<field>, excitation_ratio, aliases q, vdc, vac, "
                        "drive_fraction, mismatch, temperature, arw, bi, rrw, lpf, pickoff")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="fixed parameter for every case (repeatable)")
    p.add_argument("--sample", default="grid", choices=("grid", "random", "sobol"), help="sampling (default grid)")
    p.add_argument("--n", type=int, default=None, help="cases for random/sobol")
    p.add_argument("--seed", type=int, default=1, help="seed of the sample and of the emulator runs")
    p.add_argument("--jobs", type=int, default=None, help="parallel local worker processes (default 1; 0 = all "
                                                           "cores)")
    p.add_argument("--cluster", default=None, metavar="ADDRESS",
                   help="run the cases on a Dask scheduler (tcp://host:8786), or local:N for a LocalCluster of N "
                        "workers on 127.0.0.1 (needs pip install 'gyro_sim[cluster]')")
    p.add_argument("--batch-size", type=int, default=None, metavar="N",
                   help="cases per executor task (default: ~4 s of work, from a probe case)")
    p.add_argument("--resume", action="store_true",
                   help="continue the sweep in --out: run only the cases missing from OUT/results.csv (same options)")
    p.add_argument("--axes", type=int, default=3, choices=(1, 3), help="emulated axes per case (default 3)")
    p.add_argument("--rate-max-deg-s", type=float, default=500.0, help="largest table rate (deg/s, default 500)")
    p.add_argument("--levels", type=int, default=3, help="rate-table levels per sign (default 3)")
    p.add_argument("--dwell-s", type=float, default=0.25, help="time per table level (s, default 0.25)")
    p.add_argument("--noise-s", type=float, default=3.0, help="rest record for the Allan deviation (s, default 3)")
    p.add_argument("--out", default="sweep_out", help="output directory (default sweep_out/)")
    p.add_argument("--mcap", action="store_true", help="also write one MCAP per case into OUT/cases/ (with "
                                                       "--cluster, written by the workers: a shared file system)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")


def register(sub) -> None:
    """Add the ``sweep`` sub-command to the ``argparse`` sub-parsers ``sub``."""
    p = sub.add_parser("sweep", help="run the emulator over a parameter grid / random / Sobol sample; rank "
                                     "parameters; reconstruct Fig. 3")
    add_sweep_arguments(p)
    p.set_defaults(func=cmd_sweep)
