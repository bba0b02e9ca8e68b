# Every target bootstraps .venv from nothing when it is missing.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp

.PHONY: setup demo test test-slow bench bench-peers clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[sim,test]"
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

clean:
	rm -rf $(VENV) out build src/*.egg-info
