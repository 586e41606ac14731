// Model discovery: fit the base model and each candidate effect to a
// campaign's trajectories, score them on training (AICc, BIC, nested F test
// with the effective sample size) and on held-out trials, and name the effect
// that the data support (tailbeat discover; shared/formats.md).
#include "tailbeat/discover.h"

#include <gsl/gsl_cdf.h>
#include <gsl/gsl_errno.h>
#include <math.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "discover_int.h"
#include "edmd.h"
#include "identifiability.h"
#include "effects.h"
#include "extend.h"
#include "progress.h"
#include "json.h"
#include "outfile.h"
#include "tailbeat/batch.h"
#include "tailbeat/terms.h"
#include "tailbeat/traj.h"
#include "gsl_policy.h"

tb_discover_opts tb_discover_opts_default(void)
{
    tb_discover_opts o;
    memset(&o, 0, sizeof o);
    o.robot = tb_robot_default();
    o.fit_base = true;
    o.holdout = TB_HOLDOUT_REP;
    o.alpha = 0.01;
    o.min_gain_pct = 1;
    o.daicc_indist = 6;
    o.vif_max = 1e3;
    o.threads = 2;
    o.max_iter = 40;
    o.rtol = 1e-6;
    o.max_duration_s = 60;
    o.effects_mask = ~0u;
    o.max_steps = TB_DEFAULT_STEPS;
    o.stability = true;
    return o;
}

void tb_discovery_free(tb_discovery *d)
{
    if (!d) return;
    free(d->trials);
    d->trials = NULL;
}

static double now_s(void) { return dz_now_s(); }

// --- loading ----------------------------------------------------------------------

static void campaign_free(dz_campaign *c)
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

static double median_of(double *v, int n)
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
        double mx = median_of(bx, m), my = median_of(by, m);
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
    double sigma = median_of(dist + t->n, (int)t->n) / 1.1774;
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

// Whether a track that the manifest does not mark begins at rest: the speed
// at t_start of a quadratic over its first tail beat (the weave averages out
// over a whole beat) against the track's typical speed (the median of its
// displacements over one beat). From rest the robot is still accelerating
// through the first beat, so its starting speed is a small fraction of the
// typical one; a window of a robot already swimming starts near it. The
// threshold sits between the two, and above the starting speed's own noise.
static bool starts_at_rest(const dz_trial *t)
{
    double T = t->pat.freq_hz > 0 ? 1 / t->pat.freq_hz : 1;
    size_t n = 0;
    while (n < t->n && t->t[n] - t->t[0] <= T) n++;
    if (n < 6 || t->t[t->n - 1] - t->t[0] < 2 * T) return false; // too short to tell: fitted as moving
    double *ts = malloc(n * sizeof *ts);
    if (!ts) return false;
    for (size_t k = 0; k < n; k++) ts[k] = t->t[k] - t->t[0];
    // The slope at 0 of the quadratic is c1: fit with the time axis reversed
    // about T/2 would do the same; here the normal equations give c1 directly.
    double A[3][3] = {{0}}, bx[3] = {0}, by[3] = {0};
    for (size_t k = 0; k < n; k++) {
        double f[3] = {1, ts[k], ts[k] * ts[k]};
        for (int i = 0; i < 3; i++) {
            for (int j = 0; j < 3; j++) A[i][j] += f[i] * f[j];
            bx[i] += f[i] * t->x[k];
            by[i] += f[i] * t->y[k];
        }
    }
    free(ts);
    double det = det3(A);
    if (!(fabs(det) > 0)) return false;
    double M[3][3];
    memcpy(M, A, sizeof M);
    for (int i = 0; i < 3; i++) M[i][1] = bx[i];
    double vx = det3(M) / det;
    memcpy(M, A, sizeof M);
    for (int i = 0; i < 3; i++) M[i][1] = by[i];
    double vy = det3(M) / det;
    double v0 = hypot(vx, vy);
    // Typical speed: median displacement over one beat, per second.
    size_t nb = 0;
    double *d = malloc(t->n * sizeof *d);
    if (!d) return false;
    for (size_t k = 0, j = 0; k < t->n; k++) {
        while (j < t->n && t->t[j] - t->t[k] < T) j++;
        if (j >= t->n) break;
        d[nb++] = hypot(t->x[j] - t->x[k], t->y[j] - t->y[k]) / (t->t[j] - t->t[k]);
    }
    double vtyp = nb ? median_of(d, (int)nb) : 0;
    free(d);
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
        double med = median_of(d2, m);
        for (int k = 0; k < m; k++) d2[k] = fabs(d2[k] - med);
        sd = 1.4826 * median_of(d2, m) / sqrt(6.0);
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
// fit's own: a column that moves faster than a quadratic follows (the real
// files' yaw rate does) gets a wider prior, not a confident wrong one.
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
    // robot standing before its tail starts; else the track's first beat.
    bool rest = row->start == TB_START_REST ||
                (row->start == TB_START_UNKNOWN && (pre || (t->start != 'm' && starts_at_rest(t))));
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
    return TB_OK;
}

static bool in_list(const char *list, const char *name)
{
    size_t n = strlen(name);
    for (const char *p = list; *p;) {
        const char *e = strchr(p, ',');
        size_t len = e ? (size_t)(e - p) : strlen(p);
        if (len == n && strncmp(p, name, n) == 0) return true;
        if (!e) break;
        p = e + 1;
    }
    return false;
}

// --- subsets ------------------------------------------------------------------------

typedef enum subset_key { SK_AMP, SK_BIAS, SK_FREQ, SK_GROUP, SK_TRIAL, SK_COUNT } subset_key;
static const char *SUBSET_KEYS[SK_COUNT] = {"amp_deg", "bias_deg", "freq_hz", "group", "trial"};

// The key of "KEY=V1,V2" and where its values start; SK_COUNT when malformed.
static subset_key subset_split(const char *spec, const char **values)
{
    const char *eq = spec ? strchr(spec, '=') : NULL;
    if (!eq || !eq[1]) return SK_COUNT;
    for (int k = 0; k < SK_COUNT; k++)
        if (strlen(SUBSET_KEYS[k]) == (size_t)(eq - spec) && strncmp(spec, SUBSET_KEYS[k], (size_t)(eq - spec)) == 0) {
            *values = eq + 1;
            return (subset_key)k;
        }
    return SK_COUNT;
}

tb_status tb_subset_parse(const char *spec)
{
    const char *v;
    subset_key k = subset_split(spec, &v);
    if (k == SK_COUNT)
        return tb_fail(TB_ERR_INPUT, "subset '%s': expected KEY=V1,V2,... with KEY amp_deg, bias_deg, freq_hz, group or "
                       "trial", spec ? spec : "");
    if (k >= SK_GROUP) return TB_OK;
    for (const char *p = v; *p;) {
        char *end;
        double x = strtod(p, &end);
        if (end == p || !isfinite(x) || (*end && *end != ','))
            return tb_fail(TB_ERR_INPUT, "subset '%s': '%s' values must be numbers separated by commas", spec, SUBSET_KEYS[k]);
        p = *end ? end + 1 : end;
    }
    return TB_OK;
}

tb_status tb_step_parse(const char *step)
{
    tb_effect_id e;
    if (tb_effect_parse(step, &e) == TB_OK)
        return e == TB_EFFECT_NONE ? tb_fail(TB_ERR_INPUT, "step 'none' is no step (a listed effect or a library term EQ:TERM)")
                                   : TB_OK;
    tb_term t;
    if (tb_term_parse(step, &t) == TB_OK) return TB_OK;
    char why[256];
    snprintf(why, sizeof why, "%s", tb_last_error());
    return tb_fail(TB_ERR_INPUT, "step '%s' is neither a listed effect nor a library term: %s", step ? step : "", why);
}

bool tb_subset_match(const char *spec, const tb_trial *row)
{
    const char *v;
    subset_key k = subset_split(spec, &v);
    if (k == SK_GROUP) return in_list(v, row->group);
    if (k == SK_TRIAL) return in_list(v, row->id);
    if (k == SK_COUNT) return false;
    double x = k == SK_AMP ? row->amp_deg : k == SK_BIAS ? row->bias_deg : row->freq_hz;
    for (const char *p = v; *p;) {
        char *end;
        double y = strtod(p, &end);
        if (end == p) return false;
        if (fabs(x - y) <= 1e-6 * fmax(1, fabs(y))) return true;
        p = *end ? end + 1 : end;
    }
    return false;
}

// --- helpers ------------------------------------------------------------------------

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

// Design-level identifiability: what the campaign's training trials cannot
static bool near_nominal(const dz_params *a, const dz_params *b)
{
    return fabs(a->cd / b->cd - 1) < 0.05 && fabs(a->kd / b->kd - 1) < 0.05 && fabs(a->cl / b->cl - 1) < 0.05 &&
           fabs(a->tail_d / b->tail_d - 1) < 0.05;
}

