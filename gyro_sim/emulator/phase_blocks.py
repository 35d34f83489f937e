"""A phase that is one function of the period count, however a run is split into calls.

The phase of period ``k`` is ``phi_k = phi_b + s j`` (one product and one sum in floating point) for
``k = b P + j``, ``0 <= j < P`` with ``P =`` :data:`PHASE_BLOCK` periods and ``s`` the phase step of
one period; ``phi_b`` is the exact ``(phi_(b-1) + P s) mod 2 pi`` (rational arithmetic on the floats'
values, 2 pi to 60 digits, rounded once). A batch of ``n`` periods and ``n`` one-period calls
therefore give the same phases bit for bit. Within a block the phase is unreduced
(``|phi| < 2 pi + P |s|``: rounding bounded, not accumulated; ``cos``/``sin`` reduce exactly); each
block start rounds once (<= 4.4e-16 rad), and no error of a float ``2 pi`` accumulates.

Used by the open-loop carrier phase (:class:`~gyro_sim.emulator.output_rate.PeriodState`, module
docstring "Carrier phase") and the vibration tone (:class:`~gyro_sim.emulator.environment.ToneClock`).
"""
from __future__ import annotations

import math
from fractions import Fraction

import numpy as np

__all__ = ["PHASE_BLOCK", "block_start", "block_starts", "phases"]

#: periods per block of a phase (module docstring)
PHASE_BLOCK = 1024
#: 2 pi to 60 digits, for the exact reduction of the phase at each block start
_TWO_PI = 2 * Fraction("3.14159265358979323846264338327950288419716939937510582097494459")


def block_start(base: float, step: float) -> float:
    """The next block's first phase, ``(base + PHASE_BLOCK step) mod 2 pi`` from the floats' exact
    values, rounded once (rad)."""
    x = Fraction(base) + PHASE_BLOCK * Fraction(step)
    return float(x - _TWO_PI * math.floor(x / _TWO_PI))


def block_starts(base: np.ndarray, step: np.ndarray) -> np.ndarray:
    """:func:`block_start` of each element of ``base (a,)`` with its ``step (a,)``."""
    return np.array([block_start(b, s) for b, s in zip(base.tolist(), step.tolist(), strict=True)])


def phases(base: np.ndarray, j0: int, step: np.ndarray, n: int):
    """The phases of the next ``n + 1`` periods ``(a, n + 1)`` from the block start ``base (a,)``,
    ``j0`` periods into its block, at ``step (a,)`` rad a period, and the state after ``n`` periods:
    ``(phases, base, j)``."""
    j = np.arange(j0, j0 + n + 1)
    blk = j // PHASE_BLOCK
    bases = [base]
    for _ in range(int(blk[-1])):
        bases.append(block_starts(bases[-1], step))
    jf = (j - blk * PHASE_BLOCK).astype(float)
    if len(bases) == 1:
        ph = base[:, None] + step[:, None] * jf
    else:
        ph = np.stack(bases, axis=1)[:, blk] + step[:, None] * jf
    return ph, bases[-1], int(j[-1] - blk[-1] * PHASE_BLOCK)
