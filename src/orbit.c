// Orbit analysis: turning radius, period and orbit drift of a
// steadily turning robot from its trajectory, with standard errors that hold
// for autocorrelated tracking data.
//
// Pipeline: valid samples -> steady-turning window (start-up transient
// dropped) -> straight-swimming test -> points to fit (raw, through the weave,
// or the cycle-averaged path) -> Hyper seed -> geometric fit with a fixed
// centre -> geometric fit with a centre moving at constant velocity (trochoid)
// -> period by regression of the unwrapped angle about the moving centre ->
// moving-block bootstrap of the estimating equations -> per-revolution
// figures -> optionally the paper's yardstick protocol (Sec 3.1).
// tb_orbit_fit (at the end) is that outline, one stage a call; the stages
// share `orbit_fit` (orbit_state.h), the uncertainty stages are in orbit_se.c.
#include "tailbeat/orbit.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <gsl/gsl_cdf.h>

#include "circlefit.h"
#include "gsl_policy.h"
#include "orbit_int.h"

#define TWO_PI (2 * M_PI)

tb_orbit_opts tb_orbit_opts_default(void)
{
    tb_orbit_opts o;
    memset(&o, 0, sizeof o);
    o.t_from_s = o.t_to_s = NAN;
    o.fit_drift = true;
    o.cycle_average = false;
    o.freq_hz = NAN;
    o.bootstrap = 200;
    o.seed = 1;
    o.protocol = TB_ORBIT_FIT;
    o.min_points = 20;
    o.straight_turn_rad = M_PI / 6;
    return o;
}

void tb_orbit_center_at(const tb_orbit *o, double t_s, double *cx_m, double *cy_m)
{
    double vx = isfinite(o->drift_vx_mps) ? o->drift_vx_mps : 0, vy = isfinite(o->drift_vy_mps) ? o->drift_vy_mps : 0;
    *cx_m = o->center_x_m + vx * (t_s - o->t_center_s);
    *cy_m = o->center_y_m + vy * (t_s - o->t_center_s);
}

static void clear_result(tb_orbit *r)
{
    memset(r, 0, sizeof *r);
    double *nanfields[] = {
        &r->radius_m, &r->radius_se_m, &r->period_s, &r->period_se_s, &r->center_x_m, &r->center_y_m,
        &r->center_se_m, &r->drift_vx_mps, &r->drift_vy_mps, &r->drift_se_vx_mps, &r->drift_se_vy_mps,
        &r->drift_p_value, &r->revolutions, &r->t_from_s, &r->t_to_s, &r->rms_residual_m, &r->speed_mps,
        &r->radius_lower_bound_m, &r->heading_drift_radps, &r->yaw_sign, &r->radius_rev_sd_m, &r->period_rev_sd_s,
        &r->t_center_s, &r->center_se_x_m, &r->center_se_y_m, &r->radius_fit_m, &r->radius_fit_se_m,
        &r->period_fit_s, &r->period_fit_se_s, &r->radius_raw_m, &r->noise_m, &r->beat_hz,
        &r->heading_drift_se_radps, &r->drift_floor_mps,
    };
    for (size_t i = 0; i < sizeof nanfields / sizeof nanfields[0]; i++) *nanfields[i] = NAN;
    for (int k = 0; k < 4; k++) r->yard_line_m[k] = NAN;
}

static double wrap_pi(double a) { return a - TWO_PI * floor((a + M_PI) / TWO_PI); }

// k-th smallest of a[0..n-1] (Hoare's selection; reorders a). O(n) on average,
// where sorting 10^5 values would dominate the analysis.
static double select_k(double *a, size_t n, size_t k)
{
    size_t lo = 0, hi = n - 1;
    while (lo < hi) {
        double pivot = a[lo + (hi - lo) / 2];
        size_t i = lo, j = hi;
        while (i <= j) {
            while (a[i] < pivot) i++;
            while (a[j] > pivot) j--;
            if (i <= j) {
                double tmp = a[i]; a[i] = a[j]; a[j] = tmp;
                i++;
                if (j == 0) break;
                j--;
            }
        }
        if (k <= j) hi = j;
        else if (k >= i) lo = i;
        else break;
    }
    return a[k];
}

static double median_of(const double *v, size_t n, double *buf)
{
    memcpy(buf, v, n * sizeof *v);
    return select_k(buf, n, n / 2);
}

// Robust SD: 1.4826 x median absolute deviation.
static double mad_sd(const double *v, size_t n, double med, double *buf)
{
    for (size_t i = 0; i < n; i++) buf[i] = fabs(v[i] - med);
    return 1.4826 * select_k(buf, n, n / 2);
}

// Least-squares line y = a + b (x - xbar); returns b, sets a, xbar, Sxx.
static double line_fit(const double *x, const double *y, size_t n, double *a, double *xbar, double *sxx)
{
    double mx = 0, my = 0;
    for (size_t i = 0; i < n; i++) { mx += x[i]; my += y[i]; }
    mx /= (double)n;
    my /= (double)n;
    double sx = 0, sxy = 0;
    for (size_t i = 0; i < n; i++) { sx += (x[i] - mx) * (x[i] - mx); sxy += (x[i] - mx) * (y[i] - my); }
    *a = my;
    *xbar = mx;
    *sxx = sx;
    return sx > 0 ? sxy / sx : NAN;
}

// Centroids of consecutive blocks of duration D (blocks with fewer than 3
// samples are skipped): one tail-beat cycle per block averages the weave out,
// so the centroids trace the cycle-averaged path. Returns the count.
static size_t centroids(const double *t, const double *x, const double *y, size_t n, double D, double dt,
                        double *tc, double *xc, double *yc)
{
    size_t nb = 0, i = 0;
    while (i < n) {
        double tend = t[i] + D;
        size_t j = i;
        double st = 0, sx = 0, sy = 0;
        while (j < n && t[j] < tend) { st += t[j]; sx += x[j]; sy += y[j]; j++; }
        // A block cut short by the end of the record is not a whole cycle.
        bool cut = j == n && t[n - 1] + 1.5 * dt < tend;
        if (j - i >= 3 && !cut) {
            tc[nb] = st / (double)(j - i);
            xc[nb] = sx / (double)(j - i);
            yc[nb] = sy / (double)(j - i);
            nb++;
        }
        i = j;
    }
    return nb;
}

