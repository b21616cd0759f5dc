# Two entry points for a new user: `make demo` (install + the main job on a small default) and
# `make test` (install + the test suite). Both create .venv on first use.
VENV ?= .venv
PY := $(VENV)/bin/python
# The CPU wheel: a bare `torch` requirement would pull a multi-GB CUDA build.
TORCH ?= torch==2.13.0
DEMO_ROOT ?= runs/demo-datasets

.PHONY: setup demo test bench-loader

setup: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet "$(TORCH)"
	$(PY) -m pip install --quiet -e ".[test]"
	touch $@

demo: setup
	$(VENV)/bin/idrl collect --env InvertedPendulum-v4 --delay 5 --n 10 --num-envs 10 --out $(DEMO_ROOT) --force
	$(VENV)/bin/idrl datasets check idrl/invertedpendulum-v4-d5-expert-v0 --root $(DEMO_ROOT)

test: setup
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/python -m pytest -q

bench-loader: setup
	$(PY) bench/loader.py --out results/bench-loader.json
