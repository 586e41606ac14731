// The model file (docs/formats.md, "Model file"): discover --model-out,
// --model FILE in sim and discover, and the reader's errors.
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "harness.h"
#include "jsonv.h"
#include "tailbeat/tailbeat.h"

// The 2-D RMS distance between a measured track (its samples after t_start)
// and a simulated one (sampled every dt from 0), linearly interpolated.
static double mf_rms(const tb_traj *meas, double t_start, const tb_traj *sim, double dt, size_t *n)
{
    const double *T = meas->col[TB_COL_T], *X = meas->col[TB_COL_X], *Y = meas->col[TB_COL_Y];
    const double *sx = sim->col[TB_COL_X], *sy = sim->col[TB_COL_Y];
    double ss = 0;
    *n = 0;
    for (size_t k = 0; k < meas->n; k++) {
        double t = T[k] - t_start;
        if (t < -1e-6 || !tb_traj_valid(meas, k)) continue;
        if (t < 0) t = 0;
        size_t j = (size_t)(t / dt);
        if (j + 1 >= sim->n) return NAN;
        double a = t / dt - (double)j;
        double mx = sx[j] + a * (sx[j + 1] - sx[j]), my = sy[j] + a * (sy[j + 1] - sy[j]);
        ss += (X[k] - mx) * (X[k] - mx) + (Y[k] - my) * (Y[k] - my);
        (*n)++;
    }
    return *n ? sqrt(ss / (double)*n) : NAN;
}

// One trial simulated by `sim --model` (or with `extra` options instead)
// from discovery's fitted start: its RMS error against the measured track.
static double mf_sim_rms(const char *dir, const char *model_opt, const tb_trial *row, const tb_jv *tr)
{
    const tb_jv *from = tb_jv_get(tr, "sim_from");
    if (!from || from->type != TB_JV_ARR || from->n != 6) return NAN;
    char f[512] = "";
    for (int q = 0; q < 6; q++)
        snprintf(f + strlen(f), sizeof f - strlen(f), "%s%.12g", q ? "," : "", tb_jv_num(&from->items[q]));
    const double dt = 0.002;
    tb_traj meas, sim;
    if (tb_traj_read(row->source, &meas) || meas.n < 2) return NAN;
    const double t_end = meas.col[TB_COL_T][meas.n - 1] - row->t_start_s + 0.1;
    if (tb_test_sh("'%s' sim %s --bias-deg %.12g --amp-deg %.12g --freq-hz %.12g --phase-deg %.12g --from %s "
                   "--t-end %.12g --dt %g -o '%s/sim.csv'", tb_test_bin(), model_opt, row->bias_deg, row->amp_deg,
                   row->freq_hz, tb_jv_num(tb_jv_get(tr, "phase_deg")), f, t_end, dt, dir) != 0) {
        tb_traj_free(&meas);
        return NAN;
    }
    char sp[1100];
    snprintf(sp, sizeof sp, "%s/sim.csv", dir);
    if (tb_traj_read(sp, &sim)) {
        tb_traj_free(&meas);
        return NAN;
    }
    size_t n;
    double rms = mf_rms(&meas, row->t_start_s, &sim, dt, &n);
    tb_traj_free(&meas);
    tb_traj_free(&sim);
    return rms;
}

