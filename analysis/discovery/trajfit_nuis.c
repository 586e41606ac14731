// Fits of the per-trial nuisances: the separable fit of the nuisances alone
// (one trial at a time on the campaign's threads), the fit entry point that
// chooses it, and the multi-start of the periodic phase.
#include "trajfit_int.h"

#include <math.h>
#include <stdatomic.h>
#include <stdlib.h>
#include <string.h>

#include "parallel.h"

// --- the nuisances alone: one fit per trial ------------------------------------------
//
// With the model held fixed (np 0) the fit is separable: a trial's
// nuisances move only its own residuals. So each trial is fitted on its own,
// the trials spread over the campaign's threads (each fit then runs its
// simulations on its worker's thread). The optimum is the joint fit's, but
// each trial has its own trust region: jointly, one damping parameter would
// serve every trial, and a few iterations could leave the held-out trials'
// nuisances short of their optimum, the cost still falling, so that a
// held-out error would carry an error of its own near the 1 % gain that
// names an effect.

// A trial's nuisances alone are four numbers on one trial, a few
// milliseconds per iteration: each such fit runs to its convergence test
// whatever the caller's cap. In the long valleys of a trial's starting
// velocities they crawl: on real trials up to 76 iterations, where the
// callers' caps of 4 to 40 left most of them short. The phase scan's
// refinements from each start are probes that rank the starts: they keep
// their few iterations (run to convergence, they moved which start won and
// lost a hidden term in real-shaped windows), and the best start is then
// fitted to convergence.
#define NUIS_MAX_ITER 150

static int nuis_cap(int max_iter) { return max_iter > NUIS_MAX_ITER ? max_iter : NUIS_MAX_ITER; }

typedef struct sep_fit {
    dz_campaign *c;
    const int *idx, *order;
    const dz_params *p;
    int max_iter;
    dz_campaign cw[TB_PARALLEL_MAX]; // each worker's view of the campaign (one thread, its own count)
    dz_fit_result *fr;
    int *st, *fitted;
    char err[TB_PARALLEL_MAX][256];
} sep_fit;

static void sep_job(void *arg, int w, int k)
{
    sep_fit *s = arg;
    const int i = s->order[k], tr = s->idx[i];
    dz_params q = *s->p; // its nu and nu_se are the caller's: each trial writes its own entries
    const int nnu = dz_count_nuis(s->c, &tr, 1, &q);
    s->fitted[i] = nnu > 0 && 2 * s->c->tr[tr].n > (size_t)(nnu + 3);
    if (s->fitted[i]) {
        s->st[i] = dz_fit_once(&s->cw[w], &tr, 1, &q, 0, NULL, s->max_iter, &s->fr[i]);
    } else { // nothing to fit (or too few samples for its nuisances): scored as it is
        memset(&s->fr[i], 0, sizeof s->fr[i]);
        s->fr[i].nobs = 2 * s->c->tr[tr].n;
        s->fr[i].converged = true;
        size_t ns;
        s->st[i] = dz_score(&s->cw[w], &tr, 1, &q, &s->fr[i].rss, &ns, &s->fr[i].rho1);
    }
    if (s->st[i]) snprintf(s->err[w], sizeof s->err[w], "%s", tb_last_error());
}

