// Periodic steady state by Newton shooting on the body-frame state.
//
// In steady turning the body-frame state z = (u, v, r[, alpha]) is periodic
// with the tail-beat period T: z = P(z), where P integrates one cycle. Newton
// solves P(z) - z = 0 with a finite-difference Jacobian. The body's pose then
// changes by the same rigid motion (rotation dpsi, displacement d) every
// cycle, which is a rotation about a fixed centre: radius and turning period
// follow exactly from (dpsi, d).
#include "tailbeat/steady.h"

#include <math.h>
#include <string.h>

#include "tailbeat/sim.h"

tb_steady_opts tb_steady_opts_default(void)
{
    tb_steady_opts o = {.rtol = 1e-10, .atol = 1e-12, .newton_tol = 1e-10, .max_iter = 30, .warmup_cycles = 2, .samples = 256};
    return o;
}

// Solves the small dense system J x = b (n <= 4) by Gaussian elimination with
// partial pivoting. Returns 1 when singular.
static int solve_dense(int n, double J[4][4], double b[4], double x[4])
{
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

// One cycle from body state z (pose at the origin): returns the end state.
static tb_status cycle(tb_integrator *it, const tb_model *m, double T, const double *z, double *yend)
{
    double y[TB_NSTATE_MAX] = {0};
    int nz = m->nstate - 3;
    memcpy(y + 3, z, (size_t)nz * sizeof(double));
    return tb_integrator_run(it, 0, y, T, yend, 0, NULL, NULL);
}

static double scaled_norm(int nz, const double *r, const double *scale)
{
    double s = 0;
    for (int i = 0; i < nz; i++) { double q = r[i] / scale[i]; s += q * q; }
    return sqrt(s / nz);
}

tb_status tb_steady_solve(const tb_model *m, const tb_steady_opts *opts, tb_steady *out)
{
    tb_steady_opts o = opts ? *opts : tb_steady_opts_default();
    memset(out, 0, sizeof *out);
    const double T = 1.0 / m->pat.freq_hz;
    const int nz = m->nstate - 3;
    tb_integrator *it = NULL;
    tb_status st = tb_integrator_create(m, o.rtol, o.atol, &it);
    if (st) return st;

    // Warm-up from rest: a few plain cycles put Newton near the orbit.
    double z[4] = {0}, y[TB_NSTATE_MAX];
    if (nz == 4) z[3] = m->alpha0_eff;
    for (int k = 0; k < o.warmup_cycles && st == TB_OK; k++) {
        st = cycle(it, m, T, z, y);
        memcpy(z, y + 3, (size_t)nz * sizeof(double));
    }
    // Residual scales: speeds ~ tail speed, yaw rate ~ tail rate.
    double vtail = 2 * M_PI * m->pat.freq_hz * (m->pat.amp_rad + 0.05) * (m->L + m->c);
    double scale[4] = {vtail, vtail, 2 * M_PI * m->pat.freq_hz * (m->pat.amp_rad + 0.05), m->pat.amp_rad + 0.05};
    double res = INFINITY;
    int iter = 0;
    // y holds P(z) for the current z throughout the loop.
    if (st == TB_OK) st = cycle(it, m, T, z, y);
    while (st == TB_OK) {
        double F[4];
        for (int i = 0; i < nz; i++) F[i] = y[3 + i] - z[i];
        res = scaled_norm(nz, F, scale);
        if (res < o.newton_tol) break;
        if (iter >= o.max_iter) {
            st = tb_fail(TB_ERR_SOLVER, "steady: Newton shooting did not converge in %d iterations (residual %.3g)", iter, res);
            break;
        }
        iter++;
        // Finite-difference Jacobian of P(z) - z.
        double J[4][4];
        for (int j = 0; j < nz && st == TB_OK; j++) {
            double zp[4];
            memcpy(zp, z, sizeof zp);
            double h = 1e-6 * scale[j];
            zp[j] += h;
            double yp[TB_NSTATE_MAX];
            st = cycle(it, m, T, zp, yp);
            for (int i = 0; i < nz; i++) J[i][j] = (yp[3 + i] - y[3 + i]) / h - (i == j);
        }
        if (st) break;
        double b[4], dz[4];
        for (int i = 0; i < nz; i++) b[i] = -F[i];
        if (solve_dense(nz, J, b, dz)) {
            st = tb_fail(TB_ERR_SOLVER, "steady: singular shooting Jacobian");
            break;
        }
        // Damped step: halve until the residual decreases (at most 6 halvings).
        double lam = 1;
        for (int h = 0; h < 6; h++) {
            double zt[4], yt[TB_NSTATE_MAX], Ft[4];
            for (int i = 0; i < nz; i++) zt[i] = z[i] + lam * dz[i];
            if ((st = cycle(it, m, T, zt, yt))) break;
            for (int i = 0; i < nz; i++) Ft[i] = yt[3 + i] - zt[i];
            if (scaled_norm(nz, Ft, scale) < res || h == 5) {
                memcpy(z, zt, sizeof zt);
                memcpy(y, yt, sizeof yt);
                break;
            }
            lam *= 0.5;
        }
    }
    if (st) goto done;

    // Final cycle, sampled, for the averages and the weave about the orbit.
    {
        enum { NMAX = 4096 };
        int ns = o.samples < 16 ? 16 : o.samples > NMAX ? NMAX : o.samples;
        static _Thread_local double ts[NMAX], ys[NMAX * TB_NSTATE_MAX];
        for (int k = 0; k < ns; k++) ts[k] = T * k / ns;
        double y0[TB_NSTATE_MAX] = {0};
        memcpy(y0 + 3, z, (size_t)nz * sizeof(double));
        double yT[TB_NSTATE_MAX];
        if ((st = tb_integrator_run(it, 0, y0, T, yT, ns, ts, ys))) goto done;
        const int n = m->nstate;
        double dpsi = yT[2], dX = yT[0], dY = yT[1];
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
            tb_model_rhs(m, ts[k], yk, yd, &f);
            sum_absb += fabs(f.beta);
            sum_b += f.beta;
            sum_V += sqrt(yk[3] * yk[3] + yk[4] * yk[4]);
            sum_psi += yk[2];
            double cp = cos(yk[2]), sp = sin(yk[2]);
            sum_FX += f.fhx * cp - f.fhy * sp;
            sum_FY += f.fhx * sp + f.fhy * cp;
            if (!out->straight) sum_rad += hypot(yk[0] - cx, yk[1] - cy);
        }
        out->beta0_rad = sum_absb / ns;
        out->beta_mean_rad = sum_b / ns;
        out->speed_abs_mps = sum_V / ns;
        double psi0 = sum_psi / ns;
        out->thrust_n = (cos(psi0) * sum_FX + sin(psi0) * sum_FY) / ns; // (26)
        memcpy(out->state + 3, z, (size_t)nz * sizeof(double));
        out->iterations = iter;
        out->residual = res;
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
    }
done:
    if (st) {
        char pat[160];
        snprintf(pat, sizeof pat, "pattern bias %g deg, amplitude %g deg, %g Hz", m->pat.bias_rad * 180 / M_PI,
                 m->pat.amp_rad * 180 / M_PI, m->pat.freq_hz);
        tb_error_prefix(pat);
    }
    tb_integrator_destroy(it);
    return st;
}
