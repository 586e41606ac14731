// The HTML report: numbers formatted for a reader (fmt.h), plots
// with few, nice, non-overlapping ticks and content-derived ids, a page that
// adapts to the campaign (hand-written discovery fixtures with every optional
// block), bad input, and both the sample campaign's and the real Tan-lab
// report checked in headless Chromium (tests/report-check/).
#include "jsonv.h"
#include "plot.h"

static void rpt_put(const char *dir, const char *name, const char *text)
{
    char path[2400];
    snprintf(path, sizeof path, "%s/%s", dir, name);
    tb_test_write(path, text);
}

// The precision follows the standard error: worked examples and the rules
// of fmt.h, by hand.
static int test_report_fmt_precision_from_se(void)
{
    char b[128];
    CHECK(strcmp(tb_fmt_length(b, sizeof b, 0.06133204242, NAN), "61.3 mm") == 0);
    CHECK(strcmp(tb_fmt_length(b, sizeof b, 0.02375618282, NAN), "23.8 mm") == 0);
    CHECK(strcmp(tb_fmt_pct(b, sizeof b, -61.26627798), "-61 %") == 0);
    CHECK(strcmp(tb_fmt_pct(b, sizeof b, 4.2), "+4.2 %") == 0);
    CHECK(strcmp(tb_fmt_length(b, sizeof b, 0.6574, 0.013), "657 \xc2\xb1 13 mm") == 0);
    CHECK(strcmp(tb_fmt_value_se(b, sizeof b, 68.606809, 0.10684775, "s"), "68.61 \xc2\xb1 0.11 s") == 0);
    // 5 digits would follow from 2 of the SE: one digit of the SE, the value to the same place
    CHECK(strcmp(tb_fmt_length(b, sizeof b, 0.273786518, 0.000358803982), "273.8 \xc2\xb1 0.4 mm") == 0);
    // an SE far below the value's 4th digit: the value follows it (never "273.8 +- 0.004")
    CHECK(strcmp(tb_fmt_length(b, sizeof b, 0.27378255, 0.0000039690), "273.783 \xc2\xb1 0.004 mm") == 0);
    CHECK(strcmp(tb_fmt_length(b, sizeof b, 0.27402528, 5.0118e-8), "274.02528 \xc2\xb1 0.00005 mm") == 0);
    CHECK(strcmp(tb_fmt_value_se(b, sizeof b, 1.131e-3, 3.1e-7, "kg m\xc2\xb2"),
                 "(1.1310 \xc2\xb1 0.0003) \xc3\x97 10\xe2\x81\xbb\xc2\xb3 kg m\xc2\xb2") == 0);
    // the paper's K'_D0 with a power of ten
    CHECK(strcmp(tb_fmt_value_se(b, sizeof b, 9.655e-4, 1.2e-5, "kg m\xc2\xb2"),
                 "(9.66 \xc2\xb1 0.12) \xc3\x97 10\xe2\x81\xbb\xe2\x81\xb4 kg m\xc2\xb2") == 0);
    CHECK(strcmp(tb_fmt_value_se(b, sizeof b, 13.60102572, 4.985933194, "1/rad"), "13.6 \xc2\xb1 5.0 1/rad") == 0);
    CHECK(strcmp(tb_fmt_value_se(b, sizeof b, -0.0004, 0.013, NULL), "0.000 \xc2\xb1 0.013") == 0);
    CHECK(strcmp(tb_fmt_value(b, sizeof b, 72.1446819, 3, "s"), "72.1 s") == 0);
    CHECK(strcmp(tb_fmt_value(b, sizeof b, NAN, 3, "m"), "\xe2\x80\x93") == 0);
    CHECK(strcmp(tb_fmt_value_se(b, sizeof b, INFINITY, 1, "m"), "\xe2\x80\x93") == 0);
    // Random values and SEs: the printed value is within half its last digit
    // of the value, that digit is finer than the SE, at most 4 significant digits.
    unsigned long long rng = 14;
    for (int k = 0; k < 300; k++) {
        double v = (tb_test_uniform(&rng) - 0.5) * pow(10, 4 * tb_test_uniform(&rng) - 1);
        // SE below 10: the value's last digit is then a decimal place (or the units)
        double se = fmin(fabs(v) * pow(10, -3.5 * tb_test_uniform(&rng)) + 1e-3, 9.9);
        tb_fmt_value_se(b, sizeof b, v, se, NULL);
        if (strstr(b, "10")) {
            if (strstr(b, "\xc3\x97")) continue; // power form: covered above
        }
        double pv = atof(b);
        const char *dot = strchr(b, '.'), *pm = strstr(b, " \xc2\xb1");
        CHECK(pm);
        int dec = dot && dot < pm ? (int)(pm - dot - 1) : 0;
        int digits = 0, lead = 1;
        for (const char *p = b; p < pm; p++) {
            if (*p < '0' || *p > '9') continue;
            if (*p != '0') lead = 0;
            if (!lead) digits++;
        }
        // the SE: 1 or 2 significant digits, ending at the value's decimal place
        const char *sp = pm + 4, *sdot = strchr(sp, '.');
        int sdec = sdot ? (int)strspn(sdot + 1, "0123456789") : 0, sdig = 0;
        lead = 1;
        for (const char *p = sp; *p && *p != ' '; p++) {
            if (*p < '0' || *p > '9') continue;
            if (*p != '0') lead = 0;
            if (!lead) sdig++;
        }
        double half = 0.5 * pow(10, -dec) * (1 + 1e-9);
        int need = (int)floor(log10(fabs(v))) - (int)floor(log10(se)) + 1; // digits down to the SE's first
        if (!(fabs(pv - v) <= half && (digits <= 4 || digits <= need) && sdec == dec && sdig >= 1 && sdig <= 2 &&
              fabs(atof(sp) - se) <= half)) {
            fprintf(stderr, "  %.10g +- %.3g printed as '%s'\n", v, se, b);
            return 1;
        }
    }
    return 0;
}

