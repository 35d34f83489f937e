"""`gyro-sim design` and the device presets: the shipped presets emulate to their design ARW,
the CLI writes a preset that reads back to the figures it printed, infeasible specs and bad
arguments are one line with the documented exit codes, and bad preset files name file and field.
The damping is physical (squeeze film at the package pressure, thermoelastic, anchor) in the
design and in every shipped preset, each of which records the pressure it assumes.

The CLI runs go concurrently (a module fixture) so the file stays well under a minute.
"""
from __future__ import annotations

import json
import math
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import allantools
import numpy as np
import pytest

from gyro_sim.design.presets import PRESETS_DIR, emulator_config, list_presets, load_device, load_preset
from gyro_sim.emulator.engine import GyroEmulator
from gyro_sim.physics.params import DeviceParams
from gyro_sim.validation import InputFileError, ParameterError

ROOT = Path(__file__).resolve().parents[2]
GYRO_SIM = str(Path(sys.executable).with_name("gyro-sim"))
PRESETS = ("paper_air", "paper_vacuum", "consumer_1deg_rt_h", "tactical_0p1deg_rt_h")
#: the quick feasible spec of the CLI round trip (near the Table-1 device: few evaluations)
EASY = ["--arw-deg-rt-h", "150", "--bandwidth-hz", "30", "--range-deg-s", "500", "--max-evals", "200"]
#: 1e-4 deg/sqrt(h) in air: six orders below the Table-1 device
INFEASIBLE = ["--arw-deg-rt-h", "1e-4", "--bandwidth-hz", "50", "--range-deg-s", "2000", "--max-evals", "150"]
BAD_ARGS = [
    ("negative-arw", ["--arw-deg-rt-h", "-1", "--bandwidth-hz", "50", "--range-deg-s", "2000"], "--arw-deg-rt-h"),
    ("nan-bandwidth", ["--arw-deg-rt-h", "1", "--bandwidth-hz", "nan", "--range-deg-s", "2000"], "--bandwidth-hz"),
    ("missing-range", ["--arw-deg-rt-h", "1", "--bandwidth-hz", "50"], "--range-deg-s"),
    ("not-a-number", ["--arw-deg-rt-h", "one", "--bandwidth-hz", "50", "--range-deg-s", "2000"], "--arw-deg-rt-h"),
    ("q-above-air-cap", ["--arw-deg-rt-h", "1", "--bandwidth-hz", "50", "--range-deg-s", "2000", "--q", "5000"],
     "--vacuum"),
    ("out-is-dir", ["--arw-deg-rt-h", "1", "--bandwidth-hz", "50", "--range-deg-s", "2000"], "is a directory"),
    ("bad-pressure", ["--arw-deg-rt-h", "1", "--bandwidth-hz", "50", "--range-deg-s", "2000", "--pressure-pa", "-3"],
     "--pressure-pa -3.0"),
    ("vacuum-and-pressure", ["--arw-deg-rt-h", "1", "--bandwidth-hz", "50", "--range-deg-s", "2000", "--vacuum",
                             "--pressure-pa", "10"], "--vacuum"),
    ("q-and-pressure", ["--arw-deg-rt-h", "1", "--bandwidth-hz", "50", "--range-deg-s", "2000", "--q", "100",
                        "--pressure-pa", "10"], "--q 100"),
    ("bad-accel-grade", ["--arw-deg-rt-h", "1", "--bandwidth-hz", "50", "--range-deg-s", "2000", "--accel-grade",
                         "navigation"], "--accel-grade navigation: must be one of consumer, industrial, tactical"),
    # --out rewrites a preset whose accelerometer: section (kept by default) is invalid (file written below)
    ("out-bad-accelerometer", ["--arw-deg-rt-h", "1", "--bandwidth-hz", "50", "--range-deg-s", "2000"],
     "accelerometer.grade='bogus'"),
]
#: the accelerometer: section of the preset the "easy" design rewrites: kept as written
KEPT_ACCELEROMETER = {"grade": "tactical", "scale_factor_sigma_ppm": 100.0}
#: the package pressure each shipped preset assumes (Pa)
PRESET_PRESSURE_PA = {"paper_air": 101325.0, "paper_vacuum": 1.0, "consumer_1deg_rt_h": 101325.0,
                      "tactical_0p1deg_rt_h": 1.0}


