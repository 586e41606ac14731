// The trials to run next (tailbeat design, synth --design FILE): the power
// formula against a closed form, the Planned trials CSV, bad input, the
// "nothing open" answer, and the loop a lab runs: a synthetic campaign that
// cannot settle its hidden effect, the plan, the planned trials made with the
// same truth, and discovery on the union.
#include "harness.h"

#include "design_int.h"
#include "jsonv.h"

// P(X > c) for X noncentral chi-square with 1 degree of freedom is the
// square of a normal variable of mean sqrt(lambda): closed form by Phi.
static int test_design_noncentral_chisq(void)
{
    const double cs[3] = {0.5, 6, 13.1};
    const double ls[4] = {0, 0.7, 9, 250};
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 4; j++) {
            double c = cs[i], r = sqrt(ls[j]);
            double exact = 0.5 * erfc((sqrt(c) + r) / sqrt(2)) + 0.5 * erfc((sqrt(c) - r) / sqrt(2));
            CHECK_NEAR(dz_ncchisq_Q(c, 1, ls[j]), exact, 1e-9);
        }
    // Two degrees of freedom, lambda 0: exp(-c / 2).
    CHECK_NEAR(dz_ncchisq_Q(4, 2, 0), exp(-2), 1e-12);
    // The mean of chi2_k(lambda) is k + lambda: far below it the power is 1.
    CHECK(dz_ncchisq_Q(10, 2, 5000) > 1 - 1e-12);
    return 0;
}

// A plan written as a Planned trials CSV (docs/formats.md) reads back, and
// with `source` added it is a manifest.
static int test_design_csv_format(void)
{
    tb_plan *p = calloc(1, sizeof *p);
    CHECK(p != NULL);
    p->n = 2;
    const double v[2][5] = {{20, 20, 1, 0, 30}, {-35, 15, 0.7, 10, 25}};
    for (int i = 0; i < 2; i++) {
        tb_planned_trial *t = &p->trial[i];
        snprintf(t->id, sizeof t->id, "n%d_r1", i + 1);
        snprintf(t->group, sizeof t->group, "n%d", i + 1);
        t->bias_deg = v[i][0], t->amp_deg = v[i][1], t->freq_hz = v[i][2], t->record_from_s = v[i][3], t->duration_s = v[i][4];
        snprintf(t->reason, sizeof t->reason, "separates a, b"); // a comma must not split the field
        t->power = 0.25 * (i + 1);
    }
    char path[1200], text[4096];
    snprintf(path, sizeof path, "%s/plan.csv", tb_test_tmpdir());
    tb_status st = tb_plan_write_csv(path, p);
    free(p);
    CHECK_OK(st);
    char *s = tb_test_slurp(path);
    CHECK(s != NULL);
    char *hdr = strstr(s, "\ntrial,");
    int ok = hdr && strncmp(hdr + 1, "trial,bias_deg,amp_deg,freq_hz,record_from_s,duration_s", 55) == 0;
    free(s);
    CHECK(ok);
    tb_planned_trial *rows = NULL;
    int n = 0;
    CHECK_OK(tb_plan_read(path, &rows, &n));
    ok = n == 2 && strcmp(rows[1].id, "n2_r1") == 0 && rows[1].bias_deg == -35 && rows[1].record_from_s == 10 &&
         rows[1].duration_s == 25 && fabs(rows[1].power - 0.5) < 1e-9 && rows[0].record_from_s == 0;
    free(rows);
    CHECK(ok);
    // The recorded trials: the plan with a source column is a manifest.
    snprintf(path, sizeof path, "%s/traj.csv", tb_test_tmpdir());
    CHECK(tb_test_write(path, "t,x,y\n0,0,0\n0.1,0.01,0\n") == 0);
    snprintf(path, sizeof path, "%s/recorded.csv", tb_test_tmpdir());
    snprintf(text, sizeof text, "trial,bias_deg,amp_deg,freq_hz,record_from_s,duration_s,group,reason,power,source\n"
                                "n1_r1,20,20,1,0,30,n1,separates a vs b,0.25,traj.csv\n");
    CHECK(tb_test_write(path, text) == 0);
    tb_manifest man;
    CHECK_OK(tb_manifest_read(path, &man));
    ok = man.n == 1 && man.nerr == 0 && strcmp(man.trials[0].group, "n1") == 0;
    tb_manifest_free(&man);
    CHECK(ok);
    return 0;
}

