"""The errors that are fixed within a run: axis errors, turn-on bias, rate ramp, saturation, quantisation.

Random draws here happen once per run, at construction, each from its own
stream; after that every term is a deterministic function of the true rate
and of time. The terms read a sensor-neutral
:class:`~gyro_sim.emulator.errors.spec.TermSpec` (or any sensor configuration,
through its ``term_spec()``), so the same code serves the gyro (unit rad/s,
below) and the accelerometer (unit m/s^2, "rate" read as "specific force",
"angle" as "velocity"); the fields are declared in
:class:`~gyro_sim.emulator.errors.model.ErrorModelConfig` and
:class:`~gyro_sim.emulator.errors.accel.AccelErrorModelConfig`.

Scale factor, nonlinearity and axis errors
    The sensed (noise-free) rate of axis ``i`` is::

        y_i = (1 + s_i) (A w)_i + FS [c2 u_i^2 + c3 u_i^3],   u_i = (A w)_i / FS

    with ``A = I + E`` the axis matrix (row ``i`` is the actual sensitive
    direction of axis ``i``; off-diagonal entries are small misalignment
    angles [rad] and cross-axis sensitivities [-]), ``s_i`` the scale-factor
    error [-], ``FS`` the full scale (the measurement range) [rad/s] and
    ``c2``, ``c3`` the deviations at full scale as fractions of full scale,
    so that ``y = FS (1 + c2 + c3)`` at ``w = FS`` with ``A = I``, ``s = 0``.
Turn-on bias ``b`` [rad/s]
    A constant drawn once per run and axis, ``N(0, sigma^2)``.
Rate ramp ``R`` [rad/s^2]
    Deterministic drift ``+R t`` on every axis; sample ``k`` is its period
    average ``R (k + 1/2) dt``; ``sigma_A(tau) = R tau / sqrt(2)``.
Saturation [rad/s]
    Clip to ``[-range, +range]``; the clipped samples are flagged.
Quantisation ``q`` [rad/s]
    ``"rate"`` mode (generic ``"sample"``; the accelerometer's ``"acceleration"``)
    rounds each sample to a multiple of ``q``. When the signal
    moves by many quanta between samples the rounding error is close to white
    and uniform, variance ``q^2 / 12``: it adds to the white noise (Allan slope
    -1/2, ``N_q = q / sqrt(12 fs)``), not to a slope -1 term.
    ``"angle"`` mode (generic ``"integral"``; the accelerometer's ``"velocity"``: IEEE 1293
    velocity quantisation) accumulates angle and publishes whole angle quanta
    ``q dt`` per period, carrying the remainder (an incremental-angle output).
    The published angle never differs from the true one by more than
    ``q dt / 2``; the rate error is the first difference of an angle error
    uniform in ``+-q dt / 2``: IEEE 952 angle quantisation noise with
    ``Q = q dt / sqrt(12)`` [rad], ``sigma_A = sqrt(3) Q / tau``, sample
    variance ``q^2 / 6``. Either form assumes a busy signal (otherwise the
    error is deterministic and signal dependent).
"""
from __future__ import annotations

import numpy as np

from gyro_sim.emulator.errors.spec import TermSpec, as_term_spec
from gyro_sim.validation import ParameterError, integer, positive

__all__ = [
    "axis_errors_are_identity",
    "quantization_variance",
    "quantization_variance_rad2_s2",
    "quantize_rate",
    "saturate",
    "AxisErrors",
    "TurnOnBias",
    "RateRamp",
    "Quantizer",
]


# --------------------------------------------------------------------------- #
# scale factor, nonlinearity, misalignment / cross-axis sensitivity
# --------------------------------------------------------------------------- #
def axis_errors_are_identity(config: TermSpec) -> bool:
    """True when ``config`` (a TermSpec or a sensor configuration) has no scale-factor, nonlinearity or axis
    term (sensed = true)."""
    spec = as_term_spec(config)
    return (
        spec.scale_factor_sigma_ppm == 0 and not spec.scale_factor_error_ppm
        and spec.nonlinearity_quadratic_fs == 0 and spec.nonlinearity_cubic_fs == 0
        and spec.misalignment_sigma_rad == 0 and spec.cross_axis_sigma == 0
        and spec.axis_matrix is None
    )


