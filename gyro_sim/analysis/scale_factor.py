"""Scale factor, bias, nonlinearity, cross-axis sensitivity and asymmetry (IEEE 952 style).

Method
------
1. :func:`detect_segments`: the reference rate is split into piecewise-constant
   segments (every axis constant within a tolerance); the first
   ``settle_s`` of each segment is dropped (the sensor's transient) and
   segments too short to keep ``min_settled_s`` are ignored.
2. Each settled segment gives one point per axis: the mean reference rate
   and the mean measured rate (and their sample count, used as LS weight).
3. :func:`fit_axis`: weighted least squares of the measured rate of axis
   ``i`` against the reference rates of *all* axes that vary
   independently, ``y_i = b_i + S_ii x_i + sum_j S_ij x_j``. ``S_ii`` is the
   scale factor, ``b_i`` the bias, ``S_ij / S_ii`` the cross-axis sensitivity
   (``None`` when axis ``j`` was never exercised independently of ``i``).
4. Nonlinearity (IEEE 952): the largest absolute deviation of the segment
   means from the fitted line, in % of full scale, full scale being the
   output span of the fit at the largest commanded ``|x_i|``:
   ``100 max|r| / (|S_ii| max|x_i|)``.
5. Asymmetry: separate fits over the segments with ``x_i >= 0`` and with
   ``x_i <= 0`` (zero shared); ``(S+ - S-) / ((S+ + S-)/2)`` in %.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

__all__ = ["Segment", "detect_segments", "segment_means", "AxisFit", "fit_axis", "fit_scale_factors"]


@dataclass(frozen=True)
class Segment:
    """Samples ``[start, stop)`` with constant reference; settled from ``settled_start``."""

    start: int
    stop: int
    settled_start: int
    value: tuple

    @property
    def n_settled(self) -> int:
        return self.stop - self.settled_start


def detect_segments(ref: np.ndarray, fs_hz: float, settle_s: float = 0.1, min_settled_s: float = 0.05,
                    rel_tol: float = 1e-6) -> list[Segment]:
    """Piecewise-constant segments of the reference ``(n, 3)`` (NaN rows break segments)."""
    ref = np.asarray(ref, dtype=float)
    n = ref.shape[0]
    if n == 0:
        return []
    scale = float(np.nanmax(np.abs(ref))) if np.any(np.isfinite(ref)) else 0.0
    tol = 1e-12 + rel_tol * scale
    valid = np.all(np.isfinite(ref), axis=1)
    change = np.zeros(n, dtype=bool)
    change[0] = True
    d = np.abs(np.diff(ref, axis=0))
    change[1:] = np.any(~(d <= tol), axis=1) | (valid[1:] != valid[:-1])
    starts = np.flatnonzero(change)
    stops = np.append(starts[1:], n)
    settle_n = int(round(settle_s * fs_hz))
    min_n = max(1, int(round(min_settled_s * fs_hz)))
    out = []
    for s0, s1 in zip(starts.tolist(), stops.tolist(), strict=False):
        if not valid[s0]:
            continue
        ss = s0 + settle_n
        if s1 - ss < min_n:
            continue
        out.append(Segment(s0, s1, ss, tuple(float(v) for v in ref[s0])))
    return out


def segment_means(segments: list[Segment], ref: np.ndarray, y: np.ndarray):
    """Per settled segment: reference value (k, 3), mean output (k, 3), std (k, 3), weight (k,)."""
    x = np.array([s.value for s in segments], dtype=float).reshape(-1, ref.shape[1])
    m = np.array([y[s.settled_start:s.stop].mean(axis=0) for s in segments]).reshape(-1, y.shape[1])
    sd = np.array([y[s.settled_start:s.stop].std(axis=0) for s in segments]).reshape(-1, y.shape[1])
    w = np.array([s.n_settled for s in segments], dtype=float)
    return x, m, sd, w


@dataclass
class AxisFit:
    """Result for one axis (rates in rad/s; ``None`` where not determinable)."""

    axis: int
    scale_factor: float
    scale_factor_ci95: float | None
    bias_rad_s: float
    bias_ci95_rad_s: float | None
    nonlinearity_pct_fs: float
    full_scale_rad_s: float
    max_residual_rad_s: float
    residual_rms_rad_s: float
    cross_axis: dict
    scale_factor_positive: float | None
    scale_factor_negative: float | None
    asymmetry_pct: float | None
    n_points: int
    regressors: list
    points_x: list
    points_y: list
    residuals: list

    def as_dict(self) -> dict:
        return asdict(self)


def _wls(X: np.ndarray, y: np.ndarray, w: np.ndarray):
    sw = np.sqrt(w)
    coef, *_ = np.linalg.lstsq(X * sw[:, None], y * sw, rcond=None)
    r = y - X @ coef
    dof = len(y) - X.shape[1]
    cov = None
    if dof > 0:
        s2 = float(np.sum(w * r**2) / dof)
        try:
            cov = s2 * np.linalg.inv((X * w[:, None]).T @ X)
        except np.linalg.LinAlgError:
            cov = None
    return coef, r, cov


def _independent(x: np.ndarray, i: int, j: int) -> bool:
    """Axis j varies, and not just as a multiple of axis i."""
    xj = x[:, j] - x[:, j].mean()
    if np.ptp(x[:, j]) <= 1e-12:
        return False
    xi = x[:, i] - x[:, i].mean()
    den = np.sqrt(np.sum(xi**2) * np.sum(xj**2))
    return bool(den > 0 and abs(np.sum(xi * xj)) / den < 0.99)


def fit_axis(x: np.ndarray, y: np.ndarray, w: np.ndarray, axis: int) -> AxisFit | None:
    """Fit of output ``y[:, axis]`` against references ``x`` (k, 3) with weights ``w`` (see module doc)."""
    i = axis
    if np.ptp(x[:, i]) <= 1e-12 or len(x) < 2:
        return None
    others = [j for j in range(x.shape[1]) if j != i and _independent(x, i, j)]
    cols = [i] + others
    X = np.column_stack([np.ones(len(x))] + [x[:, j] for j in cols])
    yi = y[:, i]
    if len(x) < X.shape[1]:
        others, cols = [], [i]
        X = X[:, :2]
    coef, r, cov = _wls(X, yi, w)
    s = float(coef[1])
    ci = None if cov is None else [1.96 * float(np.sqrt(max(cov[k, k], 0.0))) for k in range(len(coef))]
    # nonlinearity: deviation from the straight line in x_i alone (cross terms removed)
    fs_in = float(np.max(np.abs(x[:, i])))
    fs_out = abs(s) * fs_in
    max_r = float(np.max(np.abs(r)))
    nl = 100.0 * max_r / fs_out if fs_out > 0 else float("nan")
    cross = {}
    for k, j in enumerate(others):
        cross["xyz"[j]] = float(coef[2 + k] / s) if s != 0 else None
    for j in range(x.shape[1]):
        if j != i and "xyz"[j] not in cross:
            cross["xyz"[j]] = None

    def side(mask):
        if mask.sum() < 2 or np.ptp(x[mask, i]) <= 1e-12:
            return None
        Xs = np.column_stack([np.ones(mask.sum()), x[mask, i]] + [x[mask, j] for j in others]) \
            if mask.sum() > 2 + len(others) else np.column_stack([np.ones(mask.sum()), x[mask, i]])
        c, _, _ = _wls(Xs, yi[mask], w[mask])
        return float(c[1])

    sp = side(x[:, i] >= 0)
    sn = side(x[:, i] <= 0)
    asym = None
    if sp is not None and sn is not None and (sp + sn) != 0:
        asym = float(100.0 * (sp - sn) / ((sp + sn) / 2.0))
    return AxisFit(axis=i, scale_factor=s, scale_factor_ci95=None if ci is None else ci[1], bias_rad_s=float(coef[0]),
                   bias_ci95_rad_s=None if ci is None else ci[0], nonlinearity_pct_fs=nl, full_scale_rad_s=fs_in,
                   max_residual_rad_s=max_r, residual_rms_rad_s=float(np.sqrt(np.average(r**2, weights=w))),
                   cross_axis=cross, scale_factor_positive=sp, scale_factor_negative=sn, asymmetry_pct=asym,
                   n_points=int(len(x)), regressors=["bias"] + ["xyz"[j] for j in cols],
                   points_x=x[:, i].tolist(), points_y=yi.tolist(), residuals=r.tolist())


def fit_scale_factors(ref: np.ndarray, y: np.ndarray, fs_hz: float, axes=(0, 1, 2), settle_s: float = 0.1,
                      min_settled_s: float = 0.05):
    """Segments + per-axis fits. Returns ``(segments, {axis: AxisFit or None})``."""
    segs = detect_segments(ref, fs_hz, settle_s, min_settled_s)
    fits = {}
    if len(segs) >= 2:
        x, m, _, w = segment_means(segs, ref, y)
        for i in axes:
            fits[i] = fit_axis(x, m, w, i)
    else:
        fits = {i: None for i in axes}
    return segs, fits
