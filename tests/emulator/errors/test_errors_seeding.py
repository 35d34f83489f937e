"""Tests of gyro_sim.emulator.errors.seeding: one reproducible stream per name."""
from __future__ import annotations

import numpy as np
import pytest

from gyro_sim.emulator.errors.seeding import spawn_generators


def test_spawn_generators_is_keyed_by_name():
    a = spawn_generators(123, ["white", "bias_instability"])
    b = spawn_generators(np.random.SeedSequence(123), ["rate_random_walk", "bias_instability", "white"])
    xa, xb = a["white"].standard_normal(1000), b["white"].standard_normal(1000)
    assert np.array_equal(xa, xb)
    y = b["bias_instability"].standard_normal(1000)
    assert abs(np.corrcoef(xa, y)[0, 1]) < 4 / np.sqrt(1000)
    # distinct from the ordinary spawned children and from the root stream
    child = np.random.default_rng(np.random.SeedSequence(123).spawn(1)[0]).standard_normal(1000)
    root = np.random.default_rng(123).standard_normal(1000)
    assert not np.array_equal(xa, child) and not np.array_equal(xa, root)
    with pytest.raises(TypeError):
        spawn_generators(np.random.default_rng(0), ["white"])
    with pytest.raises(TypeError, match="not a str"):
        spawn_generators(0, [1])
