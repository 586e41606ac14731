// The scorecard's independent generator of synthetic campaigns, and its scorer.
//
// Independent of tailbeat on purpose: discovery's own synthetic data (synth)
// share its model, integrator and effect table, so a test built on them can
// only find what the code already believes (the inverse crime). Here the
// paper's equations are written again from the paper (eqs 5-7 rigid body with
// added mass, Lighthill's tail force 8-18 with the body motion of 13, body
// drag and lift 19-24, Table 1 and the coefficients of Sec 3.2), integrated
// by a fixed-step classical Runge-Kutta method, with libm only.
//
//   scorecard_gen gen --seed S --index I --out DIR [--truth KIND] [--trials N]
//                 [--start rest|moving] [--phase yes|no] [--noise-mm S] [--size K]
//                 [--trials-moving N] [--rest-s MIN,MAX] [--window-s MIN,MAX] [--no-start-column]
//       one campaign: DIR/manifest.csv, DIR/traj/*.csv, DIR/truth.ini
//   scorecard_gen steady --bias-deg B --amp-deg A --freq-hz F
//       steady radius and period of one pattern (the check against `tailbeat sim`)
//   scorecard_gen traj --bias-deg B ... [--current VX,VY ...]
//       positions every second from rest at the origin (the check of the
//       effects' conventions against `tailbeat sim`)
//   scorecard_gen score DIR...      one line per campaign (DIR/truth.ini, DIR/result.json)
//   scorecard_gen table DIR...      the summary table over campaigns
//
// Conventions (shared/formats.md): body x forward, y to the left; the tail
// angle alpha is measured from the negative x axis, alpha(t) = bias + amp
// sin(2 pi f (t - t_start) + phase); a library term enters as
// m1 du/dt = ... + coef * term (likewise sway, yaw); a current moves the water
// in the pool frame; timebase scale = true time / recorded time.
#include <math.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include <gsl/gsl_blas.h>
#include <gsl/gsl_multifit_nlinear.h>
#include <gsl/gsl_vector.h>

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

// --- the robot: the paper's Table 1 and Sec 3.2 ------------------------------------

static const double MB = 0.311, CJ = 0.07, S_AREA = 0.0108, JBZ = 5.0797e-4;
static const double XUD = -0.0621, YVD = -0.2299, NRD = -1.0413e-4; // hydrodynamic derivatives
static const double TAIL_L = 0.08, TAIL_D = 0.025, RHO = 1000;
static const double CD0 = 0.2231, CLB0 = 4.50, KD0 = 11.29e-4;

// --- truths ---------------------------------------------------------------------------

enum { E_CURRENT, E_SERVO, E_OFFSET, E_AOA, E_LINDRAG, E_FLEX, E_TIME, E_NEFF };
static const char *const ENAME[E_NEFF] = {"current", "servo_lag", "bias_offset", "aoa_drag",
                                          "linear_drag", "tail_flex", "timebase"};
static const int ENP[E_NEFF] = {2, 1, 1, 2, 1, 2, 1};
static const char *const EPNAME[E_NEFF][2] = {{"vx", "vy"}, {"tau", ""}, {"delta", ""}, {"cd1", "kd1"},
                                              {"b", ""}, {"gain", "lag"}, {"scale", ""}};
// Typical scale of each parameter (for drawing a direction) and the largest
// size the scorecard accepts (beyond it the design cannot reveal the effect).
static const double ESCALE[E_NEFF][2] = {{0.005, 0.005}, {0.05, 0}, {0.05, 0}, {0.2, 2e-4},
                                         {0.01, 0}, {0.1, 0.3}, {0.01, 0}};
static const double EMAXNORM[E_NEFF] = {8, 6, 6, 8, 10, 5, 8}; // in units of ESCALE

// The library terms the scorecard plants, one equation each (formats.md names).
typedef struct { int eq; const char *name; double scale; } libterm;
static const libterm TERMS[] = {
    {0, "1", 2e-4},         // a constant surge force, N
    {1, "1", 2e-4},         // a constant side force, N
    {1, "v*abs(v)", 0.5},   // quadratic sway damping, N s^2/m^2
    {2, "r", 2e-5},         // linear yaw damping, N m s
};
static const char *const EQNAME[3] = {"surge", "sway", "yaw"};

typedef struct {
    // listed effects
    double cur[2], tau, delta, cd1, kd1, blin, gain, lag, scale;
    // one library term
    int term; // index in TERMS, -1: none
    double term_coef;
    // the unlisted drag law: surge force -k u |u|^1.5
    double k15;
} fx_t;

static fx_t fx_none(void)
{
    fx_t f;
    memset(&f, 0, sizeof f);
    f.gain = 1;
    f.scale = 1;
    f.term = -1;
    return f;
}

// Sets effect e's parameters to base + s * dir (dir in parameter units).
static void fx_set(fx_t *f, int e, const double *p)
{
    switch (e) {
    case E_CURRENT: f->cur[0] = p[0]; f->cur[1] = p[1]; break;
    case E_SERVO: f->tau = p[0]; break;
    case E_OFFSET: f->delta = p[0]; break;
    case E_AOA: f->cd1 = p[0]; f->kd1 = p[1]; break;
    case E_LINDRAG: f->blin = p[0]; break;
    case E_FLEX: f->gain = p[0]; f->lag = p[1]; break;
    case E_TIME: f->scale = p[0]; break;
    }
}

static const double EOFF[E_NEFF][2] = {{0, 0}, {0, 0}, {0, 0}, {0, 0}, {0, 0}, {1, 0}, {1, 0}};
// The physical ranges docs/formats.md states for the listed effects (a
// current's, slower than the robot, is left to EMAXNORM): a planted effect
// stays inside them by a tenth of their width, since discovery names no
// effect outside its range or on its edge (a tail gain of 1.5 is some other
// force's shape). {lo, hi} per parameter; lo > hi: no range.
static const double EPHYS[E_NEFF][2][2] = {
    {{1, 0}, {1, 0}},                 // current
    {{0.005, 0.5}, {1, 0}},           // servo_lag tau (s)
    {{-0.35, 0.35}, {1, 0}},          // bias_offset delta (rad)
    {{1, 0}, {1, 0}},                 // aoa_drag
    {{0, 1}, {1, 0}},                 // linear_drag b
    {{0.3, 1.3}, {-0.3, M_PI / 2}},   // tail_flex gain, lag (rad)
    {{0.9, 1.1}, {1, 0}},             // timebase scale
};

// The largest size along dir (units of ESCALE) that keeps effect e inside
// its physical ranges, and at most EMAXNORM.
static double phys_cap(int e, const double dir[2])
{
    double cap = EMAXNORM[e];
    for (int i = 0; i < ENP[e]; i++) {
        const double lo = EPHYS[e][i][0], hi = EPHYS[e][i][1], m = 0.1 * (hi - lo), v = dir[i] * ESCALE[e][i];
        if (!(lo < hi) || v == 0) continue;
        const double room = v > 0 ? hi - m - EOFF[e][i] : EOFF[e][i] - (lo + m);
        if (room / fabs(v) < cap) cap = room / fabs(v);
    }
    return cap > 0 ? cap : 0;
}

// --- one trial ------------------------------------------------------------------------

typedef struct {
    double bias, amp, freq, phase; // rad, rad, Hz, rad
    bool moving;
    double rec_from, dur, dt;      // s after the command began; recorded length; sampling
    double x0, y0, psi0;           // pose when the command begins
    int group;
} trial_t;

typedef struct {
    const trial_t *tr;
    fx_t f;
    double cd, kd, clb; // body coefficients (the base values, or perturbed for the sizing)
} model_t;

// Tail angle, rate, acceleration commanded at true time t (from the command's start).
static void command(const model_t *m, double t, double a[3])
{
    const trial_t *tr = m->tr;
    double w = 2 * M_PI * tr->freq, A = tr->amp * m->f.gain;
    double ph = w * t + tr->phase - m->f.lag;
    a[0] = tr->bias + m->f.delta + A * sin(ph);
    a[1] = A * w * cos(ph);
    a[2] = -A * w * w * sin(ph);
}

// Lighthill's force and moment on the tail (eqs 8-18, body motion 13), body
// frame, for given body accelerations acc = (du/dt, dv/dt, dr/dt): the
// integrals over the tail by 4-point Gauss-Legendre (exact: the integrands
// are polynomials of degree <= 2 in tau).
static void tail_force(double al, double ad, double add, double u, double v, double r, const double acc[3],
                       double out[3])
{
    static const double GX[4] = {-0.861136311594052575, -0.339981043584856265, 0.339981043584856265, 0.861136311594052575};
    static const double GW[4] = {0.347854845137453857, 0.652145154862546143, 0.652145154862546143, 0.347854845137453857};
    const double mt = 0.25 * M_PI * RHO * TAIL_D * TAIL_D; // virtual mass per length
    const double sa = sin(al), ca = cos(al);
    const double mh[2] = {-ca, -sa}, nh[2] = {sa, -ca}; // along the tail, across it
    const double om = ad + r;                           // the tail's rate in the pool
    double Fx = 0, Fy = 0, Mz = 0;
    for (int i = 0; i < 4; i++) {
        double tau = 0.5 * TAIL_L * (GX[i] + 1), wt = 0.5 * TAIL_L * GW[i];
        double vp = u * sa - (v - r * CJ) * ca + om * tau;
        double vpd = acc[0] * sa + u * ca * ad - acc[1] * ca + v * sa * ad + acc[2] * CJ * ca - r * CJ * sa * ad +
                     (add + acc[2]) * tau;
        // f = -mt d(vp n)/dt, n turning at om in the pool: dn/dt = -om m
        double fx = -mt * (vpd * nh[0] - vp * om * mh[0]);
        double fy = -mt * (vpd * nh[1] - vp * om * mh[1]);
        double rx = -CJ + tau * mh[0], ry = tau * mh[1];
        Fx += wt * fx;
        Fy += wt * fy;
        Mz += wt * (rx * fy - ry * fx);
    }
    double vpl = u * sa - (v - r * CJ) * ca + om * TAIL_L;
    double vpar = -u * ca - (v - r * CJ) * sa;
    double fcx = -0.5 * mt * vpl * vpl * mh[0] + mt * vpl * vpar * nh[0];
    double fcy = -0.5 * mt * vpl * vpl * mh[1] + mt * vpl * vpar * nh[1];
    double rx = -CJ + TAIL_L * mh[0], ry = TAIL_L * mh[1];
    out[0] = Fx + fcx;
    out[1] = Fy + fcy;
    out[2] = Mz + rx * fcy - ry * fcx;
}

