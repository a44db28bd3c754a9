# The user's verbs (`make help` lists them). Everything runs inside .venv, created on first use.
PYTHON ?= python3.11
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: help install demo lint test test-slow test-all bench dataset train train-flow study weights clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[blender,marvis,test,tools]'
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/aquasim render --scene harbor --n 8 --preset tiny --out data/demo_harbor --overwrite
	$(BIN)/aquasim preview data/demo_harbor

# One pytest process over tests/: the fast checks (about 10 minutes on 2 cores). test-slow runs only the checks
# marked slow (longer training, compiled benches, many renders; about 8 minutes), test-all both in one process.
test: $(STAMP)
	$(BIN)/python -m pytest -q

test-slow: $(STAMP)
	$(BIN)/python -m pytest -q -m slow

test-all: $(STAMP)
	$(BIN)/python -m pytest -q -m ''

# ruff's lint rules and format check, as configured in pyproject.toml.
lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

# Seconds per stereo frame per preset, recorded with machine, date and commit in bench/results/render.txt.
bench: $(STAMP)
	$(BIN)/python bench/run.py render

# A multi-scene dataset from configs/dataset/CONFIG.toml (docs/datasets.md) into data/dataset (CONFIG=default,
# plain `make dataset`) or data/dataset_CONFIG, then validated at the complete level (every layer aquasim
# writes); rerun to resume after an interruption.
CONFIG ?= default
DATASET_CONFIGS := $(sort $(basename $(notdir $(wildcard configs/dataset/*.toml))))
dataset_dir = data/dataset$(if $(filter default,$(1)),,_$(1))

dataset: $(STAMP)
	@test -f configs/dataset/$(CONFIG).toml || { echo "make dataset: no configs/dataset/$(CONFIG).toml; \
	CONFIG is one of: $(DATASET_CONFIGS)" >&2; exit 2; }
	$(BIN)/aquasim dataset build --config configs/dataset/$(CONFIG).toml --out $(call dataset_dir,$(CONFIG))
	$(BIN)/aquasim validate --complete $(call dataset_dir,$(CONFIG))

# RAFT-small from scratch on `make dataset CONFIG=flow`'s pairs, virtual pixels left out of the loss (docs/flow.md);
# the result feeds `marvis train --flow raft_small --flow-weights runs/raft_small_ignore/raft_small.pt` and
# studies/flow/plan.toml. 29 minutes on a 2-core Xeon (2026-12-15) with one thread while a second run shared the
# machine; rerun to resume.
train-flow: $(STAMP)
	$(MAKE) --no-print-directory dataset CONFIG=flow
	$(BIN)/marvis train-flow --data data/dataset_flow --iterations 1200 --batch-size 4 --crop 160x128 \
		--virtual ignore --threads 2 --out runs/raft_small_ignore \
		$(if $(wildcard runs/raft_small_ignore/last.pt),--resume)

# A first real model on `make dataset`'s output (docs/marvis.md); checkpoints and caches go under runs/.
train: $(STAMP)
	$(BIN)/marvis train --data data/dataset --epochs 30 --threads 2 --workers 1 --out runs/marvis_dataset
	$(BIN)/marvis eval --checkpoint runs/marvis_dataset/best.pt --data data/dataset --split test --json runs/marvis_dataset/test.json

# A study (docs/studies.md): the dataset studies/NAME/plan.toml trains on, built from the config the plan names
# (resumed if partly built), then every run trained per seed and scored by `marvis results`, which writes
# studies/NAME/README.md, iou.png and results.json; rerun to resume. `make help` lists the studies.
STUDIES := $(sort $(patsubst studies/%/plan.toml,%,$(wildcard studies/*/plan.toml)))
# A top-level value of a plan: $(call plan_value,PLAN,KEY), empty where the plan or the key is absent.
plan_value = $(if $(wildcard $(1)),$(shell $(BIN)/python -c 'import sys, tomllib; \
	print(tomllib.load(open(sys.argv[1], "rb")).get(sys.argv[2], ""))' $(1) $(2)))
PLAN = studies/$(NAME)/plan.toml

study: $(STAMP)
	@test -f $(PLAN) || { echo "make study: no $(PLAN); NAME is one of: $(STUDIES)" >&2; exit 2; }
	$(BIN)/aquasim dataset build --config $(call plan_value,$(PLAN),dataset_config) \
		--out $(call plan_value,$(PLAN),dataset)
	$(BIN)/aquasim validate --complete $(call plan_value,$(PLAN),dataset)
	$(BIN)/marvis results --config $(PLAN)

# The shipped model, marvis/weights/ (docs/marvis.md "Shipped weights"): seed 0 of the hull study's row with the
# best mean val IoU among those that fit the shipped file (MARVIS RGB; FPN RGB's 13M parameters do not), trained on
# the seen looks of studies/hull/plan.toml (marvis pack refuses any other selection), best.pt chosen on validation,
# then packed to float16 and scored as shipped, in-domain and on the unseen looks, into marvis/weights/MODEL_CARD.md.
# The study trains all three seeds first, so the card gives each seed beside the shipped one.
HULL_RUNS = $(call plan_value,studies/hull/plan.toml,out)

weights: $(STAMP)
	$(MAKE) --no-print-directory study NAME=hull
	$(BIN)/marvis pack --checkpoint $(HULL_RUNS)/marvis_rgb/seed_0/best.pt --plan studies/hull/plan.toml \
		--out marvis/weights/marvis.pt --cache-dir $(HULL_RUNS)/feature_cache

help:
	@echo "make install                 the virtual environment .venv (every target makes it first)"
	@echo "make demo                    render 8 harbor frames into data/demo_harbor and preview them"
	@echo "make test | test-slow        the fast tests (README) | the checks marked slow (CI runs both)"
	@echo "make test-all | lint         every test in one process | ruff's checks"
	@echo "make bench                   seconds per stereo frame per preset (bench/results/render.txt)"
	@echo "make dataset [CONFIG=NAME]   build configs/dataset/NAME.toml (default: default) into data/dataset[_NAME]"
	@echo "                             CONFIG: $(DATASET_CONFIGS)"
	@echo "make train | train-flow      MARVIS on data/dataset | RAFT-small on data/dataset_flow"
	@echo "make study NAME=NAME         a study's dataset, runs and report (docs/studies.md)"
	@echo "                             NAME: $(STUDIES)"
	@echo "make weights                 the hull study, then its MARVIS RGB seed 0 packed as marvis/weights/marvis.pt"
	@echo "make clean                   remove .venv, data and runs"

clean:
	rm -rf $(VENV) data runs
