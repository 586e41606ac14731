// The real robot end to end, as a user runs it: `tailbeat import tanlab` on
// ../shared/real/tanlab-koopman (all 72 trials), then `tailbeat discover
// MANIFEST --json` with no flags. The manifest's `# robot: unknown` mark must
// switch the unknown-robot identification on, and the physics must beat the
// data-driven EDMD yardstick on the held-out trials.
//
// The goal: a held-out error of at most 12 mm for the extended model,
// below the yardstick's. With the unknown-robot fit, the per-trial phase and
// initial-state nuisances (the measured u, v, r as priors) and the
// extension it is well below both (docs/real-robot.md has the figures).
#include <sys/stat.h>

#include "harness.h"
#include "jsonv.h"

static double rr_in(const char *json, const char *obj, const char *key)
{
    char pat[128];
    snprintf(pat, sizeof pat, "\"%s\"", obj);
    const char *p = strstr(json, pat);
    return p ? tb_test_json_num(p + strlen(pat), key) : NAN;
}

// Held-out error of the extended model: the last step of `extension` (the
// named effect's when there is no extension).
static double rr_extended(const char *json)
{
    const char *p = strstr(json, "\"extension\"");
    if (!p || !(p = strchr(p, '['))) return rr_in(json, "gain", "heldout_rms_after");
    int depth = 0;
    const char *e = p, *last = NULL;
    for (; *e; e++) {
        if (*e == '[') depth++;
        else if (*e == ']' && --depth == 0) break;
        else if (strncmp(e, "\"heldout_rms_m\"", 15) == 0) last = e;
    }
    return last ? tb_test_json_num(last - 1, "heldout_rms_m") : rr_in(json, "gain", "heldout_rms_after");
}

// The 72 real trials imported as a user does, into the test's folder `sub`:
// man and res (cap each) receive the manifest's and the result's paths.
// 0, TB_SKIP (under the sanitizers, without TB_REAL_FULL, without the data;
// the whole default discovery on 72 trials costs minutes of CPU: too long
// for `make test`, `make check-real` runs it), or 1 when the import fails.
static int rr_import(const char *sub, char *man, char *res, size_t cap)
{
    if (tb_test_san()) SKIP("the 72 real trials take minutes under the sanitizers");
    if (!getenv("TB_REAL_FULL")) SKIP("the real-robot discoveries run with `make check-real` (TB_REAL_FULL=1)");
    const char *sh = tb_test_shared();
    char root[1200];
    snprintf(root, sizeof root, "%s/real/tanlab-koopman/trainingData", sh ? sh : "");
    struct stat sb;
    if (!sh || stat(root, &sb) != 0) SKIP("../shared/real/tanlab-koopman/trainingData not found");
    snprintf(man, cap, "%s/%s/manifest.csv", tb_test_tmpdir(), sub);
    snprintf(res, cap, "%s/%s/result.json", tb_test_tmpdir(), sub);
    CHECK(tb_test_sh("'%s' import tanlab '%s' -o '%s' >/dev/null 2>&1", tb_test_bin(), root, man) == 0);
    return 0;
}

