# tailbeat: a plain Makefile (in the spirit of Lua's).
#   make            core library build/libtailbeat.a (model, orbits, analysis,
#                   I/O: SUNDIALS, GSL, libm), video library build/libtailbeat-video.a
#                   and its loadable form build/lib/tailbeat/libtailbeat-video.so
#                   (OpenCV, FFmpeg), binary build/tailbeat (the core; the video
#                   library is loaded on demand), build/tailbeat.pc, tailbeat-video.pc
#   make test       deps check, full test suite, the suite again under SAN=1, fuzz smoke
#   make bench      benchmark figures, written to docs/benchmarks.md
#   make demo       deps, build, whole pipeline on sample-data/, report
#   make DEBUG=1    -O0 -g        make SAN=1   address + undefined sanitizers
#   make echo       print the flags

PREFIX ?= /usr/local
CC     ?= cc
CXX    ?= c++

ifeq ($(SAN),1)
  BUILD ?= build/san
else ifeq ($(DEBUG),1)
  BUILD ?= build/debug
else
  BUILD ?= build
endif

# --- warnings ---------------------------------------------------------------
WARN    = -Wall -Wextra -Wshadow -Wmissing-prototypes -Wstrict-prototypes \
          -Wpointer-arith -Wformat=2 -Wno-unused-parameter
CXXWARN = -Wall -Wextra -Wshadow -Wno-unused-parameter

# --- optimisation, debugging, sanitizers -------------------------------------
ifeq ($(DEBUG),1)
  OPT = -O0 -g
else
  OPT = -O2 -g
endif
ifeq ($(SAN),1)
  OPT += -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined
  SANLD = -fsanitize=address,undefined
endif

# --- dependencies (Debian packages; see scripts/deps.sh) --------------------
# The core (libtailbeat) needs SUNDIALS, GSL and libm only; the video library
# OpenCV's core, imgproc, video and calib3d and FFmpeg's libraries (which also
# write the H.264 videos and PNG images, so OpenCV's heavy videoio and
# imgcodecs modules are not linked).
AV_PKGS    = libavformat libavcodec libavutil libswscale
PKG_CFLAGS := $(shell pkg-config --cflags gsl 2>/dev/null)
CV_CFLAGS  := $(shell pkg-config --cflags opencv4 $(AV_PKGS) 2>/dev/null)
CV_LIBS    := $(shell pkg-config --libs opencv4 2>/dev/null | tr ' ' '\n' | \
                grep -E 'opencv_(core|imgproc|video|calib3d)$$' | tr '\n' ' ')
AV_LIBS    := $(shell pkg-config --libs $(AV_PKGS) 2>/dev/null || echo -lavformat -lavcodec -lavutil -lswscale)
GSL_LIBS   := $(shell pkg-config --libs gsl 2>/dev/null || echo -lgsl -lgslcblas)
SUN_LIBS   = -lsundials_cvodes -lsundials_arkode -lsundials_nvecserial \
             $(shell test -e /usr/lib/x86_64-linux-gnu/libsundials_core.so && echo -lsundials_core)
# Another SUNDIALS: make SUN_CPPFLAGS=-I... SUN_LIBS="-L... -lsundials_cvodes -lsundials_arkode
# -lsundials_nvecserial -lsundials_core" (scripts/check-sundials7.sh does so).
SUN_CPPFLAGS =
CORE_LIBS  = $(SUN_LIBS) $(GSL_LIBS) -lm
VIDEO_LIBS = $(CV_LIBS) $(AV_LIBS) -lstdc++ -lpthread
LIBS       = $(CORE_LIBS) -lpthread
# The tests and the bench link OpenCV too, whose LAPACK brings the system's
# libblas, which exports CBLAS: loaded first, it takes GSL's BLAS calls (the
# binding follows the load order), so the discovery fits in those programs
# round differently from the CLI's, which uses libgslcblas (on the real
# Tan-lab trials, a held-out 9.1 mm where the CLI gives 4.6). GSL's own CBLAS
# ahead of the video libraries keeps them alike.
GSL_FIRST  = -Wl,--push-state,--no-as-needed $(GSL_LIBS) -Wl,--pop-state

