r"""One design candidate: its geometry and operating point, and its figures from the real emulator.

A :class:`Candidate` is the paper's topology in a single-layer process
(:mod:`gyro_sim.design.limits`): square beam ``a = b = t``, body and
electrodes of the layer thickness ``b_M = h = t``, body hanging from its end
``e = L_M / 2``. :func:`evaluate` builds the
:class:`~gyro_sim.emulator.config.EmulatorConfig` of the candidate, constructs
a :class:`~gyro_sim.emulator.engine.GyroEmulator` and reads, exactly as the
emulator computes them,

* the white rate noise ``N`` (thermomechanical + pickoff,
  :meth:`~gyro_sim.emulator.engine.GyroEmulator.rate_noise_density`),
* the -3 dB bandwidth (:meth:`~gyro_sim.emulator.engine.GyroEmulator.bandwidth_hz`)
  and the peaking of the rate transfer (largest ``|T(f)| / |T(0)|``),
* the rate validity limit ``rate_limit_rad_s`` (:mod:`gyro_sim.emulator.domain`)
  and the amplitude / gap ratio at full scale (drive, and sense at the
  measurement range),
* the pull-in margin ``min(1 - V_drive / V_pi,drive, 1 - V_sense / V_pi,sense)``
  of the model's statics (``figures()['pull_in_margin']``),
* the drive and sense Q, from the physical damping at the spec's package pressure
  (:mod:`gyro_sim.physics.damping`) unless the spec fixes a constant Q,

and turns each requirement into a violation (dimensionless, ``<= 0`` when met,
mostly a log ratio so the search sees comparable numbers).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from gyro_sim.design.limits import AIR_PACKAGE_PA, LIMITS, VACUUM_PACKAGE_PA, FabricationLimits
from gyro_sim.physics.damping import DEFAULT_ANCHOR_Q
from gyro_sim.physics.params import DeviceParams
from gyro_sim.validation import ParameterError, positive

__all__ = ["DesignSpec", "Candidate", "Evaluation", "evaluate", "bias_rule_v", "RAD_S_RTHZ_PER_DEG_RT_H",
           "CONSTRAINTS"]

#: 1 deg/sqrt(h) in rad/s/sqrt(Hz): ARW[deg/sqrt(h)] = N[rad/s/sqrt(Hz)] (180/pi) 60
RAD_S_RTHZ_PER_DEG_RT_H = math.pi / 180.0 / 60.0

#: fraction of the parallel-plate pull-in voltage used as bias (the model's own margin is then checked)
BIAS_FRACTION_OF_PULL_IN = 0.5

#: the design keeps the amplitudes within this fraction of the linearity limit (the emulator refuses beyond it)
LINEARITY_RESERVE = 0.98

#: the search meets the ARW and the bandwidth with this relative reserve, room for rounding the dimensions
DESIGN_RESERVE = 0.005

#: bound of a violation (a log ratio): stands for zeros, infinities and refused points
VIOLATION_CAP = 100.0

#: requirement name -> what it means (the order is the order of the report)
CONSTRAINTS = {
    "arw": "angle random walk (thermomechanical + pickoff) at most the spec",
    "bandwidth": "-3 dB bandwidth of the rate transfer at least the spec",
    "peaking": "rate transfer at most +3 dB above its DC gain",
    "range": "rate validity limit (linearity / stability) at least the range",
    "linearity": "drive amplitude and full-scale sense amplitude within the linearity limit of the gap",
    "pull_in": "pull-in margin 1 - V/V_pi at least the minimum",
    "v_ac": "V_AC / V_DC at most the limit",
    "drive_frequency": "drive frequency within the band",
    "slenderness": "beam length / thickness within the band",
    "beam_length": "beam length within the band",
    "body_length": "body length within [min, beam length]",
    "body_width": "body width within [layer, max]",
    "rigid_body": "body much stiffer than the beam",
    "trench_aspect": "layer thickness / gap at most the DRIE aspect ratio",
    "model": "the model accepts the operating point (no pull-in)",
}


@dataclass(frozen=True)
class DesignSpec:
    """What the device must meet (SI units).

    Parameters
    ----------
    arw_rad_s_rthz : float
        Largest white rate noise ``N`` (rad/s/sqrt(Hz)).
    bandwidth_hz : float
        Smallest -3 dB bandwidth of the rate output (Hz).
    range_rad_s : float
        Measurement range ``+-R`` (rad/s); also the emulator's ``measurement_range_rad_s``.
    quality_factor : float or None
        ``None`` (default): each candidate's drive and sense Q from the physical damping
        (squeeze film at :attr:`package_pressure_pa`, thermoelastic, ``anchor_q``). A number: a
        constant Q of both modes instead (``damping_model='constant_q'``, capped by the package).
    vacuum : bool
        Vacuum package: ``VACUUM_PACKAGE_PA`` (1 Pa) unless ``pressure_pa`` is given; with a
        fixed Q, its cap is ``q_max_vacuum`` instead of ``q_max_air``.
    pressure_pa : float or None
        Package (air) pressure (Pa); ``None``: 1 atm, or ``VACUUM_PACKAGE_PA`` with ``vacuum``.
    anchor_q : float
        Anchor-loss floor of the physical damping (default 1e5).
    output_rate_hz : float
        Output rate of the emulated part (Hz); the LPF must stay below half of it.
    temperature_k : float
        Temperature of the thermomechanical noise (K).
    pickoff_noise_f_rthz : float
        Input-referred capacitance noise of the pickoff electronics (F/sqrt(Hz)).
    """

    arw_rad_s_rthz: float
    bandwidth_hz: float
    range_rad_s: float
    quality_factor: float | None = None
    vacuum: bool = False
    output_rate_hz: float = 400.0
    temperature_k: float = 300.0
    pickoff_noise_f_rthz: float = 2e-21
    pressure_pa: float | None = None
    anchor_q: float = DEFAULT_ANCHOR_Q

    def __post_init__(self):
        if self.pressure_pa is not None:
            positive("pressure_pa", self.pressure_pa)
        positive("anchor_q", self.anchor_q)
        positive("arw_rad_s_rthz", self.arw_rad_s_rthz)
        positive("bandwidth_hz", self.bandwidth_hz)
        positive("range_rad_s", self.range_rad_s)
        positive("output_rate_hz", self.output_rate_hz, hi=20000.0)
        positive("temperature_k", self.temperature_k)
        positive("pickoff_noise_f_rthz", self.pickoff_noise_f_rthz)
        if self.quality_factor is not None:
            positive("quality_factor", self.quality_factor)
            if self.quality_factor <= 0.5:
                raise ParameterError("quality_factor", self.quality_factor, "must be > 0.5 (underdamped modes)")

    @property
    def physical_damping(self) -> bool:
        """Whether the candidates' Q come from physics (no fixed ``quality_factor``)."""
        return self.quality_factor is None

    @property
    def package_pressure_pa(self) -> float:
        """The package pressure (Pa): ``pressure_pa``, else 1 Pa with ``vacuum``, else 1 atm."""
        if self.pressure_pa is not None:
            return float(self.pressure_pa)
        return VACUUM_PACKAGE_PA if self.vacuum else AIR_PACKAGE_PA

    @property
    def arw_deg_rt_h(self) -> float:
        """The ARW spec in deg/sqrt(h)."""
        return self.arw_rad_s_rthz / RAD_S_RTHZ_PER_DEG_RT_H

    def lpf_max_hz(self) -> float:
        """Highest rate-filter cutoff the output rate allows (Hz): 45 % of it (the LPF is the anti-alias filter)."""
        return 0.45 * self.output_rate_hz

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class Candidate:
    """A device of the paper's topology in a single-layer process, and its operating point (SI).

    Parameters
    ----------
    layer_thickness_m : float
        Device layer ``t`` (m): beam side ``a = b``, body thickness ``b_M`` and electrode height ``h``.
    beam_length_m : float
        ``L`` (m).
    body_length_m : float
        ``L_M`` (m); the eccentricity is ``L_M / 2``.
    body_width_m : float
        ``a_M`` (m), along y (the sense direction).
    gap_m : float
        Electrode gap ``g`` (m), both planes.
    drive_amplitude_fraction : float
        Drive amplitude / gap.
    quality_factor : float or None
        Constant Q of both modes, or ``None``: the physical damping of the spec's package.
    lpf_cutoff_hz : float
        Rate low-pass cutoff (Hz).
    v_dc_v : float
        DC bias on drive and sense (V).
    """

    layer_thickness_m: float
    beam_length_m: float
    body_length_m: float
    body_width_m: float
    gap_m: float
    drive_amplitude_fraction: float
    quality_factor: float | None
    lpf_cutoff_hz: float
    v_dc_v: float

    def device(self) -> DeviceParams:
        """The :class:`DeviceParams` (validated), material of Table 1."""
        t = self.layer_thickness_m
        return DeviceParams(beam_length_m=self.beam_length_m, beam_width_m=t, beam_thickness_m=t,
                            body_length_m=self.body_length_m, body_width_m=self.body_width_m, body_thickness_m=t,
                            eccentricity_m=self.body_length_m / 2, electrode_height_m=t, gap_m=self.gap_m)

    def emulator_overrides(self, spec: DesignSpec, limits: FabricationLimits = LIMITS) -> dict:
        """The :class:`EmulatorConfig` fields this design sets (flat names, SI): the preset's ``emulator:``."""
        damping = ({"damping_model": "physical", "package_pressure_pa": spec.package_pressure_pa,
                    "anchor_q": spec.anchor_q} if self.quality_factor is None
                   else {"quality_factor": self.quality_factor})
        return {"v_dc_v": self.v_dc_v, **damping,
                "drive_amplitude_fraction": self.drive_amplitude_fraction,
                "linearity_limit_fraction": limits.linearity_limit_fraction,
                "output_rate_hz": spec.output_rate_hz, "lpf_cutoff_hz": self.lpf_cutoff_hz,
                "pickoff_noise_f_rthz": spec.pickoff_noise_f_rthz, "measurement_range_rad_s": spec.range_rad_s}

    @property
    def footprint_m2(self) -> float:
        """Plan area of the moving structure with its gaps, ``(L + L_M) (a_M + 2 g)`` (m^2): the objective."""
        return (self.beam_length_m + self.body_length_m) * (self.body_width_m + 2 * self.gap_m)

    def replace(self, **changes) -> "Candidate":
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def bias_rule_v(device: DeviceParams, limits: FabricationLimits = LIMITS) -> float:
    """DC bias (V): half the parallel-plate pull-in voltage, within ``[v_dc_min_v, v_dc_max_v]``.

    The bias does not enter the noise (the pickoff noise is a capacitance
    noise, the force noise is set by the damping): it sets the drive force per
    volt and the electrostatic softening. Half of pull-in leaves a 50 % margin
    on the lumped estimate; the model's own margin is checked against
    ``pull_in_margin_min``.
    """
    v = BIAS_FRACTION_OF_PULL_IN * device.parallel_plate_pull_in_v()
    return float(min(max(v, limits.v_dc_min_v), limits.v_dc_max_v))


