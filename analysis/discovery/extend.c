// Compositional extension of the model: the step loop, the backward check
// and the resampled stability of every step (see extend.h).
#include "extend.h"

#include <gsl/gsl_cdf.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "effects.h"
#include "screen.h"
#include "tailbeat/terms.h"

#define EXT_TOP 2          // screened listed effects refitted jointly at each step
#define EXT_TOP_TERMS 3    // screened library terms refitted jointly at each step
#define EXT_SCREEN_ITER 6  // iterations of a screening fit (the candidate's own parameters only)
#define EXT_NEAR_MISS 10   // contenders in the resamples: p below this many thresholds and at least
                           // half the held-out gain required (others cannot win on less data)
#define EXT_MAX_CONT 4     // contenders per step kept for the resamples
#define EXT_MAX_FOLDS 6    // resamples at most (patterns are pooled into this many folds; with 8, the
                           // 72 real Tan-lab trials took 133 s, with 6 127 s, for the 120 s target)
#define EXT_FOLD_ITER 2    // iterations of a warm refit in a resample (from the optimum on all the data;
                           // 3 before: on the real trials the same stabilities, 6 s more. With 1, a
                           // hidden sway:1 in discover_backward_check_drops_proxy fell to 0.25)
#define EXT_FOLD_SCORE_ITER 4 // iterations of a resample's held-out nuisances (from the full-data model's)

// A candidate step: a listed effect, or a library term (one more entry of
// p->fx.term[] whose coefficient is the free parameter).
typedef struct ext_cand {
    tb_step_kind kind;
    tb_effect_id effect;    // TB_STEP_EFFECT
    tb_term term;           // TB_STEP_TERM; term.coef: the start value
    double scale;           // TB_STEP_TERM: typical size of the coefficient
    char name[48];          // "current", "sway:v*abs(v)"
} ext_cand;

// A model of the extension: the base model plus steps, as fitted.
typedef struct ext_model {
    int nsteps;
    ext_cand step[TB_MAX_STEPS];
    dz_params p;
    dz_fit_result fr;       // value/se/vif over the base coefficients then each step's parameters
    double heldout_rms_m;
    double p_value;         // nested test of its last step against the model before it
    // Its own nuisances (values, then SEs; owned by the ext_run), as its fit
    // left them. The models share the nuisance arrays that p.nu points to:
    // a fit starts from its start model's snapshot, put back into them.
    // NULL: whatever the arrays hold.
    const dz_nuis *nu_snap;
} ext_model;

// State of one extension.
typedef struct ext_run {
    const dz_ext_ctx *x;
    tb_discovery *out;
    ext_model m[TB_MAX_STEPS + 1];   // m[k]: the model after k steps
    int nsteps;
    ext_model cont[TB_MAX_STEPS][EXT_MAX_CONT]; // contenders at each step (cont[k][0] the winner)
    int ncont[TB_MAX_STEPS];
    double alpha_step[TB_MAX_STEPS]; // Bonferroni threshold of each step
    ext_cand first;                  // the forward pass's first step (first.name "" when none)
    int *idx_a, *idx_b;              // scratch index lists (c->n)
    char why_stop[256];
    dz_nuis **snap;                  // the models' nuisance snapshots (ext_model.nu_snap)
    int nsnap, capsnap;
    bool snap_nomem;                 // a snapshot could not be taken
} ext_run;

double dz_nested_p(double rss0, double rss1, double nobs, double n_eff1, int q, int np1, int ntrain, double *f_stat)
{
    double dof = nobs - np1 - 3.0 * ntrain;
    double dof2 = dof * n_eff1 / nobs;
    if (dof2 < 1) dof2 = 1;
    double drss = rss0 - rss1;
    double f = drss > 0 ? (drss / q) / (rss1 / dof) * (n_eff1 / nobs) : 0;
    if (f_stat) *f_stat = f;
    return gsl_cdf_fdist_Q(f, q, dof2);
}

// --- candidates ----------------------------------------------------------------------

static ext_cand effect_cand(tb_effect_id e)
{
    ext_cand k = {.kind = TB_STEP_EFFECT, .effect = e};
    snprintf(k.name, sizeof k.name, "%s", tb_effect_name(e));
    return k;
}

static ext_cand term_cand(const dz_term_rank *rk)
{
    ext_cand k = {.kind = TB_STEP_TERM, .term = rk->term};
    k.term.coef = rk->coef_lin;
    // The coefficient in units of its linearised size (as dz_refit_terms).
    double sc = fmax(fabs(rk->coef_lin), isfinite(rk->se_lin) ? 3 * rk->se_lin : 0);
    k.scale = sc > 0 ? sc : 1e-3;
    tb_term_format(&k.term, k.name, sizeof k.name);
    return k;
}

static int cand_np(const ext_cand *k) { return k->kind == TB_STEP_TERM ? 1 : tb_effect_nparams(k->effect); }

static const char *cand_name(const ext_cand *k) { return k->name; }

static bool same_cand(const ext_cand *a, const ext_cand *b)
{
    if (a->kind != b->kind) return false;
    return a->kind == TB_STEP_TERM ? tb_term_same(&a->term, &b->term) : a->effect == b->effect;
}

// The slot of a term step among p's terms (-1: not there).
static int term_slot(const ext_cand *k, const dz_params *p)
{
    for (int j = 0; j < p->fx.nterms; j++)
        if (tb_term_same(&p->fx.term[j], &k->term)) return j;
    return -1;
}

static void cand_desc(const ext_cand *k, const dz_params *p, dz_pdesc *d, int *np)
{
    if (k->kind == TB_STEP_EFFECT) {
        dz_desc_add_effect(k->effect, d, np);
        return;
    }
    int j = term_slot(k, p);
    if (j < 0 || *np >= DZ_MAXP) return;
    d[(*np)++] = (dz_pdesc){"coef", offsetof(dz_params, fx.term) + (size_t)j * sizeof(tb_term) + offsetof(tb_term, coef),
                            k->scale, -INFINITY};
}

static void cand_start(const ext_cand *k, dz_params *p)
{
    if (k->kind == TB_STEP_EFFECT) dz_effect_start(k->effect, p);
    else tb_effects_add_term(&p->fx, &k->term); // room checked by the caller
}

static void cand_off(const ext_cand *k, dz_params *p)
{
    if (k->kind == TB_STEP_EFFECT) {
        dz_effect_off(k->effect, p);
        return;
    }
    int j = term_slot(k, p);
    if (j < 0) return;
    for (; j + 1 < p->fx.nterms; j++) p->fx.term[j] = p->fx.term[j + 1];
    p->fx.nterms--;
}


static bool in_model(const ext_model *m, const ext_cand *k)
{
    for (int i = 0; i < m->nsteps; i++)
        if (same_cand(&m->step[i], k)) return true;
    return false;
}

// Free parameters of a model: the fitted base coefficients, then each step's.
static int model_desc(const ext_run *r, const ext_model *m, dz_pdesc *d)
{
    int np = 0;
    dz_desc_add_base(r->x->nb, d, &np);
    for (int i = 0; i < m->nsteps; i++) cand_desc(&m->step[i], &m->p, d, &np);
    return np;
}

static int model_np(const ext_run *r, const ext_model *m)
{
    int np = r->x->nb;
    for (int i = 0; i < m->nsteps; i++) np += cand_np(&m->step[i]);
    return np;
}

static double aicc(const dz_fit_result *fr, double n_eff, int np)
{
    double k = np + 1, nobs = (double)fr->nobs;
    return n_eff * log(fr->rss / nobs) + 2 * k + (n_eff - k - 1 > 0 ? 2 * k * (k + 1) / (n_eff - k - 1) : INFINITY);
}

