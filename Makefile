# Two commands do all the set-up on a fresh machine:
#   make demo   creates/refreshes .venv from the project's own files and runs the main job
#   make test   creates/refreshes .venv and runs lint and the fast test suite
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
LINT_PATHS := rehab_gym agents tests
# the agent compared: the checkpoint with the best validation return (training keeps it)
MODEL := models/ppo_rehab_circle/best/best_model.zip
export MUJOCO_GL ?= egl

.PHONY: venv system-deps demo test test-slow lint format bench clean

# offscreen rendering needs the EGL and OpenGL libraries; install them if missing (Debian)
system-deps:
	@if ! ldconfig -p | grep -q 'libEGL.so.1' || ! ldconfig -p | grep -q 'libOpenGL.so.0'; then \
		echo "installing EGL/OpenGL libraries for offscreen rendering"; \
		apt-get update -qq && apt-get install -y -qq libegl1 libopengl0 libgl1 libegl-mesa0 libgl1-mesa-dri >/dev/null; \
	fi

$(STAMP): pyproject.toml requirements.lock
	$(MAKE) system-deps
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade "pip>=24"
	$(BIN)/python -m pip install --quiet -c requirements.lock -e ".[dev]"
	touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(BIN)/rehab-gym compare --patients test \
		--policies fixed,baseline,oracle,ppo:$(MODEL) \
		--plots out/compare --out out/compare.json

test: $(STAMP)
	$(BIN)/ruff check $(LINT_PATHS)
	$(BIN)/ruff format --check $(LINT_PATHS)
	$(BIN)/python -m pytest -q -m "not slow"

test-slow: $(STAMP)
	$(BIN)/python -m pytest -q -m slow

lint: $(STAMP)
	$(BIN)/ruff check $(LINT_PATHS)

format: $(STAMP)
	$(BIN)/ruff format $(LINT_PATHS)
	$(BIN)/ruff check --fix $(LINT_PATHS)

clean:
	rm -rf $(VENV) out build *.egg-info