// Heading drift of the cycle-averaged path: regression of the unwrapped
// direction of successive centroid chords on time. The SE is inflated by the
// AR(1) factor sqrt((1 + rho) / (1 - rho)) of the residuals. Also the mean
// speed along the path. Returns false with fewer than 4 centroids.
static bool heading_drift(const double *tc, const double *xc, const double *yc, size_t nb, double *h, double *tm,
                          heading_stats *hs)
{
    hs->rate = hs->rate_se = hs->speed = NAN;
    if (nb < 2) return false;
    double len = 0;
    for (size_t k = 0; k + 1 < nb; k++) {
        double dx = xc[k + 1] - xc[k], dy = yc[k + 1] - yc[k];
        len += hypot(dx, dy);
        double a = atan2(dy, dx);
        h[k] = k ? h[k - 1] + wrap_pi(a - h[k - 1]) : a;
        tm[k] = 0.5 * (tc[k] + tc[k + 1]);
    }
    hs->speed = len / (tc[nb - 1] - tc[0]);
    size_t m = nb - 1;
    if (m < 3) return false;
    double a, tbar, stt;
    hs->rate = line_fit(tm, h, m, &a, &tbar, &stt);
    double ss = 0, c1 = 0, prev = 0;
    for (size_t k = 0; k < m; k++) {
        double e = h[k] - a - hs->rate * (tm[k] - tbar);
        ss += e * e;
        if (k) c1 += e * prev;
        prev = e;
    }
    double rho = ss > 0 ? c1 / ss : 0;
    if (rho < 0) rho = 0;
    if (rho > 0.9) rho = 0.9;
    hs->rate_se = sqrt(ss / (double)(m - 2) / stt) * sqrt((1 + rho) / (1 - rho));
    return true;
}

// Start of steady turning. The turn rate and the speed of the cycle-averaged
// path are stationary once the start-up transient has died out; the
// stationary values are the medians over the second half, the tolerance four
// robust SDs (at least 2 %). Steady turning starts after the last sustained
// (two consecutive) departure in the first two thirds of the record.
// Returns -INFINITY when nothing is dropped, NaN when the record is too short
// (fewer than 12 blocks) to tell.
static double steady_start(const double *tc, const double *xc, const double *yc, size_t nb, double *scratch)
{
    if (nb < 12) return NAN; // too short to tell

    double *h = scratch, *tm = h + nb, *w = tm + nb, *s = w + nb, *ws = s + nb, *ss = ws + nb, *buf = ss + nb;
    for (size_t k = 0; k + 1 < nb; k++) {
        double dx = xc[k + 1] - xc[k], dy = yc[k + 1] - yc[k];
        h[k] = atan2(dy, dx);
        tm[k] = 0.5 * (tc[k] + tc[k + 1]);
        s[k] = hypot(dx, dy) / (tc[k + 1] - tc[k]);
    }
    size_t nw = nb - 2;
    for (size_t k = 0; k < nw; k++) w[k] = wrap_pi(h[k + 1] - h[k]) / (tm[k + 1] - tm[k]);
    // Five-block running means: noise down by sqrt(5), transient kept.
    for (size_t k = 0; k < nw; k++) {
        size_t lo = k >= 2 ? k - 2 : 0, hi = k + 2 < nw ? k + 2 : nw - 1;
        double a = 0, b = 0;
        for (size_t j = lo; j <= hi; j++) { a += w[j]; b += 0.5 * (s[j] + s[j + 1]); }
        ws[k] = a / (double)(hi - lo + 1);
        ss[k] = b / (double)(hi - lo + 1);
    }
    size_t half = nw / 2, nh = nw - half;
    double wref = median_of(ws + half, nh, buf), sref = median_of(ss + half, nh, buf);
    double wsd = mad_sd(ws + half, nh, wref, buf), ssd = mad_sd(ss + half, nh, sref, buf);
    double tolw = fmax(fmax(4 * wsd, 0.02 * fabs(wref)), 1e-12), tols = fmax(fmax(4 * ssd, 0.02 * sref), 1e-12);
    // Only the first two thirds can hold a start-up transient: a departure
    // later on is something else (a wall, a tracking glitch).
    long last = -1;
    for (size_t k = 0; k < 2 * nw / 3; k++) {
        bool bad = fabs(ws[k] - wref) > tolw || fabs(ss[k] - sref) > tols;
        bool badprev = k > 0 && (fabs(ws[k - 1] - wref) > tolw || fabs(ss[k - 1] - sref) > tols);
        if (bad && (badprev || k == 0)) last = (long)k;
    }
    if (last < 0) return -INFINITY;
    // Running mean k spans chords k-2 .. k+3, i.e. centroids up to k + 4.
    size_t kb = (size_t)last + 4;
    return kb < nb ? tc[kb] : tc[nb - 1];
}

// Unwrapped angle of each point about the (moving) centre, unwrapping with the
// predicted advance omega dt so that gaps in the data do not lose turns.
static void unwrap_angles(const double *t, const double *x, const double *y, size_t n, const double *par, int np,
                          double tc, double omega, double *th)
{
    for (size_t i = 0; i < n; i++) {
        double cx = par[TB_GP_CX], cy = par[TB_GP_CY];
        if (np == 5) { cx += par[TB_GP_VX] * (t[i] - tc); cy += par[TB_GP_VY] * (t[i] - tc); }
        double a = atan2(y[i] - cy, x[i] - cx);
        if (i == 0) { th[i] = a; continue; }
        double pred = th[i - 1] + (isfinite(omega) ? omega * (t[i] - t[i - 1]) : 0);
        th[i] = pred + wrap_pi(a - pred);
    }
}

