"""damping_model: the emulator takes each plane's Q from physics (gyro_sim.physics.damping) when asked.

The default stays constant_q (bit for bit: tests/emulator/test_default_pinned.py). With
'physical' the model's damping is the sum of the mechanisms' coefficients, the thermomechanical
noise follows it (ARW equal to a constant-Q device with the same sense Q), every time constant
(start-up, PLL gain, calibration settle) uses the actual drive Q, and figures() reports the
mechanisms per plane.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from gyro_sim.emulator import EmulatorConfig, GyroEmulator
from gyro_sim.mcap.metadata import run_metadata
from gyro_sim.physics.damping import MECHANISM_KEYS
from gyro_sim.physics.dynamics import DRIVE, SENSE
from gyro_sim.physics.params import DeviceParams
from gyro_sim.validation import ParameterError

FAST = dict(n_axes=1, fidelity="carrier")


def _emu(**kw):
    return GyroEmulator(EmulatorConfig.make(**{**FAST, **kw}), seed=0, _calibrate=False)


def test_constant_q_reports_the_configured_q_only():
    emu = _emu(quality_factor=321.0)
    fig = emu.figures()
    assert emu.damping is None and fig["damping_model"] == "constant_q"
    for plane in ("drive", "sense"):
        assert fig[plane]["q_total"].tolist() == [321.0]
        assert all(fig[plane][k] is None for k in MECHANISM_KEYS if k != "q_total")
    assert emu.startup_s == 12 * 2 * 321.0 / float(emu.w_drive_nominal.min())


def test_physical_damping_is_the_sum_of_the_mechanisms():
    """c = c_film + w M / Q_ted + w M / Q_anchor in the model the integrators use. The Q are taken at
    the DC static point; the drive's V_AC^2/2 moves its frequency by ~1e-7, hence 1e-6."""
    emu = _emu(damping_model="physical")
    m, (_, planes) = emu.models[0], emu.damping[0]
    w = m.natural_frequencies_rad_s()
    for i in (DRIVE, SENSE):
        pd = planes[i]
        c = pd.film.damping_n_s_m + w[i] * m.mass_kg[i] * (1 / pd.q_thermoelastic + 1 / pd.q_anchor)
        assert m.damping_n_s_m[i] == pytest.approx(c, rel=1e-6)
    assert emu.force_psd_n2_hz[0, SENSE] == pytest.approx(4 * 1.380649e-23 * 300.0 * m.damping_n_s_m[SENSE],
                                                          rel=1e-14)
    fig = emu.figures()
    assert fig["sense"]["q_total"][0] == m.op.q_sense and fig["drive"]["q_total"][0] == m.op.q_drive
    assert 200 < fig["sense"]["q_squeeze_film"][0] < 350  # Table 1 at 1 atm


def test_physical_noise_equals_constant_q_at_the_same_sense_q():
    """The thermomechanical ARW depends on the sense damping and the drive amplitude (held at its
    set-point whatever the drive Q): physical = constant_q with Q = physical sense Q (1e-6)."""
    phys = _emu(damping_model="physical", package_pressure_pa=1e3)
    const = _emu(quality_factor=float(phys.q_sense[0]))
    a, b = phys.rate_noise_density(), const.rate_noise_density()
    assert a["thermomechanical"][0] == pytest.approx(b["thermomechanical"][0], rel=1e-6)


def test_time_constants_use_the_drive_q():
    """In vacuum (1 Pa) Q ~ 9e4: start-up 12 x 2Q/w ~ 10 s, PLL gain rate / (2Q/w)."""
    emu = _emu(damping_model="physical", package_pressure_pa=1.0)
    qd, w = float(emu.q_drive[0]), float(emu.w_drive_nominal[0])
    assert 5e4 < qd < 1e5
    assert emu.startup_s == pytest.approx(24 * qd / w, rel=1e-15)
    assert emu._k_pll[0] == pytest.approx(emu.config.pll_lock_rate_1_s * w / (2 * qd), rel=1e-15)


def test_per_axis_q_with_fabrication_mismatch():
    emu = GyroEmulator(EmulatorConfig.make(fidelity="carrier", damping_model="physical",
                                           axis_mismatch_fraction=0.01), seed=2, _calibrate=False)
    assert len(set(emu.q_sense.tolist())) == 3
    assert emu.figures()["sense"]["q_total"].tolist() == emu.q_sense.tolist()
    assert emu.startup_s == pytest.approx(24 * max(emu.q_drive / emu.w_drive_nominal), rel=1e-15)


def test_temperature_moves_the_gas_damping():
    cold, hot = (_emu(damping_model="physical", temperature_k=t).figures()["sense"] for t in (250.0, 350.0))
    assert hot["q_squeeze_film"][0] < cold["q_squeeze_film"][0]  # Sutherland: the gas thickens when hot
    assert hot["q_thermoelastic"][0] < cold["q_thermoelastic"][0]  # Delta ~ T


@pytest.mark.parametrize("kw, needle", [
    (dict(damping_model="viscous"), "damping_model='viscous'"),
    (dict(package_pressure_pa=-1.0), "package_pressure_pa=-1.0"),
    (dict(anchor_q=0.4), "anchor_q=0.4"),
    (dict(damping_model="physical", temperature_k=0.0), "temperature_k=0.0"),
])
def test_config_validation_names_field_and_value(kw, needle):
    with pytest.raises(ParameterError, match=needle.replace("(", r"\(")):
        EmulatorConfig.make(**kw)


def test_overdamped_device_is_refused():
    dev = DeviceParams(electrode_height_m=20e-6, gap_m=0.8e-6)
    with pytest.raises(ParameterError, match="package_pressure_pa=101325.0"):
        _emu(device=dev, damping_model="physical", v_dc_v=0.5)


def test_metadata_carries_the_planes():
    emu = _emu(damping_model="physical")
    md = json.loads(json.dumps(run_metadata("test", config=emu.config, figures=emu.figures()), allow_nan=False))
    assert md["config"]["damping_model"] == "physical" and md["config"]["package_pressure_pa"] == 101325.0
    assert set(MECHANISM_KEYS) <= set(md["figures"]["drive"]) and len(md["figures"]["sense"]["q_total"]) == 1
    assert np.isfinite(md["figures"]["sense"]["q_total"][0])