// A thumbnail: at most 3 ticks per axis at "nice" values, labels that do not
// run into each other, and the same bytes every time (no pointer in the ids).
static int test_report_plot_ticks_and_ids(void)
{
    double x[50], y[50];
    for (int i = 0; i < 50; i++) { x[i] = 0.7 + 0.4 * i / 49.0; y[i] = 0.2 + 0.3 * sin(i / 15.0); }
    tb_plot p = tb_plot_default();
    p.width = 120;
    p.height = 96;
    p.equal_aspect = 1;
    p.max_ticks = 3;
    p.font_px = 9;
    tb_plot_add(&p, TB_PLOT_LINE, x, y, 50, NULL, NULL);
    char *a = NULL, *b = NULL;
    size_t na = 0, nb = 0;
    FILE *f = open_memstream(&a, &na);
    tb_plot_write(&p, f);
    fclose(f);
    tb_plot q = p; // another plot struct at another address, same content
    f = open_memstream(&b, &nb);
    tb_plot_write(&q, f);
    fclose(f);
    CHECK(na == nb && memcmp(a, b, na) == 0);
    CHECK(!strstr(a, "0x"));
    // x tick labels: text-anchor middle; y: end
    int nx = 0, ny = 0;
    double xs[8], ws[8];
    for (const char *s = a; (s = strstr(s, "<text ")); s++) {
        double px = 0, v = 0;
        char anchor[16] = "";
        sscanf(s, "<text x=\"%lf\" y=\"%*f\" text-anchor=\"%15[a-z]\">%lf", &px, anchor, &v);
        const char *gt = strchr(s, '>'), *end = strstr(s, "</text>");
        CHECK(gt && end);
        if (strcmp(anchor, "middle") == 0 && nx < 8) { xs[nx] = px; ws[nx] = 0.6 * 9 * (double)(end - gt - 1); nx++; }
        if (strcmp(anchor, "end") == 0) ny++;
    }
    CHECK(nx >= 1 && nx <= 3 && ny >= 1 && ny <= 3);
    for (int i = 1; i < nx; i++) CHECK(xs[i] - xs[i - 1] > 0.5 * (ws[i] + ws[i - 1]));
    free(a);
    free(b);
    // default plot: ticks at multiples of a nice step (0.7..1.1 with 6 ticks: 0.1)
    tb_plot r = tb_plot_default();
    tb_plot_add(&r, TB_PLOT_POINTS, x, y, 50, "data", NULL);
    f = open_memstream(&a, &na);
    tb_plot_write(&r, f);
    fclose(f);
    CHECK(strstr(a, ">0.8</text>") && strstr(a, ">1.0</text>") && !strstr(a, ">0.75</text>"));
    free(a);
    return 0;
}

