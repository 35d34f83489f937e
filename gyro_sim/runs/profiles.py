"""Angular-rate input profiles (rad/s, sampled on the output grid): the one source of rate sequences.

Streamed profiles
-----------------
A profile is a :class:`RateProfile`: ``n_steps`` rows of true body rates
``(n_axes,)`` held over each output period ``[k dt, (k+1) dt)``, generated
block by block (:meth:`RateProfile.block`), so a day-long run never holds
the whole profile in memory. :func:`make_profile`, :func:`profile_from_csv`
and :func:`profile_from_mcap` return the whole array (short runs, tests).
Axes get the same shape scaled by :data:`AXIS_GAINS` so that cross-axis
effects are separable in analysis.

Rate tables (in memory)
-----------------------
Short piecewise-constant tables and sweeps for the analysis, its tests and
the parameter sweep, each an ``(n, n_axes)`` float64 array in rad/s:

* :func:`piecewise_constant`: ``(duration_s, rate)`` segments, each held for
  ``round(duration_s fs)`` samples (the building block of the tables);
* :func:`step_table`: rest, then each level (and its negative) on one axis
  at a time (``gyro_sim.runs.synth`` and the analysis tests);
* :func:`level_table`: rest, each level and its negative on all axes at
  once, then a rest tail (one case of ``gyro-sim sweep``), with
  :func:`table_levels`, :func:`level_table_segments` and
  :func:`level_table_steps` for its levels, layout and length;
* :func:`chirp`: a linear or logarithmic frequency sweep.

Inputs
------
A CSV table or a recorded MCAP topic is held in memory at its own size (not
the run's); it is checked against
:data:`gyro_sim.validation.MEMORY_FRACTION` of the available memory before it is
read. Malformed inputs raise :class:`gyro_sim.validation.InputFileError` naming
the file, line and column (CSV) or what the reader found (MCAP).
"""
from __future__ import annotations

import csv
import math
import os
from array import array
from pathlib import Path
from typing import Callable

import numpy as np

from gyro_sim.validation import (
    InputFileError,
    ParameterError,
    UserError,
    check_memory,
    choice,
    format_bytes,
    positive,
    real,
)

__all__ = ["BUILTIN", "AXIS_GAINS", "RateProfile", "builtin_profile", "csv_profile", "mcap_profile",
           "make_profile", "profile_from_csv", "profile_from_mcap", "hold_onto_grid", "grid_steps",
           "mcap_topic_message_counts", "piecewise_constant", "step_table", "table_levels", "level_table",
           "level_table_segments", "level_table_steps", "chirp"]

BUILTIN = ("step", "ramp", "sine", "chirp", "zero", "demo")
#: per-axis gains of the built-in shapes (x, y, z)
AXIS_GAINS = np.array([1.0, -0.6, 0.3])
#: bytes of memory per byte of a CSV table file while it is parsed and held (float64 values)
_CSV_MEMORY_PER_FILE_BYTE = 4
#: bytes per recorded message held as a profile (stamps, 3 rates, covariance, frame id; x2 while assembled)
_MCAP_MEMORY_PER_MESSAGE = 2 * 160


class RateProfile:
    """True body rates (rad/s) on the output grid, generated block by block.

    Parameters
    ----------
    n_steps : int
        Output periods.
    n_axes : int
        Columns (1 or 3).
    rate_hz : float
        Output rate (Hz); period ``k`` starts at ``t = k / rate_hz``.
    make_block : callable
        ``make_block(t_s)`` with ``t_s`` (m,) the period starts (s), returns (m, n_axes) rad/s.
    """

    def __init__(self, n_steps: int, n_axes: int, rate_hz: float, make_block: Callable[[np.ndarray], np.ndarray]):
        self.n_steps = int(n_steps)
        self.n_axes = int(n_axes)
        self.rate_hz = float(rate_hz)
        self._make_block = make_block
        self._array: np.ndarray | None = None

    @classmethod
    def from_array(cls, omega_rad_s, rate_hz: float) -> "RateProfile":
        """Wrap an (n_steps, n_axes) array (already in memory)."""
        w = np.asarray(omega_rad_s, dtype=float)
        if w.ndim == 1:
            w = w[:, None]
        prof = cls(w.shape[0], w.shape[1], rate_hz, None)
        prof._array = w
        return prof

    @property
    def duration_s(self) -> float:
        return self.n_steps / self.rate_hz

    @property
    def nbytes(self) -> int:
        """Memory of the whole profile as one float64 array (what streaming avoids)."""
        return 8 * self.n_steps * self.n_axes

    def block(self, k0: int, k1: int) -> np.ndarray:
        """Rows ``k0 .. k1-1`` as an (k1 - k0, n_axes) float64 array."""
        k0, k1 = max(0, int(k0)), min(self.n_steps, int(k1))
        if self._array is not None:
            return self._array[k0:k1]
        return self._make_block(np.arange(k0, k1) / self.rate_hz)

    def array(self) -> np.ndarray:
        """The whole profile in memory (short runs)."""
        return self.block(0, self.n_steps)


