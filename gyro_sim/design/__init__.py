"""Devices from a specification: fabrication limits, candidate figures, the search, presets.

Modules
-------
:mod:`~gyro_sim.design.limits`
    :class:`FabricationLimits`: the process, package and electronics limits, with reasons.
:mod:`~gyro_sim.design.candidate`
    :class:`DesignSpec`, :class:`Candidate` and :func:`evaluate` (figures from the real emulator).
:mod:`~gyro_sim.design.search`
    :func:`design`: scaled seeds + COBYLA with the emulator in the loop; ARW scaling derivation.
:mod:`~gyro_sim.design.record`
    The ``design:`` section of a preset (achieved figures, spec, margins); the Table-1 presets.
:mod:`~gyro_sim.design.presets`
    Preset files: :func:`load_device`, :func:`emulator_config`, :data:`PRESETS_DIR`.
"""
from gyro_sim.design.presets import PRESETS_DIR, emulator_config, list_presets, load_device

__all__ = ["PRESETS_DIR", "emulator_config", "list_presets", "load_device"]
