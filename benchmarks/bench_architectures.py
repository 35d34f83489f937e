r"""Four sense architectures on the Table-1 device at Q = 200 and Q = 10 000, from emulated runs (issue 18).

Rows: **open loop, mismatched** (today's biases, the modes split by ~8.5 Hz); **mode-matched open loop**
(the static electrostatic match of :mod:`gyro_sim.emulator.matched`, ``gyro-sim modes --match``: the
stiffer plane's bias raised until the split is < 1e-6 Hz); **mode-matched + quadrature-nulled** (the
same match and the run-time nulling loop, :mod:`gyro_sim.emulator.quadrature_nulling`, at Q = 200; at
Q = 10 000, where that loop does not settle on the matched skewed device, the static trim of
:func:`static_null`); **force-to-
rebalance** (today's mismatched biases, ``sense_mode='force_rebalance'``, ``ftr_bandwidth_hz`` 20).
Every row runs the PLL/AGC drive (``drive_mode='closed_loop'``): over +-40 K the drive resonance moves
far more than an open-loop drive's bandwidth ``f/2Q`` (0.17 Hz at Q = 10 000), which would measure the
drive's detuning, not the sense architecture.

Columns, each from its own emulated run analysed by the project's analysis code (1 axis, 400 Hz):

* **scale factor**: a level table (+-1, 2, 5 rad/s, dwell >= 15 sense time constants) noise-free,
  :func:`gyro_sim.analysis.scale_factor.fit_scale_factors` on the pre-error-model rate; reported in
  the pickoff's own units -- the sense displacement amplitude per rad/s (open-loop sense, m/(rad/s)) or
  the rebalance force per rad/s (FTR, N/(rad/s)) -- i.e. the fitted slope over the readout's scale
  factor (``GyroEmulator.scale_factor``, rad/s per m or per N);
* **bandwidth**: a logarithmic chirp of 0.5 rad/s, 16 s from 0.1 to 150 Hz (64 s from 0.05 to 20 Hz
  where the model's bandwidth is below 5 Hz: the matched Q = 10 000 device, whose 1.7 Hz the fast sweep
  reads 25 % high), with only a 1e-4 rad/s/sqrt(Hz) IEEE white noise (``noise='ieee_only'``),
  ``frequency_response[].bandwidth_hz`` of :func:`gyro_sim.analysis.report.analyze_data` (the
  cross-spectral -3 dB point);
* **ARW**: 120 s at rest with the physical noise (thermomechanical + pickoff), the IEEE 952 ``N`` of
  :func:`gyro_sim.analysis.allan.allan_analysis` on the published rate;
* **bias, 1 mrad phase error**: noise-free, a 0.01 deg cross-section skew (19.7 rad/s of quadrature)
  and ``demod_phase_error_rad = 1e-3``, the mean rate at rest (the matched rows keep the biases
  matched on the unskewed device: the static trim does not see the skew's cross-stiffness; nulled: after
  the loop has locked);
* **SF drift over +-40 K**: the scale-factor run with the device at ``T0 - 40`` and ``T0 + 40`` K
  (the environment's ``temperature_k``, the thermal lag off), the readout as calibrated at
  ``T0 = 300 K``: ``SF(T) / SF(T0) - 1``.

The measurement range is +-2000 deg/s except the matched rows at Q = 10 000: +-1000 deg/s (the
matched sense amplitude at 2000 deg/s would be 0.16 of the gap, beyond the 0.1 linearity limit; 1000
deg/s is 0.08). Usage::

    python benchmarks/bench_architectures.py [--q 200 10000] [--rows ...] [--json out.json] [--quick]

``--quick`` shortens every run (a smoke test, not the table). The table's figures, the commands and
the method are in docs/BENCHMARKS.md ("Four sense architectures").
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from gyro_sim.analysis.allan import allan_analysis  # noqa: E402
from gyro_sim.analysis.loading import RunData  # noqa: E402
from gyro_sim.analysis.report import analyze_data  # noqa: E402
from gyro_sim.analysis.scale_factor import fit_scale_factors  # noqa: E402
from gyro_sim.emulator import EmulatorConfig, GyroEmulator  # noqa: E402
from gyro_sim.emulator.matched import matched_config  # noqa: E402
from gyro_sim.physics.params import DeviceParams  # noqa: E402
from gyro_sim.runs import profiles  # noqa: E402

FS_HZ = 400.0
T0_K = 300.0
SKEW = DeviceParams(cross_section_skew_rad=math.radians(0.01))
ROWS = {"open": "open loop, mismatched", "matched": "mode-matched open loop",
        "nulled": "mode-matched + quadrature-nulled", "ftr": "force-to-rebalance"}
LEVELS_RAD_S = (1.0, 2.0, 5.0)


def row_config(row: str, q: float, **kw) -> EmulatorConfig:
    """The configuration of architecture ``row`` at quality factor ``q`` (module docstring)."""
    rng_deg = 1000.0 if row in ("matched", "nulled") and q > 1000 else 2000.0
    base = EmulatorConfig.make(n_axes=1, quality_factor=q, drive_mode="closed_loop", temperature_k=T0_K,
                               thermal_time_constant_s=0.0, measurement_range_rad_s=math.radians(rng_deg))
    if row in ("matched", "nulled"):
        base = matched_config(base.replace(noise="off"))[0].replace(noise=base.noise)  # the match is noise-free
    if row == "nulled":
        base = base.replace(quadrature_nulling="on")
    if row == "ftr":
        base = base.replace(sense_mode="force_rebalance")
    return base.replace(**kw)


#: above this Q the nulled row holds the electrodes at the static trim ``k_q = -k_vw`` (:func:`static_null`)
STATIC_NULL_ABOVE_Q = 1000.0


def static_null(emu) -> None:
    """The quadrature electrodes held at the exact trim ``k_q = -k_vw`` of the device's skew (the value the
    run-time loop converges to at Q = 200), the loop's updates off, the operating point rebuilt. The
    fallback at Q = 10 000, where the run-time loop does not settle on the matched, skewed device (it
    limit-cycles at its default gains; at 0.2 1/s it locks after 25 s and then drifts off in tracking)."""
    qn = emu._loops.qn[0]
    qn.k = qn.k_built = -float(emu._real.base_models[0].stiffness_coupling_n_m)
    qn.active = False
    emu._real._rebuild(emu._real.t_built, emu._real.a_built)


def make_emu(row: str, q: float, seed: int, **kw) -> GyroEmulator:
    """The emulator of ``row`` at ``q`` (the static trim applied where :func:`static_null` says)."""
    emu = GyroEmulator(row_config(row, q, **kw), seed=seed, _calibrate=False)
    if row == "nulled" and q > STATIC_NULL_ABOVE_Q:
        static_null(emu)
    return emu


def tau_sense_s(emu) -> float:
    """The sense envelope time constant ``2 Q_s / omega`` (s)."""
    return float(2 * emu.q_sense[0] / emu.w_drive_nominal[0])


def _settle(emu, temperature_k: float | None, extra_s: float = 0.0, lock_limit_s: float = 60.0) -> None:
    """Rest through the drive start-up, ten sense time constants and, with a loop, until it has locked."""
    n = int(math.ceil((emu.startup_s + 10 * tau_sense_s(emu) + 0.2 + extra_s) * FS_HZ))
    emu.run(np.zeros((n, 1)), temperature_k=temperature_k)
    loops = emu._loops
    t = n / FS_HZ
    active = loops is not None and loops.qn[0] is not None and loops.qn[0].active
    while active and loops.lock_time_s["quadrature_nulling"][0] is None and t < lock_limit_s:
        m = int(2 * FS_HZ)
        emu.run(np.zeros((m, 1)), temperature_k=temperature_k)
        t += m / FS_HZ
    if active:  # a few windows of tracking after the lock
        emu.run(np.zeros((int(4 * loops.n), 1)), temperature_k=temperature_k)


def scale_factor_run(row: str, q: float, temperature_k: float | None, quick: bool) -> dict:
    """The level table noise-free at ``temperature_k`` (None: T0): the fitted slope and the raw SF."""
    emu = make_emu(row, q, 1, noise="off")
    _settle(emu, temperature_k)
    tau = tau_sense_s(emu)
    dwell = max(0.5 if quick else 1.0, 15 * tau)
    prof = profiles.level_table(FS_HZ, LEVELS_RAD_S, dwell, n_axes=1, rest_s=dwell)
    out = emu.run(prof, temperature_k=temperature_k)
    settle = min(0.8 * dwell, 10 * tau + 0.1)
    res = fit_scale_factors(out.true_rate_rad_s, out.rate_i_rad_s, FS_HZ, axes=(0,), settle_s=settle)
    fit = res.fits[0]
    return {"slope": fit.scale_factor, "bias_rad_s": fit.bias_rad_s,
            "raw_per_rad_s": fit.scale_factor / float(emu.scale_factor[0]),
            "raw_unit": "N/(rad/s)" if row == "ftr" else "m/(rad/s)",
            "nonlinearity_pct_fs": fit.nonlinearity_pct_fs, "n_points": fit.n_points,
            "device_temperature_k": float(emu._real.thermal.device_k)}


def _rundata(t, y, ref) -> RunData:
    return RunData(path="<mem>", imu_topic="/imu", t_s=t, t0_ns=0, rate=y, fs_hz=FS_HZ, axes=[0],
                   reference=ref, reference_topic="/gyro_sim/true_rate", reference_per_sample=True)


def bandwidth_run(row: str, q: float, quick: bool) -> dict:
    """A chirp through the device; the analysis' -3 dB bandwidth (Hz)."""
    emu = make_emu(row, q, 3, noise="ieee_only", angle_random_walk_rad_s_rthz=1e-4)
    _settle(emu, None)
    narrow = float(emu.figures()["bandwidth_hz"][0]) < 5.0  # a matched high-Q device: a slower, lower sweep
    dur, f0, f1 = (64.0, 0.05, 20.0) if narrow else (16.0, 0.1, 150.0)
    prof = profiles.chirp(FS_HZ, dur / 2 if quick else dur, f0, f1, 0.5, n_axes=1)
    out = emu.run(prof)
    res = analyze_data(_rundata(out.t_s - out.t_s[0], out.rate_rad_s, out.true_rate_rad_s))
    (fr,) = res["frequency_response"]
    return {"bandwidth_hz": fr["bandwidth_hz"], "model_bandwidth_hz": float(emu.figures()["bandwidth_hz"][0]),
            "chirp": [dur, f0, f1]}


