// The experiments layer end to end, as a user runs it: a synthetic campaign
// (trajectories simulated by the model with known coefficients, noise, random
// start pose and tail phase; labelled synthetic, truth beside it) through
// batch (-j 2 and GNU parallel), compare, identify and report, with bad rows
// and a failing trial on the way; the report checked in headless Chromium.
#include <sys/stat.h>

#include "harness.h"

typedef struct exp_pat { double b, a, f; int reps; } exp_pat;
static const exp_pat EXP_PATTERNS[] = {
    {20, 15, 0.9, 2}, {30, 15, 0.9, 2}, {40, 15, 0.9, 2}, // bias sweep
    {20, 10, 0.9, 2}, {20, 20, 0.9, 2},                   // amplitude sweep
    {20, 15, 0.7, 2}, {20, 15, 1.1, 2},                   // frequency sweep
};
#define EXP_NPAT (sizeof EXP_PATTERNS / sizeof EXP_PATTERNS[0])

// Writes one simulated trial: pose (x0, y0, psi0), tail phase, noise sd (m);
// positions only, as the LED tracker gives.
static tb_status exp_trial(const char *path, const tb_model_opts *mo, double b, double a, double f, double t1,
                           unsigned long long *rng, double sd)
{
    tb_robot rb = tb_robot_default();
    tb_pattern p = tb_pattern_deg(b, a, f);
    double phase_deg = 360 * tb_test_uniform(rng);
    p.phase_rad = phase_deg * M_PI / 180;
    tb_model m;
    tb_status st = tb_model_init(&m, &rb, &p, mo);
    if (st) return st;
    tb_sim_opts so = tb_sim_opts_default();
    so.t1_s = t1;
    so.dt_out_s = 0.1;
    tb_traj sim, tr;
    if ((st = tb_simulate(&m, &so, &sim))) return st;
    double x0 = 0.8 * tb_test_uniform(rng) - 0.4, y0 = 0.8 * tb_test_uniform(rng) - 0.4, th = 2 * M_PI * tb_test_uniform(rng);
    tb_traj_init(&tr, 0);
    for (size_t i = 0; i < sim.n; i++) {
        double x = sim.col[TB_COL_X][i], y = sim.col[TB_COL_Y][i];
        double row[TB_NCOL] = {sim.col[TB_COL_T][i], x0 + cos(th) * x - sin(th) * y + sd * tb_test_normal(rng),
                               y0 + sin(th) * x + cos(th) * y + sd * tb_test_normal(rng)};
        tb_traj_push(&tr, row);
    }
    tb_traj_set_meta(&tr, "synthetic", "true (tailbeat tests: model with the paper's Sec 3.2 coefficients, noise)");
    tb_traj_set_meta_num(&tr, "bias_deg", b);
    tb_traj_set_meta_num(&tr, "amp_deg", a);
    tb_traj_set_meta_num(&tr, "freq_hz", f);
    tb_traj_set_meta_num(&tr, "phase_deg", phase_deg);
    tb_traj_set_meta_num(&tr, "t_start", 0);
    st = tb_traj_save(path, &tr);
    tb_traj_free(&tr);
    tb_traj_free(&sim);
    return st;
}

