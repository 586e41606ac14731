// Comparator: summaries made by one model variant are matched exactly by that
// variant and not by the others; the adapted_bias law is recovered; forward
// swimming from rest picks the drag law it was made with.
#include "harness.h"

typedef struct cmp_pat { double b, a, f; } cmp_pat;
static const cmp_pat CMP_PATTERNS[] = {
    {15, 15, 0.9}, {20, 15, 0.9}, {25, 15, 0.9}, {30, 15, 0.9}, {40, 15, 0.9}, // bias sweep
    {20, 10, 0.9}, {20, 20, 0.9},                                              // amplitude
    {20, 15, 0.7}, {20, 15, 1.1},                                              // frequency
};
#define CMP_NPAT (sizeof CMP_PATTERNS / sizeof CMP_PATTERNS[0])

// A summary made by `robot` under model options `o` (SD 2 % of the value).
static tb_status make_summary(const tb_robot *rb, tb_model_opts o, tb_summary *s)
{
    s->n = CMP_NPAT;
    s->rows = calloc(CMP_NPAT, sizeof *s->rows);
    for (size_t i = 0; i < CMP_NPAT; i++) {
        tb_pattern p = tb_pattern_deg(CMP_PATTERNS[i].b, CMP_PATTERNS[i].a, CMP_PATTERNS[i].f);
        tb_model m;
        tb_steady st;
        tb_status rc = tb_model_init(&m, rb, &p, &o);
        if (rc == TB_OK) rc = tb_steady_solve(&m, NULL, &st);
        if (rc) return rc;
        tb_summary_row *r = &s->rows[i];
        r->bias_deg = CMP_PATTERNS[i].b;
        r->amp_deg = CMP_PATTERNS[i].a;
        r->freq_hz = CMP_PATTERNS[i].f;
        r->n = 6;
        r->radius_m = st.radius_m;
        r->radius_sd_m = 0.02 * st.radius_m;
        r->period_s = st.period_s;
        r->period_sd_s = 0.02 * st.period_s;
        r->speed_mps = r->beta0_rad = NAN;
    }
    return TB_OK;
}

static int test_compare_closed_loop_fixed_beta(void)
{
    tb_robot rb = tb_robot_default();
    tb_summary s;
    CHECK_OK(make_summary(&rb, tb_model_opts_default(), &s));
    tb_compare_opts o = tb_compare_opts_default();
    o.curve_points = 4;
    tb_compare c;
    CHECK_OK(tb_compare_run(&s, NULL, 0, &o, &c));
    CHECK_NEAR(c.sw.ref_bias_deg, 20, 0);
    CHECK_NEAR(c.sw.ref_amp_deg, 15, 0);
    CHECK_NEAR(c.sw.ref_freq_hz, 0.9, 0);
    const tb_compare_variant *fb = &c.v[TB_VAR_FIXED_BETA];
    CHECK(fb->present && fb->n == CMP_NPAT);
    CHECK(fb->sweep_n[0] == 5 && fb->sweep_n[1] == 3 && fb->sweep_n[2] == 3);
    CHECK(fb->rms_rel < 1e-6);
    CHECK(c.best == TB_VAR_FIXED_BETA);
    // The others are wrong by amounts well above the solver's accuracy.
    CHECK(c.v[TB_VAR_ADAPTED_BETA].present && c.v[TB_VAR_ADAPTED_BETA].rms_rel > 1e-3);
    CHECK(c.v[TB_VAR_FIXED_BIAS].rms_rel > 1e-3);
    // adapted_bias identified from the bias sweep (5 biases).
    CHECK(c.v[TB_VAR_ADAPTED_BIAS].present && c.nbias_table == 5);
    // Relative error definition on one row, independently.
    const tb_compare_row *q = &c.v[TB_VAR_FIXED_BIAS].rows[1];
    CHECK_NEAR(q->radius_rel, (q->radius_model_m - q->radius_m) / q->radius_m, 1e-15);
    CHECK(fb->curve[0].n == 4 && isfinite(fb->curve[0].radius_m[3]));
    tb_compare_free(&c);
    tb_summary_free(&s);
    return 0;
}

