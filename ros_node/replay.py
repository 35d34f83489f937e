"""Re-publish an MCAP recording with its original timing (like ``ros2 bag play``).

Messages are published as the recorded CDR bytes (``Publisher.publish(bytes)``), so what
goes on the wire is exactly what was recorded. Each topic gets a publisher of its recorded
type and QoS (the channel's ``offered_qos_profiles``; best effort for sensor topics without
it). Timing follows the recorded log times, scaled by ``rate``. With ``clock=True`` the
recording's time is also published on ``/clock`` (100 Hz), so a node with
``use_sim_time:=true`` runs on the recorded time base.

Topics are published by their recorded names (a namespaced node's ``/robot1/imu``), or with
the recording's namespace stripped (``--strip-namespace``) or replaced (``--namespace NS``); the
namespace is the one the node recorded in its metadata (``run.topics.namespace``). Global topics
(``/diagnostics``, ``/clock``) keep their names.

A split recording's pieces (``<base>_<k>.mcap``) given as their directory or a glob play as one
run: ordered by piece index and checked contiguous (:func:`run_files`).

Before ROS is set up, ``gyro-sim replay`` checks the file (exists, is MCAP),
the ``--topics`` (each must be in the file; the message lists the ones it
has), the options, and that the messages fit in memory (they are held for
the timing: the recording's uncompressed size plus
:data:`_BYTES_PER_MESSAGE` each, within
:data:`gyro_sim.validation.MEMORY_FRACTION` of the available memory) and that
one pass lasts at most :data:`MAX_PLAYBACK_S`.
"""
from __future__ import annotations

import math
import os
import re
import time

from ros_node import recorder as R

SENSOR_TOPICS = {"/imu", "/imu_truth", "/angular_rate_cmd"}
#: longest playback of one pass (s of wall time: the recording's span / --rate)
MAX_PLAYBACK_S = 30 * 86400.0
#: Python overhead per held message (tuple, bytes object, ints) beyond its CDR bytes
_BYTES_PER_MESSAGE = 200


def _qos_of(topic: str, metadata: dict):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    text = metadata.get("offered_qos_profiles", "")
    rel = re.search(r"reliability:\s*(\w+)", text)
    depth = re.search(r"depth:\s*(\d+)", text)
    if rel:
        reliable = rel.group(1) in ("1", "reliable")
    else:
        reliable = topic not in SENSOR_TOPICS
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=max(int(depth.group(1)) if depth else 10, 10),
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.VOLATILE,
    )


def run_files(path) -> list[str]:
    """The files of ``path``: the file itself, or the pieces of a split recording given as a directory or a
    glob, in piece order and checked contiguous (:func:`gyro_sim.mcap.pieces.run_pieces`; one-line
    ``UserError`` otherwise)."""
    text = os.fspath(path)
    if os.path.isdir(text) or (set("*?[") & set(text) and not os.path.isfile(text)):
        from gyro_sim.mcap.pieces import run_pieces

        return [str(p) for p in run_pieces(text)]
    return [text]


def _check_file(path, topics) -> None:
    """The file (or each piece) is MCAP, the run has the requested topics and fits in memory (one-line
    ``UserError`` otherwise)."""
    from gyro_sim import mcap as rec
    from gyro_sim.cli.app import check_input_file
    from gyro_sim.validation import UserError, check_memory

    files = run_files(path)
    present = {}
    for f in files:
        check_input_file(f, "MCAP", "an MCAP recording")
        present.update(rec.list_topics(f))  # InputFileError: one line naming the file
    has = ", ".join(sorted(present)) or "no topics (the file is empty or ends before its first channel)"
    missing = [t for t in (topics or ()) if t not in present]
    if missing:
        raise UserError(f"--topics {' '.join(missing)}: not in {path}; it has {has}")
    check_memory(sum(_held_bytes(f) for f in files), f"replaying {path}",
                 "replay fewer --topics or a shorter recording")


