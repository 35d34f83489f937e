"""The real device's static errors, emulated, against their closed forms (issue 17, part B).

Each check is noise-free and reads the settled mean of the last 0.25 s of a run (the rate filter's
transients are gone after ~0.3 s; the residual ripple of the pickoff's 2w image is ~1e-4 of the
reading). Tolerances are the issue's (1 % quadrature, phase error and feedthrough; 2 % vibration),
and the closed forms are derived independently of both integrators (docstrings of
:mod:`gyro_sim.physics.cross_section`, :mod:`gyro_sim.emulator.real_device`,
:mod:`gyro_sim.emulator.error_sources`).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from gyro_sim.emulator import EmulatorConfig, GyroEmulator
from gyro_sim.physics.dynamics import SENSE
from gyro_sim.physics.params import DeviceParams

QUIET = dict(thermomechanical_noise=False, pickoff_noise_f_rthz=0.0)
SKEW = math.radians(0.01)  # the README's plausible imperfection


def _emu(**kw):
    return GyroEmulator(EmulatorConfig.make(n_axes=1, **QUIET, **kw), seed=0)


def _settled(emu, rate=0.0, seconds=0.8):
    out = emu.run(np.full((int(400 * seconds), 1), rate))
    tail = slice(-100, None)
    return float(out.rate_i_rad_s[tail, 0].mean()), float(out.quadrature_rad_s[tail, 0].mean())


@pytest.mark.parametrize("skew", [SKEW, -SKEW, 2 * SKEW])
def test_quadrature_of_a_skewed_section(skew):
    """The quadrature channel equals ``-k_vw / (2 gamma_c w_d)`` within 1 %, linear in the skew and odd."""
    emu = _emu(device=DeviceParams(cross_section_skew_rad=skew))
    fig = emu.figures()["quadrature_rate_equivalent_rad_s"][0]
    m = emu.models[0]
    closed = -m.stiffness_coupling_n_m / (2 * m.coriolis_kg * emu.w_drive_nominal[0])
    assert fig == pytest.approx(closed, rel=1e-12)
    assert fig == pytest.approx(-19.69 * math.tan(skew) / math.tan(SKEW), rel=2e-3)  # linear and odd in tan
    _, quad = _settled(emu)
    assert quad == pytest.approx(fig, rel=0.01)


def _phase_case(drive_mode, phi):
    base = dict(device=DeviceParams(cross_section_skew_rad=SKEW), drive_mode=drive_mode)
    ref, err = _emu(**base), _emu(**base, demod_phase_error_rad=phi)
    (b0, _), (b1, _) = _settled(ref), _settled(err)
    (r0, _), (r1, _) = _settled(ref, 1.0), _settled(err, 1.0)
    return err, b1 - b0, (r1 - b1) / (r0 - b0)


@pytest.mark.parametrize("drive_mode", ["open_loop", "closed_loop"])
def test_phase_error_bias_and_scale_factor(drive_mode):
    """A reference phase error ``phi`` adds the bias ``Omega_q sin(phi)`` (1 mrad: ~20 mrad/s from
    ~20 rad/s of quadrature) and scales the rate by ``cos(phi)`` (0.3 rad: 0.955), each within 1 %."""
    emu, bias, _ = _phase_case(drive_mode, 1e-3)
    omega_q = -emu.figures()["quadrature_rate_equivalent_rad_s"][0]
    assert emu.figures()["phase_error_bias_rad_s"][0] == pytest.approx(omega_q * math.sin(1e-3), rel=1e-12)
    assert bias == pytest.approx(omega_q * math.sin(1e-3), rel=0.01)
    _, bias, sf = _phase_case(drive_mode, 0.3)
    assert bias == pytest.approx(omega_q * math.sin(0.3), rel=0.01)
    assert sf == pytest.approx(math.cos(0.3), rel=0.01)
    assert abs(sf - 1) > 0.04  # the scale factor did move


@pytest.mark.parametrize("drive_mode", ["open_loop", "closed_loop"])
def test_feedthrough_offset(drive_mode):
    """1 fF of drive-to-pickoff feedthrough: the equivalent sense displacement ``C_ft V_AC / (V_s dC/dp)``
    from first principles, and the emulated rate and quadrature offsets equal its figures within 1 %."""
    c_ft = 1e-15
    emu = _emu(feedthrough_capacitance_f=c_ft, drive_mode=drive_mode)
    fig = emu.figures()
    m, p = emu.models[0], emu.devices[0]
    dcdp = p.permittivity_f_m * p.electrode_area_m2 / (p.gap_m - m.statics[SENSE].com_m) ** 2
    f0 = fig["feedthrough_displacement_m"][0] / emu._real.kappa[0]
    v_ac = f0 / m.drive_force_per_vac_n_v  # the drive voltage that holds the amplitude (closed loop: the AGC's)
    if drive_mode == "open_loop":
        assert v_ac == pytest.approx(emu.v_ac_v, rel=1e-12)
    assert fig["feedthrough_displacement_m"][0] == pytest.approx(c_ft * v_ac / (emu.config.v_dc_v * dcdp), rel=1e-12)
    rate, quad = _settled(emu)
    assert rate == pytest.approx(fig["feedthrough_rate_equivalent_rad_s"][0], rel=0.01)
    assert quad == pytest.approx(fig["feedthrough_quadrature_equivalent_rad_s"][0], rel=0.01)
    assert abs(rate) > 1.0  # ~5 rad/s: not a vanishing check


def test_vibration_at_the_drive_frequency_rectifies_into_rate_and_far_from_it_does_not():
    """A sense-plane tone at the drive frequency (in phase with the drive velocity: ``cos``, phase 0)
    gives the rate error ``b_s A / (2 gamma_c w_d a_d)`` within 2 %; 5 kHz away, none (below 1e-4 of it)."""
    amp = 0.5
    emu = _emu(vibration_m_s2=amp, vibration_axis="y")
    m = emu.models[0]
    closed = m.inertial_coupling_kg[SENSE] * amp / (2 * m.coriolis_kg * emu.w_drive_nominal[0]
                                                    * emu.drive_amplitude_m[0])
    assert emu.figures()["vibration_rate_error_rad_s"][0] == pytest.approx(closed, rel=1e-12)
    rate, _ = _settled(emu)
    assert abs(rate) == pytest.approx(closed, rel=0.02)
    assert rate < 0  # the inertial load -b A opposes a positive rate's Coriolis force
    f_far = emu.w_drive_nominal[0] / (2 * np.pi) + 5000.0
    far, _ = _settled(_emu(vibration_m_s2=amp, vibration_axis="y", vibration_frequency_hz=f_far))
    assert abs(far) < 1e-4 * closed
    axial, _ = _settled(_emu(vibration_m_s2=amp, vibration_axis="x"))  # along the beam: no bending load
    assert abs(axial) < 1e-9
