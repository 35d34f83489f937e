"""``gyro-sim analyze`` and ``gyro-sim sweep`` (see :mod:`gyro_sim.analysis`).

Units at this edge: rates in the report tables in deg/s, deg/h, deg/sqrt(h);
report.json in SI (keys carry units). Exit codes: 0 done (also for a
truncated/corrupted file analysed as far as readable: the report and stderr
say what was lost), 2 user error (one line, e.g. a missing topic with the
list of topics the file has, an unwritable ``--out``, a file that is not
MCAP, a run too large to analyse in memory).
"""
from __future__ import annotations

import math
import sys

from gyro_sim.validation import UserError


def cmd_analyze(args) -> int:
    """Check the run file and the output directory first, then analyse."""
    from gyro_sim.cli.app import check_input_file, check_output_dir

    check_input_file(args.run, "RUN", "an MCAP file")
    out_dir = args.out or (str(args.run).rsplit(".", 1)[0] + "_analysis")
    if args.settle_s is not None and not (math.isfinite(args.settle_s) and args.settle_s >= 0):
        raise UserError(f"--settle-s {args.settle_s!r}: must be a finite number of seconds >= 0")
    check_output_dir(out_dir, "--out")
    from gyro_sim.analysis.report import analyze
    res = analyze(args.run, imu_topic=args.imu_topic, reference_topic=args.cmd_topic, out_dir=out_dir,
                  settle_s=args.settle_s, make_plots=not args.no_plots)
    if not res["complete"]:
        print(f"gyro-sim analyze: warning: {res['read_report'].get('description')}", file=sys.stderr)
    if not args.quiet:
        print(open(res["outputs"]["report_md"]).read())
    print(f"report: {res['outputs']['report_md']}  {res['outputs']['report_json']}", file=sys.stderr)
    return 0


def cmd_sweep(args) -> int:
    from gyro_sim.analysis.sweep import run_sweep_cli

    return run_sweep_cli(args)


def register(sub) -> None:
    p = sub.add_parser("analyze", help="analyse an MCAP run: scale factor, nonlinearity, Allan noise, bandwidth")
    p.add_argument("run", help="MCAP file (gyro_sim or any rosbag2 MCAP with a sensor_msgs/Imu topic)")
    p.add_argument("--imu-topic", default=None, help="Imu topic (default /imu, else the only Imu topic)")
    p.add_argument("--cmd-topic", default=None,
                   help="reference rate topic, geometry_msgs/Vector3Stamped (default /gyro_sim/true_rate, else "
                        "/angular_rate_cmd if present; 'none' to disable)")
    p.add_argument("--out", default=None, help="output directory (default RUN_analysis/)")
    p.add_argument("--settle-s", type=float, default=None,
                   help="settling margin dropped at the start of each constant segment (s; default auto)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--quiet", action="store_true", help="do not print the report")
    p.set_defaults(func=cmd_analyze)

    p = sub.add_parser("sweep", help="run the emulator over a parameter grid / random / Sobol sample; rank "
                                     "parameters; reconstruct Fig. 3")
    add_sweep_arguments(p)
    p.set_defaults(func=cmd_sweep)


def add_sweep_arguments(p) -> None:
    """The ``gyro-sim sweep`` options (here, so that building the parser does not import the analysis)."""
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


__all__ = ["register", "cmd_analyze", "cmd_sweep", "add_sweep_arguments", "UserError"]
