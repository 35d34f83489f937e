"""The node's parameters for the run-time loops (issue 18): the table maps them onto the core's fields, their
choices are checked by name, and the loops' /diagnostics values are there (no ROS graph needed)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from gyro_sim.emulator import GyroEmulator
from gyro_sim.physics.params import DeviceParams
from ros_node.params import PARAMETERS, build_config, check_value, normalize

SPECS = {s.name: s for s in PARAMETERS}


def test_loop_parameters_map_onto_the_core_and_are_checked_by_name():
    cfg = build_config({"mode_matching": "auto", "quadrature_nulling": "on", "drive_mode": "closed_loop"})
    assert (cfg.mode_matching, cfg.quadrature_nulling) == ("auto", "on")
    assert build_config({}).mode_matching == "off" and build_config({}).quadrature_nulling == "off"
    assert normalize(SPECS["quadrature_nulling"], True) == "on"  # YAML 1.1 reads on/off as booleans
    assert normalize(SPECS["mode_matching"], False) == "off"
    with pytest.raises(ValueError, match="mode_matching"):
        check_value(SPECS["mode_matching"], "on")


def test_loop_status_values_for_diagnostics():
    cfg = build_config({"quadrature_nulling": "on", "axes": 1, "noise": "off"})
    cfg = cfg.replace(device=DeviceParams(cross_section_skew_rad=math.radians(0.01)))
    emu = GyroEmulator(cfg, seed=0, _calibrate=False)
    emu.run(np.zeros((240, emu.n_axes)))
    vals = emu._loops.status_values()
    for key in ("mode_split_hz", "quadrature_correction_n_m", "quadrature_voltage_v", "quadrature_residual_rad_s",
                "quadrature_locked", "quadrature_lock_time_s"):
        assert key in vals
    assert vals["quadrature_locked"] == "True"
