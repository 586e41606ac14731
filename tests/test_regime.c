// Discovery on real-shaped campaigns: short
// windows of a robot already swimming, tail-beat phase not recorded,
// positions only (or with measured body columns), tracking glitches. The
// truth is read here from what tb_synth_campaign returns and from truth.json,
// which is moved away before discovery runs.
#include <sys/stat.h>

#include "harness.h"

// A real-shaped campaign: 5 s windows starting 4-9 s into each pattern, no
// phase_deg, 4 patterns x 2 repetitions (small, so that each run is short).
static tb_synth_opts rg_opts(tb_effect_id e, unsigned long long seed)
{
    tb_synth_opts so = tb_synth_opts_default();
    so.effect = e;
    so.seed = seed;
    so.window_t0_min_s = 4;
    so.window_t0_max_s = 9;
    so.window_len_s = 5;
    so.no_phase = true;
    return so;
}

// Writes the campaign, keeps its truth.json text in *truth (malloc'd) and
// removes the file, then runs discovery through the library.
static int rg_discover(const char *name, const tb_synth_opts *so, const tb_discover_opts *o, tb_synth_truth *tr,
                       char **truth, tb_manifest *man, tb_discovery *d)
{
    char dir[1024], path[1100];
    snprintf(dir, sizeof dir, "%s/%s", tb_test_tmpdir(), name);
    CHECK_OK(tb_synth_campaign(dir, so, tr));
    snprintf(path, sizeof path, "%s/truth.json", dir);
    *truth = tb_test_slurp(path);
    CHECK(*truth);
    CHECK(remove(path) == 0); // nothing for discovery to peek at
    snprintf(path, sizeof path, "%s/manifest.csv", dir);
    CHECK_OK(tb_manifest_read(path, man));
    CHECK(man->nerr == 0);
    tb_status st = tb_discover(man, o, d);
    if (st) tb_manifest_free(man);
    CHECK_OK(st);
    return 0;
}

// The true phase of a trial (truth.json "per_trial").
static double rg_true_phase(const char *truth, const char *id)
{
    char pat[200];
    snprintf(pat, sizeof pat, "\"trial\": \"%s\"", id);
    const char *p = strstr(truth, pat);
    return p ? tb_test_json_num(p, "phase_deg") : NAN;
}

// The hidden effect named, each fitted parameter within 3 SE of the truth
// (a parameter the regime cannot fit, reported with SE NaN, is skipped).
static int rg_check_effect_at(tb_effect_id e, const double *params, tb_synth_columns cols, unsigned long long seed,
                              double noise_m)
{
    tb_synth_opts so = rg_opts(e, seed);
    if (noise_m > 0) so.noise_m = noise_m;
    so.params_given = true;
    memcpy(so.params, params, sizeof so.params);
    so.columns = cols;
    // The leading step is what is checked: the extension beyond it and the
    // resampled stability are tested elsewhere (test_discover.c), and leaving
    // them out here keeps the campaigns of test_slow_regime_effects affordable.
    tb_discover_opts o = tb_discover_opts_default();
    o.max_steps = 1;
    o.stability = false;
    tb_synth_truth tr;
    tb_manifest man;
    tb_discovery d;
    char *truth = NULL, name[64];
    snprintf(name, sizeof name, "eff_%s_%d", tb_effect_name(e), (int)cols);
    if (rg_discover(name, &so, &o, &tr, &truth, &man, &d)) { free(truth); return 1; }
    free(truth);
    const tb_candidate *ca = &d.cand[e];
    fprintf(stderr, "  %s (%s columns): named %s, held-out %.2f -> %.2f mm, nuisances %d (phase %s, start %s)\n",
            tb_effect_name(e), cols == TB_SYNTH_BODY ? "body" : "xy", tb_effect_name(d.effect),
            1e3 * d.cand[0].heldout_rms_m, 1e3 * ca->heldout_rms_m, d.n_nuisances, d.nu_phase, d.nu_start);
    int ok = d.effect == e && strcmp(d.nu_phase, "fitted") == 0 && d.n_nuisances == 4 * d.n_train;
    for (int i = 0; i < ca->np; i++) {
        if (isnan(ca->params_se[i])) continue;
        fprintf(stderr, "  %s: fitted %.5g +- %.2g, truth %.5g (%.2f SE)\n", tb_effect_param_name(e, i), ca->params[i],
                ca->params_se[i], tr.params[i], (ca->params[i] - tr.params[i]) / ca->params_se[i]);
        if (!(fabs(ca->params[i] - tr.params[i]) <= 3 * ca->params_se[i])) ok = 0;
    }
    tb_discovery_free(&d);
    tb_manifest_free(&man);
    CHECK(ok);
    return 0;
}

