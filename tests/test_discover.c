// Model discovery: synthetic campaigns with one hidden effect (the truth is
// read here, by the test, from truth.json; discovery only sees the manifest
// and the trajectories), campaigns with none (false-alarm rate measured over
// seeds), a design that cannot reveal an effect, a single-frequency design
// that confounds two, and the real tanlab-koopman trajectories.
#include <sys/stat.h>

#include "harness.h"
#include "effects.h"
#include "jsonv.h"
#include "trajfit.h"

// --- small JSON helpers (the result is read as text, as a user's script would) ---

// The text of the JSON value that follows "key": after position `from`.
static const char *dz_after(const char *json, const char *key)
{
    char pat[128];
    snprintf(pat, sizeof pat, "\"%s\"", key);
    const char *p = strstr(json, pat);
    return p ? p + strlen(pat) : NULL;
}

static int dz_json_str(const char *json, const char *key, char *out, size_t cap)
{
    const char *p = dz_after(json, key);
    out[0] = '\0';
    if (!p) return 1;
    p = strchr(p, '"');
    if (!p) return 1;
    const char *e = strchr(p + 1, '"');
    if (!e) return 1;
    size_t n = (size_t)(e - p - 1) < cap - 1 ? (size_t)(e - p - 1) : cap - 1;
    memcpy(out, p + 1, n);
    out[n] = '\0';
    return 0;
}

// Number for `key` inside the object that follows "obj":.
static double dz_json_in(const char *json, const char *obj, const char *key)
{
    const char *p = dz_after(json, obj);
    return p ? tb_test_json_num(p, key) : NAN;
}

// True when the array "arr": [...] mentions "name".
static int dz_json_array_has(const char *json, const char *arr, const char *name)
{
    const char *p = dz_after(json, arr);
    if (!p) return 0;
    p = strchr(p, '[');
    if (!p) return 0;
    // The array ends at the bracket that closes it (strings hold no brackets).
    int depth = 0;
    const char *e = p;
    for (; *e; e++) {
        if (*e == '[') depth++;
        else if (*e == ']' && --depth == 0) break;
    }
    char pat[128];
    snprintf(pat, sizeof pat, "\"%s\"", name);
    const char *hit = strstr(p, pat);
    return hit && hit < e;
}

// Generates a campaign with the real binary and runs discovery on its files;
// result JSON in *json (malloc'd), truth JSON in *truth.
static int dz_run(const char *synth_args, const char *disc_args, char **json, char **truth)
{
    const char *dir = tb_test_tmpdir();
    static int k;
    char camp[1024], res[1100], tp[1100];
    snprintf(camp, sizeof camp, "%s/camp%d", dir, ++k);
    snprintf(res, sizeof res, "%s/result.json", camp);
    snprintf(tp, sizeof tp, "%s/truth.json", camp);
    if (tb_test_sh("'%s' synth %s -o '%s' 2>/dev/null", tb_test_bin(), synth_args, camp) != 0) {
        fprintf(stderr, "  synth %s failed\n", synth_args);
        return 1;
    }
    // Discovery sees the manifest and trajectories only: hide the truth from it.
    char hidden[1200];
    snprintf(hidden, sizeof hidden, "%s/../truth_camp%d.json", camp, k);
    if (rename(tp, hidden) != 0) return 1;
    int rc = tb_test_sh("'%s' discover '%s/manifest.csv' --json %s -o '%s'", tb_test_bin(), camp, disc_args, res);
    if (rc != 0) {
        fprintf(stderr, "  discover exited with %d\n", rc);
        return 1;
    }
    *json = tb_test_slurp(res);
    *truth = tb_test_slurp(hidden);
    return !*json || !*truth;
}

static void dz_print(const char *what, const char *json)
{
    char eff[64];
    dz_json_str(json, "effect", eff, sizeof eff);
    fprintf(stderr, "  %s: effect %s, held-out %.2f -> %.2f mm (%.1f %%)\n", what, eff,
            1e3 * dz_json_in(json, "gain", "heldout_rms_before"), 1e3 * dz_json_in(json, "gain", "heldout_rms_after"),
            dz_json_in(json, "gain", "reduction_pct"));
}

// The leading step's model confidence set (`confidence_set`) is what it
// says: best AICc first from 0, every member within the margin of 6, Akaike
// weights summing to 1, exactly one member taken and it the extension's
// first step, and a set of more than one member listed as
// `indistinguishable`. An empty set only without an extension step that
// the forward pass took (0, or 1 with what is wrong).
static int dz_conf_set_ok(const char *json)
{
    char err[200];
    tb_jv root;
    if (tb_jv_parse(json, &root, err, sizeof err)) {
        fprintf(stderr, "  discover's JSON: %s\n", err);
        return 1;
    }
    const tb_jv *cs = tb_jv_get(&root, "confidence_set"), *ext = tb_jv_get(&root, "extension");
    const tb_jv *ind = tb_jv_get(&root, "indistinguishable");
    int bad = !cs || cs->type != TB_JV_ARR || !ext || ext->type != TB_JV_ARR || !ind || ind->type != TB_JV_ARR;
    double wsum = 0, prev = -1;
    int taken = -1;
    for (int i = 0; !bad && i < cs->n; i++) {
        const tb_jv *m = &cs->items[i];
        double da = tb_jv_num(tb_jv_get(m, "daicc")), w = tb_jv_num(tb_jv_get(m, "weight"));
        bad = !(da >= prev) || !(da < 6) || (i == 0 && da != 0) || !(w > 0 && w <= 1) || !tb_jv_str(tb_jv_get(m, "step"));
        prev = da;
        wsum += w;
        if (tb_jv_true(tb_jv_get(m, "taken"))) taken = taken < 0 ? i : -2;
        bool listed = cs->n < 2;
        for (int k = 0; !bad && !listed && k < ind->n; k++)
            listed = tb_jv_str(&ind->items[k]) && strcmp(tb_jv_str(&ind->items[k]), tb_jv_str(tb_jv_get(m, "step"))) == 0;
        bad = bad || !listed;
    }
    if (!bad && cs->n > 0) {
        bad = !(fabs(wsum - 1) < 1e-9) || taken < 0 || ext->n < 1;
        if (!bad) { // the taken member is the extension's first step, by the name the step's fields make
            const tb_jv *s0 = &ext->items[0];
            const char *kind = tb_jv_str(tb_jv_get(s0, "kind")), *tk = tb_jv_str(tb_jv_get(&cs->items[taken], "step"));
            char name[128] = "";
            if (kind && strcmp(kind, "effect") == 0) snprintf(name, sizeof name, "%s", tb_jv_str(tb_jv_get(s0, "effect")));
            else if (kind && strcmp(kind, "term") == 0)
                snprintf(name, sizeof name, "%s:%s", tb_jv_str(tb_jv_get(s0, "equation")), tb_jv_str(tb_jv_get(s0, "term")));
            bad = kind && strcmp(kind, "law") != 0 && strcmp(name, tk) != 0;
            if (bad) fprintf(stderr, "  confidence set takes %s, the extension's first step is %s\n", tk, name);
        }
    }
    fprintf(stderr, "  confidence set of the leading step: %d member%s%s\n", cs ? cs->n : 0, cs && cs->n == 1 ? "" : "s",
            bad ? " (INCONSISTENT)" : "");
    tb_jv_free(&root);
    return bad;
}

