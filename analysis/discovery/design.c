// The trials to run next (tailbeat design, discover --design): the open
// questions of a discovery, a grid of candidate trials scored for each by
// simulations of the competing fitted models, and a greedy plan.
//
// A candidate trial x under a fitted model m gives a track eta_m(x) (2n
// positions at the campaign's sampling rate) and the sensitivities of that
// track to the nuisances a refit of the trial would fit: the rigid pose
// (closed form) and, for a trial recorded in motion, its starting
// velocities and (when the campaign's phases were fitted) its phase, by
// forward differences. P_m projects on their orthogonal complement. The base
// coefficients, refitted on the union, are linear nuisances with the
// campaign's SEs as prior information P: of a projected difference D with
// projected base sensitivities S a refit leaves D'D - (S'D)'(P + S'S)^-1 S'D.
//   Separating a from b (T-optimal, Atkinson and Fedorov 1975): lambda = the
//   smaller of what a refit of a or of b leaves, over s^2 / r, summed over
//   the planned trials, plus the campaign's |dAICc|; s the residual SD per
//   coordinate and r = n_eff / n the autocorrelation's discount. The
//   statistic is the AICc difference, taken as a noncentral chi-square with
//   1 degree of freedom: power = P(chi2_1(lambda) > 6).
//   Confirming a (Ds-optimal): the information of a's parameters and the
//   base coefficients, (P S)'(P S) r / s^2 per training trial (central
//   differences over one SE) plus the campaign's diag(1 / SE^2); the Wald
//   noncentrality theta' Cov^-1 theta of a's parameters against the
//   Bonferroni quantile at alpha / candidates, times the chance that the
//   held-out trials (the last repetition of each planned setting) reach the
//   held-out gain (normal approximation).
// The plan: settings picked one at a time (each `reps` times), maximising
// the sum over questions of log(1 + lambda) (separations) and -log det Cov
// (confirmations).
#include "tailbeat/design.h"

#include <gsl/gsl_cdf.h>
#include <gsl/gsl_randist.h>
#include <math.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "csv.h"
#include "design_int.h"
#include "effects.h"
#include "json.h"
#include "laws.h"
#include "outfile.h"
#include "parallel.h"
#include "tailbeat/sim.h"
#include "tailbeat/terms.h"
#include "trajfit.h"

#define MAXCAND 400
#define NNU_MAX 7 // pose 3, phase, u0 v0 r0

tb_design_opts tb_design_opts_default(void)
{
    tb_design_opts o;
    memset(&o, 0, sizeof o);
    o.n = 8;
    o.reps = 2;
    o.max_duration_s = 30;
    o.record_from_s = 10;
    for (int k = 0; k < 3; k++) o.lo[k] = o.hi[k] = NAN;
    o.grid[0] = 5;
    o.grid[1] = 3;
    o.grid[2] = 3;
    o.alpha = 0.01;
    o.daicc_indist = 6;
    o.min_gain_pct = 1;
    o.threads = 2;
    return o;
}

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

// --- noncentral chi-square ---------------------------------------------------

// P(X > c) for X noncentral chi-square (df k, noncentrality lambda): the
// Poisson mixture of central chi-squares, summed over the Poisson weights
// within 12 SDs of their mode (the rest is below 1e-30).
double dz_ncchisq_Q(double c, int k, double lambda)
{
    if (!(lambda > 0)) return gsl_cdf_chisq_Q(c, k);
    double mu = lambda / 2, w = 12 * sqrt(mu) + 12;
    int j0 = (int)fmax(0, floor(mu - w)), j1 = (int)ceil(mu + w);
    double p = 0, wsum = 0;
    for (int j = j0; j <= j1; j++) {
        double pj = gsl_ran_poisson_pdf((unsigned)j, mu);
        wsum += pj;
        p += pj * gsl_cdf_chisq_Q(c, k + 2.0 * j);
    }
    return wsum > 0 ? fmin(1, p / wsum) : 1;
}

// --- the competing models ----------------------------------------------------

// A competing model, and for a confirmation the parameters its information
// matrix is over: the effect's (every one, a held one at its "off" value)
// followed by the base coefficients fitted with it (nuisances of the Ds
// criterion, with the campaign's SEs as their prior information).
#define NPAR_MAX (TB_EFFECT_MAX_PARAMS + TB_BASE_NPARAMS)
typedef struct dmodel {
    tb_effect_id e;
    bool is_step;                     // a term or law fitted on the side: its coefficient (fx.term[0].coef, or the law's
                                      // slope fx.law[0].c1) is theta[0]
    bool step_law;                    // (is_step) a law
    tb_robot rb;
    tb_model_opts mo;
    double theta[TB_EFFECT_MAX_PARAMS];
    int np, npar;                     // effect parameters, all parameters
    double val[NPAR_MAX], h[NPAR_MAX], prior[NPAR_MAX]; // value, difference step, prior information 1/SE^2 (0: none)
    int base_idx[NPAR_MAX];           // base parameter index (cd, kd, cl_beta, tail_depth) or -1
} dmodel;

// The model candidate e of d was fitted as: the robot with its base
// coefficients, the variant, the effect at its fitted parameters.
static void model_of(const tb_discovery *d, tb_effect_id e, dmodel *m)
{
    const tb_candidate *ca = &d->cand[e];
    memset(m, 0, sizeof *m);
    m->e = e;
    m->rb = d->model_robot;
    m->mo = d->model;
    m->mo.fx = tb_effects_none();
    m->mo.servo_periodic = m->mo.servo_from_rest = false;
    dz_robot_set_coefs(&m->rb, &m->mo, ca->base[0], ca->base[1], ca->base[2]);
    if (ca->base_se[3] > 0 && ca->base[3] > 0) m->rb.tail_depth_m = ca->base[3];
    m->np = ca->np;
    for (int i = 0; i < ca->np; i++) {
        m->theta[i] = ca->params[i];
        bool free_ = isfinite(ca->params_se[i]) && ca->params_se[i] > 0;
        m->val[i] = ca->params[i];
        m->h[i] = free_ ? ca->params_se[i] : dz_effect_pdesc(e, i)->scale * 0.1;
        m->prior[i] = free_ ? 1 / (ca->params_se[i] * ca->params_se[i]) : 0;
        m->base_idx[i] = -1;
    }
    m->npar = m->np;
    for (int b = 0; b < TB_BASE_NPARAMS; b++)
        if (isfinite(ca->base_se[b]) && ca->base_se[b] > 0) {
            int k = m->npar++;
            m->val[k] = ca->base[b];
            m->h[k] = fmin(ca->base_se[b], 0.05 * fabs(ca->base[b]));
            m->prior[k] = 1 / (ca->base_se[b] * ca->base_se[b]);
            m->base_idx[k] = b;
        }
    tb_effect_set(e, m->theta, &m->mo.fx);
}

// The robot and variant of m with parameter k moved by dv.
static void model_moved(const dmodel *m, int k, double dv, tb_robot *rb, tb_model_opts *mo)
{
    *rb = m->rb;
    *mo = m->mo;
    if (m->base_idx[k] < 0 && m->is_step) {
        if (m->step_law) mo->fx.law[0].c1 += dv;
        else mo->fx.term[0].coef += dv;
        return;
    }
    if (m->base_idx[k] < 0) {
        double th[TB_EFFECT_MAX_PARAMS];
        memcpy(th, m->theta, sizeof th);
        th[k] += dv;
        mo->fx = tb_effects_none();
        tb_effect_set(m->e, th, &mo->fx);
        return;
    }
    int b = m->base_idx[k];
    if (b == 3) {
        rb->tail_depth_m += dv;
        return;
    }
    double v[3];
    dz_robot_coefs(rb, mo, &v[0], &v[1], &v[2]);
    v[b] += dv;
    dz_robot_set_coefs(rb, mo, v[0], v[1], v[2]);
}

// --- candidate trials and their tracks ---------------------------------------

typedef struct cand_trial {
    double bias_deg, amp_deg, freq_hz, record_from_s, duration_s;
} cand_trial;

