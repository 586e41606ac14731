// Coefficient laws (docs/formats.md, steps of kind law) and the base
// coefficients pattern by pattern (per_pattern): the names and the sentence
// against closed forms; synth --law against the same campaign made with the
// law's coefficient written into the robot; and on synthetic campaigns
// (labelled synthetic) with a hidden law in the amplitude, and with none,
// what discovery says. The truth is read here, by the test, from
// truth.json, which is moved away before discovery runs: discovery sees the
// manifest and the trajectories only.
#include "harness.h"
#include "jsonv.h"
#include "extend_int.h"
#include "laws.h"

#define J(v, k) tb_jv_get((v), (k))

// --- names, factors, the sentence -------------------------------------------------------

static int test_laws_names_and_meaning(void)
{
    int c, f;
    CHECK_OK(dz_law_parse("cd:amp", &c, &f));
    CHECK(c == 0 && f == DZ_LAW_AMP);
    CHECK_OK(dz_law_parse("tail_depth:bias^2", &c, &f));
    CHECK(c == 3 && f == DZ_LAW_BIAS2);
    CHECK_OK(dz_law_parse("kd:abs(bias)", &c, &f));
    CHECK(dz_law_is_aoa(c, f)); // (29)-(30): aoa_drag's halves are not offered again
    CHECK(dz_law_is_aoa(0, DZ_LAW_BIAS2));
    CHECK(!dz_law_is_aoa(0, DZ_LAW_AMP) && !dz_law_is_aoa(1, DZ_LAW_BIAS2));
    CHECK(dz_law_parse("cd:amplitude", &c, &f) == TB_ERR_INPUT);
    CHECK(dz_law_parse("drag:amp", &c, &f) == TB_ERR_INPUT);
    CHECK(dz_law_parse("cd", &c, &f) == TB_ERR_INPUT);
    tb_synth_law sl;
    CHECK_OK(tb_synth_law_parse("cl_beta:freq=-1.5", &sl));
    CHECK(sl.coef == 2 && sl.factor == DZ_LAW_FREQ && sl.c1 == -1.5);
    CHECK(tb_synth_law_parse("cd:amp", &sl) == TB_ERR_INPUT);
    CHECK(tb_synth_law_parse("cd:amp=x", &sl) == TB_ERR_INPUT);
    CHECK(tb_synth_law_parse("cd:amp=nan", &sl) == TB_ERR_INPUT);

    // The factors of a pattern (bias -30 deg, amplitude 20 deg, 0.8 Hz).
    tb_pattern pat = tb_pattern_deg(-30, 20, 0.8);
    const double b = -30 * M_PI / 180, a = 20 * M_PI / 180;
    CHECK_NEAR(dz_law_g(DZ_LAW_ABS_BIAS, &pat), -b, 1e-15);
    CHECK_NEAR(dz_law_g(DZ_LAW_BIAS2, &pat), b * b, 1e-15);
    CHECK_NEAR(dz_law_g(DZ_LAW_AMP, &pat), a, 1e-15);
    CHECK_NEAR(dz_law_g(DZ_LAW_AMP2, &pat), a * a, 1e-15);
    CHECK_NEAR(dz_law_g(DZ_LAW_FREQ, &pat), 0.8, 1e-15);
    dz_params p = {.cd = 0.2, .kd = 1e-3, .cl = 4.5, .tail_d = 0.025};
    CHECK(!dz_law_any(&p));
    p.law[0][DZ_LAW_AMP] = 0.3;
    p.law[2][DZ_LAW_FREQ] = -1;
    CHECK(dz_law_any(&p));
    double cd = p.cd, kd = p.kd, cl = p.cl, d = p.tail_d;
    dz_law_apply(&p, &pat, &cd, &kd, &cl, &d);
    CHECK_NEAR(cd, 0.2 + 0.3 * a, 1e-15);
    CHECK_NEAR(cl, 4.5 - 0.8, 1e-14);
    CHECK(kd == 1e-3 && d == 0.025);

    // C_D = 0.2 + 0.3 amp from 15 to 30 deg: (0.3 * 15 deg) / (0.2 + 0.3 * 15 deg) = 28.2 % (by hand: 0.0785 / 0.2785).
    char s[256];
    const double g0 = 15 * M_PI / 180, g1 = 30 * M_PI / 180;
    dz_law_meaning(0, DZ_LAW_AMP, 0.2, 0.3, g0, g1, s, sizeof s);
    fprintf(stderr, "  %s\n", s);
    CHECK(strstr(s, "drag coefficient") && strstr(s, "grows") && strstr(s, "amplitude"));
    CHECK(strstr(s, "by 28 %") && strstr(s, "from 15 to 30 deg"));
    dz_law_meaning(2, DZ_LAW_FREQ, 5, -1, 0.5, 1.5, s, sizeof s); // 5 - 0.5 = 4.5 to 3.5: falls by 22 %
    fprintf(stderr, "  %s\n", s);
    CHECK(strstr(s, "falls") && strstr(s, "by 22 %") && strstr(s, "0.5 to 1.5 Hz"));
    return 0;
}

