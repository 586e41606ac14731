// The scorecard's independent generator (tests/scorecard/scorecard_gen.c: the
// paper's model written again, integrated by RK4, nothing of tailbeat linked)
// against discovery: a campaign with nothing planted must give no step, and
// a strong water current must be found with its size, windows recorded 10
// to 30 s into each trial must start where the robot was, and a parameter
// fitted onto its bound must be reported so. The whole scorecard is `make
// scorecard`.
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

// The scorecard's own draw (tests/scorecard/run.sh, GENOPTS): with --seed
// and --index, one of its campaigns.
#define SC_DRAW "--trials 10 --trials-moving 12 --rest-s 20,22 --window-s 8,10"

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

// Windows of a robot already swimming, recorded from 10 to 30 s after each
// command began (t_start 0, the manifest's start `moving`): each trial's
// fitted starting velocities against the generator's own at the first
// sample (truth.ini's [starts]), and the fits' convergence. Simulated from
// t_start, the velocities fitted there decayed before the first sample, a
// spin or a surge there only turned or shifted the track as the pose does:
// r0 came out at 2 to 4 rad/s for truths of 0.1 to 0.4, u0 below 0 for a
// robot at 3 cm/s, and no fit converged.
static int test_slow_scorecard_moving_window_starts(void)
{
    if (tb_test_san()) SKIP("a whole discovery: the normal build runs it");
    char dir[700], path[800];
    snprintf(dir, sizeof dir, "%s/moving", tb_test_tmpdir());
    CHECK(tb_test_sh("%s gen --seed 7 --index 5 --out %s --truth none --trials-moving 8 --start moving --phase yes "
                     "--window-s 8,8 --noise-mm 1",
                     sc_gen(), dir) == 0);
    CHECK(tb_test_sh("%s discover %s/manifest.csv --json --quiet --no-stability --max-steps 1 -o %s/r.json --table %s/t.csv",
                     tb_test_bin(), dir, dir, dir) == 0);
    // The table's simulation start of the first trial is its file's first sample.
    snprintf(path, sizeof path, "%s/t.csv", dir);
    char *tab = tb_test_slurp(path);
    snprintf(path, sizeof path, "%s/traj/c05_t00.csv", dir);
    char *trj = tb_test_slurp(path);
    const char *hdr = tab ? strstr(tab, ",from_r_radps,from_t_s\n") : NULL, *row = tab ? strstr(tab, "\nc05_t00,") : NULL;
    const char *t0 = trj ? strstr(trj, "\nt,x,y,ok\n") : NULL, *eol = row ? strchr(row + 1, '\n') : NULL;
    const char *last = row && eol ? eol : NULL;
    while (last && last > row && last[-1] != ',') last--;
    const double from_t = last ? strtod(last, NULL) : NAN, first = t0 ? strtod(t0 + 10, NULL) : NAN;
    fprintf(stderr, "  c05_t00: simulated from %.4g s, its first sample at %.4g s\n", from_t, first);
    free(tab);
    free(trj);
    CHECK(hdr != NULL);
    CHECK(first > 5 && fabs(from_t - first) < 1e-6);
    snprintf(path, sizeof path, "%s/r.json", dir);
    char *js = tb_test_slurp(path);
    CHECK(js != NULL);
    double su = 0, sr = 0;
    int n = 0;
    for (int i = 0; i < 8; i++) {
        char id[40], key[64];
        snprintf(id, sizeof id, "\"trial\": \"c05_t%02d\"", i);
        const char *t = strstr(js, id);
        if (!t) continue;
        snprintf(key, sizeof key, "c05_t%02d.u0", i);
        const double u = sc_truth(dir, key);
        snprintf(key, sizeof key, "c05_t%02d.r0", i);
        const double r = sc_truth(dir, key);
        const double fu = tb_test_json_num(t, "u0"), fr = tb_test_json_num(t, "r0");
        fprintf(stderr, "  %s: u0 %.4f (truth %.4f) m/s, r0 %.3f (truth %.3f) rad/s\n", id + 10, fu, u, fr, r);
        su += (fu - u) * (fu - u);
        sr += (fr - r) * (fr - r);
        n++;
    }
    const char *cv = strstr(js, "\"convergence\"");
    const double fits = cv ? tb_test_json_num(cv, "fits") : NAN, conv = cv ? tb_test_json_num(cv, "converged") : NAN;
    free(js);
    fprintf(stderr, "  RMS error u0 %.2g m/s, r0 %.2g rad/s over %d trials; %.0f of %.0f fits converged\n", sqrt(su / n),
            sqrt(sr / n), n, conv, fits);
    CHECK(n == 8);
    CHECK(sqrt(su / n) < 0.005 && sqrt(sr / n) < 0.15);
    CHECK(conv >= 0.8 * fits);
    return 0;
}

