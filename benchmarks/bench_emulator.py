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

Then the **real device** (issue 17, part B): 3 axes, held 0.5 rad/s, default noise, 10 s batches
over ``--ramp-s`` of simulated time (default 3600 s), the ideal device against **all effects** at
once, measured in this run (the two runs alternate, best of ``--ramp-repeat``): skew 0.01 deg,
phase error 1 mrad, feedthrough 1 fF, physical damping at 1 Pa, a -40 to 85 degC ambient ramp over
the run (thermal time constant 60 s; the operating point is rebuilt every 0.025 K, ~5000 times),
1 g along z and a 0.5 m/s^2 tone at the drive frequency along y. Target: all effects / ideal <= 1.5.

Then **one core busy** (issue 19, part 7): the 3-axis throughput rows (held, sine) again while a
competing process spins on a core for the whole measurement (:class:`_common.Spinner`; on a 2-core
machine it holds one, as a simulator beside the node does), each against the same row idle, the
idle and busy runs alternating in this run (best of ``--repeat`` each); the ratio is busy / idle
real-time factor (1.0: the busy core costs nothing). ``--only-busy`` runs just these rows.

Then **force-to-rebalance sense** (issue 18, item 4): 3 axes, default noise, ``sense_mode='force_rebalance'``
against the open-loop device, measured in this run with the two interleaved (best of ``--repeat``): 10 s
batches at a held 0.5 rad/s and at the 10 rad/s, 2 Hz sine, and the one-period step at the streamed rates.
Target: FTR / open loop <= 2 for each. ``--only-ftr`` runs just these rows.

