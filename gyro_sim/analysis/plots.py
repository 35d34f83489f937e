"""PNG figures of an analysis and a sweep (matplotlib, Agg backend).

Rates are shown in deg/s (time series, scale factor) and Allan deviations in
deg/h, the units a gyro datasheet uses; the JSON report keeps SI.
"""
from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["plot_allan", "plot_scale_factor", "plot_frequency_response", "plot_steps", "plot_timeseries",
           "plot_sweep_metrics", "plot_ranking", "plot_temperature", "plot_fig3", "plot_q_scaling", "RAD_S_TO_DEG_H",
           "ARW_TO_DEG_RTH",
           "RRW_TO_DEG_H_RTH"]

RAD_S_TO_DEG_H = math.degrees(1.0) * 3600.0
ARW_TO_DEG_RTH = math.degrees(1.0) * 60.0
RRW_TO_DEG_H_RTH = math.degrees(1.0) * 3600.0 * 60.0
AXIS_COLORS = {0: "#1f77b4", 1: "#2ca02c", 2: "#d62728"}
AXIS_NAMES = "xyz"

plt.rcParams.update({"axes.grid": True, "grid.alpha": 0.3, "grid.linestyle": "-", "axes.spines.top": False,
                     "axes.spines.right": False, "font.size": 9.5, "axes.titlesize": 10.5, "legend.fontsize": 8.5,
                     "legend.frameon": False, "figure.dpi": 110, "savefig.dpi": 130, "savefig.bbox": "tight"})


def _save(fig, path):
    fig.savefig(path)
    plt.close(fig)
    return str(path)


def plot_allan(allan: dict, path, title: str = "Overlapping Allan deviation"):
    """One panel per axis: ADEV (deg/h) with 1-sigma band, slope guides and read-off points."""
    axes = sorted(allan)
    fig, axs = plt.subplots(1, len(axes), figsize=(5.2 * len(axes), 4.4), squeeze=False, sharey=True)
    for ax, i in zip(axs[0], axes, strict=False):
        a = allan[i]
        t = np.asarray(a["taus_s"])
        ad = np.asarray(a["adev"]) * RAD_S_TO_DEG_H
        c = AXIS_COLORS.get(i, "k")
        ax.fill_between(t, np.asarray(a["ci_low"]) * RAD_S_TO_DEG_H, np.asarray(a["ci_high"]) * RAD_S_TO_DEG_H,
                        color=c, alpha=0.18, lw=0, label="68 % confidence")
        ax.loglog(t, ad, "-", color=c, lw=1.8, label=f"axis {AXIS_NAMES[i]}")
        tt = np.logspace(np.log10(t[0]), np.log10(t[-1]), 50)
        guide = dict(lw=1.0, ls="--", alpha=0.85)
        texts = []
        n = a.get("arw_rad_s_rthz")
        if n:
            ax.loglog(tt, n["value"] / np.sqrt(tt) * RAD_S_TO_DEG_H, color="0.35", **guide, label="slope -1/2 (ARW)")
            y1 = n["value"] * RAD_S_TO_DEG_H
            ax.plot([1.0], [y1], "o", mfc="white", mec="0.2", ms=7, zorder=5)
            texts.append(f"N = {n['value'] * ARW_TO_DEG_RTH:.3g} deg/sqrt(h)  (tau = 1 s)")
            ax.annotate("N", (1.0, y1), xytext=(6, 6), textcoords="offset points", fontsize=9, weight="bold")
        b = a.get("bias_instability_rad_s")
        if b:
            fl = 0.6643 * b["value"] * RAD_S_TO_DEG_H
            ax.axhline(fl, color="#9467bd", **guide, label="slope 0 (0.664 B)")
            ax.plot([b["read_at_tau_s"]], [fl], "s", mfc="white", mec="#9467bd", ms=7, zorder=5)
            ax.annotate("B", (b["read_at_tau_s"], fl), xytext=(6, -12), textcoords="offset points", fontsize=9,
                        weight="bold", color="#9467bd")
            texts.append(f"B = {b['value'] * RAD_S_TO_DEG_H:.3g} deg/h  (floor at {b['read_at_tau_s']:.3g} s / 0.664)")
        k = a.get("rrw_rad_s_rts")
        if k:
            ax.loglog(tt, k["value"] * np.sqrt(tt / 3.0) * RAD_S_TO_DEG_H, color="#ff7f0e", **guide,
                      label="slope +1/2 (RRW)")
            y3 = k["value"] * RAD_S_TO_DEG_H
            ax.plot([3.0], [y3], "^", mfc="white", mec="#ff7f0e", ms=7, zorder=5)
            ax.annotate("K", (3.0, y3), xytext=(6, -12), textcoords="offset points", fontsize=9, weight="bold",
                        color="#ff7f0e")
            texts.append(f"K = {k['value'] * RRW_TO_DEG_H_RTH:.3g} deg/h/sqrt(h)  (tau = 3 s)")
        lo, hi = np.nanmin(ad[ad > 0]) if np.any(ad > 0) else 1e-3, np.nanmax(ad) if np.any(ad > 0) else 1.0
        ax.set_ylim(lo / 3, hi * 3)
        ax.set_xlim(t[0], t[-1])
        ax.set_xlabel("averaging time tau (s)")
        ax.set_title(f"axis {AXIS_NAMES[i]}")
        if texts:
            ax.text(0.03, 0.03, "\n".join(texts), transform=ax.transAxes, fontsize=8, va="bottom",
                    bbox=dict(boxstyle="round,pad=0.35", fc="white", ec="0.8", alpha=0.9))
        ax.legend(loc="upper right")
        ax.grid(True, which="both", alpha=0.25)
    axs[0][0].set_ylabel("Allan deviation (deg/h)")
    fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