static double term_value(int k, double v, double r)
{
    const char *n = TERMS[k].name;
    if (strcmp(n, "1") == 0) return 1;
    if (strcmp(n, "v*abs(v)") == 0) return v * fabs(v);
    if (strcmp(n, "r") == 0) return r;
    return NAN;
}

// State: X, Y, psi, u, v, r, alpha (alpha used only with a servo lag).
enum { NS = 7 };

static void rhs(const model_t *m, double t, const double *y, double *dy)
{
    const fx_t *f = &m->f;
    const double psi = y[2], u = y[3], v = y[4], r = y[5];
    double cmd[3], al, ad, add;
    command(m, t, cmd);
    if (f->tau > 0) {
        al = y[6];
        ad = (cmd[0] - al) / f->tau;
        add = (cmd[1] - ad) / f->tau;
        dy[6] = ad;
    } else {
        al = cmd[0];
        ad = cmd[1];
        add = cmd[2];
        dy[6] = 0;
    }
    // The tail force is affine in the body accelerations: F = F0 + A acc.
    double z[3] = {0, 0, 0}, F0[3], A[3][3];
    tail_force(al, ad, add, u, v, r, z, F0);
    for (int j = 0; j < 3; j++) {
        double e[3] = {0, 0, 0}, Fj[3];
        e[j] = 1;
        tail_force(al, ad, add, u, v, r, e, Fj);
        for (int i = 0; i < 3; i++) A[i][j] = Fj[i] - F0[i];
    }
    const double m1 = MB - XUD, m2 = MB - YVD, j3 = JBZ - NRD;
    const double a0 = fabs(m->tr->bias + f->delta);
    const double cd = m->cd + f->cd1 * a0 * a0, kd = m->kd + f->kd1 * a0;
    const double V2 = u * u + v * v, beta = V2 > 0 ? atan2(v, u) : 0;
    const double FD = 0.5 * RHO * V2 * S_AREA * cd, FL = 0.5 * RHO * V2 * S_AREA * m->clb * beta;
    const double cb = V2 > 0 ? u / sqrt(V2) : 1, sb = V2 > 0 ? v / sqrt(V2) : 0;
    double B[3] = {
        m2 * v * r + F0[0] - FD * cb + FL * sb - f->blin * u - f->k15 * u * pow(fabs(u), 1.5), // (5), (22)
        -m1 * u * r + F0[1] - FD * sb - FL * cb,                                              // (6), (23)
        (YVD - XUD) * u * v + F0[2] - kd * r * fabs(r),                                       // (7), (21), (24)
    };
    if (f->term >= 0) B[TERMS[f->term].eq] += f->term_coef * term_value(f->term, v, r);
    // (diag(m1, m2, j3) - A) acc = B, by Gaussian elimination with pivoting.
    double K[3][4];
    const double M[3] = {m1, m2, j3};
    for (int i = 0; i < 3; i++) {
        for (int j = 0; j < 3; j++) K[i][j] = (i == j ? M[i] : 0) - A[i][j];
        K[i][3] = B[i];
    }
    for (int c = 0; c < 3; c++) {
        int p = c;
        for (int i = c + 1; i < 3; i++)
            if (fabs(K[i][c]) > fabs(K[p][c])) p = i;
        for (int j = 0; j < 4; j++) { double s = K[c][j]; K[c][j] = K[p][j]; K[p][j] = s; }
        for (int i = c + 1; i < 3; i++) {
            double q = K[i][c] / K[c][c];
            for (int j = c; j < 4; j++) K[i][j] -= q * K[c][j];
        }
    }
    double acc[3];
    for (int i = 2; i >= 0; i--) {
        double s = K[i][3];
        for (int j = i + 1; j < 3; j++) s -= K[i][j] * acc[j];
        acc[i] = s / K[i][i];
    }
    dy[0] = u * cos(psi) - v * sin(psi) + f->cur[0];
    dy[1] = u * sin(psi) + v * cos(psi) + f->cur[1];
    dy[2] = r;
    dy[3] = acc[0];
    dy[4] = acc[1];
    dy[5] = acc[2];
}

// Classical RK4 from t0 to t1 in equal steps no longer than h.
static void rk4(const model_t *m, double t0, double t1, double *y, double h)
{
    if (!(t1 > t0)) return;
    if (m->f.tau > 0 && h > m->f.tau / 4) h = m->f.tau / 4; // the servo's equation is stiff for a short lag
    int n = (int)ceil((t1 - t0) / h - 1e-9);
    if (n < 1) n = 1;
    double dt = (t1 - t0) / n, k1[NS], k2[NS], k3[NS], k4[NS], w[NS];
    for (int s = 0; s < n; s++) {
        double t = t0 + s * dt;
        rhs(m, t, y, k1);
        for (int i = 0; i < NS; i++) w[i] = y[i] + 0.5 * dt * k1[i];
        rhs(m, t + 0.5 * dt, w, k2);
        for (int i = 0; i < NS; i++) w[i] = y[i] + 0.5 * dt * k2[i];
        rhs(m, t + 0.5 * dt, w, k3);
        for (int i = 0; i < NS; i++) w[i] = y[i] + dt * k3[i];
        rhs(m, t + dt, w, k4);
        for (int i = 0; i < NS; i++) y[i] += dt / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
    }
}

static int nsamples(const trial_t *tr) { return (int)floor(tr->dur / tr->dt + 1e-9) + 1; }

// Recorded sample k: recorded time (the recording's clock).
static double sample_t(const trial_t *tr, int k) { return (tr->moving ? tr->rec_from : 0) + k * tr->dt; }

// The robot at rest when the command begins (true time 0): pose, u = v = r =
// 0, and the servo standing where the command starts (a servo at rest holds
// the angle it is commanded to before the beat begins; --servo-from-command 0
// stands it at its zero instead). dvel perturbs u, v, r at the recording's
// start (the sizing's nuisances); xy[2k], xy[2k+1] the positions.
static bool servo_from_command = true;

static double first_uvr[3]; // the last simulation's body velocities at its first sample (truth.ini's [starts])

static void simulate(const model_t *m, const double dvel[3], double h, double *xy)
{
    const trial_t *tr = m->tr;
    double y[NS] = {tr->x0, tr->y0, tr->psi0, 0, 0, 0, 0};
    if (servo_from_command) {
        double c[3];
        command(m, 0, c);
        y[6] = c[0];
    }
    const double sc = m->f.scale;
    double t = 0;
    int n = nsamples(tr);
    for (int k = 0; k < n; k++) {
        double tt = sc * sample_t(tr, k); // true time
        rk4(m, t, tt, y, h);
        t = tt;
        if (k == 0 && dvel)
            for (int i = 0; i < 3; i++) y[3 + i] += dvel[i];
        if (k == 0)
            for (int i = 0; i < 3; i++) first_uvr[i] = y[3 + i];
        xy[2 * k] = y[0];
        xy[2 * k + 1] = y[1];
    }
}

// --- random numbers (splitmix64) --------------------------------------------------------