typedef struct design_ctx {
    const tb_design_opts *o;
    int nmodel;
    dmodel model[TB_DESIGN_MAXQ * 2];
    bool confirm[TB_DESIGN_MAXQ * 2];   // the model's parameter sensitivities are needed
    int nq;
    tb_design_question *q;
    int qa[TB_DESIGN_MAXQ], qb[TB_DESIGN_MAXQ]; // model indices of each question (confirm: b the base model)
    bool fit_phase;                     // a trial recorded in motion has its phase fitted
    double fps, sigma, ratio;
    double ho_n, ho_ss0[TB_DESIGN_MAXQ], ho_ssa[TB_DESIGN_MAXQ]; // the campaign's held-out samples and sums of squares
    int ncand;
    cand_trial cand[MAXCAND];
    // per candidate and question: the information M of a confirmation (npar x npar)
    // separations, each side s (the model that refits: a, b): D^T D, S^T D and S^T S, D the difference of the
    // tracks and S the refitting model's base sensitivities, both with the nuisances projected out (per s^2)
    double dd[MAXCAND][TB_DESIGN_MAXQ][2];
    double sd[MAXCAND][TB_DESIGN_MAXQ][2][TB_BASE_NPARAMS];
    double ss[MAXCAND][TB_DESIGN_MAXQ][2][TB_BASE_NPARAMS * TB_BASE_NPARAMS];
    double info[MAXCAND][TB_DESIGN_MAXQ][NPAR_MAX * NPAR_MAX];
    int nsamp[MAXCAND];
    bool ok[MAXCAND];
    long nsim[TB_PARALLEL_MAX];
} design_ctx;

// Track of x under robot rb and variant mo (xy[2k], xy[2k+1] at recorded
// time k / fps after the recording starts): from rest in the water, or
// recorded after a run-up of record_from_s. dphase (rad) shifts the
// command's phase, duvr (NULL: none) the body velocities where the
// recording starts.
static tb_status track(const tb_robot *rb, const tb_model_opts *mo, const cand_trial *x, double fps, double dphase,
                       const double *duvr, int n, double *xy, long *nsim)
{
    tb_pattern pat = tb_pattern_deg(x->bias_deg, x->amp_deg, x->freq_hz);
    pat.phase_rad = dphase;
    const tb_effects *fx = &mo->fx;
    tb_model mdl;
    tb_status st = tb_model_init(&mdl, rb, &pat, mo);
    if (st) return st;
    double scale = fx->timebase_scale > 0 ? fx->timebase_scale : 1;
    double y[TB_NSTATE_MAX] = {0};
    // At rest in the water: the ground velocity is the current's (heading 0).
    y[3] = fx->current_vx_mps;
    y[4] = fx->current_vy_mps;
    if (mdl.nstate > 6) {
        double cmd[3];
        tb_model_tail_cmd(&mdl, 0, cmd);
        y[6] = cmd[0];
    }
    tb_integrator *it = NULL;
    if ((st = tb_integrator_create(&mdl, 1e-8, 1e-10, &it))) return st;
    double tw = x->record_from_s * scale;
    if (tw > 0) st = tb_integrator_run(it, 0, y, tw, y, 0, NULL, NULL);
    if (st == TB_OK && duvr)
        for (int i = 0; i < 3; i++) y[3 + i] += duvr[i];
    double *ts = malloc((size_t)n * sizeof *ts), *ys = malloc((size_t)n * (size_t)mdl.nstate * sizeof *ys);
    if (!ts || !ys) st = tb_fail(TB_ERR_NOMEM, "design: out of memory");
    for (int k = 0; k < n && st == TB_OK; k++) ts[k] = tw + scale * k / fps;
    if (st == TB_OK) st = tb_integrator_run(it, tw, y, ts[n - 1], y, n, ts, ys);
    for (int k = 0; k < n && st == TB_OK; k++) {
        xy[2 * k] = ys[(size_t)k * (size_t)mdl.nstate];
        xy[2 * k + 1] = ys[(size_t)k * (size_t)mdl.nstate + 1];
    }
    free(ts);
    free(ys);
    tb_integrator_destroy(it);
    (*nsim)++;
    return st;
}

// Orthonormal basis (modified Gram-Schmidt, in place) of the nuisance
// columns of x under m: pose (X, Y, rotation), and for a trial recorded in
// motion its starting velocities and (when the campaign's are fitted) its
// phase. A trial from rest records its command's phase and starts still.
static tb_status nuisance_basis(const design_ctx *c, const dmodel *m, const cand_trial *x, int n, const double *eta,
                                double *q, int *nq, double *scratch, long *nsim)
{
    int k = 0, len = 2 * n;
    for (int i = 0; i < n; i++) {
        q[0 * len + 2 * i] = 1, q[0 * len + 2 * i + 1] = 0;
        q[1 * len + 2 * i] = 0, q[1 * len + 2 * i + 1] = 1;
        q[2 * len + 2 * i] = -eta[2 * i + 1], q[2 * len + 2 * i + 1] = eta[2 * i];
    }
    k = 3;
    tb_status st = TB_OK;
    if (x->record_from_s > 0 && c->fit_phase) {
        const double h = 0.02;
        st = track(&m->rb, &m->mo, x, c->fps, h, NULL, n, scratch, nsim);
        for (int i = 0; i < len && st == TB_OK; i++) q[k * len + i] = (scratch[i] - eta[i]) / h;
        k++;
    }
    if (x->record_from_s > 0) {
        const double h[3] = {2e-3, 2e-3, 2e-2};
        for (int j = 0; j < 3 && st == TB_OK; j++) {
            double d[3] = {0};
            d[j] = h[j];
            st = track(&m->rb, &m->mo, x, c->fps, 0, d, n, scratch, nsim);
            for (int i = 0; i < len && st == TB_OK; i++) q[k * len + i] = (scratch[i] - eta[i]) / h[j];
            k++;
        }
    }
    if (st) return st;
    int r = 0;
    for (int j = 0; j < k; j++) { // modified Gram-Schmidt, dropping dependent columns
        double *v = q + (size_t)j * (size_t)len, nrm0 = 0;
        for (int i = 0; i < len; i++) nrm0 += v[i] * v[i];
        for (int l = 0; l < r; l++) {
            const double *u = q + (size_t)l * (size_t)len;
            double dot = 0;
            for (int i = 0; i < len; i++) dot += u[i] * v[i];
            for (int i = 0; i < len; i++) v[i] -= dot * u[i];
        }
        double nrm = 0;
        for (int i = 0; i < len; i++) nrm += v[i] * v[i];
        if (!(nrm > 1e-12 * nrm0) || nrm == 0) continue;
        nrm = sqrt(nrm);
        double *dst = q + (size_t)r * (size_t)len;
        for (int i = 0; i < len; i++) dst[i] = v[i] / nrm;
        r++;
    }
    *nq = r;
    return TB_OK;
}

// |P v|^2 and P v in place, for the basis q (nq orthonormal columns).
static double project(const double *q, int nq, int len, double *v)
{
    for (int l = 0; l < nq; l++) {
        const double *u = q + (size_t)l * (size_t)len;
        double dot = 0;
        for (int i = 0; i < len; i++) dot += u[i] * v[i];
        for (int i = 0; i < len; i++) v[i] -= dot * u[i];
    }
    double s = 0;
    for (int i = 0; i < len; i++) s += v[i] * v[i];
    return s;
}

// The parameter sensitivities of model m on x (central differences, each
// projected on the complement of the nuisances): npar columns of len.
static tb_status param_sens(const design_ctx *c, const dmodel *m, const cand_trial *x, int n, const double *q, int nq,
                            int from, double *sens, double *tmp, long *nsim)
{
    int len = 2 * n;
    tb_status st = TB_OK;
    for (int j = from; j < m->npar && st == TB_OK; j++) {
        double *s = sens + (size_t)len * (size_t)j;
        for (int sgn = 0; sgn < 2 && st == TB_OK; sgn++) {
            tb_robot rb;
            tb_model_opts mo;
            model_moved(m, j, (sgn ? -1 : 1) * m->h[j], &rb, &mo);
            st = track(&rb, &mo, x, c->fps, 0, NULL, n, tmp + (size_t)len * (size_t)sgn, nsim);
        }
        for (int l = 0; l < len && st == TB_OK; l++) s[l] = (tmp[l] - tmp[len + l]) / (2 * m->h[j]);
        if (st == TB_OK) project(q, nq, len, s);
    }
    return st;
}

