// tailbeat compare: model variants against a measured summary (and forward
// swimming trajectories).
#include <getopt.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "cli.h"
#include "csv.h"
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
    "  --rtol R               steady-state tolerance (default 1e-9)\n"
    "  --robot FILE           robot and coefficients of every variant (default: the paper's)\n"
    "  --no-body-motion, --current, --servo-tau, ... model effects shared by every variant\n"
    "  --json                 the JSON result on stdout (else a text table)\n";

enum { O_JSON = 1, O_HELP, O_FORWARD, O_PLOTS, O_NOPLOTS, O_ABIAS, O_NOID, O_CURVE, O_RTOL };

// Forward trials listed in a batch directory's trials.csv.
static tb_status batch_forward(const char *dir, char ***paths, char ***names, double **tstart, size_t *n)
{
    char p[4200];
    snprintf(p, sizeof p, "%s/trials.csv", dir);
    struct stat sb;
    if (stat(p, &sb) != 0) return TB_OK;
    tb_csv c;
    tb_status st = tb_csv_open(&c, p);
    if (st) return st;
    int ck = tb_csv_col(&c, "kind"), cs = tb_csv_col(&c, "status"), ct = tb_csv_col(&c, "traj"), ci = tb_csv_col(&c, "trial"),
        c0 = tb_csv_col(&c, "t_start");
    if (ck < 0 || cs < 0 || ct < 0 || ci < 0 || c0 < 0) { tb_csv_close(&c); return tb_fail(TB_ERR_INPUT, "%s: not a tailbeat batch trials.csv", p); }
    bool eof = false;
    while ((st = tb_csv_next(&c, &eof)) == TB_OK && !eof) {
        if (strcmp(tb_csv_str(&c, ck), "forward") || strcmp(tb_csv_str(&c, cs), "ok")) continue;
        const char *t = tb_csv_str(&c, ct);
        char full[4200];
        if (t[0] == '/') snprintf(full, sizeof full, "%s", t);
        else snprintf(full, sizeof full, "%s/%s", dir, t);
        double t0 = 0;
        tb_csv_num(&c, c0, true, &t0);
        *paths = realloc(*paths, (*n + 1) * sizeof **paths);
        *names = realloc(*names, (*n + 1) * sizeof **names);
        *tstart = realloc(*tstart, (*n + 1) * sizeof **tstart);
        if (!*paths || !*names || !*tstart) { st = tb_fail(TB_ERR_NOMEM, "compare: out of memory"); break; }
        (*paths)[*n] = strdup(full);
        (*names)[*n] = strdup(tb_csv_str(&c, ci));
        (*tstart)[*n] = isfinite(t0) ? t0 : 0;
        (*n)++;
    }
    tb_csv_close(&c);
    return st;
}

static void print_text(FILE *f, const tb_compare *c)
{
    fprintf(f, "reference pattern: bias %g deg, amplitude %g deg, %g Hz\n", c->sw.ref_bias_deg, c->sw.ref_amp_deg, c->sw.ref_freq_hz);
    fprintf(f, "%-13s %10s %10s %10s %10s %10s %10s\n", "variant", "radius %", "period %", "all %", "bias %", "amp %", "freq %");
    for (int v = 0; v < TB_NVARIANT; v++) {
        const tb_compare_variant *cv = &c->v[v];
        if (!cv->present) { fprintf(f, "%-13s %s\n", tb_variant_name(v), cv->note); continue; }
        fprintf(f, "%-13s %10.2f %10.2f %10.2f %10.2f %10.2f %10.2f\n", tb_variant_name(v), 100 * cv->rms_radius_rel,
                100 * cv->rms_period_rel, 100 * cv->rms_rel, 100 * cv->sweep_rms_rel[0], 100 * cv->sweep_rms_rel[1],
                100 * cv->sweep_rms_rel[2]);
    }
    if (c->best >= 0) fprintf(f, "best: %s\n", tb_variant_name(c->best));
    for (size_t k = 0; k < c->nfw; k++) {
        fprintf(f, "forward %s:", c->fw[k].trial);
        for (int v = 0; v < TB_NVARIANT; v++)
            if (c->fw[k].err[v]) fprintf(f, " %s rms %.4f m", tb_variant_name(v), c->fw[k].rms_m[v]);
        fputc('\n', f);
    }
}

