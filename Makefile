# Build, test and run everything from a fresh clone:  make run  |  make test
SHELL := /bin/bash
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
CC     := gcc

WARN    := -Wall -Wextra -Wpedantic -Werror
CFLAGS  := -std=c99 -O2 -fPIC $(WARN) -fvisibility=hidden
SANFLAGS := -std=c99 -O1 -g -fPIC $(WARN) -fvisibility=hidden -fno-omit-frame-pointer -fsanitize=address,undefined,float-cast-overflow -fno-sanitize-recover=undefined,float-cast-overflow

# FMI 3-only FMUs (`fmi3_only = true` in their table: the FMI-LS-BUS nodes and bus simulation) have no FMI 2, scalar
# or fuzz build; their archives go to fmus/dist/fmi3-lsbus/ (and build/asan/fmi3-lsbus/).
LSBUS_NAMES := $(patsubst fmus/%/variables.toml,%,$(shell grep -l '^fmi3_only = true' fmus/*/variables.toml))
FMU_NAMES := $(filter-out $(LSBUS_NAMES),$(patsubst fmus/%/variables.toml,%,$(wildcard fmus/*/variables.toml)))
NUMERIC_SRC := $(shell find src_c -name '*.c' -not -path 'src_c/fmi/*' | sort)
ALL_C := $(shell find src_c fmus -name '*.c' -o -name '*.h' | sort)
FMUBUILD := fmus/fmubuild.py
# The generated chain code of every FMU over a family adapter comes from it (fmubuild chain_code_source).
CODEGEN := orchestrator/robot/codegen.py
# fmpy's FMI headers: asked of Python once per make (not once per recipe: ~0.2 s of CPU each, ~100 recipes), and only
# once the venv exists (an empty answer is not kept).
FMI_HEADERS = $(or $(FMI_HEADERS_CACHED),$(eval FMI_HEADERS_CACHED := $(shell $(PY) -c 'import fmpy, os; print(os.path.join(os.path.dirname(fmpy.__file__), "c-code"))' 2>/dev/null))$(FMI_HEADERS_CACHED))

# Platforms of the FMU binaries: x86_64-linux always, plus every platform whose cross compiler is installed
# (make system-deps installs them). Override with e.g. `make fmus FMU_PLATFORMS=x86_64-linux`.
MINGW_CC := x86_64-w64-mingw32-gcc
ARM_CC   := aarch64-linux-gnu-gcc
FMU_PLATFORMS = x86_64-linux $(if $(shell command -v $(MINGW_CC)),x86_64-windows) $(if $(shell command -v $(ARM_CC)),aarch64-linux)
PLATFORM_CC_x86_64-linux   = $(CC)
PLATFORM_CC_x86_64-windows = $(MINGW_CC)
PLATFORM_CC_aarch64-linux  = $(ARM_CC)
PLATFORM_ARGS = $(foreach p,$(strip $(FMU_PLATFORMS)),--platform $(p)=$(PLATFORM_CC_$(p)))
PLATFORM_STAMP := build/fmu-platforms
FMI2_FMUS := $(FMU_NAMES:%=fmus/dist/fmi2/%.fmu)
FMI3_FMUS := $(FMU_NAMES:%=fmus/dist/fmi3/%.fmu)
LSBUS_FMUS := $(LSBUS_NAMES:%=fmus/dist/fmi3-lsbus/%.fmu)
ASAN_FMUS := $(FMU_NAMES:%=build/asan/fmi2/%.fmu) $(FMU_NAMES:%=build/asan/fmi3/%.fmu) $(LSBUS_NAMES:%=build/asan/fmi3-lsbus/%.fmu)
CTEST_BINS := $(patsubst tests/c/%.c,build/ctests/%,$(wildcard tests/c/test_*.c))

.PHONY: all venv system-deps lint-imports fmus asan-fmus ctests host native tsan pool-cost c-loop run test test-quick clean bench bench-hil dist docs \
        chain-bench bench-dynamics robots chain-lib test-fmus fmus-scalar cross-check cross-hosts
all: fmus

