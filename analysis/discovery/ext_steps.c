// The extension's candidate steps: their parameters, fits from their own
// nuisances, held-out errors, and the screening of listed effects and
// library terms at each step.
#include "extend_int.h"
#include <gsl/gsl_matrix.h>
#include <gsl/gsl_multifit_nlinear.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "effects.h"
#include "identifiability.h"
#include "laws.h"
#include "scores.h"
#include "tailbeat/terms.h"

// --- candidates ----------------------------------------------------------------------

ext_cand ext_effect_cand(tb_effect_id e)
{
    ext_cand k = {.kind = TB_STEP_EFFECT, .effect = e};
    snprintf(k.name, sizeof k.name, "%s", tb_effect_name(e));
    return k;
}

ext_cand ext_term_cand(const dz_term_rank *rk)
{
    ext_cand k = {.kind = TB_STEP_TERM, .term = rk->term};
    k.term.coef = rk->coef_lin;
    // The coefficient in units of its linearised size (as dz_refit_terms).
    double sc = fmax(fabs(rk->coef_lin), isfinite(rk->se_lin) ? 3 * rk->se_lin : 0);
    k.scale = sc > 0 ? sc : 1e-3;
    tb_term_format(&k.term, k.name, sizeof k.name);
    return k;
}

// The base coefficient a law is on (the laws' coefficients are the first of dz_base_pdesc).
static double *law_coef_value(dz_params *p, int coef) { return (double *)((char *)p + dz_base_pdesc(coef)->off); }

ext_cand ext_law_cand(int coef, int factor, const dz_term_rank *rk, const dz_params *p, bool c0)
{
    ext_cand k = {.kind = TB_STEP_LAW, .law_coef = coef, .law_factor = factor, .law_c1 = rk->coef_lin, .law_c0 = c0};
    double held[TB_BASE_NPARAMS];
    dz_base_values(p, held);
    k.law_base = held[coef];
    double sc = fmax(fabs(rk->coef_lin), isfinite(rk->se_lin) ? 3 * rk->se_lin : 0);
    k.scale = sc > 0 ? sc : 1e-3;
    dz_law_name(coef, factor, k.name, sizeof k.name);
    return k;
}

int ext_cand_np(const ext_cand *k)
{
    return k->kind == TB_STEP_EFFECT ? tb_effect_nparams(k->effect) - k->hold_last : k->kind == TB_STEP_LAW ? 1 + k->law_c0 : 1;
}

const char *ext_cand_name(const ext_cand *k) { return k->name; }

bool ext_same_cand(const ext_cand *a, const ext_cand *b)
{
    if (a->kind != b->kind) return false;
    if (a->kind == TB_STEP_LAW) return a->law_coef == b->law_coef && a->law_factor == b->law_factor;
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
        for (int i = 0; i < ext_cand_np(k) && *np < DZ_MAXP; i++) d[(*np)++] = *dz_effect_pdesc(k->effect, i);
        return;
    }
    if (k->kind == TB_STEP_LAW) {
        if (*np < DZ_MAXP)
            d[(*np)++] = (dz_pdesc){"c1", offsetof(dz_params, law) + ((size_t)k->law_coef * DZ_LAW_FACTORS + (size_t)k->law_factor) * sizeof(double),
                                    k->scale, -INFINITY, false};
        if (k->law_c0 && *np < DZ_MAXP) d[(*np)++] = *dz_base_pdesc(k->law_coef); // after c1: params[0] is the slope
        return;
    }
    int j = term_slot(k, p);
    if (j < 0 || *np >= DZ_MAXP) return;
    d[(*np)++] = (dz_pdesc){"coef", offsetof(dz_params, fx.term) + (size_t)j * sizeof(tb_term) + offsetof(tb_term, coef),
                            k->scale, -INFINITY, false};
}

void ext_cand_start(const ext_cand *k, dz_params *p)
{
    if (k->kind == TB_STEP_EFFECT) {
        dz_effect_start(k->effect, p);
        if (k->hold_last) dz_effect_hold_last(k->effect, p);
    } else if (k->kind == TB_STEP_LAW) p->law[k->law_coef][k->law_factor] = k->law_c1;
    else tb_effects_add_term(&p->fx, &k->term); // room checked by the caller
}

void ext_cand_off(const ext_cand *k, dz_params *p)
{
    if (k->kind == TB_STEP_EFFECT) {
        dz_effect_off(k->effect, p);
        return;
    }
    if (k->kind == TB_STEP_LAW) {
        p->law[k->law_coef][k->law_factor] = 0;
        if (k->law_c0) *law_coef_value(p, k->law_coef) = k->law_base; // the held coefficient as the model holds it
        return;
    }
    int j = term_slot(k, p);
    if (j < 0) return;
    for (; j + 1 < p->fx.nterms; j++) p->fx.term[j] = p->fx.term[j + 1];
    p->fx.nterms--;
}