// The paper's hand protocol (Sec 3.1). A yardstick lies along the line through
// the leftmost and rightmost points of the trajectory; A and B are where the
// robot enters and leaves a half-plane of that line. On a circle the line is a
// diameter, so |AB| is the diameter (radius |AB| / 2) and the time from A to B
// half a turn (period 2 (t_B - t_A)). Every sojourn on either side is one such
// measurement; crossings are interpolated between the two samples straddling
// the line (never across missing samples), with a hysteresis band against noise.
static void yardstick(const double *t, const double *x, const double *y, size_t n, double dt_med, double noise,
                      tb_orbit *out)
{
    size_t il = 0, ir = 0;
    for (size_t i = 1; i < n; i++) {
        if (x[i] < x[il]) il = i;
        if (x[i] > x[ir]) ir = i;
    }
    double lx = x[il], ly = y[il], span = hypot(x[ir] - lx, y[ir] - ly);
    out->yard_line_m[0] = lx;
    out->yard_line_m[1] = ly;
    out->yard_line_m[2] = x[ir];
    out->yard_line_m[3] = y[ir];
    out->nchord = 0;
    if (!(span > 0)) return;
    double nx = -(y[ir] - ly) / span, ny = (x[ir] - lx) / span;
    double band = fmax(isfinite(noise) ? 4 * noise : 0, 0.005 * span);
    int side = 0;
    bool have_prev = false, prev_ok = false;
    double pt = 0, px = 0, py = 0;
    for (size_t i = 0; i < n; i++) {
        double s = (x[i] - lx) * nx + (y[i] - ly) * ny;
        int now = s > band ? 1 : s < -band ? -1 : 0;
        if (now == 0) continue;
        if (side == 0) { side = now; continue; }
        if (now == side) continue;
        // Last sample still on the old side, then interpolate the zero crossing.
        size_t j = i - 1;
        while (j > 0 && !(((x[j] - lx) * nx + (y[j] - ly) * ny) * side > 0)) j--;
        double s0 = (x[j] - lx) * nx + (y[j] - ly) * ny, s1 = (x[j + 1] - lx) * nx + (y[j + 1] - ly) * ny;
        double f = s0 / (s0 - s1);
        bool ok = t[j + 1] - t[j] <= 2.5 * dt_med && isfinite(f);
        double ct = t[j] + f * (t[j + 1] - t[j]), cx = x[j] + f * (x[j + 1] - x[j]), cy = y[j] + f * (y[j + 1] - y[j]);
        if (have_prev && ok && prev_ok && out->nchord < TB_ORBIT_MAX_REV) {
            int k = out->nchord++;
            out->chord_ax_m[k] = px; out->chord_ay_m[k] = py; out->chord_ta_s[k] = pt;
            out->chord_bx_m[k] = cx; out->chord_by_m[k] = cy; out->chord_tb_s[k] = ct;
        }
        have_prev = true;
        prev_ok = ok;
        pt = ct; px = cx; py = cy;
        side = now;
    }
}

// Mean and SD of v[0..n-1].
static void mean_sd(const double *v, int n, double *mean, double *sd)
{
    double m = 0, s = 0;
    for (int i = 0; i < n; i++) m += v[i];
    m /= n;
    for (int i = 0; i < n; i++) s += (v[i] - m) * (v[i] - m);
    *mean = m;
    *sd = n > 1 ? sqrt(s / (n - 1)) : NAN;
}

void orbit_free(orbit_fit *s)
{
    double *d[] = {s->bt, s->bx, s->by, s->scratch, s->ftau, s->th, s->eth, s->rr, s->avt, s->avx, s->avy, s->psi};
    for (size_t i = 0; i < sizeof d / sizeof d[0]; i++) free(d[i]);
    free(s->avidx);
    memset(s, 0, sizeof *s);
}

tb_status orbit_init(orbit_fit *s, const tb_traj *tr, const tb_orbit_opts *opts, tb_orbit *out)
{
    memset(s, 0, sizeof *s);
    s->out = out;
    s->o = opts ? *opts : tb_orbit_opts_default();
    const tb_orbit_opts *o = &s->o;
    clear_result(out);
    tb_gsl_errors_as_values();
    if (!tr || !tr->col[TB_COL_T] || !tr->col[TB_COL_X] || !tr->col[TB_COL_Y])
        return tb_fail(TB_ERR_INPUT, "orbit: the trajectory needs columns t, x and y");
    if (o->bootstrap < 0 || o->bootstrap > 1000000)
        return tb_fail(TB_ERR_INPUT, "orbit: bootstrap replicates must be in [0, 1000000], got %d", o->bootstrap);
    if (!(o->straight_turn_rad >= 0) || !isfinite(o->straight_turn_rad))
        return tb_fail(TB_ERR_INPUT, "orbit: straight_turn_rad must be finite and >= 0, got %g", o->straight_turn_rad);
    if (!isnan(o->t_from_s) && !isnan(o->t_to_s) && !(o->t_from_s < o->t_to_s))
        return tb_fail(TB_ERR_INPUT, "orbit: window from %g s to %g s is empty", o->t_from_s, o->t_to_s);
    s->min_points = o->min_points < 6 ? 6 : o->min_points;
    const double *T = tr->col[TB_COL_T];
    for (size_t i = 0; i < tr->n; i++) {
        if (!isfinite(T[i])) return tb_fail(TB_ERR_INPUT, "orbit: sample %zu: time is not finite", i);
        if (i && !(T[i] > T[i - 1]))
            return tb_fail(TB_ERR_INPUT, "orbit: sample %zu: time %.9g s is not after the previous %.9g s (times must increase)",
                           i, T[i], T[i - 1]);
    }
    s->beat_hz = o->freq_hz;
    s->t_start_s = -INFINITY;
    tb_status st = TB_OK;
    if (isnan(s->beat_hz) && (st = tb_traj_meta_num(tr, "freq_hz", NAN, &s->beat_hz))) return st;
    if (!isnan(s->beat_hz) && !(s->beat_hz > 0 && isfinite(s->beat_hz)))
        return tb_fail(TB_ERR_INPUT, "orbit: tail-beat frequency must be > 0 Hz, got %g", s->beat_hz);
    if ((st = tb_traj_meta_num(tr, "t_start", -INFINITY, &s->t_start_s))) return st;
    out->beat_hz = s->beat_hz;
    return TB_OK;
}

