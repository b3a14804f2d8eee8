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
ASAN_FMUS := $(FMU_NAMES:%=build/asan/fmi2/%.fmu) $(FMU_NAMES:%=build/asan/fmi3/%.fmu)
CTEST_BINS := $(patsubst tests/c/%.c,build/ctests/%,$(wildcard tests/c/test_*.c))

.PHONY: all venv system-deps fmus fmus-scalar cross-check asan-fmus ctests host cross-hosts native c-loop run test clean bench FORCE
all: fmus

venv: $(STAMP)
$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test]'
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

fmus: $(FMI2_FMUS) $(FMI3_FMUS)
	@echo "FMU binaries for: $(strip $(FMU_PLATFORMS))$(if $(filter-out $(FMU_PLATFORMS),x86_64-windows aarch64-linux), (not built: $(filter-out $(FMU_PLATFORMS),x86_64-windows aarch64-linux); the cross compilers come with make system-deps))"

# Rewritten only when the platform list changes, so that a new cross compiler rebuilds the archives.
$(PLATFORM_STAMP): FORCE
	@mkdir -p $(@D); echo '$(strip $(FMU_PLATFORMS))' | cmp -s - $@ || echo '$(strip $(FMU_PLATFORMS))' > $@

fmus/dist/fmi2/%.fmu: $(STAMP) $(ALL_C) $(FMUBUILD) fmus/%/variables.toml $(PLATFORM_STAMP)
	@echo "  FMU  $@"; $(PY) $(FMUBUILD) --name $* --fmi 2 --out $@ $(PLATFORM_ARGS) --cflags "$(CFLAGS)" --fmi-headers "$(FMI_HEADERS)"
fmus/dist/fmi3/%.fmu: $(STAMP) $(ALL_C) $(FMUBUILD) fmus/%/variables.toml $(PLATFORM_STAMP)
	@echo "  FMU  $@"; $(PY) $(FMUBUILD) --name $* --fmi 3 --out $@ $(PLATFORM_ARGS) --cflags "$(CFLAGS)" --fmi-headers "$(FMI_HEADERS)"

# FMI 3 archives with scalar variables q[1], q[2], ... for importers without FMI 3 array support (README).
FMI3_SCALAR_FMUS := $(FMU_NAMES:%=fmus/dist/fmi3-scalar/%.fmu)
fmus-scalar: $(FMI3_SCALAR_FMUS)
fmus/dist/fmi3-scalar/%.fmu: $(STAMP) $(ALL_C) $(FMUBUILD) fmus/%/variables.toml $(PLATFORM_STAMP)
	@echo "  FMU  $@"; $(PY) $(FMUBUILD) --name $* --fmi 3 --fmi3-scalar --out $@ $(PLATFORM_ARGS) --cflags "$(CFLAGS)" --fmi-headers "$(FMI_HEADERS)"

# The FMI Cross-Check repository layout with our reference results (not committed: build/cross-check).
cross-check: fmus native
	$(PY) fmus/crosscheck.py --out build/cross-check

# The same FMUs built with AddressSanitizer + UBSan, exercised by tests/c/host/fmu_host.c.
asan-fmus: $(ASAN_FMUS)
build/asan/fmi2/%.fmu: $(STAMP) $(ALL_C) $(FMUBUILD) fmus/%/variables.toml
	@echo "  FMU  $@"; $(PY) $(FMUBUILD) --name $* --fmi 2 --out $@ --cc "$(CC)" --cflags "$(SANFLAGS)" --ldflags=-fsanitize=address,undefined --fmi-headers "$(FMI_HEADERS)"
build/asan/fmi3/%.fmu: $(STAMP) $(ALL_C) $(FMUBUILD) fmus/%/variables.toml
	@echo "  FMU  $@"; $(PY) $(FMUBUILD) --name $* --fmi 3 --out $@ --cc "$(CC)" --cflags "$(SANFLAGS)" --ldflags=-fsanitize=address,undefined --fmi-headers "$(FMI_HEADERS)"

