"""The skewed cross-section: its moments against a direct integration over the polygon, the elastic
cross-stiffness against an independent quadrature of the mode shapes, and the quadrature it causes
against the exact coupled steady state."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate

from gyro_sim.physics.cross_section import quadrature_rate_equivalent_rad_s, section_moments, section_polygon
from gyro_sim.physics.dynamics import DRIVE, SENSE, OperatingPoint, build_model
from gyro_sim.physics.params import DeviceParams
from gyro_sim.validation import ParameterError

OP = OperatingPoint(v_ac_v=0.06)


def _polygon_moments(poly):
    """Area, centroid and centroidal second moments by 2-D adaptive quadrature over the polygon,
    which is cut into horizontal strips (z fixed): y between the left and right edges."""
    z0, z1 = poly[:, 1].min(), poly[:, 1].max()

    def edges(z):  # y of the left and right edges at height z (a convex polygon)
        ys = []
        for (y_a, z_a), (y_b, z_b) in zip(poly, np.roll(poly, -1, axis=0), strict=True):
            if min(z_a, z_b) <= z <= max(z_a, z_b) and z_a != z_b:
                ys.append(y_a + (y_b - y_a) * (z - z_a) / (z_b - z_a))
        return min(ys), max(ys)

    def quad(f):
        return integrate.dblquad(lambda y, z: f(y, z), z0, z1, lambda z: edges(z)[0], lambda z: edges(z)[1],
                                 epsabs=1e-12, epsrel=1e-11)[0]

    area = quad(lambda y, z: 1.0)
    yc, zc = quad(lambda y, z: y) / area, quad(lambda y, z: z) / area
    return {"area_m2": area, "i_zz_m4": quad(lambda y, z: (z - zc) ** 2),
            "i_yy_m4": quad(lambda y, z: (y - yc) ** 2), "i_vw_m4": quad(lambda y, z: (y - yc) * (z - zc))}


@pytest.mark.parametrize("a, b, delta", [(5e-6, 5e-6, 1.745e-4), (5e-6, 5e-6, -0.01), (3e-6, 7e-6, 0.004)])
def test_moments_equal_a_direct_integration_over_the_polygon(a, b, delta):
    # scale to micrometres so the quadrature works on O(1) numbers
    num = _polygon_moments(section_polygon(a * 1e6, b * 1e6, delta))
    closed = section_moments(a, b, delta)
    for k, scale in (("area_m2", 1e-12), ("i_zz_m4", 1e-24), ("i_yy_m4", 1e-24)):
        assert closed[k] == pytest.approx(num[k] * scale, rel=1e-9), k
    # the product of area is small against the others: compare it on their scale
    assert abs(closed["i_vw_m4"] - num["i_vw_m4"] * 1e-24) < 1e-9 * closed["i_zz_m4"]
    assert closed["i_vw_m4"] == pytest.approx(num["i_vw_m4"] * 1e-24, rel=1e-6)
    assert np.sign(closed["i_vw_m4"]) == np.sign(delta)


def test_device_product_of_area_and_its_square_section_limit():
    d = DeviceParams(cross_section_skew_rad=2e-3)
    m = section_moments(d.beam_width_m, d.beam_thickness_m, 2e-3)
    assert d.cross_section_product_m4 == pytest.approx(m["i_vw_m4"], rel=1e-14)
    assert d.cross_section_product_m4 / d.second_moment_m4 == pytest.approx(math.tan(2e-3), rel=1e-14)
    assert DeviceParams().cross_section_product_m4 == 0.0


def test_cross_stiffness_by_an_independent_quadrature_linear_and_odd_in_the_skew():
    """``k_vw = E I_vw int psi'' phi''`` by adaptive quadrature of the mode shapes (not the model's
    64-point Gauss rule); linear in tan(delta) and odd; the perfect section has none."""
    base = build_model(DeviceParams(), OP)
    assert base.stiffness_coupling_n_m == 0.0 and base.K()[0, 1] == 0.0
    psi, phi = base.shapes
    L = base.params.beam_length_m

    def curvatures(x):
        return float(psi.derivatives(np.array([x]))[2, 0] * phi.derivatives(np.array([x]))[2, 0])

    integral = integrate.quad(curvatures, 0.0, L, epsabs=0.0, epsrel=1e-12, limit=200)[0]
    for delta in (1.745e-4, -1.745e-4, 3.49e-4):
        d = DeviceParams(cross_section_skew_rad=delta)
        m = build_model(d, OP)
        want = d.youngs_modulus_pa * d.cross_section_product_m4 * integral
        assert m.stiffness_coupling_n_m == pytest.approx(want, rel=1e-10)
        K = m.K()
        assert K[0, 1] == K[1, 0] == m.stiffness_coupling_n_m
        assert np.array_equal(np.diag(K), np.diag(base.K()))  # the diagonal is the perfect section's
    k1 = build_model(DeviceParams(cross_section_skew_rad=1.745e-4), OP).stiffness_coupling_n_m
    k2 = build_model(DeviceParams(cross_section_skew_rad=3.49e-4), OP).stiffness_coupling_n_m
    assert k2 / k1 == pytest.approx(math.tan(3.49e-4) / math.tan(1.745e-4), rel=1e-12)
    # ~ k_b tan(delta): the two planes' curvatures are alike (square beam)
    assert k1 / (base.stiffness_bending_n_m.mean() * math.tan(1.745e-4)) == pytest.approx(1.0, abs=0.01)


def test_quadrature_is_a_rate_in_phase_with_the_drive_displacement():
    """The exact coupled steady state at Omega = 0 with the skew, against the Coriolis response per
    unit rate without it: the sense response of the skewed device is ``i Omega_q`` times the latter,
    ``Omega_q = k_vw / (2 gamma_c w)``, to the second order in the coupling (< 1 %)."""
    skew = build_model(DeviceParams(cross_section_skew_rad=1.745e-4), OP)
    ideal = build_model(DeviceParams(), OP)
    w = ideal.natural_frequencies_rad_s()[DRIVE]
    h_q = skew.frequency_response(w, 0.0)[0, SENSE, DRIVE]
    d_om = 1e-3
    h_c = (ideal.frequency_response(w, d_om)[0, SENSE, DRIVE] - ideal.frequency_response(w, -d_om)[0, SENSE, DRIVE]) \
        / (2 * d_om)  # sense response per unit rate
    omega_q = skew.stiffness_coupling_n_m / (2 * skew.coriolis_kg * w)
    ratio = h_q / h_c
    assert ratio.real == pytest.approx(0.0, abs=0.01 * omega_q)
    assert ratio.imag == pytest.approx(omega_q, rel=0.01)
    assert quadrature_rate_equivalent_rad_s(skew.stiffness_coupling_n_m, skew.coriolis_kg, w) == -omega_q
    assert 15.0 < omega_q < 25.0  # 0.01 deg: ~20 rad/s (~1100 deg/s) for Table 1


@pytest.mark.parametrize("bad", [0.0101, -0.02, float("nan")])
def test_skew_beyond_the_small_skew_model_is_refused(bad):
    with pytest.raises(ParameterError, match="cross_section_skew_rad"):
        DeviceParams(cross_section_skew_rad=bad)
