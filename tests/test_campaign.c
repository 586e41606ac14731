// Manifest and summary readers: good rows kept, bad rows named and skipped.
#include "harness.h"

#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include "csv.h"

static void put(const char *dir, const char *name, const char *text)
{
    char p[1700];
    snprintf(p, sizeof p, "%s/%s", dir, name);
    tb_test_write(p, text);
}

static int test_manifest_rows_skipped_with_reasons(void)
{
    const char *d = tb_test_tmpdir();
    put(d, "a.csv", "t,x,y\n0,0,0\n");
    put(d, "m.csv",
        "trial,bias_deg,amp_deg,freq_hz,source,kind\n"
        "t1,20,15,0.9,a.csv,\n"           // ok
        "t2,20,15,0.9,missing.csv,\n"     // missing file
        "t1,30,15,0.9,a.csv,\n"           // duplicate id
        "t3,abc,15,0.9,a.csv,\n"          // non-numeric
        "t4,80,15,0.9,a.csv,\n"           // outside the model's range
        "t5,0,15,0.9,a.csv,forward\n"     // ok
        "t6,10,15,0.9,a.csv,sideways\n"); // bad kind
    char path[800];
    snprintf(path, sizeof path, "%s/m.csv", d);
    tb_manifest m;
    CHECK_OK(tb_manifest_read(path, &m));
    CHECK(m.n == 2);
    CHECK(strcmp(m.trials[0].id, "t1") == 0 && m.trials[0].kind == TB_TRIAL_TURN && !m.trials[0].is_video);
    CHECK(m.trials[1].kind == TB_TRIAL_FORWARD);
    CHECK(m.nerr == 5);
    CHECK(strstr(m.errors[0], "m.csv:3") && strstr(m.errors[0], "not found"));
    CHECK(strstr(m.errors[1], "m.csv:4") && strstr(m.errors[1], "duplicate"));
    CHECK(strstr(m.errors[2], "m.csv:5") && strstr(m.errors[2], "bias_deg"));
    CHECK(strstr(m.errors[3], "m.csv:6") && strstr(m.errors[3], "90 deg"));
    CHECK(strstr(m.errors[4], "m.csv:8") && strstr(m.errors[4], "kind"));
    tb_manifest_free(&m);
    put(d, "u.csv", "trial,bias_deg,amp_deg,freq_hz,source,colour\n");
    snprintf(path, sizeof path, "%s/u.csv", d);
    CHECK(tb_manifest_read(path, &m) == TB_ERR_INPUT);
    CHECK(strstr(tb_last_error(), "unknown column 'colour'"));
    return 0;
}

// A spreadsheet's byte order mark, a directory as source, an id too long for
// a trial record and a group holding two patterns are named, never guessed.
static int test_manifest_bom_dir_long_id_group_mismatch(void)
{
    const char *d = tb_test_tmpdir();
    put(d, "a.csv", "t,x,y\n0,0,0\n");
    char sub[800], path[800];
    snprintf(sub, sizeof sub, "%s/adir", d);
    mkdir(sub, 0777);
    char longid[200];
    memset(longid, 'x', 150);
    longid[150] = '\0';
    char text[4000];
    snprintf(text, sizeof text,
             "\xEF\xBB\xBFtrial,bias_deg,amp_deg,freq_hz,source,group\n"
             "t1,20,15,0.9,a.csv,g\n"        // ok
             "t2,20,15,0.9,adir,\n"          // a directory
             "%s1,20,15,0.9,a.csv,\n"        // id too long (would be cut)
             "t3,-20,15,0.9,a.csv,g\n"       // group g is another pattern
             "t4,20,15,0.9,a.csv,g\n",       // ok
             longid);
    put(d, "bom.csv", text);
    snprintf(path, sizeof path, "%s/bom.csv", d);
    tb_manifest m;
    CHECK_OK(tb_manifest_read(path, &m));
    CHECK(m.n == 2);
    CHECK(m.nerr == 3);
    if (m.nerr == 3) {
        CHECK(strstr(m.errors[0], "bom.csv:3") && strstr(m.errors[0], "directory"));
        CHECK(strstr(m.errors[1], "bom.csv:4") && strstr(m.errors[1], "longer than"));
        CHECK(strstr(m.errors[2], "bom.csv:5") && strstr(m.errors[2], "group 'g'"));
    }
    tb_manifest_free(&m);
    put(d, "bt.csv", "\xEF\xBB\xBFt,x,y\n0,0,0\n0.1,1,1\n");
    snprintf(path, sizeof path, "%s/bt.csv", d);
    tb_traj tr;
    CHECK_OK(tb_traj_read(path, &tr));
    tb_traj_free(&tr);
    return 0;
}

