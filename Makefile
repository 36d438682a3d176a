# Two commands on a fresh machine: `make demo` runs the main job, `make test` runs the tests.
# Each creates .venv on first use and installs everything the project needs.
# ROS_DISTRO picks the distribution: jazzy (the default, LTS: .venv) or kilted (.venv-kilted).
DISTRO := $(or $(ROS_DISTRO),jazzy)
ifeq ($(filter $(DISTRO),kilted jazzy),)
$(error ROS_DISTRO=$(DISTRO) is not supported: robot_2r runs on ROS 2 jazzy (LTS, to May 2029, the default) and kilted (to December 2026))
endif
VENV := $(if $(filter kilted,$(DISTRO)),.venv-kilted,.venv)
ROS_REQUIREMENTS := $(if $(filter kilted,$(DISTRO)),requirements-ros-kilted.txt,requirements-ros.txt)
PY := $(VENV)/bin/python
OUT ?= out

.PHONY: demo test bench soak clean venv

$(VENV)/.installed: tools/bootstrap.sh requirements.txt $(ROS_REQUIREMENTS) setup.py package.xml
	VENV=$(VENV) bash tools/bootstrap.sh

venv: $(VENV)/.installed

demo: $(VENV)/.installed
	PATH="$(CURDIR)/$(VENV)/bin:$$PATH" bash tools/demo.sh $(OUT)

test: $(VENV)/.installed
	$(VENV)/bin/ruff check .
	ROS_PYTHON_CHECK_FIELDS=1 $(PY) -m pytest -q -p no:cacheprovider $(PYTEST_ARGS)

bench: $(VENV)/.installed
	$(PY) benchmarks/bench_graph.py
	$(PY) benchmarks/bench_sweep.py
	$(PY) benchmarks/bench_view.py
	$(PY) benchmarks/bench_startup.py

# Not part of CI: a 10-minute simulated, recorded run with its memory watched (issue 7).
soak: $(VENV)/.installed
	$(PY) scripts/soak.py $(SOAK_ARGS)

clean:
	rm -rf .venv .venv-kilted $(OUT) build install log
