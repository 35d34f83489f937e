"""IEEE Std 952 gyro error terms as streaming generators of rate error.

Every term produces the error of the *published* samples at the output rate
``fs_hz`` (one sample per output period ``dt = 1/fs_hz``), block by block, with
randomness only from an injected :class:`numpy.random.Generator` (one
generator per term, see :func:`spawn_generators`). Generating a run in blocks
of any size gives bit-identical output to generating it in one block.

Conventions (units in brackets)
-------------------------------
A sample ``y_k`` is the average of the continuous rate over its output period
(integrate-and-dump, what a demodulator followed by an averaging decimator
publishes); the sample represents the period ``[k dt, (k+1) dt)``.

White rate noise / angle random walk ``N`` [rad/s/sqrt(Hz)] = [rad/sqrt(s)]
    Defined by the Allan deviation ``sigma_A(tau) = N / sqrt(tau)`` (IEEE 952
    Annex C: ``sigma^2(tau) = N^2 / tau``) and, equivalently, by the angle
    random walk: the integrated angle error has variance ``N^2 t``.
    Derivation of the per-sample sigma: the mean of ``m`` independent samples
    of variance ``s^2`` has variance ``s^2 / m``, so their Allan variance at
    ``tau = m / fs`` is ``s^2 / m = s^2 / (fs tau)``; equating with
    ``N^2 / tau`` gives ``s = N sqrt(fs)``.
    In PSD terms IEEE 952 writes the rate PSD as ``S(f) = N^2`` together with
    ``sigma^2(tau) = 4 int_0^inf S(f) sin^4(pi f tau)/(pi f tau)^2 df``; the
    factor 4 (not 2) means that ``S`` is the *two-sided* PSD. The one-sided
    PSD of this noise is ``2 N^2``; white noise with one-sided PSD ``N^2``
    band-limited to ``fs/2`` would have only ``N sqrt(fs/2)`` per sample, and
    an Allan deviation ``sqrt(2)`` too small (the usual pitfall).
Bias instability ``B`` [rad/s]
    Flicker (1/f) bias: IEEE 952 two-sided PSD ``B^2 / (2 pi f)`` (one-sided
    ``B^2 / (pi f)``), whose Allan deviation is flat at
    ``sqrt(2 ln 2 / pi) B = 0.6643 B``. Realised as a bank of first-order
    Gauss-Markov (AR(1)) processes with correlation times log-spaced over
    ``[tau_min, tau_max]`` and variances calibrated analytically (non-negative
    least squares on the closed-form Allan variance of each process) so that
    the Allan deviation equals ``0.6643 B`` over the band; the band where it is
    within 2 % is reported (:attr:`BiasInstability.flat_band_s`). For the
    default ``[0.1 s, 1000 s]``, 2 poles per decade, at 400 Hz: within 2 %
    from 0.19 s to 1580 s, within 1 % from 0.22 s to 1340 s; the one-sided
    PSD is within 2 % of ``B^2 / (pi f)`` from ``3 / (2 pi tau_max)`` to
    ``1 / (6 pi tau_min)`` and rolls off outside. Below the band the Allan
    deviation falls with slope +1/2, far above it with slope -1/2.
Rate random walk ``K`` [rad/s/sqrt(s)]
    The rate performs a Wiener process of intensity ``K^2``; samples are exact
    period averages of it, so ``sigma_A(tau) = K sqrt(tau / 3)`` exactly at
    ``tau = m / fs`` (slope +1/2). Non-stationary: its variance grows as
    ``K^2 t`` from zero at the start of the run.
Rate ramp ``R`` [rad/s^2]
    Deterministic drift ``R t`` on every axis (``sigma_A = R tau / sqrt(2)``).
Turn-on bias [rad/s]
    A constant drawn once per run and axis, ``N(0, sigma^2)``.
Quantization, saturation, scale factor, nonlinearity, misalignment
    Deterministic functions, or parameters drawn once per run; see
    :class:`ErrorModelConfig`.

References
----------
.. [1] IEEE Std 952-1997 (R2008), Specification format guide and test
   procedure for single-axis interferometric fiber optic gyros, Annex C.
.. [2] W. J. Riley, Handbook of Frequency Stability Analysis, NIST SP 1065
   (2008).
"""
from __future__ import annotations

import dataclasses
import functools
import hashlib
import math
from dataclasses import dataclass
from numbers import Integral, Real
from typing import Iterable, Mapping, NamedTuple

import numpy as np
from scipy.optimize import nnls
from scipy.signal import lfilter

from gyro_sim.validation import ParameterError

__all__ = [
    "FLICKER_ADEV_FACTOR",
    "spawn_generators",
    "gauss_markov_allan_variance",
    "FlickerBank",
    "flicker_bank",
    "WhiteRateNoiseConfig",
    "WhiteRateNoise",
    "BiasInstabilityConfig",
    "BiasInstability",
    "RateRandomWalkConfig",
    "RateRandomWalk",
    "RateRampConfig",
    "RateRamp",
    "TurnOnBiasConfig",
    "TurnOnBias",
    "QuantizerConfig",
    "Quantizer",
    "quantize_rate",
    "saturate",
    "AxisErrorsConfig",
    "AxisErrors",
    "ErrorModelConfig",
    "ErrorModelOutput",
    "ImuErrorModel",
    "TERM_STREAMS",
]

#: Allan deviation floor of flicker rate noise per unit bias instability,
#: ``sqrt(2 ln 2 / pi) = 0.66428`` (IEEE 952 Annex C).
FLICKER_ADEV_FACTOR = math.sqrt(2.0 * math.log(2.0) / math.pi)

#: Relative tolerance defining the reported flat band of the flicker bank.
FLAT_BAND_TOLERANCE = 0.02

#: Samples processed per internal chunk (bounds memory; output is unaffected).
_CHUNK = 1 << 15

#: Fixed tag inserted in the spawn key of named streams (ASCII "gyro"); keeps
#: them apart from the children of ``SeedSequence.spawn``.
_STREAM_TAG = 0x6779726F

#: Names of the random streams the combined model draws from.
TERM_STREAMS = (
    "white",
    "bias_instability",
    "rate_random_walk",
    "turn_on_bias",
    "scale_factor",
    "misalignment",
    "cross_axis",
)


# --------------------------------------------------------------------------- #
# random streams
# --------------------------------------------------------------------------- #
def _name_key(name: str) -> int:
    digest = hashlib.sha256(name.encode("utf-8")).digest()
    return int.from_bytes(digest[:8], "little")


