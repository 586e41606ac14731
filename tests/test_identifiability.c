// Identification of a robot of unknown mass: a SYNTHETIC campaign made by a
// robot whose mass ratios, inertia and tail differ from the paper's (its INI
// is written here and never given to discover, which starts from the paper's
// robot) must give the determined parameters within 3 SE of the truth, and a
// campaign of one pattern (one frequency, one amplitude, one bias) must leave
// a combination undetermined and say so.
#include "harness.h"
#include "identifiability.h"

// The robot that made the campaign: the paper's with other added masses and tail.
static const char ID_ROBOT_INI[] = "[body]\nadded_mass_y = 0.40\nadded_inertia = 3.0e-4\n[tail]\nlength = 0.06\ndepth = 0.03\n";

// The identifiability entry of parameter `name`: value, se, determined.
static int id_param(const char *json, const char *name, double *v, double *se, int *determined)
{
    char pat[64];
    snprintf(pat, sizeof pat, "\"name\": \"%s\"", name);
    const char *p = strstr(json, pat);
    if (!p) return 1;
    *v = tb_test_json_num(p, "value");
    *se = tb_test_json_num(p, "se");
    const char *d = strstr(p, "\"determined\":");
    if (!d) return 1;
    *determined = strncmp(d + 13, " true", 5) == 0 || strncmp(d + 13, "true", 4) == 0;
    return 0;
}

// synth with the other robot (synth_args name the effect), then discover
// --unknown-robot with discover_args.
static char *id_run(const char *name, const char *synth_args, const char *discover_args, char *truth, size_t cap)
{
    const char *dir = tb_test_tmpdir();
    char camp[1024], ini[1100], res[1100];
    snprintf(camp, sizeof camp, "%s/ident_%s", dir, name);
    snprintf(ini, sizeof ini, "%s/ident_%s_robot.ini", dir, name);
    snprintf(res, sizeof res, "%s/result.json", camp);
    if (tb_test_write(ini, ID_ROBOT_INI)) return NULL;
    if (tb_test_sh("'%s' synth %s --robot '%s' -o '%s' >/dev/null 2>&1", tb_test_bin(), synth_args, ini,
                   camp) != 0)
        return NULL;
    char tp[1100], hidden[1200];
    snprintf(tp, sizeof tp, "%s/truth.json", camp);
    snprintf(hidden, sizeof hidden, "%s/ident_%s_truth.json", dir, name);
    if (rename(tp, hidden) != 0) return NULL; // discover never sees the truth
    char *t = tb_test_slurp(hidden);
    snprintf(truth, cap, "%s", t ? t : "");
    free(t);
    if (tb_test_sh("'%s' discover '%s/manifest.csv' --unknown-robot %s --json -o '%s'", tb_test_bin(), camp, discover_args,
                   res) != 0)
        return NULL;
    return tb_test_slurp(res);
}

static int test_slow_identify_unknown_robot_mass_ratios(void)
{
    char truth[4096];
    // Shorter trials under the sanitizers (the design still determines them).
    char *json = id_run("rich", tb_test_san() ? "--effect none --seed 7 --patterns 6 --reps 2 --duration 6"
                                              : "--effect none --seed 7 --patterns 6 --reps 2 --duration 10",
                        "--effects current", truth, sizeof truth);
    CHECK(json);
    tb_robot paper = tb_robot_default(); // the INI changes added_mass_y, added_inertia, tail length and depth
    double m1 = paper.mass_kg + paper.added_mass_x_kg;
    const char *base = strstr(truth, "\"base\"");
    CHECK(base);
    struct { const char *name; double truth; } want[] = {
        {"cd", tb_test_json_num(base, "cd")},
        {"kd", tb_test_json_num(base, "kd")},
        {"cl_beta", tb_test_json_num(base, "cl_beta")},
        {"tail_depth", 0.03},
        {"m2_m1", (paper.mass_kg + 0.40) / m1},
        {"j3_m1", (paper.inertia_kgm2 + 3.0e-4) / m1},
        {"tail_length", 0.06},
    };
    int ndet = 0, ok = 1;
    for (size_t i = 0; i < sizeof want / sizeof want[0]; i++) {
        double v, se;
        int det;
        if (id_param(json, want[i].name, &v, &se, &det)) { ok = 0; break; }
        fprintf(stderr, "  %-11s fitted %.5g +- %.2g, truth %.5g (%.2f SE)%s\n", want[i].name, v, se, want[i].truth,
                (v - want[i].truth) / se, det ? "" : ", not determined");
        if (det) {
            ndet++;
            if (!(fabs(v - want[i].truth) <= 3 * se)) ok = 0;
        }
    }
    free(json);
    CHECK(ok);
    CHECK(ndet >= 5); // a rich campaign (both turns, three frequencies) determines most of them
    return 0;
}

