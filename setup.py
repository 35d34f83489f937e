"""setuptools shim: colcon (ament_python) needs a setup.py even with pyproject.toml.

The ament layout lives here as data files, so that both ``colcon build`` and a
plain ``pip install .`` put

* ``share/ament_index/resource_index/packages/gyro_sim`` (the package marker),
* ``share/gyro_sim/package.xml``,
* ``share/gyro_sim/config/gyro_sim.params.yaml`` (example parameter file), and
* ``lib/gyro_sim/node`` (executable, found by ``ros2 run gyro_sim node``)

under the install prefix.  ``lib/gyro_sim/node`` is a data file with its exec
bit, never a console script: a console script named ``node`` would shadow
Node.js on ``PATH``.

The Python floor is ``python_requires`` here, a plain string, and not a static
``requires-python`` in pyproject.toml (which lists it in ``dynamic``):
setuptools turns the pyproject field into a ``SpecifierSet`` object, and
colcon-python-setup-py, which reads ``setup.py --dry-run`` back with
``ast.literal_eval``, fails on it (colcon/colcon-python-setup-py#33 and #56,
colcon/colcon-core#208).
"""
from setuptools import setup

setup(
    python_requires=">=3.11",  # a str: colcon literal_evals it
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/gyro_sim"]),
        ("share/gyro_sim", ["package.xml"]),
        ("share/gyro_sim/config", ["ros_node/config/gyro_sim.params.yaml"]),
        ("lib/gyro_sim", ["ros_node/bin/node"]),
        # device presets (gyro_sim.design.presets)
        ("share/gyro_sim/devices", [f"share/gyro_sim/devices/{name}.yaml" for name in (
            "paper_air", "paper_vacuum", "consumer_1deg_rt_h", "tactical_0p1deg_rt_h")]),
    ],
)
