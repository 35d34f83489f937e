"""Device presets: a device, its emulator operating point and its design record in one YAML file.

File format
-----------
A YAML mapping with up to three sections (SI units throughout, except in
``design:``, which is informational and names its units in its keys)::

    # comment header: what the device is and the exact command that made it
    device:            # DeviceParams fields (m, Pa, kg/m^3, F/m); missing ones keep Table 1
      beam_length_m: 0.0017
      ...
    emulator:          # EmulatorConfig overrides: top-level, readout and errors field names, flat
      v_dc_v: 40.0
      damping_model: physical
      package_pressure_pa: 101325.0
      drive_amplitude_fraction: 0.098
      lpf_cutoff_hz: 70.0
      measurement_range_rad_s: 34.9
      ...
    accelerometer:     # the IMU's accelerometer triad (IEEE 1293 terms, AccelErrorModelConfig fields, SI)
      grade: consumer  # the figures of ACCEL_GRADES[grade]; any field below overrides one
      ...
    design:            # spec, achieved figures, margins, limits (not read back into the config)
      ...

``device:`` is required; ``emulator:``, ``accelerometer:`` and ``design:`` are optional. Unknown
sections, unknown device fields and unknown or invalid emulator fields are a
:class:`~gyro_sim.validation.ParameterError` naming the file and the field;
a missing, unreadable or malformed file is an
:class:`~gyro_sim.validation.InputFileError` (file, line, column).

A preset is *not* a bare device file: ``DeviceParams.from_file`` (the
``--params`` option and the node's ``device_params_file``) reads only a flat
mapping or a lone ``device:`` section, and the device alone does not give the
designed figures (they need the operating point). Read presets with
:func:`load_device` / :func:`emulator_config`.

Where the shipped presets are
-----------------------------
They live in the repository at ``share/gyro_sim/devices/*.yaml`` and are
installed as data files to ``<prefix>/share/gyro_sim/devices`` (``setup.py``
``data_files`` for ``pip install .`` and colcon, the Makefile for the
editable venv). :data:`PRESETS_DIR` is the first existing of
:func:`preset_dirs`: the repository copy next to the package (source tree,
editable install), the prefix this copy of the package is installed under
(pip, colcon's ``install/gyro_sim``: ``<prefix>/lib/pythonX.Y/site-packages/gyro_sim``),
then ``sys.prefix/share/gyro_sim/devices`` (the venv).

Accelerometer grades
--------------------
The node's accelerometer channel (``accel_model:=noisy``) reads the preset's
``accelerometer:`` section (:func:`accel_config`). :data:`ACCEL_GRADES` holds
datasheet-class figures, rounded, of the class each preset's gyro belongs to
(not any one part's guaranteed limits; one-sigma values are half the
datasheet's typical +- tolerance). Conversions: ``1 ug = 9.80665e-6 m/s^2``,
a VRW of ``v`` m/s/sqrt(h) is ``v / 60`` m/s^2/sqrt(Hz).

=============  ==============================  ======================================================
grade          class (datasheet)               figures
=============  ==============================  ======================================================
``consumer``   consumer 6-axis MEMS IMU        70 ug/sqrt(Hz) (6.86e-4 m/s^2/sqrt(Hz)); bias instability
               (TDK ICM-42688-P DS-000347,     40 ug; zero-g offset +-20 mg (sigma 10 mg); sensitivity
               Bosch BMI270 class)             +-0.5 % (sigma 2500 ppm); cross-axis +-1 % (sigma 0.5 %);
                                               +-16 g; 16 bit (2048 LSB/g, q = 4.79e-3 m/s^2)
``industrial`` low-noise industrial MEMS       22.5 ug/sqrt(Hz) (2.21e-4); bias instability 10 ug;
               accelerometer (ADI ADXL355)     zero-g offset +-25 mg (sigma 12.5 mg); sensitivity
                                               +-0.4 % (sigma 2000 ppm); cross-axis +-1 % (sigma 0.5 %);
                                               +-8 g; 20 bit (15.6 ug LSB, q = 1.53e-4 m/s^2)
``tactical``   tactical MEMS IMU               VRW 0.008 m/s/sqrt(h) (1.33e-4 m/s^2/sqrt(Hz)); in-run
               (ADI ADIS16495 class)           bias stability 3.2 ug; bias repeatability sigma 0.5 mg;
                                               sensitivity sigma 500 ppm; axis-to-axis misalignment
                                               +-0.035 deg (sigma 3e-4 rad); +-8 g; 32-bit output
                                               (q = 0.25 mg / 2^16 = 3.74e-8 m/s^2)
=============  ==============================  ======================================================

``consumer_1deg_rt_h`` carries the consumer grade, ``tactical_0p1deg_rt_h``
the tactical, the two Table-1 presets (a research device without a stated
accelerometer) the industrial one.

API for the node and ``simulate``
---------------------------------
``load_device(name_or_path) -> (DeviceParams, overrides)`` and
``emulator_config(name_or_path, **more) -> EmulatorConfig``: a *name* is a
preset of :data:`PRESETS_DIR` (``"paper_air"``, with or without ``.yaml``), a
*path* any preset file. ``more`` (flat EmulatorConfig / readout / errors
field names, e.g. ``n_axes=1``) override the preset's emulator section.
``accel_config(name_or_path) -> AccelErrorModelConfig``: the accelerometer's
terms (all off when the preset has no ``accelerometer:`` section).
"""
from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

