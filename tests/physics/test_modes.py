"""Bending modes of the cantilever with an eccentric tip body, and the Galerkin model built on them.

Independent references used here:
* published eigenvalues (bare cantilever, point tip mass mu = 1);
* the expanded frequency equation printed in PHYSICS-NOTES (``notes_frequency_equation``),
  a different formula from the 2x2 determinant the code solves;
* rigorous upper/lower bounds (Rayleigh with the static shape, Dunkerley's trace) in the
  massless-beam limit;
* a Rayleigh-Ritz solution with a polynomial basis (second numerical method);
* Rayleigh quotients evaluated with scipy.integrate.quad on closed-form shapes.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.linalg import eigh
from scipy.optimize import brentq

from gyro_sim.physics import modes
from gyro_sim.physics.dynamics import DRIVE, SENSE, OperatingPoint, build_model
from gyro_sim.physics.modes import (
    TipBody,
    eigenvalues_beta_l,
    mode_shape,
    natural_frequency_hz,
    notes_frequency_equation,
)
from gyro_sim.physics.params import DeviceParams

P = DeviceParams()


# ----------------------------------------------------------------- eigenvalues
def test_bare_cantilever_published_eigenvalues():
    a = eigenvalues_beta_l(TipBody(0.0, 0.0, 0.0), 3)
    # published to 8 significant digits: rounding is <= 3e-8 relative, so 1e-6 is a safe bound
    assert a == pytest.approx([1.8751041, 4.6940911, 7.8547574], rel=1e-6)
    # and they are the roots of the textbook 1 + cos a cosh a = 0 (brentq to 1e-14)
    for ak in a:
        ref = brentq(lambda x: 1 + math.cos(x) * math.cosh(x), ak - 0.1, ak + 0.1, xtol=1e-14)
        assert ak == pytest.approx(ref, rel=1e-12)


def test_bare_cantilever_frequency_of_the_beam():
    """PHYSICS-NOTES: f1 ~ 74.4 kHz for the Table 1 beam without its body."""
    f = natural_frequency_hz(P, "sense", 1, basis="cantilever")
    hand = 1.8751041**2 / (2 * math.pi * P.beam_length_m**2) * math.sqrt(
        P.bending_stiffness_n_m2 / P.beam_mass_per_length_kg_m)
    assert f == pytest.approx(hand, rel=1e-6)  # 1e-6: the 8-digit published beta1 L, squared
    assert 74.0e3 < f < 74.8e3


def test_point_tip_mass_mu_1():
    a = eigenvalues_beta_l(TipBody(1.0, 0.0, 0.0), 1)[0]
    # tabulated 1.557298 (7 digits: rounding <= 3.2e-7 relative)
    assert a**2 == pytest.approx(1.557298, rel=1e-6)


SWEEP = [
    (0.0, 0.0, 0.0),
    (1.0, 0.0, 0.0),
    (0.5, 0.1, 0.0),
    (0.2, 0.0, 0.01),
    (0.667, 0.0833, 1.2e-3),  # close to Table 1
    (2.0, 0.3, 0.05),
    (10.0, 0.5, 0.2),
    (0.05, 1.0, 0.001),
]


@pytest.mark.parametrize("mu,r,j", SWEEP)
def test_determinant_roots_are_roots_of_the_notes_equation(mu, r, j):
    body = TipBody(mu, r, j)
    roots = eigenvalues_beta_l(body, 3)
    f = lambda x: notes_frequency_equation(x, body) / math.cosh(x)  # same roots, O(1) scale
    for a in roots:
        # the notes equation changes sign within 1e-9 relative of each root ...
        lo, hi = a * (1 - 1e-9), a * (1 + 1e-9)
        assert f(lo) * f(hi) < 0, (a, f(lo), f(hi))
        # ... and brentq on it from a wide bracket lands on the same root
        ref = brentq(f, a * (1 - 1e-9), a * (1 + 1e-9), xtol=1e-15)
        assert a == pytest.approx(ref, rel=1e-10)
    # no root skipped: the notes equation has exactly 3 sign changes up to just past the 3rd root
    grid = np.linspace(1e-4, roots[-1] * (1 + 1e-6), 200_001)
    vals = notes_frequency_equation(grid, body) / np.cosh(grid)
    assert int(np.sum(np.sign(vals[1:]) != np.sign(vals[:-1]))) == 3


@pytest.mark.parametrize("mu", [1e2, 1e3, 1e4])
def test_static_limit_heavy_body_on_light_beam(mu):
    """omega^2 M -> k at the centre of mass, bracketed by rigorous 1/mu bounds.

    With J = 0 and a nearly massless beam, omega^2 M / k = 1 - O(1/mu):
    * Rayleigh with the static deflection shape (upper bound on omega^2):
      omega^2 M / k <= 1 / (1 + c2 / mu), c2 = int_0^1 phi_s^2, phi_s normalised to phi_c = 1;
    * Dunkerley / trace of the flexibility-mass operator (lower bound):
      1/omega^2 <= int m G(x,x) dx + M / k  ->  omega^2 M / k >= 1 / (1 + c1 / mu),
      c1 = k m L^4 / (12 EI m L) = 1 / (12 (1/3 + r + r^2)).
    """
    r = P.eccentricity_m / P.beam_length_m
    body = TipBody(mu, r, 0.0)
    a = eigenvalues_beta_l(body, 1)[0]
    kc = 1.0 / 3.0 + r + r * r  # k = EI / (L^3 kc)
    # omega^2 = EI a^4 / (m L^4), M = mu m L, k = EI / (kc L^3)
    ratio = a**4 * mu * kc
    phi_s = lambda xi: (xi**2 * (3 - xi) / 6 + r * xi**2 / 2) / kc
    c2 = quad(lambda xi: phi_s(xi) ** 2, 0, 1, epsabs=0, epsrel=1e-13)[0]
    c1 = 1.0 / (12 * kc)
    lower, upper = 1 / (1 + c1 / mu), 1 / (1 + c2 / mu)
    print(f"mu={mu:g}: omega^2 M / k = {ratio:.12f}, bounds [{lower:.12f}, {upper:.12f}]")
    # (mu = 1e4: ratio sits 1.7e-11 below the Rayleigh bound, far above its ~1e-15 rounding;
    # larger mu would push that O(1/mu^2) margin into the rounding, so the sweep stops there)
    assert lower <= ratio <= upper
    assert abs(ratio - 1) < 1 / mu
    # the 1/mu coefficient is the beam's Rayleigh mass participation c2 (= 0.1814 here);
    # the next term is O(1/mu^2) with a coefficient ~0.03 (measured), so 1/mu is a safe bound
    assert abs((1 - ratio) * mu - c2) < 1 / mu


# ----------------------------------------------------------------- mode shapes
@pytest.mark.parametrize("plane", ["drive", "sense"])
@pytest.mark.parametrize("n", [1, 2, 3])
def test_mode_shape_boundary_conditions_and_field_equation(plane, n):
    shape = mode_shape(P, plane, "exact", n)
    L, e, M = P.beam_length_m, P.eccentricity_m, P.body_mass_kg
    J = P.j33_kg_m2 if plane == "sense" else P.j22_kg_m2
    EI, m = P.bending_stiffness_n_m2, P.beam_mass_per_length_kg_m
    w2 = EI * shape.beta_per_m**4 / m
    d0 = shape.derivatives(np.array([0.0]))[:, 0]
    dL = shape.derivatives(np.array([L]))[:, 0]
    phic = dL[0] + e * dL[1]
    assert phic == pytest.approx(1.0, rel=1e-12)  # normalisation: modal coordinate = c.o.m. displacement
    # clamped end (scale: the tip displacement 1 and slope 1/L)
    assert abs(d0[0]) < 1e-14 and abs(d0[1]) * L < 1e-14
    # tip shear: EI phi''' + w^2 M phi_c = 0 ; tip moment: EI phi'' - e w^2 M phi_c - J w^2 phi' = 0
    shear = [EI * dL[3], w2 * M * phic]
    moment = [EI * dL[2], -e * w2 * M * phic, -J * w2 * dL[1]]
    # the terms cancel to rounding of the ~cosh(beta L)-sized basis values
    assert abs(sum(shear)) < 1e-10 * max(map(abs, shear))
    assert abs(sum(moment)) < 1e-10 * max(map(abs, moment))
    # field equation phi'''' = beta^4 phi and the derivative chain, by central differences
    x = np.linspace(0.1 * L, 0.9 * L, 9)
    hstep = 1e-4 * L
    dp, dm = shape.derivatives(x + hstep), shape.derivatives(x - hstep)
    d = shape.derivatives(x)
    for k in range(3):  # phi^(k+1) = d/dx phi^(k); O(h^2) = 1e-8 relative of the scale
        fd = (dp[k] - dm[k]) / (2 * hstep)
        scale = np.max(np.abs(d[k + 1]))
        assert np.max(np.abs(fd - d[k + 1])) < 1e-6 * scale
    fd4 = (dp[3] - dm[3]) / (2 * hstep)
    assert np.max(np.abs(fd4 - shape.beta_per_m**4 * d[0])) < 1e-6 * np.max(np.abs(shape.beta_per_m**4 * d[0]))


@pytest.mark.parametrize("plane", ["drive", "sense"])
def test_modes_are_orthogonal_with_the_tip_body_inertia(plane):
    """int m phi1 phi2 + M phi1c phi2c + J phi1'(L) phi2'(L) = 0 only if the tip BCs are right."""
    L, e, M = P.beam_length_m, P.eccentricity_m, P.body_mass_kg
    J = P.j33_kg_m2 if plane == "sense" else P.j22_kg_m2
    m = P.beam_mass_per_length_kg_m
    s1, s2 = mode_shape(P, plane, "exact", 1), mode_shape(P, plane, "exact", 2)

    def inner(u, v):
        beam = quad(lambda x: m * u(x) * v(x), 0, L, epsabs=0, epsrel=1e-13, limit=200)[0]
        (ul, dul), (vl, dvl) = u.tip, v.tip
        return beam + M * (ul + e * dul) * (vl + e * dvl) + J * dul * dvl

    cross = inner(s1, s2)
    assert abs(cross) < 1e-9 * math.sqrt(inner(s1, s1) * inner(s2, s2))


def _ritz_frequency_hz(params, plane, n=8):
    """Rayleigh-Ritz with the polynomial basis xi^2..xi^(n+1) (clamped end built in).

    An independent numerical method: exact monomial integrals, the tip body as a mass M at
    the centre of mass and rotary inertia J. Upper bound converging to the exact value.
    """
    L, e, M = params.beam_length_m, params.eccentricity_m, params.body_mass_kg
    J = params.j33_kg_m2 if plane == "sense" else params.j22_kg_m2
    EI, m = params.bending_stiffness_n_m2, params.beam_mass_per_length_kg_m
    r = e / L
    p = np.arange(2, n + 2)
    P_, Q_ = np.meshgrid(p, p, indexing="ij")
    K = EI / L**3 * (P_ * (P_ - 1) * Q_ * (Q_ - 1)) / (P_ + Q_ - 3)
    tipc = 1.0 + r * p  # phi_c = xi^p + r p xi^(p-1) at xi = 1
    slope = p / L  # phi'(L)
    Mm = m * L / (P_ + Q_ + 1) + M * np.outer(tipc, tipc) + J * np.outer(slope, slope)
    w2 = eigh(K, Mm, eigvals_only=True)[0]
    return math.sqrt(w2) / (2 * math.pi)


def test_table1_device_frequencies_both_planes():
    fd = natural_frequency_hz(P, "drive")
    fs = natural_frequency_hz(P, "sense")
    print(f"Table 1 device: drive (J22) {fd:.4f} Hz, sense (J33) {fs:.4f} Hz, difference {fd - fs:.4f} Hz")
    # Ritz with 8 polynomials converges to ~1e-9 relative on this smooth first mode (checked:
    # the 7-term result already agrees to 1e-8); 1e-7 leaves margin and still resolves the
    # 8.66 Hz (2.5e-4) plane difference by three orders of magnitude.
    assert fd == pytest.approx(_ritz_frequency_hz(P, "drive"), rel=1e-7)
    assert fs == pytest.approx(_ritz_frequency_hz(P, "sense"), rel=1e-7)
    # J22 < J33, so the drive plane is stiffer per inertia: drive above sense, by ~8.7 Hz
    assert P.j22_kg_m2 < P.j33_kg_m2
    assert 8.0 < fd - fs < 9.5
    assert 35.0e3 < fs < 35.4e3


def test_invalid_plane_and_basis():
    with pytest.raises(ValueError, match="plane"):
        modes.plane_tip_body(P, "lateral")
    with pytest.raises(ValueError, match="basis"):
        modes.plane_tip_body(P, "sense", "fourier")


# ------------------------------------------------------------ Galerkin vs exact
def _op0(**kw):
    return OperatingPoint(v_dc_drive_v=0.0, v_dc_sense_v=0.0, v_ac_v=0.0, **kw)


def test_galerkin_exact_basis_equals_frequency_equation():
    model = build_model(P, _op0(basis="exact", beam_rotary_inertia=False))
    f = model.natural_frequencies_hz(0.0)
    # the exact mode is the Rayleigh-quotient stationary point: 64-point Gauss of smooth
    # cosh/cos integrands is exact to rounding, so 1e-6 (the bound) is loose
    assert f[DRIVE] == pytest.approx(natural_frequency_hz(P, "drive"), rel=1e-6)
    assert f[SENSE] == pytest.approx(natural_frequency_hz(P, "sense"), rel=1e-6)
    assert f[DRIVE] == pytest.approx(natural_frequency_hz(P, "drive"), rel=1e-12)


def _cantilever_rayleigh_hz(params, plane):
    """Rayleigh quotient of the bare-cantilever first mode on the full device (scipy quad)."""
    L, e, M = params.beam_length_m, params.eccentricity_m, params.body_mass_kg
    J = params.j33_kg_m2 if plane == "sense" else params.j22_kg_m2
    EI, m = params.bending_stiffness_n_m2, params.beam_mass_per_length_kg_m
    a = 1.8751040687119611  # 1 + cos a cosh a = 0
    b = a / L
    sig = (math.cosh(a) + math.cos(a)) / (math.sinh(a) + math.sin(a))
    phi = lambda x: math.cosh(b * x) - math.cos(b * x) - sig * (math.sinh(b * x) - math.sin(b * x))
    d1 = lambda x: b * (math.sinh(b * x) + math.sin(b * x) - sig * (math.cosh(b * x) - math.cos(b * x)))
    d2 = lambda x: b * b * (math.cosh(b * x) + math.cos(b * x) - sig * (math.sinh(b * x) + math.sin(b * x)))
    kq = EI * quad(lambda x: d2(x) ** 2, 0, L, epsabs=0, epsrel=1e-13)[0]
    mq = (m * quad(lambda x: phi(x) ** 2, 0, L, epsabs=0, epsrel=1e-13)[0]
          + M * (phi(L) + e * d1(L)) ** 2 + J * d1(L) ** 2)
    return math.sqrt(kq / mq) / (2 * math.pi)


def test_galerkin_cantilever_basis_error_is_reported():
    """The paper's plain-cantilever basis overestimates the frequency (Rayleigh upper bound).

    Measured: +1.62 % (drive) and +1.63 % (sense). The band [1.5 %, 1.75 %] makes the test
    fail if this error silently changes (e.g. a basis or mass-term change).
    """
    model = build_model(P, _op0(basis="cantilever", beam_rotary_inertia=False))
    f = model.natural_frequencies_hz(0.0)
    for i, plane in ((DRIVE, "drive"), (SENSE, "sense")):
        exact = natural_frequency_hz(P, plane)
        err = f[i] / exact - 1
        print(f"cantilever basis, {plane}: {f[i]:.3f} Hz vs exact {exact:.3f} Hz, error {100 * err:+.4f} %")
        assert 0.015 < err < 0.0175
        # second computation of the same Rayleigh quotient (closed-form shape, adaptive quad)
        assert f[i] == pytest.approx(_cantilever_rayleigh_hz(P, plane), rel=1e-9)


def test_beam_rotary_inertia_effect_matches_rayleigh_estimate():
    """Adding the sections' rotary inertia rho I lowers omega by ~ 1/2 rho I int phi'^2 / M_modal."""
    on = build_model(P, _op0(basis="exact", beam_rotary_inertia=True)).natural_frequencies_hz(0.0)
    off = build_model(P, _op0(basis="exact", beam_rotary_inertia=False)).natural_frequencies_hz(0.0)
    L, M = P.beam_length_m, P.body_mass_kg
    m, Jb = P.beam_mass_per_length_kg_m, P.beam_rotary_inertia_kg_m
    for i, plane, J in ((DRIVE, "drive", P.j22_kg_m2), (SENSE, "sense", P.j33_kg_m2)):
        s = mode_shape(P, plane, "exact")
        slope2 = quad(lambda x: s.derivatives(np.array([x]))[1, 0] ** 2, 0, L, epsabs=0, epsrel=1e-12)[0]
        mass = quad(lambda x: m * s(np.array([x]))[0] ** 2, 0, L, epsabs=0, epsrel=1e-12)[0] + M + J * s.tip[1] ** 2
        estimate = -0.5 * Jb * slope2 / mass
        shift = on[i] / off[i] - 1
        print(f"beam rotary inertia, {plane}: shift {shift:.4e}, Rayleigh estimate {estimate:.4e}")
        # first-order perturbation: the neglected term is O(shift^2) ~ 1e-10, so 1e-3 is ample
        assert shift == pytest.approx(estimate, rel=1e-3)
        # and its order: (radius of gyration / L)^2 = b^2 / (12 L^2) = 2.3e-5
        rg2 = P.beam_thickness_m**2 / 12 / L**2
        assert 0.1 * rg2 < -shift < 10 * rg2
