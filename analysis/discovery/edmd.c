// EDMD with inputs: the data-driven yardstick (see edmd.h).
//
// Each trial is put on a uniform grid at the campaign's median sampling
// interval (velocities interpolated linearly), lifted, and its consecutive
// grid points added to the normal equations G = sum phi phi^T,
// C = sum z_{k+1} phi^T with phi = [z_k; w_k]; [A B] = C (G + lambda I)^-1
// by a Cholesky solve.
#include "edmd.h"

#include <gsl/gsl_linalg.h>
#include <gsl/gsl_matrix.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "tailbeat/batch.h"
#include "tailbeat/status.h"
#include "forecast.h"
#include "tailbeat/traj.h"

#define NZ_MAX 19 // degree 3 in 3 variables
#define NP_MAX (NZ_MAX + DZ_EDMD_NW)

const char *const DZ_EDMD_INPUTS[DZ_EDMD_NW] = {"const", "bias", "amp", "sin_phase", "cos_phase", "amp_sin_phase",
                                                "amp_cos_phase"};

dz_edmd_opts dz_edmd_opts_default(void)
{
    dz_edmd_opts o = {.degree = 2, .ridge = 1e-6};
    return o;
}

int dz_edmd_nlift(int degree)
{
    int n = 0;
    for (int a = 0; a <= degree; a++)
        for (int b = 0; a + b <= degree; b++)
            for (int c = 0; a + b + c <= degree; c++) n += a + b + c >= 1;
    return n;
}

// Exponents of the lifting's monomials, by degree; the first three are u, v, r.
static int lift_exponents(int degree, int e[NZ_MAX][3])
{
    int n = 0;
    for (int d = 1; d <= degree; d++)
        for (int a = d; a >= 0; a--)
            for (int b = d - a; b >= 0; b--) {
                e[n][0] = a;
                e[n][1] = b;
                e[n][2] = d - a - b;
                n++;
            }
    return n;
}

static void lift(const double s[3], int nz, const int e[NZ_MAX][3], double *z)
{
    for (int i = 0; i < nz; i++) {
        double m = 1;
        for (int k = 0; k < 3; k++)
            for (int p = 0; p < e[i][k]; p++) m *= s[k];
        z[i] = m;
    }
}

static void inputs(const tb_pattern *pat, double t, double *w)
{
    double ph = 2 * M_PI * pat->freq_hz * t + pat->phase_rad;
    w[0] = 1;
    w[1] = pat->bias_rad;
    w[2] = pat->amp_rad;
    w[3] = sin(ph);
    w[4] = cos(ph);
    w[5] = pat->amp_rad * w[3];
    w[6] = pat->amp_rad * w[4];
}

// Solves K (G + lambda I) = C for K (nz x p); G is p x p, C nz x p; G is overwritten.
static int solve_gram(double *G, const double *C, int nz, int p, double lambda, double *K)
{
    for (int i = 0; i < p; i++) G[i * p + i] += lambda;
    gsl_matrix_view g = gsl_matrix_view_array(G, (size_t)p, (size_t)p);
    if (gsl_linalg_cholesky_decomp1(&g.matrix) != 0)
        return tb_fail(TB_ERR_SOLVER, "edmd: the training data do not determine the linear map (singular Gram matrix)");
    double col[NP_MAX];
    gsl_vector_view cv = gsl_vector_view_array(col, (size_t)p);
    for (int r = 0; r < nz; r++) {
        memcpy(col, C + (size_t)r * p, (size_t)p * sizeof *col);
        gsl_linalg_cholesky_svx(&g.matrix, &cv.vector);
        memcpy(K + (size_t)r * p, col, (size_t)p * sizeof *col);
    }
    return TB_OK;
}

