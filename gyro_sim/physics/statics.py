r"""Static deflection and pull-in of the spinning, electrostatically biased device.

Static boundary-value problem (paper Eq. 8-13, corrected per PHYSICS-NOTES),
for one bending plane with deflection ``v(x)``:

.. math::

    EI v'''' - T v'' - m \Omega^2 v = 0, \qquad T = J_b \Omega^2,
    \qquad v(0) = v'(0) = 0,

    EI v'''(L) - T v'(L) + M \Omega^2 v_c + F_1 = 0,

    EI v''(L) - e M \Omega^2 v_c - j_{cf} \Omega^2 v'(L) - F_2 = 0,

with ``v_c = v(L) + e v'(L)``, ``J_b = rho I`` the section rotary inertia per
length (its spin acts like an axial tension, from the kinetic energy term
``-J_b Omega^2 v'^2 / 2``), ``j_cf = J22 - J11`` in the sense plane (``J33 -
J11`` in the drive plane) from the end body's rotational kinetic energy, and
``(F_1, F_2)`` the electrostatic force and moment about the beam end
(:mod:`gyro_sim.physics.electrostatics`). The second BC is the paper's Eq. (11); in
the first, the paper prints ``J33`` where the beam's own ``J`` belongs.

**Exact reduction.** The field equation is linear with constant coefficients,
so with the first-order state ``y = (v, v', v'', v''')`` and ``y(0) = (0, 0,
c_1, c_2)``, ``y(L) = expm(A L) y(0)`` is exact for any ``Omega``. Eliminating
``c`` expresses the beam-end shear and moment linearly in the tip unknowns
``x = (v_L, theta)``: the BCs become ``S(Omega) x = V^2 f(x)`` with the 2x2
tip stiffness ``S``. The BVP is thus solved exactly by two nonlinear algebraic
equations (the tests check it against :func:`scipy.integrate.solve_bvp`).

**Continuation.** Along the equilibrium curve the far-end deflection
``delta = v_L + 2 e theta`` increases monotonically through the fold, so it is
the continuation parameter: for each ``delta`` the two equations are solved
for ``v_L`` and ``V^2`` (``V^2`` enters linearly). The pull-in voltage is the
maximum of ``V(delta)``; the branch below it is stable, the one above
unstable (checked against the sign of the tangent stiffness ``S - V^2 df/dx``).
With the lumped model, ``f`` is parallel to ``(1, e)`` and the problem is the
parallel-plate one exactly: ``V_pi = sqrt(8 k_c g^3 / (27 eps A))`` with
``k_c`` the stiffness at the centre of mass.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.linalg import expm

from gyro_sim.physics.electrostatics import _check_model, force_jacobian_per_v2, generalized_force_per_v2
from gyro_sim.physics.params import DeviceParams
from gyro_sim.physics.roots import brentq, minimize_bounded  # scipy.optimize's, bit for bit, without its import
from gyro_sim.validation import ParameterError, PullInError

__all__ = [
    "centrifugal_body_inertia",
    "beam_matrix",
    "tip_stiffness",
    "stiffness_at_com",
    "tangent_stiffness",
    "StaticState",
    "StaticBranch",
    "solve_at_far_deflection",
    "trace_branch",
    "pull_in",
    "equilibrium",
    "beam_profile",
]


def centrifugal_body_inertia(params: DeviceParams, plane: str) -> float:
    """``j_cf`` (kg m^2): ``J22 - J11`` for the sense plane, ``J33 - J11`` for drive."""
    if plane == "sense":
        return params.j22_kg_m2 - params.j11_kg_m2
    if plane == "drive":
        return params.j33_kg_m2 - params.j11_kg_m2
    raise ValueError(f"plane={plane!r}: must be 'sense' or 'drive'")


def beam_matrix(params: DeviceParams, omega_rad_s: float, beam_rotary_inertia: bool = True) -> np.ndarray:
    """First-order system matrix ``A`` of ``y' = A y``, ``y = (v, v', v'', v''')``."""
    EI = params.bending_stiffness_n_m2
    m = params.beam_mass_per_length_kg_m
    T = (params.beam_rotary_inertia_kg_m if beam_rotary_inertia else 0.0) * omega_rad_s**2
    A = np.zeros((4, 4))
    A[0, 1] = A[1, 2] = A[2, 3] = 1.0
    A[3, 0] = m * omega_rad_s**2 / EI
    A[3, 2] = T / EI
    return A


@lru_cache(maxsize=512)
def _tip_stiffness_cached(params: DeviceParams, plane: str, omega: float, bri: bool):
    EI = params.bending_stiffness_n_m2
    L, e, M = params.beam_length_m, params.eccentricity_m, params.body_mass_kg
    T = (params.beam_rotary_inertia_kg_m if bri else 0.0) * omega**2
    jcf = centrifugal_body_inertia(params, plane)
    Phi = expm(beam_matrix(params, omega, bri) * L)
    # (v''_L, v'''_L) = Q (v_L, theta)
    Q = Phi[2:4, 2:4] @ np.linalg.inv(Phi[0:2, 2:4])
    w2 = omega**2
    S = np.array(
        [
            [-(EI * Q[1, 0] + M * w2), -(EI * Q[1, 1] - T + M * w2 * e)],
            [EI * Q[0, 0] - e * M * w2, EI * Q[0, 1] - e * e * M * w2 - jcf * w2],
        ]
    )
    S.setflags(write=False)
    return S