def _resolved(value, floor, resolved, unit: str) -> str:
    """``value unit``, or "not resolved (floor X unit)" below the noise floor."""
    if floor is not None and not resolved:
        return f"not resolved (floor {floor:.3g} {unit})"
    return f"{value:.3g} {unit}"


def plot_scale_factor(fits: dict, path, title: str = "Measured vs commanded rate"):
    """Top: segment means and the LS line; bottom: residuals in % of full scale."""
    axes = [i for i in sorted(fits) if fits[i] is not None]
    fig, axs = plt.subplots(2, len(axes), figsize=(4.8 * len(axes), 6.0), squeeze=False,
                            gridspec_kw={"height_ratios": [2.2, 1]}, sharex="col")
    for col, i in enumerate(axes):
        f = fits[i]
        x = np.degrees(np.asarray(f["points_x"]))
        y = np.degrees(np.asarray(f["points_y"]))
        r = np.asarray(f["residuals"])
        c = AXIS_COLORS.get(i, "k")
        ax = axs[0][col]
        xx = np.linspace(x.min(), x.max(), 2)
        ax.plot(xx, xx * f["scale_factor"] + math.degrees(f["bias_rad_s"]), "-", color="0.3", lw=1.2,
                label=f"fit: S = {f['scale_factor']:.6g}, b = {math.degrees(f['bias_rad_s']) * 3600:.3g} deg/h")
        se = np.degrees(np.asarray(f["points_se"])) if f.get("points_se") else None
        ax.errorbar(x, y, yerr=se, fmt="o", color=c, ms=5, capsize=2, label="settled segment means (+- 1 sigma)")
        ax.set_ylabel("measured (deg/s)")
        ax.set_title(f"axis {AXIS_NAMES[i]}   nonlinearity " + _resolved(f["nonlinearity_pct_fs"],
                                                                     f.get("nonlinearity_floor_pct_fs"),
                                                                     f.get("nonlinearity_resolved"), "% FS"))
        ax.legend(loc="upper left")
        ax2 = axs[1][col]
        fs_out = abs(f["scale_factor"]) * f["full_scale_rad_s"]
        rp = 100.0 * r / fs_out if fs_out > 0 else r
        ax2.axhline(0, color="0.5", lw=0.8)
        if se is not None and fs_out > 0:
            ax2.errorbar(x, rp, yerr=100.0 * np.asarray(f["points_se"]) / fs_out, fmt="o", color=c, ms=4, capsize=2)
        else:
            ax2.plot(x, rp, "o", color=c, ms=4)
        if f.get("nonlinearity_floor_pct_fs") is not None:
            for sgn in (-1, 1):
                ax2.axhline(sgn * f["nonlinearity_floor_pct_fs"], color="0.6", lw=0.8, ls="--")
        k = int(np.argmax(np.abs(rp)))
        ax2.annotate(f"max {rp[k]:+.3g} %", (x[k], rp[k]), xytext=(4, 4), textcoords="offset points", fontsize=8)
        ax2.set_xlabel("commanded (deg/s)")
        ax2.set_ylabel("residual (% FS)")
    fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


