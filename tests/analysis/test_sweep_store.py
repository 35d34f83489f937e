"""The sweep's incremental results.csv: bit-exact round trip, torn lines, resume checks (no emulator runs)."""
from __future__ import annotations

import math

import pytest

from gyro_sim.analysis import sweep as sw
from gyro_sim.analysis.sweep_store import CSV_NAME, SweepStore, csv_columns, read_csv
from gyro_sim.validation import UserError

SETTINGS = sw.SweepSettings(n_axes=1, n_levels=1, dwell_s=0.1, noise_s=0.3)
CASES = [{"quality_factor": q, "v_ac_v": v} for q in (100.0, 1 / 3) for v in (0.1, 0.2)]
PARAMS = ["quality_factor", "v_ac_v"]


def _row(i: int, ok: bool = True) -> sw.CaseResult:
    if not ok:
        return sw.CaseResult(i, dict(CASES[i]), error="ValueError: refused, with a comma\nand a newline",
                             wall_s=0.25)
    pts = [{"axis": "x", "rate_rad_s": 0.1 * (i + 1), "ratio_emulated": math.pi / 7 * (i + 1),
            "within_tolerance": True, "noise_rel_sigma": float("nan")}]
    return sw.CaseResult(i, dict(CASES[i]), ok=True, wall_s=0.5, scale_factor=1 + 1e-16 * i + 1 / 3,
                         sensitivity_per_rad_s=2.0 ** -40, bandwidth_hz=None, v_ac_v=0.123456789012345678,
                         fig3_max_rel_dev=5e-324, fig3_all_within_tolerance=False, fig3_points=pts)


def test_csv_round_trip_is_bit_exact(tmp_path):
    store = SweepStore.open(tmp_path, CASES, PARAMS, SETTINGS)
    rows = [_row(0), _row(1, ok=False), _row(2)]
    store.append(rows[2:])
    store.append(rows[:2])
    back = store.rows()
    assert [r.case for r in back] == [0, 1, 2]  # read back in case order, whatever the completion order
    for a, b in zip(rows, back, strict=True):
        for f in sw.CaseResult.__dataclass_fields__:
            if f != "fig3_points":
                assert getattr(a, f) == getattr(b, f), f
        assert repr(a.fig3_points) == repr(b.fig3_points)  # NaN too
    # a parameter named like a metric column keeps its own column
    assert "param:v_ac_v" in csv_columns(PARAMS) and "v_ac_v" in csv_columns(PARAMS)
    assert back[0].params["v_ac_v"] == 0.1 and back[0].v_ac_v == 0.123456789012345678


def test_resume_drops_a_torn_line_and_skips_done_cases(tmp_path):
    store = SweepStore.open(tmp_path, CASES, PARAMS, SETTINGS)
    store.append([_row(2), _row(0)])
    store.close()
    with open(tmp_path / CSV_NAME, "a") as fh:
        fh.write("3,0.333,0.2,True,1.0")  # the process died mid-line
    assert len(read_csv(tmp_path / CSV_NAME, PARAMS)[0]) == 2
    again = SweepStore.open(tmp_path, CASES, PARAMS, SETTINGS, resume=True)
    assert sorted(again.done) == [0, 2] and again.missing() == [1, 3]
    assert read_csv(tmp_path / CSV_NAME, PARAMS)[1] == 0  # rewritten without the torn line
    again.append([_row(1), _row(3), _row(1)])  # a case delivered twice keeps its first row
    assert [r.case for r in again.rows()] == [0, 1, 2, 3]


def test_resume_refuses_another_sweep_and_a_new_sweep_refuses_an_unfinished_one(tmp_path):
    store = SweepStore.open(tmp_path, CASES, PARAMS, SETTINGS)
    store.append([_row(0)])
    store.close()
    with pytest.raises(UserError, match="unfinished sweep .1 of 4 cases.*--resume"):
        SweepStore.open(tmp_path, CASES, PARAMS, SETTINGS)
    other = [dict(c, quality_factor=c["quality_factor"] * 2) for c in CASES]
    with pytest.raises(UserError, match="another sweep .different case parameters"):
        SweepStore.open(tmp_path, other, PARAMS, SETTINGS, resume=True)
    with pytest.raises(UserError, match="another sweep .different settings"):
        SweepStore.open(tmp_path, CASES, PARAMS, sw.SweepSettings(n_axes=1, seed=2), resume=True)
    # a finished sweep's directory may be reused by a new sweep (as before)
    done = SweepStore.open(tmp_path, CASES, PARAMS, SETTINGS, resume=True)
    done.append([_row(1), _row(2), _row(3)])
    fresh = SweepStore.open(tmp_path, other, PARAMS, SETTINGS)
    assert fresh.done == {} and fresh.rows() == []


def test_resume_of_a_csv_without_its_meta_is_refused(tmp_path):
    (tmp_path / CSV_NAME).write_text("case,quality_factor\n0,1.0\n")
    with pytest.raises(UserError, match="not a resumable sweep"):
        SweepStore.open(tmp_path, CASES, PARAMS, SETTINGS, resume=True)
