"""Mode matching and quadrature nulling together (issue 18): the quadrature electrodes' common-mode bias and the
tuning detector's split estimate, each against an independent check.

Noise-free throughout: the pair stiffness from the single-pair formula (itself tested against the force
gradient in test_control_loops), the square pilot's window factors against a direct integration of the sense's
baseband response, the split estimate against the model's true split through that window model.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from gyro_sim.emulator import EmulatorConfig, GyroEmulator
from gyro_sim.emulator.mode_matching import window_gains
from gyro_sim.physics.params import DeviceParams
from gyro_sim.physics.quadrature_electrodes import QuadratureElectrodes
from gyro_sim.validation import ParameterError

SKEW = DeviceParams(cross_section_skew_rad=math.radians(0.01))


def _both(q, **kw):
    cfg = EmulatorConfig.make(n_axes=1, noise="off", device=SKEW, drive_mode="closed_loop", mode_matching="auto",
                              quadrature_nulling="on", quality_factor=q, allow_nonlinear=True, **kw)
    return GyroEmulator(cfg, seed=0, _calibrate=False)


def test_common_mode_pairs_sum_to_a_constant_softening():
    """Both pairs at ``V_+- = sqrt(V_c^2 -+ k_q g^3 / (2 eps A))``: their single-pair stiffness matrices sum to the
    cross-stiffness ``k_q`` and the softening ``2 eps A V_c^2 / g^3`` whatever ``k_q`` (1e-12); at
    ``V_c = V_max / sqrt(2)`` the range is the single pair's ``eps A V_max^2 / g^3``; beyond it, refused by name."""
    one = QuadratureElectrodes.for_device(DeviceParams(), None, 10.0)
    el = QuadratureElectrodes.for_device(DeviceParams(), None, 10.0, 10.0 / math.sqrt(2))
    k_c = 2 * el.stiffness_per_v2_n_m_v2 * el.common_bias_v**2
    assert el.softening_n_m == k_c and el.max_correction_n_m == pytest.approx(one.max_correction_n_m, rel=1e-12)
    for k_q in np.linspace(-0.999, 0.999, 9) * el.max_correction_n_m:
        vp, vm = el.pair_voltages_v(k_q)
        # V > 0 selects the pair s = -1, V < 0 the pair s = +1 (stiffness_matrix_n_m's sign convention)
        total = one.stiffness_matrix_n_m(-vp) + one.stiffness_matrix_n_m(vm)
        np.testing.assert_allclose(total, [[-k_c, k_q], [k_q, -k_c]], rtol=0, atol=1e-12 * k_c)
        assert max(vp, vm) <= el.voltage_limit_v
    with pytest.raises(ParameterError, match="quadrature_correction_n_m"):
        el.pair_voltages_v(1.01 * el.max_correction_n_m)
    with pytest.raises(ParameterError, match="quadrature_common_bias_v"):
        EmulatorConfig.make(quadrature_nulling="on", quadrature_common_bias_v=10.0)


