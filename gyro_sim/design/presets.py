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
    design:            # spec, achieved figures, margins, limits (not read back into the config)
      ...

``device:`` is required; ``emulator:`` and ``design:`` are optional. Unknown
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

API for the node and ``simulate``
---------------------------------
``load_device(name_or_path) -> (DeviceParams, overrides)`` and
``emulator_config(name_or_path, **more) -> EmulatorConfig``: a *name* is a
preset of :data:`PRESETS_DIR` (``"paper_air"``, with or without ``.yaml``), a
*path* any preset file. ``more`` (flat EmulatorConfig / readout / errors
field names, e.g. ``n_axes=1``) override the preset's emulator section.
"""
from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

from gyro_sim.physics.params import DeviceParams, parse_text, read_text
from gyro_sim.validation import InputFileError, ParameterError

__all__ = ["PRESETS_DIR", "preset_dirs", "list_presets", "resolve_preset", "load_device", "load_preset",
           "emulator_config", "emulator_fields", "write_preset", "SECTIONS"]

#: the sections of a preset file
SECTIONS = ("device", "emulator", "design")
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
    return {"path": path, "device": device, "emulator": overrides, "design": dict(data.get("design") or {})}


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
                 header: str = "") -> Path:
    """Write a preset file (see the module docstring); ``header`` lines become ``#`` comments.

    The file is checked by reading it back (:func:`load_preset`).
    """
    import yaml

    path = Path(path)
    body = {"device": device.to_dict(), "emulator": _plain(dict(overrides))}
    if design:
        body["design"] = _plain(design)
    lines = "".join(f"# {ln}".rstrip() + "\n" for ln in header.splitlines()) if header else ""
    path.write_text(lines + yaml.safe_dump(body, sort_keys=False, default_flow_style=False))
    load_preset(path)
    return path
