"""Bias and scale factor over temperature from an emulated ramp (the README's plot).

Noise-free, one axis: the electronics are calibrated at the configured temperature (300 K), then
the ambient ramps linearly from ``t_lo`` to ``t_hi`` while the rate steps through ``+rate, -rate,
-rate, +rate`` (``segment_s`` each). Each group of four gives, at its mean device temperature, the bias
(the mean of the four settled means: the last half of each segment) and the scale factor
``(r_1 - r_2 - r_3 + r_4) / (4 rate)``, in which a bias drifting linearly over the group cancels (a
simple ``+, -`` pair would read the drift between its halves as scale factor: the open-loop bias
moves by up to 2 rad/s per K). The ramp is slow against the chain (1 K/s against a ~10 ms delay:
0.01 K).
The steady state of :func:`gyro_sim.emulator.error_sources.steady_channels` at the same temperatures
is drawn dashed: the emulated ramp must sit on it.

``python -m gyro_sim.runs.thermal_ramp --out docs/temperature_drift.png`` draws it (a few minutes:
the closed loop takes each period's exact map once the temperature has moved).
"""
from __future__ import annotations

import argparse
import math

import numpy as np

from gyro_sim.emulator import EmulatorConfig, GyroEmulator
from gyro_sim.emulator.error_sources import steady_channels

__all__ = ["emulated_ramp", "steady_curve", "plot_ramps", "README_DEVICE"]


def README_DEVICE(drive_mode: str) -> dict:
    """The README's device: Table 1 at 1 atm (physical damping), skew 0.01 deg, 1 mrad, 1 fF."""
    from gyro_sim.physics.params import DeviceParams

    return dict(n_axes=1, noise="off", drive_mode=drive_mode, damping_model="physical", package_pressure_pa=101325.0,
                device=DeviceParams(cross_section_skew_rad=math.radians(0.01)), demod_phase_error_rad=1e-3,
                feedthrough_capacitance_f=1e-15)


def emulated_ramp(config: EmulatorConfig, t_lo: float = 233.15, t_hi: float = 358.15, rate_k_s: float = 1.0,
                  segment_s: float = 0.5, rate_rad_s: float = 1.0) -> dict:
    """``{"temperature_k", "bias_rad_s", "scale_factor"}`` per group of four segments (module docstring)."""
    emu = GyroEmulator(config, seed=0)
    fs = config.output_rate_hz
    seg = int(round(segment_s * fs))
    emu.run(np.zeros((2 * seg, config.n_axes)), temperature_k=t_lo)  # the device at the start temperature
    n_groups = int(math.ceil((t_hi - t_lo) / rate_k_s / (4 * segment_s)))
    T, bias, sf = [], [], []
    t0 = 0.0
    for _ in range(n_groups):
        means, temps = [], []
        for sign in (+1.0, -1.0, -1.0, +1.0):
            amb = np.minimum(t_lo + rate_k_s * (t0 + np.arange(seg) / fs), t_hi)
            out = emu.run(np.full((seg, config.n_axes), sign * rate_rad_s), temperature_k=amb)
            means.append(out.rate_i_rad_s[seg // 2:, 0].mean())
            temps.append(out.device_temperature_k[seg // 2:].mean())
            t0 += segment_s
        T.append(np.mean(temps))
        bias.append(np.mean(means))
        sf.append((means[0] - means[1] - means[2] + means[3]) / (4 * rate_rad_s))
    return {"temperature_k": np.array(T), "bias_rad_s": np.array(bias), "scale_factor": np.array(sf)}


def steady_curve(config: EmulatorConfig, temperatures_k) -> dict:
    """The steady-state bias and scale factor of the same device at ``temperatures_k`` (electronics at 300 K)."""
    emu = GyroEmulator(config, seed=0, _calibrate=False)
    real = emu._real
    bias, sf = [], []
    for T in temperatures_k:
        m = real.exact_model(0, float(T))
        bias.append(steady_channels(emu, 0, m)[0])
        sf.append((steady_channels(emu, 0, m, 0.1)[0] - steady_channels(emu, 0, m, -0.1)[0]) / 0.2)
    return {"temperature_k": np.asarray(temperatures_k, dtype=float), "bias_rad_s": np.array(bias),
            "scale_factor": np.array(sf)}


def plot_ramps(runs: dict, path) -> None:
    """Two panels, bias and scale factor against the device temperature (degC), one line per drive mode."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7.0, 6.5), sharex=True)
    for (label, (emu_run, steady)), color in zip(runs.items(), ("C0", "C3"), strict=False):
        tc = emu_run["temperature_k"] - 273.15
        ax1.plot(tc, emu_run["bias_rad_s"], "o", ms=2.5, color=color, label=f"{label}: emulated ramp")
        ax2.plot(tc, emu_run["scale_factor"], "o", ms=2.5, color=color, label=f"{label}: emulated ramp")
        ts = steady["temperature_k"] - 273.15
        ax1.plot(ts, steady["bias_rad_s"], "--", color=color, lw=1, label=f"{label}: steady state")
        ax2.plot(ts, steady["scale_factor"], "--", color=color, lw=1, label=f"{label}: steady state")
    ax1.set_ylabel("bias (rad/s)")
    ax2.set_ylabel("scale factor (calibrated at 27 degC = 1)")
    ax2.set_xlabel("device temperature (degC)")
    ax1.set_title("Table 1 at 1 atm: skew 0.01 deg, phase error 1 mrad, feedthrough 1 fF", fontsize=10)
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="docs/temperature_drift.png")
    ap.add_argument("--rate-k-s", type=float, default=1.0, help="ramp rate (K/s)")
    args = ap.parse_args(argv)
    runs = {}
    for mode, label in (("open_loop", "open loop"), ("closed_loop", "closed loop (PLL + AGC)")):
        cfg = EmulatorConfig.make(**README_DEVICE(mode))
        ramp = emulated_ramp(cfg, rate_k_s=args.rate_k_s)
        runs[label] = (ramp, steady_curve(cfg, np.linspace(233.15, 358.15, 26)))
        r = ramp
        print(f"{label}: bias {r['bias_rad_s'].min():.3f} .. {r['bias_rad_s'].max():.3f} rad/s, scale factor "
              f"{r['scale_factor'].min():.4f} .. {r['scale_factor'].max():.4f} over "
              f"{r['temperature_k'].min() - 273.15:.1f} .. {r['temperature_k'].max() - 273.15:.1f} degC")
    plot_ramps(runs, args.out)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
