r"""Damping from physics: squeeze-film gas damping, thermoelastic damping (Zener) and an anchor floor.

The quality factor of each bending plane is no longer a number the user types in: it is

.. math::

    \frac{1}{Q} = \frac{1}{Q_{sf}} + \frac{1}{Q_{ted}} + \frac{1}{Q_{anchor}},

evaluated at the plane's own natural frequency ``omega`` (the biased, spinning one of
:class:`~gyro_sim.physics.dynamics.GyroModel`) and modal mass ``M``: a mechanism with modal
damping coefficient ``c`` gives ``Q = omega M / c`` (paper: ``Q = omega_n m / c``).

Gas
---
*Viscosity*, Sutherland's law (air: ``mu_0 = 1.716e-5 Pa s`` at ``T_0 = 273.15 K``,
``S = 110.4 K``; White, *Viscous Fluid Flow*, Table 1-2):

.. math::  \mu(T) = \mu_0 (T / T_0)^{3/2} (T_0 + S) / (T + S).

*Mean free path* of the kinetic theory (hard-sphere Chapman-Enskog, the definition
the rarefied squeeze-film literature uses), with ``R`` the gas constant and ``M_g`` the molar mass:

.. math::  \lambda = \frac{\mu}{p} \sqrt{\frac{\pi R T}{2 M_g}}, \qquad Kn = \lambda / g.

Air at 1 atm and 300 K: ``lambda = 67.5 nm``; the Table-1 gap of 2 um gives ``Kn = 0.034``.

*Rarefaction*: Veijola's fit (Veijola, Kuisma, Lahdenpera, Ryhanen, Sens. Actuators A 48
(1995) 239) of the Fukui-Kaneko Poiseuille flow rate of a rarefied gas between plates,
valid within 5 % for ``0 <= Kn <= 880``:

.. math::  \mu_{eff} = \frac{\mu}{1 + 9.638\,Kn^{1.159}}.

Beyond ``Kn = 880`` (below ~4 Pa for a 2 um gap) the same power law is continued; there the
gas term is orders of magnitude below the thermoelastic and anchor terms anyway.

Squeeze film
------------
The body face opposite an electrode is a rigid plate of length ``L_x = 2 e`` (along the beam
axis x) and width ``L_y = h`` (the electrode height), over the mean static gap
``g = g_0 - v_c,s`` (the static centre-of-mass deflection towards the electrode at the bias,
:mod:`gyro_sim.physics.statics`). Outside the electrode nothing faces the body, so the film
has open edges (``P = 0`` on the rim). The isothermal Reynolds equation linearised about
``(p, g)`` for a gap change ``delta(x, y, t)`` is

.. math::

    \frac{g^3}{12 \mu_{eff}} \nabla^2 P - \frac{g}{p} \dot P = \dot\delta .

In the mode the face moves rigidly, ``delta = q u(x)`` with ``q`` the centre-of-mass
displacement (the mode shapes are normalised to it) and

.. math::  u(x) = \phi(L) + x \phi'(L) = 1 + t (x - L_x / 2), \qquad t = \phi'(L),

since the face centre is the centre of mass (``e = L_x / 2`` from the beam end). With
``e^{i w t}`` and the expansion in ``s_mn = sin(m pi x / L_x) sin(n pi y / L_y)``
(``k_mn^2 = (m pi / L_x)^2 + (n pi / L_y)^2``), the coefficients of ``u`` are
``chi_m = 4 / (m pi)`` for odd ``m`` (the translation) and ``chi_m = -2 t L_x / (m pi)`` for
even ``m`` (the tilt), and ``psi_n = 4 / (n pi)`` for odd ``n``. The generalised force of the
film on ``q`` is ``-(k_f + i w c_f) q`` with

.. math::

    k_f + i w c_f = \frac{A}{4} \frac{12 \mu_{eff}\, i w}{g^3} G, \qquad
    G = \sum_{m, n} \frac{\chi_m^2 \psi_n^2}{k_{mn}^2 + i \varepsilon}, \qquad
    \varepsilon = \frac{12 \mu_{eff} w}{p g^2},

so ``c_f = 3 mu_eff A Re(G) / g^3`` and ``k_f = -3 mu_eff w A Im(G) / g^3`` (``A = L_x L_y``).
``epsilon W^2 = sigma`` is the squeeze number on the short side ``W``,
``sigma = 12 mu_eff w W^2 / (p g^2)``: for ``sigma << pi^2`` the film is a damper
(``k_f ~ sigma^2``), above it the gas cannot escape in a cycle and the film turns into the
isothermal gas spring ``k_f -> p A / g`` while ``c_f`` falls like ``1 / sigma``. Both
coefficients are returned at the mode frequency; ``Q_sf`` uses ``c_f``. (For uniform
translation, ``t = 0``, ``G`` is Blech's double series, J. Lubr. Technol. 105 (1983) 615.)

*Summation.* The sum over the index of the longer side is done in closed form,

.. math::

    \sum_{k\ odd} \frac{1}{k^2 (k^2 + z^2)} = \frac{1}{z^2}\Big(\frac{\pi^2}{8}
        - \frac{\pi}{4 z}\tanh\frac{\pi z}{2}\Big), \quad
    \sum_{k \ge 1} \frac{1}{k^2 (k^2 + z^2)} = \frac{1}{z^2}\Big(\frac{\pi^2}{6}
        - \frac{\pi z \coth \pi z - 1}{2 z^2}\Big),

(the even terms are the second with ``z / 2``, divided by 16; for ``|z| < 0.2`` their Taylor
series in ``z^2`` with ``zeta`` values is used instead, to avoid the cancellation), with complex
``z^2 = (L / pi)^2 ((k' pi / L')^2 + i epsilon)``. The remaining sum, over the short side,
has terms falling like ``k'^-4`` beyond the edge-layer index ``sqrt(sigma) / pi``:
``N = max(400, 8 sqrt(sigma))`` of them (:data:`N_SERIES_TERMS` = 400) leave a relative truncation
error of about ``1 / (6 (2N)^3)`` < 1e-9.

*Limits* (tested): the incompressible long plate ``c_f = mu_eff L W^3 / g^3`` (Bao,
*Analysis and Design Principles of MEMS Devices*, 2005, Sec. 3.4); the incompressible
rectangle ``c_f = mu_eff L W^3 / g^3 [1 - (192 W / (pi^5 L)) sum_{n odd} tanh(n pi L / 2W) / n^5]``;
the compressible long strip (Langlois 1962) ``k_f + i w c_f = (p W L / g)(1 - tanh(kappa W / 2)
/ (kappa W / 2))``, ``kappa^2 = i epsilon``; the gas spring ``k_f -> p A / g``; Blech's series summed
directly; and, for a long plate, the tilt factor ``int u^2 / L_x = 1 + t^2 L_x^2 / 12``.

The gap varies over the face by the static tilt (``theta_s L_x``); using the mean gap errs by
``O((theta_s L_x / 2 g)^2)`` relative (about 2e-5 for Table 1 at 10 V).

Thermoelastic damping
---------------------
Zener's single-relaxation result for a beam of thickness ``t_b`` bending in the plane
(``t_b = b`` for the drive plane, bending in z; ``t_b = a`` for the sense plane, bending in y):

.. math::

    Q_Z^{-1} = \Delta \frac{\omega \tau}{1 + (\omega \tau)^2}, \qquad
    \Delta = \frac{E \alpha^2 T}{\rho c_p}, \qquad
    \tau = \frac{t_b^2}{\pi^2 \chi}, \qquad \chi = \frac{\kappa}{\rho c_p},

peaking at ``omega tau = 1`` with ``Q_Z^-1 = Delta / 2``; it is within 1.5 % of the exact
thin-beam result of Lifshitz and Roukes (Phys. Rev. B 61 (2000) 5600) up to the peak (tested).
Only the beam's bending strain relaxes (the end body is rigid and the electrostatic spring is
no elastic strain), so the loss ``c w = K_b Q_Z^-1`` is set by the bending stiffness while the
mode stores ``K = K_b + K_e - Omega^2 S``:

.. math::  Q_{ted} = Q_Z \, K / K_b .

Silicon: ``kappa = 148 W/(m K)``, ``c_p = 712 J/(kg K)``, ``alpha = 2.6e-6 /K``
(:class:`~gyro_sim.physics.params.DeviceParams`); Table 1 gives ``Delta = 1.9e-4``,
``tau = 28 ns``, ``omega tau = 6e-3`` and ``Q_ted ~ 8e5``.

Anchor
------
Support (anchor) loss of a clamped single cantilever depends on the die and its mounting,
which the model does not describe; it enters as a floor ``Q_anchor`` (default
:data:`DEFAULT_ANCHOR_Q` = 1e5, the order of the best vacuum Q measured on unbalanced,
single-anchor silicon resonators).

Not modelled
------------
Slide-film (Couette) damping of each plane's motion in the *other* plane's electrode gap
(``mu A / g``, about ``g^2 / W^2`` of the squeeze film: ~15 % for Table 1 at 1 atm), the drag
of the open faces in air (Stokes layer ~12 um at 34 kHz), release holes, and the free-molecular
regime beyond Veijola's range (see above).
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from gyro_sim.validation import ParameterError, nonnegative, positive

__all__ = ["Gas", "AIR", "GAS_CONSTANT_J_MOL_K", "DEFAULT_ANCHOR_Q", "N_SERIES_TERMS", "sutherland_viscosity_pa_s",
           "mean_free_path_m", "veijola_effective_viscosity_pa_s", "SqueezeFilm", "squeeze_film",
           "zener_relaxation_strength", "zener_relaxation_time_s", "zener_inverse_q", "PlaneDamping",
           "plane_damping", "physical_operating_point", "PLANE_NAMES", "MECHANISM_KEYS"]

#: molar gas constant (J/(mol K)), exact in the 2019 SI (N_A k_B)
GAS_CONSTANT_J_MOL_K = 8.314462618
#: default anchor (support) loss floor (dimensionless)
DEFAULT_ANCHOR_Q = 1.0e5
#: terms of the numerically summed index of the squeeze-film series (truncation ~1/(6 (2N)^3) < 1e-9 relative)
N_SERIES_TERMS = 400
#: Veijola's fit: mu_eff = mu / (1 + VEIJOLA_A Kn^VEIJOLA_B)
VEIJOLA_A, VEIJOLA_B = 9.638, 1.159
#: upper end of the Knudsen range Veijola's fit was made for
VEIJOLA_KN_MAX = 880.0
#: plane names in the order of the model's coordinates (0 drive, 1 sense)
PLANE_NAMES = ("drive", "sense")
#: the figures of each plane, in the order they are reported
MECHANISM_KEYS = ("q_squeeze_film", "q_thermoelastic", "q_anchor", "q_total")


@dataclass(frozen=True)
class Gas:
    """A package gas: Sutherland's law and the molar mass (SI).

    Parameters
    ----------
    name : str
    viscosity_ref_pa_s : float
        ``mu_0`` (Pa s) at ``temperature_ref_k``.
    temperature_ref_k : float
        ``T_0`` (K).
    sutherland_k : float
        Sutherland's constant ``S`` (K).
    molar_mass_kg_mol : float
        ``M_g`` (kg/mol).
    """

    name: str
    viscosity_ref_pa_s: float
    temperature_ref_k: float
    sutherland_k: float
    molar_mass_kg_mol: float


#: dry air (White, Viscous Fluid Flow, Table 1-2; molar mass of the US Standard Atmosphere)
AIR = Gas("air", 1.716e-5, 273.15, 110.4, 28.9647e-3)


# ------------------------------------------------------------------------------------ the gas
def sutherland_viscosity_pa_s(temperature_k, gas: Gas = AIR):
    """Dynamic viscosity ``mu(T)`` (Pa s) by Sutherland's law.

    Examples
    --------
    >>> round(float(sutherland_viscosity_pa_s(300.0)) * 1e5, 4)  # air at 300 K (tables: 1.846e-5)
    1.8459
    """
    T = np.asarray(temperature_k, dtype=float)
    T0, S = gas.temperature_ref_k, gas.sutherland_k
    return gas.viscosity_ref_pa_s * (T / T0) ** 1.5 * (T0 + S) / (T + S)


def mean_free_path_m(pressure_pa, temperature_k, gas: Gas = AIR):
    """Kinetic-theory mean free path ``lambda = (mu / p) sqrt(pi R T / (2 M_g))`` (m)."""
    T = np.asarray(temperature_k, dtype=float)
    mu = sutherland_viscosity_pa_s(T, gas)
    return mu / np.asarray(pressure_pa, dtype=float) * np.sqrt(
        math.pi * GAS_CONSTANT_J_MOL_K * T / (2.0 * gas.molar_mass_kg_mol))


def veijola_effective_viscosity_pa_s(viscosity_pa_s, knudsen):
    """Veijola's rarefied-gas effective viscosity ``mu / (1 + 9.638 Kn^1.159)`` (Pa s)."""
    kn = np.asarray(knudsen, dtype=float)
    return np.asarray(viscosity_pa_s, dtype=float) / (1.0 + VEIJOLA_A * kn**VEIJOLA_B)


