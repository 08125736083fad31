# comet-opt: `make run` sets up .venv and runs the main job; `make test` runs the whole suite.
# Each stage prints one line; pip's and apt's output goes to .venv/install.log (shown on failure).
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
LOG     := $(VENV)/install.log
# Exact versions for these machines (Python 3.11, x86_64 Linux), used as pip constraints;
# pyproject.toml keeps compatible ranges for library users. `make lock` regenerates it.
LOCK    := requirements.lock
EXTRAS  := test,plot,qp,global,sim,bench,dask,perception,realsense,torch,ros,yaml,mcap,ros-dev,fast
STAMP   := $(VENV)/.installed-$(shell cat pyproject.toml ros_bridge/setup.py $(LOCK) 2>/dev/null | cksum | cut -d' ' -f1)
comma   := ,
# What the main job (`make run`) needs; `make test` installs every extra above.
RUN_EXTRAS := plot,sim,fast
RUN_STAMP  := $(VENV)/.run-installed-$(shell cat pyproject.toml $(LOCK) 2>/dev/null | cksum | cut -d' ' -f1)

# $(call logged,COMMAND): run COMMAND with its output appended to $(LOG); on failure print the
# end of the log and stop.
logged = { $(1); } >>$(LOG) 2>&1 || { echo "failed: $(1)"; echo "--- last lines of $(LOG) ---"; \
  tail -n 60 $(LOG); exit 1; }

.PHONY: run test lint lint-imports venv bench clean sysdeps lock colcon

$(BIN)/python:
	@echo "venv: creating $(VENV) (install output in $(LOG))"
	@$(PY) -m venv $(VENV)
	@: > $(LOG)
	@$(call logged,$(BIN)/python -m pip install --upgrade pip setuptools wheel)

# System library the RealSense driver (pyrealsense2) needs; installed with apt-get where we are
# root (CI, fresh machines), otherwise the RealSense tests say why they skip.
sysdeps: $(BIN)/python
	@if ! ldconfig -p 2>/dev/null | grep libusb-1.0.so.0 >/dev/null; then \
	  if command -v apt-get >/dev/null 2>&1 && [ "$$(id -u)" = 0 ]; then \
	    echo "sysdeps: installing libusb-1.0-0 with apt-get"; \
	    { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libusb-1.0-0; } \
	      >>$(LOG) 2>&1 || { echo "failed: apt-get install libusb-1.0-0"; tail -n 30 $(LOG); exit 1; }; \
	  else echo "libusb-1.0-0 missing (apt-get install libusb-1.0-0): RealSense tests will skip"; fi; \
	fi

$(STAMP): $(BIN)/python pyproject.toml $(LOCK)
	@echo "install: comet-opt [$(EXTRAS)] with the versions of $(LOCK)"
	@$(call logged,$(BIN)/python -m pip install -e ".[$(EXTRAS)]" -c $(LOCK))
	@echo "install: the ROS 2 package ros_bridge (comet_opt_ros)"
	@$(call logged,$(BIN)/python -m pip install -e ros_bridge --no-deps --no-build-isolation)
	@echo "install: face models for perception"
	@$(BIN)/python -m comet_opt.perception.assets fetch >>$(LOG) 2>&1 \
	  || echo "face model not fetched: face tests will say so (see $(LOG))"
	@rm -f $(VENV)/.installed-*
	@touch $(STAMP)

venv: sysdeps $(STAMP)

$(RUN_STAMP): $(BIN)/python pyproject.toml $(LOCK)
	@echo "install: comet-opt [$(RUN_EXTRAS)] with the versions of $(LOCK) (make test adds the rest)"
	@$(call logged,$(BIN)/python -m pip install -e ".[$(RUN_EXTRAS)]" -c $(LOCK))
	@rm -f $(VENV)/.run-installed-*
	@touch $(RUN_STAMP)

run: $(RUN_STAMP)
	@echo "example: the built-in crowded scene -> out/example/"
	@$(BIN)/comet-opt example --out out/example
	@echo "simulate: the corridor at 10, 30, 50 people, every built-in planner -> out/simulate/report.md"
	@$(BIN)/comet-opt simulate --preset quick --out out/simulate --overwrite
	@echo "done: out/example/ and out/simulate/report.md"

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

# The ROS 2 package built with colcon in a temporary workspace and tested with colcon test
# (its own tests in ros_bridge/test); fails on any test failure that colcon test-result finds.
colcon: $(STAMP)
	@echo "colcon: build and test ros_bridge in a temporary workspace"
	@ws=$$(mktemp -d) && trap 'rm -rf "$$ws"' EXIT && mkdir -p "$$ws/src" \
	  && cp -r ros_bridge "$$ws/src/comet_opt_ros" && cd "$$ws" \
	  && export PATH="$(CURDIR)/$(BIN):$$PATH" PYTHONDONTWRITEBYTECODE= \
	     ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST \
	     ROS_DOMAIN_ID=$${ROS_DOMAIN_ID:-$$(( $$$$ % 100 + 1 ))} \
	  && colcon build --event-handlers console_cohesion- > build.log 2>&1 \
	  || { echo "failed: colcon build"; cat build.log; exit 1; }; \
	  colcon test --event-handlers console_cohesion- > test.log 2>&1; \
	  if colcon test-result --verbose > result.log 2>&1; then \
	    tail -n 1 result.log; \
	  else echo "failed: colcon test"; cat test.log result.log; exit 1; fi

test: sysdeps $(STAMP)
	$(BIN)/ruff check .
	$(MAKE) --no-print-directory lint-imports
	@$(MAKE) --no-print-directory colcon
	$(BIN)/python -m pytest -q -n 2 tests
	# the exact and batched solvers and the compiled Proposition 1 check again with numpy's
	# AVX2 / AVX-512 kernels off (NOTES.md)
	NPY_DISABLE_CPU_FEATURES="$$($(BIN)/python tests/simd.py)" $(BIN)/python -m pytest -q -n 2 \
	  -m "not slow" tests/test_exact*.py tests/test_batched*.py tests/test_geometry*.py \
	  tests/test_prop1_fast.py

# Regenerate $(LOCK) from pyproject.toml for every extra above (uv resolves against the
# package index; commit the result).
lock: $(BIN)/python
	@echo "lock: resolving [$(EXTRAS)] into $(LOCK) with uv"
	@$(call logged,$(BIN)/python -m pip install "uv>=0.13$(comma)<0.14")
	@$(call logged,$(BIN)/uv pip compile pyproject.toml $(foreach e,$(subst $(comma), ,$(EXTRAS)),--extra $(e)) --python-version 3.11 --python-platform x86_64-manylinux_2_28 --custom-compile-command "make lock" -q -o $(LOCK))
	@echo "lock: $(LOCK) ($$(grep -c '==' $(LOCK)) pinned packages)"

bench: $(STAMP)
	for b in benchmarks/bench_*.py; do $(BIN)/python $$b || exit 1; done

clean:
	rm -rf $(VENV) build *.egg-info
