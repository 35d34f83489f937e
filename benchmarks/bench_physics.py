"""Benchmark of the physics core against naive per-point loops measured in the same run.

1. **Pull-in curves** (paper Fig. 2): ``statics.trace_branch`` for both electrostatic models at
   Omega = 0, 100 Hz and 1000 Hz (rev/s), stable and unstable branch, ``--points`` samples each,
   pull-in search included (all caches cleared before every repetition). The naive reference
   solves, point by point, the two tip boundary conditions ``S x - V^2 f(x) = 0`` for
   ``(v_L, V^2)`` at the same far-end deflections with ``scipy.optimize.fsolve`` (warm-started
   from the previous point) and finds the pull-in by a bounded scalar maximisation whose every
   evaluation is such an ``fsolve``. Same tip stiffness ``S`` (one ``expm`` per case) and the
   same force functions: only the solution strategy differs.
2. **Sensitivity map** (paper Fig. 3): ``sensitivity.sensitivity_map`` on a 200 x 200 grid
   (rate 0..36 000 deg/s x normalised excitation frequency 0.98..1.02) against a loop that
   builds ``Z = K - w^2 M + i w (C + G)`` and calls ``np.linalg.solve`` (2x2 complex) per point.

Both print the agreement of the two results, so a fast but wrong path shows up.

    python benchmarks/bench_physics.py [--points 300] [--repeat 5]
"""
from __future__ import annotations

import argparse
import math
import time

import numpy as np
from scipy.optimize import fsolve, minimize_scalar

from gyro_sim.physics import statics
from gyro_sim.physics.dynamics import SENSE, OperatingPoint, build_model
from gyro_sim.physics.electrostatics import generalized_force_per_v2
from gyro_sim.physics.params import DeviceParams
from gyro_sim.physics.sensitivity import sensitivity_map

MODELS = ("lumped", "distributed")
SPINS_RAD_S = (0.0, 2 * math.pi * 100, 2 * math.pi * 1000)


def _clear_caches():
    statics._tip_stiffness_cached.cache_clear()
    statics._pull_in_cached.cache_clear()
    statics._equilibrium_cached.cache_clear()


def _best(fn, repeat):
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


# ------------------------------------------------------------------ pull-in
def vectorised_curves(p, n_points):
    _clear_caches()
    return [statics.trace_branch(p, model, "sense", w, n_points=n_points) for model in MODELS for w in SPINS_RAD_S]


def _naive_point(p, S, model, delta, guess):
    """fsolve on the two tip BCs for (v_L / g, V^2 / V0^2) at far-end deflection delta."""
    g, e = p.gap_m, p.eccentricity_m
    v0sq = p.parallel_plate_pull_in_v() ** 2
    fscale = np.array([S[0, 0] * g, S[0, 0] * g * e])  # N and N m at full travel

    def res(z):
        vl = z[0] * g
        th = (delta - vl) / (2 * e)
        x = np.array([vl, th])
        f = generalized_force_per_v2(p, vl, th, model)
        return (S @ x - z[1] * v0sq * f) / fscale

    z, info, ier, msg = fsolve(res, guess, full_output=True, xtol=1e-10)
    return z, ier == 1


def naive_curves(p, n_points, deltas_by_case):
    _clear_caches()
    out, failures = [], 0
    v0sq = p.parallel_plate_pull_in_v() ** 2
    for (model, w), deltas in zip([(m, w) for m in MODELS for w in SPINS_RAD_S], deltas_by_case, strict=False):
        S = statics.tip_stiffness(p, "sense", w)
        statics._tip_stiffness_cached.cache_clear()  # count one expm per case, like the vectorised path
        S = np.array(S)
        g = p.gap_m
        guess = np.array([0.0, 0.0])
        v2 = np.empty(len(deltas))
        vl = np.empty(len(deltas))
        for k, d in enumerate(deltas):
            if k == 0:
                guess = np.array([d / (1 + 1e-9), 0.0])
            z, ok = _naive_point(p, S, model, d, guess)
            failures += not ok
            vl[k], v2[k] = z[0] * g, z[1] * v0sq
            guess = z
        # pull-in: maximise V^2(delta) with an fsolve per evaluation (grid bracket, then bounded search)
        k = int(np.argmax(v2))
        lo, hi = deltas[max(k - 1, 0)], deltas[min(k + 1, len(deltas) - 1)]
        zk = np.array([vl[k] / g, v2[k] / v0sq])
        r = minimize_scalar(lambda d: -_naive_point(p, S, model, d, zk)[0][1], bounds=(lo, hi), method="bounded",
                            options={"xatol": 1e-13 * g})
        v_pi = math.sqrt(-r.fun * v0sq)
        out.append((np.sqrt(np.maximum(v2, 0)), vl, v_pi))
    return out, failures