def test_softening_is_constant_across_the_pilot_windows():
    """Matching + nulling (the common mode by default): window by window the pilot moves the cross-stiffness by
    ``2 k_p`` and nothing else -- the planes' electrostatic stiffness of the + and - windows of a pair equal to
    the bit, and the construction's models already carry the softening (the drive frequency designed for it)."""
    e = _both(200.0)
    el = e._loops.electrodes[0]
    assert el.common_bias_v == pytest.approx(e.config.quadrature_voltage_limit_v / math.sqrt(2))
    base = e._real.base_models[0].stiffness_electrostatic_n_m
    np.testing.assert_array_equal(e.models[0].stiffness_electrostatic_n_m, base - el.softening_n_m)
    n, kp = e._loops.n, e._loops.mm[0].k_pilot
    seen = []
    for _ in range(12):
        e.run(np.zeros((n, 1)))
        m = e.models[0]
        seen.append((e._loops.pilot_sign(), e._loops._cmds(), m.stiffness_electrostatic_n_m.copy(),
                     m.stiffness_coupling_n_m))
    pairs = 0
    for a, b in zip(seen[:-1], seen[1:], strict=True):
        if a[1] == b[1] and a[0] != b[0]:  # the same commands, the pilot's two signs
            np.testing.assert_array_equal(a[2], b[2])
            assert abs(a[3] - b[3]) == pytest.approx(2 * kp, rel=1e-6)
            pairs += 1
    assert pairs >= 3
    # the tuning's bias limit: the pull-in margin of the softened plane (its stiffness zero at v_max / (1 - m))
    from gyro_sim.emulator.mode_matching import retuned
    from gyro_sim.physics.quadrature_electrodes import with_cross_correction
    from gyro_sim.physics.tuning import max_bias_v

    mm, base = e._loops.mm[0], e._real.base_models[0]
    i = 0 if mm.plane == "drive" else 1
    margin = e.config.mode_match_pull_in_margin
    assert mm.v_max < max_bias_v(base.params, base.op, mm.plane, margin)
    k_pi = with_cross_correction(retuned(base, mm.plane, mm.v_max / (1 - margin)), 0.0, el.softening_n_m).K()[i, i]
    assert abs(k_pi) < 1e-6 * base.K()[i, i]


def test_softening_beyond_a_plane_is_refused_by_name():
    """Electrodes 400x the default area at V_c = V_max / sqrt(2) would soften the planes by ~2.8 N/m, beyond their
    0.70 N/m: the electrodes' pull-in, refused naming ``quadrature_common_bias_v``."""
    area = 400 * DeviceParams().electrode_area_m2 / 4
    with pytest.raises(ParameterError, match="quadrature_common_bias_v.*pull-in"):
        _both(200.0, quadrature_electrode_area_m2=area)