class AxisErrors:
    """Per-run scale-factor errors and axis matrix, then a memoryless map.

    Parameters
    ----------
    config : TermSpec or a sensor configuration
        Reads ``scale_factor_*``, ``nonlinearity_*_fs``, ``misalignment_sigma_rad``,
        ``cross_axis_sigma``, ``axis_matrix`` and ``measurement_range``
        (the full scale, in the sensor's unit).
    n_axes : int
        1 or 3 (axis errors need 3).
    rng_scale_factor, rng_misalignment, rng_cross_axis : numpy.random.Generator
        Private streams for the per-run draws.

    Attributes
    ----------
    scale_factor_error : numpy.ndarray, shape (n_axes,)
        Scale-factor error ``s`` per axis (fraction).
    axis_matrix : numpy.ndarray, shape (n_axes, n_axes)
        Axis matrix ``A`` (row ``i``: sensitive direction of axis ``i``).
    """

    def __init__(self, config: TermSpec, n_axes: int, rng_scale_factor, rng_misalignment, rng_cross_axis):
        self.config = config
        self.spec = spec = as_term_spec(config)
        self.n_axes = n = integer("n_axes", n_axes, 1)
        if n not in (1, 3):
            raise ParameterError("n_axes", n_axes, "must be 1 or 3")
        if n == 1 and (spec.misalignment_sigma_rad or spec.cross_axis_sigma or spec.axis_matrix is not None):
            raise ParameterError("n_axes", n_axes, "axis_matrix/misalignment/cross-axis terms need n_axes=3")
        self.is_identity = axis_errors_are_identity(spec)
        s = np.zeros(n)
        if spec.scale_factor_sigma_ppm > 0:
            s = s + 1e-6 * spec.scale_factor_sigma_ppm * rng_scale_factor.standard_normal(n)
        if spec.scale_factor_error_ppm is not None:
            sf = np.array(spec.scale_factor_error_ppm)
            if sf.size not in (1, n):
                raise ParameterError(
                    "scale_factor_error_ppm", spec.scale_factor_error_ppm, f"must have 1 or {n} entries"
                )
            s = s + 1e-6 * sf
        self.scale_factor_error = s
        A = np.eye(n)
        if spec.axis_matrix is not None:
            A = np.array(spec.axis_matrix, dtype=float)
        elif n == 3:
            off = ~np.eye(3, dtype=bool)
            if spec.misalignment_sigma_rad > 0:
                A[off] += spec.misalignment_sigma_rad * rng_misalignment.standard_normal(6)
            if spec.cross_axis_sigma > 0:
                A[off] += spec.cross_axis_sigma * rng_cross_axis.standard_normal(6)
        self.axis_matrix = A

    def apply(self, w: np.ndarray) -> np.ndarray:
        """Sensed values for true values ``w`` of shape ``(n, n_axes)`` (the sensor's unit: rad/s, m/s^2)."""
        cfg = self.spec
        if self.is_identity:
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
            fs = cfg.measurement_range
            u = aw / fs
            y = y + fs * (cfg.nonlinearity_quadratic_fs * u * u + cfg.nonlinearity_cubic_fs * u * u * u)
        return y


# --------------------------------------------------------------------------- #
# turn-on bias and rate ramp
# --------------------------------------------------------------------------- #
class TurnOnBias:
    """Constant per-run bias ``N(0, sigma^2)`` per axis, drawn at construction.

    Parameters
    ----------
    config : TermSpec or a sensor configuration
        Reads ``turn_on_sigma`` (the gyro's ``turn_on_bias_sigma_rad_s``, rad/s; the
        accelerometer's ``turn_on_bias_sigma_m_s2``, m/s^2).
    n_axes : int
        Number of axes, >= 1.
    rng : numpy.random.Generator
        Private stream of this term.

    Attributes
    ----------
    bias_rad_s : numpy.ndarray, shape (n_axes,)
        This run's bias (rad/s).
    """

    def __init__(self, config: TermSpec, n_axes: int, rng: np.random.Generator):
        self.config = config
        self.n_axes = integer("n_axes", n_axes, 1)
        s = as_term_spec(config).turn_on_sigma
        self.bias_rad_s = s * rng.standard_normal(self.n_axes) if s > 0 else np.zeros(self.n_axes)

    def generate(self, n: int) -> np.ndarray:
        """``n`` copies of the bias, shape ``(n, n_axes)`` (rad/s)."""
        return np.repeat(self.bias_rad_s[None, :], integer("n", n, 0), axis=0)