# -------------------------------------------------------------- sensitivity
def naive_map(model, rate, fr):
    ws = model.natural_frequencies_rad_s(0.0)[SENSE]
    F = np.array([1.0, 0.0], dtype=complex)
    M, C = model.M, model.C
    out = np.empty((len(rate), len(fr)))
    for i, W in enumerate(rate):
        K, G = model.K(W), model.G(W)
        for j, f in enumerate(fr):
            w = f * ws
            x = np.linalg.solve(K - w * w * M + 1j * w * (C + G), F)
            out[i, j] = abs(x[1] / x[0])
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--points", type=int, default=300, help="samples per pull-in curve (default 300, as the CLI)")
    ap.add_argument("--repeat", type=int, default=5, help="repetitions of the fast paths (best time is shown)")
    args = ap.parse_args(argv)
    p = DeviceParams()

    t_vec, curves = _best(lambda: vectorised_curves(p, args.points), args.repeat)
    deltas = [c.far_end_m for c in curves]
    t_naive, (naive, failures) = _best(lambda: naive_curves(p, args.points, deltas), 1)
    dv = max(np.max(np.abs(n[0] - c.v_dc_v)) / c.pull_in_v for n, c in zip(naive, curves, strict=False))
    dvl = max(np.max(np.abs(n[1] - c.beam_end_m)) / p.gap_m for n, c in zip(naive, curves, strict=False))
    dpi = max(abs(n[2] / c.pull_in_v - 1) for n, c in zip(naive, curves, strict=False))
    n_cases = len(curves)
    print(f"pull-in curves: {len(MODELS)} models x {len(SPINS_RAD_S)} spins (0, 100, 1000 Hz), "
          f"{args.points} points each, stable + unstable branch, pull-in search included")
    print(f"  vectorised trace_branch      {t_vec * 1e3:9.2f} ms  "
          f"({t_vec / n_cases * 1e3:.2f} ms per curve, best of {args.repeat})")
    print(f"  naive per-point fsolve loop  {t_naive * 1e3:9.2f} ms  ({failures} points where fsolve returned ier != 1)")
    print(f"  ratio naive / vectorised     {t_naive / t_vec:9.1f} x")
    print(f"  agreement: max |dV| / V_pi = {dv:.1e}, max |dv_L| / g = {dvl:.1e}, pull-in rel {dpi:.1e}")
    for c in curves:
        print(
            f"    {c.model:11s} Omega = {c.omega_rad_s / (2 * math.pi):6.0f} Hz: V_pi = {c.pull_in_v:.5f} V, "
            f"far end at pull-in {c.pull_in_far_end_m * 1e6:.5f} um"
        )

    model = build_model(p, OperatingPoint(q_drive=200.0, q_sense=200.0))
    rate = np.radians(np.linspace(0.0, 36000.0, 200))
    fr = np.linspace(0.98, 1.02, 200)
    t_map, smap = _best(lambda: sensitivity_map(model, rate, fr), max(args.repeat, 20))
    t_loop, ref = _best(lambda: naive_map(model, rate, fr), 1)
    nz = ref > 0
    err = np.max(np.abs(smap.ratio[nz] / ref[nz] - 1))
    print("sensitivity map 200 x 200 (0..36000 deg/s x 0.98..1.02 f/f_sense, Q = 200):")
    print(f"  vectorised sensitivity_map   {t_map * 1e3:9.3f} ms  (best of {max(args.repeat, 20)})")
    print(f"  naive 2x2 np.linalg.solve    {t_loop * 1e3:9.2f} ms  (40 000 complex solves)")
    print(f"  ratio naive / vectorised     {t_loop / t_map:9.1f} x")
    print(f"  agreement: max relative difference {err:.1e}; peak ratio {smap.ratio.max():.5f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