static void accumulate(const double *z, const double *w, const double *z1, int nz, int nw, double *G, double *C)
{
    double phi[NP_MAX];
    int p = nz + nw;
    memcpy(phi, z, (size_t)nz * sizeof *phi);
    memcpy(phi + nz, w, (size_t)nw * sizeof *phi);
    for (int i = 0; i < p; i++) {
        for (int j = 0; j < p; j++) G[i * p + j] += phi[i] * phi[j];
    }
    for (int r = 0; r < nz; r++)
        for (int j = 0; j < p; j++) C[r * p + j] += z1[r] * phi[j];
}

int dz_edmd_lsq(const double *Z, const double *Z1, const double *W, size_t m, int nz, int nw, double ridge, double *A,
                double *B)
{
    int p = nz + nw;
    if (nz < 1 || nw < 0 || p > NP_MAX) return tb_fail(TB_ERR_INPUT, "edmd: %d states and %d inputs (at most %d in all)", nz, nw, NP_MAX);
    double *G = calloc((size_t)p * p, sizeof *G), *C = calloc((size_t)nz * p, sizeof *C), *K = malloc((size_t)nz * p * sizeof *K);
    int st = G && C && K ? TB_OK : tb_fail(TB_ERR_NOMEM, "edmd: out of memory");
    for (size_t k = 0; k < m && st == TB_OK; k++)
        accumulate(Z + k * nz, W + k * nw, Z1 + k * nz, nz, nw, G, C);
    if (st == TB_OK) st = solve_gram(G, C, nz, p, ridge, K);
    for (int r = 0; st == TB_OK && r < nz; r++) {
        for (int j = 0; j < nz; j++) A[r * nz + j] = K[r * p + j];
        for (int j = 0; j < nw; j++) B[r * nw + j] = K[r * p + nz + j];
    }
    free(G);
    free(C);
    free(K);
    return st;
}

// --- per-trial series ---------------------------------------------------------------

// Body velocities at the trial's samples: the file's u, v, r columns when
// every sample has them, else differentiated from the track (central
// differences, rotated into the body frame with the measured heading, or
// with the direction of travel when there is none).
static bool measured_velocities(const dz_trial *t, const tb_manifest *man, double *uvr)
{
    if (!man || t->index < 0 || (size_t)t->index >= man->n) return false;
    const tb_trial *row = &man->trials[t->index];
    tb_traj tr;
    if (tb_trial_read_traj(row, &tr) != TB_OK) return false;
    const double *T = tr.col[TB_COL_T], *u = tr.col[TB_COL_U], *v = tr.col[TB_COL_V], *r = tr.col[TB_COL_R];
    bool ok = u && v && r;
    size_t j = 0;
    for (size_t k = 0; ok && k < t->n; k++) {
        double want = t->t[k] + row->t_start_s;
        while (j < tr.n && T[j] < want - 2e-6) j++;
        // Samples before t_start by less than 1e-6 s were clamped to 0 by the loader.
        ok = j < tr.n && fabs(T[j] - want) < 2e-6 && isfinite(u[j]) && isfinite(v[j]) && isfinite(r[j]);
        if (ok) {
            uvr[3 * k] = u[j];
            uvr[3 * k + 1] = v[j];
            uvr[3 * k + 2] = r[j];
        }
    }
    tb_traj_free(&tr);
    return ok;
}

// Slope of a local straight-line fit to f over samples a..b (least squares).
static double local_slope(const double *t, const double *f, size_t a, size_t b)
{
    double mt = 0, mf = 0, n = (double)(b - a + 1);
    for (size_t k = a; k <= b; k++) { mt += t[k]; mf += f[k]; }
    mt /= n;
    mf /= n;
    double stt = 0, stf = 0;
    for (size_t k = a; k <= b; k++) {
        stt += (t[k] - mt) * (t[k] - mt);
        stf += (t[k] - mt) * (f[k] - mf);
    }
    return stt > 0 ? stf / stt : 0;
}