# The packages are installed by uv (PyPI package, put into the venv by the base Python's pip): parallel downloads and
# installs, the same versions as pip resolves; --compile-bytecode as pip does (PYTHONDONTWRITEBYTECODE is set here:
# Python would never write them later). A fresh venv has no pip (no ensurepip, no pip upgrade: nothing uses it).
# Without uv (a base Python whose pip has no --python, no uv to be had, or uv failing): ensurepip and pip, as before.
UV := $(VENV)/bin/uv
venv: $(STAMP)
$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv --without-pip $(VENV)
	@if { test -x $(UV) || $(PYTHON) -m pip --python $(PY) install -q --root-user-action=ignore uv; } && \
	  { $(UV) pip uninstall -q --python $(PY) robosync-orchestrator 2>/dev/null || true; } && \
	  echo "$(UV) pip install -q --python $(PY) --compile-bytecode -e '.[test]'" && \
	  $(UV) pip install -q --python $(PY) --compile-bytecode -e '.[test]'; then :; else \
	  echo "uv not to be had or it failed: the packages by pip"; \
	  { $(PY) -m pip --version >/dev/null 2>&1 || $(PY) -m ensurepip -q; } && $(PY) -m pip install -q --upgrade pip && \
	  { $(PY) -m pip uninstall -q -y robosync-orchestrator 2>/dev/null || true; } && \
	  echo "$(PY) -m pip install -q -e '.[test]'" && $(PY) -m pip install -q -e '.[test]'; \
	fi
	@touch $@

# Debian packages pip cannot give: libtbb12 (ecospy), valgrind, cmake (fmpy's source-FMU build), the cross
# compilers of the Windows and ARM binaries and wine64 / qemu-user to run them (tests/platforms).
system-deps:
	@missing=""; \
	ldconfig -p | grep -q 'libtbb.so.12' || missing="$$missing libtbb12"; \
	command -v valgrind >/dev/null || missing="$$missing valgrind"; \
	command -v cmake >/dev/null || missing="$$missing cmake"; \
	command -v $(MINGW_CC) >/dev/null || missing="$$missing gcc-mingw-w64-x86-64"; \
	command -v $(ARM_CC) >/dev/null || missing="$$missing gcc-aarch64-linux-gnu"; \
	command -v wine >/dev/null || missing="$$missing wine wine64"; \
	command -v qemu-aarch64 >/dev/null || missing="$$missing qemu-user"; \
	if [ -n "$$missing" ]; then \
	  echo "installing Debian packages:$$missing"; \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing >/dev/null; \
	fi

fmus: $(FMI2_FMUS) $(FMI3_FMUS) $(LSBUS_FMUS)
	@echo "FMU binaries for: $(strip $(FMU_PLATFORMS))$(if $(filter-out $(FMU_PLATFORMS),x86_64-windows aarch64-linux), (not built: $(filter-out $(FMU_PLATFORMS),x86_64-windows aarch64-linux); the cross compilers come with make system-deps))"

# Rewritten only when the platform list changes, so that a new cross compiler rebuilds the archives. Written when
# make reads this file, not by a FORCE rule: a target remade in every run would make the robots wait for it (see JOBS).
_PLATFORM_STAMPED := $(shell mkdir -p $(dir $(PLATFORM_STAMP)) && { echo '$(strip $(FMU_PLATFORMS))' | cmp -s - $(PLATFORM_STAMP) || \
                       echo '$(strip $(FMU_PLATFORMS))' > $(PLATFORM_STAMP); })

fmus/dist/fmi2/%.fmu: $(STAMP) $(ALL_C) $(FMUBUILD) $(CODEGEN) fmus/%/variables.toml $(PLATFORM_STAMP)
	@echo "  FMU  $@"; $(PY) $(FMUBUILD) --name $* --fmi 2 --out $@ $(PLATFORM_ARGS) --cflags "$(CFLAGS)" --fmi-headers "$(FMI_HEADERS)"
fmus/dist/fmi3/%.fmu: $(STAMP) $(ALL_C) $(FMUBUILD) $(CODEGEN) fmus/%/variables.toml $(PLATFORM_STAMP)
	@echo "  FMU  $@"; $(PY) $(FMUBUILD) --name $* --fmi 3 --out $@ $(PLATFORM_ARGS) --cflags "$(CFLAGS)" --fmi-headers "$(FMI_HEADERS)"

fmus/dist/fmi3-lsbus/%.fmu: $(STAMP) $(ALL_C) $(FMUBUILD) $(CODEGEN) fmus/%/variables.toml $(PLATFORM_STAMP)
	@echo "  FMU  $@"; $(PY) $(FMUBUILD) --name $* --fmi 3 --out $@ $(PLATFORM_ARGS) --cflags "$(CFLAGS)" --fmi-headers "$(FMI_HEADERS)"