bool ext_in_model(const ext_model *m, const ext_cand *k)
{
    for (int i = 0; i < m->nsteps; i++)
        if (ext_same_cand(&m->step[i], k)) return true;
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

// Whether one of the n descriptors d is the field at offset off.
static bool desc_has(const dz_pdesc *d, int n, size_t off)
{
    for (int k = 0; k < n; k++)
        if (d[k].off == off) return true;
    return false;
}

bool ext_body_held(const ext_run *r)
{
    const tb_identifiability *id = &r->out->ident;
    if (!id->done) return false;
    dz_pdesc d[DZ_MAXP];
    int nb = 0;
    dz_desc_add_base(r->x->nb, d, &nb); // the body coefficients the fits free
    for (int i = 0; i < DZ_UNKNOWN_NP; i++)
        if (id->p[i].determined && !desc_has(d, nb, DZ_UNKNOWN_PD[i].off)) return true;
    return false;
}

// An unknown robot's later fits hold its body where the identification left
// it, and the SEs they report are the SEs were that body exact: on the real
// trials the tail-depth law's c0 came out +- 0.21 mm where the
// identification's own SE of the tail depth is 5.3 mm, and a 1e-9 change of
// the data moved the body by a tenth of its SE and c0 by half of c0's. The
// body is as uncertain as the identification says: each SE here is from the
// joint information of the model's parameters, the coefficients the
// identification determined and every trial's nuisances, at the model's own
// fit (the SE were the body refitted with the model).
tb_status ext_se_with_body(ext_run *r, const ext_model *m, double *se)
{
    const dz_ext_ctx *x = r->x;
    const tb_identifiability *id = &r->out->ident;
    dz_pdesc d[DZ_MAXP];
    const int np = model_desc(r, m, d);
    int n = np;
    for (int i = 0; i < np; i++) se[i] = m->fr.se[i];
    if (!ext_body_held(r) || np == 0) return TB_OK;
    for (int i = 0; i < DZ_UNKNOWN_NP && n < DZ_MAXP; i++) // (not those free already: a base coefficient, a law's c0)
        if (id->p[i].determined && !desc_has(d, np, DZ_UNKNOWN_PD[i].off)) d[n++] = DZ_UNKNOWN_PD[i];
    if (n == np) return TB_OK;
    tb_status st;
    dz_nuis *keep = ext_nu_save(&m->p, (size_t)x->c->n, &st); // (the shared nuisances, put back below)
    if (st) return st;
    ext_snap_use(r, m);
    gsl_matrix *J = NULL;
    st = dz_fit_jacobian(x->c, x->train, x->ntrain, &m->p, n, d, 0, &J);
    if (keep) ext_nu_restore(&m->p, keep, (size_t)x->c->n);
    free(keep);
    if (st) return st;
    // The same Jacobian without the body's columns gives the fit's own
    // (conditional) variances: each SE is the fit's scaled by the ratio, so
    // that the residual variance behind it is the fit's.
    const size_t nr = J->size1, nj = J->size2, nc = nj - (size_t)(n - np);
    gsl_matrix *Jc = gsl_matrix_alloc(nr, nc), *cov = gsl_matrix_alloc(nj, nj), *covc = gsl_matrix_alloc(nc, nc);
    st = Jc && cov && covc ? TB_OK : tb_fail(TB_ERR_NOMEM, "discover: out of memory for a covariance");
    if (st == TB_OK) {
        for (size_t i = 0; i < nr; i++)
            for (size_t k = 0, q = 0; k < nj; k++)
                if (k < (size_t)np || k >= (size_t)n) gsl_matrix_set(Jc, i, q++, gsl_matrix_get(J, i, k));
        bool ok = gsl_multifit_nlinear_covar(J, 1e-12, cov) == GSL_SUCCESS && gsl_multifit_nlinear_covar(Jc, 1e-12, covc) == GSL_SUCCESS;
        for (int i = 0; i < np; i++) {
            const double v = ok ? gsl_matrix_get(cov, (size_t)i, (size_t)i) : NAN, vc = ok ? gsl_matrix_get(covc, (size_t)i, (size_t)i) : NAN;
            se[i] = v > 0 && vc > 0 && isfinite(v / vc) ? m->fr.se[i] * sqrt(fmax(v / vc, 1)) : INFINITY;
        }
    }
    if (Jc) gsl_matrix_free(Jc);
    if (cov) gsl_matrix_free(cov);
    if (covc) gsl_matrix_free(covc);
    gsl_matrix_free(J);
    return st;
}

int ext_model_np(const ext_run *r, const ext_model *m)
{
    int np = r->x->nb;
    for (int i = 0; i < m->nsteps; i++) np += ext_cand_np(&m->step[i]);
    return np;
}


// AICc of a model of the extension (scores.c), with its np model parameters
// and the noise variance counted.
double ext_aicc(const dz_fit_result *fr, double n_eff, int np)
{
    return dz_aicc(fr->rss, (double)fr->nobs, n_eff, np + 1);
}

// --- fits and held-out errors ------------------------------------------------------------

// ext_fit_model; `more`: m->fr is a fit that stopped short, fitted on
// from m->p (dz_fit_more).
static tb_status fit_model(ext_run *r, ext_model *m, const int *idx, int nidx, int max_iter, bool more)
{
    dz_pdesc d[DZ_MAXP];
    int np = model_desc(r, m, d);
    ext_snap_use(r, m);
    tb_status st;
    if (more) {
        st = np > 0 ? dz_fit_more(r->x->c, idx, nidx, &m->p, np, d, max_iter, &m->fr) : TB_OK;
    } else if (np == 0) {
        memset(&m->fr, 0, sizeof m->fr);
        size_t ns;
        st = dz_score(r->x->c, idx, nidx, &m->p, &m->fr.rss, &ns, &m->fr.rho1);
        m->fr.nobs = 2 * ns;
        m->fr.n_eff = dz_n_eff(m->fr.nobs, m->fr.rho1, 3 * nidx);
    } else {
        st = dz_fit(r->x->c, idx, nidx, &m->p, np, d, max_iter, &m->fr);
    }
    m->nu_snap = ext_snap_take(r, &m->p);
    return st;
}

// Fits every free parameter of m on the trials idx, from m->p and m's own
// nuisances; m keeps a snapshot of the nuisances it ends with.
tb_status ext_fit_model(ext_run *r, ext_model *m, const int *idx, int nidx, int max_iter)
{
    return fit_model(r, m, idx, nidx, max_iter, false);
}

// The models of the extension share one set of nuisances: a copy of p's
// (values, then SEs), to be put back with nu_restore. NULL when p has none,
// or when memory runs out (*st says which).
dz_nuis *ext_nu_save(const dz_params *p, size_t n, tb_status *st)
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

void ext_nu_restore(const dz_params *p, const dz_nuis *keep, size_t n)
{
    if (!keep) return;
    memcpy(p->nu, keep, n * sizeof *keep);
    if (p->nu_se) memcpy(p->nu_se, keep + n, n * sizeof *keep);
}

// A snapshot of p's nuisances, kept until the run ends (NULL without any).
const dz_nuis *ext_snap_take(ext_run *r, const dz_params *p)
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
    dz_nuis *keep = ext_nu_save(p, (size_t)r->x->c->n, &st);
    if (!keep) { r->snap_nomem = true; return NULL; }
    if (!p->nu_se) memset(keep + r->x->c->n, 0, (size_t)r->x->c->n * sizeof *keep);
    r->snap[r->nsnap++] = keep;
    return keep;
}

