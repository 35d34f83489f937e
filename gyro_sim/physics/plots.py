"""Matplotlib figures of the physics core (Fig. 2 and Fig. 3 reproductions).

Only the edges use degrees, Hz and micrometres; inputs are SI.
"""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["plot_static_branches", "plot_sensitivity_map"]


def plot_static_branches(branches, path, title=None):
    """Fig. 2: far-end (tip of end body) static deflection vs V_DC, stable solid, unstable dashed."""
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
    """Fig. 3: sensitivity (sense/drive amplitude) vs rate (deg/s) and normalised excitation frequency."""
    fig = plt.figure(figsize=(11.0, 4.6), dpi=130)
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    F, R = np.meshgrid(smap.freq_ratio, smap.rate_deg_s)
    ax3.plot_surface(F, R, smap.ratio, cmap="viridis", linewidth=0, antialiased=True, rcount=80, ccount=80)
    ax3.set_xlabel("normalised excitation frequency")
    ax3.set_ylabel("rate (deg/s)")
    ax3.set_zlabel("sense / drive")
    ax3.view_init(elev=28, azim=-128)
    ax2 = fig.add_subplot(1, 2, 2)
    im = ax2.pcolormesh(smap.freq_ratio, smap.rate_deg_s, smap.ratio, shading="auto", cmap="viridis")
    fig.colorbar(im, ax=ax2, label="sense / drive amplitude ratio")
    ax2.set_xlabel("normalised excitation frequency  w / w_sense")
    ax2.set_ylabel("angular rate (deg/s)")
    fig.suptitle(title or f"Fig. 3 reproduced: Q = {smap.q_sense:g}, f_sense = {smap.sense_frequency_hz:.1f} Hz")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