Then the **run-time loops** (issue 18): 3 axes, held 0.5 rad/s, default noise, 0.01 deg skew, one
``--seconds`` batch after a ``--settle-s`` (2 s) start-up, each architecture (quadrature nulled; PLL drive; auto
mode-matched; matched and nulled) against the open-loop device in the same run. Target <= 2. The last column
is against the PLL-drive device (the tuning loop needs the PLL: it tunes this device's stiffer drive plane).
With ``--settle-s 60`` the loops have settled (the tuning's slow tracking has moved its last steps): the
steady state a long run sees, where a 2 s start-up measures the settling too. Then the same
architectures' one-period calls at the streamed rate (the node's tick), in microseconds per call against the
open-loop device's, interleaved in the same run.

Usage: ``python benchmarks/bench_emulator.py [--seconds 10] [--repeat 5] [--calls 2000] [--only-busy] [--only-ftr]``
"""
from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np
from _common import Spinner, best_of  # benchmarks/ is the script directory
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


#: the real device's errors of the "all effects" row
ALL_EFFECTS = dict(demod_phase_error_rad=1e-3, feedthrough_capacitance_f=1e-15, damping_model="physical",
                   package_pressure_pa=1.0, vibration_m_s2=0.5, thermal_time_constant_s=60.0)


def all_effects_rows(args) -> tuple:
    """The ideal device and every real-device error over a -40..85 degC ramp, 10 s batches, same run."""
    import math

    from gyro_sim.physics.params import DeviceParams

    n = int(round(args.ramp_s * args.rate_hz))
    blk = int(round(args.seconds * args.rate_hz))
    w = np.full((blk, 3), 0.5)
    acc = np.array([0.0, 0.0, 9.81])
    t_lo, t_hi = 233.15, 358.15
    dev = DeviceParams(cross_section_skew_rad=math.radians(0.01))

    def make(effects):
        kw = dict(device=dev, temperature_k=t_lo, **ALL_EFFECTS) if effects else {}
        emu = GyroEmulator(EmulatorConfig.make(n_axes=3, output_rate_hz=args.rate_hz, **kw), seed=1)
        if effects:
            emu.run(w[:400], temperature_k=t_lo, acceleration_m_s2=acc)  # warm: tables at the start
        else:
            emu.run(w[:400])
        return emu

    def run(emu, effects):
        t0 = time.perf_counter()
        for k0 in range(0, n, blk):
            if effects:
                emu.run(w, temperature_k=t_lo + (t_hi - t_lo) * (k0 + np.arange(blk)) / n, acceleration_m_s2=acc)
            else:
                emu.run(w)
        return time.perf_counter() - t0

    best = {False: math.inf, True: math.inf}
    rebuilds = 0
    for _ in range(args.ramp_repeat):
        for effects in (False, True):
            emu = make(effects)
            best[effects] = min(best[effects], run(emu, effects))
            if effects:
                rebuilds = emu._real.rebuilds
    ti, ta = best[False], best[True]
    print(f"\nreal device (issue 17): 3 axes, held 0.5 rad/s, default noise, {args.seconds:g} s batches over "
          f"{args.ramp_s:g} s, best of {args.ramp_repeat}")
    print(f"{'device':44s} {'wall (s)':>9s} {'x real time':>12s}")
    print(f"{'ideal':44s} {ti:9.2f} {args.ramp_s / ti:12.0f}")
    label = f"all effects, -40..85 degC ramp ({rebuilds} rebuilds)"
    print(f"{label:44s} {ta:9.2f} {args.ramp_s / ta:12.0f}")
    verdict = "PASS" if ta / ti <= RATIO_LIMIT else "FAIL"
    print(f"all effects / ideal: {ta / ti:.2f} (target <= {RATIO_LIMIT:g}: {verdict})")
    return ti, ta


def busy_rows(args) -> list:
    """3-axis held and sine batches idle and with one core busy, alternating; ratios busy / idle."""
    n = int(round(args.seconds * args.rate_hz))
    t = np.arange(n) / args.rate_hz
    profiles = {"held": np.full((n, 3), 0.5), "sine": 10.0 * np.sin(2 * np.pi * 2 * t)[:, None] * np.ones(3)}
    rows = []
    for prof, w in profiles.items():
        emu = GyroEmulator(EmulatorConfig(n_axes=3, output_rate_hz=args.rate_hz), seed=1)
        emu.run(w[: min(n, 400)])  # warm (series, caches)
        idle = busy = float("inf")
        shares = []
        for _ in range(args.repeat):
            idle = min(idle, best_of(lambda: emu.run(w), 1))
            with Spinner() as sp:
                busy = min(busy, best_of(lambda: emu.run(w), 1))
            shares.append(sp.cpu_share)
        rows.append((f"3 axis {prof}", args.seconds / idle, args.seconds / busy, float(np.mean(shares))))
    print(f"\none core busy (issue 19): a process spinning on a core during each busy run, {args.seconds:g} s "
          f"batches, idle and busy alternating, best of {args.repeat}, {os.cpu_count()} CPUs")
    print(f"{'case':22s} {'idle x real time':>17s} {'busy x real time':>17s} {'busy / idle':>12s} "
          f"{'spinner CPU':>12s}")
    for name, ri, rb, share in rows:
        print(f"{name:22s} {ri:17.0f} {rb:17.0f} {rb / ri:12.2f} {100 * share:11.0f}%")
    return rows


#: the limit on an architecture's cost over the open-loop device's (issue 18)
ARCH_RATIO_LIMIT = 2.0


def ftr_rows(args) -> list:
    """Open-loop vs force-to-rebalance sense, 3 axes, default noise: batches (held, sine), one-period calls."""
    n = int(round(args.seconds * args.rate_hz))
    t = np.arange(n) / args.rate_hz
    batches = {"10 s batch, held 0.5 rad/s": np.full((n, 3), 0.5),
               "10 s batch, sine 10 rad/s 2 Hz": 10.0 * np.sin(2 * np.pi * 2 * t)[:, None] * np.ones(3)}
    calls = _streamed(0, (args.calls, 1, 3), args.rate_hz)
    emus = {m: GyroEmulator(EmulatorConfig.make(n_axes=3, output_rate_hz=args.rate_hz, sense_mode=m), seed=1)
            for m in ("open_loop", "force_rebalance")}
    rows = []
    for label, w in list(batches.items()) + [("one-period step (1, 3), streamed", None)]:
        best = {}
        for emu in emus.values():  # warm
            emu.run(w[:400] if w is not None else calls[0])
        for _ in range(args.repeat):  # interleaved: both see the same machine load
            for m, emu in emus.items():
                fn = (lambda emu=emu, w=w: emu.run(w)) if w is not None else \
                    (lambda emu=emu: [emu.run(c) for c in calls])
                best[m] = min(best.get(m, float("inf")), best_of(fn, 1))
        per = 1.0 if w is not None else 1e6 / args.calls
        rows.append((label, best["open_loop"] * per, best["force_rebalance"] * per))
    print(f"\nforce-to-rebalance sense (issue 18): 3 axes, {args.rate_hz:g} Hz, default noise, best of {args.repeat}, "
          "open loop and FTR interleaved")
    print(f"{'case':36s} {'open loop':>12s} {'FTR':>12s} {'FTR/open':>9s}")
    for label, to, tf in rows:
        unit = "us" if "one-period" in label else "s"
        verdict = "PASS" if tf / to <= ARCH_RATIO_LIMIT else "FAIL"
        print(f"{label:36s} {to:10.4g} {unit:2s}{tf:10.4g} {unit:2s}{tf / to:9.2f}  (target <= "
              f"{ARCH_RATIO_LIMIT:g}: {verdict})")
    return rows


def _ftr_combos(seconds: float):
    """The FTR combinations' rows: ``(label, config fields, temperature (n,) or None, acceleration or None)``."""
    import math

    from gyro_sim.physics.params import DeviceParams

    n = int(round(seconds * 400.0))
    skew = DeviceParams(cross_section_skew_rad=math.radians(0.01))
    env = dict(device=skew, demod_phase_error_rad=1e-3, feedthrough_capacitance_f=1e-15, damping_model="physical",
               package_pressure_pa=1.0, vibration_m_s2=0.5, vibration_axis="y", thermal_time_constant_s=0.0)
    ramp = 300.0 + 0.5 * np.arange(n) / n  # +0.5 K over the batch: a rebuild every ~0.025 K
    return (("PLL drive", dict(drive_mode="closed_loop"), None),
            ("quadrature nulled (0.01 deg skew)", dict(device=skew, quadrature_nulling="on"), None),
            ("all effects + ramp + 1 g + tone", env, ramp),
            ("PLL + all effects + ramp + 1 g + tone", dict(env, drive_mode="closed_loop"), ramp))


def ftr_combo_rows(args) -> list:
    """Each combination FTR now runs with, 3 axes, default noise, held 0.5 rad/s, one ``--seconds`` batch (the
    environment rows: 1 s, a +0.5 K ramp, 1 g along z) after a 1.5 s start-up, FTR against the same
    combination with the open-loop sense (interleaved, best of ``--repeat``) and against the plain open-loop
    device of this run."""
    rows = []
    base = GyroEmulator(EmulatorConfig.make(n_axes=3, output_rate_hz=args.rate_hz), seed=1)
    n = int(round(args.seconds * args.rate_hz))
    w = np.full((n, 3), 0.5)
    base.run(w[:600])
    t_base = best_of(lambda: base.run(w), args.repeat)
    for label, kw, temp in _ftr_combos(1.0):
        m = n if temp is None else int(round(args.rate_hz))
        acc = None if temp is None else np.array([0.0, 0.0, 9.81])
        emus = {sm: GyroEmulator(EmulatorConfig.make(n_axes=3, output_rate_hz=args.rate_hz, sense_mode=sm, **kw),
                                 seed=1) for sm in ("open_loop", "force_rebalance")}
        best = {}
        for emu in emus.values():
            emu.run(w[:600], temperature_k=None if temp is None else 300.0, acceleration_m_s2=acc)
        for _ in range(args.repeat):
            for sm, emu in emus.items():
                best[sm] = min(best.get(sm, math.inf), best_of(lambda emu=emu: emu.run(
                    w[:m], temperature_k=temp, acceleration_m_s2=acc), 1))
        rows.append((label, m / args.rate_hz, best["open_loop"], best["force_rebalance"], t_base * m / n,
                     emus["force_rebalance"]._real.rebuilds))
    print(f"\nFTR combinations (issue 18): 3 axes, {args.rate_hz:g} Hz, default noise, held 0.5 rad/s, best of "
          f"{args.repeat}, open-loop and FTR sense interleaved; 'plain' = the open-loop device's held batch")
    print(f"{'combination':40s} {'sim (s)':>7s} {'open sense':>11s} {'FTR':>9s} {'FTR/open':>9s} {'FTR/plain':>10s} "
          f"{'rebuilds':>9s}")
    for label, sim, to, tf, tb, nb in rows:
        verdict = "PASS" if tf / to <= ARCH_RATIO_LIMIT else "FAIL"
        print(f"{label:40s} {sim:7.1f} {to:9.3f} s {tf:7.3f} s {tf / to:9.2f} {tf / tb:10.2f} {nb:9d}  "
              f"(FTR/open target <= {ARCH_RATIO_LIMIT:g}: {verdict})")
    return rows


#: the run-time loops' rows (issue 18): each architecture's fields; the ratio is to the first row
LOOP_ROWS = (("open loop, mismatched (0.01 deg skew)", {}),
             ("quadrature nulled", dict(quadrature_nulling="on")),
             ("PLL drive (closed_loop)", dict(drive_mode="closed_loop")),
             ("auto mode-matched (PLL)", dict(drive_mode="closed_loop", mode_matching="auto")),
             ("auto mode-matched + nulled (PLL)", dict(drive_mode="closed_loop", mode_matching="auto",
                                                       quadrature_nulling="on")))


def loop_rows(args) -> dict:
    """Mode matching and quadrature nulling against the open-loop device: 3 axes, held 0.5 rad/s, default
    noise, 0.01 deg skew, ``--repeat`` consecutive batches of ``--seconds`` after a ``--settle-s`` start-up (the loops
    locked), the rows interleaved in this run: the best batch (one without a move of the loops' commands: the
    architecture's own cost) and the mean over all of them (what a long run costs: the moves' rebuilt operating
    points, their new series and the speculative batches they cut; the moves counted, the pilot's toggles not)."""
    import math

    from gyro_sim.physics.params import DeviceParams

    dev = DeviceParams(cross_section_skew_rad=math.radians(0.01))
    n = int(round(args.seconds * args.rate_hz))
    w = np.full((n, 3), 0.5)
    emus = {}
    for label, kw in LOOP_ROWS:
        emu = GyroEmulator(EmulatorConfig.make(n_axes=3, output_rate_hz=args.rate_hz, device=dev, **kw), seed=1)
        emu.run(np.full((int(args.settle_s * args.rate_hz), 3), 0.5))
        emus[label] = emu
    best, total, moves = {}, {}, {}
    for label, emu in emus.items():
        moves[label] = -(emu._loops.moves if emu._loops is not None else 0)
    for _ in range(args.repeat):  # interleaved: every row sees the same machine load
        for label, emu in emus.items():
            t0 = time.perf_counter()
            emu.run(w)
            t = time.perf_counter() - t0
            best[label] = min(best.get(label, float("inf")), t)
            total[label] = total.get(label, 0.0) + t
    for label, emu in emus.items():
        moves[label] += emu._loops.moves if emu._loops is not None else 0
    base, pll = best[LOOP_ROWS[0][0]], best[LOOP_ROWS[2][0]]
    mean_base = total[LOOP_ROWS[0][0]] / args.repeat
    print(f"\nrun-time loops (issue 18): 3 axes, held 0.5 rad/s, default noise, {args.repeat} consecutive "
          f"{args.seconds:g} s batches after {args.settle_s:g} s, the rows interleaved: the best batch, and the mean "
          f"over all with the loops' moves in them")
    print(f"{'architecture':40s} {'best (s)':>9s} {'/ open loop':>12s} {'/ PLL drive':>12s} {'mean (s)':>9s} "
          f"{'/ open loop':>12s} {'moves':>6s}")
    for label, t in best.items():
        m = total[label] / args.repeat
        v1 = "PASS" if t / base <= ARCH_RATIO_LIMIT else "FAIL"
        v2 = "PASS" if m / mean_base <= ARCH_RATIO_LIMIT else "FAIL"
        print(f"{label:40s} {t:9.4f} {t / base:7.2f} {v1} {t / pll:12.2f} {m:9.4f} {m / mean_base:7.2f} {v2} "
              f"{moves[label]:6d}")
    return {label: (best[label], total[label] / args.repeat, moves[label]) for label in best}


#: one-period calls (2 s at 400 Hz) after the batch start-up and before the timed loops of :func:`loop_call_rows`:
#: a node makes one-period calls from its start, which rent and buy their points' bivariate series (80 ms each) the
#: batch start-up did not need (its held-rate series); timed right after the batches, those purchases (~0.5 s for
#: the pilot's points of 3 axes) were a switch from batches to ticks that no node makes
TICK_WARMUP_CALLS = 800


def loop_call_rows(args) -> dict:
    """The node's tick with each run-time loop: one-period calls at the streamed rate (3 axes, default noise, 0.01 deg
    skew, after a start-up of ``--settle-s``, at least 6 s, then :data:`TICK_WARMUP_CALLS` one-period calls), each
    architecture against the open-loop device, the rows interleaved, ``--repeat`` loops of ``--calls`` // 4 calls:
    the best loop, and the mean over all loops with the share of time in calls longer than a period (a rebuilt
    point's rented exact maps, a series bought). The microseconds per call at the output rate are the CPU share a
    node's emulation needs (0.25 ms per call at 400 Hz: 10 % of a core)."""
    from gyro_sim.physics.params import DeviceParams

    dev = DeviceParams(cross_section_skew_rad=math.radians(0.01))
    calls = max(50, args.calls // 4)
    emus = {}
    for label, kw in LOOP_ROWS:
        emu = GyroEmulator(EmulatorConfig.make(n_axes=3, output_rate_hz=args.rate_hz, device=dev, **kw), seed=1)
        emu.run(np.full((int(max(6.0, args.settle_s) * args.rate_hz), 3), 0.5))
        for w in _streamed(-TICK_WARMUP_CALLS, (TICK_WARMUP_CALLS, 1, 3), args.rate_hz):
            emu.run(w)  # one-period calls before the timed ones, as a node has made them all along
        emus[label] = emu
    k0 = [0]
    best, total, slow = {}, {}, {}
    for _ in range(args.repeat):
        ws = _streamed(k0[0], (calls, 1, 3), args.rate_hz)  # a fresh stretch of the stream every loop
        k0[0] += calls
        for label, emu in emus.items():
            t0 = time.perf_counter()
            for w in ws:
                t1 = time.perf_counter()
                emu.run(w)
                dt = time.perf_counter() - t1
                if dt > 1.0 / args.rate_hz:  # longer than a period: the node falls behind (rentals, a series bought)
                    slow[label] = slow.get(label, 0.0) + dt
            t = time.perf_counter() - t0
            best[label] = min(best.get(label, float("inf")), t / calls)
            total[label] = total.get(label, 0.0) + t
    base, n_all = best[LOOP_ROWS[0][0]], args.repeat * calls
    mean_base = total[LOOP_ROWS[0][0]] / n_all
    print(f"\nrun-time loops, the node's tick (issue 18): one-period calls at the streamed rate, 3 axes, "
          f"{args.rate_hz:g} Hz, {args.repeat} loops of {calls} calls interleaved: the best loop, and the mean over "
          f"all of them with the share of the time in calls longer than a period (the loops' rebuilds: exact maps "
          f"rented, series bought)")
    print(f"{'architecture':40s} {'us/call':>9s} {'core share':>11s} {'/ open loop':>12s} {'mean us':>9s} "
          f"{'/ open loop':>12s} {'in long calls':>14s}")
    for label, t in best.items():
        m = total[label] / n_all
        print(f"{label:40s} {t * 1e6:9.0f} {100 * t * args.rate_hz:10.1f}% {t / base:12.2f} {m * 1e6:9.0f} "
              f"{m / mean_base:12.2f} {100 * slow.get(label, 0.0) / total[label]:13.0f}%")
    return best


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=10.0, help="simulated seconds per batch")
    ap.add_argument("--rate-hz", type=float, default=400.0)
    ap.add_argument("--settle-s", type=float, default=2.0, help="run-time loops: simulated start-up before the batches")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--calls", type=int, default=2000, help="periods per timed loop of the node's calls")
    ap.add_argument("--ramp-s", type=float, default=3600.0, help="simulated seconds of the all-effects rows")
    ap.add_argument("--ramp-repeat", type=int, default=2, help="best of this many all-effects runs")
    ap.add_argument("--only-real-device", action="store_true", help="only the ideal / all-effects rows")
    ap.add_argument("--only-busy", action="store_true", help="only the one-core-busy rows")
    ap.add_argument("--only-ftr", action="store_true", help="only the open-loop / force-to-rebalance rows")
    ap.add_argument("--only-loops", action="store_true", help="only the run-time loops' rows (issue 18)")
    ap.add_argument("--only-streaming", action="store_true",
                    help="only the throughput rows and the node's calls at a changing rate (issue 16)")
    args = ap.parse_args(argv)
    if args.only_streaming:
        throughput_rows(args)
        streaming_rows(args)
        return
    if args.only_loops:
        loop_rows(args)
        loop_call_rows(args)
        return
    if args.only_ftr:
        ftr_rows(args)
        ftr_combo_rows(args)
        return
    if args.only_real_device:
        all_effects_rows(args)
        return
    if args.only_busy:
        busy_rows(args)
        return
    throughput_rows(args)
    streaming_rows(args)
    all_effects_rows(args)
    busy_rows(args)
    ftr_rows(args)
    ftr_combo_rows(args)
    loop_rows(args)
    loop_call_rows(args)
    t0 = time.perf_counter()
    GyroEmulator(EmulatorConfig(n_axes=3), seed=1)
    print(f"\nconstruction (3 axes, output fidelity: series from 32 exact period maps + calibration): "
          f"{time.perf_counter() - t0:.3f} s")


if __name__ == "__main__":
    main()
