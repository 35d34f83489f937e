"""Matplotlib figures of the physics core: Fig. 2 and Fig. 3, the one place they are drawn.

* :func:`plot_static_branches`: Fig. 2, static deflection vs DC bias;
* :func:`plot_sensitivity_map`: Fig. 3 from the frequency-domain map (surface and map);
* :func:`plot_fig3_points`: Fig. 3 reconstructed from emulated constant-rate runs
  (``gyro-sim sweep``), the map with the emulated points and ratio vs rate;
* :func:`plot_damping_vs_pressure`: Q per mechanism and the ARW against the package pressure
  (``gyro-sim damping``).

Only the edges use degrees, Hz and micrometres; inputs are SI (the points of
:func:`plot_fig3_points` carry their units in their keys).
"""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["plot_static_branches", "plot_sensitivity_map", "plot_fig3_points", "plot_damping_vs_pressure"]

_FREQ_LABEL = "normalised excitation frequency  w / w_sense"
_RATE_LABEL = "angular rate (deg/s)"


def _map_panel(fig, ax, smap, label: str):
    """The Fig. 3 map (colour: sense/drive ratio) vs normalised excitation frequency and rate (deg/s)."""
    im = ax.pcolormesh(smap.freq_ratio, smap.rate_deg_s, smap.ratio, shading="auto", cmap="viridis")
    fig.colorbar(im, ax=ax, label=label)
    ax.set_xlabel(_FREQ_LABEL)
    ax.set_ylabel(_RATE_LABEL)
    return im


def plot_static_branches(branches, path, title=None):
    """Fig. 2: far-end (tip of end body) static deflection vs V_DC, stable solid, unstable dashed.

    Parameters
    ----------
    branches : sequence of StaticBranch
        :func:`gyro_sim.physics.statics.trace_branch` results (deflections in m, voltages in V);
        plotted in um vs V.
    path : path-like
        PNG written.
    title : str, optional
        Figure title.
    """
    fig, ax = plt.subplots(figsize=(7.0, 4.8), dpi=130)
    markers = ["D", "o", "s", "^", "v"]
    colors = ["tab:blue", "tab:green", "tab:purple", "tab:orange", "tab:brown"]
    for k, b in enumerate(branches):
        f_hz = b.omega_rad_s / (2 * np.pi)
        lab = f"Omega = {f_hz:g} Hz, {b.model}: V_pi = {b.pull_in_v:.3f} V"
        st, un = b.stable, ~b.stable
        c = colors[k % len(colors)]
        mk = markers[k % len(markers)]
        n_mark = max(1, int(st.sum()) // 8)
        ax.plot(b.v_dc_v[st], b.far_end_m[st] * 1e6, "-", color=c, marker=mk, markevery=n_mark, ms=5,
                mfc="none", label=lab)
        ax.plot(b.v_dc_v[un], b.far_end_m[un] * 1e6, "--", color=c, lw=1.2)
        ax.plot([b.pull_in_v], [b.pull_in_far_end_m * 1e6], "k*", ms=8)
    ax.axhline(branches[0].far_end_m.max() / 0.98 * 1e6 if len(branches) else 2.0, color="0.6", lw=0.8, ls=":")
    ax.set_xlabel("DC bias voltage V_DC (V)")
    ax.set_ylabel("static deflection of the end body's far end (um)")
    ax.set_title(title or "Fig. 2 reproduced: static deflection; solid stable, dashed unstable, * pull-in")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def plot_sensitivity_map(smap, path, title=None):
    """Fig. 3: sensitivity (sense/drive amplitude) vs rate (deg/s) and normalised excitation frequency.

    Parameters
    ----------
    smap : SensitivityMap
        :func:`gyro_sim.physics.sensitivity.sensitivity_map` (rates in deg/s, frequencies normalised).
    path : path-like
        PNG written (surface left, map right).
    title : str, optional
        Figure title.
    """
    fig = plt.figure(figsize=(11.0, 4.6), dpi=130)
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    F, R = np.meshgrid(smap.freq_ratio, smap.rate_deg_s)
    ax3.plot_surface(F, R, smap.ratio, cmap="viridis", linewidth=0, antialiased=True, rcount=80, ccount=80)
    ax3.set_xlabel("normalised excitation frequency")
    ax3.set_ylabel("rate (deg/s)")
    ax3.set_zlabel("sense / drive")
    ax3.view_init(elev=28, azim=-128)
    ax2 = fig.add_subplot(1, 2, 2)
    _map_panel(fig, ax2, smap, "sense / drive amplitude ratio")
    fig.suptitle(title or f"Fig. 3 reproduced: Q = {smap.q_sense:g}, f_sense = {smap.sense_frequency_hz:.1f} Hz")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def plot_fig3_points(points: list, path, smap=None, tol_pct=None) -> str:
    """Fig. 3 reconstructed from emulated constant-rate runs: emulated vs frequency-domain sense/drive ratios.

    Left: the map (colour, when ``smap`` is given) with the emulated points at the map's Q (circles);
    right: ratio vs rate for each normalised excitation frequency, prediction (lines) and emulation
    (circles).

    Parameters
    ----------
    points : list of dict
        Fig. 3 points of ``gyro-sim sweep`` with keys ``freq_ratio`` (w / w_sense), ``rate_deg_s``
        (deg/s), ``ratio_emulated``, ``ratio_predicted`` (dimensionless) and ``q``.
    path : path-like
        PNG written.
    smap : SensitivityMap, optional
        Frequency-domain map drawn under the points.
    tol_pct : float, optional
        Tolerance (%) quoted in the title.

    Returns
    -------
    str
        ``path``.
    """
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11.5, 4.6))
    fr = np.array([p["freq_ratio"] for p in points])
    rate = np.array([p["rate_deg_s"] for p in points])
    meas = np.array([p["ratio_emulated"] for p in points])
    pred = np.array([p["ratio_predicted"] for p in points])
    if smap is not None:
        _map_panel(fig, a1, smap, "sense / drive (frequency-domain map)")
        a1.set_xlim(smap.freq_ratio[0], smap.freq_ratio[-1])
    q0 = points[0].get("q")
    same_q = np.array([p.get("q") == q0 for p in points])  # the map is drawn at one Q: overlay only its points
    sc = a1.scatter(fr[same_q], rate[same_q], c=meas[same_q], cmap="viridis", edgecolors="white", s=46, lw=1.0,
                    zorder=3,
                    vmin=None if smap is None else smap.ratio.min(), vmax=None if smap is None else smap.ratio.max())
    if smap is None:
        fig.colorbar(sc, ax=a1, label="sense / drive (emulated)")
    a1.set_xlabel(_FREQ_LABEL)
    a1.set_ylabel(_RATE_LABEL)
    a1.set_title(f"map (colour) and emulated points (circles), Q = {q0:g}")
    # right: ratio vs rate for each frequency ratio, predicted line vs emulated markers
    for k, f0 in enumerate(np.unique(np.round(fr, 7))):
        sel = np.isclose(fr, f0, rtol=0, atol=5e-8)
        o = np.argsort(rate[sel])
        c = plt.cm.plasma(k / max(1, len(np.unique(np.round(fr, 7))) - 1) * 0.85)
        a2.plot(rate[sel][o], pred[sel][o], "-", color=c, lw=1.2)
        a2.plot(rate[sel][o], meas[sel][o], "o", color=c, ms=5, mfc="none",
                label=f"w/ws = {f0:.5f}" + (f", Q = {points[int(np.flatnonzero(sel)[0])].get('q'):g}"
                                             if points[int(np.flatnonzero(sel)[0])].get("q") else ""))
    err = np.max(np.abs(meas / pred - 1)) * 100 if len(pred) else float("nan")
    a2.set_xlabel(_RATE_LABEL)
    a2.set_ylabel("sense / drive amplitude ratio")
    a2.set_title(f"lines: frequency-domain prediction, circles: emulated (max dev {err:.2g} %"
                 + (f", tol {tol_pct:g} %)" if tol_pct is not None else ")"), fontsize=9)
    a2.legend(loc="upper left", fontsize=7.5)
    fig.suptitle("Fig. 3 reconstructed from emulated constant-rate runs")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return str(path)


