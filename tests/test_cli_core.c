// The physics commands run as a user runs them: exit codes, JSON contract,
// errors that name the file or option, no half-written outputs.
#include <sys/stat.h>

#include "harness.h"

static int exists(const char *p)
{
    struct stat sb;
    return stat(p, &sb) == 0;
}

static int test_cli_steady_json_contract(void)
{
    static char out[8192];
    int rc = tb_test_capture(out, sizeof out, "%s steady --bias-deg 20 --amp-deg 15 --freq-hz 0.9 --json", tb_test_bin());
    CHECK(rc == 0);
    CHECK_NEAR(tb_test_json_num(out, "radius_m"), 0.275, 0.005);
    CHECK(tb_test_json_num(out, "period_s") > 0);
    CHECK(tb_test_json_num(out, "speed_mps") > 0);
    CHECK(tb_test_json_num(out, "beta0_rad") > 0);
    CHECK(isfinite(tb_test_json_num(out, "thrust_n")));
    CHECK(strstr(out, "\"straight\": false"));
    rc = tb_test_capture(out, sizeof out, "%s steady --bias-deg 0 --amp-deg 15 --freq-hz 0.9 --json", tb_test_bin());
    CHECK(rc == 0);
    CHECK(strstr(out, "\"radius_m\": null") && strstr(out, "\"straight\": true"));
    CHECK_NEAR(tb_test_json_num(out, "thrust_n"), 0.755e-3, 0.01 * 0.755e-3);
    rc = tb_test_capture(out, sizeof out, "%s steady --bias-deg 0 --amp-deg 15 --freq-hz 0.9 --no-body-motion --json",
                         tb_test_bin());
    CHECK(rc == 0);
    CHECK_NEAR(tb_test_json_num(out, "thrust_n"), 1.188e-3, 0.01 * 1.188e-3);
    rc = tb_test_capture(out, sizeof out, "%s steady --bias-deg 20 --amp-deg 15 --freq-hz 0.9 --drag adapted --lift bias --json 2>&1",
                         tb_test_bin());
    CHECK(rc == 1 && strstr(out, "identify"));
    return 0;
}

static int test_cli_bad_usage_and_input(void)
{
    static char out[8192];
    const char *b = tb_test_bin();
    CHECK(tb_test_capture(out, sizeof out, "%s 2>&1", b) == 2);
    CHECK(tb_test_capture(out, sizeof out, "%s frobnicate 2>&1", b) == 2);
    CHECK(tb_test_capture(out, sizeof out, "%s steady --bias-deg 20 2>&1", b) == 2);
    CHECK(tb_test_capture(out, sizeof out, "%s steady --bias-deg x --amp-deg 15 --freq-hz 1 2>&1", b) == 2);
    CHECK(strstr(out, "--bias-deg"));
    CHECK(tb_test_capture(out, sizeof out, "%s steady --bias-deg 20 --amp-deg 15 --freq-hz 0 2>&1", b) == 1);
    CHECK(strstr(out, "frequency"));
    CHECK(tb_test_capture(out, sizeof out, "%s steady --bias-deg 20 --amp-deg 95 --freq-hz 1 2>&1", b) == 1);
    CHECK(tb_test_capture(out, sizeof out, "%s steady --bias-deg nan --amp-deg 15 --freq-hz 1 2>&1", b) == 2);
    CHECK(tb_test_capture(out, sizeof out, "%s steady --bias-deg 20 --amp-deg 15 --freq-hz 1 --drag sticky 2>&1", b) == 2);
    CHECK(tb_test_capture(out, sizeof out, "%s steady --help", b) == 0 && strstr(out, "usage"));
    // A robot file with a typo is an error naming the file and line.
    char ini[700], traj[700];
    snprintf(ini, sizeof ini, "%s/r.ini", tb_test_tmpdir());
    snprintf(traj, sizeof traj, "%s/t.csv", tb_test_tmpdir());
    CHECK(tb_test_write(ini, "[body]\nmass = 0.3\n[tail]\nlenght = 0.08\n") == 0);
    CHECK(tb_test_capture(out, sizeof out, "%s sim --bias-deg 20 --amp-deg 15 --freq-hz 1 --robot %s -o %s 2>&1", b, ini, traj) == 1);
    CHECK(strstr(out, "r.ini:4") && strstr(out, "lenght"));
    CHECK(!exists(traj)); // nothing half-written
    CHECK(tb_test_write(ini, "[body]\nmass = -1\n") == 0);
    CHECK(tb_test_capture(out, sizeof out, "%s steady --bias-deg 20 --amp-deg 15 --freq-hz 1 --robot %s 2>&1", b, ini) == 1);
    CHECK(strstr(out, "r.ini:2") && strstr(out, "mass must be > 0"));
    return 0;
}