// Sum of squared 2-D errors of p on the held-out trials `idx`. Their
// nuisances (phase, initial velocities) are fitted first with the model held
// fixed, as their pose is: they are properties of the trial, not the model
// (started from the base fit's multi-start, which covered every trial). A
// model that cannot simulate a held-out trial scores the failed simulation's
// penalty there: it predicts that trial badly, it does not stop discovery.
int dz_heldout_ss(dz_campaign *c, const int *idx, int nidx, dz_params *p, int max_iter, double *ss, size_t *n)
{
    *ss = 0;
    *n = 0;
    if (nidx == 0) return TB_OK;
    int st0 = dz_score(c, idx, nidx, p, ss, n, NULL);
    if (st0 == TB_ERR_NOMEM) return st0;
    if (st0 || dz_count_nuis(c, idx, nidx, p) == 0) return TB_OK;
    // Kept only when they fit better than the starting ones and simulate.
    dz_nuis *keep = malloc((size_t)c->n * sizeof *keep);
    if (!keep) return tb_fail(TB_ERR_NOMEM, "discover: out of memory");
    memcpy(keep, p->nu, (size_t)c->n * sizeof *keep);
    double ss0 = *ss, ss1;
    size_t n1;
    dz_fit_result fr;
    int st = dz_fit(c, idx, nidx, p, 0, NULL, max_iter, &fr);
    if (st == TB_OK && dz_score(c, idx, nidx, p, &ss1, &n1, NULL) == TB_OK && ss1 <= ss0) *ss = ss1;
    else memcpy(p->nu, keep, (size_t)c->n * sizeof *keep);
    free(keep);
    return st == TB_ERR_NOMEM ? st : TB_OK;
}

// --- nuisances --------------------------------------------------------------------
//
// Each candidate keeps its own per-trial nuisances (values and SEs), since
// the phase and initial velocities that fit best depend on the model.

typedef struct nuis_store {
    int n;                  // trials
    dz_nuis *nu, *se;       // NU_BLOCKS blocks of n (see nu_block)
} nuis_store;

// Blocks of the store: one per candidate (0 the base model), a scratch one
// (TB_EFFECT_COUNT), and the extended model's (NU_EXTENDED), which must not
// share the base model's when no listed effect leads the extension.
enum { NU_EXTENDED = TB_EFFECT_COUNT + 1, NU_BLOCKS };

static dz_nuis *nu_block(const nuis_store *s, int e) { return s->nu ? s->nu + (size_t)e * (size_t)s->n : NULL; }
static dz_nuis *se_block(const nuis_store *s, int e) { return s->se ? s->se + (size_t)e * (size_t)s->n : NULL; }

// Points p at block e, filled with a copy of `from`'s values.
static void nu_attach(const nuis_store *s, int e, const dz_params *from, dz_params *p)
{
    p->nu = nu_block(s, e);
    p->nu_se = se_block(s, e);
    if (p->nu && from->nu && from->nu != p->nu) {
        memcpy(p->nu, from->nu, (size_t)s->n * sizeof *p->nu);
        memcpy(p->nu_se, from->nu_se, (size_t)s->n * sizeof *p->nu_se);
    }
}

// Allocated only when some trial fits a nuisance; the starting values are the
// manifest's phase and the measured, estimated or rest initial velocities.
static tb_status nu_init(nuis_store *s, const dz_campaign *c)
{
    memset(s, 0, sizeof *s);
    s->n = c->n;
    unsigned any = 0;
    for (int i = 0; i < c->n; i++) any |= c->tr[i].fit_nu;
    if (!any) return TB_OK;
    size_t nb = (size_t)(NU_BLOCKS) * (size_t)c->n;
    s->nu = calloc(nb, sizeof *s->nu);
    s->se = calloc(nb, sizeof *s->se);
    if (!s->nu || !s->se) return tb_fail(TB_ERR_NOMEM, "discover: out of memory");
    for (int i = 0; i < c->n; i++) {
        s->nu[i].v[DZ_NU_PHASE] = c->tr[i].pat.phase_rad;
        for (int d = 0; d < 3; d++) s->nu[i].v[DZ_NU_U + d] = c->tr[i].uvr0[d];
    }
    return TB_OK;
}

static void nu_free(nuis_store *s)
{
    free(s->nu);
    free(s->se);
    memset(s, 0, sizeof *s);
}

// Whether every trial of idx fits its phase (then a constant phase lag of
// the tail is the same as a shift of every phase, and cannot be fitted).
static bool phases_all_free(const dz_campaign *c, const int *idx, int nidx)
{
    for (int i = 0; i < nidx; i++)
        if (!(c->tr[idx[i]].fit_nu & 1u << DZ_NU_PHASE)) return false;
    return nidx > 0;
}

// The base fit. With nuisances: the phase multi-start on every trial (the
// held-out ones too, for their scores), the fit, then the multi-start again
// under the fitted coefficients, with each trial's best three starts refined
// (a poor start can pick the wrong phase of a weak weave), and a refit.
// Under the robot's own coefficients the first scan is not refined: nuisances
// fitted to a model that far off lead the base fit astray.
static int fit_base(dz_campaign *c, const int *train, int ntrain, dz_params *base, int np, const dz_pdesc *d, int max_iter,
                    dz_fit_result *fr)
{
    if (!base->nu) return dz_fit(c, train, ntrain, base, np, d, max_iter, fr);
    int *all = malloc((size_t)c->n * sizeof *all);
    if (!all) return tb_fail(TB_ERR_NOMEM, "discover: out of memory");
    for (int i = 0; i < c->n; i++) all[i] = i;
    int st = dz_scan_phases(c, all, c->n, base, DZ_PHASE_STARTS, 0);
    if (st == TB_OK) st = dz_fit(c, train, ntrain, base, np, d, max_iter, fr);
    if (st == TB_OK) st = dz_scan_phases(c, all, c->n, base, DZ_PHASE_STARTS, DZ_PHASE_REFINE);
    if (st == TB_OK) st = dz_fit(c, train, ntrain, base, np, d, max_iter, fr);
    free(all);
    return st;
}

// Median over the trials with a measured start of one of their figures.
static double median_measured(const dz_campaign *c, size_t off, int q)
{
    double *v = malloc((size_t)(c->n > 0 ? c->n : 1) * sizeof *v);
    int m = 0;
    for (int i = 0; v && i < c->n; i++)
        if (c->tr[i].start == 'm') v[m++] = ((const double *)((const char *)&c->tr[i] + off))[q];
    double med = m ? median_of(v, m) : 0;
    free(v);
    return med;
}

// Where the nuisances come from, for the report.
static void describe_nuisances(const dz_campaign *c, tb_discovery *out)
{
    int nph = 0, ns[3] = {0};
    for (int i = 0; i < c->n; i++) {
        nph += (c->tr[i].fit_nu >> DZ_NU_PHASE) & 1u;
        ns[c->tr[i].start == 'm' ? 1 : c->tr[i].start == 'e' ? 2 : 0]++;
        out->robust_discounted += c->tr[i].discounted;
        out->robust_samples += (long)c->tr[i].n + c->tr[i].discounted;
    }
    snprintf(out->nu_phase, sizeof out->nu_phase, "%s", nph == 0 ? "manifest" : nph == c->n ? "fitted" : "mixed");
    const char *names[3] = {"rest", "measured", "estimated"};
    int which = -1, kinds = 0;
    for (int k = 0; k < 3; k++)
        if (ns[k]) { which = k; kinds++; }
    snprintf(out->nu_start, sizeof out->nu_start, "%s", kinds == 1 ? names[which] : "mixed");
    for (int i = 0; i < c->n; i++) out->n_start_priors += c->tr[i].start == 'm' && (c->tr[i].fit_nu & 1u << DZ_NU_U);
    for (int q = 0; q < 3 && out->n_start_priors; q++) {
        out->prior_sigma_uvr[q] = median_measured(c, offsetof(dz_trial, meas0_se), q);
        out->meas_sd_uvr[q] = median_measured(c, offsetof(dz_trial, meas_sd), q);
    }
}

// Per-trial nuisances under the chosen model p, into the residual rows.
static void report_nuisances(const dz_campaign *c, const dz_params *p, tb_discovery *out)
{
    out->prior_widening = c->prior_scale > 1 ? c->prior_scale : 1;
    for (int k = 0; k < out->n_trials; k++) {
        tb_trial_residual *r = &out->trials[k];
        const dz_trial *t = &c->tr[r->trial];
        const dz_nuis *nu = p->nu ? &p->nu[r->trial] : NULL, *se = p->nu_se ? &p->nu_se[r->trial] : NULL;
        r->phase_fitted = (t->fit_nu >> DZ_NU_PHASE) & 1u;
        r->phase_deg = (nu ? nu->v[DZ_NU_PHASE] : t->pat.phase_rad) * 180 / M_PI;
        r->phase_se_deg = r->phase_fitted && se ? se->v[DZ_NU_PHASE] * 180 / M_PI : 0;
        r->phase_alt_dchi2 = r->phase_fitted ? t->phase_alt_dchi2 : INFINITY;
        r->phase_identifiable = !r->phase_fitted || (r->phase_se_deg < 30 && !(r->phase_alt_dchi2 < 4));
        snprintf(r->start, sizeof r->start, "%s", t->start == 'm' ? "measured" : t->start == 'e' ? "estimated" : "rest");
        // The model's own initial state (a measured start's nuisances are over ground).
        tb_model m;
        double y0[TB_NSTATE_MAX];
        if (dz_trial_model(c, p, r->trial, &m, y0) == TB_OK) {
            r->u0_mps = y0[3];
            r->v0_mps = y0[4];
            r->r0_radps = y0[5];
        } else {
            r->u0_mps = r->v0_mps = r->r0_radps = NAN;
        }
        r->start_prior = t->start == 'm' && (t->fit_nu & 1u << DZ_NU_U);
        if (t->start == 'm') {
            memcpy(r->meas_uvr0, t->meas0, sizeof r->meas_uvr0);
            memcpy(r->meas_uvr0_se, t->meas0_se, sizeof r->meas_uvr0_se);
            memcpy(r->meas_sd_uvr, t->meas_sd, sizeof r->meas_sd_uvr);
            r->meas_psi0_rad = t->meas0[3];
            r->meas_psi0_se_rad = t->meas0_se[3];
            r->meas_sd_psi_rad = t->meas_sd[3];
        }
        r->discounted = t->discounted;
    }
}