static uint64_t rng_state;
static double urand(void)
{
    uint64_t z = (rng_state += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    z ^= z >> 31;
    return (double)(z >> 11) / 9007199254740992.0;
}
static double uni(double a, double b) { return a + (b - a) * urand(); }
static int irand(int a, int b) { return a + (int)floor(urand() * (b - a + 1)); } // a..b
static double nrand(void)
{
    double u1 = urand(), u2 = urand();
    if (u1 < 1e-300) u1 = 1e-300;
    return sqrt(-2 * log(u1)) * cos(2 * M_PI * u2);
}

// --- errors ------------------------------------------------------------------------------

static void die(const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    fputs("scorecard_gen: ", stderr);
    vfprintf(stderr, fmt, ap);
    fputc('\n', stderr);
    va_end(ap);
    exit(1);
}

static void *xcalloc(size_t n, size_t s)
{
    void *p = calloc(n ? n : 1, s);
    if (!p) die("out of memory");
    return p;
}

// --- the design ----------------------------------------------------------------------------

enum { T_NONE, T_EFFECT, T_TWO, T_TERM, T_UNLISTED, T_NKIND };
static const char *const TKIND[T_NKIND] = {"none", "effect", "two", "term", "unlisted"};

typedef struct {
    int ntr;
    trial_t tr[64];
    bool moving, phase_rec;
    double noise;
    int kind, eff[2], neff;
    double size_k[3];     // drawn multiples of the detection limit
    double det_norm[3];   // the detection limit, in units of ESCALE (or of the term's scale)
    double size_nl[3];    // the planted size's own chi-square, in detection limits (sqrt(chi2 / CHI2_DETECT))
    int redraws_nl;       // draws made again because the planted size revealed less than 3 limits
    int redraws;          // designs drawn before one could reveal the truth (DESIGN_REDRAWS)
} design_t;

// Whole design's positions for a model perturbation: xy of every trial.
typedef struct { double **xy; } sims_t;

static int total_samples(const design_t *d)
{
    int n = 0;
    for (int i = 0; i < d->ntr; i++) n += nsamples(&d->tr[i]);
    return n;
}

static model_t base_model(const trial_t *tr, fx_t f)
{
    model_t m = {tr, f, CD0, KD0, CLB0};
    return m;
}

// Sizing: the chi-square increase an effect direction causes after the fit
// has taken out what its nuisances can absorb: per trial the pose (x0, y0,
// psi0), the body velocities at the recording's start (moving windows) and
// the phase (when not recorded); over the design C_D, K_D, C_Lbeta. The
// effect's position change d (forward difference at a small size) is
// projected off those columns by Gram-Schmidt, trial blocks first.
#define H_SIZE 4e-3 // RK4 step of the sizing (the campaign's own step is 1 ms)

typedef struct {
    int n2;          // 2 * samples of the trial
    double *cols[8]; // local columns
    int nc;
} block_t;

static double dot(const double *a, const double *b, int n)
{
    double s = 0;
    for (int i = 0; i < n; i++) s += a[i] * b[i];
    return s;
}

// Orthonormalises cols in place (modified Gram-Schmidt, twice); drops null ones.
static int orthonormalise(double **cols, int nc, int n)
{
    int k = 0;
    for (int j = 0; j < nc; j++) {
        double *c = cols[j], n0 = sqrt(dot(c, c, n));
        for (int pass = 0; pass < 2; pass++)
            for (int i = 0; i < k; i++) {
                double p = dot(cols[i], c, n);
                for (int q = 0; q < n; q++) c[q] -= p * cols[i][q];
            }
        double nn = sqrt(dot(c, c, n));
        if (!(nn > 1e-9 * n0) || !(nn > 0)) continue;
        for (int q = 0; q < n; q++) c[q] /= nn;
        cols[k++] = c;
    }
    return k;
}

// d (2N, all trials concatenated), projected off the nuisance columns; returns |d_perp|^2.
static double projected_norm2(const design_t *d, double *dv)
{
    int off = 0, N2 = 2 * total_samples(d);
    const int NG = 3;
    double *G[3];
    for (int g = 0; g < NG; g++) G[g] = xcalloc((size_t)N2, sizeof(double));
    double *ybase = xcalloc((size_t)N2, sizeof(double)), *yp = xcalloc((size_t)N2, sizeof(double));
    for (int i = 0; i < d->ntr; i++) {
        const trial_t *tr = &d->tr[i];
        int n = nsamples(tr), n2 = 2 * n;
        model_t m = base_model(tr, fx_none());
        simulate(&m, NULL, H_SIZE, ybase + off);
        double *loc[8];
        int nc = 0;
        for (int c = 0; c < 3; c++) loc[nc++] = xcalloc((size_t)n2, sizeof(double));
        for (int k = 0; k < n; k++) {
            loc[0][2 * k] = 1;
            loc[1][2 * k + 1] = 1;
            loc[2][2 * k] = -ybase[off + 2 * k + 1];
            loc[2][2 * k + 1] = ybase[off + 2 * k];
        }
        if (tr->moving)
            for (int c = 0; c < 3; c++) {
                double dvel[3] = {0, 0, 0};
                dvel[c] = c == 2 ? 0.01 : 0.002;
                simulate(&m, dvel, H_SIZE, yp);
                loc[nc] = xcalloc((size_t)n2, sizeof(double));
                for (int q = 0; q < n2; q++) loc[nc][q] = (yp[q] - ybase[off + q]) / dvel[c];
                nc++;
            }
        if (!d->phase_rec) {
            trial_t t2 = *tr;
            t2.phase += 0.01;
            model_t m2 = base_model(&t2, fx_none());
            simulate(&m2, NULL, H_SIZE, yp);
            loc[nc] = xcalloc((size_t)n2, sizeof(double));
            for (int q = 0; q < n2; q++) loc[nc][q] = (yp[q] - ybase[off + q]) / 0.01;
            nc++;
        }
        for (int g = 0; g < NG; g++) {
            model_t m2 = m;
            double h = g == 0 ? 0.005 : g == 1 ? 3e-5 : 0.05;
            if (g == 0) m2.cd += h;
            else if (g == 1) m2.kd += h;
            else m2.clb += h;
            simulate(&m2, NULL, H_SIZE, yp);
            for (int q = 0; q < n2; q++) G[g][off + q] = (yp[q] - ybase[off + q]) / h;
        }
        // Take this trial's local span off the global columns and off d.
        int k = orthonormalise(loc, nc, n2);
        for (int j = 0; j < k; j++) {
            for (int g = 0; g < NG; g++) {
                double p = dot(loc[j], G[g] + off, n2);
                for (int q = 0; q < n2; q++) G[g][off + q] -= p * loc[j][q];
            }
            double p = dot(loc[j], dv + off, n2);
            for (int q = 0; q < n2; q++) dv[off + q] -= p * loc[j][q];
        }
        for (int c = 0; c < nc; c++) free(loc[c]);
        off += n2;
    }
    int k = orthonormalise(G, NG, N2);
    for (int j = 0; j < k; j++) {
        double p = dot(G[j], dv, N2);
        for (int q = 0; q < N2; q++) dv[q] -= p * G[j][q];
    }
    double r = dot(dv, dv, N2);
    for (int g = 0; g < NG; g++) free(G[g]);
    free(ybase);
    free(yp);
    return r;
}

// Moves the track a (n points) by the rigid motion that brings it closest to
// b (2-D Procrustes). The fitted pose of every trial absorbs a rotation and
// a shift however large, where its linear columns below leave the square of
// a large one: a servo lag's start kicks the robot seconds before a window
// of a robot already swimming, and linearly projected that kick made a lag
// of 0.45 ms look detectable in windows whose phase is fitted.
static void align_rigid(double *a, const double *b, int n)
{
    double ax = 0, ay = 0, bx = 0, by = 0;
    for (int k = 0; k < n; k++) {
        ax += a[2 * k];
        ay += a[2 * k + 1];
        bx += b[2 * k];
        by += b[2 * k + 1];
    }
    ax /= n, ay /= n, bx /= n, by /= n;
    double sc = 0, ss = 0;
    for (int k = 0; k < n; k++) {
        const double px = a[2 * k] - ax, py = a[2 * k + 1] - ay, qx = b[2 * k] - bx, qy = b[2 * k + 1] - by;
        sc += px * qx + py * qy;
        ss += px * qy - py * qx;
    }
    const double th = atan2(ss, sc), c = cos(th), sn = sin(th);
    for (int k = 0; k < n; k++) {
        const double px = a[2 * k] - ax, py = a[2 * k + 1] - ay;
        a[2 * k] = bx + c * px - sn * py;
        a[2 * k + 1] = by + sn * px + c * py;
    }
}

// Position change of the whole design when f replaces no effect, each
// trial's track with the effect rigidly aligned on its track without.
static double *effect_change(const design_t *d, const fx_t *f)
{
    int N2 = 2 * total_samples(d), off = 0;
    double *dv = xcalloc((size_t)N2, sizeof(double));
    double *yb = xcalloc((size_t)N2, sizeof(double));
    for (int i = 0; i < d->ntr; i++) {
        model_t m0 = base_model(&d->tr[i], fx_none()), m1 = base_model(&d->tr[i], *f);
        int n2 = 2 * nsamples(&d->tr[i]);
        simulate(&m0, NULL, H_SIZE, yb);
        simulate(&m1, NULL, H_SIZE, dv + off);
        align_rigid(dv + off, yb, n2 / 2);
        for (int q = 0; q < n2; q++) dv[off + q] -= yb[q];
        off += n2;
    }
    free(yb);
    return dv;
}

// --- the planted size, refitted ----------------------------------------------------------
//
// The chi-square the planted effect leaves after the base model is fitted
// to its tracks, nonlinearly (GSL's trust-region Levenberg-Marquardt): C_D,
// K_D, C_Lbeta over the design, per trial the body velocities at the
// recording's start (moving windows) and the phase (when not recorded), the
// pose by Procrustes. The linear projection above takes these columns at
// the truth; a fit can move the coefficients far from it (in moving
// windows without phases a base fit tripled K_D and absorbed an aoa_drag
// and a bias offset planted at 6.8 and 6.4 linear limits to the noise).

// RK4 step of the refit: the chi-squares agree with 4 ms to 4 digits, 16 ms can diverge.
#define H_REFIT 8e-3
typedef struct {
    const design_t *d;
    const double *target; // the tracks with the effect (2 * total samples)
    double *track;        // scratch, one trial's
    int np;               // 3 + per-trial nuisances
    int nu;               // nuisances per trial (0-4)
} refit_t;

// The design's base model at parameters x (each trial's own nuisances after
// the three coefficients): residuals (target - aligned track) / noise into r.
static void refit_residuals(const refit_t *w, const double *x, double *r)
{
    const design_t *d = w->d;
    int off = 0;
    for (int i = 0; i < d->ntr; i++) {
        trial_t tr = d->tr[i];
        const double *nu = x + 3 + (size_t)i * w->nu;
        double dvel[3] = {0, 0, 0};
        int q = 0;
        if (d->moving)
            for (int c = 0; c < 3; c++) dvel[c] = nu[q++];
        if (!d->phase_rec) tr.phase += nu[q++];
        model_t m = base_model(&tr, fx_none());
        m.cd = x[0];
        m.kd = x[1];
        m.clb = x[2];
        const int n = nsamples(&tr);
        simulate(&m, d->moving ? dvel : NULL, H_REFIT, w->track);
        align_rigid(w->track, w->target + off, n);
        for (int k = 0; k < 2 * n; k++) r[off + k] = (w->target[off + k] - w->track[k]) / d->noise;
        off += 2 * n;
    }
}

static int refit_f(const gsl_vector *x, void *data, gsl_vector *f)
{
    refit_residuals(data, x->data, f->data);
    return GSL_SUCCESS;
}

// Forward differences by blocks: a coefficient's column from one design
// simulation; a nuisance's from one simulation with every trial's moved,
// each trial's rows going to its own column.
static int refit_df(const gsl_vector *x, void *data, gsl_matrix *J)
{
    const refit_t *w = data;
    const design_t *d = w->d;
    const size_t n = J->size1;
    static const double H3[3] = {0.005, 3e-5, 0.05}, HVEL[3] = {0.002, 0.002, 0.01}, HPHASE = 0.01;
    double *r0 = xcalloc(n, sizeof(double)), *r1 = xcalloc(n, sizeof(double)), *x1 = xcalloc((size_t)w->np, sizeof(double));
    refit_residuals(w, x->data, r0);
    gsl_matrix_set_zero(J);
    for (int c = 0; c < 3 + w->nu; c++) {
        memcpy(x1, x->data, (size_t)w->np * sizeof(double));
        const int slot = c - 3; // a nuisance: velocities first (moving windows), then the phase
        const double h = c < 3 ? H3[c] : d->moving && slot < 3 ? HVEL[slot] : HPHASE;
        if (c < 3) x1[c] += h;
        else
            for (int i = 0; i < d->ntr; i++) x1[3 + i * w->nu + slot] += h;
        refit_residuals(w, x1, r1);
        int off = 0;
        for (int i = 0; i < d->ntr; i++) {
            const int n2 = 2 * nsamples(&d->tr[i]);
            const int col = c < 3 ? c : 3 + i * w->nu + slot;
            for (int k = 0; k < n2; k++) gsl_matrix_set(J, (size_t)(off + k), (size_t)col, (r1[off + k] - r0[off + k]) / h);
            off += n2;
        }
    }
    free(r0);
    free(r1);
    free(x1);
    return GSL_SUCCESS;
}

static double chi2_refit(const design_t *d, const fx_t *f)
{
    const int N2 = 2 * total_samples(d);
    double *target = xcalloc((size_t)N2, sizeof(double));
    int off = 0, maxn = 0;
    for (int i = 0; i < d->ntr; i++) {
        model_t m1 = base_model(&d->tr[i], *f);
        simulate(&m1, NULL, H_REFIT, target + off);
        off += 2 * nsamples(&d->tr[i]);
        if (nsamples(&d->tr[i]) > maxn) maxn = nsamples(&d->tr[i]);
    }
    refit_t w = {d, target, xcalloc(2 * (size_t)maxn, sizeof(double)), 0, 0};
    w.nu = (d->moving ? 3 : 0) + (d->phase_rec ? 0 : 1);
    w.np = 3 + d->ntr * w.nu;
    gsl_vector *x = gsl_vector_calloc((size_t)w.np);
    gsl_vector_set(x, 0, CD0);
    gsl_vector_set(x, 1, KD0);
    gsl_vector_set(x, 2, CLB0);
    gsl_multifit_nlinear_fdf fdf = {refit_f, refit_df, NULL, (size_t)N2, (size_t)w.np, &w, 0, 0, 0};
    gsl_multifit_nlinear_parameters par = gsl_multifit_nlinear_default_parameters();
    gsl_multifit_nlinear_workspace *ws = gsl_multifit_nlinear_alloc(gsl_multifit_nlinear_trust, &par, (size_t)N2, (size_t)w.np);
    int info;
    gsl_multifit_nlinear_init(x, &fdf, ws);
    gsl_multifit_nlinear_driver(25, 1e-4, 1e-5, 1e-4, NULL, NULL, &info, ws);
    double chi2;
    gsl_blas_ddot(gsl_multifit_nlinear_residual(ws), gsl_multifit_nlinear_residual(ws), &chi2);
    gsl_multifit_nlinear_free(ws);
    gsl_vector_free(x);
    free(w.track);
    free(target);
    return chi2;
}

#define CHI2_DETECT 30.0 // chi-square increase that defines the detection limit
// The probe's size, in units of the effect's typical scale: small, so that
// the change is linear in the size (a time base of 1.005 already moves the
// tail's phase in a window 20 s into a trial by 0.7 rad, beyond the reach of
// the phase's linear column).
#define S_PROBE 0.05
#define SERVO_TAU_MIN 0.01 // s
#define DESIGN_REDRAWS 8 // designs drawn at most for a truth the first cannot reveal
#define TERM_MAXNORM 10.0 // a planted term's largest coefficient, in units of its typical size
#define NONLINEAR_REDRAWS 6 // draws of an effect's design and size at most, for one its planted size reveals

// Detection limit along a unit direction (probe at size s0): the size whose
// projected chi-square increase is CHI2_DETECT, assuming it grows as size^2.
// Projected chi-square increase of the design with the effect at size s.
static double chi2_at(const design_t *d, void (*apply)(fx_t *, const void *, double), const void *ctx, double s)
{
    fx_t f = fx_none();
    apply(&f, ctx, s);
    double *dv = effect_change(d, &f);
    double chi2 = projected_norm2(d, dv) / (d->noise * d->noise);
    free(dv);
    return chi2;
}

static double detect_limit(const design_t *d, void (*apply)(fx_t *, const void *, double), const void *ctx, double s0)
{
    double chi2 = chi2_at(d, apply, ctx, s0);
    if (!(chi2 > 0)) return INFINITY;
    return s0 * sqrt(CHI2_DETECT / chi2);
}

// The planted size's own chi-square in detection limits, sqrt(chi2 /
// CHI2_DETECT), after the base model's nonlinear refit (chi2_refit); a
// size whose linear projection already shows less than 3 limits is not
// refitted (a refit only lowers it).
static double planted_limits(const design_t *d, void (*apply)(fx_t *, const void *, double), const void *ctx, double s)
{
    double lin = sqrt(chi2_at(d, apply, ctx, s) / CHI2_DETECT);
    if (!(lin >= 3)) return lin;
    fx_t f = fx_none();
    apply(&f, ctx, s);
    return sqrt(chi2_refit(d, &f) / CHI2_DETECT);
}

typedef struct { int e; double dir[2]; } eff_dir;

// Effect e at size s along dir (units of ESCALE), on top of its "off" values.
static void apply_effect(fx_t *f, const void *ctx, double s)
{
    const eff_dir *ed = ctx;
    double p[2];
    for (int i = 0; i < ENP[ed->e]; i++) p[i] = EOFF[ed->e][i] + s * ed->dir[i] * ESCALE[ed->e][i];
    fx_set(f, ed->e, p);
}

static void apply_term(fx_t *f, const void *ctx, double s)
{
    const int *k = ctx;
    f->term = k[0];
    f->term_coef = (k[1] ? 1 : -1) * s * TERMS[k[0]].scale;
}

static void apply_k15(fx_t *f, const void *ctx, double s)
{
    (void)ctx;
    f->k15 = s; // N s^2.5 / m^2.5
}

// Effects whose sign is physical: a lag, extra damping.
static void draw_dir(int e, double dir[2])
{
    if (ENP[e] == 2) {
        double a = uni(0, 2 * M_PI);
        dir[0] = cos(a);
        dir[1] = sin(a);
        if (e == E_FLEX && dir[1] < 0) dir[1] = -dir[1]; // the tail lags, never leads
    } else {
        dir[0] = urand() < 0.5 ? -1 : 1;
        dir[1] = 0;
        if (e == E_SERVO || e == E_LINDRAG) dir[0] = 1;
    }
}

// --- writing a campaign ------------------------------------------------------------------

static FILE *xopen(const char *path)
{
    FILE *f = fopen(path, "w");
    if (!f) die("cannot write %s", path);
    return f;
}

static double rest_s[2] = {20, 60}; // length of a trial from rest, s
static double win_s[2] = {5, 10};   // length of a moving window, s

static void draw_design(design_t *d, int ntr_req, int ntr_moving, int start_req, int phase_req, double noise_req)
{
    d->moving = start_req >= 0 ? start_req == 1 : urand() < 0.5;
    d->phase_rec = phase_req >= 0 ? phase_req == 1 : urand() < 0.5;
    d->noise = noise_req > 0 ? noise_req : uni(1e-3, 3e-3);
    int ntr = d->moving && ntr_moving > 0 ? ntr_moving : ntr_req > 0 ? ntr_req : irand(10, 30);
    if (ntr > 64) die("at most 64 trials");
    // Patterns as in the paper's experiments, each repeated (the held-out
    // repetition), both turning directions.
    static const double BIAS[] = {0, 10, 20, 30, 40};
    int npat = (ntr + 1) / 2, k = 0;
    for (int p = 0; p < npat && k < ntr; p++) {
        double b = BIAS[irand(0, 4)] * (urand() < 0.5 ? -1 : 1);
        if (p == 0) b = 20;  // each design turns both ways, and at more than one |bias|
        if (p == 1) b = -30;
        double a = 5 * irand(2, 6);                 // 10..30 deg
        double fz = 0.1 * irand(6, 14);             // 0.6..1.4 Hz
        int reps = 2;
        for (int r = 0; r < reps && k < ntr; r++, k++) {
            trial_t *t = &d->tr[k];
            t->bias = b * M_PI / 180;
            t->amp = a * M_PI / 180;
            t->freq = fz;
            t->phase = uni(0, 2 * M_PI);
            t->moving = d->moving;
            t->dt = 0.1;
            if (d->moving) {
                t->rec_from = 0.1 * round(10 * uni(10, 30));
                t->dur = 0.1 * round(10 * uni(win_s[0], win_s[1]));
            } else {
                t->rec_from = 0;
                t->dur = 0.1 * round(10 * uni(rest_s[0], rest_s[1]));
            }
            t->x0 = uni(0.5, 1.2);
            t->y0 = uni(0.5, 1.2);
            t->psi0 = uni(-M_PI, M_PI);
            t->group = p;
        }
    }
    d->ntr = k;
}

static void write_campaign(const char *dir, const design_t *d, const fx_t *f, uint64_t seed, int index,
                           bool start_col, const char *truth_lines)
{
    char path[4096];
    mkdir(dir, 0777);
    snprintf(path, sizeof path, "%s/traj", dir);
    mkdir(path, 0777);
    snprintf(path, sizeof path, "%s/manifest.csv", dir);
    FILE *man = xopen(path);
    double *starts = xcalloc((size_t)(3 * d->ntr), sizeof(double));
    fprintf(man, "# synthetic: true (tests/scorecard/scorecard_gen.c: independent generator, seed %llu, campaign %d)\n",
            (unsigned long long)seed, index);
    fprintf(man, "trial,bias_deg,amp_deg,freq_hz,source,phase_deg,t_start,group%s\n", start_col ? ",start" : "");
    for (int i = 0; i < d->ntr; i++) {
        const trial_t *tr = &d->tr[i];
        char id[32], phs[32] = "";
        snprintf(id, sizeof id, "c%02d_t%02d", index, i);
        double ph_deg = tr->phase * 180 / M_PI;
        if (d->phase_rec) snprintf(phs, sizeof phs, "%.6f", ph_deg);
        fprintf(man, "%s,%.6g,%.6g,%.6g,traj/%s.csv,%s,0,p%d%s\n", id, tr->bias * 180 / M_PI, tr->amp * 180 / M_PI,
                tr->freq, id, phs, tr->group, start_col ? (tr->moving ? ",moving" : ",rest") : "");
        model_t m = base_model(tr, *f);
        int n = nsamples(tr);
        double *xy = xcalloc((size_t)(2 * n), sizeof(double));
        simulate(&m, NULL, 1e-3, xy);
        memcpy(starts + 3 * i, first_uvr, sizeof first_uvr);
        snprintf(path, sizeof path, "%s/traj/%s.csv", dir, id);
        FILE *o = xopen(path);
        fprintf(o, "# synthetic: true (independent scorecard generator; truth in ../truth.ini)\n");
        fprintf(o, "# bias_deg: %.6g\n# amp_deg: %.6g\n# freq_hz: %.6g\n", tr->bias * 180 / M_PI, tr->amp * 180 / M_PI,
                tr->freq);
        if (d->phase_rec) fprintf(o, "# phase_deg: %.6f\n", ph_deg);
        fprintf(o, "# t_start: 0\n# source: scorecard_gen\n");
        fprintf(o, "t,x,y,ok\n");
        for (int k = 0; k < n; k++)
            fprintf(o, "%.4f,%.6f,%.6f,1\n", sample_t(tr, k), xy[2 * k] + d->noise * nrand(),
                    xy[2 * k + 1] + d->noise * nrand());
        fclose(o);
        free(xy);
    }
    fclose(man);
    snprintf(path, sizeof path, "%s/truth.ini", dir);
    FILE *t = xopen(path);
    fprintf(t, "; synthetic campaign: what the independent generator planted (tests/scorecard)\n");
    fprintf(t, "[design]\nseed = %llu\nindex = %d\ntrials = %d\nstart = %s\nphase_recorded = %s\nnoise_mm = %.3f\n"
               "samples = %d\nredrawn = %d\nredrawn_nonlinear = %d\n",
            (unsigned long long)seed, index, d->ntr, d->moving ? "moving" : "rest", d->phase_rec ? "yes" : "no",
            d->noise * 1e3, total_samples(d), d->redraws, d->redraws_nl);
    fprintf(t, "[truth]\nkind = %s\n%s", TKIND[d->kind], truth_lines);
    fprintf(t, "[starts]\n; each trial's body velocities relative to the water at its first sample (m/s, m/s, rad/s)\n"
               "; and the command's phase there (deg, 0-360; true time = scale x recorded time)\n");
    for (int i = 0; i < d->ntr; i++) {
        const trial_t *tr = &d->tr[i];
        const double ph0 = fmod(tr->phase + 2 * M_PI * tr->freq * f->scale * sample_t(tr, 0), 2 * M_PI);
        fprintf(t, "c%02d_t%02d.u0 = %.6g\nc%02d_t%02d.v0 = %.6g\nc%02d_t%02d.r0 = %.6g\nc%02d_t%02d.phase0_deg = %.6f\n",
                index, i, starts[3 * i], index, i, starts[3 * i + 1], index, i, starts[3 * i + 2], index, i,
                ph0 * 180 / M_PI);
    }
    fclose(t);
    free(starts);
}

static void add_line(char *buf, size_t cap, const char *fmt, ...)
{
    size_t l = strlen(buf);
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf + l, cap - l, fmt, ap);
    va_end(ap);
}

