"""Node parameters ``v_dc_drive`` and ``v_dc_sense`` (issue 18, part 1): 0 means ``v_dc``; a plane's
bias at or beyond its pull-in is refused in the user's terms, like ``v_dc``."""
from __future__ import annotations

import pytest

from ros_node import params as P


def test_zero_means_v_dc_and_a_value_sets_the_plane():
    from gyro_sim.emulator import EmulatorConfig

    cfg = P.build_config({"v_dc": 12.0, "v_dc_drive": 0.0, "v_dc_sense": 11.5}, EmulatorConfig())
    assert (cfg.v_dc_drive_v, cfg.v_dc_sense_v) == (None, 11.5)
    assert (cfg.drive_bias_v, cfg.sense_bias_v) == (12.0, 11.5)
    assert P.build_config({}, EmulatorConfig()) == EmulatorConfig()  # defaults: today's config


@pytest.mark.parametrize("values, name", [
    ({"v_dc_sense": 30.0}, "v_dc_sense"),
    ({"v_dc_drive": 28.0}, "v_dc_drive"),
    ({"v_dc": 40.0, "v_dc_sense": 10.0}, "v_dc"),  # the drive plane takes v_dc
])
def test_pull_in_refusal_names_the_plane_parameter(values, name):
    from gyro_sim.emulator import EmulatorConfig, GyroEmulator

    with pytest.raises(ValueError) as e:
        GyroEmulator(P.build_config(values, EmulatorConfig(n_axes=1)))
    msg = P.user_error_text(e.value, values)
    assert msg.startswith(f"{name}={values[name]!r} V: at or beyond pull-in"), msg
    assert "_v=" not in msg and ("sense plane" in msg) == (name == "v_dc_sense")


def test_node_diagnostics_show_the_plane_biases_and_the_split(ros):
    from conftest import diag_values

    from gyro_sim.emulator import EmulatorConfig, GyroEmulator

    ros.start_node({"rate_hz": 200.0, "axes": 1, "v_dc_sense": 9.5})
    diags = ros.subscribe_diagnostics()
    ros.spin_until(lambda: len(diags) >= 1, 10.0, "diagnostics")
    v = diag_values(diags[-1])["gyro_sim: gyroscope"]
    split = GyroEmulator(EmulatorConfig(n_axes=1, output_rate_hz=200.0, v_dc_sense_v=9.5),
                         _calibrate=False).figures()["mode_split_hz"][0]
    assert (float(v["v_dc drive [V]"]), float(v["v_dc sense [V]"])) == (10.0, 9.5)
    assert float(v["mode split [Hz]"]) == pytest.approx(split, rel=1e-5)  # /diagnostics prints 6 digits
    assert split > 50  # the less biased sense plane is the stiffer one now (-8.5 Hz at equal biases)