// Bad plans and bad usage: a clear error naming the file and line, exit 1;
// bad options exit 2; nothing is written.
static int test_design_bad_input(void)
{
    const char *dir = tb_test_tmpdir();
    char path[1200], out[4096];
    static const char *bad[][2] = {
        {"trial,bias_deg,amp_deg,freq_hz,duration_s\nn1,20,20,1,30\n", "record_from_s"},
        {"trial,bias_deg,amp_deg,freq_hz,record_from_s,duration_s\nn1,20,20,1,0,30\nn2,20,twenty,1,0,30\n", ":3"},
        {"trial,bias_deg,amp_deg,freq_hz,record_from_s,duration_s\nn1,20,20,1,-2,30\n", ":2"},
        {"trial,bias_deg,amp_deg,freq_hz,record_from_s,duration_s\nn1,20,20,1,0,0.5\n", "duration_s"},
        {"trial,bias_deg,amp_deg,freq_hz,record_from_s,duration_s\nn1,20,20,1,0,30\nn1,10,20,1,0,30\n", "repeats"},
        {"trial,bias_deg,amp_deg,freq_hz,record_from_s,duration_s\n", "no planned trials"},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        snprintf(path, sizeof path, "%s/bad%zu.csv", dir, i);
        CHECK(tb_test_write(path, bad[i][0]) == 0);
        int rc = tb_test_capture(out, sizeof out, "'%s' synth --effect current --seed 1 --design '%s' -o '%s/c%zu' 2>&1",
                                 tb_test_bin(), path, dir, i);
        fprintf(stderr, "  %s", out);
        CHECK(rc == 1);
        CHECK(strstr(out, path) != NULL && strstr(out, bad[i][1]) != NULL);
        snprintf(path, sizeof path, "%s/c%zu/manifest.csv", dir, i);
        FILE *f = fopen(path, "r");
        if (f) fclose(f);
        CHECK(f == NULL);
    }
    snprintf(path, sizeof path, "%s/good.csv", dir);
    CHECK(tb_test_write(path, "trial,bias_deg,amp_deg,freq_hz,record_from_s,duration_s\nn1,20,20,1,0,30\n") == 0);
    int rc = tb_test_capture(out, sizeof out, "'%s' synth --effect current --seed 1 --design '%s' --reps 3 -o '%s/r' 2>&1",
                             tb_test_bin(), path, dir);
    CHECK(rc == 2 && strstr(out, "do not apply"));
    rc = tb_test_capture(out, sizeof out, "'%s' design nowhere.csv -o '%s/p.csv' 2>&1", tb_test_bin(), dir);
    CHECK(rc == 1 && strstr(out, "nowhere.csv"));
    rc = tb_test_capture(out, sizeof out, "'%s' design x.csv -n 0 2>&1", tb_test_bin());
    CHECK(rc == 2 && strstr(out, "-n"));
    rc = tb_test_capture(out, sizeof out, "'%s' design x.csv --range bias=30:10 2>&1", tb_test_bin());
    CHECK(rc == 2 && strstr(out, "--range"));
    rc = tb_test_capture(out, sizeof out, "'%s' design x.csv --range speed=1:2 2>&1", tb_test_bin());
    CHECK(rc == 2 && strstr(out, "bias, amp or freq"));
    return 0;
}

