"""Fabrication and operating limits of the design search (SI), each with its reason.

The search (:mod:`gyro_sim.design.search`) keeps the paper's topology — a
cantilever beam carrying an end body that hangs from its own end
(``e = L_M / 2``), with one parallel-plate electrode per bending plane — and
assumes a **single-layer SOI/DRIE process**: the beam, the body and the
electrodes are etched from one device layer of thickness ``t``, so

* ``b = b_M = h = t`` (beam thickness, body thickness, electrode height), and
* the beam is square, ``a = b = t``: the physics core uses one second moment
  ``I = a b^3 / 12`` for *both* bending planes (:class:`~gyro_sim.physics.params.DeviceParams`),
  which is exact only for a square section.

The free geometry is then ``t``, the beam length ``L``, the body length ``L_M``
and width ``a_M`` (along y, the sense direction) and the gap ``g``. The mode
split comes from the body alone: ``J33 - J22 = M (a_M^2 - t^2) / 12``, so
``a_M = t`` matches the modes and ``a_M > t`` puts the sense mode below the
drive mode. Limits that involve two dimensions (slenderness, trench aspect
ratio, rigid body) are checked as constraints; the rest bound the search box.

Table (``FabricationLimits()`` defaults)::

    quantity                     range            reason
    device layer t               2 .. 100 um      SOI device layers on the market; t >= min feature
    min feature                  2 um             lithography + DRIE critical dimension of a released line
    beam length L                50 .. 3000 um    longer released cantilevers stick/sag in release and handling
    beam slenderness L / t       10 .. 200        >= 10: Euler-Bernoulli (shear < ~1 %); <= 200: release stiction
    body length L_M              10 um .. L       the body is the end mass, not a second beam
    body width a_M               t .. 1000 um     a_M >= t: at least as wide as the beam; 1 mm die budget
    rigid body (L_M/L)^3 (t/a_M) <= 0.01          body >= 100x stiffer than the beam out of plane (model: rigid)
    gap g                        1.5 .. 20 um     DRIE trench floor; beyond 20 um parallel-plate drive is impractical
    trench aspect t / g          <= 25            DRIE aspect ratio with usable sidewalls
    drive amplitude / gap        0.005 .. 0.1     <= linearity_limit_fraction (the emulator's linearity limit)
    bias V_DC                    1 .. 40 V        standard (non-HV) CMOS ASIC with a charge pump
    pull-in margin 1 - V/V_pi    >= 0.3           bias at most 70 % of the model's pull-in voltage
    drive AC / DC, V_AC / V_DC   <= 0.25          the neglected 2w force term is V_AC / (4 V_DC) <= 6 % of the drive
    drive frequency              5 .. 100 kHz     above the vibration/acoustic environment; ASIC bandwidth
    package pressure             101 325 Pa       air at 1 atm (default; --pressure-pa sets any)
    package pressure (--vacuum)  1 Pa             wafer-level vacuum package with getter (~0.1-1 Pa)
    Q (only with --q, fixed Q)   10 .. 200 / 1e4  air / --vacuum caps of a typed-in Q (the old model)
    rate response peaking        <= sqrt(2)       no more than +3 dB above the DC gain at any frequency

The quality factor is not a design variable: each candidate's drive and sense Q come from its
own geometry at the package pressure (:mod:`gyro_sim.physics.damping`: squeeze film in the
``2 e x t`` electrode gap, thermoelastic loss of the beam, the anchor floor). ``--q`` still fixes
a constant Q instead (capped as in the table), to compare with the typed-in model.

On top of the table the search keeps a reserve for rounding the drawn
dimensions (10 nm grid): 0.5 % on the ARW and the bandwidth, 2 % on the
linearity limit (:mod:`gyro_sim.design.candidate`).

Not modelled (the physics core has no term for them): release holes in wide
bodies (they lower the mass by ~20-30 % and vent the squeeze film), slide-film damping in
the other plane's gap, gravity sag (``9.81 / w^2``, below 3 nm at 5 kHz and more) and the
electrode fringing field.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from gyro_sim.validation import ParameterError, positive

__all__ = ["FabricationLimits", "LIMITS", "LIMIT_REASONS", "AIR_PACKAGE_PA", "VACUUM_PACKAGE_PA"]

#: package pressure of an air package (Pa): 1 atm
AIR_PACKAGE_PA = 101325.0
#: package pressure of ``--vacuum`` (Pa): the upper end of a getter-pumped wafer-level vacuum package
VACUUM_PACKAGE_PA = 1.0


@dataclass(frozen=True)
class FabricationLimits:
    """Limits of the process, the package and the electronics (SI units).

    Every field is one row of the table in the module docstring; the reason of
    each is in :data:`LIMIT_REASONS`.
    """

    layer_min_m: float = 2e-6
    layer_max_m: float = 100e-6
    min_feature_m: float = 2e-6
    beam_length_min_m: float = 50e-6
    beam_length_max_m: float = 3000e-6
    slenderness_min: float = 10.0
    slenderness_max: float = 200.0
    body_length_min_m: float = 10e-6
    body_width_max_m: float = 1000e-6
    rigid_body_ratio_max: float = 0.01
    gap_min_m: float = 1.5e-6
    gap_max_m: float = 20e-6
    trench_aspect_max: float = 25.0
    drive_fraction_min: float = 0.005
    linearity_limit_fraction: float = 0.1
    v_dc_min_v: float = 1.0
    v_dc_max_v: float = 40.0
    pull_in_margin_min: float = 0.3
    v_ac_over_v_dc_max: float = 0.25
    drive_frequency_min_hz: float = 5e3
    drive_frequency_max_hz: float = 100e3
    q_min: float = 10.0
    q_max_air: float = 200.0
    q_max_vacuum: float = 1e4
    peaking_max: float = 2.0 ** 0.5

    def __post_init__(self):
        for f in dataclasses.fields(self):
            positive(f.name, getattr(self, f.name))
        for lo, hi in (("layer_min_m", "layer_max_m"), ("beam_length_min_m", "beam_length_max_m"),
                       ("slenderness_min", "slenderness_max"), ("gap_min_m", "gap_max_m"),
                       ("v_dc_min_v", "v_dc_max_v"), ("drive_frequency_min_hz", "drive_frequency_max_hz"),
                       ("q_min", "q_max_air"), ("q_max_air", "q_max_vacuum"),
                       ("drive_fraction_min", "linearity_limit_fraction")):
            if getattr(self, lo) >= getattr(self, hi):
                raise ParameterError(lo, getattr(self, lo), f"must be below {hi}={getattr(self, hi)!r}")
        if self.pull_in_margin_min >= 1:
            raise ParameterError("pull_in_margin_min", self.pull_in_margin_min, "must be < 1")

    def q_max(self, vacuum: bool) -> float:
        """Largest quality factor of the package (dimensionless): vacuum or air."""
        return self.q_max_vacuum if vacuum else self.q_max_air

    def replace(self, **changes) -> "FabricationLimits":
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


#: the default limits (the table of the module docstring)
LIMITS = FabricationLimits()

#: one line of reason per limit (keys: the fields of :class:`FabricationLimits`)
LIMIT_REASONS = {
    "layer_min_m": "thinnest SOI device layer; the square beam (a = b = t) must be >= the min feature",
    "layer_max_m": "thickest SOI device layer offered for DRIE structures",
    "min_feature_m": "lithography + DRIE critical dimension of a released line",
    "beam_length_min_m": "shorter beams are not slender enough and the body dominates",
    "beam_length_max_m": "longer released cantilevers stick or break in release and handling",
    "slenderness_min": "Euler-Bernoulli beam (shear deformation below ~1 %)",
    "slenderness_max": "release stiction of long thin cantilevers",
    "body_length_min_m": "the end body is at least a few features long",
    "body_width_max_m": "die budget (1 mm body)",
    "rigid_body_ratio_max": "the body must be >= 100x stiffer than the beam: the model treats it as rigid",
    "gap_min_m": "narrowest DRIE trench through the device layer",
    "gap_max_m": "parallel-plate drive and pickoff lose 1/g^2; wider gaps are impractical",
    "trench_aspect_max": "DRIE aspect ratio with usable sidewalls",
    "drive_fraction_min": "below this the drive is lost in electrical feedthrough",
    "linearity_limit_fraction": "the emulator's linearity limit (amplitude / gap) for the drive and the sense",
    "v_dc_min_v": "pickoff needs a bias",
    "v_dc_max_v": "standard (non-HV) CMOS ASIC with a charge pump",
    "pull_in_margin_min": "bias at most 70 % of the pull-in voltage (1 - V/V_pi >= 0.3)",
    "v_ac_over_v_dc_max": "the neglected 2w drive force is V_AC / (4 V_DC) of the drive: <= 6 %",
    "drive_frequency_min_hz": "stay above the mechanical vibration and acoustic environment",
    "drive_frequency_max_hz": "drive/sense ASIC bandwidth",
    "q_min": "lowest fixed Q (--q) accepted (strong damping wastes the drive)",
    "q_max_air": "cap of a fixed Q (--q) in air: the paper's Table-1 value, Q = 200",
    "q_max_vacuum": "cap of a fixed Q (--q) with --vacuum: Q ~ 1e4",
    "peaking_max": "rate response at most +3 dB above its DC gain at any frequency",
}