// Sets the window to samples [off, n) of the valid ones.
static void set_window(orbit_fit *s, size_t off, size_t n)
{
    s->t = s->bt + off;
    s->x = s->bx + off;
    s->y = s->by + off;
    s->n = n;
    s->dur = s->t[n - 1] - s->t[0];
    s->out->t_from_s = s->t[0];
    s->out->t_to_s = s->t[n - 1];
    s->out->n_used = n;
    s->tcen = 0.5 * (s->t[0] + s->t[n - 1]);
    s->out->t_center_s = s->tcen;
}

// Fails when there are too few samples, saying what to do about it.
static tb_status too_few_samples(const orbit_fit *s, const tb_traj *tr, size_t n, size_t nmiss, double lo, double hi)
{
    char where[96] = "in the trajectory";
    if (isfinite(lo) || isfinite(hi)) snprintf(where, sizeof where, "in the window [%g, %g] s", lo, hi);
    // Detections in pixels but no pool position: say what to do about it.
    size_t npx = 0;
    const double *ok = tr->col[TB_COL_OK], *px = tr->col[TB_COL_PX];
    for (size_t i = 0; px && ok && i < tr->n; i++) npx += ok[i] > 0.5 && isfinite(px[i]) && !isfinite(tr->col[TB_COL_X][i]);
    return tb_fail(TB_ERR_INPUT, "orbit: %zu valid samples (%zu missing) %s, need at least %zu%s", n, nmiss, where, s->min_points,
                   npx > n ? "; the detections have pixel positions only: an uncalibrated track (track --calib FILE gives x, y)" : "");
}

tb_status orbit_samples(orbit_fit *s, const tb_traj *tr)
{
    size_t nall = tr->n ? tr->n : 1;
    double **buf[] = {&s->bt, &s->bx, &s->by, &s->ftau, &s->th, &s->eth, &s->rr};
    for (size_t k = 0; k < sizeof buf / sizeof buf[0]; k++) *buf[k] = malloc(nall * sizeof(double));
    s->scratch = malloc(5 * (nall + 8) * sizeof(double));
    for (size_t k = 0; k < sizeof buf / sizeof buf[0]; k++)
        if (!*buf[k]) return tb_fail(TB_ERR_NOMEM, "orbit: out of memory");
    if (!s->scratch) return tb_fail(TB_ERR_NOMEM, "orbit: out of memory");

    const double *T = tr->col[TB_COL_T];
    double lo = isnan(s->o.t_from_s) ? -INFINITY : s->o.t_from_s, hi = isnan(s->o.t_to_s) ? INFINITY : s->o.t_to_s;
    size_t n = 0, nmiss = 0;
    for (size_t i = 0; i < tr->n; i++) {
        if (T[i] < lo || T[i] > hi) continue;
        if (!tb_traj_valid(tr, i)) { nmiss++; continue; }
        s->bt[n] = T[i];
        s->bx[n] = tr->col[TB_COL_X][i];
        s->by[n] = tr->col[TB_COL_Y][i];
        n++;
    }
    if (n < s->min_points) return too_few_samples(s, tr, n, nmiss, lo, hi);
    double x0 = s->bx[0], x1 = s->bx[0], y0 = s->by[0], y1 = s->by[0];
    for (size_t i = 1; i < n; i++) {
        x0 = fmin(x0, s->bx[i]); x1 = fmax(x1, s->bx[i]);
        y0 = fmin(y0, s->by[i]); y1 = fmax(y1, s->by[i]);
    }
    if (!(fmax(x1 - x0, y1 - y0) > 1e-12 * (1 + fabs(x0) + fabs(y0))))
        return tb_fail(TB_ERR_INPUT, "orbit: all %zu valid samples are at the same position (%g, %g): no motion to analyse",
                       n, x0, y0);
    double *sc = s->scratch;
    for (size_t i = 0; i + 1 < n; i++) sc[i] = s->bt[i + 1] - s->bt[i];
    s->dt_med = select_k(sc, n - 1, (n - 1) / 2);

    // Blocks of one tail-beat cycle (or, unknown, ~1/40 of the record), at
    // least 3 samples and at least 8 blocks.
    double dur = s->bt[n - 1] - s->bt[0];
    double D = isfinite(s->beat_hz) ? 1 / s->beat_hz : dur / 40;
    if (dur / D < 8) D = dur / 8;
    if (D < 3 * s->dt_med) D = 3 * s->dt_med;
    s->block_s = D;
    s->tc = sc;
    s->xc = s->tc + n;
    s->yc = s->xc + n;
    s->hh = s->yc + n;
    s->htm = s->hh + n;
    set_window(s, 0, n);
    return TB_OK;
}

tb_status orbit_window(orbit_fit *s)
{
    if (!isnan(s->o.t_from_s)) return TB_OK;
    size_t n = s->n, off = 0;
    size_t nb = centroids(s->t, s->x, s->y, n, s->block_s, s->dt_med, s->tc, s->xc, s->yc);
    double *det = malloc((7 * nb + 8) * sizeof(double));
    if (!det) return tb_fail(TB_ERR_NOMEM, "orbit: out of memory");
    double ts = steady_start(s->tc, s->xc, s->yc, nb, det);
    free(det);
    if (isnan(ts)) {
        orbit_warn(s->out, "too short to detect the start-up transient (%zu blocks): none dropped", nb);
        ts = -INFINITY;
    }
    if (s->t_start_s > ts) ts = s->t_start_s;
    while (off < n && s->t[off] < ts) off++;
    if (n - off < s->min_points)
        return tb_fail(TB_ERR_INPUT, "orbit: %zu valid samples after the start-up transient (steady from t = %g s), "
                       "need at least %zu (give the window with --from/--to)", n - off, ts, s->min_points);
    set_window(s, off, n - off);
    return TB_OK;
}

