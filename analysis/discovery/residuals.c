// Residual analysis for discovery: per trial, how the fitted base model's
// track differs from the measured one (position and heading error, radius
// and period of the late orbit, orbit-centre drift, distance travelled and net
// turn of the cycle-averaged tracks, residual drift); across the campaign,
// how those differences depend on the inputs; a paragraph in words; plots.
#include <errno.h>
#include <stdarg.h>
#include <stdio.h>
#include <gsl/gsl_cdf.h>
#include <gsl/gsl_multifit.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "discover_int.h"
#include "tailbeat/fmt.h"
#include "effects.h"
#include "plot.h"
#include "scores.h"

// Running mean over one tail-beat period (|t_j - t_k| <= T/2).
static void cycle_average(const double *t, const double *v, size_t n, double T, double *out)
{
    size_t lo = 0, hi = 0;
    double s = 0;
    for (size_t k = 0; k < n; k++) {
        while (hi < n && t[hi] <= t[k] + T / 2) s += v[hi++];
        while (t[lo] < t[k] - T / 2) s -= v[lo++];
        out[k] = s / (double)(hi - lo);
    }
}

// Linear least squares y ~ X b (n x p); returns 0 on success.
static int linfit(const double *X, const double *y, size_t n, size_t p, double *b)
{
    if (n <= p) return 1;
    gsl_matrix *A = gsl_matrix_alloc(n, p);
    gsl_vector *Y = gsl_vector_alloc(n), *B = gsl_vector_alloc(p);
    gsl_matrix *C = gsl_matrix_alloc(p, p);
    gsl_multifit_linear_workspace *w = gsl_multifit_linear_alloc(n, p);
    int rc = 1;
    if (A && Y && B && C && w) {
        for (size_t i = 0; i < n; i++) {
            for (size_t j = 0; j < p; j++) gsl_matrix_set(A, i, j, X[i * p + j]);
            gsl_vector_set(Y, i, y[i]);
        }
        double chi2;
        rc = gsl_multifit_linear(A, Y, B, C, &chi2, w) != GSL_SUCCESS;
        for (size_t j = 0; j < p && !rc; j++) b[j] = gsl_vector_get(B, j);
    }
    if (w) gsl_multifit_linear_free(w);
    if (A) gsl_matrix_free(A);
    if (C) gsl_matrix_free(C);
    if (Y) gsl_vector_free(Y);
    if (B) gsl_vector_free(B);
    return rc;
}

// Algebraic (Kasa) circle fit to points k0..n-1: centre and radius.
static int circle_fit(const double *x, const double *y, size_t k0, size_t n, double *cx, double *cy, double *R,
                      double *X, double *Y)
{
    size_t m = n - k0;
    for (size_t i = 0; i < m; i++) {
        X[3 * i] = x[k0 + i];
        X[3 * i + 1] = y[k0 + i];
        X[3 * i + 2] = 1;
        Y[i] = x[k0 + i] * x[k0 + i] + y[k0 + i] * y[k0 + i];
    }
    double b[3];
    if (linfit(X, Y, m, 3, b)) return 1;
    *cx = b[0] / 2;
    *cy = b[1] / 2;
    double r2 = b[2] + *cx * *cx + *cy * *cy;
    *R = r2 > 0 ? sqrt(r2) : NAN;
    return 0;
}

// Algebraic fit of a circle whose centre moves at constant velocity:
// x^2 + y^2 = 2 cx x + 2 cy y + 2 vx t x + 2 vy t y + c0 + c1 t + c2 t^2.
static int moving_circle(const double *t, const double *x, const double *y, size_t n, double *vx, double *vy,
                         double *X, double *Y)
{
    for (size_t i = 0; i < n; i++) {
        double r[7] = {x[i], y[i], t[i] * x[i], t[i] * y[i], 1, t[i], t[i] * t[i]};
        memcpy(X + 7 * i, r, sizeof r);
        Y[i] = x[i] * x[i] + y[i] * y[i];
    }
    double b[7];
    if (linfit(X, Y, n, 7, b)) return 1;
    *vx = b[2] / 2;
    *vy = b[3] / 2;
    return 0;
}

// Unwrapped angle of (x, y) about (cx, cy) from k0; returns the swept angle
// and the mean rate (rad/s) by regression on time.
static double swept(const double *t, const double *x, const double *y, size_t k0, size_t n, double cx, double cy,
                    double *rate)
{
    double prev = atan2(y[k0] - cy, x[k0] - cx), a = prev, a0 = prev;
    double st = 0, sa = 0, stt = 0, sta = 0;
    size_t m = 0;
    for (size_t k = k0; k < n; k++) {
        double b = atan2(y[k] - cy, x[k] - cx), d = b - prev;
        d -= 2 * M_PI * round(d / (2 * M_PI));
        a += d;
        prev = b;
        st += t[k]; sa += a; stt += t[k] * t[k]; sta += t[k] * a;
        m++;
    }
    double den = (double)m * stt - st * st;
    *rate = den > 0 ? ((double)m * sta - st * sa) / den : NAN;
    return a - a0;
}

