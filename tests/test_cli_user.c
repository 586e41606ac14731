// The tool in a user's hands: what one command writes, the next one takes;
// messages say what the tools do; help texts end with examples that run.
#include <sys/stat.h>
#include <unistd.h>

#include "harness.h"

static int u_write(const char *path, const char *text)
{
    FILE *f = fopen(path, "w");
    if (!f) return 0;
    fputs(text, f);
    return fclose(f) == 0;
}

// Number of non-overlapping occurrences of `needle` in `s`.
static int u_count(const char *s, const char *needle)
{
    int n = 0;
    for (const char *p = s; (p = strstr(p, needle)); p += strlen(needle)) n++;
    return n;
}

// batch writes the manifest of the trajectories it analysed and names it in
// its last line; discover takes the batch directory.
static int test_user_batch_traj_manifest(void)
{
    static char out[16384];
    const char *d = tb_test_tmpdir(), *b = tb_test_bin();
    char path[800];
    char cwd[600];
    CHECK(getcwd(cwd, sizeof cwd));
    // Two trajectory trials, one without a phase (unknown), and one whose source is missing.
    snprintf(path, sizeof path, "%s/m.csv", d);
    char text[3000];
    snprintf(text, sizeof text,
             "trial,bias_deg,amp_deg,freq_hz,source,phase_deg,t_start,group,kind\n"
             "p,30,15,0.9,%s/sample-data/campaign/truth/b30_r1.csv,45,0,g30,turn\n"
             "q,30,15,0.9,%s/sample-data/campaign/truth/b30_r2.csv,,0,g30,turn\n"
             "gone,20,15,0.9,nowhere.csv,0,0,,turn\n", cwd, cwd);
    CHECK(u_write(path, text));
    int rc = tb_test_capture(out, sizeof out, "%s batch %s -o %s/out --bootstrap 20 2>&1", b, path, d);
    CHECK(rc == 1); // the skipped row
    // The last line names the trajectory manifest.
    size_t n = strlen(out);
    while (n && out[n - 1] == '\n') out[--n] = '\0';
    const char *last = strrchr(out, '\n');
    last = last ? last + 1 : out;
    CHECK(strstr(last, "traj-manifest.csv"));
    snprintf(path, sizeof path, "%s/out/traj-manifest.csv", d);
    char *m = tb_test_slurp(path);
    CHECK(m);
    int ok = strstr(m, "trial,bias_deg,amp_deg,freq_hz,source,phase_deg,t_start,group,kind,start\n") &&
             strstr(m, "\np,30,15,0.9,") && strstr(m, "b30_r1.csv,45,0,g30,turn,\n") &&
             strstr(m, "b30_r2.csv,,0,g30,turn,\n") && !strstr(m, "gone");
    free(m);
    CHECK(ok);
    // It is a Trial manifest whose every row can be used.
    CHECK(tb_test_capture(out, sizeof out, "%s batch %s --list 2>&1", b, path) == 0);
    CHECK(strcmp(out, "p\nq\n") == 0);
    // discover takes the directory (its manifest's rows are named as that file's).
    snprintf(path, sizeof path, "%s/bad", d);
    CHECK(mkdir(path, 0700) == 0);
    rc = tb_test_capture(out, sizeof out, "%s discover %s 2>&1", b, path);
    CHECK(rc == 1 && strstr(out, "is a directory without traj-manifest.csv or manifest.csv") && u_count(out, "tailbeat discover:") == 1);
    snprintf(path, sizeof path, "%s/bad/traj-manifest.csv", d);
    CHECK(u_write(path, "trial,bias_deg,amp_deg,freq_hz,source\nx,20,15,0.9,missing.csv\n"));
    rc = tb_test_capture(out, sizeof out, "%s discover %s/bad/ 2>&1", b, d);
    CHECK(rc == 1 && strstr(out, "bad/traj-manifest.csv:2") && strstr(out, "missing.csv"));
    // The demo uses the directory, as a user would, and no script of its own.
    char *demo = tb_test_slurp("scripts/demo.sh");
    if (!demo) SKIP("scripts/demo.sh not found (run from the repository root)");
    ok = strstr(demo, "discover \"$OUT/batch\"") && !strstr(demo, "awk");
    free(demo);
    CHECK(ok);
    return 0;
}

