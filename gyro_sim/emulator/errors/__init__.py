"""IEEE Std 952 gyro (and IEEE Std 1293 accelerometer) error terms as streaming generators of output error.

Every term produces the error of the *published* samples at the output rate,
block by block, from its own random stream; the equation overview is in
:mod:`~gyro_sim.emulator.errors.model`.

Modules
-------
:mod:`~gyro_sim.emulator.errors.model`
    :class:`ErrorModelConfig` (the one declaration of every error parameter)
    and :class:`ImuErrorModel`, which composes the terms.
:mod:`~gyro_sim.emulator.errors.spec`
    :class:`TermSpec`, the sensor-neutral form of the terms, and their one validation.
:mod:`~gyro_sim.emulator.errors.streaming`
    :class:`SensorErrorModel`, the streaming composition of the terms in a sensor's unit.
:mod:`~gyro_sim.emulator.errors.accel`
    :class:`AccelErrorModelConfig` and :class:`AccelErrorModel` (IEEE 1293, m/s^2).
:mod:`~gyro_sim.emulator.errors.stochastic`
    White rate noise (angle random walk), bias instability, rate random walk.
:mod:`~gyro_sim.emulator.errors.deterministic`
    Scale factor, nonlinearity, misalignment, turn-on bias, rate ramp,
    saturation and quantisation.
:mod:`~gyro_sim.emulator.errors.flicker_bank`
    Design of the Gauss-Markov bank realising the flicker (1/f) bias.
:mod:`~gyro_sim.emulator.errors.seeding`
    One reproducible random stream per term, keyed by name.
"""
from gyro_sim.emulator.errors.accel import AccelErrorModel, AccelErrorModelConfig
from gyro_sim.emulator.errors.model import ErrorModelConfig, ErrorModelOutput, ImuErrorModel

__all__ = ["ErrorModelConfig", "ErrorModelOutput", "ImuErrorModel", "AccelErrorModelConfig", "AccelErrorModel"]