def _run(args, timeout=120):
    return subprocess.run([GYRO_SIM, "design", *args], capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def cli(tmp_path_factory):
    """Every CLI case of this file, run concurrently: {case: (CompletedProcess, out path)}."""
    import yaml

    tmp = tmp_path_factory.mktemp("design")
    (tmp / "adir").mkdir()
    (tmp / "easy.yaml").write_text(yaml.safe_dump({"device": {}, "accelerometer": KEPT_ACCELEROMETER}))
    (tmp / "out-bad-accelerometer.yaml").write_text("device: {}\naccelerometer:\n  grade: bogus\n")
    jobs = {"easy": (EASY + ["--json", "--out", str(tmp / "easy.yaml")], tmp / "easy.yaml"),
            "infeasible": (INFEASIBLE + ["--out", str(tmp / "inf.yaml")], tmp / "inf.yaml")}
    for case, args, _ in BAD_ARGS:
        out = tmp / "adir" if case == "out-is-dir" else tmp / f"{case}.yaml"
        jobs[case] = (args + ["--out", str(out)], out)
    with ThreadPoolExecutor(max_workers=len(jobs)) as pool:
        futures = {k: pool.submit(_run, a) for k, (a, _) in jobs.items()}
        return {k: (f.result(), jobs[k][1]) for k, f in futures.items()}


# ------------------------------------------------------------------ the shipped presets
def test_presets_are_shipped_and_installed():
    assert set(PRESETS) <= set(list_presets()), (PRESETS_DIR, list_presets())
    import os

    from colcon_python_setup_py.package_identification.python_setup_py import get_setup_information

    # the data files as colcon and pip see them (setup.py evaluated), not as its text reads
    info = get_setup_information(ROOT / "setup.py", env=dict(os.environ))
    shipped = {f for d, files in info["data_files"] if d == "share/gyro_sim/devices" for f in files}
    makefile = (ROOT / "Makefile").read_text()
    for name in PRESETS:
        rel = f"share/gyro_sim/devices/{name}.yaml"
        assert (ROOT / rel).is_file()
        assert rel in shipped, f"{rel} not in setup.py data_files"
        assert f"$(VENV)/{rel}" in makefile, f"{rel} not installed by the Makefile"


def test_paper_air_is_todays_default_with_physical_damping():
    """paper_air: Table 1 at the emulator defaults, the damping physical at 1 atm instead of Q = 200."""
    from gyro_sim.emulator.config import EmulatorConfig

    device, overrides = load_device("paper_air")
    assert device == DeviceParams()
    assert emulator_config("paper_air") == EmulatorConfig(damping_model="physical", package_pressure_pa=101325.0)
    assert emulator_config("paper_vacuum") == EmulatorConfig(damping_model="physical", package_pressure_pa=1.0)
    assert emulator_config("paper_air.yaml", n_axes=1, lpf_cutoff_hz=20.0).readout.lpf_cutoff_hz == 20.0


@pytest.mark.parametrize("name", PRESETS)
def test_presets_state_their_package_pressure(name):
    """Each preset is physically damped at its stated pressure; the recorded Q are the emulator's."""
    preset = load_preset(name)
    p = PRESET_PRESSURE_PA[name]
    assert preset["emulator"]["damping_model"] == "physical" and preset["emulator"]["package_pressure_pa"] == p
    assert preset["design"]["damping"]["package_pressure_pa"] == p
    assert f"{p:g} Pa" in (PRESETS_DIR / f"{name}.yaml").read_text().split("device:")[0]  # in the header
    fig = GyroEmulator(emulator_config(name, n_axes=1, fidelity="carrier"), seed=0, _calibrate=False).figures()
    for plane in ("drive", "sense"):
        for k, v in preset["design"]["damping"][plane].items():
            assert fig[plane][k][0] == pytest.approx(v, rel=1e-9), (plane, k)


@pytest.mark.parametrize("name", PRESETS)
def test_preset_arw_from_allan_deviation(name):
    """Held zero rate, 300 s at 400 Hz, one axis: Allan deviation at tau = 1..3 s (slope -1/2) gives
    N = sigma(tau) sqrt(tau) within 15 % of the design ARW; the figures are the recorded ones."""
    preset = load_preset(name)
    achieved = preset["design"]["achieved"]
    emu = GyroEmulator(emulator_config(name, n_axes=1), seed=11)
    fig = emu.figures()
    assert fig["arw_physical_rad_s_rthz"][0] == pytest.approx(achieved["arw_rad_s_rthz"], rel=1e-6)
    assert fig["bandwidth_hz"][0] == pytest.approx(achieved["bandwidth_hz"], rel=1e-6)
    fs = emu.config.output_rate_hz
    skip = int(math.ceil(max(5.0, 5 * emu.startup_s) * fs))
    out = emu.run(np.zeros((skip + int(300 * fs), 1)))
    y = out.rate_rad_s[skip:, 0]
    taus, adev, _, _ = allantools.oadev(y, rate=fs, data_type="freq", taus=np.array([1.0, 1.5, 2.0, 3.0]))
    n_est = float(np.exp(np.mean(np.log(adev * np.sqrt(taus)))))
    assert n_est == pytest.approx(achieved["arw_rad_s_rthz"], rel=0.15), (name, n_est, achieved["arw_rad_s_rthz"])


@pytest.mark.parametrize("name", ["consumer_1deg_rt_h", "tactical_0p1deg_rt_h"])
def test_designed_presets_meet_their_spec(name):
    d = load_preset(name)["design"]
    spec, got = d["spec"], d["achieved"]
    assert got["arw_deg_rt_h"] <= spec["arw_deg_rt_h"]
    assert got["arw_deg_rt_h"] >= 0.85 * spec["arw_deg_rt_h"], "designed to about the spec, not far below"
    assert got["bandwidth_hz"] >= spec["bandwidth_hz"]
    assert got["rate_limit_deg_s"] >= spec["range_deg_s"] and got["range_deg_s"] >= spec["range_deg_s"]
    assert got["pull_in_margin"] >= 0.3
    assert "generated by: gyro-sim design" in (PRESETS_DIR / f"{name}.yaml").read_text()


# ------------------------------------------------------------------ the CLI
def test_cli_writes_a_preset_that_reads_back_to_its_figures(cli):
    p, out = cli["easy"]
    assert p.returncode == 0, p.stderr
    printed = json.loads(p.stdout)
    device, overrides = load_device(out)
    assert device.to_dict() == printed["device"] and overrides == printed["emulator"]
    fig = GyroEmulator(emulator_config(out), seed=0).figures()
    for key in ("arw_physical_rad_s_rthz", "bandwidth_hz", "rate_limit_rad_s", "pull_in_margin",
                "amplitude_gap_ratio", "drive_frequency_hz"):
        assert float(fig[key][0] if np.ndim(fig[key]) else fig[key]) == pytest.approx(printed["figures"][key],
                                                                                       rel=1e-9), key
    assert printed["figures"]["arw_physical_rad_s_rthz"] * (180 / math.pi) * 60 <= 150
    assert printed["figures"]["bandwidth_hz"] >= 30 and fig["pull_in_margin"][0] >= 0.3
    assert math.degrees(fig["rate_limit_rad_s"][0]) >= 500
    assert fig["config.errors.measurement_range_rad_s"] == pytest.approx(math.radians(500))
    assert out.read_text().splitlines()[2].startswith("# generated by: gyro-sim design --arw-deg-rt-h 150")
    # designed with the physical damping at 1 atm, not a typed-in Q
    assert overrides["damping_model"] == "physical" and overrides["package_pressure_pa"] == 101325.0
    assert "quality_factor" not in overrides
    assert printed["figures"]["sense"]["q_total"] == pytest.approx(fig["sense"]["q_total"][0], rel=1e-9)
    assert printed["design"]["damping"]["sense"]["q_squeeze_film"] < 1e4  # air: the film dominates
    # the rewritten preset's accelerometer: section is kept as written (grade first, its override)
    assert printed["accelerometer"] == KEPT_ACCELEROMETER == yaml_section(out, "accelerometer")
    assert load_preset(out)["accelerometer"]["scale_factor_sigma_ppm"] == 100.0
    assert "--accel-grade" not in printed["command"]  # a section with overrides is not a grade alone


def yaml_section(path, name):
    import yaml

    return yaml.safe_load(Path(path).read_text())[name]


def test_accelerometer_section_of_a_design(tmp_path):
    """--accel-grade sets the section (none: no section, recorded in the command when a grade alone);
    without it a rewrite keeps the section the preset has, and a new preset has none."""
    from argparse import Namespace

    from gyro_sim.cli.design import _accelerometer, command_line

    out = tmp_path / "d.yaml"
    args = Namespace(arw_deg_rt_h=1.0, bandwidth_hz=50.0, range_deg_s=2000.0, q=None, vacuum=False,
                     pressure_pa=None, output_rate_hz=400.0, max_evals=900, out=out, accel_grade=None)
    assert _accelerometer(args, out) is None  # a new preset
    out.write_text("device: {}\naccelerometer:\n  grade: consumer\n")
    assert _accelerometer(args, out) == {"grade": "consumer"}  # a rewrite keeps it
    assert command_line(args, {"grade": "consumer"}).endswith(f"--accel-grade consumer --out {out}")
    assert _accelerometer(Namespace(**{**vars(args), "accel_grade": "tactical"}), out) == {"grade": "tactical"}
    assert _accelerometer(Namespace(**{**vars(args), "accel_grade": "none"}), out) is None


def _same_but_rounding(got: str, want: str, rel: float = 1e-10) -> bool:
    """Line by line the same text, numbers within ``rel`` of each other (another machine's libm and BLAS round
    the last digits differently: measured 2e-16 to 1.7e-12, the latter a mode split of 8.5 Hz between two
    34.5 kHz frequencies)."""
    a, b = got.splitlines(), want.splitlines()
    if len(a) != len(b):
        return False
    for x, y in zip(a, b, strict=True):
        if x == y:
            continue
        kx, _, vx = x.rpartition(": ")
        ky, _, vy = y.rpartition(": ")
        try:
            fx, fy = float(vx), float(vy)
        except ValueError:
            return False
        if kx != ky or not math.isclose(fx, fy, rel_tol=rel, abs_tol=0.0):
            return False
    return True


def test_regenerating_a_table1_preset_reproduces_the_shipped_file(tmp_path):
    """The command in paper_air.yaml's header, to another path, writes the shipped file: byte for byte on the
    machine that wrote it, elsewhere line for line with its numbers within 1e-10 (:func:`_same_but_rounding`),
    its accelerometer: section (industrial grade) included."""
    from gyro_sim.design.record import TABLE1_ACCELEROMETER, write_table1_preset

    out = write_table1_preset(tmp_path / "paper_air.yaml", package_pressure_pa=101325.0)
    shipped = (PRESETS_DIR / "paper_air.yaml").read_text()
    assert out.read_text() == shipped or _same_but_rounding(out.read_text(), shipped)
    assert yaml_section(out, "accelerometer") == TABLE1_ACCELEROMETER
    moved = shipped.replace("q_squeeze_film: 267.99", "q_squeeze_film: 267.98")
    assert moved != shipped and not _same_but_rounding(out.read_text(), moved)  # a real change is not rounding


def test_cli_infeasible_names_the_binding_constraint(cli):
    p, out = cli["infeasible"]
    assert p.returncode == 1, (p.returncode, p.stderr)
    assert "Traceback" not in p.stderr and p.stdout == ""
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1, p.stderr
    assert lines[0].startswith("gyro-sim design: infeasible: arw is binding"), lines[0]
    assert "x too high" in lines[0] and "0.0001 required" in lines[0]
    assert not out.exists()


@pytest.mark.parametrize("case", [c[0] for c in BAD_ARGS])
def test_cli_bad_arguments_one_line_exit_2(cli, case):
    p, _ = cli[case]
    needle = next(c[2] for c in BAD_ARGS if c[0] == case)
    assert p.returncode == 2, (p.returncode, p.stderr)
    assert "Traceback" not in p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("gyro-sim design: error: "), p.stderr
    assert needle in lines[0], lines[0]


# ------------------------------------------------------------------ bad preset files
@pytest.mark.parametrize("text, error, needles", [
    ("emulator: {}\n", ParameterError, ["device", "missing section"]),
    ("device: {}\nextra: 1\n", ParameterError, ["extra", "unknown section"]),
    ("device:\n  beam_lenght_m: 1.0e-4\n", ParameterError, ["beam_lenght_m", "unknown device parameter"]),
    ("device:\n  gap_m: -1.0\n", ParameterError, ["gap_m", "must be > 0"]),
    ("device: {}\nemulator:\n  q_factor: 3\n", ParameterError, ["emulator.q_factor", "unknown emulator field"]),
    ("device: {}\nemulator:\n  quality_factor: 0.1\n", ParameterError, ["emulator.quality_factor", "0.5"]),
    ("device: {}\nemulator:\n  lpf_cutoff_hz: 300.0\n", ParameterError, ["emulator.lpf_cutoff_hz"]),
    ("device:\n  gap_m: 2.0e-6\n  beam_length_m: 300e-6: 1\n", InputFileError, ["line 3, column 24", "YAML"]),
    ("- 1\n- 2\n", ParameterError, ["mapping"]),
])
def test_bad_preset_files_name_file_and_field(tmp_path, text, error, needles):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(error) as exc:
        load_device(path)
    msg = str(exc.value)
    assert "bad.yaml" in msg, msg
    for n in needles:
        assert n in msg, msg


def test_unknown_preset_name_lists_the_presets():
    with pytest.raises(InputFileError) as exc:
        load_device("no_such_device")
    assert "no_such_device" in str(exc.value) and "paper_air" in str(exc.value)
