"""gyro_sim.emulator.dsp against scipy.signal / scipy.special, its independent reference: bit for bit.

The emulator designs its readout filters and computes its figures with these ports so that its
start-up never imports scipy.signal (about 0.5-2 s); they must equal scipy's results exactly, or
the pinned default outputs (test_default_pinned.py) would move.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy import signal, special

from gyro_sim.emulator import dsp


def same_bits(a, b) -> bool:
    a, b = np.ascontiguousarray(a), np.ascontiguousarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and np.array_equal(a.view(np.uint8), b.view(np.uint8))


@pytest.mark.filterwarnings("ignore:Badly conditioned")  # both warn alike for the lowest cut-offs
@pytest.mark.parametrize("order", range(1, 9))
def test_butterworth_digital_sos_and_sections(order):
    for fs in (800.0, 3200.0, 8000.0, 12800.0, 44100.0):
        for frac in (0.001, 0.02, 0.0625, 0.2, 0.3, 0.49):
            ref = signal.butter(order, frac * fs, btype="low", output="sos", fs=fs)
            got = dsp.butter_sos(order, frac * fs, fs)
            assert same_bits(ref, got), (order, fs, frac)
            for sec in ref:
                assert all(same_bits(r, g) for r, g in zip(signal.tf2ss(sec[:3], sec[3:]),
                                                           dsp.tf2ss(sec[:3], sec[3:]), strict=True))


@pytest.mark.parametrize("order", range(1, 9))
def test_butterworth_analog_and_freqs(order):
    w = 2 * np.pi * np.linspace(0.0, 500.0, 77)
    for wc in (10.0, 2 * np.pi * 100.0, 2 * np.pi * 123.4, 1e4):
        ref = signal.butter(order, wc, analog=True)
        got = dsp.butter_analog_ba(order, wc)
        assert all(same_bits(r, g) for r, g in zip(ref, got, strict=True))
        assert same_bits(signal.freqs(*ref, w)[1], dsp.freqs(*got, w))


def test_kaiser_fir_and_freqz():
    f = np.linspace(0.0, 2000.0, 33)
    for numtaps in (1, 2, 3, 31, 64, 96, 160, 384):
        for fs in (1e5, 409600.0):
            for cf in (0.01, 0.0625, 0.3):
                ref = signal.firwin(numtaps, cf * fs, window=("kaiser", 8.0), fs=fs)
                assert same_bits(ref, dsp.firwin_kaiser(numtaps, cf * fs, 8.0, fs)), (numtaps, fs, cf)
                assert same_bits(signal.freqz(ref, worN=f, fs=fs)[1], dsp.freqz(ref, f, fs))


def test_i0():
    rng = np.random.default_rng(0)
    x = np.concatenate([np.linspace(0.0, 40.0, 20001), rng.uniform(0.0, 700.0, 5000), -rng.uniform(0, 20, 100),
                        [8.0, np.nextafter(8.0, 9.0)]])
    assert same_bits(special.i0(x), dsp.i0(x))


@pytest.mark.parametrize("order", [1, 2, 3])
def test_lfilter_real_recursion(order, monkeypatch):
    """The numpy recursion equals scipy's C loop (zi given, along either axis, with and without a numerator)."""
    monkeypatch.setattr(dsp, "_recurred", 0)
    monkeypatch.delitem(__import__("sys").modules, "scipy.signal", raising=False)  # the numpy path
    rng = np.random.default_rng(order)
    for trial in range(40):
        den = np.concatenate([[1.0 if trial % 5 else 2.0], rng.normal(size=order) * 0.5])
        num = [rng.normal()] if trial % 2 else [1.0]
        axis = trial % 2
        shape = (int(rng.integers(1, 70)), 3) if axis == 0 else (3, int(rng.integers(1, 70)))
        x = rng.normal(size=shape)
        zi = rng.normal(size=(order, 3) if axis == 0 else (3, order))
        before = dsp._recurred
        got = dsp.lfilter(num, den, x, axis=axis, zi=zi)
        assert dsp._recurred == before + shape[axis]  # it did recur here
        ref = signal.lfilter(num, den, x, axis=axis, zi=zi)
        assert same_bits(ref[0], got[0]) and same_bits(ref[1], got[1]), (order, trial)


def test_lfilter_hands_long_and_complex_runs_to_scipy(monkeypatch):
    monkeypatch.delitem(__import__("sys").modules, "scipy.signal", raising=False)
    monkeypatch.setattr(dsp, "_recurred", 10 * dsp.RECUR_BUDGET)  # a long-running process
    x = np.arange(10.0)
    y, _ = dsp.lfilter([1.0], [1.0, -0.5], x, zi=[0.0])
    assert dsp._recurred == 10 * dsp.RECUR_BUDGET + 10  # the rule is per call: a short call still recurs
    assert same_bits(y, signal.lfilter([1.0], [1.0, -0.5], x, zi=[0.0])[0])
    x = np.arange(dsp.RECUR_BUDGET + 1.0)
    y, _ = dsp.lfilter([1.0], [1.0, -0.5], x, zi=[0.0])
    assert dsp._recurred == 10 * dsp.RECUR_BUDGET + 10  # longer than the budget: scipy's loop
    assert same_bits(y, signal.lfilter([1.0], [1.0, -0.5], x, zi=[0.0])[0])
    yc, _ = dsp.lfilter([1.0], [1.0, -0.5 + 0.1j], x, zi=[0.0j])
    assert same_bits(yc, signal.lfilter([1.0], [1.0, -0.5 + 0.1j], x, zi=[0.0j])[0])


def test_a_batch_longer_than_the_budget_is_a_batch_run(monkeypatch):
    """``GyroEmulator.run`` of more than :data:`RECUR_BUDGET` periods takes scipy's C loop (a batch run: the closed
    loops' windows would each stay under the budget and recur in numpy throughout); the node's calls never do."""
    from gyro_sim.emulator import EmulatorConfig, GyroEmulator

    calls = []
    monkeypatch.setattr(dsp, "batch_run", lambda: calls.append(1))
    emu = GyroEmulator(EmulatorConfig.make(n_axes=1, thermomechanical_noise=False, pickoff_noise_f_rthz=0.0), seed=1)
    emu.run(np.zeros((dsp.RECUR_BUDGET, 1)))
    emu.run(np.zeros(1))
    assert calls == []
    emu.run(np.zeros((dsp.RECUR_BUDGET + 1, 1)))
    assert calls == [1]
