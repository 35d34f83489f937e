"""Scale factor, bias, nonlinearity, cross-axis sensitivity and asymmetry (IEEE 952 style).

Method
------
1. :func:`detect_segments`: the reference rate is split into piecewise-constant segments (every
   axis constant within a tolerance); the first ``ceil(settle_s fs)`` samples of each are dropped
   (the settling margin, :mod:`gyro_sim.analysis.settling`). A segment that ends before the
   margin is over never settled: a streamed sine or chirp, or a short hold. It is left out of the
   fit (it feeds the frequency response), as is a segment whose settled part is shorter than the
   minimum averaging window (:data:`gyro_sim.analysis.noise_model.MIN_BLOCK_S` or the noise
   model's block, whichever is longer); both are counted with their reason (:class:`Excluded`).
2. Each settled segment gives one point per axis: the mean reference and the mean output, whose
   variance ``v_s = v(n_s)`` is the noise model's (:mod:`gyro_sim.analysis.noise_model`: block
   means, ``nu`` degrees of freedom).
3. :func:`fit_axis`: generalised least squares of the output of axis ``i`` against the reference
   rates of *all* axes that vary independently, ``y_i = b_i + S_ii x_i + sum_j S_ij x_j``, with
   ``W = diag(1 / v_s)``: ``beta = (X'WX)^-1 X'Wy``, ``Cov(beta) = (X'WX)^-1``. ``S_ii`` is the
   scale factor, ``b_i`` the bias, ``S_ij / S_ii`` the cross-axis sensitivity (``None`` when axis
   ``j`` was never exercised independently of ``i``). 95 % intervals: ``t_{nu, 0.975} SE``.
   Goodness of fit: ``chi2 = sum r^2 / v_s`` on ``k - p`` degrees of freedom; when
   ``chi2 / (k - p)`` exceeds the ``F(k - p, nu)`` quantile at ``1 - GOF_ALPHA`` (the residuals
   are larger than the noise: nonlinearity, drift), the covariance is scaled by
   ``chi2 / (k - p)`` and ``interval_scaled`` says so. Without a noise model (too little
   settled data) the weights are ``n_s``, the variance is scaled by the residuals and the
   intervals use ``t_{k - p}``.
4. Nonlinearity (IEEE 952): the largest absolute deviation of the segment means from the
   fitted plane, in % of full scale, full scale being the output span of the fit at the largest
   commanded ``|x_i|``: ``100 max|r| / (|S_ii| max|x_i|)``.
5. Asymmetry: separate fits over the segments with ``x_i >= 0`` and with ``x_i <= 0`` (zero
   shared); ``(S+ - S-) / ((S+ + S-)/2)`` in %.

Noise floors
------------
Each of these figures is *resolved* only when it exceeds what the noise alone produces over the
same points with probability ``FLOOR_ALPHA``; otherwise the report reads "not resolved (noise
floor X)". ``FLOOR_ALPHA = 1e-3 / 12``: a false alarm probability of 0.1 % for a whole 3-axis
table (at most 12 figures: nonlinearity, asymmetry, two cross terms per axis; Bonferroni).
Analytic floors, from the same linear algebra (``V = diag(v_s)``, noise only, never the scaled
covariance):

* cross-axis: ``q SE(S_ij) / |S_ii|``, ``q = t_{nu, 1 - FLOOR_ALPHA/2}``;
* asymmetry: ``S+ = a+' y`` and ``S- = a-' y`` are linear in the means, so
  ``Var(S+ - S-) = (a+ - a-)' V (a+ - a-)`` and the floor is ``q sqrt(Var) / |(S+ + S-)/2|``;
* nonlinearity: the residuals ``r = (I - X (X'WX)^-1 X'W) y`` have ``Cov(r) = V - X Cov(beta) X'``;
  ``P(max_i |r_i| > q_k max_i sd(r_i)) <= FLOOR_ALPHA`` with the Sidak quantile
  ``q_k = t_{nu, 1 - a_k/2}``, ``a_k = 1 - (1 - FLOOR_ALPHA)^(1/k)`` (Sidak's inequality holds for
  correlated normal and t variables), so the floor is ``100 q_k max sd(r) / FS``.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np
from scipy import stats

from gyro_sim.analysis.noise_model import MIN_BLOCK_S, SegmentNoise, estimate_segment_noise
from gyro_sim.analysis.settling import margin_samples

__all__ = ["Segment", "Excluded", "detect_segments", "segment_means", "AxisFit", "fit_axis", "fit_scale_factors",
           "ScaleFactorResult", "FLOOR_ALPHA", "GOF_ALPHA", "EXCLUDED_TRANSIENT", "EXCLUDED_SHORT"]

#: probability that the noise alone exceeds one figure's floor (0.1 % for a table of 12 figures)
FLOOR_ALPHA = 1e-3 / 12
#: goodness-of-fit level beyond which the intervals are scaled by chi2 / dof
GOF_ALPHA = 0.01
EXCLUDED_TRANSIENT = ("the reference changed again before the output settled (a streamed sine or chirp, or a hold "
                      "shorter than the settling margin): frequency response only")
EXCLUDED_SHORT = "settled part shorter than the minimum averaging window"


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


@dataclass(frozen=True)
class Excluded:
    """A constant-reference segment left out of the fit, and why (``"transient"`` or ``"short"``)."""

    start: int
    stop: int
    reason: str


def detect_segments(ref: np.ndarray, fs_hz: float, settle_s: float = 0.1, min_settled_s: float = 0.05,
                    rel_tol: float = 1e-6, excluded: list | None = None,
                    settled_ok: np.ndarray | None = None) -> list[Segment]:
    """Piecewise-constant segments of the reference ``(n, 3)`` (NaN rows break segments).

    The margin is ``ceil(settle_s fs)`` samples; with ``settled_ok`` (bool per sample: the
    transient bound of :mod:`gyro_sim.analysis.settling` is met) the settled part starts no
    earlier than its last failing sample + 1. A segment is kept when at least
    ``round(min_settled_s fs)`` (>= 1) samples are left. With ``excluded`` (a list) the left-out
    segments are appended to it as :class:`Excluded`.
    """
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
    settle_n = margin_samples(settle_s, fs_hz)
    min_n = max(1, int(round(min_settled_s * fs_hz)))
    out = []
    for s0, s1 in zip(starts.tolist(), stops.tolist(), strict=False):
        if not valid[s0]:
            continue
        ss = s0 + settle_n
        if settled_ok is not None and ss < s1:
            bad = np.flatnonzero(~settled_ok[ss:s1])
            ss = ss + int(bad[-1]) + 1 if len(bad) else ss
        if s1 - ss < min_n:
            if excluded is not None:
                excluded.append(Excluded(s0, s1, "transient" if s1 <= ss else "short"))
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
    """Result for one axis (rates in rad/s; ``None`` where not determinable; floors: module doc)."""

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
    scale_factor_se: float | None = None
    bias_se_rad_s: float | None = None
    ci_dof: float | None = None
    interval_method: str = ""
    chi2: float | None = None
    chi2_dof: int = 0
    fit_p_value: float | None = None
    interval_scaled: bool = False
    nonlinearity_floor_pct_fs: float | None = None
    nonlinearity_resolved: bool | None = None
    asymmetry_floor_pct: float | None = None
    asymmetry_resolved: bool | None = None
    cross_axis_floor: dict = field(default_factory=dict)
    cross_axis_resolved: dict = field(default_factory=dict)
    points_se: list = field(default_factory=list)

    def as_dict(self) -> dict:
        return asdict(self)


def _gls(X: np.ndarray, y: np.ndarray, v: np.ndarray):
    """``beta``, ``(X'WX)^-1`` (None if singular) and residuals for ``W = diag(1/v)``."""
    sw = 1.0 / np.sqrt(v)
    coef, *_ = np.linalg.lstsq(X * sw[:, None], y * sw, rcond=None)
    try:
        ainv = np.linalg.inv((X / v[:, None]).T @ X)
    except np.linalg.LinAlgError:
        ainv = None
    return coef, ainv, y - X @ coef


def _independent(x: np.ndarray, i: int, j: int) -> bool:
    """Axis j varies, and not just as a multiple of axis i."""
    xj = x[:, j] - x[:, j].mean()
    if np.ptp(x[:, j]) <= 1e-12:
        return False
    xi = x[:, i] - x[:, i].mean()
    den = np.sqrt(np.sum(xi**2) * np.sum(xj**2))
    return bool(den > 0 and abs(np.sum(xi * xj)) / den < 0.99)


def _quantile(p: float, dof) -> float:
    """Two-sided ``p`` quantile: Student-t with ``dof`` degrees of freedom (normal for None/inf)."""
    if dof is None or not math.isfinite(dof):
        return float(stats.norm.ppf(0.5 + p / 2))
    return float(stats.t.ppf(0.5 + p / 2, dof))


def _side_slope(x, others, i, mask, v):
    """Slope on ``x_i`` over ``mask`` as a linear functional ``a`` of all the means (None if not fitted)."""
    if mask.sum() < 2 or np.ptp(x[mask, i]) <= 1e-12:
        return None
    cols = [np.ones(mask.sum()), x[mask, i]]
    if mask.sum() > 2 + len(others):
        cols += [x[mask, j] for j in others]
    Xs = np.column_stack(cols)
    try:
        ls = np.linalg.solve((Xs / v[mask, None]).T @ Xs, (Xs / v[mask, None]).T)
    except np.linalg.LinAlgError:
        return None
    a = np.zeros(len(x))
    a[mask] = ls[1]
    return a


def _noise_scale(var, w, yi, X):
    """``(v_rel, scale, nu, method)``: the mean variances are ``scale * v_rel`` (module doc, 2-3)."""
    k, p = X.shape
    if var is not None and np.all(var > 0):
        return np.asarray(var, float), 1.0, None, "noise model (block means)"
    if var is not None:  # a noise-free axis: the means are exact
        return 1.0 / w, 0.0, math.inf, "noise-free (zero noise in the settled segments)"
    v_rel = 1.0 / w
    if k <= p:
        return v_rel, None, None, "none (as many points as parameters, no noise model)"
    _, _, r = _gls(X, yi, v_rel)
    return v_rel, float(np.sum(r**2 / v_rel) / (k - p)), k - p, "residual scatter (no noise model)"


def fit_axis(x: np.ndarray, y: np.ndarray, w: np.ndarray, axis: int, var: np.ndarray | None = None,
             dof: float | None = None) -> AxisFit | None:
    """Fit of output ``y[:, axis]`` against references ``x`` (k, 3) (see module doc).

    ``w``: samples per point (the weights without a noise model); ``var``: variance of each mean
    ((rad/s)^2) from the noise model, with ``dof`` its degrees of freedom (None: no noise model).
    """
    i = axis
    if np.ptp(x[:, i]) <= 1e-12 or len(x) < 2:
        return None
    others = [j for j in range(x.shape[1]) if j != i and _independent(x, i, j)]
    if len(x) < 2 + len(others):
        others = []
    cols = [i] + others
    X = np.column_stack([np.ones(len(x))] + [x[:, j] for j in cols])
    yi = y[:, i]
    k, p = X.shape
    v_rel, scale, nu, method = _noise_scale(var, w, yi, X)
    if nu is None and scale == 1.0:
        nu = dof
    coef, ainv, r = _gls(X, yi, v_rel)
    s = float(coef[1])
    V = None if scale is None else scale * v_rel
    cov = None if (ainv is None or scale is None) else scale * ainv
    chi2 = p_fit = None
    scaled = False
    if V is not None and k > p and scale > 0:
        chi2 = float(np.sum(r**2 / V))
        ratio = chi2 / (k - p)
        if method.startswith("noise model"):
            p_fit = float(stats.f.sf(ratio, k - p, nu) if nu and math.isfinite(nu) else stats.chi2.sf(chi2, k - p))
            scaled = p_fit < GOF_ALPHA
    se = None if cov is None else np.sqrt(np.maximum(np.diag(cov), 0.0))
    se_ci = None if se is None else se * (math.sqrt(chi2 / (k - p)) if scaled else 1.0)
    q95 = _quantile(0.95, nu)
    qf = _quantile(1.0 - FLOOR_ALPHA, nu)
    fs_in = float(np.max(np.abs(x[:, i])))
    fs_out = abs(s) * fs_in
    max_r = float(np.max(np.abs(r)))
    nl = 100.0 * max_r / fs_out if fs_out > 0 else float("nan")
    nl_floor = None
    if cov is not None and k > p and fs_out > 0:
        cov_r = np.diag(V) - X @ cov @ X.T
        sd_r = np.sqrt(np.maximum(np.diag(cov_r), 0.0))
        a_k = 1.0 - (1.0 - FLOOR_ALPHA) ** (1.0 / k)
        nl_floor = float(100.0 * _quantile(1.0 - a_k, nu) * np.max(sd_r) / fs_out)
    cross, cross_floor, cross_res = {}, {}, {}
    for n_, j in enumerate(others):
        cross["xyz"[j]] = float(coef[2 + n_] / s) if s != 0 else None
        if se is not None and s != 0:
            cross_floor["xyz"[j]] = float(qf * se[2 + n_] / abs(s))
            cross_res["xyz"[j]] = bool(abs(coef[2 + n_]) > qf * se[2 + n_])
    for j in range(x.shape[1]):
        if j != i and "xyz"[j] not in cross:
            cross["xyz"[j]] = None
    a_p, a_n = _side_slope(x, others, i, x[:, i] >= 0, v_rel), _side_slope(x, others, i, x[:, i] <= 0, v_rel)
    sp = None if a_p is None else float(a_p @ yi)
    sn = None if a_n is None else float(a_n @ yi)
    asym = asym_floor = None
    if sp is not None and sn is not None and (sp + sn) != 0:
        asym = float(100.0 * (sp - sn) / ((sp + sn) / 2.0))
        if V is not None:
            asym_floor = float(100.0 * qf * math.sqrt(float(np.sum((a_p - a_n) ** 2 * V))) / abs((sp + sn) / 2.0))
    return AxisFit(
        axis=i, scale_factor=s, scale_factor_ci95=None if se_ci is None else float(q95 * se_ci[1]),
        bias_rad_s=float(coef[0]), bias_ci95_rad_s=None if se_ci is None else float(q95 * se_ci[0]),
        nonlinearity_pct_fs=nl, full_scale_rad_s=fs_in, max_residual_rad_s=max_r,
        residual_rms_rad_s=float(np.sqrt(np.average(r**2, weights=w))), cross_axis=cross,
        scale_factor_positive=sp, scale_factor_negative=sn, asymmetry_pct=asym, n_points=int(k),
        regressors=["bias"] + ["xyz"[j] for j in cols], points_x=x[:, i].tolist(), points_y=yi.tolist(),
        residuals=r.tolist(), scale_factor_se=None if se_ci is None else float(se_ci[1]),
        bias_se_rad_s=None if se_ci is None else float(se_ci[0]),
        ci_dof=None if nu is None or not math.isfinite(nu) else float(nu), interval_method=method, chi2=chi2,
        chi2_dof=int(k - p), fit_p_value=p_fit, interval_scaled=scaled, nonlinearity_floor_pct_fs=nl_floor,
        nonlinearity_resolved=None if nl_floor is None else bool(nl > nl_floor),
        asymmetry_floor_pct=asym_floor,
        asymmetry_resolved=None if asym_floor is None else bool(abs(asym) > asym_floor),
        cross_axis_floor=cross_floor, cross_axis_resolved=cross_res,
        points_se=[] if V is None else np.sqrt(V).tolist())


@dataclass
class ScaleFactorResult:
    """What :func:`fit_scale_factors` found: the kept segments, the fits, the noise, what was left out."""

    segments: list
    fits: dict
    noise: dict
    excluded: list
    window_n: int

    def excluded_counts(self) -> dict:
        """``{"transient": n, "short": n}`` of the left-out segments."""
        out = {"transient": 0, "short": 0}
        for e in self.excluded:
            out[e.reason] += 1
        return out


def fit_scale_factors(ref: np.ndarray, y: np.ndarray, fs_hz: float, axes=(0, 1, 2), settle_s: float = 0.1,
                      min_settled_s: float = MIN_BLOCK_S, settled_ok: np.ndarray | None = None) -> ScaleFactorResult:
    """Segments, the noise model of each axis and the per-axis fits (module doc, steps 1-3)."""
    excluded: list = []
    segs = detect_segments(ref, fs_hz, settle_s, min_settled_s, excluded=excluded, settled_ok=settled_ok)
    noise: dict[int, SegmentNoise | None] = {i: estimate_segment_noise(y, segs, i, fs_hz, min_settled_s)
                                             for i in axes}
    win_n = max([m.block_n for m in noise.values() if m is not None] + [max(1, int(round(min_settled_s * fs_hz)))])
    kept = [s for s in segs if s.n_settled >= win_n]
    excluded += [Excluded(s.start, s.stop, "short") for s in segs if s.n_settled < win_n]
    excluded.sort(key=lambda e: e.start)
    fits: dict = {i: None for i in axes}
    if len(kept) >= 2:
        x, m, _, w = segment_means(kept, ref, y)
        for i in axes:
            nm = noise.get(i)
            var = None if nm is None else nm.mean_variance(w)
            fits[i] = fit_axis(x, m, w, i, var=var, dof=None if nm is None else nm.dof)
    return ScaleFactorResult(kept, fits, noise, excluded, win_n)
