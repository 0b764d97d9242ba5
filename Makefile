# Every target creates .venv and installs into it on first use.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: venv demo test test-slow bench clean

$(STAMP): pyproject.toml scripts/check_system_deps.sh
	bash scripts/check_system_deps.sh
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e ".[dev,learning]"
	touch $(STAMP)

venv: $(STAMP)

## The main job.
demo: $(STAMP)
	$(VENV)/bin/egrasp demo --object can --out demo_out

## The default test run (what CI runs); slow simulation tests excluded.
test: $(STAMP)
	OMP_NUM_THREADS=2 $(PY) -m pytest -q

test-slow: $(STAMP)
	OMP_NUM_THREADS=2 $(PY) -m pytest -q -m slow

bench: $(STAMP)
	$(PY) benchmarks/bench_estimate.py

clean:
	rm -rf $(VENV) .pytest_cache build *.egg-info
