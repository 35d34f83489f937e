"""`gyro-sim sweep`: Q scaling of the sensitivity, Fig. 3 points vs the frequency-domain map, ranking, CLI."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from gyro_sim.analysis import sweep as sw
from gyro_sim.analysis.sweep_exec import run_sweep
from gyro_sim.cli.app import main
from gyro_sim.validation import UserError

QUIET = {"thermomechanical_noise": False, "pickoff_noise_f_rthz": 0.0, "angle_random_walk_rad_s_rthz": 1e-4}
SETTINGS = sw.SweepSettings(n_axes=1, rate_max_rad_s=math.radians(900.0), n_levels=3, dwell_s=0.25, rest_s=0.1,
                            noise_s=4.0, base=QUIET)


@pytest.fixture(scope="module")
def q_rows():
    return run_sweep([{"quality_factor": q} for q in (100.0, 200.0, 400.0)], SETTINGS, jobs=1, progress=None)


def test_matched_mode_sensitivity_scales_with_q(q_rows):
    """Near-matched modes (split 8.5 Hz, sense half-bandwidth >= 43 Hz): sense/drive per rad/s ~ Q.

    Against the matched-mode formula 2 gamma Q / w within 3 % (the residual split detunes Q = 400 by 2 %), and
    against the frequency-domain map at the operating point within FIG3_TOLERANCE.
    """
    assert all(r.ok for r in q_rows)
    qsc = sw.q_scaling(q_rows, ["quality_factor"])
    meas = np.array(qsc["sensitivity_emulated"])
    assert np.allclose(meas / np.array(qsc["sensitivity_matched_formula"]), 1.0, rtol=0.03)
    assert np.allclose(meas / np.array(qsc["sensitivity_predicted"]), 1.0, rtol=sw.FIG3_TOLERANCE)
    assert meas[1] / meas[0] == pytest.approx(2.0, rel=0.02)
    assert meas[2] / meas[0] == pytest.approx(4.0, rel=0.03)
    assert qsc["log_slope_emulated"] == pytest.approx(1.0, abs=0.02)


def test_fig3_points_agree_with_frequency_domain_map(q_rows):
    pts = [p for r in q_rows for p in r.fig3_points]
    assert len(pts) == 9
    for p in pts:
        assert p["ratio_emulated"] == pytest.approx(p["ratio_predicted"], rel=sw.FIG3_TOLERANCE)
        assert p["within_tolerance"]
        assert p["freq_ratio"] == pytest.approx(1.000245, abs=2e-5)  # the emulator's own operating point
    # other figures of the cases
    for r in q_rows:
        assert r.scale_factor == pytest.approx(1.0, abs=0.01)
        assert r.bandwidth_hz == pytest.approx(r.bandwidth_model_hz, rel=0.08)
        assert r.arw_rad_s_rthz == pytest.approx(1e-4, rel=0.15)


def test_parse_and_sample():
    s = sw.parse_param("q=100:1000:3:log")
    assert s.name == "quality_factor" and np.allclose(s.grid(), [100, 316.227766, 1000])
    assert sw.parse_param("vdc=5,10").values == (5.0, 10.0)
    cases = sw.sample_cases([s, sw.parse_param("vdc=5,10")], "grid")
    assert len(cases) == 6
    sob = sw.sample_cases([sw.parse_param("q=100:1000:log"), sw.parse_param("arw=1e-5:1e-3:log")], "sobol", 8, 0)
    assert len(sob) == 8 and all(100 <= c["quality_factor"] <= 1000 for c in sob)
    with pytest.raises(UserError):
        sw.parse_param("nonsense=1:2")
    with pytest.raises(UserError):
        sw.sample_cases([s], "sobol", None)


def test_ranking_recovers_known_elasticities():
    rng = np.random.default_rng(0)
    rows = []
    for i in range(40):
        a, b = rng.uniform(1, 10), rng.uniform(1, 10)
        rows.append(sw.CaseResult(i, {"a": a, "b": b}, ok=True, scale_factor=3 * a**2 / math.sqrt(b)))
    rk = sw.rank_parameters(rows, ["a", "b"], metrics=("scale_factor",))["scale_factor"]
    el = {p["param"]: p["elasticity"] for p in rk["params"]}
    assert el["a"] == pytest.approx(2.0, abs=1e-9) and el["b"] == pytest.approx(-0.5, abs=1e-9)
    assert rk["r2"] == pytest.approx(1.0) and rk["params"][0]["param"] == "a"


def test_excitation_ratio_sweep_reproduces_the_frequency_domain_fig3(tmp_path):
    """Off-resonance excitation (EmulatorConfig.drive_frequency_hz): emulated sense/drive ratios equal
    the physics core's frequency-domain map (noise off) within FIG3_TOLERANCE."""
    assert sw.drive_frequency_hook() == "drive_frequency_hz"
    cfg = sw.config_for({"excitation_ratio": 0.998}, SETTINGS)
    assert cfg.drive_frequency_hz is not None
    out = tmp_path / "fx"
    rc = main(["sweep", "--param", "excitation_ratio=0.997,1.0,1.003", "--set", "thermomechanical_noise=0",
               "--set", "pickoff=0", "--axes", "1", "--dwell-s", "0.2", "--noise-s", "0.3", "--jobs", "1",
               "--out", str(out), "--no-plots"])
    assert rc == 0
    res = json.loads((out / "results.json").read_text())
    ratios = sorted({round(p["freq_ratio"], 4) for p in res["fig3"]["points"]})
    assert ratios == [0.997, 1.0, 1.003]
    assert res["fig3"]["max_rel_dev"] < sw.FIG3_TOLERANCE


def test_sweep_cli_parallel(tmp_path, capsys):
    out = tmp_path / "sw"
    rc = main(["sweep", "--param", "q=100,300", "--param", "vdc=8,12", "--set", "thermomechanical_noise=0",
               "--set", "pickoff=0", "--set", "arw=1e-4", "--axes", "1", "--dwell-s", "0.15", "--noise-s", "0.5",
               "--jobs", "2", "--out", str(out), "--mcap"])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert "[4/4]" in cap.err  # progress
    res = json.loads((out / "results.json").read_text())
    assert res["n_ok"] == 4
    assert res["fig3"]["max_rel_dev"] < sw.FIG3_TOLERANCE
    sens = res["ranking"]["sensitivity_per_rad_s"]["params"]
    assert sens[0]["param"] == "quality_factor" and sens[0]["elasticity"] == pytest.approx(1.0, abs=0.05)
    for name in ("results.csv", "report.md", "fig3.png", "ranking.png", "metrics_vs_params.png", "q_scaling.png"):
        assert (out / name).stat().st_size > 0, name
    assert len(list((out / "cases").glob("case_*.mcap"))) == 4
    # a case MCAP is analysable
    assert main(["analyze", str(out / "cases" / "case_0000.mcap"), "--no-plots", "--quiet",
                 "--out", str(tmp_path / "a")]) == 0


def test_refused_case_is_recorded_not_fatal():
    rows = run_sweep([{"drive_amplitude_fraction": 0.5}], SETTINGS, progress=None)
    assert not rows[0].ok and "linearity" in rows[0].error
    assert rows[0].as_row() == {"case": 0, "drive_amplitude_fraction": 0.5, "ok": False, "error": rows[0].error,
                                "wall_s": rows[0].wall_s}
