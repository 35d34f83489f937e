# gyro_sim: two commands for a newcomer.
#   make run   - set up .venv, run the node on the built-in demo profile, record MCAP, print a report
#   make test  - set up .venv and run the whole test suite (ROS tests included, never skipped)
SHELL := /bin/bash
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

# ROS 2 from PyPI wheels: the venv prefix holds share/ament_index.
# Traffic never leaves loopback; every run gets its own DDS domain.
export AMENT_PREFIX_PATH := $(abspath $(VENV))
export RMW_IMPLEMENTATION := rmw_fastrtps_cpp
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export ROS_DOMAIN_ID ?= $(shell echo $$(( ($$$$ % 90) + 5 )))
export MPLBACKEND := Agg
export PYTHONDONTWRITEBYTECODE := 1

.PHONY: run test setup bench figures clean

setup: $(STAMP)

$(STAMP): pyproject.toml setup.py setup.cfg package.xml ros_node/bin/node ros_node/config/gyro_sim.params.yaml \
		share/gyro_sim/devices/paper_air.yaml share/gyro_sim/devices/paper_vacuum.yaml \
		share/gyro_sim/devices/consumer_1deg_rt_h.yaml share/gyro_sim/devices/tactical_0p1deg_rt_h.yaml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --upgrade pip >/dev/null
	$(PY) -m pip install -e '.[ros,test,cluster]'
	@# editable installs skip data_files: lay the ament files (marker, package.xml,
	@# lib/gyro_sim/node) into the venv prefix exactly as a plain `pip install .` does
	install -D -m 644 resource/gyro_sim $(VENV)/share/ament_index/resource_index/packages/gyro_sim
	install -D -m 644 package.xml $(VENV)/share/gyro_sim/package.xml
	install -D -m 644 ros_node/config/gyro_sim.params.yaml $(VENV)/share/gyro_sim/config/gyro_sim.params.yaml
	install -D -m 755 ros_node/bin/node $(VENV)/lib/gyro_sim/node
	install -D -m 644 share/gyro_sim/devices/paper_air.yaml $(VENV)/share/gyro_sim/devices/paper_air.yaml
	install -D -m 644 share/gyro_sim/devices/paper_vacuum.yaml $(VENV)/share/gyro_sim/devices/paper_vacuum.yaml
	install -D -m 644 share/gyro_sim/devices/consumer_1deg_rt_h.yaml $(VENV)/share/gyro_sim/devices/consumer_1deg_rt_h.yaml
	install -D -m 644 share/gyro_sim/devices/tactical_0p1deg_rt_h.yaml $(VENV)/share/gyro_sim/devices/tactical_0p1deg_rt_h.yaml
	@touch $(STAMP)

run: $(STAMP)
	$(VENV)/bin/gyro-sim demo --out-dir recordings
	@echo; rec=$$(ls -t recordings/*.mcap | head -n 1); $(VENV)/bin/gyro-sim analyze "$$rec" --summary

test: $(STAMP)
	$(VENV)/bin/ruff check .
	$(PY) -m pytest -q -ra --durations=25 --doctest-modules tests gyro_sim

bench: $(STAMP)
	for b in benchmarks/bench_*.py; do echo "== $$b"; $(PY) $$b || exit 1; done

figures: $(STAMP)
	$(VENV)/bin/gyro-sim static --png docs/fig2_static.png
	$(VENV)/bin/gyro-sim sensitivity --q 20 --png docs/fig3a_sensitivity_q20.png
	$(VENV)/bin/gyro-sim sensitivity --q 200 --png docs/fig3b_sensitivity_q200.png
	$(VENV)/bin/gyro-sim damping --png docs/q_arw_vs_pressure.png

clean:
	rm -rf $(VENV) build *.egg-info