// A law on a coefficient the model holds (an unknown robot whose C_D is
// undetermined: the fits hold its body) frees its c0 with its slope, and
// taking the law off puts the coefficient back where the model holds it.
static int test_laws_on_a_held_coefficient(void)
{
    dz_term_rank rk = {.coef_lin = -0.8, .se_lin = 0.1};
    dz_params p = {.cd = 0.001, .kd = 1.5e-3, .cl = 0.48, .tail_d = 0.025};
    ext_cand k = ext_law_cand(2, DZ_LAW_AMP, &rk, &p, true), k1 = ext_law_cand(2, DZ_LAW_AMP, &rk, &p, false);
    CHECK(ext_cand_np(&k) == 2 && ext_cand_np(&k1) == 1);
    CHECK(strcmp(ext_cand_name(&k), "cl_beta~amp") == 0);
    ext_cand_start(&k, &p);
    CHECK(p.law[2][DZ_LAW_AMP] == -0.8 && p.cl == 0.48);
    p.cl = 0.9; // where a fit of c0 and c1 would take it
    ext_cand_off(&k, &p);
    CHECK(p.law[2][DZ_LAW_AMP] == 0 && p.cl == 0.48 && p.cd == 0.001 && p.kd == 1.5e-3 && p.tail_d == 0.025);
    ext_cand_start(&k1, &p);
    p.cl = 0.9; // a fitted coefficient stays where its fit left it
    ext_cand_off(&k1, &p);
    CHECK(p.law[2][DZ_LAW_AMP] == 0 && p.cl == 0.9);
    return 0;
}

// --- synth --law ------------------------------------------------------------------------

// The robot INI of sample-data with C_D replaced (the [hydro] cd line).
static int robot_with_cd(const char *path, double cd)
{
    char *ini = tb_test_slurp("sample-data/robot.ini");
    if (!ini) return 1;
    FILE *f = fopen(path, "w");
    if (!f) { free(ini); return 1; }
    bool hydro = false;
    for (char *line = strtok(ini, "\n"); line; line = strtok(NULL, "\n")) {
        if (line[0] == '[') hydro = strncmp(line, "[hydro]", 7) == 0;
        if (hydro && strncmp(line, "cd ", 3) == 0) fprintf(f, "cd = %.12g\n", cd);
        else fprintf(f, "%s\n", line);
    }
    free(ini);
    return fclose(f) != 0;
}

// A campaign of one pattern (amplitude 20 deg) with the hidden law C_D +=
// 0.3 amp is the campaign made without it by the robot whose C_D is
// 0.2231 + 0.3 * 20 deg: the same files, sample for sample.
static int test_laws_synth_hides_the_law(void)
{
    const char *dir = tb_test_tmpdir();
    char ini[1100];
    snprintf(ini, sizeof ini, "%s/robot.ini", dir);
    CHECK(robot_with_cd(ini, 0.2231 + 0.3 * 20 * M_PI / 180) == 0);
    const char *common = "--effect none --seed 5 --patterns 1 --reps 1 --duration 4 --base-jitter 0";
    CHECK(tb_test_sh("'%s' synth %s --law cd:amp=0.3 -o '%s/law' 2>/dev/null", tb_test_bin(), common, dir) == 0);
    CHECK(tb_test_sh("'%s' synth %s --robot '%s' -o '%s/robot' 2>/dev/null", tb_test_bin(), common, ini, dir) == 0);
    CHECK(tb_test_sh("cmp -s '%s/law/trials/p1_r1.csv' '%s/robot/trials/p1_r1.csv'", dir, dir) == 0);
    // Without the law the files differ (the comparison can fail).
    CHECK(tb_test_sh("'%s' synth %s -o '%s/none' 2>/dev/null", tb_test_bin(), common, dir) == 0);
    CHECK(tb_test_sh("cmp -s '%s/none/trials/p1_r1.csv' '%s/robot/trials/p1_r1.csv'", dir, dir) != 0);
    // The truth names the law.
    char path[700];
    snprintf(path, sizeof path, "%s/law/truth.json", dir);
    char *js = tb_test_slurp(path);
    CHECK(js);
    tb_jv t;
    char err[128];
    CHECK(tb_jv_parse(js, &t, err, sizeof err) == 0);
    free(js);
    const tb_jv *laws = J(&t, "laws");
    CHECK(laws && laws->type == TB_JV_ARR && laws->n == 1);
    CHECK(strcmp(tb_jv_str(J(&laws->items[0], "coefficient")), "cd") == 0);
    CHECK(strcmp(tb_jv_str(J(&laws->items[0], "factor")), "amp") == 0);
    CHECK_NEAR(tb_jv_num(J(&laws->items[0], "c1")), 0.3, 1e-12);
    tb_jv_free(&t);
    // Bad laws are usage errors that name the option.
    CHECK(tb_test_sh("'%s' synth --law cd:speed=1 --seed 1 -o '%s/bad' 2>/dev/null", tb_test_bin(), dir) == 2);
    CHECK(tb_test_sh("'%s' synth --law cd:amp --seed 1 -o '%s/bad' 2>/dev/null", tb_test_bin(), dir) == 2);
    return 0;
}