from gyro_sim.physics.params import DeviceParams, parse_text, read_text
from gyro_sim.validation import InputFileError, ParameterError

__all__ = ["PRESETS_DIR", "preset_dirs", "list_presets", "resolve_preset", "load_device", "load_preset",
           "emulator_config", "emulator_fields", "write_preset", "SECTIONS", "ACCEL_GRADES", "accel_config",
           "accelerometer_section_of"]

#: the sections of a preset file
SECTIONS = ("device", "emulator", "accelerometer", "design")

_UG_M_S2 = 9.80665e-6  # 1 micro-g (m/s^2)
_MG_M_S2 = 9.80665e-3  # 1 milli-g (m/s^2)
_G_M_S2 = 9.80665  # standard gravity (m/s^2)
#: datasheet-class accelerometer figures per grade (module docstring), AccelErrorModelConfig fields (SI)
ACCEL_GRADES = {
    "consumer": dict(velocity_random_walk_m_s2_rthz=70.0 * _UG_M_S2, bias_instability_m_s2=40.0 * _UG_M_S2,
                     turn_on_bias_sigma_m_s2=10.0 * _MG_M_S2, scale_factor_sigma_ppm=2500.0,
                     cross_axis_sigma=0.005, measurement_range_m_s2=16.0 * _G_M_S2,
                     quantum_m_s2=_G_M_S2 / 2048.0),
    "industrial": dict(velocity_random_walk_m_s2_rthz=22.5 * _UG_M_S2, bias_instability_m_s2=10.0 * _UG_M_S2,
                       turn_on_bias_sigma_m_s2=12.5 * _MG_M_S2, scale_factor_sigma_ppm=2000.0,
                       cross_axis_sigma=0.005, measurement_range_m_s2=8.0 * _G_M_S2,
                       quantum_m_s2=15.6 * _UG_M_S2),
    "tactical": dict(velocity_random_walk_m_s2_rthz=0.008 / 60.0, bias_instability_m_s2=3.2 * _UG_M_S2,
                     turn_on_bias_sigma_m_s2=0.5 * _MG_M_S2, scale_factor_sigma_ppm=500.0,
                     misalignment_sigma_rad=3.0e-4, measurement_range_m_s2=8.0 * _G_M_S2,
                     quantum_m_s2=0.25 * _MG_M_S2 / 65536.0),
}
_SUFFIXES = (".yaml", ".yml")
_SUBDIR = Path("share") / "gyro_sim" / "devices"


def preset_dirs() -> list[Path]:
    """Directories that may hold the shipped presets, in the order they are searched."""
    here = Path(__file__).resolve()
    dirs = [here.parents[2] / _SUBDIR]  # the source tree (and an editable install)
    if len(here.parents) > 5:  # the prefix this copy is installed under (pip, colcon's install/gyro_sim)
        dirs.append(here.parents[5] / _SUBDIR)  # <prefix>/lib/pythonX.Y/site-packages/gyro_sim/design
    dirs.append(Path(sys.prefix) / _SUBDIR)
    out = []
    for d in dirs:
        if d not in out:
            out.append(d)
    return out


def _presets_dir() -> Path:
    for d in preset_dirs():
        if d.is_dir() and any(d.glob("*.yaml")):
            return d
    return preset_dirs()[0]


#: directory of the shipped presets (the first of :func:`preset_dirs` that holds any)
PRESETS_DIR = _presets_dir()


def list_presets() -> list[str]:
    """Names of the shipped presets (file stems in :data:`PRESETS_DIR`), sorted."""
    return sorted(p.stem for p in PRESETS_DIR.glob("*.yaml")) if PRESETS_DIR.is_dir() else []