# ---------------------------------------------------------------------- the series' inner sums
_K_TAYLOR = np.arange(10)


#: ``scipy.special.zeta(4 + 2 j)``, ``j = 0 .. 9``, as scipy computes them (tested equal, bit for bit): a
#: table, so that neither the node's start-up nor the CLI imports scipy.special for ten constants
ZETA_4_2J = (1.0823232337111381, 1.0173430619844492, 1.0040773561979444, 1.000994575127818, 1.000246086553308,
             1.0000612481350588, 1.0000152822594086, 1.000003817293265, 1.0000009539620338, 1.0000002384505027)


@functools.lru_cache(maxsize=1)
def _zetas() -> tuple[np.ndarray, np.ndarray]:
    """``(sum over odd k, sum over all k)`` of ``k^-(4 + 2 j)``."""
    all_ = np.array(ZETA_4_2J)
    return (1.0 - 2.0 ** -(4.0 + 2 * _K_TAYLOR)) * all_, all_
#: below this |z^2| the closed forms give way to their Taylor series (error < 0.04^10)
_TAYLOR_S = 0.04


def _taylor(s, coeffs):
    out = np.zeros_like(s)
    for c in coeffs[::-1]:
        out = out * (-s) + c
    return out


def _sum_odd(s):
    """``sum_{k odd} 1 / (k^2 (k^2 + s))`` for complex ``s`` (array)."""
    s = np.asarray(s, dtype=complex)
    small = np.abs(s) < _TAYLOR_S
    z = np.sqrt(np.where(small, 1.0, s))
    closed = (np.pi**2 / 8 - np.pi * np.tanh(np.pi * z / 2) / (4 * z)) / np.where(small, 1.0, s)
    return np.where(small, _taylor(s, _zetas()[0]), closed)


