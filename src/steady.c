// Periodic steady state by Newton shooting on the body-frame state.
//
// In steady turning the body-frame state z = (u, v, r) is periodic with the
// tail-beat period T (with the servo lag, see tb_steady_solve): z = P(z), where P integrates one cycle. We solve
// F(z) = P(z) - z = 0 by quasi-Newton shooting: a finite-difference Jacobian
// once, then Broyden's rank-one updates (one cycle per iteration), first with
// loose integrator tolerances to get near the orbit cheaply, then with the
// requested tolerances to polish. The shooting starts from the orbit of the
// cycle-averaged model, found without integrating and usually close enough
// for the loose phase to end after the Jacobian. The body's pose then changes
// by the same rigid motion (rotation dpsi, displacement d) every cycle, which
// is a rotation about a fixed centre: radius and turning period follow exactly.
#include "tailbeat/steady.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "tailbeat/sim.h"

enum { NZ_MAX = 3, NSAMP_MAX = 4096, NPH = 16 /* phases of the averaged model */ };

tb_steady_opts tb_steady_opts_default(void)
{
    tb_steady_opts o = {.rtol = 1e-8, .atol = 1e-10, .newton_tol = 1e-9, .max_iter = 40, .warmup_cycles = 1, .samples = 128};
    return o;
}

// Solves the small dense system J x = b (n <= 4) by Gaussian elimination with
// partial pivoting; J and b are not modified. Returns 1 when singular.
static int solve_dense(int n, const double Jin[NZ_MAX][NZ_MAX], const double bin[NZ_MAX], double x[NZ_MAX])
{
    double J[NZ_MAX][NZ_MAX], b[NZ_MAX];
    memcpy(J, Jin, sizeof J);
    memcpy(b, bin, sizeof b);
    for (int k = 0; k < n; k++) {
        int p = k;
        for (int i = k + 1; i < n; i++) if (fabs(J[i][k]) > fabs(J[p][k])) p = i;
        if (!(fabs(J[p][k]) > 1e-300)) return 1;
        if (p != k) {
            for (int j = 0; j < n; j++) { double t = J[k][j]; J[k][j] = J[p][j]; J[p][j] = t; }
            double t = b[k]; b[k] = b[p]; b[p] = t;
        }
        for (int i = k + 1; i < n; i++) {
            double f = J[i][k] / J[k][k];
            for (int j = k; j < n; j++) J[i][j] -= f * J[k][j];
            b[i] -= f * b[k];
        }
    }
    for (int i = n - 1; i >= 0; i--) {
        double s = b[i];
        for (int j = i + 1; j < n; j++) s -= J[i][j] * x[j];
        x[i] = s / J[i][i];
    }
    return 0;
}

typedef struct shooter {
    tb_integrator *it;
    const tb_model *m;
    double T;
    int nz;
    double scale[NZ_MAX];   // residual scales
    int ns;                 // samples per cycle when sampling
    double *ts, *ys;        // sample buffers (thread-local storage)
    long cycles;
} shooter;

// F = P(z) - z; *res its scaled RMS norm; yend the full end state. With
// `sample` the cycle's states are stored in sh->ys.
static tb_status residual(shooter *sh, const double *z, double *F, double *res, double *yend, int sample)
{
    double y[TB_NSTATE_MAX] = {0};
    memcpy(y + 3, z, (size_t)sh->nz * sizeof(double));
    sh->cycles++;
    tb_status st = tb_integrator_run(sh->it, 0, y, sh->T, yend, sample ? sh->ns : 0, sh->ts, sh->ys);
    if (st) return st;
    double s = 0;
    for (int i = 0; i < sh->nz; i++) {
        F[i] = yend[3 + i] - z[i];
        double q = F[i] / sh->scale[i];
        s += q * q;
    }
    *res = sqrt(s / sh->nz);
    return isfinite(*res) ? TB_OK : tb_fail(TB_ERR_SOLVER, "steady: the state diverged during shooting");
}

