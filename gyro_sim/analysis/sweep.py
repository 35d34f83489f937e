"""Parameter sweeps of the emulator: figures of merit, ranking, Fig. 3 (``gyro-sim sweep``, :mod:`gyro_sim.cli.sweep`).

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
Profile (held per output period; :func:`gyro_sim.runs.profiles.level_table`):
``rest_s`` at zero (start-up transient), a rate table ``+-levels`` on all
axes at once (``dwell_s`` each; default +-1/3, 2/3, 1 of ``rate_max``), then
``noise_s`` at rest. The run is analysed in memory by
:func:`gyro_sim.analysis.report.analyze_data` (scale factor, nonlinearity,
steps and the step-derived bandwidth, Allan noise), and the emulator's
internals give the sense/drive amplitude ratio at each table rate,
``|rate_i + i quad| / scale_factor_rad_s_per_m / drive_amplitude`` over the
settled part of the level, compared with
:func:`gyro_sim.physics.sensitivity.sense_drive_ratio` of the case's own model at its
drive frequency (the paper's Fig. 3 points). Metrics of a case are means over
axes. A case's result is a :class:`CaseResult`; a case that the emulator
refuses (e.g. beyond the linearity limit) is recorded with its error and
left out of the ranking.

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

Execution and outputs
---------------------
:func:`gyro_sim.analysis.sweep_exec.run_sweep` runs the cases here, in a local process pool or on any
executor (a Dask cluster), in batches (it imports this module, never the other way);
each finished case goes to ``results.csv`` at once and ``--resume`` skips
those there (:mod:`gyro_sim.analysis.sweep_store`).
:func:`gyro_sim.analysis.sweep_report.write_sweep_outputs` writes a sweep's
CSV, JSON, Markdown report and PNGs.
"""
from __future__ import annotations

import dataclasses
import itertools
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gyro_sim.runs import profiles
from gyro_sim.validation import ResourceLimitError, UserError, check_memory

__all__ = ["ALIASES", "ParamSpec", "parse_param", "parse_fixed", "sample_cases", "SweepSettings", "CaseResult",
           "CASE_METRICS", "run_case", "rank_parameters", "q_scaling", "case_count",
           "check_size", "METRICS", "FIG3_TOLERANCE", "MAX_CASES", "config_for", "drive_frequency_hook"]

