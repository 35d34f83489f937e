"""The closed-loop drive's batch state pass by Newton on its trajectory (:mod:`gyro_sim.emulator.closed_loop_linear`)
against two independent checks: the exact period-by-period stepping from the same noise draws, and the carrier
reference path noise-free; and its run-time check falling back (an unlocked start, a Newton step budget too small)."""
from __future__ import annotations

import math

import numpy as np
import pytest

import gyro_sim.emulator.closed_loop_fast as fast
import gyro_sim.emulator.closed_loop_linear as lin
from gyro_sim.emulator import EmulatorConfig, GyroEmulator
from gyro_sim.physics.params import DeviceParams

FS = math.radians(2000.0)
SKEW = DeviceParams(cross_section_skew_rad=math.radians(0.01))
QUIET = dict(thermomechanical_noise=False, pickoff_noise_f_rthz=0.0)


@pytest.fixture
def taken(monkeypatch):
    """The Newton pass's outcomes per batch: True (taken) or False (fell back)."""
    log = []

    def spy(*args):
        got = lin.solve_state_pass(*args)
        log.append(got is not None)
        return got

    monkeypatch.setattr(fast, "solve_state_pass", spy)
    return log


def _emu(**kw):
    return GyroEmulator(EmulatorConfig.make(n_axes=1, device=SKEW, drive_mode="closed_loop", **kw), seed=5,
                        _calibrate=False)


def _profile():
    """A start-up (unlocked: falls back), a held rate (Newton), a rate step held (Newton, the Euler kick at its
    start), a changing rate (falls back)."""
    t = np.arange(100) / 400.0
    return [np.full((400, 1), 0.5), np.full((300, 1), 0.5), np.full((300, 1), 1.5),
            (1.5 + np.sin(2 * np.pi * 5 * t))[:, None]]


def _compare(a, b, tol):
    for f in ("rate_i_rad_s", "quadrature_rad_s"):
        assert np.max(np.abs(getattr(a, f) - getattr(b, f))) < tol * FS, f
    np.testing.assert_allclose(a.drive_amplitude_m, b.drive_amplitude_m, rtol=tol, atol=0)
    np.testing.assert_allclose(a.drive_frequency_hz, b.drive_frequency_hz, rtol=1e-13, atol=0)


def test_newton_equals_the_exact_stepping_with_noise(taken, monkeypatch):
    """Default noise, the same draws: the Newton pass's outputs equal the period-by-period stepping's to 1e-11 of
    full scale (its acceptance: the last Newton step below 1e-11 of the states and 1e-10 rad of the phase, the
    rest second order in it) across the start-up, a held rate, a rate step and a changing rate."""
    new = _emu()
    outs = [new.run(w) for w in _profile()]
    assert taken == [False, True, True, False]
    monkeypatch.setattr(lin, "MIN_PERIODS", 10**9)  # the exact stepping throughout
    ref = _emu()
    for w, a in zip(_profile(), outs, strict=True):
        _compare(a, ref.run(w), 1e-11)


def test_fallback_when_newton_does_not_converge(taken, monkeypatch):
    """One Newton step cannot meet the acceptance from the held-loops guess: every batch falls back and the
    outputs are the exact stepping's bit for bit."""
    monkeypatch.setattr(lin, "MAX_ITER", 1)
    a = [_emu().run(w) for w in _profile()[:2]]
    assert taken == [False, False]
    monkeypatch.setattr(lin, "MIN_PERIODS", 10**9)
    b = [_emu().run(w) for w in _profile()[:2]]
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x.rate_i_rad_s, y.rate_i_rad_s)


def test_newton_equals_carrier_noise_free(taken):
    """Noise-free, the carrier reference path with the same loops: 1e-9 of full scale (issue 18, item 5) through a
    held rate and a rate step that the Newton pass takes."""
    ws = [np.full((300, 1), 0.5), np.full((200, 1), 0.5), np.full((200, 1), 1.5)]
    new, ref = _emu(**QUIET), _emu(**QUIET, fidelity="carrier")
    for w in ws:
        _compare(new.run(w), ref.run(w), 1e-9)
    assert taken[1:] == [True, True]
