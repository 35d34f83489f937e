"""Tests of gyro_sim.emulator.errors.model: the combined model and its configuration.

Streaming, reproducibility, independence of the streams, the reported
variances, and the validation of :class:`ErrorModelConfig` (messages
``field=value: reason``). Statistical tolerances are 4 standard errors of the
estimator unless said otherwise (derived in the comments).
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from gyro_sim.emulator import errors
from gyro_sim.emulator.errors.model import TERM_STREAMS, ErrorModelConfig, ImuErrorModel
from gyro_sim.emulator.errors.stochastic import bias_instability_bank
from gyro_sim.validation import ParameterError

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
    assert brk["white_rad2_s2"] == pytest.approx(N * N * fs) and brk["quantization_rad2_s2"] == pytest.approx(
        q * q / 12
    )
    assert brk["bias_instability_rad2_s2"] > brk["white_rad2_s2"]  # the coloured part dominates: it is tested
    # sd of the sample variance of a Gaussian stationary series: sqrt(2/n sum_k R(k)^2)
    bank = bias_instability_bank(cfg, fs)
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
        m.apply(w, 50.0)  # bound to 100 Hz
    with pytest.raises(ValueError, match="shape"):
        m.apply(np.zeros((10, 2)), 100.0)


def test_ten_minutes_400hz_triaxial_in_one_call():
    """Ten minutes at 400 Hz, 3 axes, every term, in one call: the right shape, finite, and the same as
    two five-minute calls (its speed is a benchmark's business, not a unit test's)."""
    cfg = ErrorModelConfig(**FULL)
    n = 400 * 600
    w = np.zeros((n, 3))
    y = ImuErrorModel(cfg, 3, seed=0).apply(w, 400.0)
    assert y.shape == (n, 3) and np.isfinite(y).all()
    m = ImuErrorModel(cfg, 3, seed=0)
    halves = np.concatenate([m.apply(w[:n // 2], 400.0), m.apply(w[n // 2:], 400.0)])
    assert np.allclose(halves, y, rtol=0, atol=1e-12 * np.abs(y).max())


# --------------------------------------------------------------------------- #
# configuration validation
# --------------------------------------------------------------------------- #
BAD = [
    ("angle_random_walk_rad_s_rthz", -1e-3),
    ("angle_random_walk_rad_s_rthz", float("nan")),
    ("bias_instability_rad_s", -1e-5),
    ("bias_instability_rad_s", float("inf")),
    ("bias_instability_tau_min_s", 0.0),
    ("bias_instability_tau_max_s", 0.05),  # below tau_min = 0.1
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
    ("nonlinearity_cubic_fs", 1e-3),  # no measurement range (full scale)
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


def test_poles_per_decade_upper_bound():
    with pytest.raises(ParameterError, match=r"bias_instability_poles_per_decade=11: must be an integer in \[1, 10\]"):
        ErrorModelConfig(bias_instability_poles_per_decade=11)
    assert ErrorModelConfig(bias_instability_poles_per_decade=10).bias_instability_poles_per_decade == 10


def test_signed_coefficients_are_normalised():
    cfg = ErrorModelConfig(scale_factor_error_ppm=5, axis_matrix=np.eye(3))
    assert cfg.scale_factor_error_ppm == (5.0,)
    assert cfg.axis_matrix == ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    assert cfg.replace(quantum_rad_s=1e-3).axis_matrix == cfg.axis_matrix


def test_package_reexports_the_model_api():
    assert errors.ErrorModelConfig is ErrorModelConfig and errors.ImuErrorModel is ImuErrorModel
    assert sorted(errors.__all__) == ["AccelErrorModel", "AccelErrorModelConfig", "ErrorModelConfig",
                                      "ErrorModelOutput", "ImuErrorModel"]
    # every error parameter is a field of the one config, with its default
    names = [f.name for f in dataclasses.fields(ErrorModelConfig)]
    assert len(names) == len(set(names)) == 18