static int test_report_json_reader(void)
{
    tb_jv v;
    char err[128];
    CHECK(tb_jv_parse("{\"a\": [1, 2.5e-3, null, true], \"s\": \"x\\\"\\u00b1y\", \"o\": {\"k\": -4}}", &v, err, sizeof err) == 0);
    const tb_jv *a = tb_jv_get(&v, "a");
    CHECK(a && a->type == TB_JV_ARR && a->n == 4);
    CHECK_NEAR(tb_jv_num(&a->items[1]), 2.5e-3, 0);
    CHECK(a->items[2].type == TB_JV_NULL && tb_jv_true(&a->items[3]));
    CHECK(strcmp(tb_jv_str(tb_jv_get(&v, "s")), "x\"\xc2\xb1y") == 0);
    CHECK_NEAR(tb_jv_num(tb_jv_get(tb_jv_get(&v, "o"), "k")), -4, 0);
    CHECK(tb_jv_get(&v, "missing") == NULL && isnan(tb_jv_num(NULL)));
    tb_jv_free(&v);
    CHECK(tb_jv_parse("{\n\"a\": 1,\n\"b\": }", &v, err, sizeof err) != 0);
    CHECK(strstr(err, "line 3"));
    return 0;
}

// A batch directory written by hand: two trials with less than one
// revolution, a straight one whose message holds a "nan" bound, one frequency,
// and a discovery result with every optional block (formats.md).
static void rpt_fixture(const char *d)
{
    char cmd[1400];
    snprintf(cmd, sizeof cmd, "mkdir -p %s/traj %s/discover", d, d);
    if (system(cmd) != 0) return;
    rpt_put(d, "trials.csv",
            "# manifest: m.csv\n"
            "trial,group,kind,bias_deg,amp_deg,freq_hz,phase_deg,t_start,source,traj,overlay,status,message,radius_m,"
            "radius_se_m,period_s,period_se_s,revolutions,speed_mps,straight,warning,steady\n"
            "p20_1,p20,turn,20,15,1,0,0,t1.csv,traj/t1.csv,,ok,\"not steady turning: radius and period not summarised\","
            "0.6573585,0.0132211381,72.1446819,5.13260568,0.116894728,0.0551408718,0,"
            "\"less than one revolution (0.12): partial orbit, wider uncertainty\",0\n"
            "p40_1,p40,turn,40,25,1,0,0,t2.csv,traj/t2.csv,,ok,,0.4123456,0.0212345,40.123456,3.1234,0.31234,0.061234,0,,0\n"
            "s0_1,s0,turn,0,15,1,0,0,t3.csv,traj/t3.csv,,ok,,,,,,0.0123,0.0712345,1,"
            "\"straight swimming: turned 4.3 deg in 3.53 s, radius > nan m (95 % lower bound)\",0\n");
    FILE *f;
    char path[1200];
    for (int k = 1; k <= 3; k++) {
        snprintf(path, sizeof path, "%s/traj/t%d.csv", d, k);
        if (!(f = fopen(path, "w"))) return;
        fputs("t,x,y\n", f);
        for (int i = 0; i < 60; i++) {
            double t = 0.1 * i, a = k == 3 ? 0 : 0.3 * k * t / 6;
            fprintf(f, "%g,%.6f,%.6f\n", t, k == 3 ? 0.07 * t : 0.5 * sin(a), k == 3 ? 0.001 * t : 0.5 * (1 - cos(a)));
        }
        fclose(f);
    }
    rpt_put(d, "summary.csv", "bias_deg,amp_deg,freq_hz,n,radius_m,radius_sd_m,period_s,period_sd_s,speed_mps,beta0_rad,group\n"
                              "20,15,1,1,,,,,0.0551408718,0.31,p20\n40,25,1,1,,,,,0.061234,0.29,p40\n0,15,1,1,,,,,0.0712345,,s0\n");
    rpt_put(d, "discover/speed_error_vs_freq.svg", "<svg xmlns=\"http://www.w3.org/2000/svg\"><text x=\"1\" y=\"9\">MARKER-FREQ</text></svg>\n");
    rpt_put(d, "discover/turn_error_vs_bias.svg", "<svg xmlns=\"http://www.w3.org/2000/svg\"><text x=\"1\" y=\"9\">MARKER-BIAS</text></svg>\n");
    rpt_put(d, "discover/track_1.svg", "<svg xmlns=\"http://www.w3.org/2000/svg\"><text x=\"1\" y=\"9\">MARKER-TRACK</text></svg>\n");
    rpt_put(d, "discover/discover.json",
            "{\"effect\": \"current\", \"params\": {\"vx\": 0.0042, \"vy\": -0.0019}, \"params_se\": {\"vx\": 0.00031, \"vy\": 0.00029},\n"
            " \"gain\": {\"heldout_rms_before\": 0.06133204242, \"heldout_rms_after\": 0.02375618282, \"reduction_pct\": 61.26627798,"
            " \"metric\": \"RMS 2-D position error over the held-out trials\"},\n"
            " \"candidates\": [{\"effect\": \"current\", \"fitted\": true, \"params\": {\"vx\": 0.0042, \"vy\": -0.0019},"
            " \"params_se\": {\"vx\": 0.00031, \"vy\": 0.00029}, \"heldout_rms\": 0.02375618282, \"reduction_pct\": 61.26627798,"
            " \"p_value\": 1.234e-9, \"significant\": true, \"improves_heldout\": true},"
            " {\"effect\": \"bias_offset\", \"fitted\": false, \"reason\": \"every trial turns the same way\"}],\n"
            " \"residual_signature\": \"The base model leaves 61.3 mm RMS.\",\n"
            " \"extension\": [{\"kind\": \"effect\", \"effect\": \"current\", \"params\": {\"vx\": 0.0042, \"vy\": -0.0019},"
            " \"params_se\": {\"vx\": 0.00031, \"vy\": 0.00029}, \"heldout_rms_m\": 0.02375618282, \"reduction_pct\": 61.26627798,"
            " \"stability\": 0.9},\n"
            "  {\"kind\": \"term\", \"equation\": \"sway\", \"term\": \"v*abs(v)\", \"params\": {\"coef\": -0.8123456},"
            " \"params_se\": {\"coef\": 0.0543}, \"heldout_rms_m\": 0.0094, \"reduction_pct\": 84.67, \"stability\": 1.0,"
            " \"meaning\": \"quadratic sway drag\"}],\n"
            " \"leading_stable\": false, \"leading_by_subset\": [{\"subset\": \"positive bias\", \"effect\": \"current\"},"
            " {\"subset\": \"negative bias\", \"effect\": \"servo_lag\", \"reduction_pct\": 12.34, \"whole_leader\": {\"step\": \"current\","
            " \"fitted\": true, \"p_value\": 0.02, \"reduction_pct\": 3.456, \"passes\": false}}],\n"
            " \"yardstick\": {\"method\": \"edmd\", \"heldout_rms_m\": 0.0123456, \"train_rms_m\": 0.00812345, \"lifted_states\": 24,"
            " \"inputs\": [\"bias\", \"amp\"], \"description\": \"EDMD with the tail inputs.\"},\n"
            " \"identifiability\": {\"singular_values\": [3.1, 0.2], \"parameters\": [{\"name\": \"cd\", \"value\": 0.2, \"se\": 0.01,"
            " \"determined\": true, \"treatment\": \"fitted\"}, {\"name\": \"kd\", \"value\": 0.001, \"se\": 0.002,"
            " \"determined\": false, \"treatment\": \"regularised\"}], \"summary\": \"K_D is not determined by these trials.\"},\n"
            " \"nuisances\": {\"phase\": \"fitted\", \"initial_state\": \"estimated\"},\n"
            " \"robust\": {\"loss\": \"huber\", \"discounted_samples\": 12, \"samples\": 3400},\n"
            " \"base_model\": {\"description\": \"paper model, C_D, K_D fitted\", \"coefficients\": {\"cd\": 0.2012345,"
            " \"kd\": 0.00112345, \"cl_beta\": 4.4123, \"se\": {\"cd\": 0.0101234, \"kd\": 0.0021234, \"cl_beta\": 0.31234}}},\n"
            " \"trials\": [{\"trial\": \"p20_1\", \"rms_base_m\": 0.0612345, \"rms_best_m\": 0.0234567},"
            " {\"trial\": \"p40_1\", \"rms_base_m\": 0.0512345, \"rms_best_m\": 0.0134567}]}\n");
}

