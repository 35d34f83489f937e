"""User errors of every ``gyro-sim`` sub-command: one stderr line, exit status 2, never a traceback.

Each case runs the console script as a subprocess on a bad input (unwritable
or missing paths, a directory for a file and a file for a directory,
malformed YAML/JSON/TOML/CSV with a known line and column, sizes that cannot
fit in memory or time, unknown topics, garbage and truncated MCAP). Every
error must be found before any heavy work, so all cases together take a few
seconds of CPU each; they run concurrently (a module fixture) to keep the
file well under a minute. Plus: ``gyro-sim simulate`` runs in flat memory.
"""
from __future__ import annotations

import os
import subprocess
import sys
import tracemalloc
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
from conftest import _unique_domain_id, ros_base_env

GYRO_SIM = str(Path(sys.executable).with_name("gyro-sim"))
#: every sub-command (gyro_sim.cli.COMMAND_MODULES): the cases below must cover each
COMMANDS = ("modes", "static", "sensitivity", "damping", "simulate", "analyze", "sweep", "design", "demo", "replay")

# malformed device files: (file name, text, "line L, column C" the message must give)
BAD_YAML = ("bad.yaml", "device:\n  gap_m: 2.0e-6\n  beam_length_m: 300e-6: 1\n", "line 3, column 24")
BAD_JSON = ("bad.json", '{\n  "gap_m": 2e-6,\n  "beam_length_m": ,\n}\n', "line 3, column 20")
BAD_TOML = ("bad.toml", "gap_m = 2e-6\nbeam_length_m = = 1\n", "line 2, column 17")
BAD_CSV = ("bad.csv", "t_s,wx,wy,wz\n0,0,0,0\n0.5,abc,0,0\n", "line 3, column 2")