# FMI 3 archives with scalar variables q[1], q[2], ... for importers without FMI 3 array support (README).
FMI3_SCALAR_FMUS := $(FMU_NAMES:%=fmus/dist/fmi3-scalar/%.fmu)
fmus-scalar: $(FMI3_SCALAR_FMUS)
fmus/dist/fmi3-scalar/%.fmu: $(STAMP) $(ALL_C) $(FMUBUILD) $(CODEGEN) fmus/%/variables.toml $(PLATFORM_STAMP)
	@echo "  FMU  $@"; $(PY) $(FMUBUILD) --name $* --fmi 3 --fmi3-scalar --out $@ $(PLATFORM_ARGS) --cflags "$(CFLAGS)" --fmi-headers "$(FMI_HEADERS)"

# The FMI Cross-Check repository layout with our reference results (not committed: build/cross-check).
cross-check: fmus robots native
	$(PY) fmus/crosscheck.py --out build/cross-check

# The same FMUs built with AddressSanitizer + UBSan, exercised by tests/c/host/fmu_host.c.
asan-fmus: $(ASAN_FMUS)
build/asan/fmi2/%.fmu: $(STAMP) $(ALL_C) $(FMUBUILD) $(CODEGEN) fmus/%/variables.toml
	@echo "  FMU  $@"; $(PY) $(FMUBUILD) --name $* --fmi 2 --out $@ --cc "$(CC)" --cflags "$(SANFLAGS)" --ldflags=-fsanitize=address,undefined,float-cast-overflow --fmi-headers "$(FMI_HEADERS)"
build/asan/fmi3/%.fmu: $(STAMP) $(ALL_C) $(FMUBUILD) $(CODEGEN) fmus/%/variables.toml
	@echo "  FMU  $@"; $(PY) $(FMUBUILD) --name $* --fmi 3 --out $@ --cc "$(CC)" --cflags "$(SANFLAGS)" --ldflags=-fsanitize=address,undefined,float-cast-overflow --fmi-headers "$(FMI_HEADERS)"
build/asan/fmi3-lsbus/%.fmu: $(STAMP) $(ALL_C) $(FMUBUILD) $(CODEGEN) fmus/%/variables.toml
	@echo "  FMU  $@"; $(PY) $(FMUBUILD) --name $* --fmi 3 --out $@ --cc "$(CC)" --cflags "$(SANFLAGS)" --ldflags=-fsanitize=address,undefined,float-cast-overflow --fmi-headers "$(FMI_HEADERS)"

# A plain C importer: loads an FMU binary with dlopen and drives it (sanitizer and valgrind runs, C floor benchmark).
host: build/host/fmu_host build/host/fmu_host_asan build/host/lsbus_host build/host/lsbus_host_asan
build/host/fmu_host: tests/c/host/fmu_host.c tests/c/host/portable.h $(STAMP)
	@mkdir -p $(@D)
	$(CC) -std=c99 -O2 -g $(WARN) -I"$(FMI_HEADERS)" -o $@ $< -ldl -lm
build/host/fmu_host_asan: tests/c/host/fmu_host.c tests/c/host/portable.h $(STAMP)
	@mkdir -p $(@D)
	$(CC) -std=c99 -O1 -g $(WARN) -fsanitize=address,undefined -fno-omit-frame-pointer -I"$(FMI_HEADERS)" -o $@ $< -ldl -lm

# The LS-BUS importer of the FMI-LS-BUS FMUs (Tx -> Rx directly or through CanBusSimulation; tests/lsbus).
build/host/lsbus_host: tests/c/host/lsbus_host.c tests/c/host/portable.h $(STAMP)
	@mkdir -p $(@D)
	$(CC) -std=c99 -O2 -g $(WARN) -I"$(FMI_HEADERS)" -o $@ $< -ldl -lm
build/host/lsbus_host_asan: tests/c/host/lsbus_host.c tests/c/host/portable.h $(STAMP)
	@mkdir -p $(@D)
	$(CC) -std=c99 -O1 -g $(WARN) -fsanitize=address,undefined -fno-omit-frame-pointer -I"$(FMI_HEADERS)" -o $@ $< -ldl -lm