def tip_stiffness(
    params: DeviceParams, plane: str = "sense", omega_rad_s: float = 0.0, beam_rotary_inertia: bool = True
) -> np.ndarray:
    """Tip stiffness ``S`` (2x2): generalised restoring force on ``(v_L, theta)``, spin included.

    ``S x`` is the electrostatic force and moment that hold the beam end at
    ``x = (v_L, theta)``. At ``Omega = 0`` it is the symmetric cantilever tip
    stiffness ``(EI/L^3) [[12, -6L], [-6L, 4L^2]]``; spin softens it by
    ``O(Omega^2 / omega_1^2)``.
    """
    return _tip_stiffness_cached(params, plane, float(omega_rad_s), bool(beam_rotary_inertia))


def stiffness_at_com(
    params: DeviceParams, plane: str = "sense", omega_rad_s: float = 0.0, beam_rotary_inertia: bool = True
) -> float:
    """Stiffness (N/m) seen by a force at the centre of mass: ``1 / (d^T S^-1 d)``, ``d = (1, e)``."""
    S = tip_stiffness(params, plane, omega_rad_s, beam_rotary_inertia)
    d = np.array([1.0, params.eccentricity_m])
    return float(1.0 / (d @ np.linalg.solve(S, d)))


@dataclass(frozen=True)
class StaticState:
    """Static equilibrium of one plane.

    Attributes
    ----------
    v_dc_v : float
        Bias voltage (V) (the rms-equivalent if the mean of an AC drive is included).
    beam_end_m, theta_rad : float
        ``v(L)`` and ``v'(L)``.
    com_m, far_end_m : float
        Deflection of the body's centre of mass ``v_L + e theta`` and of its far end ``v_L + 2 e theta``.
    pull_in_v : float
        Pull-in voltage of this configuration (V).
    """

    v_dc_v: float
    beam_end_m: float
    theta_rad: float
    com_m: float
    far_end_m: float
    pull_in_v: float
    model: str
    plane: str
    omega_rad_s: float

    @property
    def x(self) -> np.ndarray:
        return np.array([self.beam_end_m, self.theta_rad])

    @property
    def pull_in_margin(self) -> float:
        """``1 - V / V_pi`` (dimensionless)."""
        return 1.0 - self.v_dc_v / self.pull_in_v


def solve_at_far_deflection(
    params: DeviceParams,
    delta_m,
    model: str = "lumped",
    plane: str = "sense",
    omega_rad_s: float = 0.0,
    beam_rotary_inertia: bool = True,
):
    """Equilibria with far-end deflection ``delta_m`` (array): returns ``v_L, theta, V^2``.

    Vectorised Newton iteration on the scalar compatibility equation
    ``(S x)_1 f_2(x) - (S x)_2 f_1(x) = 0`` in ``v_L``, started from the exact
    lumped solution; converged to ``1e-13`` relative.
    """
    _check_model(model)
    delta = np.atleast_1d(np.asarray(delta_m, dtype=float))
    S = tip_stiffness(params, plane, omega_rad_s, beam_rotary_inertia)
    e = params.eccentricity_m
    # lumped: (S x)_2 = e (S x)_1, with x = (vL, (delta - vL)/(2e)) -> linear in vL
    r = S[1] - e * S[0]  # r . x = 0
    # r0 vL + r1 (delta - vL)/(2e) = 0
    vl = -(r[1] / (2 * e)) * delta / (r[0] - r[1] / (2 * e))
    dx = np.array([1.0, -1.0 / (2 * e)])
    if model == "distributed":
        for _ in range(60):
            th = (delta - vl) / (2 * e)
            x = np.array([vl, th])
            Sx = S @ x
            f = generalized_force_per_v2(params, vl, th, model)
            Jf = force_jacobian_per_v2(params, vl, th, model)
            hval = Sx[0] * f[1] - Sx[1] * f[0]
            dSx = S @ dx
            df = np.einsum("ij...,j->i...", Jf, dx)
            dh = dSx[0] * f[1] + Sx[0] * df[1] - dSx[1] * f[0] - Sx[1] * df[0]
            step = hval / dh
            vl = vl - step
            if np.all(np.abs(step) <= 1e-13 * np.maximum(np.abs(vl), 1e-12)):
                break
    th = (delta - vl) / (2 * e)
    x = np.array([vl, th])
    f = generalized_force_per_v2(params, vl, th, model)
    v2 = (S @ x)[0] / f[0]
    return vl, th, v2