// --- fits and held-out errors ------------------------------------------------------------

static const dz_nuis *snap_take(ext_run *r, const dz_params *p);
static void snap_use(const ext_run *r, const ext_model *m);

// Fits every free parameter of m on the trials idx, from m->p and m's own
// nuisances; m keeps a snapshot of the nuisances it ends with.
static tb_status fit_model(ext_run *r, ext_model *m, const int *idx, int nidx, int max_iter)
{
    dz_pdesc d[DZ_MAXP];
    int np = model_desc(r, m, d);
    snap_use(r, m);
    tb_status st;
    if (np == 0) {
        memset(&m->fr, 0, sizeof m->fr);
        size_t ns;
        st = dz_score(r->x->c, idx, nidx, &m->p, &m->fr.rss, &ns, &m->fr.rho1);
        m->fr.nobs = 2 * ns;
        m->fr.n_eff = dz_n_eff(m->fr.nobs, m->fr.rho1, 3 * nidx);
    } else {
        st = dz_fit(r->x->c, idx, nidx, &m->p, np, d, max_iter, &m->fr);
    }
    m->nu_snap = snap_take(r, &m->p);
    return st;
}

// The models of the extension share one set of nuisances: a copy of p's
// (values, then SEs), to be put back with nu_restore. NULL when p has none,
// or when memory runs out (*st says which).
static dz_nuis *nu_save(const dz_params *p, size_t n, tb_status *st)
{
    *st = TB_OK;
    if (!p->nu) return NULL;
    dz_nuis *keep = malloc(2 * n * sizeof *keep);
    if (!keep) {
        *st = tb_fail(TB_ERR_NOMEM, "discover: out of memory");
        return NULL;
    }
    memcpy(keep, p->nu, n * sizeof *keep);
    if (p->nu_se) memcpy(keep + n, p->nu_se, n * sizeof *keep);
    return keep;
}

static void nu_restore(const dz_params *p, const dz_nuis *keep, size_t n)
{
    if (!keep) return;
    memcpy(p->nu, keep, n * sizeof *keep);
    if (p->nu_se) memcpy(p->nu_se, keep + n, n * sizeof *keep);
}

// A snapshot of p's nuisances, kept until the run ends (NULL without any).
static const dz_nuis *snap_take(ext_run *r, const dz_params *p)
{
    if (!p->nu) return NULL;
    tb_status st;
    if (r->nsnap == r->capsnap) {
        int cap = r->capsnap ? 2 * r->capsnap : 64;
        dz_nuis **g = realloc(r->snap, (size_t)cap * sizeof *g);
        if (!g) { r->snap_nomem = true; return NULL; }
        r->snap = g;
        r->capsnap = cap;
    }
    dz_nuis *keep = nu_save(p, (size_t)r->x->c->n, &st);
    if (!keep) { r->snap_nomem = true; return NULL; }
    if (!p->nu_se) memset(keep + r->x->c->n, 0, (size_t)r->x->c->n * sizeof *keep);
    r->snap[r->nsnap++] = keep;
    return keep;
}

// Puts m's own nuisances back into the shared arrays before a fit from m.
// Before, each fit started from where the one before it, of another
// candidate, had left them, so a candidate's fit depended on the order of
// the candidates: on half of the real Tan-lab trials (amplitudes 15, 25)
// surge:v*r ended at 4.68 mm after two others, and at 4.55 mm from the base
// model's own nuisances.
static void snap_use(const ext_run *r, const ext_model *m)
{
    if (m->nu_snap && m->p.nu) nu_restore(&m->p, m->nu_snap, (size_t)r->x->c->n);
}

static void snap_free(ext_run *r)
{
    for (int i = 0; i < r->nsnap; i++) free(r->snap[i]);
    free(r->snap);
}

// Squared 2-D error of p on held-out trials, their nuisances refitted under
// p first, as discover scores its candidates: a current, say, changes what
// the water-relative initial velocities mean, and scored with the old ones a
// current lost 260 % on held-out trials. The shared nuisances (and their
// SEs, so that which models were scored changes nothing after) are put back
// afterwards. With `own` (the model p belongs to), its snapshot takes the
// held-out trials' refitted nuisances, where the models that extend it start
// theirs: from the base model's, each candidate's held-out fit had started
// at 3-80 times the cost it ended with on the real Tan-lab trials, and 15
// iterations did not reach the optimum.
static tb_status heldout_on(ext_run *r, const dz_params *p, const int *idx, int nidx, int max_iter, double *ss, size_t *n,
                            ext_model *own)
{
    *ss = 0;
    *n = 0;
    if (nidx == 0) return TB_OK;
    dz_campaign *c = r->x->c;
    dz_params q = *p;
    tb_status st;
    dz_nuis *keep = nu_save(&q, (size_t)c->n, &st);
    if (st) return st;
    if (own) snap_use(r, own);
    st = dz_heldout_ss(c, idx, nidx, &q, max_iter, ss, n);
    if (st == TB_OK && own && own->nu_snap) own->nu_snap = snap_take(r, &q);
    nu_restore(&q, keep, (size_t)c->n);
    free(keep);
    return st;
}

// Held-out RMS error of a model fitted on the full training set: on the
// test trials, or by leave-one-pattern-out refits (warm, fewer iterations).
static tb_status heldout_error(ext_run *r, ext_model *m)
{
    const dz_ext_ctx *x = r->x;
    double ss = 0, s;
    size_t nn = 0, n;
    tb_status st = TB_OK;
    if (!x->by_pattern) {
        st = heldout_on(r, &m->p, x->test, x->ntest, DZ_HELDOUT_ITER, &ss, &nn, m);
    } else {
        for (int g = 0; g < x->c->ngroups && st == TB_OK; g++) {
            int ntr = 0, nte = 0;
            for (int i = 0; i < x->c->n; i++) {
                if (x->c->tr[i].group == g) r->idx_b[nte++] = i;
                else r->idx_a[ntr++] = i;
            }
            ext_model mg = *m;
            if (ntr > 0 && (st = fit_model(r, &mg, r->idx_a, ntr, x->o->max_iter / 3 + 3))) break;
            st = heldout_on(r, &mg.p, r->idx_b, nte, DZ_HELDOUT_ITER, &s, &n, NULL);
            ss += s;
            nn += n;
        }
        snap_use(r, m); // the refits without a pattern moved the others' nuisances
    }
    m->heldout_rms_m = nn ? sqrt(ss / (double)nn) : NAN;
    return st;
}

// The model m plus candidate k, its parameters at their start values.
static ext_model with_step(const ext_model *m, const ext_cand *k)
{
    ext_model e = *m;
    e.step[e.nsteps++] = *k;
    cand_start(k, &e.p);
    return e;
}

// --- the step loop -------------------------------------------------------------------------