@dataclass
class Evaluation:
    """Figures (SI) and requirement violations (dimensionless, ``<= 0`` met) of one candidate."""

    candidate: Candidate
    figures: dict
    violations: dict
    error: str | None = None

    @property
    def feasible(self) -> bool:
        return self.error is None and all(v <= 0 for v in self.violations.values())

    @property
    def total_violation(self) -> float:
        return float(sum(max(v, 0.0) for v in self.violations.values()))

    def worst(self) -> tuple[str, float]:
        """The requirement violated most (name, violation)."""
        name = max(self.violations, key=lambda k: self.violations[k])
        return name, self.violations[name]


def _log_ratio(value: float, limit: float) -> float:
    """``log(value / limit)`` (positive when ``value`` exceeds ``limit``), bounded for zeros and infinities."""
    if not value > 0:
        return -VIOLATION_CAP
    if not math.isfinite(value) or not limit > 0:
        return VIOLATION_CAP
    return float(np.clip(math.log(value / limit), -VIOLATION_CAP, VIOLATION_CAP))


def _bandwidth_hz(f: np.ndarray, gain: np.ndarray) -> float:
    """First frequency (Hz) where the normalised gain falls below ``1/sqrt(2)``, interpolated; ``inf`` if never.

    The same -3 dB definition as :meth:`GyroEmulator.bandwidth_hz`, on a coarser grid with
    linear interpolation (the final design is checked with the emulator's own method).
    """
    below = np.nonzero(gain < 2 ** -0.5)[0]
    if len(below) == 0:
        return float("inf")
    i = int(below[0])
    if i == 0:
        return 0.0
    g0, g1 = gain[i - 1], gain[i]
    return float(f[i - 1] + (f[i] - f[i - 1]) * (g0 - 2 ** -0.5) / (g0 - g1))


