# Two commands do all the set-up on a fresh machine:
#   make demo   creates/refreshes .venv from the project's own files and runs the main job
#   make test   creates/refreshes .venv and runs lint and the fast test suite
# CI (.ci/run) also runs `make test-slow` and `make test-oldest` (the environments'
# tests on the oldest gymnasium we claim, 1.2.3, in a second virtual environment).
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# the oldest gymnasium the package claims (MyoSuite 3 accepts only < 1.3)
OLDEST_GYMNASIUM := 1.2.3
OLDEST := .venv-oldest
OLDEST_STAMP := $(OLDEST)/.installed
ENV_TESTS := tests/test_env.py tests/test_env_v1.py tests/test_env_properties.py \
	tests/test_failures.py tests/test_copy.py tests/test_action_map.py tests/test_vector_env.py \
	tests/test_visit_summary.py
LINT_PATHS := rehab_gym agents tests
# the agent compared: the checkpoint with the best validation return (training keeps it)
MODEL := models/ppo_rehab_circle/best/best_model.zip
# the v1 agent compared: the best trained model by validation gap_closed (README)
V1_MODEL := models/ppo_probe_residual_gt_rehab_circle_v1/seed_1/best/best_model.zip
export MUJOCO_GL ?= egl

.PHONY: venv system-deps demo test test-slow test-oldest warm mutation lint format bench clean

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

# the same lock with the oldest gymnasium we claim
$(OLDEST_STAMP): pyproject.toml requirements.lock
	$(MAKE) system-deps
	test -x $(OLDEST)/bin/python || $(PYTHON) -m venv $(OLDEST)
	$(OLDEST)/bin/python -m pip install --quiet --upgrade "pip>=24"
	sed 's/^gymnasium==.*/gymnasium==$(OLDEST_GYMNASIUM)/' requirements.lock > $(OLDEST)/constraints.txt
	$(OLDEST)/bin/python -m pip install --quiet -c $(OLDEST)/constraints.txt -e ".[dev]"
	touch $(OLDEST_STAMP)

# compile the simulator's numba code once, visibly (later processes load it from disk)
warm: $(STAMP)
	$(BIN)/python -m rehab_gym.compiled.warm

demo: $(STAMP) warm
	$(BIN)/rehab-gym compare --env RehabCircle-v1 --patients test \
		--policies fixed,population,baseline,dwell,bo,esc,probe,oracle,ppo:$(V1_MODEL) \
		--plots out/compare_v1 --out out/compare_v1.json
	$(BIN)/rehab-gym compare --patients test \
		--policies fixed,baseline,oracle,ppo:$(MODEL) \
		--plots out/compare --out out/compare.json

test: $(STAMP) warm
	$(BIN)/ruff check $(LINT_PATHS)
	$(BIN)/ruff format --check $(LINT_PATHS)
	$(BIN)/python -m pytest -q -m "not slow"

test-slow: $(STAMP) warm
	$(BIN)/python -m pytest -q -m slow

test-oldest: $(OLDEST_STAMP)
	$(OLDEST)/bin/python -c "import gymnasium as g; assert g.__version__ == '$(OLDEST_GYMNASIUM)', g.__version__; print('gymnasium', g.__version__)"
	$(OLDEST)/bin/python -m pytest -q -m "not slow" $(ENV_TESTS)

# mutation testing, on demand (hours on 2 cores); see docs/mutation.md
MODULES ?= rehab_gym/effort/ rehab_gym/adaptation.py
mutation: $(STAMP)
	scripts/mutation.sh $(MUTATION_ARGS) $(MODULES)

lint: $(STAMP)
	$(BIN)/ruff check $(LINT_PATHS)
	$(BIN)/ruff format --check $(LINT_PATHS)

format: $(STAMP)
	$(BIN)/ruff format $(LINT_PATHS)
	$(BIN)/ruff check --fix $(LINT_PATHS)

clean:
	rm -rf $(VENV) $(OLDEST) out build *.egg-info