class RateRamp:
    """Deterministic ramp; sample ``k`` is the period average ``R (k + 1/2) / fs``.

    Parameters
    ----------
    config : TermSpec or a sensor configuration
        Reads ``ramp`` (``R``: the gyro's ``rate_ramp_rad_s2``, rad/s^2).
    fs_hz : float
        Output rate (Hz).
    n_axes : int
        Number of axes, >= 1.
    """

    def __init__(self, config: TermSpec, fs_hz: float, n_axes: int):
        self.config = config
        self.spec = as_term_spec(config)
        self.fs_hz = positive("fs_hz", fs_hz)
        self.n_axes = integer("n_axes", n_axes, 1)
        self._k = 0

    def generate(self, n: int) -> np.ndarray:
        """Next ``n`` samples, shape ``(n, n_axes)`` (rad/s)."""
        n = integer("n", n, 0)
        k = np.arange(self._k, self._k + n, dtype=float)
        self._k += n
        r = self.spec.ramp * (k + 0.5) / self.fs_hz
        return np.repeat(r[:, None], self.n_axes, axis=1)


# --------------------------------------------------------------------------- #
# saturation and quantisation
# --------------------------------------------------------------------------- #
def saturate(x, range_rad_s: float | None):
    """Clip to ``[-range_rad_s, +range_rad_s]``.

    Parameters
    ----------
    x : array_like
        Rates (rad/s).
    range_rad_s : float or None
        Measurement range (rad/s); ``None``: no limit.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray of bool)
        Clipped values (rad/s) and the mask of samples beyond the range.
    """
    x = np.asarray(x, dtype=float)
    if range_rad_s is None:
        return x.copy(), np.zeros(x.shape, dtype=bool)
    flags = np.abs(x) > range_rad_s
    out = np.maximum(x, -range_rad_s)  # np.clip's dispatch costs more than the two ufuncs
    return np.minimum(out, range_rad_s, out=out), flags


def quantize_rate(x, quantum_rad_s: float) -> np.ndarray:
    """Round each sample to the nearest multiple of ``quantum_rad_s``.

    Parameters
    ----------
    x : array_like
        Rates (rad/s).
    quantum_rad_s : float
        Quantum ``q`` (rad/s); 0 returns a copy of ``x``.

    Returns
    -------
    numpy.ndarray
        Quantised rates (rad/s).
    """
    x = np.asarray(x, dtype=float)
    if quantum_rad_s == 0:
        return x.copy()
    return quantum_rad_s * np.rint(x / quantum_rad_s)


def quantization_variance(config: TermSpec) -> float:
    """Variance added per sample by the quantizer, uniform-error model ((rad/s)^2).

    ``q^2 / 12`` in ``"sample"`` mode (the gyro's ``"rate"``), ``q^2 / 6`` in ``"integral"`` mode
    (the gyro's ``"angle"``), in the sensor's unit squared.

    Parameters
    ----------
    config : TermSpec or a sensor configuration
        Reads ``quantum`` (the sensor's unit) and ``quantization_mode``.
    """
    spec = as_term_spec(config)
    q2 = spec.quantum**2
    return q2 / 12.0 if spec.quantization_mode == "sample" else q2 / 6.0


#: the gyro's name of :func:`quantization_variance` ((rad/s)^2 for a gyro configuration)
quantization_variance_rad2_s2 = quantization_variance


class Quantizer:
    """Stateful quantizer (the state matters only in ``"integral"`` mode, the gyro's ``"angle"``).

    Parameters
    ----------
    config : TermSpec or a sensor configuration
        Reads ``quantum`` (the sensor's unit) and ``quantization_mode``.
    n_axes : int
        Number of axes, >= 1.
    """

    def __init__(self, config: TermSpec, n_axes: int):
        self.config = config
        self.spec = as_term_spec(config)
        self.n_axes = integer("n_axes", n_axes, 1)
        self._acc = np.zeros(self.n_axes)  # accumulated angle in quanta of q*dt
        self._count = np.zeros(self.n_axes)  # quanta published so far

    def apply(self, x) -> np.ndarray:
        """Quantize the next block ``x`` of shape ``(n, n_axes)`` (rad/s)."""
        q = self.spec.quantum
        x = np.asarray(x, dtype=float)
        if q == 0:
            return x.copy()
        if self.spec.quantization_mode == "sample":
            return quantize_rate(x, q)
        if x.shape[0] == 0:
            return x.copy()
        acc = np.cumsum(np.concatenate([self._acc[None, :], x / q]), axis=0)
        counts = np.rint(acc)
        counts[0] = self._count
        self._acc = acc[-1].copy()
        self._count = counts[-1].copy()
        return q * np.diff(counts, axis=0)