// synth --design FILE makes exactly the planned trials, from rest or after a
// run-up, with the truth of the seed's campaign.
static int test_design_synth_plan(void)
{
    const char *dir = tb_test_tmpdir();
    char plan[1200], path[1300], out[4096];
    snprintf(plan, sizeof plan, "%s/plan.csv", dir);
    CHECK(tb_test_write(plan, "# planned: true\ntrial,bias_deg,amp_deg,freq_hz,record_from_s,duration_s,group\n"
                              "a1,25,20,1,0,6,g1\nb1,-15,25,0.8,4,5,g2\n") == 0);
    int rc = tb_test_capture(out, sizeof out, "'%s' synth --effect servo_lag --seed 7 --no-phase --design '%s' -o '%s/p' 2>&1 && "
                             "'%s' synth --effect servo_lag --seed 7 --patterns 1 --duration 3 -o '%s/c' 2>&1",
                             tb_test_bin(), plan, dir, tb_test_bin(), dir);
    CHECK(rc == 0);
    snprintf(path, sizeof path, "%s/p/manifest.csv", dir);
    tb_manifest man;
    CHECK_OK(tb_manifest_read(path, &man));
    int ok = man.n == 2 && strcmp(man.trials[0].id, "a1") == 0 && strcmp(man.trials[1].id, "b1") == 0;
    ok = ok && man.trials[0].start == TB_START_REST && man.trials[1].start == TB_START_MOVING;
    ok = ok && man.trials[0].phase_given && !man.trials[1].phase_given; // --no-phase: trials in motion only
    ok = ok && fabs(man.trials[1].t_start_s - 4) < 1e-9 && man.trials[1].bias_deg == -15 && man.trials[1].freq_hz == 0.8;
    ok = ok && strcmp(man.trials[1].group, "g2") == 0;
    tb_traj tr[2];
    int loaded = 0;
    for (int i = 0; i < 2 && ok; i++) ok = tb_traj_read(man.trials[i].source, &tr[i]) == TB_OK && ++loaded;
    if (ok) { // each recorded for duration_s after its t_start
        double t0 = tr[0].col[TB_COL_T][tr[0].n - 1] - man.trials[0].t_start_s;
        double t1 = tr[1].col[TB_COL_T][tr[1].n - 1] - tr[1].col[TB_COL_T][0];
        fprintf(stderr, "  recorded after t_start: %.3f s and %.3f s (planned 6 and 5)\n", t0, t1);
        ok = fabs(t0 - 6) < 0.05 && fabs(t1 - 5) < 0.05 && fabs(tr[1].col[TB_COL_T][0] - 4) < 1e-6;
    }
    for (int i = 0; i < loaded; i++) tb_traj_free(&tr[i]);
    tb_manifest_free(&man);
    CHECK(ok);
    // The same truth as the seed's campaign.
    snprintf(path, sizeof path, "%s/p/truth.json", dir);
    char *a = tb_test_slurp(path);
    snprintf(path, sizeof path, "%s/c/truth.json", dir);
    char *b = tb_test_slurp(path);
    ok = a && b;
    const char *keys[4] = {"tau", "cd", "kd", "cl_beta"};
    for (int k = 0; k < 4 && ok; k++) ok = tb_test_json_num(a, keys[k]) == tb_test_json_num(b, keys[k]);
    free(a);
    free(b);
    CHECK(ok);
    return 0;
}

// A campaign that discovery settles (it names the current, nothing fits
// nearly as well): nothing is open, the plan is empty and says so, exit 0.
static int test_design_nothing_open(void)
{
    const char *dir = tb_test_tmpdir();
    char out[8192], path[1200];
    int rc = tb_test_capture(out, sizeof out, "'%s' synth --effect current --seed 1 --patterns 3 --duration 8 -o '%s/c' 2>&1 && "
                             "'%s' design '%s/c' -o '%s/plan.csv' --json '%s/plan.json' 2>&1",
                             tb_test_bin(), dir, tb_test_bin(), dir, dir, dir);
    fprintf(stderr, "%s", out);
    CHECK(rc == 0);
    CHECK(strstr(out, "nothing open") != NULL);
    snprintf(path, sizeof path, "%s/plan.csv", dir);
    tb_planned_trial *rows = NULL;
    int n = -1;
    tb_status st = tb_plan_read(path, &rows, &n); // no rows: an error of the reader, naming the file
    free(rows);
    CHECK(st == TB_ERR_INPUT && strstr(tb_last_error(), "no planned trials"));
    tb_clear_error();
    snprintf(path, sizeof path, "%s/plan.json", dir);
    char *j = tb_test_slurp(path);
    CHECK(j != NULL);
    int ok = strstr(j, "\"questions\": []") != NULL && strstr(j, "\"trials\": []") != NULL;
    free(j);
    CHECK(ok);
    return 0;
}

// --- the loop ------------------------------------------------------------------

// Writes the union of two manifests (sources made absolute) to `path`.
static int design_union(const char *a, const char *b, const char *path)
{
    FILE *f = fopen(path, "w");
    if (!f) return 1;
    fprintf(f, "trial,bias_deg,amp_deg,freq_hz,phase_deg,t_start,source,group,kind,start\n");
    const char *src[2] = {a, b};
    int rc = 0;
    for (int k = 0; k < 2 && rc == 0; k++) {
        tb_manifest m;
        if (tb_manifest_read(src[k], &m) || m.nerr) {
            rc = 1;
            break;
        }
        for (size_t i = 0; i < m.n; i++) {
            const tb_trial *t = &m.trials[i];
            fprintf(f, "%s,%.10g,%.10g,%.10g,", t->id, t->bias_deg, t->amp_deg, t->freq_hz);
            if (t->phase_given) fprintf(f, "%.10g", t->phase_deg);
            fprintf(f, ",%.10g,%s,%s,%s,%s\n", t->t_start_s, t->source, t->group,
                    t->kind == TB_TRIAL_FORWARD ? "forward" : "turn",
                    t->start == TB_START_REST ? "rest" : t->start == TB_START_MOVING ? "moving" : "");
        }
        tb_manifest_free(&m);
    }
    return fclose(f) || rc;
}

