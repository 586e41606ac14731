// Real data: import of the Tan lab trajectories and what they identify.
#include "harness.h"

static int tanlab_dir(char *dir, size_t cap)
{
    const char *sh = tb_test_shared();
    if (!sh) return 0;
    snprintf(dir, cap, "%s/real/tanlab-koopman", sh);
    char p[1300];
    snprintf(p, sizeof p, "%s/trainingData/Amp15Bias20/STATES1.txt", dir);
    FILE *f = fopen(p, "r");
    if (!f) return 0;
    fclose(f);
    return 1;
}

// The CLI converts every STATES file; values, units and sign carried over
// exactly; the output says steady turning is not reached; never writes into
// the source folder.
static int test_import_tanlab_cli(void)
{
    char dir[1100], out[16384];
    if (!tanlab_dir(dir, sizeof dir)) SKIP("../shared/real/tanlab-koopman not found (set TB_SHARED)");
    const char *d = tb_test_tmpdir();
    CHECK(tb_test_capture(out, sizeof out, "%s import tanlab %s -o %s/real/m.csv --json", tb_test_bin(), dir, d) == 0);
    CHECK_NEAR(tb_test_json_num(out, "folders"), 36, 0);
    CHECK_NEAR(tb_test_json_num(out, "trials"), 72, 0);
    CHECK_NEAR(tb_test_json_num(out, "full_revolution"), 0, 0);
    CHECK(strstr(out, "\"steady_turning_reached\": false") && strstr(out, "steady turning is never reached"));
    // The manifest is read by tailbeat's own reader without a skipped row.
    char path[1300];
    snprintf(path, sizeof path, "%s/real/m.csv", d);
    tb_manifest m;
    CHECK_OK(tb_manifest_read(path, &m));
    CHECK(m.n == 72 && m.nerr == 0);
    int found = 0;
    for (size_t i = 0; i < m.n; i++)
        if (strcmp(m.trials[i].id, "a15_b20_1") == 0) {
            found = 1;
            CHECK_NEAR(m.trials[i].bias_deg, 20, 0);
            CHECK_NEAR(m.trials[i].freq_hz, 1, 0);
            CHECK(m.trials[i].kind == TB_TRIAL_TURN);
        }
    CHECK(found);
    tb_manifest_free(&m);
    // First row of Amp15Bias20/STATES1.txt, read independently with sscanf.
    char src[1300];
    snprintf(src, sizeof src, "%s/trainingData/Amp15Bias20/STATES1.txt", dir);
    FILE *f = fopen(src, "r");
    CHECK(f);
    double v[7];
    CHECK(fscanf(f, "%lf %lf %lf %lf %lf %lf %lf", &v[0], &v[1], &v[2], &v[3], &v[4], &v[5], &v[6]) == 7);
    fclose(f);
    snprintf(path, sizeof path, "%s/real/traj/a15_b20_1.csv", d);
    tb_traj tr;
    CHECK_OK(tb_traj_read(path, &tr));
    CHECK_NEAR(tr.col[TB_COL_T][0], v[0], 1e-9);
    CHECK_NEAR(tr.col[TB_COL_U][0], v[1], 1e-9);
    CHECK_NEAR(tr.col[TB_COL_V][0], v[2], 1e-9);
    CHECK_NEAR(tr.col[TB_COL_R][0], v[3], 1e-9);
    CHECK_NEAR(tr.col[TB_COL_PSI][0], v[4], 1e-9);
    CHECK_NEAR(tr.col[TB_COL_X][0], v[5], 1e-9);
    CHECK_NEAR(tr.col[TB_COL_Y][0], v[6], 1e-9);
    double b;
    CHECK_OK(tb_traj_meta_num(&tr, "bias_deg", NAN, &b));
    CHECK_NEAR(b, 20, 0);
    CHECK(strstr(tb_traj_meta(&tr, "synthetic"), "false"));
    // README: positive bias turns clockwise (negative yaw rate).
    CHECK(tr.col[TB_COL_PSI][tr.n - 1] < tr.col[TB_COL_PSI][0]);
    tb_traj_free(&tr);
    // Refuses to write inside the source data.
    CHECK(tb_test_sh("%s import tanlab %s -o %s/trainingData/tmp-never/m.csv 2>/dev/null", tb_test_bin(), dir, dir) == 1);
    CHECK(tb_test_sh("test ! -e %s/trainingData/tmp-never", dir) == 0);
    return 0;
}

