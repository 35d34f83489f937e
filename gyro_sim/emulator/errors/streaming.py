"""The streaming error model of one inertial sensor: true values in, published values out, in its own unit.

:class:`SensorErrorModel` composes the terms of
:mod:`~gyro_sim.emulator.errors.stochastic` and
:mod:`~gyro_sim.emulator.errors.deterministic` for a sensor-neutral
:class:`~gyro_sim.emulator.errors.spec.TermSpec`, each term drawing from its own
named stream (:mod:`~gyro_sim.emulator.errors.seeding`, :data:`TERM_STREAMS`).
The gyro (:class:`~gyro_sim.emulator.errors.model.ImuErrorModel`, IEEE 952, rad/s)
and the accelerometer (:class:`~gyro_sim.emulator.errors.accel.AccelErrorModel`,
IEEE 1293, m/s^2) are thin subclasses that name the unit; the equations are in
:mod:`~gyro_sim.emulator.errors.model` (signal chain, Allan variances) and hold for
both with ``u`` the sensor's unit::

    y = sat( (1 + s) (A x) + FS [c2 v^2 + c3 v^3]          axis errors (v = A x / FS)
             + b + R t                                      turn-on bias, ramp
             + n_white + n_flicker + n_rw )                 stochastic terms
    published = quantize(y)

Stationary sample variance (the honest covariance of a published sample,
:meth:`SensorErrorModel.sample_variance`): ``N^2 fs + B^2 sum w_i + q^2/12``
(``q^2/6`` in ``"integral"`` mode); the random walk (variance ``K^2 t``, not
stationary), the turn-on bias and the ramp (not random within a run) are left
out.
"""
from __future__ import annotations

import math
from typing import Mapping, NamedTuple

import numpy as np

from gyro_sim.emulator.errors.deterministic import (
    AxisErrors,
    Quantizer,
    RateRamp,
    TurnOnBias,
    axis_errors_are_identity,
    quantization_variance,
    saturate,
)
from gyro_sim.emulator.errors.flicker_bank import gauss_markov_allan_variance
from gyro_sim.emulator.errors.seeding import spawn_generators
from gyro_sim.emulator.errors.spec import TermSpec
from gyro_sim.emulator.errors.stochastic import (
    BiasInstability,
    RateRandomWalk,
    WhiteRateNoise,
    bias_instability_bank,
    bias_instability_variance,
    white_sample_sigma,
)
from gyro_sim.validation import ParameterError, integer, positive

__all__ = ["TERM_STREAMS", "COMPONENTS", "ErrorModelOutput", "SensorErrorModel"]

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

#: keys of :attr:`ErrorModelOutput.components`, in the order they are summed
COMPONENTS = ("sensed", "turn_on_bias", "rate_ramp", "white", "bias_instability", "rate_random_walk")

#: Samples processed per internal chunk (bounds memory; output is unaffected).
_CHUNK = 1 << 15


class ErrorModelOutput(NamedTuple):
    """Result of :meth:`SensorErrorModel.apply_detailed`.

    Attributes
    ----------
    measured_rad_s : numpy.ndarray
        Published values ``(n, n_axes)`` in the sensor's unit (rad/s for the gyro,
        m/s^2 for the accelerometer; the name is the gyro's).
    saturated : numpy.ndarray of bool
        Samples clipped by the measurement range.
    components : dict of str to numpy.ndarray
        Additive parts ``(n, n_axes)`` (:data:`COMPONENTS`): ``"sensed"`` (true
        value through scale factor/axes), ``"turn_on_bias"``, ``"rate_ramp"``
        (the ramp), ``"white"``, ``"bias_instability"``, ``"rate_random_walk"``
        (the random walk); their sum, saturated and quantized, is ``measured_rad_s``.
    """

    measured_rad_s: np.ndarray
    saturated: np.ndarray
    components: dict