def geometry_violations(c: Candidate, limits: FabricationLimits = LIMITS) -> dict:
    """Violations of the limits that couple two dimensions (and of those a caller may have left the box of)."""
    t, L, lm, am, g = c.layer_thickness_m, c.beam_length_m, c.body_length_m, c.body_width_m, c.gap_m
    return {
        "slenderness": max(_log_ratio(limits.slenderness_min, L / t), _log_ratio(L / t, limits.slenderness_max)),
        "beam_length": max(_log_ratio(limits.beam_length_min_m, L), _log_ratio(L, limits.beam_length_max_m)),
        "body_length": max(_log_ratio(limits.body_length_min_m, lm), _log_ratio(lm, L)),
        "body_width": max(_log_ratio(t, am), _log_ratio(am, limits.body_width_max_m)),
        "rigid_body": _log_ratio((lm / L) ** 3 * (t / am), limits.rigid_body_ratio_max),
        "trench_aspect": _log_ratio(t / g, limits.trench_aspect_max),
    }


def evaluate(c: Candidate, spec: DesignSpec, limits: FabricationLimits = LIMITS, *, n_freq: int = 1500) -> Evaluation:
    """Figures of ``c`` from the emulator and the violation of every requirement of ``spec``.

    The emulator is built with one axis, ``fidelity='carrier'`` (no output-rate
    integrator: the figures do not depend on the fidelity), no start-up
    calibration and ``allow_nonlinear`` (so a too-large amplitude is a graded
    violation, not an exception).

    Parameters
    ----------
    c : Candidate
    spec : DesignSpec
    limits : FabricationLimits
    n_freq : int
        Frequencies (0 .. output rate / 2) on which the rate transfer (peaking, bandwidth) is evaluated.

    Returns
    -------
    Evaluation
        ``figures`` in SI (``arw_rad_s_rthz``, ``bandwidth_hz``, ``rate_limit_rad_s``, ...);
        ``violations`` as in :data:`CONSTRAINTS`; ``error`` when the model refused the point.
    """
    from gyro_sim.emulator.config import EmulatorConfig
    from gyro_sim.emulator.engine import GyroEmulator
    from gyro_sim.physics.dynamics import DRIVE, SENSE

    viol = {k: 0.0 for k in CONSTRAINTS}
    viol.update(geometry_violations(c, limits))
    try:
        device = c.device()
        cfg = EmulatorConfig.make(device=device, n_axes=1, fidelity="carrier", allow_nonlinear=True,
                                  temperature_k=spec.temperature_k, **c.emulator_overrides(spec, limits))
        emu = GyroEmulator(cfg, seed=0, _calibrate=False)
    except ValueError as exc:  # ParameterError, PullInError: the model refuses this point
        viol["model"] = VIOLATION_CAP
        return Evaluation(c, {"footprint_m2": c.footprint_m2}, viol, error=str(exc))
    m = emu.models[0]
    nd = emu.rate_noise_density()
    f = np.linspace(0.0, spec.output_rate_hz / 2, n_freq)
    T = np.abs(emu.rate_transfer(f)[:, 0])
    T = T / T[0]
    peak = float(T.max())
    bw = _bandwidth_hz(f, T)
    summ = m.summary()
    margin = min(summ["drive_pull_in_margin"], summ["sense_pull_in_margin"])
    fn = m.natural_frequencies_hz()
    fd = float(emu.w_drive_nominal[0] / (2 * np.pi))
    fig = {
        "arw_rad_s_rthz": float(nd["total"][0]),
        "arw_thermomechanical_rad_s_rthz": float(nd["thermomechanical"][0]),
        "arw_pickoff_rad_s_rthz": float(nd["pickoff"][0]),
        "bandwidth_hz": bw if math.isfinite(bw) else spec.output_rate_hz / 2,
        "peaking": peak,
        "rate_limit_rad_s": float(emu.rate_limit_rad_s[0]),
        "rate_limit_set_by": emu.rate_limit_set_by[0],
        "amplitude_gap_ratio": float(emu.amplitude_gap_ratio),
        "pull_in_margin": float(margin),
        "pull_in_v": float(min(m.statics[DRIVE].pull_in_v, m.statics[SENSE].pull_in_v)),
        "v_dc_v": c.v_dc_v,
        "v_ac_v": float(emu.v_ac_v),
        "drive_frequency_hz": fd,
        "sense_frequency_hz": float(fn[SENSE]),
        "mode_split_hz": float(fn[SENSE] - fn[DRIVE]),
        "drive_amplitude_m": float(emu.drive_amplitude_m[0]),
        "q_drive": float(emu.q_drive[0]),
        "q_sense": float(emu.q_sense[0]),
        "body_mass_kg": device.body_mass_kg,
        "footprint_m2": c.footprint_m2,
    }
    viol.update({
        "arw": _log_ratio(fig["arw_rad_s_rthz"], (1 - DESIGN_RESERVE) * spec.arw_rad_s_rthz),
        "bandwidth": _log_ratio((1 + DESIGN_RESERVE) * spec.bandwidth_hz, fig["bandwidth_hz"]),
        "peaking": _log_ratio(peak, limits.peaking_max),
        "range": _log_ratio(spec.range_rad_s, fig["rate_limit_rad_s"]),
        "linearity": _log_ratio(fig["amplitude_gap_ratio"], LINEARITY_RESERVE * limits.linearity_limit_fraction),
        "pull_in": _log_ratio(1.0 - margin, 1.0 - limits.pull_in_margin_min),
        "v_ac": _log_ratio(fig["v_ac_v"], limits.v_ac_over_v_dc_max * c.v_dc_v),
        "drive_frequency": max(_log_ratio(limits.drive_frequency_min_hz, fd),
                               _log_ratio(fd, limits.drive_frequency_max_hz)),
    })
    return Evaluation(c, fig, viol)
