# Two commands do all the set-up on a fresh machine:
#   make demo   creates/refreshes .venv from the project's own files and runs the main job
#   make test   creates/refreshes .venv and runs the fast test suite
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: venv demo test test-slow lint format clean

$(STAMP): pyproject.toml requirements.lock
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade "pip>=24"
	$(BIN)/python -m pip install --quiet -c requirements.lock -e ".[dev]"
	touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	MUJOCO_GL=egl $(BIN)/rehab-gym track --trajectory circle --plot out/track_circle.png

test: $(STAMP)
	$(BIN)/ruff check rehab_gym agents tests
	$(BIN)/ruff format --check rehab_gym agents tests
	MUJOCO_GL=egl $(BIN)/python -m pytest -q -m "not slow"

test-slow: $(STAMP)
	MUJOCO_GL=egl $(BIN)/python -m pytest -q -m slow

lint: $(STAMP)
	$(BIN)/ruff check rehab_gym agents tests

format: $(STAMP)
	$(BIN)/ruff format rehab_gym agents tests
	$(BIN)/ruff check --fix rehab_gym agents tests

clean:
	rm -rf $(VENV) out build *.egg-info
