# Safe-Night Studio. `make studio` and `make test` work on a fresh machine.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.setup-stamp
BYTECODE := $(VENV)/.bytecode-stamp
READERS := .venv-readers/.setup-stamp
TORCH   := torch==2.13.0
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= egl

.PHONY: setup system studio test lint typecheck pytest bench clean

setup: $(STAMP) $(BYTECODE) system

# The Python packages: uv where it installs, else pip (scripts/install_python.sh). Re-run only
# when the project's dependencies change.
$(STAMP): pyproject.toml scripts/install_python.sh
	@test -x $(BIN)/python || $(PY) -m venv $(VENV)
	@bash scripts/install_python.sh $(BIN) "$(TORCH)"
	@touch $(STAMP)

# Importing the project's modules once writes bytecode for what they use, which the tests'
# processes then read even where PYTHONDONTWRITEBYTECODE is set: setup and the tests' start are
# both faster (docs/studio_performance.md).
$(BYTECODE): $(STAMP) scripts/write_bytecode.py
	@env -u PYTHONDONTWRITEBYTECODE $(BIN)/python scripts/write_bytecode.py
	@touch $(BYTECODE)

# LeRobot's own dataset readers, which the tests read the exports with, in an environment of
# their own (scripts/install_readers.sh says why); only the tests need them, not the studio.
$(READERS): $(STAMP) scripts/install_readers.sh
	@bash scripts/install_readers.sh $(BIN) .venv-readers
	@touch $(READERS)

# Mesa's EGL, Chromium and ffmpeg (apt; nothing to do when present).
system:
	@bash scripts/setup_system.sh

studio: setup
	$(BIN)/safenight studio

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

typecheck: $(STAMP)
	$(BIN)/mypy studio recorder policy

# Two workers, a file at a time, the two long files first (tests/conftest.py).
pytest: setup $(READERS)
	$(BIN)/pytest -n 2 --dist loadfile --no-loadscope-reorder

# The system packages install while the Python ones do; lint and the type check run beside the
# bytecode step and the readers' environment; then the tests.
test:
	@$(MAKE) --no-print-directory -j3 lint typecheck $(BYTECODE) $(READERS) system
	@$(MAKE) --no-print-directory pytest

bench: setup
	$(BIN)/safenight bench sim --json

clean:
	rm -rf $(VENV) .venv-readers build *.egg-info
