"""Emulator throughput: simulated seconds per wall second, new default against the reference path.

Public API (``GyroEmulator.run``), default device and noise, 400 Hz output, 10 s batches,
best of 5, all measured in this one run:

* ``output`` (default): the exact output-rate integrator, one step per output period;
* ``carrier`` (the reference path): every internal sample, ~16 per drive cycle;
* the floor: ``scipy.signal.lfilter`` running a 4-state recurrence over as many samples as
  the output-rate integrator has periods x axes (what a C loop over the output periods costs).

Profiles: a held rate, and a sine that changes every period (amplitude 10 rad/s, 2 Hz).

Then the node's calls (issue 16), 3 axes, each against the same call at a held rate, measured in
this run with the held and the changing loops interleaved (best of ``--repeat`` loops of
``--calls`` calls each):

* the **one-period step**, ``run`` with shape (1, 3), what a tick on time costs, at a rate that
  changes every call (the streamed sines: 1 rad/s, 2 sqrt 2, 3 sqrt 2, 5 sqrt 2 Hz, never
  repeating a value);
* a **catch-up batch** of 8 periods, shape (8, 3), what a late tick costs, its rate changing every
  period.

Target: changing / held <= 1.5 for both. No environment override (``OPENBLAS_NUM_THREADS``
and the like): the CLI sets none and the node sets its own.

Usage: ``python benchmarks/bench_emulator.py [--seconds 10] [--repeat 5] [--calls 2000]``
"""
from __future__ import annotations

import argparse
import os
import time

import numpy as np
from _common import best_of  # benchmarks/ is the script directory
from scipy import signal

from gyro_sim.emulator import EmulatorConfig, GyroEmulator

#: the limit on a changing rate's cost over a held one's (issue 16)
RATIO_LIMIT = 1.5
#: streamed sines of the changing rows: amplitude (rad/s) and frequencies (Hz), incommensurate
#: with the output rate so that no value repeats
STREAM_AMPLITUDE = 1.0
STREAM_FREQS_HZ = tuple(f * np.sqrt(2.0) for f in (2.0, 3.0, 5.0))


def throughput_rows(args) -> None:
    """Batches of ``--seconds``: output-rate integrator, carrier path, lfilter floor."""
    n = int(round(args.seconds * args.rate_hz))
    t = np.arange(n) / args.rate_hz
    profiles = {"held": lambda a: np.full((n, a), 0.5),
                "sine": lambda a: 10.0 * np.sin(2 * np.pi * 2 * t)[:, None] * np.ones(a)}
    print(f"emulator benchmark: {args.seconds:g} s batches, output {args.rate_hz:g} Hz, default device and noise, "
          f"best of {args.repeat}, OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}")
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


def _streamed(k0: int, shape: tuple, rate_hz: float) -> np.ndarray:
    """The streamed sines for periods ``k0, k0 + 1, ...``, as ``shape`` (calls, periods, axes)."""
    k = k0 + np.arange(shape[0] * shape[1])
    t = (k / rate_hz)[:, None]
    w = STREAM_AMPLITUDE * np.sin(2.0 * np.pi * np.asarray(STREAM_FREQS_HZ)[None, :] * t)
    return w.reshape(shape)


def streaming_rows(args) -> list:
    """The node's calls at a held rate and at a rate that changes every period; ratios to held."""
    n_axes, rows = 3, []
    for label, periods in (("one-period step, shape (1, 3)", 1), ("catch-up batch, shape (8, 3)", 8)):
        calls = max(1, args.calls // periods)
        shape = (calls, periods, n_axes)
        emu = GyroEmulator(EmulatorConfig(n_axes=n_axes, output_rate_hz=args.rate_hz), seed=1)
        held = np.full(shape, 0.5)
        k0 = [0]

        def run_held():
            for w in held:
                emu.run(w)

        def run_changing():
            ws = _streamed(k0[0], shape, args.rate_hz)  # a fresh stretch of the stream every loop
            k0[0] += calls * periods
            t0 = time.perf_counter()
            for w in ws:
                emu.run(w)
            return time.perf_counter() - t0

        run_held()
        run_changing()  # warm both paths
        th = tc = float("inf")
        for _ in range(args.repeat):  # interleaved: both see the same machine load
            th = min(th, best_of(run_held, 1))
            tc = min(tc, run_changing())  # best of, without the stream's generation
        rows.append((label, th / calls, tc / calls))
    print(f"\nnode calls (issue 16): 3 axes, {args.rate_hz:g} Hz, default device and noise, best of {args.repeat} "
          f"loops of {args.calls} periods, held and changing interleaved")
    print(f"{'call':32s} {'held (us/call)':>15s} {'changing (us/call)':>19s} {'changing/held':>14s} "
          f"{'<= ' + format(RATIO_LIMIT, 'g') + 'x':>7s}")
    for label, th, tc in rows:
        print(f"{label:32s} {th * 1e6:15.1f} {tc * 1e6:19.1f} {tc / th:14.2f} "
              f"{'PASS' if tc / th <= RATIO_LIMIT else 'FAIL':>7s}")
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=10.0, help="simulated seconds per batch")
    ap.add_argument("--rate-hz", type=float, default=400.0)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--calls", type=int, default=2000, help="periods per timed loop of the node's calls")
    args = ap.parse_args(argv)
    throughput_rows(args)
    streaming_rows(args)
    t0 = time.perf_counter()
    GyroEmulator(EmulatorConfig(n_axes=3), seed=1)
    print(f"\nconstruction (3 axes, output fidelity: series from 32 exact period maps + calibration): "
          f"{time.perf_counter() - t0:.3f} s")


if __name__ == "__main__":
    main()
