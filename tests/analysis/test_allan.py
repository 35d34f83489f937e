"""Tests of gyro_sim.analysis.allan: overlapping Allan deviation, EDF/CI and noise-term readings.

Reference data
--------------
* The 1000-point test set of W. J. Riley, "The Calculation of Time Domain
  Frequency Stability" (Hamilton Technical Services; Table III), reproduced in
  NIST SP 1065 "Handbook of Frequency Stability Analysis" (2008), Sec. 12
  (pp. 107-108): frequency data ``n_i / 2147483647`` from the portable
  Lehmer generator ``n_{i+1} = 16807 n_i mod 2147483647``, ``n_0 = 1234567890``
  (the paper lists ``n_1..n_3 = 395529916, 1209410747, 633705974``), tau0 = 1 s.
  Published overlapping ADEV at tau = 1, 10, 100: 2.922319e-01, 9.159953e-02,
  3.241343e-02.
* The 9-point "NBS14" frequency set of the same paper / SP 1065 (892, 809, 823,
  798, 671, 644, 883, 903, 677), published overlapping ADEV 91.22945 (tau = 1)
  and 85.95287 (tau = 2).
Both tables are also the reference values of allantools' own test suite
(tests/nbs14); the installed package does not ship them, so the data are
regenerated here from the recipe and the numbers typed from the tables.
"""
from __future__ import annotations

import math

import allantools
import numpy as np
import pytest

from gyro_sim.analysis.allan import (
    FLICKER_ADEV_FACTOR,
    ONE_SIGMA_CI,
    averaging_factors,
    chi2_confidence_interval,
    edf_simple,
    fit_noise_terms,
    overlapping_adev,
)
from gyro_sim.emulator.errors import ErrorModelConfig, ImuErrorModel


# --------------------------------------------------------------------------- #
# the estimator itself
# --------------------------------------------------------------------------- #
@pytest.mark.parametrize("taus", ["octave", "decade", "all", [0.01, 0.1, 0.5, 1.0, 3.3, 10.0, 49.99, 1e6]])
def test_oadev_equals_allantools(taus):
    rng = np.random.default_rng(0)
    n = 3001 if taus == "all" else 20001
    y = 0.3 * rng.standard_normal(n) + 5.0 + 1e-3 * np.cumsum(rng.standard_normal(n))
    r = overlapping_adev(y, 100.0, taus)
    t_ref, ad_ref, _, ns_ref = allantools.oadev(y, rate=100.0, data_type="freq", taus=taus)
    np.testing.assert_array_equal(r.taus_s, t_ref)
    np.testing.assert_allclose(r.adev, ad_ref, rtol=1e-9, atol=0)
    np.testing.assert_array_equal(r.n_clusters, ns_ref)


def test_multi_axis_equals_per_column():
    rng = np.random.default_rng(1)
    y = rng.standard_normal((5000, 3)) * np.array([1.0, 2.0, 3.0])
    r = overlapping_adev(y, 50.0, "octave")
    assert r.adev.shape == (len(r.taus_s), 3) and r.ci_low.shape == r.adev.shape
    for j in range(3):
        rj = overlapping_adev(y[:, j], 50.0, "octave")
        np.testing.assert_allclose(r.adev[:, j], rj.adev, rtol=1e-12)
        _, ad_ref, _, _ = allantools.oadev(y[:, j], rate=50.0, data_type="freq", taus="octave")
        np.testing.assert_allclose(rj.adev, ad_ref, rtol=1e-9)


def _riley_1000_point():
    n = [1234567890]
    for _ in range(999):
        n.append((16807 * n[-1]) % 2147483647)
    return n


def test_nist_1000_point_reference_set():
    n = _riley_1000_point()
    assert n[1:4] == [395529916, 1209410747, 633705974]   # as listed by Riley
    y = np.array(n, dtype=float) / 2147483647.0
    r = overlapping_adev(y, 1.0, [1, 10, 100])
    # published with 7 significant digits: rounding <= 5e-7 relative; 1e-6 bound
    np.testing.assert_allclose(r.adev, [2.922319e-01, 9.159953e-02, 3.241343e-02], rtol=1e-6)