@dataclass(frozen=True)
class StaticBranch:
    """Equilibrium curve of one plane, both branches, sampled by far-end deflection."""

    v_dc_v: np.ndarray
    far_end_m: np.ndarray
    com_m: np.ndarray
    beam_end_m: np.ndarray
    theta_rad: np.ndarray
    stable: np.ndarray
    pull_in_v: float
    pull_in_far_end_m: float
    pull_in_com_m: float
    model: str
    plane: str
    omega_rad_s: float

    def as_dict(self) -> dict:
        return {
            "model": self.model,
            "plane": self.plane,
            "omega_rad_s": self.omega_rad_s,
            "pull_in_v": self.pull_in_v,
            "pull_in_far_end_m": self.pull_in_far_end_m,
            "pull_in_com_m": self.pull_in_com_m,
            "v_dc_v": self.v_dc_v.tolist(),
            "far_end_m": self.far_end_m.tolist(),
            "com_m": self.com_m.tolist(),
            "beam_end_m": self.beam_end_m.tolist(),
            "stable": self.stable.tolist(),
        }


@lru_cache(maxsize=256)
def _pull_in_cached(params, model, plane, omega, bri):
    g = params.gap_m
    grid = np.linspace(1e-3, 0.98, 98) * g
    _, _, v2 = solve_at_far_deflection(params, grid, model, plane, omega, bri)
    k = int(np.argmax(v2))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
    d = float(minimize_bounded(  # = scipy.optimize.minimize_scalar(method="bounded").x, bit for bit
        lambda d: -solve_at_far_deflection(params, d, model, plane, omega, bri)[2][0], (lo, hi), xatol=1e-13 * g))
    vl, th, v2 = solve_at_far_deflection(params, d, model, plane, omega, bri)
    return float(np.sqrt(v2[0])), d, float(vl[0] + params.eccentricity_m * th[0])


#: first root of cos a cosh a = 1 (clamped-clamped beam)
_CLAMPED_CLAMPED_BETA_L = 4.730040744862704


def _check_spin(params: DeviceParams, plane: str, omega: float, bri: bool) -> None:
    """Raise if the spin alone destabilises the unbiased beam (no stable equilibrium at any V).

    The undeflected state is stable iff the condensed tip stiffness ``S`` is positive
    definite and the beam with both ends held (clamped-clamped, the interior of the
    condensation) is stable: ``m Omega^2 < (4.730 / L)^4 EI`` suffices, tension only
    stiffens it.
    """
    EI, m, L = params.bending_stiffness_n_m2, params.beam_mass_per_length_kg_m, params.beam_length_m
    ok = m * omega**2 < (_CLAMPED_CLAMPED_BETA_L / L) ** 4 * EI
    if ok:
        D = np.diag([1.0, L])  # uniform units; definiteness is unchanged
        ok = bool(np.linalg.eigvalsh(D @ tip_stiffness(params, plane, omega, bri) @ D)[0] > 0)
    if not ok:
        raise ParameterError(
            "omega_rad_s", omega, f"spin softening exceeds the bending stiffness ({plane} plane): no stable equilibrium"
        )


def pull_in(
    params: DeviceParams,
    model: str = "lumped",
    plane: str = "sense",
    omega_rad_s: float = 0.0,
    beam_rotary_inertia: bool = True,
):
    """Pull-in voltage (V), far-end and centre-of-mass deflection at pull-in (m).

    Returns
    -------
    v_pull_in_v, delta_far_m, delta_com_m : float
        The fold of the static branch (Fig. 2): bias voltage (V), deflection of the
        beam's far end and of the body's centre of mass (m).

    Examples
    --------
    >>> from gyro_sim.physics.params import DeviceParams
    >>> p = DeviceParams()
    >>> v_pi, delta_far_m, delta_com_m = pull_in(p)
    >>> round(v_pi, 2)
    27.93
    >>> round(delta_com_m / p.gap_m, 3)  # a rigid parallel plate pulls in at a third of the gap
    0.333

    Raises
    ------
    ParameterError
        If ``omega_rad_s`` is so high that centrifugal softening alone destabilises the beam.
    """
    _check_model(model)
    _check_spin(params, plane, float(omega_rad_s), bool(beam_rotary_inertia))
    return _pull_in_cached(params, model, plane, float(omega_rad_s), bool(beam_rotary_inertia))