// The discovery JSON names no extension: "extension" absent (before the
// extension loop exists) or an empty array.
static int rg_extension_empty(const tb_manifest *man, const tb_discovery *d)
{
    char *buf = NULL;
    size_t len = 0;
    FILE *f = open_memstream(&buf, &len);
    if (!f) return 0;
    tb_discovery_write_json(f, man, d);
    fclose(f);
    const char *p = strstr(buf, "\"extension\"");
    int ok = 1;
    if (p) {
        p = strchr(p, ':');
        while (p && (*++p == ' ' || *p == '\n')) {}
        ok = p && p[0] == '[';
        while (ok && (*++p == ' ' || *p == '\n')) {}
        ok = ok && *p == ']';
    }
    free(buf);
    return ok;
}

// --- tests ----------------------------------------------------------------------

// Each listed effect hidden in turn in a real-shaped campaign, positions
// only (xy) or with the measured heading and body velocities of the real
// files (body, `--columns body`): named, with its parameters within 3 SE.
// The noise is that of the real Tan-lab tracks (0.9 mm) unless a row says 0
// (synth's default, 2.5 mm). The sizes are physical ones that the 12 windows
// of 5 s can reveal: a servo lag of 0.1 s (a hobby servo), drag growing by
// half the square of the bias, a linear surge damping comparable with the
// quadratic drag at these speeds (1.5 cm/s to 4 cm/s), a tail that delivers
// 75 % of its commanded amplitude, a clock 7 % slow.
#define RG_REAL_NOISE_M 0.9e-3

typedef struct rg_effect_case {
    const char *name;
    tb_effect_id effect;
    double params[2];
    tb_synth_columns cols;
    unsigned long long seed;
    double noise_m;        // 0: synth's default
    bool san;              // also under the sanitizers (about 5x slower), where it stands for the set
} rg_effect_case;