static int cmd_gen(int argc, char **argv)
{
    uint64_t seed = 1;
    int index = 0, ntr = 0, ntr_moving = 0, start = -1, phase = -1, kind = -1, forced_eff = -1, forced_term = -1;
    double noise = 0, size = 0;
    const char *out = NULL;
    bool start_col = true;
    for (int i = 0; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (strcmp(a, "--no-start-column") == 0) { start_col = false; continue; }
        if (!v) die("gen: option %s needs a value", a);
        i++;
        if (strcmp(a, "--seed") == 0) seed = strtoull(v, NULL, 10);
        else if (strcmp(a, "--index") == 0) index = atoi(v);
        else if (strcmp(a, "--out") == 0) out = v;
        else if (strcmp(a, "--trials") == 0) ntr = atoi(v);
        else if (strcmp(a, "--trials-moving") == 0) ntr_moving = atoi(v);
        else if (strcmp(a, "--start") == 0) start = strcmp(v, "moving") == 0;
        else if (strcmp(a, "--phase") == 0) phase = strcmp(v, "yes") == 0;
        else if (strcmp(a, "--noise-mm") == 0) noise = atof(v) * 1e-3;
        else if (strcmp(a, "--size") == 0) size = atof(v);
        else if (strcmp(a, "--window-s") == 0) {
            if (sscanf(v, "%lf,%lf", &win_s[0], &win_s[1]) != 2 || !(win_s[0] > 0) || win_s[1] < win_s[0])
                die("gen: --window-s wants MIN,MAX seconds, got '%s'", v);
        } else if (strcmp(a, "--rest-s") == 0) {
            if (sscanf(v, "%lf,%lf", &rest_s[0], &rest_s[1]) != 2 || !(rest_s[0] > 0) || rest_s[1] < rest_s[0])
                die("gen: --rest-s wants MIN,MAX seconds, got '%s'", v);
        }
        else if (strcmp(a, "--truth") == 0) {
            kind = -1;
            for (int k = 0; k < T_NKIND; k++)
                if (strcmp(v, TKIND[k]) == 0) kind = k;
            for (int e = 0; e < E_NEFF; e++)
                if (strcmp(v, ENAME[e]) == 0) { kind = T_EFFECT; forced_eff = e; }
            for (int k = 0; k < (int)(sizeof TERMS / sizeof TERMS[0]); k++) {
                char nm[64];
                snprintf(nm, sizeof nm, "%s:%s", EQNAME[TERMS[k].eq], TERMS[k].name);
                if (strcmp(v, nm) == 0) { kind = T_TERM; forced_term = k; }
            }
            if (kind < 0) die("gen: unknown truth '%s'", v);
        } else die("gen: unknown option %s", a);
    }
    if (!out) die("gen: --out DIR is required");
    rng_state = seed * 1000003ull + (uint64_t)index * 7919ull + 12345;
    design_t d;
    memset(&d, 0, sizeof d);
    // The truth cycles over the kinds with the campaign index (none, each
    // effect, two, a term, the unlisted law) unless forced.
    if (kind < 0) {
        int slot = index % 12;
        if (slot == 0) kind = T_NONE;
        else if (slot <= 7) { kind = T_EFFECT; forced_eff = slot - 1; }
        else if (slot == 8 || slot == 9) kind = T_TWO;
        else if (slot == 10) kind = T_TERM;
        else kind = T_UNLISTED;
    }
    d.kind = kind;
    fx_t f = fx_none();
    char lines[2048] = "";
    draw_design(&d, ntr, ntr_moving, start, phase, noise);
    // An effect planted at k times its (linear) detection limit is checked
    // at that size: its own chi-square there must be at least that of 3
    // limits. A time base's phase, recorded at the command's start, wraps
    // over a window 10-30 s later: planted at 5.7 limits, a scale of 1.063
    // in such windows changed the fit's chi-square by 8, not by 980. Such a
    // draw is made again, the design too (`redrawn_nonlinear` in truth.ini).
    for (d.redraws_nl = 0; kind == T_EFFECT || kind == T_TWO; d.redraws_nl++) {
        if (d.redraws_nl > 0) {
            f = fx_none();
            lines[0] = '\0';
            draw_design(&d, ntr, ntr_moving, start, phase, noise);
        }
        d.neff = kind == T_TWO ? 2 : 1;
        d.eff[0] = forced_eff >= 0 ? forced_eff : irand(0, E_NEFF - 1);
        if (d.neff == 2) do d.eff[1] = irand(0, E_NEFF - 1); while (d.eff[1] == d.eff[0]);
        // A design that can reveal each effect at 3 times its detection limit
        // within its plausible size, in some direction: a servo lag is
        // beyond any in windows of a robot already swimming whose phase is
        // fitted (the lag's phase shift is the phase's own), and such a
        // design is drawn again (`redrawn` in truth.ini).
        eff_dir eds[2];
        double lims[2];
        for (d.redraws = 0;; d.redraws++) {
            if (d.redraws > 0) draw_design(&d, ntr, ntr_moving, start, phase, noise);
            bool reach = true;
            for (int j = 0; j < d.neff; j++) {
                eds[j] = (eff_dir){d.eff[j], {0, 0}};
                lims[j] = INFINITY;
                for (int tries = 0; tries < 6; tries++) {
                    draw_dir(eds[j].e, eds[j].dir);
                    lims[j] = detect_limit(&d, apply_effect, &eds[j], S_PROBE);
                    if (lims[j] * 3 <= phys_cap(eds[j].e, eds[j].dir)) break;
                }
                reach = reach && lims[j] * 3 <= phys_cap(eds[j].e, eds[j].dir);
            }
            if (reach || d.redraws + 1 >= DESIGN_REDRAWS) break;
        }
        for (int j = 0; j < d.neff; j++) {
            eff_dir ed = eds[j];
            const double lim = lims[j];
            double k = size > 0 ? size : uni(3, 10);
            double s = k * lim;
            if (s > phys_cap(ed.e, ed.dir)) s = phys_cap(ed.e, ed.dir);
            // A lag shorter than a real servo's is no servo: its start would
            // reach the command with a kick that grows as 1/tau.
            if (ed.e == E_SERVO && s * ESCALE[E_SERVO][0] < SERVO_TAU_MIN) s = SERVO_TAU_MIN / ESCALE[E_SERVO][0];
            d.size_k[j] = s / lim;
            d.det_norm[j] = lim;
            apply_effect(&f, &ed, s);
            double p[2] = {0, 0};
            for (int i = 0; i < ENP[ed.e]; i++) p[i] = EOFF[ed.e][i] + s * ed.dir[i] * ESCALE[ed.e][i];
            add_line(lines, sizeof lines, "effect%d = %s\n", j + 1, ENAME[ed.e]);
            for (int i = 0; i < ENP[ed.e]; i++)
                add_line(lines, sizeof lines, "effect%d.%s = %.9g\n", j + 1, EPNAME[ed.e][i], p[i]);
            add_line(lines, sizeof lines, "effect%d.times_limit = %.3f\neffect%d.limit_norm = %.4g\n", j + 1,
                     d.size_k[j], j + 1, lim);
            d.size_nl[j] = planted_limits(&d, apply_effect, &ed, s);
            add_line(lines, sizeof lines, "effect%d.times_limit_planted = %.3f\n", j + 1, d.size_nl[j]);
        }
        bool ok = true;
        for (int j = 0; j < d.neff; j++) ok = ok && d.size_nl[j] >= 3;
        if (ok || d.redraws_nl + 1 >= NONLINEAR_REDRAWS) break;
    }
    if (kind == T_TERM) {
        int kt[2] = {forced_term >= 0 ? forced_term : irand(0, (int)(sizeof TERMS / sizeof TERMS[0]) - 1),
                     urand() < 0.5};
        if (strcmp(TERMS[kt[0]].name, "r") == 0) kt[1] = 0; // damping
        // As for an effect, a design that needs a coefficient beyond
        // TERM_MAXNORM times the term's typical size to reveal it at 3 times
        // its limit is drawn again (a quadratic sway damping of 109 N s^2/m^2,
        // 200 times the typical, in windows of 8-10 s that it hardly moves),
        // and so is one whose planted size reveals less than 3 limits.
        double lim = detect_limit(&d, apply_term, kt, S_PROBE), k = 0, knl = 0;
        for (d.redraws = 0;;) {
            for (; 3 * lim > TERM_MAXNORM && d.redraws + 1 < DESIGN_REDRAWS;) {
                d.redraws++;
                draw_design(&d, ntr, ntr_moving, start, phase, noise);
                lim = detect_limit(&d, apply_term, kt, S_PROBE);
            }
            k = size > 0 ? size : uni(3, 10);
            if (k * lim > TERM_MAXNORM && lim > 0) k = TERM_MAXNORM / lim;
            knl = planted_limits(&d, apply_term, kt, k * lim);
            if (knl >= 3 || d.redraws_nl + 1 >= NONLINEAR_REDRAWS) break;
            d.redraws_nl++;
            draw_design(&d, ntr, ntr_moving, start, phase, noise);
            lim = detect_limit(&d, apply_term, kt, S_PROBE);
        }
        apply_term(&f, kt, k * lim);
        d.size_k[0] = k;
        add_line(lines, sizeof lines, "term = %s:%s\nterm.coef = %.9g\nterm.times_limit = %.3f\nterm.times_limit_planted = %.3f\n",
                 EQNAME[TERMS[kt[0]].eq], TERMS[kt[0]].name, f.term_coef, k, knl);
    } else if (kind == T_UNLISTED) {
        double lim, k, knl;
        for (;; d.redraws_nl++) {
            if (d.redraws_nl > 0) draw_design(&d, ntr, ntr_moving, start, phase, noise);
            lim = detect_limit(&d, apply_k15, NULL, S_PROBE);
            k = size > 0 ? size : uni(3, 10);
            knl = planted_limits(&d, apply_k15, NULL, k * lim);
            if (knl >= 3 || d.redraws_nl + 1 >= NONLINEAR_REDRAWS) break;
        }
        apply_k15(&f, NULL, k * lim);
        add_line(lines, sizeof lines, "law = surge force -k u |u|^1.5\nk15 = %.9g\nk15.times_limit = %.3f\n"
                 "k15.times_limit_planted = %.3f\n", f.k15, k, knl);
    }
    write_campaign(out, &d, &f, seed, index, start_col, lines);
    return 0;
}

