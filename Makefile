# vitrine — one Makefile for the whole tree (DESIGN §2).
#
#   make            build everything into build/ (binaries in build/bin/)
#   make test       build and run every test (ends with "N passed, N failed")
#   make unit       only the unit tests (what CI re-runs under SAN=address,undefined)
#   make bench      the benchmarks (long; never part of `make test`)
#   make demo       the main job (README)
#   make deps       install missing Debian packages (root) or print the command
#   make probes     fetch the CC0 light probes from npm into .cache/ (not in git)
#   make install    programs, config, plans, systemd unit, sysusers.d/tmpfiles.d
#                   entries and docs under DESTDIR + PREFIX (default /usr/local)
#   make fuzz       libFuzzer harnesses (clang) in build-fuzz/, FUZZ_SECONDS each
#                   (FUZZ_CLOCK=cpu: FUZZ_SECONDS of CPU time each)
#   make fuzz-ci    the same at 20 s each (CI); tests/fuzz/README.md
#
# Knobs: SAN=address,undefined (sanitizer build in build-san/), WERROR=1 (CI),
# V=1 (echo commands).
#
# Sources are found by convention so that a new module needs no Makefile edit:
#   every */*.c and */*.cpp under the product folders goes into build/libvitrine.a,
#   except NAME_main.c, which becomes build/bin/NAME;
#   the simulator (tests/sim/*.c, with its g_poll interposer) goes into its own
#   build/libvtsim.a, which only its programs (scansim, simclient), the
#   unit tests and the benchmarks link: nothing shipped can link it;
#   tests/unit/test_*.c becomes build/tests/test_*, tests/integration/*.sh are scripts.

SRC_DIRS := lib drivers workers proto daemon render
SIM_DIR  := tests/sim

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
PKG_OK := $(shell pkg-config --exists $(PKGS) opencv4 2>/dev/null && echo yes)
ifneq ($(PKG_OK),yes)
ifeq ($(filter deps clean,$(MAKECMDGOALS)),)
$(info vitrine: some dependencies are missing; running etc/install-deps.sh)
DEPS_RC := $(shell sh etc/install-deps.sh >&2; echo $$?)
ifneq ($(DEPS_RC),0)
$(error missing Debian packages; see the command printed above)
endif
endif
endif