# The plain C importers cross-compiled for the other FMU platforms: Windows (run under wine64) and ARM Linux
# (under qemu-aarch64 -L /usr/aarch64-linux-gnu) by tests/platforms/, against the archives' win64 / aarch64 binaries.
CROSS_HOSTS := build/cross/fmu_host.exe build/cross/c_loop.exe build/cross/fmu_host-aarch64 build/cross/c_loop-aarch64 \
               build/cross/lsbus_host.exe build/cross/lsbus_host-aarch64
cross-hosts: $(CROSS_HOSTS)
build/cross/%.exe: $(STAMP) tests/c/host/portable.h tests/c/host/fmu_host.c benchmarks/c_loop.c tests/c/host/lsbus_host.c
	@mkdir -p $(@D)
	$(MINGW_CC) -std=c99 -O2 $(WARN) -D__USE_MINGW_ANSI_STDIO=1 -ffp-contract=off -I"$(FMI_HEADERS)" -Itests/c/host -o $@ $(filter %/$*.c,$^)
build/cross/%-aarch64: $(STAMP) tests/c/host/portable.h tests/c/host/fmu_host.c benchmarks/c_loop.c tests/c/host/lsbus_host.c
	@mkdir -p $(@D)
	$(ARM_CC) -std=c99 -O2 $(WARN) -ffp-contract=off -I"$(FMI_HEADERS)" -Itests/c/host -o $@ $(filter %/$*.c,$^) -ldl -lm

# The orchestrator's native stepping loop (orchestrator/_clib.py loads it with ctypes, orchestrator/native.py drives it).
NATIVE_LIB := build/native/libstepper.so
native: $(NATIVE_LIB)
# src_c/lsbus: the LS-BUS operation codec and the CAN bus timing model, shared with CanBusSimulation.fmu (exported).
LSBUS_SRC := src_c/lsbus/lsbus_ops.c src_c/lsbus/can_bus.c src_c/lsbus/encoder_frame.c
LSBUS_EXPORT := '-DLSBUS_API=__attribute__((visibility("default")))'
NATIVE_SRC := orchestrator/native/stepper.c orchestrator/native/can_channel.c orchestrator/native/can_node.c \
              orchestrator/native/pool.c orchestrator/native/lsbus_network.c $(LSBUS_SRC)