static int test_summary_read_write(void)
{
    const char *d = tb_test_tmpdir();
    put(d, "s.csv", "bias_deg,amp_deg,freq_hz,n,radius_m,radius_sd_m,period_s,period_sd_s\n"
                    "20,15,0.9,6,0.27,0.01,68,2\n0,15,0.9,6,,,,\n");
    char path[800];
    snprintf(path, sizeof path, "%s/s.csv", d);
    tb_summary s;
    CHECK_OK(tb_summary_read(path, &s));
    CHECK(s.n == 2 && s.rows[0].n == 6);
    CHECK_NEAR(s.rows[0].radius_m, 0.27, 0);
    CHECK(isnan(s.rows[1].radius_m));
    char p2[800];
    snprintf(p2, sizeof p2, "%s/s2.csv", d);
    CHECK_OK(tb_summary_save(p2, &s));
    tb_summary s2;
    CHECK_OK(tb_summary_read(p2, &s2));
    CHECK(s2.n == 2);
    CHECK_NEAR(s2.rows[0].period_sd_s, 2, 0);
    tb_summary_free(&s);
    tb_summary_free(&s2);
    // The same pattern twice (no groups to tell them apart) is refused; two groups of one pattern are not.
    put(d, "d.csv", "bias_deg,amp_deg,freq_hz,n,radius_m,radius_sd_m,period_s,period_sd_s\n"
                    "20,15,0.9,6,0.27,0.01,68,2\n30,15,0.9,6,0.2,0.01,50,2\n20,15,0.9,3,0.3,0.01,70,2\n");
    snprintf(path, sizeof path, "%s/d.csv", d);
    CHECK(tb_summary_read(path, &s) == TB_ERR_INPUT);
    CHECK(strstr(tb_last_error(), "d.csv:4") && strstr(tb_last_error(), "appears twice"));
    put(d, "g.csv", "bias_deg,amp_deg,freq_hz,n,radius_m,radius_sd_m,period_s,period_sd_s,group\n"
                    "20,15,0.9,6,0.27,0.01,68,2,day1\n20,15,0.9,3,0.3,0.01,70,2,day2\n");
    snprintf(path, sizeof path, "%s/g.csv", d);
    CHECK_OK(tb_summary_read(path, &s));
    CHECK(s.n == 2);
    tb_summary_free(&s);
    put(d, "b.csv", "bias_deg,amp_deg,freq_hz,n,radius_m,radius_sd_m,period_s,period_sd_s\n20,15,0.9,6,-1,0,60,1\n");
    snprintf(path, sizeof path, "%s/b.csv", d);
    CHECK(tb_summary_read(path, &s) == TB_ERR_INPUT);
    CHECK(strstr(tb_last_error(), "b.csv:2"));
    return 0;
}

