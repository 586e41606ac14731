// The paper's sweeps (Figs 4-9): steady states along a line of patterns, each
// shooting started from its neighbour's periodic state (continuation).
#include "tailbeat/sweep.h"

#include <pthread.h>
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
    tb_status st;
    char err[1024];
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

// One series with continuation; `body` selects the tail-force variant.
static tb_status run_series(job *j, tb_sweep_series s, int nobody)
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
        if (st) return st;
        so.has_guess = true;
        memcpy(so.guess, res->state + 3, sizeof so.guess);
    }
    return TB_OK;
}

static void *run_job(void *arg)
{
    job *j = arg;
    j->st = TB_OK;
    tb_sweep_series s = TB_SWEEP_BIAS;
    for (int i = 0; i < j->nseries && j->st == TB_OK; i++) {
        s = (tb_sweep_series)j->series[i];
        j->st = run_series(j, s, 0);
        if (j->st == TB_OK && (s == TB_SWEEP_FWD_AMPLITUDE || s == TB_SWEEP_FWD_FREQUENCY)) j->st = run_series(j, s, 1);
        if (j->st == TB_OK) j->out->n[s] = j->o.points;
    }
    if (j->st) snprintf(j->err, sizeof j->err, "sweep %s: %s", tb_sweep_series_name(s), tb_last_error());
    return NULL;
}

tb_status tb_sweep_run(const tb_robot *robot, const tb_model_opts *mo, const tb_sweep_opts *opts, tb_sweep *out)
{
    tb_sweep_opts o = opts ? *opts : tb_sweep_opts_default();
    if (o.points < 2 || o.points > TB_SWEEP_MAX_POINTS)
        return tb_fail(TB_ERR_INPUT, "sweep: points must be in [2, %d], got %d", TB_SWEEP_MAX_POINTS, o.points);
    memset(out, 0, sizeof *out);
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
    for (int i = 0; i < 2; i++)
        if (jobs[i].st) return tb_fail(jobs[i].st, "%s", jobs[i].err);
    return TB_OK;
}
