// Identification: the paper's Table 2 -> (29)-(30), closed-loop recovery of
// known coefficients from model-generated summaries and trajectories.
#include "harness.h"

static tb_status model_steady(const tb_robot *rb, tb_model_opts o, double b, double a, double f, tb_steady *s)
{
    tb_pattern p = tb_pattern_deg(b, a, f);
    tb_model m;
    tb_status st = tb_model_init(&m, rb, &p, &o);
    return st ? st : tb_steady_solve(&m, NULL, s);
}

// Sec 4.1: least squares on Table 2 gives the printed coefficients.
static int test_identify_adapt_table2(void)
{
    const tb_adapt_row t2[] = {{20, 0.2231, 1.129e-3}, {30, 0.2112, 1.174e-3}, {40, 0.2712, 1.282e-3}};
    tb_adapt_law law;
    CHECK_OK(tb_adapt_fit(t2, 3, &law));
    CHECK_NEAR(law.cd0, 0.1936, 0.00005);
    CHECK_NEAR(law.cd1, 0.1412, 0.00005);
    CHECK_NEAR(law.kd0_kgm2, 9.655e-4, 0.0005e-4);
    CHECK_NEAR(law.kd1_kgm2, 4.383e-4, 0.0005e-4);
    CHECK(law.cd1_se > 0 && law.kd1_se_kgm2 > 0 && law.n == 3);
    // The standard error of a slope: closed form s / sqrt(Sxx).
    double a[3], xm = 0, sxx = 0, rss = 0;
    for (int i = 0; i < 3; i++) { a[i] = t2[i].bias_deg * M_PI / 180; xm += a[i] / 3; }
    for (int i = 0; i < 3; i++) {
        sxx += (a[i] - xm) * (a[i] - xm);
        double r = t2[i].kd_kgm2 - law.kd0_kgm2 - law.kd1_kgm2 * a[i];
        rss += r * r;
    }
    CHECK_NEAR(law.kd1_se_kgm2, sqrt(rss / 1) / sqrt(sxx), 1e-12);
    // Two equal biases cannot identify a slope.
    const tb_adapt_row same[] = {{20, 0.2, 1e-3}, {-20, 0.21, 1e-3}};
    CHECK(tb_adapt_fit(same, 2, &law) == TB_ERR_INPUT);
    return 0;
}

// The CLI on a TABLE file, as docs/formats.md specifies.
static int test_identify_adapt_cli(void)
{
    const char *d = tb_test_tmpdir();
    char path[700], out[4096];
    snprintf(path, sizeof path, "%s/table2.csv", d);
    CHECK(tb_test_write(path, "bias_deg,cd,kd\n20,0.2231,1.129e-3\n30,0.2112,1.174e-3\n40,0.2712,1.282e-3\n") == 0);
    CHECK(tb_test_capture(out, sizeof out, "%s identify adapt %s --json", tb_test_bin(), path) == 0);
    CHECK_NEAR(tb_test_json_num(out, "cd0"), 0.1936, 0.00005);
    CHECK_NEAR(tb_test_json_num(out, "cd1"), 0.1412, 0.00005);
    CHECK_NEAR(tb_test_json_num(out, "kd0"), 9.655e-4, 0.0005e-4);
    CHECK_NEAR(tb_test_json_num(out, "kd1"), 4.383e-4, 0.0005e-4);
    CHECK(tb_test_json_num(out, "cd1_se") > 0);
    CHECK(tb_test_write(path, "bias_deg,cd,kd\n20,0.2231,x\n") == 0);
    CHECK(tb_test_sh("%s identify adapt %s --json >/dev/null 2>%s/err", tb_test_bin(), path, d) == 1);
    CHECK(tb_test_capture(out, sizeof out, "cat %s/err", d) == 0 && strstr(out, "table2.csv:2"));
    // A negative drag coefficient (a sign slip) is named, not fitted.
    CHECK(tb_test_write(path, "bias_deg,cd,kd\n20,0.2231,1.129e-3\n30,-0.2112,1.174e-3\n40,0.2712,1.282e-3\n") == 0);
    CHECK(tb_test_sh("%s identify adapt %s --json >/dev/null 2>%s/err", tb_test_bin(), path, d) == 1);
    CHECK(tb_test_capture(out, sizeof out, "cat %s/err", d) == 0 && strstr(out, "table2.csv:3: need cd > 0"));
    return 0;
}

