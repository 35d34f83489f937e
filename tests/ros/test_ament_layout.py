"""The install layout is what `ros2 run gyro_sim node` resolves, for editable and wheel installs."""
from __future__ import annotations

import os
import stat
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def test_ament_index_finds_the_node_executable(ament_prefix):
    from ament_index_python.packages import get_package_prefix, get_package_share_directory

    prefix = Path(get_package_prefix("gyro_sim"))
    exe = prefix / "lib" / "gyro_sim" / "node"
    assert exe.is_file(), exe
    assert os.access(exe, os.X_OK), f"{exe} is not executable"
    assert exe.read_text().startswith("#!"), "no shebang"
    share = Path(get_package_share_directory("gyro_sim"))
    assert (share / "package.xml").is_file()
    assert (share / "config" / "gyro_sim.params.yaml").is_file()
    assert (prefix / "share" / "ament_index" / "resource_index" / "packages" / "gyro_sim").is_file()
    # never a console script named `node` (it would shadow Node.js)
    assert not (Path(sys.executable).parent / "node").exists()


def test_installed_params_file_is_the_shipped_one(ament_prefix):
    from ament_index_python.packages import get_package_share_directory

    installed = Path(get_package_share_directory("gyro_sim")) / "config" / "gyro_sim.params.yaml"
    assert installed.read_text() == (ROOT / "ros_node" / "config" / "gyro_sim.params.yaml").read_text(), \
        "installed params file is stale: run `make setup`"


def test_cli_imports_without_rclpy():
    code = ("import sys; import gyro_sim.cli.app as c; c.build_parser(); "
            "assert 'rclpy' not in sys.modules, 'rclpy imported eagerly'; print('ok')")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "ok" in r.stdout, r.stderr


def test_core_never_names_the_ros_layer():
    """Data flows one way: no module of the core imports or names ``ros_node`` or rclpy."""
    offenders = [str(p.relative_to(ROOT)) for p in (ROOT / "gyro_sim").rglob("*.py")
                 if "ros_node" in p.read_text() or "import rclpy" in p.read_text()]
    assert offenders == []


def _imported(path: Path) -> set[str]:
    """Every module ``path`` imports (at any level of the file, relative imports resolved), and each
    ``from M import N`` as ``M.N`` too (N may be a module)."""
    import ast

    pkg = list(path.relative_to(ROOT).with_suffix("").parts[:-1])
    out = set()
    for n in ast.walk(ast.parse(path.read_text())):
        if isinstance(n, ast.Import):
            out.update(a.name for a in n.names)
        elif isinstance(n, ast.ImportFrom):
            base = ".".join(pkg[:len(pkg) - n.level + 1] + ([n.module] if n.module else [])) if n.level \
                else n.module
            out.add(base)
            out.update(f"{base}.{a.name}" for a in n.names)
    return out


#: module pairs that import each other no more (issue 19): each reads one way, first -> second
ONE_WAY = [("gyro_sim/analysis/sweep_exec.py", "gyro_sim/analysis/sweep.py"),
           ("ros_node/cli.py", "ros_node/replay.py"), ("ros_node/node.py", "ros_node/lifecycle.py"),
           ("ros_node/harness.py", "ros_node/handle.py")]


@pytest.mark.parametrize("first, second", ONE_WAY, ids=[f"{a.rsplit('/', 1)[1]}->{b.rsplit('/', 1)[1]}"
                                                        for a, b in ONE_WAY])
def test_import_pairs_read_one_way(first, second):
    back = first[:-3].replace("/", ".")
    assert back not in _imported(ROOT / second), f"{second} imports {back}: the pair is a circle again"


def test_ros_commands_come_from_the_entry_point_group():
    from gyro_sim.cli import app

    plugins = app.command_plugins()
    assert [m.__name__ for m in plugins] == ["ros_node.cli"]
    help_text = app.build_parser().format_help()
    assert "demo" in help_text and "replay" in help_text


@pytest.mark.timeout(600)
def test_wheel_carries_the_ament_data_files(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps", "-w", str(tmp_path), "-q"],
        capture_output=True, text=True, timeout=580, cwd=tmp_path,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    wheels = list(tmp_path.glob("gyro_sim-*.whl"))
    assert len(wheels) == 1, wheels
    with zipfile.ZipFile(wheels[0]) as z:
        infos = {i.filename: i for i in z.infolist()}
    data = [n for n in infos if ".data/data/" in n]
    by_suffix = {n.split(".data/data/", 1)[1]: infos[n] for n in data}
    assert "lib/gyro_sim/node" in by_suffix, sorted(by_suffix)
    mode = by_suffix["lib/gyro_sim/node"].external_attr >> 16
    assert mode & stat.S_IXUSR, oct(mode)
    assert "share/ament_index/resource_index/packages/gyro_sim" in by_suffix
    assert "share/gyro_sim/package.xml" in by_suffix
    assert "share/gyro_sim/config/gyro_sim.params.yaml" in by_suffix
    assert not any(n.endswith(".data/scripts/node") for n in infos)
    assert any(n.startswith("ros_node/") and n.endswith("node.py") for n in infos)
