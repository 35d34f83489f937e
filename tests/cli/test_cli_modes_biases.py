"""``gyro-sim modes --vdc-drive V --vdc-sense V`` and ``--match``: per-plane biases at the command line.

The JSON numbers are the library's (:func:`~gyro_sim.physics.dynamics.build_model` at the same
operating point, :func:`~gyro_sim.physics.tuning.match_biases`); a match that cannot be made and a
plane beyond its pull-in are one line on stderr, exit 2.
"""
from __future__ import annotations

import json

import pytest

from gyro_sim import cli
from gyro_sim.physics.dynamics import DRIVE, SENSE, OperatingPoint, build_model
from gyro_sim.physics.params import DeviceParams
from gyro_sim.physics.tuning import match_biases

P = DeviceParams()


def _modes(capsys, *argv):
    rc = cli.main(["modes", "--json", *argv])
    assert rc == 0
    return json.loads(capsys.readouterr().out)


def test_unequal_biases_reach_the_library(capsys):
    d = _modes(capsys, "--vdc-drive", "9", "--vdc-sense", "12")
    fn = build_model(P, OperatingPoint(v_dc_drive_v=9.0, v_dc_sense_v=12.0)).natural_frequencies_hz()
    assert (d["v_dc_drive_v"], d["v_dc_sense_v"], d["match"]) == (9.0, 12.0, None)
    assert d["drive_natural_frequency_hz"] == pytest.approx(fn[DRIVE], rel=1e-14)
    assert d["mismatch_hz"] == pytest.approx(fn[SENSE] - fn[DRIVE], rel=1e-12)
    assert d["mismatch_hz"] < -300  # 12 V softens the sense plane by far more than the 26 Hz split
    # one plane given: the other takes --vdc; none given: today's output (both --vdc)
    d = _modes(capsys, "--vdc", "8", "--vdc-sense", "8")
    assert (d["v_dc_drive_v"], d["v_dc_sense_v"]) == (8.0, 8.0)
    assert d["mismatch_hz"] == pytest.approx(_modes(capsys, "--vdc", "8")["mismatch_hz"], rel=1e-15)


def test_match_raises_the_stiffer_plane(capsys):
    d = _modes(capsys, "--match")  # 10 V, V_AC = 3 V: sense 26.18 Hz stiffer
    ref = match_biases(P, OperatingPoint())
    assert d["v_dc_drive_v"] == 10.0 and d["v_dc_sense_v"] == ref.op.v_dc_sense_v
    assert abs(d["mismatch_hz"]) < 2e-9  # the match's resolution (gyro_sim.physics.tuning.BIAS_XTOL_V)
    assert d["match"]["tuned_plane"] == "sense"
    assert d["match"]["start_split_hz"] == pytest.approx(26.18, abs=0.01)
    d = _modes(capsys, "--match", "--vac", "0.06")  # the emulator's drive: now the drive plane is stiffer
    assert d["match"]["tuned_plane"] == "drive" and d["v_dc_sense_v"] == 10.0 and d["v_dc_drive_v"] > 10.0


@pytest.mark.parametrize("argv, text", [
    (["--match", "--vac", "0.06", "--match-margin", "0.65"], "already at or beyond"),
    (["--vdc-sense", "30"], "--vdc-sense 30 V: at or beyond pull-in"),
    (["--vdc-drive", "28", "--vac", "0"], "--vdc-drive 28 V: at or beyond pull-in"),
    (["--vdc-drive", "-1"], "--vdc-drive -1.0: must be a finite bias >= 0 V"),
])
def test_refusals_are_one_line(argv, text, capsys):
    assert cli.main(["modes", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert text in err and len(err.splitlines()) == 1, err
