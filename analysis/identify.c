// Parameter identification: the linear fit of the adaptation law (29)-(30)
// (Sec 4.1), and nonlinear least squares with GSL's gsl_multifit_nlinear
// (trust region, Levenberg-Marquardt steps) of any subset of parameters to
// steady turning (radius, period, beta0 (28), speed) and to whole
// trajectories (positions at the measured times). The Jacobian's trajectory
// rows come from CVODES forward sensitivities (one solve per trajectory for
// all parameters), its steady rows from forward differences. Bounds enter
// through a change of variables: p = lo + exp(z), p = hi - exp(z), or a
// logistic between both, so GSL works on an unconstrained z.
#include "tailbeat/identify.h"

#include <gsl/gsl_blas.h>
#include <gsl/gsl_errno.h>
#include <gsl/gsl_matrix.h>
#include <gsl/gsl_multifit_nlinear.h>
#include <gsl/gsl_vector.h>
#include <math.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "csv.h"
#include "rng.h"
#include "tailbeat/batch.h"
#include "tailbeat/sim.h"
#include "gsl_policy.h"
#include "parallel.h"

_Static_assert(TB_FIT_MAX_THREADS == TB_PARALLEL_MAX, "identify fit's thread bound is the parallel loop's");

// ---------------------------------------------------------------------------
// Parameter names

typedef struct param_def {
    const char *name;
    int in_fx;          // 0: tb_robot, 1: tb_effects
    size_t off;
    double lo;          // default lower bound (NaN: none)
} param_def;

#define R(n, f) {n, 0, offsetof(tb_robot, f), 0}
#define E(n, f, lo) {n, 1, offsetof(tb_effects, f), lo}
static const param_def PARAMS[] = {
    R("body.mass", mass_kg), R("body.c", c_m), R("body.area", area_m2), R("body.inertia", inertia_kgm2),
    R("body.added_mass_x", added_mass_x_kg), R("body.added_mass_y", added_mass_y_kg),
    R("body.added_inertia", added_inertia_kgm2), R("tail.length", tail_length_m), R("tail.depth", tail_depth_m),
    R("water.density", rho_kgm3), R("hydro.cd", cd), R("hydro.cl_beta", cl_beta), R("hydro.kd", kd_kgm2),
    R("adapt.cd0", cd0), R("adapt.cd1", cd1), R("adapt.kd0", kd0_kgm2), R("adapt.kd1", kd1_kgm2),
    R("bias_lift.cl_bias", cl_bias), R("bias_lift.cd", cd_bias), R("bias_lift.kd", kd_bias_kgm2),
    R("bias_lift.cd0", cd0_bias), R("bias_lift.cd1", cd1_bias), R("bias_lift.kd0", kd0_bias_kgm2),
    R("bias_lift.kd1", kd1_bias_kgm2),
    E("effect.current_vx", current_vx_mps, NAN), E("effect.current_vy", current_vy_mps, NAN),
    E("effect.servo_tau", servo_tau_s, 0), E("effect.bias_offset", bias_offset_rad, NAN),
    E("effect.aoa_cd1", aoa_cd1, NAN), E("effect.aoa_kd1", aoa_kd1_kgm2, NAN),
    E("effect.linear_drag", linear_drag_nspm, 0), E("effect.flex_gain", flex_gain, 0),
    E("effect.flex_lag", flex_lag_rad, NAN), E("effect.timebase", timebase_scale, 0),
};
#undef R
#undef E
#define NPARAMS (sizeof PARAMS / sizeof PARAMS[0])

static const param_def *find_param(const char *name)
{
    for (size_t i = 0; i < NPARAMS; i++)
        if (strcmp(PARAMS[i].name, name) == 0) return &PARAMS[i];
    return NULL;
}

double *tb_param_ref(const char *name, tb_robot *robot, tb_effects *fx)
{
    const param_def *d = name ? find_param(name) : NULL;
    if (!d) return NULL;
    return (double *)((char *)(d->in_fx ? (void *)fx : (void *)robot) + d->off);
}

const char *const *tb_param_names(void)
{
    static const char *names[NPARAMS + 1];
    for (size_t i = 0; i < NPARAMS; i++) names[i] = PARAMS[i].name;
    names[NPARAMS] = NULL;
    return names;
}

// ---------------------------------------------------------------------------
// Sec 4.1: straight-line least squares y = a + b x

typedef struct line_fit { double a, b, a_se, b_se, rms, corr; } line_fit;

static void fit_line(const double *x, const double *y, size_t n, line_fit *o)
{
    double xm = 0, ym = 0;
    for (size_t i = 0; i < n; i++) { xm += x[i]; ym += y[i]; }
    xm /= (double)n;
    ym /= (double)n;
    double sxx = 0, sxy = 0;
    for (size_t i = 0; i < n; i++) { sxx += (x[i] - xm) * (x[i] - xm); sxy += (x[i] - xm) * (y[i] - ym); }
    o->b = sxy / sxx;
    o->a = ym - o->b * xm;
    double rss = 0;
    for (size_t i = 0; i < n; i++) { double r = y[i] - o->a - o->b * x[i]; rss += r * r; }
    o->rms = sqrt(rss / (double)n);
    double s2 = n > 2 ? rss / (double)(n - 2) : NAN;
    o->b_se = sqrt(s2 / sxx);
    o->a_se = sqrt(s2 * (1.0 / (double)n + xm * xm / sxx));
    o->corr = -xm / sqrt(xm * xm + sxx / (double)n);
}

tb_status tb_adapt_fit(const tb_adapt_row *rows, size_t n, tb_adapt_law *out)
{
    memset(out, 0, sizeof *out);
    if (n < 2) return tb_fail(TB_ERR_INPUT, "adaptation law (29)-(30): needs at least 2 biases, got %zu", n);
    double *x2 = malloc(3 * n * sizeof *x2);
    if (!x2) return tb_fail(TB_ERR_NOMEM, "adaptation law: out of memory");
    double *x1 = x2 + n, *y = x2 + 2 * n;
    tb_status st = TB_OK;
    for (size_t i = 0; i < n && st == TB_OK; i++) {
        if (!isfinite(rows[i].bias_deg) || !isfinite(rows[i].cd) || !isfinite(rows[i].kd_kgm2))
            st = tb_fail(TB_ERR_INPUT, "adaptation law: row %zu (bias %g deg) is not finite", i + 1, rows[i].bias_deg);
        double a = fabs(rows[i].bias_deg) * M_PI / 180;
        x2[i] = a * a;
        x1[i] = a;
    }
    bool distinct = false;
    for (size_t i = 1; i < n && st == TB_OK; i++)
        if (fabs(x1[i] - x1[0]) > 1e-12) distinct = true;
    if (st == TB_OK && !distinct)
        st = tb_fail(TB_ERR_INPUT, "adaptation law (29)-(30): needs at least 2 distinct |bias| values");
    if (st == TB_OK) {
        line_fit f;
        for (size_t i = 0; i < n; i++) y[i] = rows[i].cd;
        fit_line(x2, y, n, &f);                                   // (29)
        out->cd0 = f.a; out->cd1 = f.b; out->cd0_se = f.a_se; out->cd1_se = f.b_se;
        out->cd_rms = f.rms; out->cd_corr = f.corr;
        for (size_t i = 0; i < n; i++) y[i] = rows[i].kd_kgm2;
        fit_line(x1, y, n, &f);                                   // (30)
        out->kd0_kgm2 = f.a; out->kd1_kgm2 = f.b; out->kd0_se_kgm2 = f.a_se; out->kd1_se_kgm2 = f.b_se;
        out->kd_rms_kgm2 = f.rms; out->kd_corr = f.corr;
        out->n = (int)n;
    }
    free(x2);
    return st;
}

