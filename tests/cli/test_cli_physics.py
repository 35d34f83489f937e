"""``gyro-sim modes | static | sensitivity``: JSON keys with units, numbers equal to the library,
files written, and bad arguments as one clean line on stderr.

The console script is exercised as a real process (``python -m gyro_sim.cli`` with the venv's
interpreter), all runs started at once in a module fixture so the suite stays fast; extra cases
that only need the exit status and stderr call ``gyro_sim.cli.app`` in-process.
"""
from __future__ import annotations

import csv
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from gyro_sim import cli
from gyro_sim.physics.dynamics import DRIVE, SENSE, OperatingPoint, build_model
from gyro_sim.physics.modes import eigenvalues_beta_l, natural_frequency_hz, plane_tip_body
from gyro_sim.physics.params import DeviceParams
from gyro_sim.physics.sensitivity import sensitivity_map
from gyro_sim.physics.statics import equilibrium, pull_in

P = DeviceParams()
REL = 1e-12  # JSON carries repr(float): exact round trip; the library recomputes the same numbers

GOOD = {
    "modes": ["modes", "--json", "--png", "{tmp}/modes.png", "--csv", "{tmp}/modes.csv"],
    "static": ["static", "--json", "--points", "40", "--png", "{tmp}/static.png", "--csv", "{tmp}/static.csv"],
    "sensitivity": ["sensitivity", "--json", "--n-rate", "9", "--n-freq", "7", "--q", "20",
                    "--png", "{tmp}/sens.png", "--csv", "{tmp}/sens.csv"],
    "modes_table": ["modes"],
}
#: run as real processes (the installed console script / python -m): exit status, stderr, no traceback
BAD = {
    "modes_pull_in": (["modes", "--vdc", "30"], "pull-in"),
    "static_pull_in": (["static", "--vdc", "30"], "pull-in"),
    "modes_negative_q": (["modes", "--q", "-5"], "--q"),
    "sensitivity_unknown_model": (["sensitivity", "--model", "fringing"], "--model"),
}
#: good runs also made as a real process (end-to-end), the others in-process (fast)
GOOD_AS_PROCESS = ("modes",)


def _console_script():
    from pathlib import Path

    exe = Path(sys.executable).with_name("gyro-sim")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "gyro_sim.cli"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Collect (returncode, stdout, stderr) for every case; real processes are started at once."""
    tmp = tmp_path_factory.mktemp("cli")
    procs = {}
    for k, (args, _) in BAD.items():
        cmd = _console_script() if k == "modes_pull_in" else [sys.executable, "-m", "gyro_sim.cli"]
        procs[k] = subprocess.Popen([*cmd, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    for k in GOOD_AS_PROCESS:
        argv = [a.format(tmp=tmp / "proc") for a in GOOD[k]]
        (tmp / "proc").mkdir()
        procs[k + "_process"] = subprocess.Popen([*_console_script(), *argv], stdout=subprocess.PIPE,
                                                 stderr=subprocess.PIPE, text=True)
    out = {"tmp": tmp}
    for name, args in GOOD.items():  # in-process while the processes run
        out[name] = _run_in_process([a.format(tmp=tmp) for a in args])
    for name, p in procs.items():
        so, se = p.communicate(timeout=120)
        out[name] = (p.returncode, so, se)
    return out


def _run_in_process(argv):
    import contextlib
    import io

    so, se = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(so), contextlib.redirect_stderr(se):
        try:
            rc = cli.main(argv)
        except SystemExit as exc:  # argparse errors and --help exit directly
            rc = exc.code
    return rc, so.getvalue(), se.getvalue()


DIMENSIONLESS = {
    "beta1_l_drive",
    "beta1_l_sense",
    "coriolis_gamma",
    "drive_pull_in_margin",
    "sense_pull_in_margin",
    "pull_in_margin",
    "q",
    "q_sense",
    "normalized_excitation_frequency",
    "sense_over_drive_ratio",
    "stable",
    "q_squeeze_film",
    "q_thermoelastic",
    "q_anchor",
    "q_total",
    "squeeze_number",
    "knudsen_number",
}
UNIT_SUFFIXES = ("_hz", "_v", "_m", "_rad_s", "_deg_s", "_rad", "_kg", "_n", "_n_m", "_s", "_k", "_pa")


def _check_units(obj, path=""):
    """Every numeric (or list-of-numbers) value sits under a key naming its unit or known dimensionless."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            numeric = isinstance(v, (int, float)) and not isinstance(v, bool)
            if isinstance(v, list) and v and not isinstance(v[0], dict):
                numeric = True
            if numeric:
                assert k in DIMENSIONLESS or k.endswith(UNIT_SUFFIXES), f"{path}{k} has no unit in its name"
            _check_units(v, f"{path}{k}.")
    elif isinstance(obj, list):
        for v in obj:
            if isinstance(v, dict):
                _check_units(v, path)


