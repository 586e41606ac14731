// make bench, physics core: steady-state solves, against brute-force
// simulation to steady state in the same run; identify fit on trajectories
// with the Jacobian by sensitivities and by forward differences; start-up of
// the binary.
// Figures are printed, never asserted.
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "rng.h"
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

void bench_core_sweep(void)
{
    tb_robot rb = tb_robot_default();
    static tb_sweep sw;
    enum { R = 5 };
    double t[R];
    for (int i = 0; i < R; i++) {
        double t0 = bench_now();
        tb_sweep_run(&rb, NULL, NULL, &sw);
        t[i] = bench_now() - t0;
    }
    qsort(t, R, sizeof t[0], bench_cmp);
    int solves = 0;
    for (int s = 0; s < TB_SWEEP_NSERIES; s++) solves += sw.n[s] * (s >= TB_SWEEP_FWD_AMPLITUDE ? 2 : 1);
    printf("Figs 4-9 sweep (%d steady states, 2 threads): median %.1f ms\n", solves, t[R / 2] * 1e3);
}

// The same pattern solved by brute force: simulate from rest until the
// stroboscopic radius settles to 1e-6, as one would without shooting.
void bench_core_bruteforce(void)
{
    tb_robot rb = tb_robot_default();
    tb_pattern p = tb_pattern_deg(20, 15, 0.9);
    tb_model m;
    tb_model_init(&m, &rb, &p, NULL);
    double t0 = bench_now();
    tb_steady s;
    tb_steady_solve(&m, NULL, &s);
    double t_shoot = bench_now() - t0;
    t0 = bench_now();
    tb_sim_opts so = tb_sim_opts_default();
    so.rtol = 1e-8;
    so.atol = 1e-10;
    so.dt_out_s = 1 / p.freq_hz;
    so.t1_s = 600;
    tb_traj tr;
    double t_sim = NAN, r_end = NAN;
    if (tb_simulate(&m, &so, &tr) == TB_OK) {
        t_sim = bench_now() - t0;
        // Radius of the circle through the last three stroboscopic points.
        size_t n = tr.n;
        double ax = tr.col[TB_COL_X][n - 3], ay = tr.col[TB_COL_Y][n - 3], bx = tr.col[TB_COL_X][n - 2],
               by = tr.col[TB_COL_Y][n - 2], cx = tr.col[TB_COL_X][n - 1], cy = tr.col[TB_COL_Y][n - 1];
        double d = 2 * (ax * (by - cy) + bx * (cy - ay) + cx * (ay - by));
        double ux = ((ax * ax + ay * ay) * (by - cy) + (bx * bx + by * by) * (cy - ay) + (cx * cx + cy * cy) * (ay - by)) / d;
        double uy = ((ax * ax + ay * ay) * (cx - bx) + (bx * bx + by * by) * (ax - cx) + (cx * cx + cy * cy) * (bx - ax)) / d;
        r_end = hypot(ax - ux, ay - uy);
        tb_traj_free(&tr);
    }
    printf("bias 20 deg, 15 deg, 0.9 Hz: shooting %.2f ms (strobe radius %.6f m); brute force 600 s simulation "
           "%.1f ms (strobe radius %.6f m): %.0fx\n", t_shoot * 1e3, s.radius_strobe_m, t_sim * 1e3, r_end, t_sim / t_shoot);
}