def spawn_generators(seed_or_seedsequence, names: Iterable[str]) -> dict[str, np.random.Generator]:
    """Independent, reproducible random streams keyed by name.

    Parameters
    ----------
    seed_or_seedsequence : int, sequence of int, numpy.random.SeedSequence or None
        Root entropy. ``None`` draws fresh OS entropy (not reproducible).
    names : iterable of str
        Stream names (e.g. ``"white"``, ``"bias_instability"``).

    Returns
    -------
    dict of str to numpy.random.Generator
        One PCG64 generator per name. The child of name ``s`` is the
        SeedSequence with the root's entropy and spawn key
        ``root.spawn_key + (0x6779726F, h(s))`` where ``h`` is the first 8
        bytes of SHA-256 of the name: the mapping depends only on the root and
        the name, not on the order or the set of names requested (adding a
        term never changes the other streams), and it does not collide with
        the children of ``root.spawn()``.
    """
    if isinstance(seed_or_seedsequence, np.random.SeedSequence):
        root = seed_or_seedsequence
    elif isinstance(seed_or_seedsequence, np.random.Generator):
        raise TypeError("pass a seed or a SeedSequence, not a Generator")
    else:
        root = np.random.SeedSequence(seed_or_seedsequence)
    out: dict[str, np.random.Generator] = {}
    for name in names:
        if not isinstance(name, str):
            raise TypeError(f"stream name {name!r} is not a str")
        child = np.random.SeedSequence(
            entropy=root.entropy,
            spawn_key=tuple(root.spawn_key) + (_STREAM_TAG, _name_key(name)),
            pool_size=root.pool_size,
        )
        out[name] = np.random.Generator(np.random.PCG64(child))
    return out


# --------------------------------------------------------------------------- #
# validation helpers (messages name the field: ``field=value: reason``)
# --------------------------------------------------------------------------- #
def _real(field: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, Real):
        raise ParameterError(field, value, "must be a real number")
    v = float(value)
    if not math.isfinite(v):
        raise ParameterError(field, value, "must be finite")
    return v


def _nonneg(field: str, value) -> float:
    v = _real(field, value)
    if v < 0:
        raise ParameterError(field, value, "must be >= 0")
    return v


def _positive(field: str, value) -> float:
    v = _real(field, value)
    if not v > 0:
        raise ParameterError(field, value, "must be > 0")
    return v


def _check_fs(fs_hz) -> float:
    return _positive("fs_hz", fs_hz)


def _check_n_axes(n_axes) -> int:
    if isinstance(n_axes, bool) or not isinstance(n_axes, Integral) or n_axes < 1:
        raise ParameterError("n_axes", n_axes, "must be a positive integer")
    return int(n_axes)


def _check_n(n) -> int:
    if isinstance(n, bool) or not isinstance(n, Integral) or n < 0:
        raise ParameterError("n", n, "must be a non-negative integer")
    return int(n)


class _Replaceable:
    def replace(self, **changes):
        """Copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


# --------------------------------------------------------------------------- #
# Gauss-Markov Allan variance and the flicker bank
# --------------------------------------------------------------------------- #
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

    The process has autocovariance ``variance * exp(-|t| / corr_time_s)``.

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
        ``None``: continuous-time process averaged over ``tau``,
        ``sigma^2 / u^2 (2u - 3 + 4 e^-u - e^-2u)``, ``u = tau / T``.
        Otherwise the exact Allan variance of the AR(1) sequence
        ``x_k = phi x_{k-1} + w_k``, ``phi = exp(-1 / (fs T))``, sampled at
        ``fs_hz``: ``sigma^2 [m - phi (f(2ma) - 4 f(ma) + 2m f(a)) / (1-phi)^2] / m^2``
        with ``a = 1 / (fs T)`` and ``f(x) = e^-x - 1 + x``.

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
        Correlation times of the processes kept (zero-weight poles dropped).
    unit_variances : tuple of float
        Process variances (rad^2/s^2) per unit ``B^2``; scale by ``B^2``.
    flat_band_s : tuple of float
        ``(tau_lo, tau_hi)`` where the Allan deviation is within
        ``FLAT_BAND_TOLERANCE`` of ``0.6643 B``.
    max_relative_error_in_fit_band : float
        Largest ``|adev / (0.6643 B) - 1|`` over ``[tau_min, tau_max]``.
    """

    corr_times_s: tuple
    unit_variances: tuple
    flat_band_s: tuple
    max_relative_error_in_fit_band: float


def _bank_avar(m_grid: np.ndarray, taus: np.ndarray, weights: np.ndarray, fs_hz: float) -> np.ndarray:
    tau = m_grid / fs_hz
    out = np.zeros_like(tau)
    for T, w in zip(taus, weights):
        out += gauss_markov_allan_variance(tau, T, w, fs_hz)
    return out


@functools.lru_cache(maxsize=64)
def flicker_bank(tau_min_s: float, tau_max_s: float, poles_per_decade: int, fs_hz: float) -> FlickerBank:
    """Calibrate the Gauss-Markov bank of the bias-instability term.

    Correlation times ``T_i`` are log-spaced over ``[tau_min_s, tau_max_s]``
    (``round(decades * poles_per_decade) + 1`` poles). The variances ``w_i``
    solve the non-negative least-squares problem
    ``sum_i AVAR_GM(tau; T_i, w_i) = (2 ln 2 / pi) B^2`` (``B = 1``) on a
    log grid of whole-sample ``tau`` over ``[tau_min_s, tau_max_s]``, with
    the exact sampled-AR(1) Allan variance (:func:`gauss_markov_allan_variance`).
    For equally weighted poles the bank's one-sided PSD tends to
    ``w / (f ln r) = B^2 / (pi f)`` (``r`` the pole ratio); the least
    squares mainly re-weights the end poles so that the Allan floor is flat
    up to the band edges.

    Returns
    -------
    FlickerBank
    """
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


# --------------------------------------------------------------------------- #
# white rate noise
# --------------------------------------------------------------------------- #
@dataclass(frozen=True)
class WhiteRateNoiseConfig(_Replaceable):
    """White rate noise (angle random walk).

    Parameters
    ----------
    angle_random_walk_rad_s_rthz : float
        ``N`` (rad/s/sqrt(Hz) = rad/sqrt(s)), >= 0. Allan deviation
        ``N / sqrt(tau)``; per-sample sigma ``N sqrt(fs)``.
    """

    angle_random_walk_rad_s_rthz: float = 0.0

    def __post_init__(self):
        _nonneg("angle_random_walk_rad_s_rthz", self.angle_random_walk_rad_s_rthz)

    def sample_sigma_rad_s(self, fs_hz: float) -> float:
        """Standard deviation of one published sample, ``N sqrt(fs)`` (rad/s)."""
        return self.angle_random_walk_rad_s_rthz * math.sqrt(_check_fs(fs_hz))


class WhiteRateNoise:
    """Stateless-in-time white rate noise, ``N sqrt(fs)`` per sample.

    Parameters
    ----------
    config : WhiteRateNoiseConfig
    fs_hz : float
        Output rate (Hz).
    n_axes : int
        Number of independent axes (columns).
    rng : numpy.random.Generator
        Private stream of this term.
    """

    def __init__(self, config: WhiteRateNoiseConfig, fs_hz: float, n_axes: int, rng: np.random.Generator):
        self.config = config
        self.fs_hz = _check_fs(fs_hz)
        self.n_axes = _check_n_axes(n_axes)
        self._rng = rng
        self.sigma_rad_s = config.sample_sigma_rad_s(self.fs_hz)

    @property
    def sample_variance_rad2_s2(self) -> float:
        """Variance of one sample, ``N^2 fs`` ((rad/s)^2)."""
        return self.sigma_rad_s**2

    def allan_variance(self, tau_s):
        """Theoretical Allan variance ``N^2 / tau`` ((rad/s)^2)."""
        return self.config.angle_random_walk_rad_s_rthz**2 / np.asarray(tau_s, dtype=float)

    def generate(self, n: int) -> np.ndarray:
        """Next ``n`` samples, shape ``(n, n_axes)`` (rad/s)."""
        n = _check_n(n)
        if self.sigma_rad_s == 0.0:
            return np.zeros((n, self.n_axes))
        return self.sigma_rad_s * self._rng.standard_normal((n, self.n_axes))


