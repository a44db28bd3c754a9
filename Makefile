# The user's verbs. Everything runs inside .venv, created on first use.
PYTHON ?= python3.11
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: install demo lint test test-all bench dataset dataset-paper dataset-flow dataset-randomized dataset-randomized-short dataset-randomized-horizon dataset-scene-files train train-flow weights results results-extra results-randomized results-recipe results-val results-exposure results-length results-share results-short results-horizon clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[blender,marvis,test,tools]'
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/aquasim render --scene harbor --n 8 --preset tiny --out data/demo_harbor --overwrite
	$(BIN)/aquasim preview data/demo_harbor

# marvis's test files run one pytest process each, after the rest: late in one long process, in-process torch
# training died of a segmentation fault in native code (never in a fresh process, never under gdb; cause not
# yet found). Users never hit that path: marvis train, bench and predict are processes of their own.
MARVIS_TESTS := $(sort $(wildcard tests/marvis/test_*.py))

test: $(STAMP)
	$(BIN)/python -m pytest -q --ignore=tests/marvis
	@for file in $(MARVIS_TESTS); do $(BIN)/python -m pytest -q $$file || exit 1; done

test-all: $(STAMP)
	$(BIN)/python -m pytest -q -m '' --ignore=tests/marvis
	@for file in $(MARVIS_TESTS); do $(BIN)/python -m pytest -q -m '' $$file || exit 1; done

# ruff's lint rules and format check, as configured in pyproject.toml.
lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

# Seconds per stereo frame per preset, recorded with machine, date and commit in bench/results/render.txt.
bench: $(STAMP)
	$(BIN)/python bench/run.py render

# Multi-scene datasets from configs/dataset/*.toml (docs/datasets.md); rerun to resume after an interruption.
dataset: $(STAMP)
	$(BIN)/aquasim dataset build --config configs/dataset/default.toml --out data/dataset
	$(BIN)/aquasim validate data/dataset

dataset-paper: $(STAMP)
	$(BIN)/aquasim dataset build --config configs/dataset/paper.toml --out data/dataset_paper
	$(BIN)/aquasim validate data/dataset_paper

# Domain randomisation: one distribution of waves and viewpoints over seven looks, pond and lake_dusk held out
# (configs/dataset/randomized.toml, 1008 stereo frames; about half an hour here).
dataset-randomized: $(STAMP)
	$(BIN)/aquasim dataset build --config configs/dataset/randomized.toml --out data/dataset_randomized
	$(BIN)/aquasim validate data/dataset_randomized

# The same randomisation as 252 sequences of 4 frames (configs/dataset/randomized_short.toml, 1008 stereo frames):
# 2.6 times the sequences in 41 min here (idle).
dataset-randomized-short: $(STAMP)
	$(BIN)/aquasim dataset build --config configs/dataset/randomized_short.toml --out data/dataset_randomized_short
	$(BIN)/aquasim validate data/dataset_randomized_short

# The short set with the scene files' kind of view (a vessel's, an ROV's) drawn half the time (randomized_horizon.toml,
# 1008 stereo frames; about 41 min here, as the short set).
dataset-randomized-horizon: $(STAMP)
	$(BIN)/aquasim dataset build --config configs/dataset/randomized_horizon.toml --out data/dataset_randomized_horizon
	$(BIN)/aquasim validate data/dataset_randomized_horizon

# The seen scene files as they are, 12 sequences of 4 frames (configs/dataset/scene_files.toml, about 3 min here):
# what a candidate for marvis/weights is scored on before it ships (docs/marvis.md).
dataset-scene-files: $(STAMP)
	$(BIN)/aquasim dataset build --config configs/dataset/scene_files.toml --out data/dataset_scene_files
	$(BIN)/aquasim validate data/dataset_scene_files

# Flow training pairs from the seen scenes only (configs/dataset/flow.toml, about 15 minutes here).
dataset-flow: $(STAMP)
	$(BIN)/aquasim dataset build --config configs/dataset/flow.toml --out data/dataset_flow
	$(BIN)/aquasim validate data/dataset_flow

# RAFT-small from scratch on them, virtual pixels left out of the loss (docs/flow.md); the result feeds
# `marvis train --flow raft_small --flow-weights runs/raft_small_ignore/raft_small.pt` and
# configs/flow_ablation.toml. 29 minutes measured here with one thread while a second run shared the
# machine; rerun to resume.
train-flow: dataset-flow
	$(BIN)/marvis train-flow --data data/dataset_flow --iterations 1200 --batch-size 4 --crop 160x128 \
		--virtual ignore --threads 2 --out runs/raft_small_ignore \
		$(if $(wildcard runs/raft_small_ignore/last.pt),--resume)

