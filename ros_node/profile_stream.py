"""Rate profiles for :meth:`ros_node.handle.NodeHandle.stream`: sampling, and the hold per output period.

A profile is streamed as commands at ``rate_hz``: command ``i`` carries the profile at
``t_i = i / rate_hz`` and is held until the next one, the node's input semantics. In lock-step the
harness sends one command per output period instead, holding the mean of that piecewise-constant
input over the period, exactly what the node computes (:mod:`ros_node.input_stream`, whose code
does it here too). At ``rate_hz`` equal to the node's rate, period ``k`` holds ``profile(k /
rate_hz)``: ``gyro-sim simulate``'s held rate per period (:class:`gyro_sim.runs.profiles.RateProfile`).
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["sample_profile", "period_holds"]

_NS = 1_000_000_000
#: longest profile a stream takes (samples): ~7 h at 400 Hz, a few hundred MB as floats
MAX_SAMPLES = 10_000_000


def sample_profile(profile, rate_hz, seconds=None) -> np.ndarray:
    """The commands of a stream, ``(n, 3)`` rad/s; ValueError (one line) for a bad profile or rate.

    Parameters
    ----------
    profile : array_like (n, 3) or callable
        Rates per command, or ``profile(t) -> (x, y, z)`` with ``t`` the time since the stream's start (s).
    rate_hz : float
        Command rate (Hz), finite and > 0.
    seconds : float, optional
        Length of a callable's stream (required then); an array's is ``n / rate_hz``.
    """
    try:
        rate_hz = float(rate_hz)
    except (TypeError, ValueError):
        rate_hz = float("nan")
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"stream(rate_hz={rate_hz!r}): must be a finite number > 0 (Hz)")
    if callable(profile):
        if seconds is None:
            raise ValueError("stream(profile=<callable>): give seconds= (how long to stream it)")
        try:
            n = int(round(float(seconds) * rate_hz))
        except (TypeError, ValueError, OverflowError):
            n = 0
        if not 1 <= n <= MAX_SAMPLES:
            raise ValueError(f"stream(seconds={seconds!r}) at {rate_hz:g} Hz: gives {n} commands; "
                             f"need 1 to {MAX_SAMPLES}")
        rows = []
        for i in range(n):
            t = i / rate_hz
            try:
                r = np.asarray(profile(t), dtype=float)
            except Exception as exc:  # noqa: BLE001 - the user's profile: one line naming where
                raise ValueError(f"stream: profile({t!r}) raised {exc!r}") from None
            if r.shape != (3,):
                raise ValueError(f"stream: profile({t!r}) returned shape {r.shape}; it must return (x, y, z) rad/s")
            rows.append(r)
        values = np.array(rows)
    else:
        if seconds is not None:
            raise ValueError("stream(profile=<array>, seconds=...): an array's length is its duration; "
                             "drop seconds= or slice the array")
        try:
            values = np.asarray(profile, dtype=float)
        except (TypeError, ValueError):
            raise ValueError("stream: profile must be an (n, 3) array of rad/s or a callable of time") from None
        if values.ndim != 2 or values.shape[1] != 3 or not 1 <= values.shape[0] <= MAX_SAMPLES:
            raise ValueError(f"stream: profile array has shape {values.shape}; it must be (n, 3) rad/s, "
                             f"1 <= n <= {MAX_SAMPLES}")
    bad = ~np.isfinite(values)
    if bad.any():
        i = int(np.argwhere(bad)[0][0])
        raise ValueError(f"stream: profile row {i} (t = {i / rate_hz:g} s) is not finite: {values[i].tolist()}")
    return values


def period_holds(values: np.ndarray, rate_hz: float, output_rate_hz: float) -> np.ndarray:
    """The rate the node holds over each output period of a stream of ``values`` at ``rate_hz`` (lock-step).

    Periods ``[k T, (k + 1) T)`` with ``T = 1 / output_rate_hz`` from the stream's start, as many as
    the stream lasts (``round(n output_rate_hz / rate_hz)``, at least one); each holds the mean of
    the input over it, computed by the node's own :class:`ros_node.input_stream.InputStream` with the
    node's integer-nanosecond grid (:func:`ros_node.timing.grid_fraction`).
    """
    from ros_node.input_stream import InputStream
    from ros_node.timing import grid_fraction

    values = np.asarray(values, dtype=float)
    n = values.shape[0]
    if rate_hz == output_rate_hz:
        return values
    num, den = grid_fraction(output_rate_hz, 0.0)
    cnum, cden = grid_fraction(rate_hz, 0.0)
    m = max(1, int(round(n * output_rate_hz / rate_hz)))
    t0 = _NS  # any origin: only differences matter
    stream = InputStream(values[0])
    for i in range(n):
        stream.push(t0 + i * cnum // cden, tuple(values[i]))
    grid = [t0 + k * num // den for k in range(m + 1)]
    return stream.period_rates(grid[:-1], grid[1:], 0)
