"""The node's way to its first /imu imports none of the heavy scipy parts, nor plotting (a cheap guard).

``import scipy.signal`` alone costs 0.5-2 s (it imports scipy.stats); the emulator's filter design,
roots and figures use bit-exact ports instead (gyro_sim.emulator.dsp, gyro_sim.physics.roots), and
scipy.signal / scipy.optimize stay for the work that needs them (long runs, analysis, design).
Start-up time itself is measured by benchmarks/bench_startup.py; this checks ``sys.modules`` of a
fresh process after ``import ros_node.node`` and after the node published its first samples, for the
default device and every preset (no timing).
"""
from __future__ import annotations

import json
import subprocess
import sys

import pytest
from conftest import _unique_domain_id, ros_base_env

pytestmark = pytest.mark.ros

HEAVY = ("scipy.signal", "scipy.stats", "scipy.optimize", "scipy.special", "scipy.interpolate", "scipy.fft",
         "scipy.sparse", "scipy.integrate", "matplotlib", "pandas", "allantools")
PRESETS = ("", "paper_air", "paper_vacuum", "consumer_1deg_rt_h", "tactical_0p1deg_rt_h")

_PROBE = r"""
import json, sys, time
import ros_node.node as N
after_import = sorted(sys.modules)
import rclpy
from rclpy.parameter import Parameter
rclpy.init()
out = {"import": after_import}
from gyro_sim.emulator import dsp
for preset in json.loads(sys.argv[1]):
    dsp._recurred = 0  # as in a process of its own (the numpy recursions' budget is per process)
    node = N.GyroSimNode(parameter_overrides=[Parameter("device_preset", value=preset)] if preset else [])
    end = time.monotonic() + 30
    while node.counters["published"] < 3 and time.monotonic() < end:
        time.sleep(0.002)
    out[preset or "default"] = [node.counters["published"], sorted(sys.modules)]
    node.close()
    node.destroy_node()
rclpy.try_shutdown()
print(json.dumps(out))
"""


def _heavy(mods):
    return sorted(m for m in mods if any(m == h or m.startswith(h + ".") for h in HEAVY))


def test_node_path_to_first_samples_imports_no_heavy_module():
    r = subprocess.run([sys.executable, "-c", _PROBE, json.dumps(PRESETS)], env=ros_base_env(_unique_domain_id()),
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert _heavy(out.pop("import")) == []
    for preset, (published, mods) in out.items():
        assert published >= 3, preset
        assert _heavy(mods) == [], f"{preset}: {_heavy(mods)[:10]}"