# --------------------------------------------------------------------------- #
# bias instability (flicker) as a Gauss-Markov bank
# --------------------------------------------------------------------------- #
@dataclass(frozen=True)
class BiasInstabilityConfig(_Replaceable):
    """Flicker bias (bias instability).

    Parameters
    ----------
    bias_instability_rad_s : float
        ``B`` (rad/s), >= 0. Allan floor ``0.6643 B`` over the flat band.
    bias_instability_tau_min_s, bias_instability_tau_max_s : float
        Range of the correlation times of the Gauss-Markov bank (s),
        ``0 < tau_min < tau_max``. The Allan floor is flat (2 %) from about
        ``2 tau_min`` to ``1.5 tau_max``; outside it the deviation falls
        (slope +1/2 below, -1/2 far above).
    bias_instability_poles_per_decade : int
        Poles per decade of correlation time, in [1, 10]. Two (the default)
        keep the Allan floor within 1 % over most of the band and the PSD
        within 2 % of ``B^2 / (pi f)`` inside it; each pole costs one normal
        draw per sample and axis.
    """

    bias_instability_rad_s: float = 0.0
    bias_instability_tau_min_s: float = 0.1
    bias_instability_tau_max_s: float = 1000.0
    bias_instability_poles_per_decade: int = 2

    def __post_init__(self):
        _nonneg("bias_instability_rad_s", self.bias_instability_rad_s)
        lo = _positive("bias_instability_tau_min_s", self.bias_instability_tau_min_s)
        hi = _positive("bias_instability_tau_max_s", self.bias_instability_tau_max_s)
        if not hi > lo:
            raise ParameterError(
                "bias_instability_tau_max_s", self.bias_instability_tau_max_s,
                f"must be > bias_instability_tau_min_s={self.bias_instability_tau_min_s!r}",
            )
        ppd = self.bias_instability_poles_per_decade
        if isinstance(ppd, bool) or not isinstance(ppd, Integral) or not 1 <= ppd <= 10:
            raise ParameterError("bias_instability_poles_per_decade", ppd, "must be an integer in [1, 10]")

    def bank(self, fs_hz: float) -> FlickerBank:
        """The calibrated bank (for ``B = 1``) at output rate ``fs_hz``."""
        return flicker_bank(
            float(self.bias_instability_tau_min_s), float(self.bias_instability_tau_max_s),
            int(self.bias_instability_poles_per_decade), _check_fs(fs_hz),
        )

    def process_variance_rad2_s2(self, fs_hz: float) -> float:
        """Stationary variance of the bias process, ``B^2 sum w_i`` ((rad/s)^2)."""
        if self.bias_instability_rad_s == 0.0:
            return 0.0
        return self.bias_instability_rad_s**2 * math.fsum(self.bank(fs_hz).unit_variances)


class BiasInstability:
    """Flicker bias generator: a bank of AR(1) processes filtered with ``lfilter``.

    Each process ``x_k = phi x_{k-1} + sigma sqrt(1 - phi^2) e_k`` with
    ``phi = exp(-1 / (fs T))`` starts from its stationary distribution
    (initial state drawn from ``rng`` at construction), so the output is
    stationary with variance ``B^2 sum w_i`` from the first sample.

    Parameters
    ----------
    config : BiasInstabilityConfig
    fs_hz : float
    n_axes : int
    rng : numpy.random.Generator
    """

    def __init__(self, config: BiasInstabilityConfig, fs_hz: float, n_axes: int, rng: np.random.Generator):
        self.config = config
        self.fs_hz = _check_fs(fs_hz)
        self.n_axes = _check_n_axes(n_axes)
        self._rng = rng
        B = config.bias_instability_rad_s
        if B == 0.0:
            self.corr_times_s = np.zeros(0)
            self.process_variances_rad2_s2 = np.zeros(0)
            self.flat_band_s = (float("nan"), float("nan"))
        else:
            bank = config.bank(self.fs_hz)
            self.corr_times_s = np.array(bank.corr_times_s)
            self.process_variances_rad2_s2 = B * B * np.array(bank.unit_variances)
            self.flat_band_s = bank.flat_band_s
        n_p = len(self.corr_times_s)
        self._phi = np.exp(-1.0 / (self.fs_hz * self.corr_times_s))
        self._gain = np.sqrt(self.process_variances_rad2_s2 * -np.expm1(-2.0 / (self.fs_hz * self.corr_times_s)))
        x0 = np.sqrt(self.process_variances_rad2_s2)[:, None] * rng.standard_normal((n_p, self.n_axes)) if n_p else np.zeros((0, self.n_axes))
        # lfilter (transposed direct form II) state: z = phi * x_previous
        self._z = self._phi[:, None] * x0

    @property
    def sample_variance_rad2_s2(self) -> float:
        """Stationary variance of one sample ((rad/s)^2)."""
        return float(math.fsum(self.process_variances_rad2_s2))

    @property
    def state_rad_s(self) -> np.ndarray:
        """Current value of each process, shape ``(n_processes, n_axes)`` (rad/s)."""
        return self._z / self._phi[:, None] if len(self._phi) else self._z.copy()

    def allan_variance(self, tau_s):
        """Exact Allan variance of the sampled bank at ``tau_s`` ((rad/s)^2)."""
        tau = np.asarray(tau_s, dtype=float)
        out = np.zeros_like(tau)
        for T, v in zip(self.corr_times_s, self.process_variances_rad2_s2):
            out = out + gauss_markov_allan_variance(tau, T, v, self.fs_hz)
        return out

    def generate(self, n: int) -> np.ndarray:
        """Next ``n`` samples, shape ``(n, n_axes)`` (rad/s)."""
        n = _check_n(n)
        out = np.zeros((n, self.n_axes))
        n_p = len(self._phi)
        if n_p == 0 or n == 0:
            return out
        e = self._rng.standard_normal((n, n_p, self.n_axes))
        for p in range(n_p):
            y, zf = lfilter([self._gain[p]], [1.0, -self._phi[p]], e[:, p, :], axis=0, zi=self._z[p][None, :])
            self._z[p] = zf[0]
            out += y
        return out


# --------------------------------------------------------------------------- #
# rate random walk
# --------------------------------------------------------------------------- #
@dataclass(frozen=True)
class RateRandomWalkConfig(_Replaceable):
    """Rate random walk.

    Parameters
    ----------
    rate_random_walk_rad_s_rts : float
        ``K`` (rad/s/sqrt(s)), >= 0. Allan deviation ``K sqrt(tau / 3)``.
    """

    rate_random_walk_rad_s_rts: float = 0.0

    def __post_init__(self):
        _nonneg("rate_random_walk_rad_s_rts", self.rate_random_walk_rad_s_rts)


