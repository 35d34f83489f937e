"""Emulator throughput: simulated seconds per wall second, new default against the reference path.

Public API (``GyroEmulator.run``), default device and noise, 400 Hz output, 10 s batches,
best of 5, all measured in this one run:

* ``output`` (default): the exact output-rate integrator, one step per output period;
* ``carrier`` (the reference path): every internal sample, ~16 per drive cycle;
* the floor: ``scipy.signal.lfilter`` running a 4-state recurrence over as many samples as
  the output-rate integrator has periods x axes (what a C loop over the output periods costs).

Profiles: a held rate, and a sine that changes every period (amplitude 10 rad/s, 2 Hz).

Usage: ``python benchmarks/bench_emulator.py [--seconds 10] [--repeat 5]``
"""
from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as the node and the CLI run it (small matrices)

import numpy as np  # noqa: E402
from _common import best_of  # noqa: E402  (benchmarks/ is the script directory)
from scipy import signal  # noqa: E402

from gyro_sim.emulator import EmulatorConfig, GyroEmulator  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=10.0, help="simulated seconds per batch")
    ap.add_argument("--rate-hz", type=float, default=400.0)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    n = int(round(args.seconds * args.rate_hz))
    t = np.arange(n) / args.rate_hz
    profiles = {"held": lambda a: np.full((n, a), 0.5),
                "sine": lambda a: 10.0 * np.sin(2 * np.pi * 2 * t)[:, None] * np.ones(a)}
    print(f"emulator benchmark: {args.seconds:g} s batches, output {args.rate_hz:g} Hz, default device and noise, "
          f"best of {args.repeat}")
    print(f"{'case':22s} {'output (s)':>11s} {'x real time':>12s} {'carrier (s)':>12s} {'x real time':>12s} "
          f"{'speed-up':>9s} {'lfilter floor (s)':>18s} {'output/floor':>13s}")
    for n_axes in (1, 3):
        for prof, make in profiles.items():
            w = make(n_axes)
            walls = {}
            for fid in ("output", "carrier"):
                emu = GyroEmulator(EmulatorConfig(n_axes=n_axes, output_rate_hz=args.rate_hz, fidelity=fid), seed=1)
                emu.run(w[: min(n, 400)])  # warm (series, caches)
                walls[fid] = best_of(lambda: emu.run(w), args.repeat if fid == "output" else 2)
            b, a = signal.butter(4, 0.1)
            x = np.random.default_rng(0).standard_normal(n * n_axes)
            floor = best_of(lambda: signal.lfilter(b, a, x), args.repeat)
            wo, wc = walls["output"], walls["carrier"]
            name = f"{n_axes} axis {prof}"
            print(f"{name:22s} {wo:11.4f} {args.seconds / wo:12.0f} {wc:12.3f} {args.seconds / wc:12.0f} "
                  f"{wc / wo:9.1f} {floor:18.5f} {wo / floor:13.1f}")
    t0 = time.perf_counter()
    GyroEmulator(EmulatorConfig(n_axes=3), seed=1)
    print(f"construction (3 axes, output fidelity: series from 32 exact period maps + calibration): "
          f"{time.perf_counter() - t0:.3f} s")


if __name__ == "__main__":
    main()
