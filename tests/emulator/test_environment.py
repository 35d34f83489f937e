"""Temperature and linear acceleration at run time (issue 17, part B), against independent references.

* the thermal lag against the exponential step response;
* the operating-point table against exact models at random temperatures, the g-shifted electrostatic
  stiffness against the parallel plate's ``-eps A V^2 / (g - x)^3``;
* every period's frequencies within 1e-6 of the exact model at its own device temperature;
* a slow ramp's emulated bias against the steady state at each period's temperature (the drift
  comes out of the physics and the rebuilds leave no transient);
* the open-loop drive detunes as the exact receptance says, the PLL tracks the resonance;
* the emulated bias g-sensitivity against the figure (a central difference of the steady state);
* the output-rate and carrier integrators, every error on at once, to 1e-9 of full scale;
* one-period calls (the node) against one batch, and the held environment's one-period path against the
  general one, bit for bit.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from gyro_sim.emulator import EmulatorConfig, GyroEmulator
from gyro_sim.emulator.environment import ThermalLag
from gyro_sim.emulator.error_sources import steady_channels
from gyro_sim.emulator.operating_point import OperatingPointTable, accelerated_model
from gyro_sim.physics.dynamics import DRIVE, SENSE
from gyro_sim.physics.params import BOLTZMANN_J_K, DeviceParams

QUIET = dict(thermomechanical_noise=False, pickoff_noise_f_rthz=0.0)
FS = math.radians(2000.0)
SKEW = DeviceParams(cross_section_skew_rad=math.radians(0.01))


def _emu(n_axes=1, seed=0, **kw):
    return GyroEmulator(EmulatorConfig.make(n_axes=n_axes, **kw), seed=seed)


def test_thermal_lag_is_the_exact_first_order_step_response():
    lag = ThermalLag(300.0, 2.0, 0.0025)
    starts = lag.advance(np.full(4000, 340.0))
    k = np.arange(4000)
    assert np.allclose(starts, 340.0 - 40.0 * np.exp(-k * 0.0025 / 2.0), rtol=0, atol=1e-10)
    assert lag.device_k == pytest.approx(340.0 - 40.0 * math.exp(-4000 * 0.0025 / 2.0), abs=1e-10)
    instant = ThermalLag(300.0, 0.0, 0.0025)
    assert np.array_equal(instant.advance([301.0, 302.5]), [301.0, 302.5])


@pytest.mark.parametrize("damping", ["constant_q", "physical"])
def test_operating_point_table_equals_exact_models(damping):
    """Chebyshev windows of exact models (16 nodes on 200 K) against exact models at random temperatures
    of -40..85 degC: natural frequencies, static point, cross-stiffness, damping, drive force per volt."""
    kw = dict(damping_model=damping, package_pressure_pa=100.0) if damping == "physical" else {}
    emu = _emu(device=SKEW, **QUIET, **kw)
    real = emu._real
    tab = OperatingPointTable(lambda T: real.exact_model(0, T), 300.0)
    for T in np.random.default_rng(1).uniform(233.15, 358.15, 4):
        got, want = tab.model(float(T)), real.exact_model(0, float(T))
        for f in (lambda m: m.natural_frequencies_hz(), lambda m: m.static_offset_m, lambda m: m.damping_n_s_m,
                  lambda m: m.stiffness_coupling_n_m, lambda m: m.drive_force_per_vac_n_v):
            assert np.allclose(f(got), f(want), rtol=1e-10, atol=0), T


def test_g_shift_of_the_electrostatic_stiffness_is_the_parallel_plate_one():
    """Lumped model: the force ``eps A V^2 / (2 (g - x)^2)`` at the centre of mass, so the shifted point's
    stiffness is ``-eps A V^2 / (g - x)^3`` with ``x = x_s + dx``, ``dx = K^-1 (-b A)``."""
    m = _emu(**QUIET).models[0]
    p, a = m.params, np.array([0.0, 9.81])
    g_m = accelerated_model(m, a)
    k = m.stiffness_bending_n_m + m.stiffness_electrostatic_n_m
    dx = -m.inertial_coupling_kg[SENSE] * 9.81 / k[SENSE]
    assert g_m.static_offset_m[SENSE] - m.static_offset_m[SENSE] == pytest.approx(dx, rel=1e-12)
    x = m.static_offset_m[SENSE] + dx
    want = -p.permittivity_f_m * p.electrode_area_m2 * m.op.v_dc_sense_v**2 / (p.gap_m - x) ** 3
    assert g_m.stiffness_electrostatic_n_m[SENSE] == pytest.approx(want, rel=1e-12)
    assert g_m.stiffness_electrostatic_n_m[DRIVE] == m.stiffness_electrostatic_n_m[DRIVE]


def test_every_period_at_its_own_temperature():
    """A 300 -> 310 K ramp in 2 s: after every 10 periods the model's frequencies are within 1e-6 of the
    exact model at the device temperature of the last period (the tolerance 0.025 K: <= 7.5e-7)."""
    emu = _emu(**QUIET, thermal_time_constant_s=0.05)
    T = np.linspace(300.0, 310.0, 800)
    for k in range(0, 800, 10):
        out = emu.run(np.zeros((10, 1)), temperature_k=T[k:k + 10])
        exact = emu._real.exact_model(0, float(out.device_temperature_k[-1]))
        err = np.abs(emu.models[0].natural_frequencies_hz() / exact.natural_frequencies_hz() - 1)
        assert err.max() < 1e-6, (k, err)
    assert 300 < emu._real.rebuilds < 420  # ~ 9.9 K / 0.025 K


def test_slow_ramp_bias_follows_the_steady_state_without_transients():
    """Skew and feedthrough, 300 -> 310 K over 3 s: the emulated bias drifts by ~4 rad/s and follows the
    steady state at each period's own temperature, delayed by the readout chain (the 4th-order 50 Hz
    Butterworth alone delays a slow signal by 8.3 ms): with the delay fitted (5-20 ms), within 0.1 %
    of the drift, and smooth (the rebuilds every 0.025 K leave no transient)."""
    emu = _emu(device=SKEW, feedthrough_capacitance_f=1e-15, **QUIET)
    emu.run(np.zeros((200, 1)))  # settle at 300 K
    T = np.linspace(300.0, 310.0, 1200)
    out = emu.run(np.zeros((1200, 1)), temperature_k=T)
    real = emu._real
    ks = np.arange(100, 1200, 25)
    want = np.array([steady_channels(emu, 0, real.exact_model(0, float(T[k])))[0] for k in ks])
    got = out.rate_i_rad_s[ks, 0]
    slope = np.gradient(want, ks * emu.dt_s)  # rad/s per s
    lag = float(np.sum((want - got) * slope) / np.sum(slope**2))  # got(t) = want(t - lag)
    drift = abs(want[-1] - want[0])
    assert drift > 1.0 and 0.005 < lag < 0.02
    assert np.max(np.abs(got - (want - lag * slope))) < 1e-3 * drift
    assert np.max(np.abs(np.diff(out.rate_i_rad_s[100:, 0], 2))) < 1e-4 * drift  # smooth: no jumps


@pytest.mark.parametrize("drive_mode", ["open_loop", "closed_loop"])
def test_open_loop_detunes_and_the_pll_tracks(drive_mode):
    """+20 K (the resonance moves ~20 Hz): open loop, the amplitude at the fixed drive frequency is the
    exact ``|H_dd| F_0`` of the 320 K device (within 1e-4); closed loop, the PLL follows the resonance
    (within 0.01 Hz) and the AGC holds the amplitude (within 0.1 %)."""
    emu = _emu(drive_mode=drive_mode, **QUIET)
    emu.run(np.zeros((200, 1)))
    out = emu.run(np.zeros((400, 1)), temperature_k=320.0)
    m320 = emu._real.exact_model(0, 320.0)
    if drive_mode == "open_loop":
        h = abs(m320.frequency_response(emu.w_drive_nominal[0])[0, DRIVE, DRIVE])
        assert out.drive_amplitude_m[-1, 0] == pytest.approx(h * m320.drive_force_per_vac_n_v * emu.v_ac_v, rel=1e-4)
        assert out.drive_amplitude_m[-1, 0] < 0.98 * emu.drive_amplitude_m[0]  # detuned
        assert out.drive_frequency_hz[-1, 0] == emu.w_drive_nominal[0] / (2 * np.pi)
    else:
        assert out.drive_frequency_hz[-1, 0] == pytest.approx(m320.natural_frequencies_hz()[DRIVE], abs=0.01)
        assert out.drive_amplitude_m[-1, 0] == pytest.approx(emu.drive_target_m, rel=1e-3)


def test_noise_at_the_device_temperature():
    """After a rebuild at T the force-noise sigmas are ``sqrt(4 k_B T c(T) f_mid)`` of the T model."""
    emu = _emu()
    emu.run(np.zeros((4, 1)), temperature_k=350.0)
    m = emu._real.exact_model(0, 350.0)
    want = np.sqrt(4 * BOLTZMANN_J_K * 350.0 * m.damping_n_s_m * emu.f_mid_hz)
    assert np.allclose(emu._out_int.force_sigma[0], want, rtol=1e-10)


def test_bias_g_sensitivity_from_an_emulated_quasi_static_g():
    """1 g along the sense plane (y of the x device) and along the drive plane (z): the emulated bias
    shift over 9.81 m/s^2 equals the figure's slope within 2 % (the response is linear to ~1e-4 at 1 g)."""
    emu = _emu(device=SKEW, feedthrough_capacitance_f=1e-15, **QUIET)
    sens = emu.figures()["bias_g_sensitivity_rad_s_per_m_s2"][0]
    base = emu.run(np.zeros((320, 1)), acceleration_m_s2=[0.0, 0.0, 0.0]).rate_i_rad_s[-80:, 0].mean()
    for j in (1, 2):
        a = np.zeros(3)
        a[j] = 9.81
        got = emu.run(np.zeros((320, 1)), acceleration_m_s2=a).rate_i_rad_s[-80:, 0].mean()
        assert (got - base) / 9.81 == pytest.approx(sens[j], rel=0.02), j
        emu.run(np.zeros((320, 1)), acceleration_m_s2=[0.0, 0.0, 0.0])
    assert abs(sens[1]) > 1e-3 and sens[0] == 0.0  # rad/s per m/s^2; the axial component bends nothing