// --- steady orbit (the check against tailbeat sim / steady) --------------------------------

static int cmd_steady(int argc, char **argv)
{
    double b = 20, a = 15, fz = 0.9;
    for (int i = 0; i + 1 < argc; i += 2) {
        if (strcmp(argv[i], "--bias-deg") == 0) b = atof(argv[i + 1]);
        else if (strcmp(argv[i], "--amp-deg") == 0) a = atof(argv[i + 1]);
        else if (strcmp(argv[i], "--freq-hz") == 0) fz = atof(argv[i + 1]);
        else die("steady: unknown option %s", argv[i]);
    }
    trial_t tr = {b * M_PI / 180, a * M_PI / 180, fz, 0, false, 0, 0, 0.1, 0, 0, 0, 0};
    model_t m = base_model(&tr, fx_none());
    double y[NS] = {0}, T = 300, t = 0;
    rk4(&m, 0, 200, y, 1e-3);
    t = 200;
    // Over the last 100 s: the centre and radius of the orbit by an algebraic
    // circle fit of the positions, the period from the heading's turn rate.
    double psi_a = y[2], ta = t, Sx = 0, Sy = 0, Sxx = 0, Syy = 0, Sxy = 0, Sxz = 0, Syz = 0, Sz = 0;
    int n = 0;
    double step = 0.05;
    while (t < T - 1e-9) {
        rk4(&m, t, t + step, y, 1e-3);
        t += step;
        double X = y[0], Y = y[1], Z = X * X + Y * Y;
        Sx += X; Sy += Y; Sxx += X * X; Syy += Y * Y; Sxy += X * Y; Sxz += X * Z; Syz += Y * Z; Sz += Z;
        n++;
    }
    // Least squares of Z = 2 cx X + 2 cy Y + k.
    double M[3][4] = {{Sxx, Sxy, Sx, Sxz}, {Sxy, Syy, Sy, Syz}, {Sx, Sy, (double)n, Sz}};
    for (int c = 0; c < 3; c++)
        for (int i = c + 1; i < 3; i++) {
            double q = M[i][c] / M[c][c];
            for (int j = c; j < 4; j++) M[i][j] -= q * M[c][j];
        }
    double s[3];
    for (int i = 2; i >= 0; i--) {
        double v = M[i][3];
        for (int j = i + 1; j < 3; j++) v -= M[i][j] * s[j];
        s[i] = v / M[i][i];
    }
    double cx = s[0] / 2, cy = s[1] / 2, R = sqrt(s[2] + cx * cx + cy * cy);
    double turn = fabs(y[2] - psi_a), period = turn > 0 ? 2 * M_PI * (t - ta) / turn : INFINITY;
    printf("{\"bias_deg\": %g, \"amp_deg\": %g, \"freq_hz\": %g, \"radius_m\": %.6f, \"period_s\": %.5f}\n", b, a, fz,
           R, period);
    return 0;
}