# -fPIC: the loadable video library holds a copy of the core objects it uses.
CPPFLAGS = -Iinclude -Isrc -Ivideo-tools -Ianalysis -Ianalysis/discovery $(SUN_CPPFLAGS) -D_DEFAULT_SOURCE -D_POSIX_C_SOURCE=200809L
CFLAGS   = -std=c11 $(WARN) $(OPT) -ffp-contract=off -fPIC -fno-semantic-interposition -MMD -MP $(PKG_CFLAGS)
CXXFLAGS = -std=c++17 $(CXXWARN) $(OPT) -ffp-contract=off -fPIC -fno-semantic-interposition -MMD -MP $(CV_CFLAGS)
LDFLAGS  = $(SANLD)

CORE_C   = $(wildcard src/*.c analysis/*.c analysis/discovery/*.c)
VIDEO_C  = $(wildcard video-tools/*.c)
VIDEO_CXX = $(wildcard video-tools/*.cpp)
CLI_C    = $(wildcard cli/*.c)
TEST_C   = $(wildcard tests/test_*.c)

CORE_OBJ  = $(CORE_C:%.c=$(BUILD)/obj/%.o)
VIDEO_OBJ = $(VIDEO_C:%.c=$(BUILD)/obj/%.o) $(VIDEO_CXX:%.cpp=$(BUILD)/obj/%.o)
CLI_OBJ   = $(CLI_C:%.c=$(BUILD)/obj/%.o)

LIB     = $(BUILD)/libtailbeat.a
VLIB    = $(BUILD)/libtailbeat-video.a
VPLUGIN = $(BUILD)/lib/tailbeat/libtailbeat-video.so
PCS     = $(BUILD)/tailbeat.pc $(BUILD)/tailbeat-video.pc
BIN  = $(BUILD)/tailbeat
TESTBIN = $(BUILD)/tailbeat-tests
BENCHBIN = $(BUILD)/tailbeat-bench
SCORECARD_GEN = $(BUILD)/scorecard/scorecard_gen

.PHONY: scorecard check-real check-invariance check-invariance-all all test test-build test-san test-fast bench demo deps install clean echo fuzz fuzz-smoke

all: $(LIB) $(VLIB) $(VPLUGIN) $(BIN) $(PCS)

$(BUILD)/obj/%.o: %.c
	@mkdir -p $(dir $@)
	$(CC) $(CPPFLAGS) $(CFLAGS) -c $< -o $@

$(BUILD)/obj/%.o: %.cpp
	@mkdir -p $(dir $@)
	$(CXX) $(CPPFLAGS) $(CXXFLAGS) -c $< -o $@

# Where the loader looks last (src/video_lib.h): the installed plugin.
$(BUILD)/obj/src/video_lib.o: CPPFLAGS += -DTB_VIDEO_LIBDIR='"$(PREFIX)/lib/tailbeat"'

$(LIB): $(CORE_OBJ)
	@mkdir -p $(dir $@)
	rm -f $@ && ar rcs $@ $^

$(VLIB): $(VIDEO_OBJ)
	@mkdir -p $(dir $@)
	rm -f $@ && ar rcs $@ $^

# The loadable video library: every video object, the core objects they use
# (a private copy: only tb_video_lib_entry is exported) and their libraries.
$(VPLUGIN): $(VIDEO_OBJ) $(LIB) scripts/tailbeat-video.map
	@mkdir -p $(dir $@)
	$(CXX) -shared $(LDFLAGS) -Wl,--no-undefined -Wl,--version-script=scripts/tailbeat-video.map \
	  -o $@ $(VIDEO_OBJ) $(LIB) $(VIDEO_LIBS) $(CORE_LIBS)

$(BIN): $(CLI_OBJ) $(LIB)
	$(CC) $(LDFLAGS) -o $@ $(CLI_OBJ) $(LIB) $(LIBS)

# pkg-config files; these two describe the build tree, `make install` writes
# the installed ones.
$(BUILD)/%.pc: scripts/%.pc.in Makefile
	@mkdir -p $(dir $@)
	sed -e 's|@LIBDIR@|$(abspath $(BUILD))|' -e 's|@INCLUDEDIR@|$(abspath include)|' \
	  -e 's|@CORE_LIBS@|$(CORE_LIBS) -lpthread|' -e 's|@VIDEO_LIBS@|$(VIDEO_LIBS)|' $< > $@

# The test runner is one translation unit that includes every tests/test_*.c,
# with a table of their `static int test_xxx(void)` functions generated here.
$(BUILD)/tests_main.c: $(TEST_C) tests/harness.h tests/runner.inc Makefile
	@mkdir -p $(dir $@)
	@{ echo '/* generated by the Makefile: do not edit */'; \
	   echo '#include "harness.h"'; \
	   for f in $(TEST_C); do echo "#include \"../$$f\""; done; \
	   echo 'static const tb_test TESTS[] = {'; \
	   grep -ho '^static int test_[A-Za-z0-9_]*(void)' $(TEST_C) | \
	     sed 's/^static int test_\([A-Za-z0-9_]*\)(void)/  {"\1", test_\1},/'; \
	   echo '};'; \
	   echo '#include "runner.inc"'; } > $@