static int fit_separate(dz_campaign *c, const int *idx, int nidx, dz_params *p, int max_iter, dz_fit_result *r)
{
    memset(r, 0, sizeof *r);
    sep_fit s = {.c = c, .idx = idx, .p = p, .max_iter = max_iter};
    const int nt = tb_parallel_threads(c->threads, nidx);
    job_len *jl = malloc((size_t)nidx * sizeof *jl);
    int *order = malloc((size_t)nidx * sizeof *order);
    s.fr = malloc((size_t)nidx * sizeof *s.fr);
    s.st = calloc((size_t)nidx, sizeof *s.st);
    s.fitted = calloc((size_t)nidx, sizeof *s.fitted);
    int st = TB_OK;
    if (!jl || !order || !s.fr || !s.st || !s.fitted) {
        st = tb_fail(TB_ERR_NOMEM, "discover: out of memory for a fit of %d trials' nuisances", nidx);
        goto done;
    }
    for (int i = 0; i < nidx; i++) jl[i] = (job_len){c->tr[idx[i]].n, i};
    qsort(jl, (size_t)nidx, sizeof *jl, dz_cmp_longest);
    for (int i = 0; i < nidx; i++) order[i] = jl[i].job;
    s.order = order;
    for (int w = 0; w < nt; w++) {
        s.cw[w] = *c;
        s.cw[w].threads = 1;
        s.cw[w].nsim = 0;
    }
    tb_parallel_for(nidx, nt, sep_job, &s);
    for (int w = 0; w < nt; w++) c->nsim += s.cw[w].nsim;
    // The joint fit's statistics from the trials'. A trial's residuals are
    // its own, so the pooled lag-1 sum is each trial's rho1 times its RSS.
    double s1 = 0;
    r->converged = true;
    r->status = GSL_SUCCESS;
    for (int i = 0; i < nidx && st == TB_OK; i++) {
        if (s.st[i]) { // (the message was the worker's own)
            const char *why = "discover: the nuisances of a trial could not be fitted";
            for (int w = 0; w < nt; w++)
                if (s.err[w][0]) { why = s.err[w]; break; }
            st = tb_fail(s.st[i], "%s", why);
            break;
        }
        const dz_fit_result *f = &s.fr[i];
        r->n_nuis += f->n_nuis;
        r->n_prior += f->n_prior;
        r->prior_chi2 += f->prior_chi2;
        r->rss += f->rss;
        r->nobs += f->nobs;
        s1 += f->rho1 * f->rss;
        if (f->iterations > r->iterations) r->iterations = f->iterations;
        if (s.fitted[i] && !(f->decrement <= r->decrement)) r->decrement = f->decrement; // the worst trial's
        if (s.fitted[i] && !f->converged) {
            r->converged = false;
            r->status = f->status;
        }
    }
    if (st) goto done;
    r->rho1 = r->rss > 0 ? s1 / r->rss : 0;
    r->n_eff = dz_n_eff(r->nobs, r->rho1, r->n_nuis + 3 * nidx);
    const double dof = (double)r->nobs - r->n_nuis - 3.0 * nidx;
    r->s2 = dof > 0 ? r->rss / dof * ((double)r->nobs / r->n_eff) : NAN;
    // The joint fit's SEs of a trial's nuisances use the larger of the
    // trial's residual variance and the campaign's (nuisance_s2): the
    // campaign's is the floor here too.
    if (p->nu_se && r->s2 > 0)
        for (int i = 0; i < nidx; i++) {
            const dz_fit_result *f = &s.fr[i];
            if (!s.fitted[i] || !(f->s2 > 0) || f->s2 >= r->s2) continue;
            const double k = sqrt(r->s2 / f->s2);
            for (int q = 0; q < DZ_NNU; q++)
                if (c->tr[idx[i]].fit_nu & 1u << q) p->nu_se[idx[i]].v[q] *= k;
        }
done:
    free(jl);
    free(order);
    free(s.fr);
    free(s.st);
    free(s.fitted);
    return st;
}

// Fit r counted among c's fits (sign 1), or its count taken back (-1).
static void conv_count(dz_campaign *c, const dz_fit_result *r, int sign)
{
    if (!c->conv) return;
    _Atomic int *k = c->conv->by_kind[c->fit_kind >= 0 && c->fit_kind < TB_FIT_KINDS ? c->fit_kind : TB_FIT_KIND_OTHER];
    atomic_fetch_add(&c->conv->fits, sign);
    atomic_fetch_add(&k[0], sign);
    if (r->converged) {
        atomic_fetch_add(&c->conv->converged, sign);
        if (r->held_at_bound) atomic_fetch_add(&c->conv->on_bound, sign);
        atomic_fetch_add(&k[1], sign);
    } else if (r->at_cap) {
        atomic_fetch_add(&c->conv->at_cap, sign);
        atomic_fetch_add(&k[2], sign);
    }
}

