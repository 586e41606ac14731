// tailbeat design: the trials to run next.
#include <getopt.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli.h"
#include "laws.h"
#include "outfile.h"
#include "tailbeat/design.h"

static const char DESIGN_HELP[] =
    "usage: tailbeat design MANIFEST|DIR [-n N] [--range bias=A:B,amp=A:B,freq=A:B] [--max-duration S] -o design.csv\n"
    "Plans the trials to run next: runs discovery on the manifest (its leading step only,\n"
    "no resampling), finds what it leaves open and picks N trials from a grid over the\n"
    "robot's range of patterns, each from rest or recorded while the robot already swims:\n"
    "  - candidates it cannot tell apart (indistinguishable, or significant ones within the\n"
    "    AICc margin, or a --check-subset naming another cause): the trials that maximise\n"
    "    the difference between the competing fitted models' tracks relative to the noise,\n"
    "    after the per-trial nuisances of a refit are projected out (T-optimal design);\n"
    "  - a candidate that is significant but not confirmed held out: the trials that\n"
    "    maximise the information on its parameters (D-optimal design);\n"
    "  - nothing open: says so and writes an empty plan (exit 0).\n"
    "Each planned trial is printed with its reason and the predicted power of every open\n"
    "question (noncentral chi-square; docs/discovery.md \"The trials to run next\").\n"
    "The file is a Planned trials CSV (docs/formats.md); tailbeat synth --design FILE makes\n"
    "the trials of a synthetic campaign.\n"
    "  -n N                trials to plan (default 8, at most 64)\n"
    "  --reps R            repetitions of each planned setting (default 2: one can be held out)\n"
    "  --range bias=A:B,amp=A:B,freq=A:B  the patterns' range (deg, deg, Hz; any of the three;\n"
    "                      default the manifest's range)\n"
    "  --grid NB,NA,NF     grid points per factor (default 5,3,3)\n"
    "  --max-duration S    recorded length of a planned trial (default 30 s)\n"
    "  --record-from S     a trial recorded in motion starts S s after the command (default 10)\n"
    "  -o FILE             the Planned trials CSV (default stdout)\n"
    "  --json FILE         the plan as JSON too\n"
    "  --from FILE         plan from a discovery already made (tailbeat discover --json;\n"
    "                      seconds instead of the discovery's minutes on a large campaign)\n"
    "  --compete A,B,...   plan to tell step A from each of the others instead (listed effects,\n"
    "                      EQ:TERM terms or coefficient laws COEF~FACTOR, a term or law then\n"
    "                      fitted alone on the whole set: a discovery of its own), e.g. the\n"
    "                      whole set's leading step and each half's (discover --check-subset)\n"
    "  --robot FILE        robot INI for the discovery (with --from: the robot the result's\n"
    "                      fits start from, as given to discover)\n"
    "  --check-subset KEY=V,...  also name the leading cause on this subset; a subset naming\n"
    "                      another cause than the whole set is an open question (repeatable)\n"
    "  --threads N         worker threads (default 2)\n"
    "The plan in words goes to stderr.\n"
    "examples (from the repository root; a trailing note says what an example needs):\n"
    "  tailbeat synth --effect current --seed 1 --patterns 3 --duration 8 -o /tmp/synth3\n"
    "  tailbeat design /tmp/synth3 -n 4 -o /tmp/design.csv   (after the synth line; about 15 s)\n"
    TB_CLI_EXIT_HELP;

enum { O_HELP = 300, O_REPS, O_RANGE, O_GRID, O_MAXDUR, O_RECFROM, O_JSONF, O_ROBOT, O_CHECKSUB, O_THREADS, O_FROM, O_COMPETE };

// --range bias=A:B,amp=A:B,freq=A:B (any subset of the three).
static bool parse_range(const char *cmd, const char *arg, tb_design_opts *o)
{
    char buf[256];
    snprintf(buf, sizeof buf, "%s", arg);
    static const char *keys[3] = {"bias", "amp", "freq"};
    char *save = NULL;
    for (char *tok = strtok_r(buf, ",", &save); tok; tok = strtok_r(NULL, ",", &save)) {
        char *eq = strchr(tok, '='), *colon = eq ? strchr(eq + 1, ':') : NULL;
        int k = -1;
        if (eq) *eq = '\0';
        for (int i = 0; i < 3 && eq; i++)
            if (strcmp(tok, keys[i]) == 0) k = i;
        if (k < 0 || !colon) {
            tb_usage_error(cmd, "--range must be KEY=A:B,... with KEY bias, amp or freq, got '%s'", arg);
            return false;
        }
        *colon = '\0';
        if (!tb_arg_double(cmd, "--range", eq + 1, &o->lo[k]) || !tb_arg_double(cmd, "--range", colon + 1, &o->hi[k]))
            return false;
        if (!(o->lo[k] <= o->hi[k])) {
            tb_usage_error(cmd, "--range %s: A must not exceed B, got %g:%g", keys[k], o->lo[k], o->hi[k]);
            return false;
        }
    }
    return true;
}