// The leading step and the base model, as the leading-step discovery fitted them.
static void seed_models(ext_run *r)
{
    const tb_discovery *out = r->out;
    const int nb = r->x->nb;
    for (int k = 0; k <= (out->effect ? 1 : 0); k++) {
        tb_effect_id e = k ? out->effect : TB_EFFECT_NONE;
        const tb_candidate *ca = &out->cand[e];
        ext_model *m = &r->m[k];
        memset(m, 0, sizeof *m);
        m->p = r->x->fitted[e];
        if (k) m->step[m->nsteps++] = effect_cand(e);
        m->fr.np = nb + ca->np;
        for (int i = 0; i < nb; i++) { m->fr.value[i] = ca->base[i]; m->fr.se[i] = ca->base_se[i]; }
        for (int i = 0; i < ca->np; i++) {
            m->fr.value[nb + i] = ca->params[i];
            m->fr.se[nb + i] = ca->params_se[i];
            m->fr.vif[nb + i] = ca->vif[i];
        }
        m->fr.rss = ca->rss_m2;
        m->fr.nobs = out->n_obs;
        m->fr.rho1 = ca->rho1;
        m->fr.n_eff = ca->n_eff;
        m->heldout_rms_m = ca->heldout_rms_m;
        m->p_value = k ? ca->p_value : NAN;
        m->nu_snap = snap_take(r, &m->p);
    }
    r->nsteps = out->effect ? 1 : 0;
    // Contenders of the leading step, for the resamples: the winner and the
    // near misses.
    double thr = r->x->o->alpha / (r->x->nfit > 0 ? r->x->nfit : 1);
    r->alpha_step[0] = thr;
    if (out->effect) r->cont[0][r->ncont[0]++] = r->m[1];
    for (int e = 1; e < TB_EFFECT_COUNT && r->ncont[0] < EXT_MAX_CONT; e++) {
        const tb_candidate *ca = &out->cand[e];
        if (e == (int)out->effect || !ca->fitted || !ca->identifiable || !(ca->p_value < EXT_NEAR_MISS * thr) ||
            !(ca->reduction_pct >= 0.5 * r->x->o->min_gain_pct))
            continue;
        ext_model *m = &r->cont[0][r->ncont[0]++];
        *m = r->m[0];
        m->step[m->nsteps++] = effect_cand((tb_effect_id)e);
        m->p = r->x->fitted[e];
        m->nu_snap = snap_take(r, &m->p);
    }
}

// Listed effects that can still join the model: fitted at the leading step
// (allowed and identifiable), not yet in it, and within the fit's size.
static int list_candidates(const ext_run *r, const ext_model *m, ext_cand *out)
{
    int n = 0;
    for (int e = 1; e < TB_EFFECT_COUNT && m->nsteps > 0; e++) { // without a leading step they failed already
        ext_cand k = effect_cand((tb_effect_id)e);
        const tb_candidate *ca = &r->out->cand[e];
        if (!ca->fitted || !ca->identifiable || in_model(m, &k)) continue;
        if (model_np(r, m) + cand_np(&k) > DZ_MAXP) continue;
        out[n++] = k;
    }
    return n;
}

typedef struct screened {
    ext_cand k;
    double rss;
    dz_params p;             // the screening fit (a warm start for the joint one)
    const dz_nuis *nu_snap;  // and its nuisances
} screened;

static int cmp_screened(const void *a, const void *b)
{
    double x = ((const screened *)a)->rss, y = ((const screened *)b)->rss;
    return x < y ? -1 : x > y;
}

// A cheap ranking: each candidate's own parameters fitted with everything
// else held at the current model's values (a few iterations).
static tb_status screen(ext_run *r, const ext_model *m, screened *s, int n, const char *stage)
{
    const dz_ext_ctx *x = r->x;
    for (int i = 0; i < n; i++) {
        dz_pdesc d[DZ_MAXP];
        int np = 0;
        ext_model e = with_step(m, &s[i].k);
        cand_desc(&s[i].k, &e.p, d, &np);
        dz_fit_result fr;
        dz_progress_fit(x->pg, stage, cand_name(&s[i].k));
        snap_use(r, &e); // from the current model's nuisances, as every candidate
        tb_status st = dz_fit(x->c, x->train, x->ntrain, &e.p, np, d, EXT_SCREEN_ITER, &fr);
        if (st) return st;
        s[i].rss = fr.rss;
        s[i].p = e.p;
        s[i].nu_snap = snap_take(r, &e.p);
    }
    qsort(s, (size_t)n, sizeof *s, cmp_screened);
    return TB_OK;
}

// Joint fit of the current model plus a screened candidate (from its
// screening fit), its tests against the current model and its held-out
// error. *pass: significant at thr, held-out gain, every new parameter determined.
static tb_status try_candidate(ext_run *r, const ext_model *m, const screened *sc, double thr, const char *stage,
                               ext_model *e, bool *pass)
{
    const dz_ext_ctx *x = r->x;
    const ext_cand *k = &sc->k;
    *e = with_step(m, k);
    e->p = sc->p;
    e->nu_snap = sc->nu_snap;
    dz_progress_fit(x->pg, stage, cand_name(k));
    // Every parameter but the new ones starts at its optimum: fewer iterations.
    tb_status st = fit_model(r, e, x->train, x->ntrain, x->o->max_iter / 2 + 2);
    if (st) return st;
    // A nested fit that ends above the model it extends lost its way from
    // the warm start (a term's linearised coefficient, or the screening's
    // values: on the real Tan-lab trials surge:r*r ended at 4.83 mm against
    // the base model's 4.59). It is refitted from the model itself, the new
    // step at its start value (a term at 0), from where it can only go down.
    if (e->fr.rss > m->fr.rss) {
        ext_model e0 = with_step(m, k);
        if (k->kind == TB_STEP_TERM) {
            int j = term_slot(k, &e0.p);
            if (j >= 0) e0.p.fx.term[j].coef = 0;
        }
        dz_progress_fit(x->pg, stage, cand_name(k));
        if ((st = fit_model(r, &e0, x->train, x->ntrain, x->o->max_iter / 2 + 2))) return st;
        if (x->o->verbose)
            fprintf(stderr, "discover: %s + %-12s ended above the model it extends (RMS %.3f mm); refitted from it: %.3f mm\n",
                    stage, cand_name(k), 1e3 * sqrt(e->fr.rss / (double)e->fr.nobs), 1e3 * sqrt(e0.fr.rss / (double)e0.fr.nobs));
        if (e0.fr.rss < e->fr.rss) *e = e0;
    }
    int np1 = model_np(r, e), q = cand_np(k);
    e->p_value = dz_nested_p(m->fr.rss, e->fr.rss, (double)e->fr.nobs, e->fr.n_eff, q, np1, x->ntrain, NULL);
    // The held-out error matters only to a candidate that can pass or be a
    // near miss. (Scoring on the test trials leaves the nuisances as they
    // were; the leave-one-pattern-out refits do not, so they always run.)
    e->heldout_rms_m = NAN;
    if ((x->by_pattern || e->p_value < EXT_NEAR_MISS * thr) && (st = heldout_error(r, e))) return st;
    // Every new parameter determined, by the leading step's rule.
    bool determined = true;
    for (int i = np1 - q; i < np1; i++) {
        double off = k->kind == TB_STEP_EFFECT ? dz_effect_off_value(k->effect, i - (np1 - q)) : 0;
        determined &= !dz_param_confounded(e->fr.value[i], e->fr.se[i], e->fr.vif[i], off, x->o->vif_max);
    }
    double gain = 100 * (1 - e->heldout_rms_m / m->heldout_rms_m);
    *pass = e->p_value < thr && gain >= x->o->min_gain_pct && determined;
    if (x->o->verbose)
        fprintf(stderr, "discover: %s + %-12s RMS %.3f mm, p %.3g, held-out gain %.1f %%, VIF %.3g%s (%d iterations, %ld simulations)\n",
                stage, cand_name(k), 1e3 * sqrt(e->fr.rss / (double)e->fr.nobs), e->p_value, gain, e->fr.vif[np1 - 1],
                *pass ? " (passes)" : "", e->fr.iterations, x->c->nsim);
    return TB_OK;
}