// --- discovery on hidden laws -----------------------------------------------------------

// Makes a campaign (synth args), hides its truth, runs discovery (args);
// the result and the truth parsed into *res and *truth.
static int run_hidden(const char *synth_args, const char *disc_args, tb_jv *res, tb_jv *truth)
{
    static int k;
    const char *dir = tb_test_tmpdir();
    char camp[700], hidden[800], out[800];
    snprintf(camp, sizeof camp, "%s/camp%d", dir, ++k);
    snprintf(hidden, sizeof hidden, "%s/truth%d.json", dir, k);
    snprintf(out, sizeof out, "%s/result%d.json", dir, k);
    CHECK(tb_test_sh("'%s' synth %s -o '%s' 2>/dev/null", tb_test_bin(), synth_args, camp) == 0);
    char tp[800];
    snprintf(tp, sizeof tp, "%s/truth.json", camp);
    CHECK(rename(tp, hidden) == 0);
    CHECK(tb_test_sh("'%s' discover '%s/manifest.csv' --json %s -o '%s' 2>/dev/null", tb_test_bin(), camp, disc_args, out) == 0);
    char err[128], *a = tb_test_slurp(out), *b = tb_test_slurp(hidden);
    CHECK(a && b);
    int ra = tb_jv_parse(a, res, err, sizeof err), rb = tb_jv_parse(b, truth, err, sizeof err);
    free(a);
    free(b);
    CHECK(ra == 0 && rb == 0);
    return 0;
}

// The weighted least-squares slope (and its SE) of coefficient `coef` against
// the amplitude (rad) over the patterns that determine it, from per_pattern.
static int amp_slope(const tb_jv *res, const char *coef, double *slope, double *se, int *used)
{
    const tb_jv *pats = J(J(res, "per_pattern"), "patterns");
    CHECK(pats && pats->type == TB_JV_ARR && pats->n >= 3);
    double sw = 0, sx = 0, sy = 0, sxx = 0, sxy = 0;
    *used = 0;
    for (int k = 0; k < pats->n; k++) {
        const tb_jv *c = J(&pats->items[k], coef);
        if (tb_jv_true(J(c, "held"))) continue;
        double x = tb_jv_num(J(&pats->items[k], "amp_deg")) * M_PI / 180, y = tb_jv_num(J(c, "value")), s = tb_jv_num(J(c, "se"));
        CHECK(isfinite(x) && isfinite(y) && s > 0);
        double w = 1 / (s * s);
        sw += w; sx += w * x; sy += w * y; sxx += w * x * x; sxy += w * x * y;
        (*used)++;
    }
    double det = sw * sxx - sx * sx;
    CHECK(*used >= 3 && det > 0);
    *slope = (sw * sxy - sx * sy) / det;
    *se = sqrt(sw / det);
    return 0;
}

#define LAW_CAMPAIGN "--seed 3 --patterns 6 --duration 10 --noise-mm 0.5"