// --- a trajectory (the check of the effects' conventions against tailbeat sim) ---------

static int cmd_traj(int argc, char **argv)
{
    trial_t tr = {20 * M_PI / 180, 15 * M_PI / 180, 0.9, 0, false, 0, 30, 1, 0, 0, 0, 0};
    fx_t f = fx_none();
    for (int i = 0; i + 1 < argc; i += 2) {
        const char *a = argv[i], *v = argv[i + 1];
        if (strcmp(a, "--bias-deg") == 0) tr.bias = atof(v) * M_PI / 180;
        else if (strcmp(a, "--amp-deg") == 0) tr.amp = atof(v) * M_PI / 180;
        else if (strcmp(a, "--freq-hz") == 0) tr.freq = atof(v);
        else if (strcmp(a, "--phase-deg") == 0) tr.phase = atof(v) * M_PI / 180;
        else if (strcmp(a, "--t-end") == 0) tr.dur = atof(v);
        else if (strcmp(a, "--current") == 0) sscanf(v, "%lf,%lf", &f.cur[0], &f.cur[1]);
        else if (strcmp(a, "--servo-tau") == 0) f.tau = atof(v);
        else if (strcmp(a, "--bias-offset-deg") == 0) f.delta = atof(v) * M_PI / 180;
        else if (strcmp(a, "--aoa-drag") == 0) sscanf(v, "%lf,%lf", &f.cd1, &f.kd1);
        else if (strcmp(a, "--linear-drag") == 0) f.blin = atof(v);
        else if (strcmp(a, "--tail-flex") == 0) sscanf(v, "%lf,%lf", &f.gain, &f.lag);
        else if (strcmp(a, "--timebase") == 0) f.scale = atof(v);
        else if (strcmp(a, "--servo-from-command") == 0) servo_from_command = atoi(v) != 0;
        else if (strcmp(a, "--term") == 0) {
            char nm[64];
            double c;
            const char *eq = strchr(v, '=');
            if (!eq || (size_t)(eq - v) >= sizeof nm) die("traj: --term EQ:TERM=COEF");
            memcpy(nm, v, (size_t)(eq - v));
            nm[eq - v] = 0;
            c = atof(eq + 1);
            f.term = -1;
            for (int k = 0; k < (int)(sizeof TERMS / sizeof TERMS[0]); k++) {
                char full[64];
                snprintf(full, sizeof full, "%s:%s", EQNAME[TERMS[k].eq], TERMS[k].name);
                if (strcmp(full, nm) == 0) f.term = k;
            }
            if (f.term < 0) die("traj: term %s is not one the scorecard plants", nm);
            f.term_coef = c;
        } else die("traj: unknown option %s", a);
    }
    model_t m = base_model(&tr, f);
    int n = nsamples(&tr);
    double *xy = xcalloc((size_t)(2 * n), sizeof(double));
    simulate(&m, NULL, 1e-3, xy);
    printf("t,x,y\n");
    for (int k = 0; k < n; k++) printf("%.4f,%.6f,%.6f\n", sample_t(&tr, k), xy[2 * k], xy[2 * k + 1]);
    free(xy);
    return 0;
}