// Makes DIR/manifest.csv (+ trajectories) and DIR/truth.csv (the model's
// steady radius and period of each pattern). With `bad`, adds rows that must
// be skipped and a trial that must fail.
static tb_status exp_campaign(const char *dir, bool bad)
{
    char path[900];
    snprintf(path, sizeof path, "%s/manifest.csv", dir);
    FILE *m = fopen(path, "w");
    snprintf(path, sizeof path, "%s/truth.csv", dir);
    FILE *t = fopen(path, "w");
    if (!m || !t) return tb_fail(TB_ERR_IO, "cannot write the campaign in %s", dir);
    fputs("# synthetic: true\ntrial,bias_deg,amp_deg,freq_hz,phase_deg,source,kind\n", m);
    fputs("# synthetic: true (truth of the campaign: steady state of the model, Sec 3.2 coefficients)\n"
          "bias_deg,amp_deg,freq_hz,radius_m,period_s\n", t);
    unsigned long long rng = 2024;
    tb_model_opts mo = tb_model_opts_default();
    tb_status st = TB_OK;
    for (size_t i = 0; i < EXP_NPAT && st == TB_OK; i++) {
        const exp_pat *p = &EXP_PATTERNS[i];
        for (int r = 1; r <= p->reps && st == TB_OK; r++) {
            char id[64];
            snprintf(id, sizeof id, "b%g_a%g_f%g_r%d", p->b, p->a, p->f, r);
            snprintf(path, sizeof path, "%s/%s.csv", dir, id);
            // long enough for more than one revolution at the slowest turn
            st = exp_trial(path, &mo, p->b, p->a, p->f, 150, &rng, 0.001);
            fprintf(m, "%s,%g,%g,%g,0,%s.csv,turn\n", id, p->b, p->a, p->f, id);
        }
        tb_robot rb = tb_robot_default();
        tb_pattern pt = tb_pattern_deg(p->b, p->a, p->f);
        tb_model md;
        tb_steady s;
        if (st == TB_OK && (st = tb_model_init(&md, &rb, &pt, &mo)) == TB_OK && (st = tb_steady_solve(&md, NULL, &s)) == TB_OK)
            fprintf(t, "%g,%g,%g,%.9g,%.9g\n", p->b, p->a, p->f, s.radius_m, s.period_s);
    }
    // Forward swimming from rest (Fig 11), made with the adapted drag.
    tb_model_opts ad = tb_model_opts_default();
    ad.drag = TB_DRAG_ADAPTED;
    snprintf(path, sizeof path, "%s/forward.csv", dir);
    if (st == TB_OK) st = exp_trial(path, &ad, 0, 15, 0.9, 25, &rng, 0.001);
    fputs("fwd,0,15,0.9,0,forward.csv,forward\n", m);
    if (bad) {
        snprintf(path, sizeof path, "%s/corrupt.csv", dir);
        tb_test_write(path, "t,x,y\n0,0,0\n0.1,0.01,0\n"); // too short for an orbit
        fputs("broken,25,15,0.9,0,corrupt.csv,turn\n", m);
        fputs("nofile,25,15,0.9,0,missing.csv,turn\n", m);
        fputs("b20_a15_f0.9_r1,25,15,0.9,0,forward.csv,turn\n", m); // duplicate id
        fputs("nan,abc,15,0.9,0,forward.csv,turn\n", m);
        fputs("wide,80,15,0.9,0,forward.csv,turn\n", m);           // outside the model's range
        fputs("clash/1,0,15,0.9,0,forward.csv,forward\n", m);      // file names: clash_1 twice
        fputs("clash_1,0,15,0.9,0,forward.csv,forward\n", m);
    }
    fclose(m);
    fclose(t);
    return st;
}

static tb_status exp_truth(const char *dir, tb_summary *s)
{
    // truth.csv has radius and period only: read it with the CSV reader used for summaries
    char path[900];
    snprintf(path, sizeof path, "%s/truth.csv", dir);
    FILE *f = fopen(path, "r");
    if (!f) return tb_fail(TB_ERR_IO, "%s: missing", path);
    s->n = 0;
    s->rows = calloc(EXP_NPAT, sizeof *s->rows);
    char line[512];
    while (fgets(line, sizeof line, f)) {
        tb_summary_row r;
        memset(&r, 0, sizeof r);
        if (sscanf(line, "%lf,%lf,%lf,%lf,%lf", &r.bias_deg, &r.amp_deg, &r.freq_hz, &r.radius_m, &r.period_s) == 5 && s->n < EXP_NPAT)
            s->rows[s->n++] = r;
    }
    fclose(f);
    return TB_OK;
}

static int no_tmp_files(const char *dir)
{
    return tb_test_sh("test -z \"$(find %s -name '*.tmp.*')\"", dir) == 0;
}

