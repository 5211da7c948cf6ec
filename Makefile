.DEFAULT_GOAL := help
# constraints.txt is the lock: every installed package at an exact version (`make lock` rewrites it).
.PHONY: lock help setup test test-slow lint typecheck check perf bench heldout calibrate bench-smoke train three-leg
VENV ?= .venv
PY := $(VENV)/bin/python
PYTHON ?= python3
WORKERS ?= 2
TRAIN_SEED ?= 0
TRAIN_OUT ?= policies/checkpoints/residual_v6
TRAIN_FLAGS ?=

help: ## List the targets
	@grep -E '^[a-zA-Z_-]+:.*?## ' $(MAKEFILE_LIST) | awk 'BEGIN {FS = ":.*?## "}; {printf "  %-14s %s\n", $$1, $$2}'

setup: ## Create .venv, install the pinned versions of constraints.txt (torch CPU wheel first), compile sim/native
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -c constraints.txt torch==2.13.0
	$(PY) -m pip install -q -c constraints.txt -e '.[dev]'
	$(PY) -m sim.native.build || echo "sim.native not built: the Python paths run instead (the same numbers, slower); make test says so"

lock: ## Rewrite constraints.txt from the current .venv (after a deliberate upgrade)
	$(PY) -m pip freeze --exclude-editable | grep -v -i '^stepbench' | sed 's/+cpu//' > constraints.txt

test: ## Run the default (fast) test suite
	$(PY) -m pytest

test-slow: ## Run the slow checks too
	$(PY) -m pytest -m ''

lint: ## ruff lint + format check
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

typecheck: ## mypy on the packages (configuration in pyproject.toml [tool.mypy])
	$(PY) -m mypy

perf: ## Print control-stack timings (MPC / WBC per backend, mj_step, real-time factor)
	$(PY) -m bench.perf

three-leg: ## Lost-calf recovery figures: standing (4 legs x 10 seeds), trotting flat + rough 0.5 (~8 min)
	$(PY) -m bench.three_leg stand --seeds 10
	$(PY) -m bench.three_leg trot --seeds 10 --duration 12
	$(PY) -m bench.three_leg trot --seeds 10 --duration 12 --terrain rough --difficulty 0.5

bench-smoke: ## Smoke benchmark: small grid, invariants checked (<= 5 min)
	$(PY) -m bench.compare --smoke

bench: ## Full reference benchmark: raibert, quadsdk, residual_100hz x 7 families x 5 difficulties x 10 seeds
	$(PY) -m bench.compare --terrain all --difficulties 0,0.25,0.5,0.75,1 --seeds 10 --duration 15 --out results/reference --resume

heldout: ## The reference grid on held-out seeds 1000-1009 (never tuned or selected on)
	$(PY) -m bench.compare --terrain all --difficulties 0,0.25,0.5,0.75,1 --seeds 10 --first-seed 1000 --duration 15 --out results/heldout --resume

calibrate: ## Difficulty calibration on validation seeds 500-504, then its table
	$(PY) -m bench.compare --terrain all --difficulties 0,0.2,0.4,0.6,0.8,1 --seeds 5 --first-seed 500 --duration 15 --out results/calibration --resume
	$(PY) -m bench.calibrate results/calibration

train: ## DAgger warm start + PPO into policies/checkpoints/residual_v6 (23-52 min on 2 cores; TRAIN_SEED=1 TRAIN_OUT=policies/checkpoints/residual_v6_seed1 the second seed; TRAIN_FLAGS="--async-rollouts --factored-actor --guidance-epochs 1" the asynchronous loop, 8 min: residual_v8)
	$(PY) -m policies.train --total-steps 61440 --seed $(TRAIN_SEED) --imitation-steps 40000 --imitation-rounds 2 --imitation-epochs 10 --imitation-lr 3e-3 --out $(TRAIN_OUT) $(TRAIN_FLAGS)