static int test_cli_sim_writes_trajectory(void)
{
    char traj[700];
    snprintf(traj, sizeof traj, "%s/t.csv", tb_test_tmpdir());
    CHECK(tb_test_sh("%s sim --bias-deg 30 --amp-deg 15 --freq-hz 1 --t-end 20 --dt 0.05 -o %s", tb_test_bin(), traj) == 0);
    tb_traj tr;
    CHECK_OK(tb_traj_read(traj, &tr));
    CHECK(tr.n == 401);
    CHECK(tr.col[TB_COL_PSI] && tr.col[TB_COL_U] && tr.col[TB_COL_ALPHA] && tr.col[TB_COL_BETA] && tr.col[TB_COL_FHX]);
    CHECK(tb_traj_meta(&tr, "synthetic") != NULL);
    double bias;
    CHECK_OK(tb_traj_meta_num(&tr, "bias_deg", NAN, &bias));
    CHECK_NEAR(bias, 30, 0);
    // Tail angle follows (25) exactly: alpha(t) = bias + amp sin(2 pi f t).
    for (size_t i = 0; i < tr.n; i++) {
        double t = tr.col[TB_COL_T][i];
        CHECK_NEAR(tr.col[TB_COL_ALPHA][i], (30 + 15 * sin(2 * M_PI * t)) * M_PI / 180, 1e-8);
    }
    // Starts from rest at the origin; positive bias turns clockwise once the
    // start-up transient (an initial counter-clockwise swing) is over.
    CHECK_NEAR(tr.col[TB_COL_X][0], 0, 0);
    CHECK(tr.col[TB_COL_PSI][tr.n - 1] < 0);
    tb_traj_free(&tr);
    return 0;
}

// Velocity columns of sim agree with differentiated positions (independent check
// of the kinematics and of the current handling: u, v are ground velocities).
static int test_sim_kinematics_with_current(void)
{
    tb_robot rb = tb_robot_default();
    tb_pattern p = tb_pattern_deg(20, 15, 1);
    tb_model_opts o = tb_model_opts_default();
    o.fx.current_vx_mps = 0.01;
    o.fx.current_vy_mps = -0.005;
    tb_model m;
    CHECK_OK(tb_model_init(&m, &rb, &p, &o));
    tb_sim_opts so = tb_sim_opts_default();
    so.t1_s = 10;
    so.dt_out_s = 0.001;
    so.rtol = 1e-10;
    so.atol = 1e-12;
    tb_traj tr;
    CHECK_OK(tb_simulate(&m, &so, &tr));
    for (size_t i = 1000; i + 1 < tr.n; i += 997) {
        double dx = (tr.col[TB_COL_X][i + 1] - tr.col[TB_COL_X][i - 1]) / 0.002;
        double dy = (tr.col[TB_COL_Y][i + 1] - tr.col[TB_COL_Y][i - 1]) / 0.002;
        double psi = tr.col[TB_COL_PSI][i];
        double u = cos(psi) * dx + sin(psi) * dy, v = -sin(psi) * dx + cos(psi) * dy;
        CHECK_NEAR(tr.col[TB_COL_U][i], u, 1e-5);
        CHECK_NEAR(tr.col[TB_COL_V][i], v, 1e-5);
    }
    tb_traj_free(&tr);
    // With a current, the steady orbit is the still-water orbit carried along:
    // the periodic body-frame state relative to the water is unchanged.
    tb_steady a, b;
    CHECK_OK(tb_steady_solve(&m, NULL, &a));
    CHECK_OK(tb_model_init(&m, &rb, &p, NULL));
    CHECK_OK(tb_steady_solve(&m, NULL, &b));
    CHECK_NEAR(a.period_s, b.period_s, 1e-6 * b.period_s);
    CHECK_NEAR(a.radius_m, b.radius_m, 1e-5 * b.radius_m);
    CHECK_NEAR(a.drift_vx_mps, 0.01, 0);
    CHECK_NEAR(a.drift_vy_mps, -0.005, 0);
    // A clock running fast by `scale` shortens recorded periods by 1/scale.
    o = tb_model_opts_default();
    o.fx.timebase_scale = 1.03;
    CHECK_OK(tb_model_init(&m, &rb, &p, &o));
    CHECK_OK(tb_steady_solve(&m, NULL, &a));
    CHECK_NEAR(a.period_s, b.period_s / 1.03, 1e-6 * b.period_s);
    CHECK_NEAR(a.radius_m, b.radius_m, 1e-6 * b.radius_m);
    return 0;
}