def _sum_all(s):
    """``sum_{k >= 1} 1 / (k^2 (k^2 + s))`` for complex ``s`` (array)."""
    s = np.asarray(s, dtype=complex)
    small = np.abs(s) < _TAYLOR_S
    ss = np.where(small, 1.0, s)
    z = np.sqrt(ss)
    closed = (np.pi**2 / 6 - (np.pi * z / np.tanh(np.pi * z) - 1) / (2 * ss)) / ss
    return np.where(small, _taylor(s, _zetas()[1]), closed)


def _sum_even(s):
    """``sum_{k even} 1 / (k^2 (k^2 + s))`` = ``_sum_all(s / 4) / 16``."""
    return _sum_all(np.asarray(s, dtype=complex) / 4.0) / 16.0


def _film_series(lx_m: float, ly_m: float, tilt_per_m: float, eps_per_m2: float) -> complex:
    """``G = sum chi_m^2 psi_n^2 / (k_mn^2 + i eps)`` (m^2): closed form along the longer side.

    The numeric sum must reach well past the edge-layer index ``sqrt(sigma) / pi`` (the terms
    fall like ``k'^-4`` only beyond it): ``max(N_SERIES_TERMS, 8 sqrt(sigma))`` terms.
    """
    sigma = eps_per_m2 * min(lx_m, ly_m) ** 2
    n_terms = max(N_SERIES_TERMS, int(math.ceil(8.0 * math.sqrt(sigma))))
    tl2 = (2.0 * tilt_per_m * lx_m) ** 2  # chi_m^2 m^2 pi^2 of the even (tilt) terms
    if lx_m >= ly_m:  # closed form over m (x, odd + even), numeric over odd n (y)
        n = 2.0 * np.arange(n_terms) + 1.0
        s = (lx_m / np.pi) ** 2 * ((n * np.pi / ly_m) ** 2 + 1j * eps_per_m2)
        inner = (lx_m / np.pi) ** 2 / np.pi**2 * (16.0 * _sum_odd(s) + tl2 * _sum_even(s))
        return complex(np.sum(16.0 / (n**2 * np.pi**2) * inner))
    m = np.arange(1, 2 * n_terms + 1, dtype=float)  # closed form over odd n (y), numeric over m (x)
    chi2 = np.where(m % 2 == 1, 16.0, tl2) / (m**2 * np.pi**2)
    s = (ly_m / np.pi) ** 2 * ((m * np.pi / lx_m) ** 2 + 1j * eps_per_m2)
    inner = (ly_m / np.pi) ** 2 * 16.0 / np.pi**2 * _sum_odd(s)
    return complex(np.sum(chi2 * inner))


