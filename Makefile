# Build, test and run everything from a fresh clone:  make run  |  make test
SHELL := /bin/bash
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
CC     := gcc

WARN    := -Wall -Wextra -Wpedantic -Werror
CFLAGS  := -std=c99 -O2 -fPIC $(WARN) -fvisibility=hidden
SANFLAGS := -std=c99 -O1 -g -fPIC $(WARN) -fvisibility=hidden -fno-omit-frame-pointer -fsanitize=address,undefined -fno-sanitize-recover=undefined

FMU_NAMES := $(patsubst fmus/%/variables.toml,%,$(wildcard fmus/*/variables.toml))
NUMERIC_SRC := $(shell find src_c -name '*.c' -not -path 'src_c/fmi/*' | sort)
ALL_C := $(shell find src_c fmus -name '*.c' -o -name '*.h' | sort)
FMUBUILD := fmus/fmubuild.py
FMI_HEADERS = $(shell $(PY) -c 'import fmpy, os; print(os.path.join(os.path.dirname(fmpy.__file__), "c-code"))')

FMI2_FMUS := $(FMU_NAMES:%=fmus/dist/fmi2/%.fmu)
FMI3_FMUS := $(FMU_NAMES:%=fmus/dist/fmi3/%.fmu)
ASAN_FMUS := $(FMU_NAMES:%=build/asan/fmi2/%.fmu) $(FMU_NAMES:%=build/asan/fmi3/%.fmu)
CTEST_BINS := $(patsubst tests/c/%.c,build/ctests/%,$(wildcard tests/c/test_*.c))

.PHONY: all venv system-deps fmus asan-fmus ctests host native c-loop run test clean bench bench-hil dist docs
all: fmus

venv: $(STAMP)
$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	@$(PY) -m pip uninstall -q -y robosync-orchestrator 2>/dev/null || true   # the distribution's old name
	$(PY) -m pip install -q -e '.[test]'
	@touch $@

# Debian packages pip cannot give: libtbb12 (ecospy), valgrind, cmake (fmpy's source-FMU build).
system-deps:
	@missing=""; \
	ldconfig -p | grep -q 'libtbb.so.12' || missing="$$missing libtbb12"; \
	command -v valgrind >/dev/null || missing="$$missing valgrind"; \
	command -v cmake >/dev/null || missing="$$missing cmake"; \
	if [ -n "$$missing" ]; then \
	  echo "installing Debian packages:$$missing"; \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing >/dev/null; \
	fi

fmus: $(FMI2_FMUS) $(FMI3_FMUS)

fmus/dist/fmi2/%.fmu: $(STAMP) $(ALL_C) $(FMUBUILD) fmus/%/variables.toml
	@echo "  FMU  $@"; $(PY) $(FMUBUILD) --name $* --fmi 2 --out $@ --cc "$(CC)" --cflags "$(CFLAGS)" --fmi-headers "$(FMI_HEADERS)"
fmus/dist/fmi3/%.fmu: $(STAMP) $(ALL_C) $(FMUBUILD) fmus/%/variables.toml
	@echo "  FMU  $@"; $(PY) $(FMUBUILD) --name $* --fmi 3 --out $@ --cc "$(CC)" --cflags "$(CFLAGS)" --fmi-headers "$(FMI_HEADERS)"

# The same FMUs built with AddressSanitizer + UBSan, exercised by tests/c/host/fmu_host.c.
asan-fmus: $(ASAN_FMUS)
build/asan/fmi2/%.fmu: $(STAMP) $(ALL_C) $(FMUBUILD) fmus/%/variables.toml
	@echo "  FMU  $@"; $(PY) $(FMUBUILD) --name $* --fmi 2 --out $@ --cc "$(CC)" --cflags "$(SANFLAGS)" --ldflags=-fsanitize=address,undefined --fmi-headers "$(FMI_HEADERS)"
build/asan/fmi3/%.fmu: $(STAMP) $(ALL_C) $(FMUBUILD) fmus/%/variables.toml
	@echo "  FMU  $@"; $(PY) $(FMUBUILD) --name $* --fmi 3 --out $@ --cc "$(CC)" --cflags "$(SANFLAGS)" --ldflags=-fsanitize=address,undefined --fmi-headers "$(FMI_HEADERS)"

# A plain C importer: loads an FMU binary with dlopen and drives it (sanitizer and valgrind runs, C floor benchmark).
host: build/host/fmu_host build/host/fmu_host_asan
build/host/fmu_host: tests/c/host/fmu_host.c $(STAMP)
	@mkdir -p $(@D)
	$(CC) -std=c99 -O2 -g $(WARN) -I"$(FMI_HEADERS)" -o $@ $< -ldl -lm
build/host/fmu_host_asan: tests/c/host/fmu_host.c $(STAMP)
	@mkdir -p $(@D)
	$(CC) -std=c99 -O1 -g $(WARN) -fsanitize=address,undefined -fno-omit-frame-pointer -I"$(FMI_HEADERS)" -o $@ $< -ldl -lm

# The orchestrator's native stepping loop (orchestrator/native.py loads it with ctypes).
NATIVE_LIB := build/native/libstepper.so
native: $(NATIVE_LIB)
NATIVE_SRC := orchestrator/native/stepper.c orchestrator/native/can_channel.c
$(NATIVE_LIB): $(NATIVE_SRC) orchestrator/native/can_channel.h $(STAMP)
	@mkdir -p $(@D)
	$(CC) -std=c99 -O2 -fPIC $(WARN) -ffp-contract=off -fvisibility=hidden -shared -I"$(FMI_HEADERS)" -o $@ $(NATIVE_SRC) -lm

# The plain C floor of the benchmark: the flex1 FMUs wired and stepped by a C program.
C_LOOP := build/bench/c_loop
c-loop: $(C_LOOP)
$(C_LOOP): benchmarks/c_loop.c $(STAMP)
	@mkdir -p $(@D)
	$(CC) -std=c99 -O2 $(WARN) -ffp-contract=off -I"$(FMI_HEADERS)" -o $@ $< -ldl

# Unit tests of the pure numerics in src_c/ (no FMI): one binary per tests/c/test_*.c.
ctests: $(CTEST_BINS)
build/ctests/%: tests/c/%.c $(NUMERIC_SRC) $(shell find src_c tests/c -name '*.h')
	@mkdir -p $(@D)
	$(CC) -std=c99 -O1 -g $(WARN) -fsanitize=address,undefined -fno-omit-frame-pointer -Isrc_c -Itests/c -o $@ $< $(NUMERIC_SRC) -lm

run: fmus native
	$(VENV)/bin/orchestrator run scenarios/flex1.toml

test: system-deps fmus asan-fmus ctests host native c-loop
	$(PY) -m pytest -q tests

bench: system-deps fmus native c-loop
	$(PY) benchmarks/run_all.py

# Real-time hil at 2 kHz (issue 13), 60 s per scenario idle and beside a CPU-bound process (not a test).
bench-hil: system-deps fmus native
	$(PY) benchmarks/bench_hil.py

# ---- the installable package and its API reference (issue 15)
# dist/robosync-<version>.tar.gz and dist/robosync-<version>-py3-none-<platform>.whl, with the FMUs (every platform
# binary fmus/dist holds), the scenarios and the native library staged by setup.py; `make docs`: build/docs/.
dist: fmus native
	rm -rf dist
	@mkdir -p build
	@$(PY) -m build --outdir dist . > build/dist.log 2>&1 || { tail -30 build/dist.log; exit 1; }
	@ls dist/*.whl dist/*.tar.gz

docs: $(STAMP)
	$(PY) docs/build_api.py build/docs

clean:
	rm -rf build fmus/dist results dist
