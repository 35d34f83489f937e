"""``gyro-sim analyze``: the whole analysis of one MCAP run, and its report.

:func:`analyze` returns a JSON-ready dict (SI units, keys carry units) and,
with ``out_dir``, writes ``report.json``, ``report.md`` and PNG plots:

* ``allan.png``: overlapping Allan deviation per axis with 68 % bands, slope
  guides -1/2 (ARW), 0 (bias instability), +1/2 (RRW) and the read-off points;
* ``timeseries.png``: the recorded rate (and reference);
* with a reference topic: ``scale_factor.png`` (measured vs commanded with the
  fit, residuals in % FS), ``steps.png`` (normalised step responses),
  ``frequency_response.png`` (magnitude and phase, -3 dB bandwidth).

Which samples feed which figure
-------------------------------
* Scale factor etc.: settled piecewise-constant reference segments
  (:mod:`gyro_sim.analysis.scale_factor`, generalised least squares with the segment-mean
  variances of :mod:`gyro_sim.analysis.noise_model`); the settling margin is ``settle_s`` or, by
  default, never shorter than the device's 2 % settling time from the recorded rate transfer, a
  longer resolved step-ensemble settling time winning, and 0.5 s for a foreign recording
  without either (:mod:`gyro_sim.analysis.settling`). Segments that never settle (streamed
  sines, chirps) and settled parts shorter than the minimum averaging window are left out and
  counted. Nonlinearity, asymmetry and cross-axis terms are given only above their noise floor.
* Noise: the Allan deviation of the longest gap-free stretch without a reference; with one,
  of the longest settled constant-reference segment within a gap-free stretch (a rest
  period), its mean removed. The angle random walk with a 95 % interval from the block means
  of all settled segments (the noise model of the scale-factor fit), or of the gap-free
  stretch without a reference.
* Dynamics: steps between consecutive settled segments, averaged per axis
  (:func:`gyro_sim.analysis.dynamics_id.step_ensemble`, SNR-gated metrics);
  single steps are listed only when their own SNR >= 5. The frequency
  response from the longest stretch where the reference keeps changing
  (chirp, random, streamed sine: no hold long enough to give a settled segment; a single tone
  by a sine fit), else the bandwidth and group delay (+- 1 sigma) of the
  2nd-order + dead-time fit to the averaged step, or "not resolved" with
  the SNR.
* Timing (:mod:`gyro_sim.analysis.timing`): stamp latency of the IMU against the true sample
  times of ``/gyro_sim/true_rate`` (matched by order) and the sample-clock offset (ppm) against
  the nominal rate of the metadata; a recording without these topics gets what it allows.
"""
from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np

from gyro_sim.analysis import dynamics_id as dyn
from gyro_sim.analysis import settling
from gyro_sim.analysis.accel_report import accel_section, render_accel_markdown
from gyro_sim.analysis.allan import allan_analysis
from gyro_sim.analysis.environment_fit import environment_fit
from gyro_sim.analysis.loading import RunData, load_run, longest_uniform_stretch
from gyro_sim.analysis.noise_model import MIN_BLOCK_S, estimate_segment_noise
from gyro_sim.analysis.scale_factor import (
    EXCLUDED_SHORT,
    EXCLUDED_TRANSIENT,
    FLOOR_ALPHA,
    Segment,
    detect_segments,
    fit_scale_factors,
)
from gyro_sim.analysis.timing import analyze_timing, render_timing_markdown
from gyro_sim.jsonable import to_jsonable

__all__ = ["analyze", "analyze_data", "write_report", "render_markdown", "render_summary"]
_AX = "xyz"
RAD_S_TO_DEG_H = math.degrees(1.0) * 3600.0


def _noise_slice(data: RunData, segments) -> tuple[slice, str]:
    uni = longest_uniform_stretch(data.t_s, data.fs_hz)
    if data.reference is None or not segments:
        return uni, "longest gap-free stretch of the recording"
    best, best_n = None, 0
    for s in segments:
        a, b = max(s.settled_start, uni.start), min(s.stop, uni.stop)
        if b - a > best_n:
            best, best_n = slice(a, b), b - a
    if best is None or best_n < 16:
        return uni, "longest gap-free stretch (no usable constant-reference segment)"
    val = segments[[s.settled_start <= best.start < s.stop for s in segments].index(True)].value
    return best, (f"longest settled constant-reference segment ({best_n / data.fs_hz:.1f} s at "
                  f"{', '.join(f'{math.degrees(v):.4g}' for v in val)} deg/s)")


def _run_summary(data: RunData) -> dict:
    """The report's header: file, topics, samples, rate, axes, gaps (and the run's metadata)."""
    res: dict = {
        "file": data.path, "imu_topic": data.imu_topic, "reference_topic": data.reference_topic,
        "complete": data.complete, "notes": list(data.notes), "read_report": data.read_report,
        "topics": data.topics, "samples": data.n, "duration_s": data.duration_s, "sample_rate_hz": data.fs_hz,
        "axes": [_AX[i] for i in data.axes], "gaps": data.gaps,
    }
    if data.metadata:
        res["metadata"] = data.metadata
    return res


def _ensemble_settling_times(data: RunData, segments) -> list:
    """2 % settling time (s) of each axis's step ensemble: measured where resolved, else fitted (the fit only
    when the measurement is not resolved)."""
    times = []
    for i in data.axes:
        args = (data.t_s, data.rate, segments, data.fs_hz, i, data.reference_per_sample, data.reference_t_s)
        e = dyn.step_ensemble(*args, fit=False, ref=data.reference, sample_t_s=data.reference_sample_t_s)
        if e is None:
            continue
        if e.metrics["settling_time_s"]["resolved"]:
            times.append(e.metrics["settling_time_s"]["value"])
            continue
        e = dyn.step_ensemble(*args, ref=data.reference)
        if e.fit.get("resolved") and e.fit["values"].get("settling_time_s") is not None:
            times.append(e.fit["values"]["settling_time_s"])
    return times


