"""The stochastic IEEE 952 rate-noise processes: white rate noise, bias instability, rate random walk.

Each generator produces the error of the published samples at the output rate
``fs_hz`` (sample ``k`` is the average of the continuous rate over
``[k dt, (k+1) dt)``, ``dt = 1 / fs_hz``), block by block, from its own
:class:`numpy.random.Generator`; generating a run in blocks of any size is
bit-identical to one block. The terms read a sensor-neutral
:class:`~gyro_sim.emulator.errors.spec.TermSpec` (or a sensor configuration
through its ``term_spec()``): the equations below are written for the gyro
(unit rad/s) and hold unchanged for the accelerometer (unit m/s^2, IEEE 1293:
velocity random walk ``N`` [m/s^2/sqrt(Hz)] = [m/s/sqrt(s)], bias instability
``B`` [m/s^2], acceleration random walk ``K`` [m/s^2/sqrt(s)]).

White rate noise / angle random walk ``N`` [rad/s/sqrt(Hz)] = [rad/sqrt(s)]
    Defined by the Allan deviation ``sigma_A(tau) = N / sqrt(tau)`` (IEEE 952
    Annex C: ``sigma^2(tau) = N^2 / tau``) and, equivalently, by the angle
    random walk: the integrated angle error has variance ``N^2 t``.
    Per-sample sigma: the mean of ``m`` independent samples of variance
    ``s^2`` has variance ``s^2 / m``, so their Allan variance at
    ``tau = m / fs`` is ``s^2 / m = s^2 / (fs tau)``; equating with
    ``N^2 / tau`` gives ``s = N sqrt(fs)``.
    In PSD terms IEEE 952 writes the rate PSD as ``S(f) = N^2`` together with
    ``sigma^2(tau) = 4 int_0^inf S(f) sin^4(pi f tau)/(pi f tau)^2 df``; the
    factor 4 (not 2) means that ``S`` is the *two-sided* PSD. The one-sided
    PSD of this noise is ``2 N^2``; white noise with one-sided PSD ``N^2``
    band-limited to ``fs/2`` would have only ``N sqrt(fs/2)`` per sample, and
    an Allan deviation ``sqrt(2)`` too small (the usual pitfall).
Bias instability ``B`` [rad/s]
    Flicker bias realised by the Gauss-Markov bank of
    :mod:`gyro_sim.emulator.errors.flicker_bank` (Allan floor ``0.6643 B``).
    Each process ``x_k = phi x_{k-1} + sigma sqrt(1 - phi^2) e_k``,
    ``phi = exp(-1 / (fs T))``, starts from its stationary distribution, so
    the sum is stationary with variance ``B^2 sum w_i`` from the first sample.
Rate random walk ``K`` [rad/s/sqrt(s)]
    The rate performs a Wiener process ``K W(t)`` starting at 0. Per period
    the endpoint increment ``dW`` and the period average ``I`` of the path
    relative to its start are drawn jointly (``var dW = K^2 dt``,
    ``var I = K^2 dt / 3``, ``cov = K^2 dt / 2``), so the samples are exact
    period averages and ``sigma_A(tau) = K sqrt(tau / 3)`` exactly at
    ``tau = m dt`` (a point-sampled walk would give ``K sqrt(tau / 2)`` at
    ``m = 1``). Non-stationary: its variance grows as ``K^2 t``.
"""
from __future__ import annotations

import math

import numpy as np

from gyro_sim.emulator.dsp import lfilter  # scipy.signal.lfilter, without its import for short runs
from gyro_sim.emulator.errors.flicker_bank import FlickerBank, flicker_bank
from gyro_sim.emulator.errors.spec import TermSpec, as_term_spec
from gyro_sim.validation import integer, positive

#: blocks of at most this many samples run the vectorised recursion (:meth:`BiasInstability._recur`)
_SHORT_BLOCK = 16

__all__ = [
    "white_sample_sigma",
    "white_sample_sigma_rad_s",
    "bias_instability_bank",
    "bias_instability_variance",
    "bias_instability_variance_rad2_s2",
    "WhiteRateNoise",
    "BiasInstability",
    "RateRandomWalk",
]


# --------------------------------------------------------------------------- #
# white rate noise
# --------------------------------------------------------------------------- #
def white_sample_sigma(config: TermSpec, fs_hz: float) -> float:
    """Standard deviation of one published sample of white noise, ``N sqrt(fs)`` (the sensor's unit).

    Parameters
    ----------
    config : TermSpec or a sensor configuration
        Reads ``white_density`` (``N``: the gyro's ``angle_random_walk_rad_s_rthz``, rad/s/sqrt(Hz);
        the accelerometer's ``velocity_random_walk_m_s2_rthz``, m/s^2/sqrt(Hz)).
    fs_hz : float
        Output rate (Hz), > 0.
    """
    return as_term_spec(config).white_density * math.sqrt(positive("fs_hz", fs_hz))