// Path length and net turn of a cycle-averaged track (tangent over ~one cycle).
static void path_turn(const double *x, const double *y, size_t n, size_t lagk, double *dist, double *turn)
{
    double d = 0;
    for (size_t k = 1; k < n; k++) d += hypot(x[k] - x[k - 1], y[k] - y[k - 1]);
    *dist = d;
    if (lagk < 1) lagk = 1;
    if (n <= lagk + 1) { *turn = NAN; return; }
    double prev = atan2(y[lagk] - y[0], x[lagk] - x[0]), a = 0;
    for (size_t k = 1; k + lagk < n; k++) {
        if (hypot(y[k + lagk] - y[k], x[k + lagk] - x[k]) < 1e-4) continue;
        double b = atan2(y[k + lagk] - y[k], x[k + lagk] - x[k]), dd = b - prev;
        dd -= 2 * M_PI * round(dd / (2 * M_PI));
        a += dd;
        prev = b;
    }
    *turn = a;
}

static double slope(const double *t, const double *v, size_t n)
{
    double st = 0, sv = 0, stt = 0, stv = 0;
    for (size_t k = 0; k < n; k++) { st += t[k]; sv += v[k]; stt += t[k] * t[k]; stv += t[k] * v[k]; }
    double den = (double)n * stt - st * st;
    return den > 0 ? ((double)n * stv - st * sv) / den : NAN;
}

// Pearson correlation and its two-sided p-value over finite pairs.
static double corr(const double *a, const double *b, int n, double *p)
{
    double sa = 0, sb = 0, saa = 0, sbb = 0, sab = 0;
    int m = 0;
    for (int i = 0; i < n; i++) {
        if (!isfinite(a[i]) || !isfinite(b[i])) continue;
        sa += a[i]; sb += b[i]; saa += a[i] * a[i]; sbb += b[i] * b[i]; sab += a[i] * b[i];
        m++;
    }
    *p = 1;
    if (m < 4) return NAN;
    double va = saa - sa * sa / m, vb = sbb - sb * sb / m, cab = sab - sa * sb / m;
    if (!(va > 0) || !(vb > 0)) return NAN;
    double r = cab / sqrt(va * vb);
    if (fabs(r) >= 1) { *p = 0; return r; }
    double tt = r * sqrt((m - 2) / (1 - r * r));
    *p = 2 * gsl_cdf_tdist_Q(fabs(tt), m - 2);
    return r;
}

typedef struct trk {
    dz_track t;
    double *buf;
} trk;

static int trk_alloc(trk *k, size_t n)
{
    k->buf = malloc(5 * n * sizeof(double));
    if (!k->buf) return 1;
    k->t.x = k->buf; k->t.y = k->buf + n; k->t.psi = k->buf + 2 * n; k->t.u = k->buf + 3 * n; k->t.r = k->buf + 4 * n;
    return 0;
}

