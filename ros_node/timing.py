"""Sensor timing of the node: the sample grid on the node clock, the stamp, bursts.

A real IMU samples on its own oscillator and its driver stamps what it receives. Three read-only
node parameters model that; all default to the ideal sensor (grid = node clock, stamp = sample
time, one message per sample), for which the node takes its plain path and none of this runs per
sample.

Sample grid (``sample_clock_ppm``)
----------------------------------
The emulator steps ``1 / rate_hz`` of *sensor* time per sample. The sensor clock runs
``sample_clock_ppm`` fast, so in node time sample ``k`` is due at

    grid(k) = t0 + floor(k * 10**21 / rate_phz)   [ns],
    rate_phz = rate_uhz * 10**6 + round(rate_uhz * ppm),   rate_uhz = round(rate_hz * 10**6)

i.e. the node-time rate ``rate_hz (1 + ppm 1e-6)`` in integer pico-hertz (resolution 1e-6 ppm at
1 Hz), and the grid in exact integer arithmetic: no rounding accumulates. With ``ppm = 0`` this is
the plain grid ``t0 + floor(k * 10**15 / rate_uhz)`` (the node uses that form then).

Stamp (``stamp_source``)
------------------------
``sample_time``: ``header.stamp = grid(k)``. ``receive_time``: ``header.stamp = grid(k) + latency_s
+ J_k``, ``J_k`` i.i.d. exponential with mean ``latency_jitter_s`` (one-sided, mean = standard
deviation = ``latency_jitter_s``), drawn from its own stream ``SeedSequence(seed,
spawn_key=(TIMING_STREAM,))`` -- never the emulator's. A link does not reorder: a stamp is raised
to 1 ns after the previous one when the jitter would put it earlier (rare unless the jitter is
comparable to the period). The message is published at its stamp, not before: samples wait in
a queue, and the pacer wakes for the next release as well as for the next grid point.

Bursts (``publish_batch = B``)
------------------------------
Samples ``k = jB+1 .. (j+1)B`` form a block (as a driver reading a FIFO at its watermark); the block
is published back-to-back when its last sample is released (its grid time, or its receive stamp),
so a burst of ``B`` messages leaves every ``B`` periods, each message with its own stamp. A skip
(``max_catchup_s``) closes the open block early.

The recording keeps the true sample time: ``/gyro_sim/true_rate`` (and the other internals) are
stamped with ``grid(k)``, ``/imu`` with the chosen stamp; both are written when the sample is
published, so the two topics always hold the same samples in the same order.
"""
from __future__ import annotations

from collections import deque

import numpy as np

_NS = 1_000_000_000
#: spawn key of the latency-jitter stream (ASCII "TIME"): a child of the node seed the emulator never uses
TIMING_STREAM = 0x54494D45


def grid_fraction(rate_hz: float, ppm: float) -> tuple[int, int]:
    """``(num, den)`` of the node-time sample grid: ``grid(k) = t0 + k * num // den`` (ns).

    Parameters
    ----------
    rate_hz : float
        Nominal output rate = the sensor-time sample rate (Hz).
    ppm : float
        Sensor clock offset (ppm): positive = samples come more often in node time.

    Examples
    --------
    >>> grid_fraction(400.0, 0.0)
    (1000000000000000, 400000000)
    >>> num, den = grid_fraction(200.0, 2000.0)
    >>> 20 * _NS * den // num   # samples due in 20 s of node time
    4008
    """
    rate_uhz = round(rate_hz * 1_000_000)
    if ppm == 0:
        return _NS * 1_000_000, rate_uhz
    return _NS * 10**12, rate_uhz * 1_000_000 + round(rate_uhz * ppm)


def is_ideal(values) -> bool:
    """True if the node parameters ``values`` ask for the ideal sensor timing (the plain, fast path)."""
    return values["stamp_source"] == "sample_time" and values["publish_batch"] == 1


class OutputStage:
    """What a driver does between the sensor and the topic: stamp, hold until received, burst.

    Parameters
    ----------
    stamp_source : {"sample_time", "receive_time"}
    latency_s : float
        Fixed latency (s), receive_time only.
    latency_jitter_s : float
        Mean of the exponential jitter (s), receive_time only.
    batch : int
        Samples per burst (>= 1).
    seed : int
        Node seed; the jitter stream is its child ``spawn_key=(TIMING_STREAM,)``.

    Notes
    -----
    A sample is a tuple ``(stamp_ns, grid_ns, rate, in_phase, quadrature, drive_amplitude, true_rate)``
    (rows as lists, rad/s and m). :meth:`add` takes the samples of one tick, :meth:`due` returns
    the blocks whose release time has come, in order. Single-threaded (the pacer's).
    """

    def __init__(self, stamp_source: str, latency_s: float, latency_jitter_s: float, batch: int, seed: int):
        self.receive = stamp_source == "receive_time"
        self.latency_ns = int(round(latency_s * _NS))
        self.jitter_mean_ns = float(latency_jitter_s) * _NS
        self.batch = int(batch)
        self._rng = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(TIMING_STREAM,)))
        self._last_stamp: int | None = None
        self._forming: list = []
        self._forming_block: int | None = None
        self._pending: deque = deque()  # (release_ns, [samples])
        self.queued = 0  # samples waiting (forming + pending)

    def stamps(self, grid_ns: list[int]) -> list[int]:
        """The ``header.stamp`` (ns) of samples due at ``grid_ns``, strictly increasing."""
        if not self.receive:
            return grid_ns
        n = len(grid_ns)
        jit = (self._rng.exponential(self.jitter_mean_ns, n) if self.jitter_mean_ns > 0 else np.zeros(n))
        out, last, lat = [], self._last_stamp, self.latency_ns
        for g, j in zip(grid_ns, jit.tolist(), strict=True):
            s = g + lat + int(round(j))
            if last is not None and s <= last:
                s = last + 1
            out.append(s)
            last = s
        self._last_stamp = last
        return out

    def add(self, k_first: int, samples: list) -> None:
        """Queue the samples of grid indices ``k_first, k_first + 1, ...`` (see class notes)."""
        B = self.batch
        for i, smp in enumerate(samples):
            block = (k_first + i - 1) // B
            if self._forming and block != self._forming_block:  # a skip left the open block short
                self._close()
            self._forming.append(smp)
            self._forming_block = block
            if (k_first + i) % B == 0:
                self._close()
        self.queued += len(samples)

    def _close(self) -> None:
        last = self._forming[-1]
        self._pending.append((max(last[0], last[1]), self._forming))
        self._forming = []
        self._forming_block = None

    def next_release_ns(self) -> int | None:
        """Release time (ns) of the next block, or None."""
        p = self._pending
        return p[0][0] if p else None

    def due(self, now_ns: int) -> list:
        """Pop every block released by ``now_ns``: their samples, in order."""
        out: list = []
        p = self._pending
        while p and p[0][0] <= now_ns:
            out.extend(p.popleft()[1])
        self.queued -= len(out)
        return out

    def drop_all(self) -> int:
        """Forget every queued sample (deactivate, clock reset); returns how many."""
        n = self.queued
        self._pending.clear()
        self._forming = []
        self._forming_block = None
        self.queued = 0
        return n
