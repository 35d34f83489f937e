"""The sensor-neutral description of the error terms, shared by the gyro (IEEE 952) and the accelerometer (IEEE 1293).

Both standards model an inertial sensor's output error with the same terms;
only the measured quantity and so the unit ``u`` differ (``u = rad/s`` for the
gyro, ``u = m/s^2`` for the accelerometer):

========================  =======================  =============================  ==========================
term                      gyro (IEEE 952)          accelerometer (IEEE 1293)      unit
========================  =======================  =============================  ==========================
white noise density N     angle random walk        velocity random walk           u/sqrt(Hz) = u sqrt(s)/s
bias instability B        bias instability         bias instability               u
random walk K             rate random walk         acceleration random walk       u/sqrt(s)
ramp R                    rate ramp                (acceleration ramp)            u/s
turn-on bias sigma        turn-on bias             bias repeatability             u
quantum q                 rate / angle quantum     acceleration / velocity quant  u
range                     measurement range        input range                    u
scale factor, axes        ppm, rad, fraction       ppm, rad, fraction             -
========================  =======================  =============================  ==========================

The Allan variances are the same functions of ``N, B, K, R, q`` for both (the
table in :mod:`~gyro_sim.emulator.errors.model`), so one implementation of the
terms (:mod:`~gyro_sim.emulator.errors.stochastic`,
:mod:`~gyro_sim.emulator.errors.deterministic`) and of the streaming model
(:mod:`~gyro_sim.emulator.errors.streaming`) serves both. A sensor's
configuration (:class:`~gyro_sim.emulator.errors.model.ErrorModelConfig`,
:class:`~gyro_sim.emulator.errors.accel.AccelErrorModelConfig`) declares its
fields in its own names and units and maps them onto a :class:`TermSpec`
(its ``TERM_FIELDS``); :func:`check_terms` validates them once, naming the
sensor's own field in every message.

Quantisation modes are ``"sample"`` (each sample rounded: the gyro's
``"rate"``, the accelerometer's ``"acceleration"``) and ``"integral"`` (whole
quanta of the integral published, the remainder carried: the gyro's
``"angle"``, the accelerometer's ``"velocity"``, an incremental output).

This module imports no other module of the error model: the term modules and
the configurations read it, it reads none of them.
"""
from __future__ import annotations

from numbers import Real
from typing import Mapping, NamedTuple

import numpy as np

from gyro_sim.validation import ParameterError, choice, integer, nonnegative, positive, real

__all__ = ["TermSpec", "TERM_NAMES", "as_term_spec", "check_terms", "axis_tuple", "matrix3"]


class TermSpec(NamedTuple):
    """The error terms of one sensor in its unit ``u`` (see the module docstring); everything 0 = off.

    Attributes
    ----------
    white_density : float
        White noise density ``N`` (u/sqrt(Hz)).
    bias_instability : float
        Bias instability ``B`` (u).
    bias_instability_tau_min_s, bias_instability_tau_max_s : float
        Correlation-time band of the flicker bank (s).
    bias_instability_poles_per_decade : int
        Poles per decade of the flicker bank.
    random_walk : float
        Random walk ``K`` (u/sqrt(s)).
    ramp : float
        Ramp ``R`` (u/s).
    turn_on_sigma : float
        Sigma of the per-run constant bias (u).
    quantum : float
        Output quantum ``q`` (u); 0 = off.
    quantization_mode : {"sample", "integral"}
    measurement_range : float or None
        Saturation limit and full scale (u); None = none.
    scale_factor_sigma_ppm : float
    scale_factor_error_ppm : tuple of float or None
    nonlinearity_quadratic_fs, nonlinearity_cubic_fs : float
        Fractions of full scale.
    misalignment_sigma_rad : float
    cross_axis_sigma : float
    axis_matrix : tuple of tuples or None
    """

    white_density: float = 0.0
    bias_instability: float = 0.0
    bias_instability_tau_min_s: float = 0.1
    bias_instability_tau_max_s: float = 1000.0
    bias_instability_poles_per_decade: int = 2
    random_walk: float = 0.0
    ramp: float = 0.0
    turn_on_sigma: float = 0.0
    quantum: float = 0.0
    quantization_mode: str = "sample"
    measurement_range: float | None = None
    scale_factor_sigma_ppm: float = 0.0
    scale_factor_error_ppm: tuple | None = None
    nonlinearity_quadratic_fs: float = 0.0
    nonlinearity_cubic_fs: float = 0.0
    misalignment_sigma_rad: float = 0.0
    cross_axis_sigma: float = 0.0
    axis_matrix: tuple | None = None


