// Uncertainty of the orbit fit, the last stages of tb_orbit_fit():
// the influence of each sample on the estimates (the estimating equations of
// the circle fit and of the angle regression), then their covariance by a
// circular moving-block bootstrap of those influences, which holds for
// autocorrelated tracking errors, or the naive covariance for white noise.
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include <gsl/gsl_errno.h>
#include <gsl/gsl_linalg.h>
#include <gsl/gsl_rng.h>

#include "orbit_se.h"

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

// Normal matrix J'J of the circle fit, inverted in place into s->Hi, and the
// residual sum of squares.
static tb_status normal_inverse(orbit_fit *s)
{
    int np = s->np;
    double Jr[TB_GP_MAX];
    memset(s->Hi, 0, sizeof s->Hi);
    s->rss = 0;
    for (size_t j = 0; j < s->nf; j++) {
        double r = tb_geom_resid(s->par, np, s->fx[j], s->fy[j], s->ftau[j], Jr);
        s->rss += r * r;
        for (int a = 0; a < np; a++)
            for (int b = 0; b < np; b++) s->Hi[a * np + b] += Jr[a] * Jr[b];
    }
    s->out->rms_residual_m = sqrt(s->rss / (double)s->nf);
    gsl_matrix_view Hv = gsl_matrix_view_array(s->Hi, (size_t)np, (size_t)np);
    if (gsl_linalg_cholesky_decomp1(&Hv.matrix) != GSL_SUCCESS || gsl_linalg_cholesky_invert(&Hv.matrix) != GSL_SUCCESS)
        return tb_fail(TB_ERR_SOLVER, "orbit: the fit is degenerate (singular normal matrix); the points do not determine %s",
                       np == 5 ? "a drifting circle" : "a circle");
    return TB_OK;
}

// g = d omega / d (circle parameters): how the centre's error moves the
// angles and so the regression's slope.
static void rate_gradient(orbit_fit *s)
{
    const double *par = s->par;
    int np = s->np;
    memset(s->gv, 0, sizeof s->gv);
    for (size_t i = 0; i < s->n; i++) {
        double cx = par[TB_GP_CX], cy = par[TB_GP_CY], tau = s->t[i] - s->tcen;
        if (np == 5) { cx += par[TB_GP_VX] * tau; cy += par[TB_GP_VY] * tau; }
        double dx = s->x[i] - cx, dy = s->y[i] - cy, r2 = dx * dx + dy * dy;
        if (!(r2 > 0)) continue;
        double wgt = (s->t[i] - s->tbar) / s->stt;
        s->gv[TB_GP_CX] += wgt * dy / r2;
        s->gv[TB_GP_CY] -= wgt * dx / r2;
        if (np == 5) { s->gv[TB_GP_VX] += wgt * tau * dy / r2; s->gv[TB_GP_VY] -= wgt * tau * dx / r2; }
    }
}

// For least squares, theta* - theta ~ -(J'J)^-1 sum_i J_i' r_i; the angular
// rate adds its own regression term and the effect of the centre's error on
// the angles (g = d omega / d centre).
tb_status orbit_influences(orbit_fit *s)
{
    size_t n = s->n, q = (size_t)s->q;
    int np = s->np;
    s->psi = calloc(n * q, sizeof(double));
    if (!s->psi) return tb_fail(TB_ERR_NOMEM, "orbit: out of memory");
    tb_status st = normal_inverse(s);
    if (st) return st;
    rate_gradient(s);
    const double *Hi = s->Hi;
    double Jr[TB_GP_MAX];
    for (size_t j = 0; j < s->nf; j++) {
        double r = tb_geom_resid(s->par, np, s->fx[j], s->fy[j], s->ftau[j], Jr);
        double *p = s->psi + (s->fidx ? s->fidx[j] : j) * q;
        for (int a = 0; a < np; a++) {
            double v = 0;
            for (int b = 0; b < np; b++) v -= Hi[a * np + b] * Jr[b] * r;
            p[a] += v;
            p[np] += s->gv[a] * v;
        }
    }
    for (size_t i = 0; i < n; i++) s->psi[i * q + (size_t)np] += (s->t[i] - s->tbar) * s->eth[i] / s->stt;
    return TB_OK;
}

// Block length of the bootstrap: at least n^(1/3), three correlation times
// of the residuals, and whole tail-beat cycles. Sets *tau_r, the correlation
// time of the radial residuals (samples).
static size_t block_length(const orbit_fit *s, double *tau_r)
{
    size_t n = s->n, np = (size_t)s->np;
    size_t blk = (size_t)ceil(cbrt((double)n));
    *tau_r = corr_time(s->rr, n);
    double ctau = fmax(*tau_r, corr_time(s->eth, n));
    if (3 * ctau > (double)blk) blk = (size_t)ceil(3 * ctau);
    if (isfinite(s->beat_hz)) {
        size_t per = (size_t)ceil(1 / (s->beat_hz * s->dt_med));
        blk = per * ((blk + per - 1) / per);
    }
    if (blk > n / (2 * np)) blk = n / (2 * np) ? n / (2 * np) : 1;
    return blk;
}