// batch -j 2: bad rows named and skipped, the failing trial reported and the
// rest carried on (exit 1); the summary matches the model's steady state;
// re-runs skip what is up to date and redo what changed.
static int test_experiments_batch(void)
{
    const char *d = tb_test_tmpdir();
    CHECK_OK(exp_campaign(d, true));
    char out[65536];
    int rc = tb_test_sh("%s batch %s/manifest.csv -j 2 -o %s/out 2>%s/log", tb_test_bin(), d, d, d);
    CHECK(rc == 1);
    CHECK(tb_test_capture(out, sizeof out, "cat %s/log", d) == 0);
    CHECK(strstr(out, "manifest.csv:") && strstr(out, "'nofile' skipped: source") && strstr(out, "not found"));
    CHECK(strstr(out, "duplicate id"));
    CHECK(strstr(out, "'nan' skipped") || strstr(out, "bias_deg"));
    CHECK(strstr(out, "'wide' skipped"));
    CHECK(strstr(out, "broken: FAILED"));
    CHECK(strstr(out, "'clash_1' skipped: its file name 'clash_1' is that of trial 'clash/1'"));
    CHECK(strstr(out, "18 trial(s): 17 run, 0 up to date, 1 failed; 5 manifest row(s) skipped; 8 group(s)"));
    CHECK(tb_test_sh("grep -q 'failed: broken' %s/out/errors.txt && grep -q \"skipped: .*'wide'\" %s/out/errors.txt", d, d) == 0);
    CHECK(tb_test_sh("grep -q '^broken,.*,failed,' %s/out/trials.csv", d) == 0);
    CHECK(no_tmp_files(d));
    // Summary: 7 turning groups (n = 2 each) + the forward one, against the truth.
    char path[900];
    snprintf(path, sizeof path, "%s/out/summary.csv", d);
    tb_summary s, truth;
    CHECK_OK(tb_summary_read(path, &s));
    CHECK_OK(exp_truth(d, &truth));
    CHECK(s.n == 8 && truth.n == EXP_NPAT);
    for (size_t i = 0; i < truth.n; i++) {
        const tb_summary_row *tr = &truth.rows[i], *m = NULL;
        for (size_t k = 0; k < s.n; k++)
            if (s.rows[k].bias_deg == tr->bias_deg && s.rows[k].amp_deg == tr->amp_deg && s.rows[k].freq_hz == tr->freq_hz) m = &s.rows[k];
        CHECK(m && m->n == 2);
        CHECK_NEAR(m->radius_m, tr->radius_m, 0.01 * tr->radius_m);
        CHECK_NEAR(m->period_s, tr->period_s, 0.01 * tr->period_s);
        CHECK(m->radius_sd_m >= 0 && m->radius_sd_m < 0.01 * tr->radius_m);
        // the SE of the mean of 2: their SD, never below the trials' own SEs (root mean square), over sqrt 2
        snprintf(path, sizeof path, "%s/out/trials.csv", d);
        tb_csv c;
        CHECK_OK(tb_csv_open(&c, path));
        double r[2], rse[2], p[2], pse[2];
        int k = 0;
        bool eof = false;
        while (tb_csv_next(&c, &eof) == TB_OK && !eof) {
            double b, a, f;
            tb_csv_num(&c, tb_csv_col(&c, "bias_deg"), true, &b);
            tb_csv_num(&c, tb_csv_col(&c, "amp_deg"), true, &a);
            tb_csv_num(&c, tb_csv_col(&c, "freq_hz"), true, &f);
            if (b != tr->bias_deg || a != tr->amp_deg || f != tr->freq_hz || k == 2) continue;
            tb_csv_num(&c, tb_csv_col(&c, "radius_m"), true, &r[k]);
            tb_csv_num(&c, tb_csv_col(&c, "radius_se_m"), true, &rse[k]);
            tb_csv_num(&c, tb_csv_col(&c, "period_s"), true, &p[k]);
            tb_csv_num(&c, tb_csv_col(&c, "period_se_s"), true, &pse[k]);
            k++;
        }
        tb_csv_close(&c);
        CHECK(k == 2);
        double rsd = fabs(r[0] - r[1]) / sqrt(2), psd = fabs(p[0] - p[1]) / sqrt(2); // SD of two values
        double rown = sqrt(0.5 * (rse[0] * rse[0] + rse[1] * rse[1])), pown = sqrt(0.5 * (pse[0] * pse[0] + pse[1] * pse[1]));
        CHECK_NEAR(m->radius_se_m, fmax(rsd, rown) / sqrt(2), 1e-6 * m->radius_se_m);
        CHECK_NEAR(m->period_se_s, fmax(psd, pown) / sqrt(2), 1e-6 * m->period_se_s);
    }
    tb_summary_free(&s);
    tb_summary_free(&truth);
    // Re-run: every good trial up to date, the failed one retried.
    CHECK(tb_test_sh("%s batch %s/manifest.csv -j 2 -o %s/out 2>%s/log2", tb_test_bin(), d, d, d) == 1);
    CHECK(tb_test_capture(out, sizeof out, "cat %s/log2", d) == 0);
    CHECK(strstr(out, "1 run, 16 up to date, 1 failed"));
    // A changed source is re-run; so is a trial whose settings changed (--bootstrap).
    CHECK(tb_test_sh("sleep 0.02; touch %s/b30_a15_f0.9_r2.csv", d) == 0);
    CHECK(tb_test_sh("%s batch %s/manifest.csv -o %s/out 2>%s/log3", tb_test_bin(), d, d, d) == 1);
    CHECK(tb_test_capture(out, sizeof out, "cat %s/log3", d) == 0 && strstr(out, "2 run, 15 up to date"));
    CHECK(tb_test_sh("%s batch %s/manifest.csv -o %s/out --bootstrap 50 --only b40_a15_f0.9_r1 2>/dev/null", tb_test_bin(), d, d) == 0);
    // --only on an unknown trial, and bad usage
    CHECK(tb_test_sh("%s batch %s/manifest.csv -o %s/out --only nosuch 2>/dev/null", tb_test_bin(), d, d) == 1);
    CHECK(tb_test_sh("%s batch %s/manifest.csv -j 0 -o %s/out 2>/dev/null", tb_test_bin(), d, d) == 2);
    CHECK(no_tmp_files(d));
    return 0;
}

