"""Tests of gyro_sim.emulator.errors.flicker_bank: Gauss-Markov Allan variance and the flicker bank."""
from __future__ import annotations

import math

import numpy as np
import pytest

from gyro_sim.emulator.errors.flicker_bank import FLICKER_ADEV_FACTOR, flicker_bank, gauss_markov_allan_variance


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
    assert gauss_markov_allan_variance(2.0, 1.0, 1.0, 1e4) == pytest.approx(
        gauss_markov_allan_variance(2.0, 1.0), rel=1e-6
    )


@pytest.mark.parametrize("fs", [400.0, 100.0, 20.0])
def test_flicker_bank_floor_and_psd(fs):
    bank = flicker_bank(0.1, 1000.0, 2, fs)
    lo, hi = bank.flat_band_s
    # the documented flat band: within 2 % of 0.6643 B from ~2 tau_min to ~1.5 tau_max
    assert lo <= 0.21 and hi >= 1400.0, bank.flat_band_s
    taus = np.geomspace(max(lo, 0.2), 1000.0, 60)
    adev = np.sqrt(
        sum(
            gauss_markov_allan_variance(taus, T, w, fs)
            for T, w in zip(bank.corr_times_s, bank.unit_variances, strict=False)
        )
    )
    assert np.max(np.abs(adev / FLICKER_ADEV_FACTOR - 1)) < 0.02
    # one-sided PSD of the bank vs B^2 / (pi f) (IEEE 952 two-sided B^2 / (2 pi f)), inner band
    f = np.geomspace(3 / (2 * np.pi * 1000.0), 1 / (3 * 2 * np.pi * 0.1), 200)
    T = np.array(bank.corr_times_s)[None, :]
    w = np.array(bank.unit_variances)[None, :]
    S = np.sum(4 * w * T / (1 + (2 * np.pi * f[:, None] * T) ** 2), axis=1)
    assert np.max(np.abs(S * np.pi * f - 1)) < 0.05
    assert min(bank.unit_variances) > 0