// Whether a library term is a listed effect that discovery fits (the
// effect stands for it: from the term's fit, a hidden linear drag in
// real-shaped trials was named surge:u, a term, instead of linear_drag).
static bool listed_alias(const ext_run *r, const tb_term *t)
{
    for (int e = 1; e < TB_EFFECT_COUNT; e++)
        if (r->out->cand[e].fitted && dz_effect_is_term((tb_effect_id)e, t)) return true;
    return false;
}

// The library of --terms (tb_discover_opts.terms), else the full one, into
// lib (TB_DISCOVER_MAX_TERMS); returns its size.
static int term_library(const dz_ext_ctx *x, tb_term *lib)
{
    if (x->o->nterms <= 0) return tb_term_library(lib, TB_DISCOVER_MAX_TERMS);
    memcpy(lib, x->o->terms, (size_t)x->o->nterms * sizeof *lib);
    return x->o->nterms;
}

// Library terms screened by the linearised fit about the current model
// (analysis/screen.c): the best EXT_TOP_TERMS not yet in it, with room for them.
static tb_status screen_terms(ext_run *r, const ext_model *m, screened *s, int *n, int *nlib_out, const char *stage)
{
    const dz_ext_ctx *x = r->x;
    *nlib_out = 0;
    if (m->p.fx.nterms >= TB_MAX_TERMS || model_np(r, m) + 1 > DZ_MAXP) return TB_OK;
    tb_term lib[TB_DISCOVER_MAX_TERMS];
    dz_term_rank rank[TB_DISCOVER_MAX_TERMS];
    const int nlib = term_library(x, lib);
    dz_progress_fit(x->pg, stage, "the term library (screening)");
    // About the current model's own nuisances: the listed effects' screening
    // fits before this one moved the shared arrays (at a later step the terms
    // were linearised about the last listed effect's nuisances).
    snap_use(r, m);
    int st = dz_screen_terms(x->c, x->train, x->ntrain, &m->p, lib, nlib, rank);
    if (st) return st;
    *nlib_out = nlib;
    for (int i = 0, got = 0; i < nlib && got < EXT_TOP_TERMS; i++) {
        if (rank[i].in_model || !isfinite(rank[i].coef_lin) || listed_alias(r, &rank[i].term)) continue;
        s[*n].k = term_cand(&rank[i]);
        s[*n].rss = rank[i].rss_lin;
        s[*n].p = m->p;
        s[*n].nu_snap = m->nu_snap;
        cand_start(&s[*n].k, &s[*n].p);
        (*n)++;
        got++;
    }
    return TB_OK;
}

// The passing fit with the best AICc (common effective sample size of the
// lowest-RSS fit); of near ties among terms the simplest, and a listed
// effect wins a near tie with a term. -1: none passes.
static int pick_winner(const ext_run *r, const ext_model *fit, const bool *pass, int n, bool *near)
{
    double ne = INFINITY, best_rss = INFINITY, a[EXT_TOP + EXT_TOP_TERMS];
    for (int i = 0; i < n; i++)
        if (fit[i].fr.rss < best_rss) { best_rss = fit[i].fr.rss; ne = fit[i].fr.n_eff; }
    int win = -1, win_effect = -1;
    for (int i = 0; i < n; i++) {
        if (!pass[i]) continue;
        a[i] = aicc(&fit[i].fr, ne, model_np(r, &fit[i]));
        if (win < 0 || a[i] < a[win]) win = i;
        if (fit[i].step[fit[i].nsteps - 1].kind == TB_STEP_EFFECT && (win_effect < 0 || a[i] < a[win_effect])) win_effect = i;
    }
    // Among the terms the data cannot tell from the best one (AICc within
    // daicc_indist), the simplest: the lowest degree, then the best AICc. A
    // constant side force hidden in real-shaped trials came out as sway:1
    // or sway:alpha*alpha (alpha^2 is a constant plus a ripple at twice the
    // beat), 0.001 mm of training RMS apart, by how far each fit had got in
    // its 22 iterations.
    const int best = win;
    if (win >= 0 && fit[win].step[fit[win].nsteps - 1].kind == TB_STEP_TERM) {
        int simple = win;
        for (int i = 0; i < n; i++) {
            const ext_cand *k = &fit[i].step[fit[i].nsteps - 1], *ks = &fit[simple].step[fit[simple].nsteps - 1];
            if (!pass[i] || k->kind != TB_STEP_TERM || !(a[i] - a[win] < r->x->o->daicc_indist)) continue;
            int d = tb_term_degree(&k->term), ds = tb_term_degree(&ks->term);
            if (d < ds || (d == ds && a[i] < a[simple])) simple = i;
        }
        win = simple;
    }
    // A listed effect wins when the data cannot tell it from the term (AICc
    // within daicc_indist, the band `indistinguishable` reports): it has a
    // physical name. (With a margin of 2, a hidden linear drag in real-shaped
    // trials lost to sway:v*alpha, 4.5 below it, a force in another equation
    // that the short windows cannot tell from it.)
    if (win >= 0 && win_effect >= 0 && a[win_effect] - a[best] < r->x->o->daicc_indist) win = win_effect;
    // The passing fits the data cannot tell from the winner.
    for (int i = 0; i < n && near; i++) near[i] = win >= 0 && i != win && pass[i] && fabs(a[i] - a[win]) < r->x->o->daicc_indist;
    return win;
}

// The leading step's indistinguishable terms (out->indist_terms): the
// passing fits near the winner, with the winner when it is a term; a term
// near a listed winner marks the winner too (as select_effect marks effects).
static void note_indistinguishable(ext_run *r, const ext_model *fit, const bool *near, int n, int win)
{
    tb_discovery *out = r->out;
    const int cap = (int)(sizeof out->indist_terms / sizeof out->indist_terms[0]);
    out->n_indist_terms = 0;
    bool any = false;
    for (int i = 0; i < n; i++) any |= near[i];
    if (!any) return;
    for (int i = 0; i < n; i++) {
        if (!near[i] && i != win) continue;
        const ext_cand *k = &fit[i].step[fit[i].nsteps - 1];
        if (k->kind == TB_STEP_EFFECT) out->indist[k->effect] = true;
        else if (out->n_indist_terms < cap)
            snprintf(out->indist_terms[out->n_indist_terms++], sizeof out->indist_terms[0], "%s", cand_name(k));
    }
}

// Puts step k's winner first among its contenders for the resamples (the
// others move down; the last falls off when the table is full).
static void lead_contenders(ext_run *r, int k, const ext_model *win)
{
    int nc = r->ncont[k] < EXT_MAX_CONT ? r->ncont[k] : EXT_MAX_CONT - 1;
    for (int i = nc; i > 0; i--) r->cont[k][i] = r->cont[k][i - 1];
    r->cont[k][0] = *win;
    r->ncont[k] = nc + 1;
}

