// The scorecard's independent generator (tests/scorecard/scorecard_gen.c: the
// paper's model written again, integrated by RK4, nothing of tailbeat linked)
// against discovery: a campaign with nothing planted must give no step, and
// a strong water current must be found with its size. The whole scorecard
// is `make scorecard`.
#include <libgen.h>

// The generator built beside the binary under test (the Makefile's rule).
static const char *sc_gen(void)
{
    static char path[1024];
    char bin[1024];
    snprintf(bin, sizeof bin, "%s", tb_test_bin());
    snprintf(path, sizeof path, "%s/scorecard/scorecard_gen", dirname(bin));
    return path;
}

// One campaign of 10 trials from rest (20 s) with the phase recorded.
static int sc_campaign(const char *dir, const char *truth, const char *size)
{
    return tb_test_sh("%s gen --seed 7 --index 3 --out %s --truth %s %s --trials 10 --start rest --phase yes "
                      "--rest-s 20,20 --noise-mm 2",
                      sc_gen(), dir, truth, size);
}

// truth.ini's number for key, NaN when absent.
static double sc_truth(const char *dir, const char *key)
{
    char path[1024];
    snprintf(path, sizeof path, "%s/truth.ini", dir);
    char *t = tb_test_slurp(path);
    double v = NAN;
    size_t kl = strlen(key);
    for (char *p = t; p && *p; p = strchr(p, '\n') ? strchr(p, '\n') + 1 : NULL)
        if (strncmp(p, key, kl) == 0 && p[kl] == ' ' && p[kl + 1] == '=') {
            v = strtod(p + kl + 2, NULL);
            break;
        }
    free(t);
    return v;
}

static int test_slow_scorecard_none(void)
{
    if (tb_test_san()) SKIP("a whole discovery: the normal build runs it");
    char dir[700], out[1 << 16];
    snprintf(dir, sizeof dir, "%s/none", tb_test_tmpdir());
    CHECK(sc_campaign(dir, "none", "") == 0);
    CHECK(tb_test_capture(out, sizeof out, "%s discover %s/manifest.csv --json --quiet", tb_test_bin(), dir) == 0);
    CHECK(strstr(out, "\"effect\": \"none\"") != NULL);
    CHECK(strstr(out, "\"extension\": []") != NULL);
    return 0;
}

static int test_slow_scorecard_current(void)
{
    if (tb_test_san()) SKIP("a whole discovery: the normal build runs it");
    char dir[700], out[1 << 16];
    snprintf(dir, sizeof dir, "%s/current", tb_test_tmpdir());
    CHECK(sc_campaign(dir, "current", "--size 20") == 0); // 20 times the design's detection limit
    double vx = sc_truth(dir, "effect1.vx"), vy = sc_truth(dir, "effect1.vy");
    CHECK(isfinite(vx) && isfinite(vy) && hypot(vx, vy) > 0);
    CHECK(tb_test_capture(out, sizeof out, "%s discover %s/manifest.csv --json --quiet --no-stability", tb_test_bin(),
                          dir) == 0);
    CHECK(strstr(out, "\"effect\": \"current\"") != NULL);
    // The current's step, and its parameters within 4 SE of the planted ones.
    const char *st = strstr(out, "\"extension\"");
    CHECK(st != NULL);
    st = strstr(st, "\"current\"");
    CHECK(st != NULL);
    const char *se = strstr(st, "\"params_se\"");
    CHECK(se != NULL);
    double fx = tb_test_json_num(st, "vx"), fy = tb_test_json_num(st, "vy");
    double sx = tb_test_json_num(se, "vx"), sy = tb_test_json_num(se, "vy");
    CHECK(sx > 0 && sy > 0);
    CHECK_NEAR(fx, vx, 4 * sx);
    CHECK_NEAR(fy, vy, 4 * sy);
    return 0;
}
