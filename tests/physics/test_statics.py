"""Statics and pull-in: the exact tip reduction against an independent BVP solve, and known limits.

Independent references:
* scipy.integrate.solve_bvp on the full field equation EI v'''' - T v'' - m Omega^2 v = 0
  with the nonlinear tip BCs written out here from the energy (forces from the paper's
  closed forms, not from gyro_sim.physics.electrostatics);
* the scalar parallel-plate problem k v_c = eps A V^2 / (2 (g - v_c)^2) for the lumped model;
* the closed-form pull-in sqrt(8 k g^3 / (27 eps A)) and travel g/3;
* a first-order (envelope-theorem) prediction of the centrifugal pull-in shift;
* finite differences for the Jacobian, scipy quad for the distributed force.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad, solve_bvp
from scipy.optimize import brentq

from gyro_sim.physics import electrostatics as es
from gyro_sim.physics import statics
from gyro_sim.physics.params import DeviceParams
from gyro_sim.physics.statics import StaticState
from gyro_sim.validation import ParameterError, PullInError

P = DeviceParams()
L, G, E_ECC = P.beam_length_m, P.gap_m, P.eccentricity_m
W100, W1000 = 2 * math.pi * 100, 2 * math.pi * 1000  # "100 Hz, 1000 Hz" = rev/s, in rad/s
MODELS = ("lumped", "distributed")


# ------------------------------------------------------- independent force model
def ref_forces(p, vL, th, V, model):
    """Force and moment about the beam end (N, N m) from the paper's closed forms.

    Lumped (Eq. 10-11): eps A V^2 / (2 (g - v_c)^2) at the centre of mass.
    Distributed (Eq. 12-13): F = eps e h V^2 / ((g - v - 2 e v') (g - v)) and
    M = eps h V^2 / (2 v'^2) (ln((u - 2 e v')/u) + 2 e v' / (u - 2 e v')), u = g - v; for small
    x = 2 e v'/u the bracket is sum_{n>=2} (n-1)/n x^n (series, avoids the 0/0 cancellation).
    """
    eps, g, e, h = p.permittivity_f_m, p.gap_m, p.eccentricity_m, p.electrode_height_m
    if model == "lumped":
        u = g - vL - e * th
        F = eps * 2 * e * h * V**2 / (2 * u**2)
        return F, e * F
    u = g - vL
    x = 2 * e * th / u
    F = eps * e * h * V**2 / ((u - 2 * e * th) * u)
    if abs(x) < 1e-2:
        n = np.arange(2, 14)  # truncation x^12 < 1e-24 relative to the leading term
        M = 2 * eps * h * V**2 * e**2 / u**2 * float(np.sum((n - 1) / n * x ** (n - 2)))
    else:
        M = eps * h * V**2 / (2 * th**2) * (math.log(1 - x) + x / (1 - x))
    return F, M


def jcf_of(p, plane):
    # body spun about x while tilted about z (sense) / y (drive): KE = Omega^2/2 (J11 cos^2 + J22 sin^2)
    return (p.j22_kg_m2 if plane == "sense" else p.j33_kg_m2) - p.j11_kg_m2


def tip_residuals(p, y_tip, V, model, omega, plane="sense"):
    """The two tip BCs (dimensional: N and N m) at y = (v, v', v'', v''') at x = L."""
    EI, M, Jb = p.bending_stiffness_n_m2, p.body_mass_kg, p.beam_rotary_inertia_kg_m
    e = p.eccentricity_m
    v, dv, d2v, d3v = y_tip
    vc = v + e * dv
    F1, F2 = ref_forces(p, v, dv, V, model)
    T = Jb * omega**2
    shear = [EI * d3v, -T * dv, M * omega**2 * vc, F1]
    moment = [EI * d2v, -e * M * omega**2 * vc, -jcf_of(p, plane) * omega**2 * dv, -F2]
    return sum(shear), sum(moment), max(map(abs, shear)), max(map(abs, moment))


def solve_full_bvp(p, V, model, omega, plane="sense", guess=None):
    """solve_bvp in xi = x/L, u = v/g (so all unknowns are O(0.01..1))."""
    EI = p.bending_stiffness_n_m2
    m, M, Jb = p.beam_mass_per_length_kg_m, p.body_mass_kg, p.beam_rotary_inertia_kg_m
    g, e = p.gap_m, p.eccentricity_m
    tau = Jb * omega**2 * L**2 / EI
    kap = m * omega**2 * L**4 / EI
    bM = M * omega**2 * L**3 / EI
    jc = jcf_of(p, plane) * omega**2 * L / EI
    r = e / L

    def f(x, y):
        return np.vstack([y[1], y[2], y[3], tau * y[2] + kap * y[0]])

    def bc(ya, yb):
        F1, F2 = ref_forces(p, yb[0] * g, yb[1] * g / L, V, model)
        uc = yb[0] + r * yb[1]
        return np.array([
            ya[0], ya[1],
            yb[3] - tau * yb[1] + bM * uc + F1 * L**3 / (EI * g),
            yb[2] - r * bM * uc - jc * yb[1] - F2 * L**2 / (EI * g),
        ])

    x = np.linspace(0.0, 1.0, 30)
    y0 = np.zeros((4, x.size)) if guess is None else guess(x)
    sol = solve_bvp(f, bc, x, y0, tol=1e-10, bc_tol=1e-12, max_nodes=20000)
    assert sol.status == 0, sol.message
    return sol, f, bc


def cubic_guess(vc_over_g):
    """Shape of a cantilever loaded at the centre of mass, scaled to c.o.m. deflection vc (in g)."""
    r = E_ECC / L
    kc = 1 / 3 + r + r * r

    def guess(x):
        s = vc_over_g / kc
        return np.vstack([s * (x**2 * (3 - x) / 6 + r * x**2 / 2), s * (x - x**2 / 2 + r * x),
                          s * (1 - x + r) * np.ones_like(x), -s * np.ones_like(x)])

    return guess


CASES = [(model, w, V) for model in MODELS for w in (0.0, W1000) for V in (10.0, 20.0, 26.0)]


@pytest.mark.parametrize("model,omega,V", CASES)
def test_equilibrium_matches_solve_bvp(model, omega, V):
    sol, f, bc = solve_full_bvp(P, V, model, omega)
    # the collocation residual is controlled to tol=1e-10 (relative); assert it was met
    assert np.max(sol.rms_residuals) < 1e-9
    # and re-evaluate the ODE residual of the spline solution independently at off-mesh points
    xs = np.linspace(0, 1, 101)[1:-1] + 0.003
    ys, dys = sol.sol(xs), sol.sol(xs, 1)
    assert np.max(np.abs(dys - f(xs, ys))) < 1e-6 * np.max(np.abs(ys[1:]))  # C1 cubic: O(h^3) between nodes
    assert np.max(np.abs(bc(sol.y[:, 0], sol.y[:, -1]))) < 1e-11  # bc_tol=1e-12 (nondimensional)

    st = statics.equilibrium(P, V, model, "sense", omega)
    vL = sol.y[0, -1] * G
    th = sol.y[1, -1] * G / L
    # both are converged to ~1e-11 (measured 4e-11 worst, at 10 V); 1e-8 leaves margin
    assert st.beam_end_m == pytest.approx(vL, rel=1e-8)
    assert st.theta_rad == pytest.approx(th, rel=1e-8)
    assert st.com_m == pytest.approx(vL + E_ECC * th, rel=1e-8)
    assert st.far_end_m == pytest.approx(vL + 2 * E_ECC * th, rel=1e-8)

    # the exact profile: ODE by finite differences, clamped end, both tip BCs
    x = np.linspace(0.05, 0.95, 10) * L
    hstep = 1e-4 * L
    y = statics.beam_profile(P, st, x)
    yp, ym = statics.beam_profile(P, st, x + hstep), statics.beam_profile(P, st, x - hstep)
    EI = P.bending_stiffness_n_m2
    T, mO2 = P.beam_rotary_inertia_kg_m * omega**2, P.beam_mass_per_length_kg_m * omega**2
    for k in range(3):  # derivative chain, central difference O(h^2) ~ 1e-8
        fd = (yp[k] - ym[k]) / (2 * hstep)
        assert np.max(np.abs(fd - y[k + 1])) < 1e-6 * np.max(np.abs(y[k + 1]))
    d4 = (yp[3] - ym[3]) / (2 * hstep)
    terms = [EI * d4, -T * y[2], -mO2 * y[0]]
    # v'''' is tiny (the load is at the tip); scale the residual by the largest term or EI v'''/L
    scale = max(np.max(np.abs(EI * y[3])) / L, max(np.max(np.abs(t)) for t in terms))
    assert np.max(np.abs(sum(terms))) < 1e-5 * scale
    y0 = statics.beam_profile(P, st, [0.0])[:, 0]
    assert abs(y0[0]) < 1e-15 * G and abs(y0[1]) < 1e-15 * G / L
    yL = statics.beam_profile(P, st, [L])[:, 0]
    rs, rm, ss, sm = tip_residuals(P, yL, V, model, omega)
    assert abs(rs) < 1e-9 * ss and abs(rm) < 1e-9 * sm  # exact reduction: rounding-level residuals
    # the solve_bvp solution's tip BCs in dimensional form too
    yb = sol.y[:, -1] * np.array([G, G / L, G / L**2, G / L**3])
    rs, rm, ss, sm = tip_residuals(P, yb, V, model, omega)
    assert abs(rs) < 1e-9 * ss and abs(rm) < 1e-9 * sm


@pytest.mark.parametrize("model", MODELS)
def test_unstable_branch_point_matches_solve_bvp(model):
    """A point of the traced unstable branch (c.o.m. at ~0.5 g) is a solution of the full BVP."""
    br = statics.trace_branch(P, model, "sense", 0.0, n_points=60)
    k = int(np.argmin(np.abs(br.com_m - 0.5 * G)))
    assert not br.stable[k]
    V = float(br.v_dc_v[k])
    sol, _, _ = solve_full_bvp(P, V, model, 0.0, guess=cubic_guess(0.55))  # guess off by 10 %
    assert sol.y[0, -1] * G == pytest.approx(br.beam_end_m[k], rel=1e-8)
    assert sol.y[1, -1] * G / L == pytest.approx(br.theta_rad[k], rel=1e-8)


def test_drive_plane_with_spin_uses_its_own_body_inertia():
    """Drive plane at 1000 Hz: j_cf = J33 - J11 (sense would use J22 - J11)."""
    V = 20.0
    sol, _, _ = solve_full_bvp(P, V, "lumped", W1000, plane="drive")
    st = statics.equilibrium(P, V, "lumped", "drive", W1000)
    assert st.theta_rad == pytest.approx(sol.y[1, -1] * G / L, rel=1e-8)
    st_sense = statics.equilibrium(P, V, "lumped", "sense", W1000)
    # the planes differ by (J33-J22) Omega^2 theta^2 only: tiny but far above the 1e-8 agreement
    assert abs(st.theta_rad / st_sense.theta_rad - 1) > 1e-8


def test_lumped_equilibrium_is_the_scalar_parallel_plate_problem():
    """At Omega = 0 the lumped model is k v_c = eps A V^2 / (2 (g - v_c)^2), loaded at the c.o.m."""
    k, epsA = P.stiffness_at_com_n_m, P.permittivity_f_m * P.electrode_area_m2
    EI = P.bending_stiffness_n_m2
    for V in (1.0, 10.0, 20.0, 27.0):
        vc = brentq(lambda u: k * u - epsA * V**2 / (2 * (G - u) ** 2), 0, G / 3, xtol=1e-22, rtol=1e-15)
        st = statics.equilibrium(P, V, "lumped")
        assert st.com_m == pytest.approx(vc, rel=1e-10)  # both root-found to ~1e-14
        F = k * vc
        assert st.beam_end_m == pytest.approx(F * (L**3 / 3 + E_ECC * L**2 / 2) / EI, rel=1e-10)
        assert st.theta_rad == pytest.approx(F * (L**2 / 2 + E_ECC * L) / EI, rel=1e-10)


def test_tip_stiffness_limits_and_symmetry():
    EI = P.bending_stiffness_n_m2
    S0 = statics.tip_stiffness(P, "sense", 0.0)
    ref = EI / L**3 * np.array([[12, -6 * L], [-6 * L, 4 * L**2]])
    assert np.allclose(S0, ref, rtol=1e-10, atol=0)  # expm of a nilpotent matrix: rounding only
    assert statics.stiffness_at_com(P) == pytest.approx(P.stiffness_at_com_n_m, rel=1e-10)
    # with spin the problem stays conservative (centrifugal potential): S must stay symmetric;
    # a wrong sign of the T v' term in the shear BC would break this at ~1e-4
    for plane in ("sense", "drive"):
        S = statics.tip_stiffness(P, plane, W1000)
        assert abs(S[0, 1] - S[1, 0]) < 1e-12 * abs(S[0, 1])
        assert statics.stiffness_at_com(P, plane, W1000) < P.stiffness_at_com_n_m  # spin softens


# ----------------------------------------------------------- electrostatic forces
TILTS = [(0.0, 1 - 1e-7), (0.0, 0.999), (0.2, 0.5), (0.2, 0.1), (0.2, 0.05), (0.2, 0.02), (0.5, 0.3), (0.1, 1.2)]


@pytest.mark.parametrize("vl_frac,min_gap_frac", TILTS)
def test_distributed_quadrature_equals_closed_form(vl_frac, min_gap_frac):
    """Gauss quadrature of the pressure = Eq. (12)-(13) = scipy quad, down to a far-end gap of 2 % g.

    min_gap_frac > 1 - vl_frac means the body tilts away from the electrode (theta < 0).
    """
    vL = vl_frac * G
    th = ((G - vL) - min_gap_frac * G) / (2 * E_ECC)
    q = es.generalized_force_per_v2(P, vL, th, "distributed")
    ref = ref_forces(P, vL, th, 1.0, "distributed")
    eps, h = P.permittivity_f_m, P.electrode_height_m
    pres = lambda s: eps * h / (2 * (G - vL - s * th) ** 2)
    qq = (quad(pres, 0, 2 * E_ECC, epsabs=0, epsrel=1e-13)[0],
          quad(lambda s: s * pres(s), 0, 2 * E_ECC, epsabs=0, epsrel=1e-13)[0])
    # closed form vs adaptive quad agree to ~5e-15; 64-node Gauss to 2e-14 at a 2 % gap
    assert ref == pytest.approx(qq, rel=1e-12)
    assert q == pytest.approx(qq, rel=1e-12)
    if th != 0 and abs(2 * E_ECC * th / (G - vL)) >= 1e-2:
        cf = es.closed_form_distributed_per_v2(P, vL, th)
        assert cf == pytest.approx(qq, rel=1e-11)  # closed-form 0/0 cancellation ~ eps / x^2


def test_zero_tilt_distributed_equals_lumped():
    """Uniform gap: the distributed force is eps A V^2/(2 u^2) at the face centre (= the c.o.m.)."""
    for vL in (0.0, 0.3 * G):
        d = es.generalized_force_per_v2(P, vL, 0.0, "distributed")
        lmp = es.generalized_force_per_v2(P, vL, 0.0, "lumped")
        assert d == pytest.approx(lmp, rel=1e-13)


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("vl_frac,th_rad", [(0.0, 0.0), (0.1, 2e-3), (0.3, 8e-3), (0.2, -4e-3)])
def test_force_jacobian_equals_finite_differences(model, vl_frac, th_rad):
    vL = vl_frac * G
    J = es.force_jacobian_per_v2(P, vL, th_rad, model)
    hv, ht = 1e-6 * G, 1e-6 * G / E_ECC  # central differences: O(h^2) ~ 1e-12, rounding ~ 1e-10
    fd = np.empty((2, 2))
    fd[:, 0] = (es.generalized_force_per_v2(P, vL + hv, th_rad, model)
                - es.generalized_force_per_v2(P, vL - hv, th_rad, model)) / (2 * hv)
    fd[:, 1] = (es.generalized_force_per_v2(P, vL, th_rad + ht, model)
                - es.generalized_force_per_v2(P, vL, th_rad - ht, model)) / (2 * ht)
    for i in range(2):
        for j in range(2):
            assert J[i, j] == pytest.approx(fd[i, j], rel=1e-7), (i, j)


def test_unknown_model_is_rejected():
    with pytest.raises(ValueError, match="model"):
        es.generalized_force_per_v2(P, 0.0, 0.0, "fringing")
    with pytest.raises(ValueError, match="model"):
        statics.equilibrium(P, 1.0, model="fringing")


# --------------------------------------------------------------------- pull-in
def test_lumped_pull_in_is_parallel_plate():
    v_pi, far, com = statics.pull_in(P, "lumped", "sense", 0.0)
    k, epsA = P.stiffness_at_com_n_m, P.permittivity_f_m * P.electrode_area_m2
    assert v_pi == pytest.approx(math.sqrt(8 * k * G**3 / (27 * epsA)), rel=1e-10)  # maximum value: 2nd-order flat
    # the maximiser of a flat maximum is found to ~sqrt(eps_machine): measured 3e-9 relative
    assert com == pytest.approx(G / 3, rel=1e-6)
    print(f"lumped pull-in {v_pi:.6f} V, c.o.m. travel {com / G:.9f} g, far end {far * 1e6:.5f} um")
    # both planes see the same static stiffness at Omega = 0
    assert statics.pull_in(P, "lumped", "drive", 0.0)[0] == pytest.approx(v_pi, rel=1e-12)


def test_distributed_pull_in_is_below_lumped():
    lump = statics.pull_in(P, "lumped")[0]
    dist, far, com = statics.pull_in(P, "distributed")
    rel = 1 - dist / lump
    print(f"distributed pull-in {dist:.6f} V vs lumped {lump:.6f} V: {100 * rel:.4f} % lower; "
          f"c.o.m. travel {com / G:.5f} g")
    # the far end of the tilted body is closer than the c.o.m.: a fraction of a percent lower (0.38 %)
    assert 0.003 < rel < 0.005
    assert com < G / 3  # and it snaps before the c.o.m. reaches g/3
    # the stable branches nearly coincide (paper: Eq. 10-11 'excellent' for the stable branch)
    st_l, st_d = statics.equilibrium(P, 20.0, "lumped"), statics.equilibrium(P, 20.0, "distributed")
    assert st_d.far_end_m == pytest.approx(st_l.far_end_m, rel=2e-3)
    assert st_d.far_end_m > st_l.far_end_m


def _centrifugal_mass_of_static_shape(p, plane):
    """First-order (envelope theorem) centrifugal term of k_c: k_c(Omega) = k_c - Omega^2 S[phi_s] + O(Omega^4).

    k_c = min over shapes with phi_c = 1 of EI int phi''^2 - Omega^2 S[phi], so d k_c / d Omega^2 is
    -S at the static minimiser phi_s (cantilever under a force at the c.o.m.):
    S = m int phi^2 - rho I int phi'^2 + M phi_c^2 + j_cf phi'(L)^2.
    """
    e = p.eccentricity_m
    c = L**3 / 3 + e * L**2 + e * e * L
    phi = lambda x: (x * x * (3 * L - x) / 6 + e * x * x / 2) / c
    dphi = lambda x: (x * L - x * x / 2 + e * x) / c
    m, Jb, M = p.beam_mass_per_length_kg_m, p.beam_rotary_inertia_kg_m, p.body_mass_kg
    return (m * quad(lambda x: phi(x) ** 2, 0, L, epsabs=0, epsrel=1e-13)[0]
            - Jb * quad(lambda x: dphi(x) ** 2, 0, L, epsabs=0, epsrel=1e-13)[0]
            + M + jcf_of(p, plane) * dphi(L) ** 2)


@pytest.mark.parametrize("plane", ["sense", "drive"])
def test_spin_shifts_pull_in_by_order_omega2_over_omega1_2(plane):
    from gyro_sim.physics.modes import natural_frequency_hz

    k = P.stiffness_at_com_n_m
    Sm = _centrifugal_mass_of_static_shape(P, plane)
    w1 = 2 * math.pi * natural_frequency_hz(P, plane)
    # the spun stiffness at the c.o.m. (exact reduction, expm) vs the envelope prediction: the
    # neglected O(Omega^4) is (Omega/omega1)^2 ~ 1e-3 of the shift (measured 1.8e-6 at 1000 Hz,
    # scaling as Omega^2); 1e-4 still catches any single centrifugal term (j_cf alone is 4e-3)
    for w in (W100, W1000):
        dk = statics.stiffness_at_com(P, plane, w) / k - 1
        assert dk == pytest.approx(-w**2 * Sm / k, rel=1e-4)
    for model in MODELS:
        v0 = statics.pull_in(P, model, plane, 0.0)[0]
        s100 = statics.pull_in(P, model, plane, W100)[0] / v0 - 1
        s1000 = statics.pull_in(P, model, plane, W1000)[0] / v0 - 1
        # lumped: V_pi ~ sqrt(k_c) exactly, so the shift is sqrt(1 + dk/k) - 1, dk = -Omega^2 S
        pred = {w: math.sqrt(1 - w**2 * Sm / k) - 1 for w in (W100, W1000)}
        print(f"{plane} {model}: Omega=100 Hz shift {s100:.4e}, 1000 Hz shift {s1000:.4e} "
              f"(first-order prediction {pred[W1000]:.4e}, (Omega/omega1)^2 = {(W1000 / w1) ** 2:.3e})")
        assert -1e-3 < s100 < 0  # the issue: 100 Hz shifts pull-in by less than 0.1 %
        # lumped: same 1e-4 as above; distributed: the force distribution along the branch changes
        # slightly with spin (measured 5e-4 of the shift), 2e-3 bound
        tol = 1e-4 if model == "lumped" else 2e-3
        assert s100 == pytest.approx(pred[W100], rel=tol)
        assert s1000 == pytest.approx(pred[W1000], rel=tol)
        # and it is O(Omega^2/omega1^2): the prefactor is 1/2 x (static-shape / modal mass) ~ 0.5
        assert 0.45 < -s1000 / (W1000 / w1) ** 2 < 0.55


# ----------------------------------------------------------------- branches
def _state(br, i):
    return StaticState(float(br.v_dc_v[i]), float(br.beam_end_m[i]), float(br.theta_rad[i]), float(br.com_m[i]),
                       float(br.far_end_m[i]), br.pull_in_v, br.model, br.plane, br.omega_rad_s)


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("omega", [0.0, W1000])
def test_tangent_stiffness_definite_on_stable_indefinite_on_unstable(model, omega):
    br = statics.trace_branch(P, model, "sense", omega, n_points=80)
    D = np.diag([1.0, L])  # congruence to uniform units (N/m): definiteness is unchanged
    near = np.abs(br.far_end_m / br.pull_in_far_end_m - 1) < 0.01  # skip the fold itself
    n_stable = n_unstable = 0
    for i in range(1, len(br.v_dc_v)):
        if near[i]:
            continue
        lam = np.linalg.eigvalsh(D @ statics.tangent_stiffness(P, _state(br, i)) @ D)
        if br.stable[i]:
            assert lam[0] > 0, (i, lam)
            n_stable += 1
        else:
            assert lam[0] < 0 < lam[1], (i, lam)
            n_unstable += 1
    assert n_stable > 20 and n_unstable > 20
    # at the fold the smallest eigenvalue crosses zero
    i_pi = int(np.argmin(np.abs(br.far_end_m - br.pull_in_far_end_m)))
    lam = np.linalg.eigvalsh(D @ statics.tangent_stiffness(P, _state(br, i_pi)) @ D)
    assert abs(lam[0]) < 1e-6 * lam[1]


@pytest.mark.parametrize("model", MODELS)
def test_trace_branch_shape(model):
    br = statics.trace_branch(P, model, "sense", 0.0, n_points=100)
    v = br.v_dc_v
    assert np.max(v) == pytest.approx(br.pull_in_v, rel=1e-12)
    st, un = br.stable, ~br.stable
    assert np.all(np.diff(v[st]) > 0)  # V rises along the stable branch ...
    assert np.all(np.diff(v[un]) < 0)  # ... and falls along the unstable one
    assert np.all(np.diff(br.far_end_m) > 0)
    assert br.far_end_m[-1] == pytest.approx(0.98 * G)
    assert br.far_end_m[0] == 0.0 and v[0] == 0.0
    # stable points are the equilibria found by equilibrium()
    i = int(np.sum(st)) // 2
    assert statics.equilibrium(P, float(v[i]), model).far_end_m == pytest.approx(br.far_end_m[i], rel=1e-9)


@pytest.mark.parametrize("model", MODELS)
def test_at_or_above_pull_in_raises(model):
    v_pi = statics.pull_in(P, model)[0]
    for V in (v_pi, v_pi * 1.001, 100.0):
        with pytest.raises(PullInError, match="v_dc_v") as info:
            statics.equilibrium(P, V, model)
        assert info.value.field == "v_dc_v"
    statics.equilibrium(P, v_pi * (1 - 1e-6), model)  # just below: fine


@pytest.mark.parametrize("bad", [-1.0, float("nan"), float("inf")])
def test_bad_bias_raises(bad):
    with pytest.raises(ParameterError, match="v_dc_v"):
        statics.equilibrium(P, bad)


def test_spin_beyond_centrifugal_divergence_is_a_clear_error():
    """Above ~35 kHz (rev/s) the centrifugal softening alone makes the beam statically unstable.

    The divergence spin is where k_c(Omega) crosses zero: bracket it with the envelope
    estimate k_c - Omega^2 S = 0 (a lower stiffness bound would need O(Omega^4); the bracket
    [0.9, 1.1] x sqrt(k_c / S) is generous).
    """
    k = P.stiffness_at_com_n_m
    w_div = math.sqrt(k / _centrifugal_mass_of_static_shape(P, "sense"))
    statics.pull_in(P, "lumped", "sense", 0.9 * w_div)  # fine below
    assert statics.stiffness_at_com(P, "sense", 0.9 * w_div) > 0
    for w in (1.1 * w_div, 2 * math.pi * 1e5, 2 * math.pi * 1e6):
        with pytest.raises(ParameterError, match="omega_rad_s"):
            statics.pull_in(P, "lumped", "sense", w)
        with pytest.raises(ParameterError, match="omega_rad_s"):
            statics.equilibrium(P, 1.0, "distributed", "sense", w)
