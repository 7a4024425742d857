# The two commands of the README: `make run` and `make test`.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
PIP    := $(PY) -m pip --disable-pip-version-check -q
STAMP  := $(VENV)/.installed

.PHONY: run test lint format install bench clean

$(VENV)/bin/python:
	$(PYTHON) -m venv $(VENV)

# Re-install whenever the project's pins change.
$(STAMP): $(VENV)/bin/python pyproject.toml constraints.txt
	$(PIP) install -c constraints.txt -e ".[dev]"
	touch $(STAMP)

install: $(STAMP)

# The main job on the built-in default data.
run: $(STAMP)
	$(PY) -m fingan.pipeline $(ARGS)

test: $(STAMP) lint
	$(PY) -m pytest $(PYTEST_ARGS)

# ruff: lint and formatting, the same check CI runs (`make format` applies the formatter).
lint: $(STAMP)
	$(PY) -m ruff check src tests benchmarks
	$(PY) -m ruff format --check src tests benchmarks

format: $(STAMP)
	$(PY) -m ruff format src tests benchmarks
	$(PY) -m ruff check --fix src tests benchmarks

bench: $(STAMP)
	$(PY) benchmarks/run_all.py $(BENCH)

clean:
	rm -rf $(VENV) outputs multirun