static int test_traj_reader_errors(void)
{
    const char *d = tb_test_tmpdir();
    static const struct { const char *text, *needle; } cases[] = {
        {"", "no header"},
        {"t,x\n0,1\n", "required column 'y'"},
        {"t,x,y\n0,1,2\n0,1,2\n", "f.csv:3: time 0 is not after"},
        {"t,x,y\n1,1,2\n0,1,2\n", "f.csv:3"},
        {"t,x,y\n0,1,2,3\n", "f.csv:2: 4 fields"},
        {"t,x,y\n0,abc,2\n", "f.csv:2: x is not a finite number"},
        {"t,x,y\n,1,2\n", "f.csv:2: t is empty"},
        {"t,x,y\n", "no data rows"},
    };
    char path[800];
    snprintf(path, sizeof path, "%s/f.csv", d);
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        put(d, "f.csv", cases[i].text);
        tb_traj tr;
        tb_status st = tb_traj_read(path, &tr);
        if (st == TB_OK || !strstr(tb_last_error(), cases[i].needle)) {
            fprintf(stderr, "  case %zu: status %d message '%s' wanted '%s'\n", i, st, tb_last_error(), cases[i].needle);
            return 1;
        }
    }
    // Missing samples are kept as missing, never guessed.
    put(d, "f.csv", "# bias_deg: 20\nt,x,y,ok\n0,1,2,1\n0.1,,,0\n0.2,,3,\n0.3,1,2,\n");
    tb_traj tr;
    CHECK_OK(tb_traj_read(path, &tr));
    CHECK(tr.n == 4);
    CHECK(tb_traj_valid(&tr, 0) && !tb_traj_valid(&tr, 1) && !tb_traj_valid(&tr, 2) && tb_traj_valid(&tr, 3));
    double b;
    CHECK_OK(tb_traj_meta_num(&tr, "bias_deg", NAN, &b));
    CHECK_NEAR(b, 20, 0);
    tb_traj_free(&tr);
    return 0;
}

// A trial whose trajectory CSV cannot be read keeps the reader's message (file,
// line, what is wrong) in its result and errors.txt, not a bare "input error".
static int test_batch_keeps_trajectory_read_error(void)
{
    const char *d = tb_test_tmpdir();
    put(d, "notraj.csv", "# note: a table, not a trajectory\ntime,x,y\n0,0,0\n");
    put(d, "m.csv", "trial,bias_deg,amp_deg,freq_hz,source\nbad,20,15,0.9,notraj.csv\n");
    char out[4096];
    CHECK(tb_test_sh("%s batch %s/m.csv -o %s/out --quiet 2>/dev/null", tb_test_bin(), d, d) == 1);
    CHECK(tb_test_capture(out, sizeof out, "cat %s/out/errors.txt", d) == 0);
    CHECK(strstr(out, "failed: bad: ") && strstr(out, "notraj.csv:2: required column 't' missing"));
    // A manifest with a header and no rows is not a successful empty batch.
    put(d, "hdr.csv", "trial,bias_deg,amp_deg,freq_hz,source\n\n# nothing yet\n");
    CHECK(tb_test_sh("%s batch %s/hdr.csv -o %s/out2 --quiet 2>%s/err", tb_test_bin(), d, d, d) == 1);
    CHECK(tb_test_capture(out, sizeof out, "cat %s/err", d) == 0 && strstr(out, "hdr.csv: no trial rows"));
    // An OUTDIR that is a file is named as such (not as 'OUTDIR/trials: not a directory').
    put(d, "afile", "x\n");
    CHECK(tb_test_sh("%s batch %s/m.csv -o %s/afile --quiet 2>%s/err", tb_test_bin(), d, d, d) == 1);
    CHECK(tb_test_capture(out, sizeof out, "cat %s/err", d) == 0 && strstr(out, "afile: exists and is not a directory"));
    return 0;
}

// A batch in which every trial failed still gets a report: the trials and
// why they failed, with the summary and the comparison marked empty. A
// missing summary.csv stays an error.
static int test_report_when_every_trial_failed(void)
{
    const char *d = tb_test_tmpdir();
    put(d, "few.csv", "t,x,y\n0,0,0\n0.5,0.01,0\n1,0.02,0.001\n");
    put(d, "m.csv", "trial,bias_deg,amp_deg,freq_hz,source\n<i>f1</i>,20,15,0.9,few.csv\nf2,30,15,0.9,few.csv\n");
    CHECK(tb_test_sh("%s batch %s/m.csv -o %s/out --quiet 2>/dev/null", tb_test_bin(), d, d) == 1);
    CHECK(tb_test_sh("%s report %s/out 2>%s/err", tb_test_bin(), d, d) == 0);
    char html[65536];
    CHECK(tb_test_capture(html, sizeof html, "cat %s/out/report.html", d) == 0);
    CHECK(strstr(html, "has no rows (no trial succeeded)"));
    CHECK(strstr(html, "failed: f2: ") && strstr(html, "&lt;i&gt;f1&lt;/i&gt;") && !strstr(html, "<i>f1"));
    CHECK(tb_test_sh("mkdir -p %s/empty && %s report %s/empty 2>/dev/null", d, tb_test_bin(), d) == 1);
    return 0;
}

