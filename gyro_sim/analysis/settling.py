"""The settling margin of the scale-factor segments: the device's 2 % settling time, and the rule.

A constant-reference segment feeds the scale-factor fit only after the output has settled; the
margin dropped at its start is chosen here (:func:`settling_margin`).

Rate transfer of a recorded gyro_sim device
-------------------------------------------
At zero rate the sense plane is one damped mode (the planes couple only through the rate), with
receptance per unit modal mass

    h(w) = 1 / (w_s^2 - w^2 + j w w_s / Q),

``w_s = 2 pi f_s`` the sense frequency and ``Q`` the quality factor (equal for both modes, as in
:class:`~gyro_sim.emulator.config.EmulatorConfig`). A body rate at baseband frequency ``f``
modulates the Coriolis force at the drive frequency ``w_d`` into sidebands at ``w_d +- 2 pi f``;
in-phase demodulation and the rate filter give the rate-to-output transfer (the one
:meth:`GyroEmulator.rate_transfer` evaluates from the full 2-DOF model)

    T(f) = 1/2 [h(w_d + 2 pi f) / h(w_d) + conj(h(w_d - 2 pi f) / h(w_d))] . B_n(j f / f_c),

``B_n`` the analog Butterworth low-pass of order ``n`` and cut-off ``f_c``; ``T(0) = 1``. All of
``f_d``, ``f_s`` (per axis, ``figures``), ``Q`` and the filter (``config``) are in the run's
gyro_sim metadata. The decimation FIR is left out: times its magnitude this form is the
emulator's own transfer to 1e-11 (tested); the FIR droops by 0.15 % at 100 Hz and 0.6 % at
200 Hz for the default readout, which moves ``t_2`` by less than the 0.08 ms grid, and its
pure delay (0.31 ms) is covered by the sample convention below.

The unit step response is ``s(t) = int_0^t g``, ``g`` the impulse response, synthesised as
``irfft(T)`` on a grid fine (``f_max = 256 f_c``) and long enough (window at least 40 envelope
time constants ``2 Q / w_s`` and 40 / f_c, doubled until the settling time is within its first
quarter). The **2 % settling time** is ``t_2 = sup {t : |s(t) - 1| > 0.02}``, the largest over the
axes.

The margin rule
---------------
* a margin given by the user (``--settle-s``) is used as given;
* otherwise the margin is never shorter than the device's ``t_2`` (from the metadata), and a
  longer 2 % settling time resolved by the step ensemble (measured, or from its resolved
  2nd-order fit) wins;
* a foreign recording without metadata uses the resolved ensemble time, else the stated
  conservative default :data:`DEFAULT_SETTLE_S` = 0.5 s: the 2 % settling time of an 8th-order
  Butterworth response (the slowest of orders 1-8, ``t_2 = 2.56 / f_c``; 1st order
  ``0.62 / f_c``, 4th ``1.57 / f_c``) with a 5.13 Hz cut-off. Never a fraction of the segment
  length: a profile of short holds does not make the device settle faster.

Settled below the noise
-----------------------
The 2 % residual of a large step can be far above the noise of a quiet device (up to 0.3 rad/s
after a 15 rad/s step, against a per-sample sigma of 2 mrad/s; at the default device's 33 ms a
20 rad/s step still leaves about one sigma): the segment mean is then biased by many standard
errors, and the noise estimate spoiled. With the device's transfer and the per-sample
noise ``sigma_i`` (``figures.published_variance_rad2_s2``) in the metadata, a sample also has to
be settled in this sense. For a linear device the transient left at sample ``k`` by the
reference's history is bounded by

    |r_i[k]| <= B_i[k] = sum_{j <= k} |x_i[j] - x_i[j-1]| E[k - j],   E[m] = sup_{t >= m dt} |s(t) - 1|

(``x_i[-1] = 0``: gyro_sim runs start at rest; ``E`` is the residual envelope of the step
response at the start of the output period, an upper bound for the sample at its end). A
sample is kept only where ``B_i[k] <= TRANSIENT_KAPPA sigma_i`` on every axis. Within a constant
segment ``B`` only decreases, so this moves each segment's settled start later, never earlier
than the margin. With ``TRANSIENT_KAPPA = 0.1`` the bias left in a mean of ``n`` samples is at
most ``0.1 sigma n_tail / n`` against its standard error ``sigma sqrt(tau_int / n)``: below 0.1
standard errors for ``n >= 40`` and a 10-sample tail. For the default device (``sigma`` = 0.31
rad/s) and steps up to 1.5 rad/s it never binds: the 2 % settling time is the margin.

In samples the margin is ``ceil(settle_s fs)``: sample ``k0 + j`` of a segment starting at
``k0`` represents the end of the ``(j + 1)``-th period at the new rate, so every kept sample is
at least one output period past ``t_2``; that period also covers the FIR's pure delay
(0.31 ms for the default readout, under a 2.5 ms period).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import signal

__all__ = ["DEFAULT_SETTLE_S", "SETTLING_BAND", "TRANSIENT_KAPPA", "DeviceTransfer", "device_transfer",
           "settling_time_s", "residual_envelope", "transient_bound", "noise_sigma", "Margin", "settling_margin",
           "margin_samples"]

#: settling margin (s) for a recording without gyro_sim metadata and without a resolved ensemble time
DEFAULT_SETTLE_S = 0.5
#: the settling band: |s(t) - 1| <= 2 %
SETTLING_BAND = 0.02
#: the largest transient left in a kept sample, in units of the per-sample noise sigma
TRANSIENT_KAPPA = 0.1


@dataclass(frozen=True)
class DeviceTransfer:
    """What :func:`device_transfer` reads from a run's metadata (Hz; per-axis tuples)."""

    drive_hz: tuple
    sense_hz: tuple
    quality_factor: float
    lpf_cutoff_hz: float
    lpf_order: int

    def transfer(self, f_hz, axis: int = 0) -> np.ndarray:
        """``T(f)`` of the module doc at baseband ``f_hz`` (complex, ``T(0) = 1``)."""
        f = np.asarray(f_hz, dtype=float)
        wd, ws, q = 2 * math.pi * self.drive_hz[axis], 2 * math.pi * self.sense_hz[axis], self.quality_factor

        def h(w):
            return 1.0 / (ws**2 - w**2 + 1j * w * ws / q)

        h0 = h(wd)
        mech = 0.5 * (h(wd + 2 * math.pi * f) / h0 + np.conj(h(wd - 2 * math.pi * f) / h0))
        b, a = signal.butter(self.lpf_order, 2 * math.pi * self.lpf_cutoff_hz, analog=True)
        _, hl = signal.freqs(b, a, 2 * math.pi * f)
        return mech * hl

    def step_response(self, axis: int = 0, window_s: float | None = None):
        """``(t_s, s)``: the unit step response on the FFT grid of the module doc (one window)."""
        fsf = 256.0 * self.lpf_cutoff_hz
        if window_s is None:
            tau_m = 2 * self.quality_factor / (2 * math.pi * self.sense_hz[axis])
            window_s = max(1.0, 40 * tau_m, 40.0 / self.lpf_cutoff_hz)
        n = 2 ** int(math.ceil(math.log2(window_s * fsf)))
        f = np.fft.rfftfreq(n, 1.0 / fsf)
        g = np.fft.irfft(self.transfer(f, axis), n=n) * fsf  # impulse response (1/s)
        return np.arange(n) / fsf, np.cumsum(g) / fsf