// Sec 3.2 closed loop: radius, period and beta0 made by the model with the
// paper's coefficients; the fit from a distant start recovers them.
static int test_identify_reference_closed_loop(void)
{
    tb_robot truth = tb_robot_default();
    tb_steady s;
    CHECK_OK(model_steady(&truth, tb_model_opts_default(), 20, 15, 0.9, &s));
    tb_target_steady t = {tb_pattern_deg(20, 15, 0.9), s.radius_m, NAN, s.period_s, NAN, s.beta0_rad, NAN};
    tb_robot start = truth;
    start.cd = 0.30;
    start.cl_beta = 3.0;
    start.kd_kgm2 = 8e-4;
    tb_fit_result r;
    tb_robot fitted;
    CHECK_OK(tb_identify_reference(&start, TB_LIFT_BETA, &t, &r, &fitted));
    CHECK_NEAR(fitted.cd, 0.2231, 0.2231 * 1e-4);
    CHECK_NEAR(fitted.cl_beta, 4.50, 4.50 * 1e-4);
    CHECK_NEAR(fitted.kd_kgm2, 11.29e-4, 11.29e-4 * 1e-4);
    CHECK(r.nparam == 3 && r.dof == 0 && r.rms < 1e-6);
    return 0;
}

// Sec 4.1 closed loop: summaries at biases 20, 30, 40 made with the adapted
// model; per-bias fits with C_Lbeta fixed then (29)-(30) recover the law, and
// the per-bias table equals the law evaluated at each bias.
static int test_identify_adapt_closed_loop(void)
{
    tb_robot truth = tb_robot_default();
    tb_model_opts ad = tb_model_opts_default();
    ad.drag = TB_DRAG_ADAPTED;
    const double biases[3] = {20, 30, 40};
    tb_target_steady t[3];
    for (int i = 0; i < 3; i++) {
        tb_steady s;
        CHECK_OK(model_steady(&truth, ad, biases[i], 15, 0.9, &s));
        t[i] = (tb_target_steady){tb_pattern_deg(biases[i], 15, 0.9), s.radius_m, NAN, s.period_s, NAN, NAN, NAN};
    }
    tb_adapt_row table[3];
    tb_adapt_law law;
    tb_robot out;
    CHECK_OK(tb_identify_adapt(&truth, TB_LIFT_BETA, t, 3, table, &law, &out));
    for (int i = 0; i < 3; i++) {
        double a = biases[i] * M_PI / 180;
        CHECK_NEAR(table[i].cd, truth.cd0 + truth.cd1 * a * a, 1e-5);
        CHECK_NEAR(table[i].kd_kgm2, truth.kd0_kgm2 + truth.kd1_kgm2 * a, 1e-8);
    }
    CHECK_NEAR(law.cd0, 0.1936, 1e-4);
    CHECK_NEAR(law.cd1, 0.1412, 1e-4);
    CHECK_NEAR(law.kd0_kgm2, 9.655e-4, 1e-7);
    CHECK_NEAR(law.kd1_kgm2, 4.383e-4, 1e-7);
    CHECK_NEAR(out.cd0, law.cd0, 0);
    return 0;
}

