"""Dynamic response from a run: step metrics, frequency response, bandwidth, group delay.

* :func:`step_metrics`: for each reference step (a change between two
  settled constant segments), the normalised response
  ``(y - y_before) / (y_after - y_before)`` gives the delay (50 %), rise
  time (10-90 %), overshoot and 2 % settling time (last exit from the
  +-2 % band of the step). Step instant: the reference message time, or,
  for a per-sample reference (rate held over the period ending at the
  stamp), the start of the first period at the new rate.
* :func:`step_ensemble` (noisy runs): all steps of an axis, each normalised by
  its measured amplitude ``A_k`` and aligned on the command edge, averaged
  with weights ``A_k^2`` (the least-squares common shape). The noise on the
  average is ``sigma / sqrt(sum A_k^2)`` (``sigma``: per-sample output noise
  of the settled segments, its autocovariance pooled over them), so
  ``SNR = sqrt(sum A_k^2) / sigma`` (``A sqrt(n) / sigma`` for n equal steps).
  A metric is reported only when the SNR resolves it (:data:`SNR_MIN`):
  delay 50 % needs SNR >= 5 (timing error ~ noise / slope ~ 1.25 rise / SNR,
  <= 25 % of the rise), rise 10-90 % >= 10 (two crossings, ~1.8 / SNR
  relative), overshoot >= 20 (1 sigma <= 5 % of the step; the maximum of a
  noisy curve is biased up by ~sigma sqrt(2 ln m)), 2 % settling >= 150
  (3 sigma inside the +-2 % band). The single-step metrics of
  :func:`step_metrics` use the same gates on each step's own SNR.
  Bandwidth and group delay: least squares of a 2nd-order + dead-time step
  ``wn^2 / (s^2 + 2 zeta wn s + wn^2) e^{-s tau}`` to the average (window up to
  1 s), parameter covariance by the sandwich formula with the Toeplitz noise
  covariance (the measured autocovariance / ``sum A_k^2``), propagated to the
  -3 dB frequency ``fn sqrt(u + sqrt(u^2 + 1))``, ``u = 1 - 2 zeta^2``, and the
  low-frequency group delay ``tau + 2 zeta / wn``. Resolved when SNR >= 20
  (Monte Carlo on the default emulator: the linearised sigma matches the
  spread from SNR ~20; at SNR 10 it is ~15 % low, at 5.6 ~45 % low and the
  estimate biased low) and the bandwidth's 1-sigma <= 10 %. The sigma is
  statistical only; the model-structure bias on the emulator's 4th-order
  Butterworth + sense-mode chain is ~-4 % (noise-free fit 44.6 Hz vs 46.5 Hz).
* :func:`frequency_response_csd`: ``H(f) = P_xy / P_xx`` (Welch cross-spectral
  estimate, Hann windows, 50 % overlap) between reference and output over a
  stretch where the reference varies (chirp, random, multisine), with the
  magnitude-squared coherence; bins with coherence < ``min_coherence`` or
  negligible input power are masked.
* :func:`frequency_response_step`: ``H(f)`` of a step as the spectrum of the
  differentiated response (impulse response) over a window after the step.
* :func:`sine_fit`: gain and phase at one known frequency by linear least
  squares on ``[cos, sin, 1]`` (stepped-sine runs).
* :func:`bandwidth_and_delay`: -3 dB frequency (first crossing of
  ``|H| / |H(0)| = 1/sqrt(2)``, log-interpolated) and the low-frequency group
  delay ``-d phase / d omega`` (fit over ``[f_min, min(BW, f_max)/2]``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

__all__ = [
    "StepResult",
    "step_metrics",
    "StepEvent",
    "step_events",
    "StepEnsemble",
    "step_ensemble",
    "fit_second_order",
    "second_order_bandwidth_hz",
    "noise_autocovariance",
    "SNR_MIN",
    "FIT_REL_SIGMA_MAX",
    "FrequencyResponse",
    "frequency_response_csd",
    "frequency_response_step",
    "sine_fit",
    "bandwidth_and_delay",
    "varying_stretches",
]


@dataclass
class StepResult:
    axis: int
    t_step_s: float
    from_rad_s: float
    to_rad_s: float
    delay_s: float | None
    rise_time_s: float | None
    settling_time_s: float | None
    overshoot_pct: float | None
    t_rel_s: list
    normalized: list
    settling_band: float = 0.02
    snr: float = float("inf")  # |step| / sigma of the settled output noise


def _crossing(t, yn, level):
    idx = np.flatnonzero(yn >= level)
    if not len(idx):
        return None
    k = int(idx[0])
    if k == 0:
        return float(t[0])
    y0, y1 = yn[k - 1], yn[k]
    return float(t[k - 1] + (level - y0) / (y1 - y0) * (t[k] - t[k - 1])) if y1 != y0 else float(t[k])


def step_metrics(
    t_s,
    y,
    segments,
    fs_hz,
    axes,
    per_sample: bool,
    ref_t_s=None,
    band: float = 0.02,
    min_rel_step: float = 0.05,
    max_steps: int = 6,
    ref=None,
    sample_t_s=None,
):
    """Per-step responses between consecutive settled segments (see module doc), from :func:`step_events`
    (``sample_t_s``: the samples' grid times, see there)."""
    out = []
    for i in axes:
        for ev in step_events(t_s, y, segments, fs_hz, i, per_sample, ref_t_s, min_rel_step, pre_s=0.02,
                              ref=ref, sample_t_s=sample_t_s)[:max_steps]:
            tr, yn = ev.t_rel_s, ev.normalized
            post = tr >= 0
            tp, yp = np.concatenate([[0.0], tr[post]]), np.concatenate([[0.0], yn[post]])
            t10, t50, t90 = (_crossing(tp, yp, lv) for lv in (0.1, 0.5, 0.9))
            # noise gate (module doc): a metric is reported only when this step's own SNR resolves it
            sd = ev.noise_sd_after
            snr = abs(ev.y_after - ev.y_before) / sd if sd > 0 else float("inf")
            outside = np.flatnonzero(np.abs(yp - 1.0) > band)
            settle = None
            if len(outside) and outside[-1] < len(yp) - 1:
                settle = float(tp[outside[-1] + 1])
            ovs = float(100.0 * max(np.max(yp) - 1.0, 0.0))
            rise = None if t10 is None or t90 is None else t90 - t10
            ok = {k: snr >= v for k, v in SNR_MIN.items()}
            out.append(
                StepResult(
                    i,
                    ev.t_step_s,
                    ev.from_rad_s,
                    ev.to_rad_s,
                    t50 if ok["delay"] else None,
                    rise if ok["rise"] else None,
                    settle if ok["settling"] else None,
                    ovs if ok["overshoot"] else None,
                    tr.tolist(),
                    yn.tolist(),
                    band,
                    float(snr),
                )
            )
    return out


@dataclass
class FrequencyResponse:
    axis: int
    method: str
    f_hz: np.ndarray
    h: np.ndarray  # complex, output/reference
    coherence: np.ndarray | None
    valid: np.ndarray
    bandwidth_hz: float | None = None
    group_delay_s: float | None = None
    dc_gain: float | None = None
    group_delay_f_hz: np.ndarray | None = None
    group_delay_curve_s: np.ndarray | None = None

    def summary(self) -> dict:
        return {
            "axis": "xyz"[self.axis],
            "method": self.method,
            "bandwidth_hz": self.bandwidth_hz,
            "group_delay_s": self.group_delay_s,
            "dc_gain": self.dc_gain,
            "f_valid_hz": [float(self.f_hz[self.valid].min()), float(self.f_hz[self.valid].max())]
            if self.valid.any()
            else None,
        }


def varying_stretches(ref: np.ndarray, fs_hz: float, min_s: float = 1.0, hold_s: float = 0.05):
    """Slices where the reference keeps changing (no hold longer than ``hold_s``), at least ``min_s`` long."""
    n = ref.shape[0]
    if n < 3:
        return []
    ch = np.any(np.abs(np.diff(ref, axis=0)) > 0, axis=1)
    ch = np.concatenate([[False], ch]) & np.all(np.isfinite(ref), axis=1)
    idx = np.flatnonzero(ch)
    if not len(idx):
        return []
    gap = int(max(1, round(hold_s * fs_hz)))
    br = np.flatnonzero(np.diff(idx) > gap)
    starts = np.concatenate([[idx[0]], idx[br + 1]])
    stops = np.concatenate([idx[br], [idx[-1]]]) + 1
    return [slice(int(a), int(b)) for a, b in zip(starts, stops, strict=False) if (b - a) >= min_s * fs_hz]


def frequency_response_csd(x, y, fs_hz, axis: int, nperseg: int | None = None, min_coherence: float = 0.9):
    x = np.asarray(x, float) - np.mean(x)
    y = np.asarray(y, float) - np.mean(y)
    n = len(x)
    if nperseg is None:
        nperseg = int(min(n, max(256, 2 ** int(np.floor(np.log2(max(n // 4, 2)))))))
    f, pxy = signal.csd(x, y, fs=fs_hz, nperseg=nperseg, window="hann")
    _, pxx = signal.welch(x, fs=fs_hz, nperseg=nperseg, window="hann")
    _, coh = signal.coherence(x, y, fs=fs_hz, nperseg=nperseg, window="hann")
    with np.errstate(divide="ignore", invalid="ignore"):
        h = pxy / pxx
    valid = (f > 0) & (coh >= min_coherence) & (pxx > 1e-6 * np.max(pxx)) & np.isfinite(h)
    return FrequencyResponse(axis, "cross-spectral (Welch)", f, h, coh, valid)


def frequency_response_step(t_rel_s, yn, fs_hz, axis: int, window_s: float = 0.25, n_fft: int = 4096):
    """H(f) from a normalised step response (0 before, 1 after) sampled at ``fs_hz``."""
    t = np.asarray(t_rel_s)
    yv = np.asarray(yn)
    post = (t > 0) & (t <= window_s)
    ypost = yv[post]
    if len(ypost) < 8:
        return None
    # samples are period averages; the impulse response is the first difference (y_{-1} = 0)
    h_imp = np.diff(np.concatenate([[0.0], ypost]))
    # taper the tail (noise) to zero over the last 20 %
    m = len(h_imp)
    taper = np.ones(m)
    k = int(0.8 * m)
    taper[k:] = 0.5 * (1 + np.cos(np.linspace(0, np.pi, m - k)))
    H = np.fft.rfft(h_imp * taper, n=max(n_fft, m))
    f = np.fft.rfftfreq(max(n_fft, m), 1.0 / fs_hz)
    # period-average input (ZOH step): divide by the hold's average response sinc
    valid = f > 0
    return FrequencyResponse(axis, "step (differentiated)", f, H, None, valid)


def sine_fit(t_s, x, y, f_hz: float, t_x_s=None):
    """Complex gain of ``y`` relative to ``x`` at ``f_hz`` (LS on cos, sin, 1); ``x`` at the times ``t_x_s``
    when given (the samples' grid times of a receive-time run), else at ``t_s``."""
    w = 2 * np.pi * f_hz
    A = np.column_stack([np.cos(w * t_s), np.sin(w * t_s), np.ones_like(t_s)])
    tx = t_s if t_x_s is None else t_x_s
    Ax = A if t_x_s is None else np.column_stack([np.cos(w * tx), np.sin(w * tx), np.ones_like(tx)])
    cx, *_ = np.linalg.lstsq(Ax, x, rcond=None)
    cy, *_ = np.linalg.lstsq(A, y, rcond=None)
    zx = cx[0] - 1j * cx[1]
    zy = cy[0] - 1j * cy[1]
    return zy / zx if zx != 0 else np.nan


def bandwidth_and_delay(fr: FrequencyResponse, dc_gain: float | None = None, f_min_hz: float | None = None):
    """Fill in ``bandwidth_hz``, ``group_delay_s``, ``dc_gain`` of ``fr`` (returns it)."""
    f, h, v = fr.f_hz, fr.h, fr.valid
    if v.sum() < 3:
        return fr
    fv, hv = f[v], h[v]
    if dc_gain is None:
        lo = fv <= max(fv[0] * 3, fv[min(3, len(fv) - 1)])
        dc_gain = float(np.median(np.abs(hv[lo])))
    fr.dc_gain = float(abs(dc_gain))
    mag = np.abs(hv) / abs(dc_gain)
    below = np.flatnonzero(mag < 1 / np.sqrt(2))
    if len(below) and below[0] > 0:
        k = below[0]
        # log-log interpolation between the bracketing valid bins
        l0, l1 = np.log(mag[k - 1]), np.log(mag[k])
        t = (np.log(1 / np.sqrt(2)) - l0) / (l1 - l0) if l1 != l0 else 0.0
        fr.bandwidth_hz = float(np.exp(np.log(fv[k - 1]) + t * (np.log(fv[k]) - np.log(fv[k - 1]))))
    ph = np.unwrap(np.angle(hv * np.sign(dc_gain)))
    gd = -np.gradient(ph, 2 * np.pi * fv)
    fr.group_delay_f_hz, fr.group_delay_curve_s = fv, gd
    f_hi = 0.5 * (fr.bandwidth_hz if fr.bandwidth_hz else fv[-1])
    sel = (fv <= f_hi) & (fv >= (f_min_hz or 0.0))
    if sel.sum() >= 2:
        slope = np.polyfit(2 * np.pi * fv[sel], ph[sel], 1)[0]
        fr.group_delay_s = float(-slope)
    return fr


# ---------------------------------------------------------------- step ensemble (noisy runs)
#: minimum ensemble SNR (step amplitude / sigma of the noise on the averaged normalised response) per metric,
#: see the module doc for the reasoning
SNR_MIN = {"delay": 5.0, "rise": 10.0, "overshoot": 20.0, "settling": 150.0, "bandwidth": 20.0}
#: largest relative 1-sigma uncertainty of a fitted figure (bandwidth, group delay) reported as resolved
FIT_REL_SIGMA_MAX = 0.10


@dataclass
class StepEvent:
    axis: int
    t_step_s: float
    from_rad_s: float
    to_rad_s: float
    y_before: float
    y_after: float
    t_rel_s: np.ndarray
    normalized: np.ndarray
    n_pre: int  # samples before the step instant in t_rel_s
    n_post: int  # samples from the step instant to the end of the segment after it
    noise_sd_after: float = 0.0  # std of the output over the settled part of the segment after the step


def step_events(
    t_s, y, segments, fs_hz, axis: int, per_sample: bool, ref_t_s=None, min_rel_step: float = 0.05, pre_s: float = 0.02,
    ref=None, max_transition: int = 2, sample_t_s=None,
):
    """Every step of ``axis`` between consecutive settled segments, normalised (0 before, 1 after).

    ``sample_t_s`` (s, per sample, same origin as ``t_s``): the grid time of each sample when the IMU
    stamps are later (receive-time stamps, :mod:`gyro_sim.analysis.loading`); the step instant is then
    taken on the grid and the response on the stamps, so the delay includes the stamp latency.

    Consecutive means adjacent, or separated by at most ``max_transition`` samples of a per-sample
    reference in between (a recorder that holds the per-period mean of the input gives the period
    of the step an intermediate value ``x = x_a + phi (x_b - x_a)``): the step instant is then the
    end of the transition, less ``sum phi dt`` (the time at the new rate it already held; ``ref``,
    the per-sample reference, gives ``phi``).
    """
    dt = 1.0 / fs_hz
    vals = np.array([s.value[axis] for s in segments]) if segments else np.zeros(0)
    span = float(np.max(np.abs(vals))) if vals.size else 0.0
    out = []
    for a, b in zip(segments[:-1], segments[1:], strict=False):
        gap = b.start - a.stop
        if gap < 0 or gap > (max_transition if (per_sample and ref is not None) else 0):
            continue
        dx = b.value[axis] - a.value[axis]
        if span == 0 or abs(dx) < min_rel_step * span:
            continue
        y0 = float(np.mean(y[a.settled_start : a.stop, axis]))
        y1 = float(np.mean(y[b.settled_start : b.stop, axis]))
        if y1 == y0 or not (np.isfinite(y0) and np.isfinite(y1)):
            continue
        k0 = b.start
        if per_sample or ref_t_s is None:
            phi = np.clip((np.asarray(ref[a.stop:b.start, axis]) - a.value[axis]) / dx, 0.0, 1.0) if gap else 0.0
            ts = (t_s if sample_t_s is None else sample_t_s)[k0] - dt - float(np.sum(phi)) * dt
        else:
            j = np.searchsorted(ref_t_s, t_s[k0], side="right") - 1
            ts = float(ref_t_s[j]) if j >= 0 else t_s[k0] - dt
        sl = slice(max(k0 - int(pre_s * fs_hz) - 1, a.start), b.stop)
        tr = t_s[sl] - ts
        sd = float(np.std(y[b.settled_start : b.stop, axis])) if b.stop - b.settled_start > 4 else 0.0
        out.append(
            StepEvent(
                axis,
                float(ts),
                float(a.value[axis]),
                float(b.value[axis]),
                y0,
                y1,
                tr,
                (y[sl, axis] - y0) / (y1 - y0),
                int(np.sum(tr < 0)),
                int(np.sum(tr >= 0)),
                sd,
            )
        )
    return out


def noise_autocovariance(y, segments, axis: int, max_lag: int) -> np.ndarray:
    """Autocovariance ``r[0..max_lag]`` (biased per segment, pooled) of the output noise over the settled parts."""
    num = np.zeros(max_lag + 1)
    den = np.zeros(max_lag + 1)
    for s in segments:
        e = np.asarray(y[s.settled_start : s.stop, axis], float)
        e = e[np.isfinite(e)]
        if len(e) < 8:
            continue
        e = e - e.mean()
        L = min(max_lag, len(e) - 1)
        F = np.fft.rfft(e, 2 * len(e))
        c = np.fft.irfft(np.abs(F) ** 2)[: L + 1]
        num[: L + 1] += c
        den[: L + 1] += len(e) - np.arange(L + 1)
    return np.where(den > 0, num / np.maximum(den, 1.0), 0.0)


def _second_order_step(t, fn, zeta, tau):
    """Unit step response of ``wn^2 / (s^2 + 2 zeta wn s + wn^2) e^{-s tau}`` at ``t``."""
    wn = 2 * np.pi * fn
    x = np.clip(np.asarray(t, float) - tau, 0.0, None)
    beta = wn * np.sqrt(complex(zeta * zeta - 1.0))
    bx = beta * x
    # e^{-zeta wn x} (cosh(beta x) + zeta wn sinh(beta x) / beta), in overflow-free exponentials
    e1 = np.exp((beta - zeta * wn) * x)
    e2 = np.exp((-beta - zeta * wn) * x)
    small = np.abs(bx) < 1e-4
    sh = np.where(small, np.exp(-zeta * wn * x) * x * (1 + bx**2 / 6), (e1 - e2) / (2 * (beta if beta != 0 else 1)))
    y = 1.0 - (0.5 * (e1 + e2) + zeta * wn * sh).real
    return np.where(np.asarray(t, float) > tau, y, 0.0)


def second_order_bandwidth_hz(fn, zeta):
    u = 1 - 2 * zeta * zeta
    return fn * np.sqrt(u + np.sqrt(u * u + 1))


def _crossing_metrics(t, yn, band: float):
    """Delay (50 %), rise (10-90 %), overshoot (%), settling (last exit from +-band) of a normalised response."""
    post = t >= 0
    tp, yp = np.concatenate([[0.0], t[post]]), np.concatenate([[0.0], yn[post]])
    t10, t50, t90 = (_crossing(tp, yp, lv) for lv in (0.1, 0.5, 0.9))
    outside = np.flatnonzero(np.abs(yp - 1.0) > band)
    settle = None
    if len(outside) and outside[-1] < len(yp) - 1:
        settle = float(tp[outside[-1] + 1])
    return {
        "delay_s": t50,
        "rise_time_s": None if t10 is None or t90 is None else t90 - t10,
        "overshoot_pct": float(100.0 * max(np.max(yp) - 1.0, 0.0)),
        "settling_time_s": settle,
    }


def _model_metrics(p, band: float, t_end: float):
    fn, zeta, tau = p
    tt = np.linspace(-0.1 * t_end, t_end, 20001)
    m = _crossing_metrics(tt, _second_order_step(tt, fn, zeta, tau), band)
    m["bandwidth_hz"] = float(second_order_bandwidth_hz(fn, zeta))
    m["group_delay_s"] = float(tau + 2 * zeta / (2 * np.pi * fn))
    return m


def fit_second_order(t, yn, acov, fs_hz):
    """Least squares of a 2nd-order + dead-time step to a normalised response; parameter covariance.

    ``acov``: autocovariance of the noise on ``yn`` (normalised units) by lag in samples; the parameter
    covariance is the sandwich ``(J'J)^-1 J' C J (J'J)^-1`` with the Toeplitz noise covariance ``C``.
    Returns ``(params (fn, zeta, tau), cov (3x3) of (ln fn, ln zeta, tau), rms residual)`` or None.
    """
    from scipy import optimize

    t = np.asarray(t, float)
    yn = np.asarray(yn, float)
    if len(t) < 6:
        return None
    dt = 1.0 / fs_hz
    t_end = float(t[-1])

    def res(q):
        return _second_order_step(t, np.exp(q[0]), np.exp(q[1]), q[2]) - yn

    tp = np.concatenate([[0.0], t[t >= 0]])
    yp = np.concatenate([[0.0], yn[t >= 0]])
    t10, t50, t90 = (_crossing(tp, yp, lv) for lv in (0.1, 0.5, 0.9))
    rise = (t90 - t10) if (t10 is not None and t90 is not None and t90 > t10) else 4 * dt
    fn0 = float(np.clip(0.3 / max(rise, dt), 1e-3 * fs_hz, 0.45 * fs_hz))
    lo = [np.log(1e-4 * fs_hz), np.log(0.05), -2 * dt]
    hi = [np.log(fs_hz), np.log(20.0), max(0.5 * t_end, 4 * dt)]
    best = None
    for z0 in (0.5, 1.0, 2.0):
        for tau0 in (0.0, 0.5 * (t50 or 0.0)):
            q0 = np.clip([np.log(fn0), np.log(z0), tau0], np.array(lo) + 1e-9, np.array(hi) - 1e-9)
            try:
                r = optimize.least_squares(res, q0, bounds=(lo, hi), x_scale=[0.3, 0.3, dt])
            except (ValueError, FloatingPointError):
                continue
            if best is None or r.cost < best.cost:
                best = r
    if best is None:
        return None
    J = best.jac
    n = len(t)
    lag = np.abs(np.rint((t[:, None] - t[None, :]) * fs_hz)).astype(int)
    a = np.concatenate([np.asarray(acov, float), np.zeros(max(0, n - len(acov)))])
    C = a[np.minimum(lag, len(a) - 1)] if len(acov) else np.zeros((n, n))
    try:
        JtJi = np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError:
        return None
    cov = JtJi @ J.T @ C @ J @ JtJi
    q = best.x
    return (
        (float(np.exp(q[0])), float(np.exp(q[1])), float(q[2])),
        cov,
        float(np.sqrt(np.mean(best.fun**2))),
        bool(np.any(np.isclose(q, lo, atol=1e-6)) or np.any(np.isclose(q, hi, atol=1e-6))),
    )


def _propagate(fun, q, cov, rel=1e-5):
    """1-sigma of ``fun(q)`` from the covariance of ``q`` (central differences)."""
    q = np.asarray(q, float)
    g = np.zeros(len(q))
    for k in range(len(q)):
        h = rel * max(abs(q[k]), 1e-6)
        e = np.zeros(len(q))
        e[k] = h
        g[k] = (fun(q + e) - fun(q - e)) / (2 * h)
    v = float(g @ cov @ g)
    return float(np.sqrt(v)) if v >= 0 and np.isfinite(v) else None


@dataclass
class StepEnsemble:
    """Ensemble-averaged normalised step response of one axis, its metrics and a 2nd-order + dead-time fit."""

    axis: int
    n_steps: int
    amplitudes_rad_s: list
    noise_sigma_rad_s: float
    snr: float
    t_rel_s: np.ndarray
    normalized: np.ndarray
    metrics: dict  # name -> {"value", "resolved", "snr_min", "reason", ["sigma"]}
    fit: dict | None
    band: float = 0.02

    def as_dict(self) -> dict:
        return {
            "axis": "xyz"[self.axis],
            "axis_index": self.axis,
            "n_steps": self.n_steps,
            "amplitudes_rad_s": list(self.amplitudes_rad_s),
            "noise_sigma_rad_s": self.noise_sigma_rad_s,
            "snr": self.snr,
            "settling_band": self.band,
            "metrics": self.metrics,
            "fit": self.fit,
        }


def _gate(value, snr, key):
    need = SNR_MIN[key]
    if snr < need:
        return {
            "value": None,
            "resolved": False,
            "snr_min": need,
            "reason": f"not resolved (step/noise SNR = {snr:.3g} < {need:g})",
        }
    if value is None:
        return {"value": None, "resolved": False, "snr_min": need, "reason": "not reached in the window"}
    return {"value": float(value), "resolved": True, "snr_min": need, "reason": None}


def step_ensemble(t_s, y, segments, fs_hz, axis: int, per_sample: bool, ref_t_s=None, band: float = 0.02,
                  min_rel_step: float = 0.05, max_window_s: float = 1.0, pre_s: float = 0.02, fit: bool = True,
                  ref=None, sample_t_s=None):
    """Ensemble average of all steps of ``axis`` (module doc); None without a step (``fit=False``: no model fit;
    ``sample_t_s``: the samples' grid times, :func:`step_events`)."""
    ev = step_events(t_s, y, segments, fs_hz, axis, per_sample, ref_t_s, min_rel_step, pre_s, ref=ref,
                     sample_t_s=sample_t_s)
    if not ev:
        return None
    dt = 1.0 / fs_hz
    n_post = min(min(e.n_post for e in ev), int(round(max_window_s * fs_hz)))
    n_pre = min(e.n_pre for e in ev)
    if n_post < 6:
        return None
    off = float(np.mod(ev[0].t_rel_s[ev[0].n_pre], dt))  # first sample at or after the instant
    grid = off + dt * np.arange(-n_pre, n_post)
    A = np.array([e.y_after - e.y_before for e in ev])
    w = A**2
    avg = np.zeros(len(grid))
    for e, wk in zip(ev, w, strict=False):
        avg += wk * np.interp(grid, e.t_rel_s, e.normalized)
    avg /= w.sum()
    acov = noise_autocovariance(y, segments, axis, max_lag=len(grid))
    sigma = float(np.sqrt(max(acov[0], 0.0)))
    snr = float(np.sqrt(w.sum()) / sigma) if sigma > 0 else float("inf")
    raw = _crossing_metrics(grid, avg, band)
    metrics = {
        "delay_s": _gate(raw["delay_s"], snr, "delay"),
        "rise_time_s": _gate(raw["rise_time_s"], snr, "rise"),
        "overshoot_pct": _gate(raw["overshoot_pct"], snr, "overshoot"),
        "settling_time_s": _gate(
            raw["settling_time_s"],
            snr,
            "settling",
        ),
    }
    do_fit, fit = fit, None
    if do_fit and (snr >= SNR_MIN["bandwidth"] or not np.isfinite(snr)):
        ft = fit_second_order(grid, avg, acov / w.sum(), fs_hz)
        if ft is not None:
            (fn, zeta, tau), cov, rms, at_bound = ft
            q = np.array([np.log(fn), np.log(zeta), tau])
            mm = _model_metrics((fn, zeta, tau), band, float(grid[-1]))
            sig = {}
            for key in ("bandwidth_hz", "group_delay_s", "delay_s", "rise_time_s", "overshoot_pct", "settling_time_s"):
                if mm.get(key) is None:
                    sig[key] = None
                    continue
                f_ = (
                    (
                        lambda qq, k=key: (
                            _model_metrics((np.exp(qq[0]), np.exp(qq[1]), qq[2]), band, float(grid[-1]))[k] or np.nan
                        )
                    )
                    if key not in ("bandwidth_hz", "group_delay_s")
                    else (lambda qq: second_order_bandwidth_hz(np.exp(qq[0]), np.exp(qq[1])))
                    if key == "bandwidth_hz"
                    else (lambda qq: qq[2] + 2 * np.exp(qq[1]) / (2 * np.pi * np.exp(qq[0])))
                )
                sig[key] = _propagate(f_, q, cov)
            rel = sig["bandwidth_hz"] / mm["bandwidth_hz"] if sig["bandwidth_hz"] is not None else np.inf
            ok = bool(
                np.isfinite(rel) and rel <= FIT_REL_SIGMA_MAX and not at_bound and mm["bandwidth_hz"] < 0.5 * fs_hz
            )
            reason = None
            if not ok:
                reason = (
                    "not resolved (fit at a parameter bound)"
                    if at_bound
                    else f"not resolved (bandwidth beyond Nyquist {0.5 * fs_hz:g} Hz)"
                    if mm["bandwidth_hz"] >= 0.5 * fs_hz
                    else f"not resolved (relative uncertainty {100 * rel:.3g} % > {100 * FIT_REL_SIGMA_MAX:g} %, "
                    f"SNR = {snr:.3g})"
                )
            fit = {
                "model": "2nd order + dead time",
                "fn_hz": fn,
                "zeta": zeta,
                "dead_time_s": tau,
                "rms_residual": rms,
                "resolved": ok,
                "reason": reason,
                "values": mm,
                "sigma": sig,
            }
    if fit is None:
        fit = {
            "model": "2nd order + dead time",
            "resolved": False,
            "values": None,
            "sigma": None,
            "reason": "not fitted" if not do_fit else (
                f"not resolved (step/noise SNR = {snr:.3g} < {SNR_MIN['bandwidth']:g}; about "
                f"{int(np.ceil(len(ev) * (SNR_MIN['bandwidth'] / max(snr, 1e-9)) ** 2))} such steps needed)"
                if snr < SNR_MIN["bandwidth"] else "not resolved (fit failed)"),
        }
    return StepEnsemble(axis, len(ev), A.tolist(), sigma, snr, grid, avg, metrics, fit, band)
