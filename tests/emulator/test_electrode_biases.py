"""Separate drive and sense electrode biases in the emulator (issue 18, part 1).

``v_dc_drive_v`` / ``v_dc_sense_v`` default to ``v_dc_v`` (today's device bit for bit, also when given
equal to it); unequal biases give the split of :func:`gyro_sim.physics.tuning.mode_split_hz` at the
emulator's V_AC; each plane is checked against its own pull-in and the refusal names the field that set
that plane's bias.
"""
from __future__ import annotations

import numpy as np
import pytest

from gyro_sim.emulator import EmulatorConfig, GyroEmulator
from gyro_sim.physics.dynamics import OperatingPoint
from gyro_sim.physics.tuning import mode_split_hz
from gyro_sim.validation import ParameterError, PullInError

BASE = dict(n_axes=1, noise="off", output_rate_hz=400.0)


def test_defaults_mean_v_dc_on_both_planes():
    cfg = EmulatorConfig()
    assert (cfg.v_dc_drive_v, cfg.v_dc_sense_v) == (None, None)
    assert cfg.drive_bias_v == cfg.sense_bias_v == cfg.v_dc_v == 10.0
    assert cfg.replace(v_dc_v=7.0, v_dc_sense_v=9.0).drive_bias_v == 7.0
    assert cfg.bias_field("sense") == "v_dc_v" and cfg.replace(v_dc_sense_v=9.0).bias_field("sense") == "v_dc_sense_v"


def test_equal_biases_are_todays_device_bit_for_bit():
    omega = np.full((200, 1), 0.3)
    ref = GyroEmulator(EmulatorConfig.make(**BASE), seed=1).run(omega)
    same = GyroEmulator(EmulatorConfig.make(**BASE, v_dc_drive_v=10.0, v_dc_sense_v=10.0), seed=1).run(omega)
    assert np.array_equal(ref.rate_rad_s, same.rate_rad_s)


def test_unequal_biases_set_the_split():
    emu = GyroEmulator(EmulatorConfig.make(**BASE, v_dc_drive_v=10.2, v_dc_sense_v=9.5), seed=0)
    fig = emu.figures()
    op = OperatingPoint(v_dc_drive_v=10.2, v_dc_sense_v=9.5, v_ac_v=emu.v_ac_v)
    assert fig["v_dc_drive_v"] == 10.2 and fig["v_dc_sense_v"] == 9.5
    # the same model either way (the emulator's device at 300 K is Table 1 itself): to rounding
    assert fig["mode_split_hz"][0] == pytest.approx(mode_split_hz(emu.devices[0], op), abs=1e-9)
    assert fig["mode_split_hz"][0] > 50  # the sense plane, less biased, is now the stiffer one


@pytest.mark.parametrize("changes, field", [
    (dict(v_dc_sense_v=30.0), "v_dc_sense_v"),
    (dict(v_dc_drive_v=28.0), "v_dc_drive_v"),
    (dict(v_dc_v=30.0), "v_dc_v"),
    (dict(v_dc_v=30.0, v_dc_sense_v=10.0), "v_dc_v"),  # the drive plane still takes v_dc_v
])
def test_pull_in_per_plane_names_its_field(changes, field):
    with pytest.raises(PullInError) as e:
        GyroEmulator(EmulatorConfig.make(**BASE, **changes))
    assert e.value.field == field
    plane = "sense" if field == "v_dc_sense_v" else "drive"
    assert f"{plane} plane" in e.value.reason


def test_beyond_v_dc_v_pull_in_is_fine_when_both_planes_have_their_own():
    emu = GyroEmulator(EmulatorConfig.make(**BASE, v_dc_v=30.0, v_dc_drive_v=10.0, v_dc_sense_v=10.0))
    assert emu.figures()["pull_in_margin"][0] > 0.6


def test_plane_bias_must_be_positive():
    with pytest.raises(ParameterError) as e:
        EmulatorConfig(v_dc_sense_v=0.0)
    assert e.value.field == "v_dc_sense_v"


def test_sweep_can_sweep_the_plane_biases():
    from gyro_sim.analysis.sweep import SweepSettings, config_for, parse_param

    assert parse_param("vdc_sense=9.5,10.2").name == "v_dc_sense_v"
    cfg = config_for({"v_dc_sense_v": 10.2, "v_dc_drive_v": 9.8}, SweepSettings())
    assert (cfg.sense_bias_v, cfg.drive_bias_v, cfg.v_dc_v) == (10.2, 9.8, 10.0)