$(BUILD)/tests_main.o: $(BUILD)/tests_main.c
	$(CC) $(CPPFLAGS) -Itests -I$(BUILD)/.. $(CFLAGS) -Wno-missing-prototypes -c $< -o $@

# The runner links both libraries; batch in it loads the video library as the binary does.
$(TESTBIN): $(BUILD)/tests_main.o $(VLIB) $(LIB) $(BIN) $(VPLUGIN) $(PCS) $(SCORECARD_GEN)
	$(CC) $(LDFLAGS) -o $@ $(BUILD)/tests_main.o $(VLIB) $(LIB) $(GSL_FIRST) $(VIDEO_LIBS) $(LIBS)

# The benchmark is one translation unit too: every tests/bench_*.c defines
# `void bench_xxx(void)` functions, run in file order (TB_BENCH_ONLY=A,B runs
# only those whose name contains one of A, B: a short check of the page writer).
BENCH_C = $(wildcard tests/bench_*.c)
$(BUILD)/bench_main.c: $(BENCH_C) Makefile
	@mkdir -p $(dir $@)
	@{ echo '/* generated by the Makefile: do not edit */'; \
	   echo '#include <stdio.h>'; echo '#include <stdlib.h>'; echo '#include <string.h>'; \
	   for f in $(BENCH_C); do echo "#include \"../$$f\""; done; \
	   echo 'static int selected(const char *name) {'; \
	   echo '  const char *only = getenv("TB_BENCH_ONLY"); char buf[256], *tok, *save;'; \
	   echo '  if (!only || !*only) return 1;'; \
	   echo '  snprintf(buf, sizeof buf, "%s", only);'; \
	   echo '  for (tok = strtok_r(buf, ",", &save); tok; tok = strtok_r(NULL, ",", &save))'; \
	   echo '    if (*tok && strstr(name, tok)) return 1;'; \
	   echo '  return 0;'; echo '}'; \
	   echo 'int main(void) {'; \
	   grep -ho '^void bench_[A-Za-z0-9_]*(void)' $(BENCH_C) | \
	     sed 's/^void \(bench_[A-Za-z0-9_]*\)(void)/  if (selected("\1")) \1();/'; \
	   echo '  return 0;'; echo '}'; } > $@

# The benchmark links both libraries, with the bridge built once more with
# OpenCV's own video reader (TB_CV_VIDEOIO) for the decoding comparison.
BENCH_VIDEO_OBJ = $(filter-out %/cv_bridge.o,$(VIDEO_OBJ)) $(BUILD)/obj/video-tools/cv_bridge_videoio.o
$(BUILD)/obj/video-tools/cv_bridge_videoio.o: video-tools/cv_bridge.cpp
	@mkdir -p $(dir $@)
	$(CXX) $(CPPFLAGS) -DTB_CV_VIDEOIO $(CXXFLAGS) -c $< -o $@
$(BENCHBIN): $(BUILD)/bench_main.c $(BENCH_VIDEO_OBJ) $(LIB) $(BIN) $(VPLUGIN)
	$(CC) $(CPPFLAGS) -Itests $(CFLAGS) -Wno-missing-prototypes $(LDFLAGS) -o $@ $(BUILD)/bench_main.c \
	  $(BENCH_VIDEO_OBJ) $(LIB) $(GSL_FIRST) $(VIDEO_LIBS) -lopencv_videoio $(LIBS)