// Trials whose ids map to one result file name: the batch skips the later one,
// so --list must not offer it and --only must refuse it (it exited 0 having
// run nothing, and GNU parallel / Slurm runs lost the trial without a word).
static int test_batch_only_and_list_refuse_clashing_id(void)
{
    const char *d = tb_test_tmpdir();
    put(d, "m.csv", "trial,bias_deg,amp_deg,freq_hz,source\nclash/1,20,15,0.9,a.csv\nclash_1,20,15,0.9,a.csv\n");
    put(d, "a.csv", "t,x,y\n0,0,0\n0.1,0.001,0\n");
    char out[4096];
    CHECK(tb_test_capture(out, sizeof out, "%s batch %s/m.csv --list 2>/dev/null", tb_test_bin(), d) == 1);
    CHECK(strcmp(out, "clash/1\n") == 0);
    CHECK(tb_test_sh("%s batch %s/m.csv -o %s/out --only clash_1 2>%s/err", tb_test_bin(), d, d, d) == 1);
    CHECK(tb_test_capture(out, sizeof out, "cat %s/err", d) == 0 && strstr(out, "'clash_1' skipped: its file name"));
    return 0;
}

// trials.csv keeps ids and paths with commas and quotes intact (quoted
// fields): commas became ';', so compare and report could not find the
// trajectory of a trial stored under "c,dir/".
static int test_batch_results_keep_commas_and_quotes(void)
{
    const char *d = tb_test_tmpdir();
    char sub[800], path[900];
    snprintf(sub, sizeof sub, "%s/c,dir", d);
    mkdir(sub, 0777);
    put(sub, "t.csv", "t,x,y\n0,0,0\n0.1,0.001,0\n");
    put(d, "m.csv", "trial,bias_deg,amp_deg,freq_hz,source\n\"a,\"\"b\"\"\",20,15,0.9,\"c,dir/t.csv\"\n");
    CHECK(tb_test_sh("%s batch %s/m.csv -o %s/out --quiet 2>/dev/null", tb_test_bin(), d, d) == 1);
    snprintf(path, sizeof path, "%s/out/trials.csv", d);
    tb_csv c;
    bool eof = true;
    CHECK_OK(tb_csv_open(&c, path));
    tb_status st = tb_csv_next(&c, &eof);
    CHECK(st == TB_OK && !eof);
    if (st == TB_OK && !eof) {
        CHECK(strcmp(tb_csv_str(&c, tb_csv_col(&c, "trial")), "a,\"b\"") == 0);
        const char *traj = tb_csv_str(&c, tb_csv_col(&c, "traj"));
        CHECK(strstr(traj, "/c,dir/t.csv"));
        struct stat sb;
        CHECK(stat(traj, &sb) == 0);
    }
    tb_csv_close(&c);
    return 0;
}

