// make bench, open library of terms: the screening of all 72 terms (one
// CVODES forward-sensitivity solve per trial) beside one nonlinear fit per
// term, on a synthetic campaign (8 patterns x 10 s at 30 Hz, 2.5 mm noise,
// hidden yaw:r=-2e-4) about the fitted base model; and the cost of a
// trial's Jacobian by sensitivities against forward differences of whole
// simulations. Printed, never asserted.
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "rng.h"
#include "screen.h"
#include "tailbeat/tailbeat.h"

static double bench_terms_now(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

// One trial simulated with the hidden term, sampled at 30 Hz with noise.
static tb_status bench_terms_trial(const tb_robot *rb, const tb_pattern *pat, const tb_term *hidden, unsigned long long *rng,
                                   dz_trial *t)
{
    tb_model_opts mo = tb_model_opts_default();
    tb_status st = tb_effects_add_term(&mo.fx, hidden);
    tb_model m;
    if (st == TB_OK) st = tb_model_init(&m, rb, pat, &mo);
    tb_sim_opts so = tb_sim_opts_default();
    so.t1_s = 10;
    so.rtol = 1e-9;
    so.atol = 1e-12;
    tb_traj tr;
    if (st == TB_OK) st = tb_simulate(&m, &so, &tr);
    if (st) return st;
    t->pat = *pat;
    t->t = malloc(tr.n * sizeof(double));
    t->x = malloc(tr.n * sizeof(double));
    t->y = malloc(tr.n * sizeof(double));
    if (!t->t || !t->x || !t->y) st = TB_ERR_NOMEM;
    for (size_t k = 0; k < tr.n && st == TB_OK; k++) {
        t->t[k] = tr.col[TB_COL_T][k];
        t->x[k] = tr.col[TB_COL_X][k] + 2.5e-3 * tb_rng_normal(rng);
        t->y[k] = tr.col[TB_COL_Y][k] + 2.5e-3 * tb_rng_normal(rng);
    }
    t->n = tr.n;
    tb_traj_free(&tr);
    return st;
}

void bench_terms_screening(void)
{
    const double pats[8][3] = {{20, 20, 1.0}, {-20, 20, 1.0}, {0, 20, 1.0}, {35, 15, 0.7},
                               {-35, 25, 1.4}, {10, 25, 0.7}, {-45, 20, 1.0}, {30, 25, 1.4}};
    dz_campaign c;
    memset(&c, 0, sizeof c);
    c.robot = tb_robot_default();
    c.model = tb_model_opts_default();
    c.rtol = 1e-7;
    c.threads = 2;
    c.tr = calloc(8, sizeof *c.tr);
    tb_term hidden;
    tb_status st = c.tr ? tb_term_parse("yaw:r=-2e-4", &hidden) : TB_ERR_NOMEM;
    unsigned long long rng = 5;
    for (int i = 0; i < 8 && st == TB_OK; i++) {
        tb_pattern pat = tb_pattern_deg(pats[i][0], pats[i][1], pats[i][2]);
        pat.phase_rad = 0.8 * i;
        st = bench_terms_trial(&c.robot, &pat, &hidden, &rng, &c.tr[i]);
        c.tr[i].index = i;
        if (c.tr[i].n > c.nmax) c.nmax = c.tr[i].n;
        c.n++;
    }
    const dz_pdesc bd[3] = {{"cd", offsetof(dz_params, cd), 0.05, 1e-3, false},
                            {"kd", offsetof(dz_params, kd), 3e-4, 1e-6, false},
                            {"cl_beta", offsetof(dz_params, cl), 1.0, 0, false}};
    dz_params p = {.cd = c.robot.cd, .kd = c.robot.kd_kgm2, .cl = c.robot.cl_beta, .tail_d = c.robot.tail_depth_m,
                   .fx = tb_effects_none()};
    int idx[8] = {0, 1, 2, 3, 4, 5, 6, 7};
    dz_fit_result fr;
    if (st == TB_OK) st = dz_fit(&c, idx, c.n, &p, 3, bd, 30, &fr);
    tb_term lib[TB_TERM_LIBRARY_SIZE];
    dz_term_rank rk[TB_TERM_LIBRARY_SIZE];
    dz_screen_info info;
    tb_term_library(lib, TB_TERM_LIBRARY_SIZE);
    double t0 = bench_terms_now();
    if (st == TB_OK) st = dz_screen_terms_ex(&c, idx, c.n, &p, lib, TB_TERM_LIBRARY_SIZE, NULL, rk, &info);
    double t_screen = bench_terms_now() - t0;
    // One nonlinear fit per term (base + coefficient), on every 9th library term.
    enum { NF = 8 };
    dz_term_rank sub[NF];
    dz_fit_result res[NF];
    dz_params fitted[NF];
    for (int i = 0; i < NF; i++) sub[i] = (dz_term_rank){.term = lib[9 * i], .coef_lin = 0, .se_lin = 1e-3};
    long nsim0 = c.nsim;
    t0 = bench_terms_now();
    int best = st == TB_OK ? dz_refit_terms(&c, idx, c.n, &p, 3, bd, sub, NF, 30, res, fitted) : st;
    double t_fits = bench_terms_now() - t0;
    if (best < 0 && st == TB_OK) st = best;
    char b[TB_TERM_TEXT_MAX];
    if (st)
        printf("term screening bench: %s\n", tb_last_error());
    else
        printf("term screening, 72 terms x 8 trials x 10 s (2 threads): %.2f s (%d sensitivity solves of %d parameters, %ld steps), "
               "best %s = %.3g (hidden yaw:r=-2e-4); one nonlinear fit per term: %.2f s per term (%ld simulations for %d), "
               "72 fits ~ %.0f s: screening %.0fx cheaper\n",
               t_screen, info.nsolves, info.nsens, info.steps, tb_term_format(&rk[0].term, b, sizeof b), rk[0].coef_lin,
               t_fits / NF, c.nsim - nsim0, NF, 72 * t_fits / NF, 72 * t_fits / NF / t_screen);
    // A trial's Jacobian w.r.t. C_D, K_D, C_L, d: one sensitivity solve
    // against 5 simulations (forward differences, as dz_fit's).
    if (st == TB_OK) {
        tb_model m;
        tb_model_init(&m, &c.robot, &c.tr[0].pat, NULL);
        tb_integrator *it = NULL;
        tb_integrator_create(&m, 1e-7, 1e-10, &it);
        const dz_trial *t = &c.tr[0];
        double *ys = malloc(t->n * 6 * sizeof *ys), *dys = malloc(t->n * 6 * 4 * sizeof *dys), y0[6] = {0}, y1[6];
        tb_sens_param par[4] = {{.kind = TB_SENS_CD, .scale = 0.2}, {.kind = TB_SENS_KD, .scale = 1e-3},
                                {.kind = TB_SENS_CL, .scale = 4}, {.kind = TB_SENS_TAIL_DEPTH, .scale = 0.025}};
        enum { R = 20 };
        double ta = bench_terms_now();
        for (int r = 0; r < R && it && ys && dys; r++) tb_integrator_run_sens(it, 0, y0, (int)t->n, t->t, ys, 4, par, dys);
        double tsens = (bench_terms_now() - ta) / R;
        ta = bench_terms_now();
        for (int r = 0; r < R && it && ys; r++)
            for (int k = 0; k < 5; k++) tb_integrator_run(it, 0, y0, t->t[t->n - 1], y1, (int)t->n, t->t, ys);
        double tfd = (bench_terms_now() - ta) / R;
        // The screening's linearisation by forward differences instead: 76 simulations per trial.
        double tlin = tfd / 5 * (info.nsens + 1) * c.n / 2;
        printf("Jacobian of one 10 s trial w.r.t. C_D, K_D, C_L, d: sensitivities %.2f ms, forward differences "
               "(5 simulations) %.2f ms; the screening's %d columns by forward differences would take ~%.2f s "
               "(2 threads) against %.2f s\n", 1e3 * tsens, 1e3 * tfd, info.nsens, tlin, t_screen);
        free(ys);
        free(dys);
        tb_integrator_destroy(it);
    }
    for (int i = 0; i < c.n; i++) {
        free(c.tr[i].t);
        free(c.tr[i].x);
        free(c.tr[i].y);
    }
    free(c.tr);
}