def plot_frequency_response(frs: list, path, model_bw_hz=None, title: str = "Frequency response (output / reference)"):
    """Magnitude (dB re DC) and phase (deg) vs frequency (Hz) per axis, with the -3 dB bandwidths.

    Parameters
    ----------
    frs : list of dict
        The report's frequency-response plot payloads (``f_hz``, ``h_re``, ``h_im``, ``valid``, ...).
    path : path-like
        PNG written.
    model_bw_hz : float, optional
        The emulator's model bandwidth (Hz), drawn for comparison.
    title : str
        Figure title.

    Returns
    -------
    str
        ``path``.
    """
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7.5, 6.2), sharex=True)
    for fr in frs:
        c = AXIS_COLORS.get(fr["axis_index"], "k")
        f = np.asarray(fr["f_hz"])
        h = np.asarray(fr["h_re"]) + 1j * np.asarray(fr["h_im"])
        v = np.asarray(fr["valid"], bool)
        g = fr.get("dc_gain") or 1.0
        mag = 20 * np.log10(np.abs(h[v]) / g)
        ph = np.degrees(np.unwrap(np.angle(h[v])))
        lab = f"axis {fr['axis']} ({fr['method']})"
        a1.semilogx(f[v], mag, color=c, lw=1.5, label=lab)
        a2.semilogx(f[v], ph, color=c, lw=1.5)
        if fr.get("bandwidth_hz"):
            a1.axvline(fr["bandwidth_hz"], color=c, ls=":", lw=1)
            a1.annotate(f"{fr['bandwidth_hz']:.1f} Hz", (fr["bandwidth_hz"], -3), xytext=(4, 6),
                        textcoords="offset points", color=c, fontsize=8)
        if fr.get("group_delay_s") is not None:
            a2.text(0.02, 0.05 + 0.08 * fr["axis_index"],
                    f"axis {fr['axis']}: group delay {fr['group_delay_s'] * 1e3:.2f} ms", color=c,
                    transform=a2.transAxes, fontsize=8)
    a1.axhline(-3, color="0.4", ls="--", lw=0.9, label="-3 dB")
    if model_bw_hz:
        a1.axvline(model_bw_hz, color="0.6", ls="-.", lw=0.9, label=f"model bandwidth {model_bw_hz:.1f} Hz")
    a1.set_ylabel("magnitude (dB, re DC)")
    a1.set_ylim(max(a1.get_ylim()[0], -30), 6)
    a1.legend(loc="lower left")
    a2.set_ylabel("phase (deg)")
    a2.set_xlabel("frequency (Hz)")
    fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