static const rg_effect_case RG_EFFECT_CASES[] = {
    // A water current, named with its velocity from positions only; the phase
    // of every trial and the initial velocities are nuisances fitted per trial.
    {"current_xy", TB_EFFECT_CURRENT, {0.012, -0.008}, TB_SYNTH_XY, 42, 0, true},
    {"servo_lag_xy", TB_EFFECT_SERVO_LAG, {0.1}, TB_SYNTH_XY, 43, RG_REAL_NOISE_M, false},
    // kd1 (drag moment growing with |bias|) cannot be separated from K_D and
    // C_Lbeta in 5 s windows: it is held at 0 and only cd1 is fitted (its SE
    // is NaN, so rg_check_effect_at skips it), instead of the effect being
    // dropped and a rival taking its credit.
    {"aoa_drag_xy", TB_EFFECT_AOA_DRAG, {0.5, 0}, TB_SYNTH_XY, 43, RG_REAL_NOISE_M, false},
    {"linear_drag_xy", TB_EFFECT_LINEAR_DRAG, {0.015}, TB_SYNTH_XY, 43, RG_REAL_NOISE_M, false},
    // With every phase fitted the tail's phase lag is a shift of every phase:
    // only the gain is fitted (the lag is reported held, SE NaN).
    {"tail_flex_xy", TB_EFFECT_TAIL_FLEX, {0.75, 0.3}, TB_SYNTH_XY, 43, RG_REAL_NOISE_M, false},
    {"timebase_xy", TB_EFFECT_TIMEBASE, {0.93}, TB_SYNTH_XY, 43, RG_REAL_NOISE_M, false},
    {"servo_lag_body", TB_EFFECT_SERVO_LAG, {0.1}, TB_SYNTH_BODY, 43, RG_REAL_NOISE_M, false},
    {"aoa_drag_body", TB_EFFECT_AOA_DRAG, {0.5, 0}, TB_SYNTH_BODY, 43, RG_REAL_NOISE_M, false},
    {"linear_drag_body", TB_EFFECT_LINEAR_DRAG, {0.015}, TB_SYNTH_BODY, 43, RG_REAL_NOISE_M, false},
    {"tail_flex_body", TB_EFFECT_TAIL_FLEX, {0.75, 0.3}, TB_SYNTH_BODY, 43, RG_REAL_NOISE_M, false},
    {"timebase_body", TB_EFFECT_TIMEBASE, {0.93}, TB_SYNTH_BODY, 43, RG_REAL_NOISE_M, false},
    // The servo zero offset with the measured body columns: the measured yaw
    // rate at t_start, a prior on each trial's r0, keeps the initial turn
    // from mimicking the offset, and it is named.
    {"bias_offset_body", TB_EFFECT_BIAS_OFFSET, {0.1}, TB_SYNTH_BODY, 43, RG_REAL_NOISE_M, false},
    // A water current with the measured body columns (heading, body
    // velocities over ground and yaw rate, with noise): the measured u, v, r
    // at t_start are priors on each trial's initial velocities, over ground
    // as measured, and the model's water-relative start is the measurement
    // less the current. Both components within 3 SE. (Under the sanitizers
    // slow_regime_measured_start_priors covers the priors.)
    {"current_body", TB_EFFECT_CURRENT, {0.012, -0.008}, TB_SYNTH_BODY, 42, RG_REAL_NOISE_M, false},
};

// Under the sanitizers (about 5x slower) the current stands for the set, here
// and in the heavier campaigns below.
#define RG_SAN_SKIP() do { if (tb_test_san()) SKIP("the effect set runs in the normal build (the current stands for it here)"); } while (0)

// The table's rows `half` (0: even, 1: odd): two tests, so that the runner
// runs the halves side by side.
static int rg_effect_rows(int half)
{
    int failed = 0, run = 0;
    const size_t n = sizeof RG_EFFECT_CASES / sizeof RG_EFFECT_CASES[0];
    for (size_t i = (size_t)half; i < n; i += 2) {
        const rg_effect_case *c = &RG_EFFECT_CASES[i];
        if (tb_test_san() && !c->san) continue; // the normal build runs the whole set
        run++;
        if (rg_check_effect_at(c->effect, c->params, c->cols, c->seed, c->noise_m)) {
            fprintf(stderr, "  row %s failed\n", c->name);
            failed++;
        }
    }
    if (tb_test_san()) fprintf(stderr, "  %d rows under the sanitizers (the others in the normal build)\n", run);
    CHECK(failed == 0);
    return 0;
}

static int test_slow_regime_effects_even_rows(void) { return rg_effect_rows(0); }
static int test_slow_regime_effects_odd_rows(void) { return rg_effect_rows(1); }