// Requires the named effect, every parameter within 3 SE of the truth, and
// a held-out error reduction.
// The convergence counts add up: the totals are the kinds' sums, no kind
// has more converged or capped fits than fits, the base model was fitted,
// and with no resamples no fold was (docs/formats.md "Convergence").
static int dz_convergence_ok(const char *json, bool stability)
{
    char err[200];
    tb_jv root;
    if (tb_jv_parse(json, &root, err, sizeof err)) {
        fprintf(stderr, "  discover's JSON: %s\n", err);
        return 1;
    }
    const tb_jv *cv = tb_jv_get(&root, "convergence"), *bk = cv ? tb_jv_get(cv, "by_kind") : NULL;
    static const char *const KINDS[] = {"base", "candidates", "steps", "screening", "heldout", "folds", "other"};
    const char *const FIELDS[3] = {"fits", "converged", "at_cap"};
    double sum[3] = {0}, tot[3];
    int bad = !bk || bk->type != TB_JV_OBJ || bk->n != 7;
    for (int q = 0; q < 3 && !bad; q++) tot[q] = tb_jv_num(tb_jv_get(cv, FIELDS[q]));
    for (int k = 0; k < 7 && !bad; k++) {
        const tb_jv *e = tb_jv_get(bk, KINDS[k]);
        double v[3];
        for (int q = 0; q < 3; q++) sum[q] += v[q] = e ? tb_jv_num(tb_jv_get(e, FIELDS[q])) : NAN;
        bad = !e || !(v[1] + v[2] <= v[0]) || (k == 0 && !(v[0] >= 1)) || (k == 5 && !stability && v[0] != 0);
        if (!bad && v[0] > 0) fprintf(stderr, "  %s: %g fits, %g converged, %g at the cap\n", KINDS[k], v[0], v[1], v[2]);
    }
    for (int q = 0; q < 3 && !bad; q++) bad = sum[q] != tot[q];
    if (!bad) bad = !(fabs(tb_jv_num(tb_jv_get(cv, "fraction")) - tot[1] / tot[0]) < 1e-9);
    if (bad) fprintf(stderr, "  the convergence counts do not add up\n");
    tb_jv_free(&root);
    return bad;
}

static int dz_check_effect(const char *effect, const char *synth_extra, const char *disc_args)
{
    char sargs[512], *json = NULL, *truth = NULL;
    // The same campaign under the sanitizers: a smaller one cannot reveal
    // every effect, and the test would then check nothing.
    snprintf(sargs, sizeof sargs, "--effect %s %s --duration 12", effect, synth_extra);
    if (dz_run(sargs, disc_args, &json, &truth)) { free(json); free(truth); return 1; }
    char eff[64];
    dz_json_str(json, "effect", eff, sizeof eff);
    dz_print(effect, json);
    int ok = strcmp(eff, effect) == 0;
    if (!ok) fprintf(stderr, "  named '%s', hidden '%s'\n", eff, effect);
    tb_effect_id id;
    tb_effect_parse(effect, &id);
    for (int i = 0; ok && i < tb_effect_nparams(id); i++) {
        const char *pn = tb_effect_param_name(id, i);
        double v = dz_json_in(json, "params", pn), se = dz_json_in(json, "params_se", pn);
        double t = dz_json_in(truth, "params", pn);
        fprintf(stderr, "  %s: fitted %.6g +- %.2g, truth %.6g (%.2f SE)\n", pn, v, se, t, (v - t) / se);
        if (!(fabs(v - t) <= 3 * se)) ok = 0;
    }
    double red = dz_json_in(json, "gain", "reduction_pct");
    if (!(red > 0)) ok = 0;
    if (dz_conf_set_ok(json)) ok = 0;
    if (dz_convergence_ok(json, strstr(disc_args, "--no-stability") == NULL)) ok = 0;
    free(json);
    free(truth);
    CHECK(ok);
    return 0;
}

// --- tests ----------------------------------------------------------------------

// Effect names and parameter mapping follow docs/formats.md.
static int test_discover_effect_table(void)
{
    const char *names[] = {"none", "current", "servo_lag", "bias_offset", "aoa_drag", "linear_drag", "tail_flex", "timebase"};
    const int np[] = {0, 2, 1, 1, 2, 1, 2, 1};
    for (int e = 0; e < TB_EFFECT_COUNT; e++) {
        CHECK(strcmp(tb_effect_name((tb_effect_id)e), names[e]) == 0);
        CHECK(tb_effect_nparams((tb_effect_id)e) == np[e]);
        tb_effect_id id;
        CHECK_OK(tb_effect_parse(names[e], &id));
        CHECK(id == (tb_effect_id)e);
    }
    tb_effect_id id;
    CHECK(tb_effect_parse("servo", &id) == TB_ERR_INPUT);
    tb_effects fx = tb_effects_none();
    double p[2] = {0.004, -0.002};
    tb_effect_set(TB_EFFECT_CURRENT, p, &fx);
    CHECK(fx.current_vx_mps == 0.004 && fx.current_vy_mps == -0.002);
    double q[2] = {0.8, 0.3};
    tb_effect_set(TB_EFFECT_TAIL_FLEX, q, &fx);
    CHECK(fx.flex_gain == 0.8 && fx.flex_lag_rad == 0.3 && fx.current_vx_mps == 0.004);
    CHECK(strcmp(tb_effect_param_name(TB_EFFECT_AOA_DRAG, 1), "kd1") == 0);
    CHECK(strcmp(tb_effect_param_name(TB_EFFECT_TIMEBASE, 0), "scale") == 0);
    return 0;
}

// What a design can reveal, on hand-made patterns (no data needed): turns one
// way only hide a servo zero offset, one |bias| hides bias-dependent drag, no
// tail beat hides a servo lag; a forward trial, a second |bias| or a tail beat
// restore them. Each case is argued in the effect's reason.
static int test_discover_design_identifiability(void)
{
    dz_trial tr[3];
    memset(tr, 0, sizeof tr);
    dz_campaign c = {.n = 3, .tr = tr};
    const int idx[3] = {0, 1, 2};
    char why[320];
    const double pos[3] = {20, 20, 20};
    for (int i = 0; i < 3; i++) tr[i].pat = tb_pattern_deg(pos[i], 20, 1.0);
    CHECK(!dz_effect_identifiable(&c, idx, 3, TB_EFFECT_BIAS_OFFSET, why, sizeof why) && strstr(why, "positive"));
    CHECK(!dz_effect_identifiable(&c, idx, 3, TB_EFFECT_AOA_DRAG, why, sizeof why) && strstr(why, "same |bias|"));
    CHECK(dz_effect_identifiable(&c, idx, 3, TB_EFFECT_SERVO_LAG, why, sizeof why) && why[0] == '\0');
    CHECK(dz_effect_identifiable(&c, idx, 3, TB_EFFECT_CURRENT, why, sizeof why));
    // Mirror turns (-20, 20) still have one |bias| but reveal the offset.
    tr[1].pat = tb_pattern_deg(-20, 20, 1.0);
    CHECK(dz_effect_identifiable(&c, idx, 3, TB_EFFECT_BIAS_OFFSET, why, sizeof why));
    CHECK(!dz_effect_identifiable(&c, idx, 3, TB_EFFECT_AOA_DRAG, why, sizeof why));
    // Only the first trial counts when the index list says so.
    CHECK(!dz_effect_identifiable(&c, idx, 1, TB_EFFECT_BIAS_OFFSET, why, sizeof why));
    tr[2].pat = tb_pattern_deg(35, 20, 1.0);
    CHECK(dz_effect_identifiable(&c, idx, 3, TB_EFFECT_AOA_DRAG, why, sizeof why));
    for (int i = 0; i < 3; i++) tr[i].pat = tb_pattern_deg(pos[i], 0, 1.0);
    CHECK(!dz_effect_identifiable(&c, idx, 3, TB_EFFECT_SERVO_LAG, why, sizeof why) && strstr(why, "amplitudes 0"));
    CHECK(!dz_effect_identifiable(&c, idx, 3, TB_EFFECT_TAIL_FLEX, why, sizeof why));
    return 0;
}

