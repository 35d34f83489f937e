"""``gyro-sim simulate`` with the real device (issue 17, part B): ``--set`` by the sweep's names and
aliases, the environment from a CSV profile's named columns or ``--temperature-ramp``, recorded on
its own topics, and the real-device figures in the metadata."""
from __future__ import annotations

import math

import numpy as np
import pytest

from gyro_sim import mcap as rec
from gyro_sim.cli.app import main
from gyro_sim.cli.simulate import apply_settings
from gyro_sim.emulator import EmulatorConfig, GyroEmulator


def test_set_takes_the_sweeps_names_and_aliases():
    cfg = apply_settings(EmulatorConfig(), ["q=500", "vdc=8", "device.cross_section_skew_rad=1e-4",
                                            "demod_phase_error_rad=0.002", "feedthrough_capacitance_f=2e-16",
                                            "vibration_axis=z", "thermomechanical_noise=false", "lpf_order=2",
                                            "drive_frequency_hz=none", "arw=1e-4"])
    assert cfg.quality_factor == 500.0 and cfg.v_dc_v == 8.0
    assert cfg.device.cross_section_skew_rad == 1e-4
    assert cfg.readout.demod_phase_error_rad == 0.002 and cfg.readout.feedthrough_capacitance_f == 2e-16
    assert cfg.vibration_axis == "z" and cfg.thermomechanical_noise is False
    assert cfg.readout.lpf_order == 2 and isinstance(cfg.readout.lpf_order, int)
    assert cfg.drive_frequency_hz is None and cfg.errors.angle_random_walk_rad_s_rthz == 1e-4


#: issue 17's fields (sweep name, a value, where it lands in the EmulatorConfig)
NEW_FIELDS = [("device.cross_section_skew_rad", 1e-4, "device.cross_section_skew_rad"),
              ("device.youngs_modulus_tc_per_k", -5e-5, "device.youngs_modulus_tc_per_k"),
              ("device.thermal_expansion_per_k", 3e-6, "device.thermal_expansion_per_k"),
              ("device.reference_temperature_k", 290.0, "device.reference_temperature_k"),
              ("demod_phase_error_rad", 2e-3, "readout.demod_phase_error_rad"),
              ("feedthrough_capacitance_f", 2e-16, "readout.feedthrough_capacitance_f"),
              ("package_pressure_pa", 10.0, "package_pressure_pa"), ("anchor_q", 5e4, "anchor_q"),
              ("temperature_k", 310.0, "temperature_k"), ("thermal_time_constant_s", 2.0, "thermal_time_constant_s"),
              ("vibration_m_s2", 0.1, "vibration_m_s2"), ("vibration_frequency_hz", 3e4, "vibration_frequency_hz"),
              ("vibration_phase_rad", 0.5, "vibration_phase_rad")]


def _field(cfg, path):
    for part in path.split("."):
        cfg = getattr(cfg, part)
    return cfg


def test_every_new_field_can_be_swept_and_set():
    """Each issue-17 field is a ``gyro-sim sweep --param`` axis (its case configs carry the value) and a
    ``simulate --set`` name; the text ones (damping_model, vibration_axis) are ``--set`` values of both."""
    from gyro_sim.analysis.sweep import SweepSettings, config_for, parse_param

    settings = SweepSettings(n_axes=1)
    for name, value, where in NEW_FIELDS:
        spec = parse_param(f"{name}={value}:{2 * value}:2")
        assert spec.name == name, name
        assert _field(config_for({name: 2 * value}, settings), where) == 2 * value, name
        assert _field(apply_settings(EmulatorConfig(), [f"{name}={value}"]), where) == value, name
    cfg = apply_settings(EmulatorConfig(), ["damping_model=physical", "vibration_axis=x"])
    assert cfg.damping_model == "physical" and cfg.vibration_axis == "x"
    assert config_for({}, SweepSettings(n_axes=1, base={"damping_model": "physical"})).damping_model == "physical"


@pytest.mark.parametrize("bad, what", [("nope=1", "nope"), ("excitation_ratio=1.0", "drive_frequency_hz"),
                                       ("demod_phase_error_rad=3", "demod_phase_error_rad"),
                                       ("device.cross_section_skew_rad=0.5", "cross_section_skew_rad")])