// --- discovery ----------------------------------------------------------------------

// State shared by the stages of one discovery.
typedef struct discovery_run {
    const tb_manifest *man;
    tb_discover_opts o;
    tb_discovery *out;
    dz_campaign c;
    tb_holdout_mode mode;
    int *train, *test;                 // trial indices (c.tr)
    int ntrain, ntest;
    int nb;                            // fitted base parameters (0, 3 or 4)
    int nfit;                          // candidates fitted (the Bonferroni count)
    dz_params nominal;                 // the robot's own coefficients, no effect
    dz_params fitted[TB_EFFECT_COUNT]; // fitted[0]: the base model
    dz_params extended;                // the extended model (every step)
    nuis_store nus;                    // per-candidate per-trial nuisances (empty when none is fitted)
    int nfixed[TB_EFFECT_COUNT];       // effect parameters held fixed (tail_flex's lag with every phase fitted)
    dz_progress pg;
    double t0;
} discovery_run;

static tb_status start_run(discovery_run *r, const tb_manifest *man, const tb_discover_opts *opts, tb_discovery *out)
{
    memset(r, 0, sizeof *r);
    r->t0 = now_s();
    r->man = man;
    r->o = opts ? *opts : tb_discover_opts_default();
    r->out = out;
    memset(out, 0, sizeof *out);
    dz_progress_start(&r->pg, r->o.progress);
    tb_gsl_errors_as_values();
    if (!man || man->n == 0) return tb_fail(TB_ERR_INPUT, "discover: the manifest has no usable trials");
    if (r->o.subset[0] && tb_subset_parse(r->o.subset)) return TB_ERR_INPUT;
    for (int k = 0; k < r->o.n_check_subsets; k++)
        if (tb_subset_parse(r->o.check_subset[k])) return TB_ERR_INPUT;
    if (r->o.probe[0] && tb_step_parse(r->o.probe)) return TB_ERR_INPUT;
    return tb_robot_validate(&r->o.robot, "discover: robot");
}

// Reads every trial (of the subset, if one is set) and numbers the groups
// (patterns) in order of appearance.
static tb_status load_campaign(discovery_run *r)
{
    const tb_manifest *man = r->man;
    dz_campaign *c = &r->c;
    c->robot = r->o.robot;
    c->rtol = r->o.rtol > 0 ? r->o.rtol : 1e-7;
    c->jac_fd = r->o.jacobian_fd;
    c->threads = r->o.threads;
    c->tr = calloc(man->n, sizeof *c->tr);
    r->train = malloc(man->n * sizeof *r->train);
    r->test = malloc(man->n * sizeof *r->test);
    r->out->trials = calloc(man->n, sizeof *r->out->trials);
    if (!c->tr || !r->train || !r->test || !r->out->trials) return tb_fail(TB_ERR_NOMEM, "discover: out of memory");
    tb_status st = TB_OK;
    for (size_t i = 0; i < man->n && st == TB_OK; i++) {
        if (r->o.subset[0] && !tb_subset_match(r->o.subset, &man->trials[i])) continue;
        st = load_trial(&man->trials[i], (int)i, r->o.max_duration_s, &c->tr[c->n]);
        if (st == TB_OK && c->tr[c->n].n > c->nmax) c->nmax = c->tr[c->n].n;
        c->n++;
    }
    if (st) return st;
    if (c->n == 0) return tb_fail(TB_ERR_INPUT, "discover: --subset %s matches no trial of %s", r->o.subset, man->path);
    for (int i = 0; i < c->n; i++) {
        const char *gi = man->trials[c->tr[i].index].group;
        c->tr[i].group = -1;
        for (int k = 0; k < i; k++)
            if (strcmp(man->trials[c->tr[k].index].group, gi) == 0) { c->tr[i].group = c->tr[k].group; break; }
        if (c->tr[i].group < 0) c->tr[i].group = c->ngroups++;
    }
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
    if (held == 0) r->mode = TB_HOLDOUT_PATTERN;
    else snprintf(r->out->holdout_desc, sizeof r->out->holdout_desc,
                  "the last repetition of each of %d patterns with repetitions (%d trials held out)", held, held);
}

// Holds out the trials and groups listed in o.split.
static tb_status hold_out_split(discovery_run *r)
{
    const tb_manifest *man = r->man;
    dz_campaign *c = &r->c;
    const char *split = r->o.split;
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
        c->tr[i].heldout = in_list(split, row->id) || in_list(split, row->group);
        held += c->tr[i].heldout;
    }
    if (held == 0 || held == c->n)
        return tb_fail(TB_ERR_INPUT, "discover: --holdout split=%s selects %s of the %d trials (names are trial ids or "
                       "groups)", split, held ? "all" : "none", c->n);
    snprintf(r->out->holdout_desc, sizeof r->out->holdout_desc, "declared split: %d trials held out (%.120s)", held, split);
    return TB_OK;
}

static tb_status hold_out_patterns(discovery_run *r)
{
    dz_campaign *c = &r->c;
    if (c->ngroups < 2) return tb_fail(TB_ERR_INPUT, "discover: one pattern without repetitions leaves nothing to hold out");
    for (int i = 0; i < c->n; i++) c->tr[i].heldout = false;
    snprintf(r->out->holdout_desc, sizeof r->out->holdout_desc, "leave one pattern out (%d refits per candidate)",
             c->ngroups);
    return TB_OK;
}