// batch --only: a trial the manifest lacks and a trial whose row was
// skipped (its source missing) are told apart; no doubled prefix.
static int test_user_batch_only_messages(void)
{
    static char unknown[4096], skipped[4096];
    const char *d = tb_test_tmpdir(), *b = tb_test_bin();
    char path[800];
    snprintf(path, sizeof path, "%s/m.csv", d);
    CHECK(u_write(path, "trial,bias_deg,amp_deg,freq_hz,source\nb30_r1,30,15,0.9,absent.mp4\n"));
    CHECK(tb_test_capture(unknown, sizeof unknown, "%s batch %s -o %s/o --only nosuch 2>&1", b, path, d) == 1);
    CHECK(tb_test_capture(skipped, sizeof skipped, "%s batch %s -o %s/o --only b30_r1 2>&1", b, path, d) == 1);
    CHECK(strstr(unknown, "no trial 'nosuch'") && !strstr(unknown, "absent.mp4"));
    CHECK(strstr(skipped, "'b30_r1'") && strstr(skipped, "absent.mp4") && strstr(skipped, "not found"));
    CHECK(!strstr(unknown, "batch: batch:") && !strstr(skipped, "batch: batch:"));
    CHECK(u_count(skipped, "tailbeat batch:") == 1);
    return 0;
}

// nan and a number beyond range (1e999) in a coordinate are treated alike:
// a missing sample where ok says 0, else an error naming the line.
static int test_user_traj_nonfinite_coordinates(void)
{
    const char *d = tb_test_tmpdir();
    char path[800];
    snprintf(path, sizeof path, "%s/t.csv", d);
    static const char *const tok[] = {"nan", "NaN", "1e999", "-1e999", "inf"};
    for (size_t i = 0; i < sizeof tok / sizeof tok[0]; i++) {
        char text[400];
        tb_traj tr;
        // ok = 0: missing.
        snprintf(text, sizeof text, "t,x,y,ok\n0,1,2,1\n0.1,%s,2,0\n0.2,1,%s,0\n0.3,1,2,1\n", tok[i], tok[i]);
        CHECK(u_write(path, text));
        CHECK_OK(tb_traj_read(path, &tr));
        int ok = tr.n == 4 && tb_traj_valid(&tr, 0) && !tb_traj_valid(&tr, 1) && !tb_traj_valid(&tr, 2) && tb_traj_valid(&tr, 3);
        tb_traj_free(&tr);
        CHECK(ok);
        // ok = 1, ok empty, or no ok column: an error naming the line.
        for (int v = 0; v < 3; v++) {
            if (v == 0) snprintf(text, sizeof text, "t,x,y,ok\n0,1,2,1\n0.1,%s,2,1\n", tok[i]);
            else if (v == 1) snprintf(text, sizeof text, "t,x,y,ok\n0,1,2,1\n0.1,%s,2,\n", tok[i]);
            else snprintf(text, sizeof text, "t,x,y\n0,1,2\n0.1,2,%s\n", tok[i]);
            CHECK(u_write(path, text));
            tb_status st = tb_traj_read(path, &tr);
            if (st == TB_OK) { tb_traj_free(&tr); fprintf(stderr, "  '%s' (variant %d) accepted\n", tok[i], v); }
            CHECK(st == TB_ERR_INPUT && strstr(tb_last_error(), "t.csv:3") && strstr(tb_last_error(), tok[i]));
        }
    }
    return 0;
}

