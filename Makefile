# Quick start targets (README.md). Each one sets up its own virtual environment from PyPI.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin

.PHONY: setup demo test quick check clean

$(BIN)/fixturegen: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[test]'
	touch $@

# pyproject.toml's dependencies changed since the venv was made: install them (e.g. after a pull).
$(VENV)/.deps: pyproject.toml setup.py | $(BIN)/fixturegen
	$(BIN)/pip install --quiet -e '.[test]'
	touch $@

setup: $(BIN)/fixturegen $(VENV)/.deps

demo: setup
	bash examples/demo.sh $(BIN)

test: setup
	$(BIN)/python -m pytest -q

# The edit-test loop: everything but the tests marked slow (Monte Carlo, the paper run, the installed wheel).
quick: setup
	$(BIN)/python -m pytest -q -m "not slow"

check: setup
	$(BIN)/fixturegen check

clean:
	rm -rf $(VENV) demo-out