// The loop: the campaign (synth TRUTH SHAPE), its truth removed; design on
// the manifest alone; the planned trials made with the same truth (synth
// TRUTH --design: the same seed, effect and parameters, so the same base
// coefficients, which are drawn from the seed first); discovery on the union.
// *plan_json receives the design's JSON (free()).
#define DESIGN_SHAPE "--window 10-20:6 --patterns 4 --duration 30"
static int design_loop(const char *name, const char *truth, tb_discovery *d, tb_manifest *man, char **plan_json,
                       int *nplanned)
{
    char dir[1024], out[8192], path[1300], upath[1300];
    snprintf(dir, sizeof dir, "%s/%s", tb_test_tmpdir(), name);
    int rc = tb_test_capture(out, sizeof out, "mkdir -p '%s' && '%s' synth %s " DESIGN_SHAPE " -o '%s/c' 2>&1 && "
                             "rm '%s/c/truth.json' && '%s' design '%s/c' -n 8 -o '%s/plan.csv' --json '%s/plan.json' 2>&1",
                             dir, tb_test_bin(), truth, dir, dir, tb_test_bin(), dir, dir, dir);
    fprintf(stderr, "%s", out);
    CHECK(rc == 0);
    snprintf(path, sizeof path, "%s/plan.json", dir);
    CHECK((*plan_json = tb_test_slurp(path)) != NULL);
    snprintf(path, sizeof path, "%s/plan.csv", dir);
    tb_planned_trial *rows = NULL;
    CHECK_OK(tb_plan_read(path, &rows, nplanned));
    free(rows);
    rc = tb_test_capture(out, sizeof out, "'%s' synth %s --design '%s/plan.csv' -o '%s/n' 2>&1", tb_test_bin(), truth,
                         dir, dir);
    fprintf(stderr, "%s", out);
    CHECK(rc == 0);
    char ma[1200], mb[1200];
    snprintf(ma, sizeof ma, "%s/c/manifest.csv", dir);
    snprintf(mb, sizeof mb, "%s/n/manifest.csv", dir);
    snprintf(upath, sizeof upath, "%s/union.csv", dir);
    CHECK(design_union(ma, mb, upath) == 0);
    CHECK_OK(tb_manifest_read(upath, man));
    tb_discover_opts o = tb_discover_opts_default();
    o.max_steps = 1;
    o.stability = false;
    tb_status st = tb_discover(man, &o, d);
    if (st) tb_manifest_free(man);
    CHECK_OK(st);
    return 0;
}

// Every parameter of the named effect fitted and within 3 SE of the truth.
static int design_params_within(const tb_discovery *d, tb_effect_id e, const double *truth)
{
    const tb_candidate *ca = &d->cand[e];
    for (int i = 0; i < ca->np; i++) {
        fprintf(stderr, "  %s: %.6g +- %.3g (truth %.6g, %.2f SE)\n", tb_effect_param_name(e, i), ca->params[i],
                ca->params_se[i], truth[i], (ca->params[i] - truth[i]) / ca->params_se[i]);
        CHECK(isfinite(ca->params_se[i]) && ca->params_se[i] > 0);
        CHECK(fabs(ca->params[i] - truth[i]) <= 3 * ca->params_se[i]);
    }
    return 0;
}