# A first real model on `make dataset`'s output (docs/marvis.md); checkpoints and caches go under runs/.
train: $(STAMP)
	$(BIN)/marvis train --data data/dataset --epochs 30 --threads 2 --workers 1 --out runs/marvis_dataset
	$(BIN)/marvis eval --checkpoint runs/marvis_dataset/best.pt --data data/dataset --split test --json runs/marvis_dataset/test.json

# The shipped model, marvis/weights/ (docs/marvis.md "Shipped weights"): seed 0 of `make results-horizon`'s MARVIS,
# trained on the seen looks of configs/results_horizon.toml (marvis pack refuses any other selection), best.pt chosen
# on validation, then packed to float16 and scored as shipped, in-domain and on the unseen looks, into
# marvis/weights/MODEL_CARD.md. The plan trains all three seeds first, so the card's figure has its spread beside it.
weights: results-horizon
	$(BIN)/marvis pack --checkpoint runs/results_horizon/marvis/seed_0/best.pt --plan configs/results_horizon.toml \
		--out marvis/weights/marvis.pt --cache-dir runs/results_horizon/feature_cache

# MARVIS, its ablations and the baselines trained on seen scenes, scored in-domain and on unseen ones
# (configs/results.toml); writes docs/results.md and docs/images/results.png; rerun to resume.
results: dataset
	$(BIN)/marvis results --config configs/results.toml --out runs/results --doc docs/results.md

# The other baselines, into the same runs (MARVIS, the reference, is trained once): docs/results_extra.md.
results-extra: dataset
	$(BIN)/marvis results --config configs/results_extra.toml --out runs/results --doc docs/results_extra.md

# The same rows on the domain-randomised set (configs/results_randomized.toml): docs/results_randomized.md.
results-randomized: dataset-randomized
	$(BIN)/marvis results --config configs/results_randomized.toml --out runs/results_randomized \
		--doc docs/results_randomized.md

# The training recipe (cosine + EMA, length) and a change of resolution, on the randomised set (about an hour here).
results-recipe: dataset-randomized
	$(BIN)/marvis results --config configs/results_recipe.toml --out runs/results_recipe --doc docs/results_recipe.md

# The recipe rows again, chosen on the 10-sequence val split (configs/results_val.toml): docs/results_val.md.
results-val: dataset-randomized
	$(BIN)/marvis results --config configs/results_val.toml --out runs/results_recipe --doc docs/results_val.md

# MARVIS on the set as auto exposure renders it (configs/results_exposure.toml): docs/results_exposure.md.
results-exposure: dataset-randomized
	$(BIN)/marvis results --config configs/results_exposure.toml --out runs/results_exposure \
		--doc docs/results_exposure.md

# MARVIS trained 6 and 24 epochs on that set, into the same runs (configs/results_length.toml): docs/results_length.md.
results-length: dataset-randomized
	$(BIN)/marvis results --config configs/results_length.toml --out runs/results_exposure \
		--doc docs/results_length.md

# MARVIS on 10, 20 and 50 training sequences of that set, into the same runs (configs/results_share.toml):
# docs/results_share.md.
results-share: dataset-randomized
	$(BIN)/marvis results --config configs/results_share.toml --out runs/results_exposure \
		--doc docs/results_share.md

# MARVIS, its ablations without LME, without EGC and with RGB, FPN RGB, UNet RGB and FPN on MARVIS's inputs on the
# short-sequence set (configs/results_short.toml, about 2 h here): docs/results_short.md.
results-short: dataset-randomized-short
	$(BIN)/marvis results --config configs/results_short.toml --out runs/results_short --doc docs/results_short.md

# MARVIS, FPN RGB, UNet RGB and MARVIS without LME, with RGB and without EGC on the short set with the scene files' kind
# of view drawn half the time (configs/results_horizon.toml, about two hours here): docs/results_horizon.md.
results-horizon: dataset-randomized-horizon
	$(BIN)/marvis results --config configs/results_horizon.toml --out runs/results_horizon --doc docs/results_horizon.md

clean:
	rm -rf $(VENV) data runs
