// make bench, orbit analysis: a 10^5-point trajectory (about 55 min at 30 Hz,
// drifting, weaving, noisy, 2 % missing) analysed end to end: window
// detection, both geometric fits, the angle regression and the bootstrap.
// Figures are printed, never asserted.
#include <math.h>
#include <stdio.h>
#include <time.h>

#include "rng.h"
#include "tailbeat/tailbeat.h"

static double bench_orbit_clock(clockid_t id)
{
    struct timespec t;
    clock_gettime(id, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

void bench_orbit(void)
{
    enum { N = 100000 };
    tb_traj tr;
    if (tb_traj_init(&tr, 1u << TB_COL_OK) || tb_traj_reserve(&tr, N)) { printf("orbit: out of memory\n"); return; }
    unsigned long long rng = 1;
    double row[TB_NCOL];
    for (int k = 0; k < TB_NCOL; k++) row[k] = NAN;
    for (int i = 0; i < N; i++) {
        double t = i / 30.0, relax = exp(-t / 5), th = 2 * M_PI * t / 14 - 0.6 * 5 * (1 - relax);
        double r = 0.27 * (1 + relax) + 0.01 * sin(2 * M_PI * 0.9 * t);
        bool miss = (i % 50) == 7;
        row[TB_COL_T] = t;
        row[TB_COL_X] = miss ? NAN : 0.8 + 1e-4 * t + r * cos(th) + 0.003 * tb_rng_normal(&rng);
        row[TB_COL_Y] = miss ? NAN : 0.7 - 5e-5 * t + r * sin(th) + 0.003 * tb_rng_normal(&rng);
        row[TB_COL_OK] = !miss;
        tb_traj_push(&tr, row);
    }
    tb_traj_set_meta_num(&tr, "freq_hz", 0.9);
    tb_orbit_opts o = tb_orbit_opts_default();
    static tb_orbit r;
    double best = INFINITY, best_cpu = INFINITY;
    tb_status st = TB_OK;
    for (int rep = 0; rep < 5 && st == TB_OK; rep++) {
        double t0 = bench_orbit_clock(CLOCK_MONOTONIC), c0 = bench_orbit_clock(CLOCK_PROCESS_CPUTIME_ID);
        st = tb_orbit_fit(&tr, &o, &r);
        double dt = bench_orbit_clock(CLOCK_MONOTONIC) - t0, dc = bench_orbit_clock(CLOCK_PROCESS_CPUTIME_ID) - c0;
        if (dt < best) best = dt;
        if (dc < best_cpu) best_cpu = dc;
    }
    if (st) printf("orbit analysis failed: %s\n", tb_last_error());
    else
        printf("orbit analysis of %d samples (window from %.0f s, drift fit, %d bootstrap replicates): %.1f ms wall, "
               "%.1f ms CPU (best of 5; target < 100 ms)\n", N, r.t_from_s, r.bootstrap, best * 1e3, best_cpu * 1e3);
    tb_traj_free(&tr);
}
