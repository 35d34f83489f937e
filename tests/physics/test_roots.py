"""gyro_sim.physics.roots against scipy.optimize, its independent reference: bit for bit.

The physics on the path to the emulator's first sample finds its roots and the pull-in maximum with
these ports so that its start-up never imports scipy.optimize; they must return scipy's results
exactly (the pinned default outputs depend on them). The damping series' zeta table likewise.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import optimize, special

from gyro_sim.physics import damping
from gyro_sim.physics.roots import brentq, minimize_bounded

FUNCS = [lambda x: x**3 - 2 * x - 5, lambda x: math.cos(x) - x, lambda x: math.exp(x) - 10,
         lambda x: np.tanh(x - 0.3), lambda x: (x - 1.2345) ** 3, math.sin]


def _outcome(fn, *args, **kw):
    try:
        return float(fn(*args, **kw)).hex()
    except (ValueError, RuntimeError) as exc:
        return type(exc)


@pytest.mark.parametrize("k", range(len(FUNCS)))
def test_brentq_equals_scipy(k):
    f, rng = FUNCS[k], np.random.default_rng(k)
    for _ in range(60):
        a, b = rng.uniform(-5.0, 1.0), rng.uniform(1.5, 6.0)
        for kw in ({"xtol": 1e-15, "rtol": 1e-15, "maxiter": 200}, {}, {"maxiter": 5}):
            assert _outcome(brentq, f, a, b, **kw) == _outcome(optimize.brentq, f, a, b, **kw), (a, b, kw)


def test_minimize_bounded_equals_scipy():
    funcs = [lambda x: (x - 1.3) ** 2, lambda x: -math.sin(x), lambda x: math.cosh(x - 0.7) + 0.1 * x**3,
             lambda x: abs(x - 0.2) ** 1.5]
    rng = np.random.default_rng(3)
    for f in funcs:
        for _ in range(50):
            lo = np.float64(rng.uniform(-3.0, 0.5))
            hi, tol = lo + rng.uniform(0.1, 4.0), 10 ** rng.uniform(-14, -4)
            ref = optimize.minimize_scalar(f, bounds=(lo, hi), method="bounded", options={"xatol": tol}).x
            assert float(minimize_bounded(f, (lo, hi), xatol=tol)).hex() == float(ref).hex()


def test_zeta_table_equals_scipy():
    ref = special.zeta(4.0 + 2 * np.arange(10))
    assert np.array_equal(np.array(damping.ZETA_4_2J).view(np.int64), ref.view(np.int64))


def test_cli_anchor_q_default_is_the_physics_default():
    from gyro_sim.cli import physics as cli_physics

    assert cli_physics.DEFAULT_ANCHOR_Q == damping.DEFAULT_ANCHOR_Q
