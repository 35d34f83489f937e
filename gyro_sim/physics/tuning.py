r"""Electrostatic mode matching: the electrode biases that put the sense frequency on the drive's.

Each plane has its own DC bias (``OperatingPoint.v_dc_drive_v``, ``v_dc_sense_v``); the bias of plane
``i`` softens it by the electrostatic stiffness (:mod:`gyro_sim.physics.dynamics`)

.. math::

    K_{e,i} = -V_i^2\, t_i^T \frac{\partial f}{\partial x}(x_{s,i})\, t_i \le 0,

evaluated at that plane's own static equilibrium ``x_s,i(V_i)`` (:mod:`gyro_sim.physics.statics`; its
pull-in voltage bounds ``V_i``). On the drive plane ``V_d^2`` is the effective static bias
``V_DC,d^2 + V_AC^2 / 2`` (``bias_convention='mean_square'``). The natural frequency
``omega_i = sqrt((K_b,i + K_e,i - Omega^2 S_i) / M_i)`` therefore only falls as ``V_i`` rises: tuning
can only soften. The split ``Delta f = f_sense - f_drive`` is removed by raising the bias of the
stiffer plane (``Delta f > 0``: the sense plane; ``< 0``: the drive plane), the other held at its
starting value. ``omega_i(V_i)`` is continuous and strictly decreasing on ``[0, V_pi,i)`` (``K_e``
and the static deflection both grow monotonically along the stable branch), so the match is the
unique root of ``Delta f(V)`` on ``[V_start, V_max]`` (Brent's method to ``1e-12`` V), with
``V_max`` the bias at the required pull-in margin, ``V_pi (1 - margin)``.

It cannot match when

* the stiffer plane's frequency at ``V_max`` is still above the other's: the split exceeds what the
  bias can take out before pull-in (:class:`MatchError` gives the split left at ``V_max``); or
* the starting bias of the stiffer plane already lies beyond ``V_max``.

**Lumped closed form** (the test's independent check). With the lumped model the force per
``V^2`` is ``eps A / (2 u^2)`` at the centre of mass, ``u = g - c`` (``c`` its static deflection),
and ``t^T df/dx t = eps A / u^3`` (``phi_c = 1``). The static balance ``k_c c = eps A V^2 / (2 u^2)``
(``k_c`` the stiffness at the centre of mass) and the target ``K_e* = M_i omega_j^2 - K_b,i`` give
``c = -K_e* g / (2 k_c - K_e*)`` and ``V^2 = -K_e* u^3 / (eps A)`` without any iteration.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from scipy.optimize import brentq

from gyro_sim.physics.dynamics import DRIVE, SENSE, OperatingPoint, build_model
from gyro_sim.physics.params import DeviceParams
from gyro_sim.physics.statics import pull_in
from gyro_sim.validation import ParameterError, nonnegative

__all__ = ["BiasMatch", "MatchError", "mode_split_hz", "match_biases", "max_bias_v"]

#: bias resolution of the match (V), with the relative 1e-15: within 1.1e-11 V at 10 V, the split
#: (slope ~144 Hz/V there: 2 x 720 Hz of softening / 10 V) within ~1.6e-9 Hz
BIAS_XTOL_V = 1e-12


class MatchError(ParameterError):
    """The modes cannot be matched electrostatically (the reason says why)."""


@dataclass(frozen=True)
class BiasMatch:
    """A matched operating point.

    Attributes
    ----------
    op : OperatingPoint
        The starting operating point with the tuned plane's bias replaced.
    tuned_plane : {'drive', 'sense', 'none'}
        The plane whose bias was raised ('none': already matched to the tolerance).
    start_split_hz, split_hz : float
        ``f_sense - f_drive`` (Hz) before and after tuning.
    drive_frequency_hz, sense_frequency_hz : float
        Natural frequencies at the match (Hz).
    pull_in_margin : float
        ``1 - V / V_pi`` of the tuned plane (its effective bias on the drive plane).
    """

    op: OperatingPoint
    tuned_plane: str
    start_split_hz: float
    split_hz: float
    drive_frequency_hz: float
    sense_frequency_hz: float
    pull_in_margin: float

    def as_dict(self) -> dict:
        return {"v_dc_drive_v": self.op.v_dc_drive_v, "v_dc_sense_v": self.op.v_dc_sense_v,
                "tuned_plane": self.tuned_plane, "start_split_hz": self.start_split_hz,
                "split_hz": self.split_hz, "drive_natural_frequency_hz": self.drive_frequency_hz,
                "sense_natural_frequency_hz": self.sense_frequency_hz,
                "tuned_plane_pull_in_margin": self.pull_in_margin}


def mode_split_hz(params: DeviceParams, op: OperatingPoint) -> float:
    """``f_sense - f_drive`` (Hz): the uncoupled natural frequencies at ``op`` (and its spin)."""
    fn = build_model(params, op).natural_frequencies_hz(op.omega_op_rad_s)
    return float(fn[SENSE] - fn[DRIVE])


def max_bias_v(params: DeviceParams, op: OperatingPoint, plane: str, margin: float = 0.0) -> float:
    """Largest DC bias (V) of ``plane`` with pull-in margin ``margin``: ``V_pi (1 - margin)``.

    On the drive plane it is the DC part of the effective bias: ``sqrt(V_max^2 - V_AC^2 / 2)``
    with ``mean_square`` (0 if the AC drive alone exceeds it).
    """
    v_pi = pull_in(params, op.model, plane, op.omega_op_rad_s, op.beam_rotary_inertia)[0]
    v_max = v_pi * (1.0 - margin)
    if plane == "drive":
        extra = op.drive_bias_v2 - op.v_dc_drive_v**2
        return math.sqrt(max(v_max**2 - extra, 0.0))
    return v_max


def _effective_margin(params, op, plane) -> float:
    v_pi = pull_in(params, op.model, plane, op.omega_op_rad_s, op.beam_rotary_inertia)[0]
    v = math.sqrt(op.drive_bias_v2) if plane == "drive" else op.v_dc_sense_v
    return 1.0 - v / v_pi


def match_biases(params: DeviceParams, op: OperatingPoint, min_pull_in_margin: float = 0.0,
                 tol_hz: float = 1e-8) -> BiasMatch:
    """The biases that match the modes, raising the stiffer plane's (module docstring).

    Parameters
    ----------
    params : DeviceParams
    op : OperatingPoint
        The starting point; the softer plane keeps its bias.
    min_pull_in_margin : float
        Smallest acceptable ``1 - V / V_pi`` of the tuned plane (default 0: any stable bias).
    tol_hz : float
        A starting split within this (Hz) is already matched (nothing tuned). Default 1e-8, above the
        ~1.6e-9 Hz to which a match resolves (:data:`BIAS_XTOL_V`).

    Returns
    -------
    BiasMatch

    Raises
    ------
    MatchError
        The split exceeds what the stiffer plane's bias can take out above the margin.

    Examples
    --------
    >>> from gyro_sim.physics.dynamics import OperatingPoint
    >>> m = match_biases(DeviceParams(), OperatingPoint())  # 10 V, V_AC = 3 V: sense is 26 Hz stiffer
    >>> m.tuned_plane, round(m.op.v_dc_sense_v, 3), abs(m.split_hz) < 1e-6
    ('sense', 10.169, True)
    """
    nonnegative("min_pull_in_margin", min_pull_in_margin, hi=1.0)
    s0 = mode_split_hz(params, op)
    if abs(s0) <= tol_hz:
        return _result(params, op, "none", s0)
    plane = "sense" if s0 > 0 else "drive"
    field = f"v_dc_{plane}_v"
    v0 = getattr(op, field)
    v_hi = max_bias_v(params, op, plane, min_pull_in_margin)
    if min_pull_in_margin == 0.0:
        v_hi *= 1.0 - 1e-9  # strictly below the fold, where the equilibrium still exists
    if v0 >= v_hi:
        raise MatchError(field, v0, f"the {plane} plane is {abs(s0):.6g} Hz stiffer but its bias is already at "
                                    f"or beyond {v_hi:.6g} V (pull-in margin {min_pull_in_margin:g})")

    def split(v):
        return mode_split_hz(params, op.replace(**{field: float(v)}))

    s_hi = split(v_hi)
    if (s_hi > 0) == (s0 > 0) and s_hi != 0.0:
        raise MatchError(field, v0, f"the {plane} plane is {abs(s0):.6g} Hz stiffer; raising its bias to "
                                    f"{v_hi:.6g} V (pull-in margin {min_pull_in_margin:g}) leaves {s_hi:+.6g} Hz: "
                                    "electrostatic tuning only softens and cannot take out more")
    v = brentq(split, v0, v_hi, xtol=BIAS_XTOL_V, rtol=1e-15)
    return _result(params, op.replace(**{field: float(v)}), plane, s0)


def _result(params, op, plane, s0) -> BiasMatch:
    fn = build_model(params, op).natural_frequencies_hz(op.omega_op_rad_s)
    margin = _effective_margin(params, op, plane) if plane != "none" else min(
        _effective_margin(params, op, "drive"), _effective_margin(params, op, "sense"))
    return BiasMatch(op, plane, float(s0), float(fn[SENSE] - fn[DRIVE]), float(fn[DRIVE]), float(fn[SENSE]),
                     float(margin))
