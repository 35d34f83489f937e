"""MCAP writing of synthetic or emulated runs (tests, benchmark, sweep).

* :func:`step_table`, :func:`chirp`: the rate tables of
  :mod:`gyro_sim.runs.profiles` (the one source of profiles), re-exported here;
* :func:`write_run_mcap`: write measured rate (``/imu``) and a reference
  (``/gyro_sim/true_rate`` by default) plus optional extra Vector3Stamped
  topics, interleaved in one-second blocks, with :func:`gyro_sim.mcap.write_run`;
* :func:`emulate`: run the emulator on a profile and return its output and figures.

Stamps: sample ``k`` at ``t0 + t_s[k]``; the reference written with the same
stamps is the rate held over the period ending at the stamp (the emulator's
convention).
"""
from __future__ import annotations

import numpy as np

from gyro_sim import mcap as rec
from gyro_sim.runs.profiles import chirp, step_table

__all__ = ["step_table", "chirp", "write_run_mcap", "emulate", "emulator_mcap"]


def write_run_mcap(path, t_s, rate, reference=None, *, reference_topic: str = rec.TOPIC_TRUE_RATE,
                   extra: dict | None = None, metadata: dict | None = None, variance=None, t0_ns: int = 1_000_000_000,
                   block_s: float = 1.0, compression: str = "zstd", flush_period_s: float | None = 0.5,
                   imu_topic: str = rec.TOPIC_IMU, config=None, figures: dict | None = None, seed=None) -> str:
    """Write a run with :func:`gyro_sim.mcap.write_run`; returns the path.

    ``variance``: per-axis published variance ((rad/s)^2) for the covariance. The description is the
    run layout of :mod:`gyro_sim.mcap.metadata` (source ``"gyro_sim.runs.synth"``) with ``config``,
    ``figures`` and ``seed``; ``metadata`` goes under its ``run`` key.
    """
    t_s = np.asarray(t_s, dtype=float)
    stamps = t0_ns + np.rint(t_s * 1e9).astype(np.int64)
    cov = np.zeros(9)
    if variance is not None:
        v = np.resize(np.asarray(variance, dtype=float), 3)
        cov[[0, 4, 8]] = v
    n = len(t_s)
    fs = 1.0 / float(np.median(np.diff(t_s))) if n > 1 else 1.0
    blk = max(1, int(round(block_s * fs)))
    series = ([] if reference is None else [(reference_topic, np.asarray(reference))]) + \
        [(topic, np.asarray(arr)) for topic, arr in (extra or {}).items()]
    rate = np.asarray(rate)

    def blocks():
        for a in range(0, n, blk):
            b = min(n, a + blk)
            yield [rec.Vector3Series(topic, stamps[a:b], arr[a:b]) for topic, arr in series] + \
                [rec.ImuSeries(stamps[a:b], rate[a:b], cov, imu_topic)]

    rec.write_run(path, blocks(), source=rec.SOURCE_SYNTH, config=config, figures=figures, seed=seed,
                  run=metadata, flush_period_s=flush_period_s, compression=compression)
    return str(path)


def emulate(omega, config=None, seed: int = 1, **changes):
    """Run :class:`GyroEmulator` on ``omega`` (n, n_axes); returns ``(output, figures, emulator)``."""
    from gyro_sim.emulator import EmulatorConfig, GyroEmulator

    cfg = (config or EmulatorConfig(n_axes=np.shape(omega)[1]))
    if changes:
        cfg = cfg.replace(**changes)
    emu = GyroEmulator(cfg, seed=seed)
    out = emu.run(omega)
    return out, emu.figures(), emu


def emulator_mcap(path, out, figures: dict, config=None, seed=None, internals: bool = True) -> str:
    """Write an :class:`EmulatorOutput` as a run MCAP (``/imu``, ``/gyro_sim/true_rate`` and internals)."""
    extra = {}
    if internals:
        extra = {rec.TOPIC_RATE_I: out.rate_i_rad_s, rec.TOPIC_QUADRATURE: out.quadrature_rad_s,
                 rec.TOPIC_DRIVE_AMPLITUDE: out.drive_amplitude_m}
    return write_run_mcap(path, out.t_s, out.rate_rad_s, out.true_rate_rad_s, extra=extra,
                          metadata={"writer": "emulator_mcap"}, config=config, figures=figures, seed=seed,
                          variance=figures.get("rate_variance_rad2_s2"))
