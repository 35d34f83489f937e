"""``ros2 run gyro_sim node`` and ``gyro-sim-node``: a user error is one line, exit status 2.

The executable is started as ``ros2 run`` does (``<prefix>/lib/gyro_sim/node``) and as the
console script; each bad input must give exactly one stderr line
``gyro-sim node: error: <what, which value, what to do>``, exit 2, and no traceback (rcl's own
C log lines of a failed init are captured and replaced by that line).
"""
from __future__ import annotations

import os
import subprocess
import sys

import pytest
from conftest import _unique_domain_id, node_executable, ros_base_env

pytestmark = pytest.mark.ros

CASES = {
    "wrong type": (["-p", "rate_hz:=abc"], "rate_hz"),
    "out of range": (["-p", "rate_hz:=1e9"], "rate_hz out of range"),
    "missing params file": (["--params-file", "{tmp}/missing.yaml"], "missing.yaml: Error opening YAML file"),
    "malformed params file": (["--params-file", "{tmp}/bad.yaml"], "bad.yaml: Error parsing"),
    "bad choice": (["-p", "input_limit_policy:=bogus"], "input_limit_policy='bogus': must be one of"),
    "malformed device file": (["-p", "device_params_file:={tmp}/baddev.yaml"], "line 2, column 15: malformed YAML"),
    "missing device file": (["-p", "device_params_file:={tmp}/nodev.yaml"], "not found"),
    "unwritable record_dir": (["-p", "record:=true", "-p", "record_dir:=/proc/x"], "record_dir='/proc/x'"),
    "beyond pull-in": (["-p", "v_dc:=40.0"], "pull-in"),
    "unknown device preset": (["-p", "device_preset:=no_such_part"], "device_preset='no_such_part'"),
    "bad noise mode": (["-p", "noise:=quiet"], "noise='quiet': must be one of"),
    "bad stamp source": (["-p", "stamp_source:=bogus"], "stamp_source='bogus': must be one of sample_time"),
    "publish batch 0": (["-p", "publish_batch:=0"], "publish_batch out of range"),
    "lifecycle not a bool": (["-p", "lifecycle:=maybe"], "'lifecycle'"),
}


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("node_errors")
    (d / "bad.yaml").write_text("gyro_sim:\n  ros__parameters:\n    rate_hz: [1, \n")
    (d / "baddev.yaml").write_text("beam_length_m: 3e-4\nbeam_width_m: : 5\n")
    return d


@pytest.mark.parametrize("how", ["ros2 run", "console script"])
@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_start_is_one_line_exit_2(files, case, how):
    args, expect = CASES[case]
    args = [a.format(tmp=files) for a in args]
    exe = str(node_executable()) if how == "ros2 run" else os.path.join(os.path.dirname(sys.executable),
                                                                         "gyro-sim-node")
    env = ros_base_env(_unique_domain_id())
    p = subprocess.run([exe, "--ros-args", *args], env=env, capture_output=True, text=True, timeout=60)
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert p.returncode == 2, (p.returncode, p.stderr)
    assert len(lines) == 1, p.stderr
    assert lines[0].startswith("gyro-sim node: error: ") and expect in lines[0], lines[0]
    assert "Traceback" not in p.stderr + p.stdout
