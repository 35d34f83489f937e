"""The run description stored in every gyro_sim MCAP: one layout, one builder.

Record
------
One MCAP Metadata record named :data:`METADATA_NAME` (``"gyro_sim"``),
written when the file is opened, holds a nested dict flattened to the
``str -> str`` map a Metadata record can hold (:func:`flatten_metadata`:
dotted keys, JSON-encoded leaves, so :func:`unflatten_metadata` gives back
exactly what was stored).

Run layout (:data:`METADATA_VERSION` 1)
---------------------------------------
Every writer of a run (``gyro-sim simulate``, the analysis synthesiser and
``sweep --mcap`` through :func:`gyro_sim.mcap.writer.write_run`, the ROS
node's recorder) builds its description with :func:`run_metadata`, so the
keys and their nesting are the same whoever wrote the file:

``gyro_sim_version`` : str
    Package version of the writer.
``metadata_version`` : int
    :data:`METADATA_VERSION`, the version of this layout.
``source`` : str
    Who wrote the run: :data:`SOURCE_SIMULATE`, :data:`SOURCE_SYNTH`,
    :data:`SOURCE_NODE`.
``seed`` : int, str or None
    The emulator seed (a ``SeedSequence`` is stored as its entropy, a str).
``config`` : dict or None
    ``EmulatorConfig.to_dict()`` nested on its dots
    (``{"n_axes": 3, "device": {"gap_m": ...}, "readout": {...}, "errors": {...}}``).
``figures`` : dict or None
    ``GyroEmulator.figures()`` nested on its dots (``figures["bandwidth_hz"]``,
    ``figures["error_model"]["white_rad2_s2"]``), SI unit-suffixed names.
``run`` : dict
    What only this source knows, nested on dots: the profile of a simulated
    run, the node name, ROS parameters, host and middleware of a live one.

Values go through :func:`gyro_sim.jsonable.to_jsonable`: numpy arrays and
scalars become lists and numbers, non-finite floats ``None``.
"""
from __future__ import annotations

import json
from numbers import Integral
from typing import Any, Mapping

from gyro_sim import __version__
from gyro_sim.jsonable import to_jsonable

__all__ = ["METADATA_NAME", "VERSION_KEY", "METADATA_VERSION", "SOURCE_SIMULATE", "SOURCE_SYNTH",
           "SOURCE_NODE", "RUN_KEYS", "flatten_metadata", "unflatten_metadata", "nest_dotted",
           "run_metadata"]

#: name of the file's Metadata record
METADATA_NAME = "gyro_sim"
#: key added to the metadata when the caller gives none
VERSION_KEY = "gyro_sim_version"
#: version of the run layout written by :func:`run_metadata`
METADATA_VERSION = 1
#: ``source`` of a ``gyro-sim simulate`` run
SOURCE_SIMULATE = "gyro-sim simulate"
#: ``source`` of a run written by :mod:`gyro_sim.runs.synth` (analysis tests, benchmarks, sweep)
SOURCE_SYNTH = "gyro_sim.runs.synth"
#: ``source`` of a recording of the ROS node
SOURCE_NODE = "gyro_sim node"
#: top-level keys of every run description, in this order
RUN_KEYS = (VERSION_KEY, "metadata_version", "source", "seed", "config", "figures", "run")


def _escape_key(key: str) -> str:
    return key.replace("\\", "\\\\").replace(".", "\\.")


def _split_key(flat_key: str) -> list[str]:
    """Split a flattened key on unescaped dots and unescape the parts."""
    parts, cur, i = [], [], 0
    while i < len(flat_key):
        c = flat_key[i]
        if c == "\\" and i + 1 < len(flat_key):
            cur.append(flat_key[i + 1])
            i += 2
            continue
        if c == ".":
            parts.append("".join(cur))
            cur = []
        else:
            cur.append(c)
        i += 1
    parts.append("".join(cur))
    return parts


def flatten_metadata(metadata: Mapping[str, Any]) -> dict[str, str]:
    """Flatten a nested dict to the ``str -> str`` map an MCAP Metadata record holds.

    Nested mappings become dotted keys (``{"a": {"b": 1}}`` -> ``{"a.b": "1"}``;
    a ``.`` or ``\\`` inside a key is escaped with ``\\``, so
    ``{"m": {"x.y": 1}}`` -> ``{"m.x\\.y": "1"}``); every leaf value, *strings
    included*, is JSON-encoded, so that :func:`unflatten_metadata` gives back
    exactly what was given (``"1"`` stays a string, ``1`` an int). numpy
    scalars/arrays become numbers/lists, tuples become lists, an empty mapping
    is stored as the leaf ``{}``, non-finite floats become ``null``
    (:func:`gyro_sim.jsonable.to_jsonable`: JSON has no NaN).

    Parameters
    ----------
    metadata : mapping
        Keys must be str.

    Returns
    -------
    dict of str to str

    Raises
    ------
    ValueError, TypeError
        A key is not a str; a value is not JSON-encodable. The message names
        the key.
    """
    out: dict[str, str] = {}
    _flatten_into(out, "", metadata)
    return out