// GNU parallel path (scripts/batch-parallel.sh): the same summary as -j 2.
static int test_experiments_batch_gnu_parallel(void)
{
    if (tb_test_sh("command -v parallel >/dev/null 2>&1") != 0) SKIP("GNU parallel not installed (Debian package 'parallel')");
    const char *d = tb_test_tmpdir();
    CHECK_OK(exp_campaign(d, false));
    CHECK(tb_test_sh("%s batch %s/manifest.csv -j 2 -o %s/ref --quiet", tb_test_bin(), d, d) == 0);
    CHECK(tb_test_sh("TAILBEAT=%s sh scripts/batch-parallel.sh %s/manifest.csv %s/par 2 2>%s/log", tb_test_bin(), d, d, d) == 0);
    CHECK(tb_test_sh("cmp -s %s/ref/summary.csv %s/par/summary.csv", d, d) == 0);
    CHECK(tb_test_sh("grep -q '15 trial(s): 0 run, 15 up to date, 0 failed' %s/log", d) == 0);
    CHECK(tb_test_sh("test $(ls %s/par/trials | wc -l) -eq 15", d) == 0);
    return 0;
}

// Checks the report in headless Chromium: loads without console errors, the
// DOM has the sections and figures, and the screenshot is not blank.
static int check_in_chromium(const char *html, const char *d)
{
    if (tb_test_sh("command -v chromium >/dev/null 2>&1") != 0) {
        fprintf(stderr, "  chromium not installed (Debian package 'chromium'): browser check skipped\n");
        return 0;
    }
    const char *flags = "--headless --no-sandbox --disable-gpu --disable-quic --no-first-run --disable-background-networking "
                        "--disable-component-update --disable-sync --enable-logging=stderr --v=0";
    CHECK(tb_test_sh("timeout 120 chromium %s --user-data-dir=%s/chr1 --dump-dom file://%s >%s/dom.html 2>%s/chr1.log", flags, d,
                     html, d, d) == 0);
    CHECK(tb_test_sh("grep -q 'Model against experiment' %s/dom.html && grep -q 'Identified parameters' %s/dom.html", d, d) == 0);
    CHECK(tb_test_sh("test $(grep -o '<svg' %s/dom.html | wc -l) -ge 8", d) == 0);
    CHECK(tb_test_sh("timeout 120 chromium %s --user-data-dir=%s/chr2 --screenshot=%s/shot.png --window-size=1200,2000 "
                     "file://%s >/dev/null 2>%s/chr2.log", flags, d, d, html, d) == 0);
    // console messages are logged as CONSOLE(...) lines; failed loads as net:: errors
    if (tb_test_sh("grep -E 'CONSOLE|Uncaught|net::ERR' %s/chr1.log %s/chr2.log >&2", d, d) == 0) {
        fprintf(stderr, "  console errors in the report\n");
        return 1;
    }
    // not blank: more than 2 % of the pixels are not white
    char out[256];
    CHECK(tb_test_capture(out, sizeof out, "ffmpeg -loglevel error -i %s/shot.png -f rawvideo -pix_fmt gray - | od -An -tu1 -v | "
                                           "tr -s ' ' '\\n' | awk 'NF{n++; if ($1 < 240) d++} END {print n, d}'", d) == 0);
    double n = 0, dark = 0;
    CHECK(sscanf(out, "%lf %lf", &n, &dark) == 2);
    fprintf(stderr, "  screenshot: %.0f pixels, %.1f %% not white\n", n, 100 * dark / n);
    CHECK(n == 1200.0 * 2000 && dark > 0.02 * n);
    return 0;
}