// Two effects hidden together in the same real-shaped campaign (a water
// current and a servo lag, drawn from the seed): both are in the extension,
// each parameter within 3 SE. The held-out trials' nuisances are refitted
// under each extended model, as for the candidates of the first step.
static int test_slow_regime_two_effects_xy(void)
{
    RG_SAN_SKIP();
    tb_synth_opts so = rg_opts(TB_EFFECT_CURRENT, 43);
    so.noise_m = RG_REAL_NOISE_M;
    so.more[0] = TB_EFFECT_SERVO_LAG;
    so.nmore = 1;
    tb_discover_opts o = tb_discover_opts_default();
    o.stability = false;
    tb_synth_truth tr;
    tb_manifest man;
    tb_discovery d;
    char *truth = NULL;
    if (rg_discover("two_effects", &so, &o, &tr, &truth, &man, &d)) { free(truth); return 1; }
    const char *hidden = strstr(truth, "\"hidden\"");
    const char *lag = hidden ? strstr(hidden, "\"servo_lag\"") : NULL;
    double tau = lag ? tb_test_json_num(lag, "tau") : NAN;
    int found = 0, ok = 1;
    for (int k = 0; k < d.n_steps; k++) {
        const tb_ext_step *st = &d.steps[k];
        if (st->kind != TB_STEP_EFFECT) continue;
        const double *truth_p = st->effect == TB_EFFECT_CURRENT ? tr.params : st->effect == TB_EFFECT_SERVO_LAG ? &tau : NULL;
        if (!truth_p) continue;
        found++;
        for (int i = 0; i < st->np; i++) {
            fprintf(stderr, "  step %d %s: %s %.5g +- %.2g, truth %.5g (%.2f SE)\n", k + 1, tb_effect_name(st->effect),
                    tb_effect_param_name(st->effect, i), st->params[i], st->params_se[i], truth_p[i],
                    (st->params[i] - truth_p[i]) / st->params_se[i]);
            if (!(fabs(st->params[i] - truth_p[i]) <= 3 * st->params_se[i])) ok = 0;
        }
    }
    free(truth);
    tb_discovery_free(&d);
    tb_manifest_free(&man);
    CHECK(isfinite(tau));
    CHECK(found == 2);
    CHECK(ok);
    return 0;
}

// A servo zero offset of 0.1 rad (5.7 deg) in the same campaign: the per-trial
// initial yaw rate, and a lift coefficient that the short windows hardly
// determine, let the base model mimic the steady extra turn over 5 s, so the
// held-out trials cannot confirm it (about 0.4 % against the 1 % needed).
// What must hold: no other cause is named; the offset is the only
// significant candidate, fitted within 3 SE; and the summary says it is
// significant but unconfirmed, rather than that nothing is.
static int test_slow_regime_bias_offset_unconfirmed(void)
{
    RG_SAN_SKIP();
    tb_synth_opts so = rg_opts(TB_EFFECT_BIAS_OFFSET, 43);
    so.noise_m = RG_REAL_NOISE_M;
    so.params_given = true;
    so.params[0] = 0.1;
    tb_discover_opts o = tb_discover_opts_default();
    o.stability = false;
    tb_synth_truth tr;
    tb_manifest man;
    tb_discovery d;
    char *truth = NULL;
    if (rg_discover("bias_offset_unconfirmed", &so, &o, &tr, &truth, &man, &d)) { free(truth); return 1; }
    free(truth);
    const tb_candidate *ca = &d.cand[TB_EFFECT_BIAS_OFFSET];
    fprintf(stderr, "  bias_offset: named %s, delta %.4g +- %.2g (truth %.4g), p %.2g, held-out gain %.2f %%\n",
            tb_effect_name(d.effect), ca->params[0], ca->params_se[0], tr.params[0], ca->p_value, ca->reduction_pct);
    int ok = d.effect == TB_EFFECT_NONE || d.effect == TB_EFFECT_BIAS_OFFSET;
    for (int e = 1; e < TB_EFFECT_COUNT; e++)
        if (e != TB_EFFECT_BIAS_OFFSET && d.cand[e].significant) {
            fprintf(stderr, "  %s is significant too (p %.2g)\n", tb_effect_name((tb_effect_id)e), d.cand[e].p_value);
            ok = 0;
        }
    ok = ok && ca->significant && fabs(ca->params[0] - tr.params[0]) <= 3 * ca->params_se[0];
    if (d.effect == TB_EFFECT_NONE) ok = ok && strstr(d.signature, "bias_offset") && strstr(d.signature, "do not confirm");
    tb_discovery_free(&d);
    tb_manifest_free(&man);
    CHECK(ok);
    return 0;
}

