// make bench, experiments layer: batch throughput with 1 and 2 worker
// processes on a synthetic campaign of trajectory CSVs (30 Hz, as a tracker
// gives) and on the sample campaign of videos, and the full identification of
// Secs 3.2 and 4.1. Printed, never asserted.
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "rng.h"
#include "tailbeat/tailbeat.h"

static double bx_now(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

// A campaign of n_pat patterns x reps trials in dir; returns the trial count.
static int bx_campaign(const char *dir, int reps)
{
    static const double P[][3] = {{20, 15, 0.9}, {25, 15, 0.9}, {30, 15, 0.9}, {35, 15, 0.9}, {40, 15, 0.9},
                                  {20, 10, 0.9}, {20, 20, 0.9}, {20, 15, 0.7}, {20, 15, 1.1}};
    char path[600];
    snprintf(path, sizeof path, "%s/manifest.csv", dir);
    FILE *m = fopen(path, "w");
    if (!m) return 0;
    fputs("# synthetic: true\ntrial,bias_deg,amp_deg,freq_hz,source\n", m);
    tb_robot rb = tb_robot_default();
    unsigned long long rng = 99;
    int n = 0;
    for (size_t i = 0; i < sizeof P / sizeof P[0]; i++)
        for (int r = 1; r <= reps; r++) {
            tb_pattern p = tb_pattern_deg(P[i][0], P[i][1], P[i][2]);
            p.phase_rad = 1.3 * r;
            tb_model md;
            tb_sim_opts so = tb_sim_opts_default();
            so.t1_s = 110;
            tb_traj tr;
            if (tb_model_init(&md, &rb, &p, NULL) || tb_simulate(&md, &so, &tr)) continue;
            for (int c = TB_COL_PSI; c < TB_NCOL; c++) { free(tr.col[c]); tr.col[c] = NULL; }
            for (size_t k = 0; k < tr.n; k++) {
                tr.col[TB_COL_X][k] += 0.001 * tb_rng_normal(&rng);
                tr.col[TB_COL_Y][k] += 0.001 * tb_rng_normal(&rng);
            }
            tb_traj_set_meta(&tr, "synthetic", "true (bench)");
            snprintf(path, sizeof path, "%s/t%02d.csv", dir, n);
            if (tb_traj_save(path, &tr) == TB_OK) fprintf(m, "t%02d,%g,%g,%g,t%02d.csv\n", n, P[i][0], P[i][1], P[i][2], n), n++;
            tb_traj_free(&tr);
        }
    fclose(m);
    return n;
}

void bench_experiments(void)
{
    char dir[] = "/tmp/tailbeat-bench-XXXXXX";
    if (!mkdtemp(dir)) { printf("experiments: cannot make a temporary directory\n"); return; }
    int n = bx_campaign(dir, 3);
    char manifest[600], out[600];
    snprintf(manifest, sizeof manifest, "%s/manifest.csv", dir);
    snprintf(out, sizeof out, "%s/out", dir);
    double t1 = NAN;
    for (int jobs = 1; jobs <= 2; jobs++) {
        tb_batch_opts o = tb_batch_opts_default();
        o.jobs = jobs;
        o.force = true;
        o.quiet = true;
        tb_batch_stats s;
        double t0 = bx_now();
        tb_status st = tb_batch_run(manifest, out, &o, &s);
        double dt = bx_now() - t0;
        if (jobs == 1) t1 = dt;
        if (st) printf("batch -j %d: failed: %s\n", jobs, tb_last_error());
        else {
            printf("batch -j %d: %d trials (110 s at 30 Hz each) in %.2f s: %.1f trials/s", jobs, n, dt, n / dt);
            if (jobs == 2) printf(", speed-up %.2f (machine load matters: 2 cores shared)", t1 / dt);
            printf("\n");
        }
    }
    // The sample campaign (rendered videos: tracking + orbit), when present.
    const char *sample = "sample-data/campaign/manifest.csv";
    FILE *sf = fopen(sample, "r");
    if (sf) {
        fclose(sf);
        char sout[700];
        snprintf(sout, sizeof sout, "%s/sample", dir);
        double ts1 = NAN;
        for (int jobs = 1; jobs <= 2; jobs++) {
            tb_batch_opts o = tb_batch_opts_default();
            o.jobs = jobs;
            o.force = true;
            o.quiet = true;
            tb_batch_stats bs;
            double t0 = bx_now();
            tb_status st = tb_batch_run(sample, sout, &o, &bs);
            double dt = bx_now() - t0;
            if (jobs == 1) ts1 = dt;
            if (st) { printf("batch sample campaign -j %d: failed: %s\n", jobs, tb_last_error()); break; }
            printf("batch sample campaign (%d videos: track + orbit) -j %d: %.2f s, %.2f trials/s", bs.trials, jobs, dt, bs.trials / dt);
            if (jobs == 2) printf(", speed-up %.2f", ts1 / dt);
            printf("\n");
        }
    } else printf("batch sample campaign: %s not found (run from the repository)\n", sample);
    // Secs 3.2 and 4.1 from the batch's own summary.
    char sum[700];
    snprintf(sum, sizeof sum, "%s/summary.csv", out);
    tb_summary s;
    if (tb_summary_read(sum, &s) == TB_OK) {
        tb_sweeps sw;
        double t0 = bx_now();
        tb_status st = tb_sweeps_find(&s, &sw);
        tb_target_steady ref = tb_target_from_summary(&s.rows[sw.ref_row < 0 ? 0 : sw.ref_row]), t[16];
        int nt = 0;
        for (size_t i = 0; i < s.n && nt < 16; i++)
            if (st == TB_OK && (tb_sweeps_of(&sw, s.rows[i].bias_deg, s.rows[i].amp_deg, s.rows[i].freq_hz) & TB_IN_SWEEP_BIAS))
                t[nt++] = tb_target_from_summary(&s.rows[i]);
        tb_fit_result r;
        tb_robot rb = tb_robot_default(), r32, r41;
        tb_adapt_row tab[16];
        tb_adapt_law law;
        rb.cd = 0.3; // start away from the answer
        rb.kd_kgm2 = 8e-4;
        if (st == TB_OK) st = tb_identify_reference(&rb, TB_LIFT_BETA, &ref, &r, &r32);
        double tm = bx_now();
        if (st == TB_OK) st = tb_identify_adapt(&r32, TB_LIFT_BETA, t, (size_t)nt, tab, &law, &r41);
        double t2 = bx_now();
        if (st) printf("identification: failed: %s\n", tb_last_error());
        else
            printf("identification Sec 3.2 (C_D %.4f, K_D %.3e) %.2f s + Sec 4.1 (%d biases, C'_D0 %.4f C'_D1 %.4f) %.2f s = %.2f s\n",
                   r32.cd, r32.kd_kgm2, tm - t0, nt, law.cd0, law.cd1, t2 - tm, t2 - t0);
        tb_summary_free(&s);
    }
    char rm[700];
    snprintf(rm, sizeof rm, "rm -rf '%s'", dir);
    if (system(rm) != 0) printf("could not remove %s\n", dir);
}