def test_window_gains_against_a_direct_integration():
    """``F(x)`` and ``G(x) = 1 - x F'/F`` against the sense's baseband ``z' = -p z + u`` integrated through the
    periodic square wave (200 cycles, 2e4 steps a window) and averaged over each window's second half: the mean
    over the static response, and the slope of its angle at ``delta = 0`` (1e-4)."""
    from scipy.signal import lfilter

    def mean_response(x, tan_d):
        """The + window's second-half mean of ``z`` (trapezoid rule), time in windows, ``p = x (1 + i tan d)``."""
        p, m = x * (1 + 1j * tan_d), 4000
        a = np.exp(-p / m)  # the exact step of z' = -p z + u for u held over a step
        u = np.tile(np.r_[np.ones(m), -np.ones(m)], 30)
        z = lfilter([(1 - a) / p], [1, -a], u)
        w = z[-2 * m - 1:-m]  # the last + window, both ends
        return np.trapezoid(w[m // 2:], dx=1.0 / m) * 2

    for x in (8.0, 3.0):
        f, g = window_gains(x)
        assert (mean_response(x, 0.0) * x).real == pytest.approx(f, rel=1e-5)
        d = 1e-4  # the read angle -arg(z) against delta = atan(tan d)
        slope = -(np.angle(mean_response(x, d)) - np.angle(mean_response(x, -d))) / (2 * math.atan(d))
        assert slope == pytest.approx(g, rel=1e-4)


def _predicted_estimate_hz(split_hz, half_bw_hz, x):
    """The tuning's estimate for the true split through the window model: the read angle ``delta - arg F(p)``,
    ``p = x (1 + i tan(delta))``, its tangent over ``G`` (the detector's gain at the match) in Hz."""
    f, g = window_gains(x)
    t = split_hz / half_bw_hz
    p = x * (1 + 1j * t)
    big_f = 1 - (4 / p) * (np.exp(-p / 2) - np.exp(-p)) / (1 + np.exp(-p))
    return math.tan(math.atan(t) - float(np.angle(big_f))) / g * half_bw_hz


@pytest.mark.parametrize("q, seconds, tol_rel", [(200.0, 3.0, 0.015), (1e4, 20.0, 0.005)])
def test_split_estimate_against_the_true_split(q, seconds, tol_rel):
    """Each update's ``split_est_hz`` against the model's split over that pair, through the window model
    (``_predicted_estimate_hz``): within 0.5 % at Q = 1e4 (measured <= 0.35 %), 1.5 % at Q = 200 (measured
    1.1 %: the 50 Hz rate filter's transient in the 20 ms averaged), + 0.004 Hz for the detector's zero offset
    measured at Q = 200 (0.003 Hz, below the 0.005 Hz rebuild quantum). Before: 2x (df/dK taken as
    1 / (4 pi^2 f M)) and at Q = 1e4 a further 4.4x (the readout designed for the un-nulled matched device)."""
    e = _both(q)
    mm, n = e._loops.mm[0], e._loops.n
    half_bw = float(e.w_drive_nominal[0]) / (2 * np.pi) / (2 * e.q_sense[0])
    x = float(mm.c_s / (2 * e.models[0].mass_kg[1]) * n * e.config.dt_s)
    prev, last, checked = float(e._loops.split_hz()[0]), mm.split_est_hz, 0
    for _ in range(int(seconds / (2 * n * e.config.dt_s))):
        e.run(np.zeros((2 * n, 1)))
        if mm.split_est_hz != last and not math.isnan(mm.split_est_hz):
            expect = _predicted_estimate_hz(prev, half_bw, x)
            assert abs(mm.split_est_hz - expect) <= tol_rel * abs(expect) + 0.004, (prev, mm.split_est_hz, expect)
            last, checked = mm.split_est_hz, checked + 1
        prev = float(e._loops.split_hz()[0])
    assert checked >= 4
    if q == 1e4:  # matching + nulling settle with the PLL drive
        qn = e._loops.qn[0]
        q_open = abs(e._real.base_models[0].stiffness_coupling_n_m) / qn.k_per_q  # the skew's ~19.7 rad/s
        residual = abs(e._real.base_models[0].stiffness_coupling_n_m + qn.k_built) / qn.k_per_q
        assert abs(prev) < 0.1 and mm.locked
        assert residual < 0.01 * q_open and abs(qn.q_mean) < 0.01 * q_open


def test_open_loop_nulling_at_q_10000_in_common_mode():
    """The fixed drive with the electrodes in common mode (``quadrature_common_bias_v``): accepted at Q = 1e4 (one
    pair at a time is refused there: test_closed_loop_two_pass), the drive frequency the softened device's drive
    resonance, the quadrature nulled below 1 % (to the 1e-3 rad/s quantum). The nulled coupling no longer loads
    the drive resonance: the fixed drive's amplitude rises by the drive receptance's ratio nulled / coupled at
    the fixed frequency (1.31, within 1e-3: the residual coupling), which an open-loop drive cannot correct."""
    from gyro_sim.emulator.discretization import discretize
    from gyro_sim.physics.dynamics import DRIVE

    cfg = EmulatorConfig.make(n_axes=1, noise="off", device=SKEW, quadrature_nulling="on", quality_factor=1e4,
                              allow_nonlinear=True, quadrature_common_bias_v=10.0 / math.sqrt(2))
    e = GyroEmulator(cfg, seed=0, _calibrate=False)
    w, m0 = float(e.w_drive_nominal[0]), e.models[0]
    assert w == pytest.approx(math.sqrt(m0.K()[DRIVE, DRIVE] / m0.mass_kg[DRIVE]), rel=1e-12)

    def h_dd(m):
        return abs(discretize(m, 0.0, e.h_s, e.D, e.R).receptance(w)[DRIVE, DRIVE])

    h0 = h_dd(m0)
    o = e.run(np.zeros((6000, 1)))
    qn = e._loops.qn[0]
    q_open = abs(e._real.base_models[0].stiffness_coupling_n_m) / qn.k_per_q
    assert abs(o.quadrature_rad_s[-200:, 0].mean()) < min(0.01 * q_open, 1.5 * cfg.quadrature_tol_rad_s)
    assert e._loops.lock_time_s["quadrature_nulling"][0] is not None
    ratio = float(o.drive_amplitude_m[-1, 0]) / e.drive_target_m
    assert ratio == pytest.approx(h_dd(e.models[0]) / h0, rel=1e-3) and ratio > 1.25
