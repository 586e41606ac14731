// tailbeat compare: model variants against a measured summary (and forward
// swimming trajectories).
#include <getopt.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "cli.h"
#include "outfile.h"

static const char HELP[] =
    "usage: tailbeat compare SUMMARY.csv|BATCH_OUTDIR [options] [--json] [-o FILE]\n"
    "Runs the model variants fixed_beta (Sec 3.2), adapted_beta ((29)-(30), lift (20)), fixed_bias (lift (31),\n"
    "Sec 4.2) and adapted_bias (lift (31) with its adaptation law identified from the bias sweep; absent when it\n"
    "cannot be) on every measured pattern: predicted vs measured radius and period, absolute and relative errors,\n"
    "RMS relative error per sweep (bias, amplitude, frequency) and overall, and the best variant. Forward\n"
    "trials (from a batch directory's trials.csv, or --forward) are compared as in Fig 11: X(t), Y(t), path and\n"
    "position error after aligning the start (time of the first tail beat; pose by rigid registration).\n"
    "  --forward TRAJ.csv     a forward-swimming trajectory (repeatable; pattern from its metadata)\n"
    "  --plots DIR            write compare.json, compare.csv, sweeps.csv, forward.csv and SVG figures to DIR\n"
    "                         (default for a batch directory: BATCH_OUTDIR/compare)\n"
    "  --no-plots             write no files besides the output\n"
    "  --adapt-biases LIST    biases (deg) used to identify adapted_bias's law (default: the whole bias sweep)\n"
    "  --no-identify          use [bias_lift] cd0..kd1 from the robot file instead of identifying them\n"
    "  --curve-points N       model-curve points per sweep in the figures (default 13, 0: none)\n"
    "  --align path|start     forward trials without heading: rigid registration of the model path over the\n"
    "                         trial (default), or start on the measured start, heading from the first 10 cm\n"
    "  --rtol R               steady-state tolerance (default 1e-9)\n"
    "  --robot FILE           robot and coefficients of every variant (default: the paper's)\n"
    "  --model FILE           a model file (discover --model-out): its robot, coefficients and\n"
    "                         effects for every variant (each keeps its own drag and lift law)\n"
    "  --no-body-motion, --current, --servo-tau, ... model effects shared by every variant\n"
    "  --json                 the JSON result on stdout (else a text table)\n"
    "examples (from the repository root; a trailing note says what an example needs):\n"
    "  tailbeat compare /tmp/batch   (after the batch example: tailbeat batch --help)\n"
    "  tailbeat compare /tmp/batch --json -o /tmp/compare.json   (after the batch example: tailbeat batch --help)\n"
    TB_CLI_EXIT_HELP;


enum { O_FORWARD = 1, O_PLOTS, O_NOPLOTS, O_ABIAS, O_NOID, O_CURVE, O_ALIGN };

static void print_text(FILE *f, const tb_compare *c)
{
    if (c->sw.ref_row < 0) fprintf(f, "no steady-turning pattern in the summary: forward swimming only\n");
    else fprintf(f, "reference pattern: bias %g deg, amplitude %g deg, %g Hz\n", c->sw.ref_bias_deg, c->sw.ref_amp_deg, c->sw.ref_freq_hz);
    fprintf(f, "%-13s %10s %10s %10s %10s %10s %10s\n", "variant", "radius %", "period %", "all %", "bias %", "amp %", "freq %");
    for (int v = 0; v < TB_NVARIANT; v++) {
        const tb_compare_variant *cv = &c->v[v];
        if (!cv->present) { fprintf(f, "%-13s %s\n", tb_variant_name(v), cv->note); continue; }
        fprintf(f, "%-13s %10.2f %10.2f %10.2f %10.2f %10.2f %10.2f\n", tb_variant_name(v), 100 * cv->rms_radius_rel,
                100 * cv->rms_period_rel, 100 * cv->rms_rel, 100 * cv->sweep_rms_rel[0], 100 * cv->sweep_rms_rel[1],
                100 * cv->sweep_rms_rel[2]);
    }
    if (c->best >= 0) fprintf(f, "best: %s\n", tb_variant_name(c->best));
    if (c->best_forward >= 0) fprintf(f, "best for forward swimming: %s\n", tb_variant_name(c->best_forward));
    for (size_t k = 0; k < c->nfw; k++) {
        fprintf(f, "forward %s:", c->fw[k].trial);
        for (int v = 0; v < TB_NVARIANT; v++)
            if (c->fw[k].err[v]) fprintf(f, " %s rms %.4f m", tb_variant_name(v), c->fw[k].rms_m[v]);
        fputc('\n', f);
    }
}

