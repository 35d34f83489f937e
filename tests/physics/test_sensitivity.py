"""Sensitivity (sense/drive amplitude ratio, paper Fig. 3) against the full 2x2 complex solve."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from gyro_sim.physics.dynamics import DRIVE, SENSE, OperatingPoint, build_model
from gyro_sim.physics.params import DeviceParams
from gyro_sim.physics.sensitivity import sense_drive_ratio, sensitivity_map

P = DeviceParams()
RATE_MAX = math.radians(36000.0)  # top of Fig. 3's axis = 100 rev/s


def _model(q):
    return build_model(P, OperatingPoint(q_drive=q, q_sense=q))  # V_DC = 10 V both, V_AC = 3 V


def _full_ratio(model, w, omega):
    """|p/q| from the coupled receptance with drive-only forcing: q = H00 F, p = H10 F."""
    H = model.frequency_response(w, omega)
    return np.abs(H[:, SENSE, DRIVE] / H[:, DRIVE, DRIVE])


def _matched_copy(model):
    """Drive made identical to sense (same mass, stiffness, centrifugal term, damping)."""
    return dataclasses.replace(
        model,
        mass_kg=np.full(2, model.mass_kg[SENSE]),
        stiffness_bending_n_m=np.full(2, model.stiffness_bending_n_m[SENSE]),
        stiffness_electrostatic_n_m=np.full(2, model.stiffness_electrostatic_n_m[SENSE]),
        centrifugal_kg=np.full(2, model.centrifugal_kg[SENSE]),
        damping_n_s_m=np.full(2, model.damping_n_s_m[SENSE]),
    )


@pytest.mark.parametrize("q", [20.0, 200.0])
def test_matched_mode_small_rate_slope(q):
    """d(ratio)/d(Omega) at Omega -> 0 and w = omega_s is 2 gamma Q / omega_s.

    Finite-difference slope of the full 2x2 solve between Omega = 0.01 and 0.02 rad/s: the
    ratio is odd in Omega with an O(Omega^3) term of relative size (2 gamma Omega Q/omega)^2
    ~ 1e-9, so rel 1e-3 (the issue's bound) is very loose; we also assert 1e-6.
    """
    for model in (_model(q), _matched_copy(_model(q))):
        ws = float(model.natural_frequencies_rad_s(0.0)[SENSE])
        d1, d2 = 0.01, 0.02
        r1, r2 = _full_ratio(model, ws, d1)[0], _full_ratio(model, ws, d2)[0]
        slope = (r2 - r1) / (d2 - d1)
        expected = 2 * model.gamma * q / ws
        assert slope == pytest.approx(expected, rel=1e-3)
        assert slope == pytest.approx(expected, rel=1e-6)
        assert sense_drive_ratio(model, ws, d1) / d1 == pytest.approx(expected, rel=1e-6)


@pytest.mark.parametrize("q", [20.0, 200.0])
def test_map_equals_full_complex_solve(q):
    model = _model(q)
    rate = np.linspace(0.0, RATE_MAX, 200)
    fr = np.linspace(0.98, 1.02, 200)
    smap = sensitivity_map(model, rate, fr)
    assert smap.ratio.shape == (200, 200)
    ws = 2 * math.pi * smap.sense_frequency_hz
    assert smap.sense_frequency_hz == pytest.approx(model.natural_frequencies_hz(0.0)[SENSE], rel=1e-15)
    rng = np.random.default_rng(12345)
    for i, j in rng.integers(0, 200, size=(40, 2)):
        full = _full_ratio(model, fr[j] * ws, rate[i])[0]
        # the closed form |Z_sd| / |Z_ss| is algebraically exact; a 2x2 inverse loses ~Q*eps
        assert smap.ratio[i, j] == pytest.approx(full, rel=1e-10, abs=1e-300), (i, j)
    assert np.all(smap.ratio[0] == 0.0)  # no rate, no Coriolis response
    assert np.all(np.diff(smap.ratio[:, 100]) > 0)  # monotone in rate at fixed frequency
    assert smap.rate_deg_s[-1] == pytest.approx(36000.0, rel=1e-14)


def test_q_scaling_at_the_matched_frequency():
    """At w = omega_s the ratio is 2 gamma Omega Q / omega: Q = 200 gives 10x Q = 20.

    The only other term, the centrifugal detuning Omega^2 S ~ 1e-5 K at 36 000 deg/s, changes
    the ratio by (Q Omega^2 S / K)^2 / 2 < 1e-5 relative.
    """
    m20, m200 = _model(20.0), _model(200.0)
    fr = np.linspace(0.98, 1.02, 201)  # contains 1.0 exactly (index 100)
    rate = np.linspace(0.0, RATE_MAX, 50)
    s20, s200 = sensitivity_map(m20, rate, fr), sensitivity_map(m200, rate, fr)
    assert fr[100] == 1.0
    at1 = s200.ratio[1:, 100] / s20.ratio[1:, 100]
    assert at1 == pytest.approx(np.full(at1.shape, 10.0), rel=1e-5)
    # grid peaks: |Z_ss|/w is minimal at w = sqrt(K/M) exactly, so the peak sits at fr = 1 for any Q
    assert int(np.argmax(s200.ratio[-1])) == 100 and int(np.argmax(s20.ratio[-1])) == 100
    peak20, peak200 = s20.ratio.max(), s200.ratio.max()
    print(f"peak sense/drive at 36000 deg/s: Q=20 {peak20:.5f}, Q=200 {peak200:.5f}, ratio {peak200 / peak20:.5f}")
    assert peak200 / peak20 == pytest.approx(10.0, rel=1e-4)
    # Fig. 3 magnitude: 2 gamma Omega Q / omega at 100 rev/s and f_s = 34.46 kHz
    assert peak200 == pytest.approx(2 * m200.gamma * RATE_MAX * 200 / (2 * math.pi * s200.sense_frequency_hz), rel=1e-5)
    assert 1.1 < peak200 < 1.2
    # and the Q = 20 resonance is ten times wider: |Z_ss|/w = sqrt((K/w - w M)^2 + C^2) reaches
    # sqrt(2) C at K/w - w M = +-C, so the half-power width is C/M = omega/Q exactly
    fine = np.linspace(0.9, 1.1, 4001)  # step 5e-5: the width is resolved to 2 steps = 2 % at Q = 200
    for model, q in ((m20, 20.0), (m200, 200.0)):
        r = sensitivity_map(model, [RATE_MAX], fine).ratio[0]
        width = np.ptp(fine[r >= r.max() / math.sqrt(2)])
        assert width == pytest.approx(1 / q, rel=2.5e-2)


def test_map_serialisation_has_units_in_keys():
    smap = sensitivity_map(_model(200.0), np.radians([0.0, 1000.0]), [0.99, 1.0, 1.01])
    d = smap.as_dict()
    assert set(d) == {"sense_natural_frequency_hz", "q_sense", "rate_deg_s", "normalized_excitation_frequency",
                      "sense_over_drive_ratio"}
    assert d["rate_deg_s"] == pytest.approx([0.0, 1000.0], rel=1e-14)
    assert np.array(d["sense_over_drive_ratio"]).shape == (2, 3)