# ------------------------------------------------------------------------------ squeeze film
@dataclass(frozen=True)
class SqueezeFilm:
    """Squeeze-film coefficients of one rigid face at one frequency (SI).

    Attributes
    ----------
    damping_n_s_m : float
        ``c_f`` (N s/m), modal (per unit centre-of-mass velocity).
    stiffness_n_m : float
        ``k_f`` (N/m), the film's spring at this frequency (>= 0).
    squeeze_number : float
        ``sigma = 12 mu_eff w W^2 / (p g^2)`` on the short side ``W``.
    knudsen_number : float
        ``lambda / g``.
    viscosity_pa_s, effective_viscosity_pa_s : float
        ``mu(T)`` and Veijola's ``mu_eff``.
    gap_m, pressure_pa, omega_rad_s : float
        Mean gap, gas pressure and frequency it was evaluated at.
    """

    damping_n_s_m: float
    stiffness_n_m: float
    squeeze_number: float
    knudsen_number: float
    viscosity_pa_s: float
    effective_viscosity_pa_s: float
    gap_m: float
    pressure_pa: float
    omega_rad_s: float

    @property
    def in_veijola_range(self) -> bool:
        """Whether ``Kn`` lies within the range Veijola's fit was made for (0..880)."""
        return self.knudsen_number <= VEIJOLA_KN_MAX