ALIASES = {
    "q": "quality_factor", "Q": "quality_factor", "vdc": "v_dc_v", "v_dc": "v_dc_v",
    "vdc_drive": "v_dc_drive_v", "vdc_sense": "v_dc_sense_v", "vac": "v_ac_v", "v_ac": "v_ac_v",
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
    """One swept parameter: explicit ``values`` or a range ``lo..hi`` (``n`` grid points, ``log`` spacing)."""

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
            return np.asarray(self.values, dtype=object)[idx]
        if self.log:
            return np.exp(np.log(self.lo) + u * (np.log(self.hi) - np.log(self.lo)))
        return self.lo + u * (self.hi - self.lo)


def _value(v):
    """A swept value: a float when it reads as one, else the text (a choice, e.g. ``sense_mode``)."""
    if isinstance(v, str):
        try:
            return float(v)
        except ValueError:
            return v
    return float(v)


def parse_param(text: str) -> ParamSpec:
    """A ``--param`` spec: ``name=lo:hi[:n][:log]`` or ``name=v1,v2,...`` (see the module doc).

    Parameters
    ----------
    text : str
        The spec; values in the units of the named field (aliases of :data:`ALIASES` resolved).

    Returns
    -------
    ParamSpec

    Raises
    ------
    UserError
        An unknown name or a malformed spec (one line quoting it).
    """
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
        vals = tuple(_value(v.strip()) for v in spec.split(",") if v.strip())  # a choice field: its names
        if not vals:
            raise UserError(f"--param {text!r}: no values")
        return ParamSpec(name, values=vals)
    except ValueError as exc:
        raise UserError(f"--param {text!r}: {exc}") from None


def parse_fixed(text: str) -> tuple[str, float | str]:
    """``NAME=VALUE`` of a parameter fixed for every case (``--set``).

    Returns
    -------
    (str, float or str)
        The field name (aliases resolved, checked like :func:`parse_param`) and the value, a float
        when it reads as one (units of the field), else the text (e.g. ``drive_mode=closed_loop``).
    """
    if "=" not in text:
        raise UserError(f"--set {text!r}: expected NAME=VALUE")
    k, v = text.split("=", 1)
    k = ALIASES.get(k.strip(), k.strip())
    _check_name(k)
    try:
        return k, float(v)
    except ValueError:
        return k, v


def _check_name(name: str) -> None:
    """A sweepable name; else one line naming the parameter and what is accepted."""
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


#: how a case's random stream derives from the sweep seed (recorded in ``sweep_meta.json``)
SEEDING = "SeedSequence(seed, spawn_key=(case,))"


def case_seed(seed: int, index: int) -> np.random.SeedSequence:
    """The random stream of case ``index`` of a sweep seeded ``seed``.

    numpy's guidance for parallel streams: the pair ``(seed, case)`` as entropy and spawn key, so
    two sweeps' cases never share a stream (``SeedSequence(seed + case)`` made case 1 of seed 1
    the same as case 0 of seed 2), and one case's stream is the same on any worker, in any order.
    """
    return np.random.SeedSequence(int(seed), spawn_key=(int(index),))


def sample_cases(specs: list, method: str = "grid", n: int | None = None, seed: int = 0) -> list[dict]:
    """Parameter dicts of the cases.

    Parameters
    ----------
    specs : list of ParamSpec
        Swept parameters.
    method : {"grid", "random", "sobol"}
        Full factorial, uniform (log-uniform with ``:log``) random, or scrambled Sobol points.
    n : int, optional
        Cases of a random or Sobol sample.
    seed : int
        Seed of the random or Sobol sample.

    Returns
    -------
    list of dict
        ``{name: value}`` per case (``[{}]`` without specs).
    """
    if not specs:
        return [{}]
    if method == "grid":
        grids = [s.grid() for s in specs]
        names = [s.name for s in specs]
        return [dict(zip(names, (_value(v) for v in combo), strict=True)) for combo in itertools.product(*grids)]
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
    return [{s.name: _value(cols[k][i]) for k, s in enumerate(specs)} for i in range(n)]


@dataclass(frozen=True)
class SweepSettings:
    """Profile and emulator settings shared by all cases.

    Attributes
    ----------
    n_axes : int
        Emulated axes per case (1 or 3).
    rate_max_rad_s : float
        Largest table rate (rad/s); the levels are :func:`gyro_sim.runs.profiles.table_levels`.
    n_levels : int
        Table levels per sign.
    dwell_s : float
        Time per level and sign (s).
    rest_s : float
        Rest before the table (s): the start-up transient.
    noise_s : float
        Rest after the table (s): the Allan-deviation record.
    seed : int
        Case ``i`` runs the emulator with :func:`case_seed` ``(seed, i)``, whatever
        process, worker or batch runs it, so results do not depend on ``--jobs`` or the cluster.
    base : dict
        Fixed changes applied to every case (parameter name -> value).
    mcap_dir : str or None
        Directory for one MCAP per case (None: none written).
    """

    n_axes: int = 3
    rate_max_rad_s: float = math.radians(500.0)
    n_levels: int = 3
    dwell_s: float = 0.25
    rest_s: float = 0.2
    noise_s: float = 3.0
    seed: int = 1
    base: dict = dataclasses.field(default_factory=dict)  # fixed changes applied to every case
    mcap_dir: str | None = None

    @property
    def output_rate_hz(self) -> float:
        """Output rate of the cases' profiles (Hz): ``base["output_rate_hz"]``, default 400."""
        return float(self.base.get("output_rate_hz", 400.0))

    @property
    def levels_rad_s(self) -> np.ndarray:
        """Positive table rates (rad/s)."""
        return profiles.table_levels(self.rate_max_rad_s, self.n_levels)

    def profile_steps(self) -> int:
        """Output samples of one case's profile (without building it)."""
        return profiles.level_table_steps(self.output_rate_hz, self.n_levels, self.dwell_s, self.rest_s, self.noise_s)

    def profile(self) -> np.ndarray:
        """One case's profile, (n, n_axes) rad/s: :func:`gyro_sim.runs.profiles.level_table`."""
        return profiles.level_table(self.output_rate_hz, self.levels_rad_s, self.dwell_s, self.n_axes, self.rest_s,
                                    self.noise_s)


#: figures of merit of a case that ran, in the order of its row (means over axes; None: not resolved)
CASE_METRICS = ("scale_factor", "nonlinearity_pct_fs", "sensitivity_per_rad_s", "sense_amplitude_m_per_rad_s",
                "bandwidth_hz", "bandwidth_model_hz", "arw_rad_s_rthz", "arw_expected_rad_s_rthz",
                "bias_instability_rad_s", "rise_time_s", "drive_frequency_hz", "sense_frequency_hz", "freq_ratio",
                "v_ac_v", "fig3_max_rel_dev", "fig3_all_within_tolerance", "fig3_points")


@dataclass(frozen=True)
class CaseResult:
    """One case of a sweep: its parameters and figures of merit (means over axes; None: not resolved).

    Attributes
    ----------
    case : int
        Index of the case in the sweep.
    params : dict
        The case's parameters (name -> value, units of the named field).
    ok : bool
        The emulator ran the case (False: refused, see ``error``).
    error : str or None
        Why the emulator refused the case.
    wall_s : float
        Wall time of the case (s).
    mcap : str or None
        Path of the case's MCAP, when written.
    scale_factor : float or None
        Fitted scale factor (output / input, dimensionless).
    nonlinearity_pct_fs : float or None
        Scale-factor nonlinearity (% of full scale).
    sensitivity_per_rad_s : float or None
        Emulated sense/drive amplitude ratio per rad/s of rate (1/(rad/s)).
    sense_amplitude_m_per_rad_s : float or None
        Sense amplitude per rad/s, the inverse of the emulator's scale factor (m/(rad/s)).
    bandwidth_hz, bandwidth_model_hz : float or None
        -3 dB bandwidth measured by the analysis, and the emulator's model value (Hz).
    arw_rad_s_rthz, arw_expected_rad_s_rthz : float or None
        Angle random walk read off the Allan deviation, and the configured plus physical value (rad/s/sqrt(Hz)).
    bias_instability_rad_s : float or None
        Bias instability read off the Allan deviation (rad/s).
    rise_time_s : float or None
        10-90 % rise time of the averaged step (s).
    drive_frequency_hz, sense_frequency_hz : float or None
        Drive frequency and sense natural frequency (Hz).
    freq_ratio : float or None
        Normalised excitation frequency ``f_drive / f_sense`` (dimensionless).
    v_ac_v : float or None
        AC drive amplitude (V).
    fig3_max_rel_dev : float or None
        Largest ``|emulated / predicted - 1|`` of the case's Fig. 3 points (dimensionless).
    fig3_all_within_tolerance : bool or None
        Every Fig. 3 point within its tolerance.
    fig3_points : list of dict
        The Fig. 3 points (keys carry units: ``rate_rad_s``, ``ratio_emulated``, ...).
    """

    case: int
    params: dict
    ok: bool = False
    error: str | None = None
    wall_s: float = 0.0
    mcap: str | None = None
    scale_factor: float | None = None
    nonlinearity_pct_fs: float | None = None
    sensitivity_per_rad_s: float | None = None
    sense_amplitude_m_per_rad_s: float | None = None
    bandwidth_hz: float | None = None
    bandwidth_model_hz: float | None = None
    arw_rad_s_rthz: float | None = None
    arw_expected_rad_s_rthz: float | None = None
    bias_instability_rad_s: float | None = None
    rise_time_s: float | None = None
    drive_frequency_hz: float | None = None
    sense_frequency_hz: float | None = None
    freq_ratio: float | None = None
    v_ac_v: float | None = None
    fig3_max_rel_dev: float | None = None
    fig3_all_within_tolerance: bool | None = None
    fig3_points: list = dataclasses.field(default_factory=list)

    def value(self, name: str, default=None):
        """A column of the case's row by name: a figure of merit of a case that ran, else a parameter.

        As in :meth:`as_row`, a figure of merit shadows a parameter of the same name (``v_ac_v``,
        ``drive_frequency_hz``): the value the case actually ran at.
        """
        if self.ok and name in CASE_METRICS:
            return getattr(self, name)
        if name in self.params:
            return self.params[name]
        if name in ("case", "ok", "error", "wall_s") or (name == "mcap" and self.mcap is not None):
            return getattr(self, name)
        return default

    def as_row(self) -> dict:
        """The flat row of ``results.json`` and ``results.csv``: case, parameters, ok, error, figures, mcap, wall_s."""
        row = {"case": self.case, **self.params, "ok": self.ok, "error": self.error}
        if self.ok:
            row.update({k: getattr(self, k) for k in CASE_METRICS})
            if self.mcap is not None:
                row["mcap"] = self.mcap
        row["wall_s"] = self.wall_s
        return row


def config_for(params: dict, settings: SweepSettings):
    """The EmulatorConfig of a case: ``settings.base``, then ``params`` (``device.*``, ``excitation_ratio`` resolved).

    ``excitation_ratio`` (drive frequency / sense natural frequency, dimensionless) becomes the
    drive frequency (Hz) of :func:`drive_frequency_hook`; integer fields are rounded.
    """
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

        op = OperatingPoint(v_dc_drive_v=cfg.drive_bias_v, v_dc_sense_v=cfg.sense_bias_v, v_ac_v=0.0,
                            q_drive=cfg.quality_factor, q_sense=cfg.quality_factor, model=cfg.model)
        fs_hz = build_model(cfg.device, op).natural_frequencies_hz(0.0)[SENSE]
        cfg = cfg.replace(**{hook: float(ratio) * float(fs_hz)})
    return cfg


def _mean_or_none(vals):
    v = [x for x in vals if x is not None]
    return float(np.mean(v)) if v else None


def _arw_expected(fig, cfg) -> float:
    """Physical and configured ARW of the case in quadrature, mean over axes (rad/s/sqrt(Hz))."""
    return float(np.sqrt(np.mean(np.asarray(fig["arw_physical_rad_s_rthz"], float) ** 2)
                         + cfg.errors.angle_random_walk_rad_s_rthz ** 2))


def _fig3_points(out, fig, emu, cfg, settings: SweepSettings, fs: float):
    """Emulated vs frequency-domain sense/drive ratios at the positive table levels (the paper's Fig. 3 points)."""
    from gyro_sim.physics.dynamics import SENSE, OperatingPoint, build_model
    from gyro_sim.physics.sensitivity import sense_drive_ratio

    sf_e = np.asarray(fig["scale_factor_rad_s_per_m"], float)
    f_drive = np.asarray(fig["drive_frequency_hz"], float)
    v_ac = float(np.mean(np.atleast_1d(fig["v_ac_v"])))
    devices = emu.devices
    pts = []
    models = []
    for i in range(cfg.n_axes):
        op = OperatingPoint(v_dc_drive_v=cfg.drive_bias_v, v_dc_sense_v=cfg.sense_bias_v, v_ac_v=v_ac,
                            q_drive=cfg.quality_factor, q_sense=cfg.quality_factor, model=cfg.model)
        models.append(build_model(devices[i], op))
    arw = _arw_expected(fig, cfg)
    for start, stop, lv, sgn in profiles.level_table_segments(fs, settings.levels_rad_s, settings.dwell_s,
                                                               settings.rest_s):
        if sgn < 0:
            continue  # |ratio| is even in the rate; the positive level suffices
        settle = (stop - start) // 2
        sl = slice(start + settle, stop)
        t_avg = (stop - start - settle) / fs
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


def _analyse_case(index: int, out, cfg, fig: dict) -> dict:
    """:func:`gyro_sim.analysis.report.analyze_data` of the emulator output, in memory, with its metadata."""
    from gyro_sim.analysis.loading import emulator_run_data
    from gyro_sim.analysis.report import analyze_data

    return analyze_data(emulator_run_data(out, cfg, fig, path=f"<case {index}>"))


def _case_metrics(res: dict, fig: dict, pts: list, cfg) -> dict:
    """The :data:`CASE_METRICS` of a case from its analysis ``res``, figures ``fig`` and Fig. 3 points ``pts``."""
    sf = [v for v in (res.get("scale_factor") or {}).values() if v]
    fr = [f for f in res.get("frequency_response", []) if f.get("bandwidth_hz")]
    noise = (res.get("noise") or {}).get("axes", {})

    def mean_term(key):
        v = [a[key]["value"] for a in noise.values() if a.get(key)]
        return float(np.mean(v)) if v else None

    sens = [p["ratio_emulated"] / p["rate_rad_s"] for p in pts]
    return {
        "scale_factor": float(np.mean([f["scale_factor"] for f in sf])) if sf else None,
        "nonlinearity_pct_fs": float(np.mean([f["nonlinearity_pct_fs"] for f in sf])) if sf else None,
        "sensitivity_per_rad_s": float(np.mean(sens)),
        "sense_amplitude_m_per_rad_s": float(np.mean(1.0 / np.asarray(fig["scale_factor_rad_s_per_m"], float))),
        "bandwidth_hz": float(np.mean([f["bandwidth_hz"] for f in fr])) if fr else None,
        "bandwidth_model_hz": float(np.nanmean(fig["bandwidth_hz"])),
        "arw_rad_s_rthz": mean_term("arw_rad_s_rthz"),
        "arw_expected_rad_s_rthz": _arw_expected(fig, cfg),
        "bias_instability_rad_s": mean_term("bias_instability_rad_s"),
        "rise_time_s": _mean_or_none([e["metrics"]["rise_time_s"]["value"] for e in res.get("step_response", [])]),
        "drive_frequency_hz": float(np.mean(fig["drive_frequency_hz"])),
        "sense_frequency_hz": float(np.mean(fig["sense_frequency_hz"])),
        "freq_ratio": float(np.mean(np.asarray(fig["drive_frequency_hz"]) / np.asarray(fig["sense_frequency_hz"]))),
        "v_ac_v": float(np.mean(np.atleast_1d(fig["v_ac_v"]))),
        "fig3_max_rel_dev": float(max(abs(p["ratio_emulated"] / p["ratio_predicted"] - 1) for p in pts)),
        "fig3_all_within_tolerance": bool(all(p["within_tolerance"] for p in pts)),
        "fig3_points": pts,
    }


def run_case(index: int, params: dict, settings: SweepSettings) -> CaseResult:
    """Run and analyse one case (in a worker process).

    Parameters
    ----------
    index : int
        Case index (the emulator seed is :func:`case_seed` ``(settings.seed, index)``).
    params : dict
        The case's parameters (see the module doc).
    settings : SweepSettings
        Profile and fixed settings.

    Returns
    -------
    CaseResult
        ``ok`` False with ``error`` when the emulator refuses the case.

    Raises
    ------
    UserError
        A parameter the user gave cannot be applied (the whole sweep stops).
    """
    from gyro_sim.emulator import GyroEmulator

    t0 = time.perf_counter()
    try:
        cfg = config_for(params, settings)
        emu = GyroEmulator(cfg, seed=case_seed(settings.seed, index))
        fig = emu.figures()
        prof = settings.profile()
        out = emu.run(prof)
    except UserError:
        raise
    except Exception as exc:  # noqa: BLE001 - a refused case is a result, not a crash
        return CaseResult(index, dict(params), error=f"{type(exc).__name__}: {exc}",
                          wall_s=time.perf_counter() - t0)
    res = _analyse_case(index, out, cfg, fig)
    metrics = _case_metrics(res, fig, _fig3_points(out, fig, emu, cfg, settings, cfg.output_rate_hz), cfg)
    mcap = None
    if settings.mcap_dir:
        from gyro_sim.runs.synth import emulator_mcap

        Path(settings.mcap_dir).mkdir(parents=True, exist_ok=True)
        path = os.path.join(settings.mcap_dir, f"case_{index:04d}.mcap")
        emulator_mcap(path, out, fig, cfg, case_seed(settings.seed, index))
        mcap = path
    return CaseResult(index, dict(params), ok=True, wall_s=time.perf_counter() - t0, mcap=mcap, **metrics)


def rank_parameters(rows: list, params: list, metrics=tuple(METRICS)) -> dict:
    """Elasticities and variance shares per metric (see module doc).

    Parameters
    ----------
    rows : list of CaseResult
        The cases (those not ``ok`` or without a finite, positive metric are left out of that metric).
    params : list of str
        Parameter names; those that take one value only are not ranked.
    metrics : sequence of str
        Figures of merit ranked (default :data:`METRICS`).

    Returns
    -------
    dict
        ``{metric: {"n_cases", "r2", "params": [{"param", "elasticity", "log_regressor",
        "variance_share", "variance_share_normalised"}, ...]}}``, parameters by decreasing share;
        elasticity ``d ln(metric) / d ln(param)`` (dimensionless).
    """
    out = {}
    for m in metrics:
        ok = [r for r in rows if r.ok and r.value(m) is not None and np.isfinite(r.value(m)) and r.value(m) > 0]
        entry = {"n_cases": len(ok), "r2": None, "params": []}
        out[m] = entry
        varying = [p for p in params if len({r.value(p) for r in ok}) > 1]
        if len(ok) < len(varying) + 2 or not varying:
            continue
        y = np.log([r.value(m) for r in ok])
        cols, logs = [], {}
        for p in varying:
            v = [r.value(p) for r in ok]
            if any(isinstance(a, str) for a in v):  # a choice: the index of its level (two levels: a dummy)
                lv = sorted({str(a) for a in v})
                x = np.array([lv.index(str(a)) for a in v], float)
            else:
                x = np.array(v, float)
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
            el = b if logs[p] else b * float(np.mean(cols[k]))
            share = (b * b * xv / vy) if vy > 0 else 0.0
            rk.append({"param": p, "elasticity": el, "log_regressor": logs[p], "variance_share": share})
        tot = sum(r["variance_share"] for r in rk) or 1.0
        for r in rk:
            r["variance_share_normalised"] = r["variance_share"] / tot
        entry["params"] = sorted(rk, key=lambda r: -r["variance_share"])
    return out


def q_scaling(rows: list, params: list) -> dict | None:
    """Sensitivity vs Q from a sweep that varies Q (the other parameters at their most common setting).

    Returns
    -------
    dict or None
        ``q``, ``sensitivity_emulated``, ``sensitivity_predicted``, ``sensitivity_matched_formula``
        (sense/drive ratio per rad/s, 1/(rad/s)), ``log_slope_emulated`` (d ln / d ln Q) and
        ``max_rel_dev_vs_prediction``; None without two ok cases that differ in Q only.
    """
    if "quality_factor" not in params:
        return None
    ok = [r for r in rows if r.ok]
    others = [p for p in params if p != "quality_factor"]
    groups = {}
    for r in ok:
        groups.setdefault(tuple(r.value(p) for p in others), []).append(r)
    key, grp = max(groups.items(), key=lambda kv: len(kv[1])) if groups else (None, [])
    if len(grp) < 2:
        return None
    grp = sorted(grp, key=lambda r: r.value("quality_factor"))
    qs = np.array([r.value("quality_factor") for r in grp])

    def per_rate(r, k):
        p = [pt for pt in r.fig3_points]
        return float(np.mean([pt[k] / pt["rate_rad_s"] for pt in p]))

    meas = np.array([per_rate(r, "ratio_emulated") for r in grp])
    pred = np.array([per_rate(r, "ratio_predicted") for r in grp])
    matched = np.array([per_rate(r, "ratio_matched_formula") for r in grp])
    slope = float(np.polyfit(np.log(qs), np.log(meas), 1)[0])
    return {"others": dict(zip(others, key, strict=True)) if key else {}, "q": qs.tolist(),
            "sensitivity_emulated": meas.tolist(),
            "sensitivity_predicted": pred.tolist(), "sensitivity_matched_formula": matched.tolist(),
            "log_slope_emulated": slope, "max_rel_dev_vs_prediction": float(np.max(np.abs(meas / pred - 1)))}


def case_count(specs: list, method: str, n: int | None) -> int:
    """Cases that :func:`sample_cases` would make (nothing allocated).

    Parameters
    ----------
    specs : list of ParamSpec
        Swept parameters.
    method : {"grid", "random", "sobol"}
        Sampling.
    n : int or None
        Cases of a random or Sobol sample.

    Returns
    -------
    int
    """
    if not specs:
        return 1
    if method != "grid":
        return n if n is not None else 0
    return math.prod(len(s.values) if s.values is not None else (s.n or 1) for s in specs)


def check_size(cases_n: int, settings: SweepSettings, jobs: int) -> None:
    """Refuse a sweep beyond :data:`MAX_CASES` or the memory of ``jobs`` cases at once.

    Parameters
    ----------
    cases_n : int
        Cases of the sweep (:func:`case_count`).
    settings : SweepSettings
        Gives the samples per case (:meth:`SweepSettings.profile_steps`).
    jobs : int
        Worker processes (cases held in memory at once).

    Raises
    ------
    ResourceLimitError
        Too many cases, or ``samples x _CASE_BYTES_PER_SAMPLE x jobs`` over the memory limit.
    """
    if cases_n > MAX_CASES:
        raise ResourceLimitError(f"{cases_n} cases: at most {MAX_CASES} per sweep; use fewer --param values or a "
                                 "smaller --n")
    steps = settings.profile_steps()
    n_jobs = max(1, min(jobs, cases_n))
    fs = settings.output_rate_hz
    check_memory(steps * _CASE_BYTES_PER_SAMPLE * n_jobs,
                 f"--noise-s {settings.noise_s:g} s, --dwell-s {settings.dwell_s:g} s x {2 * settings.n_levels} levels "
                 f"at {fs:g} Hz ({steps:.3g} samples per case) x {n_jobs} job(s)",
                 "shorten --noise-s / --dwell-s or lower --jobs")
