# servogen — everyday commands. Every target sets up its own virtual environment.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: setup test test-fast demo generate notebooks bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[dev]"
	touch $(STAMP)

setup: $(STAMP)

## Run the whole test suite (slow closed-loop runs included), on both cores.
test: $(STAMP)
	$(PY) -m pytest -n 2 --durations=15

## The quick subset for development.
test-fast: $(STAMP)
	$(PY) -m pytest -n 2 -m "not slow"

## The paper's experiment: paper-circle at 0 and 45 degrees and the misaligned camera.
demo: $(STAMP)
	$(PY) -m servogen.cli demo --out results

## Rebuild every preset's generated model into src/servogen/presets_generated/ (package data).
generate: $(STAMP)
	$(PY) -m servogen.cli generate --all --out src/servogen/presets_generated

## Execute the notebooks and render them to HTML.
notebooks: $(STAMP)
	$(PY) -m servogen.cli notebooks

## Benchmarks (not part of make test): writes BENCHMARKS.md.
bench: $(STAMP)
	$(PY) benchmarks/run.py

clean:
	rm -rf build results .pytest_cache