# (id, command, arguments with {tmp} for the inputs directory, substrings the error line must contain)
CASES = [
    # --- modes / static / sensitivity
    ("modes-params-missing", "modes", ["--params", "{tmp}/missing.yaml"], ["missing.yaml", "not found"]),
    ("modes-params-dir", "modes", ["--params", "{tmp}/adir"], ["adir", "is a directory"]),
    ("modes-bad-yaml", "modes", ["--params", "{tmp}/bad.yaml"], ["bad.yaml", BAD_YAML[2], "YAML"]),
    ("modes-bad-json", "modes", ["--params", "{tmp}/bad.json"], ["bad.json", BAD_JSON[2], "JSON"]),
    ("modes-bad-toml", "modes", ["--params", "{tmp}/bad.toml"], ["bad.toml", BAD_TOML[2], "TOML"]),
    ("modes-csv-unwritable", "modes", ["--csv", "/proc/x.csv"], ["--csv /proc/x.csv"]),
    ("modes-png-dir", "modes", ["--png", "{tmp}/adir"], ["--png", "is a directory"]),
    ("static-csv-under-a-file", "static", ["--csv", "{tmp}/afile/x.csv"], ["afile", "not a directory"]),
    ("static-huge-points", "static", ["--points", "1000000000"], ["--points 1000000000"]),
    ("static-bad-yaml", "static", ["--params", "{tmp}/bad.yaml"], [BAD_YAML[2]]),
    ("sensitivity-huge-map", "sensitivity", ["--n-rate", "100000", "--n-freq", "100000"], ["--n-rate 100000"]),
    ("sensitivity-params-missing", "sensitivity", ["--params", "{tmp}/missing.json"], ["missing.json"]),
    ("sensitivity-png-unwritable", "sensitivity", ["--png", "/proc/x.png"], ["--png /proc/x.png"]),
    # --- damping (Q and ARW against package pressure)
    ("damping-params-missing", "damping", ["--params", "{tmp}/missing.yaml"], ["missing.yaml", "not found"]),
    ("damping-png-unwritable", "damping", ["--png", "/proc/x.png"], ["--png /proc/x.png"]),
    ("damping-bad-range", "damping", ["--pressure-min-pa", "-1"], ["--pressure-min-pa -1.0"]),
    ("modes-bad-pressure", "modes", ["--damping", "physical", "--pressure-pa", "0"], ["--pressure-pa 0.0"]),
    # --- simulate
    ("simulate-out-unwritable", "simulate", ["--duration", "1", "--out", "/proc/x.mcap"], ["--out /proc/x.mcap"]),
    ("simulate-out-dir", "simulate", ["--duration", "1", "--out", "{tmp}/adir"], ["is a directory"]),
    ("simulate-out-under-a-file", "simulate", ["--duration", "1", "--out", "{tmp}/afile/x.mcap"],
     ["afile", "not a directory"]),
    ("simulate-huge-duration", "simulate", ["--profile", "step", "--duration", "1e12", "--out", "{tmp}/o.mcap"],
     ["--duration 1e+12", "limit"]),
    ("simulate-nan-duration", "simulate", ["--duration", "nan", "--out", "{tmp}/o.mcap"], ["--duration nan"]),
    ("simulate-bad-yaml", "simulate", ["--duration", "1", "--params", "{tmp}/bad.yaml", "--out", "{tmp}/o.mcap"],
     [BAD_YAML[2]]),
    ("simulate-bad-csv", "simulate", ["--profile", "{tmp}/bad.csv", "--out", "{tmp}/o.mcap"],
     ["bad.csv", BAD_CSV[2], "'abc'"]),
    ("simulate-csv-missing", "simulate", ["--profile", "{tmp}/missing.csv", "--out", "{tmp}/o.mcap"],
     ["missing.csv", "not found"]),
    ("simulate-csv-dir", "simulate", ["--profile", "{tmp}/dir.csv", "--out", "{tmp}/o.mcap"], ["is a directory"]),
    ("simulate-garbage-mcap", "simulate", ["--profile", "{tmp}/garbage.mcap", "--out", "{tmp}/o.mcap"],
     ["garbage.mcap", "not an MCAP file"]),
    ("simulate-truncated-mcap", "simulate", ["--profile", "{tmp}/truncated.mcap", "--out", "{tmp}/o.mcap"],
     ["truncated.mcap"]),
    ("simulate-unknown-topic", "simulate", ["--profile", "{tmp}/good.mcap", "--topic", "/nope", "--out",
                                            "{tmp}/o.mcap"], ["--topic /nope", "/imu", "/gyro_sim/true_rate"]),
    # --- analyze
    ("analyze-missing", "analyze", ["{tmp}/missing.mcap"], ["missing.mcap", "no such file"]),
    # a directory is the pieces of one split run: one without any names what was looked for
    ("analyze-dir", "analyze", ["{tmp}/adir"], ["adir: is a directory with no .mcap files", "adir/*.mcap"]),
    ("analyze-empty-glob", "analyze", ["{tmp}/adir/run_*.mcap"], ["run_*.mcap", "matches no file"]),
    ("analyze-garbage-mcap", "analyze", ["{tmp}/garbage.mcap"], ["garbage.mcap", "not an MCAP file"]),
    ("analyze-truncated-mcap", "analyze", ["{tmp}/truncated.mcap"], ["truncated.mcap"]),
    ("analyze-unknown-topic", "analyze", ["{tmp}/good.mcap", "--imu-topic", "/nope"],
     ["/nope", "/imu (sensor_msgs/msg/Imu)"]),
    ("analyze-out-unwritable", "analyze", ["{tmp}/good.mcap", "--out", "/proc/x"], ["--out /proc/x"]),
    ("analyze-out-is-a-file", "analyze", ["{tmp}/good.mcap", "--out", "{tmp}/afile"], ["afile", "not a directory"]),
    # --- sweep
    ("design-bad-arw", "design", ["--arw-deg-rt-h", "-1", "--bandwidth-hz", "50", "--range-deg-s", "2000",
                                  "--out", "{tmp}/d.yaml"], ["--arw-deg-rt-h", "must be"]),
    ("design-out-unwritable", "design", ["--arw-deg-rt-h", "1", "--bandwidth-hz", "50", "--range-deg-s", "2000",
                                         "--out", "/proc/x/d.yaml"], ["/proc/x/d.yaml"]),
    ("sweep-out-unwritable", "sweep", ["--out", "/proc/x"], ["--out /proc/x"]),
    ("sweep-out-is-a-file", "sweep", ["--out", "{tmp}/afile"], ["afile", "not a directory"]),
    ("sweep-huge-noise-record", "sweep", ["--noise-s", "1e12", "--out", "{tmp}/sw"], ["--noise-s 1e+12", "memory"]),
    ("sweep-too-many-cases", "sweep", ["--param", "q=1:100:1000", "--param", "vdc=1:5:1000", "--out", "{tmp}/sw"],
     ["1000000 cases"]),
    # --- demo (ROS)
    ("demo-out-unwritable", "demo", ["--out-dir", "/proc/x"], ["--out-dir /proc/x"]),
    ("demo-out-is-a-file", "demo", ["--out-dir", "{tmp}/afile"], ["afile", "not a directory"]),
    ("demo-huge-duration", "demo", ["--duration", "1e12", "--out-dir", "{tmp}/demo"], ["--duration 1e+12"]),
    ("demo-bad-rate", "demo", ["--rate-hz", "1e6", "--out-dir", "{tmp}/demo"], ["--rate-hz"]),
    # --- replay (ROS)
    ("replay-missing", "replay", ["{tmp}/missing.mcap"], ["missing.mcap", "no such file"]),
    ("replay-dir", "replay", ["{tmp}/adir"], ["adir: is a directory with no .mcap files", "adir/*.mcap"]),
    ("replay-garbage-mcap", "replay", ["{tmp}/garbage.mcap"], ["garbage.mcap", "not an MCAP file"]),
    ("replay-truncated-mcap", "replay", ["{tmp}/truncated.mcap"], ["truncated.mcap"]),
    ("replay-unknown-topic", "replay", ["{tmp}/good.mcap", "--topics", "/nope"], ["--topics /nope", "/imu"]),
    ("replay-bad-rate", "replay", ["{tmp}/good.mcap", "--rate", "0"], ["--rate 0"]),
]