// discover --model-out writes the extended model (here the base model and a
// hidden current); sim --model FILE from a trial's fitted start
// (sim_from, phase_deg) reproduces discovery's own fitted track: its RMS
// error to the data is discovery's rms_best_m for that trial, to well under
// a micrometre, on a training and on a held-out trial. The same simulation
// with the file's current overridden by --current 0,0 misses by more (by
// millimetres on the training trial), and discover
// --model FILE takes the file as its starting model.
static int test_discover_model_file_reproduces_fit(void)
{
    const char *d = tb_test_tmpdir();
    CHECK(tb_test_sh("'%s' synth --effect current --seed 3 --patterns 2 --reps 2 --duration 6 -o '%s/c' 2>/dev/null",
                     tb_test_bin(), d) == 0);
    CHECK(tb_test_sh("'%s' discover '%s/c' --max-steps 1 --no-stability --quiet --model-out '%s/m.ini' --json -o '%s/d.json'",
                     tb_test_bin(), d, d, d) == 0);
    char path[1100];
    snprintf(path, sizeof path, "%s/d.json", d);
    char *json = tb_test_slurp(path);
    CHECK(json != NULL);
    tb_jv j;
    char err[160];
    int ok = tb_jv_parse(json, &j, err, sizeof err) == 0;
    free(json);
    if (!ok) fprintf(stderr, "  %s\n", err);
    CHECK(ok);
    snprintf(path, sizeof path, "%s/c/manifest.csv", d);
    tb_manifest man;
    if (tb_manifest_read(path, &man)) {
        tb_jv_free(&j);
        CHECK(0);
    }
    const tb_jv *trials = tb_jv_get(&j, "trials");
    ok = trials && trials->type == TB_JV_ARR && trials->n == 4;
    char model_opt[1200], no_current[1300];
    snprintf(model_opt, sizeof model_opt, "--model '%s/m.ini'", d);
    snprintf(no_current, sizeof no_current, "%s --current 0,0", model_opt);
    int checked[2] = {0, 0};
    for (int i = 0; ok && i < trials->n; i++) {
        const tb_jv *tr = &trials->items[i];
        const char *id = tb_jv_str(tb_jv_get(tr, "trial"));
        int held = tb_jv_true(tb_jv_get(tr, "heldout"));
        if (!id || checked[held]) continue;
        const tb_trial *row = NULL;
        for (size_t k = 0; k < (size_t)man.n; k++)
            if (strcmp(man.trials[k].id, id) == 0) row = &man.trials[k];
        if (!row) { ok = 0; break; }
        double want = tb_jv_num(tb_jv_get(tr, "rms_best_m"));
        double got = mf_sim_rms(d, model_opt, row, tr), bare = mf_sim_rms(d, no_current, row, tr);
        fprintf(stderr, "  %s (%s): sim --model %.4f mm, discovery %.4f mm, without its current %.4f mm\n", id,
                held ? "held out" : "training", 1e3 * got, 1e3 * want, 1e3 * bare);
        ok &= fabs(got - want) < 2e-6 && bare > want && (held || bare - want > 1e-3);
        checked[held] = 1;
    }
    ok &= checked[0] && checked[1];
    tb_manifest_free(&man);
    tb_jv_free(&j);
    CHECK(ok);
    // The file is a starting model for discover too.
    CHECK(tb_test_sh("'%s' discover '%s/c' --model '%s/m.ini' --max-steps 1 --no-stability --quiet -o '%s/again.txt'",
                     tb_test_bin(), d, d, d) == 0);
    // Its text gives the current in mm/s, the extended model in words, and never "nan".
    snprintf(path, sizeof path, "%s/again.txt", d);
    char *text = tb_test_slurp(path);
    CHECK(text != NULL);
    ok = strstr(text, "vx = ") && strstr(text, " mm/s") && strstr(text, "extended model:") &&
         strstr(text, "with a uniform water current") && !strstr(text, "nan") && strstr(text, "stability not computed");
    if (!ok) fprintf(stderr, "%s", text);
    free(text);
    CHECK(ok);
    return 0;
}

