"""What a preset records: the achieved figures, the spec with its margins, the key dimensions.

The ``design:`` section of a preset (:mod:`gyro_sim.design.presets`) is
informational: it is never read back into the configuration, but the tests
compare the emulated device against it. Units are named in the keys; the
achieved ARW is given in both rad/s/sqrt(Hz) and deg/sqrt(h), and the damping
(``damping:``) as each plane's Q per mechanism with the package pressure it assumes.
"""
from __future__ import annotations

import math

import numpy as np

from gyro_sim.design.candidate import RAD_S_RTHZ_PER_DEG_RT_H, Candidate, DesignSpec
from gyro_sim.design.limits import AIR_PACKAGE_PA, LIMITS, VACUUM_PACKAGE_PA, FabricationLimits
from gyro_sim.physics.damping import MECHANISM_KEYS, PLANE_NAMES

__all__ = ["scalar_figures", "figures_of_config", "design_section", "write_table1_preset", "TABLE1_COMMAND",
           "TABLE1_ACCELEROMETER"]

_KEYS = ("arw_physical_rad_s_rthz", "arw_thermomechanical_rad_s_rthz", "arw_pickoff_rad_s_rthz", "bandwidth_hz",
         "rate_limit_rad_s", "pull_in_margin", "pull_in_v", "amplitude_gap_ratio", "drive_frequency_hz",
         "sense_frequency_hz", "mode_split_hz", "v_ac_v", "v_dc_v", "drive_amplitude_m", "lpf_cutoff_hz")

#: the ``accelerometer:`` section of the two Table-1 presets
TABLE1_ACCELEROMETER = {"grade": "industrial"}
#: how the two Table-1 presets are made (the header of their files)
TABLE1_COMMAND = ("python -c \"from gyro_sim.design.record import write_table1_preset as w; "
                  "w('share/gyro_sim/devices/{name}.yaml', package_pressure_pa={p!r})\"")


def scalar_figures(fig: dict) -> dict:
    """Axis-x scalars (SI) of a ``GyroEmulator.figures()`` dict, for the design record and the checks."""
    out = {k: float(np.atleast_1d(fig[k])[0]) for k in _KEYS}
    out["rate_limit_set_by"] = fig["rate_limit_set_by"][0]
    out["measurement_range_rad_s"] = float(fig["config.errors.measurement_range_rad_s"])
    out["nonlinear_flag"] = bool(fig["nonlinear_flag"])
    out["damping_model"] = fig["damping_model"]
    out["package_pressure_pa"] = fig["package_pressure_pa"]
    for plane in PLANE_NAMES:
        out[plane] = {k: None if fig[plane][k] is None else float(np.atleast_1d(fig[plane][k])[0])
                      for k in MECHANISM_KEYS}
    return out


def figures_of_config(cfg) -> dict:
    """:func:`scalar_figures` of ``GyroEmulator(cfg, seed=0)``."""
    from gyro_sim.emulator.engine import GyroEmulator

    return scalar_figures(GyroEmulator(cfg, seed=0).figures())


def _damping(f: dict) -> dict:
    """The ``damping:`` record: model, package pressure and each plane's Q per mechanism."""
    return {"model": f["damping_model"], "package_pressure_pa": f["package_pressure_pa"],
            **{plane: dict(f[plane]) for plane in PLANE_NAMES}}


def _achieved(f: dict) -> dict:
    arw = f["arw_physical_rad_s_rthz"]
    return {
        "arw_deg_rt_h": arw / RAD_S_RTHZ_PER_DEG_RT_H,
        "arw_rad_s_rthz": arw,
        "arw_thermomechanical_deg_rt_h": f["arw_thermomechanical_rad_s_rthz"] / RAD_S_RTHZ_PER_DEG_RT_H,
        "arw_pickoff_deg_rt_h": f["arw_pickoff_rad_s_rthz"] / RAD_S_RTHZ_PER_DEG_RT_H,
        "bandwidth_hz": f["bandwidth_hz"],
        "range_deg_s": math.degrees(f["measurement_range_rad_s"]),
        "rate_limit_deg_s": math.degrees(f["rate_limit_rad_s"]),
        "rate_limit_set_by": f["rate_limit_set_by"],
        "pull_in_margin": f["pull_in_margin"],
        "pull_in_v": f["pull_in_v"],
        "amplitude_gap_ratio": f["amplitude_gap_ratio"],
        "q_drive": f["drive"]["q_total"],
        "q_sense": f["sense"]["q_total"],
        "v_dc_v": f["v_dc_v"],
        "v_ac_v": f["v_ac_v"],
        "drive_frequency_hz": f["drive_frequency_hz"],
        "mode_split_hz": f["mode_split_hz"],
        "drive_amplitude_m": f["drive_amplitude_m"],
        "lpf_cutoff_hz": f["lpf_cutoff_hz"],
    }