def _held_bytes(path) -> float:
    """Memory of all messages held for replay: uncompressed chunks + per-message overhead (summary),
    else 4x the file size."""
    from mcap.reader import make_reader

    try:
        with open(path, "rb") as fh:
            summary = make_reader(fh).get_summary()
        n = summary.statistics.message_count
        return sum(ci.uncompressed_size for ci in summary.chunk_indexes) + _BYTES_PER_MESSAGE * n
    except Exception:  # noqa: BLE001 - no usable summary (killed writer): estimate from the size
        return 4.0 * os.path.getsize(path)


def load(path, topics=None):
    """Messages sorted by log time (stable) and {topic: (schema name, channel metadata)}; the pieces of a
    split recording (a directory or a glob) one after the other, in piece order."""
    from gyro_sim import mcap as rec

    _check_file(path, topics)
    msgs, channels = [], {}
    for f in run_files(path):
        for m in rec.read_serialized(f, topics, warn=False):  # tolerant: a truncated file up to its cut
            msgs.append((m.log_time_ns, m.topic, m.data))
            if m.topic not in channels:
                channels[m.topic] = (m.msgtype, dict(m.channel.metadata))
    if topics:
        missing = [t for t in topics if t not in channels]
        if missing:
            raise ValueError(f"{path}: no readable messages on {', '.join(missing)} (the file is truncated)")
    msgs.sort(key=lambda m: m[0])
    return msgs, channels


def _sleep_until(deadline: float) -> None:
    while True:
        dt = deadline - time.monotonic()
        if dt <= 0:
            return
        time.sleep(dt if dt < 0.002 else dt - 0.001)


def recorded_namespace(path) -> str:
    """The namespace the node recorded under (``run.topics.namespace``; ``/`` for other files)."""
    from gyro_sim import mcap as rec

    try:
        first = run_files(path)[0]
        return (rec.read_metadata(first).get("run") or {}).get("topics", {}).get("namespace") or "/"
    except Exception:  # noqa: BLE001 - a foreign file: no namespace of its own
        return "/"


def remap_namespace(prepared, old_ns: str, new_ns: str):
    """``(msgs, channels)`` with every topic under ``old_ns`` moved to ``new_ns`` ('' = the root)."""
    from gyro_sim.validation import UserError

    new = (new_ns or "").rstrip("/")
    if new and not re.fullmatch(r"(/[A-Za-z][A-Za-z0-9_]*)+", new):
        raise UserError(f"--namespace {new_ns!r}: not a ROS namespace (e.g. /robot2)")
    old = old_ns.rstrip("/")

    def move(topic: str) -> str:
        if old and (topic == old or topic.startswith(old + "/")):
            return new + topic[len(old):]
        return topic if old or topic in GLOBAL_TOPICS else new + topic

    msgs, channels = prepared
    return [(t, move(topic), data) for t, topic, data in msgs], {move(k): v for k, v in channels.items()}


#: topics that stay where they are under any namespace
GLOBAL_TOPICS = {"/diagnostics", "/clock", "/rosout", "/tf", "/tf_static"}


def check_options(rate: float, delay_s: float = 0.0, wait_for_subscribers: int = 0) -> None:
    """Playback options: one-line ``ValueError`` naming the option."""
    if not (math.isfinite(rate) and rate > 0):
        raise ValueError(f"--rate {rate}: must be a finite number > 0")
    if not (math.isfinite(delay_s) and delay_s >= 0):
        raise ValueError(f"--delay {delay_s}: must be a finite number of seconds >= 0")
    if wait_for_subscribers < 0:
        raise ValueError(f"--wait-for-subscribers {wait_for_subscribers}: must be >= 0")


def prepare(path, rate: float = 1.0, topics=None):
    """Load and check a recording for :func:`play` (no ROS needed): ``(msgs, channels)``."""
    msgs, channels = load(path, topics)
    if not msgs:
        raise ValueError(f"{path}: no messages to replay (the file is empty or ends before its first message)")
    span_s = (msgs[-1][0] - msgs[0][0]) / 1e9
    if span_s / rate > MAX_PLAYBACK_S:
        raise ValueError(f"--rate {rate:g}: one pass over {span_s:.4g} s of recording would take "
                         f"{span_s / rate:.4g} s, more than {MAX_PLAYBACK_S:g} s; raise --rate")
    return msgs, channels