// After a step is taken, every trial's phase is scanned again under the new
// model (the base model's multi-start): a periodic nuisance has a valley per
// beat, and the one the model before the step chose need not be this one's.
// The step's model is refitted warm from the scanned phases and kept when
// that lowers its residual; its p value against the model before it and its
// held-out error are then its own again.
static tb_status rescan_phases(ext_run *r, int k)
{
    const dz_ext_ctx *x = r->x;
    ext_model *w = &r->m[k + 1];
    if (!w->p.nu || dz_count_nuis(x->c, x->train, x->ntrain, &w->p) == 0) return TB_OK;
    int *all = malloc((size_t)x->c->n * sizeof *all);
    if (!all) return tb_fail(TB_ERR_NOMEM, "discover: out of memory");
    for (int i = 0; i < x->c->n; i++) all[i] = i;
    snap_use(r, w);
    ext_model e = *w;
    dz_progress_fit(x->pg, "phases", cand_name(&w->step[k]));
    tb_status st = dz_scan_phases(x->c, all, x->c->n, &e.p, DZ_PHASE_STARTS, DZ_PHASE_REFINE);
    free(all);
    e.nu_snap = NULL; // from the scanned phases
    if (st == TB_OK) st = fit_model(r, &e, x->train, x->ntrain, x->o->max_iter / 2 + 2);
    if (st) return st;
    if (x->o->verbose)
        fprintf(stderr, "discover: step %d: phases scanned again under %s: RMS %.3f -> %.3f mm\n", k + 1, cand_name(&w->step[k]),
                1e3 * sqrt(w->fr.rss / (double)w->fr.nobs), 1e3 * sqrt(e.fr.rss / (double)e.fr.nobs));
    if (!(e.fr.rss < w->fr.rss)) {
        snap_use(r, w);
        return TB_OK;
    }
    if ((st = heldout_error(r, &e))) return st;
    e.p_value = dz_nested_p(r->m[k].fr.rss, e.fr.rss, (double)e.fr.nobs, e.fr.n_eff, cand_np(&e.step[k]), model_np(r, &e),
                            x->ntrain, NULL);
    *w = e;
    r->cont[k][0] = e;
    return TB_OK;
}

// One more step after r->nsteps: screen the listed effects (their own
// parameters fitted alone) and the term library (linearised), refit the best
// few of each jointly with everything before, test; the winner is added (*added).
static tb_status extend_once(ext_run *r, bool *added)
{
    const int k = r->nsteps;
    const ext_model *m = &r->m[k];
    *added = false;
    screened s[TB_EFFECT_COUNT + EXT_TOP_TERMS];
    ext_cand ks[TB_EFFECT_COUNT];
    int n = list_candidates(r, m, ks), nlib = 0;
    for (int i = 0; i < n; i++) s[i].k = ks[i];
    char stage[32];
    snprintf(stage, sizeof stage, "step %d", k + 1);
    int top = n < EXT_TOP ? n : EXT_TOP;
    dz_progress_expect(r->x->pg, n + top + EXT_TOP_TERMS + 4 + 2 * r->x->c->ngroups); // (4: the phase scan and refit too)
    tb_status st = screen(r, m, s, n, stage);
    // The effects' best few, then the terms' best few.
    int ntry = top;
    if (st == TB_OK) st = screen_terms(r, m, s, &ntry, &nlib, stage);
    if (st) return st;
    if (ntry == 0) {
        snprintf(r->why_stop, sizeof r->why_stop, "no candidate left to add after step %d", k);
        return TB_OK;
    }
    // Bonferroni over every candidate screened at this step (at the first,
    // the listed effects fitted by the leading-step discovery).
    double thr = r->x->o->alpha / ((k == 0 ? r->x->nfit : n) + nlib);
    r->alpha_step[k] = thr;
    ext_model fit[EXT_TOP + EXT_TOP_TERMS];
    bool pass[EXT_TOP + EXT_TOP_TERMS] = {false};
    for (int i = 0; i < ntry; i++)
        if ((st = try_candidate(r, m, &s[i], thr, stage, &fit[i], &pass[i]))) return st;
    bool near[EXT_TOP + EXT_TOP_TERMS];
    int win = pick_winner(r, fit, pass, ntry, near);
    if (win >= 0 && k == 0) note_indistinguishable(r, fit, near, ntry, win);
    if (win < 0) {
        snprintf(r->why_stop, sizeof r->why_stop, "no further candidate passes the tests after step %d (best: %s, p %.2g)",
                 k, cand_name(&s[0].k), fit[0].p_value);
        return TB_OK;
    }
    r->m[k + 1] = fit[win];
    r->nsteps++;
    *added = true;
    // The winner is contender 0 (before any near misses of the leading step's table).
    lead_contenders(r, k, &fit[win]);
    for (int i = 0; i < ntry && r->ncont[k] < EXT_MAX_CONT; i++)
        if (i != win && fit[i].p_value < EXT_NEAR_MISS * thr &&
            100 * (1 - fit[i].heldout_rms_m / m->heldout_rms_m) >= 0.5 * r->x->o->min_gain_pct)
            r->cont[k][r->ncont[k]++] = fit[i];
    return rescan_phases(r, k);
}

// The leading listed effect against the term library: at every step the
// terms compete with the listed effects, the first included. The terms are
// screened about the base model and the best few refitted with it; one leads
// only when its AICc beats the effect's by more than the near tie (the
// effect has a physical name). Before, a listed effect that passed its own
// tests led unopposed: in a real-shaped synthetic campaign with a hidden
// surge force in alphadot^2, aoa_drag (3 % held-out gain) led where the
// term itself gains 12 %.
static tb_status contest_leading(ext_run *r)
{
    if (r->nsteps == 0) return TB_OK; // (no effect leads: the forward pass screens the terms)
    const size_t n = (size_t)r->x->c->n;
    const ext_model *m0 = &r->m[0];
    screened s[EXT_TOP_TERMS];
    int ntry = 0, nlib = 0;
    tb_status st;
    dz_nuis *keep = nu_save(&m0->p, n, &st); // the terms' fits share the base model's nuisances
    dz_progress_expect(r->x->pg, 3 + EXT_TOP_TERMS + 2 * r->x->c->ngroups); // (with the phase scan and refit after it)
    if (st == TB_OK) st = screen_terms(r, m0, s, &ntry, &nlib, "step 1");
    ext_model fit[1 + EXT_TOP_TERMS];
    bool pass[1 + EXT_TOP_TERMS] = {false};
    fit[0] = r->m[1];
    pass[0] = true;
    // Bonferroni over the listed effects fitted and the terms screened.
    double thr = r->x->o->alpha / (r->x->nfit + nlib);
    for (int i = 0; i < ntry && st == TB_OK; i++) st = try_candidate(r, m0, &s[i], thr, "step 1", &fit[1 + i], &pass[1 + i]);
    bool near[1 + EXT_TOP_TERMS];
    int win = st == TB_OK ? pick_winner(r, fit, pass, 1 + ntry, near) : 0;
    if (st == TB_OK && win > 0) memset(r->out->indist, 0, sizeof r->out->indist); // the listed ones were near the effect
    if (st == TB_OK) note_indistinguishable(r, fit, near, 1 + ntry, win);
    if (win <= 0) {
        nu_restore(&m0->p, keep, n);
        free(keep);
        return st;
    }
    free(keep);
    if (r->x->o->verbose)
        fprintf(stderr, "discover: step 1: %s leads before the listed %s\n", cand_name(&s[win - 1].k), cand_name(&r->m[1].step[0]));
    r->m[1] = fit[win];
    r->alpha_step[0] = thr;
    // Contenders: the term, then the listed effect and its near misses.
    lead_contenders(r, 0, &fit[win]);
    return TB_OK;
}

static tb_status forward_steps(ext_run *r)
{
    int max_steps = r->x->o->max_steps > 0 ? r->x->o->max_steps : TB_DEFAULT_STEPS;
    if (max_steps > TB_MAX_STEPS) max_steps = TB_MAX_STEPS;
    // Without a leading effect the term library still gets its turn.
    bool added = true;
    while (added && r->nsteps < max_steps) {
        tb_status st = extend_once(r, &added);
        if (st) return st;
    }
    if (added && r->nsteps >= max_steps)
        snprintf(r->why_stop, sizeof r->why_stop, "stopped at the limit of %d steps", max_steps);
    return TB_OK;
}

// --- the backward check ------------------------------------------------------------------