def squeeze_film(length_m: float, width_m: float, gap_m: float, omega_rad_s: float, pressure_pa: float,
                 temperature_k: float, *, tilt_per_m: float = 0.0, gas: Gas = AIR) -> SqueezeFilm:
    """Damping and spring of the gas film under a rigid face with open edges (see the module doc).

    Parameters
    ----------
    length_m : float
        Face length ``L_x`` (m), the direction of the tilt.
    width_m : float
        Face width ``L_y`` (m).
    gap_m : float
        Mean gap ``g`` (m).
    omega_rad_s : float
        Frequency (rad/s) at which the coefficients are evaluated (>= 0).
    pressure_pa : float
        Gas pressure ``p`` (Pa).
    temperature_k : float
        Gas temperature (K).
    tilt_per_m : float
        Face displacement slope per unit centre displacement, ``u = 1 + t (x - L_x/2)`` (1/m).
    gas : Gas

    Returns
    -------
    SqueezeFilm

    Examples
    --------
    The Table-1 face (50 x 5 um) over 2 um of air at 1 atm, 300 K, 34.4 kHz:

    >>> f = squeeze_film(50e-6, 5e-6, 2e-6, 2 * math.pi * 34.4e3, 101325.0, 300.0)
    >>> round(f.knudsen_number, 4), f"{f.damping_n_s_m:.3e}", f"{f.squeeze_number:.2e}"
    (0.0335, '1.137e-08', '2.49e-03')
    """
    for name, v in (("length_m", length_m), ("width_m", width_m), ("gap_m", gap_m), ("pressure_pa", pressure_pa),
                    ("temperature_k", temperature_k)):
        positive(name, v)
    nonnegative("omega_rad_s", omega_rad_s)
    mu = float(sutherland_viscosity_pa_s(temperature_k, gas))
    kn = float(mean_free_path_m(pressure_pa, temperature_k, gas)) / gap_m
    mu_eff = float(veijola_effective_viscosity_pa_s(mu, kn))
    eps = 12.0 * mu_eff * omega_rad_s / (pressure_pa * gap_m**2)
    G = _film_series(float(length_m), float(width_m), float(tilt_per_m), eps)
    area = length_m * width_m
    c = 3.0 * mu_eff * area * G.real / gap_m**3
    k = -3.0 * mu_eff * omega_rad_s * area * G.imag / gap_m**3
    return SqueezeFilm(float(c), float(k), float(eps * min(length_m, width_m) ** 2), kn, mu, mu_eff,
                       float(gap_m), float(pressure_pa), float(omega_rad_s))


