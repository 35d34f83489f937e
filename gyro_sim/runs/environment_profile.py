"""The environment of a headless run: ambient temperature and specific force per output period.

Two sources, as ``gyro-sim simulate`` takes them:

* a CSV profile's **named columns** (header, case-insensitive): ``temperature_k`` (also
  ``temperature``, ``temp_k``, ``ambient_k``) in K, and ``ax``, ``ay``, ``az`` (also with the suffix
  ``_m_s2``) in m/s^2, the body-frame specific force (what an accelerometer reads). The rate columns
  stay positional (``t_s, wx, wy, wz``). Samples are held onto the output grid like the rates (zero-order
  hold: the last sample at or before each period's start);
* ``--temperature-ramp K0:K1``: the ambient linear in time from ``K0`` at the start to ``K1`` at the
  last period's start.

Both are generated one block at a time (:meth:`EnvironmentProfile.block`), like
:class:`~gyro_sim.runs.profiles.RateProfile`. The emulator's device follows the ambient through its
``thermal_time_constant_s`` (:mod:`gyro_sim.emulator.environment`).
"""
from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from gyro_sim.validation import InputFileError, UserError

__all__ = ["EnvironmentProfile", "csv_environment", "temperature_ramp", "parse_ramp", "TEMPERATURE_NAMES",
           "ACCEL_NAMES"]

#: header names of the ambient-temperature column (K)
TEMPERATURE_NAMES = ("temperature_k", "temperature", "temp_k", "ambient_k")
#: header names of the specific-force columns (m/s^2), per body axis
ACCEL_NAMES = (("ax", "ax_m_s2"), ("ay", "ay_m_s2"), ("az", "az_m_s2"))


class EnvironmentProfile:
    """Ambient temperature (K) and specific force (m/s^2) per output period, block by block.

    ``temperature(t_s) -> (m,)`` and ``acceleration(t_s) -> (m, 3)`` of the period starts, or None
    (that input is not given: the emulator holds its own).
    """

    def __init__(self, n_steps: int, rate_hz: float, temperature=None, acceleration=None):
        self.n_steps, self.rate_hz = int(n_steps), float(rate_hz)
        self._temperature, self._acceleration = temperature, acceleration

    @property
    def has_temperature(self) -> bool:
        return self._temperature is not None

    @property
    def has_acceleration(self) -> bool:
        return self._acceleration is not None

    def block(self, k0: int, k1: int):
        """``(temperature (m,) or None, acceleration (m, 3) or None)`` of periods ``k0 .. k1 - 1``."""
        t = np.arange(k0, k1) / self.rate_hz
        T = None if self._temperature is None else self._temperature(t)
        a = None if self._acceleration is None else self._acceleration(t)
        return T, a

    def merged(self, other: "EnvironmentProfile | None") -> "EnvironmentProfile":
        """This profile with ``other``'s inputs where this one has none."""
        if other is None:
            return self
        return EnvironmentProfile(self.n_steps, self.rate_hz, self._temperature or other._temperature,
                                  self._acceleration or other._acceleration)


def parse_ramp(text: str) -> tuple[float, float]:
    """``K0:K1`` (K) of ``--temperature-ramp``; one :class:`UserError` line otherwise."""
    try:
        k0, k1 = (float(x) for x in text.split(":"))
    except ValueError:
        raise UserError(f"--temperature-ramp {text!r}: expected K0:K1 (kelvin), e.g. 233.15:358.15") from None
    if not (np.isfinite([k0, k1]).all() and k0 > 0 and k1 > 0):
        raise UserError(f"--temperature-ramp {text!r}: both temperatures must be finite and > 0 K")
    return k0, k1


def temperature_ramp(k0: float, k1: float, n_steps: int, rate_hz: float) -> EnvironmentProfile:
    """The ambient from ``k0`` at ``t = 0`` to ``k1`` at the last period's start, linear (K)."""
    span = max(n_steps - 1, 1) / rate_hz

    def temp(t):
        return k0 + (k1 - k0) * np.minimum(t / span, 1.0)
    return EnvironmentProfile(n_steps, rate_hz, temperature=temp)


def _hold(t_src, v_src):
    def f(t):
        idx = np.clip(np.searchsorted(t_src, t, side="right") - 1, 0, len(t_src) - 1)
        return v_src[idx]
    return f


def csv_environment(path, n_steps: int, rate_hz: float) -> EnvironmentProfile | None:
    """The named environment columns of a CSV profile (module docstring), or None if it has none.

    Raises
    ------
    InputFileError
        An environment column is partly given (``ax`` without ``ay``, ``az``) or holds a bad value.
    """
    from gyro_sim.runs.profiles import _csv_rows

    path = Path(path)
    with path.open(newline="", encoding="utf-8") as fh:
        header = [c.strip().lower() for c in next(csv.reader(fh), [])]
    col_t = next((header.index(n) for n in TEMPERATURE_NAMES if n in header), None)
    cols_a = [next((header.index(n) for n in names if n in header), None) for names in ACCEL_NAMES]
    if col_t is None and all(c is None for c in cols_a):
        return None
    if any(c is None for c in cols_a) and not all(c is None for c in cols_a):
        raise InputFileError(f"{path}: the acceleration needs all of the columns ax, ay, az (m/s^2)")
    data, _ = _csv_rows(path, 1)
    t = data[:, 0] - data[0, 0]
    order = np.argsort(t, kind="stable")
    t = t[order]
    temp = acc = None
    if col_t is not None:
        vals = data[order, col_t]
        if not (vals > 0).all():
            k = int(np.argmax(~(vals > 0)))
            raise InputFileError(f"{path}: column {col_t + 1} ({header[col_t]}): {vals[k]!r} K is not > 0")
        temp = _hold(t, vals.copy())
    if cols_a[0] is not None:
        acc = _hold(t, data[order][:, cols_a].copy())
    return EnvironmentProfile(n_steps, rate_hz, temperature=temp, acceleration=acc)