// A whole-trajectory fit on real trials (bias 20 and 40, amplitude 15)
// lowers the position error of the paper's coefficients, with finite SEs.
static int test_slow_import_tanlab_identify(void)
{
    char dir[1100], out[16384];
    if (!tanlab_dir(dir, sizeof dir)) SKIP("../shared/real/tanlab-koopman not found (set TB_SHARED)");
    const char *d = tb_test_tmpdir();
    CHECK(tb_test_sh("%s import tanlab %s -o %s/m.csv --amp 15 --bias 20,40 >/dev/null", tb_test_bin(), dir, d) == 0);
    char path[1300];
    snprintf(path, sizeof path, "%s/m.csv", d);
    tb_manifest m;
    CHECK_OK(tb_manifest_read(path, &m));
    CHECK(m.n == 4);
    tb_traj tr[4];
    tb_target_traj tt[4];
    tb_robot rb = tb_robot_default();
    double ss0 = 0, n0 = 0;
    for (size_t i = 0; i < m.n; i++) {
        CHECK_OK(tb_traj_read(m.trials[i].source, &tr[i]));
        tt[i] = (tb_target_traj){&tr[i], tb_pattern_deg(m.trials[i].bias_deg, m.trials[i].amp_deg, 1), m.trials[i].t_start_s, NAN, TB_ALIGN_PATH};
        double *xs = malloc(tr[i].n * sizeof *xs), *ys = malloc(tr[i].n * sizeof *ys);
        tb_model_opts mo = tb_model_opts_default();
        CHECK_OK(tb_predict_traj(&rb, &mo, &tt[i], 1e-7, xs, ys));
        for (size_t k = 0; k < tr[i].n; k++) {
            if (isnan(xs[k])) continue;
            ss0 += pow(xs[k] - tr[i].col[TB_COL_X][k], 2) + pow(ys[k] - tr[i].col[TB_COL_Y][k], 2);
            n0++;
        }
        free(xs);
        free(ys);
    }
    double rms0 = sqrt(ss0 / n0);
    tb_fit_opts o = tb_fit_opts_default();
    CHECK_OK(tb_fit_opts_add(&o, "hydro.cd"));
    CHECK_OK(tb_fit_opts_add(&o, "hydro.kd"));
    CHECK_OK(tb_fit_opts_add(&o, "tail.depth"));
    o.rtol = 1e-7;
    tb_fit_result r;
    CHECK_OK(tb_fit(&rb, &o, NULL, 0, tt, m.n, &r, NULL));
    fprintf(stderr, "  real data: position RMS %.4f m with the paper's robot, %.4f m fitted (cd %.3g+-%.2g, kd %.3g+-%.2g, "
                    "depth %.3g+-%.2g m)\n", rms0, r.rms_pos_m, r.value[0], r.se[0], r.value[1], r.se[1], r.value[2], r.se[2]);
    CHECK(r.rms_pos_m < 0.8 * rms0);
    for (int k = 0; k < 3; k++) CHECK(isfinite(r.se[k]) && r.se[k] > 0);
    for (size_t i = 0; i < m.n; i++) tb_traj_free(&tr[i]);
    tb_manifest_free(&m);
    (void)out;
    return 0;
}

// A folder without Amp<A>Bias<B> subfolders is refused with a message (it
// crashed: the manifest's output handle was cleaned up without being opened),
// and an --amp or --bias that no folder has is an error, not a silent gap.
static int test_import_tanlab_bad_dir_and_filter(void)
{
    const char *d = tb_test_tmpdir();
    char out[2048];
    CHECK(tb_test_sh("mkdir -p %s/src/empty/trainingData %s/src/fake/trainingData/Amp15Bias20", d, d) == 0);
    CHECK(tb_test_sh("%s import tanlab %s/src/empty -o %s/o1/m.csv 2>%s/err", tb_test_bin(), d, d, d) == 1);
    CHECK(tb_test_capture(out, sizeof out, "cat %s/err", d) == 0 && strstr(out, "no Amp<A>Bias<B> folders"));
    CHECK(tb_test_sh("printf '0 0.1 0 0 0 0 0\\n0.1 0.1 0 0 0 0.01 0\\n0.2 0.1 0 0 0 0.02 0\\n' "
                     "> %s/src/fake/trainingData/Amp15Bias20/STATES1.txt", d) == 0);
    CHECK(tb_test_sh("%s import tanlab %s/src/fake -o %s/o2/m.csv >/dev/null 2>&1", tb_test_bin(), d, d) == 0);
    CHECK(tb_test_sh("%s import tanlab %s/src/fake -o %s/o3/m.csv --amp 15,51 >/dev/null 2>%s/err", tb_test_bin(), d, d, d) == 1);
    CHECK(tb_test_capture(out, sizeof out, "cat %s/err", d) == 0 && strstr(out, "--amp 51: no Amp<A>Bias<B> folder"));
    CHECK(tb_test_sh("%s import tanlab %s/src/fake -o %s/o4/m.csv --bias 25 >/dev/null 2>/dev/null", tb_test_bin(), d, d) == 1);
    // Folder names are decimal: "Amp0x0fBias20" or "AmpinfBias20" is not a
    // pattern (sscanf's %lf took both), so only the one real folder is read.
    CHECK(tb_test_sh("mkdir -p %s/src/fake/trainingData/Amp0x0fBias20 %s/src/fake/trainingData/AmpinfBias20 && "
                     "cp %s/src/fake/trainingData/Amp15Bias20/STATES1.txt %s/src/fake/trainingData/Amp0x0fBias20/ && "
                     "cp %s/src/fake/trainingData/Amp15Bias20/STATES1.txt %s/src/fake/trainingData/AmpinfBias20/",
                     d, d, d, d, d, d) == 0);
    CHECK(tb_test_sh("%s import tanlab %s/src/fake -o %s/o5/m.csv >/dev/null 2>&1", tb_test_bin(), d, d) == 0);
    CHECK(tb_test_capture(out, sizeof out, "grep -vc '^#' %s/o5/m.csv", d) == 0);
    CHECK(atoi(out) == 2); // the header and the Amp15Bias20 trial
    return 0;
}

// identify fit on real trials, as a user runs it: the fit meets CVODE
// failures on the way (penalised), and each one leaked the flag name SUNDIALS
// allocates (seen under SAN=1 as a non-zero exit).
static int test_import_tanlab_fit_cli(void)
{
    char dir[1100], out[16384];
    if (!tanlab_dir(dir, sizeof dir)) SKIP("../shared/real/tanlab-koopman not found (set TB_SHARED)");
    const char *d = tb_test_tmpdir();
    CHECK(tb_test_sh("%s import tanlab %s -o %s/m.csv --amp 15 --bias 20 >/dev/null 2>&1", tb_test_bin(), dir, d) == 0);
    CHECK(tb_test_capture(out, sizeof out, "%s identify fit %s/m.csv --params hydro.cd,hydro.kd --json 2>/dev/null", tb_test_bin(),
                          d) == 0);
    CHECK(strstr(out, "\"trajectories\": 2"));
    return 0;
}