def arw_run(row: str, q: float, quick: bool) -> dict:
    """Rest with the physical noise; the Allan ARW (rad/s/sqrt(Hz)) and the published variance."""
    emu = make_emu(row, q, 5)
    _settle(emu, None)
    y = emu.run(np.zeros((int((20.0 if quick else 120.0) * FS_HZ), 1))).rate_rad_s
    _, terms = allan_analysis(y - y.mean(axis=0), FS_HZ, [0])
    arw = terms[0]["arw_rad_s_rthz"]
    return {"arw_rad_s_rthz": None if arw is None else arw["value"],
            "arw_ci": None if arw is None else [arw["ci_low"], arw["ci_high"]],
            "model_arw_rad_s_rthz": float(emu.rate_noise_density()["total"][0]),
            "sample_variance_rad2_s2": float(y.var()),
            "published_variance_rad2_s2": float(emu.figures()["published_variance_rad2_s2"][0])}


def bias_run(row: str, q: float, quick: bool, phase_error_rad: float = 1e-3) -> dict:
    """Noise-free with the skew and a phase error: the mean rate and quadrature at rest."""
    emu = make_emu(row, q, 1, noise="off", device=SKEW, demod_phase_error_rad=phase_error_rad)
    _settle(emu, None)
    out = emu.run(np.zeros((int(2 * FS_HZ), 1)))
    lt = None if emu._loops is None else emu._loops.lock_time_s["quadrature_nulling"][0]
    return {"bias_rad_s": float(out.rate_i_rad_s[:, 0].mean()), "quadrature_rad_s": float(out.quadrature_rad_s[-1, 0]),
            "nulling_lock_time_s": lt}


