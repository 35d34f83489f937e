"""``gyro-sim demo`` and ``gyro-sim replay``. rclpy is imported only inside the commands."""
from __future__ import annotations

import sys

from ros_node.rosenv import ensure_ros_env  # also the commands' (its own module: no import circle)

__all__ = ["register", "main", "ensure_ros_env"]


def _demo(args) -> int:
    from ros_node import demo

    demo.check_args(args.duration, args.out_dir, args.rate_hz)  # before any ROS set-up
    ensure_ros_env()
    return demo.run(duration_s=args.duration, out_dir=args.out_dir, rate_hz=args.rate_hz)


def _replay(args) -> int:
    from ros_node import replay

    return replay.main(args)  # checks the file, topics and options before ROS is set up


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "demo",
        help="run the ROS 2 node on the built-in rate profile, record MCAP, print a summary",
        description="Starts the gyro_sim node (separate process, record:=true), publishes a "
        "profile of steps and sines on all three axes to angular_rate_cmd, stops the node with "
        "SIGINT and prints commanded vs measured rate, noise and the MCAP path.",
    )
    p.add_argument("--duration", type=float, default=20.0, help="profile length [s] (default 20)")
    p.add_argument("--out-dir", default="recordings", help="where the MCAP goes (default recordings/)")
    p.add_argument("--rate-hz", type=float, default=400.0, help="node output rate [Hz] (default 400)")
    p.set_defaults(func=_demo)

    r = subparsers.add_parser(
        "replay",
        help="re-publish an MCAP recording with its original timing (like ros2 bag play)",
        description="Publishes the recorded CDR messages with their recorded types, QoS and "
        "timing. A node pointed at a replayed ground-truth topic re-emulates it.",
    )
    r.add_argument("mcap", help="recording (.mcap), or the directory or a glob of a split recording's pieces "
                   "<base>_<k>.mcap (played as one run, in piece order)")
    r.add_argument("--rate", type=float, default=1.0, help="playback speed factor (default 1.0)")
    r.add_argument("--topics", nargs="+", default=None, help="only these topics (default: all)")
    r.add_argument("--loop", action="store_true", help="play again and again until interrupted")
    r.add_argument("--clock", action="store_true", help="also publish the recording's time on /clock")
    r.add_argument("--wait-for-subscribers", type=int, default=0, metavar="N",
                   help="before playing, wait until every topic has N subscribers (default 0)")
    r.add_argument("--delay", type=float, default=0.0, help="sleep this long before playing [s]")
    ns = r.add_mutually_exclusive_group()
    ns.add_argument("--strip-namespace", action="store_true",
                    help="publish /robot1/imu as /imu (the recording's namespace removed; default: as recorded)")
    ns.add_argument("--namespace", default=None, metavar="NS",
                    help="publish under NS instead of the recorded namespace (/robot1/imu -> NS/imu)")
    r.set_defaults(func=_replay)


def main(argv=None) -> int:
    """``python -m ros_node.cli demo|replay ...``: the same commands without the rest of gyro-sim."""
    from gyro_sim.cli.app import _Parser, dispatch

    parser = _Parser(prog="gyro-sim")
    register(parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser))
    return dispatch(parser, argv)


if __name__ == "__main__":
    sys.exit(main())
