"""Tests of gyro_sim.emulator.errors: IEEE 952 error terms as streaming generators.

Statistical tolerances are stated next to each assertion; they are 4 standard
errors of the estimator for the run length (derived in the comment) unless
said otherwise, so a wrong convention (e.g. a sqrt(2) in the white noise, a
point-sampled instead of period-averaged random walk) fails them by far.
"""
from __future__ import annotations

import math
import time

import numpy as np
import pytest

from gyro_sim.analysis.allan import overlapping_adev
from gyro_sim.emulator.errors import (
    FLICKER_ADEV_FACTOR,
    TERM_STREAMS,
    BiasInstability,
    BiasInstabilityConfig,
    ErrorModelConfig,
    ImuErrorModel,
    QuantizerConfig,
    Quantizer,
    RateRamp,
    RateRampConfig,
    RateRandomWalk,
    RateRandomWalkConfig,
    WhiteRateNoise,
    WhiteRateNoiseConfig,
    flicker_bank,
    gauss_markov_allan_variance,
    quantize_rate,
    saturate,
    spawn_generators,
)


# --------------------------------------------------------------------------- #
# conventions of the individual terms
# --------------------------------------------------------------------------- #
def test_white_sample_sigma_is_n_sqrt_fs():
    cfg = WhiteRateNoiseConfig(angle_random_walk_rad_s_rthz=1e-3)
    # Allan-deviation definition: sigma_sample = N sqrt(fs) (not N sqrt(fs/2))
    assert cfg.sample_sigma_rad_s(400.0) == pytest.approx(1e-3 * 20.0, rel=1e-15)
    gen = WhiteRateNoise(cfg, 400.0, 1, np.random.default_rng(0))
    assert gen.sample_variance_rad2_s2 == pytest.approx(1e-6 * 400.0, rel=1e-15)


def test_white_noise_is_an_angle_random_walk_of_n():
    """Integrated angle variance N^2 t (ensemble over 4000 channels)."""
    N, fs = 2e-3, 200.0
    gen = WhiteRateNoise(WhiteRateNoiseConfig(N), fs, 4000, np.random.default_rng(1))
    angle = np.cumsum(gen.generate(400), axis=0) / fs     # 2 s of angle, (400, 4000)
    for k in (99, 399):
        t = (k + 1) / fs
        ratio = np.mean(angle[k] ** 2) / (N**2 * t)
        # chi2 with 4000 dof: relative sd sqrt(2/4000) = 2.2 %; 4 sd = 9 %
        # (the sqrt(fs/2) convention would give 0.5)
        assert abs(ratio - 1.0) < 0.09, (t, ratio)


def test_white_noise_allan_deviation_is_n_over_sqrt_tau():
    N, fs, n = 1e-3, 100.0, 400_000
    y = WhiteRateNoise(WhiteRateNoiseConfig(N), fs, 1, np.random.default_rng(2)).generate(n)
    r = overlapping_adev(y[:, 0], fs, [0.01, 1.0, 10.0, 100.0])
    rel_sd = 1.0 / np.sqrt(2.0 * r.edf)      # sd of adev / adev for white FM
    err = r.adev / (N / np.sqrt(r.taus_s)) - 1.0
    assert np.all(np.abs(err) < 4.0 * rel_sd), (err, rel_sd)   # includes sigma(1 s) = N


def _brute_force_gm_avar(m, T, fs):
    phi = math.exp(-1.0 / (fs * T))
    i = np.arange(2 * m)
    R = phi ** np.abs(i[:, None] - i[None, :])
    c = np.r_[-np.ones(m), np.ones(m)] / m
    return 0.5 * c @ R @ c


@pytest.mark.parametrize("T, fs", [(0.01, 100.0), (1.0, 100.0), (0.1, 400.0), (1000.0, 400.0)])
def test_gauss_markov_allan_variance_closed_form(T, fs):
    for m in (1, 2, 3, 10, 40):
        exact = _brute_force_gm_avar(m, T, fs)
        # brute force loses ~1e-11 to cancellation for T fs = 4e5
        assert gauss_markov_allan_variance(m / fs, T, 1.0, fs) == pytest.approx(exact, rel=1e-9)


