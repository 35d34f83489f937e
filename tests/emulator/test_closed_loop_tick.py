"""The closed-loop drive's one-period kernel (:mod:`gyro_sim.emulator.closed_loop_tick`, issue 18 item 6) against
an independent check: the two-pass stepping's general path on the same draws, one period at a time."""
from __future__ import annotations

import math

import numpy as np
import pytest

import gyro_sim.emulator.closed_loop_tick as tick
from gyro_sim.emulator import EmulatorConfig, GyroEmulator
from gyro_sim.physics.params import DeviceParams

FS = math.radians(2000.0)
SKEW = DeviceParams(cross_section_skew_rad=math.radians(0.01))


def _streamed(n: int) -> np.ndarray:
    """A rate that changes every period (three incommensurate sines, 1 rad/s), ``(n, 1, 3)``."""
    t = np.arange(n)[:, None] / 400.0
    return np.sin(2 * np.pi * t * np.array([2.0, 3.0, 5.0]) * np.sqrt(2.0))[:, None, :]


@pytest.mark.parametrize("kw, settle, calls, share", [(dict(), 1200, 240, 0.95),
                                                      (dict(mode_matching="auto"), 2400, 400, 0.25)],
                         ids=["pll", "mode-matched"])
def test_one_period_kernel_equals_the_general_path(monkeypatch, kw, settle, calls, share):
    """One-period calls with the kernel and with the general path (the kernel refused), from the same seed: the
    same noise draws, so the outputs agree to the order of the sums and the readout's extra terms (below the
    series' truncation, module docstring): 1e-12 of full scale (measured 6e-14 to 7e-14 with noise and without).
    The kernel serves every period of the PLL drive (after the start-up's pull-in); the mode-matched device moves
    its tuning during these calls, 6 s in, and its pilot's two points rent exact maps for 128 one-period calls
    each before their series are bought (the general path: 146 of 400 served)."""
    def make():
        e = GyroEmulator(EmulatorConfig.make(n_axes=3, device=SKEW, drive_mode="closed_loop", **kw), seed=3)
        e.run(np.full((settle, 3), 0.5))
        return e

    ws = _streamed(calls)
    served = [0]
    real = tick.run_one_period

    def counted(*args):
        got = real(*args)
        served[0] += got is not None
        return got
    monkeypatch.setattr(tick, "run_one_period", counted)
    a = make()
    ya = [a.run(w) for w in ws]
    assert served[0] >= share * len(ws), served
    monkeypatch.setattr(tick, "run_one_period", lambda *args: None)
    b = make()
    yb = [b.run(w) for w in ws]
    for f in ("rate_i_rad_s", "quadrature_rad_s"):
        ga, gb = (np.concatenate([getattr(o, f) for o in y]) for y in (ya, yb))
        assert np.std(ga) > 0.05  # the noise is there
        assert np.max(np.abs(ga - gb)) < 1e-12 * FS, f
    np.testing.assert_allclose(np.concatenate([o.drive_amplitude_m for o in ya]),
                               np.concatenate([o.drive_amplitude_m for o in yb]), rtol=1e-12)
    np.testing.assert_array_equal(np.concatenate([o.locked for o in ya]), np.concatenate([o.locked for o in yb]))


def test_kernel_refuses_short_arrays_by_name():
    """The compiled kernel has no bounds checks: a short array is refused before it runs, by name."""
    a, n1, n2, nd, r, nn = 3, 2, 2, 8, 4, 2
    cols, rr, z = nd + r, 2 * nn + 2, np.zeros
    args = dict(n1=n1, n2=n2, t1n=1, t2n=2, om=z(a), prev=z(a), euler=z((a, 2, 2)), xs=z((a, 2)), cfxs=z((a, 2)),
                ex=z((a, nd - 6)), xi=z((a, r)), U=z((a, cols)), c6=z((a, n1 * n2 * 4, 6)),
                st=z((a, cols - 6, n1 * n2 * 4)), rdd=z((a, nd, 2 * n1 * n2 * rr)), rdn=z((a, r, 2 * 1 * 2 * rr)),
                w0=z(a), s=z((a, 4)), th=z(a), wl=np.ones(a), f0=z(a), pint=z(a), x=z((a, nn), dtype=complex),
                tail=z((a, nn + 1), dtype=complex), out_x=z(nn, dtype=complex), ar_t=z((nn, nn)),
                loop=np.ones((2, a)), par=np.array([1e-3, 1.0, 0.1, 0.1, 0.1]), bb=z((1, a), dtype=complex),
                th_end=z((1, a)), err_amp=z((1, 2, a)), locked=z((1, a), dtype=bool))
    tick.tick_kernel(**args)  # all extents right: runs
    for name, bad in (("st cols", z((a, cols - 7, n1 * n2 * 4))), ("tail cols", z((a, nn), dtype=complex)),
                      ("xi cols", z((a, r - 1))), ("c6 rows", z((a, n1 * n2 * 4 - 1, 6))),
                      ("rdn rows", z((a, r, 2 * 1 * 2 * rr - 1))), ("rdd cols", z((a, nd - 1, 2 * n1 * n2 * rr)))):
        with pytest.raises(ValueError, match=name):
            tick.tick_kernel(**dict(args, **{name.split()[0]: bad}))
    with pytest.raises(ValueError, match="rdd has"):
        tick.tick_kernel(**dict(args, rdd=z((a, nd, 2 * n1 * n2 * rr - 1))))
    with pytest.raises(ValueError, match="noise terms"):
        tick.tick_kernel(**dict(args, t2n=3, rdn=z((a, r, 2 * 1 * 3 * rr))))


