// Identification of a robot of unknown mass (see identifiability.h).
//
// The overall mass scale is not identifiable when the force coefficients are
// free (scaling every mass and every force leaves the motion unchanged), so
// the surge mass m1 = m_b + m_ax stays the paper's and the fit is over C_D,
// K_D, C_Lbeta, the tail's depth and length and the ratios m2/m1 and J3/m1.
#include "identifiability.h"

#include "nuisance.h"

#include <gsl/gsl_eigen.h>
#include <gsl/gsl_matrix.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define OFF(field) offsetof(dz_params, field)

// Lower bounds: drag and lift non-negative; a slender body's sway added mass
// is at least its surge added mass (m2/m1 >= 1); yaw inertia per mass of a
// body of at least 5 cm; tail length 2 cm. Upper bounds: dz_param_upper.
const dz_pdesc DZ_UNKNOWN_PD[DZ_UNKNOWN_NP] = {
    {"cd", OFF(cd), 0.05, 1e-3, true},
    {"kd", OFF(kd), 3e-4, 1e-6, true},
    {"cl_beta", OFF(cl), 1.0, 1e-3, true},
    {"tail_depth", OFF(tail_d), 0.005, 1e-3, true},
    {"m2_m1", OFF(m2_m1), 0.2, 1.0, true},
    {"j3_m1", OFF(j3_m1), 5e-4, 2e-4, true},
    {"tail_length", OFF(tail_l), 0.01, 0.02, true},
};

void dz_paper_params(const tb_robot *rb, dz_params *p)
{
    double m1 = rb->mass_kg + rb->added_mass_x_kg;
    p->cd = rb->cd;
    p->kd = rb->kd_kgm2;
    p->cl = rb->cl_beta;
    p->tail_d = rb->tail_depth_m;
    p->m2_m1 = (rb->mass_kg + rb->added_mass_y_kg) / m1;
    p->j3_m1 = (rb->inertia_kgm2 + rb->added_inertia_kgm2) / m1;
    p->tail_l = rb->tail_length_m;
}

dz_ident_opts dz_ident_opts_default(void)
{
    dz_ident_opts o = {.rel_se_max = 0.5};
    return o;
}

static double get(const dz_params *p, const dz_pdesc *d) { return *(const double *)((const char *)p + d->off); }

// The unit of a parameter's relative SE: its value, or its typical size when
// the value is below a thousandth of that.
static double rel_unit(const dz_pdesc *d, double value)
{
    const double v = fabs(value);
    return v > 1e-3 * d->scale ? v : d->scale;
}

// Eigenvalues (descending) and vectors (columns) of the symmetric n x n F.
static void eigen(const double *F, int n, double *lam, double *V)
{
    gsl_matrix *a = gsl_matrix_alloc((size_t)n, (size_t)n), *v = gsl_matrix_alloc((size_t)n, (size_t)n);
    gsl_vector *e = gsl_vector_alloc((size_t)n);
    gsl_eigen_symmv_workspace *w = gsl_eigen_symmv_alloc((size_t)n);
    if (!a || !v || !e || !w) {
        for (int i = 0; i < n; i++) lam[i] = 0;
    } else {
        for (int i = 0; i < n; i++)
            for (int k = 0; k < n; k++) gsl_matrix_set(a, (size_t)i, (size_t)k, F[i * n + k]);
        gsl_eigen_symmv(a, e, v, w);
        gsl_eigen_symmv_sort(e, v, GSL_EIGEN_SORT_VAL_DESC);
        for (int i = 0; i < n; i++) {
            lam[i] = gsl_vector_get(e, (size_t)i);
            if (V)
                for (int k = 0; k < n; k++) V[k * n + i] = gsl_matrix_get(v, (size_t)k, (size_t)i);
        }
    }
    if (w) gsl_eigen_symmv_free(w);
    if (e) gsl_vector_free(e);
    if (v) gsl_matrix_free(v);
    if (a) gsl_matrix_free(a);
}

