# Two entry points: `make demo` and `make test`. Everything else is set-up
# that each of them does on its own, once.
PYTHON  ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
BUILD   := build
PIP     := $(BIN)/python -m pip --disable-pip-version-check -q
export CMAKE_BUILD_PARALLEL_LEVEL ?= 2
# The compiler of this development build. clang (Debian's clang 14) compiles
# this code base about 1.5x faster than GCC 12 (docs/benchmarks.md,
# "2026-12-22"); `make OITRACK_CXX=g++ OITRACK_CC=gcc test` builds with GCC, which
# is also what a plain `pip install .` uses.
OITRACK_CXX ?= clang++
OITRACK_CC  ?= clang

CXX_SOURCES := $(shell find cpp bindings tests/cpp bench cmake -type f \( -name '*.hpp' -o -name '*.cpp' -o -name '*.c' -o -name 'CMakeLists.txt' -o -name '*.cmake' \) 2>/dev/null) CMakeLists.txt

.PHONY: FORCE all setup stubs demo demo-hil firmware test test-cpp test-python bench bench-latency bench-memory clean
all: setup

$(BUILD)/.sysdeps: scripts/sysdeps.sh
	@mkdir -p $(BUILD)
	@scripts/sysdeps.sh
	@touch $@

$(VENV)/.pydeps: pyproject.toml $(BUILD)/.sysdeps
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	@$(PIP) install scikit-build-core==1.1.2 pybind11==3.1.0 cmake==4.5.1 ninja==1.13.2
	@$(PIP) install numpy==2.4.6 scipy==1.17.1 pyserial==3.5 tqdm==4.70.1 matplotlib==3.11.2 h5py==3.16.0 \
	    pytest==9.2.0 pytest-xdist==3.9.0 pyigtl==0.3.4 pyyaml==6.0.5 mcap==1.6.0 mcap-ros2-support==0.6.0 \
	    opencv-python-headless==5.1.0.95 rerun-sdk==0.46.1 pybind11-stubgen==3.0.0 mypy==2.4.1
	@touch $@

# Editable install with a fixed build folder: CMake rebuilds incrementally and
# Python sources are used in place. Unlike a plain `pip install .`, it
# configures the tests and benchmarks too; they are built by test-cpp and
# bench (targets oitrack_tests, oitrack_bench), so `make demo` builds only
# the module and oitrack-rt. Under `make test` the same ninja run builds the
# C++ tests as well, so that their compile jobs fill both cores while the
# last module units finish. Progress: ninja's [n/N] line per step (the whole
# output of the install is in build/build.log).
SETUP_TARGETS ?= all
SETUP_WHAT    ?= the Python module and oitrack-rt
test test-cpp: SETUP_TARGETS = all;oitrack_tests
test test-cpp: SETUP_WHAT = the Python module, oitrack-rt and the C++ tests

# Rebuilt when the compiler changes (the file records it).
COMPILERS := $(OITRACK_CXX) $(OITRACK_CC)
$(BUILD)/.compiler: FORCE
	@mkdir -p $(BUILD)
	@echo '$(COMPILERS)' | cmp -s - $@ || echo '$(COMPILERS)' >$@

$(VENV)/.installed: $(VENV)/.pydeps $(BUILD)/.compiler $(CXX_SOURCES) pyproject.toml
	@echo "oitrack: building $(SETUP_WHAT) in $(BUILD)/ with $(OITRACK_CXX)"
	@{ $(BIN)/python -m pip --disable-pip-version-check install -v --no-build-isolation --no-deps -e . -Cbuild-dir=$(BUILD) -Ccmake.build-type=Release \
	    -Ccmake.define.CMAKE_CXX_COMPILER=$(OITRACK_CXX) -Ccmake.define.CMAKE_C_COMPILER=$(OITRACK_CC) \
	    -Ccmake.define.OITRACK_BUILD_TESTS=ON -Ccmake.define.OITRACK_BUILD_BENCH=ON \
	    -Ccmake.define.OITRACK_TESTS_IN_ALL=OFF '-Cbuild.targets=$(SETUP_TARGETS)' 2>&1; echo $$? >$(BUILD)/.pip-rc; } \
	    | tee $(BUILD)/build.log | grep -E --line-buffered '^ *\[[0-9]+/[0-9]+\]' || true
	@rc=$$(cat $(BUILD)/.pip-rc); if [ "$$rc" != 0 ]; then tail -n 60 $(BUILD)/build.log; \
	    echo "oitrack: the build failed (exit $$rc); the whole log is $(BUILD)/build.log" >&2; exit 1; fi
	@touch $@

setup: $(VENV)/.installed

# The typing stub of the C++ module, python/oitrack/_core.pyi (committed;
# tests/python/test_typing.py fails when it differs from a fresh one).
stubs: setup
	@$(BIN)/python scripts/make_stub.py

demo: setup
	@$(BIN)/oitrack demo

test: test-cpp test-python

# The acquisition firmware (avr-gcc) and its simulated hardware-in-the-loop harness
# (libsimavr): built for the tests; without the AVR tools the firmware tests say so.
firmware: $(BUILD)/.sysdeps
	@$(MAKE) -s -C firmware all || echo "oitrack: firmware not built (see the message above); its tests will say so" >&2

# The rail experiment through the firmware in simavr (a few seconds; not part of `make demo`).
demo-hil: setup firmware
	@$(BIN)/oitrack hil --scenario rail --duration 20 --out out/hil

test-cpp: setup
	@echo "oitrack: building the C++ tests in $(BUILD)/"
	@$(BIN)/cmake --build $(BUILD) --target oitrack_tests
	@cd $(BUILD) && $(abspath $(BIN))/ctest --output-on-failure --no-tests=error -j2

# Three pytest workers on two cores: a third of the suite waits on real-time streams.
PYTEST_WORKERS ?= 3
test-python: setup firmware
	@$(BIN)/pytest -q -n $(PYTEST_WORKERS)

# Benchmarks (not tests: these machines are shared and noisy; medians and
# side-by-side ratios only). `make bench` runs the estimator micro-benchmarks
# and the replay throughput (about a minute); bench-latency (about 3 min) and
# bench-memory (an hour of data, a few minutes) are separate.
bench: setup
	@$(BIN)/cmake --build $(BUILD) --target oitrack_bench
	@$(BUILD)/bench/oitrack_bench --benchmark_repetitions=5 --benchmark_report_aggregates_only=true \
	    --benchmark_out=$(BUILD)/bench.json --benchmark_out_format=json
	@$(BIN)/python bench/bench_replay.py

bench-latency: setup
	@$(BIN)/python bench/latency/bench_latency.py --json $(BUILD)/bench_latency.json

bench-memory: setup
	@$(BIN)/python bench/bench_memory.py --minutes 60 --json $(BUILD)/bench_memory.json

clean:
	rm -rf $(BUILD) $(VENV) firmware/build