// Velocities by local straight-line fits over +-0.1 s (at least +-1 sample):
// central differences of millimetre noise at 30 Hz would swamp the sway and
// the yaw rate.
static void derived_velocities(const dz_trial *t, double *uvr)
{
    size_t h = (size_t)fmax(1, round(0.1 * t->fs_hz));
    double *hd = malloc(t->n * sizeof *hd); // heading of travel (unwrapped) when none is measured
    for (size_t k = 0; k < t->n; k++) {
        size_t a = k > h ? k - h : 0, b = k + h < t->n ? k + h : t->n - 1;
        double vx = local_slope(t->t, t->x, a, b), vy = local_slope(t->t, t->y, a, b);
        double psi = t->psi ? t->psi[k] : atan2(vy, vx);
        if (!t->psi && hd) {
            if (k > 0) psi -= 2 * M_PI * round((psi - hd[k - 1]) / (2 * M_PI));
            hd[k] = psi;
        }
        uvr[3 * k] = cos(psi) * vx + sin(psi) * vy;
        uvr[3 * k + 1] = -sin(psi) * vx + cos(psi) * vy;
    }
    const double *heading = t->psi ? t->psi : hd;
    for (size_t k = 0; k < t->n; k++) {
        size_t a = k > h ? k - h : 0, b = k + h < t->n ? k + h : t->n - 1;
        uvr[3 * k + 2] = heading ? local_slope(t->t, heading, a, b) : 0;
    }
    free(hd);
}

// A trial on the uniform grid t_j = t[0] + j dt (j < ng) covering its samples.
typedef struct series {
    size_t ng;
    double dt;
    double *uvr; // ng x 3
} series;

static int make_series(const dz_trial *t, const double *uvr, double dt, series *s)
{
    double span = t->t[t->n - 1] - t->t[0];
    s->dt = dt;
    s->ng = (size_t)floor(span / dt) + 2;
    s->uvr = malloc(s->ng * 3 * sizeof *s->uvr);
    if (!s->uvr) return tb_fail(TB_ERR_NOMEM, "edmd: out of memory");
    size_t k = 0;
    for (size_t j = 0; j < s->ng; j++) {
        double tj = t->t[0] + (double)j * dt;
        while (k + 2 < t->n && t->t[k + 1] < tj) k++;
        double f = (tj - t->t[k]) / (t->t[k + 1] - t->t[k]);
        if (f > 1) f = 1; // the last grid point may pass the last sample: hold it
        for (int c = 0; c < 3; c++) s->uvr[3 * j + c] = (1 - f) * uvr[3 * k + c] + f * uvr[3 * (k + 1) + c];
    }
    return TB_OK;
}

// --- prediction and score -------------------------------------------------------------

typedef struct edmd_model {
    int nz, e[NZ_MAX][3];
    double scale[3];   // standard deviations of u, v, r (training grid)
    double vmax;       // largest training speed |(u, v)| (m/s)
    double K[NZ_MAX * NP_MAX];
} edmd_model;