static int test_slow_realrobot_tanlab_no_flags(void)
{
    char man[1300], res[1300];
    int st = rr_import("realrobot", man, res, sizeof man);
    if (st) return st;
    char *text = tb_test_slurp(man);
    CHECK(text);
    int marked = strstr(text, "# robot: unknown") != NULL;
    free(text);
    CHECK(marked);
    CHECK(tb_test_sh("'%s' discover '%s' --json -o '%s'", tb_test_bin(), man, res) == 0);
    char *json = tb_test_slurp(res);
    CHECK(json);
    double before = rr_in(json, "gain", "heldout_rms_before"), after = rr_extended(json);
    double edmd = rr_in(json, "yardstick", "heldout_rms_m");
    const char *id = strstr(json, "\"identifiability\"");
    const char *fitted = id ? strstr(id, "\"treatment\": \"fitted\"") : NULL;
    fprintf(stderr, "  72 real trials: held-out base %.1f mm, extended %.1f mm, EDMD yardstick %.1f mm; "
                    "target 12 mm (%s by %.1f mm)\n", 1e3 * before, 1e3 * after, 1e3 * edmd,
            after <= 0.012 ? "met" : "missed", 1e3 * fabs(after - 0.012));
    int ok = id && fitted && isfinite(edmd) && after < edmd && after <= 0.012 && after <= before + 1e-12;
    // The base model's error over every trial, in the summary, is its own:
    // between its training fit's and about its held-out error (it read
    // 32.5 mm when the extension, led by a library term, had refitted the
    // base model's nuisances in place for the extended model).
    const char *lv = strstr(json, " leaves ");
    double all_mm = NAN;
    char unit[8] = "";
    if (lv && sscanf(lv + 8, "%lf %*s %*f %7s", &all_mm, unit) == 2 && strcmp(unit, "mm") != 0) all_mm = NAN;
    double train_mm = 1e3 * rr_in(json, "base_model", "rms_m");
    fprintf(stderr, "  base model over every trial %.2f mm (training fit %.2f mm, held-out %.2f mm)\n", all_mm, train_mm,
            1e3 * before);
    ok = ok && all_mm >= 0.9 * train_mm && all_mm <= 1.5 * fmax(train_mm, 1e3 * before);
    // No listed effect's fit ends above the base model it extends (the base
    // model is each one's nested parent; servo_lag ended at 5.38 mm against
    // 4.59 on half of these trials, lost from its 50 ms start).
    const char *cands = strstr(json, "\"candidates\""), *ext = strstr(json, "\"extension\"");
    for (const char *q = cands; q && ext && (q = strstr(q + 1, "\"rms_m\": ")) && q < ext;) {
        double rms = strtod(q + 9, NULL);
        if (rms > train_mm * 1e-3 * (1 + 1e-9)) {
            fprintf(stderr, "  a candidate's training RMS %.4f mm is above the base model's %.4f mm\n", 1e3 * rms, train_mm);
            ok = 0;
        }
    }
    CHECK(ok);
    // The paper's Table 2 for this campaign (per_pattern): each base
    // coefficient the identification determines, fitted pattern by pattern
    // (with C_D undetermined the later fits hold the whole body, and the
    // diagnostic once had nothing to fit), and only those.
    tb_jv root;
    char err[200];
    CHECK(tb_jv_parse(json, &root, err, sizeof err) == 0);
    free(json);
    const tb_jv *pp = tb_jv_get(&root, "per_pattern"), *coefs = tb_jv_get(pp, "coefficients"),
                *ip = tb_jv_get(tb_jv_get(&root, "identifiability"), "parameters");
    CHECK(tb_jv_true(tb_jv_get(pp, "done")) && coefs && coefs->type == TB_JV_ARR && coefs->n >= 1);
    CHECK(ip && ip->type == TB_JV_ARR);
    int determined = 0, listed = 0, fitted_rows = 0;
    for (int k = 0; k < ip->n; k++) {
        const char *nm = tb_jv_str(tb_jv_get(&ip->items[k], "name"));
        if (!nm || !(strcmp(nm, "cd") == 0 || strcmp(nm, "kd") == 0 || strcmp(nm, "cl_beta") == 0 || strcmp(nm, "tail_depth") == 0))
            continue;
        bool det = tb_jv_true(tb_jv_get(&ip->items[k], "determined")), in = false;
        for (int m = 0; m < coefs->n; m++) in = in || strcmp(tb_jv_str(&coefs->items[m]), nm) == 0;
        determined += det;
        listed += in;
        CHECK(in == det);
    }
    CHECK(listed == coefs->n && determined == coefs->n);
    const tb_jv *pats = tb_jv_get(pp, "patterns");
    CHECK(pats && pats->type == TB_JV_ARR && pats->n == 36);
    for (int k = 0; k < pats->n; k++)
        for (int m = 0; m < coefs->n; m++) fitted_rows += !tb_jv_true(tb_jv_get(tb_jv_get(&pats->items[k], tb_jv_str(&coefs->items[m])), "held"));
    fprintf(stderr, "  per pattern: %d coefficients, %d of %d pattern values determined\n", coefs->n, fitted_rows, coefs->n * pats->n);
    CHECK(fitted_rows > 0);
    tb_jv_free(&root);
    return 0;
}

// The text of `key`'s string value in the JSON object or array entry that
// starts at obj (bounded by the entry's closing brace; "" when absent).
static void rr_str(const char *obj, const char *end, const char *key, char *buf, size_t cap)
{
    char pat[96];
    snprintf(pat, sizeof pat, "\"%s\": \"", key);
    const char *p = obj ? strstr(obj, pat) : NULL;
    buf[0] = '\0';
    if (!p || (end && p > end)) return;
    p += strlen(pat);
    size_t n = 0;
    while (p[n] && p[n] != '"' && n + 1 < cap) n++;
    memcpy(buf, p, n);
    buf[n] = '\0';
}

