# Two commands on a fresh machine: `make demo` runs the main job, `make test` runs the tests.
# Each creates .venv on first use and installs everything the project needs.
VENV := .venv
PY := $(VENV)/bin/python
OUT ?= out

.PHONY: demo test bench soak clean venv

$(VENV)/.installed: tools/bootstrap.sh requirements.txt requirements-ros.txt setup.py package.xml
	bash tools/bootstrap.sh

venv: $(VENV)/.installed

demo: $(VENV)/.installed
	PATH="$(CURDIR)/$(VENV)/bin:$$PATH" bash tools/demo.sh $(OUT)

test: $(VENV)/.installed
	$(VENV)/bin/ruff check .
	ROS_PYTHON_CHECK_FIELDS=1 $(PY) -m pytest -q -p no:cacheprovider $(PYTEST_ARGS)

bench: $(VENV)/.installed
	$(PY) benchmarks/bench_graph.py

# Not part of CI: a 10-minute simulated, recorded run with its memory watched (issue 7).
soak: $(VENV)/.installed
	$(PY) scripts/soak.py $(SOAK_ARGS)

clean:
	rm -rf $(VENV) $(OUT) build install log