// Open-loop prediction of trial t from its first sample; squared error after
// the rigid alignment, over its samples. *diverged when the prediction left
// ten times the training speed (it is then held at its last sane value).
// With k0 > 0, *fss receives the forecast's: the pose aligned on the first
// k0 samples alone, the error over the rest.
static int predict_ss(const edmd_model *md, const dz_trial *t, const series *s, size_t k0, double *ss, double *fss,
                      bool *diverged)
{
    const int nz = md->nz, p = nz + DZ_EDMD_NW;
    double *X = malloc(s->ng * sizeof *X), *Y = malloc(s->ng * sizeof *Y);
    double *mx = malloc(t->n * sizeof *mx), *my = malloc(t->n * sizeof *my);
    if (!X || !Y || !mx || !my) {
        free(X); free(Y); free(mx); free(my);
        return tb_fail(TB_ERR_NOMEM, "edmd: out of memory");
    }
    double z[NZ_MAX], z1[NZ_MAX], w[DZ_EDMD_NW], sc[3];
    for (int c = 0; c < 3; c++) sc[c] = s->uvr[c] / md->scale[c];
    lift(sc, nz, md->e, z);
    double psi = 0, prev[3] = {s->uvr[0], s->uvr[1], s->uvr[2]};
    X[0] = Y[0] = 0;
    *diverged = false;
    for (size_t j = 0; j + 1 < s->ng; j++) {
        inputs(&t->pat, t->t[0] + (double)j * s->dt, w);
        for (int r = 0; r < nz; r++) {
            double a = 0;
            for (int i = 0; i < nz; i++) a += md->K[r * p + i] * z[i];
            for (int i = 0; i < DZ_EDMD_NW; i++) a += md->K[r * p + nz + i] * w[i];
            z1[r] = a;
        }
        double cur[3] = {z1[0] * md->scale[0], z1[1] * md->scale[1], z1[2] * md->scale[2]};
        if (!(hypot(cur[0], cur[1]) < 10 * md->vmax) || !isfinite(cur[2])) {
            *diverged = true;
            memcpy(cur, prev, sizeof cur);
        } else {
            memcpy(z, z1, (size_t)nz * sizeof *z);
        }
        // Trapezoidal integration of the heading and of the pool-frame velocity.
        double psi1 = psi + 0.5 * s->dt * (prev[2] + cur[2]);
        double vx0 = cos(psi) * prev[0] - sin(psi) * prev[1], vy0 = sin(psi) * prev[0] + cos(psi) * prev[1];
        double vx1 = cos(psi1) * cur[0] - sin(psi1) * cur[1], vy1 = sin(psi1) * cur[0] + cos(psi1) * cur[1];
        X[j + 1] = X[j] + 0.5 * s->dt * (vx0 + vx1);
        Y[j + 1] = Y[j] + 0.5 * s->dt * (vy0 + vy1);
        psi = psi1;
        memcpy(prev, cur, sizeof prev);
    }
    for (size_t k = 0; k < t->n; k++) { // the grid track at the samples
        double g = (t->t[k] - t->t[0]) / s->dt;
        size_t j = (size_t)g;
        if (j + 1 >= s->ng) j = s->ng - 2;
        double f = g - (double)j;
        mx[k] = (1 - f) * X[j] + f * X[j + 1];
        my[k] = (1 - f) * Y[j] + f * Y[j + 1];
    }
    double th, px, py;
    dz_rigid_align(t, t->t, 0, 0, mx, my, 1, &th, &px, &py);
    double ct = cos(th), sn = sin(th), sum = 0;
    for (size_t k = 0; k < t->n; k++) {
        double ex = t->x[k] - (px + ct * mx[k] - sn * my[k]), ey = t->y[k] - (py + sn * mx[k] + ct * my[k]);
        sum += ex * ex + ey * ey;
    }
    *ss = sum;
    *fss = 0;
    if (k0 > 0) {
        dz_trial head = *t;
        head.n = k0;
        dz_rigid_align(&head, t->t, 0, 0, mx, my, 1, &th, &px, &py);
        ct = cos(th), sn = sin(th);
        for (size_t k = k0; k < t->n; k++) {
            double ex = t->x[k] - (px + ct * mx[k] - sn * my[k]), ey = t->y[k] - (py + sn * mx[k] + ct * my[k]);
            *fss += ex * ex + ey * ey;
        }
    }
    free(X); free(Y); free(mx); free(my);
    return TB_OK;
}

// --- the campaign ---------------------------------------------------------------------

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

// Grid interval: the median of the trials' median sampling intervals.
static double grid_dt(const dz_campaign *c)
{
    double *dt = malloc((size_t)c->n * sizeof *dt);
    if (!dt) return 1.0 / c->tr[0].fs_hz;
    for (int i = 0; i < c->n; i++) dt[i] = 1.0 / c->tr[i].fs_hz;
    qsort(dt, (size_t)c->n, sizeof *dt, cmp_double);
    double m = dt[c->n / 2];
    free(dt);
    return m;
}

