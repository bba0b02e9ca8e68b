# Every target bootstraps .venv from nothing when it is missing.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp

.PHONY: setup demo test test-slow lint bench bench-peers vqa clean

$(STAMP): pyproject.toml requirements/analyst-base.txt
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[sim,qa,lm,test,dev,dask,web]"
	$(BIN)/python -m pip install --quiet --no-deps --require-hashes -r requirements/analyst-base.txt
	touch $(STAMP)

setup: $(STAMP)

demo: setup
	$(BIN)/rootscope skeleton src/rootscope/data/demo_root.ply --out out/demo --debug
	@echo "open out/demo/demo_root.png, out/demo/demo_root.traits.json, out/demo/demo_root.rsml"

test: setup
	$(BIN)/python -m pytest -q

test-slow: setup
	$(BIN)/python -m pytest -q -m slow

# ruff (lint) and mypy, with the settings in pyproject.toml; CI runs this before make test
lint: setup
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

bench: setup
	$(BIN)/python benchmarks/skeleton_speed.py --directions geometric,learned
	$(BIN)/python benchmarks/web_load.py --json out/web_load.json
	$(BIN)/python -m pytest -q -m slow

# The skeleton benchmark of docs/benchmarks.md: peers installed under ~/.cache/rootscope-peers,
# the benchmark preset simulated (resumes if present), every method on its test split.
bench-peers: setup
	bash benchmarks/peers/install.sh
	$(BIN)/rootscope simulate --preset benchmark --out data/benchmark --quiet
	$(BIN)/rootscope evaluate skeleton data/benchmark --split test \
		--methods wlbc,lbc,pc-skeletor,pytlidar --speed \
		--json out/benchmarks.json --markdown out/benchmarks.md --plots out/benchmark_plots

# The analyst of docs/vqa.md: corpus from the benchmark preset, the default analyst's LoRA
# adapter and the no-evidence ablation trained (about 70 + 25 min on 2 cores), then every VQA
# ablation in one evaluation (a sample per kind: VQA_LIMIT), the speed and free-form benchmarks.
VQA_LIMIT ?= 30
vqa: setup
	$(BIN)/rootscope simulate --preset benchmark --out data/benchmark --quiet
	$(BIN)/rootscope qa build data/benchmark --out data/qa --workers 2
	$(BIN)/rootscope lm train-default --data data/qa --out out/lm/default
	$(BIN)/rootscope lm train-default --data data/qa --out out/lm/no_evidence --no-evidence
	$(BIN)/rootscope evaluate vqa data/qa --model out/lm/default/analyst --base-model pretrained \
		--no-evidence-model out/lm/no_evidence/analyst --tiny-model src/rootscope/data/analyst_tiny \
		--dataset data/benchmark --limit-per-kind $(VQA_LIMIT) --json out/vqa.json --markdown out/vqa.md
	$(BIN)/python benchmarks/analyst_speed.py --model out/lm/default/analyst --json out/analyst_speed.json
	$(BIN)/python benchmarks/analyst_freeform.py --model out/lm/default/analyst \
		--json out/analyst_freeform.json --markdown out/analyst_freeform.md

clean:
	rm -rf $(VENV) out build src/*.egg-info