class RateRandomWalk:
    """Rate random walk, period-averaged samples of a Wiener process ``K W(t)``.

    Per period the endpoint increment ``dW`` and the period average of the
    path relative to its start ``I`` are drawn jointly
    (``var dW = K^2 dt``, ``var I = K^2 dt / 3``, ``cov = K^2 dt / 2``), so
    the published samples have ``sigma_A(tau) = K sqrt(tau/3)`` exactly at
    every ``tau = m dt``. The walk starts at 0 at the start of the run.

    Parameters
    ----------
    config : RateRandomWalkConfig
    fs_hz : float
    n_axes : int
    rng : numpy.random.Generator
    """

    def __init__(self, config: RateRandomWalkConfig, fs_hz: float, n_axes: int, rng: np.random.Generator):
        self.config = config
        self.fs_hz = _check_fs(fs_hz)
        self.n_axes = _check_n_axes(n_axes)
        self._rng = rng
        self._scale = config.rate_random_walk_rad_s_rts / math.sqrt(self.fs_hz)
        self._w = np.zeros(self.n_axes)

    @property
    def variance_growth_rad2_s3(self) -> float:
        """``K^2``: the variance of the walk grows by this much per second."""
        return self.config.rate_random_walk_rad_s_rts**2

    def allan_variance(self, tau_s):
        """Theoretical Allan variance ``K^2 tau / 3`` ((rad/s)^2)."""
        return self.config.rate_random_walk_rad_s_rts**2 * np.asarray(tau_s, dtype=float) / 3.0

    def generate(self, n: int) -> np.ndarray:
        """Next ``n`` samples, shape ``(n, n_axes)`` (rad/s)."""
        n = _check_n(n)
        if self._scale == 0.0 or n == 0:
            return np.zeros((n, self.n_axes))
        z = self._rng.standard_normal((n, self.n_axes, 2))
        dw = self._scale * z[:, :, 0]
        avg = self._scale * (0.5 * z[:, :, 0] + z[:, :, 1] / (2.0 * math.sqrt(3.0)))
        path = np.cumsum(np.concatenate([self._w[None, :], dw]), axis=0)
        self._w = path[-1].copy()
        return path[:-1] + avg


# --------------------------------------------------------------------------- #
# rate ramp and turn-on bias
# --------------------------------------------------------------------------- #
@dataclass(frozen=True)
class RateRampConfig(_Replaceable):
    """Rate ramp.

    Parameters
    ----------
    rate_ramp_rad_s2 : float
        ``R`` (rad/s^2), >= 0: the error grows as ``+R t`` on every axis
        (``sigma_A = R tau / sqrt(2)``).
    """

    rate_ramp_rad_s2: float = 0.0

    def __post_init__(self):
        _nonneg("rate_ramp_rad_s2", self.rate_ramp_rad_s2)


class RateRamp:
    """Deterministic ramp; sample ``k`` is the period average ``R (k + 1/2) / fs``.

    Parameters
    ----------
    config : RateRampConfig
    fs_hz : float
    n_axes : int
    """

    def __init__(self, config: RateRampConfig, fs_hz: float, n_axes: int):
        self.config = config
        self.fs_hz = _check_fs(fs_hz)
        self.n_axes = _check_n_axes(n_axes)
        self._k = 0

    def allan_variance(self, tau_s):
        """Theoretical Allan variance ``R^2 tau^2 / 2`` ((rad/s)^2)."""
        return 0.5 * (self.config.rate_ramp_rad_s2 * np.asarray(tau_s, dtype=float)) ** 2

    def generate(self, n: int) -> np.ndarray:
        """Next ``n`` samples, shape ``(n, n_axes)`` (rad/s)."""
        n = _check_n(n)
        k = np.arange(self._k, self._k + n, dtype=float)
        self._k += n
        r = self.config.rate_ramp_rad_s2 * (k + 0.5) / self.fs_hz
        return np.repeat(r[:, None], self.n_axes, axis=1)


@dataclass(frozen=True)
class TurnOnBiasConfig(_Replaceable):
    """Turn-on (run-to-run) bias.

    Parameters
    ----------
    turn_on_bias_sigma_rad_s : float
        Standard deviation (rad/s) of the constant bias drawn once per run and
        axis, >= 0.
    """

    turn_on_bias_sigma_rad_s: float = 0.0

    def __post_init__(self):
        _nonneg("turn_on_bias_sigma_rad_s", self.turn_on_bias_sigma_rad_s)


class TurnOnBias:
    """Constant per-run bias ``N(0, sigma^2)`` per axis, drawn at construction.

    Parameters
    ----------
    config : TurnOnBiasConfig
    n_axes : int
    rng : numpy.random.Generator
    """

    def __init__(self, config: TurnOnBiasConfig, n_axes: int, rng: np.random.Generator):
        self.config = config
        self.n_axes = _check_n_axes(n_axes)
        s = config.turn_on_bias_sigma_rad_s
        self.bias_rad_s = s * rng.standard_normal(self.n_axes) if s > 0 else np.zeros(self.n_axes)

    def generate(self, n: int) -> np.ndarray:
        """``n`` copies of the bias, shape ``(n, n_axes)`` (rad/s)."""
        return np.repeat(self.bias_rad_s[None, :], _check_n(n), axis=0)


# --------------------------------------------------------------------------- #
# quantization and saturation
# --------------------------------------------------------------------------- #
def quantize_rate(x, quantum_rad_s: float) -> np.ndarray:
    """Round each sample to the nearest multiple of ``quantum_rad_s``.

    ``quantum_rad_s = 0`` returns ``x`` unchanged. When the signal moves by
    many quanta between samples the rounding error is close to white and
    uniform, variance ``q^2 / 12``: it adds to the white noise (Allan slope
    -1/2, ``N_q = q / sqrt(12 fs)``), not to a slope -1 term.
    """
    x = np.asarray(x, dtype=float)
    if quantum_rad_s == 0:
        return x.copy()
    return quantum_rad_s * np.rint(x / quantum_rad_s)


def saturate(x, range_rad_s: float | None):
    """Clip to ``[-range_rad_s, +range_rad_s]``.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray of bool)
        Clipped values and the mask of samples beyond the range.
    """
    x = np.asarray(x, dtype=float)
    if range_rad_s is None:
        return x.copy(), np.zeros(x.shape, dtype=bool)
    flags = np.abs(x) > range_rad_s
    return np.clip(x, -range_rad_s, range_rad_s), flags


@dataclass(frozen=True)
class QuantizerConfig(_Replaceable):
    """Output quantizer.

    Parameters
    ----------
    quantum_rad_s : float
        Output quantum ``q`` (rad/s), >= 0 (0 = off).
    quantization_mode : {"rate", "angle"}
        ``"rate"``: each sample is rounded (:func:`quantize_rate`).
        ``"angle"``: the sensor accumulates angle and publishes whole angle
        quanta ``q dt`` per period, carrying the remainder (an
        incremental-angle output); the error is the first difference of an
        angle error uniform in ``+-q dt / 2``: IEEE 952 angle quantization
        noise with ``Q = q dt / sqrt(12)`` (rad), ``sigma_A = sqrt(3) Q / tau``,
        sample variance ``q^2 / 6``. Either form assumes the signal moves
        by many quanta (otherwise the error is deterministic and signal
        dependent).
    """

    quantum_rad_s: float = 0.0
    quantization_mode: str = "rate"

    def __post_init__(self):
        _nonneg("quantum_rad_s", self.quantum_rad_s)
        if self.quantization_mode not in ("rate", "angle"):
            raise ParameterError("quantization_mode", self.quantization_mode, "must be 'rate' or 'angle'")

    def sample_variance_rad2_s2(self) -> float:
        """Variance added per sample (uniform-error model, (rad/s)^2)."""
        q2 = self.quantum_rad_s**2
        return q2 / 12.0 if self.quantization_mode == "rate" else q2 / 6.0