def _all_effects(n_axes, drive_mode):
    return dict(n_axes=n_axes, device=SKEW, demod_phase_error_rad=1e-3, feedthrough_capacitance_f=1e-15,
                damping_model="physical", package_pressure_pa=100.0, vibration_m_s2=0.5, vibration_axis="y",
                thermal_time_constant_s=0.3, drive_mode=drive_mode, **QUIET)


def _env_profile(n, n_axes):
    t = np.arange(n) / 400.0
    w = np.stack([np.where(t > 0.3, 1.0, 0.0), 2.0 * np.sin(2 * np.pi * 3 * t), 0.5 + 0 * t], 1)[:, :n_axes]
    T = 300.0 + 3.0 * t  # 3 K/s: a rebuild every few periods
    acc = np.zeros((n, 3))
    acc[:, 2] = 9.81
    acc[n // 2:, 1] = 2.0  # a g step
    return w, T, acc


@pytest.mark.parametrize("n_axes, drive_mode, n", [(3, "open_loop", 500), (1, "closed_loop", 300)])
def test_every_error_at_once_output_rate_equals_carrier(n_axes, drive_mode, n):
    """Skew, phase error, feedthrough, physical damping, a temperature ramp, quasi-static g with a step
    and a vibration tone at once: the two integrators agree to 1e-9 of full scale, noise-free."""
    kw = _all_effects(n_axes, drive_mode)
    new = _emu(**kw)
    ref = _emu(**kw, fidelity="carrier", omega_cache_tol_rad_s=0.0)
    w, T, acc = _env_profile(n, n_axes)
    a, b = new.run(w, temperature_k=T, acceleration_m_s2=acc), ref.run(w, temperature_k=T, acceleration_m_s2=acc)
    assert new._real.rebuilds == ref._real.rebuilds > 20
    assert np.max(np.abs(a.rate_i_rad_s - b.rate_i_rad_s)) < 1e-9 * FS
    assert np.max(np.abs(a.quadrature_rad_s - b.quadrature_rad_s)) < 1e-9 * FS
    assert np.max(np.abs(a.drive_amplitude_m - b.drive_amplitude_m)) < 1e-9 * new.drive_target_m


def test_held_rate_through_rebuilds_in_one_band_solve_equals_carrier():
    """A held rate through a ramp and a g step (the epochs path: one band solve per batch across the
    rebuilds) against the carrier path: 1e-9 of full scale, every error on."""
    kw = _all_effects(3, "open_loop")
    new = _emu(**kw)
    ref = _emu(**kw, fidelity="carrier", omega_cache_tol_rad_s=0.0)
    _, T, acc = _env_profile(500, 3)
    w = np.tile([0.4, -1.0, 2.0], (500, 1))
    a, b = new.run(w, temperature_k=T, acceleration_m_s2=acc), ref.run(w, temperature_k=T, acceleration_m_s2=acc)
    assert new._real.rebuilds == ref._real.rebuilds > 20
    assert np.max(np.abs(a.rate_i_rad_s - b.rate_i_rad_s)) < 1e-9 * FS
    assert np.max(np.abs(a.quadrature_rad_s - b.quadrature_rad_s)) < 1e-9 * FS
    c = new.run(w[:200], temperature_k=T[-1] + 0.5 * np.arange(200) / 400, acceleration_m_s2=acc[-1])  # on, held
    d = ref.run(w[:200], temperature_k=T[-1] + 0.5 * np.arange(200) / 400, acceleration_m_s2=acc[-1])
    assert np.max(np.abs(c.rate_i_rad_s - d.rate_i_rad_s)) < 1e-9 * FS


def test_one_period_calls_through_the_environment_equal_one_batch():
    """The node's calls (one period, its temperature and acceleration each) against one batch call:
    equal to rounding, noise-free (every error on) and with noise at held rates (the same draws)."""
    kw = _all_effects(3, "open_loop")
    w, T, acc = _env_profile(160, 3)
    whole = _emu(**kw).run(w, temperature_k=T, acceleration_m_s2=acc).rate_rad_s
    emu = _emu(**kw)
    got = np.concatenate([emu.run(w[k:k + 1], temperature_k=T[k:k + 1], acceleration_m_s2=acc[k:k + 1]).rate_rad_s
                          for k in range(160)])
    assert np.max(np.abs(got - whole)) < 1e-9 * FS
    noisy = {k: v for k, v in kw.items() if k not in QUIET}
    wh = np.full((120, 3), 0.5)
    whole = _emu(seed=4, **noisy).run(wh, temperature_k=T[:120], acceleration_m_s2=acc[:120]).rate_rad_s
    emu = _emu(seed=4, **noisy)
    got = np.concatenate([emu.run(wh[k:k + 1], temperature_k=T[k:k + 1], acceleration_m_s2=acc[k:k + 1]).rate_rad_s
                          for k in range(120)])
    assert np.std(whole) > 0.1 and np.max(np.abs(got - whole)) < 1e-9 * FS


def test_held_environment_one_period_path_is_the_general_one(monkeypatch):
    """The node's tick at a held environment (:meth:`RealDevice._run_one`: the thermal lag and the rebuild test on
    scalars) against the general path (the fast path refused): bit for bit, with noise, a vibration tone and the
    quadrature nulling on, while the device relaxes towards a new ambient through its rebuilds (the fast path
    hands the rebuild periods to the general one); the scalar lag equals the recursion bit for bit."""
    from gyro_sim.emulator.real_device import RealDevice

    lag, ref = ThermalLag(300.0, 0.5, 0.0025), ThermalLag(300.0, 0.5, 0.0025)
    ref.advance(np.array([330.0]))
    lag.advance(np.array([330.0]))
    assert all(lag.advance_one()[0] == ref.advance(np.array([330.0]))[0] for _ in range(300))
    assert lag.device_k == ref.device_k

    def make():
        e = _emu(n_axes=3, seed=6, device=SKEW, quadrature_nulling="on", thermal_time_constant_s=0.5,
                 vibration_m_s2=0.5, vibration_frequency_hz=30.0)
        e.run(np.full((40, 3), 0.2), temperature_k=300.4, acceleration_m_s2=[0.0, 0.0, 9.8])
        return e
    w = np.full((160, 1, 3), 0.2) + 0.01 * np.sin(np.arange(160))[:, None, None]
    fast = [0, 0]
    real = RealDevice._run_one

    def counted(self, om):
        got = real(self, om)
        fast[got is None] += 1
        return got
    monkeypatch.setattr(RealDevice, "_run_one", counted)
    a = make()
    oa = [a.run(x) for x in w]
    assert fast[0] > 100 and fast[1] >= 5, fast  # both paths taken: held periods and rebuilds
    monkeypatch.setattr(RealDevice, "_run_one", lambda self, om: None)
    b = make()
    ob = [b.run(x) for x in w]
    for f in ("rate_rad_s", "quadrature_rad_s", "device_temperature_k"):
        ga, gb = (np.concatenate([getattr(o, f) for o in y]) for y in (oa, ob))
        assert np.array_equal(ga, gb), f
    assert np.std(np.concatenate([o.rate_rad_s for o in oa])) > 0.05  # the noise is there


def test_environment_inputs_are_checked():
    emu = _emu(**QUIET)
    with pytest.raises(ValueError, match="temperature_k"):
        emu.run(np.zeros((3, 1)), temperature_k=[300.0, float("nan"), 300.0])
    with pytest.raises(ValueError, match="acceleration_m_s2"):
        emu.run(np.zeros((3, 1)), acceleration_m_s2=np.zeros((2, 3)))
    with pytest.raises(ValueError, match="temperature_k"):
        emu.run(np.zeros((3, 1)), temperature_k=-5.0)


def _rebuilt_maps(case):
    """Axis 0's maps at an operating point the run moved to: the nulled skew (the loop's correction
    ``-k_vw``), 1 g on the drive plane, 310 K (a temperature window's)."""
    from gyro_sim.emulator.real_device import LazyAxisMaps
    from gyro_sim.physics.quadrature_electrodes import with_cross_correction

    if case == "nulled":
        emu = _emu(device=SKEW, quadrature_nulling="on")
        real, integ = emu._real, emu._out_int
        m0 = real.base_models[0]
        m = with_cross_correction(m0, -m0.stiffness_coupling_n_m, emu._loops.softening[0])
        fn = real._map_fn(0, m, emu._force_sigma[0], emu._pick_sigma[0])
        mp = LazyAxisMaps(fn, integ.maps[0].series.rho_rad_s, integ.maps[0].n_det, integ._r_noise,
                          integ.maps[0].n_rows)
        return mp, float(integ.maps[0].series.rho_rad_s)
    emu = _emu()
    rho = float(emu._out_int.maps[0].series.rho_rad_s)
    emu.run(np.zeros((2, 1)), **({"acceleration_m_s2": [0.0, 0.0, 9.81]} if case == "one_g" else
                                 {"temperature_k": 310.0}))
    return emu._out_int.maps[0], rho


@pytest.mark.parametrize("case", ["nulled", "one_g", "temperature"])
def test_rebuilt_point_noise_covariance_is_the_map_covariance(case):
    """A rebuilt operating point's noise factor (one basis from its exact maps at three rates:
    :class:`~gyro_sim.emulator.real_device.LazyAxisMaps`, a temperature window's for
    :class:`~gyro_sim.emulator.thermal_maps.ThermalAxisMaps`) reproduces its map's covariance ``G G^T`` to
    1e-9 of ``sigma_i sigma_j`` at rates on and off the grid and beyond the series, served from the exact
    maps (before the point's first rate change) and from the series (after): the same factor to 1e-12 of
    its largest entry within the series, so a period's draws give the same noise either way."""
    from gyro_sim.emulator.axis_maps import real_form

    mp, rho = _rebuilt_maps(case)
    assert type(mp).__name__ == ("ThermalAxisMaps" if case == "temperature" else "LazyAxisMaps")
    top = 0.5 * rho
    rates = (0.0, 0.37, -7.0, 35.0, -0.987 * top, 1.5 * top)
    held = {om: mp.noise_factor(om) for om in rates}  # the exact maps' factors (no series yet)
    assert mp.serves_exact
    mp.use_series = True  # the integrator's switch at a rate change
    for om in rates:
        G = real_form(mp.exact(om)[:, mp.n_det:])
        S = G @ G.T
        d = np.sqrt(np.diag(S))
        for L in (held[om], mp.noise_factor(om)):
            assert L.shape[1] == mp.noise_rank
            assert np.max(np.abs(L @ L.T - S) / np.outer(d, d)) < 1e-9, (case, om)
        if abs(om) <= top:
            assert np.max(np.abs(mp.noise_factor(om) - held[om])) < 1e-12 * np.abs(held[om]).max(), (case, om)
