"""Headless (faster than real time) emulator runs, logged to MCAP.

``run_to_mcap`` feeds a rate profile (rad/s, one row per output period)
through a :class:`~gyro_sim.emulator.GyroEmulator` in blocks and writes, per
block and interleaved in time: the commanded/true rate
(``/angular_rate_cmd`` and ``/gyro_sim/true_rate``), the published
``/imu``, the internals (``/gyro_sim/rate_i``, ``/gyro_sim/quadrature``,
``/gyro_sim/drive_amplitude``) and 1 Hz ``/diagnostics``, through
:func:`gyro_sim.mcap.write_run`. Its metadata record (the one run layout of
:mod:`gyro_sim.mcap.metadata`, source ``"gyro-sim simulate"``) holds every
parameter, the seed, the derived figures and the package version.

Memory
------
The run is streamed: the profile is a :class:`gyro_sim.runs.profiles.RateProfile`
generated one block (one second of output) at a time, each block is
emulated, written and dropped, and MCAP chunks are closed by size
(``chunk_size``, 1 MiB) rather than every 0.5 s of log time, so the writer's
per-chunk index stays small. Peak memory does not grow with the duration
(measured: the same peak RSS for 20 s and 3600 s runs). The limits are
:data:`MAX_OUTPUT_SAMPLES` and the free disk space
(:data:`MIN_MCAP_BYTES_PER_SAMPLE` per output sample), see :func:`check_run_limits`.
"""
from __future__ import annotations

import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gyro_sim import mcap as rec
from gyro_sim.emulator import EmulatorConfig, GyroEmulator
from gyro_sim.emulator.dsp import batch_run
from gyro_sim.emulator.figures import angular_velocity_covariance
from gyro_sim.jsonable import to_jsonable
from gyro_sim.runs.profiles import RateProfile
from gyro_sim.validation import ResourceLimitError, format_bytes

__all__ = ["run_to_mcap", "RunSummary", "figures_for_metadata", "imu_covariance", "check_run_limits",
           "MAX_OUTPUT_SAMPLES", "MIN_MCAP_BYTES_PER_SAMPLE"]

_NS = 1_000_000_000
#: most output samples of one run: 1e9 is about 29 days at 400 Hz, ~11 h of wall time at the emulator's
#: ~60x real time (3 axes, carrier-resolved) and ~200 GB of MCAP
MAX_OUTPUT_SAMPLES = 1_000_000_000
#: lower bound of the MCAP size per output sample (bytes): six messages per sample, zstd chunks; measured
#: 145 B for one noise-free axis at rest, 204 B for three noisy axes (1 MiB chunks)
MIN_MCAP_BYTES_PER_SAMPLE = 100
#: largest stamp an MCAP log time (uint64 ns) and the int64 stamps here can hold (s): ~292 years
_MAX_STAMP_S = (2**63 - 1) / _NS


def figures_for_metadata(emu: GyroEmulator) -> dict:
    """The emulator's figures as plain JSON values (:func:`gyro_sim.jsonable.to_jsonable`)."""
    return to_jsonable(emu.figures())


def imu_covariance(emu: GyroEmulator) -> np.ndarray:
    """Row-major 3x3 ``angular_velocity_covariance`` of the run (:func:`angular_velocity_covariance`)."""
    return np.array(angular_velocity_covariance(emu.figures()))


@dataclass
class RunSummary:
    path: str
    n_steps: int
    sim_s: float
    wall_s: float
    messages: dict

    @property
    def speed(self) -> float:
        return self.sim_s / max(self.wall_s, 1e-12)


def check_run_limits(n_steps: int, rate_hz: float, path, start_time_s: float = 0.0) -> None:
    """Refuse a run beyond :data:`MAX_OUTPUT_SAMPLES`, the stamp range or the free disk space at ``path``.

    Raises
    ------
    ResourceLimitError
        The message names the duration, rate and sample count and says what to do.
    """
    duration_s = n_steps / rate_hz
    what = f"--duration {duration_s:g} s at --rate-hz {rate_hz:g} Hz ({n_steps:.3g} output samples)"
    if n_steps > MAX_OUTPUT_SAMPLES:
        raise ResourceLimitError(f"{what}: the limit is {MAX_OUTPUT_SAMPLES:.0e} samples per run "
                                 f"({MAX_OUTPUT_SAMPLES / rate_hz / 86400:.3g} days at {rate_hz:g} Hz); "
                                 "shorten --duration or lower --rate-hz")
    if start_time_s + duration_s >= _MAX_STAMP_S:
        raise ResourceLimitError(f"{what}: stamps beyond {_MAX_STAMP_S:.4g} s do not fit in int64 ns; "
                                 "shorten --duration")
    directory = Path(path).resolve().parent
    try:
        free = shutil.disk_usage(directory).free
    except OSError:
        return
    need = n_steps * MIN_MCAP_BYTES_PER_SAMPLE
    if need > free:
        raise ResourceLimitError(f"{what}: the MCAP needs at least {format_bytes(need)}, {directory} has "
                                 f"{format_bytes(free)} free; shorten --duration or write elsewhere (--out)")


