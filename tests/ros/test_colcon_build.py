"""`colcon build` of a copy of this package in a throw-away workspace, and the node it installs.

Regression test for issue 8: colcon-python-setup-py reads ``setup.py --dry-run`` back with
``ast.literal_eval``, so a static ``requires-python`` in pyproject.toml (which setuptools
turns into a ``SpecifierSet`` object) broke ``colcon build``.  colcon runs from this venv
(colcon-core, colcon-ros, colcon-python-setup-py from the ``[test]`` extra); nothing is
fetched from the network.
"""
from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import NodeProcess, ros_base_env

pytestmark = [pytest.mark.ros, pytest.mark.timeout(120)]

ROOT = Path(__file__).resolve().parents[2]
PKG_FILES = ("package.xml", "setup.py", "setup.cfg", "pyproject.toml", "README.md")
PKG_DIRS = ("resource", "gyro_sim", "ros_node", "share")
IGNORE = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info", "build", ".venv", ".git")
SITE = f"lib/python{sys.version_info.major}.{sys.version_info.minor}/site-packages"


def _colcon() -> list[str]:
    exe = Path(sys.prefix) / "bin" / "colcon"
    assert exe.is_file(), f"{exe} missing: install the [test] extra (make setup)"
    return [str(exe)]


class Workspace:
    def __init__(self, ws: Path):
        self.ws = ws
        self.src = ws / "src"
        self.build = ws / "build"
        self.install = ws / "install"
        self.log = ws / "log"
        self.pkg = self.install / "gyro_sim"
        self.site = self.pkg / SITE


@pytest.fixture(scope="module")
def colcon_ws(tmp_path_factory) -> Workspace:
    """Copy the package into ws/src/gyro_sim and `colcon build` it once for this module."""
    w = Workspace(tmp_path_factory.mktemp("colcon") / "ws")
    dst = w.src / "gyro_sim"
    dst.mkdir(parents=True)
    for name in PKG_FILES:
        shutil.copy2(ROOT / name, dst / name)
    for name in PKG_DIRS:
        shutil.copytree(ROOT / name, dst / name, ignore=IGNORE)

    env = dict(os.environ)
    env["COLCON_HOME"] = str(w.ws / ".colcon_home")  # no user defaults/mixins leak in
    env["PIP_NO_INDEX"] = "1"  # nothing may be downloaded
    env["PATH"] = os.path.dirname(sys.executable) + os.pathsep + env.get("PATH", "")
    cmd = _colcon() + ["--log-base", str(w.log), "build",
                       "--base-paths", str(w.src),
                       "--build-base", str(w.build),
                       "--install-base", str(w.install),
                       "--event-handlers", "console_direct+"]
    t0 = time.monotonic()
    r = subprocess.run(cmd, cwd=w.ws, env=env, capture_output=True, text=True, timeout=100)
    w.build_seconds = time.monotonic() - t0
    assert r.returncode == 0, f"colcon build failed ({r.returncode}):\n{r.stdout[-6000:]}\n{r.stderr[-6000:]}"
    assert "Finished <<< gyro_sim" in r.stdout + r.stderr, r.stdout[-3000:]
    return w


def install_env(w: Workspace, domain_id: int) -> dict:
    """The install space on top of the venv's ROS wheels, as sourcing install/setup.sh gives."""
    env = ros_base_env(domain_id)
    env["AMENT_PREFIX_PATH"] = os.pathsep.join([str(w.pkg), sys.prefix])
    env["PYTHONPATH"] = os.pathsep.join(p for p in [str(w.site), env.get("PYTHONPATH", "")] if p)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_DOMAIN_ID"] = str(domain_id)
    return env


def test_setup_py_dry_run_is_literal_evaluable():
    """What colcon-python-setup-py does: no SpecifierSet, and the 3.11 floor survives as a str."""
    import tomllib

    from colcon_python_setup_py.package_identification.python_setup_py import get_setup_information

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert "requires-python" not in project, "a static requires-python breaks colcon build (README)"
    info = get_setup_information(ROOT / "setup.py", env=dict(os.environ))
    assert info["metadata"]["name"] == "gyro_sim"
    assert info["python_requires"] == ">=3.11" and isinstance(info["python_requires"], str)