// The servo state's periodic response (the initial tail angle discovery and
// the generator use) against integrating tau adot = cmd - alpha for many time
// constants with a fine explicit scheme.
static int test_discover_servo_periodic_response(void)
{
    tb_robot rb = tb_robot_default();
    tb_pattern p = tb_pattern_deg(20, 25, 1.3);
    p.phase_rad = 0.7;
    tb_model_opts o = tb_model_opts_default();
    o.fx.servo_tau_s = 0.12;
    o.fx.flex_gain = 0.9;
    o.fx.flex_lag_rad = 0.2;
    tb_model m;
    CHECK_OK(tb_model_init(&m, &rb, &p, &o));
    double a = m.alpha0_eff, t = 0, h = 1e-5;
    for (; t < 3.0; t += h) { // RK2 on tau adot = cmd - alpha
        double c0[3], c1[3];
        tb_model_tail_cmd(&m, t, c0);
        double k1 = (c0[0] - a) / 0.12;
        tb_model_tail_cmd(&m, t + h, c1);
        double k2 = (c1[0] - (a + h * k1)) / 0.12;
        a += 0.5 * h * (k1 + k2);
    }
    CHECK_NEAR(a, tb_model_tail_periodic(&m, t), 1e-6);
    // Without servo lag it is the command itself.
    o.fx.servo_tau_s = 0;
    CHECK_OK(tb_model_init(&m, &rb, &p, &o));
    double c[3];
    tb_model_tail_cmd(&m, 0.37, c);
    CHECK_NEAR(tb_model_tail_periodic(&m, 0.37), c[0], 1e-15);
    return 0;
}

// The evaluator (simulation in the water frame from the origin, closed-form
// rigid alignment, current and clock added afterwards) against the generator
// (tb_simulate from the true pose, in the pool frame): without noise the
// true parameters leave a fraction of a micrometre (here with a current).
static int test_discover_alignment_exact(void)
{
    char dir[1024], man_path[1100];
    snprintf(dir, sizeof dir, "%s/exact", tb_test_tmpdir());
    tb_synth_opts so = tb_synth_opts_default();
    so.effect = TB_EFFECT_CURRENT;
    so.params_given = true;
    so.params[0] = 0.006;
    so.params[1] = -0.004;
    so.noise_m = 0;
    so.missing_frac = 0;
    so.base_jitter = 0;
    so.npatterns = 3;
    so.duration_s = 8;
    CHECK_OK(tb_synth_campaign(dir, &so, NULL));
    snprintf(man_path, sizeof man_path, "%s/manifest.csv", dir);
    tb_manifest man;
    CHECK_OK(tb_manifest_read(man_path, &man));
    tb_discover_opts o = tb_discover_opts_default();
    o.fit_base = false;
    o.effects_mask = 1u << TB_EFFECT_CURRENT;
    tb_discovery d;
    tb_status st = tb_discover(&man, &o, &d);
    tb_manifest_free(&man);
    CHECK_OK(st);
    fprintf(stderr, "  base RMS %.3g m, with the current %.3g m; current (%.6g, %.6g) m/s\n", d.cand[0].rms_m,
            d.cand[TB_EFFECT_CURRENT].rms_m, d.cand[TB_EFFECT_CURRENT].params[0], d.cand[TB_EFFECT_CURRENT].params[1]);
    CHECK(d.cand[TB_EFFECT_CURRENT].rms_m < 2e-5);
    CHECK(d.cand[0].rms_m > 50 * d.cand[TB_EFFECT_CURRENT].rms_m);
    CHECK_NEAR(d.cand[TB_EFFECT_CURRENT].params[0], 0.006, 2e-5);
    CHECK_NEAR(d.cand[TB_EFFECT_CURRENT].params[1], -0.004, 2e-5);
    tb_discovery_free(&d);
    return 0;
}

// Effective sample size from the lag-1 autocorrelation: for an AR(1) series
// the variance of the mean over many realisations is sigma^2 / n_eff.
static int test_discover_effective_sample_size(void)
{
    unsigned long long rng = 12345;
    const int n = 2000, reps = 400;
    const double rho = 0.8;
    double s = 0, ss = 0;
    for (int r = 0; r < reps; r++) {
        double x = tb_test_normal(&rng), m = 0;
        for (int k = 0; k < n; k++) {
            m += x;
            x = rho * x + sqrt(1 - rho * rho) * tb_test_normal(&rng);
        }
        m /= n;
        s += m;
        ss += m * m;
    }
    double var = ss / reps - (s / reps) * (s / reps);
    double ne = dz_n_eff((size_t)n, rho, 1);
    CHECK_NEAR(ne, n * 0.2 / 1.8, 1e-9);
    // var = 1 / n_eff within the Monte-Carlo error (about 7 % for 400 replicates).
    CHECK_NEAR(var * ne, 1.0, 0.25);
    CHECK_NEAR(dz_n_eff(1000, 0, 3), 1000, 1e-9);
    CHECK(dz_n_eff(1000, 0.9999, 3) >= 13);
    return 0;
}

// End to end with the real binary: a hidden water current (small campaign,
// also run under the sanitizers).
// The whole discovery, resampled stability included (under the sanitizers
// too).
static int test_discover_current_e2e(void) { return dz_check_effect("current", "--seed 21", ""); }

// Two effects that add code of their own (a state, the time base's
// Jacobian columns), without the resampled stability (40 % of the run; it
// changes no name or parameter: dz_check_two checks it), under the
// sanitizers too. The other listed effects are hidden in the independent
// generator's campaigns (test_scorecard.c: slow_scorecard_effect_*), not in
// synth's, which shares discovery's model.
#define DZ_SAME_CODE_UNDER_SAN \
    if (tb_test_san()) SKIP("under the sanitizers, discover_current_e2e runs the same code; the normal build runs this one")
static int test_slow_discover_servo_lag(void) { return dz_check_effect("servo_lag", "--seed 22", "--no-stability"); }
static int test_slow_discover_timebase(void) { return dz_check_effect("timebase", "--seed 27", "--no-stability"); }