// compare, identify and report on the batch directory, as `make demo` does.
static int test_slow_experiments_compare_identify_report(void)
{
    const char *d = tb_test_tmpdir();
    CHECK_OK(exp_campaign(d, false));
    CHECK(tb_test_sh("%s batch %s/manifest.csv -j 2 -o %s/out --quiet", tb_test_bin(), d, d) == 0);
    static char out[1 << 18];
    CHECK(tb_test_capture(out, sizeof out, "%s compare %s/out --json --curve-points 5", tb_test_bin(), d) == 0);
    CHECK(strstr(out, "\"best\": \"fixed_beta\"") || strstr(out, "\"best\": \"adapted_bias\""));
    const char *fb = strstr(out, "\"name\": \"fixed_beta\"");
    CHECK(fb && tb_test_json_num(fb, "rms_rel") < 0.01);
    // Fig 11: the forward trial was made with the adapted drag.
    const char *fw = strstr(out, "\"forward\"");
    CHECK(fw && strstr(fw, "\"trial\": \"fwd\""));
    double e_fixed = tb_test_json_num(strstr(fw, "\"fixed_beta\""), "rms_pos_m");
    double e_adapt = tb_test_json_num(strstr(fw, "\"adapted_beta\""), "rms_pos_m");
    CHECK(e_adapt < 0.003 && e_fixed > 2 * e_adapt);
    // Sec 3.2 without a measured beta0 (LED only): C_D and K_D with C_Lbeta kept.
    CHECK(tb_test_capture(out, sizeof out, "%s identify reference %s/out --json", tb_test_bin(), d) == 0);
    CHECK_NEAR(tb_test_json_num(out, "hydro.cd"), 0.2231, 0.01 * 0.2231);
    CHECK_NEAR(tb_test_json_num(out, "hydro.kd"), 11.29e-4, 0.02 * 11.29e-4);
    // The per-bias table with lift (20) from the batch summary, then identify adapt on it.
    CHECK(tb_test_sh("%s identify table %s/out -o %s/table.csv", tb_test_bin(), d, d) == 0);
    CHECK(tb_test_capture(out, sizeof out, "%s identify adapt %s/table.csv --json", tb_test_bin(), d) == 0);
    // made with constant drag: the law is flat (C'_D1, K'_D1 near 0) at the constant values
    CHECK_NEAR(tb_test_json_num(out, "cd0"), 0.2231, 0.01);
    CHECK_NEAR(tb_test_json_num(out, "cd1"), 0, 0.03);
    CHECK_NEAR(tb_test_json_num(out, "kd0"), 11.29e-4, 0.5e-4);
    // Report: files and a browser check.
    char html[900];
    snprintf(html, sizeof html, "%s/out/report.html", d);
    CHECK(tb_test_sh("%s report %s/out", tb_test_bin(), d) == 0);
    CHECK(tb_test_sh("grep -q '<svg' %s && ! grep -Eq '(src|href)=\"(https?:|//)' %s", html, html) == 0);
    CHECK(tb_test_sh("grep -q 'fixed_beta' %s && grep -q 'b30_a15_f0.9_r1' %s", html, html) == 0);
    return check_in_chromium(html, d);
}

