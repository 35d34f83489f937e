"""The ``gyro_sim`` pytest plugin as a user's CI sees it: installed by the ``pytest11`` entry point.

* ``pytester`` runs a generated test file in its own pytest process: the guide's example
  (docs/NODE.md) and the plugin docstring's (both lock-step) pass; a test whose node is killed
  fails with a clear message; a node killed after the test's last call fails the test at
  teardown; a node that exits 0 but logged a traceback fails teardown too (the handle's stop,
  with a stand-in process);
* without rclpy the plugin registers nothing and pytest works;
* bad options and parameters are one-line errors;
* the handle in real time: two nodes in their namespaces, commands, streams, ``imu()`` arrays,
  ``diagnostics()``, ``set_params()`` through the parameter service, the recording.
"""
from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest_plugins = ["pytester"]
pytestmark = pytest.mark.ros

README = Path(__file__).resolve().parents[2] / "docs" / "NODE.md"  # the user guide of the node

KILLED = '''
import os
import signal
import time


def test_nodes_killed(gyro_sim_node):
    after = gyro_sim_node(wait=False)     # killed after the test's last call on it
    waited = gyro_sim_node(wait=False)    # killed while the test waits on it
    after.wait_ready(), waited.wait_ready()
    assert after.rate_hz == waited.rate_hz == 200.0  # --gyro-sim-param rate_hz=200.0
    s = after.imu(n=5)
    assert (s.stamp_ns[1:] - s.stamp_ns[:-1] == 5_000_000).all()
    os.kill(after.pid, signal.SIGKILL)
    os.kill(waited.pid, signal.SIGKILL)
    time.sleep(0.2)
    waited.imu(n=10)
'''


def readme_example() -> str:
    """The python block of the "Test your stack in CI" section of the node's guide (docs/NODE.md)."""
    text = README.read_text()
    section = text.split("## Test your stack in CI", 1)[1].split("\n## ", 1)[0]
    m = re.search(r"```python\n(.*?)```", section, re.S)
    assert m, "no python example in the CI section of docs/NODE.md"
    return m.group(1)


def docstring_example() -> str:
    """The ``Example::`` of the plugin's docstring (its reference), as a test file."""
    import textwrap

    import ros_node.pytest_plugin as plugin

    return "import math\n\n\n" + textwrap.dedent(plugin.__doc__.split("Example::", 1)[1]).strip() + "\n"


def _inner(pytester, *args):
    """An inner pytest run; once more if it ended without its summary line (a crashed interpreter:
    seen once on a loaded CI machine, with only its first progress character printed). A second
    such run fails the test with both outputs."""
    runs = []
    for _ in range(2):
        res = pytester.runpytest_subprocess(*args, timeout=600)
        try:
            res.parseoutcomes()
            return res
        except ValueError:
            runs.append(f"ret {res.ret}\n{res.stdout.str()}\n{res.stderr.str()}")
    raise AssertionError("inner pytest ended without a summary twice:\n" + "\n----\n".join(runs))


def test_pytester_readme_example_passes_killed_nodes_fail(pytester):
    pytester.makepyfile(test_readme_example=readme_example(), test_docstring_example=docstring_example(),
                        test_killed=KILLED)
    res = _inner(pytester, "-p", "no:cacheprovider", "-q", "test_readme_example.py", "test_docstring_example.py")
    res.assert_outcomes(passed=2)
    res = _inner(pytester, "-p", "no:cacheprovider", "-q", "-rA", "test_killed.py",
                 "--gyro-sim-param", "rate_hz=200.0", "--gyro-sim-keep-logs")
    out = res.stdout.str()
    res.assert_outcomes(failed=1, errors=1)
    kept = out.split("gyro_sim node logs kept", 1)[1].split("=====", 1)[0].split()
    assert sorted(Path(k).name for k in kept if k.endswith(".log")) == ["node_0.log", "node_1.log"], out
    # the call that waited on the dead node fails, naming the node, how it died and what was awaited
    assert re.search(r"GyroSimNodeError: gyro_sim node /gyro_sim_1/gyro_sim \(pid \d+\) exited \(killed by "
                     r"SIGKILL\) while the test was waiting for 10 /imu samples", out), out
    # the node that died after the last call on it fails the test at teardown (the other is not reported twice)
    assert re.search(r"ERROR at teardown of test_nodes_killed", out), out
    assert re.search(r"gyro_sim_node teardown: gyro_sim node /gyro_sim \(pid \d+\) exited \(killed by SIGKILL\), "
                     r"not with status 0", out), out
    # only the node that died after the last call is a teardown error; the one whose death the call
    # already raised is not reported again (counted in the ERRORS section: the -rA summary line repeats
    # the message or not depending on the terminal width)
    errors = out.split("= ERRORS =", 1)[1].split("= FAILURES =", 1)[0]
    assert errors.count("not with status 0") == 1, out
    assert "/gyro_sim_1/gyro_sim (pid" not in errors, out
    assert "Traceback" not in out.split("short test summary")[-1]


