# Two commands set everything up on a fresh machine:
#   make run   - venv, install, run the paper's scenario, print where results and plots are
#   make test  - venv, install (with test extras and Chromium), run the whole test suite
VENV    ?= .venv
PYTHON  ?= python3
PY      := $(VENV)/bin/python
STAMP   := $(VENV)/.ct-pin-installed
RUN_OUT ?= runs/paper_triangle

.PHONY: run run-tuned test lint format bench chromium clean

$(PY):
	$(PYTHON) -m venv $(VENV)

$(STAMP): pyproject.toml | $(PY)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	@# byte-compile the sources now, as a wheel's install does (an editable one does not): the
	@# first run would otherwise spend its first second writing them
	$(PY) -m compileall -q ct_pin viz
	@touch $@

run: $(STAMP)
	$(VENV)/bin/ct-pin run configs/paper_triangle.yaml --out $(RUN_OUT)

run-tuned: $(STAMP)
	$(VENV)/bin/ct-pin run configs/paper_triangle_tuned.yaml --out runs/paper_triangle_tuned

# Headless Chromium for the browser tests (Debian's package; root on CI, sudo elsewhere).
chromium:
	@command -v chromium >/dev/null 2>&1 || { \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  echo "installing Debian's chromium for the browser tests"; \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq chromium >/dev/null; }

test: $(STAMP) chromium
	$(VENV)/bin/pytest

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy
	$(VENV)/bin/lint-imports

format: $(STAMP)
	$(VENV)/bin/ruff format .
	$(VENV)/bin/ruff check --fix .

bench: $(STAMP)
	$(PY) benchmarks/bench.py

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .mypy_cache .ruff_cache