# The real-robot discoveries (36 trials with the tail depth fitted; 72
# trials with no flags; the halves; the invariance of a half's answer):
# too long for `make test`.
check-real: all $(TESTBIN)
	TB_REAL_FULL=1 TB_BIN=$(abspath $(BIN)) $(TESTBIN) real_tanlab realrobot_tanlab invariance_tanlab

# The invariance check alone: whether the real half's answer moves with
# threads, a 1e-9 change of the data or the candidates' order (about 4 min).
check-invariance: all $(TESTBIN)
	TB_REAL_FULL=1 TB_BIN=$(abspath $(BIN)) $(TESTBIN) invariance_tanlab_half

# The same on all 72 trials (about 20 min; docs/real-robot.md says where it
# stands).
check-invariance-all: all $(TESTBIN)
	TB_REAL_FULL=1 TB_BIN=$(abspath $(BIN)) $(TESTBIN) tanlab_whole_set_invariance

# Discovery's scorecard (tests/scorecard): 40 synthetic campaigns from an
# independent generator (GSL and libm, nothing of tailbeat), about 10 min on 2
# cores; the table goes to stdout and docs/discovery.md.
$(SCORECARD_GEN): tests/scorecard/scorecard_gen.c
	@mkdir -p $(dir $@)
	$(CC) -std=c11 $(WARN) -O2 -ffp-contract=off -D_POSIX_C_SOURCE=200809L $(PKG_CFLAGS) $(SANLD) -o $@ $< $(GSL_LIBS) -lm
scorecard: all $(SCORECARD_GEN)
	TB_BIN=$(abspath $(BIN)) SCORECARD_GEN=$(abspath $(SCORECARD_GEN)) sh tests/scorecard/run.sh

deps:
	@sh scripts/deps.sh

# Full suite, then the whole suite again under the sanitizers, then a short
# fuzz run of every reader. The builds use every core, and so do the suites:
# a test per core, each in its own process (TEST_JOBS=1 runs them one by one,
# in this process).
NPROC := $(shell nproc 2>/dev/null || echo 2)
TEST_JOBS ?= $(NPROC)
test: deps
	$(MAKE) --no-print-directory -j$(NPROC) all $(TESTBIN)
	TB_BIN=$(abspath $(BIN)) $(TESTBIN) -j$(TEST_JOBS)
	$(MAKE) --no-print-directory -j$(NPROC) SAN=1 test-build
	$(MAKE) --no-print-directory SAN=1 test-san
	$(MAKE) --no-print-directory -j$(NPROC) $(FUZZ_TARGETS)
	$(MAKE) --no-print-directory -j$(NPROC) fuzz-smoke

SAN_ENV = ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1 TB_SAN=1

test-build: all $(TESTBIN)

test-san: all $(TESTBIN)
	$(SAN_ENV) TB_BIN=$(abspath $(BIN)) $(TESTBIN) -j$(TEST_JOBS)

# The quick subset (no slow_ tests), e.g. `make SAN=1 test-fast` while developing.
test-fast: all $(TESTBIN)
	$(if $(filter 1,$(SAN)),$(SAN_ENV)) TB_BIN=$(abspath $(BIN)) $(TESTBIN) -j$(TEST_JOBS) --fast

# The targets that start with `deps` build through a recursive make: this
# make computed the pkg-config flags when it read the Makefile, before `deps`
# installed anything, so on a fresh machine they are empty; the sub-make reads
# them again after the install.
# make bench prints its figures and writes them, with the machine, the date
# and the commit, to docs/benchmarks.md (scripts/bench-doc.sh), replacing it.
bench: deps
	$(MAKE) --no-print-directory -j$(NPROC) all $(BENCHBIN)
	{ TB_BIN=$(abspath $(BIN)) stdbuf -oL $(BENCHBIN); echo $$? > $(BUILD)/bench.rc; } | tee $(BUILD)/bench.txt
	test "$$(cat $(BUILD)/bench.rc)" = 0
	sh scripts/bench-doc.sh $(BUILD)/bench.txt docs/benchmarks.md

demo: deps
	$(MAKE) --no-print-directory -j$(NPROC) all
	sh scripts/demo.sh $(abspath $(BIN))