// A hidden drag law in the amplitude, C_D = c0 + 0.3 amp (the campaign's
// amplitudes 15-25 deg: C_D 18 % apart): the patterns' own C_D (per_pattern)
// lie on it within their SEs, and their slope against the amplitude is the
// law's within 3 SE.
static int test_slow_laws_per_pattern_recovers_a_law(void)
{
    tb_jv res, truth;
    if (run_hidden(LAW_CAMPAIGN " --law cd:amp=0.3", "--max-steps 1 --no-stability", &res, &truth)) return 1;
    const tb_jv *pp = J(&res, "per_pattern");
    CHECK(tb_jv_true(J(pp, "done")));
    CHECK(tb_jv_true(J(J(pp, "varies"), "amp")));
    const double c0 = tb_jv_num(J(J(&truth, "base"), "cd")), c1 = tb_jv_num(J(&J(&truth, "laws")->items[0], "c1"));
    const tb_jv *pats = J(pp, "patterns");
    for (int k = 0; k < pats->n; k++) {
        const tb_jv *c = J(&pats->items[k], "cd");
        double g = tb_jv_num(J(&pats->items[k], "amp_deg")) * M_PI / 180, v = tb_jv_num(J(c, "value")), s = tb_jv_num(J(c, "se"));
        fprintf(stderr, "  amp %.0f deg: C_D %.4f +- %.4f (truth %.4f)%s\n", g * 180 / M_PI, v, s, c0 + c1 * g,
                tb_jv_true(J(c, "held")) ? " held" : "");
        if (!tb_jv_true(J(c, "held"))) CHECK(fabs(v - (c0 + c1 * g)) < 4 * s);
    }
    double slope, se;
    int used;
    if (amp_slope(&res, "cd", &slope, &se, &used)) return 1;
    fprintf(stderr, "  slope of C_D in amp over %d patterns: %.4f +- %.4f (truth %.4f)\n", used, slope, se, c1);
    CHECK(fabs(slope - c1) < 3 * se);
    CHECK(fabs(slope) > 5 * se); // (a law the diagnostic shows, not noise)
    tb_jv_free(&res);
    tb_jv_free(&truth);
    return 0;
}

// The same campaign without a law: the patterns' C_D show no slope in the
// amplitude (within 3 SE of 0).
static int test_slow_laws_per_pattern_flat_without_a_law(void)
{
    tb_jv res, truth;
    if (run_hidden(LAW_CAMPAIGN " --effect none", "--max-steps 1 --no-stability", &res, &truth)) return 1;
    double slope, se;
    int used;
    if (amp_slope(&res, "cd", &slope, &se, &used)) return 1;
    fprintf(stderr, "  slope of C_D in amp over %d patterns: %.4f +- %.4f (truth 0)\n", used, slope, se);
    CHECK(fabs(slope) < 3 * se);
    tb_jv_free(&res);
    tb_jv_free(&truth);
    return 0;
}

// The extension's steps of kind law.
static int law_steps(const tb_jv *res, const tb_jv **first)
{
    const tb_jv *ext = J(res, "extension");
    int n = 0;
    *first = NULL;
    for (int k = 0; ext && ext->type == TB_JV_ARR && k < ext->n; k++) {
        const char *kind = tb_jv_str(J(&ext->items[k], "kind"));
        if (kind && strcmp(kind, "law") == 0 && n++ == 0) *first = &ext->items[k];
    }
    return n;
}

// The hidden law is named, with every option at its default: a step of kind
// law, C_D in amp, its slope within 3 SE of the truth, with a sentence.
static int test_slow_laws_named(void)
{
    tb_jv res, truth;
    if (run_hidden(LAW_CAMPAIGN " --law cd:amp=0.3", "", &res, &truth)) return 1;
    const tb_jv *s;
    int n = law_steps(&res, &s);
    CHECK(n == 1 && s);
    const double c1 = tb_jv_num(J(&J(&truth, "laws")->items[0], "c1"));
    double v = tb_jv_num(J(J(s, "params"), "c1")), se = tb_jv_num(J(J(s, "params_se"), "c1"));
    fprintf(stderr, "  law %s~%s: c1 %.4f +- %.4f (truth %.4f); %s\n", tb_jv_str(J(s, "coefficient")), tb_jv_str(J(s, "factor")),
            v, se, c1, tb_jv_str(J(s, "meaning")));
    CHECK(strcmp(tb_jv_str(J(s, "coefficient")), "cd") == 0);
    CHECK(strcmp(tb_jv_str(J(s, "factor")), "amp") == 0);
    CHECK(se > 0 && fabs(v - c1) < 3 * se);
    CHECK(tb_jv_num(J(s, "reduction_pct")) >= 1);
    CHECK(strstr(tb_jv_str(J(s, "meaning")), "grows with the tail-beat amplitude"));
    tb_jv_free(&res);
    tb_jv_free(&truth);
    return 0;
}

// No law hidden: no step of kind law.
static int test_slow_laws_none_hidden(void)
{
    tb_jv res, truth;
    if (run_hidden(LAW_CAMPAIGN " --effect none", "", &res, &truth)) return 1;
    const tb_jv *s;
    CHECK(law_steps(&res, &s) == 0);
    tb_jv_free(&res);
    tb_jv_free(&truth);
    return 0;
}