// identify paper through the CLI on an exact summary with beta0: Sec 3.2,
// Sec 4.2's first step and both laws from model-made data.
static int test_experiments_identify_paper_cli(void)
{
    const char *d = tb_test_tmpdir();
    tb_robot rb = tb_robot_default();
    tb_model_opts ad = tb_model_opts_default();
    ad.drag = TB_DRAG_ADAPTED;
    char path[900];
    snprintf(path, sizeof path, "%s/s.csv", d);
    FILE *f = fopen(path, "w");
    CHECK(f);
    fputs("bias_deg,amp_deg,freq_hz,n,radius_m,radius_sd_m,period_s,period_sd_s,beta0_rad\n", f);
    const double pats[5][3] = {{20, 15, 0.9}, {30, 15, 0.9}, {40, 15, 0.9}, {20, 10, 0.9}, {20, 15, 1.1}};
    for (int i = 0; i < 5; i++) {
        tb_pattern p = tb_pattern_deg(pats[i][0], pats[i][1], pats[i][2]);
        tb_model m;
        tb_steady s;
        // Sec 4.1's premise: at 20 deg the constant and the adapted law agree.
        CHECK_OK(tb_model_init(&m, &rb, &p, &ad));
        CHECK_OK(tb_steady_solve(&m, NULL, &s));
        fprintf(f, "%g,%g,%g,6,%.12g,0.01,%.12g,1,%.12g\n", pats[i][0], pats[i][1], pats[i][2], s.radius_m, s.period_s, s.beta0_rad);
    }
    fclose(f);
    static char out[1 << 16];
    CHECK(tb_test_capture(out, sizeof out, "%s identify paper %s --json --robot-out %s/robot.ini", tb_test_bin(), path, d) == 0);
    // adapted law at 20 deg: C_D = 0.1936 + 0.1412 a^2, K_D = 9.655e-4 + 4.383e-4 a
    double a = 20 * M_PI / 180;
    const char *s32 = strstr(out, "\"sec32_lift_beta\"");
    CHECK(s32);
    CHECK_NEAR(tb_test_json_num(s32, "hydro.cd"), rb.cd0 + rb.cd1 * a * a, 1e-4);
    CHECK_NEAR(tb_test_json_num(s32, "hydro.kd"), rb.kd0_kgm2 + rb.kd1_kgm2 * a, 1e-7);
    CHECK_NEAR(tb_test_json_num(s32, "hydro.cl_beta"), 4.50, 1e-3);
    const char *law = strstr(out, "\"adapt_lift_beta\"");
    CHECK(law);
    CHECK_NEAR(tb_test_json_num(law, "cd0"), 0.1936, 2e-4);
    CHECK_NEAR(tb_test_json_num(law, "cd1"), 0.1412, 2e-4);
    CHECK_NEAR(tb_test_json_num(law, "kd0"), 9.655e-4, 2e-7);
    CHECK_NEAR(tb_test_json_num(law, "kd1"), 4.383e-4, 2e-7);
    CHECK(strstr(out, "\"adapt_lift_bias\""));
    // The identified robot file is read back by the robot loader.
    snprintf(path, sizeof path, "%s/robot.ini", d);
    tb_robot back;
    CHECK_OK(tb_robot_load(path, &back));
    CHECK_NEAR(back.cd0, 0.1936, 2e-4);
    CHECK(isfinite(back.cd0_bias) && isfinite(back.kd1_bias_kgm2));
    return 0;
}