// A simulated trial as a tracker gives it: `truth` under mo swimming pattern
// p for t1 s from rest in the water at (x0, 0) with heading psi0, sampled
// at 10 Hz, positions only, with noise of sd per coordinate.
static int id_tracked_traj(const tb_robot *truth, const tb_model_opts *mo, tb_pattern p, double t1, double x0, double psi0,
                           double sd, unsigned long long *rng, tb_traj *tr)
{
    tb_model m;
    CHECK_OK(tb_model_init(&m, truth, &p, mo));
    tb_sim_opts so = tb_sim_opts_default();
    so.t1_s = t1;
    so.dt_out_s = 0.1;
    so.has_y0 = true;
    memset(so.y0, 0, sizeof so.y0);
    so.y0[0] = x0;
    so.y0[2] = psi0;
    const double cx = mo->fx.current_vx_mps, cy = mo->fx.current_vy_mps;
    so.y0[3] = cos(psi0) * cx + sin(psi0) * cy; // at rest in the water
    so.y0[4] = -sin(psi0) * cx + cos(psi0) * cy;
    CHECK_OK(tb_simulate(&m, &so, tr));
    for (size_t i = 0; i < tr->n; i++) {
        tr->col[TB_COL_X][i] += sd * tb_test_normal(rng);
        tr->col[TB_COL_Y][i] += sd * tb_test_normal(rng);
    }
    for (int c = TB_COL_PSI; c < TB_NCOL; c++) { free(tr->col[c]); tr->col[c] = NULL; }
    return 0;
}

// General fit on whole trajectories: a drag coefficient and a water current
// recovered from noisy simulated trajectories (positions only, no heading),
// with standard errors consistent with the noise.
static int test_identify_fit_trajectories(void)
{
    tb_robot truth = tb_robot_default();
    truth.cd = 0.26;
    tb_model_opts mo = tb_model_opts_default();
    mo.fx.current_vx_mps = 0.004;
    const double biases[2] = {25, -30};
    tb_traj tr[2];
    tb_target_traj tt[2];
    unsigned long long rng = 42;
    const double sd = 0.002;
    for (int k = 0; k < 2; k++) {
        tb_pattern p = tb_pattern_deg(biases[k], 15, 0.9);
        if (id_tracked_traj(&truth, &mo, p, 20, 0, 0, sd, &rng, &tr[k])) return 1;
        tt[k] = (tb_target_traj){&tr[k], p, 0, NAN, TB_ALIGN_PATH};
    }
    tb_fit_opts o = tb_fit_opts_default();
    CHECK_OK(tb_fit_opts_add(&o, "hydro.cd"));
    CHECK_OK(tb_fit_opts_add(&o, "effect.current_vx"));
    o.pos_sd_m = sd;
    o.rtol = 1e-7;
    o.starts = 2;
    tb_robot start = tb_robot_default();
    tb_fit_result r;
    CHECK_OK(tb_fit(&start, &o, NULL, 0, tt, 2, &r, NULL));
    fprintf(stderr, "  cd %.5f +- %.5f, vx %.5f +- %.5f, rms %.4f m, fit %.2f %%\n", r.value[0], r.se[0], r.value[1],
            r.se[1], r.rms_pos_m, r.fit_pct);
    CHECK(r.converged);
    CHECK(fabs(r.value[0] - 0.26) < 4 * r.se[0] + 1e-4);
    CHECK(fabs(r.value[1] - 0.004) < 4 * r.se[1] + 1e-5);
    CHECK(r.se[0] > 0 && r.se[0] < 0.01);
    // The residual reduces to the noise (sd per coordinate)
    CHECK(r.rms_pos_m < 2.0 * sd && r.rms_pos_m > 0.5 * sd);
    CHECK(r.fit_pct > 95);
    CHECK(fabs(r.corr[0][1]) <= 1 && r.corr[0][0] > 0.999);
    for (int k = 0; k < 2; k++) tb_traj_free(&tr[k]);
    return 0;
}