class Quantizer:
    """Stateful quantizer (the state matters only in ``"angle"`` mode).

    Parameters
    ----------
    config : QuantizerConfig
    n_axes : int
    """

    def __init__(self, config: QuantizerConfig, n_axes: int):
        self.config = config
        self.n_axes = _check_n_axes(n_axes)
        self._acc = np.zeros(self.n_axes)   # accumulated angle in quanta of q*dt
        self._count = np.zeros(self.n_axes)  # quanta published so far

    def apply(self, x) -> np.ndarray:
        """Quantize the next block ``x`` of shape ``(n, n_axes)`` (rad/s)."""
        q = self.config.quantum_rad_s
        x = np.asarray(x, dtype=float)
        if q == 0:
            return x.copy()
        if self.config.quantization_mode == "rate":
            return quantize_rate(x, q)
        if x.shape[0] == 0:
            return x.copy()
        acc = np.cumsum(np.concatenate([self._acc[None, :], x / q]), axis=0)
        counts = np.rint(acc)
        counts[0] = self._count
        self._acc = acc[-1].copy()
        self._count = counts[-1].copy()
        return q * np.diff(counts, axis=0)


# --------------------------------------------------------------------------- #
# scale factor, nonlinearity, misalignment / cross-axis sensitivity
# --------------------------------------------------------------------------- #
def _as_axis_tuple(field: str, value):
    if value is None:
        return None
    if isinstance(value, Real) and not isinstance(value, bool):
        return (_real(field, value),)
    try:
        vals = tuple(value)
    except TypeError:
        raise ParameterError(field, value, "must be a number or a sequence of numbers") from None
    if len(vals) not in (1, 3):
        raise ParameterError(field, value, "must have 1 or 3 entries")
    return tuple(_real(field, v) for v in vals)


def _as_matrix(field: str, value):
    if value is None:
        return None
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(field, value, "must be a 3x3 matrix of numbers") from None
    if arr.shape != (3, 3):
        raise ParameterError(field, value, "must be a 3x3 matrix")
    if not np.all(np.isfinite(arr)):
        raise ParameterError(field, value, "must be finite")
    return tuple(tuple(float(v) for v in row) for row in arr)


@dataclass(frozen=True)
class AxisErrorsConfig(_Replaceable):
    """Scale factor, nonlinearity and axis errors.

    The sensed (noise-free) rate is
    ``y_i = (1 + s_i) (A w)_i + FS [c2 u_i^2 + c3 u_i^3]``, ``u_i = (A w)_i / FS``,
    with ``A = I + E`` the axis matrix (row ``i`` is the actual sensitive
    direction of axis ``i``; off-diagonal entries are small misalignment angles
    and cross-axis sensitivities), ``s_i`` the scale-factor error and ``FS``
    the full scale. ``c2`` and ``c3`` are the deviations at full scale as
    fractions of full scale.

    Parameters
    ----------
    scale_factor_sigma_ppm : float
        Sigma (ppm) of ``s_i`` drawn once per run and axis, >= 0.
    scale_factor_error_ppm : float, sequence of 1 or 3 floats, or None
        Explicit signed ``s_i`` (ppm), added to the drawn part; > -1e6.
    nonlinearity_quadratic_fs, nonlinearity_cubic_fs : float
        Explicit signed ``c2``, ``c3`` (fraction of full scale at full scale),
        ``|c| < 1``; need ``full_scale_rad_s``.
    full_scale_rad_s : float or None
        ``FS`` (rad/s), > 0.
    misalignment_sigma_rad : float
        Sigma (rad) of each off-diagonal element of ``E`` (two small angles
        per axis), drawn once per run, >= 0. Triaxial only.
    cross_axis_sigma : float
        Sigma (fraction) of an independent cross-axis sensitivity added to
        each off-diagonal element, drawn once per run, >= 0. Triaxial only.
    axis_matrix : 3x3 sequence or None
        Explicit ``A`` (replaces the drawn ``I + E``; excludes the two sigmas).
    """

    scale_factor_sigma_ppm: float = 0.0
    scale_factor_error_ppm: float | tuple | None = None
    nonlinearity_quadratic_fs: float = 0.0
    nonlinearity_cubic_fs: float = 0.0
    full_scale_rad_s: float | None = None
    misalignment_sigma_rad: float = 0.0
    cross_axis_sigma: float = 0.0
    axis_matrix: tuple | None = None

    def __post_init__(self):
        _nonneg("scale_factor_sigma_ppm", self.scale_factor_sigma_ppm)
        sf = _as_axis_tuple("scale_factor_error_ppm", self.scale_factor_error_ppm)
        if sf is not None and min(sf) <= -1e6:
            raise ParameterError("scale_factor_error_ppm", self.scale_factor_error_ppm, "must be > -1e6 ppm")
        object.__setattr__(self, "scale_factor_error_ppm", sf)
        for name in ("nonlinearity_quadratic_fs", "nonlinearity_cubic_fs"):
            v = _real(name, getattr(self, name))
            if abs(v) >= 1:
                raise ParameterError(name, v, "must satisfy |value| < 1 (fraction of full scale)")
        if self.full_scale_rad_s is not None:
            _positive("full_scale_rad_s", self.full_scale_rad_s)
        if (self.nonlinearity_quadratic_fs or self.nonlinearity_cubic_fs) and self.full_scale_rad_s is None:
            raise ParameterError("full_scale_rad_s", None, "nonlinearity needs a full scale")
        _nonneg("misalignment_sigma_rad", self.misalignment_sigma_rad)
        _nonneg("cross_axis_sigma", self.cross_axis_sigma)
        mat = _as_matrix("axis_matrix", self.axis_matrix)
        if mat is not None and (self.misalignment_sigma_rad or self.cross_axis_sigma):
            raise ParameterError("axis_matrix", mat, "give either axis_matrix or misalignment_sigma_rad/cross_axis_sigma")
        object.__setattr__(self, "axis_matrix", mat)

    @property
    def is_identity(self) -> bool:
        """True when the sensed rate equals the true rate."""
        return (
            self.scale_factor_sigma_ppm == 0 and not self.scale_factor_error_ppm
            and self.nonlinearity_quadratic_fs == 0 and self.nonlinearity_cubic_fs == 0
            and self.misalignment_sigma_rad == 0 and self.cross_axis_sigma == 0
            and self.axis_matrix is None
        )


