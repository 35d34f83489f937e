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
  (:mod:`gyro_sim.analysis.scale_factor`); the settling margin is
  ``settle_s`` or, by default, 1.5x the longest resolved 2 % settling time of
  the step ensembles (measured, else fitted; at least 20 ms, at most half
  the median segment).
* Noise: without a reference, the longest gap-free stretch; with one, the
  longest settled constant-reference segment within a gap-free stretch
  (a rest period), its mean removed.
* Dynamics: steps between consecutive settled segments, averaged per axis
  (:func:`gyro_sim.analysis.dynamics_id.step_ensemble`, SNR-gated metrics);
  single steps are listed only when their own SNR >= 5. The frequency
  response from the longest stretch where the reference keeps changing
  (chirp, random), else the bandwidth and group delay (+- 1 sigma) of the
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
from gyro_sim.analysis.allan import allan_analysis
from gyro_sim.analysis.loading import RunData, load_run, longest_uniform_stretch
from gyro_sim.analysis.scale_factor import detect_segments, fit_scale_factors
from gyro_sim.analysis.timing import analyze_timing, render_timing_markdown
from gyro_sim.jsonable import to_jsonable

__all__ = ["analyze", "analyze_data", "write_report", "render_markdown"]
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
    """2 % settling time (s) of each axis's step ensemble: measured where resolved, else fitted."""
    times = []
    for i in data.axes:
        e = dyn.step_ensemble(data.t_s, data.rate, segments, data.fs_hz, i, data.reference_per_sample,
                              data.reference_t_s)
        if e is None:
            continue
        if e.metrics["settling_time_s"]["resolved"]:
            times.append(e.metrics["settling_time_s"]["value"])
        elif e.fit.get("resolved") and e.fit["values"].get("settling_time_s") is not None:
            times.append(e.fit["values"]["settling_time_s"])
    return times


def _settling_margin(data: RunData, settle_s: float | None) -> tuple[float, str, float]:
    """``(settle_s, rule, median segment length s)``: the margin dropped at the start of each segment."""
    fs = data.fs_hz
    seg0 = detect_segments(data.reference, fs, settle_s=0.0, min_settled_s=0.0)
    med = float(np.median([(s.stop - s.start) / fs for s in seg0])) if seg0 else 0.0
    if settle_s is not None:
        return float(settle_s), "given", med
    pass1 = min(0.2, 0.3 * med) if med else 0.1
    times = _ensemble_settling_times(data, detect_segments(data.reference, fs, settle_s=pass1, min_settled_s=0.02))
    settle = pass1 if not times else float(np.clip(1.5 * max(times), 0.02, max(0.02, 0.5 * med)))
    how = ("auto: 1.5 x longest 2 % settling time (step ensemble)" if times else
           "auto: no settling time resolved")
    return settle, how, med


def _scale_factor_part(res: dict, data: RunData, settle_s: float | None):
    """Settled segments and the scale-factor fits into ``res``; returns ``(segments, fits)``."""
    settle, how, med = _settling_margin(data, settle_s)
    segs, fits = fit_scale_factors(data.reference, data.rate, data.fs_hz, data.axes, settle_s=settle,
                                   min_settled_s=0.02)
    res["segments"] = {"count": len(segs), "settle_s": settle, "settle_rule": how, "median_segment_s": med}
    sf = {}
    for i in data.axes:
        f = fits.get(i)
        sf[_AX[i]] = f.as_dict() if f is not None else None
    res["scale_factor"] = sf
    if not any(v is not None for v in sf.values()):
        res["notes"].append("no scale-factor fit: the reference has fewer than two settled constant "
                            "segments with different rates on any axis")
    return segs, fits


def _step_part(res: dict, plot: dict, data: RunData, segs) -> dict:
    """Step ensembles and single steps into ``res`` and ``plot``; returns the ensembles by axis."""
    fs, y = data.fs_hz, data.rate
    steps = dyn.step_metrics(data.t_s, y, segs, fs, data.axes, data.reference_per_sample, data.reference_t_s)
    ens = {}
    for i in data.axes:
        e = dyn.step_ensemble(data.t_s, y, segs, fs, i, data.reference_per_sample, data.reference_t_s)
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


def _varying_reference_responses(data: RunData, fits: dict, sl: slice, min_coherence: float):
    """Cross-spectral responses over the varying stretch ``sl`` (a sine fit for a tonal reference).

    Returns ``([(FrequencyResponse, source)], [sine fit dict])``.
    """
    fs, ref, y = data.fs_hz, data.reference, data.rate
    frs, sine_fits = [], []
    for i in data.axes:
        x = ref[sl, i]
        if np.ptp(x) <= 0:
            continue
        fr = dyn.frequency_response_csd(x, y[sl, i], fs, i, min_coherence=min_coherence)
        # tonal reference (single sine): one gain/phase point by sine fit
        _, pxx = dyn.signal.welch(x - x.mean(), fs=fs, nperseg=min(len(x), 1024))
        if pxx.max() > 0.8 * pxx.sum():
            f0 = float(np.fft.rfftfreq(len(x), 1 / fs)[np.argmax(np.abs(np.fft.rfft(x - x.mean())))])
            g = dyn.sine_fit(data.t_s[sl], x, y[sl, i], f0)
            sine_fits.append({"axis": _AX[i], "f_hz": f0, "gain": float(abs(g)),
                              "phase_deg": float(np.degrees(np.angle(g))),
                              "delay_s": float(-np.angle(g) / (2 * np.pi * f0))})
            continue
        dc = fits.get(i).scale_factor if fits.get(i) is not None else None
        dyn.bandwidth_and_delay(fr, dc)
        frs.append((fr, f"{sl.start / fs:.1f}-{sl.stop / fs:.1f} s"))
    return frs, sine_fits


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