def plot_steps(steps: list, path, title: str = "Step responses"):
    """Normalised step responses vs time after the step (ms), with the 10/90 % lines and the 2 % band."""
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    for s in steps:
        c = AXIS_COLORS.get(s["axis_index"], "k")
        t = np.asarray(s["t_rel_s"]) * 1e3
        ax.plot(
            t,
            s["normalized"],
            "-",
            color=c,
            lw=1.2,
            alpha=0.85,
            label=s.get("label")
            or f"axis {s['axis']}: {math.degrees(s['from_rad_s']):.4g} -> {math.degrees(s['to_rad_s']):.4g} deg/s"
            + (f", rise {s['rise_time_s'] * 1e3:.1f} ms" if s.get("rise_time_s") else "")
            + (f", settle {s['settling_time_s'] * 1e3:.1f} ms" if s.get("settling_time_s") else ""),
        )
    ax.axhspan(0.98, 1.02, color="0.85", alpha=0.6, lw=0, label="+-2 % band")
    for lv in (0.1, 0.9):
        ax.axhline(lv, color="0.6", ls=":", lw=0.8)
    ax.axvline(0, color="0.4", lw=0.8)
    ax.set_xlim(-10, max(150.0, min(400.0, max((max(s["t_rel_s"]) * 1e3 for s in steps), default=150.0))))
    ax.set_ylim(-0.15, 1.3)
    ax.set_xlabel("time after step (ms)")
    ax.set_ylabel("normalised response")
    ax.legend(loc="lower right", fontsize=7.5)
    ax.set_title(title)
    fig.tight_layout()
    return _save(fig, path)