// The text between <h2>TITLE</h2> and the next <h2 (caller frees).
static char *rpt_section(const char *html, const char *title)
{
    char pat[200];
    snprintf(pat, sizeof pat, ">%s</h2>", title);
    const char *s = strstr(html, pat);
    if (!s) return NULL;
    s += strlen(pat);
    const char *e = strstr(s, "<h2");
    size_t n = e ? (size_t)(e - s) : strlen(s);
    char *out = malloc(n + 1);
    if (out) { memcpy(out, s, n); out[n] = '\0'; }
    return out;
}

static int rpt_count(const char *s, const char *what)
{
    int n = 0;
    for (; (s = strstr(s, what)); s += strlen(what)) n++;
    return n;
}

// The page leads with the finding, renders every optional block, formats every
// number, says in one sentence what it cannot show, and is reproducible.
static int test_report_fixture_campaign(void)
{
    const char *d = tb_test_tmpdir();
    rpt_fixture(d);
    CHECK(tb_test_sh("%s report %s -o %s/a.html 2>%s/err && %s report %s -o %s/b.html", tb_test_bin(), d, d, d, tb_test_bin(),
                     d, d) == 0);
    CHECK(tb_test_sh("cmp -s %s/a.html %s/b.html", d, d) == 0);
    char path[1200];
    snprintf(path, sizeof path, "%s/a.html", d);
    char *h = tb_test_slurp(path);
    CHECK(h);
    int rc = 1;
    char *cmp = NULL, *idf = NULL;
    const char *disc = strstr(h, "<b>Discovery: current, then the sway term v*abs(v)</b>"), *tracks = strstr(h, ">Per-trial track fits</h2>"),
               *trials = strstr(h, ">Trials</h2>");
    if (!(disc && tracks && trials && disc < tracks && tracks < trials)) { fprintf(stderr, "  order of the sections\n"); goto done; }
#define EXPECT(s) do { if (!strstr(h, (s))) { fprintf(stderr, "  missing: %s\n", (s)); goto done; } } while (0)
    EXPECT("held-out error goes from <b>61.3 mm</b> to <b>9.40 mm</b> (-85 %)");
    EXPECT("The leading step alone (current; vx 4.20");
    EXPECT("takes it to 23.8 mm (-61 %)");
    EXPECT("vx 4.20 \xc2\xb1 0.31 mm/s, vy -1.90 \xc2\xb1 0.29 mm/s)");
    EXPECT("term v*abs(v) in the sway equation");
    EXPECT("coefficient -0.812 \xc2\xb1 0.054 N");
    // the extended equations with the fitted term and its unit, the effect in words
    EXPECT("<code>m2 dv/dt = (6) - 0.812 \xc2\xb1 0.054 N s\xc2\xb2/m\xc2\xb2 \xc2\xb7 v*abs(v)</code>");
    EXPECT("with a uniform water current, vx = 4.20 \xc2\xb1 0.31 mm/s, vy = -1.90 \xc2\xb1 0.29 mm/s (pool frame)");
    EXPECT(">9.40 mm</td>");
    EXPECT(">-85 %</td>");
    EXPECT(">90 %</td>");
    EXPECT(">100 %</td>");
    EXPECT("<b>not</b> the same");
    EXPECT("negative bias: servo_lag (12 %), where current does not pass with 3.5 %");
    EXPECT("held-out error 12.3 mm (training 8.12 mm)");
    EXPECT("0.201 \xc2\xb1 0.010<");
    EXPECT("(1.1 \xc2\xb1 2.1) \xc3\x97 10\xe2\x81\xbb\xc2\xb3 kg m\xc2\xb2");
    EXPECT("<span class=\"warn\">no</span> (regularised)");
    EXPECT("K_D is not determined by these trials.");
    EXPECT("tail-beat phase fitted, initial state estimated");
    EXPECT("12 of 3400 samples");
    EXPECT("not fitted: every trial turns the same way");
    EXPECT(">1.2 \xc3\x97 10\xe2\x81\xbb\xe2\x81\xb9</td>");
    // the orbit's warning next to its radius, the radius marked
    EXPECT("class=\"warn\">657 \xc2\xb1 13 mm &#9888;<br><small>less than one revolution (0.12)</small></td>");
    EXPECT("radius &gt; unknown m");
    EXPECT("MARKER-TRACK");
    EXPECT("MARKER-BIAS");
    EXPECT("No trial completes a turn (at most 0.31 revolutions)");
#undef EXPECT
    // one frequency: no plot against it; nothing unformatted (but in the JSON dump at the end)
    char *dump = strstr(h, "<details><summary>the whole discovery result"), save = dump ? *dump : 0;
    if (dump) *dump = '\0';
    bool raw = strstr(h, "MARKER-FREQ") || strstr(h, "0.06133") || strstr(h, ">nan") || strstr(h, " nan ") || strstr(h, "0x7");
    if (dump) *dump = save;
    if (raw) { fprintf(stderr, "  a degenerate plot, a raw number or a pointer in the page\n"); goto done; }
    // sections with nothing to show: one sentence each
    cmp = rpt_section(h, "Model against experiment");
    idf = rpt_section(h, "Identified parameters");
    if (!cmp || !idf || rpt_count(cmp, "<p>") != 1 || strstr(cmp, "<table") || strstr(cmp, "<svg") ||
        rpt_count(idf, "<p>") != 1 || strstr(idf, "<table")) {
        fprintf(stderr, "  an empty section is more than one sentence:\n%s\n%s\n", cmp ? cmp : "(none)", idf ? idf : "(none)");
        goto done;
    }
    CHECK(strstr(cmp, "No trial completes a turn") && strstr(idf, "cannot be made"));
    // a timestamp only when asked for
    CHECK(!strstr(h, " UTC"));
    CHECK(tb_test_sh("%s report %s -o %s/c.html --timestamp && grep -q ' UTC' %s/c.html", tb_test_bin(), d, d, d) == 0);
    rc = 0;
done:
    free(cmp);
    free(idf);
    free(h);
    return rc;
}