// A competitor design can fit: a listed effect, EQ:TERM, or a coefficient
// law by its step's name (tail_depth~abs(bias)) as the design parses it.
static bool competitor_name(const char *s)
{
    int c, f;
    if (dz_law_parse(s, &c, &f) == TB_OK) return true;
    tb_clear_error();
    return tb_step_parse(s) == TB_OK;
}

// Samples per recorded second of the manifest's first trajectory (0: unknown).
static double sampling_rate(const tb_manifest *man)
{
    tb_traj tr;
    if (man->n == 0 || man->trials[0].is_video || tb_traj_read(man->trials[0].source, &tr)) {
        tb_clear_error();
        return 0;
    }
    double fps = tr.n > 1 ? (double)(tr.n - 1) / (tr.col[TB_COL_T][tr.n - 1] - tr.col[TB_COL_T][0]) : 0;
    tb_traj_free(&tr);
    return isfinite(fps) && fps > 0 ? fps : 0;
}

int tb_cmd_design(int argc, char **argv)
{
    const char *cmd = "design";
    static const struct option lo[] = {
        {"help", no_argument, 0, O_HELP},           {"reps", required_argument, 0, O_REPS},
        {"range", required_argument, 0, O_RANGE},   {"grid", required_argument, 0, O_GRID},
        {"max-duration", required_argument, 0, O_MAXDUR}, {"record-from", required_argument, 0, O_RECFROM},
        {"json", required_argument, 0, O_JSONF},    {"robot", required_argument, 0, O_ROBOT},
        {"check-subset", required_argument, 0, O_CHECKSUB}, {"threads", required_argument, 0, O_THREADS},
        {"from", required_argument, 0, O_FROM},    {"compete", required_argument, 0, O_COMPETE},
        {0, 0, 0, 0},
    };
    tb_design_opts dopt = tb_design_opts_default();
    tb_discover_opts o = tb_discover_opts_default();
    o.max_steps = 1;
    o.stability = false;
    o.per_pattern = false; // not what a plan reads
    bool robot_given = false;
    const char *outpath = NULL, *jsonpath = NULL, *from = NULL;
    long lv;
    int c;
    optind = 1;
    while ((c = getopt_long(argc, argv, "o:n:h", lo, NULL)) != -1) {
        switch (c) {
        case 'h':
        case O_HELP: printf("%s", DESIGN_HELP); return TB_EXIT_OK;
        case 'o': outpath = optarg; break;
        case 'n': if (!tb_arg_int(cmd, "-n", optarg, 1, TB_DESIGN_MAXN, &lv)) return TB_EXIT_USAGE; dopt.n = (int)lv; break;
        case O_REPS: if (!tb_arg_int(cmd, "--reps", optarg, 1, 10, &lv)) return TB_EXIT_USAGE; dopt.reps = (int)lv; break;
        case O_RANGE: if (!parse_range(cmd, optarg, &dopt)) return TB_EXIT_USAGE; break;
        case O_GRID: {
            double g[3];
            int ng = 0;
            if (!tb_arg_list(cmd, "--grid", optarg, g, 3, &ng)) return TB_EXIT_USAGE;
            for (int k = 0; k < 3; k++) {
                double v = g[k < ng ? k : ng - 1];
                if (!(v >= 1 && v <= 16 && v == floor(v))) return tb_usage_error(cmd, "--grid: whole numbers from 1 to 16, got '%s'", optarg);
                dopt.grid[k] = (int)v;
            }
            break;
        }
        case O_MAXDUR:
            if (!tb_arg_double(cmd, "--max-duration", optarg, &dopt.max_duration_s)) return TB_EXIT_USAGE;
            if (!(dopt.max_duration_s >= 2 && dopt.max_duration_s <= 600))
                return tb_usage_error(cmd, "--max-duration must be in [2, 600] s, got %g", dopt.max_duration_s);
            break;
        case O_RECFROM:
            if (!tb_arg_double(cmd, "--record-from", optarg, &dopt.record_from_s)) return TB_EXIT_USAGE;
            if (!(dopt.record_from_s > 0 && dopt.record_from_s <= 600))
                return tb_usage_error(cmd, "--record-from must be in (0, 600] s, got %g", dopt.record_from_s);
            break;
        case O_JSONF: jsonpath = optarg; break;
        case O_FROM: from = optarg; break;
        case O_COMPETE: {
            char buf[512];
            snprintf(buf, sizeof buf, "%s", optarg);
            char *save = NULL;
            dopt.ncompete = 0;
            for (char *tok = strtok_r(buf, ",", &save); tok; tok = strtok_r(NULL, ",", &save)) {
                if (dopt.ncompete >= TB_DESIGN_MAXQ) return tb_usage_error(cmd, "--compete: at most %d", TB_DESIGN_MAXQ);
                if (!competitor_name(tok)) return tb_usage_error(cmd, "--compete: %s (or a law COEF~FACTOR)", tb_last_error());
                snprintf(dopt.compete[dopt.ncompete++], sizeof dopt.compete[0], "%s", tok);
            }
            if (dopt.ncompete < 2) return tb_usage_error(cmd, "--compete needs two or more steps, got '%s'", optarg);
            break;
        }
        case O_ROBOT: {
            tb_status st = tb_robot_load(optarg, &o.robot);
            if (st) return tb_report_error(cmd, st);
            robot_given = true;
            break;
        }
        case O_CHECKSUB:
            if (tb_subset_parse(optarg)) return tb_usage_error(cmd, "--check-subset: %s", tb_last_error());
            if (o.n_check_subsets >= TB_MAX_SUBSETS) return tb_usage_error(cmd, "--check-subset: at most %d", TB_MAX_SUBSETS);
            snprintf(o.check_subset[o.n_check_subsets++], sizeof o.check_subset[0], "%s", optarg);
            break;
        case O_THREADS:
            if (!tb_arg_int(cmd, "--threads", optarg, 1, 16, &lv)) return TB_EXIT_USAGE;
            o.threads = dopt.threads = (int)lv;
            break;
        default: return tb_bad_option(cmd, c);
        }
    }
    if (optind + 1 != argc) return tb_usage_error(cmd, "expected one MANIFEST or campaign directory argument");
    char mpath[4200];
    const char *manifest = tb_cli_manifest_path(argv[optind], mpath, sizeof mpath);
    if (!manifest) return tb_report_error(cmd, TB_ERR_INPUT);
    tb_manifest man;
    tb_status st = tb_manifest_read(manifest, &man);
    if (st) return tb_report_error(cmd, st);
    for (int i = 0; i < man.nerr; i++) fprintf(stderr, "tailbeat %s: %s\n", cmd, man.errors[i]);
    if (man.robot_unknown && !robot_given) o.unknown_robot = true;
    tb_discovery d;
    if (from) st = tb_design_read_discovery(from, &o.robot, sampling_rate(&man), &d);
    else st = tb_discover(&man, &o, &d);
    if (st) {
        tb_manifest_free(&man);
        return tb_report_error(cmd, st);
    }
    if (d.failed_stage[0]) // a stage after the discovery's answer: the plan rests on the answer alone
        fprintf(stderr, "tailbeat %s: warning: the discovery's %s failed (%s); the plan does not use it\n", cmd,
                d.failed_stage, d.failed_error);
    tb_plan *plan = malloc(sizeof *plan);
    if (!plan) st = tb_fail(TB_ERR_NOMEM, "design: out of memory");
    dopt.fit = &o;
    if (st == TB_OK) st = tb_design_plan(&man, &d, &dopt, plan);
    if (st == TB_OK) {
        if (from) fprintf(stderr, "discovery: %s (read from %s)\n", tb_effect_name(d.effect), from);
        else fprintf(stderr, "discovery: %s (%.1f s)\n", tb_effect_name(d.effect), d.elapsed_s);
        tb_plan_write_text(stderr, plan);
        st = tb_plan_write_csv(outpath, plan);
    }
    if (st == TB_OK && jsonpath) {
        tb_outfile jf;
        if ((st = tb_out_open(&jf, jsonpath)) == TB_OK) {
            tb_plan_write_json(jf.f, plan);
            st = tb_out_commit(&jf);
        }
    }
    int nerr = man.nerr;
    free(plan);
    tb_discovery_free(&d);
    tb_manifest_free(&man);
    if (st) return tb_report_error(cmd, st);
    return nerr ? TB_EXIT_INPUT : TB_EXIT_OK;
}
