"""Run-time mode matching and quadrature nulling (issue 18, items 2 and 3) against independent checks.

Noise-free throughout: the loops' closed-loop predictions (zero steady-state error, the quantised
residual, the geometric decay ``(1 - g)^j`` of an integral loop with the plant settled per window)
and the two integrators' agreement to 1e-9 of full scale.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from gyro_sim.emulator import EmulatorConfig, GyroEmulator
from gyro_sim.emulator.mode_matching import retuned
from gyro_sim.physics.dynamics import DRIVE, SENSE, build_model
from gyro_sim.physics.params import DeviceParams
from gyro_sim.physics.quadrature_electrodes import QuadratureElectrodes

SKEW = math.radians(0.01)
FS = math.radians(2000.0)


def _emu(**kw):
    return GyroEmulator(EmulatorConfig.make(n_axes=1, noise="off", device=DeviceParams(cross_section_skew_rad=SKEW),
                                            **kw), seed=0)


def test_electrode_pair_stiffness_is_the_force_gradient():
    """The pair's 2x2 stiffness equals minus the central-difference gradient of its two electrodes' exact
    parallel-plate forces ``1/2 eps A V^2 n / (g -+ n.x)^2`` (module docstring), to 1e-7."""
    el = QuadratureElectrodes.for_device(DeviceParams(), None, 10.0)
    for v in (1.3, -2.0):
        s = -math.copysign(1.0, v)
        n = np.array([1.0, s]) / math.sqrt(2)

        def force(x):
            c = 0.5 * el.permittivity_f_m * el.area_m2 * v**2
            return c * n / (el.gap_m - n @ x) ** 2 - c * n / (el.gap_m + n @ x) ** 2

        h = 1e-11
        jac = np.column_stack([(force(h * e) - force(-h * e)) / (2 * h) for e in np.eye(2)])
        np.testing.assert_allclose(el.stiffness_matrix_n_m(v), -jac, rtol=1e-7)
        k_q = el.stiffness_matrix_n_m(v)[0, 1]
        assert el.voltage_v(k_q) == pytest.approx(v, rel=1e-12)


@pytest.mark.parametrize("plane, v", [("sense", 10.17), ("drive", 10.06)])
def test_retuned_model_equals_a_full_build(plane, v):
    """A bias moved by :func:`retuned` gives the model ``build_model`` gives at that bias (rounding)."""
    from gyro_sim.physics.dynamics import OperatingPoint

    d = DeviceParams()
    op = OperatingPoint(v_ac_v=0.06)
    got = retuned(build_model(d, op), plane, v)
    ref = build_model(d, op.replace(**{f"v_dc_{plane}_v": v}))
    for name in ("stiffness_electrostatic_n_m", "static_offset_m", "damping_n_s_m"):
        np.testing.assert_allclose(getattr(got, name), getattr(ref, name), rtol=1e-12)
    assert got.drive_force_per_vac_n_v == pytest.approx(ref.drive_force_per_vac_n_v, rel=1e-12)


def _analytic_lock_windows(q0, q_lock, g):
    """Windows of ``e_{j+1} = (1 - g) e_j`` from ``q0`` to below ``q_lock``."""
    return math.ceil(math.log(abs(q0) / q_lock) / -math.log(1 - g))


def test_quadrature_nulling_residual_lock_time_and_both_paths():
    """Open-loop drive, 0.01 deg skew (19.7 rad/s of quadrature): nulled below 1 % of the open-loop value (to
    the quantum ``quadrature_tol_rad_s``), locking after the windows of the integral loop's geometric
    decay (+-2 for the filter's lag), and the carrier path equal to 1e-9 of full scale."""
    a, b = _emu(quadrature_nulling="on"), _emu(quadrature_nulling="on", fidelity="carrier")
    oa, ob = a.run(np.zeros((480, 1))), b.run(np.zeros((480, 1)))
    assert np.max(np.abs(oa.rate_i_rad_s - ob.rate_i_rad_s)) < 1e-9 * FS
    assert np.max(np.abs(oa.quadrature_rad_s - ob.quadrature_rad_s)) < 1e-9 * FS
    q_open = a.figures()["quadrature_rate_equivalent_rad_s"][0]
    resid = float(np.abs(oa.quadrature_rad_s[-40:, 0]).max())
    assert resid < 0.01 * abs(q_open) and resid <= a.config.quadrature_tol_rad_s * 1.5
    qn = a._loops.qn[0]
    assert qn.k_built == pytest.approx(-(a._real.base_models[0].stiffness_coupling_n_m), rel=1e-3)
    window = a._loops.n * a.config.dt_s
    j = _analytic_lock_windows(q_open, a.config.quadrature_lock_tol_rad_s, qn.gain)
    assert abs(a._loops.lock_time_s["quadrature_nulling"][0] / window - j) <= 2
    assert a._loops.status_values()["quadrature_locked"] == "True"


@pytest.mark.parametrize("drive_mode", ["open_loop", "closed_loop"])
def test_phase_error_bias_falls_with_the_nulled_quadrature(drive_mode):
    """1 mrad of demodulation phase error: its bias ``Omega_q sin(phi)`` (~20 mrad/s open loop) falls below
    1 % once nulled, by the factor the quadrature channel fell (within the 1e-3 rad/s quantum)."""
    def bias(**kw):
        ref, err = _emu(drive_mode=drive_mode, **kw), _emu(drive_mode=drive_mode, demod_phase_error_rad=1e-3, **kw)
        o0, o1 = ref.run(np.zeros((480, 1))), err.run(np.zeros((480, 1)))
        tail = slice(-64, None)
        return (float(o1.rate_i_rad_s[tail, 0].mean() - o0.rate_i_rad_s[tail, 0].mean()),
                float(o1.quadrature_rad_s[tail, 0].mean()))

    (b_off, q_off), (b_on, q_on) = bias(), bias(quadrature_nulling="on")
    assert abs(b_off) == pytest.approx(abs(q_off) * math.sin(1e-3), rel=0.01)
    assert abs(b_on) < 0.01 * abs(b_off)
    assert abs(b_on) <= abs(q_on) * math.sin(1e-3) * 1.01 + 1e-3 * math.sin(1e-3)


def test_auto_mode_matching_split_sensitivity_and_both_paths():
    """The default device (drive 8.5 Hz stiffer at V_AC = 0.06 V) with the PLL drive: the loop raises the
    drive bias until the split is below 0.1 Hz (to the 0.005 Hz quantum), the two paths agree to 1e-9 of
    full scale, and -- with the quadrature nulled too: the skew's cross-stiffness alone would split the
    coupled modes by ~6 Hz at the match, 2.7 % of the peak -- the in-phase response per rate reaches the
    matched-mode ``2 Omega gamma Q / omega`` (the paper's Fig. 3 peak) within 0.5 %."""
    kw = dict(mode_matching="auto", drive_mode="closed_loop", quadrature_nulling="on")
    a, b = _emu(**kw), _emu(**kw, fidelity="carrier")
    n = 1280
    oa, ob = a.run(np.zeros((n, 1))), b.run(np.zeros((n, 1)))
    assert np.max(np.abs(oa.rate_i_rad_s - ob.rate_i_rad_s)) < 1e-9 * FS
    assert np.max(np.abs(oa.quadrature_rad_s - ob.quadrature_rad_s)) < 1e-9 * FS
    split = float(a._loops.split_hz()[0])
    assert abs(split) < 0.1 and abs(split) < 2 * a.config.mode_match_tol_hz
    assert a._loops.mm[0].plane == "drive" and a._loops.lock_time_s["mode_matching"][0] is not None
    pair = 2 * a._loops.n
    base = a.run(np.zeros((2 * pair, 1))).rate_i_rad_s[:, 0].mean()
    a.run(np.full((pair, 1), 1.0))
    on = a.run(np.full((2 * pair, 1), 1.0)).rate_i_rad_s[:, 0].mean()
    m = a.models[0]
    w = m.natural_frequencies_rad_s()[DRIVE]
    q_s = m.op.q_sense
    gamma = m.coriolis_kg / m.mass_kg[SENSE]
    sens = (on - base) / a.scale_factor[0] / a.drive_target_m  # sense / drive amplitude per rad/s
    assert sens == pytest.approx(2 * gamma * q_s / w, rel=0.005)


def test_mode_matching_tracks_a_temperature_ramp():
    """Locked (both loops), then a 10 K ramp at 2.5 K/s: the tracked split stays below 0.1 Hz at every
    window (measured 0.035 Hz: the PLL's lag behind the ramping frequency, ~4e-4 rad, moves the detector's
    zero by ``phi f / 2 Q``; the Table-1 split itself drifts only ~2 mHz over 10 K at a held bias)."""
    kw = dict(mode_matching="auto", drive_mode="closed_loop", quadrature_nulling="on", temperature_tol_k=0.1)
    e = _emu(**kw)
    e.run(np.zeros((1280, 1)))
    T = 300.0 + np.linspace(0.0, 10.0, 1600)
    splits = []
    for k in range(0, 1600, 32):
        e.run(np.zeros((32, 1)), temperature_k=T[k:k + 32])
        splits.append(float(e._loops.split_hz()[0]))
    assert np.max(np.abs(splits)) < 0.1
    assert e._real.rebuilds > 90  # the ramp did move the operating point (every 0.1 K)


def test_each_axis_nulls_on_its_own_model():
    """Three axes nulling at once, the y axis at 0.3 rad/s (its command moves apart from x's and z's): the y
    axis's channels equal a one-axis emulator's at the same rate to rounding (each axis's period maps are
    its own model's; before, every axis ran on the first axis's maps, and y's quadrature settled at 0.0225
    rad/s instead of 8.4e-4, its rate off by 1.6e-3 rad/s)."""
    w = np.zeros((800, 3))
    w[:, 1] = 0.3
    kw = dict(noise="off", device=DeviceParams(cross_section_skew_rad=SKEW), quadrature_nulling="on")
    e3 = GyroEmulator(EmulatorConfig.make(**kw), seed=1)
    o3 = e3.run(w)
    o1 = GyroEmulator(EmulatorConfig.make(n_axes=1, **kw), seed=1).run(w[:, 1:2])
    assert e3._loops.qn[1].k_built != e3._loops.qn[0].k_built  # the commands differ
    assert e3._real.rebuilds > 5
    assert np.max(np.abs(o3.quadrature_rad_s[:, 1] - o1.quadrature_rad_s[:, 0])) < 1e-11
    assert np.max(np.abs(o3.rate_i_rad_s[:, 1] - o1.rate_i_rad_s[:, 0])) < 1e-11