static int test_slow_identify_single_pattern_undetermined(void)
{
    char truth[4096];
    char *json = id_run("single", tb_test_san() ? "--effect none --seed 8 --patterns 1 --reps 3 --duration 6"
                                                : "--effect none --seed 8 --patterns 1 --reps 3 --duration 10",
                        "--effects current", truth, sizeof truth);
    CHECK(json);
    const char *names[] = {"cd", "kd", "cl_beta", "tail_depth", "m2_m1", "j3_m1", "tail_length"};
    int nfixed = 0, npoor = 0, consistent = 1, nrefit = 0, ndet = 0;
    for (size_t i = 0; i < sizeof names / sizeof names[0]; i++) {
        double v, se;
        int det;
        CHECK(id_param(json, names[i], &v, &se, &det) == 0);
        nfixed += !det;
        if (!det) CHECK(se == 0); // fixed, at the paper's value
        // With some fixed, the determined ones are refitted: the refit's own
        // relative SE is its SE over its value, and the summary names those
        // it leaves above 50 %.
        char pat[64];
        snprintf(pat, sizeof pat, "\"name\": \"%s\"", names[i]);
        const char *q = strstr(json, pat), *end = q ? strchr(q, '}') : NULL, *r = q ? strstr(q, "\"rel_se_refit\"") : NULL;
        ndet += det;
        if (det && r && r < end) {
            double rr = tb_test_json_num(q, "rel_se_refit");
            if (fabs(v) > 0 && !(fabs(rr - se / fabs(v)) <= 1e-6 * rr + 1e-12)) consistent = 0;
            npoor += rr >= 0.5;
            nrefit++;
        }
    }
    if (nfixed > 0 && nrefit != ndet) consistent = 0; // every determined one was refitted
    const char *s = strstr(json, "\"summary\"");
    fprintf(stderr, "  one pattern: %d of 7 not determined, %d poorly determined after the refit\n", nfixed, npoor);
    int says = s && strstr(s, "not determined") != NULL;
    CHECK(consistent);
    CHECK((npoor > 0) == (s && strstr(s, "poorly determined after all") != NULL));
    free(json);
    CHECK(nfixed >= 1);
    CHECK(says);
    return 0;
}

// The manifest's metadata line `# robot: unknown` is read; without it, or with
// another value, the robot counts as known.
static int test_manifest_robot_unknown_mark(void)
{
    const char *dir = tb_test_tmpdir();
    const char *heads[3] = {"# robot: unknown (not the paper's)\n", "# robot: paper\n", ""};
    for (int k = 0; k < 3; k++) {
        char path[1100];
        snprintf(path, sizeof path, "%s/mark%d.csv", dir, k);
        CHECK(tb_test_writef(path, "# synthetic: false\n%strial,bias_deg,amp_deg,freq_hz,source\nt1,20,20,1,missing.csv\n",
                             heads[k]) == 0);
        tb_manifest man;
        CHECK_OK(tb_manifest_read(path, &man));
        int unknown = man.robot_unknown;
        tb_manifest_free(&man);
        CHECK(unknown == (k == 0));
    }
    return 0;
}