# ------------------------------------------------------------------------ thermoelastic (Zener)
def zener_relaxation_strength(params, temperature_k: float) -> float:
    """``Delta = E alpha^2 T / (rho c_p)`` (dimensionless) of the device's material at ``temperature_k``."""
    return (params.youngs_modulus_pa * params.thermal_expansion_per_k**2 * temperature_k
            / (params.density_kg_m3 * params.specific_heat_j_kg_k))


def zener_relaxation_time_s(params, thickness_m: float) -> float:
    """``tau = t^2 / (pi^2 chi)``, ``chi = kappa / (rho c_p)`` (s): heat flow across the bending thickness."""
    chi = params.thermal_conductivity_w_m_k / (params.density_kg_m3 * params.specific_heat_j_kg_k)
    return thickness_m**2 / (math.pi**2 * chi)


def zener_inverse_q(omega_rad_s, relaxation_strength: float, relaxation_time_s: float):
    """Zener's ``Q^-1 = Delta w tau / (1 + (w tau)^2)`` (dimensionless)."""
    wt = np.asarray(omega_rad_s, dtype=float) * relaxation_time_s
    return relaxation_strength * wt / (1.0 + wt**2)


# ---------------------------------------------------------------------------- per plane
@dataclass(frozen=True)
class PlaneDamping:
    """Quality factor of each mechanism and the total of one bending plane (dimensionless, SI).

    Attributes
    ----------
    plane : str
        ``'drive'`` or ``'sense'``.
    omega_rad_s : float
        Natural frequency the figures are evaluated at (rad/s).
    q_squeeze_film, q_thermoelastic, q_anchor, q_total : float
        ``1 / q_total`` is the sum of the other three inverses.
    film : SqueezeFilm
        The film in this plane's electrode gap (its damping, spring, squeeze and Knudsen numbers).
    zener_q : float
        Zener's material ``Q_Z`` (before the ``K / K_b`` factor).
    """

    plane: str
    omega_rad_s: float
    q_squeeze_film: float
    q_thermoelastic: float
    q_anchor: float
    q_total: float
    film: SqueezeFilm
    zener_q: float

    def figures(self) -> dict:
        """The reported figures (SI, units in keys): the four Q and the film's coefficients."""
        f = self.film
        return {"q_squeeze_film": self.q_squeeze_film, "q_thermoelastic": self.q_thermoelastic,
                "q_anchor": self.q_anchor, "q_total": self.q_total,
                "squeeze_film_damping_n_s_m": f.damping_n_s_m, "squeeze_film_stiffness_n_m": f.stiffness_n_m,
                "squeeze_number": f.squeeze_number, "knudsen_number": f.knudsen_number}


