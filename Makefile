# cathlog: `make demo` sets everything up and runs the default job; `make test` sets up and
# runs the whole test suite. Both create .venv when it is missing (Python >= 3.12: the
# .python-version file makes pyenv pick 3.12).
PYTHON ?= $(shell command -v python3.12 2>/dev/null || command -v python3)
VENV := .venv
STAMP := $(VENV)/.installed
export HF_HUB_OFFLINE := 1

.PHONY: demo test lint format bench clean-venv

$(STAMP): pyproject.toml
	@test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	@$(VENV)/bin/python -c 'import sys; v = sys.version_info; sys.exit(0 if v >= (3, 12) else f"cathlog needs Python >= 3.12 (lerobot >= 0.5), .venv has {v.major}.{v.minor}: remove .venv and rerun with PYTHON=python3.12")'
	$(VENV)/bin/python -m pip install --quiet --upgrade pip
	$(VENV)/bin/python -m pip install --quiet -e ".[dev,ray]"
	@touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/cathlog experiment --profile quick

test: $(STAMP)
	$(VENV)/bin/python -m pytest

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

format: $(STAMP)
	$(VENV)/bin/ruff format .
	$(VENV)/bin/ruff check --fix .

bench: $(STAMP)
	$(VENV)/bin/cathlog bench sim

clean-venv:
	rm -rf $(VENV)
