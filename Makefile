# Every target bootstraps .venv from nothing when it is missing.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp

.PHONY: setup demo test test-slow bench bench-peers clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[sim,qa,test]"
	touch $(STAMP)

setup: $(STAMP)

demo: setup
	$(BIN)/rootscope skeleton src/rootscope/data/demo_root.ply --out out/demo --debug
	@echo "open out/demo/demo_root.png, out/demo/demo_root.traits.json, out/demo/demo_root.rsml"

test: setup
	$(BIN)/python -m pytest -q

test-slow: setup
	$(BIN)/python -m pytest -q -m slow

bench: setup
	$(BIN)/python benchmarks/skeleton_speed.py
	$(BIN)/python -m pytest -q -m slow

# The skeleton benchmark of docs/benchmarks.md: peers installed under ~/.cache/rootscope-peers,
# the benchmark preset simulated (resumes if present), every method on its test split.
bench-peers: setup
	bash benchmarks/peers/install.sh
	$(BIN)/rootscope simulate --preset benchmark --out data/benchmark --quiet
	$(BIN)/rootscope evaluate skeleton data/benchmark --split test \
		--methods wlbc,lbc,pc-skeletor,pytlidar --speed \
		--json out/benchmarks.json --markdown out/benchmarks.md --plots out/benchmark_plots

clean:
	rm -rf $(VENV) out build src/*.egg-info
