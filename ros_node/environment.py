"""The node's environment inputs: the ambient temperature and the linear acceleration the device feels.

The core models both (:mod:`gyro_sim.emulator.environment`); this module only brings them from ROS
to :meth:`GyroEmulator.run <gyro_sim.emulator.GyroEmulator.run>` and reports the device state.

* **Temperature** (``temperature_input``): ``param`` (default) takes the ``temperature_k`` parameter
  as the ambient: a change at run time no longer rebuilds the emulator but moves the ambient, which the
  device follows through ``thermal_time_constant_s``. ``topic`` subscribes ``temperature``
  (``sensor_msgs/msg/Temperature``, degrees Celsius as the message defines it), converted to K.
* **Acceleration** (``acceleration_input``): ``none`` (default), ``imu`` (the ``linear_acceleration``
  of the ground-truth ``sensor_msgs/Imu`` input, ``input_type:=imu``) or ``accel_cmd``
  (``geometry_msgs/msg/Vector3Stamped``, m/s^2, body frame). The value is the specific force an
  accelerometer reads (at rest on the ground +9.81 m/s^2 up).

Both are held between messages, like the rate, and handed over per tick (the latest value for the
tick's periods). Until an environment input has moved, the node calls ``run(omega)`` exactly as
without this module; after that, every tick goes through the environment (the core's contract).
Non-finite or non-positive values are rejected and counted.
"""
from __future__ import annotations

import math

__all__ = ["NodeEnvironment", "CELSIUS_K"]

#: 0 degC in kelvin
CELSIUS_K = 273.15


class NodeEnvironment:
    """Environment inputs of one node (module docstring); ``node`` is the :class:`GyroSimNode`."""

    def __init__(self, node, values: dict):
        self.node = node
        self.temperature_input = values.get("temperature_input", "param")
        self.acceleration_input = values.get("acceleration_input", "none")
        self.ambient_k = float(values["temperature_k"])
        self.accel = (0.0, 0.0, 0.0)
        self.active = False  # an environment input has moved: every run goes through the environment
        self.rejected = 0
        self._subs = []
        if self.temperature_input == "topic":
            from sensor_msgs.msg import Temperature

            self._subs.append(node.create_subscription(Temperature, "temperature", self._on_temperature, 10))
        if self.acceleration_input == "accel_cmd":
            from geometry_msgs.msg import Vector3Stamped

            self._subs.append(node.create_subscription(Vector3Stamped, "accel_cmd", self._on_accel, 10))

    def destroy(self) -> None:
        for sub in self._subs:
            self.node.destroy_subscription(sub)
        self._subs = []

    # ---------------------------------------------------------------- inputs
    def _set_ambient(self, kelvin: float) -> None:
        if not (math.isfinite(kelvin) and kelvin > 0):
            self.rejected += 1
            self.node.get_logger().warn(f"rejected ambient temperature {kelvin!r} K ({self.rejected} so far)",
                                        throttle_duration_sec=2.0)
            return
        if kelvin != self.ambient_k:
            self.ambient_k, self.active = float(kelvin), True

    def _on_temperature(self, msg) -> None:
        self._set_ambient(float(msg.temperature) + CELSIUS_K)

    def _set_accel(self, v) -> None:
        a = (float(v.x), float(v.y), float(v.z))
        if not all(math.isfinite(c) for c in a):
            self.rejected += 1
            self.node.get_logger().warn(f"rejected non-finite acceleration {a} ({self.rejected} so far)",
                                        throttle_duration_sec=2.0)
            return
        if a != self.accel:
            self.accel, self.active = a, True

    def _on_accel(self, msg) -> None:
        self._set_accel(msg.vector)

    def from_imu(self, msg) -> None:
        """The ground-truth Imu's ``linear_acceleration``, with ``acceleration_input:=imu``."""
        if self.acceleration_input == "imu":
            self._set_accel(msg.linear_acceleration)

    def takes_parameter(self, changed: list, new: dict) -> bool:
        """A change of ``temperature_k`` alone (``temperature_input:=param``) is the ambient's: taken here,
        no rebuild. True if it was."""
        if self.temperature_input == "param" and [s.name for s in changed] == ["temperature_k"]:
            self._set_ambient(float(new["temperature_k"]))
            return True
        return False

    def run_kwargs(self) -> dict:
        """The environment arguments of this tick's ``run`` (none until an input has moved)."""
        if not self.active:
            return {}
        return {"temperature_k": self.ambient_k, "acceleration_m_s2": self.accel}

    # ---------------------------------------------------------------- diagnostics
    def status_values(self, emu) -> list:
        """``(key, value)`` pairs for ``/diagnostics``: the device temperature, both natural frequencies
        and Q (first axis), the ambient and the acceleration."""
        vals = emu._real.status_values()
        out = [("device temperature [K]", vals["device_temperature_k"]),
               ("ambient temperature [K]", f"{self.ambient_k:.3f}"),
               ("drive natural frequency [Hz]", vals["drive_natural_frequency_hz"]),
               ("sense natural frequency [Hz]", vals["sense_natural_frequency_hz"]),
               ("Q drive [-]", vals["q_drive"]), ("Q sense [-]", vals["q_sense"]),
               ("operating-point rebuilds", vals["operating_point_rebuilds"])]
        if self.acceleration_input != "none":
            out.append(("linear acceleration [m/s^2]", "{:.4g} {:.4g} {:.4g}".format(*self.accel)))
        if self.rejected:
            out.append(("environment inputs rejected", str(self.rejected)))
        return out