// The two amplitude halves of the real trials and the whole set
// must name the same leading cause; where they do not, the output says that
// the answer is unstable and by how much: each half's own leading step with
// its held-out gain there, and the whole set's leading step fitted on the
// half too (whole_leader), both in the JSON and in the summary sentence.
static int test_slow_realrobot_tanlab_halves(void)
{
    char man[1300], res[1300];
    int st = rr_import("halves", man, res, sizeof man);
    if (st) return st;
    CHECK(tb_test_sh("'%s' discover '%s' --no-stability --check-subset amp_deg=15,25 --check-subset amp_deg=20,30 --json -o '%s'",
                     tb_test_bin(), man, res) == 0);
    char *json = tb_test_slurp(res);
    CHECK(json);
    const char *by = strstr(json, "\"leading_by_subset\"");
    const char *sig = strstr(json, "\"residual_signature\"");
    const char *stable = strstr(json, "\"leading_stable\": true");
    char names[3][64] = {"", "", ""}, subsets[3][64] = {"", "", ""};
    int ok = by && sig, n = 0;
    const char *arr_end = by ? strchr(by, ']') : NULL; // (the entries hold no arrays)
    for (const char *e = by ? strstr(by, "\"subset\"") : NULL; ok && e && e < arr_end && n < 3;) {
        const char *next = strstr(e + 1, "\"subset\""), *end = next && next < arr_end ? next : arr_end;
        rr_str(e, end, "subset", subsets[n], sizeof subsets[n]);
        rr_str(e, end, "effect", names[n], sizeof names[n]);
        const char *w = strstr(e, "\"whole_leader\""), *gp = strstr(e, "\"reduction_pct\"");
        bool differs = n > 0 && strcmp(names[n], names[0]) != 0;
        bool has_whole = w && w < end;
        double g = gp && gp < (has_whole ? w : end) ? tb_test_json_num(gp - 1, "reduction_pct") : NAN;
        fprintf(stderr, "  %s: %s (held-out gain %.1f %%)%s\n", subsets[n], names[n], g, has_whole ? ", whole set's step fitted there" : "");
        // A half naming another cause carries the whole set's step fitted on it.
        if (differs) {
            char step[64];
            rr_str(w, NULL, "step", step, sizeof step);
            ok = ok && has_whole && strcmp(step, names[0]) == 0 && isfinite(g);
            // The summary names the half, its cause and the whole set's step there.
            char say[512];
            snprintf(say, sizeof say, "%s names %s", subsets[n], names[n]);
            const char *at = strstr(sig, say);
            ok = ok && at && strstr(at, names[0]);
        }
        n++;
        e = next;
    }
    bool same = n == 3 && strcmp(names[1], names[0]) == 0 && strcmp(names[2], names[0]) == 0;
    fprintf(stderr, "  target: the same leading cause from both halves and the whole set: %s\n", same ? "met" : "MISSED");
    ok = ok && n == 3 && strcmp(subsets[0], "all") == 0 && (stable != NULL) == same &&
         (same || strstr(sig, "Which cause leads is not stable"));
    free(json);
    CHECK(ok);
    return 0;
}

// A discovery's answer as the invariance test compares it: the named
// effect, then each extension step's kind and name with its parameters as
// the step was added and their SEs, in order (n steps, at most 8 with 4
// parameters each), and each step's model confidence set (its members'
// names; one member: the data chose the step).
typedef struct rr_answer {
    char effect[64];
    int n;
    char step[8][96];
    char set[8][8][64];
    int nset[8];
    int np[8];
    double val[8][4], se[8][4];
} rr_answer;

// A step's name as the confidence sets write it: "surge:v*v", "bias_offset",
// "tail_depth~bias^2".
static void rr_step_name(const tb_jv *s, char *buf, size_t cap)
{
    const char *kind = tb_jv_str(tb_jv_get(s, "kind")), *eq = tb_jv_str(tb_jv_get(s, "equation"));
    if (kind && strcmp(kind, "law") == 0)
        snprintf(buf, cap, "%s~%s", tb_jv_str(tb_jv_get(s, "coefficient")) ? tb_jv_str(tb_jv_get(s, "coefficient")) : "?",
                 tb_jv_str(tb_jv_get(s, "factor")) ? tb_jv_str(tb_jv_get(s, "factor")) : "?");
    else if (kind && strcmp(kind, "term") == 0)
        snprintf(buf, cap, "%s:%s", eq ? eq : "?", tb_jv_str(tb_jv_get(s, "term")) ? tb_jv_str(tb_jv_get(s, "term")) : "?");
    else snprintf(buf, cap, "%s", tb_jv_str(tb_jv_get(s, "effect")) ? tb_jv_str(tb_jv_get(s, "effect")) : "?");
}

