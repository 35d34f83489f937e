"""``gyro-sim sweep``: the emulator over a parameter sample, figures of merit, ranking, Fig. 3.

Parameters
----------
Any :class:`gyro_sim.emulator.EmulatorConfig` field that ``replace`` accepts
(its own, the readout's and the error model's field names), plus
``device.<field>`` for :class:`gyro_sim.physics.params.DeviceParams` fields, and the
short aliases of :data:`ALIASES` (``q``, ``vdc``, ``vac``, ``drive_fraction``,
``mismatch``, ``temperature``, ``arw``, ``bi``, ``rrw``, ``lpf``).
``excitation_ratio`` (drive frequency / sense natural frequency, the paper's
normalised excitation frequency) needs an explicit drive-frequency hook in
the emulator (``EmulatorConfig.drive_frequency_hz``); without it the sweep
says so. Specs: ``name=lo:hi`` (range, for random/Sobol), ``name=lo:hi:n``
(grid of n), a ``:log`` suffix for log spacing, or ``name=v1,v2,...``.

Sampling: ``grid`` (full factorial of the listed values / n-point ranges),
``random`` (uniform, log-uniform with ``:log``) or ``sobol`` (scrambled
Sobol points of :mod:`scipy.stats.qmc`, scaled the same way), seeded.

One case
--------
Profile (held per output period): ``rest_s`` at zero (start-up transient),
a rate table ``+-levels`` (``dwell_s`` each; default +-1/3, 2/3, 1 of
``rate_max``), then ``noise_s`` at rest. The run is analysed in memory by
:func:`gyro_sim.analysis.report.analyze_data` (scale factor, nonlinearity,
steps and the step-derived bandwidth, Allan noise), and the emulator's
internals give the sense/drive amplitude ratio at each table rate,
``|rate_i + i quad| / scale_factor_rad_s_per_m / drive_amplitude`` over the
settled part of the level, compared with
:func:`gyro_sim.physics.sensitivity.sense_drive_ratio` of the case's own model at its
drive frequency (the paper's Fig. 3 points). Metrics of a case are means over
axes. A case that the emulator refuses (e.g. beyond the linearity limit)
is recorded with its error and left out of the ranking.

Limits
------
At most :data:`MAX_CASES` cases, counted before they are sampled; each case
is emulated and analysed in memory, so ``(samples per case) x
_CASE_BYTES_PER_SAMPLE x jobs`` must fit in
:data:`gyro_sim.validation.MEMORY_FRACTION` of the available memory. ``--out`` is
checked (a writable directory) before the first case runs.

Ranking
-------
For each metric, least squares of ``ln(metric)`` on ``ln(param)`` for all
parameters jointly (plain ``param`` when it takes values <= 0): the
coefficient is the normalised sensitivity (elasticity) ``d ln m / d ln p``;
the variance share is ``b_p^2 var(x_p) / var(ln m)`` (first-order,
Sobol-like for independent samples), with the fit's R^2.
"""
from __future__ import annotations

import csv
import dataclasses
import itertools
import json
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gyro_sim.cli.analysis import add_sweep_arguments  # noqa: F401 - re-exported (the options live there)
from gyro_sim.validation import ResourceLimitError, UserError, check_memory

__all__ = ["ALIASES", "ParamSpec", "parse_param", "sample_cases", "SweepSettings", "run_case", "rank_parameters",
           "run_sweep", "add_sweep_arguments", "run_sweep_cli", "METRICS", "FIG3_TOLERANCE", "config_for",
           "drive_frequency_hook"]

ALIASES = {
    "q": "quality_factor", "Q": "quality_factor", "vdc": "v_dc_v", "v_dc": "v_dc_v", "vac": "v_ac_v", "v_ac": "v_ac_v",
    "drive_fraction": "drive_amplitude_fraction", "mismatch": "axis_mismatch_fraction",
    "temperature": "temperature_k", "T": "temperature_k", "arw": "angle_random_walk_rad_s_rthz",
    "bi": "bias_instability_rad_s", "rrw": "rate_random_walk_rad_s_rts", "lpf": "lpf_cutoff_hz",
    "pickoff": "pickoff_noise_f_rthz",
}
#: metrics ranked, with labels (units)
METRICS = {
    "scale_factor": "scale factor (output / input)",
    "sensitivity_per_rad_s": "sense/drive ratio per rad/s",
    "nonlinearity_pct_fs": "nonlinearity (% FS)",
    "bandwidth_hz": "bandwidth, measured (Hz)",
    "arw_rad_s_rthz": "ARW (rad/s/sqrt(Hz))",
    "bias_instability_rad_s": "bias instability (rad/s)",
}
#: most cases of one sweep (each case is ~5 s of emulated time, ~0.2 s to a few s of wall time)
MAX_CASES = 100_000
#: peak memory per output sample of a case (bytes): emulator outputs, the in-memory analysis and its copies
_CASE_BYTES_PER_SAMPLE = 1000
#: relative tolerance of emulated vs frequency-domain Fig. 3 ratios without noise (the emulator's exact
#: integrator agrees to ~1e-9 once settled); with noise a point may also deviate by 4 sigma of its average
FIG3_TOLERANCE = 1e-3