def plot_damping_vs_pressure(sweep: dict, path, title=None) -> str:
    """Sense-plane Q per mechanism (top) and the physical ARW (bottom) against package pressure.

    Parameters
    ----------
    sweep : dict
        :func:`gyro_sim.emulator.pressure_sweep.pressure_sweep` (SI: Pa, rad/s/sqrt(Hz)).
    path : str or path-like
        PNG to write.

    Returns
    -------
    str
        ``path``.
    """
    k = 180.0 / np.pi * 60.0  # rad/s/sqrt(Hz) -> deg/sqrt(h)
    p = sweep["pressure_pa"]
    s = sweep["sense"]
    fig, (ax, bx) = plt.subplots(2, 1, figsize=(7, 7.5), dpi=120, sharex=True)
    ax.loglog(p, s["q_squeeze_film"], label="squeeze film (Veijola, Sutherland)")
    ax.loglog(p, s["q_thermoelastic"], label="thermoelastic (Zener)")
    ax.loglog(p, s["q_anchor"], ":", label="anchor floor")
    ax.loglog(p, s["q_total"], "k", lw=2, label="total (sense); drive overlaps")
    ax.loglog(p, sweep["drive"]["q_total"], "w--", lw=0.8)
    ax.axhline(sweep["constant_q"], color="grey", ls="--", lw=0.8, label=f"constant Q = {sweep['constant_q']:g}")
    beyond = p[sweep["knudsen_number"] > 880.0]
    if len(beyond):  # below ~4 Pa (2 um gap) the rarefaction fit is continued beyond its range
        ax.axvspan(p.min(), beyond.max(), color="0.93", zorder=0, label="Kn > 880: Veijola's fit extrapolated")
        bx.axvspan(p.min(), beyond.max(), color="0.93", zorder=0)
    qs = np.concatenate([s["q_total"], [sweep["constant_q"]]])
    ax.set_ylim(0.3 * qs.min(), 30 * qs.max())
    ax.set_ylabel("quality factor Q")
    ax.legend(fontsize=8, loc="upper right")
    ax.grid(True, which="both", alpha=0.3)
    bx.loglog(p, sweep["arw_physical_rad_s_rthz"] * k, "k", lw=2, label="physical ARW")
    bx.loglog(p, sweep["arw_thermomechanical_rad_s_rthz"] * k, label="thermomechanical")
    bx.loglog(p, sweep["arw_pickoff_rad_s_rthz"] * k, label="pickoff")
    bx.axhline(sweep["arw_constant_q_rad_s_rthz"] * k, color="grey", ls="--", lw=0.8,
               label=f"constant Q = {sweep['constant_q']:g}")
    bx.set_xlabel("package pressure (Pa)")
    bx.set_ylabel("ARW (deg/sqrt(h))")
    bx.legend(fontsize=8, loc="upper left")
    bx.grid(True, which="both", alpha=0.3)
    fig.suptitle(title or "Table-1 device: Q and angle random walk against package pressure (air)")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return str(path)