static int test_cli_sweep_outputs(void)
{
    const char *d = tb_test_tmpdir();
    CHECK(tb_test_sh("%s sweep -o %s/sw --points 5 2>/dev/null", tb_test_bin(), d) == 0);
    char p[800];
    snprintf(p, sizeof p, "%s/sw/fig7_8_forward_amplitude.csv", d);
    FILE *f = fopen(p, "r");
    CHECK(f);
    char line[512];
    int rows = 0, ok = 1;
    while (fgets(line, sizeof line, f)) {
        double b, a, fr, th, th0, sp, sp0;
        if (sscanf(line, "%lf,%lf,%lf,%lf,%lf,%lf,%lf", &b, &a, &fr, &th, &th0, &sp, &sp0) == 7) {
            rows++;
            if (!(th0 > th && sp0 > sp)) ok = 0; // ignoring body motion over-estimates (Sec 3.4)
            if (a == 15) CHECK_NEAR(th, 0.755e-3, 0.01 * 0.755e-3);
        }
    }
    fclose(f);
    CHECK(rows == 5 && ok);
    const char *svgs[] = {"fig4a", "fig5b", "fig6a", "fig7b", "fig8a", "fig9c"};
    for (size_t i = 0; i < sizeof svgs / sizeof svgs[0]; i++) {
        snprintf(p, sizeof p, "%s/sw/%s.svg", d, svgs[i]);
        CHECK(exists(p));
    }
    return 0;
}