def drive_frequency_hook() -> str | None:
    """Name of the emulator's explicit drive-frequency field, if it has one."""
    from gyro_sim.emulator import EmulatorConfig

    for name in ("drive_frequency_hz", "excitation_frequency_hz"):
        if name in EmulatorConfig.__dataclass_fields__:
            return name
    return None


@dataclass(frozen=True)
class ParamSpec:
    name: str
    values: tuple | None = None  # explicit values
    lo: float | None = None
    hi: float | None = None
    n: int | None = None
    log: bool = False

    def grid(self) -> list:
        if self.values is not None:
            return list(self.values)
        if self.n is None:
            raise UserError(f"--param {self.name}: a grid needs n points (name=lo:hi:n) or a value list")
        if self.log:
            return list(np.geomspace(self.lo, self.hi, self.n))
        return list(np.linspace(self.lo, self.hi, self.n))

    def scale(self, u: np.ndarray) -> np.ndarray:
        """Map unit samples to the parameter (values: pick by index)."""
        if self.values is not None:
            idx = np.minimum((u * len(self.values)).astype(int), len(self.values) - 1)
            return np.asarray(self.values, dtype=float)[idx]
        if self.log:
            return np.exp(np.log(self.lo) + u * (np.log(self.hi) - np.log(self.lo)))
        return self.lo + u * (self.hi - self.lo)


def parse_param(text: str) -> ParamSpec:
    """``name=lo:hi[:n][:log]`` or ``name=v1,v2,...`` (see module doc)."""
    if "=" not in text:
        raise UserError(f"--param {text!r}: expected name=lo:hi[:n][:log] or name=v1,v2,...")
    name, spec = text.split("=", 1)
    name = ALIASES.get(name.strip(), name.strip())
    _check_name(name)
    try:
        if ":" in spec:
            parts = spec.split(":")
            log = parts[-1].strip().lower() == "log"
            if log:
                parts = parts[:-1]
            lo, hi = float(parts[0]), float(parts[1])
            n = int(parts[2]) if len(parts) > 2 else None
            if log and (lo <= 0 or hi <= 0):
                raise UserError(f"--param {text!r}: log spacing needs lo, hi > 0")
            if n is not None and n < 1:
                raise UserError(f"--param {text!r}: n must be >= 1")
            return ParamSpec(name, lo=lo, hi=hi, n=n, log=log)
        vals = tuple(float(v) for v in spec.split(",") if v.strip())
        if not vals:
            raise UserError(f"--param {text!r}: no values")
        return ParamSpec(name, values=vals)
    except ValueError as exc:
        raise UserError(f"--param {text!r}: {exc}") from None


def _check_name(name: str) -> None:
    from gyro_sim.emulator import EmulatorConfig, ReadoutConfig
    from gyro_sim.emulator.errors import ErrorModelConfig
    from gyro_sim.physics.params import DeviceParams

    if name == "excitation_ratio":
        return
    if name.startswith("device."):
        if name[7:] not in DeviceParams.__dataclass_fields__:
            raise UserError(f"--param {name}: DeviceParams has no field {name[7:]!r}")
        return
    known = set(EmulatorConfig.__dataclass_fields__) | set(ReadoutConfig.__dataclass_fields__) | \
        set(ErrorModelConfig.__dataclass_fields__)
    known -= {"device", "readout", "errors", "n_axes"}
    if name not in known:
        raise UserError(f"--param {name}: unknown parameter; use an EmulatorConfig/readout/error-model field, "
                        f"device.<field>, excitation_ratio or an alias ({', '.join(sorted(ALIASES))})")