def _settling_margin(data: RunData, settle_s: float | None):
    """``(Margin, median segment length s, settled_ok or None)``: the margin dropped at the start of each
    segment and the per-sample transient condition (see :mod:`gyro_sim.analysis.settling`)."""
    fs = data.fs_hz
    seg0 = detect_segments(data.reference, fs, settle_s=0.0, min_settled_s=0.0)
    med = float(np.median([(s.stop - s.start) / fs for s in seg0])) if seg0 else 0.0
    tr = settling.device_transfer(data.metadata)
    device = settling.settling_time_s(tr) if tr is not None else None
    if settle_s is not None:
        return settling.settling_margin(settle_s, device, None), med, None
    ok = None
    sigma = settling.noise_sigma(data.metadata, data.reference.shape[1])
    if tr is not None and sigma is not None:
        bound = settling.transient_bound(data.reference, settling.residual_envelope(tr, fs))
        ok = np.all(bound <= settling.TRANSIENT_KAPPA * sigma[None, :], axis=1)
    pass1 = device if device is not None else settling.DEFAULT_SETTLE_S
    times = _ensemble_settling_times(data, detect_segments(data.reference, fs, settle_s=pass1,
                                                           min_settled_s=MIN_BLOCK_S, settled_ok=ok))
    return settling.settling_margin(None, device, max(times) if times else None), med, ok


def _scale_factor_part(res: dict, data: RunData, settle_s: float | None):
    """Settled segments and the scale-factor fits into ``res``; returns the :class:`ScaleFactorResult`."""
    margin, med, ok = _settling_margin(data, settle_s)
    sfr = fit_scale_factors(data.reference, data.rate, data.fs_hz, data.axes, settle_s=margin.settle_s,
                            settled_ok=ok)
    n_settle = settling.margin_samples(margin.settle_s, data.fs_hz)
    counts = sfr.excluded_counts()
    used = [(s.settled_start - s.start) / data.fs_hz for s in sfr.segments]
    res["segments"] = {"count": len(sfr.segments), "settle_s": n_settle / data.fs_hz, "settle_rule": margin.rule,
                       "transient_bound": ok is not None, "transient_kappa": settling.TRANSIENT_KAPPA,
                       "margin_used_s": [min(used), max(used)] if used else None,
                       "device_settling_time_s": margin.device_s, "ensemble_settling_time_s": margin.ensemble_s,
                       "median_segment_s": med, "min_averaging_s": sfr.window_n / data.fs_hz,
                       "excluded": {k: {"count": v, "reason": EXCLUDED_TRANSIENT if k == "transient" else
                                        f"{EXCLUDED_SHORT} ({1e3 * sfr.window_n / data.fs_hz:.0f} ms)",
                                        "duration_s": sum(e.stop - e.start for e in sfr.excluded
                                                          if e.reason == k) / data.fs_hz}
                                    for k, v in counts.items()}}
    res["noise_model"] = {_AX[i]: (m.as_dict() if m is not None else None) for i, m in sfr.noise.items()}
    sf = {}
    for i in data.axes:
        f = sfr.fits.get(i)
        sf[_AX[i]] = f.as_dict() if f is not None else None
    res["scale_factor"] = sf
    if not any(v is not None for v in sf.values()):
        res["notes"].append("no scale-factor fit: the reference has fewer than two settled constant "
                            "segments with different rates on any axis")
    for ax, f in sf.items():
        if f is not None and f["interval_scaled"]:
            res["notes"].append(f"axis {ax}: the segment means scatter more than the noise allows (chi2/dof "
                                f"{f['chi2'] / f['chi2_dof']:.3g}, p = {f['fit_p_value']:.2g}): nonlinearity or "
                                "drift; the scale-factor and bias intervals are scaled by sqrt(chi2/dof)")
    return sfr


def _step_part(res: dict, plot: dict, data: RunData, segs) -> dict:
    """Step ensembles and single steps into ``res`` and ``plot``; returns the ensembles by axis."""
    fs, y = data.fs_hz, data.rate
    steps = dyn.step_metrics(data.t_s, y, segs, fs, data.axes, data.reference_per_sample, data.reference_t_s,
                             ref=data.reference, sample_t_s=data.reference_sample_t_s)
    ens = {}
    for i in data.axes:
        e = dyn.step_ensemble(data.t_s, y, segs, fs, i, data.reference_per_sample, data.reference_t_s,
                              ref=data.reference, sample_t_s=data.reference_sample_t_s)
        if e is not None:
            ens[i] = e
    res["step_response"] = [e.as_dict() for e in ens.values()]
    rows = [{"axis": _AX[s.axis], "axis_index": s.axis, "t_step_s": s.t_step_s,
             "from_rad_s": s.from_rad_s, "to_rad_s": s.to_rad_s, "delay_s": s.delay_s,
             "rise_time_s": s.rise_time_s, "settling_time_s": s.settling_time_s,
             "overshoot_pct": s.overshoot_pct, "settling_band": s.settling_band, "snr": s.snr} for s in steps]
    # single steps only where their own SNR resolves at least the delay
    res["steps"] = [r for r in rows if r["snr"] >= dyn.SNR_MIN["delay"]]
    res["steps_dropped"] = len(rows) - len(res["steps"])
    plot["steps"] = [{"axis": _AX[e.axis], "axis_index": e.axis, "t_rel_s": e.t_rel_s, "normalized": e.normalized,
                      "label": f"axis {_AX[e.axis]}: mean of {e.n_steps} steps, SNR {e.snr:.3g}"}
                     for e in ens.values()]
    return ens