// dz_fit; a probe (the phase scan's, from each start) keeps its caller's
// cap on the nuisances' fits and is not counted among the fits the answer
// rests on.
static int fit(dz_campaign *c, const int *idx, int nidx, dz_params *p, int np, const dz_pdesc *d, int max_iter, bool probe,
               dz_fit_result *r)
{
    // The starting point, to redo the fit from it if the priors are widened.
    const dz_params p0 = *p;
    dz_nuis *nu0 = p->nu && !(c->prior_scale > 1) ? malloc((size_t)c->n * sizeof *nu0) : NULL;
    if (nu0) memcpy(nu0, p->nu, (size_t)c->n * sizeof *nu0);
    const bool separate = np == 0 && nidx > 1 && p->nu;
    if (np == 0 && p->nu && !probe) max_iter = nuis_cap(max_iter);
    int st = separate ? fit_separate(c, idx, nidx, p, max_iter, r) : dz_fit_once(c, idx, nidx, p, np, d, max_iter, r);
    if (st == TB_OK && nu0 && dz_widen_priors(c, r)) {
        *p = p0;
        memcpy(p->nu, nu0, (size_t)c->n * sizeof *nu0);
        st = separate ? fit_separate(c, idx, nidx, p, max_iter, r) : dz_fit_once(c, idx, nidx, p, np, d, max_iter, r);
    }
    free(nu0);
    if (st == TB_OK) r->at_cap = !r->converged && (r->iterations >= max_iter || r->status == GSL_EMAXITER);
    if (st == TB_OK && !probe) conv_count(c, r, 1);
    return st;
}

int dz_fit_more(dz_campaign *c, const int *idx, int nidx, dz_params *p, int np, const dz_pdesc *d, int more_iter,
                dz_fit_result *r)
{
    const dz_fit_result before = *r;
    int st = fit(c, idx, nidx, p, np, d, more_iter, false, r);
    if (st == TB_OK) {
        conv_count(c, &before, -1);
        r->iterations += before.iterations;
    }
    return st;
}

int dz_fit(dz_campaign *c, const int *idx, int nidx, dz_params *p, int np, const dz_pdesc *d, int max_iter,
           dz_fit_result *r)
{
    return fit(c, idx, nidx, p, np, d, max_iter, false, r);
}

bool dz_priors_agree(const dz_campaign *c, const dz_fit_result *r)
{
    const double n = r->n_prior, w = dz_prior_scale(c);
    return n == 0 || r->prior_chi2 / (w * w) <= n + 3 * sqrt(2 * n);
}

// Squared prior rows of trial t's nuisances nu (the fit's objective beside
// the positions; 0 without a measured start).
static double prior_ss(const dz_campaign *c, const dz_trial *t, const dz_nuis *nu)
{
    double ss = 0;
    for (int q = DZ_NU_U; q <= DZ_NU_R; q++) {
        const int k = q - DZ_NU_U;
        if (t->start != 'm' || !(t->fit_nu & 1u << q) || !(t->meas0_se[k] > 0) || !(t->noise_m > 0)) continue;
        ss += pow((nu->v[q] - t->meas0[k]) * t->noise_m / (t->meas0_se[k] * dz_prior_scale(c)), 2);
    }
    return ss;
}

// Circular distance of two phases (rad).
static double phase_dist(double a, double b)
{
    double d = fmod(fabs(a - b), 2 * M_PI);
    return d > M_PI ? 2 * M_PI - d : d;
}

#define SCAN_MODE_RAD (M_PI / 4) // refined phases farther apart than this are distinct modes

#define SCAN_REFINE_ITER 4 // LM iterations of the nuisances from each start (a probe: the caller fits on from the best)

// Scratch of one phase scan.
typedef struct scan {
    int *ph;                   // trials of idx that fit their phase
    int nph, nstart, nrefine;
    double *raw;               // nstart x nph: misfit of each start with the other nuisances as they are
    int *rank;                 // nrefine x nph: the best raw starts of each trial
    dz_nuis *best;             // per trial (indexed by trial): the best refined nuisances
    double *ss1, *ss2;         // per ph entry: objective of the best, and of the best distinct mode
    dz_nuis *nu;               // nstart x c->n nuisances, one set per start
    dz_params *ps;             // nstart parameter sets
    dz_job *jobs;              // nstart x nph
} scan;

