# The user's verbs. Everything runs inside .venv, created on first use.
PYTHON ?= python3.11
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: install demo test test-all bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[blender,marvis,test]'
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/aquasim render --scene harbor --n 8 --preset tiny --out data/demo_harbor --overwrite
	@echo "Look at it: data/demo_harbor/harbor/seq_0000/cam0/rgb/ (RGB) and .../cam0/mask/ (virtual = white)"

test: $(STAMP)
	$(BIN)/python -m pytest -q

test-all: $(STAMP)
	$(BIN)/python -m pytest -q -m ''

bench: $(STAMP)
	$(BIN)/python bench/render.py

clean:
	rm -rf $(VENV) data runs