// Scores candidate trial k for every question (one job of the parallel loop).
static void score_candidate(void *vctx, int w, int k)
{
    design_ctx *c = vctx;
    const cand_trial *x = &c->cand[k];
    int n = (int)floor(x->duration_s * c->fps + 1e-9) + 1, len = 2 * n;
    size_t per = (size_t)len;
    double *eta = calloc(per * (size_t)c->nmodel, sizeof *eta);
    double *basis = calloc(per * NNU_MAX * (size_t)c->nmodel, sizeof *basis);
    double *sens = calloc(per * NPAR_MAX * (size_t)c->nmodel, sizeof *sens);
    double *tmp = calloc(per * 3, sizeof *tmp);
    int nb[TB_DESIGN_MAXQ * 2] = {0};
    tb_status st = eta && basis && sens && tmp ? TB_OK : TB_ERR_NOMEM;
    const double s2 = c->sigma * c->sigma / c->ratio; // variance per effective residual
    for (int mi = 0; mi < c->nmodel && st == TB_OK; mi++) {
        const dmodel *m = &c->model[mi];
        double *e = eta + per * (size_t)mi, *q = basis + per * NNU_MAX * (size_t)mi;
        st = track(&m->rb, &m->mo, x, c->fps, 0, NULL, n, e, &c->nsim[w]);
        if (st == TB_OK) st = nuisance_basis(c, m, x, n, e, q, &nb[mi], tmp, &c->nsim[w]);
        if (st == TB_OK)
            st = param_sens(c, m, x, n, q, nb[mi], c->confirm[mi] ? 0 : m->np, sens + per * NPAR_MAX * (size_t)mi, tmp,
                            &c->nsim[w]);
    }
    for (int qi = 0; qi < c->nq && st == TB_OK; qi++) {
        int a = c->qa[qi], b = c->qb[qi];
        for (int side = 0; side < 2; side++) { // either model may refit its nuisances and base coefficients
            int mi = side ? b : a;
            const dmodel *m = &c->model[mi];
            const double *S = sens + per * NPAR_MAX * (size_t)mi;
            for (int l = 0; l < len; l++) tmp[l] = eta[per * (size_t)a + (size_t)l] - eta[per * (size_t)b + (size_t)l];
            c->dd[k][qi][side] = project(basis + per * NNU_MAX * (size_t)mi, nb[mi], len, tmp) / s2;
            int nbase = m->npar - m->np;
            for (int i = 0; i < nbase; i++) {
                const double *si = S + per * (size_t)(m->np + i);
                double dot = 0;
                for (int l = 0; l < len; l++) dot += si[l] * tmp[l];
                c->sd[k][qi][side][i] = dot / s2;
                for (int j = 0; j < nbase; j++) {
                    const double *sj = S + per * (size_t)(m->np + j);
                    double d2 = 0;
                    for (int l = 0; l < len; l++) d2 += si[l] * sj[l];
                    c->ss[k][qi][side][i * nbase + j] = d2 / s2;
                }
            }
        }
        if (c->q[qi].kind == TB_DESIGN_CONFIRM) {
            const dmodel *m = &c->model[a];
            double *M = c->info[k][qi];
            const double *S = sens + per * NPAR_MAX * (size_t)a;
            for (int i = 0; i < m->npar; i++)
                for (int j = 0; j < m->npar; j++) {
                    double dot = 0;
                    for (int l = 0; l < len; l++) dot += S[per * (size_t)i + (size_t)l] * S[per * (size_t)j + (size_t)l];
                    M[i * m->npar + j] = dot / s2;
                }
        }
    }
    c->nsamp[k] = n;
    c->ok[k] = st == TB_OK;
    free(eta);
    free(basis);
    free(sens);
    free(tmp);
}

// --- the open questions ------------------------------------------------------

// A candidate the plan can serve: fitted, inside its physical range. One the
// campaign cannot identify (confounded with the nuisances or the base
// coefficients) is open too: the next trials may separate it.
static bool usable(const tb_candidate *ca)
{
    return ca->fitted && ca->physical && ca->np > 0;
}

static int model_index(design_ctx *c, const tb_discovery *d, tb_effect_id e)
{
    for (int i = 0; i < c->nmodel; i++)
        if (c->model[i].e == e && !c->model[i].is_step) return i;
    model_of(d, e, &c->model[c->nmodel]);
    return c->nmodel++;
}

static void add_question(design_ctx *c, tb_plan *p, const tb_discovery *d, tb_design_kind kind, tb_effect_id a,
                         tb_effect_id b, const char *why)
{
    if (p->nq >= TB_DESIGN_MAXQ) return;
    for (int i = 0; i < p->nq; i++) // once each (b vs a is a vs b)
        if (p->q[i].kind == kind && ((p->q[i].a == a && p->q[i].b == b) || (p->q[i].a == b && p->q[i].b == a))) return;
    tb_design_question *q = &p->q[p->nq];
    memset(q, 0, sizeof *q);
    q->kind = kind;
    q->a = a;
    q->b = b;
    snprintf(q->why, sizeof q->why, "%s", why);
    int ia = model_index(c, d, a);
    c->qa[p->nq] = ia;
    if (kind == TB_DESIGN_SEPARATE) {
        snprintf(q->name, sizeof q->name, "%s vs %s", tb_effect_name(a), tb_effect_name(b));
        c->qb[p->nq] = model_index(c, d, b);
        q->df = 1;
        q->threshold = c->o->daicc_indist;
        q->lambda0 = fabs(d->cand[a].aicc - d->cand[b].aicc);
    } else {
        snprintf(q->name, sizeof q->name, "%s", tb_effect_name(a));
        c->confirm[ia] = true;
        c->qb[p->nq] = model_index(c, d, TB_EFFECT_NONE);
        const dmodel *m = &c->model[ia];
        int nfit = 0;
        for (int e = 1; e < TB_EFFECT_COUNT; e++) nfit += d->cand[e].fitted;
        q->df = m->np;
        q->threshold = gsl_cdf_chisq_Qinv(c->o->alpha / (nfit > 0 ? nfit : 1), m->np);
        for (int j = 0; j < m->np; j++) q->lambda0 += m->theta[j] * m->theta[j] * m->prior[j];
        // The held-out gate: the campaign's held-out sums of squares (2-D distances).
        c->ho_ss0[p->nq] = c->ho_n * pow(d->cand[0].heldout_rms_m, 2);
        c->ho_ssa[p->nq] = c->ho_n * pow(d->cand[a].heldout_rms_m, 2);
        q->heldout_pct0 = d->cand[a].reduction_pct;
    }
    if (kind == TB_DESIGN_SEPARATE) q->heldout_pct0 = q->heldout_pct = NAN;
    q->power0 = dz_ncchisq_Q(q->threshold, q->df, q->lambda0);
    p->nq++;
}

static bool significant_usable(const tb_candidate *ca) { return usable(ca) && ca->significant; }

static tb_status competitor(const tb_manifest *man, const tb_discovery *d, const tb_design_opts *o, const char *step,
                            dmodel *m);

// Appends a reason to the plan's not-planned notes ("; " between them),
// while there is room for it.
__attribute__((format(printf, 2, 3))) static void not_planned(tb_plan *p, const char *fmt, ...)
{
    const size_t n = strlen(p->skipped);
    if (n + 200 >= sizeof p->skipped) return;
    if (n) snprintf(p->skipped + n, sizeof p->skipped - n, "; ");
    const size_t m = strlen(p->skipped);
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(p->skipped + m, sizeof p->skipped - m, fmt, ap);
    va_end(ap);
}

// A separation of models ia and ib of c (named a and b) as question p->nq.
static void add_separation(design_ctx *c, tb_plan *p, int ia, int ib, const char *a, const char *b, const char *why)
{
    tb_design_question *q = &p->q[p->nq];
    memset(q, 0, sizeof *q);
    q->kind = TB_DESIGN_SEPARATE;
    q->a = c->model[ia].e;
    q->b = c->model[ib].e;
    snprintf(q->name, sizeof q->name, "%.28s vs %.28s", a, b);
    snprintf(q->why, sizeof q->why, "%s", why);
    q->df = 1;
    q->threshold = c->o->daicc_indist;
    q->heldout_pct0 = q->heldout_pct = NAN;
    c->qa[p->nq] = ia;
    c->qb[p->nq] = ib;
    p->nq++;
}

