"""Allan-deviation noise analysis of one run (wraps :mod:`gyro_sim.analysis.allan`).

The overlapping Allan deviation (log-spaced taus) of each axis is computed
over the longest gap-free stretch, after removing the reference-explained
part of the signal when a reference is present and the scale-factor fit is
available (``y - (b + S x)``), or over the longest stretch where the
reference is constant (zero-rate rest) otherwise. Angle random walk
(slope -1/2 read at tau = 1 s), bias instability (floor / 0.664) and rate
random walk (slope +1/2 read at tau = 3 s) are read off by
:func:`gyro_sim.analysis.allan.fit_noise_terms`, each with a 1-sigma (68.3 %) chi-square
confidence interval. Slope runs need ``min_points = 3`` points (two adjacent
points of a short, noisy curve can fake a slope -1 "quantization" run whose
share then hides the ARW line).
"""
from __future__ import annotations

import numpy as np

from gyro_sim.analysis.allan import ONE_SIGMA_CI, overlapping_adev

__all__ = ["allan_analysis", "term_dict"]


def term_dict(te) -> dict | None:
    if te is None:
        return None
    return {"value": te.value, "ci_low": te.ci_low, "ci_high": te.ci_high, "tau_range_s": list(te.tau_range_s),
            "n_points": te.n_points, "read_at_tau_s": te.read_at_tau_s}


def allan_analysis(rate: np.ndarray, fs_hz: float, axes, points_per_decade: int = 10, ci: float = ONE_SIGMA_CI,
                   min_points: int = 3):
    """ADEV + noise terms per axis. ``rate`` (n, 3) already restricted to a uniform stretch."""
    res = overlapping_adev(rate[:, list(axes)], fs_hz, taus="log", ci=ci, points_per_decade=points_per_decade)
    out = {}
    for k, i in enumerate(axes):
        if not np.any(res.adev[:, k] > 0):  # a constant channel: no noise to read
            out[i] = {"taus_s": res.taus_s, "adev": res.adev[:, k], "ci_low": res.ci_low[:, k],
                      "ci_high": res.ci_high[:, k], "arw_rad_s_rthz": None, "bias_instability_rad_s": None,
                      "rrw_rad_s_rts": None, "quantization_rad": None, "rate_ramp_rad_s2": None}
            continue
        nt = res.fit_noise_terms(axis=k, ci=ci, min_points=min_points)
        out[i] = {
            "taus_s": res.taus_s, "adev": res.adev[:, k], "ci_low": res.ci_low[:, k], "ci_high": res.ci_high[:, k],
            "arw_rad_s_rthz": term_dict(nt.arw_rad_s_rthz),
            "bias_instability_rad_s": term_dict(nt.bias_instability_rad_s),
            "rrw_rad_s_rts": term_dict(nt.rrw_rad_s_rts),
            "quantization_rad": term_dict(nt.quantization_rad),
            "rate_ramp_rad_s2": term_dict(nt.rate_ramp_rad_s2),
        }
    return res, out
