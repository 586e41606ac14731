// Test runner main (included by the generated build/tests_main.c after the
// TESTS table). Usage: tailbeat-tests [--fast] [--list] [NAME-SUBSTRING...]
// --fast skips tests whose names start with slow_ (quick runs while developing).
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

int main(int argc, char **argv)
{
    int fast = 0, list = 0, nfilt = 0;
    const char *filt[64];
    for (int i = 1; i < argc; i++) {
        if (strcmp(argv[i], "--fast") == 0) fast = 1;
        else if (strcmp(argv[i], "--list") == 0) list = 1;
        else if (nfilt < 64) filt[nfilt++] = argv[i];
    }
    snprintf(g_tmp_root, sizeof g_tmp_root, "/tmp/tailbeat-tests.%ld", (long)getpid());
    mkdir(g_tmp_root, 0700);
    int passed = 0, failed = 0, skipped = 0;
    const size_t ntests = sizeof TESTS / sizeof TESTS[0];
    const char *failures[512];
    for (size_t i = 0; i < ntests; i++) {
        const tb_test *t = &TESTS[i];
        if (fast && strncmp(t->name, "slow_", 5) == 0) continue;
        if (nfilt) {
            int hit = 0;
            for (int k = 0; k < nfilt; k++) if (strstr(t->name, filt[k])) hit = 1;
            if (!hit) continue;
        }
        if (list) { printf("%s\n", t->name); continue; }
        g_tmp[0] = '\0';
        tb_clear_error();
        struct timespec a, b;
        clock_gettime(CLOCK_MONOTONIC, &a);
        fprintf(stderr, "[ RUN  ] %s\n", t->name);
        int rc = t->fn();
        clock_gettime(CLOCK_MONOTONIC, &b);
        double sec = (double)(b.tv_sec - a.tv_sec) + 1e-9 * (double)(b.tv_nsec - a.tv_nsec);
        if (rc == 0) { passed++; fprintf(stderr, "[  OK  ] %s (%.2f s)\n", t->name, sec); }
        else if (rc == TB_SKIP) { skipped++; fprintf(stderr, "[ SKIP ] %s\n", t->name); }
        else { if (failed < 512) failures[failed] = t->name; failed++; fprintf(stderr, "[ FAIL ] %s (%.2f s)\n", t->name, sec); }
    }
    if (list) return 0;
    char rm[600];
    snprintf(rm, sizeof rm, "rm -rf '%s'", g_tmp_root);
    if (!getenv("TB_KEEP_TMP") && system(rm) != 0) fprintf(stderr, "could not remove %s\n", g_tmp_root);
    for (int i = 0; i < failed && i < 512; i++) fprintf(stderr, "failed: %s\n", failures[i]);
    printf("%d passed, %d failed, %d skipped\n", passed, failed, skipped);
    return failed ? 1 : 0;
}