// Missing inputs: the page names them and what makes them; broken discovery
// JSON is named with its line; nothing at all is exit 1.
static int test_report_bad_input(void)
{
    const char *d = tb_test_tmpdir();
    char sub[1200];
    snprintf(sub, sizeof sub, "%s/only", d);
    rpt_fixture(sub);
    CHECK(tb_test_sh("rm %s/summary.csv %s/discover/discover.json", sub, sub) == 0);
    CHECK(tb_test_sh("%s report %s 2>/dev/null", tb_test_bin(), sub) == 0);
    CHECK(tb_test_sh("grep -q 'This directory lacks' %s/report.html && grep -q 'summary.csv (the per-pattern summary, written by "
                     "<code>tailbeat batch' %s/report.html && grep -q 'discover/discover.json (what the model gets wrong, written "
                     "by <code>tailbeat discover' %s/report.html && grep -q 'p20_1' %s/report.html", sub, sub, sub, sub) == 0);
    rpt_put(sub, "discover/discover.json", "{\n\"effect\": \"current\",\n\"gain\": {]\n}\n");
    CHECK(tb_test_sh("%s report %s 2>/dev/null && grep -q 'discover.json: line 3: ' %s/report.html", tb_test_bin(), sub, sub) == 0);
    // only a discovery result: still a page
    snprintf(sub, sizeof sub, "%s/disc", d);
    rpt_fixture(sub);
    CHECK(tb_test_sh("rm %s/summary.csv %s/trials.csv && %s report %s 2>/dev/null && grep -q 'Discovery: current, then' %s/report.html",
                     sub, sub, tb_test_bin(), sub, sub) == 0);
    CHECK(tb_test_sh("mkdir -p %s/empty && %s report %s/empty 2>%s/err; test $? -eq 1", d, tb_test_bin(), d, d) == 0);
    CHECK(tb_test_sh("grep -q 'nothing to report' %s/err && test ! -e %s/empty/report.html", d, d) == 0);
    return 0;
}