static void scan_free(scan *sc)
{
    free(sc->ph);
    free(sc->raw);
    free(sc->rank);
    free(sc->best);
    free(sc->ss1);
    free(sc->ss2);
    free(sc->nu);
    free(sc->ps);
    free(sc->jobs);
}

// The phase of start s for trial tr: offsets from p's, so that p's own is among them.
static double start_phase(const dz_params *p, int tr, int s, int nstart)
{
    return fmod(p->nu[tr].v[DZ_NU_PHASE] + 2 * M_PI * s / nstart, 2 * M_PI);
}

// Every start on every scanned trial, the other nuisances as they are; the
// nrefine best starts of each trial into sc->rank.
static void scan_raw(dz_campaign *c, const dz_params *p, scan *sc)
{
    int nj = 0;
    for (int s = 0; s < sc->nstart; s++) {
        sc->ps[s] = *p;
        sc->ps[s].nu = sc->nu + (size_t)s * (size_t)c->n;
        sc->ps[s].nu_se = NULL;
        memcpy(sc->ps[s].nu, p->nu, (size_t)c->n * sizeof *p->nu);
        for (int i = 0; i < sc->nph; i++) {
            const int tr = sc->ph[i];
            sc->ps[s].nu[tr].v[DZ_NU_PHASE] = start_phase(p, tr, s, sc->nstart);
            sc->jobs[nj++] = (dz_job){.p = &sc->ps[s], .trial = tr};
        }
    }
    dz_run_jobs(c, sc->jobs, nj);
    for (int s = 0; s < sc->nstart; s++)
        for (int i = 0; i < sc->nph; i++) sc->raw[s * sc->nph + i] = sc->jobs[s * sc->nph + i].ss;
    for (int i = 0; i < sc->nph; i++)
        for (int k = 0; k < sc->nrefine; k++) { // selection: the k-th smallest
            int b = -1;
            for (int s = 0; s < sc->nstart; s++) {
                bool used = false;
                for (int q = 0; q < k; q++) used |= sc->rank[q * sc->nph + i] == s;
                if (!used && (b < 0 || sc->raw[s * sc->nph + i] < sc->raw[b * sc->nph + i])) b = s;
            }
            sc->rank[k * sc->nph + i] = b;
        }
}

// Refinement k: each trial from its k-th best raw start, its nuisances
// fitted with the model held fixed; the objective of each trial, and the
// bookkeeping of its best and best distinct mode.
static int scan_refine(dz_campaign *c, const dz_params *p, scan *sc, int k)
{
    dz_params q = *p;
    q.nu = sc->nu; // start 0's block is free again after the raw scan
    q.nu_se = NULL;
    memcpy(q.nu, p->nu, (size_t)c->n * sizeof *q.nu);
    for (int i = 0; i < sc->nph; i++)
        q.nu[sc->ph[i]].v[DZ_NU_PHASE] = start_phase(p, sc->ph[i], sc->rank[k * sc->nph + i], sc->nstart);
    dz_fit_result fr;
    int st = fit(c, sc->ph, sc->nph, &q, 0, NULL, SCAN_REFINE_ITER, true, &fr);
    if (st) return st;
    for (int i = 0; i < sc->nph; i++) sc->jobs[i] = (dz_job){.p = &q, .trial = sc->ph[i]};
    dz_run_jobs(c, sc->jobs, sc->nph);
    for (int i = 0; i < sc->nph; i++) {
        const int tr = sc->ph[i];
        const double ss = sc->jobs[i].ss + prior_ss(c, &c->tr[tr], &q.nu[tr]);
        const double far = k == 0 ? 0 : phase_dist(q.nu[tr].v[DZ_NU_PHASE], sc->best[tr].v[DZ_NU_PHASE]);
        if (k == 0 || ss < sc->ss1[i]) {
            if (k > 0 && far > SCAN_MODE_RAD) sc->ss2[i] = sc->ss1[i]; // the old best is another mode
            sc->ss1[i] = ss;
            sc->best[tr] = q.nu[tr];
        } else if (far > SCAN_MODE_RAD && ss < sc->ss2[i]) {
            sc->ss2[i] = ss;
        }
    }
    return TB_OK;
}

