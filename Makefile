# Two commands do all the set-up on a fresh machine:
#   make          regenerate every figure and table (PROFILE=paper; PROFILE=quick is faster)
#   make test     lint, format check and the test suite (what CI runs)
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
PROFILE ?= paper
SEED ?= 0

.PHONY: all reproduce test lint bench venv clean

all: reproduce

$(BIN)/activate:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip

# torch first, from its CPU build, so that the project's torch range is already met
$(VENV)/.installed: pyproject.toml | $(BIN)/activate
	$(BIN)/pip install -q torch==2.13.0
	$(BIN)/pip install -q -e ".[all]"
	touch $@

venv: $(VENV)/.installed

reproduce: venv
	$(BIN)/pdgc reproduce --profile $(PROFILE) --seed $(SEED)

lint: venv
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

test: lint
	$(BIN)/python -m pytest

bench: venv
	$(BIN)/pdgc bench

clean:
	rm -rf build .pytest_cache