# OpenCV (calibration, workers/calib_*.cpp): only the modules we call, not all of opencv4.pc
OPENCV_LIBS := -lopencv_aruco -lopencv_calib3d -lopencv_imgproc -lopencv_core
PKG_CFLAGS := $(shell pkg-config --cflags $(PKGS) 2>/dev/null) $(shell pkg-config --cflags opencv4 2>/dev/null)
PKG_LIBS   := $(shell pkg-config --libs $(PKGS) 2>/dev/null) $(OPENCV_LIBS) -lceres -lz -lpthread -lm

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
SIM_ALL_C := $(wildcard $(SIM_DIR)/*.c)
SIM_MAIN_C := $(filter %_main.c,$(SIM_ALL_C))
SIM_OBJS := $(patsubst %.c,$(BUILD)/obj/%.o,$(filter-out %_main.c,$(SIM_ALL_C)))
PROGRAMS := $(foreach m,$(MAIN_C) $(SIM_MAIN_C),$(BUILD)/bin/$(patsubst %_main,%,$(basename $(notdir $(m)))))
UNIT_C   := $(wildcard tests/unit/test_*.c)
UNIT_BIN := $(patsubst tests/unit/%.c,$(BUILD)/tests/%,$(UNIT_C))
BENCH_C  := $(wildcard tests/bench/bench_*.c)
BENCH_BIN := $(patsubst tests/bench/%.c,$(BUILD)/bench/%,$(BENCH_C))
LIBA     := $(BUILD)/libvitrine.a
LIBSIM   := $(BUILD)/libvtsim.a

.SECONDARY:
.PHONY: all test unit integration bench demo deps probes clean checksymbols install fuzz fuzz-ci \
        fuzz-build fuzz-check
# The power-cut tracer and its restore tool (tests/powercut/powercut.h): test tools only.
POWERCUT := $(BUILD)/lib/libvtpowercut.so $(BUILD)/tests/powercut_restore

all: $(PROGRAMS) $(UNIT_BIN) $(BENCH_BIN) $(POWERCUT)

# The archives also depend on this Makefile, which says what goes in each.
$(LIBA): $(LIB_OBJS) Makefile
	$(Q)rm -f $@ && ar rcs $@ $(filter %.o,$^)

$(LIBSIM): $(SIM_OBJS) Makefile
	$(Q)rm -f $@ && ar rcs $@ $(filter %.o,$^)

# The renderer (render/) at -O3 where OPT holds -O2: its per-pixel loops
# unrolled and vectorised, the same arithmetic (no fast-math; bench_frame
# --compare: largest pixel difference 0), fewer instructions a frame (11 %,
# callgrind of bench_frame on the demo scan). An OPT given to make is used as given.
$(BUILD)/obj/render/%.o: OPT := $(subst -O2,-O3,$(OPT))

$(BUILD)/obj/%.o: %.c
	@mkdir -p $(dir $@)
	@$(if $(Q),echo "  CC   $<")
	$(Q)$(CC) $(CPPFLAGS) $(CFLAGS) -c $< -o $@

$(BUILD)/obj/%.o: %.cpp
	@mkdir -p $(dir $@)
	@$(if $(Q),echo "  CXX  $<")
	$(Q)$(CXX) $(CPPFLAGS) $(CXXFLAGS) -c $< -o $@

# Linked with the C++ driver because the Ceres/OpenCV shims are C++.
# program_rule(main source, libraries): the product's programs link $(LIBA)
# alone, the simulator's $(LIBSIM) before it.
define program_rule
$(BUILD)/bin/$(patsubst %_main,%,$(basename $(notdir $(1)))): $(BUILD)/obj/$(1:.c=.o) $(2)
	@mkdir -p $$(dir $$@)
	@$$(if $$(Q),echo "  LINK $$@")
	$$(Q)$$(CXX) $$(LDFLAGS) $$^ $$(PKG_LIBS) -o $$@
endef
$(foreach m,$(MAIN_C),$(eval $(call program_rule,$(m),$(LIBA))))
$(foreach m,$(SIM_MAIN_C),$(eval $(call program_rule,$(m),$(LIBSIM) $(LIBA))))

$(BUILD)/tests/%: $(BUILD)/obj/tests/unit/%.o $(LIBSIM) $(LIBA)
	@mkdir -p $(dir $@)
	@$(if $(Q),echo "  LINK $@")
	$(Q)$(CXX) $(LDFLAGS) $^ $(PKG_LIBS) -o $@

$(BUILD)/lib/libvtpowercut.so: tests/powercut/powercut.c tests/powercut/powercut.h
	@mkdir -p $(dir $@)
	@$(if $(Q),echo "  LINK $@")
	$(Q)$(CC) $(CPPFLAGS) $(CFLAGS) -fPIC -shared $< -o $@ -ldl -lpthread

$(BUILD)/tests/powercut_restore: tests/powercut/powercut_restore.c
	@mkdir -p $(dir $@)
	@$(if $(Q),echo "  LINK $@")
	$(Q)$(CC) $(CPPFLAGS) $(CFLAGS) $(LDFLAGS) $< -o $@

# bench_render's parts (tests/bench/render/*.c: not bench_*.c, which would each be a binary)
BENCH_RENDER_OBJS := $(patsubst %.c,$(BUILD)/obj/%.o,$(wildcard tests/bench/render/*.c))
$(BUILD)/bench/bench_render: $(BUILD)/obj/tests/bench/bench_render.o $(BENCH_RENDER_OBJS) $(LIBSIM) $(LIBA)
	@mkdir -p $(dir $@)
	@$(if $(Q),echo "  LINK $@")
	$(Q)$(CXX) $(LDFLAGS) $^ $(PKG_LIBS) -o $@

$(BUILD)/bench/%: $(BUILD)/obj/tests/bench/%.o $(LIBSIM) $(LIBA)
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
checksymbols: $(LIBA) $(LIBSIM)
	$(Q)sh tests/checksymbols.sh $(LIBA) && sh tests/checksymbols.sh $(LIBSIM)

# What a lab installs: the daemon and its tools (never the simulator), the
# example config and plans, the confined unit (etc/scannerd.service) with
# this install's paths, and the vitrine user and spool (sysusers.d, tmpfiles.d).
PREFIX      ?= /usr/local
BINDIR      ?= $(PREFIX)/bin
SYSCONFDIR  ?= /etc
UNITDIR     ?= $(PREFIX)/lib/systemd/system
SYSUSERSDIR ?= $(PREFIX)/lib/sysusers.d
TMPFILESDIR ?= $(PREFIX)/lib/tmpfiles.d
DOCDIR      ?= $(PREFIX)/share/doc/vitrine
INSTALL_PROGRAMS := scannerd scanctl scanfit scanrender scanpool

install: $(addprefix $(BUILD)/bin/,$(INSTALL_PROGRAMS))
	install -d $(DESTDIR)$(BINDIR) $(DESTDIR)$(SYSCONFDIR)/vitrine/plans $(DESTDIR)$(UNITDIR) \
	    $(DESTDIR)$(SYSUSERSDIR) $(DESTDIR)$(TMPFILESDIR) $(DESTDIR)$(DOCDIR)/examples
	install -m 0755 $^ $(DESTDIR)$(BINDIR)/
	install -m 0644 etc/scannerd.conf $(DESTDIR)$(SYSCONFDIR)/vitrine/scannerd.conf
	install -m 0644 etc/plans/*.json $(DESTDIR)$(SYSCONFDIR)/vitrine/plans/
	sed -e 's|/usr/bin/|$(BINDIR)/|g' -e 's|/etc/vitrine/|$(SYSCONFDIR)/vitrine/|g' \
	    -e 's|/usr/share/doc/vitrine/|$(DOCDIR)/|g' etc/scannerd.service \
	    > $(DESTDIR)$(UNITDIR)/scannerd.service
	chmod 0644 $(DESTDIR)$(UNITDIR)/scannerd.service
	install -m 0644 etc/vitrine.sysusers $(DESTDIR)$(SYSUSERSDIR)/vitrine.conf
	install -m 0644 etc/vitrine.tmpfiles $(DESTDIR)$(TMPFILESDIR)/vitrine.conf
	install -m 0644 README.md proto/schema.md $(DESTDIR)$(DOCDIR)/
	install -m 0644 etc/rig-sim.json $(DESTDIR)$(DOCDIR)/examples/
	install -m 0644 etc/slurm/fit.sbatch etc/slurm/orbit.sbatch $(DESTDIR)$(DOCDIR)/examples/

# libFuzzer harnesses: tests/fuzz/fuzz_NAME.c -> build-fuzz/bin/fuzz_NAME, each run
# for FUZZ_SECONDS from tests/fuzz/corpus/NAME/. The library is compiled again with
# clang into build-fuzz/ (instrumented, fuzzer-no-link) so that coverage guides the
# fuzzer through our parsers; the system libraries (jansson, OpenEXR) are not.
FUZZ_BUILD := build-fuzz
FUZZ_SECONDS ?= 60
FUZZ_CLOCK ?= wall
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
# the simulator's own library (transport.bin's reader lives there)
FUZZ_LIBSIM := $(FUZZ_BUILD)/libvtsim.a
FUZZ_SIM_OBJS := $(patsubst %.c,$(FUZZ_BUILD)/obj/%.o,$(filter-out %_main.c,$(SIM_ALL_C)))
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
	$(Q)FUZZ_BUILD=$(FUZZ_BUILD) FUZZ_CLOCK=$(FUZZ_CLOCK) sh tests/fuzz/run-fuzz.sh $(FUZZ_SECONDS) $(FUZZ)

fuzz-ci: fuzz-build
	$(Q)FUZZ_BUILD=$(FUZZ_BUILD) sh tests/fuzz/run-fuzz.sh 20 $(FUZZ)

$(FUZZ_LIBA): $(FUZZ_OBJS)
	$(Q)rm -f $@ && ar rcs $@ $^

$(FUZZ_LIBSIM): $(FUZZ_SIM_OBJS)
	$(Q)rm -f $@ && ar rcs $@ $^

$(FUZZ_BUILD)/obj/%.o: %.c
	@mkdir -p $(dir $@)
	@$(if $(Q),echo "  CLANG $<")
	$(Q)$(FUZZ_CC) $(CPPFLAGS) $(FUZZ_CFLAGS) -fsanitize=fuzzer-no-link -c $< -o $@

$(FUZZ_BUILD)/obj/%.o: %.cpp
	@mkdir -p $(dir $@)
	@$(if $(Q),echo "  CLANG++ $<")
	$(Q)$(FUZZ_CXX) $(CPPFLAGS) $(FUZZ_CXXFLAGS) -fsanitize=fuzzer-no-link -c $< -o $@

$(FUZZ_BUILD)/bin/%: $(FUZZ_BUILD)/obj/tests/fuzz/%.o $(FUZZ_LIBSIM) $(FUZZ_LIBA)
	@mkdir -p $(dir $@)
	@$(if $(Q),echo "  LINK $@")
	$(Q)$(FUZZ_CXX) -fsanitize=fuzzer $(FUZZ_SAN) $^ $(PKG_LIBS) -o $@

clean:
	rm -rf build build-san build-fuzz

-include $(shell find $(BUILD)/obj -name '*.d' 2>/dev/null)
-include $(shell find $(FUZZ_BUILD)/obj -name '*.d' 2>/dev/null)
