r"""Quadrature-nulling electrodes: the electrostatic cross-stiffness of DC voltages on diagonal electrode pairs.

Layout
------
Two electrode pairs face the end body in the plane of its two bending directions, along the
diagonals ``n_s = (1, s) / sqrt(2)`` (``s = +1`` or ``-1``) of the drive (z, coordinate ``q``) and
sense (y, coordinate ``p``) directions. Each pair has one electrode on either side of the body
(normals ``+n_s`` and ``-n_s``), each of area ``A_q`` at the gap ``g_q`` from the body's biased rest
position, at the axial position of the body's centre of mass. The modal coordinates of
:mod:`gyro_sim.physics.dynamics` are centre-of-mass displacements, so a force there enters the modal
equations one to one.

Stiffness
---------
An electrode at voltage ``V`` (relative to the body) with normal ``n`` has the co-energy
``W* = 1/2 eps A_q V^2 / (g_q - n . x)``: the force ``F = dW*/dx = 1/2 eps A_q V^2 n / (g_q - n . x)^2``
and the stiffness ``K = -dF/dx = -eps A_q V^2 n n^T / (g_q - n . x)^3``. The opposite electrode of
the pair (normal ``-n``) gives ``-1/2 eps A_q V^2 n / (g_q + n . x)^2`` and the same ``n n^T`` term:
at the rest point ``x = 0`` the pair's forces cancel and its stiffness is

.. math::

    K_{pair} = -\frac{2 \varepsilon A_q V^2}{g_q^3}\, n_s n_s^T
             = -\frac{\varepsilon A_q V^2}{g_q^3} \begin{pmatrix} 1 & s \\ s & 1 \end{pmatrix}.

The off-diagonal is a symmetric cross-stiffness ``k_q = -s eps A_q V^2 / g_q^3`` of either sign (the
pair chosen by ``s = -sign(k_q)``), and the diagonal softens both planes equally by ``|k_q|``. A
correction ``k_q = -k_vw`` cancels the skewed section's elastic coupling ``k_vw``
(:mod:`gyro_sim.physics.cross_section`) and with it the quadrature force ``-k_vw q`` on the sense
mode. The voltage for a correction is ``V = sqrt(|k_q| g_q^3 / (eps A_q))``, bounded by the
electronics' ``V_max``: ``|k_q| <= eps A_q V_max^2 / g_q^3``.

Common-mode bias
----------------
Driving one pair at a time softens both planes by ``|k_q|``: the softening moves with the command (and
with the mode-matching pilot's ``+-k_p`` on top of a nulling command ``k_0``, by ``|k_0 + k_p| - |k_0 - k_p|``
between the pilot's windows, which jumps a PLL drive's frequency). With both pairs biased about a
common ``V_c`` instead, the pair ``s = +1`` at ``V_+`` and the pair ``s = -1`` at ``V_-`` sum to

.. math::

    K = -\frac{\varepsilon A_q}{g_q^3} \begin{pmatrix} V_+^2 + V_-^2 & V_+^2 - V_-^2 \\
        V_+^2 - V_-^2 & V_+^2 + V_-^2 \end{pmatrix}, \qquad
    V_\pm = \sqrt{V_c^2 \mp \frac{k_q g_q^3}{2 \varepsilon A_q}},

so the cross-stiffness is ``-eps A_q (V_+^2 - V_-^2) / g_q^3 = k_q`` and the softening of each plane the
constant ``k_c = eps A_q (V_+^2 + V_-^2) / g_q^3 = 2 eps A_q V_c^2 / g_q^3``, whatever ``k_q`` (computed from
``V_c`` alone: constant to the bit). Both ``V_+-^2 >= 0`` and ``V_+- <= V_max`` bound the range to
``|k_q| <= 2 eps A_q min(V_c^2, V_max^2 - V_c^2) / g_q^3``, largest at ``V_c = V_max / sqrt(2)``: the single
pair's ``eps A_q V_max^2 / g_q^3`` again, with the softening ``k_c`` of that size. A constant softening is
part of the device: the emulator builds its models with it from the start (the drive frequency, an
open-loop drive's included, designed for it), and a plane must keep a positive stiffness under it
(:meth:`QuadratureElectrodes.check_softening`: the quadrature electrodes' own pull-in).

Neglected: the pair's second-order force ``~ K x`` at a static offset of the body from the
electrodes' centre (the electrodes are placed about the biased rest point), the body's rotation
under the electrode (flat faces of small axial extent at the centre of mass), and fringing.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from gyro_sim.physics.params import DeviceParams
from gyro_sim.validation import ParameterError

__all__ = ["QuadratureElectrodes", "with_cross_correction"]


@dataclasses.dataclass(frozen=True)
class QuadratureElectrodes:
    """The two diagonal electrode pairs (module docstring).

    Parameters
    ----------
    area_m2 : float
        Area of each of the four electrodes (m^2).
    gap_m : float
        Their gap from the body's rest position (m).
    permittivity_f_m : float
        Permittivity of the gap (F/m).
    voltage_limit_v : float
        Largest voltage the electronics apply (V).
    common_bias_v : float
        Common-mode bias ``V_c`` of both pairs (V); 0: one pair at a time (module docstring).
    """

    area_m2: float
    gap_m: float
    permittivity_f_m: float
    voltage_limit_v: float
    common_bias_v: float = 0.0

    @classmethod
    def for_device(cls, params: DeviceParams, area_m2: float | None, voltage_limit_v: float,
                   common_bias_v: float = 0.0):
        """Electrodes of area ``area_m2`` (None: a quarter of the device's electrode area) at its gap."""
        area = params.electrode_area_m2 / 4.0 if area_m2 is None else float(area_m2)
        return cls(area, params.gap_m, params.permittivity_f_m, float(voltage_limit_v), float(common_bias_v))

    @property
    def softening_n_m(self) -> float | None:
        """The common mode's constant softening ``2 eps A_q V_c^2 / g_q^3`` of each plane (N/m); None with one
        pair at a time (the softening is then ``|k_q|``)."""
        return 2.0 * self.stiffness_per_v2_n_m_v2 * self.common_bias_v**2 if self.common_bias_v else None

    def pair_voltages_v(self, k_q_n_m: float) -> tuple[float, float]:
        """Common mode: the voltages ``(V_+, V_-)`` (V) of the pairs ``s = +1, -1`` for the cross-stiffness
        ``k_q`` (N/m), ``sqrt(V_c^2 -+ k_q g^3 / (2 eps A))`` (module docstring); outside the range a
        :class:`~gyro_sim.validation.ParameterError`."""
        d = 0.5 * k_q_n_m / self.stiffness_per_v2_n_m_v2
        v2 = (self.common_bias_v**2 - d, self.common_bias_v**2 + d)
        if min(v2) < 0.0 or max(v2) > self.voltage_limit_v**2:
            raise ParameterError("quadrature_correction_n_m", k_q_n_m,
                                 f"beyond the common mode's range +-{self.max_correction_n_m:.6g} N/m")
        return math.sqrt(v2[0]), math.sqrt(v2[1])

    def check_softening(self, model, field: str = "quadrature_common_bias_v") -> None:
        """Raise a :class:`~gyro_sim.validation.ParameterError` naming ``field`` when the common mode's softening
        leaves a plane of ``model`` without positive stiffness (the electrodes' pull-in)."""
        k_c = self.softening_n_m
        if k_c is None:
            return
        k = np.diag(model.K())
        if np.any(k - k_c <= 0.0):
            raise ParameterError(field, self.common_bias_v, f"its softening {k_c:.4g} N/m exceeds a plane's "
                                 f"stiffness {float(np.min(k)):.4g} N/m (pull-in)")

    @property
    def stiffness_per_v2_n_m_v2(self) -> float:
        """``eps A_q / g_q^3`` (N/m/V^2): the magnitude of the cross-stiffness per squared volt."""
        return self.permittivity_f_m * self.area_m2 / self.gap_m**3

    @property
    def max_correction_n_m(self) -> float:
        """The largest ``|k_q|`` (N/m): ``eps A_q V_max^2 / g_q^3``, in common mode
        ``2 eps A_q min(V_c^2, V_max^2 - V_c^2) / g_q^3`` (module docstring)."""
        if self.common_bias_v:
            vc2 = self.common_bias_v**2
            return 2.0 * self.stiffness_per_v2_n_m_v2 * min(vc2, self.voltage_limit_v**2 - vc2)
        return self.stiffness_per_v2_n_m_v2 * self.voltage_limit_v**2

    def voltage_v(self, k_q_n_m: float) -> float:
        """Signed voltage for the cross-stiffness ``k_q`` (N/m): ``sqrt(|k_q| g^3 / (eps A))`` on the pair
        ``s = -sign(k_q)`` (the sign of the returned value is ``sign(k_q)``); in common mode the higher of the
        two pair voltages, signed by ``k_q``."""
        if self.common_bias_v:
            return math.copysign(max(self.pair_voltages_v(k_q_n_m)), k_q_n_m)
        return math.copysign(math.sqrt(abs(k_q_n_m) / self.stiffness_per_v2_n_m_v2), k_q_n_m)

    def stiffness_matrix_n_m(self, voltage_v: float) -> np.ndarray:
        """The pair's 2x2 stiffness (N/m) at the signed ``voltage_v`` (V): ``-eps A V^2 / g^3 [[1, s], [s, 1]]``
        with ``s = -sign(V)`` (module docstring)."""
        if abs(voltage_v) > self.voltage_limit_v:
            raise ParameterError("quadrature_voltage_v", voltage_v, f"exceeds the limit {self.voltage_limit_v:g} V")
        k = self.stiffness_per_v2_n_m_v2 * voltage_v**2
        s = -math.copysign(1.0, voltage_v) if voltage_v else 0.0
        return -k * np.array([[1.0, s], [s, 1.0]])


def with_cross_correction(model, k_q_n_m: float, softening_n_m: float | None = None):
    """``model`` with the electrodes' correction ``k_q`` (N/m): ``k_vw + k_q`` between the planes and
    ``-|k_q|`` on each plane's electrostatic stiffness, or in common mode the constant ``-softening_n_m``
    (:attr:`QuadratureElectrodes.softening_n_m`; module docstring). The damping ``c`` is kept
    (the electrodes add none). ``k_q = 0`` with one pair at a time returns ``model``."""
    soft = abs(k_q_n_m) if softening_n_m is None else float(softening_n_m)
    if not k_q_n_m and not soft:
        return model
    ke = np.asarray(model.stiffness_electrostatic_n_m, dtype=float) - soft
    ke.setflags(write=False)
    return dataclasses.replace(model, stiffness_coupling_n_m=float(model.stiffness_coupling_n_m + k_q_n_m),
                               stiffness_electrostatic_n_m=ke)