// No hidden effect: `none` on every seed; the false-alarm rate is measured
// and printed (through the library API, on the files the generator wrote).
static int test_slow_discover_none_false_alarm(void)
{
    const int nseeds = tb_test_san() ? 1 : 6;
    int alarms = 0, ntests = 0, n05 = 0, empty = 0;
    for (int s = 0; s < nseeds; s++) {
        char dir[1024], man_path[1100];
        snprintf(dir, sizeof dir, "%s/none%d", tb_test_tmpdir(), s);
        tb_synth_opts so = tb_synth_opts_default();
        so.seed = 100 + (unsigned long long)s;
        so.duration_s = 10;
        CHECK_OK(tb_synth_campaign(dir, &so, NULL));
        snprintf(man_path, sizeof man_path, "%s/truth.json", dir);
        CHECK(remove(man_path) == 0); // nothing for discovery to peek at
        snprintf(man_path, sizeof man_path, "%s/manifest.csv", dir);
        tb_manifest man;
        CHECK_OK(tb_manifest_read(man_path, &man));
        CHECK(man.nerr == 0);
        tb_discover_opts o = tb_discover_opts_default();
        o.stability = false; // what is named and extended does not depend on it
        tb_discovery d;
        tb_status st = tb_discover(&man, &o, &d);
        if (st) { tb_manifest_free(&man); CHECK_OK(st); }
        double pmin = 1;
        int arg = 0;
        for (int e = 1; e < TB_EFFECT_COUNT; e++) {
            if (!d.cand[e].fitted) continue;
            ntests++;
            n05 += d.cand[e].p_value < 0.05;
            if (d.cand[e].p_value < pmin) { pmin = d.cand[e].p_value; arg = e; }
        }
        fprintf(stderr, "  seed %d: effect %s (smallest p %.3g for %s, base RMS %.2f mm, noise %.2f mm)\n", 100 + s,
                tb_effect_name(d.effect), pmin, tb_effect_name((tb_effect_id)arg), 1e3 * d.cand[0].rms_m, 1e3 * d.noise_m);
        alarms += d.effect != TB_EFFECT_NONE;
        // Nothing named, nothing in the extended model either.
        if (d.effect == TB_EFFECT_NONE) empty += d.n_steps == 0;
        tb_discovery_free(&d);
        tb_manifest_free(&man);
    }
    fprintf(stderr, "  false-alarm rate: %d of %d campaigns without a hidden effect named one (%.0f %%)\n", alarms, nseeds,
            100.0 * alarms / nseeds);
    fprintf(stderr, "  calibration: %d of %d candidate F tests have p < 0.05 (%.0f %%, nominal 5 %%)\n", n05, ntests,
            ntests ? 100.0 * n05 / ntests : 0.0);
    CHECK(alarms == 0);
    CHECK(empty >= nseeds - 1); // a library term may rarely pass on pure noise
    return 0;
}

// The object of the `extension` array whose "effect" is `name` (NULL: not there).
static const char *dz_extension_step(const char *json, const char *name)
{
    const char *p = dz_after(json, "extension"), *end = p ? dz_after(p, "extension_note") : NULL;
    char pat[128];
    snprintf(pat, sizeof pat, "\"effect\": \"%s\"", name);
    const char *hit = p ? strstr(p, pat) : NULL;
    return hit && end && hit < end ? hit : NULL;
}

// Two effects hidden together: both must be in `extension`, each parameter
// within 3 standard errors of the truth (truth.json's "hidden"), the
// cumulative held-out reduction growing with the second step.
static int dz_check_two(const char *a, const char *b, const char *seed)
{
    char sargs[256], *json = NULL, *truth = NULL;
    snprintf(sargs, sizeof sargs, "--effect %s,%s --seed %s --duration 12", a, b, seed);
    if (dz_run(sargs, "", &json, &truth)) { free(json); free(truth); return 1; }
    dz_print(sargs, json);
    int ok = 1;
    const char *names[2] = {a, b};
    for (int k = 0; k < 2; k++) {
        const char *st = dz_extension_step(json, names[k]);
        const char *tp = dz_after(truth, "hidden");
        if (!st || !tp) { fprintf(stderr, "  %s is not in the extension\n", names[k]); ok = 0; continue; }
        tb_effect_id id;
        tb_effect_parse(names[k], &id);
        for (int i = 0; i < tb_effect_nparams(id); i++) {
            const char *pn = tb_effect_param_name(id, i);
            double v = dz_json_in(st, "params", pn), se = dz_json_in(st, "params_se", pn), t = dz_json_in(tp, names[k], pn);
            fprintf(stderr, "  %s.%s: fitted %.6g +- %.2g, truth %.6g (%.2f SE), stability %.2f\n", names[k], pn, v, se, t,
                    (v - t) / se, tb_test_json_num(st, "stability"));
            if (!(fabs(v - t) <= 3 * se)) ok = 0;
        }
        // A hidden effect this clear is selected by most resamples.
        if (!(tb_test_json_num(st, "stability") >= 0.5)) {
            fprintf(stderr, "  %s: stability %.2f, below 0.5\n", names[k], tb_test_json_num(st, "stability"));
            ok = 0;
        }
    }
    const char *s1 = dz_after(json, "extension");
    double r1 = s1 ? tb_test_json_num(s1, "reduction_pct") : NAN;
    const char *s2 = s1 ? dz_after(s1 + 1, "reduction_pct") : NULL;
    double r2 = s2 ? tb_test_json_num(s2, "reduction_pct") : NAN;
    fprintf(stderr, "  held-out reduction after step 1 %.1f %%, after step 2 %.1f %%\n", r1, r2);
    if (!(r2 > r1)) ok = 0;
    free(json);
    free(truth);
    CHECK(ok);
    return 0;
}

static int test_slow_discover_two_effects(void)
{
    if (tb_test_san()) SKIP("two-effect campaigns take minutes under the sanitizers; the normal build runs them");
    CHECK(dz_check_two("current", "servo_lag", "51") == 0);
    CHECK(dz_check_two("bias_offset", "aoa_drag", "52") == 0);
    return 0;
}

// The term EQ:TERM among the steps of a parsed `extension` (NULL: not there).
static const tb_jv *dz_ext_term(const tb_jv *ext, const char *eq, const char *term)
{
    for (int i = 0; ext && ext->type == TB_JV_ARR && i < ext->n; i++) {
        const tb_jv *s = &ext->items[i];
        const char *k = tb_jv_str(tb_jv_get(s, "kind")), *e = tb_jv_str(tb_jv_get(s, "equation"));
        const char *t = tb_jv_str(tb_jv_get(s, "term"));
        if (k && e && t && strcmp(k, "term") == 0 && strcmp(e, eq) == 0 && strcmp(t, term) == 0) return s;
    }
    return NULL;
}