// A real-shaped campaign (6 s windows of a robot swimming 10-20 s after it
// started, no phase recorded, 0.9 mm noise) hiding a bias-dependent drag:
// discovery finds it significant on the training trials but the held-out
// trials do not confirm it, so it names none. Eight trials of the plan, made
// with the same truth, and discovery on the union names it, with both
// parameters within 3 SE of the truth.
static int test_slow_design_loop_hidden_effect(void)
{
    if (tb_test_san()) SKIP("the design loops run in the normal build (the quick design tests run under the sanitizers)");
    const double truth[2] = {0.43, 4.7e-4};
    char args[512];
    snprintf(args, sizeof args, "--effect aoa_drag --params %g,%g --seed 42 --no-phase --noise-mm 0.9", truth[0], truth[1]);
    tb_discovery d;
    tb_manifest man;
    char *plan = NULL;
    int n = 0;
    int rc = design_loop("hidden", args, &d, &man, &plan, &n);
    if (rc) {
        free(plan);
        return rc;
    }
    // The first campaign left the effect open: a confirmation of aoa_drag.
    int ok = strstr(plan, "\"kind\": \"confirm\"") && strstr(plan, "\"name\": \"aoa_drag\"");
    free(plan);
    fprintf(stderr, "  %d planned trials; on the union discovery names %s (held-out reduction %.1f %%)\n", n,
            tb_effect_name(d.effect), d.cand[d.effect].reduction_pct);
    ok = ok && n <= 12 && d.effect == TB_EFFECT_AOA_DRAG && design_params_within(&d, TB_EFFECT_AOA_DRAG, truth) == 0;
    tb_discovery_free(&d);
    tb_manifest_free(&man);
    CHECK(ok);
    return 0;
}

// The same campaign hiding a flexible tail: the servo lag and the flexible
// tail are both significant on the training trials, their AICc 0.4 apart,
// and neither is confirmed held out. The plan separates them; on the union
// discovery names the flexible tail with gain and lag within 3 SE of the
// truth, and the servo lag is no longer indistinguishable from it.
static int test_slow_design_loop_separates(void)
{
    if (tb_test_san()) SKIP("the design loops run in the normal build (the quick design tests run under the sanitizers)");
    const double truth[2] = {0.7, 0.5};
    char args[512];
    snprintf(args, sizeof args, "--effect tail_flex --params %g,%g --seed 42 --no-phase --noise-mm 0.9", truth[0], truth[1]);
    tb_discovery d;
    tb_manifest man;
    char *plan = NULL;
    int n = 0;
    int rc = design_loop("separate", args, &d, &man, &plan, &n);
    if (rc) {
        free(plan);
        return rc;
    }
    int ok = strstr(plan, "\"name\": \"tail_flex vs servo_lag\"") != NULL;
    free(plan);
    fprintf(stderr, "  %d planned trials; on the union discovery names %s; AICc servo_lag - tail_flex %.0f\n", n,
            tb_effect_name(d.effect), d.cand[TB_EFFECT_SERVO_LAG].aicc - d.cand[TB_EFFECT_TAIL_FLEX].aicc);
    ok = ok && n <= 12 && d.effect == TB_EFFECT_TAIL_FLEX && !d.indist[TB_EFFECT_SERVO_LAG];
    ok = ok && design_params_within(&d, TB_EFFECT_TAIL_FLEX, truth) == 0;
    tb_discovery_free(&d);
    tb_manifest_free(&man);
    CHECK(ok);
    return 0;
}

// discover --design N puts the plan in its JSON (and the report shows it);
// design --from that JSON plans the same trials without a discovery of its own.
static int test_slow_design_from_json(void)
{
    const char *dir = tb_test_tmpdir();
    char out[8192], path[1200];
    int rc = tb_test_capture(out, sizeof out, "'%s' synth --effect aoa_drag --params 0.43,4.7e-4 --seed 42 " DESIGN_SHAPE
                             " --no-phase --noise-mm 0.9 -o '%s/c' 2>&1 && mkdir -p '%s/out/discover' && '%s' discover '%s/c' "
                             "--max-steps 1 --no-stability --design 4 --json -o '%s/out/discover/discover.json' --quiet 2>&1 && "
                             "'%s' design '%s/c' --from '%s/out/discover/discover.json' -n 4 -o '%s/plan.csv' 2>&1 && "
                             "'%s' report '%s/out' -o '%s/report.html' 2>&1",
                             tb_test_bin(), dir, dir, tb_test_bin(), dir, dir, tb_test_bin(), dir, dir, dir, tb_test_bin(), dir,
                             dir);
    fprintf(stderr, "%s", out);
    CHECK(rc == 0);
    snprintf(path, sizeof path, "%s/out/discover/discover.json", dir);
    char *js = tb_test_slurp(path), err[200];
    CHECK(js != NULL);
    tb_jv root;
    int prc = tb_jv_parse(js, &root, err, sizeof err);
    free(js);
    CHECK(prc == 0);
    const tb_jv *ts = tb_jv_get(tb_jv_get(&root, "design"), "trials");
    tb_planned_trial *rows = NULL;
    int n = 0;
    snprintf(path, sizeof path, "%s/plan.csv", dir);
    tb_status st = tb_plan_read(path, &rows, &n);
    int ok = st == TB_OK && ts && ts->type == TB_JV_ARR && ts->n == n && n == 4;
    for (int i = 0; ok && i < n; i++) {
        const tb_jv *t = &ts->items[i];
        ok = rows[i].bias_deg == tb_jv_num(tb_jv_get(t, "bias_deg")) && rows[i].amp_deg == tb_jv_num(tb_jv_get(t, "amp_deg")) &&
             rows[i].freq_hz == tb_jv_num(tb_jv_get(t, "freq_hz")) &&
             rows[i].record_from_s == tb_jv_num(tb_jv_get(t, "record_from_s"));
        if (!ok) fprintf(stderr, "  trial %d differs: %g %g %g %g\n", i, rows[i].bias_deg, rows[i].amp_deg, rows[i].freq_hz,
                         rows[i].record_from_s);
    }
    free(rows);
    tb_jv_free(&root);
    CHECK(ok);
    snprintf(path, sizeof path, "%s/report.html", dir);
    char *html = tb_test_slurp(path);
    CHECK(html != NULL);
    ok = strstr(html, "The trials to run next") && strstr(html, "confirms aoa_drag");
    free(html);
    CHECK(ok);
    return 0;
}