int tb_cmd_compare(int argc, char **argv)
{
    const char *cmd = "compare";
    struct option lo[40] = {
        {"json", no_argument, 0, O_JSON},          {"help", no_argument, 0, O_HELP},
        {"forward", required_argument, 0, O_FORWARD}, {"plots", required_argument, 0, O_PLOTS},
        {"no-plots", no_argument, 0, O_NOPLOTS},   {"adapt-biases", required_argument, 0, O_ABIAS},
        {"no-identify", no_argument, 0, O_NOID},   {"curve-points", required_argument, 0, O_CURVE},
        {"rtol", required_argument, 0, O_RTOL},
    };
    int nlo = tb_cli_model_longopts(lo, 9);
    memset(&lo[nlo], 0, sizeof lo[nlo]);
    tb_cli_model cm;
    tb_cli_model_init(&cm);
    tb_compare_opts co = tb_compare_opts_default();
    bool json = false, noplots = false, err = false;
    const char *out = NULL, *plots = NULL;
    char **paths = NULL, **names = NULL;
    double *tstart = NULL;
    size_t nfw = 0;
    int c, rc = 0;
    long l;
    optind = 1;
    while ((c = getopt_long(argc, argv, "o:h", lo, NULL)) != -1) {
        switch (c) {
        case 'h': case O_HELP: printf("%s", HELP); return 0;
        case 'o': out = optarg; break;
        case O_JSON: json = true; break;
        case O_PLOTS: plots = optarg; break;
        case O_NOPLOTS: noplots = true; break;
        case O_NOID: co.identify_bias_law = false; break;
        case O_CURVE: if (!tb_arg_int(cmd, "--curve-points", optarg, 0, 64, &l)) return TB_EXIT_USAGE; co.curve_points = (int)l; break;
        case O_RTOL: if (!tb_arg_double(cmd, "--rtol", optarg, &co.rtol) || !(co.rtol > 0)) return TB_EXIT_USAGE; break;
        case O_ABIAS: {
            char buf[1024];
            snprintf(buf, sizeof buf, "%s", optarg);
            char *save = NULL;
            co.n_adapt_bias = 0;
            for (char *tok = strtok_r(buf, ",", &save); tok; tok = strtok_r(NULL, ",", &save)) {
                if (co.n_adapt_bias == 32) return tb_usage_error(cmd, "--adapt-biases: at most 32 values");
                if (!tb_arg_double(cmd, "--adapt-biases", tok, &co.adapt_bias_deg[co.n_adapt_bias++])) return TB_EXIT_USAGE;
            }
            break;
        }
        case O_FORWARD:
            paths = realloc(paths, (nfw + 1) * sizeof *paths);
            names = realloc(names, (nfw + 1) * sizeof *names);
            tstart = realloc(tstart, (nfw + 1) * sizeof *tstart);
            if (!paths || !names || !tstart) return tb_report_error(cmd, tb_fail(TB_ERR_NOMEM, "out of memory"));
            paths[nfw] = strdup(optarg);
            names[nfw] = strdup(optarg);
            tstart[nfw] = NAN; // from the metadata
            nfw++;
            break;
        default:
            if (tb_cli_model_option(&cm, cmd, c, optarg, &err)) {
                if (err) return TB_EXIT_USAGE;
                break;
            }
            return tb_usage_error(cmd, "unknown option");
        }
    }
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
    tb_status st = tb_summary_load(input, &s);
    if (st == TB_OK && is_dir) st = batch_forward(input, &paths, &names, &tstart, &nfw);
    tb_traj *tr = calloc(nfw + 1, sizeof *tr);
    tb_forward_input *fw = calloc(nfw + 1, sizeof *fw);
    size_t nok = 0;
    if (!tr || !fw) st = tb_fail(TB_ERR_NOMEM, "out of memory");
    for (size_t k = 0; k < nfw && st == TB_OK; k++) {
        if ((st = tb_traj_read(paths[k], &tr[nok]))) break;
        double b, a, f, ph, t0;
        if ((st = tb_traj_meta_num(&tr[nok], "bias_deg", 0, &b)) || (st = tb_traj_meta_num(&tr[nok], "amp_deg", NAN, &a)) ||
            (st = tb_traj_meta_num(&tr[nok], "freq_hz", NAN, &f)) || (st = tb_traj_meta_num(&tr[nok], "phase_deg", 0, &ph)) ||
            (st = tb_traj_meta_num(&tr[nok], "t_start", 0, &t0))) { nok++; break; }
        if (!isfinite(a) || !isfinite(f)) { st = tb_fail(TB_ERR_INPUT, "%s: needs '# amp_deg:' and '# freq_hz:' metadata", paths[k]); nok++; break; }
        fw[nok].target.traj = &tr[nok];
        fw[nok].target.pat = tb_pattern_deg(b, a, f);
        fw[nok].target.pat.phase_rad = ph * M_PI / 180;
        fw[nok].target.t_start_s = isfinite(tstart[k]) ? tstart[k] : t0;
        fw[nok].target.t_end_s = NAN;
        fw[nok].trial = names[k];
        nok++;
    }
    tb_compare res;
    memset(&res, 0, sizeof res);
    bool have = false;
    if (st == TB_OK) { st = tb_compare_run(&s, fw, nok, &co, &res); have = st == TB_OK; }
    if (st == TB_OK && plots) st = tb_compare_save(&res, plots);
    tb_outfile of;
    if (st == TB_OK && (st = tb_out_open(&of, out)) == TB_OK) {
        if (json) tb_compare_write_json(&res, of.f);
        else print_text(of.f, &res);
        st = tb_out_commit(&of);
    }
    if (st) rc = tb_report_error(cmd, st);
    if (have) tb_compare_free(&res);
    for (size_t k = 0; k < nok; k++) tb_traj_free(&tr[k]);
    for (size_t k = 0; k < nfw; k++) { free(paths[k]); free(names[k]); }
    free(paths);
    free(names);
    free(tstart);
    free(tr);
    free(fw);
    tb_summary_free(&s);
    return rc;
}