def _option(check, value, message: str, *args):
    """``check(field, value, *args)`` of :mod:`gyro_sim.validation`; a refusal is one :class:`UserError` line.

    The shared check decides; ``message`` keeps the command line's terms (the option and its value).
    """
    try:
        return check("value", value, *args)
    except ParameterError:
        raise UserError(message) from None


def grid_steps(duration_s: float, rate_hz: float, option: str = "--duration") -> int:
    """Output periods of a run, validated (no allocation).

    Parameters
    ----------
    duration_s : float
        Run length (s), finite and > 0.
    rate_hz : float
        Output rate (Hz), finite and > 0.
    option : str
        Option named in the error message for ``duration_s``.

    Returns
    -------
    int
        ``round(duration_s rate_hz)``, at least 1.

    Raises
    ------
    UserError
        A non-finite or non-positive value, or a product that gives no (or too many) samples.
    """
    rate_hz = _option(positive, rate_hz, f"--rate-hz {rate_hz!r}: must be a finite number > 0")
    duration_s = _option(positive, duration_s, f"{option} {duration_s!r}: must be a finite number of seconds > 0")
    n_real = duration_s * rate_hz
    if not math.isfinite(n_real):
        raise UserError(f"{option} {duration_s!r} s at {rate_hz!r} Hz: too many output samples")
    n = int(round(n_real))
    if n < 1:
        raise UserError(f"{option} {duration_s!r} s at {rate_hz!r} Hz gives no output sample")
    return n


def _check_axes(n_axes: int) -> None:
    _option(choice, n_axes, f"--axes {n_axes!r}: must be 1, 2 or 3", (1, 2, 3))


