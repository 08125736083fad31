# comet-opt: `make run` sets up .venv and runs the main job; `make test` runs the whole suite.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
EXTRAS  := test,plot,qp,global,sim,bench,dask,perception,realsense,torch,ros,yaml
STAMP   := $(VENV)/.installed-$(shell cat pyproject.toml ros_bridge/setup.py 2>/dev/null | cksum | cut -d' ' -f1)

.PHONY: run test lint lint-imports venv bench clean sysdeps

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip setuptools wheel

# System library the RealSense driver (pyrealsense2) needs; installed with apt-get where we are
# root (CI, fresh machines), otherwise the RealSense tests say why they skip.
sysdeps:
	@if ! ldconfig -p 2>/dev/null | grep libusb-1.0.so.0 >/dev/null; then \
	  if command -v apt-get >/dev/null 2>&1 && [ "$$(id -u)" = 0 ]; then \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libusb-1.0-0; \
	  else echo "libusb-1.0-0 missing (apt-get install libusb-1.0-0): RealSense tests will skip"; fi; \
	fi

$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install -q -e ".[$(EXTRAS)]"
	$(BIN)/python -m pip install -q -e ros_bridge --no-deps --no-build-isolation
	$(BIN)/python -m comet_opt.perception.assets fetch || echo "face model not fetched: face tests will say so"
	rm -f $(VENV)/.installed-*
	touch $(STAMP)

venv: sysdeps $(STAMP)

run: sysdeps $(STAMP)
	$(BIN)/comet-opt example --out out/example
	$(BIN)/comet-opt simulate --preset quick --out out/simulate --overwrite

lint: $(STAMP)
	$(BIN)/ruff check .

# The import contract of pyproject.toml ([tool.importlinter]) on the installed layout:
# models/ and solvers/ install as comet_opt.models and comet_opt.solvers (package-dir), so
# the check runs on a copy laid out as a wheel installs it.
LINT_SITE := $(VENV)/lint-site
lint-imports: $(STAMP)
	rm -rf $(LINT_SITE) && mkdir -p $(LINT_SITE)
	cp -r comet_opt $(LINT_SITE)/comet_opt && cp -r models $(LINT_SITE)/comet_opt/models
	cp -r solvers $(LINT_SITE)/comet_opt/solvers && cp -r ros_bridge/comet_opt_ros $(LINT_SITE)/
	cd $(LINT_SITE) && PYTHONPATH=. ../bin/lint-imports --config ../../pyproject.toml --no-cache

test: sysdeps $(STAMP)
	$(BIN)/ruff check .
	$(MAKE) --no-print-directory lint-imports
	$(BIN)/python -m pytest -q -n 2 tests

bench: $(STAMP)
	for b in benchmarks/bench_*.py; do $(BIN)/python $$b || exit 1; done

clean:
	rm -rf $(VENV) build *.egg-info