tb_status tb_adapt_table_read(const char *path, tb_adapt_row **rows, size_t *n)
{
    *rows = NULL;
    *n = 0;
    tb_csv c;
    tb_status st = tb_csv_open(&c, path);
    if (st) return st;
    int cb = tb_csv_col(&c, "bias_deg"), cc = tb_csv_col(&c, "cd"), ck = tb_csv_col(&c, "kd");
    for (int i = 0; i < c.ncol && st == TB_OK; i++)
        if (i != cb && i != cc && i != ck)
            st = tb_fail(TB_ERR_INPUT, "%s:%d: unknown column '%s' (expected bias_deg, cd, kd)", path, c.line, c.names[i]);
    if (st == TB_OK && (cb < 0 || cc < 0 || ck < 0))
        st = tb_fail(TB_ERR_INPUT, "%s:%d: columns bias_deg, cd, kd are required", path, c.line);
    size_t cap = 0;
    bool eof = false;
    while (st == TB_OK) {
        if ((st = tb_csv_next(&c, &eof)) || eof) break;
        if (*n == cap) {
            cap = cap ? 2 * cap : 16;
            tb_adapt_row *r = realloc(*rows, cap * sizeof *r);
            if (!r) { st = tb_fail(TB_ERR_NOMEM, "%s: out of memory", path); break; }
            *rows = r;
        }
        tb_adapt_row *r = &(*rows)[*n];
        if ((st = tb_csv_num(&c, cb, false, &r->bias_deg)) || (st = tb_csv_num(&c, cc, false, &r->cd)) ||
            (st = tb_csv_num(&c, ck, false, &r->kd_kgm2)))
            break;
        // Drag coefficients are positive; a sign slip would give a law without a word.
        if (!(r->cd > 0) || !(r->kd_kgm2 > 0) || !(fabs(r->bias_deg) < 90)) {
            st = tb_fail(TB_ERR_INPUT, "%s:%d: need cd > 0, kd > 0 and |bias_deg| < 90, got bias %g, cd %g, kd %g", path, c.line,
                         r->bias_deg, r->cd, r->kd_kgm2);
            break;
        }
        (*n)++;
    }
    if (st == TB_OK && *n == 0) st = tb_fail(TB_ERR_INPUT, "%s: no data rows", path);
    tb_csv_close(&c);
    if (st) { free(*rows); *rows = NULL; *n = 0; }
    return st;
}

// ---------------------------------------------------------------------------
// Targets

tb_target_steady tb_target_from_summary(const tb_summary_row *r)
{
    tb_target_steady t;
    t.pat = tb_pattern_deg(r->bias_deg, r->amp_deg, r->freq_hz);
    t.radius_m = r->radius_m;
    t.radius_sd_m = r->radius_sd_m;
    t.period_s = r->period_s;
    t.period_sd_s = r->period_sd_s;
    t.beta0_rad = r->beta0_rad;
    t.speed_mps = isnan(r->radius_m) ? r->speed_mps : NAN;
    return t;
}