def bias_runs(row: str, q: float, quick: bool) -> dict:
    """The bias with the skew and 1 mrad of phase error, and with the skew alone (``skew_only``)."""
    out = bias_run(row, q, quick, 1e-3)
    out["skew_only"] = bias_run(row, q, quick, 0.0)
    return out


COLUMNS = ("sf", "bw", "arw", "bias")


def one_row(row: str, q: float, quick: bool, columns=COLUMNS, res: dict | None = None) -> dict:
    """The ``columns`` of one architecture at one Q (merged into ``res``, a previous result)."""
    t0 = time.perf_counter()
    res = dict(res or {}, row=ROWS[row], q=q)
    if "sf" in columns:
        sf = {}
        for name, T in (("T0", None), ("T0-40", T0_K - 40.0), ("T0+40", T0_K + 40.0)):
            sf[name] = scale_factor_run(row, q, T, quick)
        res["scale_factor"] = sf
        res["sf_drift"] = {k: sf[k]["slope"] / sf["T0"]["slope"] - 1.0 for k in ("T0-40", "T0+40")}
    if "bw" in columns:
        res["bandwidth"] = bandwidth_run(row, q, quick)
    if "arw" in columns:
        res["arw"] = arw_run(row, q, quick)
    if "bias" in columns:
        res["bias"] = bias_runs(row, q, quick)
    res["wall_s"] = res.get("wall_s", 0.0) + time.perf_counter() - t0
    return res


