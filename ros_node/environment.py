r"""The node's environment inputs: the ambient temperature and the linear acceleration the device feels.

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

Both are held between messages, like the rate, and handed over per tick. Until an environment input
has moved, the node calls ``run(omega)`` exactly as without this module; after that, every tick goes
through the environment (the core's contract). Non-finite or non-positive values are rejected and
counted.

Acceleration hold per output period
-----------------------------------
Once the pacer hands this module each tick's output periods (:meth:`NodeEnvironment.take_periods`,
called with the same windows as the rate's :meth:`InputStream.period_rates
<ros_node.input_stream.InputStream.period_rates>`), the acceleration of period ``k`` is the mean of
the piecewise-constant input over it,

.. math::

    \bar a_k = \frac{1}{T} \int_{t_{k-1}}^{t_k} a_{in}(t)\, dt ,

computed by the very same code as the rate's hold (an :class:`~ros_node.input_stream.InputStream`
of ``(rx_ns, a)``; its module docstring has the rules). It conserves the velocity change
``int a dt`` over every period, as the rate's hold conserves the angle: an accelerometer integrated
by a consumer gives the velocity the stream says the body gained, where the latest value per tick
would not (a step mid-period would count for the whole period, and a stream faster than the output
rate would alias). Both the accelerometer's truth (:mod:`ros_node.accel`) and the gyro's
g-sensitivity (``run(..., acceleration_m_s2=...)``, one row per period) take these means. Until the
first :meth:`~NodeEnvironment.take_periods` (a pacer that does not call it), the latest value holds
for the whole tick, as before, and nothing is queued.
"""
from __future__ import annotations

import math

import numpy as np

from ros_node.input_stream import InputStream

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
        self.accel = (0.0, 0.0, 0.0)  # the latest accepted value (diagnostics; the hold before any period)
        self._accel_stream: InputStream | None = None  # from the first take_periods (module docstring)
        self._period_accel: np.ndarray | None = None  # (n, 3) m/s^2: the means over the last tick's periods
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

    def _set_accel(self, v, rx_ns: int | None = None) -> None:
        a = (float(v[0]), float(v[1]), float(v[2]))
        if not all(math.isfinite(c) for c in a):
            self.rejected += 1
            self.node.get_logger().warn(f"rejected non-finite acceleration {a} ({self.rejected} so far)",
                                        throttle_duration_sec=2.0)
            return
        if self._accel_stream is not None:  # every accepted value, at its receive time (node clock)
            self._accel_stream.push(self.node._now_ns() if rx_ns is None else rx_ns, a)
        if a != self.accel:
            self.accel, self.active = a, True

    def _on_accel(self, msg) -> None:
        v = msg.vector
        self._set_accel((v.x, v.y, v.z))

    def from_imu(self, accel, rx_ns: int | None = None) -> None:
        """The ground-truth Imu's ``linear_acceleration`` (m/s^2, x y z), with ``acceleration_input:=imu``,
        received at ``rx_ns`` (node clock; default now)."""
        if self.acceleration_input == "imu":
            self._set_accel(accel, rx_ns)

    def take_periods(self, starts_ns, ends_ns, now_ns: int) -> np.ndarray | None:
        """The mean acceleration over each output period ``(starts_ns[j], ends_ns[j]]`` of this tick, ``(n, 3)``
        m/s^2 (module docstring), kept for :meth:`run_kwargs` and :meth:`period_accel`; None (nothing to do)
        with ``acceleration_input:=none``. The first call starts the hold from the latest value."""
        if self.acceleration_input == "none":
            return None
        if self._accel_stream is None:
            self._accel_stream = InputStream(self.accel)
        self._period_accel = self._accel_stream.period_rates(starts_ns, ends_ns, now_ns)
        return self._period_accel

    def restart_holds(self) -> None:
        """The node clock jumped back: the acceleration hold restarts from its newest input."""
        if self._accel_stream is not None:
            self._accel_stream.restart()

    def period_accel(self, n: int) -> np.ndarray:
        """The truth acceleration of the tick's ``n`` periods, ``(n, 3)`` m/s^2: the means of the last
        :meth:`take_periods` when it had ``n`` periods, else the latest value for all ``n``."""
        pa = self._period_accel
        if pa is not None and len(pa) == n:
            return pa
        return np.repeat(np.array([self.accel]), n, axis=0)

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
        pa = self._period_accel
        return {"temperature_k": self.ambient_k, "acceleration_m_s2": self.accel if pa is None else pa}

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