// Straight swimming? Then the result is the heading drift of the averaged path
// and a lower bound on the radius (out->straight); else the Hyper seed.
static tb_status test_straight(orbit_fit *s)
{
    tb_orbit *out = s->out;
    heading_stats *hs = &s->hs;
    size_t nb = centroids(s->t, s->x, s->y, s->n, s->block_s, s->dt_med, s->tc, s->xc, s->yc);
    s->have_h = heading_drift(s->tc, s->xc, s->yc, nb, s->hh, s->htm, hs);
    out->speed_mps = hs->speed;
    out->heading_drift_radps = hs->rate;
    out->heading_drift_se_radps = hs->rate_se;
    tb_status hst = tb_circle_hyper(s->x, s->y, s->n, s->seed);
    if (hst == TB_ERR_NOMEM || hst == TB_ERR_SOLVER) return hst;
    // Turned angle: the angle swept about the algebraic fit's centre. A noisy
    // straight path gets a huge circle of which it sweeps a sliver.
    double turned = s->have_h ? fabs(hs->rate) * s->dur : NAN;
    bool straight = hst != TB_OK;
    if (!straight) {
        double par0[TB_GP_MAX] = {s->seed[0], s->seed[1], s->seed[2], 0, 0};
        unwrap_angles(s->t, s->x, s->y, s->n, par0, 3, s->tcen, NAN, s->hh);
        turned = fabs(s->hh[s->n - 1] - s->hh[0]);
        straight = turned < s->o.straight_turn_rad;
    }
    if (!straight) return TB_OK;
    out->straight = true;
    snprintf(out->method, sizeof out->method, "straight swimming (heading drift of the averaged path)");
    tb_clear_error();
    if (s->have_h && hs->speed > 0) out->radius_lower_bound_m = hs->speed / (fabs(hs->rate) + 1.645 * hs->rate_se);
    char turn[96] = "";
    if (isfinite(turned)) snprintf(turn, sizeof turn, ": turned %.1f deg in %.3g s", turned * 180 / M_PI, s->dur);
    if (isfinite(out->radius_lower_bound_m))
        orbit_warn(out, "straight swimming%s, radius > %.3g m (95 %% lower bound)", turn, out->radius_lower_bound_m);
    else // nothing to bound the radius with: say so rather than "radius > nan"
        orbit_warn(out, "straight swimming%s (heading drift unknown: no lower bound on the radius)", turn);
    if (hst != TB_OK) orbit_warn(out, "points are collinear (degenerate circle)");
    return TB_OK;
}

// The path averaged over one tail-beat cycle: a symmetric box of total
// weight Nf samples (2 hm + 1 full weights and wend at both ends, so that it
// spans exactly one cycle), only where the box holds every sample, evenly
// spaced: missing samples are skipped, never filled in.
static tb_status cycle_average(orbit_fit *s)
{
    if (!isfinite(s->beat_hz))
        return tb_fail(TB_ERR_INPUT, "orbit: cycle averaging needs the tail-beat frequency: give freq_hz "
                                     "(--freq-hz) or a '# freq_hz:' metadata line");
    double Nf = 1 / (s->beat_hz * s->dt_med), dt_med = s->dt_med;
    if (Nf < 3)
        return tb_fail(TB_ERR_INPUT, "orbit: cycle averaging needs at least 3 samples per tail-beat cycle, got %.2f", Nf);
    size_t hm = (size_t)floor((Nf - 1) / 2), n = s->n;
    double wend = (Nf - (double)(2 * hm + 1)) / 2;
    s->Nf = Nf;
    s->hm = hm;
    s->wend = wend;
    s->noise_gain = ((double)(2 * hm + 1) + 2 * wend * wend) / (Nf * Nf);
    s->avt = malloc(n * sizeof(double));
    s->avx = malloc(n * sizeof(double));
    s->avy = malloc(n * sizeof(double));
    s->avidx = malloc(n * sizeof(size_t));
    if (!s->avt || !s->avx || !s->avy || !s->avidx) return tb_fail(TB_ERR_NOMEM, "orbit: out of memory");
    const double *t = s->t, *x = s->x, *y = s->y;
    size_t e = hm + 1, nf = 0;
    for (size_t i = e; i + e < n; i++) {
        if (fabs(t[i + e] - t[i - e] - 2 * (double)e * dt_med) > 0.01 * dt_med * (double)e) continue;
        double sx = 0, sy = 0;
        for (size_t j = i - hm; j <= i + hm; j++) { sx += x[j]; sy += y[j]; }
        sx += wend * (x[i - e] + x[i + e]);
        sy += wend * (y[i - e] + y[i + e]);
        s->avt[nf] = t[i];
        s->avx[nf] = sx / Nf;
        s->avy[nf] = sy / Nf;
        s->avidx[nf] = i;
        nf++;
    }
    if (nf < s->min_points)
        return tb_fail(TB_ERR_INPUT, "orbit: %zu cycle-averaged points (full, evenly sampled tail-beat cycles), need at least %zu",
                       nf, s->min_points);
    s->ft = s->avt;
    s->fx = s->avx;
    s->fy = s->avy;
    s->fidx = s->avidx;
    s->nf = nf;
    return tb_circle_hyper(s->fx, s->fy, nf, s->seed);
}

// Points to fit: the raw samples (fitted in place), or the path averaged
// over one tail-beat cycle.
static tb_status points_to_fit(orbit_fit *s)
{
    s->ft = s->t;
    s->fx = s->x;
    s->fy = s->y;
    s->fidx = NULL;
    s->nf = s->n;
    s->Nf = 1;
    s->wend = 0;
    s->noise_gain = 1;
    s->hm = 0;
    tb_status st = s->o.cycle_average ? cycle_average(s) : TB_OK;
    for (size_t j = 0; st == TB_OK && j < s->nf; j++) s->ftau[j] = s->ft[j] - s->tcen;
    return st;
}