def test_gauss_markov_continuous_limit():
    # continuous formula: tau << T gives 2 tau / (3 T) (RRW-like), tau >> T gives 2 T / tau (white-like)
    assert gauss_markov_allan_variance(1e-4, 1.0) == pytest.approx(2e-4 / 3, rel=1e-3)
    assert gauss_markov_allan_variance(1e4, 1.0) == pytest.approx(2e-4, rel=1e-3)
    # the sampled process converges to it for T fs >> 1 and m >> 1
    assert gauss_markov_allan_variance(2.0, 1.0, 1.0, 1e4) == pytest.approx(gauss_markov_allan_variance(2.0, 1.0), rel=1e-6)


@pytest.mark.parametrize("fs", [400.0, 100.0, 20.0])
def test_flicker_bank_floor_and_psd(fs):
    bank = flicker_bank(0.1, 1000.0, 2, fs)
    lo, hi = bank.flat_band_s
    # the documented flat band: within 2 % of 0.6643 B from ~2 tau_min to ~1.5 tau_max
    assert lo <= 0.21 and hi >= 1400.0, bank.flat_band_s
    taus = np.geomspace(max(lo, 0.2), 1000.0, 60)
    adev = np.sqrt(sum(gauss_markov_allan_variance(taus, T, w, fs) for T, w in zip(bank.corr_times_s, bank.unit_variances)))
    assert np.max(np.abs(adev / FLICKER_ADEV_FACTOR - 1)) < 0.02
    # one-sided PSD of the bank vs B^2 / (pi f) (IEEE 952 two-sided B^2 / (2 pi f)), inner band
    f = np.geomspace(3 / (2 * np.pi * 1000.0), 1 / (3 * 2 * np.pi * 0.1), 200)
    T = np.array(bank.corr_times_s)[None, :]
    w = np.array(bank.unit_variances)[None, :]
    S = np.sum(4 * w * T / (1 + (2 * np.pi * f[:, None] * T) ** 2), axis=1)
    assert np.max(np.abs(S * np.pi * f - 1)) < 0.05
    assert min(bank.unit_variances) > 0


def test_bias_instability_is_stationary_with_reported_variance():
    """Ensemble over 20000 channels, default band 0.1-1000 s."""
    cfg = BiasInstabilityConfig(bias_instability_rad_s=1e-4)
    gen = BiasInstability(cfg, 100.0, 20_000, np.random.default_rng(3))
    y = gen.generate(20)
    ratio = np.mean(y**2, axis=1) / gen.sample_variance_rad2_s2
    # chi2 with 20000 dof at each time: relative sd 1 %; 4 sd = 4 %; stationary from the first sample
    assert np.all(np.abs(ratio - 1) < 0.04), ratio
    assert gen.sample_variance_rad2_s2 == pytest.approx(cfg.process_variance_rad2_s2(100.0), rel=1e-12)


def test_bias_instability_allan_floor_in_simulation():
    B, fs, n = 1e-4, 20.0, 800_000
    gen = BiasInstability(BiasInstabilityConfig(B, bias_instability_tau_max_s=300.0), fs, 1, np.random.default_rng(4))
    r = overlapping_adev(gen.generate(n)[:, 0], fs, [0.4, 1.6, 6.4, 25.6, 102.4], edf_alpha=-1)
    err = r.adev / (FLICKER_ADEV_FACTOR * B) - 1
    # flicker-FM EDF of each point, 4 sd; plus the bank's 2 % flatness
    assert np.all(np.abs(err) < 4 / np.sqrt(2 * r.edf) + 0.02), err