// What compare's own options set.
typedef struct compare_args {
    tb_compare_opts co;
    const char *plots;
    bool noplots;
    tb_forward_set fs;
    tb_status st;     // of reading the --forward trajectories
} compare_args;

static int compare_option(void *ctx, const char *cmd, int c, const char *arg)
{
    compare_args *ca = ctx;
    tb_compare_opts *co = &ca->co;
    long l;
    int which;
    switch (c) {
    case O_PLOTS: ca->plots = arg; break;
    case O_NOPLOTS: ca->noplots = true; break;
    case O_NOID: co->identify_bias_law = false; break;
    case O_ALIGN:
        if (!tb_arg_choice(cmd, "--align", arg, "path", "start", &which)) return TB_EXIT_USAGE;
        co->align = which ? TB_ALIGN_START : TB_ALIGN_PATH;
        break;
    case O_CURVE: if (!tb_arg_int(cmd, "--curve-points", arg, 0, 64, &l)) return TB_EXIT_USAGE; co->curve_points = (int)l; break;
    case O_ABIAS:
        if (!tb_arg_list(cmd, "--adapt-biases", arg, co->adapt_bias_deg, 32, &co->n_adapt_bias)) return TB_EXIT_USAGE;
        break;
    case O_FORWARD:
        if (ca->st == TB_OK) ca->st = tb_forward_set_add(&ca->fs, arg, arg, NAN);
        break;
    default: return TB_CLI_NOT_MINE;
    }
    return TB_CLI_NEXT;
}

int tb_cmd_compare(int argc, char **argv)
{
    const char *cmd = "compare";
    static const struct option OWN[] = {
        {"forward", required_argument, 0, O_FORWARD}, {"plots", required_argument, 0, O_PLOTS},
        {"no-plots", no_argument, 0, O_NOPLOTS},   {"adapt-biases", required_argument, 0, O_ABIAS},
        {"no-identify", no_argument, 0, O_NOID},   {"curve-points", required_argument, 0, O_CURVE},
        {"align", required_argument, 0, O_ALIGN},
    };
    tb_cli_model cm;
    tb_cli_model_init(&cm);
    compare_args ca = {.co = tb_compare_opts_default(), .fs = {0, NULL, NULL}};
    tb_cli_shared sh = {.help = HELP, .rtol = &ca.co.rtol, .cm = &cm};
    int rc = tb_cli_shared_parse(&sh, cmd, argc, argv, OWN, (int)(sizeof OWN / sizeof OWN[0]), compare_option, &ca);
    if (rc != TB_CLI_NEXT) return rc;
    rc = 0;
    tb_compare_opts co = ca.co;
    const char *out = sh.out, *plots = ca.plots;
    bool json = sh.json, noplots = ca.noplots;
    tb_forward_set fs = ca.fs;
    tb_status st = ca.st;
    if (optind + 1 != argc) return tb_usage_error(cmd, "expected one SUMMARY.csv or batch output directory");
    const char *input = argv[optind];
    co.robot = cm.robot;
    co.model = cm.opts;
    struct stat sb;
    bool is_dir = stat(input, &sb) == 0 && S_ISDIR(sb.st_mode);
    char defplots[4200];
    if (!plots && is_dir) { snprintf(defplots, sizeof defplots, "%s/compare", input); plots = defplots; }
    if (noplots) plots = NULL;
    tb_summary s = {0};
    if (st == TB_OK) st = tb_summary_load(input, &s);
    if (st == TB_OK && is_dir) st = tb_forward_set_add_batch(&fs, input, true);
    tb_compare res;
    memset(&res, 0, sizeof res);
    bool have = false;
    if (st == TB_OK) { st = tb_compare_run(&s, fs.in, fs.n, &co, &res); have = st == TB_OK; }
    if (st == TB_OK && plots) st = tb_compare_save(&res, plots);
    tb_outfile of;
    if (st == TB_OK && (st = tb_out_open(&of, out)) == TB_OK) {
        if (json) tb_compare_write_json(&res, of.f);
        else print_text(of.f, &res);
        st = tb_out_commit(&of);
    }
    if (st) rc = tb_report_error(cmd, st);
    if (have) tb_compare_free(&res);
    tb_forward_set_free(&fs);
    tb_summary_free(&s);
    return rc;
}