def _tone_hz(t_s: np.ndarray, x: np.ndarray, fs: float) -> float | None:
    """The frequency (Hz) of a tonal reference, or None: the sine at the peak of the 8x zero-padded
    spectrum must carry >= 75 % of the reference's variance (a streamed sine whose holds the
    recording jittered still does; a chirp or a random reference does not). For a linear device
    the ratio of the output's and the reference's components at that frequency is ``T(f0)``,
    whatever else the reference carries, up to the leakage of the rest over the window."""
    xc = x - x.mean()
    n_fft = 8 * 2 ** int(np.ceil(np.log2(len(xc))))
    f = np.fft.rfftfreq(n_fft, 1 / fs)
    f0 = float(f[1 + np.argmax(np.abs(np.fft.rfft(xc, n_fft))[1:])])
    w = 2 * np.pi * f0
    A = np.column_stack([np.cos(w * t_s), np.sin(w * t_s), np.ones_like(t_s)])
    c, *_ = np.linalg.lstsq(A, xc, rcond=None)
    return f0 if np.var(xc - A @ c) <= 0.25 * np.var(xc) else None


def _varying_reference_responses(data: RunData, fits: dict, sl: slice, min_coherence: float, noise: dict):
    """Cross-spectral responses over the varying stretch ``sl`` (a sine fit for a tonal reference).

    A sine fit's gain has the 1-sigma ``sqrt(2 S0 / n) / |X|`` (``S0`` the noise model's sum of
    the autocovariance, flat near the tone; ``X`` the reference's complex amplitude, ``n`` samples).
    Returns ``([(FrequencyResponse, source)], [sine fit dict])``.
    """
    fs, ref, y = data.fs_hz, data.reference, data.rate
    grid = data.reference_sample_t_s  # receive-time stamps: the reference on the sample grid (loading)
    frs, sine_fits = [], []
    for i in data.axes:
        x = ref[sl, i]
        if np.ptp(x) <= 0:
            continue
        f0 = _tone_hz(data.t_s[sl], x, fs)
        if f0 is not None:
            g = dyn.sine_fit(data.t_s[sl], x, y[sl, i], f0, None if grid is None else grid[sl])
            m = noise.get(i)
            amp = abs(_amplitude(data.t_s[sl], x, f0))
            sig = None if m is None or amp == 0 else float(np.sqrt(2 * m.s0 / len(x)) / amp)
            sine_fits.append({"axis": _AX[i], "f_hz": f0, "gain": float(abs(g)), "gain_sigma": sig,
                              "phase_deg": float(np.degrees(np.angle(g))),
                              "delay_s": float(-np.angle(g) / (2 * np.pi * f0)),
                              "source": f"{sl.start / fs:.1f}-{sl.stop / fs:.1f} s"})
            continue
        fr = dyn.frequency_response_csd(x, y[sl, i], fs, i, min_coherence=min_coherence)
        if grid is not None:  # paired by sample: the stamps' mean latency is a pure delay exp(-i w L)
            fr.h = fr.h * np.exp(-2j * np.pi * fr.f_hz * float(np.mean(data.t_s[sl] - grid[sl])))
        dc = fits.get(i).scale_factor if fits.get(i) is not None else None
        dyn.bandwidth_and_delay(fr, dc)
        frs.append((fr, f"{sl.start / fs:.1f}-{sl.stop / fs:.1f} s"))
    return frs, sine_fits


def _amplitude(t_s, x, f_hz) -> complex:
    """Complex amplitude of ``x`` at ``f_hz`` (LS on cos, sin, 1)."""
    w = 2 * np.pi * f_hz
    A = np.column_stack([np.cos(w * t_s), np.sin(w * t_s), np.ones_like(t_s)])
    c, *_ = np.linalg.lstsq(A, x, rcond=None)
    return complex(c[0], -c[1])


def _ensemble_responses(fs: float, ens: dict):
    """Bandwidth and group delay (1 sigma) of the 2nd-order + dead-time fit to each averaged step.

    Returns ``([(FrequencyResponse, source)], [unresolved entry dict])``.
    """
    frs, unresolved = [], []
    for i, e in ens.items():
        ft = e.fit
        src = f"mean of {e.n_steps} steps, SNR {e.snr:.3g}"
        if not ft.get("resolved"):
            unresolved.append({"axis": _AX[i], "method": "step ensemble, 2nd order + dead time fit", "source": src,
                               "bandwidth_hz": None, "group_delay_s": None, "snr": e.snr, "reason": ft["reason"]})
            continue
        f = np.linspace(0.0, fs / 2, 2001)
        wn = 2 * np.pi * ft["fn_hz"]
        s_ = 2j * np.pi * f
        h = wn**2 / (s_**2 + 2 * ft["zeta"] * wn * s_ + wn**2) * np.exp(-s_ * ft["dead_time_s"])
        fr = dyn.FrequencyResponse(i, "step ensemble, 2nd order + dead time fit", f, h, None, f > 0,
                                   bandwidth_hz=ft["values"]["bandwidth_hz"],
                                   group_delay_s=ft["values"]["group_delay_s"], dc_gain=1.0)
        fr.sigma = {"bandwidth_sigma_hz": ft["sigma"]["bandwidth_hz"],
                    "group_delay_sigma_s": ft["sigma"]["group_delay_s"], "snr": e.snr}
        frs.append((fr, src))
    return frs, unresolved


