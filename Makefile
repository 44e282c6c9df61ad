# Two commands set up a fresh machine: `make demo` runs the whole job, `make test` the test suite.
# Both create .venv when missing and install what is missing, system library included, then compile
# the kernels once (`tofnav compile`, a few minutes on a fresh clone).

PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
DEMO_DIR ?= reports/demo

.PHONY: demo test lint typecheck bench clean system-deps bench-deps

# libusb-1.0-0: open3d; libgomp1: numba's OpenMP threading layer for the parallel kernels;
# chromium: the tests render every HTML report headless and check what a reader sees
system-deps:
	@missing=""; \
	ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0' || missing="$$missing libusb-1.0-0"; \
	ldconfig -p 2>/dev/null | grep -q 'libgomp.so.1' || missing="$$missing libgomp1"; \
	command -v chromium >/dev/null 2>&1 || missing="$$missing chromium"; \
	if [ -n "$$missing" ]; then \
		echo "installing$$missing"; \
		SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
		$$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $$missing >/dev/null; \
	fi

# only for `make bench`: the C++ peer of benchmarks/chain.py (PCL's development files, CMake, a compiler)
bench-deps:
	@missing=""; \
	pkg-config --exists pcl_common pcl_filters pcl_features 2>/dev/null || missing="$$missing libpcl-dev"; \
	command -v pkg-config >/dev/null 2>&1 || missing="$$missing pkg-config"; \
	command -v cmake >/dev/null 2>&1 || missing="$$missing cmake"; \
	command -v c++ >/dev/null 2>&1 || missing="$$missing g++"; \
	if [ -n "$$missing" ]; then \
		echo "installing$$missing"; \
		SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
		$$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $$missing >/dev/null; \
	fi

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[test]'
	@# the compiled kernels into numba's cache (beside the sources) once, so that no run compiles them
	$(BIN)/tofnav compile
	@touch $(STAMP)

demo: system-deps $(STAMP)
	$(BIN)/tofnav demo -o $(DEMO_DIR)

test: system-deps $(STAMP)
	$(BIN)/python -m pytest -n 2 --dist loadgroup tests

lint: $(STAMP)
	$(BIN)/ruff check tofnav_cli tests benchmarks scripts
	$(BIN)/ruff format --check tofnav_cli tests benchmarks scripts
	$(BIN)/mypy

bench: system-deps bench-deps $(STAMP)
	$(BIN)/python benchmarks/read_throughput.py
	$(BIN)/python benchmarks/synth.py
	$(BIN)/python benchmarks/chain.py
	$(BIN)/python benchmarks/plan.py

clean:
	rm -rf $(VENV) .pytest_cache build *.egg-info