def _builtin_shape(name: str, duration_s: float, t_last_s: float, amplitude_rad_s: float, freq_hz: float,
                   f_start_hz: float, f_stop_hz: float, segment_s: float) -> Callable[[np.ndarray], np.ndarray]:
    """``shape(t_s)`` of a built-in profile (one axis, unit gain); parameters validated here."""
    A = amplitude_rad_s
    _option(real, A, f"amplitude {A!r} rad/s: must be finite")
    if name == "step":
        _option(positive, segment_s, f"--segment-s {segment_s!r}: must be a finite number of seconds > 0")
        levels = np.array([0.0, 1.0, 0.0, -1.0, 0.5, 0.0])
        return lambda t: A * levels[(t // segment_s).astype(int) % len(levels)]
    if name == "ramp":
        return lambda t: A * (2.0 * t / max(t_last_s, 1e-12) - 1.0)
    if name in ("sine", "demo"):
        _option(real, freq_hz, f"--freq-hz {freq_hz!r}: must be finite")
    if name == "sine":
        return lambda t: A * np.sin(2 * np.pi * freq_hz * t)
    if name == "chirp":
        if not (0 < f_start_hz < f_stop_hz < math.inf):
            raise UserError(f"chirp needs 0 < --f-start-hz < --f-stop-hz (got {f_start_hz}, {f_stop_hz})")
        T = max(t_last_s, 1e-12)
        k = np.log(f_stop_hz / f_start_hz) / T
        return lambda t: A * np.sin(2 * np.pi * f_start_hz * (np.exp(k * t) - 1) / k)
    if name == "zero":
        return np.zeros_like
    if name == "demo":
        half = duration_s / 2
        levels = np.array([0.0, 1.0, -1.0, 0.5])
        seg = max(half / len(levels), 1e-3)

        def demo(t):
            steps = A * levels[np.minimum((t // seg).astype(int), len(levels) - 1)]
            sines = A * np.sin(2 * np.pi * freq_hz * (t - half))
            return np.where(t < half, steps, sines)

        return demo
    raise UserError(f"unknown profile {name!r} (choose {', '.join(BUILTIN)}, a .csv table or a .mcap run)")


def builtin_profile(name: str, duration_s: float, rate_hz: float, n_axes: int = 3, amplitude_rad_s: float = 1.0,
                    freq_hz: float = 2.0, f_start_hz: float = 0.5, f_stop_hz: float = 100.0,
                    segment_s: float = 2.0) -> RateProfile:
    """A built-in profile, generated per block (see :func:`make_profile` for the shapes).

    Parameters
    ----------
    name : {"step", "ramp", "sine", "chirp", "zero", "demo"}
        Shape.
    duration_s : float
        Run length (s).
    rate_hz : float
        Output rate (Hz).
    n_axes : int
        Columns (1, 2 or 3), the shape scaled by :data:`AXIS_GAINS`.
    amplitude_rad_s : float
        Amplitude ``A`` (rad/s).
    freq_hz : float
        Sine frequency (Hz; ``sine``, ``demo``).
    f_start_hz, f_stop_hz : float
        Chirp start and stop frequencies (Hz).
    segment_s : float
        Step segment length (s; ``step``).

    Returns
    -------
    RateProfile

    Raises
    ------
    UserError
        An unknown name or an invalid value (one line naming the option).
    """
    if name not in BUILTIN:
        raise UserError(f"unknown profile {name!r} (choose {', '.join(BUILTIN)}, a .csv table or a .mcap run)")
    _check_axes(n_axes)
    n = grid_steps(duration_s, rate_hz)
    shape = _builtin_shape(name, duration_s, (n - 1) / rate_hz, amplitude_rad_s, freq_hz, f_start_hz, f_stop_hz,
                           segment_s)
    gains = AXIS_GAINS[None, :n_axes]
    return RateProfile(n, n_axes, rate_hz, lambda t: shape(t)[:, None] * gains)


def make_profile(name: str, duration_s: float, rate_hz: float, n_axes: int = 3, amplitude_rad_s: float = 1.0,
                 freq_hz: float = 2.0, f_start_hz: float = 0.5, f_stop_hz: float = 100.0,
                 segment_s: float = 2.0) -> np.ndarray:
    """A built-in profile as one ``(n_steps, n_axes)`` array (rad/s); parameters of :func:`builtin_profile`.

    * ``step``: levels 0, +A, 0, -A, +A/2, 0 ... each ``segment_s`` long;
    * ``ramp``: linear from -A to +A over the run;
    * ``sine``: ``A sin(2 pi f t)``;
    * ``chirp``: logarithmic sweep ``f_start -> f_stop`` at amplitude A;
    * ``zero``: 0 (noise runs);
    * ``demo``: steps then sines (the ``make run`` demo shape).
    """
    return builtin_profile(name, duration_s, rate_hz, n_axes, amplitude_rad_s, freq_hz, f_start_hz, f_stop_hz,
                           segment_s).array()


# ------------------------------------------------------------------ rate tables (in memory)
def piecewise_constant(fs_hz: float, segments, n_axes: int = 3) -> np.ndarray:
    """Rates held constant per segment, as one array.

    Parameters
    ----------
    fs_hz : float
        Sample (output) rate (Hz).
    segments : iterable of (float, float or array_like)
        ``(duration_s, rate_rad_s)``: a segment of ``round(duration_s fs_hz)`` samples at
        ``rate_rad_s`` (rad/s), a scalar for every axis or an ``(n_axes,)`` vector.
    n_axes : int
        Columns.

    Returns
    -------
    numpy.ndarray, shape (n, n_axes)
        Rates (rad/s), float64; ``n`` the sum of the segment lengths.

    Examples
    --------
    >>> piecewise_constant(10.0, [(0.2, 0.0), (0.1, [1.0, -1.0])], n_axes=2).tolist()
    [[0.0, 0.0], [0.0, 0.0], [1.0, -1.0]]
    """
    rows = [np.zeros((0, n_axes))]
    for duration_s, rate_rad_s in segments:
        rows.append(np.full((int(round(duration_s * fs_hz)), n_axes), rate_rad_s, dtype=float))
    return np.concatenate(rows)


def step_table(fs_hz: float, levels_rad_s, dwell_s: float, n_axes: int = 3, rest_s: float = 0.0,
               axes=None, both_signs: bool = True) -> np.ndarray:
    """A rate table: rest, then for each axis each level (and its negative), ``dwell_s`` each.

    Parameters
    ----------
    fs_hz : float
        Sample rate (Hz).
    levels_rad_s : sequence of float
        Table rates (rad/s), applied in order.
    dwell_s : float
        Time per level (s).
    n_axes : int
        Columns.
    rest_s : float
        Initial rest at zero rate (s).
    axes : sequence of int, optional
        Axes exercised, in order (default all, x first); the others stay at 0.
    both_signs : bool
        Each level followed by its negative (default) or positive levels only.

    Returns
    -------
    numpy.ndarray, shape (n, n_axes)
        Rates (rad/s).
    """
    segments = [(rest_s, 0.0)]
    for ax in (range(n_axes) if axes is None else axes):
        for lv in levels_rad_s:
            for sgn in ((1, -1) if both_signs else (1,)):
                rate = np.zeros(n_axes)
                rate[ax] = sgn * lv
                segments.append((dwell_s, rate))
    return piecewise_constant(fs_hz, segments, n_axes)


def table_levels(max_rad_s: float, n_levels: int) -> np.ndarray:
    """The positive levels ``max_rad_s * (1, 2, ..., n_levels) / n_levels`` of a :func:`level_table` (rad/s)."""
    return max_rad_s * np.arange(1, n_levels + 1) / n_levels


def _level_segments(levels_rad_s, dwell_s: float, rest_s: float, tail_s: float) -> list:
    segments = [(rest_s, 0.0)]
    for lv in levels_rad_s:
        for sgn in (1, -1):
            segments.append((dwell_s, sgn * lv))
    return segments + [(tail_s, 0.0)]


def level_table(fs_hz: float, levels_rad_s, dwell_s: float, n_axes: int = 3, rest_s: float = 0.0,
                tail_s: float = 0.0) -> np.ndarray:
    """Rest, then each level and its negative on all axes at once (``dwell_s`` each), then a rest tail.

    The profile of one ``gyro-sim sweep`` case: the start-up transient at rest, the rate table for
    the scale factor, steps and Fig. 3 points, and the tail at rest for the Allan deviation.

    Parameters
    ----------
    fs_hz : float
        Sample rate (Hz).
    levels_rad_s : sequence of float
        Positive table rates (rad/s), e.g. :func:`table_levels`.
    dwell_s : float
        Time per level and sign (s).
    n_axes : int
        Columns (all get the same rate).
    rest_s, tail_s : float
        Rest before and after the table (s).

    Returns
    -------
    numpy.ndarray, shape (n, n_axes)
        Rates (rad/s); ``n`` is :func:`level_table_steps`.
    """
    return piecewise_constant(fs_hz, _level_segments(levels_rad_s, dwell_s, rest_s, tail_s), n_axes)


def level_table_segments(fs_hz: float, levels_rad_s, dwell_s: float, rest_s: float = 0.0) -> list:
    """Where each level of a :func:`level_table` sits.

    Returns
    -------
    list of (int, int, float, int)
        ``(start, stop, level_rad_s, sign)``: sample indices ``start:stop`` of the level held at
        ``sign * level_rad_s`` (rad/s), in the order of the table.
    """
    n_d = int(round(dwell_s * fs_hz))
    k = int(round(rest_s * fs_hz))
    out = []
    for lv in levels_rad_s:
        for sgn in (1, -1):
            out.append((k, k + n_d, lv, sgn))
            k += n_d
    return out


def level_table_steps(fs_hz: float, n_levels: int, dwell_s: float, rest_s: float = 0.0, tail_s: float = 0.0) -> int:
    """Samples of a :func:`level_table` with ``n_levels`` levels (computed, nothing allocated)."""
    n_d = int(round(dwell_s * fs_hz))
    return int(round(rest_s * fs_hz)) + 2 * n_levels * n_d + int(round(tail_s * fs_hz))


def chirp(fs_hz: float, duration_s: float, f0_hz: float, f1_hz: float, amplitude_rad_s: float, n_axes: int = 3,
          method: str = "logarithmic") -> np.ndarray:
    """A frequency sweep ``A cos(phase)`` starting at ``-90 deg`` (a sine at ``t = 0``), the same on every axis.

    Parameters
    ----------
    fs_hz : float
        Sample rate (Hz).
    duration_s : float
        Sweep length (s); ``round(duration_s fs_hz)`` samples.
    f0_hz, f1_hz : float
        Frequency at the start and at ``duration_s`` (Hz).
    amplitude_rad_s : float
        Amplitude ``A`` (rad/s).
    n_axes : int
        Columns.
    method : {"logarithmic", "linear", "quadratic", "hyperbolic"}
        Frequency law of :func:`scipy.signal.chirp`.

    Returns
    -------
    numpy.ndarray, shape (n, n_axes)
        Rates (rad/s).
    """
    from scipy.signal import chirp as _chirp

    t = np.arange(int(round(duration_s * fs_hz))) / fs_hz
    x = amplitude_rad_s * _chirp(t, f0_hz, duration_s, f1_hz, method=method, phi=-90)
    return np.repeat(x[:, None], n_axes, axis=1)


class _Hold:
    """Zero-order hold of samples ``(t_src, w_src)``, sorted once, evaluated per block."""

    def __init__(self, t_src_s: np.ndarray, w_src: np.ndarray):
        order = np.argsort(t_src_s, kind="stable")
        self.t_s, self.w = t_src_s[order], w_src[order]

    def __call__(self, t_grid_s: np.ndarray) -> np.ndarray:
        idx = np.searchsorted(self.t_s, t_grid_s, side="right") - 1
        return self.w[np.clip(idx, 0, len(self.t_s) - 1)]


def hold_onto_grid(t_src_s: np.ndarray, w_src: np.ndarray, t_grid_s: np.ndarray) -> np.ndarray:
    """Zero-order hold of samples onto a grid: the last sample at or before each grid time.

    Parameters
    ----------
    t_src_s : numpy.ndarray, shape (m,)
        Sample times (s), any order.
    w_src : numpy.ndarray, shape (m, ...)
        Samples (e.g. rad/s).
    t_grid_s : numpy.ndarray, shape (n,)
        Grid times (s); before the first sample the first sample is held.

    Returns
    -------
    numpy.ndarray, shape (n, ...)
    """
    return _Hold(np.asarray(t_src_s), np.asarray(w_src))(t_grid_s)


def _input_size(path: Path, what: str) -> int:
    """Size of an input file (bytes); missing, directory or unreadable is an :class:`InputFileError`."""
    if not path.exists():
        raise InputFileError(f"{what} not found: {path}; give an existing file")
    if path.is_dir():
        raise InputFileError(f"{what} {path}: is a directory, expected a file")
    try:
        with path.open("rb"):
            pass
        return path.stat().st_size
    except OSError as exc:
        raise InputFileError(f"{what} {path}: cannot read it ({exc.strerror or exc})") from None


def _csv_rows(path: Path, n_axes: int) -> tuple[np.ndarray, int]:
    """Data rows of a CSV table as (n, ncol) float64; errors name line and column (1-based)."""
    vals = array("d")
    ncol = None
    line = 0
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            reader = csv.reader(fh)
            header = next(reader, None)
            for row in reader:
                line = reader.line_num
                if not row or not any(c.strip() for c in row):
                    continue
                if ncol is None:
                    ncol = len(row)
                    if ncol < 1 + n_axes:
                        raise InputFileError(f"{path}: line {line}: needs a time column and {n_axes} rate column(s), "
                                             f"has {ncol} columns")
                elif len(row) != ncol:
                    raise InputFileError(f"{path}: line {line}: {len(row)} columns, the first data row has {ncol}")
                for j, cell in enumerate(row):
                    try:
                        v = float(cell)
                    except ValueError:
                        raise InputFileError(f"{path}: line {line}, column {j + 1}: {cell.strip()!r} is not a "
                                             "number (values in s and rad/s)") from None
                    if not math.isfinite(v):
                        raise InputFileError(f"{path}: line {line}, column {j + 1}: {cell.strip()!r} (NaN or Inf)")
                    vals.append(v)
    except csv.Error as exc:
        raise InputFileError(f"{path}: line {line + 1}: malformed CSV ({exc})") from None
    except UnicodeDecodeError as exc:
        raise InputFileError(f"{path}: not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at offset "
                             f"{exc.start}); expected a CSV table") from None
    if header is None or ncol is None:
        raise InputFileError(f"{path}: needs a header row and at least one data row")
    return np.frombuffer(vals, dtype=float).reshape(-1, ncol), ncol


def csv_profile(path, rate_hz: float, n_axes: int = 3, duration_s: float | None = None) -> RateProfile:
    """Rates from a CSV table, held onto the output grid.

    Parameters
    ----------
    path : path-like
        Table with a header row (any column names) and columns ``t_s, wx_rad_s[, wy_rad_s, wz_rad_s]``:
        time (s) and rates (rad/s).
    rate_hz : float
        Output rate (Hz).
    n_axes : int
        Rate columns used (1, 2 or 3).
    duration_s : float, optional
        Run length (s); default the table's span plus one period.

    Returns
    -------
    RateProfile

    Raises
    ------
    InputFileError
        Missing, unreadable or malformed table (file, line and column named).
    ResourceLimitError
        The table does not fit in the memory limit.
    """
    path = Path(path)
    _check_axes(n_axes)
    size = _input_size(path, "profile table")
    check_memory(_CSV_MEMORY_PER_FILE_BYTE * size, f"profile table {path} ({format_bytes(size)})",
                 "resample it to fewer rows")
    data, _ = _csv_rows(path, n_axes)
    t = data[:, 0] - data[0, 0]
    dur = duration_s if duration_s is not None else float(t.max()) + 1.0 / rate_hz
    n = grid_steps(dur, rate_hz)
    return RateProfile(n, n_axes, rate_hz, _Hold(t, data[:, 1:1 + n_axes].copy()))


def profile_from_csv(path, rate_hz: float, n_axes: int = 3, duration_s: float | None = None) -> np.ndarray:
    """:func:`csv_profile` as one array."""
    return csv_profile(path, rate_hz, n_axes, duration_s).array()


def mcap_topic_message_counts(path) -> dict[str, int] | None:
    """``{topic: messages}`` from the summary statistics of a complete MCAP file (None without them)."""
    from mcap.reader import make_reader

    try:
        with open(path, "rb") as fh:
            summary = make_reader(fh).get_summary()
    except Exception:  # noqa: BLE001 - no (usable) summary: the caller falls back to the file size
        return None
    if summary is None or summary.statistics is None:
        return None
    counts: dict[str, int] = {}
    for cid, n in summary.statistics.channel_message_counts.items():
        ch = summary.channels.get(cid)
        if ch is not None:
            counts[ch.topic] = counts.get(ch.topic, 0) + int(n)
    return counts


def _default_rate_topic(path: str, topics: dict) -> str:
    """The topic to read rates from when none is given.

    A gyro_sim run's true rate (then its command, then ``/imu``) when present; otherwise the one
    angular-rate-bearing topic (``sensor_msgs/Imu`` or ``geometry_msgs/Vector3Stamped``) when there
    is exactly one; otherwise a :class:`UserError` listing the candidates with their types.
    """
    from gyro_sim import mcap as rec

    for c in (rec.TOPIC_TRUE_RATE, rec.TOPIC_ANGULAR_RATE_CMD, rec.TOPIC_IMU):
        if c in topics:
            return c
    rated = sorted(t for t, ty in topics.items() if ty in (rec.IMU_TYPE, rec.VECTOR3_STAMPED_TYPE))
    if len(rated) == 1:
        return rated[0]
    if not rated:
        has = ", ".join(f"{t} ({ty})" for t, ty in sorted(topics.items())) or "no topics"
        raise UserError(f"{path}: no angular-rate topic (sensor_msgs/msg/Imu or geometry_msgs/msg/Vector3Stamped); "
                        f"it has {has}")
    listed = ", ".join(f"{t} ({topics[t]})" for t in rated)
    raise UserError(f"{path}: {len(rated)} topics carry angular rates: {listed}; choose one with --topic")


def _mcap_rates(path: str, n_axes: int, topic: str | None) -> tuple[np.ndarray, np.ndarray]:
    """(t_s, rates) of the chosen topic, read after the topic and memory checks."""
    from gyro_sim import mcap as rec

    size = _input_size(Path(path), "input recording")
    topics = rec.list_topics(path)  # InputFileError: one line naming the file
    has = ", ".join(sorted(topics)) or "no topics (the file is empty or ends before its first channel)"
    if topic is None:
        topic = _default_rate_topic(path, topics)
    if topic not in topics:
        raise UserError(f"--topic {topic}: not in {path}; it has {has}")
    counts = mcap_topic_message_counts(path)
    need = (_MCAP_MEMORY_PER_MESSAGE * counts.get(topic, 0) if counts is not None
            else _CSV_MEMORY_PER_FILE_BYTE * size)
    check_memory(need, f"input recording {path} (topic {topic})", "cut the recording shorter first")
    try:
        if topics[topic] == rec.IMU_TYPE:
            arr = rec.read_imu_arrays(path, topic)
            t_ns, w = arr["t_ns"], arr["angular_velocity"]
        else:
            arr = rec.read_vector3_arrays(path, topic)
            t_ns, w = arr["t_ns"], arr["xyz"]
    except (LookupError, ValueError) as exc:
        raise InputFileError(f"{path}: cannot read topic {topic} ({exc})") from None
    if len(t_ns) == 0:
        raise UserError(f"{path}: topic {topic} has no readable messages")
    t = (np.asarray(t_ns) - t_ns[0]) * 1e-9
    w = np.asarray(w, dtype=float)[:, :n_axes]
    good = np.all(np.isfinite(w), axis=1)
    if not good.any():
        raise UserError(f"{path}: topic {topic} has no finite rates")
    return t[good], w[good]


def mcap_profile(path, rate_hz: float, n_axes: int = 3, topic: str | None = None,
                 duration_s: float | None = None) -> RateProfile:
    """Rates from a recorded MCAP topic, held onto the output grid.

    Parameters
    ----------
    path : path-like
        MCAP recording.
    rate_hz : float
        Output rate (Hz).
    n_axes : int
        Rate components used (1, 2 or 3).
    topic : str, optional
        ``sensor_msgs/Imu`` (angular velocity) or ``geometry_msgs/Vector3Stamped`` topic, rad/s;
        default ``/gyro_sim/true_rate``, else ``/angular_rate_cmd``, else ``/imu``, else the only
        angular-rate-bearing topic (several: the error lists them with their types).
    duration_s : float, optional
        Run length (s); default the recording's span plus one period.

    Returns
    -------
    RateProfile

    Raises
    ------
    InputFileError, UserError
        An unreadable file, a missing topic (the message lists the file's topics) or no finite rates.
    """
    _check_axes(n_axes)
    t, w = _mcap_rates(os.fspath(path), n_axes, topic)
    dur = duration_s if duration_s is not None else float(t.max()) + 1.0 / rate_hz
    return RateProfile(grid_steps(dur, rate_hz), n_axes, rate_hz, _Hold(t, w))


def profile_from_mcap(path, rate_hz: float, n_axes: int = 3, topic: str | None = None,
                      duration_s: float | None = None) -> np.ndarray:
    """:func:`mcap_profile` as one array."""
    return mcap_profile(path, rate_hz, n_axes, topic, duration_s).array()