// Runs tests/report-check on a page; fills `verdict` (its lines). TB_SKIP
// without chromium.
static int rpt_chromium(const char *html, const char *work, char *verdict, size_t cap)
{
    verdict[0] = '\n'; // every key then starts a line
    int rc = tb_test_capture(verdict + 1, cap - 1, "sh tests/report-check/run.sh %s %s 1280x1000", html, work);
    if (rc == 77) return TB_SKIP;
    if (rc != 0) { fprintf(stderr, "  report-check failed (%d):\n%s\n", rc, verdict); return 1; }
    fprintf(stderr, "  screenshot: %s/%s.png\n", work, "report");
    return 0;
}

static double rpt_verdict(const char *v, const char *key)
{
    char pat[64];
    snprintf(pat, sizeof pat, "\n%s ", key);
    const char *p = strstr(v, pat);
    return p ? atof(p + strlen(pat)) : NAN;
}

// What every report must pass in the browser.
static int rpt_browser_checks(const char *v)
{
    int bad = rpt_verdict(v, "nan") != 0 || rpt_verdict(v, "sig_violations") != 0 || rpt_verdict(v, "overflow") != 0 ||
              rpt_verdict(v, "overlaps") != 0 || rpt_verdict(v, "svg_without_text") != 0 || !(rpt_verdict(v, "svgs") > 0);
    // legends beside the data, figure text at 10 px or more, "value ± SE" to the SE's precision
    bad = bad || rpt_verdict(v, "legend_over_data") != 0 || !(rpt_verdict(v, "legends") > 0) ||
          !(rpt_verdict(v, "min_svg_font_px") >= 10) || rpt_verdict(v, "svg_text_under_10px") != 0 ||
          rpt_verdict(v, "precision_violations") != 0 || !(rpt_verdict(v, "value_se") > 0);
    if (bad) fprintf(stderr, "  browser verdict:\n%s\n", v);
    return bad;
}