// Twins: a sway force in u|u| hidden in trials that swim forwards, where
// u|u| and u^2 are the same function. The data cannot rank them, so the
// leading step's confidence set (the top level's and the step's own) holds
// both, their AICc within 1 and their Akaike weights near a half each, both
// listed as indistinguishable; the one taken is the extension's step, with
// the hidden coefficient.
static int test_slow_discover_confidence_set_twins(void)
{
    DZ_SAME_CODE_UNDER_SAN;
    char *json = NULL, *truth = NULL;
    if (dz_run("--term 'sway:u*abs(u)=2' --seed 3 --patterns 4 --duration 12", "--max-steps 1 --no-stability", &json, &truth)) {
        free(json);
        free(truth);
        return 1;
    }
    int ok = dz_conf_set_ok(json) == 0;
    char err[200];
    tb_jv d;
    if (tb_jv_parse(json, &d, err, sizeof err)) ok = 0;
    else {
        const tb_jv *cs = tb_jv_get(&d, "confidence_set");
        bool uu = false, uabsu = false;
        for (int i = 0; ok && i < cs->n; i++) {
            const char *st = tb_jv_str(tb_jv_get(&cs->items[i], "step"));
            double da = tb_jv_num(tb_jv_get(&cs->items[i], "daicc")), w = tb_jv_num(tb_jv_get(&cs->items[i], "weight"));
            fprintf(stderr, "  %s: dAICc %.3g, weight %.3f\n", st, da, w);
            uu |= strcmp(st, "sway:u*u") == 0 && da < 1 && fabs(w - 0.5) < 0.15;
            uabsu |= strcmp(st, "sway:u*abs(u)") == 0 && da < 1 && fabs(w - 0.5) < 0.15;
        }
        const tb_jv *s0 = tb_jv_get(&d, "extension");
        double c = s0 && s0->n > 0 ? tb_jv_num(tb_jv_get(tb_jv_get(&s0->items[0], "params"), "coef")) : NAN;
        double se = s0 && s0->n > 0 ? tb_jv_num(tb_jv_get(tb_jv_get(&s0->items[0], "params_se"), "coef")) : NAN;
        fprintf(stderr, "  step 1 coef %.4g +- %.2g (truth 2)\n", c, se);
        ok = ok && cs->n == 2 && uu && uabsu && fabs(c - 2) <= 3 * se;
        // The step's own set is the same pair.
        const tb_jv *scs = s0 && s0->n > 0 ? tb_jv_get(&s0->items[0], "confidence_set") : NULL;
        ok = ok && scs && scs->type == TB_JV_ARR && scs->n == 2;
        tb_jv_free(&d);
    }
    free(json);
    free(truth);
    CHECK(ok);
    return 0;
}

// The backward check drops a step that the later ones made redundant. Two
// constants are hidden, a sway force and a yaw moment; the library is those
// two and surge:alpha*alpha, exactly (which of them are real, and their
// coefficients, are discovery's to find: the truth is not passed). With
// the base coefficients refitted alongside, surge:alpha*alpha alone
// explains more of the constants' signature than either of them (seed 5:
// RMS 2.62 mm, against 3.37 for sway:1 and 4.64 for yaw:1 alone) and leads;
// yaw:1 (step 2) and sway:1 (step 3) join; with both in, surge:alpha*alpha
// no longer passes (p 0.76) and is dropped. What is left must be the two
// hidden constants, each coefficient within 3 SE of the truth. (The lead
// depends on how far the base coefficients drift: of seeds 1-10, 3, 4 and 5
// lead with the proxy and drop it; on the others sway:1 leads and nothing
// is dropped. Seed 5 has the widest margins.)
static int test_discover_backward_check_drops_proxy(void)
{
    char *json = NULL, *truth = NULL;
    if (dz_run("--effect none --term yaw:1=3e-5 --term sway:1=5e-4 --seed 5 --patterns 4 --duration 12",
               "--effects current --terms 'sway:1,yaw:1,surge:alpha*alpha' --max-steps 4", &json, &truth)) {
        free(json);
        free(truth);
        return 1;
    }
    tb_jv d, t;
    char err[160];
    int okd = tb_jv_parse(json, &d, err, sizeof err) == 0;
    if (!okd) fprintf(stderr, "  result JSON: %s\n", err);
    int okt = tb_jv_parse(truth, &t, err, sizeof err) == 0;
    if (!okt) fprintf(stderr, "  truth JSON: %s\n", err);
    free(json);
    free(truth);
    if (!okd || !okt) {
        if (okd) tb_jv_free(&d);
        if (okt) tb_jv_free(&t);
        CHECK(okd && okt);
    }
    const char *note = tb_jv_str(tb_jv_get(&d, "extension_note"));
    const tb_jv *ext = tb_jv_get(&d, "extension"), *terms = tb_jv_get(&t, "terms");
    fprintf(stderr, "  extension_note: %s\n", note ? note : "(none)");
    int ok = note && strstr(note, "surge:alpha*alpha dropped by the backward check") != NULL;
    // The proxy is gone; the hidden terms, and only they, are the model.
    ok &= ext && ext->type == TB_JV_ARR && dz_ext_term(ext, "surge", "alpha*alpha") == NULL;
    ok &= ext && ext->n == 2 && terms && terms->type == TB_JV_ARR && terms->n == 2;
    for (int i = 0; ok && i < terms->n; i++) {
        const char *eq = tb_jv_str(tb_jv_get(&terms->items[i], "equation"));
        const char *tm = tb_jv_str(tb_jv_get(&terms->items[i], "term"));
        double c = tb_jv_num(tb_jv_get(&terms->items[i], "coef"));
        const tb_jv *s = eq && tm ? dz_ext_term(ext, eq, tm) : NULL;
        if (!s) {
            fprintf(stderr, "  hidden %s:%s is not in the extension\n", eq ? eq : "?", tm ? tm : "?");
            ok = 0;
            break;
        }
        double v = tb_jv_num(tb_jv_get(tb_jv_get(s, "params"), "coef"));
        double se = tb_jv_num(tb_jv_get(tb_jv_get(s, "params_se"), "coef"));
        double stab = tb_jv_num(tb_jv_get(s, "stability"));
        fprintf(stderr, "  %s:%s: fitted %.6g +- %.2g, truth %.6g (%.2f SE), stability %.2f\n", eq, tm, v, se, c,
                (v - c) / se, stab);
        ok &= se > 0 && fabs(v - c) <= 3 * se;
        ok &= stab >= 0.5; // the resamples after the drop, along the new path, select it
        // Found against a path with the proxy in it, the forward pass's
        // confidence sets no longer apply: none is reported.
        const tb_jv *cs = tb_jv_get(s, "confidence_set");
        ok &= cs && cs->type == TB_JV_ARR && cs->n == 0;
    }
    if (ext && ext->type == TB_JV_ARR && ext->n != 2) fprintf(stderr, "  %d steps in the extension, not 2\n", ext->n);
    tb_jv_free(&d);
    tb_jv_free(&t);
    CHECK(ok);
    return 0;
}