// Numbers are decimal everywhere: strtod() alone also took hexadecimal
// ("0x10" = 16, "0x1p-2" = 0.25) and the readers passed that on. Empty and
// "nan" stay missing values in CSV files (docs/formats.md).
static int test_numbers_are_decimal_only(void)
{
    static const char *const good[] = {"1", "-2.5", "+3", ".5", "5.", "1e3", "2.5E-3", " 7 ", "nan", "NaN"};
    static const double val[] = {1, -2.5, 3, 0.5, 5, 1000, 2.5e-3, 7, NAN, NAN};
    for (size_t i = 0; i < sizeof good / sizeof good[0]; i++) {
        double v = 0;
        CHECK(tb_parse_double(good[i], &v));
        CHECK(isnan(val[i]) ? isnan(v) : v == val[i]);
    }
    static const char *const bad[] = {"0x10", "0X1p3", "-0x1.8p1", "0x", "inf", "-Infinity", "1e", "e5", ".",
                                      "+", "1.2.3", "nan(1)", "-nan", "1,5", "1e999", ""};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        double v;
        if (tb_parse_double(bad[i], &v)) fprintf(stderr, "  accepted '%s' as %g\n", bad[i], v);
        CHECK(!tb_parse_double(bad[i], &v));
    }
    const char *d = tb_test_tmpdir();
    char path[800], out[8192];
    tb_status st;
    // Robot INI.
    put(d, "r.ini", "[body]\nmass = 0.3\n[tail]\nlength = 0x1p-4\n");
    snprintf(path, sizeof path, "%s/r.ini", d);
    tb_robot rb;
    st = tb_robot_load(path, &rb);
    CHECK(st == TB_ERR_INPUT && strstr(tb_last_error(), "r.ini:4") && strstr(tb_last_error(), "hexadecimal"));
    // Trajectory CSV: a hex field is an error naming the line; empty and nan are missing.
    put(d, "t.csv", "t,x,y\n0,0,0\n0.1,0x10,0\n");
    snprintf(path, sizeof path, "%s/t.csv", d);
    tb_traj tr;
    st = tb_traj_read(path, &tr);
    CHECK(st == TB_ERR_INPUT && strstr(tb_last_error(), "t.csv:3: x") && strstr(tb_last_error(), "hexadecimal"));
    // A nan coordinate is a missing sample only where ok says so, else an error naming the line.
    put(d, "t.csv", "t,x,y\n0,0,0\n0.1,,\n0.2,nan,NaN\n0.3,1,2\n");
    st = tb_traj_read(path, &tr);
    CHECK(st == TB_ERR_INPUT && strstr(tb_last_error(), "t.csv:4: x is 'nan'"));
    put(d, "t.csv", "t,x,y,ok\n0,0,0,1\n0.1,,,0\n0.2,nan,NaN,0\n0.3,1,2,1\n");
    CHECK_OK(tb_traj_read(path, &tr));
    CHECK(tr.n == 4 && !tb_traj_valid(&tr, 1) && !tb_traj_valid(&tr, 2) && tb_traj_valid(&tr, 3));
    tb_traj_free(&tr);
    // Manifest: the row is named and skipped.
    put(d, "a.csv", "t,x,y\n0,0,0\n");
    put(d, "m.csv", "trial,bias_deg,amp_deg,freq_hz,source\nok,20,15,0.9,a.csv\nhex,0x14,15,0.9,a.csv\n");
    snprintf(path, sizeof path, "%s/m.csv", d);
    tb_manifest m;
    CHECK_OK(tb_manifest_read(path, &m));
    CHECK(m.n == 1 && m.nerr == 1 && strstr(m.errors[0], "m.csv:3") && strstr(m.errors[0], "bias_deg"));
    tb_manifest_free(&m);
    // Calibration INI.
    put(d, "c.ini", "[image]\nwidth = 0x280\nheight = 480\n");
    snprintf(path, sizeof path, "%s/c.ini", d);
    tb_calib *cal = NULL;
    st = tb_calib_load(path, &cal);
    CHECK(st == TB_ERR_INPUT && strstr(tb_last_error(), "c.ini:2") && strstr(tb_last_error(), "hexadecimal"));
    tb_calib_destroy(cal);
    // Options, single numbers and lists.
    const char *b = tb_test_bin();
    CHECK(tb_test_capture(out, sizeof out, "%s steady --bias-deg 0x14 --amp-deg 15 --freq-hz 0.9 2>&1", b) == 2);
    CHECK(strstr(out, "--bias-deg: '0x14'") && strstr(out, "hexadecimal"));
    CHECK(tb_test_capture(out, sizeof out, "%s steady --bias-deg 20 --amp-deg 15 --freq-hz 0.9 --current 0x0,0 2>&1", b) == 2);
    CHECK(strstr(out, "--current") && strstr(out, "hexadecimal"));
    CHECK(tb_test_capture(out, sizeof out, "%s steady --bias-deg 20 --amp-deg inf --freq-hz 0.9 2>&1", b) == 2);
    CHECK(strstr(out, "--amp-deg"));
    return 0;
}

