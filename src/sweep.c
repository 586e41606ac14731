// The paper's sweeps (Figs 4-9): steady states along a line of patterns, each
// shooting started from its neighbour's periodic state (continuation).
#include "tailbeat/sweep.h"

#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <string.h>

tb_sweep_opts tb_sweep_opts_default(void)
{
    tb_sweep_opts o = {.points = 13, .threads = 2, .steady = tb_steady_opts_default()};
    return o;
}

const char *tb_sweep_series_name(tb_sweep_series s)
{
    static const char *const names[TB_SWEEP_NSERIES] = {"bias", "amplitude", "frequency", "forward_amplitude",
                                                        "forward_frequency"};
    return (s >= 0 && s < TB_SWEEP_NSERIES) ? names[s] : "?";
}

typedef struct job {
    const tb_robot *robot;
    tb_model_opts mo;
    tb_sweep_opts o;
    tb_sweep *out;
    int series[TB_SWEEP_NSERIES];
    int nseries;
} job;

static void pattern_of(tb_sweep_series s, double x, double *b, double *a, double *f)
{
    *b = 20; *a = 15; *f = 0.9;
    switch (s) {
    case TB_SWEEP_BIAS: *b = 10 + 30 * x; break;
    case TB_SWEEP_AMPLITUDE: *a = 5 + 20 * x; break;
    case TB_SWEEP_FREQUENCY: *f = 0.5 + 0.8 * x; break;
    case TB_SWEEP_FWD_AMPLITUDE: *b = 0; *a = 5 + 20 * x; break;
    case TB_SWEEP_FWD_FREQUENCY: *b = 0; *f = 0.5 + 0.8 * x; break;
    default: break;
    }
}

// A solve that failed: no figure of it may pass for a result.
static void mark_failed(tb_steady *r)
{
    memset(r, 0, sizeof *r);
    r->radius_m = r->radius_strobe_m = r->period_s = r->speed_mps = r->speed_abs_mps = NAN;
    r->beta0_rad = r->beta_mean_rad = r->thrust_n = r->yaw_rate_radps = r->dpsi_rad = NAN;
    r->dx_m = r->dy_m = r->center_x_m = r->center_y_m = r->drift_vx_mps = r->drift_vy_mps = r->residual = NAN;
}

// One series with continuation; `nobody` selects the tail-force variant. A
// failed point is recorded and the series carries on from the last solved one.
static void run_series(job *j, tb_sweep_series s, int nobody)
{
    tb_model_opts mo = j->mo;
    if (nobody) mo.body_motion = false;
    tb_steady_opts so = j->o.steady;
    int n = j->o.points;
    for (int k = 0; k < n; k++) {
        tb_sweep_point *pt = &j->out->p[s][k];
        pattern_of(s, n > 1 ? (double)k / (n - 1) : 0, &pt->bias_deg, &pt->amp_deg, &pt->freq_hz);
        tb_pattern p = tb_pattern_deg(pt->bias_deg, pt->amp_deg, pt->freq_hz);
        tb_model m;
        tb_status st = tb_model_init(&m, j->robot, &p, &mo);
        tb_steady *res = nobody ? &pt->s_nobody : &pt->s;
        if (st == TB_OK) st = tb_steady_solve(&m, &so, res);
        *(nobody ? &pt->status_nobody : &pt->status) = st;
        if (st) {
            char *err = nobody ? pt->error_nobody : pt->error;
            const char *e = tb_last_error()[0] ? tb_last_error() : tb_status_str(st);
            // The sweep names the pattern itself: drop the one steady adds.
            const char *sep = strncmp(e, "pattern bias ", 13) == 0 ? strstr(e, ": ") : NULL;
            snprintf(err, sizeof pt->error, "%s", sep ? sep + 2 : e);
            mark_failed(res);
            continue;
        }
        so.has_guess = true;
        memcpy(so.guess, res->state + 3, sizeof so.guess);
    }
}

static void *run_job(void *arg)
{
    job *j = arg;
    for (int i = 0; i < j->nseries; i++) {
        tb_sweep_series s = (tb_sweep_series)j->series[i];
        run_series(j, s, 0);
        if (s == TB_SWEEP_FWD_AMPLITUDE || s == TB_SWEEP_FWD_FREQUENCY) run_series(j, s, 1);
        j->out->n[s] = j->o.points;
    }
    return NULL;
}

tb_status tb_sweep_run(const tb_robot *robot, const tb_model_opts *mo, const tb_sweep_opts *opts, tb_sweep *out)
{
    tb_sweep_opts o = opts ? *opts : tb_sweep_opts_default();
    memset(out, 0, sizeof *out);
    if (o.points < 2 || o.points > TB_SWEEP_MAX_POINTS)
        return tb_fail(TB_ERR_INPUT, "sweep: points must be in [2, %d], got %d", TB_SWEEP_MAX_POINTS, o.points);
    tb_model_opts m = mo ? *mo : tb_model_opts_default();
    // Turning series on one thread, forward series (twice the solves, but
    // cheaper ones) on the other.
    job jobs[2] = {
        {.robot = robot, .mo = m, .o = o, .out = out, .series = {TB_SWEEP_BIAS, TB_SWEEP_AMPLITUDE, TB_SWEEP_FREQUENCY}, .nseries = 3},
        {.robot = robot, .mo = m, .o = o, .out = out, .series = {TB_SWEEP_FWD_AMPLITUDE, TB_SWEEP_FWD_FREQUENCY}, .nseries = 2},
    };
    pthread_t th;
    int threaded = o.threads >= 2 && pthread_create(&th, NULL, run_job, &jobs[1]) == 0;
    run_job(&jobs[0]);
    if (threaded) pthread_join(th, NULL);
    else run_job(&jobs[1]);
    // The first failure in sweep order names the status; every one is counted.
    tb_status first = TB_OK;
    const tb_sweep_point *fp = NULL;
    int fs = 0, nsolves = 0, nobody = 0;
    for (int s = 0; s < TB_SWEEP_NSERIES; s++)
        for (int k = 0; k < out->n[s]; k++) {
            const tb_sweep_point *pt = &out->p[s][k];
            int fwd = s == TB_SWEEP_FWD_AMPLITUDE || s == TB_SWEEP_FWD_FREQUENCY;
            nsolves += 1 + fwd;
            for (int b = 0; b <= fwd; b++) {
                tb_status st = b ? pt->status_nobody : pt->status;
                if (st == TB_OK) continue;
                out->nfailed++;
                if (!first) { first = st; fp = pt; fs = s; nobody = b; }
            }
        }
    if (first)
        return tb_fail(first, "sweep: %d of %d steady states failed; first: %s series, bias %g deg, amplitude %g deg, %g Hz%s: %s",
                       out->nfailed, nsolves, tb_sweep_series_name((tb_sweep_series)fs), fp->bias_deg, fp->amp_deg,
                       fp->freq_hz, nobody ? " (without body motion)" : "", nobody ? fp->error_nobody : fp->error);
    return TB_OK;
}