// A real-shaped campaign of 6 patterns at the real tracks' noise with the
// library term `term` hidden (its truth kept from discover), discovered
// without the resampling.
static int rg_discover_term(const char *name, const tb_term *term, unsigned long long seed, tb_manifest *man,
                            tb_discovery *d)
{
    tb_synth_opts so = rg_opts(TB_EFFECT_NONE, seed);
    so.npatterns = 6;
    so.noise_m = RG_REAL_NOISE_M;
    so.nterms = 1;
    so.term[0] = *term;
    tb_discover_opts o = tb_discover_opts_default();
    o.stability = false;
    tb_synth_truth tr;
    char *text = NULL;
    int rc = rg_discover(name, &so, &o, &tr, &text, man, d);
    free(text);
    return rc;
}

// A hidden library term in real-shaped campaigns (6 patterns x 2 repetitions
// of 5 s windows of a robot already swimming, phase not recorded, positions
// only, the real tracks' noise): a surge force 0.002 N s^2 * alphadot^2, the
// form of the extra thrust that discovery names first on the real Tan-lab
// robot. In at least 2 of 3 seeds it is found with its equation, form and
// coefficient (within 3 SE); in none is a listed effect, which it is not,
// in the extension. (Before the screening eliminated the trials' phases and
// initial velocities, and before terms competed with a leading listed
// effect, one seed named tail_flex and another aoa_drag.)
static int test_slow_regime_hidden_term(void)
{
    RG_SAN_SKIP();
    tb_term truth;
    CHECK_OK(tb_term_parse("surge:alphadot*alphadot=0.002", &truth));
    int found = 0;
    for (int s = 0; s < 3; s++) {
        tb_manifest man;
        tb_discovery d;
        char name[64];
        snprintf(name, sizeof name, "term%d", s);
        if (rg_discover_term(name, &truth, 5 + (unsigned long long)s, &man, &d)) return 1;
        int listed = 0, hit = 0;
        for (int k = 0; k < d.n_steps; k++) {
            const tb_ext_step *st = &d.steps[k];
            if (st->kind == TB_STEP_EFFECT) {
                fprintf(stderr, "  seed %d: step %d is the listed %s\n", 5 + s, k + 1, tb_effect_name(st->effect));
                listed++;
                continue;
            }
            fprintf(stderr, "  seed %d: step %d %s:%s coef %.4g +- %.2g (truth %.4g)\n", 5 + s, k + 1, st->equation, st->term,
                    st->params[0], st->params_se[0], truth.coef);
            if (strcmp(st->equation, "surge") == 0 && strcmp(st->term, "alphadot*alphadot") == 0 &&
                fabs(st->params[0] - truth.coef) <= 3 * st->params_se[0])
                hit = 1;
        }
        found += hit;
        tb_discovery_free(&d);
        tb_manifest_free(&man);
        CHECK(listed == 0);
    }
    fprintf(stderr, "  found in %d of 3 seeds\n", found);
    CHECK(found >= 2);
    return 0;
}

// A constant side force hidden in the real-shaped regime (seed 5, 6
// patterns): found as itself, sway:1 within 3 SE, and nothing else kept.
// With the design's fixed biases alpha^2 is nearly constant, and before each
// fit started from its own start model's nuisances the extension named
// sway:alpha*alpha, its backward check dropping sway:1, which had come first.
static int test_slow_regime_hidden_side_force(void)
{
    RG_SAN_SKIP();
    tb_term truth;
    CHECK_OK(tb_term_parse("sway:1=0.008", &truth));
    tb_manifest man;
    tb_discovery d;
    if (rg_discover_term("side", &truth, 5, &man, &d)) return 1;
    int ok = d.n_steps == 1;
    for (int k = 0; k < d.n_steps; k++) {
        const tb_ext_step *st = &d.steps[k];
        fprintf(stderr, "  step %d: %s%s%s, first parameter %.4g +- %.2g (truth sway:1 %.4g)\n", k + 1,
                st->kind == TB_STEP_TERM ? st->equation : tb_effect_name(st->effect), st->kind == TB_STEP_TERM ? ":" : "",
                st->kind == TB_STEP_TERM ? st->term : "", st->params[0], st->params_se[0], truth.coef);
    }
    if (d.n_steps >= 1) {
        const tb_ext_step *st = &d.steps[0];
        ok &= st->kind == TB_STEP_TERM && strcmp(st->equation, "sway") == 0 && strcmp(st->term, "1") == 0 &&
              fabs(st->params[0] - truth.coef) <= 3 * st->params_se[0];
    }
    fprintf(stderr, "  %s\n", d.extension_note);
    tb_discovery_free(&d);
    tb_manifest_free(&man);
    CHECK(ok);
    return 0;
}