static int file_there(const char *dir, const char *name)
{
    char p[1700];
    struct stat sb;
    snprintf(p, sizeof p, "%s/%s", dir, name);
    return stat(p, &sb) == 0;
}

// A killed batch leaves its NAME.tmp.PID temporaries. The next run removes
// those whose process is gone, and nothing else: not a live process's, not a
// file that only looks like one, not one outside the batch's own files.
static int test_batch_removes_stale_temporaries(void)
{
    const char *d = tb_test_tmpdir();
    pid_t child = fork();
    if (child == 0) _exit(0);
    CHECK(child > 0 && waitpid(child, NULL, 0) == child);
    long dead = (long)child, live = (long)getpid();
    put(d, "a.csv", "t,x,y\n0,0,0\n0.5,0.01,0\n1,0.02,0.001\n");
    put(d, "m.csv", "trial,bias_deg,amp_deg,freq_hz,source\na,20,15,0.9,a.csv\n");
    char out[800], sub[900], name[200];
    snprintf(out, sizeof out, "%s/out", d);
    CHECK(tb_test_sh("mkdir -p %s/trials %s/traj %s/overlay", out, out, out) == 0);
    snprintf(sub, sizeof sub, "%s/trials", out);
    // Names are PREFIX PID SUFFIX.
    static const char *const stale[][2] = {{"trials/a.csv.tmp.", ""}, {"trials/old.csv.tmp.", ""}, {"traj/b.csv.tmp.", ""},
                                           {"overlay/b.tmp.", ".png"}, {"summary.csv.tmp.", ""}, {"errors.txt.tmp.", ""}};
    static const char *const kept[][2] = {{"notes.txt.tmp.", ""}, {"trials/a.csv.tmp.", "x"}, {"trials/a.tmp.", ".csv.bak"}};
    const size_t nstale = sizeof stale / sizeof stale[0], nkept = sizeof kept / sizeof kept[0];
    for (size_t i = 0; i < nstale; i++) { snprintf(name, sizeof name, "%s%ld%s", stale[i][0], dead, stale[i][1]); put(out, name, "partial"); }
    for (size_t i = 0; i < nkept; i++) { snprintf(name, sizeof name, "%s%ld%s", kept[i][0], dead, kept[i][1]); put(out, name, "partial"); }
    snprintf(name, sizeof name, "trials/a.csv.tmp.%ld", live);
    put(out, name, "being written");
    // --only leaves them (its PIDs may be another host's).
    CHECK(tb_test_sh("%s batch %s/m.csv -o %s --only a --quiet 2>/dev/null", tb_test_bin(), d, out) == 1);
    snprintf(name, sizeof name, "%s%ld%s", stale[0][0], dead, stale[0][1]);
    CHECK(file_there(out, name));
    CHECK(tb_test_sh("%s batch %s/m.csv -o %s --quiet 2>/dev/null", tb_test_bin(), d, out) == 1);
    for (size_t i = 0; i < nstale; i++) {
        snprintf(name, sizeof name, "%s%ld%s", stale[i][0], dead, stale[i][1]);
        if (file_there(out, name)) fprintf(stderr, "  not removed: %s\n", name);
        CHECK(!file_there(out, name));
    }
    for (size_t i = 0; i < nkept; i++) {
        snprintf(name, sizeof name, "%s%ld%s", kept[i][0], dead, kept[i][1]);
        CHECK(file_there(out, name));
    }
    snprintf(name, sizeof name, "trials/a.csv.tmp.%ld", live);
    CHECK(file_there(out, name));
    CHECK(file_there(sub, "a.csv") && file_there(out, "summary.csv"));
    return 0;
}