// Data made with lift (31) and a known adaptation law: compare identifies the
// law (Sec 4.2) and adapted_bias wins with a near-zero error.
static int test_slow_compare_identifies_bias_law(void)
{
    tb_robot truth = tb_robot_default();
    truth.cd0_bias = 0.20;
    truth.cd1_bias = 0.12;
    truth.kd0_bias_kgm2 = 1.0e-3;
    truth.kd1_bias_kgm2 = 3.0e-4;
    tb_model_opts mo = tb_model_opts_default();
    mo.lift = TB_LIFT_BIAS;
    mo.drag = TB_DRAG_ADAPTED;
    tb_summary s;
    CHECK_OK(make_summary(&truth, mo, &s));
    tb_compare_opts o = tb_compare_opts_default();
    o.curve_points = 0;
    tb_compare c;
    CHECK_OK(tb_compare_run(&s, NULL, 0, &o, &c));
    CHECK(c.v[TB_VAR_ADAPTED_BIAS].present);
    CHECK_NEAR(c.bias_law.cd0, 0.20, 2e-4);
    CHECK_NEAR(c.bias_law.cd1, 0.12, 2e-4);
    CHECK_NEAR(c.bias_law.kd0_kgm2, 1.0e-3, 2e-7);
    CHECK_NEAR(c.bias_law.kd1_kgm2, 3.0e-4, 2e-7);
    CHECK(c.best == TB_VAR_ADAPTED_BIAS);
    CHECK(c.v[TB_VAR_ADAPTED_BIAS].rms_rel < 1e-4);
    tb_compare_free(&c);
    // Only one bias in the bias sweep: the variant is absent, with a reason.
    tb_summary one = {3, s.rows + 4}; // rows 4..6: bias 40 and the amplitude sweep at bias 20
    one.rows = calloc(3, sizeof *one.rows);
    one.rows[0] = s.rows[1];
    one.rows[1] = s.rows[5];
    one.rows[2] = s.rows[6];
    CHECK_OK(tb_compare_run(&one, NULL, 0, &o, &c));
    CHECK(!c.v[TB_VAR_ADAPTED_BIAS].present && strstr(c.v[TB_VAR_ADAPTED_BIAS].note, "absent"));
    tb_compare_free(&c);
    tb_summary_free(&one);
    tb_summary_free(&s);
    return 0;
}

// Writes a noisy forward-swimming trajectory made by `o` (positions only).
static tb_status write_forward(const char *path, tb_model_opts o, double t_start, unsigned long long seed)
{
    tb_robot rb = tb_robot_default();
    tb_pattern p = tb_pattern_deg(0, 15, 0.9);
    tb_model m;
    tb_status st = tb_model_init(&m, &rb, &p, &o);
    if (st) return st;
    tb_sim_opts so = tb_sim_opts_default();
    so.t1_s = 30;
    so.dt_out_s = 0.1;
    tb_traj sim, tr;
    if ((st = tb_simulate(&m, &so, &sim))) return st;
    tb_traj_init(&tr, 0);
    // The robot rests at (0.3, 0.2), heading 60 deg, until t_start.
    double c = cos(M_PI / 3), s = sin(M_PI / 3);
    for (double t = 0; t < t_start - 1e-9; t += 0.1) {
        double row[TB_NCOL] = {t, 0.3 + 0.001 * tb_test_normal(&seed), 0.2 + 0.001 * tb_test_normal(&seed)};
        tb_traj_push(&tr, row);
    }
    for (size_t i = 0; i < sim.n; i++) {
        double x = sim.col[TB_COL_X][i], y = sim.col[TB_COL_Y][i];
        double row[TB_NCOL] = {t_start + sim.col[TB_COL_T][i], 0.3 + c * x - s * y + 0.001 * tb_test_normal(&seed),
                               0.2 + s * x + c * y + 0.001 * tb_test_normal(&seed)};
        tb_traj_push(&tr, row);
    }
    tb_traj_set_meta(&tr, "synthetic", "true (tailbeat tests: forward swimming, adapted drag)");
    tb_traj_set_meta_num(&tr, "bias_deg", 0);
    tb_traj_set_meta_num(&tr, "amp_deg", 15);
    tb_traj_set_meta_num(&tr, "freq_hz", 0.9);
    tb_traj_set_meta_num(&tr, "t_start", t_start);
    st = tb_traj_save(path, &tr);
    tb_traj_free(&tr);
    tb_traj_free(&sim);
    return st;
}