// --- a small JSON reader (for discover's result) -------------------------------------------

typedef enum { J_NULL, J_BOOL, J_NUM, J_STR, J_ARR, J_OBJ } jtype;
typedef struct jval {
    jtype t;
    double num;
    char *str;
    int n;
    char **keys;
    struct jval **items;
} jval;

static const char *jp;
static void jws(void) { while (*jp == ' ' || *jp == '\n' || *jp == '\t' || *jp == '\r') jp++; }
static jval *jparse(void);
static char *jstring(void)
{
    if (*jp != '"') return NULL;
    jp++;
    size_t cap = 64, l = 0;
    char *s = xcalloc(cap, 1);
    while (*jp && *jp != '"') {
        char c = *jp++;
        if (c == '\\' && *jp) {
            c = *jp++;
            if (c == 'n') c = '\n';
            else if (c == 't') c = '\t';
            else if (c == 'u') { jp += 4 <= (int)strlen(jp) ? 4 : 0; c = '?'; }
        }
        if (l + 2 >= cap) { cap *= 2; s = realloc(s, cap); if (!s) die("out of memory"); }
        s[l++] = c;
    }
    if (*jp == '"') jp++;
    s[l] = 0;
    return s;
}
static jval *jnew(jtype t)
{
    jval *v = xcalloc(1, sizeof *v);
    v->t = t;
    return v;
}
static void jpush(jval *v, char *key, jval *item)
{
    v->keys = realloc(v->keys, (size_t)(v->n + 1) * sizeof *v->keys);
    v->items = realloc(v->items, (size_t)(v->n + 1) * sizeof *v->items);
    if (!v->keys || !v->items) die("out of memory");
    v->keys[v->n] = key;
    v->items[v->n++] = item;
}
static jval *jparse(void)
{
    jws();
    if (*jp == '{' || *jp == '[') {
        bool obj = *jp == '{';
        char close = obj ? '}' : ']';
        jval *v = jnew(obj ? J_OBJ : J_ARR);
        jp++;
        jws();
        while (*jp && *jp != close) {
            char *k = NULL;
            if (obj) {
                k = jstring();
                if (!k) return NULL;
                jws();
                if (*jp != ':') return NULL;
                jp++;
            }
            jval *it = jparse();
            if (!it) return NULL;
            jpush(v, k, it);
            jws();
            if (*jp == ',') { jp++; jws(); }
        }
        if (*jp != close) return NULL;
        jp++;
        return v;
    }
    if (*jp == '"') { jval *v = jnew(J_STR); v->str = jstring(); return v; }
    if (strncmp(jp, "null", 4) == 0) { jp += 4; return jnew(J_NULL); }
    if (strncmp(jp, "true", 4) == 0) { jp += 4; jval *v = jnew(J_BOOL); v->num = 1; return v; }
    if (strncmp(jp, "false", 5) == 0) { jp += 5; return jnew(J_BOOL); }
    char *e;
    double x = strtod(jp, &e);
    if (e == jp) return NULL;
    jp = e;
    jval *v = jnew(J_NUM);
    v->num = x;
    return v;
}
static jval *jget(const jval *o, const char *k)
{
    if (!o || o->t != J_OBJ) return NULL;
    for (int i = 0; i < o->n; i++)
        if (strcmp(o->keys[i], k) == 0) return o->items[i];
    return NULL;
}
static const char *jstr(const jval *o, const char *k)
{
    const jval *v = jget(o, k);
    return v && v->t == J_STR ? v->str : "";
}

static char *slurp(const char *path)
{
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    char *s = xcalloc((size_t)n + 1, 1);
    if (fread(s, 1, (size_t)n, f) != (size_t)n) { fclose(f); free(s); return NULL; }
    fclose(f);
    return s;
}

// truth.ini value of key (first match), or NULL.
static const char *ini_get(const char *txt, const char *key, char *buf, size_t cap)
{
    size_t kl = strlen(key);
    for (const char *p = txt; p && *p;) {
        const char *e = strchr(p, '\n');
        size_t l = e ? (size_t)(e - p) : strlen(p);
        if (l > kl && strncmp(p, key, kl) == 0) {
            const char *q = p + kl;
            while (*q == ' ') q++;
            if (*q == '=') {
                q++;
                while (*q == ' ') q++;
                size_t vl = (size_t)(p + l - q);
                if (vl >= cap) vl = cap - 1;
                memcpy(buf, q, vl);
                buf[vl] = 0;
                return buf;
            }
        }
        p = e ? e + 1 : NULL;
    }
    return NULL;
}

// --- scoring --------------------------------------------------------------------------------

typedef struct {
    bool ok;           // the result could be read
    const char *kind;
    bool is_none, found, false_alarm, spurious;
    int npar, npar_ok;
    int fits, fits_converged; // the answer's fits (result.json convergence)
    double elapsed, cpu;
    char truth[160], got[320], pars[320];
} score_t;

static bool step_is(const jval *s, const char *effect, const char *term)
{
    const char *k = jstr(s, "kind");
    if (effect) {
        if (strcmp(k, "effect") == 0 && strcmp(jstr(s, "effect"), effect) == 0) return true;
        // formats.md: linear_drag is the library's surge:u
        return strcmp(effect, "linear_drag") == 0 && strcmp(k, "term") == 0 && strcmp(jstr(s, "equation"), "surge") == 0 &&
               strcmp(jstr(s, "term"), "u") == 0;
    }
    if (term) {
        char nm[160];
        snprintf(nm, sizeof nm, "%s:%s", jstr(s, "equation"), jstr(s, "term"));
        return strcmp(k, "term") == 0 && strcmp(nm, term) == 0;
    }
    return false;
}

static void score_param(score_t *r, const jval *step, const char *pname, const char *jname, double truth)
{
    const jval *p = jget(jget(step, "params"), jname), *se = jget(jget(step, "params_se"), jname);
    char b[96];
    if (p && p->t == J_NUM && p->num == 0 && se && se->t == J_NULL) { // held by the step at its off value (formats.md)
        snprintf(b, sizeof b, " %s held at %.4g", pname, p->num);
        strncat(r->pars, b, sizeof r->pars - strlen(r->pars) - 1);
        return;
    }
    r->npar++;
    if (p && p->t == J_NUM && se && se->t == J_NUM && se->num > 0) {
        double z = (p->num - truth) / se->num;
        bool ok = fabs(z) <= 3;
        r->npar_ok += ok;
        snprintf(b, sizeof b, " %s %.4g/%.4g(z %.1f)", pname, p->num, truth, z);
    } else snprintf(b, sizeof b, " %s no SE", pname);
    strncat(r->pars, b, sizeof r->pars - strlen(r->pars) - 1);
}