static void append(char *s, size_t cap, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
static void append(char *s, size_t cap, const char *fmt, ...)
{
    size_t len = strlen(s);
    if (len + 1 >= cap) return;
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(s + len, cap - len, fmt, ap);
    va_end(ap);
}

static int mkdir_p(const char *dir)
{
    char buf[1024];
    snprintf(buf, sizeof buf, "%s", dir);
    for (char *p = buf + 1; *p; p++)
        if (*p == '/') { *p = 0; if (mkdir(buf, 0777) && errno != EEXIST) return 1; *p = '/'; }
    return mkdir(buf, 0777) && errno != EEXIST;
}

static int write_plots(const char *dir, dz_campaign *c, const tb_manifest *man, tb_discovery *d, trk *kb, trk *ke,
                       const double *es, const double *et, const double *freq, const double *bias)
{
    if (mkdir_p(dir)) return tb_fail(TB_ERR_IO, "discover: cannot create plot folder '%s': %s", dir, strerror(errno));
    int n = c->n;
    double *ix = malloc(6 * (size_t)n * sizeof(double));
    if (!ix) return tb_fail(TB_ERR_NOMEM, "discover: out of memory");
    double *rb = ix + n, *re = ix + 2 * n, *dx = ix + 3 * n, *dy = ix + 4 * n, *pct = ix + 5 * n;
    for (int i = 0; i < n; i++) {
        ix[i] = i + 1;
        rb[i] = 1e3 * d->trials[i].rms_base_m;
        re[i] = 1e3 * d->trials[i].rms_best_m;
        dx[i] = 1e3 * d->trials[i].resid_drift_x_mps;
        dy[i] = 1e3 * d->trials[i].resid_drift_y_mps;
        pct[i] = 100 * es[i];
    }
    char path[1200];
    tb_status st = TB_OK;
    tb_plot p = tb_plot_default();
    p.title = "Position error per trial (after aligning the start pose)";
    p.xlabel = "trial";
    p.ylabel = "RMS error (mm)";
    tb_plot_add(&p, TB_PLOT_POINTS, ix, rb, (size_t)n, "base model", "#d62728");
    if (d->effect) tb_plot_add(&p, TB_PLOT_POINTS, ix, re, (size_t)n, tb_effect_name(d->effect), "#2ca02c");
    snprintf(path, sizeof path, "%s/rms_per_trial.svg", dir);
    if (!st) st = tb_plot_save(&p, path);
    p = tb_plot_default();
    p.title = "Distance travelled: measured / base model - 1";
    p.xlabel = "tail-beat frequency (Hz)";
    p.ylabel = "speed error (%)";
    tb_plot_add(&p, TB_PLOT_POINTS, freq, pct, (size_t)n, "trials", "#1f77b4");
    snprintf(path, sizeof path, "%s/speed_error_vs_freq.svg", dir);
    if (!st) st = tb_plot_save(&p, path);
    double *pt = malloc((size_t)n * sizeof(double));
    if (!pt) { free(ix); return tb_fail(TB_ERR_NOMEM, "discover: out of memory"); }
    // Only trials that turn enough for a ratio (no NaN points in the plot).
    double *pb = malloc((size_t)n * sizeof(double));
    if (!pb) { free(pt); free(ix); return tb_fail(TB_ERR_NOMEM, "discover: out of memory"); }
    size_t m = 0;
    for (int i = 0; i < n; i++)
        if (isfinite(et[i])) { pt[m] = 100 * et[i]; pb[m] = bias[i]; m++; }
    p = tb_plot_default();
    p.title = "Net turn: measured / base model - 1";
    p.xlabel = "bias (deg)";
    p.ylabel = "turn error (%)";
    tb_plot_add(&p, TB_PLOT_POINTS, pb, pt, m, "turning trials", "#1f77b4");
    snprintf(path, sizeof path, "%s/turn_error_vs_bias.svg", dir);
    if (!st) st = tb_plot_save(&p, path);
    p = tb_plot_default();
    p.title = "Drift of the base model's position residual (pool frame)";
    p.xlabel = "vx (mm/s)";
    p.ylabel = "vy (mm/s)";
    p.equal_aspect = 1;
    tb_plot_add(&p, TB_PLOT_POINTS, dx, dy, (size_t)n, "trials", "#9467bd");
    snprintf(path, sizeof path, "%s/residual_drift.svg", dir);
    if (!st) st = tb_plot_save(&p, path);
    for (int i = 0; i < n && i < 4 && !st; i++) {
        const dz_trial *t = &c->tr[i];
        p = tb_plot_default();
        char title[256];
        snprintf(title, sizeof title, "Trial %s: measured and model tracks", man->trials[t->index].id);
        p.title = title;
        p.xlabel = "x (m)";
        p.ylabel = "y (m)";
        p.equal_aspect = 1;
        tb_plot_add(&p, TB_PLOT_POINTS, t->x, t->y, t->n, "measured", "#7f7f7f");
        tb_plot_add(&p, TB_PLOT_LINE, kb[i].t.x, kb[i].t.y, t->n, "base model", "#d62728");
        if (d->effect) tb_plot_add(&p, TB_PLOT_LINE, ke[i].t.x, ke[i].t.y, t->n, tb_effect_name(d->effect), "#2ca02c");
        snprintf(path, sizeof path, "%s/track_%d.svg", dir, i + 1);
        st = tb_plot_save(&p, path);
    }
    free(pb);
    free(pt);
    free(ix);
    return st;
}

// --- the analysis ---------------------------------------------------------------------

// State shared by the stages of one residual analysis.
typedef struct resid_run {
    dz_campaign *c;
    tb_discovery *d;
    trk *kb, *ke;              // aligned tracks of the base and the best model, per trial
    dz_job *jobs;              // 2 per trial: base, best
    double *work, *X, *Y;      // scratch of the largest trial
    // Per trial: distance and turn errors (measured / model - 1) and the inputs.
    double *es, *et, *freq, *amp, *absb, *sgn, *bias, *fwd;
    double ss_all;             // base model's squared error over every sample
    size_t n_all;
    double ss_best_train;      // best model's squared error over the training samples
    size_t n_best_train;
    double sc[2][5];           // pooled sums for (along, u) and (cross, r): a, b, aa, bb, ab
    size_t nsc;
    double rms_m;              // base model's RMS error per coordinate
    const dz_params *best;     // the best (extended) model
    int findings;              // sentences of the paragraph that found something
} resid_run;

static tb_status alloc_run(resid_run *r, dz_campaign *c, tb_discovery *d)
{
    memset(r, 0, sizeof *r);
    r->c = c;
    r->d = d;
    const size_t n = (size_t)c->n;
    r->kb = calloc(n, sizeof *r->kb);
    r->ke = calloc(n, sizeof *r->ke);
    r->jobs = calloc(2 * n, sizeof *r->jobs);
    r->es = calloc(8 * n, sizeof(double));
    r->work = malloc(6 * c->nmax * sizeof *r->work);
    r->X = malloc(7 * c->nmax * sizeof *r->X);
    r->Y = malloc(c->nmax * sizeof *r->Y);
    if (!r->kb || !r->ke || !r->jobs || !r->es || !r->work || !r->X || !r->Y)
        return tb_fail(TB_ERR_NOMEM, "discover: out of memory");
    r->et = r->es + n; r->freq = r->es + 2 * n; r->amp = r->es + 3 * n; r->absb = r->es + 4 * n;
    r->sgn = r->es + 5 * n; r->bias = r->es + 6 * n; r->fwd = r->es + 7 * n;
    for (size_t i = 0; i < n; i++)
        if (trk_alloc(&r->kb[i], c->tr[i].n) || trk_alloc(&r->ke[i], c->tr[i].n))
            return tb_fail(TB_ERR_NOMEM, "discover: out of memory");
    return TB_OK;
}

static void free_run(resid_run *r)
{
    if (r->kb) for (int i = 0; i < r->c->n; i++) free(r->kb[i].buf);
    if (r->ke) for (int i = 0; i < r->c->n; i++) free(r->ke[i].buf);
    free(r->kb);
    free(r->ke);
    free(r->jobs);
    free(r->es);
    free(r->work);
    free(r->X);
    free(r->Y);
}

// Every trial under the base and the best model, aligned.
static void simulate_tracks(resid_run *r, const dz_params *base, const dz_params *best)
{
    for (int i = 0; i < r->c->n; i++) {
        r->jobs[2 * i] = (dz_job){.p = base, .trial = i, .track = &r->kb[i].t};
        r->jobs[2 * i + 1] = (dz_job){.p = best, .trial = i, .track = &r->ke[i].t};
    }
    dz_run_jobs(r->c, r->jobs, 2 * r->c->n);
}

// Position and heading errors of trial i, the residual's drift, and its
// along- and cross-track parts against the model's surge speed and yaw rate.
static void trial_errors(resid_run *r, int i, double *rx, double *ry)
{
    const dz_trial *t = &r->c->tr[i];
    const dz_track *kb = &r->kb[i].t;
    tb_trial_residual *res = &r->d->trials[i];
    res->rms_base_m = sqrt(r->jobs[2 * i].ss / (double)t->n);
    res->rms_best_m = sqrt(r->jobs[2 * i + 1].ss / (double)t->n);
    r->ss_all += r->jobs[2 * i].ss;
    r->n_all += t->n;
    if (!t->heldout) {
        r->ss_best_train += r->jobs[2 * i + 1].ss;
        r->n_best_train += t->n;
    }
    res->heading_rms_base_rad = NAN;
    if (t->psi) {
        // Heading error up to the constant removed by the alignment.
        double s = 0;
        for (size_t k = 0; k < t->n; k++) { double e = t->psi[k] - kb->psi[k]; e -= 2 * M_PI * round(e / (2 * M_PI)); s += e * e; }
        res->heading_rms_base_rad = sqrt(s / (double)t->n);
    }
    for (size_t k = 0; k < t->n; k++) {
        rx[k] = t->x[k] - kb->x[k];
        ry[k] = t->y[k] - kb->y[k];
        double ch = cos(kb->psi[k]), sh = sin(kb->psi[k]);
        double pr[2][2] = {{rx[k] * ch + ry[k] * sh, kb->u[k]}, {-rx[k] * sh + ry[k] * ch, kb->r[k]}};
        for (int q = 0; q < 2; q++) {
            r->sc[q][0] += pr[q][0]; r->sc[q][1] += pr[q][1];
            r->sc[q][2] += pr[q][0] * pr[q][0]; r->sc[q][3] += pr[q][1] * pr[q][1]; r->sc[q][4] += pr[q][0] * pr[q][1];
        }
        r->nsc++;
    }
    res->resid_drift_x_mps = slope(t->t, rx, t->n);
    res->resid_drift_y_mps = slope(t->t, ry, t->n);
}

// Late-orbit radius and period, orbit-centre drift, distance and net turn of
// the cycle-averaged measured and base-model tracks of trial i.
static void trial_orbits(resid_run *r, int i)
{
    const dz_trial *t = &r->c->tr[i];
    const dz_track *kb = &r->kb[i].t;
    tb_trial_residual *res = &r->d->trials[i];
    const size_t nmax = r->c->nmax;
    double *mxa = r->work + 2 * nmax, *mya = r->work + 3 * nmax, *xa = r->work + 4 * nmax, *ya = r->work + 5 * nmax;
    double *X = r->X, *Y = r->Y;
    double T = 1.0 / t->pat.freq_hz;
    cycle_average(t->t, t->x, t->n, T, xa);
    cycle_average(t->t, t->y, t->n, T, ya);
    cycle_average(t->t, kb->x, t->n, T, mxa);
    cycle_average(t->t, kb->y, t->n, T, mya);
    size_t lagk = (size_t)(t->fs_hz * T + 0.5);
    path_turn(xa, ya, t->n, lagk, &res->dist_meas_m, &res->turn_meas_rad);
    path_turn(mxa, mya, t->n, lagk, &res->dist_model_m, &res->turn_model_rad);
    res->radius_meas_m = res->radius_model_m = res->period_meas_s = res->period_model_s = NAN;
    res->drift_meas_x_mps = res->drift_meas_y_mps = res->drift_model_x_mps = res->drift_model_y_mps = NAN;
    size_t k0 = t->n / 2;
    double cx, cy, R, rate;
    if (t->n - k0 > 20 && !circle_fit(xa, ya, k0, t->n, &cx, &cy, &R, X, Y) &&
        fabs(swept(t->t, xa, ya, k0, t->n, cx, cy, &rate)) > M_PI / 2) {
        res->radius_meas_m = R;
        res->period_meas_s = 2 * M_PI / fabs(rate);
        if (!circle_fit(mxa, mya, k0, t->n, &cx, &cy, &R, X, Y) && fabs(swept(t->t, mxa, mya, k0, t->n, cx, cy, &rate)) > M_PI / 2) {
            res->radius_model_m = R;
            res->period_model_s = 2 * M_PI / fabs(rate);
        }
    }
    if (!circle_fit(xa, ya, 0, t->n, &cx, &cy, &R, X, Y) && fabs(swept(t->t, xa, ya, 0, t->n, cx, cy, &rate)) > 2.5 * M_PI) {
        moving_circle(t->t, xa, ya, t->n, &res->drift_meas_x_mps, &res->drift_meas_y_mps, X, Y);
        moving_circle(t->t, mxa, mya, t->n, &res->drift_model_x_mps, &res->drift_model_y_mps, X, Y);
    }
}

// The best model's initial state of trial i as tailbeat sim --from takes it:
// its track starts at the origin of the water frame with heading 0, which the
// alignment puts at (px, py) with heading theta; sim's velocities are over
// the ground, the model's relative to the water.
static void start_state(resid_run *r, int i)
{
    tb_trial_residual *res = &r->d->trials[i];
    const dz_track *k = &r->ke[i].t;
    tb_model m;
    double y0[TB_NSTATE_MAX];
    for (int q = 0; q < 6; q++) res->sim_from[q] = NAN;
    res->sim_from_t_s = r->c->tr[i].t0_file_s;
    if (dz_trial_model(r->c, r->best, i, &m, y0) != TB_OK) return;
    const double cx = r->best->fx.current_vx_mps, cy = r->best->fx.current_vy_mps, c = cos(k->theta), s = sin(k->theta);
    res->sim_from[0] = k->px;
    res->sim_from[1] = k->py;
    res->sim_from[2] = k->theta;
    res->sim_from[3] = y0[3] + c * cx + s * cy;
    res->sim_from[4] = y0[4] - s * cx + c * cy;
    res->sim_from[5] = y0[5];
}

// The figures of trial i, and its inputs and relative errors for the
// campaign-wide dependence.
static void trial_figures(resid_run *r, int i)
{
    const dz_trial *t = &r->c->tr[i];
    tb_trial_residual *res = &r->d->trials[i];
    memset(res, 0, sizeof *res);
    res->trial = t->index;
    res->heldout = t->heldout;
    res->n = t->n;
    res->duration_s = t->t[t->n - 1];
    trial_errors(r, i, r->work, r->work + r->c->nmax);
    start_state(r, i);
    trial_orbits(r, i);
    r->es[i] = res->dist_model_m > 0 ? res->dist_meas_m / res->dist_model_m - 1 : NAN;
    r->et[i] = fabs(res->turn_model_rad) > 0.3 ? res->turn_meas_rad / res->turn_model_rad - 1 : NAN;
    r->freq[i] = t->pat.freq_hz;
    r->amp[i] = t->pat.amp_rad * 180 / M_PI;
    r->bias[i] = t->pat.bias_rad * 180 / M_PI;
    r->absb[i] = fabs(r->bias[i]);
    r->sgn[i] = r->bias[i] > 0 ? 1 : r->bias[i] < 0 ? -1 : NAN;
    r->fwd[i] = r->bias[i] == 0 ? res->turn_meas_rad : NAN;
}

// Correlation of the along-track error with the surge speed and of the
// cross-track error with the yaw rate, pooled over every sample.
static void pooled_correlations(resid_run *r)
{
    for (int q = 0; q < 2; q++) {
        double m = (double)r->nsc, va = r->sc[q][2] - r->sc[q][0] * r->sc[q][0] / m;
        double vb = r->sc[q][3] - r->sc[q][1] * r->sc[q][1] / m, cab = r->sc[q][4] - r->sc[q][0] * r->sc[q][1] / m;
        double c = va > 0 && vb > 0 ? cab / sqrt(va * vb) : NAN;
        if (q == 0) r->d->corr_along_u = c;
        else r->d->corr_cross_r = c;
    }
    r->rms_m = sqrt(r->ss_all / (double)r->n_all) / sqrt(2.0); // per coordinate, as the noise
}

// --- the paragraph ----------------------------------------------------------------------
//
// Every number goes through tb_fmt (fmt.h): its precision follows from its
// standard error, which is worked out here for each figure.

// SE of an RMS over n independent values: RMS / sqrt(2 n) (chi-square).
static double rms_se(double rms, double n) { return n > 0 ? rms / sqrt(2 * n) : NAN; }

// SE of a correlation coefficient r of n pairs: (1 - r^2) / sqrt(n - 1).
static double corr_se(double r, double n) { return n > 1 ? (1 - r * r) / sqrt(n - 1) : NAN; }

// Mean and its SE of the finite entries of v[0..n), scaled by k.
static int mean_se(const double *v, int n, double k, double *mean, double *se)
{
    double s1 = 0, s2 = 0;
    int m = 0;
    for (int i = 0; i < n; i++)
        if (isfinite(v[i])) { s1 += k * v[i]; s2 += k * v[i] * k * v[i]; m++; }
    *mean = m ? s1 / m : NAN;
    *se = m > 1 ? sqrt(fmax(0, (s2 - m * *mean * *mean) / (m - 1)) / m) : NAN;
    return m;
}

static void say_base_fit(resid_run *r, char *s, size_t cap)
{
    const tb_discovery *d = r->d;
    // Coordinates: two per sample; the noise floor comes from about as many second differences.
    const double ncoord = 2.0 * (double)r->n_all;
    char rms[64], noise[64];
    tb_fmt_length(rms, sizeof rms, r->rms_m, rms_se(r->rms_m, ncoord));
    tb_fmt_length(noise, sizeof noise, d->noise_m, rms_se(d->noise_m, ncoord));
    append(s, cap, "The base model (%s) leaves %s RMS position error per coordinate over %d trials against a "
           "measurement noise of %s", d->base_desc, rms, r->c->n, noise);
    if (r->rms_m < 1.3 * d->noise_m) append(s, cap, ", i.e. it explains the tracks to within the noise.");
    else append(s, cap, ", so it misses systematic motion.");
}

// Consistent drift of the residuals in the pool frame.
static void say_drift(resid_run *r, char *s, size_t cap)
{
    const tb_trial_residual *tr = r->d->trials;
    const int n = r->c->n;
    double mx = 0, my = 0, vx = 0, vy = 0;
    for (int i = 0; i < n; i++) { mx += tr[i].resid_drift_x_mps; my += tr[i].resid_drift_y_mps; }
    mx /= n; my /= n;
    for (int i = 0; i < n; i++) {
        vx += pow(tr[i].resid_drift_x_mps - mx, 2);
        vy += pow(tr[i].resid_drift_y_mps - my, 2);
    }
    double se = sqrt((vx + vy) / 2 / (n > 1 ? n - 1 : 1) / n);
    if (n >= 3 && hypot(mx, my) > 4 * se && hypot(mx, my) > 5e-4) {
        char ax[64], ay[64];
        tb_fmt_value_se(ax, sizeof ax, 1e3 * mx, 1e3 * se, NULL);
        tb_fmt_value_se(ay, sizeof ay, 1e3 * my, 1e3 * se, NULL);
        append(s, cap, " The residuals drift the same way in every trial, (%s, %s) mm/s in the pool frame, as "
               "the orbits would under a water current.", ax, ay);
        r->findings++;
    }
}

static const char *INPUT_NAMES[4] = {"tail-beat frequency", "amplitude", "|bias|", "turn direction"};

// The input (of the first ninputs: frequency, amplitude, |bias|, turn
// direction) most correlated with the per-trial error e; -1 when none.
static int strongest_input(const resid_run *r, const double *e, int ninputs, double *best_r, double *best_p)
{
    const double *inputs[4] = {r->freq, r->amp, r->absb, r->sgn};
    int best_k = -1;
    *best_p = 1;
    *best_r = 0;
    for (int k = 0; k < ninputs; k++) {
        double p, c = corr(e, inputs[k], r->c->n, &p);
        if (isfinite(c) && p < *best_p) { *best_p = p; *best_r = c; best_k = k; }
    }
    return best_k;
}

// Distance travelled against the model, and what it depends on.
static void say_speed(resid_run *r, char *s, size_t cap)
{
    double mean_es, se_es;
    int m = mean_se(r->es, r->c->n, 100, &mean_es, &se_es); // per cent
    double best_r, best_p;
    int best_k = strongest_input(r, r->es, 3, &best_r, &best_p);
    char pct[64], rr[64];
    tb_fmt_value_se(rr, sizeof rr, best_r, corr_se(best_r, m), NULL);
    if (isfinite(mean_es) && fabs(mean_es) > 1) {
        tb_fmt_value_se(pct, sizeof pct, fabs(mean_es), se_es, "%");
        append(s, cap, " The robot travels %s %s than the model", pct, mean_es < 0 ? "less far" : "farther");
        if (best_k >= 0 && best_p < 0.01)
            append(s, cap, ", and the shortfall %s with %s (r = %s)", best_r * (mean_es < 0 ? -1 : 1) > 0 ? "grows" : "shrinks",
                   INPUT_NAMES[best_k], rr);
        append(s, cap, ".");
        r->findings++;
    } else if (best_k >= 0 && best_p < 0.01) {
        append(s, cap, " The distance travelled deviates from the model in step with %s (r = %s).", INPUT_NAMES[best_k], rr);
        r->findings++;
    }
}

// Net turn against the model: left-right asymmetry or a dependence on an input.
static void say_turn(resid_run *r, char *s, size_t cap)
{
    double best_r, best_p;
    int best_k = strongest_input(r, r->et, 4, &best_r, &best_p);
    int m = 0;
    for (int i = 0; i < r->c->n; i++) m += isfinite(r->et[i]);
    if (best_k == 3 && best_p < 0.01) {
        // The turn errors of the positive and of the negative biases apart.
        double *pos = malloc(2 * (size_t)r->c->n * sizeof *pos);
        if (!pos) return;
        double *neg = pos + r->c->n;
        for (int i = 0; i < r->c->n; i++) {
            pos[i] = r->sgn[i] > 0 ? r->et[i] : NAN;
            neg[i] = r->sgn[i] < 0 ? r->et[i] : NAN;
        }
        double mp, sp, mn, sn;
        mean_se(pos, r->c->n, 100, &mp, &sp);
        mean_se(neg, r->c->n, 100, &mn, &sn);
        free(pos);
        char a[64], b[64];
        tb_fmt_value_se(a, sizeof a, mp, sp, "%");
        tb_fmt_value_se(b, sizeof b, mn, sn, "%");
        append(s, cap, " Left and right turns differ: the net turn is %s%s off for positive and %s%s for negative "
               "biases.", mp > 0 ? "+" : "", a, mn > 0 ? "+" : "", b);
        r->findings++;
    } else if (best_k >= 0 && best_p < 0.01) {
        char rr[64];
        append(s, cap, " The net turn's error changes with %s (r = %s).", INPUT_NAMES[best_k],
               tb_fmt_value_se(rr, sizeof rr, best_r, corr_se(best_r, m), NULL));
        r->findings++;
    }
}

// Forward (zero-bias) trials that curve where the model goes straight.
static void say_forward(resid_run *r, char *s, size_t cap)
{
    double sf = 0, sff = 0;
    int nf = 0;
    for (int i = 0; i < r->c->n; i++) if (isfinite(r->fwd[i])) { sf += r->fwd[i]; sff += r->fwd[i] * r->fwd[i]; nf++; }
    if (nf < 2) return;
    double mf = sf / nf, sd = sqrt(fmax(0, (sff - nf * mf * mf) / (nf - 1)));
    if (fabs(mf) > 3 * sd / sqrt(nf) && fabs(mf) > 0.05) {
        char a[64];
        tb_fmt_value_se(a, sizeof a, mf * 180 / M_PI, sd / sqrt(nf) * 180 / M_PI, "deg");
        append(s, cap, " Forward (zero-bias) trials curve by %s%s on average where the model goes straight.", mf > 0 ? "+" : "", a);
        r->findings++;
    }
}

static void say_state_correlations(resid_run *r, char *s, size_t cap)
{
    const tb_discovery *d = r->d;
    // Pooled over samples whose residuals are autocorrelated: the effective sample size, where known.
    const double n = d->n_eff_common > 0 ? d->n_eff_common : (double)r->nsc;
    char rr[64];
    if (r->rms_m >= 1.3 * d->noise_m && fabs(d->corr_along_u) > 0.3) {
        append(s, cap, " The along-track error is correlated with the model's surge speed (r = %s)%s.",
               tb_fmt_value_se(rr, sizeof rr, d->corr_along_u, corr_se(d->corr_along_u, n), NULL),
               d->corr_along_u > 0 ? ": the robot gets ahead where the model swims fast" : ": the robot falls behind where the model swims fast");
        r->findings++;
    }
    if (r->rms_m >= 1.3 * d->noise_m && fabs(d->corr_cross_r) > 0.3) {
        append(s, cap, " The cross-track error is correlated with the model's yaw rate (r = %s).",
               tb_fmt_value_se(rr, sizeof rr, d->corr_cross_r, corr_se(d->corr_cross_r, n), NULL));
        r->findings++;
    }
    if (!r->findings && r->rms_m >= 1.3 * d->noise_m)
        append(s, cap, " The error shows no simple dependence on bias, amplitude, frequency or turn direction.");
}

// Nothing named: said so, with the significant candidate (the best by
// AICc) that the held-out trials do not confirm, if there is one, so that a
// user sees where the evidence points and why it is not enough.
static void say_unconfirmed(const tb_discovery *d, char *s, size_t cap)
{
    int best = 0;
    for (int e = 1; e < TB_EFFECT_COUNT; e++) {
        const tb_candidate *ca = &d->cand[e];
        if (ca->fitted && ca->identifiable && ca->significant && !ca->improves &&
            (best == 0 || ca->aicc < d->cand[best].aicc))
            best = e;
    }
    append(s, cap, " No listed effect gives a significant and held-out improvement.");
    if (best)
        append(s, cap, " The best candidate, %s (%s), is significant on the training trials (p %.2g) but cuts the held-out error by only "
               "%.1f %%: the held-out trials do not confirm it, and a campaign that reveals it needs longer trials or "
               "more of them.", dz_effect_phrase((tb_effect_id)best), tb_effect_name((tb_effect_id)best),
               d->cand[best].p_value, d->cand[best].reduction_pct);
}

// Which subsets name another leading cause, and by how much: the gain of
// their own leading step against that of the whole set's, fitted there too.
static void say_unstable(const tb_discovery *d, char *s, size_t cap)
{
    append(s, cap, " Which cause leads is not stable: subsets of the trials name different ones (leading_by_subset)");
    const char *sep = ":";
    for (int k = 1; k < d->n_subsets; k++) {
        const tb_subset_answer *a = &d->leading_by_subset[k];
        if (a->skipped[0] || strcmp(a->effect, d->leading_by_subset[0].effect) == 0) continue;
        char g[64], w[64];
        append(s, cap, "%s %s names %s", sep, a->subset, a->effect);
        if (isfinite(a->reduction_pct)) append(s, cap, " (%s)", tb_fmt_value(g, sizeof g, a->reduction_pct, 2, "%"));
        const tb_probe *pr = &a->whole;
        if (pr->name[0] && pr->fitted && isfinite(pr->reduction_pct))
            append(s, cap, ", where %s %s with %s", pr->name, pr->passes ? "passes too" : "does not pass",
                   tb_fmt_value(w, sizeof w, pr->reduction_pct, 2, "%"));
        else if (pr->name[0] && pr->fitted)
            append(s, cap, ", where %s does not pass (p %.2g)", pr->name, pr->p_value);
        sep = ";";
    }
    append(s, cap, ".");
}

// What explains the disagreement, and what it leaves.
static void say_answer(const resid_run *r, char *s, size_t cap)
{
    const tb_discovery *d = r->d;
    char pct[64];
    // Held-out reductions have no SE of their own: two significant digits.
    if (d->effect)
        append(s, cap, " It is best explained by %s (%s), which cuts the held-out error by %s.", dz_effect_phrase(d->effect),
               tb_effect_name(d->effect), tb_fmt_value(pct, sizeof pct, d->cand[d->effect].reduction_pct, 2, "%"));
    else
        say_unconfirmed(d, s, cap);
    // A library term leads (`effect` names listed effects only): say it.
    if (!d->effect && d->n_steps > 0 && d->steps[0].kind == TB_STEP_TERM)
        append(s, cap, " It is best explained by a library term (%s: %s), which cuts the held-out error by %s.",
               d->steps[0].equation, d->steps[0].term, tb_fmt_value(pct, sizeof pct, d->steps[0].reduction_pct, 2, "%"));
    if (!d->effect && d->n_steps > 0 && d->steps[0].kind == TB_STEP_LAW)
        append(s, cap, " It is best explained by a coefficient law (%s: %s), which cuts the held-out error by %s.",
               dz_step_name(d, 0), d->steps[0].meaning, tb_fmt_value(pct, sizeof pct, d->steps[0].reduction_pct, 2, "%"));
    for (int k = 1; k < d->n_steps; k++) {
        const tb_ext_step *st = &d->steps[k];
        bool term = st->kind == TB_STEP_TERM, law = st->kind == TB_STEP_LAW;
        if (law) {
            append(s, cap, " Adding a coefficient law (%s: %s) takes the cut to %s.", dz_step_name(d, k), st->meaning,
                   tb_fmt_value(pct, sizeof pct, st->reduction_pct, 2, "%"));
            continue;
        }
        append(s, cap, " Adding %s (%s%s%s) takes the cut to %s.", term ? "a library term" : dz_effect_phrase(st->effect),
               term ? st->equation : tb_effect_name(st->effect), term ? ": " : "", term ? st->term : "",
               tb_fmt_value(pct, sizeof pct, st->reduction_pct, 2, "%"));
    }
    if (d->n_steps > 0 && !d->leading_stable) say_unstable(d, s, cap);
    // The best model's training error, per coordinate as the noise.
    double best_rms = r->n_best_train ? sqrt(r->ss_best_train / (2.0 * (double)r->n_best_train)) : NAN;
    if ((d->effect || d->n_steps > 0) && best_rms > 2 * d->noise_m) {
        char a[64], b[64];
        tb_fmt_length(a, sizeof a, best_rms, rms_se(best_rms, 2.0 * (double)r->n_best_train));
        tb_fmt_length(b, sizeof b, d->noise_m, rms_se(d->noise_m, 2.0 * (double)r->n_all));
        append(s, cap, " Even so it leaves %s RMS on the training trials against %s of noise: part of the "
               "disagreement is not explained by %s.", a, b, d->n_steps > 1 ? "the extended model" : d->effect ? "any single candidate" : "the library term");
    }
}

static void write_signature(resid_run *r)
{
    char *s = r->d->signature;
    size_t cap = sizeof r->d->signature;
    s[0] = '\0';
    say_base_fit(r, s, cap);
    say_drift(r, s, cap);
    say_speed(r, s, cap);
    say_turn(r, s, cap);
    say_forward(r, s, cap);
    say_state_correlations(r, s, cap);
    say_answer(r, s, cap);
}

int dz_residual_analysis(dz_campaign *c, const tb_manifest *man, const dz_params *base, const dz_params *best,
                         tb_discovery *d, const char *plot_dir)
{
    resid_run r;
    tb_status st = alloc_run(&r, c, d);
    if (st == TB_OK) {
        r.best = best;
        simulate_tracks(&r, base, best);
        for (int i = 0; i < c->n; i++) trial_figures(&r, i);
        pooled_correlations(&r);
        write_signature(&r);
    }
    if (st == TB_OK && plot_dir && plot_dir[0])
        st = write_plots(plot_dir, c, man, d, r.kb, r.ke, r.es, r.et, r.freq, r.bias);
    free_run(&r);
    return st;
}
