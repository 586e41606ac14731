// Test runner main (included by the generated build/tests_main.c after the
// TESTS table). Usage: tailbeat-tests [--fast] [--list] [-j N] [NAME-SUBSTRING...]
// --fast skips tests whose names start with slow_ (quick runs while developing).
// -j N runs N tests at once, each in its own process (make test uses a test per core).
#include <errno.h>
#include <stdarg.h>

#include "rng.h"
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

static char g_tmp_root[512];
static char g_tmp[600];
static int g_tmp_count;

const char *tb_test_bin(void)
{
    const char *b = getenv("TB_BIN");
    return b ? b : "build/tailbeat";
}

int tb_test_san(void) { return getenv("TB_SAN") != NULL; }

const char *tb_test_tmpdir(void)
{
    if (!g_tmp[0]) {
        snprintf(g_tmp, sizeof g_tmp, "%s/t%03d", g_tmp_root, ++g_tmp_count);
        mkdir(g_tmp, 0700);
    }
    return g_tmp;
}

int tb_test_sh(const char *fmt, ...)
{
    char cmd[8192];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(cmd, sizeof cmd, fmt, ap);
    va_end(ap);
    int rc = system(cmd);
    if (rc == -1) return -1;
    return WIFEXITED(rc) ? WEXITSTATUS(rc) : 128 + WTERMSIG(rc);
}

int tb_test_capture(char *buf, size_t cap, const char *fmt, ...)
{
    char cmd[8192];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(cmd, sizeof cmd, fmt, ap);
    va_end(ap);
    FILE *p = popen(cmd, "r");
    if (!p) return -1;
    size_t n = fread(buf, 1, cap - 1, p);
    buf[n] = '\0';
    int rc = pclose(p);
    return WIFEXITED(rc) ? WEXITSTATUS(rc) : 128 + WTERMSIG(rc);
}

double tb_test_json_num(const char *json, const char *key)
{
    char pat[128];
    snprintf(pat, sizeof pat, "\"%s\"", key);
    const char *p = strstr(json, pat);
    if (!p) return NAN;
    p += strlen(pat);
    while (*p == ' ' || *p == ':' || *p == '\n' || *p == '\t') p++;
    char *end;
    double v = strtod(p, &end);
    return end == p ? NAN : v;
}

int tb_test_write(const char *path, const char *text)
{
    FILE *f = fopen(path, "w");
    if (!f) {
        fprintf(stderr, "  cannot write %s: %s\n", path, strerror(errno));
        return 1;
    }
    int bad = fputs(text, f) < 0;
    bad |= fclose(f) != 0;
    if (bad) fprintf(stderr, "  cannot write %s\n", path);
    return bad;
}

int tb_test_writef(const char *path, const char *fmt, ...)
{
    va_list ap, ap2;
    va_start(ap, fmt);
    va_copy(ap2, ap);
    int n = vsnprintf(NULL, 0, fmt, ap);
    va_end(ap);
    char *text = n >= 0 ? malloc((size_t)n + 1) : NULL;
    if (text) vsnprintf(text, (size_t)n + 1, fmt, ap2);
    va_end(ap2);
    if (!text) {
        fprintf(stderr, "  cannot write %s: out of memory\n", path);
        return 1;
    }
    int rc = tb_test_write(path, text);
    free(text);
    return rc;
}

char *tb_test_slurp(const char *path)
{
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    char *buf = n >= 0 ? malloc((size_t)n + 1) : NULL;
    if (buf && fread(buf, 1, (size_t)n, f) != (size_t)n) { free(buf); buf = NULL; }
    if (buf) buf[n] = '\0';
    fclose(f);
    return buf;
}

const char *tb_test_shared(void)
{
    static char path[1024];
    const char *env = getenv("TB_SHARED");
    snprintf(path, sizeof path, "%s", env ? env : "../shared");
    struct stat sb;
    return stat(path, &sb) == 0 ? path : NULL;
}

double tb_test_uniform(unsigned long long *s) { return tb_rng_uniform(s); }

double tb_test_normal(unsigned long long *s) { return tb_rng_normal(s); }

// One test in this process: its status line on stderr; returns its result.
static int run_here(const tb_test *t)
{
    g_tmp[0] = '\0';
    tb_clear_error();
    struct timespec a, b;
    clock_gettime(CLOCK_MONOTONIC, &a);
    fprintf(stderr, "[ RUN  ] %s\n", t->name);
    int rc = t->fn();
    clock_gettime(CLOCK_MONOTONIC, &b);
    double sec = (double)(b.tv_sec - a.tv_sec) + 1e-9 * (double)(b.tv_nsec - a.tv_nsec);
    if (rc == 0) fprintf(stderr, "[  OK  ] %s (%.2f s)\n", t->name, sec);
    else if (rc == TB_SKIP) fprintf(stderr, "[ SKIP ] %s\n", t->name);
    else fprintf(stderr, "[ FAIL ] %s (%.2f s)\n", t->name, sec);
    return rc;
}

// A test running in a child process (-j N): its output goes to a log that
// the runner prints whole when the test ends, so that tests never interleave.
#define CHILD_FAILED 3 // a child's exit status when its test failed (a sanitizer's exit is 1)

typedef struct child {
    pid_t pid;
    size_t test;
    char log[640];
} child;

static void start_child(child *c, size_t test, const tb_test *t)
{
    c->test = test;
    snprintf(c->log, sizeof c->log, "%s/log%03zu", g_tmp_root, test);
    fflush(NULL); // nothing buffered is written twice
    c->pid = fork();
    if (c->pid == 0) {
        FILE *f = freopen(c->log, "w", stderr);
        if (!f || dup2(fileno(stderr), STDOUT_FILENO) < 0) _exit(1);
        setvbuf(stderr, NULL, _IOLBF, 0);
        g_tmp_count = (int)test; // temporary directories stay distinct across children
        // exit, not _exit: under the sanitizers the leak check runs at exit,
        // and a leak then fails this test, with the report in its log.
        int rc = run_here(t);
        exit(rc == 0 || rc == TB_SKIP ? rc : CHILD_FAILED);
    }
}