// Trajectories that start at unknown headings, in a current, on a clock
// that runs slow: the rigid alignment turns the path through the water and
// not the current's drift (turning both would give the fitted current in
// the model's frame: 0.003 m/s instead of 0.005 here). The truth is
// recovered within 4 SE, and the Jacobian by sensitivities (the timebase's
// column by forward differences, as it moves the output grid) gives the
// same estimates and SEs (within 2 %) as forward differences of whole
// simulations.
static int test_identify_fit_trajectories_current_heading_jacobians(void)
{
    tb_robot truth = tb_robot_default();
    truth.cd = 0.26;
    tb_model_opts mo = tb_model_opts_default();
    mo.fx.current_vx_mps = 0.003;
    mo.fx.current_vy_mps = -0.004;
    mo.fx.timebase_scale = 1.03;
    const double biases[3] = {25, -30, 40}, psi0[3] = {1.2, -2.4, 0.4};
    tb_traj tr[3];
    tb_target_traj tt[3];
    unsigned long long rng = 7;
    const double sd = 0.002;
    for (int k = 0; k < 3; k++) {
        tb_pattern p = tb_pattern_deg(biases[k], 15, 0.9);
        if (id_tracked_traj(&truth, &mo, p, 15, 0.3 * k, psi0[k], sd, &rng, &tr[k])) return 1;
        tt[k] = (tb_target_traj){&tr[k], p, 0, NAN, TB_ALIGN_PATH};
    }
    tb_fit_opts o = tb_fit_opts_default();
    CHECK_OK(tb_fit_opts_add(&o, "hydro.cd"));
    CHECK_OK(tb_fit_opts_add(&o, "effect.current_vx"));
    CHECK_OK(tb_fit_opts_add(&o, "effect.current_vy"));
    CHECK_OK(tb_fit_opts_add(&o, "effect.timebase"));
    o.pos_sd_m = sd;
    tb_robot start = tb_robot_default();
    tb_fit_result r[2];
    const double want[4] = {0.26, 0.003, -0.004, 1.03};
    for (int fd = 0; fd < 2; fd++) {
        // The reference: forward differences on a tighter integration (at
        // 1e-8 their SEs are 2 % off the converged values, the sensitivities' 1 %).
        o.jacobian_fd = fd;
        o.rtol = fd ? 1e-10 : 1e-8;
        CHECK_OK(tb_fit(&start, &o, NULL, 0, tt, 3, &r[fd], NULL));
        fprintf(stderr, "  %s: cd %.5f +- %.5f, current (%.5f, %.5f) +- (%.5f, %.5f), timebase %.5f +- %.5f, %d iterations, "
                        "%ld simulations for Jacobians\n",
                r[fd].jacobian, r[fd].value[0], r[fd].se[0], r[fd].value[1], r[fd].value[2], r[fd].se[1], r[fd].se[2],
                r[fd].value[3], r[fd].se[3], r[fd].iterations, r[fd].jacobian_sims);
        CHECK(r[fd].converged);
        CHECK(r[fd].jacobian_fallbacks == 0);
        for (int j = 0; j < 4; j++) CHECK(r[fd].se[j] > 0 && fabs(r[fd].value[j] - want[j]) < 4 * r[fd].se[j]);
        CHECK(r[fd].rms_pos_m < 1.5 * sd && r[fd].rms_pos_m > 0.5 * sd); // down to the noise
    }
    CHECK(strcmp(r[0].jacobian, "sensitivities") == 0 && strcmp(r[1].jacobian, "finite differences") == 0);
    // One thread gives the same fit to the last bit (each trajectory writes
    // its own rows).
    tb_fit_result r1;
    o.jacobian_fd = false;
    o.rtol = 1e-8;
    o.threads = 1;
    CHECK_OK(tb_fit(&start, &o, NULL, 0, tt, 3, &r1, NULL));
    for (int j = 0; j < 4; j++) CHECK(r1.value[j] == r[0].value[j] && r1.se[j] == r[0].se[j]);
    CHECK(r1.iterations == r[0].iterations && r1.cost == r[0].cost);
    for (int j = 0; j < 4; j++) {
        CHECK(fabs(r[0].value[j] - r[1].value[j]) < 0.1 * r[1].se[j]);
        CHECK(fabs(r[0].se[j] / r[1].se[j] - 1) < 0.02);
    }
    for (int k = 0; k < 3; k++) tb_traj_free(&tr[k]);
    return 0;
}

