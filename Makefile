# Each target bootstraps .venv from nothing; pip install re-runs only when pyproject.toml changes.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: report test lint clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

report: $(STAMP)
	MPLBACKEND=Agg $(BIN)/workbench report --out reports --executor process --jobs 2

test: $(STAMP)
	$(BIN)/ruff check workbench studies tests benchmarks
	MPLBACKEND=Agg $(BIN)/python -m pytest

lint: $(STAMP)
	$(BIN)/ruff check workbench studies tests benchmarks

clean:
	rm -rf $(VENV)