// Marks the held-out trials, fills the index lists and the data summary.
static tb_status choose_heldout(discovery_run *r)
{
    tb_status st = TB_OK;
    r->mode = r->o.holdout;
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

// The free parameters of candidate e: the fitted base coefficients, then e's.
static void candidate_desc(const discovery_run *r, tb_effect_id e, dz_pdesc *d, int *np)
{
    *np = 0;
    dz_desc_add_base(r->nb, d, np);
    dz_desc_add_effect(e, d, np);
}

// A robot of unknown mass (identifiability.c): C_D, K_D, C_Lbeta, the tail's
// depth and length, m2/m1 and J3/m1 fitted, the undetermined fixed at the
// paper's values. The candidates and the extension then refit C_D, K_D,
// C_Lbeta and d when all four are determined (else none), from the
// identified robot: its mass ratios and tail length stay as identified.
static tb_status fit_unknown_robot(discovery_run *r, dz_params *base)
{
    tb_discovery *out = r->out;
    tb_candidate *cb = &out->cand[TB_EFFECT_NONE];
    dz_pdesc dfree[DZ_MAXP];
    int nfree;
    dz_fit_result fr;
    dz_progress_fit(&r->pg, "step 1", "base model (unknown robot)");
    tb_status st = dz_fit_unknown_robot(&r->c, r->train, r->ntrain, base, r->o.max_iter, dfree, &nfree, &out->ident, &fr);
    if (st) return st;
    if (r->o.verbose) fprintf(stderr, "discover: unknown robot: %s\n", out->ident.summary);
    r->nb = 4;
    for (int i = 0; i < 4; i++) r->nb = out->ident.p[i].determined ? r->nb : 0;
    if (nfree == 0) { // nothing determined: the paper's robot, scored
        size_t ns;
        if ((st = dz_score(&r->c, r->train, r->ntrain, base, &fr.rss, &ns, &fr.rho1))) return st;
        fr.nobs = 2 * ns;
        fr.n_eff = dz_n_eff(fr.nobs, fr.rho1, 3 * r->ntrain);
        fr.iterations = 0;
    }
    dz_base_values(base, cb->base);
    for (int i = 0; i < TB_BASE_NPARAMS; i++) cb->base_se[i] = out->ident.p[i].se;
    cb->rss_m2 = fr.rss;
    cb->rho1 = fr.rho1;
    cb->n_eff = fr.n_eff;
    cb->iterations = fr.iterations;
    out->n_obs = fr.nobs;
    snprintf(out->base_desc, sizeof out->base_desc,
             "paper model (13)-(24), constant drag, lift (20); a robot of unknown mass: of C_D, K_D, C_Lbeta, the "
             "tail's depth and length, m2/m1 and J3/m1, the %d the data determine fitted to the training trials, the "
             "others at the paper's values (see identifiability)", nfree);
    r->nominal = *base; // no second start from the paper's robot, which this one is not
    return TB_OK;
}

// The base model: the paper's model with C_D, K_D, C_Lbeta (and the tail
// depth) fitted to the training trials, or the robot's coefficients as given.
static tb_status base_model_fits(discovery_run *r)
{
    const tb_discover_opts *o = &r->o;
    tb_discovery *out = r->out;
    dz_params base = {.cd = o->robot.cd, .kd = o->robot.kd_kgm2, .cl = o->robot.cl_beta, .tail_d = o->robot.tail_depth_m,
                      .fx = tb_effects_none()};
    r->nominal = base;
    r->nb = o->fit_base ? (o->fit_tail_depth ? 4 : 3) : 0;
    tb_candidate *cb = &out->cand[TB_EFFECT_NONE];
    cb->effect = TB_EFFECT_NONE;
    cb->identifiable = true;
    tb_status st;
    if ((st = nu_init(&r->nus, &r->c))) return st;
    nu_attach(&r->nus, TB_EFFECT_NONE, &base, &base);
    describe_nuisances(&r->c, out);
    int n_nuis = dz_count_nuis(&r->c, r->train, r->ntrain, &base);
    out->n_nuisances = n_nuis;
    if (o->fit_base && o->unknown_robot) {
        if ((st = fit_unknown_robot(r, &base))) return st;
    } else if (o->fit_base || n_nuis > 0) {
        dz_pdesc d[DZ_MAXP];
        int np;
        candidate_desc(r, TB_EFFECT_NONE, d, &np);
        dz_fit_result fr;
        dz_progress_fit(&r->pg, "step 1", "base model");
        if ((st = fit_base(&r->c, r->train, r->ntrain, &base, np, d, o->max_iter, &fr))) return st;
        dz_base_values(&base, cb->base);
        for (int i = 0; i < TB_BASE_NPARAMS; i++) cb->base_se[i] = i < r->nb ? fr.se[i] : 0;
        cb->rss_m2 = fr.rss;
        cb->rho1 = fr.rho1;
        cb->n_eff = fr.n_eff;
        cb->iterations = fr.iterations;
        out->n_obs = fr.nobs;
        snprintf(out->base_desc, sizeof out->base_desc,
                 "paper model (13)-(24), constant drag, lift (20); C_D, K_D, C_Lbeta%s fitted to the training trials",
                 r->nb == 4 ? " and the tail depth (the robot's masses are unknown)" : "");
        if (!o->fit_base) // the trials' nuisances only
            snprintf(out->base_desc, sizeof out->base_desc, "paper model (13)-(24) with the robot's coefficients (not refitted)");
    } else {
        size_t ns;
        if ((st = dz_score(&r->c, r->train, r->ntrain, &base, &cb->rss_m2, &ns, &cb->rho1))) return st;
        out->n_obs = 2 * ns;
        cb->n_eff = dz_n_eff(out->n_obs, cb->rho1, 3 * r->ntrain);
        dz_base_values(&base, cb->base);
        for (int i = 0; i < TB_BASE_NPARAMS; i++) cb->base_se[i] = 0;
        snprintf(out->base_desc, sizeof out->base_desc, "paper model (13)-(24) with the robot's coefficients (not refitted)");
    }
    cb->fitted = true;
    cb->k = (o->unknown_robot && o->fit_base ? dz_ident_nfitted(&out->ident) : r->nb) + 1 + n_nuis;
    r->fitted[TB_EFFECT_NONE] = base;
    if (o->verbose)
        fprintf(stderr, "discover: base model: RMS %.2f mm (noise %.2f mm), C_D %.4g K_D %.4g C_Lb %.4g (%.1f s)\n",
                1e3 * sqrt(cb->rss_m2 / (double)out->n_obs), 1e3 * out->noise_m, base.cd, base.kd, base.cl,
                now_s() - r->t0);
    return TB_OK;
}

// The base model's fits start far from their optimum (the paper's robot,
// scanned phases) and take forward differences, whatever the Jacobian of the
// later fits: on the 72 real Tan-lab trials the exact derivatives of the
// sensitivities took the first fit to another valley (9.1 mm RMS against
// 3.4 mm; the difference step of 0.01 does not follow the small ripples of
// the objective). The candidates and the extension start from the fitted
// base model, where exact derivatives converge (in about 2/3 of the
// iterations there).
static tb_status fit_base_model(discovery_run *r)
{
    const bool jac_fd = r->c.jac_fd;
    r->c.jac_fd = true;
    tb_status st = base_model_fits(r);
    r->c.jac_fd = jac_fd;
    return st;
}

// A fit of base + e that ends above the base model it extends lost its way
// from the effect's start (on the real Tan-lab trials servo_lag, from 50 ms,
// ended at 5.38 mm against the base model's 4.59): it is refitted from the
// base model itself, e at its "off" value (inside its bound), from where it
// can only go down, and the better kept.
static tb_status refit_from_base(discovery_run *r, tb_effect_id e, bool hold, int np, const dz_pdesc *d, dz_params *p,
                                 dz_fit_result *fr)
{
    const dz_params *base = &r->fitted[TB_EFFECT_NONE];
    if (!(fr->rss > r->out->cand[TB_EFFECT_NONE].rss_m2)) return TB_OK;
    dz_params p0 = *base;
    dz_effect_off(e, &p0);
    for (int i = 0; i < tb_effect_nparams(e); i++) {
        const dz_pdesc *pd = dz_effect_pdesc(e, i);
        double *v = (double *)((char *)&p0 + pd->off);
        if (isfinite(pd->lo) && *v <= pd->lo) *v = pd->lo + 0.01 * pd->scale;
    }
    if (hold) dz_effect_hold_last(e, &p0);
    nu_attach(&r->nus, TB_EFFECT_COUNT, base, &p0); // scratch nuisances, from the base model's
    dz_fit_result fr0;
    tb_status st = dz_fit(&r->c, r->train, r->ntrain, &p0, np, d, r->o.max_iter, &fr0);
    if (st) return st;
    if (r->o.verbose)
        fprintf(stderr, "discover: %-12s ended above the base model (RMS %.3f mm); refitted from it: %.3f mm\n",
                tb_effect_name(e), 1e3 * sqrt(fr->rss / (double)fr->nobs), 1e3 * sqrt(fr0.rss / (double)fr0.nobs));
    if (fr0.rss < fr->rss) {
        *p = p0;
        nu_attach(&r->nus, e, &p0, p);
        *fr = fr0;
    }
    return TB_OK;
}

// Fits base + effect e on the training trials from two starts: the fitted
// base model, and the robot's own coefficients (the base fit may have bent
// its coefficients to mimic the effect, a poor start for the extended model).
// (With `hold`, the effect's last parameter is held at its "off" value and
// only the others are fitted.)
static tb_status fit_two_starts(discovery_run *r, tb_effect_id e, bool hold, dz_params *p, dz_fit_result *fr)
{
    const dz_params *base = &r->fitted[TB_EFFECT_NONE];
    dz_pdesc d[DZ_MAXP];
    int np;
    candidate_desc(r, e, d, &np);
    *p = *base;
    dz_effect_start(e, p);
    if (hold) dz_effect_hold_last(e, p);
    nu_attach(&r->nus, e, base, p);
    r->nfixed[e] = hold ? 1 : 0;
    np -= r->nfixed[e];
    tb_status st = dz_fit(&r->c, r->train, r->ntrain, p, np, d, r->o.max_iter, fr);
    if (st) return st;
    // A fit already at the measurement noise needs no second start. The
    // margin is tight: in short windows at real-track noise (about 1 mm) a
    // fit in the wrong basin of C_Lbeta sits only 3 % above the noise. Nor
    // is a fit that disagrees with the trials' measured starts: in a
    // real-shaped campaign with measured columns, a base model bent to mimic
    // a current pulls the initial velocities 4 SD from their measurements,
    // and the current from this start stays there.
    bool at_noise = fr->rss / (double)fr->nobs < pow(1.01 * r->out->noise_m, 2) && dz_priors_agree(&r->c, fr);
    if ((st = refit_from_base(r, e, hold, np, d, p, fr))) return st;
    if (!r->o.fit_base || near_nominal(base, &r->nominal) || at_noise) return TB_OK;
    // A few iterations show whether this start leads anywhere better; only
    // then is it carried to convergence.
    dz_params p2 = r->nominal;
    dz_effect_start(e, &p2);
    if (hold) dz_effect_hold_last(e, &p2);
    nu_attach(&r->nus, TB_EFFECT_COUNT, base, &p2); // scratch nuisances
    dz_fit_result fr2;
    if ((st = dz_fit(&r->c, r->train, r->ntrain, &p2, np, d, 5, &fr2))) return st;
    // A first start that disagrees with the measured starts is suspect
    // enough for the second to be carried to convergence anyway.
    if ((fr2.rss < 0.97 * fr->rss || !dz_priors_agree(&r->c, fr)) && (st = dz_fit(&r->c, r->train, r->ntrain, &p2, np, d, r->o.max_iter, &fr2))) return st;
    if (fr2.rss < fr->rss) {
        *p = p2;
        nu_attach(&r->nus, e, &p2, p);
        *fr = fr2;
    }
    return TB_OK;
}

// Whether parameter i of candidate e is confounded with the other fitted
// parameters (dz_param_confounded).
static bool confounded(const tb_candidate *ca, tb_effect_id e, int i, double vif_max)
{
    return dz_param_confounded(ca->params[i], ca->params_se[i], ca->vif[i], dz_effect_off_value(e, i), vif_max);
}

// Copies a fit into candidate e and judges whether every parameter is
// determined (see confounded).
static void store_candidate(discovery_run *r, tb_effect_id e, const dz_params *p, const dz_fit_result *fr)
{
    tb_candidate *ca = &r->out->cand[e];
    const int nb = r->nb;
    dz_base_values(p, ca->base);
    for (int i = 0; i < TB_BASE_NPARAMS; i++) ca->base_se[i] = i < nb ? fr->se[i] : 0;
    const int nfixed = r->nfixed[e];
    double held[TB_EFFECT_MAX_PARAMS];
    tb_effect_get(e, &p->fx, held);
    for (int i = 0; i < ca->np; i++) {
        bool fixed = i >= ca->np - nfixed;
        ca->params[i] = fixed ? held[i] : fr->value[nb + i];
        ca->params_se[i] = fixed ? NAN : fr->se[nb + i];
        ca->vif[i] = fixed ? 1 : fr->vif[nb + i];
    }
    ca->rss_m2 = fr->rss;
    ca->rho1 = fr->rho1;
    ca->n_eff = fr->n_eff;
    ca->iterations = fr->iterations;
    ca->k = nb + ca->np - nfixed + 1 + fr->n_nuis;
    ca->fitted = true;
    r->fitted[e] = *p;
    r->nfit++;
    for (int i = 0; i < ca->np; i++)
        if (confounded(ca, e, i, r->o.vif_max)) {
            ca->identifiable = false;
            snprintf(ca->reason, sizeof ca->reason,
                     "parameter %s is confounded with the other fitted parameters (variance inflation %.3g): the "
                     "campaign cannot separate it", dz_effect_pdesc(e, i)->name, ca->vif[i]);
        }
}

// Fits and stores candidate e. With the tail-beat phase of every training
// trial fitted, the tail's phase lag is a shift of every phase: it is held at
// 0 and only the gain is fitted. A correction parameter that the campaign
// cannot separate from the others (aoa_drag's kd1) is held at 0 in a refit,
// so that the effect is judged on what the data determine, not dropped: a
// rival would otherwise take the credit for it.
static tb_status fit_effect(discovery_run *r, tb_effect_id e, dz_params *p, dz_fit_result *fr)
{
    tb_candidate *ca = &r->out->cand[e];
    bool hold = e == TB_EFFECT_TAIL_FLEX && r->fitted[0].nu && phases_all_free(&r->c, r->train, r->ntrain);
    tb_status st = fit_two_starts(r, e, hold, p, fr);
    if (st) return st;
    store_candidate(r, e, p, fr);
    if (hold) {
        if (ca->identifiable)
            snprintf(ca->reason, sizeof ca->reason, "lag held at 0: with the tail-beat phase of every trial fitted, a "
                     "phase lag of the tail is the same as a shift of every phase; only the gain is fitted");
        return TB_OK;
    }
    const int last = ca->np - 1;
    if (ca->identifiable || !dz_effect_can_hold_last(e) || !confounded(ca, e, last, r->o.vif_max)) return TB_OK;
    double vif = ca->vif[last];
    if ((st = fit_two_starts(r, e, true, p, fr))) return st;
    r->nfit--; // the same candidate, fitted again
    ca->identifiable = true;
    store_candidate(r, e, p, fr);
    if (ca->identifiable)
        snprintf(ca->reason, sizeof ca->reason, "%s held at 0: the campaign cannot separate it from the other fitted "
                 "parameters (variance inflation %.3g); only %s is fitted", dz_effect_pdesc(e, last)->name, vif,
                 dz_effect_pdesc(e, 0)->name);
    return TB_OK;
}

// Every candidate the options allow and the design can reveal, fitted with
// the base coefficients on the training trials.
static tb_status fit_candidates(discovery_run *r)
{
    const tb_discover_opts *o = &r->o;
    for (int e = 1; e < TB_EFFECT_COUNT; e++) {
        tb_candidate *ca = &r->out->cand[e];
        ca->effect = (tb_effect_id)e;
        ca->np = tb_effect_nparams((tb_effect_id)e);
        ca->f_stat = ca->p_value = ca->lr_p_value = NAN;
        ca->aicc = ca->bic = ca->heldout_rms_m = ca->reduction_pct = NAN;
        if (!(o->effects_mask & (1u << e))) {
            snprintf(ca->reason, sizeof ca->reason, "not tried (excluded by the options)");
            ca->identifiable = true;
            continue;
        }
        ca->identifiable = dz_effect_identifiable(&r->c, r->train, r->ntrain, (tb_effect_id)e, ca->reason, sizeof ca->reason);
        if (!ca->identifiable) continue;
        dz_params p;
        dz_fit_result fr;
        dz_progress_expect(&r->pg, 2 * (TB_EFFECT_COUNT - e) + 2 * r->c.ngroups);
        dz_progress_fit(&r->pg, "step 1", tb_effect_name((tb_effect_id)e));
        tb_status st = fit_effect(r, (tb_effect_id)e, &p, &fr);
        if (st) return st;
        if (o->verbose)
            fprintf(stderr, "discover: %-12s RMS %.3f mm, %s = %.4g (%d iterations, %ld simulations, %.1f s)\n",
                    tb_effect_name((tb_effect_id)e), 1e3 * sqrt(fr.rss / (double)fr.nobs),
                    tb_effect_param_name((tb_effect_id)e, 0), ca->params[0], fr.iterations, r->c.nsim, now_s() - r->t0);
    }
    return TB_OK;
}

// Leave one pattern out: every fitted candidate refitted (warm, from its
// full-data fit, fewer iterations) without each pattern in turn and scored on
// it; the errors are pooled. Afterwards every trial counts as training.
static tb_status heldout_by_pattern(discovery_run *r)
{
    dz_campaign *c = &r->c;
    double ss[TB_EFFECT_COUNT] = {0};
    size_t nn[TB_EFFECT_COUNT] = {0};
    tb_status st = TB_OK;
    for (int g = 0; g < c->ngroups && st == TB_OK; g++) {
        int ntr = 0, nte = 0;
        for (int i = 0; i < c->n; i++) {
            if (c->tr[i].group == g) r->test[nte++] = i;
            else r->train[ntr++] = i;
        }
        for (int e = 0; e < TB_EFFECT_COUNT && st == TB_OK; e++) {
            if (!r->out->cand[e].fitted) continue;
            dz_params p = r->fitted[e];
            nu_attach(&r->nus, TB_EFFECT_COUNT, &r->fitted[e], &p); // this fold's nuisances: scratch
            dz_pdesc d[DZ_MAXP];
            int np;
            candidate_desc(r, (tb_effect_id)e, d, &np);
            np -= r->nfixed[e];
            if (np > 0 || dz_count_nuis(c, r->train, ntr, &p) > 0) {
                dz_fit_result fr;
                if ((st = dz_fit(c, r->train, ntr, &p, np, d, r->o.max_iter / 3 + 3, &fr))) break;
            }
            double s;
            size_t n;
            st = dz_heldout_ss(c, r->test, nte, &p, DZ_HELDOUT_ITER, &s, &n);
            ss[e] += s;
            nn[e] += n;
        }
    }
    if (st) return st;
    for (int e = 0; e < TB_EFFECT_COUNT; e++)
        if (r->out->cand[e].fitted) r->out->cand[e].heldout_rms_m = sqrt(ss[e] / (double)nn[e]);
    r->ntrain = c->n;
    for (int i = 0; i < c->n; i++) r->train[i] = i;
    r->ntest = 0;
    return TB_OK;
}

// Held-out RMS error of every fitted candidate.
static tb_status heldout_errors(discovery_run *r)
{
    if (r->mode == TB_HOLDOUT_PATTERN) return heldout_by_pattern(r);
    for (int e = 0; e < TB_EFFECT_COUNT; e++) {
        tb_candidate *ca = &r->out->cand[e];
        if (!ca->fitted) continue;
        double s;
        size_t n;
        tb_status st = dz_heldout_ss(&r->c, r->test, r->ntest, &r->fitted[e], DZ_HELDOUT_ITER, &s, &n);
        if (st) return st;
        ca->heldout_rms_m = sqrt(s / (double)n);
    }
    return TB_OK;
}

// AICc and BIC with a common effective sample size (from the whitest,
// lowest-RSS fit), the nested F and likelihood-ratio tests against the base
// model with each candidate's own effective sample size, and the held-out
// reduction.
static void score_candidates(discovery_run *r)
{
    tb_discovery *out = r->out;
    int best_rss = 0;
    for (int e = 1; e < TB_EFFECT_COUNT; e++)
        if (out->cand[e].fitted && out->cand[e].rss_m2 < out->cand[best_rss].rss_m2) best_rss = e;
    double ne = out->cand[best_rss].n_eff;
    out->n_eff_common = ne;
    double nobs = (double)out->n_obs;
    const tb_candidate *b0 = &out->cand[0];
    for (int e = 0; e < TB_EFFECT_COUNT; e++) {
        tb_candidate *ca = &out->cand[e];
        if (!ca->fitted) continue;
        double k = ca->k;
        ca->rms_m = sqrt(ca->rss_m2 / nobs);
        ca->aicc = ne * log(ca->rss_m2 / nobs) + 2 * k + (ne - k - 1 > 0 ? 2 * k * (k + 1) / (ne - k - 1) : INFINITY);
        ca->bic = ne * log(ca->rss_m2 / nobs) + k * log(ne);
        if (e == 0) continue;
        // Nested F test with the candidate's own effective sample size.
        ca->p_value = dz_nested_p(b0->rss_m2, ca->rss_m2, nobs, ca->n_eff, ca->np, ca->k - 1, r->ntrain, &ca->f_stat);
        double drss = b0->rss_m2 - ca->rss_m2;
        double lr = drss > 0 ? ca->n_eff * log(b0->rss_m2 / ca->rss_m2) : 0;
        ca->lr_p_value = gsl_cdf_chisq_Q(lr, ca->np);
        ca->reduction_pct = 100 * (1 - ca->heldout_rms_m / b0->heldout_rms_m);
        ca->significant = ca->p_value < r->o.alpha / (r->nfit > 0 ? r->nfit : 1);
        ca->improves = ca->reduction_pct >= r->o.min_gain_pct;
    }
    out->cand[0].reduction_pct = 0;
}

static bool supported(const tb_candidate *ca)
{
    return ca->fitted && ca->identifiable && ca->significant && ca->improves;
}

// Names the supported candidate (significant, held-out improvement,
// identifiable) with the best AICc, and the ones within daicc_indist of it.
static void select_effect(discovery_run *r)
{
    tb_discovery *out = r->out;
    int best = 0;
    for (int e = 1; e < TB_EFFECT_COUNT; e++)
        if (supported(&out->cand[e]) && (best == 0 || out->cand[e].aicc < out->cand[best].aicc)) best = e;
    out->effect = (tb_effect_id)best;
    if (!best) return;
    for (int e = 1; e < TB_EFFECT_COUNT; e++)
        if (e != best && supported(&out->cand[e]) && out->cand[e].aicc - out->cand[best].aicc < r->o.daicc_indist)
            out->indist[e] = out->indist[best] = true;
}

// At least this many training residuals per fitted parameter (model and
// pose): fewer cannot determine the parameters, let alone test them.
#define MIN_RESIDUALS_PER_PARAM 20

// Refuses a campaign too small for the parameters of the largest model of
// the leading step.
static tb_status check_campaign_size(discovery_run *r)
{
    size_t nres = 0;
    for (int i = 0; i < r->ntrain; i++) nres += 2 * r->c.tr[r->train[i]].n;
    int npmax = 0;
    for (int e = 1; e < TB_EFFECT_COUNT; e++)
        if ((r->o.effects_mask & (1u << e)) && tb_effect_nparams((tb_effect_id)e) > npmax) npmax = tb_effect_nparams((tb_effect_id)e);
    const int nb = r->o.fit_base ? (r->o.fit_tail_depth ? 4 : 3) : 0;
    int nnu = 0; // per-trial nuisances (phase, initial velocities)
    for (int i = 0; i < r->ntrain; i++)
        for (int q = 0; q < DZ_NNU; q++) nnu += (r->c.tr[r->train[i]].fit_nu >> q) & 1u;
    const int k = nb + npmax + 3 * r->ntrain + nnu;
    if (r->ntrain > 0 && nres >= (size_t)MIN_RESIDUALS_PER_PARAM * (size_t)k) return TB_OK;
    return tb_fail(TB_ERR_INPUT, "discover: the campaign is too small: %d training trials give %zu residuals (2 per "
                   "sample) for %d parameters (%d model + 3 pose per trial + %d nuisances); at least %d residuals per "
                   "parameter (%d) are needed: add or lengthen trials", r->ntrain, nres, k, nb + npmax, nnu,
                   MIN_RESIDUALS_PER_PARAM, MIN_RESIDUALS_PER_PARAM * k);
}

// Further steps after the leading effect, the backward check and the
// resampled stability (analysis/extend.c).
static tb_status extend_model(discovery_run *r)
{
    dz_ext_ctx x = {.c = &r->c, .man = r->man, .o = &r->o, .train = r->train, .test = r->test, .ntrain = r->ntrain,
                    .ntest = r->ntest, .by_pattern = r->mode == TB_HOLDOUT_PATTERN, .nb = r->nb, .nfit = r->nfit,
                    .fitted = r->fitted, .pg = &r->pg, .final_nu = nu_block(&r->nus, NU_EXTENDED),
                    .final_nu_se = se_block(&r->nus, NU_EXTENDED)};
    tb_subset_answer *all = dz_subset_answer_add(r->out, "all");
    // The folds answer for the leading cause unless subsets are declared.
    tb_status st = dz_extend(&x, r->out, r->o.n_check_subsets == 0, &r->extended);
    snprintf(all->effect, sizeof all->effect, "%s", dz_step_name(r->out, 0));
    if (r->out->n_steps > 0) all->reduction_pct = r->out->steps[0].reduction_pct;
    return st;
}

// The leading cause on each declared subset: the subset's own extension
// (listed effects and library terms competing, the backward check; no
// resampling), from the whole set's base model. The subset asks which cause
// its trials name, not which robot they show: for a robot of unknown mass
// the body the whole set identified (mass ratios and tail length, fitted on
// every training trial) is kept, and the subset refits what each of the
// whole set's candidates refits (C_D, K_D, C_Lbeta and the tail depth, when
// the whole set determined all four). Each half of the real Tan-lab trials,
// identifying the body again on its own, fixed other parameters than the
// whole set (K_D on one half; C_D and J3/m1 on the other) and put J3/m1 on
// its bound, C_D 8 times the whole set's: each half then started from
// another robot, and named another cause (linear_drag and surge: v|v|).
static void check_subsets(discovery_run *r)
{
    tb_discovery *out = r->out;
    for (int k = 0; k < r->o.n_check_subsets; k++) {
        tb_discover_opts so = r->o;
        snprintf(so.subset, sizeof so.subset, "%s", r->o.check_subset[k]);
        so.n_check_subsets = 0;
        // The same extension and backward check as the whole set's: its
        // leading cause is the first step kept (on the real Tan-lab trials
        // the forward pass's first step was dropped later), so the first
        // step alone would answer another question.
        so.stability = so.progress = false; // (--verbose shows the subset's fits too)
        so.plot_dir[0] = '\0';
        // The whole set's leading step is fitted on the subset too (on the
        // side): by how much the subset would name it.
        snprintf(so.probe, sizeof so.probe, "%s", out->n_steps > 0 ? dz_step_name(out, 0) : "");
        so.robot = dz_robot_with(&r->c.robot, &r->fitted[0]);
        if (so.unknown_robot) {
            so.unknown_robot = false;
            so.fit_base = r->nb > 0;
            so.fit_tail_depth = r->nb == 4;
        }
        dz_progress_fit(&r->pg, "subsets", so.subset);
        if (so.verbose) fprintf(stderr, "discover: subset %s, from the whole set's base model:\n", so.subset);
        tb_subset_answer *a = dz_subset_answer_add(out, so.subset);
        tb_discovery d;
        if (tb_discover(r->man, &so, &d) == TB_OK) {
            snprintf(a->effect, sizeof a->effect, "%s", dz_step_name(&d, 0));
            if (d.n_steps > 0) a->reduction_pct = d.steps[0].reduction_pct;
            if (strcmp(a->effect, so.probe)) a->whole = d.probe;
            tb_discovery_free(&d);
        } else {
            snprintf(a->effect, sizeof a->effect, "?");
            snprintf(a->skipped, sizeof a->skipped, "%s", tb_last_error());
        }
    }
}

// The leading cause is stable when every subset that ran names the whole set's.
static void judge_leading(discovery_run *r)
{
    tb_discovery *out = r->out;
    out->leading_stable = true;
    for (int k = 1; k < out->n_subsets; k++)
        if (!out->leading_by_subset[k].skipped[0] && strcmp(out->leading_by_subset[k].effect, out->leading_by_subset[0].effect))
            out->leading_stable = false;
}

static void end_run(discovery_run *r, tb_status st)
{
    dz_progress_end(&r->pg);
    campaign_free(&r->c);
    nu_free(&r->nus);
    free(r->train);
    free(r->test);
    if (st) tb_discovery_free(r->out);
}

tb_status tb_discover(const tb_manifest *man, const tb_discover_opts *opts, tb_discovery *out)
{
    discovery_run r;
    tb_status st = start_run(&r, man, opts, out);
    if (st == TB_OK) st = load_campaign(&r);
    if (st == TB_OK) st = choose_heldout(&r);
    if (st == TB_OK) st = check_campaign_size(&r);
    if (st == TB_OK) st = fit_base_model(&r);
    if (st == TB_OK) st = fit_candidates(&r);
    if (st == TB_OK) st = heldout_errors(&r);
    if (st == TB_OK) score_candidates(&r);
    if (st == TB_OK) select_effect(&r);
    if (st == TB_OK) st = extend_model(&r);
    if (st == TB_OK) check_subsets(&r);
    if (st == TB_OK) judge_leading(&r);
    // The data-driven yardstick on the same split (EDMD, analysis/edmd.c).
    if (st == TB_OK) dz_yardstick(&r.c, man, r.mode == TB_HOLDOUT_PATTERN, &out->yardstick);
    if (st == TB_OK) st = dz_residual_analysis(&r.c, man, &r.fitted[0], &r.extended, out, r.o.plot_dir);
    if (st == TB_OK) report_nuisances(&r.c, &r.extended, out);
    if (st == TB_OK) {
        out->simulations = r.c.nsim;
        out->elapsed_s = now_s() - r.t0;
    }
    end_run(&r, st);
    return st;
}

// --- output -------------------------------------------------------------------------

// A step fitted on the side (tb_probe): its tests against the base model.
static void json_probe(tb_json *j, const char *key, const tb_probe *pr)
{
    tb_json_obj(j, key);
    tb_json_str(j, "step", pr->name);
    tb_json_bool(j, "fitted", pr->fitted);
    if (pr->reason[0]) tb_json_str(j, "reason", pr->reason);
    tb_json_num(j, "p_value", pr->p_value);
    tb_json_num(j, "reduction_pct", pr->reduction_pct);
    tb_json_bool(j, "passes", pr->passes);
    tb_json_end(j, '}');
}

static void json_params(tb_json *j, const char *key, const tb_candidate *ca, bool se)
{
    tb_json_obj(j, key);
    for (int i = 0; i < ca->np; i++) tb_json_num(j, tb_effect_param_name(ca->effect, i), se ? ca->params_se[i] : ca->params[i]);
    tb_json_end(j, '}');
}

static void json_base(tb_json *j, const char *key, const tb_candidate *ca)
{
    tb_json_obj(j, key);
    for (int i = 0; i < TB_BASE_NPARAMS; i++) tb_json_num(j, dz_base_pdesc(i)->name, ca->base[i]);
    tb_json_obj(j, "se");
    for (int i = 0; i < TB_BASE_NPARAMS; i++) tb_json_num(j, dz_base_pdesc(i)->name, ca->base_se[i]);
    tb_json_end(j, '}');
    tb_json_end(j, '}');
}

static void json_candidate(tb_json *j, const tb_candidate *ca, const tb_candidate *b0)
{
    tb_json_obj(j, NULL);
    tb_json_str(j, "effect", tb_effect_name(ca->effect));
    tb_json_bool(j, "fitted", ca->fitted);
    tb_json_bool(j, "identifiable", ca->identifiable);
    if (ca->reason[0]) tb_json_str(j, "reason", ca->reason);
    if (ca->fitted) {
        json_params(j, "params", ca, false);
        json_params(j, "params_se", ca, true);
        tb_json_obj(j, "vif");
        for (int i = 0; i < ca->np; i++) tb_json_num(j, tb_effect_param_name(ca->effect, i), ca->vif[i]);
        tb_json_end(j, '}');
        json_base(j, "base", ca);
        tb_json_num(j, "rss", ca->rss_m2);
        tb_json_num(j, "rms_m", ca->rms_m);
        tb_json_num(j, "aicc", ca->aicc);
        tb_json_num(j, "bic", ca->bic);
        tb_json_num(j, "daicc", ca->aicc - b0->aicc);
        tb_json_num(j, "heldout_rms", ca->heldout_rms_m);
        tb_json_num(j, "reduction_pct", ca->reduction_pct);
        tb_json_num(j, "f_stat", ca->f_stat);
        tb_json_num(j, "p_value", ca->p_value);
        tb_json_num(j, "lr_p_value", ca->lr_p_value);
        tb_json_num(j, "rho1", ca->rho1);
        tb_json_num(j, "n_eff", ca->n_eff);
        tb_json_bool(j, "significant", ca->significant);
        tb_json_bool(j, "improves_heldout", ca->improves);
        tb_json_int(j, "iterations", ca->iterations);
    }
    tb_json_end(j, '}');
}

static void json_verdicts(tb_json *j, const tb_discovery *d)
{
    tb_json_arr(j, "indistinguishable");
    for (int e = 1; e < TB_EFFECT_COUNT; e++)
        if (d->indist[e]) tb_json_str(j, NULL, tb_effect_name((tb_effect_id)e));
    for (int k = 0; k < d->n_indist_terms; k++) tb_json_str(j, NULL, d->indist_terms[k]);
    tb_json_end(j, ']');
    tb_json_arr(j, "not_identifiable");
    for (int e = 1; e < TB_EFFECT_COUNT; e++)
        if (!d->cand[e].identifiable) {
            tb_json_obj(j, NULL);
            tb_json_str(j, "effect", tb_effect_name((tb_effect_id)e));
            tb_json_str(j, "reason", d->cand[e].reason);
            tb_json_end(j, '}');
        }
    tb_json_end(j, ']');
}

static void json_base_model(tb_json *j, const tb_discovery *d)
{
    const tb_candidate *b0 = &d->cand[0];
    tb_json_obj(j, "base_model");
    tb_json_str(j, "description", d->base_desc);
    json_base(j, "coefficients", b0);
    tb_json_num(j, "rss", b0->rss_m2);
    tb_json_num(j, "rms_m", b0->rms_m);
    tb_json_num(j, "aicc", b0->aicc);
    tb_json_num(j, "bic", b0->bic);
    tb_json_num(j, "heldout_rms", b0->heldout_rms_m);
    tb_json_num(j, "rho1", b0->rho1);
    tb_json_num(j, "n_eff", b0->n_eff);
    tb_json_end(j, '}');
}

static void json_data(tb_json *j, const tb_discovery *d)
{
    tb_json_obj(j, "data");
    tb_json_int(j, "trials", d->n_trials);
    tb_json_int(j, "train", d->n_train);
    tb_json_int(j, "heldout", d->n_heldout);
    tb_json_str(j, "holdout", d->holdout_desc);
    tb_json_int(j, "residuals", (long)d->n_obs);
    tb_json_num(j, "n_eff_common", d->n_eff_common);
    tb_json_num(j, "noise_m", d->noise_m);
    tb_json_int(j, "simulations", d->simulations);
    tb_json_obj(j, "residual_correlation");
    tb_json_num(j, "along_track_vs_surge", d->corr_along_u);
    tb_json_num(j, "cross_track_vs_yaw_rate", d->corr_cross_r);
    tb_json_end(j, '}');
    tb_json_num(j, "elapsed_s", d->elapsed_s);
    tb_json_end(j, '}');
}

static void json_step(tb_json *j, const tb_ext_step *s)
{
    tb_json_obj(j, NULL);
    bool term = s->kind == TB_STEP_TERM;
    tb_json_str(j, "kind", term ? "term" : "effect");
    if (term) {
        tb_json_str(j, "equation", s->equation);
        tb_json_str(j, "term", s->term);
    } else {
        tb_json_str(j, "effect", tb_effect_name(s->effect));
    }
    for (int se = 0; se < 2; se++) {
        tb_json_obj(j, se ? "params_se" : "params");
        for (int i = 0; i < s->np; i++)
            tb_json_num(j, term ? "coef" : tb_effect_param_name(s->effect, i), se ? s->params_se[i] : s->params[i]);
        tb_json_end(j, '}');
    }
    tb_json_num(j, "p_value", s->p_value);
    tb_json_num(j, "heldout_rms_m", s->heldout_rms_m);
    tb_json_num(j, "reduction_pct", s->reduction_pct);
    tb_json_num(j, "stability", s->stability);
    if (term) tb_json_str(j, "meaning", s->meaning);
    tb_json_end(j, '}');
}

// The extended model, the stability of its steps and of the leading cause.
static void json_extension(tb_json *j, const tb_discovery *d)
{
    tb_json_arr(j, "extension");
    for (int k = 0; k < d->n_steps; k++) json_step(j, &d->steps[k]);
    tb_json_end(j, ']');
    tb_json_str(j, "extension_note", d->extension_note);
    tb_json_obj(j, "resampling");
    tb_json_str(j, "method", d->resampling);
    tb_json_int(j, "resamples", d->n_resamples);
    tb_json_str(j, "skipped", d->resamples_skipped);
    tb_json_end(j, '}');
    tb_json_bool(j, "leading_stable", d->leading_stable);
    tb_json_arr(j, "leading_by_subset");
    for (int k = 0; k < d->n_subsets; k++) {
        const tb_subset_answer *a = &d->leading_by_subset[k];
        tb_json_obj(j, NULL);
        tb_json_str(j, "subset", a->subset);
        tb_json_str(j, "effect", a->effect);
        if (a->skipped[0]) tb_json_str(j, "skipped", a->skipped);
        if (isfinite(a->reduction_pct)) tb_json_num(j, "reduction_pct", a->reduction_pct);
        if (a->whole.name[0]) json_probe(j, "whole_leader", &a->whole);
        tb_json_end(j, '}');
    }
    tb_json_end(j, ']');
    if (d->probe.name[0]) json_probe(j, "probe", &d->probe);
}

// A trial's measured start: the measurements at t_start, their SEs (the
// priors' sigmas) and the columns' per-sample scatter.
static void json_measured_start(tb_json *j, const tb_trial_residual *r)
{
    tb_json_obj(j, "measured_start");
    tb_json_bool(j, "prior", r->start_prior);
    const char *names[3] = {"u0", "v0", "r0"};
    for (int q = 0; q < 3; q++) {
        char key[32];
        tb_json_num(j, names[q], r->meas_uvr0[q]);
        snprintf(key, sizeof key, "%s_se", names[q]);
        tb_json_num(j, key, r->meas_uvr0_se[q]);
        snprintf(key, sizeof key, "%s_column_sd", names[q]);
        tb_json_num(j, key, r->meas_sd_uvr[q]);
    }
    if (r->meas_psi0_se_rad > 0) {
        tb_json_num(j, "psi0", r->meas_psi0_rad);
        tb_json_num(j, "psi0_se", r->meas_psi0_se_rad);
        tb_json_num(j, "psi_column_sd", r->meas_sd_psi_rad);
    }
    tb_json_end(j, '}');
}

static void json_trials(tb_json *j, const tb_manifest *man, const tb_discovery *d)
{
    tb_json_arr(j, "trials");
    for (int i = 0; i < d->n_trials; i++) {
        const tb_trial_residual *r = &d->trials[i];
        tb_json_obj(j, NULL);
        tb_json_str(j, "trial", man->trials[r->trial].id);
        tb_json_bool(j, "heldout", r->heldout);
        tb_json_num(j, "rms_base_m", r->rms_base_m);
        tb_json_num(j, "rms_best_m", r->rms_best_m);
        tb_json_num(j, "radius_meas_m", r->radius_meas_m);
        tb_json_num(j, "radius_model_m", r->radius_model_m);
        tb_json_num(j, "period_meas_s", r->period_meas_s);
        tb_json_num(j, "period_model_s", r->period_model_s);
        tb_json_num(j, "resid_drift_x_mps", r->resid_drift_x_mps);
        tb_json_num(j, "resid_drift_y_mps", r->resid_drift_y_mps);
        tb_json_num(j, "heading_rms_base_rad", r->heading_rms_base_rad);
        tb_json_num(j, "dist_meas_m", r->dist_meas_m);
        tb_json_num(j, "dist_model_m", r->dist_model_m);
        tb_json_num(j, "turn_meas_rad", r->turn_meas_rad);
        tb_json_num(j, "turn_model_rad", r->turn_model_rad);
        tb_json_num(j, "phase_deg", r->phase_deg);
        tb_json_num(j, "phase_se_deg", r->phase_se_deg);
        tb_json_bool(j, "phase_identifiable", r->phase_identifiable);
        if (r->phase_fitted) tb_json_num(j, "phase_alt_dchi2", r->phase_alt_dchi2);
        tb_json_str(j, "initial_state", r->start);
        tb_json_num(j, "u0", r->u0_mps);
        tb_json_num(j, "v0", r->v0_mps);
        tb_json_num(j, "r0", r->r0_radps);
        if (r->start[0] == 'm') json_measured_start(j, r);
        tb_json_int(j, "discounted_samples", r->discounted);
        tb_json_end(j, '}');
    }
    tb_json_end(j, ']');
}

// Per-trial nuisances and the robust loss (what the fits discounted).
static void json_nuisances(tb_json *j, const tb_discovery *d)
{
    tb_json_obj(j, "nuisances");
    tb_json_str(j, "phase", d->nu_phase);
    tb_json_str(j, "initial_state", d->nu_start);
    tb_json_int(j, "fitted_per_trial_total", d->n_nuisances);
    if (d->n_start_priors > 0) {
        tb_json_str(j, "initial_state_prior", "measured (prior)");
        tb_json_int(j, "trials_with_prior", d->n_start_priors);
        tb_json_num(j, "prior_widening", d->prior_widening);
        tb_json_obj(j, "prior_sigma");
        tb_json_num(j, "u0", d->prior_sigma_uvr[0]);
        tb_json_num(j, "v0", d->prior_sigma_uvr[1]);
        tb_json_num(j, "r0", d->prior_sigma_uvr[2]);
        tb_json_end(j, '}');
        tb_json_obj(j, "column_sd");
        tb_json_num(j, "u", d->meas_sd_uvr[0]);
        tb_json_num(j, "v", d->meas_sd_uvr[1]);
        tb_json_num(j, "r", d->meas_sd_uvr[2]);
        tb_json_end(j, '}');
        tb_json_str(j, "prior_description",
                    "a file's measured u, v, r at t_start (over ground, per recorded second; a quadratic over the first "
                    "quarter tail beat, refitted without samples beyond 3 SD) are Gaussian priors on the fitted u0, v0, "
                    "r0 with the fit's SE as sigma (median over trials in prior_sigma), times prior_widening (the Birge "
                    "ratio, when the model missed them by more than 6 SEs on average); the columns' per-sample SD "
                    "comes from their own second differences (column_sd), never from a truth; one residual row "
                    "(value - measured) sigma_pos / sigma per nuisance, beside the positions but not in rss, n_obs or "
                    "the tests' RSS");
    }
    tb_json_str(j, "description",
                "per trial, never counted as effects: the tail-beat phase at t_start when the manifest gives none "
                "(multi-start over 8 phases, then fitted with the model); the initial body velocities u0, v0, r0 of a "
                "track that begins at t_start (measured, then fitted with the measurement as a prior; else estimated "
                "from its first tail beat, then fitted); counted in k for AICc, BIC and the F test");
    tb_json_end(j, '}');
    tb_json_obj(j, "robust");
    tb_json_str(j, "loss", "least squares after outlier rejection: samples farther than max(8 robust SD, 15 mm) from the "
                           "running median of their 11 neighbours are discounted, before any fit (the same for every "
                           "candidate and the held-out scores)");
    tb_json_int(j, "discounted_samples", d->robust_discounted);
    tb_json_int(j, "samples", d->robust_samples);
    tb_json_end(j, '}');
}

void tb_discovery_write_json(FILE *f, const tb_manifest *man, const tb_discovery *d)
{
    tb_json j;
    tb_json_init(&j, f, true);
    tb_json_obj(&j, NULL);
    const tb_candidate *named = &d->cand[d->effect], *b0 = &d->cand[0];
    tb_json_str(&j, "effect", tb_effect_name(d->effect));
    json_params(&j, "params", named, false);
    json_params(&j, "params_se", named, true);
    tb_json_obj(&j, "gain");
    tb_json_num(&j, "heldout_rms_before", b0->heldout_rms_m);
    tb_json_num(&j, "heldout_rms_after", named->heldout_rms_m);
    tb_json_num(&j, "reduction_pct", d->effect ? named->reduction_pct : 0.0);
    tb_json_str(&j, "metric", d->metric);
    tb_json_end(&j, '}');
    tb_json_arr(&j, "candidates");
    for (int e = 1; e < TB_EFFECT_COUNT; e++) json_candidate(&j, &d->cand[e], b0);
    tb_json_end(&j, ']');
    json_extension(&j, d);
    tb_json_str(&j, "residual_signature", d->signature);
    json_verdicts(&j, d);
    json_base_model(&j, d);
    dz_yardstick_json(&j, &d->yardstick);
    dz_identifiability_json(&j, &d->ident);
    json_data(&j, d);
    json_nuisances(&j, d);
    json_trials(&j, man, d);
    tb_json_end(&j, '}');
    tb_json_finish(&j);
}

tb_status tb_discovery_write_table(const char *path, const tb_manifest *man, const tb_discovery *d)
{
    tb_outfile of;
    tb_status st = tb_out_open(&of, path);
    if (st) return st;
    FILE *f = of.f;
    fprintf(f, "# discovery residual table: base model = %s; best = %s\n", d->base_desc, tb_effect_name(d->effect));
    fprintf(f, "trial,group,bias_deg,amp_deg,freq_hz,heldout,n,duration_s,rms_base_mm,rms_best_mm,heading_rms_base_deg,"
               "radius_meas_m,radius_model_m,period_meas_s,period_model_s,drift_meas_x_mps,drift_meas_y_mps,"
               "drift_model_x_mps,drift_model_y_mps,resid_drift_x_mps,resid_drift_y_mps,dist_meas_m,dist_model_m,"
               "turn_meas_deg,turn_model_deg,phase_deg,phase_se_deg,phase_identifiable,initial_state,u0_mps,v0_mps,r0_radps,"
               "discounted,u0_meas_mps,u0_meas_se_mps,v0_meas_mps,v0_meas_se_mps,r0_meas_radps,r0_meas_se_radps\n");
    for (int i = 0; i < d->n_trials; i++) {
        const tb_trial_residual *r = &d->trials[i];
        const tb_trial *t = &man->trials[r->trial];
        fprintf(f, "%s,%s,%g,%g,%g,%d,%zu,%.4g,%.4g,%.4g,%.4g,%.5g,%.5g,%.5g,%.5g,%.4g,%.4g,%.4g,%.4g,%.4g,%.4g,%.5g,%.5g,%.5g,%.5g,",
                t->id, t->group, t->bias_deg, t->amp_deg, t->freq_hz, r->heldout, r->n, r->duration_s, 1e3 * r->rms_base_m,
                1e3 * r->rms_best_m, r->heading_rms_base_rad * 180 / M_PI, r->radius_meas_m, r->radius_model_m,
                r->period_meas_s, r->period_model_s, r->drift_meas_x_mps, r->drift_meas_y_mps, r->drift_model_x_mps,
                r->drift_model_y_mps, r->resid_drift_x_mps, r->resid_drift_y_mps, r->dist_meas_m, r->dist_model_m,
                r->turn_meas_rad * 180 / M_PI, r->turn_model_rad * 180 / M_PI);
        fprintf(f, "%.5g,%.3g,%d,%s,%.5g,%.5g,%.5g,%d", r->phase_deg, r->phase_se_deg, r->phase_identifiable, r->start,
                r->u0_mps, r->v0_mps, r->r0_radps, r->discounted);
        for (int q = 0; q < 3; q++) // the measured start (priors' centres and sigmas), empty for other starts
            if (r->start[0] == 'm') fprintf(f, ",%.5g,%.3g", r->meas_uvr0[q], r->meas_uvr0_se[q]);
            else fprintf(f, ",,");
        fprintf(f, "\n");
    }
    return tb_out_commit(&of);
}
