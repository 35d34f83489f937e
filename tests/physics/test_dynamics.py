"""Linearised 2-DOF drive/sense dynamics: structure, exact limits, and a time-domain cross-check.

Independent references:
* closed-form eigenfrequencies of the undamped gyroscopic 2-DOF (derived below);
* scipy.integrate.solve_ivp of the second-order ODE for the steady-state response;
* the exact frequency equation with the linearised electrostatic tip spring (biased modes);
* the scalar parallel-plate problem for the lumped electrostatic stiffness and forcing.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from gyro_sim.physics.dynamics import DRIVE, SENSE, OperatingPoint, build_model
from gyro_sim.physics.electrostatics import force_jacobian_per_v2
from gyro_sim.physics.modes import mode_shape
from gyro_sim.physics.params import DeviceParams
from gyro_sim.validation import ParameterError

P = DeviceParams()
OP = OperatingPoint()  # the paper's Fig. 3 point: 10 V on both, V_AC = 3 V, Q = 200
W100 = 2 * math.pi * 100  # 36 000 deg/s


def _undamped(op=OP, params=P):
    return build_model(params, op.replace(q_drive=1e12, q_sense=1e12))


# ------------------------------------------------------------------ structure
def test_zero_spin_decouples_drive_and_sense():
    model = build_model(P, OP)
    A, B, C, D = model.state_space(0.0)
    # q = state 0 (vel 2), p = state 1 (vel 3): every cross entry is exactly zero
    for i, j in [(2, 1), (3, 0), (2, 3), (3, 2), (0, 1), (1, 0), (0, 3), (1, 2)]:
        assert A[i, j] == 0.0, (i, j)
    assert B[2, 1] == 0.0 and B[3, 0] == 0.0
    # ... and the coupling really appears with spin (so the check above can fail)
    A1 = model.state_space(W100)[0]
    assert A1[2, 3] != 0.0 and A1[3, 2] != 0.0
    # decoupled eigenvalues are the damped single-DOF ones: omega_n sqrt(1 - 1/(4 Q^2))
    wn = model.natural_frequencies_rad_s(0.0)
    expected = np.sort(wn * np.sqrt(1 - 1 / (4 * np.array([OP.q_drive, OP.q_sense]) ** 2))) / (2 * math.pi)
    assert model.eigenfrequencies_hz(0.0) == pytest.approx(expected, rel=1e-12)


def test_coriolis_sign_and_euler_terms_follow_the_paper():
    """Paper Eq. (4): m v'' - 2 m Omega w' - m Omega' w ...: the sense row sees -2 gamma_c Omega q'.

    (-2 Omega e_x x (w' e_z) = +2 Omega w' e_y: a +z drive velocity pushes the sense mode +y.)
    """
    model = build_model(P, OP)
    G = model.G(W100)
    assert G[SENSE, DRIVE] == pytest.approx(-2 * model.coriolis_kg * W100, rel=1e-15)
    assert G[DRIVE, SENSE] == -G[SENSE, DRIVE]
    K = model.K(0.0, 1.0) - model.K(0.0, 0.0)  # the Omega-dot part
    assert K[SENSE, DRIVE] < 0 < K[DRIVE, SENSE]
    # magnitude: m int phi psi + M + (J33 - J11/2) phi' psi' differs from the sense modal mass
    # m int phi^2 + rho I int phi'^2 + M + J33 phi'^2 only by the small rotary terms (measured
    # 3e-4 relative, like 1 - gamma); 2e-3 bounds it and still catches a lost M or beam term
    assert abs(K[SENSE, DRIVE]) == pytest.approx(model.mass_kg[SENSE], rel=2e-3)


def test_gamma_identity_for_a_symmetric_body():
    """Square body section (a_M = b_M): J22 = J33, drive and sense shapes coincide, and
    M_s - gamma_c = rho I int phi'^2 + (J11/2) phi'(L)^2 exactly (from the kinetic energy)."""
    sq = DeviceParams(body_width_m=5e-6)
    model = build_model(sq, OperatingPoint(v_dc_drive_v=0.0, v_dc_sense_v=0.0, v_ac_v=0.0))
    assert model.mass_kg[DRIVE] == pytest.approx(model.mass_kg[SENSE], rel=1e-13)
    phi = mode_shape(sq, "sense")
    from gyro_sim.physics.modes import quadrature

    x, w = quadrature(sq.beam_length_m, 64)
    slope2 = float(np.sum(w * phi.derivatives(x)[1] ** 2))
    deficit = sq.beam_rotary_inertia_kg_m * slope2 + 0.5 * sq.j11_kg_m2 * phi.tip[1] ** 2
    assert model.mass_kg[SENSE] - model.coriolis_kg == pytest.approx(deficit, rel=1e-9)
    # Table 1 device: gamma just below 1
    g = build_model(P, OP).gamma
    print(f"Table 1 gamma = {g:.6f}")
    assert 0.999 < g < 1.0


# --------------------------------------------------- rotating-frame eigenvalues
def _matched(model, S, gamma_c):
    """A copy of ``model`` with identical drive and sense modes (undamped)."""
    M = float(model.mass_kg[SENSE])
    K = float(model.stiffness_bending_n_m[SENSE] + model.stiffness_electrostatic_n_m[SENSE])
    return dataclasses.replace(
        model,
        mass_kg=np.array([M, M]),
        stiffness_bending_n_m=np.array([K, K]),
        stiffness_electrostatic_n_m=np.zeros(2),
        centrifugal_kg=np.array([S, S]),
        damping_n_s_m=np.zeros(2),
        coriolis_kg=gamma_c,
    )


@pytest.mark.parametrize("omega", [0.0, 10.0, W100, 2 * math.pi * 1000, 2 * math.pi * 5000])
def test_matched_modes_split_exactly(omega):
    """Undamped, equal modes: M x'' + 2 g_c Omega J x' + (K - Omega^2 S) x = 0.

    With x = (1, +-i) e^{i w t}: -M w^2 + k -+ 2 g_c Omega w = 0, k = K - Omega^2 S, so
    w = sqrt(k/M + (gamma Omega)^2) +- gamma Omega, gamma = g_c / M. For a point mass
    (S = M, g_c = M) this is exactly omega0 +- Omega.
    """
    base = build_model(P, OP)
    M = float(base.mass_kg[SENSE])
    K = float(base.stiffness_bending_n_m[SENSE] + base.stiffness_electrostatic_n_m[SENSE])
    w0 = math.sqrt(K / M)
    pm = _matched(base, M, M)
    f = pm.eigenfrequencies_hz(omega)
    # eigenvalues of a 4x4 real matrix: ~1e-15 relative; rel 1e-11 is rounding-safe
    assert f * 2 * math.pi == pytest.approx([w0 - omega, w0 + omega], rel=1e-11)
    # the device's own centrifugal and Coriolis coefficients
    S, gc = float(base.centrifugal_kg[SENSE]), float(base.coriolis_kg)
    dev = _matched(base, S, gc)
    gam = gc / M
    root = math.sqrt((K - omega**2 * S) / M + (gam * omega) ** 2)
    assert dev.eigenfrequencies_hz(omega) * 2 * math.pi == pytest.approx(
        [root - gam * omega, root + gam * omega], rel=1e-11
    )


def _exact_undamped_pair(model, omega):
    """Roots of (k1 - M1 w^2)(k2 - M2 w^2) = (2 g_c Omega w)^2 (closed form of the quartic)."""
    M1, M2 = model.mass_kg
    k1, k2 = np.diag(model.K(omega))
    g = 2 * model.coriolis_kg * omega
    a, b, c = M1 * M2, -(k1 * M2 + k2 * M1 + g * g), k1 * k2
    disc = math.sqrt(b * b - 4 * a * c)
    return np.sqrt(np.array([(-b - disc) / (2 * a), (-b + disc) / (2 * a)]))


def test_device_split_from_mismatch_to_coriolis():
    """Real device: split = sqrt(Delta(Omega)^2 + (2 gamma~ Omega)^2) exactly (undamped),
    gamma~ = g_c / sqrt(M_d M_s): the mismatch at Omega = 0, 2 gamma Omega at large Omega."""
    model = _undamped()
    M1, M2 = model.mass_kg
    gt = model.coriolis_kg / math.sqrt(M1 * M2)
    splits = []
    for omega in (0.0, 50.0, 500.0, W100, 2 * math.pi * 1000, 2 * math.pi * 3000):
        f = model.eigenfrequencies_hz(omega) * 2 * math.pi
        assert f == pytest.approx(_exact_undamped_pair(model, omega), rel=1e-10)  # Q = 1e12: ~1e-25 damping shift
        wn = model.natural_frequencies_rad_s(omega)
        split = f[1] - f[0]
        assert split == pytest.approx(math.hypot(wn[SENSE] - wn[DRIVE], 2 * gt * omega), rel=1e-7)
        splits.append((omega, split))
    mismatch = abs(np.diff(model.natural_frequencies_rad_s(0.0))[0])
    assert splits[0][1] == pytest.approx(mismatch, rel=1e-9)
    omega, split = splits[-2]  # 1000 Hz: 2 gamma Omega = 2 kHz >> 26 Hz mismatch
    # relative excess: (Delta / 2 gamma Omega)^2 / 2 = 8.6e-5 plus gamma~/gamma - 1 = 2.3e-4
    ratio = split / (2 * model.gamma * omega)
    print(f"split at 1000 Hz spin / (2 gamma Omega) = {ratio:.6f}; at 0: {splits[0][1] / (2 * math.pi):.3f} Hz")
    assert 1.0 < ratio < 1.0 + 1e-3


# ------------------------------------------------------------- time domain
def test_state_space_steady_state_matches_solve_ivp():
    """Drive at the sense resonance with spin; integrate from rest until the transient is gone."""
    op = OP.replace(q_drive=20.0, q_sense=20.0)
    model = build_model(P, op)
    omega = W100
    w = float(model.natural_frequencies_rad_s(0.0)[SENSE])
    F0 = model.drive_force_amplitude_n()
    X = model.frequency_response(w, omega)[0][:, 0] * F0  # complex (q, p) amplitudes (m)
    # state-space steady state: (i w I - A) z = B u
    A, B, C, _ = model.state_space(omega)
    z = np.linalg.solve(1j * w * np.eye(4) - A, B @ np.array([F0, 0.0]))
    assert C @ z == pytest.approx(X, rel=1e-10)

    # second-order ODE built from M, C, G, K (not from A), time in radians of the drive, x in |q|
    Mm, Cg, K = model.M, model.C + model.G(omega), model.K(omega)
    xs = abs(X[0])
    Minv = np.linalg.inv(Mm)
    # scalar coefficients (plain floats: numpy call overhead dominates a 2x2 right-hand side)
    (k00, k01), (k10, k11) = (Minv @ K / w**2).tolist()
    (c00, c01), (c10, c11) = (Minv @ Cg / w).tolist()
    f0, f1 = (Minv @ np.array([F0 / xs, 0.0]) / w**2).tolist()

    def rhs(tau, y):
        x0, x1, v0, v1 = y
        ct = math.cos(tau)
        return [
            v0,
            v1,
            f0 * ct - k00 * x0 - k01 * x1 - c00 * v0 - c01 * v1,
            f1 * ct - k10 * x0 - k11 * x1 - c10 * v0 - c11 * v1,
        ]

    # transient ~ exp(-tau / (2 Q)) = exp(-tau / 40): 170 cycles -> e^-26.7 = 2.5e-12
    n_cyc = 170
    sol = solve_ivp(
        rhs, (0.0, 2 * math.pi * n_cyc), np.zeros(4), method="DOP853", rtol=1e-11, atol=1e-13, dense_output=True
    )
    assert sol.success
    tau = np.linspace(2 * math.pi * (n_cyc - 2), 2 * math.pi * n_cyc, 400, endpoint=False)
    y = sol.sol(tau)[:2]
    basis = np.stack([np.cos(tau), -np.sin(tau)], axis=1)  # Re(X e^{i tau}) = Xr cos - Xi sin
    for k in range(2):
        coef, *_ = np.linalg.lstsq(basis, y[k], rcond=None)
        Z = (coef[0] + 1j * coef[1]) * xs
        print(
            f"{'drive' if k == 0 else 'sense'}: |X| ivp {abs(Z):.9e} vs phasor {abs(X[k]):.9e} "
            f"(rel {abs(Z) / abs(X[k]) - 1:.1e}), phase difference {np.angle(Z / X[k]):.1e} rad"
        )
        # integration error ~1e-11 per cycle accumulates to ~1e-9; 1e-6 is the tolerance
        assert abs(Z) == pytest.approx(abs(X[k]), rel=1e-6)
        assert abs(np.angle(Z / X[k])) < 1e-6
    # the phasor's sense/drive ratio is the Coriolis one: ~2 gamma Omega Q / w here
    assert abs(X[1] / X[0]) == pytest.approx(2 * model.gamma * omega * 20 / w, rel=1e-3)


@pytest.mark.parametrize("omega", [0.0, W100, 2 * math.pi * 1000])
def test_frequency_response_equals_state_space_transfer(omega):
    model = build_model(P, OP)
    A, B, C, D = model.state_space(omega)
    ws = model.natural_frequencies_rad_s(0.0)
    w = np.concatenate([np.linspace(0.9, 1.1, 7) * ws[SENSE], ws])
    H = model.frequency_response(w, omega)
    for k, wk in enumerate(w):
        Hs = C @ np.linalg.solve(1j * wk * np.eye(4) - A, B) + D
        # conditioning near resonance ~Q^2 = 4e4: rounding ~1e-11; assert 1e-9
        assert np.max(np.abs(H[k] - Hs)) < 1e-9 * np.max(np.abs(Hs))


# -------------------------------------------------- electrostatic softening
def _parallel_plate_com(p, v2):
    k, epsA, g = p.stiffness_at_com_n_m, p.permittivity_f_m * p.electrode_area_m2, p.gap_m
    return brentq(lambda u: k * u - epsA * v2 / (2 * (g - u) ** 2), 0, g / 3, xtol=1e-22, rtol=1e-15)


def test_drive_softening_by_the_ac_mean_square():
    """V = V_DC + V_AC cos wt has mean V^2 = V_DC^2 + V_AC^2/2: the drive softens by tens of Hz.

    Prediction from the scalar parallel plate: K_e = -V^2 eps A / (g - v_c)^3 with v_c the
    equilibrium of k v_c = eps A V^2 / (2 (g - v_c)^2) (lumped model, modes normalised to phi_c = 1).
    """
    ms = build_model(P, OP.replace(bias_convention="mean_square"))
    dc = build_model(P, OP.replace(bias_convention="dc_only"))
    assert OperatingPoint().bias_convention == "mean_square"  # the documented default
    epsA, g = P.permittivity_f_m * P.electrode_area_m2, P.gap_m
    f = {}
    for name, model, v2 in (("mean_square", ms, 10.0**2 + 3.0**2 / 2), ("dc_only", dc, 10.0**2)):
        vc = _parallel_plate_com(P, v2)
        ke = -v2 * epsA / (g - vc) ** 3
        assert model.stiffness_electrostatic_n_m[DRIVE] == pytest.approx(ke, rel=1e-9)
        assert model.statics[DRIVE].com_m == pytest.approx(vc, rel=1e-10)
        kb, M = model.stiffness_bending_n_m[DRIVE], model.mass_kg[DRIVE]
        f[name] = math.sqrt((kb + ke) / M) / (2 * math.pi)
        assert model.natural_frequencies_hz(0.0)[DRIVE] == pytest.approx(f[name], rel=1e-9)
        # forcing 2 V_DC V_AC eps A / (2 (g - v_c)^2) at the c.o.m.
        assert model.drive_force_amplitude_n() == pytest.approx(2 * 10.0 * 3.0 * epsA / (2 * (g - vc) ** 2), rel=1e-9)
    diff = dc.natural_frequencies_hz(0.0)[DRIVE] - ms.natural_frequencies_hz(0.0)[DRIVE]
    print(
        f"drive softening by V_AC^2/2: {diff:.3f} Hz "
        f"(parallel-plate prediction {f['dc_only'] - f['mean_square']:.3f} Hz)"
    )
    assert 10.0 < diff < 100.0
    assert diff == pytest.approx(f["dc_only"] - f["mean_square"], rel=1e-6)
    # the sense electrode carries no AC: its mode is the same in both conventions
    assert ms.natural_frequencies_hz(0.0)[SENSE] == dc.natural_frequencies_hz(0.0)[SENSE]
    # distributed model: the same softening within 2 % (its stiffness differs by ~0.1 % near 10 V)
    msd = build_model(P, OP.replace(model="distributed"))
    dcd = build_model(P, OP.replace(model="distributed", bias_convention="dc_only"))
    diffd = dcd.natural_frequencies_hz(0.0)[DRIVE] - msd.natural_frequencies_hz(0.0)[DRIVE]
    assert diffd == pytest.approx(diff, rel=2e-2)


def _biased_exact_frequency_hz(p, plane, v2, state, f_guess_hz):
    """Exact frequency equation with the linearised electrostatic tip spring (Euler-Bernoulli).

    phi = A (cosh - cos) + B (sinh - sin); tip: EI phi''' + w^2 M phi_c + V^2 (Jf t)_0 = 0,
    EI phi'' - e w^2 M phi_c - J w^2 phi' - V^2 (Jf t)_1 = 0, t = (phi(L), phi'(L)).
    """
    L, e, M = p.beam_length_m, p.eccentricity_m, p.body_mass_kg
    J = p.j33_kg_m2 if plane == "sense" else p.j22_kg_m2
    EI, m = p.bending_stiffness_n_m2, p.beam_mass_per_length_kg_m
    Jf = v2 * force_jacobian_per_v2(p, state.beam_end_m, state.theta_rad, state.model)

    def det(f_hz):
        w2 = (2 * math.pi * f_hz) ** 2
        b = (w2 * m / EI) ** 0.25
        a = b * L
        ch, sh, c, s = math.cosh(a), math.sinh(a), math.cos(a), math.sin(a)
        cols = []
        for u in (
            (ch - c, b * (sh + s), b * b * (ch + c), b**3 * (sh - s)),
            (sh - s, b * (ch - c), b * b * (sh + s), b**3 * (ch + c)),
        ):
            t = np.array([u[0], u[1]])
            phic = u[0] + e * u[1]
            ft = Jf @ t
            cols.append([EI * u[3] + w2 * M * phic + ft[0], EI * u[2] - e * w2 * M * phic - J * w2 * u[1] - ft[1]])
        cols = np.array(cols).T
        return cols[0, 0] * cols[1, 1] - cols[0, 1] * cols[1, 0]

    return brentq(det, f_guess_hz * 0.98, f_guess_hz * 1.02, xtol=1e-9)


@pytest.mark.parametrize("model_name", ["lumped", "distributed"])
def test_biased_galerkin_frequency_vs_exact_frequency_equation(model_name):
    """One-mode Galerkin (unbiased exact basis) vs the exact biased frequency equation.

    The basis is not the biased mode, so Galerkin is a Rayleigh upper bound with an error of
    second order in K_e / K (~4 %): measured 2e-6 relative; the band [0, 1e-5] is asserted.
    """
    op = OP.replace(model=model_name, beam_rotary_inertia=False)
    model = build_model(P, op)
    for i, plane, v2 in ((DRIVE, "drive", op.drive_bias_v2), (SENSE, "sense", op.v_dc_sense_v**2)):
        fg = model.natural_frequencies_hz(0.0)[i]
        fe = _biased_exact_frequency_hz(P, plane, v2, model.statics[i], fg)
        err = fg / fe - 1
        print(f"{model_name} {plane}: Galerkin {fg:.4f} Hz, exact biased {fe:.4f} Hz, rel {err:.2e}")
        assert -1e-12 < err < 1e-5


# ----------------------------------------------------------------- validation
BAD_OP = [
    ("q_drive", -200.0),
    ("q_sense", 0.0),
    ("q_drive", float("nan")),
    ("q_sense", float("inf")),
    ("v_dc_drive_v", -1.0),
    ("v_dc_sense_v", float("nan")),
    ("v_ac_v", -3.0),
    ("v_ac_v", "3"),
    ("omega_op_rad_s", float("nan")),
    ("omega_op_rad_s", float("inf")),
    ("q_drive", True),
    ("model", "fringing"),
    ("basis", "fourier"),
    ("bias_convention", "rms"),
]


@pytest.mark.parametrize("field,value", BAD_OP, ids=[f"{f}={v!r}" for f, v in BAD_OP])
def test_invalid_operating_point_names_the_field(field, value):
    with pytest.raises(ParameterError, match=field) as info:
        OperatingPoint(**{field: value})
    assert info.value.field == field


def test_bias_beyond_pull_in_is_an_error_naming_the_bias():
    with pytest.raises(ParameterError, match="v_dc_v"):
        build_model(P, OP.replace(v_dc_sense_v=28.0))  # lumped pull-in 27.93 V
    # drive: 27.9^2 + 3^2/2 = 782.9 V^2 exceeds 27.93^2 = 780.2 V^2 only in the mean-square convention
    build_model(P, OP.replace(v_dc_drive_v=27.9, bias_convention="dc_only"))
    with pytest.raises(ParameterError, match="v_dc_v"):
        build_model(P, OP.replace(v_dc_drive_v=27.9, bias_convention="mean_square"))