// Provisional turns about the algebraic centre: is drift identifiable (one
// revolution at least)? Seeds the geometric fit with no drift.
static tb_status choose_model(orbit_fit *s)
{
    double par[TB_GP_MAX] = {s->seed[0], s->seed[1], s->seed[2], 0, 0};
    memcpy(s->par, par, sizeof par);
    double omega_prov = s->have_h ? s->hs.rate : NAN;
    unwrap_angles(s->t, s->x, s->y, s->n, s->par, 3, s->tcen, omega_prov, s->th);
    s->omega = line_fit(s->t, s->th, s->n, &s->a0, &s->tbar, &s->stt);
    double revs = fabs(s->omega) * s->dur / TWO_PI;
    if (revs < 1) orbit_warn(s->out, "less than one revolution (%.2f): partial orbit, wider uncertainty", revs);
    s->np = s->o.fit_drift && revs >= 1 ? 5 : 3;
    if (s->o.fit_drift && s->np == 3) orbit_warn(s->out, "drift not fitted (needs one revolution)");
    s->q = s->np + 1; // estimates: circle parameters, then the angular rate
    return TB_OK;
}

tb_status orbit_period(orbit_fit *s)
{
    const double *t = s->t;
    unwrap_angles(t, s->x, s->y, s->n, s->par, s->np, s->tcen, s->omega, s->th);
    s->omega = line_fit(t, s->th, s->n, &s->a0, &s->tbar, &s->stt);
    for (size_t i = 0; i < s->n; i++) s->eth[i] = s->th[i] - s->a0 - s->omega * (t[i] - s->tbar);
    s->out->revolutions = fabs(s->omega) * s->dur / TWO_PI;
    s->out->yaw_sign = s->omega >= 0 ? 1 : -1;
    return TB_OK;
}

// Radius corrected for the averaging box and for the geometric fit's bias,
// with the white tracking noise that the bias needs.
static tb_status radius(orbit_fit *s)
{
    const double *t = s->t, *par = s->par;
    size_t n = s->n;
    // Gain of the averaging box on the orbit itself: a circle of radius R
    // averaged over the box comes out as R G (the box's transfer function at
    // the orbit's angular frequency), so the fitted radius is divided by G.
    s->G = 1;
    if (s->o.cycle_average) {
        double ph = s->omega * s->dt_med, g = 1;
        for (size_t k = 1; k <= s->hm; k++) g += 2 * cos(ph * (double)k);
        g += 2 * s->wend * cos(ph * (double)(s->hm + 1));
        s->G = g / s->Nf;
    }
    // White tracking noise from second differences of the radial residuals:
    // 6 sigma^2 for independent noise, nearly blind to the smooth weave.
    for (size_t i = 0; i < n; i++)
        s->rr[i] = tb_geom_resid(par, s->np, s->x[i], s->y[i], t[i] - s->tcen, NULL) + par[TB_GP_R] * (1 - 1 / s->G);
    double d2 = 0;
    size_t m2 = 0;
    for (size_t i = 1; i + 1 < n; i++) {
        if (t[i + 1] - t[i] > 1.5 * s->dt_med || t[i] - t[i - 1] > 1.5 * s->dt_med) continue;
        double d = s->rr[i + 1] - 2 * s->rr[i] + s->rr[i - 1];
        d2 += d * d;
        m2++;
    }
    s->noise = m2 ? sqrt(d2 / (6.0 * (double)m2)) : NAN;
    s->out->noise_m = s->noise;
    // The geometric fit's essential bias: isotropic noise moves points outward
    // on average, E[distance] = R + sigma^2 / (2 R) (Al-Sharadqah & Chernov 2009).
    double var_fit = isfinite(s->noise) ? s->noise * s->noise * s->noise_gain : 0;
    double R_geom = par[TB_GP_R];
    s->R = (R_geom - var_fit / (2 * R_geom)) / s->G;
    s->out->radius_raw_m = R_geom / s->G;
    return TB_OK;
}

// Spacing of the written coordinates: 10^-k for the fewest decimals k (at
// most 9) that every x, y of the window has; 0 when they are finer (as a
// file written with 10 significant digits is).
static double coord_quantum(const double *x, const double *y, size_t n)
{
    for (int k = 0; k <= 9; k++) {
        double sc = pow(10, k);
        bool all = true;
        for (size_t i = 0; i < n && all; i++)
            all = fabs(x[i] * sc - nearbyint(x[i] * sc)) < 1e-3 && fabs(y[i] * sc - nearbyint(y[i] * sc)) < 1e-3;
        if (all) return 1 / sc;
    }
    return 0;
}

// Noise floor of the drift (m/s per component). The bootstrap sees the
// scatter that varies from block to block; two things it cannot see set a
// floor under any drift: the file's resolution (a centre moving less than
// one quantum over the window is not recorded), and the smooth part of the
// residual (the weave, a path not quite circular), which repeats in every
// block and leaks into the fitted drift by about its own size over the
// window. That smooth part is the residual variance beyond the white
// noise (second differences), counted only where it exceeds 3 times the
// white variance so that white noise alone, which the bootstrap covers,
// adds nothing. Either acts as scatter s that one piece spanning the window
// T carries: a slope SE of s sqrt(12) / T.
static double drift_floor(const orbit_fit *s)
{
    double q = coord_quantum(s->x, s->y, s->n);
    double rms = s->out->rms_residual_m;
    double white = isfinite(s->noise) ? s->noise * s->noise * s->noise_gain : 0;
    double smooth = isfinite(rms) ? rms * rms - 4 * white : 0;
    double var = q * q / 12 + (smooth > 0 ? smooth : 0);
    return s->dur > 0 ? sqrt(12 * var) / s->dur : 0;
}

