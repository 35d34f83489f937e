"""Every message about a ROS parameter names it as the user set it, with its unit (issue: fleets).

Each row of :data:`ros_node.params.PARAMETERS` is given an invalid value (beyond its range, not
one of its choices, or of the wrong type) and the reason must start with the row's own name; a
core-level refusal (V_DC at or beyond pull-in, Q <= 0) names the ROS parameter and its unit, never
the core field the user never typed (``v_dc_v``).
"""
from __future__ import annotations

import pytest

from ros_node import params as P


def _invalid(spec):
    if spec.choices is not None:
        return "no-such-choice"
    if spec.type is bool:
        return "yes"
    if spec.type is str:
        return 3
    if spec.range is not None:
        return spec.type(spec.range[1] * 2 + 1) if spec.range[1] > 0 else spec.type(spec.range[0] - 1)
    return "not a number"


@pytest.mark.parametrize("spec", P.PARAMETERS, ids=lambda s: s.name)
def test_every_row_names_itself(spec):
    with pytest.raises(ValueError) as e:
        P.check_value(spec, P.normalize(spec, _invalid(spec)))
    msg = str(e.value)
    assert msg.startswith(f"{spec.name}="), msg
    unit = P.unit_of(spec)
    if unit and spec.range is not None and spec.type in (int, float):
        assert f" {unit}" in msg, msg


@pytest.mark.parametrize("name, value, core_field", [("v_dc", 40.0, "v_dc_v"), ("quality_factor", -5.0, None)])
def test_core_refusals_name_the_ros_parameter_and_unit(name, value, core_field):
    from gyro_sim.emulator import EmulatorConfig, GyroEmulator

    spec = next(s for s in P.PARAMETERS if s.name == name)
    with pytest.raises(ValueError) as e:  # the table, the config or the emulator refuses it
        GyroEmulator(P.build_config({name: value}, EmulatorConfig()))
    msg = P.user_error_text(e.value, {name: value})
    unit = P.unit_of(spec)
    assert msg.startswith(f"{name}={value!r}" + (f" {unit}" if unit else "")), msg
    if core_field is not None:
        assert core_field not in msg, msg