NATIVE_HDR := orchestrator/native/can_channel.h orchestrator/native/can_node.h orchestrator/native/pool.h \
              orchestrator/native/lsbus_network.h \
              $(wildcard src_c/lsbus/*.h)
$(NATIVE_LIB): $(NATIVE_SRC) $(NATIVE_HDR) $(STAMP)
	@mkdir -p $(@D)
	$(CC) -std=c99 -O2 -fPIC $(WARN) -ffp-contract=off -fvisibility=hidden -shared -pthread -I"$(FMI_HEADERS)" \
	  $(LSBUS_EXPORT) -o $@ $(NATIVE_SRC) -lm

# ThreadSanitizer (issue 24): the native library and the flex1 FMUs (FMI 2, host) built with -fsanitize=thread;
# tests/native/test_thread_sanitizer.py steps a fleet of them on threads (Python with libtsan preloaded).
TSAN_FLAGS := -std=c99 -O1 -g -fPIC $(WARN) -fvisibility=hidden -fno-omit-frame-pointer -fsanitize=thread
TSAN_LIB := build/tsan/libstepper.so
TSAN_FMUS := $(patsubst %,build/tsan/fmi2/%.fmu,Flex1MasterRobot Flex1SlavePlant Flex1SlaveController)
tsan: $(TSAN_LIB) $(TSAN_FMUS)
$(TSAN_LIB): $(NATIVE_SRC) $(NATIVE_HDR) $(STAMP)
	@mkdir -p $(@D)
	$(CC) $(TSAN_FLAGS) -ffp-contract=off -shared -pthread -I"$(FMI_HEADERS)" $(LSBUS_EXPORT) -o $@ $(NATIVE_SRC) -lm
build/tsan/fmi2/%.fmu: $(STAMP) $(ALL_C) $(FMUBUILD) $(CODEGEN) fmus/%/variables.toml
	@echo "  FMU  $@"; $(PY) $(FMUBUILD) --name $* --fmi 2 --out $@ --cc "$(CC)" --cflags "$(TSAN_FLAGS)" --ldflags=-fsanitize=thread --fmi-headers "$(FMI_HEADERS)"

# The cost of the step phase's pool without FMUs (benchmarks/pool_cost.c; not a test).
POOL_COST := build/bench/pool_cost
pool-cost: $(POOL_COST)
$(POOL_COST): benchmarks/pool_cost.c orchestrator/native/pool.c orchestrator/native/pool.h
	@mkdir -p $(@D)
	$(CC) -std=c99 -O2 $(WARN) -pthread -Iorchestrator/native -o $@ benchmarks/pool_cost.c orchestrator/native/pool.c

# The plain C floor of the benchmark: the flex1 FMUs wired and stepped by a C program.
C_LOOP := build/bench/c_loop
c-loop: $(C_LOOP)
$(C_LOOP): benchmarks/c_loop.c tests/c/host/portable.h $(STAMP)
	@mkdir -p $(@D)
	$(CC) -std=c99 -O2 $(WARN) -ffp-contract=off -I"$(FMI_HEADERS)" -Itests/c/host -o $@ $< -ldl

# The orchestrator tests' own small FMUs (standalone C, tests/orchestrator/fmus/), FMI 2.0 and 3.0.
TEST_FMU_DIR := tests/orchestrator/fmus
TEST_FMU_STAMP := build/test_fmus/.built
test-fmus: $(TEST_FMU_STAMP)
$(TEST_FMU_STAMP): $(STAMP) $(wildcard $(TEST_FMU_DIR)/*.c $(TEST_FMU_DIR)/*.h $(TEST_FMU_DIR)/*.py $(TEST_FMU_DIR)/models/*.c $(TEST_FMU_DIR)/lsbus/*.c $(TEST_FMU_DIR)/*.inc)
	$(PY) $(TEST_FMU_DIR)/build_test_fmus.py --out build/test_fmus --fmi-headers "$(FMI_HEADERS)" --cc "$(CC)"
	@touch $@

# Unit tests of the pure numerics in src_c/ (no FMI): one binary per tests/c/test_*.c.
ctests: $(CTEST_BINS)
# The internal-rate planner of the FMI framework is pure too (no FMI, no model): unit-tested with the numerics.
CTEST_SRC := $(NUMERIC_SRC) src_c/fmi/internal_rate.c
CTEST_CFLAGS := -std=c99 -O1 -g $(WARN) -fsanitize=address,undefined,float-cast-overflow -fno-sanitize-recover=float-cast-overflow -fno-omit-frame-pointer -Isrc_c -Itests/c
CTEST_OBJ := $(CTEST_SRC:%.c=build/ctest-obj/%.o)   # each numerics source compiled once, linked into every test
.SECONDARY: $(CTEST_OBJ)                               # kept: a second make does not compile them again
build/ctest-obj/%.o: %.c $(shell find src_c tests/c -name '*.h')
	@mkdir -p $(@D)
	$(CC) $(CTEST_CFLAGS) -c -o $@ $<
build/ctests/%: tests/c/%.c $(CTEST_OBJ) $(shell find src_c tests/c -name '*.h')
	@mkdir -p $(@D)
	$(CC) $(CTEST_CFLAGS) -o $@ $< $(CTEST_OBJ) -lm

# ---- Fuzzing (issue 14): libFuzzer harnesses on Debian's clang; `make fuzz` builds them, `make test` runs each
# for a short bounded time (tests/fuzz/), `make fuzz-long FUZZ_TIME=3600` runs them longer. See fuzz/README.md.
FUZZ_CC   := clang
FUZZ_SAN  := -fsanitize=address,undefined,float-cast-overflow -fno-sanitize-recover=all
FUZZ_COV  := -fsanitize-coverage=inline-8bit-counters,pc-table,trace-cmp
FUZZ_FMU_CFLAGS := -std=c99 -O1 -g -fPIC $(WARN) -fvisibility=hidden -fno-omit-frame-pointer $(FUZZ_SAN) $(FUZZ_COV) -shared-libasan
FUZZ_RT    = $(shell $(FUZZ_CC) -print-resource-dir)/lib/linux
FUZZ_TIME ?= 600
FUZZ_UNPACKED := $(FMU_NAMES:%=build/fuzz/fmi2/%/modelDescription.xml) $(FMU_NAMES:%=build/fuzz/fmi3/%/modelDescription.xml)
.PHONY: fuzz fuzz-deps fuzz-long

# clang, and its sanitizer + libFuzzer runtime (libclang-rt-14-dev), from Debian
fuzz-deps:
	@missing=""; \
	command -v $(FUZZ_CC) >/dev/null || missing="$$missing clang"; \
	test -f "$$($(FUZZ_CC) -print-resource-dir 2>/dev/null)/lib/linux/libclang_rt.fuzzer-x86_64.a" || missing="$$missing libclang-rt-14-dev"; \
	if [ -n "$$missing" ]; then \
	  echo "installing Debian packages:$$missing"; \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing >/dev/null; \
	fi

fuzz: fuzz-deps $(STAMP) build/fuzz/fmi2_fuzz build/fuzz/fmi3_fuzz build/fuzz/lsbus_fuzz $(FUZZ_UNPACKED)

# the FMI-LS-BUS operation codec alone (decode, canonical re-encode, Format Error of a refusal)
build/fuzz/lsbus_fuzz: fuzz/lsbus_fuzz.c src_c/lsbus/lsbus_ops.c src_c/lsbus/lsbus_ops.h | fuzz-deps
	@mkdir -p $(@D)
	$(FUZZ_CC) -std=c99 -O1 -g $(WARN) -Isrc_c/lsbus -fsanitize=fuzzer $(FUZZ_SAN) -o $@ fuzz/lsbus_fuzz.c src_c/lsbus/lsbus_ops.c

build/fuzz/fmi%_fuzz: fuzz/fmi_fuzz.c $(STAMP) | fuzz-deps
	@mkdir -p $(@D)
	$(FUZZ_CC) -std=c99 -O1 -g $(WARN) -DFUZZ_FMI=$* -I"$(FMI_HEADERS)" -fsanitize=fuzzer $(FUZZ_SAN) -shared-libasan \
	  -Wl,-rpath,$(FUZZ_RT) -Wl,--export-dynamic -o $@ $< -ldl -lm

build/fuzz/fmi2/%/modelDescription.xml: $(STAMP) $(ALL_C) $(FMUBUILD) $(CODEGEN) fmus/%/variables.toml | fuzz-deps
	@echo "  FUZZ FMU $*"; $(PY) $(FMUBUILD) --name $* --fmi 2 --out build/fuzz/archives/fmi2/$*.fmu --cc "$(FUZZ_CC)" --cflags "$(FUZZ_FMU_CFLAGS)" --ldflags "-shared-libasan $(FUZZ_SAN)" --fmi-headers "$(FMI_HEADERS)"
	@rm -rf $(@D) && $(PY) -m zipfile -e build/fuzz/archives/fmi2/$*.fmu $(@D) && touch $@
build/fuzz/fmi3/%/modelDescription.xml: $(STAMP) $(ALL_C) $(FMUBUILD) $(CODEGEN) fmus/%/variables.toml | fuzz-deps
	@echo "  FUZZ FMU $*"; $(PY) $(FMUBUILD) --name $* --fmi 3 --out build/fuzz/archives/fmi3/$*.fmu --cc "$(FUZZ_CC)" --cflags "$(FUZZ_FMU_CFLAGS)" --ldflags "-shared-libasan $(FUZZ_SAN)" --fmi-headers "$(FMI_HEADERS)"
	@rm -rf $(@D) && $(PY) -m zipfile -e build/fuzz/archives/fmi3/$*.fmu $(@D) && touch $@

fuzz-long: fuzz
	FUZZ_TIME=$(FUZZ_TIME) $(PY) -m fuzz.run all

run: fmus native
	$(VENV)/bin/orchestrator run scenarios/flex1.toml

# `make test`: the Debian packages first (apt, one at a time), then every build the suite needs, JOBS at once
# (all these targets are -j safe), then the whole suite on JOBS pytest-xdist workers. `make test-quick`: the host
# builds and the tests not marked slow (tests/conftest.py: SLOW), for the inner loop.
JOBS ?= 2
# The longest chains (the robots: plain, then sanitizer build; the fuzz builds) first in the list: make starts the
# jobs in this order, but it passes over a target whose prerequisites are not made yet and comes back to it only after
# it has started everything else; so the robots' prerequisites (venv, chain library) are made first,
# with the C unit tests, and the robots start at once.
TEST_BUILDS := robots fuzz asan-fmus fmus fmus-scalar ctests host cross-hosts native tsan c-loop chain-lib test-fmus lint-imports docs
QUICK_BUILDS := fmus native tsan c-loop host ctests chain-lib test-fmus
PYTEST_XDIST = -n $(JOBS) --dist loadgroup
# The project's own modules byte-compiled once (__pycache__, not in git): where PYTHONDONTWRITEBYTECODE is set (as
# here and on CI) every process of the suite (fmubuild, robot build, each `orchestrator` subprocess of a test)
# would compile them from source again; Python reads a .pyc whose source is unchanged, and skips a stale one.
BYTECODE_DIRS := orchestrator fmus tests benchmarks fuzz
PYTEST_ARGS ?=
test:
	@$(MAKE) --no-print-directory system-deps
	@$(MAKE) --no-print-directory fuzz-deps
	@start=$$(date +%s); $(MAKE) --no-print-directory -j$(JOBS) $(STAMP) ctests build/robot/librigidchain.so && \
	  $(PY) -m compileall -q -j $(JOBS) $(BYTECODE_DIRS) && \
	  $(MAKE) --no-print-directory -j$(JOBS) $(TEST_BUILDS) && echo "make test: builds $$(($$(date +%s) - start)) s"
	$(PY) -m pytest -q --durations=25 $(PYTEST_XDIST) $(PYTEST_ARGS) tests

test-quick: $(STAMP)
	@$(MAKE) --no-print-directory -j$(JOBS) $(QUICK_BUILDS)
	$(PY) -m pytest -q $(PYTEST_XDIST) -m "not slow" $(PYTEST_ARGS) tests

# The layers of orchestrator/README.md (contracts: [tool.importlinter] in pyproject.toml; also tests/orchestrator/test_layers.py).
lint-imports: $(STAMP)
	$(VENV)/bin/lint-imports --no-cache --no-logo

bench: system-deps fmus native c-loop
	$(PY) benchmarks/run_all.py
	$(PY) benchmarks/bench_recording.py

# Real-time hil at 2 kHz (issue 13), 60 s per scenario idle and beside a CPU-bound process (not a test).
SLEEP_FLOOR := build/bench/sleep_floor
$(SLEEP_FLOOR): benchmarks/sleep_floor.c
	@mkdir -p $(@D)
	$(CC) -std=c99 -O2 $(WARN) -o $@ $<
bench-hil: system-deps fmus native $(SLEEP_FLOOR)
	$(PY) benchmarks/bench_hil.py

# Robots from a URDF (orchestrator robot build): Panda (7 joints, fingers locked), UR5 (6), PandaCart (the Panda
# with a Cartesian tip path) and the elastic-joint PandaFlex (K, J, B: robots/panda.flex.toml) of the PyPI package
# example-robot-data, FMI 2 and 3 into fmus/dist, the Panda's, UR5's, PandaCart's and PandaFlex's sanitizer builds (the FMU suite runs them: tests/fmu/fmus.py)
# into build/asan; tables in build/robots/.
# Scenarios scenarios/panda.toml, ur5.toml are committed (kept). build/robot/librigidchain.so: the C chain numerics
# for ctypes (orchestrator/robot/chainlib.py: tune, pinocchio tests).
ROBOT_BUILD = $(VENV)/bin/orchestrator robot build
ROBOT_DEPS := $(STAMP) $(ALL_C) $(FMUBUILD) $(CODEGEN) $(wildcard orchestrator/robot/*.py) $(wildcard fmus/Arm2*/variables.toml) \
              $(wildcard fmus/Flex1*/variables.toml) robots/panda.flex.toml build/robot/librigidchain.so