// Nothing planted, and the linear drag's candidate fits its b to its floor
// of 0 (on this campaign, seed 1 index 0 of the scorecard's draw): its
// column is zero there (a reflected central difference), so its variance
// inflation is infinite. The candidate says that it ends on its bound, not
// that the campaign confounds it with the others, and its fit, with b held
// there, ends by its convergence test (with the held column in the test's
// partition the decrement is infinite, and every such fit runs to its cap).
static int test_slow_scorecard_param_on_bound(void)
{
    if (tb_test_san()) SKIP("a whole discovery: the normal build runs it");
    char dir[700], path[800];
    snprintf(dir, sizeof dir, "%s/bound", tb_test_tmpdir());
    CHECK(tb_test_sh("%s gen --seed 1 --index 0 --out %s " SC_DRAW, sc_gen(), dir) == 0);
    CHECK(tb_test_sh("%s discover %s/manifest.csv --json --quiet --no-stability -o %s/r.json", tb_test_bin(), dir, dir) == 0);
    snprintf(path, sizeof path, "%s/r.json", dir);
    char *js = tb_test_slurp(path);
    CHECK(js != NULL);
    const char *c = strstr(js, "\"candidates\"");
    const char *ld = c ? strstr(c, "\"effect\": \"linear_drag\"") : NULL;
    const char *next = ld ? strstr(ld + 1, "\"effect\": ") : NULL;
    const char *why = ld ? strstr(ld, "\"reason\": ") : NULL;
    const double b = ld ? tb_test_json_num(ld, "b") : NAN;
    const char *bound = "\"reason\": \"parameter b ends on its bound";
    int ok = ld && why && (!next || why < next) && b == 0 && strncmp(why, bound, strlen(bound)) == 0;
    if (why) fprintf(stderr, "  linear_drag b = %g: %.90s\n", b, why);
    const char *cv = ld ? strstr(ld, "\"converged\": ") : NULL;
    const bool converged = cv && (!next || cv < next) && strncmp(cv + 13, "true", 4) == 0;
    const double dec = cv ? tb_test_json_num(ld, "decrement") : NAN;
    fprintf(stderr, "  its fit %s, decrement %g\n", converged ? "converged" : "did not converge", dec);
    ok = ok && converged && dec <= 0.01;
    free(js);
    CHECK(ok);
    return 0;
}

// A water current and an aoa_drag hidden together (seed 1, campaign 9 of the
// scorecard's draw: ten trials from rest, phase not recorded), aoa_drag's
// kd1 confounded with the other parameters there (a variance inflation of
// about 5e3). The second step must be aoa_drag judged on its cd1, as the
// leading step judges it, with kd1 held at 0 (no SE) and cd1 within 3 SE of
// the planted value; fitted with kd1 free it was not determined, and a law
// of C_D in |bias| took the step instead.
static int test_slow_scorecard_aoa_drag_second_step(void)
{
    if (tb_test_san()) SKIP("a whole discovery: the normal build runs it");
    char dir[700], path[800];
    snprintf(dir, sizeof dir, "%s/two", tb_test_tmpdir());
    CHECK(tb_test_sh("%s gen --seed 1 --index 9 --out %s " SC_DRAW, sc_gen(), dir) == 0);
    const double cd1 = sc_truth(dir, "effect2.cd1");
    char *ini = NULL;
    snprintf(path, sizeof path, "%s/truth.ini", dir);
    CHECK((ini = tb_test_slurp(path)) != NULL);
    const int planted = strstr(ini, "effect1 = current") && strstr(ini, "effect2 = aoa_drag");
    free(ini);
    CHECK(planted && isfinite(cd1));
    CHECK(tb_test_sh("%s discover %s/manifest.csv --json --quiet --no-stability -o %s/r.json", tb_test_bin(), dir, dir) == 0);
    snprintf(path, sizeof path, "%s/r.json", dir);
    char *js = tb_test_slurp(path);
    CHECK(js != NULL);
    const char *ext = strstr(js, "\"extension\"");
    const char *cur = ext ? strstr(ext, "\"effect\": \"current\"") : NULL;
    const char *aoa = ext ? strstr(ext, "\"effect\": \"aoa_drag\"") : NULL;
    const char *se = aoa ? strstr(aoa, "\"params_se\"") : NULL;
    const double f1 = aoa ? tb_test_json_num(aoa, "cd1") : NAN, k1 = aoa ? tb_test_json_num(aoa, "kd1") : NAN;
    const double s1 = se ? tb_test_json_num(se, "cd1") : NAN, sk = se ? tb_test_json_num(se, "kd1") : NAN;
    fprintf(stderr, "  steps: current %s, aoa_drag %s: cd1 %.4g +- %.2g (planted %.4g), kd1 %g +- %g\n", cur ? "yes" : "no",
            aoa ? "yes" : "no", f1, s1, cd1, k1, sk);
    const int ok = cur && aoa && k1 == 0 && isnan(sk) && s1 > 0 && fabs(f1 - cd1) <= 3 * s1;
    free(js);
    CHECK(ok);
    return 0;
}