// A noise-free simulated track has no significant drift: the smooth weave
// left in the residual, and the file's resolution, set a floor under the
// drift's SE. A real current in the same noise-free model stays significant.
static int test_user_orbit_drift_noise_floor(void)
{
    static char out[16384];
    const char *d = tb_test_tmpdir(), *b = tb_test_bin();
    CHECK(tb_test_sh("%s sim --bias-deg 30 --amp-deg 15 --freq-hz 0.9 --t-end 200 -o %s/still.csv 2>/dev/null", b, d) == 0);
    CHECK(tb_test_capture(out, sizeof out, "%s orbit %s/still.csv --json 2>/dev/null", b, d) == 0);
    CHECK(strstr(out, "\"drift_significant\": false"));
    double floor_v = tb_test_json_num(out, "drift_floor"), rms = tb_test_json_num(out, "rms_residual_m");
    double T = tb_test_json_num(out, "t_to") - tb_test_json_num(out, "t_from");
    // The floor is the residual scatter (the weave: no tracking noise here) over the window.
    CHECK(floor_v >= rms / T && floor_v <= 4 * rms / T);
    CHECK(tb_test_json_num(out, "drift_se_vx") >= floor_v);
    // A current of 1 mm/s over the same window is far above that floor.
    CHECK(tb_test_sh("%s sim --bias-deg 30 --amp-deg 15 --freq-hz 0.9 --t-end 200 --current 0.001,0 -o %s/cur.csv 2>/dev/null",
                     b, d) == 0);
    CHECK(tb_test_capture(out, sizeof out, "%s orbit %s/cur.csv --json 2>/dev/null", b, d) == 0);
    CHECK(strstr(out, "\"drift_significant\": true"));
    CHECK_NEAR(tb_test_json_num(out, "drift_vx"), 0.001, 3 * tb_test_json_num(out, "drift_se_vx"));
    // Coordinates written to the millimetre: the floor is at least the
    // quantum's, 1 mm over the window (as sqrt(12) * (1 mm / sqrt(12)) / T).
    CHECK(tb_test_sh("awk -F, '/^#/ || /^t/ { print; next } { printf \"%%s,%%.3f,%%.3f\\n\", $1, $2, $3 }' %s/still.csv"
                     " | cut -d, -f1-3 > %s/mm.csv", d, d) == 0);
    CHECK(tb_test_capture(out, sizeof out, "%s orbit %s/mm.csv --json 2>/dev/null", b, d) == 0);
    T = tb_test_json_num(out, "t_to") - tb_test_json_num(out, "t_from");
    CHECK(tb_test_json_num(out, "drift_floor") >= 0.999e-3 / T);
    CHECK(strstr(out, "\"drift_significant\": false"));
    return 0;
}

// A partial orbit's radius SE is honest: a simulated track with a water
// current (which a partial arc cannot tell from a fixed centre), truncated
// to 0.3-0.9 revolutions, with tracking noise: the model's steady radius
// (the current only carries the circle along) lies within 3 SE of each
// answer.
static int test_user_orbit_partial_arc_se(void)
{
    static char out[16384];
    const char *d = tb_test_tmpdir(), *b = tb_test_bin();
    CHECK(tb_test_capture(out, sizeof out, "%s steady --bias-deg 20 --amp-deg 15 --freq-hz 0.9 --json", b) == 0);
    double R = tb_test_json_num(out, "radius_m");
    CHECK(R > 0.2 && R < 0.4);
    CHECK(tb_test_sh("%s sim --bias-deg 20 --amp-deg 15 --freq-hz 0.9 --t-end 90 --dt 0.1 --current 0.0015,-0.001 "
                     "-o %s/full.csv 2>/dev/null", b, d) == 0);
    const double t_end[] = {45, 55, 65, 75};
    int n = 0, within = 0;
    for (int seed = 1; seed <= 3; seed++)
        for (int k = 0; k < 4; k++) {
            // Gaussian noise of 2 mm per coordinate (Box-Muller, awk's seeded generator).
            CHECK(tb_test_sh("awk -F, -v te=%g -v seed=%d 'BEGIN { srand(seed) } /^#/ || /^t/ { print; next } "
                             "$1 <= te { u = rand(); v = rand(); w = sqrt(-2 * log(1 - u)); "
                             "printf \"%%s,%%.6f,%%.6f\\n\", $1, $2 + 0.002 * w * cos(6.283185307 * v), "
                             "$3 + 0.002 * w * sin(6.283185307 * v) }' %s/full.csv | cut -d, -f1-3 > %s/part.csv",
                             t_end[k], seed, d, d) == 0);
            int rc = tb_test_capture(out, sizeof out, "%s orbit %s/part.csv --json 2>/dev/null", b, d);
            CHECK(rc == 0);
            double r = tb_test_json_num(out, "radius_m"), se = tb_test_json_num(out, "radius_se_m");
            double rev = tb_test_json_num(out, "revolutions");
            CHECK(rev > 0.2 && rev < 1);
            CHECK(strstr(out, "partial orbit"));
            n++;
            within += fabs(r - R) <= 3 * se;
            if (getenv("TB_VERBOSE") || !(fabs(r - R) <= 3 * se))
                fprintf(stderr, "  to %g s, seed %d: %.2f rev, radius %.1f +- %.1f mm (truth %.1f)\n", t_end[k], seed, rev,
                        1e3 * r, 1e3 * se, 1e3 * R);
        }
    CHECK(within >= n - 1);
    return 0;
}

