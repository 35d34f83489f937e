"""Temperature, static/modal part: DeviceParams.at_temperature and the frequency law.

With E(T) = E0 (1 + TCE dT), every length times (1 + alpha dT) and the mass conserved, the
problem is scale-covariant: at V_DC = 0 and Omega = 0 every bending frequency scales as
sqrt((1 + TCE dT)(1 + alpha dT)) exactly (PHYSICS-NOTES; TCF ~ -28.7 ppm/K for silicon). The
model's Galerkin quadrature scales with the beam, so the only error is rounding: 1e-9 is asserted
(10^3 x below the issue's 1e-6, far above rounding).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from gyro_sim.physics.dynamics import OperatingPoint, build_model
from gyro_sim.physics.modes import natural_frequency_hz
from gyro_sim.physics.params import LENGTH_FIELDS, DeviceParams
from gyro_sim.validation import ParameterError

UNBIASED = OperatingPoint(v_dc_drive_v=0.0, v_dc_sense_v=0.0, v_ac_v=0.0, omega_op_rad_s=0.0)


@pytest.mark.parametrize("t_k", [233.15, 273.15, 358.15, 450.0])
def test_bending_frequencies_scale_exactly(t_k):
    d = DeviceParams()
    dt = t_k - d.reference_temperature_k
    law = math.sqrt((1 + d.youngs_modulus_tc_per_k * dt) * (1 + d.thermal_expansion_per_k * dt))
    hot = d.at_temperature(t_k)
    f0 = build_model(d, UNBIASED).natural_frequencies_hz()
    f1 = build_model(hot, UNBIASED).natural_frequencies_hz()
    np.testing.assert_allclose(f1 / f0, law, rtol=1e-9)
    for plane in ("drive", "sense"):  # the exact frequency equation too
        assert natural_frequency_hz(hot, plane, 1, "exact") / natural_frequency_hz(d, plane, 1, "exact") == \
            pytest.approx(law, rel=1e-9)
    assert law != pytest.approx(1.0, abs=1e-4)  # the test moves the frequency


def test_temperature_coefficient_of_frequency():
    """d ln f / dT = (TCE + alpha) / 2 = -28.7 ppm/K for silicon (PHYSICS-NOTES), from +-0.5 K."""
    d = DeviceParams()
    f = [build_model(d.at_temperature(300.0 + s), UNBIASED).natural_frequencies_hz()[0] for s in (-0.5, 0.5)]
    assert math.log(f[1] / f[0]) == pytest.approx(-28.7e-6, rel=1e-3)


def test_at_temperature_laws():
    d = DeviceParams()
    assert d.at_temperature(300.0) is d  # the default device, bit for bit
    hot = d.at_temperature(380.0)
    fl, fe = 1 + 2.6e-6 * 80, 1 - 60e-6 * 80
    for name in LENGTH_FIELDS:
        assert getattr(hot, name) == pytest.approx(getattr(d, name) * fl, rel=1e-15)
    assert hot.youngs_modulus_pa == pytest.approx(160e9 * fe, rel=1e-15)
    assert hot.body_mass_kg == pytest.approx(d.body_mass_kg, rel=1e-15)  # mass conserved
    assert hot.beam_mass_kg == pytest.approx(d.beam_mass_kg, rel=1e-15)
    assert hot.permittivity_f_m == d.permittivity_f_m
    assert hot.reference_temperature_k == 380.0
    # the tangent coefficients make the laws compose: 300 -> 380 -> 250 equals 300 -> 250
    a, b = hot.at_temperature(250.0), d.at_temperature(250.0)
    for k, v in b.to_dict().items():
        assert getattr(a, k) == pytest.approx(v, rel=1e-14, abs=0.0), k


@pytest.mark.parametrize("bad", [0.0, -5.0, float("nan"), "hot", True])
def test_at_temperature_refuses_bad_temperatures(bad):
    with pytest.raises(ParameterError, match="temperature_k="):
        DeviceParams().at_temperature(bad)


def test_at_temperature_refuses_where_the_linear_law_ends():
    with pytest.raises(ParameterError, match=r"temperature_k=20000.0: .*1 \+ TCE dT"):
        DeviceParams().at_temperature(20000.0)


def test_signed_coefficients_are_accepted_and_the_rest_validated():
    d = DeviceParams(thermal_expansion_per_k=-1e-7, youngs_modulus_tc_per_k=0.0)
    assert d.at_temperature(310.0).gap_m == pytest.approx(2e-6 * (1 - 1e-6), rel=1e-15)
    with pytest.raises(ParameterError, match="reference_temperature_k=0.0"):
        DeviceParams(reference_temperature_k=0.0)
    with pytest.raises(ParameterError, match="thermal_conductivity_w_m_k=-1.0"):
        DeviceParams(thermal_conductivity_w_m_k=-1.0)