def _fmt_sf(r: dict) -> str:
    v = r["scale_factor"]["T0"]["raw_per_rad_s"]
    return f"{v * 1e15:.4g} fN/(rad/s)" if r["row"] == ROWS["ftr"] else f"{v * 1e9:.4g} nm/(rad/s)"


def markdown(results: list) -> str:
    """The table (one line per architecture and Q)."""
    lines = ["| architecture | Q | scale factor | bandwidth (Hz) | ARW (rad/s/√Hz) | bias, 1 mrad φ (rad/s) | "
             "bias, skew alone (rad/s) | SF drift −40 K / +40 K |", "|---|---|---|---|---|---|---|---|"]
    for r in results:
        bw = r["bandwidth"]["bandwidth_hz"]
        arw = r["arw"]["arw_rad_s_rthz"]
        d = r["sf_drift"]
        lines.append(f"| {r['row']} | {r['q']:g} | {_fmt_sf(r)} | {bw:.3g} | "
                     f"{'n/a' if arw is None else f'{arw:.2g}'} | {r['bias']['bias_rad_s']:.3g} | "
                     f"{r['bias'].get('skew_only', {}).get('bias_rad_s', float('nan')):.3g} | "
                     f"{100 * d['T0-40']:+.3g} % / {100 * d['T0+40']:+.3g} % |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--q", type=float, nargs="+", default=[200.0, 10000.0])
    ap.add_argument("--rows", nargs="+", default=list(ROWS), choices=list(ROWS))
    ap.add_argument("--json", type=Path, default=None, help="write every figure here")
    ap.add_argument("--quick", action="store_true", help="short runs (smoke test)")
    ap.add_argument("--columns", nargs="+", default=list(COLUMNS), choices=list(COLUMNS),
                    help="only these columns, merged into --json's previous results")
    args = ap.parse_args(argv)
    results = json.loads(args.json.read_text()) if args.json is not None and args.json.exists() else []
    for q in args.q:
        for row in args.rows:
            k = next((j for j, r in enumerate(results) if r["row"] == ROWS[row] and r["q"] == q), None)
            r = one_row(row, q, args.quick, args.columns, None if k is None else results[k])
            if k is None:
                results.append(r)
            else:
                results[k] = r
            print(f"# {r['row']}, Q = {q:g}: {r['wall_s']:.0f} s", flush=True)
            if args.json is not None:
                args.json.write_text(json.dumps(results, indent=1, default=float))
    order = {v: j for j, v in enumerate(ROWS.values())}
    print(markdown(sorted((r for r in results if "arw" in r and "bias" in r and "bandwidth" in r),
                          key=lambda r: (r["q"], order[r["row"]]))))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