static score_t score_dir(const char *dir)
{
    score_t r;
    memset(&r, 0, sizeof r);
    char path[4096], b1[256], b2[256];
    snprintf(path, sizeof path, "%s/truth.ini", dir);
    char *ti = slurp(path);
    snprintf(path, sizeof path, "%s/result.json", dir);
    char *js = slurp(path);
    snprintf(path, sizeof path, "%s/elapsed_s", dir);
    char *el = slurp(path);
    r.elapsed = el ? atof(el) : NAN;
    free(el);
    snprintf(path, sizeof path, "%s/cpu_s", dir);
    el = slurp(path);
    r.cpu = el ? atof(el) : NAN;
    free(el);
    if (!ti) { snprintf(r.truth, sizeof r.truth, "no truth.ini"); return r; }
    const char *kind = ini_get(ti, "kind", b1, sizeof b1);
    static char kinds[8][16];
    static int kk;
    char *ks = kinds[kk++ % 8];
    snprintf(ks, 16, "%s", kind ? kind : "?");
    r.kind = ks;
    r.is_none = strcmp(ks, "none") == 0;
    jval *root = NULL;
    if (js) { jp = js; root = jparse(); }
    const jval *ext = jget(root, "extension");
    if (!root || !ext || ext->t != J_ARR) {
        snprintf(r.got, sizeof r.got, "no result");
        const char *e1 = ini_get(ti, "effect1", b1, sizeof b1);
        snprintf(r.truth, sizeof r.truth, "%.150s", e1 ? e1 : ini_get(ti, "term", b2, sizeof b2) ? b2 : ks);
        if (e1 && ini_get(ti, "effect2", b2, sizeof b2)) {
            strncat(r.truth, "+", sizeof r.truth - strlen(r.truth) - 1);
            strncat(r.truth, b2, sizeof r.truth - strlen(r.truth) - 1);
        }
        free(ti);
        free(js);
        return r;
    }
    r.ok = true;
    const jval *conv = jget(root, "convergence"), *cf = jget(conv, "fits"), *cc = jget(conv, "converged");
    if (cf && cf->t == J_NUM && cc && cc->t == J_NUM) {
        r.fits = (int)cf->num;
        r.fits_converged = (int)cc->num;
    }
    for (int i = 0; i < ext->n; i++) {
        const jval *s = ext->items[i];
        char b[128];
        if (strcmp(jstr(s, "kind"), "term") == 0) snprintf(b, sizeof b, "%s%s:%s", i ? "+" : "", jstr(s, "equation"), jstr(s, "term"));
        else if (strcmp(jstr(s, "kind"), "law") == 0) snprintf(b, sizeof b, "%s%s~%s", i ? "+" : "", jstr(s, "coefficient"), jstr(s, "factor"));
        else snprintf(b, sizeof b, "%s%s", i ? "+" : "", jstr(s, "effect"));
        strncat(r.got, b, sizeof r.got - strlen(r.got) - 1);
    }
    if (!ext->n) snprintf(r.got, sizeof r.got, "none");
    bool *used = xcalloc((size_t)ext->n + 1, sizeof(bool));
    if (r.is_none) {
        r.found = ext->n == 0;
        r.false_alarm = ext->n > 0;
        snprintf(r.truth, sizeof r.truth, "none");
    } else if (strcmp(ks, "effect") == 0 || strcmp(ks, "two") == 0) {
        r.found = true;
        r.truth[0] = 0;
        for (int j = 1; j <= 2; j++) {
            char key[64];
            snprintf(key, sizeof key, "effect%d", j);
            const char *e = ini_get(ti, key, b2, sizeof b2);
            if (!e) break;
            char en[64];
            snprintf(en, sizeof en, "%s", e);
            strncat(r.truth, j > 1 ? "+" : "", sizeof r.truth - strlen(r.truth) - 1);
            strncat(r.truth, en, sizeof r.truth - strlen(r.truth) - 1);
            int at = -1;
            for (int i = 0; i < ext->n && at < 0; i++)
                if (!used[i] && step_is(ext->items[i], en, NULL)) at = i;
            if (at < 0) { r.found = false; continue; }
            used[at] = true;
            int ei = -1;
            for (int q = 0; q < E_NEFF; q++)
                if (strcmp(ENAME[q], en) == 0) ei = q;
            bool as_term = strcmp(jstr(ext->items[at], "kind"), "term") == 0;
            for (int q = 0; ei >= 0 && q < ENP[ei]; q++) {
                snprintf(key, sizeof key, "effect%d.%s", j, EPNAME[ei][q]);
                const char *tv = ini_get(ti, key, b1, sizeof b1);
                if (!tv) continue;
                // surge:u's coefficient is -b
                if (as_term) score_param(&r, ext->items[at], "b", "coef", -atof(tv));
                else score_param(&r, ext->items[at], EPNAME[ei][q], EPNAME[ei][q], atof(tv));
            }
        }
    } else if (strcmp(ks, "term") == 0) {
        const char *tm = ini_get(ti, "term", b2, sizeof b2);
        char tn[128];
        snprintf(tn, sizeof tn, "%s", tm ? tm : "?");
        snprintf(r.truth, sizeof r.truth, "%s", tn);
        int at = -1;
        for (int i = 0; i < ext->n && at < 0; i++)
            if (step_is(ext->items[i], NULL, tn)) at = i;
        r.found = at >= 0;
        if (at >= 0) {
            used[at] = true;
            const char *cv = ini_get(ti, "term.coef", b1, sizeof b1);
            if (cv) score_param(&r, ext->items[at], "coef", "coef", atof(cv));
        }
    } else { // unlisted: surge terms and drag laws describe it; a listed effect does not
        snprintf(r.truth, sizeof r.truth, "u|u|^1.5 drag");
        bool named = false;
        int fitting = 0;
        for (int i = 0; i < ext->n; i++) {
            const jval *s = ext->items[i];
            const char *k = jstr(s, "kind");
            bool fits = (strcmp(k, "term") == 0 && strcmp(jstr(s, "equation"), "surge") == 0) ||
                        (strcmp(k, "law") == 0 && strcmp(jstr(s, "coefficient"), "cd") == 0);
            if (strcmp(k, "effect") == 0) named = true; // even linear_drag: the truth is not on the list
            if (fits) { used[i] = true; fitting++; }
        }
        r.found = fitting > 0 && !named;
    }
    for (int i = 0; i < ext->n; i++)
        if (!used[i]) r.spurious = true;
    free(used);
    free(ti);
    free(js);
    return r;
}

static int cmd_score(int argc, char **argv, bool table)
{
    int n = 0, nok = 0, causes = 0, causes_found = 0, nones = 0, fa = 0, spur = 0, np = 0, npok = 0, nf = 0, nfc = 0;
    double tsum = 0, tmax = 0, csum = 0, cmax = 0;
    int nt = 0, nc = 0;
    if (!table) printf("%-8s %-7s %-24s %-34s %-5s %6s %6s  %s\n", "campaign", "kind", "truth", "found", "ok", "wall_s", "cpu_s", "params (fit/true, z)");
    for (int i = 0; i < argc; i++) {
        score_t r = score_dir(argv[i]);
        n++;
        nok += r.ok;
        if (r.is_none) { nones++; fa += r.false_alarm; }
        else { causes++; causes_found += r.ok && r.found; }
        spur += r.spurious || (r.is_none && r.false_alarm);
        np += r.npar;
        npok += r.npar_ok;
        nf += r.fits;
        nfc += r.fits_converged;
        if (isfinite(r.elapsed)) { tsum += r.elapsed; nt++; if (r.elapsed > tmax) tmax = r.elapsed; }
        if (isfinite(r.cpu)) { csum += r.cpu; nc++; if (r.cpu > cmax) cmax = r.cpu; }
        if (!table) {
            const char *nm = strrchr(argv[i], '/');
            printf("%-8s %-7s %-24s %-34s %-5s %6.0f %6.0f %s\n", nm ? nm + 1 : argv[i], r.kind ? r.kind : "?", r.truth, r.got,
                   !r.ok ? "ERR" : r.is_none ? (r.false_alarm ? "FA" : "yes") : r.found ? (r.spurious ? "yes+" : "yes") : "NO",
                   r.elapsed, r.cpu, r.pars);
        }
    }
    if (table) {
        printf("| measure | result | target |\n|---|---|---|\n");
        printf("| campaigns (results read) | %d (%d) | >= 40 |\n", n, nok);
        printf("| causes found | %d / %d (%.0f %%) | >= 95 %% |\n", causes_found, causes, causes ? 100.0 * causes_found / causes : 0);
        printf("| false alarms on `none` | %d / %d | 0 |\n", fa, nones);
        printf("| campaigns with a spurious extra step | %d / %d (%.0f %%) | <= 5 %% |\n", spur, n, n ? 100.0 * spur / n : 0);
        printf("| parameters within 3 SE | %d / %d (%.0f %%) | >= 90 %% |\n", npok, np, np ? 100.0 * npok / np : 0);
        printf("| fits converged (by their convergence test) | %d / %d (%.0f %%) | >= 95 %% |\n", nfc, nf, nf ? 100.0 * nfc / nf : 0);
        printf("| CPU time per campaign (mean, max) | %.0f s, %.0f s | 40 campaigns <= 30 min on 2 cores (<= 90 s) |\n",
               nc ? csum / nc : NAN, cmax);
        printf("| wall time per campaign (mean, max; machine shared) | %.0f s, %.0f s | |\n", nt ? tsum / nt : NAN, tmax);
    }
    return 0;
}

int main(int argc, char **argv)
{
    if (argc < 2) {
        fprintf(stderr, "usage: scorecard_gen gen|steady|score|table ...\n");
        return 2;
    }
    if (strcmp(argv[1], "gen") == 0) return cmd_gen(argc - 2, argv + 2);
    if (strcmp(argv[1], "traj") == 0) return cmd_traj(argc - 2, argv + 2);
    if (strcmp(argv[1], "steady") == 0) return cmd_steady(argc - 2, argv + 2);
    if (strcmp(argv[1], "score") == 0) return cmd_score(argc - 2, argv + 2, false);
    if (strcmp(argv[1], "table") == 0) return cmd_score(argc - 2, argv + 2, true);
    fprintf(stderr, "scorecard_gen: unknown command %s\n", argv[1]);
    return 2;
}
