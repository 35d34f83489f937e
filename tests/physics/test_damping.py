"""Damping from physics (gyro_sim.physics.damping) against published closed forms and independent sums.

Gas: Sutherland against tabulated air viscosities, the mean free path against Jennings' value,
Veijola's fit at its limits and against first-order slip. Squeeze film: Bao's incompressible long
plate, the exact incompressible rectangle (tanh series), Blech's double series summed directly,
Langlois' compressible long strip, the gas-spring limit, the long-plate tilt factor, and the
closed-form inner sums against brute force. Thermoelastic: Zener's peak (omega tau = 1, Delta/2)
and the exact thin-beam result of Lifshitz and Roukes. Per plane: the total, the modal stiffness
factor of Q_ted, the Table-1 squeeze film against a hand estimate, and the overdamped refusal.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from gyro_sim.physics import damping as D
from gyro_sim.physics.dynamics import OperatingPoint, build_model
from gyro_sim.physics.params import DeviceParams
from gyro_sim.validation import ParameterError

P_ATM = 101325.0


# ------------------------------------------------------------------------------------ gas
@pytest.mark.parametrize("t_k, mu_table", [(250.0, 159.6e-7), (300.0, 184.6e-7), (350.0, 208.2e-7),
                                           (400.0, 230.1e-7)])
def test_sutherland_against_tabulated_air(t_k, mu_table):
    """Incropera & DeWitt Table A.4 (air, 1 atm); Sutherland's law holds within ~1 % for air from
    200 to 500 K (White, Viscous Fluid Flow), hence the tolerance."""
    assert D.sutherland_viscosity_pa_s(t_k) == pytest.approx(mu_table, rel=0.01)


def test_mean_free_path_against_jennings():
    """Jennings (J. Aerosol Sci. 19 (1988) 159): 66.5 nm for air at 101.325 kPa and 23 C; his stated
    uncertainty and the kinetic-theory definition agree within ~2 %. lambda ~ 1/p exactly."""
    lam = float(D.mean_free_path_m(P_ATM, 296.15))
    assert lam == pytest.approx(66.5e-9, rel=0.02)
    assert float(D.mean_free_path_m(1.0, 296.15)) == pytest.approx(lam * P_ATM, rel=1e-14)


def test_veijola_fit_limits():
    mu = 1.8e-5
    assert float(D.veijola_effective_viscosity_pa_s(mu, 0.0)) == mu
    assert float(D.veijola_effective_viscosity_pa_s(mu, 1.0)) == pytest.approx(mu / 10.638, rel=1e-14)
    # free-molecular side: the log slope tends to -1.159 (1 is negligible against 9.638 Kn^1.159 at 1e4)
    kn = np.array([1e4, 1.001e4])
    slope = np.diff(np.log(D.veijola_effective_viscosity_pa_s(mu, kn))) / np.diff(np.log(kn))
    assert slope[0] == pytest.approx(-1.159, rel=1e-4)
    # slip side: within 2 % of the first-order slip model mu / (1 + 6 Kn) (Burgdorfer 1959) for Kn <= 0.05
    kn = np.logspace(-4, math.log10(0.05), 50)
    ratio = D.veijola_effective_viscosity_pa_s(mu, kn) / (mu / (1 + 6 * kn))
    assert np.all(np.abs(ratio - 1) < 0.02), ratio


# ------------------------------------------------------------------------- inner sums
@pytest.mark.parametrize("s", [3 + 4j, 0.5 + 0.1j, 0.03 + 0.02j, 1e-3j, 40.0, 2e3 + 5e3j])
def test_inner_sums_against_brute_force(s):
    """The closed forms (or their Taylor series below |s| = 0.04) against 2e6 terms plus the
    k^-4 tail integral; agreement to 1e-12 relative."""
    k = np.arange(1, 2_000_001, dtype=float)
    terms = 1.0 / (k**2 * (k**2 + s))
    tail_all = 1.0 / (3 * k[-1] ** 3)
    odd, even = k % 2 == 1, k % 2 == 0
    assert D._sum_all(s) == pytest.approx(terms.sum() + tail_all, rel=1e-12)
    assert D._sum_odd(s) == pytest.approx(terms[odd].sum() + tail_all / 2, rel=1e-12)
    assert D._sum_even(s) == pytest.approx(terms[even].sum() + tail_all / 2, rel=1e-12)


def test_taylor_switch_is_continuous():
    """Across |s| = 0.04 (Taylor below, closed form above) the step equals the slope times the
    step in s (slope sum_j j (-s)^(j-1) (-1) sum_k k^-(4+2j)) to rounding: no jump between the forms.
    The closed form cancels ~pi^2 / (8 |s|) = 31 times its result there (rounding ~1e-14); a
    mismatch of the two forms shows as a jump, so 1e-12 (the brute-force test pins both to 1e-12)."""
    from scipy.special import zeta

    j = np.arange(1, 12)
    for phase in (0.0, 0.7, 1.5):
        s = 0.04 * np.exp(1j * phase)
        lo, hi = s * (1 - 1e-7), s * (1 + 1e-7)
        for fn, odd_only in ((D._sum_odd, True), (D._sum_all, False)):
            zj = zeta(4.0 + 2 * j) * ((1 - 2.0 ** -(4.0 + 2 * j)) if odd_only else 1.0)
            slope = np.sum(-j * (-s) ** (j - 1) * zj)
            assert abs(fn(hi) - fn(lo) - slope * (hi - lo)) < 1e-12


# ------------------------------------------------------------------------- squeeze film
def _film(L, W, g=2e-6, omega=1.0, p=P_ATM, T=300.0, tilt=0.0):
    return D.squeeze_film(L, W, g, omega, p, T, tilt_per_m=tilt)


def test_incompressible_long_plate_bao():
    """c = mu_eff L W^3 / g^3 (Bao 2005, long plate); the finite length lowers it by ~0.63 W / L."""
    W = 5e-6
    f = _film(1e4 * W, W)
    assert f.squeeze_number < 1e-7  # compressibility ~sigma^2: nil
    c_long = f.effective_viscosity_pa_s * 1e4 * W * W**3 / (2e-6) ** 3
    assert f.damping_n_s_m == pytest.approx(c_long, rel=1e-4)
    assert f.damping_n_s_m < c_long


@pytest.mark.parametrize("aspect", [1.0, 2.0, 5.0, 10.0])
def test_incompressible_rectangle_exact(aspect):
    """Exact incompressible rectangle (Poisson's equation, tanh series over the short side):
    c = mu L W^3 / g^3 [1 - 192 W / (pi^5 L) sum_{n odd} tanh(n pi L / 2 W) / n^5]."""
    W, g = 5e-6, 2e-6
    L = aspect * W
    f = _film(L, W, g)
    n = np.arange(1, 200, 2, dtype=float)
    beta = 1 - 192 * W / (np.pi**5 * L) * np.sum(np.tanh(n * np.pi * L / (2 * W)) / n**5)
    assert f.damping_n_s_m == pytest.approx(f.effective_viscosity_pa_s * L * W**3 / g**3 * beta, rel=1e-9)


def _blech(L, W, g, omega, p, mu, n_terms=1500, tilt=0.0):
    """Blech's double series (J. Lubr. Technol. 1983) summed directly, extended by the tilt's
    even-m terms: c and k of a rigid face u = 1 + tilt (x - L/2)."""
    m = np.arange(1, 2 * n_terms + 1, dtype=float)[:, None]
    n = np.arange(1, 2 * n_terms, 2, dtype=float)[None, :]
    chi2 = np.where(m % 2 == 1, 16.0, (2 * tilt * L) ** 2) / (m * np.pi) ** 2
    psi2 = 16.0 / (n * np.pi) ** 2
    k2 = (m * np.pi / L) ** 2 + (n * np.pi / W) ** 2
    eps = 12 * mu * omega / (p * g**2)
    a = g**3 / (12 * mu)
    z = np.sum(chi2 * psi2 * 1j * omega / (a * (k2 + 1j * eps))) * L * W / 4
    return z.imag / omega, z.real


@pytest.mark.parametrize("sigma", [0.1, 3.0, 30.0, 300.0])
def test_blech_double_series(sigma):
    """Compressible rectangle (aspect 2): the closed-form inner sum against Blech's double series
    summed over 1500 x 1500 terms (truncation ~1e-9): 1e-7."""
    L, W, g = 10e-6, 5e-6, 2e-6
    mu_eff = _film(L, W, g).effective_viscosity_pa_s
    omega = sigma * P_ATM * g**2 / (12 * mu_eff * W**2)
    f = _film(L, W, g, omega)
    assert f.squeeze_number == pytest.approx(sigma, rel=1e-12)
    c, k = _blech(L, W, g, omega, P_ATM, mu_eff)
    assert f.damping_n_s_m == pytest.approx(c, rel=1e-7)
    assert f.stiffness_n_m == pytest.approx(k, rel=1e-7)


@pytest.mark.parametrize("sigma", [0.3, 3.0, 30.0, 300.0])
def test_compressible_long_strip_langlois(sigma):
    """Langlois (1962) 1-D strip: k + i w c = (p W L / g)(1 - tanh(kappa W/2) / (kappa W/2)),
    kappa^2 = i sigma / W^2. At L / W = 1e5 the end effects are O(W / L): 2e-5."""
    W, g = 5e-6, 2e-6
    L = 1e5 * W
    mu_eff = _film(L, W, g).effective_viscosity_pa_s
    omega = sigma * P_ATM * g**2 / (12 * mu_eff * W**2)
    f = _film(L, W, g, omega)
    x = np.sqrt(1j * sigma) / 2
    z = P_ATM * W * L / g * (1 - np.tanh(x) / x)
    assert f.stiffness_n_m == pytest.approx(z.real, rel=2e-5)
    assert f.damping_n_s_m == pytest.approx(z.imag / omega, rel=2e-5)


def test_gas_spring_limit():
    """sigma -> infinity: the trapped gas is the isothermal spring p A / g, the damping vanishes
    like sigma^-1/2 (edge layer of width W / sqrt(sigma))."""
    L, W, g = 50e-6, 5e-6, 2e-6
    mu_eff = _film(L, W, g).effective_viscosity_pa_s
    for sigma in (1e6, 1e8):
        omega = sigma * P_ATM * g**2 / (12 * mu_eff * W**2)
        f = _film(L, W, g, omega)
        spring = P_ATM * L * W / g
        assert abs(f.stiffness_n_m / spring - 1) < 5 / math.sqrt(sigma)
        assert f.damping_n_s_m * omega / f.stiffness_n_m < 5 / math.sqrt(sigma)


def test_long_plate_tilt_factor():
    """Long plate, local 1-D flow: c(t) / c(0) = int u^2 dx / L = 1 + t^2 L^2 / 12 (end effects
    O(W / L) = 1e-4 of the tilt part)."""
    W = 5e-6
    L = 1e4 * W
    for tl in (0.5, 1.0, 1.9):
        ratio = _film(L, W, tilt=tl / L).damping_n_s_m / _film(L, W).damping_n_s_m
        assert ratio == pytest.approx(1 + tl**2 / 12, rel=1e-4 * tl**2)


@pytest.mark.parametrize("L, W", [(12e-6, 5e-6), (5e-6, 15e-6)])
def test_tilt_both_branches_against_double_series(L, W):
    """Tilted face, closed form along the longer side (either one) against the direct double sum."""
    g, tilt = 2e-6, 0.8 / L
    mu_eff = _film(L, W, g).effective_viscosity_pa_s
    omega = 5.0 * P_ATM * g**2 / (12 * mu_eff * min(L, W) ** 2)  # sigma = 5
    f = _film(L, W, g, omega, tilt=tilt)
    c, k = _blech(L, W, g, omega, P_ATM, mu_eff, tilt=tilt)
    assert f.damping_n_s_m == pytest.approx(c, rel=1e-7)
    assert f.stiffness_n_m == pytest.approx(k, rel=1e-7)


def test_swap_length_and_width():
    """Without tilt the face is symmetric: the two summation branches agree (sigma = 5)."""
    a, b = _film(30e-6, 7e-6, omega=2e5), _film(7e-6, 30e-6, omega=2e5)
    assert a.damping_n_s_m == pytest.approx(b.damping_n_s_m, rel=1e-10)
    assert a.stiffness_n_m == pytest.approx(b.stiffness_n_m, rel=1e-10)


def test_series_truncation(monkeypatch):
    """N_SERIES_TERMS against ten times as many: the stated < 1e-9."""
    args = (50e-6, 5e-6, 2e-6, 2e5, P_ATM, 300.0)
    ref = D.squeeze_film(*args, tilt_per_m=4.5e3)
    monkeypatch.setattr(D, "N_SERIES_TERMS", 10 * D.N_SERIES_TERMS)
    fine = D.squeeze_film(*args, tilt_per_m=4.5e3)
    assert ref.damping_n_s_m == pytest.approx(fine.damping_n_s_m, rel=1e-9)


def test_squeeze_film_validates():
    with pytest.raises(ParameterError, match="gap_m=-1e-06"):
        D.squeeze_film(50e-6, 5e-6, -1e-6, 1.0, P_ATM, 300.0)
    with pytest.raises(ParameterError, match="pressure_pa=0.0"):
        D.squeeze_film(50e-6, 5e-6, 1e-6, 1.0, 0.0, 300.0)


# ------------------------------------------------------------------------- thermoelastic
def _lifshitz_roukes(omega, params, t_m, T):
    """Exact thin-beam thermoelastic loss (Lifshitz & Roukes 2000, Eq. 12), independent of Zener."""
    chi = params.thermal_conductivity_w_m_k / (params.density_kg_m3 * params.specific_heat_j_kg_k)
    xi = t_m * np.sqrt(omega / (2 * chi))
    delta = params.youngs_modulus_pa * params.thermal_expansion_per_k**2 * T / (
        params.density_kg_m3 * params.specific_heat_j_kg_k)
    return delta * (6 / xi**2 - 6 / xi**3 * (np.sinh(xi) + np.sin(xi)) / (np.cosh(xi) + np.cos(xi)))


def test_zener_peak():
    """Zener: the loss peaks at omega tau = 1 at Delta / 2."""
    p = DeviceParams()
    delta, tau = D.zener_relaxation_strength(p, 300.0), D.zener_relaxation_time_s(p, 5e-6)
    r = minimize_scalar(lambda lw: -D.zener_inverse_q(math.exp(lw) / tau, delta, tau), bounds=(-3, 3),
                        method="bounded", options={"xatol": 1e-10})
    assert math.exp(r.x) == pytest.approx(1.0, abs=1e-6)
    assert -r.fun == pytest.approx(delta / 2, rel=1e-12)


def test_zener_against_lifshitz_roukes():
    """Zener's tau = t^2 / (pi^2 chi) is within 1.5 % of the exact thin-beam loss up to the peak
    (their low-frequency ratio is 5 * 2 / pi^2 = 1.013; at the peak 1.012)."""
    p = DeviceParams()
    t_m = 5e-6
    delta, tau = D.zener_relaxation_strength(p, 300.0), D.zener_relaxation_time_s(p, t_m)
    w = np.logspace(-4, 0, 60) / tau
    ratio = D.zener_inverse_q(w, delta, tau) / _lifshitz_roukes(w, p, t_m, 300.0)
    assert np.all((ratio > 1.0) & (ratio < 1.015)), ratio


# ------------------------------------------------------------------------- per plane
def _model(vdc=10.0, params=None):
    return build_model(params or DeviceParams(), OperatingPoint(v_dc_drive_v=vdc, v_dc_sense_v=vdc, v_ac_v=0.0))


def test_total_is_the_sum_of_inverses():
    for pd in D.plane_damping(_model(), 300.0, 100.0, anchor_q=3e4):
        assert pd.q_anchor == 3e4
        assert 1 / pd.q_total == pytest.approx(1 / pd.q_squeeze_film + 1 / pd.q_thermoelastic + 1 / 3e4, rel=1e-14)


def test_thermoelastic_q_scales_with_the_stored_energy():
    """Q_ted = Q_Z K / K_b: only the bending strain relaxes. Unbiased, Q_ted is Zener's; biased,
    Q_ted(10 V) / Q_ted(0 V) = [Q_Z(w10) / Q_Z(w0)] (w10 / w0)^2 (the frequencies carry K / M)."""
    m0, m10 = _model(0.0), _model(10.0)
    p = DeviceParams()
    for i, (a, b) in enumerate(zip(D.plane_damping(m0, 300.0, P_ATM), D.plane_damping(m10, 300.0, P_ATM),
                                   strict=True)):
        t_m = (p.beam_thickness_m, p.beam_width_m)[i]
        qz = lambda w: 1 / D.zener_inverse_q(w, D.zener_relaxation_strength(p, 300.0),  # noqa: E731
                                             D.zener_relaxation_time_s(p, t_m))
        assert a.q_thermoelastic == pytest.approx(qz(a.omega_rad_s), rel=1e-12)
        expect = qz(b.omega_rad_s) / qz(a.omega_rad_s) * (b.omega_rad_s / a.omega_rad_s) ** 2
        assert b.q_thermoelastic / a.q_thermoelastic == pytest.approx(expect, rel=1e-10)
        assert 5e5 < a.q_thermoelastic < 1.2e6  # Delta ~ 2e-4, omega tau ~ 6e-3


def test_table1_squeeze_film_against_hand_estimate():
    """Table 1 at 1 atm, 10 V: Q_sf = w M / c with c from the incompressible rectangle
    (tanh series), the long-plate tilt factor 1 + (t L)^2 / 12 and the mean static gap. The film
    is a damper (sigma ~ 3e-3: compressibility ~sigma^2); the tilt factor's finite-plate
    correction is O(W/L) of its 0.4 %: 1e-3."""
    m = _model()
    p = m.params
    L, W = 2 * p.eccentricity_m, p.electrode_height_m
    n = np.arange(1, 200, 2, dtype=float)
    beta = 1 - 192 * W / (np.pi**5 * L) * np.sum(np.tanh(n * np.pi * L / (2 * W)) / n**5)
    for i, pd in enumerate(D.plane_damping(m, 300.0, P_ATM)):
        g = p.gap_m - m.statics[i].com_m
        kn = float(D.mean_free_path_m(P_ATM, 300.0)) / g
        mu_eff = D.sutherland_viscosity_pa_s(300.0) / (1 + 9.638 * kn**1.159)
        tl = m.shapes[i].tip[1] * L
        c = mu_eff * L * W**3 / g**3 * beta * (1 + tl**2 / 12)
        assert pd.film.squeeze_number < 0.01
        assert pd.q_squeeze_film == pytest.approx(pd.omega_rad_s * m.mass_kg[i] / c, rel=1e-3)
        assert 200 < pd.q_squeeze_film < 350  # not "far below 200": the film is the 50 x 5 um electrode


def test_squeeze_q_follows_the_effective_viscosity():
    """With sigma << 1 the film is viscous: Q_sf mu_eff is the same at every pressure (1e-5) and the
    temperature enters through Sutherland's mu(T)."""
    m = _model()
    prods = []
    for pr in (1e3, 1e4, P_ATM):
        pd = D.plane_damping(m, 300.0, pr)[1]
        prods.append(pd.q_squeeze_film * pd.film.effective_viscosity_pa_s)
    assert np.ptp(prods) / prods[0] < 1e-5
    hot = D.plane_damping(m, 350.0, P_ATM)[1]
    assert hot.film.viscosity_pa_s == pytest.approx(D.sutherland_viscosity_pa_s(350.0), rel=1e-15)
    assert hot.q_squeeze_film < D.plane_damping(m, 300.0, P_ATM)[1].q_squeeze_film  # gas gets more viscous


def test_overdamped_is_refused_naming_the_pressure():
    """A 50 x 20 um electrode over 0.8 um at 1 atm: Q_sf ~ 0.4, refused (field and value named)."""
    d = DeviceParams(electrode_height_m=20e-6, gap_m=0.8e-6)
    op = OperatingPoint(v_dc_drive_v=0.0, v_dc_sense_v=0.0, v_ac_v=0.0)
    with pytest.raises(ParameterError, match=r"package_pressure_pa=101325.0: .*overdamped"):
        D.physical_operating_point(d, op, 300.0, P_ATM)
    op2, planes = D.physical_operating_point(d, op, 300.0, 10.0)
    assert op2.q_drive == planes[0].q_total and op2.q_sense == planes[1].q_total
