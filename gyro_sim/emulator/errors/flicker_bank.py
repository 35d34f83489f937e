"""Design of the Gauss-Markov bank that realises flicker (1/f) rate noise.

Bias instability ``B`` [rad/s] is flicker rate noise: IEEE 952 two-sided PSD
``B^2 / (2 pi f)`` (one-sided ``B^2 / (pi f)``), whose Allan deviation is flat
at ``sqrt(2 ln 2 / pi) B = 0.6643 B`` (:data:`FLICKER_ADEV_FACTOR`). It is
realised as a sum of independent first-order Gauss-Markov (AR(1)) processes
with correlation times ``T_i`` log-spaced over ``[tau_min, tau_max]``; this
module finds their variances ``w_i`` (for ``B = 1``).

Allan variance of one Gauss-Markov process
------------------------------------------
Autocovariance ``sigma^2 exp(-|t| / T)``. Averaged continuously over
``tau`` (``u = tau / T``)::

    AVAR(tau) = sigma^2 / u^2 (2u - 3 + 4 e^-u - e^-2u)

Sampled at ``fs`` as the AR(1) sequence ``x_k = phi x_{k-1} + w_k``,
``phi = exp(-a)``, ``a = 1 / (fs T)``, and averaged over ``m`` samples::

    AVAR(m / fs) = sigma^2 [m - phi (f(2ma) - 4 f(ma) + 2m f(a)) / (1 - phi)^2] / m^2

with ``f(x) = e^-x - 1 + x`` (evaluated by its series below 0.1 to keep full
relative precision). Short averaging (``tau << T``) gives ``2 tau / (3 T)``
(random-walk like), long averaging ``2 T / tau`` (white like).

Calibration
-----------
With ``r`` the pole ratio, equally weighted poles give a one-sided PSD that
tends to ``w / (f ln r)``; ``w = ln r / pi`` would give ``B^2 / (pi f)``. The
bank instead solves the non-negative least-squares problem
``sum_i AVAR_GM(tau; T_i, w_i) = (2 ln 2 / pi)`` on a log grid of whole-sample
``tau`` over ``[2 tau_min, tau_max]``, with the exact sampled Allan variance;
this mainly re-weights the end poles so that the Allan floor stays flat up to
the band edges. Poles with zero weight are dropped.

For the band 0.1 s to 1000 s with 2 poles per decade at 400 Hz the Allan
deviation is within 2 % of ``0.6643 B`` from 0.19 s to 1580 s (within 1 %
from 0.22 s to 1340 s); the one-sided PSD is within 2 % of ``B^2 / (pi f)``
from ``3 / (2 pi tau_max)`` to ``1 / (6 pi tau_min)`` and rolls off outside.
Below the band the Allan deviation falls with slope +1/2, far above it with
slope -1/2. The band within :data:`FLAT_BAND_TOLERANCE` is reported
(:attr:`FlickerBank.flat_band_s`).

References
----------
.. [1] IEEE Std 952-1997 (R2008), Annex C.
.. [2] W. J. Riley, Handbook of Frequency Stability Analysis, NIST SP 1065 (2008).
"""
from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np

__all__ = [
    "FLICKER_ADEV_FACTOR",
    "FLAT_BAND_TOLERANCE",
    "gauss_markov_allan_variance",
    "FlickerBank",
    "flicker_bank",
]

#: Allan deviation floor of flicker rate noise per unit bias instability,
#: ``sqrt(2 ln 2 / pi) = 0.66428`` (IEEE 952 Annex C).
FLICKER_ADEV_FACTOR = math.sqrt(2.0 * math.log(2.0) / math.pi)

#: Relative tolerance defining the reported flat band of the flicker bank.
FLAT_BAND_TOLERANCE = 0.02


def _f1(x: np.ndarray) -> np.ndarray:
    """``exp(-x) - 1 + x`` to full relative precision for x >= 0."""
    x = np.asarray(x, dtype=float)
    shape = x.shape
    x = x.reshape(-1)
    out = np.expm1(-x) + x
    small = x < 0.1
    if np.any(small):
        xs = x[small]
        # alternating series x^2/2 - x^3/6 + ...; truncation < 0.1^15/15! relative
        term = xs * xs / 2.0
        acc = term.copy()
        for k in range(3, 16):
            term = term * (-xs) / k
            acc = acc + term
        out[small] = acc
    return out.reshape(shape)


