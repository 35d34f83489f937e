"""``gyro-sim --help`` imports no numerics: argparse and the sub-command modules only (a cheap guard).

Start-up time is measured by benchmarks/bench_startup.py (``--help`` against ``import numpy``);
this checks its cause without timing anything: a fresh interpreter's ``sys.modules`` after ``--help``.
"""
from __future__ import annotations

import json
import subprocess
import sys

HEAVY = ("numpy", "scipy", "matplotlib", "mcap", "rclpy", "pandas", "allantools", "yaml")

_PROBE = r"""
import json, sys
sys.argv = ["gyro-sim", "--help"]
from gyro_sim.cli import main
try:
    main()
except SystemExit:
    pass
print(json.dumps(sorted(sys.modules)), file=sys.stderr)
"""


def test_help_imports_no_heavy_module():
    r = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True, timeout=60, check=True)
    assert "COMMAND" in r.stdout
    loaded = json.loads(r.stderr.strip().splitlines()[-1])
    heavy = sorted(m for m in loaded if m.split(".")[0] in HEAVY)
    assert heavy == [], f"gyro-sim --help imported {heavy[:10]}"