// Forward-difference Jacobian of F at z (F0 = F(z) given). The step is well
// above the integration error (rtol) so that the difference is not noise.
static tb_status jacobian(shooter *sh, const double *z, const double *F0, double J[NZ_MAX][NZ_MAX], double rtol)
{
    for (int j = 0; j < sh->nz; j++) {
        double zp[NZ_MAX], Fp[NZ_MAX], yend[TB_NSTATE_MAX], r;
        memcpy(zp, z, sizeof zp);
        double h = fmax(1e-7, 0.3 * sqrt(rtol)) * sh->scale[j];
        zp[j] += h;
        tb_status st = residual(sh, zp, Fp, &r, yend, 0);
        if (st) return st;
        for (int i = 0; i < sh->nz; i++) J[i][j] = (Fp[i] - F0[i]) / h;
    }
    return TB_OK;
}

// Quasi-Newton iterations until the scaled residual is below tol. On entry
// F, res hold F(z); J a Jacobian estimate, refreshed by finite differences when
// a step fails to reduce the residual. `fresh`: J is a finite-difference
// Jacobian at the current z (a failed step then backtracks instead of
// recomputing the same Jacobian).
static tb_status iterate(shooter *sh, double *z, double *F, double *res, double J[NZ_MAX][NZ_MAX], double tol,
                         double rtol, int sample, int max_iter, int *iters, double *yend, int fresh)
{
    const int nz = sh->nz;
    while (*res >= tol) {
        if (*iters >= max_iter)
            return tb_fail(TB_ERR_SOLVER, "steady: Newton shooting did not converge in %d iterations (residual %.3g)",
                           *iters, *res);
        (*iters)++;
        double b[NZ_MAX], dz[NZ_MAX];
        for (int i = 0; i < nz; i++) b[i] = -F[i];
        if (solve_dense(nz, J, b, dz)) return tb_fail(TB_ERR_SOLVER, "steady: singular shooting Jacobian");
        double lam = 1, zt[NZ_MAX], Ft[NZ_MAX], rt = INFINITY, yt[TB_NSTATE_MAX];
        for (int h = 0; h < 8; h++, lam *= 0.5) {
            for (int i = 0; i < nz; i++) zt[i] = z[i] + lam * dz[i];
            tb_status st = residual(sh, zt, Ft, &rt, yt, sample);
            if (st) return st;
            if (rt < *res) break;
            if (!fresh) break; // a Broyden Jacobian may be poor: refresh it first
        }
        if (!(rt < *res)) {
            if (fresh && *res < 10 * tol) {
                // Within a decade of the tolerance the integration's own
                // error (rtol) is what is left: no step can reduce it, and
                // the orbit is as good as the integration resolves. The
                // trials overwrote the samples: take them again from z.
                return residual(sh, z, F, res, yend, sample);
            }
            if (fresh) return tb_fail(TB_ERR_SOLVER, "steady: Newton shooting stalled at residual %.3g", *res);
            tb_status st = jacobian(sh, z, F, J, rtol);
            if (st) return st;
            fresh = 1;
            continue;
        }
        if (rt > 0.5 * *res) {
            // Slow progress: Broyden has drifted from the true Jacobian; take a
            // fresh finite-difference one at the new point.
            tb_status st = jacobian(sh, zt, Ft, J, rtol);
            if (st) return st;
            memcpy(z, zt, sizeof zt);
            memcpy(F, Ft, sizeof Ft);
            memcpy(yend, yt, sizeof yt);
            *res = rt;
            fresh = 1;
            continue;
        }
        // Broyden's update J += ((Ft - F) - J s) s' / (s' s), with s = zt - z.
        double s[NZ_MAX], ss = 0;
        for (int i = 0; i < nz; i++) { s[i] = zt[i] - z[i]; ss += s[i] * s[i]; }
        if (ss > 0)
            for (int i = 0; i < nz; i++) {
                double Js = 0;
                for (int j = 0; j < nz; j++) Js += J[i][j] * s[j];
                double d = (Ft[i] - F[i] - Js) / ss;
                for (int j = 0; j < nz; j++) J[i][j] += d * s[j];
            }
        fresh = 0;
        memcpy(z, zt, sizeof zt);
        memcpy(F, Ft, sizeof Ft);
        memcpy(yend, yt, sizeof yt);
        *res = rt;
    }
    return TB_OK;
}

