"""Tests of gyro_sim.emulator.errors.stochastic: white rate noise, bias instability, rate random walk.

Statistical tolerances are stated next to each assertion; they are 4 standard
errors of the estimator for the run length (derived in the comment) unless
said otherwise, so a wrong convention (e.g. a sqrt(2) in the white noise, a
point-sampled instead of period-averaged random walk) fails them by far.
"""
from __future__ import annotations

import numpy as np
import pytest

from gyro_sim.analysis.allan import overlapping_adev
from gyro_sim.emulator.errors.flicker_bank import FLICKER_ADEV_FACTOR
from gyro_sim.emulator.errors.model import ErrorModelConfig
from gyro_sim.emulator.errors.stochastic import (
    BiasInstability,
    RateRandomWalk,
    WhiteRateNoise,
    bias_instability_variance_rad2_s2,
    white_sample_sigma_rad_s,
)


def test_white_sample_sigma_is_n_sqrt_fs():
    cfg = ErrorModelConfig(angle_random_walk_rad_s_rthz=1e-3)
    # Allan-deviation definition: sigma_sample = N sqrt(fs) (not N sqrt(fs/2))
    assert white_sample_sigma_rad_s(cfg, 400.0) == pytest.approx(1e-3 * 20.0, rel=1e-15)
    gen = WhiteRateNoise(cfg, 400.0, 1, np.random.default_rng(0))
    assert gen.sample_variance_rad2_s2 == pytest.approx(1e-6 * 400.0, rel=1e-15)


def test_white_noise_is_an_angle_random_walk_of_n():
    """Integrated angle variance N^2 t (ensemble over 4000 channels)."""
    N, fs = 2e-3, 200.0
    gen = WhiteRateNoise(ErrorModelConfig(angle_random_walk_rad_s_rthz=N), fs, 4000, np.random.default_rng(1))
    angle = np.cumsum(gen.generate(400), axis=0) / fs     # 2 s of angle, (400, 4000)
    for k in (99, 399):
        t = (k + 1) / fs
        ratio = np.mean(angle[k] ** 2) / (N**2 * t)
        # chi2 with 4000 dof: relative sd sqrt(2/4000) = 2.2 %; 4 sd = 9 %
        # (the sqrt(fs/2) convention would give 0.5)
        assert abs(ratio - 1.0) < 0.09, (t, ratio)


def test_white_noise_allan_deviation_is_n_over_sqrt_tau():
    N, fs, n = 1e-3, 100.0, 400_000
    y = WhiteRateNoise(ErrorModelConfig(angle_random_walk_rad_s_rthz=N), fs, 1, np.random.default_rng(2)).generate(n)
    r = overlapping_adev(y[:, 0], fs, [0.01, 1.0, 10.0, 100.0])
    rel_sd = 1.0 / np.sqrt(2.0 * r.edf)      # sd of adev / adev for white FM
    err = r.adev / (N / np.sqrt(r.taus_s)) - 1.0
    assert np.all(np.abs(err) < 4.0 * rel_sd), (err, rel_sd)   # includes sigma(1 s) = N


def test_bias_instability_is_stationary_with_reported_variance():
    """Ensemble over 20000 channels, default band 0.1-1000 s."""
    cfg = ErrorModelConfig(bias_instability_rad_s=1e-4)
    gen = BiasInstability(cfg, 100.0, 20_000, np.random.default_rng(3))
    y = gen.generate(20)
    ratio = np.mean(y**2, axis=1) / gen.sample_variance_rad2_s2
    # chi2 with 20000 dof at each time: relative sd 1 %; 4 sd = 4 %; stationary from the first sample
    assert np.all(np.abs(ratio - 1) < 0.04), ratio
    assert gen.sample_variance_rad2_s2 == pytest.approx(bias_instability_variance_rad2_s2(cfg, 100.0), rel=1e-12)


def test_bias_instability_allan_floor_in_simulation():
    B, fs, n = 1e-4, 20.0, 800_000
    cfg = ErrorModelConfig(bias_instability_rad_s=B, bias_instability_tau_max_s=300.0)
    gen = BiasInstability(cfg, fs, 1, np.random.default_rng(4))
    r = overlapping_adev(gen.generate(n)[:, 0], fs, [0.4, 1.6, 6.4, 25.6, 102.4], edf_alpha=-1)
    err = r.adev / (FLICKER_ADEV_FACTOR * B) - 1
    # flicker-FM EDF of each point, 4 sd; plus the bank's 2 % flatness
    assert np.all(np.abs(err) < 4 / np.sqrt(2 * r.edf) + 0.02), err


def test_rate_random_walk_samples_are_period_averages():
    """Allan variance at m = 1 is K^2 dt / 3 (a point-sampled walk would give K^2 dt / 2)."""
    K, fs = 1e-3, 50.0
    gen = RateRandomWalk(ErrorModelConfig(rate_random_walk_rad_s_rts=K), fs, 4000, np.random.default_rng(5))
    y = gen.generate(64)
    for m in (1, 4):
        ym = y.reshape(64 // m, m, 4000).mean(axis=1)
        avar = 0.5 * np.mean(np.diff(ym, axis=0) ** 2)
        # ~4000 x (64/m - 1) differences, neighbours correlated (MA(1)): relative sd < 2 %; 6 % bound
        assert avar / (K**2 * (m / fs) / 3) == pytest.approx(1.0, abs=0.06), m
    # starts at zero: variance at time t grows as K^2 t
    assert np.mean(y[-1] ** 2) / (K**2 * (63 + 1 / 3) / fs) == pytest.approx(1.0, abs=0.09)
