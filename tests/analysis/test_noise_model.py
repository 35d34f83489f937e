"""The noise model of the settled segments, and the noise floors of nonlinearity, asymmetry and cross-axis.

Independent references: a moving-average process whose autocovariance is known in closed form (the
segment-mean variance against the Toeplitz sum, the ARW interval's coverage), and Monte Carlo of the
linear model with known per-point variances (the floors' false-alarm rate, the analytic standard errors
against the spread of the estimates).
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from gyro_sim.analysis.noise_model import estimate_segment_noise, sokal_window
from gyro_sim.analysis.scale_factor import FLOOR_ALPHA, Segment, fit_axis

FS = 400.0
#: MA(3) taps: a short-correlated noise with negative lags, like the filtered device noise (tau_int ~ 2.7)
TAPS = np.array([1.0, 0.9, 0.4, -0.3])


def _ma(rng, n):
    w = rng.standard_normal(n + len(TAPS) - 1)
    return np.convolve(w, TAPS, mode="valid")


def _gamma(k):
    return float(np.sum(TAPS[: len(TAPS) - k] * TAPS[k:])) if k < len(TAPS) else 0.0


def _segments(n_seg, length, settle=10):
    return [Segment(a, a + length, a + settle, (0.0, 0.0, 0.0)) for a in range(0, n_seg * length, length)]


def test_block_means_estimate_the_toeplitz_variance():
    """The blocks estimate v(b) = sum_{|k|<b} (b - |k|) gamma_k / b^2 (the Toeplitz sum, gamma known): b s^2 lies in
    the 99.9 % chi-square band of b v(b), which is S0 up to D(b) / b (module doc, step 3)."""
    rng = np.random.default_rng(np.random.SeedSequence(1))
    y = np.zeros((40 * 400, 3))
    y[:, 0] = _ma(rng, len(y))
    m = estimate_segment_noise(y, _segments(40, 400), 0, FS)
    b = m.block_n
    v_b = sum((b - abs(k)) * _gamma(abs(k)) for k in range(-b + 1, b)) / b**2
    s0, d = sum(_gamma(abs(k)) for k in range(-3, 4)), 2 * sum(k * _gamma(k) for k in range(1, 4))
    assert b * v_b == pytest.approx(s0 - d / b, rel=1e-12)
    assert m.lag_window >= 3 and b >= 2 * m.lag_window and b == 40
    band = stats.chi2.interval(0.999, m.dof)
    assert band[0] / m.dof < m.block_var / v_b < band[1] / m.dof
    assert m.mean_variance(2 * b) == pytest.approx(m.s0 / (2 * b), rel=1e-12)


def test_arw_interval_covers_the_truth():
    """300 independent MA runs (40 segments of 0.25 s): the 95 % ARW interval covers N = sqrt(S0 / fs) in a
    count inside the central 99.9 % binomial region (the estimate's D(b) / (2 b S0) = 0.3 % bias included)."""
    s0 = float(np.sum(TAPS) ** 2)
    truth = math.sqrt(s0 / FS)
    seeds = np.random.SeedSequence(7).spawn(300)
    k = 0
    for ss in seeds:
        rng = np.random.default_rng(ss)
        y = np.zeros((40 * 100, 3))
        y[:, 0] = 0.3 + _ma(rng, len(y))
        lo, hi = estimate_segment_noise(y, _segments(40, 100), 0, FS).arw_interval(0.95)
        k += lo <= truth <= hi
    lo_k, hi_k = stats.binom.interval(0.999, len(seeds), 0.95)
    assert lo_k <= k <= hi_k, k


def test_sokal_window():
    acov = np.array([_gamma(k) for k in range(30)])
    m = sokal_window(acov)
    tau = 1 + 2 * np.sum(acov[1:m + 1]) / acov[0]
    assert m >= 3 * tau and (m - 1) < 3 * (1 + 2 * np.sum(acov[1:m]) / acov[0])
    assert sokal_window(np.zeros(5)) == 1


# ---------------------------------------------------------------- noise floors
def _design():
    """12 segment means on three independently varied axes (levels in rad/s), known per-point variances."""
    rng = np.random.default_rng(np.random.SeedSequence(3))
    x = rng.uniform(-1.0, 1.0, (12, 3))
    x[0] = 0.0
    var = rng.uniform(0.5, 2.0, 12) * 1e-4
    return x, var


def _draw(rng, x, var, S=1.02, b=0.01, cross=(0.0, 0.0), cubic=0.0, neg_slope=None):
    xi = x[:, 0]
    slope = np.where(xi < 0, S if neg_slope is None else neg_slope, S)
    y = np.zeros_like(x)
    y[:, 0] = b + slope * xi + cross[0] * x[:, 1] + cross[1] * x[:, 2] + cubic * xi**3
    y[:, 0] += np.sqrt(var) * rng.standard_normal(len(xi))
    return y


def test_floors_false_alarm_rate_and_analytic_standard_errors():
    """A linear device: over 4000 draws no figure reads resolved more often than FLOOR_ALPHA allows (expected
    0.33 per figure; <= 4 accepted, Poisson tail 5e-4), and the analytic standard errors match the spread of the
    estimates (within 5 %, the scatter of a 4000-draw standard deviation being 1.1 %)."""
    x, var = _design()
    w = np.full(len(x), 100.0)
    rng = np.random.default_rng(np.random.SeedSequence(11))
    hits = {"nl": 0, "asym": 0, "y": 0, "z": 0}
    est = {"sf": [], "cy": [], "asym": []}
    f = None
    for _ in range(4000):
        f = fit_axis(x, _draw(rng, x, var), w, 0, var=var, dof=math.inf)
        hits["nl"] += f.nonlinearity_resolved
        hits["asym"] += f.asymmetry_resolved
        hits["y"] += f.cross_axis_resolved["y"]
        hits["z"] += f.cross_axis_resolved["z"]
        est["sf"].append(f.scale_factor)
        est["cy"].append(f.cross_axis["y"] * f.scale_factor)
        est["asym"].append(f.asymmetry_pct)
    assert all(v <= 4 for v in hits.values()), hits
    q = stats.norm.ppf(1 - FLOOR_ALPHA / 2)
    assert np.std(est["sf"]) == pytest.approx(f.scale_factor_se, rel=0.05)
    assert np.std(est["cy"]) == pytest.approx(f.cross_axis_floor["y"] * f.scale_factor / q, rel=0.05)
    assert np.std(est["asym"]) == pytest.approx(f.asymmetry_floor_pct / q, rel=0.05)


def test_real_terms_are_resolved():
    """Injected cubic nonlinearity, asymmetry and cross-coupling, each several floors large, read resolved."""
    x, var = _design()
    w = np.full(len(x), 100.0)
    rng = np.random.default_rng(np.random.SeedSequence(5))
    f0 = fit_axis(x, _draw(rng, x, var), w, 0, var=var, dof=math.inf)
    assert not (f0.nonlinearity_resolved or f0.asymmetry_resolved or any(f0.cross_axis_resolved.values()))
    f = fit_axis(x, _draw(rng, x, var, cubic=1.0), w, 0, var=var, dof=math.inf)
    assert f.nonlinearity_resolved and f.nonlinearity_pct_fs > 2 * f.nonlinearity_floor_pct_fs
    assert f.interval_scaled  # the segment means scatter beyond the noise: the intervals say so
    f = fit_axis(x, _draw(rng, x, var, neg_slope=0.6), w, 0, var=var, dof=math.inf)
    assert f.asymmetry_resolved and f.asymmetry_pct > 2 * f0.asymmetry_floor_pct
    f = fit_axis(x, _draw(rng, x, var, cross=(0.05, 0.0)), w, 0, var=var, dof=math.inf)
    assert f.cross_axis_resolved["y"] and not f.cross_axis_resolved["z"]
    assert f.cross_axis["y"] == pytest.approx(0.05 / 1.02, abs=3 * f.cross_axis_floor["y"] / 3.94)