// A subset that names another cause than the whole set, where either is a
// term or a law (or a listed effect the whole set did not fit): both fitted
// alone on the whole set by name (competitor), then told apart. A step that
// cannot be fitted so is left out of the plan, with the reason.
static tb_status subset_question(design_ctx *c, const tb_manifest *man, const tb_discovery *d, tb_plan *p, const char *whole,
                                 const tb_subset_answer *a, const char *why)
{
    if (p->nq >= TB_DESIGN_MAXQ || c->nmodel + 2 > TB_DESIGN_MAXQ * 2) return TB_OK;
    char name[sizeof p->q[0].name];
    snprintf(name, sizeof name, "%.28s vs %.28s", whole, a->effect);
    for (int i = 0; i < p->nq; i++) // (both halves may name it)
        if (strcmp(p->q[i].name, name) == 0) return TB_OK;
    const int ia = c->nmodel, ib = c->nmodel + 1;
    tb_status st = competitor(man, d, c->o, whole, &c->model[ia]);
    if (st == TB_OK) st = competitor(man, d, c->o, a->effect, &c->model[ib]);
    if (st == TB_OK) {
        c->nmodel += 2;
        add_separation(c, p, ia, ib, whole, a->effect, why);
        return TB_OK;
    }
    if (st == TB_ERR_NOMEM) return st;
    not_planned(p, "%.150s: %.150s", why, tb_last_error());
    tb_clear_error();
    return TB_OK;
}

// What the discovery leaves open (file comment): separations and confirmations.
static tb_status open_questions(design_ctx *c, const tb_manifest *man, const tb_discovery *d, tb_plan *p)
{
    char why[256];
    int named = d->effect;
    if (named) {
        for (int e = 1; e < TB_EFFECT_COUNT; e++)
            if (e != named && d->indist[e] && usable(&d->cand[e])) {
                snprintf(why, sizeof why, "discovery names %s, but %s fits within %.3g of its AICc (indistinguishable)",
                         tb_effect_name((tb_effect_id)named), tb_effect_name((tb_effect_id)e), c->o->daicc_indist);
                add_question(c, p, d, TB_DESIGN_SEPARATE, (tb_effect_id)named, (tb_effect_id)e, why);
            }
    } else {
        int best = 0;
        for (int e = 1; e < TB_EFFECT_COUNT; e++)
            if (significant_usable(&d->cand[e]) && (best == 0 || d->cand[e].aicc < d->cand[best].aicc)) best = e;
        if (best) {
            const tb_candidate *cb = &d->cand[best];
            const char *lead = d->n_subsets > 0 ? d->leading_by_subset[0].effect : "";
            if (cb->improves && cb->identifiable)
                snprintf(why, sizeof why, "%s is significant on the training trials (p %.2g) and cuts the held-out error by "
                         "%.2f %%, but discovery does not name it%s%s%s", tb_effect_name((tb_effect_id)best), cb->p_value,
                         cb->reduction_pct, lead[0] && strcmp(lead, "none") ? " (the leading step is " : "",
                         lead[0] && strcmp(lead, "none") ? lead : "", lead[0] && strcmp(lead, "none") ? ")" : "");
            else
                snprintf(why, sizeof why, "%s is significant on the training trials (p %.2g) but not confirmed held out "
                         "(%.2f %% reduction)%s", tb_effect_name((tb_effect_id)best), cb->p_value, cb->reduction_pct,
                         cb->identifiable ? "" : " and confounded with the other fitted parameters");
            add_question(c, p, d, TB_DESIGN_CONFIRM, (tb_effect_id)best, TB_EFFECT_NONE, why);
            for (int e = 1; e < TB_EFFECT_COUNT; e++)
                if (e != best && significant_usable(&d->cand[e]) && d->cand[e].aicc - cb->aicc < c->o->daicc_indist) {
                    snprintf(why, sizeof why, "%s and %s are both significant, their AICc %.2g apart (within %.3g)",
                             tb_effect_name((tb_effect_id)best), tb_effect_name((tb_effect_id)e),
                             d->cand[e].aicc - cb->aicc, c->o->daicc_indist);
                    add_question(c, p, d, TB_DESIGN_SEPARATE, (tb_effect_id)best, (tb_effect_id)e, why);
                }
        }
    }
    // A subset naming another cause than the whole set (halves that disagree).
    const char *whole = d->n_subsets > 0 ? d->leading_by_subset[0].effect : "";
    for (int s = 1; s < d->n_subsets; s++) {
        const tb_subset_answer *a = &d->leading_by_subset[s];
        if (a->skipped[0] || !a->effect[0] || strcmp(a->effect, whole) == 0 || strcmp(a->effect, "none") == 0) continue;
        tb_effect_id ew, es;
        bool ok = tb_effect_parse(whole, &ew) == TB_OK && tb_effect_parse(a->effect, &es) == TB_OK;
        tb_clear_error();
        snprintf(why, sizeof why, "the whole set names %s, the subset '%.120s' %s", whole, a->subset, a->effect);
        if (ok && ew != TB_EFFECT_NONE && es != TB_EFFECT_NONE && usable(&d->cand[ew]) && usable(&d->cand[es])) {
            add_question(c, p, d, TB_DESIGN_SEPARATE, ew, es, why);
        } else if (!whole[0] || strcmp(whole, "none") == 0) {
            not_planned(p, "the whole set names none, the subset '%.60s' %s: a separation needs a step on each side",
                        a->subset, a->effect);
        } else {
            tb_status st = subset_question(c, man, d, p, whole, a, why);
            if (st) return st;
        }
    }
    return TB_OK;
}

// A competitor given by name: a listed effect as the discovery fitted it,
// or a term (EQ:TERM) or a coefficient law (COEF~FACTOR) fitted alone on
// the base model by a side discovery of the whole set (that step the only
// candidate, every test passed).
static tb_status competitor(const tb_manifest *man, const tb_discovery *d, const tb_design_opts *o, const char *step,
                            dmodel *m)
{
    tb_effect_id e;
    if (tb_effect_parse(step, &e) == TB_OK) {
        if (!d->cand[e].fitted || d->cand[e].np == 0)
            return tb_fail(TB_ERR_INPUT, "design: %s was not fitted by the discovery", step);
        model_of(d, e, m);
        return TB_OK;
    }
    tb_clear_error();
    tb_discover_opts so = o->fit ? *o->fit : tb_discover_opts_default();
    so.effects_mask = 1u; // the base model only: the step alone
    int lc, lf;
    const bool law = dz_law_parse(step, &lc, &lf) == TB_OK;
    tb_clear_error();
    if (law) {
        so.one_law = lc * TB_LAW_NFACTOR + lf;
    } else if (tb_term_library_spec(step, so.terms, TB_DISCOVER_MAX_TERMS, &so.nterms) || so.nterms != 1) {
        return tb_fail(TB_ERR_INPUT, "design: competitor '%s' is neither a listed effect, one EQ:TERM nor a law COEF~FACTOR",
                       step);
    }
    so.alpha = 0.999999;
    so.min_gain_pct = -1e300;
    so.vif_max = 1e300; // fitted whatever the campaign says of it: the plan is to tell it apart
    so.max_steps = 1;
    so.laws = law; // a term alone: no law may take its step; a law alone: that one only (one_law)
    so.per_pattern = false;
    so.stability = false;
    so.n_check_subsets = 0;
    so.probe[0] = so.plot_dir[0] = '\0';
    so.progress = so.verbose = false;
    tb_discovery sd;
    tb_status st = tb_discover(man, &so, &sd);
    if (st) return st;
    if (sd.n_steps < 1 || sd.steps[0].kind != (law ? TB_STEP_LAW : TB_STEP_TERM) ||
        (law ? sd.model.fx.nlaws != 1 || sd.model.fx.nterms != 0 : sd.model.fx.nterms != 1)) {
        st = law ? tb_fail(TB_ERR_INPUT, "design: the law %s could not be fitted on the whole set (%s); a law is offered on a "
                                         "fitted base coefficient in a factor that varies over the trials, and C_D in bias^2 "
                                         "and K_D in |bias| are aoa_drag", step, sd.extension_note)
                 : tb_fail(TB_ERR_SOLVER, "design: %s could not be fitted on the whole set (%s)", step, sd.extension_note);
        tb_discovery_free(&sd);
        return st;
    }
    memset(m, 0, sizeof *m);
    m->e = TB_EFFECT_NONE;
    m->is_step = true;
    m->step_law = law;
    m->rb = sd.model_robot;
    m->mo = sd.model;
    m->np = 1;
    m->theta[0] = m->val[0] = sd.steps[0].params[0];
    double se = sd.steps[0].params_se[0];
    m->h[0] = isfinite(se) && se > 0 ? se : 0.01 * fabs(m->theta[0]) + 1e-12;
    m->prior[0] = isfinite(se) && se > 0 ? 1 / (se * se) : 0;
    m->base_idx[0] = -1;
    m->npar = 1;
    double v[TB_BASE_NPARAMS];
    dz_robot_coefs(&m->rb, &m->mo, &v[0], &v[1], &v[2]);
    v[3] = m->rb.tail_depth_m;
    for (int b = 0; b < TB_BASE_NPARAMS; b++) { // the base model's SEs stand for the step's (not reported)
        double bse = sd.cand[0].base_se[b];
        if (!(isfinite(bse) && bse > 0)) continue;
        int k = m->npar++;
        m->val[k] = v[b];
        m->h[k] = fmin(bse, 0.05 * fabs(v[b]));
        m->prior[k] = 1 / (bse * bse);
        m->base_idx[k] = b;
    }
    tb_discovery_free(&sd);
    return TB_OK;
}