def test_plan_keeps_one_stack_per_distinct_terms():
    """A streamed rate's keys (the axes' binary exponents of |Omega|) number dozens, their terms a few: the plan
    keeps one coefficient stack (~1.3 MB for 3 axes) per distinct terms, shared by the keys that have them (a
    stack per key held ~80 MB after 20 s of a streamed rate)."""
    e = GyroEmulator(EmulatorConfig.make(n_axes=3, device=SKEW, drive_mode="closed_loop"), seed=3)
    e.run(np.full((1200, 3), 0.5))
    for w in _streamed(1200):
        e.run(w)
    (plan,) = e._out_int._tick_plans.values()
    distinct = set(plan.keys.values())
    assert len(plan.keys) > 2 * len(distinct) and len(plan.stacks) == len(distinct) <= plan.MAX_STACKS
    got = [plan.at(k) for k in plan.keys]
    by_terms = {}
    for k, g in zip(plan.keys, got, strict=True):
        assert g[:4] == plan.keys[k]
        assert by_terms.setdefault(g[:4], g[6]) is g[6]  # one readout stack per terms


@pytest.mark.parametrize("nulling", ["off", "on"])
def test_pilot_toggle_equals_the_full_rebuild(monkeypatch, nulling):
    """The pilot's toggle (RealDevice.toggle: the other point's models and map functions alone) against the full
    rebuild at every toggle: the same outputs bit for bit (the points differ in their cross-stiffness only: the
    re-reference is zero, the force-per-volt ratio one, the sigmas and device terms equal) through a noisy batch,
    one-period calls at a streamed rate and a held one, and at an ambient 0.02 K off the built point (below the
    0.025 K tolerance: the drift force from the current point's models, whose coupling the pilot's sign sets;
    a toggle that leaves the emulator's models behind fails there). Every toggle is made this way (a move's
    window rebuilds in full)."""
    from gyro_sim.emulator.real_device import RealDevice

    skew = DeviceParams(cross_section_skew_rad=math.radians(0.01))
    k = np.arange(600)
    stream = 0.5 + 0.8 * np.sin(2 * np.pi * 2.8 * k / 400.0)
    made = []
    orig = RealDevice.toggle

    def run(fast):
        e = GyroEmulator(EmulatorConfig.make(n_axes=1, device=skew, drive_mode="closed_loop", mode_matching="auto",
                                             quadrature_nulling=nulling), seed=3)
        outs = [e.run(np.full((2400, 1), 0.5)).rate_rad_s]
        outs += [e.run(np.array([[x]])).rate_rad_s for x in stream]
        outs += [e.run(np.array([[0.3]])).quadrature_rad_s for _ in range(200)]
        outs += [e.run(np.array([[0.3]]), temperature_k=300.02).rate_rad_s for _ in range(100)]
        return np.concatenate([o.ravel() for o in outs]), e._loops.rebuilds

    def counted(self):
        made.append(orig(self))
        return made[-1]
    monkeypatch.setattr(RealDevice, "toggle", counted)
    fast, n_fast = run(True)
    monkeypatch.setattr(RealDevice, "toggle", lambda self: False)
    full, n_full = run(False)
    assert np.array_equal(fast, full) and n_fast == n_full
    assert all(made) and len(made) > 20
