"""`gyro-sim demo` through the node, then `gyro-sim analyze` on its recording: the loop `make run` shows.

The node's device is the ideal Table-1 device: scale factor 1, bias 0, no nonlinearity, asymmetry or
cross-coupling, its ARW ``figures.arw_physical_rad_s_rthz`` of the recording's metadata. The checks are
made at a family-wise level: the nine intervals (scale factor, bias, ARW on three axes) are widened from
their 95 % to the ``1 - 0.001 / 9`` level with the report's own standard errors and degrees of freedom,
so that a correct analysis fails this test with probability <= 0.1 % (nine 95 % intervals would all
hold in only 63 % of runs). The report's noise floors are already family-wise (0.1 % for the table).
"""
from __future__ import annotations

import json
import math

import pytest
from scipy import stats

from gyro_sim.cli.app import main

pytestmark = pytest.mark.ros

FAMILY_ALPHA = 1e-3
N_CHECKS = 9


def test_demo_recording_is_analysed_correctly(ros, tmp_path, capsys):
    out = tmp_path / "rec"
    r = ros.run_cli("demo", "--out-dir", out, timeout=180)
    assert r.returncode == 0, r.stdout + r.stderr
    (mcap,) = out.glob("*.mcap")
    assert main(["analyze", str(mcap), "--out", str(tmp_path / "an"), "--summary"]) == 0
    printed = capsys.readouterr().out
    res = json.loads((tmp_path / "an" / "report.json").read_text())

    seg = res["segments"]  # settled means settled: the device's 2 % time from the recorded transfer
    assert 0.03 < seg["device_settling_time_s"] <= seg["settle_s"], seg
    assert "device 2 % settling time" in seg["settle_rule"] or "step-ensemble" in seg["settle_rule"]
    assert seg["count"] >= 5 and seg["excluded"]["transient"]["count"] > 100  # the streamed sine's holds

    a = FAMILY_ALPHA / N_CHECKS
    arw_truth = res["metadata"]["figures"]["arw_physical_rad_s_rthz"]
    for i, ax in enumerate("xyz"):
        f, nm = res["scale_factor"][ax], res["noise_model"][ax]
        q = stats.t.ppf(1 - a / 2, f["ci_dof"])
        assert abs(f["scale_factor"] - 1.0) <= q * f["scale_factor_se"], (ax, f["scale_factor"], f["scale_factor_se"])
        assert abs(f["bias_rad_s"]) <= q * f["bias_se_rad_s"], (ax, f["bias_rad_s"], f["bias_se_rad_s"])
        lo = nm["arw_rad_s_rthz"] * math.sqrt(nm["dof"] / stats.chi2.ppf(1 - a / 2, nm["dof"]))
        hi = nm["arw_rad_s_rthz"] * math.sqrt(nm["dof"] / stats.chi2.ppf(a / 2, nm["dof"]))
        assert lo <= arw_truth[i] <= hi, (ax, lo, arw_truth[i], hi)
        # nonlinearity, asymmetry and cross-axis: not resolved, i.e. within their noise floors
        assert f["nonlinearity_floor_pct_fs"] is not None and not f["nonlinearity_resolved"], f
        assert f["nonlinearity_pct_fs"] <= f["nonlinearity_floor_pct_fs"]
        assert f["asymmetry_floor_pct"] is not None and not f["asymmetry_resolved"], f
        assert abs(f["asymmetry_pct"]) <= f["asymmetry_floor_pct"]
        for k, v in f["cross_axis"].items():
            if v is not None:
                assert not f["cross_axis_resolved"][k] and abs(v) <= f["cross_axis_floor"][k], (ax, k, f)

    # what `make run` prints after the demo: the scale-factor table, the ARW, where the plots are
    assert "| x | " in printed and "| z | " in printed and "not resolved (noise floor" in printed
    assert "Angle random walk" in printed and "Plots in" in printed and "scale_factor.png" in printed