// import tanlab: an unrecorded tail-beat phase is left empty (in the
// manifest and in every trajectory file), and the messages say what the
// tools then do (discover fits it), not that 0 is assumed.
static int test_user_import_phase_unknown(void)
{
    static char out[16384];
    const char *sh = tb_test_shared();
    if (!sh) SKIP("../shared (the Tan lab trajectories) not found");
    char src[1100];
    snprintf(src, sizeof src, "%s/real/tanlab-koopman", sh);
    struct stat sb;
    if (stat(src, &sb) != 0) SKIP("../shared/real/tanlab-koopman not found");
    const char *d = tb_test_tmpdir();
    CHECK(tb_test_capture(out, sizeof out, "%s import tanlab %s -o %s/m.csv --amp 15 --bias 0 2>&1", tb_test_bin(), src, d) == 0);
    CHECK(!strstr(out, "0 assumed") && strstr(out, "discover fits it"));
    char path[1200];
    snprintf(path, sizeof path, "%s/m.csv", d);
    tb_manifest m;
    CHECK_OK(tb_manifest_read(path, &m));
    int ok = m.n > 0 && m.nerr == 0;
    for (size_t i = 0; i < m.n && ok; i++) {
        ok = !m.trials[i].phase_given;
        tb_traj tr;
        if (ok && tb_traj_read(m.trials[i].source, &tr) == TB_OK) {
            const char *ph = tb_traj_meta(&tr, "phase_deg"), *note = tb_traj_meta(&tr, "note");
            double v = 0;
            ok = ph && ph[0] == '\0' && tb_traj_meta_num(&tr, "phase_deg", NAN, &v) == TB_OK && isnan(v) && note &&
                 !strstr(note, "0 assumed");
            tb_traj_free(&tr);
        } else ok = 0;
    }
    tb_manifest_free(&m);
    CHECK(ok);
    // The written files say so too: no "phase_deg: 0" anywhere.
    CHECK(tb_test_sh("! grep -l 'phase_deg: *0' %s/traj/*.csv", d) == 0);
    return 0;
}

// True when a line "tailbeat CMD: ..." repeats "CMD: " after its prefix.
static int u_doubled(const char *text)
{
    for (const char *l = text; l && *l; l = strchr(l, '\n') ? strchr(l, '\n') + 1 : NULL) {
        char cmd[40];
        if (sscanf(l, "tailbeat %39[a-z]:", cmd) != 1) continue;
        char word[48];
        snprintf(word, sizeof word, "%s:", cmd);
        const char *rest = l + strlen("tailbeat ") + strlen(word), *end = strchr(rest, '\n');
        const char *p = strstr(rest, word);
        if (p && (!end || p < end) && (p == rest || p[-1] == ' ')) return 1;
    }
    return 0;
}

// Messages carry their command's name once: "tailbeat orbit: FILE: ...",
// never "tailbeat orbit: FILE: orbit: ..." or "tailbeat batch: batch: ...".
static int test_user_messages_not_doubled(void)
{
    static char out[16384];
    const char *d = tb_test_tmpdir(), *b = tb_test_bin();
    char p[800];
    snprintf(p, sizeof p, "%s/short.csv", d);
    CHECK(u_write(p, "t,x,y\n0,1,2\n0.1,1,2\n"));
    snprintf(p, sizeof p, "%s/empty.csv", d);
    CHECK(u_write(p, "trial,bias_deg,amp_deg,freq_hz,source\n"));
    snprintf(p, sizeof p, "%s/m.csv", d);
    CHECK(u_write(p, "trial,bias_deg,amp_deg,freq_hz,source\nx,20,15,0.9,absent.mp4\n"));
    // @ stands for the test's folder.
    const char *cmds[] = {
        "orbit @/short.csv", "orbit @/short.csv --json", "batch @/m.csv -o @/o --only x", "batch @/m.csv -o @/o --only y",
        "batch @/empty.csv -o @/o", "batch @/m.csv --list", "discover @/empty.csv", "discover @",
        "compare @/short.csv", "identify paper @/short.csv", "identify fit @/empty.csv --params cd",
        "synth --effect current --seed 1 -o @/s --duration -1", "synth --effect current --seed 1 -o @/s --fps 0",
        "sim --bias-deg 20 --amp-deg 15 --freq-hz 0.9 --t-end 0 -o @/x.csv", "report @/nonexist -o @/r.html",
        "track @/none.mp4 -o @/t.csv", "import tanlab @/nonexist -o @/i/m.csv",
    };
    for (size_t i = 0; i < sizeof cmds / sizeof cmds[0]; i++) {
        char args[1600];
        size_t n = 0;
        for (const char *c = cmds[i]; *c && n + 700 < sizeof args; c++) {
            if (*c == '@') n += (size_t)snprintf(args + n, sizeof args - n, "%s", d);
            else args[n++] = *c;
        }
        args[n] = '\0';
        int rc = tb_test_capture(out, sizeof out, "%s %s 2>&1", b, args);
        if (rc == 0 || u_doubled(out)) fprintf(stderr, "  tailbeat %s: rc %d: %s\n", args, rc, out);
        CHECK(rc != 0);
        CHECK(!u_doubled(out));
    }
    CHECK(u_doubled("tailbeat orbit: f.csv: orbit: 2 valid samples\n") && u_doubled("tailbeat batch: batch: x\n"));
    return 0;
}