// The final model without step j, refitted (warm).
static tb_status without_step(ext_run *r, const ext_model *m, int j, ext_model *red)
{
    *red = *m;
    cand_off(&m->step[j], &red->p);
    for (int i = j; i + 1 < m->nsteps; i++) red->step[i] = m->step[i + 1];
    red->nsteps--;
    dz_progress_fit(r->x->pg, "backward check", cand_name(&m->step[j]));
    tb_status st = fit_model(r, red, r->x->train, r->x->ntrain, r->x->o->max_iter / 2 + 2);
    return st ? st : heldout_error(r, red);
}

// After a drop, the kept steps are put in order again and the models of the
// first k steps refitted (the forward pass's intermediate models are no
// longer nested in the final one). Step k is the kept step that, added alone
// to the model of the steps before it (from its start values), passes the
// forward pass's tests there (the nested test at that step's level and the
// held-out gain) with the best AICc; the best AICc when none passes. The
// forward order had named a step that helped only beside a later one (on the
// real Tan-lab trials surge v^2 led, worsening the held-out error by 7 %
// alone, with surge alphadot^2, worth 31 %, second). The chosen
// step's model is also refitted from the final model's values (the later
// steps off), and the better of the two fits kept: from that start alone,
// 22 iterations could end above the smaller model (p = 1). The final model
// is refitted in the new order.
static tb_status refit_prefixes(ext_run *r)
{
    ext_model *fin = &r->m[r->nsteps];
    const size_t n = (size_t)r->x->c->n;
    const int iters = r->x->o->max_iter / 2 + 2;
    bool moved = false;
    tb_status st = TB_OK;
    for (int k = 1; k < r->nsteps && st == TB_OK; k++) {
        snap_use(r, fin);
        dz_nuis *start = nu_save(&fin->p, n, &st), *fit_nu[TB_MAX_STEPS] = {NULL};
        ext_model fit[TB_MAX_STEPS], best;
        bool pass[TB_MAX_STEPS] = {false};
        int nf = 0, bj = -1, npass = 0;
        double ne = INFINITY, low = INFINITY;
        for (int j = k - 1; j < fin->nsteps && st == TB_OK; j++, nf++) {
            ext_model *b = &fit[nf];
            *b = r->m[k - 1];
            b->step[k - 1] = fin->step[j];
            b->nsteps = k;
            cand_start(&b->step[k - 1], &b->p);
            nu_restore(&b->p, start, n);
            b->nu_snap = NULL; // from the final model's nuisances
            dz_progress_fit(r->x->pg, "refit", cand_name(&fin->step[j]));
            st = fit_model(r, b, r->x->train, r->x->ntrain, iters);
            if (st == TB_OK) fit_nu[nf] = nu_save(&b->p, n, &st);
            if (st == TB_OK) st = heldout_error(r, b);
            if (st == TB_OK) {
                double p = dz_nested_p(r->m[k - 1].fr.rss, b->fr.rss, (double)b->fr.nobs, b->fr.n_eff, cand_np(&b->step[k - 1]),
                                       model_np(r, b), r->x->ntrain, NULL);
                pass[nf] = p < r->alpha_step[k - 1] &&
                           100 * (1 - b->heldout_rms_m / r->m[k - 1].heldout_rms_m) >= r->x->o->min_gain_pct;
                npass += pass[nf];
            }
            if (st == TB_OK && b->fr.rss < low) { low = b->fr.rss; ne = b->fr.n_eff; }
        }
        // The best AICc among the steps that pass the forward pass's tests
        // here (all of them when none does).
        for (int i = 0; i < nf && st == TB_OK; i++) {
            if (npass && !pass[i]) continue;
            if (bj < 0 || aicc(&fit[i].fr, ne, model_np(r, &fit[i])) < aicc(&fit[bj - (k - 1)].fr, ne, model_np(r, &fit[bj - (k - 1)])))
                bj = k - 1 + i;
        }
        const dz_nuis *best_nu = bj >= 0 ? fit_nu[bj - (k - 1)] : NULL;
        if (st == TB_OK) best = fit[bj - (k - 1)];
        if (st == TB_OK && bj != k - 1) { // the chosen step moves to position k - 1
            ext_cand t = fin->step[k - 1];
            fin->step[k - 1] = fin->step[bj];
            fin->step[bj] = t;
            moved = true;
        }
        ext_model a = *fin;
        for (int j = k; j < fin->nsteps; j++) cand_off(&fin->step[j], &a.p);
        a.nsteps = k;
        nu_restore(&a.p, start, n);
        a.nu_snap = NULL;
        if (st == TB_OK) st = fit_model(r, &a, r->x->train, r->x->ntrain, iters);
        if (st == TB_OK && a.fr.rss < best.fr.rss) r->m[k] = a;
        else if (st == TB_OK) {
            nu_restore(&best.p, best_nu, n);
            r->m[k] = best;
            r->m[k].nu_snap = snap_take(r, &best.p);
        }
        free(start);
        for (int i = 0; i < nf; i++) free(fit_nu[i]);
        if (st == TB_OK) st = heldout_error(r, &r->m[k]);
        if (st) break;
        ext_model *m = &r->m[k];
        m->p_value = dz_nested_p(r->m[k - 1].fr.rss, m->fr.rss, (double)m->fr.nobs, m->fr.n_eff, cand_np(&m->step[k - 1]),
                                 model_np(r, m), r->x->ntrain, NULL);
    }
    if (st == TB_OK && moved) { // its parameters in the new order
        dz_progress_fit(r->x->pg, "refit", "the final model");
        st = fit_model(r, fin, r->x->train, r->x->ntrain, iters);
        if (st == TB_OK) st = heldout_error(r, fin);
    }
    if (st) return st;
    fin->p_value = dz_nested_p(r->m[r->nsteps - 1].fr.rss, fin->fr.rss, (double)fin->fr.nobs, fin->fr.n_eff,
                               cand_np(&fin->step[fin->nsteps - 1]), model_np(r, fin), r->x->ntrain, NULL);
    return TB_OK;
}

// Every step but the last (which was tested with all others in) must still
// pass the nested test (Bonferroni over the steps) and improve the held-out
// error once the later steps are in; the weakest failing one is dropped and
// the check repeated.
static tb_status backward_check(ext_run *r)
{
    const dz_ext_ctx *x = r->x;
    bool dropped = false;
    while (r->nsteps >= 2) {
        ext_model *fin = &r->m[r->nsteps];
        dz_progress_expect(x->pg, r->nsteps - 1 + 2 * x->c->ngroups);
        int worst = -1;
        double worst_p = -1;
        ext_model red, worst_red;
        for (int j = 0; j + 1 < fin->nsteps; j++) {
            tb_status st = without_step(r, fin, j, &red);
            if (st) return st;
            int q = cand_np(&fin->step[j]);
            double p = dz_nested_p(red.fr.rss, fin->fr.rss, (double)fin->fr.nobs, fin->fr.n_eff, q, model_np(r, fin),
                                   x->ntrain, NULL);
            double gain = 100 * (1 - fin->heldout_rms_m / red.heldout_rms_m);
            bool keep = p < x->o->alpha / fin->nsteps && gain >= x->o->min_gain_pct;
            if (!keep && p > worst_p) { worst = j; worst_p = p; worst_red = red; }
        }
        if (worst < 0) break;
        size_t len = strlen(r->out->extension_note);
        snprintf(r->out->extension_note + len, sizeof r->out->extension_note - len,
                 "%s dropped by the backward check (p %.2g once the later steps are in). ", cand_name(&fin->step[worst]),
                 worst_p);
        r->nsteps--;
        r->m[r->nsteps] = worst_red;
        dropped = true;
    }
    if (!dropped) return TB_OK;
    // The resamples then test each remaining step on its own path.
    for (int k = 0; k < r->nsteps; k++) r->ncont[k] = 0;
    tb_status st = refit_prefixes(r);
    for (int k = 0; k < r->nsteps; k++) r->cont[k][r->ncont[k]++] = r->m[k + 1];
    return st;
}