def test_nbs14_9_point_reference_set():
    r = overlapping_adev([892.0, 809.0, 823.0, 798.0, 671.0, 644.0, 883.0, 903.0, 677.0], 1.0, [1, 2])
    np.testing.assert_allclose(r.adev, [91.22945, 85.95287], rtol=1e-6)
    assert list(r.n_clusters) == [8, 6]


def test_averaging_factor_grids():
    assert list(averaging_factors(100, "octave")) == [1, 2, 4, 8, 16, 32]
    assert list(averaging_factors(1000, "decade")) == [1, 2, 4, 10, 20, 40, 100, 200, 400]
    assert list(averaging_factors(11, "all")) == [1, 2, 3, 4, 5]
    lg = averaging_factors(100_000, "log", points_per_decade=10)
    assert lg[0] == 1 and lg[-1] <= 49_999 and np.all(np.diff(lg) > 0) and 35 <= len(lg) <= 48
    assert list(averaging_factors(100, [0.004, 0.02, 0.0201, 5.0], fs_hz=100.0)) == [2]
    with pytest.raises(ValueError, match="taus"):
        averaging_factors(100, "weekly")


@pytest.mark.parametrize("alpha", [2, 1, 0, -1, -2])
def test_edf_simple_matches_allantools(alpha):
    N = 10_001
    ms = [2, 3, 10, 100, 1000, 4000] if alpha == -1 else [1, 2, 3, 10, 100, 1000, 4000]
    for m in ms:
        assert edf_simple(N, m, alpha) == pytest.approx(allantools.edf_simple(N, m, alpha), rel=1e-12), m


def test_edf_flicker_m1_follows_sp1065():
    # SP 1065 Table 5: 2 (N-2)^2 / (2.3 N - 4.9) (allantools 2024.6 drops the square);
    # Greenhall's exact EDF is within 4 %
    N = 1001
    assert edf_simple(N, 1, -1) == pytest.approx(2 * (N - 2) ** 2 / (2.3 * N - 4.9), rel=1e-12)
    g = allantools.edf_greenhall(alpha=-1, d=2, m=1, N=N, overlapping=True, modified=False)
    assert edf_simple(N, 1, -1) == pytest.approx(g, rel=0.05)


def test_ci_matches_allantools_and_covers():
    for dev, edf in [(1.0, 3.0), (2.5e-3, 57.0), (1e-4, 1234.5)]:
        lo, hi = chi2_confidence_interval(dev, edf, ONE_SIGMA_CI)
        ref = allantools.confidence_interval(dev, edf, ONE_SIGMA_CI)
        assert float(lo) == pytest.approx(ref[0], rel=1e-12) and float(hi) == pytest.approx(ref[1], rel=1e-12)
    # coverage of the white-FM interval on 400 independent white channels
    rng = np.random.default_rng(2)
    y = rng.standard_normal((20_000, 400))
    r = overlapping_adev(y, 1.0, [1, 16, 256])
    true = 1.0 / np.sqrt(r.taus_s)[:, None]
    cover = np.mean((r.ci_low <= true) & (true <= r.ci_high), axis=1)
    # binomial sd sqrt(0.68 * 0.32 / 400) = 2.3 %; 4 sd = 9.3 %
    assert np.all(np.abs(cover - ONE_SIGMA_CI) < 0.093), cover


def test_bad_inputs():
    with pytest.raises(ValueError, match="fs_hz"):
        overlapping_adev(np.zeros(10), 0.0)
    with pytest.raises(ValueError, match="rate"):
        overlapping_adev(np.array([1.0, np.nan, 2.0, 3.0]), 1.0)
    with pytest.raises(ValueError, match="alpha"):
        edf_simple(100, 1, 3)
    with pytest.raises(ValueError, match="bias_method"):
        fit_noise_terms([1.0, 2.0], [1.0, 1.0], bias_method="median")