// The browser check can fail: a legend over a marker and a line, 8 px text
// and "1.23 \xc2\xb1 0.004" are each found.
static int test_slow_report_check_finds_faults(void)
{
    const char *d = tb_test_tmpdir();
    rpt_put(d, "bad.html",
            "<!DOCTYPE html><html><body><svg width=\"200\" height=\"100\" viewBox=\"0 0 200 100\" font-size=\"8\">"
            "<g class=\"series\"><circle cx=\"50\" cy=\"50\" r=\"3\"/></g>"
            "<g class=\"series\"><polyline points=\"0,90 200,20\" fill=\"none\" stroke=\"red\"/></g>"
            "<g class=\"legend\"><rect x=\"40\" y=\"40\" width=\"30\" height=\"20\"/></g>"
            "<g class=\"legend\"><rect x=\"120\" y=\"35\" width=\"30\" height=\"20\"/></g>"
            "<text x=\"5\" y=\"10\">tiny</text></svg>"
            "<p>radius 1.23 \xc2\xb1 0.004 mm, period 4.5 \xc2\xb1 0.12 s, fine 2.50 \xc2\xb1 0.13</p></body></html>");
    static char v[1 << 14];
    char html[1200], work[1200];
    snprintf(html, sizeof html, "%s/bad.html", d);
    snprintf(work, sizeof work, "%s/chromium", d);
    int rc = rpt_chromium(html, work, v, sizeof v);
    if (rc == TB_SKIP) SKIP("chromium not installed (Debian package 'chromium'): browser check skipped");
    CHECK(rc == 0);
    int ok = rpt_verdict(v, "legends") == 2 && rpt_verdict(v, "legend_over_data") == 2 &&
             fabs(rpt_verdict(v, "min_svg_font_px") - 8) < 0.01 && rpt_verdict(v, "svg_text_under_10px") == 1 &&
             rpt_verdict(v, "value_se") == 3 && rpt_verdict(v, "precision_violations") == 2;
    if (!ok) fprintf(stderr, "  verdict:\n%s\n", v);
    CHECK(ok);
    return 0;
}

// The sample campaign (sample-data/, SYNTHETIC videos) in a reduced form: a
// bias sweep and a forward trial, tracked, with a hand-written discovery
// result; the page is checked in Chromium.
static int test_slow_report_sample_in_chromium(void)
{
    if (tb_test_san()) SKIP("under the sanitizers: tracking videos and the browser check run in the normal build only");
    const char *d = tb_test_tmpdir();
    // the manifest's sources and calibration made absolute, so that it can live in the test's folder
    CHECK(tb_test_sh("awk -F, -v OFS=, -v D=\"$(pwd)/sample-data/campaign\" 'NR==1 { print; next } "
                     "$1==\"b20_r1\" || $1==\"b40_r1\" || $1==\"fwd_r1\" { $5 = D \"/\" $5; $8 = D \"/\" $8; print }' "
                     "sample-data/campaign/manifest.csv > %s/manifest.csv", d) == 0);
    CHECK(tb_test_sh("%s batch %s/manifest.csv -j 2 -o %s/out --quiet", tb_test_bin(), d, d) == 0);
    char disc[1200];
    snprintf(disc, sizeof disc, "%s/fx", d);
    rpt_fixture(disc);
    CHECK(tb_test_sh("mkdir -p %s/out/discover && cp %s/fx/discover/discover.json %s/out/discover/", d, d, d) == 0);
    CHECK(tb_test_sh("%s report %s/out", tb_test_bin(), d) == 0);
    // steady turning: the paper's comparison and identification are there, plotted against bias only
    CHECK(tb_test_sh("grep -q 'Against the paper' %s/out/report.html && grep -q 'Sec 3.2 at the reference pattern' "
                     "%s/out/report.html && grep -q 'Turning radius vs bias' %s/out/report.html && "
                     "! grep -q 'vs amplitude' %s/out/report.html", d, d, d, d) == 0);
    static char v[1 << 16];
    char html[1200], work[1200];
    snprintf(html, sizeof html, "%s/out/report.html", d);
    snprintf(work, sizeof work, "%s/chromium", d);
    int rc = rpt_chromium(html, work, v, sizeof v);
    if (rc == TB_SKIP) SKIP("chromium not installed (Debian package 'chromium'): browser check skipped");
    CHECK(rc == 0);
    CHECK(rpt_browser_checks(v) == 0);
    return 0;
}