// Without refinement: each trial's best raw start, and the best raw start
// of another mode.
static void scan_keep_raw(dz_campaign *c, const dz_params *p, scan *sc)
{
    for (int i = 0; i < sc->nph; i++) {
        const int tr = sc->ph[i];
        int b = 0;
        for (int s = 1; s < sc->nstart; s++)
            if (sc->raw[s * sc->nph + i] < sc->raw[b * sc->nph + i]) b = s;
        sc->best[tr] = p->nu[tr];
        sc->best[tr].v[DZ_NU_PHASE] = start_phase(p, tr, b, sc->nstart);
        sc->ss1[i] = sc->raw[b * sc->nph + i];
        for (int s = 0; s < sc->nstart; s++)
            if (phase_dist(start_phase(p, tr, s, sc->nstart), sc->best[tr].v[DZ_NU_PHASE]) > SCAN_MODE_RAD &&
                sc->raw[s * sc->nph + i] < sc->ss2[i])
                sc->ss2[i] = sc->raw[s * sc->nph + i];
    }
}

int dz_scan_phases(dz_campaign *c, const int *idx, int nidx, dz_params *p, int nstart, int nrefine)
{
    if (!p->nu || nstart < 1) return TB_OK;
    scan sc = {.nstart = nstart, .nrefine = nrefine < 0 ? 0 : nrefine > nstart ? nstart : nrefine};
    sc.ph = malloc((size_t)nidx * sizeof *sc.ph);
    for (int i = 0; sc.ph && i < nidx; i++)
        if (c->tr[idx[i]].fit_nu & 1u << DZ_NU_PHASE) sc.ph[sc.nph++] = idx[i];
    if (sc.ph && sc.nph == 0) {
        scan_free(&sc);
        return TB_OK;
    }
    const size_t nph = (size_t)sc.nph, ns = (size_t)nstart;
    sc.raw = malloc(ns * nph * sizeof *sc.raw);
    sc.rank = malloc((size_t)(sc.nrefine > 0 ? sc.nrefine : 1) * nph * sizeof *sc.rank);
    sc.best = malloc((size_t)c->n * sizeof *sc.best);
    sc.ss1 = malloc(nph * sizeof *sc.ss1);
    sc.ss2 = malloc(nph * sizeof *sc.ss2);
    sc.nu = malloc(ns * (size_t)c->n * sizeof *sc.nu);
    sc.ps = malloc(ns * sizeof *sc.ps);
    sc.jobs = malloc(ns * nph * sizeof *sc.jobs);
    int st = sc.ph && sc.raw && sc.rank && sc.best && sc.ss1 && sc.ss2 && sc.nu && sc.ps && sc.jobs
                 ? TB_OK
                 : tb_fail(TB_ERR_NOMEM, "discover: out of memory for the phase scan");
    if (st == TB_OK) scan_raw(c, p, &sc);
    for (int i = 0; st == TB_OK && i < sc.nph; i++) sc.ss2[i] = INFINITY;
    for (int k = 0; st == TB_OK && k < sc.nrefine; k++) st = scan_refine(c, p, &sc, k);
    if (st == TB_OK && sc.nrefine == 0) scan_keep_raw(c, p, &sc);
    // Each trial keeps its best refined nuisances, and how well the best
    // other mode fits, as a chi^2 difference against the trial's own
    // residual variance.
    for (int i = 0; st == TB_OK && i < sc.nph; i++) {
        dz_trial *t = &c->tr[sc.ph[i]];
        p->nu[sc.ph[i]] = sc.best[sc.ph[i]];
        const double s2 = sc.ss1[i] / (double)(2 * t->n);
        t->phase_alt_dchi2 = s2 > 0 ? (sc.ss2[i] - sc.ss1[i]) / s2 : INFINITY;
    }
    scan_free(&sc);
    return st;
}

