"""Device parameters of the cantilever-beam / eccentric-rigid-body gyroscope.

All values are SI. The defaults are Table 1 of Lajimi, Heppler and
Abdel-Rahman, interpreted as in ``PHYSICS-NOTES.md``:

* beam: length ``L``, width ``a`` (along y) and thickness ``b`` (along z),
  square here, so ``I = a b^3 / 12`` in both bending planes;
* end body: a box ``L_M x a_M x b_M`` (x, y, z) whose centre of mass sits at
  eccentricity ``e`` from the beam end along x (``e = L_M / 2``);
* electrodes: gap ``g`` between the body face and each side electrode, height
  ``h``, face length ``L_M = 2 e``: area ``A = 2 e h``.

Bending in y (``v``, the sense mode) rotates sections about z (body inertia
``J33``); bending in z (``w``, the drive mode) rotates them about y (``J22``).

References
----------
.. [1] S. A. M. Lajimi, G. Heppler, E. Abdel-Rahman, "A new cantilever
   beam-rigid-body MEMS gyroscope: mathematical model and linear dynamics",
   Table 1.
"""
from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, fields
from pathlib import Path

from gyro_sim.validation import InputFileError, ParameterError

__all__ = ["DeviceParams", "BOLTZMANN_J_K", "read_text", "parse_text", "LENGTH_FIELDS", "SIGNED_FIELDS"]

#: Boltzmann constant (J/K), exact in the 2019 SI
BOLTZMANN_J_K = 1.380649e-23
#: the lengths of the device, scaled by ``1 + alpha dT`` in :meth:`DeviceParams.at_temperature`
LENGTH_FIELDS = ("beam_length_m", "beam_width_m", "beam_thickness_m", "body_length_m", "body_width_m",
                 "body_thickness_m", "eccentricity_m", "electrode_height_m", "gap_m")
#: fields that may be zero or negative (every other field must be > 0)
SIGNED_FIELDS = ("youngs_modulus_tc_per_k", "thermal_expansion_per_k", "cross_section_skew_rad")
#: largest ``|cross_section_skew_rad|`` (rad): the O(tan^2) change of the sense-plane second moment is
#: neglected, at most 1e-4 of its stiffness here (:mod:`gyro_sim.physics.cross_section`)
MAX_CROSS_SECTION_SKEW_RAD = 0.01


def _yaml_load(text: str):
    """``yaml.safe_load`` that also reads YAML 1.2 floats such as ``2e-6``.

    PyYAML implements YAML 1.1, whose float pattern needs a dot, so a
    hand-written ``gap_m: 2e-6`` would load as the string ``'2e-6'``.
    """
    import re

    import yaml

    class _Loader(yaml.SafeLoader):
        pass

    _Loader.add_implicit_resolver(
        "tag:yaml.org,2002:float",
        re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9][0-9_]*)[eE][-+]?[0-9]+$"),
        list("-+0123456789."),
    )
    return yaml.load(text, Loader=_Loader)