def sample_cases(specs: list, method: str = "grid", n: int | None = None, seed: int = 0) -> list[dict]:
    """Parameter dicts of the cases."""
    if not specs:
        return [{}]
    if method == "grid":
        grids = [s.grid() for s in specs]
        return [dict(zip([s.name for s in specs], (float(v) for v in combo))) for combo in itertools.product(*grids)]
    if n is None or n < 1:
        raise UserError(f"--sample {method} needs --n >= 1")
    for s in specs:
        if s.values is None and (s.lo is None or s.hi is None):
            raise UserError(f"--param {s.name}: needs a range lo:hi")
    d = len(specs)
    if method == "sobol":
        from scipy.stats import qmc

        u = qmc.Sobol(d, scramble=True, seed=seed).random(n)
    elif method == "random":
        u = np.random.default_rng(seed).random((n, d))
    else:
        raise UserError(f"--sample {method!r}: expected grid, random or sobol")
    cols = [s.scale(u[:, k]) for k, s in enumerate(specs)]
    return [{s.name: float(cols[k][i]) for k, s in enumerate(specs)} for i in range(n)]


@dataclass(frozen=True)
class SweepSettings:
    """Profile and emulator settings shared by all cases."""

    n_axes: int = 3
    rate_max_rad_s: float = math.radians(500.0)
    n_levels: int = 3
    dwell_s: float = 0.25
    rest_s: float = 0.2
    noise_s: float = 3.0
    seed: int = 1
    base: dict = dataclasses.field(default_factory=dict)  # fixed changes applied to every case
    mcap_dir: str | None = None

    def profile_steps(self) -> int:
        """Output samples of one case's profile (without building it)."""
        fs = float(self.base.get("output_rate_hz", 400.0))
        n_d = int(round(self.dwell_s * fs))
        return int(round(self.rest_s * fs)) + 2 * self.n_levels * n_d + int(round(self.noise_s * fs))

    def profile(self) -> np.ndarray:
        fs = float(self.base.get("output_rate_hz", 400.0))
        levels = self.rate_max_rad_s * np.arange(1, self.n_levels + 1) / self.n_levels
        n_rest = int(round(self.rest_s * fs))
        n_d = int(round(self.dwell_s * fs))
        rows = [np.zeros((n_rest, self.n_axes))]
        for lv in levels:
            for sgn in (1, -1):
                rows.append(np.full((n_d, self.n_axes), sgn * lv))
        rows.append(np.zeros((int(round(self.noise_s * fs)), self.n_axes)))
        return np.concatenate(rows)


def config_for(params: dict, settings: SweepSettings):
    """EmulatorConfig of a case (``device.*`` and ``excitation_ratio`` resolved)."""
    from gyro_sim.emulator import EmulatorConfig

    changes = dict(settings.base)
    changes.update(params)
    dev = {k[7:]: v for k, v in changes.items() if k.startswith("device.")}
    changes = {k: v for k, v in changes.items() if not k.startswith("device.")}
    ratio = changes.pop("excitation_ratio", None)
    for k in ("lpf_order", "bias_instability_poles_per_decade", "mid_rate_factor", "fir_taps_per_interval"):
        if k in changes:
            changes[k] = int(round(changes[k]))
    cfg = EmulatorConfig(n_axes=settings.n_axes)
    if dev:
        cfg = cfg.replace(device=cfg.device.replace(**dev))
    cfg = cfg.replace(**changes)
    if ratio is not None:
        hook = drive_frequency_hook()
        if hook is None:
            raise UserError("excitation_ratio needs an explicit drive frequency in the emulator "
                            "(EmulatorConfig.drive_frequency_hz), which this core does not have; the emulator "
                            "drives at its drive resonance")
        from gyro_sim.physics.dynamics import SENSE, OperatingPoint, build_model

        op = OperatingPoint(v_dc_drive_v=cfg.v_dc_v, v_dc_sense_v=cfg.v_dc_v, v_ac_v=0.0, q_drive=cfg.quality_factor,
                            q_sense=cfg.quality_factor, model=cfg.model)
        fs_hz = build_model(cfg.device, op).natural_frequencies_hz(0.0)[SENSE]
        cfg = cfg.replace(**{hook: float(ratio) * float(fs_hz)})
    return cfg


def _mean_or_none(vals):
    v = [x for x in vals if x is not None]
    return float(np.mean(v)) if v else None


