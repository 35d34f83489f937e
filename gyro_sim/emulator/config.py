"""Emulator configuration: a frozen, validated dataclass (SI units).

Defaults describe a physically consistent operating point of the Table 1
device: 10 V bias on drive and sense (as in the paper's Fig. 3), Q = 200
(the paper's higher value), and a drive amplitude held at 5 % of the 2 um
gap (100 nm), from which V_AC follows (about 0.06 V). The paper's V_AC = 3 V
at Q = 200 would drive the body to ~5 um, well past the gap: the linearised
model does not hold there and the emulator refuses it unless forced.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from gyro_sim.emulator.errors import ErrorModelConfig
from gyro_sim.physics.damping import DEFAULT_ANCHOR_Q
from gyro_sim.physics.params import DeviceParams
from gyro_sim.validation import ParameterError, choice, integer, nonnegative, positive, real

__all__ = ["EmulatorConfig", "ReadoutConfig", "DRIVE_MODES", "FIDELITIES", "NOISE_MODES", "SEEDED_ERROR_FIELDS",
           "DAMPING_MODELS", "MODE_MATCHING", "QUADRATURE_NULLING"]

DRIVE_MODES = ("open_loop", "closed_loop")
#: ``constant_q``: both modes have ``quality_factor`` (default); ``physical``: each plane's Q from
#: squeeze film, thermoelastic and anchor loss (:mod:`gyro_sim.physics.damping`)
DAMPING_MODELS = ("constant_q", "physical")
#: ``physical``: every source on (default); ``off``: every random source off, the output is
#: deterministic and seed-independent; ``ieee_only``: the physics noise off, the IEEE-952 terms on
NOISE_MODES = ("physical", "off", "ieee_only")
#: error-model fields drawn from the seed (set to 0 by ``noise='off'``); the deterministic terms
#: (given scale-factor error, nonlinearity, axis matrix, ramp, range, quantum) stay as configured
SEEDED_ERROR_FIELDS = ("angle_random_walk_rad_s_rthz", "bias_instability_rad_s", "rate_random_walk_rad_s_rts",
                       "turn_on_bias_sigma_rad_s", "scale_factor_sigma_ppm", "misalignment_sigma_rad",
                       "cross_axis_sigma")
#: default measurement range: 2000 deg/s
DEFAULT_RANGE_RAD_S = math.radians(2000.0)
FIDELITIES = ("output", "carrier", "reference", "envelope")
#: sense readout: open loop, or force-to-rebalance (:mod:`gyro_sim.emulator.force_rebalance`)
SENSE_MODES = ("open_loop", "force_rebalance")
#: run-time loops (issue 18): :mod:`gyro_sim.emulator.mode_matching`, :mod:`~gyro_sim.emulator.quadrature_nulling`
MODE_MATCHING = ("off", "auto")
QUADRATURE_NULLING = ("off", "on")


@dataclass(frozen=True)
class ReadoutConfig:
    """Pickoff, demodulation and filtering.

    Parameters
    ----------
    lpf_cutoff_hz : float
        -3 dB cutoff of the Butterworth rate low-pass filter (Hz). Default 50 Hz.
        Must be below half the output rate (it is also the anti-aliasing filter).
    lpf_order : int
        Butterworth order (1-8). Default 4 (-48 dB at 4x the cutoff).
    samples_per_cycle : float
        Minimum internal samples per drive cycle (>= 16). The internal rate is
        ``output_rate * R * D`` with integer ``R`` (mid-rate intervals per
        output period) and ``D`` (samples per interval) chosen to reach it.
    mid_rate_factor : int
        ``R``: intervals per output period; the decimation FIR runs from the
        internal rate to ``R * output_rate`` (default 16).
    fir_taps_per_interval : int
        The decimation FIR spans this many intervals (default 4, Kaiser beta 8).
    pickoff_noise_f_rthz : float
        Input-referred capacitance noise of the sense (and drive) pickoff
        electronics (F/sqrt(Hz), one-sided). Default 2e-21 (2 zF/sqrt(Hz)).
    demod_phase_error_rad : float
        Phase error of the demodulator's I/Q reference (rad): the rate channel picks up
        ``Omega_q sin(phi)`` of the quadrature and its scale factor becomes ``cos(phi)``
        (:mod:`gyro_sim.emulator.real_device`). Default 0; ``|phi| < pi / 2``.
    feedthrough_capacitance_f : float
        Parasitic capacitance from the drive electrode to the sense pickoff (F): the drive voltage's
        charge reads as the sense displacement ``C_ft V_AC / (V_s dC/dp)``. Default 0.
    """

    lpf_cutoff_hz: float = 50.0
    lpf_order: int = 4
    samples_per_cycle: float = 16.0
    mid_rate_factor: int = 16
    fir_taps_per_interval: int = 4
    pickoff_noise_f_rthz: float = 2e-21
    demod_phase_error_rad: float = 0.0
    feedthrough_capacitance_f: float = 0.0

    def __post_init__(self):
        positive("lpf_cutoff_hz", self.lpf_cutoff_hz)
        integer("lpf_order", self.lpf_order, 1, 8)
        real("samples_per_cycle", self.samples_per_cycle, lo=16)
        integer("mid_rate_factor", self.mid_rate_factor, 4, 256)
        integer("fir_taps_per_interval", self.fir_taps_per_interval, 2, 16)
        if self.fir_taps_per_interval - 1 > self.mid_rate_factor:
            raise ParameterError("fir_taps_per_interval", self.fir_taps_per_interval,
                                 f"must be <= mid_rate_factor + 1 = {self.mid_rate_factor + 1}")
        nonnegative("pickoff_noise_f_rthz", self.pickoff_noise_f_rthz)
        real("demod_phase_error_rad", self.demod_phase_error_rad, lo=-math.pi / 2, hi=math.pi / 2)
        nonnegative("feedthrough_capacitance_f", self.feedthrough_capacitance_f)

    def replace(self, **changes) -> "ReadoutConfig":
        return dataclasses.replace(self, **changes)


def _default_errors() -> ErrorModelConfig:
    return ErrorModelConfig(measurement_range_rad_s=DEFAULT_RANGE_RAD_S)


@dataclass(frozen=True)
class EmulatorConfig:
    """Configuration of the emulated gyroscope (one device per sensing axis).

    Parameters
    ----------
    device : DeviceParams
        Geometry and material (Table 1 by default).
    n_axes : int
        1 (x only) or 3 (x, y, z: three devices, vectorised together).
    output_rate_hz : float
        Output (publish) rate (Hz). Default 400.
    v_dc_v : float
        DC bias on both drive and sense electrodes (V), unless a plane's own bias is given. Default 10.
    v_dc_drive_v, v_dc_sense_v : float or None
        DC bias of the drive and of the sense electrode (V); None (default): ``v_dc_v``. Unequal
        biases tune the split electrostatically (:mod:`gyro_sim.physics.tuning`); each plane is checked
        against its own pull-in (on the drive plane with ``V_AC^2 / 2``).
    v_ac_v : float or None
        AC drive amplitude (V). ``None`` (default): derived from
        ``drive_amplitude_fraction`` at the drive resonance.
    drive_amplitude_fraction : float
        Drive amplitude target as a fraction of the gap (default 0.05 -> 100 nm).
    quality_factor : float
        Q of both modes (> 0.5, underdamped) with ``damping_model='constant_q'``. Default 200.
    damping_model : {'constant_q', 'physical'}
        ``'constant_q'`` (default): ``quality_factor`` for both modes, as before. ``'physical'``:
        each plane's Q from the squeeze film in its electrode gap (gas at ``package_pressure_pa``
        and ``temperature_k``), thermoelastic damping of the beam and the ``anchor_q`` floor,
        ``1/Q = sum 1/Q_i`` (:mod:`gyro_sim.physics.damping`), at the DC static point.
    package_pressure_pa : float
        Gas (air) pressure in the package at the device temperature (Pa), ``'physical'`` only.
        Default 101325 (1 atm).
    anchor_q : float
        Anchor (support) loss floor, ``'physical'`` only (> 0.5). Default 1e5
        (:data:`gyro_sim.physics.damping.DEFAULT_ANCHOR_Q`).
    temperature_k : float
        Device temperature (K): the device's geometry and modulus by the linear laws of
        :meth:`DeviceParams.at_temperature <gyro_sim.physics.params.DeviceParams.at_temperature>` (its
        own ``reference_temperature_k`` leaves it unchanged), the thermomechanical noise and the
        physical damping. With an ambient temperature given to ``run`` it is the initial device and
        ambient temperature. Default 300.
    thermal_time_constant_s : float
        First-order lag of the device temperature behind the ambient given to ``run`` (s); 0 (default):
        the device is at each period's ambient (:mod:`gyro_sim.emulator.environment`).
    temperature_tol_k : float
        The operating point and the period maps are rebuilt when the device temperature moves by more
        than this from the one they were built at (K). Default 0.025: with the ~-30 ppm/K of the
        frequencies, every period's frequencies within 7.5e-7 of those at its own temperature.
    acceleration_tol_m_s2 : float
        The same for the quasi-static specific force along any bending plane (m/s^2). Default 0.5
        (frequencies within ~4e-7; the inertial load itself follows every period exactly).
    vibration_m_s2 : float
        Amplitude of a vibration tone ``A cos(2 pi f t + phase)`` along ``vibration_axis`` (m/s^2,
        specific force). Default 0 (none).
    vibration_frequency_hz : float or None
        Its frequency (Hz); None (default): the drive frequency, where it rectifies into rate.
    vibration_axis : {'x', 'y', 'z'}
        Body axis of the tone. Default 'y' (the x device's sense plane).
    vibration_phase_rad : float
        Its phase at ``t = 0`` (rad). Default 0.
    thermomechanical_noise : bool
        Brownian force noise ``S_F = 4 k_B T c`` on both modes (default True).
    noise : {'physical', 'off', 'ieee_only'}
        The noise switch (default ``'physical'``, every source as configured). ``'off'``: every
        random source off -- thermomechanical and pickoff noise, the seeded IEEE-952 terms
        (:data:`SEEDED_ERROR_FIELDS`) and the fabrication mismatch draw -- so the output is
        deterministic and independent of the seed. ``'ieee_only'``: the physics noise
        (thermomechanical, pickoff) off, the configured IEEE-952 terms on.
    drive_mode : {'open_loop', 'closed_loop'}
        Open loop at the computed resonance (default) or PLL + AGC.
    drive_frequency_hz : float or None
        Open loop only: drive (excitation) frequency (Hz). ``None`` (default):
        the drive-mode resonance computed from the operating point. With a
        frequency given and ``v_ac_v`` unset, V_AC is still derived for the
        target amplitude *at resonance*, so off resonance the drive is smaller
        (the paper's Fig. 3 sweeps the excitation frequency at fixed V_AC).
    pll_start_offset_hz : float
        Closed loop only: free-running NCO start offset from resonance (Hz).
    pll_lock_rate_1_s : float
        Closed loop only: PLL integral gain expressed as the lock rate (1/s). The
        NCO follows ``w = w_start + k_PLL sum(e T)`` with ``k_PLL = rate / tau_d``,
        ``tau_d = 2 Q / w_d`` the drive envelope time constant (rad/s per rad s).
        Default 100 1/s: locks within ~0.1 s for the default device.
    agc_gain : float
        Closed loop only: AGC correction of the force amplitude per output period,
        ``F_0 <- max(F_0 (1 + g (a* - |env|) / a*), 0)`` (dimensionless). Default 0.25.
    lock_phase_tol_rad : float
        Closed loop: the drive counts as locked while ``|PLL phase error|`` is below this (rad).
        Default 0.02.
    lock_amplitude_tol_fraction : float
        The drive counts as locked while its amplitude is within this fraction of the
        set-point (open and closed loop; dimensionless). Default 0.01.
    mode_matching : {'off', 'auto'}
        ``'auto'``: a loop tunes the stiffer plane's bias at run time until the modes match, from the
        phase of the response to a quadrature pilot; the readout is designed for the matched device
        (:mod:`gyro_sim.emulator.mode_matching`). Default ``'off'``.
    quadrature_nulling : {'off', 'on'}
        ``'on'``: a loop sets a DC voltage on diagonal electrodes whose cross-stiffness cancels the
        elastic coupling (:mod:`gyro_sim.emulator.quadrature_nulling`,
        :mod:`gyro_sim.physics.quadrature_electrodes`). Default ``'off'``.
    loop_update_periods : int or None
        Output periods per update window of those loops (2-65536). None (default): at least 16 (40 ms at
        400 Hz) and eight sense time constants ``2 Q_s / w`` (the pilot must be slow against the sense
        mode: 0.74 s at Q = 1e4).
    mode_match_lock_rate_1_s : float
        Tuning loop: the fraction ``rate * window`` of the Newton step per update; the split decays at
        this rate (1/s). Default 5.
    mode_match_track_rate_1_s : float
        Tuning loop: the same after the estimate first changes sign (tracking through noise; 1/s). Default 0.05.
    mode_match_tol_hz : float
        Tuning loop: the model is rebuilt when the commanded bias moves the split by more than this
        (Hz): the quantum of the residual split. Default 0.005.
    mode_match_lock_hz : float
        Tuning loop: locked while the estimated ``|split|`` is below this (Hz). Default 0.05.
    mode_match_pilot_rad_s : float
        Tuning loop: amplitude of its pilot, a square wave of cross-stiffness on the quadrature electrodes
        alternating window by window, as the quadrature rate it reads (rad/s). Default 0.5.
    mode_match_pull_in_margin : float
        Tuning loop: the sense bias stays below ``V_pi (1 - margin)`` (a limiter). Default 0.1.
    quadrature_lock_rate_1_s : float
        Nulling loop: integral gain as the rate at which the quadrature decays (1/s). Default 10.
    quadrature_track_rate_1_s : float
        Nulling loop: the same after the quadrature first changes sign (tracking through noise; 1/s).
        Default 0.1.
    quadrature_tol_rad_s : float
        Nulling loop: the model is rebuilt when the correction moves by more than this much quadrature
        (rad/s): the quantum of the residual. Default 1e-3.
    quadrature_lock_tol_rad_s : float
        Nulling loop: locked while ``|quadrature|`` is below this (rad/s). Default 0.01.
    quadrature_electrode_area_m2 : float or None
        Area of each quadrature electrode (m^2); None (default): a quarter of ``device.electrode_area_m2``.
    quadrature_voltage_limit_v : float
        Largest quadrature-electrode voltage (V, a limiter). Default 10.
    quadrature_common_bias_v : float or None
        Common-mode bias ``V_c`` of both quadrature-electrode pairs (V): the pairs at
        ``sqrt(V_c^2 -+ k_q g^3 / (2 eps A))`` soften both planes by the constant ``2 eps A V_c^2 / g^3``
        whatever the cross-stiffness ``k_q`` (:mod:`gyro_sim.physics.quadrature_electrodes`); the models are
        built with that softening from the start (the drive designed for it). 0: one pair at a time (softening
        ``|k_q|``). None (default): ``V_max / sqrt(2)`` when ``mode_matching='auto'`` and
        ``quadrature_nulling='on'`` run together (the pilot then leaves the softening, and the PLL's
        frequency, unmoved), else 0.
    sense_mode : {'open_loop', 'force_rebalance'}
        ``'open_loop'`` (default): the sense pickoff, demodulated, is the rate. ``'force_rebalance'``:
        a digital PI loop at the mid rate holds the sense mode at rest with a remodulated force on the
        sense electrode; the force, demodulated, is the rate (scale factor ``2 gamma_c omega_d a_d`` N
        per rad/s, independent of Q and the split; :mod:`gyro_sim.emulator.force_rebalance`). With either
        drive mode, every real-device error and the environment, and quadrature nulling; not with
        ``mode_matching='auto'`` (its pilot reads the split, which the rebalance force does not carry)
        nor ``fidelity='envelope'``.
    ftr_bandwidth_hz : float
        FTR loop: closed-loop -3 dB bandwidth (Hz); the PI gains follow from it (pole cancellation and
        the loop delay). Default 20. At most ``0.5 / (2 pi T_d)`` (~200 Hz at the default 6.4 kHz mid
        rate); keep it below ``lpf_cutoff_hz`` for the device bandwidth to be the loop's.
    ftr_integral_ratio : float
        FTR loop: the integral gain over the one that cancels the sense envelope pole,
        ``K_i = ratio K_p a`` (dimensionless). Default 1 (exact cancellation: a first-order loop).
    model : {'lumped', 'distributed'}
        Electrostatic model for the statics and linearisation.
    linearity_limit_fraction : float
        Largest drive (or sense) amplitude / gap accepted (default 0.1).
    allow_nonlinear : bool
        Force an operating point beyond the linearity limit; every output is
        then flagged (``EmulatorOutput.nonlinear``).
    axis_mismatch_fraction : float
        Std of the relative fabrication error of beam width/thickness per axis
        (drawn from the seed; default 0 = identical devices).
    fidelity : {'output', 'carrier', 'reference', 'envelope'}
        ``'output'`` (default): the exact discrete-time equivalent of the whole
        chain, stepped once per output period (:mod:`gyro_sim.emulator.output_rate`);
        equal to ``'carrier'`` to rounding noise-free, the same Gaussian process with
        noise; closed loop (PLL/AGC) included (:mod:`gyro_sim.emulator.closed_loop`). ``'carrier'``
        (alias ``'reference'``): the sense signal is synthesised at every internal
        sample (>= 16 per drive cycle) and demodulated like the electronics do.
        ``'envelope'``: the same exact state recurrence and noise, but the
        demodulator sees the per-interval mean of the analytic baseband (the 2w
        mixing products, which the FIR rejects, are not formed): several times
        faster for long offline runs, validated against ``'carrier'``.
    omega_cache_tol_rad_s : float
        The exact discretisation at rate ``Omega_c`` is reused while the held
        rate stays within this of it (rad/s); the difference enters as the
        first-order Coriolis forcing ``+-2 gamma_c (Omega - Omega_c)`` times
        the forced drive/sense velocity phasors, so the residual error is
        second order (drive transients x dOmega, dOmega^2 terms); during the
        drive start-up every change is rebuilt exactly. Default 0.05 rad/s
        (~3 deg/s): against an exact rebuild every period the rate differs by
        < 1e-7 rad/s noise-free and < 1e-4 of the noise sigma with physical
        noise (tests). 0 rebuilds whenever the rate changes.
    readout : ReadoutConfig
    errors : gyro_sim.emulator.errors.ErrorModelConfig
        IEEE 952 terms (ARW, bias instability, RRW, turn-on bias, scale-factor
        error and nonlinearity, misalignment, range, quantisation), applied to
        the demodulated rate. All off by default except the range.
    """

    device: DeviceParams = field(default_factory=DeviceParams)
    n_axes: int = 3
    output_rate_hz: float = 400.0
    v_dc_v: float = 10.0
    v_dc_drive_v: float | None = None
    v_dc_sense_v: float | None = None
    v_ac_v: float | None = None
    drive_amplitude_fraction: float = 0.05
    quality_factor: float = 200.0
    damping_model: str = "constant_q"
    package_pressure_pa: float = 101325.0
    anchor_q: float = DEFAULT_ANCHOR_Q
    temperature_k: float = 300.0
    thermal_time_constant_s: float = 0.0
    temperature_tol_k: float = 0.025
    acceleration_tol_m_s2: float = 0.5
    vibration_m_s2: float = 0.0
    vibration_frequency_hz: float | None = None
    vibration_axis: str = "y"
    vibration_phase_rad: float = 0.0
    thermomechanical_noise: bool = True
    noise: str = "physical"
    drive_mode: str = "open_loop"
    drive_frequency_hz: float | None = None
    pll_start_offset_hz: float = 20.0
    pll_lock_rate_1_s: float = 100.0
    agc_gain: float = 0.25
    lock_phase_tol_rad: float = 0.02
    lock_amplitude_tol_fraction: float = 0.01
    mode_matching: str = "off"
    quadrature_nulling: str = "off"
    loop_update_periods: int | None = None
    mode_match_lock_rate_1_s: float = 5.0
    mode_match_track_rate_1_s: float = 0.05
    mode_match_tol_hz: float = 0.005
    mode_match_lock_hz: float = 0.05
    mode_match_pilot_rad_s: float = 0.5
    mode_match_pull_in_margin: float = 0.1
    quadrature_lock_rate_1_s: float = 10.0
    quadrature_track_rate_1_s: float = 0.1
    quadrature_tol_rad_s: float = 1e-3
    quadrature_lock_tol_rad_s: float = 0.01
    quadrature_electrode_area_m2: float | None = None
    quadrature_voltage_limit_v: float = 10.0
    quadrature_common_bias_v: float | None = None
    sense_mode: str = "open_loop"
    ftr_bandwidth_hz: float = 20.0
    ftr_integral_ratio: float = 1.0
    model: str = "lumped"
    linearity_limit_fraction: float = 0.1
    allow_nonlinear: bool = False
    axis_mismatch_fraction: float = 0.0
    omega_cache_tol_rad_s: float = 0.05
    fidelity: str = "output"
    readout: ReadoutConfig = field(default_factory=ReadoutConfig)
    errors: ErrorModelConfig = field(default_factory=_default_errors)

    def __post_init__(self):
        if not isinstance(self.device, DeviceParams):
            raise ParameterError("device", self.device, "must be a DeviceParams")
        if self.n_axes not in (1, 3) or isinstance(self.n_axes, bool):
            raise ParameterError("n_axes", self.n_axes, "must be 1 or 3")
        positive("output_rate_hz", self.output_rate_hz, hi=20000.0)
        positive("v_dc_v", self.v_dc_v)
        for name in ("v_dc_drive_v", "v_dc_sense_v"):
            if getattr(self, name) is not None:
                positive(name, getattr(self, name))
        if self.v_ac_v is not None:
            positive("v_ac_v", self.v_ac_v)
        positive("drive_amplitude_fraction", self.drive_amplitude_fraction, hi=1.0)
        positive("quality_factor", self.quality_factor)
        if self.quality_factor <= 0.5:
            raise ParameterError("quality_factor", self.quality_factor, "must be > 0.5 (underdamped modes)")
        choice("damping_model", self.damping_model, DAMPING_MODELS)
        positive("package_pressure_pa", self.package_pressure_pa)
        positive("anchor_q", self.anchor_q)
        if self.anchor_q <= 0.5:
            raise ParameterError("anchor_q", self.anchor_q, "must be > 0.5 (underdamped modes)")
        if self.damping_model == "physical" and not self.temperature_k > 0:
            raise ParameterError("temperature_k", self.temperature_k, "must be > 0 with damping_model='physical' "
                                 "(the gas viscosity and the thermoelastic loss depend on it)")
        nonnegative("temperature_k", self.temperature_k)
        nonnegative("thermal_time_constant_s", self.thermal_time_constant_s)
        positive("temperature_tol_k", self.temperature_tol_k, hi=1.0)
        positive("acceleration_tol_m_s2", self.acceleration_tol_m_s2, hi=10.0)
        nonnegative("vibration_m_s2", self.vibration_m_s2)
        if self.vibration_frequency_hz is not None:
            positive("vibration_frequency_hz", self.vibration_frequency_hz)
        choice("vibration_axis", self.vibration_axis, ("x", "y", "z"))
        real("vibration_phase_rad", self.vibration_phase_rad)
        choice("noise", self.noise, NOISE_MODES)
        if self.drive_mode not in DRIVE_MODES:
            raise ParameterError("drive_mode", self.drive_mode, f"must be one of {DRIVE_MODES}")
        real("pll_start_offset_hz", self.pll_start_offset_hz)
        positive("pll_lock_rate_1_s", self.pll_lock_rate_1_s)
        positive("agc_gain", self.agc_gain, hi=1.0)
        positive("lock_phase_tol_rad", self.lock_phase_tol_rad, hi=float(math.pi))
        positive("lock_amplitude_tol_fraction", self.lock_amplitude_tol_fraction, hi=1.0)
        self._check_loops()
        if self.drive_frequency_hz is not None:
            positive("drive_frequency_hz", self.drive_frequency_hz)
            if self.drive_mode != "open_loop":
                raise ParameterError("drive_frequency_hz", self.drive_frequency_hz,
                                     "only with drive_mode='open_loop' (the PLL locks to resonance)")
        if self.model not in ("lumped", "distributed"):
            raise ParameterError("model", self.model, "must be 'lumped' or 'distributed'")
        positive("linearity_limit_fraction", self.linearity_limit_fraction, hi=1.0)
        nonnegative("axis_mismatch_fraction", self.axis_mismatch_fraction, hi=0.1)
        nonnegative("omega_cache_tol_rad_s", self.omega_cache_tol_rad_s)
        if self.fidelity not in FIDELITIES:
            raise ParameterError("fidelity", self.fidelity, f"must be one of {FIDELITIES}")
        if not isinstance(self.readout, ReadoutConfig):
            raise ParameterError("readout", self.readout, "must be a ReadoutConfig")
        if not isinstance(self.errors, ErrorModelConfig):
            raise ParameterError("errors", self.errors, "must be an ErrorModelConfig")
        if self.readout.lpf_cutoff_hz >= self.output_rate_hz / 2:
            raise ParameterError(
                "lpf_cutoff_hz", self.readout.lpf_cutoff_hz,
                f"must be below half the output rate ({self.output_rate_hz / 2:g} Hz): it is the anti-aliasing filter",
            )
        choice("sense_mode", self.sense_mode, SENSE_MODES)
        positive("ftr_bandwidth_hz", self.ftr_bandwidth_hz)
        positive("ftr_integral_ratio", self.ftr_integral_ratio, hi=10.0)
        if self.sense_mode == "force_rebalance":
            if self.fidelity == "envelope":
                raise ParameterError("fidelity", self.fidelity, "not with sense_mode='force_rebalance' "
                                     "(use 'output' or 'carrier')")

    def _check_loops(self) -> None:
        """Validate the mode-matching and quadrature-nulling fields."""
        choice("mode_matching", self.mode_matching, MODE_MATCHING)
        choice("quadrature_nulling", self.quadrature_nulling, QUADRATURE_NULLING)
        if self.loop_update_periods is not None:
            integer("loop_update_periods", self.loop_update_periods, 2, 65536)
        for name in ("mode_match_lock_rate_1_s", "mode_match_track_rate_1_s", "quadrature_track_rate_1_s",
                     "mode_match_tol_hz", "mode_match_lock_hz",
                     "mode_match_pilot_rad_s", "quadrature_lock_rate_1_s", "quadrature_tol_rad_s",
                     "quadrature_lock_tol_rad_s", "quadrature_voltage_limit_v"):
            positive(name, getattr(self, name))
        nonnegative("mode_match_pull_in_margin", self.mode_match_pull_in_margin, hi=0.99)
        if self.quadrature_electrode_area_m2 is not None:
            positive("quadrature_electrode_area_m2", self.quadrature_electrode_area_m2)
        if self.quadrature_common_bias_v is not None:
            nonnegative("quadrature_common_bias_v", self.quadrature_common_bias_v)
            if self.quadrature_common_bias_v >= self.quadrature_voltage_limit_v:
                raise ParameterError("quadrature_common_bias_v", self.quadrature_common_bias_v,
                                     f"must be below quadrature_voltage_limit_v = "
                                     f"{self.quadrature_voltage_limit_v:g} V (no room left for a cross-stiffness)")
        if self.mode_matching != "off" and getattr(self, "sense_mode", "open_loop") != "open_loop":
            raise ParameterError("mode_matching", self.mode_matching, "only with sense_mode='open_loop': its pilot "
                                 "reads the split in the sense response, which the rebalance force does not carry "
                                 "(FTR is independent of the split); match statically (v_dc_sense_v, "
                                 "gyro-sim modes --match)")

    @classmethod
    def make(cls, **fields) -> "EmulatorConfig":
        """Build from flat keyword arguments: top-level, ``readout`` and ``errors`` field names mixed."""
        return cls().replace(**fields)

    def replace(self, **changes) -> "EmulatorConfig":
        """Copy with changes; ``readout`` / ``errors`` fields may be given by name too."""
        ro = {k: changes.pop(k) for k in list(changes) if k in ReadoutConfig.__dataclass_fields__}
        if ro:
            changes["readout"] = self.readout.replace(**ro)
        err_fields = ErrorModelConfig.__dataclass_fields__
        own = EmulatorConfig.__dataclass_fields__
        er = {k: changes.pop(k) for k in list(changes) if k in err_fields and k not in own}
        if er:
            changes["errors"] = dataclasses.replace(self.errors, **er)
        return dataclasses.replace(self, **changes)

    @property
    def drive_bias_v(self) -> float:
        """DC bias of the drive electrode (V): ``v_dc_drive_v``, else ``v_dc_v``."""
        return self.v_dc_v if self.v_dc_drive_v is None else self.v_dc_drive_v

    @property
    def sense_bias_v(self) -> float:
        """DC bias of the sense electrode (V): ``v_dc_sense_v``, else ``v_dc_v``."""
        return self.v_dc_v if self.v_dc_sense_v is None else self.v_dc_sense_v

    def bias_field(self, plane: str) -> str:
        """The field that sets ``plane``'s bias: ``v_dc_<plane>_v`` when given, else ``v_dc_v``."""
        own = f"v_dc_{plane}_v"
        return own if getattr(self, own) is not None else "v_dc_v"

    @property
    def physics_noise(self) -> bool:
        """Whether the thermomechanical and pickoff noise act (``noise == 'physical'``)."""
        return self.noise == "physical"

    def effective_errors(self) -> ErrorModelConfig:
        """The error model as it runs: with ``noise='off'`` the seeded terms are 0."""
        if self.noise != "off":
            return self.errors
        return self.errors.replace(**{f: 0.0 for f in SEEDED_ERROR_FIELDS})

    @property
    def dt_s(self) -> float:
        return 1.0 / self.output_rate_hz

    def to_dict(self) -> dict:
        """Every parameter, flattened to plain types (for metadata records)."""
        out = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if dataclasses.is_dataclass(v):
                for k, vv in dataclasses.asdict(v).items():
                    out[f"{f.name}.{k}"] = vv
            else:
                out[f.name] = v
        return out