@dataclass(frozen=True)
class DeviceParams:
    """Geometry and material of the device (SI units).

    Parameters
    ----------
    beam_length_m : float
        Beam length ``L`` (m). Table 1: 300 um.
    beam_width_m : float
        Beam cross-section side along y, ``a`` (m). Table 1: 5 um.
    beam_thickness_m : float
        Beam cross-section side along z, ``b`` (m). Table 1: 5 um.
    body_length_m : float
        End body length along x, ``L_M`` (m). Table 1: 50 um.
    body_width_m : float
        End body side along y, ``a_M`` (m). Table 1: 20 um.
    body_thickness_m : float
        End body side along z, ``b_M`` (m). Table 1: 5 um.
    eccentricity_m : float
        Beam end to body centre of mass along x, ``e`` (m). Table 1: 25 um.
        Must lie in ``(0, body_length_m]`` (the centre of mass lies inside
        the body).
    electrode_height_m : float
        Electrode height ``h`` (m). Table 1: 5 um.
    gap_m : float
        Electrode gap ``g`` at zero bias, equal in both planes (m). Table 1: 2 um.
    youngs_modulus_pa : float
        ``E`` (Pa). Table 1: 160 GPa.
    density_kg_m3 : float
        ``rho`` (kg/m^3). Table 1: 2330.
    permittivity_f_m : float
        ``eps`` (F/m). Table 1: 8.854e-12.
    youngs_modulus_tc_per_k : float
        Temperature coefficient of ``E``, ``TCE`` (1/K): ``E(T) = E0 (1 + TCE dT)``. Default
        -60e-6 (silicon); may be negative.
    thermal_expansion_per_k : float
        Linear thermal expansion ``alpha`` (1/K): every length scales by ``1 + alpha dT``.
        Default 2.6e-6 (silicon); may be negative.
    reference_temperature_k : float
        Temperature at which the other fields hold (K). Default 300.
    thermal_conductivity_w_m_k : float
        ``kappa`` (W/(m K)) for thermoelastic damping. Default 148 (silicon, 300 K).
    specific_heat_j_kg_k : float
        ``c_p`` (J/(kg K)) for thermoelastic damping. Default 712 (silicon, 300 K).
    cross_section_skew_rad : float
        Shear angle ``delta`` of the beam's parallelogram cross-section (rad): the faces normal to z
        stay flat and the side faces lean by ``delta`` from z towards y, ``s = b tan(delta)``. It gives
        the product of area ``I_vw = a b^2 s / 12`` and the elastic cross-stiffness of the two
        bending planes, the source of quadrature (:mod:`gyro_sim.physics.cross_section`). Default 0
        (a perfect section); signed, ``|delta| <= 0.01``.

    Temperature
    -----------
    :meth:`at_temperature` gives the device at another temperature: ``E`` by the linear law,
    every length (beam, body, eccentricity, electrode, gap) times ``1 + alpha dT``, the mass
    conserved (``rho`` times ``(1 + alpha dT)^-3``); permittivity, ``kappa`` and ``c_p`` are
    held. Every purely mechanical frequency then scales as ``sqrt((1 + TCE dT)(1 + alpha dT))``.
    """

    beam_length_m: float = 300e-6
    beam_width_m: float = 5e-6
    beam_thickness_m: float = 5e-6
    body_length_m: float = 50e-6
    body_width_m: float = 20e-6
    body_thickness_m: float = 5e-6
    eccentricity_m: float = 25e-6
    electrode_height_m: float = 5e-6
    gap_m: float = 2e-6
    youngs_modulus_pa: float = 160e9
    density_kg_m3: float = 2330.0
    permittivity_f_m: float = 8.854e-12
    youngs_modulus_tc_per_k: float = -60e-6
    thermal_expansion_per_k: float = 2.6e-6
    reference_temperature_k: float = 300.0
    thermal_conductivity_w_m_k: float = 148.0
    specific_heat_j_kg_k: float = 712.0
    cross_section_skew_rad: float = 0.0

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ParameterError(f.name, value, "must be a real number")
            if not math.isfinite(value):
                raise ParameterError(f.name, value, "must be finite")
            if value <= 0 and f.name not in SIGNED_FIELDS:
                raise ParameterError(f.name, value, "must be > 0")
            object.__setattr__(self, f.name, float(value))
        if abs(self.cross_section_skew_rad) > MAX_CROSS_SECTION_SKEW_RAD:
            raise ParameterError("cross_section_skew_rad", self.cross_section_skew_rad,
                                 f"|shear angle| must be <= {MAX_CROSS_SECTION_SKEW_RAD:g} rad (small-skew model)")
        if self.eccentricity_m > self.body_length_m:
            raise ParameterError(
                "eccentricity_m",
                self.eccentricity_m,
                f"centre of mass beyond the body (body_length_m={self.body_length_m!r})",
            )
        if self.electrode_height_m > max(self.body_width_m, self.body_thickness_m) * 1.000001:
            raise ParameterError(
                "electrode_height_m", self.electrode_height_m, "taller than the body face it acts on"
            )

    # ---------------------------------------------------------------- derived
    @property
    def second_moment_m4(self) -> float:
        """Beam second moment of area ``I = a b^3 / 12`` (m^4), used in both planes."""
        return self.beam_width_m * self.beam_thickness_m**3 / 12.0

    @property
    def cross_section_product_m4(self) -> float:
        """Centroidal product of area ``I_vw = int y z dA = a b^2 s / 12``, ``s = b tan(delta)`` (m^4).

        Zero for the perfect section; ``I_vw / I = tan(delta)`` for a square one
        (:mod:`gyro_sim.physics.cross_section`).
        """
        return self.beam_width_m * self.beam_thickness_m**3 * math.tan(self.cross_section_skew_rad) / 12.0

    @property
    def bending_stiffness_n_m2(self) -> float:
        """``E I`` (N m^2)."""
        return self.youngs_modulus_pa * self.second_moment_m4

    @property
    def beam_mass_per_length_kg_m(self) -> float:
        """``m = rho a b`` (kg/m)."""
        return self.density_kg_m3 * self.beam_width_m * self.beam_thickness_m

    @property
    def beam_rotary_inertia_kg_m(self) -> float:
        """Section rotary inertia per unit length ``J = rho I`` (kg m)."""
        return self.density_kg_m3 * self.second_moment_m4

    @property
    def beam_mass_kg(self) -> float:
        """Beam mass ``m L`` (kg)."""
        return self.beam_mass_per_length_kg_m * self.beam_length_m

    @property
    def body_mass_kg(self) -> float:
        """End body mass ``M = rho L_M a_M b_M`` (kg)."""
        return self.density_kg_m3 * self.body_length_m * self.body_width_m * self.body_thickness_m

    @property
    def j11_kg_m2(self) -> float:
        """Body inertia about x through its centre of mass, ``M (a_M^2 + b_M^2) / 12``."""
        return self.body_mass_kg * (self.body_width_m**2 + self.body_thickness_m**2) / 12.0

    @property
    def j22_kg_m2(self) -> float:
        """Body inertia about y through its centre of mass, ``M (L_M^2 + b_M^2) / 12``."""
        return self.body_mass_kg * (self.body_length_m**2 + self.body_thickness_m**2) / 12.0

    @property
    def j33_kg_m2(self) -> float:
        """Body inertia about z through its centre of mass, ``M (L_M^2 + a_M^2) / 12``."""
        return self.body_mass_kg * (self.body_length_m**2 + self.body_width_m**2) / 12.0

    @property
    def electrode_area_m2(self) -> float:
        """Electrode area ``A = 2 e h`` (m^2)."""
        return 2.0 * self.eccentricity_m * self.electrode_height_m

    @property
    def stiffness_at_com_n_m(self) -> float:
        """Static stiffness of the massless beam at the body's centre of mass (N/m).

        ``k = EI / (L^3/3 + e L^2 + e^2 L)``: a unit force at ``x = L + e``
        gives ``v(L) + e v'(L) = (L^3/3 + e L^2/2) + e (L^2/2 + e L)`` per EI.
        """
        L, e = self.beam_length_m, self.eccentricity_m
        return self.bending_stiffness_n_m2 / (L**3 / 3 + e * L**2 + e**2 * L)

    def parallel_plate_pull_in_v(self) -> float:
        """Lumped parallel-plate pull-in voltage ``sqrt(8 k g^3 / (27 eps A))`` (V)."""
        return math.sqrt(
            8 * self.stiffness_at_com_n_m * self.gap_m**3 / (27 * self.permittivity_f_m * self.electrode_area_m2)
        )

    def at_temperature(self, temperature_k: float) -> "DeviceParams":
        """The device at ``temperature_k`` (K): linear laws from :attr:`reference_temperature_k`.

        ``E = E0 (1 + TCE dT)``, every length of :data:`LENGTH_FIELDS` times ``1 + alpha dT``,
        ``rho`` times ``(1 + alpha dT)^-3`` (mass conserved). The result holds at ``temperature_k``:
        its reference temperature is ``temperature_k`` and its coefficients are the tangent ones
        there, ``TCE / (1 + TCE dT)`` and ``alpha / (1 + alpha dT)``, so that
        ``d.at_temperature(T1).at_temperature(T2)`` equals ``d.at_temperature(T2)`` (to rounding).
        At the reference temperature it returns ``self`` (exactly today's device).

        Raises
        ------
        ParameterError
            ``temperature_k`` not > 0, or so far from the reference that ``1 + TCE dT`` or
            ``1 + alpha dT`` is not positive.

        Examples
        --------
        >>> d = DeviceParams()
        >>> d.at_temperature(300.0) is d
        True
        >>> hot = d.at_temperature(340.0)
        >>> round(hot.youngs_modulus_pa / d.youngs_modulus_pa, 6), round(hot.gap_m / d.gap_m, 7)
        (0.9976, 1.000104)
        """
        if isinstance(temperature_k, bool) or not isinstance(temperature_k, (int, float)) \
                or not math.isfinite(temperature_k) or temperature_k <= 0:
            raise ParameterError("temperature_k", temperature_k, "must be a finite temperature > 0 K")
        T = float(temperature_k)
        if T == self.reference_temperature_k:
            return self
        dt = T - self.reference_temperature_k
        fe = 1.0 + self.youngs_modulus_tc_per_k * dt
        fl = 1.0 + self.thermal_expansion_per_k * dt
        if not (fe > 0 and fl > 0):
            raise ParameterError("temperature_k", temperature_k,
                                 f"{dt:+g} K from the reference {self.reference_temperature_k:g} K: the linear "
                                 f"laws give 1 + TCE dT = {fe:g}, 1 + alpha dT = {fl:g} (must be > 0)")
        changes = {name: getattr(self, name) * fl for name in LENGTH_FIELDS}
        changes.update(youngs_modulus_pa=self.youngs_modulus_pa * fe, density_kg_m3=self.density_kg_m3 / fl**3,
                       youngs_modulus_tc_per_k=self.youngs_modulus_tc_per_k / fe,
                       thermal_expansion_per_k=self.thermal_expansion_per_k / fl, reference_temperature_k=T)
        return dataclasses.replace(self, **changes)

    def derived(self) -> dict:
        """All derived quantities, SI, units in the key names."""
        return {
            "second_moment_m4": self.second_moment_m4,
            "bending_stiffness_n_m2": self.bending_stiffness_n_m2,
            "beam_mass_per_length_kg_m": self.beam_mass_per_length_kg_m,
            "beam_mass_kg": self.beam_mass_kg,
            "body_mass_kg": self.body_mass_kg,
            "j11_kg_m2": self.j11_kg_m2,
            "j22_kg_m2": self.j22_kg_m2,
            "j33_kg_m2": self.j33_kg_m2,
            "electrode_area_m2": self.electrode_area_m2,
            "stiffness_at_com_n_m": self.stiffness_at_com_n_m,
            "parallel_plate_pull_in_v": self.parallel_plate_pull_in_v(),
        }

    # ------------------------------------------------------------------- I/O
    def replace(self, **changes) -> "DeviceParams":
        """A copy with ``changes`` applied (validated)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict, source: str = "input") -> "DeviceParams":
        """Build from a mapping; unknown keys are an error, missing keys keep Table 1."""
        if not isinstance(data, dict):
            raise ParameterError(source, type(data).__name__, "device parameters must be a mapping")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ParameterError(
                unknown[0],
                data[unknown[0]],
                f"unknown device parameter in {source} (known: {', '.join(sorted(known))})",
            )
        return cls(**data)

    @classmethod
    def from_file(cls, path) -> "DeviceParams":
        """Load from a ``.yaml``/``.yml``, ``.toml`` or ``.json`` file.

        The file holds a flat mapping of field names to SI values, optionally
        under a top-level ``device`` key.

        Raises
        ------
        InputFileError
            The file is missing, a directory, unreadable, not UTF-8 text, or
            malformed (the message gives the file, line and column).
        ParameterError
            Unsupported suffix, unknown field or invalid value.
        """
        path = Path(path)
        suffix = path.suffix.lower()
        if path.is_dir():
            raise InputFileError(f"device parameter file {path}: is a directory, expected a .yaml/.toml/.json file")
        if suffix not in (".yaml", ".yml", ".toml", ".json"):
            raise ParameterError("path", str(path), "device parameter files must be .yaml, .yml, .toml or .json")
        text = read_text(path)
        data = parse_text(text, suffix, path)
        if isinstance(data, dict) and set(data) == {"device"}:
            data = data["device"]
        return cls.from_dict(data, source=str(path))

    def save(self, path) -> None:
        """Write to ``.yaml``/``.yml``, ``.toml`` or ``.json`` (by suffix)."""
        path = Path(path)
        suffix = path.suffix.lower()
        data = self.to_dict()
        if suffix in (".yaml", ".yml"):
            import yaml

            text = yaml.safe_dump({"device": data}, sort_keys=False)
        elif suffix == ".toml":
            text = "[device]\n" + "".join(f"{k} = {v!r}\n" for k, v in data.items())
        elif suffix == ".json":
            text = json.dumps({"device": data}, indent=2)
        else:
            raise ParameterError("path", str(path), "device parameter files must be .yaml, .yml, .toml or .json")
        path.write_text(text)


def read_text(path: Path) -> str:
    """A parameter file's text; a missing, unreadable or binary file is an :class:`InputFileError`.

    Shared by every reader of parameter files (devices, presets), so their errors read alike.
    """
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputFileError(
            f"device parameter file not found: {path}; give an existing .yaml/.toml/.json file"
        ) from None
    except OSError as exc:
        raise InputFileError(f"device parameter file {path}: cannot read it ({exc.strerror or exc})") from None
    except UnicodeDecodeError as exc:
        raise InputFileError(
            f"device parameter file {path}: not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at offset {exc.start})"
        ) from None


def parse_text(text: str, suffix: str, path: Path):
    """Parse YAML/TOML/JSON; a syntax error is one :class:`InputFileError` line with line and column (1-based)."""
    import re

    if suffix == ".json":
        try:
            return json.loads(text)
        except json.JSONDecodeError as exc:
            raise InputFileError(f"{path}: line {exc.lineno}, column {exc.colno}: malformed JSON: {exc.msg}") from None
    if suffix == ".toml":
        import tomllib

        try:
            return tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            msg = str(exc)
            m = re.search(r"\s*\(at line (\d+), column (\d+)\)\s*$", msg)
            where = f"line {m.group(1)}, column {m.group(2)}: " if m else ""
            msg = msg[: m.start()] if m else msg
            raise InputFileError(f"{path}: {where}malformed TOML: {msg}") from None
    import yaml

    try:
        return _yaml_load(text) or {}
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        context = getattr(exc, "context", None)
        cmark = getattr(exc, "context_mark", None)
        if context and cmark is not None and cmark is not mark:
            context = f"{context} at line {cmark.line + 1}, column {cmark.column + 1}"
        raise InputFileError(
            f"{path}: {where}malformed YAML: {problem}" + (f" ({context})" if context else "")
        ) from None