# --------------------------------------------------------------------------- #
# noise-term readings on synthetic data with known terms
# --------------------------------------------------------------------------- #
def _read(cfg, fs, n, seed):
    y = ImuErrorModel(cfg, 1, seed=seed).apply(np.zeros(n), fs)
    return overlapping_adev(y, fs).fit_noise_terms()


def _check(est, true, tol):
    assert est is not None
    assert abs(est.value / true - 1) < tol, (est.value, true)
    return est.value / true - 1


def test_reads_arw_alone():
    f = _read(ErrorModelConfig(angle_random_walk_rad_s_rthz=1e-3), 100.0, 1_000_000, seed=1)
    # 1-sigma CI of the line is 0.13 % here; 5 % is the stated accuracy (> 30 sd)
    _check(f.arw_rad_s_rthz, 1e-3, 0.05)
    arw = f.arw_rad_s_rthz
    assert arw.ci_low < 1e-3 < arw.ci_high or abs(arw.value / 1e-3 - 1) < 3 * 0.0013
    assert f.bias_instability_rad_s is None and f.rrw_rad_s_rts is None and f.quantization_rad is None


def test_reads_bias_instability_alone():
    cfg = ErrorModelConfig(bias_instability_rad_s=1e-4, bias_instability_tau_max_s=300.0)
    f = _read(cfg, 20.0, 800_000, seed=1)
    # the floor point has a flicker-FM CI of 1-5 %; the min of a long noisy floor is biased
    # low by about one point-sd, plus the bank's 2 % ripple: 15 % bound
    _check(f.bias_instability_rad_s, 1e-4, 0.15)
    lo, hi = f.bias_instability_rad_s.tau_range_s
    assert lo <= 1.0 and hi >= 100.0  # the floor spans the flat band of the bank
    assert f.arw_rad_s_rthz is None and f.rrw_rad_s_rts is None


def test_reads_bias_instability_mean_method_is_tighter():
    cfg = ErrorModelConfig(bias_instability_rad_s=1e-4, bias_instability_tau_max_s=300.0)
    y = ImuErrorModel(cfg, 1, seed=1).apply(np.zeros(800_000), 20.0)
    f = overlapping_adev(y, 20.0).fit_noise_terms(bias_method="mean")
    # EDF-weighted mean over the flat core: sd < 1 %, bank ripple 2 %
    _check(f.bias_instability_rad_s, 1e-4, 0.04)


def test_reads_rrw_alone():
    f = _read(ErrorModelConfig(rate_random_walk_rad_s_rts=1e-5), 20.0, 800_000, seed=1)
    # 1-sigma CI 0.13 %: 5 % bound is loose; 20-25 % is the stated accuracy with other terms
    _check(f.rrw_rad_s_rts, 1e-5, 0.05)
    assert f.rrw_rad_s_rts.read_at_tau_s == 3.0
    assert f.arw_rad_s_rthz is None and f.bias_instability_rad_s is None


def test_reads_combined_arw_bias_rrw():
    """N, B, K together: white meets the floor at 1 s, the RRW line at 100 s; 55 h at 10 Hz."""
    N, B, K = 1e-4, 1.5e-4, 1.73e-5
    cfg = ErrorModelConfig(
        angle_random_walk_rad_s_rthz=N,
        bias_instability_rad_s=B,
        bias_instability_tau_max_s=300.0,
        rate_random_walk_rad_s_rts=K,
    )
    f = _read(cfg, 10.0, 2_000_000, seed=1)
    # N: 2-3 short-tau points, CI 0.1 %, the floor share removed: 5 %
    _check(f.arw_rad_s_rthz, N, 0.05)
    # B: floor CI ~1 % plus the uncertainty of the removed N and K shares: 15 %
    _check(f.bias_instability_rad_s, B, 0.15)
    # K: few long-tau points (RW-FM EDF 20-700), CI 5-18 % (1 sd) over seeds: 25 %
    _check(f.rrw_rad_s_rts, K, 0.25)
    assert f.rrw_rad_s_rts.ci_low < f.rrw_rad_s_rts.value < f.rrw_rad_s_rts.ci_high
    assert f.quantization_rad is None and f.rate_ramp_rad_s2 is None