def gauss_markov_allan_variance(tau_s, corr_time_s: float, variance: float = 1.0, fs_hz: float | None = None):
    """Closed-form Allan variance of a first-order Gauss-Markov process.

    The process has autocovariance ``variance * exp(-|t| / corr_time_s)``;
    the formulas are in the module docstring.

    Parameters
    ----------
    tau_s : array_like
        Averaging times (s). With ``fs_hz`` they are rounded to whole
        samples ``m = round(tau_s * fs_hz) >= 1``.
    corr_time_s : float
        Correlation time ``T`` (s), > 0.
    variance : float
        Process variance ``sigma^2`` (units^2).
    fs_hz : float or None
        Sample rate (Hz). ``None``: the continuous-time process averaged over
        ``tau``. Otherwise the exact Allan variance of the AR(1) sequence
        sampled at ``fs_hz``.

    Returns
    -------
    numpy.ndarray
        Allan variance (units^2), same shape as ``tau_s``.
    """
    tau = np.asarray(tau_s, dtype=float)
    T = float(corr_time_s)
    if fs_hz is None:
        u = tau / T
        with np.errstate(divide="ignore", invalid="ignore"):
            g = 4.0 * _f1(u) - _f1(2.0 * u)
            return variance * g / (u * u)
    m = np.maximum(np.rint(tau * fs_hz), 1.0)
    a = 1.0 / (fs_hz * T)
    phi = math.exp(-a)
    D = -math.expm1(-a)
    bracket = _f1(2.0 * m * a) - 4.0 * _f1(m * a) + 2.0 * m * float(_f1(np.array([a]))[0])
    return variance * (m - phi * bracket / (D * D)) / (m * m)


class FlickerBank(NamedTuple):
    """Gauss-Markov bank realising flicker rate noise for ``B = 1`` rad/s.

    Attributes
    ----------
    corr_times_s : tuple of float
        Correlation times (s) of the processes kept (zero-weight poles dropped).
    unit_variances : tuple of float
        Process variances ((rad/s)^2) per unit ``B^2`` ((rad/s)^2); scale by ``B^2``.
    flat_band_s : tuple of float
        ``(tau_lo, tau_hi)`` (s) where the Allan deviation is within
        :data:`FLAT_BAND_TOLERANCE` of ``0.6643 B``.
    max_relative_error_in_fit_band : float
        Largest ``|adev / (0.6643 B) - 1|`` over the fit grid (dimensionless).
    """

    corr_times_s: tuple
    unit_variances: tuple
    flat_band_s: tuple
    max_relative_error_in_fit_band: float


def _bank_avar(m_grid: np.ndarray, taus: np.ndarray, weights: np.ndarray, fs_hz: float) -> np.ndarray:
    """Allan variance of the bank at ``m_grid`` samples (units of the weights)."""
    tau = m_grid / fs_hz
    out = np.zeros_like(tau)
    for T, w in zip(taus, weights, strict=False):
        out += gauss_markov_allan_variance(tau, T, w, fs_hz)
    return out


@functools.lru_cache(maxsize=64)
def flicker_bank(tau_min_s: float, tau_max_s: float, poles_per_decade: int, fs_hz: float) -> FlickerBank:
    """Calibrate the Gauss-Markov bank of the bias-instability term.

    Parameters
    ----------
    tau_min_s, tau_max_s : float
        Range of the correlation times (s), ``0 < tau_min_s < tau_max_s``.
    poles_per_decade : int
        Poles per decade of correlation time; the bank has
        ``round(decades * poles_per_decade) + 1`` poles before the zero-weight
        ones are dropped.
    fs_hz : float
        Sample (output) rate (Hz), > 0.

    Returns
    -------
    FlickerBank
        The bank for ``B = 1`` rad/s, calibrated by non-negative least squares
        on the exact sampled Allan variance (see the module docstring). Cached.
    """
    from scipy.optimize import nnls  # here, not at import: scipy.optimize costs ~0.15 s

    fs_hz = float(fs_hz)
    decades = math.log10(tau_max_s / tau_min_s)
    n_poles = max(2, int(round(decades * poles_per_decade)) + 1)
    taus = np.geomspace(tau_min_s, tau_max_s, n_poles)
    target = FLICKER_ADEV_FACTOR**2
    m_fit = np.unique(np.maximum(np.rint(np.geomspace(2.0 * tau_min_s, tau_max_s, int(50 * decades) + 2) * fs_hz), 1.0))
    A = np.column_stack([gauss_markov_allan_variance(m_fit / fs_hz, T, 1.0, fs_hz) for T in taus]) / target
    w, _ = nnls(A, np.ones(len(m_fit)), maxiter=50 * n_poles)
    keep = w > 1e-12 * w.max()
    taus, w = taus[keep], w[keep]
    adev_fit = np.sqrt(_bank_avar(m_fit, taus, w, fs_hz) / target)
    max_err = float(np.max(np.abs(adev_fit - 1.0)))
    # flat band on a fine grid from one sample to far beyond tau_max
    m_all = np.unique(np.rint(np.geomspace(1.0, max(100.0 * tau_max_s * fs_hz, 10.0), 2000)))
    rel = np.sqrt(_bank_avar(m_all, taus, w, fs_hz) / target)
    ok = np.abs(rel - 1.0) <= FLAT_BAND_TOLERANCE
    centre = int(np.argmin(np.abs(np.log(m_all / (fs_hz * math.sqrt(tau_min_s * tau_max_s))))))
    if ok[centre]:
        lo = centre
        while lo > 0 and ok[lo - 1]:
            lo -= 1
        hi = centre
        while hi < len(ok) - 1 and ok[hi + 1]:
            hi += 1
        band = (float(m_all[lo] / fs_hz), float(m_all[hi] / fs_hz))
    else:  # pragma: no cover - only for pathological (very narrow) ranges
        band = (float("nan"), float("nan"))
    return FlickerBank(tuple(taus.tolist()), tuple(w.tolist()), band, max_err)