// Each listed effect hidden in turn in the independent generator's campaign
// (eight trials from rest, 15 s, the phase recorded, 2 mm of noise) at 8
// times its detection limit: discovery names it (the leading step or a
// later one), each of its parameters (`params`, comma-separated) it
// estimates within 3 SE of the planted one (a held parameter, at 0 with no
// SE, is not estimated), and the held-out error falls. The data are not
// synth's: the paper's model written again, integrated by RK4. (A servo lag
// there is the generator's floor of 10 ms at any size, and its fit ends at
// 5 ms +- 17 ms: slow_discover_servo_lag keeps synth's, and the
// scorecard's 20 s trials estimate it.)
// Discovery on the generator's campaign `draw` must make each effect of
// `spec` ("effect=param,param;effect=param", in truth.ini's order) a step
// of the extension, every estimated parameter within 3 SE of the planted,
// the held-out error lower; with `exact`, no other step.
static int sc_effects_in(const char *spec, const char *draw, bool exact)
{
    if (tb_test_san()) SKIP("a whole discovery: the normal build runs it");
    char dir[700], path[800], key[96], list[256];
    snprintf(dir, sizeof dir, "%s/c", tb_test_tmpdir());
    CHECK(tb_test_sh("%s gen --out %s %s", sc_gen(), dir, draw) == 0);
    CHECK(tb_test_sh("%s discover %s/manifest.csv --json --quiet --no-stability -o %s/r.json", tb_test_bin(), dir, dir) == 0);
    snprintf(path, sizeof path, "%s/r.json", dir);
    char *js = tb_test_slurp(path);
    CHECK(js != NULL);
    const char *ext = strstr(js, "\"extension\"");
    const double before = tb_test_json_num(js, "heldout_rms_before"), after = tb_test_json_num(js, "heldout_rms_after");
    int ok = ext && after < before, n_eff = 0;
    fprintf(stderr, "  held-out %.3f -> %.3f mm\n", 1e3 * before, 1e3 * after);
    snprintf(list, sizeof list, "%s", spec);
    for (char *s1 = NULL, *item = strtok_r(list, ";", &s1); item; item = strtok_r(NULL, ";", &s1)) {
        char *eq = strchr(item, '=');
        if (!eq) break;
        *eq = '\0';
        n_eff++;
        char mark[96];
        snprintf(mark, sizeof mark, "\"effect\": \"%s\"", item);
        const char *st = ext ? strstr(ext, mark) : NULL;
        const char *se = st ? strstr(st, "\"params_se\"") : NULL;
        ok = ok && st && se;
        fprintf(stderr, "  %s: %s", item, st ? "a step" : "NOT a step");
        for (char *s2 = NULL, *pn = strtok_r(eq + 1, ",", &s2); st && se && pn; pn = strtok_r(NULL, ",", &s2)) {
            snprintf(key, sizeof key, "effect%d.%s", n_eff, pn);
            const double truth = sc_truth(dir, key), v = tb_test_json_num(st, pn), s = tb_test_json_num(se, pn);
            fprintf(stderr, "; %s %.5g +- %.2g (planted %.5g)", pn, v, s, truth);
            ok = ok && isfinite(truth) && ((isnan(s) && v == 0) || (s > 0 && fabs(v - truth) <= 3 * s));
        }
        fprintf(stderr, "\n");
    }
    if (exact) { // as many steps as effects: each step has one "params_at_step"
        int steps = 0;
        const char *end = ext ? strstr(ext, "\"residual_signature\"") : NULL;
        for (const char *q = ext; q && end && (q = strstr(q + 1, "\"params_at_step\":")) && q < end;) steps++;
        fprintf(stderr, "  %d steps for %d effects\n", steps, n_eff);
        ok = ok && steps == n_eff;
    }
    free(js);
    CHECK(ok);
    return 0;
}