// Puts m's own nuisances back into the shared arrays before a fit from m, so
// that a candidate's fit does not depend on where the fit of another
// candidate before it left them (nor on the order of the candidates).
void ext_snap_use(const ext_run *r, const ext_model *m)
{
    if (m->nu_snap && m->p.nu) ext_nu_restore(&m->p, m->nu_snap, (size_t)r->x->c->n);
}

void ext_snap_free(ext_run *r)
{
    for (int i = 0; i < r->nsnap; i++) free(r->snap[i]);
    free(r->snap);
}

// Squared 2-D error of p on held-out trials, their nuisances refitted under
// p first, as discover scores its candidates: a current, say, changes what
// the water-relative initial velocities mean, and scored with the old ones
// it would lose on held-out trials what it gains. The shared nuisances (and their
// SEs, so that which models were scored changes nothing after) are put back
// afterwards. With `own` (the model p belongs to), its snapshot takes the
// held-out trials' refitted nuisances, where the models that extend it start
// theirs: from the base model's, a candidate's held-out fit can start at
// many times the cost it ends with, farther than 15 iterations reach.
tb_status ext_heldout_on(ext_run *r, const dz_params *p, const int *idx, int nidx, int max_iter, double *ss, size_t *n,
                            ext_model *own)
{
    *ss = 0;
    *n = 0;
    if (nidx == 0) return TB_OK;
    dz_campaign *c = r->x->c;
    dz_params q = *p;
    tb_status st;
    dz_nuis *keep = ext_nu_save(&q, (size_t)c->n, &st);
    if (st) return st;
    if (own) ext_snap_use(r, own);
    st = dz_heldout_score(c, idx, nidx, &q, max_iter, ss, n, r->fc_acc);
    if (st == TB_OK && own && own->nu_snap) own->nu_snap = ext_snap_take(r, &q);
    ext_nu_restore(&q, keep, (size_t)c->n);
    free(keep);
    return st;
}

// Held-out RMS error of a model fitted on the full training set: on the
// test trials, or by leave-one-pattern-out refits (warm, fewer iterations).
tb_status ext_heldout_error(ext_run *r, ext_model *m)
{
    const dz_ext_ctx *x = r->x;
    double ss = 0, s;
    size_t nn = 0, n;
    tb_status st = TB_OK;
    dz_fc_acc acc = {0};
    r->fc_acc = &acc;
    if (!x->by_pattern) {
        st = ext_heldout_on(r, &m->p, x->test, x->ntest, DZ_HELDOUT_ITER, &ss, &nn, m);
    } else {
        for (int g = 0; g < x->c->ngroups && st == TB_OK; g++) {
            int ntr = 0, nte = 0;
            for (int i = 0; i < x->c->n; i++) {
                if (x->c->tr[i].group == g) r->idx_b[nte++] = i;
                else r->idx_a[ntr++] = i;
            }
            ext_model mg = *m;
            if (ntr > 0 && (st = ext_fit_model(r, &mg, r->idx_a, ntr, x->o->max_iter / 3 + 3))) break;
            st = ext_heldout_on(r, &mg.p, r->idx_b, nte, DZ_HELDOUT_ITER, &s, &n, NULL);
            ss += s;
            nn += n;
        }
        ext_snap_use(r, m); // the refits without a pattern moved the others' nuisances
    }
    r->fc_acc = NULL;
    m->heldout_rms_m = nn ? sqrt(ss / (double)nn) : NAN;
    m->refit_rms_m = dz_fc_rms(acc.ss_refit, acc.n_refit);
    m->forecast_rms_m = dz_fc_rms(acc.ss_fc, acc.n_fc);
    return st;
}