# A plain C importer: loads an FMU binary with dlopen and drives it (sanitizer and valgrind runs, C floor benchmark).
host: build/host/fmu_host build/host/fmu_host_asan
build/host/fmu_host: tests/c/host/fmu_host.c tests/c/host/portable.h $(STAMP)
	@mkdir -p $(@D)
	$(CC) -std=c99 -O2 -g $(WARN) -I"$(FMI_HEADERS)" -o $@ $< -ldl -lm
build/host/fmu_host_asan: tests/c/host/fmu_host.c tests/c/host/portable.h $(STAMP)
	@mkdir -p $(@D)
	$(CC) -std=c99 -O1 -g $(WARN) -fsanitize=address,undefined -fno-omit-frame-pointer -I"$(FMI_HEADERS)" -o $@ $< -ldl -lm

# The plain C importers cross-compiled for the other FMU platforms: Windows (run under wine64) and ARM Linux
# (under qemu-aarch64 -L /usr/aarch64-linux-gnu) by tests/platforms/, against the archives' win64 / aarch64 binaries.
CROSS_HOSTS := build/cross/fmu_host.exe build/cross/c_loop.exe build/cross/fmu_host-aarch64 build/cross/c_loop-aarch64
cross-hosts: $(CROSS_HOSTS)
build/cross/%.exe: $(STAMP) tests/c/host/portable.h tests/c/host/fmu_host.c benchmarks/c_loop.c
	@mkdir -p $(@D)
	$(MINGW_CC) -std=c99 -O2 $(WARN) -D__USE_MINGW_ANSI_STDIO=1 -ffp-contract=off -I"$(FMI_HEADERS)" -Itests/c/host -o $@ $(filter %/$*.c,$^)
build/cross/%-aarch64: $(STAMP) tests/c/host/portable.h tests/c/host/fmu_host.c benchmarks/c_loop.c
	@mkdir -p $(@D)
	$(ARM_CC) -std=c99 -O2 $(WARN) -ffp-contract=off -I"$(FMI_HEADERS)" -Itests/c/host -o $@ $(filter %/$*.c,$^) -ldl -lm

# The orchestrator's native stepping loop (orchestrator/native.py loads it with ctypes).
NATIVE_LIB := build/native/libstepper.so
native: $(NATIVE_LIB)
$(NATIVE_LIB): orchestrator/native/stepper.c $(STAMP)
	@mkdir -p $(@D)
	$(CC) -std=c99 -O2 -fPIC $(WARN) -ffp-contract=off -fvisibility=hidden -shared -I"$(FMI_HEADERS)" -o $@ $<

# The plain C floor of the benchmark: the flex1 FMUs wired and stepped by a C program.
C_LOOP := build/bench/c_loop
c-loop: $(C_LOOP)
$(C_LOOP): benchmarks/c_loop.c tests/c/host/portable.h $(STAMP)
	@mkdir -p $(@D)
	$(CC) -std=c99 -O2 $(WARN) -ffp-contract=off -I"$(FMI_HEADERS)" -Itests/c/host -o $@ $< -ldl

# Unit tests of the pure numerics in src_c/ (no FMI): one binary per tests/c/test_*.c.
ctests: $(CTEST_BINS)
build/ctests/%: tests/c/%.c $(NUMERIC_SRC) $(shell find src_c tests/c -name '*.h')
	@mkdir -p $(@D)
	$(CC) -std=c99 -O1 -g $(WARN) -fsanitize=address,undefined -fno-omit-frame-pointer -Isrc_c -Itests/c -o $@ $< $(NUMERIC_SRC) -lm

run: fmus native
	$(VENV)/bin/orchestrator run scenarios/flex1.toml

test: system-deps fmus fmus-scalar asan-fmus ctests host cross-hosts native c-loop
	$(PY) -m pytest -q tests

bench: system-deps fmus native c-loop
	$(PY) benchmarks/run_all.py

clean:
	rm -rf build fmus/dist results
