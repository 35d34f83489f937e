"""Truth: the node's one-period calls equal ``gyro-sim simulate``'s batches (issue 21), default device.

The default device (open-loop drive, physical noise on) over 4 s of 400 Hz output (1600 periods:
a :data:`~gyro_sim.emulator.output_rate.PHASE_BLOCK` boundary at 1024 is crossed), a 3 Hz 30 deg/s
sine on every axis: :func:`gyro_sim.testing.emulate` (one period per call, the lock-step node's
path) against the batches ``gyro-sim simulate`` runs (one second each, after
:func:`~gyro_sim.emulator.dsp.batch_run`), against one call for the whole profile and against an
irregular split. The carrier phase is one function of the period count in both paths
(:mod:`gyro_sim.emulator.output_rate`, "Carrier phase"), so the only difference left is the
rounding of the same recursion solved in a different order: measured ~7e-14 rad/s (before: a
phase accumulated per call against one reduced per batch, 1.4e-11 after 1 s, 7e-11 after 4 s,
growing with time, through the thermomechanical noise the phase rotates).

The force-to-rebalance sense (:mod:`gyro_sim.emulator.ftr_integrator`) follows the same phase rule
with the open-loop drive: measured 7e-14 rad/s (before: 1.3e-11 after 1 s, up to 9e-11 after 4 s). With
the closed-loop drive the NCO phase is the loops' own, advanced one period at a time in a batch as
in a one-period call: bit for bit.
"""
from __future__ import annotations

import numpy as np
import pytest

from gyro_sim.emulator import EmulatorConfig, GyroEmulator
from gyro_sim.emulator.dsp import batch_run
from gyro_sim.testing import emulate

SEED = 5
N = 1600  # 4 s at 400 Hz
TOL = 1e-12  # rad/s, issue 21's bound


def _sine(n):
    t = np.arange(n) / 400.0
    return np.radians(30.0) * np.sin(2 * np.pi * 3 * t[:, None] + np.array([0.0, 1.0, 2.0]))


def _split(cfg, w, sizes):
    emu = GyroEmulator(cfg, seed=SEED)
    out, k, i = [], 0, 0
    while k < len(w):
        m = sizes[i % len(sizes)]
        out.append(emu.run(w[k:k + m]))
        k, i = k + m, i + 1
    return {f: np.concatenate([getattr(o, f) for o in out])
            for f in ("rate_rad_s", "rate_i_rad_s", "quadrature_rad_s", "drive_amplitude_m")}


def test_one_period_calls_equal_simulate_batches_default_device():
    cfg = EmulatorConfig.make()
    w = _sine(N)
    node = emulate(w, seed=SEED)
    batch_run()  # as gyro-sim simulate does
    ref = _split(cfg, w, [1])
    np.testing.assert_array_equal(ref["rate_rad_s"], node.rate_rad_s)  # emulate: the one-period calls
    assert np.std(node.rate_rad_s) > 0.1  # the physical noise is on
    for sizes in ([400], [N], [17, 1, 1000, 3, 250]):  # simulate's one-second blocks, one call, any split
        got = _split(cfg, w, sizes)
        for f in ("rate_rad_s", "rate_i_rad_s", "quadrature_rad_s"):
            diff = np.abs(got[f] - ref[f]).max(axis=1)
            assert diff.max() <= TOL, (sizes, f, float(diff.max()), int(diff.argmax()))
        amp = np.abs(got["drive_amplitude_m"] / ref["drive_amplitude_m"] - 1).max()
        assert amp <= 1e-13, (sizes, float(amp))


@pytest.mark.parametrize("drive_mode", ["open_loop", "closed_loop"])
def test_one_period_calls_equal_simulate_batches_ftr(drive_mode):
    """The same with the force-to-rebalance sense, physical noise on, 4 s (a phase block crossed)."""
    cfg = EmulatorConfig.make(sense_mode="force_rebalance", drive_mode=drive_mode)
    w = _sine(N)
    batch_run()
    ref = _split(cfg, w, [1])  # the node's one-period calls
    assert np.std(ref["rate_rad_s"]) > 0.1  # the physical noise is on
    for sizes in ([400], [N], [17, 1, 1000, 3, 250]):
        got = _split(cfg, w, sizes)
        for f in ("rate_rad_s", "rate_i_rad_s", "quadrature_rad_s"):
            diff = np.abs(got[f] - ref[f]).max(axis=1)
            assert diff.max() <= TOL, (sizes, f, float(diff.max()), int(diff.argmax()))
        amp = np.abs(got["drive_amplitude_m"] / ref["drive_amplitude_m"] - 1).max()
        assert amp <= 1e-13, (sizes, float(amp))
