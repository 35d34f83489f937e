"""The emulator's exact discretisation against an independent ODE integration.

The reference is ``scipy.integrate.solve_ivp`` (DOP853, rtol 1e-12) of the
2-DOF equations written out here from the model's matrices, with the rate
held per output period and the Euler (dOmega/dt) impulse applied at each
period boundary. The emulator evaluates closed forms only, so agreement is
limited by the reference integrator (~1e-11 relative); rtol 1e-9 leaves
two orders of margin.
"""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from gyro_sim.emulator import EmulatorConfig, GyroEmulator

QUIET = dict(thermomechanical_noise=False, pickoff_noise_f_rthz=0.0)


def _emu(n_axes=1, **kw):
    kw.setdefault("fidelity", "carrier")  # this module checks the carrier-resolved reference path
    cfg = EmulatorConfig().replace(n_axes=n_axes, **QUIET, **kw)
    return GyroEmulator(cfg, seed=3, _calibrate=False)


def _rhs(model, omega, f0, w_drive, omega_dot=0.0):
    Minv = 1.0 / model.mass_kg
    K = model.K(omega, omega_dot)
    CG = model.C + model.G(omega)
    fc = omega**2 * model.centrifugal_kg * model.static_offset_m - omega_dot * model.euler_kg @ model.static_offset_m

    def f(t, y):
        x, v = y[:2], y[2:]
        force = np.array([f0 * np.cos(w_drive * t), 0.0]) + fc
        return np.concatenate([v, Minv * (force - K @ x - CG @ v)])

    return f


def test_integrator_matches_solve_ivp_with_varying_rate():
    emu = _emu()
    emu.keep_samples = True
    model = emu.models[0]
    f0, w = emu._f0[0], emu._w[0]
    dt = emu.dt_s
    rates = [0.0, 0.7, 3.0, -2.0, -2.0, 10.0]  # rad/s, held per period (~86 drive cycles each)
    y = np.zeros(4)
    prev = 0.0
    for k, om in enumerate(rates):
        emu.run([[om]])
        # reference: Euler impulse at the boundary, then integrate the held-rate period
        y[2:] += -(om - prev) * (model.euler_kg @ (y[:2] + model.static_offset_m)) / model.mass_kg
        prev = om
        t0 = k * dt
        t_samp = t0 + np.arange(emu.R * emu.D) * emu.h_s
        sol = solve_ivp(_rhs(model, om, f0, w), (t0, t0 + dt), y, method="DOP853", rtol=1e-12,
                        atol=[1e-22, 1e-22, 1e-17, 1e-17], dense_output=True)
        y = sol.y[:, -1]
        got = emu.state()[0]
        scale_x = np.abs(y[:2]).max()
        scale_v = np.abs(y[2:]).max()
        assert np.allclose(got[:2], y[:2], rtol=0, atol=1e-9 * scale_x), (k, got, y)
        assert np.allclose(got[2:], y[2:], rtol=0, atol=1e-9 * scale_v), (k, got, y)
        # the carrier-resolved sense signal at every internal sample of this period
        p_ref = sol.sol(t_samp)[1]
        p_emu = emu.last_samples["p_m"][0, 0].ravel()
        assert np.max(np.abs(p_emu - p_ref)) <= 1e-9 * np.abs(y[:2]).max()
    # many carrier cycles were integrated
    assert len(rates) * dt * w / (2 * np.pi) > 500


def test_euler_impulse_is_the_limit_of_a_fast_smooth_rate_step():
    """A rate step held per period = the eps -> 0 limit of a smooth ramp with continuous Omega-dot terms."""
    emu = _emu()
    model = emu.models[0]
    f0, w = emu._f0[0], emu._w[0]
    dt = emu.dt_s
    emu.run([[0.0]] * 3)
    y0 = emu.state()[0].copy()
    dW = 20.0
    emu.run([[dW]])
    got = emu.state()[0]
    t0 = 3 * dt

    def ramp(eps):
        def f(t, y):
            s = np.clip((t - t0) / eps, 0.0, 1.0)
            om = dW * (3 * s**2 - 2 * s**3)
            omd = dW * (6 * s - 6 * s**2) / eps if 0 < s < 1 else 0.0
            return _rhs(model, om, f0, w, omd)(t, y)

        s1 = solve_ivp(f, (t0, t0 + eps), y0, method="DOP853", rtol=1e-12, atol=1e-24, max_step=eps / 50)
        s2 = solve_ivp(_rhs(model, dW, f0, w), (t0 + eps, t0 + dt), s1.y[:, -1], method="DOP853", rtol=1e-12,
                       atol=[1e-22, 1e-22, 1e-17, 1e-17])
        return s2.y[:, -1]

    e = {eps: ramp(eps)[1] - got[1] for eps in (4e-7, 2e-7, 1e-7)}  # signed sense-position differences
    # first-order convergence to the impulse model as the ramp gets faster (error ~ eps)
    assert 1.7 < e[4e-7] / e[2e-7] < 2.3 and 1.7 < e[2e-7] / e[1e-7] < 2.3
    # Richardson-extrapolated limit eps -> 0 agrees with the impulse model to a small fraction of the kick
    limit_err = abs(2 * e[1e-7] - e[2e-7])
    kick_effect = abs(ramp(1e-7)[1] - _no_kick_reference(model, y0, dW, t0, dt, f0, w)[1])
    assert limit_err < 0.01 * kick_effect


