"""The default device is bit for bit what it was before the real-device errors (issue 17, part B).

``data/default_pins.json`` holds values computed on the tree before any real-device error existed
(commit 0a38a3d; ``open_noisy_batch`` re-pinned at 7dc363b, whose noise-series truncation changed
the noise of a varying rate, with the real-device code checked to give the same bits): seven samples
per output (float hex, compared with ``==``) and each output's sum, for noise-free and noisy runs,
open and closed loop, batch and one-period calls, and the carrier reference path, plus a few
figures. Every new effect defaults to zero and must leave these exact: a change of any bit here
means a default code path changed.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from gyro_sim.emulator import EmulatorConfig, GyroEmulator

PINS = json.loads((Path(__file__).parent / "data" / "default_pins.json").read_text())
QUIET = dict(thermomechanical_noise=False, pickoff_noise_f_rthz=0.0)
FIELDS = ("rate_rad_s", "rate_i_rad_s", "quadrature_rad_s", "drive_amplitude_m")


def _profile(n):
    t = np.arange(n) / 400.0
    return np.stack([np.where(t > 0.3, 1.0, 0.0) + 2.0 * np.sin(2 * np.pi * 3 * t),
                     -0.7 + 0.2 * np.cos(2 * np.pi * 11 * t), 5.0 * np.floor(4 * t)], 1)


def _one_period_run(n):
    emu = GyroEmulator(EmulatorConfig.make(), seed=9)
    w = _profile(600)
    outs = [emu.run(w[k:k + 1]) for k in range(n)]
    return {k: np.concatenate([getattr(o, k) for o in outs]) for k in FIELDS}


CASES = {
    "open_quiet_batch": lambda: GyroEmulator(EmulatorConfig.make(**QUIET), seed=1).run(_profile(600)),
    "open_noisy_batch": lambda: GyroEmulator(EmulatorConfig.make(), seed=7).run(_profile(600)),
    "open_noisy_one_period": lambda: _one_period_run(200),
    "closed_noisy_batch": lambda: GyroEmulator(EmulatorConfig.make(drive_mode="closed_loop"), seed=3).run(
        _profile(600)[:300]),
    "carrier_noisy": lambda: GyroEmulator(EmulatorConfig.make(fidelity="carrier"), seed=4).run(_profile(600)[:200]),
    "carrier_closed_quiet": lambda: GyroEmulator(
        EmulatorConfig.make(fidelity="carrier", drive_mode="closed_loop", **QUIET), seed=4).run(_profile(600)[:120]),
}


def _check(name, got):
    for k in FIELDS:
        arr = np.asarray(got[k] if isinstance(got, dict) else getattr(got, k))
        pin = PINS[name][k]
        vals = [[float(v).hex() for v in arr[i]] for i in pin["idx"]]
        assert vals == pin["vals"], (name, k)
        assert float(arr.sum()).hex() == pin["sum"], (name, k)


@pytest.mark.parametrize("name", sorted(CASES))
def test_default_outputs_are_bit_for_bit_unchanged(name):
    _check(name, CASES[name]())


def test_default_figures_are_bit_for_bit_unchanged():
    fig = GyroEmulator(EmulatorConfig.make(), seed=0).figures()
    for k, pin in PINS["figures"].items():
        assert [float(v).hex() for v in np.atleast_1d(fig[k])] == pin, k