def resolve_preset(name_or_path) -> Path:
    """The file of a preset name (in :data:`PRESETS_DIR`) or path.

    A value with a directory part, or an existing file, is a path; otherwise it
    is a name (``.yaml`` optional). An unknown name is an :class:`InputFileError`
    listing the shipped presets.
    """
    text = str(name_or_path)
    p = Path(text)
    if p.exists() or len(p.parts) > 1 or isinstance(name_or_path, Path):
        return p
    stem = p.stem if p.suffix.lower() in _SUFFIXES else text
    for suffix in _SUFFIXES:
        cand = PRESETS_DIR / f"{stem}{suffix}"
        if cand.is_file():
            return cand
    raise InputFileError(f"device preset {text!r}: no such preset in {PRESETS_DIR} and no such file "
                         f"(presets: {', '.join(list_presets()) or 'none installed'})")


def emulator_fields() -> set[str]:
    """Field names an ``emulator:`` section may set: EmulatorConfig (but not its nested groups), readout, errors."""
    from gyro_sim.emulator.config import EmulatorConfig, ReadoutConfig
    from gyro_sim.emulator.errors import ErrorModelConfig

    top = {f.name for f in dataclasses.fields(EmulatorConfig)} - {"device", "readout", "errors"}
    nested = {f.name for cls in (ReadoutConfig, ErrorModelConfig) for f in dataclasses.fields(cls)}
    return top | nested


def load_preset(name_or_path) -> dict:
    """The checked sections of a preset: ``{"path", "device": DeviceParams, "emulator": dict, "design": dict}``.

    Raises
    ------
    InputFileError
        Missing, unreadable or malformed file; unknown preset name.
    ParameterError
        Not a mapping, unknown section, unknown or invalid device / emulator field (the message
        names the file and the field).
    """
    path = resolve_preset(name_or_path)
    if path.is_dir():
        raise InputFileError(f"device preset {path}: is a directory, expected a .yaml file")
    if path.suffix.lower() not in _SUFFIXES:
        raise ParameterError("path", str(path), "device presets are .yaml/.yml files")
    data = parse_text(read_text(path), path.suffix.lower(), path)
    if not isinstance(data, dict):
        raise ParameterError(str(path), type(data).__name__, "a device preset must be a mapping with a 'device:' "
                             "section")
    unknown = sorted(set(data) - set(SECTIONS))
    if unknown:
        raise ParameterError(f"{path}: {unknown[0]}", data[unknown[0]],
                             f"unknown section (known: {', '.join(SECTIONS)})")
    if "device" not in data:
        raise ParameterError(f"{path}: device", None, "missing section: a preset needs 'device:'")
    for sec in SECTIONS:
        if sec in data and data[sec] is not None and not isinstance(data[sec], dict):
            raise ParameterError(f"{path}: {sec}", data[sec], "must be a mapping")
    try:
        device = DeviceParams.from_dict(data["device"] or {}, source=f"{path} (device)")
    except ParameterError as exc:
        if str(path) in str(exc):
            raise
        raise ParameterError(f"{path}: device.{exc.field}", exc.value, exc.reason) from None
    overrides = dict(data.get("emulator") or {})
    _check_overrides(overrides, device, path)
    accel = _accelerometer_section(dict(data.get("accelerometer") or {}), path)
    return {"path": path, "device": device, "emulator": overrides, "accelerometer": accel,
            "design": dict(data.get("design") or {})}


def _accelerometer_section(section: dict, path: Path) -> dict:
    """The ``accelerometer:`` section as AccelErrorModelConfig fields: its grade's figures, then its own
    fields; checked by building the config (errors name the file and the field)."""
    from gyro_sim.emulator.errors.accel import AccelErrorModelConfig

    grade = section.pop("grade", None)
    out = {}
    if grade is not None:
        if grade not in ACCEL_GRADES:
            raise ParameterError(f"{path}: accelerometer.grade", grade, f"must be one of {', '.join(ACCEL_GRADES)}")
        out.update(ACCEL_GRADES[grade])
    unknown = sorted(set(section) - set(AccelErrorModelConfig.fields()))
    if unknown:
        raise ParameterError(f"{path}: accelerometer.{unknown[0]}", section[unknown[0]],
                             "unknown accelerometer field (AccelErrorModelConfig field names, or grade)")
    out.update(section)
    try:
        AccelErrorModelConfig(**out)
    except ParameterError as exc:
        raise ParameterError(f"{path}: accelerometer.{exc.field}", exc.value, exc.reason) from None
    return out