// A campaign too small for its parameters is refused with the counts; a bad
// or empty --subset is named.
static int test_discover_small_campaign_refused(void)
{
    const char *d = tb_test_tmpdir();
    CHECK(tb_test_sh("%s synth --effect none --patterns 1 --reps 2 --duration 2 --fps 20 --missing 0 -o %s/tiny 2>/dev/null",
                     tb_test_bin(), d) == 0);
    char out[4096];
    CHECK(tb_test_sh("%s discover %s/tiny/manifest.csv --json >/dev/null 2>%s/err", tb_test_bin(), d, d) == 1);
    CHECK(tb_test_capture(out, sizeof out, "cat %s/err", d) == 0);
    fprintf(stderr, "  %s", out);
    CHECK(strstr(out, "too small") && strstr(out, "1 training trials give 82 residuals") && strstr(out, "8 parameters") && strstr(out, "(160)"));
    CHECK(tb_test_sh("%s discover %s/tiny/manifest.csv --subset amp=20 2>/dev/null", tb_test_bin(), d) == 2);
    CHECK(tb_test_sh("%s discover %s/tiny/manifest.csv --check-subset amp_deg=x 2>/dev/null", tb_test_bin(), d) == 2);
    CHECK(tb_test_sh("%s discover %s/tiny/manifest.csv --subset amp_deg=35 2>%s/err", tb_test_bin(), d, d) == 1);
    CHECK(tb_test_capture(out, sizeof out, "cat %s/err", d) == 0 && strstr(out, "matches no trial"));
    CHECK(tb_test_sh("%s synth --effect current,current -o %s/x 2>/dev/null", tb_test_bin(), d) == 2);
    CHECK(tb_test_sh("%s synth --effect none,current -o %s/x 2>/dev/null", tb_test_bin(), d) == 2);
    return 0;
}

// A stage after the answer that fails (here the residual plots, into a
// folder that cannot be made) loses nothing already computed: the JSON,
// the text and the report hold the answer and say which stage is missing,
// and the command exits 1 naming the folder.
static int test_discover_late_stage_failure_keeps_answer(void)
{
    const char *d = tb_test_tmpdir();
    CHECK(tb_test_sh("%s synth --effect current --seed 61 --patterns 3 --duration 8 -o %s/c 2>/dev/null && touch %s/afile",
                     tb_test_bin(), d, d) == 0);
    const char *opts = "--effects current,servo_lag --max-steps 1 --no-stability";
    CHECK(tb_test_sh("mkdir -p %s/out/discover && %s discover %s/c/manifest.csv %s --plot %s/afile/plots --json "
                     "-o %s/out/discover/discover.json 2>%s/err", d, tb_test_bin(), d, opts, d, d, d) == 1);
    char out[4096];
    CHECK(tb_test_capture(out, sizeof out, "cat %s/err", d) == 0);
    fprintf(stderr, "  %s", out);
    CHECK(strstr(out, "residual analysis failed") && strstr(out, "afile/plots") && strstr(out, "are written to"));
    char path[1200];
    snprintf(path, sizeof path, "%s/out/discover/discover.json", d);
    char *js = tb_test_slurp(path), perr[256];
    tb_jv j;
    CHECK(js != NULL);
    int bad = tb_jv_parse(js, &j, perr, sizeof perr);
    free(js);
    CHECK(bad == 0);
    const tb_jv *inc = tb_jv_get(&j, "incomplete");
    const char *stage = tb_jv_str(tb_jv_get(inc, "stage")), *err = tb_jv_str(tb_jv_get(inc, "error"));
    const char *eff = tb_jv_str(tb_jv_get(&j, "effect"));
    const tb_jv *pats = tb_jv_get(tb_jv_get(&j, "per_pattern"), "patterns");
    int ok = stage && strcmp(stage, "residual analysis") == 0 && err && strstr(err, "afile/plots");
    ok &= eff && strcmp(eff, "current") == 0; // the hidden effect, found before the failing stage
    ok &= pats && pats->type == TB_JV_ARR && pats->n == 3; // a stage after the failing one still ran
    tb_jv_free(&j);
    CHECK(ok);
    // The text says so first; the report shows the answer with a warning.
    CHECK(tb_test_sh("%s discover %s/c/manifest.csv %s --plot %s/afile/plots 2>/dev/null | head -1 | "
                     "grep -q '^INCOMPLETE: residual analysis failed'", tb_test_bin(), d, opts, d) == 0);
    CHECK(tb_test_sh("%s report %s/out 2>/dev/null && grep -q 'Incomplete: the stage residual analysis failed' %s/out/report.html "
                     "&& grep -q 'Discovery: current' %s/out/report.html", tb_test_bin(), d, d, d) == 0);
    // Without the failure: "incomplete" is null, exit 0.
    CHECK(tb_test_sh("%s discover %s/c/manifest.csv %s --json -o %s/ok.json 2>/dev/null && grep -q '\"incomplete\": null' %s/ok.json",
                     tb_test_bin(), d, opts, d, d) == 0);
    return 0;
}

// Subsets: one pattern alone (two repetitions) is too small to fit on one
// trial and test on the other: refused, saying what is needed; declared
// subsets each name a leading cause; the progress line appears on a
// terminal only, never with --quiet or when stderr is a file.
static int test_slow_discover_subsets_and_progress(void)
{
    const char *d = tb_test_tmpdir();
    CHECK(tb_test_sh("%s synth --effect current --seed 61 --patterns 3 --duration 8 -o %s/c 2>/dev/null", tb_test_bin(), d) == 0);
    char out[8192];
    CHECK(tb_test_sh("%s discover %s/c/manifest.csv --subset group=p1 --effects current,servo_lag --json -o %s/one.json 2>%s/err", tb_test_bin(), d, d, d) == 1);
    CHECK(tb_test_capture(out, sizeof out, "cat %s/err", d) == 0);
    fprintf(stderr, "  one pattern: %s", out);
    CHECK(strstr(out, "1 training trial") && strstr(out, "at least 2 are needed"));
    char *json = NULL;
    int ok;
    if (tb_test_san()) SKIP("declared subsets and the terminal: three more discoveries, left to the normal build");
    snprintf(out, sizeof out, "%s/c.json", d);
    CHECK(tb_test_sh("%s discover %s/c/manifest.csv --max-steps 1 --effects current,servo_lag,timebase --check-subset group=p1,p2 --check-subset trial=p2_r1,p2_r2,p3_r1,p3_r2 "
                     "--json -o %s", tb_test_bin(), d, out) == 0);
    CHECK((json = tb_test_slurp(out)) != NULL);
    const char *lb = dz_after(json, "leading_by_subset");
    ok = lb && strstr(lb, "\"subset\": \"all\"") && strstr(lb, "\"subset\": \"group=p1,p2\"") &&
         strstr(lb, "\"subset\": \"trial=p2_r1,p2_r2,p3_r1,p3_r2\"") && dz_after(json, "leading_stable");
    fprintf(stderr, "  %.300s\n", lb ? lb : "(no leading_by_subset)");
    free(json);
    CHECK(ok);
    if (tb_test_sh("script -qec true /dev/null >/dev/null 2>&1") != 0) SKIP("no script(1) to give discovery a terminal");
    CHECK(tb_test_capture(out, sizeof out, "script -qec \"%s discover %s/c/manifest.csv --subset group=p1,p2 --effects current --no-stability --json -o %s/t.json\" /dev/null",
                          tb_test_bin(), d, d) == 0);
    CHECK(strstr(out, "discover: step 1, fitting") && strstr(out, "elapsed, about"));
    CHECK(tb_test_capture(out, sizeof out, "script -qec \"%s discover %s/c/manifest.csv --subset group=p1,p2 --effects current --no-stability --quiet --json -o %s/t.json\" /dev/null",
                          tb_test_bin(), d, d) == 0);
    CHECK(strstr(out, "fitting") == NULL);
    return 0;
}