static int load_series(const dz_campaign *c, const tb_manifest *man, double dt, series *s, bool *all_measured)
{
    *all_measured = true;
    int st = TB_OK;
    for (int i = 0; i < c->n && st == TB_OK; i++) {
        const dz_trial *t = &c->tr[i];
        double *uvr = malloc(t->n * 3 * sizeof *uvr);
        if (!uvr) return tb_fail(TB_ERR_NOMEM, "edmd: out of memory");
        if (!measured_velocities(t, man, uvr)) {
            derived_velocities(t, uvr);
            *all_measured = false;
        }
        st = make_series(t, uvr, dt, &s[i]);
        free(uvr);
    }
    return st;
}

static void fit_scales(const dz_campaign *c, const series *s, edmd_model *md)
{
    double m[3] = {0}, q[3] = {0}, n = 0;
    md->vmax = 0;
    for (int i = 0; i < c->n; i++) {
        if (c->tr[i].heldout) continue;
        for (size_t j = 0; j < s[i].ng; j++) {
            const double *x = s[i].uvr + 3 * j;
            for (int k = 0; k < 3; k++) { m[k] += x[k]; q[k] += x[k] * x[k]; }
            double sp = hypot(x[0], x[1]);
            if (sp > md->vmax) md->vmax = sp;
            n++;
        }
    }
    for (int k = 0; k < 3; k++) {
        double var = n > 1 ? q[k] / n - (m[k] / n) * (m[k] / n) : 0;
        md->scale[k] = var > 0 ? sqrt(var) : 1;
    }
}

static int fit_model(const dz_campaign *c, const series *s, double ridge, edmd_model *md, size_t *pairs)
{
    const int nz = md->nz, p = nz + DZ_EDMD_NW;
    double G[NP_MAX * NP_MAX] = {0}, C[NZ_MAX * NP_MAX] = {0};
    double z[NZ_MAX], z1[NZ_MAX], w[DZ_EDMD_NW];
    *pairs = 0;
    for (int i = 0; i < c->n; i++) {
        const dz_trial *t = &c->tr[i];
        if (t->heldout) continue;
        for (size_t j = 0; j + 1 < s[i].ng; j++) {
            double a[3], b[3];
            for (int k = 0; k < 3; k++) {
                a[k] = s[i].uvr[3 * j + k] / md->scale[k];
                b[k] = s[i].uvr[3 * (j + 1) + k] / md->scale[k];
            }
            lift(a, nz, md->e, z);
            lift(b, nz, md->e, z1);
            inputs(&t->pat, t->t[0] + (double)j * s[i].dt, w);
            accumulate(z, w, z1, nz, DZ_EDMD_NW, G, C);
            (*pairs)++;
        }
    }
    if (*pairs < (size_t)p) return tb_fail(TB_ERR_INPUT, "edmd: %zu training pairs for %d unknowns per state", *pairs, p);
    double tr = 0;
    for (int i = 0; i < p; i++) tr += G[i * p + i];
    return solve_gram(G, C, nz, p, ridge * tr / p, md->K);
}

