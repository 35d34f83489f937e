"""The in-memory rate tables of gyro_sim.runs.profiles: the one source of the synthesiser's and the sweep's profiles."""
from __future__ import annotations

import math

import numpy as np
import pytest

from gyro_sim.analysis import sweep as sw
from gyro_sim.runs import profiles, synth


def _step_table_by_rows(fs, levels, dwell_s, n_axes=3, rest_s=0.0, axes=None, both_signs=True):
    """The rate table written out row block by row block (the definition)."""
    n_d = int(round(dwell_s * fs))
    rows = [np.zeros((int(round(rest_s * fs)), n_axes))]
    for ax in (range(n_axes) if axes is None else axes):
        for lv in levels:
            for sgn in ((1, -1) if both_signs else (1,)):
                r = np.zeros((n_d, n_axes))
                r[:, ax] = sgn * lv
                rows.append(r)
    return np.concatenate(rows)


@pytest.mark.parametrize("kw", [dict(), dict(n_axes=1, rest_s=0.5, both_signs=False), dict(axes=[2, 0], rest_s=0.33)])
def test_step_table_is_the_rate_table(kw):
    got = profiles.step_table(400.0, np.radians([20, 100]), 0.3, **kw)
    ref = _step_table_by_rows(400.0, np.radians([20, 100]), 0.3, **kw)
    assert got.dtype == ref.dtype and np.array_equal(got, ref)


def test_synth_uses_the_profiles():
    assert synth.step_table is profiles.step_table and synth.chirp is profiles.chirp


def test_level_table_layout_matches_its_segments_and_length():
    fs, levels = 250.0, profiles.table_levels(math.radians(900.0), 3)
    assert np.allclose(levels, math.radians(900.0) * np.array([1, 2, 3]) / 3)
    w = profiles.level_table(fs, levels, 0.15, n_axes=2, rest_s=0.1, tail_s=2.0)
    assert w.shape == (profiles.level_table_steps(fs, 3, 0.15, 0.1, 2.0), 2)
    segs = profiles.level_table_segments(fs, levels, 0.15, rest_s=0.1)
    assert [(lv, sgn) for _, _, lv, sgn in segs] == [(lv, sgn) for lv in levels for sgn in (1, -1)]
    assert not w[:segs[0][0]].any() and not w[segs[-1][1]:].any()  # rest before, tail after
    for start, stop, lv, sgn in segs:
        assert stop - start == round(0.15 * fs) and np.all(w[start:stop] == sgn * lv)


def test_sweep_profile_comes_from_the_level_table():
    s = sw.SweepSettings(n_axes=1, rate_max_rad_s=math.radians(900.0), n_levels=3, dwell_s=0.15, rest_s=0.1,
                         noise_s=2.0, base={"output_rate_hz": 250.0})
    w = s.profile()
    assert np.array_equal(w, profiles.level_table(250.0, s.levels_rad_s, 0.15, 1, 0.1, 2.0))
    assert len(w) == s.profile_steps() == 25 + 6 * 38 + 500


def test_piecewise_constant_holds_each_segment():
    w = profiles.piecewise_constant(400.0, [(0.5, 0.0), (0.3, 1.0), (0.3, 0.0)], n_axes=1)
    assert w.shape == (200 + 120 + 120, 1) and w.sum() == 120.0
