r"""The device's operating point at any temperature and quasi-static acceleration, cheaply and exactly.

The emulator rebuilds its period maps whenever the device temperature or the quasi-static
acceleration moves the operating point (:mod:`gyro_sim.emulator.environment`). An exact model
(:func:`gyro_sim.physics.dynamics.build_model` on :meth:`DeviceParams.at_temperature
<gyro_sim.physics.params.DeviceParams.at_temperature>`, with the physical damping when configured)
costs tens of milliseconds: the mode shapes, the static equilibrium and the damping are solved
again. This module gives the same model in microseconds.

Temperature
-----------
Every model quantity is an analytic function of the temperature ``T`` (linear laws for ``E`` and
the lengths; the static equilibrium, a smooth function of the effective bias ``V^2 / (E L ...)``
far from pull-in; Sutherland's viscosity for the gas damping). On windows of ``2 W = 200`` K
(centred on the device's reference temperature, then every 200 K) the exact models at
``n = 16`` Chebyshev nodes ``T_j = T_c + W cos((2 j + 1) pi / 2n)`` are interpolated
(barycentric formula). The error of Chebyshev interpolation of a function analytic in the Bernstein
ellipse of parameter ``rho`` is ``O(rho^-n)``: with the nearest singularity at distance ``d W`` from
the centre, ``rho = d + sqrt(d^2 - 1)``. Pull-in (``1 + TCE dT ~ (V_dc / V_pi)^2``, ~14 000 K away)
gives ``rho ~ 290``: rounding. The physical damping's Sutherland pole at ``T = -S = -110 K`` and the
mean free path's ``sqrt(T)`` give ``d ~ 3``, ``rho ~ 5.8``: ``5.8^-16 ~ 6e-13`` relative at worst
(the tests compare against exact models at random temperatures).

Quasi-static acceleration
-------------------------
A specific force ``A = (A_d, A_s)`` along the drive and sense planes loads the modes with
``f = -b A`` (``b`` the inertial coupling, :attr:`~gyro_sim.physics.dynamics.GyroModel.inertial_coupling_kg`).
The static point moves, in the linear model, by ``dx = K_0^-1 f`` (the full 2x2 tangent stiffness at
the operating point, electrostatic softening included), the beam end of plane ``i`` along its mode
shape by ``dx_i (phi_i(L), phi_i'(L))``. The electrostatic stiffness ``-V_i^2 t_i^T J(x_i + dx_i) t_i``,
the drive force per volt ``2 V_dc t_d^T f(x_d + dx_d)`` and the damping ``c_i = omega_i M_i / Q_i`` are
then evaluated exactly at the shifted point. The shift is the tangent (first-order) one; its
second order, ``~ (dx / g)^2`` of the electrostatic stiffness, is ~1e-9 at 1 g here. Not modelled:
the gap's effect on the physical damping under a g-load (the squeeze film's ``c ~ g^-3`` changes by
``3 dx / g``, 3e-4 at 1 g) and an axial acceleration's geometric stiffness (``M A / L``, ~5e-7 of ``k``
per g).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from gyro_sim.physics.dynamics import DRIVE, SENSE
from gyro_sim.physics.electrostatics import force_jacobian_per_v2, generalized_force_per_v2

__all__ = ["OperatingPointTable", "accelerated_model"]

#: packed scalars: slices of the interpolated vector
_LAYOUT = {"mass": slice(0, 2), "kb": slice(2, 4), "ke": slice(4, 6), "cf": slice(6, 8), "q": slice(8, 10),
           "coriolis": slice(10, 11), "euler": slice(11, 13), "fpv": slice(13, 14), "xs": slice(14, 16),
           "kvw": slice(16, 17), "inertial": slice(17, 19), "tips": slice(19, 23), "shape_tips": slice(23, 27)}
_N = 27


def _pack(m) -> np.ndarray:
    v = np.empty(_N)
    v[_LAYOUT["mass"]] = m.mass_kg
    v[_LAYOUT["kb"]] = m.stiffness_bending_n_m
    v[_LAYOUT["ke"]] = m.stiffness_electrostatic_n_m
    v[_LAYOUT["cf"]] = m.centrifugal_kg
    v[_LAYOUT["q"]] = (m.op.q_drive, m.op.q_sense)
    v[_LAYOUT["coriolis"]] = m.coriolis_kg
    v[_LAYOUT["euler"]] = (m.euler_kg[0, 1], m.euler_kg[1, 0])
    v[_LAYOUT["fpv"]] = m.drive_force_per_vac_n_v
    v[_LAYOUT["xs"]] = m.static_offset_m
    v[_LAYOUT["kvw"]] = m.stiffness_coupling_n_m
    v[_LAYOUT["inertial"]] = m.inertial_coupling_kg
    v[_LAYOUT["tips"]] = (m.statics[DRIVE].beam_end_m, m.statics[DRIVE].theta_rad,
                          m.statics[SENSE].beam_end_m, m.statics[SENSE].theta_rad)
    v[_LAYOUT["shape_tips"]] = np.concatenate([m.shapes[DRIVE].tip, m.shapes[SENSE].tip])
    return v


class OperatingPointTable:
    """Models of one device at any temperature and quasi-static acceleration (module docstring).

    Parameters
    ----------
    exact_model : callable
        ``exact_model(temperature_k) -> GyroModel``: the exact model of the device at that temperature
        at its electrical operating point (bias, V_AC, damping model), as the emulator builds it.
    reference_temperature_k : float
        Centre of the first window (K).
    """

    #: half width of a window (K) and Chebyshev nodes per window
    HALF_WIDTH_K = 100.0
    NODES = 16

    def __init__(self, exact_model, reference_temperature_k: float):
        self._exact = exact_model
        self.t_ref = float(reference_temperature_k)
        self._windows: dict[int, tuple] = {}

    def _window(self, T: float):
        k = int(math.floor((T - self.t_ref) / (2 * self.HALF_WIDTH_K) + 0.5))
        got = self._windows.get(k)
        if got is None:
            tc = self.t_ref + 2 * self.HALF_WIDTH_K * k
            n = self.NODES
            x = np.cos((2 * np.arange(n) + 1) * np.pi / (2 * n))  # Chebyshev points of the first kind
            nodes = tc + self.HALF_WIDTH_K * x
            models = [self._exact(float(t)) for t in nodes]
            vals = np.array([_pack(m) for m in models])
            wts = (-1.0) ** np.arange(n) * np.sin((2 * np.arange(n) + 1) * np.pi / (2 * n))  # barycentric weights
            got = self._windows[k] = (nodes, vals, wts, models)
        return got

    def scalars(self, temperature_k: float) -> tuple:
        """The packed model quantities at ``temperature_k`` and the nearest node's exact model."""
        T = float(temperature_k)
        nodes, vals, wts, models = self._window(T)
        d = T - nodes
        hit = np.nonzero(d == 0.0)[0]
        near = models[int(np.argmin(np.abs(d)))]
        if len(hit):
            return vals[hit[0]].copy(), near
        c = wts / d
        return (c @ vals) / c.sum(), near

    def model(self, temperature_k: float, accel_planes_m_s2=(0.0, 0.0)):
        """The :class:`~gyro_sim.physics.dynamics.GyroModel` at ``temperature_k`` (K) under the specific force
        ``(A_drive, A_sense)`` (m/s^2) along the two planes.

        Its ``statics`` and ``shapes`` are the nearest node's (for reporting); every quantity the
        dynamics use is at ``(T, A)``.
        """
        T = float(temperature_k)
        v, near = self.scalars(T)
        L = _LAYOUT
        params = near.params if near.params.reference_temperature_k == T else near.params.at_temperature(T)
        q = v[L["q"]]
        euler = np.array([[0.0, v[L["euler"]][0]], [v[L["euler"]][1], 0.0]])
        arrs = dict(mass_kg=v[L["mass"]], stiffness_bending_n_m=v[L["kb"]], stiffness_electrostatic_n_m=v[L["ke"]],
                    centrifugal_kg=v[L["cf"]], euler_kg=euler, static_offset_m=v[L["xs"]],
                    inertial_coupling_kg=v[L["inertial"]])
        k_total = arrs["stiffness_bending_n_m"] + arrs["stiffness_electrostatic_n_m"]
        arrs["damping_n_s_m"] = np.sqrt(k_total / arrs["mass_kg"]) * arrs["mass_kg"] / q  # c = omega M / Q
        m = dataclasses.replace(near, params=params, op=near.op.replace(q_drive=float(q[0]), q_sense=float(q[1])),
                                coriolis_kg=float(v[L["coriolis"]][0]), drive_force_per_vac_n_v=float(v[L["fpv"]][0]),
                                stiffness_coupling_n_m=float(v[L["kvw"]][0]), **arrs)
        self._last = (T, v)
        return accelerated_model(m, accel_planes_m_s2, v[L["tips"]].reshape(2, 2), v[L["shape_tips"]].reshape(2, 2))

    def accelerate(self, model, temperature_k: float, accel_planes_m_s2):
        """``model`` (this table's at ``temperature_k``, from :meth:`model`) under the specific force
        ``(A_drive, A_sense)``: :func:`accelerated_model` with the interpolated static tips."""
        T = float(temperature_k)
        v = self._last[1] if getattr(self, "_last", (None,))[0] == T else self.scalars(T)[0]
        L = _LAYOUT
        return accelerated_model(model, accel_planes_m_s2, v[L["tips"]].reshape(2, 2), v[L["shape_tips"]].reshape(2, 2))