def _frequency_part(res: dict, plot: dict, data: RunData, sfr, ens: dict, min_coherence: float) -> None:
    """Frequency responses into ``res`` and ``plot``: from a varying reference, else from the step ensembles.

    The reference "keeps changing" where no hold is long enough to give a settled segment (the
    settling margin plus the minimum averaging window): the stretches the fit left out.
    """
    sine_fits, unresolved = [], []
    hold_n = settling.margin_samples(res["segments"]["settle_s"], data.fs_hz) + sfr.window_n - 1
    stretches = dyn.varying_stretches(data.reference, data.fs_hz, min_s=1.0, hold_s=hold_n / data.fs_hz)
    if stretches:
        sl = max(stretches, key=lambda s: s.stop - s.start)
        frs, sine_fits = _varying_reference_responses(data, sfr.fits, sl, min_coherence, sfr.noise)
    else:
        frs, unresolved = _ensemble_responses(data.fs_hz, ens)
    if sine_fits:
        res["sine_fits"] = sine_fits
    res["frequency_response"] = [dict(fr.summary(), source=src, **getattr(fr, "sigma", {})) for fr, src in frs]
    res["frequency_response"] += unresolved
    plot["frequency_response"] = [dict(fr.summary(), axis_index=fr.axis, f_hz=fr.f_hz, h_re=fr.h.real,
                                       h_im=fr.h.imag, valid=fr.valid) for fr, _ in frs]


def _noise_part(res: dict, plot: dict, data: RunData, segs) -> None:
    """Allan deviation and noise terms of the noise stretch into ``res`` and ``plot``."""
    fs, axes = data.fs_hz, data.axes
    sl, how = _noise_slice(data, segs)
    y = data.rate[sl]
    res["noise"] = {"source": how, "samples": int(y.shape[0]), "duration_s": y.shape[0] / fs}
    if y.shape[0] < 16:
        return
    _, allan = allan_analysis(y - y.mean(axis=0), fs, axes)
    res["noise"]["axes"] = {_AX[i]: {k: v for k, v in a.items() if k not in ("taus_s", "adev", "ci_low", "ci_high")}
                            for i, a in allan.items()}
    res["noise"]["std_rad_s"] = {_AX[i]: float(y[:, i].std()) for i in axes}
    res["allan_deviation"] = {_AX[i]: {"taus_s": a["taus_s"], "adev_rad_s": a["adev"], "ci_low": a["ci_low"],
                                       "ci_high": a["ci_high"]} for i, a in allan.items()}
    plot["allan"] = allan
    if "noise_model" not in res:  # no reference: the block means of the gap-free stretch
        seg = [Segment(sl.start, sl.stop, sl.start, (0.0, 0.0, 0.0))]
        models = {i: estimate_segment_noise(data.rate, seg, i, fs) for i in axes}
        res["noise_model"] = {_AX[i]: (m.as_dict() if m is not None else None) for i, m in models.items()}
    if y.shape[0] / fs < 30:
        res["notes"].append(f"noise record only {y.shape[0] / fs:.1f} s: bias instability and rate random walk "
                            "need minutes to hours")


def analyze_data(data: RunData, settle_s: float | None = None, min_coherence: float = 0.9) -> dict:
    """The analysis of a loaded run (see the module doc).

    Parameters
    ----------
    data : RunData
        Rates (rad/s) at ``data.fs_hz`` (Hz), with an optional reference.
    settle_s : float, optional
        Settling margin dropped at the start of each constant reference segment (s); default automatic.
    min_coherence : float
        Lowest coherence of a cross-spectral frequency-response point that is kept (0..1).

    Returns
    -------
    dict
        The report (SI, keys carry units): header, ``scale_factor``, ``step_response``, ``steps``,
        ``frequency_response`` (with a reference), ``noise``, ``allan_deviation``, ``timing``
        (:mod:`gyro_sim.analysis.timing`), ``notes``; plot payloads under ``_plot``.
    """
    res = _run_summary(data)
    plot: dict = {}
    segs = []
    if data.reference is not None:
        sfr = _scale_factor_part(res, data, settle_s)
        segs = sfr.segments
        ens = _step_part(res, plot, data, segs)
        _frequency_part(res, plot, data, sfr, ens, min_coherence)
        plot["fits"] = {i: (sfr.fits[i].as_dict() if sfr.fits.get(i) is not None else None) for i in data.axes}
    else:
        res["notes"].append("no reference topic (/gyro_sim/true_rate or /angular_rate_cmd): "
                            "scale factor, nonlinearity and dynamics not computed")
    _noise_part(res, plot, data, segs)
    env = environment_fit(data, res.get("segments", {}).get("settle_s", 0.5))
    if env is not None:  # the run carries temperature or acceleration
        plot["environment"] = env.pop("_plot")
        res["environment"] = env
    if data.timing is not None:
        res["timing"] = analyze_timing(data.timing)
    acc = accel_section(data)  # the Imu carries a known linear acceleration (gyro_sim.analysis.accel_report)
    if acc is not None:
        res["accelerometer"] = acc
    res["_plot"] = plot
    return res


def _fmt(v, spec=".4g", none="-"):
    return none if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, spec)


