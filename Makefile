# Two entry points for a new user (see README):
#   make render   install what is missing, build the core, render the example scene
#   make test     the same set-up, then the whole test suite
# Both are idempotent; the second run only rebuilds what changed (ccache + build/).

SHELL := /bin/bash
VENV ?= .venv
PY := $(VENV)/bin/python
PIP := $(VENV)/bin/pip
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
SYSTEM_PACKAGES := build-essential cmake ninja-build ccache python3-venv python3-dev \
  libembree-dev libopenvdb-dev libnanovdb-dev libtbb-dev libboost-dev libimath-dev \
  libopenimageio-dev postgresql chromium-headless-shell
EXAMPLE := examples/cornell_box.usda
OUT := out

.PHONY: render test system venv devpackage core bench clean

render: core
	$(VENV)/bin/tessera render $(EXAMPLE) -o $(OUT)/cornell_box.exr --preview $(OUT)/cornell_box.png
	@echo "wrote $(OUT)/cornell_box.exr and $(OUT)/cornell_box.png"

test: core
	$(PY) -m pytest -q -rs $(PYTEST_ARGS)

# The peers the benchmarks measure against: Mitsuba 3 (the `bench` extra) and the Debian
# LLVM its llvm_* variants load (DESIGN.md). Installed only here, not for render or test.
bench: core
	@dpkg-query -W -f='$${Status}\n' libllvm19 2>/dev/null | grep -q 'install ok installed' || \
	  ($(SUDO) apt-get update -qq && DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq libllvm19)
	$(PY) scripts/dependencies.py bench > build/requirements-bench.txt
	$(PIP) install -q -r build/requirements-bench.txt
	$(MAKE) --no-print-directory build/venv-cycles/.stamp
	$(PY) -m bench.cornell_box
	$(PY) -m bench.textured
	$(PY) -m bench.production
	$(PY) -m bench.material_ball

# Blender Cycles, the textured and material-ball benches' second peer, in an interpreter of
# its own: the bpy wheel pins Python 3.11 and numpy < 2, which the project's venv does not share.
CYCLES_BPY := bpy==5.0.1
build/venv-cycles/.stamp:
	[ -x build/venv-cycles/bin/python ] || python3 -m venv build/venv-cycles
	build/venv-cycles/bin/pip install -q $(CYCLES_BPY)
	touch $@

# Debian packages: installed only when one is missing, so a second run costs nothing.
system:
	@missing=$$(for p in $(SYSTEM_PACKAGES); do \
	  dpkg-query -W -f='$${Status}\n' $$p 2>/dev/null | grep -q 'install ok installed' || echo $$p; done); \
	if [ -n "$$missing" ]; then \
	  echo "installing Debian packages: $$missing"; \
	  $(SUDO) apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq $$missing; \
	fi

# The virtual environment is refreshed only when pyproject.toml changes. The checkout is
# linked into it as the `tessera` package (what an editable install does, see
# scripts/install_dev_package.py) so that the C++ build below stays an ordinary incremental
# CMake build instead of a wheel build.
$(VENV)/.deps-stamp: pyproject.toml | system
	[ -x $(PY) ] || python3 -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	mkdir -p build
	$(PY) scripts/dependencies.py > build/requirements.txt
	$(PIP) install -q -r build/requirements.txt
	touch $@

venv: $(VENV)/.deps-stamp

# Cheap, so every run: the links, and the version that moves with each commit.
devpackage: venv
	$(PY) scripts/install_dev_package.py $(VENV)

# Incremental CMake build in build/core (ccache when present); the module lands in
# renderer/ beside the Python sources.
CMAKE_DIR := build/core
core: devpackage
	@[ -f $(CMAKE_DIR)/CMakeCache.txt ] || cmake -S . -B $(CMAKE_DIR) -G Ninja \
	  -DCMAKE_BUILD_TYPE=Release -DPython_EXECUTABLE=$(abspath $(PY)) \
	  -DCMAKE_PREFIX_PATH=$$($(PY) -m nanobind --cmake_dir)
	cmake --build $(CMAKE_DIR)
	@# Before the core was built for two targets it was one module, renderer/_core*.so,
	@# which would shadow renderer/_core.py in an old checkout.
	rm -f renderer/_core.cpython-*.so
	cmake --install $(CMAKE_DIR) --prefix . > /dev/null

clean:
	rm -rf build $(OUT)