// Only positive biases and no forward swimming: a servo zero offset cannot be
// told from the drag and lift coefficients; it must be reported as not
// identifiable, not guessed.
static int test_slow_discover_bias_offset_not_identifiable(void)
{
    DZ_SAME_CODE_UNDER_SAN;
    char *json = NULL, *truth = NULL;
    if (dz_run("--effect bias_offset --seed 31 --design positive --duration 12", "--no-stability", &json, &truth)) {
        free(json); free(truth); return 1;
    }
    char eff[64];
    dz_json_str(json, "effect", eff, sizeof eff);
    dz_print("bias_offset, positive biases only", json);
    int ok = strcmp(eff, "bias_offset") != 0 && dz_json_array_has(json, "not_identifiable", "bias_offset");
    free(json);
    free(truth);
    CHECK(ok);
    return 0;
}

// At a single tail-beat frequency a first-order servo lag's periodic
// response is exactly a tail amplitude gain and phase lag. From rest the
// servo's start transient tells them apart: the servo lag is named, or, where
// the transient is too short to tell, both are reported as indistinguishable.
static int test_slow_discover_single_freq_confounded(void)
{
    DZ_SAME_CODE_UNDER_SAN;
    char *json = NULL, *truth = NULL;
    if (dz_run("--effect servo_lag --seed 32 --design single-freq --duration 12", "--no-stability", &json, &truth)) {
        free(json); free(truth); return 1;
    }
    char eff[64];
    dz_json_str(json, "effect", eff, sizeof eff);
    dz_print("servo_lag at one frequency", json);
    bool both = dz_json_array_has(json, "indistinguishable", "servo_lag") &&
                dz_json_array_has(json, "indistinguishable", "tail_flex");
    int ok = strcmp(eff, "servo_lag") == 0 || (strcmp(eff, "tail_flex") == 0 && both);
    free(json);
    free(truth);
    CHECK(ok);
    return 0;
}

// The real robot (tanlab-koopman, 1 Hz, biases -50..50), imported with
// `tailbeat import tanlab`: discovery must run to completion and say what the
// model gets wrong and what explains it best, with the gain.
static int test_slow_discover_real_tanlab(void)
{
    const char *sh = tb_test_shared();
    char root[1200];
    snprintf(root, sizeof root, "%s/real/tanlab-koopman/trainingData", sh ? sh : "");
    struct stat sb;
    if (!sh || stat(root, &sb) != 0) SKIP("shared/real/tanlab-koopman/trainingData not found");
    // With every trial's phase and initial velocities fitted this costs about
    // 6 min on 2 cores: `make check-real` runs it (TB_REAL_FULL=1).
    if (!getenv("TB_REAL_FULL")) SKIP("the 36-trial real discovery runs with `make check-real` (TB_REAL_FULL=1)");
    const char *dir = tb_test_tmpdir();
    char path[2000];
    snprintf(path, sizeof path, "%s/real/manifest.csv", dir);
    // Two of the four amplitudes (36 trials) keep the test short; the full
    // campaign runs the same way from the command line.
    CHECK(tb_test_sh("'%s' import tanlab '%s' --amp 20,30 -o '%s' >/dev/null 2>&1", tb_test_bin(), root, path) == 0);
    tb_manifest man;
    CHECK_OK(tb_manifest_read(path, &man));
    int ntr = (int)man.n;
    tb_manifest_free(&man);
    CHECK(ntr >= 20);
    char res[1800], plots[1800], table[1800];
    snprintf(res, sizeof res, "%s/result.json", dir);
    snprintf(plots, sizeof plots, "%s/plots", dir);
    snprintf(table, sizeof table, "%s/table.csv", dir);
    // The robot's masses are unknown: the tail depth (its thrust per unit mass) is fitted too.
    // The leading step only: the extension on 36 real trials costs minutes of CPU (README).
    CHECK(tb_test_sh("'%s' discover '%s' --fit-tail-depth --max-steps 1 --no-stability --json -o '%s' --plot '%s' --table '%s'", tb_test_bin(), path, res,
                     plots, table) == 0);
    char *json = tb_test_slurp(res);
    CHECK(json);
    char eff[64], sig[2048];
    dz_json_str(json, "effect", eff, sizeof eff);
    dz_json_str(json, "residual_signature", sig, sizeof sig);
    fprintf(stderr, "  real data, %d trials: effect %s\n  %s\n", ntr, eff, sig);
    dz_print("real", json);
    double before = dz_json_in(json, "gain", "heldout_rms_before"), after = dz_json_in(json, "gain", "heldout_rms_after");
    double cd = dz_json_in(json, "coefficients", "cd");
    fprintf(stderr, "  base model refitted: C_D %.4g K_D %.4g C_Lbeta %.4g tail depth %.4g m\n", cd,
            dz_json_in(json, "coefficients", "kd"), dz_json_in(json, "coefficients", "cl_beta"),
            dz_json_in(json, "coefficients", "tail_depth"));
    int ok = eff[0] && strlen(sig) > 50 && isfinite(before) && isfinite(after) && after <= before + 1e-12 && isfinite(cd);
    free(json);
    snprintf(path, sizeof path, "%s/rms_per_trial.svg", plots);
    CHECK(stat(path, &sb) == 0 && sb.st_size > 500);
    CHECK(stat(table, &sb) == 0 && sb.st_size > 500);
    CHECK(ok);
    return 0;
}

// The other held-out designs: leave one pattern out (a refit per pattern)
// and a declared split; both must still find a hidden current on held-out data.
static int test_slow_discover_holdout_modes(void)
{
    if (tb_test_san()) SKIP("two more discoveries for the hold-out modes: the normal build runs them");
    const char *modes[] = {"--holdout pattern", "--holdout split=p2"};
    for (int k = 0; k < 2; k++) {
        char *json = NULL, *truth = NULL, dargs[128];
        snprintf(dargs, sizeof dargs, "%s --effects current,timebase --no-stability", modes[k]);
        if (dz_run("--effect current --seed 41 --patterns 3 --duration 8", dargs, &json, &truth)) {
            free(json); free(truth); return 1;
        }
        char eff[64], hold[256];
        dz_json_str(json, "effect", eff, sizeof eff);
        dz_json_str(json, "holdout", hold, sizeof hold);
        dz_print(modes[k], json);
        fprintf(stderr, "  held out: %s\n", hold);
        int ok = strcmp(eff, "current") == 0 && dz_json_in(json, "gain", "reduction_pct") > 0 &&
                 (k == 0 ? strstr(hold, "leave one pattern out") != NULL : strstr(hold, "declared split") != NULL);
        free(json);
        free(truth);
        CHECK(ok);
    }
    return 0;
}