// The model m plus candidate k, its parameters at their start values.
ext_model ext_with_step(const ext_model *m, const ext_cand *k)
{
    ext_model e = *m;
    e.step[e.nsteps++] = *k;
    ext_cand_start(k, &e.p);
    return e;
}

// Reverses n items of size sz in place (the candidates' order check).
static void reverse_items(void *a, int n, size_t sz)
{
    unsigned char *p = a;
    for (int i = 0; i < n / 2; i++)
        for (size_t b = 0; b < sz; b++) {
            unsigned char *x = p + (size_t)i * sz + b, *y = p + (size_t)(n - 1 - i) * sz + b, t = *x;
            *x = *y;
            *y = t;
        }
}

int ext_list_candidates(const ext_run *r, const ext_model *m, ext_cand *out)
{
    int n = 0;
    for (int e = 1; e < TB_EFFECT_COUNT && m->nsteps > 0; e++) { // without a leading step they failed already
        ext_cand k = ext_effect_cand((tb_effect_id)e);
        // A tail's phase lag held by the leading step (with every trial's
        // phase fitted it is a shift of every phase, at any step) is held
        // here too; a correction is tried free first (ext_try_candidate).
        k.hold_last = e == TB_EFFECT_TAIL_FLEX && r->x->nfixed && r->x->nfixed[e] > 0;
        const tb_candidate *ca = &r->out->cand[e];
        if (!ca->fitted || !ca->identifiable || ext_in_model(m, &k)) continue;
        if (ext_model_np(r, m) + ext_cand_np(&k) > DZ_MAXP) continue;
        out[n++] = k;
    }
    if (r->x->o->reverse_order) reverse_items(out, n, sizeof *out);
    return n;
}

static int cmp_screened(const void *a, const void *b)
{
    double x = ((const screened *)a)->rss, y = ((const screened *)b)->rss;
    if (x != y) return x < y ? -1 : 1;
    return strcmp(ext_cand_name(&((const screened *)a)->k), ext_cand_name(&((const screened *)b)->k)); // ties by name, not list order
}

// A cheap ranking: each candidate's own parameters and the base
// coefficients the model fits, everything else held at the current model's
// values (a few iterations). The base coefficients move with it, as the
// terms' linear screening refits them: held, a tail gain of 0.975 hidden
// beside a bias offset screened as the fifth of six listed effects (the
// base fit had bent C_D and C_Lbeta to the weaker thrust) and a library
// term took its place, where its joint fit was the best of all.
tb_status ext_screen(ext_run *r, const ext_model *m, screened *s, int n, const char *stage)
{
    const dz_ext_ctx *x = r->x;
    for (int i = 0; i < n; i++) {
        dz_pdesc d[DZ_MAXP];
        int np = 0;
        ext_model e = ext_with_step(m, &s[i].k);
        dz_desc_add_base(x->nb, d, &np);
        cand_desc(&s[i].k, &e.p, d, &np);
        dz_fit_result fr;
        dz_progress_fit(x->pg, stage, ext_cand_name(&s[i].k));
        ext_snap_use(r, &e); // from the current model's nuisances, as every candidate
        // A time base with several valleys (dz_timebase_scan) is screened
        // from each of the lowest, and its best kept.
        double lo, hi, starts[DZ_TIMEBASE_STARTS_MAX];
        int nstart = 0, ngrid = 0;
        if (s[i].k.kind == TB_STEP_EFFECT && s[i].k.effect == TB_EFFECT_TIMEBASE && dz_effect_range(TB_EFFECT_TIMEBASE, 0, &lo, &hi)) {
            tb_status st = dz_timebase_scan(x->c, x->train, x->ntrain, lo, hi, &e.p, starts, DZ_TIMEBASE_STARTS, &nstart, &ngrid);
            if (st) return st;
            if (nstart && x->o->verbose)
                fprintf(stderr, "discover: %s + %-12s %d valleys of the scale over %d points of %g to %g\n", stage,
                        ext_cand_name(&s[i].k), nstart, ngrid, lo, hi);
        }
        const int kind = x->c->fit_kind;
        x->c->fit_kind = TB_FIT_KIND_SCREEN;
        // (From several valleys these are a multi-start's trial fits, not
        // counted, as the phase scan's refinements are not.)
        dz_convergence *conv = x->c->conv;
        if (nstart > 1) x->c->conv = NULL;
        tb_status st = TB_OK;
        for (int k = 0; k < (nstart > 1 ? nstart : 1) && st == TB_OK; k++) {
            ext_model ek = e;
            if (nstart) {
                ek.p.fx.timebase_scale = starts[k];
                ext_snap_use(r, &ek);
            }
            if ((st = dz_fit(x->c, x->train, x->ntrain, &ek.p, np, d, EXT_SCREEN_ITER, &fr))) break;
            if (k == 0 || fr.rss < s[i].rss) {
                s[i].rss = fr.rss;
                s[i].p = ek.p;
                s[i].nu_snap = ext_snap_take(r, &ek.p);
            }
        }
        x->c->fit_kind = kind;
        x->c->conv = conv;
        if (st) return st;
    }
    qsort(s, (size_t)n, sizeof *s, cmp_screened);
    if (x->o->verbose && n > 0) {
        fprintf(stderr, "discover: %s: screened (own parameters, RMS mm):", stage);
        for (int i = 0; i < n; i++) fprintf(stderr, " %s %.4g", ext_cand_name(&s[i].k), 1e3 * sqrt(s[i].rss / (double)m->fr.nobs));
        fprintf(stderr, "\n");
    }
    return TB_OK;
}