class SensorErrorModel:
    """Streaming error model of one sensor (module docstring), in the unit of its :class:`TermSpec`.

    Parameters
    ----------
    spec : TermSpec
        The terms (validated by the sensor's configuration).
    n_axes : int
        1 or 3.
    seed : int, SeedSequence or None
        Root of the streams (:func:`spawn_generators` over :data:`TERM_STREAMS`).
        Ignored for streams given in ``generators``.
    fs_hz : float or None
        Output rate (Hz); bound at the first :meth:`apply` when ``None``.
    generators : mapping of str to numpy.random.Generator, optional
        Explicit streams overriding the spawned ones.
    input_name : str
        Name of the input in messages (``"true_rate_rad_s"``).

    Notes
    -----
    Per-run draws (turn-on bias, scale factor, axis matrix) happen at
    construction; the noise terms are created when ``fs_hz`` is known.
    Generating a run in blocks of any size is bit-identical to one block.
    """

    def __init__(self, spec: TermSpec, n_axes: int = 3, seed=0, *, fs_hz: float | None = None,
                 generators: Mapping[str, np.random.Generator] | None = None, input_name: str = "true_value"):
        if integer("n_axes", n_axes) not in (1, 3):
            raise ParameterError("n_axes", n_axes, "must be 1 or 3")
        self.spec = spec
        self.n_axes = int(n_axes)
        self._input_name = input_name
        gens = spawn_generators(seed, TERM_STREAMS)
        if generators is not None:
            unknown = set(generators) - set(TERM_STREAMS)
            if unknown:
                raise ValueError(f"generators: unknown stream names {sorted(unknown)}; known: {TERM_STREAMS}")
            gens.update(generators)
        self._gens = gens
        self._turn_on = TurnOnBias(spec, self.n_axes, gens["turn_on_bias"])
        self._axes = AxisErrors(spec, self.n_axes, gens["scale_factor"], gens["misalignment"], gens["cross_axis"])
        self._quantizer = Quantizer(spec, self.n_axes)
        self._fs: float | None = None
        self._white = self._bias = self._rrw = self._ramp = None
        self._passive = self.passive
        if fs_hz is not None:
            self._bind(fs_hz)

    # ----------------------------------------------------------------- state
    def _bind(self, fs_hz) -> None:
        fs = positive("fs_hz", fs_hz)
        if self._fs is None:
            spec, g, n = self.spec, self._gens, self.n_axes
            self._white = WhiteRateNoise(spec, fs, n, g["white"])
            self._bias = BiasInstability(spec, fs, n, g["bias_instability"])
            self._rrw = RateRandomWalk(spec, fs, n, g["rate_random_walk"])
            self._ramp = RateRamp(spec, fs, n)
            self._fs = fs
        elif fs != self._fs:
            raise ParameterError("fs_hz", fs_hz, f"the model is bound to fs_hz={self._fs!r}")

    @property
    def fs_hz(self) -> float | None:
        """Bound output rate (Hz), ``None`` before the first :meth:`apply`."""
        return self._fs

    @property
    def turn_on_bias(self) -> np.ndarray:
        """This run's turn-on bias per axis (the sensor's unit)."""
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
        """Flat (2 %) band (s) of the bias-instability Allan floor (needs ``fs_hz``)."""
        if self._bias is None:
            raise RuntimeError("fs_hz not bound yet")
        return self._bias.flat_band_s

    @property
    def passive(self) -> bool:
        """True when only saturation and quantisation act (no noise, bias or axis terms)."""
        c = self.spec
        return (c.white_density == 0 and c.bias_instability == 0 and c.random_walk == 0 and c.ramp == 0
                and c.turn_on_sigma == 0 and axis_errors_are_identity(c))

    @property
    def clip_only(self) -> bool:
        """Only the range saturation acts (no noise, bias, axis terms or quantum): :meth:`clip` suffices."""
        return self._passive and self.spec.quantum == 0

    # ------------------------------------------------------------ generation
    def _validate(self, true_values):
        x = np.asarray(true_values, dtype=float)
        one_d = x.ndim == 1 and self.n_axes == 1
        if one_d:
            x = x[:, None]
        if x.ndim != 2 or x.shape[1] != self.n_axes:
            raise ValueError(f"{self._input_name}: expected shape (n, {self.n_axes}), got {np.shape(true_values)}")
        bad = ~np.isfinite(x)
        if bad.any():
            k, ax = (int(v) for v in np.argwhere(bad)[0])
            raise ValueError(f"{self._input_name}[axis {ax}] is not finite (sample {k}: {x[k, ax]!r})")
        return x, one_d

    def _run(self, x: np.ndarray, detailed: bool):
        n = x.shape[0]
        if not detailed and self._passive:  # fast path (the per-period node call): nothing to generate
            y, sat = saturate(x, self.spec.measurement_range)
            return self._quantizer.apply(y), sat, None
        out = np.empty_like(x)
        sat = np.zeros(x.shape, dtype=bool)
        comps = {k: np.empty_like(x) for k in COMPONENTS} if detailed else None
        range_u = self.spec.measurement_range
        for s in range(0, n, _CHUNK):
            e = min(n, s + _CHUNK)
            terms = (
                self._axes.apply(x[s:e]),
                self._turn_on.generate(e - s),
                self._ramp.generate(e - s),
                self._white.generate(e - s),
                self._bias.generate(e - s),
                self._rrw.generate(e - s),
            )
            y = terms[0] + terms[1]
            for t in terms[2:]:
                y = y + t
            y, flags = saturate(y, range_u)
            out[s:e] = self._quantizer.apply(y)
            sat[s:e] = flags
            if detailed:
                for k, t in zip(COMPONENTS, terms, strict=True):
                    comps[k][s:e] = t
        return out, sat, comps

    def apply(self, true_values, fs_hz: float) -> np.ndarray:
        """Published values for the next block of true values.

        Parameters
        ----------
        true_values : array_like, shape (n, n_axes) (or (n,) when n_axes == 1)
            True values (the sensor's unit), one per output period.
        fs_hz : float
            Output rate (Hz); must equal the bound rate after the first call.

        Returns
        -------
        numpy.ndarray
            Measured values (the sensor's unit), same shape as the input.

        Raises
        ------
        ValueError
            Non-finite input (names the axis) or a changed ``fs_hz``; the
            state is left untouched.
        """
        x, one_d = self._validate(true_values)
        self._bind(fs_hz)
        out, _, _ = self._run(x, False)
        return out[:, 0] if one_d else out

    def clip(self, x: np.ndarray):
        """The whole model when :attr:`clip_only`: ``(clipped, saturated)`` (the node's per-period call).

        ``x`` is the model's input, an already validated ``(n, n_axes)`` float
        array; the result is that of :meth:`apply_with_flags`.
        """
        return saturate(x, self.spec.measurement_range)

    def apply_with_flags(self, true_values, fs_hz: float):
        """Like :meth:`apply`, also returning the saturation flags: ``(measured, saturated)``."""
        if (self.clip_only and fs_hz == self._fs and type(true_values) is np.ndarray and true_values.ndim == 2
                and true_values.shape[1] == self.n_axes and true_values.dtype == np.float64
                and np.isfinite(true_values).all()):  # bound and valid, nothing to generate: :meth:`clip`'s result
            return self.clip(true_values)
        x, one_d = self._validate(true_values)
        self._bind(fs_hz)
        out, sat, _ = self._run(x, False)
        return (out[:, 0], sat[:, 0]) if one_d else (out, sat)

    def apply_detailed(self, true_values, fs_hz: float) -> ErrorModelOutput:
        """Like :meth:`apply`, also returning saturation flags and the components."""
        x, one_d = self._validate(true_values)
        self._bind(fs_hz)
        out, sat, comps = self._run(x, True)
        if one_d:
            return ErrorModelOutput(out[:, 0], sat[:, 0], {k: v[:, 0] for k, v in comps.items()})
        return ErrorModelOutput(out, sat, comps)

    # ------------------------------------------------------------- statistics
    def variance_terms(self, fs_hz: float) -> tuple[float, float, float]:
        """``(white, bias instability, quantisation)`` variances of one published sample at ``fs_hz`` (Hz),
        in the sensor's unit squared: ``N^2 fs``, ``B^2 sum w_i``, ``q^2/12`` (``q^2/6`` integral mode)."""
        fs = positive("fs_hz", fs_hz)
        spec = self.spec
        return white_sample_sigma(spec, fs) ** 2, bias_instability_variance(spec, fs), quantization_variance(spec)

    def sample_variance(self, fs_hz: float) -> np.ndarray:
        """Variance of the published samples from the stationary terms, per axis (unit squared).

        White noise (``N^2 fs``) + bias-instability process variance + quantization
        (uniform model). Excludes the random walk (non-stationary), the turn-on bias
        and ramp (not random within a run) and saturation: the honest covariance
        diagonal of a ``sensor_msgs/Imu`` field.
        """
        white, bias, quant = self.variance_terms(fs_hz)
        return np.full(self.n_axes, white + bias + quant)

    def theoretical_adev(self, taus_s, fs_hz: float) -> np.ndarray:
        """Allan deviation (the sensor's unit) of the error terms at the averaging times ``taus_s`` (s).

        Sum of the Allan variances of white noise, the sampled flicker bank at
        ``fs_hz`` (Hz), random walk, ramp and, in ``"integral"`` mode, the
        integral's quantization (``3 Q^2 / tau^2``, ``Q = q dt / sqrt(12)``);
        ``"sample"``-mode quantization is counted as white (``q^2 / (12 fs tau)``).
        """
        fs = positive("fs_hz", fs_hz)
        spec = self.spec
        tau = np.asarray(taus_s, dtype=float)
        av = spec.white_density**2 / tau
        av = av + spec.random_walk**2 * tau / 3.0 + 0.5 * (spec.ramp * tau) ** 2
        if spec.bias_instability > 0:
            bank = bias_instability_bank(spec, fs)
            B2 = spec.bias_instability**2
            for T, w in zip(bank.corr_times_s, bank.unit_variances, strict=True):
                av = av + gauss_markov_allan_variance(tau, T, B2 * w, fs)
        q = spec.quantum
        if q > 0:
            if spec.quantization_mode == "sample":
                av = av + q * q / 12.0 / (fs * tau)
            else:
                Q = q / fs / math.sqrt(12.0)
                av = av + 3.0 * Q * Q / tau**2
        return np.sqrt(av)