static const char *const U_COMMANDS[] = {"steady", "sim", "sweep", "orbit", "batch", "compare", "identify", "report",
                                         "import", "track", "calib", "render", "discover", "synth", "design"};

// Runs the example lines of `cmd`'s --help ("  tailbeat ARGS[   (note)]"):
// with notes == 0 those without a note, else those with one (except
// several-minute ones). /tmp/ becomes the test's folder and ../shared the
// shared folder. Returns the number of failures, -1 when the help has no
// examples or no exit-status line.
static int u_run_examples(const char *cmd, int notes, int *nrun)
{
    static char help[65536], out[65536];
    if (tb_test_capture(help, sizeof help, "%s %s --help", tb_test_bin(), cmd) != 0) return -1;
    const char *ex = strstr(help, "\nexamples");
    if (!ex || !strstr(ex, "\nexit status: 0 ok, 1 bad input") || !strstr(ex, "2 bad usage")) return -1;
    int fails = 0, lines = 0;
    const char *tmp = tb_test_tmpdir(), *sh = tb_test_shared();
    for (const char *l = strchr(ex + 1, '\n'); l && strncmp(l + 1, "  tailbeat ", 11) == 0; l = strchr(l + 1, '\n')) {
        lines++;
        const char *s = l + 1 + 11, *e = strchr(s, '\n');
        size_t len = e ? (size_t)(e - s) : strlen(s);
        char line[1200], args[4000];
        snprintf(line, sizeof line, "%.*s", (int)len, s);
        char *note = strstr(line, "   (");
        if ((note != NULL) != (notes != 0)) continue;
        if (note && strstr(note, "minutes")) continue;
        if (strstr(line, "../shared") && !sh) continue;
        if (note) *note = '\0';
        size_t n = 0;
        for (const char *c = line; *c && n + 1100 < sizeof args; c++) {
            if (strncmp(c, "/tmp/", 5) == 0) { n += (size_t)snprintf(args + n, sizeof args - n, "%s/", tmp); c += 4; }
            else if (strncmp(c, "../shared", 9) == 0) { n += (size_t)snprintf(args + n, sizeof args - n, "%s", sh); c += 8; }
            else args[n++] = *c;
        }
        args[n] = '\0';
        int rc = tb_test_capture(out, sizeof out, "%s %s 2>&1", tb_test_bin(), args);
        (*nrun)++;
        if (rc != 0) { fprintf(stderr, "  tailbeat %s: exit %d\n%.2000s\n", args, rc, out); fails++; }
    }
    return lines ? fails : -1;
}

// Every subcommand's --help ends with runnable examples and its exit
// codes; the examples that need nothing else run (from the repository root).
static int test_user_help_examples(void)
{
    struct stat sb;
    if (stat("sample-data/campaign/manifest.csv", &sb) != 0) SKIP("not run from the repository root");
    int nrun = 0;
    for (size_t i = 0; i < sizeof U_COMMANDS / sizeof U_COMMANDS[0]; i++) {
        int f = u_run_examples(U_COMMANDS[i], 0, &nrun);
        if (f) fprintf(stderr, "  %s --help: %s\n", U_COMMANDS[i], f < 0 ? "no examples or exit-status line" : "an example failed");
        CHECK(f == 0);
    }
    CHECK(nrun >= 14);
    return 0;
}