// The reader: the robot, the variant and every effect read back as written;
// a repeated term is a list; bad lines are named with file and line.
static int test_model_file_roundtrip_and_errors(void)
{
    const char *d = tb_test_tmpdir();
    tb_robot r = tb_robot_default();
    r.cd = 0.31;
    r.tail_depth_m = 0.027;
    tb_model_opts o = tb_model_opts_default();
    o.drag = TB_DRAG_ADAPTED;
    o.body_motion = false;
    o.fx.current_vx_mps = 0.0031;
    o.fx.current_vy_mps = -0.002;
    o.fx.servo_tau_s = 0.08;
    o.fx.bias_offset_rad = 2 * M_PI / 180;
    o.fx.timebase_scale = 1.01;
    tb_term t1, t2;
    CHECK_OK(tb_term_parse("sway:v*abs(v)=-0.8", &t1));
    CHECK_OK(tb_term_parse("yaw:1=3e-5", &t2));
    CHECK_OK(tb_effects_add_term(&o.fx, &t1));
    CHECK_OK(tb_effects_add_term(&o.fx, &t2));
    o.fx.law[o.fx.nlaws++] = (tb_law){.coef = TB_LAW_KD, .factor = TB_LAW_AMP2, .c1 = 2.5e-3};
    char path[1100];
    snprintf(path, sizeof path, "%s/m.ini", d);
    FILE *f = fopen(path, "w");
    CHECK(f != NULL);
    tb_model_file_write(f, &r, &o);
    fclose(f);
    tb_robot r2;
    tb_model_opts o2;
    CHECK_OK(tb_model_file_load(path, &r2, &o2));
    CHECK_NEAR(r2.cd, 0.31, 1e-12);
    CHECK_NEAR(r2.tail_depth_m, 0.027, 1e-12);
    CHECK(o2.drag == TB_DRAG_ADAPTED && o2.lift == TB_LIFT_BETA && !o2.body_motion);
    CHECK_NEAR(o2.fx.current_vx_mps, 0.0031, 1e-12);
    CHECK_NEAR(o2.fx.current_vy_mps, -0.002, 1e-12);
    CHECK_NEAR(o2.fx.servo_tau_s, 0.08, 1e-12);
    CHECK_NEAR(o2.fx.bias_offset_rad, 2 * M_PI / 180, 1e-12);
    CHECK_NEAR(o2.fx.timebase_scale, 1.01, 1e-12);
    CHECK(o2.fx.nterms == 2 && tb_term_same(&o2.fx.term[0], &t1) && tb_term_same(&o2.fx.term[1], &t2));
    CHECK_NEAR(o2.fx.term[0].coef, -0.8, 1e-12);
    CHECK(o2.fx.nlaws == 1 && o2.fx.law[0].coef == TB_LAW_KD && o2.fx.law[0].factor == TB_LAW_AMP2);
    CHECK_NEAR(o2.fx.law[0].c1, 2.5e-3, 1e-15);
    // Errors name the file and the line; the CLI exits 1.
    static const struct { const char *text, *msg; } BAD[] = {
        {"[extension]\ncurrent = 0.01\n", ":2: [extension] current: expected 2 numbers"},
        {"[extension]\nterm = sway:v*abz(v)=1\n", ":2: [extension] term 'v*abz(v)'"},
        {"[extension]\nterm = sway:v\n", "expected EQ:TERM=COEF"},
        {"[model]\ndrag = constant\n", ":2: [model] drag must be fixed or adapted"},
        {"[extension]\nservo_tau = -1\n", "servo tau must be >= 0"},
        {"[extension]\nwind = 1\n", ":2: unknown key 'wind' in [extension]"},
        {"[hydro]\ncd = 0.2\ncd = 0.3\n", ":3: [hydro] cd given twice"},
        {"[extension]\nlaw = cd~speed=0.1\n", ":2: [extension] law 'cd~speed=0.1': expected COEF~FACTOR=C1"},
        {"[extension]\nlaw = cd~amp=0.1\nlaw = cd~amp=0.2\n", ":3: [extension] law cd~amp given twice"},
        {"[extension]\nlaw = tail_depth~amp=-1\n", "makes the tail depth"},
    };
    for (size_t k = 0; k < sizeof BAD / sizeof BAD[0]; k++) {
        f = fopen(path, "w");
        CHECK(f != NULL);
        fputs(BAD[k].text, f);
        fclose(f);
        tb_status st = tb_model_file_load(path, &r2, &o2);
        const char *e = tb_last_error();
        if (st == TB_OK || !strstr(e, BAD[k].msg) || !strstr(e, "m.ini"))
            fprintf(stderr, "  case %zu: status %d, message '%s' (want '%s')\n", k, st, e, BAD[k].msg);
        CHECK(st == TB_ERR_INPUT && strstr(e, BAD[k].msg) && strstr(e, "m.ini"));
    }
    CHECK(tb_test_sh("'%s' sim --model '%s' --bias-deg 20 --amp-deg 20 --freq-hz 1 -o /dev/null 2>/dev/null",
                     tb_test_bin(), path) == 1);
    return 0;
}