def _write_inputs(tmp: Path) -> None:
    from gyro_sim import mcap as rec

    for name, text, _ in (BAD_YAML, BAD_JSON, BAD_TOML, BAD_CSV):
        (tmp / name).write_text(text)
    (tmp / "adir").mkdir()
    (tmp / "dir.csv").mkdir()
    (tmp / "afile").write_text("a file where a directory is expected\n")
    good = tmp / "good.mcap"
    with rec.McapRecorder(good) as r:
        stamps = np.arange(1, 201) * 2_500_000  # 0.5 s at 400 Hz
        w = np.zeros((200, 3))
        w[100:, 0] = 0.5
        r.write_vector3_stamped_batch(rec.TOPIC_TRUE_RATE, stamps, w)
        r.write_imu_batch(stamps, w + 1e-4 * np.random.default_rng(0).standard_normal(w.shape), np.zeros(9))
    (tmp / "truncated.mcap").write_bytes(good.read_bytes()[:120])  # header and metadata only
    (tmp / "garbage.mcap").write_bytes(np.random.default_rng(1).bytes(4096))


def _run(case, tmp: Path, env: dict) -> subprocess.CompletedProcess:
    _, cmd, args, _ = case
    argv = [GYRO_SIM, cmd, *(a.replace("{tmp}", str(tmp)) for a in args)]
    return subprocess.run(argv, env=env, cwd=tmp, capture_output=True, text=True, timeout=120)


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    """All cases, run concurrently once per module: {case id: CompletedProcess}."""
    tmp = tmp_path_factory.mktemp("cli_errors")
    _write_inputs(tmp)
    env = ros_base_env(_unique_domain_id())  # demo/replay: loopback discovery, own domain
    with ThreadPoolExecutor(max_workers=max(2, min(4, os.cpu_count() or 2))) as ex:
        futures = {c[0]: ex.submit(_run, c, tmp, env) for c in CASES}
        return {k: f.result() for k, f in futures.items()}


def test_every_subcommand_is_covered():
    from gyro_sim.cli.app import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert set(sub.choices) == set(COMMANDS)
    assert {c[1] for c in CASES} == set(COMMANDS)


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_user_error_is_one_line_exit_2(case, results):
    case_id, cmd, _, needles = case
    p = results[case_id]
    assert "Traceback" not in p.stderr, p.stderr
    assert p.returncode == 2, (p.returncode, p.stderr)
    errors = [ln for ln in p.stderr.splitlines() if "error:" in ln]
    assert len(errors) == 1, p.stderr
    line = errors[0]
    assert line.startswith(f"gyro-sim {cmd}: error: "), line
    for needle in needles:
        assert needle in line, (needle, line)
    # nothing else on stderr either: the error is found before any work starts
    assert [ln for ln in p.stderr.splitlines() if ln.strip()] == [line], p.stderr