// --- stability under resampling -----------------------------------------------------------

// Fold f of nf: training trials without the patterns g % nf == f; held out:
// those patterns' trials, training and test. Names the fold in `name`.
// (Before, every test trial was held out too: on the 72 real Tan-lab
// trials a fold scored 41 trials, 31 of them repetitions of the patterns it
// trained on, and the scores took half of the resampling's 65 s.)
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
    dz_progress_fit(r->x->pg, "stability", m->nsteps ? cand_name(&m->step[m->nsteps - 1]) : "base model");
    m->heldout_rms_m = NAN;
    r->x->c->rss_only = true; // a fold reads its fits' RSS alone
    tb_status st = fit_model(r, m, r->idx_a, ntr, EXT_FOLD_ITER);
    r->x->c->rss_only = false;
    return st;
}

// A fold model's error on the fold's held-out trials (their nuisances
// refitted under it; the training fits never touch those trials' nuisances,
// so it does not matter when it is scored).
static tb_status fold_score(ext_run *r, int nte, ext_model *m)
{
    double ss;
    size_t n;
    tb_status st = heldout_on(r, &m->p, r->idx_b, nte, EXT_FOLD_SCORE_ITER, &ss, &n, NULL);
    if (st == TB_OK) m->heldout_rms_m = n ? sqrt(ss / (double)n) : NAN;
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
        for (int j = 0; j < r->ncont[k] && st == TB_OK; j++) {
            st = fold_fit(r, &r->cont[k][j], ntr, &fit[j]);
            if (fit[j].fr.rss < best_rss) { best_rss = fit[j].fr.rss; ne = fit[j].fr.n_eff; }
        }
        for (int j = 0; j < r->ncont[k] && st == TB_OK; j++) {
            ext_model *e = &fit[j];
            int np1 = model_np(r, e), q = cand_np(&e->step[e->nsteps - 1]);
            double p = dz_nested_p(prev.fr.rss, e->fr.rss, (double)e->fr.nobs, e->fr.n_eff, q, np1, ntr, NULL);
            // The held-out refit only for a contender that can still pass, and
            // for the winner's path (the next step is tested against it).
            bool can_pass = p < r->alpha_step[k];
            if ((can_pass || (j == 0 && k + 1 < nk)) && (st = fold_score(r, nte, e))) break;
            bool pass = can_pass && 100 * (1 - e->heldout_rms_m / prev.heldout_rms_m) >= x->o->min_gain_pct;
            if (pass && (best < 0 || aicc(&e->fr, ne, np1) < aicc(&fit[best].fr, ne, model_np(r, &fit[best])))) best = j;
        }
        if (st) break;
        if (k < r->nsteps) selected[k] = best == 0;
        if (k == 0 && best >= 0) snprintf(leading, cap, "%s", cand_name(&fit[best].step[fit[best].nsteps - 1]));
        if (k < r->nsteps) prev = fit[0];
    }
    return st;
}

// Each step's stability over the folds; the folds' leading causes.
static tb_status resample_stability(ext_run *r, bool fold_answers)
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
             "%s: %d of %d folds run; each refitted warm from the full-data fit (%d Levenberg-Marquardt iteration%s), along "
             "the full-data path, and scored on the left-out patterns' trials",
             nf == x->c->ngroups ? "leave one pattern out" : "leave a group of patterns out", done, nf, EXT_FOLD_ITER,
             EXT_FOLD_ITER == 1 ? "" : "s");
    for (int k = 0; k < r->nsteps; k++) out->steps[k].stability = done ? (double)nsel[k] / done : NAN;
    return st;
}

// --- the result ----------------------------------------------------------------------------

const char *dz_step_name(const tb_discovery *out, int k)
{
    static _Thread_local char buf[80];
    if (k < 0 || k >= out->n_steps) return "none";
    const tb_ext_step *s = &out->steps[k];
    if (s->kind == TB_STEP_EFFECT) return tb_effect_name(s->effect);
    snprintf(buf, sizeof buf, "%s:%s", s->equation, s->term);
    return buf;
}

static tb_status write_steps(ext_run *r)
{
    tb_discovery *out = r->out;
    const ext_model *fin = &r->m[r->nsteps];
    int off = r->x->nb;
    out->n_steps = r->nsteps;
    for (int k = 0; k < r->nsteps; k++) {
        tb_ext_step *s = &out->steps[k];
        memset(s, 0, sizeof *s);
        const ext_cand *kc = &fin->step[k];
        s->kind = kc->kind;
        s->effect = kc->kind == TB_STEP_EFFECT ? kc->effect : TB_EFFECT_NONE;
        s->np = cand_np(kc);
        for (int i = 0; i < s->np; i++) {
            s->params[i] = fin->fr.value[off + i];
            s->params_se[i] = fin->fr.se[off + i];
        }
        off += s->np;
        s->p_value = r->m[k + 1].p_value;
        s->heldout_rms_m = r->m[k + 1].heldout_rms_m;
        s->reduction_pct = 100 * (1 - s->heldout_rms_m / r->m[0].heldout_rms_m);
        s->stability = NAN;
        if (kc->kind == TB_STEP_TERM) {
            snprintf(s->equation, sizeof s->equation, "%s", tb_equation_name(kc->term.eq));
            tb_term_format_expr(&kc->term, s->term, sizeof s->term);
            tb_status st = dz_term_meaning(r->x->c, r->x->train, r->x->ntrain, &fin->p, &kc->term, s->params[0], s->meaning,
                                           sizeof s->meaning);
            if (st) return st;
        }
    }
    // What the data cannot tell from the leading step was found against the
    // forward pass's first step: it no longer applies when the backward
    // check dropped or moved that step.
    if (r->nsteps == 0 || !same_cand(&fin->step[0], &r->first)) {
        memset(out->indist, 0, sizeof out->indist);
        out->n_indist_terms = 0;
    }
    // A leading step dropped by the backward check leaves the next one
    // leading; `effect` names listed effects only (none when a term leads).
    if (r->nsteps > 0) out->effect = out->steps[0].kind == TB_STEP_EFFECT ? out->steps[0].effect : TB_EFFECT_NONE;
    size_t len = strlen(out->extension_note);
    if (r->why_stop[0]) snprintf(out->extension_note + len, sizeof out->extension_note - len, "%s.", r->why_stop);
    return TB_OK;
}