def _flatten_into(out: dict, prefix: str, node: Mapping) -> None:
    """:func:`flatten_metadata`'s walk (a module function, not a closure that refers to itself: a node writes
    the metadata of every piece of a split recording, and each such closure was a reference cycle)."""
    for key, value in node.items():
        if not isinstance(key, str):
            where = f" (under {prefix[:-1]!r})" if prefix else ""
            raise ValueError(f"metadata key {key!r}{where}: keys must be str")
        full = prefix + _escape_key(key)
        if isinstance(value, Mapping) and value:
            _flatten_into(out, full + ".", value)
        else:
            try:
                out[full] = json.dumps(to_jsonable(dict(value) if isinstance(value, Mapping)
                                                   else value), sort_keys=True, allow_nan=False)
            except (TypeError, ValueError) as exc:
                raise TypeError(f"metadata[{full!r}]={value!r}: {exc}") from None


def unflatten_metadata(flat: Mapping[str, str]) -> dict[str, Any]:
    """Inverse of :func:`flatten_metadata` (JSON-decodes every value).

    Raises
    ------
    ValueError
        A value is not JSON, or two keys conflict; the message names the key.
    """
    out: dict[str, Any] = {}
    for key in sorted(flat):
        try:
            value = json.loads(flat[key])
        except ValueError:
            raise ValueError(f"metadata[{key!r}]={flat[key]!r}: not JSON") from None
        node = out
        parts = _split_key(key)
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ValueError(f"metadata key {key!r} conflicts with a value at {part!r}")
        if parts[-1] in node:
            raise ValueError(f"metadata key {key!r} conflicts with a nested key")
        node[parts[-1]] = value
    return out


def nest_dotted(mapping: Mapping[str, Any]) -> dict[str, Any]:
    """Split dotted keys into nested dicts, at every level: ``{"a.b": 1}`` -> ``{"a": {"b": 1}}``.

    Raises
    ------
    ValueError
        A key is both a value and a prefix (``{"a": 1, "a.b": 2}``).
    """
    out: dict[str, Any] = {}
    for key, value in mapping.items():
        node = out
        *heads, leaf = str(key).split(".")
        for head in heads:
            node = node.setdefault(head, {})
            if not isinstance(node, dict):
                raise ValueError(f"metadata key {key!r} conflicts with the value at {head!r}")
        if isinstance(value, Mapping):
            value = nest_dotted(value)
            if isinstance(node.get(leaf), dict):
                node[leaf].update(value)
                continue
        if leaf in node:
            raise ValueError(f"metadata key {key!r} conflicts with a nested key")
        node[leaf] = value
    return out


def _seed_value(seed: Any) -> int | str | None:
    if seed is None or isinstance(seed, str):
        return seed
    if isinstance(seed, Integral) and not isinstance(seed, bool):
        return int(seed)
    return str(getattr(seed, "entropy", seed))  # numpy SeedSequence, Generator, ...


def run_metadata(source: str, *, config: Any = None, figures: Mapping[str, Any] | None = None,
                 seed: Any = None, run: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The description of a run, in the one layout of every gyro_sim MCAP (see module doc).

    Parameters
    ----------
    source : str
        Who writes the run (:data:`SOURCE_SIMULATE`, :data:`SOURCE_SYNTH`,
        :data:`SOURCE_NODE`).
    config : EmulatorConfig or mapping, optional
        The emulator configuration (anything with ``to_dict()``, or its flat
        dict); stored nested on the dots of its keys.
    figures : mapping, optional
        ``GyroEmulator.figures()``; stored nested on the dots of its keys.
    seed : int, str or numpy.random.SeedSequence, optional
    run : mapping, optional
        Source-specific description (keys str, nested on dots).

    Returns
    -------
    dict
        Keys :data:`RUN_KEYS`, plain JSON values.

    Raises
    ------
    TypeError
        A value is not JSON-encodable (the message names it).
    """
    if not isinstance(source, str) or not source:
        raise TypeError(f"source={source!r}: expected a non-empty str")
    if config is not None and not isinstance(config, Mapping):
        config = config.to_dict()
    return {
        VERSION_KEY: __version__,
        "metadata_version": METADATA_VERSION,
        "source": source,
        "seed": _seed_value(seed),
        "config": None if config is None else nest_dotted(to_jsonable(dict(config))),
        "figures": None if figures is None else nest_dotted(to_jsonable(dict(figures))),
        "run": nest_dotted(to_jsonable(dict(run or {}))),
    }

