"""Truth: the compiled state pass of the closed-loop drive (:mod:`gyro_sim.emulator.drive_kernel`) against the
same function interpreted (``py_func``, plain Python floats) and against the loop rules written out by hand for
one period (the carrier path's rules, :mod:`gyro_sim.emulator.closed_loop`)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from gyro_sim.emulator.drive_kernel import _state_block, check_batch, drive_loops, state_block


def _case(held: bool, n: int = 40, a: int = 3, n1: int = 3, n2: int = 4, seed: int = 0):
    rng = np.random.default_rng(seed)
    nz = n2 if held else n1 * n2
    omega = np.full((n, a), 0.5) if held else rng.normal(0.0, 1.0, (n, a))
    prev = np.concatenate([np.full((1, a), 0.4), omega[:-1]])
    kick = np.any(omega != prev, axis=1)
    args = dict(
        euler=rng.normal(0, 1e-3, (a, 2, 2)), xs=rng.normal(0, 1e-9, (a, 2)),
        c6=rng.normal(0, 0.3, (2, a, nz * 4, 6)) / nz, pre=rng.normal(0, 1e-9, (a, n, nz * 4)),
        w0=np.full((2, a), 1.0e5), b_lo=np.full((2, a), 1.0e5 - 50.0), b_hi=np.full((2, a), 1.0e5 + 50.0),
        fast_ok=np.ones(n, dtype=bool), pt=(np.arange(n) // 8 % 2).astype(np.intp))  # two points, alternating
    state = dict(s=rng.normal(0, 1e-6, (a, 4)), th=rng.uniform(0, 6, a), wl=1.0e5 + rng.normal(0, 1.0, a),
                 f0=np.full(a, 1e-7), pint=np.zeros(a))
    out = dict(U=np.zeros((n, a, 9)), Z=np.zeros((n, a, n1 * n2)), th0=np.zeros((n, a)), w_used=np.zeros((n, a)),
               s_end=np.zeros((n, a, 4)), th_end=np.zeros((n, a)), err_amp=np.zeros((n, 2, a)))
    loop = (1.0 / 400.0, np.full(a, 1.0e5), np.full(a, 50.0), 1e-6, 0.05)
    return n, held, n1, n2, omega, prev, kick, args, state, out, loop


def _run(fn, case, k_from=0, k_to=None):
    n, held, n1, n2, omega, prev, kick, args, state, out, loop = case
    st = {k: v.copy() for k, v in state.items()}
    ou = {k: v.copy() for k, v in out.items()}
    stop = fn(k_from, n if k_to is None else k_to, 0, held, n1, n2, omega, prev, kick, args["euler"], args["xs"],
              args["c6"], args["pre"], args["w0"], args["b_lo"], args["b_hi"], args["fast_ok"], args["pt"],
              ou["U"], ou["Z"], ou["th0"], ou["w_used"], ou["s_end"], st["s"], st["th"], st["wl"], st["f0"],
              st["pint"], ou["th_end"], ou["err_amp"], *loop)
    return stop, st, ou


@pytest.mark.parametrize("held", [True, False])
def test_compiled_state_pass_equals_the_interpreted_one(held):
    """Every output and the carried state agree to rounding (1e-12 relative: the same sums, LLVM may contract
    them into fused multiply-adds): compiling does not change the arithmetic. The rules themselves are
    checked by hand below."""
    case = _case(held)
    k1, s1, o1 = _run(state_block, case)
    k2, s2, o2 = _run(_state_block.py_func, case)
    assert k1 == k2 == case[0]
    for d1, d2 in ((s1, s2), (o1, o2)):
        for key in d1:
            np.testing.assert_allclose(d1[key], d2[key], rtol=1e-12, atol=1e-12 * (np.abs(d2[key]).max() + 1e-300),
                                       err_msg=key)
    assert np.ptp(o1["w_used"]) > 0 and np.all(np.abs(o1["s_end"]) > 0)  # the loops and the state moved


def test_state_pass_stops_at_the_first_period_out_of_reach():
    """A period flagged out of the series' reach, or an NCO frequency outside the bound, ends the kernel there,
    before that period's Euler kick or state change (the caller runs it with its full map)."""
    case = _case(False)
    case[7]["fast_ok"][17] = False
    k, st, ou = _run(state_block, case)
    assert k == 17 and np.all(ou["s_end"][17:] == 0) and np.all(ou["s_end"][16] != 0)
    np.testing.assert_array_equal(st["s"], ou["s_end"][16])
    case = _case(True)
    case[7]["b_hi"][0, 1] = case[8]["wl"][1] - 1e-9  # axis 1 starts beyond its bound
    k, st, ou = _run(state_block, case)
    assert k == 0 and np.array_equal(st["s"], case[8]["s"])


def test_state_pass_refuses_short_arrays_by_name():
    """The compiled kernel has no bounds checks; its wrapper checks every extent it indexes (a short ``Z`` would
    otherwise be written past its end)."""
    case = list(_case(True))
    case[7] = dict(case[7], c6=case[7]["c6"][:, :, :4])  # one term's rows
    with pytest.raises(ValueError, match="c6 rows"):
        _run(state_block, tuple(case))
    case = list(_case(False))
    case[7] = dict(case[7], pt=np.full(case[0], 2, dtype=np.intp))  # a third point that is not there
    with pytest.raises(ValueError, match="point index"):
        _run(state_block, tuple(case))
    c = _case(True)
    n, held, n1, n2, omega, prev, kick, args, st, ou, loop = c
    with pytest.raises(ValueError, match="Z terms"):
        check_batch(n1, n2, omega, prev, kick, args["euler"], args["xs"], ou["U"], ou["Z"][:, :, :n2], ou["th0"],
                    ou["w_used"], ou["s_end"], st["s"], st["th"], st["wl"], st["f0"], st["pint"], ou["th_end"],
                    ou["err_amp"], loop[1], loop[2], args["fast_ok"], args["pt"])


def test_drive_loop_rules_by_hand():
    """One period's PLL and AGC against the rules of the closed_loop module docstring, written out in numpy
    (checked to fail with the sign of the integral action flipped)."""
    rng = np.random.default_rng(3)
    a, T, target, agc = 3, 1.0 / 400.0, 1e-6, 0.05
    s = rng.normal(0, 1e-6, (a, 4))
    th, wl, f0, pint = rng.uniform(0, 6, a), 1e5 + rng.normal(0, 1, a), np.full(a, 2e-7), rng.normal(0, 1e-3, a)
    w_start, k_pll = np.full(a, 1e5), np.full(a, 40.0)
    th_end, err_amp = np.zeros((1, a)), np.zeros((1, 2, a))
    t = np.mod(th + wl * T, 2 * math.pi)
    env = (s[:, 0] - 1j * s[:, 2] / wl) * np.exp(-1j * t)
    e, amp = np.angle(1j * env), np.abs(env)
    want_w = w_start + k_pll * (pint + e * T)
    want_f0 = np.maximum(f0 * (1 + agc * (target - amp) / target), 0.0)
    drive_loops(0, s, th, wl, f0, pint, th_end, err_amp, T, w_start, k_pll, target, agc)
    np.testing.assert_allclose(th, t, rtol=1e-14)
    np.testing.assert_allclose(wl, want_w, rtol=1e-14)
    np.testing.assert_allclose(f0, want_f0, rtol=1e-14)
    np.testing.assert_allclose(err_amp[0], [e, amp], rtol=1e-13)