static int sc_effect(const char *effect, const char *params)
{
    char draw[256], spec[128];
    snprintf(draw, sizeof draw, "--seed 7 --index 3 --truth %s --size 8 --trials 8 --start rest --phase yes --rest-s 15,15 "
             "--noise-mm 2", effect);
    snprintf(spec, sizeof spec, "%s=%s", effect, params);
    return sc_effects_in(spec, draw, false);
}

static int test_slow_scorecard_effect_bias_offset(void) { return sc_effect("bias_offset", "delta"); }
static int test_slow_scorecard_effect_aoa_drag(void) { return sc_effect("aoa_drag", "cd1,kd1"); }
static int test_slow_scorecard_effect_linear_drag(void) { return sc_effect("linear_drag", "b"); }
static int test_slow_scorecard_effect_tail_flex(void) { return sc_effect("tail_flex", "gain,lag"); }
static int test_slow_scorecard_effect_timebase(void) { return sc_effect("timebase", "scale"); }
// A time base in windows recorded 10-30 s after the command's start, whose
// phase is recorded at that start: the phase runs `scale` times as long
// before the window, and the cost in the scale has a valley every few
// hundredths (the scorecard's campaign 31 of seed 1, planted 1.022).
// Each trial's phase in the output is the one the model starts it from:
// the generator's command phase at the first sample, in true time, to
// within 45 deg (the time base's 3 SE over the leads; carried over a 10-30
// s lead at the recorded rate instead, it is 80-230 deg off).
static int test_slow_scorecard_timebase_late_windows(void)
{
    const int rc = sc_effects_in("timebase=scale", "--seed 1 --index 31 " SC_DRAW, false);
    if (rc || tb_test_san()) return rc; // (a failure, or the sanitizers' skip)
    char dir[700], path[800], key[96], err[256];
    snprintf(dir, sizeof dir, "%s/c", tb_test_tmpdir());
    snprintf(path, sizeof path, "%s/r.json", dir);
    char *js = tb_test_slurp(path);
    tb_jv root;
    CHECK(js && tb_jv_parse(js, &root, err, sizeof err) == 0);
    free(js);
    const tb_jv *trials = tb_jv_get(&root, "trials");
    int ok = trials && trials->type == TB_JV_ARR && trials->n > 0, near = 0;
    for (int i = 0; ok && i < trials->n; i++) {
        const char *id = tb_jv_str(tb_jv_get(&trials->items[i], "trial"));
        const double ph = tb_jv_num(tb_jv_get(&trials->items[i], "phase_deg"));
        snprintf(key, sizeof key, "%s.phase0_deg", id ? id : "?");
        const double truth = sc_truth(dir, key), dd = fabs(remainder(ph - truth, 360));
        ok = isfinite(truth) && isfinite(ph);
        near += dd <= 45;
        if (dd > 45) fprintf(stderr, "  %s: phase %.1f deg, the generator's %.1f\n", id ? id : "?", ph, truth);
    }
    fprintf(stderr, "  %d of %d trials' phases within 45 deg of the generator's\n", near, trials ? trials->n : 0);
    ok = ok && near == trials->n;
    tb_jv_free(&root);
    CHECK(ok);
    return 0;
}

// A bias offset and a tail gain hidden together, from rest, phases not
// recorded: each has a library term nearly its twin (yaw:u*abs(u), the
// offset's moment; surge:alphadot*alphadot, the gain's thrust). Both
// listed effects, with their parameters, and nothing else (the
// scorecard's campaign 33 of seed 1).
static int test_slow_scorecard_two_listed_over_terms(void)
{
    return sc_effects_in("bias_offset=delta;tail_flex=gain", "--seed 1 --index 33 " SC_DRAW, true);
}