// A skipped trial's reason, kept in t->skipped.
static tb_status skip(tb_traj_targets *t, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static tb_status skip(tb_traj_targets *t, const char *fmt, ...)
{
    char buf[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    if (!(t->skipped[t->nskip] = strdup(buf))) return tb_fail(TB_ERR_NOMEM, "identify: out of memory");
    t->nskip++;
    return TB_OK;
}

tb_status tb_traj_targets_read(const tb_manifest *m, tb_traj_targets *out)
{
    memset(out, 0, sizeof *out);
    out->traj = calloc(m->n + 1, sizeof *out->traj);
    out->target = calloc(m->n + 1, sizeof *out->target);
    out->skipped = calloc(m->n + 1, sizeof *out->skipped);
    if (!out->traj || !out->target || !out->skipped) return tb_fail(TB_ERR_NOMEM, "identify: out of memory");
    tb_status st = TB_OK;
    for (size_t i = 0; st == TB_OK && i < m->n; i++) {
        const tb_trial *t = &m->trials[i];
        if (t->is_video) {
            st = skip(out, "%s: video source: run tailbeat batch first and fit its outputs", t->id);
            continue;
        }
        tb_traj *tr = &out->traj[out->n];
        if (tb_trial_read_traj(t, tr)) { st = skip(out, "%s", tb_last_error()); continue; }
        tb_pattern p = tb_pattern_deg(t->bias_deg, t->amp_deg, t->freq_hz);
        p.phase_rad = t->phase_deg * M_PI / 180;
        out->target[out->n] = (tb_target_traj){tr, p, t->t_start_s, NAN, TB_ALIGN_PATH};
        out->n++;
    }
    return st;
}

void tb_traj_targets_free(tb_traj_targets *t)
{
    for (size_t i = 0; t->traj && i < t->n; i++) tb_traj_free(&t->traj[i]);
    for (int i = 0; t->skipped && i < t->nskip; i++) free(t->skipped[i]);
    free(t->traj);
    free(t->target);
    free(t->skipped);
    memset(t, 0, sizeof *t);
}

// Index of the first valid sample at or after t_start, and one past the last
// inside the window.
static void traj_window(const tb_target_traj *t, size_t *i0, size_t *i1)
{
    const tb_traj *tr = t->traj;
    const double *ts = tr->col[TB_COL_T];
    size_t a = 0;
    while (a < tr->n && (ts[a] < t->t_start_s - 1e-9 || !tb_traj_valid(tr, a))) a++;
    size_t b = a;
    while (b < tr->n && !(ts[b] > t->t_end_s)) b++; // NaN t_end: to the end
    *i0 = a;
    *i1 = b;
}

static double col_at(const tb_traj *tr, tb_col c, size_t i)
{
    return tr->col[c] ? tr->col[c][i] : NAN;
}

// A trajectory prediction made ready: the model, its output grid (simulation
// time, twice as fine as the samples, at most 1/60 s) and initial state,
// and the samples' window. tb_predict_traj integrates it and places the
// model's path on the samples; the sensitivity Jacobian integrates it with
// forward sensitivities and places the path moved along each of them.
typedef struct traj_setup {
    tb_model m;
    size_t i0, i1;            // samples in the window
    size_t nout;              // output grid t0 + k dt, k < nout (simulation time)
    double t0, dt;
    double y0[TB_NSTATE_MAX]; // initial state, body velocities relative to the water
    double rtol;
    bool have_psi;            // the file has headings: the model starts at the measured pose, no alignment
} traj_setup;

static tb_status traj_prepare(const tb_robot *robot, const tb_model_opts *mopts, const tb_target_traj *t, double rtol,
                              traj_setup *q)
{
    const tb_traj *tr = t->traj;
    traj_window(t, &q->i0, &q->i1);
    const size_t i0 = q->i0, i1 = q->i1;
    if (i1 < i0 + 2) return tb_fail(TB_ERR_INPUT, "trajectory: fewer than 2 valid samples after t_start = %g s", t->t_start_s);
    const double *T = tr->col[TB_COL_T], *X = tr->col[TB_COL_X], *Y = tr->col[TB_COL_Y];
    tb_status st = tb_model_init(&q->m, robot, &t->pat, mopts);
    if (st) return st;
    const tb_model *m = &q->m;
    double psi0 = col_at(tr, TB_COL_PSI, i0);
    q->have_psi = isfinite(psi0);
    q->rtol = rtol > 0 ? rtol : 1e-8;
    double scale = m->opts.fx.timebase_scale;
    // Simulation time is measured from the first tail beat (25).
    double t0 = (T[i0] - t->t_start_s) * scale, t1 = (T[i1 - 1] - t->t_start_s) * scale;
    double dt_meas = (T[i1 - 1] - T[i0]) / (double)(i1 - i0 - 1);
    double dt = fmin(dt_meas, 1.0 / 30) * 0.5 * scale;
    if (!(t1 > t0) || !(dt > 0)) return tb_fail(TB_ERR_INPUT, "trajectory: empty time window");
    t1 += dt; // the last sample inside the output
    double nout = floor((t1 - t0) / dt + 1e-9) + 1;
    if (nout > 5e7) return tb_fail(TB_ERR_INPUT, "trajectory: %g output samples is too many", nout);
    q->t0 = t0;
    q->dt = dt;
    q->nout = (size_t)nout;
    // Without a measured state the robot starts at rest in the water (moving
    // with the current) at the origin, and is aligned below.
    double *y = q->y0;
    memset(q->y0, 0, sizeof q->y0);
    y[2] = q->have_psi ? psi0 : 0;
    const double cx = m->opts.fx.current_vx_mps, cy = m->opts.fx.current_vy_mps;
    double cp = cos(y[2]), sp = sin(y[2]);
    if (q->have_psi) {
        y[0] = X[i0];
        y[1] = Y[i0];
        double u = col_at(tr, TB_COL_U, i0), v = col_at(tr, TB_COL_V, i0), r = col_at(tr, TB_COL_R, i0);
        if (isfinite(u) && isfinite(v) && isfinite(r)) { // over the ground: relative to the water
            y[3] = u - (cp * cx + sp * cy);
            y[4] = v - (-sp * cx + cp * cy);
            y[5] = r;
        }
    }
    if (m->nstate == 7) y[6] = m->alpha0_eff;
    for (int i = 0; i < m->nstate; i++)
        if (!isfinite(y[i])) return tb_fail(TB_ERR_INPUT, "trajectory: initial state component %d is not finite", i);
    return TB_OK;
}

static void traj_grid(const traj_setup *q, double *ts)
{
    for (size_t k = 0; k < q->nout; k++) ts[k] = q->t0 + (double)k * q->dt;
}

// The states ys (nout x nstate) on the output grid ts.
static tb_status traj_integrate(const traj_setup *q, const double *ts, double *ys)
{
    const tb_model *m = &q->m;
    tb_integrator *it = NULL;
    tb_status st = tb_integrator_create(m, q->rtol, q->rtol * 1e-2, &it);
    double y1[TB_NSTATE_MAX];
    if (st == TB_OK) st = tb_integrator_run(it, q->t0, q->y0, ts[q->nout - 1], y1, (int)q->nout, ts, ys);
    tb_integrator_destroy(it);
    for (size_t k = 0; k < q->nout * (size_t)m->nstate && st == TB_OK; k++)
        if (!isfinite(ys[k])) st = tb_fail(TB_ERR_SOLVER, "sim: state not finite at t = %g s", ts[k / (size_t)m->nstate]);
    if (st) {
        char where[160];
        snprintf(where, sizeof where, "sim (pattern bias %g deg, amplitude %g deg, %g Hz)", m->pat.bias_rad * 180 / M_PI,
                 m->pat.amp_rad * 180 / M_PI, m->pat.freq_hz);
        tb_error_prefix(where);
    }
    return st;
}

// Places the model's path sx, sy (stride apart on the output grid ts) on
// the measured samples: linear interpolation at the measured times, then,
// without measured headings, the alignment of t->align, for a current
// (cx, cy) (m/s; the model's, or moved with a Jacobian column's). xs, ys (traj->n)
// are NaN outside the window and where a sample is missing.
static void traj_place(const tb_target_traj *t, const traj_setup *q, const double *ts, const double *sx, const double *sy,
                       size_t stride, double cx, double cy, double *xs, double *ys)
{
    const tb_traj *tr = t->traj;
    const size_t i0 = q->i0, i1 = q->i1, n = q->nout;
    const double *T = tr->col[TB_COL_T], *X = tr->col[TB_COL_X], *Y = tr->col[TB_COL_Y];
    const double scale = q->m.opts.fx.timebase_scale;
    for (size_t i = 0; i < tr->n; i++) xs[i] = ys[i] = NAN;
    double t_rec0 = ts[0] / scale, dts = ts[1] / scale - ts[0] / scale; // recorded time
    for (size_t i = i0; i < i1; i++) {
        if (!tb_traj_valid(tr, i)) continue;
        double s = (T[i] - t->t_start_s - t_rec0) / dts;
        if (s < 0) s = 0;
        size_t k = (size_t)s;
        if (k >= n - 1) { k = n - 2; s = (double)k + 1; }
        double w = s - (double)k;
        xs[i] = (1 - w) * sx[k * stride] + w * sx[(k + 1) * stride];
        ys[i] = (1 - w) * sy[k * stride] + w * sy[(k + 1) * stride];
    }
    if (q->have_psi) return;
    // The alignment turns the path through the water, not the current's
    // drift (cx, cy) tau (tau: simulation time since t_start), which has its
    // own direction over the ground: each position is split into the two,
    // the water path turned and the drift added back.
#define DRIFT_X(i) (cx * (T[i] - t->t_start_s) * scale)
#define DRIFT_Y(i) (cy * (T[i] - t->t_start_s) * scale)
    if (t->align == TB_ALIGN_START) {
        // The measured start: the robot at rest before its first tail beat.
        double px0 = 0, py0 = 0, ns = 0;
        for (size_t i = 0; i <= i0; i++)
            if (tb_traj_valid(tr, i) && T[i] <= t->t_start_s + 1e-9) { px0 += X[i]; py0 += Y[i]; ns++; }
        if (ns == 0) { px0 = X[i0]; py0 = Y[i0]; ns = 1; }
        px0 /= ns;
        py0 /= ns;
        // Heading: the measured chord (less the drift) from the start to the
        // first sample 10 cm away, against the model's chord through the
        // water over the same time.
        size_t k = i1 - 1;
        for (size_t i = i0 + 1; i < i1; i++)
            if (tb_traj_valid(tr, i) && hypot(X[i] - px0, Y[i] - py0) >= 0.10) { k = i; break; }
        while (k > i0 && (!tb_traj_valid(tr, k) || isnan(xs[k]))) k--;
        double am = atan2(Y[k] - DRIFT_Y(k) - py0 + DRIFT_Y(i0), X[k] - DRIFT_X(k) - px0 + DRIFT_X(i0));
        double as = atan2(ys[k] - DRIFT_Y(k) - ys[i0] + DRIFT_Y(i0), xs[k] - DRIFT_X(k) - xs[i0] + DRIFT_X(i0));
        double th = k > i0 && isfinite(as) ? am - as : 0, c = cos(th), s = sin(th);
        double bx = xs[i0] - DRIFT_X(i0), by = ys[i0] - DRIFT_Y(i0);
        for (size_t i = i0; i < i1; i++) {
            if (isnan(xs[i])) continue;
            double dx = xs[i] - DRIFT_X(i) - bx, dy = ys[i] - DRIFT_Y(i) - by;
            xs[i] = px0 + c * dx - s * dy + DRIFT_X(i) - DRIFT_X(i0);
            ys[i] = py0 + s * dx + c * dy + DRIFT_Y(i) - DRIFT_Y(i0);
        }
        return;
    }
    // Align the start: a rigid least-squares registration (rotation and
    // translation) of the model's path through the water onto the measured
    // one less the drift, over the window, so that neither the noise of the
    // first fix nor an unknown initial heading biases the comparison.
    double ax = 0, ay = 0, mx = 0, my = 0, cnt = 0;
    for (size_t i = i0; i < i1; i++) {
        if (isnan(xs[i])) continue;
        ax += xs[i] - DRIFT_X(i); ay += ys[i] - DRIFT_Y(i); mx += X[i] - DRIFT_X(i); my += Y[i] - DRIFT_Y(i); cnt++;
    }
    ax /= cnt; ay /= cnt; mx /= cnt; my /= cnt;
    double sxy = 0, sdot = 0;
    for (size_t i = i0; i < i1; i++) {
        if (isnan(xs[i])) continue;
        double dx = xs[i] - DRIFT_X(i) - ax, dy = ys[i] - DRIFT_Y(i) - ay;
        double ex = X[i] - DRIFT_X(i) - mx, ey = Y[i] - DRIFT_Y(i) - my;
        sdot += dx * ex + dy * ey;
        sxy += dx * ey - dy * ex;
    }
    double th = sxy == 0 && sdot == 0 ? 0 : atan2(sxy, sdot), c = cos(th), s = sin(th);
    for (size_t i = i0; i < i1; i++) {
        if (isnan(xs[i])) continue;
        double dx = xs[i] - DRIFT_X(i) - ax, dy = ys[i] - DRIFT_Y(i) - ay;
        xs[i] = mx + c * dx - s * dy + DRIFT_X(i);
        ys[i] = my + s * dx + c * dy + DRIFT_Y(i);
    }
#undef DRIFT_X
#undef DRIFT_Y
}

tb_status tb_predict_traj(const tb_robot *robot, const tb_model_opts *mopts, const tb_target_traj *t, double rtol,
                          double *xs, double *ys)
{
    for (size_t i = 0; i < t->traj->n; i++) xs[i] = ys[i] = NAN;
    traj_setup q;
    tb_status st = traj_prepare(robot, mopts, t, rtol, &q);
    if (st) return st;
    const size_t ns = (size_t)q.m.nstate;
    double *ts = malloc(q.nout * (ns + 1) * sizeof *ts), *yy = ts ? ts + q.nout : NULL;
    if (!ts) return tb_fail(TB_ERR_NOMEM, "trajectory: out of memory for %zu samples", q.nout);
    traj_grid(&q, ts);
    st = traj_integrate(&q, ts, yy);
    if (st == TB_OK) traj_place(t, &q, ts, yy, yy + 1, ns, q.m.opts.fx.current_vx_mps, q.m.opts.fx.current_vy_mps, xs, ys);
    free(ts);
    return st;
}

// ---------------------------------------------------------------------------
// Nonlinear least squares

tb_fit_opts tb_fit_opts_default(void)
{
    tb_fit_opts o;
    memset(&o, 0, sizeof o);
    for (int i = 0; i < TB_FIT_MAX_PARAM; i++) o.lo[i] = o.hi[i] = NAN;
    o.model = tb_model_opts_default();
    o.weight = TB_WEIGHT_RELATIVE;
    o.pos_sd_m = 0.01;
    o.starts = 1;
    o.spread = 0.7;
    o.seed = 1;
    o.max_iter = 60;
    o.rtol = 1e-9;
    o.quiet = true;
    o.threads = 2;
    return o;
}

tb_status tb_fit_opts_add(tb_fit_opts *o, const char *name)
{
    const param_def *d = find_param(name);
    if (!d) return tb_fail(TB_ERR_INPUT, "unknown parameter '%s' (see tailbeat identify fit --list-params)", name);
    if (o->nparam >= TB_FIT_MAX_PARAM) return tb_fail(TB_ERR_INPUT, "at most %d parameters can be fitted", TB_FIT_MAX_PARAM);
    for (int i = 0; i < o->nparam; i++)
        if (strcmp(o->param[i], d->name) == 0) return tb_fail(TB_ERR_INPUT, "parameter '%s' given twice", name);
    o->param[o->nparam] = d->name;
    o->lo[o->nparam] = d->lo;
    o->hi[o->nparam] = NAN;
    o->nparam++;
    return TB_OK;
}

typedef struct fit_ctx {
    const tb_fit_opts *o;
    tb_robot work;
    tb_model_opts mo;
    double *ref[TB_FIT_MAX_PARAM];
    const tb_target_steady *st;
    size_t nst;
    const tb_target_traj *tt;
    size_t ntt;
    // predictions of the last evaluation (when record)
    double *pred;         // nst * 4: radius, period, beta0, speed
    int record;
    int failures;
    size_t nst_rows;      // steady rows, then traj_nrows[k] rows of each trajectory target, from row traj_row0[k]
    size_t *traj_nrows, *traj_row0;
    double h_df;          // forward-difference step (relative, in z)
    long nsim_jac;        // trajectory simulations for Jacobians (a sensitivity solve counts as one)
    int jac_fallbacks;    // sensitivity solves that failed (forward differences instead)
    struct fit_ws *ws;    // one per thread for the trajectory targets
    int nws;
} fit_ctx;

// A thread's own copy of the parameters (set from c->work and c->mo before
// each parallel pass), its references into them, scratch and counters.
typedef struct fit_ws {
    tb_robot work;
    tb_model_opts mo;
    double *ref[TB_FIT_MAX_PARAM];
    double *xs, *ys;      // max trajectory length each
    int failures;
    long nsim_jac;
    int jac_fallbacks;
} fit_ws;

static double to_p(double z, double lo, double hi)
{
    if (isfinite(lo) && isfinite(hi)) return lo + (hi - lo) / (1 + exp(-z));
    if (isfinite(lo)) return lo + exp(z);
    if (isfinite(hi)) return hi - exp(z);
    return z;
}

static double to_z(double p, double lo, double hi)
{
    if (isfinite(lo) && isfinite(hi)) return log((p - lo) / (hi - p));
    if (isfinite(lo)) return log(p - lo);
    if (isfinite(hi)) return log(hi - p);
    return p;
}

static double dp_dz(double p, double lo, double hi)
{
    if (isfinite(lo) && isfinite(hi)) return (p - lo) * (hi - p) / (hi - lo);
    if (isfinite(lo)) return p - lo;
    if (isfinite(hi)) return hi - p;
    return 1;
}

// True when p sits on a bound (to within what the transform can resolve).
static bool at_bound(double p, double lo, double hi)
{
    double w = isfinite(lo) && isfinite(hi) ? 1e-6 * (hi - lo) : 1e-6 * fmax(fabs(p), 1e-12);
    return (isfinite(lo) && p - lo <= w) || (isfinite(hi) && hi - p <= w);
}

// Moves p strictly inside the bounds.
static double inside(double p, double lo, double hi)
{
    double w = isfinite(lo) && isfinite(hi) ? 1e-3 * (hi - lo) : 1e-3 * fmax(fabs(p), 1e-6);
    if (isfinite(lo) && p <= lo) p = lo + (isfinite(hi) ? w : fmax(1e-3 * fabs(lo), 1e-9));
    if (isfinite(hi) && p >= hi) p = hi - (isfinite(lo) ? w : fmax(1e-3 * fabs(hi), 1e-9));
    return p;
}

// Counts the rows: c->nst_rows steady ones, then c->traj_nrows[k] of each
// trajectory target; returns the total.
static int count_residuals(fit_ctx *c)
{
    size_t n = 0;
    for (size_t i = 0; i < c->nst; i++) {
        const tb_target_steady *t = &c->st[i];
        n += (size_t)(isfinite(t->radius_m) + isfinite(t->period_s) + isfinite(t->beta0_rad) + isfinite(t->speed_mps));
    }
    c->nst_rows = n;
    for (size_t k = 0; k < c->ntt; k++) {
        size_t i0, i1, m = 0;
        traj_window(&c->tt[k], &i0, &i1);
        for (size_t i = i0; i < i1; i++) m += 2 * tb_traj_valid(c->tt[k].traj, i);
        c->traj_nrows[k] = m;
        c->traj_row0[k] = n;
        n += m;
    }
    return (int)n;
}

static double wres(const fit_ctx *c, double model, double meas, double sd)
{
    if (!isfinite(model)) return 10; // a failed or straight prediction: large, bounded penalty
    double s = c->o->weight == TB_WEIGHT_SD && sd > 0 ? sd : fabs(meas);
    return (model - meas) / s;
}

static void set_params(fit_ctx *c, const gsl_vector *z)
{
    const tb_fit_opts *o = c->o;
    for (int j = 0; j < o->nparam; j++) *c->ref[j] = to_p(gsl_vector_get(z, (size_t)j), o->lo[j], o->hi[j]);
}

// The steady rows (radius, period, beta0, speed of each steady target) at
// the parameters in c->work and c->mo, from f[r]; returns the next row.
static size_t steady_rows(fit_ctx *c, gsl_vector *f, size_t r)
{
    const tb_fit_opts *o = c->o;
    tb_steady_opts so = tb_steady_opts_default();
    so.rtol = o->rtol;
    so.atol = o->rtol * 1e-2;
    so.newton_tol = fmax(1e-10, o->rtol);
    for (size_t i = 0; i < c->nst; i++) {
        const tb_target_steady *t = &c->st[i];
        tb_model m;
        tb_steady s;
        bool ok = tb_model_init(&m, &c->work, &t->pat, &c->mo) == TB_OK && tb_steady_solve(&m, &so, &s) == TB_OK;
        if (!ok) { c->failures++; memset(&s, 0, sizeof s); s.radius_m = s.period_s = s.beta0_rad = s.speed_mps = NAN; }
        double rad = ok && !s.straight ? s.radius_m : NAN, per = ok && !s.straight ? s.period_s : NAN;
        if (c->record) {
            c->pred[4 * i + 0] = rad;
            c->pred[4 * i + 1] = per;
            c->pred[4 * i + 2] = ok ? s.beta0_rad : NAN;
            c->pred[4 * i + 3] = ok ? s.speed_mps : NAN;
        }
        if (isfinite(t->radius_m)) gsl_vector_set(f, r++, wres(c, rad, t->radius_m, t->radius_sd_m));
        if (isfinite(t->period_s)) gsl_vector_set(f, r++, wres(c, per, t->period_s, t->period_sd_s));
        if (isfinite(t->beta0_rad)) gsl_vector_set(f, r++, wres(c, ok ? s.beta0_rad : NAN, t->beta0_rad, NAN));
        if (isfinite(t->speed_mps)) gsl_vector_set(f, r++, wres(c, ok ? s.speed_mps : NAN, t->speed_mps, NAN));
    }
    return r;
}

// The rows of trajectory target k (x, y of each valid sample in its window,
// in units of pos_sd_m) of a placed prediction xs, ys (NaN: the failed or
// missing prediction's penalty), from f[r]; returns the next row.
static size_t traj_rows(const fit_ctx *c, size_t k, const double *xs, const double *ys, gsl_vector *f, size_t r)
{
    const tb_target_traj *t = &c->tt[k];
    size_t i0, i1;
    traj_window(t, &i0, &i1);
    const double *X = t->traj->col[TB_COL_X], *Y = t->traj->col[TB_COL_Y], sd = c->o->pos_sd_m;
    for (size_t i = i0; i < i1; i++) {
        if (!tb_traj_valid(t->traj, i)) continue;
        double ex = xs ? (xs[i] - X[i]) / sd : NAN, ey = ys ? (ys[i] - Y[i]) / sd : NAN;
        gsl_vector_set(f, r++, isfinite(ex) ? ex : 100);
        gsl_vector_set(f, r++, isfinite(ey) ? ey : 100);
    }
    return r;
}

static void traj_pass_run(fit_ctx *c, const gsl_vector *z, gsl_vector *f, gsl_matrix *J);

static int residuals(const gsl_vector *z, void *data, gsl_vector *f)
{
    fit_ctx *c = data;
    set_params(c, z);
    steady_rows(c, f, 0);
    if (c->ntt) traj_pass_run(c, z, f, NULL);
    return GSL_SUCCESS;
}

// The forward-difference step of parameter j at z, as GSL's own Jacobian
// takes it.
static double fd_step(const fit_ctx *c, double zj)
{
    double h = c->h_df * fabs(zj);
    return h > 0 ? h : c->h_df;
}

// Columns of trajectory target k's rows (from row r0, nr of them) by
// forward differences of whole simulations, for the parameters marked in
// fd[] (all when fd is NULL); the base prediction is simulated again.
static void traj_jac_fd(const fit_ctx *c, fit_ws *w, const gsl_vector *z, size_t k, const bool *fd, size_t r0, size_t nr,
                        gsl_matrix *J)
{
    const tb_fit_opts *o = c->o;
    gsl_vector *f0 = gsl_vector_alloc(nr), *f1 = gsl_vector_alloc(nr);
    gsl_vector_view col;
    if (!f0 || !f1) goto done;
    bool ok = tb_predict_traj(&w->work, &w->mo, &c->tt[k], o->rtol, w->xs, w->ys) == TB_OK;
    traj_rows(c, k, ok ? w->xs : NULL, ok ? w->ys : NULL, f0, 0);
    for (int j = 0; j < o->nparam; j++) {
        if (fd && !fd[j]) continue;
        double zj = gsl_vector_get(z, (size_t)j), h = fd_step(c, zj);
        *w->ref[j] = to_p(zj + h, o->lo[j], o->hi[j]);
        ok = tb_predict_traj(&w->work, &w->mo, &c->tt[k], o->rtol, w->xs, w->ys) == TB_OK;
        traj_rows(c, k, ok ? w->xs : NULL, ok ? w->ys : NULL, f1, 0);
        *w->ref[j] = to_p(zj, o->lo[j], o->hi[j]);
        w->nsim_jac++;
        col = gsl_matrix_subcolumn(J, (size_t)j, r0, nr);
        for (size_t i = 0; i < nr; i++) gsl_vector_set(&col.vector, i, (gsl_vector_get(f1, i) - gsl_vector_get(f0, i)) / h);
    }
    w->nsim_jac++;
done:
    gsl_vector_free(f0);
    gsl_vector_free(f1);
}

// Columns of trajectory target k's rows by one CVODES forward-sensitivity
// solve for every parameter j (kind TB_SENS_MODEL: the models at z_j +- h_j,
// and the initial sensitivities of the initial state), then for each column
// a central difference of the (algebraic) interpolation and alignment along
// its sensitivity: the path moved by +- h_j dX/dz_j. A parameter that moves
// the output grid (the timebase) or the model's states has its column by
// forward differences; a failed solve, all of them.
static void traj_jac_sens(const fit_ctx *c, fit_ws *w, const gsl_vector *z, size_t k, size_t r0, size_t nr, gsl_matrix *J)
{
    const tb_fit_opts *o = c->o;
    const int np = o->nparam;
    const tb_target_traj *t = &c->tt[k];
    traj_setup q, qp[TB_FIT_MAX_PARAM], qm;
    tb_sens_param par[TB_FIT_MAX_PARAM];
    bool fd[TB_FIT_MAX_PARAM] = {false};
    int col[TB_FIT_MAX_PARAM], nsens = 0, nfd = 0;
    double h[TB_FIT_MAX_PARAM], yS0[TB_FIT_MAX_PARAM * TB_NSTATE_MAX], dcx[TB_FIT_MAX_PARAM], dcy[TB_FIT_MAX_PARAM];
    tb_model mm[TB_FIT_MAX_PARAM];
    if (traj_prepare(&w->work, &w->mo, t, o->rtol, &q)) { traj_jac_fd(c, w, z, k, NULL, r0, nr, J); return; }
    const int ns = q.m.nstate;
    for (int j = 0; j < np; j++) {
        double zj = gsl_vector_get(z, (size_t)j);
        h[j] = 1e-5 * fmax(1, fabs(zj));
        *w->ref[j] = to_p(zj + h[j], o->lo[j], o->hi[j]);
        bool okp = traj_prepare(&w->work, &w->mo, t, o->rtol, &qp[nsens]) == TB_OK;
        *w->ref[j] = to_p(zj - h[j], o->lo[j], o->hi[j]);
        bool okm = traj_prepare(&w->work, &w->mo, t, o->rtol, &qm) == TB_OK;
        *w->ref[j] = to_p(zj, o->lo[j], o->hi[j]);
        bool same = okp && okm && qp[nsens].m.nstate == ns && qm.m.nstate == ns && qp[nsens].nout == q.nout &&
                    qm.nout == q.nout && qp[nsens].t0 == q.t0 && qm.t0 == q.t0 && qp[nsens].dt == q.dt && qm.dt == q.dt;
        if (!same) { fd[j] = true; nfd++; continue; }
        mm[nsens] = qm.m;
        dcx[nsens] = (qp[nsens].m.opts.fx.current_vx_mps - qm.m.opts.fx.current_vx_mps) / (2 * h[j]);
        dcy[nsens] = (qp[nsens].m.opts.fx.current_vy_mps - qm.m.opts.fx.current_vy_mps) / (2 * h[j]);
        for (int i = 0; i < ns; i++) yS0[nsens * ns + i] = (qp[nsens].y0[i] - qm.y0[i]) / (2 * h[j]);
        col[nsens++] = j;
    }
    for (int s = 0; s < nsens; s++)
        par[s] = (tb_sens_param){.kind = TB_SENS_MODEL, .scale = 1, .model_plus = &qp[s].m, .model_minus = &mm[s], .h = h[col[s]]};
    const size_t n = q.nout, nt = t->traj->n;
    double *ts = malloc(n * (1 + 2 * (size_t)ns + (size_t)nsens * (size_t)ns) * sizeof *ts);
    double *ys = ts ? ts + n : NULL, *path = ys ? ys + n * (size_t)ns : NULL, *dys = path ? path + n * (size_t)ns : NULL;
    double *pl = malloc(4 * nt * sizeof *pl);
    gsl_vector *fp = gsl_vector_alloc(nr), *fm = gsl_vector_alloc(nr);
    tb_integrator *it = NULL;
    tb_status st = ts && pl && fp && fm ? TB_OK : tb_fail(TB_ERR_NOMEM, "fit: out of memory for a Jacobian");
    if (st == TB_OK && nsens) {
        traj_grid(&q, ts);
        st = tb_integrator_create(&q.m, q.rtol, q.rtol * 1e-2, &it);
        if (st == TB_OK) {
            tb_integrator_set_sens_errcon(it, false); // a Jacobian needs no error control of its own
            st = tb_integrator_run_sens0(it, q.t0, q.y0, yS0, (int)n, ts, ys, nsens, par, dys);
        }
        tb_integrator_destroy(it);
        w->nsim_jac++;
    }
    for (int s = 0; s < nsens && st == TB_OK; s++) {
        const int j = col[s];
        for (int sign = 0; sign < 2; sign++) {
            double step = sign ? -h[j] : h[j];
            for (size_t i = 0; i < n; i++) { // the path (x, y) moved along the sensitivity
                const double *d = dys + (i * (size_t)nsens + (size_t)s) * ns;
                path[2 * i] = ys[i * ns] + step * d[0];
                path[2 * i + 1] = ys[i * ns + 1] + step * d[1];
            }
            traj_place(t, &q, ts, path, path + 1, 2, q.m.opts.fx.current_vx_mps + step * dcx[s],
                       q.m.opts.fx.current_vy_mps + step * dcy[s], pl, pl + nt);
            traj_rows(c, k, pl, pl + nt, sign ? fm : fp, 0);
        }
        gsl_vector_view cv = gsl_matrix_subcolumn(J, (size_t)j, r0, nr);
        for (size_t i = 0; i < nr; i++) {
            double a = gsl_vector_get(fp, i), b = gsl_vector_get(fm, i);
            // A penalised row (no prediction there) has no slope.
            gsl_vector_set(&cv.vector, i, a == 100 || b == 100 ? 0 : (a - b) / (2 * h[j]));
        }
    }
    free(ts);
    free(pl);
    gsl_vector_free(fp);
    gsl_vector_free(fm);
    if (st) {
        w->jac_fallbacks++;
        traj_jac_fd(c, w, z, k, NULL, r0, nr, J);
    } else if (nfd) {
        traj_jac_fd(c, w, z, k, fd, r0, nr, J);
    }
}

// The Jacobian (GSL's df): the steady rows by forward differences (a
// periodic orbit's Newton solve has no sensitivities here), the trajectory
// rows by CVODES forward sensitivities, or by forward differences with
// jacobian_fd.
static int jacobian(const gsl_vector *z, void *data, gsl_matrix *J)
{
    fit_ctx *c = data;
    const tb_fit_opts *o = c->o;
    set_params(c, z);
    size_t nst = 0;
    if (c->nst) {
        gsl_vector *f0 = gsl_vector_alloc(c->nst_rows), *f1 = gsl_vector_alloc(c->nst_rows);
        if (!f0 || !f1) { gsl_vector_free(f0); gsl_vector_free(f1); return GSL_ENOMEM; }
        nst = steady_rows(c, f0, 0);
        for (int j = 0; j < o->nparam; j++) {
            double zj = gsl_vector_get(z, (size_t)j), h = fd_step(c, zj);
            *c->ref[j] = to_p(zj + h, o->lo[j], o->hi[j]);
            steady_rows(c, f1, 0);
            *c->ref[j] = to_p(zj, o->lo[j], o->hi[j]);
            for (size_t i = 0; i < nst; i++) gsl_matrix_set(J, i, (size_t)j, (gsl_vector_get(f1, i) - gsl_vector_get(f0, i)) / h);
        }
        gsl_vector_free(f0);
        gsl_vector_free(f1);
    }
    if (c->ntt) traj_pass_run(c, z, NULL, J);
    return GSL_SUCCESS;
}

// A pass over the trajectory targets on c->nws threads, each with its own
// workspace: their residual rows into f (J NULL) or their Jacobian rows
// into J. Every target writes its own rows, so the result does not depend
// on the threads.
typedef struct traj_pass {
    fit_ctx *c;
    const gsl_vector *z;
    gsl_vector *f;
    gsl_matrix *J;
} traj_pass;

static void traj_one(void *ctx, int wi, int k)
{
    const traj_pass *p = ctx;
    const fit_ctx *c = p->c;
    fit_ws *w = &c->ws[wi];
    const size_t kk = (size_t)k;
    if (!p->J) {
        bool ok = tb_predict_traj(&w->work, &w->mo, &c->tt[kk], c->o->rtol, w->xs, w->ys) == TB_OK;
        if (!ok) w->failures++;
        traj_rows(c, kk, ok ? w->xs : NULL, ok ? w->ys : NULL, p->f, c->traj_row0[kk]);
    } else if (c->o->jacobian_fd) {
        traj_jac_fd(c, w, p->z, kk, NULL, c->traj_row0[kk], c->traj_nrows[kk], p->J);
    } else {
        traj_jac_sens(c, w, p->z, kk, c->traj_row0[kk], c->traj_nrows[kk], p->J);
    }
}

static void traj_pass_run(fit_ctx *c, const gsl_vector *z, gsl_vector *f, gsl_matrix *J)
{
    traj_pass p = {.c = c, .z = z, .f = f, .J = J};
    for (int t = 0; t < c->nws; t++) {
        c->ws[t].work = c->work; // the parameters at z (the references stay valid)
        c->ws[t].mo = c->mo;
    }
    tb_parallel_for((int)c->ntt, c->nws, traj_one, &p);
    for (int t = 0; t < c->nws; t++) {
        fit_ws *w = &c->ws[t];
        c->failures += w->failures;
        c->nsim_jac += w->nsim_jac;
        c->jac_fallbacks += w->jac_fallbacks;
        w->failures = w->jac_fallbacks = 0;
        w->nsim_jac = 0;
    }
}

// Fit quality over the recorded predictions of the final evaluation.
static void quality(fit_ctx *c, tb_fit_result *res)
{
    double sr = 0, sp = 0, sb = 0, nr = 0, np = 0, nb = 0;
    double dr = 0, dp = 0, er = 0, ep = 0, rm = 0, pm = 0;
    for (size_t i = 0; i < c->nst; i++) {
        if (isfinite(c->st[i].radius_m)) { rm += c->st[i].radius_m; nr++; }
        if (isfinite(c->st[i].period_s)) { pm += c->st[i].period_s; np++; }
    }
    rm /= nr > 0 ? nr : 1;
    pm /= np > 0 ? np : 1;
    for (size_t i = 0; i < c->nst; i++) {
        const tb_target_steady *t = &c->st[i];
        const double *p = &c->pred[4 * i];
        if (isfinite(t->radius_m)) {
            double e = (p[0] - t->radius_m) / t->radius_m;
            sr += e * e;
            er += (p[0] - t->radius_m) * (p[0] - t->radius_m);
            dr += (t->radius_m - rm) * (t->radius_m - rm);
        }
        if (isfinite(t->period_s)) {
            double e = (p[1] - t->period_s) / t->period_s;
            sp += e * e;
            ep += (p[1] - t->period_s) * (p[1] - t->period_s);
            dp += (t->period_s - pm) * (t->period_s - pm);
        }
        if (isfinite(t->beta0_rad)) { double e = (p[2] - t->beta0_rad) / t->beta0_rad; sb += e * e; nb++; }
    }
    res->rms_radius_rel = nr > 0 ? sqrt(sr / nr) : NAN;
    res->rms_period_rel = np > 0 ? sqrt(sp / np) : NAN;
    res->rms_beta0_rel = nb > 0 ? sqrt(sb / nb) : NAN;
    double fr = nr >= 2 && dr > 0 ? 100 * (1 - sqrt(er / dr)) : NAN, fp = np >= 2 && dp > 0 ? 100 * (1 - sqrt(ep / dp)) : NAN;
    res->fit_pct = isfinite(fr) && isfinite(fp) ? 0.5 * (fr + fp) : isfinite(fr) ? fr : fp;
    res->rms_pos_m = NAN;
    if (c->ntt) {
        double se = 0, sd = 0, n = 0, *xs = c->ws[0].xs, *ys = c->ws[0].ys; // (serial: the first thread's scratch)
        for (size_t k = 0; k < c->ntt; k++) {
            const tb_target_traj *t = &c->tt[k];
            size_t i0, i1;
            traj_window(t, &i0, &i1);
            if (tb_predict_traj(&c->work, &c->mo, t, c->o->rtol, xs, ys)) continue;
            const double *X = t->traj->col[TB_COL_X], *Y = t->traj->col[TB_COL_Y];
            double mx = 0, my = 0, m = 0;
            for (size_t i = i0; i < i1; i++)
                if (tb_traj_valid(t->traj, i)) { mx += X[i]; my += Y[i]; m++; }
            if (m == 0) continue;
            mx /= m;
            my /= m;
            for (size_t i = i0; i < i1; i++) {
                if (!tb_traj_valid(t->traj, i) || isnan(xs[i])) continue;
                se += (xs[i] - X[i]) * (xs[i] - X[i]) + (ys[i] - Y[i]) * (ys[i] - Y[i]);
                sd += (X[i] - mx) * (X[i] - mx) + (Y[i] - my) * (Y[i] - my);
                n++;
            }
        }
        if (n > 0) {
            res->rms_pos_m = sqrt(se / n);
            res->fit_pct = sd > 0 ? 100 * (1 - sqrt(se / sd)) : NAN;
        }
    }
}

// Checks the request and points c at the parameters to fit; p0 their
// starting values (inside the bounds), *nres the number of residuals.
static tb_status fit_setup(fit_ctx *c, double *p0, int *nres)
{
    const tb_fit_opts *o = c->o;
    const int np = o->nparam;
    if (np < 1 || np > TB_FIT_MAX_PARAM) return tb_fail(TB_ERR_INPUT, "fit: 1 to %d parameters, got %d", TB_FIT_MAX_PARAM, np);
    if (o->starts < 1 || o->max_iter < 1 || !(o->rtol > 0) || !(o->pos_sd_m > 0))
        return tb_fail(TB_ERR_INPUT, "fit: starts, max_iter, rtol and pos_sd_m must be positive");
    for (int j = 0; j < np; j++) {
        if (!(c->ref[j] = tb_param_ref(o->param[j], &c->work, &c->mo.fx)))
            return tb_fail(TB_ERR_INPUT, "fit: unknown parameter '%s'", o->param[j]);
        for (int k = 0; k < j; k++)
            if (c->ref[k] == c->ref[j]) return tb_fail(TB_ERR_INPUT, "fit: parameter '%s' given twice", o->param[j]);
        if (!isfinite(*c->ref[j]))
            return tb_fail(TB_ERR_INPUT, "fit: parameter '%s' has no starting value (NaN): set it in the robot file", o->param[j]);
        if (isfinite(o->lo[j]) && isfinite(o->hi[j]) && !(o->hi[j] > o->lo[j]))
            return tb_fail(TB_ERR_INPUT, "fit: parameter '%s': upper bound %g must exceed lower bound %g", o->param[j], o->hi[j], o->lo[j]);
        p0[j] = inside(*c->ref[j], o->lo[j], o->hi[j]);
    }
    const tb_target_steady *steady = c->st;
    for (size_t i = 0; i < c->nst; i++)
        if (o->weight == TB_WEIGHT_SD && ((isfinite(steady[i].radius_m) && !(steady[i].radius_sd_m > 0)) ||
                                          (isfinite(steady[i].period_s) && !(steady[i].period_sd_s > 0))))
            return tb_fail(TB_ERR_INPUT, "fit: SD weighting needs SD > 0 for every pattern (pattern %zu has none)", i + 1);
    *nres = count_residuals(c);
    if (*nres < np) return tb_fail(TB_ERR_INPUT, "fit: %d residuals for %d parameters: not enough data", *nres, np);
    return TB_OK;
}

// The GSL trust-region solver of a fit and its best point so far.
typedef struct fit_solver {
    gsl_vector *z;                      // position (transformed parameters)
    gsl_matrix *cov;                    // np x np
    gsl_multifit_nlinear_workspace *w;
    gsl_multifit_nlinear_fdf fdf;
    double best, bestz[TB_FIT_MAX_PARAM]; // lowest cost and where
} fit_solver;

// Levenberg-Marquardt from each start: the robot's values, then random
// factors (log-spread within bounds) around them; keeps the cheapest.
static void fit_starts(fit_ctx *c, fit_solver *fs, const double *p0, tb_fit_result *res)
{
    const tb_fit_opts *o = c->o;
    const int np = o->nparam;
    gsl_multifit_nlinear_workspace *w = fs->w;
    fs->best = INFINITY;
    unsigned long long rng = o->seed * 0x2545F4914F6CDD1Dull + 7;
    for (int s = 0; s < o->starts; s++) {
        double ps[TB_FIT_MAX_PARAM];
        for (int j = 0; j < np; j++) {
            double u = 2 * tb_rng_uniform(&rng) - 1;
            ps[j] = p0[j];
            if (s > 0) {
                bool bounded_below = isfinite(o->lo[j]) || isfinite(o->hi[j]);
                ps[j] = bounded_below && p0[j] != 0 ? p0[j] * exp(o->spread * u) : p0[j] + o->spread * u * fmax(fabs(p0[j]), 1e-3);
                ps[j] = inside(ps[j], o->lo[j], o->hi[j]);
            }
            gsl_vector_set(fs->z, (size_t)j, to_z(ps[j], o->lo[j], o->hi[j]));
        }
        int info = 0;
        if (gsl_multifit_nlinear_init(fs->z, &fs->fdf, w) != GSL_SUCCESS) continue;
        int gst = gsl_multifit_nlinear_driver((size_t)o->max_iter, 1e-10, 1e-10, 1e-12, NULL, NULL, &info, w);
        gsl_vector *f = gsl_multifit_nlinear_residual(w);
        double chi2;
        gsl_blas_ddot(f, f, &chi2);
        bool conv = gst == GSL_SUCCESS;
        if (conv) res->starts_ok++;
        if (!o->quiet)
            fprintf(stderr, "fit: start %d: cost %.6g after %zu iterations (%s)\n", s + 1, 0.5 * chi2,
                    gsl_multifit_nlinear_niter(w), gsl_strerror(gst));
        if (0.5 * chi2 < fs->best) {
            fs->best = 0.5 * chi2;
            gsl_vector *x = gsl_multifit_nlinear_position(w);
            for (int j = 0; j < np; j++) fs->bestz[j] = gsl_vector_get(x, (size_t)j);
            for (int j = 0; j < np; j++) res->start_value[j] = ps[j];
            res->start = s;
            res->iterations = (int)gsl_multifit_nlinear_niter(w);
            res->converged = conv;
            snprintf(res->message, sizeof res->message, "%s", conv ? (info == 1 ? "converged (small step)" : info == 2 ? "converged (small gradient)" : "converged") : gsl_strerror(gst));
        }
    }
}

// Estimates, standard errors and correlations at the best point (the
// Jacobian re-initialised there), then a final evaluation that records the
// predictions and the fit's quality.
static void fit_estimates(fit_ctx *c, fit_solver *fs, int nres, tb_fit_result *res)
{
    const tb_fit_opts *o = c->o;
    const int np = o->nparam;
    const double best = fs->best;
    for (int j = 0; j < np; j++) gsl_vector_set(fs->z, (size_t)j, fs->bestz[j]);
    gsl_multifit_nlinear_init(fs->z, &fs->fdf, fs->w);
    gsl_matrix *J = gsl_multifit_nlinear_jac(fs->w), *cov = fs->cov;
    int cst = gsl_multifit_nlinear_covar(J, 1e-12, cov);
    res->nparam = np;
    res->nres = nres;
    res->dof = nres - np;
    res->cost = best;
    res->rms = sqrt(2 * best / nres);
    double s2 = res->dof > 0 ? 2 * best / res->dof : NAN;
    double d[TB_FIT_MAX_PARAM];
    for (int j = 0; j < np; j++) {
        res->value[j] = to_p(fs->bestz[j], o->lo[j], o->hi[j]);
        d[j] = dp_dz(res->value[j], o->lo[j], o->hi[j]);
    }
    char pinned[160] = "";
    for (int a = 0; a < np; a++) {
        double caa = gsl_matrix_get(cov, (size_t)a, (size_t)a);
        res->se[a] = cst == GSL_SUCCESS ? fabs(d[a]) * sqrt(caa * s2) : NAN;
        // On a bound the transform's slope is ~0, so the linearised SE
        // would read 0 (perfectly determined): it is unknown there.
        if (at_bound(res->value[a], o->lo[a], o->hi[a])) {
            res->se[a] = NAN;
            size_t len = strlen(pinned);
            snprintf(pinned + len, sizeof pinned - len, "%s%s", len ? ", " : "", o->param[a]);
        }
        for (int b = 0; b < np; b++) {
            double cbb = gsl_matrix_get(cov, (size_t)b, (size_t)b), cab = gsl_matrix_get(cov, (size_t)a, (size_t)b);
            res->corr[a][b] = cst == GSL_SUCCESS && caa > 0 && cbb > 0 ? cab / sqrt(caa * cbb) : NAN;
        }
    }
    // Final evaluation at the estimates, recording predictions.
    for (int j = 0; j < np; j++) *c->ref[j] = res->value[j];
    gsl_vector *f = gsl_vector_alloc((size_t)nres);
    c->record = 1;
    if (f) residuals(fs->z, c, f);
    gsl_vector_free(f);
    quality(c, res);
    if (pinned[0] && strlen(res->message) < 100)
        snprintf(res->message + strlen(res->message), sizeof res->message - strlen(res->message),
                 "; at a bound, no standard error: %.90s", pinned);
    if (!res->converged && !o->quiet) fprintf(stderr, "fit: warning: %s\n", res->message);
    if (c->failures && strlen(res->message) < 150)
        snprintf(res->message + strlen(res->message), sizeof res->message - strlen(res->message),
                 "; %d model evaluations failed during the fit (penalised)", c->failures);
}

tb_status tb_fit(const tb_robot *robot, const tb_fit_opts *opts, const tb_target_steady *steady, size_t nsteady,
                 const tb_target_traj *traj, size_t ntraj, tb_fit_result *res, tb_robot *fitted)
{
    memset(res, 0, sizeof *res);
    const tb_fit_opts *o = opts;
    fit_ctx c;
    memset(&c, 0, sizeof c);
    c.o = o;
    c.work = *robot;
    c.mo = o->model;
    c.st = steady;
    c.nst = nsteady;
    c.tt = traj;
    c.ntt = ntraj;
    double p0[TB_FIT_MAX_PARAM];
    int nres = 0;
    c.traj_nrows = malloc(2 * (ntraj + 1) * sizeof *c.traj_nrows);
    if (!c.traj_nrows) return tb_fail(TB_ERR_NOMEM, "fit: out of memory");
    c.traj_row0 = c.traj_nrows + ntraj + 1;
    tb_status st = fit_setup(&c, p0, &nres);
    if (st) { free(c.traj_nrows); return st; }
    const size_t np = (size_t)o->nparam;
    size_t maxn = 1;
    for (size_t k = 0; k < ntraj; k++) if (traj[k].traj->n > maxn) maxn = traj[k].traj->n;
    const int nws = tb_parallel_threads(o->threads, (int)ntraj);
    fit_ws ws[TB_PARALLEL_MAX];
    memset(ws, 0, sizeof ws);
    c.ws = ws;
    c.nws = nws;
    for (int t = 0; t < nws && st == TB_OK; t++) {
        ws[t].work = c.work;
        ws[t].mo = c.mo;
        for (int j = 0; j < o->nparam; j++) ws[t].ref[j] = tb_param_ref(o->param[j], &ws[t].work, &ws[t].mo.fx);
        ws[t].xs = malloc(2 * maxn * sizeof *ws[t].xs);
        ws[t].ys = ws[t].xs ? ws[t].xs + maxn : NULL;
        if (!ws[t].xs) st = tb_fail(TB_ERR_NOMEM, "fit: out of memory");
    }
    c.pred = malloc((4 * nsteady + 1) * sizeof *c.pred);
    fit_solver fs = {.z = gsl_vector_alloc(np), .cov = gsl_matrix_alloc(np, np)};
    gsl_multifit_nlinear_parameters fp = gsl_multifit_nlinear_default_parameters();
    fp.trs = gsl_multifit_nlinear_trs_lm;
    // Residuals carry integrator noise ~rtol: a difference step far above it.
    fp.h_df = c.h_df = fmax(1e-6, sqrt(o->rtol));
    fs.w = gsl_multifit_nlinear_alloc(gsl_multifit_nlinear_trust, &fp, (size_t)nres, np);
    if (!c.pred || !fs.z || !fs.cov || !fs.w) st = tb_fail(TB_ERR_NOMEM, "fit: out of memory");
    tb_gsl_errors_as_values();
    // With trajectory targets the Jacobian is ours (sensitivities, or forward
    // differences counted); with steady targets alone, GSL's forward differences.
    fs.fdf = (gsl_multifit_nlinear_fdf){residuals, ntraj ? jacobian : NULL, NULL, (size_t)nres, np, &c, 0, 0, 0};
    if (st == TB_OK) fit_starts(&c, &fs, p0, res);
    if (st == TB_OK && !isfinite(fs.best)) st = tb_fail(TB_ERR_SOLVER, "fit: no starting point could be evaluated");
    if (st == TB_OK) fit_estimates(&c, &fs, nres, res);
    if (st == TB_OK && fitted) *fitted = c.work;
    res->jacobian = !ntraj ? "finite differences (steady targets)" : o->jacobian_fd ? "finite differences" : "sensitivities";
    res->jacobian_sims = c.nsim_jac;
    res->jacobian_fallbacks = c.jac_fallbacks;
    free(c.traj_nrows);
    for (int t = 0; t < nws; t++) free(ws[t].xs);
    gsl_multifit_nlinear_free(fs.w);
    gsl_matrix_free(fs.cov);
    gsl_vector_free(fs.z);
    free(c.pred);
    return st;
}

// ---------------------------------------------------------------------------
// The paper's procedure

tb_status tb_identify_reference(const tb_robot *robot, tb_lift_law lift, const tb_target_steady *ref,
                                tb_fit_result *res, tb_robot *out)
{
    if (!isfinite(ref->radius_m) || !isfinite(ref->period_s))
        return tb_fail(TB_ERR_INPUT, "identify: the reference pattern needs a measured radius and period");
    tb_fit_opts o = tb_fit_opts_default();
    o.model.lift = lift;
    o.model.drag = TB_DRAG_FIXED;
    bool beta = lift == TB_LIFT_BETA;
    tb_fit_opts_add(&o, beta ? "hydro.cd" : "bias_lift.cd");
    tb_fit_opts_add(&o, beta ? "hydro.kd" : "bias_lift.kd");
    if (isfinite(ref->beta0_rad)) tb_fit_opts_add(&o, beta ? "hydro.cl_beta" : "bias_lift.cl_bias");
    tb_target_steady t = *ref;
    t.speed_mps = NAN;
    tb_status st = tb_fit(robot, &o, &t, 1, NULL, 0, res, out);
    if (st == TB_OK && !(res->rms < 1e-6)) { // not matched: try more starting points
        tb_fit_result r2;
        tb_robot o2;
        o.starts = 6;
        o.seed = 11;
        if (tb_fit(robot, &o, &t, 1, NULL, 0, &r2, &o2) == TB_OK && r2.cost < res->cost) { *res = r2; *out = o2; }
    }
    return st;
}

tb_status tb_identify_adapt(const tb_robot *robot, tb_lift_law lift, const tb_target_steady *t, size_t n,
                            tb_adapt_row *table, tb_adapt_law *law, tb_robot *out)
{
    bool beta = lift == TB_LIFT_BETA;
    tb_robot work = *robot;
    for (size_t i = 0; i < n; i++) {
        tb_fit_opts o = tb_fit_opts_default();
        o.model.lift = lift;
        o.model.drag = TB_DRAG_FIXED;
        tb_fit_opts_add(&o, beta ? "hydro.cd" : "bias_lift.cd");
        tb_fit_opts_add(&o, beta ? "hydro.kd" : "bias_lift.kd");
        tb_target_steady ti = t[i];
        ti.beta0_rad = ti.speed_mps = NAN;
        tb_fit_result r;
        tb_robot fitted;
        tb_status st = tb_fit(&work, &o, &ti, 1, NULL, 0, &r, &fitted);
        if (st == TB_OK && !(r.rms < 1e-4)) {
            tb_fit_result r2;
            tb_robot f2;
            o.starts = 6;
            o.seed = 5 + i;
            if (tb_fit(&work, &o, &ti, 1, NULL, 0, &r2, &f2) == TB_OK && r2.cost < r.cost) { r = r2; fitted = f2; }
        }
        if (st) {
            tb_error_prefix("identify adapt");
            return st;
        }
        table[i].bias_deg = t[i].pat.bias_rad * 180 / M_PI;
        table[i].cd = beta ? fitted.cd : fitted.cd_bias;
        table[i].kd_kgm2 = beta ? fitted.kd_kgm2 : fitted.kd_bias_kgm2;
    }
    tb_status st = tb_adapt_fit(table, n, law);
    if (st) return st;
    *out = *robot;
    if (beta) {
        out->cd0 = law->cd0; out->cd1 = law->cd1; out->kd0_kgm2 = law->kd0_kgm2; out->kd1_kgm2 = law->kd1_kgm2;
    } else {
        out->cd0_bias = law->cd0; out->cd1_bias = law->cd1; out->kd0_bias_kgm2 = law->kd0_kgm2; out->kd1_bias_kgm2 = law->kd1_kgm2;
    }
    return TB_OK;
}
