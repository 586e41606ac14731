// Test harness: CHECK / CHECK_NEAR print the expression and the values on
// failure; each test is `static int test_xxx(void)` returning 0 (pass),
// 1 (fail) or TB_SKIP. tests/runner.inc runs them.
#ifndef TB_HARNESS_H
#define TB_HARNESS_H

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "tailbeat/tailbeat.h"

#define TB_SKIP 77

typedef struct tb_test {
    const char *name;
    int (*fn)(void);
} tb_test;

#define CHECK(cond)                                                                   \
    do {                                                                              \
        if (!(cond)) {                                                                \
            fprintf(stderr, "  %s:%d: CHECK(%s) failed\n", __FILE__, __LINE__, #cond); \
            return 1;                                                                 \
        }                                                                             \
    } while (0)

#define CHECK_NEAR(a, b, tol)                                                                     \
    do {                                                                                          \
        double a_ = (a), b_ = (b), t_ = (tol);                                                    \
        if (!(fabs(a_ - b_) <= t_)) {                                                             \
            fprintf(stderr, "  %s:%d: CHECK_NEAR(%s, %s, %s) failed: %.10g vs %.10g (diff %.3g)\n", \
                    __FILE__, __LINE__, #a, #b, #tol, a_, b_, a_ - b_);                            \
            return 1;                                                                             \
        }                                                                                         \
    } while (0)

#define CHECK_OK(expr)                                                                                  \
    do {                                                                                                \
        tb_status s_ = (expr);                                                                          \
        if (s_ != TB_OK) {                                                                              \
            fprintf(stderr, "  %s:%d: %s returned %s: %s\n", __FILE__, __LINE__, #expr, tb_status_str(s_), \
                    tb_last_error());                                                                   \
            return 1;                                                                                   \
        }                                                                                               \
    } while (0)

#define SKIP(msg)                                  \
    do {                                           \
        fprintf(stderr, "  skipped: %s\n", (msg)); \
        return TB_SKIP;                            \
    } while (0)

// Path of the built binary (TB_BIN, set by the Makefile).
const char *tb_test_bin(void);
// A fresh temporary directory for this test (removed by the runner at exit).
const char *tb_test_tmpdir(void);
// Runs a shell command; returns its exit status. Output goes to the log when
// `quiet`, else to stderr.
int tb_test_sh(const char *fmt, ...) __attribute__((format(printf, 1, 2)));
// Runs a command and captures stdout into buf; returns the exit status.
int tb_test_capture(char *buf, size_t cap, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
// Extracts a number for "key": from a JSON text (first occurrence); NaN if absent or null.
double tb_test_json_num(const char *json, const char *key);
// Writes `text` to `path`, replacing the file: 0, or 1 with a message on
// stderr naming the file when it cannot be written.
int tb_test_write(const char *path, const char *text);
// The same with printf-style text.
int tb_test_writef(const char *path, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
// The whole file as a NUL-terminated string (malloc'd), or NULL when it
// cannot be read.
char *tb_test_slurp(const char *path);
// Path of the shared/ folder (../shared from the repository), or NULL.
const char *tb_test_shared(void);
// True when running under the sanitizers (make test-san): heavy tests may reduce work.
int tb_test_san(void);

// Deterministic random numbers for tests.
double tb_test_uniform(unsigned long long *state);
double tb_test_normal(unsigned long long *state);

#endif