// Cycle-averaged model. Write the periodic body state as z(t) = zbar +
// zeta(t), zeta of zero mean, at the phases t_k = k T / NPH. Its mean
// accelerations G = mean_k f(t_k, zbar + zeta_k) vanish, and zeta is the
// integral of the zero-mean part of f. Alternating the two (zbar by Newton on
// G with zeta fixed, then zeta from f) converges to a spectral collocation of
// the orbit, accurate enough to start the shooting close to it (scaled
// residual 1e-6 to 1e-5 instead of ~3e-2 after a cycle from rest), for the
// cost of about two cycles in right-hand side evaluations.

// G for zbar, zeta (the tail on its periodic response). With znew, also the
// oscillation these accelerations drive: their zero-mean part integrated
// term by term in its discrete Fourier series.
static int averaged(const shooter *sh, const double zbar[3], const double zeta[NPH][3], double G[3],
                    double znew[NPH][3])
{
    const tb_model *m = sh->m;
    double y[TB_NSTATE_MAX] = {0}, yd[TB_NSTATE_MAX], g[NPH][3];
    G[0] = G[1] = G[2] = 0;
    for (int k = 0; k < NPH; k++) {
        double t = sh->T * k / NPH;
        for (int i = 0; i < 3; i++) y[3 + i] = zbar[i] + zeta[k][i];
        if (tb_model_rhs(m, t, y, yd, NULL)) return 1;
        for (int i = 0; i < 3; i++) {
            g[k][i] = yd[3 + i];
            G[i] += yd[3 + i] / NPH;
        }
    }
    if (!znew) return 0;
    double cs[NPH], sn[NPH], w = 2 * M_PI / sh->T;
    for (int j = 0; j < NPH; j++) {
        cs[j] = cos(2 * M_PI * j / NPH);
        sn[j] = sin(2 * M_PI * j / NPH);
    }
    memset(znew, 0, sizeof(double[NPH][3]));
    for (int n = 1; n < NPH / 2; n++) // the Nyquist term has no well-defined integral
        for (int i = 0; i < 3; i++) {
            // c = sum_k g_k e^(-i n 2 pi k / NPH) / NPH; zeta_k += 2 Re(c / (i n w) e^(i n 2 pi k / NPH)).
            double re = 0, im = 0;
            for (int k = 0; k < NPH; k++) {
                re += g[k][i] * cs[n * k % NPH];
                im -= g[k][i] * sn[n * k % NPH];
            }
            double ar = im / (NPH * n * w), ai = -re / (NPH * n * w);
            for (int k = 0; k < NPH; k++) znew[k][i] += 2 * (ar * cs[n * k % NPH] - ai * sn[n * k % NPH]);
        }
    return 0;
}

// |G| in the residual's units (the velocity change over a cycle, scaled).
static double averaged_norm(const shooter *sh, const double G[3])
{
    double s = 0;
    for (int i = 0; i < 3; i++) {
        double q = G[i] * sh->T / sh->scale[i];
        s += q * q;
    }
    return sqrt(s / 3);
}

