# servogen — everyday commands. Every target sets up its own virtual environment.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: help setup test test-fast lint typecheck demo identify-demo generate notebooks docs docs-serve bench clean
.DEFAULT_GOAL := help

## List the targets (this message).
help:
	@awk '/^## /{doc=substr($$0, 4); next} /^[a-z][a-z-]*:/{if (doc != "") {split($$0, t, ":"); printf "  make %-10s %s\n", t[1], doc}; doc=""}' $(MAKEFILE_LIST)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[dev]"
	touch $(STAMP)

## Create .venv and install servogen with every extra (the other targets do it on first use).
setup: $(STAMP)

## Run the whole test suite (slow closed-loop runs included), on both cores.
test: $(STAMP)
	$(PY) -m pytest -n 2 --durations=15

## Lint the package (ruff: pyflakes, bugbear, import order; the rules in pyproject.toml).
lint: $(STAMP)
	$(VENV)/bin/ruff check src

## Type-check the package (mypy; the settings in pyproject.toml).
typecheck: $(STAMP)
	$(VENV)/bin/mypy

## The quick subset for development.
test-fast: $(STAMP)
	$(PY) -m pytest -n 2 -m "not slow"

## The paper's experiment (paper-circle at 0, 45 degrees, misaligned camera), and paper-circle on MuJoCo + rendered camera with video.
demo: $(STAMP)
	$(PY) -m servogen.cli demo --out results
	$(PY) -m servogen.cli simulate paper-circle-rendered --video \
		--no-progress --out results/paper-circle-mujoco-rendered

## Identification end to end on the PUMA 560 (excite, MuJoCo runs, OLS/WLS/SDP, Slotine-Li from them) into results/identify-demo.
identify-demo: $(STAMP)
	$(PY) -m servogen.cli identify-demo --out results/identify-demo

## Rebuild every preset's generated model into generated/ (shipped as package data).
generate: $(STAMP)
	$(PY) -m servogen.cli generate --all --force --out generated

## Execute the notebooks and render them to HTML.
notebooks: $(STAMP)
	$(PY) tools/notebooks.py

## Build the documentation site into site/, strictly (a broken link, reference or docstring fails it).
docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(PY) -m mkdocs build --strict

## Serve the documentation site on http://127.0.0.1:8000, rebuilt when a page changes.
docs-serve: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(PY) -m mkdocs serve -a 127.0.0.1:8000

## Benchmarks (not part of make test): writes BENCHMARKS.md.
bench: $(STAMP)
	$(PY) benchmarks/run.py

## Remove build/, results/, site/ and caches.
clean:
	rm -rf build results site .cache .pytest_cache