def _peak_traced_bytes(duration_s: float, path: Path) -> int:
    from gyro_sim.emulator import EmulatorConfig
    from gyro_sim.runs.profiles import builtin_profile
    from gyro_sim.runs.simulate import run_to_mcap

    cfg = EmulatorConfig.make(n_axes=1, thermomechanical_noise=False, pickoff_noise_f_rthz=0.0)
    prof = builtin_profile("step", duration_s, 400.0, 1, 0.5, segment_s=1.0)
    tracemalloc.reset_peak()
    base = tracemalloc.get_traced_memory()[0]
    run_to_mcap(cfg, prof, path)
    return tracemalloc.get_traced_memory()[1] - base


def test_simulate_streams_in_flat_memory(tmp_path):
    """Peak traced memory (numpy and Python allocations) of a 5 s and a 50 s run are the same.

    Bound: a non-streamed run would hold at least the whole profile, 8 B per sample and axis, i.e.
    144 KB more for the 45 s (18000 samples) extra (plus its temporaries, ~4x that); the writer's
    per-chunk index adds ~1 KB per 1 MiB chunk (~15 chunks here). Measured growth: ~1 KB. Allowed: 64 KB.
    """
    was_tracing = tracemalloc.is_tracing()
    if not was_tracing:
        tracemalloc.start()
    try:
        _peak_traced_bytes(1.0, tmp_path / "warm.mcap")  # first-use caches (FIR tables, imports)
        short = _peak_traced_bytes(5.0, tmp_path / "short.mcap")
        long = _peak_traced_bytes(50.0, tmp_path / "long.mcap")
    finally:
        if not was_tracing:
            tracemalloc.stop()
    assert long - short < 64 * 1024, (short, long)
    assert (tmp_path / "long.mcap").stat().st_size > 5 * (tmp_path / "short.mcap").stat().st_size


# --- sweep backends and --resume (gyro_sim.analysis.sweep_exec / sweep_store): one line, exit 2, before any case
SWEEP_BACKEND_CASES = [
    ("sweep-cluster-malformed", "sweep", ["--cluster", "nohost", "--out", "{tmp}/swc"], ["--cluster 'nohost'"]),
    ("sweep-cluster-local-0", "sweep", ["--cluster", "local:0", "--out", "{tmp}/swc"], ["--cluster 'local:0'"]),
    ("sweep-cluster-and-jobs", "sweep", ["--cluster", "local:2", "--jobs", "2", "--out", "{tmp}/swc"],
     ["--jobs and --cluster"]),
    ("sweep-batch-size-0", "sweep", ["--batch-size", "0", "--out", "{tmp}/swc"], ["--batch-size 0"]),
    ("sweep-resume-another-sweep", "sweep", ["--param", "q=100,200", "--resume", "--out", "{tmp}/prev"],
     ["--resume", "another sweep", "different swept parameters"]),
    ("sweep-over-an-unfinished-sweep", "sweep", ["--param", "q=100,200", "--out", "{tmp}/prev"],
     ["unfinished sweep (1 of 5 cases)", "--resume"]),
    ("sweep-resume-csv-without-meta", "sweep", ["--resume", "--out", "{tmp}/nometa"], ["not a resumable sweep"]),
]


@pytest.mark.parametrize("case", SWEEP_BACKEND_CASES, ids=[c[0] for c in SWEEP_BACKEND_CASES])
def test_sweep_backend_user_error_is_one_line_exit_2(case, tmp_path):
    prev = tmp_path / "prev"  # an unfinished 5-case sweep of another parameter
    prev.mkdir()
    (prev / "sweep_meta.json").write_text('{"format": 1, "parameters": ["v_dc_v"], "n_cases": 5}')
    (prev / "results.csv").write_text("case,v_dc_v\n0,1.0\n")
    (tmp_path / "nometa").mkdir()
    (tmp_path / "nometa" / "results.csv").write_text("case\n0\n")
    p = _run(case, tmp_path, ros_base_env(_unique_domain_id()))
    test_user_error_is_one_line_exit_2(case, {case[0]: p})