// Solves G(zbar) = 0 with zeta fixed by pseudo-transient continuation:
// implicit Euler steps of zbar' = G(zbar) whose size dt grows as G falls, so
// it ends as Newton's method. Plain Newton from rest fails: the drag has no
// slope there. Returns 1 on failure.
static int averaged_solve(const shooter *sh, double zbar[3], const double zeta[NPH][3], double dt)
{
    double G[3];
    if (averaged(sh, zbar, zeta, G, NULL)) return 1;
    double gn = averaged_norm(sh, G);
    for (int it = 0; it < 60; it++) {
        if (gn < 1e-8) return 0;
        double J[NZ_MAX][NZ_MAX]; // -dG/dzbar
        for (int j = 0; j < 3; j++) {
            double zp[3] = {zbar[0], zbar[1], zbar[2]}, Gp[3], h = 1e-7 * sh->scale[j];
            zp[j] += h;
            if (averaged(sh, zp, zeta, Gp, NULL)) return 1;
            for (int i = 0; i < 3; i++) J[i][j] = -(Gp[i] - G[i]) / h;
        }
        for (;;) {
            double A[NZ_MAX][NZ_MAX], b[NZ_MAX], dz[NZ_MAX], zt[3], Gt[3];
            memcpy(A, J, sizeof A);
            for (int i = 0; i < 3; i++) {
                A[i][i] += 1 / dt;
                b[i] = G[i];
            }
            if (solve_dense(3, A, b, dz)) return 1;
            for (int i = 0; i < 3; i++) zt[i] = zbar[i] + dz[i];
            if (!averaged(sh, zt, zeta, Gt, NULL)) {
                double gt = averaged_norm(sh, Gt);
                if (gt < gn) {
                    dt *= fmax(2, fmin(10, gn / gt));
                    memcpy(zbar, zt, sizeof zt);
                    memcpy(G, Gt, sizeof Gt);
                    gn = gt;
                    break;
                }
            }
            if ((dt *= 0.25) < 1e-3 * sh->T) return 1;
        }
    }
    return 1;
}

// The state at t = 0 on the averaged model's orbit into z[0..2], starting
// from rest. Returns 1 when it does not converge (z is then unchanged).
static int averaged_start(const shooter *sh, double *z)
{
    double zeta[NPH][3] = {{0}}, G[3], zbar[3] = {0, 0, 0}, z0[3] = {0, 0, 0};
    for (int pass = 0; pass < 40; pass++) {
        // From rest the first solve needs small steps; later ones start close.
        if (averaged_solve(sh, zbar, zeta, pass ? 1e6 * sh->T : sh->T) || averaged(sh, zbar, zeta, G, zeta)) return 1;
        double d = 0;
        for (int i = 0; i < 3; i++) {
            double q = (zbar[i] + zeta[0][i] - z0[i]) / sh->scale[i];
            d += q * q;
            z0[i] = zbar[i] + zeta[0][i];
        }
        if (sqrt(d / 3) < 1e-6) {
            memcpy(z, z0, sizeof z0);
            return 0;
        }
    }
    return 1;
}

// With the servo lag, the periodic orbit is exactly that of the rigid-servo
// model driven by the servo's periodic response (a first-order lag on a
// sinusoid: gain 1/sqrt(1 + (w tau)^2), delay atan(w tau)). Solving that
// spares the integration the servo state, whose error the tail acceleration
// alpha'' = (cmd' - alpha') / tau amplifies by 1/tau^2 (at rtol 1e-8 the
// radius was only good to 1e-4).
static tb_status solve_servo(const tb_model *m, const tb_steady_opts *o, tb_steady *out)
{
    tb_model m6 = *m;
    const double wt = 2 * M_PI * m->pat.freq_hz * m->opts.fx.servo_tau_s;
    m6.nstate = 6;
    m6.opts.fx.servo_tau_s = 0;
    m6.opts.fx.flex_gain /= sqrt(1 + wt * wt);
    m6.opts.fx.flex_lag_rad += atan(wt);
    tb_status st = tb_steady_solve(&m6, o, out);
    if (st == TB_OK) out->state[6] = tb_model_tail_periodic(m, 0);
    return st;
}

// The shooter of the rigid-servo model: the shooting state is (u, v, r),
// sampled ns times a cycle, with its residual scales and integrator.
static tb_status shooter_init(shooter *sh, const tb_model *m, const tb_steady_opts *o, double *ts, double *ys, double *loose_rtol)
{
    *sh = (shooter){.m = m, .T = 1.0 / m->pat.freq_hz, .nz = 3, .ts = ts, .ys = ys};
    sh->ns = o->samples < 16 ? 16 : o->samples > NSAMP_MAX ? NSAMP_MAX : o->samples;
    for (int k = 0; k < sh->ns; k++) sh->ts[k] = sh->T * k / sh->ns;
    // Residual scales: body speeds ~ tail-tip speed, yaw rate ~ tail rate.
    // The 0.05 rad floor keeps amplitude 0 well defined; below it the scale
    // follows the amplitude, or a tiny pattern (speeds ~ amplitude) would
    // pass the tolerance while still accelerating from rest (0.001 deg gave
    // a 2.7 cm radius after one cycle instead of a near-straight path).
    const double a = m->pat.amp_rad, a_scale = a >= 0.05 ? a + 0.05 : a > 0 ? 2 * a : 0.05;
    const double wA = 2 * M_PI * m->pat.freq_hz * a_scale;
    sh->scale[0] = sh->scale[1] = wA * (m->L + m->c);
    sh->scale[2] = wA;
    *loose_rtol = fmax(o->rtol, 1e-6);
    return tb_integrator_create(m, *loose_rtol, *loose_rtol * 1e-2, &sh->it);
}

