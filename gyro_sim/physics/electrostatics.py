r"""Electrostatic generalised forces on the beam end, per bending plane.

The state of the end body in one plane is ``x = (v_L, theta)``: beam-end
displacement towards the electrode (m) and slope (rad). The body face that
faces the electrode spans ``s in [0, 2e]`` from the beam end, so its local gap
is ``g - v_L - s theta``. Forces are per unit ``V^2`` so that callers scale by
the bias they want.

* **lumped** (paper Eq. 10-11): the whole area ``A = 2 e h`` acts at the
  centre of mass, gap ``g - v_c``, ``v_c = v_L + e theta``:
  ``F = eps A V^2 / (2 (g - v_c)^2)``, moment ``e F`` about the beam end.
* **distributed** (paper Eq. 12-13): the parallel-plate pressure
  ``eps V^2 / (2 gap(s)^2)`` integrated over the face of height ``h``.
  Integrated in closed form this gives Eq. (12)-(13); here it is integrated by
  Gauss-Legendre quadrature, which also gives the Jacobian without the
  removable ``theta -> 0`` singularity of the closed form. The integrand has
  a pole just beyond the face when the far end nears the electrode, so the
  error decays like ``rho^(-2n)`` with ``rho - 1 ~ sqrt(2 min_gap / (g - v_L))``:
  64 nodes are exact to rounding down to a far-end gap of ~2 % of g (the end
  of the traced unstable branch) and within 1e-10 at 1 %. (24 nodes, used
  before, were off by 8e-6 at 2 % and 6e-4 at 1 %.)

Both derive from the co-energy ``W = int eps h V^2 / (2 gap) ds``, so the
Jacobian ``dF/dx`` is symmetric.
"""
from __future__ import annotations

import numpy as np

from gyro_sim.physics.modes import quadrature
from gyro_sim.physics.params import DeviceParams
from gyro_sim.validation import choice

__all__ = ["MODELS", "generalized_force_per_v2", "force_jacobian_per_v2", "closed_form_distributed_per_v2", "min_gap_m"]

MODELS = ("lumped", "distributed")
_NQ = 64


def _check_model(model: str):
    choice("model", model, MODELS)


def min_gap_m(params: DeviceParams, v_l, theta):
    """Smallest gap over the body face (m): at the far end if the body tilts towards the electrode."""
    g = params.gap_m
    return np.minimum(g - v_l, g - v_l - 2 * params.eccentricity_m * np.asarray(theta))


def generalized_force_per_v2(params: DeviceParams, v_l, theta, model: str = "lumped"):
    """Generalised force ``(F, M)`` on ``(v_L, theta)`` per volt squared (N/V^2, N m/V^2).

    Broadcasts over array ``v_l``, ``theta``; returns array of shape ``(2, ...)``.
    """
    _check_model(model)
    v_l = np.asarray(v_l, dtype=float)
    theta = np.asarray(theta, dtype=float)
    eps, g, e, h = params.permittivity_f_m, params.gap_m, params.eccentricity_m, params.electrode_height_m
    if model == "lumped":
        u = g - v_l - e * theta
        F = eps * (2 * e * h) / (2 * u**2)
        return np.array([F, e * F])
    s, w = quadrature(2 * e, _NQ)
    gap = g - v_l[..., None] - s * theta[..., None]
    f = eps * h / (2 * gap**2)
    return np.array([(f * w).sum(-1), (f * s * w).sum(-1)])


def force_jacobian_per_v2(params: DeviceParams, v_l, theta, model: str = "lumped"):
    """Jacobian ``d(F, M)/d(v_L, theta)`` per volt squared, shape ``(2, 2, ...)``."""
    _check_model(model)
    v_l = np.asarray(v_l, dtype=float)
    theta = np.asarray(theta, dtype=float)
    eps, g, e, h = params.permittivity_f_m, params.gap_m, params.eccentricity_m, params.electrode_height_m
    if model == "lumped":
        u = g - v_l - e * theta
        dF = eps * (2 * e * h) / u**3
        return np.array([[dF, e * dF], [e * dF, e * e * dF]])
    s, w = quadrature(2 * e, _NQ)
    gap = g - v_l[..., None] - s * theta[..., None]
    d = eps * h / gap**3 * w
    j00 = d.sum(-1)
    j01 = (d * s).sum(-1)
    j11 = (d * s * s).sum(-1)
    return np.array([[j00, j01], [j01, j11]])


def closed_form_distributed_per_v2(params: DeviceParams, v_l: float, theta: float):
    """Paper Eq. (12)-(13) right-hand sides per V^2 (for testing the quadrature)."""
    eps, g, e, h = params.permittivity_f_m, params.gap_m, params.eccentricity_m, params.electrode_height_m
    u = g - v_l
    F = eps * e * h / ((u - 2 * e * theta) * u)
    M = eps * h / (2 * theta**2) * (np.log((u - 2 * e * theta) / u) + 2 * e * theta / (u - 2 * e * theta))
    return np.array([F, M])
