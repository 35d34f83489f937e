"""The mode-matched emulator configuration (:mod:`gyro_sim.emulator.matched`): the V_AC fixed point
converges, and the emulator's open-loop sense/drive gain is then the paper's matched-mode sensitivity
``2 gamma Q / omega`` per rad/s (Fig. 3 peak), which the mismatched device misses."""
from __future__ import annotations

import pytest

from gyro_sim.emulator import EmulatorConfig, GyroEmulator
from gyro_sim.emulator.matched import matched_config
from gyro_sim.physics.dynamics import SENSE


def _gain_per_rad_s(emu):
    """Demodulated sense amplitude over drive amplitude, per rad/s (the inverse of the scale factor)."""
    return 1.0 / (float(emu.scale_factor[0]) * float(emu.drive_amplitude_m[0]))


def test_matched_emulator_reaches_the_matched_mode_sensitivity():
    base = EmulatorConfig.make(n_axes=1, noise="off")
    cfg, split = matched_config(base)
    assert cfg.v_dc_sense_v == 10.0 and cfg.v_dc_drive_v > 10.0  # 100 nm drive: the drive plane is stiffer
    assert abs(split) < 1e-6
    emu = GyroEmulator(cfg, _calibrate=False)
    m = emu.models[0]
    w = float(m.natural_frequencies_rad_s()[SENSE])
    matched = 2 * m.gamma * m.op.q_sense / w
    # first order in Omega and exact at zero split: the residual split (< 1e-6 Hz) moves it by
    # (2 Q dw / w)^2 / 2 ~ 1e-17; the receptance and the closed form agree to rounding
    assert _gain_per_rad_s(emu) == pytest.approx(matched, rel=1e-9)
    mismatched = _gain_per_rad_s(GyroEmulator(base, _calibrate=False))  # 8.5 Hz split at Q = 200: -0.48 %
    assert mismatched / matched == pytest.approx(1 / (1 + (2 * 200 * 8.48 / 34464) ** 2) ** 0.5, rel=1e-3)