def _fig3_points(out, fig, emu, cfg, settings: SweepSettings, fs: float):
    from gyro_sim.physics.dynamics import SENSE, OperatingPoint, build_model
    from gyro_sim.physics.sensitivity import sense_drive_ratio

    n_rest = int(round(settings.rest_s * fs))
    n_d = int(round(settings.dwell_s * fs))
    settle = n_d // 2
    levels = settings.rate_max_rad_s * np.arange(1, settings.n_levels + 1) / settings.n_levels
    sf_e = np.asarray(fig["scale_factor_rad_s_per_m"], float)
    f_drive = np.asarray(fig["drive_frequency_hz"], float)
    v_ac = float(np.mean(np.atleast_1d(fig["v_ac_v"])))
    devices = getattr(emu, "devices", None) or [cfg.device] * cfg.n_axes
    pts = []
    models = []
    for i in range(cfg.n_axes):
        op = OperatingPoint(v_dc_drive_v=cfg.v_dc_v, v_dc_sense_v=cfg.v_dc_v, v_ac_v=v_ac, q_drive=cfg.quality_factor,
                            q_sense=cfg.quality_factor, model=cfg.model)
        models.append(build_model(devices[i], op))
    arw = float(np.sqrt(np.mean(np.asarray(fig["arw_physical_rad_s_rthz"], float) ** 2)
                        + cfg.errors.angle_random_walk_rad_s_rthz ** 2))
    t_avg = (n_d - settle) / fs
    k = n_rest
    for lv in levels:
        for sgn in (1, -1):
            sl = slice(k + settle, k + n_d)
            k += n_d
            if sgn < 0:
                continue  # |ratio| is even in the rate; the positive level suffices
            for i in range(cfg.n_axes):
                ri = out.rate_i_rad_s[sl, i].mean()
                qi = out.quadrature_rad_s[sl, i].mean()
                p = math.hypot(ri, qi) / sf_e[i]
                q = float(out.drive_amplitude_m[sl, i].mean())
                m = models[i]
                ws = m.natural_frequencies_rad_s(0.0)[SENSE]
                wd = 2 * math.pi * f_drive[i]
                pred = float(sense_drive_ratio(m, wd, sgn * lv))
                pts.append({"axis": "xyz"[i], "rate_rad_s": float(lv), "rate_deg_s": math.degrees(lv),
                            "freq_ratio": float(wd / ws), "ratio_emulated": p / q, "ratio_predicted": pred,
                            "ratio_matched_formula": float(2 * lv * m.gamma * cfg.quality_factor / ws),
                            "q": cfg.quality_factor,
                            # 1-sigma relative error of the point from the white rate noise over the average
                            "noise_rel_sigma": float(arw / math.sqrt(t_avg) / lv),
                            "within_tolerance": bool(abs(p / q / pred - 1) <= max(FIG3_TOLERANCE,
                                                                                  4 * arw / math.sqrt(t_avg) / lv))})
    return pts


