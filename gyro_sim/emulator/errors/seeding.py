"""Seeding of the error model: one independent, reproducible random stream per term.

Every random term of the model draws from its own :class:`numpy.random.Generator`
(PCG64), derived from one root :class:`numpy.random.SeedSequence` and the
term's *name*:

``child(name) = SeedSequence(entropy=root.entropy,
spawn_key=root.spawn_key + (0x6779726F, h(name)), pool_size=root.pool_size)``

with ``h`` the first 8 bytes (little endian) of SHA-256 of the UTF-8 name and
``0x6779726F`` the ASCII tag ``"gyro"``. Consequences:

* a stream depends only on the root and its name, not on which other streams
  are requested or in what order, so adding a term never changes the others;
* the extra spawn-key element keeps the named streams apart from the ordinary
  children of ``root.spawn()`` (whose keys end in a small counter).
"""
from __future__ import annotations

import hashlib
from typing import Iterable

import numpy as np

__all__ = ["spawn_generators"]

#: Fixed tag inserted in the spawn key of named streams (ASCII "gyro"); keeps
#: them apart from the children of ``SeedSequence.spawn``.
_STREAM_TAG = 0x6779726F


def _name_key(name: str) -> int:
    """First 8 bytes of SHA-256 of ``name`` as a little-endian integer."""
    digest = hashlib.sha256(name.encode("utf-8")).digest()
    return int.from_bytes(digest[:8], "little")


def spawn_generators(seed_or_seedsequence, names: Iterable[str]) -> dict[str, np.random.Generator]:
    """Independent, reproducible random streams keyed by name.

    Parameters
    ----------
    seed_or_seedsequence : int, sequence of int, numpy.random.SeedSequence or None
        Root entropy. ``None`` draws fresh OS entropy (not reproducible).
    names : iterable of str
        Stream names (e.g. ``"white"``, ``"bias_instability"``).

    Returns
    -------
    dict of str to numpy.random.Generator
        One PCG64 generator per name, derived as described in the module
        docstring: the mapping depends only on the root and the name.

    Raises
    ------
    TypeError
        A :class:`numpy.random.Generator` given as the root, or a name that is
        not a ``str``.
    """
    if isinstance(seed_or_seedsequence, np.random.SeedSequence):
        root = seed_or_seedsequence
    elif isinstance(seed_or_seedsequence, np.random.Generator):
        raise TypeError("pass a seed or a SeedSequence, not a Generator")
    else:
        root = np.random.SeedSequence(seed_or_seedsequence)
    out: dict[str, np.random.Generator] = {}
    for name in names:
        if not isinstance(name, str):
            raise TypeError(f"stream name {name!r} is not a str")
        child = np.random.SeedSequence(
            entropy=root.entropy,
            spawn_key=tuple(root.spawn_key) + (_STREAM_TAG, _name_key(name)),
            pool_size=root.pool_size,
        )
        out[name] = np.random.Generator(np.random.PCG64(child))
    return out
