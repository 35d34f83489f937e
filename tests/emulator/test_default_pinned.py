"""The default device is bit for bit what it was before the real-device errors (issue 17, part B).

``data/default_pins.json`` holds values computed on the tree before any real-device error existed
(commit 0a38a3d; ``open_noisy_batch`` re-pinned at 7dc363b, whose noise-series truncation changed
the noise of a varying rate, and ``open_noisy_one_period`` at e63e69b): seven samples per output
(float hex, compared with ``==``) and each output's sum, for noise-free and noisy runs, open and
closed loop, batch and one-period calls, and the carrier reference path, plus a few figures. Every
new effect defaults to zero and must leave these exact: a change of any bit here means a default
code path changed.

Bits are a property of the machine as well as of the code: numpy's SIMD loops (AVX2 or AVX-512) and
OpenBLAS's kernel for the CPU round differently (the same tree gave rates 1e-13 of full scale apart
on two machines). So the file holds one set of pins per machine class, each with the class's
signature (:func:`signature`: numpy's widest SIMD extension and the OpenBLAS cores of numpy and scipy): on a
machine of a recorded class the outputs must be those bits; elsewhere they must agree with a set to
1e-9 of full scale (the mission's agreement between the integrators; machines measured 2e-12 apart),
and figures to 1e-12. The two open-loop noisy cases were regenerated when the noise bases got their
sign rule (``axis_maps.canonical_signs``; before it the realisation itself depended on LAPACK's
kernel), from the pin commits' code otherwise (which gave the tree's bits).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from gyro_sim.emulator import EmulatorConfig, GyroEmulator

SETS = json.loads((Path(__file__).parent / "data" / "default_pins.json").read_text())["sets"]
#: agreement with a set recorded on another machine class: of full scale (the case's largest rate), and of
#: each figure
TOL_FULL_SCALE, TOL_FIGURE = 1e-9, 1e-12


def signature() -> str:
    """This machine's class for the pins: numpy's widest SIMD extension in use and the OpenBLAS cores of numpy
    and scipy (``threadpoolctl``), e.g. ``"AVX2 / OpenBLAS Haswell"``."""
    import scipy.linalg  # noqa: F401  (loads scipy's OpenBLAS)
    import threadpoolctl
    from numpy._core._multiarray_umath import __cpu_features__ as feats

    simd = next((k for k in ("AVX512_SPR", "AVX512_ICL", "AVX512_SKX", "AVX512F", "AVX2", "SSE42", "ASIMD")
                 if feats.get(k)), "none")
    cores = [i.get("architecture") or "?" for i in threadpoolctl.threadpool_info()
             if i.get("internal_api") == "openblas"]
    return f"{simd} / OpenBLAS {' / '.join(dict.fromkeys(cores))}"  # the distinct cores, in load order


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


def _hexes(arr, idx):
    return [[float(v).hex() for v in arr[i]] for i in idx]


def _check(name, got):
    """The case's outputs against its pins: bit for bit if a set has these bits (and must, on a machine of a
    recorded class), else within :data:`TOL_FULL_SCALE` of the first set with the case."""
    arrs = {k: np.asarray(got[k] if isinstance(got, dict) else getattr(got, k)) for k in FIELDS}
    sets = [st for st in SETS if name in st["pins"]]
    exact = [st for st in sets if all(_hexes(arrs[k], st["pins"][name][k]["idx"]) == st["pins"][name][k]["vals"]
                                      and float(arrs[k].sum()).hex() == st["pins"][name][k]["sum"] for k in FIELDS)]
    if exact:
        return
    own = signature()
    assert not any(st["signature"] == own for st in sets), (name, f"not the bits recorded for this class ({own})")
    pin = sets[0]["pins"][name]
    fs = max(abs(float.fromhex(v)) for row in pin["rate_rad_s"]["vals"] for v in row)
    for k in FIELDS:
        want = np.array([[float.fromhex(v) for v in row] for row in pin[k]["vals"]])
        scale = fs if k != "drive_amplitude_m" else np.abs(want).max()
        have = arrs[k][pin[k]["idx"]]
        assert np.abs(have - want).max() <= TOL_FULL_SCALE * scale, (name, k, np.abs(have - want).max() / scale)
        assert abs(arrs[k].sum() - float.fromhex(pin[k]["sum"])) <= TOL_FULL_SCALE * scale * arrs[k].size, (name, k)


@pytest.mark.parametrize("name", sorted(CASES))
def test_default_outputs_are_bit_for_bit_unchanged(name):
    _check(name, CASES[name]())


def test_default_figures_are_bit_for_bit_unchanged():
    fig = GyroEmulator(EmulatorConfig.make(), seed=0).figures()
    got = {k: [float(v).hex() for v in np.atleast_1d(fig[k])] for k in SETS[0]["pins"]["figures"]}
    if any(got == st["pins"]["figures"] for st in SETS):
        return
    assert not any(st["signature"] == signature() for st in SETS), "not the figures' bits recorded for this class"
    for k, pin in SETS[0]["pins"]["figures"].items():
        want = np.array([float.fromhex(v) for v in pin])
        assert np.abs(np.atleast_1d(fig[k]) - want).max() <= TOL_FIGURE * np.abs(want).max(), k


def test_the_pins_tell_a_change_apart():
    """The check is not blind: one rate shifted by 1e-8 of full scale fails it (on a recorded class: the bits; on
    another: beyond the tolerance), and the recorded signature of this machine's class, if any, is this one."""
    got = CASES["open_quiet_batch"]()
    arrs = {k: np.array(getattr(got, k)) for k in FIELDS}
    _check("open_quiet_batch", arrs)
    arrs["rate_rad_s"][SETS[0]["pins"]["open_quiet_batch"]["rate_rad_s"]["idx"][0], 0] += 1e-8 * np.abs(
        arrs["rate_rad_s"]).max()
    with pytest.raises(AssertionError):
        _check("open_quiet_batch", arrs)
    assert isinstance(signature(), str) and " / OpenBLAS " in signature()