static int rr_answer_read(const char *path, rr_answer *a)
{
    memset(a, 0, sizeof *a);
    char *text = tb_test_slurp(path), err[256];
    tb_jv root;
    if (!text || tb_jv_parse(text, &root, err, sizeof err)) {
        fprintf(stderr, "  %s: %s\n", path, text ? err : "not readable");
        free(text);
        return 1;
    }
    free(text);
    snprintf(a->effect, sizeof a->effect, "%s", tb_jv_str(tb_jv_get(&root, "effect")) ? tb_jv_str(tb_jv_get(&root, "effect")) : "?");
    const tb_jv *ext = tb_jv_get(&root, "extension");
    for (int i = 0; ext && ext->type == TB_JV_ARR && i < ext->n && a->n < 8; i++) {
        const tb_jv *s = &ext->items[i], *cs = tb_jv_get(s, "confidence_set");
        rr_step_name(s, a->step[a->n], sizeof a->step[a->n]);
        for (int k = 0; cs && cs->type == TB_JV_ARR && k < cs->n && k < 8; k++) {
            const char *m = tb_jv_str(tb_jv_get(&cs->items[k], "step"));
            snprintf(a->set[a->n][a->nset[a->n]++], sizeof a->set[0][0], "%s", m ? m : "?");
        }
        const tb_jv *pv = tb_jv_get(s, "params_at_step"), *ps = tb_jv_get(s, "params_at_step_se");
        for (int k = 0; pv && pv->type == TB_JV_OBJ && k < pv->n && k < 4; k++) {
            a->val[a->n][k] = tb_jv_num(&pv->items[k]);
            a->se[a->n][k] = tb_jv_num(tb_jv_get(ps, pv->keys[k]));
            a->np[a->n]++;
        }
        a->n++;
    }
    tb_jv_free(&root);
    return 0;
}

static bool rr_in_set(const rr_answer *a, int i, const char *name)
{
    for (int k = 0; k < a->nset[i]; k++)
        if (strcmp(a->set[i][k], name) == 0) return true;
    return a->nset[i] == 0 && strcmp(a->step[i], name) == 0;
}

// Whether two answers are the same: the same effect and the same number of
// steps; at each step, each run's step in the other's confidence set (a
// step the data choose, a set of one, must be the same step), and where
// both took the same step, each parameter as it was added within 0.1 of its
// SE (the larger of the two). Steps after one where the runs took other
// members of a set are compared by name only (their models differ).
static int rr_answer_same(const rr_answer *a, const rr_answer *b, const char *what)
{
    int same = strcmp(a->effect, b->effect) == 0 && a->n == b->n;
    bool paths = true; // the runs took the same steps so far
    for (int i = 0; same && i < a->n; i++) {
        same = rr_in_set(a, i, b->step[i]) && rr_in_set(b, i, a->step[i]);
        if (!same) fprintf(stderr, "  %s: step %d is %s, not in the set of %s\n", what, i + 1, b->step[i], a->step[i]);
        paths &= strcmp(a->step[i], b->step[i]) == 0;
        for (int k = 0; same && paths && k < a->np[i] && k < b->np[i]; k++) {
            double se = fmax(a->se[i][k], b->se[i][k]), d = fabs(a->val[i][k] - b->val[i][k]);
            if (!(d <= 0.1 * se)) {
                fprintf(stderr, "  %s: step %d parameter %d moved %.3g SE (%.6g against %.6g)\n", what, i + 1, k + 1, d / se,
                        b->val[i][k], a->val[i][k]);
                same = 0;
            }
        }
    }
    fprintf(stderr, "  %s: %s, %d step%s", what, b->effect, b->n, b->n == 1 ? "" : "s");
    for (int i = 0; i < b->n; i++) {
        fprintf(stderr, "%s%s", i ? ", " : " (", b->step[i]);
        for (int k = 0; b->nset[i] > 1 && k < b->nset[i]; k++) fprintf(stderr, "%s%s", k ? " | " : " {set: ", b->set[i][k]);
        if (b->nset[i] > 1) fprintf(stderr, "}");
    }
    fprintf(stderr, "%s: %s\n", b->n ? ")" : "", same ? "the same" : "DIFFERENT");
    return same;
}