// A sweep point that fails does not lose the others. With --aoa-drag -1,0 the
// drag coefficient C_D - a0^2 turns negative above a0 = sqrt(C_D) (27.1 deg),
// so the bias sweep loses its last points and nothing else: every other point
// must be solved, and solved as a lone steady state from rest solves it.
static int test_sweep_keeps_points_around_a_failure(void)
{
    static tb_sweep sw;
    tb_robot rb = tb_robot_default();
    tb_model_opts mo = tb_model_opts_default();
    mo.fx.aoa_cd1 = -1;
    tb_sweep_opts so = tb_sweep_opts_default();
    so.points = 5;
    tb_status st = tb_sweep_run(&rb, &mo, &so, &sw);
    CHECK(st == TB_ERR_INPUT);
    CHECK(strstr(tb_last_error(), "2 of 35") && strstr(tb_last_error(), "bias 32.5 deg"));
    const double a_max = sqrt(rb.cd) * 180 / M_PI;
    int nfail = 0;
    for (int s = 0; s < TB_SWEEP_NSERIES; s++) {
        CHECK(sw.n[s] == 5);
        for (int k = 0; k < 5; k++) {
            const tb_sweep_point *p = &sw.p[s][k];
            int fail = s == TB_SWEEP_BIAS && p->bias_deg > a_max;
            nfail += fail;
            CHECK((p->status != TB_OK) == fail && p->status_nobody == TB_OK);
            if (fail) {
                CHECK(isnan(p->s.radius_m) && isnan(p->s.period_s) && strstr(p->error, "negative"));
                continue;
            }
            tb_pattern pat = tb_pattern_deg(p->bias_deg, p->amp_deg, p->freq_hz);
            tb_model m;
            tb_steady lone;
            CHECK_OK(tb_model_init(&m, &rb, &pat, &mo));
            CHECK_OK(tb_steady_solve(&m, NULL, &lone));
            CHECK_NEAR(p->s.speed_mps, lone.speed_mps, 1e-5 * lone.speed_mps);
            if (!lone.straight) CHECK_NEAR(p->s.radius_m, lone.radius_m, 1e-5 * lone.radius_m);
        }
    }
    CHECK(nfail == 2 && sw.nfailed == 2);
    // Solver failures (too few Newton iterations): whatever fails is marked, the rest kept.
    so.steady.max_iter = 9;
    st = tb_sweep_run(&rb, NULL, &so, &sw);
    CHECK((st == TB_ERR_SOLVER) == (sw.nfailed > 0) && (st == TB_OK || st == TB_ERR_SOLVER));
    for (int s = 0; s < TB_SWEEP_NSERIES; s++)
        for (int k = 0; k < sw.n[s]; k++) {
            const tb_sweep_point *p = &sw.p[s][k];
            CHECK(p->status == TB_OK ? isfinite(p->s.speed_mps) : isnan(p->s.speed_mps) && strstr(p->error, "converge"));
        }
    return 0;
}

// The same through the command: every file written, the failed patterns named
// on stderr and empty in the CSV, exit status 1.
static int test_cli_sweep_partial_failure(void)
{
    static char out[16384];
    const char *d = tb_test_tmpdir();
    int rc = tb_test_capture(out, sizeof out, "%s sweep -o %s/sw --points 5 --aoa-drag -1,0 2>&1 >/dev/null", tb_test_bin(), d);
    CHECK(rc == 1);
    CHECK(strstr(out, "bias 32.5 deg, amplitude 15 deg, 0.9 Hz failed") && strstr(out, "bias 40 deg, amplitude 15 deg, 0.9 Hz failed"));
    CHECK(!strstr(out, "bias 25 deg, amplitude 15 deg, 0.9 Hz failed"));
    char p[800], line[512];
    static const char *const csv[] = {"fig4_bias", "fig5_amplitude", "fig6_frequency", "fig7_8_forward_amplitude",
                                      "fig7_8_forward_frequency"};
    for (size_t i = 0; i < sizeof csv / sizeof csv[0]; i++) {
        snprintf(p, sizeof p, "%s/sw/%s.csv", d, csv[i]);
        FILE *f = fopen(p, "r");
        CHECK(f);
        int rows = 0, full = 0, empty = 0;
        while (fgets(line, sizeof line, f)) {
            double v[7];
            if (line[0] == '#' || line[0] == 'b') continue;
            rows++;
            int n = sscanf(line, "%lf,%lf,%lf,%lf,%lf,%lf,%lf", &v[0], &v[1], &v[2], &v[3], &v[4], &v[5], &v[6]);
            if (n == 7 && isfinite(v[3]) && isfinite(v[4])) full++;
            else if (n == 3 && strstr(line, ",,,,")) empty++;
        }
        fclose(f);
        CHECK(rows == 5);
        CHECK(i == 0 ? full == 3 && empty == 2 : full == 5);
    }
    static const char *const svg[] = {"fig4a", "fig4b", "fig5a", "fig6b", "fig7a", "fig8b", "fig9a", "fig9c"};
    for (size_t i = 0; i < sizeof svg / sizeof svg[0]; i++) {
        snprintf(p, sizeof p, "%s/sw/%s.svg", d, svg[i]);
        CHECK(exists(p));
    }
    // The bias figure draws the three solved points only.
    snprintf(p, sizeof p, "%s/sw/fig4a.svg", d);
    CHECK(tb_test_capture(out, sizeof out, "grep -o '<circle' %s | wc -l", p) == 0 && atoi(out) == 3);
    return 0;
}