# The generated FMUs get what the hand-written ones have: every platform of FMU_PLATFORMS and the scalar FMI 3 build
# (robot build alone would take every installed cross compiler; the sanitizer builds are --host-only).
ROBOT_PLATFORMS = $(PLATFORM_ARGS) --fmi3-scalar
# How each robot is made from its example-robot-data URDF; its sanitizer FMUs are built from the tables
# (build/robots/<Name>) of that plain build and so wait for it.
ROBOT_URDF_Panda     := panda
ROBOT_URDF_UR5       := ur5
ROBOT_URDF_PandaFlex := panda
ROBOT_URDF_PandaCart := panda
ROBOT_ARGS_Panda     := --tip panda_link8
ROBOT_ARGS_UR5       :=
ROBOT_ARGS_PandaFlex := --tip panda_link8 --flexible --flex-params robots/panda.flex.toml --flex-gains paper
ROBOT_ARGS_PandaCart := --tip panda_link8 --trajectory cartesian
# The longest chain first (make starts the goals' jobs in this order): PandaFlex, the flexible design and chain code.
ROBOT_NAMES := PandaFlex Panda UR5 PandaCart
ROBOT_ROLES := MasterRobot SlavePlant SlaveController
robots: $(ROBOT_NAMES:%=build/robots/.robot-%) $(ROBOT_NAMES:%=build/robots/.asan-%)
	@echo "robot FMU binaries for: $(strip $(FMU_PLATFORMS))"