// Wald test of zero drift with the bootstrap covariance and the noise floor
// (drift_floor); as that covariance rests on about n / blk independent
// blocks, Hotelling's T^2 (F distribution) rather than chi^2 keeps the
// test's size at 5 %.
static void drift_test(const orbit_fit *s, tb_orbit *out)
{
    int q = s->q;
    const double *cov = s->cov;
    double vx = s->par[TB_GP_VX], vy = s->par[TB_GP_VY];
    double floor2 = drift_floor(s);
    out->drift_floor_mps = floor2;
    floor2 *= floor2;
    double cxx = cov[TB_GP_VX * q + TB_GP_VX] + floor2, cyy = cov[TB_GP_VY * q + TB_GP_VY] + floor2;
    double cxy = cov[TB_GP_VX * q + TB_GP_VY];
    out->drift_vx_mps = vx;
    out->drift_vy_mps = vy;
    out->drift_se_vx_mps = sqrt(cxx);
    out->drift_se_vy_mps = sqrt(cyy);
    double det = cxx * cyy - cxy * cxy;
    if (det > 0) {
        double W = (vx * vx * cyy - 2 * vx * vy * cxy + vy * vy * cxx) / det;
        double d = s->o.bootstrap > 0 ? fmin((double)s->o.bootstrap, s->nblocks_eff) - 1 : INFINITY;
        out->drift_p_value = isfinite(d) && d > 3 ? gsl_cdf_fdist_Q(W * (d - 1) / (2 * d), 2, d - 1) : exp(-W / 2);
        out->drift_significant = out->drift_p_value < 0.05;
    }
}

static tb_status store_results(orbit_fit *s)
{
    tb_orbit *out = s->out;
    int q = s->q;
    const double *cov = s->cov;
    out->center_x_m = s->par[TB_GP_CX];
    out->center_y_m = s->par[TB_GP_CY];
    out->center_se_x_m = sqrt(cov[TB_GP_CX * q + TB_GP_CX]);
    out->center_se_y_m = sqrt(cov[TB_GP_CY * q + TB_GP_CY]);
    out->center_se_m = sqrt(0.5 * (cov[TB_GP_CX * q + TB_GP_CX] + cov[TB_GP_CY * q + TB_GP_CY]));
    out->radius_fit_m = s->R;
    out->radius_fit_se_m = sqrt(cov[TB_GP_R * q + TB_GP_R]) / s->G;
    double om_se = sqrt(cov[q * q - 1]);
    out->period_fit_s = TWO_PI / fabs(s->omega);
    out->period_fit_se_s = TWO_PI / (s->omega * s->omega) * om_se;
    if (s->np == 5) drift_test(s, out);
    snprintf(out->method, sizeof out->method, "geometric fit %s, %s centre",
             s->o.cycle_average ? "to the cycle-averaged path" : "through the weave", s->np == 5 ? "drifting" : "fixed");
    out->radius_m = out->radius_fit_m;
    out->radius_se_m = out->radius_fit_se_m;
    out->period_s = out->period_fit_s;
    out->period_se_s = out->period_fit_se_s;
    return TB_OK;
}

// A partial orbit cannot tell a fixed centre from a drifting one (a water
// current, a slow transient): over less than a turn, a centre moving at v
// bends the path's curvature by about 2 v / speed, and the fixed-centre
// radius follows, however small its own SE. So the arc is fitted again with
// a drifting centre and the radius SE becomes that fit's SE, with the
// distance between the two radii added where the data show a drift: a
// drift that the arc cannot exclude is then inside the SE, not a hidden bias. When the drifting fit does not
// converge (a flat valley along the drift), its SE is taken at the fixed
// centre with zero drift; when even that is degenerate, the arc gives no
// radius.
static tb_status partial_arc(orbit_fit *s)
{
    tb_orbit *out = s->out;
    if (s->np != 3 || !s->o.fit_drift) return TB_OK;
    orbit_fit save = *s;
    tb_orbit out_save = *out;
    double par[TB_GP_MAX] = {s->par[0], s->par[1], s->par[2], 0, 0};
    memcpy(s->par, par, sizeof par);
    s->np = 5;
    s->q = 6;
    bool moved = tb_geom_fit(s->fx, s->fy, s->ftau, s->nf, s->np, s->par, NULL) == TB_OK;
    if (!moved) memcpy(s->par, par, sizeof par);
    tb_status st = orbit_period(s);
    if (st == TB_OK) st = radius(s);
    if (st == TB_OK) st = orbit_influences(s);
    if (st == TB_OK) st = orbit_covariance(s);
    double R5 = s->R, se5 = st == TB_OK ? sqrt(s->cov[TB_GP_R * s->q + TB_GP_R]) / s->G : NAN;
    // Back to the fixed-centre fit (its buffers too) for the stages after this one.
    if (s->psi != save.psi) free(s->psi);
    *s = save;
    *out = out_save;
    tb_clear_error();
    st = orbit_period(s);
    if (st == TB_OK) st = radius(s);
    if (st) return st;
    if (!(isfinite(se5) && se5 > 0))
        return tb_fail(TB_ERR_INPUT, "orbit: %.2f revolutions: too short an arc for a radius (a drifting centre cannot be "
                       "told from a fixed one; give a window with more of the orbit)", out->revolutions);
    // The distance between the radii counts where it exceeds what noise
    // alone gives the nested fits (Hausman: var(R5 - R3) = se5^2 - se3^2),
    // i.e. where the data show a drift.
    double se3 = out->radius_fit_se_m, d = moved && isfinite(R5) ? R5 - s->R : 0;
    double dvar = se5 * se5 - se3 * se3;
    if (!(d * d > 4 * (dvar > 0 ? dvar : 0))) d = 0;
    out->radius_fit_se_m = sqrt(se5 * se5 + d * d);
    out->radius_se_m = out->radius_fit_se_m;
    orbit_warn(out, "radius SE allows for a drifting centre");
    return TB_OK;
}