// Nothing hidden, 2 % tracking glitches, at the real tracks' noise, three
// seeds with positions only and three with the body columns: `none` in at
// least 5 of 6 seeds, and the glitches are discounted.
static int test_slow_regime_none_glitches(void)
{
    const int nseeds = tb_test_san() ? 1 : 6;
    int none = 0;
    for (int s = 0; s < nseeds; s++) {
        tb_synth_opts so = rg_opts(TB_EFFECT_NONE, 300 + (unsigned long long)s);
        so.npatterns = 4;
        so.noise_m = RG_REAL_NOISE_M;
        so.glitch_frac = 0.02;
        so.columns = s % 2 ? TB_SYNTH_BODY : TB_SYNTH_XY; // half of the seeds with the measured body columns
        tb_discover_opts o = tb_discover_opts_default();
        tb_synth_truth tr;
        tb_manifest man;
        tb_discovery d;
        char *truth = NULL, name[64];
        snprintf(name, sizeof name, "none%d", s);
        if (rg_discover(name, &so, &o, &tr, &truth, &man, &d)) { free(truth); return 1; }
        free(truth);
        fprintf(stderr, "  seed %d: effect %s, %ld of %ld samples discounted, base RMS %.2f mm (noise %.2f mm)\n", 300 + s,
                tb_effect_name(d.effect), d.robust_discounted, d.robust_samples, 1e3 * d.cand[0].rms_m, 1e3 * d.noise_m);
        // 2 % glitches in runs of 1-3: about 1.5 % of the samples are displaced.
        int ok = d.robust_discounted > 0.005 * d.robust_samples && d.robust_discounted < 0.04 * d.robust_samples;
        none += d.effect == TB_EFFECT_NONE && rg_extension_empty(&man, &d);
        tb_discovery_free(&d);
        tb_manifest_free(&man);
        CHECK(ok);
    }
    fprintf(stderr, "  none in %d of %d seeds\n", none, nseeds);
    CHECK(none >= (nseeds == 6 ? 5 : nseeds));
    return 0;
}