int dz_edmd_campaign(const dz_campaign *c, const tb_manifest *man, const dz_edmd_opts *opts, dz_edmd_result *r)
{
    dz_edmd_opts o = opts ? *opts : dz_edmd_opts_default();
    memset(r, 0, sizeof *r);
    r->heldout_rms_m = r->train_rms_m = NAN;
    r->forecast_ss = 0;
    r->forecast_n = 0;
    if (o.degree < 1 || o.degree > 3) return tb_fail(TB_ERR_INPUT, "edmd: degree %d (1..3)", o.degree);
    if (!(o.ridge >= 0)) return tb_fail(TB_ERR_INPUT, "edmd: ridge %g (>= 0)", o.ridge);
    edmd_model md;
    memset(&md, 0, sizeof md);
    md.nz = lift_exponents(o.degree, md.e);
    series *s = calloc((size_t)c->n, sizeof *s);
    if (!s) return tb_fail(TB_ERR_NOMEM, "edmd: out of memory");
    bool measured;
    int st = load_series(c, man, grid_dt(c), s, &measured);
    if (st == TB_OK) {
        fit_scales(c, s, &md);
        st = fit_model(c, s, o.ridge, &md, &r->train_pairs);
    }
    double ss[2] = {0, 0};
    size_t nn[2] = {0, 0};
    for (int i = 0; i < c->n && st == TB_OK; i++) {
        double e = 0, fe = 0;
        bool div = false;
        const int h = c->tr[i].heldout;
        const size_t k0 = h && c->forecast_from_s > 0 ? dz_fc_first(&c->tr[i], c->forecast_from_s) : 0;
        st = predict_ss(&md, &c->tr[i], &s[i], k0, &e, &fe, &div);
        ss[h] += e;
        nn[h] += c->tr[i].n;
        if (k0) {
            r->forecast_ss += fe;
            r->forecast_n += c->tr[i].n - k0;
        }
        if (h && div) r->diverged++;
        if (c->tr[i].pat.phase_rad != 0) r->phase_from_manifest = true;
    }
    for (int i = 0; i < c->n; i++) free(s[i].uvr);
    free(s);
    if (st) return st;
    r->train_rms_m = nn[0] ? sqrt(ss[0] / (double)nn[0]) : NAN;
    r->heldout_rms_m = nn[1] ? sqrt(ss[1] / (double)nn[1]) : NAN;
    r->lifted_states = md.nz;
    r->ninputs = DZ_EDMD_NW;
    r->velocities_measured = measured;
    snprintf(r->description, sizeof r->description,
             "EDMD with inputs (Korda-Mezic): z = monomials of degree 1..%d of the body velocities u, v, r (%s), "
             "inputs 1, bias, amplitude, sin/cos of the tail phase (%s) and their products with the amplitude; "
             "z(k+1) = A z(k) + B w(k) by ridge least squares on %zu sample pairs of the training trials; held-out "
             "trials predicted open-loop from their first sample, scored as the physics (2-D error after the rigid "
             "pose alignment)%s",
             o.degree, measured ? "the files' measured columns" : "differentiated from the tracks",
             r->phase_from_manifest ? "from the manifest's phase_deg" : "from t and the frequency, phase 0 assumed",
             r->train_pairs, r->diverged ? "; some held-out predictions diverged and were held at their last sane "
                                           "velocity" : "");
    return TB_OK;
}

static void yardstick_from(const dz_edmd_result *r, tb_yardstick *y)
{
    y->fitted = true;
    y->train_rms_m = r->train_rms_m;
    y->lifted_states = r->lifted_states;
    y->ninputs = r->ninputs;
    y->diverged += r->diverged;
    snprintf(y->description, sizeof y->description, "%s", r->description);
}

