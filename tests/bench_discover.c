// make bench, discovery: a 30-trial synthetic campaign of trajectories (10
// patterns x 3 repetitions, 20 s each at 30 Hz) with a hidden water current,
// full discovery (base fit, seven candidates, held-out scoring, residual
// analysis) on 2 threads. Printed, never asserted.
#include <math.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <sys/resource.h>
#include <time.h>
#include <unistd.h>

#include "extend.h" // dz_step_name: the leading step, a listed effect or a term (`effect` is set only for the first)
#include "tailbeat/tailbeat.h"

static double bench_discover_now(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

// CPU time of the process so far (user + system, every thread), s.
static double bench_discover_cpu(void)
{
    struct rusage u;
    if (getrusage(RUSAGE_SELF, &u) != 0) return NAN;
    return (double)u.ru_utime.tv_sec + 1e-6 * (double)u.ru_utime.tv_usec + (double)u.ru_stime.tv_sec +
           1e-6 * (double)u.ru_stime.tv_usec;
}

// The machine's 1-minute load average (the cores are shared: read the CPU
// time beside the wall time when it is above 2).
static double bench_discover_load(void)
{
    double l[1];
    return getloadavg(l, 1) == 1 ? l[0] : NAN;
}

// One discovery, timed: wall and CPU seconds and the load after it.
static tb_status bench_discover_timed(const tb_manifest *man, const tb_discover_opts *o, tb_discovery *d, double *wall,
                                      double *cpu, double *load)
{
    double t0 = bench_discover_now(), c0 = bench_discover_cpu();
    tb_status st = tb_discover(man, o, d);
    *wall = bench_discover_now() - t0;
    *cpu = bench_discover_cpu() - c0;
    *load = bench_discover_load();
    return st;
}

static void bench_discover_rmdir(const char *what, const char *dir)
{
    char cmd[300];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
    if (system(cmd) != 0) printf("%s: could not remove %s\n", what, dir);
}

// A synthetic campaign written into a new temporary folder `dir` (a
// mkdtemp template) and read back; false (said, folder removed) on failure.
static bool bench_discover_campaign(const char *what, char *dir, const tb_synth_opts *so, tb_manifest *man)
{
    if (!mkdtemp(dir)) {
        printf("%s: cannot create a temporary folder\n", what);
        return false;
    }
    char path[256];
    tb_status st = tb_synth_campaign(dir, so, NULL);
    snprintf(path, sizeof path, "%s/manifest.csv", dir);
    if (st == TB_OK) st = tb_manifest_read(path, man);
    if (st) {
        printf("%s: %s\n", what, tb_last_error());
        bench_discover_rmdir(what, dir);
        return false;
    }
    return true;
}

void bench_discover(void)
{
    char dir[] = "/tmp/tailbeat-bench-discover.XXXXXX";
    tb_synth_opts so = tb_synth_opts_default();
    so.effect = TB_EFFECT_CURRENT;
    so.seed = 7;
    so.npatterns = 10;
    so.reps = 3;
    so.duration_s = 20;
    tb_manifest man;
    if (!bench_discover_campaign("discovery bench", dir, &so, &man)) return;
    for (int fd = 0; fd < 2; fd++) { // the Jacobians by sensitivities (the default), then forward differences
        tb_discover_opts o = tb_discover_opts_default();
        o.threads = 2;
        o.jacobian_fd = fd;
        tb_discovery d;
        double wall, cpu, load;
        tb_status st = bench_discover_timed(&man, &o, &d, &wall, &cpu, &load);
        if (st) printf("discovery bench: %s\n", tb_last_error());
        else
            printf("discovery, 30 trials x 20 s, Jacobians by %s (%zu residuals, %ld simulations, 2 threads): %.1f s wall, "
                   "%.1f s CPU, load %.1f (target < 60 s); named %s, held-out %.2f -> %.2f mm\n",
                   fd ? "forward differences" : "sensitivities", d.n_obs, d.simulations, wall, cpu, load,
                   tb_effect_name(d.effect), 1e3 * d.cand[0].heldout_rms_m, 1e3 * d.cand[d.effect].heldout_rms_m);
        if (st == TB_OK) tb_discovery_free(&d);
    }
    tb_manifest_free(&man);
    bench_discover_rmdir("discovery bench", dir);
}

// make bench, discovery in the real-data regime: 20 real-shaped
// trials (5 s windows starting 4-9 s into each pattern, positions only, no
// phase), so every trial's phase and initial velocities are fitted too.
void bench_discover_regime(void)
{
    char dir[] = "/tmp/tailbeat-bench-regime.XXXXXX";
    tb_synth_opts so = tb_synth_opts_default();
    so.effect = TB_EFFECT_CURRENT;
    so.seed = 8;
    so.npatterns = 10;
    so.reps = 2;
    so.window_t0_min_s = 4;
    so.window_t0_max_s = 9;
    so.window_len_s = 5;
    so.no_phase = true;
    tb_manifest man;
    if (!bench_discover_campaign("real-shaped discovery bench", dir, &so, &man)) return;
    // The Jacobians by sensitivities (the default), by forward differences,
    // and by sensitivities at fixed steps (--step 0.035).
    static const char *const how[3] = {"sensitivities", "forward differences", "sensitivities at fixed steps (--step 0.035)"};
    for (int v = 0; v < 3; v++) {
        tb_discover_opts o = tb_discover_opts_default();
        o.threads = 2;
        o.jacobian_fd = v == 1;
        o.fixed_step_s = v == 2 ? 0.035 : 0;
        tb_discovery d;
        double wall, cpu, load;
        tb_status st = bench_discover_timed(&man, &o, &d, &wall, &cpu, &load);
        if (st) printf("real-shaped discovery bench: %s\n", tb_last_error());
        else
            printf("discovery, 20 real-shaped trials x 5 s, phases and initial velocities fitted, whole extension with "
                   "the open library, Jacobians by %s (%d nuisances, %ld simulations, 2 threads): %.1f s wall, %.1f s CPU, "
                   "load %.1f (target < 10 s); named %s, %d steps, held-out %.2f -> %.2f mm, fits converged %d of %d\n",
                   how[v], d.n_nuisances, d.simulations, wall, cpu, load, tb_effect_name(d.effect), d.n_steps,
                   1e3 * d.cand[0].heldout_rms_m, 1e3 * (d.n_steps ? d.steps[d.n_steps - 1].heldout_rms_m : d.cand[0].heldout_rms_m),
                   d.fits_converged, d.fits);
        if (st == TB_OK) tb_discovery_free(&d);
    }
    tb_manifest_free(&man);
    bench_discover_rmdir("real-shaped discovery bench", dir);
}

// make bench, a campaign of the kind users record: 20 trials of 150 s
// from rest at 10 Hz, phase recorded, 3 mm of noise, a servo lag of 0.1 s
// hidden; the whole default discovery (extension with the open library,
// stability). Target: 30 s wall.
void bench_discover_from_rest(void)
{
    char dir[] = "/tmp/tailbeat-bench-rest.XXXXXX";
    tb_synth_opts so = tb_synth_opts_default();
    so.effect = TB_EFFECT_SERVO_LAG;
    so.params_given = true;
    so.params[0] = 0.1;
    so.seed = 11;
    so.npatterns = 10;
    so.reps = 2;
    so.duration_s = 150;
    so.fps = 10;
    so.noise_m = 0.003;
    tb_manifest man;
    if (!bench_discover_campaign("from-rest discovery bench", dir, &so, &man)) return;
    tb_discover_opts o = tb_discover_opts_default();
    o.threads = 2;
    tb_discovery d;
    double wall, cpu, load;
    tb_status st = bench_discover_timed(&man, &o, &d, &wall, &cpu, &load);
    if (st) printf("from-rest discovery bench: %s\n", tb_last_error());
    else {
        printf("discovery, 20 trials x 150 s from rest at 10 Hz, phase recorded, 3 mm noise, servo lag 0.1 s hidden, "
               "whole extension with the open library and stability (%ld simulations, 2 threads): %.1f s wall, "
               "%.1f s CPU, load %.1f (target < 30 s); named %s (servo_lag candidate tau %.4f +- %.4f s), %d steps, fits converged %d of %d\n",
               d.simulations, wall, cpu, load, dz_step_name(&d, 0), d.cand[TB_EFFECT_SERVO_LAG].params[0], d.cand[TB_EFFECT_SERVO_LAG].params_se[0], d.n_steps,
               d.fits_converged, d.fits);
        tb_discovery_free(&d);
    }
    tb_manifest_free(&man);
    bench_discover_rmdir("from-rest discovery bench", dir);
}

// The 72 real Tan-lab trials as a user runs them (`tailbeat import tanlab`,
// then `tailbeat discover MANIFEST` with no flags: the manifest's unknown-robot
// mark switches the identification on), 2 threads. Target: 60 s.
void bench_discover_real_tanlab(void)
{
    const char *env = getenv("TB_SHARED");
    char src[1024], dir[] = "/tmp/tailbeat-bench-real.XXXXXX", path[300];
    snprintf(src, sizeof src, "%s/real/tanlab-koopman/trainingData", env ? env : "../shared");
    if (access(src, R_OK) != 0) {
        printf("discovery, real Tan-lab trials: skipped (%s not found)\n", src);
        return;
    }
    if (!mkdtemp(dir)) {
        printf("discovery bench (real): cannot create a temporary folder\n");
        return;
    }
    snprintf(path, sizeof path, "%s/manifest.csv", dir);
    tb_manifest man;
    tb_discovery d;
    tb_status st = tb_import_tanlab(src, path, NULL, NULL);
    if (st == TB_OK) st = tb_manifest_read(path, &man);
    if (st) {
        printf("discovery bench (real): %s\n", tb_last_error());
        bench_discover_rmdir("discovery bench (real)", dir);
        return;
    }
    tb_discover_opts o = tb_discover_opts_default();
    o.threads = 2;
    o.unknown_robot = man.robot_unknown;
    double wall, cpu, load;
    st = bench_discover_timed(&man, &o, &d, &wall, &cpu, &load);
    if (st) printf("discovery bench (real): %s\n", tb_last_error());
    else
        printf("discovery, %d real Tan-lab trials (unknown robot, %ld simulations, 2 threads): %.1f s wall, %.1f s CPU, "
               "load %.1f (target < 60 s); leading step %s, %d steps, held-out %.2f -> %.2f mm, EDMD yardstick %.2f mm\n",
               d.n_trials, d.simulations, wall, cpu, load, dz_step_name(&d, 0), d.n_steps,
               1e3 * d.cand[0].heldout_rms_m,
               1e3 * (d.n_steps ? d.steps[d.n_steps - 1].heldout_rms_m : d.cand[0].heldout_rms_m),
               1e3 * d.yardstick.heldout_rms_m);
    // The trials to run next from that discovery (`tailbeat design --from`): target 60 s.
    if (st == TB_OK) {
        tb_design_opts dopt = tb_design_opts_default();
        tb_plan *plan = malloc(sizeof *plan);
        double t0 = bench_discover_now(), c0 = bench_discover_cpu();
        tb_status ds = plan ? tb_design_plan(&man, &d, &dopt, plan) : TB_ERR_NOMEM;
        if (ds) printf("design bench (real): %s\n", plan ? tb_last_error() : "out of memory");
        else
            printf("design from that discovery, %d trials planned of %d candidates (%ld simulations, 2 threads): "
                   "%.1f s wall, %.1f s CPU (target < 60 s)\n",
                   plan->n, plan->candidates, plan->simulations, bench_discover_now() - t0, bench_discover_cpu() - c0);
        free(plan);
    }
    if (st == TB_OK) tb_discovery_free(&d);
    tb_manifest_free(&man);
    bench_discover_rmdir("discovery bench (real)", dir);
}