// Number lists and sizes are read whole: an extra number, an empty field or
// trailing text is an error, never dropped (--from 1,2,3,4,5,6,7 must not
// start from the first six, --roi 1,,2 not skip the empty field, --size
// 640x480x3 not render 640x480).
static int test_cli_number_lists_are_read_whole(void)
{
    static char out[8192];
    const char *b = tb_test_bin(), *p = "--bias-deg 10 --amp-deg 20 --freq-hz 1 --t-end 0.2";
    CHECK(tb_test_capture(out, sizeof out, "%s sim %s --from 1,2,3,4,5,6,7 2>&1", b, p) == 2);
    CHECK(strstr(out, "--from") && strstr(out, "more than 6"));
    CHECK(tb_test_capture(out, sizeof out, "%s sim %s --from 1,,2,3,4,5,6 2>&1", b, p) == 2);
    CHECK(strstr(out, "empty field 2"));
    CHECK(tb_test_capture(out, sizeof out, "%s sim %s --from 1,2,3,4,5,6, 2>&1", b, p) == 2);
    CHECK(tb_test_capture(out, sizeof out, "%s sim %s --from 1,2 2>&1", b, p) == 2);
    CHECK(tb_test_capture(out, sizeof out, "%s sim %s --from 0.5,0,0,0.1,0,0 2>&1", b, p) == 0);
    CHECK(strstr(out, "\n0,0.5,0,0,0.1,0,0,"));
    CHECK(tb_test_capture(out, sizeof out, "%s steady --bias-deg 10 --amp-deg 20 --freq-hz 1 --current 0.1,0.2,0.3 2>&1", b) == 2);
    CHECK(tb_test_capture(out, sizeof out, "%s track x.mp4 --roi 1,2,,3,4,5,6 2>&1", b) == 2);
    CHECK(strstr(out, "--roi") && strstr(out, "empty field 3"));
    CHECK(tb_test_capture(out, sizeof out, "%s render x.csv -o x.mp4 --size 640x480x3 2>&1", b) == 2);
    CHECK(strstr(out, "--size"));
    CHECK(tb_test_capture(out, sizeof out, "%s calib --points x.csv --image-size 640x480px -o x.ini 2>&1", b) == 2);
    return 0;
}

// A missing option value or a misspelt option: the message says which, in the
// "tailbeat CMD:" form, and not "unknown option" for a known one (not getopt's
// "steady: option '--bias-deg' requires an argument" followed by
// "tailbeat steady: unknown option").
static int test_cli_missing_option_value_message(void)
{
    static char out[8192];
    const char *b = tb_test_bin();
    CHECK(tb_test_capture(out, sizeof out, "%s steady --amp-deg 20 --freq-hz 1 --bias-deg 2>&1", b) == 2);
    CHECK(strstr(out, "tailbeat steady: option '--bias-deg' requires an argument"));
    CHECK(!strstr(out, "unknown option") && strstr(out, "tailbeat steady --help"));
    CHECK(tb_test_capture(out, sizeof out, "%s sim --dtt 3 2>&1", b) == 2);
    CHECK(strstr(out, "tailbeat sim: unrecognized option '--dtt'"));
    CHECK(tb_test_capture(out, sizeof out, "%s render x.csv -o x.mp4 --fps 2>&1", b) == 2);
    CHECK(strstr(out, "tailbeat render: option '--fps' requires an argument"));
    return 0;
}

