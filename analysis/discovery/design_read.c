// A discovery read back from its JSON (tailbeat design --from FILE): what the
// plan needs, so that a campaign whose discovery takes minutes is planned in
// seconds from the result it already has.
#include "tailbeat/design.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "jsonv.h"
#include "trajfit.h"

static char *slurp(const char *path)
{
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    size_t cap = 1 << 16, n = 0;
    char *s = malloc(cap);
    for (size_t k; s && (k = fread(s + n, 1, cap - n - 1, f)) > 0;) {
        n += k;
        if (n + 1 == cap) {
            char *t = realloc(s, cap *= 2);
            if (!t) free(s);
            s = t;
        }
    }
    fclose(f);
    if (s) s[n] = '\0';
    return s;
}

static double num_or(const tb_jv *v, double dflt)
{
    double x = tb_jv_num(v);
    return isfinite(x) ? x : dflt;
}

static const char BASE_KEYS[TB_BASE_NPARAMS][12] = {"cd", "kd", "cl_beta", "tail_depth"};

static void read_base(const tb_jv *b, tb_candidate *ca)
{
    const tb_jv *se = tb_jv_get(b, "se");
    for (int i = 0; i < TB_BASE_NPARAMS; i++) {
        ca->base[i] = tb_jv_num(tb_jv_get(b, BASE_KEYS[i]));
        ca->base_se[i] = num_or(tb_jv_get(se, BASE_KEYS[i]), 0);
    }
}

static tb_status read_candidate(const char *path, const tb_jv *c, tb_discovery *d)
{
    tb_effect_id e;
    const char *name = tb_jv_str(tb_jv_get(c, "effect"));
    if (!name || tb_effect_parse(name, &e)) return tb_fail(TB_ERR_INPUT, "%s: a candidate without a known effect", path);
    tb_candidate *ca = &d->cand[e];
    ca->effect = e;
    ca->fitted = tb_jv_true(tb_jv_get(c, "fitted"));
    ca->identifiable = tb_jv_true(tb_jv_get(c, "identifiable"));
    const tb_jv *phys = tb_jv_get(c, "physical"); // absent in older results: inside its range
    ca->physical = !phys || tb_jv_true(phys);
    ca->np = tb_effect_nparams(e);
    const tb_jv *p = tb_jv_get(c, "params"), *se = tb_jv_get(c, "params_se");
    for (int i = 0; i < ca->np; i++) {
        ca->params[i] = tb_jv_num(tb_jv_get(p, tb_effect_param_name(e, i)));
        ca->params_se[i] = tb_jv_num(tb_jv_get(se, tb_effect_param_name(e, i)));
        if (ca->fitted && !isfinite(ca->params[i]))
            return tb_fail(TB_ERR_INPUT, "%s: candidate %s has no parameter %s", path, name, tb_effect_param_name(e, i));
    }
    read_base(tb_jv_get(c, "base"), ca);
    ca->rss_m2 = tb_jv_num(tb_jv_get(c, "rss"));
    ca->aicc = tb_jv_num(tb_jv_get(c, "aicc"));
    ca->p_value = tb_jv_num(tb_jv_get(c, "p_value"));
    ca->heldout_rms_m = tb_jv_num(tb_jv_get(c, "heldout_rms"));
    ca->reduction_pct = tb_jv_num(tb_jv_get(c, "reduction_pct"));
    ca->significant = tb_jv_true(tb_jv_get(c, "significant"));
    ca->improves = tb_jv_true(tb_jv_get(c, "improves_heldout"));
    return TB_OK;
}

// The robot the fits describe: an unknown robot's identified body
// (identifiability) over `robot`, with the variant from the base model's
// description.
static void read_model(const tb_jv *root, const tb_robot *robot, tb_discovery *d)
{
    const char *desc = tb_jv_str(tb_jv_get(tb_jv_get(root, "base_model"), "description"));
    d->model = tb_model_opts_default();
    if (desc && strstr(desc, "tail force (27)")) d->model.body_motion = false;
    if (desc && strstr(desc, "bias-adapted drag")) d->model.drag = TB_DRAG_ADAPTED;
    if (desc && strstr(desc, "lift (31)")) d->model.lift = TB_LIFT_BIAS;
    dz_params p;
    memset(&p, 0, sizeof p);
    dz_robot_coefs(robot, &d->model, &p.cd, &p.kd, &p.cl);
    p.tail_d = robot->tail_depth_m; // the masses: the robot's own unless identified below
    p.fx = tb_effects_none();
    const tb_jv *ps = tb_jv_get(tb_jv_get(root, "identifiability"), "parameters");
    for (int i = 0; ps && ps->type == TB_JV_ARR && i < ps->n; i++) {
        const char *name = tb_jv_str(tb_jv_get(&ps->items[i], "name"));
        double v = tb_jv_num(tb_jv_get(&ps->items[i], "value"));
        if (!name || !isfinite(v)) continue;
        if (strcmp(name, "m2_m1") == 0) p.m2_m1 = v;
        else if (strcmp(name, "j3_m1") == 0) p.j3_m1 = v;
        else if (strcmp(name, "tail_length") == 0) p.tail_l = v;
        else if (strcmp(name, "tail_depth") == 0) p.tail_d = v;
    }
    d->model_robot = dz_robot_with(robot, &d->model, &p);
}