// Bad input is rejected with a message and exit status 1 or 2.
static int test_discover_cli_errors(void)
{
    const char *dir = tb_test_tmpdir();
    CHECK(tb_test_sh("'%s' discover 2>/dev/null", tb_test_bin()) == 2);
    CHECK(tb_test_sh("'%s' discover '%s/none.csv' --json 2>/dev/null", tb_test_bin(), dir) == 1);
    CHECK(tb_test_sh("'%s' discover x.csv --holdout sometimes 2>/dev/null", tb_test_bin()) == 2);
    CHECK(tb_test_sh("'%s' synth --effect wind -o '%s/c' 2>/dev/null", tb_test_bin(), dir) == 2);
    CHECK(tb_test_sh("'%s' synth --effect none 2>/dev/null", tb_test_bin()) == 2);
    return 0;
}

// synth --params gives every parameter of the effect or is refused: a missing
// one (current's vy) silently became 0 in the hidden truth.
static int test_synth_params_count_cli(void)
{
    const char *d = tb_test_tmpdir();
    CHECK(tb_test_sh("%s synth --effect current --params 0.01 --patterns 1 -o %s/a 2>%s/err", tb_test_bin(), d, d) == 2);
    char out[2048];
    CHECK(tb_test_capture(out, sizeof out, "cat %s/err", d) == 0 && strstr(out, "takes 2 value(s) (vx,vy), got 1"));
    CHECK(tb_test_sh("%s synth --effect none --params 1,2,3 --patterns 1 -o %s/b 2>%s/err", tb_test_bin(), d, d) == 2);
    CHECK(tb_test_capture(out, sizeof out, "cat %s/err", d) == 0 && strstr(out, "--params: at most"));
    CHECK(tb_test_sh("%s synth --effect current --params 0.01,-0.005 --patterns 1 -o %s/c 2>/dev/null", tb_test_bin(), d) == 0);
    CHECK(tb_test_capture(out, sizeof out, "cat %s/c/truth.json", d) == 0 && strstr(out, "\"vy\": -0.005"));
    return 0;
}

// A --holdout split name that is no trial or group (a typo) is an error, not
// a trial silently left in the training set; an --effects list without any
// candidate is refused rather than answering "none" untested.
static int test_discover_split_unknown_name_and_empty_effects(void)
{
    const char *d = tb_test_tmpdir();
    CHECK(tb_test_sh("%s synth --effect none --seed 2 --patterns 2 --reps 2 -o %s/c 2>/dev/null", tb_test_bin(), d) == 0);
    char out[2048];
    CHECK(tb_test_sh("%s discover %s/c/manifest.csv --holdout split=p1_r1,p2_rl --json >/dev/null 2>%s/err", tb_test_bin(), d, d) == 1);
    CHECK(tb_test_capture(out, sizeof out, "cat %s/err", d) == 0 && strstr(out, "'p2_rl' is no usable trial id or group"));
    CHECK(tb_test_sh("%s discover %s/c/manifest.csv --effects , --json >/dev/null 2>&1", tb_test_bin(), d) == 2);
    CHECK(tb_test_sh("%s discover %s/c/manifest.csv --effects none --json >/dev/null 2>&1", tb_test_bin(), d) == 2);
    return 0;
}

// The model variant reaches every simulation of discovery. A campaign made
// with bias-adapted drag (29)-(30), C_D = C'_D0 + C'_D1 a0^2 and K_D = K'_D0
// + K'_D1 |a0|, is exactly the constant-drag model with an aoa_drag effect
// of cd1 = C'_D1 and kd1 = K'_D1 (the robot's, Table 1 of the paper's
// Sec 4.1): discovery under constant drag must name aoa_drag with those
// parameters, and under --drag adapted name nothing and fit C'_D0, K'_D0.
static int test_discover_adapted_drag_variant(void)
{
    const char *d = tb_test_tmpdir();
    CHECK(tb_test_sh("'%s' synth --effect none --seed 31 --drag adapted --duration 12 -o '%s/ad' >/dev/null 2>&1",
                     tb_test_bin(), d) == 0);
    const char *args = "--json --no-stability --max-steps 1";
    CHECK(tb_test_sh("'%s' discover '%s/ad/manifest.csv' %s -o '%s/fixed.json'", tb_test_bin(), d, args, d) == 0);
    CHECK(tb_test_sh("'%s' discover '%s/ad/manifest.csv' %s --drag adapted -o '%s/adapted.json'", tb_test_bin(), d,
                     args, d) == 0);
    char path[1100];
    snprintf(path, sizeof path, "%s/fixed.json", d);
    char *fixed = tb_test_slurp(path);
    snprintf(path, sizeof path, "%s/adapted.json", d);
    char *adapted = tb_test_slurp(path);
    snprintf(path, sizeof path, "%s/ad/truth.json", d);
    char *truth = tb_test_slurp(path);
    CHECK(fixed && adapted && truth);
    const tb_robot rb = tb_robot_default();
    char eff[64];
    dz_json_str(fixed, "effect", eff, sizeof eff);
    dz_print("constant drag", fixed);
    CHECK(strcmp(eff, "aoa_drag") == 0);
    double cd1 = dz_json_in(fixed, "params", "cd1"), cd1_se = dz_json_in(fixed, "params_se", "cd1");
    double kd1 = dz_json_in(fixed, "params", "kd1"), kd1_se = dz_json_in(fixed, "params_se", "kd1");
    fprintf(stderr, "  cd1 %.4g +- %.2g (C'_D1 %.4g), kd1 %.4g +- %.2g (K'_D1 %.4g)\n", cd1, cd1_se, rb.cd1, kd1, kd1_se,
            rb.kd1_kgm2);
    CHECK(fabs(cd1 - rb.cd1) <= 3 * cd1_se);
    CHECK(fabs(kd1 - rb.kd1_kgm2) <= 3 * kd1_se);
    dz_json_str(adapted, "effect", eff, sizeof eff);
    dz_print("adapted drag", adapted);
    CHECK(strcmp(eff, "none") == 0);
    const char *desc = strstr(adapted, "bias-adapted drag (29)-(30)");
    CHECK(desc != NULL);
    const char *bm = dz_after(adapted, "base_model");
    CHECK(bm != NULL);
    const char *co = dz_after(bm, "coefficients");
    const char *se = co ? dz_after(co, "se") : NULL;
    CHECK(co && se);
    double cd0 = tb_test_json_num(co, "cd"), kd0 = tb_test_json_num(co, "kd");
    double t_cd0 = dz_json_in(truth, "base", "cd"), t_kd0 = dz_json_in(truth, "base", "kd");
    fprintf(stderr, "  C'_D0 %.5g +- %.2g (truth %.5g), K'_D0 %.5g +- %.2g (truth %.5g)\n", cd0, tb_test_json_num(se, "cd"),
            t_cd0, kd0, tb_test_json_num(se, "kd"), t_kd0);
    CHECK(fabs(cd0 - t_cd0) <= 3 * tb_test_json_num(se, "cd"));
    CHECK(fabs(kd0 - t_kd0) <= 3 * tb_test_json_num(se, "kd"));
    free(fixed);
    free(adapted);
    free(truth);
    return 0;
}
