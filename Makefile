# Quick start targets (README.md). Each one sets up its own virtual environment from PyPI.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin

.PHONY: setup demo test check clean

$(BIN)/fixturegen: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[test]'
	touch $@

setup: $(BIN)/fixturegen

demo: setup
	bash examples/demo.sh $(BIN)

test: setup
	$(BIN)/python -m pytest -q

check: setup
	$(BIN)/fixturegen check

clean:
	rm -rf $(VENV) demo-out
