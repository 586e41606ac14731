// Orbit analysis (issue 3): turning radius, period and orbit drift of a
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
#include "tailbeat/orbit.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <gsl/gsl_cdf.h>
#include <gsl/gsl_errno.h>
#include <gsl/gsl_linalg.h>
#include <gsl/gsl_rng.h>

#include "circlefit.h"
#include "gsl_policy.h"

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
        &r->heading_drift_se_radps,
    };
    for (size_t i = 0; i < sizeof nanfields / sizeof nanfields[0]; i++) *nanfields[i] = NAN;
    for (int k = 0; k < 4; k++) r->yard_line_m[k] = NAN;
}

// Appends a sentence to the result's warning.
static void warn(tb_orbit *r, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;
static void warn(tb_orbit *r, const char *fmt, ...)
{
    size_t len = strlen(r->warning);
    if (len + 3 >= sizeof r->warning) return;
    if (len) { strcpy(r->warning + len, "; "); len += 2; }
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(r->warning + len, sizeof r->warning - len, fmt, ap);
    va_end(ap);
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
typedef struct heading_stats { double rate, rate_se, speed; } heading_stats;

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

// Correlation time of r (samples): the lag at which its autocorrelation
// falls to 1/e, interpolated in log between the lags 1, 2, 4, ... that bracket
// it (O(n log n)). 0 for white noise.
static double corr_time(const double *r, size_t n)
{
    double m = 0, v = 0;
    for (size_t i = 0; i < n; i++) m += r[i];
    m /= (double)n;
    for (size_t i = 0; i < n; i++) v += (r[i] - m) * (r[i] - m);
    if (!(v > 0)) return 0;
    double prev_lag = 0, prev_c = 1;
    for (size_t L = 1; L < n / 4; L *= 2) {
        double c = 0;
        for (size_t i = 0; i + L < n; i++) c += (r[i] - m) * (r[i + L] - m);
        c = c / v * (double)n / (double)(n - L);
        if (c < exp(-1)) {
            if (L == 1 && c < 0.05) return 0;
            if (!(c > 0)) return 0.5 * (prev_lag + (double)L);
            // log c is linear in the lag for an exponential decay.
            double f = (-1 - log(prev_c)) / (log(c) - log(prev_c));
            return prev_lag + f * ((double)L - prev_lag);
        }
        prev_lag = (double)L;
        prev_c = c;
    }
    return (double)(n / 4);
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

typedef struct work {
    double *t, *x, *y;           // valid samples of the trajectory (then of the window)
    double *ft, *fx, *fy, *ftau; // cycle-averaged points, and times - t_center of the fitted points
    size_t *fidx;                // sample index of each fitted point
    double *th, *eth, *rr;       // per sample: unwrapped angle, its residual, radial residual
    double *psi, *pre;           // influence of each sample on the estimates, and block sums
    double *scratch;             // n * 5 doubles
    double *rep;                 // bootstrap replicates
} work;

static void work_free(work *w)
{
    double *d[] = {w->t, w->x, w->y, w->ft, w->fx, w->fy, w->ftau, w->th, w->eth, w->rr, w->psi, w->pre, w->scratch, w->rep};
    for (size_t i = 0; i < sizeof d / sizeof d[0]; i++) free(d[i]);
    free(w->fidx);
}

tb_status tb_orbit_fit(const tb_traj *tr, const tb_orbit_opts *opts, tb_orbit *out)
{
    if (!out) return tb_fail(TB_ERR_USAGE, "orbit: no result to fill");
    tb_orbit_opts o = opts ? *opts : tb_orbit_opts_default();
    clear_result(out);
    tb_gsl_errors_as_values();
    if (!tr || !tr->col[TB_COL_T] || !tr->col[TB_COL_X] || !tr->col[TB_COL_Y])
        return tb_fail(TB_ERR_INPUT, "orbit: the trajectory needs columns t, x and y");
    if (o.bootstrap < 0 || o.bootstrap > 1000000)
        return tb_fail(TB_ERR_INPUT, "orbit: bootstrap replicates must be in [0, 1000000], got %d", o.bootstrap);
    if (!(o.straight_turn_rad >= 0) || !isfinite(o.straight_turn_rad))
        return tb_fail(TB_ERR_INPUT, "orbit: straight_turn_rad must be finite and >= 0, got %g", o.straight_turn_rad);
    if (!isnan(o.t_from_s) && !isnan(o.t_to_s) && !(o.t_from_s < o.t_to_s))
        return tb_fail(TB_ERR_INPUT, "orbit: window from %g s to %g s is empty", o.t_from_s, o.t_to_s);
    size_t min_points = o.min_points < 6 ? 6 : o.min_points;
    const double *T = tr->col[TB_COL_T];
    for (size_t i = 0; i < tr->n; i++) {
        if (!isfinite(T[i])) return tb_fail(TB_ERR_INPUT, "orbit: sample %zu: time is not finite", i);
        if (i && !(T[i] > T[i - 1]))
            return tb_fail(TB_ERR_INPUT, "orbit: sample %zu: time %.9g s is not after the previous %.9g s (times must increase)",
                           i, T[i], T[i - 1]);
    }
    double beat = o.freq_hz, t_start = -INFINITY;
    tb_status st = TB_OK;
    if (isnan(beat) && (st = tb_traj_meta_num(tr, "freq_hz", NAN, &beat))) return st;
    if (!isnan(beat) && !(beat > 0 && isfinite(beat))) return tb_fail(TB_ERR_INPUT, "orbit: tail-beat frequency must be > 0 Hz, got %g", beat);
    if ((st = tb_traj_meta_num(tr, "t_start", -INFINITY, &t_start))) return st;
    out->beat_hz = beat;

    work w;
    memset(&w, 0, sizeof w);
    gsl_rng *rng = NULL;
    size_t nall = tr->n ? tr->n : 1;
    w.t = malloc(nall * sizeof(double));
    w.x = malloc(nall * sizeof(double));
    w.y = malloc(nall * sizeof(double));
    w.scratch = malloc(5 * (nall + 8) * sizeof(double));
    if (!w.t || !w.x || !w.y || !w.scratch) { st = tb_fail(TB_ERR_NOMEM, "orbit: out of memory"); goto done; }

    // --- valid samples inside the requested bounds (missing ones skipped) ---
    double lo = isnan(o.t_from_s) ? -INFINITY : o.t_from_s, hi = isnan(o.t_to_s) ? INFINITY : o.t_to_s;
    size_t n = 0, nmiss = 0;
    for (size_t i = 0; i < tr->n; i++) {
        if (T[i] < lo || T[i] > hi) continue;
        if (!tb_traj_valid(tr, i)) { nmiss++; continue; }
        w.t[n] = T[i];
        w.x[n] = tr->col[TB_COL_X][i];
        w.y[n] = tr->col[TB_COL_Y][i];
        n++;
    }
    if (n < min_points) {
        char where[96] = "in the trajectory";
        if (isfinite(lo) || isfinite(hi)) snprintf(where, sizeof where, "in the window [%g, %g] s", lo, hi);
        // Detections in pixels but no pool position: say what to do about it.
        size_t npx = 0;
        const double *ok = tr->col[TB_COL_OK], *px = tr->col[TB_COL_PX];
        for (size_t i = 0; px && ok && i < tr->n; i++) npx += ok[i] > 0.5 && isfinite(px[i]) && !isfinite(tr->col[TB_COL_X][i]);
        st = tb_fail(TB_ERR_INPUT, "orbit: %zu valid samples (%zu missing) %s, need at least %zu%s", n, nmiss, where, min_points,
                     npx > n ? "; the detections have pixel positions only: an uncalibrated track (track --calib FILE gives x, y)" : "");
        goto done;
    }
    {
        double x0 = w.x[0], x1 = w.x[0], y0 = w.y[0], y1 = w.y[0];
        for (size_t i = 1; i < n; i++) {
            x0 = fmin(x0, w.x[i]); x1 = fmax(x1, w.x[i]);
            y0 = fmin(y0, w.y[i]); y1 = fmax(y1, w.y[i]);
        }
        if (!(fmax(x1 - x0, y1 - y0) > 1e-12 * (1 + fabs(x0) + fabs(y0)))) {
            st = tb_fail(TB_ERR_INPUT, "orbit: all %zu valid samples are at the same position (%g, %g): no motion to analyse",
                         n, x0, y0);
            goto done;
        }
    }
    double *sc = w.scratch;
    for (size_t i = 0; i + 1 < n; i++) sc[i] = w.t[i + 1] - w.t[i];
    double dt_med = select_k(sc, n - 1, (n - 1) / 2);

    // Blocks of one tail-beat cycle (or, unknown, ~1/40 of the record), at
    // least 3 samples and at least 8 blocks.
    double dur = w.t[n - 1] - w.t[0];
    double D = isfinite(beat) ? 1 / beat : dur / 40;
    if (dur / D < 8) D = dur / 8;
    if (D < 3 * dt_med) D = 3 * dt_med;
    double *tc = sc, *xc = tc + n, *yc = xc + n, *hh = yc + n, *htm = hh + n;

    // --- steady-turning window ---
    size_t off = 0;
    if (isnan(o.t_from_s)) {
        size_t nb = centroids(w.t, w.x, w.y, n, D, dt_med, tc, xc, yc);
        double *det = malloc((7 * nb + 8) * sizeof(double));
        if (!det) { st = tb_fail(TB_ERR_NOMEM, "orbit: out of memory"); goto done; }
        double ts = steady_start(tc, xc, yc, nb, det);
        free(det);
        if (isnan(ts)) {
            warn(out, "too short to detect the start-up transient (%zu blocks): none dropped", nb);
            ts = -INFINITY;
        }
        if (t_start > ts) ts = t_start;
        while (off < n && w.t[off] < ts) off++;
        if (n - off < min_points) {
            st = tb_fail(TB_ERR_INPUT, "orbit: %zu valid samples after the start-up transient (steady from t = %g s), "
                         "need at least %zu (give the window with --from/--to)", n - off, ts, min_points);
            goto done;
        }
    }
    double *t = w.t + off, *x = w.x + off, *y = w.y + off;
    n -= off;
    dur = w.t[off + n - 1] - t[0];
    out->t_from_s = t[0];
    out->t_to_s = t[n - 1];
    out->n_used = n;
    double tcen = 0.5 * (t[0] + t[n - 1]);
    out->t_center_s = tcen;

    // --- straight swimming? ---
    heading_stats hs;
    size_t nb = centroids(t, x, y, n, D, dt_med, tc, xc, yc);
    bool have_h = heading_drift(tc, xc, yc, nb, hh, htm, &hs);
    out->speed_mps = hs.speed;
    out->heading_drift_radps = hs.rate;
    out->heading_drift_se_radps = hs.rate_se;
    double seed[3];
    tb_status hst = tb_circle_hyper(x, y, n, seed);
    if (hst == TB_ERR_NOMEM || hst == TB_ERR_SOLVER) { st = hst; goto done; }
    // Turned angle: the angle swept about the algebraic fit's centre. A noisy
    // straight path gets a huge circle of which it sweeps a sliver.
    double turned = have_h ? fabs(hs.rate) * dur : NAN;
    bool straight = hst != TB_OK;
    if (!straight) {
        double par0[TB_GP_MAX] = {seed[0], seed[1], seed[2], 0, 0};
        unwrap_angles(t, x, y, n, par0, 3, tcen, NAN, hh);
        turned = fabs(hh[n - 1] - hh[0]);
        straight = turned < o.straight_turn_rad;
    }
    if (straight) {
        out->straight = true;
        snprintf(out->method, sizeof out->method, "straight swimming (heading drift of the averaged path)");
        tb_clear_error();
        if (have_h && hs.speed > 0) out->radius_lower_bound_m = hs.speed / (fabs(hs.rate) + 1.645 * hs.rate_se);
        warn(out, "straight swimming: turned %.1f deg in %.3g s, radius > %.3g m (95 %% lower bound)",
             turned * 180 / M_PI, dur, out->radius_lower_bound_m);
        if (hst != TB_OK) warn(out, "points are collinear (degenerate circle)");
        goto done;
    }

    // --- points to fit: raw samples, or the path averaged over one tail-beat cycle ---
    // Raw points are fitted in place (ft = t, ...); averaged ones get buffers.
    const double *ft = t, *fx = x, *fy = y;
    const size_t *fidx = NULL; // sample index of fitted point j (NULL: j itself)
    w.ftau = malloc(n * sizeof(double));
    w.th = malloc(n * sizeof(double));
    w.eth = malloc(n * sizeof(double));
    w.rr = malloc(n * sizeof(double));
    if (!w.ftau || !w.th || !w.eth || !w.rr) {
        st = tb_fail(TB_ERR_NOMEM, "orbit: out of memory");
        goto done;
    }
    size_t nf = 0;
    double Nf = 1, wend = 0, noise_gain = 1; // averaging window in samples, end weight, noise variance factor
    size_t hm = 0;
    if (o.cycle_average) {
        if (!isfinite(beat)) {
            st = tb_fail(TB_ERR_INPUT, "orbit: cycle averaging needs the tail-beat frequency: give freq_hz "
                                       "(--freq-hz) or a '# freq_hz:' metadata line");
            goto done;
        }
        Nf = 1 / (beat * dt_med);
        if (Nf < 3) {
            st = tb_fail(TB_ERR_INPUT, "orbit: cycle averaging needs at least 3 samples per tail-beat cycle, got %.2f", Nf);
            goto done;
        }
        // Symmetric box of total weight Nf samples: 2 hm + 1 full weights and
        // wend at both ends, so that it spans exactly one cycle.
        hm = (size_t)floor((Nf - 1) / 2);
        wend = (Nf - (double)(2 * hm + 1)) / 2;
        noise_gain = ((double)(2 * hm + 1) + 2 * wend * wend) / (Nf * Nf);
        w.ft = malloc(n * sizeof(double));
        w.fx = malloc(n * sizeof(double));
        w.fy = malloc(n * sizeof(double));
        w.fidx = malloc(n * sizeof(size_t));
        if (!w.ft || !w.fx || !w.fy || !w.fidx) { st = tb_fail(TB_ERR_NOMEM, "orbit: out of memory"); goto done; }
        size_t e = hm + 1;
        for (size_t i = e; i + e < n; i++) {
            // Only where the box holds every sample, evenly spaced: missing
            // samples are skipped, never filled in.
            if (fabs(t[i + e] - t[i - e] - 2 * (double)e * dt_med) > 0.01 * dt_med * (double)e) continue;
            double sx = 0, sy = 0;
            for (size_t j = i - hm; j <= i + hm; j++) { sx += x[j]; sy += y[j]; }
            sx += wend * (x[i - e] + x[i + e]);
            sy += wend * (y[i - e] + y[i + e]);
            w.ft[nf] = t[i];
            w.fx[nf] = sx / Nf;
            w.fy[nf] = sy / Nf;
            w.fidx[nf] = i;
            nf++;
        }
        if (nf < min_points) {
            st = tb_fail(TB_ERR_INPUT, "orbit: %zu cycle-averaged points (full, evenly sampled tail-beat cycles), need at least %zu",
                         nf, min_points);
            goto done;
        }
        ft = w.ft;
        fx = w.fx;
        fy = w.fy;
        fidx = w.fidx;
        if ((st = tb_circle_hyper(fx, fy, nf, seed))) goto done;
    } else {
        nf = n;
    }
    for (size_t j = 0; j < nf; j++) w.ftau[j] = ft[j] - tcen;

    // --- provisional turns about the algebraic centre: is drift identifiable? ---
    double par[TB_GP_MAX] = {seed[0], seed[1], seed[2], 0, 0};
    double omega_prov = have_h ? hs.rate : NAN, a0, tbar, stt;
    unwrap_angles(t, x, y, n, par, 3, tcen, omega_prov, w.th);
    double omega = line_fit(t, w.th, n, &a0, &tbar, &stt);
    double revs = fabs(omega) * dur / TWO_PI;
    if (revs < 1) warn(out, "less than one revolution (%.2f): partial orbit, wider uncertainty", revs);
    int np = o.fit_drift && revs >= 1 ? 5 : 3;
    if (o.fit_drift && np == 3) warn(out, "drift not fitted (needs one revolution)");

    // --- geometric fit: fixed centre, or one moving at constant velocity (a
    // trochoid), seeded by the algebraic fit with no drift ---
    if ((st = tb_geom_fit(fx, fy, w.ftau, nf, np, par, NULL))) goto done;
    int q = np + 1; // estimates: circle parameters, then the angular rate

    // --- period: regression of the unwrapped angle about the moving centre ---
    unwrap_angles(t, x, y, n, par, np, tcen, omega, w.th);
    omega = line_fit(t, w.th, n, &a0, &tbar, &stt);
    for (size_t i = 0; i < n; i++) w.eth[i] = w.th[i] - a0 - omega * (t[i] - tbar);
    revs = fabs(omega) * dur / TWO_PI;
    out->revolutions = revs;
    out->yaw_sign = omega >= 0 ? 1 : -1;

    // Gain of the averaging box on the orbit itself: a circle of radius R
    // averaged over the box comes out as R G (the box's transfer function at
    // the orbit's angular frequency), so the fitted radius is divided by G.
    double G = 1;
    if (o.cycle_average) {
        double ph = omega * dt_med, g = 1;
        for (size_t k = 1; k <= hm; k++) g += 2 * cos(ph * (double)k);
        g += 2 * wend * cos(ph * (double)(hm + 1));
        G = g / Nf;
    }

    // White tracking noise from second differences of the radial residuals:
    // 6 sigma^2 for independent noise, nearly blind to the smooth weave.
    for (size_t i = 0; i < n; i++) w.rr[i] = tb_geom_resid(par, np, x[i], y[i], t[i] - tcen, NULL) + par[TB_GP_R] * (1 - 1 / G);
    double d2 = 0;
    size_t m2 = 0;
    for (size_t i = 1; i + 1 < n; i++) {
        if (t[i + 1] - t[i] > 1.5 * dt_med || t[i] - t[i - 1] > 1.5 * dt_med) continue;
        double d = w.rr[i + 1] - 2 * w.rr[i] + w.rr[i - 1];
        d2 += d * d;
        m2++;
    }
    double noise = m2 ? sqrt(d2 / (6.0 * (double)m2)) : NAN;
    out->noise_m = noise;
    // The geometric fit's essential bias: isotropic noise moves points outward
    // on average, E[distance] = R + sigma^2 / (2 R) (Al-Sharadqah & Chernov 2009).
    double var_fit = isfinite(noise) ? noise * noise * noise_gain : 0;
    double R_geom = par[TB_GP_R];
    double R = (R_geom - var_fit / (2 * R_geom)) / G;
    out->radius_raw_m = R_geom / G;

    // --- influence of each sample on the estimates (estimating equations) ---
    // For least squares, theta* - theta ~ -(J'J)^-1 sum_i J_i' r_i; the angular
    // rate adds its own regression term and the effect of the centre's error
    // on the angles (g = d omega / d centre).
    w.psi = calloc(n * (size_t)q, sizeof(double));
    if (!w.psi) { st = tb_fail(TB_ERR_NOMEM, "orbit: out of memory"); goto done; }
    double JtJ[TB_GP_MAX * TB_GP_MAX] = {0}, Jr[TB_GP_MAX], rss = 0;
    for (size_t j = 0; j < nf; j++) {
        double r = tb_geom_resid(par, np, fx[j], fy[j], w.ftau[j], Jr);
        rss += r * r;
        for (int a = 0; a < np; a++)
            for (int b = 0; b < np; b++) JtJ[a * np + b] += Jr[a] * Jr[b];
    }
    out->rms_residual_m = sqrt(rss / (double)nf);
    gsl_matrix_view Hv = gsl_matrix_view_array(JtJ, (size_t)np, (size_t)np);
    if (gsl_linalg_cholesky_decomp1(&Hv.matrix) != GSL_SUCCESS || gsl_linalg_cholesky_invert(&Hv.matrix) != GSL_SUCCESS) {
        st = tb_fail(TB_ERR_SOLVER, "orbit: the fit is degenerate (singular normal matrix); the points do not determine %s",
                     np == 5 ? "a drifting circle" : "a circle");
        goto done;
    }
    const double *Hi = JtJ; // (J'J)^-1, in place
    double gv[TB_GP_MAX] = {0};
    for (size_t i = 0; i < n; i++) {
        double cx = par[TB_GP_CX], cy = par[TB_GP_CY], tau = t[i] - tcen;
        if (np == 5) { cx += par[TB_GP_VX] * tau; cy += par[TB_GP_VY] * tau; }
        double dx = x[i] - cx, dy = y[i] - cy, r2 = dx * dx + dy * dy;
        if (!(r2 > 0)) continue;
        double wgt = (t[i] - tbar) / stt;
        gv[TB_GP_CX] += wgt * dy / r2;
        gv[TB_GP_CY] -= wgt * dx / r2;
        if (np == 5) { gv[TB_GP_VX] += wgt * tau * dy / r2; gv[TB_GP_VY] -= wgt * tau * dx / r2; }
    }
    for (size_t j = 0; j < nf; j++) {
        double r = tb_geom_resid(par, np, fx[j], fy[j], w.ftau[j], Jr);
        double *p = w.psi + (fidx ? fidx[j] : j) * (size_t)q;
        for (int a = 0; a < np; a++) {
            double s = 0;
            for (int b = 0; b < np; b++) s -= Hi[a * np + b] * Jr[b] * r;
            p[a] += s;
            p[np] += gv[a] * s;
        }
    }
    for (size_t i = 0; i < n; i++) w.psi[i * (size_t)q + (size_t)np] += (t[i] - tbar) * w.eth[i] / stt;

    // --- covariance: moving-block bootstrap of the influences ---
    // Resampling blocks of consecutive samples keeps their autocorrelation
    // (Kuensch 1989); resampling the estimating equations rather than refitting
    // is the estimating-function bootstrap (Hu & Kalbfleisch 2000), cheap
    // enough for 10^5 samples. Block length: at least n^(1/3), three
    // correlation times of the residuals, and whole tail-beat cycles.
    double cov[(TB_GP_MAX + 1) * (TB_GP_MAX + 1)] = {0};
    size_t blk = (size_t)ceil(cbrt((double)n));
    double tau_r = corr_time(w.rr, n), ctau = fmax(tau_r, corr_time(w.eth, n));
    if (3 * ctau > (double)blk) blk = (size_t)ceil(3 * ctau);
    if (isfinite(beat)) {
        size_t per = (size_t)ceil(1 / (beat * dt_med));
        blk = per * ((blk + per - 1) / per);
    }
    if (blk > n / (2 * (size_t)np)) blk = n / (2 * (size_t)np) ? n / (2 * (size_t)np) : 1;
    // The fit makes residuals within a block negatively correlated (the hat
    // matrix absorbs about np / n of every local sum), so block sums of the
    // influences fall short by a factor 1 - np blk / n; undo it. With blk = 1
    // this is the usual n / (n - p) degrees-of-freedom factor.
    double dof = (double)n / (double)(n - (size_t)np * blk);
    // A block of length l holds only the fraction 1 - (tau / l)(1 - e^(-l/tau))
    // of the long-run variance of errors with exponential correlation time tau
    // (the covariance reaching across block boundaries is lost). That matters
    // for the radius, whose influence sums the radial residuals with constant
    // weight (zero-frequency variance); the centre, drift and rate influences
    // carry weights that rotate with the orbit and lose much less (checked by
    // Monte Carlo with AR(1) tracking errors). Restore it for the radius.
    double keep_r = tau_r > 0.5 ? fmax(0.5, 1 - tau_r / (double)blk * (1 - exp(-(double)blk / tau_r))) : 1;
    double gain[TB_GP_MAX + 1];
    for (int a = 0; a < q; a++) gain[a] = a == TB_GP_R ? 1 / sqrt(keep_r) : 1;
    double nblocks_eff = (double)n / (double)blk;
    if (o.bootstrap > 0) {
        int B = o.bootstrap;
        // Circular blocks (Politis & Romano 1992): every sample is drawn equally
        // often, so the first and last samples, which weigh most on the drift
        // and the period, are not under-represented as in plain moving blocks.
        // Blocks start on a lattice of step blk/8 (a negligible restriction),
        // so that their sums, computed in one sliding pass, stay in cache for
        // the random draws.
        size_t step = blk / 8 ? blk / 8 : 1, ns = (n + step - 1) / step, nbk = (n + blk - 1) / blk;
        w.pre = malloc(ns * (size_t)q * sizeof(double));
        w.rep = malloc((size_t)B * (size_t)q * sizeof(double));
        rng = gsl_rng_alloc(gsl_rng_mt19937);
        if (!w.pre || !w.rep || !rng) { st = tb_fail(TB_ERR_NOMEM, "orbit: out of memory"); goto done; }
        gsl_rng_set(rng, o.seed);
        double S[TB_GP_MAX + 1] = {0};
        for (size_t i = 0; i < blk; i++)
            for (int a = 0; a < q; a++) S[a] += w.psi[i * (size_t)q + (size_t)a];
        for (size_t k = 0; k < ns; k++) {
            memcpy(w.pre + k * (size_t)q, S, (size_t)q * sizeof(double));
            size_t s0 = k * step;
            for (size_t j = 0; j < step; j++) {
                const double *in = w.psi + ((s0 + blk + j) % n) * (size_t)q, *outp = w.psi + ((s0 + j) % n) * (size_t)q;
                for (int a = 0; a < q; a++) S[a] += in[a] - outp[a];
            }
        }
        double mean[TB_GP_MAX + 1] = {0};
        for (int b = 0; b < B; b++) {
            double *rp = w.rep + (size_t)b * (size_t)q;
            for (int a = 0; a < q; a++) rp[a] = 0;
            for (size_t k = 0; k < nbk; k++) {
                const double *sk = w.pre + (size_t)gsl_rng_uniform_int(rng, ns) * (size_t)q;
                for (int a = 0; a < q; a++) rp[a] += sk[a];
            }
            for (int a = 0; a < q; a++) mean[a] += rp[a] / B;
        }
        // nbk blocks of blk samples resample nbk*blk >= n samples: rescale to n.
        double scale = dof * (double)n / (double)(nbk * blk) / (B > 1 ? B - 1 : 1);
        for (int b = 0; b < B; b++) {
            const double *rp = w.rep + (size_t)b * (size_t)q;
            for (int a = 0; a < q; a++)
                for (int c = 0; c < q; c++) cov[a * q + c] += (rp[a] - mean[a]) * (rp[c] - mean[c]) * scale * gain[a] * gain[c];
        }
        out->bootstrap = B;
        out->block_len = (int)blk;
        if (nblocks_eff < 10)
            warn(out, "only %.0f independent blocks of %zu samples: rough standard errors", nblocks_eff, blk);
    } else {
        // Naive errors for independent noise: sigma^2 (J'J)^-1 and the regression SE.
        double s2 = rss / (double)(nf - (size_t)np), se2 = 0;
        for (size_t i = 0; i < n; i++) se2 += w.eth[i] * w.eth[i];
        se2 /= (double)(n - 2);
        for (int a = 0; a < np; a++)
            for (int c = 0; c < np; c++) cov[a * q + c] = s2 * Hi[a * np + c];
        double gcg = 0;
        for (int a = 0; a < np; a++)
            for (int c = 0; c < np; c++) gcg += gv[a] * cov[a * q + c] * gv[c];
        cov[q * q - 1] = se2 / stt + gcg;
        warn(out, "no bootstrap: naive standard errors that assume independent noise");
    }

    // --- results ---
    out->center_x_m = par[TB_GP_CX];
    out->center_y_m = par[TB_GP_CY];
    out->center_se_x_m = sqrt(cov[TB_GP_CX * q + TB_GP_CX]);
    out->center_se_y_m = sqrt(cov[TB_GP_CY * q + TB_GP_CY]);
    out->center_se_m = sqrt(0.5 * (cov[TB_GP_CX * q + TB_GP_CX] + cov[TB_GP_CY * q + TB_GP_CY]));
    out->radius_fit_m = R;
    out->radius_fit_se_m = sqrt(cov[TB_GP_R * q + TB_GP_R]) / G;
    double om_se = sqrt(cov[q * q - 1]);
    out->period_fit_s = TWO_PI / fabs(omega);
    out->period_fit_se_s = TWO_PI / (omega * omega) * om_se;
    if (np == 5) {
        double vx = par[TB_GP_VX], vy = par[TB_GP_VY];
        double cxx = cov[TB_GP_VX * q + TB_GP_VX], cyy = cov[TB_GP_VY * q + TB_GP_VY], cxy = cov[TB_GP_VX * q + TB_GP_VY];
        out->drift_vx_mps = vx;
        out->drift_vy_mps = vy;
        out->drift_se_vx_mps = sqrt(cxx);
        out->drift_se_vy_mps = sqrt(cyy);
        // Wald test of v = 0 with the bootstrap covariance; as that covariance
        // rests on about n / blk independent blocks, Hotelling's T^2 (F
        // distribution) rather than chi^2 keeps the test's size at 5 %.
        double det = cxx * cyy - cxy * cxy;
        if (det > 0) {
            double W = (vx * vx * cyy - 2 * vx * vy * cxy + vy * vy * cxx) / det;
            double d = o.bootstrap > 0 ? fmin((double)o.bootstrap, nblocks_eff) - 1 : INFINITY;
            out->drift_p_value = isfinite(d) && d > 3 ? gsl_cdf_fdist_Q(W * (d - 1) / (2 * d), 2, d - 1) : exp(-W / 2);
            out->drift_significant = out->drift_p_value < 0.05;
        }
    }
    snprintf(out->method, sizeof out->method, "geometric fit %s, %s centre",
             o.cycle_average ? "to the cycle-averaged path" : "through the weave", np == 5 ? "drifting" : "fixed");
    out->radius_m = out->radius_fit_m;
    out->radius_se_m = out->radius_fit_se_m;
    out->period_s = out->period_fit_s;
    out->period_se_s = out->period_fit_se_s;

    // --- per revolution: boundary times where the angle passes pi/4 + 2 pi k,
    // each from a local line through the samples within pi/4 of the level ---
    {
        double sgn = out->yaw_sign, th0 = w.th[0];
        size_t i0 = 0;
        int nbnd = 0;
        double *lt = sc, *lp = sc + n; // scratch for local fits
        for (int k = 0; nbnd <= TB_ORBIT_MAX_REV; k++) {
            double lev = M_PI / 4 + TWO_PI * k;
            while (i0 < n && sgn * (w.th[i0] - th0) < lev - M_PI / 4) i0++;
            size_t i1 = i0;
            while (i1 < n && sgn * (w.th[i1] - th0) <= lev + M_PI / 4) i1++;
            if (i1 >= n || i1 - i0 < 3) break;
            for (size_t i = i0; i < i1; i++) { lt[i - i0] = t[i]; lp[i - i0] = sgn * (w.th[i] - th0); }
            double a, xb, sxx, b = line_fit(lt, lp, i1 - i0, &a, &xb, &sxx);
            if (!(b > 0)) break;
            out->rev_t_s[nbnd++] = xb + (lev - a) / b;
        }
        out->nrev = nbnd > 1 ? nbnd - 1 : 0;
        double *px = sc, *py = sc + n;
        size_t j = 0;
        for (int k = 0; k < out->nrev; k++) {
            out->rev_period_s[k] = out->rev_t_s[k + 1] - out->rev_t_s[k];
            while (j < nf && ft[j] < out->rev_t_s[k]) j++;
            size_t m = 0;
            for (size_t jj = j; jj < nf && ft[jj] < out->rev_t_s[k + 1]; jj++, m++) {
                px[m] = fx[jj] - (np == 5 ? par[TB_GP_VX] * w.ftau[jj] : 0);
                py[m] = fy[jj] - (np == 5 ? par[TB_GP_VY] * w.ftau[jj] : 0);
            }
            // The Hyper fit has no essential bias (Al-Sharadqah & Chernov 2009),
            // so per revolution it needs no sigma^2 / (2 R) correction, and it
            // costs one pass over the points.
            double cf[3];
            out->rev_radius_m[k] = m >= 6 && tb_circle_hyper(px, py, m, cf) == TB_OK ? cf[2] / G : NAN;
        }
        tb_clear_error();
        if (out->nrev >= 2) {
            double mr, mp;
            mean_sd(out->rev_radius_m, out->nrev, &mr, &out->radius_rev_sd_m);
            mean_sd(out->rev_period_s, out->nrev, &mp, &out->period_rev_sd_s);
        }
    }

    // --- the paper's protocol ---
    if (o.protocol == TB_ORBIT_YARDSTICK) {
        yardstick(t, x, y, n, dt_med, noise, out);
        if (out->nchord == 0) {
            st = tb_fail(TB_ERR_INPUT, "orbit: yardstick protocol: the robot did not cross the line through the leftmost "
                         "and rightmost points twice in the window [%g, %g] s", out->t_from_s, out->t_to_s);
            goto done;
        }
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
        if (out->nchord < 2) warn(out, "yardstick: one chord only, no uncertainty");
        snprintf(out->method, sizeof out->method, "yardstick protocol (Sec 3.1), %d chords", out->nchord);
    }

done:
    gsl_rng_free(rng);
    work_free(&w);
    return st;
}
