# comet-opt: `make run` sets up .venv and runs the main job; `make test` runs the whole suite.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
EXTRAS  := test,plot,qp,global,sim,bench,dask,perception,torch,ros,yaml
STAMP   := $(VENV)/.installed-$(shell cat pyproject.toml ros_bridge/setup.py 2>/dev/null | cksum | cut -d' ' -f1)

.PHONY: run test lint venv bench clean

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip setuptools wheel

$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install -q -e ".[$(EXTRAS)]"
	$(BIN)/python -m pip install -q -e ros_bridge --no-deps --no-build-isolation
	$(BIN)/python -m comet_opt.perception.assets fetch || echo "face model not fetched: face tests will say so"
	rm -f $(VENV)/.installed-*
	touch $(STAMP)

venv: $(STAMP)

run: $(STAMP)
	$(BIN)/comet-opt example --out out/example
	$(BIN)/comet-opt simulate --preset quick --out out/simulate

lint: $(STAMP)
	$(BIN)/ruff check .

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q -n 2 tests

bench: $(STAMP)
	for b in benchmarks/bench_*.py; do $(BIN)/python $$b || exit 1; done

clean:
	rm -rf $(VENV) build *.egg-info
