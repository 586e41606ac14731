// The EDMD yardstick: its least squares recovers a known linear system with
// inputs exactly (closed form), and on a synthetic campaign (labelled
// synthetic, made by the model) its open-loop prediction of held-out trials
// is finite and beats an independent constant-velocity predictor.
#include "edmd.h"
#include "harness.h"
#include "rng.h"

// x_{k+1} = A x_k + B w_k driven by random inputs: the ridge-free fit gives A, B.
static int test_edmd_recovers_linear_system(void)
{
    const double A[9] = {0.9, 0.05, -0.02, -0.1, 0.8, 0.03, 0.02, -0.04, 0.95};
    const double B[6] = {0.3, -0.1, 0.0, 0.2, -0.05, 0.4};
    enum { M = 300 };
    static double Z[M * 3], Z1[M * 3], W[M * 2];
    unsigned long long seed = 12345;
    double x[3] = {0.1, -0.2, 0.05};
    for (int k = 0; k < M; k++) {
        double w[2] = {tb_rng_normal(&seed), tb_rng_normal(&seed)};
        double x1[3];
        for (int r = 0; r < 3; r++) x1[r] = A[3 * r] * x[0] + A[3 * r + 1] * x[1] + A[3 * r + 2] * x[2] + B[2 * r] * w[0] + B[2 * r + 1] * w[1];
        memcpy(Z + 3 * k, x, sizeof x);
        memcpy(Z1 + 3 * k, x1, sizeof x1);
        memcpy(W + 2 * k, w, sizeof w);
        memcpy(x, x1, sizeof x);
    }
    double Af[9], Bf[6];
    CHECK_OK(dz_edmd_lsq(Z, Z1, W, M, 3, 2, 0, Af, Bf));
    for (int i = 0; i < 9; i++) CHECK_NEAR(Af[i], A[i], 1e-9);
    for (int i = 0; i < 6; i++) CHECK_NEAR(Bf[i], B[i], 1e-9);
    // Monomials of degree 1..d in 3 variables: C(d + 3, 3) - 1.
    CHECK(dz_edmd_nlift(1) == 3 && dz_edmd_nlift(2) == 9 && dz_edmd_nlift(3) == 19);
    return 0;
}

// A campaign as discovery loads it (valid samples after t_start; every third
// repetition of each pattern held out), read here independently of discover.c.
static int edmd_load(const char *manifest, tb_manifest *man, dz_campaign *c)
{
    if (tb_manifest_read(manifest, man) != TB_OK || man->n < 6) return 1;
    memset(c, 0, sizeof *c);
    c->n = (int)man->n;
    c->tr = calloc(man->n, sizeof *c->tr);
    for (int i = 0; i < c->n; i++) {
        const tb_trial *row = &man->trials[i];
        dz_trial *t = &c->tr[i];
        tb_traj tr;
        if (tb_trial_read_traj(row, &tr) != TB_OK) return 1;
        t->index = i;
        t->pat = tb_pattern_deg(row->bias_deg, row->amp_deg, row->freq_hz);
        t->pat.phase_rad = row->phase_deg * M_PI / 180;
        t->t = malloc(tr.n * sizeof(double));
        t->x = malloc(tr.n * sizeof(double));
        t->y = malloc(tr.n * sizeof(double));
        for (size_t k = 0; k < tr.n; k++) {
            double tt = tr.col[TB_COL_T][k] - row->t_start_s;
            if (tt < -1e-6 || !tb_traj_valid(&tr, k)) continue;
            t->t[t->n] = tt < 0 ? 0 : tt;
            t->x[t->n] = tr.col[TB_COL_X][k];
            t->y[t->n] = tr.col[TB_COL_Y][k];
            t->n++;
        }
        tb_traj_free(&tr);
        t->fs_hz = (double)(t->n - 1) / (t->t[t->n - 1] - t->t[0]);
    }
    for (int i = 0; i < c->n; i++) { // the last repetition of each pattern, as discovery holds out
        int before = 0, after = 0;
        for (int k = 0; k < c->n; k++)
            if (strcmp(man->trials[k].group, man->trials[i].group) == 0) k < i ? before++ : k > i ? after++ : 0;
        c->tr[i].heldout = before > 0 && after == 0;
    }
    return 0;
}

static void edmd_free(tb_manifest *man, dz_campaign *c)
{
    for (int i = 0; i < c->n; i++) {
        free(c->tr[i].t);
        free(c->tr[i].x);
        free(c->tr[i].y);
    }
    free(c->tr);
    tb_manifest_free(man);
}

static int test_edmd_beats_constant_velocity(void)
{
    const char *dir = tb_test_tmpdir();
    char camp[1024], man_path[1100];
    snprintf(camp, sizeof camp, "%s/edmd_camp", dir);
    snprintf(man_path, sizeof man_path, "%s/manifest.csv", camp);
    CHECK(tb_test_sh("'%s' synth --effect none --seed 5 --patterns 6 --reps 2 --duration 8 --noise-mm 1 -o '%s' >/dev/null 2>&1",
                     tb_test_bin(), camp) == 0);
    tb_manifest man;
    dz_campaign c;
    CHECK(edmd_load(man_path, &man, &c) == 0);
    dz_edmd_result r;
    int st = dz_edmd_campaign(&c, &man, NULL, &r);
    double cv = dz_constant_velocity_rms(&c, &man, true);
    edmd_free(&man, &c);
    CHECK_OK(st);
    fprintf(stderr, "  synthetic campaign: EDMD held-out %.1f mm (train %.1f mm, %d lifted states, %zu pairs), "
                    "constant velocity %.1f mm\n", 1e3 * r.heldout_rms_m, 1e3 * r.train_rms_m, r.lifted_states,
            r.train_pairs, 1e3 * cv);
    CHECK(!r.velocities_measured); // the synthetic tracks have positions only
    CHECK(isfinite(r.heldout_rms_m) && isfinite(r.train_rms_m));
    CHECK(r.heldout_rms_m < cv);
    return 0;
}