// Bounds hold, several starts, and SD weighting on a summary over a sweep.
static int test_slow_identify_fit_bounds_starts(void)
{
    tb_robot truth = tb_robot_default();
    const double biases[4] = {15, 25, 35, 45};
    tb_target_steady t[4];
    for (int i = 0; i < 4; i++) {
        tb_steady s;
        CHECK_OK(model_steady(&truth, tb_model_opts_default(), biases[i], 15, 0.9, &s));
        t[i] = (tb_target_steady){tb_pattern_deg(biases[i], 15, 0.9), s.radius_m, 0.01, s.period_s, 1.0, NAN, NAN};
    }
    tb_fit_opts o = tb_fit_opts_default();
    CHECK_OK(tb_fit_opts_add(&o, "hydro.cd"));
    CHECK_OK(tb_fit_opts_add(&o, "hydro.kd"));
    o.weight = TB_WEIGHT_SD;
    o.starts = 2;
    tb_robot start = truth;
    start.cd = 0.15;
    start.kd_kgm2 = 2e-3;
    tb_fit_result r;
    CHECK_OK(tb_fit(&start, &o, t, 4, NULL, 0, &r, NULL));
    CHECK_NEAR(r.value[0], 0.2231, 1e-4);
    CHECK_NEAR(r.value[1], 11.29e-4, 1e-7);
    CHECK(r.dof == 6 && r.fit_pct > 99.9);
    // An upper bound below the truth: the estimate stays inside it.
    o.hi[0] = 0.2;
    o.weight = TB_WEIGHT_RELATIVE;
    o.starts = 1;
    CHECK_OK(tb_fit(&start, &o, t, 4, NULL, 0, &r, NULL));
    CHECK(r.value[0] < 0.2 && r.value[0] > 0.19);
    CHECK(r.rms > 1e-3);
    // Unknown parameter and too little data are errors.
    tb_fit_opts bad = tb_fit_opts_default();
    CHECK(tb_fit_opts_add(&bad, "hydro.colour") == TB_ERR_INPUT);
    CHECK_OK(tb_fit_opts_add(&bad, "hydro.cd"));
    CHECK_OK(tb_fit_opts_add(&bad, "hydro.kd"));
    CHECK_OK(tb_fit_opts_add(&bad, "hydro.cl_beta"));
    t[0].beta0_rad = NAN;
    CHECK(tb_fit(&start, &bad, t, 1, NULL, 0, &r, NULL) == TB_ERR_INPUT);
    CHECK(strstr(tb_last_error(), "not enough data"));
    return 0;
}

// A parameter that ends on its bound has no linearised standard error (the
// bound transform's slope is 0 there): it is reported as null with a note,
// never as 0. NaN bounds and empty intervals are usage errors.
static int test_identify_fit_se_at_bound_cli(void)
{
    const char *d = tb_test_tmpdir();
    char path[700], out[8192];
    snprintf(path, sizeof path, "%s/two.csv", d);
    CHECK(tb_test_write(path, "bias_deg,amp_deg,freq_hz,n,radius_m,radius_sd_m,period_s,period_sd_s\n"
                              "20,20,1,3,0.3,0.01,50,1\n30,20,1,3,0.25,0.01,45,1\n") == 0);
    // The data want C_D near 0.2; a lower bound of 0.5 pins it there.
    CHECK(tb_test_capture(out, sizeof out, "%s identify fit %s --params hydro.cd --bounds hydro.cd=0.5:1 --json", tb_test_bin(),
                          path) == 0);
    CHECK(strstr(out, "\"params_se\": {\n      \"hydro.cd\": null"));
    CHECK(strstr(out, "at a bound"));
    CHECK(tb_test_sh("%s identify fit %s --params hydro.cd --bounds hydro.cd=nan:1 >/dev/null 2>&1", tb_test_bin(), path) == 2);
    CHECK(tb_test_sh("%s identify fit %s --params hydro.cd --bounds hydro.cd=1:0.1 >/dev/null 2>&1", tb_test_bin(), path) == 2);
    return 0;
}

