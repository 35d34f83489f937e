"""Overlapping Allan deviation of rate data and IEEE 952 noise-term readings.

Definitions
-----------
Rate samples ``y_k`` (``k = 0..n-1``) at ``fs`` are integrated to the angle
("phase") sequence ``x_0 = 0, x_j = sum_{k<j} (y_k - mean(y)) / fs``
(``N = n + 1`` points). For an averaging factor ``m`` (``tau = m / fs``) the
overlapping Allan variance is (NIST SP 1065 eq. 11)

    AVAR(tau) = sum_{i=0}^{N-2m-1} (x_{i+2m} - 2 x_{i+m} + x_i)^2 / (2 tau^2 (N - 2m)),

computed here for all columns at once from one cumulative sum. ``N - 2m`` is
the number of overlapping second differences (``n_clusters``, allantools'
``ns``). Only ``m`` with ``N - 2m >= 2`` are evaluated, as in allantools.

Confidence intervals
--------------------
Chi-square intervals ``[adev sqrt(edf / chi2_{(1+p)/2}), adev sqrt(edf / chi2_{(1-p)/2})]``
(SP 1065 eq. 45) with the *simple* equivalent degrees of freedom of SP 1065
Table 5 (Howe, Allan & Barnes; allantools ``edf_simple``), for the noise
type ``alpha`` (exponent of the rate PSD: +2 white PM, +1 flicker PM, 0 white
FM = white rate noise, -1 flicker FM = bias instability, -2 random-walk FM =
rate random walk). The default is white FM (``alpha = 0``). For flicker FM
at ``m = 1`` SP 1065 gives ``2 (N-2)^2 / (2.3 N - 4.9)``; allantools 2024.6
omits the square (its value ~0.87 is not a degree-of-freedom count) and we
follow SP 1065 (Greenhall's exact EDF agrees within 4 %).

Per-run analysis
----------------
:func:`allan_analysis` is the noise step of ``gyro-sim analyze``
(:mod:`gyro_sim.analysis.report`): the ADEV (log-spaced taus) of each axis
of a uniform stretch (the report picks the longest gap-free stretch, or a
settled rest segment when a reference is present, and removes its mean).
Angle random walk (slope -1/2 read at tau = 1 s), bias instability (floor /
0.664) and rate random walk (slope +1/2 read at tau = 3 s) are read off by
:func:`fit_noise_terms`, each with a 1-sigma (68.3 %) chi-square confidence
interval. Slope runs need ``min_points = 3`` points there (two adjacent
points of a short, noisy curve can fake a slope -1 "quantization" run whose
share then hides the ARW line).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from numbers import Real
from typing import Callable, NamedTuple

import numpy as np
from scipy.special import erf
from scipy.stats import chi2

from gyro_sim.validation import ParameterError

__all__ = [
    "ONE_SIGMA_CI",
    "FLICKER_ADEV_FACTOR",
    "averaging_factors",
    "edf_simple",
    "chi2_confidence_interval",
    "AllanResult",
    "overlapping_adev",
    "TermEstimate",
    "NoiseTerms",
    "fit_noise_terms",
    "term_dict",
    "allan_analysis",
]

#: Confidence level of a one-sigma interval, erf(1/sqrt(2)) = 0.6827.
ONE_SIGMA_CI = float(erf(1.0 / math.sqrt(2.0)))

#: Allan deviation floor per unit bias instability, sqrt(2 ln 2 / pi).
FLICKER_ADEV_FACTOR = math.sqrt(2.0 * math.log(2.0) / math.pi)


def averaging_factors(n_samples: int, taus="octave", fs_hz: float = 1.0, *, points_per_decade: int = 10) -> np.ndarray:
    """Averaging factors ``m`` (``tau = m / fs``) valid for ``n_samples`` rate samples.

    Parameters
    ----------
    n_samples : int
        Number of rate samples ``n`` (``N = n + 1`` phase points).
    taus : {"octave", "decade", "log", "all"} or array_like of float
        ``"octave"``: 1, 2, 4, 8, ...; ``"decade"``: 1, 2, 4, 10, 20, 40, ...;
        ``"log"``: about ``points_per_decade`` log-spaced ``m`` per decade;
        ``"all"``: every ``m``; or explicit taus in seconds, rounded to
        ``m = round(tau fs)`` (duplicates removed, sorted), as allantools does.
    fs_hz : float
        Sample rate (Hz).
    points_per_decade : int
        Density of the ``"log"`` grid.

    Returns
    -------
    numpy.ndarray of int
        Sorted unique ``m >= 1`` with at least two overlapping differences,
        i.e. ``n + 1 - 2m >= 2``.
    """
    n = int(n_samples)
    m_max = (n - 1) // 2
    if m_max < 1:
        return np.zeros(0, dtype=np.int64)
    if isinstance(taus, str):
        if taus == "octave":
            m = 2 ** np.arange(0, int(math.floor(math.log2(m_max))) + 1)
        elif taus == "decade":
            k = np.arange(0, int(math.floor(math.log10(m_max))) + 1)
            m = (np.array([1, 2, 4])[None, :] * 10 ** k[:, None]).ravel()
        elif taus == "log":
            m = np.rint(
                np.logspace(0, math.log10(m_max), max(2, int(points_per_decade * math.log10(max(m_max, 10))) + 1))
            )
        elif taus == "all":
            m = np.arange(1, m_max + 1)
        else:
            raise ParameterError("taus", taus, "must be 'octave', 'decade', 'log', 'all' or an array of taus (s)")
    else:
        t = np.asarray(taus, dtype=float).ravel()
        if not np.all(np.isfinite(t)):
            raise ParameterError("taus", taus, "must be finite")
        m = np.rint(t * fs_hz)
    m = np.unique(m.astype(np.int64))
    return m[(m >= 1) & (m <= m_max)]


def edf_simple(n_phase, m, alpha: int = 0):
    """Simple equivalent degrees of freedom of the overlapping Allan variance.

    NIST SP 1065 Table 5 (Howe, Allan & Barnes 1981; Stein 1985).

    Parameters
    ----------
    n_phase : int or array_like
        Number of phase points ``N`` (rate samples + 1).
    m : int or array_like
        Averaging factor.
    alpha : {2, 1, 0, -1, -2}
        Rate-PSD exponent of the dominant noise (0: white rate noise).

    Returns
    -------
    numpy.ndarray
        EDF (>= 1 enforced for the flicker-PM formula outside its range).
    """
    N = np.asarray(n_phase, dtype=float)
    m = np.asarray(m, dtype=float)
    if alpha == 2:
        edf = (N + 1) * (N - 2 * m) / (2 * (N - m))
    elif alpha == 1:
        a = (N - 1) / (2 * m)
        b = (2 * m + 1) * (N - 1) / 4
        with np.errstate(invalid="ignore"):
            edf = np.exp(np.sqrt(np.log(a) * np.log(b)))
        edf = np.where(np.isfinite(edf), edf, 1.0)
    elif alpha == 0:
        edf = (3 * (N - 1) / (2 * m) - 2 * (N - 2) / N) * (4 * m**2 / (4 * m**2 + 5))
    elif alpha == -1:
        edf = np.where(m == 1, 2 * (N - 2) ** 2 / (2.3 * N - 4.9), 5 * N**2 / (4 * m * (N + 3 * m)))
    elif alpha == -2:
        edf = (N - 2) / (m * (N - 3) ** 2) * ((N - 1) ** 2 - 3 * m * (N - 1) + 4 * m**2)
    else:
        raise ParameterError("alpha", alpha, "must be one of 2, 1, 0, -1, -2")
    return np.maximum(edf, 1.0) if alpha == 1 else edf


def chi2_confidence_interval(dev, edf, ci: float = ONE_SIGMA_CI):
    """Chi-square confidence interval of a deviation (SP 1065 eq. 45).

    Parameters
    ----------
    dev : array_like
        Deviations (e.g. ADEV).
    edf : array_like
        Equivalent degrees of freedom (broadcast against ``dev``).
    ci : float
        Two-sided confidence level in (0, 1).

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        Lower and upper bounds.
    """
    if not 0 < ci < 1:
        raise ParameterError("ci", ci, "must lie in (0, 1)")
    dev = np.asarray(dev, dtype=float)
    edf = np.asarray(edf, dtype=float)
    p_lo = (1.0 - ci) / 2.0
    lo = dev * np.sqrt(edf / chi2.ppf(1.0 - p_lo, edf))
    hi = dev * np.sqrt(edf / chi2.ppf(p_lo, edf))
    return lo, hi


@dataclass(frozen=True)
class AllanResult:
    """Overlapping Allan deviation of one or several rate channels.

    Attributes
    ----------
    taus_s : numpy.ndarray, shape (k,)
        Averaging times ``m / fs`` (s).
    m : numpy.ndarray of int, shape (k,)
        Averaging factors.
    adev : numpy.ndarray, shape (k,) or (k, n_axes)
        Overlapping Allan deviation (units of the input rate).
    n_clusters : numpy.ndarray of int, shape (k,)
        Number of overlapping second differences ``N - 2m`` (allantools ``ns``).
    edf : numpy.ndarray, shape (k,)
        Equivalent degrees of freedom (:func:`edf_simple`, noise ``edf_alpha``).
    ci_low, ci_high : numpy.ndarray
        Chi-square confidence bounds at level ``ci`` (same shape as ``adev``).
    ci : float
        Confidence level.
    edf_alpha : int
        Noise type assumed for the EDF.
    fs_hz : float
        Sample rate (Hz).
    n_samples : int
        Number of rate samples per channel.
    """

    taus_s: np.ndarray
    m: np.ndarray
    adev: np.ndarray
    n_clusters: np.ndarray
    edf: np.ndarray
    ci_low: np.ndarray
    ci_high: np.ndarray
    ci: float
    edf_alpha: int
    fs_hz: float
    n_samples: int

    def fit_noise_terms(self, axis: int | None = None, **kwargs):
        """:func:`fit_noise_terms` with this result's length and rate.

        Returns a :class:`NoiseTerms` for 1-D results or when ``axis`` is
        given, else a list with one :class:`NoiseTerms` per axis.
        """
        kw = dict(n_samples=self.n_samples, fs_hz=self.fs_hz, **kwargs)
        if self.adev.ndim == 1:
            return fit_noise_terms(self.taus_s, self.adev, **kw)
        if axis is not None:
            return fit_noise_terms(self.taus_s, self.adev[:, axis], **kw)
        return [fit_noise_terms(self.taus_s, self.adev[:, j], **kw) for j in range(self.adev.shape[1])]


def overlapping_adev(
    rate, fs_hz: float, taus="octave", *, ci: float = ONE_SIGMA_CI, edf_alpha: int = 0, points_per_decade: int = 10
) -> AllanResult:
    """Overlapping Allan deviation of rate (frequency-type) data.

    Parameters
    ----------
    rate : array_like, shape (n,) or (n, n_axes)
        Rate samples (e.g. rad/s) at ``fs_hz``; columns are independent channels.
    fs_hz : float
        Sample rate (Hz).
    taus : str or array_like
        See :func:`averaging_factors`.
    ci : float
        Confidence level of the interval (default one sigma, 0.683).
    edf_alpha : {2, 1, 0, -1, -2}
        Noise type for the EDF (default 0, white rate noise).
    points_per_decade : int
        For ``taus="log"``.

    Returns
    -------
    AllanResult
    """
    if isinstance(fs_hz, bool) or not isinstance(fs_hz, Real) or not math.isfinite(fs_hz) or fs_hz <= 0:
        raise ParameterError("fs_hz", fs_hz, "must be a finite number > 0")
    y = np.asarray(rate, dtype=float)
    one_d = y.ndim == 1
    if one_d:
        y = y[:, None]
    if y.ndim != 2:
        raise ParameterError("rate", y.shape, "must have shape (n,) or (n, n_axes)")
    if not np.all(np.isfinite(y)):
        raise ParameterError("rate", "non-finite values", "must be finite")
    n = y.shape[0]
    m = averaging_factors(n, taus, fs_hz, points_per_decade=points_per_decade)
    # integrated, mean-removed "phase" in units of rate * samples (the 1/fs cancels)
    X = np.zeros((n + 1, y.shape[1]))
    np.cumsum(y - y.mean(axis=0), axis=0, out=X[1:])
    N = n + 1
    avar = np.empty((len(m), y.shape[1]))
    for i, mj in enumerate(m):
        d = X[2 * mj :] - 2.0 * X[mj : N - mj] + X[: N - 2 * mj]
        avar[i] = np.einsum("ij,ij->j", d, d) / (2.0 * mj * mj * (N - 2 * mj))
    adev = np.sqrt(avar)
    n_clusters = N - 2 * m
    edf = edf_simple(N, m, edf_alpha) if len(m) else np.zeros(0)
    lo, hi = chi2_confidence_interval(adev, edf[:, None], ci) if len(m) else (adev.copy(), adev.copy())
    if one_d:
        adev, lo, hi = adev[:, 0], lo[:, 0], hi[:, 0]
    return AllanResult(
        m / float(fs_hz),
        m,
        adev,
        n_clusters,
        np.asarray(edf, dtype=float),
        lo,
        hi,
        float(ci),
        int(edf_alpha),
        float(fs_hz),
        int(n),
    )


# --------------------------------------------------------------------------- #
# noise-term readings
# --------------------------------------------------------------------------- #
@dataclass(frozen=True)
class TermEstimate:
    """One IEEE 952 coefficient read off an Allan deviation curve.

    Attributes
    ----------
    value : float
        The coefficient (units in :class:`NoiseTerms`).
    ci_low, ci_high : float or None
        Chi-square confidence bounds at the requested level (``None`` without
        ``n_samples``/``fs_hz``). Slope lines: the points of one curve are
        strongly correlated, so the 1-sigma error of ``ln adev`` of the fit is
        taken as the weighted mean of the points' ``1/sqrt(2 edf)`` (full
        correlation, conservative) with the EDF of the line's noise type;
        it becomes an effective EDF ``1/(2 sigma^2)``. Bias instability: the
        error of the floor point plus the errors of the subtracted line shares,
        in quadrature. Model error (e.g. a band-limited flicker process) is
        not included.
    tau_range_s : (float, float)
        Range of the points used.
    n_points : int
        Number of points used.
    read_at_tau_s : float
        Where the line/point was read.
    """

    value: float
    ci_low: float | None
    ci_high: float | None
    tau_range_s: tuple
    n_points: int
    read_at_tau_s: float


@dataclass(frozen=True)
class NoiseTerms:
    """IEEE 952 readings (``None``: the term is not visible in the curve).

    For rate input in rad/s:

    Attributes
    ----------
    quantization_rad : TermEstimate or None
        Angle quantization ``Q`` (rad): slope -1 line ``sqrt(3) Q / tau``, read at ``tau = sqrt(3)``.
    arw_rad_s_rthz : TermEstimate or None
        ``N`` (rad/s/sqrt(Hz)): slope -1/2 line ``N / sqrt(tau)``, read at ``tau = 1 s``.
    bias_instability_rad_s : TermEstimate or None
        ``B`` (rad/s): flat minimum / 0.6643 (after removing the fitted lines' share).
    rrw_rad_s_rts : TermEstimate or None
        ``K`` (rad/s/sqrt(s)): slope +1/2 line ``K sqrt(tau/3)``, read at ``tau = 3 s``.
    rate_ramp_rad_s2 : TermEstimate or None
        ``R`` (rad/s^2): slope +1 line ``R tau / sqrt(2)``, read at ``tau = sqrt(2)``.
    local_slope : numpy.ndarray
        Local log-log slope at each input tau (NaN where undetermined).
    """

    quantization_rad: TermEstimate | None
    arw_rad_s_rthz: TermEstimate | None
    bias_instability_rad_s: TermEstimate | None
    rrw_rad_s_rts: TermEstimate | None
    rate_ramp_rad_s2: TermEstimate | None
    local_slope: np.ndarray = field(repr=False)


def _local_slope(lt: np.ndarray, la: np.ndarray, w: np.ndarray, half_width: float) -> np.ndarray:
    s = np.full(len(lt), np.nan)
    for i in range(len(lt)):
        sel = np.abs(lt - lt[i]) <= half_width + 1e-12
        if sel.sum() < 2:
            continue
        x, y, ww = lt[sel], la[sel], w[sel]
        xm = np.average(x, weights=ww)
        ym = np.average(y, weights=ww)
        den = np.sum(ww * (x - xm) ** 2)
        if den > 0:
            s[i] = np.sum(ww * (x - xm) * (y - ym)) / den
    return s


def _runs(mask: np.ndarray):
    """Index arrays of the maximal runs of True."""
    idx = np.flatnonzero(mask)
    if len(idx) == 0:
        return []
    breaks = np.flatnonzero(np.diff(idx) > 1) + 1
    return np.split(idx, breaks)


class _Line(NamedTuple):
    """A slope line of :func:`fit_noise_terms`: its run of points, EDF noise type, shape and read-off tau."""

    run: np.ndarray | None
    alpha: int
    shape: Callable[[np.ndarray], np.ndarray]  # variance per unit coefficient^2 at tau (s)
    read_tau_s: float


def _shape_quantization(tt):
    return 3.0 / tt**2


def _shape_arw(tt):
    return 1.0 / tt


def _shape_rrw(tt):
    return tt / 3.0


def _shape_ramp(tt):
    return 0.5 * tt**2


class _TermFit:
    """The state of one :func:`fit_noise_terms` call: the curve, its regions and the current readings."""

    def __init__(
        self,
        t,
        a,
        n_samples,
        fs_hz,
        ci,
        slope_tol,
        slope_half_width,
        min_points,
        min_edf,
        flat_min_ratio,
        min_flicker_fraction,
        bias_method,
    ):
        self.t, self.a = t, a
        self.ci, self.slope_tol, self.min_points = ci, slope_tol, min_points
        self.flat_min_ratio, self.min_flicker_fraction, self.bias_method = (
            flat_min_ratio,
            min_flicker_fraction,
            bias_method,
        )
        good = np.isfinite(t) & np.isfinite(a) & (t > 0) & (a > 0)
        self.have_edf = n_samples is not None and fs_hz is not None
        if self.have_edf:
            self.N = int(n_samples) + 1
            self.m = np.rint(t * float(fs_hz))
            good &= (self.m >= 1) & (self.N - 2 * self.m >= 2)
            good &= self.edf(0) >= min_edf
        self.good = good
        self.lt = np.log(t)
        la = np.log(a)
        self.slope = np.full(len(t), np.nan)
        self.gi = np.flatnonzero(good)
        if len(self.gi) >= 2:
            gi = self.gi
            self.slope[gi] = _local_slope(self.lt[gi], la[gi], self.edf(0)[gi], math.log(slope_half_width))
        self.usable = good & np.isfinite(self.slope)
        self.w_ff = self.edf(-1)
        self.lines: dict[str, _Line] = {}
        self.coef: dict[str, float | None] = {}  # current coefficient values
        self.floor_b: float | None = None  # current bias instability value
        self.floor_run = None

    def edf(self, alpha):
        """EDF of each point for noise type ``alpha`` (ones without ``n_samples``/``fs_hz``)."""
        if self.have_edf:
            return edf_simple(self.N, self.m, alpha)
        return np.ones_like(self.t)

    def best_run(self, mask, weights):
        """Contiguous run of ``mask`` with the largest total weight (>= min_points)."""
        best = None
        for run in _runs(mask):
            if len(run) < self.min_points:
                continue
            if best is None or np.sum(weights[run]) > np.sum(weights[best]):
                best = run
        return best

    def find_floor(self):
        """The flicker floor: the flat run (tau ratio >= flat_min_ratio) with the most flicker-FM EDF."""
        t = self.t
        flat = self.usable & (np.abs(self.slope) <= self.slope_tol)
        for run in _runs(flat):
            if t[run[-1]] / t[run[0]] < self.flat_min_ratio - 1e-9:
                continue
            if self.floor_run is None or np.sum(self.w_ff[run]) > np.sum(self.w_ff[self.floor_run]):
                self.floor_run = run

    def find_lines(self, split_lo: int, split_hi: int) -> None:
        """Slope-line runs: -1 and -1/2 left of the floor, +1/2 and +1 right of it."""
        idx = np.arange(len(self.t))
        left = self.usable & (idx <= split_lo)
        right = self.usable & (idx >= split_hi)
        s, tol = self.slope, self.slope_tol
        self.lines = {
            "Q": _Line(
                self.best_run(left & (np.abs(s + 1.0) <= tol), self.edf(2)), 2, _shape_quantization, math.sqrt(3.0)
            ),
            "N": _Line(self.best_run(left & (np.abs(s + 0.5) <= tol), self.edf(0)), 0, _shape_arw, 1.0),
            "K": _Line(self.best_run(right & (np.abs(s - 0.5) <= tol), self.edf(-2)), -2, _shape_rrw, 3.0),
            "R": _Line(self.best_run(right & (np.abs(s - 1.0) <= tol), self.edf(-2)), -2, _shape_ramp, math.sqrt(2.0)),
        }
        self.coef = {k: None for k in self.lines}

    def others_var(self, tau, exclude):
        """Variance at ``tau`` of the current readings other than ``exclude``."""
        v = np.zeros_like(np.asarray(tau, dtype=float))
        for k, line in self.lines.items():
            if k != exclude and self.coef[k] is not None:
                v = v + self.coef[k] ** 2 * line.shape(tau)
        if exclude != "B" and self.floor_b is not None:
            v = v + (FLICKER_ADEV_FACTOR * self.floor_b) ** 2
        return v

    def read_line(self, k):
        """Coefficient of line ``k``: EDF-weighted log mean of the points' readings, others' variance removed."""
        run, alpha, shape, _ = self.lines[k]
        if run is None:
            return None
        t, a = self.t, self.a
        w = self.edf(alpha)[run]
        resid = a[run] ** 2 - self.others_var(t[run], k)
        # a point whose residual is not positive carries no information on this term
        ok = resid > 0
        if not np.any(ok):
            return None
        vals = resid[ok] / shape(t[run][ok])
        return float(math.sqrt(math.exp(np.average(np.log(vals), weights=w[ok]))))

    def read_floor(self):
        """``(floor variance, raw variance, (index, read-at tau))`` of the floor, the lines' share removed."""
        if self.floor_run is None:
            return None, None, None
        t, a, run = self.t, self.a, self.floor_run
        # the flat core: away from the bends where the floor meets the lines
        core = run[np.abs(self.slope[run]) <= 0.5 * self.slope_tol]
        if len(core) == 0:
            core = run[1:-1] if len(run) >= 3 else run
        if self.bias_method == "min":
            j = core[int(np.argmin(a[core]))]
            raw_var = float(a[j] ** 2)
            floor_var = raw_var - float(self.others_var(t[j], "B"))
            read_tau = float(t[j])
        else:
            w = self.w_ff[core]
            raw_var = float(np.average(a[core] ** 2, weights=w))
            floor_var = float(np.average(a[core] ** 2 - self.others_var(t[core], "B"), weights=w))
            j = core[int(np.argmax(w))]
            read_tau = float(np.exp(np.average(self.lt[core], weights=w)))
        return (floor_var, raw_var, (j, read_tau))

    def refine(self, rounds: int = 4) -> None:
        """Joint refinement: each reading with the others' variance removed."""
        for _ in range(rounds):
            for k in self.lines:
                self.coef[k] = self.read_line(k)
            fv, rv, _ = self.read_floor()
            self.floor_b = (
                math.sqrt(fv) / FLICKER_ADEV_FACTOR if fv is not None and fv > self.min_flicker_fraction * rv else None
            )

    def line_rel_sigma(self, k):
        """1-sigma relative error of coefficient k, assuming fully correlated points."""
        w = self.edf(self.lines[k].alpha)[self.lines[k].run]
        return float(np.sum(w / np.sqrt(2.0 * w)) / np.sum(w))

    def line_term(self, k):
        """The :class:`TermEstimate` of line ``k`` (None when not read)."""
        run, alpha, shape, read_tau = self.lines[k]
        if self.coef[k] is None:
            return None
        lo = hi = None
        if self.have_edf:
            edf_eff = 1.0 / (2.0 * self.line_rel_sigma(k) ** 2)
            l_, h_ = chi2_confidence_interval(self.coef[k], edf_eff, self.ci)
            lo, hi = float(l_), float(h_)
        t = self.t
        return TermEstimate(self.coef[k], lo, hi, (float(t[run[0]]), float(t[run[-1]])), int(len(run)), float(read_tau))

    def floor_term(self):
        """The bias-instability :class:`TermEstimate` (None when no floor)."""
        if self.floor_b is None:
            return None
        fv, rv, (j, read_tau) = self.read_floor()
        lo = hi = None
        if self.have_edf:
            # variance budget of the floor: the point(s) read plus the subtracted line shares
            var_sd2 = (2.0 * rv / math.sqrt(2.0 * self.w_ff[j])) ** 2
            for k, line in self.lines.items():
                if self.coef[k] is not None:
                    var_sd2 += (2.0 * self.line_rel_sigma(k) * self.coef[k] ** 2 * float(line.shape(read_tau))) ** 2
            rel = math.sqrt(var_sd2) / (2.0 * fv)
            l_, h_ = chi2_confidence_interval(math.sqrt(fv), 1.0 / (2.0 * rel**2), self.ci)
            lo, hi = float(l_) / FLICKER_ADEV_FACTOR, float(h_) / FLICKER_ADEV_FACTOR
        t, run = self.t, self.floor_run
        return TermEstimate(self.floor_b, lo, hi, (float(t[run[0]]), float(t[run[-1]])), int(len(run)), float(read_tau))


def _check_curve(taus_s, adev, bias_method: str) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(taus_s, dtype=float).ravel()
    a = np.asarray(adev, dtype=float).ravel()
    if t.shape != a.shape:
        raise ParameterError("adev", a.shape, f"must match taus_s shape {t.shape}")
    if len(t) > 1 and not np.all(np.diff(t) > 0):
        raise ParameterError("taus_s", "not increasing", "must be strictly increasing")
    if bias_method not in ("min", "mean"):
        raise ParameterError("bias_method", bias_method, "must be 'min' or 'mean'")
    return t, a


def fit_noise_terms(
    taus_s,
    adev,
    *,
    n_samples: int | None = None,
    fs_hz: float | None = None,
    ci: float = ONE_SIGMA_CI,
    slope_tol: float = 0.1,
    slope_half_width: float = 2.0,
    min_points: int = 2,
    min_edf: float = 4.0,
    flat_min_ratio: float = 3.0,
    min_flicker_fraction: float = 0.25,
    bias_method: str = "min",
) -> NoiseTerms:
    """Read IEEE 952 noise coefficients off an Allan deviation curve.

    Method
    ------
    1. Local slope: weighted least-squares slope of ``ln adev`` vs ``ln tau``
       over points within a factor ``slope_half_width`` either side.
    2. Points with white-FM EDF < ``min_edf`` are unreliable and ignored
       (needs ``n_samples`` and ``fs_hz``; otherwise all points are used).
    3. Bias instability: the contiguous run of points with
       ``|slope| <= slope_tol`` spanning a tau ratio >= ``flat_min_ratio``
       with the most EDF. Within its flat core (``|slope| <= slope_tol / 2``)
       the minimum (``bias_method="min"``, the IEEE 952 reading; biased low
       by about one point-sigma on a long noisy floor) or the EDF-weighted
       mean variance (``"mean"``) is the floor.
    4. Slope lines: the most informative contiguous run (sum of EDF) with
       slope within ``slope_tol`` of -1 (quantization) or -1/2 (ARW) left of
       the floor (or of the overall minimum when no floor is found), +1/2
       (RRW) or +1 (ramp) right of it, with >= ``min_points`` points. The
       coefficient is the EDF-weighted mean of the per-point readings in log
       space (a fixed-slope line fit).
    5. The floor's variance minus the share of the fitted lines at that tau,
       over ``0.6643^2``, gives ``B^2``; when that share leaves less than
       ``min_flicker_fraction`` of the floor variance, the "floor" is just the
       crossing of two lines and ``B`` is reported as ``None``.

    Parameters
    ----------
    taus_s : array_like
        Averaging times (s), increasing.
    adev : array_like
        Allan deviation at ``taus_s`` (e.g. rad/s).
    n_samples, fs_hz : int, float, optional
        Length and rate of the data; enable EDF weights and confidence intervals.
    ci : float
        Confidence level of the intervals.
    slope_tol, slope_half_width, min_points, min_edf, flat_min_ratio, min_flicker_fraction
        Robustness settings (see Method).
    bias_method : {"min", "mean"}

    Returns
    -------
    NoiseTerms
    """
    t, a = _check_curve(taus_s, adev, bias_method)
    fit = _TermFit(
        t,
        a,
        n_samples,
        fs_hz,
        ci,
        slope_tol,
        slope_half_width,
        min_points,
        min_edf,
        flat_min_ratio,
        min_flicker_fraction,
        bias_method,
    )
    fit.find_floor()
    if fit.floor_run is not None:
        split_lo, split_hi = fit.floor_run[0], fit.floor_run[-1]
    else:
        if not np.any(fit.good):
            return NoiseTerms(None, None, None, None, None, fit.slope)
        j = fit.gi[int(np.argmin(a[fit.gi]))]
        split_lo = split_hi = j
    fit.find_lines(split_lo, split_hi)
    fit.refine()
    q_est, n_est, k_est, r_est = (fit.line_term(k) for k in ("Q", "N", "K", "R"))
    return NoiseTerms(q_est, n_est, fit.floor_term(), k_est, r_est, fit.slope)


# --------------------------------------------------------------------------- #
# one run's noise analysis (the report's noise step)
# --------------------------------------------------------------------------- #
def term_dict(te: TermEstimate | None) -> dict | None:
    """A :class:`TermEstimate` as a JSON-ready dict (same keys; None stays None)."""
    if te is None:
        return None
    return {
        "value": te.value,
        "ci_low": te.ci_low,
        "ci_high": te.ci_high,
        "tau_range_s": list(te.tau_range_s),
        "n_points": te.n_points,
        "read_at_tau_s": te.read_at_tau_s,
    }


def allan_analysis(
    rate: np.ndarray, fs_hz: float, axes, points_per_decade: int = 10, ci: float = ONE_SIGMA_CI, min_points: int = 3
):
    """Allan deviation and IEEE 952 noise terms of each axis of one run (see "Per-run analysis").

    Parameters
    ----------
    rate : numpy.ndarray, shape (n, 3)
        Rates (rad/s) of a uniform, gap-free stretch (mean already removed by the report).
    fs_hz : float
        Sample rate (Hz).
    axes : sequence of int
        Columns analysed.
    points_per_decade : int
        Density of the log-spaced taus.
    ci : float
        Confidence level of the bands and term intervals (default one sigma).
    min_points : int
        Points a slope run needs (:func:`fit_noise_terms`).

    Returns
    -------
    (AllanResult, dict)
        The ADEV of the ``axes`` columns, and per axis index ``{"taus_s" (s), "adev", "ci_low",
        "ci_high" (rad/s), "arw_rad_s_rthz", "bias_instability_rad_s", "rrw_rad_s_rts",
        "quantization_rad", "rate_ramp_rad_s2"}`` with each term a :func:`term_dict` (None: not
        resolved, and all None for a constant channel).
    """
    res = overlapping_adev(rate[:, list(axes)], fs_hz, taus="log", ci=ci, points_per_decade=points_per_decade)
    out = {}
    for k, i in enumerate(axes):
        if not np.any(res.adev[:, k] > 0):  # a constant channel: no noise to read
            out[i] = {
                "taus_s": res.taus_s,
                "adev": res.adev[:, k],
                "ci_low": res.ci_low[:, k],
                "ci_high": res.ci_high[:, k],
                "arw_rad_s_rthz": None,
                "bias_instability_rad_s": None,
                "rrw_rad_s_rts": None,
                "quantization_rad": None,
                "rate_ramp_rad_s2": None,
            }
            continue
        nt = res.fit_noise_terms(axis=k, ci=ci, min_points=min_points)
        out[i] = {
            "taus_s": res.taus_s,
            "adev": res.adev[:, k],
            "ci_low": res.ci_low[:, k],
            "ci_high": res.ci_high[:, k],
            "arw_rad_s_rthz": term_dict(nt.arw_rad_s_rthz),
            "bias_instability_rad_s": term_dict(nt.bias_instability_rad_s),
            "rrw_rad_s_rts": term_dict(nt.rrw_rad_s_rts),
            "quantization_rad": term_dict(nt.quantization_rad),
            "rate_ramp_rad_s2": term_dict(nt.rate_ramp_rad_s2),
        }
    return res, out
