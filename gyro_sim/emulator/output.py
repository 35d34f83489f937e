"""The emulator's output record: one batch of samples per call of :meth:`GyroEmulator.run`."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gyro_sim.physics.dynamics import DRIVE

__all__ = ["EmulatorOutput"]


@dataclass
class EmulatorOutput:
    """A batch of output samples; arrays ``(n_steps, n_axes)`` unless noted (SI)."""

    t_s: np.ndarray  # (n_steps,)
    rate_rad_s: np.ndarray
    rate_i_rad_s: np.ndarray
    quadrature_rad_s: np.ndarray
    drive_amplitude_m: np.ndarray
    drive_phase_rad: np.ndarray
    drive_frequency_hz: np.ndarray
    locked: np.ndarray
    saturated: np.ndarray
    true_rate_rad_s: np.ndarray
    nonlinear: bool = False
    #: device temperature of each period (K) when the run went through an environment, else None
    device_temperature_k: np.ndarray | None = None

    @classmethod
    def concatenate(cls, outs):
        outs = list(outs)
        skip = ("nonlinear", "device_temperature_k")
        kw = {k: np.concatenate([getattr(o, k) for o in outs]) for k in cls.__dataclass_fields__ if k not in skip}
        temps = [o.device_temperature_k for o in outs]
        t = None if any(x is None for x in temps) else np.concatenate(temps)
        return cls(**kw, nonlinear=any(o.nonlinear for o in outs), device_temperature_k=t)


class _OnePeriodOutput(EmulatorOutput):
    """:class:`EmulatorOutput` of one period whose drive and quadrature fields are computed on first read."""

    def _env(self):
        e = self.__dict__.get("_env_v")
        if e is None:
            s, emu = self._s_end, self._emu
            e = self.__dict__["_env_v"] = (s[:, DRIVE] - 1j * s[:, 2 + DRIVE] * emu._inv_w) * np.exp(-1j * self._th_end)
        return e

    @property
    def quadrature_rad_s(self):
        return -self._emu.scale_factor * self._bb.imag

    @property
    def drive_amplitude_m(self):
        return np.abs(self._env())[None]

    @property
    def drive_phase_rad(self):
        return np.angle(self._env())[None]

    @property
    def locked(self):
        return (
            np.abs(self.drive_amplitude_m / self._emu.drive_amplitude_m - 1)
            < self._emu.config.lock_amplitude_tol_fraction
        )