// Fig 11: a forward trajectory made with the adapted drag (C_D 0.1936 at
// bias 0) is matched by adapted_beta to the noise level, and fixed_beta
// (C_D 0.2231) is visibly worse. End to end through the CLI, with plots.
static int test_compare_forward_cli(void)
{
    const char *d = tb_test_tmpdir();
    char fwd[700], sum[700], out[65536];
    snprintf(fwd, sizeof fwd, "%s/forward.csv", d);
    snprintf(sum, sizeof sum, "%s/summary.csv", d);
    tb_model_opts ad = tb_model_opts_default();
    ad.drag = TB_DRAG_ADAPTED;
    CHECK_OK(write_forward(fwd, ad, 2.0, 9));
    tb_robot rb = tb_robot_default();
    tb_summary s;
    CHECK_OK(make_summary(&rb, tb_model_opts_default(), &s));
    CHECK_OK(tb_summary_save(sum, &s));
    tb_summary_free(&s);
    int rc = tb_test_capture(out, sizeof out, "%s compare %s --forward %s --curve-points 3 --json --plots %s/cmp", tb_test_bin(), sum,
                             fwd, d);
    CHECK(rc == 0);
    CHECK(strstr(out, "\"best\": \"fixed_beta\""));
    CHECK(strstr(out, "\"name\": \"adapted_bias\""));
    CHECK(strstr(out, "\"radius_model_m\""));
    // forward: adapted_beta's RMS error is at the 1 mm noise level, fixed_beta's far above it
    const char *f = strstr(out, "\"forward\"");
    CHECK(f);
    const char *fb = strstr(f, "\"fixed_beta\""), *ab = strstr(f, "\"adapted_beta\"");
    CHECK(fb && ab);
    double e_fixed = tb_test_json_num(fb, "rms_pos_m"), e_adapt = tb_test_json_num(ab, "rms_pos_m");
    fprintf(stderr, "  forward RMS: fixed %.4f m, adapted %.4f m\n", e_fixed, e_adapt);
    CHECK(e_adapt < 0.002);
    CHECK(e_fixed > 3 * e_adapt);
    // Aligned on the start instead (position at rest, heading from the first 10 cm): same verdict.
    CHECK(tb_test_capture(out, sizeof out, "%s compare %s --forward %s --curve-points 0 --no-plots --align start --json",
                          tb_test_bin(), sum, fwd) == 0);
    f = strstr(out, "\"forward\"");
    CHECK(f);
    double s_fixed = tb_test_json_num(strstr(f, "\"fixed_beta\""), "rms_pos_m");
    double s_adapt = tb_test_json_num(strstr(f, "\"adapted_beta\""), "rms_pos_m");
    fprintf(stderr, "  forward RMS aligned on the start: fixed %.4f m, adapted %.4f m\n", s_fixed, s_adapt);
    CHECK(s_adapt < 0.004 && s_fixed > 3 * s_adapt);
    CHECK(tb_test_sh("%s compare %s --align sideways 2>/dev/null", tb_test_bin(), sum) == 2);
    static const char *const files[] = {"compare.json", "compare.csv", "sweeps.csv", "forward.csv", "radius_bias.svg",
                                        "period_bias.svg", "radius_amp.svg", "period_freq.svg", "forward_x.svg",
                                        "forward_y.svg", "forward_path.svg", "forward_err.svg"};
    for (size_t i = 0; i < sizeof files / sizeof files[0]; i++) {
        char cmd[900];
        snprintf(cmd, sizeof cmd, "grep -q . %s/cmp/%s", d, files[i]);
        if (tb_test_sh("%s", cmd) != 0) { fprintf(stderr, "  missing or empty: %s\n", files[i]); return 1; }
    }
    CHECK(tb_test_sh("grep -q '<svg' %s/cmp/radius_bias.svg && grep -q 'measured (mean, SD)' %s/cmp/radius_bias.svg", d, d) == 0);
    // Bad input: a summary with a broken row is an error naming the line.
    CHECK(tb_test_write(sum, "bias_deg,amp_deg,freq_hz,n,radius_m,radius_sd_m,period_s,period_sd_s\n20,15,0.9,6,abc,0,60,1\n") == 0);
    CHECK(tb_test_sh("%s compare %s --json >/dev/null 2>%s/err", tb_test_bin(), sum, d) == 1);
    CHECK(tb_test_capture(out, sizeof out, "cat %s/err", d) == 0 && strstr(out, "summary.csv:2"));
    return 0;
}