// The real trials imported (amp: "15,25" for that half, NULL for all 72)
// into the test's folder inv/NAME/a, and a copy with every x and y
// multiplied by 1 +- 1e-9 (0.4 nm, against 0.85 mm of tracking noise) in
// inv/NAME/p; each discovered with 2 threads, with 1, perturbed, and with
// the candidates in reverse order: the answers must be the same.
static int rr_invariance(const char *name, const char *amp)
{
    if (tb_test_san()) SKIP("four discoveries of the real trials take minutes under the sanitizers");
    if (!getenv("TB_REAL_FULL")) SKIP("the real-robot discoveries run with `make check-real` (TB_REAL_FULL=1)");
    const char *sh = tb_test_shared(), *d = tb_test_tmpdir(), *bin = tb_test_bin();
    char root[1200];
    snprintf(root, sizeof root, "%s/real/tanlab-koopman/trainingData", sh ? sh : "");
    struct stat sb;
    if (!sh || stat(root, &sb) != 0) SKIP("../shared/real/tanlab-koopman/trainingData not found");
    CHECK(tb_test_sh("mkdir -p '%s/inv/%s/a' && '%s' import tanlab '%s' %s %s -o '%s/inv/%s/a/manifest.csv' >/dev/null 2>&1", d, name,
                     bin, root, amp ? "--amp" : "", amp ? amp : "", d, name) == 0);
    // The perturbed copy: x and y times 1 + 1e-9 on even rows, 1 - 1e-9 on odd ones.
    CHECK(tb_test_sh("cp -r '%s/inv/%s/a' '%s/inv/%s/p' && cd '%s/inv/%s/p' && for f in $(grep -rl '^t,x,y' .); do "
                     "awk -F, -v OFS=, '/^#/ || /^t,/ {print; next} {s = (NR %% 2) ? 1e-9 : -1e-9; "
                     "$2 = sprintf(\"%%.17g\", $2 * (1 + s)); $3 = sprintf(\"%%.17g\", $3 * (1 + s)); print}' \"$f\" > \"$f.tmp\" "
                     "&& mv \"$f.tmp\" \"$f\"; done", d, name, d, name, d, name) == 0);
    const char *runs[4][3] = {{"a", "2", ""}, {"a", "1", ""}, {"p", "2", ""}, {"a", "2", "--reverse-order"}};
    rr_answer ans[4];
    for (int i = 0; i < 4; i++) {
        CHECK(tb_test_sh("'%s' discover '%s/inv/%s/%s/manifest.csv' --threads %s %s --json -o '%s/inv/%s/r%d.json' 2>/dev/null", bin, d,
                         name, runs[i][0], runs[i][1], runs[i][2], d, name, i) == 0);
        char path[1300];
        snprintf(path, sizeof path, "%s/inv/%s/r%d.json", d, name, i);
        CHECK(rr_answer_read(path, &ans[i]) == 0);
    }
    int ok = rr_answer_same(&ans[0], &ans[0], "2 threads");
    ok &= rr_answer_same(&ans[0], &ans[1], "1 thread");
    ok &= rr_answer_same(&ans[0], &ans[2], "data x (1 +- 1e-9)");
    ok &= rr_answer_same(&ans[0], &ans[3], "candidates in reverse order");
    CHECK(ok);
    return 0;
}

// The answer is the data's, not the arithmetic's: the amplitude half 15, 25
// deg of the real trials, discovered with 2 threads, with 1, with the data
// x (1 +- 1e-9) and with the candidates in reverse order, names the same
// steps (or members of the same confidence sets), parameters within 0.1 SE
// (`make check-real` and `make check-invariance`).
static int test_slow_invariance_tanlab_half(void) { return rr_invariance("half", "15,25"); }

// The same on all 72 trials (`make check-invariance-all`, about 20 min;
// not in `make check-real`: with the data x (1 +- 1e-9) the identified
// body, left unconverged at its cap, moves by a third of K_D's SE, the
// law's slope by 0.29 of its SE and the fourth step changes:
// docs/real-robot.md, "How firm").
static int test_slow_tanlab_whole_set_invariance(void) { return rr_invariance("all", NULL); }