class _ExitedZero:
    """A node process that has already exited with status 0 (teardown's SIGINT finds it gone)."""

    pid, returncode = 4242, 0

    def poll(self):
        return 0


def test_teardown_fails_a_node_that_exited_0_but_logged_a_traceback(tmp_path):
    """The other teardown failure (the killed-node runs above cover a non-zero exit): status 0, a traceback logged."""
    from types import SimpleNamespace

    from ros_node.handle import NodeHandle

    harness = SimpleNamespace(workdir=tmp_path, keep_logs=False, kept_logs=[])
    handle = NodeHandle(harness, {}, lockstep=False, namespace="", index=0)
    handle.log_path = tmp_path / "node_0.log"
    handle.log_path.write_text("[INFO] [gyro_sim]: started\nTraceback (most recent call last):\n"
                               '  File "node.py", line 1, in <module>\nRuntimeError: boom\n')
    handle._proc, handle._log_file = _ExitedZero(), open(tmp_path / "unused", "wb")
    problem = handle.stop(check=False)
    assert problem is not None and problem.startswith("gyro_sim node /gyro_sim (pid 4242) logged a traceback"), problem
    assert "RuntimeError: boom" in problem  # the end of its log is in the failure
    assert handle.log_path.exists()  # a failing node's log is never deleted


def test_pytester_bad_options_are_one_line_usage_errors(pytester):
    pytester.makepyfile("def test_nothing():\n    pass\n")
    for args, why in ((["--gyro-sim-param", "rate_hz"], "expected NAME=VALUE"),
                      (["--gyro-sim-param", "rate_hz=fast"], "rate_hz='fast': must be of type float")):
        res = pytester.runpytest_subprocess(*args)
        assert res.ret == pytest.ExitCode.USAGE_ERROR, (args, res.stderr.str())
        assert why in res.stderr.str(), (args, res.stderr.str())


def test_without_rclpy_the_plugin_registers_nothing(tmp_path):
    fake = tmp_path / "fake"
    (fake / "rclpy").mkdir(parents=True)
    (fake / "rclpy" / "__init__.py").write_text("raise ImportError('no ROS 2 here')\n")
    (tmp_path / "test_plain.py").write_text(
        "def test_plain():\n    assert True\n\ndef test_uses_fixture(gyro_sim_node):\n    pass\n")
    env = {"PATH": "/usr/bin:/bin", "PYTHONPATH": str(fake), "HOME": str(tmp_path)}
    cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(tmp_path / "test_plain.py")]
    res = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=tmp_path, timeout=120)
    assert "1 passed, 1 error" in res.stdout, res.stdout + res.stderr
    assert "fixture 'gyro_sim_node' not found" in res.stdout
    helptext = subprocess.run([sys.executable, "-m", "pytest", "--help"], capture_output=True, text=True, env=env,
                              cwd=tmp_path, timeout=120).stdout
    assert "--gyro-sim-param" not in helptext and "usage:" in helptext


