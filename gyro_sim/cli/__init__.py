"""The ``gyro-sim`` command line: one sub-command module per concept (see :mod:`gyro_sim.cli.app`)."""
from gyro_sim.cli.app import main

__all__ = ["main"]