def _term(t, scale, unit):
    if not t:
        return "not resolved"
    lo = t.get("ci_low")
    hi = t.get("ci_high")
    ci = f" [{lo * scale:.3g}, {hi * scale:.3g}]" if lo is not None and hi is not None else ""
    return f"{t['value'] * scale:.4g}{ci} {unit}"


def _pm(v, sig, scale, spec):
    if v is None:
        return "-"
    return format(v * scale, spec) + (f" +- {sig * scale:.2g}" if sig is not None else "")


_METRICS = (("delay_s", 1e3, ".3g"), ("rise_time_s", 1e3, ".3g"), ("settling_time_s", 1e3, ".3g"),
            ("overshoot_pct", 1.0, ".2g"))


def _step_section(res: dict) -> list:
    from gyro_sim.analysis.dynamics_id import FIT_REL_SIGMA_MAX, SNR_MIN

    L = ["", "## Step response", "",
         "Ensemble average per axis: every step normalised by its measured amplitude, aligned on the command edge "
         "and averaged with weights amplitude^2; SNR = sqrt(sum amplitude^2) / sigma, sigma the per-sample output "
         "noise of the settled segments (for n equal steps A sqrt(n) / sigma). A metric is given only when the "
         f"SNR resolves it: delay 50 % needs SNR >= {SNR_MIN['delay']:g} (timing error ~1.25 rise/SNR), "
         f"rise 10-90 % >= {SNR_MIN['rise']:g} (~1.8/SNR relative), overshoot >= {SNR_MIN['overshoot']:g} "
         f"(noise <= 5 % of the step), 2 % settling >= {SNR_MIN['settling']:g} (3 sigma inside the band); the "
         f"2nd-order + dead-time fit needs SNR >= {SNR_MIN['bandwidth']:g} (where its linearised uncertainty "
         f"holds) and a bandwidth uncertainty <= {100 * FIT_REL_SIGMA_MAX:g} %. Fit values are +- 1 sigma "
         "(sandwich covariance with the measured noise autocovariance).", "",
         "| axis | steps | SNR | source | delay 50 % (ms) | rise 10-90 % (ms) | settling 2 % (ms) | overshoot (%) |",
         "|---|---|---|---|---|---|---|---|"]
    for e in res.get("step_response", []):
        cells = []
        for k, sc, sp in _METRICS:
            m = e["metrics"][k]
            cells.append(format(m["value"] * sc, sp) if m["resolved"] else (m["reason"] or "-"))
        L.append(f"| {e['axis']} | {e['n_steps']} | {e['snr']:.3g} | ensemble mean | " + " | ".join(cells) + " |")
        ft = e["fit"]
        if ft.get("resolved"):
            cells = [_pm(ft["values"][k], ft["sigma"][k], sc, sp) for k, sc, sp in _METRICS]
            L.append(f"| {e['axis']} | {e['n_steps']} | {e['snr']:.3g} | fit: fn {ft['fn_hz']:.4g} Hz, zeta "
                     f"{ft['zeta']:.3g}, dead time {ft['dead_time_s'] * 1e3:.3g} ms | " + " | ".join(cells) + " |")
        else:
            L.append(f"| {e['axis']} | {e['n_steps']} | {e['snr']:.3g} | fit | {ft['reason']} | | | |")
    if res.get("steps"):
        L += ["", f"Single steps with their own SNR >= {SNR_MIN['delay']:g} (same per-metric thresholds):", "",
              "| axis | step (deg/s) | SNR | delay 50 % (ms) | rise 10-90 % (ms) | settling 2 % (ms) | overshoot (%) |",
              "|---|---|---|---|---|---|---|"]
        for s in res["steps"]:
            L.append(f"| {s['axis']} | {math.degrees(s['from_rad_s']):.4g} -> {math.degrees(s['to_rad_s']):.4g} | "
                     f"{s['snr']:.3g} | "
                     f"{_fmt(s['delay_s'] and s['delay_s'] * 1e3, '.3g', 'n/r')} | "
                     f"{_fmt(s['rise_time_s'] and s['rise_time_s'] * 1e3, '.3g', 'n/r')} | "
                     f"{_fmt(s['settling_time_s'] and s['settling_time_s'] * 1e3, '.3g', 'n/r')} | "
                     f"{_fmt(s['overshoot_pct'], '.2g', 'n/r')} |")
    if res.get("steps_dropped"):
        L += ["", f"{res['steps_dropped']} single step(s) with SNR < {SNR_MIN['delay']:g} left out of the single-step "
              "table (n/r: not resolved at that step's SNR)."]
    return L


