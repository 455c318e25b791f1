# Safe-Night Studio. `make studio` and `make test` work on a fresh machine.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.setup-stamp
TORCH   := torch==2.13.0
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= egl

.PHONY: setup studio test lint typecheck pytest bench clean

setup: $(STAMP)

# Re-run only when the project's dependencies change. The Python packages (uv where it
# installs, else pip; scripts/install_python.sh) and the system ones (apt) install side by side.
# Importing the project's modules once afterwards writes bytecode for what they use, which the
# tests' processes then read even where PYTHONDONTWRITEBYTECODE is set: setup and the tests'
# start are both faster (docs/studio_performance.md).
$(STAMP): pyproject.toml scripts/setup_system.sh scripts/install_python.sh scripts/write_bytecode.py
	@test -x $(BIN)/python || $(PY) -m venv $(VENV)
	@bash scripts/setup_system.sh & sys=$$!; fail=0; \
	bash scripts/install_python.sh $(BIN) "$(TORCH)" \
	  && env -u PYTHONDONTWRITEBYTECODE $(BIN)/python scripts/write_bytecode.py || fail=1; \
	wait $$sys || fail=1; exit $$fail
	@touch $(STAMP)

studio: setup
	$(BIN)/safenight studio

lint: setup
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

typecheck: setup
	$(BIN)/mypy studio recorder policy

# Two workers, a file at a time, the two long files first (tests/conftest.py).
pytest: setup
	$(BIN)/pytest -n 2 --dist loadfile --no-loadscope-reorder

test: lint typecheck pytest

bench: setup
	$(BIN)/safenight bench sim --json

clean:
	rm -rf $(VENV) build *.egg-info
