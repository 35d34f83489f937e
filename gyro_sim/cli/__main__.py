"""``python -m gyro_sim.cli``: the ``gyro-sim`` command."""
import sys

from gyro_sim.cli.app import main

sys.exit(main())