// The competitors o->compete: the first against each of the others.
static tb_status compete_questions(design_ctx *c, const tb_manifest *man, const tb_discovery *d, tb_plan *p)
{
    const tb_design_opts *o = c->o;
    if (o->ncompete < 2 || o->ncompete > TB_DESIGN_MAXQ)
        return tb_fail(TB_ERR_INPUT, "design: 2 to %d competitors, got %d", TB_DESIGN_MAXQ, o->ncompete);
    for (int i = 0; i < o->ncompete; i++) {
        tb_status st = competitor(man, d, o, o->compete[i], &c->model[c->nmodel]);
        if (st) return st;
        c->nmodel++;
    }
    for (int i = 1; i < o->ncompete && p->nq < TB_DESIGN_MAXQ; i++) {
        char why[256];
        snprintf(why, sizeof why, "asked: tell %.100s from %.100s", o->compete[0], o->compete[i]);
        add_separation(c, p, 0, i, o->compete[0], o->compete[i], why);
    }
    return TB_OK;
}

// --- the candidate grid ------------------------------------------------------

static void grid_values(double lo, double hi, int n, double *v, int *nv)
{
    *nv = 0;
    if (!(hi > lo) || n < 2) {
        v[(*nv)++] = lo;
        return;
    }
    for (int i = 0; i < n; i++) v[(*nv)++] = lo + (hi - lo) * i / (n - 1);
}

static tb_status make_grid(design_ctx *c, const tb_manifest *man)
{
    const tb_design_opts *o = c->o;
    double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (size_t i = 0; i < man->n; i++) {
        const double v[3] = {man->trials[i].bias_deg, man->trials[i].amp_deg, man->trials[i].freq_hz};
        for (int k = 0; k < 3; k++) lo[k] = fmin(lo[k], v[k]), hi[k] = fmax(hi[k], v[k]);
    }
    for (int k = 0; k < 3; k++) {
        if (isfinite(o->lo[k])) lo[k] = o->lo[k];
        if (isfinite(o->hi[k])) hi[k] = o->hi[k];
        if (!(lo[k] <= hi[k])) return tb_fail(TB_ERR_INPUT, "design: empty range %g:%g", lo[k], hi[k]);
    }
    double g[3][16];
    int ng[3];
    for (int k = 0; k < 3; k++) grid_values(lo[k], hi[k], o->grid[k] > 16 ? 16 : o->grid[k], g[k], &ng[k]);
    int total = 2 * ng[0] * ng[1] * ng[2];
    if (total > MAXCAND)
        return tb_fail(TB_ERR_INPUT, "design: the grid holds %d candidate trials (%d x %d x %d patterns, from rest and "
                       "in motion), at most %d: use fewer grid points", total, ng[0], ng[1], ng[2], MAXCAND);
    c->ncand = 0;
    for (int s = 0; s < 2; s++)
        for (int ib = 0; ib < ng[0]; ib++)
            for (int ia = 0; ia < ng[1]; ia++)
                for (int jf = 0; jf < ng[2]; jf++) {
                    tb_pattern pat = tb_pattern_deg(g[0][ib], g[1][ia], g[2][jf]);
                    if (tb_pattern_validate(&pat)) {
                        tb_clear_error();
                        continue;
                    }
                    cand_trial *x = &c->cand[c->ncand++];
                    x->bias_deg = g[0][ib];
                    x->amp_deg = g[1][ia];
                    x->freq_hz = g[2][jf];
                    x->record_from_s = s ? o->record_from_s : 0;
                    x->duration_s = o->max_duration_s;
                }
    if (c->ncand == 0) return tb_fail(TB_ERR_INPUT, "design: no valid pattern in the range");
    return TB_OK;
}

// --- the greedy plan ---------------------------------------------------------

// Cholesky factor of the n x n matrix A (lower, in place); false when not
// positive definite.
static bool cholesky(double *A, int n)
{
    for (int j = 0; j < n; j++) {
        double d = A[j * n + j];
        for (int k = 0; k < j; k++) d -= A[j * n + k] * A[j * n + k];
        if (!(d > 0)) return false;
        A[j * n + j] = sqrt(d);
        for (int i = j + 1; i < n; i++) {
            double v = A[i * n + j];
            for (int k = 0; k < j; k++) v -= A[i * n + k] * A[j * n + k];
            A[i * n + j] = v / A[j * n + j];
        }
    }
    return true;
}

// The covariance block of the effect's np parameters in (M + ridge)^-1
// (npar x npar information M): cov (np x np). False when singular.
static bool effect_cov(const double *M, int npar, int np, double *cov)
{
    double A[NPAR_MAX * NPAR_MAX], dmax = 0;
    memcpy(A, M, sizeof(double) * (size_t)(npar * npar));
    for (int i = 0; i < npar; i++) dmax = fmax(dmax, A[i * npar + i]);
    for (int i = 0; i < npar; i++) A[i * npar + i] += 1e-10 * dmax + 1e-300; // a parameter nothing informs yet
    if (!cholesky(A, npar)) return false;
    for (int col = 0; col < np; col++) { // solve A x = e_col, keep x[0..np)
        double x[NPAR_MAX] = {0};
        x[col] = 1;
        for (int i = 0; i < npar; i++) {
            for (int k = 0; k < i; k++) x[i] -= A[i * npar + k] * x[k];
            x[i] /= A[i * npar + i];
        }
        for (int i = npar - 1; i >= 0; i--) {
            for (int k = i + 1; k < npar; k++) x[i] -= A[k * npar + i] * x[k];
            x[i] /= A[i * npar + i];
        }
        for (int i = 0; i < np; i++) cov[i * np + col] = x[i];
    }
    return true;
}

typedef struct qstate {
    double lam0;                        // separate: the campaign's noncentrality
    double dd[2], sd[2][TB_BASE_NPARAMS], ss[2][TB_BASE_NPARAMS * TB_BASE_NPARAMS]; // separate: sums over trials
    double M[NPAR_MAX * NPAR_MAX];      // confirm: accumulated information
    double ho_ss0, ho_ssa;              // confirm: held-out sums of squares, base and the effect
} qstate;

// What a refit leaves of a difference: D^T D - (S^T D)^T (P + S^T S)^-1 S^T D
// with the prior information P of the nb base coefficients.
static double base_absorbed(double dd, const double *sd, const double *ss, const dmodel *m)
{
    int nb = m->npar - m->np;
    if (nb == 0) return dd;
    double A[TB_BASE_NPARAMS * TB_BASE_NPARAMS], x[TB_BASE_NPARAMS];
    memcpy(A, ss, sizeof(double) * (size_t)(nb * nb));
    for (int i = 0; i < nb; i++) A[i * nb + i] += m->prior[m->np + i];
    if (!cholesky(A, nb)) return dd;
    for (int i = 0; i < nb; i++) {
        x[i] = sd[i];
        for (int k = 0; k < i; k++) x[i] -= A[i * nb + k] * x[k];
        x[i] /= A[i * nb + i];
    }
    double q = 0;
    for (int i = 0; i < nb; i++) q += x[i] * x[i];
    return fmax(0, dd - q);
}

