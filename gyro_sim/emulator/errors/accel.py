"""The accelerometer error model (IEEE Std 1293): the gyro's error terms, in m/s^2.

An IMU's accelerometer triad measures the specific force ``f`` (m/s^2, body
frame; at rest on the ground ``+9.81`` up, REP-103/REP-145's
``linear_acceleration``). IEEE Std 1293 specifies its output error with the
terms IEEE Std 952 uses for the gyro, so :class:`AccelErrorModel` is the same
:class:`~gyro_sim.emulator.errors.streaming.SensorErrorModel`, fed with a
:class:`~gyro_sim.emulator.errors.spec.TermSpec` in m/s^2::

    f_meas = quantize(sat((1 + s) (A f) + b + n_vrw + n_flicker + n_arw))

==============================  ====================================  ==================================
term (IEEE 1293)                field [unit]                          Allan variance [(m/s^2)^2]
==============================  ====================================  ==================================
velocity random walk ``N``      velocity_random_walk_m_s2_rthz        N^2 / tau
                                [m/s^2/sqrt(Hz)] = [m/s/sqrt(s)]
bias instability ``B``          bias_instability_m_s2 [m/s^2]         (2 ln 2 / pi) B^2 (flat band)
acceleration random walk ``K``  acceleration_random_walk_m_s2_rts     K^2 tau / 3
                                [m/s^2/sqrt(s)]
turn-on bias (repeatability)    turn_on_bias_sigma_m_s2 [m/s^2]       constant within a run
scale factor ``s``              scale_factor_sigma_ppm, ..._error_ppm  (acts on the signal)
misalignment, cross-axis        misalignment_sigma_rad [rad],         (acts on the signal)
                                cross_axis_sigma [-], axis_matrix
range                           measurement_range_m_s2 [m/s^2]        saturation, flagged
quantisation ``q``              quantum_m_s2 [m/s^2]                  acceleration mode: q^2/(12 fs tau);
                                                                      velocity mode: 3 Q^2/tau^2,
                                                                      Q = q dt / sqrt(12)
==============================  ====================================  ==================================

Per-sample variance (the honest ``linear_acceleration_covariance`` diagonal,
:meth:`AccelErrorModel.sample_variance_m2_s4`): ``N^2 fs + B^2 sum w_i +
q^2/12`` (``q^2/6`` in velocity mode), with the same derivations as the gyro's
(:mod:`~gyro_sim.emulator.errors.stochastic`: ``sigma = N sqrt(fs)`` because
``N`` is a two-sided density). Unit conversions used by the presets:
``1 ug/sqrt(Hz) = 9.80665e-6 m/s^2/sqrt(Hz)``; a VRW of ``v`` m/s/sqrt(h) is
``v / 60`` m/s^2/sqrt(Hz).

Seeding: the node derives the accelerometer's root seed from its own seed as
``SeedSequence(seed, spawn_key=(ACCEL_STREAM,))`` (:data:`ACCEL_STREAM`), a
child the gyro emulator never uses (it spawns small counters), and the terms
then draw from named children of that root exactly as the gyro's do.

References
----------
.. [1] IEEE Std 1293-2018, Specification format guide and test procedure for
   linear single-axis, nongyroscopic accelerometers, Annex A (Allan variance).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from gyro_sim.emulator.errors.spec import TermSpec, check_terms
from gyro_sim.emulator.errors.streaming import SensorErrorModel

__all__ = ["ACCEL_STREAM", "STANDARD_GRAVITY_M_S2", "AccelErrorModelConfig", "AccelErrorModel", "accel_seed"]

#: spawn key of the accelerometer's root stream under the node seed (ASCII "ACCE")
ACCEL_STREAM = 0x41434345
#: standard gravity g_n (m/s^2), CGPM 1901: converts the datasheets' g and ug
STANDARD_GRAVITY_M_S2 = 9.80665


def accel_seed(seed: int) -> np.random.SeedSequence:
    """The accelerometer's root seed under the run seed ``seed``: ``SeedSequence(seed, spawn_key=(ACCEL_STREAM,))``."""
    return np.random.SeedSequence(int(seed), spawn_key=(ACCEL_STREAM,))


