"""The IEEE Std 952 gyro error model: its configuration and the streaming model composing the terms.

:class:`ErrorModelConfig` declares every error parameter (name, default, unit,
meaning and valid range); :class:`ImuErrorModel` composes the terms of
:mod:`~gyro_sim.emulator.errors.stochastic` and
:mod:`~gyro_sim.emulator.errors.deterministic`, each drawing from its own
stream (:mod:`~gyro_sim.emulator.errors.seeding`, :data:`TERM_STREAMS`).

Conventions
-----------
Every term produces the error of the *published* samples at the output rate
``fs_hz``, one sample per output period ``dt = 1 / fs_hz``. A sample ``y_k``
is the average of the continuous rate over its output period
(integrate-and-dump, what a demodulator followed by an averaging decimator
publishes); it represents the period ``[k dt, (k+1) dt)``. Generating a run
in blocks of any size gives bit-identical output to one block.

Signal chain (per sample)::

    y = sat( (1 + s) (A w) + FS [c2 u^2 + c3 u^3]          axis errors (u = A w / FS)
             + b + R t                                      turn-on bias, rate ramp
             + n_white + n_flicker + n_rrw )                stochastic terms
    published = quantize(y)

Allan variances of the terms (IEEE 952 Annex C)
-----------------------------------------------
==========================  ===================  ==============================  =====
term                        parameter [unit]     Allan variance [(rad/s)^2]      slope
==========================  ===================  ==============================  =====
white rate noise (ARW)      N [rad/s/sqrt(Hz)]   N^2 / tau                       -1/2
bias instability (flicker)  B [rad/s]            (2 ln 2 / pi) B^2 (flat band)   0
rate random walk            K [rad/s/sqrt(s)]    K^2 tau / 3                     +1/2
rate ramp                   R [rad/s^2]          R^2 tau^2 / 2                   +1
angle quantisation          q [rad/s]            3 Q^2 / tau^2, Q = q dt/sqrt12  -1
==========================  ===================  ==============================  =====

Rate-mode quantisation adds white noise ``q^2 / (12 fs tau)``. The
derivations are in the term modules: the per-sample sigma ``N sqrt(fs)`` and
the period-averaged random walk in :mod:`~gyro_sim.emulator.errors.stochastic`,
the flicker bank in :mod:`~gyro_sim.emulator.errors.flicker_bank`, the axis
polynomial and the quantisers in :mod:`~gyro_sim.emulator.errors.deterministic`.

References
----------
.. [1] IEEE Std 952-1997 (R2008), Specification format guide and test
   procedure for single-axis interferometric fiber optic gyros, Annex C.
.. [2] W. J. Riley, Handbook of Frequency Stability Analysis, NIST SP 1065
   (2008).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from numbers import Real
from typing import Mapping, NamedTuple

import numpy as np

from gyro_sim.emulator.errors.deterministic import (
    AxisErrors,
    Quantizer,
    RateRamp,
    TurnOnBias,
    axis_errors_are_identity,
    quantization_variance_rad2_s2,
    saturate,
)
from gyro_sim.emulator.errors.flicker_bank import gauss_markov_allan_variance
from gyro_sim.emulator.errors.seeding import spawn_generators
from gyro_sim.emulator.errors.stochastic import (
    BiasInstability,
    RateRandomWalk,
    WhiteRateNoise,
    bias_instability_bank,
    bias_instability_variance_rad2_s2,
    white_sample_sigma_rad_s,
)
from gyro_sim.validation import ParameterError, choice, integer, nonnegative, positive, real

__all__ = ["TERM_STREAMS", "ErrorModelConfig", "ErrorModelOutput", "ImuErrorModel"]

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

#: Samples processed per internal chunk (bounds memory; output is unaffected).
_CHUNK = 1 << 15


# --------------------------------------------------------------------------- #
# configuration
# --------------------------------------------------------------------------- #
def _axis_tuple(field: str, value):
    """``None``, or a number or 1/3 numbers as a tuple of finite floats."""
    if value is None:
        return None
    if isinstance(value, Real) and not isinstance(value, bool):
        return (real(field, value),)
    try:
        vals = tuple(value)
    except TypeError:
        raise ParameterError(field, value, "must be a number or a sequence of numbers") from None
    if len(vals) not in (1, 3):
        raise ParameterError(field, value, "must have 1 or 3 entries")
    return tuple(real(field, v) for v in vals)


def _matrix(field: str, value):
    """``None``, or a finite 3x3 matrix as a tuple of row tuples of floats."""
    if value is None:
        return None
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(field, value, "must be a 3x3 matrix of numbers") from None
    if arr.shape != (3, 3):
        raise ParameterError(field, value, "must be a 3x3 matrix")
    if not np.all(np.isfinite(arr)):
        raise ParameterError(field, value, "must be finite")
    return tuple(tuple(float(v) for v in row) for row in arr)


@dataclass(frozen=True)
class ErrorModelConfig:
    """All gyro error terms: the one declaration of every error parameter.

    The defaults (the field values below) switch every term off. Violations
    raise :class:`~gyro_sim.validation.ParameterError` (a ``ValueError``)
    whose message is ``field=value: reason``.

    Parameters
    ----------
    angle_random_walk_rad_s_rthz : float
        White rate noise ``N`` (rad/s/sqrt(Hz) = rad/sqrt(s)), finite, >= 0.
        Allan deviation ``N / sqrt(tau)``; per-sample sigma ``N sqrt(fs)``.
    bias_instability_rad_s : float
        Bias instability ``B`` (rad/s), finite, >= 0. Allan floor
        ``0.6643 B`` over the flat band of the flicker bank.
    bias_instability_tau_min_s, bias_instability_tau_max_s : float
        Range of the correlation times of the flicker bank (s),
        ``0 < tau_min < tau_max``. The Allan floor is flat (2 %) from about
        ``2 tau_min`` to ``1.5 tau_max``; outside it the deviation falls
        (slope +1/2 below, -1/2 far above).
    bias_instability_poles_per_decade : int
        Poles per decade of correlation time, in [1, 10]. Two keep the Allan
        floor within 1 % over most of the band and the PSD within 2 % of
        ``B^2 / (pi f)`` inside it; each pole costs one normal draw per
        sample and axis.
    rate_random_walk_rad_s_rts : float
        Rate random walk ``K`` (rad/s/sqrt(s)), finite, >= 0;
        ``sigma_A = K sqrt(tau / 3)``, starting from 0 at the start of the run.
    rate_ramp_rad_s2 : float
        Rate ramp ``R`` (rad/s^2), finite, >= 0: deterministic ``+R t`` on
        every axis (``sigma_A = R tau / sqrt(2)``).
    turn_on_bias_sigma_rad_s : float
        Standard deviation (rad/s) of the constant bias drawn once per run and
        axis, finite, >= 0.
    quantum_rad_s : float
        Output quantum ``q`` (rad/s), finite, >= 0 (0 = off).
    quantization_mode : {"rate", "angle"}
        ``"rate"``: each sample is rounded to a multiple of ``q`` (error
        variance ``q^2 / 12``). ``"angle"``: whole angle quanta ``q dt`` are
        published per period, the remainder carried (incremental-angle
        output, angle quantisation ``Q = q dt / sqrt(12)``, error variance
        ``q^2 / 6``).
    measurement_range_rad_s : float or None
        Saturation limit (rad/s), finite, > 0; also the full scale ``FS`` of
        the nonlinearity. ``None``: no limit.
    scale_factor_sigma_ppm : float
        Sigma (ppm) of the scale-factor error ``s_i`` drawn once per run and
        axis, finite, >= 0.
    scale_factor_error_ppm : float, sequence of 1 or 3 floats, or None
        Explicit signed ``s_i`` (ppm), added to the drawn part; each > -1e6.
        Stored as a tuple.
    nonlinearity_quadratic_fs, nonlinearity_cubic_fs : float
        Explicit signed ``c2``, ``c3``: deviation at full scale as a fraction
        of full scale, ``|c| < 1``; need ``measurement_range_rad_s``.
    misalignment_sigma_rad : float
        Sigma (rad) of each off-diagonal element of the axis matrix (two small
        angles per axis), drawn once per run, finite, >= 0. Triaxial only.
    cross_axis_sigma : float
        Sigma (fraction) of an independent cross-axis sensitivity added to
        each off-diagonal element, drawn once per run, finite, >= 0.
        Triaxial only.
    axis_matrix : 3x3 sequence of float or None
        Explicit axis matrix ``A`` (row ``i``: sensitive direction of axis
        ``i``), replacing the drawn ``I + E``; excludes the two sigmas.
        Stored as a tuple of row tuples. Triaxial only.
    """

    angle_random_walk_rad_s_rthz: float = 0.0
    bias_instability_rad_s: float = 0.0
    bias_instability_tau_min_s: float = 0.1
    bias_instability_tau_max_s: float = 1000.0
    bias_instability_poles_per_decade: int = 2
    rate_random_walk_rad_s_rts: float = 0.0
    rate_ramp_rad_s2: float = 0.0
    turn_on_bias_sigma_rad_s: float = 0.0
    quantum_rad_s: float = 0.0
    quantization_mode: str = "rate"
    measurement_range_rad_s: float | None = None
    scale_factor_sigma_ppm: float = 0.0
    scale_factor_error_ppm: float | tuple | None = None
    nonlinearity_quadratic_fs: float = 0.0
    nonlinearity_cubic_fs: float = 0.0
    misalignment_sigma_rad: float = 0.0
    cross_axis_sigma: float = 0.0
    axis_matrix: tuple | None = None

    def __post_init__(self):
        if self.measurement_range_rad_s is not None:
            positive("measurement_range_rad_s", self.measurement_range_rad_s)
        if (self.nonlinearity_quadratic_fs or self.nonlinearity_cubic_fs) and self.measurement_range_rad_s is None:
            field = "nonlinearity_quadratic_fs" if self.nonlinearity_quadratic_fs else "nonlinearity_cubic_fs"
            raise ParameterError(field, getattr(self, field), "needs measurement_range_rad_s (the full scale)")
        # stochastic terms
        nonnegative("angle_random_walk_rad_s_rthz", self.angle_random_walk_rad_s_rthz)
        nonnegative("bias_instability_rad_s", self.bias_instability_rad_s)
        lo = positive("bias_instability_tau_min_s", self.bias_instability_tau_min_s)
        hi = positive("bias_instability_tau_max_s", self.bias_instability_tau_max_s)
        if not hi > lo:
            raise ParameterError("bias_instability_tau_max_s", self.bias_instability_tau_max_s,
                                 f"must be > bias_instability_tau_min_s={self.bias_instability_tau_min_s!r}")
        if integer("bias_instability_poles_per_decade", self.bias_instability_poles_per_decade, 1) > 10:
            raise ParameterError("bias_instability_poles_per_decade", self.bias_instability_poles_per_decade,
                                 "must be an integer in [1, 10]")
        nonnegative("rate_random_walk_rad_s_rts", self.rate_random_walk_rad_s_rts)
        # run-constant and deterministic terms
        nonnegative("rate_ramp_rad_s2", self.rate_ramp_rad_s2)
        nonnegative("turn_on_bias_sigma_rad_s", self.turn_on_bias_sigma_rad_s)
        nonnegative("quantum_rad_s", self.quantum_rad_s)
        choice("quantization_mode", self.quantization_mode, ("rate", "angle"))
        nonnegative("scale_factor_sigma_ppm", self.scale_factor_sigma_ppm)
        sf = _axis_tuple("scale_factor_error_ppm", self.scale_factor_error_ppm)
        if sf is not None and min(sf) <= -1e6:
            raise ParameterError("scale_factor_error_ppm", self.scale_factor_error_ppm, "must be > -1e6 ppm")
        for name in ("nonlinearity_quadratic_fs", "nonlinearity_cubic_fs"):
            v = real(name, getattr(self, name))
            if abs(v) >= 1:
                raise ParameterError(name, v, "must satisfy |value| < 1 (fraction of full scale)")
        nonnegative("misalignment_sigma_rad", self.misalignment_sigma_rad)
        nonnegative("cross_axis_sigma", self.cross_axis_sigma)
        mat = _matrix("axis_matrix", self.axis_matrix)
        if mat is not None and (self.misalignment_sigma_rad or self.cross_axis_sigma):
            raise ParameterError("axis_matrix", mat,
                                 "give either axis_matrix or misalignment_sigma_rad/cross_axis_sigma")
        object.__setattr__(self, "scale_factor_error_ppm", sf)
        object.__setattr__(self, "axis_matrix", mat)

    def replace(self, **changes) -> ErrorModelConfig:
        """Copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


