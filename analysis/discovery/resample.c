// Resampling and subsets: declared subsets' own discoveries and the leading
// cause's stability across them.
#include "resample.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "extend_int.h"
#include "progress.h"
#include "scores.h"

// The subset asks which cause its trials name, not which robot they show:
// for a robot of unknown mass the body the whole set identified (mass ratios
// and tail length, fitted on every training trial) is kept, and the subset
// refits what each of the whole set's candidates refits (C_D, K_D, C_Lbeta
// and the tail depth, when the whole set determined all four). A half of a
// campaign identifying the body again on its own can fix other parameters
// than the whole set, start from another robot, and so name another cause.
tb_discover_opts dz_subset_opts(const tb_discover_opts *o, int k, const tb_discovery *whole, tb_robot base_robot,
                                int nb)
{
    tb_discover_opts so = *o;
    snprintf(so.subset, sizeof so.subset, "%s", o->check_subset[k]);
    so.n_check_subsets = 0;
    // The same extension and backward check as the whole set's: its leading
    // cause is the first step kept (the backward check may drop the forward
    // pass's first step), so the first step alone would answer another
    // question.
    so.stability = so.progress = false; // (--verbose shows the subset's fits too)
    so.plot_dir[0] = '\0';
    // The whole set's leading step is fitted on the subset too (on the
    // side): by how much the subset would name it.
    // (A coefficient law is not a step a probe fits: a subset then only names its own.)
    snprintf(so.probe, sizeof so.probe, "%s", whole->n_steps > 0 && whole->steps[0].kind != TB_STEP_LAW ? dz_step_name(whole, 0) : "");
    so.per_pattern = false;
    so.robot = base_robot;
    if (so.unknown_robot) {
        so.unknown_robot = false;
        so.fit_base = nb > 0;
        so.fit_tail_depth = nb == 4;
        // The laws the whole set could offer on the held body, the subset too.
        for (int i = 0; i < TB_LAW_NCOEF && nb == 0 && whole->ident.done; i++) so.law_held[i] = whole->ident.p[i].determined;
    }
    return so;
}

void dz_subset_record(tb_subset_answer *a, tb_status st, const tb_discovery *d, const char *probe)
{
    if (st == TB_OK) {
        snprintf(a->effect, sizeof a->effect, "%s", dz_step_name(d, 0));
        a->reduction_pct = d->n_steps > 0 ? d->steps[0].reduction_pct : 0; // none: no step, no gain
        if (strcmp(a->effect, probe)) a->whole = d->probe;
    } else {
        snprintf(a->effect, sizeof a->effect, "?");
        snprintf(a->skipped, sizeof a->skipped, "%s", tb_last_error());
    }
}

void dz_judge_leading(tb_discovery *out)
{
    out->leading_stable = true;
    for (int k = 1; k < out->n_subsets; k++)
        if (!out->leading_by_subset[k].skipped[0] && strcmp(out->leading_by_subset[k].effect, out->leading_by_subset[0].effect))
            out->leading_stable = false;
}

// --- stability under resampling -----------------------------------------------------------

// Fold f of nf: training trials without the patterns g % nf == f; held out:
// those patterns' trials, training and test. Names the fold in `name`. The
// other test trials are not scored: most repeat patterns the fold trained
// on, and their scores would cost half of the resampling.
static void make_fold(ext_run *r, int f, int nf, int *ntr, int *nte, char *name, size_t cap)
{
    const dz_ext_ctx *x = r->x;
    *ntr = *nte = 0;
    for (int i = 0; i < x->ntrain; i++) {
        int t = x->train[i];
        if (x->c->tr[t].group % nf == f) r->idx_b[(*nte)++] = t;
        else r->idx_a[(*ntr)++] = t;
    }
    for (int i = 0; i < x->ntest; i++)
        if (x->c->tr[x->test[i]].group % nf == f) r->idx_b[(*nte)++] = x->test[i];
    int len = snprintf(name, cap, "without pattern");
    int ng = 0;
    for (int g = f; g < x->c->ngroups; g += nf) {
        for (int i = 0; i < x->c->n; i++)
            if (x->c->tr[i].group == g) {
                if (len < (int)cap) len += snprintf(name + len, cap - (size_t)len, "%s %s", ng ? "," : (nf < x->c->ngroups ? "s" : ""),
                                                    x->man->trials[x->c->tr[i].index].group);
                ng++;
                break;
            }
    }
}

