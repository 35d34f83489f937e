"""Noise of the settled segments: block means, the variance of a segment mean, and the ARW.

The scale-factor fit (:mod:`gyro_sim.analysis.scale_factor`) needs the variance of each settled
segment's mean; the report's angle random walk is the same number seen per unit time. Both come
from one estimate per axis.

Model
-----
The output noise ``e_k`` (mean removed per segment) is stationary with autocovariance
``gamma_k``. The mean of ``n`` consecutive samples has the variance

    v(n) = (1 / n^2) sum_{|k| < n} (n - |k|) gamma_k = (S0(n) n - D(n)) / n^2,
    S0(n) = sum_{|k| < n} gamma_k,   D(n) = 2 sum_{k=1}^{n-1} k gamma_k,

and for ``n`` well past the correlation ``v(n) -> S0 / n``, ``S0 = sum_k gamma_k``: the white level
at low frequency, the angle random walk ``N = sqrt(S0 / fs)`` (rad/s/sqrt(Hz); the variance of a
mean over ``T`` seconds is ``N^2 / T``, IEEE 952).

Estimate
--------
1. ``gamma_k``: autocovariance of the settled parts, pooled
   (:func:`gyro_sim.analysis.dynamics_id.noise_autocovariance`); ``M`` is Sokal's automatic
   window, the smallest ``M`` with ``M >= c tau_int(M)``, ``tau_int(M) = 1 + 2 sum_{k<=M} rho_k``
   (A. Sokal, *Monte Carlo methods in statistical mechanics*, 1996, sec. 3), ``c = 3``. It only
   sets the block length: past ``M`` the correlation is gone.
2. Block means: every settled part is cut into ``m_s`` blocks of ``b`` samples,
   ``b = max(round(0.1 s fs), 2 M, 2)``; the pooled variance of the block means about their
   segment's mean, ``s^2 = sum (B - B_s)^2 / nu``, ``nu = sum (m_s - 1)``, estimates ``v(b)``
   with ``nu`` degrees of freedom (``nu s^2 / v(b) ~ chi^2_nu`` for Gaussian noise, the blocks
   being independent when ``b >= 2 M``: adjacent block means correlate by ``D / (2 S0 b)``,
   under 1 % for the default device, whose ``tau_int`` is 4.2 samples at 400 Hz).
3. ``S0 = b s^2`` and ``v(n) = b s^2 / n``. Both leave out ``D(b) / b``: ``S0`` is low by the
   fraction ``D(b) / (b S0)``, 0.5-2 % for the default device (``D / S0`` = 0.2-0.9 samples, a
   sum weighted by the lag that even 1000 s of data pin down only to +-0.4), i.e. the ARW by
   half that, against its scatter of 8 % on a 10 s run; ``v(n)`` is then exact at ``n = b`` and
   high by less than ``D / (b S0)`` for longer segments. Estimating ``D`` from the same data
   instead adds more scatter than it removes (tested over 1200 intervals: the 95 % ARW interval
   covered 92 % with the correction, 95 % without).

The block length ``b / fs`` is also the **minimum averaging window**: a settled part shorter
than one block is not used for the scale factor. Intervals: ``N`` from the chi-square quantiles
of ``nu s^2 / v(b)``; a quantity scaled by ``s`` (a fitted coefficient) has a Student-t interval
with ``nu`` degrees of freedom.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import stats

from gyro_sim.analysis.dynamics_id import noise_autocovariance

__all__ = ["MIN_BLOCK_S", "SOKAL_C", "SegmentNoise", "estimate_segment_noise", "sokal_window"]

#: shortest block of the block means and shortest settled part the scale-factor fit uses (s)
MIN_BLOCK_S = 0.1
#: Sokal's window constant: M >= SOKAL_C tau_int(M)
SOKAL_C = 3.0


def sokal_window(acov: np.ndarray, c: float = SOKAL_C) -> int:
    """The smallest ``M >= 1`` with ``M >= c tau_int(M)`` (module doc); ``len(acov) - 1`` if none."""
    if acov[0] <= 0:
        return 1
    rho = acov / acov[0]
    tau = 1.0 + 2.0 * np.cumsum(rho[1:])
    ok = np.flatnonzero(np.arange(1, len(acov)) >= c * tau)
    return int(ok[0] + 1) if len(ok) else len(acov) - 1


@dataclass(frozen=True)
class SegmentNoise:
    """The noise model of one axis (module doc). Variances in (rad/s)^2, lags in samples."""

    axis: int
    fs_hz: float
    block_n: int
    n_blocks: int
    dof: int
    block_var: float
    lag_window: int
    tau_int: float

    @property
    def s0(self) -> float:
        """``S0 = b s^2`` ((rad/s)^2), the sum of the autocovariance."""
        return self.block_n * self.block_var

    @property
    def block_s(self) -> float:
        """Block length = minimum averaging window (s)."""
        return self.block_n / self.fs_hz

    def mean_variance(self, n) -> np.ndarray:
        """``v(n) = b s^2 / n``: variance of the mean of ``n >= b`` consecutive samples ((rad/s)^2)."""
        return self.s0 / np.asarray(n, dtype=float)

    @property
    def arw_rad_s_rthz(self) -> float:
        """``N = sqrt(S0 / fs)`` (rad/s/sqrt(Hz))."""
        return math.sqrt(self.s0 / self.fs_hz)

    def arw_interval(self, level: float = 0.95) -> tuple[float, float]:
        """Two-sided ``level`` interval of ``N`` (chi-square in ``nu s^2 / v(b)``)."""
        a = 1.0 - level
        q_hi, q_lo = stats.chi2.ppf(1 - a / 2, self.dof), stats.chi2.ppf(a / 2, self.dof)
        return (math.sqrt(self.dof / q_hi) * self.arw_rad_s_rthz, math.sqrt(self.dof / q_lo) * self.arw_rad_s_rthz)

    def as_dict(self, level: float = 0.95) -> dict:
        lo, hi = self.arw_interval(level)
        return {"arw_rad_s_rthz": self.arw_rad_s_rthz, "ci_low": lo, "ci_high": hi, "level": level,
                "block_s": self.block_s, "blocks": self.n_blocks, "dof": self.dof,
                "block_mean_variance_rad2_s2": self.block_var, "lag_window": self.lag_window,
                "tau_int_samples": self.tau_int}


def estimate_segment_noise(y: np.ndarray, segments, axis: int, fs_hz: float,
                           min_block_s: float = MIN_BLOCK_S) -> SegmentNoise | None:
    """The :class:`SegmentNoise` of ``y[:, axis]`` over the settled parts of ``segments``.

    Parameters
    ----------
    y : numpy.ndarray, shape (n, 3)
        Output rate (rad/s).
    segments : sequence of :class:`gyro_sim.analysis.scale_factor.Segment`
        Settled from ``settled_start`` to ``stop``.
    axis : int
    fs_hz : float
        Sample rate (Hz).
    min_block_s : float
        Shortest block (s).

    Returns
    -------
    SegmentNoise or None
        None when fewer than two degrees of freedom are left (too little settled data).
    """
    lengths = [s.stop - s.settled_start for s in segments]
    if not lengths or max(lengths) < 8:
        return None
    max_lag = int(min(max(lengths) - 1, max(64, 4 * round(min_block_s * fs_hz)), 4096))
    acov = noise_autocovariance(y, segments, axis, max_lag)
    m = sokal_window(acov)
    tau_int = float(1.0 + 2.0 * np.sum(acov[1:m + 1]) / acov[0]) if acov[0] > 0 else 1.0
    b = max(int(round(min_block_s * fs_hz)), 2 * m, 2)
    dev2, dof, nb = 0.0, 0, 0
    for s in segments:
        k = (s.stop - s.settled_start) // b
        if k < 1:
            continue
        blocks = y[s.settled_start:s.settled_start + k * b, axis].reshape(k, b).mean(axis=1)
        dev2 += float(np.sum((blocks - blocks.mean()) ** 2))
        dof += k - 1
        nb += k
    if dof < 2:
        return None
    return SegmentNoise(axis, float(fs_hz), b, nb, dof, dev2 / dof, m, tau_int)