// A parameter with no information at all (held on its bound, its column of
// the Jacobian zero) is undetermined alone: the others, which the Fisher
// information determines, stay determined (the zero eigenvalue is its own
// direction). Built from a Fisher matrix whose relative SEs are known: the
// first six coefficients uncorrelated, 2 % each, the tail length with none.
static int test_identify_zero_information_alone(void)
{
    dz_fit_result fr;
    memset(&fr, 0, sizeof fr);
    fr.s2 = 1e-4;
    const int np = DZ_UNKNOWN_NP;
    for (int i = 0; i < np; i++) {
        fr.value[i] = 2 * DZ_UNKNOWN_PD[i].lo + DZ_UNKNOWN_PD[i].scale; // inside the bounds
        fr.se[i] = 0.02 * fr.value[i];
    }
    // In log coordinates x = ln(value / scale) a relative SE of 2 % is an SE
    // of 0.02 in x: J^T J / s2 = 1 / 0.02^2 on the diagonal.
    for (int i = 0; i < np - 1; i++) fr.jtj[i * np + i] = fr.s2 / (0.02 * 0.02);
    dz_params paper;
    memset(&paper, 0, sizeof paper);
    tb_identifiability id;
    dz_identify(&fr, DZ_UNKNOWN_PD, np, &paper, NULL, &id);
    int ndet = 0;
    for (int i = 0; i < np - 1; i++) {
        ndet += id.p[i].determined;
        if (id.p[i].determined) CHECK(fabs(id.p[i].rel_se - 0.02) < 1e-9);
    }
    fprintf(stderr, "  %d of %d informed parameters determined, the tail length %s\n", ndet, np - 1,
            id.p[np - 1].determined ? "determined" : "not");
    CHECK(ndet == np - 1);
    CHECK(!id.p[np - 1].determined);
    return 0;
}

// A robot of unknown mass whose later fits hold the identified body: each
// step's SEs count the body's uncertainty, so none is below the fit's own
// (the body taken as exact, params_se_given_body: a Schur complement can
// only add variance), and the steps that trade with the body (a current
// or a drag law against the body's drag and thrust) grow.
static int test_slow_identify_step_ses_with_body(void)
{
    char truth[4096];
    char *json = id_run("ses", tb_test_san() ? "--effect current --seed 7 --patterns 6 --reps 2 --duration 6"
                                             : "--effect current --seed 7 --patterns 6 --reps 2 --duration 10",
                        "--no-stability --no-per-pattern", truth, sizeof truth);
    CHECK(json);
    int nsteps = 0, grew = 0, ok = 1;
    for (const char *q = strstr(json, "\"extension\""); q && (q = strstr(q + 1, "\"params_se\": {")); nsteps++) {
        const char *g = strstr(q, "\"params_se_given_body\": {"), *a = strstr(q, "\"params_at_step_se\": {"),
                   *ag = strstr(q, "\"params_at_step_se_given_body\": {");
        if (!g || !a || !ag) { ok = 0; break; }
        // the first parameter of each block (each step has at least one)
        double se = strtod(strchr(strchr(q, '{'), ':') + 1, NULL), seg = strtod(strchr(strchr(g, '{'), ':') + 1, NULL);
        double sa = strtod(strchr(strchr(a, '{'), ':') + 1, NULL), sag = strtod(strchr(strchr(ag, '{'), ':') + 1, NULL);
        fprintf(stderr, "  step %d: SE %.3g with the body, %.3g given it; as added %.3g, %.3g\n", nsteps + 1, se, seg, sa, sag);
        if (!(se >= seg * (1 - 1e-9) && sa >= sag * (1 - 1e-9))) ok = 0;
        grew += se > 1.1 * seg;
        q = ag;
    }
    free(json);
    CHECK(nsteps >= 1 && ok);
    CHECK(grew >= 1);
    return 0;
}