def _get(d, *keys):
    for k in keys:
        if not isinstance(d, dict) or k not in d:
            return None
        d = d[k]
    return d


def device_transfer(metadata: dict | None) -> DeviceTransfer | None:
    """The recorded rate transfer of a gyro_sim run (None for a foreign recording or missing keys)."""
    if not metadata:
        return None
    fig, cfg = metadata.get("figures") or {}, metadata.get("config") or {}
    try:
        fd = tuple(float(v) for v in np.atleast_1d(fig["drive_frequency_hz"]))
        fsn = tuple(float(v) for v in np.atleast_1d(fig["sense_frequency_hz"]))
        q = float(cfg["quality_factor"])
        fc = _get(cfg, "readout", "lpf_cutoff_hz") or fig.get("lpf_cutoff_hz")
        order = _get(cfg, "readout", "lpf_order") or fig.get("lpf_order")
        tr = DeviceTransfer(fd, fsn, q, float(fc), int(order))
    except (KeyError, TypeError, ValueError):
        return None
    ok = (len(fd) == len(fsn) and len(fd) > 0 and all(v > 0 and math.isfinite(v) for v in fd + fsn)
          and q > 0.5 and tr.lpf_cutoff_hz > 0 and 1 <= tr.lpf_order <= 8)
    return tr if ok else None


