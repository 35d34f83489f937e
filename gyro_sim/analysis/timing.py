"""Sensor timing seen in a recording: stamp latency and sample-clock offset.

The gyro_sim node records the true sample time: ``/gyro_sim/true_rate`` is stamped with the
sample's grid time (node clock), ``/imu`` with the stamp a driver would give
(``stamp_source``: the sample time, or the receive time = sample time + latency + jitter).
Both are written when the sample is published, one message each, in the same order.

Latency
-------
When the IMU topic and ``/gyro_sim/true_rate`` hold the same number of messages, they are
matched by order (file order) and ``latency = imu stamp - true_rate stamp`` per sample: mean
(with its standard error ``std / sqrt(n)``; the samples' jitter is independent), standard
deviation, min, percentiles 50/95/99, max (s). Otherwise the latency is not computed (a note
says why).

Sample-clock offset
-------------------
The sample period is the least-squares slope of the sample times against the sample number
(``round((t - t_0) / median period)``, so dropped samples do not bias it), from the
``true_rate`` stamps when present (exact grid times), else the IMU stamps. With the nominal rate
of the run's metadata (``config.output_rate_hz``) the clock offset is
``(f_measured / f_nominal - 1) 1e6`` ppm, positive for a sensor clock running fast; its standard
error comes from the slope's. Independently, the IMU stamps against the recorder's log times
give ``(d stamp / d log time - 1) 1e6`` ppm: the stamp clock's rate against the recording
host's clock (0 for a gyro_sim recording, whose log times are the stamps).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["TimingInput", "load_timing_input", "analyze_timing", "period_fit", "render_timing_markdown"]

_NS = 1e9
#: topic with the true sample time of each IMU sample (gyro_sim.mcap.TOPIC_TRUE_RATE)
SAMPLE_TIME_TOPIC = "/gyro_sim/true_rate"
#: node parameters describing the timing, reported as configured when in the metadata
_CONFIG_KEYS = ("rate_hz", "sample_clock_ppm", "stamp_source", "latency_s", "latency_jitter_s", "publish_batch")


@dataclass
class TimingInput:
    """What the timing analysis needs, in file order (ns).

    Attributes
    ----------
    imu_stamp_ns, imu_log_ns : (n,) int64
        Header stamps and log times of the IMU topic.
    sample_stamp_ns : (m,) int64 or None
        Header stamps of ``/gyro_sim/true_rate`` (the true sample times), if recorded.
    nominal_rate_hz : float or None
        The run's nominal output rate (metadata), if known.
    configured : dict
        The node's timing parameters from the metadata (may be empty).
    """

    imu_stamp_ns: np.ndarray
    imu_log_ns: np.ndarray
    sample_stamp_ns: np.ndarray | None = None
    nominal_rate_hz: float | None = None
    configured: dict | None = None


def load_timing_input(path: str, topics: dict, imu: dict, metadata: dict, notes: list) -> TimingInput:
    """Collect :class:`TimingInput` from an open run (``imu`` = the IMU arrays as read, file order)."""
    from gyro_sim import mcap as rec

    sample = None
    if SAMPLE_TIME_TOPIC in topics:
        try:
            sample = np.asarray(rec.read_vector3_arrays(path, SAMPLE_TIME_TOPIC, skip_bad_chunks=True,
                                                      warn=False)["t_ns"], dtype=np.int64)
        except (LookupError, ValueError) as exc:
            notes.append(f"{SAMPLE_TIME_TOPIC} unreadable ({exc}); timing from the IMU stamps only")
    nominal = None
    try:
        nominal = float(metadata["config"]["output_rate_hz"])
    except (KeyError, TypeError, ValueError):
        nominal = None
    params = ((metadata.get("run") or {}).get("parameters") or {}) if isinstance(metadata, dict) else {}
    configured = {k: params[k] for k in _CONFIG_KEYS if k in params}
    return TimingInput(np.array(imu["t_ns"], dtype=np.int64), np.array(imu["log_time_ns"], dtype=np.int64),
                       sample, nominal, configured)


def period_fit(t_ns: np.ndarray) -> tuple[float, float] | None:
    """``(period_s, standard error s)`` of a sample-time series (least squares against sample number).

    Examples
    --------
    >>> t = (np.arange(1000) * 1e9 / (200.0 * 1.002)).astype(np.int64)
    >>> p, se = period_fit(t)
    >>> round((1.0 / p / 200.0 - 1.0) * 1e6)
    2000
    """
    t = np.sort(np.asarray(t_ns, dtype=np.int64))
    if t.size < 3:
        return None
    d = np.diff(t)
    med = float(np.median(d))
    if med <= 0:
        return None
    x = np.round((t - t[0]) / med)
    y = (t - t[0]).astype(float)
    xm, ym = x.mean(), y.mean()
    sxx = float(((x - xm) ** 2).sum())
    if sxx <= 0:
        return None
    slope = float(((x - xm) * (y - ym)).sum() / sxx)
    res = y - ym - slope * (x - xm)
    se = float(np.sqrt((res @ res) / max(1, t.size - 2) / sxx))
    return slope / _NS, se / _NS


def _stats(d_s: np.ndarray) -> dict:
    n = int(d_s.size)
    std = float(d_s.std(ddof=1)) if n > 1 else 0.0
    p50, p95, p99 = (float(v) for v in np.percentile(d_s, [50, 95, 99]))
    return {"samples": n, "mean_s": float(d_s.mean()), "mean_se_s": std / np.sqrt(n), "std_s": std,
            "min_s": float(d_s.min()), "p50_s": p50, "p95_s": p95, "p99_s": p99, "max_s": float(d_s.max())}


def analyze_timing(ti: TimingInput) -> dict:
    """The ``timing`` section of the report (SI; see the module doc).

    Returns
    -------
    dict
        ``latency`` (stats dict or None, with ``reason``), ``clock`` (``period_s``,
        ``rate_hz``, ``nominal_rate_hz``, ``clock_offset_ppm``, ``clock_offset_se_ppm``,
        ``source``), ``stamp_vs_log_time_ppm``, ``configured`` (the node's timing parameters).
    """
    out: dict = {"configured": dict(ti.configured or {})}
    imu, sample = ti.imu_stamp_ns, ti.sample_stamp_ns
    if sample is None:
        out["latency"] = None
        out["latency_reason"] = f"no {SAMPLE_TIME_TOPIC} topic (true sample times not recorded)"
    elif sample.size != imu.size or imu.size == 0:
        out["latency"] = None
        out["latency_reason"] = (f"{imu.size} IMU vs {sample.size} {SAMPLE_TIME_TOPIC} messages: "
                                 "not matched by order")
    else:
        out["latency"] = _stats((imu - sample) * 1e-9)
    src, t = (SAMPLE_TIME_TOPIC, sample) if sample is not None and sample.size >= 3 else ("IMU stamps", imu)
    fit = period_fit(t)
    clock: dict = {"source": src, "nominal_rate_hz": ti.nominal_rate_hz}
    if fit is not None:
        p, se = fit
        clock.update(period_s=p, rate_hz=1.0 / p)
        if ti.nominal_rate_hz:
            clock["clock_offset_ppm"] = (1.0 / (p * ti.nominal_rate_hz) - 1.0) * 1e6
            clock["clock_offset_se_ppm"] = se / p * 1e6
    out["clock"] = clock
    out["stamp_vs_log_time_ppm"] = None
    if imu.size >= 3 and ti.imu_log_ns.size == imu.size:
        lg = (ti.imu_log_ns - ti.imu_log_ns[0]).astype(float)
        st = (imu - imu[0]).astype(float)
        den = float(((lg - lg.mean()) ** 2).sum())
        if den > 0:
            slope = float(((lg - lg.mean()) * (st - st.mean())).sum() / den)
            out["stamp_vs_log_time_ppm"] = (slope - 1.0) * 1e6
    return out


def render_timing_markdown(tm: dict) -> list:
    """Markdown lines of the timing section (times in ms)."""
    L = ["", "## Timing", ""]
    lat = tm.get("latency")
    if lat:
        L += [f"Stamp latency (IMU stamp - true sample time, {lat['samples']} samples matched by order): "
              f"mean {lat['mean_s'] * 1e3:.4g} +- {lat['mean_se_s'] * 1e3:.2g} ms (SE), std "
              f"{lat['std_s'] * 1e3:.3g} ms, min {lat['min_s'] * 1e3:.4g}, p50 {lat['p50_s'] * 1e3:.4g}, "
              f"p95 {lat['p95_s'] * 1e3:.4g}, p99 {lat['p99_s'] * 1e3:.4g}, max {lat['max_s'] * 1e3:.4g} ms.", ""]
    else:
        L += [f"Stamp latency: not computed ({tm.get('latency_reason', 'no data')}).", ""]
    c = tm.get("clock", {})
    if "period_s" in c:
        line = f"Sample rate {c['rate_hz']:.7g} Hz from {c['source']}"
        if "clock_offset_ppm" in c:
            line += (f": sample clock offset {c['clock_offset_ppm']:+.4g} +- {c['clock_offset_se_ppm']:.2g} ppm "
                     f"against the nominal {c['nominal_rate_hz']:.6g} Hz")
        L.append(line + ".")
    if tm.get("stamp_vs_log_time_ppm") is not None:
        L.append(f"IMU stamps against log time: {tm['stamp_vs_log_time_ppm']:+.4g} ppm.")
    if tm.get("configured"):
        L.append("Configured: " + ", ".join(f"{k} = {v}" for k, v in tm["configured"].items()) + ".")
    return L