class AxisErrors:
    """Per-run scale-factor errors and axis matrix, then a memoryless map.

    Parameters
    ----------
    config : AxisErrorsConfig
    n_axes : int
        1 or 3 (axis errors need 3).
    rng_scale_factor, rng_misalignment, rng_cross_axis : numpy.random.Generator
        Private streams for the per-run draws.
    """

    def __init__(self, config: AxisErrorsConfig, n_axes: int, rng_scale_factor, rng_misalignment, rng_cross_axis):
        self.config = config
        self.n_axes = n = _check_n_axes(n_axes)
        if n not in (1, 3):
            raise ParameterError("n_axes", n_axes, "must be 1 or 3")
        if n == 1 and (config.misalignment_sigma_rad or config.cross_axis_sigma or config.axis_matrix is not None):
            raise ParameterError("n_axes", n_axes, "axis_matrix/misalignment/cross-axis terms need n_axes=3")
        s = np.zeros(n)
        if config.scale_factor_sigma_ppm > 0:
            s = s + 1e-6 * config.scale_factor_sigma_ppm * rng_scale_factor.standard_normal(n)
        if config.scale_factor_error_ppm is not None:
            sf = np.array(config.scale_factor_error_ppm)
            if sf.size not in (1, n):
                raise ParameterError("scale_factor_error_ppm", config.scale_factor_error_ppm, f"must have 1 or {n} entries")
            s = s + 1e-6 * sf
        #: scale-factor error per axis (fraction)
        self.scale_factor_error = s
        A = np.eye(n)
        if config.axis_matrix is not None:
            A = np.array(config.axis_matrix, dtype=float)
        elif n == 3:
            off = ~np.eye(3, dtype=bool)
            if config.misalignment_sigma_rad > 0:
                A[off] += config.misalignment_sigma_rad * rng_misalignment.standard_normal(6)
            if config.cross_axis_sigma > 0:
                A[off] += config.cross_axis_sigma * rng_cross_axis.standard_normal(6)
        #: axis matrix ``A`` (row i: sensitive direction of axis i)
        self.axis_matrix = A

    def apply(self, w: np.ndarray) -> np.ndarray:
        """Sensed rate for true rates ``w`` of shape ``(n, n_axes)`` (rad/s)."""
        cfg = self.config
        if cfg.is_identity:
            return np.array(w, dtype=float, copy=True)
        A = self.axis_matrix
        if self.n_axes == 3:
            # explicit fixed-order sums (not BLAS): bit-identical for any block split
            aw = np.empty_like(w)
            for i in range(3):
                aw[:, i] = A[i, 0] * w[:, 0] + A[i, 1] * w[:, 1] + A[i, 2] * w[:, 2]
        else:
            aw = A[0, 0] * w
        y = (1.0 + self.scale_factor_error) * aw
        if cfg.nonlinearity_quadratic_fs or cfg.nonlinearity_cubic_fs:
            fs = cfg.full_scale_rad_s
            u = aw / fs
            y = y + fs * (cfg.nonlinearity_quadratic_fs * u * u + cfg.nonlinearity_cubic_fs * u * u * u)
        return y


# --------------------------------------------------------------------------- #
# combined model
# --------------------------------------------------------------------------- #
@dataclass(frozen=True)
class ErrorModelConfig(_Replaceable):
    """All gyro error terms; every term defaults to off (0 / None).

    Magnitudes (densities, sigmas, ranges, quanta, times) must be finite and
    >= 0 (ranges and times > 0); the explicitly signed coefficients
    (``scale_factor_error_ppm``, ``nonlinearity_*_fs``, ``axis_matrix``)
    must be finite. Violations raise :class:`ValueError` naming the field and
    value.

    Parameters
    ----------
    angle_random_walk_rad_s_rthz : float
        White rate noise ``N`` (rad/s/sqrt(Hz)); per-sample sigma ``N sqrt(fs)``.
    bias_instability_rad_s : float
        ``B`` (rad/s); Allan floor ``0.6643 B``.
    bias_instability_tau_min_s, bias_instability_tau_max_s : float
        Correlation-time range of the flicker bank (s); default 0.1 to 1000.
    bias_instability_poles_per_decade : int
        Default 2.
    rate_random_walk_rad_s_rts : float
        ``K`` (rad/s/sqrt(s)); ``sigma_A = K sqrt(tau/3)``.
    rate_ramp_rad_s2 : float
        ``R`` (rad/s^2); deterministic ``+R t``.
    turn_on_bias_sigma_rad_s : float
        Sigma of the per-run constant bias (rad/s).
    quantum_rad_s : float
        Output quantum (rad/s).
    quantization_mode : {"rate", "angle"}
        See :class:`QuantizerConfig`.
    measurement_range_rad_s : float or None
        Saturation limit (rad/s), also the full scale of the nonlinearity.
    scale_factor_sigma_ppm, scale_factor_error_ppm, nonlinearity_quadratic_fs,
    nonlinearity_cubic_fs, misalignment_sigma_rad, cross_axis_sigma, axis_matrix
        See :class:`AxisErrorsConfig`.
    """

    angle_random_walk_rad_s_rthz: float = 0.0
    bias_instability_rad_s: float = 0.0
    bias_instability_tau_min_s: float = 0.1
    bias_instability_tau_max_s: float = 1000.0
    bias_instability_poles_per_decade: int = 2
    rate_random_walk_rad_s_rts: float = 0.0
    rate_ramp_rad_s2: float = 0.0
    turn_on_bias_sigma_rad_s: float = 0.0
    quantum_rad_s: float = 0.0
    quantization_mode: str = "rate"
    measurement_range_rad_s: float | None = None
    scale_factor_sigma_ppm: float = 0.0
    scale_factor_error_ppm: float | tuple | None = None
    nonlinearity_quadratic_fs: float = 0.0
    nonlinearity_cubic_fs: float = 0.0
    misalignment_sigma_rad: float = 0.0
    cross_axis_sigma: float = 0.0
    axis_matrix: tuple | None = None

    def __post_init__(self):
        if self.measurement_range_rad_s is not None:
            _positive("measurement_range_rad_s", self.measurement_range_rad_s)
        if (self.nonlinearity_quadratic_fs or self.nonlinearity_cubic_fs) and self.measurement_range_rad_s is None:
            field = "nonlinearity_quadratic_fs" if self.nonlinearity_quadratic_fs else "nonlinearity_cubic_fs"
            raise ParameterError(field, getattr(self, field), "needs measurement_range_rad_s (the full scale)")
        # the sub-configs validate their own fields (same names as here)
        self.white()
        self.bias_instability()
        self.rate_random_walk()
        self.rate_ramp()
        self.turn_on_bias()
        self.quantizer()
        axes = self.axis_errors()
        object.__setattr__(self, "scale_factor_error_ppm", axes.scale_factor_error_ppm)
        object.__setattr__(self, "axis_matrix", axes.axis_matrix)

    def white(self) -> WhiteRateNoiseConfig:
        """The white-noise part."""
        return WhiteRateNoiseConfig(self.angle_random_walk_rad_s_rthz)

    def bias_instability(self) -> BiasInstabilityConfig:
        """The bias-instability part."""
        return BiasInstabilityConfig(
            self.bias_instability_rad_s, self.bias_instability_tau_min_s,
            self.bias_instability_tau_max_s, self.bias_instability_poles_per_decade,
        )

    def rate_random_walk(self) -> RateRandomWalkConfig:
        """The rate-random-walk part."""
        return RateRandomWalkConfig(self.rate_random_walk_rad_s_rts)

    def rate_ramp(self) -> RateRampConfig:
        """The rate-ramp part."""
        return RateRampConfig(self.rate_ramp_rad_s2)

    def turn_on_bias(self) -> TurnOnBiasConfig:
        """The turn-on-bias part."""
        return TurnOnBiasConfig(self.turn_on_bias_sigma_rad_s)

    def quantizer(self) -> QuantizerConfig:
        """The quantizer part."""
        return QuantizerConfig(self.quantum_rad_s, self.quantization_mode)

    def axis_errors(self) -> AxisErrorsConfig:
        """The scale-factor / nonlinearity / axis part."""
        return AxisErrorsConfig(
            scale_factor_sigma_ppm=self.scale_factor_sigma_ppm,
            scale_factor_error_ppm=self.scale_factor_error_ppm,
            nonlinearity_quadratic_fs=self.nonlinearity_quadratic_fs,
            nonlinearity_cubic_fs=self.nonlinearity_cubic_fs,
            full_scale_rad_s=self.measurement_range_rad_s,
            misalignment_sigma_rad=self.misalignment_sigma_rad,
            cross_axis_sigma=self.cross_axis_sigma,
            axis_matrix=self.axis_matrix,
        )


