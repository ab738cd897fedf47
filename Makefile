# vitrine — one Makefile for the whole tree (DESIGN §2).
#
#   make            build everything into build/ (binaries in build/bin/)
#   make test       build and run every test (ends with "N passed, N failed")
#   make unit       only the unit tests (what CI re-runs under SAN=address,undefined)
#   make bench      the benchmarks (long; never part of `make test`)
#   make demo       the main job (README)
#   make deps       install missing Debian packages (root) or print the command
#   make probes     fetch the CC0 light probes from npm into .cache/ (not in git)
#   make fuzz       libFuzzer harnesses (clang) in build-fuzz/, FUZZ_SECONDS each
#   make fuzz-ci    the same at 20 s each (CI); tests/fuzz/README.md
#
# Knobs: SAN=address,undefined (sanitizer build in build-san/), WERROR=1 (CI),
# V=1 (echo commands).
#
# Sources are found by convention so that a new module needs no Makefile edit:
#   every */*.c and */*.cpp under the source folders goes into build/libvitrine.a,
#   except NAME_main.c, which becomes build/bin/NAME;
#   tests/unit/test_*.c becomes build/tests/test_*, tests/integration/*.sh are scripts.

SRC_DIRS := lib drivers workers proto daemon render tests/sim

ifneq ($(SAN),)
BUILD ?= build-san
SANFLAGS := -fsanitize=$(SAN) -fno-omit-frame-pointer -fno-sanitize-recover=all
else
BUILD ?= build
SANFLAGS :=
endif

CC  ?= cc
CXX ?= c++
PKGS := jansson OpenEXR libpng libmodbus libusb-1.0 aravis-0.8 libsystemd lapacke \
        openblas umockdev-1.0 eigen3 libglog gflags

# Missing pkg-config modules trigger `make deps` once, before anything is built.
PKG_OK := $(shell pkg-config --exists $(PKGS) 2>/dev/null && echo yes)
ifneq ($(PKG_OK),yes)
ifeq ($(filter deps clean,$(MAKECMDGOALS)),)
$(info vitrine: some dependencies are missing; running etc/install-deps.sh)
DEPS_RC := $(shell sh etc/install-deps.sh >&2; echo $$?)
ifneq ($(DEPS_RC),0)
$(error missing Debian packages; see the command printed above)
endif
endif
endif

PKG_CFLAGS := $(shell pkg-config --cflags $(PKGS) 2>/dev/null)
PKG_LIBS   := $(shell pkg-config --libs $(PKGS) 2>/dev/null) -lceres -lz -lpthread -lm

WARN := -Wall -Wextra -Wshadow -Wstrict-prototypes -Wmissing-prototypes -Wvla \
        -Wformat=2 -Wpointer-arith -Wundef -Wno-unused-parameter -Wno-format-truncation
CXXWARN := -Wall -Wextra -Wshadow -Wformat=2 -Wno-unused-parameter
ifneq ($(SAN),)
# sanitizer instrumentation makes gcc's flow analysis report false "maybe uninitialized"
WARN += -Wno-maybe-uninitialized
CXXWARN += -Wno-maybe-uninitialized
endif
ifeq ($(WERROR),1)
WARN += -Werror
CXXWARN += -Werror
endif

OPT ?= -O2 -g
CPPFLAGS += -D_GNU_SOURCE -I. $(PKG_CFLAGS)
CFLAGS   += -std=c11 $(OPT) $(WARN) $(SANFLAGS) -MMD -MP
CXXFLAGS += -std=c++17 $(OPT) $(CXXWARN) $(SANFLAGS) -MMD -MP -Wno-deprecated-declarations
LDFLAGS  += $(SANFLAGS)

ifneq ($(V),1)
Q := @
endif

