"""``gyro-sim sweep``: the emulator over a parameter sample (see :mod:`gyro_sim.analysis.sweep`).

Units at this edge: ``--rate-max-deg-s`` in deg/s, ``--dwell-s`` and
``--noise-s`` in s; ``--param`` / ``--set`` values in the units of the named
field (SI). Before the first case runs the command checks every option, the
parameter names, the first case's configuration, the sweep's size
(:func:`gyro_sim.analysis.sweep.check_size`) and that ``--out`` is a writable
directory. Exit codes: 0 when at least one case ran, 1 when every case was
refused, 2 user error (one line).
"""
from __future__ import annotations

import math
import os
import sys

from gyro_sim.validation import UserError

__all__ = ["register", "cmd_sweep", "add_sweep_arguments"]


def _check_settings(args) -> None:
    """Profile options: finite, positive (one line naming the option)."""
    for opt, value, lo in (("--dwell-s", args.dwell_s, 0.0), ("--noise-s", args.noise_s, 0.0),
                           ("--rate-max-deg-s", args.rate_max_deg_s, 0.0)):
        if not (math.isfinite(value) and value > lo):
            raise UserError(f"{opt} {value!r}: must be a finite number > 0")
    if args.levels < 1:
        raise UserError(f"--levels {args.levels}: must be >= 1")


def cmd_sweep(args) -> int:
    """Run ``gyro-sim sweep``: every option, the output directory and the size checked before the first case.

    Parameters
    ----------
    args : argparse.Namespace
        The options of :func:`add_sweep_arguments`.

    Returns
    -------
    int
        0 when at least one case ran, else 1.
    """
    from gyro_sim.analysis import sweep as sw
    from gyro_sim.analysis.sweep_report import write_sweep_outputs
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
    jobs = args.jobs if args.jobs > 0 else (os.cpu_count() or 1)
    settings = sw.SweepSettings(n_axes=args.axes, rate_max_rad_s=math.radians(args.rate_max_deg_s),
                                n_levels=args.levels, dwell_s=args.dwell_s, noise_s=args.noise_s, seed=args.seed,
                                base=base, mcap_dir=os.path.join(args.out, "cases") if args.mcap else None)
    n_cases = sw.case_count(specs, args.sample, args.n)
    if args.sample == "grid" or args.n is not None:
        sw.check_size(n_cases, settings, jobs)
    cases = sw.sample_cases(specs, args.sample, args.n, args.seed)
    # validate the first case here (one clear line instead of N worker errors)
    try:
        sw.config_for(cases[0], settings)
    except (TypeError, ValueError) as exc:
        raise UserError(f"case 0 ({cases[0]}): {exc}") from None
    check_output_dir(args.out, "--out")
    if settings.mcap_dir:
        check_output_dir(settings.mcap_dir, "--out")
    print(f"gyro-sim sweep: {len(cases)} cases, {jobs} job(s)", file=sys.stderr)
    rows = sw.run_sweep(cases, settings, jobs=jobs)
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
    p.add_argument("--jobs", type=int, default=1, help="parallel worker processes (default 1; 0 = all cores)")
    p.add_argument("--axes", type=int, default=3, choices=(1, 3), help="emulated axes per case (default 3)")
    p.add_argument("--rate-max-deg-s", type=float, default=500.0, help="largest table rate (deg/s, default 500)")
    p.add_argument("--levels", type=int, default=3, help="rate-table levels per sign (default 3)")
    p.add_argument("--dwell-s", type=float, default=0.25, help="time per table level (s, default 0.25)")
    p.add_argument("--noise-s", type=float, default=3.0, help="rest record for the Allan deviation (s, default 3)")
    p.add_argument("--out", default="sweep_out", help="output directory (default sweep_out/)")
    p.add_argument("--mcap", action="store_true", help="also write one MCAP per case into OUT/cases/")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")


def register(sub) -> None:
    """Add the ``sweep`` sub-command to the ``argparse`` sub-parsers ``sub``."""
    p = sub.add_parser("sweep", help="run the emulator over a parameter grid / random / Sobol sample; rank "
                                     "parameters; reconstruct Fig. 3")
    add_sweep_arguments(p)
    p.set_defaults(func=cmd_sweep)