// Discovery's numbers for a reader: effect parameters in their units with
// the SE's precision, a term's coefficient unit from its factors (N per
// unit of the product; N m in yaw), and the equations with the terms.
static int test_discover_units_and_equations(void)
{
    char b[256];
    CHECK(strcmp(tb_effect_param_text(TB_EFFECT_CURRENT, 0, 0.00265802, 2.3e-5, b, sizeof b), "2.658 \xc2\xb1 0.023 mm/s") == 0);
    CHECK(strcmp(tb_effect_param_text(TB_EFFECT_SERVO_LAG, 0, 0.0812, 0.004, b, sizeof b), "81.2 \xc2\xb1 4.0 ms") == 0);
    CHECK(strcmp(tb_effect_param_text(TB_EFFECT_BIAS_OFFSET, 0, 2 * M_PI / 180, 0.1 * M_PI / 180, b, sizeof b),
                 "2.00 \xc2\xb1 0.10 deg") == 0);
    CHECK(strcmp(tb_effect_param_text(TB_EFFECT_TIMEBASE, 0, 1.0123, NAN, b, sizeof b), "1.01") == 0);
    static const struct { const char *term, *unit; } U[] = {
        {"sway:v*abs(v)", "N s\xc2\xb2/m\xc2\xb2"}, {"yaw:r", "N m s/rad"}, {"surge:u*alphadot", "N s\xc2\xb2/(m rad)"},
        {"yaw:1", "N m"}, {"sway:alpha", "N/rad"}, {"yaw:u*v", "N s\xc2\xb2/m"},
    };
    for (size_t k = 0; k < sizeof U / sizeof U[0]; k++) {
        tb_term t;
        CHECK_OK(tb_term_parse(U[k].term, &t));
        tb_term_coef_unit(&t, b, sizeof b);
        if (strcmp(b, U[k].unit) != 0) fprintf(stderr, "  %s: '%s', want '%s'\n", U[k].term, b, U[k].unit);
        CHECK(strcmp(b, U[k].unit) == 0);
    }
    tb_term t[3];
    CHECK_OK(tb_term_parse("surge:u*alphadot=-0.0042", &t[0]));
    CHECK_OK(tb_term_parse("sway:1=5e-4", &t[1]));
    CHECK_OK(tb_term_parse("surge:abs(u)*u=0.5", &t[2]));
    const double se[3] = {0.0003, 1e-5, 0.02};
    tb_term_equation(TB_EQ_SURGE, t, se, 3, b, sizeof b);
    fprintf(stderr, "  %s\n", b);
    CHECK(strcmp(b, "m1 du/dt = (5) - (4.20 \xc2\xb1 0.30) \xc3\x97 10\xe2\x81\xbb\xc2\xb3 N s\xc2\xb2/(m rad) \xc2\xb7 u*alphadot"
                    " + 0.500 \xc2\xb1 0.020 N s\xc2\xb2/m\xc2\xb2 \xc2\xb7 u*abs(u)") == 0);
    tb_term_equation(TB_EQ_YAW, t, se, 3, b, sizeof b);
    CHECK(strcmp(b, "J3 dr/dt = (7)") == 0);
    return 0;
}

// Campaigns too small for their held-out test are refused with what is
// needed; one whose resampling cannot run is discovered with a warning
// (stability "not computed"); the text always says how the campaign was
// split, and never prints "nan".
static int test_discover_small_campaign_split(void)
{
    const char *d = tb_test_tmpdir(), *b = tb_test_bin();
    static const struct { int patterns, reps, rc; const char *say, *err; } C[] = {
        {1, 2, 1, NULL, "leave 1 training trial: at least 2 are needed"},
        {2, 1, 1, NULL, "leaving one pattern out leaves 1 training trial, and at least 2 are needed"},
        {1, 3, 0, "split: 3 trials, by repetition: 2 training, 1 held out", "warning: stability not computed"},
        {3, 1, 0, "split: 3 trials, by pattern: leave one pattern out, each of the 3 patterns held out in turn", NULL},
    };
    for (size_t k = 0; k < sizeof C / sizeof C[0]; k++) {
        CHECK(tb_test_sh("'%s' synth --effect current --seed 7 --patterns %d --reps %d --duration 6 -o '%s/s%zu' 2>/dev/null",
                         b, C[k].patterns, C[k].reps, d, k) == 0);
        // The resampling is asked for only where it is the point (1 x 3).
        int rc = tb_test_sh("'%s' discover '%s/s%zu' --max-steps 1 --quiet --effects current,servo_lag %s > '%s/o%zu.txt' "
                            "2> '%s/e%zu.txt'", b, d, k, C[k].patterns == 1 && C[k].reps == 3 ? "" : "--no-stability", d, k,
                            d, k);
        char p[1100];
        snprintf(p, sizeof p, "%s/o%zu.txt", d, k);
        char *out = tb_test_slurp(p);
        snprintf(p, sizeof p, "%s/e%zu.txt", d, k);
        char *err = tb_test_slurp(p);
        int ok = out && err && rc == C[k].rc && (!C[k].say || strstr(out, C[k].say)) && (!C[k].err || strstr(err, C[k].err)) &&
                 !strstr(out, "nan") && (C[k].rc != 0 || !C[k].err || strstr(out, "stability not computed"));
        if (!ok) fprintf(stderr, "  %d x %d: exit %d (want %d)\n  stderr: %s  stdout: %.400s\n", C[k].patterns, C[k].reps, rc,
                         C[k].rc, err ? err : "?", out ? out : "?");
        free(out);
        free(err);
        CHECK(ok);
    }
    return 0;
}