build/robots/.robot-%: $(ROBOT_DEPS) $(PLATFORM_STAMP)
	$(ROBOT_BUILD) "$$($(PY) -m orchestrator.robot.examples $(ROBOT_URDF_$*))" --name $* $(ROBOT_ARGS_$*) $(ROBOT_PLATFORMS)
	@touch $@
# The sanitizer builds: fmubuild on the tables the plain build wrote (build/robots/<Name>/<FMU>), one job per FMU, the
# command `robot build --dist build/asan --host-only` runs for each (the same archives; the design is not done twice).
define ROBOT_ASAN_RULES
$(1)_ASAN_FMUS := $$(foreach v,2 3,$$(ROBOT_ROLES:%=build/asan/fmi$$(v)/$(1)%.fmu))
$$($(1)_ASAN_FMUS): build/robots/.robot-$(1) $$(FMUBUILD)
	@echo "  FMU  $$@"; $$(PY) $$(FMUBUILD) --name $$(basename $$(@F)) --fmi $$(patsubst build/asan/fmi%,%,$$(@D)) --out $$@ \
	  --table build/robots/$(1)/$$(basename $$(@F)) --platform $$(HOST_PLATFORM_TUPLE)=$$(CC) --cflags "$$(SANFLAGS)" \
	  --ldflags=-fsanitize=address,undefined --fmi-headers "$$(FMI_HEADERS)"