def _ok(runs, name):
    rc, so, se = runs[name]
    assert rc == 0, se
    assert "Traceback" not in se
    return so


# ------------------------------------------------------------------- modes
def test_modes_json_matches_library(runs):
    d = json.loads(_ok(runs, "modes"))
    _check_units(d)
    model = build_model(P, OperatingPoint())
    fn = model.natural_frequencies_hz(0.0)
    assert d["drive_natural_frequency_hz"] == pytest.approx(fn[DRIVE], rel=REL)
    assert d["sense_natural_frequency_hz"] == pytest.approx(fn[SENSE], rel=REL)
    assert d["mismatch_hz"] == pytest.approx(fn[SENSE] - fn[DRIVE], rel=1e-9)
    assert d["unbiased_drive_frequency_hz"] == pytest.approx(natural_frequency_hz(P, "drive"), rel=REL)
    assert d["unbiased_sense_frequency_hz"] == pytest.approx(natural_frequency_hz(P, "sense"), rel=REL)
    assert d["beta1_l_sense"] == pytest.approx(eigenvalues_beta_l(plane_tip_body(P, "sense"), 1)[0], rel=REL)
    assert d["rotating_frame_eigenfrequencies_hz"] == pytest.approx(model.eigenfrequencies_hz(0.0), rel=REL)
    assert d["coriolis_gamma"] == pytest.approx(model.gamma, rel=REL)
    other = build_model(P, OperatingPoint(bias_convention="dc_only")).natural_frequencies_hz(0.0)[DRIVE]
    assert d["drive_natural_frequency_other_convention_hz"] == pytest.approx(other, rel=REL)
    assert d["bias_convention"] == "mean_square"
    # the files
    tmp = runs["tmp"]
    assert (tmp / "modes.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = list(csv.reader(open(tmp / "modes.csv")))
    assert rows[0] == ["quantity", "drive", "sense"]
    assert float(rows[2][1]) == pytest.approx(fn[DRIVE], rel=REL)


def test_console_script_gives_the_same_json(runs):
    """End to end through the installed entry point: identical output and files."""
    assert json.loads(_ok(runs, "modes_process")) == json.loads(_ok(runs, "modes"))
    tmp = runs["tmp"]
    assert (tmp / "proc" / "modes.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (tmp / "proc" / "modes.csv").read_text() == (tmp / "modes.csv").read_text()


def test_modes_table_is_human_readable(runs):
    out = _ok(runs, "modes_table")
    fn = build_model(P, OperatingPoint()).natural_frequencies_hz(0.0)
    assert f"{fn[DRIVE]:.3f}" in out and f"{fn[SENSE]:.3f}" in out
    assert "mismatch" in out and not out.lstrip().startswith("{")


def test_modes_options_reach_the_library(capsys):
    rc = cli.main(
        [
            "modes",
            "--json",
            "--basis",
            "cantilever",
            "--model",
            "distributed",
            "--vdc",
            "5",
            "--vac",
            "1",
            "--q",
            "50",
            "--omega-hz",
            "100",
            "--bias-convention",
            "dc_only",
        ]
    )
    assert rc == 0
    d = json.loads(capsys.readouterr().out)
    w = 2 * math.pi * 100
    op = OperatingPoint(
        v_dc_drive_v=5,
        v_dc_sense_v=5,
        v_ac_v=1,
        q_drive=50,
        q_sense=50,
        omega_op_rad_s=w,
        model="distributed",
        basis="cantilever",
        bias_convention="dc_only",
    )
    model = build_model(P, op)
    assert d["omega_rad_s"] == pytest.approx(w, rel=REL)
    assert d["drive_natural_frequency_hz"] == pytest.approx(model.natural_frequencies_hz(w)[DRIVE], rel=REL)
    assert d["rotating_frame_eigenfrequencies_hz"] == pytest.approx(model.eigenfrequencies_hz(w), rel=REL)
    assert d["beta1_l_drive"] == pytest.approx(1.8751041, rel=1e-6)  # cantilever basis: bare beam
    # --omega-deg-s is the same spin in other units
    rc = cli.main(["modes", "--json", "--omega-deg-s", "36000"])
    assert rc == 0
    assert json.loads(capsys.readouterr().out)["omega_rad_s"] == pytest.approx(w, rel=1e-14)


# ------------------------------------------------------------------ static
def test_static_json_matches_library(runs):
    d = json.loads(_ok(runs, "static"))
    _check_units(d)
    assert d["parallel_plate_pull_in_v"] == pytest.approx(P.parallel_plate_pull_in_v(), rel=REL)
    assert d["pull_in_distributed_v"] == pytest.approx(pull_in(P, "distributed")[0], rel=REL)
    assert [c["omega_hz"] for c in d["cases"]] == pytest.approx([0.0, 100.0, 1000.0], rel=1e-14)
    for c in d["cases"]:
        w = c["omega_rad_s"]
        v_pi, far, com = pull_in(P, "lumped", "sense", w)
        assert c["pull_in_v"] == pytest.approx(v_pi, rel=REL)
        assert c["pull_in_com_m"] == pytest.approx(com, rel=REL)
        st = equilibrium(P, 10.0, "lumped", "sense", w)
        assert c["at_v_dc"]["far_end_m"] == pytest.approx(st.far_end_m, rel=REL)
        assert c["at_v_dc"]["com_m"] == pytest.approx(st.com_m, rel=REL)
        assert c["at_v_dc"]["slope_rad"] == pytest.approx(st.theta_rad, rel=REL)
        br = c["branch"]
        assert len(br["v_dc_v"]) == 40 and max(br["v_dc_v"]) == pytest.approx(v_pi, rel=1e-12)
        assert any(br["stable"]) and not all(br["stable"])
    tmp = runs["tmp"]
    assert (tmp / "static.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = list(csv.reader(open(tmp / "static.csv")))
    assert rows[0] == ["omega_hz", "model", "v_dc_v", "far_end_m", "com_m", "beam_end_m", "stable"]
    assert len(rows) == 1 + 3 * 40
    assert max(float(r[2]) for r in rows[1:41]) == pytest.approx(d["cases"][0]["pull_in_v"], rel=1e-12)


def test_static_options_and_params_file(tmp_path, capsys):
    path = tmp_path / "device.yaml"
    path.write_text("device:\n  gap_m: 2.5e-6\n")
    p = DeviceParams(gap_m=2.5e-6)
    rc = cli.main(
        [
            "static",
            "--json",
            "--params",
            str(path),
            "--model",
            "distributed",
            "--plane",
            "drive",
            "--omega-hz",
            "1000",
            "--points",
            "20",
            "--vdc",
            "20",
        ]
    )
    assert rc == 0
    d = json.loads(capsys.readouterr().out)
    assert d["parallel_plate_pull_in_v"] == pytest.approx(p.parallel_plate_pull_in_v(), rel=REL)
    (c,) = d["cases"]
    w = 2 * math.pi * 1000
    assert c["pull_in_v"] == pytest.approx(pull_in(p, "distributed", "drive", w)[0], rel=REL)
    assert c["at_v_dc"]["com_m"] == pytest.approx(equilibrium(p, 20.0, "distributed", "drive", w).com_m, rel=REL)


def test_static_rows_beyond_pull_in_at_a_higher_spin(capsys):
    """27.925 V: stable at rest (pull-in 27.9327 V) but beyond the 1000 Hz pull-in (27.9214 V)."""
    assert cli.main(["static", "--vdc", "27.925", "--points", "10"]) == 0
    out = capsys.readouterr().out
    assert "beyond pull-in at this spin" in out
    assert cli.main(["static", "--json", "--vdc", "27.925", "--points", "10"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert [c["at_v_dc"] is None for c in d["cases"]] == [False, False, True]


# ------------------------------------------------------------- sensitivity
def test_sensitivity_json_matches_library(runs):
    d = json.loads(_ok(runs, "sensitivity"))
    _check_units(d)
    model = build_model(P, OperatingPoint(q_drive=20, q_sense=20))
    rate = np.radians(np.linspace(0.0, 36000.0, 9))
    fr = np.linspace(0.98, 1.02, 7)
    smap = sensitivity_map(model, rate, fr)
    assert d["q"] == 20.0 and d["q_sense"] == 20.0
    assert d["rate_deg_s"] == pytest.approx(np.linspace(0.0, 36000.0, 9), rel=1e-14)
    assert d["normalized_excitation_frequency"] == pytest.approx(fr, rel=1e-15)
    assert d["sense_natural_frequency_hz"] == pytest.approx(smap.sense_frequency_hz, rel=REL)
    got = np.array(d["sense_over_drive_ratio"])
    assert got.shape == (9, 7)
    assert np.allclose(got, smap.ratio, rtol=REL, atol=0)
    tmp = runs["tmp"]
    assert (tmp / "sens.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = list(csv.reader(open(tmp / "sens.csv")))
    assert rows[0] == ["rate_deg_s", "normalized_excitation_frequency", "sense_over_drive_ratio"]
    assert len(rows) == 1 + 9 * 7
    assert float(rows[-1][2]) == pytest.approx(smap.ratio[-1, -1], rel=REL)


@pytest.mark.parametrize("cmd", ["modes", "static", "sensitivity"])
def test_help_documents_units(cmd, capsys):
    with pytest.raises(SystemExit) as info:
        cli.main([cmd, "--help"])
    assert info.value.code == 0
    out = capsys.readouterr().out
    for unit in ("(V)", "Hz", "deg/s", "SI"):
        assert unit in out, unit


# -------------------------------------------------------------- bad input
@pytest.mark.parametrize("name", list(BAD))
def test_bad_arguments_one_line_no_traceback(runs, name):
    rc, so, se = runs[name]
    args, needle = BAD[name]
    assert rc != 0
    assert "Traceback" not in se
    lines = se.strip("\n").split("\n")
    assert len(lines) == 1, se
    assert needle in lines[0], lines[0]
    assert lines[0].startswith(f"gyro-sim {args[0]}: error:")


def _bad_yaml(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("device:\n  gapp_m: 2.0e-06\n")
    return str(path)


IN_PROCESS_BAD = [
    (["sensitivity", "--vdc", "30"], "pull-in"),
    (["static", "--model", "fringing"], "--model"),
    (["modes", "--basis", "fourier"], "--basis"),
    (["modes", "--bias-convention", "rms"], "--bias-convention"),
    (["modes", "--vdc", "abc"], "--vdc"),
    (["modes", "--vdc", "nan"], "v_dc_drive_v"),
    (["static", "--vdc", "-1"], "v_dc_drive_v"),
    (["sensitivity", "--vac", "-3"], "v_ac_v"),
    (["static", "--q", "0"], "--q"),
    (["modes", "--params", "/nonexistent/device.yaml"], "not found"),
    (["modes", "--params", "{bad_yaml}"], "gapp_m"),
    (["modes", "--omega-hz", "1e5"], "omega_rad_s"),
    (["static", "--omega-hz", "1e5"], "omega_rad_s"),
    (["modes", "--omega-hz", "1", "--omega-deg-s", "1"], "--omega-deg-s"),
    (["static", "--points", "1"], "--points"),
    (["sensitivity", "--n-rate", "1"], "--n-rate"),
    (["sensitivity", "--freq-min", "1.1", "--freq-max", "1.0"], "--freq-min"),
    (["static", "--model", "distributed", "--vdc", "27.9"], "pull-in"),  # lumped-stable, distributed not
]


@pytest.mark.parametrize("argv,needle", IN_PROCESS_BAD, ids=[" ".join(a) for a, _ in IN_PROCESS_BAD])
def test_more_bad_arguments(argv, needle, tmp_path, capsys):
    argv = [a.format(bad_yaml=_bad_yaml(tmp_path)) for a in argv]
    try:
        rc = cli.main(argv)
    except SystemExit as exc:  # argparse errors exit directly (status 2)
        rc = exc.code
    assert rc not in (0, None)
    err = capsys.readouterr().err
    lines = err.strip("\n").split("\n")
    assert len(lines) == 1, err
    assert needle in lines[0], lines[0]