// Radius from a batch result file (NaN if absent).
static double trial_radius(const char *outdir, const char *id)
{
    char p[1700];
    snprintf(p, sizeof p, "%s/trials/%s.csv", outdir, id);
    tb_csv c;
    double r = NAN;
    bool eof = true;
    if (tb_csv_open(&c, p) != TB_OK) return NAN;
    int k = tb_csv_col(&c, "radius_m");
    if (k >= 0 && tb_csv_next(&c, &eof) == TB_OK && !eof && tb_csv_num(&c, k, true, &r) != TB_OK) r = NAN;
    tb_csv_close(&c);
    return r;
}

// A manifest row with a trajectory CSV source and a calib: the calibration is
// not ignored. A track of image positions (px, py; x, y empty or absent) is
// mapped to pool metres with it, and a track that has x, y already, or no
// px, py, is named and skipped (exit status 1 at the end).
static int test_manifest_calib_for_trajectory_csv(void)
{
    const char *d = tb_test_tmpdir();
    // Pool x = 0.005 px - 1.6, y = 1.2 - 0.005 py: the inverse gives the pixels.
    put(d, "c.ini", "[image]\nwidth = 640\nheight = 480\n[pool]\nmethod = homography\nh = 0.005 0 -1.6 0 -0.005 1.2 0 0 1\n");
    const double R = 0.3, T = 20;
    FILE *f[4];
    static const char *const names[] = {"pix.csv", "pixonly.csv", "both.csv", "metres.csv"};
    for (int k = 0; k < 4; k++) {
        char p[1700];
        snprintf(p, sizeof p, "%s/%s", d, names[k]);
        CHECK((f[k] = fopen(p, "w")) != NULL);
    }
    fputs("t,x,y,px,py,ok\n", f[0]);
    fputs("t,px,py\n", f[1]);
    fputs("t,x,y,px,py\n", f[2]);
    fputs("t,x,y\n", f[3]);
    for (int i = 0; i <= 600; i++) {
        double t = 0.1 * i, x = 0.1 + R * cos(2 * M_PI * t / T), y = -0.05 + R * sin(2 * M_PI * t / T);
        double px = (x + 1.6) / 0.005, py = (1.2 - y) / 0.005;
        int ok = i % 50 != 7; // a few frames without a detection
        if (ok) fprintf(f[0], "%.2f,,,%.6f,%.6f,1\n", t, px, py);
        else fprintf(f[0], "%.2f,,,,,0\n", t);
        fprintf(f[1], "%.2f,%.6f,%.6f\n", t, px, py);
        fprintf(f[2], "%.2f,%.9f,%.9f,%.6f,%.6f\n", t, x, y, px, py);
        fprintf(f[3], "%.2f,%.9f,%.9f\n", t, x, y);
    }
    for (int k = 0; k < 4; k++) fclose(f[k]);
    put(d, "m.csv",
        "trial,bias_deg,amp_deg,freq_hz,source,calib\n"
        "pix,30,15,0.9,pix.csv,c.ini\n"
        "pixonly,30,15,0.9,pixonly.csv,c.ini\n"
        "both,30,15,0.9,both.csv,c.ini\n"    // x, y and a calibration: ambiguous
        "nopx,30,15,0.9,metres.csv,c.ini\n"  // nothing to calibrate
        "metres,30,15,0.9,metres.csv,\n");
    char path[800], out[800], log[8192];
    snprintf(path, sizeof path, "%s/m.csv", d);
    tb_manifest m;
    CHECK_OK(tb_manifest_read(path, &m));
    CHECK(m.n == 3 && m.nerr == 2);
    CHECK(strstr(m.errors[0], "m.csv:4") && strstr(m.errors[0], "'both'") && strstr(m.errors[0], "ambiguous"));
    CHECK(strstr(m.errors[1], "m.csv:5") && strstr(m.errors[1], "'nopx'") && strstr(m.errors[1], "no px, py"));
    // The calibrated track is the circle drawn in pixels, back in metres.
    for (size_t k = 0; k < 2; k++) {
        tb_traj tr;
        CHECK(strcmp(m.trials[k].id, k ? "pixonly" : "pix") == 0);
        CHECK_OK(tb_trial_read_traj(&m.trials[k], &tr));
        CHECK(tr.n == 601);
        size_t nv = 0;
        for (size_t i = 0; i < tr.n; i++) {
            if (!tb_traj_valid(&tr, i)) continue;
            nv++;
            double t = tr.col[TB_COL_T][i];
            CHECK_NEAR(tr.col[TB_COL_X][i], 0.1 + R * cos(2 * M_PI * t / T), 1e-7);
            CHECK_NEAR(tr.col[TB_COL_Y][i], -0.05 + R * sin(2 * M_PI * t / T), 1e-7);
        }
        CHECK(nv == (k ? 601u : 601u - 12u));
        tb_traj_free(&tr);
    }
    tb_manifest_free(&m);
    // Through batch: the rows named on stderr, exit 1, the calibrated trials analysed.
    snprintf(out, sizeof out, "%s/out", d);
    CHECK(tb_test_sh("%s batch %s -o %s --quiet 2>%s/err", tb_test_bin(), path, out, d) == 1);
    CHECK(tb_test_capture(log, sizeof log, "cat %s/err", d) == 0);
    CHECK(strstr(log, "'both'") && strstr(log, "ambiguous") && strstr(log, "'nopx'"));
    CHECK_NEAR(trial_radius(out, "pix"), R, 1e-3 * R);
    CHECK_NEAR(trial_radius(out, "pixonly"), R, 1e-3 * R);
    CHECK_NEAR(trial_radius(out, "metres"), R, 1e-3 * R);
    CHECK(file_there(out, "traj/pix.csv") && file_there(out, "traj/pixonly.csv"));
    return 0;
}