// Shooting to the periodic orbit: a start (the guess, the averaged model's
// orbit, or warm-up cycles from rest), Newton at loose tolerances, then at
// the requested ones. On return z is on the orbit and y its state after one
// cycle.
static tb_status converge(shooter *sh, const tb_steady_opts *o, double loose_rtol, double *z, double *y, double *res, int *iters)
{
    double F[NZ_MAX], J[NZ_MAX][NZ_MAX];
    tb_status st = TB_OK;
    *res = INFINITY;
    *iters = 0;
    if (o->has_guess) {
        for (int i = 0; i < sh->nz; i++)
            if (!isfinite(o->guess[i])) { st = tb_fail(TB_ERR_INPUT, "steady: initial guess is not finite"); break; }
        memcpy(z, o->guess, (size_t)sh->nz * sizeof(double));
    }
    // Start on the averaged model's orbit, or else warm up from rest: plain
    // cycles put the shooting near the orbit. Small amplitudes (below the
    // 0.05 rad floor of the scales) keep the warm-up: there the integrator's
    // absolute tolerance, not the Newton tolerance, limits what is resolved,
    // and Newton started close to the orbit settles on patterns that from
    // rest are rightly rejected (test steady_tiny_amplitude).
    const double a = sh->m->pat.amp_rad;
    const int averaged_ok = !o->has_guess && st == TB_OK && a >= 0.05 && averaged_start(sh, z) == 0;
    for (int k = 0; k < o->warmup_cycles && !o->has_guess && !averaged_ok && st == TB_OK; k++) {
        st = residual(sh, z, F, res, y, 0);
        memcpy(z, y + 3, (size_t)sh->nz * sizeof(double));
    }
    if (st == TB_OK) st = residual(sh, z, F, res, y, 0);
    if (st == TB_OK) st = jacobian(sh, z, F, J, loose_rtol);
    // Loose tolerances first, then the requested ones.
    if (st == TB_OK && loose_rtol > o->rtol)
        st = iterate(sh, z, F, res, J, fmax(1e-5, o->newton_tol), loose_rtol, 0, o->max_iter, iters, y, 1);
    if (st == TB_OK) st = tb_integrator_set_tolerances(sh->it, o->rtol, o->atol);
    if (st == TB_OK) st = residual(sh, z, F, res, y, 1);
    if (st == TB_OK) st = iterate(sh, z, F, res, J, o->newton_tol, o->rtol, 1, o->max_iter, iters, y, loose_rtol <= o->rtol);
    return st;
}