def test_set_errors_are_one_line(tmp_path, capsys, bad, what):
    code = main(["simulate", "--profile", "zero", "--duration", "0.1", "--quiet", "--out",
                 str(tmp_path / "x.mcap"), "--set", bad])
    err = capsys.readouterr().err
    assert code == 2 and what in err and len(err.strip().splitlines()) == 1


def test_csv_environment_columns_and_recorded_topics(tmp_path, capsys):
    """A CSV with temperature_k and ax, ay, az: the emulator sees them (the operating point rebuilt,
    the g-load on the x device's drive plane) and the MCAP records both, with the figures."""
    t = np.arange(0.0, 1.0, 0.01)
    rows = ["t_s,wx,wy,wz,temperature_k,ax,ay,az"] + [
        f"{x:.2f},0.5,0,0,{300 + 1.0 * x:.4f},0,0,{9.81 if x >= 0.5 else 0.0}" for x in t]
    (tmp_path / "env.csv").write_text("\n".join(rows) + "\n")
    out = tmp_path / "env.mcap"
    code = main(["simulate", "--profile", str(tmp_path / "env.csv"), "--axes", "1", "--noise", "off", "--quiet",
                 "--out", str(out), "--set", f"device.cross_section_skew_rad={math.radians(0.01)}"])
    assert code == 0, capsys.readouterr().err
    topics = rec.list_topics(out)
    assert topics[rec.TOPIC_TEMPERATURE] == topics[rec.TOPIC_LINEAR_ACCELERATION] == rec.VECTOR3_STAMPED_TYPE
    temp = rec.read_vector3_arrays(out, rec.TOPIC_TEMPERATURE)["xyz"]
    assert temp[0, 0] == pytest.approx(300.0) and temp[-1, 0] == pytest.approx(300.99, abs=0.02)
    acc = rec.read_vector3_arrays(out, rec.TOPIC_LINEAR_ACCELERATION)["xyz"]
    assert acc[0, 2] == 0.0 and acc[-1, 2] == 9.81
    fig = rec.read_metadata(out)["figures"]
    assert fig["quadrature_rate_equivalent_rad_s"][0] == pytest.approx(-19.69, rel=2e-3)


def test_temperature_ramp_drives_the_device(tmp_path, capsys):
    out = tmp_path / "ramp.mcap"
    code = main(["simulate", "--profile", "zero", "--duration", "1", "--axes", "1", "--noise", "off", "--quiet",
                 "--temperature-ramp", "300:301", "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    temp = rec.read_vector3_arrays(out, rec.TOPIC_TEMPERATURE)["xyz"]
    assert temp[0, 0] == pytest.approx(300.0) and temp[-1, 1] == pytest.approx(301.0, abs=1e-9)
    assert np.all(np.diff(temp[:, 0]) >= 0)
    # without an environment the recording has neither topic (today's layout)
    plain = tmp_path / "plain.mcap"
    assert main(["simulate", "--profile", "zero", "--duration", "0.1", "--axes", "1", "--quiet", "--out",
                 str(plain)]) == 0
    assert rec.TOPIC_TEMPERATURE not in rec.list_topics(plain)


def test_run_with_environment_equals_the_api():
    """The simulate path (blocks) gives the API's samples for the same environment."""
    from gyro_sim.runs.environment_profile import temperature_ramp

    cfg = EmulatorConfig.make(n_axes=1, noise="off", feedthrough_capacitance_f=1e-16)
    env = temperature_ramp(300.0, 302.0, 400, 400.0)
    a = GyroEmulator(cfg, seed=0).run(np.zeros((400, 1)), temperature_k=env.block(0, 400)[0])
    emu = GyroEmulator(cfg, seed=0)
    b = np.concatenate([emu.run(np.zeros((100, 1)), temperature_k=env.block(k, k + 100)[0]).rate_rad_s
                        for k in range(0, 400, 100)])
    assert np.max(np.abs(a.rate_rad_s - b)) < 1e-9 * math.radians(2000)