// The phase is recovered within 20 deg (and within 3 SE) on every trial of
// at least 3 tail beats that it reports identifiable, at the real data's
// tracking noise (0.9 mm), from positions only; its SE is reported per
// trial. At this noise the SE is 7-13 deg (it is the initial velocities,
// fitted beside it, that limit it: with them fixed it is 2-5 deg), so 20 deg
// is about 2 SE: over 8 seeds x 12 trials, 8 of 96 trials are 20-43 deg off,
// all within 3.3 of their SEs (README).
static int test_slow_regime_phase_recovery(void)
{
    tb_synth_opts so = rg_opts(TB_EFFECT_NONE, 51);
    so.npatterns = tb_test_san() ? 2 : 4;
    so.noise_m = 0.9e-3;
    tb_discover_opts o = tb_discover_opts_default();
    o.effects_mask = 1u << TB_EFFECT_CURRENT; // the base fit and its nuisances are what is tested
    tb_synth_truth tr;
    tb_manifest man;
    tb_discovery d;
    char *truth = NULL;
    if (rg_discover("phase", &so, &o, &tr, &truth, &man, &d)) { free(truth); return 1; }
    int ok = 1, nchecked = 0;
    for (int i = 0; i < d.n_trials; i++) {
        const tb_trial_residual *r = &d.trials[i];
        const tb_trial *t = &man.trials[r->trial];
        double beats = r->duration_s * t->freq_hz;
        double truth_deg = rg_true_phase(truth, t->id);
        double err = fmod(r->phase_deg - truth_deg + 540, 360) - 180;
        fprintf(stderr, "  %s: phase %.1f +- %.1f deg, truth %.1f (error %.1f), %.1f beats, other mode dchi2 %.1f%s\n", t->id,
                r->phase_deg, r->phase_se_deg, truth_deg, err, beats, r->phase_alt_dchi2, r->phase_identifiable ? "" : " (not identifiable)");
        if (!r->phase_fitted) ok = 0;
        if (beats < 3 || !r->phase_identifiable) continue;
        nchecked++;
        if (!(fabs(err) < 20 && fabs(err) < 3 * r->phase_se_deg + 1e-9)) ok = 0;
    }
    free(truth);
    tb_discovery_free(&d);
    tb_manifest_free(&man);
    CHECK(nchecked >= (tb_test_san() ? 3 : 6));
    CHECK(ok);
    return 0;
}

// Bad input: a window that ends after the trial names both times; a window
// shorter than one beat without the phase is refused by synth; a track
// shorter than one beat whose phase would have to be fitted is refused by
// discovery.
static int test_regime_bad_windows(void)
{
    char out[4096], dir[1100];
    snprintf(dir, sizeof dir, "%s/bad", tb_test_tmpdir());
    int rc = tb_test_capture(out, sizeof out, "'%s' synth --effect none --seed 1 --window 4-12:5 -o '%s' 2>&1", tb_test_bin(), dir);
    fprintf(stderr, "  %s", out);
    CHECK(rc == 1 && strstr(out, "17 s") && strstr(out, "15 s"));
    rc = tb_test_capture(out, sizeof out, "'%s' synth --effect none --seed 1 --window 4:0.8 --no-phase -o '%s' 2>&1",
                         tb_test_bin(), dir);
    fprintf(stderr, "  %s", out);
    CHECK(rc == 1 && strstr(out, "shorter than one tail beat"));
    rc = tb_test_capture(out, sizeof out, "'%s' synth --effect none --seed 1 --window 4:5 --no-phase --patterns 2 --reps 1 --fps 60 "
                         "-o '%s' 2>&1 && '%s' discover '%s/manifest.csv' --max-duration 0.9 2>&1", tb_test_bin(), dir,
                         tb_test_bin(), dir);
    fprintf(stderr, "  %s", out);
    CHECK(rc == 1 && strstr(out, "shorter than one tail beat") && strstr(out, "phase"));
    rc = tb_test_capture(out, sizeof out, "'%s' synth --effect none --seed 1 --columns vel -o '%s' 2>&1", tb_test_bin(), dir);
    CHECK(rc == 2 && strstr(out, "--columns"));
    return 0;
}

// A phase the track cannot determine is reported as not identifiable, not
// given as a number: at 8 mm of tracking noise (far above the tail-beat
// weave) every trial whose phase SE reaches 30 deg says so, and some do.
static int test_slow_regime_phase_not_identifiable(void)
{
    tb_synth_opts so = rg_opts(TB_EFFECT_NONE, 61);
    so.npatterns = 2;
    so.noise_m = 8e-3;
    tb_discover_opts o = tb_discover_opts_default();
    o.effects_mask = 1u << TB_EFFECT_CURRENT;
    o.max_steps = 1;
    o.stability = false;
    tb_synth_truth tr;
    tb_manifest man;
    tb_discovery d;
    char *truth = NULL;
    if (rg_discover("phase_noisy", &so, &o, &tr, &truth, &man, &d)) { free(truth); return 1; }
    int ok = 1, flagged = 0;
    for (int i = 0; i < d.n_trials; i++) {
        const tb_trial_residual *r = &d.trials[i];
        fprintf(stderr, "  %s: phase %.1f +- %.1f deg, other mode dchi2 %.1f, %s\n", man.trials[r->trial].id, r->phase_deg,
                r->phase_se_deg, r->phase_alt_dchi2, r->phase_identifiable ? "identifiable" : "not identifiable");
        if (r->phase_se_deg >= 30 && r->phase_identifiable) ok = 0;
        flagged += !r->phase_identifiable;
    }
    free(truth);
    tb_discovery_free(&d);
    tb_manifest_free(&man);
    CHECK(ok);
    CHECK(flagged >= 1);
    return 0;
}

