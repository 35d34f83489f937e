"""Sweep seeds: each case's stream from the pair (sweep seed, case index), never shared between sweeps.

The old scheme ``SeedSequence(seed + case)`` made case 1 of seed 1 the very stream of case 0 of
seed 2; numpy's parallel-stream guidance is a spawn key per case. Checked on the streams
themselves (their generated state), on ``sweep_meta.json``, and on ``--resume`` of a directory
written with the old scheme (refused, saying why).
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from gyro_sim.analysis import sweep as sw
from gyro_sim.analysis.sweep_store import CSV_NAME, META_NAME, SweepStore
from gyro_sim.validation import UserError

SETTINGS = sw.SweepSettings(n_axes=1, n_levels=1, dwell_s=0.1, noise_s=0.3)
CASES = [{"quality_factor": q} for q in (100.0, 150.0, 200.0)]


def test_no_two_cases_of_two_sweeps_share_a_stream():
    seeds, n = (0, 1, 2, 3, 7, 12345), 64
    states = {}
    for s in seeds:
        for i in range(n):
            key = tuple(sw.case_seed(s, i).generate_state(4))
            assert key not in states, ((s, i), states.get(key))
            states[key] = (s, i)
    assert len(states) == len(seeds) * n
    # the check has power: the old scheme collides exactly where the issue says
    old = np.random.SeedSequence(1 + 1).generate_state(4), np.random.SeedSequence(2 + 0).generate_state(4)
    assert np.array_equal(*old)


def test_the_seeding_scheme_is_recorded_and_an_old_sweep_is_not_resumed(tmp_path):
    store = SweepStore.open(tmp_path, CASES, ["quality_factor"], SETTINGS)
    store.close()
    meta = json.loads((tmp_path / META_NAME).read_text())
    assert meta["seeding"] == sw.SEEDING == "SeedSequence(seed, spawn_key=(case,))"
    del meta["seeding"]  # what an earlier version wrote
    (tmp_path / META_NAME).write_text(json.dumps(meta))
    assert (tmp_path / CSV_NAME).exists()
    with pytest.raises(UserError, match="old seeding scheme"):
        SweepStore.open(tmp_path, CASES, ["quality_factor"], SETTINGS, resume=True)