def plane_damping(model, temperature_k: float, package_pressure_pa: float,
                  anchor_q: float = DEFAULT_ANCHOR_Q, gas: Gas = AIR) -> tuple:
    """Quality factors of the drive and sense planes of ``model`` from physics.

    Parameters
    ----------
    model : GyroModel
        The 2-DOF model at its operating point (its Q values are not used): modal masses, natural
        frequencies, static gaps, mode shapes, bending and total stiffness.
    temperature_k : float
        Device and gas temperature (K).
    package_pressure_pa : float
        Gas pressure in the package (Pa).
    anchor_q : float
        Anchor-loss floor.
    gas : Gas

    Returns
    -------
    (PlaneDamping, PlaneDamping)
        Drive, sense.
    """
    positive("temperature_k", temperature_k)
    positive("package_pressure_pa", package_pressure_pa)
    positive("anchor_q", anchor_q)
    p = model.params
    wn = model.natural_frequencies_rad_s(model.op.omega_op_rad_s)
    k_total = (model.stiffness_bending_n_m + model.stiffness_electrostatic_n_m
               - model.op.omega_op_rad_s**2 * model.centrifugal_kg)
    delta = zener_relaxation_strength(p, temperature_k)
    thickness = (p.beam_thickness_m, p.beam_width_m)  # drive bends in z (b), sense in y (a)
    out = []
    for i, plane in enumerate(PLANE_NAMES):
        w, mass = float(wn[i]), float(model.mass_kg[i])
        gap = p.gap_m - model.statics[i].com_m
        film = squeeze_film(2.0 * p.eccentricity_m, p.electrode_height_m, gap, w, package_pressure_pa,
                            temperature_k, tilt_per_m=float(model.shapes[i].tip[1]), gas=gas)
        q_sf = w * mass / film.damping_n_s_m
        q_z = 1.0 / float(zener_inverse_q(w, delta, zener_relaxation_time_s(p, thickness[i])))
        q_ted = q_z * float(k_total[i] / model.stiffness_bending_n_m[i])
        q_tot = 1.0 / (1.0 / q_sf + 1.0 / q_ted + 1.0 / anchor_q)
        out.append(PlaneDamping(plane, w, float(q_sf), float(q_ted), float(anchor_q), float(q_tot), film, q_z))
    return tuple(out)


def physical_operating_point(params, op, temperature_k: float, package_pressure_pa: float,
                             anchor_q: float = DEFAULT_ANCHOR_Q, gas: Gas = AIR):
    """``op`` with ``q_drive``, ``q_sense`` from :func:`plane_damping` of ``build_model(params, op)``.

    Returns
    -------
    (OperatingPoint, (PlaneDamping, PlaneDamping))

    Raises
    ------
    ParameterError
        ``package_pressure_pa``: a plane would be overdamped (``Q <= 0.5``).
    """
    from gyro_sim.physics.dynamics import build_model

    planes = plane_damping(build_model(params, op), temperature_k, package_pressure_pa, anchor_q, gas)
    for pd in planes:
        if not pd.q_total > 0.5:
            raise ParameterError("package_pressure_pa", package_pressure_pa,
                                 f"the physical damping gives Q = {pd.q_total:.3g} in the {pd.plane} plane "
                                 f"(squeeze film {pd.q_squeeze_film:.3g}): overdamped (must be > 0.5); "
                                 "lower the pressure or widen the gap")
    return op.replace(q_drive=planes[0].q_total, q_sense=planes[1].q_total), planes