// An output interval longer than the run is refused: it would write a one-row
// "trajectory" (the initial state only), which orbit and render then refuse.
static int test_sim_output_interval_longer_than_run(void)
{
    static char out[8192];
    CHECK(tb_test_capture(out, sizeof out, "%s sim --bias-deg 10 --amp-deg 20 --freq-hz 1 --dt 100 2>&1", tb_test_bin()) == 1);
    CHECK(strstr(out, "output interval 100 s is longer than the run"));
    CHECK(tb_test_capture(out, sizeof out, "%s sim --bias-deg 10 --amp-deg 20 --freq-hz 1 --dt 30 2>&1", tb_test_bin()) == 0);
    CHECK(strstr(out, "\n30,"));
    return 0;
}

// -o onto something that is not a regular file: a FIFO (or /dev/null) is
// written in place and a symbolic link is followed: a temporary-and-rename
// would replace the FIFO and the link with plain files (and, as root,
// /dev/null with a file).
static int test_cli_output_fifo_and_symlink(void)
{
    const char *d = tb_test_tmpdir(), *b = tb_test_bin();
    const char *p = "--bias-deg 10 --amp-deg 20 --freq-hz 1 --t-end 1";
    char fifo[700], link[700], real[700];
    snprintf(fifo, sizeof fifo, "%s/fifo", d);
    snprintf(link, sizeof link, "%s/link.csv", d);
    snprintf(real, sizeof real, "%s/real.csv", d);
    CHECK(tb_test_sh("mkfifo %s", fifo) == 0);
    CHECK(tb_test_sh("(timeout 20 cat %s > %s/got.csv) & %s sim %s -o %s; rc=$?; wait; exit $rc", fifo, d, b, p, fifo) == 0);
    struct stat sb;
    CHECK(lstat(fifo, &sb) == 0 && S_ISFIFO(sb.st_mode));
    CHECK(tb_test_sh("grep -q '^1,' %s/got.csv", d) == 0);
    CHECK(tb_test_sh("touch %s && ln -s real.csv %s", real, link) == 0);
    CHECK(tb_test_sh("%s sim %s -o %s", b, p, link) == 0);
    CHECK(lstat(link, &sb) == 0 && S_ISLNK(sb.st_mode));
    CHECK(stat(real, &sb) == 0 && sb.st_size > 100);
    // (Not tried on /dev/null itself: a regression would replace it.)
    return 0;
}

// sweep -o - (stdout everywhere else) must not create a directory named "-".
static int test_cli_sweep_output_dash(void)
{
    static char out[4096];
    const char *d = tb_test_tmpdir();
    CHECK(tb_test_capture(out, sizeof out, "cd %s && %s sweep -o - --points 2 2>&1", d, tb_test_bin()) == 2);
    CHECK(strstr(out, "-o needs a directory"));
    char path[700];
    snprintf(path, sizeof path, "%s/-", d);
    CHECK(!exists(path));
    return 0;
}

// Every subcommand reports a misspelt option or a missing value once, naming
// the option, with exit status 2: no second "unknown option" line after
// getopt_long's own message.
static int test_cli_bad_option_reported_once(void)
{
    static char out[8192];
    const char *b = tb_test_bin();
    static const char *const cmds[] = {
        "steady", "sim", "sweep", "orbit x.csv", "track x.mp4", "calib", "render x.csv", "batch m.csv",
        "compare s.csv", "identify adapt t.csv", "report d", "import tanlab d", "discover m.csv", "synth", "design m.csv",
    };
    for (size_t k = 0; k < sizeof cmds / sizeof cmds[0]; k++) {
        int rc = tb_test_capture(out, sizeof out, "%s %s --bogus-opt 2>&1 >/dev/null", b, cmds[k]);
        const char *first = strstr(out, "--bogus-opt");
        bool once = first && !strstr(first + 1, "--bogus-opt") && !strstr(out, "unknown option");
        if (rc != 2 || !once) fprintf(stderr, "  %s: rc %d: %s\n", cmds[k], rc, out);
        CHECK(rc == 2 && once);
        // A known option without its value: named once too.
        rc = tb_test_capture(out, sizeof out, "%s %s -o 2>&1 >/dev/null", b, cmds[k]);
        once = strstr(out, "'o'") && !strstr(out, "unknown option");
        if (rc != 2 || !once) fprintf(stderr, "  %s -o: rc %d: %s\n", cmds[k], rc, out);
        CHECK(rc == 2 && once);
    }
    return 0;
}

