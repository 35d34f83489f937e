r"""The beam's cross-section: a parallelogram from a skewed etch, its moments, and the quadrature it causes.

Section
-------
The nominal section is the rectangle ``a x b`` (``a`` along y, the sense direction; ``b`` along z,
the drive direction). A deep etch that leans by the shear angle ``delta``
(:attr:`~gyro_sim.physics.params.DeviceParams.cross_section_skew_rad`) keeps the faces normal to z
flat and tilts the side faces by ``delta`` from z towards y: the section becomes the parallelogram

.. math::  (0, 0),\ (a, 0),\ (a + s, b),\ (s, b), \qquad s = b \tan\delta \quad (y, z),

of the same area ``a b`` (the mass per length is unchanged). With the shear map
``y = u + z \tan\delta`` (``u in [0, a]``, ``z in [0, b]``, unit Jacobian) and the centroid
``(y_c, z_c) = ((a + s)/2, b/2)``,

.. math::

    I_{zz} = \int (z - z_c)^2 dA = \frac{a b^3}{12}, \qquad
    I_{yy} = \int (y - y_c)^2 dA = \frac{b a^3}{12} + \frac{a b s^2}{12}, \qquad
    I_{vw} = \int (y - y_c)(z - z_c)\, dA = \frac{a b^2 s}{12},

(the last two from ``y - y_c = (u - a/2) + \tan\delta (z - b/2)``; the cross term of ``I_vw``
integrates to zero over ``u``). For a square section ``I_vw / I = tan(delta)``.
:func:`section_moments` gives them in closed form; the tests check them against a direct
numerical integration over the polygon.

Elastic cross-stiffness
-----------------------
A section element at distance ``(y, z)`` from the centroid strains by
``epsilon = -(y v'' + z w'')`` when the beam bends by ``v`` (y, sense) and ``w`` (z, drive), so
the strain energy per length is ``E/2 int epsilon^2 dA = E/2 (I_yy v''^2 + 2 I_vw v'' w'' +
I_zz w''^2)``. With ``v = phi(x) p`` and ``w = psi(x) q`` (the Galerkin modes of
:mod:`gyro_sim.physics.dynamics`, normalised to unit centre-of-mass displacement) the stiffness
matrix of ``(q, p)`` gets the symmetric off-diagonal

.. math::  k_{vw} = E I_{vw} \int_0^L \phi'' \psi''\, dx ,

the elastic coupling of the two bending planes (:func:`cross_stiffness_n_m`). The model keeps
the diagonal as it is (``I`` in both planes): the sense plane's ``I_yy`` grows by
``tan^2(delta)`` relative, 3e-8 at 0.01 deg and at most 1e-4 at the allowed ``|delta| <= 0.01``
(:data:`~gyro_sim.physics.params.MAX_CROSS_SECTION_SKEW_RAD`), neglected. So is the section's
rotary inertia product ``rho I_vw`` (a mass coupling ``rho I_vw int phi' psi'``, ``~3e-5`` of the
elastic one here, the ratio of the section's rotary inertia to the modal mass).

Quadrature
----------
The drive oscillates as ``q = a_d cos(w t + phi_q)``. The sense row of the equations of motion
then carries the Coriolis force ``+2 gamma_c Omega q'`` (in phase with the drive *velocity*) and
the quadrature force ``-k_vw q`` (in phase with the drive *displacement*). As phasors against the
Coriolis force per unit rate, ``2 gamma_c w a_d i e^{i phi_q}``, the sense force is

.. math::  2 \gamma_c w a_d\, i e^{i\phi_q} \left(\Omega + i \Omega_q\right), \qquad
           \Omega_q = \frac{k_{vw}}{2 \gamma_c w},

so the quadrature acts like a rate ``Omega_q`` in the channel in phase with the drive
displacement. With the demodulator's convention (I = SF Re, Q = -SF Im of the reference-rotated
baseband, :mod:`gyro_sim.emulator.readout`) the quadrature channel reads ``-Omega_q``
(:func:`quadrature_rate_equivalent_rad_s`). Even ``delta = 1e-5`` rad gives about 1 rad/s for the
Table-1 device; 0.01 deg gives ~17 rad/s (~1000 deg/s).
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["section_polygon", "section_moments", "cross_stiffness_n_m", "quadrature_rate_equivalent_rad_s"]


def section_polygon(width_m: float, thickness_m: float, skew_rad: float) -> np.ndarray:
    """Vertices ``(y, z)`` (m) of the skewed section, counter-clockwise, shape ``(4, 2)``."""
    s = thickness_m * math.tan(skew_rad)
    return np.array([[0.0, 0.0], [width_m, 0.0], [width_m + s, thickness_m], [s, thickness_m]])


def section_moments(width_m: float, thickness_m: float, skew_rad: float) -> dict:
    """Closed-form centroidal moments of the parallelogram section (m^4; see the module docstring).

    Returns
    -------
    dict
        ``area_m2``, ``i_zz_m4`` (about the y axis, drive bending), ``i_yy_m4`` (about z, sense
        bending) and ``i_vw_m4`` (the product of area).

    Examples
    --------
    >>> m = section_moments(5e-6, 5e-6, 1e-4)
    >>> round(m["i_vw_m4"] / m["i_zz_m4"], 12)  # tan(delta) for a square section
    0.0001
    """
    a, b = float(width_m), float(thickness_m)
    s = b * math.tan(skew_rad)
    return {"area_m2": a * b, "i_zz_m4": a * b**3 / 12.0, "i_yy_m4": b * a**3 / 12.0 + a * b * s**2 / 12.0,
            "i_vw_m4": a * b**2 * s / 12.0}


def cross_stiffness_n_m(youngs_modulus_pa: float, i_vw_m4: float, weights, phi2, psi2) -> float:
    """``k_vw = E I_vw int phi'' psi'' dx`` (N/m) from quadrature ``weights`` and the curvatures at its nodes."""
    return float(youngs_modulus_pa * i_vw_m4 * np.sum(np.asarray(weights) * np.asarray(phi2) * np.asarray(psi2)))


def quadrature_rate_equivalent_rad_s(cross_stiffness: float, coriolis_kg: float, drive_frequency_rad_s: float) -> float:
    """What the quadrature channel reads (rad/s): ``-Omega_q = -k_vw / (2 gamma_c w)`` (module docstring)."""
    return -float(cross_stiffness) / (2.0 * float(coriolis_kg) * float(drive_frequency_rad_s))