def _figure(value, floor, resolved, spec: str = ".3g") -> str:
    """A nonlinearity/asymmetry/cross-axis cell: the value above its noise floor, else "not resolved"."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    if floor is None:
        return f"{format(value, spec)} (no noise floor)"
    if not resolved:
        return f"not resolved (noise floor {format(floor, spec)})"
    return f"{format(value, spec)} (noise floor {format(floor, spec)})"


def _sf_section(res: dict) -> list:
    """The scale-factor section: segments used and left out, then the table (deg/h, %)."""
    seg = res["segments"]
    L = ["", "## Scale factor and bias (least squares over settled segments)", "",
         f"{seg['count']} settled segments, settling margin {seg['settle_s'] * 1e3:.3g} ms ({seg['settle_rule']}); "
         f"minimum averaging window {seg['min_averaging_s'] * 1e3:.3g} ms."]
    used = seg.get("margin_used_s")
    if seg.get("transient_bound") and used and used[1] > seg["settle_s"] + 1e-9:
        L.append(f"Where the transient bound of the reference history stayed above {seg['transient_kappa']:g} x the "
                 f"noise sigma (large steps), the margin was longer: {used[0] * 1e3:.3g}-{used[1] * 1e3:.3g} ms.")
    for ex in seg["excluded"].values():
        if ex["count"]:
            L.append(f"Left out: {ex['count']} segment(s), {ex['duration_s']:.3g} s: {ex['reason']}.")
    L += ["", "Intervals 95 % (Student t on the noise model's degrees of freedom); nonlinearity, asymmetry and "
          f"cross-axis terms only above the level the noise alone exceeds with probability {FLOOR_ALPHA:.2g} "
          "(0.1 % for the whole table).", "",
          "| axis | scale factor (95 %) | bias (deg/h, 95 %) | nonlinearity (% FS) | FS (deg/s) | asymmetry (%) | "
          "cross-axis (%) |", "|---|---|---|---|---|---|---|"]
    for ax, f in res["scale_factor"].items():
        if f is None:
            L.append(f"| {ax} | not exercised | | | | | |")
            continue
        cross = ", ".join(f"{k}: " + _figure(100 * v, None if f["cross_axis_floor"].get(k) is None else
                                             100 * f["cross_axis_floor"][k], f["cross_axis_resolved"].get(k))
                          for k, v in f["cross_axis"].items() if v is not None) or "-"
        ci = f["scale_factor_ci95"]
        sf = f"{f['scale_factor']:.5g}" + (f" +- {ci:.2g}" if ci is not None else "")
        bci = f["bias_ci95_rad_s"]
        bias = f"{f['bias_rad_s'] * RAD_S_TO_DEG_H:.4g}" + ("" if bci is None else f" +- {bci * RAD_S_TO_DEG_H:.2g}")
        L.append(f"| {ax} | {sf} | {bias} | "
                 f"{_figure(f['nonlinearity_pct_fs'], f['nonlinearity_floor_pct_fs'], f['nonlinearity_resolved'])} | "
                 f"{math.degrees(f['full_scale_rad_s']):.4g} | "
                 f"{_figure(f['asymmetry_pct'], f['asymmetry_floor_pct'], f['asymmetry_resolved'])} | {cross} |")
    return L


def _arw_lines(res: dict) -> list:
    """The angle random walk of the noise model (block means), 95 %, in deg/sqrt(h)."""
    nm = {k: v for k, v in (res.get("noise_model") or {}).items() if v}
    if not nm:
        return []
    k = math.degrees(1) * 60
    src = "the settled segments" if res.get("segments") else "the gap-free stretch"
    L = ["", f"Angle random walk from the block means of {src} (95 %):", ""]
    for ax, m in nm.items():
        L.append(f"- {ax}: N = {m['arw_rad_s_rthz'] * k:.4g} [{m['ci_low'] * k:.4g}, {m['ci_high'] * k:.4g}] "
                 f"deg/sqrt(h) = {m['arw_rad_s_rthz']:.4g} rad/s/sqrt(Hz) ({m['blocks']} blocks of "
                 f"{m['block_s'] * 1e3:.3g} ms, {m['dof']} degrees of freedom)")
    return L


def render_summary(res: dict, plots: dict) -> str:
    """The short report ``gyro-sim analyze --summary`` prints: the scale-factor table, the ARW, the plots."""
    L = [f"gyro-sim analyze: {res['file']} ({res['samples']} samples, {res['duration_s']:.1f} s at "
         f"{res['sample_rate_hz']:.4g} Hz)"]
    if res.get("scale_factor"):
        L += _sf_section(res)
    L += _arw_lines(res)
    pngs = [v for k, v in plots.items() if v and str(v).endswith(".png")]
    if pngs:
        L += ["", f"Plots in {os.path.dirname(pngs[0])}/: " + ", ".join(os.path.basename(v) for v in pngs)]
    if plots.get("report_md"):
        L.append(f"Full report: {plots['report_md']}")
    return "\n".join(L) + "\n"


def render_markdown(res: dict, plots: dict) -> str:
    """The Markdown report: rates in deg/s, deg/h and deg/sqrt(h), times in ms (``res`` stays SI).

    Parameters
    ----------
    res : dict
        :func:`analyze_data` report without ``_plot``.
    plots : dict
        ``{name: path}`` of the PNGs linked at the end.
    """
    L = [f"# gyro-sim analysis: `{os.path.basename(res['file'])}`", ""]
    L += [f"- IMU topic `{res['imu_topic']}`, {res['samples']} samples, {res['duration_s']:.3f} s at "
          f"{res['sample_rate_hz']:.4g} Hz, axes {', '.join(res['axes'])}",
          f"- reference: `{res['reference_topic']}`" if res["reference_topic"] else "- reference: none",
          f"- file complete: {'yes' if res['complete'] else '**NO**'}"]
    if not res["complete"]:
        L.append(f"- reader: {res['read_report'].get('description')}")
    if res["notes"]:
        L += ["", "## Notes", ""] + [f"- {n}" for n in res["notes"]]
    if res.get("scale_factor"):
        L += _sf_section(res)
    nz = res.get("noise", {})
    if nz.get("axes"):
        L += ["", "## Noise (overlapping Allan deviation, 68 % confidence intervals)", "",
              f"Source: {nz['source']}, {nz['duration_s']:.1f} s.", "",
              "| axis | ARW N (deg/sqrt(h)) | bias instability B (deg/h) | RRW K (deg/h/sqrt(h)) | "
              "N (rad/s/sqrt(Hz)) |", "|---|---|---|---|---|"]
        for ax, a in nz["axes"].items():
            L.append(f"| {ax} | {_term(a['arw_rad_s_rthz'], math.degrees(1) * 60, '')} | "
                     f"{_term(a['bias_instability_rad_s'], RAD_S_TO_DEG_H, '')} | "
                     f"{_term(a['rrw_rad_s_rts'], RAD_S_TO_DEG_H * 60, '')} | "
                     f"{_term(a['arw_rad_s_rthz'], 1.0, '')} |")
    L += _arw_lines(res)
    if res.get("step_response") or res.get("steps"):
        L += _step_section(res)
    L += _frequency_section(res)
    if res.get("environment"):
        L += _environment_section(res["environment"])
    if res.get("timing"):
        L += render_timing_markdown(res["timing"])
    if res.get("accelerometer"):
        L += render_accel_markdown(res["accelerometer"])
    if plots:
        L += ["", "## Plots", ""] + [f"![{k}]({os.path.basename(v)})" for k, v in plots.items() if v]
    L.append("")
    return "\n".join(L)


def _environment_section(env: dict) -> list:
    """Bias and scale factor against temperature, and the g-sensitivity (95 % intervals)."""
    tr = env.get("temperature_range_k")
    L = ["", "## Temperature and acceleration (95 % intervals, block-clustered, "
         f"{env['block_s'] * 1e3:.0f} ms blocks)", ""]
    if tr:
        L.append(f"Device temperature {tr[0]:.2f} .. {tr[1]:.2f} K.")
    L += ["", "| axis | bias TC (deg/h/K) | scale-factor TC (ppm/K) | g-sensitivity (deg/h per m/s^2: x, y, z) |",
          "|---|---|---|---|"]

    def pm(v, scale, spec=".4g"):
        return v if isinstance(v, str) else f"{v[0] * scale:{spec}} +- {v[1] * scale:.2g}"

    for ax, a in env["axes"].items():
        if "note" in a:
            L.append(f"| {ax} | {a['note']} | | |")
            continue
        g = a["g_sensitivity_rad_s_per_m_s2"]
        gs = g if isinstance(g, str) else ", ".join(pm(g[c], RAD_S_TO_DEG_H) for c in "xyz")
        L.append(f"| {ax} | {pm(a['bias_tc_rad_s_per_k'], RAD_S_TO_DEG_H)} | "
                 f"{pm(a['scale_factor_tc_per_k'], 1e6)} | {gs} |")
    return L


def _frequency_section(res: dict) -> list:
    L = []
    if res.get("frequency_response"):
        L += ["", "## Frequency response", "", "| axis | method | source | -3 dB bandwidth (Hz) | group delay (ms) |",
              "|---|---|---|---|---|"]
        for f in res["frequency_response"]:
            if f.get("reason"):
                L.append(f"| {f['axis']} | {f['method']} | {f['source']} | {f['reason']} | {f['reason']} |")
                continue
            L.append(f"| {f['axis']} | {f['method']} | {f['source']} | "
                     f"{_pm(f['bandwidth_hz'], f.get('bandwidth_sigma_hz'), 1.0, '.4g')} | "
                     f"{_pm(f['group_delay_s'], f.get('group_delay_sigma_s'), 1e3, '.3g')} |")
    if res.get("sine_fits"):
        L += ["", "Sine fits over the streamed reference (gain +- 1 sigma): " + "; ".join(
            f"axis {s['axis']} at {s['f_hz']:.3g} Hz ({s['source']}): gain "
            f"{_pm(s['gain'], s.get('gain_sigma'), 1.0, '.4g')}, phase {s['phase_deg']:.3g} deg"
            for s in res["sine_fits"])]
    return L


def write_report(res: dict, out_dir, make_plots: bool = True) -> dict:
    """Write ``report.json``, ``report.md`` and the PNGs of an analysis.

    Parameters
    ----------
    res : dict
        :func:`analyze_data` report (plot payloads under ``_plot``, left out of the JSON).
    out_dir : path-like
        Output directory (made if needed).
    make_plots : bool
        Write the PNGs.

    Returns
    -------
    dict
        ``{name: path}`` of the files written.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    plot = res.get("_plot", {})
    paths = {}
    if make_plots:
        from gyro_sim.analysis import plots as P

        if plot.get("allan"):
            paths["allan"] = P.plot_allan(plot["allan"], out / "allan.png",
                                          title=f"Overlapping Allan deviation - {os.path.basename(res['file'])}")
        if plot.get("fits") and any(v is not None for v in plot["fits"].values()):
            paths["scale_factor"] = P.plot_scale_factor(plot["fits"], out / "scale_factor.png")
        if plot.get("steps"):
            paths["steps"] = P.plot_steps(plot["steps"], out / "steps.png")
        if plot.get("frequency_response"):
            bw = None
            meta = res.get("metadata", {})
            try:
                bw = float(np.mean(meta["figures"]["bandwidth_hz"]))
            except (KeyError, TypeError, ValueError):
                bw = None
            paths["frequency_response"] = P.plot_frequency_response(plot["frequency_response"],
                                                                    out / "frequency_response.png", model_bw_hz=bw)
        if plot.get("environment"):
            paths["temperature"] = P.plot_temperature(plot["environment"], out / "temperature.png")
        ts = plot.get("_timeseries")
        if ts is not None:
            paths["timeseries"] = P.plot_timeseries(ts[0], ts[1], ts[2], out / "timeseries.png", ref=ts[3])
    clean = {k: v for k, v in res.items() if not k.startswith("_")}
    clean["plots"] = {k: os.path.basename(v) for k, v in paths.items()}
    with open(out / "report.json", "w") as fh:
        json.dump(to_jsonable(clean), fh, indent=1)
    with open(out / "report.md", "w") as fh:
        fh.write(render_markdown(clean, paths))
    paths["report_json"] = str(out / "report.json")
    paths["report_md"] = str(out / "report.md")
    return paths