// The examples with a note (what they need: the batch example first), in
// that order: batch, then every other command's.
static int test_slow_user_help_examples_chained(void)
{
    if (tb_test_san()) SKIP("the chained examples run in the normal build (each command runs under the sanitizers in its own test)");
    struct stat sb;
    if (stat("sample-data/campaign/manifest.csv", &sb) != 0) SKIP("not run from the repository root");
    int nrun = 0;
    CHECK(u_run_examples("batch", 1, &nrun) == 0);
    CHECK(nrun == 1);
    for (size_t i = 0; i < sizeof U_COMMANDS / sizeof U_COMMANDS[0]; i++)
        if (strcmp(U_COMMANDS[i], "batch")) {
            int fast = 0; // a noted line may need the plain lines before it (discover's synth)
            if (strcmp(U_COMMANDS[i], "discover") == 0) CHECK(u_run_examples(U_COMMANDS[i], 0, &fast) == 0);
            CHECK(u_run_examples(U_COMMANDS[i], 1, &nrun) == 0);
        }
    CHECK(nrun >= 8);
    return 0;
}

// synth --help's default number of repetitions is what a default run writes.
static int test_user_synth_reps_default(void)
{
    static char help[16384];
    const char *d = tb_test_tmpdir(), *b = tb_test_bin();
    CHECK(tb_test_capture(help, sizeof help, "%s synth --help", b) == 0);
    const char *p = strstr(help, "--reps N");
    CHECK(p);
    p = strstr(p, "(default ");
    CHECK(p);
    int k = atoi(p + 9);
    CHECK(k >= 1);
    CHECK(tb_test_sh("%s synth --effect none --seed 1 --patterns 1 --duration 2 -o %s/s 2>/dev/null", b, d) == 0);
    char path[800];
    snprintf(path, sizeof path, "%s/s/manifest.csv", d);
    tb_manifest m;
    CHECK_OK(tb_manifest_read(path, &m));
    int n = (int)m.n;
    tb_manifest_free(&m);
    CHECK(n == k);
    return 0;
}

// docs/formats.md (the formats as the repository gives them) keeps every
// section heading and every field name of ../shared/formats.md; no help
// text points to a shared/formats.md, which a user of the repository does
// not have.
static int test_user_docs_formats_in_step(void)
{
    static char help[65536];
    for (size_t i = 0; i < sizeof U_COMMANDS / sizeof U_COMMANDS[0]; i++) {
        CHECK(tb_test_capture(help, sizeof help, "%s %s --help", tb_test_bin(), U_COMMANDS[i]) == 0);
        if (strstr(help, "shared/formats")) fprintf(stderr, "  tailbeat %s --help names shared/formats.md\n", U_COMMANDS[i]);
        CHECK(!strstr(help, "shared/formats"));
    }
    char *docs = tb_test_slurp("docs/formats.md");
    if (!docs) SKIP("docs/formats.md not found (run from the repository root)");
    const char *sh = tb_test_shared();
    if (!sh) { free(docs); SKIP("../shared is absent: nothing to keep docs/formats.md in step with"); }
    char path[1100];
    snprintf(path, sizeof path, "%s/formats.md", sh);
    char *ref = tb_test_slurp(path);
    if (!ref) { free(docs); SKIP("../shared/formats.md is absent: nothing to keep docs/formats.md in step with"); }
    int missing = 0, headings = 0, fields = 0;
    for (char *l = ref; l && *l;) {
        char *e = strchr(l, '\n');
        size_t len = e ? (size_t)(e - l) : strlen(l);
        char line[2000];
        snprintf(line, sizeof line, "%.*s", (int)(len < sizeof line ? len : sizeof line - 1), l);
        if (line[0] == '#' && (line[1] == '#' || line[1] == ' ')) {
            // A heading: the same line in docs/formats.md.
            char want[2100];
            snprintf(want, sizeof want, "\n%s\n", line);
            headings++;
            if (!strstr(docs, want) && strncmp(docs, want + 1, strlen(want + 1)) != 0) {
                fprintf(stderr, "  heading missing from docs/formats.md: %s\n", line);
                missing++;
            }
        }
        l = e ? e + 1 : NULL;
    }
    // Field names: every `backticked` name.
    for (const char *p = strchr(ref, '`'); p; p = strchr(p, '`')) {
        const char *q = strchr(p + 1, '`');
        if (!q) break;
        char name[300];
        snprintf(name, sizeof name, "`%.*s`", (int)((size_t)(q - p - 1) < sizeof name - 3 ? (size_t)(q - p - 1) : sizeof name - 3), p + 1);
        if (q - p > 1 && !strchr(name, '\n')) {
            fields++;
            if (!strstr(docs, name)) { fprintf(stderr, "  field missing from docs/formats.md: %s\n", name); missing++; }
        }
        p = q + 1;
    }
    free(ref);
    free(docs);
    CHECK(headings >= 5 && fields >= 50);
    CHECK(missing == 0);
    return 0;
}
