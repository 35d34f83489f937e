r"""Q and angle random walk of a device against its package pressure (``gyro-sim damping``).

At each pressure the device is built as the emulator builds it with
``damping_model='physical'`` (:mod:`gyro_sim.physics.damping`: squeeze film, thermoelastic,
anchor), one axis, and its physical white rate noise is read from
:meth:`~gyro_sim.emulator.engine.GyroEmulator.rate_noise_density`:

.. math::

    N^2 = \frac{S_F}{(2 \gamma_c w a_d)^2} + \frac{n_x^2}{(2 \gamma_c w a_d |H_{ss}|)^2},
    \qquad S_F = 4 k_B T c_{sense},

so the thermomechanical part falls as ``Q_sense^{-1/2}`` while the gas dominates and levels off
at the thermoelastic/anchor floor; the pickoff part levels off once ``|H_ss|`` is set by the
mode split instead of the damping. ARW[deg/sqrt(h)] = N[rad/s/sqrt(Hz)] (180/pi) 60.
"""
from __future__ import annotations

import math

import numpy as np

from gyro_sim.physics.damping import MECHANISM_KEYS, PLANE_NAMES
from gyro_sim.validation import ParameterError

__all__ = ["pressure_sweep", "DEG_RT_H_PER_RAD_S_RTHZ"]

#: ARW[deg/sqrt(h)] per N[rad/s/sqrt(Hz)]
DEG_RT_H_PER_RAD_S_RTHZ = 180.0 / math.pi * 60.0


def pressure_sweep(config, pressures_pa) -> dict:
    """Each plane's Q per mechanism and the physical ARW of ``config``'s device at each pressure.

    Parameters
    ----------
    config : EmulatorConfig
        The device and operating point (bias, drive amplitude, temperature, ``anchor_q``); its
        damping model is set to ``'physical'``, one axis, no start-up calibration.
    pressures_pa : array_like
        Package pressures (Pa), each > 0.

    Returns
    -------
    dict
        ``pressure_pa`` (n,); ``drive`` and ``sense``: ``{q_squeeze_film, q_thermoelastic, q_anchor,
        q_total}`` arrays (n,); ``arw_physical_rad_s_rthz``, ``arw_thermomechanical_rad_s_rthz``,
        ``arw_pickoff_rad_s_rthz`` (n,); ``constant_q`` (the configured ``quality_factor``) and its
        ARW ``arw_constant_q_rad_s_rthz`` for comparison; ``knudsen_number`` (n,) of the sense gap.
    """
    from gyro_sim.emulator.engine import GyroEmulator

    p = np.atleast_1d(np.asarray(pressures_pa, dtype=float))
    if p.ndim != 1 or not np.all(np.isfinite(p) & (p > 0)):
        raise ParameterError("pressures_pa", pressures_pa, "must be finite pressures > 0 Pa")
    base = config.replace(n_axes=1, fidelity="carrier", damping_model="physical")
    out = {"pressure_pa": p, **{pl: {k: np.empty(len(p)) for k in MECHANISM_KEYS} for pl in PLANE_NAMES}}
    arw = {k: np.empty(len(p)) for k in ("thermomechanical", "pickoff", "total")}
    out["knudsen_number"] = np.empty(len(p))
    for j, pj in enumerate(p):
        emu = GyroEmulator(base.replace(package_pressure_pa=float(pj)), seed=0, _calibrate=False)
        for i, pl in enumerate(PLANE_NAMES):
            pd = emu.damping[0][1][i]
            for k in MECHANISM_KEYS:
                out[pl][k][j] = getattr(pd, k)
        out["knudsen_number"][j] = emu.damping[0][1][1].film.knudsen_number
        nd = emu.rate_noise_density()
        for k in arw:
            arw[k][j] = nd[k][0]
    out["arw_physical_rad_s_rthz"] = arw["total"]
    out["arw_thermomechanical_rad_s_rthz"] = arw["thermomechanical"]
    out["arw_pickoff_rad_s_rthz"] = arw["pickoff"]
    ref = GyroEmulator(base.replace(damping_model="constant_q"), seed=0, _calibrate=False)
    out["constant_q"] = float(base.quality_factor)
    out["arw_constant_q_rad_s_rthz"] = float(ref.rate_noise_density()["total"][0])
    return out