// identify fit through the CLI on whole trajectories of a manifest: bounds,
// two starts, parameter SEs and correlations, fit quality in the JSON.
static int test_experiments_identify_fit_cli(void)
{
    const char *d = tb_test_tmpdir();
    char path[900];
    snprintf(path, sizeof path, "%s/m.csv", d);
    FILE *m = fopen(path, "w");
    CHECK(m);
    fputs("trial,bias_deg,amp_deg,freq_hz,phase_deg,source\n", m);
    unsigned long long rng = 5;
    tb_model_opts mo = tb_model_opts_default();
    const double biases[2] = {25, 40};
    for (int i = 0; i < 2; i++) {
        char tp[900];
        snprintf(tp, sizeof tp, "%s/t%d.csv", d, i);
        CHECK_OK(exp_trial(tp, &mo, biases[i], 15, 0.9, 30, &rng, 0.001));
        // the phase is in the trajectory's metadata; the manifest repeats it
        tb_traj tr;
        double ph;
        CHECK_OK(tb_traj_read(tp, &tr));
        CHECK_OK(tb_traj_meta_num(&tr, "phase_deg", 0, &ph));
        tb_traj_free(&tr);
        fprintf(m, "t%d,%g,15,0.9,%.17g,t%d.csv\n", i, biases[i], ph, i);
    }
    fclose(m);
    static char out[1 << 16];
    CHECK(tb_test_capture(out, sizeof out, "%s identify fit %s --params hydro.cd,hydro.kd --bounds hydro.cd=0.05:1,hydro.kd=: "
                                           "--starts 2 --rtol 1e-7 --pos-sd 0.001 --robot-out %s/fit.ini --json",
                          tb_test_bin(), path, d) == 0);
    const char *p = strstr(out, "\"params\"");
    CHECK(p);
    CHECK_NEAR(tb_test_json_num(p, "hydro.cd"), 0.2231, 0.005);
    CHECK_NEAR(tb_test_json_num(p, "hydro.kd"), 11.29e-4, 0.3e-4);
    const char *se = strstr(out, "\"params_se\"");
    CHECK(se && tb_test_json_num(se, "hydro.cd") > 0);
    CHECK(strstr(out, "\"correlation\"") && tb_test_json_num(out, "trajectories") == 2);
    CHECK(tb_test_json_num(out, "fit_pct") > 90 && tb_test_json_num(out, "rms_pos_m") < 0.003);
    // bad usage: unknown parameter, bounds on a parameter not fitted
    CHECK(tb_test_sh("%s identify fit %s --params hydro.colour 2>/dev/null", tb_test_bin(), path) == 2);
    CHECK(tb_test_sh("%s identify fit %s --params hydro.cd --bounds hydro.kd=0:1 2>/dev/null", tb_test_bin(), path) == 2);
    snprintf(path, sizeof path, "%s/fit.ini", d);
    tb_robot back;
    CHECK_OK(tb_robot_load(path, &back));
    CHECK_NEAR(back.cd, 0.2231, 0.005);
    return 0;
}