def _no_kick_reference(model, y0, dW, t0, dt, f0, w):
    s = solve_ivp(_rhs(model, dW, f0, w), (t0, t0 + dt), y0, method="DOP853", rtol=1e-12,
                  atol=[1e-22, 1e-22, 1e-17, 1e-17])
    return s.y[:, -1]


def test_discretisation_cache_tolerance():
    """Within the tolerance the cached discretisation is reused and the rate difference enters as
    first-order Coriolis forcing; beyond it the discretisation is rebuilt."""
    tol = 1e-3
    a = _emu(omega_cache_tol_rad_s=tol)
    b = _emu(omega_cache_tol_rad_s=0.0)
    w = np.concatenate([np.full(80, 2.0), np.full(80, 2.0 + 0.9 * tol)])[:, None]
    oa, ob = a.run(w), b.run(w)
    assert a._cur[0]["omega"][0] == 2.0  # not rebuilt for a 0.9 tol change
    assert b._cur[0]["omega"][0] == 2.0 + 0.9 * tol
    assert np.max(np.abs(oa.rate_i_rad_s - ob.rate_i_rad_s)) < 1e-3 * tol  # second-order residual
    # a change beyond the tolerance rebuilds it
    a.run([[2.0 + 2 * tol]])
    assert a._cur[0]["omega"][0] == 2.0 + 2 * tol


def test_default_cache_tolerance_error_is_negligible():
    """Default 0.05 rad/s vs an exact rebuild every period, on a sine that changes every period."""
    t = np.arange(1200) / 400.0
    w = (5.0 * np.sin(2 * np.pi * 3 * t))[:, None] * np.array([1.0, -0.5, 0.3])
    ref = _emu(3, omega_cache_tol_rad_s=0.0).run(w)
    got = _emu(3).run(w)
    assert EmulatorConfig().omega_cache_tol_rad_s == 0.05
    assert np.max(np.abs(got.rate_i_rad_s - ref.rate_i_rad_s)) < 1e-6  # noise-free: second order, ~1e-7
    assert np.max(np.abs(got.quadrature_rad_s - ref.quadrature_rad_s)) < 1e-6


def test_batch_size_does_not_change_results():
    a, b = _emu(), _emu()
    w = np.sin(np.linspace(0, 6, 100))[:, None] * 5
    oa = a.run(w)
    outs = [b.run(w[k:k + 7]) for k in range(0, 100, 7)]
    rb = np.concatenate([o.rate_i_rad_s for o in outs])
    assert np.allclose(oa.rate_i_rad_s, rb, rtol=1e-12, atol=1e-12 * np.abs(oa.rate_i_rad_s).max())


@pytest.mark.parametrize("n_axes", [1, 3])
def test_positive_rate_gives_positive_output_and_zero_gives_zero(n_axes):
    emu = _emu(n_axes)
    w = np.zeros((300, n_axes))
    w[150:] = 1.0
    out = emu.run(w)
    settled0 = out.rate_i_rad_s[100:150].mean(axis=0)
    settled1 = out.rate_i_rad_s[-50:].mean(axis=0)
    assert np.all(np.abs(settled0) < 1e-6)  # no bias without configured errors (noise off)
    assert np.all(settled1 > 0)
    # scale factor accuracy stated in the README: 0.5 % (measured ~1e-5)
    assert np.allclose(settled1, 1.0, rtol=5e-3)


@pytest.mark.parametrize("q", [200.0, 20.0, 2.0])
def test_vectorised_gyroscopic_eigensolver_equals_lapack(q):
    """Newton on the quartic (with LAPACK fallback where it does not converge) equals numpy.linalg.eig."""
    from gyro_sim.emulator.discretization import discretize, discretize_many
    from gyro_sim.physics.dynamics import OperatingPoint, build_model

    m = build_model(None, OperatingPoint(q_drive=q, q_sense=q))
    W = np.array([0.0, 1e-3, 1.0, -5.0, 35.0, 628.0, 3000.0])
    r = discretize_many(m, W, 1e-6, 64, 16)
    for i, w in enumerate(W):
        ref = discretize(m, w, 1e-6, 64, 16)
        assert np.allclose(np.sort_complex(r["lam"][i]), np.sort_complex(ref.lam), rtol=1e-13)
        # the modal projector reconstructs the identity: 2 Re(Vp Wp) = I (velocities scaled by 1/omega so
        # that position and velocity entries are comparable)
        sc = np.diag([1.0, 1.0, 1 / 2.2e5, 1 / 2.2e5])
        P = sc @ (2 * (r["Vp"][i] @ r["Wp"][i]).real) @ np.linalg.inv(sc)
        assert np.allclose(P, np.eye(4), atol=1e-8)
        # same modal response to a unit force in each basis
        for f in (0, 1):
            s_r = 2 * (r["Vp"][i] @ r["b"][i][:, f]).real
            s_ref = 2 * (ref.Vp @ ref.b[:, f]).real
            assert np.allclose(s_r, s_ref, rtol=1e-7, atol=1e-7 * np.abs(s_ref).max())