def accelerometer_section_of(path) -> dict | None:
    """The ``accelerometer:`` section of the preset file ``path`` as written (its ``grade`` and field
    overrides, not expanded), for a rewrite to keep; None when there is none to keep (no such file, a
    file that does not parse or is not a mapping, no section).

    Raises
    ------
    ParameterError
        The section is there but invalid (names the file and the field), so it cannot be kept.
    """
    path = Path(path)
    if not path.is_file():
        return None
    try:
        data = parse_text(read_text(path), path.suffix.lower(), path)
    except InputFileError:
        return None
    section = data.get("accelerometer") if isinstance(data, dict) else None
    if not section:
        return None
    if not isinstance(section, dict):
        raise ParameterError(f"{path}: accelerometer", section, "must be a mapping")
    _accelerometer_section(dict(section), path)
    return dict(section)


def accel_config(name_or_path, **more):
    """The :class:`~gyro_sim.emulator.errors.accel.AccelErrorModelConfig` of a preset (its ``accelerometer:``
    section; all terms off without one), ``more`` (its field names) overriding it."""
    from gyro_sim.emulator.errors.accel import AccelErrorModelConfig

    return AccelErrorModelConfig(**{**load_preset(name_or_path)["accelerometer"], **more})


def _check_overrides(overrides: dict, device: DeviceParams, path: Path) -> None:
    """Every emulator field known and valid (a test build of the EmulatorConfig); errors name the file."""
    from gyro_sim.emulator.config import EmulatorConfig

    known = emulator_fields()
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise ParameterError(f"{path}: emulator.{unknown[0]}", overrides[unknown[0]],
                             "unknown emulator field (EmulatorConfig, readout or errors field names, flat)")
    try:
        EmulatorConfig.make(device=device, **overrides)
    except ParameterError as exc:
        raise ParameterError(f"{path}: emulator.{exc.field}", exc.value, exc.reason) from None
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"{path}: emulator", overrides, str(exc)) from None


def load_device(name_or_path) -> tuple[DeviceParams, dict]:
    """``(DeviceParams, emulator overrides)`` of a preset name or file.

    Parameters
    ----------
    name_or_path : str or pathlib.Path
        A shipped preset name (``"consumer_1deg_rt_h"``) or a preset file.

    Returns
    -------
    device : DeviceParams
    overrides : dict
        Flat EmulatorConfig / readout / errors field names to values (SI), ready for
        ``EmulatorConfig.make(device=device, **overrides)``.

    Examples
    --------
    >>> device, overrides = load_device("paper_air")
    >>> device == DeviceParams(), overrides["damping_model"], overrides["package_pressure_pa"]
    (True, 'physical', 101325.0)
    """
    p = load_preset(name_or_path)
    return p["device"], p["emulator"]


def emulator_config(name_or_path, **more):
    """The :class:`~gyro_sim.emulator.config.EmulatorConfig` of a preset, ``more`` overriding its emulator section.

    ``more`` takes the flat field names of :meth:`EmulatorConfig.make` (``n_axes=1``,
    ``lpf_cutoff_hz=...``, ``device=...``); invalid values raise :class:`ParameterError`.
    """
    from gyro_sim.emulator.config import EmulatorConfig

    device, overrides = load_device(name_or_path)
    return EmulatorConfig.make(**{"device": device, **overrides, **more})


def _plain(value):
    """numpy scalars/arrays and tuples to plain YAML types."""
    import numpy as np

    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    return value


def write_preset(path, device: DeviceParams, overrides: dict, design: dict | None = None,
                 header: str = "", accelerometer: dict | None = None) -> Path:
    """Write a preset file (see the module docstring); ``header`` lines become ``#`` comments.

    ``accelerometer`` (e.g. ``{"grade": "consumer"}``, plus any AccelErrorModelConfig field) is written
    as given, its ``grade`` first with a comment pointing at :data:`ACCEL_GRADES`. The file is checked by
    reading it back (:func:`load_preset`).
    """
    import yaml

    path = Path(path)
    body = {"device": device.to_dict(), "emulator": _plain(dict(overrides))}
    grade_line = None
    if accelerometer:
        acc = dict(accelerometer)
        if "grade" in acc:
            acc = {"grade": acc.pop("grade"), **acc}
            grade_line = f"accelerometer:\n  grade: {acc['grade']}\n"
        body["accelerometer"] = _plain(acc)
    if design:
        body["design"] = _plain(design)
    lines = "".join(f"# {ln}".rstrip() + "\n" for ln in header.splitlines()) if header else ""
    text = yaml.safe_dump(body, sort_keys=False, default_flow_style=False)
    if grade_line is not None:
        text = text.replace("\n" + grade_line, "\n" + grade_line[:-1]
                            + "  # datasheet-class figures: gyro_sim.design.presets.ACCEL_GRADES\n", 1)
    path.write_text(lines + text)
    load_preset(path)
    return path