// Revolution boundaries: the times where the angle passes pi/4 + 2 pi k, each
// from a local line through the samples within pi/4 of the level.
static void revolution_times(orbit_fit *s)
{
    tb_orbit *out = s->out;
    const double *th = s->th;
    size_t n = s->n;
    double sgn = out->yaw_sign, th0 = th[0];
    size_t i0 = 0;
    int nbnd = 0;
    double *lt = s->scratch, *lp = s->scratch + n; // scratch for local fits
    for (int k = 0; nbnd <= TB_ORBIT_MAX_REV; k++) {
        double lev = M_PI / 4 + TWO_PI * k;
        while (i0 < n && sgn * (th[i0] - th0) < lev - M_PI / 4) i0++;
        size_t i1 = i0;
        while (i1 < n && sgn * (th[i1] - th0) <= lev + M_PI / 4) i1++;
        if (i1 >= n || i1 - i0 < 3) break;
        for (size_t i = i0; i < i1; i++) { lt[i - i0] = s->t[i]; lp[i - i0] = sgn * (th[i] - th0); }
        double a, xb, sxx, b = line_fit(lt, lp, i1 - i0, &a, &xb, &sxx);
        if (!(b > 0)) break;
        out->rev_t_s[nbnd++] = xb + (lev - a) / b;
    }
    out->nrev = nbnd > 1 ? nbnd - 1 : 0;
}

// Period and radius of each revolution, and their spread.
static tb_status per_revolution(orbit_fit *s)
{
    tb_orbit *out = s->out;
    revolution_times(s);
    double *px = s->scratch, *py = s->scratch + s->n;
    size_t j = 0, nf = s->nf;
    for (int k = 0; k < out->nrev; k++) {
        out->rev_period_s[k] = out->rev_t_s[k + 1] - out->rev_t_s[k];
        while (j < nf && s->ft[j] < out->rev_t_s[k]) j++;
        size_t m = 0;
        for (size_t jj = j; jj < nf && s->ft[jj] < out->rev_t_s[k + 1]; jj++, m++) {
            px[m] = s->fx[jj] - (s->np == 5 ? s->par[TB_GP_VX] * s->ftau[jj] : 0);
            py[m] = s->fy[jj] - (s->np == 5 ? s->par[TB_GP_VY] * s->ftau[jj] : 0);
        }
        // The Hyper fit has no essential bias (Al-Sharadqah & Chernov 2009),
        // so per revolution it needs no sigma^2 / (2 R) correction, and it
        // costs one pass over the points.
        double cf[3];
        out->rev_radius_m[k] = m >= 6 && tb_circle_hyper(px, py, m, cf) == TB_OK ? cf[2] / s->G : NAN;
    }
    tb_clear_error();
    if (out->nrev >= 2) {
        double mr, mp;
        mean_sd(out->rev_radius_m, out->nrev, &mr, &out->radius_rev_sd_m);
        mean_sd(out->rev_period_s, out->nrev, &mp, &out->period_rev_sd_s);
    }
    return TB_OK;
}

// The paper's protocol (Sec 3.1), when asked for, replaces the headline
// radius and period.
static tb_status protocol(orbit_fit *s)
{
    tb_orbit *out = s->out;
    if (s->o.protocol != TB_ORBIT_YARDSTICK) return TB_OK;
    yardstick(s->t, s->x, s->y, s->n, s->dt_med, s->noise, out);
    if (out->nchord == 0)
        return tb_fail(TB_ERR_INPUT, "orbit: yardstick protocol: the robot did not cross the line through the leftmost "
                       "and rightmost points twice in the window [%g, %g] s", out->t_from_s, out->t_to_s);
    double rad[TB_ORBIT_MAX_REV], per[TB_ORBIT_MAX_REV];
    for (int k = 0; k < out->nchord; k++) {
        rad[k] = 0.5 * hypot(out->chord_bx_m[k] - out->chord_ax_m[k], out->chord_by_m[k] - out->chord_ay_m[k]);
        per[k] = 2 * (out->chord_tb_s[k] - out->chord_ta_s[k]);
    }
    double sdr, sdp;
    mean_sd(rad, out->nchord, &out->radius_m, &sdr);
    mean_sd(per, out->nchord, &out->period_s, &sdp);
    out->radius_se_m = sdr / sqrt(out->nchord);
    out->period_se_s = sdp / sqrt(out->nchord);
    if (out->nchord < 2) orbit_warn(out, "yardstick: one chord only, no uncertainty");
    snprintf(out->method, sizeof out->method, "yardstick protocol (Sec 3.1), %d chords", out->nchord);
    return TB_OK;
}

tb_status tb_orbit_fit(const tb_traj *tr, const tb_orbit_opts *opts, tb_orbit *out)
{
    if (!out) return tb_fail(TB_ERR_USAGE, "orbit: no result to fill");
    orbit_fit s;
    tb_status rc = orbit_init(&s, tr, opts, out);
    if (rc == TB_OK) rc = orbit_samples(&s, tr);
    if (rc == TB_OK) rc = orbit_window(&s);
    if (rc == TB_OK) rc = test_straight(&s);
    if (rc == TB_OK && !out->straight) {
        rc = points_to_fit(&s);
        if (rc == TB_OK) rc = choose_model(&s);
        // Geometric fit: fixed centre, or one moving at constant velocity (a
        // trochoid), seeded by the algebraic fit with no drift.
        if (rc == TB_OK) rc = tb_geom_fit(s.fx, s.fy, s.ftau, s.nf, s.np, s.par, NULL);
        if (rc == TB_OK) rc = orbit_period(&s);
        if (rc == TB_OK) rc = radius(&s);
        if (rc == TB_OK) rc = orbit_influences(&s);
        if (rc == TB_OK) rc = orbit_covariance(&s);
        if (rc == TB_OK) rc = store_results(&s);
        if (rc == TB_OK) rc = partial_arc(&s);
        if (rc == TB_OK) rc = per_revolution(&s);
        if (rc == TB_OK) rc = protocol(&s);
    }
    orbit_free(&s);
    return rc;
}