// Warm refit of `start` on the fold's training trials.
static tb_status fold_fit(ext_run *r, const ext_model *start, int ntr, ext_model *m)
{
    *m = *start;
    dz_progress_fit(r->x->pg, "stability", m->nsteps ? ext_cand_name(&m->step[m->nsteps - 1]) : "base model");
    m->heldout_rms_m = NAN;
    const int kind = r->x->c->fit_kind;
    r->x->c->fit_kind = TB_FIT_KIND_FOLD;
    tb_status st = ext_fit_model(r, m, r->idx_a, ntr, EXT_FOLD_ITER);
    r->x->c->fit_kind = kind;
    return st;
}

// A fold model's error on the fold's held-out trials (their nuisances
// refitted under it; the training fits never touch those trials' nuisances,
// so it does not matter when it is scored).
static tb_status fold_score(ext_run *r, int nte, ext_model *m)
{
    double ss;
    size_t n;
    const int kind = r->x->c->fit_kind;
    r->x->c->fit_kind = TB_FIT_KIND_FOLD;
    tb_status st = ext_heldout_on(r, &m->p, r->idx_b, nte, EXT_FOLD_SCORE_ITER, &ss, &n, NULL);
    r->x->c->fit_kind = kind;
    if (st == TB_OK) m->heldout_rms_m = n ? sqrt(ss / (double)n) : NAN;
    return st;
}

// AICc of m at its full-data fit on the fold's training trials
// (r->idx_a[0..ntr-1]), with the effective share of the step's winner w
// (NaN where w has none). Moves the shared nuisances.
static tb_status fold_aicc(ext_run *r, const ext_model *m, const ext_model *w, int ntr, double *a)
{
    *a = NAN;
    if (!isfinite(w->fr.n_eff) || w->fr.nobs == 0) return TB_OK;
    double ss;
    size_t n;
    ext_snap_use(r, m);
    tb_status st = dz_score(r->x->c, r->idx_a, ntr, &m->p, &ss, &n, NULL);
    if (st) return st;
    const double nobs = 2.0 * (double)n, ne = w->fr.n_eff * nobs / (double)w->fr.nobs; // (the fold's share)
    *a = dz_aicc(ss, nobs, ne, ext_model_np(r, m) + 1);
    return TB_OK;
}

// Whether contender c of a step cannot win the fold against the step's
// winner w, whose fold AICc is *a_w (fold_aicc; computed here once, NaN
// before): c's is more than EXT_FOLD_HOPELESS plus its own decrement (what
// its fit had left) behind. On 150 s trials from rest a hidden servo lag
// leads with 2.99 mm against 14 to 22 mm for the listed effects and terms
// that also pass: three of the five refits of each fold were of contenders
// thousands behind. Moves the shared nuisances.
static tb_status fold_hopeless(ext_run *r, const ext_model *w, const ext_model *c, int ntr, double *a_w, bool *hopeless)
{
    *hopeless = false;
    if (!isfinite(c->fr.decrement)) return TB_OK;
    tb_status st = isnan(*a_w) ? fold_aicc(r, w, w, ntr, a_w) : TB_OK;
    double a_c = NAN;
    if (st == TB_OK && isfinite(*a_w)) st = fold_aicc(r, c, w, ntr, &a_c);
    *hopeless = st == TB_OK && a_c - *a_w > EXT_FOLD_HOPELESS + c->fr.decrement;
    return st;
}