@dataclass(frozen=True)
class AccelErrorModelConfig:
    """All accelerometer error terms (IEEE Std 1293), SI units; the defaults switch every term off.

    Violations raise :class:`~gyro_sim.validation.ParameterError` naming the
    field (``measurement_range_m_s2=-1.0: must be > 0``).

    Parameters
    ----------
    velocity_random_walk_m_s2_rthz : float
        White acceleration noise density ``N`` (m/s^2/sqrt(Hz) = m/s/sqrt(s)), >= 0:
        Allan deviation ``N / sqrt(tau)``, per-sample sigma ``N sqrt(fs)``.
    bias_instability_m_s2 : float
        Bias instability ``B`` (m/s^2), >= 0: Allan floor ``0.6643 B``.
    bias_instability_tau_min_s, bias_instability_tau_max_s : float
        Correlation-time band of the flicker bank (s), ``0 < min < max``.
    bias_instability_poles_per_decade : int
        Poles per decade of the flicker bank, in [1, 10].
    acceleration_random_walk_m_s2_rts : float
        Acceleration random walk ``K`` (m/s^2/sqrt(s)), >= 0 (``sigma_A = K sqrt(tau/3)``).
    turn_on_bias_sigma_m_s2 : float
        Sigma (m/s^2) of the constant bias drawn once per run and axis (bias repeatability), >= 0.
    quantum_m_s2 : float
        Output quantum ``q`` (m/s^2), >= 0 (0 = off): the LSB.
    quantization_mode : {"acceleration", "velocity"}
        ``"acceleration"``: each sample rounded to a multiple of ``q``;
        ``"velocity"``: whole velocity quanta ``q dt`` per period, remainder carried.
    measurement_range_m_s2 : float or None
        Input range (m/s^2), > 0: the output saturates beyond it. ``None``: no limit.
    scale_factor_sigma_ppm : float
        Sigma (ppm) of the per-axis scale-factor error drawn once per run, >= 0.
    scale_factor_error_ppm : float, sequence of 1 or 3 floats, or None
        Explicit signed scale-factor error (ppm), added to the drawn part.
    misalignment_sigma_rad : float
        Sigma (rad) of each off-diagonal element of the axis matrix, drawn once per run, >= 0.
    cross_axis_sigma : float
        Sigma (fraction) of an independent cross-axis sensitivity per off-diagonal element, >= 0.
    axis_matrix : 3x3 sequence of float or None
        Explicit axis matrix (row ``i``: sensitive direction of axis ``i``); excludes the two sigmas.
    """

    velocity_random_walk_m_s2_rthz: float = 0.0
    bias_instability_m_s2: float = 0.0
    bias_instability_tau_min_s: float = 0.1
    bias_instability_tau_max_s: float = 1000.0
    bias_instability_poles_per_decade: int = 2
    acceleration_random_walk_m_s2_rts: float = 0.0
    turn_on_bias_sigma_m_s2: float = 0.0
    quantum_m_s2: float = 0.0
    quantization_mode: str = "acceleration"
    measurement_range_m_s2: float | None = None
    scale_factor_sigma_ppm: float = 0.0
    scale_factor_error_ppm: float | tuple | None = None
    misalignment_sigma_rad: float = 0.0
    cross_axis_sigma: float = 0.0
    axis_matrix: tuple | None = None

    #: the field of each generic term (:class:`~gyro_sim.emulator.errors.spec.TermSpec`); the ramp and the
    #: nonlinearity are not accelerometer fields (0)
    TERM_FIELDS = {
        "white_density": "velocity_random_walk_m_s2_rthz",
        "bias_instability": "bias_instability_m_s2",
        "bias_instability_tau_min_s": "bias_instability_tau_min_s",
        "bias_instability_tau_max_s": "bias_instability_tau_max_s",
        "bias_instability_poles_per_decade": "bias_instability_poles_per_decade",
        "random_walk": "acceleration_random_walk_m_s2_rts",
        "turn_on_sigma": "turn_on_bias_sigma_m_s2",
        "quantum": "quantum_m_s2",
        "quantization_mode": "quantization_mode",
        "measurement_range": "measurement_range_m_s2",
        "scale_factor_sigma_ppm": "scale_factor_sigma_ppm",
        "scale_factor_error_ppm": "scale_factor_error_ppm",
        "misalignment_sigma_rad": "misalignment_sigma_rad",
        "cross_axis_sigma": "cross_axis_sigma",
        "axis_matrix": "axis_matrix",
    }
    #: quantisation modes: the accelerometer's name -> the generic one
    QUANTIZATION_MODES = {"acceleration": "sample", "velocity": "integral"}

    def __post_init__(self):
        names = dict(self.TERM_FIELDS, ramp="ramp", nonlinearity_quadratic_fs="nonlinearity_quadratic_fs",
                     nonlinearity_cubic_fs="nonlinearity_cubic_fs")
        terms = check_terms({g: getattr(self, f) for g, f in self.TERM_FIELDS.items()}, names,
                            self.QUANTIZATION_MODES)
        object.__setattr__(self, "scale_factor_error_ppm", terms["scale_factor_error_ppm"])
        object.__setattr__(self, "axis_matrix", terms["axis_matrix"])
        object.__setattr__(self, "_terms", TermSpec(**terms))

    def term_spec(self) -> TermSpec:
        """The terms in the sensor-neutral form the term modules read (unit m/s^2)."""
        return self._terms

    def replace(self, **changes) -> AccelErrorModelConfig:
        """Copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    @classmethod
    def fields(cls) -> tuple[str, ...]:
        """The field names (for preset sections and parameter tables)."""
        return tuple(f.name for f in dataclasses.fields(cls))


class AccelErrorModel(SensorErrorModel):
    """Streaming accelerometer error model: true specific force in, published specific force out (m/s^2).

    Parameters
    ----------
    config : AccelErrorModelConfig or None
        ``None``: everything off (the identity).
    n_axes : int
        1 or 3 (an IMU's triad: 3).
    seed : int, SeedSequence or None
        Root of the term streams; the node passes :func:`accel_seed` of its seed.
    fs_hz : float or None
        Output rate (Hz).
    generators : mapping of str to numpy.random.Generator, optional
        Explicit streams overriding the spawned ones.
    """

    def __init__(self, config: AccelErrorModelConfig | None = None, n_axes: int = 3, seed=0, *,
                 fs_hz: float | None = None, generators: Mapping[str, np.random.Generator] | None = None):
        self.config = config if config is not None else AccelErrorModelConfig()
        if not isinstance(self.config, AccelErrorModelConfig):
            raise TypeError("config must be an AccelErrorModelConfig")
        super().__init__(self.config.term_spec(), n_axes, seed, fs_hz=fs_hz, generators=generators,
                         input_name="specific_force_m_s2")

    @property
    def turn_on_bias_m_s2(self) -> np.ndarray:
        """This run's turn-on bias per axis (m/s^2)."""
        return self.turn_on_bias

    def sample_variance_m2_s4(self, fs_hz: float) -> np.ndarray:
        """Variance of a published sample from the stationary terms, per axis ((m/s^2)^2): ``N^2 fs + B^2 sum w_i
        + q^2/12`` (velocity mode ``q^2/6``); the honest ``linear_acceleration_covariance`` diagonal."""
        return self.sample_variance(fs_hz)