// A bad option value is reported once, naming the option, and a value out of
// range always says so (--rtol 0 says why it exits 2; --alpha x says "not a
// finite number", not also "must be in (0, 1)").
static int test_cli_bad_option_value_reported_once(void)
{
    static char out[8192];
    const char *b = tb_test_bin();
    static const struct { const char *args, *opt; } cases[] = {
        {"steady --bias-deg 20 --amp-deg 15 --freq-hz 0.9 --rtol 0", "--rtol"},
        {"compare s.csv --rtol -1", "--rtol"},
        {"compare s.csv --rtol x", "--rtol"},
        {"discover m.csv --alpha x", "--alpha"},
        {"discover m.csv --alpha 2", "--alpha"},
        {"discover m.csv --max-duration x", "--max-duration"},
        {"batch m.csv -o o --min-revolutions x", "--min-revolutions"},
        {"identify fit m.csv --pattern 1,x,3", "--pattern"},
        {"identify fit m.csv --pattern 1,2", "--pattern"},
        {"identify fit m.csv --pos-sd x", "--pos-sd"},
        {"identify fit m.csv --rtol 0", "--rtol"},
        {"track v.mp4 --threshold x", "--threshold"},
        {"track v.mp4 --max-speed 0", "--max-speed"},
        {"track v.mp4 --lost-after x", "--lost-after"},
        {"calib --rim v.mp4 -o c.ini --diameter-m x", "--diameter-m"},
        {"calib --checkerboard v.mp4 -o c.ini --square-mm x", "--square-mm"},
        {"synth --effect none -o d --seed -1", "--seed"}, // strtoull() wraps -1
        {"synth --effect none -o d --seed 99999999999999999999999", "--seed"},
    };
    for (size_t k = 0; k < sizeof cases / sizeof cases[0]; k++) {
        int rc = tb_test_capture(out, sizeof out, "%s %s 2>&1 >/dev/null", b, cases[k].args);
        const char *first = strstr(out, cases[k].opt);
        const char *nl = strchr(out, '\n'); // one line
        bool once = first && !strstr(first + 1, cases[k].opt) && nl && !nl[1];
        if (rc != 2 || !once) fprintf(stderr, "  %s: rc %d: %s\n", cases[k].args, rc, out);
        CHECK(rc == 2 && once);
    }
    return 0;
}

// A robot file that cannot be used is bad input (exit 1) in every command
// that takes --robot, as in steady; compare, identify and report said 2.
static int test_cli_robot_file_error_is_input(void)
{
    static char out[8192];
    const char *b = tb_test_bin(), *d = tb_test_tmpdir();
    char ini[700];
    snprintf(ini, sizeof ini, "%s/bad.ini", d);
    CHECK(tb_test_write(ini, "[body]\nmass = -1\n") == 0);
    static const char *const cmds[] = {"steady --bias-deg 20 --amp-deg 15 --freq-hz 0.9", "sweep -o x", "compare s.csv",
                                       "identify fit m.csv", "report d", "discover m.csv"};
    for (size_t k = 0; k < sizeof cmds / sizeof cmds[0]; k++) {
        int rc = tb_test_capture(out, sizeof out, "cd %s && %s %s --robot %s 2>&1", d, b, cmds[k], ini);
        if (rc != 1 || !strstr(out, "bad.ini:2")) fprintf(stderr, "  %s: rc %d: %s\n", cmds[k], rc, out);
        CHECK(rc == 1 && strstr(out, "bad.ini:2"));
    }
    return 0;
}
