"""Truth: the node's one-period calls equal ``gyro-sim simulate``'s batches (issue 21), default device.

The default device (open-loop drive, physical noise on) over 4 s of 400 Hz output (1600 periods:
a :data:`~gyro_sim.emulator.phase_blocks.PHASE_BLOCK` boundary at 1024 is crossed), a 3 Hz 30 deg/s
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

Rebuilt operating points (quadrature nulling, the environment), physical noise on, 2 s: the noise of a
period is ``L(Omega) eta`` with the same draws ``eta`` in every split; a rebuilt point's factor ``L`` was
not one function of the point (the eigen-decomposition of a held rate's covariance before the point's
series existed, the series' basis after; and a nulling command one rounding apart built a model whose
eigenbasis turned), so the same draws gave another noise after a rebuild, depending on the split: 0.84
rad/s with nulling, 0.3-0.5 rad/s with 1 g or a temperature ramp (1.2-1.4 rad/s FTR). Now one basis
per point from its exact maps, the nulling command on a grid, the exact maps until the first rate change
then the series in every split (:mod:`gyro_sim.emulator.one_period`, "Rebuilt operating points"): measured
~1e-13 rad/s. Noise-free with nulling and a temperature ramp a batch kept the thermal drift force of the
model before a loop's rebuild (1e-9 rad/s); now made again after it, as one period at a time.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from gyro_sim.emulator import EmulatorConfig, GyroEmulator
from gyro_sim.emulator.dsp import batch_run
from gyro_sim.physics.params import DeviceParams
from gyro_sim.testing import emulate

SEED = 5
N = 1600  # 4 s at 400 Hz
TOL = 1e-12  # rad/s, issue 21's bound


def _sine(n):
    t = np.arange(n) / 400.0
    return np.radians(30.0) * np.sin(2 * np.pi * 3 * t[:, None] + np.array([0.0, 1.0, 2.0]))


def _split(cfg, w, sizes, env=None, emu_out=None):
    emu = GyroEmulator(cfg, seed=SEED)
    env = env or {}
    out, k, i = [], 0, 0
    while k < len(w):
        m = sizes[i % len(sizes)]
        out.append(emu.run(w[k:k + m], **{name: v[k:k + m] for name, v in env.items()}))
        k, i = k + m, i + 1
    if emu_out is not None:
        emu_out.append(emu)
    return {f: np.concatenate([getattr(o, f) for o in out])
            for f in ("rate_rad_s", "rate_i_rad_s", "quadrature_rad_s", "drive_amplitude_m")}


def _assert_splits_equal(cfg, w, ref):
    """Batches of simulate's one-second blocks, one call and an irregular split equal ``ref`` (the
    one-period calls) to :data:`TOL` rad/s, the drive amplitude to 1e-13 relative."""
    for sizes in ([400], [N], [17, 1, 1000, 3, 250]):
        got = _split(cfg, w, sizes)
        for f in ("rate_rad_s", "rate_i_rad_s", "quadrature_rad_s"):
            diff = np.abs(got[f] - ref[f]).max(axis=1)
            assert diff.max() <= TOL, (sizes, f, float(diff.max()), int(diff.argmax()))
        amp = np.abs(got["drive_amplitude_m"] / ref["drive_amplitude_m"] - 1).max()
        assert amp <= 1e-13, (sizes, float(amp))


def test_one_period_calls_equal_simulate_batches_default_device():
    cfg = EmulatorConfig.make()
    w = _sine(N)
    node = emulate(w, seed=SEED)
    batch_run()  # as gyro-sim simulate does
    ref = _split(cfg, w, [1])
    np.testing.assert_array_equal(ref["rate_rad_s"], node.rate_rad_s)  # emulate: the one-period calls
    assert np.std(node.rate_rad_s) > 0.1  # the physical noise is on
    _assert_splits_equal(cfg, w, ref)


@pytest.mark.parametrize("drive_mode", ["open_loop", "closed_loop"])
def test_one_period_calls_equal_simulate_batches_ftr(drive_mode):
    """The same with the force-to-rebalance sense, physical noise on, 4 s (a phase block crossed)."""
    cfg = EmulatorConfig.make(sense_mode="force_rebalance", drive_mode=drive_mode)
    w = _sine(N)
    batch_run()
    ref = _split(cfg, w, [1])  # the node's one-period calls
    assert np.std(ref["rate_rad_s"]) > 0.1  # the physical noise is on
    _assert_splits_equal(cfg, w, ref)


N_REBUILT = 800  # 2 s
SKEW = DeviceParams(cross_section_skew_rad=math.radians(0.01))  # 19.7 rad/s of quadrature to null


def _rebuilt_cases():
    t = np.arange(N_REBUILT) / 400.0
    one_g = np.zeros((N_REBUILT, 3))
    one_g[:, 2] = 9.81
    ramp = 300.0 + 1.0 * t  # 1 K/s: a rebuild every ~10 periods
    cases = {}
    for sense in ("open_loop", "force_rebalance"):
        tag = "open" if sense == "open_loop" else "ftr"
        cases[f"nulling_{tag}"] = (dict(sense_mode=sense, quadrature_nulling="on", device=SKEW), {})
        cases[f"1g_{tag}"] = (dict(sense_mode=sense), {"acceleration_m_s2": one_g})
        cases[f"ramp_{tag}"] = (dict(sense_mode=sense, thermal_time_constant_s=0.3), {"temperature_k": ramp})
    cases["nulling_ramp_noise_free"] = (dict(quadrature_nulling="on", device=SKEW, thermal_time_constant_s=0.3,
                                             noise="off"), {"temperature_k": ramp})
    return cases


@pytest.mark.parametrize("case", list(_rebuilt_cases()))
def test_one_period_calls_equal_simulate_batches_through_rebuilds(case):
    """Quadrature nulling (0.01 deg skew), a constant 1 g, a temperature ramp through a 0.3 s thermal lag
    (open-loop sense and FTR, physical noise on), and nulling through the ramp noise-free: every split of
    2 s (3 axes, a 3 Hz 30 deg/s sine) equals the one-period calls within 1e-12 rad/s (the quadrature,
    19.7 rad/s until nulled, within 1e-12 of its size: its rounding), through every rebuild."""
    kw, env = _rebuilt_cases()[case]
    cfg = EmulatorConfig.make(**kw)
    w = _sine(N_REBUILT)
    batch_run()
    emus = []
    ref = _split(cfg, w, [1], env, emus)  # the node's one-period calls
    assert emus[0]._real.rebuilds > 0  # the operating point moved
    if kw.get("noise") != "off":
        assert np.std(ref["rate_rad_s"]) > 0.1  # the physical noise is on
    for sizes in ([400], [N_REBUILT], [17, 1, 1000, 3, 250]):
        got = _split(cfg, w, sizes, env)
        for f in ("rate_rad_s", "rate_i_rad_s", "quadrature_rad_s"):
            diff = np.abs(got[f] - ref[f]).max(axis=1)
            tol = TOL * max(1.0, float(np.abs(ref[f]).max()))
            assert diff.max() <= tol, (sizes, f, float(diff.max()), int(diff.argmax()))
        amp = np.abs(got["drive_amplitude_m"] / ref["drive_amplitude_m"] - 1).max()
        assert amp <= 1e-13, (sizes, float(amp))


@pytest.mark.parametrize("sense_mode", ["open_loop", "force_rebalance"])
def test_one_period_calls_equal_simulate_batches_with_a_vibration_tone(sense_mode):
    """A 0.5 m/s^2 tone along y at the drive frequency, noise-free, 4 s (a phase block crossed): every split
    equals the one-period calls within 1e-12 of each channel's size (the tone puts 14.7 rad/s on the x rate
    channel and 0.25 rad/s on its quadrature). The tone's phase is one function of the period count
    (:class:`~gyro_sim.emulator.environment.ToneClock`); before, each call reduced its end phase and the
    quadrature of one period a call and of one batch differed by 3e-12 rad/s after 4 s."""
    cfg = EmulatorConfig.make(sense_mode=sense_mode, vibration_m_s2=0.5, vibration_axis="y", noise="off")
    w = _sine(N)
    batch_run()
    ref = _split(cfg, w, [1])
    assert np.abs(ref["rate_rad_s"][:, 0]).max() > 10.0  # the tone is there
    for sizes in ([400], [N], [17, 1, 1000, 3, 250]):
        got = _split(cfg, w, sizes)
        for f in ("rate_rad_s", "rate_i_rad_s", "quadrature_rad_s"):
            diff = np.abs(got[f] - ref[f]).max(axis=1)
            tol = TOL * max(1.0, float(np.abs(ref[f]).max()))
            assert diff.max() <= tol, (sizes, f, float(diff.max()), int(diff.argmax()))