def test_bad_fixture_arguments_are_one_line_errors(gyro_sim_node):
    for kwargs, why in (({"no_such": 1}, "unknown node parameter 'no_such'"),
                        ({"rate_hz": "fast"}, "rate_hz='fast': must be of type float"),
                        ({"use_sim_time": True}, "use lockstep=True"),
                        ({"lockstep": True, "publish_batch": 4}, "publish_batch=4"),
                        ({"namespace": "1bad"}, "namespace '/1bad'")):
        with pytest.raises(ValueError, match=re.escape(why)) as info:
            gyro_sim_node(**kwargs)
        assert "\n" not in str(info.value)
    assert gyro_sim_node.nodes == [] or all(not n.alive() for n in gyro_sim_node.nodes)


def test_real_time_handle_two_nodes(gyro_sim_node):
    a = gyro_sim_node(wait=False, seed=1)
    b = gyro_sim_node(wait=False, seed=2, rate_hz=200.0, record=True)
    a.wait_ready(), b.wait_ready()
    assert (a.name, b.name) == ("/gyro_sim", "/gyro_sim_1/gyro_sim")
    assert 215 <= gyro_sim_node.domain_id <= 232 or 1 <= gyro_sim_node.domain_id <= 101
    assert gyro_sim_node.env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"

    a.command(1.0, -0.5, 0.25)
    a.imu(seconds=0.2)  # the command arrives and the filter settles
    s = a.imu(seconds=1.0)
    assert s.rate_rad_s.shape == (400, 3) and s.covariance.shape == (400, 3, 3) and s.stamp_s.shape == (400,)
    assert np.all(np.diff(s.stamp_ns) == 2_500_000)
    var = np.asarray(a.figures()["rate_variance_rad2_s2"])
    np.testing.assert_allclose(np.diagonal(s.covariance, axis1=1, axis2=2), np.broadcast_to(var, (400, 3)))
    tol = 6 * np.sqrt(var / (2 * 72.0 * 1.0)) + 1e-3  # 6 sigma of a 1 s mean (ENBW ~72 Hz), scale factor
    assert np.all(np.abs(s.rate_rad_s.mean(axis=0) - [1.0, -0.5, 0.25]) < tol), s.rate_rad_s.mean(axis=0)

    got = b.stream(lambda t: (0.0, 0.0, 2.0 if t >= 0.25 else 0.0), rate_hz=50.0, seconds=1.0)
    assert 190 <= len(got) <= 201 and np.all(np.diff(got.stamp_ns) == 5_000_000)  # b's own /gyro_sim_1/imu
    assert abs(got.rate_rad_s[-75:, 2].mean() - 2.0) < 0.3

    da, db = a.diagnostics(), b.diagnostics()
    assert da["gyro_sim: input"]["commanded rate [rad/s]"] == "1 -0.5 0.25"
    assert "gyro_sim_1/gyro_sim: real time" in db and "gyro_sim_1/gyro_sim: recording" in db

    a.set_params(quality_factor=300.0, **{"errors.arw": 0.001})
    with pytest.raises(ValueError, match=r"set_params: v_dc=30\.0 rejected by /gyro_sim: .*pull-in"):
        a.set_params(v_dc=30.0)
    with pytest.raises(ValueError, match="set_params: rate_hz=100.0 rejected by /gyro_sim: .*read-only"):
        a.set_params(rate_hz=100.0)
    for bad in ((math.nan, 0, 0), ("x", 0, 0)):
        with pytest.raises(ValueError, match="command"):
            a.command(*bad)
    with pytest.raises(ValueError, match="exactly one of"):
        a.imu()
    assert len(a.imu(n=3)) == 3 and a.recording is None

    path = b.recording
    assert path is not None and path.suffix == ".mcap"
    b.stop()
    from gyro_sim import mcap as rec

    imu_topic = next(t for t, ty in rec.list_topics(path).items() if ty == rec.IMU_TYPE)  # /imu or <ns>/imu
    recorded = rec.read_imu_arrays(path, imu_topic)
    assert len(recorded["t_ns"]) >= len(got)
    assert rec.read_metadata(path)["seed"] == 2