def test_combined_readings_over_seeds():
    """The stated accuracies hold on other realisations too."""
    N, B, K = 1e-4, 1.5e-4, 1.73e-5
    cfg = ErrorModelConfig(
        angle_random_walk_rad_s_rthz=N,
        bias_instability_rad_s=B,
        bias_instability_tau_max_s=300.0,
        rate_random_walk_rad_s_rts=K,
    )
    for seed in (2, 3):
        f = _read(cfg, 10.0, 2_000_000, seed=seed)
        _check(f.arw_rad_s_rthz, N, 0.05)
        _check(f.bias_instability_rad_s, B, 0.15)
        _check(f.rrw_rad_s_rts, K, 0.25)


def test_no_floor_between_two_lines():
    """White + RRW only: the bottom of the bathtub is not a bias instability."""
    f = _read(
        ErrorModelConfig(angle_random_walk_rad_s_rthz=1e-4, rate_random_walk_rad_s_rts=1e-5), 20.0, 800_000, seed=3
    )
    assert f.bias_instability_rad_s is None
    _check(f.arw_rad_s_rthz, 1e-4, 0.05)
    _check(f.rrw_rad_s_rts, 1e-5, 0.25)


def test_reads_angle_quantization():
    """Angle quantization (uniform error, quantum q dt) plus a little white noise."""
    fs, n, q = 100.0, 400_000, 1e-4
    rng = np.random.default_rng(5)
    eps = rng.uniform(-q / fs / 2, q / fs / 2, n + 1)
    y = np.diff(eps) * fs + 1e-6 * np.sqrt(fs) * rng.standard_normal(n)
    r = overlapping_adev(y, fs)
    f = r.fit_noise_terms()
    Q = q / fs / math.sqrt(12.0)  # IEEE 952: sigma = sqrt(3) Q / tau
    # white-PM EDF at m = 1..4 is ~2e5: sd 0.2 %; 3 % bound
    _check(f.quantization_rad, Q, 0.03)
    _check(f.arw_rad_s_rthz, 1e-6, 0.05)
    assert f.quantization_rad.tau_range_s[0] == pytest.approx(0.01)


def test_reads_rate_ramp():
    fs, n, R = 10.0, 400_000, 1e-7
    rng = np.random.default_rng(6)
    y = R * (np.arange(n) + 0.5) / fs + 1e-5 * np.sqrt(fs) * rng.standard_normal(n)
    f = overlapping_adev(y, fs).fit_noise_terms()
    # the ramp is deterministic; its points carry the white noise's scatter only: 10 %
    _check(f.rate_ramp_rad_s2, R, 0.10)
    _check(f.arw_rad_s_rthz, 1e-5, 0.05)


def test_fit_without_lengths_has_no_ci_and_reads_clean_curves():
    taus = np.geomspace(0.01, 1e5, 29)
    N, B, K = 1e-4, 1e-4, 1e-5  # floor meets white at 2.3 s, RRW at 130 s
    # analytic curve: white + (flat) flicker + RRW
    adev = np.sqrt(N**2 / taus + (FLICKER_ADEV_FACTOR * B) ** 2 + K**2 * taus / 3)
    f = fit_noise_terms(taus, adev)
    assert f.arw_rad_s_rthz.ci_low is None
    # exact curve: the joint refinement removes the other terms' share
    assert f.arw_rad_s_rthz.value == pytest.approx(N, rel=0.01)
    assert f.bias_instability_rad_s.value == pytest.approx(B, rel=0.01)
    assert f.rrw_rad_s_rts.value == pytest.approx(K, rel=0.01)
