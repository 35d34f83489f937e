"""Real-time emulator of the gyroscope (pure numpy/scipy).

See :mod:`gyro_sim.emulator.engine` for the signal chain and conventions,
:mod:`gyro_sim.emulator.period_map` and :mod:`gyro_sim.emulator.output_rate` for the default
(exact, one step per output period) integrator, :mod:`gyro_sim.emulator.discretization` for the
carrier-resolved reference and :mod:`gyro_sim.emulator.readout` for the demodulator.
"""
from gyro_sim.emulator.config import DEFAULT_RANGE_RAD_S, EmulatorConfig, ReadoutConfig
from gyro_sim.emulator.engine import EmulatorOutput, GyroEmulator
from gyro_sim.emulator.errors import ErrorModelConfig

__all__ = ["EmulatorConfig", "ReadoutConfig", "GyroEmulator", "EmulatorOutput", "ErrorModelConfig",
           "DEFAULT_RANGE_RAD_S"]
