r"""Bending modes of a cantilever carrying an eccentric tip rigid body.

A uniform Euler-Bernoulli cantilever (``EI``, ``m``) of length ``L`` carries at
``x = L`` a rigid body of mass ``M`` whose centre of mass lies a distance ``e``
beyond the beam end, with rotary inertia ``J`` about its centre of mass for
the bending plane considered (``J33`` for ``v``/sense, ``J22`` for ``w``/drive).

With ``phi(x) = A (cosh bx - cos bx) + B (sinh bx - sin bx)`` (clamped end
satisfied) and ``omega^2 = EI b^4 / m``, the tip conditions are

.. math::

    EI\,\phi'''(L) = -\omega^2 M \phi_c, \qquad
    EI\,\phi''(L) = e\,\omega^2 M \phi_c + J\,\omega^2 \phi'(L),
    \qquad \phi_c = \phi(L) + e\,\phi'(L),

i.e. the body's inertial force ``omega^2 M phi_c`` acts at its centre of mass
and its inertial moment ``omega^2 J phi'`` at the beam end. The 2x2
determinant of this system is the frequency equation; ``PHYSICS-NOTES.md``
gives its expanded form (:func:`notes_frequency_equation`), which the tests
use as an independent check. Mode shapes are normalised so that the centre
of mass displacement ``phi_c = 1``: modal coordinates are then centre-of-mass
displacements in metres.

The plain cantilever basis (``M = e = J = 0``) is the paper's choice for the
Galerkin projection; the exact basis is the default.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from gyro_sim.physics.params import DeviceParams
from gyro_sim.physics.roots import brentq  # = scipy.optimize.brentq, bit for bit, without its import

__all__ = [
    "TipBody",
    "ModeShape",
    "frequency_determinant",
    "notes_frequency_equation",
    "eigenvalues_beta_l",
    "mode_shape",
    "plane_tip_body",
    "natural_frequency_hz",
    "quadrature",
]

PLANES = ("sense", "drive")


@dataclass(frozen=True)
class TipBody:
    """Dimensionless tip-body parameters for one bending plane.

    Attributes
    ----------
    mu : float
        Mass ratio ``M / (m L)``.
    r : float
        Eccentricity ratio ``e / L``.
    j : float
        Rotary inertia ratio ``J / (m L^3)`` (about the body's centre of mass).
    """

    mu: float
    r: float
    j: float


def plane_tip_body(params: DeviceParams, plane: str, basis: str = "exact") -> TipBody:
    """Tip-body ratios of ``plane`` ('sense' uses J33, 'drive' uses J22).

    ``basis='cantilever'`` returns the bare cantilever (no body).
    """
    if plane not in PLANES:
        raise ValueError(f"plane={plane!r}: must be one of {PLANES}")
    if basis == "cantilever":
        return TipBody(0.0, 0.0, 0.0)
    if basis != "exact":
        raise ValueError(f"basis={basis!r}: must be 'exact' or 'cantilever'")
    mL = params.beam_mass_kg
    L = params.beam_length_m
    J = params.j33_kg_m2 if plane == "sense" else params.j22_kg_m2
    return TipBody(params.body_mass_kg / mL, params.eccentricity_m / L, J / (mL * L**2))


def _basis_at_tip(a):
    """Values at x = L of u1 = cosh-cos, u2 = sinh-sin and derivatives (scaled by L^k / a^k)."""
    ch, sh, c, s = np.cosh(a), np.sinh(a), np.cos(a), np.sin(a)
    # rows: u, u'/(b), u''/(b^2), u'''/(b^3); columns: u1, u2
    return np.array(
        [
            [ch - c, sh - s],
            [sh + s, ch - c],
            [ch + c, sh + s],
            [sh - s, ch + c],
        ]
    )


def _tip_matrix(a: float, body: TipBody) -> np.ndarray:
    """2x2 matrix of the tip conditions acting on (A, B), nondimensional, for a = beta L."""
    U = _basis_at_tip(a)
    u, du, d2u, d3u = U  # du = L phi'/a etc. with lengths scaled by L
    # phi' = (a/L) du, phi'' = (a/L)^2 d2u, phi''' = (a/L)^3 d3u
    # omega^2 M / EI = mu a^4 / L^3 ; omega^2 J / EI = j a^4 / L
    phic = u + body.r * a * du  # phi + e phi'  (e = r L, phi' = a du / L)
    row1 = a**3 * d3u + body.mu * a**4 * phic  # L^3 [phi''' + (M w^2/EI) phi_c]
    row2 = a**2 * d2u - body.mu * a**4 * body.r * phic - body.j * a**4 * a * du  # L^2 [...]
    return np.stack([row1, row2])


def frequency_determinant(a, body: TipBody) -> float:
    """Determinant of the tip conditions; its roots in ``a = beta L`` are the eigenvalues."""
    return float(np.linalg.det(_tip_matrix(float(a), body)))


def notes_frequency_equation(a, body: TipBody):
    """Expanded frequency equation as printed in PHYSICS-NOTES.md (independent check)."""
    mu, r, j = body.mu, body.r, body.j
    c, s, ch, sh = np.cos(a), np.sin(a), np.cosh(a), np.sinh(a)
    return (
        1
        + c * ch
        + mu * a * (c * sh - s * ch)
        - 2 * mu * r * a**2 * s * sh
        - (j + mu * r**2) * a**3 * (s * ch + c * sh)
        + mu * j * a**4 * (1 - c * ch)
    )


@lru_cache(maxsize=256)
def _eigenvalues_cached(body: TipBody, n_modes: int) -> tuple:
    roots = []
    grid = np.linspace(1e-3, 4.0 * (n_modes + 1) + 2.0, 4000 * (n_modes + 1))
    # scale the determinant by cosh(a) to keep it O(1): roots unchanged
    T = _tip_matrix(grid, body)  # vectorised over the grid
    vals = (T[0, 0] * T[1, 1] - T[0, 1] * T[1, 0]) / np.cosh(grid)
    for k in range(len(grid) - 1):
        if vals[k] == 0.0:
            roots.append(grid[k])
        elif np.sign(vals[k]) != np.sign(vals[k + 1]):
            f = lambda x: frequency_determinant(x, body) / np.cosh(x)
            roots.append(brentq(f, grid[k], grid[k + 1], xtol=1e-15, rtol=1e-15, maxiter=200))
        if len(roots) == n_modes:
            break
    if len(roots) < n_modes:  # pragma: no cover - grid is generous
        raise RuntimeError(f"found only {len(roots)} of {n_modes} eigenvalues for {body}")
    return tuple(roots)


def eigenvalues_beta_l(body: TipBody, n_modes: int = 1) -> np.ndarray:
    """First ``n_modes`` roots ``beta L`` of the frequency equation."""
    return np.array(_eigenvalues_cached(body, int(n_modes)))


def natural_frequency_hz(params: DeviceParams, plane: str, mode: int = 1, basis: str = "exact") -> float:
    """Exact natural frequency (Hz) of bending mode ``mode`` in ``plane`` (no bias, no spin)."""
    body = plane_tip_body(params, plane, basis)
    a = eigenvalues_beta_l(body, mode)[mode - 1]
    beta = a / params.beam_length_m
    omega = beta**2 * np.sqrt(params.bending_stiffness_n_m2 / params.beam_mass_per_length_kg_m)
    return float(omega / (2 * np.pi))


@lru_cache(maxsize=8)
def _leggauss(n: int):
    return np.polynomial.legendre.leggauss(n)


def quadrature(length_m: float, n: int = 64):
    """Gauss-Legendre nodes and weights on ``[0, length_m]``."""
    x, w = _leggauss(n)
    return 0.5 * length_m * (x + 1.0), 0.5 * length_m * w


@dataclass(frozen=True)
class ModeShape:
    """A bending mode shape ``phi(x)`` on the beam, normalised to ``phi_c = 1``.

    Attributes
    ----------
    beta_per_m : float
        Wavenumber ``beta`` (1/m).
    coeff_a, coeff_b : float
        ``phi = A (cosh bx - cos bx) + B (sinh bx - sin bx)``.
    length_m : float
        Beam length (m).
    eccentricity_m : float
        Used for the normalisation ``phi(L) + e phi'(L) = 1``.
    """

    beta_per_m: float
    coeff_a: float
    coeff_b: float
    length_m: float
    eccentricity_m: float

    def derivatives(self, x) -> np.ndarray:
        """Array ``(4, len(x))`` of ``phi, phi', phi'', phi'''`` at ``x`` (SI)."""
        b = self.beta_per_m
        bx = b * np.asarray(x, dtype=float)
        ch, sh, c, s = np.cosh(bx), np.sinh(bx), np.cos(bx), np.sin(bx)
        A, B = self.coeff_a, self.coeff_b
        return np.array(
            [
                A * (ch - c) + B * (sh - s),
                b * (A * (sh + s) + B * (ch - c)),
                b**2 * (A * (ch + c) + B * (sh + s)),
                b**3 * (A * (sh - s) + B * (ch + c)),
            ]
        )

    def __call__(self, x):
        return self.derivatives(x)[0]

    @property
    def tip(self) -> np.ndarray:
        """``(phi(L), phi'(L))``: beam-end displacement and slope."""
        d = self.derivatives(np.array([self.length_m]))[:, 0]
        return d[:2]


def mode_shape(params: DeviceParams, plane: str, basis: str = "exact", mode: int = 1) -> ModeShape:
    """Mode shape of ``plane`` in the chosen basis, normalised to unit centre-of-mass displacement."""
    body = plane_tip_body(params, plane, basis)
    a = eigenvalues_beta_l(body, mode)[mode - 1]
    T = _tip_matrix(a, body)
    # null vector of T: use the row with the larger norm
    row = T[0] if np.linalg.norm(T[0]) >= np.linalg.norm(T[1]) else T[1]
    A, B = row[1], -row[0]
    L = params.beam_length_m
    shape = ModeShape(a / L, A, B, L, params.eccentricity_m)
    phi_l, dphi_l = shape.tip
    scale = phi_l + params.eccentricity_m * dphi_l
    return ModeShape(a / L, A / scale, B / scale, L, params.eccentricity_m)