def run_case(index: int, params: dict, settings: SweepSettings) -> dict:
    """Run and analyse one case (in a worker process); returns a JSON-ready row."""
    from gyro_sim.analysis.loading import RunData
    from gyro_sim.analysis.report import analyze_data
    from gyro_sim.emulator import GyroEmulator

    row = {"case": index, **params, "ok": False, "error": None}
    t0 = time.perf_counter()
    try:
        cfg = config_for(params, settings)
        emu = GyroEmulator(cfg, seed=settings.seed + index)
        fig = emu.figures()
        prof = settings.profile()
        out = emu.run(prof)
    except UserError:
        raise
    except Exception as exc:  # noqa: BLE001 - a refused case is a result, not a crash
        row["error"] = f"{type(exc).__name__}: {exc}"
        row["wall_s"] = time.perf_counter() - t0
        return row
    fs = cfg.output_rate_hz
    na = cfg.n_axes
    pad = lambda a: np.concatenate([a, np.zeros((a.shape[0], 3 - a.shape[1]))], axis=1) if a.shape[1] < 3 else a  # noqa
    data = RunData(path=f"<case {index}>", imu_topic="/imu", t_s=out.t_s - out.t_s[0], t0_ns=0,
                   rate=pad(out.rate_rad_s), fs_hz=fs, axes=list(range(na)), reference_topic="/gyro_sim/true_rate",
                   reference=pad(out.true_rate_rad_s), reference_per_sample=True)
    res = analyze_data(data)
    sf = [v for v in (res.get("scale_factor") or {}).values() if v]
    fr = [f for f in res.get("frequency_response", []) if f.get("bandwidth_hz")]
    noise = (res.get("noise") or {}).get("axes", {})

    def mean_term(key):
        v = [a[key]["value"] for a in noise.values() if a.get(key)]
        return float(np.mean(v)) if v else None

    pts = _fig3_points(out, fig, emu, cfg, settings, fs)
    sens = [p["ratio_emulated"] / p["rate_rad_s"] for p in pts]
    cfg_err = cfg.errors
    arw_exp = float(np.sqrt(np.mean(np.asarray(fig["arw_physical_rad_s_rthz"], float) ** 2)
                            + cfg_err.angle_random_walk_rad_s_rthz ** 2))
    row.update({
        "ok": True,
        "scale_factor": float(np.mean([f["scale_factor"] for f in sf])) if sf else None,
        "nonlinearity_pct_fs": float(np.mean([f["nonlinearity_pct_fs"] for f in sf])) if sf else None,
        "sensitivity_per_rad_s": float(np.mean(sens)),
        "sense_amplitude_m_per_rad_s": float(np.mean(1.0 / np.asarray(fig["scale_factor_rad_s_per_m"], float))),
        "bandwidth_hz": float(np.mean([f["bandwidth_hz"] for f in fr])) if fr else None,
        "bandwidth_model_hz": float(np.nanmean(fig["bandwidth_hz"])),
        "arw_rad_s_rthz": mean_term("arw_rad_s_rthz"),
        "arw_expected_rad_s_rthz": arw_exp,
        "bias_instability_rad_s": mean_term("bias_instability_rad_s"),
        "rise_time_s": _mean_or_none([e["metrics"]["rise_time_s"]["value"] for e in res.get("step_response", [])]),
        "drive_frequency_hz": float(np.mean(fig["drive_frequency_hz"])),
        "sense_frequency_hz": float(np.mean(fig["sense_frequency_hz"])),
        "freq_ratio": float(np.mean(np.asarray(fig["drive_frequency_hz"]) / np.asarray(fig["sense_frequency_hz"]))),
        "v_ac_v": float(np.mean(np.atleast_1d(fig["v_ac_v"]))),
        "fig3_max_rel_dev": float(max(abs(p["ratio_emulated"] / p["ratio_predicted"] - 1) for p in pts)),
        "fig3_all_within_tolerance": bool(all(p["within_tolerance"] for p in pts)),
        "fig3_points": pts,
    })
    if settings.mcap_dir:
        from gyro_sim.runs.synth import emulator_mcap

        Path(settings.mcap_dir).mkdir(parents=True, exist_ok=True)
        path = os.path.join(settings.mcap_dir, f"case_{index:04d}.mcap")
        emulator_mcap(path, out, fig, cfg, settings.seed + index)
        row["mcap"] = path
    row["wall_s"] = time.perf_counter() - t0
    return row


def rank_parameters(rows: list, params: list, metrics=tuple(METRICS)) -> dict:
    """Elasticities and variance shares per metric (see module doc)."""
    out = {}
    for m in metrics:
        ok = [r for r in rows if r.get("ok") and r.get(m) is not None and np.isfinite(r[m]) and r[m] > 0]
        entry = {"n_cases": len(ok), "r2": None, "params": []}
        out[m] = entry
        varying = [p for p in params if len({r[p] for r in ok}) > 1]
        if len(ok) < len(varying) + 2 or not varying:
            continue
        y = np.log([r[m] for r in ok])
        cols, logs = [], {}
        for p in varying:
            x = np.array([r[p] for r in ok], float)
            logs[p] = bool(np.all(x > 0))
            cols.append(np.log(x) if logs[p] else x)
        X = np.column_stack([np.ones(len(ok))] + cols)
        coef, *_ = np.linalg.lstsq(X, y, rcond=None)
        resid = y - X @ coef
        vy = float(np.var(y))
        entry["r2"] = float(1 - np.var(resid) / vy) if vy > 0 else None
        rk = []
        for k, p in enumerate(varying):
            b = float(coef[k + 1])
            xv = float(np.var(cols[k]))
            el = b if logs[p] else b * float(np.mean([r[p] for r in ok]))
            share = (b * b * xv / vy) if vy > 0 else 0.0
            rk.append({"param": p, "elasticity": el, "log_regressor": logs[p], "variance_share": share})
        tot = sum(r["variance_share"] for r in rk) or 1.0
        for r in rk:
            r["variance_share_normalised"] = r["variance_share"] / tot
        entry["params"] = sorted(rk, key=lambda r: -r["variance_share"])
    return out


def _progress(k, n, t0, row, stream):
    el = time.perf_counter() - t0
    eta = el / k * (n - k)
    msg = "ok" if row.get("ok") else f"FAILED ({row.get('error')})"
    print(f"[{k}/{n}] case {row['case']} {msg}; {el:.1f} s elapsed, ~{eta:.0f} s left", file=stream, flush=True)


