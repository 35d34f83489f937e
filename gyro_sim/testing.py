"""ROS-free emulation for pure-Python CI: :func:`emulate` returns what the lock-step node publishes.

Which to use
------------
* :func:`emulate` (this module): a unit test of an estimator, a filter or a calibration routine
  that only needs the gyroscope's samples. No ROS, no processes, no ``/clock``, nothing to install
  beyond the core. One call per period costs ~0.2 ms of CPU per 3-axis period with the default
  device, ~1 ms closed loop (measured on a loaded 2-core VM): 1 s at 400 Hz in 0.1-0.4 s.
* the ``gyro_sim_node`` pytest fixture of the ROS layer (installed with the ``[ros]`` extra): an
  integration test of a ROS stack, through the real node, its topics, QoS, parameters and
  recording; with ``lockstep=True`` its ``/imu`` is exactly what :func:`emulate` returns for the
  same seed, profile and configuration (tested), whatever the machine's load.

Semantics (the node's, in lock-step)
------------------------------------
The emulator steps one output period at a time, the node's own call, so the samples are the node's
bit for bit (``gyro-sim simulate`` runs batches: the same samples to 1e-12 rad/s, the rounding of
the same recursion solved in another order; tests/emulator/test_lockstep_equals_batch.py).
Command ``i`` of the profile is held over output period ``i`` (``(i / rate, (i + 1) / rate]``),
the hold a lock-step run gives a profile sampled at the output rate; sample ``i`` is stamped at
the period's end, ``(i + 1) / rate`` s after the start (the lock-step node's stamps are these plus
its clock's start, 1 s). The covariance is the node's ``angular_velocity_covariance``: the stated
variance of the published samples (:func:`gyro_sim.emulator.figures.angular_velocity_covariance`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ImuSamples", "emulate"]

_NS = 1_000_000_000
#: longest profile (samples): ~7 h at 400 Hz
MAX_SAMPLES = 10_000_000


@dataclass(frozen=True)
class ImuSamples:
    """``/imu`` samples as arrays, oldest first.

    Attributes
    ----------
    stamp_ns : ndarray (n,) int64
        ``header.stamp`` (ns): the end of each output period.
    stamp_s : ndarray (n,)
        The same in seconds (float).
    rate_rad_s : ndarray (n, 3)
        ``angular_velocity`` x, y, z (rad/s).
    covariance : ndarray (n, 3, 3)
        ``angular_velocity_covariance`` (rad^2/s^2): the variance of the published samples.
    """

    stamp_ns: np.ndarray
    rate_rad_s: np.ndarray
    covariance: np.ndarray

    @property
    def stamp_s(self) -> np.ndarray:
        return self.stamp_ns / _NS

    def __len__(self) -> int:
        return len(self.stamp_ns)

    @classmethod
    def from_lists(cls, stamps, rates, covs) -> "ImuSamples":
        n = len(stamps)
        return cls(np.array(stamps, dtype=np.int64).reshape(n),
                   np.array(rates, dtype=float).reshape(n, 3),
                   np.array(covs, dtype=float).reshape(n, 3, 3))


def _rows(profile, rate_hz: float, seconds) -> np.ndarray:
    """The profile as one held rate per output period, ``(n, 3)`` rad/s (one-line ValueError)."""
    if callable(profile):
        if seconds is None:
            raise ValueError("emulate(profile=<callable>): give seconds= (how long to run it)")
        n = int(round(float(seconds) * rate_hz))
        if not 1 <= n <= MAX_SAMPLES:
            raise ValueError(f"emulate(seconds={seconds!r}) at {rate_hz:g} Hz: gives {n} periods; need 1 to "
                             f"{MAX_SAMPLES}")
        rows = np.array([np.asarray(profile(i / rate_hz), dtype=float) for i in range(n)])
    else:
        rows = np.asarray(profile, dtype=float)
    if rows.ndim != 2 or rows.shape[1] != 3 or not 1 <= len(rows) <= MAX_SAMPLES:
        raise ValueError(f"emulate(profile): expected (n, 3) rad/s with 1 <= n <= {MAX_SAMPLES}, got shape "
                         f"{rows.shape}")
    if not np.isfinite(rows).all():
        raise ValueError("emulate(profile): every rate must be finite")
    return rows


def emulate(profile, seconds: float | None = None, *, seed: int = 0, config=None, **fields) -> ImuSamples:
    """The gyroscope's samples for a rate profile, as the lock-step node publishes them.

    Parameters
    ----------
    profile : array_like (n, 3) or callable
        Body rate per output period (rad/s, x y z), or ``profile(t) -> (x, y, z)`` with ``t`` the
        period's start (s).
    seconds : float, optional
        Length of a callable profile (s).
    seed : int
        The emulator's seed (the node's ``seed`` parameter).
    config : EmulatorConfig, optional
        The configuration (default: the default device); ``fields`` are applied on top with
        :meth:`EmulatorConfig.make` names (e.g. ``drive_mode="closed_loop"``, ``noise="off"``).

    Returns
    -------
    ImuSamples

    Examples
    --------
    >>> import numpy as np
    >>> s = emulate(np.zeros((400, 3)), noise="off", seed=1)
    >>> len(s), s.rate_rad_s.shape, s.covariance.shape, round(float(s.stamp_s[-1]), 6)
    (400, (400, 3), (400, 3, 3), 1.0)
    """
    from gyro_sim.emulator import EmulatorConfig, GyroEmulator
    from gyro_sim.emulator.figures import angular_velocity_covariance

    if config is None:
        cfg = EmulatorConfig.make(**fields)
    else:
        cfg = config.replace(**fields) if fields else config
    rate_hz = float(cfg.output_rate_hz)
    rows = _rows(profile, rate_hz, seconds)
    emu = GyroEmulator(cfg, seed=seed)
    lim = np.full(3, np.inf)
    lim[:cfg.n_axes] = emu.rate_limit_rad_s[:cfg.n_axes]
    rows = np.clip(rows, -lim, lim)  # the node's input_limit_policy=clamp
    cols = rows[:, :cfg.n_axes]
    out = np.zeros((len(rows), 3))
    for k in range(len(rows)):  # one period per call: the node's path, bit for bit
        out[k, :cfg.n_axes] = emu.run(cols[k:k + 1]).rate_rad_s[0]
    num, den = _NS * 1_000_000, round(rate_hz * 1_000_000)  # the node's grid: k * num // den ns (integers)
    stamps = np.array([(k + 1) * num // den for k in range(len(rows))], dtype=np.int64)
    cov = np.broadcast_to(np.asarray(angular_velocity_covariance(emu.figures())).reshape(3, 3),
                          (len(rows), 3, 3)).copy()
    return ImuSamples(stamps, out, cov)
