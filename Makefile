# Two entry points for a new user: `make demo` (install + the main job on a small default) and
# `make test` (install + the test suite). Both create .venv on first use.
VENV ?= .venv
PY := $(VENV)/bin/python
# The CPU wheel: a bare `torch` requirement would pull a multi-GB CUDA build.
TORCH ?= torch==2.13.0
DEMO_ROOT ?= runs/demo-datasets

.PHONY: setup demo test bench-loader bench-train bench-update bench-flops bench-collect

setup: $(VENV)/.installed

# constraints.txt: the tested versions of everything else (see its header).
$(VENV)/.installed: pyproject.toml constraints.txt
	python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet "$(TORCH)"
	$(PY) -m pip install --quiet -c constraints.txt -e ".[test]"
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

bench-train: setup
	test -x bench/.venv-sb3/bin/python || (python3 -m venv bench/.venv-sb3 && bench/.venv-sb3/bin/pip install --quiet "$(TORCH)" && bench/.venv-sb3/bin/pip install --quiet stable-baselines3 "gymnasium[mujoco]")
	$(PY) bench/train_speed.py --sb3-python bench/.venv-sb3/bin/python --out results/bench-train-speed.json

bench-update: setup
	$(PY) bench/idrl_update.py --out results/bench-idrl-update.json

bench-flops: setup
	$(PY) bench/update_flops.py --out results/bench-update-flops.json

bench-collect: setup
	$(PY) bench/collect.py --out results/bench-collect.json