// Repeats the selection on one fold along the full-data path: at each step
// the contenders are refitted and tested against the fold's model before it;
// selected[k]: the fold picks step k's winner. `leading`: the fold's leading cause.
static tb_status run_fold(ext_run *r, int ntr, int nte, bool *selected, char *leading, size_t cap)
{
    const dz_ext_ctx *x = r->x;
    ext_model prev, fit[EXT_MAX_CONT];
    snprintf(leading, cap, "none");
    int nk = r->nsteps > 0 ? r->nsteps : (r->ncont[0] > 0 ? 1 : 0);
    if (nk == 0) return TB_OK; // no contender at all: the fold cannot name anything
    tb_status st = fold_fit(r, &r->m[0], ntr, &prev);
    if (st == TB_OK) st = fold_score(r, nte, &prev);
    for (int k = 0; k < nk && st == TB_OK; k++) {
        int best = -1;
        double ne = INFINITY, best_rss = INFINITY;
        bool skip[EXT_MAX_CONT] = {false};
        double a_win = NAN; // (the winner's full-data fit on the fold's trials, once)
        for (int j = 0; j < r->ncont[k] && st == TB_OK; j++) {
            if (j > 0 && (st = fold_hopeless(r, &r->cont[k][0], &r->cont[k][j], ntr, &a_win, &skip[j]))) break;
            if (skip[j]) continue;
            st = fold_fit(r, &r->cont[k][j], ntr, &fit[j]);
            if (fit[j].fr.rss < best_rss) { best_rss = fit[j].fr.rss; ne = fit[j].fr.n_eff; }
        }
        for (int j = 0; j < r->ncont[k] && st == TB_OK; j++) {
            if (skip[j]) continue;
            ext_model *e = &fit[j];
            int np1 = ext_model_np(r, e), q = ext_cand_np(&e->step[e->nsteps - 1]);
            double p = dz_nested_p(prev.fr.rss, e->fr.rss, (double)e->fr.nobs, e->fr.n_eff, q, np1, ntr, NULL);
            // The held-out refit only for a contender that can still pass, and
            // for the winner's path (the next step is tested against it).
            bool can_pass = p < r->alpha_step[k];
            if ((can_pass || (j == 0 && k + 1 < nk)) && (st = fold_score(r, nte, e))) break;
            bool pass = can_pass && 100 * (1 - e->heldout_rms_m / prev.heldout_rms_m) >= x->o->min_gain_pct;
            if (pass && (best < 0 || ext_aicc(&e->fr, ne, np1) < ext_aicc(&fit[best].fr, ne, ext_model_np(r, &fit[best])))) best = j;
        }
        if (st) break;
        if (k < r->nsteps) selected[k] = best == 0;
        if (k == 0 && best >= 0) snprintf(leading, cap, "%s", ext_cand_name(&fit[best].step[fit[best].nsteps - 1]));
        if (k < r->nsteps) prev = fit[0];
    }
    return st;
}

// Each step's stability over the folds; the folds' leading causes.
tb_status ext_resample_stability(ext_run *r, bool fold_answers)
{
    const dz_ext_ctx *x = r->x;
    tb_discovery *out = r->out;
    int nf = x->c->ngroups < EXT_MAX_FOLDS ? x->c->ngroups : EXT_MAX_FOLDS;
    int nsel[TB_MAX_STEPS] = {0}, done = 0;
    int per_fold = 1;
    for (int k = 0; k < TB_MAX_STEPS; k++) per_fold += r->ncont[k];
    tb_status st = TB_OK;
    for (int f = 0; f < nf && st == TB_OK; f++) {
        int ntr, nte;
        char name[200], leading[64];
        make_fold(r, f, nf, &ntr, &nte, name, sizeof name);
        dz_progress_expect(x->pg, (nf - f) * per_fold);
        if (ntr == 0) {
            size_t len = strlen(out->resamples_skipped);
            snprintf(out->resamples_skipped + len, sizeof out->resamples_skipped - len, "%s%s: no training trials left",
                     len ? "; " : "", name);
            continue;
        }
        bool sel[TB_MAX_STEPS] = {false};
        if ((st = run_fold(r, ntr, nte, sel, leading, sizeof leading))) break;
        done++;
        for (int k = 0; k < r->nsteps; k++) nsel[k] += sel[k];
        tb_subset_answer *a = fold_answers ? dz_subset_answer_add(out, name) : NULL;
        if (a) snprintf(a->effect, sizeof a->effect, "%s", leading);
    }
    out->n_resamples = done;
    snprintf(out->resampling, sizeof out->resampling,
             "%s: %d of %d folds run; each refitted warm from the full-data fit (at most %d Levenberg-Marquardt iteration%s), along "
             "the full-data path, and scored on the left-out patterns' trials",
             nf == x->c->ngroups ? "leave one pattern out" : "leave a group of patterns out", done, nf, EXT_FOLD_ITER,
             EXT_FOLD_ITER == 1 ? "" : "s");
    for (int k = 0; k < r->nsteps; k++) out->steps[k].stability = done ? (double)nsel[k] / done : NAN;
    return st;
}

