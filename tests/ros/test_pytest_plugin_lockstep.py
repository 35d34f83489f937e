"""Lock-step ``gyro_sim_node`` against ``gyro-sim simulate``: the same samples, idle and under a busy process.

``gyro-sim simulate`` and a lock-step node run with the same seed, profile and parameters; every
``/imu`` sample is compared (rate, stamp on the same grid, covariance), and the node's recording
must describe the same configuration and seed as simulate's MCAP (read with ``gyro_sim.mcap``).

Cases:

* ``closed_loop`` (PLL + AGC, the physical noise): bit for bit, also with a CPU-burning process on
  every core through a whole lock-step run (from the node's first ``/clock`` to its stop);
* ``ieee_only`` (the default open-loop device, the seeded IEEE-952 terms ARW and bias instability
  instead of the physics noise): within 1e-12 rad/s (measured ~1e-13: simulate's one-second
  batches and the node's one-period steps solve the same recursion in a different order);
* ``default`` (open loop with the physical noise): within 1e-12 rad/s (measured ~1e-13). The
  carrier phase is one function of the period count in the batch and the one-period path
  (:mod:`gyro_sim.emulator.output_rate`, "Carrier phase"; before, a phase reduced per batch
  against one accumulated per call made them differ by ~1e-11 rad/s per simulated second through
  the noise phasors it turns), so as for ``ieee_only`` only the order of the sums differs.

``gyro_sim.testing.emulate`` (the ROS-free twin for pure-Python CI) steps one period per call as
the node does: for ``closed_loop`` and ``default`` its samples equal the lock-step node's bit for
bit (rates, covariance, stamps from the grid start).
"""
from __future__ import annotations

import math
import os
import subprocess
import sys
import time

import numpy as np
import pytest

pytestmark = pytest.mark.ros

_NS = 1_000_000_000
RATE_HZ = 400.0
SEED = 7
SIM_ARGS = ["--profile", "sine", "--duration", "1.0", "--rate-hz", "400", "--seed", str(SEED),
            "--amplitude-deg-s", "30", "--freq-hz", "3", "--quiet"]
FULL_SCALE = 34.9  # errors.range, rad/s
CASES = {  # name: (simulate options, node parameters, tolerance in rad/s)
    "closed_loop": (["--drive", "closed_loop"], {"drive_mode": "closed_loop"}, 0.0),
    "ieee_only": (["--noise", "ieee_only", "--arw", "1.0", "--bias-instability-deg-h", "30"],
                  {"noise": "ieee_only", "errors.arw": math.radians(1.0) / 60.0,
                   "errors.bias_instability": math.radians(30.0) / 3600.0}, 1e-12),
    "default": ([], {}, 1e-12),
}


#: the cases whose node parameters are core fields too: their lock-step /imu equals
#: ``gyro_sim.testing.emulate`` with these fields, bit for bit (both step one period per call)
EMULATE_FIELDS = {"closed_loop": {"drive_mode": "closed_loop"}, "default": {}}


def _simulate(tmp_path, name, extra):
    out = tmp_path / f"sim_{name}.mcap"
    proc = subprocess.Popen([sys.executable, "-m", "gyro_sim.cli", "simulate", *SIM_ARGS, *extra, "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    return proc, out


def _read_sim(proc, out):
    from gyro_sim import mcap as rec

    text, _ = proc.communicate(timeout=120)
    assert proc.returncode == 0, text
    imu = rec.read_imu_arrays(out)
    truth = rec.read_vector3_arrays(out, rec.TOPIC_TRUE_RATE)
    return imu, truth["xyz"], rec.read_metadata(out)


def _burners(n):
    """CPU-burning processes (one per core); the caller kills them by pid."""
    code = "import time\nend = time.monotonic() + 300\nwhile time.monotonic() < end:\n    pass\n"
    return [subprocess.Popen([sys.executable, "-c", code]) for _ in range(n)]


def _compare(name, node, imu, truth, meta, tol, n=None):
    """Stream simulate's true rates (the first ``n``) into the lock-step node; every sample against simulate's."""
    n = len(truth) if n is None else n
    truth, imu = truth[:n], {k: v[:n] for k, v in imu.items()}
    t = time.perf_counter()
    got = node.stream(truth)
    wall = time.perf_counter() - t
    assert len(got) == n == len(imu["t_ns"])
    # the same grid: simulate stamps sample k at k / rate, the lock-step node at 1 s + k / rate
    np.testing.assert_array_equal(got.stamp_ns - node.grid_ns(0), imu["t_ns"])
    np.testing.assert_array_equal(got.covariance.reshape(n, 9), imu["covariance"])
    diff = float(np.max(np.abs(got.rate_rad_s - imu["angular_velocity"])))
    exact = bool(np.array_equal(got.rate_rad_s, imu["angular_velocity"]))
    print(f"\n[lockstep {name}] {n} samples in {wall:.2f} s ({1e3 * wall / n:.2f} ms/period), "
          f"max |node - simulate| = {diff:.3g} rad/s, bit for bit: {exact}, load {os.getloadavg()[0]:.1f}")
    assert diff <= tol, f"{name}: lock-step differs from simulate by {diff:.3g} rad/s (> {tol:.3g})"
    if name in EMULATE_FIELDS:  # the ROS-free twin: gyro_sim.testing.emulate, bit for bit
        from gyro_sim.testing import emulate

        mine = emulate(truth, seed=SEED, **EMULATE_FIELDS[name])
        np.testing.assert_array_equal(got.rate_rad_s, mine.rate_rad_s)
        np.testing.assert_array_equal(got.covariance, mine.covariance)
        np.testing.assert_array_equal(got.stamp_ns - node.grid_ns(0), mine.stamp_ns)
    return meta


def _same_run(node, meta):
    from gyro_sim import mcap as rec

    node.stop()
    mine = rec.read_metadata(node.recording)
    assert mine["seed"] == meta["seed"] == SEED
    assert mine["config"] == meta["config"]
    assert mine["run"]["use_sim_time"] is True


def test_lockstep_equals_simulate_idle_and_under_load(gyro_sim_node, tmp_path):
    """Every case idle, then the bit-for-bit case again with a CPU-burning process on every core.

    The nodes start together (idle); the loaded node's whole lock-step run, from its first
    ``/clock`` to its stop, has a busy process on every core.
    """
    cases = dict(CASES, closed_loop_under_load=CASES["closed_loop"])
    sims = {name: _simulate(tmp_path, name, extra) for name, (extra, _, _) in CASES.items()}
    nodes = {name: gyro_sim_node(lockstep=True, wait=False, seed=SEED, record=True, **params)
             for name, (_, params, _) in cases.items()}
    for name, node in nodes.items():
        if name != "closed_loop_under_load":
            node.wait_ready()
    results = {name: _read_sim(*sim) for name, sim in sims.items()}
    for name, (_, _, tol) in CASES.items():
        _compare(name, nodes[name], *results[name], tol)
        _same_run(nodes[name], results[name][2])
    burn = _burners(os.cpu_count() or 2)
    try:
        node = nodes["closed_loop_under_load"]
        node.wait_ready()
        assert all(p.poll() is None for p in burn), "the busy processes must run throughout"
        # the first half second (closed loop steps period by period in simulate's batches too)
        _compare("closed_loop, a busy process on every core", node, *results["closed_loop"], 0.0, n=200)
        _same_run(node, results["closed_loop"][2])
        assert all(p.poll() is None for p in burn)
    finally:
        for p in burn:
            p.kill()
            p.wait()
