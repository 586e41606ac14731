// How discovery starts each trial: from rest or already moving. The
// manifest's `start` column decides; without it the track's first tail beat
// does (its starting speed against the track's typical speed), never the
// mere absence of samples before t_start. The campaigns are synthetic; the
// test knows how each was made (from rest, or windows of a swimming robot)
// and discovery sees only the manifest and the tracks.
#include "harness.h"

// Discovery kept small: one candidate, one step, the base coefficients held.
#define START_DISCOVER "--effects current --terms surge:1 --max-steps 1 --no-stability --no-fit-base --threads 1"

// How often the discovery JSON at `json` gives `state` as an initial state.
static int start_count(const char *json, const char *state)
{
    char out[64];
    if (tb_test_capture(out, sizeof out, "grep -o '\"initial_state\": \"%s\"' '%s' | wc -l", state, json) != 0) return -1;
    return atoi(out);
}

// Writes a copy of manifest `man` with a `start` column of `value` to `out`.
static int start_column(const char *man, const char *value, const char *out)
{
    return tb_test_sh("awk -F, -v OFS=, '/^#/ {print; next} !h {print $0, \"start\"; h = 1; next} {print $0, \"%s\"}' "
                      "'%s' > '%s'", value, man, out);
}

static int test_slow_start_decided_from_data_and_manifest(void)
{
    const char *d = tb_test_tmpdir();
    const char *tb = tb_test_bin();
    // From rest, with every sample before t_start removed: the tracks begin
    // when the command does, as a lab that starts recording with the command has them.
    CHECK(tb_test_sh("'%s' synth --effect none --seed 5 --patterns 4 --reps 1 --duration 12 -o '%s/rest' >/dev/null 2>&1",
                     tb, d) == 0);
    CHECK(tb_test_sh("cd '%s/rest/trials' && for f in *.csv; do ts=$(sed -n 's/^# t_start: //p' $f); "
                     "awk -F, -v ts=\"$ts\" '/^#/ || /^t,/ {print; next} $1 >= ts - 1e-9 {print}' $f > $f.tmp && "
                     "mv $f.tmp $f; done", d) == 0);
    // Windows of a robot already swimming.
    CHECK(tb_test_sh("'%s' synth --effect none --seed 6 --patterns 4 --reps 1 --duration 30 --window 15-20:8 -o '%s/moving' "
                     ">/dev/null 2>&1", tb, d) == 0);
    char json[4][1100];
    const char *runs[4][2] = {{"rest", "manifest.csv"}, {"moving", "manifest.csv"}, {"rest", "m-moving.csv"},
                              {"moving", "m-rest.csv"}};
    char man[3][1024], out[3][1024];
    snprintf(man[0], sizeof man[0], "%s/rest/manifest.csv", d);
    snprintf(man[1], sizeof man[1], "%s/moving/manifest.csv", d);
    snprintf(out[0], sizeof out[0], "%s/rest/m-moving.csv", d);
    snprintf(out[1], sizeof out[1], "%s/moving/m-rest.csv", d);
    snprintf(out[2], sizeof out[2], "%s/rest/m-bad.csv", d);
    CHECK(start_column(man[0], "moving", out[0]) == 0);
    CHECK(start_column(man[1], "rest", out[1]) == 0);
    for (int k = 0; k < 4; k++) {
        snprintf(json[k], sizeof json[k], "%s/%s-%d.json", d, runs[k][0], k);
        CHECK(tb_test_sh("'%s' discover '%s/%s/%s' --json -o '%s' " START_DISCOVER " --quiet 2>'%s.err'", tb, d, runs[k][0],
                         runs[k][1], json[k], json[k]) == 0);
    }
    // (Each trial has one; the nuisances' summary one more.)
    // From the data: at rest (the servo starts from rest), its starting
    // velocities fitted from 0, since a track cannot tell rest over ground from rest in the water.
    CHECK(start_count(json[0], "rest (velocities fitted)") >= 4 && start_count(json[0], "estimated") == 0);
    CHECK(start_count(json[1], "estimated") >= 4 && start_count(json[1], "rest") == 0); // from the data: moving
    CHECK(start_count(json[2], "estimated") >= 4 && start_count(json[2], "rest") == 0); // the manifest: moving
    CHECK(start_count(json[3], "rest") >= 4 && start_count(json[3], "estimated") == 0); // the manifest: rest
    // A start that is neither: the row is refused, naming the line and the value.
    const char *bad = out[2];
    CHECK(start_column(man[0], "flying", bad) == 0);
    char err[4096];
    tb_test_capture(err, sizeof err, "'%s' discover '%s' --json " START_DISCOVER " --quiet 2>&1 >/dev/null", tb, bad);
    CHECK(strstr(err, "m-bad.csv:") && strstr(err, "start must be 'rest' or 'moving'") && strstr(err, "'flying'"));
    return 0;
}
