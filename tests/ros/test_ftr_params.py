"""The force-to-rebalance parameters of the node (issue 18, item 4): table rows, mapping, rejections by name."""
from __future__ import annotations

import pytest

from ros_node.params import PARAMETERS, build_config


def test_ftr_rows_map_onto_the_core_fields():
    names = {s.name: s for s in PARAMETERS}
    assert names["sense_mode"].choices == ("open_loop", "force_rebalance")
    cfg = build_config({"sense_mode": "force_rebalance", "ftr_bandwidth_hz": 35.0})
    assert cfg.sense_mode == "force_rebalance" and cfg.ftr_bandwidth_hz == 35.0


@pytest.mark.parametrize("values, match", [({"ftr_bandwidth_hz": 0.0}, r"^ftr_bandwidth_hz=0\.0: must be > 0"),
                                           ({"sense_mode": "force_rebalance", "mode_matching": "auto"},
                                            r"^mode_matching='auto': only with sense_mode='open_loop'")])
def test_rejections_name_the_ros_parameter(values, match):
    with pytest.raises(ValueError, match=match):
        build_config(values)


def test_ftr_status_values_for_diagnostics():
    import numpy as np

    from gyro_sim.emulator import GyroEmulator

    emu = GyroEmulator(build_config({"sense_mode": "force_rebalance", "axes": 1, "noise": "off"}), seed=0,
                       _calibrate=False)
    assert emu._ftr.status_values(emu)["ftr_locked"] == "False"
    emu.run(np.zeros((int(np.ceil((emu.startup_s + 0.05) * 400)), 1)))
    vals = emu._ftr.status_values(emu)
    assert vals["ftr_locked"] == "True" and vals["ftr_bandwidth_hz"] == "20"
    assert float(vals["ftr_lock_time_s"]) == pytest.approx(np.log(100) / (2 * np.pi * float(vals["ftr_crossover_hz"])),
                                                           rel=1e-3)