def test_colcon_installs_the_ament_layout(colcon_ws):
    w = colcon_ws
    exe = w.pkg / "lib" / "gyro_sim" / "node"
    assert exe.is_file(), sorted(p.name for p in (w.pkg / "lib").rglob("*"))
    assert os.access(exe, os.X_OK), f"{exe} is not executable"
    assert exe.read_text().startswith("#!")
    share = w.pkg / "share"
    assert (share / "gyro_sim" / "package.xml").is_file()
    assert (share / "ament_index" / "resource_index" / "packages" / "gyro_sim").is_file()
    params = share / "gyro_sim" / "config" / "gyro_sim.params.yaml"
    assert params.read_text() == (ROOT / "ros_node" / "config" / "gyro_sim.params.yaml").read_text()
    assert (w.site / "gyro_sim" / "__init__.py").is_file()
    presets = sorted(p.name for p in (share / "gyro_sim" / "devices").glob("*.yaml"))
    assert presets == sorted(p.name for p in (ROOT / "share" / "gyro_sim" / "devices").glob("*.yaml")), presets
    assert (w.site / "gyro_sim" / "mcap" / "msg" / "sensor_msgs__Imu.msg").is_file()
    assert (w.site / "ros_node" / "node.py").is_file()
    # the Python floor reaches the installed metadata too
    pkg_info = next(w.site.glob("gyro_sim-*.egg-info")) / "PKG-INFO"
    assert "Requires-Python: >=3.11" in pkg_info.read_text()
    # colcon-core's sh scripts (what README documents); no setup.bash without colcon-bash
    for name in ("setup.sh", "local_setup.sh"):
        assert (w.install / name).is_file(), name


def test_install_setup_sh_puts_the_install_space_first(colcon_ws):
    w = colcon_ws
    script = f". '{w.install}/setup.sh' && printf '%s\\n%s\\n' \"$AMENT_PREFIX_PATH\" \"$PYTHONPATH\""
    env = dict(os.environ)
    env["AMENT_PREFIX_PATH"] = sys.prefix
    env.pop("PYTHONPATH", None)
    r = subprocess.run(["sh", "-c", script], env=env, capture_output=True, text=True, timeout=30)
    assert r.returncode == 0, r.stderr
    ament, pypath = r.stdout.splitlines()[:2]
    assert ament.split(os.pathsep)[:2] == [str(w.pkg), sys.prefix], ament
    assert pypath.split(os.pathsep)[0] == str(w.site), pypath


def test_colcon_installed_node_publishes_imu(colcon_ws, ros):
    import rclpy
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import Imu

    w = colcon_ws
    env = install_env(w, ros.domain_id)

    # this env imports the colcon-installed code, and ament resolves gyro_sim to the install space
    probe = ("import gyro_sim, ros_node.node; "
             "from ament_index_python.packages import get_package_prefix as p; "
             "from gyro_sim.design.presets import PRESETS_DIR; print(PRESETS_DIR); "
             "print(gyro_sim.__file__); print(ros_node.node.__file__); print(p('gyro_sim'))")
    # cwd outside the repo: `python -c` puts the cwd first on sys.path
    r = subprocess.run([sys.executable, "-c", probe], env=env, cwd=w.ws, capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0, r.stderr
    presets, core, node_mod, prefix = r.stdout.splitlines()[-4:]
    assert Path(presets).is_relative_to(w.pkg), presets  # the device presets of this install
    assert Path(core).is_relative_to(w.site), core
    assert Path(node_mod).is_relative_to(w.site), node_mod
    assert Path(prefix) == w.pkg, prefix

    got: list = []
    ros.node.create_subscription(Imu, "/imu", got.append, qos_profile_sensor_data)

    exe = w.pkg / "lib" / "gyro_sim" / "node"
    # PYTHONVERBOSE: the node's own log says where every module was loaded from
    node = NodeProcess([str(exe), "--ros-args", "-p", "rate_hz:=200.0"], dict(env, PYTHONVERBOSE="1"),
                       ros.tmp_path / "colcon_node.log")
    ros.processes.append(node)
    ros.spin_until(lambda: len(got) >= 20, 40.0, "20 /imu messages from the colcon-installed node")
    assert node.alive()
    assert all(isinstance(m, Imu) for m in got)
    assert got[-1].header.frame_id == "imu_link"

    rc = node.stop(signal.SIGINT)
    log = node.log_path.read_text(errors="replace")
    assert rc == 0, f"exit status {rc} after SIGINT\n{log[-3000:]}"
    loaded = [line for line in log.splitlines()
              if line.startswith("# code object from") and ("/gyro_sim/" in line or "/ros_node/" in line)]
    assert loaded, "no gyro_sim/ros_node imports in the node's verbose log"
    outside = [line for line in loaded if str(w.site) not in line]
    assert not outside, f"node imported code from outside the install space: {outside[:5]}"
    assert rclpy.ok(context=ros.context)