#: the gyro's name of :func:`white_sample_sigma` (rad/s for a gyro configuration)
white_sample_sigma_rad_s = white_sample_sigma


class WhiteRateNoise:
    """Stateless-in-time white rate noise, ``N sqrt(fs)`` per sample.

    Parameters
    ----------
    config : TermSpec or a sensor configuration
        Reads ``white_density``.
    fs_hz : float
        Output rate (Hz).
    n_axes : int
        Number of independent axes (columns), >= 1.
    rng : numpy.random.Generator
        Private stream of this term.
    """

    def __init__(self, config: TermSpec, fs_hz: float, n_axes: int, rng: np.random.Generator):
        self.config = config
        self.fs_hz = positive("fs_hz", fs_hz)
        self.n_axes = integer("n_axes", n_axes, 1)
        self._rng = rng
        self.sigma_rad_s = white_sample_sigma(config, self.fs_hz)  # the sensor's unit (rad/s for the gyro)

    @property
    def sample_variance_rad2_s2(self) -> float:
        """Variance of one sample, ``N^2 fs`` ((rad/s)^2)."""
        return self.sigma_rad_s**2

    def generate(self, n: int) -> np.ndarray:
        """Next ``n`` samples, shape ``(n, n_axes)`` (rad/s)."""
        n = integer("n", n, 0)
        if self.sigma_rad_s == 0.0:
            return np.zeros((n, self.n_axes))
        return self.sigma_rad_s * self._rng.standard_normal((n, self.n_axes))


# --------------------------------------------------------------------------- #
# bias instability (flicker) as a Gauss-Markov bank
# --------------------------------------------------------------------------- #
def bias_instability_bank(config: TermSpec, fs_hz: float) -> FlickerBank:
    """The calibrated flicker bank (for ``B = 1`` unit) of ``config`` at output rate ``fs_hz``.

    Parameters
    ----------
    config : TermSpec or a sensor configuration
        Reads ``bias_instability_tau_min_s``, ``bias_instability_tau_max_s`` (s)
        and ``bias_instability_poles_per_decade``.
    fs_hz : float
        Output rate (Hz), > 0.
    """
    spec = as_term_spec(config)
    return flicker_bank(
        float(spec.bias_instability_tau_min_s), float(spec.bias_instability_tau_max_s),
        int(spec.bias_instability_poles_per_decade), positive("fs_hz", fs_hz),
    )


def bias_instability_variance(config: TermSpec, fs_hz: float) -> float:
    """Stationary variance of the bias-instability process, ``B^2 sum w_i`` (the sensor's unit squared).

    Parameters
    ----------
    config : TermSpec or a sensor configuration
        Reads ``bias_instability`` (``B``: rad/s for the gyro, m/s^2 for the accelerometer) and the bank
        parameters.
    fs_hz : float
        Output rate (Hz), > 0.
    """
    spec = as_term_spec(config)
    if spec.bias_instability == 0.0:
        return 0.0
    return spec.bias_instability**2 * math.fsum(bias_instability_bank(spec, fs_hz).unit_variances)


#: the gyro's name of :func:`bias_instability_variance` ((rad/s)^2 for a gyro configuration)
bias_instability_variance_rad2_s2 = bias_instability_variance