// A number of trial id's entry in truth.json "per_trial".
static double ms_true(const char *truth, const char *id, const char *key)
{
    char pat[200];
    snprintf(pat, sizeof pat, "\"trial\": \"%s\"", id);
    const char *p = strstr(truth, pat);
    return p ? tb_test_json_num(p, key) : NAN;
}

// The measured start of --columns body files: with no current and no
// timebase the ground velocity is the water-relative one, so each trial's
// measured u, v, r at t_start (a local fit of the noisy columns) must lie
// within 3.5 of its own SE of the truth, and the columns' scatter, estimated
// from the data, must match the noise synth added (3 mm/s, 0.05 rad/s:
// README's synth section). Small enough for the sanitizers: the
// prior rows and their bookkeeping run there too.
static int test_slow_regime_measured_start_priors(void)
{
    tb_synth_opts so = rg_opts(TB_EFFECT_NONE, 71);
    so.npatterns = 2;
    so.noise_m = 0.9e-3;
    so.columns = TB_SYNTH_BODY;
    tb_discover_opts o = tb_discover_opts_default();
    o.effects_mask = 1u << TB_EFFECT_CURRENT;
    o.max_steps = 1;
    o.stability = false;
    tb_synth_truth tr;
    tb_manifest man;
    tb_discovery d;
    char *truth = NULL;
    if (rg_discover("measured_start", &so, &o, &tr, &truth, &man, &d)) { free(truth); return 1; }
    int ok = d.n_start_priors == d.n_trials && strcmp(d.nu_start, "measured") == 0;
    const char *keys[3] = {"u0", "v0", "r0"};
    for (int i = 0; i < d.n_trials; i++) {
        const tb_trial_residual *r = &d.trials[i];
        const char *id = man.trials[r->trial].id;
        ok = ok && r->start_prior;
        for (int q = 0; q < 3; q++) {
            double t = ms_true(truth, id, keys[q]), z = (r->meas_uvr0[q] - t) / r->meas_uvr0_se[q];
            fprintf(stderr, "  %s %s: measured %.4g +- %.2g, truth %.4g (%.2f SE); model start %.4g\n", id, keys[q],
                    r->meas_uvr0[q], r->meas_uvr0_se[q], t, z, q == 0 ? r->u0_mps : q == 1 ? r->v0_mps : r->r0_radps);
            if (!(fabs(z) < 3.5)) ok = 0;
        }
    }
    fprintf(stderr, "  column scatter u %.4g, v %.4g m/s, r %.4g rad/s; prior sigmas %.3g, %.3g m/s, %.3g rad/s\n",
            d.meas_sd_uvr[0], d.meas_sd_uvr[1], d.meas_sd_uvr[2], d.prior_sigma_uvr[0], d.prior_sigma_uvr[1],
            d.prior_sigma_uvr[2]);
    free(truth);
    tb_discovery_free(&d);
    tb_manifest_free(&man);
    CHECK(ok);
    CHECK_NEAR(d.meas_sd_uvr[0], 0.003, 0.0006);
    CHECK_NEAR(d.meas_sd_uvr[1], 0.003, 0.0006);
    CHECK_NEAR(d.meas_sd_uvr[2], 0.05, 0.01);
    return 0;
}