// identify fit on whole trajectories (synthetic: 4 trials of 20 s at 30 Hz,
// 2.5 mm noise, unknown start headings, a current of (3, -4) mm/s, C_D
// 0.26 against the paper's robot as the start) of six parameters, with the
// trajectory rows' Jacobian by CVODES sensitivities and by forward
// differences on 2 threads, and by sensitivities on 1, median of 3 runs
// each, in this process.
void bench_core_identify_fit(void)
{
    tb_robot truth = tb_robot_default();
    truth.cd = 0.26;
    tb_model_opts mo = tb_model_opts_default();
    mo.fx.current_vx_mps = 0.003;
    mo.fx.current_vy_mps = -0.004;
    const double biases[4] = {25, -30, 40, -15}, psi0[4] = {1.2, -2.4, 0.4, 2.9};
    tb_traj tr[4];
    tb_target_traj tt[4];
    unsigned long long rng = 11;
    int nt = 0;
    for (int k = 0; k < 4; k++) {
        tb_pattern p = tb_pattern_deg(biases[k], 20, 0.9);
        tb_model m;
        tb_sim_opts so = tb_sim_opts_default();
        so.t1_s = 20;
        so.dt_out_s = 1.0 / 30;
        so.has_y0 = true;
        memset(so.y0, 0, sizeof so.y0);
        so.y0[2] = psi0[k];
        so.y0[3] = cos(psi0[k]) * 0.003 + sin(psi0[k]) * -0.004;
        so.y0[4] = -sin(psi0[k]) * 0.003 + cos(psi0[k]) * -0.004;
        if (tb_model_init(&m, &truth, &p, &mo) || tb_simulate(&m, &so, &tr[k])) break;
        for (size_t i = 0; i < tr[k].n; i++) {
            tr[k].col[TB_COL_X][i] += 2.5e-3 * tb_rng_normal(&rng);
            tr[k].col[TB_COL_Y][i] += 2.5e-3 * tb_rng_normal(&rng);
        }
        for (int c = TB_COL_PSI; c < TB_NCOL; c++) { free(tr[k].col[c]); tr[k].col[c] = NULL; }
        tt[k] = (tb_target_traj){&tr[k], p, 0, NAN, TB_ALIGN_PATH};
        nt++;
    }
    tb_fit_opts o = tb_fit_opts_default();
    const char *names[] = {"hydro.cd", "hydro.kd", "hydro.cl_beta", "tail.depth", "effect.current_vx", "effect.current_vy"};
    for (int j = 0; j < 6; j++) tb_fit_opts_add(&o, names[j]);
    o.pos_sd_m = 2.5e-3;
    tb_robot start = tb_robot_default();
    printf("identify fit, 4 synthetic trajectories x 20 s at 30 Hz, 6 parameters (C_D, K_D, C_L, d, current), median of 3:\n");
    for (int run = 0; nt == 4 && run < 3; run++) {
        const int fd = run == 1;
        o.jacobian_fd = fd;
        o.threads = run == 2 ? 1 : 2;
        double t[3];
        tb_fit_result r;
        memset(&r, 0, sizeof r);
        for (int k = 0; k < 3; k++) {
            double t0 = bench_now();
            tb_status st = tb_fit(&start, &o, NULL, 0, tt, 4, &r, NULL);
            t[k] = st ? NAN : bench_now() - t0;
        }
        qsort(t, 3, sizeof t[0], bench_cmp);
        printf("  Jacobian by %-19s %d thread%s %7.0f ms, %2d iterations, %4ld simulations for Jacobians, cost %.2f, "
               "C_D %.4f +- %.4f\n", fd ? "forward differences" : "sensitivities", o.threads, o.threads > 1 ? "s" : ", ",
               t[1] * 1e3, r.iterations, r.jacobian_sims, r.cost, r.value[0], r.se[0]);
    }
    for (int k = 0; k < nt; k++) tb_traj_free(&tr[k]);
}

// Start-up: process wall time (fork, exec, exit; output to /dev/null), median
// of 20 runs, of commands that do almost nothing, so that the time is what
// the dynamic loader and the libraries' initialisers cost; with the CPU time
// (user + system) of the same runs, which a loaded machine disturbs less.
// TB_BENCH_BEFORE names another binary (built from an older tree) measured alike.
static void bench_spawn_median(const char *bin, const char *args, double *wall, double *cpu)
{
    enum { R = 20, MAXARG = 16 };
    char buf[1024], *argv[MAXARG + 2];
    snprintf(buf, sizeof buf, "%s", args);
    int n = 0;
    argv[n++] = (char *)bin;
    for (char *save = NULL, *a = strtok_r(buf, " ", &save); a && n <= MAXARG; a = strtok_r(NULL, " ", &save)) argv[n++] = a;
    argv[n] = NULL;
    double t[R], c[R];
    for (int i = 0; i < R; i++) {
        fflush(stdout);
        double t0 = bench_now();
        pid_t pid = fork();
        if (pid == 0) {
            if (!freopen("/dev/null", "w", stdout) || !freopen("/dev/null", "w", stderr)) _exit(126);
            execv(bin, argv);
            _exit(127);
        }
        int status;
        struct rusage ru;
        wait4(pid, &status, 0, &ru);
        t[i] = bench_now() - t0;
        c[i] = (double)ru.ru_utime.tv_sec + (double)ru.ru_stime.tv_sec + 1e-6 * (double)(ru.ru_utime.tv_usec + ru.ru_stime.tv_usec);
    }
    qsort(t, R, sizeof t[0], bench_cmp);
    qsort(c, R, sizeof c[0], bench_cmp);
    *wall = t[R / 2];
    *cpu = c[R / 2];
}

void bench_core_startup(void)
{
    const char *bin = getenv("TB_BIN"), *before = getenv("TB_BENCH_BEFORE");
    if (!bin) return;
    static const struct { const char *what, *args; } CMDS[] = {
        {"tailbeat --help", "--help"},
        {"tailbeat steady (one pattern)", "steady --bias-deg 20 --amp-deg 15 --freq-hz 0.9"},
        {"tailbeat track --help", "track --help"},
        {"tailbeat track of a missing file (loads the video library)", "track /nonexistent/none.mp4 -o /dev/null"},
    };
    double w, c;
    // The least a process costs here, to read the others against.
    bench_spawn_median("/bin/true", "", &w, &c);
    printf("start-up, median of 20, wall (CPU) time (/bin/true: %.1f (%.1f) ms):\n", w * 1e3, c * 1e3);
    for (size_t i = 0; i < sizeof CMDS / sizeof CMDS[0]; i++) {
        bench_spawn_median(bin, CMDS[i].args, &w, &c);
        printf("  %-58s %6.1f (%5.1f) ms", CMDS[i].what, w * 1e3, c * 1e3);
        if (before) {
            bench_spawn_median(before, CMDS[i].args, &w, &c);
            printf("   before: %6.1f (%5.1f) ms", w * 1e3, c * 1e3);
        }
        printf("\n");
    }
}