void dz_yardstick(dz_campaign *c, const tb_manifest *man, bool leave_pattern_out, tb_yardstick *y)
{
    memset(y, 0, sizeof *y);
    y->heldout_rms_m = y->train_rms_m = y->forecast_rms_m = NAN;
    dz_edmd_result r;
    int st = TB_OK;
    if (!leave_pattern_out) {
        st = dz_edmd_campaign(c, man, NULL, &r);
        if (st == TB_OK) {
            yardstick_from(&r, y);
            y->heldout_rms_m = r.heldout_rms_m;
            y->forecast_rms_m = r.forecast_n ? sqrt(r.forecast_ss / (double)r.forecast_n) : NAN;
        }
    } else {
        double ss = 0, tr = 0, fss = 0;
        size_t nn = 0, fn = 0;
        int ng = 0;
        for (int i = 0; i < c->n; i++) ng = c->tr[i].group + 1 > ng ? c->tr[i].group + 1 : ng;
        for (int g = 0; g < ng && st == TB_OK; g++) {
            size_t n = 0;
            for (int i = 0; i < c->n; i++) {
                c->tr[i].heldout = c->tr[i].group == g;
                if (c->tr[i].heldout) n += c->tr[i].n;
            }
            st = dz_edmd_campaign(c, man, NULL, &r);
            if (st == TB_OK) {
                ss += r.heldout_rms_m * r.heldout_rms_m * (double)n;
                tr += r.train_rms_m / ng;
                nn += n;
                fss += r.forecast_ss;
                fn += r.forecast_n;
                yardstick_from(&r, y);
            }
        }
        for (int i = 0; i < c->n; i++) c->tr[i].heldout = false;
        if (st == TB_OK) {
            y->heldout_rms_m = sqrt(ss / (double)nn);
            y->train_rms_m = tr;
            y->forecast_rms_m = fn ? sqrt(fss / (double)fn) : NAN;
        }
    }
    if (st != TB_OK) {
        y->fitted = false;
        snprintf(y->description, sizeof y->description, "EDMD yardstick not fitted: %s", tb_last_error());
    }
}

void dz_yardstick_json(tb_json *j, const tb_yardstick *y)
{
    tb_json_obj(j, "yardstick");
    tb_json_str(j, "method", "edmd");
    tb_json_bool(j, "fitted", y->fitted);
    tb_json_num(j, "heldout_rms_m", y->heldout_rms_m);
    tb_json_num(j, "forecast_rms_m", y->forecast_rms_m);
    tb_json_num(j, "train_rms_m", y->train_rms_m);
    tb_json_int(j, "lifted_states", y->lifted_states);
    tb_json_arr(j, "inputs");
    for (int i = 0; i < y->ninputs && i < DZ_EDMD_NW; i++) tb_json_str(j, NULL, DZ_EDMD_INPUTS[i]);
    tb_json_end(j, ']');
    tb_json_int(j, "diverged", y->diverged);
    tb_json_str(j, "description", y->description);
    tb_json_end(j, '}');
}

double dz_constant_velocity_rms(const dz_campaign *c, const tb_manifest *man, bool want_heldout)
{
    double ss = 0;
    size_t nn = 0;
    for (int i = 0; i < c->n; i++) {
        const dz_trial *t = &c->tr[i];
        if (t->heldout != want_heldout) continue;
        double *uvr = malloc(t->n * 3 * sizeof *uvr), *mx = malloc(t->n * sizeof *mx), *my = malloc(t->n * sizeof *my);
        if (!uvr || !mx || !my) { free(uvr); free(mx); free(my); return NAN; }
        if (!measured_velocities(t, man, uvr)) derived_velocities(t, uvr);
        double u = uvr[0], v = uvr[1], r = uvr[2];
        for (size_t k = 0; k < t->n; k++) { // exact integration of constant (u, v, r)
            double tau = t->t[k] - t->t[0];
            if (fabs(r) < 1e-9) {
                mx[k] = u * tau;
                my[k] = v * tau;
            } else {
                double s = sin(r * tau), cm = 1 - cos(r * tau);
                mx[k] = (u * s - v * cm) / r;
                my[k] = (u * cm + v * s) / r;
            }
        }
        double th, px, py;
        dz_rigid_align(t, t->t, 0, 0, mx, my, 1, &th, &px, &py);
        for (size_t k = 0; k < t->n; k++) {
            double ex = t->x[k] - (px + cos(th) * mx[k] - sin(th) * my[k]);
            double ey = t->y[k] - (py + sin(th) * mx[k] + cos(th) * my[k]);
            ss += ex * ex + ey * ey;
        }
        nn += t->n;
        free(uvr); free(mx); free(my);
    }
    return nn ? sqrt(ss / (double)nn) : NAN;
}