// Relative SEs from F (pseudo-inverse: directions with no information have
// infinite variance) over the active parameters.
static void rel_ses(const double *F, int np, const bool *active, double *rse)
{
    int idx[DZ_MAXP], n = 0;
    for (int i = 0; i < np; i++) {
        rse[i] = INFINITY;
        if (active[i]) idx[n++] = i;
    }
    if (n == 0) return;
    double S[DZ_MAXP * DZ_MAXP] = {0}, lam[DZ_MAXP], V[DZ_MAXP * DZ_MAXP]; // (zeroed: GCC cannot see that n > 0 fills it)
    for (int a = 0; a < n; a++)
        for (int b = 0; b < n; b++) S[a * n + b] = F[idx[a] * np + idx[b]];
    eigen(S, n, lam, V);
    for (int a = 0; a < n; a++) {
        double var = 0;
        // A direction the data leave free makes only the parameters in it
        // undetermined (one held on its bound, with no information, is such a
        // direction alone: it must not take the others with it).
        for (int k = 0; k < n; k++)
            var += lam[k] > 1e-12 * lam[0] ? V[a * n + k] * V[a * n + k] / lam[k] : fabs(V[a * n + k]) > 1e-9 ? INFINITY : 0;
        rse[idx[a]] = sqrt(var);
    }
}

static bool on_bound(const dz_pdesc *d, double v)
{
    double tol = 0.01 * d->scale;
    return fabs(v - d->lo) < tol || fabs(v - dz_param_upper(d->off)) < tol;
}

static void summarise(tb_identifiability *id)
{
    const int np = id->np;
    char *out = id->summary;
    const size_t cap = sizeof id->summary;
    size_t k = 0;
    k += (size_t)snprintf(out + k, cap - k, "The data determine");
    int nd = 0;
    for (int i = 0; i < np; i++)
        if (id->p[i].determined && k < cap)
            k += (size_t)snprintf(out + k, cap - k, "%s %s (relative SE %.2g %%)", nd++ ? "," : "", id->p[i].name,
                                  100 * id->p[i].rel_se);
    if (!nd && k < cap) k += (size_t)snprintf(out + k, cap - k, " none of the base parameters");
    int nf = 0;
    for (int i = 0; i < np && k < cap; i++)
        if (!id->p[i].determined)
            k += (size_t)snprintf(out + k, cap - k, "%s %s", nf++ ? "," : "; not determined, so held at the full fit's "
                                  "values:", id->p[i].name);
    // The analysis is of the fit with every parameter free; with the
    // undetermined ones fixed a determined one can move far, to where its
    // SE is no longer small: the refit's relative SE is reported beside it.
    int nw = 0;
    for (int i = 0; i < np && k < cap; i++)
        if (id->p[i].determined && id->p[i].rel_se_refit >= 0.5)
            k += (size_t)snprintf(out + k, cap - k, "%s %s %.0f %%", nw++ ? "," : "; refitted with those fixed, poorly "
                                  "determined after all (relative SE):", id->p[i].name, 100 * id->p[i].rel_se_refit);
    int nb = 0;
    for (int i = 0; i < np && k < cap; i++)
        if (id->p[i].at_bound)
            k += (size_t)snprintf(out + k, cap - k, "%s %s", nb++ ? "," : "; on a physical bound:", id->p[i].name);
    if (k < cap && np > 1) { // the weakest direction of the full Fisher information
        k += (size_t)snprintf(out + k, cap - k, ". Weakest combination (singular value %.3g of %.3g):", id->sv[np - 1],
                              id->sv[0]);
        for (int i = 0; i < np && k < cap; i++) {
            double c = id->weakest[i];
            if (fabs(c) > 0.3) k += (size_t)snprintf(out + k, cap - k, " %+.2f %s", c, id->p[i].name);
        }
        if (k < cap) snprintf(out + k, cap - k, " (relative units)");
    }
}