def trace_branch(
    params: DeviceParams,
    model: str = "lumped",
    plane: str = "sense",
    omega_rad_s: float = 0.0,
    n_points: int = 300,
    beam_rotary_inertia: bool = True,
    max_far_end_fraction: float = 0.98,
) -> StaticBranch:
    """Stable and unstable equilibrium branches, continued in far-end deflection up to near contact."""
    v_pi, d_pi, c_pi = pull_in(params, model, plane, omega_rad_s, beam_rotary_inertia)
    g = params.gap_m
    n1 = n_points // 2
    d = np.concatenate([np.linspace(0.0, d_pi, n1), np.linspace(d_pi, max_far_end_fraction * g, n_points - n1 + 1)[1:]])
    vl, th, v2 = solve_at_far_deflection(params, d, model, plane, omega_rad_s, beam_rotary_inertia)
    v2 = np.maximum(v2, 0.0)
    e = params.eccentricity_m
    return StaticBranch(
        v_dc_v=np.sqrt(v2),
        far_end_m=d,
        com_m=vl + e * th,
        beam_end_m=vl,
        theta_rad=th,
        stable=d <= d_pi,
        pull_in_v=v_pi,
        pull_in_far_end_m=d_pi,
        pull_in_com_m=c_pi,
        model=model,
        plane=plane,
        omega_rad_s=float(omega_rad_s),
    )


def tangent_stiffness(params: DeviceParams, state: StaticState, beam_rotary_inertia: bool = True) -> np.ndarray:
    """``S - V^2 df/dx`` at an equilibrium: positive definite exactly on the stable branch."""
    S = tip_stiffness(params, state.plane, state.omega_rad_s, beam_rotary_inertia)
    J = force_jacobian_per_v2(params, state.beam_end_m, state.theta_rad, state.model)
    return S - state.v_dc_v**2 * J


@lru_cache(maxsize=1024)
def _equilibrium_cached(params, v_dc, model, plane, omega, bri):
    v_pi, d_pi, _ = pull_in(params, model, plane, omega, bri)
    if v_dc >= v_pi:
        err = PullInError("v_dc_v", v_dc, f"at or beyond pull-in ({v_pi:.4f} V, {model} model, {plane} plane)")
        err.plane = plane  # which electrode's bias (callers with per-plane biases name theirs)
        raise err
    e = params.eccentricity_m
    if v_dc == 0.0:
        d = 0.0
    else:
        fun = lambda dd: solve_at_far_deflection(params, dd, model, plane, omega, bri)[2][0] - v_dc**2
        d = brentq(fun, 0.0, d_pi, xtol=1e-16, rtol=1e-14)
    vl, th, _ = solve_at_far_deflection(params, d, model, plane, omega, bri)
    vl, th = float(vl[0]), float(th[0])
    return StaticState(v_dc, vl, th, vl + e * th, vl + 2 * e * th, v_pi, model, plane, omega)


def equilibrium(
    params: DeviceParams,
    v_dc_v: float,
    model: str = "lumped",
    plane: str = "sense",
    omega_rad_s: float = 0.0,
    beam_rotary_inertia: bool = True,
) -> StaticState:
    """Stable static equilibrium at bias ``v_dc_v`` (V).

    Raises
    ------
    PullInError
        If ``v_dc_v`` is at or beyond the pull-in voltage.
    """
    _check_model(model)
    v = float(v_dc_v)
    if not np.isfinite(v) or v < 0:
        raise ParameterError("v_dc_v", v_dc_v, "must be finite and >= 0")
    return _equilibrium_cached(params, v, model, plane, float(omega_rad_s), bool(beam_rotary_inertia))


def beam_profile(params: DeviceParams, state: StaticState, x_m, beam_rotary_inertia: bool = True) -> np.ndarray:
    """``(v, v', v'', v''')`` along the beam at ``x_m`` for an equilibrium (exact solution)."""
    A = beam_matrix(params, state.omega_rad_s, beam_rotary_inertia)
    L = params.beam_length_m
    Phi = expm(A * L)
    c = np.linalg.solve(Phi[0:2, 2:4], state.x)
    y0 = np.array([0.0, 0.0, c[0], c[1]])
    return np.array([expm(A * xi) @ y0 for xi in np.atleast_1d(x_m)]).T