// The orbit's figures from the last accepted evaluation, which sampled the
// periodic cycle from z; y is the state after one cycle.
static void orbit_figures(const shooter *sh, const double *z, const double *y, tb_steady *out)
{
    const tb_model *m = sh->m;
    const int n = m->nstate, ns = sh->ns;
    const double *ys = sh->ys, T = sh->T;
    // The orbit is closed in the water's frame: take the current out of
    // the positions (a uniform current only carries the orbit along).
    const double cvx = m->opts.fx.current_vx_mps, cvy = m->opts.fx.current_vy_mps;
    double dpsi = y[2], dX = y[0] - cvx * T, dY = y[1] - cvy * T;
    out->dpsi_rad = dpsi;
    out->dx_m = dX;
    out->dy_m = dY;
    out->yaw_rate_radps = dpsi / T;
    out->straight = fabs(dpsi) < 1e-7;
    double sum_absb = 0, sum_b = 0, sum_V = 0, sum_psi = 0, sum_FX = 0, sum_FY = 0, sum_rad = 0;
    double cx = NAN, cy = NAN;
    if (!out->straight) {
        // Fixed point of p -> R(dpsi) p + d: c = (I - R)^-1 d.
        double c = cos(dpsi), s = sin(dpsi);
        double a11 = 1 - c, a12 = s, a21 = -s, a22 = 1 - c, det = a11 * a22 - a12 * a21;
        cx = (a22 * dX - a12 * dY) / det;
        cy = (-a21 * dX + a11 * dY) / det;
    }
    for (int k = 0; k < ns; k++) {
        const double *yk = ys + (size_t)k * n;
        double yd[TB_NSTATE_MAX];
        tb_forces f;
        tb_model_rhs(m, sh->ts[k], yk, yd, &f);
        sum_absb += fabs(f.beta);
        sum_b += f.beta;
        sum_V += sqrt(yk[3] * yk[3] + yk[4] * yk[4]);
        sum_psi += yk[2];
        double cp = cos(yk[2]), sp = sin(yk[2]);
        sum_FX += f.fhx * cp - f.fhy * sp;
        sum_FY += f.fhx * sp + f.fhy * cp;
        if (!out->straight) sum_rad += hypot(yk[0] - cvx * sh->ts[k] - cx, yk[1] - cvy * sh->ts[k] - cy);
    }
    // Periodic trapezoid rule over one cycle: plain means of the samples.
    out->beta0_rad = sum_absb / ns;            // (28)
    out->beta_mean_rad = sum_b / ns;
    out->speed_abs_mps = sum_V / ns;
    double psi0 = sum_psi / ns;
    out->thrust_n = (cos(psi0) * sum_FX + sin(psi0) * sum_FY) / ns; // (26)
    memcpy(out->state + 3, z, (size_t)sh->nz * sizeof(double));
    if (out->straight) {
        out->radius_m = out->radius_strobe_m = out->period_s = NAN;
        out->center_x_m = out->center_y_m = NAN;
        out->speed_mps = hypot(dX, dY) / T;
    } else {
        out->center_x_m = cx;
        out->center_y_m = cy;
        out->radius_strobe_m = hypot(cx, cy);
        out->radius_m = sum_rad / ns;
        out->period_s = 2 * M_PI * T / fabs(dpsi);
        out->speed_mps = out->radius_m * fabs(dpsi) / T;
    }
    out->cycles = sh->cycles;
    out->drift_vx_mps = cvx;
    out->drift_vy_mps = cvy;
    // Report in recorded time, as tb_simulate does (timebase effect).
    const double k = m->opts.fx.timebase_scale;
    out->period_s /= k;
    out->speed_mps *= k;
    out->speed_abs_mps *= k;
    out->yaw_rate_radps *= k;
}

tb_status tb_steady_solve(const tb_model *m, const tb_steady_opts *opts, tb_steady *out)
{
    static _Thread_local double ts_buf[NSAMP_MAX], ys_buf[NSAMP_MAX * TB_NSTATE_MAX];
    tb_steady_opts o = opts ? *opts : tb_steady_opts_default();
    memset(out, 0, sizeof *out);
    if (m->nstate == 7) return solve_servo(m, &o, out);
    shooter sh;
    double loose_rtol, z[NZ_MAX] = {0}, y[TB_NSTATE_MAX], res;
    int iters;
    tb_status st = shooter_init(&sh, m, &o, ts_buf, ys_buf, &loose_rtol);
    if (st) return st;
    st = converge(&sh, &o, loose_rtol, z, y, &res, &iters);
    if (st == TB_OK) {
        orbit_figures(&sh, z, y, out);
        out->iterations = iters;
        out->residual = res;
    } else {
        char pat[160];
        snprintf(pat, sizeof pat, "pattern bias %g deg, amplitude %g deg, %g Hz", m->pat.bias_rad * 180 / M_PI,
                 m->pat.amp_rad * 180 / M_PI, m->pat.freq_hz);
        tb_error_prefix(pat);
    }
    tb_integrator_destroy(sh.it);
    return st;
}
