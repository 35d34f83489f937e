r"""Sensitivity: steady-state sense/drive amplitude ratio (paper Fig. 3).

Only the drive electrode is forced, so in the frequency domain with
``Z(w, Omega) = K(Omega) - w^2 M + i w (C + G(Omega))`` the sense row gives
``Z_sd q + Z_ss p = 0`` exactly, hence

.. math::

    \left|\frac{p}{q}\right| = \frac{|Z_{sd}|}{|Z_{ss}|}
    = \frac{2 \gamma_c |\Omega| w}{\sqrt{(K_s(\Omega) - w^2 M_s)^2 + (w C_s)^2}},

independent of the drive force (the full coupled 2-DOF response, not a
weak-coupling approximation). At matched modes (``w = omega_s``) it reduces
to ``2 Omega gamma Q / omega``. The grid is evaluated with broadcasting: a
200 x 200 map is a few array operations.

The normalised excitation frequency is ``w / omega_s`` with ``omega_s`` the
sense natural frequency at the operating point and zero spin (the paper sets
the excitation to the sense natural frequency).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gyro_sim.physics.dynamics import SENSE, GyroModel

__all__ = ["SensitivityMap", "sense_drive_ratio", "sensitivity_map"]


def sense_drive_ratio(model: GyroModel, w_rad_s, omega_rad_s):
    """``|p/q|`` for excitation ``w_rad_s`` and spin ``omega_rad_s`` (broadcast)."""
    w = np.asarray(w_rad_s, dtype=float)
    W = np.asarray(omega_rad_s, dtype=float)
    Ms = model.mass_kg[SENSE]
    Ks = (
        model.stiffness_bending_n_m[SENSE]
        + model.stiffness_electrostatic_n_m[SENSE]
        - W**2 * model.centrifugal_kg[SENSE]
    )
    Cs = model.damping_n_s_m[SENSE]
    return 2.0 * model.coriolis_kg * np.abs(W) * w / np.hypot(Ks - w**2 * Ms, w * Cs)


@dataclass(frozen=True)
class SensitivityMap:
    """Sense/drive ratio on a grid: ``ratio[i, j]`` at ``rate[i]``, ``freq_ratio[j]``."""

    rate_rad_s: np.ndarray
    freq_ratio: np.ndarray
    ratio: np.ndarray
    sense_frequency_hz: float
    q_sense: float

    @property
    def rate_deg_s(self) -> np.ndarray:
        return np.degrees(self.rate_rad_s)

    def as_dict(self) -> dict:
        return {
            "sense_natural_frequency_hz": self.sense_frequency_hz,
            "q_sense": self.q_sense,
            "rate_deg_s": self.rate_deg_s.tolist(),
            "normalized_excitation_frequency": self.freq_ratio.tolist(),
            "sense_over_drive_ratio": self.ratio.tolist(),
        }


def sensitivity_map(model: GyroModel, rate_rad_s, freq_ratio) -> SensitivityMap:
    """Vectorised sensitivity map over spin rates (rad/s) x normalised excitation frequencies (Fig. 3).

    Parameters
    ----------
    model : GyroModel
        The device at its operating point (:func:`gyro_sim.physics.dynamics.build_model`).
    rate_rad_s : array_like (n,)
        Input rates (rad/s).
    freq_ratio : array_like (m,)
        Excitation frequency / sense natural frequency (dimensionless).

    Returns
    -------
    SensitivityMap
        ``ratio[i, j]``: sense / drive amplitude at ``rate_rad_s[i]``, ``freq_ratio[j]``.

    Examples
    --------
    >>> import numpy as np
    >>> from gyro_sim.physics.dynamics import build_model
    >>> smap = sensitivity_map(build_model(), np.radians([100.0, 1000.0]), [0.99, 1.0])
    >>> np.round(smap.ratio, 5)  # linear in the rate, largest at the sense resonance
    array([[0.00078, 0.00322],
           [0.00778, 0.03222]])
    """
    rate = np.asarray(rate_rad_s, dtype=float)
    fr = np.asarray(freq_ratio, dtype=float)
    ws = model.natural_frequencies_rad_s(0.0)[SENSE]
    ratio = sense_drive_ratio(model, fr[None, :] * ws, rate[:, None])
    return SensitivityMap(rate, fr, ratio, float(ws / (2 * np.pi)), float(model.op.q_sense))
