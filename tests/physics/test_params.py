"""Device parameters: Table 1 defaults, derived quantities by hand, validation, file round trips.

Every derived quantity is recomputed here from its textbook formula with the
Table 1 numbers typed in again (not read from the dataclass), so a wrong
default or a wrong formula both fail.
"""
from __future__ import annotations

import json
import math

import pytest

from gyro_sim.physics.params import DeviceParams
from gyro_sim.validation import ParameterError

# Table 1 of the paper, SI (typed in independently of gyro_sim.physics.params)
L, a, b = 300e-6, 5e-6, 5e-6
L_M, a_M, b_M = 50e-6, 20e-6, 5e-6
h, g, e = 5e-6, 2e-6, 25e-6
E, rho, eps = 160e9, 2330.0, 8.854e-12

# Derived quantities are a few float operations on exact inputs: agreement to
# a few ulp is expected, 1e-12 relative leaves room for re-association only.
REL = 1e-12


def test_table1_defaults():
    p = DeviceParams()
    expected = dict(
        beam_length_m=L, beam_width_m=a, beam_thickness_m=b,
        body_length_m=L_M, body_width_m=a_M, body_thickness_m=b_M,
        eccentricity_m=e, electrode_height_m=h, gap_m=g,
        youngs_modulus_pa=E, density_kg_m3=rho, permittivity_f_m=eps,
        # temperature laws and thermoelastic constants of silicon (issue 17)
        youngs_modulus_tc_per_k=-60e-6, thermal_expansion_per_k=2.6e-6, reference_temperature_k=300.0,
        thermal_conductivity_w_m_k=148.0, specific_heat_j_kg_k=712.0,
        cross_section_skew_rad=0.0,  # a perfect section (issue 17, quadrature)
    )
    assert p.to_dict() == expected  # exact: these are the literal defaults


def test_derived_quantities_by_hand():
    p = DeviceParams()
    I = a * b**3 / 12
    m = rho * a * b
    M = rho * L_M * a_M * b_M
    hand = {
        "second_moment_m4": I,
        "bending_stiffness_n_m2": E * I,
        "beam_mass_per_length_kg_m": m,
        "beam_mass_kg": m * L,
        "body_mass_kg": M,
        "j11_kg_m2": M * (a_M**2 + b_M**2) / 12,
        "j22_kg_m2": M * (L_M**2 + b_M**2) / 12,
        "j33_kg_m2": M * (L_M**2 + a_M**2) / 12,
        "electrode_area_m2": 2 * e * h,
        "stiffness_at_com_n_m": E * I / (L**3 / 3 + e * L**2 + e**2 * L),
    }
    d = p.derived()
    for key, value in hand.items():
        assert d[key] == pytest.approx(value, rel=REL), key
        assert getattr(p, key) == pytest.approx(value, rel=REL), key
    # printed values a reader can check against the paper's numbers
    assert I == pytest.approx(5.2083333e-23, rel=1e-7)
    assert M == pytest.approx(1.165e-11, rel=1e-12)
    # J22 != J33: the drive and sense planes are not matched by construction
    assert (d["j33_kg_m2"] - d["j22_kg_m2"]) / d["j33_kg_m2"] == pytest.approx((a_M**2 - b_M**2) / (L_M**2 + a_M**2))


def test_stiffness_at_com_is_the_unit_load_compliance():
    """Second route to k: superpose the textbook tip-force and tip-moment deflections.

    A force P at x = L + e is a force P and a moment P e at the beam end:
    v(L) = P L^3/3EI + P e L^2/2EI, v'(L) = P L^2/2EI + P e L/EI, v_c = v(L) + e v'(L).
    """
    p = DeviceParams()
    EI = E * a * b**3 / 12
    vL = L**3 / (3 * EI) + e * L**2 / (2 * EI)
    th = L**2 / (2 * EI) + e * L / EI
    assert p.stiffness_at_com_n_m == pytest.approx(1.0 / (vL + e * th), rel=REL)


def test_parallel_plate_pull_in_formula():
    p = DeviceParams()
    k = E * a * b**3 / 12 / (L**3 / 3 + e * L**2 + e**2 * L)
    assert p.parallel_plate_pull_in_v() == pytest.approx(math.sqrt(8 * k * g**3 / (27 * eps * 2 * e * h)), rel=REL)


BAD_VALUES = [
    ("beam_length_m", -300e-6),
    ("beam_length_m", 0.0),
    ("gap_m", 0.0),
    ("gap_m", -1e-6),
    ("gap_m", float("nan")),
    ("youngs_modulus_pa", float("inf")),
    ("density_kg_m3", float("-inf")),
    ("permittivity_f_m", float("nan")),
    ("eccentricity_m", 60e-6),  # centre of mass beyond the 50 um body
    ("eccentricity_m", 0.0),
    ("beam_width_m", "5e-6"),  # a string is not a number
    ("body_width_m", None),
    ("electrode_height_m", True),  # bool is not a number either
    ("electrode_height_m", 30e-6),  # taller than any face of the 20 x 5 um body section
]


