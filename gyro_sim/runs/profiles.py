"""Angular-rate input profiles for headless runs (rad/s, sampled on the output grid).

A profile is a :class:`RateProfile`: ``n_steps`` rows of true body rates
``(n_axes,)`` held over each output period ``[k dt, (k+1) dt)``, generated
block by block (:meth:`RateProfile.block`), so a day-long run never holds
the whole profile in memory. :func:`make_profile`, :func:`profile_from_csv`
and :func:`profile_from_mcap` return the whole array (short runs, tests).
Axes get the same shape scaled by :data:`AXIS_GAINS` so that cross-axis
effects are separable in analysis.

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

from gyro_sim.validation import InputFileError, UserError, check_memory, format_bytes

__all__ = ["BUILTIN", "AXIS_GAINS", "RateProfile", "builtin_profile", "csv_profile", "mcap_profile",
           "make_profile", "profile_from_csv", "profile_from_mcap", "hold_onto_grid", "grid_steps",
           "mcap_topic_message_counts"]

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


def _finite_positive(x) -> bool:
    try:
        return math.isfinite(float(x)) and float(x) > 0
    except (TypeError, ValueError):
        return False


def grid_steps(duration_s: float, rate_hz: float, option: str = "--duration") -> int:
    """Output periods of ``duration_s`` at ``rate_hz``, validated (no allocation)."""
    if not _finite_positive(rate_hz):
        raise UserError(f"--rate-hz {rate_hz!r}: must be a finite number > 0")
    if not _finite_positive(duration_s):
        raise UserError(f"{option} {duration_s!r}: must be a finite number of seconds > 0")
    duration_s, rate_hz = float(duration_s), float(rate_hz)
    n_real = duration_s * rate_hz
    if not math.isfinite(n_real):
        raise UserError(f"{option} {duration_s!r} s at {rate_hz!r} Hz: too many output samples")
    n = int(round(n_real))
    if n < 1:
        raise UserError(f"{option} {duration_s!r} s at {rate_hz!r} Hz gives no output sample")
    return n


def _check_axes(n_axes: int) -> None:
    if n_axes not in (1, 2, 3):
        raise UserError(f"--axes {n_axes!r}: must be 1, 2 or 3")


def _builtin_shape(name: str, duration_s: float, t_last_s: float, amplitude_rad_s: float, freq_hz: float,
                   f_start_hz: float, f_stop_hz: float, segment_s: float) -> Callable[[np.ndarray], np.ndarray]:
    """``shape(t_s)`` of a built-in profile (one axis, unit gain); parameters validated here."""
    A = amplitude_rad_s
    if not math.isfinite(A):
        raise UserError(f"amplitude {A!r} rad/s: must be finite")
    if name == "step":
        if not (math.isfinite(segment_s) and segment_s > 0):
            raise UserError(f"--segment-s {segment_s!r}: must be a finite number of seconds > 0")
        levels = np.array([0.0, 1.0, 0.0, -1.0, 0.5, 0.0])
        return lambda t: A * levels[(t // segment_s).astype(int) % len(levels)]
    if name == "ramp":
        return lambda t: A * (2.0 * t / max(t_last_s, 1e-12) - 1.0)
    if name in ("sine", "demo") and not math.isfinite(freq_hz):
        raise UserError(f"--freq-hz {freq_hz!r}: must be finite")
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
    """A built-in profile, generated per block (see :func:`make_profile` for the shapes)."""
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
    """A built-in profile as one (n_steps, n_axes) array.

    * ``step``: levels 0, +A, 0, -A, +A/2, 0 ... each ``segment_s`` long;
    * ``ramp``: linear from -A to +A over the run;
    * ``sine``: ``A sin(2 pi f t)``;
    * ``chirp``: logarithmic sweep ``f_start -> f_stop`` at amplitude A;
    * ``zero``: 0 (noise runs);
    * ``demo``: steps then sines (the ``make run`` demo shape).
    """
    return builtin_profile(name, duration_s, rate_hz, n_axes, amplitude_rad_s, freq_hz, f_start_hz, f_stop_hz,
                           segment_s).array()


class _Hold:
    """Zero-order hold of samples ``(t_src, w_src)``, sorted once, evaluated per block."""

    def __init__(self, t_src_s: np.ndarray, w_src: np.ndarray):
        order = np.argsort(t_src_s, kind="stable")
        self.t_s, self.w = t_src_s[order], w_src[order]

    def __call__(self, t_grid_s: np.ndarray) -> np.ndarray:
        idx = np.searchsorted(self.t_s, t_grid_s, side="right") - 1
        return self.w[np.clip(idx, 0, len(self.t_s) - 1)]


def hold_onto_grid(t_src_s: np.ndarray, w_src: np.ndarray, t_grid_s: np.ndarray) -> np.ndarray:
    """Zero-order hold of samples ``(t_src, w_src)`` onto ``t_grid`` (last sample at or before each time)."""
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
    """A table with header ``t_s, wx_rad_s[, wy_rad_s, wz_rad_s]`` (any column names; first is time in s)."""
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


def _mcap_rates(path: str, n_axes: int, topic: str | None) -> tuple[np.ndarray, np.ndarray]:
    """(t_s, rates) of the chosen topic, read after the topic and memory checks."""
    from gyro_sim import mcap as rec

    size = _input_size(Path(path), "input recording")
    try:
        topics = rec.list_topics(path)
    except Exception as exc:  # noqa: BLE001 - any failure to parse is a one-line user error
        detail = str(exc).removeprefix(f"{path}: ") or type(exc).__name__
        raise InputFileError(f"{path}: {detail}; expected an MCAP recording" if detail.startswith("not an MCAP file")
                        else f"{path}: not a readable MCAP file ({detail})") from None
    has = ", ".join(sorted(topics)) or "no topics (the file is empty or ends before its first channel)"
    if topic is None:
        topic = next((c for c in (rec.TOPIC_TRUE_RATE, rec.TOPIC_ANGULAR_RATE_CMD, rec.TOPIC_IMU) if c in topics),
                     None)
        if topic is None:
            raise UserError(f"{path}: none of {rec.TOPIC_TRUE_RATE}, {rec.TOPIC_ANGULAR_RATE_CMD}, {rec.TOPIC_IMU}; "
                            f"choose --topic; it has {has}")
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
    """Rates from a recorded topic (sensor_msgs/Imu angular_velocity or a Vector3Stamped), held onto the grid."""
    _check_axes(n_axes)
    t, w = _mcap_rates(os.fspath(path), n_axes, topic)
    dur = duration_s if duration_s is not None else float(t.max()) + 1.0 / rate_hz
    return RateProfile(grid_steps(dur, rate_hz), n_axes, rate_hz, _Hold(t, w))


def profile_from_mcap(path, rate_hz: float, n_axes: int = 3, topic: str | None = None,
                      duration_s: float | None = None) -> np.ndarray:
    """:func:`mcap_profile` as one array."""
    return mcap_profile(path, rate_hz, n_axes, topic, duration_s).array()