ALL_C    := $(foreach d,$(SRC_DIRS),$(wildcard $(d)/*.c))
ALL_CXX  := $(foreach d,$(SRC_DIRS),$(wildcard $(d)/*.cpp))
MAIN_C   := $(filter %_main.c,$(ALL_C))
LIB_C    := $(filter-out %_main.c,$(ALL_C))
LIB_OBJS := $(patsubst %.c,$(BUILD)/obj/%.o,$(LIB_C)) $(patsubst %.cpp,$(BUILD)/obj/%.o,$(ALL_CXX))
PROGRAMS := $(foreach m,$(MAIN_C),$(BUILD)/bin/$(patsubst %_main,%,$(basename $(notdir $(m)))))
UNIT_C   := $(wildcard tests/unit/test_*.c)
UNIT_BIN := $(patsubst tests/unit/%.c,$(BUILD)/tests/%,$(UNIT_C))
BENCH_C  := $(wildcard tests/bench/bench_*.c)
BENCH_BIN := $(patsubst tests/bench/%.c,$(BUILD)/bench/%,$(BENCH_C))
LIBA     := $(BUILD)/libvitrine.a

.SECONDARY:
.PHONY: all test unit integration bench demo deps probes clean checksymbols fuzz fuzz-ci fuzz-build \
        fuzz-check
all: $(PROGRAMS) $(UNIT_BIN) $(BENCH_BIN)

$(LIBA): $(LIB_OBJS)
	$(Q)rm -f $@ && ar rcs $@ $^

$(BUILD)/obj/%.o: %.c
	@mkdir -p $(dir $@)
	@$(if $(Q),echo "  CC   $<")
	$(Q)$(CC) $(CPPFLAGS) $(CFLAGS) -c $< -o $@

$(BUILD)/obj/%.o: %.cpp
	@mkdir -p $(dir $@)
	@$(if $(Q),echo "  CXX  $<")
	$(Q)$(CXX) $(CPPFLAGS) $(CXXFLAGS) -c $< -o $@

# Linked with the C++ driver because the Ceres/OpenCV shims are C++.
define program_rule
$(BUILD)/bin/$(patsubst %_main,%,$(basename $(notdir $(1)))): $(BUILD)/obj/$(1:.c=.o) $(LIBA)
	@mkdir -p $$(dir $$@)
	@$$(if $$(Q),echo "  LINK $$@")
	$$(Q)$$(CXX) $$(LDFLAGS) $$^ $$(PKG_LIBS) -o $$@
endef
$(foreach m,$(MAIN_C),$(eval $(call program_rule,$(m))))

$(BUILD)/tests/%: $(BUILD)/obj/tests/unit/%.o $(LIBA)
	@mkdir -p $(dir $@)
	@$(if $(Q),echo "  LINK $@")
	$(Q)$(CXX) $(LDFLAGS) $^ $(PKG_LIBS) -o $@

$(BUILD)/bench/%: $(BUILD)/obj/tests/bench/%.o $(LIBA)
	@mkdir -p $(dir $@)
	@$(if $(Q),echo "  LINK $@")
	$(Q)$(CXX) $(LDFLAGS) $^ $(PKG_LIBS) -o $@

# test and demo first install any missing Debian package of etc/debian-packages (as root)
test: all
	$(Q)sh etc/install-deps.sh
	$(Q)BUILD=$(BUILD) sh tests/run-tests.sh all

unit: $(UNIT_BIN)
	$(Q)BUILD=$(BUILD) sh tests/run-tests.sh unit

bench: all
	$(Q)BUILD=$(BUILD) sh tests/bench/run-bench.sh

demo: all
	$(Q)sh etc/install-deps.sh
	$(Q)BUILD=$(BUILD) sh tests/demo.sh

deps:
	$(Q)sh etc/install-deps.sh

probes:
	$(Q)sh tests/fetch-probes.sh

# Every exported symbol carries its module's prefix (STYLE.md); list offenders.
checksymbols: $(LIBA)
	$(Q)sh tests/checksymbols.sh $(LIBA)

# libFuzzer harnesses: tests/fuzz/fuzz_NAME.c -> build-fuzz/bin/fuzz_NAME, each run
# for FUZZ_SECONDS from tests/fuzz/corpus/NAME/. The library is compiled again with
# clang into build-fuzz/ (instrumented, fuzzer-no-link) so that coverage guides the
# fuzzer through our parsers; the system libraries (jansson, OpenEXR) are not.
FUZZ_BUILD := build-fuzz
FUZZ_SECONDS ?= 60
FUZZ_CC ?= clang
FUZZ_CXX ?= clang++
FUZZ_SAN := -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer
FUZZ_WARN := $(filter-out -Wno-format-truncation,$(WARN)) -Wno-unknown-warning-option
FUZZ_CFLAGS := -std=c11 -O1 -g $(FUZZ_WARN) $(FUZZ_SAN) -MMD -MP
FUZZ_CXXFLAGS := -std=c++17 -O1 -g $(filter-out -Werror,$(CXXWARN)) $(FUZZ_SAN) -MMD -MP \
                 -Wno-deprecated-declarations
FUZZ_C := $(wildcard tests/fuzz/fuzz_*.c)
FUZZ_BIN := $(patsubst tests/fuzz/%.c,$(FUZZ_BUILD)/bin/%,$(FUZZ_C))
FUZZ_LIBA := $(FUZZ_BUILD)/libvitrine.a
FUZZ_OBJS := $(patsubst %.c,$(FUZZ_BUILD)/obj/%.o,$(LIB_C)) \
             $(patsubst %.cpp,$(FUZZ_BUILD)/obj/%.o,$(ALL_CXX))
# clang without libclang-rt-14-dev compiles but cannot link -fsanitize=fuzzer: try both.
fuzz-check:
	@mkdir -p $(FUZZ_BUILD)
	@if ! command -v $(FUZZ_CC) >/dev/null 2>&1 || \
	    ! echo 'int LLVMFuzzerTestOneInput(const char *d, unsigned long n) { return 0; }' | \
	      $(FUZZ_CC) -fsanitize=fuzzer,address,undefined -x c - -o $(FUZZ_BUILD)/.check 2>/dev/null; then \
		echo "vitrine: make fuzz needs clang with libFuzzer: '$(FUZZ_CC) -fsanitize=fuzzer' does not work here" >&2; \
		echo "vitrine: install the Debian packages clang and libclang-rt-14-dev (etc/debian-packages; make deps)" >&2; \
		exit 1; \
	fi

fuzz-build: fuzz-check
	$(Q)$(MAKE) --no-print-directory $(FUZZ_BIN)

fuzz: fuzz-build
	$(Q)FUZZ_BUILD=$(FUZZ_BUILD) sh tests/fuzz/run-fuzz.sh $(FUZZ_SECONDS) $(FUZZ)

fuzz-ci: fuzz-build
	$(Q)FUZZ_BUILD=$(FUZZ_BUILD) sh tests/fuzz/run-fuzz.sh 20 $(FUZZ)

$(FUZZ_LIBA): $(FUZZ_OBJS)
	$(Q)rm -f $@ && ar rcs $@ $^

$(FUZZ_BUILD)/obj/%.o: %.c
	@mkdir -p $(dir $@)
	@$(if $(Q),echo "  CLANG $<")
	$(Q)$(FUZZ_CC) $(CPPFLAGS) $(FUZZ_CFLAGS) -fsanitize=fuzzer-no-link -c $< -o $@

$(FUZZ_BUILD)/obj/%.o: %.cpp
	@mkdir -p $(dir $@)
	@$(if $(Q),echo "  CLANG++ $<")
	$(Q)$(FUZZ_CXX) $(CPPFLAGS) $(FUZZ_CXXFLAGS) -fsanitize=fuzzer-no-link -c $< -o $@

$(FUZZ_BUILD)/bin/%: $(FUZZ_BUILD)/obj/tests/fuzz/%.o $(FUZZ_LIBA)
	@mkdir -p $(dir $@)
	@$(if $(Q),echo "  LINK $@")
	$(Q)$(FUZZ_CXX) -fsanitize=fuzzer $(FUZZ_SAN) $^ $(PKG_LIBS) -o $@

clean:
	rm -rf build build-san build-fuzz

-include $(shell find $(BUILD)/obj -name '*.d' 2>/dev/null)
-include $(shell find $(FUZZ_BUILD)/obj -name '*.d' 2>/dev/null)
