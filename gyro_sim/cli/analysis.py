"""``gyro-sim analyze``: the analysis of one MCAP run (see :mod:`gyro_sim.analysis.report`).

RUN is a file, or the directory or a glob of the pieces of one split recording
(:func:`gyro_sim.mcap.pieces.run_pieces`: ordered by piece index, checked contiguous).
Units at this edge: rates in the report tables in deg/s, deg/h, deg/sqrt(h);
report.json in SI (keys carry units). Exit codes: 0 done (also for a
truncated/corrupted file analysed as far as readable: the report and stderr
say what was lost), 2 user error (one line, e.g. a missing topic with the
list of topics the file has, an unwritable ``--out``, a file that is not
MCAP, a run too large to analyse in memory).
"""
from __future__ import annotations

import math
import os
import sys

from gyro_sim.validation import UserError


def cmd_analyze(args) -> int:
    """Run ``gyro-sim analyze``: the run file and the output directory checked first, then the analysis.

    Parameters
    ----------
    args : argparse.Namespace
        The options of :func:`register` (``--settle-s`` in s).

    Returns
    -------
    int
        0 (also for a truncated file analysed as far as readable; stderr says so).
    """
    from gyro_sim.cli.app import check_input_file, check_output_dir

    run = str(args.run)
    if os.path.isdir(run) or (set("*?[") & set(run) and not os.path.isfile(run)):  # pieces of a split run
        from gyro_sim.mcap.pieces import run_pieces

        pieces = run_pieces(run)  # UserError: not the contiguous pieces of one run (one line)
        default_out = str(pieces[0].parent / (pieces[0].name.rsplit("_", 1)[0] + "_analysis"))
        if len(pieces) == 1:
            default_out = str(pieces[0]).rsplit(".", 1)[0] + "_analysis"
    else:
        check_input_file(run, "RUN", "an MCAP file")
        default_out = run.rsplit(".", 1)[0] + "_analysis"
    out_dir = args.out or default_out
    if args.settle_s is not None and not (math.isfinite(args.settle_s) and args.settle_s >= 0):
        raise UserError(f"--settle-s {args.settle_s!r}: must be a finite number of seconds >= 0")
    check_output_dir(out_dir, "--out")
    from gyro_sim.analysis.report import analyze
    res = analyze(args.run, imu_topic=args.imu_topic, reference_topic=args.cmd_topic, out_dir=out_dir,
                  settle_s=args.settle_s, make_plots=not args.no_plots)
    if not res["complete"]:
        print(f"gyro-sim analyze: warning: {res['read_report'].get('description')}", file=sys.stderr)
    if args.summary:
        from gyro_sim.analysis.report import render_summary

        print(render_summary({k: v for k, v in res.items() if not k.startswith("_")}, res["outputs"]))
    elif not args.quiet:
        print(open(res["outputs"]["report_md"]).read())
    print(f"report: {res['outputs']['report_md']}  {res['outputs']['report_json']}", file=sys.stderr)
    return 0


def register(sub) -> None:
    """Add the ``analyze`` sub-command to the ``argparse`` sub-parsers ``sub``."""
    p = sub.add_parser("analyze", help="analyse an MCAP run: scale factor, nonlinearity, Allan noise, bandwidth")
    p.add_argument("run", help="MCAP file (gyro_sim or any rosbag2 MCAP with a sensor_msgs/Imu topic), or a "
                   "directory or glob of a split recording's pieces <base>_<k>.mcap (one run, in index order)")
    p.add_argument("--imu-topic", default=None, help="Imu topic (default /imu, else the only Imu topic)")
    p.add_argument("--cmd-topic", default=None,
                   help="reference rate topic, geometry_msgs/Vector3Stamped (default /gyro_sim/true_rate, else "
                        "/angular_rate_cmd if present; 'none' to disable)")
    p.add_argument("--out", default=None, help="output directory (default RUN_analysis/)")
    p.add_argument("--settle-s", type=float, default=None,
                   help="settling margin dropped at the start of each constant segment (s; default auto)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--quiet", action="store_true", help="do not print the report")
    p.add_argument("--summary", action="store_true",
                   help="print only the scale-factor table, the angle random walk and where the plots are")
    p.set_defaults(func=cmd_analyze)


__all__ = ["register", "cmd_analyze"]