def plot_timeseries(t_s, rate, axes, path, ref=None, title: str = "Recorded rate", max_points: int = 20000):
    """Measured (and reference) rate in deg/s vs time (s), one panel per axis, decimated to ``max_points``.

    Parameters
    ----------
    t_s : numpy.ndarray, shape (n,)
        Times (s).
    rate, ref : numpy.ndarray, shape (n, 3)
        Measured and reference rates (rad/s); ``ref`` optional.
    axes : sequence of int
        Columns drawn.
    path : path-like
        PNG written.
    """
    n = len(t_s)
    step = max(1, n // max_points)
    fig, axs = plt.subplots(len(axes), 1, figsize=(8.5, 1.9 * len(axes) + 0.8), sharex=True, squeeze=False)
    for ax, i in zip(axs[:, 0], axes, strict=False):
        c = AXIS_COLORS.get(i, "k")
        ax.plot(t_s[::step], np.degrees(rate[::step, i]), color=c, lw=0.7, label="measured")
        if ref is not None:
            ax.plot(t_s[::step], np.degrees(ref[::step, i]), color="0.2", lw=0.9, ls="--", label="reference")
        ax.set_ylabel(f"{AXIS_NAMES[i]} (deg/s)")
        ax.legend(loc="upper right")
    axs[-1, 0].set_xlabel("time (s)")
    fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


# ------------------------------------------------------------------ sweep
def plot_sweep_metrics(rows: list, params: list, metrics: list, path, labels: dict | None = None):
    """Grid: metric (rows) vs parameter (columns), log axes where the values are positive."""
    labels = labels or {}
    fig, axs = plt.subplots(
        len(metrics), len(params), figsize=(3.3 * len(params) + 0.6, 2.6 * len(metrics) + 0.6), squeeze=False
    )
    for r, m in enumerate(metrics):
        for c, p in enumerate(params):
            ax = axs[r][c]
            xv = [row.get(p, np.nan) for row in rows]
            levels = sorted({v for v in xv if isinstance(v, str)})
            x = np.array([levels.index(v) if isinstance(v, str) else v for v in xv], float)  # a choice: by level
            if levels:
                ax.set_xticks(range(len(levels)), levels, fontsize=7)
            y = np.array([row.get(m, np.nan) if row.get(m) is not None else np.nan for row in rows], float)
            ok = np.isfinite(x) & np.isfinite(y)
            ax.plot(x[ok], y[ok], "o", ms=4, alpha=0.75, color="#1f77b4")
            if ok.sum() and np.all(x[ok] > 0) and np.ptp(x[ok]) > 0 and x[ok].max() / x[ok].min() > 5:
                ax.set_xscale("log")
            if ok.sum() and np.all(y[ok] > 0) and y[ok].max() / y[ok].min() > 5:
                ax.set_yscale("log")
            if r == len(metrics) - 1:
                ax.set_xlabel(labels.get(p, p))
            if c == 0:
                ax.set_ylabel(labels.get(m, m))
    fig.suptitle("Sweep: figures of merit vs parameters")
    fig.tight_layout()
    return _save(fig, path)


def plot_ranking(ranking: dict, path):
    """Bar chart per metric: normalised sensitivity d ln(metric) / d ln(param)."""
    metrics = [m for m in ranking if ranking[m]["params"]]
    if not metrics:
        return None
    fig, axs = plt.subplots(1, len(metrics), figsize=(3.6 * len(metrics) + 0.8, 3.6), squeeze=False)
    for ax, m in zip(axs[0], metrics, strict=False):
        rk = ranking[m]["params"]
        names = [p["param"] for p in rk][::-1]
        vals = [p["elasticity"] if p["elasticity"] is not None else 0.0 for p in rk][::-1]
        share = [p["variance_share"] or 0.0 for p in rk][::-1]
        colors = ["#d62728" if v < 0 else "#1f77b4" for v in vals]
        ax.barh(names, vals, color=colors, alpha=0.85)
        for yy, (v, s) in enumerate(zip(vals, share, strict=False)):
            ax.annotate(
                f"{100 * s:.0f} %",
                (v, yy),
                xytext=(3 if v >= 0 else -3, 0),
                textcoords="offset points",
                ha="left" if v >= 0 else "right",
                va="center",
                fontsize=7.5,
            )
        ax.axvline(0, color="0.4", lw=0.8)
        ax.set_title(m, fontsize=9)
        ax.set_xlabel("d ln(metric) / d ln(param)")
    fig.suptitle("Parameter ranking (bars: elasticity; labels: share of variance)")
    fig.tight_layout()
    return _save(fig, path)


def plot_fig3(points: list, path, smap=None, tol_pct=None) -> str:
    """The sweep's Fig. 3: :func:`gyro_sim.physics.plots.plot_fig3_points` in this module's style."""
    from gyro_sim.physics.plots import plot_fig3_points

    return plot_fig3_points(points, path, smap=smap, tol_pct=tol_pct)


def plot_q_scaling(qs, ratio_meas, ratio_pred, ratio_matched, path):
    """Sense/drive ratio per rad/s (1/(rad/s)) vs quality factor: emulated, map prediction, matched-mode formula."""
    fig, ax = plt.subplots(figsize=(5.8, 4.2))
    ax.loglog(qs, ratio_matched, "--", color="0.5", label="matched modes: 2 Omega gamma Q / w")
    ax.loglog(qs, ratio_pred, "-", color="#1f77b4", label="frequency-domain map at the operating point")
    ax.loglog(qs, ratio_meas, "o", color="#d62728", label="emulated")
    ax.set_xlabel("quality factor Q")
    ax.set_ylabel("sense / drive ratio per rad/s")
    ax.legend()
    ax.set_title("Sensitivity vs Q")
    fig.tight_layout()
    return _save(fig, path)


def plot_temperature(bins: dict, path, title: str = "Bias and scale factor against temperature"):
    """Per axis, the bias (deg/h) and the scale factor of each temperature bin, with 95 % bars."""
    fig, (ax_b, ax_s) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for name, rows in bins.items():
        if not rows:
            continue
        r = np.array([[np.nan if v is None else v for v in row] for row in rows], dtype=float)
        ax_b.errorbar(r[:, 0], r[:, 1] * RAD_S_TO_DEG_H, yerr=r[:, 2] * RAD_S_TO_DEG_H, marker="o", label=name)
        if np.isfinite(r[:, 3]).any():
            ax_s.errorbar(r[:, 0], r[:, 3], yerr=r[:, 4], marker="o", label=name)
    ax_b.set_ylabel("bias (deg/h)")
    ax_s.set_ylabel("scale factor")
    ax_s.set_xlabel("device temperature (K)")
    ax_b.legend()
    ax_b.set_title(title)
    return _save(fig, path)
