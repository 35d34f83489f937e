"""The files of a parameter sweep: ``results.csv``, ``results.json``, ``report.md`` and the PNGs.

``results.csv`` has one row per case, sorted by case index
(:mod:`gyro_sim.analysis.sweep_store`: the case, its parameters, the figures of merit, the wall
time, the MCAP path, the error and the Fig. 3 points as JSON; the same file that a running sweep
appends to and ``--resume`` reads);
``results.json`` the settings, the ranking, the Q scaling, the Fig. 3 points and every case's
row (SI units, keys carry units); ``report.md`` the summary in Markdown; the PNGs the figures of
merit vs the parameters, the ranking, the reconstructed Fig. 3
(:func:`gyro_sim.physics.plots.plot_fig3_points` over the frequency-domain map) and the
sensitivity vs Q.
"""
from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import numpy as np

from gyro_sim.analysis.sweep import (
    FIG3_TOLERANCE,
    METRICS,
    SweepSettings,
    drive_frequency_hook,
    q_scaling,
    rank_parameters,
)
from gyro_sim.analysis.sweep_store import write_csv
from gyro_sim.jsonable import to_jsonable
from gyro_sim.validation import naming_path

__all__ = ["write_sweep_outputs"]


def write_sweep_outputs(rows: list, params: list, out_dir, settings: SweepSettings, make_plots: bool = True) -> dict:
    """Write ``results.csv``, ``results.json``, ``report.md`` and the PNGs of a sweep.

    Parameters
    ----------
    rows : list of CaseResult
        The cases (:func:`~gyro_sim.analysis.sweep_exec.run_sweep`, or :meth:`SweepStore.rows` read back from
        ``results.csv``).
    params : list of str
        Swept parameter names (the CSV's parameter columns).
    out_dir : path-like
        Output directory (made if needed).
    settings : SweepSettings
        Recorded in ``results.json``.
    make_plots : bool
        Also write ``metrics_vs_params.png``, ``ranking.png``, ``fig3.png`` and ``q_scaling.png``
        (those that the sweep's data support).

    Returns
    -------
    dict
        ``{name: path}`` of the files written.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ranking = rank_parameters(rows, params)
    qsc = q_scaling(rows, params)
    pts = [dict(p, case=r.case) for r in rows if r.ok for p in r.fig3_points]
    flat = [r.as_row() for r in rows]
    fig3_dev = max((abs(p["ratio_emulated"] / p["ratio_predicted"] - 1) for p in pts), default=None)
    write_csv(out / "results.csv", sorted(rows, key=lambda r: r.case), params)  # atomic; sorted by case
    summary = {"settings": dataclasses.asdict(settings), "parameters": params, "n_cases": len(rows),
               "n_ok": sum(1 for r in rows if r.ok), "ranking": ranking, "q_scaling": qsc,
               "fig3": {"points": pts, "max_rel_dev": fig3_dev, "tolerance": FIG3_TOLERANCE,
                        "drive_frequency_hook": drive_frequency_hook()},
               "cases": flat}
    with naming_path(out / "results.json"), open(out / "results.json", "w") as fh:  # a failed write names it
        json.dump(to_jsonable(summary), fh, indent=1)
    paths = {"csv": str(out / "results.csv"), "json": str(out / "results.json")}
    if make_plots:
        with naming_path(out):  # the plots' writer names no file when a write fails
            paths.update(_write_plots(rows, params, out, ranking, qsc, pts))
    md = _sweep_markdown(summary, paths)
    with naming_path(out / "report.md"), open(out / "report.md", "w") as fh:
        fh.write(md)
    paths["report_md"] = str(out / "report.md")
    return paths


def _write_plots(rows: list, params: list, out: Path, ranking: dict, qsc: dict | None, pts: list) -> dict:
    """The sweep's PNGs that its data support; returns ``{name: path}``."""
    from gyro_sim.analysis import plots as P

    paths = {}
    okrows = [r for r in rows if r.ok]
    varying = [p for p in params if len({r.value(p) for r in okrows}) > 1]
    mets = [m for m in METRICS if any(r.value(m) is not None for r in okrows)]
    if varying and mets:
        paths["metrics"] = P.plot_sweep_metrics([r.as_row() for r in okrows], varying, mets,
                                                out / "metrics_vs_params.png", METRICS)
        rp = P.plot_ranking({m: ranking[m] for m in mets}, out / "ranking.png")
        if rp:
            paths["ranking"] = rp
    if pts:
        smap = _fig3_map(okrows, pts)
        paths["fig3"] = P.plot_fig3(pts, out / "fig3.png", smap=smap, tol_pct=100 * FIG3_TOLERANCE)
    if qsc:
        paths["q_scaling"] = P.plot_q_scaling(qsc["q"], qsc["sensitivity_emulated"], qsc["sensitivity_predicted"],
                                              qsc["sensitivity_matched_formula"], out / "q_scaling.png")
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

    vdc = r0.value("v_dc_v", 10.0)
    op = OperatingPoint(v_dc_drive_v=r0.value("v_dc_drive_v", vdc), v_dc_sense_v=r0.value("v_dc_sense_v", vdc),
                        v_ac_v=r0.value("v_ac_v", 0.0), q_drive=q, q_sense=q)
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
              "frequency-domain prediction at the operating point: max deviation "
              f"{100 * q['max_rel_dev_vs_prediction']:.2g} %",
              "", "| Q | emulated (1/(rad/s)) | predicted | matched formula 2 gamma Q / w |", "|---|---|---|---|"]
        L += [f"| {a:g} | {b:.6g} | {c:.6g} | {d:.6g} |" for a, b, c, d in
              zip(q["q"], q["sensitivity_emulated"], q["sensitivity_predicted"], q["sensitivity_matched_formula"],
                  strict=True)]
        L.append("")
    f3 = s["fig3"]
    if f3["points"]:
        L += ["## Fig. 3 (sense/drive ratio vs rate and normalised excitation frequency)", "",
              f"{len(f3['points'])} emulated points; max |emulated / frequency-domain - 1| = "
              f"{100 * f3['max_rel_dev']:.3g} %; {sum(p['within_tolerance'] for p in f3['points'])} of "
              f"{len(f3['points'])} within tolerance (max of {100 * f3['tolerance']:g} % and 4 sigma of the "
              "white-noise error of the point's average, ARW / sqrt(T) / rate)."]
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
