# sophy: set-up, tests, benchmarks and the demo. Every target builds .venv itself.
PY ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install test test-slow test-all bench demo clean

install: $(STAMP)

# torch is pinned first: 2.13.0 is the CPU wheel on this machine's disk; a bare
# `torch` requirement would pull a multi-GB CUDA build.
$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q torch==2.13.0
	$(BIN)/python -m pip install -q -e '.[test]'
	$(BIN)/python -c "from sophy.env.batched_race import warm_up; print(f'sophy: simulator and env kernels compiled in {warm_up():.1f} s (cached on disk)')"
	$(BIN)/python -c "from sophy.agent.kernels import warm_up; print(f'sophy: learner loss kernel compiled in {warm_up():.1f} s (cached on disk)')"
	touch $(STAMP)

# The layer contracts first (pyproject.toml [tool.importlinter]): an upward import, an import
# circle, Ray outside orchestration or MLflow outside reports fails the build.
# Two xdist workers (--dist loadgroup keeps the tests that start a Ray cluster on one of them).
# No test waits on the clock: each polls for the state it checks.
test: install
	$(BIN)/lint-imports --no-cache
	$(BIN)/python -m pytest -q -x -n 2 --dist loadgroup

# The slow tests (a million fuzzed car-steps, Pendulum learning, a rollout actor killed mid-run);
# CI runs them after `make test` (.ci/run).
test-slow: install
	$(BIN)/python -m pytest -q -x -m slow

test-all: install
	$(BIN)/python -m pytest -q -m '' -n 2 --dist loadgroup

bench: install
	$(BIN)/python -m pip install -q -e '.[test,bench]'
	for b in bench/*.py; do echo "== $$b"; $(BIN)/python $$b || exit 1; done

# The main job on the embedded defaults: a short training of the racecraft recipe (local Ray
# cluster, SQLite MLflow under runs/), selection with a round robin (the champion alias), a race of the champion
# from the back of a grid of three built-in AI cars, 2 laps (a GIF under runs/race/; it ends
# with where the video, the champion and the MLflow UI are).
demo: install
	$(BIN)/sophy train experiment=racecraft trainer.max_minutes=8
	$(BIN)/sophy select --round-robin
	$(BIN)/sophy tracks show maggiore
	$(BIN)/sophy race --track maggiore --laps 2 ai ai ai champion

clean:
	rm -rf $(VENV) runs/cache