static double separation(const design_ctx *c, int qi, const qstate *s)
{
    double a = base_absorbed(s->dd[0], s->sd[0], s->ss[0], &c->model[c->qa[qi]]);
    double b = base_absorbed(s->dd[1], s->sd[1], s->ss[1], &c->model[c->qb[qi]]);
    return s->lam0 + fmin(a, b);
}

// The Wald noncentrality theta^T cov^-1 theta of the effect's parameters and
// the Ds criterion -log det cov.
static void confirm_stats(const dmodel *m, const qstate *s, double *lambda, double *ds)
{
    double cov[TB_EFFECT_MAX_PARAMS * TB_EFFECT_MAX_PARAMS];
    *lambda = 0;
    *ds = -1e300;
    if (m->np == 0 || !effect_cov(s->M, m->npar, m->np, cov)) return;
    if (m->np == 1) {
        *lambda = m->theta[0] * m->theta[0] / cov[0];
        *ds = -log(cov[0]);
        return;
    }
    double det = cov[0] * cov[3] - cov[1] * cov[2];
    if (!(det > 0)) return;
    double i00 = cov[3] / det, i11 = cov[0] / det, i01 = -cov[1] / det;
    *lambda = i00 * m->theta[0] * m->theta[0] + 2 * i01 * m->theta[0] * m->theta[1] + i11 * m->theta[1] * m->theta[1];
    *ds = -log(det);
}

static double q_value(const design_ctx *c, int qi, const qstate *s)
{
    if (c->q[qi].kind == TB_DESIGN_SEPARATE) return log1p(separation(c, qi, s));
    double l, ds;
    confirm_stats(&c->model[c->qa[qi]], s, &l, &ds);
    return ds;
}

static double q_lambda(const design_ctx *c, int qi, const qstate *s)
{
    if (c->q[qi].kind == TB_DESIGN_SEPARATE) return separation(c, qi, s);
    double l, ds;
    confirm_stats(&c->model[c->qa[qi]], s, &l, &ds);
    return l;
}

// Adds `times` copies of candidate k, of which `heldout` are held out.
static void q_add(const design_ctx *c, int qi, int k, double times, double heldout, qstate *s)
{
    int nb2 = TB_BASE_NPARAMS * TB_BASE_NPARAMS;
    for (int side = 0; side < 2; side++) {
        s->dd[side] += times * c->dd[k][qi][side];
        for (int i = 0; i < TB_BASE_NPARAMS; i++) s->sd[side][i] += times * c->sd[k][qi][side][i];
        for (int i = 0; i < nb2; i++) s->ss[side][i] += times * c->ss[k][qi][side][i];
    }
    if (c->q[qi].kind == TB_DESIGN_SEPARATE) return;
    int np2 = c->model[c->qa[qi]].npar * c->model[c->qa[qi]].npar;
    for (int i = 0; i < np2; i++) s->M[i] += (times - heldout) * c->info[k][qi][i];
    // A held-out trial: 2-D noise 2 s^2 per sample under the right model, plus under the base model the
    // effect's signal that the base's coefficients (held at their campaign's values, within their SEs) leave.
    const double s2 = c->sigma * c->sigma / c->ratio;
    double sig = s2 * base_absorbed(c->dd[k][qi][1], c->sd[k][qi][1], c->ss[k][qi][1], &c->model[c->qb[qi]]);
    double noise = heldout * 2 * c->sigma * c->sigma * c->nsamp[k];
    s->ho_ssa += noise;
    s->ho_ss0 += noise + heldout * sig;
}

static double heldout_pct(const qstate *s)
{
    return s->ho_ss0 > 0 ? 100 * (1 - sqrt(s->ho_ssa / s->ho_ss0)) : NAN;
}

// The power of question qi in state s. A confirmation must pass the F test
// and the held-out gate: the held-out sum of squares the effect removes, S,
// must reach the share of the base model's that a reduction of min_gain_pct
// takes; S is estimated with the SD of its noise cross term, 2 s sqrt(S / r)
// (normal approximation).
static double q_power(const design_ctx *c, int qi, const qstate *s)
{
    const tb_design_question *q = &c->q[qi];
    double lambda = q_lambda(c, qi, s), p = dz_ncchisq_Q(q->threshold, q->df, lambda);
    if (q->kind == TB_DESIGN_SEPARATE) return p;
    double S = s->ho_ss0 - s->ho_ssa, g = c->o->min_gain_pct / 100;
    double need = (1 - (1 - g) * (1 - g)) * s->ho_ss0;
    double sd = 2 * c->sigma * sqrt(fmax(S, 0) / c->ratio) + 1e-30;
    return p * gsl_cdf_ugaussian_P((S - need) / sd);
}

static void plan_greedy(design_ctx *c, tb_plan *p)
{
    qstate st[TB_DESIGN_MAXQ];
    memset(st, 0, sizeof st);
    for (int qi = 0; qi < c->nq; qi++) {
        if (c->q[qi].kind == TB_DESIGN_SEPARATE) st[qi].lam0 = c->q[qi].lambda0;
        else {
            const dmodel *m = &c->model[c->qa[qi]];
            for (int j = 0; j < m->npar; j++) st[qi].M[j * m->npar + j] = m->prior[j];
            st[qi].ho_ss0 = c->ho_ss0[qi];
            st[qi].ho_ssa = c->ho_ssa[qi];
        }
        c->q[qi].power0 = q_power(c, qi, &st[qi]);
    }
    bool used[MAXCAND] = {false};
    int nset = 0;
    while (p->n < c->o->n && p->n < TB_DESIGN_MAXN) {
        int reps = c->o->reps < c->o->n - p->n ? c->o->reps : c->o->n - p->n;
        int best = -1, best_q = 0;
        double best_gain = -INFINITY;
        for (int k = 0; k < c->ncand; k++) {
            if (!c->ok[k] || used[k]) continue;
            double gain = 0, top = -INFINITY;
            int topq = 0;
            for (int qi = 0; qi < c->nq; qi++) {
                qstate s = st[qi];
                double v0 = q_value(c, qi, &s);
                q_add(c, qi, k, reps, reps > 1 ? 1 : 0, &s);
                double dv = q_value(c, qi, &s) - v0;
                gain += dv;
                if (dv > top) top = dv, topq = qi;
            }
            if (gain > best_gain) best_gain = gain, best = k, best_q = topq;
        }
        if (best < 0) break;
        used[best] = true;
        nset++;
        for (int r = 0; r < reps; r++) {
            tb_planned_trial *t = &p->trial[p->n];
            memset(t, 0, sizeof *t);
            const cand_trial *x = &c->cand[best];
            snprintf(t->id, sizeof t->id, "n%d_r%d", nset, r + 1);
            snprintf(t->group, sizeof t->group, "n%d", nset);
            t->bias_deg = x->bias_deg;
            t->amp_deg = x->amp_deg;
            t->freq_hz = x->freq_hz;
            t->record_from_s = x->record_from_s;
            t->duration_s = x->duration_s;
            const tb_design_question *q = &c->q[best_q];
            snprintf(t->reason, sizeof t->reason, "%s %s%s", q->kind == TB_DESIGN_SEPARATE ? "separates" : "confirms",
                     q->name, x->record_from_s > 0 ? " (recorded in motion)" : " (from rest)");
            // The last repetition of a setting with two or more is the one hold-out by repetition holds out.
            bool held = reps > 1 && r == reps - 1;
            for (int qi = 0; qi < c->nq; qi++) {
                q_add(c, qi, best, 1, held, &st[qi]);
                qstate alone;
                memset(&alone, 0, sizeof alone);
                if (c->q[qi].kind == TB_DESIGN_CONFIRM) { // the prior of the base coefficients, none on the effect
                    const dmodel *m = &c->model[c->qa[qi]];
                    for (int j = m->np; j < m->npar; j++) alone.M[j * m->npar + j] = m->prior[j];
                }
                q_add(c, qi, best, 1, 0, &alone);
                t->q_alone[qi] = q_lambda(c, qi, &alone);
                t->q_power[qi] = q_power(c, qi, &st[qi]);
            }
            t->power = t->q_power[best_q];
            p->n++;
        }
    }
    for (int qi = 0; qi < c->nq; qi++) {
        c->q[qi].lambda = q_lambda(c, qi, &st[qi]);
        c->q[qi].power = q_power(c, qi, &st[qi]);
        if (c->q[qi].kind == TB_DESIGN_CONFIRM) c->q[qi].heldout_pct = heldout_pct(&st[qi]);
    }
}

