r"""The force-to-rebalance sense in the emulator: gains per axis, both integrators, figures.

:class:`ForceRebalance` is built by :class:`~gyro_sim.emulator.engine.GyroEmulator` when
``sense_mode='force_rebalance'`` (the loop and its derivation: :mod:`gyro_sim.emulator.force_rebalance`).
It designs each axis' PI gains from the model at the operating point, sets the rate scale factor to
``1 / (2 gamma_c omega_d a_d)`` (rad/s per N), hands the output-rate fidelity its integrator
(:mod:`gyro_sim.emulator.ftr_integrator`) and the carrier fidelity its reference
(:mod:`gyro_sim.emulator.ftr_carrier`), and gives the figures that change with the loop: the rate
transfer and bandwidth, the exact published variance, the gains and the lock time.

The rate transfer (a model figure; the emulated runs are exact) is the first-order loop with its
delay, ``T(s) = omega_c e^{-s T_d} / (s + omega_c e^{-s T_d})``, times the rate LPF.
"""
from __future__ import annotations

import math

import numpy as np

from gyro_sim.emulator.figures import NUMERICAL_FLOOR_FS, sense_sidebands
from gyro_sim.emulator.force_rebalance import check_bandwidth, design_gains
from gyro_sim.emulator.ftr_carrier import FtrCarrier
from gyro_sim.emulator.ftr_integrator import FtrIntegrator, published_variance
from gyro_sim.validation import ParameterError

__all__ = ["ForceRebalance"]


class ForceRebalance:
    """FTR sense of one emulator (module docstring)."""

    def __init__(self, emu):
        cfg = emu.config
        real = emu._real
        if real.tone is not None:
            raise ParameterError("vibration_m_s2", cfg.vibration_m_s2,
                                 "a vibration tone is not supported with sense_mode='force_rebalance' yet")
        if getattr(emu, "_loops", None) is not None:
            raise ParameterError("sense_mode", cfg.sense_mode, "force_rebalance with mode_matching or "
                                 "quadrature_nulling is not supported yet")
        self.bandwidth_hz = float(cfg.ftr_bandwidth_hz)
        phase_err = real.phase_error_rad
        self.gains = []
        for i, m in enumerate(emu.models):
            g = design_gains(m, float(emu.w_drive_nominal[i]), float(emu.phi_ref[i]) - phase_err,
                             float(emu.drive_phase_model[i]) + math.pi / 2 + phase_err,
                             float(emu.drive_amplitude_m[i]), self.bandwidth_hz, float(cfg.ftr_integral_ratio),
                             emu.h_s, emu.D, emu.demod.K)
            self.gains.append(g)
        check_bandwidth(self.bandwidth_hz, emu.f_mid_hz, self.gains[0].delay_s)
        self.kappa = real.kappa.copy()
        emu.scale_factor = np.array([1.0 / g.scale_n_per_rad_s for g in self.gains])
        self.carrier = FtrCarrier(self.gains, self.kappa)
        self.emu = emu

    @staticmethod
    def check_run(temperature_k, acceleration_m_s2) -> None:
        """An environment given to ``run`` is not supported with FTR yet: ``ParameterError``."""
        for name, v in (("temperature_k", temperature_k), ("acceleration_m_s2", acceleration_m_s2)):
            if v is not None:
                raise ParameterError(name, "given", "an environment is not supported with "
                                     "sense_mode='force_rebalance' yet")

    def output_integrator(self, emu, rho_rad_s: float, rng):
        """The output-rate integrator of ``emu`` (:class:`~gyro_sim.emulator.ftr_integrator.FtrIntegrator`)."""
        return FtrIntegrator(emu.models, emu.w_drive_nominal, emu._f0_nominal, emu.h_s, emu.D, emu.R, emu.demod,
                             emu.phi_ref, emu._force_sigma, emu._pick_sigma, rho_rad_s, self.gains, self.kappa,
                             rng=rng)

    def status_values(self, emu) -> dict:
        """``/diagnostics`` values (strings): the mode, bandwidth, crossover, lock time and lock state (the
        drive's start-up and then the loop's 1 % settling time elapsed)."""
        lock = math.log(100.0) / min(g.omega_c_rad_s for g in self.gains)
        return {"sense_mode": "force_rebalance", "ftr_bandwidth_hz": f"{self.bandwidth_hz:g}",
                "ftr_crossover_hz": f"{min(g.omega_c_rad_s for g in self.gains) / (2 * math.pi):.4g}",
                "ftr_lock_time_s": f"{lock:.4g}", "ftr_locked": str(bool(emu.time_s >= emu.startup_s + lock))}

    def rate_transfer(self, emu, f_hz) -> np.ndarray:
        """Rate-to-output transfer (complex, per axis) at baseband ``f_hz`` (Hz): loop x LPF."""
        f = np.atleast_1d(np.asarray(f_hz, dtype=float))
        _, _, hl = sense_sidebands(emu, f)
        s = 2j * np.pi * f[:, None]
        wc = np.array([g.omega_c_rad_s for g in self.gains])[None]
        td = np.array([g.delay_s for g in self.gains])[None]
        lo = wc * np.exp(-s * td)
        return lo / (s + lo) * hl[:, None]

    def figures(self, emu, fig: dict) -> dict:
        """The figures that the loop changes (merged over :func:`~gyro_sim.emulator.figures.compute_figures`)."""
        integ = emu._out_int if isinstance(emu._out_int, FtrIntegrator) else None
        if integ is None and emu.config.physics_noise:
            integ = self.output_integrator(emu, max(4.0 * (emu.config.errors.measurement_range_rad_s or 35.0), 100.0),
                                           None)
        if emu.config.physics_noise and integ is not None:
            var_phys = np.array([published_variance(integ.maps[i], integ.lay, emu.demod, float(emu.w_drive_nominal[i]),
                                                    emu.dt_s, float(emu.scale_factor[i])) for i in range(emu.n_axes)])
        else:
            var_phys = np.zeros(emu.n_axes)
        var = var_phys + np.asarray(fig["rate_variance_error_model_rad2_s2"], dtype=float)
        floor = (NUMERICAL_FLOOR_FS * (emu.config.errors.measurement_range_rad_s or emu.rate_limit_rad_s)) ** 2
        wc = np.array([g.omega_c_rad_s for g in self.gains])
        return {
            "sense_mode": "force_rebalance",
            "ftr_bandwidth_hz": self.bandwidth_hz,
            "ftr_crossover_hz": wc / (2 * np.pi),
            "ftr_loop_delay_s": np.array([g.delay_s for g in self.gains]),
            "ftr_kp_abs_n_per_m": np.array([abs(g.kp) for g in self.gains]),
            "ftr_ki_abs_n_per_m_s": np.array([abs(g.ki) for g in self.gains]),
            "ftr_sense_pole_rad_s": np.array([[g.pole_rad_s.real, g.pole_rad_s.imag] for g in self.gains]),
            "ftr_scale_factor_n_per_rad_s": np.array([g.scale_n_per_rad_s for g in self.gains]),
            "ftr_lock_time_s": math.log(100.0) / wc,
            "ftr_sense_residual_time_constant_s": np.array([1.0 / g.pole_rad_s.real for g in self.gains]),
            "scale_factor_rad_s_per_n": emu.scale_factor,
            "rate_variance_physical_rad2_s2": var_phys,
            "rate_variance_rad2_s2": var,
            "published_variance_rad2_s2": np.maximum(var, floor),
        }
