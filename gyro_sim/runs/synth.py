"""Rate profiles and MCAP writing of synthetic or emulated runs (tests, benchmark, sweep).

* :func:`step_table`: a rate-table profile (rest, then +-levels per axis);
* :func:`chirp`: a linear or logarithmic frequency sweep;
* :func:`write_run_mcap`: write measured rate (``/imu``) and a reference
  (``/gyro_sim/true_rate`` by default) plus optional extra Vector3Stamped
  topics, interleaved in one-second blocks, with :class:`gyro_sim.mcap.McapRecorder`;
* :func:`emulate`: run the emulator on a profile and return its output and figures.

Stamps: sample ``k`` at ``t0 + t_s[k]``; the reference written with the same
stamps is the rate held over the period ending at the stamp (the emulator's
convention).
"""
from __future__ import annotations

import numpy as np

from gyro_sim import mcap as rec

__all__ = ["step_table", "chirp", "write_run_mcap", "emulate", "emulator_mcap"]


def step_table(fs_hz: float, levels_rad_s, dwell_s: float, n_axes: int = 3, rest_s: float = 0.0,
               axes=None, both_signs: bool = True) -> np.ndarray:
    """(n, n_axes) profile: rest, then for each axis each level (and its negative), ``dwell_s`` each."""
    n_d = int(round(dwell_s * fs_hz))
    rows = [np.zeros((int(round(rest_s * fs_hz)), n_axes))]
    for ax in (range(n_axes) if axes is None else axes):
        for lv in levels_rad_s:
            for sgn in ((1, -1) if both_signs else (1,)):
                r = np.zeros((n_d, n_axes))
                r[:, ax] = sgn * lv
                rows.append(r)
    return np.concatenate(rows)


def chirp(fs_hz: float, duration_s: float, f0_hz: float, f1_hz: float, amplitude_rad_s: float, n_axes: int = 3,
          method: str = "logarithmic") -> np.ndarray:
    from scipy.signal import chirp as _chirp

    t = np.arange(int(round(duration_s * fs_hz))) / fs_hz
    x = amplitude_rad_s * _chirp(t, f0_hz, duration_s, f1_hz, method=method, phi=-90)
    return np.repeat(x[:, None], n_axes, axis=1)


def _pad3(a):
    a = np.asarray(a, dtype=float)
    if a.ndim == 1:
        a = a[:, None]
    if a.shape[1] < 3:
        a = np.concatenate([a, np.zeros((a.shape[0], 3 - a.shape[1]))], axis=1)
    return a


def write_run_mcap(path, t_s, rate, reference=None, *, reference_topic: str = rec.TOPIC_TRUE_RATE,
                   extra: dict | None = None, metadata: dict | None = None, variance=None, t0_ns: int = 1_000_000_000,
                   block_s: float = 1.0, compression: str = "zstd", flush_period_s: float | None = 0.5,
                   imu_topic: str = rec.TOPIC_IMU) -> str:
    """Write a run; returns the path. ``variance``: per-axis published variance ((rad/s)^2) for the covariance."""
    t_s = np.asarray(t_s, dtype=float)
    stamps = t0_ns + np.rint(t_s * 1e9).astype(np.int64)
    w = _pad3(rate)
    ref = None if reference is None else _pad3(reference)
    ext = {k: _pad3(v) for k, v in (extra or {}).items()}
    cov = np.zeros(9)
    if variance is not None:
        v = np.resize(np.asarray(variance, dtype=float), 3)
        cov[[0, 4, 8]] = v
    n = len(t_s)
    fs = 1.0 / float(np.median(np.diff(t_s))) if n > 1 else 1.0
    blk = max(1, int(round(block_s * fs)))
    with rec.McapRecorder(path, metadata=metadata, flush_period_s=flush_period_s, compression=compression) as r:
        for a in range(0, n, blk):
            b = min(n, a + blk)
            if ref is not None:
                r.write_vector3_stamped_batch(reference_topic, stamps[a:b], ref[a:b])
            for topic, arr in ext.items():
                r.write_vector3_stamped_batch(topic, stamps[a:b], arr[a:b])
            r.write_imu_batch(stamps[a:b], w[a:b], cov, topic=imu_topic)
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


def _meta_figures(fig: dict) -> dict:
    keep = ("drive_frequency_hz", "sense_frequency_hz", "mode_split_hz", "bandwidth_hz", "scale_factor_rad_s_per_m",
            "arw_physical_rad_s_rthz", "drive_amplitude_m", "rate_variance_rad2_s2", "v_ac_v", "v_dc_v",
            "lpf_cutoff_hz", "output_rate_hz")
    out = {}
    for k in keep:
        v = fig.get(k)
        out[k] = np.asarray(v).tolist() if isinstance(v, np.ndarray) else v
    return out


def emulator_mcap(path, out, figures: dict, config=None, seed=None, internals: bool = True) -> str:
    """Write an :class:`EmulatorOutput` as a run MCAP (``/imu``, ``/gyro_sim/true_rate`` and internals)."""
    extra = {}
    if internals:
        extra = {rec.TOPIC_RATE_I: out.rate_i_rad_s, rec.TOPIC_QUADRATURE: out.quadrature_rad_s,
                 rec.TOPIC_DRIVE_AMPLITUDE: out.drive_amplitude_m}
    meta = {"source": "gyro_sim.runs.synth.emulator_mcap", "figures": _meta_figures(figures)}
    if config is not None:
        meta["config"] = {k: (v if isinstance(v, (int, float, str, bool, type(None))) else str(v))
                          for k, v in config.to_dict().items() if not k.startswith("device.")}
    if seed is not None:
        meta["seed"] = seed
    return write_run_mcap(path, out.t_s, out.rate_rad_s, out.true_rate_rad_s, extra=extra, metadata=meta,
                          variance=figures.get("rate_variance_rad2_s2"))