def run_sweep(cases: list, settings: SweepSettings, jobs: int = 1, progress="stderr") -> list:
    """Run all cases (in parallel with ``jobs`` > 1); rows in case order. ``progress``: a stream, or None."""
    if progress == "stderr":
        progress = sys.stderr
    rows = [None] * len(cases)
    t0 = time.perf_counter()
    if jobs <= 1 or len(cases) == 1:
        for i, c in enumerate(cases):
            rows[i] = run_case(i, c, settings)
            if progress:
                _progress(i + 1, len(cases), t0, rows[i], progress)
        return rows
    with ProcessPoolExecutor(max_workers=jobs) as ex:
        futs = {ex.submit(run_case, i, c, settings): i for i, c in enumerate(cases)}
        for k, f in enumerate(as_completed(futs), 1):
            i = futs[f]
            rows[i] = f.result()
            if progress:
                _progress(k, len(cases), t0, rows[i], progress)
    return rows


def _q_scaling(rows: list, params: list) -> dict | None:
    """Sensitivity vs Q from a sweep that varies Q (other parameters at one setting)."""
    if "quality_factor" not in params:
        return None
    ok = [r for r in rows if r.get("ok")]
    others = [p for p in params if p != "quality_factor"]
    groups = {}
    for r in ok:
        groups.setdefault(tuple(r[p] for p in others), []).append(r)
    key, grp = max(groups.items(), key=lambda kv: len(kv[1])) if groups else (None, [])
    if len(grp) < 2:
        return None
    grp = sorted(grp, key=lambda r: r["quality_factor"])
    qs = np.array([r["quality_factor"] for r in grp])

    def per_rate(r, k):
        p = [pt for pt in r["fig3_points"]]
        return float(np.mean([pt[k] / pt["rate_rad_s"] for pt in p]))

    meas = np.array([per_rate(r, "ratio_emulated") for r in grp])
    pred = np.array([per_rate(r, "ratio_predicted") for r in grp])
    matched = np.array([per_rate(r, "ratio_matched_formula") for r in grp])
    slope = float(np.polyfit(np.log(qs), np.log(meas), 1)[0])
    return {"others": dict(zip(others, key)) if key else {}, "q": qs.tolist(), "sensitivity_emulated": meas.tolist(),
            "sensitivity_predicted": pred.tolist(), "sensitivity_matched_formula": matched.tolist(),
            "log_slope_emulated": slope, "max_rel_dev_vs_prediction": float(np.max(np.abs(meas / pred - 1)))}


