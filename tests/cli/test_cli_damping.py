"""``gyro-sim modes --damping physical --pressure-pa P``, ``--temperature-k`` on modes and static,
and ``gyro-sim damping`` (Q and ARW against pressure): the printed numbers are the library's,
the temperature law holds through the CLI, bad values are one line with exit status 2.
"""
from __future__ import annotations

import contextlib
import csv
import io
import json
import math

import numpy as np
import pytest

from gyro_sim import cli
from gyro_sim.emulator.config import EmulatorConfig
from gyro_sim.emulator.pressure_sweep import pressure_sweep
from gyro_sim.physics.damping import MECHANISM_KEYS, plane_damping
from gyro_sim.physics.dynamics import OperatingPoint, build_model
from gyro_sim.physics.params import DeviceParams
from gyro_sim.physics.statics import pull_in


def _run(argv):
    so, se = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(so), contextlib.redirect_stderr(se):
        try:
            rc = cli.main(argv)
        except SystemExit as exc:
            rc = exc.code
    return rc, so.getvalue(), se.getvalue()


def _json(argv):
    rc, out, err = _run(argv + ["--json"])
    assert rc == 0, err
    return json.loads(out)


def test_modes_physical_prints_the_library_figures():
    got = _json(["modes", "--damping", "physical", "--pressure-pa", "1", "--anchor-q", "5e4"])
    model = build_model(DeviceParams(), OperatingPoint())  # the CLI's default operating point (10 V, 3 V)
    for pd in plane_damping(model, 300.0, 1.0, 5e4):
        for k, v in pd.figures().items():
            assert got[pd.plane][k] == pytest.approx(v, rel=1e-12), (pd.plane, k)
        assert got[pd.plane]["q_total"] < 5e4
    assert got["damping_model"] == "physical" and got["package_pressure_pa"] == 1.0
    rc, table, _ = _run(["modes", "--damping", "physical", "--pressure-pa", "1"])
    assert rc == 0 and "Q squeeze film" in table and "Q thermoelastic" in table and "Q total" in table


def test_modes_constant_q_reports_q_only():
    got = _json(["modes", "--q", "150"])
    for plane in ("drive", "sense"):
        assert got[plane]["q_total"] == 150.0
        assert all(got[plane][k] is None for k in MECHANISM_KEYS if k != "q_total")
    assert got["damping_model"] == "constant_q" and got["package_pressure_pa"] is None


def test_modes_temperature_law_through_the_cli():
    """Unbiased Galerkin frequencies at 340 K: sqrt((1 + TCE dT)(1 + alpha dT)) of 300 K's (1e-9)."""
    base = ["modes", "--vdc", "0", "--vac", "0"]
    cold, hot = _json(base), _json(base + ["--temperature-k", "340"])
    law = math.sqrt((1 - 60e-6 * 40) * (1 + 2.6e-6 * 40))
    for k in ("galerkin_unbiased_drive_frequency_hz", "galerkin_unbiased_sense_frequency_hz"):
        assert hot[k] / cold[k] == pytest.approx(law, rel=1e-9)
    assert hot["temperature_k"] == 340.0 and cold["temperature_k"] == 300.0


def test_static_at_temperature():
    got = _json(["static", "--temperature-k", "233.15", "--points", "30", "--omega-hz", "0"])
    hot = DeviceParams().at_temperature(233.15)
    assert got["temperature_k"] == 233.15
    assert got["cases"][0]["pull_in_v"] == pytest.approx(pull_in(hot, "lumped", "sense", 0.0)[0], rel=1e-9)
    assert got["parallel_plate_pull_in_v"] == pytest.approx(hot.parallel_plate_pull_in_v(), rel=1e-14)


def test_damping_sweep_command(tmp_path):
    png, csv_path = tmp_path / "q.png", tmp_path / "q.csv"
    got = _json(["damping", "--points", "4", "--pressure-min-pa", "10", "--pressure-max-pa", "1e5",
                 "--png", str(png), "--csv", str(csv_path)])
    lib = pressure_sweep(EmulatorConfig(), np.logspace(1, 5, 4))
    assert got["pressure_pa"] == pytest.approx(lib["pressure_pa"].tolist(), rel=1e-14)
    for plane in ("drive", "sense"):
        assert got[plane]["q_total"] == pytest.approx(lib[plane]["q_total"].tolist(), rel=1e-12)
    assert got["arw_physical_rad_s_rthz"] == pytest.approx(lib["arw_physical_rad_s_rthz"].tolist(), rel=1e-12)
    assert np.all(np.diff(got["sense"]["q_squeeze_film"]) < 0)  # more gas, more damping
    assert np.all(np.diff(got["arw_physical_rad_s_rthz"]) > 0)
    assert png.stat().st_size > 10_000
    with open(csv_path) as fh:
        assert len(list(csv.reader(fh))) == 5


@pytest.mark.parametrize("argv, needle", [
    (["modes", "--damping", "physical", "--pressure-pa", "nan"], "--pressure-pa nan"),
    (["modes", "--damping", "physical", "--anchor-q", "0.2"], "--anchor-q 0.2"),
    (["modes", "--damping", "vacuum"], "--damping 'vacuum'"),
    (["modes", "--temperature-k", "0"], "--temperature-k 0.0"),
    (["static", "--temperature-k", "-4"], "--temperature-k -4.0"),
    (["damping", "--pressure-min-pa", "10", "--pressure-max-pa", "1"], "--pressure-min-pa 10.0"),
    (["damping", "--points", "1"], "--points 1"),
])
def test_bad_values_are_one_line_exit_2(argv, needle):
    rc, out, err = _run(argv)
    assert rc == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in err, err
