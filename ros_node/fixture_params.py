"""What the ``gyro_sim_node`` fixture's harness and its node handles share: the error a test sees, the
parameter checks and the node's command-line arguments (:mod:`ros_node.harness` starts nodes and
:mod:`ros_node.handle` drives one; both import this, neither the other's way round but harness -> handle).
"""
from __future__ import annotations

import json
import math
import signal

from ros_node import params as P

__all__ = ["GyroSimNodeError", "check_params", "parse_param_option", "ros_args", "signal_name", "finite3"]

_SPECS = {s.name: s for s in P.PARAMETERS}
#: parameters the fixture sets itself (``lockstep`` owns ``use_sim_time``)
_RESERVED = {"use_sim_time": "use lockstep=True to run the node on a harness-owned /clock",
             "lifecycle": "gyro_sim_node starts plain nodes (it waits for the first /imu)"}


class GyroSimNodeError(AssertionError):
    """A node under test misbehaved (exited, did not answer in time, rejected a command). One clear message.

    An ``AssertionError``, so pytest reports it as a test failure, not an internal error.
    """


def check_params(values: dict, where: str = "gyro_sim_node") -> dict:
    """Node parameters ``{name: value}`` checked against the node's table; typed values (floats as floats).

    Raises ValueError (one line) for an unknown name, a reserved one or a bad value.
    """
    out = {}
    for name, value in values.items():
        if name in _RESERVED:
            raise ValueError(f"{where}: {name} is set by the fixture ({_RESERVED[name]})")
        spec = _SPECS.get(name)
        if spec is None:
            raise ValueError(f"{where}: unknown node parameter {name!r} (`python -m ros_node.params` lists them; "
                             "dotted names go as **{'errors.arw': ...})")
        if spec.type is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        value = P.normalize(spec, value)
        try:
            P.check_value(spec, value)
        except ValueError as exc:
            raise ValueError(f"{where}: {exc}") from None
        out[name] = value
    return out


def parse_param_option(text: str) -> tuple[str, object]:
    """``NAME=VALUE`` of ``--gyro-sim-param`` (VALUE read as YAML, as ``-p NAME:=VALUE`` is); ValueError."""
    import yaml

    name, sep, raw = text.partition("=")
    name = name.strip()
    if not sep or not name:
        raise ValueError(f"--gyro-sim-param {text!r}: expected NAME=VALUE, e.g. rate_hz=200.0")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError as exc:
        raise ValueError(f"--gyro-sim-param {text!r}: VALUE is not YAML ({' '.join(str(exc).split())})") from None
    spec = _SPECS.get(name)
    if spec is not None and spec.type is str and not isinstance(value, str) and spec.yaml_bools is None:
        value = raw.strip()  # e.g. frame_id=123: a string parameter takes the text
    return name, check_params({name: value}, where="--gyro-sim-param")[name]


def ros_args(values: dict) -> list[str]:
    """``-p name:=value`` for checked values, typed as the node declares them (strings quoted)."""
    out = []
    for name, v in values.items():
        if isinstance(v, bool):
            text = "true" if v else "false"
        elif isinstance(v, float):
            text = repr(v)
        elif isinstance(v, int):
            text = str(v)
        else:
            text = json.dumps(str(v))  # a YAML double-quoted scalar: rcl reads it as a string
        out += ["-p", f"{name}:={text}"]
    return out


def signal_name(rc: int) -> str:
    """``"status 3"`` or ``"killed by SIGKILL"`` for a Popen return code."""
    if rc is not None and rc < 0:
        try:
            return f"killed by {signal.Signals(-rc).name}"
        except ValueError:
            return f"killed by signal {-rc}"
    return f"status {rc}"


def finite3(x, y, z, what: str = "command") -> tuple[float, float, float]:
    """Three finite floats (rad/s) or ValueError (one line)."""
    try:
        w = (float(x), float(y), float(z))
    except (TypeError, ValueError):
        raise ValueError(f"{what}({x!r}, {y!r}, {z!r}): rates must be numbers (rad/s)") from None
    if not all(math.isfinite(c) for c in w):
        raise ValueError(f"{what}({x!r}, {y!r}, {z!r}): rates must be finite (rad/s)")
    return w