// Video end to end: a rendered pool video (model trajectory, bias 40 deg),
// calibrated from its rim, tracked and analysed by batch; the radius matches
// the model's steady state and the report embeds the overlay thumbnail.
static int test_slow_experiments_video_batch(void)
{
    const char *d = tb_test_tmpdir();
    const char *b = tb_test_bin();
    CHECK(tb_test_sh("%s sim --bias-deg 40 --amp-deg 15 --freq-hz 0.9 --t-end 60 --dt 0.01 -o %s/s40.csv", b, d) == 0);
    // (stderr kept: render prints nothing when it succeeds, calib one line,
    // and the sanitizer pass once saw render fail here, under load, unexplained)
    CHECK(tb_test_sh("%s render %s/s40.csv -o %s/b40.mp4 --ideal", b, d, d) == 0);
    CHECK(tb_test_sh("%s calib --rim %s/b40.mp4 -o %s/calib.ini", b, d, d) == 0);
    char path[900];
    snprintf(path, sizeof path, "%s/m.csv", d);
    CHECK(tb_test_write(path, "# synthetic: true (rendered from a model trajectory)\ntrial,bias_deg,amp_deg,freq_hz,source,calib\n"
                              "v40,40,15,0.9,b40.mp4,calib.ini\n") == 0);
    CHECK(tb_test_sh("%s batch %s -o %s/out --quiet", b, path, d) == 0);
    tb_robot rb = tb_robot_default();
    tb_pattern p = tb_pattern_deg(40, 15, 0.9);
    tb_model m;
    tb_steady s;
    CHECK_OK(tb_model_init(&m, &rb, &p, NULL));
    CHECK_OK(tb_steady_solve(&m, NULL, &s));
    snprintf(path, sizeof path, "%s/out/summary.csv", d);
    tb_summary sum;
    CHECK_OK(tb_summary_read(path, &sum));
    CHECK(sum.n == 1);
    CHECK_NEAR(sum.rows[0].radius_m, s.radius_m, 0.02 * s.radius_m);
    CHECK_NEAR(sum.rows[0].period_s, s.period_s, 0.02 * s.period_s);
    tb_summary_free(&sum);
    CHECK(tb_test_sh("test -s %s/out/overlay/v40.png && head -c 4 %s/out/overlay/v40.png | grep -q PNG", d, d) == 0);
    CHECK(tb_test_sh("grep -q '^t,x,y' %s/out/traj/v40.csv", d) == 0);
    CHECK(tb_test_sh("grep -q ',traj/v40.csv,overlay/v40.png,ok,' %s/out/trials.csv", d) == 0);
    // the report links the overlay frame from the page's folder (not embedded: it keeps the page small)
    CHECK(tb_test_sh("%s report %s/out --no-identify && grep -q 'href=\"overlay/v40.png\"' %s/out/report.html", b, d, d) == 0);
    CHECK(tb_test_sh("%s report %s/out --no-identify -o %s/elsewhere.html && grep -q 'href=\"out/overlay/v40.png\"' %s/elsewhere.html",
                     b, d, d, d) == 0);
    return 0;
}

// An interrupted batch (SIGKILL to the batch and its workers) leaves only
// complete results: every per-trial file that exists parses, and the next
// run finishes the campaign.
static int test_experiments_batch_interrupted(void)
{
    const char *d = tb_test_tmpdir();
    CHECK_OK(exp_campaign(d, false));
    CHECK(tb_test_sh("setsid sh -c 'echo $$ > %s/pgid; exec %s batch %s/manifest.csv -j 2 -o %s/out --quiet' & "
                     "for i in $(seq 200); do [ $(ls %s/out/trials 2>/dev/null | grep -c 'csv$') -ge 3 ] && break; sleep 0.02; done; "
                     "kill -9 -$(cat %s/pgid) 2>/dev/null; wait; true", d, tb_test_bin(), d, d, d, d) == 0);
    char path[900];
    int complete = 0;
    for (size_t i = 0; i < EXP_NPAT; i++)
        for (int r = 1; r <= 2; r++) {
            snprintf(path, sizeof path, "%s/out/trials/b%g_a%g_f%g_r%d.csv", d, EXP_PATTERNS[i].b, EXP_PATTERNS[i].a,
                     EXP_PATTERNS[i].f, r);
            FILE *f = fopen(path, "r");
            if (!f) continue;
            fclose(f);
            // a result is whole: header, one row ending in the steady flag
            CHECK(tb_test_sh("tail -1 %s | grep -Eq ',(0|1)$'", path) == 0);
            complete++;
        }
    fprintf(stderr, "  %d results complete when killed\n", complete);
    CHECK(complete >= 3);
    CHECK(tb_test_sh("%s batch %s/manifest.csv -j 2 -o %s/out --quiet", tb_test_bin(), d, d) == 0);
    CHECK(tb_test_sh("test $(grep -c ',ok,' %s/out/trials.csv) -eq 15", d) == 0);
    return 0;
}