class BiasInstability:
    """Flicker bias generator: a bank of AR(1) processes filtered with ``lfilter``.

    The initial state of every process is drawn from ``rng`` at construction
    (stationary start).

    Parameters
    ----------
    config : TermSpec or a sensor configuration
        Reads ``bias_instability`` and the bank parameters.
    fs_hz : float
        Output rate (Hz).
    n_axes : int
        Number of independent axes, >= 1.
    rng : numpy.random.Generator
        Private stream of this term.

    Attributes
    ----------
    corr_times_s : numpy.ndarray
        Correlation times of the processes (s); empty when ``B = 0``.
    process_variances_rad2_s2 : numpy.ndarray
        Variances of the processes ((rad/s)^2).
    flat_band_s : tuple of float
        Band (s) where the Allan floor is within 2 % of ``0.6643 B``
        (NaN when ``B = 0``).
    """

    def __init__(self, config: TermSpec, fs_hz: float, n_axes: int, rng: np.random.Generator):
        self.config = config
        self.fs_hz = positive("fs_hz", fs_hz)
        self.n_axes = integer("n_axes", n_axes, 1)
        self._rng = rng
        spec = as_term_spec(config)
        B = spec.bias_instability
        if B == 0.0:
            self.corr_times_s = np.zeros(0)
            self.process_variances_rad2_s2 = np.zeros(0)
            self.flat_band_s = (float("nan"), float("nan"))
        else:
            bank = bias_instability_bank(spec, self.fs_hz)
            self.corr_times_s = np.array(bank.corr_times_s)
            self.process_variances_rad2_s2 = B * B * np.array(bank.unit_variances)
            self.flat_band_s = bank.flat_band_s
        n_p = len(self.corr_times_s)
        self._phi = np.exp(-1.0 / (self.fs_hz * self.corr_times_s))
        self._gain = np.sqrt(self.process_variances_rad2_s2 * -np.expm1(-2.0 / (self.fs_hz * self.corr_times_s)))
        if n_p:
            x0 = np.sqrt(self.process_variances_rad2_s2)[:, None] * rng.standard_normal((n_p, self.n_axes))
        else:
            x0 = np.zeros((0, self.n_axes))
        # lfilter (transposed direct form II) state: z = phi * x_previous
        self._z = self._phi[:, None] * x0

    @property
    def sample_variance_rad2_s2(self) -> float:
        """Stationary variance of one sample ((rad/s)^2)."""
        return float(math.fsum(self.process_variances_rad2_s2))

    def generate(self, n: int) -> np.ndarray:
        """Next ``n`` samples, shape ``(n, n_axes)`` (rad/s)."""
        n = integer("n", n, 0)
        out = np.zeros((n, self.n_axes))
        n_p = len(self._phi)
        if n_p == 0 or n == 0:
            return out
        e = self._rng.standard_normal((n, n_p, self.n_axes))
        if n <= _SHORT_BLOCK:  # the node's per-period calls: every pole and axis at once
            return self._recur(e, out)
        for p in range(n_p):
            y, zf = lfilter([self._gain[p]], [1.0, -self._phi[p]], e[:, p, :], axis=0, zi=self._z[p][None, :])
            self._z[p] = zf[0]
            out += y
        return out

    def _recur(self, e: np.ndarray, out: np.ndarray) -> np.ndarray:
        """The recursion ``lfilter`` runs per pole (transposed direct form II of ``g / (1 - phi q^-1)``:
        ``y = z + g e``, ``z = phi y``), for all poles and axes at once, one sample at a time; the poles
        are summed in order (``cumsum`` is sequential, as ``out += y`` pole by pole): bit-identical to
        the per-pole ``lfilter`` path, without its per-call overhead (9 calls per sample at 2 poles per
        decade)."""
        g, phi, z = self._gain[:, None], self._phi[:, None], self._z
        for k in range(e.shape[0]):
            y = z + g * e[k]
            z = phi * y
            out[k] = np.cumsum(y, axis=0)[-1]
        self._z = z
        return out


# --------------------------------------------------------------------------- #
# rate random walk
# --------------------------------------------------------------------------- #
class RateRandomWalk:
    """Rate random walk: period-averaged samples of a Wiener process ``K W(t)`` from 0.

    Parameters
    ----------
    config : TermSpec or a sensor configuration
        Reads ``random_walk`` (``K``: the gyro's ``rate_random_walk_rad_s_rts``, rad/s/sqrt(s); the
        accelerometer's ``acceleration_random_walk_m_s2_rts``, m/s^2/sqrt(s)).
    fs_hz : float
        Output rate (Hz).
    n_axes : int
        Number of independent axes, >= 1.
    rng : numpy.random.Generator
        Private stream of this term.
    """

    def __init__(self, config: TermSpec, fs_hz: float, n_axes: int, rng: np.random.Generator):
        self.config = config
        self.fs_hz = positive("fs_hz", fs_hz)
        self.n_axes = integer("n_axes", n_axes, 1)
        self._rng = rng
        self._scale = as_term_spec(config).random_walk / math.sqrt(self.fs_hz)
        self._w = np.zeros(self.n_axes)

    def generate(self, n: int) -> np.ndarray:
        """Next ``n`` samples, shape ``(n, n_axes)`` (rad/s)."""
        n = integer("n", n, 0)
        if self._scale == 0.0 or n == 0:
            return np.zeros((n, self.n_axes))
        z = self._rng.standard_normal((n, self.n_axes, 2))
        dw = self._scale * z[:, :, 0]
        avg = self._scale * (0.5 * z[:, :, 0] + z[:, :, 1] / (2.0 * math.sqrt(3.0)))
        path = np.cumsum(np.concatenate([self._w[None, :], dw]), axis=0)
        self._w = path[-1].copy()
        return path[:-1] + avg
