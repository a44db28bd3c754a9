# The user's verbs. Everything runs inside .venv, created on first use.
PYTHON ?= python3.11
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: install demo test test-all bench dataset dataset-paper train results clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[blender,marvis,test,tools]'
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/aquasim render --scene harbor --n 8 --preset tiny --out data/demo_harbor --overwrite
	$(BIN)/aquasim preview data/demo_harbor

# The tests that load ONNX Runtime and OpenVINO run in a pytest process of their own: with those runtimes'
# thread pools alive, later torch training in the same process crashed (a segmentation fault, only in a
# whole-suite run). Users never mix them: marvis bench/predict and marvis train are separate processes.
RUNTIME_TESTS := tests/marvis/test_export.py tests/marvis/test_predict.py tests/marvis/test_bench.py
NOT_RUNTIME   := $(foreach t,$(RUNTIME_TESTS),--ignore=$(t))

test: $(STAMP)
	$(BIN)/python -m pytest -q $(NOT_RUNTIME)
	$(BIN)/python -m pytest -q $(RUNTIME_TESTS)

test-all: $(STAMP)
	$(BIN)/python -m pytest -q -m '' $(NOT_RUNTIME)
	$(BIN)/python -m pytest -q -m '' $(RUNTIME_TESTS)

bench: $(STAMP)
	$(BIN)/python bench/render.py

# Multi-scene datasets from configs/dataset/*.toml (docs/datasets.md); rerun to resume after an interruption.
dataset: $(STAMP)
	$(BIN)/aquasim dataset build --config configs/dataset/default.toml --out data/dataset
	$(BIN)/aquasim validate data/dataset

dataset-paper: $(STAMP)
	$(BIN)/aquasim dataset build --config configs/dataset/paper.toml --out data/dataset_paper
	$(BIN)/aquasim validate data/dataset_paper

# A first real model on `make dataset`'s output (docs/marvis.md); checkpoints and caches go under runs/.
train: $(STAMP)
	$(BIN)/marvis train --data data/dataset --epochs 30 --threads 2 --workers 1 --out runs/marvis_dataset
	$(BIN)/marvis eval --checkpoint runs/marvis_dataset/best.pt --data data/dataset --split test --json runs/marvis_dataset/test.json

# MARVIS, its ablations and the baselines trained on seen scenes, scored in-domain and on unseen ones
# (configs/results.toml); writes docs/results.md and docs/images/results.png; rerun to resume.
results: dataset
	$(BIN)/marvis results --config configs/results.toml --out runs/results --doc docs/results.md

clean:
	rm -rf $(VENV) data runs