def accelerated_model(model, accel_planes_m_s2, tips=None, shape_tips=None):
    """``model`` under the quasi-static specific force ``(A_drive, A_sense)`` (m/s^2): the static point
    shifted by ``K_0^-1 (-b A)`` and the electrostatic stiffness, drive force per volt and damping
    there (module docstring). ``tips (2, 2)``: each plane's static ``(v_L, theta)``; ``shape_tips (2, 2)``:
    ``(phi(L), phi'(L))``; default the model's own statics and shapes. ``A = 0`` returns ``model``.
    """
    a = np.asarray(accel_planes_m_s2, dtype=float)
    if not np.any(a):
        return model
    if tips is None:
        tips = np.array([[st.beam_end_m, st.theta_rad] for st in model.statics])
    if shape_tips is None:
        shape_tips = np.array([sh.tip for sh in model.shapes])
    params, op = model.params, model.op
    kb, ke = model.stiffness_bending_n_m, model.stiffness_electrostatic_n_m.copy()
    kvw = model.stiffness_coupling_n_m
    K0 = np.array([[kb[0] + ke[0], kvw], [kvw, kb[1] + ke[1]]])
    dx = np.linalg.solve(K0, -model.inertial_coupling_kg * a)
    tips = tips + dx[:, None] * shape_tips
    bias_v2 = (op.drive_bias_v2, op.v_dc_sense_v**2)
    for i in range(2):
        Jf = force_jacobian_per_v2(params, tips[i, 0], tips[i, 1], op.model)
        ke[i] = -bias_v2[i] * float(shape_tips[i] @ Jf @ shape_tips[i])
    f_hat = generalized_force_per_v2(params, tips[0, 0], tips[0, 1], op.model)
    q = np.array([op.q_drive, op.q_sense])
    wn = np.sqrt((kb + ke) / model.mass_kg)
    arrs = dict(stiffness_electrostatic_n_m=ke, static_offset_m=model.static_offset_m + dx,
                damping_n_s_m=wn * model.mass_kg / q)
    for arr in arrs.values():
        arr.setflags(write=False)
    return dataclasses.replace(model, drive_force_per_vac_n_v=2.0 * op.v_dc_drive_v * float(shape_tips[0] @ f_hat),
                               **arrs)
