"""A choice field (``sense_mode``, issue 18) is swept like any other parameter: values by name, ranked as
the index of its level (two levels: a dummy variable)."""
from __future__ import annotations

import pytest

from gyro_sim.analysis.sweep import CaseResult, parse_param, rank_parameters, sample_cases


def test_choice_values_are_kept_by_name_in_every_sampling():
    specs = [parse_param("sense_mode=open_loop,force_rebalance"), parse_param("q=200,10000")]
    cases = sample_cases(specs)
    assert [c["sense_mode"] for c in cases] == ["open_loop"] * 2 + ["force_rebalance"] * 2
    assert {c["quality_factor"] for c in cases} == {200.0, 10000.0}
    for method in ("random", "sobol"):
        got = {c["sense_mode"] for c in sample_cases(specs, method, n=16, seed=1)}
        assert got == {"open_loop", "force_rebalance"}


def test_a_choice_is_ranked_as_a_dummy_variable():
    rows = [CaseResult(k, {"sense_mode": m, "quality_factor": q}, ok=True, bandwidth_hz=bw)
            for k, (m, q, bw) in enumerate([("open_loop", 200.0, 46.0), ("open_loop", 1e4, 13.0),
                                            ("force_rebalance", 200.0, 20.0), ("force_rebalance", 1e4, 20.0)])]
    rk = rank_parameters(rows, ["sense_mode", "quality_factor"], metrics=("bandwidth_hz",))["bandwidth_hz"]
    assert {p["param"] for p in rk["params"]} == {"sense_mode", "quality_factor"}
    assert next(p for p in rk["params"] if p["param"] == "sense_mode")["log_regressor"] is False
    assert rk["r2"] == pytest.approx(rk["r2"])  # finite