// identify fit on a manifest: a bad row is named and skipped and the exit
// status says so (it was 0, the fit silently made on fewer trials).
static int test_identify_fit_manifest_bad_row_exit_status(void)
{
    const char *d = tb_test_tmpdir();
    CHECK(tb_test_sh("%s synth --effect none --seed 3 --patterns 2 --duration 5 -o %s/c 2>/dev/null", tb_test_bin(), d) == 0);
    CHECK(tb_test_sh("echo 'gone,20,20,1,0,0,trials/gone.csv,p1,turn' >> %s/c/manifest.csv", d) == 0);
    char out[16384];
    CHECK(tb_test_capture(out, sizeof out, "%s identify fit %s/c/manifest.csv --params hydro.cd --json 2>%s/err", tb_test_bin(), d,
                          d) == 1);
    CHECK(strstr(out, "\"trajectories\": 4"));  // the full design: 2 patterns, both turn directions
    CHECK(tb_test_capture(out, sizeof out, "cat %s/err", d) == 0 && strstr(out, "trial 'gone' skipped"));
    return 0;
}

// identify fit --jacobian: the JSON says how the Jacobian was had; a bad
// choice, or the option on another subcommand, is a usage error.
static int test_identify_fit_jacobian_option(void)
{
    const char *d = tb_test_tmpdir();
    CHECK(tb_test_sh("%s synth --effect none --seed 4 --patterns 1 --duration 4 -o %s/c 2>/dev/null", tb_test_bin(), d) == 0);
    char out[16384];
    CHECK(tb_test_capture(out, sizeof out, "%s identify fit %s/c/manifest.csv --params hydro.cd --json 2>/dev/null", tb_test_bin(), d) == 0);
    CHECK(strstr(out, "\"jacobian\": \"sensitivities\""));
    CHECK(strstr(out, "\"jacobian_fallbacks\": 0"));
    CHECK(tb_test_capture(out, sizeof out, "%s identify fit %s/c/manifest.csv --params hydro.cd --jacobian fd --json 2>/dev/null",
                          tb_test_bin(), d) == 0);
    CHECK(strstr(out, "\"jacobian\": \"finite differences\""));
    CHECK(tb_test_sh("%s identify fit %s/c/manifest.csv --params hydro.cd --jacobian exact 2>%s/err", tb_test_bin(), d, d) == 2);
    CHECK(tb_test_capture(out, sizeof out, "cat %s/err", d) == 0 && strstr(out, "--jacobian must be 'sens' or 'fd', got 'exact'"));
    CHECK(tb_test_sh("%s identify table %s/c/manifest.csv --jacobian fd 2>%s/err", tb_test_bin(), d, d) == 2);
    CHECK(tb_test_capture(out, sizeof out, "cat %s/err", d) == 0 && strstr(out, "--jacobian is for 'identify fit'"));
    return 0;
}