// Covariance of the influences by the circular moving-block bootstrap, each
// entry (a, c) scaled by scale gain[a] gain[c].
static tb_status bootstrap_cov(orbit_fit *s, size_t blk, double dof, const double *gain)
{
    size_t n = s->n, q = (size_t)s->q;
    int B = s->o.bootstrap;
    const double *psi = s->psi;
    // Circular blocks (Politis & Romano 1992): every sample is drawn equally
    // often, so the first and last samples, which weigh most on the drift
    // and the period, are not under-represented as in plain moving blocks.
    // Blocks start on a lattice of step blk/8 (a negligible restriction),
    // so that their sums, computed in one sliding pass, stay in cache for
    // the random draws.
    size_t step = blk / 8 ? blk / 8 : 1, ns = (n + step - 1) / step, nbk = (n + blk - 1) / blk;
    double *pre = malloc(ns * q * sizeof(double));
    double *rep = malloc((size_t)B * q * sizeof(double));
    gsl_rng *rng = gsl_rng_alloc(gsl_rng_mt19937);
    tb_status st = TB_OK;
    if (!pre || !rep || !rng) { st = tb_fail(TB_ERR_NOMEM, "orbit: out of memory"); goto done; }
    gsl_rng_set(rng, s->o.seed);
    double S[TB_GP_MAX + 1] = {0};
    for (size_t i = 0; i < blk; i++)
        for (size_t a = 0; a < q; a++) S[a] += psi[i * q + a];
    for (size_t k = 0; k < ns; k++) {
        memcpy(pre + k * q, S, q * sizeof(double));
        size_t s0 = k * step;
        for (size_t j = 0; j < step; j++) {
            const double *in = psi + ((s0 + blk + j) % n) * q, *outp = psi + ((s0 + j) % n) * q;
            for (size_t a = 0; a < q; a++) S[a] += in[a] - outp[a];
        }
    }
    double mean[TB_GP_MAX + 1] = {0};
    for (int b = 0; b < B; b++) {
        double *rp = rep + (size_t)b * q;
        for (size_t a = 0; a < q; a++) rp[a] = 0;
        for (size_t k = 0; k < nbk; k++) {
            const double *sk = pre + (size_t)gsl_rng_uniform_int(rng, ns) * q;
            for (size_t a = 0; a < q; a++) rp[a] += sk[a];
        }
        for (size_t a = 0; a < q; a++) mean[a] += rp[a] / B;
    }
    // nbk blocks of blk samples resample nbk*blk >= n samples: rescale to n.
    double scale = dof * (double)n / (double)(nbk * blk) / (B > 1 ? B - 1 : 1);
    for (int b = 0; b < B; b++) {
        const double *rp = rep + (size_t)b * q;
        for (size_t a = 0; a < q; a++)
            for (size_t c = 0; c < q; c++) s->cov[a * q + c] += (rp[a] - mean[a]) * (rp[c] - mean[c]) * scale * gain[a] * gain[c];
    }
done:
    gsl_rng_free(rng);
    free(pre);
    free(rep);
    return st;
}

// Naive errors for independent noise: sigma^2 (J'J)^-1 and the regression SE.
static void naive_cov(orbit_fit *s)
{
    int np = s->np, q = s->q;
    size_t n = s->n;
    double *cov = s->cov;
    double s2 = s->rss / (double)(s->nf - (size_t)np), se2 = 0;
    for (size_t i = 0; i < n; i++) se2 += s->eth[i] * s->eth[i];
    se2 /= (double)(n - 2);
    for (int a = 0; a < np; a++)
        for (int c = 0; c < np; c++) cov[a * q + c] = s2 * s->Hi[a * np + c];
    double gcg = 0;
    for (int a = 0; a < np; a++)
        for (int c = 0; c < np; c++) gcg += s->gv[a] * cov[a * q + c] * s->gv[c];
    cov[q * q - 1] = se2 / s->stt + gcg;
}

// Resampling blocks of consecutive samples keeps their autocorrelation
// (Kuensch 1989); resampling the estimating equations rather than refitting
// is the estimating-function bootstrap (Hu & Kalbfleisch 2000), cheap enough
// for 10^5 samples.
tb_status orbit_covariance(orbit_fit *s)
{
    size_t n = s->n;
    int q = s->q;
    memset(s->cov, 0, sizeof s->cov);
    double tau_r;
    size_t blk = block_length(s, &tau_r);
    // The fit makes residuals within a block negatively correlated (the hat
    // matrix absorbs about np / n of every local sum), so block sums of the
    // influences fall short by a factor 1 - np blk / n; undo it. With blk = 1
    // this is the usual n / (n - p) degrees-of-freedom factor.
    double dof = (double)n / (double)(n - (size_t)s->np * blk);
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
    s->nblocks_eff = (double)n / (double)blk;
    if (s->o.bootstrap <= 0) {
        naive_cov(s);
        orbit_warn(s->out, "no bootstrap: naive standard errors that assume independent noise");
        return TB_OK;
    }
    tb_status st = bootstrap_cov(s, blk, dof, gain);
    if (st) return st;
    s->out->bootstrap = s->o.bootstrap;
    s->out->block_len = (int)blk;
    if (s->nblocks_eff < 10)
        orbit_warn(s->out, "only %.0f independent blocks of %zu samples: rough standard errors", s->nblocks_eff, blk);
    return TB_OK;
}