void dz_identify(const dz_fit_result *fr, const dz_pdesc *d, int np, const dz_params *paper, const dz_ident_opts *opts,
                 tb_identifiability *id)
{
    dz_ident_opts o = opts ? *opts : dz_ident_opts_default();
    memset(id, 0, sizeof *id);
    id->done = true;
    id->np = np;
    double F[DZ_MAXP * DZ_MAXP] = {0}, Dg[DZ_MAXP] = {0};
    for (int i = 0; i < np; i++) Dg[i] = rel_unit(&d[i], fr->value[i]) / dz_pdesc_unit(&d[i], fr->value[i]);
    for (int i = 0; i < np; i++)
        for (int k = 0; k < np; k++) F[i * np + k] = Dg[i] * fr->jtj[i * np + k] * Dg[k] / fr->s2;
    double V[DZ_MAXP * DZ_MAXP], rse_full[DZ_MAXP], rse[DZ_MAXP];
    eigen(F, np, id->sv, V);
    bool active[DZ_MAXP];
    for (int i = 0; i < np; i++) active[i] = true;
    rel_ses(F, np, active, rse_full);
    for (;;) { // fix the least determined until the rest are determined
        rel_ses(F, np, active, rse);
        int worst = -1;
        for (int i = 0; i < np; i++)
            if (active[i] && !(rse[i] < o.rel_se_max) && (worst < 0 || !(rse[i] <= rse[worst]))) worst = i;
        if (worst < 0) break;
        active[worst] = false;
    }
    for (int i = 0; i < np; i++) {
        tb_ident_param *q = &id->p[i];
        snprintf(q->name, sizeof q->name, "%s", d[i].name);
        q->determined = active[i];
        q->rel_se = active[i] ? rse[i] : rse_full[i];
        q->rel_se_refit = NAN;
        q->paper = get(paper, &d[i]);
        q->value = fr->value[i]; // the undetermined too: they are held there (dz_fit_unknown_robot)
        q->se = active[i] ? fr->se[i] : 0;
        snprintf(q->treatment, sizeof q->treatment, "%s", active[i] ? "fitted" : "fixed");
        q->at_bound = active[i] && on_bound(&d[i], q->value);
    }
    for (int i = 0; i < np; i++) id->weakest[i] = V[i * np + np - 1];
    summarise(id);
}

// One start of the identification, in stages: the trials' phases scanned
// under the start's robot; the drag coefficients alone (C_D and K_D,
// DZ_UNKNOWN_PD's first two), which set the speed and the turn rate; then
// all seven as a base fit (phases scanned, fit, phases refined under the
// fit, fit). From the paper's robot with every trial's phase at 0 the seven
// moved at once, and a 1e-9 change of the data sent the fit to another
// basin, 6 times higher in RSS.
static int ident_start(dz_campaign *c, const int *idx, int nidx, dz_params *q, int np, const dz_pdesc *d, int max_iter,
                       dz_fit_result *fr)
{
    int *every = malloc((size_t)c->n * sizeof *every);
    if (!every) return tb_fail(TB_ERR_NOMEM, "discover: out of memory");
    for (int i = 0; i < c->n; i++) every[i] = i;
    int st = q->nu ? dz_scan_phases(c, every, c->n, q, DZ_PHASE_STARTS, 0) : TB_OK;
    free(every);
    if (st == TB_OK) st = dz_fit(c, idx, nidx, q, 2, d, max_iter, fr);
    if (st == TB_OK) st = dz_fit_base(c, idx, nidx, q, np, d, max_iter, fr);
    return st;
}

