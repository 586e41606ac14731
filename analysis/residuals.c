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
#include "plot.h"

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

static const char *effect_phrase(tb_effect_id e)
{
    switch (e) {
    case TB_EFFECT_CURRENT: return "a uniform water current";
    case TB_EFFECT_SERVO_LAG: return "a first-order servo lag";
    case TB_EFFECT_BIAS_OFFSET: return "a servo zero offset";
    case TB_EFFECT_AOA_DRAG: return "drag growing with the bias";
    case TB_EFFECT_LINEAR_DRAG: return "added linear surge damping";
    case TB_EFFECT_TAIL_FLEX: return "a flexible tail (amplitude gain and phase lag)";
    case TB_EFFECT_TIMEBASE: return "a clock running at the wrong rate";
    default: return "nothing";
    }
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
    for (int i = 0; i < n; i++) pt[i] = 100 * et[i];
    p = tb_plot_default();
    p.title = "Net turn: measured / base model - 1";
    p.xlabel = "bias (deg)";
    p.ylabel = "turn error (%)";
    tb_plot_add(&p, TB_PLOT_POINTS, bias, pt, (size_t)n, "turning trials", "#1f77b4");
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
    free(pt);
    free(ix);
    return st;
}

int dz_residual_analysis(dz_campaign *c, const tb_manifest *man, const dz_params *base, const dz_params *best,
                         tb_discovery *d, const char *plot_dir)
{
    const int n = c->n;
    tb_status st = TB_OK;
    trk *kb = calloc((size_t)n, sizeof *kb), *ke = calloc((size_t)n, sizeof *ke);
    dz_job *jobs = calloc(2 * (size_t)n, sizeof *jobs);
    double *res = NULL, *work = NULL, *X = NULL, *Y = NULL;
    double *es = calloc(8 * (size_t)n, sizeof(double));
    if (!kb || !ke || !jobs || !es) { st = tb_fail(TB_ERR_NOMEM, "discover: out of memory"); goto done; }
    double *et = es + n, *freq = es + 2 * n, *amp = es + 3 * n, *absb = es + 4 * n, *sgn = es + 5 * n, *bias = es + 6 * n,
           *fwd = es + 7 * n;
    res = malloc(2 * c->nmax * sizeof *res);
    work = malloc(6 * c->nmax * sizeof *work);
    X = malloc(7 * c->nmax * sizeof *X);
    Y = malloc(c->nmax * sizeof *Y);
    if (!res || !work || !X || !Y) { st = tb_fail(TB_ERR_NOMEM, "discover: out of memory"); goto done; }
    for (int i = 0; i < n; i++) {
        if (trk_alloc(&kb[i], c->tr[i].n) || trk_alloc(&ke[i], c->tr[i].n)) { st = tb_fail(TB_ERR_NOMEM, "discover: out of memory"); goto done; }
        jobs[2 * i] = (dz_job){.p = base, .trial = i, .track = &kb[i].t};
        jobs[2 * i + 1] = (dz_job){.p = best, .trial = i, .track = &ke[i].t};
    }
    dz_run_jobs(c, jobs, 2 * n);
    double ss_all = 0;
    size_t n_all = 0;
    for (int i = 0; i < n; i++) {
        const dz_trial *t = &c->tr[i];
        tb_trial_residual *r = &d->trials[i];
        memset(r, 0, sizeof *r);
        r->trial = t->index;
        r->heldout = t->heldout;
        r->n = t->n;
        r->duration_s = t->t[t->n - 1];
        r->rms_base_m = sqrt(jobs[2 * i].ss / (double)t->n);
        r->rms_best_m = sqrt(jobs[2 * i + 1].ss / (double)t->n);
        ss_all += jobs[2 * i].ss;
        n_all += t->n;
        r->heading_rms_base_rad = NAN;
        if (t->psi) {
            // Heading error up to the constant removed by the alignment.
            double s = 0;
            for (size_t k = 0; k < t->n; k++) { double e = t->psi[k] - kb[i].t.psi[k]; e -= 2 * M_PI * round(e / (2 * M_PI)); s += e * e; }
            r->heading_rms_base_rad = sqrt(s / (double)t->n);
        }
        double *rx = work, *ry = work + c->nmax, *mxa = work + 2 * c->nmax, *mya = work + 3 * c->nmax,
               *xa = work + 4 * c->nmax, *ya = work + 5 * c->nmax;
        for (size_t k = 0; k < t->n; k++) { rx[k] = t->x[k] - kb[i].t.x[k]; ry[k] = t->y[k] - kb[i].t.y[k]; }
        r->resid_drift_x_mps = slope(t->t, rx, t->n);
        r->resid_drift_y_mps = slope(t->t, ry, t->n);
        double T = 1.0 / t->pat.freq_hz;
        cycle_average(t->t, t->x, t->n, T, xa);
        cycle_average(t->t, t->y, t->n, T, ya);
        cycle_average(t->t, kb[i].t.x, t->n, T, mxa);
        cycle_average(t->t, kb[i].t.y, t->n, T, mya);
        size_t lagk = (size_t)(t->fs_hz * T + 0.5);
        path_turn(xa, ya, t->n, lagk, &r->dist_meas_m, &r->turn_meas_rad);
        path_turn(mxa, mya, t->n, lagk, &r->dist_model_m, &r->turn_model_rad);
        r->radius_meas_m = r->radius_model_m = r->period_meas_s = r->period_model_s = NAN;
        r->drift_meas_x_mps = r->drift_meas_y_mps = r->drift_model_x_mps = r->drift_model_y_mps = NAN;
        size_t k0 = t->n / 2;
        double cx, cy, R, rate;
        if (t->n - k0 > 20 && !circle_fit(xa, ya, k0, t->n, &cx, &cy, &R, X, Y) &&
            fabs(swept(t->t, xa, ya, k0, t->n, cx, cy, &rate)) > M_PI / 2) {
            r->radius_meas_m = R;
            r->period_meas_s = 2 * M_PI / fabs(rate);
            if (!circle_fit(mxa, mya, k0, t->n, &cx, &cy, &R, X, Y) && fabs(swept(t->t, mxa, mya, k0, t->n, cx, cy, &rate)) > M_PI / 2) {
                r->radius_model_m = R;
                r->period_model_s = 2 * M_PI / fabs(rate);
            }
        }
        if (!circle_fit(xa, ya, 0, t->n, &cx, &cy, &R, X, Y) && fabs(swept(t->t, xa, ya, 0, t->n, cx, cy, &rate)) > 2.5 * M_PI) {
            moving_circle(t->t, xa, ya, t->n, &r->drift_meas_x_mps, &r->drift_meas_y_mps, X, Y);
            moving_circle(t->t, mxa, mya, t->n, &r->drift_model_x_mps, &r->drift_model_y_mps, X, Y);
        }
        es[i] = r->dist_model_m > 0 ? r->dist_meas_m / r->dist_model_m - 1 : NAN;
        et[i] = fabs(r->turn_model_rad) > 0.3 ? r->turn_meas_rad / r->turn_model_rad - 1 : NAN;
        freq[i] = t->pat.freq_hz;
        amp[i] = t->pat.amp_rad * 180 / M_PI;
        bias[i] = t->pat.bias_rad * 180 / M_PI;
        absb[i] = fabs(bias[i]);
        sgn[i] = bias[i] > 0 ? 1 : bias[i] < 0 ? -1 : NAN;
        fwd[i] = bias[i] == 0 ? r->turn_meas_rad : NAN;
    }

    // The paragraph.
    char *s = d->signature;
    size_t cap = sizeof d->signature;
    s[0] = '\0';
    double rms = sqrt(ss_all / (double)n_all) / sqrt(2.0); // per coordinate, as the noise
    append(s, cap, "The base model (%s) leaves %.1f mm RMS position error per coordinate over %d trials against a "
           "measurement noise of %.1f mm", d->base_desc, 1e3 * rms, n, 1e3 * d->noise_m);
    if (rms < 1.3 * d->noise_m) append(s, cap, ", i.e. it explains the tracks to within the noise.");
    else append(s, cap, ", so it misses systematic motion.");
    int findings = 0;
    // Consistent drift of the residuals in the pool frame.
    {
        double mx = 0, my = 0, vx = 0, vy = 0;
        for (int i = 0; i < n; i++) { mx += d->trials[i].resid_drift_x_mps; my += d->trials[i].resid_drift_y_mps; }
        mx /= n; my /= n;
        for (int i = 0; i < n; i++) {
            vx += pow(d->trials[i].resid_drift_x_mps - mx, 2);
            vy += pow(d->trials[i].resid_drift_y_mps - my, 2);
        }
        double se = sqrt((vx + vy) / 2 / (n > 1 ? n - 1 : 1) / n);
        if (n >= 3 && hypot(mx, my) > 4 * se && hypot(mx, my) > 5e-4) {
            append(s, cap, " The residuals drift the same way in every trial, (%.1f, %.1f) mm/s in the pool frame, as "
                   "the orbits would under a water current.", 1e3 * mx, 1e3 * my);
            findings++;
        }
    }
    // Speed and turn errors against the inputs.
    {
        double mean_es = 0;
        int m = 0;
        for (int i = 0; i < n; i++) if (isfinite(es[i])) { mean_es += es[i]; m++; }
        mean_es = m ? mean_es / m : NAN;
        const char *names[4] = {"tail-beat frequency", "amplitude", "|bias|", "turn direction"};
        const double *inputs[4] = {freq, amp, absb, sgn};
        double best_p = 1, best_r = 0;
        int best_k = -1;
        for (int k = 0; k < 3; k++) {
            double p, r = corr(es, inputs[k], n, &p);
            if (isfinite(r) && p < best_p) { best_p = p; best_r = r; best_k = k; }
        }
        if (isfinite(mean_es) && fabs(mean_es) > 0.01) {
            append(s, cap, " The robot travels %.1f %% %s than the model", 100 * fabs(mean_es), mean_es < 0 ? "less far" : "farther");
            if (best_k >= 0 && best_p < 0.01)
                append(s, cap, ", and the shortfall %s with %s (r = %.2f)", best_r * (mean_es < 0 ? -1 : 1) > 0 ? "grows" : "shrinks",
                       names[best_k], best_r);
            append(s, cap, ".");
            findings++;
        } else if (best_k >= 0 && best_p < 0.01) {
            append(s, cap, " The distance travelled deviates from the model in step with %s (r = %.2f).", names[best_k], best_r);
            findings++;
        }
        best_p = 1; best_k = -1;
        for (int k = 0; k < 4; k++) {
            double p, r = corr(et, inputs[k], n, &p);
            if (isfinite(r) && p < best_p) { best_p = p; best_r = r; best_k = k; }
        }
        if (best_k == 3 && best_p < 0.01) {
            double sp = 0, sn = 0; int np_ = 0, nn = 0;
            for (int i = 0; i < n; i++) if (isfinite(et[i])) { if (sgn[i] > 0) { sp += et[i]; np_++; } else if (sgn[i] < 0) { sn += et[i]; nn++; } }
            append(s, cap, " Left and right turns differ: the net turn is %+.1f %% off for positive and %+.1f %% for "
                   "negative biases.", np_ ? 100 * sp / np_ : NAN, nn ? 100 * sn / nn : NAN);
            findings++;
        } else if (best_k >= 0 && best_p < 0.01) {
            append(s, cap, " The net turn's error changes with %s (r = %.2f).", names[best_k], best_r);
            findings++;
        }
        double sf = 0, sff = 0; int nf = 0;
        for (int i = 0; i < n; i++) if (isfinite(fwd[i])) { sf += fwd[i]; sff += fwd[i] * fwd[i]; nf++; }
        if (nf >= 2) {
            double mf = sf / nf, sd = sqrt(fmax(0, (sff - nf * mf * mf) / (nf - 1)));
            if (fabs(mf) > 3 * sd / sqrt(nf) && fabs(mf) > 0.05) {
                append(s, cap, " Forward (zero-bias) trials curve by %+.1f deg on average where the model goes straight.", mf * 180 / M_PI);
                findings++;
            }
        }
    }
    if (!findings && rms >= 1.3 * d->noise_m)
        append(s, cap, " The error shows no simple dependence on bias, amplitude, frequency or turn direction.");
    if (d->effect)
        append(s, cap, " It is best explained by %s (%s), which cuts the held-out error by %.0f %%.", effect_phrase(d->effect),
               tb_effect_name(d->effect), d->cand[d->effect].reduction_pct);
    else
        append(s, cap, " No candidate effect gives a significant and held-out improvement.");
    if (plot_dir && plot_dir[0]) st = write_plots(plot_dir, c, man, d, kb, ke, es, et, freq, bias);
done:
    if (kb) for (int i = 0; i < n; i++) free(kb[i].buf);
    if (ke) for (int i = 0; i < n; i++) free(ke[i].buf);
    free(kb);
    free(ke);
    free(jobs);
    free(es);
    free(res);
    free(work);
    free(X);
    free(Y);
    return st;
}