// The model file D/MODEL.ini that discover wrote with its D/RESULT.json for
// the campaign D/CAMP holds each of `keys`, and `sim --model` with each
// trial's sim_from reproduces discovery's fitted track (rms_best_m) to 2 um.
static int mf_model_reproduces(const char *d, const char *camp, const char *model, const char *result, int ntrials,
                               const char *const *keys)
{
    char path[1100];
    snprintf(path, sizeof path, "%s/%s.ini", d, model);
    char *ini = tb_test_slurp(path);
    CHECK(ini != NULL);
    int ok = 1;
    for (int k = 0; keys[k]; k++) ok = ok && strstr(ini, keys[k]) != NULL;
    if (!ok) fprintf(stderr, "%s", ini);
    free(ini);
    CHECK(ok);
    snprintf(path, sizeof path, "%s/%s.json", d, result);
    char *json = tb_test_slurp(path);
    CHECK(json != NULL);
    tb_jv j;
    char err[160];
    ok = tb_jv_parse(json, &j, err, sizeof err) == 0;
    free(json);
    CHECK(ok);
    snprintf(path, sizeof path, "%s/%s/manifest.csv", d, camp);
    tb_manifest man;
    if (tb_manifest_read(path, &man)) {
        tb_jv_free(&j);
        CHECK(0);
    }
    const tb_jv *trials = tb_jv_get(&j, "trials");
    ok = trials && trials->type == TB_JV_ARR && trials->n == ntrials;
    char model_opt[1200];
    snprintf(model_opt, sizeof model_opt, "--model '%s/%s.ini'", d, model);
    for (int i = 0; ok && i < trials->n; i++) {
        const tb_jv *tr = &trials->items[i];
        const char *id = tb_jv_str(tb_jv_get(tr, "trial"));
        const tb_trial *row = NULL;
        for (size_t k = 0; id && k < (size_t)man.n; k++)
            if (strcmp(man.trials[k].id, id) == 0) row = &man.trials[k];
        if (!row) { ok = 0; break; }
        double want = tb_jv_num(tb_jv_get(tr, "rms_best_m")), got = mf_sim_rms(d, model_opt, row, tr);
        if (!(fabs(got - want) < 2e-6)) {
            fprintf(stderr, "  %s: sim --model %.4f mm, discovery %.4f mm\n", id, 1e3 * got, 1e3 * want);
            ok = 0;
        }
    }
    tb_manifest_free(&man);
    tb_jv_free(&j);
    CHECK(ok);
    return 0;
}

// A model with a term: a hidden current and a constant sway force are found
// (current, then sway:1); the model file holds both, and sim --model
// reproduces discovery's fitted track of every trial from its sim_from.
static int test_discover_model_file_with_term(void)
{
    const char *d = tb_test_tmpdir(), *b = tb_test_bin();
    CHECK(tb_test_sh("'%s' synth --effect current --term sway:1=5e-4 --seed 5 --patterns 3 --reps 2 --duration 8 -o '%s/c' "
                     "2>/dev/null", b, d) == 0);
    CHECK(tb_test_sh("'%s' discover '%s/c' --max-steps 2 --no-stability --quiet --effects current,servo_lag --terms "
                     "'sway:1,yaw:1,surge:u*alphadot' --model-out '%s/m.ini' --json -o '%s/d.json'", b, d, d, d) == 0);
    return mf_model_reproduces(d, "c", "m", "d", 6, (const char *[]){"\ncurrent = ", "\nterm = sway:1=", NULL});
}

// A coefficient law in the model file: a drag law in the amplitude hidden,
// named (step kind law), written as `law = cd~amp=C1` beside the robot's
// c0, and `sim --model` reproduces discovery's fitted tracks with it.
static int test_discover_model_file_with_law(void)
{
    const char *d = tb_test_tmpdir(), *b = tb_test_bin();
    CHECK(tb_test_sh("'%s' synth --law cd:amp=0.3 --seed 3 --patterns 6 --duration 10 --noise-mm 0.5 -o '%s/l' 2>/dev/null", b,
                     d) == 0);
    CHECK(tb_test_sh("'%s' discover '%s/l' --max-steps 1 --no-stability --no-per-pattern --quiet --model-out '%s/ml.ini' "
                     "--json -o '%s/dl.json'", b, d, d, d) == 0);
    char path[1100];
    snprintf(path, sizeof path, "%s/dl.json", d);
    char *json = tb_test_slurp(path);
    CHECK(json != NULL);
    int law = strstr(json, "\"kind\": \"law\"") != NULL;
    free(json);
    if (!law) fprintf(stderr, "  discovery named no law\n");
    CHECK(law);
    return mf_model_reproduces(d, "l", "ml", "dl", 12, (const char *[]){"\nlaw = cd~amp=", NULL});
}