def test_rate_random_walk_samples_are_period_averages():
    """Allan variance at m = 1 is K^2 dt / 3 (a point-sampled walk would give K^2 dt / 2)."""
    K, fs = 1e-3, 50.0
    gen = RateRandomWalk(RateRandomWalkConfig(K), fs, 4000, np.random.default_rng(5))
    y = gen.generate(64)
    for m in (1, 4):
        ym = y.reshape(64 // m, m, 4000).mean(axis=1)
        avar = 0.5 * np.mean(np.diff(ym, axis=0) ** 2)
        # ~4000 x (64/m - 1) differences, neighbours correlated (MA(1)): relative sd < 2 %; 6 % bound
        assert avar / (K**2 * (m / fs) / 3) == pytest.approx(1.0, abs=0.06), m
    # starts at zero: variance at time t grows as K^2 t
    assert np.mean(y[-1] ** 2) / (K**2 * (63 + 1 / 3) / fs) == pytest.approx(1.0, abs=0.09)


def test_rate_ramp_values_and_blocks():
    ramp = RateRamp(RateRampConfig(2e-3), 10.0, 3)
    a = np.vstack([ramp.generate(3), ramp.generate(0), ramp.generate(4)])
    expected = 2e-3 * (np.arange(7) + 0.5) / 10.0
    assert np.array_equal(a, np.repeat(expected[:, None], 3, axis=1))


# --------------------------------------------------------------------------- #
# deterministic functions
# --------------------------------------------------------------------------- #
def test_quantize_and_saturate():
    x = np.linspace(-1, 1, 1001) * 0.0123
    q = 1e-4
    y = quantize_rate(x, q)
    assert np.all(np.abs(y - x) <= q / 2 + 1e-18)
    assert np.allclose(y / q, np.round(y / q), atol=1e-9)
    c, flags = saturate(np.array([-3.0, -1.0, 0.5, 2.5]), 2.0)
    assert np.array_equal(c, [-2.0, -1.0, 0.5, 2.0]) and np.array_equal(flags, [True, False, False, True])
    c, flags = saturate(np.array([5.0]), None)
    assert c[0] == 5.0 and not flags[0]


def test_angle_mode_quantizer_carries_the_remainder():
    q, fs, n = 1e-4, 100.0, 100_000
    rng = np.random.default_rng(6)
    x = 0.0321 + 100 * q * rng.standard_normal((n, 1))
    quant = Quantizer(QuantizerConfig(q, "angle"), 1)
    y = np.vstack([quant.apply(x[:777]), quant.apply(x[777:])])
    counts = y / q
    assert np.max(np.abs(counts - np.round(counts))) < 1e-6
    # published angle never differs from the true angle by more than half a quantum (q dt / 2)
    angle_err = np.cumsum(y - x, axis=0) / fs
    assert np.max(np.abs(angle_err)) <= q / fs / 2 * (1 + 1e-6)
    # busy input: error = first difference of a uniform angle error, variance q^2 / 6.
    # MA(1) error: relative sd of the variance estimate sqrt(3/n) = 0.55 %; 3 % bound
    assert np.var(y - x) / (q * q / 6) == pytest.approx(1.0, abs=0.03)


def test_rate_mode_quantization_error_variance():
    q, n = 1e-4, 100_000
    x = 100 * q * np.random.default_rng(7).standard_normal((n, 1))
    e = Quantizer(QuantizerConfig(q, "rate"), 1).apply(x) - x
    # uniform error q^2 / 12: relative sd of the estimate sqrt(0.8/n) = 0.3 %; 2 % bound
    assert np.var(e) / (q * q / 12) == pytest.approx(1.0, abs=0.02)


def test_axis_errors_follow_the_documented_polynomial():
    A = ((1.0, 2e-3, -1e-3), (5e-4, 1.0, 3e-3), (-2e-3, 1e-3, 1.0))
    cfg = ErrorModelConfig(
        measurement_range_rad_s=10.0, scale_factor_error_ppm=(100.0, -200.0, 300.0),
        nonlinearity_quadratic_fs=1e-3, nonlinearity_cubic_fs=-2e-3, axis_matrix=A,
    )
    model = ImuErrorModel(cfg, 3, seed=0)
    w = np.array([[1.0, -2.0, 3.0], [9.0, 0.0, -4.0], [0.0, 0.0, 0.0]])
    y = model.apply(w, 100.0)
    aw = w @ np.array(A).T
    u = aw / 10.0
    expected = (1 + np.array([100e-6, -200e-6, 300e-6])) * aw + 10.0 * (1e-3 * u**2 - 2e-3 * u**3)
    np.testing.assert_allclose(y, expected, rtol=1e-14, atol=1e-15)
    # at full scale the nonlinearity is the stated fraction of full scale
    one = ImuErrorModel(ErrorModelConfig(measurement_range_rad_s=10.0, nonlinearity_cubic_fs=-2e-3), 1, seed=0)
    assert one.apply(np.array([10.0]), 100.0)[0] - 10.0 == pytest.approx(-2e-3 * 10.0, rel=1e-9)


def test_saturation_in_the_model():
    model = ImuErrorModel(ErrorModelConfig(measurement_range_rad_s=5.0), 3, seed=0)
    out = model.apply_detailed(np.array([[6.0, -7.0, 1.0]]), 100.0)
    assert np.array_equal(out.measured_rad_s, [[5.0, -5.0, 1.0]])
    assert np.array_equal(out.saturated, [[True, True, False]])


def test_per_run_draws_have_the_configured_spread():
    cfg = ErrorModelConfig(turn_on_bias_sigma_rad_s=1e-3, scale_factor_sigma_ppm=500.0,
                           misalignment_sigma_rad=1e-3, cross_axis_sigma=2e-3)
    bias, sf, off = [], [], []
    for seed in range(300):
        m = ImuErrorModel(cfg, 3, seed=seed)
        bias.append(m.turn_on_bias_rad_s)
        sf.append(m.scale_factor_error)
        A = m.axis_matrix
        assert np.array_equal(np.diag(A), np.ones(3))
        off.append(A[~np.eye(3, dtype=bool)])
    # sd of a sample sd with k values: 1/sqrt(2k): 900 values -> 2.4 %, 1800 -> 1.7 %; 4 sd bounds
    assert np.std(bias) / 1e-3 == pytest.approx(1.0, abs=0.10)
    assert np.std(sf) / 500e-6 == pytest.approx(1.0, abs=0.10)
    assert np.std(off) / math.hypot(1e-3, 2e-3) == pytest.approx(1.0, abs=0.07)


# --------------------------------------------------------------------------- #
# the combined model: streaming, reproducibility, independence, variance
# --------------------------------------------------------------------------- #
FULL = dict(
    angle_random_walk_rad_s_rthz=1e-3, bias_instability_rad_s=1e-4, rate_random_walk_rad_s_rts=1e-4,
    rate_ramp_rad_s2=1e-5, turn_on_bias_sigma_rad_s=1e-2, quantum_rad_s=1e-3, measurement_range_rad_s=2.0,
    scale_factor_sigma_ppm=1000.0, nonlinearity_quadratic_fs=1e-3, nonlinearity_cubic_fs=-1e-3,
    misalignment_sigma_rad=1e-3, cross_axis_sigma=1e-3,
)


@pytest.mark.parametrize("mode", ["off", "rate", "angle"])
def test_blocks_of_any_size_are_bit_identical(mode):
    # "off": no quantizer, so that not even a last-bit difference can hide behind rounding
    cfg = ErrorModelConfig(**FULL).replace(quantum_rad_s=0.0 if mode == "off" else FULL["quantum_rad_s"],
                                           quantization_mode="rate" if mode == "off" else mode)
    n, fs = 100_003, 200.0
    rng = np.random.default_rng(8)
    w = 1.5 * np.sin(np.arange(n)[:, None] * np.array([1e-3, 2e-3, 3e-3])) + 0.6 * rng.standard_normal((n, 3))
    one = ImuErrorModel(cfg, 3, seed=42).apply(w, fs)
    split = ImuErrorModel(cfg, 3, seed=42)
    sizes = [0, 1, 2, 3, 7, 1000, 32767, 32768, 32769]
    parts, k = [], 0
    while k < n:
        s = sizes[len(parts) % len(sizes)] if len(parts) < 40 else int(rng.integers(1, 5000))
        parts.append(split.apply(w[k:k + s], fs))
        k += s
    assert np.array_equal(one, np.vstack(parts))
    assert np.any(np.abs(w) > 2.0) and np.max(np.abs(one)) <= 2.0 + 1.5e-3   # saturation exercised (+ one quantum)


def test_same_seed_identical_different_seed_different():
    cfg = ErrorModelConfig(**FULL)
    w = np.zeros((5000, 3))
    a = ImuErrorModel(cfg, 3, seed=1).apply(w, 100.0)
    b = ImuErrorModel(cfg, 3, seed=1).apply(w, 100.0)
    c = ImuErrorModel(cfg, 3, seed=np.random.SeedSequence(1)).apply(w, 100.0)
    d = ImuErrorModel(cfg, 3, seed=2).apply(w, 100.0)
    assert np.array_equal(a, b) and np.array_equal(a, c)
    assert np.mean(a == d) < 0.01


def test_adding_a_term_never_changes_the_other_streams():
    w = np.zeros((3000, 3))
    only_white = ImuErrorModel(ErrorModelConfig(angle_random_walk_rad_s_rthz=1e-3), 3, seed=9)
    everything = ImuErrorModel(ErrorModelConfig(**FULL), 3, seed=9)
    a = only_white.apply_detailed(w, 100.0).components["white"]
    b = everything.apply_detailed(w, 100.0).components["white"]
    assert np.array_equal(a, b)


def test_terms_and_axes_are_independent():
    cfg = ErrorModelConfig(angle_random_walk_rad_s_rthz=1e-3, bias_instability_rad_s=1e-3,
                           bias_instability_tau_max_s=10.0, rate_random_walk_rad_s_rts=1e-3)
    n = 200_000
    comp = ImuErrorModel(cfg, 3, seed=10).apply_detailed(np.zeros((n, 3)), 100.0).components
    white = comp["white"]
    others = [white[:, 1], white[:, 2], comp["bias_instability"][:, 0], comp["bias_instability"][:, 1],
              comp["rate_random_walk"][:, 0], comp["rate_random_walk"][:, 2]]
    # the correlation of a white series with any independent series has sd 1/sqrt(n)
    for o in others:
        assert abs(np.corrcoef(white[:, 0], o)[0, 1]) < 4 / np.sqrt(n)
    # innovations of the two coloured terms, across terms and axes (both nearly white after differencing)
    d_bias = np.diff(comp["bias_instability"], axis=0)
    d_rrw = np.diff(comp["rate_random_walk"], axis=0)
    for x, y in [(d_bias[:, 0], d_rrw[:, 0]), (d_bias[:, 0], d_bias[:, 1]), (d_rrw[:, 1], d_rrw[:, 2])]:
        assert abs(np.corrcoef(x, y)[0, 1]) < 4 * np.sqrt(1.5 / n)   # MA(1) terms: variance factor <= 1.5


def test_spawn_generators_is_keyed_by_name():
    a = spawn_generators(123, ["white", "bias_instability"])
    b = spawn_generators(np.random.SeedSequence(123), ["rate_random_walk", "bias_instability", "white"])
    xa, xb = a["white"].standard_normal(1000), b["white"].standard_normal(1000)
    assert np.array_equal(xa, xb)
    y = b["bias_instability"].standard_normal(1000)
    assert abs(np.corrcoef(xa, y)[0, 1]) < 4 / np.sqrt(1000)
    # distinct from the ordinary spawned children and from the root stream
    child = np.random.default_rng(np.random.SeedSequence(123).spawn(1)[0]).standard_normal(1000)
    root = np.random.default_rng(123).standard_normal(1000)
    assert not np.array_equal(xa, child) and not np.array_equal(xa, root)
    with pytest.raises(TypeError):
        spawn_generators(np.random.default_rng(0), ["white"])


def test_sample_variance_matches_long_run():
    """White + bias instability + rate quantization over one hour at 100 Hz, 3 axes."""
    N, B, q, fs, n = 1e-4, 1e-3, 1e-5, 100.0, 360_000
    cfg = ErrorModelConfig(angle_random_walk_rad_s_rthz=N, bias_instability_rad_s=B,
                           bias_instability_tau_min_s=0.01, bias_instability_tau_max_s=1.0, quantum_rad_s=q)
    model = ImuErrorModel(cfg, 3, seed=11)
    y = model.apply(np.zeros((n, 3)), fs)
    reported = model.sample_variance_rad2_s2(fs)
    brk = model.variance_breakdown(fs)
    assert reported.shape == (3,)
    assert brk["white_rad2_s2"] == pytest.approx(N * N * fs) and brk["quantization_rad2_s2"] == pytest.approx(q * q / 12)
    assert brk["bias_instability_rad2_s2"] > brk["white_rad2_s2"]   # the coloured part dominates: it is tested
    # sd of the sample variance of a Gaussian stationary series: sqrt(2/n sum_k R(k)^2)
    bank = cfg.bias_instability().bank(fs)
    phi = np.exp(-1 / (fs * np.array(bank.corr_times_s)))
    v = B * B * np.array(bank.unit_variances)
    sw = brk["white_rad2_s2"] + brk["quantization_rad2_s2"]
    sum_r2 = sw**2 + 2 * sw * v.sum() + np.sum(np.outer(v, v) * (1 + np.outer(phi, phi)) / (1 - np.outer(phi, phi)))
    sd = np.sqrt(2 / n * sum_r2)
    assert np.all(np.abs(np.var(y, axis=0) - reported) < 4 * sd), (np.var(y, axis=0), reported, sd)
    # excluded terms are reported separately, not in the variance
    rrw = ImuErrorModel(ErrorModelConfig(rate_random_walk_rad_s_rts=1e-3, turn_on_bias_sigma_rad_s=1.0), 1, seed=0)
    assert rrw.sample_variance_rad2_s2(fs)[0] == 0.0
    assert rrw.variance_breakdown(fs)["rrw_variance_growth_rad2_s3"] == pytest.approx(1e-6)


def test_non_finite_input_names_the_axis_and_leaves_state_untouched():
    cfg = ErrorModelConfig(**FULL)
    ref = ImuErrorModel(cfg, 3, seed=5)
    m = ImuErrorModel(cfg, 3, seed=5)
    w = np.zeros((100, 3))
    bad = w.copy()
    bad[17, 1] = np.nan
    with pytest.raises(ValueError, match=r"axis 1"):
        m.apply(bad, 100.0)
    with pytest.raises(ValueError, match="fs_hz"):
        m.apply(w, -1.0)
    assert np.array_equal(m.apply(w, 100.0), ref.apply(w, 100.0))
    with pytest.raises(ValueError, match="fs_hz"):
        m.apply(w, 50.0)   # bound to 100 Hz
    with pytest.raises(ValueError, match="shape"):
        m.apply(np.zeros((10, 2)), 100.0)


def test_one_hour_400hz_triaxial_is_fast():
    cfg = ErrorModelConfig(**FULL)
    n = 400 * 3600
    w = np.zeros((n, 3))
    ImuErrorModel(cfg, 3, seed=0).apply(w[:10], 400.0)   # calibrates (and caches) the flicker bank
    t0 = time.perf_counter()
    y = ImuErrorModel(cfg, 3, seed=0).apply(w, 400.0)
    dt = time.perf_counter() - t0
    print(f"one hour, 400 Hz, 3 axes, all terms: {dt:.2f} s")
    assert y.shape == (n, 3)
    assert dt < 5.0   # about 1.3 s on the development machine (2 cores)


# --------------------------------------------------------------------------- #
# configuration validation
# --------------------------------------------------------------------------- #
BAD = [
    ("angle_random_walk_rad_s_rthz", -1e-3),
    ("angle_random_walk_rad_s_rthz", float("nan")),
    ("bias_instability_rad_s", -1e-5),
    ("bias_instability_rad_s", float("inf")),
    ("bias_instability_tau_min_s", 0.0),
    ("bias_instability_tau_max_s", 0.05),          # below tau_min = 0.1
    ("bias_instability_poles_per_decade", 0),
    ("bias_instability_poles_per_decade", 2.5),
    ("rate_random_walk_rad_s_rts", -1e-6),
    ("rate_ramp_rad_s2", -1e-9),
    ("turn_on_bias_sigma_rad_s", -1e-3),
    ("quantum_rad_s", -1e-6),
    ("quantization_mode", "floor"),
    ("measurement_range_rad_s", 0.0),
    ("measurement_range_rad_s", -35.0),
    ("scale_factor_sigma_ppm", -10.0),
    ("scale_factor_error_ppm", -2e6),
    ("scale_factor_error_ppm", (1.0, 2.0)),
    ("nonlinearity_cubic_fs", 1e-3),               # no measurement range (full scale)
    ("nonlinearity_quadratic_fs", "big"),
    ("misalignment_sigma_rad", -1e-3),
    ("cross_axis_sigma", -1e-3),
    ("axis_matrix", ((1.0, 0.0), (0.0, 1.0))),
]


@pytest.mark.parametrize("field, value", BAD)
def test_bad_config_raises_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field) as exc:
        ErrorModelConfig(**{field: value})
    assert repr(value)[:6] in str(exc.value) or field == "axis_matrix"