// A fit that fails leaves an existing -o FILE as it was (it was replaced by
// an empty file); a fit with skipped trials still writes its result.
static int test_identify_fit_failure_keeps_output(void)
{
    const char *d = tb_test_tmpdir();
    char path[700], out[4096];
    snprintf(path, sizeof path, "%s/fwd.csv", d);
    CHECK(tb_test_write(path, "bias_deg,amp_deg,freq_hz,n,radius_m,radius_sd_m,period_s,period_sd_s\n0,20,1,3,,,,\n") == 0);
    CHECK(tb_test_sh("echo '{\"earlier\": 1}' > %s/res.json", d) == 0);
    CHECK(tb_test_sh("%s identify fit %s --params hydro.cd --json -o %s/res.json 2>/dev/null", tb_test_bin(), path, d) == 1);
    CHECK(tb_test_capture(out, sizeof out, "cat %s/res.json", d) == 0 && strstr(out, "\"earlier\": 1"));
    CHECK(tb_test_sh("ls %s | grep -q tmp", d) != 0);
    return 0;
}

// identify table --biases and compare --adapt-biases with a bias the sweep does
// not have: an error and a named note, not a law fitted to the others silently.
static int test_identify_biases_not_in_sweep(void)
{
    const char *d = tb_test_tmpdir();
    char path[700], out[32768];
    snprintf(path, sizeof path, "%s/three.csv", d);
    CHECK(tb_test_write(path, "bias_deg,amp_deg,freq_hz,n,radius_m,radius_sd_m,period_s,period_sd_s\n"
                              "20,20,1,3,0.3,0.01,50,1\n30,20,1,3,0.25,0.01,45,1\n40,20,1,3,0.2,0.01,40,1\n") == 0);
    CHECK(tb_test_sh("%s identify table %s --biases 20,30,55 --json >/dev/null 2>%s/err", tb_test_bin(), path, d) == 1);
    CHECK(tb_test_capture(out, sizeof out, "cat %s/err", d) == 0 && strstr(out, "--biases 55: no row of the bias sweep"));
    CHECK(tb_test_sh("%s identify table %s --biases 20,40 --json >/dev/null 2>&1", tb_test_bin(), path) == 0);
    CHECK(tb_test_capture(out, sizeof out, "%s compare %s --adapt-biases 20,30,55 --json", tb_test_bin(), path) == 0);
    CHECK(strstr(out, "requested bias 55 not in the sweep"));
    return 0;
}

// Number lists on the command line (identify --biases, compare --adapt-biases,
// import --amp): an empty list or item is a usage error with a message (it
// exited 2 without one, or compare silently used every bias).
static int test_cli_number_lists(void)
{
    const char *d = tb_test_tmpdir();
    char path[700], out[2048];
    snprintf(path, sizeof path, "%s/three.csv", d);
    CHECK(tb_test_write(path, "bias_deg,amp_deg,freq_hz,n,radius_m,radius_sd_m,period_s,period_sd_s\n"
                              "20,20,1,3,0.3,0.01,50,1\n30,20,1,3,0.25,0.01,45,1\n40,20,1,3,0.2,0.01,40,1\n") == 0);
    CHECK(tb_test_sh("%s identify table %s --biases , 2>%s/err", tb_test_bin(), path, d) == 2);
    CHECK(tb_test_capture(out, sizeof out, "cat %s/err", d) == 0 && strstr(out, "--biases: empty field 1"));
    CHECK(tb_test_sh("%s identify table %s --biases 20,30, 2>%s/err", tb_test_bin(), path, d) == 2);
    CHECK(tb_test_capture(out, sizeof out, "cat %s/err", d) == 0 && strstr(out, "trailing comma"));
    CHECK(tb_test_sh("%s compare %s --adapt-biases , >/dev/null 2>&1", tb_test_bin(), path) == 2);
    CHECK(tb_test_sh("%s import tanlab %s --amp 15,,20 -o %s/m.csv 2>%s/err", tb_test_bin(), d, d, d) == 2);
    CHECK(tb_test_capture(out, sizeof out, "cat %s/err", d) == 0 && strstr(out, "--amp: empty field 2"));
    CHECK(tb_test_sh("%s identify reference %s --pattern 20,20,1 >/dev/null 2>&1", tb_test_bin(), path) == 0);
    return 0;
}