# --------------------------------------------------------------------------- #
# the streaming model
# --------------------------------------------------------------------------- #
class ErrorModelOutput(NamedTuple):
    """Result of :meth:`ImuErrorModel.apply_detailed`.

    Attributes
    ----------
    measured_rad_s : numpy.ndarray
        Published rates ``(n, n_axes)`` (rad/s).
    saturated : numpy.ndarray of bool
        Samples clipped by the measurement range.
    components : dict of str to numpy.ndarray
        Additive parts ``(n, n_axes)`` (rad/s): ``"sensed"`` (true rate through
        scale factor/axes), ``"turn_on_bias"``, ``"rate_ramp"``, ``"white"``,
        ``"bias_instability"``, ``"rate_random_walk"``; their sum, saturated
        and quantized, is ``measured_rad_s``.
    """

    measured_rad_s: np.ndarray
    saturated: np.ndarray
    components: dict


class ImuErrorModel:
    """Streaming gyro error model: true rates in, published rates out.

    Processing of each sample (all terms independent, each from its own stream):
    ``sensed = AxisErrors(true)``; ``+ turn-on bias + ramp + white + bias
    instability + rate random walk``; saturate to the measurement range;
    quantize.

    Parameters
    ----------
    config : ErrorModelConfig or None
        ``None``: everything off (the model is the identity).
    n_axes : int
        1 or 3.
    seed : int, SeedSequence or None
        Root of the streams (:func:`spawn_generators` over
        :data:`TERM_STREAMS`). Ignored for streams given in ``generators``.
    fs_hz : float or None
        Output rate (Hz); bound at the first :meth:`apply` when ``None``.
    generators : mapping of str to numpy.random.Generator, optional
        Explicit streams overriding the spawned ones.

    Notes
    -----
    Per-run draws (turn-on bias, scale factor, axis matrix) happen at
    construction; the noise terms are created when ``fs_hz`` is known.
    Generating a run in blocks of any size is bit-identical to one block.
    """

    def __init__(
        self,
        config: ErrorModelConfig | None = None,
        n_axes: int = 3,
        seed=0,
        *,
        fs_hz: float | None = None,
        generators: Mapping[str, np.random.Generator] | None = None,
    ):
        self.config = config if config is not None else ErrorModelConfig()
        if not isinstance(self.config, ErrorModelConfig):
            raise TypeError("config must be an ErrorModelConfig")
        if integer("n_axes", n_axes) not in (1, 3):
            raise ParameterError("n_axes", n_axes, "must be 1 or 3")
        self.n_axes = int(n_axes)
        gens = spawn_generators(seed, TERM_STREAMS)
        if generators is not None:
            unknown = set(generators) - set(TERM_STREAMS)
            if unknown:
                raise ValueError(f"generators: unknown stream names {sorted(unknown)}; known: {TERM_STREAMS}")
            gens.update(generators)
        self._gens = gens
        cfg = self.config
        self._turn_on = TurnOnBias(cfg, self.n_axes, gens["turn_on_bias"])
        self._axes = AxisErrors(cfg, self.n_axes, gens["scale_factor"], gens["misalignment"], gens["cross_axis"])
        self._quantizer = Quantizer(cfg, self.n_axes)
        self._fs: float | None = None
        self._white = self._bias = self._rrw = self._ramp = None
        self._passive = self.passive
        if fs_hz is not None:
            self._bind(fs_hz)

    # ----------------------------------------------------------------- state
    def _bind(self, fs_hz) -> None:
        fs = positive("fs_hz", fs_hz)
        if self._fs is None:
            cfg, g, n = self.config, self._gens, self.n_axes
            self._white = WhiteRateNoise(cfg, fs, n, g["white"])
            self._bias = BiasInstability(cfg, fs, n, g["bias_instability"])
            self._rrw = RateRandomWalk(cfg, fs, n, g["rate_random_walk"])
            self._ramp = RateRamp(cfg, fs, n)
            self._fs = fs
        elif fs != self._fs:
            raise ParameterError("fs_hz", fs_hz, f"the model is bound to fs_hz={self._fs!r}")

    @property
    def fs_hz(self) -> float | None:
        """Bound output rate (Hz), ``None`` before the first :meth:`apply`."""
        return self._fs

    @property
    def turn_on_bias_rad_s(self) -> np.ndarray:
        """This run's turn-on bias per axis (rad/s)."""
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
        c = self.config
        return (
            c.angle_random_walk_rad_s_rthz == 0
            and c.bias_instability_rad_s == 0
            and c.rate_random_walk_rad_s_rts == 0
            and c.rate_ramp_rad_s2 == 0
            and c.turn_on_bias_sigma_rad_s == 0
            and axis_errors_are_identity(c)
        )

    @property
    def clip_only(self) -> bool:
        """Only the range saturation acts (no noise, bias, axis terms or quantum): :meth:`clip` suffices."""
        return self._passive and self.config.quantum_rad_s == 0

    # ------------------------------------------------------------ generation
    def _validate(self, true_rate_rad_s):
        x = np.asarray(true_rate_rad_s, dtype=float)
        one_d = x.ndim == 1 and self.n_axes == 1
        if one_d:
            x = x[:, None]
        if x.ndim != 2 or x.shape[1] != self.n_axes:
            raise ValueError(f"true_rate_rad_s: expected shape (n, {self.n_axes}), got {np.shape(true_rate_rad_s)}")
        bad = ~np.isfinite(x)
        if bad.any():
            k, ax = (int(v) for v in np.argwhere(bad)[0])
            raise ValueError(f"true_rate_rad_s[axis {ax}] is not finite (sample {k}: {x[k, ax]!r})")
        return x, one_d

    def _run(self, x: np.ndarray, detailed: bool):
        n = x.shape[0]
        if not detailed and self._passive:  # fast path (the per-period node call): nothing to generate
            y, sat = saturate(x, self.config.measurement_range_rad_s)
            return self._quantizer.apply(y), sat, None
        out = np.empty_like(x)
        sat = np.zeros(x.shape, dtype=bool)
        parts = ("sensed", "turn_on_bias", "rate_ramp", "white", "bias_instability", "rate_random_walk")
        comps = {k: np.empty_like(x) for k in parts} if detailed else None
        range_rad_s = self.config.measurement_range_rad_s
        for s in range(0, n, _CHUNK):
            e = min(n, s + _CHUNK)
            blk = x[s:e]
            terms = (
                self._axes.apply(blk),
                self._turn_on.generate(e - s),
                self._ramp.generate(e - s),
                self._white.generate(e - s),
                self._bias.generate(e - s),
                self._rrw.generate(e - s),
            )
            y = terms[0] + terms[1]
            for t in terms[2:]:
                y = y + t
            y, flags = saturate(y, range_rad_s)
            out[s:e] = self._quantizer.apply(y)
            sat[s:e] = flags
            if detailed:
                for k, t in zip(parts, terms, strict=False):
                    comps[k][s:e] = t
        return out, sat, comps

    def apply(self, true_rate_rad_s, fs_hz: float) -> np.ndarray:
        """Published rates for the next block of true rates.

        Parameters
        ----------
        true_rate_rad_s : array_like, shape (n, n_axes) (or (n,) when n_axes == 1)
            True body rates (rad/s), one per output period.
        fs_hz : float
            Output rate (Hz); must equal the bound rate after the first call.

        Returns
        -------
        numpy.ndarray
            Measured rates (rad/s), same shape as the input.

        Raises
        ------
        ValueError
            Non-finite input (names the axis) or a changed ``fs_hz``; the
            state is left untouched.
        """
        x, one_d = self._validate(true_rate_rad_s)
        self._bind(fs_hz)
        out, _, _ = self._run(x, False)
        return out[:, 0] if one_d else out

    def clip(self, x: np.ndarray):
        """The whole model when :attr:`clip_only`: ``(clipped, saturated)`` (the node's per-period call).

        ``x`` is the model's input, an already validated ``(n, n_axes)`` float
        array (rad/s); the result is that of :meth:`apply_with_flags`.
        """
        return saturate(x, self.config.measurement_range_rad_s)

    def apply_with_flags(self, true_rate_rad_s, fs_hz: float):
        """Like :meth:`apply`, also returning the saturation flags: ``(measured, saturated)``."""
        x, one_d = self._validate(true_rate_rad_s)
        self._bind(fs_hz)
        out, sat, _ = self._run(x, False)
        return (out[:, 0], sat[:, 0]) if one_d else (out, sat)

    def apply_detailed(self, true_rate_rad_s, fs_hz: float) -> ErrorModelOutput:
        """Like :meth:`apply`, also returning saturation flags and the components."""
        x, one_d = self._validate(true_rate_rad_s)
        self._bind(fs_hz)
        out, sat, comps = self._run(x, True)
        if one_d:
            return ErrorModelOutput(out[:, 0], sat[:, 0], {k: v[:, 0] for k, v in comps.items()})
        return ErrorModelOutput(out, sat, comps)

    # ------------------------------------------------------------- statistics
    def variance_breakdown(self, fs_hz: float) -> dict:
        """Per-term variance figures of the published samples at ``fs_hz`` (Hz).

        Returns
        -------
        dict
            ``"white_rad2_s2"`` (``N^2 fs``), ``"bias_instability_rad2_s2"``
            (stationary process variance ``B^2 sum w_i``),
            ``"quantization_rad2_s2"`` (``q^2/12`` rate mode, ``q^2/6`` angle
            mode, uniform-error model), ``"stationary_total_rad2_s2"`` (their
            sum, what :meth:`sample_variance_rad2_s2` reports), and the parts
            excluded from it: ``"rrw_variance_growth_rad2_s3"`` (``K^2``: the
            random walk's variance grows as ``K^2 t``, non-stationary),
            ``"turn_on_bias_ensemble_rad2_s2"`` (``sigma^2``, constant within a
            run), ``"rate_ramp_rad_s2"`` (deterministic). Saturation, scale
            factor and axis errors act on the signal, not on the noise.
        """
        fs = positive("fs_hz", fs_hz)
        cfg = self.config
        white = white_sample_sigma_rad_s(cfg, fs) ** 2
        bias = bias_instability_variance_rad2_s2(cfg, fs)
        quant = quantization_variance_rad2_s2(cfg)
        return {
            "white_rad2_s2": white,
            "bias_instability_rad2_s2": bias,
            "quantization_rad2_s2": quant,
            "stationary_total_rad2_s2": white + bias + quant,
            "rrw_variance_growth_rad2_s3": cfg.rate_random_walk_rad_s_rts**2,
            "turn_on_bias_ensemble_rad2_s2": cfg.turn_on_bias_sigma_rad_s**2,
            "rate_ramp_rad_s2": cfg.rate_ramp_rad_s2,
        }

    def sample_variance_rad2_s2(self, fs_hz: float) -> np.ndarray:
        """Variance of the published samples from the stationary terms, per axis.

        White noise (``N^2 fs``) + bias-instability process variance +
        quantization (uniform model). Excludes the rate random walk
        (non-stationary, see :meth:`variance_breakdown`), the turn-on bias and
        ramp (not random within a run) and saturation. This is the honest value
        for ``sensor_msgs/Imu.angular_velocity_covariance`` diagonals.

        Parameters
        ----------
        fs_hz : float
            Output rate (Hz).

        Returns
        -------
        numpy.ndarray, shape (n_axes,)
            (rad/s)^2.
        """
        v = self.variance_breakdown(fs_hz)["stationary_total_rad2_s2"]
        return np.full(self.n_axes, v)

    def theoretical_adev(self, taus_s, fs_hz: float) -> np.ndarray:
        """Allan deviation (rad/s) of the error terms at the averaging times ``taus_s`` (s).

        Sum of the Allan variances of white noise, the sampled flicker bank at
        ``fs_hz`` (Hz), rate random walk, ramp and, in ``"angle"`` mode, angle
        quantization (``3 Q^2 / tau^2``); rate-mode quantization is counted as
        white (``q^2 / (12 fs tau)``).
        """
        fs = positive("fs_hz", fs_hz)
        cfg = self.config
        tau = np.asarray(taus_s, dtype=float)
        av = cfg.angle_random_walk_rad_s_rthz**2 / tau
        av = av + cfg.rate_random_walk_rad_s_rts**2 * tau / 3.0 + 0.5 * (cfg.rate_ramp_rad_s2 * tau) ** 2
        if cfg.bias_instability_rad_s > 0:
            bank = bias_instability_bank(cfg, fs)
            B2 = cfg.bias_instability_rad_s**2
            for T, w in zip(bank.corr_times_s, bank.unit_variances, strict=False):
                av = av + gauss_markov_allan_variance(tau, T, B2 * w, fs)
        q = cfg.quantum_rad_s
        if q > 0:
            if cfg.quantization_mode == "rate":
                av = av + q * q / 12.0 / (fs * tau)
            else:
                Q = q / fs / math.sqrt(12.0)
                av = av + 3.0 * Q * Q / tau**2
        return np.sqrt(av)