@pytest.mark.parametrize("field,value", BAD_VALUES, ids=[f"{f}={v!r}" for f, v in BAD_VALUES])
def test_bad_values_name_the_field(field, value):
    with pytest.raises(ParameterError, match=field) as info:
        DeviceParams(**{field: value})
    assert info.value.field == field
    assert isinstance(info.value, ValueError)  # callers may catch ValueError
    # the message also carries the offending value
    assert repr(value) in str(info.value) or (
        isinstance(value, float) and math.isnan(value) and "nan" in str(info.value)
    )


def test_replace_validates_too():
    with pytest.raises(ParameterError, match="gap_m"):
        DeviceParams().replace(gap_m=-2e-6)


def test_integer_values_are_accepted_and_stored_as_float():
    p = DeviceParams(density_kg_m3=2330)
    assert isinstance(p.density_kg_m3, float) and p.density_kg_m3 == 2330.0


# a non-default device, so a round trip that silently falls back to Table 1 fails
CUSTOM = DeviceParams(
    beam_length_m=250e-6, gap_m=1.5e-6, eccentricity_m=20e-6, youngs_modulus_pa=169e9, permittivity_f_m=8.8541878128e-12
)


@pytest.mark.parametrize("suffix", [".yaml", ".yml", ".toml", ".json"])
def test_file_round_trip(tmp_path, suffix):
    path = tmp_path / f"device{suffix}"
    CUSTOM.save(path)
    back = DeviceParams.from_file(path)
    assert back == CUSTOM  # exact: repr/float text formats round-trip doubles exactly
    assert back != DeviceParams()


def test_flat_files_and_partial_files(tmp_path):
    """A flat mapping (no `device` key) works, and missing keys keep Table 1."""
    path = tmp_path / "partial.json"
    path.write_text(json.dumps({"gap_m": 3e-6}))
    p = DeviceParams.from_file(path)
    assert p.gap_m == 3e-6 and p.beam_length_m == L


def test_hand_written_yaml_with_exponent_floats(tmp_path):
    """SI values are naturally written as `2e-6`; YAML 1.1 (PyYAML) reads that as a string.

    The loader must still give the number, not 'gap_m='2e-6': must be a real number'.
    """
    path = tmp_path / "device.yaml"
    path.write_text("device:\n  gap_m: 2.5e-6\n  beam_length_m: 3e-4\n  youngs_modulus_pa: 1.6E+11\n")
    p = DeviceParams.from_file(path)
    assert p.gap_m == 2.5e-6 and p.beam_length_m == 3e-4 and p.youngs_modulus_pa == 1.6e11


@pytest.mark.parametrize(
    "suffix,text",
    [
        (".yaml", "device:\n  gap_m: 2.0e-06\n  gapp_m: 1.0e-06\n"),
        (".toml", "[device]\ngap_m = 2e-6\ngapp_m = 1e-6\n"),
        (".json", '{"device": {"gap_m": 2e-6, "gapp_m": 1e-6}}'),
        (".json", '{"gapp_m": 1e-6}'),
    ],
)
def test_unknown_key_in_file_is_an_error_naming_it(tmp_path, suffix, text):
    path = tmp_path / f"bad{suffix}"
    path.write_text(text)
    with pytest.raises(ParameterError, match="gapp_m"):
        DeviceParams.from_file(path)


@pytest.mark.parametrize(
    "suffix,text,field",
    [
        (".yaml", "gap_m: -1.0e-06\n", "gap_m"),
        (".toml", "eccentricity_m = 1e-3\n", "eccentricity_m"),
        (".json", '{"density_kg_m3": "heavy"}', "density_kg_m3"),
    ],
)
def test_bad_value_in_file_names_the_field(tmp_path, suffix, text, field):
    path = tmp_path / f"bad{suffix}"
    path.write_text(text)
    with pytest.raises(ParameterError, match=field):
        DeviceParams.from_file(path)


def test_unsupported_suffix(tmp_path):
    with pytest.raises(ParameterError, match="path"):
        DeviceParams().save(tmp_path / "device.ini")
    (tmp_path / "device.ini").write_text("gap_m=1")
    with pytest.raises(ParameterError, match="path"):
        DeviceParams.from_file(tmp_path / "device.ini")


def test_non_mapping_file_is_an_error(tmp_path):
    path = tmp_path / "list.json"
    path.write_text("[1, 2, 3]")
    with pytest.raises(ParameterError, match="mapping"):
        DeviceParams.from_file(path)
