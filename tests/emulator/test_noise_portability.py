"""One seed, one noise realisation, whichever LAPACK kernel decomposed the noise (axis_maps.canonical_signs).

The noise bases and factors are eigenvectors, defined up to their signs; which sign LAPACK returns depends
on its kernel (AVX2 or AVX-512 code, the BLAS core). Here the other kernel is stood in for by LAPACK's other
symmetric eigensolvers (``scipy.linalg.eigh`` with ``driver="evr"`` and ``"ev"``: on the default device's
basis they return 21 and 13 of its 36 columns with the other sign, measured): a run must give the same
numbers with them to the rounding of the decomposition, 1e-9 of full scale (measured 4e-13 to 1.2e-12; the
closed-loop drive's 46-direction basis 3e-12 and 3.4e-10); without the sign rule the realisations differ
by the noise itself (~0.3 rad/s a sample).
"""
from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg

from gyro_sim.emulator import EmulatorConfig, GyroEmulator
from gyro_sim.emulator.axis_maps import canonical_signs
from gyro_sim.physics.params import DeviceParams

SKEW = DeviceParams(cross_section_skew_rad=math.radians(0.01))


def _profile(n: int) -> np.ndarray:
    t = np.arange(n) / 400.0
    return np.stack([0.5 + 2.0 * np.sin(2 * np.pi * 3 * t), -0.7 + 0.2 * np.cos(2 * np.pi * 11 * t),
                     np.where(t > 0.1, 40.0, 0.0)], 1)  # the third axis beyond the series' reach: the exact factor


def _run(kw: dict, monkeypatch=None, driver=None, one_period: bool = False) -> np.ndarray:
    if driver is not None:
        monkeypatch.setattr(np.linalg, "eigh", lambda a: scipy.linalg.eigh(a, driver=driver))
    emu = GyroEmulator(EmulatorConfig.make(**kw), seed=11)
    w = _profile(240)
    if one_period:
        return np.concatenate([emu.run(w[k:k + 1]).rate_rad_s for k in range(len(w))])
    return emu.run(w).rate_rad_s


CASES = {
    "default, batch": (dict(), False),
    "default, one-period calls": (dict(), True),
    "real device (skew), batch": (dict(device=SKEW), False),
    "real device, closed-loop drive": (dict(device=SKEW, drive_mode="closed_loop"), False),
}


@pytest.mark.parametrize("name", sorted(CASES))
@pytest.mark.parametrize("driver", ["evr", "ev"])
def test_a_seed_gives_one_realisation_whatever_the_eigensolver(name, driver, monkeypatch):
    kw, one = CASES[name]
    ref = _run(kw, one_period=one)
    got = _run(kw, monkeypatch, driver, one)
    full_scale = np.abs(ref).max()
    assert np.abs(ref).std() > 0.1  # noisy: a realisation to tell apart
    assert np.abs(got - ref).max() < 1e-9 * full_scale, (name, driver, np.abs(got - ref).max())


def test_canonical_signs_truth_table():
    """The entry of largest magnitude comes out positive; a near-tie (within 1e-6) goes to the first such entry;
    a column's magnitudes and the columns' order never change."""
    V = np.array([[0.6, -0.5, 0.7071067811865476, 0.0],
                  [-0.8, 0.1, -0.7071067811865475, 0.0],
                  [0.0, -0.86, 0.0, -1.0]])
    W = canonical_signs(V)
    np.testing.assert_array_equal(W[:, 0], [-0.6, 0.8, 0.0])
    np.testing.assert_array_equal(W[:, 1], [0.5, -0.1, 0.86])
    np.testing.assert_array_equal(W[:, 2], V[:, 2])  # the near-tie: the first entry, already positive
    np.testing.assert_array_equal(W[:, 3], [0.0, 0.0, 1.0])
    np.testing.assert_array_equal(canonical_signs(-V), W)
