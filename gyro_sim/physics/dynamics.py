r"""Linearised 2-DOF drive/sense dynamics (Galerkin projection, one mode per plane).

Derivation (our own, from the energies of paper Eq. 1-3; see PHYSICS-NOTES)
--------------------------------------------------------------------------
The base frame spins at ``Omega`` about the beam axis x. Drive is bending in
z (``w = w_s + psi(x) q(t)``), sense is bending in y (``v = v_s + phi(x)
p(t)``); both shapes are normalised to unit centre-of-mass displacement, so
``q`` and ``p`` are centre-of-mass displacements (m). A beam element moves
with velocity ``(v' - Omega w, w' + Omega v)``; the body's centre of mass moves
like a point mass ``M`` at ``v_c = v(L) + e v'(L)``; the body rotates by
``theta_z = v'(L)``, ``theta_y = -w'(L)`` (rotation-vector parametrisation)
and has principal inertias ``J11, J22, J33``. Its angular velocity in body
axes is, to second order,

.. math::

    \omega_1 = \Omega (1 - (v'^2 + w'^2)/2) - (v' \dot w' - w' \dot v')/2,
    \quad \omega_2 = -\dot w' - \Omega v', \quad \omega_3 = \dot v' - \Omega w'.

Beam sections (``J_b = rho I`` about y and z, ``2 J_b`` about x) follow the
same formula. The kinetic energy is then the quadratic form
``T = 1/2 xd' M xd + Omega xd' N x + 1/2 Omega^2 x' S x`` and Lagrange's
equations give, with ``x = (q, p)`` (index 0 drive, 1 sense),

.. math::

    M \ddot x + (C + \Omega (N - N^T)) \dot x
    + (K_b + K_e - \Omega^2 S + \dot\Omega N) x = F(t),

with

* modal mass ``M_i = int m phi^2 + J_b int phi'^2 + M phi_c^2 + J phi'(L)^2``
  (``J = J33`` sense, ``J22`` drive),
* bending stiffness ``K_b = EI int phi''^2``, and between the planes the elastic cross-stiffness
  ``k_vw = E I_vw int phi'' psi''`` of a skewed cross-section (product of area ``I_vw``;
  :mod:`gyro_sim.physics.cross_section`: the off-diagonal of a full 2x2 ``K``, the source of
  quadrature; 0 for the perfect section), electrostatic softening
  ``K_e = -V^2 t' (df/dx) t``, ``t = (phi(L), phi'(L))``, at the static
  equilibrium (:mod:`gyro_sim.physics.statics`),
* centrifugal ``S_i = int m phi^2 - J_b int phi'^2 + M phi_c^2 + j_cf phi'(L)^2``
  (``j_cf = J22 - J11`` sense, ``J33 - J11`` drive),
* Coriolis coupling ``N - N^T = [[0, 2 gamma_c], [-2 gamma_c, 0]]`` with
  ``gamma_c = int m phi psi + M phi_c psi_c + (J22 + J33 - J11) phi'(L) psi'(L) / 2``,
* Euler (angular acceleration) coupling ``N = [[0, n_dq], [n_sq, 0]]``,
  ``n_dq = int m phi psi + M + (J22 - J11/2) phi' psi'`` (drive row) and
  ``n_sq = -(int m phi psi + M + (J33 - J11/2) phi' psi')`` (sense row),
* inertial load of a linear (specific-force) acceleration ``A`` along a plane: the distributed
  ``-m A`` on the beam and ``-M A`` on the body give the generalised force ``-b_i A`` with
  ``b_i = int m phi + M phi_c`` (:attr:`GyroModel.inertial_coupling_kg`),
* damping ``C_i = omega_i M_i / Q_i`` (paper: ``Q = omega_n m / c``) with
  ``omega_i`` the biased natural frequency at the operating spin,
* drive forcing: ``V = V_DC + V_AC cos(w t)`` gives
  ``V^2 = V_DC^2 + V_AC^2/2 + 2 V_DC V_AC cos(w t) + (V_AC^2/2) cos(2 w t)``.
  The ``2 V_DC V_AC`` term is the forcing ``F_0 cos(w t)``,
  ``F_0 = 2 V_DC V_AC t' f(x_s)``. The 2w term is far off resonance and is
  neglected. The mean ``V_AC^2/2`` adds to the drive bias
  (``bias_convention='mean_square'``, the default, physically right) or is
  ignored as in the paper (``'dc_only'``).

Positive ``Omega`` is the right-hand rotation about +x (beam axis, clamp to
tip). Drive velocity ``+z`` then feels the Coriolis force ``+y`` (sense).

Sanity limits checked by the tests: ``Omega = 0`` decouples the modes; equal
masses and couplings give rotating-frame eigenfrequencies ``omega_0 +- Omega``;
the matched-mode sense/drive ratio is ``2 Omega gamma Q / omega`` with
``gamma = gamma_c / M_sense``.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from gyro_sim.physics.cross_section import cross_stiffness_n_m
from gyro_sim.physics.electrostatics import MODELS, force_jacobian_per_v2, generalized_force_per_v2
from gyro_sim.physics.modes import ModeShape, mode_shape, quadrature
from gyro_sim.physics.params import DeviceParams
from gyro_sim.physics.statics import centrifugal_body_inertia, equilibrium
from gyro_sim.validation import ParameterError, choice, nonnegative, positive, real

__all__ = ["OperatingPoint", "GyroModel", "build_model", "DRIVE", "SENSE", "BIAS_CONVENTIONS"]

DRIVE, SENSE = 0, 1
BIAS_CONVENTIONS = ("mean_square", "dc_only")
BASES = ("exact", "cantilever")


@dataclass(frozen=True)
class OperatingPoint:
    """Electrical and environmental operating point.

    Parameters
    ----------
    v_dc_drive_v, v_dc_sense_v : float
        DC bias on the drive and sense electrodes (V). Paper Fig. 3: 10 V.
    v_ac_v : float
        AC drive amplitude (V). Paper Fig. 3: 3 V.
    q_drive, q_sense : float
        Quality factors of the drive and sense modes (> 0).
    omega_op_rad_s : float
        Spin rate (rad/s) at which the static point and the damping are
        evaluated (the linearisation point). 0 by default.
    model : {'lumped', 'distributed'}
        Electrostatic model (paper Eq. 10-11 or 12-13).
    basis : {'exact', 'cantilever'}
        Galerkin basis: exact eccentric-tip-body modes, or the paper's plain cantilever modes.
    bias_convention : {'mean_square', 'dc_only'}
        Drive static point from ``V_DC^2 + V_AC^2/2`` (default) or from ``V_DC^2`` (paper).
    beam_rotary_inertia : bool
        Include the beam sections' rotary inertia ``rho I`` (paper's ``J``); off
        gives the Euler-Bernoulli model of the frequency equation.
    """

    v_dc_drive_v: float = 10.0
    v_dc_sense_v: float = 10.0
    v_ac_v: float = 3.0
    q_drive: float = 200.0
    q_sense: float = 200.0
    omega_op_rad_s: float = 0.0
    model: str = "lumped"
    basis: str = "exact"
    bias_convention: str = "mean_square"
    beam_rotary_inertia: bool = True

    def __post_init__(self):
        for name in ("v_dc_drive_v", "v_dc_sense_v", "v_ac_v"):
            nonnegative(name, getattr(self, name))
        for name in ("q_drive", "q_sense"):
            positive(name, getattr(self, name))
        real("omega_op_rad_s", self.omega_op_rad_s)
        choice("model", self.model, MODELS)
        choice("basis", self.basis, BASES)
        choice("bias_convention", self.bias_convention, BIAS_CONVENTIONS)

    def replace(self, **changes) -> "OperatingPoint":
        return dataclasses.replace(self, **changes)

    @property
    def drive_bias_v2(self) -> float:
        """Effective static ``V^2`` on the drive electrode (V^2)."""
        extra = 0.5 * self.v_ac_v**2 if self.bias_convention == "mean_square" else 0.0
        return self.v_dc_drive_v**2 + extra


@dataclass(frozen=True)
class GyroModel:
    """The 2-DOF linear drive/sense model. Index 0 = drive (q), 1 = sense (p). SI units.

    Attributes
    ----------
    mass_kg, stiffness_bending_n_m, stiffness_electrostatic_n_m, centrifugal_kg : ndarray (2,)
        Modal mass, bending stiffness, electrostatic stiffness (negative: softening)
        and centrifugal coefficient ``S`` (stiffness ``-Omega^2 S``).
    damping_n_s_m : ndarray (2,)
    coriolis_kg : float
        ``gamma_c``; the gyroscopic matrix is ``Omega [[0, 2 gamma_c], [-2 gamma_c, 0]]``.
    euler_kg : ndarray (2, 2)
        ``N`` with zero diagonal; ``dOmega/dt N x`` enters the stiffness.
    drive_force_per_vac_n_v : float
        Drive forcing amplitude per volt of ``V_AC`` (N/V), ``2 V_DC t' f(x_s)``.
    statics : tuple of StaticState
        (drive, sense) equilibria.
    shapes : tuple of ModeShape
        (drive psi, sense phi).
    stiffness_coupling_n_m : float
        Elastic cross-stiffness ``k_vw`` of the planes (N/m): ``K[0, 1] = K[1, 0]`` (0: a perfect section).
    inertial_coupling_kg : ndarray (2,)
        ``b_i = int m phi_i + M phi_c,i`` (kg): a specific force ``A`` along plane ``i`` loads its mode
        with ``-b_i A`` (N).
    """

    params: DeviceParams
    op: OperatingPoint
    mass_kg: np.ndarray
    stiffness_bending_n_m: np.ndarray
    stiffness_electrostatic_n_m: np.ndarray
    centrifugal_kg: np.ndarray
    damping_n_s_m: np.ndarray
    coriolis_kg: float
    euler_kg: np.ndarray
    drive_force_per_vac_n_v: float
    statics: tuple
    shapes: tuple
    static_offset_m: np.ndarray = field(repr=False)
    stiffness_coupling_n_m: float = 0.0
    inertial_coupling_kg: np.ndarray | None = field(default=None, repr=False)

    # ------------------------------------------------------------ matrices
    @property
    def M(self) -> np.ndarray:
        return np.diag(self.mass_kg)

    def K(self, omega_rad_s: float = 0.0, omega_dot_rad_s2: float = 0.0) -> np.ndarray:
        """Stiffness (N/m) including electrostatic softening, centrifugal term, the planes' elastic
        cross-stiffness and Euler coupling."""
        k = np.diag(self.stiffness_bending_n_m + self.stiffness_electrostatic_n_m
                    - omega_rad_s**2 * self.centrifugal_kg)
        if self.stiffness_coupling_n_m:
            k[0, 1] = k[1, 0] = self.stiffness_coupling_n_m
        return k + omega_dot_rad_s2 * self.euler_kg

    @property
    def C(self) -> np.ndarray:
        return np.diag(self.damping_n_s_m)

    def G(self, omega_rad_s: float) -> np.ndarray:
        """Gyroscopic (Coriolis) matrix (N s/m): ``Omega (N - N^T)``."""
        g = 2.0 * self.coriolis_kg * omega_rad_s
        return np.array([[0.0, g], [-g, 0.0]])

    @property
    def gamma(self) -> float:
        """Coriolis modal coupling over sense modal mass (dimensionless, ~1)."""
        return self.coriolis_kg / self.mass_kg[SENSE]

    def natural_frequencies_rad_s(self, omega_rad_s: float = 0.0) -> np.ndarray:
        """Uncoupled natural frequencies ``sqrt(K_ii / M_ii)`` (rad/s), (drive, sense)."""
        k = np.diag(self.K(omega_rad_s))
        return np.sqrt(k / self.mass_kg)

    def natural_frequencies_hz(self, omega_rad_s: float = 0.0) -> np.ndarray:
        return self.natural_frequencies_rad_s(omega_rad_s) / (2 * np.pi)

    def state_space(self, omega_rad_s: float = 0.0, omega_dot_rad_s2: float = 0.0):
        """``(A, B, C, D)`` for state ``(q, p, q', p')``, inputs ``(F_drive, F_sense)`` (N), outputs ``(q, p)`` (m)."""
        Minv = 1.0 / self.mass_kg
        A = np.zeros((4, 4))
        A[0:2, 2:4] = np.eye(2)
        A[2:4, 0:2] = -Minv[:, None] * self.K(omega_rad_s, omega_dot_rad_s2)
        A[2:4, 2:4] = -Minv[:, None] * (self.C + self.G(omega_rad_s))
        B = np.zeros((4, 2))
        B[2:4] = np.diag(Minv)
        Cm = np.zeros((2, 4))
        Cm[:, 0:2] = np.eye(2)
        return A, B, Cm, np.zeros((2, 2))

    def eigenfrequencies_hz(self, omega_rad_s: float = 0.0) -> np.ndarray:
        """Damped eigenfrequencies in the rotating frame (Hz), ascending (2,)."""
        A = self.state_space(omega_rad_s)[0]
        lam = np.linalg.eigvals(A)
        return np.sort(lam.imag[lam.imag > 0]) / (2 * np.pi)

    def frequency_response(self, w_rad_s, omega_rad_s: float = 0.0) -> np.ndarray:
        """Receptance ``H(i w)`` (m/N), shape ``(len(w), 2 outputs, 2 inputs)``.

        Vectorised over ``w``: ``H = (K - w^2 M + i w (C + G))^-1``.
        """
        w = np.atleast_1d(np.asarray(w_rad_s, dtype=float))
        Z = (
            self.K(omega_rad_s)[None]
            - w[:, None, None] ** 2 * self.M[None]
            + 1j * w[:, None, None] * (self.C + self.G(omega_rad_s))[None]
        )
        return np.linalg.inv(Z)

    def drive_force_amplitude_n(self, v_ac_v: float | None = None) -> float:
        """Drive forcing amplitude ``F_0`` (N) for ``V_AC`` (defaults to the operating point's)."""
        v = self.op.v_ac_v if v_ac_v is None else v_ac_v
        return self.drive_force_per_vac_n_v * v

    def summary(self) -> dict:
        fn = self.natural_frequencies_hz(self.op.omega_op_rad_s)
        return {
            "drive_natural_frequency_hz": float(fn[DRIVE]),
            "sense_natural_frequency_hz": float(fn[SENSE]),
            "mismatch_hz": float(fn[SENSE] - fn[DRIVE]),
            "drive_modal_mass_kg": float(self.mass_kg[DRIVE]),
            "sense_modal_mass_kg": float(self.mass_kg[SENSE]),
            "drive_electrostatic_stiffness_n_m": float(self.stiffness_electrostatic_n_m[DRIVE]),
            "sense_electrostatic_stiffness_n_m": float(self.stiffness_electrostatic_n_m[SENSE]),
            "coriolis_gamma": float(self.gamma),
            "drive_force_amplitude_n": float(self.drive_force_amplitude_n()),
            "drive_static_com_m": float(self.statics[DRIVE].com_m),
            "sense_static_com_m": float(self.statics[SENSE].com_m),
            "drive_pull_in_margin": float(1 - math.sqrt(self.op.drive_bias_v2) / self.statics[DRIVE].pull_in_v),
            "sense_pull_in_margin": float(self.statics[SENSE].pull_in_margin),
        }


def _modal_integrals(params: DeviceParams, phi: ModeShape, n: int = 64):
    x, w = quadrature(params.beam_length_m, n)
    d = phi.derivatives(x)
    return x, w, d


@lru_cache(maxsize=256)
def build_model(params: DeviceParams | None = None, op: OperatingPoint | None = None) -> GyroModel:
    """Assemble the 2-DOF model at an operating point (cached: both arguments are frozen).

    Parameters
    ----------
    params : DeviceParams, optional
        Geometry and material (SI); default the paper's Table-1 device.
    op : OperatingPoint, optional
        Bias voltages (V), spin rate about the beam axis (rad/s), Q, mode-shape basis.

    Returns
    -------
    GyroModel
        Modal mass, stiffness (bending + electrostatic), damping, gyroscopic and
        centrifugal matrices of the drive/sense pair (kg, N/m, N s/m).

    Examples
    --------
    >>> m = build_model()  # Table-1 device, 10 V on both electrodes
    >>> s = m.summary()
    >>> round(s["drive_natural_frequency_hz"]), round(s["mismatch_hz"], 1)
    (34438, 26.2)
    >>> round(s["coriolis_gamma"], 4)  # Coriolis coupling of the two modes (1 = ideal)
    0.9995
    """
    params = params or DeviceParams()
    op = op or OperatingPoint()
    m = params.beam_mass_per_length_kg_m
    Jb = params.beam_rotary_inertia_kg_m if op.beam_rotary_inertia else 0.0
    EI = params.bending_stiffness_n_m2
    Mb = params.body_mass_kg
    e = params.eccentricity_m
    J11, J22, J33 = params.j11_kg_m2, params.j22_kg_m2, params.j33_kg_m2
    W = op.omega_op_rad_s

    shapes = (mode_shape(params, "drive", op.basis), mode_shape(params, "sense", op.basis))
    x, wq, _ = _modal_integrals(params, shapes[0])
    D = [s.derivatives(x) for s in shapes]
    tips = [s.tip for s in shapes]
    j_rot = (J22, J33)  # drive rotates about y, sense about z
    planes = ("drive", "sense")
    bias_v2 = (op.drive_bias_v2, op.v_dc_sense_v**2)

    mass, kb, ke, cf, statics, inertial = [], [], [], [], [], []
    for i in range(2):
        d, (tl, dtl) = D[i], tips[i]
        phic = tl + e * dtl  # == 1 by normalisation
        int_m = m * np.sum(wq * d[0] ** 2)
        int_j = Jb * np.sum(wq * d[1] ** 2)
        mass.append(int_m + int_j + Mb * phic**2 + j_rot[i] * dtl**2)
        inertial.append(m * np.sum(wq * d[0]) + Mb * phic)
        kb.append(EI * np.sum(wq * d[2] ** 2))
        cf.append(int_m - int_j + Mb * phic**2 + centrifugal_body_inertia(params, planes[i]) * dtl**2)
        st = equilibrium(params, math.sqrt(bias_v2[i]), op.model, planes[i], W, op.beam_rotary_inertia)
        statics.append(st)
        Jf = force_jacobian_per_v2(params, st.beam_end_m, st.theta_rad, op.model)
        t = np.array([tl, dtl])
        ke.append(-bias_v2[i] * float(t @ Jf @ t))
    mass, kb, ke, cf, inertial = map(np.array, (mass, kb, ke, cf, inertial))
    k_vw = cross_stiffness_n_m(params.youngs_modulus_pa, params.cross_section_product_m4, wq, D[0][2], D[1][2])

    (psi_l, dpsi_l), (phi_l, dphi_l) = tips
    psic, phic = psi_l + e * dpsi_l, phi_l + e * dphi_l
    cross = m * np.sum(wq * D[0][0] * D[1][0]) + Mb * psic * phic
    coriolis = cross + 0.5 * (J22 + J33 - J11) * dpsi_l * dphi_l
    n_drive = cross + (J22 - J11 / 2) * dphi_l * dpsi_l  # coefficient of q' p in T / Omega
    n_sense = -(cross + (J33 - J11 / 2) * dphi_l * dpsi_l)
    euler = np.array([[0.0, n_drive], [n_sense, 0.0]])

    k_total = kb + ke - W**2 * cf
    if np.any(k_total <= 0):
        raise ParameterError("omega_op_rad_s", W, "spin softening exceeds the stiffness (no stable mode)")
    wn = np.sqrt(k_total / mass)
    damping = wn * mass / np.array([op.q_drive, op.q_sense])

    st_d = statics[DRIVE]
    f_hat = generalized_force_per_v2(params, st_d.beam_end_m, st_d.theta_rad, op.model)
    drive_per_vac = 2.0 * op.v_dc_drive_v * float(np.array([psi_l, dpsi_l]) @ f_hat)
    static_offset = np.array([statics[DRIVE].com_m, statics[SENSE].com_m])
    for arr in (mass, kb, ke, cf, damping, euler, static_offset, inertial):
        arr.setflags(write=False)
    return GyroModel(
        params=params,
        op=op,
        mass_kg=mass,
        stiffness_bending_n_m=kb,
        stiffness_electrostatic_n_m=ke,
        centrifugal_kg=cf,
        damping_n_s_m=damping,
        coriolis_kg=float(coriolis),
        euler_kg=euler,
        drive_force_per_vac_n_v=drive_per_vac,
        statics=tuple(statics),
        shapes=shapes,
        static_offset_m=static_offset,
        stiffness_coupling_n_m=k_vw,
        inertial_coupling_kg=inertial,
    )