// The models of the extension share the leading candidate's nuisances (and,
// before a leading step, the base model's), which every later candidate fit
// and every stability fold moves. The base model's (with their SEs) are put
// back as they were (`keep`), and the final model's are refitted from them
// with the model held fixed, on the training trials and then the held-out
// ones, so that the residuals and nuisances reported for both are their own.
static tb_status settle_nuisances(ext_run *r, const dz_nuis *keep, const dz_nuis *pre, dz_params *final)
{
    const dz_ext_ctx *x = r->x;
    if (!keep) return TB_OK;
    const size_t n = (size_t)x->c->n;
    nu_restore(&x->fitted[0], keep, n);
    if (r->nsteps == 0 || !final->nu || dz_count_nuis(x->c, x->train, x->ntrain, final) == 0) return TB_OK;
    // Its own nuisances (without a leading listed effect the extension shared
    // the base model's, and refitting them in place overwrote the base
    // model's: on the real trials its residual over every trial read 32.5 mm
    // instead of 3.4), refitted from two starts, the better kept: the base
    // model's (a close start, where the ones the folds moved can sit in
    // another valley of a periodic phase: 18.8 mm where the base had 6.0 on
    // one real trial), and those of the extension before the folds (from the
    // base model's alone, the extended model left 4.5 mm per coordinate on
    // the real training trials where the base model leaves 3.4).
    if (x->final_nu && x->final_nu_se) {
        final->nu = x->final_nu;
        final->nu_se = x->final_nu_se;
        if (x->fitted[0].nu_se) memcpy(final->nu_se, x->fitted[0].nu_se, n * sizeof *keep);
    }
    if (final->nu == x->fitted[0].nu) pre = NULL; // (no array of its own: the base model's start only)
    dz_fit_result fa, fb;
    memcpy(final->nu, keep, n * sizeof *keep);
    tb_status st = dz_fit(x->c, x->train, x->ntrain, final, 0, NULL, x->o->max_iter, &fa);
    dz_nuis *a = st == TB_OK && pre ? nu_save(final, n, &st) : NULL;
    if (st == TB_OK && pre) {
        memcpy(final->nu, pre, n * sizeof *pre);
        st = dz_fit(x->c, x->train, x->ntrain, final, 0, NULL, x->o->max_iter, &fb);
        if (st == TB_OK && fa.rss < fb.rss) nu_restore(final, a, n);
    }
    free(a);
    double ss;
    size_t ns;
    if (st == TB_OK && x->ntest) st = dz_heldout_ss(x->c, x->test, x->ntest, final, DZ_HELDOUT_ITER, &ss, &ns);
    return st;
}

// --- a step on the side -----------------------------------------------------------------

// The step tb_discover_opts.probe names, fitted alone on the base model as a
// candidate of the leading step would be (a listed effect: as the
// leading-step discovery fitted it), at the leading step's threshold. It
// competes with nothing: the nuisances its fit moves are put back. A declared
// subset probes the whole set's leading step, to say by how much the subset
// would name it: on the real Tan-lab half amp_deg=15,25, the whole set's
// yaw: v*alphadot passes there too, with a held-out gain of 3 % against the
// 16 % of the half's own sway: u*v.
static tb_status fit_probe(ext_run *r)
{
    const dz_ext_ctx *x = r->x;
    tb_probe *pr = &r->out->probe;
    memset(pr, 0, sizeof *pr);
    pr->p_value = pr->reduction_pct = NAN;
    if (!x->o->probe[0]) return TB_OK;
    snprintf(pr->name, sizeof pr->name, "%s", x->o->probe);
    tb_effect_id e;
    if (tb_effect_parse(x->o->probe, &e) == TB_OK) {
        const tb_candidate *ca = &r->out->cand[e];
        pr->fitted = ca->fitted;
        snprintf(pr->reason, sizeof pr->reason, "%s", ca->fitted ? "" : ca->reason[0] ? ca->reason : "not among the effects tried");
        pr->p_value = ca->p_value;
        pr->reduction_pct = ca->reduction_pct;
        pr->passes = ca->fitted && ca->identifiable && ca->significant && ca->improves;
        return TB_OK;
    }
    tb_term t;
    if (tb_term_parse(x->o->probe, &t)) return TB_ERR_INPUT;
    const ext_model *m0 = &r->m[0];
    if (model_np(r, m0) + 1 > DZ_MAXP) {
        snprintf(pr->reason, sizeof pr->reason, "no room for another parameter in the fit");
        return TB_OK;
    }
    tb_status st;
    dz_nuis *keep = nu_save(&m0->p, (size_t)x->c->n, &st);
    if (st) return st;
    snap_use(r, m0);
    dz_progress_fit(x->pg, "probe", x->o->probe);
    dz_term_rank rk;
    st = dz_screen_terms(x->c, x->train, x->ntrain, &m0->p, &t, 1, &rk);
    if (st == TB_OK && !isfinite(rk.coef_lin)) snprintf(pr->reason, sizeof pr->reason, "its linearised fit failed");
    if (st == TB_OK && isfinite(rk.coef_lin)) {
        screened sc = {.k = term_cand(&rk), .p = m0->p, .nu_snap = m0->nu_snap};
        cand_start(&sc.k, &sc.p);
        tb_term lib[TB_DISCOVER_MAX_TERMS];
        const int nlib = term_library(x, lib); // (its size: the leading step's Bonferroni count)
        ext_model fit;
        bool pass = false;
        st = try_candidate(r, m0, &sc, x->o->alpha / (x->nfit + nlib), "probe", &fit, &pass);
        if (st == TB_OK) {
            pr->fitted = true;
            pr->p_value = fit.p_value;
            pr->reduction_pct = 100 * (1 - fit.heldout_rms_m / m0->heldout_rms_m);
            pr->passes = pass;
        }
    }
    nu_restore(&m0->p, keep, (size_t)x->c->n);
    free(keep);
    return st;
}

tb_subset_answer *dz_subset_answer_add(tb_discovery *out, const char *subset)
{
    if (out->n_subsets >= (int)(sizeof out->leading_by_subset / sizeof out->leading_by_subset[0])) return NULL;
    tb_subset_answer *a = &out->leading_by_subset[out->n_subsets++];
    memset(a, 0, sizeof *a);
    snprintf(a->subset, sizeof a->subset, "%s", subset);
    a->reduction_pct = NAN;
    return a;
}

int dz_extend(const dz_ext_ctx *x, tb_discovery *out, bool fold_answers, dz_params *final)
{
    tb_status st;
    dz_nuis *keep = nu_save(&x->fitted[0], (size_t)x->c->n, &st);
    if (st) return st;
    ext_run *r = calloc(1, sizeof *r);
    if (!r) {
        free(keep);
        return tb_fail(TB_ERR_NOMEM, "discover: out of memory");
    }
    r->x = x;
    r->out = out;
    r->idx_a = malloc((size_t)x->c->n * sizeof *r->idx_a);
    r->idx_b = malloc((size_t)x->c->n * sizeof *r->idx_b);
    st = r->idx_a && r->idx_b ? TB_OK : tb_fail(TB_ERR_NOMEM, "discover: out of memory");
    if (st == TB_OK) seed_models(r);
    if (st == TB_OK) st = fit_probe(r);
    if (st == TB_OK) st = contest_leading(r);
    if (st == TB_OK && r->nsteps > 0) st = rescan_phases(r, 0);
    if (st == TB_OK) st = forward_steps(r);
    if (st == TB_OK && r->nsteps > 0) r->first = r->m[1].step[0];
    if (st == TB_OK) st = backward_check(r);
    if (st == TB_OK) st = write_steps(r);
    if (st == TB_OK) snap_use(r, &r->m[r->nsteps]); // the final model's own
    dz_nuis *pre = st == TB_OK ? nu_save(&r->m[r->nsteps].p, (size_t)x->c->n, &st) : NULL; // before the folds move them
    if (x->o->verbose) fprintf(stderr, "discover: %d steps (%ld simulations)\n", r->nsteps, x->c->nsim);
    if (st == TB_OK && x->o->stability) st = resample_stability(r, fold_answers);
    if (x->o->verbose) fprintf(stderr, "discover: stability over %d folds (%ld simulations)\n", out->n_resamples, x->c->nsim);
    if (st == TB_OK) *final = r->m[r->nsteps].p;
    if (st == TB_OK) st = settle_nuisances(r, keep, pre, final);
    if (st == TB_OK && r->snap_nomem) st = tb_fail(TB_ERR_NOMEM, "discover: out of memory for the nuisances' snapshots");
    free(keep);
    free(pre);
    free(r->idx_a);
    free(r->idx_b);
    snap_free(r);
    free(r);
    return st;
}