def play(path, rate: float = 1.0, topics=None, loop: bool = False, clock: bool = False,
         wait_for_subscribers: int = 0, delay_s: float = 0.0, context=None, log=print,
         should_stop=lambda: False, prepared=None) -> int:
    """Publish the recording; returns the number of messages published.

    ``prepared`` is the result of :func:`prepare` (else the file is loaded here)."""
    import rclpy
    from builtin_interfaces.msg import Time
    from rosgraph_msgs.msg import Clock

    check_options(rate, delay_s, wait_for_subscribers)
    msgs, channels = prepared if prepared is not None else prepare(path, rate, topics)
    node = rclpy.create_node("gyro_sim_replay", context=context)
    try:
        pubs = {}
        for topic, (schema, meta) in channels.items():
            pubs[topic] = node.create_publisher(R.message_class(schema), topic, _qos_of(topic, meta))
        clock_pub = node.create_publisher(Clock, "/clock", 10) if clock else None
        if wait_for_subscribers:
            end = time.monotonic() + 30.0
            while not all(p.get_subscription_count() >= wait_for_subscribers for p in pubs.values()):
                if time.monotonic() > end or should_stop():
                    raise ValueError(f"no subscriber matched within 30 s on {', '.join(pubs)}")
                time.sleep(0.01)
        if delay_s > 0:
            time.sleep(delay_s)
        t_first = msgs[0][0]
        span = (msgs[-1][0] - t_first) / 1e9
        log(f"replaying {len(msgs)} messages on {len(pubs)} topics ({span:.2f} s of recording) "
            f"at x{rate:g} from {path}")
        n = 0
        while True:
            wall0 = time.monotonic()
            last_clock = None
            for t, topic, data in msgs:
                if should_stop():
                    return n
                _sleep_until(wall0 + (t - t_first) / 1e9 / rate)
                if clock_pub is not None and (last_clock is None or t - last_clock >= 10_000_000):
                    s, ns = divmod(t, 1_000_000_000)
                    clock_pub.publish(Clock(clock=Time(sec=s, nanosec=ns)))
                    last_clock = t
                pubs[topic].publish(data)
                n += 1
            if not loop:
                break
        time.sleep(0.2)  # let the last samples leave before the publishers go
        return n
    finally:
        node.destroy_node()


def _print_out(line: str) -> None:
    """``print`` whose failure (stdout on a full disk) names standard output in the CLI's error line."""
    from gyro_sim.validation import STDOUT_NAME, naming_path

    with naming_path(STDOUT_NAME):
        print(line, flush=True)


def main(args) -> int:
    """``gyro-sim replay`` (see ros_node.cli)."""
    import signal

    from ros_node.rosenv import ensure_ros_env

    check_options(args.rate, args.delay, args.wait_for_subscribers)
    prepared = prepare(args.mcap, rate=args.rate, topics=args.topics)  # file errors before any ROS set-up
    if getattr(args, "strip_namespace", False) or getattr(args, "namespace", None) is not None:
        prepared = remap_namespace(prepared, recorded_namespace(args.mcap), "" if args.strip_namespace
                                   else args.namespace)
    ensure_ros_env()  # before rclpy is imported
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    stop = {"flag": False}

    def on_signal(signum, frame):
        stop["flag"] = True

    rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)
    old = signal.signal(signal.SIGINT, on_signal), signal.signal(signal.SIGTERM, on_signal)
    try:
        n = play(args.mcap, rate=args.rate, topics=args.topics, loop=args.loop, clock=args.clock,
                 wait_for_subscribers=args.wait_for_subscribers, delay_s=args.delay,
                 should_stop=lambda: stop["flag"], prepared=prepared, log=_print_out)
        _print_out(f"published {n} messages")
        return 0
    finally:
        signal.signal(signal.SIGINT, old[0])
        signal.signal(signal.SIGTERM, old[1])
        rclpy.try_shutdown()