tb_status tb_design_read_discovery(const char *path, const tb_robot *robot, double fps, tb_discovery *d)
{
    memset(d, 0, sizeof *d);
    char *text = slurp(path);
    if (!text) return tb_fail(TB_ERR_IO, "%s: cannot read the discovery result", path);
    tb_jv root;
    char err[200];
    int prc = tb_jv_parse(text, &root, err, sizeof err);
    free(text);
    if (prc) return tb_fail(TB_ERR_INPUT, "%s: %s", path, err);
    tb_status st = TB_OK;
    const tb_jv *cands = tb_jv_get(&root, "candidates"), *bm = tb_jv_get(&root, "base_model");
    const tb_jv *data = tb_jv_get(&root, "data");
    const char *eff = tb_jv_str(tb_jv_get(&root, "effect"));
    if (!cands || cands->type != TB_JV_ARR || !bm || !data || !eff)
        st = tb_fail(TB_ERR_INPUT, "%s: not a discovery result (tailbeat discover --json): candidates, base_model, data "
                     "or effect missing", path);
    if (st == TB_OK && tb_effect_parse(eff, &d->effect)) d->effect = TB_EFFECT_NONE, tb_clear_error(); // a term leads
    for (int e = 0; e < TB_EFFECT_COUNT; e++) d->cand[e].effect = (tb_effect_id)e;
    for (int i = 0; st == TB_OK && i < cands->n; i++) st = read_candidate(path, &cands->items[i], d);
    if (st == TB_OK) { // the base model
        tb_candidate *b0 = &d->cand[0];
        b0->fitted = true;
        read_base(tb_jv_get(bm, "coefficients"), b0);
        b0->rss_m2 = tb_jv_num(tb_jv_get(bm, "rss"));
        b0->aicc = tb_jv_num(tb_jv_get(bm, "aicc"));
        b0->heldout_rms_m = tb_jv_num(tb_jv_get(bm, "heldout_rms"));
        d->n_obs = (size_t)num_or(tb_jv_get(data, "residuals"), 0);
        d->n_eff_common = num_or(tb_jv_get(data, "n_eff_common"), 0);
        d->noise_m = num_or(tb_jv_get(data, "noise_m"), NAN);
        d->n_train = (int)num_or(tb_jv_get(data, "train"), 0);
        const tb_jv *ind = tb_jv_get(&root, "indistinguishable");
        for (int i = 0; ind && ind->type == TB_JV_ARR && i < ind->n; i++) {
            tb_effect_id e;
            const char *s = tb_jv_str(&ind->items[i]);
            if (s && tb_effect_parse(s, &e) == TB_OK) d->indist[e] = true;
            tb_clear_error();
        }
        const tb_jv *sub = tb_jv_get(&root, "leading_by_subset");
        for (int i = 0; sub && sub->type == TB_JV_ARR && i < sub->n && d->n_subsets < TB_MAX_SUBSETS + 16; i++) {
            tb_subset_answer *a = &d->leading_by_subset[d->n_subsets++];
            snprintf(a->subset, sizeof a->subset, "%s", tb_jv_str(tb_jv_get(&sub->items[i], "subset")) ? tb_jv_str(tb_jv_get(&sub->items[i], "subset")) : "");
            snprintf(a->effect, sizeof a->effect, "%s", tb_jv_str(tb_jv_get(&sub->items[i], "effect")) ? tb_jv_str(tb_jv_get(&sub->items[i], "effect")) : "");
            const char *sk = tb_jv_str(tb_jv_get(&sub->items[i], "skipped"));
            snprintf(a->skipped, sizeof a->skipped, "%s", sk ? sk : "");
        }
        read_model(&root, robot, d);
    }
    // The trials: which are held out, whose phase was fitted; each holds the
    // training residuals' mean share of samples, at `fps`.
    const tb_jv *tr = tb_jv_get(&root, "trials");
    if (st == TB_OK && tr && tr->type == TB_JV_ARR && tr->n > 0) {
        d->trials = calloc((size_t)tr->n, sizeof *d->trials);
        if (!d->trials) st = tb_fail(TB_ERR_NOMEM, "%s: out of memory", path);
        double per = d->n_train > 0 ? (double)d->n_obs / 2 / d->n_train : 0;
        for (int i = 0; st == TB_OK && i < tr->n; i++) {
            tb_trial_residual *t = &d->trials[i];
            t->trial = i;
            t->heldout = tb_jv_true(tb_jv_get(&tr->items[i], "heldout"));
            t->phase_fitted = num_or(tb_jv_get(&tr->items[i], "phase_se_deg"), 0) > 0;
            t->n = (size_t)per;
            t->duration_s = per / (fps > 0 ? fps : 30);
        }
        if (st == TB_OK) d->n_trials = tr->n;
    }
    tb_jv_free(&root);
    if (st) tb_discovery_free(d);
    return st;
}