// --- the entry point ---------------------------------------------------------

static tb_status check_opts(const tb_design_opts *o)
{
    if (o->n < 1 || o->n > TB_DESIGN_MAXN) return tb_fail(TB_ERR_INPUT, "design: trials to plan must be in [1, %d], got %d", TB_DESIGN_MAXN, o->n);
    if (o->reps < 1 || o->reps > 10) return tb_fail(TB_ERR_INPUT, "design: repetitions must be in [1, 10], got %d", o->reps);
    if (!(o->max_duration_s >= 2 && o->max_duration_s <= 600))
        return tb_fail(TB_ERR_INPUT, "design: the maximum duration must be in [2, 600] s, got %g", o->max_duration_s);
    if (!(o->record_from_s > 0 && o->record_from_s <= 600))
        return tb_fail(TB_ERR_INPUT, "design: the run-up of a trial recorded in motion must be in (0, 600] s, got %g", o->record_from_s);
    for (int k = 0; k < 3; k++)
        if (o->grid[k] < 1) return tb_fail(TB_ERR_INPUT, "design: grid points must be >= 1");
    return TB_OK;
}

// Sampling rate, residual SD and the autocorrelation's discount.
static void noise_model(design_ctx *c, const tb_discovery *d)
{
    double ns = 0, dur = 0;
    for (int i = 0; i < d->n_trials; i++)
        if (d->trials && d->trials[i].duration_s > 0) ns += (double)d->trials[i].n, dur += d->trials[i].duration_s;
    c->fps = dur > 0 && ns > 0 ? ns / dur : 30;
    if (c->fps > 120) c->fps = 120; // finer sampling adds correlated samples, not information
    int best = 0;
    for (int e = 1; e < TB_EFFECT_COUNT; e++)
        if (d->cand[e].fitted && d->cand[e].rss_m2 < d->cand[best].rss_m2) best = e;
    c->sigma = d->n_obs > 0 && d->cand[best].rss_m2 > 0 ? sqrt(d->cand[best].rss_m2 / (double)d->n_obs) : d->noise_m;
    if (!(c->sigma > 0)) c->sigma = 1e-3;
    c->ratio = d->n_obs > 0 && d->n_eff_common > 0 ? fmin(1, d->n_eff_common / (double)d->n_obs) : 1;
    c->fit_phase = false;
    c->ho_n = 0;
    for (int i = 0; i < d->n_trials && d->trials; i++) {
        c->fit_phase |= d->trials[i].phase_fitted;
        if (d->trials[i].heldout) c->ho_n += (double)d->trials[i].n;
    }
}

tb_status tb_design_plan(const tb_manifest *man, const tb_discovery *d, const tb_design_opts *opts, tb_plan *out)
{
    double t0 = now_s();
    const tb_design_opts def = tb_design_opts_default();
    const tb_design_opts *o = opts ? opts : &def;
    memset(out, 0, sizeof *out);
    tb_status st = check_opts(o);
    if (st) return st;
    if (!man || man->n == 0 || !d) return tb_fail(TB_ERR_INPUT, "design: no trials to plan from");
    design_ctx *c = calloc(1, sizeof *c);
    if (!c) return tb_fail(TB_ERR_NOMEM, "design: out of memory");
    c->o = o;
    c->q = out->q;
    noise_model(c, d);
    out->noise_m = c->sigma;
    out->eff_ratio = c->ratio;
    out->fps = c->fps;
    snprintf(out->method, sizeof out->method,
             "tracks of the competing fitted models, nuisances (pose; a trial recorded in motion its starting velocities%s) "
             "projected out; noise %.3g mm per coordinate, %.3g effective residuals per residual; power from the "
             "noncentral chi-square (Poisson mixture of GSL's central ones): separation P(chi2_1(lambda) > %.3g, the AICc "
             "margin), confirmation P(chi2_df(lambda) > the Bonferroni quantile at alpha %.3g) times the chance of a "
             "held-out reduction of %.3g %% (normal approximation)",
             c->fit_phase ? " and phase" : "", 1e3 * c->sigma, c->ratio, o->daicc_indist, o->alpha, o->min_gain_pct);
    if (o->ncompete > 0) st = compete_questions(c, man, d, out);
    else st = open_questions(c, man, d, out);
    if (st) {
        free(c);
        return st;
    }
    c->nq = out->nq;
    if (out->nq == 0) {
        if (d->effect)
            snprintf(out->message, sizeof out->message, "nothing open: discovery names %s and no candidate is "
                     "indistinguishable from it; more trials would only narrow its SEs", tb_effect_name(d->effect));
        else
            snprintf(out->message, sizeof out->message, "nothing open: no candidate effect is significant, so no trial "
                     "is needed to separate or confirm one");
        out->elapsed_s = now_s() - t0;
        free(c);
        return TB_OK;
    }
    st = make_grid(c, man);
    if (st == TB_OK) {
        tb_parallel_for(c->ncand, o->threads, score_candidate, c);
        int nok = 0;
        for (int k = 0; k < c->ncand; k++) nok += c->ok[k];
        if (nok == 0) st = tb_fail(TB_ERR_SOLVER, "design: no candidate trial could be simulated");
    }
    if (st == TB_OK) {
        out->candidates = c->ncand;
        plan_greedy(c, out);
        int len = 0;
        for (int qi = 0; qi < out->nq; qi++)
            len += snprintf(out->message + len, sizeof out->message - (size_t)len, "%s%s", qi ? "; " : "open: ",
                            out->q[qi].why), len = len < (int)sizeof out->message ? len : (int)sizeof out->message - 1;
        for (int w = 0; w < TB_PARALLEL_MAX; w++) out->simulations += c->nsim[w];
    }
    out->elapsed_s = now_s() - t0;
    free(c);
    return st;
}

// --- output ------------------------------------------------------------------

tb_status tb_plan_write_csv(const char *path, const tb_plan *p)
{
    tb_outfile f;
    tb_status st = tb_out_open(&f, path);
    if (st) return st;
    fprintf(f.f, "# planned: true (tailbeat design; %s)\n", p->n ? "trials to run next" : p->message);
    for (int qi = 0; qi < p->nq; qi++)
        fprintf(f.f, "# question_%d: %s: power %.3g with the plan (%.3g without)\n", qi + 1, p->q[qi].name, p->q[qi].power,
                p->q[qi].power0);
    fprintf(f.f, "trial,bias_deg,amp_deg,freq_hz,record_from_s,duration_s,group,reason,power\n");
    for (int i = 0; i < p->n; i++) {
        const tb_planned_trial *t = &p->trial[i];
        char reason[sizeof t->reason];
        snprintf(reason, sizeof reason, "%s", t->reason);
        for (char *ch = reason; *ch; ch++)
            if (*ch == ',' || *ch == '\n') *ch = ';'; // one CSV field
        fprintf(f.f, "%s,%g,%g,%g,%g,%g,%s,%s,%.4f\n", t->id, t->bias_deg, t->amp_deg, t->freq_hz, t->record_from_s,
                t->duration_s, t->group, reason, t->power);
    }
    return tb_out_commit(&f);
}

