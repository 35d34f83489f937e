"""The IEEE Std 952 gyro error model: its configuration and the streaming model composing the terms.

:class:`ErrorModelConfig` declares every error parameter (name, default, unit,
meaning and valid range) and maps it onto the sensor-neutral
:class:`~gyro_sim.emulator.errors.spec.TermSpec` (:attr:`ErrorModelConfig.TERM_FIELDS`);
:class:`ImuErrorModel` is the gyro (rad/s) face of
:class:`~gyro_sim.emulator.errors.streaming.SensorErrorModel`, which composes
the terms of :mod:`~gyro_sim.emulator.errors.stochastic` and
:mod:`~gyro_sim.emulator.errors.deterministic`, each drawing from its own
stream (:mod:`~gyro_sim.emulator.errors.seeding`, :data:`TERM_STREAMS`). The
accelerometer (IEEE Std 1293) uses the same terms and the same code in m/s^2:
:mod:`~gyro_sim.emulator.errors.accel`.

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
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from gyro_sim.emulator.errors.spec import TermSpec, check_terms
from gyro_sim.emulator.errors.streaming import TERM_STREAMS, ErrorModelOutput, SensorErrorModel
from gyro_sim.validation import ParameterError, integer

__all__ = ["TERM_STREAMS", "ErrorModelConfig", "ErrorModelOutput", "ImuErrorModel"]


# --------------------------------------------------------------------------- #
# configuration
# --------------------------------------------------------------------------- #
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

    #: the field of each generic term (:class:`~gyro_sim.emulator.errors.spec.TermSpec`)
    TERM_FIELDS = {
        "white_density": "angle_random_walk_rad_s_rthz",
        "bias_instability": "bias_instability_rad_s",
        "bias_instability_tau_min_s": "bias_instability_tau_min_s",
        "bias_instability_tau_max_s": "bias_instability_tau_max_s",
        "bias_instability_poles_per_decade": "bias_instability_poles_per_decade",
        "random_walk": "rate_random_walk_rad_s_rts",
        "ramp": "rate_ramp_rad_s2",
        "turn_on_sigma": "turn_on_bias_sigma_rad_s",
        "quantum": "quantum_rad_s",
        "quantization_mode": "quantization_mode",
        "measurement_range": "measurement_range_rad_s",
        "scale_factor_sigma_ppm": "scale_factor_sigma_ppm",
        "scale_factor_error_ppm": "scale_factor_error_ppm",
        "nonlinearity_quadratic_fs": "nonlinearity_quadratic_fs",
        "nonlinearity_cubic_fs": "nonlinearity_cubic_fs",
        "misalignment_sigma_rad": "misalignment_sigma_rad",
        "cross_axis_sigma": "cross_axis_sigma",
        "axis_matrix": "axis_matrix",
    }
    #: quantisation modes: the gyro's name -> the generic one
    QUANTIZATION_MODES = {"rate": "sample", "angle": "integral"}

    def __post_init__(self):
        terms = check_terms({g: getattr(self, f) for g, f in self.TERM_FIELDS.items()}, self.TERM_FIELDS,
                            self.QUANTIZATION_MODES)
        object.__setattr__(self, "scale_factor_error_ppm", terms["scale_factor_error_ppm"])
        object.__setattr__(self, "axis_matrix", terms["axis_matrix"])
        object.__setattr__(self, "_terms", TermSpec(**terms))

    def term_spec(self) -> TermSpec:
        """The terms in the sensor-neutral form the term modules read (unit rad/s)."""
        return self._terms

    def replace(self, **changes) -> ErrorModelConfig:
        """Copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)



# --------------------------------------------------------------------------- #
# the streaming model
# --------------------------------------------------------------------------- #
class ImuErrorModel(SensorErrorModel):
    """Streaming gyro error model: true rates in, published rates out.

    Processing of each sample (all terms independent, each from its own stream):
    ``sensed = AxisErrors(true)``; ``+ turn-on bias + ramp + white + bias
    instability + rate random walk``; saturate to the measurement range;
    quantize (:class:`~gyro_sim.emulator.errors.streaming.SensorErrorModel`,
    whose methods :meth:`apply`, :meth:`apply_with_flags`, :meth:`apply_detailed`
    and :meth:`clip` take and return rad/s here).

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
        super().__init__(self.config.term_spec(), n_axes, seed, fs_hz=fs_hz, generators=generators,
                         input_name="true_rate_rad_s")

    @property
    def turn_on_bias_rad_s(self) -> np.ndarray:
        """This run's turn-on bias per axis (rad/s)."""
        return self.turn_on_bias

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
        white, bias, quant = self.variance_terms(fs_hz)
        cfg = self.config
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
        """Variance of the published samples from the stationary terms, per axis ((rad/s)^2).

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
        return self.sample_variance(fs_hz)