def run_to_mcap(config: EmulatorConfig, omega_rad_s, path, seed=0, frame_id: str = "imu_link",
                start_time_s: float = 0.0, block_steps: int | None = None, progress: bool = False,
                extra_metadata: dict | None = None, environment=None) -> RunSummary:
    """Run the emulator over a rate profile and record everything to ``path`` (streamed, see module doc).

    Parameters
    ----------
    config : EmulatorConfig
    omega_rad_s : RateProfile or array_like (n_steps, n_axes)
        True rates (rad/s) per output period; a :class:`~gyro_sim.runs.profiles.RateProfile` is generated
        block by block, an array is used as it is.
    path : str or os.PathLike
        Output MCAP.
    block_steps : int, optional
        Output periods per block (default one second of output); one ``/diagnostics`` per block.
    environment : EnvironmentProfile, optional
        Ambient temperature and specific force per period (:mod:`gyro_sim.runs.environment_profile`);
        recorded on ``/gyro_sim/temperature`` (device, ambient K) and ``/gyro_sim/linear_acceleration``.
    """
    prof = omega_rad_s if isinstance(omega_rad_s, RateProfile) else \
        RateProfile.from_array(omega_rad_s, config.output_rate_hz)
    batch_run()  # scipy.signal's C loop from the start (the node's start-up does without it)
    emu = GyroEmulator(config, seed=seed)
    n = prof.n_steps
    dt_ns = _NS / config.output_rate_hz
    base_ns = int(round(start_time_s * _NS))
    cov = imu_covariance(emu)
    block = block_steps or max(1, int(config.output_rate_hz))  # one second per block
    t_wall = time.perf_counter()
    last_print = 0.0

    def blocks():
        nonlocal last_print
        for k0 in range(0, n, block):
            k1 = min(n, k0 + block)
            w_blk = prof.block(k0, k1)
            env_t, env_a = (None, None) if environment is None else environment.block(k0, k1)
            out = emu.run(w_blk) if environment is None else emu.run(w_blk, temperature_k=env_t,
                                                                     acceleration_m_s2=env_a)
            # stamp = time the sample represents (end of its period); command stamped at the start of its period
            stamps = base_ns + np.round(np.arange(k0 + 1, k1 + 1) * dt_ns).astype(np.int64)
            cmd_stamps = base_ns + np.round(np.arange(k0, k1) * dt_ns).astype(np.int64)
            yield (rec.Vector3Series(rec.TOPIC_ANGULAR_RATE_CMD, cmd_stamps, w_blk),
                   rec.Vector3Series(rec.TOPIC_TRUE_RATE, stamps, w_blk),
                   rec.ImuSeries(stamps, out.rate_rad_s, cov),
                   rec.Vector3Series(rec.TOPIC_RATE_I, stamps, out.rate_i_rad_s),
                   rec.Vector3Series(rec.TOPIC_QUADRATURE, stamps, out.quadrature_rad_s),
                   rec.Vector3Series(rec.TOPIC_DRIVE_AMPLITUDE, stamps, out.drive_amplitude_m),
                   rec.Diagnostics(int(stamps[-1]), [_diag_status(emu, out)]),
                   *_environment_series(emu, out, stamps, env_t, env_a, environment))
            if progress:
                now = time.perf_counter()
                if now - last_print > 0.5 or k1 == n:
                    last_print = now
                    frac = k1 / n
                    sim = k1 / config.output_rate_hz
                    speed = sim / max(now - t_wall, 1e-9)
                    bar = "#" * int(30 * frac)
                    sys.stderr.write(f"\r[{bar:<30s}] {100 * frac:5.1f}%  {sim:8.1f} s simulated  "
                                     f"{speed:6.1f}x real time")
                    sys.stderr.flush()

    counts = rec.write_run(
        path,
        blocks(),
        source=rec.SOURCE_SIMULATE,
        config=config,
        figures=emu.figures(),
        seed=seed,
        run=extra_metadata,
        frame_id=frame_id,
    )
    if progress:
        sys.stderr.write("\n")
    return RunSummary(str(path), n, n / config.output_rate_hz, time.perf_counter() - t_wall, counts)


def _environment_series(emu: GyroEmulator, out, stamps, env_t, env_a, environment) -> tuple:
    """The block's environment topics (none without an environment)."""
    if environment is None:
        return ()
    items = []
    if out.device_temperature_k is not None:
        amb = env_t if env_t is not None else np.full(len(stamps), emu._real.thermal.ambient_k)
        items.append(rec.Vector3Series(rec.TOPIC_TEMPERATURE, stamps, np.stack([out.device_temperature_k, amb], 1)))
    if env_a is not None:
        items.append(rec.Vector3Series(rec.TOPIC_LINEAR_ACCELERATION, stamps, env_a))
    return tuple(items)


def _diag_status(emu: GyroEmulator, out) -> dict:
    level = "WARN" if out.nonlinear or out.saturated.any() else "OK"
    msg = "nonlinear operating point forced" if out.nonlinear else ("saturated" if out.saturated.any() else "ok")
    values = {
        "drive_amplitude_m": f"{out.drive_amplitude_m[-1].mean():.6e}",
        "drive_frequency_hz": f"{out.drive_frequency_hz[-1].mean():.4f}",
        "drive_locked": str(bool(out.locked[-1].all())),
        "quadrature_rad_s": f"{np.abs(out.quadrature_rad_s[-1]).max():.6e}",
        "pull_in_margin": f"{float(np.min(emu.figures()['pull_in_margin'])):.4f}",
        "saturated_samples": str(int(out.saturated.sum())),
        **emu._real.status_values(),
    }
    return {"name": "gyro_sim: emulator", "level": level, "message": msg, "hardware_id": "gyro_sim", "values": values}