// The model m plus candidate k at its start from the model itself: a term
// at 0, a law's slope near 0 (at exactly 0 its column would vanish from the
// fit's scale), an effect at its start value.
static ext_model from_model(const ext_model *m, const ext_cand *k)
{
    ext_model e0 = ext_with_step(m, k);
    if (k->kind == TB_STEP_TERM) {
        int j = term_slot(k, &e0.p);
        if (j >= 0) e0.p.fx.term[j].coef = 0;
    }
    if (k->kind == TB_STEP_LAW) e0.p.law[k->law_coef][k->law_factor] = 1e-3 * k->scale;
    return e0;
}

// Joint fit of the current model plus a screened candidate (from its
// screening fit), its tests against the current model and its held-out
// error. *pass: significant at thr, held-out gain, every new parameter determined.
static tb_status judge_candidate(ext_run *r, const ext_model *m, const screened *sc, double thr, const char *stage,
                                 ext_model *e, bool *pass);

tb_status ext_try_candidate(ext_run *r, const ext_model *m, const screened *sc, double thr, const char *stage,
                               ext_model *e, bool *pass)
{
    const dz_ext_ctx *x = r->x;
    const ext_cand *k = &sc->k;
    *e = ext_with_step(m, k);
    e->p = sc->p;
    e->nu_snap = sc->nu_snap;
    // The warm start (a term's linearised coefficient, a law's linearised
    // slope, or the screening's values) is scored before it is fitted from.
    // One that predicts EXT_BLOWUP times worse than the model it extends (in
    // RMS) has its simulations in a blow-up, where each costs 8 to 30 times
    // the usual and the fit wanders (on the real trials a linearised
    // sway:v*abs(v) started at about 800 mm against the model's 2.2, and spent 72
    // s before its refit from the model); it is fitted from the model's own
    // start instead (the new step at its start value, a term at 0). A start
    // that merely overshoots is kept: in real-shaped trials a hidden
    // surge:alphadot^2 started at 31 times the model's RMS and converged in
    // 17 iterations, below where the model's start got in 22.
    ext_snap_use(r, e);
    double ss_warm;
    size_t ns0;
    tb_status st = dz_score(x->c, x->train, x->ntrain, &e->p, &ss_warm, &ns0, NULL);
    if (st) return st;
    const bool warm = ss_warm <= EXT_BLOWUP * EXT_BLOWUP * m->fr.rss;
    // Every parameter but the new ones starts at its optimum: fewer iterations.
    if (warm) {
        dz_progress_fit(x->pg, stage, ext_cand_name(k));
        if ((st = ext_fit_model(r, e, x->train, x->ntrain, x->o->max_iter / 2 + 2))) return st;
    }
    // A nested fit that ends above the model it extends lost its way from
    // the warm start; it is refitted from the model too.
    if (!warm || e->fr.rss > m->fr.rss) {
        ext_model e0 = from_model(m, k);
        dz_progress_fit(x->pg, stage, ext_cand_name(k));
        if ((st = ext_fit_model(r, &e0, x->train, x->ntrain, x->o->max_iter / 2 + 2))) return st;
        if (x->o->verbose)
            fprintf(stderr, "discover: %s + %-12s %s (RMS %.3f mm, the model's %.3f); fitted from the model: %.3f mm\n", stage,
                    ext_cand_name(k), warm ? "ended above the model it extends" : "starts in a blow-up",
                    1e3 * sqrt((warm ? e->fr.rss : ss_warm) / (double)(warm ? e->fr.nobs : 2 * ns0)),
                    1e3 * sqrt(m->fr.rss / (double)m->fr.nobs), 1e3 * sqrt(e0.fr.rss / (double)e0.fr.nobs));
        if (!warm || e0.fr.rss < e->fr.rss) *e = e0;
    }
    return judge_candidate(r, m, sc, thr, stage, e, pass);
}

