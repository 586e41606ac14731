// Robot INI reader: defaults, round trip, and every kind of bad input.
#include "harness.h"

static int test_robot_sample_ini_matches_default(void)
{
    tb_robot a = tb_robot_default(), b;
    CHECK_OK(tb_robot_load("sample-data/robot.ini", &b));
    CHECK_NEAR(b.mass_kg, 0.311, 0);
    CHECK_NEAR(b.inertia_kgm2, 5.0797e-4, 0);
    CHECK_NEAR(b.cd, a.cd, 0);
    CHECK_NEAR(b.kd1_kgm2, 4.383e-4, 0);
    CHECK_NEAR(b.cl_bias, 0.935, 0);
    return 0;
}

static int test_robot_roundtrip(void)
{
    char path[700];
    snprintf(path, sizeof path, "%s/r.ini", tb_test_tmpdir());
    tb_robot a = tb_robot_default(), b;
    a.cd = 0.31;
    a.cd0_bias = 0.2;
    FILE *f = fopen(path, "w");
    CHECK(f);
    tb_robot_write(f, &a);
    fclose(f);
    CHECK_OK(tb_robot_load(path, &b));
    CHECK_NEAR(b.cd, 0.31, 0);
    CHECK_NEAR(b.cd0_bias, 0.2, 0);
    CHECK(isnan(b.cd1_bias));
    return 0;
}

static int test_robot_bad_input(void)
{
    char path[700];
    snprintf(path, sizeof path, "%s/bad.ini", tb_test_tmpdir());
    static const struct { const char *text, *needle; } cases[] = {
        {"[body]\nmas = 0.3\n", "bad.ini:2: unknown key 'mas'"},
        {"[bodie]\nmass = 0.3\n", "bad.ini:1: unknown section"},
        {"[body]\nmass = -0.3\n", "bad.ini:2: [body] mass must be > 0"},
        {"[body]\nmass = nan\n", "bad.ini:2"},
        {"[body]\nmass = inf\n", "bad.ini:2"},
        {"[body]\nmass = 0.3 kg\n", "not a finite number"},
        {"mass = 0.3\n", "before any [section]"},
        {"[water]\ndensity = 0\n", "density must be > 0"},
        {"[body]\nmass = 0.3\nmass = 0.4\n", "given twice"},
        {"[body\n", "malformed section"},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        CHECK(tb_test_write(path, cases[i].text) == 0);
        tb_robot r;
        tb_status st = tb_robot_load(path, &r);
        if (st != TB_ERR_INPUT || !strstr(tb_last_error(), cases[i].needle)) {
            fprintf(stderr, "  case %zu: status %d, message '%s', wanted '%s'\n", i, st, tb_last_error(), cases[i].needle);
            return 1;
        }
    }
    tb_robot r;
    CHECK(tb_robot_load("/nonexistent/robot.ini", &r) == TB_ERR_IO);
    return 0;
}

// A UTF-8 byte order mark (spreadsheet export) is skipped in INI and CSV files;
// a directory or an empty robot file is named as such instead of a vague
// "read error" or a silent fall-back to the built-in robot.
static int test_text_files_bom_directory_empty(void)
{
    char path[700];
    const char *d = tb_test_tmpdir();
    snprintf(path, sizeof path, "%s/bom.ini", d);
    CHECK(tb_test_write(path, "\xEF\xBB\xBF[body]\nmass = 0.25\n") == 0);
    tb_robot r;
    CHECK_OK(tb_robot_load(path, &r));
    CHECK_NEAR(r.mass_kg, 0.25, 0);
    snprintf(path, sizeof path, "%s/bom.csv", d);
    CHECK(tb_test_write(path, "\xEF\xBB\xBFt,x,y\n0,0,0\n1,1,2\n") == 0);
    tb_traj tr;
    CHECK_OK(tb_traj_read(path, &tr));
    CHECK(tr.n == 2);
    CHECK_NEAR(tr.col[TB_COL_Y][1], 2, 0);
    tb_traj_free(&tr);

    CHECK(tb_robot_load(d, &r) == TB_ERR_INPUT && strstr(tb_last_error(), "is a directory"));
    CHECK(tb_traj_read(d, &tr) == TB_ERR_INPUT && strstr(tb_last_error(), "is a directory"));
    snprintf(path, sizeof path, "%s/empty.ini", d);
    CHECK(tb_test_write(path, "; nothing but a comment\n\n") == 0);
    CHECK(tb_robot_load(path, &r) == TB_ERR_INPUT && strstr(tb_last_error(), "no parameters"));

    // The line of a header without a required column survives closing the reader.
    snprintf(path, sizeof path, "%s/nocol.csv", d);
    CHECK(tb_test_write(path, "# source: x\nt,x,z\n0,0,0\n") == 0);
    CHECK(tb_traj_read(path, &tr) == TB_ERR_INPUT && strstr(tb_last_error(), "nocol.csv:2: required column 'y'"));
    return 0;
}