// design --compete: named steps told apart, a term and a coefficient law each
// fitted alone on the whole set; one competitor, or a name that is no step,
// is bad usage.
static int test_slow_design_compete(void)
{
    const char *dir = tb_test_tmpdir();
    char out[8192], path[1200];
    int rc = tb_test_capture(out, sizeof out, "'%s' design x.csv --compete current 2>&1", tb_test_bin());
    CHECK(rc == 2 && strstr(out, "two or more"));
    rc = tb_test_capture(out, sizeof out, "'%s' design x.csv --compete current,wind 2>&1", tb_test_bin());
    CHECK(rc == 2 && strstr(out, "--compete"));
    rc = tb_test_capture(out, sizeof out, "'%s' design x.csv --compete 'current,cd~wind' 2>&1", tb_test_bin());
    CHECK(rc == 2 && strstr(out, "COEF~FACTOR"));
    rc = tb_test_capture(out, sizeof out, "'%s' synth --effect current --seed 1 --patterns 3 --duration 8 -o '%s/c' 2>&1 && "
                         "'%s' design '%s/c' --compete 'current,yaw:r,cd~abs(bias)' -n 2 -o '%s/plan.csv' --json '%s/plan.json' 2>&1",
                         tb_test_bin(), dir, tb_test_bin(), dir, dir, dir);
    fprintf(stderr, "%s", out);
    CHECK(rc == 0);
    snprintf(path, sizeof path, "%s/plan.json", dir);
    char *j = tb_test_slurp(path);
    CHECK(j != NULL);
    int ok = strstr(j, "\"name\": \"current vs yaw:r\"") && strstr(j, "\"name\": \"current vs cd~abs(bias)\"");
    free(j);
    CHECK(ok);
    tb_planned_trial *rows = NULL;
    int n = 0;
    snprintf(path, sizeof path, "%s/plan.csv", dir);
    CHECK_OK(tb_plan_read(path, &rows, &n));
    ok = n == 2 && strstr(rows[0].reason, "separates current vs") != NULL;
    free(rows);
    CHECK(ok);
    // The report shows a plan written beside the discovery (OUTDIR/discover/design.json).
    rc = tb_test_capture(out, sizeof out, "mkdir -p '%s/out/discover' && cp '%s/plan.json' '%s/out/discover/design.json' && "
                         "'%s' discover '%s/c' --max-steps 1 --no-stability --json -o '%s/out/discover/discover.json' --quiet && "
                         "'%s' report '%s/out' -o '%s/report.html' 2>&1",
                         dir, dir, dir, tb_test_bin(), dir, dir, tb_test_bin(), dir, dir);
    if (rc) fprintf(stderr, "%s", out);
    CHECK(rc == 0);
    snprintf(path, sizeof path, "%s/report.html", dir);
    char *html = tb_test_slurp(path);
    CHECK(html != NULL);
    ok = strstr(html, "The trials to run next") && strstr(html, "separates current vs yaw:r");
    free(html);
    CHECK(ok);
    return 0;
}