// A candidate's fit e of step sc->k on model m judged: its nested p-value,
// held-out error, whether its new parameters are determined and physical,
// and whether it passes (ext_try_candidate).
static tb_status judge_candidate(ext_run *r, const ext_model *m, const screened *sc, double thr, const char *stage,
                                 ext_model *e, bool *pass)
{
    const dz_ext_ctx *x = r->x;
    const ext_cand *k = &sc->k;
    tb_status st;
    int np1 = ext_model_np(r, e), q = ext_cand_np(k);
    e->p_value = dz_nested_p(m->fr.rss, e->fr.rss, (double)e->fr.nobs, e->fr.n_eff, q, np1, x->ntrain, NULL);
    // The held-out error matters only to a candidate that can pass or be a
    // near miss. (Scoring on the test trials leaves the nuisances as they
    // were; the leave-one-pattern-out refits do not, so they always run.)
    e->heldout_rms_m = NAN;
    if ((x->by_pattern || e->p_value < EXT_NEAR_MISS * thr) && (st = ext_heldout_error(r, e))) return st;
    // Every new parameter determined, by the leading step's rule.
    bool determined = true, last_only = q > 1;
    for (int i = np1 - q; i < np1; i++) {
        double off = k->kind == TB_STEP_EFFECT ? dz_effect_off_value(k->effect, i - (np1 - q)) : 0;
        bool conf = dz_param_confounded(e->fr.value[i], e->fr.se[i], e->fr.vif[i], off, x->o->vif_max);
        determined &= !conf;
        last_only &= conf == (i == np1 - 1);
    }
    // A correction the campaign cannot separate (aoa_drag's kd1) is held at
    // its "off" value and the effect judged on what the data determine, as
    // at the leading step (fit_effect): a rival would otherwise take the
    // credit for it (a hidden aoa_drag, kd1 confounded at a VIF of 5e3,
    // came out as a law of C_D in |bias|).
    if (!determined && last_only && k->kind == TB_STEP_EFFECT && !k->hold_last && dz_effect_can_hold_last(k->effect)) {
        if (x->o->verbose)
            fprintf(stderr, "discover: %s + %-12s %s confounded (VIF %.3g): refitted with it held at its off value\n", stage,
                    ext_cand_name(k), dz_effect_pdesc(k->effect, q - 1)->name, e->fr.vif[np1 - 1]);
        screened held = *sc;
        held.k.hold_last = true;
        dz_effect_hold_last(k->effect, &held.p);
        return ext_try_candidate(r, m, &held, thr, stage, e, pass);
    }
    char why[200] = "";
    bool physical = ext_step_physical(r, k, &e->p, why, sizeof why);
    double gain = 100 * (1 - e->heldout_rms_m / m->heldout_rms_m);
    *pass = e->p_value < thr && gain >= x->o->min_gain_pct && determined && physical;
    if (!physical && x->o->verbose) fprintf(stderr, "discover: %s + %-12s is not that effect: %s\n", stage, ext_cand_name(k), why);
    if (x->o->verbose)
        fprintf(stderr, "discover: %s + %-12s RMS %.3f mm, p %.3g, held-out gain %.1f %%, VIF %.3g%s (%d iterations, %s%.2g, %ld simulations)\n",
                stage, ext_cand_name(k), 1e3 * sqrt(e->fr.rss / (double)e->fr.nobs), e->p_value, gain, e->fr.vif[np1 - 1],
                *pass ? " (passes)" : "", e->fr.iterations, e->fr.converged ? "converged, decrement " : "decrement ",
                e->fr.decrement, x->c->nsim);
    return TB_OK;
}