def write_sweep_outputs(rows: list, params: list, out_dir, settings: SweepSettings, make_plots: bool = True) -> dict:
    from gyro_sim.analysis.report import _jsonable

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ranking = rank_parameters(rows, params)
    qsc = _q_scaling(rows, params)
    pts = [dict(p, case=r["case"]) for r in rows if r.get("ok") for p in r["fig3_points"]]
    fig3_dev = max((abs(p["ratio_emulated"] / p["ratio_predicted"] - 1) for p in pts), default=None)
    cols = ["case", *params, "ok", "scale_factor", "sensitivity_per_rad_s", "sense_amplitude_m_per_rad_s",
            "nonlinearity_pct_fs", "bandwidth_hz", "bandwidth_model_hz", "rise_time_s", "arw_rad_s_rthz",
            "arw_expected_rad_s_rthz", "bias_instability_rad_s", "drive_frequency_hz", "sense_frequency_hz",
            "freq_ratio", "v_ac_v", "fig3_max_rel_dev", "wall_s", "mcap", "error"]
    with open(out / "results.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k) for k in cols})
    summary = {"settings": dataclasses.asdict(settings), "parameters": params, "n_cases": len(rows),
               "n_ok": sum(1 for r in rows if r.get("ok")), "ranking": ranking, "q_scaling": qsc,
               "fig3": {"points": pts, "max_rel_dev": fig3_dev, "tolerance": FIG3_TOLERANCE,
                        "drive_frequency_hook": drive_frequency_hook()},
               "cases": rows}
    with open(out / "results.json", "w") as fh:
        json.dump(_jsonable(summary), fh, indent=1)
    paths = {"csv": str(out / "results.csv"), "json": str(out / "results.json")}
    if make_plots:
        from gyro_sim.analysis import plots as P

        okrows = [r for r in rows if r.get("ok")]
        varying = [p for p in params if len({r[p] for r in okrows}) > 1]
        mets = [m for m in METRICS if any(r.get(m) is not None for r in okrows)]
        if varying and mets:
            paths["metrics"] = P.plot_sweep_metrics(okrows, varying, mets, out / "metrics_vs_params.png", METRICS)
            rp = P.plot_ranking({m: ranking[m] for m in mets}, out / "ranking.png")
            if rp:
                paths["ranking"] = rp
        if pts:
            smap = _fig3_map(okrows, pts)
            paths["fig3"] = P.plot_fig3(pts, out / "fig3.png", smap=smap, tol_pct=100 * FIG3_TOLERANCE)
        if qsc:
            paths["q_scaling"] = P.plot_q_scaling(qsc["q"], qsc["sensitivity_emulated"], qsc["sensitivity_predicted"],
                                                  qsc["sensitivity_matched_formula"], out / "q_scaling.png")
    md = _sweep_markdown(summary, paths)
    with open(out / "report.md", "w") as fh:
        fh.write(md)
    paths["report_md"] = str(out / "report.md")
    return paths


def _fig3_map(rows, pts):
    """Frequency-domain map around the emulated points, at the first case's operating point."""
    from gyro_sim.physics.dynamics import OperatingPoint, build_model
    from gyro_sim.physics.sensitivity import sensitivity_map

    r0 = rows[0]
    q = pts[0]["q"]
    fr = np.array([p["freq_ratio"] for p in pts])
    lo, hi = min(fr.min(), 0.995), max(fr.max(), 1.005)
    rate = np.radians(np.linspace(0, max(p["rate_deg_s"] for p in pts) * 1.1, 120))
    from gyro_sim.physics.params import DeviceParams

    op = OperatingPoint(v_dc_drive_v=r0.get("v_dc_v", 10.0), v_dc_sense_v=r0.get("v_dc_v", 10.0),
                        v_ac_v=r0.get("v_ac_v", 0.0), q_drive=q, q_sense=q)
    return sensitivity_map(build_model(DeviceParams(), op), rate, np.linspace(lo, hi, 160))


def _sweep_markdown(s: dict, paths: dict) -> str:
    L = ["# gyro-sim sweep", "", f"{s['n_ok']} of {s['n_cases']} cases ran; parameters: "
         + ", ".join(f"`{p}`" for p in s["parameters"]), ""]
    fails = [r for r in s["cases"] if not r.get("ok")]
    if fails:
        L += ["Failed cases:", ""] + [f"- case {r['case']} ({', '.join(f'{p}={r[p]:g}' for p in s['parameters'])}): "
                                      f"{r['error']}" for r in fails] + [""]
    L += ["## Ranking (normalised sensitivity d ln(metric) / d ln(param); share of variance of ln(metric))", ""]
    for m, e in s["ranking"].items():
        if not e["params"]:
            continue
        L += [f"**{METRICS.get(m, m)}** (R^2 = {e['r2']:.3f}, {e['n_cases']} cases)" if e["r2"] is not None
              else f"**{METRICS.get(m, m)}**", "", "| parameter | elasticity | variance share |", "|---|---|---|"]
        L += [f"| {p['param']} | {p['elasticity']:+.3g} | {100 * p['variance_share']:.1f} % |" for p in e["params"]]
        L.append("")
    q = s.get("q_scaling")
    if q:
        L += ["## Sensitivity vs Q", "",
              f"d ln(sense/drive) / d ln Q = {q['log_slope_emulated']:.4f} (matched modes: 1); emulated vs "
              f"frequency-domain prediction at the operating point: max deviation {100 * q['max_rel_dev_vs_prediction']:.2g} %",
              "", "| Q | emulated (1/(rad/s)) | predicted | matched formula 2 gamma Q / w |", "|---|---|---|---|"]
        L += [f"| {a:g} | {b:.6g} | {c:.6g} | {d:.6g} |" for a, b, c, d in
              zip(q["q"], q["sensitivity_emulated"], q["sensitivity_predicted"], q["sensitivity_matched_formula"])]
        L.append("")
    f3 = s["fig3"]
    if f3["points"]:
        L += ["## Fig. 3 (sense/drive ratio vs rate and normalised excitation frequency)", "",
              f"{len(f3['points'])} emulated points; max |emulated / frequency-domain - 1| = "
              f"{100 * f3['max_rel_dev']:.3g} %; {sum(p['within_tolerance'] for p in f3['points'])} of "
              f"{len(f3['points'])} within tolerance (max of {100 * f3['tolerance']:g} % and 4 sigma of the white-noise "
              f"error of the point's average, ARW / sqrt(T) / rate)."]
        if not f3["drive_frequency_hook"]:
            L += ["", "The emulator drives at its own drive resonance (no explicit drive-frequency hook), so each "
                  "case contributes points at its own normalised excitation frequency w_drive / w_sense; an "
                  "`EmulatorConfig.drive_frequency_hz` would let the sweep cover the map's frequency axis "
                  "(`--param excitation_ratio=0.98:1.02:9`)."]
        L.append("")
    if paths:
        L += ["## Plots", ""] + [f"![{k}]({os.path.basename(v)})" for k, v in paths.items()
                                 if str(v).endswith(".png")]
    return "\n".join(L) + "\n"


def _case_count(specs: list, method: str, n: int | None) -> int:
    """Cases that :func:`sample_cases` would make (no allocation)."""
    if not specs:
        return 1
    if method != "grid":
        return n if n is not None else 0
    return math.prod(len(s.values) if s.values is not None else (s.n or 1) for s in specs)


def _check_settings(args) -> None:
    """Profile options: finite, positive (one line naming the option)."""
    for opt, value, lo in (("--dwell-s", args.dwell_s, 0.0), ("--noise-s", args.noise_s, 0.0),
                           ("--rate-max-deg-s", args.rate_max_deg_s, 0.0)):
        if not (math.isfinite(value) and value > lo):
            raise UserError(f"{opt} {value!r}: must be a finite number > 0")
    if args.levels < 1:
        raise UserError(f"--levels {args.levels}: must be >= 1")


def _check_size(cases_n: int, settings: SweepSettings, jobs: int) -> None:
    """Refuse a sweep beyond :data:`MAX_CASES` or the memory of ``jobs`` cases at once."""
    if cases_n > MAX_CASES:
        raise ResourceLimitError(f"{cases_n} cases: at most {MAX_CASES} per sweep; use fewer --param values or a "
                                 "smaller --n")
    steps = settings.profile_steps()
    n_jobs = max(1, min(jobs, cases_n))
    fs = float(settings.base.get("output_rate_hz", 400.0))
    check_memory(steps * _CASE_BYTES_PER_SAMPLE * n_jobs,
                 f"--noise-s {settings.noise_s:g} s, --dwell-s {settings.dwell_s:g} s x {2 * settings.n_levels} levels "
                 f"at {fs:g} Hz ({steps:.3g} samples per case) x {n_jobs} job(s)",
                 "shorten --noise-s / --dwell-s or lower --jobs")


def run_sweep_cli(args) -> int:
    """``gyro-sim sweep``: every option, the output directory and the size checked before the first case."""
    from gyro_sim.cli.app import check_output_dir

    _check_settings(args)
    specs = [parse_param(t) for t in args.param]
    names = [s.name for s in specs]
    if len(set(names)) != len(names):
        raise UserError("--param: a parameter is given twice")
    base = {}
    for t in args.set:
        if "=" not in t:
            raise UserError(f"--set {t!r}: expected NAME=VALUE")
        k, v = t.split("=", 1)
        k = ALIASES.get(k.strip(), k.strip())
        _check_name(k)
        try:
            base[k] = float(v)
        except ValueError:
            base[k] = v
    if "excitation_ratio" in names and drive_frequency_hook() is None:
        raise UserError("excitation_ratio needs an explicit drive frequency in the emulator "
                        "(EmulatorConfig.drive_frequency_hz), which this core does not have")
    jobs = args.jobs if args.jobs > 0 else (os.cpu_count() or 1)
    settings = SweepSettings(n_axes=args.axes, rate_max_rad_s=math.radians(args.rate_max_deg_s),
                             n_levels=args.levels, dwell_s=args.dwell_s, noise_s=args.noise_s, seed=args.seed,
                             base=base, mcap_dir=os.path.join(args.out, "cases") if args.mcap else None)
    n_cases = _case_count(specs, args.sample, args.n)
    if args.sample == "grid" or args.n is not None:
        _check_size(n_cases, settings, jobs)
    cases = sample_cases(specs, args.sample, args.n, args.seed)
    # validate the first case here (one clear line instead of N worker errors)
    try:
        config_for(cases[0], settings)
    except (TypeError, ValueError) as exc:
        raise UserError(f"case 0 ({cases[0]}): {exc}") from None
    check_output_dir(args.out, "--out")
    if settings.mcap_dir:
        check_output_dir(settings.mcap_dir, "--out")
    print(f"gyro-sim sweep: {len(cases)} cases, {jobs} job(s)", file=sys.stderr)
    rows = run_sweep(cases, settings, jobs=jobs)
    paths = write_sweep_outputs(rows, names, args.out, settings, make_plots=not args.no_plots)
    print(open(paths["report_md"]).read())
    return 0 if any(r.get("ok") for r in rows) else 1