void tb_plan_write_text(FILE *f, const tb_plan *p)
{
    fprintf(f, "Trials to run next: %s\n", p->message);
    if (p->skipped[0]) fprintf(f, "  not planned for: %s\n", p->skipped);
    if (p->nq == 0) return;
    for (int qi = 0; qi < p->nq; qi++) {
        const tb_design_question *q = &p->q[qi];
        fprintf(f, "  question %d, %s %s: power %.2f now, %.2f with the %d planned trials", qi + 1,
                q->kind == TB_DESIGN_SEPARATE ? "separate" : "confirm", q->name, q->power0, q->power, p->n);
        if (q->kind == TB_DESIGN_CONFIRM)
            fprintf(f, "; held-out reduction %.2f %% now, %.1f %% predicted with the plan", q->heldout_pct0, q->heldout_pct);
        fprintf(f, "\n");
    }
    for (int i = 0; i < p->n; i++) {
        const tb_planned_trial *t = &p->trial[i];
        fprintf(f, "  %-7s bias %5.1f deg, amp %4.1f deg, %.2f Hz, %s, %g s: %s; power", t->id, t->bias_deg,
                t->amp_deg, t->freq_hz, t->record_from_s > 0 ? "recorded in motion" : "from rest", t->duration_s, t->reason);
        for (int qi = 0; qi < p->nq; qi++) fprintf(f, "%s %s %.2f", qi ? "," : "", p->q[qi].name, t->q_power[qi]);
        fprintf(f, "\n");
    }
    fprintf(f, "  (%s; %d candidate trials, %ld simulations, %.1f s)\n", p->method, p->candidates, p->simulations,
            p->elapsed_s);
}

void dz_design_json(tb_json *j, const char *key, const tb_plan *p)
{
    tb_json_obj(j, key);
    tb_json_str(j, "message", p->message);
    if (p->skipped[0]) tb_json_str(j, "not_planned", p->skipped);
    tb_json_arr(j, "questions");
    for (int qi = 0; qi < p->nq; qi++) {
        const tb_design_question *q = &p->q[qi];
        tb_json_obj(j, NULL);
        tb_json_str(j, "kind", q->kind == TB_DESIGN_SEPARATE ? "separate" : "confirm");
        tb_json_str(j, "name", q->name);
        tb_json_str(j, "why", q->why);
        tb_json_int(j, "df", q->df);
        tb_json_num(j, "threshold", q->threshold);
        tb_json_num(j, "lambda_now", q->lambda0);
        tb_json_num(j, "lambda_planned", q->lambda);
        tb_json_num(j, "power_now", q->power0);
        tb_json_num(j, "power_planned", q->power);
        if (q->kind == TB_DESIGN_CONFIRM) {
            tb_json_num(j, "heldout_reduction_pct_now", q->heldout_pct0);
            tb_json_num(j, "heldout_reduction_pct_planned", q->heldout_pct);
        }
        tb_json_end(j, '}');
    }
    tb_json_end(j, ']');
    tb_json_arr(j, "trials");
    for (int i = 0; i < p->n; i++) {
        const tb_planned_trial *t = &p->trial[i];
        tb_json_obj(j, NULL);
        tb_json_str(j, "trial", t->id);
        tb_json_num(j, "bias_deg", t->bias_deg);
        tb_json_num(j, "amp_deg", t->amp_deg);
        tb_json_num(j, "freq_hz", t->freq_hz);
        tb_json_num(j, "record_from_s", t->record_from_s);
        tb_json_num(j, "duration_s", t->duration_s);
        tb_json_str(j, "group", t->group);
        tb_json_str(j, "reason", t->reason);
        tb_json_num(j, "power", t->power);
        tb_json_obj(j, "power_by_question");
        for (int qi = 0; qi < p->nq; qi++) tb_json_num(j, p->q[qi].name, t->q_power[qi]);
        tb_json_end(j, '}');
        tb_json_obj(j, "lambda_alone");
        for (int qi = 0; qi < p->nq; qi++) tb_json_num(j, p->q[qi].name, t->q_alone[qi]);
        tb_json_end(j, '}');
        tb_json_end(j, '}');
    }
    tb_json_end(j, ']');
    tb_json_num(j, "noise_m", p->noise_m);
    tb_json_num(j, "effective_ratio", p->eff_ratio);
    tb_json_int(j, "candidates", p->candidates);
    tb_json_int(j, "simulations", p->simulations);
    tb_json_num(j, "elapsed_s", p->elapsed_s);
    tb_json_str(j, "method", p->method);
    tb_json_end(j, '}');
}

void tb_plan_write_json(FILE *f, const tb_plan *p)
{
    tb_json j;
    tb_json_init(&j, f, true);
    dz_design_json(&j, NULL, p);
    tb_json_finish(&j);
}

// --- reading a plan ----------------------------------------------------------

tb_status tb_plan_read(const char *path, tb_planned_trial **rows, int *n)
{
    *rows = NULL;
    *n = 0;
    tb_csv c;
    tb_status st = tb_csv_open(&c, path);
    if (st) return st;
    static const char *req[6] = {"trial", "bias_deg", "amp_deg", "freq_hz", "record_from_s", "duration_s"};
    int col[6], cg = tb_csv_col(&c, "group"), cr = tb_csv_col(&c, "reason"), cp = tb_csv_col(&c, "power");
    for (int k = 0; k < 6 && st == TB_OK; k++)
        if ((col[k] = tb_csv_col(&c, req[k])) < 0)
            st = tb_fail(TB_ERR_INPUT, "%s:%d: required column '%s' missing (a Planned trials CSV has trial, bias_deg, "
                         "amp_deg, freq_hz, record_from_s, duration_s)", path, c.line, req[k]);
    int cap = 0;
    tb_planned_trial *r = NULL;
    for (bool eof = false; st == TB_OK;) {
        if ((st = tb_csv_next(&c, &eof)) || eof) break;
        if (*n == cap) {
            cap = cap ? 2 * cap : 16;
            tb_planned_trial *nr = realloc(r, (size_t)cap * sizeof *nr);
            if (!nr) {
                st = tb_fail(TB_ERR_NOMEM, "%s: out of memory", path);
                break;
            }
            r = nr;
        }
        tb_planned_trial *t = &r[*n];
        memset(t, 0, sizeof *t);
        t->line = c.line;
        const char *id = tb_csv_str(&c, col[0]);
        if (!id[0] || strlen(id) >= sizeof t->id) {
            st = tb_fail(TB_ERR_INPUT, "%s:%d: trial id must be 1-%zu characters", path, c.line, sizeof t->id - 1);
            break;
        }
        snprintf(t->id, sizeof t->id, "%s", id);
        for (int i = 0; i < *n; i++)
            if (strcmp(r[i].id, t->id) == 0) st = tb_fail(TB_ERR_INPUT, "%s:%d: trial '%s' repeats line %d", path, c.line, t->id, r[i].line);
        double *dst[5] = {&t->bias_deg, &t->amp_deg, &t->freq_hz, &t->record_from_s, &t->duration_s};
        for (int k = 1; k < 6 && st == TB_OK; k++) {
            st = tb_csv_num(&c, col[k], false, dst[k - 1]);
            if (st == TB_OK && !isfinite(*dst[k - 1])) st = tb_fail(TB_ERR_INPUT, "%s:%d: %s is not finite", path, c.line, req[k]);
        }
        if (st) break;
        tb_pattern pat = tb_pattern_deg(t->bias_deg, t->amp_deg, t->freq_hz);
        if (tb_pattern_validate(&pat)) {
            st = tb_fail(TB_ERR_INPUT, "%s:%d: trial '%s': %s", path, c.line, t->id, tb_last_error());
            break;
        }
        if (!(t->record_from_s >= 0 && t->record_from_s <= 600)) {
            st = tb_fail(TB_ERR_INPUT, "%s:%d: record_from_s must be in [0, 600] s, got %g", path, c.line, t->record_from_s);
            break;
        }
        if (!(t->duration_s >= 1 && t->duration_s <= 600)) {
            st = tb_fail(TB_ERR_INPUT, "%s:%d: duration_s must be in [1, 600] s, got %g", path, c.line, t->duration_s);
            break;
        }
        if (cg >= 0) snprintf(t->group, sizeof t->group, "%s", tb_csv_str(&c, cg));
        if (cr >= 0) snprintf(t->reason, sizeof t->reason, "%s", tb_csv_str(&c, cr));
        t->power = NAN;
        if (cp >= 0 && tb_csv_num(&c, cp, true, &t->power)) {
            st = TB_ERR_INPUT;
            break;
        }
        (*n)++;
    }
    if (st == TB_OK && *n == 0) st = tb_fail(TB_ERR_INPUT, "%s:%d: no planned trials", path, c.line);
    tb_csv_close(&c);
    if (st) {
        free(r);
        *n = 0;
        return st;
    }
    *rows = r;
    return TB_OK;
}