def test_more_bad_combinations():
    with pytest.raises(ValueError, match="nonlinearity_cubic_fs"):
        ErrorModelConfig(measurement_range_rad_s=10.0, nonlinearity_cubic_fs=1.5)
    with pytest.raises(ValueError, match="axis_matrix"):
        ErrorModelConfig(axis_matrix=np.eye(3).tolist(), misalignment_sigma_rad=1e-3)
    with pytest.raises(ValueError, match="n_axes"):
        ImuErrorModel(ErrorModelConfig(), n_axes=2)
    with pytest.raises(ValueError, match="n_axes"):
        ImuErrorModel(ErrorModelConfig(misalignment_sigma_rad=1e-3), n_axes=1)
    assert ErrorModelConfig().replace(bias_instability_rad_s=1e-5).bias_instability_rad_s == 1e-5
    with pytest.raises(ValueError, match="bias_instability_rad_s"):
        ErrorModelConfig().replace(bias_instability_rad_s=-1.0)


def test_defaults_are_off_and_identity():
    m = ImuErrorModel(None, 3, seed=0)
    w = np.random.default_rng(0).standard_normal((1000, 3))
    assert np.array_equal(m.apply(w, 100.0), w)
    assert np.all(m.sample_variance_rad2_s2(100.0) == 0)
    assert set(TERM_STREAMS) >= {"white", "bias_instability", "rate_random_walk"}