build/robots/.asan-$(1): $$($(1)_ASAN_FMUS)
	@touch $$@
endef
HOST_PLATFORM_TUPLE := x86_64-linux
$(foreach r,$(ROBOT_NAMES),$(eval $(call ROBOT_ASAN_RULES,$(r))))
chain-lib: build/robot/librigidchain.so
build/robot/librigidchain.so: src_c/rigid/serial_chain.c src_c/rigid/serial_chain.h src_c/rigid/chain_ik.c src_c/rigid/chain_ik.h $(STAMP)
	$(PY) -c 'from orchestrator.robot.chainlib import build_library; build_library("$(CC)")'

# Cost per step of the generic rigid chain for n = 1..7 (benchmarks/chain_cost.c; prints a table).
CHAIN_BENCH := build/bench/chain_cost
chain-bench: $(CHAIN_BENCH)
	$(CHAIN_BENCH)
$(CHAIN_BENCH): benchmarks/chain_cost.c $(NUMERIC_SRC) $(shell find src_c -name '*.h')
	@mkdir -p $(@D)
	$(CC) -std=c99 -O2 $(WARN) -Isrc_c -Itests/c -o $@ $< $(NUMERIC_SRC) -lm

# pinocchio's rnea, crba, aba, computeRNEADerivatives next to our generated and generic chain code (issue 24 item 4;
# benchmarks/bench_dynamics.py, benchmarks/results.json). Needs Eigen's headers (Debian libeigen3-dev; the pin wheel
# ships none). Not part of `make test`.
bench-dynamics: $(STAMP)
	@test -f /usr/include/eigen3/Eigen/Core || { apt-get update -qq && apt-get install -y -qq libeigen3-dev; }
	$(PY) benchmarks/bench_dynamics.py

# ---- the installable package and its API reference (issue 15)
# dist/robosync-<version>.tar.gz and dist/robosync-<version>-py3-none-<platform>.whl, with the FMUs (every platform
# binary fmus/dist holds), the scenarios and the native library staged by setup.py; `make docs`: the guide and the
# API reference as one site in build/docs/ (mkdocs.yml; warnings and broken links are errors).
dist: fmus native
	rm -rf dist
	@mkdir -p build
	@$(PY) -m build --outdir dist . > build/dist.log 2>&1 || { tail -30 build/dist.log; exit 1; }
	@ls dist/*.whl dist/*.tar.gz

docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(PY) -m mkdocs build --strict --site-dir build/docs   # not --quiet: it hides the warnings --strict counts

clean:
	rm -rf build fmus/dist results dist