def _frequency_part(res: dict, plot: dict, data: RunData, fits: dict, ens: dict, min_coherence: float) -> None:
    """Frequency responses into ``res`` and ``plot``: from a varying reference, else from the step ensembles."""
    sine_fits, unresolved = [], []
    stretches = dyn.varying_stretches(data.reference, data.fs_hz, min_s=1.0)
    if stretches:
        sl = max(stretches, key=lambda s: s.stop - s.start)
        frs, sine_fits = _varying_reference_responses(data, fits, sl, min_coherence)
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
        segs, fits = _scale_factor_part(res, data, settle_s)
        ens = _step_part(res, plot, data, segs)
        _frequency_part(res, plot, data, fits, ens, min_coherence)
        plot["fits"] = {i: (fits[i].as_dict() if fits.get(i) is not None else None) for i in data.axes}
    else:
        res["notes"].append("no reference topic (/gyro_sim/true_rate or /angular_rate_cmd): "
                            "scale factor, nonlinearity and dynamics not computed")
    _noise_part(res, plot, data, segs)
    if data.timing is not None:
        res["timing"] = analyze_timing(data.timing)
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
    sf = res.get("scale_factor")
    if sf:
        L += ["", "## Scale factor and bias (least squares over settled segments)", "",
              f"{res['segments']['count']} segments, settling margin {res['segments']['settle_s'] * 1e3:.0f} ms "
              f"({res['segments']['settle_rule']}).", "",
              "| axis | scale factor | 95 % | bias (deg/h) | nonlinearity (% FS) | FS (deg/s) | asymmetry (%) | "
              "cross-axis (%) |", "|---|---|---|---|---|---|---|---|"]
        for ax, f in sf.items():
            if f is None:
                L.append(f"| {ax} | not exercised | | | | | | |")
                continue
            cross = ", ".join(f"{k}: {100 * v:.3g}" for k, v in f["cross_axis"].items() if v is not None) or "-"
            L.append(f"| {ax} | {f['scale_factor']:.6g} | {_fmt(f['scale_factor_ci95'], '.2g')} | "
                     f"{f['bias_rad_s'] * RAD_S_TO_DEG_H:.4g} | {f['nonlinearity_pct_fs']:.3g} | "
                     f"{math.degrees(f['full_scale_rad_s']):.4g} | {_fmt(f['asymmetry_pct'], '.3g')} | {cross} |")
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
    if res.get("step_response") or res.get("steps"):
        L += _step_section(res)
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
        L += ["", "Sine fits: " + "; ".join(f"axis {s['axis']} at {s['f_hz']:.3g} Hz: gain {s['gain']:.4g}, "
                                            f"phase {s['phase_deg']:.3g} deg" for s in res["sine_fits"])]
    if res.get("timing"):
        L += render_timing_markdown(res["timing"])
    if plots:
        L += ["", "## Plots", ""] + [f"![{k}]({os.path.basename(v)})" for k, v in plots.items() if v]
    L.append("")
    return "\n".join(L)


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
        MCAP file: gyro_sim or any rosbag2 recording with a ``sensor_msgs/Imu`` topic (rad/s).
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
    A 2 s synthetic run at 400 Hz (1 s rest, then +-0.5 rad/s on x for 0.5 s each) with a
    scale factor of 1.01 and white noise of 1 mrad/s per sample, i.e. an angle random walk of
    ``1e-3 / sqrt(400) = 5e-5`` rad/s/sqrt(Hz), written to MCAP and analysed:

    >>> import tempfile
    >>> from gyro_sim.runs import profiles, synth
    >>> w = profiles.step_table(400.0, [0.5], 0.5, rest_s=1.0, axes=[0])
    >>> t_s = np.arange(len(w)) / 400.0
    >>> y = 1.01 * w + 1e-3 * np.random.default_rng(0).standard_normal(w.shape)
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     res = analyze(synth.write_run_mcap(f"{tmp}/run.mcap", t_s, y, w))
    >>> round(res["scale_factor"]["x"]["scale_factor"], 3)
    1.01
    >>> res["scale_factor"]["y"] is None  # y and z are not exercised
    True
    >>> round(res["noise"]["axes"]["x"]["arw_rad_s_rthz"]["value"] / 5e-5, 1)
    1.0
    """
    data = load_run(path, imu_topic, reference_topic)
    res = analyze_data(data, settle_s=settle_s)
    res["_plot"]["_timeseries"] = (data.t_s, data.rate, data.axes, data.reference)
    if out_dir is not None:
        res["outputs"] = write_report(res, out_dir, make_plots=make_plots)
    return res
