// The campaign as discovery loads it: each trial's samples after t_start,
// tracking glitches rejected from the data alone, the measured or estimated
// initial state, the measurement noise, and the choice of held-out trials.
#include "trials.h"

#include <gsl/gsl_multifit.h>
#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "names.h"
#include "run.h"
#include "tailbeat/subset.h"
#include "tailbeat/batch.h"
#include "tailbeat/traj.h"

void dz_campaign_free(dz_campaign *c)
{
    for (int i = 0; i < c->n; i++) {
        free(c->tr[i].t);
        free(c->tr[i].x);
        free(c->tr[i].y);
        free(c->tr[i].psi);
        free(c->tr[i].u);
        free(c->tr[i].v);
        free(c->tr[i].r);
    }
    free(c->tr);
    memset(c, 0, sizeof *c);
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

// --- robust loading ------------------------------------------------------------
//
// Tracking glitches (reflections, identity swaps: jumps of centimetres on a
// few samples) are rejected before any fit, from the data alone, so that
// every candidate model and the held-out scores see the same samples.

#define GLITCH_HALF 5       // running median over 2 * 5 + 1 samples: glitches of up to 5 in a row
#define GLITCH_K 8.0        // robust SDs
#define GLITCH_FLOOR_M 0.015 // never below 15 mm (the motion's own curvature, smooth tracks)

double dz_median(double *v, int n)
{
    qsort(v, (size_t)n, sizeof *v, cmp_double);
    return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

// Distance of every sample from the running median of its neighbourhood.
static void median_distance(const dz_trial *t, double *dist)
{
    double bx[2 * GLITCH_HALF + 1], by[2 * GLITCH_HALF + 1];
    for (size_t k = 0; k < t->n; k++) {
        size_t a = k >= GLITCH_HALF ? k - GLITCH_HALF : 0, b = k + GLITCH_HALF < t->n ? k + GLITCH_HALF : t->n - 1;
        int m = 0;
        for (size_t i = a; i <= b; i++, m++) {
            bx[m] = t->x[i];
            by[m] = t->y[i];
        }
        double mx = dz_median(bx, m), my = dz_median(by, m);
        dist[k] = hypot(t->x[k] - mx, t->y[k] - my);
    }
}

// Drops samples farther than max(GLITCH_K robust SDs, GLITCH_FLOOR_M) from
// the running median; the count goes to t->discounted.
static tb_status reject_glitches(dz_trial *t, const char *id)
{
    double *dist = malloc(2 * t->n * sizeof *dist);
    if (!dist) return tb_fail(TB_ERR_NOMEM, "trial '%s': out of memory", id);
    median_distance(t, dist);
    memcpy(dist + t->n, dist, t->n * sizeof *dist);
    // The distance of a 2-D Gaussian error is Rayleigh: median 1.1774 sigma.
    double sigma = dz_median(dist + t->n, (int)t->n) / 1.1774;
    double lim = GLITCH_K * sigma > GLITCH_FLOOR_M ? GLITCH_K * sigma : GLITCH_FLOOR_M;
    size_t m = 0;
    for (size_t k = 0; k < t->n; k++) {
        if (dist[k] > lim) continue;
        t->t[m] = t->t[k];
        t->x[m] = t->x[k];
        t->y[m] = t->y[k];
        if (t->psi) t->psi[m] = t->psi[k];
        if (t->u) {
            t->u[m] = t->u[k];
            t->v[m] = t->v[k];
            t->r[m] = t->r[k];
        }
        m++;
    }
    t->discounted = (int)(t->n - m);
    t->n = m;
    free(dist);
    return TB_OK;
}

static double det3(double M[3][3])
{
    return M[0][0] * (M[1][1] * M[2][2] - M[1][2] * M[2][1]) - M[0][1] * (M[1][0] * M[2][2] - M[1][2] * M[2][0]) +
           M[0][2] * (M[1][0] * M[2][1] - M[1][1] * M[2][0]);
}

// Least-squares quadratic c0 + c1 t + c2 t^2 through (t[k], y[k]) for the k
// with use[k] (every k when use is NULL; Cramer's rule), and (A^-1)_00: the
// variance of c0 per unit sample variance. False when singular.
static bool quad_fit(const double *t, const double *y, const bool *use, size_t n, double c[3], double *inv00)
{
    double A[3][3] = {{0}}, b[3] = {0};
    for (size_t k = 0; k < n; k++) {
        if (use && !use[k]) continue;
        double f[3] = {1, t[k], t[k] * t[k]};
        for (int i = 0; i < 3; i++) {
            for (int j = 0; j < 3; j++) A[i][j] += f[i] * f[j];
            b[i] += f[i] * y[k];
        }
    }
    double det = det3(A);
    if (!(fabs(det) > 0)) return false;
    for (int j = 0; j < 3; j++) {
        double M[3][3];
        memcpy(M, A, sizeof M);
        for (int i = 0; i < 3; i++) M[i][j] = b[i];
        c[j] = det3(M) / det;
    }
    *inv00 = (A[1][1] * A[2][2] - A[1][2] * A[2][1]) / det;
    return isfinite(c[0]) && *inv00 > 0;
}

// Initial body velocities of a track that starts in motion, from the
// positions of its first tail beat: a quadratic over one whole beat averages
// the weave out; its slope and curvature at t = 0 give the speed and the turn
// rate (no sideslip assumed: the per-trial fit then refines u0, v0, r0).
static void estimate_start(dz_trial *t)
{
    double T = t->pat.freq_hz > 0 ? 1 / t->pat.freq_hz : 1;
    size_t n = 0;
    while (n < t->n && t->t[n] <= T) n++;
    double cx[3], cy[3], inv00;
    // (Cramer's rule is well conditioned over one beat of samples.)
    if (!quad_fit(t->t, t->x, NULL, n, cx, &inv00) || !quad_fit(t->t, t->y, NULL, n, cy, &inv00)) return;
    double vx = cx[1], vy = cy[1], ax = 2 * cx[2], ay = 2 * cy[2], v2 = vx * vx + vy * vy;
    t->uvr0[0] = sqrt(v2);
    t->uvr0[1] = 0;
    t->uvr0[2] = v2 > 1e-8 ? (vx * ay - vy * ax) / v2 : 0;
}

// A track's typical speed over ground: the median of its displacements over
// one tail beat, per second (the weave cancels over a whole beat). 0 when
// the track is shorter than a beat.
static double beat_speed(const dz_trial *t)
{
    const double T = t->pat.freq_hz > 0 ? 1 / t->pat.freq_hz : 1;
    size_t nb = 0;
    double *d = malloc(t->n * sizeof *d);
    if (!d) return 0;
    for (size_t k = 0, j = 0; k < t->n; k++) {
        while (j < t->n && t->t[j] - t->t[k] < T) j++;
        if (j >= t->n) break;
        d[nb++] = hypot(t->x[j] - t->x[k], t->y[j] - t->y[k]) / (t->t[j] - t->t[k]);
    }
    double v = nb ? dz_median(d, (int)nb) : 0;
    free(d);
    return v;
}

// Whether a track that the manifest does not mark begins at rest: the speed
// at t_start of its smooth course over the first two tail beats (a
// quadratic, with the weave of the beat as a sinusoid beside it) against the
// track's typical speed (the median of its displacements over one beat,
// over which the weave cancels). From rest the robot is still accelerating
// through the first beats, so its starting speed is a small fraction of the
// typical one; a window of a robot already swimming starts near it. A track
// too short to tell is taken as moving: its start velocities are then fitted.
static bool starts_at_rest(const dz_trial *t)
{
    const double T = t->pat.freq_hz > 0 ? 1 / t->pat.freq_hz : 1, w = 2 * M_PI / T;
    if (t->n < 12 || t->t[t->n - 1] - t->t[0] < 3 * T) return false;
    size_t n = 0;
    while (n < t->n && t->t[n] - t->t[0] <= 2 * T) n++;
    if (n < 10) return false;
    gsl_matrix *X = gsl_matrix_alloc(n, 5), *cov = gsl_matrix_alloc(5, 5);
    gsl_vector *yx = gsl_vector_alloc(n), *yy = gsl_vector_alloc(n), *cx = gsl_vector_alloc(5), *cy = gsl_vector_alloc(5);
    gsl_multifit_linear_workspace *ws = gsl_multifit_linear_alloc(n, 5);
    bool ok = X && cov && yx && yy && cx && cy && ws;
    double v0 = NAN, chi2;
    if (ok) {
        for (size_t k = 0; k < n; k++) {
            double tk = t->t[k] - t->t[0];
            double f[5] = {1, tk, tk * tk, sin(w * tk), cos(w * tk)};
            for (int j = 0; j < 5; j++) gsl_matrix_set(X, k, (size_t)j, f[j]);
            gsl_vector_set(yx, k, t->x[k]);
            gsl_vector_set(yy, k, t->y[k]);
        }
        ok = gsl_multifit_linear(X, yx, cx, cov, &chi2, ws) == GSL_SUCCESS &&
             gsl_multifit_linear(X, yy, cy, cov, &chi2, ws) == GSL_SUCCESS;
        if (ok) v0 = hypot(gsl_vector_get(cx, 1), gsl_vector_get(cy, 1)); // the smooth course's slope at t_start
    }
    gsl_multifit_linear_free(ws);
    gsl_matrix_free(X);
    gsl_matrix_free(cov);
    gsl_vector_free(yx);
    gsl_vector_free(yy);
    gsl_vector_free(cx);
    gsl_vector_free(cy);
    if (!ok) return false;
    double vtyp = beat_speed(t);
    return isfinite(v0) && vtyp > 0 && v0 < 0.5 * vtyp;
}

// --- measured start ------------------------------------------------------------
//
// A file with body-velocity columns (the real STATES files, synth --columns
// body) measures the initial state. Its value at t_start is a local fit,
// with an SE from the column's own scatter, never a single sample: the
// columns are as noisy as a tracker's derivatives (a few mm/s, 0.05 rad/s).

#define MEAS_MIN 7          // samples of the local fit at least
#define MEAS_MAX 64         // and at most (a shorter span at high frame rates)
#define MEAS_K 3.0          // SDs: a sample farther from the first local fit is dropped

// Robust per-sample scatter of a column about its smooth course: second
// differences of evenly spaced samples, var = 6 sd^2 for white noise
// (1.4826 MAD about their median; a beat's own curvature over 2/30 s is far
// below the noise). NaN when fewer than 10 differences.
static double column_sd(const dz_trial *t, const double *y)
{
    if (t->n < 3) return NAN;
    double *d2 = malloc(t->n * sizeof *d2);
    if (!d2) return NAN;
    const double dt = 1.0 / t->fs_hz;
    int m = 0;
    for (size_t k = 1; k + 1 < t->n; k++) {
        if (fabs(t->t[k] - t->t[k - 1] - dt) > 0.25 * dt || fabs(t->t[k + 1] - t->t[k] - dt) > 0.25 * dt) continue;
        double a = y[k + 1] - 2 * y[k] + y[k - 1];
        if (isfinite(a)) d2[m++] = a;
    }
    double sd = NAN;
    if (m >= 10) {
        double med = dz_median(d2, m);
        for (int k = 0; k < m; k++) d2[k] = fabs(d2[k] - med);
        sd = 1.4826 * dz_median(d2, m) / sqrt(6.0);
    }
    free(d2);
    return sd;
}

// RMS scatter of the used samples about the quadratic c (n - 3 degrees of
// freedom); NaN with fewer than 4.
static double quad_scatter(const double *t, const double *y, const bool *use, size_t n, const double c[3])
{
    double ss = 0;
    int m = 0;
    for (size_t k = 0; k < n; k++)
        if (use[k]) {
            ss += pow(y[k] - (c[0] + c[1] * t[k] + c[2] * t[k] * t[k]), 2);
            m++;
        }
    return m > 3 ? sqrt(ss / (m - 3)) : NAN;
}

// Robust value at t_start of a measured column: a quadratic over the first
// quarter tail beat (at least MEAS_MIN finite samples; over a quarter beat
// the weave's curvature stays within a quadratic), refitted without the
// samples farther than MEAS_K SD from the first fit when enough remain.
// The SD is the larger of the column's per-sample scatter sd and the local
// fit's own: a column that moves faster than a quadratic follows (a measured
// yaw rate can) gets a wider prior, not a confident wrong one.
// SE = SD sqrt((A^-1)_00).
static bool column_start(const dz_trial *t, const double *y, double sd, double *v0, double *se)
{
    const double span = t->pat.freq_hz > 0 ? 0.25 / t->pat.freq_hz : 0.25;
    size_t n = 0;
    int good = 0;
    while (n < t->n && n < MEAS_MAX && (t->t[n] - t->t[0] <= span || good < MEAS_MIN)) good += isfinite(y[n++]);
    if (good < MEAS_MIN || !(sd > 0)) return false;
    bool use[MEAS_MAX], keep[MEAS_MAX];
    double ts[MEAS_MAX], c[3], inv00;
    for (size_t k = 0; k < n; k++) {
        use[k] = isfinite(y[k]);
        ts[k] = t->t[k] - t->t[0];
    }
    if (!quad_fit(ts, y, use, n, c, &inv00)) return false;
    double s = fmax(sd, quad_scatter(ts, y, use, n, c));
    int kept = 0;
    for (size_t k = 0; k < n; k++) {
        keep[k] = use[k] && fabs(y[k] - (c[0] + c[1] * ts[k] + c[2] * ts[k] * ts[k])) <= MEAS_K * s;
        kept += keep[k];
    }
    double c2[3], inv2;
    if (kept < good && kept >= MEAS_MIN && quad_fit(ts, y, keep, n, c2, &inv2)) {
        memcpy(c, c2, sizeof c2);
        inv00 = inv2;
        s = fmax(sd, quad_scatter(ts, y, keep, n, c));
    }
    if (!isfinite(s)) return false;
    *v0 = c[0];
    *se = s * sqrt(inv00);
    return true;
}

// The measured start of a file with u, v, r columns (and the heading, when
// it has one): values, SEs and column scatters into t->meas*, the values as
// the starting u0, v0, r0, and start 'm'; nothing when a column has too few
// samples at the start. Also the trial's position noise, the unit of the
// prior rows.
static void measured_start(dz_trial *t)
{
    if (!t->u) return;
    double *col[4] = {t->u, t->v, t->r, t->psi};
    double val[4] = {0}, se[4] = {0}, sd[4] = {0};
    for (int q = 0; q < 4; q++) {
        if (!col[q]) continue;
        sd[q] = column_sd(t, col[q]);
        if (!column_start(t, col[q], sd[q], &val[q], &se[q])) return; // too few samples: estimated instead
    }
    double sx = column_sd(t, t->x), sy = column_sd(t, t->y);
    t->noise_m = sqrt(0.5 * (sx * sx + sy * sy));
    if (!(t->noise_m > 0)) return;
    memcpy(t->meas0, val, sizeof val);
    memcpy(t->meas0_se, se, sizeof se);
    memcpy(t->meas_sd, sd, sizeof sd);
    memcpy(t->uvr0, val, 3 * sizeof *val);
    t->start = 'm';
}

// Reads the samples after t_start; *pre tells whether the file holds valid
// samples before it (the robot seen before its tail starts).
static tb_status read_samples(const tb_trial *row, double max_dur, dz_trial *t, bool *pre)
{
    tb_traj tr;
    tb_status st = tb_trial_read_traj(row, &tr); // with the row's calibration, if any
    if (st) {
        tb_error_prefix(row->id);
        return st;
    }
    const double *T = tr.col[TB_COL_T], *psi = tr.col[TB_COL_PSI];
    const double *u = tr.col[TB_COL_U], *v = tr.col[TB_COL_V], *r = tr.col[TB_COL_R];
    const bool uvr = u && v && r;
    t->t = malloc(tr.n * sizeof(double));
    t->x = malloc(tr.n * sizeof(double));
    t->y = malloc(tr.n * sizeof(double));
    if (psi) t->psi = malloc(tr.n * sizeof(double));
    if (uvr) {
        t->u = malloc(tr.n * sizeof(double));
        t->v = malloc(tr.n * sizeof(double));
        t->r = malloc(tr.n * sizeof(double));
    }
    if (!t->t || !t->x || !t->y || (psi && !t->psi) || (uvr && (!t->u || !t->v || !t->r))) {
        tb_traj_free(&tr);
        return tb_fail(TB_ERR_NOMEM, "trial '%s': out of memory", row->id);
    }
    *pre = false;
    for (size_t k = 0; k < tr.n; k++) {
        double tt = T[k] - row->t_start_s;
        if (tt < -1e-6 && tb_traj_valid(&tr, k)) *pre = true;
        if (tt < -1e-6 || tt > max_dur || !tb_traj_valid(&tr, k)) continue;
        if (tt < 0) tt = 0; // t_start printed with fewer digits than the samples
        if (psi && !isfinite(psi[k])) continue;
        t->t[t->n] = tt;
        t->x[t->n] = tr.col[TB_COL_X][k];
        t->y[t->n] = tr.col[TB_COL_Y][k];
        if (psi) t->psi[t->n] = psi[k];
        if (uvr) { // measured body velocities (NaN where the file has none)
            t->u[t->n] = u[k];
            t->v[t->n] = v[k];
            t->r[t->n] = r[k];
        }
        t->n++;
    }
    tb_traj_free(&tr);
    return TB_OK;
}

static tb_status load_trial(const tb_trial *row, int index, double max_dur, dz_trial *t)
{
    memset(t, 0, sizeof *t);
    t->index = index;
    t->start = 'r';
    t->phase_alt_dchi2 = INFINITY; // until a phase scan finds another mode
    if (row->is_video)
        return tb_fail(TB_ERR_INPUT, "trial '%s': source '%s' is a video; track it first (tailbeat track) and list the "
                                     "trajectory CSV", row->id, row->source);
    t->pat = tb_pattern_deg(row->bias_deg, row->amp_deg, row->freq_hz);
    t->pat.phase_rad = row->phase_deg * M_PI / 180;
    bool pre = false;
    tb_status st = read_samples(row, max_dur, t, &pre);
    if (st == TB_OK && t->n >= 30) st = reject_glitches(t, row->id);
    if (st) return st;
    if (t->n < 30)
        return tb_fail(TB_ERR_INPUT, "trial '%s' (%s): only %zu valid samples after t_start = %g s (need 30)", row->id,
                       row->source, t->n, row->t_start_s);
    // A recording that begins while the robot already swims, well after
    // t_start (the command began unseen), starts at its first sample: its
    // state there is fitted and its tail's phase advanced to it. Simulated
    // from t_start instead, with velocities fitted there, the track came
    // from whatever the model's periodic response made of them seconds
    // before the first sample: a spin or a surge there only turns or shifts
    // the track, as the fitted pose does, so on the scorecard's windows (10
    // to 30 s into each trial) every fit stalled and every covariance was
    // singular. A manifest's `rest` keeps t_start: from rest the model is
    // exact over the unseen part.
    t->t0_file_s = row->t_start_s;
    const bool late = row->start != TB_START_REST && !pre && t->t[0] > 0.25 / row->freq_hz;
    if (late) {
        const double lead = t->t[0];
        for (size_t k = 0; k < t->n; k++) t->t[k] -= lead;
        t->pat.phase_rad = fmod(t->pat.phase_rad + 2 * M_PI * row->freq_hz * lead, 2 * M_PI);
        t->t0_file_s += lead;
        t->lead_s = lead;
    }
    double dur = t->t[t->n - 1] - t->t[0];
    if (!row->phase_given) {
        // The phase is periodic over one beat: a shorter track cannot fix it.
        if (dur * row->freq_hz < 1)
            return tb_fail(TB_ERR_INPUT, "trial '%s' (%s): %.3g s of track after t_start is shorter than one tail beat "
                           "(%.3g s at %g Hz), so its tail-beat phase cannot be identified; give phase_deg in the "
                           "manifest or a longer track", row->id, row->source, dur, 1 / row->freq_hz, row->freq_hz);
        t->fit_nu |= 1u << DZ_NU_PHASE;
    }
    if (t->psi) { // unwrap the measured heading
        for (size_t k = 1; k < t->n; k++) {
            double d = t->psi[k] - t->psi[k - 1];
            t->psi[k] -= 2 * M_PI * round(d / (2 * M_PI));
        }
    }
    // Median sampling rate.
    size_t m = t->n - 1;
    double *dt = malloc(m * sizeof *dt);
    if (!dt) return tb_fail(TB_ERR_NOMEM, "trial '%s': out of memory", row->id);
    for (size_t k = 0; k < m; k++) dt[k] = t->t[k + 1] - t->t[k];
    qsort(dt, m, sizeof *dt, cmp_double);
    t->fs_hz = 1.0 / dt[m / 2];
    free(dt);
    // A track that begins at t_start shows a robot already swimming: its
    // initial body velocities are measured (then fitted with the measurement
    // as a prior) or estimated from the track (then fitted freely).
    measured_start(t);
    // A manifest's `start` decides; else samples before t_start show the
    // robot standing before its tail starts; else the track's first beats.
    bool from_track = row->start == TB_START_UNKNOWN && !pre && !late && t->start != 'm' && starts_at_rest(t);
    bool rest = row->start == TB_START_REST || (row->start == TB_START_UNKNOWN && pre) || from_track;
    if (row->start == TB_START_REST && t->start == 'm') {
        t->start = 'r';
        memset(t->uvr0, 0, sizeof t->uvr0);
    }
    if (!rest) {
        if (t->start != 'm') {
            estimate_start(t);
            t->start = 'e';
        }
        t->fit_nu |= 1u << DZ_NU_U | 1u << DZ_NU_V | 1u << DZ_NU_R;
    } else if (t->start != 'm') {
        t->start = 'r';
    }
    if (from_track) { // at rest over ground or in the water (a current): the track cannot tell
        t->rest_fitted = true;
        t->fit_nu |= 1u << DZ_NU_U | 1u << DZ_NU_V | 1u << DZ_NU_R;
    }
    return TB_OK;
}


// Measurement noise per coordinate from second differences of consecutive
// samples: var(x[k+1] - 2 x[k] + x[k-1]) = 6 sigma^2 for white noise (the
// motion's own curvature at 30 Hz is far below a millimetre).
static double noise_floor(const dz_campaign *c)
{
    double s = 0;
    size_t n = 0;
    for (int i = 0; i < c->n; i++) {
        const dz_trial *t = &c->tr[i];
        double dt = 1.0 / t->fs_hz;
        for (size_t k = 1; k + 1 < t->n; k++) {
            if (fabs(t->t[k] - t->t[k - 1] - dt) > 0.25 * dt || fabs(t->t[k + 1] - t->t[k] - dt) > 0.25 * dt) continue;
            double ax = t->x[k + 1] - 2 * t->x[k] + t->x[k - 1], ay = t->y[k + 1] - 2 * t->y[k] + t->y[k - 1];
            s += ax * ax + ay * ay;
            n += 2;
        }
    }
    return n ? sqrt(s / (6.0 * (double)n)) : NAN;
}

// Reads every trial (of the subset, if one is set) and numbers the groups
// (patterns) in order of appearance.
tb_status dz_load_campaign(discovery_run *r)
{
    const tb_manifest *man = r->man;
    dz_campaign *c = &r->c;
    c->robot = r->o->robot;
    c->model = r->o->model;
    // Discovery's fits cross the edge where an effect or law takes a drag
    // coefficient below 0 at some pattern: a failed simulation there is a
    // cliff of 1 m per residual beside the optimum, and the search stalls at
    // it. The physical check on the final model rejects what ends there.
    c->model.drag_floor = true;
    c->rtol = r->o->rtol > 0 ? r->o->rtol : 1e-7;
    c->hmax = r->o->fixed_step_s > 0 ? r->o->fixed_step_s : 0;
    c->jac_fd = r->o->jacobian_fd;
    c->threads = r->o->threads;
    c->tr = calloc(man->n, sizeof *c->tr);
    r->train = malloc(man->n * sizeof *r->train);
    r->test = malloc(man->n * sizeof *r->test);
    r->out->trials = calloc(man->n, sizeof *r->out->trials);
    if (!c->tr || !r->train || !r->test || !r->out->trials) return tb_fail(TB_ERR_NOMEM, "discover: out of memory");
    tb_status st = TB_OK;
    for (size_t i = 0; i < man->n && st == TB_OK; i++) {
        if (r->o->subset[0] && !tb_subset_match(r->o->subset, &man->trials[i])) continue;
        st = load_trial(&man->trials[i], (int)i, r->o->max_duration_s, &c->tr[c->n]);
        if (st == TB_OK && c->tr[c->n].n > c->nmax) c->nmax = c->tr[c->n].n;
        c->n++;
    }
    if (st) return st;
    if (c->n == 0) return tb_fail(TB_ERR_INPUT, "discover: --subset %s matches no trial of %s", r->o->subset, man->path);
    for (int i = 0; i < c->n; i++) {
        const char *gi = man->trials[c->tr[i].index].group;
        c->tr[i].group = -1;
        for (int k = 0; k < i; k++)
            if (strcmp(man->trials[c->tr[k].index].group, gi) == 0) { c->tr[i].group = c->tr[k].group; break; }
        if (c->tr[i].group < 0) c->tr[i].group = c->ngroups++;
    }
    // What the listed effects' physical ranges are judged against.
    double *v = malloc((size_t)c->n * sizeof *v);
    if (!v) return tb_fail(TB_ERR_NOMEM, "discover: out of memory");
    for (int i = 0; i < c->n; i++) {
        v[i] = beat_speed(&c->tr[i]);
        c->bias_max_rad = fmax(c->bias_max_rad, fabs(c->tr[i].pat.bias_rad));
    }
    c->speed_mps = dz_median(v, c->n);
    free(v);
    return TB_OK;
}

// Holds out the last repetition of every pattern with two or more; without
// repetitions, falls back to leaving one pattern out.
static void hold_out_repetitions(discovery_run *r)
{
    dz_campaign *c = &r->c;
    int held = 0;
    for (int g = 0; g < c->ngroups; g++) {
        int cnt = 0, last = -1;
        for (int i = 0; i < c->n; i++) if (c->tr[i].group == g) { cnt++; last = i; }
        if (cnt >= 2) { c->tr[last].heldout = true; held++; }
    }
    r->rep_fallback = held == 0;
    if (held == 0) r->mode = TB_HOLDOUT_PATTERN;
    else snprintf(r->out->holdout_desc, sizeof r->out->holdout_desc,
                  "by repetition: %d training, %d held out (the last repetition of each of %d pattern%s with "
                  "repetitions)", c->n - held, held, held, held == 1 ? "" : "s");
}

// Holds out the trials and groups listed in o.split.
static tb_status hold_out_split(discovery_run *r)
{
    const tb_manifest *man = r->man;
    dz_campaign *c = &r->c;
    const char *split = r->o->split;
    // Every listed name must be a trial or a group: a typo would silently
    // move a trial meant for the test set into the training set.
    for (const char *p = split; *p;) {
        const char *e = strchr(p, ',');
        size_t len = e ? (size_t)(e - p) : strlen(p);
        char name[256];
        snprintf(name, sizeof name, "%.*s", (int)(len < sizeof name ? len : sizeof name - 1), p);
        bool known = false;
        for (int i = 0; i < c->n && !known; i++) {
            const tb_trial *row = &man->trials[c->tr[i].index];
            known = strcmp(row->id, name) == 0 || strcmp(row->group, name) == 0;
        }
        if (!known)
            return tb_fail(TB_ERR_INPUT, "discover: --holdout split: '%s' is no usable trial id or group of %s", name, man->path);
        if (!e) break;
        p = e + 1;
    }
    int held = 0;
    for (int i = 0; i < c->n; i++) {
        const tb_trial *row = &man->trials[c->tr[i].index];
        c->tr[i].heldout = dz_in_list(split, row->id) || dz_in_list(split, row->group);
        held += c->tr[i].heldout;
    }
    if (held == 0 || held == c->n)
        return tb_fail(TB_ERR_INPUT, "discover: --holdout split=%s selects %s of the %d trials (names are trial ids or "
                       "groups)", split, held ? "all" : "none", c->n);
    if (c->n - held < 2)
        return tb_fail(TB_ERR_INPUT, "discover: --holdout split=%s leaves %d training trial%s of %d: at least 2 are "
                       "needed to fit the model and test it", split, c->n - held, c->n - held == 1 ? "" : "s", c->n);
    snprintf(r->out->holdout_desc, sizeof r->out->holdout_desc, "declared split: %d training, %d held out (%.120s)",
             c->n - held, held, split);
    return TB_OK;
}

static tb_status hold_out_patterns(discovery_run *r)
{
    dz_campaign *c = &r->c;
    if (c->ngroups < 2) return tb_fail(TB_ERR_INPUT, "discover: one pattern without repetitions leaves nothing to hold out");
    // Each refit is trained on the trials of the other patterns.
    int fewest = c->n;
    for (int g = 0; g < c->ngroups; g++) {
        int in = 0;
        for (int i = 0; i < c->n; i++) in += c->tr[i].group == g;
        if (c->n - in < fewest) fewest = c->n - in;
    }
    if (fewest < 2)
        return tb_fail(TB_ERR_INPUT, "discover: %d trials in %d patterns%s: leaving one pattern out leaves %d training "
                       "trial%s, and at least 2 are needed to fit the model and test it: add patterns (3 or more) or "
                       "repetitions of them", c->n, c->ngroups, r->rep_fallback ? " without repetitions" : "", fewest,
                       fewest == 1 ? "" : "s");
    for (int i = 0; i < c->n; i++) c->tr[i].heldout = false;
    snprintf(r->out->holdout_desc, sizeof r->out->holdout_desc,
             "by pattern: leave one pattern out, each of the %d patterns held out in turn and the model refitted on "
             "the others (%d refits per candidate)%s", c->ngroups, c->ngroups,
             r->rep_fallback ? "; no pattern is repeated, so none can be held out by repetition" : "");
    return TB_OK;
}

// Marks the held-out trials, fills the index lists and the data summary.
tb_status dz_choose_heldout(discovery_run *r)
{
    tb_status st = TB_OK;
    r->mode = r->o->holdout;
    if (r->mode == TB_HOLDOUT_REP) hold_out_repetitions(r);
    if (r->mode == TB_HOLDOUT_SPLIT) st = hold_out_split(r);
    if (st == TB_OK && r->mode == TB_HOLDOUT_PATTERN) st = hold_out_patterns(r);
    if (st) return st;
    dz_campaign *c = &r->c;
    r->ntrain = r->ntest = 0;
    for (int i = 0; i < c->n; i++) {
        if (c->tr[i].heldout) r->test[r->ntest++] = i;
        else r->train[r->ntrain++] = i;
    }
    tb_discovery *out = r->out;
    out->n_trials = c->n;
    out->n_train = r->ntrain;
    out->n_heldout = r->mode == TB_HOLDOUT_PATTERN ? c->n : r->ntest;
    out->noise_m = noise_floor(c);
    snprintf(out->metric, sizeof out->metric,
             "RMS 2-D position error (m) over every sample of the held-out trials, after aligning each trial's start "
             "position and heading (rigid fit); models fitted on the training trials only");
    return TB_OK;
}

// At least this many training residuals per fitted parameter (model and
// pose): fewer cannot determine the parameters, let alone test them.
#define MIN_RESIDUALS_PER_PARAM 20

// Refuses a campaign too small for the parameters of the largest model of
// the leading step.
tb_status dz_check_campaign_size(discovery_run *r)
{
    size_t nres = 0;
    for (int i = 0; i < r->ntrain; i++) nres += 2 * r->c.tr[r->train[i]].n;
    int npmax = 0;
    for (int e = 1; e < TB_EFFECT_COUNT; e++)
        if ((r->o->effects_mask & (1u << e)) && tb_effect_nparams((tb_effect_id)e) > npmax) npmax = tb_effect_nparams((tb_effect_id)e);
    const int nb = r->o->fit_base ? (r->o->fit_tail_depth ? 4 : 3) : 0;
    int nnu = 0; // per-trial nuisances (phase, initial velocities)
    for (int i = 0; i < r->ntrain; i++)
        for (int q = 0; q < DZ_NNU; q++) nnu += (r->c.tr[r->train[i]].fit_nu >> q) & 1u;
    const int k = nb + npmax + 3 * r->ntrain + nnu;
    if (r->ntrain > 0 && nres >= (size_t)MIN_RESIDUALS_PER_PARAM * (size_t)k) {
        // One training trial would name an effect from a single track, and
        // its held-out test would say little: refuse.
        if (r->ntrain >= 2) return TB_OK;
        return tb_fail(TB_ERR_INPUT, "discover: %d trials split %s leave %d training trial: at least 2 are needed to fit "
                       "the model and test it on the held-out ones: add patterns or repetitions", r->c.n,
                       r->mode == TB_HOLDOUT_SPLIT ? "as declared" : "by repetition", r->ntrain);
    }
    return tb_fail(TB_ERR_INPUT, "discover: the campaign is too small: %d training trials give %zu residuals (2 per "
                   "sample) for %d parameters (%d model + 3 pose per trial + %d nuisances); at least %d residuals per "
                   "parameter (%d) are needed: add or lengthen trials", r->ntrain, nres, k, nb + npmax, nnu,
                   MIN_RESIDUALS_PER_PARAM, MIN_RESIDUALS_PER_PARAM * k);
}