// tailbeat track records the image size (# image_size_px: WxH); a calibration
// made for another image size is refused when it is applied to such a track.
static int test_calib_for_trajectory_checks_image_size(void)
{
    const char *d = tb_test_tmpdir();
    put(d, "c.ini", "[image]\nwidth = 640\nheight = 480\n[pool]\nmethod = homography\nh = 0.005 0 -1.6 0 -0.005 1.2 0 0 1\n");
    static const char *const size[] = {"640x480", "320x240", "640x"};
    for (int k = 0; k < 3; k++) {
        char name[32], row[160];
        snprintf(name, sizeof name, "s%d.csv", k);
        snprintf(row, sizeof row, "# image_size_px: %s\nt,px,py\n0,100,100\n0.1,101,100\n0.2,102,101\n", size[k]);
        put(d, name, row);
    }
    put(d, "m.csv", "trial,bias_deg,amp_deg,freq_hz,source,calib\ns0,30,15,0.9,s0.csv,c.ini\n"
                    "s1,30,15,0.9,s1.csv,c.ini\ns2,30,15,0.9,s2.csv,c.ini\n");
    char path[800];
    snprintf(path, sizeof path, "%s/m.csv", d);
    tb_manifest m;
    CHECK_OK(tb_manifest_read(path, &m));
    CHECK(m.n == 3);
    tb_traj tr;
    CHECK_OK(tb_trial_read_traj(&m.trials[0], &tr));
    CHECK_NEAR(tr.col[TB_COL_X][0], 0.005 * 100 - 1.6, 1e-12);
    tb_traj_free(&tr);
    CHECK(tb_trial_read_traj(&m.trials[1], &tr) == TB_ERR_INPUT);
    CHECK(strstr(tb_last_error(), "s1.csv") && strstr(tb_last_error(), "320x240") && strstr(tb_last_error(), "640x480"));
    CHECK(tb_trial_read_traj(&m.trials[2], &tr) == TB_ERR_INPUT);
    CHECK(strstr(tb_last_error(), "not WIDTHxHEIGHT"));
    tb_clear_error();
    tb_manifest_free(&m);
    return 0;
}