class ErrorModelOutput(NamedTuple):
    """Result of :meth:`ImuErrorModel.apply_detailed`.

    Attributes
    ----------
    measured_rad_s : numpy.ndarray
        Published rates ``(n, n_axes)``.
    saturated : numpy.ndarray of bool
        Samples clipped by the measurement range.
    components : dict of str to numpy.ndarray
        Additive parts ``(n, n_axes)`` (rad/s): ``"sensed"`` (true rate through
        scale factor/axes), ``"turn_on_bias"``, ``"rate_ramp"``, ``"white"``,
        ``"bias_instability"``, ``"rate_random_walk"``; their sum, saturated
        and quantized, is ``measured_rad_s``.
    """

    measured_rad_s: np.ndarray
    saturated: np.ndarray
    components: dict


class ImuErrorModel:
    """Streaming gyro error model: true rates in, published rates out.

    Processing of each sample (all terms independent, each from its own stream):
    ``sensed = AxisErrors(true)``; ``+ turn-on bias + ramp + white + bias
    instability + rate random walk``; saturate to the measurement range;
    quantize.

    Parameters
    ----------
    config : ErrorModelConfig or None
        ``None``: everything off (the model is the identity).
    n_axes : int
        1 or 3.
    seed : int, SeedSequence or None
        Root of the streams (:func:`spawn_generators` over
        :data:`TERM_STREAMS`). Ignored for streams given in ``generators``.
    fs_hz : float or None
        Output rate (Hz); bound at the first :meth:`apply` when ``None``.
    generators : mapping of str to numpy.random.Generator, optional
        Explicit streams overriding the spawned ones.

    Notes
    -----
    Per-run draws (turn-on bias, scale factor, axis matrix) happen at
    construction; the noise terms are created when ``fs_hz`` is known.
    Generating a run in blocks of any size is bit-identical to one block.
    """

    def __init__(self, config: ErrorModelConfig | None = None, n_axes: int = 3, seed=0, *,
                 fs_hz: float | None = None, generators: Mapping[str, np.random.Generator] | None = None):
        self.config = config if config is not None else ErrorModelConfig()
        if not isinstance(self.config, ErrorModelConfig):
            raise TypeError("config must be an ErrorModelConfig")
        if isinstance(n_axes, bool) or not isinstance(n_axes, Integral) or n_axes not in (1, 3):
            raise ParameterError("n_axes", n_axes, "must be 1 or 3")
        self.n_axes = int(n_axes)
        gens = spawn_generators(seed, TERM_STREAMS)
        if generators is not None:
            unknown = set(generators) - set(TERM_STREAMS)
            if unknown:
                raise ValueError(f"generators: unknown stream names {sorted(unknown)}; known: {TERM_STREAMS}")
            gens.update(generators)
        self._gens = gens
        cfg = self.config
        self._turn_on = TurnOnBias(cfg.turn_on_bias(), self.n_axes, gens["turn_on_bias"])
        self._axes = AxisErrors(cfg.axis_errors(), self.n_axes, gens["scale_factor"], gens["misalignment"], gens["cross_axis"])
        self._quantizer = Quantizer(cfg.quantizer(), self.n_axes)
        self._fs: float | None = None
        self._white = self._bias = self._rrw = self._ramp = None
        self._passive = self.passive
        self.samples_generated = 0
        if fs_hz is not None:
            self._bind(fs_hz)

    # ----------------------------------------------------------------- state
    def _bind(self, fs_hz) -> None:
        fs = _check_fs(fs_hz)
        if self._fs is None:
            cfg, g, n = self.config, self._gens, self.n_axes
            self._white = WhiteRateNoise(cfg.white(), fs, n, g["white"])
            self._bias = BiasInstability(cfg.bias_instability(), fs, n, g["bias_instability"])
            self._rrw = RateRandomWalk(cfg.rate_random_walk(), fs, n, g["rate_random_walk"])
            self._ramp = RateRamp(cfg.rate_ramp(), fs, n)
            self._fs = fs
        elif fs != self._fs:
            raise ParameterError("fs_hz", fs_hz, f"the model is bound to fs_hz={self._fs!r}")

    @property
    def fs_hz(self) -> float | None:
        """Bound output rate (Hz), ``None`` before the first :meth:`apply`."""
        return self._fs

    @property
    def turn_on_bias_rad_s(self) -> np.ndarray:
        """This run's turn-on bias per axis (rad/s)."""
        return self._turn_on.bias_rad_s.copy()

    @property
    def scale_factor_error(self) -> np.ndarray:
        """This run's scale-factor error per axis (fraction)."""
        return self._axes.scale_factor_error.copy()

    @property
    def axis_matrix(self) -> np.ndarray:
        """This run's axis matrix ``A`` (sensed = diag(1+s) A true)."""
        return self._axes.axis_matrix.copy()

    @property
    def bias_instability_flat_band_s(self) -> tuple:
        """Flat (2 %) band of the bias-instability Allan floor (needs ``fs_hz``)."""
        if self._bias is None:
            raise RuntimeError("fs_hz not bound yet")
        return self._bias.flat_band_s

    # ------------------------------------------------------------ generation
    def _validate(self, true_rate_rad_s):
        x = np.asarray(true_rate_rad_s, dtype=float)
        one_d = x.ndim == 1 and self.n_axes == 1
        if one_d:
            x = x[:, None]
        if x.ndim != 2 or x.shape[1] != self.n_axes:
            raise ValueError(f"true_rate_rad_s: expected shape (n, {self.n_axes}), got {np.shape(true_rate_rad_s)}")
        bad = ~np.isfinite(x)
        if bad.any():
            k, ax = (int(v) for v in np.argwhere(bad)[0])
            raise ValueError(f"true_rate_rad_s[axis {ax}] is not finite (sample {k}: {x[k, ax]!r})")
        return x, one_d

    @property
    def passive(self) -> bool:
        """True when only saturation and quantisation act (no noise, bias or axis terms)."""
        c = self.config
        return (c.angle_random_walk_rad_s_rthz == 0 and c.bias_instability_rad_s == 0
                and c.rate_random_walk_rad_s_rts == 0 and c.rate_ramp_rad_s2 == 0
                and c.turn_on_bias_sigma_rad_s == 0 and c.axis_errors().is_identity)

    def _run(self, x: np.ndarray, detailed: bool):
        n = x.shape[0]
        if not detailed and self._passive:  # fast path (the per-period node call): nothing to generate
            y, sat = saturate(x, self.config.measurement_range_rad_s)
            self.samples_generated += n
            return self._quantizer.apply(y), sat, None
        out = np.empty_like(x)
        sat = np.zeros(x.shape, dtype=bool)
        parts = ("sensed", "turn_on_bias", "rate_ramp", "white", "bias_instability", "rate_random_walk")
        comps = {k: np.empty_like(x) for k in parts} if detailed else None
        rng_ = self.config.measurement_range_rad_s
        for s in range(0, n, _CHUNK):
            e = min(n, s + _CHUNK)
            blk = x[s:e]
            terms = (
                self._axes.apply(blk),
                self._turn_on.generate(e - s),
                self._ramp.generate(e - s),
                self._white.generate(e - s),
                self._bias.generate(e - s),
                self._rrw.generate(e - s),
            )
            y = terms[0] + terms[1]
            for t in terms[2:]:
                y = y + t
            y, flags = saturate(y, rng_)
            out[s:e] = self._quantizer.apply(y)
            sat[s:e] = flags
            if detailed:
                for k, t in zip(parts, terms):
                    comps[k][s:e] = t
        self.samples_generated += n
        return out, sat, comps

    def apply(self, true_rate_rad_s, fs_hz: float) -> np.ndarray:
        """Published rates for the next block of true rates.

        Parameters
        ----------
        true_rate_rad_s : array_like, shape (n, n_axes) (or (n,) when n_axes == 1)
            True body rates (rad/s), one per output period.
        fs_hz : float
            Output rate (Hz); must equal the bound rate after the first call.

        Returns
        -------
        numpy.ndarray
            Measured rates (rad/s), same shape as the input.

        Raises
        ------
        ValueError
            Non-finite input (names the axis) or a changed ``fs_hz``; the
            state is left untouched.
        """
        x, one_d = self._validate(true_rate_rad_s)
        self._bind(fs_hz)
        out, _, _ = self._run(x, False)
        return out[:, 0] if one_d else out

    @property
    def clip_only(self) -> bool:
        """Only the range saturation acts (no noise, bias, axis terms or quantum): :meth:`clip` suffices."""
        return self._passive and self.config.quantizer().quantum_rad_s == 0

    def clip(self, x: np.ndarray):
        """The whole model when :attr:`clip_only`: ``(clipped, saturated)`` (the node's per-period call)."""
        self.samples_generated += x.shape[0]
        rng_ = self.config.measurement_range_rad_s
        if rng_ is None:
            return x.copy(), np.zeros(x.shape, dtype=bool)
        return np.clip(x, -rng_, rng_), np.abs(x) > rng_

    def apply_with_flags(self, true_rate_rad_s, fs_hz: float):
        """Like :meth:`apply`, also returning the saturation flags: ``(measured, saturated)``."""
        x, one_d = self._validate(true_rate_rad_s)
        self._bind(fs_hz)
        out, sat, _ = self._run(x, False)
        return (out[:, 0], sat[:, 0]) if one_d else (out, sat)

    def apply_detailed(self, true_rate_rad_s, fs_hz: float) -> ErrorModelOutput:
        """Like :meth:`apply`, also returning saturation flags and the components."""
        x, one_d = self._validate(true_rate_rad_s)
        self._bind(fs_hz)
        out, sat, comps = self._run(x, True)
        if one_d:
            return ErrorModelOutput(out[:, 0], sat[:, 0], {k: v[:, 0] for k, v in comps.items()})
        return ErrorModelOutput(out, sat, comps)

    # ------------------------------------------------------------- statistics
    def variance_breakdown(self, fs_hz: float) -> dict:
        """Per-term variance figures of the published samples at ``fs_hz``.

        Returns
        -------
        dict
            ``"white_rad2_s2"`` (``N^2 fs``), ``"bias_instability_rad2_s2"``
            (stationary process variance ``B^2 sum w_i``),
            ``"quantization_rad2_s2"`` (``q^2/12`` rate mode, ``q^2/6`` angle
            mode, uniform-error model), ``"stationary_total_rad2_s2"`` (their
            sum, what :meth:`sample_variance_rad2_s2` reports), and the parts
            excluded from it: ``"rrw_variance_growth_rad2_s3"`` (``K^2``: the
            random walk's variance grows as ``K^2 t``, non-stationary),
            ``"turn_on_bias_ensemble_rad2_s2"`` (``sigma^2``, constant within a
            run), ``"rate_ramp_rad_s2"`` (deterministic). Saturation, scale
            factor and axis errors act on the signal, not on the noise.
        """
        fs = _check_fs(fs_hz)
        cfg = self.config
        white = cfg.white().sample_sigma_rad_s(fs) ** 2
        bias = cfg.bias_instability().process_variance_rad2_s2(fs)
        quant = cfg.quantizer().sample_variance_rad2_s2()
        return {
            "white_rad2_s2": white,
            "bias_instability_rad2_s2": bias,
            "quantization_rad2_s2": quant,
            "stationary_total_rad2_s2": white + bias + quant,
            "rrw_variance_growth_rad2_s3": cfg.rate_random_walk_rad_s_rts**2,
            "turn_on_bias_ensemble_rad2_s2": cfg.turn_on_bias_sigma_rad_s**2,
            "rate_ramp_rad_s2": cfg.rate_ramp_rad_s2,
        }

    def sample_variance_rad2_s2(self, fs_hz: float) -> np.ndarray:
        """Variance of the published samples from the stationary terms, per axis.

        White noise (``N^2 fs``) + bias-instability process variance +
        quantization (uniform model). Excludes the rate random walk
        (non-stationary, see :meth:`variance_breakdown`), the turn-on bias and
        ramp (not random within a run) and saturation. This is the honest value
        for ``sensor_msgs/Imu.angular_velocity_covariance`` diagonals.

        Returns
        -------
        numpy.ndarray, shape (n_axes,)
            (rad/s)^2.
        """
        v = self.variance_breakdown(fs_hz)["stationary_total_rad2_s2"]
        return np.full(self.n_axes, v)

    def theoretical_adev(self, taus_s, fs_hz: float) -> np.ndarray:
        """Allan deviation of the error terms at ``taus_s`` (rad/s).

        Sum of the Allan variances of white noise, the sampled flicker bank,
        rate random walk, ramp and, in ``"angle"`` mode, angle quantization
        (``3 Q^2 / tau^2``); rate-mode quantization is counted as white
        (``q^2 / (12 fs tau)``).
        """
        fs = _check_fs(fs_hz)
        cfg = self.config
        tau = np.asarray(taus_s, dtype=float)
        av = cfg.angle_random_walk_rad_s_rthz**2 / tau
        av = av + cfg.rate_random_walk_rad_s_rts**2 * tau / 3.0 + 0.5 * (cfg.rate_ramp_rad_s2 * tau) ** 2
        if cfg.bias_instability_rad_s > 0:
            bank = cfg.bias_instability().bank(fs)
            B2 = cfg.bias_instability_rad_s**2
            for T, w in zip(bank.corr_times_s, bank.unit_variances):
                av = av + gauss_markov_allan_variance(tau, T, B2 * w, fs)
        q = cfg.quantum_rad_s
        if q > 0:
            if cfg.quantization_mode == "rate":
                av = av + q * q / 12.0 / (fs * tau)
            else:
                Q = q / fs / math.sqrt(12.0)
                av = av + 3.0 * Q * Q / tau**2
        return np.sqrt(av)
