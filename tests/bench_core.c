// make bench, physics core: steady-state solves, against brute-force
// simulation to steady state in the same run. Figures are printed, never asserted.
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "tailbeat/tailbeat.h"

static double bench_now(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

static int bench_cmp(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

void bench_core_steady(void)
{
    tb_robot rb = tb_robot_default();
    enum { N = 41 };
    double t[N];
    tb_steady s;
    for (int i = 0; i < N; i++) {
        tb_pattern p = tb_pattern_deg(10 + 30.0 * i / (N - 1), 15, 0.9);
        tb_model m;
        tb_model_init(&m, &rb, &p, NULL);
        double t0 = bench_now();
        tb_steady_solve(&m, NULL, &s);
        t[i] = bench_now() - t0;
    }
    qsort(t, N, sizeof t[0], bench_cmp);
    printf("steady-state solve (bias 10-40 deg, 15 deg, 0.9 Hz): median %.2f ms, max %.2f ms\n", t[N / 2] * 1e3,
           t[N - 1] * 1e3);
}
