"""Start-up: the node's time to its first /imu, and ``gyro-sim --help``, each against its floor.

Measured in one run, best of ``--repeats`` (default 3), each a fresh process:

* **node**: from process start to the first ``/imu`` at a separate subscriber process, against
  the floor = a bare rclpy ``Imu`` publisher's time to its first message at the same subscriber
  (hidden mode ``--bare``) plus ``python -c "import numpy, scipy.linalg"`` (the import a physics
  node cannot avoid). Target ratio <= 1.5.
* **CLI**: ``gyro-sim --help`` against ``python -c "import numpy"``. Target ratio <= 1.5.

Loopback only, a domain per run::

    python benchmarks/bench_startup.py [--repeats 3]
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

from _common import ros_env  # benchmarks/ is the script directory

HERE = Path(__file__).resolve()
BIN = Path(sys.executable).parent


def bare() -> int:
    """Hidden mode ``--bare``: a minimal rclpy Imu publisher at 400 Hz (the floor's ROS part)."""
    import rclpy
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import Imu

    rclpy.init()
    node = rclpy.create_node("bare_publisher")
    pub = node.create_publisher(Imu, "imu", qos_profile_sensor_data)
    msg = Imu()
    node.create_timer(0.0025, lambda: pub.publish(msg))
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, Exception):  # noqa: BLE001 - SIGINT ends it
        pass
    return 0


def first_imu(cmd: list, env: dict, timeout_s: float = 60.0) -> float:
    """Seconds from starting ``cmd`` to the first /imu at a subscriber process started just before."""
    sub = subprocess.Popen([sys.executable, "-c", _SUBSCRIBER], env=env, stdout=subprocess.PIPE, text=True)
    try:
        assert sub.stdout.readline().strip() == "ready"
        t0 = time.time()
        proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            line = sub.stdout.readline().strip()  # the wall time of the first message
            if not line:
                raise RuntimeError(f"no /imu from {cmd[0]} within {timeout_s} s")
            return float(line) - t0
        finally:
            proc.send_signal(2)
            proc.wait(15)
    finally:
        sub.kill()
        sub.wait()


_SUBSCRIBER = r"""
import sys, time
import rclpy
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Imu
rclpy.init()
node = rclpy.create_node("startup_probe")
got = []
node.create_subscription(Imu, "imu", lambda m: got.append(time.time()), qos_profile_sensor_data)
print("ready", flush=True)
end = time.monotonic() + 60
while not got and time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.005)
print(got[0] if got else "", flush=True)
"""


def wall(cmd: list, env: dict) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True)
    return time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--bare", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.bare:
        return bare()
    env = ros_env(100 + os.getpid() % 100)
    py = sys.executable
    res: dict[str, list[float]] = {k: [] for k in ("node", "bare", "import_np_scipy", "help", "import_np")}
    for _ in range(args.repeats):  # interleaved, so a load change hits every row alike
        res["node"].append(first_imu([str(BIN / "gyro-sim-node")], env))
        res["bare"].append(first_imu([py, str(HERE), "--bare"], env))
        res["import_np_scipy"].append(wall([py, "-c", "import numpy, scipy.linalg"], env))
        res["help"].append(wall([str(BIN / "gyro-sim"), "--help"], env))
        res["import_np"].append(wall([py, "-c", "import numpy"], env))
    b = {k: min(v) for k, v in res.items()}
    floor = b["bare"] + b["import_np_scipy"]
    print(f"start-up, best of {args.repeats} (s): node to first /imu {b['node']:.2f}; floor {floor:.2f} "
          f"(bare publisher {b['bare']:.2f} + import numpy, scipy.linalg {b['import_np_scipy']:.2f}); "
          f"gyro-sim --help {b['help']:.2f}; import numpy {b['import_np']:.2f}")
    for name, r, lim in (("node / floor", b["node"] / floor, 1.5), ("--help / import numpy",
                                                                   b["help"] / b["import_np"], 1.5)):
        print(f"  {name:24s} {r:5.2f}  (target <= {lim}) {'PASS' if r <= lim else 'FAIL'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