tb_status ext_settle_candidate(ext_run *r, const ext_model *m, const screened *sc, double thr, const char *stage,
                               ext_model *e, bool *pass)
{
    const dz_ext_ctx *x = r->x;
    dz_pdesc d[DZ_MAXP];
    if (e->fr.converged || model_desc(r, e, d) == 0) return TB_OK;
    dz_progress_fit(x->pg, stage, ext_cand_name(&sc->k));
    tb_status st = fit_model(r, e, x->train, x->ntrain, x->o->max_iter, true);
    if (st) return st;
    if (x->o->verbose) fprintf(stderr, "discover: %s + %-12s fitted on to settle the step:\n", stage, ext_cand_name(&sc->k));
    return judge_candidate(r, m, sc, thr, stage, e, pass);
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
int ext_term_library(const dz_ext_ctx *x, tb_term *lib)
{
    int n = x->o->nterms;
    if (n <= 0) n = tb_term_library(lib, TB_DISCOVER_MAX_TERMS);
    else memcpy(lib, x->o->terms, (size_t)n * sizeof *lib);
    if (x->o->reverse_order) reverse_items(lib, n, sizeof *lib);
    return n;
}

// Library terms screened by the linearised fit about the current model
// (analysis/screen.c): the best EXT_TOP_TERMS not yet in it, with room for them.
tb_status ext_screen_terms(ext_run *r, const ext_model *m, screened *s, int *n, int *nlib_out, const char *stage)
{
    const dz_ext_ctx *x = r->x;
    *nlib_out = 0;
    if (m->p.fx.nterms >= TB_MAX_TERMS || ext_model_np(r, m) + 1 > DZ_MAXP || x->o->one_law >= 0) return TB_OK;
    tb_term lib[TB_DISCOVER_MAX_TERMS];
    dz_term_rank rank[TB_DISCOVER_MAX_TERMS];
    const int nlib = ext_term_library(x, lib);
    dz_progress_fit(x->pg, stage, "the term library (screening)");
    // About the current model's own nuisances: the listed effects' screening
    // fits before this one moved the shared arrays (at a later step the terms
    // were linearised about the last listed effect's nuisances).
    ext_snap_use(r, m);
    int st = dz_screen_terms(x->c, x->train, x->ntrain, &m->p, lib, nlib, rank);
    if (st) return st;
    *nlib_out = nlib;
    for (int i = 0, got = 0; i < nlib && got < EXT_TOP_TERMS; i++) {
        if (rank[i].in_model || !isfinite(rank[i].coef_lin) || listed_alias(r, &rank[i].term)) continue;
        s[*n].k = ext_term_cand(&rank[i]);
        s[*n].rss = rank[i].rss_lin;
        s[*n].p = m->p;
        s[*n].nu_snap = m->nu_snap;
        ext_cand_start(&s[*n].k, &s[*n].p);
        (*n)++;
        got++;
    }
    return TB_OK;
}

// The passing fit with the best AICc (common effective sample size of the
// lowest-RSS fit); of near ties among terms the simplest, and a listed

// --- coefficient laws ---------------------------------------------------------------------

// The range of factor f over the trials idx.
static void factor_range(const dz_campaign *c, const int *idx, int nidx, int f, double *lo, double *hi)
{
    *lo = INFINITY;
    *hi = -INFINITY;
    for (int i = 0; i < nidx; i++) {
        double g = dz_law_g(f, &c->tr[idx[i]].pat);
        *lo = fmin(*lo, g);
        *hi = fmax(*hi, g);
    }
}

// Whether the law keeps its coefficient positive over the trials, and off
// the edge of that range: a coefficient that falls below a thousandth of its
// largest value somewhere sits where a negative one would fail to simulate
// (a drag law on the real trials stopped there, C_D 2e-7 at 30 deg against
// 0.03 at 15 deg: a bound, not a measurement), as a listed effect on the
// edge of its range.
bool ext_law_physical(const ext_run *r, const ext_cand *k, const dz_params *p, char *why, size_t cap)
{
    const dz_campaign *c = r->x->c;
    why[0] = '\0';
    double top = 0;
    for (int i = 0; i < c->n; i++) {
        double v[DZ_LAW_COEFS] = {p->cd, p->kd, p->cl, p->tail_d};
        dz_law_apply(p, &c->tr[i].pat, &v[0], &v[1], &v[2], &v[3]);
        top = fmax(top, v[k->law_coef]);
    }
    for (int i = 0; i < c->n; i++) {
        double v[DZ_LAW_COEFS] = {p->cd, p->kd, p->cl, p->tail_d};
        dz_law_apply(p, &c->tr[i].pat, &v[0], &v[1], &v[2], &v[3]);
        if (!(v[k->law_coef] > 1e-3 * top)) {
            const char *unit;
            double g = dz_law_reader_value(k->law_factor, dz_law_g(k->law_factor, &c->tr[i].pat), &unit);
            snprintf(why, cap, "%s falls to %.3g (of %.3g at most) at %s = %.3g %s (trial %d)", dz_law_coef_name(k->law_coef), v[k->law_coef], top,
                     dz_law_factor_name(k->law_factor), g, unit, c->tr[i].index + 1);
            return false;
        }
    }
    return true;
}

bool ext_step_physical(const ext_run *r, const ext_cand *k, const dz_params *p, char *why, size_t cap)
{
    const dz_phys_context ctx = {.speed_mps = r->x->c->speed_mps, .bias_max_rad = r->x->c->bias_max_rad};
    why[0] = '\0';
    return k->kind == TB_STEP_EFFECT ? dz_effect_physical(k->effect, p, &ctx, why, cap)
           : k->kind == TB_STEP_LAW  ? ext_law_physical(r, k, p, why, cap)
                                     : true;
}

// The base coefficients a law can be on: the fitted ones, or with the body
// held (nb 0) those the identification determines (x->law_held).
static bool law_coef_ok(const dz_ext_ctx *x, int i) { return i < x->nb || (x->nb == 0 && x->law_held[i]); }

// The laws a step can add: on a fitted or determined base coefficient, in a
// factor that varies over the training trials, not half of aoa_drag (the
// listed form of the paper's law, (29)-(30)) and not in the model yet.
static int law_list(const ext_run *r, const ext_model *m, int (*laws)[2])
{
    const dz_ext_ctx *x = r->x;
    int n = 0;
    for (int i = 0; i < DZ_LAW_COEFS; i++)
        for (int f = 0; f < DZ_LAW_FACTORS && law_coef_ok(x, i); f++) {
            double lo, hi;
            factor_range(x->c, x->train, x->ntrain, f, &lo, &hi);
            if (dz_law_is_aoa(i, f) || !(hi - lo > 1e-9 * fmax(1, fabs(hi))) || m->p.law[i][f] != 0) continue;
            if (x->o->one_law >= 0 && x->o->one_law != i * DZ_LAW_FACTORS + f) continue;
            laws[n][0] = i;
            laws[n][1] = f;
            n++;
        }
    if (r->x->o->reverse_order) reverse_items(laws, n, sizeof laws[0]);
    return n;
}

// A linearised slope can overshoot: from it, a coefficient could start
// negative on some trial (a drag of the wrong sign). The start keeps it at
// a tenth of its c0 or more over the trials.
static void clip_law_start(const dz_campaign *c, const dz_params *p, ext_cand *k)
{
    int all[1] = {0};
    double lo = INFINITY, hi = -INFINITY;
    for (int i = 0; i < c->n; i++) {
        all[0] = i;
        double a, b;
        factor_range(c, all, 1, k->law_factor, &a, &b);
        lo = fmin(lo, a);
        hi = fmax(hi, b);
    }
    double c0[TB_BASE_NPARAMS];
    dz_base_values(p, c0);
    const double v = c0[k->law_coef];
    if (!(v > 0) || !(hi > 0)) return;
    // (Every factor is >= 0: only a falling law can turn the coefficient negative, at the largest g.)
    (void)lo;
    if (k->law_c1 < 0 && v + k->law_c1 * hi < 0.1 * v) k->law_c1 = -0.9 * v / hi;
}

tb_status ext_screen_laws(ext_run *r, const ext_model *m, screened *s, int *n, int *nlaw_out, double thr_wo_laws,
                          const char *stage)
{
    const dz_ext_ctx *x = r->x;
    *nlaw_out = 0;
    bool any = false;
    for (int i = 0; i < DZ_LAW_COEFS; i++) any = any || law_coef_ok(x, i);
    const bool held = x->nb == 0; // each law then fits its own c0 too
    if (!x->o->laws || !any || ext_model_np(r, m) + 1 + held > DZ_MAXP) return TB_OK;
    int laws[DZ_LAW_COEFS * DZ_LAW_FACTORS][2];
    const int nl = law_list(r, m, laws);
    if (nl == 0) return TB_OK;
    dz_term_rank rank[DZ_LAW_COEFS * DZ_LAW_FACTORS];
    dz_screen_opts so = dz_screen_opts_default();
    so.fit_tail_depth = x->nb > 3;
    if (held) { // the determined coefficients refitted linearly (a law's fit refits its own)
        so.fit_cd = x->law_held[0];
        so.fit_kd = x->law_held[1];
        so.fit_cl = x->law_held[2];
        so.fit_tail_depth = x->law_held[3];
    }
    dz_screen_info info;
    dz_progress_fit(x->pg, stage, "the coefficient laws (screening)");
    ext_snap_use(r, m); // about the current model's own nuisances (as the terms)
    tb_status st = dz_screen_laws(x->c, x->train, x->ntrain, &m->p, (const int (*)[2])laws, nl, &so, rank, &info);
    if (st) return st;
    *nlaw_out = nl;
    // Bonferroni with the laws counted too; a near miss of that threshold in
    // the linearised nested test is worth the nonlinear fit.
    const double thr = 1 / (1 / thr_wo_laws + nl);
    const int np1 = ext_model_np(r, m) + 1;
    for (int got = 0; got < EXT_TOP_LAWS; got++) {
        int best = -1;
        for (int j = 0; j < nl; j++)
            if (!rank[j].in_model && isfinite(rank[j].coef_lin) && rank[j].gain_lin > 0 && (best < 0 || rank[j].rss_lin < rank[best].rss_lin))
                best = j;
        if (best < 0) break;
        dz_term_rank rk = rank[best];
        rank[best].in_model = true; // (taken)
        double p = dz_nested_p(info.rss_base_lin, rk.rss_lin, (double)info.nobs, m->fr.n_eff, 1, np1, x->ntrain, NULL);
        if (x->o->verbose)
            fprintf(stderr, "discover: %s: law %s~%s linearised: c1 %.4g +- %.2g, p %.3g\n", stage, dz_law_coef_name(laws[best][0]),
                    dz_law_factor_name(laws[best][1]), rk.coef_lin, rk.se_lin, p);
        if (!(p < EXT_NEAR_MISS * thr)) break;
        s[*n].k = ext_law_cand(laws[best][0], laws[best][1], &rk, &m->p, held);
        s[*n].rss = rk.rss_lin;
        s[*n].p = m->p;
        // The fit starts where the linearised one ended: the law's slope and the
        // coefficients' shifts with it (a falling law raises its c0), each
        // coefficient kept positive. With the body held only the law's own
        // coefficient moves.
        for (int i = 0; i < DZ_LAW_COEFS; i++) {
            double *v = law_coef_value(&s[*n].p, i);
            if ((!held || i == laws[best][0]) && *v + rk.dbase[i] > 0.1 * *v) *v += rk.dbase[i];
        }
        clip_law_start(x->c, &s[*n].p, &s[*n].k);
        s[*n].nu_snap = m->nu_snap;
        ext_cand_start(&s[*n].k, &s[*n].p);
        (*n)++;
    }
    return TB_OK;
}
