"""Benchmark of `gyro-sim analyze` on a one-hour 400 Hz triaxial recording.

Data: the emulator runs ~5x faster than real time at best, so an hour of it
would take minutes; the recording is generated instead with the IEEE-952
error model (:mod:`gyro_sim.emulator.errors`: ARW, bias instability, rate random walk,
turn-on bias, scale-factor error; B = 20 deg/h and K = 100 deg/h/sqrt(h) so
that all three terms show within the 50-minute rest) on top of a rate profile (a 10-minute
rate table of +-10/50/100/200 deg/s per axis, 5 s per level, then rest), and
``/gyro_sim/true_rate`` carries the profile: 1.44 M Imu + 1.44 M
Vector3Stamped messages. ``--source emulator`` instead runs the emulator for
``--emulator-s`` seconds and tiles nothing: the file is then that long.

Printed: generation and write time, the analysis time (without and with
plots), and messages per second of (1) gyro_sim.mcap's array reader
(Imu + reference, as analyze reads them), (2) the raw ``mcap`` reader
(``make_reader().iter_messages()``, records only, no CDR decoding), and (3)
``mcap_ros2``'s decoder (``iter_decoded_messages``) on the same file, in the
same run.

    .venv/bin/python benchmarks/bench_analysis.py [--minutes 60] [--keep FILE] [--decoded-limit N]
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from gyro_sim import mcap as rec  # noqa: E402
from gyro_sim.analysis.report import analyze  # noqa: E402
from gyro_sim.emulator.errors import ErrorModelConfig, ImuErrorModel  # noqa: E402
from gyro_sim.runs import synth  # noqa: E402


def make_profile(fs, minutes):
    table = synth.step_table(fs, np.radians([10, 50, 100, 200]), 5.0, rest_s=10.0)
    n = int(minutes * 60 * fs)
    prof = np.zeros((n, 3))
    m = min(n, len(table))
    prof[:m] = table[:m]
    return prof


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=60.0)
    ap.add_argument("--rate-hz", type=float, default=400.0)
    ap.add_argument("--source", choices=("model", "emulator"), default="model")
    ap.add_argument("--emulator-s", type=float, default=60.0)
    ap.add_argument("--keep", default=None, help="keep the recording at this path")
    ap.add_argument("--decoded-limit", type=int, default=200000,
                    help="stop the mcap_ros2 decoded pass after N messages (default 200000, ~15 s; 0: whole "
                         "file, ~200 s)")
    args = ap.parse_args()
    fs = args.rate_hz
    path = args.keep or os.path.join(tempfile.mkdtemp(), "bench_1h.mcap")

    t0 = time.perf_counter()
    if args.source == "model":
        prof = make_profile(fs, args.minutes)
        cfg = ErrorModelConfig(angle_random_walk_rad_s_rthz=math.radians(0.3) / 60,  # 0.3 deg/sqrt(h)
                               bias_instability_rad_s=math.radians(20.0) / 3600,    # 20 deg/h
                               rate_random_walk_rad_s_rts=math.radians(100.0) / 3600 / 60,  # 100 deg/h/sqrt(h)
                               turn_on_bias_sigma_rad_s=math.radians(20.0) / 3600, scale_factor_sigma_ppm=300.0)
        y = ImuErrorModel(cfg, n_axes=3, seed=1).apply(prof, fs)
        t = np.arange(len(prof)) / fs
        src = f"IEEE-952 error model on a rate profile ({args.minutes:g} min)"
    else:
        prof = make_profile(fs, args.emulator_s / 60)
        out, fig, emu = synth.emulate(prof, seed=1)
        t, y = out.t_s - out.t_s[0], out.rate_rad_s
        src = f"emulator, {args.emulator_s:g} s"
    t_gen = time.perf_counter() - t0
    t0 = time.perf_counter()
    synth.write_run_mcap(path, t, y, prof, flush_period_s=None)
    t_write = time.perf_counter() - t0
    n_msgs = 2 * len(t)
    size = os.path.getsize(path)
    print(f"recording: {src}; {len(t)} samples x 3 axes at {fs:g} Hz, {n_msgs} messages, {size / 1e6:.1f} MB "
          f"(generate {t_gen:.1f} s, write {t_write:.1f} s) -> {path}")

    # (1) gyro_sim array reader, as analyze uses it
    t0 = time.perf_counter()
    a = rec.read_imu_arrays(path)
    b = rec.read_vector3_arrays(path, rec.TOPIC_TRUE_RATE)
    t_arr = time.perf_counter() - t0
    n_arr = len(a["t_ns"]) + len(b["t_ns"])
    # (2) raw mcap reader
    from mcap.reader import make_reader

    t0 = time.perf_counter()
    n_raw = 0
    with open(path, "rb") as fh:
        for _ in make_reader(fh).iter_messages():
            n_raw += 1
    t_raw = time.perf_counter() - t0
    # (3) mcap_ros2 decoded
    from mcap_ros2.decoder import DecoderFactory

    t0 = time.perf_counter()
    n_dec = 0
    with open(path, "rb") as fh:
        for _ in make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            n_dec += 1
            if args.decoded_limit and n_dec >= args.decoded_limit:
                break
    t_dec = time.perf_counter() - t0

    t0 = time.perf_counter()
    res = analyze(path, make_plots=False)
    t_an = time.perf_counter() - t0
    t0 = time.perf_counter()
    analyze(path, out_dir=os.path.join(os.path.dirname(path), "bench_report"), make_plots=True)
    t_an_plots = time.perf_counter() - t0

    print(f"analyze (no plots):            {t_an:7.2f} s  = {n_msgs / t_an / 1e6:6.2f} M messages/s end to end")
    print(f"analyze (report + plots):      {t_an_plots:7.2f} s")
    print(f"gyro_sim.mcap arrays:     {t_arr:7.2f} s  = {n_arr / t_arr / 1e6:6.2f} M messages/s decoded "
          f"({n_arr} messages)")
    print(f"mcap iter_messages (raw):      {t_raw:7.2f} s  = {n_raw / t_raw / 1e6:6.2f} M messages/s, no decoding "
          f"({n_raw} messages)")
    print(f"mcap_ros2 iter_decoded:        {t_dec:7.2f} s  = {n_dec / t_dec / 1e6:6.3f} M messages/s decoded "
          f"({n_dec} messages)")
    for ax, v in res["noise"]["axes"].items():
        def g(k, s):
            return "-" if not v[k] else f"{v[k]['value'] * s:.3g}"
        print(f"  axis {ax}: ARW {g('arw_rad_s_rthz', math.degrees(1) * 60)} deg/sqrt(h) (0.3), "
              f"B {g('bias_instability_rad_s', math.degrees(1) * 3600)} deg/h (20), "
              f"K {g('rrw_rad_s_rts', math.degrees(1) * 3600 * 60)} deg/h/sqrt(h) (100); "
              f"SF {res['scale_factor'][ax]['scale_factor']:.6f}")
    if not args.keep:
        os.remove(path)


if __name__ == "__main__":
    main()