def design_section(figures: dict, spec: DesignSpec | None = None,
                   candidate: Candidate | None = None, limits: FabricationLimits = LIMITS,
                   search: dict | None = None) -> dict:
    """The ``design:`` mapping: ``achieved`` always; ``spec``, ``margins``, ``footprint_mm2`` and ``search``
    for a designed device.

    Margins are relative, positive when met: ``1 - ARW/spec``, ``BW/spec - 1``,
    ``rate_limit/range - 1``, ``pull_in_margin - minimum`` (absolute),
    ``1 - (amplitude/gap)/limit``.
    """
    out = {"temperature_k": 300.0 if spec is None else spec.temperature_k,
           "damping": _damping(figures), "achieved": _achieved(figures)}
    if spec is not None:
        out["spec"] = {"arw_deg_rt_h": spec.arw_deg_rt_h, "bandwidth_hz": spec.bandwidth_hz,
                       "range_deg_s": math.degrees(spec.range_rad_s), "quality_factor": spec.quality_factor,
                       "package_pressure_pa": spec.package_pressure_pa if spec.physical_damping else None,
                       "vacuum": spec.vacuum, "pull_in_margin_min": limits.pull_in_margin_min,
                       "output_rate_hz": spec.output_rate_hz}
        out["margins"] = {
            "arw": 1 - figures["arw_physical_rad_s_rthz"] / spec.arw_rad_s_rthz,
            "bandwidth": figures["bandwidth_hz"] / spec.bandwidth_hz - 1,
            "range": figures["rate_limit_rad_s"] / spec.range_rad_s - 1,
            "pull_in_margin": figures["pull_in_margin"] - limits.pull_in_margin_min,
            "linearity": 1 - figures["amplitude_gap_ratio"] / limits.linearity_limit_fraction,
        }
    if candidate is not None:
        out["footprint_mm2"] = candidate.footprint_m2 * 1e6
        out["process"] = ("single layer: beam a = b = t, body thickness = electrode height = t, "
                          "eccentricity = body_length / 2")
    if search:
        out["search"] = search
    return out


def write_table1_preset(path, package_pressure_pa: float = AIR_PACKAGE_PA, name: str | None = None,
                        accelerometer: dict | None = None):
    """Write the paper's Table-1 device at the emulator defaults, physical damping at ``package_pressure_pa``.

    The emulator section lists the defaults explicitly (bias 10 V, drive 5 % of the gap, LPF
    50 Hz, range 2000 deg/s, anchor Q, ...) so the preset keeps its figures if a default changes.
    ``accelerometer`` is the ``accelerometer:`` section; default the one ``path`` already has (a
    rewrite keeps it), else :data:`TABLE1_ACCELEROMETER` (a research device with no stated
    accelerometer: the industrial grade, :mod:`gyro_sim.design.presets`).
    """
    from gyro_sim.design.presets import accelerometer_section_of, write_preset
    from gyro_sim.emulator.config import EmulatorConfig
    from gyro_sim.physics.params import DeviceParams

    base = EmulatorConfig()
    p = float(package_pressure_pa)
    overrides = {"v_dc_v": base.v_dc_v, "damping_model": "physical", "package_pressure_pa": p,
                 "anchor_q": base.anchor_q, "drive_amplitude_fraction": base.drive_amplitude_fraction,
                 "linearity_limit_fraction": base.linearity_limit_fraction, "output_rate_hz": base.output_rate_hz,
                 "lpf_cutoff_hz": base.readout.lpf_cutoff_hz, "pickoff_noise_f_rthz": base.readout.pickoff_noise_f_rthz,
                 "measurement_range_rad_s": base.errors.measurement_range_rad_s}
    device = DeviceParams()
    fig = figures_of_config(EmulatorConfig.make(device=device, **overrides))
    stem = name or str(path).rsplit("/", 1)[-1].rsplit(".", 1)[0]
    q = f"Q drive {fig['drive']['q_total']:.4g}, sense {fig['sense']['q_total']:.4g}"
    pkg = (f"in air at 1 atm ({p:g} Pa): {q}, squeeze film in the 2 um gaps" if p == AIR_PACKAGE_PA else
           f"in a vacuum package at {p:g} Pa{' (the --vacuum pressure)' if p == VACUUM_PACKAGE_PA else ''}: "
           f"{q}, thermoelastic and anchor floor")
    header = (f"gyro_sim device preset '{stem}': the paper's Table-1 device\n{pkg} (physical damping),\n"
              "emulator defaults otherwise. Achieved figures under design: (informational).\n"
              f"generated by: {TABLE1_COMMAND.format(name=stem, p=p)}")
    if accelerometer is None:
        accelerometer = accelerometer_section_of(path) or dict(TABLE1_ACCELEROMETER)
    return write_preset(path, device, overrides, design_section(fig), header=header, accelerometer=accelerometer)