# libFuzzer targets for the INI, CSV, manifest and summary readers. Only the
# reader sources are instrumented; each target has its own seed corpus.
FUZZ_DIR = build/fuzz
FUZZ_SRC = src/csv.c src/traj.c src/robot.c src/ini.c src/status.c src/outfile.c src/model.c analysis/campaign.c
FUZZ_TARGETS = $(patsubst tests/fuzz/fuzz_%.c,$(FUZZ_DIR)/fuzz_%,$(wildcard tests/fuzz/fuzz_*.c))
$(FUZZ_DIR)/fuzz_%: tests/fuzz/fuzz_%.c $(FUZZ_SRC) $(wildcard src/*.h include/tailbeat/*.h)
	@mkdir -p $(dir $@)
	clang $(CPPFLAGS) -std=c11 -g -O1 -fsanitize=fuzzer,address,undefined -o $@ $< $(FUZZ_SRC) -lm
fuzz: $(FUZZ_TARGETS)
	@for f in $(FUZZ_TARGETS); do n=$$(basename $$f | sed 's/^fuzz_//'); echo "fuzz: $$f (60 s)"; \
	  mkdir -p $$f.corpus; $$f -max_total_time=60 $$f.corpus tests/fuzz/corpus/$$n || exit 1; done
# 5 s of each reader, as many at once as make's -j allows (make test: one per core).
FUZZ_SMOKE = $(FUZZ_TARGETS:%=%.smoke)
fuzz-smoke: $(FUZZ_SMOKE)
$(FUZZ_SMOKE): $(FUZZ_DIR)/%.smoke: $(FUZZ_DIR)/%
	@echo "fuzz smoke: $< (5 s)"; mkdir -p $<.corpus; \
	  $< -max_total_time=5 $<.corpus tests/fuzz/corpus/$(*:fuzz_%=%) >$<.log 2>&1 || { tail -40 $<.log; exit 1; }
.PHONY: $(FUZZ_SMOKE)

install: all
	install -d $(DESTDIR)$(PREFIX)/bin $(DESTDIR)$(PREFIX)/lib/tailbeat $(DESTDIR)$(PREFIX)/include/tailbeat \
	  $(DESTDIR)$(PREFIX)/lib/pkgconfig
	install -m 755 $(BIN) $(DESTDIR)$(PREFIX)/bin/tailbeat
	install -m 644 $(LIB) $(VLIB) $(DESTDIR)$(PREFIX)/lib/
	install -m 755 $(VPLUGIN) $(DESTDIR)$(PREFIX)/lib/tailbeat/
	install -m 644 include/tailbeat/*.h $(DESTDIR)$(PREFIX)/include/tailbeat/
	for p in tailbeat tailbeat-video; do \
	  sed -e 's|@LIBDIR@|$(PREFIX)/lib|' -e 's|@INCLUDEDIR@|$(PREFIX)/include|' \
	    -e 's|@CORE_LIBS@|$(CORE_LIBS) -lpthread|' -e 's|@VIDEO_LIBS@|$(VIDEO_LIBS)|' scripts/$$p.pc.in \
	    > $(DESTDIR)$(PREFIX)/lib/pkgconfig/$$p.pc || exit 1; done

# The set-up proof: make demo, then make test, in a fresh minimal Debian root
# (as root; ~25 min; not part of make test). See scripts/fresh-check.sh.
.PHONY: fresh-check
fresh-check:
	bash scripts/fresh-check.sh

clean:
	rm -rf build

echo:
	@echo "CC       = $(CC)"
	@echo "CXX      = $(CXX)"
	@echo "CPPFLAGS = $(CPPFLAGS)"
	@echo "CFLAGS   = $(CFLAGS)"
	@echo "CXXFLAGS = $(CXXFLAGS)"
	@echo "LDFLAGS  = $(LDFLAGS)"
	@echo "LIBS     = $(LIBS)"
	@echo "VIDEO_LIBS = $(VIDEO_LIBS)"
	@echo "BUILD    = $(BUILD)"

-include $(CORE_OBJ:.o=.d) $(VIDEO_OBJ:.o=.d) $(CLI_OBJ:.o=.d) $(BUILD)/obj/video-tools/cv_bridge_videoio.d $(BUILD)/tests_main.d $(BUILD)/bench_main.d
