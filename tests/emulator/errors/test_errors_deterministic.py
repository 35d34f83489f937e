"""Tests of gyro_sim.emulator.errors.deterministic: axis errors, ramp, per-run draws, saturation, quantisation."""
from __future__ import annotations

import math

import numpy as np
import pytest

from gyro_sim.emulator.errors.deterministic import Quantizer, RateRamp, quantize_rate, saturate
from gyro_sim.emulator.errors.model import ErrorModelConfig, ImuErrorModel


def test_rate_ramp_values_and_blocks():
    ramp = RateRamp(ErrorModelConfig(rate_ramp_rad_s2=2e-3), 10.0, 3)
    a = np.vstack([ramp.generate(3), ramp.generate(0), ramp.generate(4)])
    expected = 2e-3 * (np.arange(7) + 0.5) / 10.0
    assert np.array_equal(a, np.repeat(expected[:, None], 3, axis=1))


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
    quant = Quantizer(ErrorModelConfig(quantum_rad_s=q, quantization_mode="angle"), 1)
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
    e = Quantizer(ErrorModelConfig(quantum_rad_s=q, quantization_mode="rate"), 1).apply(x) - x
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
    # the node's fast path gives the same
    assert model.clip_only
    x = np.array([[6.0, -7.0, 1.0], [0.5, 5.0, -5.5]])
    clipped, sat = model.clip(x)
    ref, ref_sat = ImuErrorModel(ErrorModelConfig(measurement_range_rad_s=5.0), 3, seed=0).apply_with_flags(x, 100.0)
    assert np.array_equal(clipped, ref) and np.array_equal(sat, ref_sat)
    # bound, the passive model's apply_with_flags is clip's result; its checks still hold
    again, again_sat = model.apply_with_flags(x, 100.0)
    assert np.array_equal(again, ref) and np.array_equal(again_sat, ref_sat)
    with pytest.raises(ValueError, match="not finite"):
        model.apply_with_flags(np.array([[np.nan, 0.0, 0.0]]), 100.0)
    with pytest.raises(ValueError, match="fs_hz"):
        model.apply_with_flags(x, 200.0)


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