int dz_fit_unknown_robot(dz_campaign *c, const int *idx, int nidx, dz_params *p, int max_iter, dz_pdesc *dfree,
                         int *nfree, tb_identifiability *id, dz_fit_result *fr)
{
    dz_params paper = *p;
    dz_paper_params(&c->robot, &paper);
    dz_robot_coefs(&c->robot, &c->model, &paper.cd, &paper.kd, &paper.cl);
    dz_params q = paper;
    q.fx = p->fx;
    int st = dz_fit_lift_starts(c, idx, nidx, &q, DZ_UNKNOWN_NP, DZ_UNKNOWN_PD, max_iter, ident_start, fr, id->start_rss,
                                &id->start_taken);
    if (st) return st;
    id->nstarts = DZ_LIFT_STARTS;
    const tb_identifiability starts = *id;
    dz_identify(fr, DZ_UNKNOWN_PD, DZ_UNKNOWN_NP, &paper, NULL, id);
    id->nstarts = starts.nstarts;
    id->start_taken = starts.start_taken;
    memcpy(id->start_rss, starts.start_rss, sizeof id->start_rss);
    int n = 0;
    bool all = true;
    for (int i = 0; i < DZ_UNKNOWN_NP; i++) {
        if (id->p[i].determined) dfree[n++] = DZ_UNKNOWN_PD[i];
        else all = false;
    }
    *nfree = n;
    // The undetermined are held where the full fit left them, and the rest
    // refitted. Along a combination the data cannot resolve any point of the
    // valley's floor fits alike; the paper's values are off it: on the real
    // trials, held there, the refit ended 5 to 9 times higher in RSS, in a
    // basin that a 1e-9 change of the data chose.
    if (!all && n > 0) {
        tb_identifiability keep = *id;
        if ((st = dz_fit(c, idx, nidx, &q, n, dfree, max_iter, fr))) return st;
        for (int i = 0, k = 0; i < DZ_UNKNOWN_NP; i++)
            if (keep.p[i].determined) {
                keep.p[i].value = fr->value[k];
                keep.p[i].se = fr->se[k];
                keep.p[i].at_bound = on_bound(&DZ_UNKNOWN_PD[i], fr->value[k]);
                keep.p[i].rel_se_refit = fr->se[k] / rel_unit(&DZ_UNKNOWN_PD[i], fr->value[k]);
                k++;
            }
        *id = keep;
        summarise(id);
    }
    *p = q;
    return TB_OK;
}

int dz_ident_nfitted(const tb_identifiability *id)
{
    int n = 0;
    for (int i = 0; i < id->np; i++) n += id->p[i].determined;
    return n;
}

void dz_identifiability_json(tb_json *j, const tb_identifiability *id)
{
    if (!id->done) return;
    tb_json_obj(j, "identifiability");
    tb_json_arr(j, "singular_values");
    for (int i = 0; i < id->np; i++) tb_json_num(j, NULL, id->sv[i]);
    tb_json_end(j, ']');
    tb_json_arr(j, "weakest_combination");
    for (int i = 0; i < id->np; i++) tb_json_num(j, NULL, id->weakest[i]);
    tb_json_end(j, ']');
    tb_json_arr(j, "starts");
    for (int k = 0; k < id->nstarts && k < DZ_LIFT_STARTS; k++) {
        tb_json_obj(j, NULL);
        tb_json_num(j, "cl_beta_factor", DZ_LIFT_FACTOR[k]);
        tb_json_num(j, "rss_m2", id->start_rss[k]);
        tb_json_bool(j, "taken", k == id->start_taken);
        tb_json_end(j, '}');
    }
    tb_json_end(j, ']');
    tb_json_arr(j, "parameters");
    for (int i = 0; i < id->np; i++) {
        const tb_ident_param *q = &id->p[i];
        tb_json_obj(j, NULL);
        tb_json_str(j, "name", q->name);
        tb_json_num(j, "value", q->value);
        tb_json_num(j, "se", q->se);
        tb_json_num(j, "paper", q->paper);
        tb_json_num(j, "rel_se", q->rel_se);
        if (isfinite(q->rel_se_refit)) tb_json_num(j, "rel_se_refit", q->rel_se_refit);
        tb_json_bool(j, "determined", q->determined);
        tb_json_bool(j, "at_bound", q->at_bound);
        tb_json_str(j, "treatment", q->treatment);
        tb_json_end(j, '}');
    }
    tb_json_end(j, ']');
    tb_json_str(j, "summary", id->summary);
    tb_json_end(j, '}');
}