#: the generic term names (the fields of :class:`TermSpec`)
TERM_NAMES = TermSpec._fields


def as_term_spec(config) -> TermSpec:
    """``config`` as a :class:`TermSpec`: itself, or a sensor configuration's ``term_spec()``."""
    if isinstance(config, TermSpec):
        return config
    return config.term_spec()


def axis_tuple(field: str, value):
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


def matrix3(field: str, value):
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


def check_terms(values: Mapping[str, object], names: Mapping[str, str], modes: Mapping[str, str]) -> dict:
    """Validate a sensor's error terms; the normalised generic values (``{term: value}``).

    Parameters
    ----------
    values : mapping
        ``{generic term name: value}`` as the user gave them (a missing term keeps
        :class:`TermSpec`'s default, 0 = off).
    names : mapping
        ``{generic term name: the sensor's field name}``: every message names the
        field as the user knows it (``measurement_range_rad_s=-1.0: must be > 0``).
    modes : mapping
        ``{the sensor's quantisation mode: "sample" or "integral"}``.

    Raises
    ------
    ParameterError
        The first violation, naming the sensor's field.
    """
    d = TermSpec()._asdict()
    d.update(values)
    n = dict(names)
    rng = d["measurement_range"]
    if rng is not None:
        positive(n["measurement_range"], rng)
    if (d["nonlinearity_quadratic_fs"] or d["nonlinearity_cubic_fs"]) and rng is None:
        key = "nonlinearity_quadratic_fs" if d["nonlinearity_quadratic_fs"] else "nonlinearity_cubic_fs"
        raise ParameterError(n[key], d[key], f"needs {n['measurement_range']} (the full scale)")
    # stochastic terms
    nonnegative(n["white_density"], d["white_density"])
    nonnegative(n["bias_instability"], d["bias_instability"])
    lo = positive(n["bias_instability_tau_min_s"], d["bias_instability_tau_min_s"])
    hi = positive(n["bias_instability_tau_max_s"], d["bias_instability_tau_max_s"])
    if not hi > lo:
        raise ParameterError(n["bias_instability_tau_max_s"], d["bias_instability_tau_max_s"],
                             f"must be > {n['bias_instability_tau_min_s']}={d['bias_instability_tau_min_s']!r}")
    ppd = n["bias_instability_poles_per_decade"]
    if integer(ppd, d["bias_instability_poles_per_decade"], 1) > 10:
        raise ParameterError(ppd, d["bias_instability_poles_per_decade"], "must be an integer in [1, 10]")
    nonnegative(n["random_walk"], d["random_walk"])
    # run-constant and deterministic terms
    nonnegative(n["ramp"], d["ramp"])
    nonnegative(n["turn_on_sigma"], d["turn_on_sigma"])
    nonnegative(n["quantum"], d["quantum"])
    mode = choice(n["quantization_mode"], d["quantization_mode"], tuple(modes))
    nonnegative(n["scale_factor_sigma_ppm"], d["scale_factor_sigma_ppm"])
    sf = axis_tuple(n["scale_factor_error_ppm"], d["scale_factor_error_ppm"])
    if sf is not None and min(sf) <= -1e6:
        raise ParameterError(n["scale_factor_error_ppm"], d["scale_factor_error_ppm"], "must be > -1e6 ppm")
    for key in ("nonlinearity_quadratic_fs", "nonlinearity_cubic_fs"):
        v = real(n[key], d[key])
        if abs(v) >= 1:
            raise ParameterError(n[key], v, "must satisfy |value| < 1 (fraction of full scale)")
    nonnegative(n["misalignment_sigma_rad"], d["misalignment_sigma_rad"])
    nonnegative(n["cross_axis_sigma"], d["cross_axis_sigma"])
    mat = matrix3(n["axis_matrix"], d["axis_matrix"])
    if mat is not None and (d["misalignment_sigma_rad"] or d["cross_axis_sigma"]):
        raise ParameterError(n["axis_matrix"], mat,
                             f"give either {n['axis_matrix']} or {n['misalignment_sigma_rad']}/"
                             f"{n['cross_axis_sigma']}")
    d.update(scale_factor_error_ppm=sf, axis_matrix=mat, quantization_mode=modes[mode])
    return d