// Prints a finished child's log and returns its result (a test that dies
// of a signal fails, with the signal named).
static int finish_child(const child *c, const tb_test *t, int status)
{
    FILE *f = fopen(c->log, "r");
    char buf[4096];
    size_t n;
    if (f) {
        while ((n = fread(buf, 1, sizeof buf, f)) > 0) fwrite(buf, 1, n, stderr);
        fclose(f);
    }
    if (WIFEXITED(status)) {
        int rc = WEXITSTATUS(status);
        if (rc == 0 || rc == TB_SKIP) return rc;
        if (rc != CHILD_FAILED) // after the test's own status line
            fprintf(stderr, "[ FAIL ] %s (exit status %d at its end: a leak or another sanitizer report above)\n", t->name, rc);
        return 1;
    }
    fprintf(stderr, "[ FAIL ] %s (%s)\n", t->name, WIFSIGNALED(status) ? strsignal(WTERMSIG(status)) : "stopped");
    return 1;
}

int main(int argc, char **argv)
{
    int fast = 0, list = 0, nfilt = 0, jobs = 1;
    // The names to run, gathered in place at the front of argv: no limit
    // (a fixed 64 had dropped the names past the 64th without a word).
    char **filt = argv + 1;
    for (int i = 1; i < argc; i++) {
        if (strcmp(argv[i], "--fast") == 0) fast = 1;
        else if (strcmp(argv[i], "--list") == 0) list = 1;
        else if (strncmp(argv[i], "-j", 2) == 0) {
            const char *v = argv[i][2] ? argv[i] + 2 : i + 1 < argc ? argv[++i] : "";
            char *end;
            long j = strtol(v, &end, 10);
            if (end == v || *end || j < 1 || j > 64) {
                fprintf(stderr, "tailbeat-tests: -j wants a number of parallel tests from 1 to 64, not '%s'\n", v);
                return 2;
            }
            jobs = (int)j;
        } else filt[nfilt++] = argv[i]; // (nfilt < i: only names already read are overwritten)
    }
    snprintf(g_tmp_root, sizeof g_tmp_root, "/tmp/tailbeat-tests.%ld", (long)getpid());
    mkdir(g_tmp_root, 0700);
    int passed = 0, failed = 0, skipped = 0;
    const size_t ntests = sizeof TESTS / sizeof TESTS[0];
    const char *failures[512];
    // The tests to run, slow_ ones first when in parallel: the last to start
    // are then short, and no core idles while one long test finishes.
    size_t order[sizeof TESTS / sizeof TESTS[0]], nrun = 0;
    for (int pass = 0; pass < 2; pass++)
        for (size_t i = 0; i < ntests; i++) {
            const tb_test *t = &TESTS[i];
            const bool slow = strncmp(t->name, "slow_", 5) == 0;
            if (fast && slow) continue;
            if ((jobs > 1 && !slow) != (pass == 1)) continue; // pass 1: the others, in parallel only
            if (nfilt) {
                int hit = 0;
                for (int k = 0; k < nfilt; k++) if (strstr(t->name, filt[k])) hit = 1;
                if (!hit) continue;
            }
            order[nrun++] = i;
        }
    if (list) {
        for (size_t k = 0; k < nrun; k++) printf("%s\n", TESTS[order[k]].name);
        rmdir(g_tmp_root);
        return 0;
    }
    child kids[64];
    int nkids = 0;
    size_t next = 0;
    bool fork_failed = false; // then no more are started, and those running are waited for
    while ((next < nrun && !fork_failed) || nkids > 0) {
        int rc;
        const tb_test *t;
        if (jobs == 1) {
            t = &TESTS[order[next++]];
            rc = run_here(t);
        } else if (next < nrun && nkids < jobs && !fork_failed) {
            start_child(&kids[nkids], order[next], &TESTS[order[next]]);
            if (kids[nkids].pid < 0) {
                fprintf(stderr, "tailbeat-tests: fork: %s; %zu tests not run, waiting for the %d running\n", strerror(errno),
                        nrun - next, nkids);
                fork_failed = true;
                continue;
            }
            nkids++;
            next++;
            continue;
        } else {
            int status;
            pid_t pid = wait(&status);
            if (pid < 0) { fprintf(stderr, "tailbeat-tests: wait: %s\n", strerror(errno)); return 2; }
            int k = 0;
            while (k < nkids && kids[k].pid != pid) k++;
            if (k == nkids) continue; // not a test's (the runner itself starts no other process)
            t = &TESTS[kids[k].test];
            rc = finish_child(&kids[k], t, status);
            kids[k] = kids[--nkids];
        }
        if (rc == 0) passed++;
        else if (rc == TB_SKIP) skipped++;
        else { if (failed < 512) failures[failed] = t->name; failed++; }
    }
    char rm[600];
    snprintf(rm, sizeof rm, "rm -rf '%s'", g_tmp_root);
    if (!getenv("TB_KEEP_TMP") && system(rm) != 0) fprintf(stderr, "could not remove %s\n", g_tmp_root);
    for (int i = 0; i < failed && i < 512; i++) fprintf(stderr, "failed: %s\n", failures[i]);
    printf("%d passed, %d failed, %d skipped\n", passed, failed, skipped);
    if (fork_failed) fprintf(stderr, "tailbeat-tests: %zu tests not run (fork failed)\n", nrun - next);
    return fork_failed ? 2 : failed ? 1 : 0;
}