def settling_time_s(tr: DeviceTransfer, band: float = SETTLING_BAND) -> float:
    """The 2 % settling time ``t_2`` of the module doc (s), the largest over the axes."""
    out = 0.0
    for axis in range(len(tr.drive_hz)):
        t, s = tr.step_response(axis)
        while True:
            outside = np.flatnonzero(np.abs(s - 1.0) > band)
            t2 = float(t[outside[-1] + 1]) if len(outside) else 0.0
            if t2 <= 0.25 * t[-1] or t[-1] > 1e4:
                break
            t, s = tr.step_response(axis, window_s=2 * (t[-1] + t[1]))
        out = max(out, t2)
    return out


def residual_envelope(tr: DeviceTransfer, fs_hz: float) -> np.ndarray:
    """``E[m, axis] = sup_{t >= m dt} |s(t) - 1|`` on the output grid (module doc), ``E[0] = 1``."""
    cols = []
    for axis in range(len(tr.drive_hz)):
        t, s = tr.step_response(axis)
        env = np.maximum.accumulate(np.abs(s - 1.0)[::-1])[::-1]
        m = np.arange(int(t[-1] * fs_hz))
        cols.append(env[np.minimum((m / fs_hz / t[1]).astype(int), len(t) - 1)])
    n = min(len(c) for c in cols)
    out = np.column_stack([c[:n] for c in cols])
    out[0] = np.maximum(out[0], 1.0)
    return out


def transient_bound(ref: np.ndarray, env: np.ndarray) -> np.ndarray:
    """``B[k, i]`` of the module doc for the reference ``ref`` (n, 3) and the envelope ``env`` (m, a).

    Axes beyond the envelope's use its last column (a one-axis device); NaN rows add nothing.
    """
    from scipy.signal import oaconvolve

    ref = np.nan_to_num(np.asarray(ref, dtype=float))
    inc = np.abs(np.diff(ref, axis=0, prepend=0.0))
    out = np.empty_like(inc)
    for i in range(ref.shape[1]):
        e = env[:, min(i, env.shape[1] - 1)]
        out[:, i] = oaconvolve(inc[:, i], e)[: len(inc)] if np.any(inc[:, i]) else 0.0
    return out


def noise_sigma(metadata: dict | None, n_axes: int) -> np.ndarray | None:
    """Per-sample noise sigma (rad/s) per axis from ``figures.published_variance_rad2_s2``, or None."""
    try:
        v = np.resize(np.asarray((metadata or {})["figures"]["published_variance_rad2_s2"], dtype=float), n_axes)
    except (KeyError, TypeError, ValueError):
        return None
    return np.sqrt(v) if np.all(np.isfinite(v)) and np.all(v > 0) else None


@dataclass(frozen=True)
class Margin:
    """The settling margin (s) and how it was chosen."""

    settle_s: float
    rule: str
    device_s: float | None
    ensemble_s: float | None


def settling_margin(given_s: float | None, device_s: float | None, ensemble_s: float | None) -> Margin:
    """The margin of the module doc's rule from the user's, the device's and the ensemble's times (s)."""
    if given_s is not None:
        return Margin(float(given_s), "given (--settle-s)", device_s, ensemble_s)
    if device_s is not None:
        if ensemble_s is not None and ensemble_s > device_s:
            return Margin(ensemble_s, f"step-ensemble 2 % settling time (longer than the device's "
                                      f"{device_s * 1e3:.3g} ms)", device_s, ensemble_s)
        return Margin(device_s, "device 2 % settling time (recorded rate transfer: LPF + mechanical sidebands)",
                      device_s, ensemble_s)
    if ensemble_s is not None:
        return Margin(ensemble_s, "step-ensemble 2 % settling time (no device metadata)", None, ensemble_s)
    return Margin(DEFAULT_SETTLE_S, f"default {DEFAULT_SETTLE_S:g} s (no device metadata, no resolved "
                                    "settling time: an 8th-order Butterworth response at 5.13 Hz; set --settle-s "
                                    "for a slower sensor or rate table)", None, None)


def margin_samples(settle_s: float, fs_hz: float) -> int:
    """``ceil(settle_s fs)`` (module doc), robust to the rounding of ``settle_s fs``."""
    return int(math.ceil(settle_s * fs_hz - 1e-9))
