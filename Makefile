# The Makefile is the manual: README and CI call only these targets.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
DEMO_LOG := samples/square_room.csv

.PHONY: help install demo test bench bench-doors bench-peers fuzz lint samples paper regress regress-update diagnose-floors clean

help:
	@echo "make install  create .venv and install sonarmap into it"
	@echo "make demo     fuse $(DEMO_LOG) into out/demo/ with the default config"
	@echo "make test     install test extras and run the whole test suite"
	@echo "make bench    kernel throughput vs a vectorised-numpy baseline"
	@echo "make bench-doors  doorway precision/recall per world, trained and default thresholds"
	@echo "make bench-peers  the same workload through MRPT (C++), OctoMap, numpy, numba; not in make test"
	@echo "make fuzz     fuzz every parser, 10,000 inputs each (FUZZ_EXAMPLES=N); not part of make test"
	@echo "make lint     ruff and mypy"
	@echo "make paper    the paper's test runs on the shipped worlds: out/paper/ (and samples/paper/)"
	@echo "make regress  score every sample log with every config against samples/baseline.json"
	@echo "make regress-update  rewrite samples/baseline.json (after a deliberate change)"
	@echo "make diagnose-floors  why the default config misses observed walls and free space, per world"
	@echo "make samples  regenerate the sample logs in samples/ (square room, simulated worlds; CSV and MCAP)"
	@echo "make clean    remove .venv, out/ and caches"

$(BIN)/python:
	@$(PYTHON) -c 'import sys; sys.exit(sys.version_info < (3, 11))' || \
	  { echo "sonarmap needs Python >= 3.11; run: make PYTHON=python3.11 ..." >&2; exit 1; }
	$(PYTHON) -m venv $(VENV)

$(VENV)/.installed: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e .
	@touch $@

$(VENV)/.installed-test: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[test]'
	@touch $@ $(VENV)/.installed

$(VENV)/.installed-dev: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	@touch $@ $(VENV)/.installed-test $(VENV)/.installed

install: $(VENV)/.installed

demo: $(VENV)/.installed
	$(BIN)/sonarmap fuse $(DEMO_LOG) --out out/demo --overwrite

test: $(VENV)/.installed-test
	$(BIN)/python -m pytest

bench: $(VENV)/.installed-test
	$(BIN)/python tests/bench/bench.py

DOOR_WORLDS := samples/worlds/laboratory.yaml samples/worlds/corridor.yaml
bench-doors: $(VENV)/.installed
	$(BIN)/sonarmap detect-doors bench $(DOOR_WORLDS) --unseen samples/worlds/office.yaml --seeds 12 --held-out 8

# MRPT comes from Debian: installed here when apt-get is there and we are root, else the command is printed.
MRPT_HEADER := /usr/include/mrpt/maps/include/mrpt/maps/COccupancyGridMap2D.h
bench-peers: $(VENV)/.installed-test
	$(BIN)/python -m pip install --quiet -e '.[test,bench-peers]'
	@test -f $(MRPT_HEADER) || { command -v apt-get >/dev/null && [ "$$(id -u)" = 0 ] && \
	  { apt-get update -qq; apt-get install -y libmrpt-maps-dev cmake g++; }; } || \
	  echo "MRPT is missing: run 'sudo apt-get install -y libmrpt-maps-dev cmake g++' (Debian 12)" >&2
	$(BIN)/python tests/bench/peers/run.py

FUZZ_EXAMPLES ?= 10000
fuzz: $(VENV)/.installed-test
	$(BIN)/python tests/fuzz/run.py --examples $(FUZZ_EXAMPLES)

paper: $(VENV)/.installed
	$(BIN)/sonarmap paper --out out/paper
	mkdir -p samples/paper && cp out/paper/*.png out/paper/table.md samples/paper/

regress: $(VENV)/.installed-test
	$(BIN)/python tests/regress.py

regress-update: $(VENV)/.installed-test
	$(BIN)/python tests/regress.py --update

diagnose-floors: $(VENV)/.installed
	$(BIN)/python tests/diagnose_floors.py

lint: $(VENV)/.installed-dev
	$(BIN)/ruff check sonarmap tests samples
	$(BIN)/mypy

WORLDS := specular_room laboratory corridor office

samples: $(VENV)/.installed
	$(BIN)/python samples/square_room.py samples/square_room.csv
	for world in $(WORLDS); do \
	  $(BIN)/sonarmap simulate samples/worlds/$$world.yaml --out samples/$$world.csv --overwrite \
	  || exit 1; done
	for log in square_room $(WORLDS); do \
	  $(BIN)/sonarmap convert samples/$$log.csv samples/$$log.mcap --overwrite || exit 1; done

clean:
	rm -rf $(VENV) out .pytest_cache .mypy_cache .ruff_cache .hypothesis .numba-cache
	find . -name __pycache__ -type d -prune -exec rm -rf {} +