def analyze(path, imu_topic: str | None = None, reference_topic: str | None = None, out_dir=None,
            settle_s: float | None = None, make_plots: bool = True) -> dict:
    """Load and analyse an MCAP run; with ``out_dir`` write the report and plots.

    Parameters
    ----------
    path : path-like
        MCAP file: gyro_sim or any rosbag2 recording with a ``sensor_msgs/Imu`` topic (rad/s); or a
        directory or a glob of the pieces ``<base>_<k>.mcap`` of one split recording, analysed as one run
        (ordered by piece index, checked contiguous: :func:`gyro_sim.mcap.pieces.run_pieces`).
    imu_topic : str, optional
        Imu topic (default ``/imu``, else the only Imu topic).
    reference_topic : str, optional
        ``geometry_msgs/Vector3Stamped`` reference rate (rad/s); default ``/gyro_sim/true_rate``,
        else ``/angular_rate_cmd``; ``"none"`` for no reference.
    out_dir : path-like, optional
        Directory for ``report.json``, ``report.md`` and the PNGs (None: nothing written).
    settle_s : float, optional
        Settling margin dropped at the start of each constant reference segment (s); default automatic.
    make_plots : bool
        Write the PNGs (with ``out_dir``).

    Returns
    -------
    dict
        The report of :func:`analyze_data` (SI units, keys carry units), with ``outputs``
        (``{name: path}``) when ``out_dir`` is given.

    Raises
    ------
    gyro_sim.analysis.MissingTopicError
        The Imu or the requested reference topic is not in the file (the message lists its topics).

    Examples
    --------
    A 22 s synthetic run at 400 Hz (20 s rest, then +-0.5 rad/s on x for 1 s each) with a scale
    factor of 1.01 and white noise of 1 mrad/s per sample, i.e. an angle random walk of
    ``1e-3 / sqrt(400) = 5e-5`` rad/s/sqrt(Hz), written to MCAP without a device description
    and analysed. The synthetic output has no dynamics, and the step ensemble (SNR ~ 1000)
    resolves its settling: one sample.

    >>> import tempfile
    >>> from gyro_sim.runs import profiles, synth
    >>> w = profiles.step_table(400.0, [0.5], 1.0, rest_s=20.0, axes=[0])
    >>> t_s = np.arange(len(w)) / 400.0
    >>> y = 1.01 * w + 1e-3 * np.random.default_rng(0).standard_normal(w.shape)
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     res = analyze(synth.write_run_mcap(f"{tmp}/run.mcap", t_s, y, w))
    >>> res["segments"]["settle_rule"], round(res["segments"]["settle_s"], 6), res["segments"]["count"]
    ('step-ensemble 2 % settling time (no device metadata)', 0.0025, 3)
    >>> round(res["scale_factor"]["x"]["scale_factor"], 3)
    1.01
    >>> res["scale_factor"]["y"] is None  # y and z are not exercised
    True
    >>> nm = res["noise_model"]["x"]  # block means of the settled segments, 95 % interval
    >>> round(nm["arw_rad_s_rthz"] / 5e-5, 1), nm["ci_low"] < 5e-5 < nm["ci_high"]
    (1.0, True)
    """
    kw = dict(imu_topic=imu_topic, reference_topic=reference_topic, out_dir=out_dir, settle_s=settle_s,
              make_plots=make_plots)
    text = os.fspath(path)
    if os.path.isdir(text) or (set("*?[") & set(text) and not os.path.isfile(text)):  # a split run's pieces
        import tempfile

        from gyro_sim.mcap.pieces import merge_pieces, run_pieces

        pieces = run_pieces(text)
        if len(pieces) > 1:
            with tempfile.TemporaryDirectory(prefix="gyro_sim_pieces_") as tmp:
                base = pieces[0].name.rsplit("_", 1)[0]  # <base>_0.mcap
                counts: list = []
                merged = merge_pieces(pieces, Path(tmp) / f"{base}.mcap", counts=counts)
                return _analyze_file(merged, pieces=(pieces, counts), **kw)
        text = str(pieces[0])
    return _analyze_file(text, **kw)


def _analyze_file(path, imu_topic, reference_topic, out_dir, settle_s, make_plots, pieces=None) -> dict:
    """:func:`analyze` of one file (``pieces``: the split recording's files it was merged from, in order,
    and their ``{topic: messages}`` counts; a piece without IMU samples is named in a note)."""
    data = load_run(path, imu_topic, reference_topic)
    if pieces:
        from gyro_sim.mcap.pieces import pieces_without

        pieces, counts = pieces
        data.notes.insert(0, f"one run of {len(pieces)} pieces ({pieces[0].name} .. {pieces[-1].name}), "
                             "read in index order")
        note = pieces_without(pieces, counts, data.imu_topic)
        if note:
            data.notes.insert(1, note)
    res = analyze_data(data, settle_s=settle_s)
    if pieces:  # the run as the user knows it, not the merged copy (deleted after the analysis)
        res["pieces"] = [str(p) for p in pieces]
        res["file"] = str(pieces[0].parent / (pieces[0].name.rsplit("_", 1)[0] + "_*.mcap"))
    res["_plot"]["_timeseries"] = (data.t_s, data.rate, data.axes, data.reference)
    if out_dir is not None:
        res["outputs"] = write_report(res, out_dir, make_plots=make_plots)
    return res
