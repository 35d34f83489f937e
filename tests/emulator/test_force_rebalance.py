"""Force-to-rebalance sense (issue 18, item 4): exactness, scale factor, bandwidth, published covariance.

Independent checks: the carrier reference (every internal sample and controller step, modal closed
forms, no period maps) against the output-rate maps noise-free to 1e-9 of full scale; the scale factor
against the analytic ``2 gamma_c omega_d a_d`` from the measured drive amplitude; the bandwidth
measured by the analysis (``analyze_data``, cross-spectral on a chirp) against the configured one;
the published variance (discrete Lyapunov equation of the map) against the sample variance with its
block standard error.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from gyro_sim.analysis.loading import RunData
from gyro_sim.analysis.report import analyze_data
from gyro_sim.emulator import EmulatorConfig, GyroEmulator
from gyro_sim.emulator.force_rebalance import crossover_rad_s
from gyro_sim.emulator.ftr_integrator import block_solve
from gyro_sim.physics.params import DeviceParams
from gyro_sim.runs import profiles
from gyro_sim.validation import ParameterError

FTR = dict(sense_mode="force_rebalance")


def _pair(**kw):
    cfg = EmulatorConfig.make(n_axes=1, noise="off", **FTR, **kw)
    return (GyroEmulator(cfg, seed=1, _calibrate=False),
            GyroEmulator(cfg.replace(fidelity="carrier"), seed=1, _calibrate=False))


def _profile():
    """Rest, a step, a held level, a ramp (a new rate every period), a negative step."""
    return np.concatenate([np.zeros(20), np.full(25, 1.5), np.linspace(1.5, -3.0, 30), np.full(25, -0.7)])[:, None]


@pytest.mark.parametrize("errors", [{}, dict(device=DeviceParams(cross_section_skew_rad=2e-5),
                                             demod_phase_error_rad=1e-3, feedthrough_capacitance_f=1e-16,
                                             damping_model="physical")],
                         ids=["ideal", "real_device_errors"])
def test_output_rate_equals_carrier_reference_noise_free(errors):
    out_emu, car_emu = _pair(**errors)
    w = _profile()
    a, b = out_emu.run(w), car_emu.run(w)
    fs = out_emu.config.errors.measurement_range_rad_s
    assert np.abs(a.rate_i_rad_s - b.rate_i_rad_s).max() < 1e-9 * fs
    assert np.abs(a.quadrature_rad_s - b.quadrature_rad_s).max() < 1e-9 * fs
    assert np.abs(a.drive_amplitude_m - b.drive_amplitude_m).max() < 1e-9 * out_emu.drive_amplitude_m[0]
    if not errors:  # the loop follows the rate
        assert np.abs(a.rate_i_rad_s[-1] + 0.7) < 1e-2
    else:  # the quadrature force is rebalanced too: it reads in the Q channel
        assert abs(a.quadrature_rad_s[-1, 0]) > 1e-3


@pytest.mark.parametrize("q", [200.0, 10000.0])
def test_scale_factor_is_2_gamma_omega_a_independent_of_q(q):
    """Force per rad/s at steady state vs ``2 gamma_c omega_d a_d`` (PHYSICS-NOTES), from the drive's own
    amplitude and frequency. The integrator nulls the sense tone exactly, so the residual is the drive's
    start-up transient after ``12 tau_d`` (``e^-12 ~ 6e-6``): 1e-4 (the issue asks 0.5 %)."""
    emu = GyroEmulator(EmulatorConfig.make(n_axes=1, noise="off", quality_factor=q, **FTR), seed=2)
    tau_d = 2 * q / emu.w_drive_nominal[0]
    n0 = int(np.ceil(12 * tau_d / emu.dt_s)) + 40
    w = np.concatenate([np.zeros(n0), np.full(n0, 2.0)])[:, None]  # 12 tau_s at the rate too (below)
    out = emu.run(w)
    force = out.rate_i_rad_s[:, 0] / emu.scale_factor[0]  # the LPF output of the rebalance force (N)
    per_rate = (force[-1] - force[n0 - 1]) / 2.0
    expected = 2 * emu.models[0].coriolis_kg * 2 * np.pi * out.drive_frequency_hz[-1, 0] * out.drive_amplitude_m[-1, 0]
    assert per_rate == pytest.approx(expected, rel=1e-4)
    assert emu.figures()["ftr_scale_factor_n_per_rad_s"][0] == pytest.approx(expected, rel=1e-4)
    # the sense mode is held at rest: its displacement and velocity amplitude a tiny part of the open loop's.
    # The cancelled envelope pole a keeps a residual ~ |a| / omega_c e^{-Re(a) t} in the displacement (not in
    # the force): 12 tau_s after the step it is below 0.45 e^-12 ~ 3e-6 of the open-loop amplitude
    s = emu.state()[0]
    open_loop_amp = 2.0 / emu.scale_factor_model[0]  # sense amplitude (m) of the open-loop device at 2 rad/s
    assert np.hypot(s[1], s[3] / emu.w_drive_nominal[0]) < 1e-5 * open_loop_amp


def _rundata(t, y, ref):
    return RunData(path="<mem>", imu_topic="/imu", t_s=t, t0_ns=0, rate=y, fs_hz=1.0 / (t[1] - t[0]), axes=[0],
                   reference=ref, reference_topic="/gyro_sim/true_rate", reference_per_sample=True)


@pytest.mark.parametrize("q", [200.0, 10000.0])
def test_chirp_bandwidth_is_the_configured_one_independent_of_q(q):
    """``frequency_response[].bandwidth_hz`` of a chirp within 5 % of ``ftr_bandwidth_hz`` at both Q
    (open loop it falls from ~46 Hz to ~13 Hz). 20 Hz under the 50 Hz 4th-order LPF (-0.003 dB at 20 Hz).
    The chirp starts at 0.1 Hz: the analysis takes the DC gain from its lowest bins, where a first-order
    response has already fallen (a 4 s chirp from 1 Hz reads 22 Hz: DC gain 2 % low)."""
    fs = 400.0
    emu = GyroEmulator(EmulatorConfig.make(n_axes=1, noise="ieee_only", quality_factor=q, ftr_bandwidth_hz=20.0,
                                           angle_random_walk_rad_s_rthz=1e-4, **FTR), seed=3)
    n0 = int(np.ceil(12 * 2 * q / emu.w_drive_nominal[0] * fs)) + 40
    emu.run(np.zeros((n0, 1)))
    prof = profiles.chirp(fs, 16.0, 0.1, 150.0, 0.5, n_axes=1)
    out = emu.run(prof)
    res = analyze_data(_rundata(out.t_s - out.t_s[0], out.rate_rad_s, out.true_rate_rad_s))
    (fr,) = res["frequency_response"]
    assert fr["bandwidth_hz"] == pytest.approx(20.0, rel=0.05)
    assert float(emu.figures()["bandwidth_hz"][0]) == pytest.approx(20.0, rel=0.01)


@pytest.mark.parametrize("q", [200.0, 10000.0])
def test_published_variance_is_the_sample_variance(q):
    """Thermomechanical + pickoff noise through the loop: sample variance over the published variance
    within 4 block standard errors (50 blocks of ~1.3 s, far longer than the 8 ms loop time) and in
    0.9-1.1."""
    emu = GyroEmulator(EmulatorConfig.make(n_axes=1, quality_factor=q, **FTR), seed=4, _calibrate=False)
    emu.run(np.zeros((400, 1)))
    y = emu.run(np.zeros((25600, 1))).rate_rad_s[:, 0]
    var = float(emu.figures()["published_variance_rad2_s2"][0])
    sq = ((y - y.mean()) ** 2).reshape(50, -1).mean(axis=1)
    ratio, se = sq.mean() / var, sq.std(ddof=1) / np.sqrt(len(sq)) / var
    assert 0.9 < ratio < 1.1
    assert abs(ratio - 1) < 4 * se


def test_crossover_meets_the_bandwidth_of_the_delayed_loop():
    """``|L / (1 + L)|`` of ``L = omega_c e^{-s T_d} / s`` is 1/sqrt(2) at the requested bandwidth."""
    for fb, td in ((20.0, 3.9e-4), (150.0, 3.9e-4), (100.0, 1e-4)):
        wb = 2 * np.pi * fb
        L = crossover_rad_s(wb, td) * np.exp(-1j * wb * td) / (1j * wb)
        assert abs(L / (1 + L)) == pytest.approx(2**-0.5, rel=1e-12)


def test_block_solve_is_the_recursion():
    rng = np.random.default_rng(0)
    n, ns = 7, 5
    phi = 0.3 * rng.standard_normal((n, ns, ns))
    rhs = rng.standard_normal((n, ns))
    x0 = rng.standard_normal(ns)
    x, ref = x0, []
    for k in range(n):
        x = phi[k] @ x + rhs[k]
        ref.append(x)
    assert np.allclose(block_solve(phi, rhs, x0), ref, rtol=1e-13, atol=1e-13)
    assert np.allclose(block_solve(phi[0], rhs, x0)[0], phi[0] @ x0 + rhs[0])


def test_validation_names_the_field():
    with pytest.raises(ParameterError, match="sense_mode"):
        EmulatorConfig.make(sense_mode="closed")
    with pytest.raises(ParameterError, match="mode_matching"):  # the pilot reads a split FTR does not carry
        EmulatorConfig.make(sense_mode="force_rebalance", mode_matching="auto")
    with pytest.raises(ParameterError, match="ftr_bandwidth_hz"):
        EmulatorConfig.make(ftr_bandwidth_hz=0.0)
    with pytest.raises(ParameterError, match="ftr_bandwidth_hz"):
        GyroEmulator(EmulatorConfig.make(n_axes=1, noise="off", ftr_bandwidth_hz=500.0, **FTR), _calibrate=False)


def test_one_period_steps_equal_the_batch_noise_included():
    """The node's one-period calls and one batch: the same equations and draws (period-major). The two sum
    the maps' series in different orders (one-period Taylor sums vs the batch's GEMMs and band solve):
    rounding, carried by the lightly damped sense states, measured up to 1.1e-12 of the peak over these
    50 periods, hence 1e-11."""
    cfg = EmulatorConfig.make(n_axes=3, **FTR)
    a, b = GyroEmulator(cfg, seed=6, _calibrate=False), GyroEmulator(cfg, seed=6, _calibrate=False)
    w = np.concatenate([np.zeros((10, 3)), 0.3 * np.sin(np.arange(30) / 5.0)[:, None] * np.ones(3),
                        np.full((10, 3), 0.2)])
    ya = a.run(w).rate_i_rad_s
    yb = np.concatenate([b.run(w[k:k + 1]).rate_i_rad_s for k in range(len(w))])
    assert np.allclose(ya, yb, rtol=0, atol=1e-11 * np.abs(ya).max())


def test_carrier_reference_noise_has_the_published_variance():
    """The carrier reference draws its own force and pickoff noise per interval and sample: its sample
    variance over the published (map) variance within 4 block standard errors (3000 periods, 30 blocks:
    ~5 % each; 16 000 periods measured 1.00 +- 0.03 and 1.01 +- 0.02)."""
    emu = GyroEmulator(EmulatorConfig.make(n_axes=1, fidelity="carrier", **FTR), seed=11, _calibrate=False)
    emu.run(np.zeros((40, 1)))
    y = emu.run(np.zeros((3000, 1))).rate_rad_s[:, 0]
    var = float(emu.figures()["published_variance_rad2_s2"][0])
    sq = ((y - y.mean()) ** 2).reshape(30, -1).mean(axis=1)
    ratio, se = sq.mean() / var, sq.std(ddof=1) / np.sqrt(len(sq)) / var
    assert abs(ratio - 1) < 4 * se


SKEW = DeviceParams(cross_section_skew_rad=math.radians(0.01))


@pytest.mark.parametrize("drive_mode, n", [("closed_loop", 120), ("open_loop", 120)])
def test_every_effect_at_once_output_rate_equals_carrier(drive_mode, n):
    """FTR with the drive mode, skew, phase error, feedthrough, physical damping, a 6 K/s temperature ramp,
    1 g with a 2 m/s^2 step and a vibration tone at once: the output-rate maps (with the closed-loop
    drive, the FTR map at each period's NCO frequency) and the carrier reference (every sample and
    controller step, the PLL/AGC on its own state) agree to 1e-9 of full scale through > 20 rebuilds of
    the operating point, noise-free (measured ~1e-11)."""
    kw = dict(n_axes=1, device=SKEW, demod_phase_error_rad=1e-3, feedthrough_capacitance_f=1e-15,
              damping_model="physical", package_pressure_pa=100.0, vibration_m_s2=0.5, vibration_axis="y",
              thermal_time_constant_s=0.3, drive_mode=drive_mode, noise="off", **FTR)
    new = GyroEmulator(EmulatorConfig.make(**kw), seed=0, _calibrate=False)
    ref = GyroEmulator(EmulatorConfig.make(**kw, fidelity="carrier"), seed=0, _calibrate=False)
    t = np.arange(n) / 400.0
    w = np.where(t > 0.1, 1.0, 0.0)[:, None] + 2.0 * np.sin(2 * np.pi * 3 * t)[:, None]
    T = 300.0 + 6.0 * t
    acc = np.zeros((n, 3))
    acc[:, 2] = 9.81
    acc[n // 2:, 1] = 2.0
    a, b = new.run(w, temperature_k=T, acceleration_m_s2=acc), ref.run(w, temperature_k=T, acceleration_m_s2=acc)
    assert new._real.rebuilds == ref._real.rebuilds > 20
    fs = new.config.errors.measurement_range_rad_s
    assert np.max(np.abs(a.rate_i_rad_s - b.rate_i_rad_s)) < 1e-9 * fs
    assert np.max(np.abs(a.quadrature_rad_s - b.quadrature_rad_s)) < 1e-9 * fs
    assert np.max(np.abs(a.drive_amplitude_m - b.drive_amplitude_m)) < 1e-9 * new.drive_amplitude_m[0]
    assert np.max(np.abs(a.drive_frequency_hz - b.drive_frequency_hz)) < 1e-9 * new.w_drive_nominal[0]
    if drive_mode == "closed_loop":  # the PLL moved the NCO
        assert np.ptp(a.drive_frequency_hz) > 1.0


def test_quadrature_nulling_with_ftr():
    """Nulling reads the FTR quadrature channel (the rebalance force's quadrature part,
    ``-(k_vw + k_q) / (2 gamma_c w)`` as open loop): it falls below 1 % of its unnulled value
    (-19.7 rad/s for a 0.01 deg skew) and the bias from a 1 mrad phase error by the same factor; the
    carrier reference runs the same windows and rebuilds (1e-9 of full scale)."""
    kw = dict(n_axes=1, noise="off", device=SKEW, demod_phase_error_rad=1e-3, **FTR)
    off = GyroEmulator(EmulatorConfig.make(**kw), seed=0, _calibrate=False).run(np.zeros((200, 1)))
    on = GyroEmulator(EmulatorConfig.make(quadrature_nulling="on", **kw), seed=0, _calibrate=False)
    car = GyroEmulator(EmulatorConfig.make(quadrature_nulling="on", fidelity="carrier", **kw), seed=0,
                       _calibrate=False)
    a, b = on.run(np.zeros((260, 1))), car.run(np.zeros((260, 1)))
    assert on._loops.rebuilds == car._loops.rebuilds > 3
    fs = on.config.errors.measurement_range_rad_s
    assert np.max(np.abs(a.rate_i_rad_s - b.rate_i_rad_s)) < 1e-9 * fs
    q0, b0 = off.quadrature_rad_s[-1, 0], off.rate_i_rad_s[-1, 0]
    assert abs(q0) > 19.0 and abs(b0) > 1e-2  # the unnulled quadrature and its phase-error bias
    assert abs(a.quadrature_rad_s[-1, 0]) < 0.01 * abs(q0)
    assert abs(a.rate_i_rad_s[-1, 0]) < 0.01 * abs(b0)


def test_closed_loop_series_rebuilt_after_a_g_step(monkeypatch):
    """PLL drive, a 1 g step (one rebuild): exact FTR maps per period, then the new operating point's
    bivariate series (``SERIES_AFTER`` periods later; 5 here to keep the test short) -- the output still
    equals the carrier reference to 1e-9 of full scale (measured 6e-13 over 200 periods)."""
    from gyro_sim.emulator.ftr_closed_loop import FtrClosedLoopIntegrator

    monkeypatch.setattr(FtrClosedLoopIntegrator, "SERIES_AFTER", 5)
    kw = dict(n_axes=1, noise="off", drive_mode="closed_loop", demod_phase_error_rad=1e-3,
              feedthrough_capacitance_f=1e-15, **FTR)
    a = GyroEmulator(EmulatorConfig.make(**kw), seed=0, _calibrate=False)
    b = GyroEmulator(EmulatorConfig.make(**kw, fidelity="carrier"), seed=0, _calibrate=False)
    acc = np.zeros((40, 3))
    acc[5:, 1] = 9.81
    w = np.full((40, 1), 0.7)
    x, y = a.run(w, acceleration_m_s2=acc), b.run(w, acceleration_m_s2=acc)
    assert a._real.rebuilds == 1 and a._out_int.series[0] is not None
    assert np.max(np.abs(x.rate_i_rad_s - y.rate_i_rad_s)) < 1e-9 * a.config.errors.measurement_range_rad_s
