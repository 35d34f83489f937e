"""One conversion of run descriptions to plain JSON values (MCAP metadata, reports, CSV cells).

:func:`to_jsonable` maps numpy arrays and scalars to lists and Python scalars,
tuples to lists, dict keys to ``str``, and non-finite floats to ``None`` (JSON
has no NaN or infinity; ``None`` reads back as "not available"). Anything else
that JSON cannot hold is refused with a ``TypeError`` naming the value, so a
description never silently turns into a ``repr``.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["to_jsonable"]


def to_jsonable(obj):
    """``obj`` as nested dict/list/str/int/float/bool/None, ready for ``json.dumps(allow_nan=False)``.

    Examples
    --------
    >>> to_jsonable({"f_hz": np.float64(400.0), "x": np.array([1, 2]), "bad": float("nan")})
    {'f_hz': 400.0, 'x': [1, 2], 'bad': None}
    """
    if obj is None or isinstance(obj, (str, bool)):
        return obj
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return to_jsonable(obj.item())
    if isinstance(obj, int):
        return obj
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    raise TypeError(f"value {obj!r} of type {type(obj).__name__} is not JSON-encodable")