// The real Tan-lab trials (a subset of 8: 4 patterns over bias and amplitude,
// 2 repetitions each): import, batch, discover, report, Chromium. The first
// screen names the discovery result, its held-out gain and the fitted
// coefficients; empty sections are one sentence; a trial with less than one
// revolution shows the warning next to its radius.
static int test_slow_report_real_tanlab_in_chromium(void)
{
    if (tb_test_san()) SKIP("under the sanitizers: discovery on real data and the browser check run in the normal build only");
    const char *sh = tb_test_shared();
    char src[1200];
    if (sh) snprintf(src, sizeof src, "%s/real/tanlab-koopman", sh);
    if (!sh || tb_test_sh("test -d %s", src) != 0) SKIP("../shared/real/tanlab-koopman not found: real-data report not checked");
    const char *d = tb_test_tmpdir(), *b = tb_test_bin();
    CHECK(tb_test_sh("%s import tanlab %s -o %s/all/manifest.csv >/dev/null 2>&1", b, src, d) == 0);
    const char *groups = "$8==\"a15_b-40\" || $8==\"a15_b40\" || $8==\"a30_b-20\" || $8==\"a30_b50\"";
    CHECK(tb_test_sh("awk -F, '/^#/ || /^trial,/ || %s' %s/all/manifest.csv > %s/all/sub.csv", groups, d, d) == 0);
    CHECK(tb_test_sh("%s batch %s/all/sub.csv -j 2 -o %s/out --quiet", b, d, d) == 0);
    // two candidates are enough to fill the page (and halve the time); the
    // resampled stability (three quarters of the time) is rendered by the
    // synthetic report tests, and the real answers are check-real's
    CHECK(tb_test_sh("%s discover %s/all/sub.csv --fit-tail-depth --threads 2 --effects current,tail_flex --no-stability --json --plot %s/out/discover "
                     "-o %s/out/discover/discover.json 2>%s/disc.log", b, d, d, d, d) == 0);
    CHECK(tb_test_sh("%s report %s/out && %s report %s/out -o %s/again.html && cmp -s %s/out/report.html %s/again.html", b, d, b,
                     d, d, d, d) == 0);
    char path[1200];
    snprintf(path, sizeof path, "%s/out/report.html", d);
    char *h = tb_test_slurp(path);
    CHECK(h);
    int ok = strstr(h, "<small>less than one revolution (") && strstr(h, "No trial completes a turn") &&
             strstr(h, "Fitted base model") && strstr(h, "<b>Discovery: ");
    char *cmp = rpt_section(h, "Model against experiment"), *idf = rpt_section(h, "Identified parameters");
    ok = ok && cmp && idf && rpt_count(cmp, "<p>") == 1 && !strstr(cmp, "<table") && !strstr(cmp, "<svg") &&
         rpt_count(idf, "<p>") == 1 && !strstr(idf, "<table");
    free(cmp);
    free(idf);
    free(h);
    CHECK(ok);
    static char v[1 << 16];
    char work[1200];
    snprintf(work, sizeof work, "%s/chromium", d);
    int rc = rpt_chromium(path, work, v, sizeof v);
    if (rc == TB_SKIP) SKIP("chromium not installed (Debian package 'chromium'): browser check skipped");
    CHECK(rc == 0);
    CHECK(rpt_browser_checks(v) == 0);
    // the first screen: the finding with its gain, and the fitted coefficients
    double wh = rpt_verdict(v, "window_height"), td = rpt_verdict(v, "top_discovery"), tc = rpt_verdict(v, "top_coefficients");
    if (!(td >= 0 && td < wh && tc >= 0 && tc < wh - 100)) { fprintf(stderr, "  first screen:\n%s\n", v); return 1; }
    CHECK(strstr(v, "\nsection 1 Model against experiment") && strstr(v, "\nsection 1 Identified parameters"));
    return 0;
}
